"""Laser scans as the core sees them: ranges plus the beam layout of sensor_msgs/LaserScan.

Any beam count and field of view. A return is valid (a hit) only when it is finite and
``range_min <= r <= range_max`` (REP 117); NaN, +/-inf, negative and out-of-range values are
"no hit": they never become an obstacle and they add no free space either.

Where the lidar sits (``SensorMount``): the scan's frame in the odometry's child frame (base_link), as
a static transform gives it (x, y, yaw, and whether the lidar is mounted upside down, i.e. rolled by
pi, so that its counter-clockwise beams turn clockwise seen from above). The default is a lidar at the
robot's origin, facing forward, upright. With a mount, every scan is moved by it before compensation,
so the grids are in the lidar's (predicted future) frame, where the beams start.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import torch

from .transforms import se2_apply, wrap_angle


@dataclass(frozen=True)
class SensorMount:
    """Pose of the scan's frame in the odometry's child frame (module docstring)."""
    x: float = 0.0              # m, forward of the robot's origin
    y: float = 0.0              # m, to the left
    yaw: float = 0.0            # rad, counter-clockwise
    upside_down: bool = False   # rolled by pi: bearing b in the scan is -b seen from above

    def __post_init__(self):
        for name in ("x", "y", "yaw"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"sensor mount {name} must be finite, got {v}")

    @property
    def identity(self) -> bool:
        return self.x == 0.0 and self.y == 0.0 and self.yaw == 0.0 and not self.upside_down

    @classmethod
    def from_transform(cls, translation, rotation, max_tilt_deg: float = 5.0) -> "SensorMount":
        """From a (static) transform robot -> lidar: ``translation`` (x, y, z), ``rotation`` a quaternion
        (x, y, z, w). The lidar must scan a horizontal plane, upright or upside down: a tilt of more than
        ``max_tilt_deg`` raises ValueError (a 2D grid cannot hold a tilted scan)."""
        qx, qy, qz, qw = (float(v) for v in rotation)
        n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if not math.isfinite(n) or n < 1e-9:
            raise ValueError(f"sensor mount rotation is not a quaternion: {tuple(rotation)}")
        qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)               # z of the lidar's z axis, in the robot frame
        if abs(r22) < math.cos(math.radians(max_tilt_deg)):
            raise ValueError(f"the lidar is tilted by {math.degrees(math.acos(max(-1.0, min(1.0, abs(r22))))):.1f} deg "
                             f"from the horizontal plane (more than {max_tilt_deg:g}): a 2D scan grid cannot use it")
        yaw = math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))   # heading of its x axis
        return cls(float(translation[0]), float(translation[1]), yaw, r22 < 0.0)

    def place(self, x: float, y: float, theta: float) -> tuple[float, float, float]:
        """One robot pose (floats) -> the lidar's pose; ``apply`` for batched tensors."""
        c, s = math.cos(theta), math.sin(theta)
        return x + c * self.x - s * self.y, y + s * self.x + c * self.y, theta + self.yaw

    def apply(self, poses: torch.Tensor) -> torch.Tensor:
        """Robot poses [..., 3] (x, y, theta in the odometry frame) -> the lidar's poses [..., 3]."""
        if self.x == 0.0 and self.y == 0.0 and self.yaw == 0.0:
            return poses
        x, y = se2_apply(poses, torch.as_tensor(self.x, dtype=poses.dtype), torch.as_tensor(self.y, dtype=poses.dtype))
        return torch.stack([x, y, wrap_angle(poses[..., 2] + self.yaw)], dim=-1)

    def to_meta(self) -> dict:
        return {"x": self.x, "y": self.y, "yaw": self.yaw, "upside_down": self.upside_down}

    @classmethod
    def from_meta(cls, d: dict | None) -> "SensorMount":
        d = d or {}
        return cls(float(d.get("x", 0.0)), float(d.get("y", 0.0)), float(d.get("yaw", 0.0)),
                   bool(d.get("upside_down", False)))

    def __str__(self) -> str:
        return (f"x {self.x:+.3f} m, y {self.y:+.3f} m, yaw {math.degrees(self.yaw):+.1f} deg"
                + (", upside down" if self.upside_down else ""))


