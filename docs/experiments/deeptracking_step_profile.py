"""Where a DeepTracking training step spends its time on the CPU (issue 14, session 24): one step of B windows x
10 frames, one thread, bf16 autocast, profiled by operator; then the same step with each gate convolution split into
an input part and a state part (W * [x, h] = Wx * x + Wh * h: no concatenation), timed against the module as written.

    python docs/experiments/deeptracking_step_profile.py [B]        (default 4; the profile uses B = 2)
"""
import sys
import time

import torch
import torch.nn.functional as F
from torch.profiler import ProfilerActivity, profile

from sogmp_ros.core.models.deeptracking import ConvGRUCell, DeepTrackingBaseline

torch.set_num_threads(1)
torch.manual_seed(0)
model = DeepTrackingBaseline()


def split_forward(self, x, h):
    """ConvGRUCell.forward without torch.cat: the same weights, sliced by input channel."""
    cx, p = x.shape[1], self.gates.padding
    wg, wc = self.gates.weight, self.cand.weight
    xg = F.conv2d(x, torch.cat([wg[:, :cx], wc[:, :cx]], 0), torch.cat([self.gates.bias, self.cand.bias]), padding=p)
    z, r = torch.sigmoid((xg[:, :2 * self.hidden] + F.conv2d(h, wg[:, cx:], padding=p)).float()).chunk(2, 1)
    cand = torch.tanh((xg[:, 2 * self.hidden:] + F.conv2d(r * h, wc[:, cx:], padding=p)).float())
    return torch.lerp(h, cand, z)


def step(b):
    x = (torch.rand(b, 10, 64, 64, generator=torch.Generator().manual_seed(1)) > 0.9).float()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        state, loss = model.init_state(b), 0.0
        for t in range(9):
            state = model.observe(x[:, t], state)
            loss = loss + F.binary_cross_entropy_with_logits(model.next_logits(state).float(), x[:, t + 1])
    loss.backward()


step(2)
with profile(activities=[ProfilerActivity.CPU]) as prof:
    step(2)
print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=10))
b = int(sys.argv[1]) if len(sys.argv) > 1 else 4
for name, fwd in (("as written", ConvGRUCell.forward), ("split convolutions", split_forward)):
    ConvGRUCell.forward = fwd
    step(b)
    t0 = time.perf_counter()
    step(b)
    step(b)
    print(f"{name}: {(time.perf_counter() - t0) / 2:.2f} s per step of {b} windows")
