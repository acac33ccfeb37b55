"""How well does the odometry register consecutive scans? (issue 11, session 22)

For consecutive frames k-1, k of a dataset, the points of scan k-1 are moved into scan k's frame with the odometry's
relative pose, and a brute-force search finds the small rigid correction (dx, dy, dtheta) that best lays them on scan
k (mean distance to scan k's points, truncated at 0.1 m, on a 1 cm distance field). The correction is the odometry's
(and the stamps') frame-to-frame registration error, binned by speed and yaw rate. Scans with fewer than 80 valid
points inside 5 m are skipped. It also prints what the model sees of it: the share of the newest grid's occupied
cells that are occupied in the next frame's grid (both through the prediction pipeline, compensated), by the same bins.

    python docs/experiments/odom_registration.py /work/data/mines2 /work/data/sim_urg
    python docs/experiments/odom_registration.py --fit /work/data/mines2      # the skid-rover profile's numbers
    python docs/experiments/odom_registration.py --pose-source scan-match /work/data/mines2 /work/data/sim_urg

``--pose-source scan-match`` first corrects each dataset's poses as the pipeline's ``pose_source: scan-match``
does (``core/scanmatch.py``, frame by frame in each episode) and then measures the same on them (session 23).

``--fit`` registers every consecutive pair and fits the per-frame noise model of ``sim/profiles.py``'s skid-rover
(least squares on the median errors, above the search's own floor measured on the simulator's clean odometry),
the track-width error (the heading correction's slope against the turn), the correlation of the translation
correction with the stamps' irregularity, and the range noise between scans of a standing robot.
"""
import functools
import sys
import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.optimize import nnls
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


POSE_SOURCE = "odometry"


@functools.lru_cache(maxsize=4)
def load(path):
    """The dataset, its poses corrected by scan matching with ``POSE_SOURCE = "scan-match"``."""
    d = load_dataset(path)
    if POSE_SOURCE == "scan-match":
        from sogmp_ros.core.scan import ScanLayout
        from sogmp_ros.core.scanmatch import ScanOdometry
        L, so, P = ScanLayout.from_meta(d.meta), ScanOdometry(), np.array(d.poses, dtype=np.float64)
        for k in range(len(P)):
            if k == 0 or d.episodes[k] != d.episodes[k - 1]:
                so.reset()
            P[k] = so.update(d.scans[k], L, P[k]).pose
        print(f"{path}: poses corrected by scan matching: {dict(so.counts)}")
        d.poses = P.astype(d.poses.dtype)
    return d


def register(path, max_pairs=300, seed=0):
    """One row per registered pair: |v|, |w|, dtheta (deg), dx, dy (m), truncated distance before / after the
    correction, signed v, signed w, stamp gap (s)."""
    d = load(path); m = d.meta
    ang = m["angle_min"] + np.arange(m["num_beams"]) * m["angle_increment"]
    S, P, V, E = d.scans, d.poses, d.velocities, d.episodes
    k = np.where(E[1:] == E[:-1])[0] + 1
    if max_pairs is not None:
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
        out.append((abs(V[t, 0]), abs(V[t, 1]), np.rad2deg(th2[ja]), x2[jx], y2[jy], sc[len(DTH) // 2, len(DXY) // 2, len(DXY) // 2], sc2.min(),
                    V[t, 0], V[t, 1], float(d.stamps[t] - d.stamps[t - 1])))
    return np.array(out)


FLOOR_THETA, FLOOR_X = 0.003, 0.0067   # the search's floor: what it finds on sim_urg's near-perfect odometry


def fit(path):
    r = register(path, max_pairs=None)
    ok = (r[:, 0] < 1.5) & (r[:, 1] < 1.5)                      # the odometry's odd velocity spikes left out
    v, w, q = r[ok, 0], r[ok, 1], r[ok]
    A = np.stack([v * 0.1, w * 0.1], 1); c = np.sqrt(np.pi / 2)  # E|N(0, s)| = s sqrt(2 / pi)
    (k_wv, k_ww), _ = nnls(A, np.maximum(np.deg2rad(np.abs(q[:, 2])) * c - FLOOR_THETA, 0))
    (k_vv, _), _ = nnls(A, np.maximum(np.abs(q[:, 3]) * c - FLOOR_X, 0))
    track = np.polyfit(q[:, 8], np.deg2rad(q[:, 2]), 1)[0] / 0.1   # heading correction per unit of turn
    stamps = np.corrcoef(q[:, 3], q[:, 7] * (q[:, 9] - 0.1))[0, 1]
    print(f"{path}: {len(q)} pairs; per-frame noise: w {k_wv:.2f} |v| + {k_ww:.2f} |w|, v {k_vv:.2f} |v|; "
          f"heading correction {100 * track:.0f} % of the turn; corr(dx, v (stamp gap - 0.1 s)) {stamps:.2f}")
    d = load_dataset(path); S, V, P = d.scans, d.velocities, d.poses
    still = (np.abs(V[:, 0]) < 0.005) & (np.abs(V[:, 1]) < 0.005)
    k = np.where(still[1:] & still[:-1] & (d.episodes[1:] == d.episodes[:-1]) & (np.abs(P[1:] - P[:-1]).max(1) < 1e-4))[0]
    a, b = S[k], S[k + 1]
    good = np.isfinite(a) & np.isfinite(b) & (a > 0.05) & (b > 0.05) & (a < 5.5) & (b < 5.5)
    diff, rng = b[good] - a[good], a[good]
    for lo, hi in ((0, 1), (1, 2), (2, 3), (3, 4), (4, 5.5)):
        s = (rng >= lo) & (rng < hi)
        if s.sum() >= 50:   # robust std of one range: MAD of the difference of two / sqrt(2)
            dd = diff[s]
            print(f"  standing still ({len(k)} pairs), ranges [{lo}, {hi}) m: noise "
                  f"{np.median(np.abs(dd - np.median(dd))) * 1.4826 / np.sqrt(2) * 1000:.1f} mm (robust std), "
                  f"{np.mean(np.abs(dd) > 0.1):.3f} of the beams jump by more than 0.1 m")


def persistence(path, max_windows=600):
    """Per window: P(cell occupied at t+1 | occupied in the newest grid), with |v| and |w| -> [K, 3]."""
    import torch
    from sogmp_ros.core.models.sogmp import SOGMP
    from sogmp_ros.core.pipeline import Predictor
    from sogmp_ros.core.scan import ScanLayout
    from sogmp_ros.data.dataset import WindowIndex
    d = load(path); L = ScanLayout.from_meta(d.meta); win = WindowIndex(d, split=None, length=11)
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
    if sys.argv[1] == "--fit":
        for path in sys.argv[2:]:
            fit(path)
        sys.exit(0)
    args = sys.argv[1:]
    if args[0] == "--pose-source":
        POSE_SOURCE, args = args[1], args[2:]
    for path in args:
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
