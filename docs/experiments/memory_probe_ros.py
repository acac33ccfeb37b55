"""The ROS side of the soak's memory slope (docs/performance.md): the predictor node in-process over DDS, fed
synthetic 10 Hz scans and 50 Hz odometry by a feeder node (no bag player, no per-prediction lists kept), with
resident memory sampled every 30 s and the Python allocations that grew (tracemalloc) after the first minute.

    python docs/experiments/memory_probe_ros.py [minutes] [model_type] [num_samples]    # e.g. 10 sogmp_student 1

``docs/experiments/memory_probe.py`` runs the same per-window work without rclpy; where this one grows and that
one does not, the growth is in rclpy / DDS or the node's glue.
"""
from __future__ import annotations

import math
import sys
import threading
import time
import tracemalloc

import numpy as np

from memory_probe import BASE_RANGES
from sogmp_ros.tools.soak import rss_mb


def main(minutes: float = 10.0, model_type: str = "sogmp_student", num_samples: int = 1) -> None:
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan

    from sogmp_ros.tools.node_bench import spinning_predictor

    params = {"model_type": model_type, "num_samples": num_samples, "precision": "bf16", "device": "cpu"}
    base = BASE_RANGES
    rng = np.random.default_rng(0)
    with spinning_predictor(params, "/memprobe", "memprobe_io") as (node, io):
        pub_scan = io.create_publisher(LaserScan, "scan", 10)
        pub_odom = io.create_publisher(Odometry, "odom", 50)
        stop = threading.Event()

        def feed():
            k, t0 = 0, time.monotonic()
            while not stop.is_set():
                t = 1000.0 + 0.02 * k
                ns = int(round(t * 1e9))
                o = Odometry()
                o.header.frame_id, o.child_frame_id = "odom", "base_link"
                o.header.stamp.sec, o.header.stamp.nanosec = ns // 10**9, ns % 10**9
                o.pose.pose.position.x, o.pose.pose.orientation.w = 0.3 * (t - 1000.0), 1.0
                o.twist.twist.linear.x = 0.3
                pub_odom.publish(o)
                if k % 5 == 0:
                    s = LaserScan()
                    s.header.frame_id, s.header.stamp = "laser", o.header.stamp
                    s.angle_min, s.angle_increment = -math.pi, 2 * math.pi / 720
                    s.angle_max, s.range_min, s.range_max = math.pi - s.angle_increment, 0.05, 10.0
                    s.ranges = (base + 0.02 * rng.standard_normal(720)).astype(np.float32).tolist()
                    pub_scan.publish(s)
                k += 1
                time.sleep(max(0.0, t0 + 0.02 * k - time.monotonic()))

        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        t_start, samples, first = time.monotonic(), [], None
        while time.monotonic() - t_start < 60.0 * minutes:
            time.sleep(30.0)
            samples.append((round(time.monotonic() - t_start), round(rss_mb(), 1), node.counts["published"]))
            print(f"{samples[-1][0]:5d} s  RSS {samples[-1][1]:7.1f} MB  {samples[-1][2]:6d} published", flush=True)
            if first is None and samples[-1][0] >= 60:
                tracemalloc.start(12)
                first = tracemalloc.take_snapshot()
        last = tracemalloc.take_snapshot()
        stop.set()
        feeder.join(2.0)
    print(f"{model_type}, {num_samples} samples: RSS {samples[1][1]} MB at {samples[1][0]} s -> {samples[-1][1]} MB at "
          f"{samples[-1][0]} s ({samples[-1][2] - samples[1][2]} predictions between); Python allocations traced since "
          f"~60 s: {tracemalloc.get_traced_memory()[0] / 2**20:.2f} MB")
    stats = last.compare_to(first, "traceback")
    for stat in sorted(stats, key=lambda s: -s.size_diff)[:6]:
        print(f"  {stat.size_diff / 1024:+9.1f} KiB {stat.count_diff:+7d} blocks  " + " <- ".join(
            line.strip() for line in stat.traceback.format()[::-1] if line.strip().startswith("File"))[:400])


if __name__ == "__main__":
    a = sys.argv[1:]
    main(float(a[0]) if a else 10.0, a[1] if len(a) > 1 else "sogmp_student", int(a[2]) if len(a) > 2 else 1)
