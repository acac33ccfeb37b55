"""The `predictor` executable (`ros2 run sogmp_ros predictor`): node ``sogmp_predictor``.

Thin ROS glue around two ROS-free pieces (see ``docs`` / docs/interfaces.md for the topics):

    scan (LaserScan) ─┐                     ┌─ prediction/mean, prediction/std (OccupancyGrid)
                      │                                                       ├─ prediction/costmap (nav2-ready, planner/nav2.py)
                      ├─ core.stream.FrameBuffer ─ depth-1 slot ─ worker: core.pipeline.Predictor ─┤
    odom (Odometry) ──┘   (10 frames at dt, by stamp)                         ├─ prediction/input, prediction/local_map (debug)
                                                                              └─ /diagnostics (latency, rate)

* The subscription callbacks only parse messages and feed the FrameBuffer (cheap). Each time a new
  frame completes a full window, the window is put into a depth-1 slot; a worker thread takes the
  newest window, runs compensation + mapping + SOGMP(++) inference and publishes. A window that is
  replaced before the worker takes it is dropped (counted), so the node always predicts from the
  newest data and never queues without bound.
* Grids follow docs/interfaces.md: frame = the Odometry header's frame, ``header.stamp`` = the newest
  scan's stamp, ``info.origin`` = the grid corner at the predicted pose (``Observation.reference``).
* Bad input never stops the node: rejected messages and skipped scans give throttled warnings
  (one line each, naming the topic and the reason) and are counted (``counts``, /diagnostics).
* A model file that is missing, corrupt or of the other type stops the start-up with one line
  naming the file and what was expected, exit code 1. SIGINT stops it cleanly (exit code 0).

Parameters (all read-only, declared with descriptions and ranges; defaults in config/predictor.yaml):
``model_type`` (sogmp | sogmp++ | sogmp_nemc | sogmp_student: the distilled one-pass predictor of
mean and std, core/models/student.py, which ignores ``num_samples``), ``model_path`` (empty: packaged model), ``num_samples`` 8 (1..256),
``horizon`` 6 (1..50), ``history`` 10 (1..100), ``dt`` 0.1 (0.01..2.0 s), ``device`` (auto | cpu | cuda),
``precision`` (fp32 | bf16 | fp16), ``compile`` false (torch.compile the gate arithmetic at start-up),
``engine`` (torch | onnxruntime | openvino: what runs the network, see core/engines.py; an engine that
cannot run, e.g. its package is missing, stops the start-up with one line),
``seed`` -1 (>= 0: seeded by (seed, newest scan stamp)),
``publish_debug`` false;
``publish_costmap`` true (``prediction/costmap``: the prediction resampled axis-aligned into the
odometry frame as graded costs 0..98, -1 unknown, for a nav2 StaticLayer; see planner/nav2.py and
config/nav2_local_costmap.yaml) with ``costmap_mode`` (dwa_p | dwa_pu), ``costmap_resolution`` 0.05 m and
the planner's Gaussian-cost parameters (``prediction_threshold``, ``uncertainty_threshold``,
``gaussian_amplitude``, ``gaussian_covariance``, ``gaussian_cutoff``; same meaning and defaults as
config/planner.yaml); and for odd odometry sources ``max_odom_gap`` 0.5 s and
``twist_in_odom_frame`` false (see core/stream.py). ``device: auto`` runs CUDA with fp16 autocast when
torch sees a GPU (bf16 if asked), else the CPU in ``precision`` (see :func:`choose_device`); with an
engine other than torch, ``auto`` is the CPU.
"""
from __future__ import annotations

import statistics
import sys
import threading
import time
import warnings
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np

from .common import (StartupError, Throttle, declare_read_only, float_range, int_range, occupancy_grid_msg,
                     run_node, stamp_to_ns)

MODEL_TYPES = ("sogmp", "sogmp++", "sogmp_nemc", "sogmp_student")
DEVICES = ("auto", "cpu", "cuda")
PRECISIONS = ("fp32", "bf16", "fp16")
ENGINES = ("torch", "onnxruntime", "openvino")
NODE_NAME = "sogmp_predictor"
COSTMAP_KEYS = ("prediction_threshold", "uncertainty_threshold", "gaussian_amplitude",
                "gaussian_covariance", "gaussian_cutoff")



