"""Can blending the last scan into the prediction pass the SSIM / OSPA targets, and at what cost? (issue 11, session 9)

The "anchored" map is p' = a * last + (1 - a) * p: the model's sample-mean map p mixed with the compensated last
frame (binary), optionally with cells below a floor t published as 0 (the haze SSIM punishes). This scores it for
several a on evenly spaced windows of a dataset, next to the model and the last frame, and prints the per-cell
BCE (log loss) of each a per step, i.e. which a the data's likelihood prefers.

    sogmp extract data/real/mines_exp2.bag --out /tmp/mines2
    python docs/experiments/anchor_blend.py /tmp/mines2 models/sogmp_pp.pt 48 6
    python docs/experiments/anchor_blend.py /tmp/lobby models/sogmp_pp.pt 48 10 test

Arguments: DATA MODEL WINDOWS HORIZON [SPLIT (default: every window)]. 8 samples, bf16 autocast, seeded.
"""
import sys

import numpy as np
import torch

from sogmp_ros.core import metrics as M
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator, trivial_grid
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.learn.evaluate import select_windows
from sogmp_ros.data.dataset import load_dataset

data, model_path, n, H = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
split = sys.argv[5] if len(sys.argv) > 5 else "all"
d = load_dataset(data)
model, _ = load_model(model_path)
L = ScanLayout.from_meta(d.meta)
win, idx = select_windows(d, split, 10 + H, n, name=data)
pred = Predictor(model)
P, T, LF = [], [], []
with torch.autocast("cpu", dtype=torch.bfloat16):
    for s in range(0, len(idx), 8):
        b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
        obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=H,
                           with_map=True)
        T.append(pred.targets(b["scans"][:, 10:10 + H], L, b["poses"][:, 10:10 + H], obs.reference).float())
        P.append(pred.rollout_stats(obs, H, 8, generator=seeded_generator(0, s), return_steps=True)[0].float())
        LF.append(trivial_grid("last-frame", obs.grids[:, -1], None)[:, None].expand(-1, H, -1, -1).float())
P, T, LF = torch.cat(P), torch.cat(T), torch.cat(LF)          # [N, H, X, Y]
print(f"# {data}, {model_path}: {len(idx)} windows, horizon {H}, 8 samples")


def show(name, p):
    w, ss, o = M.wmse(p, T).mean(0), M.ssim(p, T).mean(0), np.asarray(M.ospa(p, T)).mean(0)
    print(f"{name:22s} WMSE " + " ".join(f"{x:.4f}" for x in w) + " | SSIM " + " ".join(f"{x:.3f}" for x in ss)
          + " | OSPA " + " ".join(f"{x:.2f}" for x in o), flush=True)


show("model", P)
show("last-frame", LF)
for a in (0.2, 0.35, 0.5, 0.65):
    b = a * LF + (1 - a) * P
    show(f"anchored a={a}", b)
    show(f"anchored a={a}, p<.02=0", torch.where(b < 0.02, torch.zeros_like(b), b))
print("per-cell BCE x 100 (lower: the data's likelihood prefers it)")
for a in (0.0, 0.1, 0.2, 0.35, 0.5, 0.65):
    b = (a * LF + (1 - a) * P).clamp(1e-3, 1 - 1e-3)
    bce = -(T * b.log() + (1 - T) * (1 - b).log()).mean((0, 2, 3))
    print(f"a={a:<5} " + " ".join(f"{100 * x:.3f}" for x in bce))
print("planner's view (prediction_threshold 0.5): share of the model's p > 0.5 cells outside the last scan that stay > 0.5")
new = (P > 0.5) & (LF < 0.5)
for a in (0.2, 0.35, 0.5, 0.65):
    print(f"a={a:<5} {float(((1 - a) * P[new] > 0.5).float().mean()):.3f}")
