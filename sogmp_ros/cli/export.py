"""`sogmp export MODEL --format onnx --out DIR`: the network as three ONNX graphs for other runtimes.

Writes ``convlstm_step.onnx`` (x, h, c -> h_next, c_next), ``encode.onnx`` (h[, m] -> mu, logvar),
``decode.onnx`` (z -> prob), each with a dynamic batch dimension, and ``sogmp_onnx.json`` (inputs,
outputs, shapes, opset, how the rollout drives the graphs, the model card), so that onnxruntime or
TensorRT users (e.g. on a Jetson) can run the rollout of ``core/pipeline.py`` themselves. With
``--rollout STEPS SAMPLES`` also ``rollout_t10_n{STEPS}_s{SAMPLES}.onnx``: the whole exact rollout as one graph
(grids[, m], eps -> samples of every step), what the onnxruntime / OpenVINO engines run.
See ``core/engines.py`` for the exporter and the graphs.
"""
from __future__ import annotations

import sys
import warnings


def add_arguments(p):
    p.add_argument("model", help="model file (.pt) or packaged name: sogmp, sogmp++")
    p.add_argument("--format", default="onnx", choices=["onnx"], help="graph format (default onnx)")
    p.add_argument("--out", required=True, help="output directory for the graphs and sogmp_onnx.json")
    p.add_argument("--rollout", nargs=2, type=int, metavar=("STEPS", "SAMPLES"),
                   help="also write the fused rollout graph for this horizon and sample count (e.g. 6 8, the "
                        "node's defaults): the whole exact rollout in one call, for TensorRT / onnxruntime users")


def run(args) -> int:
    from ..core.engines import EngineError, export_onnx
    from ..core.models import ModelLoadError, load_model
    from ..paths import resolve_model_path
    try:
        with warnings.catch_warnings():   # torch's unpickler warns about some corrupt files: the error says it
            warnings.simplefilter("ignore")
            model, card = load_model(resolve_model_path(args.model))
        files = export_onnx(model, args.out, card, rollout=tuple(args.rollout) if args.rollout else None)
    except (ModelLoadError, EngineError, OSError) as e:
        print(f"sogmp export: {e}", file=sys.stderr)
        return 2
    print(f"{model.cfg.model_type} -> " + ", ".join(str(f) for f in files))
    return 0
