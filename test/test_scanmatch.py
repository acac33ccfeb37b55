"""Scan-matched odometry (core/scanmatch.py) on simulated scans of a known room, and through FrameBuffer."""
import math

import numpy as np
import pytest

from sogmp_ros.core.scan import ScanLayout, SensorMount
from sogmp_ros.core.scanmatch import AutoChoice, Match, MatchConfig, ScanOdometry
from sogmp_ros.core.se2 import compose, relative
from sogmp_ros.core.stream import FrameBuffer
from sogmp_ros.sim.lidar import LidarConfig, scan
from sogmp_ros.sim.world import polygon_edges, rectangle, square

URG = LidarConfig(num_beams=682, fov_deg=240.0, range_min=0.02, range_max=5.6, noise_std=0.01)
LAYOUT = ScanLayout.from_fields(URG.angle_min, URG.angle_increment, URG.num_beams, URG.range_min, URG.range_max)
# a 9 x 7 m room with two boxes and a pillar: enough structure to fix x, y and heading
ROOM = np.concatenate([polygon_edges(rectangle(-4.0, -3.0, 5.0, 4.0)), polygon_edges(square(2.0, 1.5, 0.6)),
                       polygon_edges(square(-1.5, -1.8, 0.8)), polygon_edges(rectangle(3.0, -2.0, 3.3, -0.4))])
# a 30 m corridor 2 m wide, no features along it
CORRIDOR = np.concatenate([polygon_edges(rectangle(-15.0, -1.0, 15.0, 1.0))])


def arc(n, v=0.5, w=0.8, dt=0.1, start=(0.0, 0.0, 0.3)):
    """True poses of a robot driving an arc: [n, 3]."""
    p, out = np.array(start, dtype=np.float64), []
    for _ in range(n):
        out.append(p.copy())
        p = compose(p, np.array([v * dt, 0.0, w * dt]))
    return np.array(out)


def slipping_odometry(truth, yaw_scale=1.5, v_scale=1.1):
    """Odometry whose increments turn ``yaw_scale`` and travel ``v_scale`` times the truth's (a track-width
    and a wheel-radius error): 0.8 rad/s reads as 1.2, 2.3 degrees too much per frame."""
    odo = [truth[0].copy()]
    for a, b in zip(truth[:-1], truth[1:]):
        d = relative(a, b)
        odo.append(compose(odo[-1], np.array([d[0] * v_scale, d[1] * v_scale, d[2] * yaw_scale])))
    return np.array(odo)


def scans(truth, world, seed=0):
    rng = np.random.default_rng(seed)
    return [scan(URG, p, world, rng=rng) for p in truth]


def increment_errors(poses, truth):
    """Per-frame error of the relative pose between consecutive frames: (|dxy| m, |dtheta| rad) arrays."""
    e = np.array([relative(relative(a, b), relative(c, d)) for a, b, c, d in
                  zip(truth[:-1], truth[1:], poses[:-1], poses[1:])])
    return np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 2])


def test_scan_matching_removes_a_slipping_odometrys_heading_error():
    truth = arc(25)
    odo = slipping_odometry(truth)
    so = ScanOdometry()
    fixed = np.array([so.update(r, LAYOUT, p).pose for r, p in zip(scans(truth, ROOM), odo)])
    oxy, oth = increment_errors(odo, truth)
    fxy, fth = increment_errors(fixed, truth)
    assert np.rad2deg(oth).min() > 2.0                       # the odometry: 2.3 degrees off every frame
    assert np.rad2deg(fth).max() < 0.4 and np.rad2deg(fth).mean() < 0.15
    assert fxy.max() < 0.015 and oxy.min() > 0.004
    assert so.counts["matched"] == 24 and so.counts["first"] == 1
    # over the window the heading no longer drifts: 24 frames of 2.3 degrees would be 55 degrees
    assert abs(np.rad2deg(relative(fixed[0], fixed[-1])[2] - relative(truth[0], truth[-1])[2])) < 2.0


def test_the_callers_pose_array_may_be_overwritten_in_place():
    """Correcting a pose array in place (P[k] = update(..., P[k]).pose) must give what fresh arrays give."""
    truth = arc(10)
    odo = slipping_odometry(truth)
    rs = scans(truth, ROOM)
    fresh = ScanOdometry()
    want = np.array([fresh.update(r, LAYOUT, p.copy()).pose for r, p in zip(rs, odo)])
    P, so = odo.copy(), ScanOdometry()
    for k in range(len(P)):
        P[k] = so.update(rs[k], LAYOUT, P[k]).pose
    np.testing.assert_array_equal(P, want)


