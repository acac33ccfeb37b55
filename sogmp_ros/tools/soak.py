"""Soak run of the live ``predictor`` node (``sogmp bench --what soak``): hours-long behaviour in minutes.

An in-process predictor node (its own namespace) is fed a bag in a loop over DDS by ``sogmp play``'s
publisher for ``minutes``: at the bag's rate (10 Hz for the demo bag) or, with ``scan_repeat`` 4, as a
40 Hz lidar (every scan sent 4 times, 25 ms apart; the node keeps one per 100 ms). Each loop makes the
stamps jump back, which the node must survive (it restarts its window). Every second the node's own
latency records are collected (window complete -> grids published, and compute time), every
``sample_every`` seconds the process's resident memory. Reported: latency / compute percentiles over
the whole run, windows, published grids, dropped windows, warning counts by code, exceptions
(``*_error`` codes: a message or a prediction that raised), resident memory at start (after the first
prediction) and end, and its largest value.
"""
from __future__ import annotations

import threading
import time

import numpy as np

NAMESPACE = "/sogmp_soak"


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def _percentiles(x) -> dict:
    if not len(x):
        return {}
    a = 1e3 * np.asarray(x)
    return {"p50": round(float(np.percentile(a, 50)), 1), "p90": round(float(np.percentile(a, 90)), 1),
            "p99": round(float(np.percentile(a, 99)), 1), "max": round(float(a.max()), 1)}


def soak_node(bag, scan_topic: str, odom_topic: str, minutes: float = 20.0, scan_repeat: int = 1,
              params: dict | None = None, sample_every: float = 60.0, progress: bool = True) -> dict:
    """Feed ``bag`` in a loop into a fresh predictor node with ``params`` for ``minutes``."""
    from tqdm import tqdm

    from .node_bench import spinning_predictor
    from .play import play

    params = {"device": "cpu", **(params or {})}
    lat, comp, seen, memory = [], [], set(), []
    with spinning_predictor(params, NAMESPACE, "sogmp_soak_io") as (node, io):
        t_start = time.monotonic()
        until = t_start + 60.0 * minutes
        sent = {}
        feeder = threading.Thread(target=lambda: sent.setdefault("n", play(
            bag, scan_topic, odom_topic, loop=True, out_scan=f"{NAMESPACE}/scan", out_odom=f"{NAMESPACE}/odom",
            node=io, scan_repeat=scan_repeat, until=until)), daemon=True)
        feeder.start()
        bar = tqdm(total=int(60 * minutes), disable=not progress, desc="soak", unit="s")
        next_mem = 0.0
        rss_start = None
        while feeder.is_alive() or time.monotonic() < until:
            time.sleep(1.0)
            recent = node.latency.snapshot()
            for t_pub, latency, compute in recent:
                if t_pub not in seen:
                    seen.add(t_pub)
                    lat.append(latency)
                    comp.append(compute)
            now = time.monotonic() - t_start
            if rss_start is None and lat:
                rss_start = rss_mb()
                memory.append((round(now, 1), round(rss_start, 1)))
            if now >= next_mem:
                memory.append((round(now, 1), round(rss_mb(), 1)))
                next_mem += sample_every
            bar.n = min(int(now), bar.total)
            bar.set_postfix(published=len(lat), dropped=node.slot.dropped)
            bar.refresh()
            if not feeder.is_alive() and time.monotonic() >= until:
                break
        bar.close()
        feeder.join(timeout=5.0)
        time.sleep(1.0)                                      # the last window finishes
        wall = time.monotonic() - t_start
        counts = dict(node.counts)
        stats = node.stats()
        rss_end = rss_mb()
    errors = {k: v for k, v in counts.items() if k.endswith("_error")}
    return {
        "bag": str(bag), "minutes": minutes, "wall_s": round(wall, 1), "scan_repeat": scan_repeat,
        "scan_rate_hz": 10.0 * scan_repeat, "params": params, "messages_sent": sent.get("n"),
        "windows": counts.get("windows", 0), "published": stats["published"], "dropped_windows": stats["dropped"],
        "publish_rate_hz": round(stats["published"] / wall, 2),
        "latency_ms": _percentiles(lat), "compute_ms": _percentiles(comp),
        "warnings": {k: v for k, v in counts.items() if k not in ("windows", "published") and k not in errors},
        "exceptions": sum(errors.values()), "exception_codes": errors,
        "rss_mb": {"start": round(rss_start or 0.0, 1), "end": round(rss_end, 1),
                   "max": round(max([m for _, m in memory] + [rss_end]), 1), "samples": memory},
    }
