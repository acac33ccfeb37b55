"""The paper's learned baselines (core/models/convlstm.py, phydnet.py, deeptracking.py, baselines.py):
parameter counts vs Table 1, shapes, the rollout feeding predictions back, PhyDNet's moment filters and
loss, the model file, training through `sogmp train`, and the Predictor / eval / node start-up running them.

Behavioural tests use narrow configs of the same modules (the default widths cost seconds per window
on a small CPU); the parameter counts and the `sogmp train` smoke runs use the default networks."""
import json
import math

import numpy as np
import pytest
import torch

from sogmp_ros.cli.bench import synthetic_window
from sogmp_ros.core.models import (BASELINE_PARAMETER_COUNTS, BASELINE_TYPES, PAPER_BASELINE_PARAMETER_COUNTS,
                                   PAPER_BASELINE_PARAMETERS, ConvLSTMBaseline, ConvLSTMConfig, ModelLoadError,
                                   PhyDNetBaseline, PhyDNetConfig, baseline_loss, build_model, load_model,
                                   num_parameters, save_model)
from sogmp_ros.core.pipeline import Predictor
from sogmp_ros.core.scan import HOKUYO_UTM30LX as L
from test_train import cfg as train_cfg
from test_train import tiny_dataset  # noqa: F401 (fixture)

SMALL = {"convlstm": {"hidden": [8, 8], "kernel_size": 3},
         "phydnet": {"channels": 16, "lstm_hidden": [16], "lstm_kernel": 3},
         "deeptracking": {"enc_channels": 8, "hidden": 8, "layers": 2}}
TABLE_FACTOR = 1.05      # every default network is within 5 % of the SOGMP paper's Table 1


def small(kind, seed=0):
    torch.manual_seed(seed)
    return build_model({"model_type": kind, **SMALL[kind]}).eval()


def frames(b=2, t=10, seed=1):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(b, t, 64, 64, generator=g) > 0.9).float()


@pytest.mark.parametrize("kind", BASELINE_TYPES)
def test_parameter_counts_match_the_constant_and_table_1(kind):
    n = num_parameters(build_model({"model_type": kind}))
    assert n == BASELINE_PARAMETER_COUNTS[kind]
    paper = PAPER_BASELINE_PARAMETERS[kind]
    assert 1 / TABLE_FACTOR < n / paper < TABLE_FACTOR


def test_convlstm_counting_reproduces_shi_et_al_moving_mnist_network():
    """Shi et al. 2015, Table 1: the 3-layer 128-64-64 ConvLSTM with 5x5 kernels over 16x16x16 patches
    has 7.585M parameters; this module's cell and encoder-forecaster give exactly that."""
    n = num_parameters(ConvLSTMBaseline(ConvLSTMConfig(hidden=(128, 64, 64))))
    assert round(n / 1e6, 3) == 7.585


@pytest.mark.parametrize("kind", BASELINE_TYPES)
def test_rollout_shapes_range_and_feedback(kind):
    model = small(kind)
    x = frames()
    with torch.no_grad():
        mean, std = model.rollout_stats(x, None, 3)
        assert mean.shape == std.shape == (2, 3, 64, 64)
        assert (mean >= 0).all() and (mean <= 1).all() and not std.any()
        assert mean[:, 0].std() > 1e-4                                     # not a constant map
        # m is ignored: any local map gives the same prediction
        torch.testing.assert_close(model.rollout_stats(x, torch.ones(2, 64, 64), 3)[0], mean)
        # step k is the one-step prediction after [o_1 .. o_tau, p_1 .. p_{k-1}]: p_1 is fed back
        p1 = model(x)
        torch.testing.assert_close(p1, mean[:, 0])
        torch.testing.assert_close(model(torch.cat([x, p1[:, None]], 1)), mean[:, 1], atol=1e-5, rtol=0)
        torch.testing.assert_close(model(torch.cat([x, mean[:, :2]], 1)), mean[:, 2], atol=1e-5, rtol=0)
        # and step 2 depends on it: feeding an empty grid instead gives another step 2
        other = model(torch.cat([x, torch.zeros_like(p1)[:, None]], 1))
        assert (other - mean[:, 1]).abs().max() > 1e-4
        logits, _ = model.rollout_stats(x, None, 2, return_logits=True)
        torch.testing.assert_close(torch.sigmoid(logits), mean[:, :2])
        with pytest.raises(ValueError, match="frames must be"):
            model.rollout_stats(x[:, :, :32], None, 2)


