"""Bags -> a dataset directory (``sogmp extract``), resampled to 10 Hz by the predictor's FrameBuffer.

One episode per bag, and a new episode wherever the stream breaks (the buffer restarts: time jumping
back, a gap, a layout change), so that no training window spans a hole. Invalid returns are stored as
inf (docs/interfaces.md). All bags must share one beam layout.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.stream import FrameBuffer, stamp_to_ns
from ..data.bags import iter_scan_odom, odom_pose_velocity, scan_ranges
from ..data.dataset import write_dataset


class ExtractError(RuntimeError):
    pass


def extract(bags, out, scan_topic="/scan", odom_topic="/odom", twist_in_odom_frame=False, dt=0.1,
            overwrite=False, progress=True, tolerance=None, mount=None, velocity_source="twist",
            pose_source="auto") -> dict:
    """``mount``: the lidar's SensorMount; None: each bag's static transforms (``tools.replay.bag_mount``).
    It is stored in the dataset's meta.json, so training and evaluation move the scans as replay does."""
    from tqdm import tqdm

    from ..core.scan import ScanLayout
    from .replay import bag_mount
    scans, poses, vels, stamps, episodes = [], [], [], [], []
    layout0, episode, warnings, notes, matched, used, auto_notes = None, -1, {}, [], {}, [], []
    for bag in bags:
        bag_lidar, info, code = bag_mount(bag, scan_topic, odom_topic, mount)
        notes.append(info)
        if code:
            warnings[code] = warnings.get(code, 0) + 1
        buf = FrameBuffer(history=16, dt=dt, twist_in_odom_frame=twist_in_odom_frame, tolerance=tolerance,
                          velocity_source=velocity_source, pose_source=pose_source)
        episode += 1
        for m in tqdm(iter_scan_odom(bag, scan_topic, odom_topic), disable=not progress, desc=Path(bag).name,
                      unit="msg"):
            if m.kind == "odom":
                pose, _ = odom_pose_velocity(m.msg)
                tw = m.msg.twist.twist
                up = buf.add_odom(m.stamp, pose, [tw.linear.x, tw.linear.y, tw.angular.z])
            else:
                r = scan_ranges(m.msg)
                layout = ScanLayout.from_fields(m.msg.angle_min, m.msg.angle_increment, len(r), m.msg.range_min,
                                                m.msg.range_max, bag_lidar)
                if layout0 is None:
                    layout0 = layout
                elif layout != layout0:
                    raise ExtractError(f"{bag}: scan layout {layout} differs from the first bag's {layout0}; "
                                       "a dataset has one beam layout")
                ns = stamp_to_ns(m.msg.header.stamp)
                up = buf.add_scan(ns * 1e-9, r, layout, stamp_ns=ns)
            for n in up.warnings:
                warnings[n.code] = warnings.get(n.code, 0) + 1
            if up.reset and stamps and episodes[-1] == episode:
                episode += 1
            k = min(up.accepted, len(buf))
            if k:   # one call can complete several frames (a late odometry sample)
                w = buf.last_frames(k)
                for j in range(k):
                    rr = np.asarray(w.ranges[j], dtype=np.float32).copy()
                    valid = np.isfinite(rr) & (rr > 0) & (rr >= layout0.range_min) & (rr <= layout0.range_max)
                    rr[~valid] = np.inf
                    scans.append(rr)
                    poses.append(w.poses[j])
                    vels.append(w.velocities[j])
                    stamps.append(w.stamps[j])
                    episodes.append(episode)
        if buf.pose_source_used == "scan-match":
            for code, n in buf.scan_match_counts.items():
                matched[code] = matched.get(code, 0) + n
        used.append(buf.pose_source_used or "odometry")     # auto, undecided at the end: the odometry's poses
        if pose_source == "auto":
            auto_notes.append(f"{Path(bag).name}: " + (buf.pose_source_note or "pose_source auto: too few frames of "
                                                         "motion to judge, odometry kept"))
    if not scans:
        raise ExtractError(f"no frames could be extracted from {', '.join(map(str, bags))} ({warnings or 'no warnings'})")
    if not any(np.isfinite(r).any() for r in scans):
        raise ExtractError(f"no usable scans in {', '.join(map(str, bags))}: all {len(scans)} frames have no valid "
                           f"return (every range NaN/inf or outside [{layout0.range_min}, {layout0.range_max}] m)")
    ep = np.asarray(episodes, dtype=np.int32)
    _, ep = np.unique(ep, return_inverse=True)            # episode ids 0..E-1 in order
    meta = {"angle_min": layout0.angle_min, "angle_increment": layout0.angle_increment,
            "num_beams": layout0.num_beams, "range_min": layout0.range_min, "range_max": layout0.range_max,
            "dt": dt, "scenario": "extracted", "robot": "unknown", "mount": layout0.mount.to_meta(),
            # the poses the frames carry (with --pose-source auto: each bag's choice; "mixed" if they differ)
            "pose_source": used[0] if len(set(used)) == 1 else "mixed",
            "source": {"bags": [str(b) for b in bags], "scan_topic": scan_topic, "odom_topic": odom_topic,
                       "twist_in_odom_frame": twist_in_odom_frame, "velocity_source": velocity_source,
                       "pose_source": pose_source, "scan_match": matched, "tool": "sogmp extract", "warnings": warnings,
                       "sensor_mount": notes, **({"pose_source_auto": auto_notes} if auto_notes else {})}}
    write_dataset(out, np.stack(scans), np.stack(poses).astype(np.float32), np.stack(vels).astype(np.float32),
                  np.asarray(stamps, dtype=np.float64), ep.astype(np.int32), meta, overwrite=overwrite)
    return {"frames": len(scans), "episodes": int(ep.max()) + 1, "warnings": warnings, "out": str(out),
            "mount": str(layout0.mount), "scan_match": matched, "pose_source": meta["pose_source"],
            "notes": auto_notes}
