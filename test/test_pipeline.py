"""The shared prediction pipeline: exact fast rollout, seeding, shapes, frames."""
import copy
import math

import pytest
import torch

from sogmp_ros.cli.bench import synthetic_window
from sogmp_ros.core.models import SOGMP, ModelConfig
from sogmp_ros.core.pipeline import Predictor, seeded_generator
from sogmp_ros.core.scan import HOKUYO_UTM30LX as L


def sharp_model(model_type, seed=0):
    """A random model with weights scaled up so that its outputs depend strongly on inputs and noise.
    ``model_type`` may end in "+skip": that model with the skip head, its zero last layer made random, or in
    "+skip+last": the skip head that also reads the newest frame (ModelConfig.skip_last), or in "+skip+ctx": the
    skip head with an 8-channel context branch (ModelConfig.skip_context), its zero last layer made random too. A
    further "+lean" adds an 8-channel lean head (ModelConfig.lean), its zero last layer made random."""
    torch.manual_seed(seed)
    lean = model_type.endswith("+lean")
    model_type = model_type.removesuffix("+lean")
    ctx = model_type.endswith("+skip+ctx")
    last = model_type.endswith("+skip+last")
    base = model_type.removesuffix("+last").removesuffix("+ctx")
    skip = base.endswith("+skip")
    model = SOGMP(ModelConfig(model_type=base.removesuffix("+skip"), skip=skip, skip_last=last,
                              skip_context=8 if ctx else 0, lean=8 if lean else 0))
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(2.0)
        if skip:
            for p in model.skip.net[-1].parameters():
                p.normal_(0.0, 0.2)
        if ctx:
            for p in model.skip.context[-1].parameters():
                p.normal_(0.0, 0.2)
        if lean:
            for p in model.lean.net[-1].parameters():
                p.normal_(0.0, 0.2)
    return model


@pytest.mark.parametrize("model_type,horizon", [("sogmp", 1), ("sogmp", 6), ("sogmp", 12), ("sogmp++", 6),
                                                ("sogmp_nemc", 4), ("sogmp+++skip", 6), ("sogmp+++skip+last", 6),
                                                ("sogmp+skip+last", 12), ("sogmp+++skip+ctx", 6),
                                                ("sogmp+++skip+last+lean", 6), ("sogmp+++skip+lean", 12)])
def test_fast_rollout_equals_naive_loop(model_type, horizon):
    r, p, v = synthetic_window(2, seed=horizon)
    pred = Predictor(sharp_model(model_type))
    obs = pred.observe(r, L, p, v, horizon)
    eps = pred.draw_noise(2, horizon, 3, torch.Generator().manual_seed(1))
    fast = pred.rollout(obs, horizon, 3, eps)
    naive = pred.rollout_naive(obs, horizon, 3, eps)
    authors = pred.rollout_authors(obs, horizon, 3, eps)          # samples batched, window re-run
    assert fast.shape == (2, 3, 64, 64)
    assert fast.std(1).max() > 0.05, "samples must differ for this test to mean anything"
    torch.testing.assert_close(fast, naive, rtol=0, atol=1e-5)
    torch.testing.assert_close(authors, naive, rtol=0, atol=1e-5)


