"""Offline replay of a bag through the predictor's pipeline (``sogmp replay``).

The bag's LaserScan and Odometry messages, in stamp order, go through the same ``FrameBuffer``
(10 Hz resampling by stamp, odometry interpolation, resets on time jumps) and the same
``Predictor.predict`` as the live ``predictor`` node, with the same seeding
(``seeded_generator(seed, newest scan stamp)``), so replay and node give the same grids for the
same messages. Every full buffer (every ``every``-th one) gives one prediction, and every
prediction is written: a ROS 2 bag (mcap) with ``prediction/mean`` and ``prediction/std`` (and with
``debug_topics`` ``prediction/input`` and ``prediction/local_map``), a preview GIF, and
``metrics.json``.

Metrics: the rollout at horizon n passes through the predictions of steps k = 1 .. n, all in the
frame predicted for t + n. Step k's sample mean is compared with the bag's own scan k frames later,
put into that frame with its odometry pose (``Predictor.targets``), when that frame exists in the
same uninterrupted stretch. Three trivial predictors are scored against the same targets: the last
observed grid (``last-frame``, compensated), the local static map m (``local-map``, binarised as
SOGMP++ sees it) and their cell-wise max (``last-or-map``). ``per_prediction.npz`` keeps every value,
``"<predictor>|<metric>"`` -> [predictions, horizon] (NaN where a step has no target), so that differences
between predictors can be paired (``docs/experiments/paired_ci.py``).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..core import metrics as M
from ..core.occgrid import to_grid_message
from ..core.pipeline import TRIVIAL_GRIDS, Observation, Predictor, seeded_generator, trivial_grid
from ..core.scan import ScanLayout
from ..core.stream import FrameBuffer, Window, stamp_to_ns
from ..core.transforms import yaw_to_quaternion
from ..data.bags import BagError, find_sensor_mount, iter_scan_odom, odom_pose_velocity, scan_ranges

PRESETS = {
    # SCAND Jackal: ROS 1, no /tf, odometry ~50-80 Hz, 2D scan from the Velodyne ~10 Hz, 360 degrees
    "scand-jackal": {"scan_topic": "/velodyne_2dscan", "odom_topic": "/jackal_velocity_controller/odom",
                     "twist_in_odom_frame": False},
    # SCAND Spot: /scan and /odom; Spot's odometry twist may be given in the odom frame
    "scand-spot": {"scan_topic": "/scan", "odom_topic": "/odom", "twist_in_odom_frame": True},
}
GRID_TYPE = "nav_msgs/msg/OccupancyGrid"


class ReplayError(RuntimeError):
    """A bag or model problem, one line naming the file / topic."""


@dataclass
class Frame:
    stamp: float
    stamp_ns: int
    ranges: np.ndarray
    pose: np.ndarray
    velocity: np.ndarray
    layout: object
    epoch: int
    odom_pose: np.ndarray = None    # [3] the odometry's pose (differs from ``pose`` with scan matching)


@dataclass
class Record:
    frame: int                  # index of the newest frame in ``frames``
    stamp_ns: int
    reference: np.ndarray       # [3] pose of the prediction frame (odom)
    steps: np.ndarray           # [n, X, Y] sample mean of every rollout step (float16)
    std: np.ndarray             # [X, Y] std at step n (float16)
    last: np.ndarray            # [X, Y] newest observed grid in the prediction frame
    local_map: np.ndarray       # [X, Y] local map m (computed for every model: a trivial predictor)


@dataclass
class ReplayResult:
    frames: int
    full_buffers: int
    predictions: int
    warnings: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    files: list = field(default_factory=list)


class PredictionBagWriter:
    """ROS 2 (mcap) bag of nav_msgs/OccupancyGrid topics, written with rosbags."""

    def __init__(self, path: Path, topics: list[str]):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
        self.ts = get_typestore(Stores.ROS2_JAZZY)
        self.T = self.ts.types
        if path.exists():
            import shutil
            shutil.rmtree(path)
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.conn = {t: self.writer.add_connection(t, GRID_TYPE, typestore=self.ts) for t in topics}
        self.count = {t: 0 for t in topics}

    def write(self, topic: str, values, pose, encoding: str, frame_id: str, stamp_ns: int, grid) -> None:
        T = self.T
        g = to_grid_message(values, pose, grid, encoding)
        stamp = T["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        qx, qy, qz, qw = yaw_to_quaternion(g.origin_yaw)
        origin = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(g.origin_x), y=float(g.origin_y), z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))
        info = T["nav_msgs/msg/MapMetaData"](map_load_time=stamp, resolution=float(g.resolution), width=g.width,
                                             height=g.height, origin=origin)
        msg = T[GRID_TYPE](header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id), info=info,
                           data=g.data.astype(np.int8))
        self.writer.write(self.conn[topic], stamp_ns, self.ts.serialize_cdr(msg, GRID_TYPE))
        self.count[topic] += 1

    def close(self) -> None:
        self.writer.close()


def bag_mount(bag, scan_topic: str, odom_topic: str, mount=None):
    """(SensorMount, {"mount": ..., "source": ..., "note": ...}, warning code or None) for a bag's lidar:
    ``mount`` when given, else the bag's static transforms (``data.bags.find_sensor_mount``); frames that
    differ with no transform between them: the robot's origin, with the warning ``mount_unknown``."""
    from ..core.scan import ROBOT_ORIGIN
    if mount is not None:
        return mount, {"mount": mount.to_meta(), "source": "given", "note": str(mount)}, None
    found = find_sensor_mount(bag, scan_topic, odom_topic)
    info = {"scan_frame": found.scan_frame, "base_frame": found.base_frame, "note": found.message}
    if found.mount is None:
        return ROBOT_ORIGIN, {**info, "mount": ROBOT_ORIGIN.to_meta(), "source": "assumed (no transform)"}, "mount_unknown"
    return found.mount, {**info, "mount": found.mount.to_meta(), "source": "bag transforms"}, None


