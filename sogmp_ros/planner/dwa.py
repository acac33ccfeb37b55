"""Dynamic Window Approach (Fox, Burgard, Thrun 1997) for a differential-drive robot (ROS-free numpy).

One planning cycle (``DWAPlanner.plan``), in the spirit of ROS's dwa_local_planner:

1. Dynamic window (Fox et al. eq. 13-14): the velocities reachable within one control period
   ``dt_c`` from the measured (v0, w0) under the acceleration limits, intersected with the speed limits::

       V_d = [max(v_min, v0 - a_v dt_c), min(v_max, v0 + a_v dt_c)] x [max(-w_max, w0 - a_w dt_c), min(w_max, w0 + a_w dt_c)]

   sampled on a ``vx_samples`` x ``vtheta_samples`` lattice (plus w = w0 and w = 0 when in the window).
2. Forward simulation of every sample at constant (v, w) over ``sim_time`` in steps of ``sim_dt``, all
   at once ([K samples, T+1 poses]), on the exact unicycle arc::

       x(t) = x0 + v/w (sin(th0 + w t) - sin th0),  y(t) = y0 - v/w (cos(th0 + w t) - cos th0),  th(t) = th0 + w t

   (straight line when |w| ~ 0).
3. Admissibility: a trajectory is rejected when any of its simulated poses after the current one
   lies on a costmap cell with cost >= 253 (INSCRIBED: the circular footprint touches an observed
   obstacle; LETHAL: the centre is on one). Prediction/uncertainty costs are <= 252 and never reject.
4. Cost of each admissible trajectory (lowest wins)::

       J = w_goal * D(p_T) + w_align * D(p_T + l_f [cos th_T, sin th_T]) + w_path * dist(p_T, path)
           + w_obs * agg_k c(p_k) / 252 + w_speed * (v_max - v) / v_max

   D is the cost-weighted geodesic distance (m) to the local goal through the costmap's free cells
   (cells with cost < 253; an edge of length l between cells of costs c_a, c_b weighs
   l (1 + k (c_a + c_b) / 504), k = ``field_cost_weight``), a wavefront like dwa_local_planner's goal
   map but over costs as the global planner's navigation function is: Dijkstra (scipy.sparse.csgraph)
   on a 16-connected lattice at ``field_stride`` x the costmap resolution, read bilinearly. So "goal
   distance" is path progress around walls and around costly (e.g. predicted) regions -- never
   blocked by them --, the forward point term (l_f = ``forward_point_distance``)
   is the heading term, ``dist(p_T, path)`` keeps the robot near a given global path, ``c`` is the
   combined costmap (obstacle + prediction + uncertainty layers; with ``prediction_timing: matched``
   the pose at time now + s meets the prediction layers of the step nearest to it, costmap.py), ``agg`` is the mean over the poses
   p_1..p_T (``obstacle_score: mean``, the default: time spent in costly space, which keeps a
   gradient inside the wide Gaussian halos of predicted obstacles) or their max (``max``, as
   dwa_local_planner without sum_scores), and the last term prefers speed.
   The local goal is the point of the global path (or the straight line robot -> goal) furthest
   ahead within ``lookahead`` metres of arc length that is still inside the window (less
   ``window_margin``).
5. No admissible trajectory: rotate in place (towards the local goal) at ``recovery_vel_theta`` for at
   most ``recovery_time`` seconds, then stop (zero twist) until an admissible trajectory appears again.
   Within ``xy_goal_tolerance`` of the goal the planner stops (``goal_reached``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..core.se2 import wrap as wrap_angle
from .costmap import INSCRIBED, MAX_NON_OBSTACLE, Costmap


@dataclass(frozen=True)
class DWAConfig:
    """DWA parameters (defaults in config/planner.yaml; Turtlebot2 limits of the paper's setup)."""
    max_vel_x: float = 0.5            # m/s
    min_vel_x: float = 0.0            # m/s (no reversing)
    max_vel_theta: float = 1.0        # rad/s
    acc_lim_x: float = 1.0            # m/s^2
    acc_lim_theta: float = 2.0        # rad/s^2
    control_period: float = 0.1       # s, the dynamic window spans one period (10 Hz loop)
    sim_time: float = 1.5             # s, forward simulation horizon
    sim_dt: float = 0.1               # s, step of the forward simulation
    vx_samples: int = 10
    vtheta_samples: int = 20
    goal_weight: float = 1.0          # per m of geodesic distance from the trajectory end to the local goal
    align_weight: float = 0.6         # per m of geodesic distance from the forward point
    forward_point_distance: float = 0.325  # m (dwa_local_planner's default)
    path_weight: float = 0.2          # per m from the global path (only with a path)
    obstacle_weight: float = 1.5      # times the normalised cost (0..1) along the trajectory
    obstacle_score: str = "mean"      # mean | max of the costs along the trajectory (dwa_local_planner: max)
    speed_weight: float = 0.3         # times (v_max - v) / v_max
    xy_goal_tolerance: float = 0.3    # m
    lookahead: float = 3.5            # m of path arc length to the local goal
    window_margin: float = 0.4        # m, the local goal stays this far inside the costmap window
    field_stride: int = 2             # geodesic field at stride x costmap resolution
    field_cost_weight: float = 2.0    # field edge length x (1 + this x cost / 252): cost-aware progress
    recovery_time: float = 3.0        # s of rotate-in-place recovery before stopping
    recovery_vel_theta: float = 0.6   # rad/s

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "obstacle_score":
                if v not in ("mean", "max"):
                    raise ValueError(f"planner parameter obstacle_score must be mean or max, got {v!r}")
            elif not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"planner parameter {f.name} must be a finite number, got {v!r}")
        if self.max_vel_x <= 0 or self.min_vel_x > self.max_vel_x or self.max_vel_theta <= 0:
            raise ValueError(f"planner needs max_vel_x > 0, min_vel_x <= max_vel_x, max_vel_theta > 0 (got "
                             f"{self.max_vel_x}, {self.min_vel_x}, {self.max_vel_theta})")
        if min(self.acc_lim_x, self.acc_lim_theta, self.control_period, self.sim_time, self.sim_dt) <= 0:
            raise ValueError("planner acc_lim_x, acc_lim_theta, control_period, sim_time, sim_dt must be > 0")
        if self.vx_samples < 1 or self.vtheta_samples < 1 or self.field_stride < 1:
            raise ValueError("planner vx_samples, vtheta_samples and field_stride must be >= 1")

    @classmethod
    def from_dict(cls, d: dict) -> "DWAConfig":
        out = {}
        for f in fields(cls):
            if f.name in d:
                conv = {"int": int, "str": str}.get(f.type if isinstance(f.type, str) else f.type.__name__, float)
                out[f.name] = conv(d[f.name])
        return cls(**out)


