"""How strong an SSIM term is against the ELBO: |grad ELBO| / |grad (1 - SSIM)| on one batch of 16 windows
(issue 11, session 6; chose --ssim-weight 40, about half the ELBO gradient's norm).

    sogmp extract data/real/mines_exp2.bag --out /work/data/mines2
    python docs/experiments/ssim_grad_ratio.py
"""
import torch, numpy as np
from sogmp_ros.learn.train import Trainer, TrainConfig, make_batch
from sogmp_ros.core.metrics import ssim
from sogmp_ros.core.models import loss_fn
torch.set_num_threads(1)
cfg = TrainConfig(model_type="sogmp++", data=["/work/data/mines2"], out="/tmp/x.ckpt", init="models/sogmp_pp_mines.pt", skip=True, batch_size=16, precision="fp32", device="cpu", val_every=0, ckpt_every=0)
tr = Trainer(cfg, progress=False)
idx = np.random.default_rng(0).choice(len(tr.train), 16, replace=False)
grids, m, target = make_batch(tr.pred, tr.train, idx)
logits, mu, logvar = tr.net(grids, m, return_logits=True)
loss, bce, kl = loss_fn(logits, target, mu, logvar, 0.01, from_logits=True)
d = (1 - ssim(torch.sigmoid(logits), target)).mean()
ps = [p for p in tr.model.parameters()]
g1 = torch.autograd.grad(loss, ps, retain_graph=True); g2 = torch.autograd.grad(d, ps)
n = lambda g: torch.sqrt(sum((x**2).sum() for x in g)).item()
print("bce", bce.item(), "dssim", d.item(), "|g_elbo|", n(g1), "|g_dssim|", n(g2), "ratio", n(g1)/n(g2))
