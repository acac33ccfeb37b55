"""Sensor and robot profiles named after real devices, for training data as varied as real robots.

A **sensor profile** is a :class:`~.lidar.LidarConfig`: beams, field of view, range limits, range
noise, the rate of invalid returns and the jitter of the scan stamps. Figures are the makers'
data-sheet values where they exist; noise, invalid rate and jitter are typical of logged data
(e.g. the shipped URG-04LX recordings: ~2 % no-returns inside 5.6 m, stamps 56-144 ms apart).

| profile | beams | FOV | range | noise | invalid | jitter | dark surfaces seen to |
|---|---|---|---|---|---|---|---|
| ``hokuyo-urg-04lx`` | 682 | 240 deg | 0.02-5.6 m | 15 mm | 2 % | 20 ms | 2 m |
| ``hokuyo-utm-30lx`` | 1081 | 270 deg | 0.1-30 m | 15 mm | 0.3 % | 3 ms | 8 m |
| ``velodyne-vlp16-2d`` | 1800 | 360 deg | 0.4-100 m | 20 mm | 1 % | 2 ms | 20 m |
| ``rplidar-a2`` | 800 | 360 deg | 0.15-12 m | 25 mm | 3 % | 10 ms | 4 m |
| ``sick-tim571`` | 811 | 270 deg | 0.05-25 m | 20 mm | 1 % | 5 ms | 8 m |
| ``ydlidar-x4`` | 500 | 360 deg | 0.12-10 m | 30 mm | 5 % | 15 ms | 3 m |

(The shipped URG-04LX recordings have only ~50 % valid returns in the central beams, in runs of
10-150 missing beams: corridors longer than 5.6 m and dark surfaces. The dark-surface ranges are
rough figures for ~10 % reflectance, below the data sheets' white-paper ranges.)

``velodyne-vlp16-2d`` is the horizontal ring of a VLP-16 published as a LaserScan (SCAND Jackal's
``/velodyne_2dscan``: 0.2 deg steps at 10 Hz); ``rplidar-a2`` stands for the RPLidar class of
low-cost 360 degree scanners. ``sick-tim571`` is the 270 degree, 0.33 deg industrial scanner of many
warehouse and research bases; ``ydlidar-x4`` a sparse hobby-grade 360 degree scanner (5 kHz sampling
run at 10 Hz: 500 beams, 0.72 deg apart; its walls come back as dotted lines). The last two were
added in session 17 to widen the training mix around the held-out ``rplidar-a2`` (0.45 deg, between
the 0.72 deg of ``ydlidar-x4`` and the 0.2 deg of ``velodyne-vlp16-2d``).

A **robot profile** is a :class:`~.world.RobotProfile`: disc radius, speed / acceleration limits and
odometry errors (white noise on the measured v, w and a slowly drifting scale / yaw-rate bias; for
``skid-rover`` also noise that grows with the motion and a per-episode yaw-rate scale error).

| profile | radius | max v | max w | odometry noise (v, w) | bias drift (scale, w) |
|---|---|---|---|---|---|
| ``turtlebot2`` | 0.18 m | 0.8 m/s | 1.5 rad/s | 0.01 m/s, 0.02 rad/s | 0.002, 0.002 rad/s per sqrt(s) |
| ``jackal`` | 0.30 m | 2.0 m/s | 2.0 rad/s | 0.03 m/s, 0.03 rad/s | 0.003, 0.003 |
| ``spot`` | 0.45 m | 1.6 m/s | 1.5 rad/s | 0.04 m/s, 0.04 rad/s | 0.004, 0.004 (legged: slips) |
| ``skid-rover`` | 0.20 m | 1.0 m/s | 1.5 rad/s | 0.01 m/s, 0.02 rad/s + slip | 0.002, 0.002 |

``skid-rover`` is a small skid-steer base with wheel-only odometry, fitted to the shipped URG-04LX
recordings (``docs/experiments/odom_registration.py`` on ``mines_exp2``): scan-to-scan registration
shows per-frame heading errors of ~2 degrees while moving, against 0.1-0.2 for the other profiles.
Its slip (k_v, k_wv, k_ww) = (0.30, 0.14, 0.54): the measured v gets std 0.30 |v| and the measured w
std 0.14 |v| + 0.54 |w| per frame; its yaw-rate scale error is drawn per episode with std 0.15. The
other three profiles are as before (``random`` now also draws ``skid-rover``).

``resolve_profiles("random")`` is every profile of its kind; ``"a,b"`` a list to draw from.
"""
from __future__ import annotations

