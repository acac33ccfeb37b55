"""`sogmp demo`: what `make demo` runs.

1. Replay of the shipped demo bag (``data/demo_jackal.bag``: a simulated outdoor run recorded with
   SCAND's Jackal topic names in ROS 1 format) with the shipped SOGMP++ model, through
   ``sogmp replay --preset scand-jackal``: ``out/demo/predictions/`` (ROS 2 bag), ``preview.gif``,
   ``metrics.json``. On a CPU this predicts on every 5th full buffer (``--every``) to stay short.
2. ``pipeline.png``: one window of a lobby simulation through the pipeline -- the 10 observed scans
   compensated into the frame predicted 0.6 s ahead, the local static map, and the prediction mean
   and standard deviation of 8 samples.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np


def add_arguments(p):
    p.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--horizon", type=int, default=6)
    p.add_argument("--samples", type=int, default=8)
    p.add_argument("--every", type=int, default=5, help="replay: predict on every k-th full buffer")
    p.add_argument("--bag", default=None, help="bag to replay (default: the shipped demo bag)")


def run(args) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    from ..core.models import ModelLoadError, SOGMP, ModelConfig, load_model
    from ..core.pipeline import Predictor, seeded_generator
    from ..core.scan import ScanLayout
    from ..paths import packaged_model
    from ..sim.runner import Simulation, stack_frames

    t0 = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sim = Simulation("lobby", seed=args.seed)
    sim.reset(episode=0, length=60)
    a = stack_frames(list(sim.frames(40)))
    lid = sim.meta()["lidar"]
    layout = ScanLayout.from_fields(lid["angle_min"], lid["angle_increment"], lid["num_beams"],
                                    lid["range_min"], lid["range_max"])
    win = slice(len(a["scans"]) - 10, len(a["scans"]))
    ranges = torch.from_numpy(a["scans"][win])[None]
    poses = torch.from_numpy(a["poses"][win])[None]
    vels = torch.from_numpy(a["velocities"][win])[None]

    try:
        model, card = load_model(packaged_model("sogmp++"), expected_type="sogmp++")
        trained = True
    except ModelLoadError as e:
        print(f"note: {e}; showing the model-free part only", file=sys.stderr)
        model, trained = SOGMP(ModelConfig(model_type="sogmp++")), False
    pred = Predictor(model)
    obs = pred.observe(ranges, layout, poses, vels, args.horizon)
    result = pred.predict(ranges, layout, poses, vels, args.horizon, args.samples,
                          generator=seeded_generator(args.seed, 0)) if trained else None

    def show(ax, g, title, vmax=1.0):
        ax.imshow(np.asarray(g).T, origin="lower", cmap="gray", vmin=0, vmax=vmax, extent=(0, 6.4, -3.2, 3.2))
        ax.set_title(title, fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])

    fig, axes = plt.subplots(2, 7 if trained else 6, figsize=(15 if trained else 13, 4.6))
    axes = axes.ravel()
    for k in range(10):
        show(axes[k], obs.grids[0, k], f"o(t-{9 - k}) in R(t+{args.horizon})")
    show(axes[10], obs.local_map[0], "local map m")
    if trained:
        show(axes[11], result.mean[0], f"mean, {args.samples} samples")
        show(axes[12], result.std[0], "std", vmax=0.5)
        for ax in axes[13:]:
            ax.axis("off")
    else:
        axes[11].axis("off")
    fig.suptitle("SOGMP++ inputs on a simulated lobby (x forward 0..6.4 m, y left -3.2..3.2 m)")
    fig.tight_layout()
    png = out / "pipeline.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)
    print(f"wrote {png}")
    if trained:
        from ..paths import demo_bag
        from ..tools.replay import PRESETS, replay, summary_line
        bag = Path(args.bag) if args.bag else demo_bag()
        if bag is None:
            print("sogmp demo: the demo bag data/demo_jackal.bag is missing", file=sys.stderr)
            return 2
        pre = PRESETS["scand-jackal"]
        res = replay(bag, out, pred, scan_topic=pre["scan_topic"], odom_topic=pre["odom_topic"], samples=args.samples,
                     horizon=args.horizon, seed=args.seed, every=args.every, progress=True)
        print(f"replay of {bag} (--preset scand-jackal, SOGMP++): " + summary_line(res))
        print("wrote " + ", ".join(str(f) for f in res.files))
    occ = float(obs.grids[0].mean()) * 100
    print(f"demo: {occ:.1f}% of observed cells occupied, local map {int(obs.local_map.sum())} static cells"
          + (f", mean prediction max {float(result.mean.max()):.2f}" if trained else "")
          + f" ({time.perf_counter() - t0:.1f} s)")
    return 0
