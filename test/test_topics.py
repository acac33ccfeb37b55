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
