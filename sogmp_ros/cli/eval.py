"""`sogmp eval`: WMSE / SSIM / OSPA / entropy per horizon for models and the trivial predictors; with
``--entropy N`` the paper's Fig. 4 instead (learn/uncertainty.py): entropy vs samples and vs objects."""
from __future__ import annotations

import sys


def add_arguments(p):
    p.add_argument("--data", help="dataset directory (native or OGM-datasets layout)")
    p.add_argument("--model", nargs="+", action="extend",
                   help="model files or names: sogmp, sogmp++ (packaged), and the trivial predictors last-frame, "
                        "last-frame-nemc, local-map, last-or-map; repeat the flag to add more")
    p.add_argument("--horizons", type=int, default=10)
    p.add_argument("--samples", type=int, default=32)
    p.add_argument("--split", default="test", help="split of the dataset (falls back to all windows)")
    p.add_argument("--max-windows", type=int, default=0, help="evenly spaced subset of windows (0: all)")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--precision", default="fp32", choices=["fp32", "bf16", "fp16"])
    p.add_argument("--engine", default="auto", choices=["auto", "torch", "onnxruntime", "openvino"],
                   help="what runs the network: auto (default, as the node: openvino on the CPU for the sampling models when installed, else torch), torch, onnxruntime (fp32) or openvino (CPU, fp32 / bf16; the whole rollout as one graph)")
    p.add_argument("--frames", default="shared", choices=["shared", "per-horizon"],
                   help="shared: one rollout to the last horizon (default); per-horizon: one rollout per horizon")
    p.add_argument("--out", required=True, help="directory for metrics.csv, metrics.json, metrics.png")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--shard", default="0/1", metavar="K/N",
                   help="evaluate only chunk K, K+N, K+2N, ... of the windows (e.g. one process per core: 0/2 and "
                        "1/2), then --merge the N output directories; the merged table equals the unsharded run")
    p.add_argument("--resume", action="store_true",
                   help="keep finished chunks in OUT/eval_state.npz and continue from it when run again")
    p.add_argument("--entropy", type=int, default=0, metavar="N",
                   help="instead of the per-horizon metrics: the uncertainty study of the paper's Fig. 4 with up to N "
                        "samples (entropy vs 1, 2, 4, ..., N samples and vs the number of objects with all N) at "
                        "step --entropy-horizon, written to OUT/entropy.json, .csv, .png; sampling models only")
    p.add_argument("--entropy-horizon", type=int, default=5, help="the prediction step of --entropy (default 5)")
    p.add_argument("--merge", nargs="+", action="extend", default=None, metavar="DIR",
                   help="instead of evaluating: merge the DIRs into --out: shards of one run (per_window.npz), "
                        "or runs of other models under the same protocol (their per-window values too where every "
                        "DIR has per_window.npz and the same windows)")


def run(args) -> int:
    from ..core.engines import EngineError
    from ..core.models import ModelLoadError
    from ..data.dataset import DatasetError
    from ..learn.evaluate import evaluate, load_per_window, merge_models, merge_results, merge_shards, write_outputs
    from pathlib import Path
    if args.entropy:
        return _entropy(args)
    if args.merge:
        import json
        try:
            parts = [json.loads((Path(d) / "metrics.json").read_text()) for d in args.merge]
            if any("shard" in r for r in parts):
                res = merge_shards([load_per_window(d) for d in args.merge])
            elif all((Path(d) / "per_window.npz").exists() for d in args.merge):
                res = merge_models([load_per_window(d) for d in args.merge])    # keeps per_window.npz
            else:
                res = merge_results(parts)
        except (OSError, ValueError, KeyError) as e:
            print(f"sogmp eval --merge: {e}", file=sys.stderr)
            return 2
        print("wrote " + ", ".join(map(str, write_outputs(res, args.out))))
        return 0
    if not args.data or not args.model:
        print("sogmp eval: --data and --model are required (or --merge DIR ...)", file=sys.stderr)
        return 2
    try:
        k, n = (int(x) for x in args.shard.split("/"))
    except ValueError:
        print(f"sogmp eval: --shard takes K/N (e.g. 0/2), got {args.shard!r}", file=sys.stderr)
        return 2
    try:
        res = evaluate(args.data, args.model, args.horizons, args.samples, args.split, args.max_windows,
                       args.batch, args.seed, args.device, args.precision, progress=not args.no_progress,
                       frames=args.frames, engine=args.engine, shard=(k, n),
                       state_path=Path(args.out) / "eval_state.npz" if args.resume else None)
    except (ModelLoadError, EngineError, DatasetError, ValueError) as e:
        print(f"sogmp eval: {e}", file=sys.stderr)
        return 2
    files = write_outputs(res, args.out)
    hs = [0, res["horizons"] // 2 - 1, res["horizons"] - 1]
    scored = f"{res['windows']} windows"
    if n > 1:                                   # a shard scores its part of the protocol's windows
        scored = f"shard {k}/{n}: {len(res['_per_window']['positions'])} of {res['windows']} windows"
        if not len(res['_per_window']['positions']):     # fewer chunks than shards: nothing here, NaN tables
            print(f"{scored} of {res['data']} ({res['split']}): its {-(-res['windows'] // args.batch)} chunks of "
                  f"--batch {args.batch} all fall in other shards; wrote an empty shard (NaN tables) for --merge: "
                  + ", ".join(map(str, files)))
            return 0
    print(f"{scored} of {res['data']} ({res['split']}), {res['samples']} samples")
    for name, ms in res["models"].items():
        cells = "  ".join(f"h{h + 1}: WMSE {ms['wmse']['mean'][h]:.4f} SSIM {ms['ssim']['mean'][h]:.3f} "
                          f"OSPA {ms['ospa']['mean'][h]:.2f}" for h in hs)
        print(f"  {name:>24}  {cells}")
    print("wrote " + ", ".join(map(str, files)))
    return 0


def _entropy(args) -> int:
    from ..core.engines import EngineError
    from ..core.models import ModelLoadError
    from ..data.dataset import DatasetError
    from ..learn.uncertainty import entropy_study, entropy_table, write_entropy_outputs
    if not args.data or not args.model:
        print("sogmp eval --entropy: --data and --model are required", file=sys.stderr)
        return 2
    if args.merge or args.resume or args.shard != "0/1":
        print("sogmp eval --entropy: runs in one piece; --merge, --resume and --shard are for the per-horizon metrics",
              file=sys.stderr)
        return 2
    if args.entropy < 1 or args.entropy_horizon < 1:
        print(f"sogmp eval --entropy: need N >= 1 samples and --entropy-horizon >= 1, got {args.entropy} and "
              f"{args.entropy_horizon}", file=sys.stderr)
        return 2
    try:
        res = entropy_study(args.data, args.model, args.entropy_horizon, args.entropy, args.max_windows, args.split,
                            args.batch, args.seed, args.engine, args.precision, progress=not args.no_progress,
                            device=args.device)
    except (ModelLoadError, EngineError, DatasetError, ValueError) as e:
        print(f"sogmp eval --entropy: {e}", file=sys.stderr)
        return 2
    files = write_entropy_outputs(res, args.out)
    print("\n".join(entropy_table(res)))
    print("wrote " + ", ".join(map(str, files)))
    return 0
