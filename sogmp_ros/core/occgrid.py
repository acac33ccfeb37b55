"""nav_msgs/OccupancyGrid fields without ROS, with the rules of docs/interfaces.md.

A core grid is indexed ``[i, j]`` (i along the grid frame's x, j along its y). OccupancyGrid data is
row-major with columns along x and rows along y: ``data[row * width + col]``, so
``data = grid.T.ravel()`` with ``width = size_x`` and ``height = size_y``.

``info.origin`` is the pose of the grid's corner (x = x_min, y = y_min in the robot frame) at the
robot pose the grid refers to (the predicted pose at t + horizon*dt), so that the world point of cell
(col, row) is ``origin ∘ ((col + 0.5) * res, (row + 0.5) * res)`` including the origin's yaw.
Values: probabilities as round(100 p) in 0..100; standard deviations as round(200 sigma) clipped
to 0..100 (sigma <= 0.5 for values in [0, 1]).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .grid import DEFAULT_GRID, GridSpec


@dataclass
class GridMessage:
    """The fields of a nav_msgs/OccupancyGrid that the package sets (frame and stamp live in ROS glue)."""
    width: int
    height: int
    resolution: float
    origin_x: float
    origin_y: float
    origin_yaw: float
    data: np.ndarray  # int8 [height * width]

    def cell_to_world(self, col, row):
        """World (x, y) of the centre of cell (col, row), through the origin with its yaw."""
        lx = (np.asarray(col, dtype=np.float64) + 0.5) * self.resolution
        ly = (np.asarray(row, dtype=np.float64) + 0.5) * self.resolution
        c, s = math.cos(self.origin_yaw), math.sin(self.origin_yaw)
        return self.origin_x + c * lx - s * ly, self.origin_y + s * lx + c * ly

    def world_to_cell(self, x, y):
        """(col, row) integer cell of a world point, and whether it lies on the grid."""
        dx = np.asarray(x, dtype=np.float64) - self.origin_x
        dy = np.asarray(y, dtype=np.float64) - self.origin_y
        c, s = math.cos(self.origin_yaw), math.sin(self.origin_yaw)
        col = np.floor((c * dx + s * dy) / self.resolution).astype(np.int64)
        row = np.floor((-s * dx + c * dy) / self.resolution).astype(np.int64)
        inside = (col >= 0) & (col < self.width) & (row >= 0) & (row < self.height)
        return col, row, inside

    def as_grid(self) -> np.ndarray:
        """Back to a core grid [i, j] = [col, row] of int values."""
        return np.asarray(self.data, dtype=np.int16).reshape(self.height, self.width).T


def grid_origin(pose, grid: GridSpec = DEFAULT_GRID) -> tuple[float, float, float]:
    """Odometry-frame pose (x, y, yaw) of the grid corner when the robot is at ``pose`` [x, y, theta]."""
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    return x + c * grid.x_min - s * grid.y_min, y + s * grid.x_min + c * grid.y_min, th


def encode_probability(p) -> np.ndarray:
    """Probabilities [..] in [0, 1] -> int8 0..100 (NaN -> -1, unknown)."""
    p = np.asarray(p, dtype=np.float64)
    out = np.clip(np.rint(100.0 * np.nan_to_num(p, nan=0.0)), 0, 100).astype(np.int8)
    out[np.isnan(p)] = -1
    return out


def encode_std(sigma) -> np.ndarray:
    """Standard deviations -> int8 round(200 sigma) clipped to 0..100."""
    s = np.asarray(sigma, dtype=np.float64)
    out = np.clip(np.rint(200.0 * np.nan_to_num(s, nan=0.0)), 0, 100).astype(np.int8)
    out[np.isnan(s)] = -1
    return out


def to_grid_message(values, pose, grid: GridSpec = DEFAULT_GRID, encoding: str = "probability") -> GridMessage:
    """Core grid values [size_x, size_y] (numpy or torch) at robot ``pose`` -> GridMessage."""
    v = values.detach().cpu().numpy() if hasattr(values, "detach") else np.asarray(values)
    if v.shape != grid.shape:
        raise ValueError(f"grid of shape {v.shape} does not match the grid spec {grid.shape}")
    enc = {"probability": encode_probability, "std": encode_std}[encoding](v)
    ox, oy, oyaw = grid_origin(pose, grid)
    return GridMessage(width=grid.size_x, height=grid.size_y, resolution=grid.resolution,
                       origin_x=ox, origin_y=oy, origin_yaw=oyaw, data=np.ascontiguousarray(enc.T).ravel())


def from_grid_message(msg: GridMessage, encoding: str = "probability") -> np.ndarray:
    """GridMessage -> float grid [i, j] in [0, 1] (probability) or sigma (std); -1 cells become NaN."""
    g = msg.as_grid().astype(np.float64)
    scale = 100.0 if encoding == "probability" else 200.0
    out = g / scale
    out[g < 0] = np.nan
    return out
