"""Action-conditioned video clips in the BAIR towel_pick layout, generated or read from a real file.

A clip is ``context + rollout`` consecutive frames of one episode (T context frames, then H frames
to roll out); every such window, every ``clip_stride`` frames, is a sample. Batches:

    image   [B, T + H, 3, H_img, W_img] float32 in [0, 1]
    action  [B, T + H, 4] float32, as stored (generated data: commanded actions in [-1, 1])
    mask    [B, T + H, H_img, W_img] int64 ground-truth segmentation (0 background, one id per
            object and the pusher), where the file has them (generated data; not the real BAIR file)

Rollout curriculum (the world-model paper's appendix B.2: roll out 1 frame first, then 3, 5, 8):
training batches always carry the longest clip; the model asks :meth:`VideoDataModule.rollout_length`
for the current length (:meth:`VideoWorldModel.horizon`) and rolls out only that many frames.
This keeps the data loaders (and their worker processes) unaware of the training step.
Validation and test always use the full rollout.
"""

from __future__ import annotations

import os
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from torch.utils.data import Dataset

from datamodules.batched_dataset import BatchedLoaders
from datamodules.formats.dataset_cache import CorruptCacheError
from datamodules.formats.file_set_cache import FileSetCache
from datamodules.formats.towel_pick_h5 import TowelPickFile, write_towel_pick
from datamodules.renamed_options import renamed_option
from datamodules.sims.push_policy import PushPolicySettings
from datamodules.sims.push_scene import LIGHTINGS, PushSceneSettings
from datamodules.sims.video_dataset import generate_video_episodes, generation_settings
from lightning_modules.objectives.schedule import check_schedule, schedule_value

VIDEO_FILE = "video.h5"
IN_MEMORY_LIMIT = 4 << 30  # bytes of images up to which in_memory=None loads a split whole


class InMemoryClips:
    """A whole split as tensors (time-major), gathered per batch by fancy indexing."""

    def __init__(
        self, imgs: np.ndarray, actions: np.ndarray, masks: np.ndarray | None = None
    ) -> None:
        self.imgs, self.actions = torch.from_numpy(imgs), torch.from_numpy(actions)
        self.masks = None if masks is None else torch.from_numpy(masks)

    def gather(self, episodes: torch.Tensor, starts: torch.Tensor, length: int):
        """(imgs [B, L, H, W, 3], actions [B, L, 4], masks [B, L, H, W] or None)."""
        frames = starts[:, None] + torch.arange(length)  # [B, L]
        masks = None if self.masks is None else self.masks[frames, episodes[:, None]]
        return self.imgs[frames, episodes[:, None]], self.actions[frames, episodes[:, None]], masks


class FileClips:
    """A split read clip by clip from its HDF5 file; each process opens its own handle."""

    def __init__(self, path: Path, split: str) -> None:
        self.path, self.split = path, split
        self._opened: tuple[int, object] | None = None

    def _reader(self):
        if self._opened is None or self._opened[0] != os.getpid():
            self._opened = (
                os.getpid(),
                TowelPickFile(self.path, required=(self.split,)).split(self.split),
            )
        return self._opened[1]

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_opened": None}  # an h5py handle must not cross processes

    def gather(self, episodes: torch.Tensor, starts: torch.Tensor, length: int):
        """(imgs [B, L, H, W, 3], actions [B, L, 4], masks [B, L, H, W] or None)."""
        reader = self._reader()
        pairs = [(int(e), int(s)) for e, s in zip(episodes, starts)]
        clips = [reader.clip(e, s, length) for e, s in pairs]
        masks = None
        if reader.masks is not None:
            masks = torch.from_numpy(np.stack([reader.clip_masks(e, s, length) for e, s in pairs]))
        return (
            torch.from_numpy(np.stack([c[0] for c in clips])),
            torch.from_numpy(np.stack([c[1] for c in clips])),
            masks,
        )


class ClipDataset(Dataset):
    """Clips ``(episode, start)`` of ``length`` frames; whole batches are assembled at once."""

    def __init__(self, source: InMemoryClips | FileClips, clips: np.ndarray, length: int) -> None:
        self.source, self.length = source, length
        self.episodes = torch.as_tensor(clips[:, 0], dtype=torch.long)
        self.starts = torch.as_tensor(clips[:, 1], dtype=torch.long)

    def __len__(self) -> int:
        return len(self.episodes)

    def __getitems__(self, indices: list[int]) -> dict[str, torch.Tensor]:
        idx = torch.as_tensor(indices, dtype=torch.long)
        # [B, L, H, W, 3]
        imgs, actions, masks = self.source.gather(self.episodes[idx], self.starts[idx], self.length)
        batch = {
            "image": imgs.permute(0, 1, 4, 2, 3).float().div_(255.0),
            "action": actions.float(),
        }
        if masks is not None:
            batch["mask"] = masks.long()  # ground-truth segmentation, generated data only
        return batch

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        return {k: v[0] for k, v in self.__getitems__([index]).items()}


