"""docs/experiments/paired_ci.py, whose CIs docs/results.md quotes: two `sogmp eval` runs over different subsets of
the same windows (a shard against the whole run, session 28) are paired on the window positions they share."""
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def run_dir(d: Path, positions, model, last):
    d.mkdir()
    np.savez(d / "per_window.npz", positions=np.asarray(positions),
             **{"v|m|wmse": np.asarray(model, float)[:, None], "v|last-frame|wmse": np.asarray(last, float)[:, None]})
    return d


def paired(*args):
    return subprocess.run([sys.executable, "docs/experiments/paired_ci.py", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True)


def test_a_shard_is_paired_with_the_whole_run_on_its_windows(tmp_path):
    # the whole run scores windows 0, 8, 16, 24; the shard 8 and 24 (and 40, which the whole run lacks)
    whole = run_dir(tmp_path / "whole", [0, 8, 16, 24], [0.5, 0.2, 0.9, 0.4], [0.6, 0.3, 0.1, 0.5])
    shard = run_dir(tmp_path / "shard", [8, 24, 40], [0.3, 0.6, 0.0], [0.3, 0.5, 0.7])
    p = paired(shard, "m", "wmse", "--against", whole)
    assert p.returncode == 0, p.stderr
    assert "paired on the 2 window positions" in p.stdout
    assert "h1 +0.1500 ± " in p.stdout and "(n 2)" in p.stdout      # (0.3 - 0.2 + 0.6 - 0.4) / 2
    # the same positions but other windows behind them (their last-frame values differ): refused
    other = run_dir(tmp_path / "other", [8, 24], [0.3, 0.6], [0.9, 0.9])
    p = paired(other, "m", "wmse", "--against", whole)
    assert p.returncode != 0 and "do not score the same windows" in p.stderr
    # no shared window at all
    far = run_dir(tmp_path / "far", [48, 56], [0.3, 0.6], [0.3, 0.5])
    p = paired(far, "m", "wmse", "--against", whole)
    assert p.returncode != 0 and "share no window position" in p.stderr


def test_block_means_pair_overlapping_windows_by_runs_of_consecutive_rows(tmp_path):
    # differences model - last: 0.1, 0.3 | 0.2, nan | -0.1 -> blocks of 2: 0.2, 0.2, -0.1 (mean 0.1, n 3)
    d = run_dir(tmp_path / "r", [0, 1, 2, 3, 4], [0.6, 0.8, 0.7, np.nan, 0.4], [0.5, 0.5, 0.5, 0.5, 0.5])
    p = paired(d, "m", "wmse", "--block", "2")
    assert p.returncode == 0, p.stderr
    assert "h1 +0.1000 ± " in p.stdout and "(n 3)" in p.stdout
    p = paired(d, "m", "wmse")                            # rows: 0.1, 0.3, 0.2, -0.1 (the NaN left out)
    assert "h1 +0.1250 ± " in p.stdout and "(n 4)" in p.stdout
    assert paired(d, "m", "wmse", "--block", "0").returncode != 0


def test_base_subtracts_another_trivial_predictor_of_the_same_run(tmp_path):
    d = tmp_path / "b"
    d.mkdir()
    np.savez(d / "per_prediction.npz", **{"model|wmse": np.array([[0.4], [0.2]]),
                                          "last-frame|wmse": np.array([[0.5], [0.5]]),
                                          "last-or-map|wmse": np.array([[0.1], [0.3]])})
    p = paired(d, "model", "wmse", "--base", "last-or-map")          # (0.3 - 0.1) / 2
    assert p.returncode == 0, p.stderr
    assert "model - last-or-map, wmse: h1 +0.1000 ± " in p.stdout
    assert "model - last-frame, wmse: h1 -0.2000 ± " in paired(d, "model", "wmse").stdout
    assert paired(d, "model", "wmse", "--base", "oracle").returncode != 0
    p = paired(d, "model", "wmse", "--base", "last-or-map", "--against", d)     # two bases at once: refused
    assert p.returncode != 0 and "with --against the base is DIR2's model" in p.stderr