def test_phydnet_filters_are_derivatives_and_the_moment_loss_by_hand():
    model = small("phydnet")
    cell = model.phycell
    assert model.moment_loss().item() < 1e-6                       # starts at the exact moments
    i = torch.arange(16.0)
    ramp = i[:, None].expand(16, 16)                               # h[i, j] = i
    square = (i[None, :] ** 2).expand(16, 16)                      # h[i, j] = j^2
    def deriv(h, a, b):                                            # filter (a, b) applied to h, interior
        w = cell.filters[a * 7 + b, 0]
        return torch.nn.functional.conv2d(h[None, None], w[None, None], padding=3)[0, 0, 4:-4, 4:-4]
    torch.testing.assert_close(deriv(ramp, 1, 0), torch.ones(8, 8), atol=1e-3, rtol=0)      # d/di i = 1
    torch.testing.assert_close(deriv(ramp, 0, 1), torch.zeros(8, 8), atol=1e-3, rtol=0)
    torch.testing.assert_close(deriv(square, 0, 2), torch.full((8, 8), 2.0), atol=1e-2, rtol=0)  # d2/dj2 j^2
    torch.testing.assert_close(deriv(square, 0, 0), square[4:-4, 4:-4], atol=1e-3, rtol=1e-4)  # identity
    # the centre tap carries only the (0, 0) moment: +0.1 there adds 0.1^2 to the loss
    with torch.no_grad():
        cell.filters[10, 0, 3, 3] += 0.1
    assert model.moment_loss().item() == pytest.approx(0.01, abs=1e-5)
    # the training loss: BCE at p = 0.5 is log 2 per cell for any target, + moment_weight x moment loss
    logits = torch.zeros(2, 64, 64)
    target = (torch.rand(2, 64, 64) > 0.5).float()
    total, bce, terms = baseline_loss(model, logits, target)
    assert bce.item() == pytest.approx(4096 * math.log(2), rel=1e-6)
    assert terms["moment"].item() == pytest.approx(0.01, abs=1e-5)
    assert total.item() == pytest.approx(bce.item() + model.cfg.moment_weight * 0.01, rel=1e-6)
    assert baseline_loss(small("convlstm"), logits, target)[2] == {}


def test_phydnet_latent_stays_bounded_once_training_moves_the_combination():
    """Two Adam steps at lr 1e-3 move every c_{i,j} by about 1e-3. Without the GroupNorm on the derivative maps
    (module docstring) the exact 7 x 7 high-order filters then multiply h by ~200 per frame: |h| reached 1e29 after
    14 frames and the rollout gave NaN from step 2 (session 27, found by deploy/gpu/session.sh's CPU check)."""
    model = small("phydnet")
    with torch.no_grad():
        w = model.phycell.combine.weight
        w.copy_(torch.empty_like(w).uniform_(-2e-3, 2e-3, generator=torch.Generator().manual_seed(3)))
    x = frames(b=1, t=30)
    state = model.init_state(1)
    with torch.no_grad():
        for t in range(30):
            state = model.observe(x[:, t], state)
        assert state[0].abs().max() < 50
        mean, _ = model.rollout_stats(x[:, :10], None, 10)
        assert torch.isfinite(mean).all()


