"""The navigation benchmark (planner/benchmark.py): statistics by hand, paired seeded trials, workers,
the last-frame / student predictors in the loop and the CLI's one-line errors (tiny runs)."""
import argparse
import json

import numpy as np
import pytest
import torch

from sogmp_ros.planner import benchmark as B
from sogmp_ros.planner.navigate import PredictionRunner, TrivialPredictor, load_predictor

TINY = ["--navigate", "--densities", "5", "--trials", "2", "--time-limit", "1", "--goal-distance", "3", "5",
        "--seed", "2"]


def parse(argv):
    from sogmp_ros.cli import sim

    parser = argparse.ArgumentParser()
    sim.add_arguments(parser)
    return sim, parser.parse_args(argv)


# ---------------------------------------------------------------------------------------- statistics
def test_wilson_interval_by_hand():
    # 8/10, z = 1.959964: centre (0.8 + z^2/20) / (1 + z^2/10) = 0.716737,
    # half z / (1 + z^2/10) * sqrt(0.016 + z^2/400) = 0.226578
    lo, hi = B.wilson_interval(8, 10)
    assert lo == pytest.approx(0.716737 - 0.226578, abs=1e-5) and hi == pytest.approx(0.716737 + 0.226578, abs=1e-5)
    # 0/10: the lower end is 0, the upper z^2/10 / (1 + z^2/10) = 0.277533; 10/10 mirrors it
    assert B.wilson_interval(0, 10) == pytest.approx((0.0, 0.277533), abs=1e-5)
    assert B.wilson_interval(10, 10) == pytest.approx((1 - 0.277533, 1.0), abs=1e-5)
    lo99, hi99 = B.wilson_interval(8, 10, confidence=0.99)
    assert lo99 < lo and hi99 > hi


def test_mcnemar_exact_by_hand():
    # 1 trial only A succeeded, 7 only B, 5 both, 3 neither: p = 2 * P(X <= 1 | n=8, 1/2) = 2 * 9 / 256
    a = np.array([1] + [0] * 7 + [1] * 5 + [0] * 3, bool)
    b = np.array([0] + [1] * 7 + [1] * 5 + [0] * 3, bool)
    t = B.mcnemar_exact(a, b)
    assert (t["pairs"], t["only_a"], t["only_b"]) == (16, 1, 7) and t["p_value"] == pytest.approx(18 / 256)
    assert B.mcnemar_exact(b, a)["p_value"] == pytest.approx(18 / 256)
    assert B.mcnemar_exact([0] * 5, [1] * 5)["p_value"] == pytest.approx(2 / 32)
    assert B.mcnemar_exact([1, 0, 1], [1, 0, 1])["p_value"] == 1.0          # no discordant pairs
    # paired difference (1 - 7) / 16 = -0.375, var = (8/16 - 0.375^2) / 16 -> half width 1.96 * 0.1499
    assert t["difference"] == -0.375
    assert t["difference_ci95"] == pytest.approx([-0.375 - 0.2937, -0.375 + 0.2937], abs=2e-4)
    assert B.mcnemar_exact([1, 0, 1], [1, 0, 1])["difference_ci95"] == [0.0, 0.0]


def test_table_rows_and_mcnemar_from_records():
    def rec(method, density, trial, outcome, time=10.0, length=4.0):
        return {"method": method, "density": density, "trial": trial, "seed": 0, "outcome": outcome,
                "time": time, "length": length, "speed": round(length / time, 4)}

    records = [rec("dwa", 45, 0, "success"), rec("dwa", 35, 1, "collision"), rec("dwa", 35, 0, "success", 8, 4),
               rec("dwa_pu", 35, 0, "success", 10, 5), rec("dwa_pu", 35, 1, "success", 12, 6),
               rec("dwa", 35, 2, "timeout"), rec("dwa_pu", 35, 2, "success", 14, 7)]
    rows = B.table_rows(records)
    assert [(r["density"], r["method"]) for r in rows] == [(35, "dwa"), (35, "dwa_pu"), (45, "dwa")]
    dwa, pu = rows[0], rows[1]
    assert (dwa["trials"], dwa["successes"], dwa["collisions"], dwa["timeouts"]) == (3, 1, 1, 1)
    assert (dwa["time_s"], dwa["length_m"], dwa["speed_mps"]) == (8.0, 4.0, 0.5)   # the successful trial only
    assert pu["time_s"] == 12.0 and pu["length_m"] == 6.0 and pu["success_rate"] == 1.0
    assert dwa["wilson_95"] == pytest.approx(B.wilson_interval(1, 3), abs=1e-4)
    assert B.default_pairs(["dwa", "dwa_pu:student", "dwa_p"]) == [("dwa_pu:student", "dwa")]
    assert B.default_pairs(["dwa_pu", "dwa_p"]) == []
    tests = B.mcnemar_tests(records, B.default_pairs(["dwa", "dwa_pu"]))
    assert len(tests) == 1                                     # 45 peds: dwa_pu did not run there
    assert tests[0]["density"] == 35 and (tests[0]["only_a"], tests[0]["only_b"]) == (2, 0)
    assert tests[0]["p_value"] == pytest.approx(0.5)           # 2 * (1/2)^2
    text = B.format_table({"table": rows, "mcnemar": tests, "methods": []})
    assert "| 35 | dwa | 3 | 0.33 (1/3) |" in text and "p = 0.5" in text
    assert dwa["pedestrian_collisions"] is None and "| 1 | 1 |" in text   # old records: no collision kind
    # records that say what each collision hit: counted and shown
    for r in records:
        r["collided_with"] = "pedestrian" if r["outcome"] == "collision" else ""
    records.append({**rec("dwa", 35, 3, "collision"), "collided_with": "wall"})
    dwa = B.table_rows(records)[0]
    assert (dwa["collisions"], dwa["pedestrian_collisions"]) == (2, 1)
    assert "| 2 (1 ped) | 1 |" in B.format_table({"table": [{**dwa, "density": 35, "method": "dwa"}],
                                                   "mcnemar": [], "methods": []})


