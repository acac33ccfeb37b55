"""Bags: replay (all formats, presets, layouts, odometry rates, clock jumps, errors), extract, play."""
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from sogmp_ros.cli.main import main as sogmp
from sogmp_ros.core.models import SOGMP, ModelConfig, save_model
from sogmp_ros.core.occgrid import grid_origin
from sogmp_ros.core.transforms import quaternion_to_yaw
from sogmp_ros.data.bags import BagWriter
from sogmp_ros.data.dataset import WindowIndex, load_dataset
from sogmp_ros.sim.lidar import LidarConfig
from sogmp_ros.sim.runner import Simulation, stack_frames

pytestmark = pytest.mark.timeout(240)
REAL = Path(__file__).resolve().parents[1] / "data" / "real"
FAST = ["--samples", "1", "--horizon", "2", "--no-progress"]


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    torch.manual_seed(0)
    return str(save_model(tmp_path_factory.mktemp("m") / "m.pt", SOGMP(ModelConfig(model_type="sogmp")), {}))


def sim_frames(n=14, lidar=None, seed=2):
    sim = Simulation("lobby", seed=seed, lidar=lidar)
    sim.reset(episode=0, length=n)
    return stack_frames(list(sim.frames(n))), sim.lidar


def write(path, fmt, arrays, lidar, topics="default", odom_rate=None, stamp_offset=0.0):
    """Scans at the frames' stamps; odometry with each scan, or at ``odom_rate`` Hz (interpolated)."""
    with BagWriter(path, fmt, lidar=lidar, topics=topics, pedestrians=False) as w:
        st = arrays["stamps"] + stamp_offset
        if odom_rate is None:
            for k in range(len(st)):
                w.write(st[k], arrays["scans"][k], arrays["poses"][k], arrays["velocities"][k])
            return path
        for k in range(len(st)):
            w.write_scan(st[k], arrays["scans"][k])
        t = np.arange(st[0], st[-1] + 1e-9, 1.0 / odom_rate)
        poses = np.stack([np.interp(t, st, arrays["poses"][:, i]) for i in range(3)], -1)
        vels = np.stack([np.interp(t, st, arrays["velocities"][:, i]) for i in range(2)], -1)   # as the poses move
        for ti, p, v in zip(t, poses, vels):
            w.write_odom(ti, p, v)
    return path


