"""Planar rigid transforms (SE(2)) on numpy float64 poses ``[x, y, yaw]``, for the per-frame bookkeeping of the
stream (core/stream.py) and of scan matching (core/scanmatch.py). The batched torch versions that move whole
windows of grids are in core/transforms.py.

Conventions: a pose is the child frame in the parent frame; angles are wrapped to [-pi, pi).

    compose(a, b)      a (+) b      b given in a's frame -> the parent frame
    relative(a, b)     a^-1 (+) b   b in a's frame
    to_frame(a, p)     points p [K, 2] in the parent frame -> a's frame
    from_frame(a, p)   points p [K, 2] in a's frame -> the parent frame
    extrapolate(p, (v, w), dt)      constant forward speed v and turn rate w for dt seconds (paper Eq. 10)
"""
from __future__ import annotations

import math

import numpy as np


def wrap(a):
    """Angle(s) wrapped to [-pi, pi), in the dtype of ``a`` (a 0-d float64 array for a Python number). The one
    numpy angle wrap of the project: the stream, scan matching, the simulator's robots and the DWA planner."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SE(2) a (+) b: pose b given in a's frame -> the parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], float(wrap(a[2] + b[2]))])


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 (+) b: pose b in a's frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, float(wrap(b[2] - a[2]))])


def to_frame(pose: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points p [K, 2] in the parent frame -> the frame of ``pose`` [K, 2]."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = p[:, 0] - pose[0], p[:, 1] - pose[1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], 1)


def from_frame(pose: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points p [K, 2] in the frame of ``pose`` -> the parent frame [K, 2]."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.stack([pose[0] + c * p[:, 0] - s * p[:, 1], pose[1] + s * p[:, 0] + c * p[:, 1]], 1)


def extrapolate(pose: np.ndarray, twist, delta: float) -> np.ndarray:
    """Paper Eq. 10 over ``delta`` seconds (negative: backwards): constant (v, w) from ``pose``, the position
    moved along the current heading (first order, as the paper writes it)."""
    v, w = twist
    return np.array([pose[0] + v * math.cos(pose[2]) * delta, pose[1] + v * math.sin(pose[2]) * delta,
                     float(wrap(pose[2] + w * delta))])