# ------------------------------------------------------------------------------------ the trial loop
def sim_window(frames=10):
    from sogmp_ros.core.scan import ScanLayout
    from sogmp_ros.sim.runner import Simulation

    sim = Simulation("lobby", seed=1, num_peds=10)
    lid = sim.lidar
    layout = ScanLayout.from_fields(lid.angle_min, lid.angle_increment, lid.num_beams, lid.range_min, lid.range_max)
    return layout, list(sim.episode_frames_iter(0, frames, 0.0))


def feed(runner, frames):
    done = [runner.observe(f.stamp, f.scan, f.pose, f.velocity) for f in frames]
    assert done[-1] and runner.calls == 1


def test_last_frame_predictor_publishes_the_compensated_last_grid_and_std_zero():
    from sogmp_ros.core.occgrid import from_grid_message, grid_origin

    layout, frames = sim_window()
    pred = TrivialPredictor("last-frame")
    runner = PredictionRunner(pred, layout, horizon=6, predict_every=1)
    feed(runner, frames)
    r, p, v = (torch.from_numpy(np.stack([getattr(f, k) for f in frames]).astype(np.float32))[None]
               for k in ("scan", "pose", "velocity"))
    obs = pred.base.observe(r, layout, p, v, horizon=6)
    last = obs.grids[0, -1].numpy()
    assert last.sum() > 10                                     # the lobby's walls are in view
    assert np.array_equal(from_grid_message(runner.mean), last)
    assert not np.any(from_grid_message(runner.std, "std"))
    # compensated: published in the frame of the pose predicted 0.6 s ahead
    assert np.allclose([runner.mean.origin_x, runner.mean.origin_y, runner.mean.origin_yaw],
                       grid_origin(obs.reference[0].double().numpy(), pred.grid))


def test_student_runs_in_the_loop_with_its_local_map():
    from sogmp_ros.paths import packaged_model

    path = packaged_model("sogmp_student")
    if not path.is_file():
        pytest.skip(f"no packaged student at {path}")
    pred, note = load_predictor(str(path))
    assert pred.deterministic and pred.use_map and note == str(path)
    layout, frames = sim_window()
    runner = PredictionRunner(pred, layout, horizon=6, samples=4, predict_every=1)
    feed(runner, frames)
    assert runner.mean.data.max() > 0 and runner.std.data.min() >= 0


def test_runner_keeps_every_step_for_matched_timing_from_the_same_draws():
    from sogmp_ros.core.occgrid import from_grid_message
    from sogmp_ros.paths import packaged_model

    layout, frames = sim_window()
    pred, _ = load_predictor(str(packaged_model("sogmp")))
    plain, timed = (PredictionRunner(pred, layout, horizon=6, samples=4, predict_every=1, steps=s) for s in (False, True))
    feed(plain, frames)
    feed(timed, frames)
    assert plain.steps is None
    means, stds, stamps = timed.steps
    assert len(means) == len(stds) == 6
    assert np.allclose(stamps, frames[-1].stamp + 0.1 * np.arange(1, 7))
    # the last step is the published horizon grid, drawn with the same noise as without steps
    assert np.array_equal(means[-1].data, plain.mean.data) and np.array_equal(stds[-1].data, plain.std.data)
    assert means[-1] is timed.mean and stds[-1] is timed.std     # one message: the costmap builds its layer once
    assert all(m.origin_x == plain.mean.origin_x and m.origin_yaw == plain.mean.origin_yaw for m in means)
    assert not np.array_equal(from_grid_message(means[0]), from_grid_message(means[-1]))   # the rollout moves on
    # the last frame has no dynamics: the same grid at every step, std 0
    last = PredictionRunner(TrivialPredictor("last-frame"), layout, horizon=6, predict_every=1, steps=True)
    feed(last, frames)
    assert all(np.array_equal(m.data, last.mean.data) for m in last.steps[0])
    assert not any(np.any(from_grid_message(s, "std")) for s in last.steps[1])


