"""Four test windows of a dataset at step 1: the last scan, the truth, the SOGMP++ mean, the mean above OSPA's 0.3
threshold and the local map m, each titled with its number of OSPA objects (DBSCAN eps 1.5, min_samples 1).
Shows how a sparse lidar's dotted walls become many one-cell "objects" (issue 11, session 14).

    python docs/experiments/fragments_figure.py DATA_DIR OUT.png [MODEL.pt]
"""
import sys
from pathlib import Path

import matplotlib
import numpy as np
import torch

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sogmp_ros.core.metrics import extract_targets  # noqa: E402
from sogmp_ros.core.models import load_model  # noqa: E402
from sogmp_ros.core.pipeline import Predictor, seeded_generator  # noqa: E402
from sogmp_ros.core.scan import ScanLayout  # noqa: E402
from sogmp_ros.data.dataset import WindowIndex, load_dataset  # noqa: E402

d = load_dataset(sys.argv[1])
win = WindowIndex(d, split="test", length=11)
idx = np.linspace(0, len(win) - 1, 4).round().astype(int)
pred = Predictor(load_model(sys.argv[3] if len(sys.argv) > 3 else "models/sogmp_pp.pt")[0], engine="auto")
L = ScanLayout.from_meta(d.meta)
b = {k: torch.from_numpy(v) for k, v in win.batch(idx).items()}
obs = pred.observe(b["scans"][:, :10], L, b["poses"][:, :10], b["velocities"][:, :10], horizon=1)
truth = pred.targets(b["scans"][:, 10:11], L, b["poses"][:, 10:11], obs.reference)[:, 0].float()
mean = pred.rollout_stats(obs, 1, 8, generator=seeded_generator(0, 0))[0]
fig, ax = plt.subplots(4, 5, figsize=(15, 12))
for i in range(4):
    panels = [(obs.grids[i, -1], "last scan"), (truth[i], "truth, step 1"), (mean[i], "SOGMP++ mean"),
              (mean[i] > 0.3, "mean > 0.3"), (obs.local_map[i], "local map m")]
    for j, (g, title) in enumerate(panels):
        g = np.asarray(g, dtype=float)
        ax[i, j].imshow(g[:, ::-1], origin="lower", vmin=0, vmax=1, cmap="gray_r")   # x forward up, y left left
        ax[i, j].set_xticks([]), ax[i, j].set_yticks([])
        ax[i, j].set_title(f"{title}: {len(extract_targets(g))} objects" if j < 4 else title, fontsize=10)
fig.suptitle(f"{Path(sys.argv[1]).name}: test windows at step 1 (OSPA objects: DBSCAN eps 1.5 cells, min_samples 1)")
plt.tight_layout()
plt.savefig(sys.argv[2], dpi=60)