def test_good_odometry_is_left_as_it_is():
    truth = arc(12)
    so = ScanOdometry()
    fixed = np.array([so.update(r, LAYOUT, p).pose for r, p in zip(scans(truth, ROOM, seed=3), truth)])
    fxy, fth = increment_errors(fixed, truth)
    assert np.rad2deg(fth).max() < 0.25 and fxy.max() < 0.012


def test_a_featureless_corridor_keeps_the_odometrys_forward_motion():
    """Along a corridor the scans cannot tell how far the robot went: the correction must not slide."""
    truth = arc(10, v=0.8, w=0.0, start=(0.0, 0.0, 0.0))
    odo = slipping_odometry(truth, yaw_scale=1.0, v_scale=1.25)      # 2 cm too far per frame
    so = ScanOdometry()
    ms = [so.update(r, LAYOUT, p) for r, p in zip(scans(truth, CORRIDOR, seed=1), odo)]
    for m in ms[1:]:
        assert m.status in ("matched", "at_edge")
        assert abs(m.correction[0]) <= 0.01 and abs(m.correction[1]) <= 0.01 and abs(m.correction[2]) < math.radians(0.3)


def test_too_few_returns_keep_the_odometry_increment_and_say_so():
    truth = arc(4)
    odo = slipping_odometry(truth)
    empty = np.full(LAYOUT.num_beams, np.inf, dtype=np.float32)
    empty[:10] = 2.0                                           # 10 returns: below min_points
    so = ScanOdometry()
    ms = [so.update(r, LAYOUT, p) for r, p in zip([scans(truth, ROOM)[0], empty, empty, empty], odo)]
    assert [m.status for m in ms] == ["first", "few_points", "few_points", "few_points"]
    for m, p in zip(ms, odo):
        np.testing.assert_allclose(m.pose, p, atol=1e-9)       # the first pose is the odometry's, then its increments


def test_a_mounted_lidar_is_matched_in_the_robot_frame():
    """A lidar 0.3 m ahead, turned by 90 degrees: the corrected poses are still the robot's."""
    mount = SensorMount(0.3, 0.05, math.pi / 2)
    layout = ScanLayout.from_fields(URG.angle_min, URG.angle_increment, URG.num_beams, URG.range_min, URG.range_max, mount)
    truth = arc(15)
    lidar = np.array([mount.place(*p) for p in truth])
    odo = slipping_odometry(truth)
    so = ScanOdometry()
    fixed = np.array([so.update(r, layout, p).pose for r, p in zip(scans(lidar, ROOM), odo)])
    fxy, fth = increment_errors(fixed, truth)
    assert np.rad2deg(fth).max() < 0.4 and fxy.max() < 0.015


def feed_buffer(buf, truth, odo, rs, t0=100.0):
    """Scans at 10 Hz with odometry at their stamps (then one more odometry sample to release the last)."""
    for k, (p, r) in enumerate(zip(odo, rs)):
        t = t0 + 0.1 * k
        buf.add_odom(t, p, [0.5, 0.8])
        buf.add_scan(t, r, LAYOUT)
    buf.add_odom(t0 + 0.1 * len(odo), odo[-1], [0.5, 0.8])


