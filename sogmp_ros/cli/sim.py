"""`sogmp sim`: run the crowd simulator, write a dataset directory, a rosbag and/or a preview GIF.

Examples::

    sogmp sim --scenario lobby --frames 94891 --seed 0 --out data/lobby --workers 2
    sogmp sim --scenario lobby --frames 300 --seed 1 --bag demo.bag --bag-format ros1 --topics scand-jackal
    sogmp sim --frames 200 --preview lobby.gif
    sogmp sim --scenario office --profile hokuyo-urg-04lx --robot turtlebot2 --frames 5000 --out data/office_urg
    sogmp sim --scenario office --profile random --robot random --frames 40000 --out data/office_mix --workers 2

    sogmp sim --navigate --mode dwa_pu --peds 35 --trials 10 --seed 0 --json nav.json
    sogmp sim --navigate --methods dwa_pu:student --peds 35 --trial 75 --gif trial75.gif   # one trial, drawn

``--navigate`` runs closed-loop planner trials instead (see sogmp_ros/planner/navigate.py).

``--profile`` / ``--robot`` name sensor / robot profiles of real devices (sogmp_ros/sim/profiles.py).
With a list or ``random`` a profile pair is drawn per episode (seeded) and ``--out DIR`` becomes a
dataset collection: one dataset directory per sensor profile (a dataset has one beam layout) under
DIR, listed in ``DIR/collection.json``; ``sogmp train --data DIR`` takes all of them.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def _episode_frames(text: str):
    """'F' (fixed) or 'LO,HI' (uniform range)."""
    try:
        parts = [int(x) for x in text.replace(":", ",").split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected F or LO,HI frames, got {text!r}") from None
    if len(parts) == 1 and parts[0] >= 20:
        return parts[0]
    if len(parts) == 2 and 20 <= parts[0] <= parts[1]:
        return tuple(parts)
    raise argparse.ArgumentTypeError(f"episode length must be >= 20 frames (F or LO,HI), got {text!r}")


def _positive_int(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return v


def add_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("world")
    g.add_argument("--scenario", choices=("lobby", "outdoor", "indoor", "office"), default="lobby",
                   help="world and robot: lobby (Turtlebot2), outdoor (Jackal), indoor (Spot), office (Turtlebot2; "
                        "rooms, doorways, furniture, glass, standing people); default lobby")
    g.add_argument("--profile", default=None, metavar="SENSOR|LIST|random",
                   help="sensor profile: hokuyo-urg-04lx, hokuyo-utm-30lx, velodyne-vlp16-2d, rplidar-a2, sick-tim571, ydlidar-x4; a "
                        "comma-separated list or 'random' draws one per episode (default: the scenario's lidar)")
    g.add_argument("--robot", default=None, metavar="ROBOT|LIST|random",
                   help="robot profile with odometry noise and bias drift: turtlebot2, jackal, spot, skid-rover; a list or "
                        "'random' draws one per episode (default: the scenario's robot, perfect odometry)")
    g.add_argument("--standing", type=float, default=None, metavar="FRACTION",
                   help="fraction of pedestrians standing still (default: the scenario's: office 0.25, else 0)")
    g.add_argument("--dark", type=float, default=None, metavar="FRACTION",
                   help="fraction of wall segments that are dark, seen only up to the lidar's dark range "
                        "(default: the scenario's: office 0.3, else 0)")
    g.add_argument("--frames", type=_positive_int, default=1000, help="frames to simulate at 10 Hz (default 1000)")
    g.add_argument("--seed", type=int, default=0, help="random seed; the same seed gives the same output (default 0)")
    g.add_argument("--peds", type=int, default=None, help="number of pedestrians (default: the scenario's: 34/40/20)")
    g.add_argument("--ped-shape", choices=("legs", "circle"), default="legs",
                   help="what the lidar sees of a pedestrian: two swinging legs (default) or one 0.25 m disc")
    g.add_argument("--episode-frames", type=_episode_frames, default=None, metavar="F|LO,HI",
                   help="episode length in frames, fixed or a uniform range (default 400,2500)")
    g.add_argument("--odom-noise", type=float, nargs=2, default=(0.0, 0.0), metavar=("SV", "SW"),
                   help="odometry velocity noise std (m/s, rad/s) per frame -> drifting poses (default 0 0)")
    g = parser.add_argument_group("lidar")
    g.add_argument("--beams", type=_positive_int, default=None, help="beam count (default 1080)")
    g.add_argument("--fov", type=float, default=None, metavar="DEG", help="field of view in degrees (default 270)")
    g.add_argument("--range-max", type=float, default=None, metavar="R", help="max range in m (default 30)")
    g.add_argument("--range-noise", type=float, default=None, metavar="STD", help="range noise std in m (default 0.01)")
    g = parser.add_argument_group("outputs")
    g.add_argument("--out", type=Path, default=None, help="dataset directory to write (docs/interfaces.md layout)")
    g.add_argument("--bag", type=Path, default=None, help="rosbag to write (.bag file for ros1, a directory for ROS 2)")
    g.add_argument("--bag-format", choices=("ros1", "sqlite3", "mcap"), default=None,
                   help="bag storage (default: ros1 if --bag ends in .bag, else mcap)")
    g.add_argument("--topics", choices=("default", "scand-jackal"), default="default",
                   help="topic names: /scan + /odom, or SCAND Jackal's /velodyne_2dscan + "
                        "/jackal_velocity_controller/odom")
    g.add_argument("--preview", type=Path, default=None, metavar="GIF", help="write an animated preview GIF")
    g.add_argument("--preview-frames", type=_positive_int, default=150, help="frames in the preview (default 150)")
    g.add_argument("--split-fractions", type=float, nargs=3, default=None, metavar=("TRAIN", "VAL", "TEST"),
                   help="frame fractions for the by-episode splits in meta.json (default: the paper's "
                        "67000/10891/17000; 0 0 1 marks a test-only set)")
    g.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    g.add_argument("--workers", type=_positive_int, default=1,
                   help="processes simulating episodes in parallel (output is identical for any count)")
    from sogmp_ros.planner.navigate import add_navigate_arguments
    add_navigate_arguments(parser.add_argument_group("navigation trials (--navigate)"))


def _error(msg: str, code: int = 1) -> int:
    print(f"sogmp sim: error: {msg}", file=sys.stderr)
    return code


def _lidar_config(args, default):
    from dataclasses import replace

    if all(v is None for v in (args.beams, args.fov, args.range_max, args.range_noise)):
        return default
    return replace(
        default,
        num_beams=args.beams if args.beams is not None else default.num_beams,
        fov_deg=args.fov if args.fov is not None else default.fov_deg,
        range_max=args.range_max if args.range_max is not None else default.range_max,
        noise_std=args.range_noise if args.range_noise is not None else default.noise_std,
        name="",
    )


def dataset_meta(sim) -> dict:
    """meta.json content for a simulator run (docs/interfaces.md keys at the top level)."""
    from sogmp_ros import __version__

    lid = sim.lidar
    meta = sim.meta()
    meta.update(version=__version__, angle_min=float(lid.angle_min), angle_increment=float(lid.angle_increment),
                num_beams=int(lid.num_beams), range_min=float(lid.range_min), range_max=float(lid.range_max),
                frame_ids={"odom": "odom", "base": "base_link", "scan": "base_link"})
    return meta


class _Preview:
    """Collects the first frames and renders them with matplotlib (PillowWriter)."""

    def __init__(self, sim, path: Path, max_frames: int):
        self.sim, self.path, self.max = sim, path, max_frames
        self.blocks: list[dict] = []
        self.n = 0

    def add(self, arrays: dict) -> None:
        if self.n >= self.max:
            return
        k = min(self.max - self.n, len(arrays["scans"]))
        self.blocks.append({key: v[:k] for key, v in arrays.items()})
        self.n += k

    def render(self) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.animation import FuncAnimation, PillowWriter
        from matplotlib.collections import LineCollection
        from matplotlib.patches import Circle

        data = {k: np.concatenate([b[k] for b in self.blocks]) for k in self.blocks[0]}
        sim = self.sim
        seg = sim.scenario.segments
        angles = sim.lidar.angles
        x0, y0, x1, y1 = sim.scenario.bounds
        fig, ax = plt.subplots(figsize=(6, 6 * (y1 - y0) / max(x1 - x0, 1e-6) + 0.3), dpi=80)
        ax.add_collection(LineCollection(seg.reshape(-1, 2, 2), colors="k", linewidths=1.2))
        ax.set_xlim(x0 - 0.5, x1 + 0.5)
        ax.set_ylim(y0 - 0.5, y1 + 0.5)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        hits = ax.scatter([], [], s=1.5, c="tab:red", label="lidar hits")
        peds = ax.scatter([], [], s=40, c="tab:blue", alpha=0.6, label="pedestrians")
        robot = Circle((0, 0), sim.profile.radius, color="tab:green", zorder=5, label="robot")
        ax.add_patch(robot)
        (heading,) = ax.plot([], [], "g-", lw=2, zorder=6)
        (grid,) = ax.plot([], [], "g--", lw=0.8, label="6.4 m local grid")
        title = ax.set_title("")
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
        corners = np.array([[0, -3.2], [6.4, -3.2], [6.4, 3.2], [0, 3.2], [0, -3.2]])

        def draw(i):
            x, y, th = data["true_poses"][i]
            c, s = np.cos(th), np.sin(th)
            r = data["scans"][i].astype(np.float64)
            ok = np.isfinite(r)
            hx = x + r[ok] * np.cos(th + angles[ok])
            hy = y + r[ok] * np.sin(th + angles[ok])
            hits.set_offsets(np.c_[hx, hy])
            peds.set_offsets(data["pedestrians"][i].reshape(-1, 2))
            robot.center = (x, y)
            heading.set_data([x, x + 0.5 * c], [y, y + 0.5 * s])
            g = corners @ np.array([[c, s], [-s, c]]) + [x, y]
            grid.set_data(g[:, 0], g[:, 1])
            v, w = data["velocities"][i]
            title.set_text(f"{sim.scenario.name}  episode {data['episodes'][i]}  t={data['stamps'][i]:.1f} s  "
                           f"v={v:.2f} m/s  w={w:.2f} rad/s")
            return hits, peds, robot, heading, grid, title

        anim = FuncAnimation(fig, draw, frames=len(data["scans"]), blit=False)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        anim.save(str(self.path), writer=PillowWriter(fps=10))
        plt.close(fig)


def run(args) -> int:
    if (args.navigate or args.mode or args.trials or args.json or getattr(args, "methods", None)
            or getattr(args, "densities", None) or getattr(args, "gif", None)):
        from sogmp_ros.planner.navigate import run_cli
        return run_cli(args)
    if args.out is None and args.bag is None and args.preview is None:
        return _error("nothing to write: give --out DIR, --bag PATH and/or --preview GIF", 2)
    if args.peds is not None and args.peds < 0:
        return _error(f"--peds must be >= 0, got {args.peds}", 2)
    for flag, val in (("--fov", args.fov), ("--range-max", args.range_max), ("--range-noise", args.range_noise)):
        if val is not None and (not np.isfinite(val) or val < 0 or (flag != "--range-noise" and val == 0)):
            return _error(f"{flag} must be a positive number, got {val}", 2)
    if args.fov is not None and args.fov > 360:
        return _error(f"--fov must be at most 360 degrees, got {args.fov}", 2)
    if args.split_fractions is not None and (min(args.split_fractions) < 0 or sum(args.split_fractions) <= 0):
        return _error(f"--split-fractions must be >= 0 with a positive sum, got {args.split_fractions}", 2)
    bag_format = args.bag_format
    if args.bag is not None and bag_format is None:
        bag_format = "ros1" if args.bag.suffix == ".bag" else "mcap"
    if args.bag is None and args.bag_format is not None:
        return _error("--bag-format needs --bag PATH", 2)

    from tqdm import tqdm

    from sogmp_ros.data.dataset import DatasetError, DatasetWriter
    from sogmp_ros.sim import profiles as P
    from sogmp_ros.sim.runner import Simulation, generate
    from sogmp_ros.sim.world import make_scenario

    scenario = make_scenario(args.scenario)
    try:
        sensors = P.resolve_profiles(args.profile, "sensor") if args.profile else None
        robots = P.resolve_profiles(args.robot, "robot") if args.robot else None
    except P.ProfileError as e:
        return _error(str(e), 2)
    for flag, val in (("--standing", args.standing), ("--dark", args.dark)):
        if val is not None and not 0 <= val <= 1:
            return _error(f"{flag} must be a fraction in [0, 1], got {val}", 2)
    if (sensors and len(sensors) > 1) or (robots and len(robots) > 1):
        return _run_collection(args, scenario, sensors, robots)
    try:
        lidar = _lidar_config(args, P.SENSORS[sensors[0]] if sensors else scenario.robot.lidar)
    except ValueError as e:
        return _error(str(e), 2)
    sim_kwargs = dict(scenario=args.scenario, seed=args.seed, num_peds=args.peds, lidar=lidar,
                      episode_frames=args.episode_frames, ped_shape=args.ped_shape,
                      odom_noise=tuple(args.odom_noise))
    if robots:
        sim_kwargs["robot"] = P.ROBOTS[robots[0]]
    for key in ("standing", "dark"):
        if getattr(args, key) is not None:
            sim_kwargs[key] = getattr(args, key)
    sim = Simulation(**sim_kwargs)
    meta = dataset_meta(sim)

    writer = bag = preview = None
    try:
        if args.out is not None:
            fractions = {} if args.split_fractions is None else {"split_fractions": tuple(args.split_fractions)}
            writer = DatasetWriter(args.out, args.frames, lidar.num_beams, meta,
                                   num_peds=sim.num_peds if sim.num_peds > 0 else None, overwrite=args.overwrite,
                                   **fractions)
        if args.bag is not None:
            from sogmp_ros.data.bags import BagError, BagWriter

            try:
                bag = BagWriter(args.bag, bag_format, lidar=lidar, topics=args.topics, overwrite=args.overwrite,
                                peds_frame="map" if any(args.odom_noise) else "odom")
            except BagError as e:
                return _error(str(e))
        if args.preview is not None:
            if args.preview.exists() and not args.overwrite:
                return _error(f"{args.preview}: exists (use --overwrite)")
            preview = _Preview(sim, args.preview, args.preview_frames)
    except DatasetError as e:
        return _error(str(e))

    with tqdm(total=args.frames, desc=f"sim {args.scenario}", unit="frame", dynamic_ncols=True) as bar:
        for block in generate(sim_kwargs, args.frames, workers=args.workers):
            if writer is not None:
                w = {k: block[k] for k in ("scans", "poses", "velocities", "stamps", "episodes")}
                if "pedestrians" in writer.arrays:
                    w["pedestrians"] = block["pedestrians"]
                writer.write(**w)
            if bag is not None:
                bag.write_arrays(block)
            if preview is not None:
                preview.add(block)
            bar.update(len(block["scans"]))
    if writer is not None:
        path = writer.close()
        print(f"dataset: {path} ({args.frames} frames, {lidar.num_beams} beams)")
    if bag is not None:
        print(f"bag: {bag.close()} ({bag_format}, topics {args.topics})")
    if preview is not None:
        preview.render()
        print(f"preview: {args.preview}")
    return 0


def _run_collection(args, scenario, sensors, robots) -> int:
    """A profile pair drawn per episode: one dataset directory per sensor profile under --out."""
    import json

    from tqdm import tqdm

    from sogmp_ros.data.dataset import DatasetError, DatasetWriter
    from sogmp_ros.sim import profiles as P
    from sogmp_ros.sim.runner import Simulation, draw_profiles, generate_jobs

    if args.out is None or args.bag is not None or args.preview is not None:
        return _error("a profile drawn per episode (a list or 'random') writes a dataset collection: give --out DIR "
                      "and no --bag / --preview (those take one profile)", 2)
    if any(v is not None for v in (args.beams, args.fov, args.range_max, args.range_noise)):
        return _error("--beams / --fov / --range-max / --range-noise change one lidar; they do not combine with "
                      "a list of sensor profiles", 2)
    sensors = sensors or [None]
    robots = robots or [None]
    base = dict(scenario=args.scenario, seed=args.seed, num_peds=args.peds, episode_frames=args.episode_frames,
                ped_shape=args.ped_shape, odom_noise=tuple(args.odom_noise))
    for key in ("standing", "dark"):
        if getattr(args, key) is not None:
            base[key] = getattr(args, key)
    plan = Simulation(**base).episode_plan(args.frames)
    draws = draw_profiles(args.seed, [ep for ep, _, _ in plan], sensors, robots)

    def kwargs_for(sensor, robot):
        kw = dict(base)
        kw["lidar"] = P.SENSORS[sensor] if sensor else scenario.robot.lidar
        if robot:
            kw["robot"] = P.ROBOTS[robot]
        return kw

    out = Path(args.out)
    if out.exists() and any(out.iterdir()) and not args.overwrite:
        return _error(f"{out}: output directory exists and is not empty (use --overwrite)")
    parts = []
    try:
        for sensor in sensors:
            eps = [(ep, n, t0) for ep, n, t0 in plan if draws[ep][0] == sensor]
            if not eps:
                continue
            name = sensor or "default"
            frames = sum(n for _, n, _ in eps)
            first = Simulation(**kwargs_for(sensor, draws[eps[0][0]][1]))
            meta = dataset_meta(first)
            meta["robots_by_episode"] = {str(ep): draws[ep][1] or first.profile.name for ep, _, _ in eps}
            meta["collection"] = {"path": str(out), "part": name}
            fractions = {} if args.split_fractions is None else {"split_fractions": tuple(args.split_fractions)}
            writer = DatasetWriter(out / name, frames, first.lidar.num_beams, meta,
                                   num_peds=first.num_peds if first.num_peds > 0 else None, overwrite=args.overwrite,
                                   **fractions)
            jobs = [(kwargs_for(sensor, draws[ep][1]), ep, n, t0) for ep, n, t0 in eps]
            with tqdm(total=frames, desc=f"sim {args.scenario} {name}", unit="frame", dynamic_ncols=True) as bar:
                for block in generate_jobs(jobs, workers=args.workers):
                    w = {k: block[k] for k in ("scans", "poses", "velocities", "stamps", "episodes")}
                    if "pedestrians" in writer.arrays:
                        w["pedestrians"] = block["pedestrians"]
                    writer.write(**w)
                    bar.update(len(block["scans"]))
            writer.close()
            parts.append({"name": name, "frames": frames, "episodes": len(eps)})
            print(f"dataset: {out / name} ({frames} frames, {len(eps)} episodes, {first.lidar.num_beams} beams)")
    except DatasetError as e:
        return _error(str(e))
    info = {"format": "sogmp_ros/collection1", "scenario": args.scenario, "seed": args.seed, "frames": args.frames,
            "sensors": [s for s in sensors if s], "robots": [r for r in robots if r], "parts": parts,
            "episodes": {str(ep): {"sensor": s or "default", "robot": r or scenario.robot.name}
                         for ep, (s, r) in draws.items()}}
    (out / "collection.json").write_text(json.dumps(info, indent=2) + "\n")
    print(f"collection: {out / 'collection.json'} ({len(parts)} datasets)")
    return 0
