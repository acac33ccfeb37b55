"""Paired differences model - last frame, with 95 % CIs, per horizon (session 21).

    python docs/experiments/paired_ci.py DIR [MODEL_NAME] [METRIC ...]      (defaults: the first model; ospa wmse)

DIR is a ``sogmp eval`` output (its per_window.npz) or a ``sogmp replay`` output (its per_prediction.npz). Each
horizon pairs the windows / predictions that have a value for both. A difference whose CI excludes 0 is what
docs/results.md calls "holds"; one whose CI includes 0 is noise.
"""
import sys
from pathlib import Path

import numpy as np

from sogmp_ros.core.metrics import mean_ci95
from sogmp_ros.core.pipeline import TRIVIAL_GRIDS

d = Path(sys.argv[1])
if (d / "per_window.npz").exists():                   # sogmp eval: "v|<model>|<metric>"
    z = np.load(d / "per_window.npz")
    values = {k[2:]: z[k] for k in z.files if k.startswith("v|")}
else:                                                 # sogmp replay: "<predictor>|<metric>"
    z = np.load(d / "per_prediction.npz")
    values = {k: z[k] for k in z.files}
names = sorted({k.split("|")[0] for k in values} - {*TRIVIAL_GRIDS, "last-frame-nemc"})
model = sys.argv[2] if len(sys.argv) > 2 else names[0]
for met in sys.argv[3:] or ("ospa", "wmse"):
    diff = values[f"{model}|{met}"] - values[f"last-frame|{met}"]
    cols = []
    for h in range(diff.shape[1]):
        v = diff[:, h][np.isfinite(diff[:, h])]
        m, w = mean_ci95(v)
        cols.append(f"h{h + 1} {float(m):+.4f} ± {float(w):.4f} (n {len(v)})")
    print(f"{model} - last-frame, {met}: " + "  ".join(cols))