ROBOT_ORIGIN = SensorMount()


@dataclass(frozen=True)
class ScanLayout:
    angle_min: float
    angle_increment: float
    num_beams: int
    range_min: float = 0.0
    range_max: float = float("inf")
    mount: SensorMount = ROBOT_ORIGIN   # where the lidar sits on the robot (module docstring)

    def __post_init__(self):
        if self.num_beams < 1:
            raise ValueError(f"a scan needs at least one beam, got num_beams={self.num_beams}")
        if not (math.isfinite(self.angle_increment) and self.angle_increment != 0.0):
            raise ValueError(f"angle_increment must be finite and non-zero, got {self.angle_increment}")
        if not math.isfinite(self.angle_min):
            raise ValueError(f"angle_min must be finite, got {self.angle_min}")

    @classmethod
    def from_fields(cls, angle_min, angle_increment, num_beams, range_min=0.0, range_max=float("inf"),
                    mount: SensorMount = ROBOT_ORIGIN):
        """From LaserScan fields; a stream's repeated layout is built (and validated) once (cached)."""
        if cls is not ScanLayout:
            return cls(float(angle_min), float(angle_increment), int(num_beams), float(range_min), float(range_max),
                       mount)
        return _cached_layout(float(angle_min), float(angle_increment), int(num_beams), float(range_min),
                              float(range_max), mount)

    @classmethod
    def from_meta(cls, meta: dict):
        """From a dataset directory's meta.json (docs/interfaces.md; ``mount`` optional: robot origin)."""
        return cls(float(meta["angle_min"]), float(meta["angle_increment"]), int(meta["num_beams"]),
                   float(meta.get("range_min", 0.0)), float(meta.get("range_max", float("inf"))),
                   SensorMount.from_meta(meta.get("mount")))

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

    @property
    def seen_from_above(self) -> tuple[float, float]:
        """(first bearing, increment) of the beams seen from above in the lidar's own frame: the scan's
        ``angle_min`` / ``angle_increment``, both negated for a lidar mounted upside down (its yaw and
        position are applied to the poses, ``SensorMount.apply``)."""
        s = -1.0 if self.mount.upside_down else 1.0
        return s * self.angle_min, s * self.angle_increment

    def bearings(self, device=None, dtype=torch.float32) -> torch.Tensor:
        """Beam bearings [N] seen from above in the lidar's own frame (``seen_from_above``)."""
        a0, inc = self.seen_from_above
        k = torch.arange(self.num_beams, device=device, dtype=torch.float64)
        return (a0 + k * inc).to(dtype)

    def valid(self, ranges: torch.Tensor) -> torch.Tensor:
        """Boolean mask of valid returns, same shape as ``ranges`` [..., N]."""
        return torch.isfinite(ranges) & (ranges >= self.range_min) & (ranges <= self.range_max) & (ranges > 0)

    def check(self, ranges: torch.Tensor) -> None:
        if ranges.shape[-1] != self.num_beams:
            raise ValueError(f"scan has {ranges.shape[-1]} ranges but the layout has {self.num_beams} beams")


@functools.lru_cache(maxsize=32)
def _cached_layout(angle_min: float, angle_increment: float, num_beams: int, range_min: float,
                   range_max: float, mount: SensorMount) -> ScanLayout:
    return ScanLayout(angle_min, angle_increment, num_beams, range_min, range_max, mount)


# The Hokuyo UTM-30LX layout of the OGM-Turtlebot2 data (1080 beams over -135..135 degrees).
HOKUYO_UTM30LX = ScanLayout(
    angle_min=-math.radians(135.0),
    angle_increment=math.radians(270.0) / 1080,
    num_beams=1080,
    range_min=0.1,
    range_max=30.0,
)
