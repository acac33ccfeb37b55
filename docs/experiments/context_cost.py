"""What the skip head's context branch (`sogmp train --skip-context R`, session 41) costs the node: the rollout the
node runs (8 samples, horizon 6, batch 1, torch engine, fp32) of a model with and without the branch, interleaved in
one run, median of the repeats.

    python docs/experiments/context_cost.py models/sogmp_pp.pt 24 30

Arguments: MODEL R REPEATS. The branch's weights are random (its cost does not depend on them).
"""
import sys
import time
from dataclasses import replace

import numpy as np
import torch

from sogmp_ros.core.models import load_model
from sogmp_ros.core.models.sogmp import SOGMP
from sogmp_ros.core.pipeline import Observation, Predictor

path, R, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
base, _ = load_model(path)
wide = SOGMP(replace(base.cfg, skip_context=R))
wide.load_state_dict(base.state_dict(), strict=False)
torch.set_num_threads(2)
g = torch.Generator().manual_seed(0)
obs = Observation(grids=(torch.rand((1, 10, 64, 64), generator=g) > 0.97).float(),
                  local_map=(torch.rand((1, 64, 64), generator=g) > 0.97).float(), reference=torch.zeros(1, 3))
preds = {"without": Predictor(base.eval()), f"with R = {R}": Predictor(wide.eval())}
times = {k: [] for k in preds}
for k, p in preds.items():                                   # warm-up
    p.rollout_stats(obs, 6, 8, generator=torch.Generator().manual_seed(1))
for _ in range(repeats):
    for k, p in preds.items():
        t = time.perf_counter()
        p.rollout_stats(obs, 6, 8, generator=torch.Generator().manual_seed(1))
        times[k].append(time.perf_counter() - t)
print(f"# {path}, 8 samples, horizon 6, batch 1, fp32, torch, 2 threads, median of {repeats}")
for k, v in times.items():
    print(f"{k:14s} {1000 * np.median(v):.1f} ms")
print(f"ratio {np.median(times[f'with R = {R}']) / np.median(times['without']):.3f}")