# ---------------------------------------------------------------------------------------------- CLI
@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory):
    """The same tiny two-method benchmark with --workers 1 and --workers 2 -> (stdout, json) each."""
    out = {}
    for workers in (1, 2):
        path = tmp_path_factory.mktemp("nav") / "bench.json"
        sim, args = parse([*TINY, "--methods", "dwa", "dwa_pu:last-frame", "--mcnemar", "dwa_pu:last-frame", "dwa",
                           "--workers", str(workers), "--json", str(path)])
        assert sim.run(args) == 0
        out[workers] = json.loads(path.read_text())
    return out


def test_paired_trials_same_start_goal_and_crowd(cli_runs):
    doc = cli_runs[1]
    recs = doc["per_trial"]
    assert doc["format"] == B.FORMAT and doc["densities"] == [5] and len(recs) == 4
    by = {(r["method"], r["trial"]): r for r in recs}
    for k in (0, 1):
        a, b = by[("dwa", k)], by[("dwa_pu:last-frame", k)]
        assert (a["start"], a["goal"], a["seed"], a["density"]) == (b["start"], b["goal"], b["seed"], b["density"])
        assert set(a) >= {"method", "density", "trial", "seed", "outcome", "time", "length"}
    assert by[("dwa", 0)]["start"] != by[("dwa", 1)]["start"]
    assert by[("dwa", 0)]["predictions"] == 0 and by[("dwa_pu:last-frame", 0)]["predictions"] > 0
    assert [(r["density"], r["method"], r["trials"]) for r in doc["table"]] == [(5, "dwa", 2),
                                                                                 (5, "dwa_pu:last-frame", 2)]
    assert [(t["a"], t["b"], t["pairs"]) for t in doc["mcnemar"]] == [("dwa_pu:last-frame", "dwa", 2)]


def test_workers_give_the_same_records(cli_runs):
    assert cli_runs[2]["per_trial"] == cli_runs[1]["per_trial"]
    assert cli_runs[2]["table"] == cli_runs[1]["table"]


def test_cli_prints_the_table(capsys, tmp_path):
    sim, args = parse([*TINY, "--trials", "1", "--methods", "dwa", "dwa_pu", "--model", str(tmp_path / "x.pt"),
                       "--methods", "dwa_p"])
    # --model is the model of the bare dwa_p / dwa_pu: a missing file is the load error of --mode (exit 1)
    assert args.methods == ["dwa", "dwa_pu", "dwa_p"] and sim.run(args) == 1
    assert "x.pt" in capsys.readouterr().err
    sim, args = parse([*TINY, "--trials", "1", "--methods", "dwa"])
    assert sim.run(args) == 0
    text = capsys.readouterr().out
    assert text.startswith("| peds | method | trials | success | 95 % Wilson CI | collisions | timeouts |")
    assert "| 5 | dwa | 1 |" in text


@pytest.mark.parametrize("argv, message", [
    (["--methods", "dwa_q"], "unknown method 'dwa_q'"),
    (["--methods", "dwa", "dwa_p:nonesuch"], "unknown predictor 'nonesuch'"),
    (["--methods", "dwa:last-frame"], "mode dwa uses no predictor"),
    (["--methods", "dwa", "dwa"], "given twice"),
    (["--mode", "dwa", "--methods", "dwa_p"], "not both"),
    (["--methods", "dwa", "--mcnemar", "dwa", "dwa_pu"], "--mcnemar dwa dwa_pu"),
    (["--methods", "dwa", "--densities", "-1"], "must be >= 0"),
])
def test_bad_methods_are_one_line_errors(capsys, tmp_path, argv, message):
    out = tmp_path / "t.json"
    sim, args = parse([*TINY, *argv, "--json", str(out)])
    assert sim.run(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sogmp sim: error: ") and message in err[0]
    assert not out.exists() and not list(tmp_path.iterdir())


def test_a_model_file_that_fails_to_load_is_exit_1(capsys, tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model")
    out = tmp_path / "t.json"
    sim, args = parse([*TINY, "--methods", "dwa", f"dwa_p:{bad}", "--json", str(out)])
    assert sim.run(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.pt" in err[0] and not out.exists()


def test_the_loop_runs_the_predictor_on_the_engine_it_is_given(tmp_path):
    """--engine reaches the predictor in the loop (default auto: OpenVINO for a sampling model when
    installed, as the node), and the cell's model note names the engine used."""
    import importlib.util

    from sogmp_ros.core.models import SOGMP, ModelConfig, save_model
    from sogmp_ros.planner.navigate import NavigationConfig, make_predictor

    path = save_model(tmp_path / "m.pt", SOGMP(ModelConfig(model_type="sogmp")), {})
    pred, note = make_predictor(NavigationConfig(mode="dwa_pu", model_path=str(path), engine="torch"))
    assert pred.engine_name == "torch" and note == f"{path} (engine torch, fp32)"
    ov = all(importlib.util.find_spec(m) for m in ("onnx", "openvino"))
    pred, note = make_predictor(NavigationConfig(mode="dwa_pu", model_path=str(path), precision="bf16"))
    want = "openvino" if ov else "torch"
    assert pred.engine_name == want and note.endswith(f"(engine {want}, bf16)")
