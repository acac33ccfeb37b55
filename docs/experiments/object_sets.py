"""Which small isolated objects an object term would weigh, by how the inputs saw them (issue 11, session 37).

Session 35's `--object-weight W --object-near off-map` raises the small isolated objects of the target that the
local static map m does not explain (`metrics.small_object_cells` & `metrics.off_map_cells`). It lowered the
lobby's h2 OSPA and cost SSIM on the real mine. Would a narrower set, the objects no input frame had seen (a leg
that moved; no occupied cell within 1 cell in any of the 10 compensated input grids: "unseen-any"; or in the
newest one: "unseen-last"; session 38: or the off-map ones on cells that the window's log-odds map calls free,
l < 0, i.e. seen free more often than hit: "seen-free", a person on floor the scans saw empty, not structure
coming into view), spare the mine? Only if the mine has few of them against the lobby. Per map, at steps
1-3, over N evenly spaced windows: the cells of each set, and how many of them the model's mean map (8 samples)
draws below OSPA's 0.3 (lost).

    python docs/experiments/object_sets.py DATASET MODEL N SPLIT       (SPLIT train / test, or all for an
                                                                        extracted bag)
"""
import sys

import numpy as np
import torch
import torch.nn.functional as F

from sogmp_ros.core import metrics as M
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import WindowIndex, load_dataset

torch.set_num_threads(1)
HS = (1, 2, 3)
d = load_dataset(sys.argv[1]); model, _ = load_model(sys.argv[2]); N = int(sys.argv[3])
split = None if sys.argv[4] == "all" else sys.argv[4]
L = ScanLayout.from_meta(d.meta); win = WindowIndex(d, split=split, length=10 + max(HS))
idx = np.linspace(0, len(win) - 1, N).round().astype(int); pred = Predictor(model)
acc = {h: np.zeros(10) for h in HS}


def dilate(x, s=1):
    """bool [B, H, W] -> cells within s cells (Chebyshev) of a True one."""
    return F.max_pool2d(x.float().unsqueeze(1), 2 * s + 1, stride=1, padding=s).squeeze(1) > 0


for s in range(0, N, 8):
    b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
    obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=max(HS),
                       with_free=True)                                               # seen_free: l < 0
    T = pred.targets(b["scans"][:, 10:10 + max(HS)], L, b["poses"][:, 10:10 + max(HS)], obs.reference).float()
    P = pred.rollout_stats(obs, max(HS), 8, generator=seeded_generator(0, s), return_steps=True)[0]
    free = obs.seen_free                                                             # seen free more than hit
    seen_any, seen_last = dilate((obs.grids >= 0.5).any(1)), dilate(obs.grids[:, -1] >= 0.5)
    for h in HS:
        t, lost = T[:, h - 1], P[:, h - 1] < 0.3
        small = M.small_object_cells(t)
        off = small & M.off_map_cells(t, obs.local_map)
        sets = (small, off, small & ~seen_any, small & ~seen_last, off & free)
        acc[h] += np.array([float(x.sum()) for x in sets] + [float((x & lost).sum()) for x in sets]) / N
print("cells per map: small, off-map, unseen-any, unseen-last, seen-free | of each, lost (mean map < 0.3)")
for h in HS:
    print(h, " ".join(f"{x:6.2f}" for x in acc[h]))
