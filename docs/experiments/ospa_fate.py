"""Where do OSPA's objects go? Each true object's fate in the predicted mean map (issue 11, session 21).

OSPA (eq. 17, appendix B.1.2) clusters the cells above 0.3 with DBSCAN (eps 1.5 cells) and charges the cut-off
c = 10 for every object one side has more of. For each true object (a DBSCAN cluster of the target map) this
script asks what the predictor made of it:
- lost: none of its cells is above 0.3 in the prediction;
- merged: its cells above 0.3 belong to a predicted cluster that also covers another true object;
- found: otherwise. Predicted clusters with no true cell are counted as spurious.
A second table gives OSPA of the mean map as published, read as p' = p / (p + r (1 - p)) for r = 2 and 3 (the same
as raising OSPA's threshold to 0.46 / 0.56), and two oracles that use the truth: p set to 0 on the free cells that
lie between two occupied ones (offsets 1-2 on either side along a row, column or diagonal: "gap" cells, where blur
merges objects), and p set to 0 on every free cell (only misses remain). Session 28 adds a third: p set to 0 only on
the gap cells next to an occupied target cell that the local static map m does not explain (``metrics.off_map_cells``:
people, and structure no input frame saw), the cells the ``--gap-near off-map`` training term weighs.
Session 35 adds two oracles for lost objects: p raised to at least 0.5 on the cells of the target's small isolated
objects (``metrics.small_object_cells``: at most 3 occupied cells within 3 cells of each), and on those of
them that m does not explain (the cells the ``--object-weight`` training term weighs).

    python docs/experiments/ospa_fate.py DATASET MODEL [WINDOWS [HORIZONS [SPLIT]]]   (16 samples; HORIZONS
        comma-separated, default 1,3; SPLIT test (default), or all for a dataset with no test split, such as
        one bag made by `sogmp extract`: session 36)
"""
import sys
import numpy as np, torch
from sogmp_ros.core import metrics as M
from sklearn.cluster import DBSCAN
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator, trivial_grid
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import WindowIndex, load_dataset
torch.set_num_threads(1)
HS = tuple(int(h) for h in sys.argv[4].split(",")) if len(sys.argv) > 4 else (1, 3)
d = load_dataset(sys.argv[1]); model, _ = load_model(sys.argv[2]); n_win = int(sys.argv[3]) if len(sys.argv) > 3 else 24
SPLIT = sys.argv[5] if len(sys.argv) > 5 else "test"
L = ScanLayout.from_meta(d.meta); win = WindowIndex(d, split=None if SPLIT == "all" else SPLIT, length=10 + max(HS))
if len(win) == 0:
    sys.exit(f"ospa_fate: no {10 + max(HS)}-frame windows in the {SPLIT} split of {sys.argv[1]} (try SPLIT all)")
idx = np.linspace(0, len(win) - 1, n_win).round().astype(int); pred = Predictor(model)


def labels(g, thr=0.3):
    """Cluster label per cell [H, W] (-1: below the threshold), as metrics.extract_targets clusters them."""
    lab = np.full(g.shape, -1)
    pts = np.argwhere(g > thr)
    if len(pts):
        lab[tuple(pts.T)] = DBSCAN(eps=1.5, min_samples=1).fit_predict(pts.astype(float))
    return lab


def fate(p, t):
    """-> counts (true, lost, merged, found, predicted, spurious) for one map pair."""
    lp, lt = labels(p), labels(t)
    n_true, n_pred = lt.max() + 1, lp.max() + 1
    lost = merged = 0
    owners = {}                                              # predicted cluster -> true clusters it covers
    for k in range(n_true):
        hit = lp[lt == k]; hit = hit[hit >= 0]
        for c in np.unique(hit):
            owners.setdefault(c, set()).add(k)
    for k in range(n_true):
        hit = lp[lt == k]; hit = np.unique(hit[hit >= 0])
        if len(hit) == 0:
            lost += 1
        elif any(len(owners[c]) > 1 for c in hit):
            merged += 1
    spurious = n_pred - len(owners)
    return np.array([n_true, lost, merged, n_true - lost - merged, n_pred, spurious])


READS = ("as published", "read r = 2", "read r = 3", "oracle: gaps cleared", "oracle: off-map gaps cleared",
         "oracle: free cells cleared", "oracle: small objects found", "oracle: small off-map found", "last-frame")
acc = {name: {h: np.zeros(6) for h in HS} for name in ("model", "last-frame")}
ospa = {name: {h: [] for h in HS} for name in READS}
share = {h: np.zeros(2) for h in HS}                         # gap cells, and those next to an off-map cell
for s in range(0, len(idx), 8):
    b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
    # the local map m only for a model that reads it (SOGMP++), as the predictor decides
    obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=max(HS))
    T = pred.targets(b["scans"][:, 10:], L, b["poses"][:, 10:], obs.reference).float()
    P = pred.rollout_stats(obs, max(HS), 16, generator=seeded_generator(0, s), return_steps=True)[0]
    LF = trivial_grid("last-frame", obs.grids[:, -1], None)
    for h in HS:
        for i in range(len(T)):
            acc["model"][h] += fate(P[i, h - 1].numpy(), T[i, h - 1].numpy())
            acc["last-frame"][h] += fate(LF[i].numpy(), T[i, h - 1].numpy())
        p, t = P[:, h - 1], T[:, h - 1]
        zero = torch.zeros_like(p)
        off = M.off_map_cells(t, obs.local_map)
        gaps, near = M.gap_cells(t), M.gap_cells(t, near=off)                                # session 28
        share[h] += [float(gaps.sum()), float(near.sum())]
        small, small_off = M.small_object_cells(t), M.small_object_cells(t, near=off)        # session 35
        for name, q in zip(READS, (p, p / (p + 2 * (1 - p)), p / (p + 3 * (1 - p)), torch.where(gaps, zero, p),
                                   torch.where(near, zero, p), torch.where(t < 0.5, zero, p),
                                   torch.where(small, p.clamp(min=0.5), p),
                                   torch.where(small_off, p.clamp(min=0.5), p), LF)):
            ospa[name][h].append(M.ospa(q, t))
print(f"{sys.argv[1]}, {len(idx)} {SPLIT} windows; per map: true objects, and what the prediction made of them")
print("predictor    h | true  lost  merged  found | predicted  spurious")
for name, by_h in acc.items():
    for h, c in by_h.items():
        c = c / len(idx)
        print(f"{name:11s} {h:2d} | {c[0]:4.1f}  {c[1]:4.1f}  {c[2]:6.1f}  {c[3]:5.1f} | {c[4]:9.1f}  {c[5]:8.1f}")
print("OSPA (mean over the windows) | " + " | ".join(f"h{h}" for h in HS))
for name, by_h in ospa.items():
    print(f"{name:27s} | " + " | ".join(f"{np.concatenate(v).mean():.2f}" for v in by_h.values()))
print("gap cells next to a cell that m does not explain (off-map gaps, session 28): " +
      ", ".join(f"h{h} {c[1] / max(c[0], 1):.0%} of {c[0] / len(idx):.1f} per map" for h, c in share.items()))
