"""sogmp eval: the trivial predictors on a static scene are exact; outputs and their shapes."""
import json
import math
import warnings

import numpy as np
import pytest
import torch

from sogmp_ros.cli.main import main as sogmp
from sogmp_ros.core.models import SOGMP, ModelConfig, save_model
from sogmp_ros.data.dataset import write_dataset

N = 360


def static_dataset(path, frames=30):
    """A robot standing still 3 m in front of a wall (x = 3 in its frame): every scan is the same."""
    ang = -math.pi / 2 + np.arange(N) * (math.pi / (N - 1))
    r = np.where(np.cos(ang) > 0.2, 3.05 / np.maximum(np.cos(ang), 1e-6), np.inf).astype(np.float32)
    scans = np.repeat(r[None], frames, 0)
    meta = {"angle_min": -math.pi / 2, "angle_increment": math.pi / (N - 1), "num_beams": N, "range_min": 0.1,
            "range_max": 30.0, "dt": 0.1, "splits": {"train": [], "val": [], "test": [0]}}
    write_dataset(path, scans, np.zeros((frames, 3), np.float32), np.zeros((frames, 2), np.float32),
                  np.arange(frames) * 0.1, np.zeros(frames, np.int32), meta)
    return path


@pytest.mark.parametrize("frames", ["shared", "per-horizon"])
def test_trivial_predictors_are_exact_on_a_static_scene(tmp_path, frames):
    data = static_dataset(tmp_path / "static")
    torch.manual_seed(0)
    model = save_model(tmp_path / "m.pt", SOGMP(ModelConfig(model_type="sogmp")), {})
    out = tmp_path / "eval"
    assert sogmp(["eval", "--data", str(data), "--model", "last-frame", "last-frame-nemc", "--model", "local-map",
                  "last-or-map", "--model", str(model),
                  "--horizons", "3", "--samples", "2", "--max-windows", "4", "--out", str(out),
                  "--frames", frames, "--no-progress"]) == 0
    res = json.loads((out / "metrics.json").read_text())
    assert res["windows"] == 4 and res["frames"] == frames
    assert list(res["models"]) == ["last-frame", "last-frame-nemc", "local-map", "last-or-map", "sogmp:m"]
    for name in ("last-frame", "last-frame-nemc", "local-map", "last-or-map"):   # the wall is all there is
        m = res["models"][name]
        assert m["wmse"]["mean"] == [0.0] * 3 and m["ospa"]["mean"] == [0.0] * 3
        assert m["ssim"]["mean"] == pytest.approx([1.0] * 3) and m["entropy"]["mean"] == [0.0] * 3
    untrained = res["models"]["sogmp:m"]
    assert all(w > 0.1 for w in untrained["wmse"]["mean"])          # a random model is far from the truth
    rows = (out / "metrics.csv").read_text().strip().splitlines()
    assert rows[0] == "model,metric,horizon,mean,ci95" and len(rows) == 1 + 5 * 6 * 3
    # OSPA's objects: the wall seen at x = 3.05 m is one cluster in the truth and in every trivial prediction
    assert res["models"]["last-frame"]["targets"]["mean"] == res["models"]["last-frame"]["targets_true"]["mean"]
    assert res["models"]["last-frame"]["targets_true"]["mean"] == [1.0] * 3
    assert (out / "metrics.png").stat().st_size > 10_000
    if frames == "shared":                         # the model's std reliability table, every cell counted
        cal = res["calibration"]["sogmp:m"]
        assert list(res["calibration"]) == ["sogmp:m"] and set(cal["horizons"]) == {"1", "2", "3"}
        assert sum(cal["horizons"]["1"]["count"]) == 4 * 64 * 64
        assert len((out / "calibration.csv").read_text().strip().splitlines()) == 1 + 3 * (len(cal["std_bins"]) - 1)
    else:
        assert "calibration" not in res


def test_bad_model_and_data_are_one_line_errors(tmp_path, capsys):
    data = static_dataset(tmp_path / "static")
    assert sogmp(["eval", "--data", str(data), "--model", str(tmp_path / "nope.pt"), "--out", str(tmp_path / "o")]) == 2
    assert "nope.pt" in capsys.readouterr().err
    assert sogmp(["eval", "--data", str(tmp_path / "missing"), "--model", "last-frame", "--out", str(tmp_path / "o")]) == 2
    assert "missing" in capsys.readouterr().err


