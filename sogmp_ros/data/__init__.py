"""Datasets and bags (issue 3).

- :mod:`.dataset`: the dataset directory of docs/interfaces.md (write/read, memory-mapped), the public
  OGM-datasets layout, episode-safe windows and splits, and the torch ``WindowDataset``
  (torch is imported only when ``WindowDataset`` is first used).
- :mod:`.bags`: write a simulator run as a ROS 1 / ROS 2 (sqlite3, mcap) bag with rosbags, and
  ``iter_scan_odom`` to read LaserScan + Odometry back from any bag (imported on demand).
"""
from .dataset import (
    PAPER_SPLIT,
    WINDOW,
    DatasetError,
    DatasetWriter,
    FrameData,
    WindowIndex,
    load_dataset,
    read_ogm_layout,
    split_episodes,
    window_starts,
    write_dataset,
)

__all__ = [
    "PAPER_SPLIT",
    "WINDOW",
    "DatasetError",
    "DatasetWriter",
    "FrameData",
    "WindowDataset",
    "WindowIndex",
    "load_dataset",
    "read_ogm_layout",
    "split_episodes",
    "window_starts",
    "write_dataset",
]


def __getattr__(name):  # WindowDataset needs torch: resolve lazily
    if name == "WindowDataset":
        from . import dataset

        return dataset.WindowDataset
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
