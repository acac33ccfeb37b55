"""Scan-matched odometry: each frame's odometry pose corrected by laying its scan on the last frames' scans.

Why (issue 11, session 22, ``docs/experiments/odom_registration.py``): a skid-steer rover's wheel odometry is
off by 1-3 degrees of heading per 0.1 s frame while it turns. The pipeline puts the ten history scans, the
local map m and the ground truth into one frame with those poses, so every one of them is smeared by several
degrees on such a robot, and a model trained where odometry is good sees a history that does not line up.
Correcting the odometry with the lidar itself is what a mobile robot's localisation stack does; this is the
smallest version of it that needs no map and no extra package.

For each new frame k (its scan and its odometry pose), :class:`ScanOdometry`:

1. predicts its pose from the previous frame's corrected pose and the odometry's own increment:
   ``guess = corrected_{k-1} (+) (odom_{k-1}^-1 (+) odom_k)``;
2. puts the points of the last ``submap_frames`` corrected frames (the reference) into the guessed frame and
   turns them into a distance field (metres to the nearest reference point, truncated at ``truncate``).
   Consecutive returns of one scan closer than ``join_gap`` are joined by a line: a wall seen at a grazing
   angle is a dotted line of returns 10-20 cm apart, whose gaps the search would otherwise lock onto;
3. searches the rigid correction (dtheta, dx, dy) of the guess that minimises the mean field value at
   ``points`` of scan k (evenly spaced over its valid returns within ``max_range - score_margin``; the
   reference reaches ``max_range``, so that a point the older scans could not have seen yet does not pull
   the match backwards, as it would along a corridor), by brute force on a
   coarse grid and then a fine grid around its best cell, all candidates at once (numpy, no loop over beams
   or candidates). A small cost per metre and per radian of correction breaks the ties of a featureless
   corridor towards the odometry;
4. takes the correction unless the scan or the reference has fewer than ``min_points`` points or the best
   correction still lies on the coarse grid's edge after ``coarse_rounds`` grids, each centred on the last
   one's best cell (the odometry is off by more than the search covers, or the match runs away along a
   featureless corridor): then the odometry's increment is kept as it is (:attr:`ScanOdometry.counts` says how
   often, by reason).

The corrected poses live in the odometry frame and drift from it slowly; only their relative poses matter to
the pipeline (a window, its map and its targets are all expressed relative to the window's newest frame).
Deterministic: the same scans and poses in the same order give the same corrected poses (node = replay).
"""
from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from .scan import ScanLayout
from .se2 import compose, from_frame, relative, to_frame

POSE_SOURCES = ("odometry", "scan-match", "auto")


@dataclass(frozen=True)
class MatchConfig:
    submap_frames: int = 3            # corrected frames whose points make the reference
    max_range: float = 6.0            # m: returns further away (or beyond the lidar's range_max) are not used
    score_margin: float = 0.5         # m: scored points lie this much closer than the reference's (see step 3)
    join_gap: float = 0.3             # m: consecutive returns closer than this are joined by a line in the reference
    resolution: float = 0.02          # m: distance-field cell
    truncate: float = 0.1             # m: distance-field ceiling
    points: int = 256                 # points of the new scan that are scored
    min_points: int = 60              # fewer valid points (scan or reference): odometry kept
    coarse_theta_deg: float = 4.0     # coarse grid: +- this, in steps of coarse_theta_step_deg
    coarse_theta_step_deg: float = 0.5
    coarse_xy: float = 0.15           # m: +- this, in steps of coarse_xy_step
    coarse_xy_step: float = 0.025
    coarse_rounds: int = 3            # a best cell on the grid's edge re-centres the grid there, this often in all
    fine_theta_step_deg: float = 0.1  # fine grid: +- one coarse step around the best coarse cell
    fine_xy_step: float = 0.005
    cost_per_m: float = 0.05          # tie-breaking cost of a correction (score units are metres)
    cost_per_rad: float = 0.01
    # pose_source "auto" (:class:`AutoChoice`): judged on this many matched frames of a moving robot ...
    auto_frames: int = 30
    auto_ratio: float = 0.8           # ... scan matching taken if it leaves less than this share of the residual
    auto_motion_m: float = 0.005      # a frame counts as moving if the odometry moved this far since the last one
    auto_motion_deg: float = 0.3      # ... or turned this much

    def __post_init__(self):
        if min(self.submap_frames, self.points, self.min_points, self.coarse_rounds, self.auto_frames) < 1:
            raise ValueError("submap_frames, points, min_points, coarse_rounds and auto_frames must be >= 1")
        for name in ("max_range", "resolution", "truncate", "coarse_theta_deg", "coarse_theta_step_deg",
                     "coarse_xy", "coarse_xy_step", "fine_theta_step_deg", "fine_xy_step", "join_gap"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"scan matching {name} must be a positive number, got {v}")
        if not 0 < self.auto_ratio <= 1:
            raise ValueError(f"scan matching auto_ratio must be in (0, 1], got {self.auto_ratio}")
        if not (self.auto_motion_m >= 0 and self.auto_motion_deg >= 0):
            raise ValueError("scan matching auto_motion_m and auto_motion_deg must be >= 0")
        if not 0 <= self.score_margin < self.max_range:
            raise ValueError(f"scan matching score_margin must be in [0, max_range), got {self.score_margin}")


