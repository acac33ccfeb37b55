"""Session-7 check (docs/performance.md): the fused rollout graph (SOGMP++, tau 10, 6 steps, 8 samples, untrained
weights) compiled by OpenVINO bf16 with its dynamic batch dimension vs reshaped to the static input shapes, as
``engines.OpenVinoEngine`` now does. Run: python docs/experiments/ov_static_shapes.py (median ms of each)."""
import statistics
import time

import openvino as ov
import torch

from sogmp_ros.core.engines import rollout_graph
from sogmp_ros.core.models import SOGMP, ModelConfig

torch.set_num_threads(2)
torch.manual_seed(0)
model = SOGMP(ModelConfig(model_type="sogmp++")).eval()
g = torch.Generator().manual_seed(0)
feed = {"grids": (torch.rand(1, 10, 64, 64, generator=g) < 0.03).float().numpy(),
        "m": (torch.rand(1, 64, 64, generator=g) < 0.05).float().numpy(),
        "eps": torch.randn(6, 1, 8, 2, 16, 16, generator=g).numpy()}
data = rollout_graph(model, 10, 6, 8)
core = ov.Core()
compiled = {}
for static in (False, True):
    graph = core.read_model(data, b"")
    if static:
        graph.reshape({k: list(v.shape) for k, v in feed.items()})
    compiled["static" if static else "dynamic"] = core.compile_model(
        graph, "CPU", {"INFERENCE_PRECISION_HINT": "bf16", "PERFORMANCE_HINT": "LATENCY"})
times = {k: [] for k in compiled}
for cm in compiled.values():
    cm(feed)
for _ in range(7):                      # alternating rounds
    for k, cm in compiled.items():
        t0 = time.perf_counter()
        cm(feed)
        times[k].append(1000 * (time.perf_counter() - t0))
print({k: round(statistics.median(v), 1) for k, v in times.items()})
