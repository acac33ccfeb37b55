"""Helpers both ROS nodes share: start-up errors, read-only parameters with descriptors, stamps,
log throttling. rclpy is imported only inside the functions that need it."""
from __future__ import annotations

import math
import time
from collections import Counter

from ..core.runtime import StartupError  # noqa: F401 (plain exception, shared with the ROS-free runtime)
from ..core.stream import stamp_to_ns  # noqa: F401 (re-exported: the nodes' stamp arithmetic is the core's)


def ns_to_stamp(ns: int):
    """Integer nanoseconds -> builtin_interfaces/Time."""
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_seconds(stamp) -> float:
    """builtin_interfaces/Time -> float seconds, by the core's arithmetic (``core.stream.stamp_to_ns``)."""
    return stamp_to_ns(stamp) * 1e-9


def int_range(lo: int, hi: int) -> dict:
    """ParameterDescriptor fields for an integer range [lo, hi]."""
    from rcl_interfaces.msg import IntegerRange
    return {"integer_range": [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]}


def float_range(lo: float, hi: float) -> dict:
    """ParameterDescriptor fields for a floating-point range [lo, hi]."""
    from rcl_interfaces.msg import FloatingPointRange
    return {"floating_point_range": [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]}


def declare_read_only(node, spec) -> dict:
    """Declare ``spec`` = [(name, default, description, descriptor fields)] as read-only parameters
    of ``node``; -> {name: value}. A value of the wrong type or outside its range raises
    StartupError naming the parameter (one line)."""
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    out = {}
    for name, default, text, extra in spec:
        desc = ParameterDescriptor(description=text, read_only=True, **extra)
        try:
            out[name] = node.declare_parameter(name, default, desc).value
        except (InvalidParameterTypeException, InvalidParameterValueException) as e:
            raise StartupError(f"parameter {name}: {' '.join(str(e).split())}") from None
    return out


class Throttle:
    """At most one log line per key and ``period`` seconds; counts the lines it held back."""

    def __init__(self, period: float = 5.0):
        self.period = period
        self._last: dict[str, float] = {}
        self._held: Counter = Counter()

    def __call__(self, key: str) -> tuple[bool, int]:
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) >= self.period:
            self._last[key] = now
            held, self._held[key] = self._held[key], 0
            return True, held
        self._held[key] += 1
        return False, 0


def _shut_down_soon(rclpy, context, wait: float = 2.0) -> bool:
    """Whether ``context`` (None: the default) is shut down, or goes down within ``wait`` s. After a
    SIGINT rclpy shuts contexts down from a helper thread, so right after the KeyboardInterrupt (or an
    error it caused) the context may still read as up: which comes first varies from run to run
    (test_node_common.py; docs/experiments/sigint_context.py measured it down within 0.2 ms)."""
    deadline = time.monotonic() + wait
    while rclpy.ok(context=context):
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    return True