def test_target_checks_count_horizons_by_hand(tmp_path):
    from sogmp_ros.learn.report import eval_table, target_checks

    def entry(wmse, ssim, ospa):
        return {m: {"mean": v, "ci95": [0.0] * 3} for m, v in (("wmse", wmse), ("ssim", ssim), ("ospa", ospa))}
    res = {"horizons": 3, "models": {
        "sogmp:a": entry([0.1, 0.2, 0.3], [0.9, 0.8, 0.7], [1.0, 2.0, 3.0]),
        "sogmp_nemc:b": entry([0.1, 0.3, 0.2], [0.8, 0.8, 0.8], [2.0, 1.0, 4.0]),
        "last-frame": entry([0.2, 0.1, 0.4], [0.9, 0.9, 0.9], [1.0, 3.0, 2.0])}}
    p = tmp_path / "metrics.json"
    p.write_text(json.dumps(res))
    lines = target_checks(p)
    # sogmp:a below last-frame on WMSE at h1, h3; OSPA (h3 only here) 3.0 > 2.0: none
    assert lines[0] == "sogmp:a: WMSE below last-frame at 2/3 horizons [1, 3]; OSPA below at 0/1 of h3..h3 []"
    # vs NEMC: WMSE lower at h2 only (h1 ties), SSIM higher at h1 only (h2 ties), OSPA lower at h1, h3
    assert lines[-1] == "SOGMP better than SOGMP_NEMC: WMSE at 1/3 horizons; SSIM at 1/3 horizons; OSPA at 2/3 horizons"
    assert "| sogmp_nemc:b |" in eval_table(p, horizons=(1, 3))
    # an ablation table without the trivial predictors: only the SOGMP vs SOGMP_NEMC line
    del res["models"]["last-frame"]
    p.write_text(json.dumps(res))
    assert target_checks(p) == [lines[-1]]


def test_merge_joins_models_of_one_protocol_and_refuses_others(tmp_path, capsys):
    def one(name, samples=32):
        d = tmp_path / f"{name}_{samples}"
        d.mkdir()
        r = {"data": "/d", "split": "test", "windows": 4, "horizons": 1, "samples": samples, "seed": 0,
             "frames": "shared", "models": {name: {m: {"mean": [0.5], "ci95": [0.1]}
                                                   for m in ("wmse", "ssim", "ospa", "entropy")}}}
        (d / "metrics.json").write_text(json.dumps(r))
        return str(d)
    a, b, c = one("sogmp:a"), one("sogmp_nemc:b"), one("sogmp:c", samples=8)
    assert sogmp(["eval", "--merge", a, b, "--out", str(tmp_path / "m")]) == 0
    merged = json.loads((tmp_path / "m" / "metrics.json").read_text())
    assert list(merged["models"]) == ["sogmp:a", "sogmp_nemc:b"] and merged["samples"] == 32
    assert (tmp_path / "m" / "metrics.csv").exists()
    assert sogmp(["eval", "--merge", a, c, "--out", str(tmp_path / "x")]) == 2
    assert "different samples (32 vs 8)" in capsys.readouterr().err


def test_std_calibration_by_hand():
    from sogmp_ros.core.metrics import std_calibration
    mean = torch.tensor([[0.9, 0.5], [0.1, 0.5]])
    std = torch.tensor([[0.01, 0.4], [0.03, 0.25]])
    truth = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    c = std_calibration(mean, std, truth, edges=(0.0, 0.02, 0.05, 0.3, 0.5001))
    assert c["count"].tolist() == [1, 1, 1, 1]              # one cell per bin: 0.01 | 0.03 | 0.25 | 0.4
    assert c["abs_err"] == pytest.approx([0.1, 0.1, 0.5, 0.5])
    assert c["sq_err"] == pytest.approx([0.01, 0.01, 0.25, 0.25])
    assert c["occupied"].tolist() == [1, 0, 1, 0]


