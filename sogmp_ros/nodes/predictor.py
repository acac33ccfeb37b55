"""The `predictor` executable (`ros2 run sogmp_ros predictor`): node ``sogmp_predictor``.

Thin ROS glue around two ROS-free pieces (see ``docs`` / docs/interfaces.md for the topics):

    scan (LaserScan) ─┐                     ┌─ prediction/mean, prediction/std (OccupancyGrid)
                      │                                                       ├─ prediction/costmap (nav2-ready, planner/nav2.py)
                      ├─ core.stream.FrameBuffer ─ depth-1 slot ─ worker: core.pipeline.Predictor ─┤
    odom (Odometry) ──┘   (10 frames at dt, by stamp)                         ├─ prediction/input, prediction/local_map (debug)
                                                                              ├─ prediction/step_<k>/mean|std (publish_steps)
                                                                              └─ /diagnostics (latency, rate)

* Callbacks only parse messages and feed the FrameBuffer. Each full window goes into a depth-1 slot; a worker
  thread takes the newest, predicts and publishes. A window replaced before it is taken is dropped (counted):
  the node predicts from the newest data and never queues without bound.
* Grids (docs/interfaces.md): frame = the Odometry header's, ``header.stamp`` = the newest scan's,
  ``info.origin`` = the grid corner at the predicted pose (``Observation.reference``).
* Bad input never stops the node: throttled one-line warnings naming topic and reason, counted (/diagnostics).
* A missing, corrupt or mismatched model file stops the start-up with one line (exit 1); SIGINT exits 0.

Parameters: ``nodes/predictor_params.py`` (config/predictor.yaml). ROS-free parts: ``core/runtime.py``.
"""
from __future__ import annotations

import sys
import threading
import time
from collections import Counter

import numpy as np

from ..core.runtime import (Job, LatencyLog, LatestSlot, StartupError, choose_device,  # noqa: F401 (re-exported)
                            diagnostic_summary, pose_source_mismatch, prepare_predictor, scan_frame_warning,
                            stats_line)
from .common import Throttle, declare_read_only, diagnostic_msg, occupancy_grid_msg, run_node, stamp_to_ns, step_topic
from .predictor_params import predictor_parameters

NODE_NAME = "sogmp_predictor"


try:  # the node class needs rclpy at class definition time
    from rclpy.node import Node as _Node
except ImportError:  # pragma: no cover - a ROS-less install can still import the helpers above
    _Node = object