def replay(bag, out, predictor: Predictor, *, scan_topic="/scan", odom_topic="/odom", twist_in_odom_frame=False,
           velocity_source="twist", pose_source="auto", samples=8, horizon=6, seed=0, debug_topics=False, start=0.0, duration=0.0, every=1,
           preview_frames=80, progress=True, mount=None) -> ReplayResult:
    """``mount``: the lidar's SensorMount on the robot; None: from the bag's static transforms (``bag_mount``)."""
    from tqdm import tqdm
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if horizon < 1 or samples < 1 or every < 1:
        raise ValueError("horizon, samples and every must be >= 1")
    if preview_frames < 0:
        raise ValueError(f"preview frames must be >= 0 (0: no preview), got {preview_frames}")
    try:
        mount, mount_info, mount_warning = bag_mount(bag, scan_topic, odom_topic, mount)
    except BagError as e:
        raise ReplayError(str(e)) from None
    buf = FrameBuffer(history=predictor.history, dt=predictor.dt, twist_in_odom_frame=twist_in_odom_frame,
                      velocity_source=velocity_source, pose_source=pose_source)
    frames: list[Frame] = []
    records: list[Record] = []
    warnings: dict[str, int] = {mount_warning: 1} if mount_warning else {}
    epoch, full, odom_frame, t0, scans_in = 0, 0, "odom", None, 0
    topics = ["prediction/mean", "prediction/std"] + (["prediction/input", "prediction/local_map"]
                                                      if debug_topics else [])
    writer = PredictionBagWriter(out / "predictions", topics)
    grid = predictor.grid
    H = predictor.history

    def handle(up):
        """Every accepted frame is recorded; every full window ending at one of them is predicted
        (a late odometry sample can complete several frames in one call; the live node, which
        must keep up, predicts only the newest of those)."""
        nonlocal epoch, full
        if up.reset:
            epoch += 1
        for n in up.notices:
            if n.warning:
                warnings[n.code] = warnings.get(n.code, 0) + 1
        k = min(up.accepted, len(buf))
        if not k:
            return
        new = buf.last_frames(k)
        for j in range(k):
            frames.append(Frame(float(new.stamps[j]), int(new.stamps_ns[j]), new.ranges[j], new.poses[j],
                                new.velocities[j], new.layout, epoch, new.odom_poses[j]))
            run = frames[-H:]
            if len(run) == H and run[0].epoch == epoch:
                full += 1
                if (full - 1) % every == 0:
                    predict(Window(np.stack([f.ranges for f in run]), np.stack([f.pose for f in run]),
                                   np.stack([f.velocity for f in run]), np.array([f.stamp for f in run]),
                                   run[-1].layout, np.array([f.stamp_ns for f in run], dtype=np.int64),
                                   np.stack([f.odom_pose for f in run])))

    def predict(w):
        gen = seeded_generator(seed, int(w.stamps_ns[-1]))
        obs = predictor.observe(torch.from_numpy(w.ranges)[None], w.layout, torch.from_numpy(w.poses)[None],
                                torch.from_numpy(w.velocities)[None], horizon, with_map=True)
        m_all = obs.local_map                          # scored as a trivial predictor for every model
        if not predictor.use_map:
            obs = Observation(grids=obs.grids, local_map=None, reference=obs.reference)
        means, stds = predictor.rollout_stats(obs, horizon, samples, generator=gen, return_steps=True)  # [1, n, X, Y]
        mean_n, std_n = means[0, -1], stds[0, -1]
        ref = obs.reference[0].double().cpu().numpy()          # the frames' chain: targets are placed in it
        pub = w.to_odometry_frame(ref)                          # the odometry frame: what is published
        stamp_ns = int(w.stamps_ns[-1])
        writer.write("prediction/mean", mean_n, pub, "probability", odom_frame, stamp_ns, grid)
        writer.write("prediction/std", std_n, pub, "std", odom_frame, stamp_ns, grid)
        if debug_topics:
            writer.write("prediction/input", obs.grids[0, -1], pub, "probability", odom_frame, stamp_ns, grid)
            if predictor.use_map:
                writer.write("prediction/local_map", obs.local_map[0], pub, "probability", odom_frame, stamp_ns, grid)
        records.append(Record(len(frames) - 1, stamp_ns, ref, means[0].half().cpu().numpy(),
                              std_n.half().cpu().numpy(), obs.grids[0, -1].half().cpu().numpy(),
                              m_all[0].half().cpu().numpy()))

    try:
        messages = iter_scan_odom(bag, scan_topic, odom_topic)
        bar = tqdm(disable=not progress, desc="replay", unit="msg")
        for m in messages:
            bar.update(1)
            t_log = m.log_time * 1e-9          # start / duration count in bag (receive) time, which never
            if t0 is None:                     # jumps back, unlike header stamps of a looped recording
                t0 = t_log
            if t_log < t0 + start:
                continue
            if duration and t_log > t0 + start + duration:
                break
            if m.kind == "odom":
                pose, vel = odom_pose_velocity(m.msg)
                twist = [m.msg.twist.twist.linear.x, m.msg.twist.twist.linear.y, m.msg.twist.twist.angular.z]
                if m.msg.header.frame_id:
                    odom_frame = m.msg.header.frame_id
                handle(buf.add_odom(m.stamp, pose, twist))     # header_stamp: the node's arithmetic
            else:
                msg = m.msg
                ranges = scan_ranges(msg)
                if len(msg.intensities) not in (0, len(ranges)):
                    warnings["intensities_mismatch"] = warnings.get("intensities_mismatch", 0) + 1
                    continue
                try:
                    layout = ScanLayout.from_fields(msg.angle_min, msg.angle_increment, len(ranges),
                                                    msg.range_min, msg.range_max, mount)
                except ValueError:
                    warnings["bad_layout"] = warnings.get("bad_layout", 0) + 1
                    continue
                ns = stamp_to_ns(msg.header.stamp)
                scans_in += 1
                handle(buf.add_scan(ns * 1e-9, ranges, layout, stamp_ns=ns))
        handle(buf.flush())
        bar.close()
    except BagError as e:
        writer.close()
        raise ReplayError(str(e)) from None
    writer.close()

    result = ReplayResult(frames=len(frames), full_buffers=full, predictions=len(records), warnings=warnings)
    result.metrics = score(predictor, frames, records, horizon)
    result.metrics.update({"bag": str(bag), "scan_topic": scan_topic, "odom_topic": odom_topic, "samples": samples,
                           "horizon": horizon, "seed": seed, "every": every, "scans": scans_in,
                           "frames": len(frames), "kept_fraction": round(len(frames) / max(scans_in, 1), 4),
                           "full_buffers": full, "predictions": len(records), "warnings": warnings,
                           "sensor_mount": mount_info,
                           "odometry": {"twist_in_odom_frame": twist_in_odom_frame, "velocity_source": velocity_source,
                                        "pose_source": pose_source, "pose_source_used": buf.pose_source_used,
                                        **({"pose_source_auto": buf.pose_source_note} if pose_source == "auto" else {}),
                                        "scan_match": buf.scan_match_counts},
                           "written": writer.count})
    np.savez_compressed(out / "per_prediction.npz", **result.metrics.pop("_per_prediction"))
    (out / "metrics.json").write_text(json.dumps(result.metrics, indent=2) + "\n")
    result.files = [out / "predictions", out / "metrics.json", out / "per_prediction.npz"]
    if records and preview_frames > 0:                         # --preview-frames 0: no preview
        result.files.append(preview(out / "preview.gif", predictor, frames, records, horizon, preview_frames))
    return result


