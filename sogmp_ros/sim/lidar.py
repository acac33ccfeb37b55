"""Vectorised 2D lidar: ray casting against wall segments and circles (pedestrian legs/bodies).

Beam layout follows ``sensor_msgs/LaserScan``: beam k has angle ``angle_min + k * angle_increment``
in the sensor frame (x forward, y left, counter-clockwise). The default is a Hokuyo UTM-30LX as
used in the paper: 1080 beams spread evenly over [-135, +135] degrees *inclusive* (the OGM-datasets
convention, ``np.linspace(-135deg, 135deg, 1080)``), 0.1-30 m, 1 cm Gaussian range noise. A full
360 degree field of view uses ``angle_increment = 2 pi / n`` instead (no duplicated beam).

Returns: the range of the nearest hit plus N(0, noise_std^2); beams with no hit, or whose noisy
range falls outside [range_min, range_max], are ``inf`` (REP 117 "no return"): a short-range lidar
does not see what is beyond ``range_max``. ``invalid_rate`` drops that fraction of the returns at
random (dark or shiny surfaces, the sensor's error codes); ``stamp_jitter`` (s, std) is the noise of
the scan's header stamp (used by the simulator's recorded stamps, not by the ray casting);
``dark_range`` is how far the sensor still sees a dark, low-reflectivity surface (the simulator marks
a fraction of the walls dark per episode): beyond it such a wall returns nothing, so a weak lidar's
scans have long runs of missing beams, as real ones do. Named devices: :mod:`.profiles`.

Ray p + t d (|d| = 1) against segment a + u e, e = b - a (q = a - p, x = 2D cross product):

    t = (q x e) / (d x e),   u = (q x d) / (d x e),   hit iff t > 0 and 0 <= u <= 1.

Ray against circle (c, r), f = c - p:

    t = f.d - sqrt(r^2 - |f|^2 + (f.d)^2),   hit iff the root is real and t > 0.

Everything is broadcast over [frames F, beams B, primitives S or C]; no Python loops over beams.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LidarConfig:
    num_beams: int = 1080
    fov_deg: float = 270.0
    range_min: float = 0.1
    range_max: float = 30.0
    noise_std: float = 0.01  # m, Gaussian range noise
    rate_hz: float = 10.0
    invalid_rate: float = 0.0  # fraction of returns dropped at random
    stamp_jitter: float = 0.0  # s, std of the recorded scan stamp
    dark_range: float = float("inf")  # m: a dark (low-reflectivity) wall returns only up to this range
    name: str = ""  # the device profile it came from, if any

    def __post_init__(self):
        if self.num_beams < 2:
            raise ValueError(f"lidar needs at least 2 beams, got {self.num_beams}")
        if not 0 < self.fov_deg <= 360:
            raise ValueError(f"lidar field of view must be in (0, 360] degrees, got {self.fov_deg}")
        if not 0 <= self.range_min < self.range_max:
            raise ValueError(f"lidar needs 0 <= range_min < range_max, got {self.range_min}, {self.range_max}")
        if not 0 <= self.invalid_rate < 1:
            raise ValueError(f"lidar invalid_rate must be in [0, 1), got {self.invalid_rate}")
        if not 0 <= self.stamp_jitter < 0.5 / self.rate_hz:
            raise ValueError(f"lidar stamp_jitter must be in [0, half the scan period), got {self.stamp_jitter}")

    @property
    def full_circle(self) -> bool:
        return self.fov_deg >= 360.0

    @property
    def angle_min(self) -> float:
        return -np.pi if self.full_circle else -np.deg2rad(self.fov_deg) / 2

    @property
    def angle_increment(self) -> float:
        if self.full_circle:
            return 2 * np.pi / self.num_beams
        return np.deg2rad(self.fov_deg) / (self.num_beams - 1)

    @property
    def angle_max(self) -> float:
        return self.angle_min + (self.num_beams - 1) * self.angle_increment

    @property
    def angles(self) -> np.ndarray:
        """Beam angles in the sensor frame, float64 [B]."""
        return self.angle_min + np.arange(self.num_beams) * self.angle_increment

    def to_dict(self) -> dict:
        """The LaserScan-style description stored in meta.json and bags."""
        return {"num_beams": self.num_beams, "angle_min": float(self.angle_min),
                "angle_max": float(self.angle_max), "angle_increment": float(self.angle_increment),
                "range_min": self.range_min, "range_max": self.range_max, "noise_std": self.noise_std,
                "fov_deg": self.fov_deg, "rate_hz": self.rate_hz, "invalid_rate": self.invalid_rate,
                "stamp_jitter": self.stamp_jitter,
                **({"dark_range": self.dark_range} if np.isfinite(self.dark_range) else {}),
                **({"profile": self.name} if self.name else {})}


def _uniform_step(angles: np.ndarray) -> float | None:
    """The increment if ``angles`` are evenly spaced and increasing, else None."""
    if len(angles) < 2:
        return None
    inc = float(angles[-1] - angles[0]) / (len(angles) - 1)
    if inc <= 0 or float(np.abs(np.diff(angles) - inc).max()) > 1e-9 + 1e-6 * inc:
        return None
    return inc


def cast_rays(origins: np.ndarray, headings: np.ndarray, angles: np.ndarray, segments: np.ndarray | None,
              circles: np.ndarray | None = None, radii: np.ndarray | float | None = None,
              max_range: float = np.inf, dtype=np.float32, one_sided: bool = False,
              return_segment: bool = False):
    """Noise-free ranges of the nearest hit for F sensor poses.

    origins [F, 2], headings [F], angles [B] (sensor frame), segments [S, 4],
    circles [F, C, 2] (per frame, e.g. moving legs) or [C, 2] (shared), radii [C] or scalar.
    ``one_sided``: a segment a->b is only seen from its left side (``(b - a) x (p - a) > 0``); exact
    for closed polygons oriented with free space on the left (see ``Scenario.segments``) and a
    sensor in free space, and it halves the work.
    Returns [F, B] in ``dtype``; ``inf`` where nothing is hit within ``max_range``. With
    ``return_segment`` also the index [F, B] (int64) of the segment each beam hit, -1 where the beam
    hit a circle or nothing.
    """
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    headings = np.asarray(headings, dtype=np.float64).reshape(-1)
    angles = np.asarray(angles, dtype=np.float64)
    f, nb = len(origins), len(angles)
    ang = headings[:, None] + angles[None, :]  # [F, B]
    dx = np.cos(ang).astype(dtype)[..., None]  # [F, B, 1]
    dy = np.sin(ang).astype(dtype)[..., None]
    best = np.full((f, nb), np.inf, dtype=dtype)
    seg_id = np.full((f, nb), -1, dtype=np.int64)

    with np.errstate(divide="ignore", invalid="ignore"):
        if segments is not None and len(segments):
            seg = np.asarray(segments, dtype=np.float64)
            ids = np.arange(len(seg))
            visible = None
            if one_sided:
                e = seg[None, :, 2:4] - seg[None, :, 0:2]
                r = origins[:, None, :] - seg[None, :, 0:2]
                visible = (e[..., 0] * r[..., 1] - e[..., 1] * r[..., 0]) > 0  # [F, S]
                if f == 1:
                    seg, ids, visible = seg[visible[0]], ids[visible[0]], None
            ex = (seg[:, 2] - seg[:, 0]).astype(dtype)  # [S]
            ey = (seg[:, 3] - seg[:, 1]).astype(dtype)
            qx = (seg[None, :, 0] - origins[:, 0:1]).astype(dtype)[:, None, :]  # [F, 1, S]
            qy = (seg[None, :, 1] - origins[:, 1:2]).astype(dtype)[:, None, :]
            qxe = qx * ey - qy * ex  # [F, 1, S]
            den = dx * ey - dy * ex  # [F, B, S]
            t = qxe / den
            u = (qx * dy - qy * dx) / den
            hit = (t > 0) & (u >= 0) & (u <= 1)
            if visible is not None:
                hit &= visible[:, None, :]
            if seg.shape[0]:
                ts = np.where(hit, t, np.inf)
                if return_segment:
                    k = ts.argmin(axis=-1)                                      # [F, B]
                    best = np.take_along_axis(ts, k[..., None], -1)[..., 0].astype(dtype)
                    seg_id = np.where(np.isfinite(best), ids[k], -1)
                else:
                    best = ts.min(axis=-1).astype(dtype)

        if circles is not None and np.size(circles):
            c = np.asarray(circles, dtype=np.float64)
            if c.ndim == 2:
                c = np.broadcast_to(c, (f,) + c.shape)
            r = np.broadcast_to(np.asarray(radii, dtype=np.float64), c.shape[1:2])
            inc = _uniform_step(angles)
            before = best.copy() if return_segment else None
            if inc is None:
                best = np.minimum(best, _circles_dense(origins, dx, dy, c, r, dtype))
            else:
                _circles_windowed(best, origins, headings, float(angles[0]), inc, c, r, dtype)
            if return_segment:
                seg_id = np.where(best < before, -1, seg_id)                   # a circle is nearer

    best[best > max_range] = np.inf
    if return_segment:
        return best, np.where(np.isfinite(best), seg_id, -1)
    return best


def _circles_dense(origins, dx, dy, c, r, dtype):
    """Ray-circle hits for every (frame, beam, circle) [F, B]."""
    fx = (c[..., 0] - origins[:, 0:1]).astype(dtype)[:, None, :]  # [F, 1, C]
    fy = (c[..., 1] - origins[:, 1:2]).astype(dtype)[:, None, :]
    proj = fx * dx + fy * dy  # [F, B, C]
    disc = (r.astype(dtype) ** 2 - (fx * fx + fy * fy)) + proj * proj
    with np.errstate(invalid="ignore"):
        t = proj - np.sqrt(disc)  # nan where the ray misses
    return np.where(t > 0, t, np.inf).min(axis=-1)  # comparisons with nan are False


def _circles_windowed(best, origins, headings, angle_min, inc, c, r, dtype):
    """Ray-circle hits, only for the beams inside each circle's angular extent (evenly spaced beams).

    A circle at distance D and bearing b covers bearings b +- asin(r / D); beams k0..k1 of that
    window are intersected (same formula as the dense version) and merged with ``np.minimum.at``.
    """
    f, nc = c.shape[:2]
    nb = best.shape[1]
    full = inc * nb >= 2 * np.pi - 1e-9
    fx = c[..., 0] - origins[:, 0:1]  # [F, C]
    fy = c[..., 1] - origins[:, 1:2]
    dist = np.sqrt(fx * fx + fy * fy)
    half = np.arcsin(np.clip(r[None, :] / np.maximum(dist, 1e-9), 0.0, 1.0))  # [F, C]
    half = np.where(dist <= r[None, :], np.pi, half)  # sensor inside a circle: all beams
    bearing = np.arctan2(fy, fx) - headings[:, None] - angle_min  # from the first beam
    bearing = np.mod(bearing, 2 * np.pi)
    if not full:  # beams cover [0, (nb-1) inc]; bearings just below 0 wrap to ~2 pi
        bearing = np.where(bearing > np.pi + (nb - 1) * inc / 2, bearing - 2 * np.pi, bearing)
    k0 = np.ceil((bearing - half) / inc).astype(np.int64)
    k1 = np.floor((bearing + half) / inc).astype(np.int64)
    width = int(min(max(int((k1 - k0).max()) + 1, 1), nb))
    k = k0[..., None] + np.arange(width)  # [F, C, W]
    ok = k <= k1[..., None]
    if full:
        k = np.mod(k, nb)
    else:
        ok &= (k >= 0) & (k < nb)
    kk = np.clip(k, 0, nb - 1)
    a = headings[:, None, None] + angle_min + kk * inc
    dx, dy = np.cos(a), np.sin(a)
    proj = fx[..., None] * dx + fy[..., None] * dy  # [F, C, W]
    disc = (r[None, :, None] ** 2 - dist[..., None] ** 2) + proj * proj
    with np.errstate(invalid="ignore"):
        t = proj - np.sqrt(disc)
        ok &= t > 0
    rows = np.broadcast_to(np.arange(f)[:, None, None], k.shape)
    np.minimum.at(best, (rows[ok], kk[ok]), t[ok].astype(dtype))


def apply_noise(ranges: np.ndarray, config: LidarConfig, rng: np.random.Generator | None) -> np.ndarray:
    """Add Gaussian range noise to finite ranges and invalidate those outside [range_min, range_max]."""
    out = np.array(ranges, dtype=np.float32, copy=True)
    if rng is not None and config.noise_std > 0:
        out += (config.noise_std * rng.standard_normal(out.shape)).astype(np.float32)
    if rng is not None and config.invalid_rate > 0:
        out[rng.random(out.shape) < config.invalid_rate] = np.inf
    out[~((out >= config.range_min) & (out <= config.range_max))] = np.inf
    return out


def scan(config: LidarConfig, pose: np.ndarray, segments: np.ndarray, circles: np.ndarray | None = None,
         radii: np.ndarray | float | None = None, rng: np.random.Generator | None = None) -> np.ndarray:
    """One LaserScan's ``ranges`` (float32 [B]) from a sensor pose [x, y, theta]."""
    pose = np.asarray(pose, dtype=np.float64)
    circ = None if circles is None else np.asarray(circles)[None]
    r = cast_rays(pose[None, 0:2], pose[None, 2], config.angles, segments, circ, radii)[0]
    return apply_noise(r, config, rng)