class PredictorNode(_Node):
    """``sogmp_predictor``: scans + odometry -> predicted occupancy grids (module docstring).

    ``**node_kwargs`` go to rclpy's Node (``context``, ``parameter_overrides``, ...).
    Raises :class:`StartupError` or ``ModelLoadError`` (both one line) when it cannot start.
    """

    def __init__(self, **node_kwargs):
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import OccupancyGrid, Odometry
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                               qos_profile_sensor_data)
        from sensor_msgs.msg import LaserScan

        from ..core.grid import DEFAULT_GRID
        from ..core.stream import FrameBuffer

        super().__init__(NODE_NAME, **node_kwargs)
        try:
            self.cfg = c = declare_read_only(self, predictor_parameters())
            run = prepare_predictor(c, self.get_logger().warning)   # StartupError / ModelLoadError: one line
        except Exception:
            self.destroy_node()
            raise
        self.predictor, self.card, self.model_path = run.predictor, run.card, run.model_path
        self.costmap_cfg, self.device_note, self.grid = run.costmap_cfg, run.device_note, DEFAULT_GRID
        self.mount, self._base_frame = run.mount, ""   # the lidar on the robot; the odometry's child frame
        self.buffer = FrameBuffer(history=c["history"], dt=c["dt"], max_odom_gap=c["max_odom_gap"],
                                  twist_in_odom_frame=c["twist_in_odom_frame"], velocity_source=c["velocity_source"],
                                  pose_source=c["pose_source"])
        self.counts: Counter = Counter()       # warnings and events by code (buffer codes + node codes)
        self.slot, self.latency = LatestSlot(), LatencyLog(maxlen=50)
        self._throttle, self._stats_throttle = Throttle(5.0), Throttle(10.0)   # warnings per code; the stats line
        self._last_warning, self._odom_frame = "", "odom"

        grid_qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_mean = self.create_publisher(OccupancyGrid, "prediction/mean", grid_qos)
        self.pub_std = self.create_publisher(OccupancyGrid, "prediction/std", grid_qos)
        self.pub_input, self.pub_map = ([self.create_publisher(OccupancyGrid, t, grid_qos) for t in (
            "prediction/input", "prediction/local_map")] if c["publish_debug"] else (None, None))
        self.pub_costmap = (self.create_publisher(OccupancyGrid, "prediction/costmap", grid_qos)
                            if self.costmap_cfg is not None else None)
        self.pub_steps = [[self.create_publisher(OccupancyGrid, step_topic(k, kind), grid_qos) for kind in ("mean", "std")]
                          for k in range(1, c["horizon"] + 1)] if c["publish_steps"] else []
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(LaserScan, "scan", self._on_scan, qos_profile_sensor_data)
        self.create_subscription(Odometry, "odom", self._on_odom, qos_profile_sensor_data)
        self.create_timer(1.0, self._publish_diagnostics)

        self._stop, self._closing = threading.Event(), threading.Lock()
        self._worker = threading.Thread(target=self._work, name="sogmp_inference", daemon=True)
        self._worker.start()
        scan, odom, mean, std = (self.resolve_topic_name(t) for t in ("scan", "odom", "prediction/mean", "prediction/std"))
        topics = f"{scan}, {odom} -> {mean}, {std}"
        self.get_logger().info(f"{c['model_type']} from {self.model_path} on {self.device_note}; {c['num_samples']} samples "
                               f"at horizon {c['horizon']} x {c['dt']} s from {c['history']} frames; topics {topics}"
                               + (" (+ debug grids)" if c["publish_debug"] else ""))

    # ------------------------------------------------------------------ input
    def _warn(self, code: str, message: str) -> None:
        self.counts[code] += 1
        self._last_warning = message
        ok, held = self._throttle(code)
        if ok:
            self.get_logger().warning(message + (f" ({held} more like this since the last report)" if held else ""))

    def _on_scan(self, msg) -> None:
        from ..core.scan import ScanLayout
        topic = self.resolve_topic_name("scan")
        try:
            n = len(msg.ranges)
            if len(msg.intensities) not in (0, n):
                self._warn("intensities_mismatch", f"{topic}: LaserScan with {n} ranges but {len(msg.intensities)} "
                                                   f"intensities rejected")
                return
            try:
                layout = ScanLayout.from_fields(msg.angle_min, msg.angle_increment, n, msg.range_min, msg.range_max,
                                                mount=self.mount)
            except ValueError as e:
                self._warn("bad_layout", f"{topic}: LaserScan rejected: {e}")
                return
            if (line := scan_frame_warning(msg.header.frame_id, self._base_frame, self.mount)) is not None:
                self._warn("scan_frame", f"{topic}: {line}")   # used as it is: a mount cannot be guessed
            ns = stamp_to_ns(msg.header.stamp)
            up = self.buffer.add_scan(ns * 1e-9, np.asarray(msg.ranges, dtype=np.float32), layout, stamp_ns=ns)
            self._handle(up, topic)
        except Exception as e:  # never let a message kill the node
            self._warn("scan_error", f"{topic}: LaserScan rejected ({type(e).__name__}: {e})")

    def _on_odom(self, msg) -> None:
        from ..core.transforms import quaternion_to_yaw
        topic = self.resolve_topic_name("odom")
        try:
            p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
            yaw = quaternion_to_yaw(q.x, q.y, q.z, q.w)
            ns = stamp_to_ns(msg.header.stamp)
            if msg.header.frame_id:
                self._odom_frame = msg.header.frame_id
            self._base_frame = msg.child_frame_id
            up = self.buffer.add_odom(ns * 1e-9, [p.x, p.y, yaw], [tw.linear.x, tw.linear.y, tw.angular.z])
            self._handle(up, topic)
        except Exception as e:
            self._warn("odom_error", f"{topic}: Odometry rejected ({type(e).__name__}: {e})")

    def _handle(self, up, topic: str) -> None:
        for n in up.notices:
            if n.warning:
                self._warn(n.code, f"{self.resolve_topic_name(n.source)}: {n.message}")
            elif n.code in ("auto_odometry", "auto_scan_match"):     # pose_source auto's one decision
                self.get_logger().info(n.message)
                if note := pose_source_mismatch(self.card, self.buffer.pose_source_used, self.model_path):
                    self._warn("pose_source", note)
        if up.accepted and self.buffer.ready:
            self.counts["windows"] += 1
            self.slot.put(Job(self.buffer.window(), self._odom_frame, time.perf_counter()))

    # ------------------------------------------------------------------ inference
    def _work(self) -> None:
        while not self._stop.is_set():
            job = self.slot.take(timeout=0.2)
            if job is None:
                continue
            t0 = time.perf_counter()
            try:
                self._predict_and_publish(job)
            except Exception as e:  # a failed prediction is logged and the next window tried
                if not self.context.ok():   # SIGINT shut the context down mid-publish: not a failure
                    return
                self._warn("inference_error", f"prediction failed ({type(e).__name__}: {' '.join(str(e).split())})")
                continue
            self.latency.record(job.created, t0)
            self.counts["published"] += 1
            self._log_stats()

    def _predict_and_publish(self, job: Job) -> None:
        import torch
        from ..core.occgrid import to_grid_message
        from ..core.pipeline import seeded_generator
        c, w = self.cfg, job.window
        gen = seeded_generator(c["seed"], int(w.stamps_ns[-1])) if c["seed"] >= 0 else None
        pred = self.predictor.predict(torch.from_numpy(w.ranges)[None], w.layout, torch.from_numpy(w.poses)[None],
                                      torch.from_numpy(w.velocities)[None], horizon=c["horizon"],
                                      num_samples=c["num_samples"], generator=gen, return_steps=bool(self.pub_steps))
        obs = pred.observation
        ref = w.to_odometry_frame(obs.reference[0].double().cpu().numpy())   # published in the odometry frame
        stamp_ns = int(w.stamps_ns[-1])

        def send(pub, values, encoding="probability", at_ns=None):   # every grid: the same stamp, frame and origin
            g = to_grid_message(values, ref, self.grid, encoding)
            pub.publish(occupancy_grid_msg(g, job.frame_id, stamp_ns, at_ns))
            return g
        g_mean, g_std = send(self.pub_mean, pred.mean[0]), send(self.pub_std, pred.std[0], "std")
        if self.pub_costmap is not None:
            from ..planner.nav2 import prediction_costmap
            g = prediction_costmap(g_mean, g_std, self.costmap_cfg, c["costmap_mode"])
            self.pub_costmap.publish(occupancy_grid_msg(g, job.frame_id, stamp_ns))
        if self.pub_input is not None:
            send(self.pub_input, obs.grids[0, -1])
            if obs.local_map is not None:
                send(self.pub_map, obs.local_map[0])
        for k, (pub_m, pub_s) in enumerate(self.pub_steps):   # step k + 1 predicts the scan at stamp + (k + 1) dt
            at_ns = stamp_ns + int(round((k + 1) * c["dt"] * 1e9))          # = info.map_load_time
            send(pub_m, pred.mean_steps[0, k], at_ns=at_ns)
            send(pub_s, pred.std_steps[0, k], "std", at_ns)

    # ------------------------------------------------------------------ reporting
    def stats(self) -> dict:   # latency (window complete -> grids published), compute time medians, rate
        return {"published": self.counts["published"], "windows": self.counts["windows"],
                "dropped": self.slot.dropped, **self.latency.stats()}

    def queue_sizes(self) -> dict:   # everything the node buffers, for tests and diagnostics (all bounded)
        return {"slot": len(self.slot), "pending_scans": self.buffer.pending, "odom_samples": self.buffer.odom_samples,
                "frames": len(self.buffer), "latency_samples": len(self.latency)}

    def _log_stats(self) -> None:
        if self._stats_throttle("stats")[0]:                   # one line per 10 s
            self.get_logger().info(stats_line(self.stats(), len(self.latency)))

    def _publish_diagnostics(self) -> None:
        ok, message, values = diagnostic_summary(self.stats(), self.queue_sizes(), self.counts, self.cfg,
                                                 self._last_warning, self.model_path)
        self.pub_diag.publish(diagnostic_msg(f"{self.get_name()}: prediction", self.device_note, ok, message, values,
                                             self.get_clock().now().to_msg()))

    def close(self) -> None:
        """Stop the worker (waits for a running prediction); warn as replay does if auto kept unlearned poses. Once."""
        if not self._closing.acquire(blocking=False):       # a second or concurrent call does nothing
            return
        if self.buffer.pose_source_used is None and (note := pose_source_mismatch(self.card, None, self.model_path)):
            self.get_logger().warning(note)
        self._stop.set()
        self.slot.close()
        if self._worker.is_alive():
            self._worker.join(timeout=10.0)


def main(args=None) -> int:
    from ..core.models import ModelLoadError
    return run_node(PredictorNode, NODE_NAME, args, fatal=(ModelLoadError, StartupError),
                    on_stop=lambda node: node.close())     # stop the inference thread first


if __name__ == "__main__":
    sys.exit(main())