@dataclass
class DWAResult:
    """One planning cycle: the command and everything needed to debug it."""
    v: float
    w: float
    status: str                       # ok | goal_reached | recovery | blocked
    samples: np.ndarray               # [K, 2] (v, w)
    trajectories: np.ndarray          # [K, T+1, 3] poses (x, y, theta), index 0 = current pose
    costs: np.ndarray                 # [K] total cost, inf where rejected
    admissible: np.ndarray            # [K] bool
    best: int                         # index of the chosen sample, -1 if none
    local_goal: np.ndarray            # [2]
    terms: dict = field(default_factory=dict)   # name -> [K] cost terms (unweighted)

    @property
    def trajectory(self) -> np.ndarray | None:
        return None if self.best < 0 else self.trajectories[self.best]


# ------------------------------------------------------------------------------------------------ pieces
def dynamic_window(v0: float, w0: float, cfg: DWAConfig) -> tuple[float, float, float, float]:
    """(v_lo, v_hi, w_lo, w_hi): Fox et al.'s V_s ∩ V_d (module docstring)."""
    dt = cfg.control_period
    v_lo = max(cfg.min_vel_x, v0 - cfg.acc_lim_x * dt)
    v_hi = min(cfg.max_vel_x, v0 + cfg.acc_lim_x * dt)
    w_lo = max(-cfg.max_vel_theta, w0 - cfg.acc_lim_theta * dt)
    w_hi = min(cfg.max_vel_theta, w0 + cfg.acc_lim_theta * dt)
    if v_lo > v_hi:      # measured speed outside the limits: the closest limit
        v_lo = v_hi = cfg.max_vel_x if v0 > cfg.max_vel_x else cfg.min_vel_x
    if w_lo > w_hi:
        w_lo = w_hi = cfg.max_vel_theta if w0 > cfg.max_vel_theta else -cfg.max_vel_theta
    return v_lo, v_hi, w_lo, w_hi


