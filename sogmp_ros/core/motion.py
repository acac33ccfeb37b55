"""Robot motion compensation k() (paper section 2.3, appendix A.1-A.2).

1. Constant-velocity prediction of the pose at t+n (eq. 10)::

       x_{t+n} = x_t + v_t cos(theta_t) n dt + sigma_x
       y_{t+n} = y_t + v_t sin(theta_t) n dt + sigma_y
       theta_{t+n} = theta_t + w_t n dt + sigma_theta

2. Past poses expressed in the robot's future frame R (eq. 11) and every scan point moved into
   R (eq. 12)::

       [x^z, y^z] = [x^R, y^R] + r [cos(b + theta^R), sin(b + theta^R)]

All functions are batched: poses [B, T, 3], velocities [B, T, 2], ranges [B, T, N].
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from .scan import ScanLayout
from .transforms import se2_inverse_apply, wrap_angle


def predict_pose(pose: torch.Tensor, velocity: torch.Tensor, horizon, dt: float,
                 noise_std=None, generator: torch.Generator | None = None) -> torch.Tensor:
    """Eq. 10. ``pose`` [..., 3], ``velocity`` [..., 2], ``horizon`` int or tensor [...] (steps).

    ``noise_std``: optional (sigma_x, sigma_y, sigma_theta) of additive Gaussian noise.
    """
    n = torch.as_tensor(horizon, dtype=pose.dtype, device=pose.device)
    step = n * dt
    v, w = velocity[..., 0], velocity[..., 1]
    th = pose[..., 2]
    out = torch.stack([pose[..., 0] + v * torch.cos(th) * step,
                       pose[..., 1] + v * torch.sin(th) * step,
                       th + w * step], dim=-1)
    if noise_std is not None:
        sig = torch.as_tensor(noise_std, dtype=pose.dtype, device=pose.device)
        noise = torch.randn(out.shape, generator=generator, dtype=pose.dtype, device="cpu").to(pose.device)
        out = out + noise * sig
    out[..., 2] = wrap_angle(out[..., 2])
    return out


@dataclass
class Compensated:
    """Scans of a window moved into one reference frame."""
    x: torch.Tensor            # [B, T, N] point x in the reference frame (m)
    y: torch.Tensor            # [B, T, N] point y in the reference frame (m)
    valid: torch.Tensor        # [B, T, N] bool: a real hit
    ranges: torch.Tensor       # [B, T, N] ranges, 0 where not valid
    sensor_poses: torch.Tensor  # [B, T, 3] scan origin of each frame in the reference frame
    reference: torch.Tensor    # [B, 3] reference pose (predicted pose at t+n) in the odometry frame


def compensate(ranges: torch.Tensor, layout: ScanLayout, poses: torch.Tensor, velocities: torch.Tensor,
               horizon=0, dt: float = 0.1, compensate: bool = True, noise_std=None,
               generator: torch.Generator | None = None, reference: torch.Tensor | None = None) -> Compensated:
    """k(): ranges [B, T, N] + poses [B, T, 3] + velocities [B, T, 2] -> points in frame R(t+n).

    The newest frame is ``T - 1`` (time t); its pose and velocity give the predicted pose.
    ``reference`` [B, 3] overrides the predicted pose (used to put future scans, with their own
    odometry poses, into the frame a prediction was made in: the training and evaluation targets).
    ``compensate=False`` is the SOGMP_NEMC ablation: every scan stays in its own robot frame
    (reference = the newest pose, sensor poses all zero).

    ``poses`` and ``velocities`` are the odometry's (its child frame, the robot). A lidar mounted
    elsewhere (``layout.mount``) is handled by moving the poses to the lidar after eq. 10 predicted the
    robot's pose: the reference and the grids are then the lidar's frame, where its beams start. A
    ``reference`` passed in is already such a frame (the one an observation returned).
    """
    layout.check(ranges)
    valid = layout.valid(ranges)
    r = torch.where(valid, ranges, torch.zeros((), dtype=ranges.dtype, device=ranges.device))
    b = layout.bearings(device=ranges.device, dtype=ranges.dtype)             # [N], seen from above
    mount = layout.mount
    if compensate:
        if reference is None:
            ref = predict_pose(poses[:, -1], velocities[:, -1], horizon, dt, noise_std, generator)  # [B, 3]
            ref = mount.apply(ref)
        else:
            ref = reference
        rel = se2_inverse_apply(ref[:, None, :], mount.apply(poses))             # [B, T, 3]  eq. 11
    else:
        ref = mount.apply(poses[:, -1]).clone()
        rel = torch.zeros_like(poses)
    ang = b + rel[..., 2:3]                                                     # [B, T, N]
    x = rel[..., 0:1] + r * torch.cos(ang)                                       # eq. 12
    y = rel[..., 1:2] + r * torch.sin(ang)
    return Compensated(x=x, y=y, valid=valid, ranges=r, sensor_poses=rel, reference=ref)
