"""Record one navigation trial and render it as an animated GIF (``sogmp sim --navigate --gif``).

:func:`record_trial` plays trial k of one cell (navigate.py's :class:`TrialRunner`) with an observer
that only reads: per driving step the true robot pose, the pedestrians, the DWA trajectory chosen and
the prediction grids (mean, std) that the step's costmap used (None when there was none, or it was
older than the prediction timeout). The trial's :class:`TrialResult` is the same as without
recording (test/test_nav_render.py).

:func:`render_gif` draws every ``every``-th step with matplotlib (Agg) and writes the GIF with Pillow:

- left, the world: walls, pedestrians (body discs, the radius the simulator's contact test uses),
  the robot's footprint and heading, its path so far, the global route and the goal; the prediction
  grid of that step laid into the world, cells above the planner's ``prediction_threshold`` (red) and
  ``uncertainty_threshold`` (orange) -- the cells that get Gaussian costs (costmap.py);
  optionally a second recording of the same paired trial (e.g. plain DWA): its whole path dashed,
  its robot at the same trial time as a grey disc, and an x where it collided;
- right, the prediction grids as the planner received them, in the frame of the predicted robot
  pose (t + horizon; forward = up, the robot at the bottom centre): mean p with the threshold contour,
  std sigma with the uncertainty-threshold contour.

ROS-free; matplotlib is imported only when rendering.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.occgrid import GridMessage, from_grid_message
from .costmap import MODES
from .navigate import NavigationConfig, TrialResult, TrialRunner


@dataclass
class TrialRecording:
    """One recorded trial: per driving step i (0..T-1) the state the controller planned from."""
    label: str                           # method label, e.g. dwa_pu:student
    mode: str
    peds: int
    trial: int
    seed: int
    dt: float
    result: TrialResult
    poses: np.ndarray                    # [T + 1, 3] true poses: before each step, then the final one
    pedestrians: list                    # T x [K, 2]
    plans: list                          # T x ([P, 2] chosen DWA trajectory | None)
    statuses: list                       # T x planner status (ok | recovery | blocked | goal_reached)
    mean: list                           # T x (GridMessage | None) used by the costmap
    std: list
    goal: np.ndarray                     # [2]
    path: np.ndarray                     # [N, 2] global route
    walls: np.ndarray                    # [S, 4] wall segments (glass included)
    glass: np.ndarray                    # [G, 4] the glass ones (no lidar echo)
    bounds: tuple                        # scenario bounds (x0, y0, x1, y1)
    robot_radius: float
    ped_radius: float
    prediction_threshold: float
    uncertainty_threshold: float
    notes: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return len(self.pedestrians)

    @property
    def length(self) -> float:
        """m travelled (the same sum as TrialRunner.run)."""
        return float(sum(np.hypot(*(b[:2] - a[:2])) for a, b in zip(self.poses[:-1], self.poses[1:])))


class TrialRecorder:
    """The observer of :meth:`TrialRunner.run`: copies what it reads, changes nothing."""

    def __init__(self):
        self.poses, self.peds, self.plans, self.statuses, self.mean, self.std = [], [], [], [], [], []

    def __call__(self, i: int, frame, cell: TrialRunner) -> None:
        ctrl = cell.ctrl
        self.poses.append(np.array(frame.true_pose, dtype=np.float64))
        self.peds.append(np.array(frame.pedestrians, dtype=np.float64).reshape(-1, 2))
        last = ctrl.last
        traj = None if last is None or last.trajectory is None else np.array(last.trajectory[:, :2])
        self.plans.append(traj)
        self.statuses.append(None if last is None else last.status)
        mean, std = ctrl.grids
        self.mean.append(mean)
        self.std.append(std)

    def finish(self, cell: TrialRunner, result: TrialResult, label: str | None = None) -> TrialRecording:
        sim, cfg = cell.sim, cell.cfg
        scen = sim.scenario
        glass = [np.c_[g, np.roll(g, -1, axis=0)] for g in getattr(scen, "glass", [])]
        return TrialRecording(
            label=label or cfg.mode, mode=cfg.mode, peds=cell.num_peds, trial=result.trial, seed=cfg.seed,
            dt=sim.dt, result=result, poses=np.array(self.poses + [sim.robot.pose.copy()]).reshape(-1, 3),
            pedestrians=self.peds, plans=self.plans, statuses=self.statuses, mean=self.mean, std=self.std,
            goal=np.array(cell.ctrl.goal), path=np.array(cell.ctrl.path), walls=np.array(scen.segments),
            glass=np.concatenate(glass) if glass else np.zeros((0, 4)), bounds=tuple(scen.bounds),
            robot_radius=float(sim.profile.radius), ped_radius=float(sim.social.body_radius),
            prediction_threshold=cell.costmap_cfg.prediction_threshold,
            uncertainty_threshold=cell.costmap_cfg.uncertainty_threshold,
            notes={"model": cell.model_note})


def record(cell: TrialRunner, k: int, label: str | None = None) -> TrialRecording:
    """Play trial k of a ready cell, recording it."""
    rec = TrialRecorder()
    result = cell.run(k, observer=rec)
    return rec.finish(cell, result, label)


def record_trial(cfg: NavigationConfig, k: int, planner_cfg=None, costmap_cfg=None, predictor=None,
                 label: str | None = None, log=print) -> TrialRecording:
    """Trial k of the cell ``cfg`` (navigate.py), recorded."""
    return record(TrialRunner(cfg, planner_cfg, costmap_cfg, log=log, predictor=predictor), k, label)


# ------------------------------------------------------------------------------------------ rendering
def _view(recs, margin: float = 1.5):
    pts = np.concatenate([np.concatenate([r.poses[:, :2], r.path, r.goal[None]]) for r in recs])
    lo, hi = pts.min(0) - margin, pts.max(0) + margin
    x0, y0, x1, y1 = recs[0].bounds
    lo, hi = np.maximum(lo, [x0 - 0.3, y0 - 0.3]), np.minimum(hi, [x1 + 0.3, y1 + 0.3])
    side = max(hi - lo)   # square view: the panel keeps its shape whatever the trial's direction
    c = (lo + hi) / 2
    return c - side / 2, c + side / 2


def _free_corner(ax, recs) -> str:
    """The corner of the world panel furthest from every path point (for the legend)."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    pts = np.concatenate([np.concatenate([r.poses[:, :2], r.path, r.goal[None]]) for r in recs])
    corners = {"upper left": (x0, y1), "upper right": (x1, y1), "lower left": (x0, y0), "lower right": (x1, y0)}
    return max(corners, key=lambda k: np.hypot(*(pts - corners[k]).T).min())


