"""Laser scans as the core sees them: ranges plus the beam layout of sensor_msgs/LaserScan.

Any beam count and field of view. A return is valid (a hit) only when it is finite and
``range_min <= r <= range_max`` (REP 117); NaN, +/-inf, negative and out-of-range values are
"no hit": they never become an obstacle and they add no free space either.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class ScanLayout:
    angle_min: float
    angle_increment: float
    num_beams: int
    range_min: float = 0.0
    range_max: float = float("inf")

    def __post_init__(self):
        if self.num_beams < 1:
            raise ValueError(f"a scan needs at least one beam, got num_beams={self.num_beams}")
        if not (math.isfinite(self.angle_increment) and self.angle_increment != 0.0):
            raise ValueError(f"angle_increment must be finite and non-zero, got {self.angle_increment}")
        if not math.isfinite(self.angle_min):
            raise ValueError(f"angle_min must be finite, got {self.angle_min}")

    @classmethod
    def from_fields(cls, angle_min, angle_increment, num_beams, range_min=0.0, range_max=float("inf")):
        """From LaserScan fields; a stream's repeated layout is built (and validated) once (cached)."""
        if cls is not ScanLayout:
            return cls(float(angle_min), float(angle_increment), int(num_beams), float(range_min), float(range_max))
        return _cached_layout(float(angle_min), float(angle_increment), int(num_beams), float(range_min),
                              float(range_max))

    @classmethod
    def from_meta(cls, meta: dict):
        """From a dataset directory's meta.json (docs/interfaces.md)."""
        return cls(float(meta["angle_min"]), float(meta["angle_increment"]), int(meta["num_beams"]),
                   float(meta.get("range_min", 0.0)), float(meta.get("range_max", float("inf"))))

    @property
    def angle_max(self) -> float:
        return self.angle_min + (self.num_beams - 1) * self.angle_increment

    @property
    def full_circle(self) -> bool:
        """True when the beams cover 360 degrees (the last beam wraps onto the first)."""
        return abs(self.num_beams * self.angle_increment) >= 2.0 * math.pi - 1e-6

    def angles(self, device=None, dtype=torch.float32) -> torch.Tensor:
        """Beam bearings [N] in the sensor frame (radians, counter-clockwise)."""
        k = torch.arange(self.num_beams, device=device, dtype=torch.float64)
        return (self.angle_min + k * self.angle_increment).to(dtype)

    def valid(self, ranges: torch.Tensor) -> torch.Tensor:
        """Boolean mask of valid returns, same shape as ``ranges`` [..., N]."""
        return torch.isfinite(ranges) & (ranges >= self.range_min) & (ranges <= self.range_max) & (ranges > 0)

    def check(self, ranges: torch.Tensor) -> None:
        if ranges.shape[-1] != self.num_beams:
            raise ValueError(f"scan has {ranges.shape[-1]} ranges but the layout has {self.num_beams} beams")


@functools.lru_cache(maxsize=32)
def _cached_layout(angle_min: float, angle_increment: float, num_beams: int, range_min: float,
                   range_max: float) -> ScanLayout:
    return ScanLayout(angle_min, angle_increment, num_beams, range_min, range_max)


# The Hokuyo UTM-30LX layout of the OGM-Turtlebot2 data (1080 beams over -135..135 degrees).
HOKUYO_UTM30LX = ScanLayout(
    angle_min=-math.radians(135.0),
    angle_increment=math.radians(270.0) / 1080,
    num_beams=1080,
    range_min=0.1,
    range_max=30.0,
)