from dataclasses import replace

from .lidar import LidarConfig
from .world import JACKAL, SPOT, TURTLEBOT2, RobotProfile

SENSORS: dict[str, LidarConfig] = {
    "hokuyo-urg-04lx": LidarConfig(num_beams=682, fov_deg=239.77, range_min=0.02, range_max=5.6, noise_std=0.015,
                                   invalid_rate=0.02, stamp_jitter=0.02, dark_range=2.0, name="hokuyo-urg-04lx"),
    "hokuyo-utm-30lx": LidarConfig(num_beams=1081, fov_deg=270.0, range_min=0.1, range_max=30.0, noise_std=0.015,
                                   invalid_rate=0.003, stamp_jitter=0.003, dark_range=8.0, name="hokuyo-utm-30lx"),
    "velodyne-vlp16-2d": LidarConfig(num_beams=1800, fov_deg=360.0, range_min=0.4, range_max=100.0, noise_std=0.02,
                                     invalid_rate=0.01, stamp_jitter=0.002, dark_range=20.0,
                                     name="velodyne-vlp16-2d"),
    "rplidar-a2": LidarConfig(num_beams=800, fov_deg=360.0, range_min=0.15, range_max=12.0, noise_std=0.025,
                              invalid_rate=0.03, stamp_jitter=0.01, dark_range=4.0, name="rplidar-a2"),
    "sick-tim571": LidarConfig(num_beams=811, fov_deg=270.0, range_min=0.05, range_max=25.0, noise_std=0.02,
                               invalid_rate=0.01, stamp_jitter=0.005, dark_range=8.0, name="sick-tim571"),
    "ydlidar-x4": LidarConfig(num_beams=500, fov_deg=360.0, range_min=0.12, range_max=10.0, noise_std=0.03,
                              invalid_rate=0.05, stamp_jitter=0.015, dark_range=3.0, name="ydlidar-x4"),
}

ROBOTS: dict[str, RobotProfile] = {
    "turtlebot2": replace(TURTLEBOT2, odom_noise=(0.01, 0.02), odom_bias_drift=(0.002, 0.002)),
    "jackal": replace(JACKAL, odom_noise=(0.03, 0.03), odom_bias_drift=(0.003, 0.003)),
    "spot": replace(SPOT, odom_noise=(0.04, 0.04), odom_bias_drift=(0.004, 0.004)),
    "skid-rover": RobotProfile("skid-rover", radius=0.20, max_v=1.0, max_w=1.5, max_acc_v=1.0, max_acc_w=2.5,
                               odom_noise=(0.01, 0.02), odom_bias_drift=(0.002, 0.002),
                               odom_slip=(0.30, 0.14, 0.54), odom_yaw_scale=0.15),
}


class ProfileError(ValueError):
    """An unknown profile name (the message lists the known ones)."""


def resolve_profiles(spec: str, kind: str) -> list[str]:
    """``spec``: a name, a comma-separated list of names, or ``random`` (all of ``kind``) -> names.
    ``kind``: "sensor" or "robot"."""
    table = SENSORS if kind == "sensor" else ROBOTS
    if spec == "random":
        return list(table)
    names = [n.strip() for n in spec.split(",") if n.strip()]
    bad = [n for n in names if n not in table]
    if bad or not names:
        raise ProfileError(f"unknown {kind} profile {', '.join(bad) or repr(spec)} "
                           f"(choose from {', '.join(table)}, a comma-separated list, or random)")
    return names


def sensor(name: str) -> LidarConfig:
    return SENSORS[resolve_profiles(name, "sensor")[0]]


def robot(name: str) -> RobotProfile:
    return ROBOTS[resolve_profiles(name, "robot")[0]]