def sample_window(v0: float, w0: float, cfg: DWAConfig) -> np.ndarray:
    """(v, w) samples [K, 2] on the window lattice (+ w0 and 0 when inside it)."""
    v_lo, v_hi, w_lo, w_hi = dynamic_window(v0, w0, cfg)
    vs = np.unique(np.linspace(v_lo, v_hi, cfg.vx_samples))
    ws = np.linspace(w_lo, w_hi, cfg.vtheta_samples)
    extra = [x for x in (w0, 0.0) if w_lo <= x <= w_hi]
    ws = np.unique(np.concatenate([ws, extra]))
    vv, ww = np.meshgrid(vs, ws, indexing="ij")
    return np.stack([vv.ravel(), ww.ravel()], axis=1)


def rollout(pose, samples: np.ndarray, sim_time: float, sim_dt: float) -> np.ndarray:
    """Exact constant-(v, w) arcs from ``pose`` [3] for samples [K, 2] -> poses [K, T+1, 3]."""
    x0, y0, th0 = (float(p) for p in pose)
    steps = max(1, int(math.ceil(sim_time / sim_dt - 1e-9)))
    t = np.minimum(np.arange(steps + 1) * sim_dt, sim_time)[None, :]          # [1, T+1]
    v, w = samples[:, 0:1], samples[:, 1:2]                                   # [K, 1]
    th = th0 + w * t
    small = np.abs(w) < 1e-6
    w_safe = np.where(small, 1.0, w)
    x_arc = x0 + v / w_safe * (np.sin(th) - math.sin(th0))
    y_arc = y0 - v / w_safe * (np.cos(th) - math.cos(th0))
    x_lin = x0 + v * t * math.cos(th0)
    y_lin = y0 + v * t * math.sin(th0)
    x = np.where(small, x_lin, x_arc)
    y = np.where(small, y_lin, y_arc)
    return np.stack([x, y, wrap_angle(th)], axis=-1)


