"""Inference engines (core/engines.py): onnxruntime / OpenVINO against torch, exported graphs, errors.

Tolerances: fp32 engines run the same graphs in fp32, max abs difference < 1e-4 on every output;
OpenVINO bf16 (on this CPU with AMX it really runs bf16) is held to max abs < 0.1 and mean abs < 0.01
on probabilities (after a 5-step rollout of a sharpened random model), < 0.1 / 0.02 relative on
single steps. An engine whose package is missing is skipped.
"""
import json
import sys

import pytest
import torch

from sogmp_ros.cli.bench import synthetic_window
from sogmp_ros.cli.main import build_parser, main as cli_main
from sogmp_ros.core.engines import (ENGINES, ONNX_OPSET, EngineError, EngineUnavailable, graph_specs,
                                    make_engine)
from sogmp_ros.core.models import load_model, save_model
from sogmp_ros.core.pipeline import Observation, Predictor
from sogmp_ros.core.scan import HOKUYO_UTM30LX as L
from test_pipeline import sharp_model as _sharp_model

FP32_ATOL = 1e-4
CASES = [("onnxruntime", "fp32"), ("openvino", "fp32"), ("openvino", "bf16")]
PKG = {"onnxruntime": "onnxruntime", "openvino": "openvino"}


def sharp_model(model_type, seed=0):
    """test_pipeline's seeded random model with scaled-up weights, in eval mode."""
    return _sharp_model(model_type, seed).eval()


@pytest.fixture(scope="module")
def models():
    return {t: sharp_model(t) for t in ("sogmp", "sogmp++", "sogmp+++skip", "sogmp+++skip+last", "sogmp+++skip+ctx")}


def engine_for(models, model_type, name, precision):
    pytest.importorskip("onnx")
    pytest.importorskip(PKG[name])
    return make_engine(name, models[model_type], precision)


def step_inputs(batch, seed=1):
    g = torch.Generator().manual_seed(seed)
    x = (torch.rand(batch, 1, 64, 64, generator=g) > 0.8).float()
    h, c = torch.randn(batch, 32, 64, 64, generator=g).tanh(), torch.randn(batch, 32, 64, 64, generator=g)
    m = (torch.rand(batch, 64, 64, generator=g) > 0.9).float()
    z = torch.randn(batch, 2, 16, 16, generator=g)
    return x, (h, c), m, z


def assert_close(got, want, precision):
    assert torch.isfinite(got).all()
    assert got.shape == want.shape and got.dtype == torch.float32
    err = (got - want).abs()
    if precision == "fp32":
        assert err.max() < FP32_ATOL, err.max()
    else:   # bf16: relative to the size of the values
        scale = want.abs().max().clamp_min(1.0)
        assert err.max() < 0.1 * scale and err.mean() < 0.02 * scale, (err.max(), err.mean())


@pytest.mark.parametrize("model_type", ["sogmp", "sogmp++", "sogmp+++skip", "sogmp+++skip+last"])
@pytest.mark.parametrize("name,precision", CASES)
def test_steps_match_torch_for_several_batch_sizes(models, model_type, name, precision):
    model, eng = models[model_type], engine_for(models, model_type, name, precision)
    use_map = model.cfg.use_map
    assert eng.cfg is model.cfg
    for batch in (1, 3, 6):                 # one exported graph, dynamic batch
        x, state, m, z = step_inputs(batch)
        m = m if use_map else None
        with torch.no_grad():
            want_h, want_c = model.convlstm_step(x, state)
            want_mu, want_lv = model.encode(want_h, m)
            newest = x[:, 0] if model.cfg.skip_last else None
            want_p = model.decode(z, want_h, m, newest)           # h, m, x: read by a skip head only
        h, c = eng.convlstm_step(x, state)
        mu, lv = eng.encode(want_h, m)
        got_p = eng.decode(z, want_h, m, newest)
        for got, want in ((h, want_h), (c, want_c), (mu, want_mu), (lv, want_lv), (got_p, want_p)):
            assert_close(got, want, precision)
    h0, c0 = eng.init_state(2, torch.device("cpu"), torch.float32)
    assert h0.shape == c0.shape == (2, 32, 64, 64) and not h0.any() and not c0.any()
    with pytest.raises(ValueError, match="local map"):
        eng.encode(h0, None if use_map else torch.zeros(2, 64, 64))


