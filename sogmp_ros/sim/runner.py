"""The simulation loop: robot + crowd + lidar at 10 Hz, split into episodes, fully seeded.

One :meth:`Simulation.step` call

1. casts the scan at the current state and returns it as a :class:`Frame` (pose, velocity, stamp,
   episode, pedestrians at the same instant t);
2. asks the controller for a command from that scan (towards the route follower's target),
   limits it (speed/acceleration) and advances robot and crowd by dt = 0.1 s in ``substeps``
   crowd steps (the robot moves in the same substeps so contacts are consistent).

``velocity`` in a frame is the robot's current (measured) velocity, i.e. the command applied over
the previous interval, as odometry reports it. ``pose`` is the odometry pose: identical to the true
pose unless the odometry has errors (``odom_noise``, or the robot profile's ``odom_noise`` and
``odom_bias_drift``), then it is integrated from the measured velocities: v (1 + b_s) + n_v and
w (1 + s_w) + b_w + n_w, with white noise n, biases b doing a random walk (drift) and, for a profile
with ``odom_slip`` / ``odom_yaw_scale``, noise growing with |v| and |w| and a per-episode yaw-rate
scale s_w (both zero otherwise; such a base moves as commanded, only its odometry reports the
measured velocities). With the lidar's ``stamp_jitter`` the recorded stamps carry N(0, jitter^2)
noise (clipped to +-0.4 dt), as a logged lidar's do; ``standing`` pedestrians never leave their spot (people standing still).

Episodes: each has its own length (``episode_frames``: int, (lo, hi) range, or None for
U{400..2500} frames), a fresh random robot start/goals and a fresh crowd warmed up for
``warmup`` seconds. Episode lengths come from ``numpy.random.Generator(seed)`` and everything inside
episode e from ``Generator(SeedSequence([seed, e]))``: the same arguments give the same frames bit
for bit, whether episodes run in one process or in several (:func:`simulate_episode`).
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .crowd import Crowd, SocialForceParams
from .lidar import LidarConfig, apply_noise, cast_rays
from .robot import Controller, ReactiveController, RouteFollower, UnicycleRobot, unicycle_step, wrap_angle
from .world import RobotProfile, Scenario, make_scenario

DEFAULT_EPISODE_FRAMES = (400, 2500)


@dataclass
class Frame:
    scan: np.ndarray  # float32 [B] ranges, inf = no return
    pose: np.ndarray  # float64 [3] odometry pose x, y, theta
    velocity: np.ndarray  # float64 [2] v (m/s), w (rad/s), robot frame
    stamp: float  # s
    episode: int
    step: int  # frame index within the episode
    pedestrians: np.ndarray  # float64 [K, 2] ground-truth positions (world frame)
    ped_velocities: np.ndarray  # float64 [K, 2]
    true_pose: np.ndarray  # float64 [3] ground truth
    target: np.ndarray  # float64 [2] the controller's current target
    collided: bool  # the last move was refused (contact)


class Simulation:
    """Crowd simulation producing lidar/odometry frames (see module docstring).

    Parameters: ``scenario`` name or :class:`Scenario`; ``num_peds`` (default: the scenario's);
    ``lidar`` (default: the robot profile's); ``controller`` (default :class:`ReactiveController`);
    ``ped_shape`` 'legs' (two swinging legs per pedestrian) or 'circle' (one 0.25 m disc);
    ``robot`` (default: the scenario's robot profile, e.g. one of :data:`.profiles.ROBOTS`);
    ``standing``: this fraction of the pedestrians stands still for the whole episode;
    ``dark``: this fraction of the wall segments is dark (drawn per episode), seen by the lidar only
    up to its ``dark_range``.
    """

    def __init__(self, scenario: str | Scenario = "lobby", *, seed: int = 0, num_peds: int | None = None,
                 lidar: LidarConfig | None = None, dt: float = 0.1, substeps: int = 4,
                 episode_frames: int | tuple[int, int] | None = None, controller: Controller | None = None,
                 ped_shape: str = "legs", odom_noise: tuple[float, float] = (0.0, 0.0), warmup: float = 3.0,
                 social: SocialForceParams | None = None, robot: RobotProfile | None = None,
                 standing: float | None = None, dark: float | None = None):
        self.scenario = make_scenario(scenario) if isinstance(scenario, str) else scenario
        self.profile = robot or self.scenario.robot
        if standing is not None and not 0.0 <= standing <= 1.0:
            raise ValueError(f"standing must be a fraction in [0, 1], got {standing}")
        self.standing = float(standing if standing is not None else self.scenario.standing)
        self.dark = float(dark if dark is not None else self.scenario.dark)
        if not 0.0 <= self.dark <= 1.0:
            raise ValueError(f"dark must be a fraction in [0, 1], got {dark}")
        self.dark_walls = np.zeros(len(self.scenario.lidar_segments), dtype=bool)
        self.lidar = lidar or self.profile.lidar
        self.num_peds = self.scenario.num_peds if num_peds is None else int(num_peds)
        if self.num_peds < 0:
            raise ValueError(f"number of pedestrians must be >= 0, got {self.num_peds}")
        if ped_shape not in ("legs", "circle"):
            raise ValueError(f"ped_shape must be 'legs' or 'circle', got {ped_shape!r}")
        self.ped_shape = ped_shape
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.dt = float(dt)
        self.substeps = int(substeps)
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.episode_frames = episode_frames
        self.controller = controller or ReactiveController(self.profile)
        self.odom_noise = tuple(float(x) for x in odom_noise)
        if not any(self.odom_noise):
            self.odom_noise = tuple(float(x) for x in self.profile.odom_noise)
        self.odom_bias_drift = tuple(float(x) for x in self.profile.odom_bias_drift)
        self.odom_slip = tuple(float(x) for x in self.profile.odom_slip)
        self.odom_yaw_scale = float(self.profile.odom_yaw_scale)
        self.yaw_scale = 0.0
        self.warmup = float(warmup)
        self.social = social or SocialForceParams()
        self.angles = self.lidar.angles
        self.time = 0.0
        self.episode = -1
        self.episode_len = 0
        self._plan: list[tuple[int, int, float]] = []
        self.k = 0
        self.collisions = 0
        _ = self.scenario.roadmap  # build once

    # ------------------------------------------------------------------------------------------
    def episode_plan(self, num_frames: int) -> list[tuple[int, int, float]]:
        """Episodes covering ``num_frames`` frames: [(episode id, length, start time)], deterministic.

        Lengths come from ``Generator(seed)``; the last episode is cut to fit. Start times leave
        room for each episode's warm-up, so stamps increase across episodes.
        """
        rng = np.random.default_rng(self.seed)
        ef = self.episode_frames if self.episode_frames is not None else DEFAULT_EPISODE_FRAMES
        plan, total, t = [], 0, 0.0
        while total < num_frames:
            if isinstance(ef, (tuple, list)):
                length = int(rng.integers(int(ef[0]), int(ef[1]) + 1))
            else:
                length = int(ef)
                if length < 1:
                    raise ValueError(f"episode length must be >= 1 frame, got {ef}")
            length = min(length, num_frames - total)
            plan.append((len(plan), length, t))
            total += length
            t += self.warmup + length * self.dt + 1.0
        return plan

    def reset(self, episode: int | None = None, length: int | None = None, start_time: float | None = None) -> None:
        """Start an episode: robot at a random free pose, fresh crowd, warm-up.

        Each episode draws from its own ``Generator(SeedSequence([seed, episode]))``, so episodes
        can be simulated in any order or in parallel and still give identical frames.
        Defaults: the next episode of :meth:`episode_plan`.
        """
        self.episode = self.episode + 1 if episode is None else int(episode)
        if length is None or start_time is None:
            while len(self._plan) <= self.episode + 1:
                self._plan = self.episode_plan(sum(p[1] for p in self._plan) + 10 ** 5)
            _, plan_len, plan_t = self._plan[self.episode]
            length = plan_len if length is None else length
            start_time = plan_t if start_time is None else start_time
        self.rng = np.random.default_rng(np.random.SeedSequence([self.seed, self.episode]))
        self.k = 0
        self.episode_len = int(length)
        self.time = float(start_time)
        r = self.profile.radius
        xy = self.scenario.sample_free(self.rng, 1, r + 0.4)[0]
        self.route = RouteFollower(self.scenario, r, self.rng)
        self.route.new_goal(xy, self.time)
        tgt, _ = self.route.target(np.array([xy[0], xy[1], 0.0]), self.time)
        th = float(np.arctan2(tgt[1] - xy[1], tgt[0] - xy[0]) + self.rng.uniform(-0.5, 0.5))
        self.robot = UnicycleRobot(self.profile, np.array([xy[0], xy[1], float(wrap_angle(th))]))
        self.odom_pose = self.robot.pose.copy()
        self.crowd = Crowd(self.scenario, self.num_peds, self.rng, self.social, avoid=xy[None], avoid_radius=r + 1.0)
        k_stand = int(round(self.standing * self.num_peds))                            # people standing still
        self.crowd.wait_until[:k_stand] = np.inf
        self.crowd.standing[:k_stand] = True
        self.crowd.vel[:k_stand] = 0.0
        self.odom_bias = np.zeros(2)
        self.odom_vel = None          # the measured velocity where it is kept apart from the true one
        if self.odom_yaw_scale > 0:   # own stream: profiles without it draw exactly as before
            g = np.random.default_rng(np.random.SeedSequence([self.seed, self.episode, 3]))
            self.yaw_scale = float(g.normal(0.0, self.odom_yaw_scale))
        if self.dark > 0:     # own stream: the rest of the episode does not depend on it
            g = np.random.default_rng(np.random.SeedSequence([self.seed, self.episode, 2]))
            self.dark_walls = g.random(len(self.scenario.lidar_segments)) < self.dark
        h = self.dt / self.substeps
        for _ in range(int(round(self.warmup / h))):
            self.crowd.step(h, self.robot.pose, np.zeros(2), r)
        self.time += self.warmup
        self.collided = False
        self.collided_with = ""

    def _ped_circles(self):
        return self.crowd.leg_circles() if self.ped_shape == "legs" else self.crowd.body_circles()

    def observe(self) -> np.ndarray:
        """The scan at the current state (float32 [B])."""
        circles, radius = self._ped_circles()
        pose = self.robot.pose
        dark = self.dark > 0 and np.isfinite(self.lidar.dark_range)
        out = cast_rays(pose[None, :2], pose[None, 2], self.angles, self.scenario.lidar_segments,
                        circles[None], radius, one_sided=True, return_segment=dark)
        if dark:
            ranges, seg = out[0][0], out[1][0]
            ranges[(seg >= 0) & self.dark_walls[seg] & (ranges > self.lidar.dark_range)] = np.inf
        else:
            ranges = out[0]
        return apply_noise(ranges, self.lidar, self.rng)

    def step(self, cmd: tuple[float, float] | None = None) -> Frame:
        """Return the frame at the current time, then advance by dt (see module docstring).

        ``cmd``: an external (v, w) command instead of the controller's (e.g. a planner in the loop).
        """
        if self.episode < 0 or self.k >= self.episode_len:
            self.reset()
        scan = self.observe()
        target, _ = self.route.target(self.robot.pose, self.time)
        stamp = float(self.time)
        if self.lidar.stamp_jitter > 0:
            stamp += float(np.clip(self.rng.normal(0.0, self.lidar.stamp_jitter), -0.4 * self.dt, 0.4 * self.dt))
        vel = self.odom_vel if self.odom_vel is not None else self.robot.vel
        frame = Frame(scan=scan, pose=self.odom_pose.copy(), velocity=vel.copy(),
                      stamp=stamp, episode=self.episode, step=self.k,
                      pedestrians=self.crowd.pos.copy(), ped_velocities=self.crowd.vel.copy(),
                      true_pose=self.robot.pose.copy(), target=np.asarray(target, dtype=np.float64).copy(),
                      collided=self.collided)
        if cmd is None:
            cmd = self.controller.compute(self.robot.pose, self.robot.vel, scan, self.angles, target)
        self._advance(cmd)
        self.k += 1
        return frame

    def _advance(self, cmd) -> None:
        dt, n = self.dt, self.substeps
        h = dt / n
        robot = self.robot
        vel = robot.limit(cmd, dt)
        body = self.social.body_radius  # the robot stops at a pedestrian's body disc
        collided, what = False, ""
        # walls: checked once per period (the disc moves far less than its diameter in dt, so it
        # cannot pass a wall between two checks); pedestrians: checked at every substep
        if vel[0] != 0 and robot.hits_wall(unicycle_step(robot.pose, vel[0], vel[1], dt), self.scenario):
            vel = np.array([0.0, vel[1]])
            collided, what = True, "wall"
        v_cmd, moved = vel[0], 0
        for i in range(n):
            new = unicycle_step(robot.pose, vel[0], vel[1], h)
            if vel[0] != 0 and robot.hits_pedestrian(new, self.crowd.pos, body):
                vel = np.array([0.0, vel[1]])
                new = np.array([robot.pose[0], robot.pose[1], float(wrap_angle(robot.pose[2] + vel[1] * h))])
                collided, what = True, "pedestrian"
            robot.pose = new
            moved += vel[0] != 0
            th = robot.pose[2]
            self.crowd.step(h, robot.pose, vel[0] * np.array([np.cos(th), np.sin(th)]), self.profile.radius,
                            waypoints=i == n - 1)
        # the velocity odometry reports: the mean over the period (stopped part-way -> a fraction)
        vel = np.array([v_cmd * moved / n if collided else vel[0], vel[1]])
        robot.vel = vel
        self.collided = collided
        self.collided_with = what           # "wall" | "pedestrian" | "" (no contact this period)
        self.collisions += int(collided)
        if any(self.odom_bias_drift):
            self.odom_bias = self.odom_bias + self.rng.normal(0.0, 1.0, 2) * np.array(self.odom_bias_drift) * np.sqrt(dt)
        slip = any(self.odom_slip) or self.odom_yaw_scale > 0
        if self.odom_noise[0] > 0 or self.odom_noise[1] > 0 or any(self.odom_bias_drift) or slip:
            meas = np.array([vel[0] * (1.0 + self.odom_bias[0]), vel[1] * (1.0 + self.yaw_scale) + self.odom_bias[1]])
            meas = meas + self.rng.normal(0.0, 1.0, 2) * np.array(self.odom_noise)
            if any(self.odom_slip):
                kv, kwv, kww = self.odom_slip
                meas = meas + self.rng.normal(0.0, 1.0, 2) * np.array([kv * abs(vel[0]), kwv * abs(vel[0]) + kww * abs(vel[1])])
            self.odom_pose = unicycle_step(self.odom_pose, meas[0], meas[1], dt)
            if slip:        # the slipping base moves as commanded; only its odometry reports meas
                self.odom_vel = meas
            else:           # (the older profiles carry meas as the robot's state: their data stay as they were)
                robot.vel = meas  # odometry reports the measured velocity
        else:
            self.odom_pose = robot.pose.copy()
        self.time += dt

    def frames(self, num_frames: int) -> Iterator[Frame]:
        """Yield ``num_frames`` consecutive frames following :meth:`episode_plan` from episode 0."""
        for ep, length, t0 in self.episode_plan(num_frames):
            yield from self.episode_frames_iter(ep, length, t0)

    def episode_frames_iter(self, episode: int, length: int, start_time: float) -> Iterator[Frame]:
        """Reset to ``episode`` and yield its ``length`` frames."""
        self.reset(episode, length, start_time)
        for _ in range(length):
            yield self.step()

    def meta(self) -> dict:
        """Description for meta.json / bag metadata (deterministic: no wall-clock content)."""
        s = self.social
        return {
            "source": "sogmp_ros.sim",
            "scenario": self.scenario.to_dict(),
            "robot": self.profile.to_dict(),
            "lidar": self.lidar.to_dict(),
            "dt": self.dt,
            "substeps": self.substeps,
            "seed": self.seed,
            "num_peds": self.num_peds,
            "ped_shape": self.ped_shape,
            "ped_lidar_radius": s.leg_radius if self.ped_shape == "legs" else s.body_radius,
            "social_force": {k: getattr(s, k) for k in s.__dataclass_fields__},
            "controller": type(self.controller).__name__,
            "odom_noise": list(self.odom_noise),
            "odom_bias_drift": list(self.odom_bias_drift),
            **({"odom_slip": list(self.odom_slip), "odom_yaw_scale": self.odom_yaw_scale}
               if any(self.odom_slip) or self.odom_yaw_scale > 0 else {}),
            "standing": self.standing,
            "dark": self.dark,
            "episode_frames": (list(self.episode_frames) if isinstance(self.episode_frames, (tuple, list))
                               else self.episode_frames if self.episode_frames is not None
                               else list(DEFAULT_EPISODE_FRAMES)),
            "warmup_s": self.warmup,
        }


# ----------------------------------------------------------------------------------------------
# episode-parallel generation
# ----------------------------------------------------------------------------------------------

_WORKER_SIM: dict = {}


def stack_frames(frames: list[Frame]) -> dict[str, np.ndarray]:
    """Frames -> arrays: scans float32 [N, B], poses float32 [N, 3], velocities float32 [N, 2],
    stamps float64 [N], episodes int32 [N], pedestrians float32 [N, K, 2], ped_velocities [N, K, 2],
    true_poses float64 [N, 3]."""
    return {
        "scans": np.stack([f.scan for f in frames]).astype(np.float32),
        "poses": np.stack([f.pose for f in frames]).astype(np.float32),
        "velocities": np.stack([f.velocity for f in frames]).astype(np.float32),
        "stamps": np.array([f.stamp for f in frames], dtype=np.float64),
        "episodes": np.array([f.episode for f in frames], dtype=np.int32),
        "pedestrians": np.stack([f.pedestrians for f in frames]).astype(np.float32),
        "ped_velocities": np.stack([f.ped_velocities for f in frames]).astype(np.float32),
        "true_poses": np.stack([f.true_pose for f in frames]).astype(np.float64),
    }


def simulate_episode(sim_kwargs: dict, episode: int, length: int, start_time: float) -> dict[str, np.ndarray]:
    """Run one episode of ``Simulation(**sim_kwargs)`` and return :func:`stack_frames` arrays.

    Used by multiprocessing workers (the Simulation is built once per process and reused).
    """
    key = repr(sorted(sim_kwargs.items()))
    sim = _WORKER_SIM.get(key)
    if sim is None:
        _WORKER_SIM.clear()
        sim = _WORKER_SIM[key] = Simulation(**sim_kwargs)
    return stack_frames(list(sim.episode_frames_iter(episode, length, start_time)))


def _simulate_star(args):
    return simulate_episode(*args)


def generate(sim_kwargs: dict, num_frames: int, workers: int = 1) -> Iterator[dict[str, np.ndarray]]:
    """Yield the episodes of a ``num_frames`` run in order, as :func:`stack_frames` dicts.

    ``workers`` > 1 simulates episodes in a process pool; the output is identical for any count. The
    workers start from a fresh interpreter (:func:`worker_context`), so a script that calls this with
    ``workers`` > 1 needs the usual ``if __name__ == "__main__":`` guard (the CLI has it).
    """
    plan = Simulation(**sim_kwargs).episode_plan(num_frames)
    yield from generate_jobs([(sim_kwargs, ep, length, t0) for ep, length, t0 in plan], workers)


def generate_jobs(jobs: list[tuple[dict, int, int, float]], workers: int = 1) -> Iterator[dict[str, np.ndarray]]:
    """Yield :func:`simulate_episode` of each job ``(sim_kwargs, episode, length, start_time)`` in
    order; jobs may differ in their ``sim_kwargs`` (a sensor / robot profile drawn per episode)."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield _simulate_star(job)
        return
    with worker_context().Pool(min(workers, len(jobs))) as pool:
        yield from pool.imap(_simulate_star, jobs)


def worker_context(preload: tuple[str, ...] = (__name__,)):
    """The multiprocessing context of a worker pool (the simulation's, and docs/experiments/rematch_dataset.py's):
    forkserver where the platform has it, else spawn. Never plain fork: the caller may already run threads
    (torch's intra-op pool, a tqdm monitor, DDS), and a child forked while one of them holds a lock can sleep
    forever on it (seen as a hung ``sogmp sim --workers 2`` in the test process). The fork server is started
    once per process, with the ``preload`` modules imported (default: this one), so each pool after the first
    forks cheaply from it. A script whose workers run its own functions needs the ``__main__`` guard."""
    import multiprocessing as mp

    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(list(preload))
    return ctx


def draw_profiles(seed: int, episodes: list[int], sensors: list[str], robots: list[str]) -> dict[int, tuple[str, str]]:
    """The (sensor, robot) profile names of each episode: drawn uniformly from the lists by
    ``Generator(SeedSequence([seed, episode, 1]))``, so any episode's draw is reproducible alone."""
    out = {}
    for ep in episodes:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(ep), 1]))
        out[int(ep)] = (sensors[int(rng.integers(len(sensors)))], robots[int(rng.integers(len(robots)))])
    return out
