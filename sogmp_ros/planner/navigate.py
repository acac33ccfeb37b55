"""Closed-loop navigation trials in the crowd simulator (``sogmp sim --navigate``).

The robot of :class:`sogmp_ros.sim.runner.Simulation` is driven by :class:`PlannerController` (a
sim :class:`~sogmp_ros.sim.robot.Controller`): every 10 Hz frame it builds the local costmap from
the frame's scan (and, in ``dwa_p`` / ``dwa_pu``, from the latest SOGMP prediction) and runs one
DWA cycle. Everything runs on the simulator's clock; nothing waits for wall time.

Predictor in the loop: the last ``history`` frames (scan, odometry pose, velocity) go through the
shared :class:`~sogmp_ros.core.pipeline.Predictor` (``horizon`` 6 = 0.6 s ahead, ``samples`` maps)
every ``predict_every`` frames, seeded by ``seeded_generator(seed, stamp)``. Mean and std are encoded
exactly as the predictor node publishes them (docs/interfaces.md: ``GridMessage`` with the rotated
origin at the predicted pose, mean round(100 p), std round(200 sigma)), so the costmap reads the
same bytes as on the ROS topics. Grids older than ``prediction_timeout`` are ignored. CPU inference
takes ~1-3 s per call on a busy 2-core machine, so ``predict_every`` (default 5 = 2 Hz) and
``samples`` (default 4) trade fidelity for run time; the paper's setting is 8 samples every frame.

Trials (seeded): trial k runs simulator episode k of ``Simulation(seed=seed)`` (robot start and crowd
from ``SeedSequence([seed, k])``); the goal is a roadmap node whose roadmap distance from the start
is in ``goal_distance`` (drawn from ``SeedSequence([seed, k, 1])``), the roadmap route is the global
path, and the robot starts facing its first waypoint. The robot stands still for ``history``
frames (the predictor's window fills; identical in every mode), then the trial clock starts.
A trial succeeds when the robot gets within the planner's ``xy_goal_tolerance`` of the goal within
``time_limit`` seconds without a collision (a move the simulator refused: the robot disc touching a
wall or a pedestrian body); a collision ends the trial. The three modes see the same seeds, starts,
goals and crowds and use the same planner; only the costmap layers differ (``costmap.MODES``).

Figures (paper appendix B.3 metrics): success rate; average time, path length and speed
(length / time) over the successful trials.

Predictors: ``--model`` (default the packaged sogmp model); in a benchmark also the distilled
student (deterministic mean/std, reads the local map like SOGMP++) and :class:`TrivialPredictor`
(``last-frame``: the compensated newest grid as the mean, std 0). Each trial depends only on
(seed, k), so trials can run in any order or process (``--workers W``, same records).

One cell (``--mode M --peds K``) prints one summary line; ``--methods M [M ...]`` and/or
``--densities K [K ...]`` run every method at every density on the same trials and print a table
with Wilson intervals and exact McNemar tests (planner/benchmark.py). The paper's Table 2::

    sogmp sim --navigate --methods dwa dwa_p dwa_pu dwa_p:last-frame dwa_pu:student \\
        --densities 35 45 --trials 100 --workers 2 --seed 0 --json docs/nav/table2.json

``--gif FILE --trial K`` (one method, one density) records trial K and draws it with the path of the
same paired trial under ``--gif-compare`` (default dwa): planner/render.py.
"""
from __future__ import annotations

import math
import sys
import warnings
from collections import deque
from dataclasses import asdict, dataclass, field

import numpy as np

from ..core.occgrid import GridMessage, to_grid_message
from .costmap import MODES, CostmapBuilder, CostmapConfig, check_mode
from .dwa import DWAConfig, DWAPlanner, DWAResult


def load_planner_config(path=None) -> tuple[DWAConfig, CostmapConfig, dict]:
    """config/planner.yaml (ROS params format) -> (DWAConfig, CostmapConfig, all parameters)."""
    import yaml

    from ..paths import config_file

    path = config_file("planner.yaml") if path is None else path
    try:
        with open(path) as f:
            doc = yaml.safe_load(f) or {}
        params = dict(doc["sogmp_planner"]["ros__parameters"])
    except (OSError, KeyError, TypeError, yaml.YAMLError) as e:
        raise ValueError(f"{path}: not a planner parameter file with sogmp_planner.ros__parameters "
                         f"({type(e).__name__}: {e})") from None
    return DWAConfig.from_dict(params), CostmapConfig.from_dict(params), params