@pytest.fixture(scope="module")
def reference(models):
    """Per model type: a Predictor on torch, an observation, its noise and the torch rollout (horizon 5)."""
    out = {}
    r, p, v = synthetic_window(2, seed=3)
    for t, model in models.items():
        ref = Predictor(model)
        obs = ref.observe(r, L, p, v, 5)
        eps = ref.draw_noise(2, 5, 3, torch.Generator().manual_seed(1))
        out[t] = ref, obs, eps, ref.rollout(obs, 5, 3, eps)
    return out


@pytest.mark.parametrize("model_type", ["sogmp", "sogmp++", "sogmp+++skip", "sogmp+++skip+last", "sogmp+++skip+ctx"])
@pytest.mark.parametrize("name,precision", CASES)
@pytest.mark.parametrize("fused", [True, False], ids=["fused", "per-step"])
def test_rollout_matches_torch(models, reference, model_type, name, precision, fused):
    engine_for(models, model_type, name, precision)          # skips without the package
    ref, obs, eps, want = reference[model_type]
    assert want.std(1).max() > 0.05, "samples must differ for this test to mean anything"
    pred = Predictor(models[model_type], precision=precision, engine=name)
    assert pred.engine.fused                                  # the default: the whole rollout as one graph
    pred.engine.fused = fused
    got = pred.rollout(obs, 5, 3, eps)
    assert bool(pred.engine._rollouts) == fused               # the fused graph is built only when used
    assert got.shape == (2, 3, 64, 64) and torch.isfinite(got).all()
    err = (got - want).abs()
    if precision == "fp32":
        assert err.max() < FP32_ATOL, err.max()
        naive = pred.rollout_naive(obs, 2, 1, eps[:2, :, :1])   # the authors' loop through the engine
        assert (naive - ref.rollout(obs, 2, 1, eps[:2, :, :1])).abs().max() < FP32_ATOL
    else:
        assert err.max() < 0.1 and err.mean() < 0.01, (err.max(), err.mean())


def publisher_model():
    """A SOGMP++ with a publisher whose VAE is another random model's (so the published and fed-back maps differ)."""
    from sogmp_ros.core.models import SOGMP, ModelConfig
    both = SOGMP(ModelConfig(model_type="sogmp++", skip=True, skip_last=True, publisher=True))
    state = dict(sharp_model("sogmp+++skip+last", seed=0).state_dict())
    state.update({"pub." + k: t for k, t in sharp_model("sogmp+++skip+last", seed=1).state_dict().items()
                  if k.startswith(("encoder.", "decoder.", "skip."))})
    both.load_state_dict(state)
    return both.eval()


@pytest.mark.parametrize("kind", ["lean", "publisher"])
@pytest.mark.parametrize("name", ["onnxruntime", "openvino"])
def test_models_that_feed_back_another_map_run_as_the_fused_graph_only(name, kind):
    """A lean head or a publisher publishes one map and feeds back another: the fused graph (exact_rollout traced)
    carries both; the per-step graphs would lose one, so they are refused with one line, never run silently wrong."""
    pytest.importorskip("onnx")
    pytest.importorskip(PKG[name])
    model = sharp_model("sogmp+++skip+last+lean") if kind == "lean" else publisher_model()
    ref = Predictor(model)
    r, p, v = synthetic_window(2, seed=5)
    obs = ref.observe(r, L, p, v, 5)
    eps = ref.draw_noise(2, 5, 3, torch.Generator().manual_seed(3))
    pred = Predictor(model, engine=name)
    assert (pred.rollout(obs, 5, 3, eps) - ref.rollout(obs, 5, 3, eps)).abs().max() < FP32_ATOL
    with pytest.raises(EngineError, match="fused rollout graph only"):
        pred.rollout_authors(obs, 2, 1, eps[:2, :, :1])
    with pytest.raises(EngineError, match="fused rollout graph only"):
        make_engine(name, model, "fp32", fused=False)


