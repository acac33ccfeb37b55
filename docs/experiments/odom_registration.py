"""How well does the odometry register consecutive scans? (issue 11, session 22)

For consecutive frames k-1, k of a dataset, the points of scan k-1 are moved into scan k's frame with the odometry's
relative pose, and a brute-force search finds the small rigid correction (dx, dy, dtheta) that best lays them on scan
k (mean distance to scan k's points, truncated at 0.1 m, on a 1 cm distance field). The correction is the odometry's
(and the stamps') frame-to-frame registration error, binned by speed and yaw rate. Scans with fewer than 80 valid
points inside 5 m are skipped. It also prints what the model sees of it: the share of the newest grid's occupied
cells that are occupied in the next frame's grid (both through the prediction pipeline, compensated), by the same bins.

    python docs/experiments/odom_registration.py /work/data/mines2 /work/data/sim_urg
"""
import sys
import numpy as np
from scipy.ndimage import distance_transform_edt
from sogmp_ros.data.dataset import load_dataset

RES, HALF = 0.01, 5.0                      # distance field: 1 cm cells over [-5, 5] m
DTH = np.deg2rad(np.arange(-4.0, 4.01, 0.5)); DXY = np.arange(-0.15, 0.151, 0.025)


def points(ranges, ang, rmax=5.0):
    ok = np.isfinite(ranges) & (ranges > 0.1) & (ranges < rmax)
    return np.stack([ranges[ok] * np.cos(ang[ok]), ranges[ok] * np.sin(ang[ok])], 1)


def field(p):
    n = int(2 * HALF / RES); img = np.ones((n, n), bool)
    ij = np.floor((p + HALF) / RES).astype(int); ij = ij[(ij >= 0).all(1) & (ij < n).all(1)]
    img[ij[:, 0], ij[:, 1]] = False
    return np.minimum(distance_transform_edt(img) * RES, 0.1)


def score(F, q, th, dx, dy):
    """q [M, 2] -> mean truncated distance for every (th, dx, dy) candidate: [len(th), len(dx), len(dy)]."""
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    x = c * q[None, :, 0] - s * q[None, :, 1]; y = s * q[None, :, 0] + c * q[None, :, 1]       # [A, M]
    X = x[:, None, None, :] + dx[None, :, None, None]; Y = y[:, None, None, :] + dy[None, None, :, None]
    n = F.shape[0]
    i = np.clip(np.floor((X + HALF) / RES).astype(int), 0, n - 1); j = np.clip(np.floor((Y + HALF) / RES).astype(int), 0, n - 1)
    return F[i, j].mean(-1)


def register(path, max_pairs=300, seed=0):
    d = load_dataset(path); m = d.meta
    ang = m["angle_min"] + np.arange(m["num_beams"]) * m["angle_increment"]
    S, P, V, E = d.scans, d.poses, d.velocities, d.episodes
    k = np.where(E[1:] == E[:-1])[0] + 1
    k = np.random.default_rng(seed).choice(k, min(max_pairs, len(k)), replace=False)
    out = []
    for t in k:
        a, b = points(S[t - 1], ang), points(S[t], ang)
        if len(a) < 80 or len(b) < 80:
            continue
        # relative pose of frame t-1 in frame t
        x0, y0, th0 = P[t - 1]; x1, y1, th1 = P[t]
        c1, s1 = np.cos(th1), np.sin(th1)
        rx, ry = c1 * (x0 - x1) + s1 * (y0 - y1), -s1 * (x0 - x1) + c1 * (y0 - y1); rt = th0 - th1
        q = np.stack([rx + np.cos(rt) * a[:, 0] - np.sin(rt) * a[:, 1], ry + np.sin(rt) * a[:, 0] + np.cos(rt) * a[:, 1]], 1)
        q = q[np.random.default_rng(int(t)).choice(len(q), min(200, len(q)), replace=False)]
        F = field(b)
        sc = score(F, q, DTH, DXY, DXY); ia, ix, iy = np.unravel_index(sc.argmin(), sc.shape)
        th2, x2, y2 = DTH[ia] + np.deg2rad(np.arange(-0.5, 0.51, 0.1)), DXY[ix] + np.arange(-0.025, 0.026, 0.005), DXY[iy] + np.arange(-0.025, 0.026, 0.005)
        sc2 = score(F, q, th2, x2, y2); ja, jx, jy = np.unravel_index(sc2.argmin(), sc2.shape)
        out.append((abs(V[t, 0]), abs(V[t, 1]), np.rad2deg(th2[ja]), x2[jx], y2[jy], sc[len(DTH) // 2, len(DXY) // 2, len(DXY) // 2], sc2.min()))
    return np.array(out)


def persistence(path, max_windows=600):
    """Per window: P(cell occupied at t+1 | occupied in the newest grid), with |v| and |w| -> [K, 3]."""
    import torch
    from sogmp_ros.core.models.sogmp import SOGMP
    from sogmp_ros.core.pipeline import Predictor
    from sogmp_ros.core.scan import ScanLayout
    from sogmp_ros.data.dataset import WindowIndex
    d = load_dataset(path); L = ScanLayout.from_meta(d.meta); win = WindowIndex(d, split=None, length=11)
    pred = Predictor(SOGMP())                       # inputs only: the network is not run
    idx = np.linspace(0, len(win) - 1, min(len(win), max_windows)).round().astype(int)
    out = []
    for s in range(0, len(idx), 50):
        b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 50]).items()}
        obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=1)
        nxt = pred.targets(b["scans"][:, 10:11], L, b["poses"][:, 10:11], obs.reference)[:, 0] > 0.5
        last = obs.grids[:, -1] > 0.5
        kept = ((last & nxt).sum((1, 2)) / last.sum((1, 2)).clamp_min(1)).numpy()
        out.append(np.column_stack([kept, b["velocities"][:, 9].abs().numpy()]))
    return np.concatenate(out)


if __name__ == "__main__":
    for path in sys.argv[1:]:
        q = persistence(path)
        print(f"{path}: occupied cells still occupied one frame later: {q[:, 0].mean():.2f} of {len(q)} windows; by |w| "
              + ", ".join(f"[{lo}, {hi}) {q[(q[:, 2] >= lo) & (q[:, 2] < hi), 0].mean():.2f}"
                          for lo, hi in ((0, 0.05), (0.05, 0.2), (0.2, 0.5), (0.5, 9))))
        r = register(path)
        print(f"{path}: {len(r)} pairs; median truncated distance {np.median(r[:, 5]) * 100:.1f} cm by odometry, "
              f"{np.median(r[:, 6]) * 100:.1f} cm after the correction")
        for nm, c, edges in (("|v| m/s", 0, (0, 0.05, 0.3, 0.6, 1.0, 9)), ("|w| rad/s", 1, (0, 0.05, 0.2, 0.5, 9))):
            for lo, hi in zip(edges[:-1], edges[1:]):
                s = (r[:, c] >= lo) & (r[:, c] < hi)
                if s.sum() < 5:
                    continue
                q = r[s]
                print(f"  {nm} [{lo}, {hi}) n={s.sum():3d}  |dtheta| median {np.median(np.abs(q[:, 2])):.2f} deg (rms {np.sqrt((q[:, 2] ** 2).mean()):.2f})"
                      f"  |dx| {np.median(np.abs(q[:, 3])) * 100:.1f} cm  |dy| {np.median(np.abs(q[:, 4])) * 100:.1f} cm")