@pytest.mark.parametrize("horizon", [4, 12])
def test_lean_head_leans_the_published_maps_only(horizon):
    """A lean head of bias b alone must publish sigmoid(logit(p) + b) at every step, where p is what the same model
    without the head publishes: then every fed-back frame is the unleaned map (fed back leaned, steps >= 2 would
    differ). Past the window too (horizon 12 > tau)."""
    r, p, v = synthetic_window(2, seed=3)
    leaned = sharp_model("sogmp+++skip+last+lean")
    plain = SOGMP(ModelConfig(model_type="sogmp++", skip=True, skip_last=True))
    plain.load_state_dict({k: t for k, t in leaned.state_dict().items() if not k.startswith("lean.")})
    with torch.no_grad():
        leaned.lean.net[-1].weight.zero_()
        leaned.lean.net[-1].bias.fill_(1.5)
    a, b = Predictor(leaned), Predictor(plain)
    obs = a.observe(r, L, p, v, horizon)
    eps = a.draw_noise(2, horizon, 3, torch.Generator().manual_seed(2))
    got = a.rollout(obs, horizon, 3, eps, return_steps=True)                      # [B, n, S, X, Y]
    base = b.rollout(obs, horizon, 3, eps, return_steps=True)
    assert base.std(2).max() > 0.05 and (got - base).abs().max() > 0.1
    want = torch.sigmoid(torch.logit(base.double(), eps=1e-12) + 1.5).float()
    torch.testing.assert_close(got, want, rtol=0, atol=2e-5)
    torch.testing.assert_close(a.rollout_authors(obs, horizon, 3, eps), got[:, -1], rtol=0, atol=1e-5)
    with torch.no_grad():                                 # one step: forward() returns the published map too
        grids, m = obs.grids, obs.local_map
        z = torch.zeros(2, 2, 16, 16)
        torch.testing.assert_close(leaned(grids, m, eps=z)[0],
                                   torch.sigmoid(plain(grids, m, eps=z, return_logits=True)[0] + 1.5))
    with pytest.raises(ValueError, match="lean must be 0"):
        ModelConfig(model_type="sogmp++", lean=-1)
    with pytest.raises(ValueError, match="no lean head"):
        plain.lean_logits(torch.zeros(1, 32, 64, 64), torch.zeros(1, 64, 64), torch.zeros(1, 64, 64))


@pytest.mark.parametrize("horizon", [3, 12])
def test_publisher_publishes_its_vae_on_the_windows_the_first_vae_feeds(horizon):
    """A model with a publisher = two models by hand: the first (the ConvLSTM and the first VAE) rolls out and feeds
    back; at step k the second (the same ConvLSTM, the publisher's VAE) makes one step on the window the first built,
    with the same noise. Past the window too (horizon 12 > tau)."""
    r, p, v = synthetic_window(2, seed=6)
    feeder = sharp_model("sogmp+++skip+last", seed=0).eval()
    other = sharp_model("sogmp+++skip+last", seed=1).eval()
    both = SOGMP(ModelConfig(model_type="sogmp++", skip=True, skip_last=True, publisher=True)).eval()
    state = dict(feeder.state_dict())
    state.update({"pub." + k: t for k, t in other.state_dict().items() if k.startswith(("encoder.", "decoder.", "skip."))})
    both.load_state_dict(state)
    publisher = copy.deepcopy(other)                          # the feeder's ConvLSTM with the other's VAE
    publisher.cell.load_state_dict(feeder.cell.state_dict())
    a, f = Predictor(both), Predictor(feeder)
    obs = a.observe(r, L, p, v, horizon)
    eps = a.draw_noise(2, horizon, 3, torch.Generator().manual_seed(7))
    got = a.rollout(obs, horizon, 3, eps, return_steps=True)                      # [B, n, S, X, Y]
    fed = f.rollout(obs, horizon, 3, eps, return_steps=True)
    assert (got - fed).abs().max() > 0.05
    grids, m_s = obs.grids.repeat_interleave(3, 0), obs.local_map.repeat_interleave(3, 0)
    fed = fed.permute(0, 2, 1, 3, 4).reshape(6, horizon, 64, 64)
    with torch.no_grad():
        for k in range(horizon):
            window = torch.cat([grids, fed[:, :k]], 1)[:, -10:]
            want = publisher(window, m_s, eps=eps[k].reshape(6, 2, 16, 16))[0].view(2, 3, 64, 64)
            torch.testing.assert_close(got[:, k], want, rtol=0, atol=1e-4)
    torch.testing.assert_close(a.rollout_authors(obs, horizon, 3, eps), got[:, -1], rtol=0, atol=1e-5)