def load_predictor(model_path=None, device: str = "cpu", log=print, precision: str = "fp32", engine: str = "auto"):
    """The SOGMP predictor for the loop -> (Predictor, description). ``model_path`` None: the packaged
    sogmp model if present, else a clear warning and a random-weights model (seeded, deterministic).
    ``engine``: what runs the rollouts, as the node's parameter (auto: OpenVINO's fused graph for the
    sampling models on the CPU when installed, else torch)."""
    import torch

    from ..core.models import SOGMP, ModelConfig, load_model
    from ..core.pipeline import Predictor
    from ..paths import packaged_model

    if model_path is None:
        path = packaged_model("sogmp")
        if not path.is_file():
            log(f"WARNING: no packaged sogmp model at {path}: using a RANDOM-WEIGHTS model; the prediction "
                f"layers are meaningless (pass --model PATH once a trained model exists)")
            gen_state = torch.random.get_rng_state()
            torch.manual_seed(0)
            model = SOGMP(ModelConfig(model_type="sogmp"))
            torch.random.set_rng_state(gen_state)
            return (Predictor(model, device=device, precision=precision, engine=engine),
                    "random weights (no packaged model)")
        model_path = path
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, _card = load_model(model_path)   # ModelLoadError: one line naming the file
    return Predictor(model, device=device, precision=precision, engine=engine), str(model_path)


def settings_only_predictor(history: int = 10, device: str = "cpu"):
    """A :class:`~sogmp_ros.core.pipeline.Predictor` over a weightless module that carries only the
    observation settings (history, compensation, no map): the shared pipeline of the predictors in the
    loop that are not networks (:class:`TrivialPredictor`, planner/oracle.py)."""
    from types import SimpleNamespace

    import torch

    from ..core.pipeline import Predictor

    model = torch.nn.Module()
    model.cfg = SimpleNamespace(history=history, use_map=False, compensate=True)
    return Predictor(model, device=device)


class TrivialPredictor:
    """A trivial predictor with the :class:`~sogmp_ros.core.pipeline.Predictor` API the loop uses
    (``predict``, ``grid``, ``model.cfg.history``): ``last-frame`` takes the newest observed grid,
    compensated into the frame of t + horizon exactly like a model's inputs, as the predicted mean,
    with std 0 (``local-map`` / ``last-or-map``: see :func:`~sogmp_ros.core.pipeline.trivial_grid`)."""

    def __init__(self, name: str = "last-frame", history: int = 10, device: str = "cpu"):
        from ..core.pipeline import TRIVIAL_GRIDS

        if name not in TRIVIAL_GRIDS:
            raise ValueError(f"unknown trivial predictor {name!r}: expected one of {', '.join(TRIVIAL_GRIDS)}")
        self.name = name
        self.base = settings_only_predictor(history, device)
        self.model, self.grid, self.dt = self.base.model, self.base.grid, self.base.dt

    def predict(self, ranges, layout, poses, velocities, horizon: int = 6, num_samples: int = 8, generator=None,
                return_steps: bool = False):
        import torch

        from ..core.pipeline import Prediction, trivial_grid

        obs = self.base.observe(ranges, layout, poses, velocities, horizon, with_map=self.name != "last-frame")
        mean = trivial_grid(self.name, obs.grids[:, -1], obs.local_map).float()
        steps = mean[:, None].expand(-1, horizon, -1, -1) if return_steps else None   # the same grid every step
        return Prediction(samples=mean[:, None], mean=mean, std=torch.zeros_like(mean), observation=obs,
                          mean_steps=steps, std_steps=None if steps is None else torch.zeros_like(steps))


