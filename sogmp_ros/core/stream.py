"""Live (or replayed) scan + odometry streams -> the model's window of ``history`` frames at ``dt``.

ROS-free and deterministic: every decision depends only on the order of the calls and on the
stamps they carry, never on the wall clock, so the ``predictor`` node and ``sogmp replay`` build the
same windows from the same messages.

A frame is one scan paired with the robot's odometry pose [x, y, theta] and velocity [v, w]
(robot frame, paper section 2.3) at the scan's stamp. The rules, in the order they are applied:

* **Time backwards.** A stamp earlier than the newest one of its own stream by more than
  ``time_jump`` (a bag that loops, a simulator restarted) clears everything (frames, waiting scans,
  odometry) and says so (``time_backwards``). A smaller step back is an out-of-order message and is
  skipped (``scan_out_of_order`` / ``odom_out_of_order``).
* **Layout change.** A scan whose beam layout differs from the buffered frames' restarts the frame
  buffer with it (``layout_changed``); any beam count or field of view is accepted.
* **Resampling to dt by stamp.** A scan is taken when ``stamp >= last_taken + dt - tolerance``;
  others are ``decimated`` (not a warning). The tolerance adapts to the lidar's measured scan
  period (the median of the last ``period_window`` intervals between consecutive scans, taken or
  not; ``dt`` until two scans were seen): ``dt / 2`` for a lidar slower than ``1 / (0.75 dt)``
  (13.3 Hz at dt = 0.1 s), else half the period. So a 9-11 Hz lidar whose stamps jitter (a real
  log: 56-144 ms around 98 ms) keeps every scan at least ``dt / 2`` after the last frame (>= 99 %
  of the scans of the shipped real bags), while a 20, 30 or 40 Hz lidar is thinned to the one scan
  per ``dt`` slot nearest to ``dt`` after the last frame (threshold 75 / 83 / 87.5 ms: exactly every
  2nd / 3rd / 4th scan). A fixed ``tolerance`` (seconds) can be passed instead. A 13-20 Hz lidar
  cannot be put on a 10 Hz grid exactly: its frames alternate between one and two periods apart.
* **Odometry pairing.** Odometry may arrive after the scan it brackets (separate drivers, DDS).
  A taken scan therefore waits until odometry at or after its stamp exists and is then paired by
  interpolation between the two samples around it: linear in x, y, v, w and along the shortest arc
  in yaw (eq. ``theta = theta_0 + a * wrap(theta_1 - theta_0)``, ``a = (t - t_0) / (t_1 - t_0)``).
  Both samples must lie within ``max_odom_gap`` of the scan (else ``odom_stale``).
  A scan that waited for more than ``max_wait`` seconds *of scan stamps* (a newer scan arrived
  with ``stamp > t + max_wait``, or :meth:`FrameBuffer.flush` is called at the end of a bag) is paired
  by constant-velocity extrapolation (eq. 10 over the gap) from the nearest odometry sample if that
  is within ``max_extrapolation`` of the scan; otherwise it is skipped: ``odom_missing`` (no odometry
  at all, or none before the scan) or ``odom_stale``.
* **Gaps.** A frame more than ``max_frame_gap`` after the previous frame (scans lost, odometry
  gone for a while) restarts the buffer with it (``frame_gap``), so a window never spans a hole.
* **Bad odometry.** A sample with a non-finite stamp, pose or twist is skipped (``odom_nan``).
* **Pose source.** ``pose_source="scan-match"`` corrects each accepted frame's odometry pose by laying its
  scan on the last frames' (``core/scanmatch.py``: for wheel odometry that slips, which smears the window by
  degrees per frame); the correction restarts with the buffer. ``"odometry"`` (this class's default; the node,
  replay and extract default to ``"auto"``) keeps the poses as paired. The twist is the odometry's either way. ``FrameBuffer.scan_match_counts`` says how many frames were
  matched and why others kept their odometry increment. ``"auto"`` decides once per stream
  (``core/scanmatch.AutoChoice``): the frames keep their odometry poses while scan matching runs beside them;
  after 30 matched frames of motion, if the correction leaves less than 80 % of the odometry's residual, the
  buffer restarts with matched poses (notice ``auto_scan_match``, a restart like ``frame_gap``), else matching
  stops (``auto_odometry``). ``FrameBuffer.pose_source_used`` says which (None while undecided).

Twist convention: nav_msgs/Odometry's twist is in the child (robot) frame, so ``v = twist.linear.x``.
Some drivers (Spot) publish it in the odometry frame; ``twist_in_odom_frame=True`` rotates
``[vx, vy]`` by the sample's own yaw: ``v = cos(theta) vx + sin(theta) vy``.

* **Twist against poses.** Eq. 10 predicts the future frame from the twist, so a twist that does not
  describe the robot's motion (an odometry source that publishes poses only, with a zero twist; a
  twist in the other frame convention) puts every grid in a wrong frame. Each sample's twist is
  compared with the velocity of the poses themselves (``v_p = (dx cos(theta_m) + dy sin(theta_m)) / dt_p``,
  ``w_p = wrap(theta_1 - theta_0) / dt_p``, from the newest sample at least ``dt`` (less 1 ms) older, ``theta_m``
  the mean heading). When, over the last ``twist_check_window`` seconds (>= 10 samples), the median
  difference exceeds 0.15 m/s + 25 % of the median pose speed (or 0.15 rad/s + 25 % for w), the
  warning ``twist_mismatch`` names the numbers and the likely fix (a zero twist:
  ``velocity_source="poses"``; the other convention: ``twist_in_odom_frame``), again every 10 s
  while it lasts. Real odometry passes easily (the shipped bags' median difference over that span:
  0.001 m/s; docs/experiments/twist_check.py).
  ``velocity_source="poses"`` uses ``(v_p, w_p)`` instead of the twist (zero for a stream's first
  sample), for sources whose twist is missing or wrong.

Every ``add_*`` call returns an :class:`Update` with one :class:`Notice` per thing that happened,
each with a ``code`` (see ``WARNING_CODES``) and a one-line ``message`` naming stamps and limits.
"""
from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .scan import ScanLayout
from .scanmatch import POSE_SOURCES, AutoChoice, MatchConfig, ScanOdometry
from .se2 import compose, extrapolate, relative, wrap