def choose_device(device: str, precision: str, cuda_available: bool, engine: str = "torch") -> tuple[str, str, str]:
    """-> (device type, precision, note). ``auto`` runs CUDA with fp16 autocast when there is a GPU
    (``precision: bf16`` is kept; set ``device: cuda`` to run fp32 there), else the CPU with
    ``precision`` (fp32, or bf16 when asked; fp16 falls back to fp32 on the CPU). With an ``engine``
    other than torch ``auto`` is the CPU (openvino runs there; onnxruntime's GPU providers are
    asked for with ``device: cuda``)."""
    if device not in DEVICES:
        raise StartupError(f"parameter device={device!r}: expected one of {', '.join(DEVICES)}")
    if precision not in PRECISIONS:
        raise StartupError(f"parameter precision={precision!r}: expected one of {', '.join(PRECISIONS)}")
    if device == "cuda" and not cuda_available:
        raise StartupError("parameter device='cuda' but torch sees no CUDA device; use device: auto or cpu")
    if device == "cpu" and precision == "fp16":
        raise StartupError("parameter precision='fp16' needs CUDA; use fp32 or bf16 with device: cpu")
    if device == "auto":
        if cuda_available and engine == "torch":
            return "cuda", ("bf16" if precision == "bf16" else "fp16"), "auto: CUDA available"
        why = f"auto: engine {engine} on the CPU" if cuda_available else "auto: no CUDA device"
        if precision == "fp16":
            return "cpu", "fp32", f"{why}, fp16 is a CUDA precision: running fp32 on the CPU"
        return "cpu", precision, why
    return device, precision, "as configured"


class LatestSlot:
    """Depth-1 hand-over between the callbacks and the worker: ``put`` replaces an item that was not
    taken yet (counted in ``dropped``), ``take`` waits for one. Never holds more than one item."""

    capacity = 1

    def __init__(self):
        self._cond = threading.Condition()
        self._item = None
        self._closed = False
        self.dropped = 0

    def put(self, item) -> None:
        with self._cond:
            if self._item is not None:
                self.dropped += 1
            self._item = item
            self._cond.notify()

    def take(self, timeout: float):
        with self._cond:
            self._cond.wait_for(lambda: self._item is not None or self._closed, timeout)
            item, self._item = self._item, None
            return item

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def __len__(self) -> int:
        return 0 if self._item is None else 1


