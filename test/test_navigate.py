"""Closed-loop navigation trials in the simulator (tiny, seeded runs)."""
import argparse
import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from sogmp_ros.core.grid import DEFAULT_GRID
from sogmp_ros.planner.navigate import NavigationConfig, format_summary, load_predictor, run_trials

SMALL = dict(scenario="lobby", num_peds=35, trials=2, time_limit=20.0, goal_distance=(3.0, 5.0))


class FakePredictor:
    """The Predictor API with a fixed answer: mean = ``p`` everywhere, std 0; counts its calls."""

    def __init__(self, p=0.0):
        self.p = p
        self.grid = DEFAULT_GRID
        self.model = SimpleNamespace(cfg=SimpleNamespace(history=10))
        self.calls = []

    def predict(self, ranges, layout, poses, velocities, horizon=6, num_samples=8, generator=None):
        assert ranges.shape == (1, 10, layout.num_beams) and poses.shape == (1, 10, 3)
        self.calls.append((horizon, num_samples))
        mean = torch.full((1, *DEFAULT_GRID.shape), float(self.p))
        return SimpleNamespace(mean=mean, std=torch.zeros_like(mean),
                               observation=SimpleNamespace(reference=poses[:, -1].double()))


@pytest.fixture(scope="module")
def dwa_run():
    return run_trials(NavigationConfig(mode="dwa", seed=3, **SMALL))


def strip(summary):
    """The figures and per-trial outcomes (not the settings or predictor bookkeeping)."""
    keys = ("success_rate", "average_time_s", "average_length_m", "average_speed_mps", "collisions", "timeouts")
    trials = [{k: v for k, v in t.items() if k not in ("predictions",)} for t in summary["per_trial"]]
    return {k: summary[k] for k in keys}, trials


def test_same_seed_same_figures(dwa_run):
    again = run_trials(NavigationConfig(mode="dwa", seed=3, **SMALL))
    assert strip(again) == strip(dwa_run)
    s = dwa_run
    assert s["trials"] == 2 and len(s["per_trial"]) == 2 and s["peds"] == 35
    for t in s["per_trial"]:
        assert t["outcome"] in ("success", "collision", "timeout")
        assert t["success"] == (t["outcome"] == "success")
        assert t["collided_with"] in (("wall", "pedestrian") if t["outcome"] == "collision" else ("",))
        assert 0 < t["time"] <= 20.0 and t["length"] >= 0
        assert t["speed"] == pytest.approx(t["length"] / t["time"], abs=1e-3)
        assert t["speed"] <= 0.5 + 1e-6                          # the planner's max_vel_x
        dist = np.hypot(*(np.array(t["goal"]) - np.array(t["start"])))
        assert dist <= 5.0 + 1e-6                                # goal within the roadmap distance range
        if t["success"]:
            assert t["length"] >= dist - 0.3 - 1e-6             # at least the straight line less the tolerance
    ok = [t for t in s["per_trial"] if t["success"]]
    assert s["success_rate"] == len(ok) / 2
    if ok:
        assert s["average_time_s"] == pytest.approx(np.mean([t["time"] for t in ok]), abs=1e-3)
    other = run_trials(NavigationConfig(mode="dwa", seed=4, **{**SMALL, "trials": 1}))
    assert other["per_trial"][0]["start"] != s["per_trial"][0]["start"]   # a different seed, other trials
    assert "success rate" in format_summary(s) and "average speed" in format_summary(s)


