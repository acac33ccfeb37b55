"""Why a calibrated predictor loses WMSE to "max(last frame, m)": WMSE's median-frequency weights.

WMSE weighs an occupied cell ~40x a free one (2-3 % of the cells are occupied), so for a cell that is
occupied with probability q the WMSE-optimal prediction is p* = q w_o / (q w_o + (1 - q) w_f), far above q:
an over-predicting map scores better than a calibrated one. This script scales the model's mean map's
odds by r (p' = r p / (r p + 1 - p); r = 1 is the model as shipped) on evenly spaced windows of an
extracted bag and prints WMSE / SSIM / OSPA per step next to the trivial predictors.

    sogmp extract data/real/mines_exp2.bag --out /tmp/mines2
    python docs/experiments/wmse_odds.py /tmp/mines2 MODEL.pt [r ...]
"""
import sys

import numpy as np
import torch

from sogmp_ros.core import metrics as M
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator, trivial_grid
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import WindowIndex, load_dataset

d = load_dataset(sys.argv[1])
model, _ = load_model(sys.argv[2])
ratios = [float(x) for x in sys.argv[3:]] or [1.0, 2.0, 4.0, 8.0]
L = ScanLayout.from_meta(d.meta)
win = WindowIndex(d, split=None, length=16)
idx = np.linspace(0, len(win) - 1, 64).round().astype(int)
pred = Predictor(model)
rows = {**{f"model odds x{r:g}": [] for r in ratios}, "last-frame": [], "last-or-map": []}
for s in range(0, len(idx), 8):
    b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
    obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=6, with_map=True)
    truth = pred.targets(b["scans"][:, 10:16], L, b["poses"][:, 10:16], obs.reference).float()
    mean = pred.rollout_stats(obs, 6, 8, generator=seeded_generator(0, s), return_steps=True)[0]
    for r in ratios:
        rows[f"model odds x{r:g}"].append(r * mean / (r * mean + 1 - mean))
    for name in ("last-frame", "last-or-map"):
        rows[name].append(trivial_grid(name, obs.grids[:, -1], obs.local_map)[:, None].expand(-1, 6, -1, -1))
    rows.setdefault("_truth", []).append(truth)
truth = torch.cat(rows.pop("_truth"))
for name, ps in rows.items():
    p = torch.cat(ps)
    w, ss, o = M.wmse(p, truth).mean(0), M.ssim(p, truth).mean(0), np.asarray(M.ospa(p, truth)).mean(0)
    print(f"{name:16s} WMSE " + " ".join(f"{x:.4f}" for x in w) + " | SSIM " + " ".join(f"{x:.3f}" for x in ss)
          + " | OSPA " + " ".join(f"{x:.2f}" for x in o))