@pytest.mark.parametrize("kind", BASELINE_TYPES)
def test_save_load_round_trip_and_errors(kind, tmp_path):
    model = small(kind)
    path = save_model(tmp_path / f"{kind}.pt", model, {"note": "test"})
    raw = torch.load(path, weights_only=True)
    assert all(v.dtype == torch.float16 for v in raw["state_dict"].values() if v.is_floating_point())
    loaded, card = load_model(path, expected_type=kind)
    assert type(loaded) is type(model) and loaded.cfg == model.cfg and not loaded.training
    assert card["architecture"]["paper_table_parameters"] == PAPER_BASELINE_PARAMETER_COUNTS[kind]
    assert card["architecture"]["parameters"] == num_parameters(model) and card["note"] == "test"
    assert type(model.cfg).from_dict(json.loads(path.with_suffix(".json").read_text())["config"]) == model.cfg
    x = frames(1)
    with torch.no_grad():
        a, b = model.rollout_stats(x, None, 2)[0], loaded.rollout_stats(x, None, 2)[0]
    assert (a - b).abs().max() < 1e-2                                          # fp16 weights
    with pytest.raises(ModelLoadError, match=f"model type is '{kind}'"):
        load_model(path, expected_type="sogmp++")
    # the state dict of a narrow network under the default config: named, one line
    bad = dict(raw, config={**raw["config"], **{k: v for k, v in build_model({"model_type": kind}).cfg.__dict__.items()
                                                   if k in SMALL[kind]}})
    torch.save(bad, tmp_path / "mismatch.pt")
    with pytest.raises(ModelLoadError, match="state dict does not match the config") as e:
        load_model(tmp_path / "mismatch.pt")
    assert "\n" not in str(e.value) and str(tmp_path / "mismatch.pt") in str(e.value)
    torch.save(dict(raw, config={**raw["config"], "widths": 3}), tmp_path / "badcfg.pt")
    with pytest.raises(ModelLoadError, match="bad config"):
        load_model(tmp_path / "badcfg.pt")
    (tmp_path / "cut.pt").write_bytes(path.read_bytes()[:2000])
    with pytest.raises(ModelLoadError, match="not a readable torch file"):
        load_model(tmp_path / "cut.pt")


@pytest.mark.parametrize("kind", BASELINE_TYPES)
def test_predictor_eval_and_node_startup_run_the_baselines(kind, tmp_path, tiny_dataset):  # noqa: F811
    path = save_model(tmp_path / f"{kind}.pt", small(kind), {})
    model, _ = load_model(path)
    pred = Predictor(model)
    assert pred.deterministic and not pred.use_map
    r, p, v = synthetic_window(2, seed=4)
    out = pred.predict(r, L, p, v, horizon=3, num_samples=8)
    assert out.samples.shape == (2, 1, 64, 64) and out.mean.shape == out.std.shape == (2, 64, 64)
    assert not out.std.any() and (out.mean >= 0).all() and (out.mean <= 1).all()
    obs = out.observation
    assert obs.local_map is None
    with torch.no_grad():
        mu, _ = model.rollout_stats(obs.grids, None, 3)
    torch.testing.assert_close(out.mean, mu[:, -1], atol=1e-5, rtol=0)
    steps, sd = pred.rollout_stats(obs, 3, 8, return_steps=True)
    assert steps.shape == (2, 3, 64, 64) and not sd.any()
    with pytest.raises(ValueError):
        pred.predict(r, L, p, v, horizon=3, num_samples=8, naive="authors")
    bf16 = Predictor(load_model(path)[0], precision="bf16").predict(r, L, p, v, horizon=3, num_samples=8)
    assert (bf16.mean - out.mean).abs().max() < 0.05 and not bf16.std.any()
    # sogmp eval: the file as a contender
    from sogmp_ros.learn.evaluate import evaluate
    res = evaluate(tiny_dataset, [str(path)], horizons=2, samples=1, max_windows=2, batch=2, progress=False)
    scores = res["models"][f"{kind}:{kind}"]
    assert len(scores["wmse"]["mean"]) == 2 and all(np.isfinite(scores["wmse"]["mean"]))
    # the predictor node's start-up takes the type and the file
    from sogmp_ros.core.runtime import prepare_predictor
    from sogmp_ros.nodes.predictor_params import predictor_parameters
    c = {name: default for name, default, *_ in predictor_parameters()}
    c.update(model_type=kind, model_path=str(path), device="cpu")
    run = prepare_predictor(c, warn=lambda line: None)
    assert run.predictor.deterministic and run.card["config"]["model_type"] == kind