def robot_points(ranges: np.ndarray, layout: ScanLayout, max_range: float) -> np.ndarray:
    """Valid returns within ``max_range`` of the lidar -> points [K, 2] in the robot (odometry child) frame."""
    r = np.asarray(ranges, dtype=np.float64)
    a0, inc = layout.seen_from_above
    b = a0 + np.arange(layout.num_beams) * inc
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r > 0) & (r >= layout.range_min) & (r <= min(layout.range_max, max_range))
    m = layout.mount
    ang = b[ok] + m.yaw
    return np.stack([m.x + r[ok] * np.cos(ang), m.y + r[ok] * np.sin(ang)], 1)


class DistanceField:
    """Truncated distance (m) to the nearest of some points, on a grid of ``resolution`` cells over the square
    [-half, half]^2 (points outside it are dropped). Only the box around the points (plus ``truncate``) is stored,
    with a border of ``truncate`` cells that every query outside it is clipped onto."""

    def __init__(self, points: np.ndarray, half: float, resolution: float, truncate: float):
        self.half, self.res, self.truncate = float(half), float(resolution), float(truncate)
        n = int(math.ceil(2.0 * self.half / self.res))
        ij = np.floor((points + self.half) / self.res).astype(np.int64)
        ij = ij[((ij >= 0) & (ij < n)).all(1)]
        pad = int(math.ceil(self.truncate / self.res)) + 1
        lo = ij.min(0) - pad if len(ij) else np.zeros(2, dtype=np.int64)
        size = (ij.max(0) + pad + 1 - lo) if len(ij) else np.ones(2, dtype=np.int64)
        free = np.ones(tuple(size), dtype=bool)
        free[ij[:, 0] - lo[0], ij[:, 1] - lo[1]] = False
        field = np.full((size[0] + 2, size[1] + 2), self.truncate)           # + the border
        field[1:-1, 1:-1] = np.minimum(distance_transform_edt(free) * self.res, self.truncate)
        self.values, self.lo, self.shape = field.ravel(), lo, field.shape

    def index(self, v: np.ndarray, axis: int) -> np.ndarray:
        """Coordinates along x (axis 0) or y (1) -> row / column in the bordered field (outside: the border)."""
        k = np.floor((v + self.half) / self.res).astype(np.int64) - self.lo[axis] + 1
        return np.clip(k, 0, self.shape[axis] - 1)


