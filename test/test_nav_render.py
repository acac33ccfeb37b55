"""Recording one navigation trial and rendering it as a GIF (planner/render.py): small, seeded runs."""
import argparse
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from PIL import Image

from sogmp_ros.core.grid import DEFAULT_GRID
from sogmp_ros.planner.navigate import NavigationConfig, TrialRunner
from sogmp_ros.planner.render import record_trial, render_gif

CFG = NavigationConfig(mode="dwa_pu", scenario="lobby", num_peds=8, seed=3, time_limit=3.0, goal_distance=(3.0, 5.0),
                       predict_every=2, samples=1)


class BlobPredictor:
    """The Predictor API with a fixed answer in the robot frame: an obstacle 1.5 m ahead (p 0.9) in an
    uncertain ring (sigma 0.3), so that both prediction layers fire and steer the robot."""

    def __init__(self):
        self.grid = DEFAULT_GRID
        self.model = SimpleNamespace(cfg=SimpleNamespace(history=10))
        xs = DEFAULT_GRID.x_min + (torch.arange(DEFAULT_GRID.size_x) + 0.5) * DEFAULT_GRID.resolution
        ys = DEFAULT_GRID.y_min + (torch.arange(DEFAULT_GRID.size_y) + 0.5) * DEFAULT_GRID.resolution
        d = torch.hypot(xs[:, None] - 1.5, ys[None, :] - 0.1)
        self.mean = torch.where(d < 0.25, 0.9, 0.0)[None]
        self.std = torch.where((d >= 0.25) & (d < 0.5), 0.3, 0.0)[None]

    def predict(self, ranges, layout, poses, velocities, horizon=6, num_samples=8, generator=None):
        return SimpleNamespace(mean=self.mean, std=self.std, observation=SimpleNamespace(reference=poses[:, -1].double()))


@pytest.fixture(scope="module")
def recorded():
    return record_trial(CFG, 0, predictor=BlobPredictor(), label="dwa_pu:blob")


def test_recording_does_not_change_the_trial(recorded):
    # the same trial un-recorded, its true poses taken from the simulator's own frames
    plain = TrialRunner(CFG, predictor=BlobPredictor())
    step, poses = plain.sim.step, []

    def spy(*a, **kw):
        frame = step(*a, **kw)
        poses.append(frame.true_pose.copy())
        return frame

    plain.sim.step = spy
    result = plain.run(0)
    poses = np.array(poses[plain.history:] + [plain.sim.robot.pose.copy()])
    assert recorded.result == result
    assert recorded.poses.shape == poses.shape and recorded.steps == round(result.time / 0.1)
    np.testing.assert_array_equal(recorded.poses, poses)
    assert recorded.length == pytest.approx(result.length, abs=1e-3)
    assert len(recorded.pedestrians) == recorded.steps and recorded.pedestrians[0].shape == (8, 2)
    # the grids the costmap used were recorded, and they changed the path (vs plain DWA)
    assert sum(m is not None for m in recorded.mean) >= recorded.steps // 2
    assert all((m is None) == (s is None) for m, s in zip(recorded.mean, recorded.std))
    dwa = record_trial(replace(CFG, mode="dwa"), 0)
    assert dwa.poses.shape != recorded.poses.shape or not np.array_equal(dwa.poses, recorded.poses)
    assert all(m is None for m in dwa.mean)


def test_render_gif(recorded, tmp_path):
    dwa = record_trial(replace(CFG, mode="dwa"), 0)
    out = render_gif(recorded, tmp_path / "trial.gif", compare=dwa, every=6, dpi=30, hold_end=2)
    with Image.open(out) as im:
        # every 6th step and the final pose (Pillow merges the held copies of the last frame into it)
        assert im.format == "GIF" and 1 < im.n_frames <= len(range(0, recorded.steps, 6)) + 3
    with pytest.raises(ValueError, match="every"):
        render_gif(recorded, tmp_path / "x.gif", every=0)


def test_cli_gif(tmp_path, capsys):
    from sogmp_ros.cli import sim

    parser = argparse.ArgumentParser()
    sim.add_arguments(parser)
    out = tmp_path / "t.gif"
    args = parser.parse_args(["--navigate", "--mode", "dwa", "--peds", "4", "--trial", "1", "--seed", "1",
                              "--time-limit", "1.5", "--goal-distance", "3", "4", "--gif", str(out),
                              "--gif-every", "5", "--gif-dpi", "30"])
    assert sim.run(args) == 0
    text = capsys.readouterr().out
    assert "dwa, 4 peds, trial 1 (seed 1)" in text and "gif:" in text
    with Image.open(out) as im:
        assert im.n_frames > 1
    bad = parser.parse_args(["--navigate", "--methods", "dwa", "dwa_p:last-frame", "--gif", str(out)])
    assert sim.run(bad) == 2
    assert "one method at one density" in capsys.readouterr().err
    bad = parser.parse_args(["--navigate", "--methods", "dwa", "--gif", str(out), "--json", str(tmp_path / "t.json")])
    assert sim.run(bad) == 2
    assert "writes no --json" in capsys.readouterr().err and not (tmp_path / "t.json").exists()
