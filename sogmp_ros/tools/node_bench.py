"""Latency of the live ``predictor`` node over DDS (``sogmp bench --what node``).

An in-process predictor node (its own namespace, so a robot's real ``scan``/``odom`` never reach it)
is fed a bag's LaserScan + Odometry at their recorded 10 Hz timing by ``sogmp play``'s publisher, and
its own statistics are read at the end: median latency (window complete -> grids published), median
compute time of one prediction, publish rate and windows dropped because inference was busy.
"""
from __future__ import annotations

import contextlib
import threading
import time

NAMESPACE = "/sogmp_bench"


@contextlib.contextmanager
def spinning_predictor(params: dict, namespace: str = NAMESPACE, io_name: str = "sogmp_bench_io"):
    """A predictor node with ``params`` and a feeder node ``io`` in ``namespace`` on a private context,
    spun in a thread -> yields (node, io); on exit the inference thread is joined and all is shut down."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ..nodes.predictor import PredictorNode

    ctx = Context()
    rclpy.init(context=ctx)
    node = io = ex = spin = None
    try:
        node = PredictorNode(context=ctx, namespace=namespace,
                             parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        io = rclpy.create_node(io_name, context=ctx, namespace=namespace)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.add_node(io)
        spin = threading.Thread(target=ex.spin, daemon=True)
        spin.start()
        yield node, io
    finally:
        if node is not None:
            node.close()                                    # stops and joins the inference thread
        if ex is not None:
            ex.shutdown(timeout_sec=2.0)
        if spin is not None:
            spin.join(timeout=5.0)
        for n in (io, node):
            if n is not None:
                n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def bench_node(bag, scan_topic: str, odom_topic: str, model_type: str = "sogmp++", precision: str = "fp32",
               compile: bool = False, loops: int = 2, num_samples: int = 8, horizon: int = 6,
               engine: str = "torch") -> dict:
    """Play ``bag`` ``loops`` times into a fresh predictor node; returns its ``stats()`` + settings."""
    from .play import play

    params = {"model_type": model_type, "precision": precision, "compile": compile, "device": "cpu",
              "num_samples": num_samples, "horizon": horizon, "engine": engine}
    t0 = time.perf_counter()
    with spinning_predictor(params) as (node, io):
        startup_s = time.perf_counter() - t0
        compiled = node.predictor.compiled
        play(bag, scan_topic, odom_topic, loop=True, max_loops=loops, out_scan=f"{NAMESPACE}/scan",
             out_odom=f"{NAMESPACE}/odom", node=io)
        time.sleep(0.5)                                     # let the last window finish
        stats = node.stats()
    return {**params, "startup_s": round(startup_s, 1), "compiled": compiled, "engine_used": node.predictor.engine_name,
            **{k: (round(v, 1) if isinstance(v, float) else v) for k, v in stats.items()}}