# Notice codes. Informational: the normal flow of a stream.
INFO_CODES = ("accepted", "waiting", "decimated", "auto_odometry", "auto_scan_match")
# Warnings: something was skipped or the buffer restarted.
WARNING_CODES = ("bad_scan", "scan_out_of_order", "time_backwards", "layout_changed", "frame_gap",
                 "odom_missing", "odom_stale", "odom_nan", "odom_out_of_order", "twist_mismatch")
VELOCITY_SOURCES = ("twist", "poses")


@dataclass(frozen=True)
class Notice:
    """One event of :class:`FrameBuffer`: what happened to which message."""
    code: str        # one of INFO_CODES or WARNING_CODES
    source: str      # "scan" | "odom": the stream of the message the notice is about
    stamp: float     # that message's stamp (s)
    message: str     # one human-readable line

    @property
    def warning(self) -> bool:
        return self.code in WARNING_CODES


@dataclass
class Update:
    """What one ``add_scan`` / ``add_odom`` / ``flush`` call did."""
    notices: list[Notice] = field(default_factory=list)

    @property
    def accepted(self) -> int:
        """Frames added to the buffer by this call (a late odometry sample may complete several)."""
        return sum(n.code == "accepted" for n in self.notices)

    @property
    def warnings(self) -> list[Notice]:
        return [n for n in self.notices if n.warning]

    @property
    def reset(self) -> bool:
        return any(n.code in ("time_backwards", "layout_changed", "frame_gap", "auto_scan_match") for n in self.notices)

    def codes(self) -> list[str]:
        return [n.code for n in self.notices]


class _WindowFields(NamedTuple):
    ranges: np.ndarray       # float32 [T, N]
    poses: np.ndarray        # float64 [T, 3] odometry pose at each scan stamp
    velocities: np.ndarray   # float64 [T, 2] [v, w] in the robot frame
    stamps: np.ndarray       # float64 [T] seconds
    layout: ScanLayout