class PredictionRunner:
    """Keeps the last ``history`` frames and runs the predictor every ``predict_every`` frames.
    ``steps``: also keep every prediction step's grids (``steps``: (means, stds, stamps), the step k grid
    predicting the scan at stamp + k dt) for the costmap's ``prediction_timing: matched``."""

    def __init__(self, predictor, layout, history: int = 10, horizon: int = 6, samples: int = 4,
                 predict_every: int = 5, seed: int = 0, steps: bool = False):
        if predict_every < 1 or samples < 1 or horizon < 1:
            raise ValueError(f"predict_every ({predict_every}), samples ({samples}) and horizon ({horizon}) must be >= 1")
        self.predictor, self.layout = predictor, layout
        self.history, self.horizon, self.samples = history, horizon, samples
        self.predict_every, self.seed, self.keep_steps = predict_every, seed, steps
        self.reset()

    def reset(self) -> None:
        self.frames: deque = deque(maxlen=self.history)
        self.count = 0
        self.mean: GridMessage | None = None
        self.std: GridMessage | None = None
        self.steps: tuple | None = None
        self.stamp = -math.inf
        self.calls = 0

    def observe(self, stamp: float, ranges, pose, velocity) -> bool:
        """Add one frame; predict when due and the window is full. Returns True if it predicted."""
        import torch

        from ..core.pipeline import seeded_generator

        self.frames.append((np.asarray(ranges, np.float32), np.asarray(pose, np.float32),
                            np.asarray(velocity, np.float32)))
        self.count += 1
        if len(self.frames) < self.history or (self.count - self.history) % self.predict_every:
            return False
        r = torch.from_numpy(np.stack([f[0] for f in self.frames]))[None]
        p = torch.from_numpy(np.stack([f[1] for f in self.frames]))[None]
        v = torch.from_numpy(np.stack([f[2] for f in self.frames]))[None]
        gen = seeded_generator(self.seed, int(round(stamp * 1e9)))
        extra = {"return_steps": True} if self.keep_steps else {}
        pred = self.predictor.predict(r, self.layout, p, v, horizon=self.horizon, num_samples=self.samples,
                                      generator=gen, **extra)
        ref = pred.observation.reference[0].double().cpu().numpy()
        grid = self.predictor.grid
        self.mean = to_grid_message(pred.mean[0], ref, grid, "probability")
        self.std = to_grid_message(pred.std[0], ref, grid, "std")
        if self.keep_steps:     # every step in the frame of t + horizon, like the horizon's grids
            dt = float(getattr(self.predictor, "dt", 0.1))
            # the last step is the horizon's grid: the same message, so the costmap builds its layer once
            self.steps = ([to_grid_message(m, ref, grid, "probability") for m in pred.mean_steps[0, :-1]] + [self.mean],
                          [to_grid_message(s, ref, grid, "std") for s in pred.std_steps[0, :-1]] + [self.std],
                          stamp + dt * np.arange(1, self.horizon + 1))
        self.stamp = stamp
        self.calls += 1
        return True


class PlannerController:
    """Sim controller: costmap + DWA towards ``goal`` along ``path`` (the ``target`` argument of the
    Controller interface is ignored). ``clock`` returns the simulator time; ``hold`` makes it record
    frames for the predictor but command zero."""

    def __init__(self, mode: str, planner_cfg: DWAConfig = DWAConfig(), costmap_cfg: CostmapConfig = CostmapConfig(),
                 runner: PredictionRunner | None = None, clock=None, prediction_timeout: float = 1.0):
        self.mode = check_mode(mode)
        if MODES[mode] and runner is None:
            raise ValueError(f"mode {mode} needs a predictor (PredictionRunner)")
        self.builder = CostmapBuilder(costmap_cfg, mode)
        self.planner = DWAPlanner(planner_cfg)
        self.runner = runner if MODES[mode] else None
        self.clock = clock or (lambda: 0.0)
        self.prediction_timeout = prediction_timeout
        self.goal = None
        self.path = None
        self.hold = True
        self.last: DWAResult | None = None
        self.grids: tuple = (None, None)  # the (mean, std) grids the last cycle's costmap used
        self.statuses: dict = {}

    def set_goal(self, goal, path=None) -> None:
        self.goal = np.asarray(goal, dtype=np.float64)
        self.path = None if path is None else np.asarray(path, dtype=np.float64)
        self.planner.reset()
        self.statuses = {}

    def compute(self, pose, velocity, ranges, angles, target) -> tuple[float, float]:
        now = float(self.clock())
        if self.runner is not None:
            self.runner.observe(now, ranges, pose, velocity)
        if self.hold or self.goal is None:
            return 0.0, 0.0
        mean = std = steps = None
        if self.runner is not None and now - self.runner.stamp <= self.prediction_timeout + 1e-9:
            mean, std, steps = self.runner.mean, self.runner.std, self.runner.steps
        self.grids = (mean, std)
        cm = self.builder.build(pose, ranges, angles, mean, std, steps=steps)
        self.last = self.planner.plan(pose, velocity, cm, self.goal, now, self.path)
        self.statuses[self.last.status] = self.statuses.get(self.last.status, 0) + 1
        return self.last.v, self.last.w


@dataclass
class NavigationConfig:
    mode: str = "dwa_pu"
    scenario: str = "lobby"
    num_peds: int | None = 35
    trials: int = 10
    seed: int = 0
    time_limit: float = 60.0              # s per trial
    goal_distance: tuple = (4.0, 7.0)     # m along the roadmap
    predict_every: int = 5                # frames between predictions (1 = every frame, the paper)
    samples: int = 4                      # SOGMP samples per prediction (paper: 8)
    horizon: int = 6                      # prediction steps (0.6 s, the paper's setting)
    prediction_timeout: float = 1.0       # s, older grids are ignored
    model_path: str | None = None
    trivial: str | None = None            # a trivial predictor (TrivialPredictor) or "oracle" instead of a model
    device: str = "cpu"
    precision: str = "fp32"               # fp32 | bf16 (CPU with AMX: ~1.6x faster here)
    engine: str = "auto"                  # the node's engine parameter (core/engines.py)