def test_shards_merge_to_the_unsharded_run_and_a_stopped_run_resumes(tmp_path, monkeypatch, capsys):
    from sogmp_ros.learn import evaluate as E
    # the robot drives at 0.5 m/s towards the wall and starts to turn: every window is different
    ang = -math.pi / 2 + np.arange(N) * (math.pi / (N - 1))
    t = np.arange(30)
    poses = np.stack([0.05 * t, np.zeros(30), 0.01 * t * t / 2], 1).astype(np.float32)
    scans = np.stack([np.where(np.cos(ang + p[2]) > 0.2, (4.05 - p[0]) / np.maximum(np.cos(ang + p[2]), 1e-6),
                               np.inf) for p in poses]).astype(np.float32)
    meta = {"angle_min": -math.pi / 2, "angle_increment": math.pi / (N - 1), "num_beams": N, "range_min": 0.1,
            "range_max": 30.0, "dt": 0.1, "splits": {"train": [], "val": [], "test": [0]}}
    vel = np.stack([np.full(30, 0.5), 0.1 * t], 1).astype(np.float32)
    data = write_dataset(tmp_path / "moving", scans, poses, vel, t * 0.1, np.zeros(30, np.int32), meta)
    torch.manual_seed(0)
    model = str(save_model(tmp_path / "m.pt", SOGMP(ModelConfig(model_type="sogmp")), {}))
    args = ["--data", str(data), "--model", model, "last-frame", "--horizons", "3", "--samples", "3",
            "--batch", "4", "--no-progress"]
    assert sogmp(["eval", *args, "--out", str(tmp_path / "full")]) == 0
    capsys.readouterr()
    for k in (0, 1):
        assert sogmp(["eval", *args, "--shard", f"{k}/2", "--out", str(tmp_path / f"s{k}")]) == 0
    printed = capsys.readouterr().out                                  # what each shard scored, not the protocol
    assert "shard 0/2: 10 of 18 windows" in printed and "shard 1/2: 8 of 18 windows" in printed
    s0 = json.loads((tmp_path / "s0" / "metrics.json").read_text())
    assert s0["shard"] == [0, 2] and s0["windows"] == 18                 # 5 chunks of 4: shard 0 has 3 of them
    assert len(E.load_per_window(tmp_path / "s0")["_per_window"]["positions"]) == 10
    assert sogmp(["eval", "--merge", str(tmp_path / "s1"), str(tmp_path / "s0"), "--out", str(tmp_path / "m")]) == 0
    full = json.loads((tmp_path / "full" / "metrics.json").read_text())
    merged = json.loads((tmp_path / "m" / "metrics.json").read_text())
    assert merged["models"] == full["models"] and merged["calibration"] == full["calibration"]
    a, b = (E.load_per_window(tmp_path / d)["_per_window"]["values"] for d in ("full", "m"))
    for name in a:
        for k in a[name]:
            assert np.array_equal(a[name][k], b[name][k], equal_nan=True)
    assert np.unique(a["last-frame"]["wmse"][:, 0]).size > 5             # the windows differ
    assert "shard" not in merged and merged["windows"] == 18
    # a shard with none of the chunks says so and still writes its (empty) shard for --merge
    with warnings.catch_warnings():                                   # ... without numpy's empty-slice warnings
        warnings.simplefilter("error", RuntimeWarning)
        assert sogmp(["eval", *args, "--shard", "5/6", "--out", str(tmp_path / "s5")]) == 0
    assert "shard 5/6: 0 of 18 windows" in capsys.readouterr().out
    assert len(E.load_per_window(tmp_path / "s5")["_per_window"]["positions"]) == 0
    # one shard twice is refused
    assert sogmp(["eval", "--merge", str(tmp_path / "s0"), str(tmp_path / "s0"), "--out", str(tmp_path / "x")]) == 2
    # a model evaluated later on the same windows joins the earlier run with its per-window values (paired tests)
    other = str(save_model(tmp_path / "o.pt", SOGMP(ModelConfig(model_type="sogmp_nemc")), {}))
    o_args = [a if a != model else other for a in args]
    assert sogmp(["eval", *o_args, "--out", str(tmp_path / "later")]) == 0
    assert sogmp(["eval", "--merge", str(tmp_path / "full"), str(tmp_path / "later"), "--out", str(tmp_path / "j")]) == 0
    j = E.load_per_window(tmp_path / "j")
    later = E.load_per_window(tmp_path / "later")["_per_window"]["values"]
    assert list(j["models"]) == ["sogmp:m", "last-frame", "sogmp_nemc:o"]
    for src, name in ((a, "sogmp:m"), (later, "sogmp_nemc:o"), (a, "last-frame")):
        assert np.array_equal(j["_per_window"]["values"][name]["wmse"], src[name]["wmse"], equal_nan=True)
    assert j["models"]["sogmp:m"] == full["models"]["sogmp:m"]
    # other windows are refused
    assert sogmp(["eval", *o_args, "--max-windows", "5", "--out", str(tmp_path / "fewer")]) == 0
    assert sogmp(["eval", "--merge", str(tmp_path / "full"), str(tmp_path / "fewer"), "--out", str(tmp_path / "y")]) == 2

    # a run stopped after two chunks resumes with the three it had not done, and ends where the full run does
    calls, real = [], E._score_pairs

    def stop_after_two(*a, **k):
        calls.append(a[6])                                            # the chunk start
        if len(set(calls)) > 2:
            raise KeyboardInterrupt
        return real(*a, **k)
    monkeypatch.setattr(E, "_score_pairs", stop_after_two)
    assert sogmp(["eval", *args, "--resume", "--out", str(tmp_path / "r")]) != 0      # "interrupted"
    assert len(set(calls)) == 3
    monkeypatch.setattr(E, "_score_pairs", lambda *a, **k: (calls.append(a[6]), real(*a, **k))[1])
    calls.clear()
    assert sogmp(["eval", *args, "--resume", "--out", str(tmp_path / "r")]) == 0
    assert sorted(set(calls)) == [8, 12, 16]
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["models"] == full["models"]
    # the state of other settings is not mixed in
    assert sogmp(["eval", *args[:-1], "--samples", "2", "--resume", "--out", str(tmp_path / "r")]) == 2