def test_feed_unlean_feeds_back_the_map_with_the_lean_taken_off_m():
    """feed_unlean = s: step 1 publishes what the model without it does; step 2 publishes the model's one step on the
    window whose newest frame is sigmoid(logit(p_1) - s m), computed here by hand from step 1's samples."""
    from dataclasses import replace
    r, p, v = synthetic_window(2, seed=4)
    plain = sharp_model("sogmp+++skip+last").eval()
    shifted = copy.deepcopy(plain)
    shifted.cfg = replace(plain.cfg, feed_unlean=2.0)
    a, b = Predictor(shifted), Predictor(plain)
    assert shifted.feeds_apart and not plain.feeds_apart
    obs = a.observe(r, L, p, v, 2)
    eps = a.draw_noise(2, 2, 3, torch.Generator().manual_seed(5))
    got, base = a.rollout(obs, 2, 3, eps, return_steps=True), b.rollout(obs, 2, 3, eps, return_steps=True)
    torch.testing.assert_close(got[:, 0], base[:, 0])
    assert (got[:, 1] - base[:, 1]).abs().max() > 1e-3
    m_s = obs.local_map.repeat_interleave(3, 0)
    fed = torch.sigmoid(torch.logit(base[:, 0].reshape(6, 64, 64).double(), eps=1e-12) - 2.0 * m_s).float()
    window = torch.cat([obs.grids.repeat_interleave(3, 0)[:, 1:], fed.unsqueeze(1)], 1)
    with torch.no_grad():
        want = plain(window, m_s, eps=eps[1].reshape(6, 2, 16, 16))[0].view(2, 3, 64, 64)
    torch.testing.assert_close(got[:, 1], want, rtol=0, atol=1e-4)
    torch.testing.assert_close(a.rollout_authors(obs, 2, 3, eps), got[:, 1], rtol=0, atol=1e-5)
    for bad, match in ((dict(feed_unlean=-1.0), "feed_unlean must be"), (dict(feed_unlean=float("inf")), "feed_unlean must be"),
                       (dict(model_type="sogmp", feed_unlean=1.0), "only sogmp\\+\\+ has")):
        with pytest.raises(ValueError, match=match):
            ModelConfig(**{"model_type": "sogmp++", **bad})


def test_rollout_uses_every_observed_frame_and_the_noise():
    r, p, v = synthetic_window(1)
    pred = Predictor(sharp_model("sogmp"))
    obs = pred.observe(r, L, p, v, 3)
    eps = pred.draw_noise(1, 3, 2, torch.Generator().manual_seed(0))
    base = pred.rollout(obs, 3, 2, eps)
    assert (pred.rollout(obs, 3, 2, eps + 0.5) - base).abs().max() > 1e-3
    obs.grids[:, 2] = 1 - obs.grids[:, 2]   # a frame only inside the step-1..3 prefixes
    assert (pred.rollout(obs, 3, 2, eps) - base).abs().max() > 1e-3


def test_seeded_prediction_is_reproducible_and_stamp_dependent():
    r, p, v = synthetic_window(1)
    pred = Predictor(sharp_model("sogmp++"))
    a = pred.predict(r, L, p, v, 6, 8, generator=seeded_generator(7, 123))
    b = pred.predict(r, L, p, v, 6, 8, generator=seeded_generator(7, 123))
    c = pred.predict(r, L, p, v, 6, 8, generator=seeded_generator(7, 124))
    assert torch.equal(a.samples, b.samples)
    assert not torch.equal(a.samples, c.samples)
    torch.testing.assert_close(a.mean, a.samples.mean(1))
    assert a.std.shape == (1, 64, 64) and (a.std >= 0).all() and (a.std <= 0.5 + 1e-6).all()


def test_observation_frame_is_predicted_pose_and_local_map_only_for_pp():
    r, p, v = synthetic_window(1)
    obs = Predictor(sharp_model("sogmp++")).observe(r, L, p, v, 6)
    last = p[0, -1]
    expect = [float(last[0] + v[0, -1, 0] * math.cos(last[2]) * 0.6),
              float(last[1] + v[0, -1, 0] * math.sin(last[2]) * 0.6), float(last[2] + v[0, -1, 1] * 0.6)]
    assert obs.reference[0].tolist() == pytest.approx(expect, abs=1e-5)
    assert obs.local_map is not None and obs.local_map.shape == (1, 64, 64)
    assert Predictor(sharp_model("sogmp")).observe(r, L, p, v, 6).local_map is None
    nemc = Predictor(sharp_model("sogmp_nemc")).observe(r, L, p, v, 6)
    assert nemc.reference[0].tolist() == pytest.approx(last.tolist(), abs=1e-6)


