"""Dataset directories (docs/interfaces.md), the public OGM-datasets layout, windows and splits.

Native layout (written by ``sogmp sim`` / ``sogmp extract``)::

    DIR/meta.json        angle_min, angle_increment, num_beams, range_max, dt, robot, scenario,
                         source, episodes {id: length}, splits {train|val|test: [episode ids]}
    DIR/scans.npy        float32 [N, beams]   ranges, invalid returns = inf
    DIR/poses.npy        float32 [N, 3]       x, y, theta (odometry frame)
    DIR/velocities.npy   float32 [N, 2]       v, w (robot frame)
    DIR/stamps.npy       float64 [N]          seconds
    DIR/episodes.npy     int32   [N]          episode id; a window never crosses an id change
    DIR/pedestrians.npy  float32 [N, K, 2]    optional: ground-truth pedestrian positions (sim)

All arrays are opened with ``np.load(mmap_mode='r')``.

Public OGM-datasets layout (Xie & Dames, Zenodo 10.5281/zenodo.7051560; read by
TempleRAIL/SOGMP ``scripts/model.py::VaeTestDataset``)::

    OGM-Turtlebot2/{train,val,test}/scans/{train,val,test}.txt    one file name per line
    OGM-Turtlebot2/{train,val,test}/scans/*.npy                   [1080] per frame
    OGM-Turtlebot2/{train,val,test}/positions/*.npy               [3]  x, y, theta
    OGM-Turtlebot2/{train,val,test}/velocities/*.npy              [2]  v, w

Assumptions (documented, from that reference code): each folder has its own ``<split>.txt``
listing file names relative to the folder (a name that does not resolve there is tried relative
to the split directory); lines without ``.npy`` are ignored; frames are consecutive in list order
(one continuous sequence per split: one episode); beams are ``linspace(-135, 135 deg, 1080)``, so
``angle_increment = 270 deg / 1079``; the range limit is 30 m, and NaN, inf and values >= 30 m are
invalid (the reference code maps them to 20 m; here they become inf). No stamps are stored:
``k * 0.1`` s is assumed. ``load_dataset`` accepts the dataset root (with train/val/test
subfolders: episodes 0/1/2 and the matching splits) or one split folder.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ARRAYS = {  # name -> dtype (shapes in the module docstring)
    "scans": np.float32,
    "poses": np.float32,
    "velocities": np.float32,
    "stamps": np.float64,
    "episodes": np.int32,
}
OPTIONAL_ARRAYS = {"pedestrians": np.float32}
SPLITS = ("train", "val", "test")
#: The paper's split of OGM-Turtlebot2: 67,000 / 10,891 / 17,000 of 94,891 tuples.
PAPER_SPLIT = (67000 / 94891, 10891 / 94891, 17000 / 94891)
WINDOW = 20  # 10 observed + 10 future frames

OGM_ANGLE_MIN = -np.deg2rad(135.0)
OGM_NUM_BEAMS = 1080
OGM_ANGLE_INCREMENT = np.deg2rad(270.0) / (OGM_NUM_BEAMS - 1)
OGM_RANGE_MAX = 30.0


class DatasetError(ValueError):
    """A dataset directory is missing, incomplete or inconsistent (message names the file)."""


@dataclass
class FrameData:
    """A dataset in memory (or memory-mapped): arrays of N frames plus meta.json content."""

    scans: np.ndarray  # float32 [N, B]
    poses: np.ndarray  # float32 [N, 3]
    velocities: np.ndarray  # float32 [N, 2]
    stamps: np.ndarray  # float64 [N]
    episodes: np.ndarray  # int32 [N]
    meta: dict
    path: Path | None = None
    extras: dict = field(default_factory=dict)  # e.g. "pedestrians" [N, K, 2]

    def __len__(self) -> int:
        return int(self.scans.shape[0])

    @property
    def num_beams(self) -> int:
        return int(self.scans.shape[1])

    @property
    def angles(self) -> np.ndarray:
        """Beam angles (rad) [B] from meta.json."""
        return self.meta["angle_min"] + np.arange(self.num_beams) * self.meta["angle_increment"]

    def split_episodes(self, split: str) -> list[int]:
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r} (choose from {', '.join(SPLITS)})")
        splits = self.meta.get("splits")
        if not splits:
            splits = split_episodes(self.episodes)
        return [int(e) for e in splits.get(split, [])]


# ----------------------------------------------------------------------------------------------
# windows and splits
# ----------------------------------------------------------------------------------------------


def split_episodes(episodes: np.ndarray, fractions: tuple[float, float, float] = PAPER_SPLIT) -> dict[str, list[int]]:
    """Assign whole episodes to train/val/test, in order of first appearance, by cumulative frames.

    An episode goes to the split in which its middle frame's cumulative position falls, so the
    frame counts approximate ``fractions`` and no window can leak across splits. With at least
    three episodes every split with a positive fraction gets at least one (``(0, 0, 1)``: all test).
    """
    episodes = np.asarray(episodes)
    ids, first, counts = np.unique(episodes, return_index=True, return_counts=True)
    order = np.argsort(first)
    ids, counts = ids[order], counts[order]
    frac = np.asarray(fractions, dtype=np.float64)
    frac = frac / frac.sum()
    middle = (np.cumsum(counts) - counts / 2) / max(int(counts.sum()), 1)
    bounds = np.cumsum(frac)[:-1]
    which = np.searchsorted(bounds, middle, side="right")  # 0 train, 1 val, 2 test
    if len(ids) >= 3:  # make sure no split with a positive fraction is empty
        for s in (2, 1):
            if frac[s] > 0 and not (which == s).any():
                which[len(ids) - (3 - s)] = s
    return {name: [int(e) for e in ids[which == k]] for k, name in enumerate(SPLITS)}


def window_starts(episodes: np.ndarray, length: int = WINDOW, stride: int = 1,
                  allowed: list[int] | np.ndarray | None = None) -> np.ndarray:
    """Start indices s (int64 [W]) of windows s..s+length-1 that lie inside one episode run.

    A run is a maximal block of consecutive frames with the same episode id (an id that reappears
    later starts a new run). ``allowed``: keep only windows of these episode ids.
    """
    episodes = np.asarray(episodes)
    n = len(episodes)
    if n < length:
        return np.zeros(0, dtype=np.int64)
    run = np.concatenate([[0], np.cumsum(episodes[1:] != episodes[:-1])])  # run id per frame
    s = np.arange(0, n - length + 1, dtype=np.int64)
    ok = run[s] == run[s + length - 1]
    if allowed is not None:
        ok &= np.isin(episodes[s], np.asarray(list(allowed)))
    s = s[ok]
    if stride > 1:  # stride within each run, counted from the run's start
        run_start = np.flatnonzero(np.concatenate([[True], episodes[1:] != episodes[:-1]]))
        offset = s - run_start[run[s]]
        s = s[offset % stride == 0]
    return s


# ----------------------------------------------------------------------------------------------
# native writer / reader
# ----------------------------------------------------------------------------------------------


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


class DatasetWriter:
    """Write a dataset directory incrementally into preallocated ``open_memmap`` arrays.

    ``meta`` must contain ``angle_min``, ``angle_increment`` (rad) and ``range_max``; ``num_beams``,
    ``num_frames``, ``episodes`` and ``splits`` are filled in by :meth:`close`. Memory stays bounded
    (only the memmaps' dirty pages). Use as a context manager; an exception leaves no meta.json.
    """

    def __init__(self, path: str | os.PathLike, num_frames: int, num_beams: int, meta: dict,
                 num_peds: int | None = None, overwrite: bool = False,
                 split_fractions: tuple[float, float, float] = PAPER_SPLIT):
        from numpy.lib.format import open_memmap

        for key in ("angle_min", "angle_increment", "range_max"):
            if key not in meta:
                raise ValueError(f"dataset meta needs {key!r}")
        self.path = Path(path)
        if self.path.exists() and any(self.path.iterdir()) and not overwrite:
            raise DatasetError(f"{self.path}: output directory exists and is not empty (use overwrite)")
        self.path.mkdir(parents=True, exist_ok=True)
        (self.path / "meta.json").unlink(missing_ok=True)
        self.meta = dict(meta)
        self.num_frames = int(num_frames)
        self.split_fractions = split_fractions
        shapes = {"scans": (num_frames, num_beams), "poses": (num_frames, 3), "velocities": (num_frames, 2),
                  "stamps": (num_frames,), "episodes": (num_frames,)}
        if num_peds is not None:
            shapes["pedestrians"] = (num_frames, int(num_peds), 2)
        self.arrays = {}
        for name, shape in shapes.items():
            dtype = ARRAYS.get(name, OPTIONAL_ARRAYS.get(name))
            self.arrays[name] = open_memmap(self.path / f"{name}.npy", mode="w+", dtype=dtype, shape=shape)
        self.n = 0

    def write(self, **arrays: np.ndarray) -> None:
        """Append a block of frames: scans [n, B], poses [n, 3], velocities [n, 2], stamps [n],
        episodes [n] (and pedestrians [n, K, 2] if the writer has them)."""
        missing = [k for k in self.arrays if k not in arrays]
        if missing:
            raise ValueError(f"dataset write is missing {', '.join(missing)}")
        n = len(arrays["scans"])
        if self.n + n > self.num_frames:
            raise ValueError(f"{self.path}: writing {self.n + n} frames into a dataset of {self.num_frames}")
        for name, dst in self.arrays.items():
            src = np.asarray(arrays[name])
            if len(src) != n:
                raise ValueError(f"dataset write: {name} has {len(src)} frames, scans has {n}")
            dst[self.n:self.n + n] = src
        self.n += n

    def append(self, scan, pose, velocity, stamp, episode, pedestrians=None) -> None:
        """Append one frame."""
        block = {"scans": np.asarray(scan)[None], "poses": np.asarray(pose)[None],
                 "velocities": np.asarray(velocity)[None], "stamps": np.array([stamp]),
                 "episodes": np.array([episode])}
        if "pedestrians" in self.arrays:
            block["pedestrians"] = np.asarray(pedestrians)[None]
        self.write(**block)

    def close(self) -> Path:
        if self.n != self.num_frames:
            raise DatasetError(f"{self.path}: {self.n} of {self.num_frames} frames written")
        for a in self.arrays.values():
            a.flush()
        episodes = np.asarray(self.arrays["episodes"])
        ids, counts = np.unique(episodes, return_counts=True)
        meta = dict(self.meta)
        meta.update(num_frames=self.num_frames, num_beams=int(self.arrays["scans"].shape[1]),
                    episodes={str(int(i)): int(c) for i, c in zip(ids, counts)},
                    splits=split_episodes(episodes, self.split_fractions))
        self.arrays.clear()
        with open(self.path / "meta.json", "w") as f:
            json.dump(meta, f, indent=1, sort_keys=True, default=_json_default)
            f.write("\n")
        return self.path

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.arrays.clear()


def write_dataset(path, scans, poses, velocities, stamps, episodes, meta: dict, pedestrians=None,
                  overwrite: bool = False, split_fractions=PAPER_SPLIT) -> Path:
    """Write whole arrays as a dataset directory (see :class:`DatasetWriter`)."""
    scans = np.asarray(scans)
    w = DatasetWriter(path, len(scans), scans.shape[1], meta,
                      None if pedestrians is None else np.asarray(pedestrians).shape[1],
                      overwrite=overwrite, split_fractions=split_fractions)
    block = dict(scans=scans, poses=poses, velocities=velocities, stamps=stamps, episodes=episodes)
    if pedestrians is not None:
        block["pedestrians"] = pedestrians
    w.write(**block)
    return w.close()


def _load_native(path: Path, mmap: bool) -> FrameData:
    try:
        meta = json.loads((path / "meta.json").read_text())
    except json.JSONDecodeError as e:
        raise DatasetError(f"{path / 'meta.json'}: not valid JSON ({e})") from None
    arrays = {}
    mode = "r" if mmap else None
    for name, dtype in {**ARRAYS, **OPTIONAL_ARRAYS}.items():
        f = path / f"{name}.npy"
        if not f.exists():
            if name in OPTIONAL_ARRAYS:
                continue
            raise DatasetError(f"{f}: missing (a dataset directory needs {', '.join(ARRAYS)}.npy)")
        try:
            a = np.load(f, mmap_mode=mode, allow_pickle=False)
        except Exception as e:  # truncated header, wrong format, ...
            raise DatasetError(f"{f}: cannot read ({e})") from None
        if a.dtype != dtype:
            raise DatasetError(f"{f}: dtype {a.dtype}, expected {np.dtype(dtype)}")
        arrays[name] = a
    n = len(arrays["scans"])
    expect = {"scans": 2, "poses": 2, "velocities": 2, "stamps": 1, "episodes": 1, "pedestrians": 3}
    for name, a in arrays.items():
        if a.ndim != expect[name] or len(a) != n:
            raise DatasetError(f"{path / (name + '.npy')}: shape {a.shape} does not match scans.npy {arrays['scans'].shape}")
    if arrays["poses"].shape[1] != 3 or arrays["velocities"].shape[1] != 2:
        raise DatasetError(f"{path}: poses must be [N, 3] and velocities [N, 2]")
    for key in ("angle_min", "angle_increment"):
        if key not in meta:
            raise DatasetError(f"{path / 'meta.json'}: missing {key!r}")
    if int(meta.get("num_beams", arrays["scans"].shape[1])) != arrays["scans"].shape[1]:
        raise DatasetError(f"{path / 'meta.json'}: num_beams {meta['num_beams']} but scans.npy has "
                           f"{arrays['scans'].shape[1]} beams")
    extras = {k: arrays.pop(k) for k in list(arrays) if k in OPTIONAL_ARRAYS}
    return FrameData(meta=meta, path=path, extras=extras, **arrays)


# ----------------------------------------------------------------------------------------------
# OGM-datasets layout
# ----------------------------------------------------------------------------------------------


def _ogm_list(folder: Path, split: str) -> list[Path]:
    txt = folder / f"{split}.txt"
    names = [ln.strip() for ln in txt.read_text().splitlines() if ".npy" in ln]
    out = []
    for name in names:
        f = folder / name
        if not f.exists() and (folder.parent / name).exists():
            f = folder.parent / name
        out.append(f)
    return out


def _ogm_split_name(split_dir: Path) -> str:
    scans = split_dir / "scans"
    cands = [s for s in (split_dir.name, *SPLITS, "dev") if (scans / f"{s}.txt").exists()]
    if not cands:
        raise DatasetError(f"{scans}: no train.txt / val.txt / test.txt listing the frames")
    return cands[0]


def _load_ogm_split(split_dir: Path, progress: bool = False) -> FrameData:
    split = _ogm_split_name(split_dir)
    lists = {}
    for folder in ("scans", "positions", "velocities"):
        txt = split_dir / folder / f"{split}.txt"
        if not txt.exists():
            raise DatasetError(f"{txt}: missing (OGM-datasets layout needs scans/, positions/, velocities/)")
        lists[folder] = _ogm_list(split_dir / folder, split)
    n = len(lists["scans"])
    if n == 0:
        raise DatasetError(f"{split_dir / 'scans' / (split + '.txt')}: lists no .npy files")
    for folder in ("positions", "velocities"):
        if len(lists[folder]) != n:
            raise DatasetError(f"{split_dir / folder / (split + '.txt')}: {len(lists[folder])} files, "
                               f"scans lists {n}")

    def load(f: Path, size: int | None):
        try:
            a = np.load(f, allow_pickle=False)
        except FileNotFoundError:
            raise DatasetError(f"{f}: listed but missing") from None
        except Exception as e:
            raise DatasetError(f"{f}: cannot read ({e})") from None
        a = np.asarray(a, dtype=np.float64).reshape(-1)
        if size is not None and a.size != size:
            raise DatasetError(f"{f}: {a.size} values, expected {size}")
        return a

    first = load(lists["scans"][0], None)
    beams = first.size
    scans = np.empty((n, beams), dtype=np.float32)
    poses = np.empty((n, 3), dtype=np.float32)
    vels = np.empty((n, 2), dtype=np.float32)
    it = range(n)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"reading {split_dir}", unit="frame")
    for k in it:  # per-file I/O; the public layout stores one small .npy per frame
        scans[k] = load(lists["scans"][k], beams)
        poses[k] = load(lists["positions"][k], 3)
        vels[k] = load(lists["velocities"][k], 2)
    scans[~(np.isfinite(scans) & (scans < OGM_RANGE_MAX))] = np.inf
    meta = {"source": "OGM-datasets", "path": str(split_dir), "num_beams": beams,
            "angle_min": float(OGM_ANGLE_MIN),
            "angle_increment": float(np.deg2rad(270.0) / (beams - 1)),
            "range_max": OGM_RANGE_MAX, "dt": 0.1, "split_name": split}
    return FrameData(scans=scans, poses=poses, velocities=vels, stamps=np.arange(n, dtype=np.float64) * 0.1,
                     episodes=np.zeros(n, dtype=np.int32), meta=meta, path=split_dir)


def is_ogm_layout(path: str | os.PathLike) -> bool:
    p = Path(path)
    return (p / "scans").is_dir() or any((p / s / "scans").is_dir() for s in SPLITS)


def read_ogm_layout(path: str | os.PathLike, progress: bool = False) -> FrameData:
    """Read the public OGM-datasets layout (a root with train/val/test, or one split folder)."""
    root = Path(path)
    if (root / "scans").is_dir():
        return _load_ogm_split(root, progress)
    parts = [(s, root / s) for s in SPLITS if (root / s / "scans").is_dir()]
    if not parts:
        raise DatasetError(f"{root}: not an OGM-datasets folder (no scans/ or train|val|test/scans/)")
    datas = [(s, _load_ogm_split(d, progress)) for s, d in parts]
    beams = {d.num_beams for _, d in datas}
    if len(beams) != 1:
        raise DatasetError(f"{root}: splits have different beam counts {sorted(beams)}")
    t0, stamps = 0.0, []
    for _, d in datas:
        stamps.append(d.stamps + t0)
        t0 = stamps[-1][-1] + 1.0
    meta = dict(datas[0][1].meta)
    meta.update(path=str(root), splits={s: [k] for k, (s, _) in enumerate(datas)})
    meta.pop("split_name", None)
    return FrameData(scans=np.concatenate([d.scans for _, d in datas]),
                     poses=np.concatenate([d.poses for _, d in datas]),
                     velocities=np.concatenate([d.velocities for _, d in datas]),
                     stamps=np.concatenate(stamps),
                     episodes=np.concatenate([np.full(len(d), k, dtype=np.int32) for k, (_, d) in enumerate(datas)]),
                     meta=meta, path=root)


def expand_collections(paths) -> list[tuple[Path, int]]:
    """Dataset directories, with each collection (``collection.json``, written by ``sogmp sim``
    with a profile drawn per episode) replaced by its parts: [(dataset dir, index of the given path)]."""
    out = []
    for k, p in enumerate(paths):
        p = Path(p)
        info = p / "collection.json"
        if info.exists():
            try:
                parts = [part["name"] for part in json.loads(info.read_text())["parts"]]
            except (ValueError, KeyError, TypeError) as e:
                raise DatasetError(f"{info}: not a dataset collection ({e})") from None
            if not parts:
                raise DatasetError(f"{info}: the collection lists no datasets")
            out += [(p / name, k) for name in parts]
        else:
            out.append((p, k))
    return out


def load_dataset(path: str | os.PathLike, mmap: bool = True, progress: bool = False) -> FrameData:
    """Open a dataset directory: native (meta.json + .npy, memory-mapped) or OGM-datasets layout."""
    p = Path(path)
    if not p.exists():
        raise DatasetError(f"{p}: dataset directory not found")
    if not p.is_dir():
        raise DatasetError(f"{p}: not a directory")
    if (p / "meta.json").exists():
        return _load_native(p, mmap)
    if is_ogm_layout(p):
        return read_ogm_layout(p, progress)
    raise DatasetError(f"{p}: neither a dataset directory (meta.json) nor the OGM-datasets layout")


# ----------------------------------------------------------------------------------------------
# torch window dataset (torch imported lazily)
# ----------------------------------------------------------------------------------------------


class WindowIndex:
    """Windows of ``length`` consecutive frames of one episode; numpy only.

    ``split``: None (all episodes) or train/val/test (episodes from meta.json, or
    :func:`split_episodes`). ``window(i)`` -> dict of float32 numpy arrays
    scans [L, B], poses [L, 3], velocities [L, 2]; ``batch(idx)`` -> the same with a leading [n].
    """

    def __init__(self, data: FrameData | str | os.PathLike, split: str | None = None, length: int = WINDOW,
                 stride: int = 1):
        self.data = data if isinstance(data, FrameData) else load_dataset(data)
        allowed = None if split is None else self.data.split_episodes(split)
        self.split = split
        self.length = int(length)
        self.starts = window_starts(self.data.episodes, self.length, stride, allowed)
        self._offsets = np.arange(self.length)

    def __len__(self) -> int:
        return int(len(self.starts))

    def window(self, i: int) -> dict[str, np.ndarray]:
        if not -len(self) <= i < len(self):
            raise IndexError(f"window {i} out of range ({len(self)} windows)")
        s = int(self.starts[i])
        d = self.data
        return {"scans": np.array(d.scans[s:s + self.length], dtype=np.float32),
                "poses": np.array(d.poses[s:s + self.length], dtype=np.float32),
                "velocities": np.array(d.velocities[s:s + self.length], dtype=np.float32)}

    def batch(self, indices) -> dict[str, np.ndarray]:
        rows = self.starts[np.asarray(indices)][:, None] + self._offsets  # [n, L]
        d = self.data
        return {"scans": np.asarray(d.scans[rows.ravel()], dtype=np.float32).reshape(rows.shape + (-1,)),
                "poses": np.asarray(d.poses[rows.ravel()], dtype=np.float32).reshape(rows.shape + (3,)),
                "velocities": np.asarray(d.velocities[rows.ravel()], dtype=np.float32).reshape(rows.shape + (2,))}


_WINDOW_DATASET = None


def _make_window_dataset():
    import torch

    class WindowDataset(WindowIndex, torch.utils.data.Dataset):
        """torch Dataset of 20-frame windows: dict of float32 tensors scans [20, B], poses [20, 3],
        velocities [20, 2] (raw odometry poses; invalid ranges stay inf). See :class:`WindowIndex`."""

        def __getitem__(self, i):
            return {k: torch.from_numpy(v) for k, v in self.window(int(i)).items()}

        def get_batch(self, indices):
            """Stacked windows [n, 20, ...] as tensors (faster than collating n items)."""
            return {k: torch.from_numpy(v) for k, v in self.batch(indices).items()}

    WindowDataset.__module__ = __name__
    return WindowDataset


def __getattr__(name):  # lazy: importing this module does not import torch
    global _WINDOW_DATASET
    if name == "WindowDataset":
        if _WINDOW_DATASET is None:
            _WINDOW_DATASET = _make_window_dataset()
            globals()["WindowDataset"] = _WINDOW_DATASET
        return _WINDOW_DATASET
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
