"""SOGMP / SOGMP++ / SOGMP_NEMC network: structure, API, determinism, loss."""
import math

import pytest
import torch

from sogmp_ros.core.models import (AUTHORS_PARAMETER_COUNTS, SOGMP, ConvLSTMCell, ModelConfig,
                                   kl_divergence, loss_fn, num_parameters)


def _frames(b=2, t=10, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(b, t, 64, 64, generator=g) > 0.9).float()


def _model(kind="sogmp", seed=0):
    torch.manual_seed(seed)
    return SOGMP(ModelConfig(kind)).eval()


def _expected_params(map_channel: int) -> int:
    """Parameter count worked out from the layer list of the authors' code."""
    conv = lambda cin, cout, k, bias=True: cin * cout * k * k + (cout if bias else 0)
    bn = lambda c: 2 * c
    convlstm = conv(1 + 32, 4 * 32, 3)
    residual = conv(128, 64, 3, False) + bn(64) + conv(64, 128, 1, False) + bn(128)
    encoder = (conv(32 + map_channel, 64, 4) + bn(64) + conv(64, 128, 4) + bn(128)
               + 2 * residual + 2 * conv(128, 2, 1))
    decoder = (conv(2, 128, 1) + 2 * residual + conv(128, 64, 4) + bn(64) + conv(64, 64, 4) + bn(64)
               + conv(64, 1, 3))
    return convlstm + encoder + decoder


@pytest.mark.parametrize("kind,map_channel", [("sogmp", 0), ("sogmp++", 1), ("sogmp_nemc", 0)])
def test_parameter_counts_match_authors_code(kind, map_channel):
    n = num_parameters(SOGMP(ModelConfig(kind)))
    assert n == _expected_params(map_channel) == AUTHORS_PARAMETER_COUNTS[kind]
    assert n == {"sogmp": 730_245, "sogmp++": 731_269, "sogmp_nemc": 730_245}[kind]


def test_config_flags_and_validation():
    assert (ModelConfig("sogmp").use_map, ModelConfig("sogmp").compensate) == (False, True)
    assert (ModelConfig("sogmp++").use_map, ModelConfig("sogmp++").compensate) == (True, True)
    assert (ModelConfig("sogmp_nemc").use_map, ModelConfig("sogmp_nemc").compensate) == (False, False)
    with pytest.raises(ValueError, match="unknown model_type"):
        ModelConfig("sogmp+")
    from dataclasses import asdict
    d = asdict(ModelConfig("sogmp++"))
    assert ModelConfig.from_dict(d) == ModelConfig("sogmp++")
    d["use_map"] = False
    with pytest.raises(ValueError, match="disagrees"):
        ModelConfig.from_dict(d)


def test_api_shapes():
    m = _model("sogmp++")
    x, mp = _frames(3), torch.rand(3, 64, 64)
    h, c = m.init_state(3, torch.device("cpu"), torch.float32)
    assert h.shape == c.shape == (3, 32, 64, 64) and h.abs().sum() == 0 and c.abs().sum() == 0
    h, c = m.convlstm_step(x[:, 0:1], (h, c))
    assert h.shape == c.shape == (3, 32, 64, 64)
    h, c = m.convlstm(x)
    mu, logvar = m.encode(h, mp)
    assert mu.shape == logvar.shape == (3, 2, 16, 16)
    assert m.decode(mu).shape == (3, 64, 64)
    prob, mu2, lv2 = m(x, mp)
    assert prob.shape == (3, 64, 64) and ((prob > 0) & (prob < 1)).all()
    assert torch.equal(mu, mu2) and torch.equal(logvar, lv2)
    with pytest.raises(ValueError, match=r"frames must be \[B,T,64,64\]"):
        m(x.unsqueeze(2), mp)


def test_convlstm_cell_gate_order_by_hand():
    cell = ConvLSTMCell(1, 2, 3)
    with torch.no_grad():
        cell.conv.weight.zero_()
        # gates (i, f, o, g) per hidden channel: biases 0, 0, 0, 2 -> i = f = o = 0.5, g = tanh(2)
        cell.conv.bias.copy_(torch.tensor([0, 0, 0, 0, 0, 0, 2.0, 2.0]))
    c0 = torch.full((1, 2, 4, 4), 0.4)
    h, c = cell(torch.ones(1, 1, 4, 4), (torch.zeros(1, 2, 4, 4), c0))
    c_ref = 0.5 * 0.4 + 0.5 * math.tanh(2.0)
    assert torch.allclose(c, torch.full_like(c, c_ref))
    assert torch.allclose(h, torch.full_like(h, 0.5 * math.tanh(c_ref)))


