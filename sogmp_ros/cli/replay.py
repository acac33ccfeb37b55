"""`sogmp replay BAG`: the predictor's pipeline over a ROS 1 / ROS 2 bag, offline."""
from __future__ import annotations

import sys


EXPLAIN = {
    "odom_stale": "odometry too sparse or too far from the scan stamps (more than max_odom_gap = 0.5 s): scans skipped",
    "odom_missing": "no odometry before these scans: skipped",
    "odom_nan": "odometry with NaN/inf pose or twist: skipped",
    "odom_out_of_order": "odometry stamps going back a little: samples skipped",
    "scan_out_of_order": "scan stamps going back a little: scans skipped",
    "time_backwards": "the bag's clock jumped back (a loop?): buffer restarted",
    "frame_gap": "a gap in the scan stream: buffer restarted",
    "layout_changed": "the scan layout changed: buffer restarted",
    "bad_scan": "malformed scans skipped",
    "intensities_mismatch": "scans whose intensities and ranges differ in length: skipped",
    "bad_layout": "scans with an invalid beam layout: skipped",
    "twist_mismatch": "the odometry twist disagrees with the motion of its own poses, so the future frame (eq. 10) is "
                      "wrong: see the message's fix (--velocity-source poses, or --twist-in-odom-frame)",
    "mount_unknown": "the scans' frame is not the odometry's child frame and the bag has no transform between them: "
                     "the lidar was taken to be at the robot's origin (give --sensor-mount X Y YAW [--upside-down])",
}


def add_odometry_arguments(p):
    """--twist-in-odom-frame / --velocity-source (replay and extract): how the odometry's velocity is read."""
    p.add_argument("--twist-in-odom-frame", action="store_true", help="rotate the odometry twist into the robot frame")
    p.add_argument("--velocity-source", choices=["twist", "poses"], default=None,
                   help="velocity of eq. 10: the odometry twist (default) or the motion of its poses (for odometry "
                        "whose twist is zero or wrong; see the twist_mismatch warning)")
    p.add_argument("--pose-source", choices=["auto", "odometry", "scan-match"], default="auto",
                   help="the frames' poses: auto (default, as the node: scan-match if the first 30 frames of motion "
                        "show the odometry misregisters the scans, else odometry), the odometry's as they are, or "
                        "corrected by matching each scan on the last frames' (core/scanmatch.py; for wheel odometry "
                        "that slips while turning). Before session 29 the default was odometry")


def odometry_from_args(args, preset, odom_topic) -> dict:
    """FrameBuffer keywords from the odometry flags (a preset's convention unless a flag is given). Odometry
    read from /tf (``--odom-topic /tf:PARENT->CHILD``) has no twist: its velocity comes from the poses."""
    from ..data.bags import tf_odometry
    source = args.velocity_source or preset.get("velocity_source", "twist")
    if tf_odometry(odom_topic):
        if args.velocity_source == "twist":
            raise ValueError(f"odometry {odom_topic}: transforms carry no twist; use --velocity-source poses")
        source = "poses"
    return {"twist_in_odom_frame": bool(args.twist_in_odom_frame or preset.get("twist_in_odom_frame", False)),
            "velocity_source": source, "pose_source": args.pose_source}


def scan_match_line(counts: dict) -> str:
    """One line on what the scan matching did (``FrameBuffer.scan_match_counts``)."""
    n = sum(counts.values())
    kept = {k: v for k, v in counts.items() if k not in ("matched", "first")}
    return (f"{counts.get('matched', 0)} of {n} frames corrected, {counts.get('first', 0)} started a chain"
            + "".join(f", {v} kept their odometry ({k.replace('_', ' ')})" for k, v in sorted(kept.items())))


def add_mount_arguments(p):
    """--sensor-mount / --upside-down (replay and extract): the lidar's pose on the robot."""
    p.add_argument("--sensor-mount", nargs=3, type=float, metavar=("X", "Y", "YAW"), default=None,
                   help="the lidar's pose on the robot: x, y (m), yaw (rad) of the scan's frame in the odometry's "
                        "child frame (default: from the bag's /tf_static, else the robot's origin)")
    p.add_argument("--upside-down", action="store_true", help="the lidar is mounted upside down (rolled by pi)")


def topics_from_args(args, bag, verb: str) -> tuple[dict, str, str]:
    """-> (preset, scan topic, odometry topic): the flags, else the ``--preset``'s topics, else the bag's defaults
    (``data.bags.resolve_topics``, whose notes are printed as ``sogmp VERB: ...``). Raises its BagError."""
    from ..data.bags import resolve_topics
    from ..tools.replay import PRESETS
    preset = PRESETS.get(args.preset, {})
    scan_topic, odom_topic, notes = resolve_topics(bag, args.scan_topic or preset.get("scan_topic"),
                                                   args.odom_topic or preset.get("odom_topic"))
    for note in notes:
        print(f"sogmp {verb}: {note}")
    return preset, scan_topic, odom_topic


def mount_from_args(args):
    """SensorMount from --sensor-mount / --upside-down, or None (look it up in the bag)."""
    from ..core.scan import SensorMount
    if args.sensor_mount is None and not args.upside_down:
        return None
    x, y, yaw = args.sensor_mount or (0.0, 0.0, 0.0)
    return SensorMount(x, y, yaw, args.upside_down)