def _grid_values(msg: GridMessage | None, encoding: str):
    return None if msg is None else from_grid_message(msg, encoding)


def render_gif(rec: TrialRecording, path, compare: TrialRecording | None = None, every: int = 2, dpi: int = 72,
               fps: int = 10, hold_end: int = 8, std_max: float | None = None, title: str | None = None) -> Path:
    """Animated GIF of ``rec`` (module docstring); ``compare``: another method's recording of the same
    paired trial drawn as a ghost. Every ``every``-th step at ``fps`` frames per second (10 with
    ``every`` 2: twice real time), the final pose held ``hold_end`` frames longer."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image
    from matplotlib.collections import EllipseCollection, LineCollection
    from matplotlib.patches import Circle, Patch
    from matplotlib.transforms import Affine2D

    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    path = Path(path)
    T = rec.steps
    idx = list(range(0, T, every))
    idx.append(T)                               # the final pose (goal reached / collision)
    pthr, uthr = rec.prediction_threshold, rec.uncertainty_threshold
    stds = [s for s in (_grid_values(m, "std") for m in rec.std) if s is not None]
    if std_max is None:
        q = max((float(np.nanpercentile(s, 99.5)) for s in stds), default=0.0)
        std_max = float(max(2.5 * uthr, q, 1e-3))

    W, H = 8.8, 5.2                               # inches: a square world panel, two grid panels
    fig = plt.figure(figsize=(W, H), dpi=dpi)
    side = 4.45
    ax = fig.add_axes([0.5 / W, 0.3 / H, side / W, side / H])
    g_side, g_x = 1.85, 0.5 / W + side / W + 0.75 / W
    axm = fig.add_axes([g_x, 2.75 / H, g_side / W, g_side / H])
    axs = fig.add_axes([g_x, 0.45 / H, g_side / W, g_side / H])
    caxes = {axm: fig.add_axes([g_x + (g_side + 0.1) / W, 2.75 / H, 0.1 / W, g_side / H]),
             axs: fig.add_axes([g_x + (g_side + 0.1) / W, 0.45 / H, 0.1 / W, g_side / H])}

    # --- world panel, static parts
    lo, hi = _view([rec] + ([compare] if compare is not None else []))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)
    ax.add_collection(LineCollection(rec.walls.reshape(-1, 2, 2), colors="k", linewidths=1.2))
    if len(rec.glass):
        ax.add_collection(LineCollection(rec.glass.reshape(-1, 2, 2), colors="tab:cyan", linewidths=1.5))
    ax.plot(rec.path[:, 0], rec.path[:, 1], ":", color="0.55", lw=1, label="global route")
    ax.plot(*rec.goal, marker="*", ms=13, color="gold", mec="k", ls="none", zorder=7, label="goal")
    ax.plot(*rec.poses[0, :2], "s", ms=5, color="tab:green", zorder=7)

    short = {"dwa": "DWA", "dwa_p": "DWA-P", "dwa_pu": "DWA-PU"}
    name = short.get(rec.mode, rec.mode) + (f" ({rec.label.split(':', 1)[1]})" if ":" in rec.label else "")
    long_name = name + (f", std threshold {uthr:g}" if "uncertainty" in MODES.get(rec.mode, ()) else "")
    ghost = ghost_mark = None
    if compare is not None:
        cname = short.get(compare.mode, compare.mode)
        ax.plot(compare.poses[:, 0], compare.poses[:, 1], "--", color="tab:purple", lw=1.3, alpha=0.8,
                label=f"{cname}: whole path ({compare.result.outcome} at {compare.result.time:.1f} s)")
        ghost = Circle(compare.poses[0, :2], compare.robot_radius, fc="tab:purple", ec="none", alpha=0.35, zorder=5)
        ax.add_patch(ghost)
        if compare.result.outcome == "collision":
            ghost_mark = [ax.plot(*compare.poses[-1, :2], "x", color="tab:purple", ms=11, mew=2.5, zorder=8,
                                  visible=False)[0],
                          ax.annotate(f"{cname} collides", compare.poses[-1, :2], xytext=(8, -12),
                                      textcoords="offset points", fontsize=7, color="tab:purple", zorder=9,
                                      visible=False)]

    # prediction cells above the thresholds, laid into the world through the grid's rotated origin
    g0 = next((m for m in rec.mean if m is not None), None)
    extent = (0, 1, 0, 1) if g0 is None else (0, g0.width * g0.resolution, 0, g0.height * g0.resolution)
    over = ax.imshow(np.zeros((2, 2, 4)), origin="lower", extent=extent, interpolation="nearest", zorder=2)
    peds = EllipseCollection(np.full(len(rec.pedestrians[0]), 2 * rec.ped_radius),
                             np.full(len(rec.pedestrians[0]), 2 * rec.ped_radius), np.zeros(len(rec.pedestrians[0])),
                             units="xy", offsets=rec.pedestrians[0], offset_transform=ax.transData,
                             facecolors="tab:blue", edgecolors="navy", linewidths=0.5, alpha=0.55, zorder=4)
    ax.add_collection(peds)
    (trail,) = ax.plot([], [], "-", color="tab:green", lw=2, zorder=6, label=f"{name}: path so far")
    (plan,) = ax.plot([], [], "-", color="lime", lw=1, zorder=6)
    robot = Circle(rec.poses[0, :2], rec.robot_radius, fc="tab:green", ec="k", lw=0.8, zorder=7)
    ax.add_patch(robot)
    (heading,) = ax.plot([], [], "k-", lw=1.5, zorder=8)
    (mark,) = ax.plot([], [], "x", color="red", ms=12, mew=2.5, zorder=9)
    handles, _ = ax.get_legend_handles_labels()
    handles += [Patch(fc=(0.85, 0.1, 0.1, 0.6), label=f"predicted p > {pthr:g}"),
                Patch(fc=(1.0, 0.6, 0.0, 0.45), label=f"std > {uthr:g}"),
                Patch(fc="tab:blue", alpha=0.55, label="pedestrians")]
    ax.legend(handles=handles, loc=_free_corner(ax, [rec] + ([compare] if compare is not None else [])),
              fontsize=6.5, framealpha=0.85)

    # --- grid panels (frame of the predicted pose: forward up, left = +y on the left)
    def grid_axes(a, label, vmax, cmap):
        if g0 is None:
            ext = (-3.2, 3.2, 0, 6.4)
        else:
            ext = (-g0.height * g0.resolution / 2, g0.height * g0.resolution / 2, 0, g0.width * g0.resolution)
        # grid [i = x forward, j = y left] as the image: rows = x (up), columns = y, the y axis
        # reversed so that the robot's left is on the left
        im = a.imshow(np.zeros((2, 2)), origin="lower", extent=ext, vmin=0, vmax=vmax, cmap=cmap,
                      interpolation="nearest")
        a.set_xlim(ext[1], ext[0])
        a.set_title(label, fontsize=7.5)
        a.tick_params(labelsize=6)
        a.plot([0], [0.05], "^", color="lime", ms=6, mec="k")
        fig.colorbar(im, cax=caxes[a]).ax.tick_params(labelsize=6)
        return im, ext

    imm, ext = grid_axes(axm, f"prediction mean p (contour {pthr:g})", 1.0, "Greys")
    ims, _ = grid_axes(axs, f"prediction std sigma (contour {uthr:g})", std_max, "magma")
    axs.set_xlabel("y [m] (robot frame at t + horizon)", fontsize=7)
    contours: list = []
    sup = fig.suptitle("", fontsize=10)

    def draw(f):
        nonlocal contours
        for c in contours:
            c.remove()
        contours = []
        i = min(f, T - 1) if T else 0
        pose = rec.poses[f]
        robot.center = tuple(pose[:2])
        heading.set_data([pose[0], pose[0] + 0.4 * np.cos(pose[2])], [pose[1], pose[1] + 0.4 * np.sin(pose[2])])
        trail.set_data(rec.poses[:f + 1, 0], rec.poses[:f + 1, 1])
        if T:
            peds.set_offsets(rec.pedestrians[i])
        pl = rec.plans[i] if T and f < T else None
        plan.set_data(*(pl.T if pl is not None else ([], [])))
        end = f >= T
        mark.set_data(*(([pose[0]], [pose[1]]) if end and rec.result.outcome == "collision" else ([], [])))
        if ghost is not None:
            j = min(f, compare.steps)
            ghost.center = tuple(compare.poses[j, :2])
            for a in ghost_mark or ():
                a.set_visible(f >= compare.steps)
        m = _grid_values(rec.mean[i], "probability") if T else None
        s = _grid_values(rec.std[i], "std") if T else None
        if m is not None and not end:
            msg = rec.mean[i]
            rgba = np.zeros((*m.T.shape, 4))
            if s is not None and "uncertainty" in MODES.get(rec.mode, ()):
                rgba[np.nan_to_num(s.T, nan=-1) > uthr] = (1.0, 0.6, 0.0, 0.45)
            rgba[np.nan_to_num(m.T, nan=-1) > pthr] = (0.85, 0.1, 0.1, 0.6)
            over.set_data(rgba)
            over.set_extent((0, msg.width * msg.resolution, 0, msg.height * msg.resolution))
            over.set_transform(Affine2D().rotate(msg.origin_yaw).translate(msg.origin_x, msg.origin_y) + ax.transData)
            over.set_visible(True)
        else:
            over.set_visible(False)
        for im, v, thr, a in ((imm, m, pthr, axm), (ims, s, uthr, axs)):
            if v is None or end:
                im.set_data(np.full((2, 2), np.nan))
                continue
            im.set_data(v)
            vv = np.nan_to_num(v, nan=0.0)
            if vv.max() > thr > vv.min():
                ys = ext[0] + (np.arange(v.shape[1]) + 0.5) * (ext[1] - ext[0]) / v.shape[1]
                xs = ext[2] + (np.arange(v.shape[0]) + 0.5) * (ext[3] - ext[2]) / v.shape[0]
                contours.append(a.contour(ys, xs, vv, levels=[thr], colors="tab:red" if a is axm else "cyan",
                                          linewidths=0.8))
        t = f * rec.dt
        status = "" if end or not T else f", planner {rec.statuses[i]}"
        outcome = f" -- {rec.result.outcome} at {rec.result.time:.1f} s" if end else ""
        sup.set_text(title or f"{long_name}, {rec.peds} peds, trial {rec.trial} (seed {rec.seed}):  "
                              f"t = {t:4.1f} s{status}{outcome}")
        return ()

    # each frame drawn once (matplotlib's FuncAnimation + PillowWriter draws it twice), the last one held
    images = []
    try:
        for f in idx:
            draw(f)
            fig.canvas.draw()
            images.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3]))
    finally:
        plt.close(fig)
    step_ms = int(round(1000 / fps))
    durations = [step_ms] * (len(images) - 1) + [step_ms * (1 + max(0, hold_end))]
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)
    return path