def densify(path: np.ndarray, step: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Polyline [P, 2] -> points [M, 2] every ~``step`` m and their arc lengths [M]."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(path) == 1:
        return path.copy(), np.zeros(1)
    seg = np.diff(path, axis=0)
    seglen = np.hypot(seg[:, 0], seg[:, 1])
    s_nodes = np.concatenate([[0.0], np.cumsum(seglen)])
    total = s_nodes[-1]
    s = np.linspace(0.0, total, max(2, int(math.ceil(total / step)) + 1))
    x = np.interp(s, s_nodes, path[:, 0])
    y = np.interp(s, s_nodes, path[:, 1])
    return np.stack([x, y], axis=1), s


def point_polyline_distance(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance from points [K, 2] to a polyline [P, 2] -> [K] (vectorised over K x segments)."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(path) == 1:
        return np.hypot(points[:, 0] - path[0, 0], points[:, 1] - path[0, 1])
    a, b = path[None, :-1], path[None, 1:]
    e = b - a
    ee = np.maximum(np.sum(e * e, -1), 1e-12)
    u = np.clip(np.sum((points[:, None] - a) * e, -1) / ee, 0.0, 1.0)
    c = a + u[..., None] * e
    return np.hypot(points[:, None, 0] - c[..., 0], points[:, None, 1] - c[..., 1]).min(axis=1)


_OFFSETS = np.array([(0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1)])  # 16-connected (undirected)


def goal_field(costmap: Costmap, goal_xy, stride: int = 2, cost_weight: float = 0.0
               ) -> tuple[np.ndarray, float, float, float]:
    """Cost-weighted geodesic distance (m) to ``goal_xy`` through free cells (cost < 253), on a grid
    ``stride`` times coarser than the costmap -> (field [m, m] (inf: unreachable/blocked), origin_x,
    origin_y, resolution).

    Edge a-b has weight ``|a - b| (1 + cost_weight (c_a + c_b) / (2 * 252))`` (a navigation function
    over the costmap, as a global planner on the same costmap would compute: NavFn-like), where c is
    the coarse cell's highest non-blocking cost. A coarse cell is blocked only if all its fine cells
    are (optimistic; trajectories are checked on the fine map). A blocked goal cell is replaced by its
    nearest free cell (plus that distance).
    """
    blocked_f = costmap.cost >= INSCRIBED
    n0, n1 = blocked_f.shape
    m0, m1 = n0 // stride, n1 // stride
    blocked = blocked_f[:m0 * stride, :m1 * stride].reshape(m0, stride, m1, stride).all(axis=(1, 3))
    fine = np.where(blocked_f, 0, costmap.cost).astype(np.float64)
    cost = fine[:m0 * stride, :m1 * stride].reshape(m0, stride, m1, stride).max(axis=(1, 3)) / MAX_NON_OBSTACLE
    res = costmap.resolution * stride
    ox, oy = costmap.origin_x, costmap.origin_y
    gi = int(np.clip(math.floor((goal_xy[0] - ox) / res), 0, m0 - 1))
    gj = int(np.clip(math.floor((goal_xy[1] - oy) / res), 0, m1 - 1))
    extra = 0.0
    if blocked.all():
        return np.full((m0, m1), np.inf), ox, oy, res
    if blocked[gi, gj]:
        dist, (ii, jj) = ndimage.distance_transform_edt(blocked, return_indices=True)
        extra = float(dist[gi, gj]) * res
        gi, gj = int(ii[gi, gj]), int(jj[gi, gj])
    idx = np.arange(m0 * m1).reshape(m0, m1)
    free = ~blocked
    rows, cols, wts = [], [], []
    for di, dj in _OFFSETS:
        a0, a1 = slice(0, m0 - di), slice(max(0, -dj), m1 - max(0, dj))
        b0, b1 = slice(di, m0), slice(max(0, dj), m1 - max(0, -dj))
        ok = free[a0, a1] & free[b0, b1]
        rows.append(idx[a0, a1][ok])
        cols.append(idx[b0, b1][ok])
        c_ab = 0.5 * (cost[a0, a1][ok] + cost[b0, b1][ok])
        wts.append(math.hypot(di, dj) * res * (1.0 + cost_weight * c_ab))
    g = csr_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(m0 * m1, m0 * m1))
    d = dijkstra(g, directed=False, indices=int(idx[gi, gj])).reshape(m0, m1) + extra
    d[blocked] = np.inf
    return d, ox, oy, res


def sample_field(field_, ox: float, oy: float, res: float, x: np.ndarray, y: np.ndarray,
                 goal_xy, unreachable_penalty: float = 10.0) -> np.ndarray:
    """Bilinear lookup of a goal field at world points; unreachable/blocked cells read as the
    Euclidean distance to the goal + ``unreachable_penalty`` (a ranking still exists off the field)."""
    gx, gy = np.meshgrid(ox + (np.arange(field_.shape[0]) + 0.5) * res, oy + (np.arange(field_.shape[1]) + 0.5) * res,
                         indexing="ij")
    filled = np.where(np.isfinite(field_), field_, np.hypot(gx - goal_xy[0], gy - goal_xy[1]) + unreachable_penalty)
    fi = (np.asarray(x) - ox) / res - 0.5
    fj = (np.asarray(y) - oy) / res - 0.5
    out = ndimage.map_coordinates(filled, [fi.ravel(), fj.ravel()], order=1, mode="nearest")
    return out.reshape(np.shape(x))


# ------------------------------------------------------------------------------------------------ planner
class DWAPlanner:
    """Stateful DWA: keeps the progress along the global path and the recovery timer."""

    def __init__(self, cfg: DWAConfig = DWAConfig()):
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        """Forget the path progress and the recovery state (call on a new goal)."""
        self._path_key = None
        self._path_pts = None
        self._path_s = None
        self._s_done = 0.0
        self._blocked_since = None

    def _set_path(self, path: np.ndarray) -> None:
        key = np.asarray(path, dtype=np.float64).tobytes()
        if key != self._path_key:
            self._path_key = key
            self._path_pts, self._path_s = densify(path)
            self._s_done = 0.0

    def local_goal(self, xy: np.ndarray, costmap: Costmap) -> np.ndarray:
        """The point of the current path furthest ahead within ``lookahead`` arc length and inside the
        window (less ``window_margin``), searching forward from the progress made so far."""
        pts, s = self._path_pts, self._path_s
        near = (s >= self._s_done - 0.5) & (s <= self._s_done + self.cfg.lookahead)
        cand = np.flatnonzero(near)
        d = np.hypot(pts[cand, 0] - xy[0], pts[cand, 1] - xy[1])
        k = int(cand[np.argmin(d)])
        self._s_done = max(self._s_done, float(s[k]))
        n0, n1 = costmap.shape
        m = self.cfg.window_margin
        lo_x, hi_x = costmap.origin_x + m, costmap.origin_x + n0 * costmap.resolution - m
        lo_y, hi_y = costmap.origin_y + m, costmap.origin_y + n1 * costmap.resolution - m
        ahead = np.arange(k, len(s))
        ok = ((s[ahead] <= s[k] + self.cfg.lookahead) & (pts[ahead, 0] >= lo_x) & (pts[ahead, 0] <= hi_x)
              & (pts[ahead, 1] >= lo_y) & (pts[ahead, 1] <= hi_y))
        stop = np.flatnonzero(~ok)                     # first point ahead that leaves the window / lookahead
        if not len(stop):
            return pts[ahead[-1]].copy()
        return pts[ahead[max(stop[0] - 1, 0)]].copy()

    def plan(self, pose, velocity, costmap: Costmap, goal, now: float, path: np.ndarray | None = None) -> DWAResult:
        """One cycle: pose [x, y, theta] and measured velocity [v, w] (odometry), the costmap, the goal
        [x, y] (odometry frame), the time ``now`` (s, any clock) and an optional global path [P, 2]
        ending at the goal (None: the straight line from the robot to the goal)."""
        cfg = self.cfg
        pose = np.asarray(pose, dtype=np.float64)
        goal = np.asarray(goal, dtype=np.float64)[:2]
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(goal))):
            raise ValueError(f"planner got a non-finite pose {pose.tolist()} or goal {goal.tolist()}")
        v0, w0 = (float(u) for u in velocity)
        samples = sample_window(v0, w0, cfg)
        trajs = rollout(pose, samples, cfg.sim_time, cfg.sim_dt)                  # [K, T+1, 3]
        empty = dict(samples=samples, trajectories=trajs, costs=np.full(len(samples), np.inf),
                     admissible=np.zeros(len(samples), bool), best=-1)
        if math.hypot(goal[0] - pose[0], goal[1] - pose[1]) < cfg.xy_goal_tolerance:
            self._blocked_since = None
            return DWAResult(0.0, 0.0, "goal_reached", local_goal=goal.copy(), **empty)

        if path is None:
            self._path_key = None
            self._path_pts, self._path_s = densify(np.stack([pose[:2], goal]))
            self._s_done = 0.0
        else:
            self._set_path(path)
        lg = self.local_goal(pose[:2], costmap)

        t_pose = now + np.minimum(np.arange(1, trajs.shape[1]) * cfg.sim_dt, cfg.sim_time)      # [T] s
        c = costmap.trajectory_cost(trajs[:, 1:, 0], trajs[:, 1:, 1], t_pose).astype(np.float64)   # [K, T]
        admissible = ~(c >= INSCRIBED).any(axis=1)
        field_, fox, foy, fres = goal_field(costmap, lg, cfg.field_stride, cfg.field_cost_weight)
        end = trajs[:, -1]
        d_end = sample_field(field_, fox, foy, fres, end[:, 0], end[:, 1], lg)
        fx = end[:, 0] + cfg.forward_point_distance * np.cos(end[:, 2])
        fy = end[:, 1] + cfg.forward_point_distance * np.sin(end[:, 2])
        d_fwd = sample_field(field_, fox, foy, fres, fx, fy, lg)
        d_path = point_polyline_distance(end[:, :2], path) if path is not None else np.zeros(len(samples))
        obst = (c.mean(axis=1) if cfg.obstacle_score == "mean" else c.max(axis=1)) / MAX_NON_OBSTACLE
        speed = (cfg.max_vel_x - samples[:, 0]) / cfg.max_vel_x
        total = (cfg.goal_weight * d_end + cfg.align_weight * d_fwd + cfg.path_weight * d_path
                 + cfg.obstacle_weight * obst + cfg.speed_weight * speed)
        costs = np.where(admissible, total, np.inf)
        terms = {"goal": d_end, "align": d_fwd, "path": d_path, "obstacle": obst, "speed": speed}
        if admissible.any():
            best = int(np.argmin(costs))
            self._blocked_since = None
            return DWAResult(float(samples[best, 0]), float(samples[best, 1]), "ok", samples, trajs, costs,
                             admissible, best, lg, terms)
        # no admissible trajectory: bounded rotate-in-place recovery, then stop
        if self._blocked_since is None:
            self._blocked_since = now
        if now - self._blocked_since < cfg.recovery_time:
            bearing = float(wrap_angle(math.atan2(lg[1] - pose[1], lg[0] - pose[0]) - pose[2]))
            w = cfg.recovery_vel_theta if bearing >= 0 else -cfg.recovery_vel_theta
            return DWAResult(0.0, w, "recovery", samples, trajs, costs, admissible, -1, lg, terms)
        return DWAResult(0.0, 0.0, "blocked", samples, trajs, costs, admissible, -1, lg, terms)
