"""Inference engines for the rollout: the torch model itself, or its exported graphs run by
onnxruntime or OpenVINO.

An engine offers exactly what ``Predictor.rollout`` / ``rollout_naive`` call on the model, so both
drive any engine unchanged:

    cfg                                   the model's ModelConfig
    init_state(B, device, dtype)          -> zero (h, c), each [B, hidden, X, Y]
    convlstm_step(x [B,1,X,Y], (h, c))    -> (h', c')                    graph ``convlstm_step``
    convlstm(frames [B,T,X,Y])            -> (h, c) after T steps (rollout_naive; a loop of the above)
    encode(h [B,hidden,X,Y], m [B,X,Y])   -> (mu, logvar) [B,2,16,16]   graph ``encode`` (m: SOGMP++ only)
    decode(z [B,2,16,16], h, m)           -> probabilities [B,X,Y]       graph ``decode`` (sigmoid included;
                                             h and m are inputs of the graph only for a model with a skip head)

Engines, chosen by name in :func:`make_engine`:

- ``torch`` (default): the model itself; every precision and device ``Predictor`` supports.
- ``onnxruntime``: fp32. CPU (CPUExecutionProvider); with ``device`` cuda it asks for the
  TensorrtExecutionProvider / CUDAExecutionProvider of an onnxruntime-gpu install. The GPU path
  was not run here (no GPU on the development machine); only the CPU provider is tested.
- ``openvino``: the CPU. ``fp32`` sets ``INFERENCE_PRECISION_HINT`` to f32, so the graphs run exactly
  in fp32 (OpenVINO's own default on CPUs with AMX / AVX512-BF16 is bf16); ``bf16`` sets the hint to
  bf16, which OpenVINO honours on CPUs with bf16 support (elsewhere it runs fp32).

The three graphs are exported on the fly from the loaded torch model (a model file is all a user
needs) and kept in memory by a fingerprint of the weights, so several engines or predictors built
from the same model export once; :func:`export_onnx` also writes them, with a JSON description,
to a directory (``sogmp export``). Every graph has a dynamic batch dimension ``batch``; all
tensors are float32 in NCHW layout. The ONNX opset is pinned to :data:`ONNX_OPSET`.

Exporter: torch's TorchScript-based ONNX exporter (``torch.onnx.export(..., dynamo=False)``). It
works with the torch this package is tested with (2.13), needs only the ``onnx`` package and writes
opset 17 natively. The torch.export-based exporter (torch's default since 2.9) would also need the
``onnxscript`` package and implements opset 18 and up only (it converts down to 17 afterwards).
torch marks the TorchScript exporter deprecated; its DeprecationWarning is silenced here. Should a
later torch drop it, switching to ``dynamo=True`` (with ``dynamic_shapes`` for the batch
dimension and onnxscript installed) is the change to make.

Tensors cross the engine boundary as torch tensors: inputs become numpy views of contiguous fp32
CPU tensors (a copy only where a tensor lives on the GPU or in channels-last layout), outputs are
wrapped with ``torch.from_numpy`` (no copy) and moved to the predictor's device.
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib
import io
import json
import warnings
from collections import OrderedDict
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

ENGINES = ("torch", "onnxruntime", "openvino")
ONNX_OPSET = 17
GRAPH_FORMAT = "sogmp_ros/onnx/1"
PACKAGES = {"onnxruntime": ("onnx", "onnxruntime"), "openvino": ("onnx", "openvino")}  # engine -> pip packages
_CACHE_SIZE = 8                                                         # models whose graphs stay in memory
_GRAPHS: OrderedDict[str, dict[str, bytes]] = OrderedDict()             # fingerprint -> {graph: ONNX bytes}


class EngineError(RuntimeError):
    """An engine cannot be built: unknown name, or a precision / device it does not run (one line)."""


class EngineUnavailable(EngineError):
    """The optional package an engine needs is not installed (one line naming the pip package)."""


# ---------------------------------------------------------------------------------- the graphs
def graph_specs(cfg) -> dict[str, dict]:
    """Inputs and outputs of the three graphs: {graph: {"inputs": {name: shape}, "outputs": {...}}}
    with shapes as lists whose first entry is the dynamic dimension "batch"."""
    n, L = cfg.grid_size, cfg.latent_size
    state = ["batch", cfg.hidden, n, n]
    latent = ["batch", cfg.latent_channels, L, L]
    return {
        "convlstm_step": {"inputs": {"x": ["batch", 1, n, n], "h": state, "c": state},
                          "outputs": {"h_next": state, "c_next": state}},
        "encode": {"inputs": {"h": state, **({"m": ["batch", n, n]} if cfg.use_map else {})},
                   "outputs": {"mu": latent, "logvar": latent}},
        "decode": {"inputs": {"z": latent, **({"h": state} if cfg.skip else {}),
                              **({"m": ["batch", n, n]} if cfg.skip and cfg.use_map else {}),
                              **({"x": ["batch", n, n]} if cfg.skip_last else {})},
                   "outputs": {"prob": ["batch", n, n]}},
    }


class _Step(nn.Module):
    """(x [B,1,X,Y], h, c) -> (h', c'): one ConvLSTM step with the state passed explicitly."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, x, h, c):
        return self.model.convlstm_step(x, (h, c))


