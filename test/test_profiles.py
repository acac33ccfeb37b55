"""Sensor / robot profiles, the office world (glass, standing people), profile collections and
weighted dataset mixing in training."""
import json

import numpy as np
import pytest

from sogmp_ros.cli.main import main as sogmp
from sogmp_ros.sim import profiles as P
from sogmp_ros.sim.lidar import LidarConfig, apply_noise, cast_rays
from sogmp_ros.sim.runner import Simulation, draw_profiles, stack_frames
from sogmp_ros.sim.world import make_scenario


def test_profiles_match_their_devices_and_unknown_names_are_one_line_errors():
    urg = P.SENSORS["hokuyo-urg-04lx"]
    assert urg.num_beams == 682 and urg.range_max == 5.6 and abs(np.rad2deg(urg.angle_max) - 119.885) < 0.01
    assert P.SENSORS["hokuyo-utm-30lx"].num_beams == 1081 and P.SENSORS["hokuyo-utm-30lx"].range_max == 30.0
    vlp = P.SENSORS["velodyne-vlp16-2d"]
    assert vlp.full_circle and abs(vlp.angle_increment - np.deg2rad(0.2)) < 1e-12
    assert P.SENSORS["rplidar-a2"].full_circle and P.SENSORS["rplidar-a2"].range_max == 12.0
    tim, x4 = P.SENSORS["sick-tim571"], P.SENSORS["ydlidar-x4"]
    assert tim.num_beams == 811 and abs(np.rad2deg(tim.angle_increment) - 1 / 3) < 1e-9 and tim.range_max == 25.0
    assert x4.full_circle and abs(np.rad2deg(x4.angle_increment) - 0.72) < 1e-9 and x4.range_max == 10.0
    assert [P.ROBOTS[n].max_v for n in ("turtlebot2", "jackal", "spot")] == [0.8, 2.0, 1.6]
    assert P.resolve_profiles("random", "sensor") == list(P.SENSORS)
    with pytest.raises(P.ProfileError, match="unknown robot profile roomba .*turtlebot2"):
        P.resolve_profiles("jackal,roomba", "robot")


def test_short_range_lidar_sees_nothing_beyond_its_range_and_drops_returns():
    # a wall 5 m ahead and one 7 m ahead: the URG-04LX (5.6 m) sees the first, not the second
    seg = np.array([[5.0, -20.0, 5.0, 20.0]])
    urg = P.SENSORS["hokuyo-urg-04lx"]
    r = cast_rays(np.zeros((1, 2)), np.zeros(1), urg.angles, seg)[0]
    rng = np.random.default_rng(0)
    out = np.stack([apply_noise(r, urg, rng) for _ in range(50)])
    front = np.abs(urg.angles) < 0.3                         # beams that hit the wall within 5.6 m
    hit_rate = np.isfinite(out[:, front]).mean()
    assert 0.96 < hit_rate < 0.995                           # 2 % invalid returns, drawn at random
    far = cast_rays(np.zeros((1, 2)), np.zeros(1), urg.angles, seg + [2.0, 0, 2.0, 0])[0]
    assert np.isinf(apply_noise(far, urg, rng)).all()        # 7 m: no return on any beam
    utm = LidarConfig()                                      # the 30 m default sees that wall
    far30 = cast_rays(np.zeros((1, 2)), np.zeros(1), utm.angles, seg + [2.0, 0, 2.0, 0])[0]
    assert np.isfinite(apply_noise(far30, utm, rng)[np.abs(utm.angles) < 0.5]).all()


def test_glass_stops_bodies_but_returns_no_echo():
    sc = make_scenario("office")
    assert len(sc.lidar_segments) == len(sc.segments) - 4
    # from the corridor, looking north through the glass wall (y = 9.25..9.33, x = 14.2..20.5)
    origin = np.array([[18.5, 8.2]])
    up = np.array([np.pi / 2])
    seen = cast_rays(origin, up, np.zeros(1), sc.lidar_segments)[0, 0]
    solid = cast_rays(origin, up, np.zeros(1), sc.segments)[0, 0]
    assert solid == pytest.approx(1.05, abs=1e-5) and seen == pytest.approx(7.8, abs=1e-5)   # sees the far wall
    assert not sc.is_free(np.array([[17.0, 9.29]]), 0.0)[0]          # but nothing can walk through it


