"""The HDF5 layout of BAIR towel_pick_30k as the object-centric world-model code reads it.

One file, one group per split (``train``, ``test``), each with two time-major datasets:

    <split>/imgs     [T, N, H, W, 3] uint8     frame t of episode n, RGB
    <split>/actions  [T, N, 4]       float     (dx, dy, dz, grip) taken after frame t

:class:`TowelPickFile` checks the layout when it opens (before any long work) and reads clips on
demand, so a 30k-episode file is never loaded whole; :func:`read_towel_pick` loads one split.
:func:`write_towel_pick` writes the layout atomically (a temporary file in the same folder, then
``os.replace``), chunked one episode per image chunk so that reading a clip touches one chunk.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from datamodules.formats.dataset_cache import atomic_write

SPLITS = ("train", "test")
LAYOUT = (
    "groups 'train' and 'test', each with 'imgs' [T, N, H, W, 3] uint8 and 'actions' [T, N, 4] float "
    "(T frames, N episodes)"
)


class TowelPickFormatError(ValueError):
    """A file (or arrays to be written) does not follow the towel_pick layout."""


def _fail(path, where: str, problem: str, fix: str) -> TowelPickFormatError:
    return TowelPickFormatError(
        f"{path}: {where}: {problem}; {fix} (the towel_pick layout: {LAYOUT})"
    )


def check_split(
    path, split: str, imgs_shape: tuple, imgs_dtype, actions_shape: tuple, actions_dtype
) -> None:
    """Raise :class:`TowelPickFormatError` unless one split's datasets have the layout's shapes and dtypes."""
    imgs, actions = f"/{split}/imgs", f"/{split}/actions"
    if len(imgs_shape) != 5:
        raise _fail(
            path,
            imgs,
            f"has {len(imgs_shape)} dimensions {tuple(imgs_shape)}, expected 5 [T, N, H, W, C]",
            "store frames time-major as [T, N, H, W, 3]",
        )
    if np.dtype(imgs_dtype) != np.uint8:
        raise _fail(
            path,
            imgs,
            f"has dtype {np.dtype(imgs_dtype)}, expected uint8",
            "store pixel values 0..255 as uint8 (e.g. (x * 255).round().astype(np.uint8))",
        )
    if imgs_shape[-1] != 3:
        raise _fail(
            path,
            imgs,
            f"has {imgs_shape[-1]} channels (shape {tuple(imgs_shape)}), expected 3 "
            "(RGB, channels last)",
            "drop the alpha channel or move channels last",
        )
    if len(actions_shape) != 3:
        raise _fail(
            path,
            actions,
            f"has {len(actions_shape)} dimensions {tuple(actions_shape)}, expected 3 [T, N, 4]",
            "store actions time-major as [T, N, 4]",
        )
    if actions_shape[-1] != 4:
        raise _fail(
            path,
            actions,
            f"has last dimension {actions_shape[-1]} (shape {tuple(actions_shape)}), expected 4",
            "store (dx, dy, dz, grip) per frame",
        )
    if np.dtype(actions_dtype).kind != "f":
        raise _fail(
            path,
            actions,
            f"has dtype {np.dtype(actions_dtype)}, expected a float type",
            "store actions as float32",
        )
    for axis, name in ((0, "T (frames)"), (1, "N (episodes)")):
        if imgs_shape[axis] != actions_shape[axis]:
            raise _fail(
                path,
                f"/{split}",
                f"{name} differs: imgs {tuple(imgs_shape)} vs actions {tuple(actions_shape)}",
                "give every frame of every episode one action (time-major, same T and N)",
            )
    if imgs_shape[0] < 1 or imgs_shape[1] < 1:
        raise _fail(
            path,
            f"/{split}",
            f"is empty (imgs {tuple(imgs_shape)})",
            "store at least one frame of one episode",
        )


def check_finite_actions(path, split: str, actions, episodes_per_read: int = 4096) -> None:
    """Raise :class:`TowelPickFormatError` naming the first NaN or infinite action (frame,
    episode, component); read ``episodes_per_read`` episodes at a time, so a large file is never
    loaded whole."""
    t, n = actions.shape[:2]
    for start in range(0, n, episodes_per_read):
        block = np.asarray(actions[:, start : start + episodes_per_read])
        bad = np.argwhere(~np.isfinite(block))
        if len(bad):
            frame, episode, component = (int(v) for v in bad[0])
            count = int((~np.isfinite(block)).sum())
            raise _fail(
                path,
                f"/{split}/actions",
                f"holds {count} NaN or infinite value(s) (first: "
                f"{block[frame, episode, component]} at frame {frame}, episode {start + episode}, "
                f"component {component})",
                "store finite actions (drop or repair those episodes)",
            )


def check_masks(path, split: str, imgs_shape: tuple, masks_shape: tuple, masks_dtype) -> None:
    """The optional ``masks`` dataset: [T, N, H, W] uint8, the frames' T, N, H and W."""
    if tuple(masks_shape) != tuple(imgs_shape[:4]) or np.dtype(masks_dtype) != np.uint8:
        raise _fail(
            path,
            f"/{split}/masks",
            f"has shape {tuple(masks_shape)} and dtype {np.dtype(masks_dtype)}, "
            f"expected {tuple(imgs_shape[:4])} uint8 (one label per pixel of imgs)",
            "store one uint8 label per pixel and frame, or leave masks out",
        )


