"""The paper scores samples, we score their mean: does it matter for SSIM / OSPA on a real bag? (issue 11, session 8)

The paper's Fig. 3 draws "95 % confidence intervals over 32 samples" for SOGMP(++) (paper section 3.2): the metrics
are computed per sample. `sogmp eval` / `sogmp replay` score the sample mean (the map the node publishes). This
script scores, on evenly spaced windows of an extracted bag, for steps 1..6: the mean map; each sample's
probability map (metrics averaged over the samples); each sample binarised at 0.5 (the paper calls its samples
binary OGMs); and the compensated last frame.

    sogmp extract data/real/mines_exp2.bag --out /tmp/mines2
    python docs/experiments/per_sample_scores.py /tmp/mines2 models/sogmp_pp.pt [WINDOWS] [SAMPLES]
"""
import sys

import numpy as np
import torch

from sogmp_ros.core import metrics as M
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator, trivial_grid
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import WindowIndex, load_dataset

H = 6
d = load_dataset(sys.argv[1])
model, _ = load_model(sys.argv[2])
W = int(sys.argv[3]) if len(sys.argv) > 3 else 48
S = int(sys.argv[4]) if len(sys.argv) > 4 else 8
L = ScanLayout.from_meta(d.meta)
win = WindowIndex(d, split=None, length=10 + H)
idx = np.linspace(0, len(win) - 1, W).round().astype(int)
pred = Predictor(model, engine="auto")
samples, truth, last = [], [], []
for s in range(0, len(idx), 8):
    b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
    obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=H)
    truth.append(pred.targets(b["scans"][:, 10:], L, b["poses"][:, 10:], obs.reference).float())
    samples.append(pred.rollout(obs, H, S, generator=seeded_generator(0, s), return_steps=True).float())  # [B,H,S,X,Y]
    last.append(trivial_grid("last-frame", obs.grids[:, -1], None)[:, None].expand(-1, H, -1, -1))
P, T, LF = torch.cat(samples), torch.cat(truth), torch.cat(last)
TS = T[:, :, None].expand_as(P)


def show(name, p, t):
    w, ss = M.wmse(p, t), M.ssim(p, t)
    o = np.asarray(M.ospa(p.reshape(-1, 64, 64), t.reshape(-1, 64, 64))).reshape(p.shape[:-2])
    while w.dim() > 2:                                   # samples: average over them per window
        w, ss, o = w.mean(-1), ss.mean(-1), o.mean(-1)
    w, ss, o = w.mean(0), ss.mean(0), o.mean(0)
    print(f"{name:26s} WMSE " + " ".join(f"{x:.4f}" for x in w) + " | SSIM " + " ".join(f"{x:.3f}" for x in ss)
          + " | OSPA " + " ".join(f"{x:.2f}" for x in o))


print(f"{len(idx)} windows of {sys.argv[1]}, {S} samples, steps 1..{H}")
show("mean map (published)", P.mean(2), T)
show("each sample, probability", P, TS)
show("each sample, binarised 0.5", (P > 0.5).float(), TS)
show("last-frame", LF, T)