def search(field: DistanceField, q: np.ndarray, theta: np.ndarray, dx: np.ndarray, dy: np.ndarray,
           cfg: MatchConfig) -> np.ndarray:
    """Score of every correction (theta [A], dx [X], dy [Y]) of points q [M, 2] -> [A, X, Y] (lower is better):
    the mean truncated distance of the moved points plus the tie-breaking cost of the correction."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    x = c * q[None, :, 0] - s * q[None, :, 1]                                     # [A, M]
    y = s * q[None, :, 0] + c * q[None, :, 1]
    i = field.index(x[:, None, :] + dx[None, :, None], 0)                         # [A, X, M] rows
    j = field.index(y[:, None, :] + dy[None, :, None], 1)                         # [A, Y, M] columns
    flat = i[:, :, None, :] * field.shape[1] + j[:, None, :, :]                   # [A, X, Y, M]
    cost = (cfg.cost_per_rad * np.abs(theta)[:, None, None]
            + cfg.cost_per_m * np.hypot(dx[None, :, None], dy[None, None, :]))
    return field.values[flat].mean(-1) + cost


@dataclass(frozen=True)
class Match:
    """What one :meth:`ScanOdometry.update` did."""
    pose: np.ndarray           # [3] the frame's corrected pose (odometry frame)
    correction: np.ndarray     # [3] (dx, dy, dtheta) applied to the odometry's guess, in the guessed frame
    status: str                # "first" | "matched" | "few_points" | "at_edge"
    score_before: float = float("nan")   # mean truncated distance (m) at the guess
    score_after: float = float("nan")    # ... after the correction


class ScanOdometry:
    """Corrects a stream of (scan, odometry pose) frames by scan matching (module docstring)."""

    def __init__(self, config: MatchConfig = MatchConfig()):
        self.cfg = config
        c = config
        self._coarse_th = np.deg2rad(_symmetric(c.coarse_theta_deg, c.coarse_theta_step_deg))
        self._coarse_xy = _symmetric(c.coarse_xy, c.coarse_xy_step)
        self._fine_th = np.deg2rad(_symmetric(c.coarse_theta_step_deg, c.fine_theta_step_deg))
        self._fine_xy = _symmetric(c.coarse_xy_step, c.fine_xy_step)
        self.counts: Counter = Counter()
        self.reset()

    def reset(self) -> None:
        """Forget the reference frames (a restarted frame buffer); the next frame keeps its odometry pose."""
        self._submap: deque[np.ndarray] = deque(maxlen=self.cfg.submap_frames)   # points, odometry frame
        self._raw: np.ndarray | None = None
        self._pose: np.ndarray | None = None

    def update(self, ranges, layout: ScanLayout, odom_pose) -> Match:
        """One frame, oldest first: its ranges [N], beam layout and odometry pose [x, y, theta] -> :class:`Match`."""
        cfg = self.cfg
        raw = np.array(odom_pose, dtype=np.float64).reshape(3)          # a copy: the caller may reuse its array
        reach = min(cfg.max_range, layout.range_max)
        pts = robot_points(ranges, layout, reach)
        near = pts[np.hypot(pts[:, 0] - layout.mount.x, pts[:, 1] - layout.mount.y) <= reach - cfg.score_margin]
        if self._pose is None:
            guess, result = raw.copy(), ("first", np.zeros(3), math.nan, math.nan)
        else:
            guess = compose(self._pose, relative(self._raw, raw))
            result = self._match(guess, near)
        status, corr, before, after = result
        pose = compose(guess, np.array([corr[0], corr[1], corr[2]])) if status == "matched" else guess
        self.counts[status] += 1
        self._raw, self._pose = raw, pose
        if len(pts):
            self._submap.append(from_frame(pose, _join(pts, cfg.join_gap, 0.5 * cfg.resolution)))
        return Match(pose, corr if status == "matched" else np.zeros(3), status, before, after)

    def _match(self, guess: np.ndarray, pts: np.ndarray):
        """pts [K, 2]: the new scan's points to score (robot frame)."""
        cfg = self.cfg
        ref = np.concatenate(list(self._submap)) if self._submap else np.zeros((0, 2))
        if len(pts) < cfg.min_points or len(ref) < cfg.min_points:
            return "few_points", np.zeros(3), math.nan, math.nan
        field = DistanceField(to_frame(guess, ref), cfg.max_range + cfg.coarse_xy + cfg.truncate,
                              cfg.resolution, cfg.truncate)
        q = pts[_even(len(pts), cfg.points)]
        th, xy = self._coarse_th, self._coarse_xy
        c_th = c_x = c_y = 0.0                                                        # the grid's centre
        for round_ in range(cfg.coarse_rounds):
            coarse = search(field, q, c_th + th, c_x + xy, c_y + xy, cfg)              # [A, X, Y]
            a, i, j = np.unravel_index(int(coarse.argmin()), coarse.shape)
            if round_ == 0:
                before = float(coarse[len(th) // 2, len(xy) // 2, len(xy) // 2])
            c_th, c_x, c_y = c_th + th[a], c_x + xy[i], c_y + xy[j]
            if not (a in (0, len(th) - 1) or i in (0, len(xy) - 1) or j in (0, len(xy) - 1)):
                break
        else:                                                                         # still on the edge
            return "at_edge", np.zeros(3), before, float(coarse.min())
        th2, x2, y2 = c_th + self._fine_th, c_x + self._fine_xy, c_y + self._fine_xy
        fine = search(field, q, th2, x2, y2, cfg)
        a, i, j = np.unravel_index(int(fine.argmin()), fine.shape)
        return "matched", np.array([x2[i], y2[j], th2[a]]), before, float(fine.min())


class AutoChoice:
    """``pose_source="auto"``: does this stream's odometry need scan matching? Judged once per stream.

    While undecided, the frames keep their odometry poses and :class:`ScanOdometry` runs beside them. Each matched
    frame of a moving robot (the odometry moved ``auto_motion_m`` or turned ``auto_motion_deg`` since the previous
    frame: a standing robot's odometry is trivially right) gives the share of the guess's residual that the
    correction leaves, ``score_after / score_before`` (mean truncated distance of the new scan's points to the last
    frames', after and before the correction). After ``auto_frames`` such frames the median share decides: below
    ``auto_ratio``, the odometry misregisters the scans and ``"scan-match"`` is taken; else ``"odometry"``.
    Measured (docs/results.md, session 29; docs/experiments/auto_pose_share.py): 0.51 / 0.42 on the shipped rover's
    bags (wheel odometry that slips), 0.22-0.63 on the simulated skid-rover fitted to it, 0.97 on the simulated
    Jackal demo bag, 0.72-0.98 on the simulator's other robots (25 of their 27 episodes in the sensor matrix and all
    36 of ``sim_urg`` kept the odometry).
    """

    def __init__(self, config: MatchConfig = MatchConfig()):
        self.cfg = config
        self.shares: list[float] = []
        self.before: list[float] = []
        self.after: list[float] = []
        self.choice: str | None = None          # None while undecided

    def observe(self, match: Match, previous_odom, odom_pose) -> str | None:
        """One frame's match and the odometry poses of the previous frame (None: the chain just started) and this
        one -> the choice, returned once when it is made; else None."""
        if self.choice is not None or previous_odom is None or match.status != "matched":
            return None
        c = self.cfg
        step = relative(np.asarray(previous_odom, dtype=np.float64), np.asarray(odom_pose, dtype=np.float64))
        moving = math.hypot(step[0], step[1]) >= c.auto_motion_m or abs(step[2]) >= math.radians(c.auto_motion_deg)
        if not (moving and match.score_before > 0):
            return None
        self.shares.append(match.score_after / match.score_before)
        self.before.append(match.score_before)
        self.after.append(match.score_after)
        if len(self.shares) < c.auto_frames:
            return None
        self.choice = "scan-match" if self.share < c.auto_ratio else "odometry"
        return self.choice

    @property
    def share(self) -> float:
        """Median share of the residual that scan matching leaves (nan before any frame)."""
        return float(np.median(self.shares)) if self.shares else math.nan

    def message(self) -> str:
        """One line: what was measured and chosen."""
        c = self.cfg
        how = ("the odometry misregisters the scans: poses corrected by scan matching from here on (buffer restarted)"
               if self.choice == "scan-match" else "the odometry registers the scans: poses kept, scan matching stopped")
        return (f"pose_source auto: over {len(self.shares)} frames of motion scan matching leaves "
                f"{100 * self.share:.0f} % of the odometry's residual (median {100 * np.median(self.before):.2f} -> "
                f"{100 * np.median(self.after):.2f} cm; threshold {100 * c.auto_ratio:.0f} %): {how}")


def _join(pts: np.ndarray, gap: float, step: float) -> np.ndarray:
    """Points [K, 2] in beam order, plus points every <= ``step`` along each line between consecutive points
    closer than ``gap`` -> [K', 2]."""
    if len(pts) < 2:
        return pts
    a, b = pts[:-1], pts[1:]
    d = np.hypot(*(b - a).T)
    keep = d < gap
    a, b = a[keep], b[keep]
    n = int(math.ceil(gap / step))
    f = (np.arange(1, n) / n)[None, :, None]                                      # [1, n-1, 1]
    fill = a[:, None, :] + f * (b - a)[:, None, :]                                # [P, n-1, 2]
    return np.concatenate([pts, fill.reshape(-1, 2)])


def _symmetric(half: float, step: float) -> np.ndarray:
    """-half .. +half in steps of ``step``, 0 included, symmetric."""
    k = int(round(half / step))
    return np.arange(-k, k + 1) * step


def _even(n: int, k: int) -> np.ndarray:
    """min(n, k) indices spread evenly over 0 .. n-1 (deterministic)."""
    if n <= k:
        return np.arange(n)
    return np.round(np.linspace(0, n - 1, k)).astype(np.int64)
