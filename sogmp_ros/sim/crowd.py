"""Vectorised social force crowd (paper eq. 14, PEDSIM's model and parameters).

Each pedestrian p with position x_p, velocity v_p and desired speed v0_p follows (paper eq. 14)

    F_p = F_p^des + F_p^obs + F_p^per + F_p^rob,

integrated with semi-implicit Euler at step h and PEDSIM's speed cap:
``v <- v + F h; v <- v * min(1, v0 / |v|); x <- x + v h``. The four terms, as in libpedsim
(``Ped::Tagent``) with pedsim_ros' published factors:

- desired force (Helbing & Molnar 1995), towards the current waypoint w_p:
  ``F^des = k_des (v0 e_p - v_p) / tau``, ``e_p = (w_p - x_p) / |w_p - x_p|``; k_des = 1, tau = 0.5 s.
  While a pedestrian waits at a waypoint its desired velocity is 0 (it stands, still pushed by others).
- obstacle force (PEDSIM), from the closest point o_p of the nearest wall segment:
  ``F^obs = k_obs exp(-(|x_p - o_p| - R) / sigma_obs) (x_p - o_p) / |x_p - o_p|``;
  k_obs = 10, sigma_obs = 0.2 m, agent radius R = 0.3 m.
- social force (Moussaid et al. 2009, as in PEDSIM), for every other pedestrian q:
  ``D = lambda (v_p - v_q) + d_pq`` with ``d_pq = (x_q - x_p) / |x_q - x_p|``, ``t = D / |D|``,
  ``n`` = t rotated +90 deg, ``B = gamma |D|``, ``theta`` = signed angle from t to d_pq (+ B eps),
  ``f = -exp(-|x_q - x_p| / B - (n' B theta)^2) t - sign(theta) exp(-|x_q - x_p| / B - (n B theta)^2) n``,
  ``F^per = k_soc sum_q f``; lambda = 2, gamma = 0.35, n = 2, n' = 3, eps = 0.005, k_soc = 5.1.
- robot force: the same interaction with the robot as "q" but a larger factor k_rob = 2 k_soc
  (pedestrians react more strongly to the robot; pedsim_ros treats the robot as an agent).

Waypoints: each pedestrian cycles through a route built from roadmap shortest paths between a few
random points of interest, so the crowd never freezes. On arrival (within 0.5 m) it goes on to the
next waypoint; at a point of interest it first stands, with probability ``wait_prob``, for
U(wait_min, wait_max) s. A pedestrian making no progress for ``stuck_time`` s skips to its next
waypoint. Desired speeds are drawn from N(1.34, 0.26) m/s and clipped to [0.6, 1.9] m/s.

Bodies are hard (ours, not PEDSIM): after each step overlapping pedestrians are pushed apart
(centre distance >= 2 r_body), pushed out of the robot disc and to >= r_body from every wall
(positional projection, one pass per step). With |v| h <= 1.9 m/s * 0.025 s << r_body nobody can
tunnel through a wall. The wall query of that pass is reused by the next step's obstacle force.

Lidar shape (``leg_circles``, the default): two legs of radius 0.07 m at +-0.1 m beside the body
centre that swing along the walking direction (amplitude 0.12 |v| s, capped at 0.15 m so that the
legs stay inside the 0.25 m body disc; the phase advances with the distance walked, 1.4 m per
stride) -- what a knee-height 2D lidar (Turtlebot2's Hokuyo) sees of a walker. ``body_circles``
gives one 0.25 m disc per pedestrian instead (``ped_shape='circle'``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .world import Scenario


@dataclass(frozen=True)
class SocialForceParams:
    """PEDSIM defaults (libpedsim / pedsim_ros) unless noted."""

    relaxation_time: float = 0.5  # tau (s)
    force_desired: float = 1.0  # k_des
    force_obstacle: float = 10.0  # k_obs
    sigma_obstacle: float = 0.2  # m
    force_social: float = 5.1  # k_soc
    force_robot: float = 10.2  # k_rob = 2 k_soc (ours: stronger reaction to the robot)
    agent_radius: float = 0.3  # R in the obstacle force (m)
    lambda_importance: float = 2.0
    gamma: float = 0.35
    n: float = 2.0
    n_prime: float = 3.0
    epsilon: float = 0.005
    speed_mean: float = 1.34  # desired speed ~ N(1.34, 0.26) m/s (Helbing), clipped
    speed_std: float = 0.26
    speed_min: float = 0.6
    speed_max: float = 1.9
    # ours (not PEDSIM): hard bodies, waypoints, waiting, legs
    body_radius: float = 0.25  # m: no two centres closer than 2 r_body, no centre closer than r_body to a wall
    waypoint_radius: float = 0.5  # m
    waypoint_jitter: float = 0.3  # m, per-pedestrian perturbation of route nodes
    route_points: int = 4  # points of interest per cyclic route
    wait_prob: float = 0.3
    wait_min: float = 2.0  # s
    wait_max: float = 10.0  # s
    stuck_time: float = 8.0  # s without 0.5 m progress -> next waypoint
    leg_radius: float = 0.07  # m
    leg_offset: float = 0.10  # m, lateral half distance between legs
    leg_swing: float = 0.15  # m, max swing amplitude (legs stay inside the body disc)
    stride: float = 1.4  # m per gait cycle


class Crowd:
    """N pedestrians in a :class:`~.world.Scenario`; state arrays are [N, ...] float64."""

    def __init__(self, scenario: Scenario, num_peds: int, rng: np.random.Generator,
                 params: SocialForceParams | None = None, avoid: np.ndarray | None = None,
                 avoid_radius: float = 0.0):
        self.scenario = scenario
        self.params = p = params or SocialForceParams()
        self.rng = rng
        self.n = n = int(num_peds)
        self._rows = np.arange(n)
        self.segments = seg = scenario.segments
        self._ax, self._ay = seg[None, :, 0], seg[None, :, 1]  # [1, S]
        self._ex, self._ey = seg[None, :, 2] - seg[None, :, 0], seg[None, :, 3] - seg[None, :, 1]
        self._inv_ee = 1.0 / np.maximum(self._ex ** 2 + self._ey ** 2, 1e-12)
        self._wall = None  # cached (wx, wy, d) of the last wall query
        self.time = 0.0
        rm = scenario.roadmap
        # routes: a cycle through route_points random roadmap nodes along shortest paths, [N, L, 2]
        routes, pois = [], []
        for _ in range(n):  # episode setup, not the hot path
            pts = [int(i) for i in rng.choice(len(rm.nodes), size=p.route_points, replace=False)]
            idx: list[int] = []
            is_poi: list[bool] = []
            for a, b in zip(pts, pts[1:] + pts[:1]):
                leg = rm.path(a, b)[:-1].tolist()  # each leg without its end node
                idx.extend(leg)
                is_poi.extend([True] + [False] * (len(leg) - 1))
            pois.append(np.array(is_poi))
            r = rm.nodes[np.array(idx)]
            jitter = rng.uniform(-p.waypoint_jitter, p.waypoint_jitter, r.shape)
            ok = scenario.is_free(r + jitter, p.body_radius + 0.2)
            routes.append(np.where(ok[:, None], r + jitter, r))
        length = max([len(r) for r in routes], default=1)
        self.route = np.zeros((n, length, 2))
        self.route_poi = np.zeros((n, length), dtype=bool)  # waypoints where a pedestrian may wait
        self.route_len = np.ones(n, dtype=np.int64)
        for k, r in enumerate(routes):
            self.route[k, : len(r)] = r
            self.route[k, len(r):] = r[-1]
            self.route_poi[k, : len(r)] = pois[k]
            self.route_len[k] = len(r)
        # spawn each pedestrian on a leg of its own route (line of sight to its next waypoint),
        # bodies apart and away from ``avoid`` (e.g. the robot)
        self.route_idx = np.zeros(n, dtype=np.int64)
        pos = np.zeros((n, 2))
        avoid = np.zeros((0, 2)) if avoid is None else np.asarray(avoid, dtype=np.float64).reshape(-1, 2)
        sep = 2 * p.body_radius + 0.2
        for k in range(n):
            for _ in range(500):
                j = int(rng.integers(self.route_len[k]))
                a = self.route[k, j - 1 if j > 0 else self.route_len[k] - 1]
                c = a + rng.random() * (self.route[k, j] - a)
                if len(avoid) and np.min(np.linalg.norm(avoid - c, axis=1)) < avoid_radius + p.body_radius + 0.5:
                    continue
                if k and np.min(np.linalg.norm(pos[:k] - c, axis=1)) < sep:
                    continue
                break
            else:
                raise RuntimeError(f"scenario {scenario.name}: no room to place pedestrian {k + 1} of {n}")
            pos[k], self.route_idx[k] = c, j
        self.pos = pos
        self.speed0 = np.clip(rng.normal(p.speed_mean, p.speed_std, n), p.speed_min, p.speed_max)
        to_goal = self.goal - self.pos
        dist = np.linalg.norm(to_goal, axis=1)
        self.vel = 0.5 * self.speed0[:, None] * to_goal / np.maximum(dist, 1e-9)[:, None]
        self.heading = np.arctan2(self.vel[:, 1], self.vel[:, 0])
        self.phase = rng.uniform(0, 2 * np.pi, n)
        self.wait_until = np.full(n, -np.inf)
        self.standing = np.zeros(n, dtype=bool)     # set by the simulation: never walk
        self.best_dist = dist
        self.best_time = np.zeros(n)

    # ------------------------------------------------------------------------------------------
    @property
    def goal(self) -> np.ndarray:
        """Current waypoint of each pedestrian [N, 2]."""
        return self.route[np.arange(self.n), self.route_idx]

    def _interaction(self, dx, dy, dist, vx, vy):
        """Moussaid/PEDSIM interaction on p from q, vectorised over pairs (see module docstring).

        (dx, dy) = x_q - x_p, dist = |x_q - x_p|, (vx, vy) = v_p - v_q; returns (fx, fy).
        """
        p = self.params
        inv = 1.0 / np.maximum(dist, 1e-9)
        ux, uy = dx * inv, dy * inv  # d_pq
        ix = p.lambda_importance * vx + ux
        iy = p.lambda_importance * vy + uy
        ilen = np.maximum(np.sqrt(ix * ix + iy * iy), 1e-9)
        tx, ty = ix / ilen, iy / ilen  # interaction direction t
        theta = np.arctan2(tx * uy - ty * ux, tx * ux + ty * uy)  # signed angle t -> d_pq
        b = p.gamma * ilen
        theta += b * p.epsilon
        base = -dist / b
        f_vel = -np.exp(base - (p.n_prime * b * theta) ** 2)
        f_ang = -np.sign(theta) * np.exp(base - (p.n * b * theta) ** 2)
        # t rotated by +90 deg is (-ty, tx)
        return f_vel * tx - f_ang * ty, f_vel * ty + f_ang * tx

    def _wall_query(self, pos):
        """Offsets from the closest point of every wall segment to every pedestrian.

        Returns (wx, wy, d), each [N, S]: w = x_p - o_ps, d = |w|.
        """
        rx = pos[:, 0:1] - self._ax
        ry = pos[:, 1:2] - self._ay
        u = (rx * self._ex + ry * self._ey) * self._inv_ee
        np.clip(u, 0.0, 1.0, out=u)
        wx = rx - u * self._ex
        wy = ry - u * self._ey
        return wx, wy, np.sqrt(wx * wx + wy * wy)

    def forces(self, robot_pos: np.ndarray | None = None, robot_vel: np.ndarray | None = None) -> np.ndarray:
        """Resultant force F_p of eq. 14 for all pedestrians [N, 2] (m/s^2, unit mass)."""
        p = self.params
        n = self.n
        waiting = self.time < self.wait_until
        to_goal = self.goal - self.pos
        e = to_goal / np.maximum(np.linalg.norm(to_goal, axis=1, keepdims=True), 1e-9)
        v_des = np.where(waiting[:, None], 0.0, self.speed0[:, None] * e)
        f = p.force_desired * (v_des - self.vel) / p.relaxation_time

        # obstacle: nearest wall segment (PEDSIM uses the single closest obstacle point)
        if self._wall is None:
            self._wall = self._wall_query(self.pos)
        wx, wy, d = self._wall
        rows = self._rows
        k = np.argmin(d, axis=1)
        dk = np.maximum(d[rows, k], 1e-9)
        amount = p.force_obstacle * np.exp(-(dk - p.agent_radius) / p.sigma_obstacle) / dk
        f[:, 0] += amount * wx[rows, k]
        f[:, 1] += amount * wy[rows, k]

        # social: all other pedestrians (the diagonal has dx = dy = 0 and is zeroed)
        x, y = self.pos[:, 0], self.pos[:, 1]
        vx, vy = self.vel[:, 0], self.vel[:, 1]
        if n > 1:
            dx = x[None, :] - x[:, None]  # [N, N]: x_q - x_p
            dy = y[None, :] - y[:, None]
            dist = np.sqrt(dx * dx + dy * dy)
            fx, fy = self._interaction(dx, dy, dist, vx[:, None] - vx[None, :], vy[:, None] - vy[None, :])
            np.fill_diagonal(fx, 0.0)
            np.fill_diagonal(fy, 0.0)
            f[:, 0] += p.force_social * fx.sum(axis=1)
            f[:, 1] += p.force_social * fy.sum(axis=1)

        # robot, as one more (stronger) interaction partner
        if robot_pos is not None:
            rx, ry = float(robot_pos[0]), float(robot_pos[1])
            rv = (0.0, 0.0) if robot_vel is None else (float(robot_vel[0]), float(robot_vel[1]))
            dx, dy = rx - x, ry - y
            fx, fy = self._interaction(dx, dy, np.sqrt(dx * dx + dy * dy), vx - rv[0], vy - rv[1])
            f[:, 0] += p.force_robot * fx
            f[:, 1] += p.force_robot * fy
        return f

    def step(self, h: float, robot_pos: np.ndarray | None = None, robot_vel: np.ndarray | None = None,
             robot_radius: float = 0.0, waypoints: bool = True) -> None:
        """Advance the crowd by ``h`` seconds. robot_pos [2] (or [3]), robot_vel world-frame [2].

        ``waypoints``: also check waypoint arrival / waiting / stuck (the runner does it once per frame).
        """
        if self.n == 0:
            self.time += h
            return
        p = self.params
        f = self.forces(robot_pos, robot_vel)
        v = self.vel + f * h
        speed = np.sqrt(np.sum(v * v, axis=1))
        v *= np.minimum(1.0, self.speed0 / np.maximum(speed, 1e-9))[:, None]
        v[self.standing] = 0.0                      # people standing still (moved only by contacts)
        self.vel = v
        self.pos = self.pos + v * h
        self._resolve_contacts(robot_pos, robot_radius)
        self.time += h

        # gait: heading follows the walking direction, phase advances with distance walked
        speed = np.sqrt(np.sum(self.vel * self.vel, axis=1))
        self.heading = np.where(speed > 0.05, np.arctan2(self.vel[:, 1], self.vel[:, 0]), self.heading)
        self.phase = (self.phase + 2 * np.pi * speed * h / p.stride) % (2 * np.pi)
        if waypoints:
            self._update_waypoints()

    def _resolve_contacts(self, robot_pos, robot_radius: float) -> None:
        """Hard bodies by positional projection (one pass: pedestrians, robot, then walls).

        The wall query made here (before the wall push) is kept for the next step's obstacle force.
        """
        p = self.params
        rb = p.body_radius
        x, y = self.pos[:, 0], self.pos[:, 1]
        # pedestrian-pedestrian: push both apart by half the overlap
        dx = x[:, None] - x[None, :]  # x_p - x_q
        dy = y[:, None] - y[None, :]
        dist = np.sqrt(dx * dx + dy * dy)
        np.fill_diagonal(dist, np.inf)
        overlap = np.maximum(0.0, 2 * rb - dist)
        if overlap.any():
            s = 0.5 * overlap / np.maximum(dist, 1e-9)
            self.pos = self.pos + np.stack([(s * dx).sum(axis=1), (s * dy).sum(axis=1)], axis=1)
        # robot: pedestrians give way entirely
        if robot_pos is not None and robot_radius > 0:
            diff = self.pos - np.asarray(robot_pos, dtype=np.float64)[None, :2]
            dist = np.sqrt(np.sum(diff * diff, axis=1))
            overlap = np.maximum(0.0, robot_radius + rb - dist)
            if overlap.any():
                self.pos = self.pos + (overlap / np.maximum(dist, 1e-9))[:, None] * diff
        # walls: keep >= r_body from every segment, push along the offsets of the violated ones
        wx, wy, d = self._wall = self._wall_query(self.pos)
        overlap = np.maximum(0.0, rb - d)
        if overlap.any():
            s = overlap / np.maximum(d, 1e-9)
            self.pos = self.pos + np.stack([(s * wx).sum(axis=1), (s * wy).sum(axis=1)], axis=1)
            # remove the velocity component into the most violated wall
            rows = self._rows
            k = np.argmax(overlap, axis=1)
            dk = np.maximum(d[rows, k], 1e-9)
            nx = wx[rows, k] / dk
            ny = wy[rows, k] / dk
            vn = self.vel[:, 0] * nx + self.vel[:, 1] * ny
            hit = (overlap[rows, k] > 0) & (vn < 0)
            self.vel = self.vel - (hit * vn)[:, None] * np.stack([nx, ny], axis=1)

    def _update_waypoints(self) -> None:
        p = self.params
        n = self.n
        dist = np.linalg.norm(self.goal - self.pos, axis=1)
        waiting = self.time < self.wait_until
        arrived = (dist < p.waypoint_radius) & ~waiting
        improved = dist < self.best_dist - 0.5
        self.best_dist = np.where(improved, dist, self.best_dist)
        self.best_time = np.where(improved, self.time, self.best_time)
        stuck = ~waiting & (self.time - np.maximum(self.best_time, self.wait_until) > p.stuck_time)
        advance = arrived | stuck
        if advance.any():
            at_poi = self.route_poi[self._rows, self.route_idx]
            self.route_idx = np.where(advance, (self.route_idx + 1) % self.route_len, self.route_idx)
            start_wait = arrived & at_poi & (self.rng.random(n) < p.wait_prob)
            wait = self.rng.uniform(p.wait_min, p.wait_max, n)
            self.wait_until = np.where(start_wait, self.time + wait, self.wait_until)
            new = np.linalg.norm(self.goal - self.pos, axis=1)
            self.best_dist = np.where(advance, new, self.best_dist)
            self.best_time = np.where(advance, self.time, self.best_time)

    # ------------------------------------------------------------------------------------------
    def leg_circles(self) -> tuple[np.ndarray, float]:
        """Two swinging legs per pedestrian: centres [2N, 2] and their radius."""
        p = self.params
        e = np.stack([np.cos(self.heading), np.sin(self.heading)], axis=1)  # walking direction
        nrm = np.stack([-e[:, 1], e[:, 0]], axis=1)
        speed = np.linalg.norm(self.vel, axis=1)
        swing = (np.minimum(p.leg_swing, 0.12 * speed) * np.sin(self.phase))[:, None] * e
        left = self.pos + p.leg_offset * nrm + swing
        right = self.pos - p.leg_offset * nrm - swing
        return np.concatenate([left, right]), p.leg_radius

    def body_circles(self) -> tuple[np.ndarray, float]:
        """One disc per pedestrian: centres [N, 2] and radius r_body."""
        return self.pos.copy(), self.params.body_radius
