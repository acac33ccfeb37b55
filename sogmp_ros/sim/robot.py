"""Unicycle robot, the :class:`Controller` interface, a reactive controller and a roadmap route follower.

Robot state: pose ``[x, y, theta]`` (world/odom frame) and velocity ``[v, w]`` (robot frame).
Kinematics over one control period dt (exact arc of a unicycle, straight line when w ~ 0):

    x' = x + v/w (sin(theta + w dt) - sin theta),  y' = y - v/w (cos(theta + w dt) - cos theta),
    theta' = theta + w dt.

Commands are limited by the :class:`~.world.RobotProfile` (|v| <= max_v, |w| <= max_w and the
acceleration limits). A move that would make the robot disc overlap a wall or a pedestrian body is
refused (the robot stays, its velocity is zeroed, ``collided`` is reported).

Controllers implement :class:`Controller` -- ``compute(pose, velocity, ranges, angles, target)
-> (v, w)`` -- so the DWA planner of a later issue can replace :class:`ReactiveController`.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..core.se2 import wrap as wrap_angle  # noqa: F401 (runner and navigate import it from here)
from .world import RobotProfile, Scenario


def unicycle_step(pose: np.ndarray, v: float, w: float, dt: float) -> np.ndarray:
    """Exact unicycle integration of pose [3] over dt with constant (v, w)."""
    x, y, th = pose
    if abs(w) < 1e-6:
        return np.array([x + v * dt * np.cos(th), y + v * dt * np.sin(th), th])
    th2 = th + w * dt
    return np.array([x + v / w * (np.sin(th2) - np.sin(th)), y - v / w * (np.cos(th2) - np.cos(th)),
                     float(wrap_angle(th2))])


@runtime_checkable
class Controller(Protocol):
    """A local controller: from the robot state, the latest scan and a target point to a command.

    pose [x, y, theta] (world), velocity [v, w] (robot frame), ranges float32 [B] (LaserScan,
    inf = no return), angles [B] (beam angles, robot frame), target [x, y] (world) -> (v, w).
    """

    def compute(self, pose: np.ndarray, velocity: np.ndarray, ranges: np.ndarray, angles: np.ndarray,
                target: np.ndarray) -> tuple[float, float]:
        ...


class ReactiveController:
    """Goal-seeking with scan-based obstacle avoidance ("follow the free heading").

    For candidate headings phi_k in [-90, 90] deg the free travel distance of the robot disc
    (radius r + margin) along phi_k is computed from the scan points p_m (robot frame):
    ``free_k = min_m (p_m.u_k - sqrt((r+margin)^2 - (p_m x u_k)^2))`` over points whose lateral
    offset |p_m x u_k| < r + margin, capped at ``lookahead``. The chosen heading minimises
    ``|phi_k - alpha_goal| + w_block * max(0, need - free_k) / need`` with need = min(goal distance,
    lookahead). Then ``w = k_w phi*`` and v slows with the free distance ahead and with the turn
    (zero below ``stop_dist``, turning in place above ``turn_in_place`` rad). If every heading is
    blocked closer than ``stop_dist`` the robot turns in place towards the goal side, so it can never
    deadlock. Vectorised over [points M, headings K].
    """

    def __init__(self, profile: RobotProfile, lookahead: float = 3.0, margin: float = 0.12,
                 num_headings: int = 37, k_w: float = 2.0, w_block: float = 4.0, slow_dist: float = 1.2,
                 turn_in_place: float = 1.0, beam_stride: int = 3, stop_dist: float = 0.2):
        self.profile = profile
        self.lookahead = lookahead
        self.margin = margin
        self.phi = np.linspace(-np.pi / 2, np.pi / 2, num_headings)  # [K]
        self.u = np.stack([np.cos(self.phi), np.sin(self.phi)], axis=1)  # [K, 2]
        self.k_w = k_w
        self.w_block = w_block
        self.slow_dist = slow_dist
        self.turn_in_place = turn_in_place
        self.beam_stride = beam_stride
        self.stop_dist = stop_dist

    def free_distances(self, ranges: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """Free travel distance of the inflated disc along each candidate heading [K]."""
        r = self.profile.radius + self.margin
        rng = np.asarray(ranges[:: self.beam_stride], dtype=np.float64)
        ang = np.asarray(angles[:: self.beam_stride], dtype=np.float64)
        near = np.isfinite(rng) & (rng < self.lookahead + r)
        pts = np.stack([rng[near] * np.cos(ang[near]), rng[near] * np.sin(ang[near])], axis=1)  # [M, 2]
        if len(pts) == 0:
            return np.full(len(self.phi), self.lookahead)
        along = pts @ self.u.T  # [M, K]
        lateral = np.abs(pts[:, 0:1] * self.u[None, :, 1] - pts[:, 1:2] * self.u[None, :, 0])
        blocked = (along > 0) & (lateral < r)  # points behind never block (moving away from them)
        reach = along - np.sqrt(np.maximum(r * r - lateral * lateral, 0.0))
        free = np.where(blocked, reach, self.lookahead).min(axis=0)
        return np.clip(free, 0.0, self.lookahead)

    def compute(self, pose, velocity, ranges, angles, target) -> tuple[float, float]:
        p = self.profile
        pose = np.asarray(pose, dtype=np.float64)
        d = np.asarray(target, dtype=np.float64) - pose[:2]
        dist = float(np.hypot(*d))
        alpha = float(wrap_angle(np.arctan2(d[1], d[0]) - pose[2]))
        free = self.free_distances(ranges, angles)
        need = max(min(dist, self.lookahead), 0.3)
        cost = np.abs(wrap_angle(self.phi - np.clip(alpha, -np.pi / 2, np.pi / 2)))
        cost = cost + self.w_block * np.maximum(0.0, need - free) / need
        if abs(alpha) > np.pi / 2:  # goal behind: prefer turning towards its side
            cost = cost + 0.3 * (np.sign(self.phi) != np.sign(alpha))
        k = int(np.argmin(cost))
        if free[k] < self.stop_dist:  # chosen heading blocked: take the freest one
            k = int(np.argmax(free))
        phi = float(self.phi[k])
        if free[k] < self.stop_dist:  # blocked everywhere in front: turn in place (never deadlock)
            return 0.0, float(p.max_w if alpha >= 0 else -p.max_w)
        if abs(alpha) > np.pi / 2 and free[k] >= need:
            phi = float(np.sign(alpha)) * np.pi / 2
        w = float(np.clip(self.k_w * phi, -p.max_w, p.max_w))
        ahead = float(free[len(free) // 2])
        clear = min(free[k], ahead + 0.3)
        v = p.max_v * float(np.clip((clear - self.stop_dist) / self.slow_dist, 0.0, 1.0)) * max(0.0, np.cos(phi)) ** 2
        if abs(phi) > self.turn_in_place or ahead < self.stop_dist:
            v = 0.0
        return v, w


class UnicycleRobot:
    """Disc robot with unicycle kinematics and acceleration limits."""

    def __init__(self, profile: RobotProfile, pose: np.ndarray):
        self.profile = profile
        self.pose = np.asarray(pose, dtype=np.float64).copy()
        self.vel = np.zeros(2)

    def limit(self, cmd: tuple[float, float], dt: float) -> np.ndarray:
        """Clip a command (v, w) to the speed and acceleration limits [2]."""
        p = self.profile
        v = float(np.clip(cmd[0], -0.2 * p.max_v, p.max_v))
        w = float(np.clip(cmd[1], -p.max_w, p.max_w))
        v = float(np.clip(v, self.vel[0] - p.max_acc_v * dt, self.vel[0] + p.max_acc_v * dt))
        w = float(np.clip(w, self.vel[1] - p.max_acc_w * dt, self.vel[1] + p.max_acc_w * dt))
        return np.array([v, w])

    def hits_wall(self, pose: np.ndarray, scenario: Scenario) -> bool:
        """Moving to ``pose`` makes the disc overlap a wall more than it does now."""
        dw = scenario.wall_distance(np.stack([self.pose[:2], pose[:2]]))  # old, new
        return bool(dw[1] < self.profile.radius and dw[1] < dw[0])

    def hits_pedestrian(self, pose: np.ndarray, peds: np.ndarray | None, ped_radius: float) -> bool:
        """Moving to ``pose`` brings the disc closer to a pedestrian body (radius ``ped_radius``) it overlaps."""
        if peds is None or not len(peds):
            return False
        old = np.sum((peds - self.pose[None, :2]) ** 2, axis=1)
        new = np.sum((peds - pose[None, :2]) ** 2, axis=1)
        return bool(np.any((new < (self.profile.radius + ped_radius) ** 2) & (new < old)))

    def collides(self, pose: np.ndarray, scenario: Scenario, peds: np.ndarray | None,
                 ped_radius: float) -> bool:
        """Whether moving from the current pose to ``pose`` makes the disc overlap a wall or a
        pedestrian body more than it already does (moving apart is allowed)."""
        return self.hits_wall(pose, scenario) or self.hits_pedestrian(pose, peds, ped_radius)

    def step(self, cmd: tuple[float, float], dt: float, scenario: Scenario, peds: np.ndarray | None = None,
             ped_radius: float = 0.2) -> bool:
        """Apply a command for dt; returns True if the move was refused (collision)."""
        vel = self.limit(cmd, dt)
        new = unicycle_step(self.pose, vel[0], vel[1], dt)
        if self.collides(new, scenario, peds, ped_radius):
            # allow turning in place (never makes a disc collide), refuse the translation
            turned = np.array([self.pose[0], self.pose[1], float(wrap_angle(self.pose[2] + vel[1] * dt))])
            self.pose = turned
            self.vel = np.array([0.0, vel[1]])
            return True
        self.pose = new
        self.vel = vel
        return False


class RouteFollower:
    """Random goals on the scenario's roadmap and a shortest-path route to each.

    ``target(pose)`` returns the current intermediate target (next roadmap node, skipping ahead
    while the node after it is in line of sight with the robot's clearance) and whether it is the
    final goal. A new random goal (>= ``min_goal_dist`` away along the roadmap) is drawn on arrival
    or when no progress of 0.5 m was made for ``stuck_time`` seconds.
    """

    def __init__(self, scenario: Scenario, radius: float, rng: np.random.Generator, min_goal_dist: float = 6.0,
                 stuck_time: float = 15.0, reach: float = 0.6):
        self.scenario = scenario
        self.rm = scenario.roadmap
        self.clearance = radius + 0.1
        self.rng = rng
        self.min_goal_dist = min_goal_dist
        self.stuck_time = stuck_time
        self.reach = reach
        self.path = np.zeros((0, 2))
        self.i = 0
        self.goals_reached = 0
        self._best = np.inf
        self._best_t = 0.0
        self._los_t = -np.inf

    @property
    def goal(self) -> np.ndarray:
        return self.path[-1]

    def _start_node(self, xy: np.ndarray) -> int:
        d = np.linalg.norm(self.rm.nodes - xy[None], axis=1)
        order = np.argsort(d)[:12]
        vis = self.scenario.line_of_sight(np.repeat(xy[None], len(order), 0), self.rm.nodes[order])
        return int(order[np.argmax(vis)]) if vis.any() else int(order[0])

    def new_goal(self, xy: np.ndarray, t: float) -> None:
        s = self._start_node(xy)
        far = np.flatnonzero(self.rm.dist[s] >= self.min_goal_dist)
        if len(far) == 0:
            far = np.flatnonzero(np.isfinite(self.rm.dist[s]) & (np.arange(len(self.rm.nodes)) != s))
        g = int(self.rng.choice(far))
        self.path = self.rm.nodes[self.rm.path(s, g)]
        self.i = 0
        self._best = np.inf
        self._best_t = t

    def target(self, pose: np.ndarray, t: float) -> tuple[np.ndarray, bool]:
        xy = np.asarray(pose[:2], dtype=np.float64)
        if len(self.path) == 0:
            self.new_goal(xy, t)
        d_goal = float(np.linalg.norm(self.path[-1] - xy))
        if d_goal < 0.5:
            self.goals_reached += 1
            self.new_goal(xy, t)
            d_goal = float(np.linalg.norm(self.path[-1] - xy))
        if d_goal < self._best - 0.5:
            self._best, self._best_t = d_goal, t
        elif t - self._best_t > self.stuck_time:
            self.new_goal(xy, t)
        while self.i < len(self.path) - 1 and np.linalg.norm(self.path[self.i] - xy) < self.reach:
            self.i += 1
        if self.i < len(self.path) - 1 and t >= self._los_t + 0.5:  # shortcut check at 2 Hz
            self._los_t = t
            if self.scenario.line_of_sight(xy, self.path[self.i + 1], self.clearance)[0]:
                self.i += 1
        return self.path[self.i], self.i == len(self.path) - 1
