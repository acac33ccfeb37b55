"""Did the scans see the gaps? Free-space evidence at the cells where blur merges objects (issue 11, session 27).

Sessions 21 and 26 found that the mean map merges nearby objects: its cells between them (the target's "gap"
cells, core.metrics.gap_cells) are above OSPA's 0.3, and clearing them (an oracle) would take OSPA below the
last frame. SOGMP++ sees its inputs as binary hit grids and a binarised local map m, in which free and unknown
are both 0 (core.mapping.binary_map), so it cannot know whether a ray passed through a cell. This script asks
whether that knowledge would help: for the target's gap cells at steps 1 and 3, how many were seen free by the
newest scan (its rays, core.mapping.scan_updates) or by the 10-scan log-odds map (log-odds below the prior),
what the model predicts there, and what the mean map scores when the cells the inputs saw free are cleared
(not an oracle: it uses the inputs only; a crude stand-in for a model that reads free space).

    python docs/experiments/gap_evidence.py DATASET MODEL [WINDOWS]      (test split, 16 samples)
"""
import sys
import numpy as np, torch
from sogmp_ros.core import metrics as M
from sogmp_ros.core.mapping import MapperConfig, map_logodds, scan_updates
from sogmp_ros.core.models import load_model
from sogmp_ros.core.motion import compensate
from sogmp_ros.core.pipeline import Predictor, seeded_generator, trivial_grid
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import WindowIndex, load_dataset
torch.set_num_threads(1)
HS = (1, 3)
d = load_dataset(sys.argv[1]); model, _ = load_model(sys.argv[2]); n_win = int(sys.argv[3]) if len(sys.argv) > 3 else 24
L = ScanLayout.from_meta(d.meta); win = WindowIndex(d, split="test", length=10 + max(HS))
idx = np.linspace(0, len(win) - 1, n_win).round().astype(int); pred = Predictor(model)

READS = ("as published", "newest scan's free cells cleared", "map's free cells cleared", "oracle: gaps cleared",
         "last-frame")
score = {r: {h: {k: [] for k in ("wmse", "ssim", "ospa")} for h in HS} for r in READS}
gap = {h: np.zeros(5) for h in HS}       # gap cells: total, seen free by the newest scan, by the map, p sums
for s in range(0, len(idx), 8):
    b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
    r, po, ve = b["scans"][:, :10].float(), b["poses"][:, :10].float(), b["velocities"][:, :10].float()
    obs = pred.observe(r, L, po, ve, horizon=max(HS))
    comp = compensate(r, L, po, ve, horizon=max(HS), dt=pred.dt, compensate=pred.compensate)
    _, free = scan_updates(comp, L, pred.grid)
    free_last = free[:, -1]                                                   # [B, X, Y] newest scan's rays
    free_map = map_logodds(comp, L, pred.grid, MapperConfig()) < 0            # net free over the 10 scans
    T = pred.targets(b["scans"][:, 10:], L, b["poses"][:, 10:], obs.reference).float()
    P = pred.rollout_stats(obs, max(HS), 16, generator=seeded_generator(0, s), return_steps=True)[0]
    LF = trivial_grid("last-frame", obs.grids[:, -1], None)
    for h in HS:
        p, t = P[:, h - 1], T[:, h - 1]
        g = M.gap_cells(t)
        gap[h] += [g.sum(), (g & free_last).sum(), (g & free_map).sum(), p[g & free_map].sum(), p[g & ~free_map].sum()]
        zero = torch.zeros_like(p)
        for name, q in zip(READS, (p, torch.where(free_last, zero, p), torch.where(free_map, zero, p),
                                   torch.where(g, zero, p), LF)):
            score[name][h]["wmse"].append(M.wmse(q, t).numpy())
            score[name][h]["ssim"].append(M.ssim(q, t).numpy())
            score[name][h]["ospa"].append(M.ospa(q, t))
print(f"{sys.argv[1]}, {len(idx)} test windows, model {sys.argv[2]}")
for h in HS:
    n, fl, fm, pf, pu = gap[h]
    print(f"h{h}: {n / len(idx):.1f} gap cells per map; seen free by the newest scan {fl / n:.0%}, by the map {fm / n:.0%};"
          f" mean p there {pf / max(fm, 1):.2f} (seen free) / {pu / max(n - fm, 1):.2f} (not seen free)")
print("reading | " + " | ".join(f"{k.upper()} h{h}" for h in HS for k in ("wmse", "ssim", "ospa")))
for name, by_h in score.items():
    print(f"{name} | " + " | ".join(f"{np.concatenate(by_h[h][k]).mean():.4f}" if k != "ospa" else
                                    f"{np.concatenate(by_h[h][k]).mean():.2f}" for h in HS for k in ("wmse", "ssim", "ospa")))