def targets_for(predictor: Predictor, frames: list[Frame], rec: Record, horizon: int):
    """Ground-truth grids [k] for steps 1..horizon that exist in the same stretch of frames."""
    out = {}
    base = frames[rec.frame]
    ref = torch.from_numpy(rec.reference).float()[None]
    for k in range(1, horizon + 1):
        j = rec.frame + k
        if j >= len(frames) or frames[j].epoch != base.epoch:
            break
        if abs(frames[j].stamp - base.stamp - k * predictor.dt) > 0.5 * predictor.dt * k:
            break   # frames were lost in between: not the scan k steps ahead
        f = frames[j]
        out[k] = predictor.targets(torch.from_numpy(np.asarray(f.ranges, dtype=np.float32))[None, None], f.layout,
                                   torch.from_numpy(np.asarray(f.pose, dtype=np.float32))[None, None], ref)[0, 0].cpu()
    return out


SCORES = ("wmse", "ssim", "ospa", "targets", "targets_true")


def score(predictor: Predictor, frames, records, horizon: int) -> dict:
    """Per-horizon means and CIs of every predictor, from ``"_per_prediction"``: each value (module docstring)."""
    names = ("model", *TRIVIAL_GRIDS)
    table = {f"{name}|{metric}": np.full((len(records), horizon), np.nan) for name in names for metric in SCORES}
    for i, rec in enumerate(records):
        last = torch.from_numpy(rec.last).float()
        m = torch.from_numpy(rec.local_map).float()
        trivial = [(name, trivial_grid(name, last, m)) for name in TRIVIAL_GRIDS]
        for k, truth in targets_for(predictor, frames, rec, horizon).items():
            for name, pred in [("model", torch.from_numpy(rec.steps[k - 1]).float()), *trivial]:
                o, n_p, n_t = M.ospa(pred, truth, return_counts=True)     # and OSPA's object counts
                for metric, v in zip(SCORES, (M.wmse(pred, truth), M.ssim(pred, truth), o, n_p, n_t)):
                    table[f"{name}|{metric}"][i, k - 1] = float(v)
    out = {"per_horizon": {name: {} for name in names}, "_per_prediction": table}
    for key, values in table.items():
        name, metric = key.split("|")
        means, cis, ns = [], [], []
        for col in values.T:                                              # one horizon step
            v = col[np.isfinite(col)]
            m, c = M.mean_ci95(v) if len(v) else (None, None)
            means.append(None if m is None else round(float(m), 5))
            cis.append(None if c is None or not np.isfinite(c) else round(float(c), 5))
            ns.append(int(len(v)))
        out["per_horizon"][name][metric] = {"mean": means, "ci95": cis, "n": ns}
    return out


