"""Which topics replay and extract read when none are given: /scan and /odom, else the bag's only LaserScan /
Odometry topic (said in one line), else an error naming the candidates."""
from pathlib import Path

import numpy as np
import pytest

from sogmp_ros.data.bags import LASERSCAN, BagError, BagWriter, resolve_topics

MODEL = str(Path(__file__).resolve().parents[1] / "models" / "sogmp_pp.pt")


@pytest.fixture(scope="module")
def run13():
    from sogmp_ros.sim.runner import Simulation, stack_frames
    sim = Simulation("lobby", seed=4)
    sim.reset(episode=0, length=13)
    return stack_frames(list(sim.frames(13))), sim.lidar


def jackal_bag(path, run13, extra_scan_topic=None):
    a, lidar = run13
    with BagWriter(path, "mcap", lidar=lidar, topics="scand-jackal", pedestrians=False) as w:
        if extra_scan_topic:
            w.conn["extra"] = w.writer.add_connection(extra_scan_topic, LASERSCAN, typestore=w.ts)
        w.write_arrays(a)
    return path


def test_the_bags_only_topics_are_found_and_named(tmp_path, run13, capsys):
    from sogmp_ros.cli.main import main as sogmp
    bag = jackal_bag(tmp_path / "j", run13)
    scan, odom, notes = resolve_topics(bag)
    assert (scan, odom) == ("/velodyne_2dscan", "/jackal_velocity_controller/odom")
    assert notes == ["LaserScan topic /velodyne_2dscan (the bag's only one; it has no /scan)",
                     "Odometry topic /jackal_velocity_controller/odom (the bag's only one; it has no /odom)"]
    assert resolve_topics(bag, "/given", "/other") == ("/given", "/other", [])     # given topics are not checked here
    assert sogmp(["replay", str(bag), "--out", str(tmp_path / "r"), "--model", MODEL, "--samples", "2", "--horizon",
                  "2", "--seed", "0", "--engine", "torch", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "LaserScan topic /velodyne_2dscan (the bag's only one" in out
    import json
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["scan_topic"] == "/velodyne_2dscan" and m["predictions"] == 4
    assert sogmp(["extract", str(bag), "--out", str(tmp_path / "ds"), "--no-progress"]) == 0
    assert len(np.load(tmp_path / "ds" / "stamps.npy")) == 13


def test_several_candidates_and_no_default_is_one_clear_error(tmp_path, run13, capsys):
    from sogmp_ros.cli.main import main as sogmp
    bag = jackal_bag(tmp_path / "two", run13, extra_scan_topic="/front/scan")
    with pytest.raises(BagError, match=r"no topic /scan and 2 LaserScan topics \(/front/scan, /velodyne_2dscan\): "
                                       r"choose one with --scan-topic"):
        resolve_topics(bag)
    assert sogmp(["replay", str(bag), "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "choose one with --scan-topic" in err and "\n" not in err.strip()
    assert not (tmp_path / "r").exists()                                   # nothing half-written
    assert resolve_topics(bag, scan_topic="/front/scan")[:2] == ("/front/scan", "/jackal_velocity_controller/odom")


@pytest.fixture(scope="module")
def tf_bags(tmp_path_factory, run13):
    """The same run with its odometry on /odom, and as /tf transforms odom -> base_link only."""
    a, lidar = run13
    d = tmp_path_factory.mktemp("tf")
    out = {}
    for name, odom_as in (("topic", "topic"), ("tf", "tf")):
        with BagWriter(d / name, "mcap", lidar=lidar, pedestrians=False, odom_as=odom_as) as w:
            w.write_arrays(a)
        out[name] = d / name
    return out


def test_odometry_from_tf_gives_the_predictions_of_the_same_odometry_on_a_topic(tmp_path, tf_bags, capsys):
    from sogmp_ros.cli.main import main as sogmp
    from test_replay import metrics, read_grids
    fast = ["--model", MODEL, "--samples", "2", "--horizon", "2", "--seed", "0", "--engine", "torch", "--no-progress"]
    assert sogmp(["replay", str(tf_bags["topic"]), "--out", str(tmp_path / "topic"), "--velocity-source", "poses",
                  *fast]) == 0
    assert sogmp(["replay", str(tf_bags["tf"]), "--out", str(tmp_path / "tf"), "--odom-topic",
                  "/tf:odom->base_link", *fast]) == 0
    ref, got = (read_grids(tmp_path / n / "predictions") for n in ("topic", "tf"))
    assert len(ref) == len(got) == 4
    assert all(np.array_equal(np.asarray(r.data), np.asarray(g.data)) for r, g in zip(ref, got))
    m = metrics(tmp_path / "tf")
    assert m["odometry"]["velocity_source"] == "poses" and m["odom_topic"] == "/tf:odom->base_link"
    assert not m["warnings"] and m["sensor_mount"]["base_frame"] == "base_link"
    assert sogmp(["extract", str(tf_bags["tf"]), "--out", str(tmp_path / "ds"), "--odom-topic", "/tf:odom->base_link",
                  "--no-progress"]) == 0
    assert len(np.load(tmp_path / "ds" / "poses.npy")) == 13


@pytest.mark.parametrize("odom, phrase", [
    (None, "no topic /odom (topics: /scan, /tf); odometry on /tf? give --odom-topic /tf:PARENT->CHILD"),
    ("/tf:odom->base_footprint", "no transform odom -> base_footprint on /tf (it has odom->base_link)"),
    ("/tf:odom", "expected /tf:PARENT->CHILD"),
])
def test_odometry_from_tf_errors_are_one_line_and_write_nothing(tmp_path, tf_bags, capsys, odom, phrase):
    from sogmp_ros.cli.main import main as sogmp
    args = ["replay", str(tf_bags["tf"]), "--out", str(tmp_path / "r"), "--model", MODEL, "--no-progress"]
    assert sogmp(args + (["--odom-topic", odom] if odom else [])) == 2
    err = capsys.readouterr().err.strip()
    assert phrase in err and "\n" not in err, err
    if odom:
        assert not (tmp_path / "r").exists()
    assert sogmp(["replay", str(tf_bags["tf"]), "--out", str(tmp_path / "r2"), "--odom-topic", "/tf:odom->base_link",
                  "--velocity-source", "twist", "--no-progress"]) == 2
    assert "transforms carry no twist; use --velocity-source poses" in capsys.readouterr().err


def test_play_turns_tf_odometry_into_odometry_messages(tf_bags):
    """`sogmp play --odom-topic /tf:odom->base_link` feeds the node nav_msgs/Odometry built from the transforms."""
    from sogmp_ros.tools.play import _events
    topic_events = [e for e in _events(tf_bags["topic"], "/scan", "/odom", 1, 0.1) if e[1] == "odom"]
    tf_events = [e for e in _events(tf_bags["tf"], "/scan", "/tf:odom->base_link", 1, 0.1) if e[1] == "odom"]
    assert len(tf_events) == len(topic_events) == 13
    for (t0, _, a), (t1, _, b) in zip(topic_events, tf_events):
        assert t0 == t1 and (b.header.frame_id, b.child_frame_id) == ("odom", "base_link")
        pa, pb = a.pose.pose, b.pose.pose
        assert (pb.position.x, pb.position.y, pb.orientation.z, pb.orientation.w) == \
            (pa.position.x, pa.position.y, pa.orientation.z, pa.orientation.w)
        assert b.twist.twist.linear.x == 0.0 and b.twist.twist.angular.z == 0.0
