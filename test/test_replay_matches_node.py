"""Replay and the live node give the same grids for the same messages and seed."""
import threading
import time

import numpy as np
import pytest
import rclpy
import torch
from nav_msgs.msg import OccupancyGrid
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from sogmp_ros.cli.main import main as sogmp
from sogmp_ros.core.models import SOGMP, ModelConfig, save_model
from sogmp_ros.data.bags import BagWriter, iter_scan_odom
from sogmp_ros.nodes.predictor import PredictorNode
from sogmp_ros.sim.runner import Simulation, stack_frames
from sogmp_ros.tools.play import _to_ros

pytestmark = pytest.mark.timeout(180)


# the same run as seen by the lidar at the robot's origin, by one mounted off-centre, turned and upside down
# (its scans mirrored, the mount given to both), and by a lidar in another frame with no mount given (both warn);
# "poses": odometry with a zero twist, both told to take the velocity from the poses (velocity_source);
# "scan-match": both correct the odometry by scan matching (pose_source); "auto": a longer run whose odometry
# over-turns 1.5-fold plus 1.1 degrees per frame, both judging it (pose_source auto), switching and restarting alike
CASES = {"origin": ("base_link", None), "mounted": ("laser", (0.15, -0.05, 0.3)), "unmounted": ("laser", None),
         "poses": ("base_link", None), "scan-match": ("base_link", None), "auto": ("base_link", None)}
FRAMES = {"auto": 45}


def over_turning(poses):
    """Odometry poses whose increments turn 1.5 times the truth's plus 0.02 rad (float32 like the run's)."""
    from sogmp_ros.core.se2 import compose, relative
    truth, odo = poses.astype(np.float64), [poses[0].astype(np.float64)]
    for p, q in zip(truth[:-1], truth[1:]):
        d = relative(p, q)
        odo.append(compose(odo[-1], np.array([d[0], d[1], 1.5 * d[2] + 0.02])))
    return np.array(odo, dtype=poses.dtype)


