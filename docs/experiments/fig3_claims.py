"""The paper's Fig. 3 claims (section 3.2) checked on one `sogmp eval` directory with paired per-window tests.

For each claim "A better than B on metric m at horizon h": the per-window difference (B - A for WMSE / OSPA,
A - B for SSIM) over the same windows, its mean and 95 % Student-t CI; "yes" where the CI is above 0, "no" where it
is below 0, "~" where it contains 0. Models are matched by the start of their eval name (sogmp:, sogmp++:, ...).

    python docs/experiments/fig3_claims.py EVAL_DIR
    python docs/experiments/fig3_claims.py EVAL_DIR --pair A B [--pair A B ...]   (any two predictors, by exact name)
"""
import sys

import numpy as np

from sogmp_ros.core.metrics import mean_ci95
from sogmp_ros.learn.evaluate import load_per_window

res = load_per_window(sys.argv[1])
vals = res["_per_window"]["values"]
pairs = [sys.argv[i + 1:i + 3] for i, a in enumerate(sys.argv) if a == "--pair"]
if any(len(p) != 2 or not set(p) <= set(vals) for p in pairs):
    sys.exit(f"--pair takes two predictors of {', '.join(vals)}")


def find(prefix):
    return next((n for n in vals if n.startswith(prefix)), None)


def verdicts(a, b, metric):
    x, y = vals[a][metric], vals[b][metric]
    d = (x - y) if metric == "ssim" else (y - x)           # > 0: a better than b
    m, c = mean_ci95(d, axis=0)
    return ["yes" if lo > 0 else "no" if hi < 0 else "~" for lo, hi in zip(m - c, m + c)], m


S, PP, NE, CL = find("sogmp:"), find("sogmp++:"), find("sogmp_nemc:"), find("convlstm:")
PD, DT = find("phydnet:"), find("deeptracking:")
LF = "last-frame" if "last-frame" in vals else None
H = res["horizons"]
print(f"{res['windows']} windows, {res['samples']} samples; per horizon 1..{H}: yes = better (95 % CI of the paired "
      f"difference above 0), no = worse, ~ = not distinguishable")
claims = [("SOGMP better than SOGMP_NEMC", S, NE, ("wmse", "ssim", "ospa")),
          ("SOGMP++ better than SOGMP_NEMC", PP, NE, ("wmse", "ssim", "ospa")),
          ("SOGMP better than ConvLSTM", S, CL, ("wmse", "ssim", "ospa")),
          ("SOGMP++ better than ConvLSTM", PP, CL, ("wmse", "ssim", "ospa")),
          ("SOGMP better than PhyDNet", S, PD, ("wmse", "ssim", "ospa")),
          ("SOGMP++ better than PhyDNet", PP, PD, ("wmse", "ssim", "ospa")),
          ("SOGMP better than DeepTracking", S, DT, ("wmse", "ssim", "ospa")),
          ("SOGMP++ better than DeepTracking", PP, DT, ("wmse", "ssim", "ospa")),
          ("SOGMP++ better than SOGMP", PP, S, ("wmse", "ssim", "ospa")),
          # not the paper's claims: the do-nothing bar of issue 11
          ("SOGMP better than last frame", S, LF, ("wmse", "ssim", "ospa")),
          ("SOGMP++ better than last frame", PP, LF, ("wmse", "ssim", "ospa")),
          ("DeepTracking better than last frame", DT, LF, ("wmse", "ssim", "ospa"))]
if pairs:
    claims = [(f"{a} better than {b}", a, b, ("wmse", "ssim", "ospa")) for a, b in pairs]
for text, a, b, metrics in claims:
    if a is None or b is None:
        print(f"{text}: not in this evaluation")
        continue
    for m in metrics:
        v, d = verdicts(a, b, m)
        print(f"{text:36s} {m.upper():5s} " + " ".join(f"h{h + 1}:{x}" for h, x in enumerate(v))
              + "   mean diff " + " ".join(f"{x:+.3f}" for x in d))
