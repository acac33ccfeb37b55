"""The velocity eq. 10 predicts the future frame from: the odometry twist, checked against the motion of the
odometry's own poses (``twist_mismatch``), or those poses' velocity (``velocity_source="poses"``)."""
import math

import numpy as np
import pytest

from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.core.stream import FrameBuffer

L = ScanLayout.from_fields(-math.pi / 2, math.pi / 179, 180, 0.05, 10.0)


def unicycle(t, v=0.6, w=0.3, x0=1.0, y0=-2.0, th0=0.4):
    """Exact pose of a robot driving at constant v (m/s) and w (rad/s)."""
    th = th0 + w * t
    return np.array([x0 + v / w * (math.sin(th) - math.sin(th0)), y0 - v / w * (math.cos(th) - math.cos(th0)), th])


def run(buf, seconds, rate, pose, twist, scans=True):
    """Odometry at ``rate`` Hz and a 10 Hz scan between samples; returns the twist_mismatch notices."""
    out = []
    for k in range(int(seconds * rate) + 1):
        t = k / rate
        out += [n for n in buf.add_odom(t, pose(t), twist(t)).notices if n.code == "twist_mismatch"]
        if scans and k % max(int(rate / 10), 1) == 0:
            buf.add_scan(t - 0.003, np.full(180, 2.0, dtype=np.float32), L)
    return out


@pytest.mark.parametrize("rate", [10.0, 50.0])
def test_a_zero_twist_is_warned_about_and_the_poses_give_the_velocity(rate):
    zero = lambda t: (0.0, 0.0, 0.0)
    warned = run(FrameBuffer(history=10), 3.0, rate, unicycle, zero)
    assert len(warned) == 1 and warned[0].warning and warned[0].stamp <= 1.5
    msg = warned[0].message
    assert "the twist is zero while the poses move" in msg and "velocity_source poses" in msg and "\n" not in msg
    assert "0.60 m/s" in msg                                            # the poses' speed, measured
    buf = FrameBuffer(history=10, velocity_source="poses")
    assert run(buf, 3.0, rate, unicycle, zero) == []
    w = buf.window()
    # a chord of a constant-(v, w) arc over s seconds is v s sin(w s / 2) / (w s / 2) long, along the mean
    # heading: the poses' speed is v to 1e-4 for s <= 0.2 s, their turn rate w exactly
    np.testing.assert_allclose(w.velocities, np.tile([0.6, 0.3], (10, 1)), rtol=0, atol=1e-3)
    np.testing.assert_allclose(w.poses, np.stack([unicycle(t) for t in w.stamps]), atol=2e-3)


def test_a_twist_in_the_other_frame_convention_names_the_flag():
    heading, v = 1.2, 0.8
    straight = lambda t: np.array([v * t * math.cos(heading), v * t * math.sin(heading), heading])
    odom_frame = lambda t: (v * math.cos(heading), v * math.sin(heading), 0.0)
    warned = run(FrameBuffer(history=10), 3.0, 20.0, straight, odom_frame)
    assert len(warned) == 1 and "set twist_in_odom_frame true" in warned[0].message
    assert run(FrameBuffer(history=10, twist_in_odom_frame=True), 3.0, 20.0, straight, odom_frame) == []
    robot_frame = lambda t: (v, 0.0, 0.0)                               # and the other way round
    warned = run(FrameBuffer(history=10, twist_in_odom_frame=True), 3.0, 20.0, straight, robot_frame)
    assert len(warned) == 1 and "set twist_in_odom_frame false" in warned[0].message


def test_noisy_but_consistent_odometry_and_a_robot_standing_still_are_not_warned_about():
    rng = np.random.default_rng(0)
    noisy_pose = lambda t: unicycle(t) + rng.normal(0.0, [0.005, 0.005, 0.003])     # 5 mm, 0.2 degree jitter
    noisy_twist = lambda t: np.array([0.6, 0.0, 0.3]) + rng.normal(0.0, [0.03, 0.0, 0.03])
    assert run(FrameBuffer(history=10), 20.0, 50.0, noisy_pose, noisy_twist) == []
    assert run(FrameBuffer(history=10), 20.0, 10.0, lambda t: np.array([3.0, 1.0, 2.0]),
               lambda t: (0.0, 0.0, 0.0)) == []


def test_a_lasting_mismatch_is_repeated_every_10_s_and_a_reset_starts_the_check_again():
    zero = lambda t: (0.0, 0.0, 0.0)
    buf = FrameBuffer(history=10)
    warned = run(buf, 25.0, 10.0, unicycle, zero, scans=False)
    assert len(warned) == 3 and np.diff([n.stamp for n in warned]) == pytest.approx([10.0, 10.0], abs=0.11)
    later = lambda t: unicycle(t - 100.0)
    buf.add_odom(100.0 - 30.0, later(70.0), zero(0))    # time jumps back by 30 s: everything is forgotten
    warned = [n for k in range(1, 20) for n in buf.add_odom(70.0 + k / 10, later(70.0 + k / 10), zero(0)).notices
              if n.code == "twist_mismatch"]
    assert len(warned) == 1


