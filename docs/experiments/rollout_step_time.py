"""Seconds per training step of SOGMP++ for K-step rollouts (`sogmp train --rollout-steps K`, session 18):
batch 16 of session 13's office_legs + lobby sets, warm start from models/sogmp_pp.pt, fp32, 4 steps each.

    python docs/experiments/rollout_step_time.py /work/data 1 2 3
"""
import sys
import time

import torch

from sogmp_ros.learn.train import Trainer, TrainConfig

D = sys.argv[1]
for K in [int(k) for k in sys.argv[2:]]:
    cfg = TrainConfig(model_type="sogmp++", data=[f"{D}/office_legs", f"{D}/lobby"], weights=[2, 1], out="/tmp/st.ckpt",
                      batch_size=16, lr=1e-5, init="models/sogmp_pp.pt", skip=True, precision="fp32",
                      rollout_steps=K, val_windows=8)
    tr = Trainer(cfg, progress=False)
    torch.set_num_threads(2)
    perm = tr.permutation(0)
    times = []
    for i in range(4):
        t = time.perf_counter()
        tr.train_step(perm[i * 16:(i + 1) * 16])
        times.append(time.perf_counter() - t)
    print(f"K={K}: s per step {[round(x, 2) for x in times]}")