def test_frame_buffer_windows_carry_the_matched_poses_and_restart_their_chain():
    truth = arc(12)
    odo = slipping_odometry(truth)
    rs = scans(truth, ROOM)
    plain, matched = FrameBuffer(history=10), FrameBuffer(history=10, pose_source="scan-match")
    feed_buffer(plain, truth, odo, rs)
    feed_buffer(matched, truth, odo, rs)
    wp, wm = plain.window(), matched.window()
    np.testing.assert_allclose(wp.poses, odo[-10:], atol=1e-9)          # odometry: the poses as paired
    np.testing.assert_array_equal(wm.ranges, wp.ranges)
    np.testing.assert_array_equal(wm.velocities, wp.velocities)         # the twist is the odometry's
    _, th_p = increment_errors(wp.poses, truth[-10:])
    _, th_m = increment_errors(wm.poses, truth[-10:])
    assert np.rad2deg(th_p).min() > 2.0 and np.rad2deg(th_m).max() < 0.4
    assert matched.scan_match_counts == {"first": 1, "matched": 11} and plain.scan_match_counts == {}
    # deterministic: the same messages give the same poses (node = replay)
    again = FrameBuffer(history=10, pose_source="scan-match")
    feed_buffer(again, truth, odo, rs)
    np.testing.assert_array_equal(again.window().poses, wm.poses)
    # the corrected chain has drifted from the odometry frame; a pose in it maps back through the newest frame
    np.testing.assert_allclose(wm.odom_poses, odo[-10:], atol=1e-9)
    np.testing.assert_array_equal(wp.odom_poses, wp.poses)
    assert np.abs(wm.poses[-1] - odo[-1]).max() > 0.05
    np.testing.assert_allclose(wm.to_odometry_frame(wm.poses[-1]), odo[-1], atol=1e-9)
    ahead = compose(wm.poses[-1], np.array([0.3, 0.1, 0.2]))             # e.g. the predicted reference
    np.testing.assert_allclose(wm.to_odometry_frame(ahead), compose(odo[-1], np.array([0.3, 0.1, 0.2])), atol=1e-9)
    np.testing.assert_array_equal(wp.to_odometry_frame(ahead), ahead)
    # a bag that loops: the buffer restarts, and so does the chain, from the odometry pose of its first frame,
    # so the same messages again give the same window as a fresh buffer
    feed_buffer(matched, truth, odo, rs, t0=50.0)
    assert matched.scan_match_counts["first"] == 2
    np.testing.assert_array_equal(matched.window().poses, wm.poses)


def feed_each(buf, odo, rs, t0=100.0):
    """feed_buffer, one frame at a time -> the Update of each scan's odometry sample (which releases it)."""
    ups = []
    for k, (p, r) in enumerate(zip(odo, rs)):
        buf.add_scan(t0 + 0.1 * k, r, LAYOUT)
        ups.append(buf.add_odom(t0 + 0.1 * k, p, [0.5, 0.8]))
    return ups


def test_auto_pose_source_matches_slipping_odometry_and_keeps_clean_odometry():
    truth = arc(20)
    rs = scans(truth, ROOM)
    cfg = MatchConfig(auto_frames=5)
    # slipping odometry: frame 0 starts the chain, frames 1-5 are judged, frame 5 decides and restarts the buffer
    slip = slipping_odometry(truth)
    auto = FrameBuffer(history=10, pose_source="auto", match_config=cfg)
    ups = feed_each(auto, slip, rs)
    assert [k for k, u in enumerate(ups) if u.reset] == [5] and "auto_scan_match" in ups[5].codes()
    assert [u.accepted for u in ups] == [1] * 20 and auto.pose_source_used == "scan-match"
    assert "leaves" in auto.pose_source_note and "scan matching from here on" in auto.pose_source_note
    assert FrameBuffer(pose_source="auto").pose_source_used is None
    # from the restart on it is a scan-matching buffer fed from frame 5: the same poses, bit for bit
    ref = FrameBuffer(history=10, pose_source="scan-match", match_config=cfg)
    feed_each(ref, slip[5:], rs[5:], t0=100.5)
    np.testing.assert_array_equal(auto.window().poses, ref.window().poses)
    np.testing.assert_allclose(auto.window().odom_poses, slip[-10:], atol=1e-9)
    # before it decided, the frames carried the odometry's poses (what replay and extract recorded of them)
    early = FrameBuffer(history=5, pose_source="auto", match_config=cfg)
    feed_each(early, slip[:5], rs[:5])
    np.testing.assert_allclose(early.window().poses, slip[:5], atol=1e-9)
    assert early.pose_source_used is None and early.pose_source_note is None
    # clean odometry: the correction leaves most of the residual, so the odometry is kept and matching stops
    clean = FrameBuffer(history=10, pose_source="auto", match_config=cfg)
    ups = feed_each(clean, truth, rs)
    assert "auto_odometry" in ups[5].codes() and not any(u.reset for u in ups)
    assert clean.pose_source_used == "odometry" and "poses kept" in clean.pose_source_note
    np.testing.assert_allclose(clean.window().poses, truth[-10:], atol=1e-9)
    assert sum(clean.scan_match_counts.values()) == 6               # frames 0-5 only: matching stopped