def test_convlstm_resumes_from_state():
    """Running frames in two chunks with the carried state equals one pass (prefix sharing)."""
    m, x = _model(), _frames()
    with torch.no_grad():
        h_full, c_full = m.convlstm(x)
        s = m.convlstm(x[:, :6])
        h2, c2 = m.convlstm(x[:, 6:], s)
        s = m.init_state(2)
        for t in range(10):
            s = m.convlstm_step(x[:, t], s)
    assert torch.allclose(h_full, h2, atol=1e-6) and torch.allclose(c_full, c2, atol=1e-6)
    assert torch.allclose(h_full, s[0], atol=1e-6)


def test_map_is_required_for_sogmp_pp_and_rejected_otherwise():
    x = _frames()
    with pytest.raises(ValueError, match="needs the local map m"):
        _model("sogmp++")(x)
    with pytest.raises(ValueError, match="takes no local map"):
        _model("sogmp")(x, torch.rand(2, 64, 64))
    with pytest.raises(ValueError, match="local map m must be"):
        _model("sogmp++")(x, torch.rand(3, 64, 64))
    m = _model("sogmp++")
    eps = torch.zeros(2, 2, 16, 16)
    with torch.no_grad():
        a, mu_a, _ = m(x, torch.zeros(2, 64, 64), eps)
        b, mu_b, _ = m(x, torch.ones(2, 64, 64), eps)
        c, _, _ = m(x, torch.ones(2, 1, 64, 64), eps)  # [B,1,H,W] accepted too
    assert not torch.allclose(mu_a, mu_b)          # m enters the encoder
    assert torch.equal(b, c)


def test_same_eps_same_output_and_reparameterisation():
    m, x = _model(), _frames()
    g = torch.Generator().manual_seed(1)
    eps = torch.randn(2, 2, 16, 16, generator=g)
    with torch.no_grad():
        p1, mu, logvar = m(x, eps=eps)
        p2, _, _ = m(x, eps=eps.clone())
        p3, _, _ = m(x, eps=-eps)
        p0, _, _ = m(x, eps=torch.zeros_like(eps))
        torch.manual_seed(5)
        r1, _, _ = m(x)
        torch.manual_seed(5)
        r2, _, _ = m(x)
        manual = m.decode(mu + eps * torch.exp(0.5 * logvar))
        logits = m.decode(mu + eps * torch.exp(0.5 * logvar), return_logits=True)
    assert torch.equal(p1, p2) and torch.equal(r1, r2)
    assert not torch.allclose(p1, p3)
    assert torch.allclose(p0, m.decode(mu))        # eps = 0 -> z = mu
    assert torch.allclose(p1, manual) and torch.allclose(torch.sigmoid(logits), p1)


def test_residual_does_not_modify_its_input():
    m = _model()
    x = torch.randn(2, 128, 16, 16)
    x0 = x.clone()
    m.encoder.res.layers[0](x)
    assert torch.equal(x, x0)


@pytest.mark.parametrize("kind", ["sogmp", "sogmp++"])
def test_backward_fp32_and_bf16_autocast(kind):
    m = SOGMP(ModelConfig(kind)).train()
    x = _frames(2, 4)
    mp = torch.rand(2, 64, 64) if kind == "sogmp++" else None
    target = x[:, -1]
    for use_bf16 in (False, True):
        m.zero_grad()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
            logits, mu, logvar = m(x, mp, return_logits=True)
            total, bce, kl = loss_fn(logits, target, mu, logvar, from_logits=True)
        assert logits.dtype == (torch.bfloat16 if use_bf16 else torch.float32)
        assert total.dtype == bce.dtype == kl.dtype == torch.float32
        total.backward()
        grads = [p.grad for p in m.parameters()]
        assert all(g is not None and torch.isfinite(g).all() for g in grads)
        assert m.cell.conv.weight.grad.abs().sum() > 0 and m.encoder.mu.weight.grad.abs().sum() > 0


