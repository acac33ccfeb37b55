"""What are OSPA's "objects" in a dataset's ground truth, and which does a model's mean map lose? (issue 11, session 8)

OSPA (paper appendix B.1.2) binarises at 0.3 and clusters occupied cells with DBSCAN (eps 1.5 cells,
min_samples 1), so every isolated occupied cell is an object of its own. This script takes evenly spaced windows of
a dataset, and for the ground truth at step 1 (and the model's mean map at step 1, if a model is given) prints how
many clusters there are per map and how they split by size (cells per cluster), plus how many true clusters of
each size have a predicted cluster within 3 cells.

    python docs/experiments/ospa_objects.py DATA_DIR [MODEL.pt] [WINDOWS]

On a simulated dataset with pedestrian positions (``pedestrians.npy``) it also splits the true clusters into
pedestrians' (centre within 4 cells, 0.4 m, of a pedestrian at the step-1 time, in the frame the prediction was
made in) and the rest (walls, pillars, furniture): per map, how many of each the model loses (no predicted cluster
within 3 cells) and how many it merges (found, but sharing its nearest predicted cluster with another true
cluster of the same kind) (session 17).
"""
import sys

import numpy as np
import torch
from sklearn.cluster import DBSCAN

from sogmp_ros.core.grid import DEFAULT_GRID
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.core.transforms import se2_inverse_apply
from sogmp_ros.data.dataset import WindowIndex, load_dataset

SIZES = ((1, 1), (2, 3), (4, 9), (10, 10 ** 6))


def clusters(grid):
    """[H, W] -> (centres [K, 2], sizes [K]) of OSPA's clusters."""
    pts = np.argwhere(np.asarray(grid) > 0.3).astype(np.float64)
    if len(pts) == 0:
        return np.zeros((0, 2)), np.zeros(0, int)
    lab = DBSCAN(eps=1.5, min_samples=1).fit_predict(pts)
    k = lab.max() + 1
    return np.stack([pts[lab == i].mean(0) for i in range(k)]), np.bincount(lab, minlength=k)


d = load_dataset(sys.argv[1])
model = load_model(sys.argv[2])[0] if len(sys.argv) > 2 and sys.argv[2].endswith(".pt") else None
W = int(sys.argv[-1]) if sys.argv[-1].isdigit() else 48
split = "test" if d.meta.get("splits", {}).get("test") else None
win = WindowIndex(d, split=split, length=11)
idx = np.linspace(0, len(win) - 1, W).round().astype(int)
L = ScanLayout.from_meta(d.meta)
pred = Predictor(model if model is not None else load_model("models/sogmp_pp.pt")[0], engine="auto")
count = {s: [0, 0] for s in SIZES}                           # size bin -> [true clusters, found by the model]
peds = d.extras.get("pedestrians")
by_kind = {"pedestrian": [0, 0, 0], "static": [0, 0, 0]}     # kind -> [true clusters, found, merged into another]
peds_in_view = []


def pedestrian_cells(frame: int, ref: torch.Tensor) -> np.ndarray:
    """Pedestrian centres at ``frame`` in the grid frame of pose ``ref`` [3], as float cell indices [K, 2]."""
    q = torch.from_numpy(np.asarray(peds[frame], np.float32))
    q = q[torch.isfinite(q).all(1)]
    local = se2_inverse_apply(ref.float(), torch.cat([q, torch.zeros(len(q), 1)], 1))       # [K, 3]
    g = DEFAULT_GRID
    return torch.stack([(local[:, 0] - g.x_min) / g.resolution - 0.5,
                        (local[:, 1] - g.y_min) / g.resolution - 0.5], -1).numpy()
n_true, n_pred = [], []
for s in range(0, len(idx), 8):
    b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
    obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=1)
    truth = pred.targets(b["scans"][:, 10:11], L, b["poses"][:, 10:11], obs.reference)[:, 0].float()
    mean = pred.rollout_stats(obs, 1, 8, generator=seeded_generator(0, s))[0] if model is not None else None
    for i in range(truth.shape[0]):
        c_t, z_t = clusters(truth[i])
        n_true.append(len(z_t))
        c_p = clusters(mean[i])[0] if mean is not None else np.zeros((0, 2))
        n_pred.append(len(c_p))
        near = (np.linalg.norm(c_t[:, None] - c_p[None], axis=-1).min(1) <= 3.0) if len(c_p) else np.zeros(len(z_t), bool)
        for lo, hi in SIZES:
            sel = (z_t >= lo) & (z_t <= hi)
            count[lo, hi][0] += int(sel.sum())
            count[lo, hi][1] += int(near[sel].sum())
        if peds is not None and len(z_t):
            pc = pedestrian_cells(int(win.starts[idx[s + i]]) + 10, obs.reference[i])
            inside = ((pc >= -0.5) & (pc < np.array(DEFAULT_GRID.shape) - 0.5)).all(1)
            peds_in_view.append(int(inside.sum()))
            is_ped = (np.linalg.norm(c_t[:, None] - pc[None], axis=-1).min(1) <= 4.0) if len(pc) else np.zeros(len(z_t), bool)
            # a found true cluster whose nearest predicted cluster is also the nearest of another found one of
            # its kind was merged with it: found - distinct nearest predicted clusters
            nearest = np.linalg.norm(c_t[:, None] - c_p[None], axis=-1).argmin(1) if len(c_p) else np.zeros(len(z_t), int)
            for kind, sel in (("pedestrian", is_ped), ("static", ~is_ped)):
                f = sel & near
                by_kind[kind][0] += int(sel.sum())
                by_kind[kind][1] += int(f.sum())
                by_kind[kind][2] += int(f.sum()) - len(np.unique(nearest[f]))
print(f"{len(n_true)} windows of {sys.argv[1]}: {np.mean(n_true):.1f} true clusters per map at step 1"
      + (f", {np.mean(n_pred):.1f} in the model's mean map" if model is not None else ""))
tot = sum(v[0] for v in count.values())
for (lo, hi), (n, found) in count.items():
    size = f"{lo}" if lo == hi else f"{lo}-{hi}" if hi < 10 ** 6 else f">= {lo}"
    line = f"  clusters of {size:>5} cells: {n / len(n_true):5.2f} per map ({100 * n / max(tot, 1):4.1f} %)"
    if model is not None:
        line += f", {100 * found / max(n, 1):5.1f} % of them with a predicted cluster within 3 cells"
    print(line)
if peds is not None:
    print(f"  pedestrians inside the grid: {np.mean(peds_in_view):.2f} per map")
    for kind, (n, found, merged) in by_kind.items():
        line = f"  {kind:>10} clusters: {n / len(n_true):5.2f} per map"
        if model is not None:
            line += (f", {100 * found / max(n, 1):5.1f} % found; per map lost {(n - found) / len(n_true):.2f},"
                     f" merged into another of its kind {merged / len(n_true):.2f}")
        print(line)
