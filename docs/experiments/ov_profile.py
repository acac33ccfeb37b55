"""Session-8 check (docs/performance.md): where OpenVINO spends the time of the fused rollout graph (tau 10,
6 steps, 8 samples, batch 1, bf16): its per-layer performance counters summed by (layer type, kernel).

Run: python docs/experiments/ov_profile.py [MODEL.pt]   (default models/sogmp_pp.pt)

Before the graphs were traced with one conv per ConvLSTM gate (``ConvLSTMCell.split_gates``), the gate split ran
as ``VariadicSplit`` with the reference bf16 kernel, 18 % of the time; with the export form it is gone. Set
``SPLIT_GATES=0`` to trace the one-conv cell again and see the old profile. The counters slow the run; set
``PERF_COUNT=0`` to time the graph without them (15 calls, median; no profile then), as docs/performance.md's
145 -> 100 ms (``SPLIT_GATES=0 PERF_COUNT=0`` vs ``PERF_COUNT=0``, idle machine).
"""
import collections
import contextlib
import os
import sys
import time

import numpy as np
import openvino as ov
import torch

from sogmp_ros.core import engines
from sogmp_ros.core.models import load_model

torch.set_num_threads(2)
model, _ = load_model(sys.argv[1] if len(sys.argv) > 1 else "models/sogmp_pp.pt")
if os.environ.get("SPLIT_GATES", "1") == "0":
    engines._export_form = lambda m: contextlib.nullcontext()       # the one-conv cell, as traced before
data = engines._export_rollout(model, 10, 6, 8)
spec = engines.rollout_spec(model.cfg, 10, 6, 8)
shapes = {k: [1 if d == "batch" else d for d in s] for k, s in spec["inputs"].items()}
core = ov.Core()
graph = core.read_model(data)
graph.reshape(shapes)
counters = os.environ.get("PERF_COUNT", "1") != "0"
compiled = core.compile_model(graph, "CPU", {"INFERENCE_PRECISION_HINT": "bf16", "PERFORMANCE_HINT": "LATENCY",
                                             **({"PERF_COUNT": "YES"} if counters else {})})
req = compiled.create_infer_request()
rng = np.random.default_rng(0)
inputs = {k: rng.standard_normal(s).astype(np.float32) if k == "eps" else (rng.random(s) > 0.9).astype(np.float32)
          for k, s in shapes.items()}
for _ in range(3):
    req.infer(inputs)
times = []
for _ in range(10 if counters else 15):
    t0 = time.perf_counter()
    req.infer(inputs)
    times.append(time.perf_counter() - t0)
print(f"median {1000 * np.median(times):.1f} ms (counters {'on' if counters else 'off'})")
if not counters:
    sys.exit(0)
total, count = collections.defaultdict(float), collections.Counter()
for p in req.get_profiling_info():
    total[p.node_type, p.exec_type] += p.real_time.total_seconds() * 1000
    count[p.node_type, p.exec_type] += 1
s = sum(total.values())
for k, v in sorted(total.items(), key=lambda kv: -kv[1])[:12]:
    print(f"{v:8.2f} ms {100 * v / s:5.1f} %  x{count[k]:<4d} {k[0]} ({k[1]})")
