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


def test_replay_and_node_agree(tmp_path):
    torch.manual_seed(1)
    model = SOGMP(ModelConfig(model_type="sogmp++"))
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(2.0)                      # outputs that depend on inputs and noise
    mpath = save_model(tmp_path / "m.pt", model, {})
    sim = Simulation("lobby", seed=4)
    sim.reset(episode=0, length=13)
    a = stack_frames(list(sim.frames(13)))
    bag = tmp_path / "b"
    with BagWriter(bag, "mcap", lidar=sim.lidar, pedestrians=False) as w:
        w.write_arrays(a)

    ctx = Context()
    rclpy.init(context=ctx)
    node = PredictorNode(context=ctx, parameter_overrides=[
        Parameter("model_path", value=str(mpath)), Parameter("model_type", value="sogmp++"),
        Parameter("num_samples", value=3), Parameter("horizon", value=2), Parameter("seed", value=11)])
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
    finally:
        node.close()
        ex.shutdown()
        th.join(5)              # the spin thread ends before its nodes go away
        node.destroy_node()
        io.destroy_node()
        rclpy.shutdown(context=ctx)
    assert len(got) == 4, sorted(got)

    out = tmp_path / "replay"
    assert sogmp(["replay", str(bag), "--out", str(out), "--model", str(mpath), "--samples", "3", "--horizon", "2",
                  "--seed", "11", "--no-progress"]) == 0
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