def write_towel_pick(path: str | Path, splits: Mapping[str, Mapping[str, np.ndarray]]) -> None:
    """Write ``{split: {"imgs": [T, N, H, W, 3] uint8, "actions": [T, N, 4], "masks"?: [T, N, H, W]
    uint8}}`` atomically; actions are stored as float32."""
    import h5py

    path = Path(path)
    for split, arrays in splits.items():
        missing = {"imgs", "actions"} - set(arrays)
        if missing:
            raise _fail(
                path, f"/{split}", f"no {sorted(missing)} given", "pass both 'imgs' and 'actions'"
            )
        imgs, actions = arrays["imgs"], arrays["actions"]
        check_split(path, split, imgs.shape, imgs.dtype, actions.shape, actions.dtype)
        if "masks" in arrays:
            check_masks(path, split, imgs.shape, arrays["masks"].shape, arrays["masks"].dtype)
    path.parent.mkdir(parents=True, exist_ok=True)

    def write_layout(handle) -> None:
        with h5py.File(handle, "w") as f:
            for split, arrays in splits.items():
                imgs, actions = (
                    np.ascontiguousarray(arrays["imgs"]),
                    np.asarray(arrays["actions"], dtype=np.float32),
                )
                group = f.create_group(split)
                t, n = imgs.shape[:2]
                group.create_dataset("imgs", data=imgs, chunks=(t, 1, *imgs.shape[2:]))
                group.create_dataset("actions", data=actions, chunks=(t, min(n, 1024), 4))
                if "masks" in arrays:
                    group.create_dataset(
                        "masks",
                        data=np.ascontiguousarray(arrays["masks"]),
                        chunks=(t, 1, *imgs.shape[2:4]),
                    )

    atomic_write(path, write_layout, mode="w+b")


