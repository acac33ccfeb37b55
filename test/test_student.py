"""The distilled student (core/models/student.py, learn/distill.py): shapes, bounds, pipeline, file, training."""
import numpy as np
import pytest
import torch

from sogmp_ros.cli.bench import synthetic_window
from sogmp_ros.core.engines import EngineError
from sogmp_ros.core.models import (ModelLoadError, SOGMPStudent, StudentConfig, load_model, save_model,
                                   student_loss)
from sogmp_ros.core.pipeline import Predictor
from sogmp_ros.core.scan import HOKUYO_UTM30LX as L
from test_pipeline import sharp_model
from test_train import tiny_dataset  # noqa: F401 (fixture)


def student(seed=0):
    torch.manual_seed(seed)
    s = SOGMPStudent()
    with torch.no_grad():
        for p in s.parameters():
            p.mul_(3.0)
    return s.eval()


def test_rollout_shapes_and_std_bound():
    s = student()
    frames = (torch.rand(3, 10, 64, 64) > 0.9).float()
    m = (torch.rand(3, 64, 64) > 0.9).float()
    mu, sd = s.rollout_stats(frames, m, 4)
    assert mu.shape == sd.shape == (3, 4, 64, 64)
    assert (mu >= 0).all() and (mu <= 1).all() and (sd >= 0).all()
    assert (sd <= torch.sqrt(mu * (1 - mu)) + 1e-6).all() and sd.max() <= 0.5
    assert sd.max() > 0.01 and mu.std() > 0.01                 # not constant: depends on the inputs
    a, b = s.rollout_stats(frames, m, 4, return_logits=True)
    torch.testing.assert_close(torch.sigmoid(a), mu)
    # step 2 depends on step 1's mean being fed back: other inputs, other step-2 outputs
    mu2, _ = s.rollout_stats(frames.flip(-1), m.flip(-1), 4)
    assert not torch.allclose(mu2, mu)
    with pytest.raises(ValueError, match="local map"):
        s.rollout_stats(frames, None, 2)


def test_loss_by_hand():
    a = torch.zeros(1, 1, 2, 2)                 # mu = 0.5 everywhere
    b = torch.zeros(1, 1, 2, 2)                 # sigma = 0.5 * sqrt(0.25) = 0.25
    tm = torch.tensor([[[[1.0, 0.0], [0.5, 0.5]]]])
    ts = torch.full((1, 1, 2, 2), 0.05)
    total, bce, se = student_loss(a, b, tm, ts, std_weight=10.0)
    assert bce.item() == pytest.approx(4 * np.log(2), rel=1e-6)     # BCE at p = 0.5 is log 2 for any target
    assert se.item() == pytest.approx(4 * 0.2 ** 2, rel=1e-5)
    assert total.item() == pytest.approx(bce.item() + 10 * se.item(), rel=1e-6)


def test_predictor_runs_the_student_and_refuses_what_it_cannot(tmp_path):
    s = student()
    path = save_model(tmp_path / "st.pt", s, {"note": "test"})
    loaded, card = load_model(path, expected_type="sogmp_student")
    assert isinstance(loaded, SOGMPStudent) and card["architecture"]["model_type"] == "sogmp_student"
    with pytest.raises(ModelLoadError, match="model type is 'sogmp_student'"):
        load_model(path, expected_type="sogmp++")
    r, p, v = synthetic_window(2, seed=4)
    pred = Predictor(loaded)
    assert pred.deterministic and pred.use_map
    out = pred.predict(r, L, p, v, horizon=3, num_samples=8)
    assert out.samples.shape == (2, 1, 64, 64) and out.mean.shape == out.std.shape == (2, 64, 64)
    obs = pred.observe(r, L, p, v, 3)
    mu, sd = loaded.rollout_stats(obs.grids, obs.local_map, 3)
    torch.testing.assert_close(out.mean, mu[:, -1], atol=1e-5, rtol=0)
    torch.testing.assert_close(out.std, sd[:, -1], atol=1e-5, rtol=0)
    steps = pred.rollout_stats(obs, 3, 8, return_steps=True)
    torch.testing.assert_close(steps[0], mu, atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="student"):
        pred.predict(r, L, p, v, horizon=3, num_samples=8, naive="authors")
    with pytest.raises(EngineError, match="engine 'torch'"):
        Predictor(loaded, engine="onnxruntime")
    from sogmp_ros.core.engines import export_onnx
    with pytest.raises(EngineError, match="no exported graphs"):
        export_onnx(loaded, tmp_path / "onnx")
    assert StudentConfig.from_dict(dict(card["config"])) == loaded.cfg


