"""How much of the SSIM term would `sogmp train --ssim-spare-objects` leave out? (issue 11, session 42)

For evenly spaced windows of each dataset, the t+1 target of training (``make_batch``'s pipeline: inputs compensated
into the frame of t+1, m and the seen-free cells of the inputs' log-odds map): the cells the object term weighs with
``--object-near off-map-free`` (``learn.train.object_cells``), and the share of the SSIM term's 54 x 54 window
positions that hold one of them (``learn.train.spared_windows``), i.e. the share of each map's SSIM term the option
drops. Also the SSIM of the last frame against the target on all positions and on the kept ones only.

    python docs/experiments/ssim_spare_share.py MODEL N DATA[:SPLIT] ...
    python docs/experiments/ssim_spare_share.py models/sogmp_pp.pt 256 /work/data/mines2 /work/data/lobby:train /work/data/office_legs:train
"""
import sys

import numpy as np
import torch

from sogmp_ros.core.metrics import ssim_map
from sogmp_ros.core.models import load_model
from sogmp_ros.core.pipeline import Predictor, trivial_grid
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.data.dataset import load_dataset
from sogmp_ros.learn.evaluate import select_windows
from sogmp_ros.learn.train import object_cells, spared_windows

torch.set_num_threads(1)
model, _ = load_model(sys.argv[1])
n = int(sys.argv[2])
pred = Predictor(model)
print("| dataset | windows | object-term cells per map | maps with any | SSIM positions spared | last frame SSIM, all "
      "positions | kept positions |")
print("|---|---:|---:|---:|---:|---:|---:|")
for arg in sys.argv[3:]:
    path, _, split = arg.partition(":")
    d = load_dataset(path)
    L = ScanLayout.from_meta(d.meta)
    win, idx = select_windows(d, split or "all", 11, n, name=path)
    cells, spared, s_all, s_kept = [], [], [], []
    with torch.no_grad():
        for s in range(0, len(idx), 32):
            b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + 32]).items()}
            obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=1,
                               with_free=True)
            tg = pred.targets(b["scans"][:, 10:11], L, b["poses"][:, 10:11], obs.reference)[:, 0].float()
            c = object_cells(tg, obs.local_map, obs.seen_free)
            sp = spared_windows(c)
            sm = ssim_map(trivial_grid("last-frame", obs.grids[:, -1], None).float(), tg)
            keep = (~sp).float()
            cells.append(c.sum((-2, -1)).float()); spared.append(sp.float().mean((-2, -1)))
            s_all.append(sm.mean((-2, -1))); s_kept.append((sm * keep).sum((-2, -1)) / keep.sum((-2, -1)).clamp_min(1))
    cells, spared, s_all, s_kept = (torch.cat(x).numpy() for x in (cells, spared, s_all, s_kept))
    print(f"| {path}{':' + split if split else ''} | {len(cells)} | {cells.mean():.2f} | {(cells > 0).mean():.0%} | "
          f"{spared.mean():.1%} | {s_all.mean():.3f} | {s_kept.mean():.3f} |", flush=True)