def test_modes_differ_only_in_the_costmap_layers(dwa_run):
    # a predictor that sees nothing: dwa_p and dwa_pu must drive exactly as dwa does
    for mode in ("dwa_p", "dwa_pu"):
        fake = FakePredictor(0.0)
        s = run_trials(NavigationConfig(mode=mode, seed=3, predict_every=4, samples=3, **SMALL), predictor=fake)
        assert strip(s) == strip(dwa_run), mode
        assert s["layers"] == ["observed", "prediction"] + (["uncertainty"] if mode == "dwa_pu" else [])
        # the predictor ran every 4th frame once its 10-frame window was full, with the given budget
        frames = [10 + round(t["time"] / 0.1) for t in s["per_trial"]]
        assert len(fake.calls) == sum((f - 10) // 4 + 1 for f in frames)
        assert set(fake.calls) == {(6, 3)}
    # a predictor that sees an obstacle everywhere changes what dwa_p does (same seeds, same trials)
    s = run_trials(NavigationConfig(mode="dwa_p", seed=3, predict_every=4, samples=3, **SMALL),
                   predictor=FakePredictor(1.0))
    assert strip(s) != strip(dwa_run)


def test_missing_packaged_model_warns_and_uses_random_weights(monkeypatch, tmp_path):
    import sogmp_ros.paths as paths
    monkeypatch.setattr(paths, "packaged_model", lambda t: tmp_path / "missing" / "sogmp.pt")
    said = []
    pred, note = load_predictor(None, log=said.append)
    assert "random weights" in note and len(said) == 1 and "RANDOM-WEIGHTS" in said[0]
    pred2, _ = load_predictor(None, log=said.append)
    for a, b in zip(pred.model.state_dict().values(), pred2.model.state_dict().values()):
        assert torch.equal(a, b)                                  # seeded: the same random model each time
    from sogmp_ros.core.models import ModelLoadError
    with pytest.raises(ModelLoadError, match="nope.pt"):
        load_predictor(str(tmp_path / "nope.pt"))


def test_cli_prints_the_figures_and_writes_json(tmp_path, capsys):
    from sogmp_ros.cli import sim

    parser = argparse.ArgumentParser()
    sim.add_arguments(parser)
    out = tmp_path / "nav.json"
    args = parser.parse_args(["--navigate", "--mode", "dwa", "--peds", "10", "--trials", "1", "--seed", "1",
                              "--time-limit", "15", "--goal-distance", "3", "4", "--json", str(out)])
    assert sim.run(args) == 0
    text = capsys.readouterr().out
    assert "mode dwa: success rate" in text and "average time" in text and "average length" in text
    s = json.loads(out.read_text())
    assert s["mode"] == "dwa" and s["trials"] == 1 and s["peds"] == 10 and s["settings"]["time_limit"] == 15.0
    assert s["planner"]["max_vel_x"] == 0.5 and s["costmap"]["gaussian_amplitude"] == 200.0
    # flags without --navigate, and bad values, are one-line errors
    assert sim.run(parser.parse_args(["--trials", "3"])) == 2
    assert sim.run(parser.parse_args(["--navigate", "--trials", "0"])) == 2
    assert sim.run(parser.parse_args(["--navigate", "--mode", "dwa_p", "--model", str(tmp_path / "x.pt"),
                                      "--trials", "1"])) == 1
    err = capsys.readouterr().err
    assert "add --navigate" in err and "--trials must be >= 1" in err and "x.pt" in err


def _frame(robot_xyth, v, peds, ped_vel):
    from sogmp_ros.sim.runner import Frame
    pose = np.asarray(robot_xyth, dtype=np.float64)
    return Frame(scan=np.zeros(3, np.float32), pose=pose, velocity=np.array([v, 0.0]), stamp=0.0, episode=0, step=0,
                 pedestrians=np.asarray(peds, dtype=np.float64), ped_velocities=np.asarray(ped_vel, dtype=np.float64),
                 true_pose=pose, target=np.zeros(2), collided=False)


def test_contact_record_tells_who_closed_the_gap_and_from_where():
    from sogmp_ros.planner.navigate import contact_record
    # robot at the origin heading +y (pi/2) at 0.2 m/s; pedestrian 0 at (0.5, 0) walking -x at 1.2 m/s towards it,
    # pedestrian 1 far away. Seen from the robot, (0.5, 0) is 90 deg to the right: bearing -90.
    before = [_frame((0.0, -0.05 * (9 - k), np.pi / 2), 0.2, [[0.5 + 0.12 * (9 - k), 0.0], [5.0, 5.0]],
                     [[-1.2, 0.0], [0.0, 0.0]]) for k in range(10)]
    c = contact_record(before, np.array([0.0, 0.02, np.pi / 2]), fov_deg=270.0)
    assert c["bearing_deg"] == pytest.approx(-90.0, abs=0.1)
    assert c["ped_speed"] == pytest.approx(1.2) and c["ped_approach"] == pytest.approx(1.2)   # straight at the robot
    assert c["robot_speed"] == pytest.approx(0.2) and c["robot_approach"] == pytest.approx(0.0, abs=1e-9)  # moving across
    assert c["distance"] == pytest.approx(0.5) and c["in_fov"] and c["in_fov_last_s"]
    # a 180-degree lidar does not see 90 deg to the right (its edge is at -90: just inside), nor anything behind
    assert contact_record(before, np.array([0.0, 0.02, np.pi / 2]), fov_deg=170.0)["in_fov"] is False
    # the pedestrian came from behind-right during the last second: out of a 270-degree view at first
    behind = [_frame((0.0, 0.0, np.pi / 2), 0.0, [[0.3, -1.0 + 0.1 * k], [5.0, 5.0]], [[0.0, 1.0], [0.0, 0.0]])
              for k in range(10)]
    c = contact_record(behind, np.array([0.0, 0.0, np.pi / 2]), fov_deg=270.0)
    assert c["in_fov_last_s"] is False and c["robot_approach"] == 0.0 and c["ped_approach"] > 0


def test_oracle_forks_the_simulator_and_sees_exactly_the_frames_that_follow():
    """planner/oracle.py: asked from inside a controller (as the loop asks a predictor), the oracle's
    future scans and odometry poses are the next frames the simulator itself produces when the robot
    holds its velocity, and asking does not advance or perturb the simulator. Its prediction is those
    scans in the prediction's frame (Predictor.targets), std 0; ``dwa_p:oracle`` parses, ``dwa:oracle``
    does not."""
    from sogmp_ros.core.scan import ScanLayout
    from sogmp_ros.planner.benchmark import parse_method
    from sogmp_ros.planner.oracle import OraclePredictor
    from sogmp_ros.sim.runner import Simulation

    class Constant:                      # a robot at constant velocity; asks the oracle at step 12
        def __init__(self):
            self.k, self.seen = 0, None

        def compute(self, pose, velocity, ranges, angles, target):
            self.k += 1
            if self.k == 12:
                before = sim.robot.pose.copy(), sim.crowd.pos.copy()
                self.seen = oracle.future(3)
                assert np.array_equal(before[0], sim.robot.pose) and np.array_equal(before[1], sim.crowd.pos)
            return 0.3, 0.2

    ctrl = Constant()
    sim = Simulation("lobby", seed=5, num_peds=20, controller=ctrl)
    oracle = OraclePredictor(sim)
    sim.reset(episode=1, length=100, start_time=0.0)
    frames = [sim.step() for _ in range(15)]
    scans, poses = ctrl.seen
    assert scans.shape == (3, sim.lidar.num_beams) and poses.shape == (3, 3)
    for k in range(3):                   # frames[11] is the frame the controller was asked with
        np.testing.assert_array_equal(scans[k], frames[12 + k].scan.astype(np.float32))
        np.testing.assert_allclose(poses[k], frames[12 + k].pose, atol=1e-6)
    assert not np.allclose(scans[0], scans[2])          # the scene moved: the oracle is not a copy of now

    lid = sim.lidar
    layout = ScanLayout.from_fields(lid.angle_min, lid.angle_increment, lid.num_beams, lid.range_min, lid.range_max)
    win = frames[-10:]
    r = torch.from_numpy(np.stack([f.scan for f in win]).astype(np.float32))[None]
    p = torch.from_numpy(np.stack([f.pose for f in win]).astype(np.float32))[None]
    v = torch.from_numpy(np.stack([f.velocity for f in win]).astype(np.float32))[None]
    pred = oracle.predict(r, layout, p, v, horizon=3, return_steps=True)
    # its frame is the one the shared pipeline predicts in (the oracle skips only gridding the window)
    torch.testing.assert_close(pred.observation.reference, oracle.base.observe(r, layout, p, v, 3).reference)
    fut_scans, fut_poses = oracle.future(3)
    truth = oracle.base.targets(torch.from_numpy(fut_scans)[None], layout, torch.from_numpy(fut_poses)[None],
                                pred.observation.reference)
    assert torch.equal(pred.mean_steps, truth.float()) and torch.equal(pred.mean, truth[:, -1].float())
    assert float(pred.mean.sum()) > 10 and float(pred.std.abs().sum()) == 0.0
    assert parse_method("dwa_p:oracle").trivial == "oracle"
    with pytest.raises(ValueError, match="uses no predictor"):
        parse_method("dwa:oracle")


def test_oracle_cell_runs_a_trial_with_the_simulators_future():
    from sogmp_ros.planner.navigate import TrialRunner

    cfg = NavigationConfig(**{**SMALL, "trials": 1}, mode="dwa_p", trivial="oracle", predict_every=2)
    cell = TrialRunner(cfg)
    assert cell.model_note.startswith("oracle")
    res = cell.run(0)
    assert res.predictions > 5 and res.outcome in ("success", "collision", "timeout")