def run_node(make_node, node_name: str, args=None, fatal=(StartupError,), on_stop=None) -> int:
    """``main()`` of a node executable: init, build the node (an exception in ``fatal`` -> one FATAL
    line, exit code 1), spin a SingleThreadedExecutor until SIGINT / external shutdown (exit 0),
    then ``on_stop(node)`` (e.g. leave the robot stopped; its errors are ignored) and a clean
    shutdown. A SIGINT during start-up exits 0; any other start-up exception is a bug and keeps its
    traceback."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=args)
    try:
        node = make_node()
    except fatal as e:
        rclpy.logging.get_logger(node_name).fatal(f"cannot start: {e}")
        rclpy.try_shutdown()
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        rclpy.try_shutdown()
        return 0
    except Exception:
        if _shut_down_soon(rclpy, None):    # SIGINT during start-up shut the context down under us
            return 0
        raise
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # A SIGINT that lands in a take() or publish() in flight fails inside rclpy with an
        # unrelated-looking error (seen in CI: pybind11 "Unable to convert call argument" when the
        # KeyboardInterrupt hit a message's conversion). A clean stop if the context goes down
        # soon after; with the context still up it is a bug.
        if not _shut_down_soon(rclpy, node.context):
            raise
    finally:
        if on_stop is not None:
            try:
                on_stop(node)
            except Exception:  # noqa: BLE001 - shutting down: best effort
                pass
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def occupancy_grid_msg(g, frame_id: str, stamp, load_time_ns: int | None = None) -> "nav_msgs.msg.OccupancyGrid":  # noqa: F821
    """A core ``GridMessage`` -> nav_msgs/OccupancyGrid in ``frame_id``; ``stamp``: builtin_interfaces
    Time or integer nanoseconds. The origin's yaw becomes its quaternion (0 -> identity).
    ``info.map_load_time`` is the stamp, or ``load_time_ns`` (a predicted step: the time it predicts)."""
    import array

    import numpy as np
    from nav_msgs.msg import OccupancyGrid

    from ..core.transforms import yaw_to_quaternion
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_stamp(stamp) if isinstance(stamp, int) else stamp
    msg.info.map_load_time = msg.header.stamp if load_time_ns is None else ns_to_stamp(load_time_ns)
    msg.info.resolution = float(g.resolution)
    msg.info.width, msg.info.height = int(g.width), int(g.height)
    msg.info.origin.position.x, msg.info.origin.position.y = float(g.origin_x), float(g.origin_y)
    o = msg.info.origin.orientation
    o.x, o.y, o.z, o.w = yaw_to_quaternion(g.origin_yaw)
    msg.data = array.array("b", np.asarray(g.data).astype(np.int8).tobytes())
    return msg


def diagnostic_msg(name: str, hardware_id: str, ok: bool, message: str, values: dict, stamp):
    """One diagnostic_msgs/DiagnosticArray holding one status: OK or WARN, its key/values as strings."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    st = DiagnosticStatus(name=name, hardware_id=hardware_id, message=message,
                          level=DiagnosticStatus.OK if ok else DiagnosticStatus.WARN)
    st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    msg = DiagnosticArray(status=[st])
    msg.header.stamp = stamp
    return msg


def step_topic(k: int, kind: str) -> str:
    """The predictor's per-step grid topic (``publish_steps``): step k = 1..horizon, kind mean | std."""
    return f"prediction/step_{int(k)}/{kind}"


def step_times(stamp: float, load_times, dt: float, rtol: float = 0.05):
    """Times [s] that the predictor's step grids k = 1..K predict, and whether they agree with ``dt``.

    ``load_times``: each step's ``info.map_load_time`` [s], which the predictor sets to stamp + k x its dt. A publisher
    that leaves it at the stamp (or unset) gets stamp + k ``dt`` (and True). Agreement: every spacing within ``rtol``."""
    import numpy as np
    k = np.arange(1, len(load_times) + 1)
    times = np.asarray(load_times, dtype=np.float64)
    if not np.all(times > stamp):
        return stamp + k * dt, True
    return times, bool(np.allclose(np.diff(np.r_[stamp, times]), dt, rtol=rtol, atol=1e-3))


def grid_from_msg(msg):
    """nav_msgs/OccupancyGrid -> core ``GridMessage`` (origin yaw from its quaternion); ValueError, one line,
    for an empty grid, a data length that is not width x height, or a resolution that is not > 0."""
    import numpy as np

    from ..core.occgrid import GridMessage
    from ..core.transforms import quaternion_to_yaw
    info = msg.info
    w, h = int(info.width), int(info.height)
    if w * h == 0 or len(msg.data) != w * h or not info.resolution > 0:
        raise ValueError(f"OccupancyGrid {w} x {h} with {len(msg.data)} values and resolution {info.resolution} rejected")
    o = info.origin
    data = (np.frombuffer(bytes(msg.data), dtype=np.int8) if isinstance(msg.data, (bytes, bytearray))
            else np.asarray(msg.data, dtype=np.int8))
    return GridMessage(width=w, height=h, resolution=float(info.resolution), origin_x=float(o.position.x),
                       origin_y=float(o.position.y),
                       origin_yaw=quaternion_to_yaw(o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w),
                       data=data)