@dataclass
class Job:
    window: object          # core.stream.Window
    frame_id: str
    created: float          # time.perf_counter() when the window was complete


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
        import torch
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import OccupancyGrid, Odometry
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                               qos_profile_sensor_data)
        from sensor_msgs.msg import LaserScan

        from ..core.engines import EngineError
        from ..core.grid import DEFAULT_GRID
        from ..core.models import load_model
        from ..core.pipeline import Predictor
        from ..core.stream import FrameBuffer
        from ..paths import packaged_model

        super().__init__(NODE_NAME, **node_kwargs)
        try:
            self.cfg = self._declare_parameters()
            c = self.cfg
            if c["model_type"] not in MODEL_TYPES:
                raise StartupError(f"parameter model_type={c['model_type']!r}: expected one of {', '.join(MODEL_TYPES)}")
            if c["engine"] not in ENGINES:
                raise StartupError(f"parameter engine={c['engine']!r}: expected one of {', '.join(ENGINES)}")
            dev, prec, note = choose_device(c["device"], c["precision"], torch.cuda.is_available(), c["engine"])
            path = c["model_path"] or str(packaged_model(c["model_type"]))
            with warnings.catch_warnings():   # torch's unpickler warns about some corrupt files: the error says it
                warnings.simplefilter("ignore")
                model, self.card = load_model(path, expected_type=c["model_type"])   # ModelLoadError: one line
            trained = getattr(model.cfg, "history", c["history"])
            if trained != c["history"]:
                self.get_logger().warning(f"parameter history={c['history']} but {path} was trained with "
                                          f"history={trained}")
            self.model_path = path
            self.grid = DEFAULT_GRID
            try:
                self.predictor = Predictor(model, self.grid, history=c["history"], dt=c["dt"], device=dev,
                                           precision=prec, compile=c["compile"], engine=c["engine"])
            except EngineError as e:   # unknown / unusable engine, missing package: one line
                raise StartupError(f"parameter engine={c['engine']!r}: {e}") from None
            self.costmap_cfg = None
            if c["publish_costmap"]:
                from ..planner.costmap import CostmapConfig, check_mode
                try:
                    check_mode(c["costmap_mode"])
                    if c["costmap_mode"] == "dwa":
                        raise ValueError("costmap_mode must be dwa_p or dwa_pu (dwa has no prediction)")
                    self.costmap_cfg = CostmapConfig.from_dict({"resolution": c["costmap_resolution"],
                                                                **{k: c[k] for k in COSTMAP_KEYS}})
                except ValueError as e:
                    raise StartupError(f"prediction/costmap parameters: {e}") from None
            if c["compile"] and not self.predictor.compiled:
                self.get_logger().warning(f"parameter compile=true but the gates are not compiled, running eager: "
                                          f"{self.predictor.compile_error}")
        except Exception:
            self.destroy_node()
            raise
        engine = "" if c["engine"] == "torch" else f" {c['engine']}"
        self.device_note = f"{dev} {prec}{engine}{' compiled' if self.predictor.compiled else ''} ({note})"
        self.buffer = FrameBuffer(history=c["history"], dt=c["dt"], max_odom_gap=c["max_odom_gap"],
                                  twist_in_odom_frame=c["twist_in_odom_frame"])
        self.counts: Counter = Counter()       # warnings and events by code (buffer codes + node codes)
        self.slot = LatestSlot()
        self._throttle = Throttle(5.0)
        self._stats_lock = threading.Lock()
        self._latency = deque(maxlen=50)       # (publish time, window->published s, compute s)
        self._last_warning = ""
        self._odom_frame = "odom"
        self._last_stats_log = time.monotonic()
        self._DiagnosticArray = DiagnosticArray

        grid_qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_mean = self.create_publisher(OccupancyGrid, "prediction/mean", grid_qos)
        self.pub_std = self.create_publisher(OccupancyGrid, "prediction/std", grid_qos)
        self.pub_input = self.pub_map = None
        if c["publish_debug"]:
            self.pub_input = self.create_publisher(OccupancyGrid, "prediction/input", grid_qos)
            self.pub_map = self.create_publisher(OccupancyGrid, "prediction/local_map", grid_qos)
        self.pub_costmap = (self.create_publisher(OccupancyGrid, "prediction/costmap", grid_qos)
                            if self.costmap_cfg is not None else None)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(LaserScan, "scan", self._on_scan, qos_profile_sensor_data)
        self.create_subscription(Odometry, "odom", self._on_odom, qos_profile_sensor_data)
        self.create_timer(1.0, self._publish_diagnostics)

        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._work, name="sogmp_inference", daemon=True)
        self._worker.start()
        self.get_logger().info(
            f"{c['model_type']} from {path} on {self.device_note}; {c['num_samples']} samples at horizon "
            f"{c['horizon']} x {c['dt']} s from {c['history']} frames; topics "
            f"{self.resolve_topic_name('scan')}, {self.resolve_topic_name('odom')} -> "
            f"{self.resolve_topic_name('prediction/mean')}, {self.resolve_topic_name('prediction/std')}"
            + (" (+ debug grids)" if c["publish_debug"] else ""))

    # ------------------------------------------------------------------ parameters
    def _declare_parameters(self) -> dict:
        spec = [  # name, default, description, extra descriptor fields
            ("model_type", "sogmp++", "model architecture: sogmp | sogmp++ | sogmp_nemc | sogmp_student (distilled: one pass per step, num_samples unused)", {"additional_constraints": "sogmp, sogmp++, sogmp_nemc, sogmp_student"}),
            ("model_path", "", "model file (.pt); empty: the packaged model for model_type", {}),
            ("num_samples", 8, "future grids sampled per prediction (mean and std over them)", int_range(1, 256)),
            ("horizon", 6, "prediction horizon in steps of dt (6 x 0.1 s = 0.6 s ahead)", int_range(1, 50)),
            ("history", 10, "observed frames per window (tau)", int_range(1, 100)),
            ("dt", 0.1, "frame interval in seconds; faster lidars are decimated by stamp", float_range(0.01, 2.0)),
            ("device", "auto", "auto (CUDA with fp16 if available, else CPU) | cpu | cuda", {"additional_constraints": "auto, cpu, cuda"}),
            ("precision", "fp32", "fp32 | bf16 (CPU with AMX, or CUDA) | fp16 (CUDA)", {"additional_constraints": "fp32, bf16, fp16"}),
            ("compile", False, "fuse the ConvLSTM gate arithmetic with torch.compile at start-up (compiles once, tens of seconds on a small CPU; faster inference, mostly with bf16)", {}),
            ("engine", "torch", "what runs the network: torch | onnxruntime (fp32) | openvino (CPU, fp32 or bf16); the graphs are exported from the model file at start-up", {"additional_constraints": "torch, onnxruntime, openvino"}),
            ("seed", -1, ">= 0: sampling seeded by (seed, newest scan stamp), so replay and node agree; -1: unseeded", int_range(-1, 2**62)),
            ("publish_debug", False, "also publish prediction/input and prediction/local_map", {}),
            ("publish_costmap", True, "publish prediction/costmap: the prediction as graded costs 0..98 in an axis-aligned odometry-frame grid for a nav2 StaticLayer", {}),
            ("costmap_mode", "dwa_pu", "prediction/costmap from the mean only (dwa_p) or mean and std (dwa_pu)", {"additional_constraints": "dwa_p, dwa_pu"}),
            ("costmap_resolution", 0.05, "cell size of prediction/costmap (m); match the nav2 costmap's", float_range(0.01, 1.0)),
            ("prediction_threshold", 0.5, "mean p above which a cell gets a Gaussian cost (as the planner)", float_range(0.0, 1.0)),
            ("uncertainty_threshold", 0.15, "std sigma above which a cell gets a Gaussian cost (as the planner)", float_range(0.0, 0.5)),
            ("gaussian_amplitude", 200.0, "cost (of 254) at a predicted / uncertain cell", float_range(0.0, 252.0)),
            ("gaussian_covariance", 0.25, "isotropic variance of the Gaussian cost (m^2)", float_range(1e-4, 10.0)),
            ("gaussian_cutoff", 10.0, "Gaussian costs below this are dropped", float_range(0.0, 252.0)),
            ("max_odom_gap", 0.5, "skip a scan when the odometry it is paired with is further than this (s)", float_range(0.01, 10.0)),
            ("twist_in_odom_frame", False, "the odometry twist is in the odometry frame (e.g. Spot), not the robot frame", {}),
        ]
        return declare_read_only(self, spec)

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
                layout = ScanLayout.from_fields(msg.angle_min, msg.angle_increment, n, msg.range_min, msg.range_max)
            except ValueError as e:
                self._warn("bad_layout", f"{topic}: LaserScan rejected: {e}")
                return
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
            up = self.buffer.add_odom(ns * 1e-9, [p.x, p.y, yaw], [tw.linear.x, tw.linear.y, tw.angular.z])
            self._handle(up, topic)
        except Exception as e:
            self._warn("odom_error", f"{topic}: Odometry rejected ({type(e).__name__}: {e})")

    def _handle(self, up, topic: str) -> None:
        for n in up.notices:
            if n.warning:
                self._warn(n.code, f"{self.resolve_topic_name(n.source)}: {n.message}")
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
            t1 = time.perf_counter()
            with self._stats_lock:
                self._latency.append((t1, t1 - job.created, t1 - t0))
                self.counts["published"] += 1
            self._log_stats()

    def _predict_and_publish(self, job: Job) -> None:
        import torch

        from ..core.pipeline import seeded_generator
        c, w = self.cfg, job.window
        gen = seeded_generator(c["seed"], int(w.stamps_ns[-1])) if c["seed"] >= 0 else None
        pred = self.predictor.predict(torch.from_numpy(w.ranges)[None], w.layout, torch.from_numpy(w.poses)[None],
                                      torch.from_numpy(w.velocities)[None], horizon=c["horizon"],
                                      num_samples=c["num_samples"], generator=gen)
        obs = pred.observation
        ref = obs.reference[0].double().cpu().numpy()
        stamp_ns = int(w.stamps_ns[-1])
        from ..core.occgrid import to_grid_message
        g_mean, g_std = (to_grid_message(v, ref, self.grid, e) for v, e in ((pred.mean[0], "probability"),
                                                                          (pred.std[0], "std")))
        self.pub_mean.publish(self._grid_msg(g_mean, job.frame_id, stamp_ns))
        self.pub_std.publish(self._grid_msg(g_std, job.frame_id, stamp_ns))
        if self.pub_costmap is not None:
            from ..planner.nav2 import prediction_costmap
            g = prediction_costmap(g_mean, g_std, self.costmap_cfg, c["costmap_mode"])
            self.pub_costmap.publish(self._grid_msg(g, job.frame_id, stamp_ns))
        if self.pub_input is not None:
            self.pub_input.publish(self._grid_msg(to_grid_message(obs.grids[0, -1], ref, self.grid), job.frame_id, stamp_ns))
            if obs.local_map is not None:
                self.pub_map.publish(self._grid_msg(to_grid_message(obs.local_map[0], ref, self.grid), job.frame_id, stamp_ns))

    def _grid_msg(self, g, frame_id: str, stamp_ns: int):
        return occupancy_grid_msg(g, frame_id, stamp_ns)

    # ------------------------------------------------------------------ reporting
    def stats(self) -> dict:
        """Latency (window complete -> grids published) and compute time medians, effective rate."""
        with self._stats_lock:
            lat = list(self._latency)
        out = {"published": self.counts["published"], "windows": self.counts["windows"], "dropped": self.slot.dropped}
        if lat:
            out["latency_ms"] = 1e3 * statistics.median(x[1] for x in lat)
            out["compute_ms"] = 1e3 * statistics.median(x[2] for x in lat)
        recent = [x[0] for x in lat if x[0] >= time.perf_counter() - 10.0]
        out["rate_hz"] = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0
        return out

    def queue_sizes(self) -> dict:
        """Everything the node buffers, for tests and diagnostics (all bounded)."""
        return {"slot": len(self.slot), "pending_scans": self.buffer.pending, "odom_samples": self.buffer.odom_samples,
                "frames": len(self.buffer), "latency_samples": len(self._latency)}

    def _log_stats(self) -> None:
        now = time.monotonic()
        if now - self._last_stats_log < 10.0:
            return
        self._last_stats_log = now
        s = self.stats()
        self.get_logger().info(f"predicting at {s['rate_hz']:.1f} Hz, latency {s.get('latency_ms', 0):.0f} ms "
                               f"(compute {s.get('compute_ms', 0):.0f} ms, median of the last {len(self._latency)}), "
                               f"{s['published']} published, {s['dropped']} windows dropped")

    def _publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        s, q = self.stats(), self.queue_sizes()
        st = DiagnosticStatus(name=f"{self.get_name()}: prediction", hardware_id=self.device_note)
        warned = sum(v for k, v in self.counts.items() if k not in ("windows", "published"))
        if s["rate_hz"] > 0:
            st.level, st.message = DiagnosticStatus.OK, f"predicting at {s['rate_hz']:.1f} Hz"
        else:
            st.level = DiagnosticStatus.WARN
            st.message = (f"no prediction yet: {q['frames']}/{self.cfg['history']} frames buffered"
                          + (f"; last warning: {self._last_warning}" if self._last_warning else ""))
        values = {"latency_ms": f"{s.get('latency_ms', float('nan')):.1f}",
                  "compute_ms": f"{s.get('compute_ms', float('nan')):.1f}", "rate_hz": f"{s['rate_hz']:.2f}",
                  "published": s["published"], "windows": s["windows"], "dropped_windows": s["dropped"],
                  "warnings": warned, "last_warning": self._last_warning, "model": self.model_path,
                  "model_type": self.cfg["model_type"], "num_samples": self.cfg["num_samples"],
                  "horizon": self.cfg["horizon"], **q}
        values.update({f"count.{k}": v for k, v in sorted(self.counts.items())})
        st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = self._DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [st]
        self.pub_diag.publish(msg)

    def close(self) -> None:
        """Stop the worker (waits for a running prediction to finish)."""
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
