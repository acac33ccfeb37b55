"""CUDA: the rollout on a GPU against the CPU, fp32 and fp16, and the GPU bench rows (issue 12).

Skipped where torch sees no GPU (the development machine has none: these have not run there; run
``python -m pytest test/test_cuda.py`` on a GPU machine). Tolerances: fp32 on the GPU max abs < 1e-3 on
probabilities (cuDNN runs other conv algorithms than oneDNN, and may use TF32: torch allows it for cuDNN
convolutions by default); fp16 autocast max abs < 0.1 and mean abs < 0.01 after a 5-step rollout of a
sharpened random model, no NaN / inf, like the bf16 engines in test_engines.py.
"""
import pytest
import torch

from sogmp_ros.cli.bench import bench_models, bench_prediction_cuda, synthetic_window
from sogmp_ros.core.pipeline import Predictor
from sogmp_ros.core.scan import HOKUYO_UTM30LX as L
from test_pipeline import sharp_model

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")


@pytest.mark.parametrize("model_type", ["sogmp", "sogmp++"])
@pytest.mark.parametrize("precision,max_abs,mean_abs", [("fp32", 1e-3, 1e-4), ("fp16", 0.1, 0.01)])
def test_gpu_rollout_matches_the_cpu_fp32_rollout(model_type, precision, max_abs, mean_abs):
    r, p, v = synthetic_window(2)
    cpu = Predictor(sharp_model(model_type, 0).eval(), precision="fp32", device="cpu", engine="torch")
    gpu = Predictor(sharp_model(model_type, 0).eval(), precision=precision, device="cuda", engine="torch")
    eps = cpu.draw_noise(2, 5, 4, torch.Generator().manual_seed(3))
    want = cpu.rollout(cpu.observe(r, L, p, v, horizon=5), 5, 4, eps=eps, return_steps=True)
    got = gpu.rollout(gpu.observe(r, L, p, v, horizon=5), 5, 4, eps=eps.cuda(),
                      return_steps=True).float().cpu()
    assert torch.isfinite(got).all() and got.shape == want.shape
    err = (got - want).abs()
    assert err.max() < max_abs and err.mean() < mean_abs, (err.max(), err.mean())


def test_gpu_bench_rows_exist():
    res = bench_prediction_cuda(1)
    for mtype in ("sogmp", "sogmp++"):
        for k in ("authors fp32", "authors fp16", "fast fp32", "fast fp16"):
            assert res[mtype][k]["ms"] > 0
    assert res["sogmp++"]["student fp16"]["ms"] > 0
    table = bench_models(1, types=["sogmp++"], engines=("torch",), cuda=True, warmup=1)
    assert all(table["sogmp++"]["variants"][f"cuda/{p}"]["ms"] > 0 for p in ("fp32", "fp16"))
