"""Where the predictor node's slow memory growth comes from (docs/performance.md, soak): the node's ROS-free work
per window -- FrameBuffer, Predictor.predict, grid messages, the nav2 costmap -- run N times on a synthetic
10 Hz stream, with resident memory and the Python allocations (tracemalloc) that grew between two snapshots.

    python docs/experiments/memory_probe.py [N] [engine] [warmup]     # e.g. 1500 auto 200
"""
from __future__ import annotations

import math
import sys
import time
import tracemalloc

import numpy as np

from sogmp_ros.tools.soak import rss_mb
import torch


#: the synthetic 720-beam 360-degree scan of the probes (ranges 2-3.5 m)
BASE_RANGES = 2.0 + 1.5 * np.abs(np.sin(np.linspace(0, 6 * math.pi, 720)))


def default_predictor(**overrides):
    """The node's start-up with its default parameters (+ ``overrides``) -> (parameter dict, Prepared, layout)."""
    from sogmp_ros.core.runtime import prepare_predictor
    from sogmp_ros.core.scan import ScanLayout
    from sogmp_ros.nodes.predictor_params import predictor_parameters

    c = {name: default for name, default, *_ in predictor_parameters()}
    c.update(precision="bf16", seed=0, **overrides)
    return c, prepare_predictor(c, print), ScanLayout.from_fields(-math.pi, 2 * math.pi / 720, 720, 0.05, 10.0)


def main(n: int = 1500, engine: str = "auto", warmup: int = 200) -> None:
    from sogmp_ros.core.occgrid import to_grid_message
    from sogmp_ros.core.pipeline import seeded_generator
    from sogmp_ros.core.stream import FrameBuffer
    from sogmp_ros.planner.nav2 import prediction_costmap

    torch.set_num_threads(1)
    c, run, layout = default_predictor(engine=engine)
    buf = FrameBuffer(history=c["history"], dt=c["dt"], max_odom_gap=c["max_odom_gap"])
    rng = np.random.default_rng(0)
    base = BASE_RANGES
    t, done, samples = 1000.0, 0, []
    t0 = time.perf_counter()
    while done < n:
        t += 0.1
        pose = [0.3 * (t - 1000.0), 0.0, 0.0]
        buf.add_odom(t - 0.05, pose, [0.3, 0.0, 0.0])
        buf.add_odom(t, pose, [0.3, 0.0, 0.0])
        ranges = (base + 0.02 * rng.standard_normal(720)).astype(np.float32)
        up = buf.add_scan(t, ranges, layout, stamp_ns=int(round(t * 1e9)))
        if not (up.accepted and buf.ready):
            continue
        w = buf.window()
        pred = run.predictor.predict(torch.from_numpy(w.ranges)[None], w.layout, torch.from_numpy(w.poses)[None],
                                     torch.from_numpy(w.velocities)[None], horizon=c["horizon"],
                                     num_samples=c["num_samples"], generator=seeded_generator(0, int(w.stamps_ns[-1])))
        ref = pred.observation.reference[0].double().cpu().numpy()
        gm, gs = to_grid_message(pred.mean[0], ref), to_grid_message(pred.std[0], ref, encoding="std")
        prediction_costmap(gm, gs, run.costmap_cfg, c["costmap_mode"])
        done += 1
        if done == warmup:
            tracemalloc.start(10)
            first = tracemalloc.take_snapshot()
        if done % 100 == 0:
            samples.append((done, rss_mb()))
            print(f"{done:5d} predictions, {time.perf_counter() - t0:6.0f} s, RSS {samples[-1][1]:7.1f} MB", flush=True)
    last = tracemalloc.take_snapshot()
    traced = tracemalloc.get_traced_memory()[0] / 2**20
    print(f"engine {run.device_note}; RSS {samples[0][1]:.1f} MB at {samples[0][0]} -> {samples[-1][1]:.1f} MB at {n}; "
          f"Python allocations traced since prediction {warmup}: {traced:.2f} MB")
    stats = last.compare_to(first, "traceback")
    for stat in stats[:8]:
        print(f"  {stat.size_diff / 1024:+9.1f} KiB {stat.count_diff:+6d} blocks  {stat.traceback.format()[-1].strip()}")
    print("the allocations whose count grew the most, with their callers:")
    for stat in sorted(stats, key=lambda s: -s.count_diff)[:3]:
        print(f"  {stat.count_diff:+6d} blocks ({stat.size_diff / 1024:+.1f} KiB):")
        print("    " + "\n    ".join(line for line in stat.traceback.format() if line.strip().startswith("File")))


if __name__ == "__main__":
    a = sys.argv[1:]
    main(int(a[0]) if a else 1500, a[1] if len(a) > 1 else "auto", int(a[2]) if len(a) > 2 else 200)