def test_auto_choice_counts_only_matched_frames_of_a_moving_robot():
    cfg = MatchConfig(auto_frames=3, auto_ratio=0.8)
    z = np.zeros(3)

    def match(before, after, status="matched"):
        return Match(z, z, status, before, after)
    a = AutoChoice(cfg)
    still, moved, turned = np.zeros(3), np.array([0.01, 0.0, 0.0]), np.array([0.0, 0.0, math.radians(0.5)])
    assert a.observe(match(0.02, 0.01), None, moved) is None              # a chain's first frame: no step
    assert a.observe(match(0.02, 0.01), z, still) is None                 # standing: not counted
    assert a.observe(match(0.02, 0.01, "at_edge"), z, moved) is None      # not matched: not counted
    assert a.shares == []
    assert a.observe(match(0.02, 0.01), z, moved) is None                 # share 0.5
    assert a.observe(match(0.02, 0.019), z, turned) is None               # 0.95
    assert a.observe(match(0.04, 0.024), z, moved) == "scan-match"        # 0.6: median 0.6 < 0.8
    assert a.share == pytest.approx(0.6) and a.observe(match(0.02, 0.01), z, moved) is None   # decided once
    b = AutoChoice(cfg)
    for after in (0.019, 0.018, 0.01):
        got = b.observe(match(0.02, after), z, moved)
    assert got == "odometry" and b.share == pytest.approx(0.9)            # median 0.9 >= 0.8


def test_bad_pose_source_and_config_are_refused():
    with pytest.raises(ValueError, match="pose_source must be one of odometry, scan-match, auto"):
        FrameBuffer(pose_source="icp")
    with pytest.raises(ValueError, match="auto_ratio must be in"):
        MatchConfig(auto_ratio=0.0)
    with pytest.raises(ValueError, match="auto_motion_m and auto_motion_deg"):
        MatchConfig(auto_motion_deg=-1.0)
    with pytest.raises(ValueError, match="max_range must be a positive number"):
        MatchConfig(max_range=0.0)
    with pytest.raises(ValueError, match="score_margin must be in"):
        MatchConfig(score_margin=7.0)


def room_bag(path, n=24):
    """A ROS 1 bag of the room scans with the slipping odometry; -> (path, truth, odometry)."""
    from sogmp_ros.data.bags import BagWriter
    truth = arc(n)
    odo = slipping_odometry(truth)
    with BagWriter(path, "ros1", lidar=URG, pedestrians=False) as w:
        for k, (r, p) in enumerate(zip(scans(truth, ROOM), odo)):
            w.write(10.0 + 0.1 * k, r, p, np.array([0.5, 1.2]))
    return path, truth, odo


