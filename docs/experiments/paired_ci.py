"""Paired per-window differences model - last frame, with 95 % CIs, from an eval run's per_window.npz (session 21).

    python docs/experiments/paired_ci.py EVAL_DIR [MODEL_NAME] [METRIC ...]      (defaults: the first model; ospa wmse)

A difference whose CI excludes 0 is what docs/results.md calls "holds"; one whose CI includes 0 is noise.
"""
import sys

import numpy as np

from sogmp_ros.core.metrics import mean_ci95

z = np.load(f"{sys.argv[1]}/per_window.npz")
names = sorted({k.split("|")[1] for k in z.files if k.startswith("v|")} - {"last-frame"})
model = sys.argv[2] if len(sys.argv) > 2 else names[0]
for met in sys.argv[3:] or ("ospa", "wmse"):
    mu, hw = mean_ci95(z[f"v|{model}|{met}"] - z[f"v|last-frame|{met}"])
    print(f"{model} - last-frame, {met}: " + "  ".join(f"h{h + 1} {m:+.3f} ± {w:.3f}" for h, (m, w) in enumerate(zip(mu, hw))))