@pytest.mark.parametrize("model_type", ["sogmp+++skip"])
def test_fused_graph_past_the_window_every_step_and_any_batch(models, model_type):
    """A horizon longer than the window (steps k > tau see only predictions), every step returned, and
    one graph per (tau, steps, samples) that takes any batch size."""
    engine_for(models, model_type, "onnxruntime", "fp32")
    model = models[model_type]
    ref, pred = Predictor(model), Predictor(model, engine="onnxruntime")
    r, p, v = synthetic_window(3, seed=5)
    obs = ref.observe(r, L, p, v, 6)
    obs.grids = obs.grids[:, -4:]                                # tau = 4 < 6 steps
    eps = ref.draw_noise(3, 6, 2, torch.Generator().manual_seed(2))
    want = ref.rollout(obs, 6, 2, eps, return_steps=True)      # [B, n, S, X, Y]
    got = pred.rollout(obs, 6, 2, eps, return_steps=True)
    assert got.shape == want.shape == (3, 6, 2, 64, 64)
    assert (got - want).abs().max() < FP32_ATOL
    assert (want[:, 5] - want[:, 3]).abs().max() > 0.05          # the steps differ: a real comparison
    one = Observation(grids=obs.grids[1:2], local_map=None if obs.local_map is None else obs.local_map[1:2],
                      reference=obs.reference[1:2])
    got1 = pred.rollout(one, 6, 2, eps[:, 1:2])
    assert (got1 - want[1:2, -1]).abs().max() < FP32_ATOL
    assert list(pred.engine._rollouts) == [(4, 6, 2)]           # the batch-3 graph served batch 1


def test_warm_up_builds_the_fused_graph_for_the_job(models):
    engine_for(models, "sogmp++", "openvino", "fp32")
    pred = Predictor(models["sogmp++"], engine="openvino")
    assert not pred.engine._rollouts
    pred.warm_up(horizon=4, num_samples=3)
    assert list(pred.engine._rollouts) == [(10, 4, 3)]


def test_auto_engine_picks_openvino_for_the_sampler_on_the_cpu_only(models, monkeypatch):
    from sogmp_ros.core.engines import auto_engine
    from sogmp_ros.core.models import SOGMPStudent
    assert auto_engine("cuda", "fp16", "sogmp++")[0] == "torch"
    assert auto_engine("cpu", "fp32", "sogmp_student")[0] == "torch"
    assert Predictor(SOGMPStudent(), engine="auto").engine_name == "torch"       # the student runs on torch
    pytest.importorskip("onnx")
    pytest.importorskip("openvino")
    for prec in ("fp32", "bf16"):
        assert auto_engine("cpu", prec, "sogmp++") == ("openvino", "auto: openvino fused rollout on the CPU")
    assert Predictor(models["sogmp"], engine="auto").engine_name == "openvino"
    monkeypatch.setitem(sys.modules, "openvino", None)
    name, note = auto_engine("cpu", "fp32", "sogmp++")
    assert name == "torch" and "pip install onnx openvino" in note


def test_torch_engine_is_the_model_and_compile_is_torch_only(models):
    pred = Predictor(models["sogmp"])
    assert pred.engine is pred.model and pred.engine_name == "torch"
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    pred = Predictor(models["sogmp"], engine="onnxruntime", compile=True)
    assert not pred.compiled and "engine 'torch' only" in pred.compile_error
    assert pred.engine.providers == ["CPUExecutionProvider"]


def test_unknown_engine_and_unsupported_settings_fail_with_one_line(models):
    model = models["sogmp"]
    cases = [(("nope", "fp32", "cpu"), "unknown engine 'nope': expected one of torch, onnxruntime, openvino"),
             (("onnxruntime", "bf16", "cpu"), "engine 'onnxruntime' runs fp32 only, got precision 'bf16'"),
             (("openvino", "fp16", "cpu"), "engine 'openvino' runs fp32 or bf16, got precision 'fp16'"),
             (("openvino", "fp32", "cuda"), "engine 'openvino' runs on the CPU, got device 'cuda'")]
    for args, msg in cases:
        with pytest.raises(EngineError) as e:
            make_engine(args[0], model, *args[1:])
        assert str(e.value) == msg and not isinstance(e.value, EngineUnavailable)
    with pytest.raises(EngineError, match="unknown engine"):
        Predictor(model, engine="nope")
    assert ENGINES == ("torch", "onnxruntime", "openvino")


