"""How much the skip head's context branch (`sogmp train --skip-context R`, session 41) adds to a trained model's
logits, and, against the model it was warm-started from, how much of the change in its maps comes from the branch
and how much from the rest of the network. Step 1 of evenly spaced windows, z = mu.

    python docs/experiments/context_branch_size.py /work/ckpt/s42g/sogmp_pp.pt /work/data/lobby 8 /work/ckpt/s39g/sogmp_pp.pt
    python docs/experiments/context_branch_size.py /work/ckpt/s43g/sogmp_pp.pt /work/data/lobby 8 /work/ckpt/s39g/sogmp_pp.pt

Arguments: MODEL DATA WINDOWS [INIT]. fp32.
"""
import sys

import torch

from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import load_dataset
from sogmp_ros.learn.evaluate import select_windows

path, data, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
init = sys.argv[4] if len(sys.argv) > 4 else None
model = load_model(path)[0].float().eval()
if model.skip is None or model.skip.context is None:
    sys.exit(f"{path}: no context branch (ModelConfig.skip_context is 0)")
d = load_dataset(data)
L = ScanLayout.from_meta(d.meta)
win, idx = select_windows(d, "test", 11, n, name=data)
b = {k: torch.from_numpy(v) for k, v in win.batch(idx).items()}
obs = Predictor(model).observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=1,
                               with_map=True)


def step1(m, branch=True):
    """(decoder logits, first-branch logits, context-branch logits, p) at step 1 with z = mu."""
    h, _ = m.convlstm(obs.grids)
    f = m._features(h, obs.local_map)
    mu, _ = m.encode(h, obs.local_map)
    dec, net = m.decoder(mu)[:, 0], m.skip.net(f)[:, 0]
    ctx = m.skip.context(f)[:, 0] if m.skip.context is not None and branch else torch.zeros_like(net)
    return dec, net, ctx, torch.sigmoid(dec + net + ctx)


with torch.no_grad():
    dec, net, ctx, p = step1(model)
    print(f"# {path}: {len(idx)} {data} test windows, step 1, z = mu")
    print(f"context branch: last layer weight norm {float(model.skip.context[-1].weight.norm()):.4f}; logits std "
          f"{float(ctx.std()):.4f}, max |logit| {float(ctx.abs().max()):.4f} (decoder std {float(dec.std()):.3f}, "
          f"first branch std {float(net.std()):.3f})")
    if init:
        ref = load_model(init)[0].float().eval()
        p_ref = step1(ref)[3]
        near = (p > 0.1) | (p_ref > 0.1)
        p_rest = step1(model, branch=False)[3]
        mine = {**dict(model.named_parameters()), **dict(model.named_buffers())}
        bn = [(mine[k] - v).abs().max() for k, v in ref.named_buffers() if k.endswith("running_mean")]
        w = [(mine[k] - v).abs().max() for k, v in ref.named_parameters()]      # the weights both have
        print(f"against {init}: largest weight change {float(max(w)):.2e}, largest BatchNorm running-mean change "
              f"{float(max(bn)):.2e}; mean |p - p_init| on cells with p > 0.1 in either: "
              f"{float((p - p_ref).abs()[near].mean()):.4f}, "
              f"of which without the branch {float((p_rest - p_ref).abs()[near].mean()):.4f}")
