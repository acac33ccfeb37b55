"""FLOPs of one DeepTracking training step (issue 14, session 19): torch's FlopCounterMode over the forward
of the ten observed frames of one window and the next-grid decoder, times the batch and the backward pass
(counted as twice the forward, the usual estimate).

    python docs/experiments/deeptracking_flops.py [BATCH]
"""
import sys

import torch
from torch.utils.flop_counter import FlopCounterMode

from sogmp_ros.core.models.deeptracking import DeepTrackingBaseline

batch = int(sys.argv[1]) if len(sys.argv) > 1 else 16
model = DeepTrackingBaseline().eval()
x = torch.zeros(1, 10, 64, 64)
with torch.no_grad(), FlopCounterMode(display=False) as fc:
    state = model.init_state(1)
    for t in range(x.shape[1]):
        state = model.observe(x[:, t], state)
    model.next_logits(state)
fwd = fc.get_total_flops()
print(f"forward, one window of 10 frames: {fwd / 1e9:.1f} GFLOP ({fwd / 10 / 1e9:.2f} per frame); "
      f"one step of {batch} windows with the backward pass: {3 * batch * fwd / 1e12:.2f} TFLOP")