@dataclass
class TrialResult:
    trial: int
    success: bool
    outcome: str                          # success | collision | timeout
    time: float                           # s until the goal (or the end of the trial)
    length: float                         # m travelled
    speed: float                          # m/s, length / time
    start: list = field(default_factory=list)
    goal: list = field(default_factory=list)
    statuses: dict = field(default_factory=dict)
    predictions: int = 0
    collided_with: str = ""               # wall | pedestrian for a collision, else ""
    contact: dict = field(default_factory=dict)  # a pedestrian collision's geometry (:func:`contact_record`)


def contact_record(before: list, after_pose: np.ndarray, fov_deg: float) -> dict:
    """Who ran into whom, for a pedestrian collision: ``before`` holds the simulator frames of the last
    second up to the colliding period (oldest first, the last one is the state the colliding command
    was planned from), ``after_pose`` the robot pose after it. The pedestrian is the one nearest the
    robot at contact. Speeds in m/s; ``*_approach``: the part of each one's velocity that closes the
    gap (> 0: moving towards the other); bearings in degrees from the robot's heading (+ left);
    ``in_fov``: inside the lidar's field of view at contact / at every frame of the last second."""
    f = before[-1]
    ped = int(np.argmin(np.hypot(*(f.pedestrians - after_pose[None, :2]).T)))

    from ..sim.robot import wrap_angle

    def bearing(fr):
        d = fr.pedestrians[ped] - fr.true_pose[:2]
        return float(np.degrees(wrap_angle(np.arctan2(d[1], d[0]) - fr.true_pose[2])))

    d = f.pedestrians[ped] - f.true_pose[:2]
    u = d / max(float(np.hypot(*d)), 1e-9)                      # robot -> pedestrian
    th = f.true_pose[2]
    v_robot = f.velocity[0] * np.array([np.cos(th), np.sin(th)])
    v_ped = f.ped_velocities[ped]
    half = fov_deg / 2.0
    return {"robot_speed": round(float(f.velocity[0]), 3), "ped_speed": round(float(np.hypot(*v_ped)), 3),
            "robot_approach": round(float(v_robot @ u), 3), "ped_approach": round(float(-v_ped @ u), 3),
            "bearing_deg": round(bearing(f), 1), "in_fov": bool(abs(bearing(f)) <= half),
            "in_fov_last_s": bool(all(abs(bearing(b)) <= half for b in before)),
            "distance": round(float(np.hypot(*d)), 3)}


def pick_goal(scenario, start_xy: np.ndarray, rng: np.random.Generator, goal_distance) -> tuple[np.ndarray, np.ndarray]:
    """A roadmap node at roadmap distance in ``goal_distance`` from the start -> (goal [2], path [P, 2])."""
    rm = scenario.roadmap
    d = np.hypot(*(rm.nodes - start_xy[None]).T)
    order = np.argsort(d)[:12]
    vis = scenario.line_of_sight(np.repeat(start_xy[None], len(order), 0), rm.nodes[order])
    s = int(order[np.argmax(vis)]) if vis.any() else int(order[0])
    total = rm.dist[s] + d[s]
    lo, hi = goal_distance
    cand = np.flatnonzero((total >= lo) & (total <= hi) & np.isfinite(total))
    if len(cand) == 0:
        cand = np.flatnonzero(np.isfinite(total) & (total >= min(lo, np.nanmax(total[np.isfinite(total)]))))
    g = int(rng.choice(cand))
    nodes = rm.nodes[rm.path(s, g)]
    return nodes[-1].copy(), np.vstack([start_xy[None], nodes])


def check_config(cfg: NavigationConfig) -> None:
    """ValueError (one line) for settings no trial can run with."""
    check_mode(cfg.mode)
    if cfg.trials < 1:
        raise ValueError(f"trials must be >= 1, got {cfg.trials}")
    if cfg.predict_every * 0.1 > cfg.prediction_timeout + 1e-9:
        raise ValueError(f"predict_every {cfg.predict_every} frames is longer than the prediction timeout "
                         f"{cfg.prediction_timeout} s: every grid would be stale before the next one")