class Window(_WindowFields):
    """The model input of the newest ``history`` frames, oldest first. Unpacks as the 5-tuple
    ``(ranges, poses, velocities, stamps, layout)``; ``stamps_ns`` (int64 [T], the exact stamps
    given to ``add_scan``, else round(stamp * 1e9)) is an attribute, for seeded sampling, and so is
    ``odom_poses`` (float64 [T, 3], the odometry's own poses: ``poses`` unless scan matching corrected them)."""

    def __new__(cls, ranges, poses, velocities, stamps, layout, stamps_ns=None, odom_poses=None):
        self = super().__new__(cls, ranges, poses, velocities, stamps, layout)
        self.stamps_ns = (np.rint(np.asarray(stamps) * 1e9).astype(np.int64) if stamps_ns is None
                          else np.asarray(stamps_ns, dtype=np.int64))
        self.odom_poses = np.asarray(poses if odom_poses is None else odom_poses, dtype=np.float64)
        return self

    def to_odometry_frame(self, pose) -> np.ndarray:
        """A pose [3] in the frame of ``poses`` (e.g. ``Observation.reference``) -> the odometry frame, where
        published grids and the planner live: through the newest frame, whose pose is known in both. The
        identity unless scan matching corrected the poses (core/scanmatch.py: the corrected chain drifts)."""
        pose = np.asarray(pose, dtype=np.float64)
        if np.array_equal(self.odom_poses[-1], np.asarray(self.poses[-1], dtype=np.float64)):
            return pose
        return compose(self.odom_poses[-1], relative(np.asarray(self.poses[-1], dtype=np.float64), pose))


@dataclass
class _Scan:
    stamp: float
    stamp_ns: int
    ranges: np.ndarray  # float32 [N]


@dataclass
class _Frame:
    stamp: float
    stamp_ns: int
    ranges: np.ndarray   # float32 [N]
    pose: np.ndarray     # float64 [3]
    twist: np.ndarray    # float64 [2]
    odom_pose: np.ndarray | None = None   # float64 [3] the odometry's, where scan matching corrected ``pose``


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time (``sec``, ``nanosec``) -> integer nanoseconds. The node, the bag reader, replay
    and extract all take a message's stamp in seconds as ``stamp_to_ns(stamp) * 1e-9``, so they feed
    :class:`FrameBuffer` the same floats to the last bit."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class PoseVelocity:
    """(v, w) of a stream of odometry poses: a backward difference from the newest earlier sample at least ``dt``
    (less 1 ms, so that a stream at exactly 1 / dt does not depend on rounding) before each new one (else the oldest
    one kept). ``update`` returns None with no earlier sample or a gap over ``max_gap``. O(1) per sample: a deque
    keeps the lookback. Used by :class:`FrameBuffer` (``velocity_source="poses"`` and the twist check) and by the
    planner node (its ``velocity_source``)."""

    def __init__(self, dt: float = 0.1, max_gap: float = 0.5):
        self.dt, self.max_gap = float(dt), float(max_gap)
        self._ref: deque[tuple[float, np.ndarray]] = deque()          # (stamp, pose [x, y, theta])

    def reset(self) -> None:
        self._ref.clear()

    def update(self, stamp: float, pose) -> tuple[float, float] | None:
        pose = np.asarray(pose, dtype=np.float64)
        ref = self._ref
        if ref and stamp <= ref[-1][0]:                                 # time went back (bag loop): start again
            ref.clear()
        while len(ref) > 1 and ref[1][0] <= stamp - self.dt + 1e-3:
            ref.popleft()
        ref.append((stamp, pose))
        t0, p0 = ref[0]
        span = stamp - t0
        if not 0.0 < span <= self.max_gap:
            return None
        dth = float(wrap(pose[2] - p0[2]))
        th = p0[2] + 0.5 * dth
        v = ((pose[0] - p0[0]) * math.cos(th) + (pose[1] - p0[1]) * math.sin(th)) / span
        return v, dth / span