def test_profiled_simulation_jitters_stamps_drifts_odometry_and_keeps_standing_people():
    sim = Simulation("office", seed=4, lidar=P.SENSORS["hokuyo-urg-04lx"], robot=P.ROBOTS["jackal"],
                     episode_frames=200)
    a = stack_frames(list(sim.frames(200)))
    assert a["scans"].shape == (200, 682)
    gaps = np.diff(a["stamps"])
    assert 0.005 < gaps.std() < 0.04 and (gaps > 0.02).all()            # 20 ms stamp jitter, in order
    err = np.hypot(*(a["poses"][:, :2] - a["true_poses"][:, :2]).T)
    assert err[-1] > 0.01 and err[0] < 1e-5                             # odometry drifts from the truth
    standing = int(round(0.25 * sim.num_peds))
    path = np.hypot(*np.diff(a["pedestrians"], axis=0).transpose(2, 0, 1)).sum(0)     # walked in 20 s [K]
    # standing people only step aside when pushed (social force); the others walk their routes
    assert standing == 4 and np.median(path[:standing]) < 1.0 and np.median(path[standing:]) > 8.0
    assert sim.meta()["robot"]["name"] == "jackal" and sim.meta()["lidar"]["profile"] == "hokuyo-urg-04lx"


def _heading_errors(robot, cmd, frames=160, seed=5, episode=0):
    """Per-frame error of the odometry's heading increment against the true one, in steady motion."""
    sim = Simulation("office", seed=seed, robot=robot, episode_frames=frames)
    sim.reset(episode, frames, 0.0)
    f = [sim.step(cmd) for _ in range(frames)]
    th, true = (np.unwrap([getattr(x, k)[2] for x in f]) for k in ("pose", "true_pose"))
    return np.diff(th)[10:], np.diff(true)[10:], sim       # after the 0.4 s spin-up


def test_skid_rover_odometry_slips_with_the_motion_as_fitted():
    rover = P.ROBOTS["skid-rover"]
    assert rover.odom_slip == (0.30, 0.14, 0.54) and "skid-rover" in P.resolve_profiles("random", "robot")
    # spinning in place at 1 rad/s: per-frame heading error std dt * sqrt(0.02^2 + (0.54 * 1)^2) = 0.054 rad,
    # around a mean set by the episode's yaw-rate scale error s_w (error = s_w * w * dt)
    d, true, sim = _heading_errors(rover, (0.0, 1.0), frames=600)
    err = d - true
    assert 0.049 < err.std() < 0.059
    np.testing.assert_allclose(true, 0.1, atol=1e-9)           # the base itself turns as commanded
    assert abs(err.mean() / 0.1 - sim.yaw_scale) < 0.07 and abs(sim.yaw_scale) > 0.05     # 3 sigma of the mean
    assert _heading_errors(rover, (0.0, 1.0), episode=1)[2].yaw_scale != sim.yaw_scale     # drawn per episode
    # standing still: only the white noise of 0.02 rad/s (0.002 rad per frame); the other profiles do not slip
    assert np.std(np.subtract(*_heading_errors(rover, (0.0, 0.0))[:2])) < 0.004
    assert np.std(np.subtract(*_heading_errors(P.ROBOTS["turtlebot2"], (0.0, 1.0))[:2])) < 0.004
    assert "odom_slip" not in P.ROBOTS["turtlebot2"].to_dict() and sim.meta()["odom_slip"] == [0.30, 0.14, 0.54]


def test_default_lobby_is_unchanged_by_the_profile_machinery():
    """No profile: no jitter, perfect odometry, no invalid returns (old datasets regenerate byte-identical)."""
    sim = Simulation("lobby", seed=0, episode_frames=30)
    a = stack_frames(list(sim.frames(30)))
    np.testing.assert_allclose(np.diff(a["stamps"]), 0.1, atol=1e-9)
    np.testing.assert_array_equal(a["poses"], a["true_poses"].astype(np.float32))