@pytest.mark.parametrize("name,missing", [("onnxruntime", "onnxruntime"), ("openvino", "openvino"),
                                          ("openvino", "onnx")])
def test_missing_package_names_the_pip_package(models, monkeypatch, name, missing):
    monkeypatch.setitem(sys.modules, missing, None)         # `import missing` now raises ImportError
    with pytest.raises(EngineUnavailable) as e:
        Predictor(models["sogmp"], engine=name)
    assert str(e.value) == f"engine {name!r} needs the {missing} package: pip install {missing}"


def test_export_cli_writes_graphs_onnxruntime_runs(tmp_path, capsys):
    pytest.importorskip("onnx")
    ort = pytest.importorskip("onnxruntime")
    path = save_model(tmp_path / "pp.pt", sharp_model("sogmp++", seed=4), {"note": "test card"})
    out = tmp_path / "onnx"
    assert cli_main(["export", str(path), "--format", "onnx", "--out", str(out)]) == 0
    desc = json.loads((out / "sogmp_onnx.json").read_text())
    assert desc["opset"] == ONNX_OPSET == 17 and desc["model_type"] == "sogmp++"
    assert desc["card"]["note"] == "test card" and desc["config"]["use_map"] is True
    model, _ = load_model(path)                              # the weights as stored (fp16 on disk)
    x, (h, c), m, z = step_inputs(4, seed=2)
    with torch.no_grad():
        want = {"convlstm_step": model.convlstm_step(x, (h, c)), "encode": model.encode(h, m),
                "decode": (model.decode(z),)}
    feeds = {"convlstm_step": {"x": x, "h": h, "c": c}, "encode": {"h": h, "m": m}, "decode": {"z": z}}
    for g, spec in graph_specs(model.cfg).items():
        entry = desc["graphs"][g]
        assert list(entry["inputs"]) == list(spec["inputs"]) and entry["inputs"] == {
            k: {"shape": s, "dtype": "float32"} for k, s in spec["inputs"].items()}
        sess = ort.InferenceSession(str(out / entry["file"]), providers=["CPUExecutionProvider"])
        assert [i.name for i in sess.get_inputs()] == list(spec["inputs"])
        assert all(i.shape[0] == "batch" for i in sess.get_inputs())
        got = sess.run(list(entry["outputs"]), {k: t.numpy() for k, t in feeds[g].items()})
        for a, b in zip(got, want[g]):
            assert (torch.from_numpy(a) - b).abs().max() < FP32_ATOL
    assert "sogmp_onnx.json" in capsys.readouterr().out

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"PK\x03\x04 not a torch file")
    for target in (bad, tmp_path / "missing.pt"):
        assert cli_main(["export", str(target), "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("sogmp export: ") and str(target) in err and "\n" not in err


def test_export_cli_writes_the_fused_rollout_graph(tmp_path, capsys):
    pytest.importorskip("onnx")
    ort = pytest.importorskip("onnxruntime")
    path = save_model(tmp_path / "s.pt", sharp_model("sogmp", seed=4), {})
    out = tmp_path / "onnx"
    assert cli_main(["export", str(path), "--out", str(out), "--rollout", "3", "2"]) == 0
    entry = json.loads((out / "sogmp_onnx.json").read_text())["rollout_graph"]
    assert entry["file"] == "rollout_t10_n3_s2.onnx" and (entry["steps"], entry["samples"]) == (3, 2)
    model, _ = load_model(path)
    ref = Predictor(model)
    r, p, v = synthetic_window(1, seed=6)
    obs = ref.observe(r, L, p, v, 3)
    eps = ref.draw_noise(1, 3, 2, torch.Generator().manual_seed(3))
    want = ref.rollout(obs, 3, 2, eps, return_steps=True).transpose(0, 1)        # [n, B, S, X, Y]
    sess = ort.InferenceSession(str(out / entry["file"]), providers=["CPUExecutionProvider"])
    got, = sess.run(None, {"grids": obs.grids.numpy(), "eps": eps.numpy()})
    assert got.shape == tuple(want.shape) and (torch.from_numpy(got) - want).abs().max() < FP32_ATOL
    assert cli_main(["export", str(path), "--out", str(out), "--rollout", "0", "2"]) == 2
    assert "steps >= 1" in capsys.readouterr().err


def test_replay_and_eval_take_an_engine(tmp_path):
    from sogmp_ros.learn.evaluate import resolve
    for verb in ("replay", "eval"):
        p = build_parser(verb)
        base = ["replay", "bag", "--out", "o"] if verb == "replay" else ["eval", "--out", "o"]
        assert p.parse_args(base).engine == "auto"               # as the node
        assert p.parse_args(base + ["--engine", "openvino"]).engine == "openvino"
    assert resolve("last-frame", engine="nope").predictor.engine_name == "torch"   # trivial: never rolls out
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    path = save_model(tmp_path / "s.pt", sharp_model("sogmp"), {})
    assert resolve(str(path), engine="onnxruntime").predictor.engine_name == "onnxruntime"


def test_node_takes_an_engine_and_stops_with_one_line_for_an_unusable_one(tmp_path, monkeypatch):
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from sogmp_ros.nodes.predictor import PredictorNode, StartupError
    path = save_model(tmp_path / "pp.pt", sharp_model("sogmp++"), {})
    monkeypatch.setitem(sys.modules, "openvino", None)
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        for engine, phrase in (("nope", "expected one of auto, torch, onnxruntime, openvino"),
                               ("openvino", "needs the openvino package: pip install openvino")):
            with pytest.raises(StartupError) as e:
                PredictorNode(context=ctx, parameter_overrides=[Parameter("model_path", value=str(path)),
                                                                Parameter("engine", value=engine)])
            msg = str(e.value)
            assert msg.startswith(f"parameter engine={engine!r}") and phrase in msg and "\n" not in msg, msg
        node = PredictorNode(context=ctx, parameter_overrides=[Parameter("model_path", value=str(path)),
                                                               Parameter("engine", value="auto")])
        try:   # openvino "missing": auto falls back to torch and says how to get the faster engine
            assert node.predictor.engine_name == "torch" and "pip install onnx openvino" in node.device_note
        finally:
            node.close()
            node.destroy_node()
        pytest.importorskip("onnx")
        pytest.importorskip("onnxruntime")
        node = PredictorNode(context=ctx, parameter_overrides=[Parameter("model_path", value=str(path)),
                                                               Parameter("engine", value="onnxruntime")])
        try:
            assert node.predictor.engine_name == "onnxruntime" and node.device_note.startswith("cpu fp32 onnxruntime")
            assert node.describe_parameter("engine").read_only
        finally:
            node.close()
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx, uninstall_handlers=True)   # as the default context does


def test_export_form_of_the_cell_is_the_same_step(models):
    """The graphs are traced with ``ConvLSTMCell.split_gates`` (one conv per gate, the weights sliced):
    it computes the same step as the one-conv cell, and the tracing context restores the flag."""
    from sogmp_ros.core.engines import _export_form
    model = models["sogmp++"]
    x, state, _, _ = step_inputs(3)
    with torch.no_grad():
        want = model.convlstm_step(x, state)
        with _export_form(model):
            assert model.cell.split_gates
            got = model.convlstm_step(x, state)
    assert not model.cell.split_gates
    for g, w in zip(got, want):
        assert (g - w).abs().max() < 1e-5


def test_exported_step_graph_has_no_gate_split(models):
    """The exported step graph holds four gate convolutions and no Split of the gate tensor (what
    OpenVINO ran with a slow reference kernel in bf16)."""
    onnx = pytest.importorskip("onnx")
    from sogmp_ros.core.engines import onnx_graphs
    graph = onnx.load_from_string(onnx_graphs(models["sogmp"])["convlstm_step"]).graph
    ops = [n.op_type for n in graph.node]
    assert ops.count("Conv") == 4 and "Split" not in ops and "Slice" not in ops, ops
