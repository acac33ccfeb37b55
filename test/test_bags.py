"""Bags of simulator runs in ROS 1, ROS 2 sqlite3 and ROS 2 mcap read back through AnyReader."""
import glob
import os
import shutil

import numpy as np
import pytest

from sogmp_ros.data.bags import BagError, BagWriter, iter_scan_odom, odom_pose_velocity, scan_ranges, write_bag
from sogmp_ros.sim import Simulation

FORMATS = [("ros1", "run.bag"), ("sqlite3", "run_sqlite3"), ("mcap", "run_mcap")]


@pytest.fixture(scope="module")
def run():
    sim = Simulation("lobby", seed=3, num_peds=6, episode_frames=25)
    return sim, list(sim.frames(40))  # two episodes (a stamp jump between them)


@pytest.fixture(scope="module")
def bags(run, tmp_path_factory):
    sim, frames = run
    d = tmp_path_factory.mktemp("bags")
    out = {}
    for fmt, name in FORMATS:
        assert write_bag(d / name, frames, fmt, lidar=sim.lidar) == 40
        out[fmt] = d / name
    return out


@pytest.mark.parametrize("fmt", [f for f, _ in FORMATS])
def test_bag_roundtrip_identical_scans_and_stamps(run, bags, fmt):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    sim, frames = run
    with AnyReader([bags[fmt]], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        topics = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        assert topics == {"/scan": ("sensor_msgs/msg/LaserScan", 40), "/odom": ("nav_msgs/msg/Odometry", 40),
                          "/pedestrians": ("geometry_msgs/msg/PoseArray", 40)}
        scans, log_times, peds = [], [], []
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/scan":
                scans.append(msg)
                log_times.append(t)
            elif conn.topic == "/pedestrians":
                peds.append(np.array([[p.position.x, p.position.y] for p in msg.poses]))
                assert msg.header.frame_id == "odom"
    expect_ns = [int(round(f.stamp * 1e9)) for f in frames]
    assert [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in scans] == expect_ns
    assert log_times == expect_ns
    for m, f in zip(scans, frames):
        np.testing.assert_array_equal(scan_ranges(m), f.scan)  # bit-identical, inf included
        assert m.header.frame_id == "base_link"
        assert len(m.ranges) == 1080 and m.angle_min == pytest.approx(np.deg2rad(-135))
        assert m.angle_increment == pytest.approx(np.deg2rad(270) / 1079)
        assert m.range_min == pytest.approx(0.1) and m.range_max == pytest.approx(30.0)
    for p, f in zip(peds, frames):
        np.testing.assert_array_equal(p, f.pedestrians)

    # the generic reader: scan and odom merged in stamp order, odometry as written
    msgs = list(iter_scan_odom(bags[fmt]))
    assert [m.kind for m in msgs].count("scan") == 40 and len(msgs) == 80
    st = [m.stamp for m in msgs]
    assert st == sorted(st)
    assert st[::2] == pytest.approx([f.stamp for f in frames], abs=1e-9)  # each stamp once per topic
    odoms = [m.msg for m in msgs if m.kind == "odom"]
    for m, f in zip(odoms, frames):
        assert m.header.frame_id == "odom" and m.child_frame_id == "base_link"
        pose, vel = odom_pose_velocity(m)
        np.testing.assert_allclose(pose, f.pose, atol=1e-12)
        np.testing.assert_array_equal(vel, f.velocity)


def test_ros2_bags_are_version_9(bags):
    for fmt in ("sqlite3", "mcap"):
        meta = (bags[fmt] / "metadata.yaml").read_text()
        assert "version: 9" in meta
        assert f"storage_identifier: {fmt}" in meta


def test_scand_jackal_topic_names(run, tmp_path):
    sim, frames = run
    path = tmp_path / "jackal.bag"
    write_bag(path, frames[:10], "ros1", lidar=sim.lidar, topics="scand-jackal")
    msgs = list(iter_scan_odom(path, "/velodyne_2dscan", "/jackal_velocity_controller/odom"))
    assert len(msgs) == 20
    np.testing.assert_array_equal(scan_ranges(msgs[0].msg), frames[0].scan)
    with pytest.raises(BagError, match=r"no topic /scan \(topics: /jackal_velocity_controller/odom, "
                                       r"/pedestrians, /velodyne_2dscan\)"):
        list(iter_scan_odom(path))


def _truncate_copy(src, dst):
    if os.path.isdir(src):
        shutil.copytree(src, dst)
        f = next(x for x in glob.glob(str(dst / "*")) if not x.endswith(".yaml"))
    else:
        shutil.copy(src, dst)
        f = dst
    open(f, "r+b").truncate(os.path.getsize(f) // 2)


@pytest.mark.parametrize("fmt", [f for f, _ in FORMATS])
def test_reader_errors_are_one_line(bags, tmp_path, fmt):
    src = bags[fmt]
    cases = []
    dst = tmp_path / ("cut.bag" if fmt == "ros1" else "cut")
    _truncate_copy(src, dst)
    with pytest.raises(BagError, match="truncated") as e:
        list(iter_scan_odom(dst))
    cases.append(e.value)
    with pytest.raises(BagError, match="no topic /laser") as e:
        list(iter_scan_odom(src, scan_topic="/laser"))
    cases.append(e.value)
    with pytest.raises(BagError, match="topic /odom has type nav_msgs/msg/Odometry, expected sensor_msgs/msg/LaserScan") as e:
        list(iter_scan_odom(src, scan_topic="/odom"))
    cases.append(e.value)
    with pytest.raises(BagError, match="bag not found") as e:
        list(iter_scan_odom(tmp_path / "missing.bag"))
    cases.append(e.value)
    empty = tmp_path / ("empty.bag" if fmt == "ros1" else "empty")
    BagWriter(empty, fmt, lidar=Simulation("lobby").lidar).close()
    with pytest.raises(BagError, match="topic /scan has no messages") as e:
        list(iter_scan_odom(empty))
    cases.append(e.value)
    for err in cases:
        assert "\n" not in str(err)


def test_writer_refuses_bad_input(run, tmp_path):
    sim, frames = run
    with pytest.raises(ValueError, match="bag format"):
        BagWriter(tmp_path / "x", "zip", lidar=sim.lidar)
    w = BagWriter(tmp_path / "y", "mcap", lidar=sim.lidar)
    with pytest.raises(ValueError, match="1080 beams"):
        w.write(0.0, np.zeros(10, np.float32), np.zeros(3), np.zeros(2))
    w.close()
    with pytest.raises(BagError, match="exists"):
        BagWriter(tmp_path / "y", "mcap", lidar=sim.lidar)
