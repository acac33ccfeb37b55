"""Lidar ray casting against known geometry (hand-computed ranges)."""
import math

import numpy as np
import pytest

from sogmp_ros.sim.lidar import LidarConfig, apply_noise, cast_rays, scan
from sogmp_ros.sim.world import make_scenario

WALL_X5 = np.array([[5.0, -10.0, 5.0, 10.0]])  # a wall along x = 5 m, y in [-10, 10]


def test_default_layout_is_the_ogm_hokuyo():
    cfg = LidarConfig()
    a = cfg.angles
    assert len(a) == 1080
    assert a[0] == pytest.approx(-math.radians(135))
    assert a[-1] == pytest.approx(math.radians(135))
    assert cfg.angle_increment == pytest.approx(math.radians(270) / 1079)
    assert cfg.angle_max == pytest.approx(math.radians(135))
    full = LidarConfig(num_beams=360, fov_deg=360)
    assert full.angle_min == pytest.approx(-math.pi)
    assert full.angle_increment == pytest.approx(math.radians(1.0))
    assert full.angles[-1] == pytest.approx(math.pi - math.radians(1.0))  # no duplicated beam


def test_range_to_a_wall_matches_geometry_within_noise():
    cfg = LidarConfig(num_beams=181, fov_deg=180, noise_std=0.01)
    rng = np.random.default_rng(0)
    pose = np.array([1.0, 0.0, 0.0])
    ranges = scan(cfg, pose, WALL_X5, rng=rng)
    a = cfg.angles
    hit = np.abs(np.tan(a)) * 4.0 <= 10.0  # the wall spans |y| <= 10 at x = 5
    expect = 4.0 / np.cos(a[hit])
    assert ranges.dtype == np.float32
    assert np.all(np.isfinite(ranges[hit]))
    assert np.max(np.abs(ranges[hit] - expect)) < 5 * 0.01  # 5 sigma
    assert ranges[90] == pytest.approx(4.0, abs=0.05)  # straight ahead
    # beams that miss the wall's ends (|angle| > atan(10/4)) or point away see nothing
    assert np.all(np.isinf(ranges[~hit]))
    # noise-free: exact geometry
    exact = cast_rays(pose[None, :2], pose[None, 2], a, WALL_X5, dtype=np.float64)[0]
    np.testing.assert_allclose(exact[hit], expect, rtol=1e-12)


def test_rotated_sensor_and_range_limits():
    # sensor at the origin facing +y; wall along y = 3: beam angle a (sensor frame) -> 3 / cos(a)
    wall = np.array([[-20.0, 3.0, 20.0, 3.0]])
    cfg = LidarConfig(num_beams=91, fov_deg=90, noise_std=0.0)
    r = scan(cfg, np.array([0.0, 0.0, math.pi / 2]), wall)
    np.testing.assert_allclose(r, 3.0 / np.cos(cfg.angles), rtol=1e-5)
    # the same wall beyond range_max is no return (inf)
    short = LidarConfig(num_beams=91, fov_deg=90, noise_std=0.0, range_max=2.5)
    assert np.all(np.isinf(scan(short, np.array([0.0, 0.0, math.pi / 2]), wall)))
    # a return closer than range_min is invalid too
    near = LidarConfig(num_beams=91, fov_deg=90, noise_std=0.0, range_min=3.5)
    r = scan(near, np.array([0.0, 0.0, math.pi / 2]), wall)
    assert np.all(np.isinf(r[np.abs(cfg.angles) < 0.5]))  # 3 / cos(a) < 3.5 for |a| < 0.54
    assert np.all(np.isfinite(r[np.abs(cfg.angles) > 0.6]))


def test_circle_ranges_and_occlusion():
    # a disc of radius 0.5 at (4, 0) in front of the wall at x = 5
    cfg = LidarConfig(num_beams=720, fov_deg=360, noise_std=0.0)  # beam 360 at 0 rad
    r = scan(cfg, np.array([0.0, 0.0, 0.0]), WALL_X5, circles=np.array([[4.0, 0.0]]), radii=0.5)
    a = cfg.angles
    s = 4.0 * np.sin(a)
    on = (np.abs(s) < 0.5) & (np.cos(a) > 0)
    expect = 4.0 * np.cos(a[on]) - np.sqrt(0.25 - s[on] ** 2)  # near root of |t d - c| = r
    np.testing.assert_allclose(r[on], expect, rtol=1e-5)
    assert r[360] == pytest.approx(3.5, abs=1e-5)  # beam 0 rad
    # just outside the disc's angular extent the wall is seen again
    k = np.flatnonzero(~on & (np.abs(a) < 0.3))
    np.testing.assert_allclose(r[k], 5.0 / np.cos(a[k]), rtol=1e-5)
    assert np.all(np.isinf(r[np.cos(a) < 0]))  # nothing behind the sensor


def test_windowed_circles_match_dense_and_batching():
    rng = np.random.default_rng(1)
    sc = make_scenario("lobby")
    cfg = LidarConfig()
    poses = np.c_[sc.sample_free(rng, 6, 0.3), rng.uniform(-math.pi, math.pi, 6)]
    circles = rng.uniform(0, 20, (6, 30, 2))
    radii = rng.uniform(0.05, 0.3, 30)
    batch = cast_rays(poses[:, :2], poses[:, 2], cfg.angles, sc.segments, circles, radii, dtype=np.float64)
    uneven = cfg.angles.copy()
    uneven[1] += 1e-4  # not evenly spaced -> the dense path
    for i in range(6):
        one = cast_rays(poses[i:i + 1, :2], poses[i:i + 1, 2], cfg.angles, sc.segments, circles[i:i + 1], radii,
                        dtype=np.float64, one_sided=True)[0]
        np.testing.assert_allclose(one, batch[i], rtol=1e-9)
        dense = cast_rays(poses[i:i + 1, :2], poses[i:i + 1, 2], uneven, sc.segments, circles[i:i + 1], radii,
                          dtype=np.float64)[0]
        keep = np.arange(1080) != 1
        np.testing.assert_allclose(dense[keep], batch[i][keep], rtol=1e-9)


def test_noise_statistics():
    cfg = LidarConfig(num_beams=2000, fov_deg=60, noise_std=0.01)
    clean = cast_rays(np.zeros((1, 2)), np.zeros(1), cfg.angles, WALL_X5 - [4, 0, 4, 0])[0]  # wall at x = 1
    noisy = apply_noise(clean, cfg, np.random.default_rng(2))
    err = noisy - clean
    assert abs(err.std() - 0.01) < 0.001
    assert abs(err.mean()) < 0.001
    assert np.isinf(apply_noise(np.array([np.inf, 31.0, 0.05]), cfg, None)).all()


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="beams"):
        LidarConfig(num_beams=1)
    with pytest.raises(ValueError, match="field of view"):
        LidarConfig(fov_deg=400)
    with pytest.raises(ValueError, match="range"):
        LidarConfig(range_min=5.0, range_max=1.0)