class _Encode(nn.Module):
    """(h [B,hidden,X,Y], m [B,X,Y] for SOGMP++) -> (mu, logvar)."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, h, m=None):
        return self.model.encode(h, m)


class _Decode(nn.Module):
    """(z [B,2,16,16], and h, m, x as a skip head reads them) -> occupancy probabilities [B,X,Y]."""

    def __init__(self, model):
        super().__init__()
        self.model = model
        self.names = list(graph_specs(model.cfg)["decode"]["inputs"])          # z, then h, m, x as present

    def forward(self, *tensors):
        kw = dict(zip(self.names, tensors))
        return self.model.decode(kw.pop("z"), **kw)


class _Rollout(nn.Module):
    """(grids [B,tau,X,Y], m [B,X,Y] for SOGMP++, eps [n,B,S,2,16,16]) -> samples [n,B,S,X,Y]: the whole
    exact rollout (``pipeline.exact_rollout``) unrolled for one (tau, n, S), traced into one graph."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, grids, *rest):
        from .pipeline import exact_rollout     # pipeline imports this module
        m, eps = (rest[0], rest[1]) if self.model.cfg.use_map else (None, rest[0])
        hidden = self.model.cfg.hidden
        zeros = lambda ref: (torch.zeros_like(ref).unsqueeze(1).repeat(1, hidden, 1, 1),) * 2  # noqa: E731
        return exact_rollout(self.model, grids, m, eps, zeros)


def rollout_spec(cfg, tau: int, steps: int, samples: int) -> dict:
    """Inputs and outputs of the fused rollout graph for ``tau`` observed frames, ``steps`` steps and
    ``samples`` samples (fixed by the graph); the batch dimension is dynamic (dimension 0 of grids / m,
    1 of eps and samples)."""
    n, L = cfg.grid_size, cfg.latent_size
    return {"inputs": {"grids": ["batch", tau, n, n], **({"m": ["batch", n, n]} if cfg.use_map else {}),
                       "eps": [steps, "batch", samples, cfg.latent_channels, L, L]},
            "outputs": {"samples": [steps, "batch", samples, n, n]}}


