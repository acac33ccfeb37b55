"""`sogmp extract BAG... --out DIR`: bags -> a dataset directory resampled to 10 Hz."""
from __future__ import annotations

import sys


def add_arguments(p):
    p.add_argument("bags", nargs="+", help="ROS 1 .bag files or ROS 2 bag directories")
    p.add_argument("--out", required=True, help="dataset directory to write")
    p.add_argument("--preset", choices=["scand-jackal", "scand-spot"], default=None)
    p.add_argument("--scan-topic", default=None,
                   help="LaserScan topic (default: the preset's, else /scan, else the first bag's only LaserScan topic)")
    p.add_argument("--odom-topic", default=None,
                   help="Odometry topic (default: the preset's, else /odom, else the first bag's only Odometry topic); "
                        "/tf:PARENT->CHILD: the poses of the bag's /tf transforms PARENT -> CHILD")
    p.add_argument("--tolerance", type=float, default=None, metavar="S",
                   help="fixed resampling tolerance in s (default: adaptive, half the lidar's period; see core/stream.py)")
    from .replay import add_mount_arguments, add_odometry_arguments
    add_odometry_arguments(p)
    add_mount_arguments(p)
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--no-progress", action="store_true")


def run(args) -> int:
    from ..data.bags import BagError
    from ..data.dataset import DatasetError
    from ..tools.extract import ExtractError, extract
    from .replay import EXPLAIN, mount_from_args, odometry_from_args, topics_from_args
    try:
        preset, scan_topic, odom_topic = topics_from_args(args, args.bags[0], "extract")
        res = extract(args.bags, args.out, scan_topic, odom_topic, **odometry_from_args(args, preset, odom_topic),
                      overwrite=args.overwrite, progress=not args.no_progress, tolerance=args.tolerance,
                      mount=mount_from_args(args))
    except (BagError, ExtractError, DatasetError, ValueError) as e:
        print(f"sogmp extract: {e}", file=sys.stderr)
        return 2
    for code in ("mount_unknown", "twist_mismatch"):
        if code in res["warnings"]:
            print(f"sogmp extract: warning: {code} x{res['warnings'][code]}: {EXPLAIN[code]}", file=sys.stderr)
    print(f"lidar: {res['mount']}")
    for note in res["notes"]:
        print(note)
    if res["scan_match"]:
        from .replay import scan_match_line
        print("scan matching: " + scan_match_line(res["scan_match"]))
    print(f"dataset: {res['out']} ({res['frames']} frames, {res['episodes']} episodes"
          + (f", warnings {res['warnings']})" if res["warnings"] else ")"))
    return 0