def preview(path: Path, predictor: Predictor, frames, records, horizon: int, max_frames: int) -> Path:
    """GIF: newest observed grid, prediction mean and std at t+n, and the actual grid at t+n."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    pick = np.linspace(0, len(records) - 1, min(max_frames, len(records))).round().astype(int)
    fig, axes = plt.subplots(1, 4, figsize=(11, 3.2))
    titles = ["observed (t), in R(t+n)", f"mean (t+{horizon})", f"std (t+{horizon})", f"actual (t+{horizon})"]
    ims = []
    for ax, t in zip(axes, titles):
        ims.append(ax.imshow(np.zeros(predictor.grid.shape).T, origin="lower", cmap="gray", vmin=0,
                             vmax=0.5 if t.startswith("std") else 1.0, extent=(0, 6.4, -3.2, 3.2)))
        ax.set_title(t, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    text = fig.suptitle("")
    fig.tight_layout()
    t_first = frames[records[0].frame].stamp

    def draw(i):
        rec = records[pick[i]]
        truth = targets_for(predictor, frames, rec, horizon).get(horizon)
        ims[0].set_data(rec.last.astype(np.float32).T)
        ims[1].set_data(rec.steps[-1].astype(np.float32).T)
        ims[2].set_data(rec.std.astype(np.float32).T)
        ims[3].set_data(np.zeros(predictor.grid.shape).T if truth is None else truth.numpy().T)
        text.set_text(f"t = {frames[rec.frame].stamp - t_first:6.1f} s" + ("" if truth is not None else
                                                                              "   (no future scan)"))
        return ims

    anim = FuncAnimation(fig, draw, frames=len(pick), blit=False)
    anim.save(path, writer=PillowWriter(fps=5))
    plt.close(fig)
    return path


def summary_line(res: ReplayResult) -> str:
    ph = res.metrics.get("per_horizon", {})
    h = res.metrics.get("horizon", 0)

    def get(name, metric):
        v = ph.get(name, {}).get(metric, {}).get("mean", [])
        return v[h - 1] if len(v) >= h and v[h - 1] is not None else math.nan
    return (f"{res.predictions} predictions from {res.full_buffers} full buffers ({res.frames} frames); at t+{h}: "
            f"WMSE {get('model', 'wmse'):.4f} (last frame {get('last-frame', 'wmse'):.4f}), "
            f"SSIM {get('model', 'ssim'):.3f} ({get('last-frame', 'ssim'):.3f}), "
            f"OSPA {get('model', 'ospa'):.2f} ({get('last-frame', 'ospa'):.2f})")
