"""The entropy study (paper Fig. 4, learn/uncertainty.py): nested sample means, object binning, the CLI job."""
import json
import math

import numpy as np
import pytest
import torch

from sogmp_ros.cli.main import main as sogmp
from sogmp_ros.core import metrics as M
from sogmp_ros.core.models import SOGMP, ModelConfig, SOGMPStudent, save_model
from sogmp_ros.learn.uncertainty import by_objects, entropy_study, nested_entropy, object_counts, sample_counts

from test_eval import static_dataset
from test_pipeline import sharp_model


def test_sample_counts_are_powers_of_two_ending_at_the_maximum():
    assert sample_counts(1) == [1]
    assert sample_counts(64) == [1, 2, 4, 8, 16, 32, 64]
    assert sample_counts(6) == [1, 2, 4, 6]


def test_nested_entropy_is_the_entropy_of_the_mean_of_the_first_k_draws():
    g = torch.Generator().manual_seed(3)
    x = torch.rand((3, 8, 5, 6), generator=g)
    x[:, :, 0, 0] = 0.5                                   # exactly 0.5 is free in the binary variant
    ks = [1, 2, 4, 6, 8]
    whole = nested_entropy([x], ks)
    chunked = nested_entropy([x[:, :3], x[:, 3:4], x[:, 4:]], ks)     # chunks that cut across the counts
    for v in ("binary", "prob"):
        assert whole[v].shape == (3, len(ks))
        np.testing.assert_allclose(chunked[v], whole[v], atol=1e-12)
    for i, k in enumerate(ks):                            # by hand: the first k samples, not any k
        np.testing.assert_allclose(whole["prob"][:, i], M.entropy(x[:, :k].double().mean(1)).numpy(), atol=1e-12)
        np.testing.assert_allclose(whole["binary"][:, i],
                                   M.entropy((x[:, :k] > 0.5).double().mean(1)).numpy(), atol=1e-12)
    assert not np.allclose(whole["prob"][:, 1], M.entropy(x[:, 2:4].double().mean(1)).numpy())
    assert (whole["binary"][:, 0] == 0).all()             # one binary sample: no uncertainty at all
    assert (whole["prob"][:, 0] > 0.3).all()              # one probability map: its own entropy
    with pytest.raises(ValueError, match="4 samples given"):
        nested_entropy([x[:, :4]], [1, 8])


def test_identical_samples_leave_the_prob_entropy_unchanged_and_opposite_binary_ones_reach_ln2():
    p = torch.rand((2, 1, 4, 4), generator=torch.Generator().manual_seed(1))
    e = nested_entropy([p.expand(-1, 16, -1, -1)], [1, 2, 4, 8, 16])
    np.testing.assert_allclose(e["prob"], e["prob"][:, :1].repeat(5, 1), atol=1e-12)
    assert (e["prob"] > 0).all() and (e["binary"] == 0).all()
    # samples alternating all-occupied / all-free: the mean of 2 (4, ...) is 0.5 everywhere, the uniform map
    alt = torch.arange(8).remainder(2).double()[None, :, None, None].expand(1, 8, 3, 3)
    e = nested_entropy([alt], [1, 2, 4, 8])
    np.testing.assert_allclose(e["binary"][0], [0, math.log(2), math.log(2), math.log(2)], atol=1e-12)


def test_objects_are_ospa_clusters_and_bins_keep_counts_with_three_windows():
    g = torch.zeros((4, 20, 20))
    g[1, 2:4, 2:4] = 1                                    # one blob
    g[2, 2:4, 2:4] = 1
    g[2, 10, 10] = g[2, 11, 11] = 1                       # diagonal neighbours: one 8-connected cluster
    g[2, 15:18, 3] = 1                                    # a third, apart
    g[3, 0, 0] = g[3, 0, 2] = g[3, 5, 5] = g[3, 19, 19] = 1   # cells two apart are separate objects
    assert object_counts(g).tolist() == [0, 1, 3, 4]
    _, _, n_true = M.ospa(g, g, return_counts=True)       # the same extraction as OSPA's
    assert object_counts(g).tolist() == n_true.tolist()
    values = np.array([0.1, 0.2, 0.3, 1.0, 2.0, 0.5, 0.7, 0.9, 5.0])
    objects = np.array([1, 1, 1, 2, 2, 3, 3, 3, 7])
    b = by_objects(values, objects)
    assert b["counts"] == [1, 3] and b["windows"] == [3, 3]          # 2 and 7 have too few windows
    assert b["mean"] == pytest.approx([0.2, 0.7])
    assert b["ci95"][0] == pytest.approx(float(M.mean_ci95(values[:3])[1]), abs=1e-6)