def clip_index(episodes: np.ndarray, frames: int, length: int, stride: int) -> np.ndarray:
    """``[M, 2]`` (episode, start) of every window of ``length`` frames, starting every ``stride``."""
    starts = np.arange(0, frames - length + 1, stride)
    return (
        np.stack(np.meshgrid(episodes, starts, indexing="ij"), axis=-1)
        .reshape(-1, 2)
        .astype(np.int64)
    )


def split_episodes(
    num_episodes: int, val_fraction: float, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Training and validation episode ids of the file's ``train`` group."""
    order = np.random.default_rng(seed).permutation(num_episodes)
    num_val = max(1, round(val_fraction * num_episodes))
    return np.sort(order[num_val:]), np.sort(order[:num_val])


def check_curriculum(
    curriculum: list[list[int]] | None, rollout: int
) -> list[tuple[int, int]] | None:
    """``[[start_step, rollout_length], ...]``: steps from 0, strictly increasing; lengths in
    [1, rollout], never decreasing (:func:`check_schedule`). Raises ValueError naming
    ``data.curriculum``."""
    if curriculum is None:
        return None
    return check_schedule(
        curriculum, "data.curriculum", minimum=1, maximum=rollout, non_decreasing=True, integer=True
    )


class VideoDataModule(BatchedLoaders, pl.LightningDataModule):
    """BAIR-style pushing videos: clips of ``context + rollout`` frames with their actions.

    Args:
        towel_pick_file: a real file in the towel_pick layout (groups ``train`` / ``test`` with ``imgs``
            [T, N, H, W, 3] uint8 and ``actions`` [T, N, 4]); when given nothing is generated and
            ``episodes``, ``test_episodes``, ``frames``, ``image_size``, ``simple``,
            ``action_noise``, ``object_scale``, ``camera_distance``, ``antialias``,
            ``pusher_rgb`` and ``lighting`` are unused.
        episodes: training episodes to generate (the ``train`` group; validation is carved from it).
        test_episodes: episodes of the generated ``test`` group.
        frames: frames per generated episode.
        image_size: generated frames are image_size x image_size RGB.
        simple: the simple scene (two large plain-coloured objects, plain table), for 32 x 32 or 16 x 16.
        action_noise: std of the noise added to the executed action (normalised units); the data set
            stores the commanded action.
        object_scale: [low, high] of the objects' uniform size factor; None: the scene's default
            (simple (1.5, 1.9), full (0.8, 1.25)). Larger objects cover more pixels of a frame.
        camera_distance: the camera's distance to the table centre in metres; None: the scene's
            default (simple 0.5, full 0.6). Closer shows the objects larger and less of the table.
        antialias: render with MuJoCo's 4-sample multisampling (True), whose edge pixels blend
            the colours of the geoms they straddle, or without (False), so that every pixel has
            the colour of the geom its ground-truth mask label names.
        pusher_rgb: one RGB colour (each in [0, 1]) for the whole pusher; None: the scene's
            (simple: near-black on the grey table, so it differs from the table only in
            brightness). A colour such as ``[1.0, 0.55, 0.0]`` (orange) sets it apart in hue
            but is shaded face by face; at 16 x 16 each colour measured lowered the colour
            ceiling of the segmentation (docs/results/ocssm_video.md, "A coloured pusher").
        lighting: ``directional`` (a headlight and an overhead light shade each face by its
            angle) or ``flat`` (ambient light only: every geom is drawn in its own colour, so
            that segments differ only in colour; docs/results/ocssm_video.md, "Flat lighting").
        context: T, context frames per clip.
        rollout: H, frames to roll out (the longest; see ``curriculum``).
        curriculum: ``[[start_step, rollout_length], ...]`` (e.g. ``[[0, 1], [200000, 3],
            [250000, 5], [300000, 8]]``): the rollout length from each global step on. None: always
            ``rollout``. Training batches still carry ``rollout`` frames; the model rolls out
            :meth:`rollout_length` of them.
        clip_stride: a clip starts every that many frames of an episode.
        batch_size: clips per batch.
        val_fraction: fraction of the ``train`` group's episodes held out for validation.
        seed: generation seed (the ``test`` group uses another stream of it) and the split's seed.
        cache_dir: generated data goes to ``cache_dir/video-<key>/video.h5`` (with a manifest).
        num_workers: DataLoader worker processes.
        in_memory: load the splits into memory (True), read clips from the file on demand (False),
            or decide by size (None: in memory up to 4 GiB of images per split).
        h5_path: deprecated name of ``towel_pick_file``.
        data_dir: deprecated name of ``cache_dir``.
    """

    action_dim = 4

    def __init__(
        self,
        towel_pick_file: str | None = None,
        episodes: int = 512,
        test_episodes: int = 64,
        frames: int = 30,
        image_size: int = 64,
        simple: bool = False,
        action_noise: float = 0.05,
        object_scale: tuple[float, float] | None = None,
        camera_distance: float | None = None,
        antialias: bool = True,
        pusher_rgb: tuple[float, float, float] | None = None,
        lighting: str = "directional",
        context: int = 2,
        rollout: int = 8,
        curriculum: list[list[int]] | None = None,
        clip_stride: int = 1,
        batch_size: int = 32,
        val_fraction: float = 0.1,
        seed: int = 0,
        cache_dir: str = "data",
        num_workers: int = 0,
        in_memory: bool | None = None,
        h5_path: str | None = None,
        data_dir: str | None = None,
    ) -> None:
        super().__init__()
        cache_dir = renamed_option("data.data_dir", data_dir, "data.cache_dir", cache_dir, "data")
        towel_pick_file = renamed_option(
            "data.h5_path", h5_path, "data.towel_pick_file", towel_pick_file, None
        )
        for name, value, least in (
            ("context", context, 1),
            ("rollout", rollout, 1),
            ("clip_stride", clip_stride, 1),
            ("batch_size", batch_size, 1),
            ("num_workers", num_workers, 0),
            ("seed", seed, 0),
        ):
            if value < least:
                raise ValueError(f"data.{name} must be >= {least}, got {value}")
        if not 0.0 < val_fraction < 1.0:
            raise ValueError(f"data.val_fraction must be in (0, 1), got {val_fraction}")
        if towel_pick_file is None:
            for name, value, least in (
                ("episodes", episodes, 2),
                ("test_episodes", test_episodes, 1),
                ("frames", frames, 1),
                ("image_size", image_size, 1),
            ):
                if value < least:
                    raise ValueError(f"data.{name} must be >= {least}, got {value}")
            if context + rollout > frames:
                raise ValueError(
                    f"data.context + data.rollout = {context} + {rollout} exceeds data.frames = {frames}"
                )
            if max(1, round(val_fraction * episodes)) >= episodes:
                raise ValueError(
                    f"data.val_fraction={val_fraction} of data.episodes={episodes} leaves no training episode"
                )
            if action_noise < 0:
                raise ValueError(f"data.action_noise must be >= 0, got {action_noise}")
            if object_scale is not None and not 0 < object_scale[0] <= object_scale[1]:
                raise ValueError(
                    f"data.object_scale must be [low, high] with 0 < low <= high, got {object_scale}"
                )
            if camera_distance is not None and camera_distance <= 0:
                raise ValueError(f"data.camera_distance must be > 0 metres, got {camera_distance}")
            if pusher_rgb is not None and (
                len(pusher_rgb) != 3 or not all(0.0 <= float(c) <= 1.0 for c in pusher_rgb)
            ):
                raise ValueError(
                    "data.pusher_rgb must be three values in [0, 1] (red, green, blue), "
                    f"got {pusher_rgb}"
                )
            if lighting not in LIGHTINGS:
                raise ValueError(
                    f"data.lighting must be one of {', '.join(LIGHTINGS)}, got {lighting!r}"
                )
        self.curriculum = check_curriculum(curriculum, rollout)
        self.save_hyperparameters(logger=False)
        self.hparams.update(
            cache_dir=cache_dir, towel_pick_file=towel_pick_file, h5_path=None, data_dir=None
        )
        self.clip_length = context + rollout
        if towel_pick_file is None:
            self.scene_settings = PushSceneSettings(
                image_size=image_size,
                simple=simple,
                action_noise=action_noise,
                object_scale=None if object_scale is None else tuple(object_scale),
                camera_distance=camera_distance,
                antialias=antialias,
                pusher_rgb=None if pusher_rgb is None else tuple(float(c) for c in pusher_rgb),
                lighting=lighting,
            )
            self.policy_settings = PushPolicySettings()
            self.cache = FileSetCache(
                Path(cache_dir),
                "video",
                generation_settings(
                    self.scene_settings, self.policy_settings, episodes, test_episodes, frames, seed
                ),
            )
        else:
            self.cache = None
        self.datasets: dict[str, ClipDataset] = {}
        self.split_episodes: dict[str, np.ndarray] = {}

    # -- where the data lives ----------------------------------------------------------------------
    @property
    def h5_file(self) -> Path:
        return (
            Path(self.hparams.towel_pick_file)
            if self.cache is None
            else self.cache.folder / VIDEO_FILE
        )

    @property
    def data_folder(self) -> Path:
        return self.h5_file.parent if self.cache is None else self.cache.folder

    @property
    def fingerprint(self) -> str:
        if self.cache is not None:
            return self.cache.fingerprint
        return f"towel_pick:{self.h5_file.resolve()}"

    def frame_size(self) -> tuple[int, int]:
        """(height, width) of the frames: ``image_size`` when generated, else read from the file
        (its ``train`` split; opening checks the layout)."""
        if self.cache is not None:
            return self.hparams.image_size, self.hparams.image_size
        with TowelPickFile(self.h5_file, required=("train",)) as opened:
            return tuple(opened.split("train").image_shape[:2])

    def frame_source(self) -> str:
        """The setting that decides the frame size, for error messages."""
        if self.cache is not None:
            return f"data.init_args.image_size={self.hparams.image_size}"
        return f"data.init_args.towel_pick_file={self.hparams.towel_pick_file}"

    # -- curriculum --------------------------------------------------------------------------------
    def rollout_length(self, global_step: int) -> int:
        """Frames to roll out at ``global_step`` under the curriculum (``rollout`` without one)."""
        if self.curriculum is None:
            return self.hparams.rollout
        return schedule_value(self.curriculum, global_step)

    # -- preparation -------------------------------------------------------------------------------
    def _generate(self, folder: Path) -> None:
        h = self.hparams
        splits = {
            split: generate_video_episodes(
                self.scene_settings,
                self.policy_settings,
                count,
                h.frames,
                seed=(h.seed, stream),
                desc=f"{split} videos",
            )
            for split, count, stream in (("train", h.episodes, 0), ("test", h.test_episodes, 1))
        }
        write_towel_pick(folder / VIDEO_FILE, splits)

    def _open(self) -> TowelPickFile:
        """Open (and so check) the file; its clips must fit ``context + rollout``."""
        opened = TowelPickFile(self.h5_file)
        for split in ("train", "test"):
            frames = opened.split(split).frames
            if frames < self.clip_length:
                opened.close()
                raise ValueError(
                    f"{self.h5_file}:/{split} has {frames} frames per episode, fewer than "
                    f"data.context + data.rollout = {self.clip_length}"
                )
        return opened

    def prepare_data(self) -> None:
        if self.cache is not None:
            self.cache.ensure(self._generate)
        self._open().close()

    def setup(self, stage: str | None = None) -> None:
        if self.datasets:
            return
        h = self.hparams
        if self.cache is not None:
            try:
                self.cache.verify()
            except CorruptCacheError as err:
                raise CorruptCacheError(
                    f"{err}; run prepare_data() (or `intentlab data video ...`) first"
                ) from err
        with self._open() as opened:
            train, test = opened.split("train"), opened.split("test")
            sources = {
                name: self._source(split) for name, split in (("train", train), ("test", test))
            }
            train_eps, val_eps = split_episodes(train.num_episodes, h.val_fraction, h.seed)
            if len(train_eps) == 0:
                raise ValueError(
                    f"{self.h5_file}: {train.num_episodes} training episodes leave none for training "
                    f"after data.val_fraction={h.val_fraction}"
                )
            frames = {"train": train.frames, "test": test.frames}
            self.split_episodes = {
                "train": train_eps,
                "val": val_eps,
                "test": np.arange(test.num_episodes),
            }
        for name, group in (("train", "train"), ("val", "train"), ("test", "test")):
            clips = clip_index(
                self.split_episodes[name], frames[group], self.clip_length, h.clip_stride
            )
            self.datasets[name] = ClipDataset(sources[group], clips, self.clip_length)

    def _source(self, split) -> InMemoryClips | FileClips:
        in_memory = self.hparams.in_memory
        if in_memory is None:
            in_memory = int(np.prod(split.imgs.shape)) <= IN_MEMORY_LIMIT
        return (
            InMemoryClips(*split.load(), split.load_masks())
            if in_memory
            else FileClips(self.h5_file, split.name)
        )
