"""Highway traffic scenes for latent multi-agent AIRL (paper sections 3, 6.1, 6.2).

By default the data are generated (highway-env, :mod:`datamodules.sims.highway_traffic`) and
cached as HighD-style CSVs under ``<cache_dir>/traffic-<key>/``; with ``highd_dir`` pointing at
the ``data/`` folder of the real HighD release, the same reader and preprocessing load it unchanged.

Batches (see :func:`collate_scenes`), B scenes padded to the batch's largest agent count N:
``state [B, T, N, 4]`` (x, y, vx, vy; the null state where not alive), ``action [B, T-1, N, 4]``
((dl, dv) = s_{t+1} - s_t where alive at both steps, the null action elsewhere), ``alive [B, T, N]``,
``ontology [B, T, N]`` (0 prenatal, 1 alive, 2 dead; padding agents are prenatal throughout),
``train [B, N]`` (trajectories in the loss), ``lane_change [B, N]``, ``size [B, N, 2]``,
``style [B, N, S]`` (true driver style, NaN if unknown), ``context [B, L]`` (lane markings).
Scenes are batched by agent count (:class:`SimilarSizeBatchSampler`) so padding stays small.
"""

from __future__ import annotations

from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from jsonargparse.typing import PositiveInt
from torch.utils.data import DataLoader, Sampler

from datamodules.batched_dataset import SplitLoaders
from datamodules.formats.file_set_cache import FileSetCache
from datamodules.formats.highd import STYLE_COLUMNS, list_recordings, read_recording
from datamodules.renamed_options import renamed_option
from datamodules.sims.highway_traffic import TrafficSettings
from datamodules.sims.traffic_dataset import generation_settings, write_traffic_recordings
from datamodules.traffic_scenes import NULL_VALUE, PRENATAL, Scene, scenes_from_recording


def collate_scenes(scenes: list[Scene], context: torch.Tensor) -> dict[str, torch.Tensor]:
    """Pad B scenes to the largest agent count among them (padding agents are never alive)."""
    b, t, n = len(scenes), scenes[0].states.shape[0], max(s.num_agents for s in scenes)
    f, k = scenes[0].states.shape[2], scenes[0].style.shape[1]
    state = torch.full((b, t, n, f), NULL_VALUE)
    ontology = torch.full((b, t, n), PRENATAL, dtype=torch.int8)
    train = torch.zeros(b, n, dtype=torch.bool)
    lane_change = torch.zeros(b, n, dtype=torch.bool)
    size = torch.zeros(b, n, 2)
    style = torch.full((b, n, k), float("nan"))
    for i, s in enumerate(scenes):
        m = s.num_agents
        state[i, :, :m] = torch.from_numpy(s.states)
        ontology[i, :, :m] = torch.from_numpy(s.ontology)
        train[i, :m] = torch.from_numpy(s.train)
        lane_change[i, :m] = torch.from_numpy(s.lane_change)
        size[i, :m] = torch.from_numpy(s.size)
        style[i, :m] = torch.from_numpy(s.style)
    alive = ontology == 1
    both = alive[:, 1:] & alive[:, :-1]
    action = torch.where(both[..., None], state[:, 1:] - state[:, :-1], torch.tensor(NULL_VALUE))
    return {
        "state": state,
        "action": action,
        "alive": alive,
        "ontology": ontology,
        "train": train,
        "lane_change": lane_change,
        "size": size,
        "style": style,
        "context": context.expand(b, -1).clone(),
    }


def held_out_split(indices: list, val: int, test: int, folder: Path) -> dict[str, list]:
    """Recordings for training, validation (the ``val`` before the last ``test``) and the test
    (the last ``test``); an error names ``folder`` when too few remain for training."""
    held_out = val + test
    if len(indices) <= held_out:
        raise ValueError(
            f"{folder}: {len(indices)} recordings, need more than data.val_recordings + "
            f"data.test_recordings = {held_out}"
        )
    return {
        "train": indices[:-held_out],
        "val": indices[-held_out:-test],
        "test": indices[-test:],
    }


def action_statistics(scenes) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-axis mean and std of s_t+1 - s_t over consecutive alive steps of the training scenes:
    the origin and unit of the policy's normalised action."""
    steps = np.concatenate(
        [(s.states[1:] - s.states[:-1])[s.alive[1:] & s.alive[:-1]] for s in scenes]
    )
    mean = torch.from_numpy(steps.mean(axis=0)).float()
    return mean, torch.from_numpy(steps.std(axis=0)).float().clamp(min=1e-3)