def test_bf16_forward_close_to_fp32():
    m, x = _model("sogmp"), _frames()
    eps = torch.randn(2, 2, 16, 16, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        p32, _, _ = m(x, eps=eps)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            p16, _, _ = m(x, eps=eps)
    assert (p16.float() - p32).abs().max() < 0.05


def test_loss_by_hand():
    prob = torch.tensor([[[0.5, 0.25]], [[0.8, 0.1]]])                # [B=2,1,2]
    target = torch.tensor([[[1.0, 0.0]], [[1.0, 1.0]]])
    mu = torch.zeros(2, 2, 1, 1)
    logvar = torch.zeros(2, 2, 1, 1)
    mu[0, 0] = 1.0                                                     # KL = mu^2 / 2 = 0.5
    logvar[1, 1] = math.log(2.0)                                       # KL = (2 - 1 - log 2) / 2
    bce_ref = (-math.log(0.5) - math.log(0.75) - math.log(0.8) - math.log(0.1)) / 2
    kl_ref = (0.5 + 0.5 * (1 - math.log(2.0))) / 2
    total, bce, kl = loss_fn(prob, target, mu, logvar, beta=0.01)
    assert bce.item() == pytest.approx(bce_ref, rel=1e-6)
    assert kl.item() == pytest.approx(kl_ref, rel=1e-6)
    assert total.item() == pytest.approx(bce_ref + 0.01 * kl_ref, rel=1e-6)
    assert torch.allclose(kl_divergence(mu, logvar), torch.tensor([0.5, 0.5 * (1 - math.log(2.0))]))
    logits = torch.log(prob / (1 - prob))
    t2, b2, k2 = loss_fn(logits, target, mu, logvar, beta=0.01, from_logits=True)
    assert b2.item() == pytest.approx(bce_ref, rel=1e-5) and t2.item() == pytest.approx(total.item(), rel=1e-5)


def test_loss_is_finite_at_saturation_and_checks_shapes():
    target = torch.tensor([[1.0, 0.0]])
    z = torch.zeros(1, 2, 1, 1)
    total, bce, _ = loss_fn(torch.tensor([[0.0, 1.0]]), target, z, z)   # worst case probabilities
    # clamped to [1e-7, 1 - 1e-7] in fp32: about -log(1e-7) = 16.1 per cell, not inf
    assert torch.isfinite(total) and bce.item() == pytest.approx(2 * -math.log(1e-7), rel=1e-2)
    _, bce, _ = loss_fn(torch.tensor([[-200.0, 200.0]]), target, z, z, from_logits=True)
    assert bce.item() == pytest.approx(400.0)
    with pytest.raises(ValueError, match="differ in shape"):
        loss_fn(torch.zeros(1, 64, 64), torch.zeros(1, 1, 64, 64), z, z)


def test_skip_head_starts_as_the_authors_network_and_needs_h():
    """ModelConfig.skip: a zero-initialised head added to trained weights changes nothing until trained;
    once non-zero it adds per-cell logits computed from h (and m); decode without h is an error."""
    torch.manual_seed(0)
    base = SOGMP(ModelConfig(model_type="sogmp++")).eval()
    skip = SOGMP(ModelConfig(model_type="sogmp++", skip=True)).eval()
    missing, unexpected = skip.load_state_dict(base.state_dict(), strict=False)
    assert not unexpected and sorted(missing) == ["skip.net.0.bias", "skip.net.0.weight",
                                                  "skip.net.2.bias", "skip.net.2.weight"]
    assert num_parameters(skip) - num_parameters(base) == 33 * 16 * 9 + 16 + 16 * 9 + 1
    frames = (torch.rand(2, 10, 64, 64) > 0.9).float()
    m = (torch.rand(2, 64, 64) > 0.9).float()
    eps = torch.randn(2, 2, 16, 16)
    with torch.no_grad():
        want = base(frames, m, eps=eps)[0]
        assert torch.equal(skip(frames, m, eps=eps)[0], want)
        skip.skip.net[-1].bias.fill_(1.5)                  # constant extra logit: sigmoid shifts everywhere
        got = skip(frames, m, eps=eps, return_logits=True)[0]
        ref = base(frames, m, eps=eps, return_logits=True)[0]
        torch.testing.assert_close(got, ref + 1.5)
        with pytest.raises(ValueError, match="skip head"):
            skip.decode(eps)
        with pytest.raises(ValueError, match="local map"):
            skip.decode(eps, torch.zeros(2, 32, 64, 64), None)
