"""Does binarising each sample before averaging sharpen the published map? 64 evenly spaced windows of
mines_exp1 (shared t+6 frame, 8 samples): the sample mean vs the mean of (sample > 0.5) vs the last frame.

    sogmp extract data/real/mines_exp1.bag --out /tmp/mines1 && python docs/experiments/product_check.py /tmp/mines1
"""
import sys

import numpy as np, torch
from sogmp_ros.core import metrics as M
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import WindowIndex, load_dataset
d = load_dataset(sys.argv[1])      # a dataset made by sogmp extract
L = ScanLayout.from_meta(d.meta)
win = WindowIndex(d, split=None, length=16)
idx = np.linspace(0, len(win) - 1, 64).round().astype(int)
for path in ("models/sogmp_pp.pt", "models/sogmp_pp_mines.pt"):
    model, _ = load_model(path); pred = Predictor(model)
    acc = {k: {m: [] for m in ("wmse", "ospa", "ssim")} for k in ("mean", "binarised", "last")}
    for s in range(0, len(idx), 8):
        b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
        obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=6)
        truth = pred.targets(b["scans"][:, 10:16], L, b["poses"][:, 10:16], obs.reference).float()
        steps = pred.rollout(obs, 6, 8, generator=seeded_generator(0, s), return_steps=True)   # [B,n,S,X,Y]
        prods = {"mean": steps.mean(2), "binarised": (steps > 0.5).float().mean(2),
                 "last": obs.grids[:, -1:].expand(-1, 6, -1, -1)}
        for k, p in prods.items():
            acc[k]["wmse"].append(M.wmse(p, truth).numpy()); acc[k]["ssim"].append(M.ssim(p, truth).numpy())
            acc[k]["ospa"].append(M.ospa(p, truth))
    print(path)
    for k, v in acc.items():
        print(f"  {k:10s}", " | ".join(f"{m} " + " ".join(f"{x:.3f}" for x in np.concatenate(v[m]).mean(0)) for m in ("wmse", "ssim", "ospa")))