class FrameBuffer:
    """Ring buffer of the last ``history`` scan frames sampled at ``dt`` by stamp (module docstring).

    Stamps are float seconds; pass ``stamp_ns`` (int nanoseconds) as well to keep the exact stamp
    for seeded sampling (``seeded_generator(seed, window.stamps_ns[-1])``).
    """

    def __init__(self, history: int = 10, dt: float = 0.1, max_odom_gap: float = 0.5, odom_buffer: float = 2.0,
                 tolerance: float | None = None, max_wait: float = 0.2, max_extrapolation: float = 0.1,
                 max_frame_gap: float | None = None, time_jump: float = 0.5, twist_in_odom_frame: bool = False,
                 max_pending: int = 32, max_odom_samples: int = 4096, period_window: int = 15,
                 velocity_source: str = "twist", twist_check_window: float = 2.0, pose_source: str = "odometry",
                 match_config: MatchConfig | None = None):
        if history < 1:
            raise ValueError(f"history must be >= 1, got {history}")
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        self.history, self.dt = int(history), float(dt)
        self.max_odom_gap = float(max_odom_gap)
        self.odom_buffer = float(odom_buffer)          # seconds of odometry kept behind the newest sample
        self.fixed_tolerance = None if tolerance is None else float(tolerance)   # None: adaptive
        self.max_wait = float(max_wait)
        self.max_extrapolation = float(max_extrapolation)
        self.max_frame_gap = 3.5 * self.dt if max_frame_gap is None else float(max_frame_gap)
        self.time_jump = float(time_jump)
        self.twist_in_odom_frame = bool(twist_in_odom_frame)
        if velocity_source not in VELOCITY_SOURCES:
            raise ValueError(f"velocity_source must be one of {', '.join(VELOCITY_SOURCES)}, got {velocity_source!r}")
        self.velocity_source = velocity_source
        if pose_source not in POSE_SOURCES:
            raise ValueError(f"pose_source must be one of {', '.join(POSE_SOURCES)}, got {pose_source!r}")
        self.pose_source = pose_source
        mc = match_config or MatchConfig()
        self._scan_odometry = ScanOdometry(mc) if pose_source in ("scan-match", "auto") else None
        self._auto = AutoChoice(mc) if pose_source == "auto" else None
        self.twist_check_window = float(twist_check_window)
        # twist check per sample: its stamp, and (|v - v_p|, |w - w_p|, |v_p|, |w_p|, |v_other - v_p|, |v|, |w|)
        self._twist_t: deque[float] = deque()
        self._twist_rows: deque[tuple] = deque()
        self._twist_warned: float | None = None         # stamp of the last twist_mismatch (None: twist agrees)
        self._twist_judged = -math.inf                  # stamp of the last evaluation of the check
        self._pose_velocity = PoseVelocity(self.dt, self.max_odom_gap)   # the poses' own (v, w)
        self.max_pending = int(max_pending)
        self.max_odom_samples = int(max_odom_samples)
        self.counts: Counter = Counter()               # notices by code since construction
        self.frames_accepted = 0                       # frames ever added (monotonic; "new window" test)
        self._frames: deque[_Frame] = deque(maxlen=self.history)
        self._pending: deque[_Scan] = deque()
        self._odom_t: deque[float] = deque()
        self._odom_pose: deque[np.ndarray] = deque()
        self._odom_twist: deque[np.ndarray] = deque()
        self._layout: ScanLayout | None = None
        self._last_scan: float | None = None           # newest scan stamp seen (any scan)
        self._last_taken: float | None = None          # newest scan taken (waiting or in the buffer)
        self._intervals: deque[float] = deque(maxlen=max(int(period_window), 1))   # scan-to-scan (s)

    # ------------------------------------------------------------------ state
    def __len__(self) -> int:
        return len(self._frames)

    @property
    def ready(self) -> bool:
        """True when the buffer holds ``history`` frames."""
        return len(self._frames) == self.history

    @property
    def layout(self) -> ScanLayout | None:
        return self._layout

    @property
    def pending(self) -> int:
        """Scans taken but still waiting for odometry."""
        return len(self._pending)

    @property
    def scan_period(self) -> float | None:
        """Median interval of the last scans (s), None before two scans."""
        return float(np.median(self._intervals)) if self._intervals else None

    @property
    def tolerance(self) -> float:
        """How much earlier than ``last_taken + dt`` a scan may come and still be taken (s)."""
        if self.fixed_tolerance is not None:
            return self.fixed_tolerance
        period = self.scan_period
        return 0.5 * self.dt if period is None or period > 0.75 * self.dt else 0.5 * period

    @property
    def pose_source_used(self) -> str | None:
        """The frames' pose source: ``pose_source``, or with "auto" its choice (None while undecided)."""
        return self.pose_source if self._auto is None else self._auto.choice

    @property
    def pose_source_note(self) -> str | None:
        """With "auto": the line that says what was measured and chosen (None while undecided or without auto)."""
        return None if self._auto is None or self._auto.choice is None else self._auto.message()

    @property
    def scan_match_counts(self) -> dict:
        """Frames by scan-matching outcome (``core/scanmatch.Match.status``); empty with ``pose_source="odometry"``."""
        return {} if self._scan_odometry is None else dict(self._scan_odometry.counts)

    @property
    def odom_samples(self) -> int:
        return len(self._odom_t)

    def reset(self) -> None:
        """Forget frames, waiting scans, odometry and stamps (counters are kept)."""
        self._frames.clear()
        self._pending.clear()
        self._odom_t.clear()
        self._odom_pose.clear()
        self._odom_twist.clear()
        self._twist_t.clear()
        self._twist_rows.clear()
        self._twist_warned = None
        self._twist_judged = -math.inf
        self._pose_velocity.reset()
        self._layout = None
        self._last_scan = self._last_taken = None
        self._intervals.clear()

    def window(self) -> Window | None:
        """The newest ``history`` frames, or None while the buffer is not full."""
        return self.last_frames(self.history) if self.ready else None

    def last_frames(self, k: int) -> Window | None:
        """The newest ``k`` frames (``k <= len(self)``; e.g. the frames one call accepted), full or not."""
        if k < 1 or k > len(self._frames):
            return None
        f = list(self._frames)[-k:]
        return Window(ranges=np.stack([x.ranges for x in f]), poses=np.stack([x.pose for x in f]),
                      velocities=np.stack([x.twist for x in f]), stamps=np.array([x.stamp for x in f]),
                      layout=self._layout, stamps_ns=np.array([x.stamp_ns for x in f], dtype=np.int64),
                      odom_poses=np.stack([x.pose if x.odom_pose is None else x.odom_pose for x in f]))

    # ------------------------------------------------------------------ input
    def _out_of_order(self, up: Update, source: str, stamp: float, newest: float | None) -> bool:
        """Time order of a ``source`` ("scan" | "odom") message against the newest one of its kind.
        A jump back by more than ``time_jump`` (bag loop, restart) resets the buffer and the message
        is taken; a smaller step back is an out-of-order message: True, skip it."""
        if newest is None or stamp > newest:
            return False
        what = "odometry" if source == "odom" else "scan"
        if newest - stamp > self.time_jump:
            self._note(up, "time_backwards", source, stamp,
                       f"{what} time jumped backwards from {newest:.3f} s to {stamp:.3f} s "
                       f"(bag loop or restart?): buffer reset")
            self.reset()
            return False
        self._note(up, f"{source}_out_of_order", source, stamp,
                   f"{what} at t={stamp:.3f} s is not after the newest {'sample' if source == 'odom' else 'scan'} "
                   f"({newest:.3f} s): {'sample' if source == 'odom' else 'scan'} skipped")
        return True

    def add_odom(self, stamp: float, pose, twist) -> Update:
        """One odometry sample: ``pose`` [x, y, theta] in the odometry frame; ``twist`` [v, w] or
        [vx, vy, w] (robot frame, or odometry frame with ``twist_in_odom_frame``)."""
        up = Update()
        stamp = float(stamp)
        pose = np.asarray(pose, dtype=np.float64).reshape(-1)
        twist = np.asarray(twist, dtype=np.float64).reshape(-1)
        if pose.shape != (3,) or twist.shape not in ((2,), (3,)):
            raise ValueError(f"odometry pose must be [x, y, theta] and twist [v, w] or [vx, vy, w]; "
                             f"got shapes {pose.shape} and {twist.shape}")
        if not (math.isfinite(stamp) and np.isfinite(pose).all() and np.isfinite(twist).all()):
            return self._note(up, "odom_nan", "odom", stamp,
                              f"odometry at t={stamp:.3f} s has a non-finite stamp, pose {pose.tolist()} or "
                              f"twist {twist.tolist()}: sample skipped")
        if self._out_of_order(up, "odom", stamp, self._odom_t[-1] if self._odom_t else None):
            return up
        vx, vy, w = (twist[0], 0.0, twist[1]) if twist.shape == (2,) else twist
        v_odom = math.cos(pose[2]) * vx + math.sin(pose[2]) * vy   # odometry-frame velocity -> forward speed
        v, v_other = (v_odom, vx) if self.twist_in_odom_frame else (vx, v_odom)
        pose = pose.copy()
        pose[2] = float(wrap(pose[2]))
        from_poses = self._pose_velocity.update(stamp, pose)
        if self.velocity_source == "poses":
            v, w = from_poses if from_poses is not None else (0.0, 0.0)
        elif from_poses is not None:
            self._check_twist(up, stamp, v, w, v_other, from_poses)
        self._odom_t.append(stamp)
        self._odom_pose.append(pose)
        self._odom_twist.append(np.array([v, w], dtype=np.float64))
        keep_after = stamp - self.odom_buffer
        while len(self._odom_t) > 2 and (self._odom_t[1] <= keep_after or len(self._odom_t) > self.max_odom_samples):
            self._odom_t.popleft()
            self._odom_pose.popleft()
            self._odom_twist.popleft()
        self._resolve(up, final=False)
        return up

    def _check_twist(self, up: Update, stamp: float, v: float, w: float, v_other: float, from_poses) -> None:
        """``twist_mismatch`` when the twist has disagreed with the poses' own velocity (module docstring)."""
        vp, wp = from_poses
        ts, rows = self._twist_t, self._twist_rows
        ts.append(stamp)
        rows.append((abs(v - vp), abs(w - wp), abs(vp), abs(wp), abs(v_other - vp), abs(v), abs(w)))
        while ts and ts[0] < stamp - self.twist_check_window:
            ts.popleft()
            rows.popleft()
        if len(ts) < 10 or stamp - ts[0] < 0.5 * self.twist_check_window or stamp - self._twist_judged < 0.1:
            return                                       # judged at most every 0.1 s, whatever the odometry rate
        self._twist_judged = stamp
        ev, ew, av, aw, eo, tv, tw = np.median(np.asarray(rows), axis=0)
        v_bad, w_bad = ev > 0.15 + 0.25 * av, ew > 0.15 + 0.25 * aw
        if not (v_bad or w_bad):
            self._twist_warned = None
            return
        if self._twist_warned is not None and stamp - self._twist_warned < 10.0:
            return
        self._twist_warned = stamp
        if tv < 0.01 and tw < 0.01:
            fix = "the twist is zero while the poses move: use velocity_source poses (replay / extract: --velocity-source poses)"
        elif v_bad and not w_bad and eo <= 0.15 + 0.25 * av:
            frame = "robot" if self.twist_in_odom_frame else "odometry"
            fix = (f"it matches when read in the {frame} frame: set twist_in_odom_frame "
                   f"{'false' if self.twist_in_odom_frame else 'true'}")
        else:
            fix = "eq. 10 predicts the future frame from it; velocity_source poses uses the poses' velocity instead"
        self._note(up, "twist_mismatch", "odom", stamp,
                   f"odometry twist disagrees with its poses over the last {stamp - ts[0]:.1f} s "
                   f"(median |v - v_poses| {ev:.2f} m/s at {av:.2f} m/s, |w - w_poses| {ew:.2f} rad/s at "
                   f"{aw:.2f} rad/s): {fix}")

    def add_scan(self, stamp: float, ranges, layout: ScanLayout, stamp_ns: int | None = None) -> Update:
        """One scan: ``ranges`` [N] (NaN / inf / negative = no return) with its beam ``layout``."""
        up = Update()
        stamp = float(stamp)
        ranges = np.array(ranges, dtype=np.float32).reshape(-1)
        if not math.isfinite(stamp):
            return self._note(up, "bad_scan", "scan", stamp, f"scan stamp {stamp} is not finite: scan skipped")
        if ranges.shape[0] != layout.num_beams:
            return self._note(up, "bad_scan", "scan", stamp,
                              f"scan at t={stamp:.3f} s has {ranges.shape[0]} ranges but its layout "
                              f"{layout.num_beams} beams: scan skipped")
        if self._out_of_order(up, "scan", stamp, self._last_scan):
            return up
        if self._last_scan is not None:
            self._intervals.append(stamp - self._last_scan)
        self._last_scan = stamp
        if self._layout is not None and layout != self._layout:
            self._note(up, "layout_changed", "scan", stamp,
                       f"scan layout changed at t={stamp:.3f} s ({self._layout.num_beams} beams from "
                       f"{self._layout.angle_min:.3f} rad -> {layout.num_beams} beams from "
                       f"{layout.angle_min:.3f} rad): buffer restarted")
            self._frames.clear()
            self._pending.clear()
            self._intervals.clear()
            self._last_taken = None
        self._layout = layout
        # scans that waited longer than max_wait (in scan time) are paired now or given up
        while self._pending and stamp - self._pending[0].stamp > self.max_wait:
            self._resolve_one(up, final=True)
        self._resolve(up, final=False)
        if self._last_taken is not None and stamp < self._last_taken + self.dt - self.tolerance:
            return self._note(up, "decimated", "scan", stamp,
                              f"scan at t={stamp:.3f} s is {stamp - self._last_taken:.3f} s after the last "
                              f"frame (< dt - tolerance {self.tolerance:.3f} s): decimated")
        ns = int(round(stamp * 1e9)) if stamp_ns is None else int(stamp_ns)
        self._pending.append(_Scan(stamp, ns, ranges))
        self._last_taken = stamp
        while len(self._pending) > self.max_pending:
            self._resolve_one(up, final=True)
        self._resolve(up, final=False)
        if self._pending and self._pending[-1].stamp == stamp:
            self._note(up, "waiting", "scan", stamp,
                       f"scan at t={stamp:.3f} s waits for odometry at or after its stamp")
        return up

    def flush(self) -> Update:
        """Pair (by extrapolation) or give up every waiting scan, e.g. at the end of a bag."""
        up = Update()
        while self._pending:
            self._resolve_one(up, final=True)
        return up

    # ------------------------------------------------------------------ pairing
    def _note(self, up: Update, code: str, source: str, stamp: float, message: str) -> Update:
        up.notices.append(Notice(code, source, stamp, message))
        self.counts[code] += 1
        return up

    def _resolve(self, up: Update, final: bool) -> None:
        """Pair waiting scans, oldest first, while odometry at or after their stamps exists."""
        while self._pending and self._odom_t and self._odom_t[-1] >= self._pending[0].stamp:
            self._resolve_one(up, final)

    def _resolve_one(self, up: Update, final: bool) -> None:
        scan = self._pending.popleft()
        pose, twist, how, why = self._odometry_at(scan.stamp, final)
        if pose is None:
            self._note(up, why[0], "scan", scan.stamp, why[1])
            # the next scan may take this one's place in the 10 Hz sequence
            self._last_taken = self._pending[-1].stamp if self._pending else (
                self._frames[-1].stamp if self._frames else None)
            return
        if self._frames and scan.stamp - self._frames[-1].stamp > self.max_frame_gap:
            self._note(up, "frame_gap", "scan", scan.stamp,
                       f"scan at t={scan.stamp:.3f} s is {scan.stamp - self._frames[-1].stamp:.3f} s after the "
                       f"previous frame (> max_frame_gap {self.max_frame_gap:.3f} s): buffer restarted")
            self._frames.clear()
        odom_pose = None
        auto = self._auto
        if self._scan_odometry is not None and (auto is None or auto.choice != "odometry"):
            if not self._frames:                                 # a (re)started buffer: a new chain of corrections
                self._scan_odometry.reset()
            match = self._scan_odometry.update(scan.ranges, self._layout, pose)
            if auto is not None and auto.choice is None:         # undecided: odometry poses, matching beside them
                choice = auto.observe(match, self._frames[-1].pose if self._frames else None, pose)
                if choice == "scan-match":                       # restart as scan-match does, from this frame
                    self._note(up, "auto_scan_match", "scan", scan.stamp, auto.message())
                    self._frames.clear()
                    self._scan_odometry.reset()
                    match = self._scan_odometry.update(scan.ranges, self._layout, pose)
                elif choice == "odometry":
                    self._note(up, "auto_odometry", "scan", scan.stamp, auto.message())
            if auto is None or auto.choice == "scan-match":
                odom_pose, pose = pose, match.pose
        self._frames.append(_Frame(scan.stamp, scan.stamp_ns, scan.ranges, pose, twist, odom_pose))
        self.frames_accepted += 1
        self._note(up, "accepted", "scan", scan.stamp,
                   f"scan at t={scan.stamp:.3f} s paired with odometry ({how}); {len(self._frames)}/{self.history} frames")

    def _odometry_at(self, t: float, final: bool):
        """-> (pose [3], twist [2], how, None) or (None, None, None, (code, message))."""
        if not self._odom_t:
            return None, None, None, ("odom_missing", f"no odometry received for the scan at t={t:.3f} s: scan skipped")
        ts = np.fromiter(self._odom_t, dtype=np.float64, count=len(self._odom_t))
        k = int(np.searchsorted(ts, t, side="left"))            # first sample with stamp >= t
        if k < len(ts) and ts[k] == t:
            return self._odom_pose[k].copy(), self._odom_twist[k].copy(), "exact", None
        if 0 < k < len(ts):                                      # bracketed: t0 < t < t1
            t0, t1 = ts[k - 1], ts[k]
            if t - t0 > self.max_odom_gap or t1 - t > self.max_odom_gap:
                return None, None, None, ("odom_stale",
                                          f"odometry around the scan at t={t:.3f} s is {t - t0:.3f} s before and "
                                          f"{t1 - t:.3f} s after it (> max_odom_gap {self.max_odom_gap} s): scan skipped")
            a = (t - t0) / (t1 - t0)
            p0, p1 = self._odom_pose[k - 1], self._odom_pose[k]
            pose = np.array([p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1]),
                             float(wrap(p0[2] + a * wrap(p1[2] - p0[2])))])
            twist = self._odom_twist[k - 1] + a * (self._odom_twist[k] - self._odom_twist[k - 1])
            return pose, twist, "interpolated", None
        if k == 0:                                               # every sample is after the scan
            gap = ts[0] - t                                      # (odometry is in order: none earlier will come)
            if gap > self.max_extrapolation:
                return None, None, None, ("odom_missing",
                                          f"no odometry before the scan at t={t:.3f} s (oldest sample is {gap:.3f} s "
                                          f"later, > max_extrapolation {self.max_extrapolation} s): scan skipped")
            p, w = self._odom_pose[0], self._odom_twist[0]
            return extrapolate(p, w, -gap), w.copy(), f"extrapolated back {gap:.3f} s", None
        assert final, "a scan newer than all odometry is paired only once it stops waiting"
        gap = t - ts[-1]                                         # every sample is before the scan
        if gap > self.max_extrapolation:
            return None, None, None, ("odom_stale",
                                      f"newest odometry is {gap:.3f} s older than the scan at t={t:.3f} s "
                                      f"(> max_extrapolation {self.max_extrapolation} s after waiting "
                                      f"{self.max_wait} s): scan skipped")
        p, w = self._odom_pose[-1], self._odom_twist[-1]
        return extrapolate(p, w, gap), w.copy(), f"extrapolated {gap:.3f} s", None