class SimilarSizeBatchSampler(Sampler[list[int]]):
    """Batches of scenes with similar agent counts: sort by count (ties shuffled), cut into
    batches, shuffle the batch order. Padding per batch is then the spread inside one batch."""

    def __init__(self, sizes: list[int], batch_size: int, shuffle: bool, seed: int = 0) -> None:
        self.sizes, self.batch_size, self.shuffle, self.seed, self.epoch = (
            np.asarray(sizes),
            batch_size,
            shuffle,
            seed,
            0,
        )

    def __iter__(self):
        rng = np.random.default_rng(self.seed + self.epoch)
        self.epoch += 1
        order = np.lexsort(
            (
                rng.random(len(self.sizes)) if self.shuffle else np.arange(len(self.sizes)),
                self.sizes,
            )
        )
        batches = [
            order[i : i + self.batch_size].tolist() for i in range(0, len(order), self.batch_size)
        ]
        if self.shuffle:
            rng.shuffle(batches)
        return iter(batches)

    def __len__(self) -> int:
        return (len(self.sizes) + self.batch_size - 1) // self.batch_size


class _SceneList(torch.utils.data.Dataset):
    def __init__(self, scenes: list[Scene]) -> None:
        self.scenes = scenes

    def __len__(self) -> int:
        return len(self.scenes)

    def __getitem__(self, i: int) -> Scene:
        return self.scenes[i]


class RecordingSource:
    """Where a DataModule's recordings come from: the folder the user names in the option
    ``user_folder`` (e.g. ``highd_dir``), read as it is, or else ``self.cache`` (a
    :class:`FileSetCache`) that ``write_recordings(folder)`` fills; ``list_recordings(folder)``
    lists a user's folder and fails, naming it, when it holds none."""

    user_folder: str
    folder_kind: str  # the fingerprint's prefix for a user's folder

    @property
    def data_folder(self) -> Path:
        user = self.hparams[self.user_folder]
        return Path(user) if user else self.cache.folder

    @property
    def fingerprint(self) -> str:
        if self.cache is not None:
            return self.cache.fingerprint
        return f"{self.folder_kind}:{self.data_folder.resolve()}"

    def prepare_data(self) -> None:
        if self.cache is not None:
            self.cache.ensure(self.write_recordings)
        else:
            # a wrong folder fails here; setup checks every file and column
            self.list_recordings(self.data_folder)


class SceneLoaders(SplitLoaders):
    """The train / val / test loaders of a DataModule holding ``self.scenes[split]`` (objects with
    ``num_agents``), batched by agent count (:class:`SimilarSizeBatchSampler`) and padded by its
    ``collate(scenes)``; ``hparams`` give ``batch_size`` and ``seed``."""

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        scenes = self.scenes[split]
        sampler = SimilarSizeBatchSampler(
            [s.num_agents for s in scenes], self.hparams.batch_size, shuffle, self.hparams.seed
        )
        return DataLoader(_SceneList(scenes), batch_sampler=sampler, collate_fn=self.collate)