def test_study_values_are_the_rollout_samples_of_the_seeded_draws(tmp_path):
    from sogmp_ros.core.pipeline import seeded_generator
    from sogmp_ros.core.scan import ScanLayout
    from sogmp_ros.data.dataset import WindowIndex, load_dataset
    from sogmp_ros.learn.evaluate import resolve

    data = static_dataset(tmp_path / "static", frames=16)
    model = save_model(tmp_path / "m.pt", sharp_model("sogmp"), {})   # its samples depend on the draws
    H, S = 2, 4
    # max_rows 2 with batch 2: one sample per rollout call, the study's chunking over samples
    res = entropy_study(data, [str(model)], horizon=H, max_samples=S, windows=3, batch=2, engine="torch",
                        progress=False, max_rows=2)
    assert res["sample_counts"] == [1, 2, 4] and res["windows"] == 3 and res["uniform_entropy"] == math.log(2)
    r = res["models"]["sogmp:m"]
    assert r["engine"] == "torch" and r["per_window"]["objects"] == [1, 1, 1]     # the wall: one object
    assert r["objects"]["binary"]["counts"] == [1] and r["objects"]["binary"]["windows"] == [3]
    # by hand: each chunk of 2 windows, all S samples in one rollout call with the chunk's seeded draws
    d = load_dataset(data)
    assert len(WindowIndex(d, split="test", length=10 + H)) == 0    # no test windows: the study uses all
    win = WindowIndex(d, split=None, length=10 + H)
    p = resolve(str(model), engine="torch").predictor
    hand = {"binary": [], "prob": []}
    for s in (0, 2):
        b = {k: torch.from_numpy(v) for k, v in win.batch(res["positions"][s:s + 2]).items()}
        obs = p.observe(b["scans"][:, :10], ScanLayout.from_meta(d.meta), b["poses"][:, :10],
                        b["velocities"][:, :10], horizon=H)
        eps = p.draw_noise(len(b["scans"]), H, S, seeded_generator(0, s))
        x = p.rollout(obs, H, S, eps=eps).double()                                  # [B, S, X, Y]
        for k in (1, 2, 4):
            hand["prob"].append(M.entropy(x[:, :k].mean(1)).numpy())
            hand["binary"].append(M.entropy((x[:, :k] > 0.5).double().mean(1)).numpy())
    for v in ("binary", "prob"):
        got = np.array(r["per_window"][v])                                        # [W, K]
        want = np.stack([np.concatenate(hand[v][i::3]) for i in range(3)], 1)
        np.testing.assert_allclose(got, want, atol=2e-5)
        assert r["samples"][v]["mean"] == pytest.approx(got.mean(0).tolist(), abs=1e-6)
        assert r["objects"][v]["mean"] == pytest.approx([got[:, -1].mean()], abs=1e-6)
    assert (np.array(r["per_window"]["binary"])[:, 0] == 0).all()
    assert 0.01 < r["samples"]["binary"]["mean"][-1] < math.log(2)      # the samples disagree on some cells
    assert 0 < r["samples"]["prob"]["mean"][-1] < math.log(2)


def test_cli_writes_entropy_json_csv_png(tmp_path, capsys):
    data = static_dataset(tmp_path / "static")
    torch.manual_seed(0)
    a = save_model(tmp_path / "m.pt", SOGMP(ModelConfig(model_type="sogmp")), {})
    b = save_model(tmp_path / "n.pt", SOGMP(ModelConfig(model_type="sogmp_nemc")), {})
    out = tmp_path / "ent"
    assert sogmp(["eval", "--data", str(data), "--model", str(a), "--model", str(b), "--entropy", "4",
                  "--max-windows", "4", "--entropy-horizon", "2", "--engine", "torch", "--no-progress",
                  "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "sogmp:m" in printed and "sogmp_nemc:n" in printed and "entropy.png" in printed
    res = json.loads((out / "entropy.json").read_text())
    assert {"data", "split", "windows", "horizon", "max_samples", "seed", "batch", "precision", "uniform_entropy",
            "sample_counts", "positions", "models"} <= set(res)
    assert res["windows"] == 4 and res["horizon"] == 2 and res["max_samples"] == 4 and len(res["positions"]) == 4
    assert list(res["models"]) == ["sogmp:m", "sogmp_nemc:n"]
    for r in res["models"].values():
        assert set(r) == {"engine", "samples", "objects", "per_window"}
        assert set(r["samples"]) == set(r["objects"]) == {"binary", "prob"}
        assert r["samples"]["binary"]["mean"][0] == 0.0 and len(r["samples"]["prob"]["ci95"]) == 3
        assert all(0 <= m <= math.log(2) for v in ("binary", "prob") for m in r["samples"][v]["mean"])
        assert set(r["objects"]["prob"]) == {"counts", "windows", "mean", "ci95"}
        assert r["objects"]["prob"]["counts"] == [1] and r["objects"]["prob"]["windows"] == [4]
        assert np.array(r["per_window"]["prob"]).shape == (4, 3) and len(r["per_window"]["objects"]) == 4
    rows = (out / "entropy.csv").read_text().strip().splitlines()
    assert rows[0] == "model,study,variant,x,mean,ci95,windows"
    assert len(rows) == 1 + 2 * 2 * (3 + 1)              # models x variants x (3 sample counts + 1 object count)
    assert rows[1].startswith("sogmp:m,samples,binary,1,0.0,")
    assert (out / "entropy.png").stat().st_size > 10_000
    assert not (out / "metrics.json").exists()            # the study replaces the per-horizon metrics


def test_cli_refuses_deterministic_models_and_bad_numbers(tmp_path, capsys):
    data = static_dataset(tmp_path / "static", frames=16)
    student = save_model(tmp_path / "student.pt", SOGMPStudent(), {})
    torch.manual_seed(0)
    model = save_model(tmp_path / "m.pt", SOGMP(ModelConfig(model_type="sogmp")), {})
    base = ["eval", "--data", str(data), "--engine", "torch", "--no-progress", "--out", str(tmp_path / "o")]
    for name in (str(student), "last-frame"):
        assert sogmp(base + ["--model", str(model), name, "--entropy", "4"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "deterministic" in err and name in err
    for extra in (["--entropy", "-1"], ["--entropy", "4", "--entropy-horizon", "0"],
                  ["--entropy", "4", "--shard", "1/2"]):
        assert sogmp(base + ["--model", str(model)] + extra) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("sogmp eval --entropy:")
    assert not (tmp_path / "o").exists()
    with pytest.raises(ValueError, match="horizon >= 1"):
        entropy_study(data, [str(model)], horizon=0, progress=False)
