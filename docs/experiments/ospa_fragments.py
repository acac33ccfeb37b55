"""Where OSPA's loss to the last frame comes from: cardinality or localisation, and wall fragments (issue 11, session 14).

OSPA (paper appendix B.1.2) binarises at 0.3 and clusters with DBSCAN (eps 1.5 cells, min_samples 1): two occupied
cells one empty cell apart are two objects. A wall seen at a grazing angle by a sparse lidar comes back as a dotted
line, i.e. as many one-cell "objects". This script scores the same windows, rollouts and frames as `sogmp eval`
(``learn.evaluate._score_pairs``, shared frames) and prints per horizon, for each contender:

  * OSPA with the paper's settings, split into its two terms: the localisation term (sum of the matched, cut-off
    distances / max(m, n)) and the cardinality term (c |m - n| / max(m, n));
  * objects per map, predicted and true;
  * OSPA again with eps = 2.5, i.e. clusters bridged over one empty cell (a diagnostic only: every target in
    docs/results.md uses the paper's eps = 1.5).

    python docs/experiments/ospa_fragments.py DATA_DIR MODEL.pt [WINDOWS] [HORIZONS] [SAMPLES]
"""
import sys

import numpy as np
import torch

from sogmp_ros.core import metrics as M
from sogmp_ros.core.pipeline import resolve_precision
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import load_dataset
from sogmp_ros.learn.evaluate import OBSERVED, _score_pairs, resolve, select_windows

C = 10.0


def parts(X, Y):
    """OSPA (p = 1, c = 10) between point sets -> (total, localisation term, cardinality term). With p = 1 the
    total (core.metrics.ospa_sets) is the sum of the two terms, and the cardinality term is c |m - n| / max(m, n)."""
    m, n = len(X), len(Y)
    total = M.ospa_sets(X, Y, c=C)
    card = C * abs(m - n) / max(m, n) if max(m, n) else 0.0
    return total, total - card, card


data_dir, model = sys.argv[1], sys.argv[2]
W = int(sys.argv[3]) if len(sys.argv) > 3 else 48
H = int(sys.argv[4]) if len(sys.argv) > 4 else 10
S = int(sys.argv[5]) if len(sys.argv) > 5 else 16
d = load_dataset(data_dir)
win, idx = select_windows(d, "test", OBSERVED + H, W, data_dir)
layout = ScanLayout.from_meta(d.meta)
PREC = resolve_precision("auto", "cpu")  # bf16 only where the CPU runs it natively (AMX / AVX-512 BF16)
contenders = [resolve(model, precision=PREC, engine="auto"), resolve("last-frame")]
rows = {c.name: np.zeros((H, 7)) for c in contenders}  # per h: ospa, loc, card, n_pred, n_true, ospa + n_true at eps 2.5
n = 0
for s in range(0, len(idx), 8):
    b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
    for c in contenders:
        for h, mean, truth in _score_pairs(c, b, layout, H, S, 0, s, "shared", [None] * H):
            for i in range(mean.shape[0]):
                X, Y = M.extract_targets(mean[i]), M.extract_targets(truth[i])
                X2, Y2 = M.extract_targets(mean[i], eps=2.5), M.extract_targets(truth[i], eps=2.5)
                rows[c.name][h - 1] += (*parts(X, Y), len(X), len(Y), parts(X2, Y2)[0], len(Y2))
    n += len(idx[s:s + 8])
print(f"{n} windows of {data_dir} (test split), {S} samples, shared frames, {PREC}")
print("| contender | h | OSPA | localisation term | cardinality term | objects predicted | objects true"
      " | OSPA, eps 2.5 | objects true, eps 2.5 |")
print("|---|---|---|---|---|---|---|---|---|")
for name, r in rows.items():
    r = r / n
    for h in range(H):
        print(f"| {name} | {h + 1} | {r[h, 0]:.2f} | {r[h, 1]:.2f} | {r[h, 2]:.2f} | {r[h, 3]:.1f} | {r[h, 4]:.1f}"
              f" | {r[h, 5]:.2f} | {r[h, 6]:.1f} |")