def _export_rollout(model, tau: int, steps: int, samples: int) -> bytes:
    """The fused rollout graph of ``model`` (eval mode) for (tau, steps, samples) -> ONNX bytes."""
    spec = rollout_spec(model.cfg, tau, steps, samples)
    w = next(model.parameters())
    dummy = tuple(torch.zeros([2 if d == "batch" else d for d in s], device=w.device) for s in spec["inputs"].values())
    axes = {k: {s.index("batch"): "batch"} for k, s in {**spec["inputs"], **spec["outputs"]}.items()}
    buf = io.BytesIO()
    was_training = model.training
    try:
        with warnings.catch_warnings(), torch.no_grad(), _export_form(model):
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            torch.onnx.export(_Rollout(model).eval(), dummy, buf, dynamo=False, opset_version=ONNX_OPSET,
                              input_names=list(spec["inputs"]), output_names=list(spec["outputs"]),
                              dynamic_axes=axes)
    finally:
        model.train(was_training)
    return buf.getvalue()


_WRAPPERS = {"convlstm_step": _Step, "encode": _Encode, "decode": _Decode}


@contextlib.contextmanager
def _export_form(model):
    """Trace the ConvLSTM cells in their export form (``ConvLSTMCell.split_gates``: one conv per gate,
    same weights and values; 1.4-1.5x faster in OpenVINO bf16: docs/experiments/ov_profile.py), restored afterwards."""
    cells = [m for m in model.modules() if hasattr(m, "split_gates")]
    try:
        for m in cells:
            m.split_gates = True
        yield
    finally:
        for m in cells:
            m.split_gates = False


def fingerprint(model) -> str:
    """sha256 over the config and every weight / buffer: the key of the in-memory graph cache."""
    d = hashlib.sha256(json.dumps(asdict(model.cfg), sort_keys=True).encode())
    for k, v in model.state_dict().items():
        d.update(k.encode())
        d.update(v.detach().cpu().contiguous().numpy().tobytes())
    return d.hexdigest()


def _export(model, graph: str, spec: dict) -> bytes:
    """One graph of ``model`` (eval mode: BatchNorm with its running statistics) -> ONNX bytes."""
    w = next(model.parameters())
    dummy = tuple(torch.zeros([2, *s[1:]], device=w.device) for s in spec["inputs"].values())  # batch 2
    names = [*spec["inputs"], *spec["outputs"]]
    buf = io.BytesIO()
    with warnings.catch_warnings(), _export_form(model):
        warnings.simplefilter("ignore", DeprecationWarning)     # the TorchScript exporter's notice
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        torch.onnx.export(_WRAPPERS[graph](model).eval(), dummy, buf, dynamo=False, opset_version=ONNX_OPSET,
                          input_names=list(spec["inputs"]), output_names=list(spec["outputs"]),
                          dynamic_axes={k: {0: "batch"} for k in names})
    return buf.getvalue()


def onnx_graphs(model) -> dict[str, bytes]:
    """{"convlstm_step" | "encode" | "decode": ONNX bytes} of ``model``, exported once per set of
    weights (cached in memory for the last few models). A model with a lean head, a publisher or feed_unlean has
    none: its decode graph would have to return two maps (the fed-back and the published one), so it runs as the
    fused rollout only."""
    if getattr(model, "feeds_apart", False):
        raise EngineError("a model that feeds back another map than it publishes (cfg.lean, cfg.publisher, "
                          "cfg.feed_unlean) is exported as the fused rollout graph only; the per-step graphs (engine "
                          "fused=False, the authors' algorithm, export without a rollout shape) are not written for it")
    _require("onnx", "exporting the ONNX graphs")    # torch's exporter writes them with it
    key = fingerprint(model)
    if key in _GRAPHS:
        _GRAPHS.move_to_end(key)
        return _GRAPHS[key]
    was_training = model.training
    try:
        graphs = {g: _export(model, g, spec) for g, spec in graph_specs(model.cfg).items()}
    finally:
        model.train(was_training)       # the exporter leaves the wrappers' mode on the model
    _GRAPHS[key] = graphs
    while len(_GRAPHS) > _CACHE_SIZE:
        _GRAPHS.popitem(last=False)
    return graphs