class TowelPickSplit:
    """One split of an open file; reads on demand."""

    def __init__(self, path: Path, name: str, group) -> None:
        self.path, self.name = path, name
        self.imgs, self.actions = group["imgs"], group["actions"]
        # ground truth, generated data only
        self.masks = group["masks"] if "masks" in group else None
        self.frames, self.num_episodes = self.imgs.shape[:2]
        self.image_shape = tuple(self.imgs.shape[2:])  # (H, W, 3)

    def clip(self, episode: int, start: int, length: int) -> tuple[np.ndarray, np.ndarray]:
        """Frames ``[start, start + length)`` of one episode: imgs [L, H, W, 3] uint8, actions [L, 4] float32."""
        if not (
            0 <= episode < self.num_episodes
            and 0 <= start
            and length >= 1
            and start + length <= self.frames
        ):
            raise IndexError(
                f"{self.path}:/{self.name}: clip (episode {episode}, frames {start}..{start + length - 1}) "
                f"outside {self.num_episodes} episodes of {self.frames} frames"
            )
        window = slice(start, start + length)
        return self.imgs[window, episode], self.actions[window, episode].astype(np.float32)

    def clip_masks(self, episode: int, start: int, length: int) -> np.ndarray:
        """Ground-truth masks [L, H, W] uint8 of the same frames as :meth:`clip` (``masks`` required)."""
        return self.masks[start : start + length, episode]

    def load(self) -> tuple[np.ndarray, np.ndarray]:
        """The whole split: imgs [T, N, H, W, 3] uint8, actions [T, N, 4] float32."""
        return self.imgs[()], self.actions[()].astype(np.float32)

    def load_masks(self) -> np.ndarray | None:
        """The whole split's ground-truth masks [T, N, H, W] uint8, or None without them."""
        return None if self.masks is None else self.masks[()]


class TowelPickFile:
    """An open towel_pick HDF5 file whose ``required`` splits are checked on opening.

    ``TowelPickFile(path).split("train").clip(episode, start, length)``; use as a context manager or
    :meth:`close` it.
    """

    def __init__(self, path: str | Path, required: Iterable[str] = SPLITS) -> None:
        import h5py

        self.path = Path(path)
        self._finite_checked: set[str] = set()
        if not self.path.is_file():
            raise FileNotFoundError(
                f"{self.path}: no such file (expected an HDF5 file in the towel_pick layout: {LAYOUT})"
            )
        try:
            self._file = h5py.File(self.path, "r")
        except OSError as err:
            raise _fail(
                self.path, "/", f"not a readable HDF5 file ({err})", "pass an HDF5 file"
            ) from err
        try:
            for split in required:
                self._check(split)
        except BaseException:
            self._file.close()
            raise

    def _check(self, split: str) -> None:
        import h5py

        group = self._file.get(split)
        if not isinstance(group, h5py.Group):
            present = sorted(self._file.keys())
            raise _fail(
                self.path,
                f"/{split}",
                f"group missing (the file has {present})",
                f"add a '{split}' group with 'imgs' and 'actions'",
            )
        for name in ("imgs", "actions"):
            if not isinstance(group.get(name), h5py.Dataset):
                raise _fail(
                    self.path,
                    f"/{split}/{name}",
                    f"dataset missing (the group has {sorted(group.keys())})",
                    f"add '{name}' to the '{split}' group",
                )
        imgs, actions = group["imgs"], group["actions"]
        check_split(self.path, split, imgs.shape, imgs.dtype, actions.shape, actions.dtype)
        if "masks" in group:
            if not isinstance(group["masks"], h5py.Dataset):
                raise _fail(
                    self.path,
                    f"/{split}/masks",
                    "is not a dataset",
                    "store masks as a dataset or leave it out",
                )
            check_masks(self.path, split, imgs.shape, group["masks"].shape, group["masks"].dtype)
        if split not in self._finite_checked:
            check_finite_actions(self.path, split, actions)
            self._finite_checked.add(split)

    def split(self, name: str) -> TowelPickSplit:
        self._check(name)
        return TowelPickSplit(self.path, name, self._file[name])

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> TowelPickFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_towel_pick(path: str | Path, split: str) -> tuple[np.ndarray, np.ndarray]:
    """Load one split whole: imgs [T, N, H, W, 3] uint8, actions [T, N, 4] float32."""
    with TowelPickFile(path, required=(split,)) as f:
        return f.split(split).load()
