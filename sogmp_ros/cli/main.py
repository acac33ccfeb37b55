"""`sogmp <verb>`: one command line for simulation, training, evaluation, bags and benchmarks.

Each verb lives in ``sogmp_ros/cli/<verb>.py`` with ``add_arguments(parser)`` and ``run(args) -> int``;
modules are imported only for the verb that runs, so ``sogmp --help`` stays fast.
"""
from __future__ import annotations

import argparse
import importlib
import sys

VERBS = {
    "sim": "run the crowd simulator; write a dataset directory and/or a rosbag",
    "train": "train a model on dataset directories (resumable checkpoints)",
    "eval": "WMSE / SSIM / OSPA / entropy per horizon for models and baselines",
    "replay": "run the predictor offline over a ROS 1 / ROS 2 bag",
    "extract": "turn bags into a dataset directory (resampled to 10 Hz)",
    "play": "publish a bag's scans and odometry over DDS with original timing",
    "bench": "speed figures (mapping, prediction, training, node, soak, models: Table 1)",
    "export": "write a model's network as ONNX graphs (ConvLSTM step, encode, decode) for other runtimes",
    "demo": "the README's demo job (what `make demo` runs)",
}


def _load(verb: str):
    try:
        return importlib.import_module(f"sogmp_ros.cli.{verb}")
    except ModuleNotFoundError as exc:
        if exc.name == f"sogmp_ros.cli.{verb}":
            return None
        raise


def build_parser(verb: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sogmp", description="sogmp_ros: stochastic occupancy grid map prediction")
    sub = parser.add_subparsers(dest="verb", metavar="<verb>")
    for name, help_text in VERBS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == verb:
            mod = _load(name)
            if mod is not None:
                mod.add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    verb = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(verb if verb in VERBS else None)
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    mod = _load(args.verb)
    if mod is None:
        print(f"sogmp {args.verb}: not implemented yet in this version", file=sys.stderr)
        return 2
    try:
        return int(mod.run(args) or 0)
    except KeyboardInterrupt:
        print(f"sogmp {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