def rollout_graph(model, tau: int, steps: int, samples: int) -> bytes:
    """The fused rollout graph of ``model`` for (tau, steps, samples) as ONNX bytes, exported once per
    set of weights and shape (cached in memory with the per-step graphs)."""
    _require("onnx", "exporting the ONNX graphs")
    key = f"{fingerprint(model)}/rollout/{tau}/{steps}/{samples}"
    if key not in _GRAPHS:
        _GRAPHS[key] = {"rollout": _export_rollout(model, tau, steps, samples)}
        while len(_GRAPHS) > _CACHE_SIZE:
            _GRAPHS.popitem(last=False)
    _GRAPHS.move_to_end(key)
    return _GRAPHS[key]["rollout"]


def export_onnx(model, out_dir, card: dict | None = None, rollout: tuple[int, int] | None = None) -> list[Path]:
    """Write ``convlstm_step.onnx``, ``encode.onnx``, ``decode.onnx`` and ``sogmp_onnx.json`` (inputs,
    outputs, shapes, opset, how to run the rollout, the model card) into ``out_dir``; -> the paths."""
    if getattr(model, "deterministic_stats", False):
        raise EngineError(f"model type {model.cfg.model_type!r} has no exported graphs yet: export works for "
                          "the sampling models (sogmp, sogmp++, sogmp_nemc)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg = model.cfg
    files = []
    for g, data in onnx_graphs(model).items():
        files.append(out / f"{g}.onnx")
        files[-1].write_bytes(data)
    specs = graph_specs(cfg)
    desc = {
        "format": GRAPH_FORMAT,
        "opset": ONNX_OPSET,
        "exporter": f"torch.onnx.export (TorchScript-based, dynamo=False), torch {torch.__version__}",
        "model_type": cfg.model_type,
        "config": asdict(cfg),
        "weights_sha256": fingerprint(model),
        "dtype": "float32",
        "layout": "NCHW; dimension 0 'batch' is dynamic",
        "graphs": {g: {"file": f"{g}.onnx",
                       "inputs": {k: {"shape": s, "dtype": "float32"} for k, s in spec["inputs"].items()},
                       "outputs": {k: {"shape": s, "dtype": "float32"} for k, s in spec["outputs"].items()}}
                   for g, spec in specs.items()},
        "rollout": [
            "grids o_1..o_tau [B, tau, X, Y] in {0, 1}, ego-motion compensated into the frame predicted for t + n "
            "(SOGMP++ also takes the local static map m [B, X, Y]); see sogmp_ros/core/pipeline.py",
            "step k = 1..n: (h, c) = zeros, then convlstm_step over the last tau frames of "
            "[o_1..o_tau, p_1..p_{k-1}] (x = one frame [B, 1, X, Y]), oldest first",
            "mu, logvar = encode(h[, m]);  z = mu + eps * exp(0.5 * logvar) with eps ~ N(0, I) "
            f"[B, {cfg.latent_channels}, {cfg.latent_size}, {cfg.latent_size}]",
            "p_k = decode(z" + (", h" + (", m" if cfg.use_map else "") + (", x" if cfg.skip_last else "")
                                if cfg.skip else "")
            + ") (occupancy probabilities [B, X, Y]), fed back as the newest frame"
            + (" (x: the newest frame of the window, [B, X, Y])" if cfg.skip_last else ""),
            "S samples: run S copies in the batch dimension; the prediction is the mean (and std) over them",
        ],
        "card": card or {},
    }
    if rollout is not None:      # the fused rollout for one (steps, samples): one call per prediction
        steps, samples = rollout
        if steps < 1 or samples < 1:
            raise EngineError(f"rollout needs steps >= 1 and samples >= 1, got {steps}, {samples}")
        name = f"rollout_t{cfg.history}_n{steps}_s{samples}.onnx"
        files.append(out / name)
        files[-1].write_bytes(rollout_graph(model, cfg.history, steps, samples))
        spec = rollout_spec(cfg, cfg.history, steps, samples)
        desc["rollout_graph"] = {
            "file": name, "tau": cfg.history, "steps": steps, "samples": samples,
            "inputs": {k: {"shape": v, "dtype": "float32"} for k, v in spec["inputs"].items()},
            "outputs": {k: {"shape": v, "dtype": "float32"} for k, v in spec["outputs"].items()},
            "use": "the whole exact rollout in one call (what the onnxruntime / openvino engines run): grids = the "
                   "compensated window oldest first, eps = every draw N(0, I); samples[k] is step k + 1 for every "
                   "sample; the prediction is the mean (and std) of samples[-1] over the sample axis"}
    files.append(out / "sogmp_onnx.json")
    files[-1].write_text(json.dumps(desc, indent=2) + "\n")
    return files


# ---------------------------------------------------------------------------------- the engines
def _require(pkg: str, who: str):
    """The optional package ``pkg`` (import name = pip name), or EngineUnavailable naming it."""
    try:
        return importlib.import_module(pkg)
    except ImportError:
        raise EngineUnavailable(f"{who} needs the {pkg} package: pip install {pkg}") from None


def _to_numpy(t: torch.Tensor) -> np.ndarray:
    """An NCHW-contiguous fp32 numpy view of ``t`` (copied only off the GPU / out of channels-last)."""
    return np.ascontiguousarray(t.detach().to("cpu", torch.float32).numpy())


class GraphEngine:
    """The model interface the rollout uses, over the exported graphs; subclasses provide
    ``_load(onnx_bytes) -> run(inputs: {name: array}) -> list of numpy arrays`` (outputs in the order of
    the graph's spec).

    ``fused`` (default): ``Predictor.rollout`` runs the whole exact rollout as one graph
    (:meth:`fused_rollout`), exported and compiled on first use for each (tau, steps, samples) and kept;
    the three per-step graphs serve ``rollout_naive`` / ``rollout_authors`` and ``fused=False``, loaded
    on first use (at once with ``fused=False``)."""

    name = ""

    def __init__(self, model, device: torch.device, fused: bool = True):
        self.cfg = model.cfg
        self.device = device
        self.fused = fused
        self.specs = graph_specs(model.cfg)
        self._model = model                                      # exported from again for a new rollout shape
        self._graphs: dict[str, object] = {}                     # the per-step graphs, loaded on first use
        self._rollouts: dict[tuple[int, int, int], object] = {}
        if not fused:
            self._load_step_graphs()

    def _load_step_graphs(self):
        if not self._graphs:
            self._graphs = {g: self._load(data) for g, data in onnx_graphs(self._model).items()}

    def _load(self, data: bytes, static: bool = False):
        """-> run(inputs); ``static``: the engine may specialise the graph to each new set of input shapes
        (OpenVINO does: its kernels for static shapes are faster, docs/experiments/ov_static_shapes.py)."""
        raise NotImplementedError

    def _run(self, graph: str, inputs: dict[str, np.ndarray]):
        self._load_step_graphs()
        return self._graphs[graph](inputs)

    def _call(self, graph: str, *tensors) -> list[torch.Tensor]:
        arrays = dict(zip(self.specs[graph]["inputs"], map(_to_numpy, tensors)))
        return [torch.from_numpy(a).to(self.device) for a in self._run(graph, arrays)]

    def fused_rollout(self, grids, m, eps) -> torch.Tensor:
        """grids [B,tau,X,Y], m [B,X,Y] (SOGMP++) or None, eps [n,B,S,2,16,16] -> samples [n,B,S,X,Y]:
        ``pipeline.exact_rollout`` as one graph call (same draws, same result)."""
        if self.cfg.use_map and m is None:
            raise ValueError(f"model_type {self.cfg.model_type!r} needs the local map m ([B,X,Y]), got None")
        key = (grids.shape[1], eps.shape[0], eps.shape[2])
        run = self._rollouts.get(key)
        if run is None:
            run = self._rollouts[key] = self._load(rollout_graph(self._model, *key), static=True)
        names = list(rollout_spec(self.cfg, *key)["inputs"])
        arrays = dict(zip(names, map(_to_numpy, [grids] + ([m] if self.cfg.use_map else []) + [eps])))
        return torch.from_numpy(run(arrays)[0]).to(self.device)

    def init_state(self, batch: int, device=None, dtype=None):
        """Zero (h, c), each [B, hidden, X, Y], fp32 NCHW: the graphs' layout and precision (``dtype``
        is taken for the model's signature and not used)."""
        shape = (batch, self.cfg.hidden, self.cfg.grid_size, self.cfg.grid_size)
        device = self.device if device is None else device
        return torch.zeros(shape, device=device), torch.zeros(shape, device=device)

    def convlstm_step(self, x, state):
        """x [B,1,X,Y] (or [B,X,Y]), state (h, c) [B,hidden,X,Y] -> new (h, c)."""
        h, c = self._call("convlstm_step", x if x.dim() == 4 else x.unsqueeze(1), *state)
        return h, c

    def convlstm(self, frames, state=None):
        """Run the step over frames [B,T,X,Y] (oldest first) from ``state`` (zeros if None)."""
        state = self.init_state(frames.shape[0]) if state is None else state
        for t in range(frames.shape[1]):                          # temporal recursion (sequential)
            state = self.convlstm_step(frames[:, t:t + 1], state)
        return state

    def encode(self, h, m=None):
        """h [B,hidden,X,Y], m [B,X,Y] / [B,1,X,Y] (SOGMP++ only) -> (mu, logvar) [B,2,16,16]."""
        if self.cfg.use_map and m is None:
            raise ValueError(f"model_type {self.cfg.model_type!r} needs the local map m ([B,X,Y]), got None")
        if not self.cfg.use_map and m is not None:
            raise ValueError(f"model_type {self.cfg.model_type!r} takes no local map m; pass m=None")
        mu, logvar = self._call("encode", h, *([] if m is None else [m.reshape(h.shape[0], *h.shape[-2:])]))
        return mu, logvar

    def decode(self, z, h=None, m=None, x=None):
        """z [B,2,16,16] -> occupancy probabilities [B,X,Y]; h [B,hidden,X,Y], m (SOGMP++) and x (the newest
        frame, ``cfg.skip_last``) are read by a skip head only (``cfg.skip``), as in the model."""
        if not self.cfg.skip:
            return self._call("decode", z)[0]
        last = self.cfg.skip_last
        if h is None or (self.cfg.use_map and m is None) or (last and x is None):
            raise ValueError("this model has a skip head (cfg.skip): decode needs h (and m for SOGMP++, "
                             "x with skip_last)")
        flat = lambda t: t.reshape(h.shape[0], *h.shape[-2:])  # noqa: E731
        extra = [h] + ([flat(m)] if self.cfg.use_map else []) + ([flat(x)] if last else [])
        return self._call("decode", z, *extra)[0]


class OnnxRuntimeEngine(GraphEngine):
    """The graphs in onnxruntime sessions, fp32. CPU; with device cuda the TensorRT / CUDA providers
    of an onnxruntime-gpu install, CPU as fallback (not run here: no GPU on the development machine)."""

    name = "onnxruntime"

    def __init__(self, model, device: torch.device, fused: bool = True):
        ort = _require("onnxruntime", f"engine {self.name!r}")
        self.ort, self.providers = ort, ["CPUExecutionProvider"]
        if device.type == "cuda":
            gpu = [p for p in ("TensorrtExecutionProvider", "CUDAExecutionProvider")
                   if p in ort.get_available_providers()]
            if not gpu:
                raise EngineUnavailable("engine 'onnxruntime' on cuda needs an onnxruntime with the CUDA provider: "
                                        "pip install onnxruntime-gpu")
            self.providers = gpu + self.providers
        super().__init__(model, device, fused)

    def _load(self, data, static=False):
        session = self.ort.InferenceSession(data, providers=self.providers)
        return lambda inputs: session.run(None, inputs)


class OpenVinoEngine(GraphEngine):
    """The graphs compiled by OpenVINO for the CPU, fp32 exact (hint f32) or bf16 (hint bf16)."""

    name = "openvino"
    HINTS = {"fp32": "f32", "bf16": "bf16"}

    def __init__(self, model, device: torch.device, precision: str, fused: bool = True):
        ov = _require("openvino", f"engine {self.name!r}")
        self.core = ov.Core()
        # as many threads as torch uses (its default: the cores; `--threads` / `--workers` set it)
        self.config = {"INFERENCE_PRECISION_HINT": self.HINTS[precision], "PERFORMANCE_HINT": "LATENCY",
                       "INFERENCE_NUM_THREADS": torch.get_num_threads()}
        super().__init__(model, device, fused)

    def _load(self, data, static=False):
        if not static:
            compiled = self.core.compile_model(self.core.read_model(data), "CPU", self.config)
            return lambda inputs: compiled(inputs).to_tuple()   # outputs copied out of the request
        per_shape = {}                                       # input shapes -> graph compiled for them

        def run(inputs):
            shapes = tuple(a.shape for a in inputs.values())
            if shapes not in per_shape:
                graph = self.core.read_model(data)
                graph.reshape({k: list(a.shape) for k, a in inputs.items()})
                per_shape[shapes] = self.core.compile_model(graph, "CPU", self.config)
            return per_shape[shapes](inputs).to_tuple()
        return run


def auto_engine(device_type: str, precision: str, model_type: str) -> tuple[str, str]:
    """What ``engine: auto`` runs -> (engine, note): OpenVINO's fused rollout graph for a sampling model on
    the CPU at fp32 / bf16 when its packages are installed (the fastest exact engine measured on the
    development CPU, docs/performance.md), torch otherwise (CUDA, the one-pass student and the
    deterministic baselines, or OpenVINO missing)."""
    if device_type != "cpu":
        return "torch", f"auto: torch on {device_type}"
    if model_type not in ("sogmp", "sogmp++", "sogmp_nemc"):
        return "torch", f"auto: torch for model_type {model_type}"
    if precision not in OpenVinoEngine.HINTS:
        return "torch", f"auto: torch for precision {precision}"
    try:
        for pkg in PACKAGES["openvino"]:
            _require(pkg, "engine 'auto'")
    except EngineUnavailable:
        return "torch", "auto: torch (pip install onnx openvino for the faster openvino engine)"
    return "openvino", "auto: openvino fused rollout on the CPU"


def make_engine(name: str, model, precision: str = "fp32", device: str | torch.device = "cpu",
                fused: bool = True):
    """The engine ``name`` (see ENGINES) for ``model`` (in eval mode, on ``device``): the model itself
    for "torch", else a :class:`GraphEngine` over its exported graphs. Raises EngineError for an
    unknown name or a precision / device the engine does not run, EngineUnavailable (a subclass)
    when its package is missing; both one line."""
    device = torch.device(device)
    if name == "torch":
        return model
    if name not in ENGINES:
        raise EngineError(f"unknown engine {name!r}: expected one of {', '.join(ENGINES)}")
    if name == "onnxruntime" and precision != "fp32":
        raise EngineError(f"engine 'onnxruntime' runs fp32 only, got precision {precision!r}")
    if name == "openvino" and device.type != "cpu":
        raise EngineError(f"engine 'openvino' runs on the CPU, got device {device.type!r}")
    if name == "openvino" and precision not in OpenVinoEngine.HINTS:
        raise EngineError(f"engine 'openvino' runs fp32 or bf16, got precision {precision!r}")
    for pkg in PACKAGES[name]:                    # before any export work
        _require(pkg, f"engine {name!r}")
    if name == "onnxruntime":
        return OnnxRuntimeEngine(model, device, fused)
    return OpenVinoEngine(model, device, precision, fused)