@pytest.fixture
def narrow(monkeypatch):
    """The trainer builds the narrow configs (fast steps; the same code as the default networks)."""
    import sogmp_ros.learn.train as train_mod
    monkeypatch.setattr(train_mod, "build_model", lambda d: build_model({**d, **SMALL[d["model_type"]]}))


def test_trainer_loss_learning_init_and_refusals(tiny_dataset, tmp_path, narrow):  # noqa: F811
    from sogmp_ros.learn.train import Trainer
    idx = np.array([0, 7, 20, 33])
    t = Trainer(train_cfg(tiny_dataset, tmp_path / "p.ckpt", model_type="phydnet", lr=3e-3), progress=False)
    first = t.train_step(idx)
    assert set(first) == {"loss", "bce", "moment", "lr"}
    assert first["loss"] == pytest.approx(first["bce"] + t.model.cfg.moment_weight * first["moment"], rel=1e-5)
    t = Trainer(train_cfg(tiny_dataset, tmp_path / "d.ckpt", model_type="deeptracking", lr=3e-3), progress=False)
    first = t.train_step(idx)
    assert set(first) == {"loss", "bce", "lr"} and first["loss"] == first["bce"]
    for _ in range(7):
        last = t.train_step(idx)
    assert last["bce"] < 0.8 * first["bce"]                    # it learns the repeated batch
    t.cfg.max_steps = 9
    t.fit()
    v = t.validate()
    assert set(v) == {"loss", "bce"} and np.isfinite(v["loss"])
    path = t.export(tmp_path / "d.pt")
    card = load_model(path, expected_type="deeptracking")[1]
    assert card["training"]["steps"] == 9 and "BCE" in card["training"]["loss"] and "beta" not in card["training"]
    warm = Trainer(train_cfg(tiny_dataset, tmp_path / "w.ckpt", model_type="deeptracking", init=str(path), seed=5),
                   progress=False)
    shipped = load_model(path)[0]
    for (k, a), (_, b) in zip(warm.model.state_dict().items(), shipped.state_dict().items()):
        assert torch.equal(a, b), k
    with pytest.raises(ModelLoadError, match="model type is 'deeptracking'"):
        Trainer(train_cfg(tiny_dataset, tmp_path / "x.ckpt", model_type="convlstm", init=str(path)), progress=False)
    with pytest.raises(ValueError, match="SOGMP heads"):
        Trainer(train_cfg(tiny_dataset, tmp_path / "s.ckpt", model_type="convlstm", skip=True), progress=False)


@pytest.mark.parametrize("kind,steps", [("convlstm", 2), ("deeptracking", 2), ("phydnet", 1)])
def test_sogmp_train_smoke(kind, steps, tiny_dataset, tmp_path):  # noqa: F811
    """`sogmp train --model KIND` trains the default network a step or two and exports a loadable file, at the
    default precision (auto: bf16 on a CPU with AMX / AVX-512 BF16, fp32 on an AVX2-only one, where emulated bf16
    made the full-size PhyDNet step take minutes)."""
    from sogmp_ros.core.pipeline import resolve_precision
    from sogmp_ros.cli.main import main
    out, exp = tmp_path / "b.ckpt", tmp_path / "b.pt"
    rc = main(["train", "--data", str(tiny_dataset), "--model", kind, "--out", str(out), "--steps", str(steps),
               "--batch-size", "1", "--device", "cpu", "--val-every", "0",
               "--no-progress", "--export", str(exp)])
    assert rc == 0
    assert torch.load(out, weights_only=False)["step"] == steps
    model, card = load_model(exp, expected_type=kind)
    assert num_parameters(model) == BASELINE_PARAMETER_COUNTS[kind]
    assert card["training"]["steps"] == steps and card["training"]["windows_seen"] == steps
    assert card["training"]["precision"] == resolve_precision("auto", "cpu")
    assert isinstance(model, {"convlstm": ConvLSTMBaseline, "phydnet": PhyDNetBaseline}.get(kind, type(model)))
    if kind == "phydnet":
        assert "moment" in card["training"]["loss"] and isinstance(model.cfg, PhyDNetConfig)