def make_predictor(cfg: NavigationConfig, log=print):
    """The predictor a cell's config names -> (predictor, description): ``cfg.trivial`` (a
    :class:`TrivialPredictor`) or the model file ``cfg.model_path`` (:func:`load_predictor`)."""
    from .oracle import ORACLE_NOTE, ORACLES

    if cfg.trivial in ORACLES:       # built by TrialRunner on its own simulator
        return None, ORACLE_NOTE
    if cfg.trivial:
        return TrivialPredictor(cfg.trivial, device=cfg.device), f"trivial ({cfg.trivial})"
    pred, note = load_predictor(cfg.model_path, cfg.device, log=log, precision=cfg.precision, engine=cfg.engine)
    return pred, f"{note} (engine {pred.engine_name}, {cfg.precision})"


class TrialRunner:
    """One cell (mode, predictor, crowd density): the simulator, predictor and controller are built
    once; :meth:`run` plays trial k, which depends only on (seed, k), not on the trials run before.

    ``predictor``: a ready :class:`~sogmp_ros.core.pipeline.Predictor` (or anything with its
    ``predict``/``grid``/``model`` API) instead of :func:`make_predictor`."""

    def __init__(self, cfg: NavigationConfig, planner_cfg: DWAConfig | None = None,
                 costmap_cfg: CostmapConfig | None = None, log=print, predictor=None):
        from ..core.scan import ScanLayout
        from ..sim.runner import Simulation

        check_config(cfg)
        if planner_cfg is None or costmap_cfg is None:
            p, c, _ = load_planner_config()
            planner_cfg, costmap_cfg = planner_cfg or p, costmap_cfg or c
        self.cfg, self.planner_cfg, self.costmap_cfg = cfg, planner_cfg, costmap_cfg
        self.sim = sim = Simulation(cfg.scenario, seed=cfg.seed, num_peds=cfg.num_peds)
        lid = sim.lidar
        layout = ScanLayout.from_fields(lid.angle_min, lid.angle_increment, lid.num_beams, lid.range_min,
                                        lid.range_max)
        self.runner, self.model_note, self.history = None, "none (mode dwa)", 10
        if MODES[cfg.mode]:
            from .oracle import ORACLE_NOTE, ORACLES, OraclePredictor

            if cfg.trivial in ORACLES:
                predictor, self.model_note = OraclePredictor(sim, device=cfg.device), ORACLE_NOTE
            elif predictor is None:
                predictor, self.model_note = make_predictor(cfg, log)
            else:
                self.model_note = f"given ({type(predictor).__name__})"
            self.history = int(getattr(predictor.model.cfg, "history", 10) or 10)
            self.runner = PredictionRunner(predictor, layout, history=self.history, horizon=cfg.horizon,
                                           samples=cfg.samples, predict_every=cfg.predict_every, seed=cfg.seed,
                                           steps=costmap_cfg.prediction_timing == "matched")
        self.ctrl = PlannerController(cfg.mode, planner_cfg, costmap_cfg, self.runner, clock=lambda: sim.time,
                                      prediction_timeout=cfg.prediction_timeout)
        sim.controller = self.ctrl
        self.max_steps = int(round(cfg.time_limit / sim.dt))

    @property
    def num_peds(self) -> int:
        return self.sim.num_peds

    def run(self, k: int, observer=None) -> TrialResult:
        """Trial k: simulator episode k, a seeded goal, ``history`` frames standing still, then drive.

        ``observer(i, frame, runner)``, if given, is called after every driving step i (0-based) with
        the simulator's :class:`~sogmp_ros.sim.runner.Frame` of that step (the state the controller
        planned from) and this runner; it must only read (planner/render.py records trials with it)."""
        from ..sim.robot import wrap_angle

        sim, ctrl, runner, cfg = self.sim, self.ctrl, self.runner, self.cfg
        sim.reset(episode=k, length=self.max_steps + self.history + 10, start_time=0.0)
        rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, k, 1]))
        start = sim.robot.pose[:2].copy()
        goal, path = pick_goal(sim.scenario, start, rng, cfg.goal_distance)
        ahead = path[1] if np.hypot(*(path[1] - start)) > 0.3 or len(path) < 3 else path[2]
        sim.robot.pose[2] = float(wrap_angle(math.atan2(ahead[1] - start[1], ahead[0] - start[0])))
        sim.odom_pose = sim.robot.pose.copy()
        if runner is not None:
            runner.reset()
        ctrl.set_goal(goal, path)
        ctrl.hold = True
        for _ in range(self.history):     # stand still while the predictor's window fills
            sim.step()
        ctrl.hold = False
        length, outcome, steps, hit, contact = 0.0, "timeout", self.max_steps, "", {}
        recent = deque(maxlen=10)            # the last second of frames, for contact_record
        for i in range(self.max_steps):
            prev = sim.robot.pose[:2].copy()
            frame = sim.step()
            recent.append(frame)
            if observer is not None:
                observer(i, frame, self)
            length += float(np.hypot(*(sim.robot.pose[:2] - prev)))
            if sim.collided:
                outcome, steps, hit = "collision", i + 1, sim.collided_with
                if hit == "pedestrian":
                    contact = contact_record(list(recent), sim.robot.pose, sim.lidar.fov_deg)
                break
            if np.hypot(*(sim.robot.pose[:2] - goal)) < self.planner_cfg.xy_goal_tolerance:
                outcome, steps = "success", i + 1
                break
        t = steps * sim.dt
        return TrialResult(k, outcome == "success", outcome, round(t, 3), round(length, 4),
                           round(length / t if t > 0 else 0.0, 4), start.round(4).tolist(), goal.round(4).tolist(),
                           dict(ctrl.statuses), runner.calls if runner is not None else 0, hit, contact)


