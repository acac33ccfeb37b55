"""What `publish_steps` costs the node's worker, ROS-free: the default prediction (SOGMP++, OpenVINO bf16, 8 samples, h6)
with and without `return_steps`, plus the grid conversions it adds (12 more grids), 40 paired runs.

    python docs/experiments/publish_steps_cost.py
"""
import time

import numpy as np
import torch

from memory_probe import BASE_RANGES, default_predictor
from sogmp_ros.core.occgrid import to_grid_message
from sogmp_ros.core.pipeline import seeded_generator

torch.set_num_threads(2)
c, run, layout = default_predictor()
r = torch.from_numpy(BASE_RANGES.astype(np.float32))[None, None].repeat(1, 10, 1)
p = torch.zeros(1, 10, 3)
p[0, :, 0] = torch.arange(10) * 0.03
v = torch.tensor([[[0.3, 0.0]] * 10])


def once(steps):
    t0 = time.perf_counter()
    pred = run.predictor.predict(r, layout, p, v, horizon=6, num_samples=8, generator=seeded_generator(0, 1), return_steps=steps)
    ref = pred.observation.reference[0].double().numpy()
    to_grid_message(pred.mean[0], ref); to_grid_message(pred.std[0], ref, encoding="std")
    if steps:
        for k in range(6):
            to_grid_message(pred.mean_steps[0, k], ref); to_grid_message(pred.std_steps[0, k], ref, encoding="std")
    return time.perf_counter() - t0
for s in (False, True): once(s)
res = {False: [], True: []}
for i in range(40):
    for s in (False, True): res[s].append(once(s))
for s in (False, True):
    print(f"return_steps={s}: median {1e3*np.median(res[s]):.1f} ms, p90 {1e3*np.percentile(res[s], 90):.1f} ms ({run.device_note})")