def test_a_bad_velocity_source_is_refused_in_one_line():
    with pytest.raises(ValueError, match="velocity_source must be one of twist, poses, got 'gps'"):
        FrameBuffer(velocity_source="gps")


@pytest.fixture(scope="module")
def run16():
    from sogmp_ros.sim.runner import Simulation, stack_frames
    sim = Simulation("lobby", seed=4)
    sim.reset(episode=0, length=16)
    return stack_frames(list(sim.frames(16))), sim.lidar


def test_replay_of_a_bag_whose_twist_is_zero(tmp_path, run16, capsys):
    """Zero twist in the bag: replay warns and its grids sit in the wrong frames; --velocity-source poses
    recovers the run's own predictions, frame by frame (the bag's poses are exact)."""
    from pathlib import Path

    from sogmp_ros.cli.main import main as sogmp
    from sogmp_ros.data.bags import BagWriter
    from test_replay import metrics, read_grids
    a, lidar = run16
    bags = {}
    for name, zero in (("true", False), ("zero", True)):
        with BagWriter(tmp_path / name, "mcap", lidar=lidar, pedestrians=False) as w:
            for k in range(len(a["stamps"])):
                w.write(a["stamps"][k], a["scans"][k], a["poses"][k], 0 * a["velocities"][k] if zero
                        else a["velocities"][k])
        bags[name] = tmp_path / name
    model = str(Path(__file__).resolve().parents[1] / "models" / "sogmp_pp.pt")
    grids, ms = {}, {}
    for name, bag, extra in (("true", bags["true"], []), ("zero", bags["zero"], []),
                             ("poses", bags["zero"], ["--velocity-source", "poses"])):
        assert sogmp(["replay", str(bag), "--out", str(tmp_path / f"out_{name}"), "--model", model, "--debug-topics",
                      "--engine", "torch", "--samples", "2", "--horizon", "2", "--seed", "3", "--no-progress",
                      *extra]) == 0
        grids[name] = np.stack([np.asarray(g.data) for g in read_grids(tmp_path / f"out_{name}" / "predictions",
                                                                        "prediction/input")])
        ms[name] = metrics(tmp_path / f"out_{name}")
    assert not ms["true"]["warnings"] and not ms["poses"]["warnings"]
    assert ms["zero"]["warnings"] == {"twist_mismatch": 1}
    assert "twist_mismatch x1" in capsys.readouterr().err
    odometry = ms["poses"]["odometry"]                 # replay's default pose source is auto (session 29)
    assert odometry.pop("scan_match")["matched"] > 0   # matching ran while auto judged the odometry
    assert odometry == {"twist_in_odom_frame": False, "velocity_source": "poses", "pose_source": "auto",
                        "pose_source_used": odometry["pose_source_used"], "pose_source_auto": odometry["pose_source_auto"]}
    assert odometry["pose_source_used"] in (None, "odometry")      # clean simulated odometry is never matched
    differ = {name: (grids[name] != grids["true"]).mean() for name in ("zero", "poses")}
    assert grids["true"].shape[0] == 7 and grids["zero"].shape == grids["poses"].shape == grids["true"].shape
    # measured: 3.9 % of the input cells differ with the zero twist, 0.3 % with the poses' velocity (the
    # simulated robot accelerates, and a backward difference over 0.1 s lags its twist a little)
    assert differ["zero"] > 0.02 and differ["poses"] < 0.25 * differ["zero"]

    # extract: the dataset's velocities are the poses', and meta.json says so
    import json
    assert sogmp(["extract", str(bags["zero"]), "--out", str(tmp_path / "ds"), "--velocity-source", "poses",
                  "--no-progress"]) == 0
    meta = json.loads((tmp_path / "ds" / "meta.json").read_text())
    assert meta["source"]["velocity_source"] == "poses" and not meta["source"]["warnings"]
    vel = np.load(tmp_path / "ds" / "velocities.npy")
    assert len(vel) == 16
    err = np.abs(vel[1:] - a["velocities"][1:])
    # measured: the poses' velocity is the twist to 1e-5 at 12 of the 15 frames; at the other three the simulated
    # robot changed speed within the frame and the backward difference is half a step behind (<= 0.125)
    assert (err.max(axis=1) < 1e-3).sum() >= 12 and err.max() < 0.15
    assert sogmp(["extract", str(bags["zero"]), "--out", str(tmp_path / "ds0"), "--no-progress"]) == 0
    assert "twist_mismatch x1" in capsys.readouterr().err
