"""What `pose_source: auto` measures on a dataset (core/scanmatch.AutoChoice, session 29).

For each episode of each dataset, the frames go through scan matching as the pipeline's FrameBuffer does (a chain
per episode), and every matched frame of motion gives the share of the odometry's residual that the correction
leaves. Printed per dataset: the median share over each episode's first 30 such frames (what auto decides on)
and over all of them, and how many episodes auto would move to scan matching; then the same by robot profile for
simulated sets that name each episode's robot (`robots_by_episode`).

    python docs/experiments/auto_pose_share.py /work/data/mines1_eval /work/data/mines2 /work/data/sim_urg [--frames N]
"""
from __future__ import annotations

import argparse

import numpy as np

from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.core.scanmatch import AutoChoice, MatchConfig, ScanOdometry
from sogmp_ros.data.dataset import load_dataset


def shares(path: str, frames: int, cfg: MatchConfig):
    d = load_dataset(path)
    layout = ScanLayout.from_meta(d.meta)
    first, every, moved, by_robot = [], [], 0, {}
    robots = d.meta.get("robots_by_episode") or {}
    for ep in np.unique(d.episodes):
        idx = np.flatnonzero(d.episodes == ep)[:frames]
        so, auto, prev, judged = ScanOdometry(cfg), AutoChoice(cfg), None, []
        full = AutoChoice(MatchConfig(auto_frames=10 ** 9))          # never decides: collects every frame
        for k in idx:
            pose = d.poses[k].astype(np.float64)
            m = so.update(np.asarray(d.scans[k]), layout, pose)
            auto.observe(m, prev, pose)
            full.observe(m, prev, pose)
            prev = pose
        if auto.choice is not None:
            first.append(auto.share)
            moved += auto.choice == "scan-match"
            if str(ep) in robots:
                by_robot.setdefault(robots[str(ep)], []).append((auto.share, auto.choice == "scan-match"))
        every += full.shares
    return first, every, moved, by_robot


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="+")
    ap.add_argument("--frames", type=int, default=600, help="frames per episode at most")
    a = ap.parse_args()
    cfg = MatchConfig()
    print("| dataset | episodes judged | median share, first 30 frames of motion | median share, all | to scan-match |")
    print("|---|---|---|---|---|")
    robots: dict = {}
    for path in a.data:
        first, every, moved, by_robot = shares(path, a.frames, cfg)
        f = f"{np.median(first):.2f} ({min(first):.2f}-{max(first):.2f})" if first else "-"
        print(f"| {path} | {len(first)} | {f} | {np.median(every):.2f} | {moved} of {len(first)} |")
        for r, v in by_robot.items():
            robots.setdefault(r, []).extend(v)
    if robots:
        print("\n| robot profile | episodes judged | median share (range) | to scan-match |")
        print("|---|---|---|---|")
        for r, v in sorted(robots.items()):
            sh = [x for x, _ in v]
            print(f"| {r} | {len(v)} | {np.median(sh):.2f} ({min(sh):.2f}-{max(sh):.2f}) | {sum(m for _, m in v)} of {len(v)} |")


if __name__ == "__main__":
    main()