def add_arguments(p):
    p.add_argument("bag", help="ROS 1 .bag file or ROS 2 bag directory (sqlite3 / mcap)")
    p.add_argument("--out", required=True, help="output directory: predictions/ (mcap), preview.gif, metrics.json")
    p.add_argument("--preset", choices=["scand-jackal", "scand-spot"], default=None,
                   help="topic names (and twist convention) of SCAND's Jackal or Spot bags")
    p.add_argument("--scan-topic", default=None, help="LaserScan topic (default: the preset's, else /scan, else the bag's only LaserScan topic)")
    p.add_argument("--odom-topic", default=None, help="Odometry topic (default: the preset's, else /odom, else the bag's only Odometry topic); "
                        "/tf:PARENT->CHILD reads the odometry poses from the bag's /tf transforms (e.g. "
                        "/tf:odom->base_link, for a bag with no Odometry topic; velocity from the poses)")
    add_odometry_arguments(p)
    add_mount_arguments(p)
    p.add_argument("--model", default="sogmp++", help="model file or packaged name: sogmp, sogmp++ (default)")
    p.add_argument("--samples", type=int, default=8)
    p.add_argument("--horizon", type=int, default=6)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--every", type=int, default=1, help="predict on every k-th full buffer (default 1: all)")
    p.add_argument("--start", type=float, default=0.0, help="skip the first START seconds of the bag")
    p.add_argument("--duration", type=float, default=0.0, help="replay only DURATION seconds (0: to the end)")
    p.add_argument("--debug-topics", action="store_true", help="also write prediction/input and prediction/local_map")
    p.add_argument("--device", default="cpu")
    p.add_argument("--precision", default="fp32", choices=["fp32", "bf16", "fp16"])
    p.add_argument("--compile", action="store_true", help="torch.compile the ConvLSTM gate arithmetic (as the node's compile)")
    p.add_argument("--engine", default="auto", choices=["auto", "torch", "onnxruntime", "openvino"],
                   help="what runs the network: auto (default, as the node: openvino on the CPU for the sampling models when installed, else torch), torch, onnxruntime (fp32) or openvino (CPU, fp32 / bf16; the whole rollout as one graph)")
    p.add_argument("--preview-frames", type=int, default=80, help="at most this many frames in preview.gif (0: no preview)")
    p.add_argument("--no-progress", action="store_true")


def run(args) -> int:
    from ..core.engines import EngineError
    from ..core.models import ModelLoadError, load_model
    from ..core.pipeline import Predictor
    from ..paths import resolve_model_path
    from ..tools.replay import ReplayError, replay, summary_line
    try:
        preset, scan_topic, odom_topic = topics_from_args(args, args.bag, "replay")
        mount = mount_from_args(args)
        model, card = load_model(resolve_model_path(args.model), device=args.device)
        from ..core.runtime import pose_source_mismatch
        note = pose_source_mismatch(card, args.pose_source, args.model)
        if note:
            print(f"sogmp replay: warning: {note}", file=sys.stderr)
        pred = Predictor(model, device=args.device, precision=args.precision, compile=args.compile,
                         engine=args.engine)
        if args.compile and not pred.compiled:
            print(f"sogmp replay: no torch.compile, running eager: {pred.compile_error}", file=sys.stderr)
        res = replay(args.bag, args.out, pred, scan_topic=scan_topic, odom_topic=odom_topic,
                     **odometry_from_args(args, preset, odom_topic),
                     samples=args.samples, horizon=args.horizon, seed=args.seed, debug_topics=args.debug_topics,
                     start=args.start, duration=args.duration, every=args.every,
                     preview_frames=args.preview_frames, progress=not args.no_progress, mount=mount)
    except (ModelLoadError, EngineError, ReplayError, ValueError) as e:
        print(f"sogmp replay: {e}", file=sys.stderr)
        return 2
    for code, n in sorted(res.warnings.items()):
        print(f"sogmp replay: warning: {code} x{n}: {EXPLAIN.get(code, 'messages skipped')}", file=sys.stderr)
    if res.predictions == 0:
        print(f"sogmp replay: {args.bag}: no full buffer of 10 frames at 0.1 s (frames {res.frames}, "
              f"warnings {res.warnings})", file=sys.stderr)
        return 1
    print(f"lidar: {res.metrics['sensor_mount']['note']} ({res.metrics['sensor_mount']['source']})")
    odo = res.metrics["odometry"]
    if args.pose_source == "auto":              # what it chose, and whether the model learned on such poses
        print(odo["pose_source_auto"] or "pose_source auto: too few frames of motion to judge: odometry kept")
        note = pose_source_mismatch(card, odo["pose_source_used"], args.model)
        if note:
            print(f"sogmp replay: warning: {note}", file=sys.stderr)
    if odo["pose_source_used"] == "scan-match":
        print("scan matching: " + scan_match_line(odo["scan_match"]))
    print(summary_line(res))
    print("wrote " + ", ".join(str(f) for f in res.files))
    return 0
