"""How often the odometry twist check (core/stream.py, ``twist_mismatch``) fires on real and simulated odometry.

    python docs/experiments/twist_check.py data/real/mines_exp1.bag data/real/mines_exp2.bag data/demo_jackal.bag \
        /work/data/office_legs /work/data/outdoor_dark /work/data/sim_urg /work/data/heldout_indoor_rplidar

For each bag: the warnings on its odometry as recorded, with the twist zeroed, and with the twist rotated into the
odometry frame (without and with ``twist_in_odom_frame``), plus the median |twist - pose velocity|. For each
dataset directory (and each sensor subdirectory of a collection): the warnings on its stored odometry, episode by
episode. Only ``FrameBuffer.add_odom`` runs; no scans, no model.
"""
from __future__ import annotations

import os
import sys

import numpy as np

from sogmp_ros.core.stream import FrameBuffer
from sogmp_ros.data.bags import iter_scan_odom, odom_pose_velocity, resolve_topics


def warnings(samples, **kw) -> tuple[int, str]:
    """(number of twist_mismatch notices, the first message) over [(episode, stamp, pose, twist)]."""
    buf, n, first, prev = FrameBuffer(**kw), 0, "", None
    for ep, t, p, v in samples:
        if ep != prev:
            buf.reset()
            prev = ep
        for x in buf.add_odom(t, p, v).notices:
            if x.code == "twist_mismatch":
                n += 1
                first = first or x.message
    return n, first


def bag_samples(path):
    scan, odom, _ = resolve_topics(path)
    out = []
    for m in iter_scan_odom(path, scan, odom):
        if m.kind == "odom":
            pose, _ = odom_pose_velocity(m.msg)
            tw = m.msg.twist.twist
            out.append((0, m.stamp, pose, np.array([tw.linear.x, tw.linear.y, tw.angular.z])))
    return out


def median_error(samples, dt: float = 0.1) -> float:
    """Median |v - v_poses| (m/s) with the check's own lookback: each sample against the newest sample of its
    episode at least ``dt`` less 1 ms earlier (core/stream.py, ``FrameBuffer._pose_velocity``)."""
    e = np.array([s[0] for s in samples])
    t = np.array([s[1] for s in samples])
    p = np.array([s[2] for s in samples])
    v = np.array([s[3][0] for s in samples])
    j = np.searchsorted(t, t - dt + 1e-3, side="right") - 1
    ok = (j >= 0) & (e[np.maximum(j, 0)] == e)
    i, j = np.nonzero(ok)[0], j[ok]
    dth = (p[i, 2] - p[j, 2] + np.pi) % (2 * np.pi) - np.pi
    th = p[j, 2] + 0.5 * dth
    d = p[i, :2] - p[j, :2]
    vp = (d[:, 0] * np.cos(th) + d[:, 1] * np.sin(th)) / (t[i] - t[j])
    return float(np.median(np.abs(v[i] - vp)))


def main(paths) -> None:
    for path in paths:
        if os.path.isfile(path) or path.endswith(".bag"):
            s = bag_samples(path)
            print(f"{path}: {len(s)} odometry samples, median |v - v_poses| {median_error(s):.3f} m/s")
            print(f"  as recorded: {warnings(s)[0]} warnings")
            zero = [(e, t, p, np.zeros(3)) for e, t, p, v in s]
            n, msg = warnings(zero)
            print(f"  twist zeroed: {n} warnings; first: {msg}")
            rot = [(e, t, p, np.array([v[0] * np.cos(p[2]), v[0] * np.sin(p[2]), v[2]])) for e, t, p, v in s]
            n, msg = warnings(rot)
            print(f"  twist in the odometry frame: {n} warnings; first: {msg}")
            print(f"  ... with twist_in_odom_frame: {warnings(rot, twist_in_odom_frame=True)[0]} warnings")
            continue
        subs = [path] if os.path.exists(os.path.join(path, "stamps.npy")) else sorted(
            os.path.join(path, x) for x in os.listdir(path) if os.path.isdir(os.path.join(path, x)))
        for d in subs:
            t, p, v, e = (np.load(os.path.join(d, f + ".npy")) for f in ("stamps", "poses", "velocities", "episodes"))
            samples = list(zip(e, t, p.astype(np.float64), v.astype(np.float64)))
            n, msg = warnings(samples)
            print(f"{d}: {len(t)} frames, median |v - v_poses| {median_error(samples):.3f} m/s, {n} warnings"
                  f"{'; first: ' + msg if n else ''}")


if __name__ == "__main__":
    main(sys.argv[1:])
