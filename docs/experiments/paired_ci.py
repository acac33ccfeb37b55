"""Paired differences, with 95 % CIs, per horizon (sessions 21-22): a model minus the last frame of the same run,
or minus another run's model over the same windows / predictions (``--against``).

    python docs/experiments/paired_ci.py DIR [MODEL_NAME] [METRIC ...]      (defaults: the first model; ospa wmse)
    python docs/experiments/paired_ci.py DIR [MODEL_NAME] [METRIC ...] --against DIR2    (DIR2's first model)
    python docs/experiments/paired_ci.py DIR ... --wins      (also: in how many rows the model is better, median)
    python docs/experiments/paired_ci.py DIR ... --block 10  (CIs over means of 10 consecutive rows, session 29)
    python docs/experiments/paired_ci.py DIR ... --base last-or-map   (minus another trivial predictor of the run,
                                                                       e.g. max(last frame, m); session 43)

DIR is a ``sogmp eval`` output (its per_window.npz) or a ``sogmp replay`` output (its per_prediction.npz). Each
horizon pairs the windows / predictions that have a value for both; ``--against`` needs the same protocol in both
runs (same bag or split, windows, horizon), which it checks through the last frame's values. Two ``sogmp eval``
runs over different subsets of the same evenly spaced windows (a shard against the whole run, session 28) are
paired on the window positions they share. A difference whose
CI excludes 0 is what docs/results.md calls "holds"; one whose CI includes 0 is noise. ``--block K`` first averages
the differences of K consecutive rows (the last block may be shorter) and takes the CI over those block means: for a
replay with ``--every 1``, whose neighbouring windows share 9 of their 10 frames and are not independent.
"""
import argparse
from pathlib import Path

import numpy as np

from sogmp_ros.core.metrics import mean_ci95
from sogmp_ros.core.pipeline import TRIVIAL_GRIDS


def load(d: Path) -> tuple[dict, list[str], np.ndarray | None]:
    """{"<predictor>|<metric>": [rows, horizon]}, the learned models' names and the rows' window positions
    (sogmp eval only; None for a replay), of one run."""
    positions = None
    if (d / "per_window.npz").exists():               # sogmp eval: "v|<model>|<metric>"
        z = np.load(d / "per_window.npz")
        values = {k[2:]: z[k] for k in z.files if k.startswith("v|")}
        positions = z["positions"] if "positions" in z.files else None
    else:                                             # sogmp replay: "<predictor>|<metric>"
        z = np.load(d / "per_prediction.npz")
        values = {k: z[k] for k in z.files}
    return values, sorted({k.split("|")[0] for k in values} - {*TRIVIAL_GRIDS, "last-frame-nemc"}), positions


def common_rows(values: dict, pos: np.ndarray, other: dict, pos2: np.ndarray) -> tuple[dict, dict]:
    """Both runs restricted to the window positions they share, in the same order."""
    shared, i, j = np.intersect1d(pos, pos2, return_indices=True)
    if len(shared) == 0:
        raise SystemExit("the two runs share no window position")
    return {k: v[i] for k, v in values.items()}, {k: v[j] for k, v in other.items()}


p = argparse.ArgumentParser()
p.add_argument("dir", type=Path)
p.add_argument("rest", nargs="*", help="[MODEL_NAME] [METRIC ...]")
p.add_argument("--against", type=Path, default=None, help="another run of the same protocol: its first model")
p.add_argument("--wins", action="store_true", help="also the rows where the model is better, and the median difference")
p.add_argument("--base", default="last-frame", choices=TRIVIAL_GRIDS,
               help="without --against: the trivial predictor of the same run to subtract (default last-frame)")
p.add_argument("--block", type=int, default=1, help="CIs over the means of this many consecutive rows (default 1)")
a = p.parse_args()
if a.against is not None and a.base != "last-frame":
    raise SystemExit("--base names a trivial predictor of DIR's own run; with --against the base is DIR2's model")
values, names, pos = load(a.dir)
model = a.rest[0] if a.rest and a.rest[0] in names else names[0]
metrics = [m for m in a.rest if m != model] or ["ospa", "wmse"]
if a.against is not None:
    other, other_names, pos2 = load(a.against)
    if pos is not None and pos2 is not None and (len(pos) != len(pos2) or (pos != pos2).any()):
        values, other = common_rows(values, pos, other, pos2)
        print(f"paired on the {len(values['last-frame|wmse'])} window positions both runs share")
    lf, lf2 = values["last-frame|wmse"], other["last-frame|wmse"]
    if lf.shape != lf2.shape or not np.allclose(lf, lf2, equal_nan=True):
        raise SystemExit(f"{a.dir} and {a.against} do not score the same windows (their last-frame values differ)")
    base, label = {m: other[f"{other_names[0]}|{m}"] for m in metrics}, f"{other_names[0]} of {a.against}"
else:
    base, label = {m: values[f"{a.base}|{m}"] for m in metrics}, a.base
def block_means(v: np.ndarray, k: int) -> np.ndarray:
    """Means of k consecutive rows of v [rows] (NaN rows left out; blocks with no value dropped)."""
    if k <= 1:
        return v[np.isfinite(v)]
    pad = np.full(-len(v) % k, np.nan)
    b = np.concatenate([v, pad]).reshape(-1, k)
    ok = np.isfinite(b).any(1)
    return np.nanmean(b[ok], 1)


if a.block < 1:
    raise SystemExit("--block must be >= 1")
for met in metrics:
    diff = values[f"{model}|{met}"] - base[met]
    cols = []
    for h in range(diff.shape[1]):
        v = block_means(diff[:, h], a.block)
        m, w = mean_ci95(v)
        better = int((v > 0).sum() if met == "ssim" else (v < 0).sum())
        extra = f", better in {better}, median {float(np.median(v)):+.4f}" if a.wins else ""
        cols.append(f"h{h + 1} {float(m):+.4f} ± {float(w):.4f} (n {len(v)}{extra})")
    print(f"{model} - {label}, {met}: " + "  ".join(cols))