def test_extract_and_replay_take_the_pose_source(tmp_path, capsys):
    import json

    import torch

    from sogmp_ros.cli.main import main as sogmp
    from sogmp_ros.core.models import SOGMP, ModelConfig, save_model
    from sogmp_ros.data.dataset import load_dataset
    bag, truth, odo = room_bag(tmp_path / "room.bag")
    for src in ("odometry", "scan-match"):
        assert sogmp(["extract", str(bag), "--out", str(tmp_path / src), "--pose-source", src, "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "scan matching: 23 of 24 frames corrected, 1 started a chain" in printed
    # auto: judged on frames 1-30 by default; this bag is too short, so it keeps the odometry and says so
    assert sogmp(["extract", str(bag), "--out", str(tmp_path / "auto"), "--pose-source", "auto", "--no-progress"]) == 0
    assert "too few frames of motion to judge" in capsys.readouterr().out
    undecided = load_dataset(tmp_path / "auto")
    assert undecided.meta["pose_source"] == "odometry" and undecided.meta["source"]["pose_source"] == "auto"
    plain, matched = load_dataset(tmp_path / "odometry"), load_dataset(tmp_path / "scan-match")
    assert len(plain) == len(matched) == 24
    assert matched.meta["source"]["pose_source"] == "scan-match" and matched.meta["source"]["scan_match"] == {
        "first": 1, "matched": 23}
    assert plain.meta["source"]["scan_match"] == {}
    _, th_p = increment_errors(plain.poses.astype(np.float64), truth)
    _, th_m = increment_errors(matched.poses.astype(np.float64), truth)
    assert np.rad2deg(th_p).min() > 2.0 and np.rad2deg(th_m).max() < 0.4
    # a model trained on the scan-matched frames says so in its card (the node and replay check it)
    from sogmp_ros.core.models import load_model
    for src in ("odometry", "scan-match"):
        assert sogmp(["train", "--data", str(tmp_path / src), "--model", "sogmp", "--out", str(tmp_path / f"{src}.ckpt"),
                      "--steps", "1", "--batch-size", "1", "--device", "cpu", "--precision", "fp32", "--val-every", "0",
                      "--no-progress", "--export", str(tmp_path / f"{src}.pt")]) == 0
        card = load_model(tmp_path / f"{src}.pt")[1]
        assert card["training"]["data"][0]["pose_source"] == src
        assert card.get("pose_source") == (None if src == "odometry" else "scan-match")
    torch.manual_seed(0)
    model = save_model(tmp_path / "m.pt", SOGMP(ModelConfig(model_type="sogmp")), {})
    out = tmp_path / "replay"
    assert sogmp(["replay", str(bag), "--model", str(model), "--pose-source", "scan-match", "--samples", "1",
                  "--horizon", "2", "--no-progress", "--out", str(out)]) == 0
    assert "scan matching: 23 of 24 frames corrected" in capsys.readouterr().out
    m = json.loads((out / "metrics.json").read_text())
    assert m["odometry"]["pose_source"] == "scan-match" and m["odometry"]["scan_match"]["matched"] == 23
    assert m["predictions"] == 24 - 9
    # the published grids sit at the odometry-frame pose of the prediction frame (the planner's frame), not the
    # corrected chain's: eq. 10 over the horizon (2 steps) with the twist (0.5 m/s, 1.2 rad/s) from the newest odometry pose
    from test_replay import read_grids

    from sogmp_ros.core.occgrid import grid_origin
    from sogmp_ros.core.transforms import quaternion_to_yaw
    last = read_grids(out / "predictions")[-1]
    o = last.info.origin
    ref = np.array([odo[-1][0] + 0.1 * np.cos(odo[-1][2]), odo[-1][1] + 0.1 * np.sin(odo[-1][2]), odo[-1][2] + 0.24])
    want = grid_origin(ref)
    yaw = quaternion_to_yaw(o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w)
    np.testing.assert_allclose((o.position.x, o.position.y), want[:2], atol=1e-4)
    assert abs((yaw - want[2] + np.pi) % (2 * np.pi) - np.pi) < 1e-4


def test_a_model_trained_on_scan_matched_poses_warns_when_run_on_raw_odometry(tmp_path, capsys):
    import torch

    from sogmp_ros.cli.main import main as sogmp
    from sogmp_ros.core.models import SOGMP, ModelConfig, save_model
    from sogmp_ros.core.runtime import prepare_predictor
    from sogmp_ros.nodes.predictor_params import predictor_parameters
    torch.manual_seed(0)
    path = save_model(tmp_path / "m.pt", SOGMP(ModelConfig(model_type="sogmp")), {"pose_source": "scan-match"})
    warned = []
    c = {name: default for name, default, *_ in predictor_parameters()}
    c.update(model_type="sogmp", model_path=str(path), engine="torch", device="cpu", pose_source="odometry")
    prepare_predictor(c, warned.append)
    assert len(warned) == 1 and "pose_source=scan-match" in warned[0] and "pose_source=odometry" in warned[0]
    warned.clear()
    for ps in ("scan-match", "auto"):               # auto: judged once it has chosen (node: at its notice)
        prepare_predictor({**c, "pose_source": ps}, warned.append)
    assert warned == []
    # replay with the default (auto): a bag too short to judge keeps the odometry, which this model did not learn on
    bag, _, _ = room_bag(tmp_path / "room.bag", n=12)
    assert sogmp(["replay", str(bag), "--model", str(path), "--samples", "1", "--horizon", "1", "--no-progress",
                  "--out", str(tmp_path / "r")]) == 0
    out, err = capsys.readouterr()
    assert "too few frames of motion to judge" in out
    assert "warning:" in err and "pose_source=odometry" in err and "--pose-source scan-match" in err
    # a bag long enough for auto to see the slipping odometry: it matches, as the model learned, and nothing is warned
    bag, _, _ = room_bag(tmp_path / "long.bag", n=40)
    assert sogmp(["replay", str(bag), "--model", str(path), "--samples", "1", "--horizon", "1", "--no-progress",
                  "--out", str(tmp_path / "r2")]) == 0
    out, err = capsys.readouterr()
    assert "scan matching from here on" in out and "warning:" not in err