def summarize_trials(cfg: NavigationConfig, results: list[TrialResult], num_peds: int, model_note: str,
                     planner_cfg: DWAConfig, costmap_cfg: CostmapConfig) -> dict:
    """One cell's trials -> the summary dict of :func:`run_trials` (figures + per-trial records)."""
    ok = [r for r in results if r.success]

    def avg(xs):
        return round(float(np.mean(xs)), 4) if xs else None

    return {
        "mode": cfg.mode, "scenario": cfg.scenario, "peds": num_peds, "trials": len(results), "seed": cfg.seed,
        "success_rate": round(len(ok) / len(results), 4),
        "average_time_s": avg([r.time for r in ok]),
        "average_length_m": avg([r.length for r in ok]),
        "average_speed_mps": avg([r.speed for r in ok]),
        "collisions": sum(r.outcome == "collision" for r in results),
        "timeouts": sum(r.outcome == "timeout" for r in results),
        "collisions_with_pedestrians": sum(r.collided_with == "pedestrian" for r in results),
        "model": model_note, "layers": ["observed", *MODES[cfg.mode]],
        "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
        "planner": asdict(planner_cfg), "costmap": asdict(costmap_cfg),
        "per_trial": [asdict(r) for r in results],
    }


def run_trials(cfg: NavigationConfig, planner_cfg: DWAConfig | None = None, costmap_cfg: CostmapConfig | None = None,
               progress: bool = False, log=print, predictor=None) -> dict:
    """Run ``cfg.trials`` seeded trials in one mode -> summary dict (figures + per-trial records).

    ``predictor``: a ready :class:`~sogmp_ros.core.pipeline.Predictor` (or anything with its
    ``predict``/``grid``/``model`` API) instead of loading ``cfg.model_path``."""
    cell = TrialRunner(cfg, planner_cfg, costmap_cfg, log=log, predictor=predictor)
    results: list[TrialResult] = []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=cfg.trials, desc=f"navigate {cfg.mode}", unit="trial", dynamic_ncols=True, file=sys.stderr)
    for k in range(cfg.trials):
        results.append(cell.run(k))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(success=f"{sum(r.success for r in results)}/{len(results)}")
    if bar is not None:
        bar.close()
    return summarize_trials(cfg, results, cell.num_peds, cell.model_note, cell.planner_cfg, cell.costmap_cfg)


def format_summary(s: dict) -> str:
    def f(x, spec):
        return "n/a" if x is None else format(x, spec)
    return (f"mode {s['mode']}: success rate {s['success_rate']:.2f} ({round(s['success_rate'] * s['trials'])}/"
            f"{s['trials']}; {s['collisions']} collisions, {s['timeouts']} timeouts), "
            f"average time {f(s['average_time_s'], '.2f')} s, average length {f(s['average_length_m'], '.2f')} m, "
            f"average speed {f(s['average_speed_mps'], '.2f')} m/s (averages over successful trials); "
            f"predictor: {s['model']}")


