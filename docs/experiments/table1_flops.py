"""FLOPs of the jobs `sogmp bench` times, split by module (session 37): why the distilled student is no faster than
SOGMP++ at Table 1's job (one sample, horizon 1) and much faster at the node's (8 samples, horizon 6).

torch's FlopCounterMode (convolutions and matrix products; element-wise ops are not counted) over the same
Predictor calls as `sogmp bench --what models` (rollout / rollout_stats of one observation built beforehand) and
`--what prediction`'s node job, on the bench's seeded random networks at their default configs, torch fp32.

    python docs/experiments/table1_flops.py [MODEL_TYPE ...]     (default: sogmp++ sogmp_student)
"""
import sys

import torch
from torch.utils.flop_counter import FlopCounterMode

from sogmp_ros.cli.bench import build_bench_model, synthetic_window
from sogmp_ros.core.pipeline import Predictor
from sogmp_ros.core.scan import HOKUYO_UTM30LX

types = sys.argv[1:] or ["sogmp++", "sogmp_student"]
r, p, v = synthetic_window(1)
print("| model | job | GFLOP | of which the ConvLSTM cell | the rest |")
print("|---|---|---:|---:|---:|")
for mtype in types:
    model = build_bench_model(mtype).eval()
    sampling = not getattr(model, "deterministic_stats", False)
    pred = Predictor(model, precision="fp32", device="cpu", engine="torch")
    for job, (h, s) in (("Table 1: h1, 1 sample", (1, 1)), ("node: h6, 8 samples", (6, 8))):
        obs = pred.observe(r, HOKUYO_UTM30LX, p, v, horizon=h)
        with torch.no_grad(), FlopCounterMode(display=False) as fc:
            if sampling:
                pred.rollout(obs, h, s, eps=pred.draw_noise(1, h, s, torch.Generator().manual_seed(0)))
            else:
                pred.rollout_stats(obs, h, s)
        counts = fc.get_flop_counts()
        total = fc.get_total_flops()
        cell = sum(sum(c.values()) for name, c in counts.items() if name == "ConvLSTMCell")
        print(f"| {mtype} | {job} | {total / 1e9:.2f} | {cell / 1e9:.2f} ({100 * cell / total:.0f} %) | "
              f"{(total - cell) / 1e9:.2f} |")
