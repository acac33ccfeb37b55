"""Is the SSIM gap to the last frame the mean map's faint haze, or its blur? (issue 11, session 6)

SSIM's constants are tiny (C1 = 1e-4, C2 = 9e-4, data range 1). In an 11 x 11 window where the truth is
empty, a uniform haze p = 0.01 alone halves SSIM. This script scores the model's mean map on evenly spaced
windows of an extracted bag in several forms: as computed; as published (rounded to 1 %); with p < t set to 0
(haze removed); and sharpened, p' = sigmoid(k logit p). It prints them next to the last frame.

    sogmp extract data/real/mines_exp2.bag --out /tmp/mines2
    python docs/experiments/ssim_haze.py /tmp/mines2 models/sogmp_pp.pt
"""
import sys
import numpy as np, torch
from sogmp_ros.core import metrics as M
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator, trivial_grid
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import WindowIndex, load_dataset
torch.set_num_threads(1)
d = load_dataset(sys.argv[1]); model, _ = load_model(sys.argv[2])
L = ScanLayout.from_meta(d.meta); win = WindowIndex(d, split=None, length=16)
idx = np.linspace(0, len(win) - 1, 48).round().astype(int); pred = Predictor(model)
P, T, LF = [], [], []
for s in range(0, len(idx), 8):
    b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
    obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=6, with_map=True)
    T.append(pred.targets(b["scans"][:, 10:16], L, b["poses"][:, 10:16], obs.reference).float())
    P.append(pred.rollout_stats(obs, 6, 8, generator=seeded_generator(0, s), return_steps=True)[0])
    LF.append(trivial_grid("last-frame", obs.grids[:, -1], None)[:, None].expand(-1, 6, -1, -1))
P, T, LF = torch.cat(P), torch.cat(T), torch.cat(LF)
free = P[T == 0]
print("free-cell mean p: quantiles 50/90/99:", [round(float(free.quantile(q)), 4) for q in (0.5, 0.9, 0.99)],
      "share > 0.005:", round(float((free > 0.005).float().mean()), 3), "> 0.02:", round(float((free > 0.02).float().mean()), 3))
def show(name, p):
    w, ss, o = M.wmse(p, T).mean(0), M.ssim(p, T).mean(0), np.asarray(M.ospa(p, T)).mean(0)
    print(f"{name:22s} WMSE " + " ".join(f"{x:.4f}" for x in w) + " | SSIM " + " ".join(f"{x:.3f}" for x in ss) + " | OSPA " + " ".join(f"{x:.2f}" for x in o))
show("model", P)
show("model, published %", torch.round(P * 100) / 100)
for t in (0.01, 0.02, 0.05):
    show(f"model, p<{t} -> 0", torch.where(P < t, torch.zeros_like(P), P))
show("last-frame", LF)
lg = torch.logit(P.clamp(1e-6, 1 - 1e-6))
for k in (1.5, 2.0, 3.0):
    show(f"model, sharpen k={k}", torch.sigmoid(k * lg))