def read_grids(bag_dir, topic="prediction/mean"):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out = []
    with AnyReader([Path(bag_dir)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for c, _, raw in r.messages(connections=[c for c in r.connections if c.topic == topic]):
            out.append(r.deserialize(raw, c.msgtype))
    return out


def metrics(out):
    import json
    return json.loads((Path(out) / "metrics.json").read_text())


@pytest.mark.parametrize("fmt", ["ros1", "sqlite3", "mcap"])
def test_replay_every_format_writes_one_grid_per_full_buffer(fmt, tmp_path, model):
    a, lidar = sim_frames(13)
    bag = write(tmp_path / ("b.bag" if fmt == "ros1" else "b"), fmt, a, lidar)
    out = tmp_path / "out"
    assert sogmp(["replay", str(bag), "--out", str(out), "--model", model, *FAST]) == 0
    m = metrics(out)
    assert m["frames"] == 13 and m["full_buffers"] == 4 and m["predictions"] == 4
    grids = read_grids(out / "predictions")
    assert len(grids) == m["full_buffers"] == len(read_grids(out / "predictions", "prediction/std"))
    g = grids[-1]
    assert (g.info.width, g.info.height, g.header.frame_id) == (64, 64, "odom")
    assert g.info.resolution == pytest.approx(0.1)
    # origin: the grid corner at the pose predicted 2 steps after the newest scan (eq. 10)
    x, y, th = a["poses"][-1].astype(np.float64)
    v, w = a["velocities"][-1].astype(np.float64)
    ref = (x + v * np.cos(th) * 0.2, y + v * np.sin(th) * 0.2, th + w * 0.2)
    o = g.info.origin
    assert (o.position.x, o.position.y, quaternion_to_yaw(o.orientation.x, o.orientation.y, o.orientation.z,
                                                         o.orientation.w)) == pytest.approx(grid_origin(ref), abs=1e-4)
    ns = g.header.stamp.sec * 10**9 + g.header.stamp.nanosec
    assert ns == pytest.approx(a["stamps"][-1] * 1e9, abs=2)
    assert (out / "preview.gif").stat().st_size > 1000
    assert set(m["per_horizon"]) == {"model", "last-frame", "local-map", "last-or-map"} and len(m["per_horizon"]["model"]["wmse"]["mean"]) == 2
    # every value, one row per prediction (paired across predictors); its column means are metrics.json's
    z = np.load(out / "per_prediction.npz")
    assert set(z.files) == {f"{p}|{k}" for p in m["per_horizon"] for k in ("wmse", "ssim", "ospa", "targets", "targets_true")}
    for key in z.files:
        p, k = key.split("|")
        assert z[key].shape == (4, 2)
        col = m["per_horizon"][p][k]
        assert np.isfinite(z[key]).sum(0).tolist() == col["n"]
        assert np.nanmean(z[key], 0) == pytest.approx([x for x in col["mean"]], abs=1e-5)


def test_scand_jackal_preset_360_degree_scans(tmp_path, model):
    a, lidar = sim_frames(12, LidarConfig(num_beams=1800, fov_deg=360.0))
    bag = write(tmp_path / "j.bag", "ros1", a, lidar, topics="scand-jackal")
    out = tmp_path / "out"
    assert sogmp(["replay", str(bag), "--preset", "scand-jackal", "--out", str(out), "--model", model,
                  "--debug-topics", *FAST]) == 0
    assert metrics(out)["predictions"] == 3
    inp = read_grids(out / "predictions", "prediction/input")
    assert len(inp) == 3 and max(inp[-1].data) == 100
    # without the preset: the bag's only LaserScan and Odometry topics, the same predictions
    assert sogmp(["replay", str(bag), "--out", str(tmp_path / "o2"), "--model", model, *FAST]) == 0
    assert metrics(tmp_path / "o2")["scan_topic"] == "/velodyne_2dscan" and metrics(tmp_path / "o2")["predictions"] == 3
    # a topic given that is not there: a clear error naming it
    assert sogmp(["replay", str(bag), "--scan-topic", "/scan", "--out", str(tmp_path / "o3"), "--model", model,
                  *FAST]) == 2


def test_180_degree_181_beam_scans(tmp_path, model):
    a, lidar = sim_frames(11, LidarConfig(num_beams=181, fov_deg=180.0))
    bag = write(tmp_path / "b", "mcap", a, lidar)
    assert sogmp(["replay", str(bag), "--out", str(tmp_path / "o"), "--model", model, *FAST]) == 0
    assert metrics(tmp_path / "o")["predictions"] == 2
    assert (tmp_path / "o" / "preview.gif").exists()
    # --preview-frames 0: the same replay without the preview (it used to fail after writing the metrics)
    assert sogmp(["replay", str(bag), "--out", str(tmp_path / "p"), "--model", model, "--preview-frames", "0", *FAST]) == 0
    assert metrics(tmp_path / "p")["predictions"] == 2 and not (tmp_path / "p" / "preview.gif").exists()
    assert sogmp(["replay", str(bag), "--out", str(tmp_path / "q"), "--model", model, "--preview-frames", "-1", *FAST]) == 2


@pytest.mark.parametrize("rate,frames", [(80.0, 13), (5.0, 13)])
def test_odometry_at_80_and_5_hz_is_interpolated(rate, frames, tmp_path, model):
    a, lidar = sim_frames(13)
    bag = write(tmp_path / "b", "mcap", a, lidar, odom_rate=rate)
    assert sogmp(["replay", str(bag), "--out", str(tmp_path / "o"), "--model", model, *FAST]) == 0
    m = metrics(tmp_path / "o")
    assert m["frames"] == frames and m["predictions"] == frames - 9 and not m["warnings"]


def test_too_sparse_odometry_warns_clearly(tmp_path, model, capsys):
    a, lidar = sim_frames(13)
    bag = write(tmp_path / "b", "mcap", a, lidar, odom_rate=0.4)
    rc = sogmp(["replay", str(bag), "--out", str(tmp_path / "o"), "--model", model, *FAST])
    err = capsys.readouterr().err
    assert rc == 1 and "odom_stale" in err and "odometry" in err


def test_clock_jumping_back_splits_and_keeps_going(tmp_path, model):
    a, lidar = sim_frames(12)
    bag = tmp_path / "loop"
    with BagWriter(bag, "mcap", lidar=lidar, pedestrians=False) as w:
        for off in (0.0, -a["stamps"][-1] - 5.0 + a["stamps"][0]):      # header stamps of pass 2: 5 s before pass 1
            w.log_offset = -off + (a["stamps"][-1] - a["stamps"][0]) + 1.0 if off else 0.0   # log time runs on
            for k in range(12):
                w.write(a["stamps"][k] + off + 100.0, a["scans"][k], a["poses"][k], a["velocities"][k])
    out = tmp_path / "o"
    assert sogmp(["replay", str(bag), "--out", str(out), "--model", model, *FAST]) == 0
    m = metrics(out)
    assert m["warnings"].get("time_backwards", 0) >= 1
    # both passes are replayed (the message that reveals the jump may be dropped with the reset)
    assert m["frames"] >= 23 and m["full_buffers"] == m["predictions"] >= 5


def test_bad_bags_give_one_line_errors(tmp_path, model, capsys):
    a, lidar = sim_frames(11)
    good = write(tmp_path / "g.bag", "ros1", a, lidar)
    cases = {"no topic /nope": ["--scan-topic", "/nope"],
             "has type nav_msgs/msg/Odometry": ["--scan-topic", "/odom"]}
    for text, extra in cases.items():
        assert sogmp(["replay", str(good), "--out", str(tmp_path / "o"), "--model", model, *extra, *FAST]) == 2
        err = capsys.readouterr().err.strip()
        assert text in err and len(err.splitlines()) == 1 and str(good) in err
    empty = tmp_path / "empty"
    BagWriter(empty, "mcap", lidar=lidar, pedestrians=False).close()
    assert sogmp(["replay", str(empty), "--out", str(tmp_path / "o"), "--model", model, *FAST]) == 2
    assert "no messages" in capsys.readouterr().err
    trunc = tmp_path / "t.bag"
    trunc.write_bytes(good.read_bytes()[: good.stat().st_size // 3])
    assert sogmp(["replay", str(trunc), "--out", str(tmp_path / "o"), "--model", model, *FAST]) == 2
    err = capsys.readouterr().err.strip()
    assert str(trunc) in err and len(err.splitlines()) == 1
    assert sogmp(["replay", str(tmp_path / "missing.bag"), "--out", str(tmp_path / "o"), "--model", model]) == 2
    assert "not found" in capsys.readouterr().err


def test_real_bag_replays_and_extracts(tmp_path, model):
    out = tmp_path / "o"
    assert sogmp(["replay", str(REAL / "mines_exp2.bag"), "--scan-topic", "/scan", "--odom-topic", "/odom",
                  "--out", str(out), "--model", model, "--duration", "2.5", *FAST]) == 0
    m = metrics(out)
    assert m["predictions"] == m["full_buffers"] >= 5
    assert m["scans"] >= 24 and m["kept_fraction"] >= 0.97 and m["frames"] <= m["scans"]
    ds = tmp_path / "ds"
    assert sogmp(["extract", str(REAL / "mines_exp2.bag"), "--out", str(ds), "--no-progress"]) == 0
    d = load_dataset(ds)
    # 641 scans with jittery stamps (56-144 ms): the adaptive resampling keeps >= 97 % of them
    assert d.num_beams == 682 and len(d) >= 0.97 * 641 and d.meta["source"]["bags"] == [str(REAL / "mines_exp2.bag")]
    assert np.isinf(d.scans).any() and (d.scans[np.isfinite(d.scans)] >= 0.02).all()   # invalid -> inf
    gaps = np.diff(d.stamps)
    assert abs(np.median(gaps) - 0.1) < 0.01 and (gaps >= 0.05).all() and (gaps < 0.35).all()
    # pose_source auto (the default) chose scan matching once it had judged the rover's slipping odometry, which
    # restarted the stream: two episodes, the first on the odometry's poses
    assert d.meta["pose_source"] == "scan-match" and d.meta["source"]["pose_source"] == "auto"
    sizes = np.bincount(d.episodes)
    assert len(sizes) == 2 and 30 <= sizes[0] <= 120          # 30 frames of motion, after it stood still (69)
    assert len(WindowIndex(d)) == sum(n - 19 for n in sizes)


def test_extract_refuses_a_bag_without_usable_scans(tmp_path, capsys):
    a, lidar = sim_frames(25)
    a = dict(a, scans=np.full_like(a["scans"], np.nan))                  # a lidar that returns nothing
    bag = write(tmp_path / "dead.bag", "ros1", a, lidar)
    assert sogmp(["extract", str(bag), "--out", str(tmp_path / "ds"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no usable scans" in err and str(bag) in err
    assert not (tmp_path / "ds").exists()                                 # nothing half-written


def test_extract_splits_episodes_and_trains(tmp_path):
    a, lidar = sim_frames(25)
    b1 = write(tmp_path / "a.bag", "ros1", a, lidar)
    b2 = write(tmp_path / "b", "mcap", a, lidar, stamp_offset=100.0)
    ds = tmp_path / "ds"
    assert sogmp(["extract", str(b1), str(b2), "--out", str(ds), "--no-progress"]) == 0
    d = load_dataset(ds)
    assert len(d) == 50 and sorted(set(d.episodes.tolist())) == [0, 1]
    np.testing.assert_array_equal(d.scans[:25][np.isfinite(d.scans[:25])], a["scans"][np.isfinite(a["scans"])])
    assert len(WindowIndex(d)) == 2 * (25 - 19)


def test_play_into_predictor_subprocess(tmp_path, model):
    """`sogmp play` drives the live predictor end to end (no rosbag2 needed)."""
    import rclpy
    from nav_msgs.msg import OccupancyGrid
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from sogmp_ros.tools.play import play
    a, lidar = sim_frames(16)
    bag = write(tmp_path / "p", "mcap", a, lidar)
    params = tmp_path / "p.yaml"
    params.write_text(f"sogmp_predictor:\n  ros__parameters:\n    model_type: sogmp\n    model_path: '{model}'\n"
                      "    num_samples: 1\n    horizon: 2\n    seed: 3\n")
    proc = subprocess.Popen([sys.executable, "-m", "sogmp_ros.nodes.predictor", "--ros-args", "--params-file",
                             str(params)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("sogmp_test_play", context=ctx)
    got = []
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(OccupancyGrid, "prediction/mean", got.append, qos)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    try:
        deadline = time.monotonic() + 60
        while node.count_subscribers("/scan") < 1 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert node.count_subscribers("/scan") >= 1, "predictor did not come up"
        sent = play(bag, "/scan", "/odom", rate=2.0, node=node)
        assert sent == 32
        deadline = time.monotonic() + 60
        while not got and time.monotonic() < deadline:
            time.sleep(0.2)
        assert got and got[-1].info.width == 64 and got[-1].header.frame_id == "odom"
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
        ex.shutdown()
        th.join(10)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert proc.returncode == 0, out[-2000:]
    assert "Traceback" not in out