def test_each_model_file_is_fingerprinted_and_a_changed_file_is_not_merged_or_resumed(tmp_path, capsys):
    """metrics.json names the sha256 of every model file; a shard, a merge partner or a resumed state whose model
    file differs under the same name is refused (session 25: a shard had loaded an older models/deeptracking.pt)."""
    import hashlib
    data = static_dataset(tmp_path / "static", frames=40)
    torch.manual_seed(0)
    model = save_model(tmp_path / "m.pt", SOGMP(ModelConfig(model_type="sogmp")), {})
    args = ["--data", str(data), "--model", str(model), "last-frame", "--horizons", "2", "--samples", "2",
            "--batch", "4", "--no-progress"]
    assert sogmp(["eval", *args, "--shard", "0/2", "--out", str(tmp_path / "s0")]) == 0
    s0 = json.loads((tmp_path / "s0" / "metrics.json").read_text())
    assert s0["model_files"] == {"sogmp:m": hashlib.sha256(model.read_bytes()).hexdigest()}   # none for last-frame
    assert sogmp(["eval", *args, "--shard", "1/2", "--resume", "--out", str(tmp_path / "r1")]) == 0
    torch.manual_seed(1)                                   # the same name, other weights
    save_model(model, SOGMP(ModelConfig(model_type="sogmp")), {})
    assert sogmp(["eval", *args, "--shard", "1/2", "--out", str(tmp_path / "s1")]) == 0
    capsys.readouterr()
    assert sogmp(["eval", "--merge", str(tmp_path / "s0"), str(tmp_path / "s1"), "--out", str(tmp_path / "x")]) == 2
    assert "'sogmp:m' was loaded from different files" in capsys.readouterr().err
    assert sogmp(["eval", "--merge", str(tmp_path / "s0"), str(tmp_path / "r1"), "--out", str(tmp_path / "ok")]) == 0
    merged = json.loads((tmp_path / "ok" / "metrics.json").read_text())
    assert merged["model_files"] == s0["model_files"] and "shard" not in merged
    # a stopped run's state is of the old file: resuming it with the new one is refused, not mixed in
    (tmp_path / "r1" / "metrics.json").unlink()
    assert sogmp(["eval", *args, "--shard", "1/2", "--resume", "--out", str(tmp_path / "r1")]) == 2
    assert "evaluation state of other settings" in capsys.readouterr().err