def test_sampler_rollout_stats_are_the_sample_statistics():
    """For the sampler, Predictor.rollout_stats is mean / population std over rollout's samples."""
    pred = Predictor(sharp_model("sogmp++"))
    r, p, v = synthetic_window(1, seed=2)
    obs = pred.observe(r, L, p, v, 4)
    samples = pred.rollout(obs, 4, 5, generator=torch.Generator().manual_seed(3), return_steps=True)
    mean, std = pred.rollout_stats(obs, 4, 5, generator=torch.Generator().manual_seed(3), return_steps=True)
    torch.testing.assert_close(mean, samples.mean(2))
    torch.testing.assert_close(std, samples.std(2, unbiased=False))
    m1, s1 = pred.rollout_stats(obs, 4, 5, generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(m1, mean[:, -1])


def test_distillation_targets_cache_and_learning(tiny_dataset, tmp_path, monkeypatch):  # noqa: F811
    from sogmp_ros.learn import distill as D
    teacher = tmp_path / "teacher.pt"
    save_model(teacher, sharp_model("sogmp++").eval(), {})
    cfg = D.DistillConfig(teacher=str(teacher), data=[str(tiny_dataset)], out=str(tmp_path / "s.pt"), windows=6,
                          val_windows=3, teacher_samples=3, horizon=2, steps=30, batch_size=3, lr=3e-3,
                          lr_final=3e-3, precision="fp32", teacher_precision="fp32", val_every=30,
                          cache=str(tmp_path / "cache.npz"), chunk=4)
    d = D.Distiller(cfg, progress=False)
    d.targets()
    assert d.tr["grids"].shape == (6, 10, 64, 64) and d.tr["mean"].shape == (6, 2, 64, 64)
    assert d.tr["std"].max() > 0.01                                  # the teacher's samples differ
    # the targets are the teacher's rollout statistics for those windows through the shared pipeline
    idx = D.draw_windows(d.train_windows, 6, cfg.seed)
    (layout, b), = list(d.train_windows.groups(idx[:4]))
    obs = d.teacher.observe(b["scans"][:, :10], layout, b["poses"][:, :10], b["velocities"][:, :10], 2, with_map=True)
    mean, std = d.teacher.rollout_stats(obs, 2, 3, generator=torch.Generator().manual_seed(cfg.seed), return_steps=True)
    assert np.abs(d.tr["mean"][:4].astype(np.float32) - mean.numpy()).max() < 2e-3
    assert np.array_equal(d.tr["grids"][:4], obs.grids.to(torch.uint8).numpy())
    before = d.validate()["loss"]
    d.fit()
    assert d.history[-1]["loss"] < before
    path = d.export()
    card = load_model(path, expected_type="sogmp_student")[1]
    assert card["training"]["teacher_samples"] == 3 and card["training"]["steps"] == 30
    assert card["teacher"]["path"] == str(teacher)
    assert card["training"]["started_from"].startswith("teacher's ConvLSTM cell")
    # a second run with the same settings reads the cache instead of rolling the teacher out again
    monkeypatch.setattr(D, "teacher_targets", lambda *a, **k: pytest.fail("targets recomputed"))
    d2 = D.Distiller(cfg, progress=False)
    d2.targets()
    assert np.array_equal(d2.tr["mean"], d.tr["mean"])


def test_distiller_starts_from_the_teacher_cell_or_a_student(tiny_dataset, tmp_path):  # noqa: F811
    from sogmp_ros.learn import distill as D
    teacher = tmp_path / "teacher.pt"
    tm = sharp_model("sogmp++").eval()
    save_model(teacher, tm, {})
    base = dict(teacher=str(teacher), data=[str(tiny_dataset)], out=str(tmp_path / "s.pt"), windows=4,
                val_windows=2, teacher_samples=2, horizon=2, steps=1, batch_size=2, precision="fp32",
                teacher_precision="fp32")
    d = D.Distiller(D.DistillConfig(**base), progress=False)
    w_t = load_model(teacher)[0].cell.conv.weight
    assert torch.equal(d.model.cell.conv.weight, w_t)                 # the teacher's cell (fp16 round trip)
    fresh = D.Distiller(D.DistillConfig(**base, init_cell=False), progress=False)
    assert not torch.allclose(fresh.model.cell.conv.weight, w_t)
    student = tmp_path / "student.pt"
    save_model(student, fresh.model, {})
    warm = D.Distiller(D.DistillConfig(**base, init=str(student)), progress=False)
    assert warm.started_from == f"student {student}"
    assert torch.allclose(warm.model.head.net[0].weight, fresh.model.head.net[0].weight, atol=1e-3)
    with pytest.raises(ModelLoadError):                                 # a sampler is not a student
        D.Distiller(D.DistillConfig(**base, init=str(teacher)), progress=False)