# ------------------------------------------------------------------------------------------------ CLI
def add_navigate_arguments(g) -> None:
    """The ``sogmp sim --navigate`` flags (``--scenario``, ``--seed``, ``--peds`` and ``--workers`` are
    the sim's own)."""
    from pathlib import Path

    g.add_argument("--navigate", action="store_true",
                   help="run closed-loop planner trials (random seeded start/goal pairs) instead of writing data; "
                        "prints success rate, average time, path length and speed")
    g.add_argument("--mode", choices=tuple(MODES), default=None,
                   help="planner costmap layers: dwa (observed), dwa_p (+ prediction), dwa_pu (+ prediction and "
                        "uncertainty; default)")
    g.add_argument("--methods", nargs="+", action="extend", default=None, metavar="M",
                   help="benchmark several methods on the same trials (instead of --mode): dwa, dwa_p, dwa_pu "
                        "or MODE:PREDICTOR, PREDICTOR = last-frame, oracle (the simulator's future), student, a packaged model name or a model "
                        "file; prints a table with Wilson intervals and McNemar tests")
    g.add_argument("--densities", type=int, nargs="+", action="extend", default=None, metavar="K",
                   help="crowd sizes to benchmark, each on the same trials (instead of --peds K)")
    g.add_argument("--mcnemar", nargs=2, action="append", default=None, metavar=("A", "B"),
                   help="also test method A against B (exact McNemar; every dwa_pu method is tested against "
                        "dwa when dwa runs); repeatable")
    g.add_argument("--trials", type=int, default=None, help="number of trials (default 10)")
    g.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="write the figures and per-trial records")
    g.add_argument("--model", default=None, metavar="PATH",
                   help="SOGMP model file for dwa_p/dwa_pu (default: the packaged sogmp model; random weights "
                        "with a warning when there is none)")
    g.add_argument("--predict-every", type=int, default=5, metavar="K",
                   help="run the predictor every K frames (default 5 = 2 Hz; 1 = every frame as in the paper; "
                        "CPU inference takes ~1-3 s per call)")
    g.add_argument("--samples", type=int, default=4, metavar="S",
                   help="SOGMP samples per prediction (default 4; the paper uses 8)")
    g.add_argument("--precision", choices=("fp32", "bf16"), default="fp32",
                   help="predictor precision on the CPU (bf16 needs AMX/AVX512-BF16; ~1.6x faster here)")
    g.add_argument("--engine", choices=("auto", "torch", "onnxruntime", "openvino"), default="auto",
                   help="what runs the predictor's rollouts, as the node's engine parameter (default auto: "
                        "OpenVINO's fused graph for the sampling models on the CPU when installed, else torch)")
    g.add_argument("--time-limit", type=float, default=60.0, metavar="SEC", help="seconds per trial (default 60)")
    g.add_argument("--goal-distance", type=float, nargs=2, default=(4.0, 7.0), metavar=("MIN", "MAX"),
                   help="start-goal distance along the roadmap in m (default 4 7)")
    g.add_argument("--planner-config", default=None, metavar="YAML",
                   help="planner parameters (default: config/planner.yaml)")
    g.add_argument("--gif", type=Path, default=None, metavar="FILE",
                   help="record one trial (--trial K) of one method (--mode M or --methods M) at one density and "
                        "render it as an animated GIF (planner/render.py), with --gif-compare's path of the same "
                        "paired trial")
    g.add_argument("--trial", type=int, default=0, metavar="K", help="the trial --gif records (default 0)")
    g.add_argument("--gif-compare", default="dwa", metavar="M",
                   help="method whose path of the same trial the GIF also draws (default dwa; 'none': no other)")
    g.add_argument("--gif-every", type=int, default=2, metavar="N", help="GIF frame every N steps (default 2)")
    g.add_argument("--gif-dpi", type=int, default=72, metavar="DPI", help="GIF resolution (default 72)")


def _benchmark_plan(args):
    """--mode/--methods, --peds/--densities, --mcnemar -> (methods, densities, pairs, is a benchmark);
    ValueError (one line) for a bad combination, method or predictor."""
    from .benchmark import parse_methods

    methods_flag = getattr(args, "methods", None)
    densities_flag = getattr(args, "densities", None)
    pairs = [tuple(p) for p in (getattr(args, "mcnemar", None) or [])]
    if methods_flag and args.mode:
        raise ValueError("give --mode M or --methods M [M ...], not both")
    if densities_flag and args.peds is not None:
        raise ValueError("give --peds K or --densities K [K ...], not both")
    methods = parse_methods(methods_flag or [args.mode or "dwa_pu"], args.model)
    densities = densities_flag or [args.peds]
    bad = next((d for d in densities if d is not None and d < 0), None)
    if bad is not None:
        raise ValueError(f"--peds/--densities must be >= 0, got {bad}")
    if len(set(densities)) < len(densities):
        raise ValueError(f"--densities repeats a value: {' '.join(map(str, densities))}")
    labels = [m.label for m in methods]
    for a, b in pairs:
        if a == b or a not in labels or b not in labels:
            raise ValueError(f"--mcnemar {a} {b}: needs two different methods of --methods ({' '.join(labels)})")
    return methods, densities, pairs, bool(methods_flag or densities_flag or pairs)