@pytest.mark.parametrize("case", list(CASES))
def test_replay_and_node_agree(tmp_path, case):
    scan_frame, mount = CASES[case]
    torch.manual_seed(1)
    model = SOGMP(ModelConfig(model_type="sogmp++"))
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(2.0)                      # outputs that depend on inputs and noise
    mpath = save_model(tmp_path / "m.pt", model, {})
    sim = Simulation("lobby", seed=4)
    n = FRAMES.get(case, 13)
    sim.reset(episode=0, length=n)
    a = stack_frames(list(sim.frames(n)))
    if case == "auto":
        a = {**a, "poses": over_turning(a["poses"])}
    bag = tmp_path / "b"
    if case == "poses":
        a = {**a, "velocities": np.zeros_like(a["velocities"])}
    if scan_frame != "base_link":
        a = {**a, "scans": np.ascontiguousarray(a["scans"][:, ::-1])}   # upside down: beams mirrored
    with BagWriter(bag, "mcap", lidar=sim.lidar, pedestrians=False, scan_frame=scan_frame) as w:
        w.write_arrays(a)
    mount_params = [] if mount is None else [Parameter("sensor_mount", value=list(mount)),
                                             Parameter("sensor_upside_down", value=True)]
    mount_args = [] if mount is None else ["--sensor-mount", *map(str, mount), "--upside-down"]
    if case == "poses":   # not a mount: the odometry parameter, on both sides
        mount_params, mount_args = [Parameter("velocity_source", value="poses")], ["--velocity-source", "poses"]
    if case in ("scan-match", "auto"):
        mount_params, mount_args = [Parameter("pose_source", value=case)], ["--pose-source", case]

    ctx = Context()
    rclpy.init(context=ctx)
    node = PredictorNode(context=ctx, parameter_overrides=[
        Parameter("model_path", value=str(mpath)), Parameter("model_type", value="sogmp++"),
        Parameter("num_samples", value=3), Parameter("horizon", value=2), Parameter("seed", value=11), *mount_params])
    io = rclpy.create_node("sogmp_test_agree", context=ctx)
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan
    pubs = {"scan": io.create_publisher(LaserScan, "scan", 10), "odom": io.create_publisher(Odometry, "odom", 10)}
    got = {}
    qos = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    io.create_subscription(OccupancyGrid, "prediction/mean",
                           lambda m: got.__setitem__(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m), qos)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(io)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    try:
        deadline = time.monotonic() + 20
        while (pubs["scan"].get_subscription_count() < 1 or node.pub_mean.get_subscription_count() < 1) \
                and time.monotonic() < deadline:
            time.sleep(0.1)
        for m in iter_scan_odom(bag):                 # one message at a time, waiting for each prediction
            accepted, before = node.buffer.frames_accepted, len(got)
            pubs[m.kind].publish(_to_ros(m.kind, m.msg, LaserScan, Odometry))
            if m.kind == "odom":                       # the odometry at a scan's stamp completes its frame
                deadline = time.monotonic() + 10
                while node.buffer.frames_accepted == accepted and time.monotonic() < deadline:
                    time.sleep(0.01)
                if node.buffer.ready:
                    deadline = time.monotonic() + 30
                    while len(got) == before and time.monotonic() < deadline:
                        time.sleep(0.02)
            else:
                time.sleep(0.02)
        warned = node.counts["scan_frame"]
        matched = node.buffer.scan_match_counts
        used = node.buffer.pose_source_used
        twist_warned = node.counts["twist_mismatch"]
    finally:
        node.close()
        ex.shutdown()
        th.join(5)              # the spin thread ends before its nodes go away
        node.destroy_node()
        io.destroy_node()
        rclpy.shutdown(context=ctx)
    # 13 frames: 4 full windows. auto: frame 0 starts the chain, frames 1-30 are judged, and frame 30 decides and
    # restarts the buffer with itself: windows end at frames 9-29 and 39-44
    assert len(got) == (4 if case != "auto" else (30 - 9) + (45 - 30 - 9)), sorted(got)
    # every other case runs the default, auto, which 13 frames do not let decide: the odometry's poses, matched beside
    assert used == {"auto": "scan-match", "scan-match": "scan-match"}.get(case)
    assert (warned > 0) == (case == "unmounted")         # a scan frame the mount does not account for
    assert twist_warned == 0
    assert matched.get("matched", 0) >= 12

    out = tmp_path / "replay"
    assert sogmp(["replay", str(bag), "--out", str(out), "--model", str(mpath), "--samples", "3", "--horizon", "2",
                  "--seed", "11", "--no-progress", *mount_args]) == 0
    import json
    replay_warnings = json.loads((out / "metrics.json").read_text())["warnings"]
    assert ("mount_unknown" in replay_warnings) == (case == "unmounted") and "twist_mismatch" not in replay_warnings
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    replayed = {}
    with AnyReader([out / "predictions"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for c, _, raw in r.messages(connections=[c for c in r.connections if c.topic == "prediction/mean"]):
            msg = r.deserialize(raw, c.msgtype)
            replayed[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = msg
    assert sorted(replayed) == sorted(got)
    spread = 0
    for stamp, live in got.items():
        rep = replayed[stamp]
        assert np.array_equal(np.asarray(live.data, dtype=np.int8), np.asarray(rep.data, dtype=np.int8))
        assert live.info.origin.position.x == pytest.approx(rep.info.origin.position.x, abs=1e-9)
        assert live.info.origin.position.y == pytest.approx(rep.info.origin.position.y, abs=1e-9)
        spread += int(np.ptp(np.asarray(live.data, dtype=np.int16)))
    assert spread > 0, "grids must carry information for the comparison to mean anything"
    if mount is not None:   # the grids sit at the lidar's predicted pose: the robot's, moved by the mount
        from sogmp_ros.core.occgrid import grid_origin
        from sogmp_ros.core.transforms import quaternion_to_yaw
        last = max(got)
        x, y, th = a["poses"][-1].astype(np.float64)
        v, w_ = a["velocities"][-1].astype(np.float64)
        rx, ry, rth = x + v * np.cos(th) * 0.2, y + v * np.sin(th) * 0.2, th + w_ * 0.2
        ref = (rx + np.cos(rth) * mount[0] - np.sin(rth) * mount[1], ry + np.sin(rth) * mount[0] + np.cos(rth) * mount[1],
               rth + mount[2])
        o = got[last].info.origin
        assert (o.position.x, o.position.y, quaternion_to_yaw(o.orientation.x, o.orientation.y, o.orientation.z,
                                                             o.orientation.w)) == pytest.approx(grid_origin(ref), abs=1e-4)