def test_bf16_close_to_fp32():
    r, p, v = synthetic_window(1)
    model = sharp_model("sogmp++")
    g = lambda: seeded_generator(0, 0)  # noqa: E731
    a = Predictor(model, precision="fp32").predict(r, L, p, v, 6, 4, generator=g())
    b = Predictor(model, precision="bf16").predict(r, L, p, v, 6, 4, generator=g())
    assert b.mean.dtype == torch.float32
    assert (a.mean - b.mean).abs().mean() < 0.05


def test_bad_precision_and_shapes_rejected():
    model = sharp_model("sogmp")
    with pytest.raises(ValueError, match="precision"):
        Predictor(model, precision="int8")
    with pytest.raises(ValueError, match="bf16 on the CPU"):
        Predictor(model, precision="fp16", device="cpu")
    with pytest.raises(ValueError, match=r"ranges \[B,T,N\]"):
        Predictor(model).observe(torch.ones(10, 1080), L, torch.zeros(10, 3), torch.zeros(10, 2), 6)


def test_compiled_gates_match_eager_and_fall_back_cleanly(monkeypatch):
    r, p, v = synthetic_window(1, seed=3)
    model = sharp_model("sogmp++")
    eager = Predictor(model)
    ref = eager.predict(r, L, p, v, horizon=4, num_samples=3, generator=torch.Generator().manual_seed(2))
    import copy
    fused = Predictor(copy.deepcopy(model), compile=True)
    if not fused.compiled:
        pytest.skip(f"torch.compile unavailable here: {fused.compile_error}")
    got = fused.predict(r, L, p, v, horizon=4, num_samples=3, generator=torch.Generator().manual_seed(2))
    assert ref.std.max() > 0.05
    torch.testing.assert_close(got.samples, ref.samples, rtol=0, atol=1e-4)
    # a backend that cannot compile: the eager cell stays and the reason is kept
    def broken(*a, **k):
        raise RuntimeError("no C++ compiler")
    monkeypatch.setattr(torch, "compile", broken)
    fallback = Predictor(copy.deepcopy(model), compile=True)
    assert not fallback.compiled and "no C++ compiler" in fallback.compile_error
    again = fallback.predict(r, L, p, v, horizon=4, num_samples=3, generator=torch.Generator().manual_seed(2))
    torch.testing.assert_close(again.samples, ref.samples, rtol=0, atol=0)


def test_seen_free_cells_by_hand():
    """``observe(..., with_free=True)``: the cells the window's log-odds map calls free (seen free more often than
    hit), for the object term's off-map-free set. A still robot; every beam returns at 2.03 m in 6 frames and at
    3.03 m in 4. Cell (ix, iy) has its centre at (0.1 ix + 0.05, 0.1 iy - 3.15)."""
    from sogmp_ros.core.mapping import local_map, map_logodds
    from sogmp_ros.core.motion import compensate
    r = torch.full((1, 10, L.num_beams), 2.03)
    r[0, 6:] = 3.03
    p, v = torch.zeros(1, 10, 3), torch.zeros(1, 10, 2)
    pred = Predictor(sharp_model("sogmp++"))
    obs = pred.observe(r, L, p, v, 1, with_free=True)
    free, m = obs.seen_free[0], obs.local_map[0]
    assert free.dtype == torch.bool and free.shape == (64, 64)
    assert bool(free[5, 32])                        # free in all 10 frames
    assert bool(free[25, 32])                       # beyond the 2.03-m hits (no update), free in the 3.03-m frames
    assert not free[20, 32] and m[20, 32] == 1      # hit 6 times, free 4 times: l = 2 logit(0.7) > logit(0.8)
    assert not free[30, 32] and m[30, 32] == 1      # hit in the 4 far frames, never seen free
    assert not free[40, 32] and m[40, 32] == 0      # behind every hit: unknown, not free
    comp = compensate(r, L, p, v, horizon=1)
    assert torch.equal(obs.seen_free, map_logodds(comp, L) < 0)
    assert torch.equal(obs.local_map, local_map(comp, L))                  # m is unchanged by the shared log-odds
    assert pred.observe(r, L, p, v, 1).seen_free is None
    sogmp = Predictor(sharp_model("sogmp")).observe(r, L, p, v, 1, with_free=True)
    assert sogmp.local_map is None and torch.equal(sogmp.seen_free, obs.seen_free)
