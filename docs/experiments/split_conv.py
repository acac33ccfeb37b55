"""Session-7 check (docs/performance.md): the ConvLSTM conv over cat[x, h] (33 input channels) split into
conv(h) + conv(x) in the exported fused rollout graph, OpenVINO f32 / bf16, same run.
Run: python docs/experiments/split_conv.py  (prints max |diff| split vs cat and the median ms of each)."""
import time, torch, statistics, copy, types, openvino as ov
import torch.nn.functional as F
from sogmp_ros.core.models import SOGMP, ModelConfig
from sogmp_ros.core.models.sogmp import lstm_pointwise
from sogmp_ros.core.engines import _export_rollout
torch.set_num_threads(2); torch.manual_seed(0)
model = SOGMP(ModelConfig(model_type="sogmp++", skip=True)).eval()
split = copy.deepcopy(model)
cell = split.cell
W, b = cell.conv.weight.detach(), cell.conv.bias.detach()
cell.wx, cell.wh = W[:, :1].clone(), W[:, 1:].clone()
def fwd(self, x, state):
    h, c = state
    gates = F.conv2d(h, self.wh, b, padding=1) + F.conv2d(x.to(h.dtype), self.wx, None, padding=1)
    return lstm_pointwise(gates, c, self.hidden)
cell.forward = types.MethodType(fwd, cell)
g = torch.Generator().manual_seed(0)
feed = {"grids": (torch.rand(1, 10, 64, 64, generator=g) < 0.03).float().numpy(), "m": (torch.rand(1, 64, 64, generator=g) < 0.05).float().numpy(), "eps": torch.randn(6, 1, 8, 2, 16, 16, generator=g).numpy()}
core = ov.Core(); cms = {}; outs = {}
for name, mm in (("cat", model), ("split", split)):
    data = _export_rollout(mm, 10, 6, 8)
    gr = core.read_model(data, b""); gr.reshape({k: list(v.shape) for k, v in feed.items()})
    for prec in ("f32", "bf16"):
        cms[name + prec] = core.compile_model(gr, "CPU", {"INFERENCE_PRECISION_HINT": prec, "PERFORMANCE_HINT": "LATENCY"})
        outs[name + prec] = cms[name + prec](feed)[0]
import numpy as np
print("split vs cat f32 maxdiff", np.abs(outs["splitf32"] - outs["catf32"]).max())
t = {k: [] for k in cms}
for _ in range(7):
    for k, cm in cms.items():
        t0 = time.perf_counter(); cm(feed); t[k].append(1000 * (time.perf_counter() - t0))
print({k: round(statistics.median(v), 1) for k, v in t.items()})
