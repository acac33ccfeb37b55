"""ROS-free pieces of the live predictor (``nodes/predictor.py``): device choice, the depth-1 hand-over
between the message callbacks and the inference thread, and the latency log.

    callbacks ──put(Job)──> LatestSlot (one item; a replaced one is counted as dropped) ──take──> worker
    worker ──record(window age, compute time)──> LatencyLog ──stats()──> /diagnostics, logs, bench, soak
"""
from __future__ import annotations

import statistics
import threading
import time
from collections import deque
from dataclasses import dataclass

from .scan import ROBOT_ORIGIN

DEVICES = ("auto", "cpu", "cuda")
PRECISIONS = ("fp32", "bf16", "fp16")
COSTMAP_KEYS = ("prediction_threshold", "uncertainty_threshold", "gaussian_amplitude",
                "gaussian_covariance", "gaussian_cutoff")  # the planner's Gaussian-cost parameters


class StartupError(RuntimeError):
    """A parameter, model or device problem found at start-up (reported as one FATAL line)."""


def choose_device(device: str, precision: str, cuda_available: bool, engine: str = "torch") -> tuple[str, str, str]:
    """-> (device type, precision, note). ``auto`` runs CUDA with fp16 autocast when there is a GPU
    (``precision: bf16`` is kept; set ``device: cuda`` to run fp32 there), else the CPU with
    ``precision`` (fp32, or bf16 when asked; fp16 falls back to fp32 on the CPU). With an ``engine``
    other than torch ``auto`` is the CPU (openvino runs there; onnxruntime's GPU providers are
    asked for with ``device: cuda``). Raises StartupError for a choice that cannot run."""
    if device not in DEVICES:
        raise StartupError(f"parameter device={device!r}: expected one of {', '.join(DEVICES)}")
    if precision not in PRECISIONS:
        raise StartupError(f"parameter precision={precision!r}: expected one of {', '.join(PRECISIONS)}")
    if device == "cuda" and not cuda_available:
        raise StartupError("parameter device='cuda' but torch sees no CUDA device; use device: auto or cpu")
    if device == "cpu" and precision == "fp16":
        raise StartupError("parameter precision='fp16' needs CUDA; use fp32 or bf16 with device: cpu")
    if device == "auto":
        if cuda_available and engine in ("torch", "auto"):
            return "cuda", ("bf16" if precision == "bf16" else "fp16"), "auto: CUDA available"
        why = f"auto: engine {engine} on the CPU" if cuda_available else "auto: no CUDA device"
        if precision == "fp16":
            return "cpu", "fp32", f"{why}, fp16 is a CUDA precision: running fp32 on the CPU"
        return "cpu", precision, why
    return device, precision, "as configured"


@dataclass
class Job:
    window: object          # core.stream.Window
    frame_id: str
    created: float          # time.perf_counter() when the window was complete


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


