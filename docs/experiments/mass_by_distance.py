"""Where does the object term's SSIM cost on the mine sit? Mean p of the mean map per class of target cell (issue 11,
session 38).

Session 35's object term lowered the lobby's short-horizon OSPA and cost SSIM on the real mine. For several models
on the same N evenly spaced windows (8 samples, steps 1-3), the mean map's p averaged over the target's occupied
cells (explained by the local static map m or off it, `metrics.off_map_cells`), over its free cells by Chebyshev
distance to the nearest occupied one (1, 2-3, 4 or more) and over the free cells the newest input grid held
occupied; then SSIM (eq. 16) and the cells per map at p >= 0.3 that are free in the target. A faint haze on the
many far free cells costs SSIM most (session 6, `ssim_haze.py`).

    python docs/experiments/mass_by_distance.py DATASET N SPLIT MODEL [MODEL ...]    (SPLIT train / test / all)
"""
import sys
import numpy as np, torch, torch.nn.functional as F
from sogmp_ros.core import metrics as M
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import WindowIndex, load_dataset
torch.set_num_threads(1)
HS = (1, 2, 3)
d = load_dataset(sys.argv[1]); N = int(sys.argv[2]); split = None if sys.argv[3] == "all" else sys.argv[3]
models = sys.argv[4:]
L = ScanLayout.from_meta(d.meta); win = WindowIndex(d, split=split, length=10 + max(HS))
idx = np.linspace(0, len(win) - 1, N).round().astype(int)
preds = [Predictor(load_model(m)[0]) for m in models]
names = ["occ on-map", "occ off-map", "free 1 from occ", "free 2-3", "free 4+", "free, last frame occ"]
acc = {(k, h): np.zeros(len(names) + 2) for k in range(len(models)) for h in HS}
cnt = {h: np.zeros(len(names)) for h in HS}
def dil(x, s):
    return F.max_pool2d(x.float().unsqueeze(1), 2 * s + 1, stride=1, padding=s).squeeze(1) > 0
for s in range(0, N, 8):
    b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
    for k, pred in enumerate(preds):
        obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=max(HS))
        T = pred.targets(b["scans"][:, 10:10 + max(HS)], L, b["poses"][:, 10:10 + max(HS)], obs.reference).float()
        P = pred.rollout_stats(obs, max(HS), 8, generator=seeded_generator(0, s), return_steps=True)[0].float()
        for h in HS:
            t, p = T[:, h - 1], P[:, h - 1]
            occ = t >= 0.5; off = M.off_map_cells(t, obs.local_map)
            d1, d3 = dil(occ, 1), dil(occ, 3)
            last = obs.grids[:, -1] >= 0.5
            cls = [occ & ~off, off, ~occ & d1, ~occ & d3 & ~d1, ~d3, last & ~occ]
            for c, mask in enumerate(cls):
                acc[(k, h)][c] += float(p[mask].sum())
                if k == 0: cnt[h][c] += float(mask.sum())
            acc[(k, h)][-2] += float(M.ssim(p, t).sum())
            acc[(k, h)][-1] += float(((p >= 0.3) & ~occ).sum())
print("mean p per class:", names, "| SSIM | cells >= 0.3 on free target, per map")
for h in HS:
    print("h", h, "cells/map", " ".join(f"{x / N:7.1f}" for x in cnt[h]))
    for k, m in enumerate(models):
        a = acc[(k, h)]
        print(f"  {m.split('/')[-2]:8s}", " ".join(f"{a[c] / cnt[h][c]:7.4f}" for c in range(len(names))),
              f"{a[-2] / N:7.4f} {a[-1] / N:7.1f}")