def test_random_profiles_write_a_collection_that_training_expands(tmp_path):
    out = tmp_path / "mix"
    assert sogmp(["sim", "--scenario", "office", "--profile", "hokuyo-urg-04lx,rplidar-a2", "--robot", "random",
                  "--frames", "240", "--episode-frames", "40", "--seed", "2", "--out", str(out)]) == 0
    info = json.loads((out / "collection.json").read_text())
    draws = draw_profiles(2, list(range(6)), ["hokuyo-urg-04lx", "rplidar-a2"], list(P.ROBOTS))
    assert {int(k): (v["sensor"], v["robot"]) for k, v in info["episodes"].items()} == draws
    assert sum(p["frames"] for p in info["parts"]) == 240
    from sogmp_ros.data.dataset import load_dataset
    for part in info["parts"]:
        d = load_dataset(out / part["name"])
        assert d.num_beams == P.SENSORS[part["name"]].num_beams and len(d) == part["frames"]
        assert set(np.unique(d.episodes).tolist()) == {e for e, (s, _) in draws.items() if s == part["name"]}
    from sogmp_ros.learn.train import Windows
    w = Windows([out], split=None)
    assert len(w.parts) == len(info["parts"]) and len(w) == 6 * (40 - 19)
    assert sogmp(["sim", "--profile", "random", "--frames", "50", "--bag", str(tmp_path / "b.bag")]) == 2
    assert sogmp(["sim", "--profile", "lidar9000", "--frames", "50", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def _dataset(path, n, dt=0.1):
    from sogmp_ros.data.dataset import write_dataset
    meta = {"angle_min": -1.0, "angle_increment": 0.01, "num_beams": 201, "range_min": 0.1, "range_max": 10.0,
            "dt": dt, "splits": {"train": [0], "val": [], "test": []}}
    write_dataset(path, np.full((n, 201), 2.0, np.float32), np.zeros((n, 3), np.float32),
                  np.zeros((n, 2), np.float32), np.arange(n) * dt, np.zeros(n, np.int32), meta)
    return str(path)


def test_weighted_mixing_draws_each_dataset_as_often_as_its_weight(tmp_path):
    from sogmp_ros.learn.train import Trainer, TrainConfig
    big, small = _dataset(tmp_path / "big", 1019), _dataset(tmp_path / "small", 69)     # 1000 and 50 windows
    cfg = TrainConfig(model_type="sogmp", data=[big, small], weights=[1.0, 1.0], out=str(tmp_path / "c.ckpt"),
                      batch_size=2, precision="fp32", device="cpu")
    tr = Trainer(cfg, progress=False)
    perm = tr.permutation(0)
    assert len(perm) == 1050
    frac_small = (perm >= 1000).mean()
    assert 0.44 < frac_small < 0.56                          # 50 % of the draws from 5 % of the windows
    np.testing.assert_array_equal(perm, tr.permutation(0))   # a function of (seed, epoch)
    plain = Trainer(TrainConfig(model_type="sogmp", data=[big, small], out=str(tmp_path / "d.ckpt"), batch_size=2,
                                precision="fp32", device="cpu"), progress=False).permutation(0)
    assert sorted(plain.tolist()) == list(range(1050))        # no weights: a permutation of all windows


def test_mixing_frame_intervals_or_bad_weights_is_a_one_line_error(tmp_path, capsys):
    a, b = _dataset(tmp_path / "a", 40), _dataset(tmp_path / "b", 40, dt=0.05)
    args = ["train", "--data", a, "--data", b, "--out", str(tmp_path / "c.ckpt"), "--steps", "1", "--no-progress"]
    assert sogmp(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "0.05 s apart" in err
    assert sogmp(["train", "--data", a, "--weight", "1", "2", "--out", str(tmp_path / "c.ckpt")]) == 2
    assert "one --weight per --data" in capsys.readouterr().err
    assert not (tmp_path / "c.ckpt").exists()


def test_cast_rays_names_the_segment_each_beam_hit():
    seg = np.array([[2.0, -5.0, 2.0, 5.0], [4.0, -5.0, 4.0, 5.0]])     # two walls ahead, x = 2 and x = 4
    angles = np.array([0.0, 0.3, np.pi])
    r, sid = cast_rays(np.zeros((1, 2)), np.zeros(1), angles, seg, np.array([[1.0, 0.0]]), 0.1,
                       return_segment=True)
    # beam 0 hits the disc at x = 0.9 first (no segment), beam 1 the near wall, beam 2 nothing
    assert r[0, 0] == pytest.approx(0.9, abs=1e-5) and sid[0].tolist() == [-1, 0, -1]
    assert r[0, 1] == pytest.approx(2.0 / np.cos(0.3), abs=1e-5) and np.isinf(r[0, 2])
    np.testing.assert_array_equal(r, cast_rays(np.zeros((1, 2)), np.zeros(1), angles, seg,
                                               np.array([[1.0, 0.0]]), 0.1))


def test_dark_walls_return_nothing_beyond_the_lidars_dark_range():
    urg = P.SENSORS["hokuyo-urg-04lx"]                                  # dark surfaces seen to 2 m
    scans = {}
    for dark in (0.0, 1.0):
        sim = Simulation("office", seed=6, lidar=urg, num_peds=0, episode_frames=40, dark=dark)
        scans[dark] = stack_frames(list(sim.frames(40)))["scans"]
    bright, dark = scans[0.0], scans[1.0]
    near = np.isfinite(bright) & (bright < 1.9)
    np.testing.assert_array_equal(dark[near], bright[near])             # inside 2 m nothing changes
    assert np.isinf(dark[np.isfinite(bright) & (bright > 2.1)]).all()    # beyond it every wall is dark
    assert (np.isfinite(bright) & (bright > 2.1)).sum() > 100
