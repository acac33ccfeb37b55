"""Does drawing the latent closer to its mean sharpen the mean map enough to keep small objects? (issue 11, session 41)

SOGMP draws z = mu + eps * sigma with eps ~ N(0, I). Session 15 read the lobby's lost and merged small objects as a
blur of the mean of such samples (legs that split differently across samples); if so, a latent drawn closer to its
mean would sharpen the mean map (it does not: docs/results.md, session 41). With a temperature t, eps ~ N(0, t^2 I): t = 1 is the paper's sampler, t = 0 a single deterministic map
(z = mu). This scores the same windows and the same noise (scaled) for several t, next to the last frame.

    python docs/experiments/latent_temperature.py /work/data/lobby models/sogmp_pp.pt 48 10 32 test
    sogmp extract data/real/mines_exp1.bag --out /work/data/mines1
    python docs/experiments/latent_temperature.py /work/data/mines1 models/sogmp_pp.pt 48 6 8

Arguments: DATA MODEL WINDOWS HORIZON SAMPLES [SPLIT (default: every window)] [TEMPERATURES, comma-separated].
fp32, noise drawn as `sogmp eval` draws it (chunks of 8 windows, seeded per chunk): at t = 1 the scores equal
`sogmp eval --samples S --max-windows WINDOWS`'s.
"""
import sys

import numpy as np
import torch

from sogmp_ros.core import metrics as M
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, seeded_generator, trivial_grid
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import load_dataset
from sogmp_ros.learn.evaluate import select_windows

data, model_path, n, H, S = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
split = sys.argv[6] if len(sys.argv) > 6 else "all"
temps = [float(t) for t in sys.argv[7].split(",")] if len(sys.argv) > 7 else [0.0, 0.25, 0.5, 0.75, 1.0]
d = load_dataset(data)
model, _ = load_model(model_path)
L = ScanLayout.from_meta(d.meta)
win, idx = select_windows(d, split, 10 + H, n, name=data)
pred = Predictor(model)
P = {t: [] for t in temps}
STD = {t: [] for t in temps}
T, LF = [], []
for s in range(0, len(idx), 8):
    b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 8]).items()}
    obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=H, with_map=True)
    T.append(pred.targets(b["scans"][:, 10:10 + H], L, b["poses"][:, 10:10 + H], obs.reference).float())
    LF.append(trivial_grid("last-frame", obs.grids[:, -1], None)[:, None].expand(-1, H, -1, -1).float())
    eps = pred.draw_noise(obs.grids.shape[0], H, S, seeded_generator(0, s))
    for t in temps:
        smp = pred.rollout(obs, H, S, eps=eps * t, return_steps=True)         # [B, n, S, X, Y]
        P[t].append(smp.mean(2).float())
        STD[t].append(smp.std(2, unbiased=False).float())
    print(f"  {s + 8}/{len(idx)}", file=sys.stderr, flush=True)
T, LF = torch.cat(T), torch.cat(LF)          # [N, H, X, Y]
print(f"# {data}, {model_path}: {len(idx)} windows ({split}), horizon {H}, {S} samples, fp32")

# What z carries at step 1 (the first 8 windows): the encoder's sigma, and how far the decoder's map moves when z
# moves by sigma * eps (the sampler's own spread) or by a unit-variance eps, on the cells where p(z = mu) > 0.1.
b = {k: torch.from_numpy(v) for k, v in win.batch(idx[:8]).items()}
obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=1, with_map=True)
with torch.no_grad():
    h, _ = model.convlstm(obs.grids)
    mu, logvar = model.encode(h, obs.local_map)
    sigma, g = torch.exp(0.5 * logvar), torch.Generator().manual_seed(0)
    decode = lambda z: model.decode(z, h, obs.local_map, obs.grids[:, -1])   # noqa: E731
    p0 = decode(mu)
    near = p0 > 0.1
    moved = {name: float((decode(mu + scale * torch.randn(mu.shape, generator=g)) - p0).abs()[near].mean())
             for name, scale in (("sigma * eps", sigma), ("eps (sd 1)", 1.0))}
print(f"latent at step 1: |mu| mean {float(mu.abs().mean()):.3f}, sigma mean {float(sigma.mean()):.3f} "
      f"(median {float(sigma.median()):.3f}); mean |p - p(z = mu)| on cells with p(z = mu) > 0.1: "
      + ", ".join(f"z = mu + {k}: {v:.4f}" for k, v in moved.items()))


def show(name, p, std=None):
    w, ss = M.wmse(p, T).mean(0), M.ssim(p, T).mean(0)
    o, n_pred, n_true = (np.asarray(a, dtype=np.float64) for a in M.ospa(p, T, return_counts=True))
    line = (f"{name:16s} WMSE " + " ".join(f"{x:.4f}" for x in w) + " | SSIM " + " ".join(f"{x:.3f}" for x in ss)
            + " | OSPA " + " ".join(f"{x:.2f}" for x in o.mean(0))
            + " | objects " + " ".join(f"{x:.1f}" for x in n_pred.mean(0)) + f" (true {n_true.mean():.1f})")
    if std is not None:
        line += f" | mean std {float(std.mean()):.4f}"
    print(line, flush=True)
    return o


o_last = show("last-frame", LF)
for t in temps:
    o = show(f"t={t}", torch.cat(P[t]), torch.cat(STD[t]))
    dm, ci = M.mean_ci95(o - o_last)
    print(f"{'':16s} OSPA - last frame, paired 95 % CI: " + " ".join(f"{a:+.2f}±{c:.2f}" for a, c in zip(dm, ci)),
          flush=True)