class TrafficDataModule(RecordingSource, SceneLoaders, pl.LightningDataModule):
    """Highway scenes, generated or read from HighD.

    Args:
        highd_dir: the ``data/`` folder of a HighD release (``NN_tracks.csv`` ...); None generates
            traffic into ``cache_dir`` instead.
        recordings: recordings to generate (the generator:
            :class:`~datamodules.sims.highway_traffic.TrafficSettings`).
        duration: seconds recorded per generated recording (25 Hz).
        flow: vehicles per second entering the section, all lanes together.
        lanes: lanes of the generated road (and of the scenes kept from real HighD).
        section_length: length of the recorded stretch in metres.
        entry_speed: (low, high) m/s a generated car enters at, whatever its desired speed, so
            that its style shows in how it accelerates; None: at 90-100 % of its desired speed.
        seed: generation seed, and the seed of the lane-change rebalancing and batching.
        steps: frames per scene after downsampling.
        frame_step: keep every k-th frame (25 Hz / k).
        scene_stride: scenes start every that many downsampled frames.
        lane_change_fraction: target share of lane-changing trajectories in the loss (paper: 30 %).
        val_recordings: recordings held out for validation (checkpoint selection), the ones just
            before the test recordings.
        test_recordings: recordings held out for the test: the last ones.
        batch_size: scenes per batch.
        cache_dir: cache root of generated traffic (``cache_dir/traffic-<key>/``).
        data_dir: deprecated name of ``highd_dir`` (in the other DataModules ``data_dir`` was the
            cache root, hence the new names).
    """

    #: the driver-style parameters of ``batch["style"]``'s last axis, in order
    style_names = tuple(STYLE_COLUMNS)
    #: x, y, vx, vy
    state_dim = 4

    def __init__(
        self,
        highd_dir: str | None = None,
        recordings: PositiveInt = 3,
        duration: float = 60.0,
        flow: float = 1.2,
        lanes: PositiveInt = 3,
        section_length: float = 400.0,
        entry_speed: tuple[float, float] | None = None,
        seed: int = 0,
        steps: PositiveInt = 20,
        frame_step: PositiveInt = 5,
        scene_stride: PositiveInt = 4,
        lane_change_fraction: float = 0.3,
        val_recordings: PositiveInt = 1,
        test_recordings: PositiveInt = 1,
        batch_size: PositiveInt = 8,
        cache_dir: str = "data",
        data_dir: str | None = None,
    ) -> None:
        super().__init__()
        highd_dir = renamed_option("data.data_dir", data_dir, "data.highd_dir", highd_dir, None)
        if not 0.0 <= lane_change_fraction < 1.0:
            raise ValueError(
                f"data.lane_change_fraction must be in [0, 1), got {lane_change_fraction}"
            )
        if highd_dir is None and val_recordings + test_recordings >= recordings:
            raise ValueError(
                f"data.val_recordings + data.test_recordings = {val_recordings} + {test_recordings} "
                f"must be below data.recordings={recordings} (some must remain for training)"
            )
        self.save_hyperparameters(logger=False)
        self.hparams.update(highd_dir=highd_dir, data_dir=None)
        self.settings = TrafficSettings(
            lanes=lanes,
            section_length=section_length,
            flow=flow,
            entry_speed=tuple(entry_speed) if entry_speed is not None else None,
            duration=duration,
            recordings=recordings,
        )
        self.cache = (
            None
            if highd_dir
            else FileSetCache(Path(cache_dir), "traffic", generation_settings(self.settings, seed))
        )
        self.scenes: dict[str, list[Scene]] = {}
        self.context: torch.Tensor | None = None
        self.action_std: torch.Tensor | None = None  # per-axis std of the expert's (dl, dv)
        self.action_mean: torch.Tensor | None = None  # and their mean
        self.style_mean: torch.Tensor | None = (
            None  # the trained agents' true styles (NaN: unknown)
        )
        self.style_std: torch.Tensor | None = None

    user_folder = "highd_dir"
    folder_kind = "highd"

    def write_recordings(self, folder: Path) -> None:
        write_traffic_recordings(self.settings, self.hparams.seed, folder)

    list_recordings = staticmethod(list_recordings)

    def setup(self, stage: str | None = None) -> None:
        if self.scenes:
            return
        h = self.hparams
        if self.cache is not None:
            self.cache.verify()
        indices = list_recordings(self.data_folder)
        split = held_out_split(indices, h.val_recordings, h.test_recordings, self.data_folder)
        rng = np.random.default_rng(h.seed)
        markings = []
        for name, chosen in split.items():
            scenes = []
            for index in chosen:
                recording = read_recording(self.data_folder, index)
                for side in ("upper", "lower"):
                    m = recording.lane_markings(side)
                    if len(m) == h.lanes + 1:
                        markings.append(m[::-1] if side == "upper" else m)
                scenes += scenes_from_recording(
                    recording,
                    h.steps,
                    h.frame_step,
                    h.scene_stride,
                    h.lane_change_fraction if name == "train" else 0.0,
                    rng,
                    lanes=h.lanes,
                    style_columns=tuple(STYLE_COLUMNS.values()),
                )
            if not scenes:
                raise ValueError(
                    f"{self.data_folder}: no {h.lanes}-lane scenes of {h.steps} steps in recordings {chosen}"
                )
            self.scenes[name] = scenes
        # context: lane markings relative to the leftmost one, averaged over recordings (section 6.2)
        self.context = torch.tensor(
            np.mean([np.abs(m - m[0]) for m in markings], axis=0), dtype=torch.float32
        )
        self.action_mean, self.action_std = action_statistics(self.scenes["train"])
        self.style_mean, self.style_std = self.style_statistics(self.scenes["train"])

    @staticmethod
    def style_statistics(scenes: list[Scene]) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-column mean and std of the trained agents' true driver styles (NaN where the data
        have none, as real HighD): the oracle latent's standardisation."""
        styles = np.concatenate([s.style[s.train] for s in scenes])
        if not np.isfinite(styles).all():
            nan = torch.full((styles.shape[1],), float("nan"))
            return nan, nan
        std = torch.from_numpy(styles.std(axis=0)).float().clamp(min=1e-6)
        return torch.from_numpy(styles.mean(axis=0)).float(), std

    def collate(self, scenes: list[Scene]) -> dict[str, torch.Tensor]:
        return collate_scenes(scenes, self.context)