def run_cli(args) -> int:
    """``sogmp sim --navigate ...`` -> exit code."""
    from . import benchmark

    def error(msg: str, code: int = 2) -> int:
        print(f"sogmp sim: error: {msg}", file=sys.stderr)
        return code

    if not args.navigate:
        return error("--mode/--methods/--trials/--json are navigation flags: add --navigate")
    trials = 10 if args.trials is None else args.trials
    if trials < 1:
        return error(f"--trials must be >= 1, got {trials}")
    if args.predict_every < 1 or args.samples < 1:
        return error("--predict-every and --samples must be >= 1")
    if not (args.time_limit > 0 and math.isfinite(args.time_limit)):
        return error(f"--time-limit must be > 0, got {args.time_limit}")
    lo, hi = args.goal_distance
    if not 0 < lo <= hi:
        return error(f"--goal-distance needs 0 < MIN <= MAX, got {lo} {hi}")
    try:
        methods, densities, pairs, is_benchmark = _benchmark_plan(args)
    except ValueError as e:
        return error(str(e))
    try:
        planner_cfg, costmap_cfg, _ = load_planner_config(args.planner_config)
    except ValueError as e:
        return error(str(e), 1)
    base = NavigationConfig(scenario=args.scenario, trials=trials, seed=args.seed, time_limit=args.time_limit,
                            goal_distance=(lo, hi), predict_every=args.predict_every, samples=args.samples,
                            precision=args.precision, engine=args.engine)
    workers = getattr(args, "workers", 1) or 1
    log = (lambda m: print(m, file=sys.stderr))
    from ..core.models import ModelLoadError
    if getattr(args, "gif", None) is not None:
        try:
            return _gif_cli(args, methods, densities, base, planner_cfg, costmap_cfg, log, error)
        except ModelLoadError as e:
            return error(str(e), 1)
        except ValueError as e:
            return error(str(e))
    try:
        if is_benchmark:
            doc = benchmark.run_benchmark(methods, densities, base, planner_cfg, costmap_cfg, workers=workers,
                                          pairs=pairs, progress=True, log=log)
            text = benchmark.format_table(doc)
        else:
            cfg = methods[0].config(base, densities[0])
            cell = benchmark.run_cells([cfg], planner_cfg, costmap_cfg, workers, progress=True, log=log,
                                       desc=f"navigate {cfg.mode}")[0]
            doc = summarize_trials(cfg, cell["results"], cell["peds"], cell["model"], planner_cfg, costmap_cfg)
            text = format_summary(doc)
    except ModelLoadError as e:
        return error(str(e), 1)
    except ValueError as e:
        return error(str(e))
    print(text)
    if args.json is not None:
        benchmark.write_json(args.json, doc)
        print(f"json: {args.json}")
    return 0


def _gif_cli(args, methods, densities, base, planner_cfg, costmap_cfg, log, error) -> int:
    """``--gif FILE --trial K``: record trial K of the one method (and of --gif-compare), render the GIF."""
    from .benchmark import parse_method
    from .render import record_trial, render_gif

    if len(methods) != 1 or len(densities) != 1:
        return error("--gif records one method at one density: give one --mode/--methods and one --peds/--densities")
    if args.json is not None:
        return error("--gif records one trial and writes no --json: run the benchmark without --gif for the JSON")
    if args.trial < 0 or args.gif_every < 1 or args.gif_dpi < 10:
        return error(f"--gif needs --trial >= 0, --gif-every >= 1 and --gif-dpi >= 10 (got {args.trial}, "
                     f"{args.gif_every}, {args.gif_dpi})")
    method, peds = methods[0], densities[0]
    other = None if args.gif_compare in (None, "none", method.label) else parse_method(args.gif_compare, args.model)
    rec = record_trial(method.config(base, peds), args.trial, planner_cfg, costmap_cfg, label=method.label, log=log)
    print(f"{method.label}, {rec.peds} peds, trial {args.trial} (seed {base.seed}): {rec.result.outcome} at "
          f"{rec.result.time:.1f} s, {rec.result.length:.2f} m")
    cmp = None
    if other is not None:
        cmp = record_trial(other.config(base, peds), args.trial, planner_cfg, costmap_cfg, label=other.label, log=log)
        print(f"{other.label}, same trial: {cmp.result.outcome} at {cmp.result.time:.1f} s, {cmp.result.length:.2f} m")
    out = render_gif(rec, args.gif, compare=cmp, every=args.gif_every, dpi=args.gif_dpi)
    print(f"gif: {out} ({out.stat().st_size / 1e6:.2f} MB)")
    return 0