class LatencyLog:
    """The last ``maxlen`` predictions as (publish time, window complete -> published s, compute s); thread-safe."""

    def __init__(self, maxlen: int = 50):
        self._lock = threading.Lock()
        self._items = deque(maxlen=maxlen)

    def record(self, created: float, started: float) -> None:
        """A prediction published now, whose window was complete at ``created`` and computed from ``started``."""
        t = time.perf_counter()
        with self._lock:
            self._items.append((t, t - created, t - started))

    def snapshot(self) -> list[tuple[float, float, float]]:
        with self._lock:
            return list(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def stats(self, window_s: float = 10.0) -> dict:
        """Medians of latency and compute (ms) over the log, and the publish rate over the last ``window_s``."""
        lat = self.snapshot()
        out = {}
        if lat:
            out["latency_ms"] = 1e3 * statistics.median(x[1] for x in lat)
            out["compute_ms"] = 1e3 * statistics.median(x[2] for x in lat)
        recent = [x[0] for x in lat if x[0] >= time.perf_counter() - window_s]
        out["rate_hz"] = ((len(recent) - 1) / (recent[-1] - recent[0])
                          if len(recent) > 1 and recent[-1] > recent[0] else 0.0)
        return out


def stats_line(s: dict, samples: int) -> str:
    """The node's periodic log line from its ``stats()`` (``samples``: latency records the medians span)."""
    return (f"predicting at {s['rate_hz']:.1f} Hz, latency {s.get('latency_ms', 0):.0f} ms (compute "
            f"{s.get('compute_ms', 0):.0f} ms, median of the last {samples}), {s['published']} published, "
            f"{s['dropped']} windows dropped")


def diagnostic_summary(stats: dict, queues: dict, counts: dict, cfg: dict, last_warning: str,
                       model_path: str) -> tuple[bool, str, dict]:
    """The predictor's /diagnostics status from its state, ROS-free -> (ok, message, key -> value).

    ok: predictions are being published (``stats["rate_hz"] > 0``); otherwise the message says how many of the
    ``cfg["history"]`` frames are buffered and repeats the last warning. ``counts`` are the node's warning and
    event counters (``windows`` and ``published`` are events, every other key a warning)."""
    warned = sum(v for k, v in counts.items() if k not in ("windows", "published"))
    ok = stats["rate_hz"] > 0
    message = (f"predicting at {stats['rate_hz']:.1f} Hz" if ok else
               f"no prediction yet: {queues['frames']}/{cfg['history']} frames buffered"
               + (f"; last warning: {last_warning}" if last_warning else ""))
    values = {"latency_ms": f"{stats.get('latency_ms', float('nan')):.1f}",
              "compute_ms": f"{stats.get('compute_ms', float('nan')):.1f}", "rate_hz": f"{stats['rate_hz']:.2f}",
              "published": stats["published"], "windows": stats["windows"], "dropped_windows": stats["dropped"],
              "warnings": warned, "last_warning": last_warning, "model": model_path,
              "model_type": cfg["model_type"], "num_samples": cfg["num_samples"], "horizon": cfg["horizon"], **queues}
    values.update({f"count.{k}": v for k, v in sorted(counts.items())})
    return ok, message, values


@dataclass
class Prepared:
    """What the predictor node runs, built from its parameters by :func:`prepare_predictor`."""
    predictor: object       # core.pipeline.Predictor
    card: dict
    model_path: str
    costmap_cfg: object     # planner.costmap.CostmapConfig, or None without prediction/costmap
    device_note: str        # e.g. "cpu bf16 compiled (auto: no CUDA device)"
    mount: object = ROBOT_ORIGIN   # core.scan.SensorMount of the lidar (parameters sensor_mount, sensor_upside_down)


def sensor_mount(values, upside_down: bool):
    """The lidar's SensorMount from the parameters ``sensor_mount`` [x, y, yaw] and ``sensor_upside_down``;
    StartupError (one line) for anything but three finite numbers."""
    from .scan import SensorMount
    v = list(values)
    if len(v) != 3:
        raise StartupError(f"parameter sensor_mount: expected [x, y, yaw] (m, m, rad), got {v}")
    try:
        return SensorMount(float(v[0]), float(v[1]), float(v[2]), bool(upside_down))
    except (TypeError, ValueError) as e:
        raise StartupError(f"parameter sensor_mount: {e}") from None


def scan_frame_warning(scan_frame: str, base_frame: str, mount) -> str | None:
    """The line to warn with when a scan comes in a frame other than the odometry's child frame while the
    lidar is taken to be at the robot's origin (no mount given): predictions would be off by the mount."""
    if not scan_frame or not base_frame or scan_frame.lstrip("/") == base_frame.lstrip("/") or not mount.identity:
        return None
    return (f"scans are in frame {scan_frame!r}, the odometry's child frame is {base_frame!r}, and no sensor mount is "
            f"set: the lidar is taken to be at {base_frame!r}'s origin, facing forward, upright; set sensor_mount "
            f"[x, y, yaw] (and sensor_upside_down) from its static transform")


def pose_source_mismatch(card: dict, pose_source: str | None, path) -> str | None:
    """A warning when the model card says the model was trained on poses from another ``pose_source``
    (a fine-tune on scan-matched bags, run on raw odometry: its history would be smeared as it never saw).
    ``pose_source`` None: auto never decided (too few frames of motion), so the frames kept the odometry's poses."""
    trained = (card or {}).get("pose_source")
    undecided, pose_source = pose_source is None, pose_source or "odometry"
    if trained is None or trained == pose_source or pose_source == "auto":   # auto logs what it chose
        return None
    return ("pose_source auto never judged (too few frames of motion), so " if undecided else "") + (f"{path} was trained on frames with pose_source={trained}, but this run uses pose_source={pose_source}: "
            f"set pose_source {trained} (replay / extract: --pose-source {trained}) to give it the poses it learned on")


def prepare_predictor(c: dict, warn, cuda_available: bool | None = None) -> Prepared:
    """The predictor node's start-up from its parameter dict ``c`` (nodes/predictor_params.py): checks the
    choices, loads the model (``ModelLoadError``, one line), builds the Predictor on its device and engine and
    the prediction/costmap settings. ``warn(line)`` gets what is odd but runnable; StartupError (one line) for
    what cannot run."""
    import warnings

    import torch

    from ..paths import packaged_model
    from .engines import ENGINES, EngineError, auto_engine
    from .grid import DEFAULT_GRID
    from .models import BASELINE_TYPES, MODEL_TYPES, STUDENT_TYPES, load_model
    from .pipeline import Predictor
    from .scanmatch import POSE_SOURCES
    from .stream import VELOCITY_SOURCES
    model_types = (*MODEL_TYPES, *STUDENT_TYPES, *BASELINE_TYPES)
    if c["model_type"] not in model_types:
        raise StartupError(f"parameter model_type={c['model_type']!r}: expected one of {', '.join(model_types)}")
    if c["engine"] not in ("auto", *ENGINES):
        raise StartupError(f"parameter engine={c['engine']!r}: expected one of auto, {', '.join(ENGINES)}")
    if c.get("velocity_source", "twist") not in VELOCITY_SOURCES:
        raise StartupError(f"parameter velocity_source={c['velocity_source']!r}: expected one of "
                           f"{', '.join(VELOCITY_SOURCES)}")
    if c.get("pose_source", "auto") not in POSE_SOURCES:
        raise StartupError(f"parameter pose_source={c['pose_source']!r}: expected one of {', '.join(POSE_SOURCES)}")
    cuda = torch.cuda.is_available() if cuda_available is None else cuda_available
    dev, prec, note = choose_device(c["device"], c["precision"], cuda, c["engine"])
    engine = c["engine"]
    if engine == "auto":
        engine, why = auto_engine(dev, prec, c["model_type"])
        note = f"{note}; engine {why}"
    path = c["model_path"] or str(packaged_model(c["model_type"]))
    with warnings.catch_warnings():   # torch's unpickler warns about some corrupt files: the error says it
        warnings.simplefilter("ignore")
        model, card = load_model(path, expected_type=c["model_type"])
    note_ps = pose_source_mismatch(card, c.get("pose_source", "auto"), path)
    if note_ps:
        warn(note_ps)
    trained = getattr(model.cfg, "history", c["history"])
    if trained != c["history"]:
        warn(f"parameter history={c['history']} but {path} was trained with history={trained}")
    mount = sensor_mount(c["sensor_mount"], c["sensor_upside_down"])
    try:
        predictor = Predictor(model, DEFAULT_GRID, history=c["history"], dt=c["dt"], device=dev, precision=prec,
                              compile=c["compile"], engine=engine)
        if engine != "torch":   # export + compile the fused rollout graph now, not on the first scan
            predictor.warm_up(c["horizon"], c["num_samples"])
    except EngineError as e:   # unknown / unusable engine, missing package: one line
        raise StartupError(f"parameter engine={c['engine']!r}: {e}") from None
    costmap_cfg = None
    if c["publish_costmap"]:
        from ..planner.costmap import CostmapConfig, check_mode
        try:
            check_mode(c["costmap_mode"])
            if c["costmap_mode"] == "dwa":
                raise ValueError("costmap_mode must be dwa_p or dwa_pu (dwa has no prediction)")
            costmap_cfg = CostmapConfig.from_dict({"resolution": c["costmap_resolution"],
                                                   **{k: c[k] for k in COSTMAP_KEYS}})
        except ValueError as e:
            raise StartupError(f"prediction/costmap parameters: {e}") from None
    if c["compile"] and not predictor.compiled:
        warn(f"parameter compile=true but the gates are not compiled, running eager: {predictor.compile_error}")
    return Prepared(predictor, card, path, costmap_cfg,
                    f"{dev} {prec}{'' if engine == 'torch' else ' ' + engine}"
                    f"{' compiled' if predictor.compiled else ''} ({note})", mount)
