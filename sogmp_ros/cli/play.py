"""`sogmp play BAG`: publish a bag's scans and odometry over DDS with their original timing."""
from __future__ import annotations

import sys


def add_arguments(p):
    p.add_argument("bag")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    p.add_argument("--loop", action="store_true", help="start again at the end (stamps repeat)")
    p.add_argument("--preset", choices=["scand-jackal", "scand-spot"], default=None)
    p.add_argument("--scan-topic", default=None, help="LaserScan topic in the bag (default: the preset's, else /scan, else the bag's only one)")
    p.add_argument("--odom-topic", default=None, help="Odometry topic in the bag (default: the preset's, else /odom, else the bag's only one); "
                        "/tf:PARENT->CHILD publishes the /tf transforms PARENT -> CHILD as Odometry on /odom "
                        "(zero twist: run the predictor with velocity_source poses)")
    p.add_argument("--remap-scan", default=None, help="publish the scans on this topic instead (e.g. scan)")
    p.add_argument("--remap-odom", default=None, help="publish the odometry on this topic instead (e.g. odom)")
    p.add_argument("--wait", type=float, default=5.0, help="seconds to wait for subscribers before playing (default 5)")


def run(args) -> int:
    from ..data.bags import BagError, tf_odometry
    from ..tools.play import play
    from .replay import topics_from_args
    try:
        _, scan_topic, odom_topic = topics_from_args(args, args.bag, "play")
        # odometry read from /tf goes out as nav_msgs/Odometry (zero twist: the node's velocity_source poses)
        remap_odom = args.remap_odom or ("/odom" if tf_odometry(odom_topic) else None)
        n = play(args.bag, scan_topic, odom_topic, args.rate, args.loop, args.remap_scan, remap_odom,
                 wait_for_subscribers=args.wait)
    except (BagError, ValueError) as e:
        print(f"sogmp play: {e}", file=sys.stderr)
        return 2
    print(f"published {n} messages from {args.bag}")
    return 0
