"""SE(2) helpers on batched ``[..., 3]`` poses ``[x, y, theta]`` (torch)."""
from __future__ import annotations

import math

import torch


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Wrap angles to [-pi, pi)."""
    return torch.remainder(a + math.pi, 2.0 * math.pi) - math.pi


def se2_inverse_apply(ref: torch.Tensor, poses: torch.Tensor) -> torch.Tensor:
    """Express ``poses`` [..., 3] in the frame of ``ref`` [..., 3] (broadcasting).

    Paper eq. 11: [x^R, y^R, 1]^T = T(ref)^-1 [x, y, 1]^T,  theta^R = theta - theta_ref.
    """
    dx = poses[..., 0] - ref[..., 0]
    dy = poses[..., 1] - ref[..., 1]
    c, s = torch.cos(ref[..., 2]), torch.sin(ref[..., 2])
    xr = c * dx + s * dy
    yr = -s * dx + c * dy
    return torch.stack([xr, yr, wrap_angle(poses[..., 2] - ref[..., 2])], dim=-1)


def se2_apply(pose: torch.Tensor, x: torch.Tensor, y: torch.Tensor):
    """Map local points (x, y) through ``pose`` [..., 3] (broadcasting) into the parent frame."""
    c, s = torch.cos(pose[..., 2]), torch.sin(pose[..., 2])
    return pose[..., 0] + c * x - s * y, pose[..., 1] + s * x + c * y


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Planar yaw -> quaternion (x, y, z, w)."""
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Quaternion (x, y, z, w) -> yaw (rotation about z), robust to non-unit input."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
