"""What the three learned baselines of the paper share (ConvLSTM, PhyDNet, DeepTracking): their types, the
parameter counts, the rollout that feeds each prediction back, and the training loss.

Each baseline (``convlstm.py``, ``phydnet.py``, ``deeptracking.py``) is a deterministic recurrent
predictor of the next grid. It reads the same ego-motion compensated window as SOGMP, binary grids
o_{t-tau:t} [B, T=10, 64, 64] (it takes no local map m: an ``m`` passed in is ignored), and it
defines three things:

    init_state(B)            the recurrent state before the first frame
    observe(x, state)        x [B,64,64] (a grid, or a fed-back probability map) -> next state
    next_logits(state)       -> occupancy logits of the next frame [B,64,64] (fp32)

:class:`RecurrentBaseline` turns them into the interface the ``Predictor`` (core/pipeline.py) drives
for deterministic models, as for the distilled student: ``deterministic_stats = True`` and
``rollout_stats(frames, m, horizon)`` -> (mean, std) [B, n, 64, 64]. The rollout observes the tau
frames, predicts p_1, observes p_1 (fed back like SOGMP's rollout), predicts p_2, ... The state
carries on through the fed-back maps, so step k of a rollout is exactly the one-step prediction
after the sequence [o_1 .. o_tau, p_1 .. p_{k-1}]. One deterministic prediction per step: std is 0.

Training (``learn/train.py``, ``sogmp train --model convlstm|phydnet|deeptracking``): the windows,
inputs and t+1 targets of SOGMP's training (``make_batch``), one step, teacher-forced (the model
reads the tau observed grids and predicts o_{t+1}); loss = BCE(p_{t+1}, o_{t+1}) summed over cells,
averaged over the batch (the BCE part of SOGMP's loss), plus for PhyDNet its moment regulariser
``moment_weight`` x moment loss (``phydnet.py``).
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

BASELINE_TYPES = ("convlstm", "phydnet", "deeptracking")

# Exact parameter counts of this package's baselines at the default configs (64 x 64 grids), checked by
# test/test_baselines.py, and what the SOGMP paper's Table 1 (appendix, "Inference Speed and Model
# Size") quotes for its baselines. The architectures are written from the original papers with
# widths chosen to come close to Table 1 (each module's docstring says how).
BASELINE_PARAMETER_COUNTS = {"convlstm": 12_502_416, "phydnet": 38_157_154, "deeptracking": 935_393}
PAPER_BASELINE_PARAMETERS = {"convlstm": 12.44e6, "phydnet": 37.17e6, "deeptracking": 0.95e6}
PAPER_BASELINE_PARAMETER_COUNTS = {k: f"{v / 1e6:.2f}M" for k, v in PAPER_BASELINE_PARAMETERS.items()}  # as printed


class RecurrentBaseline(nn.Module):
    """Rollout and one-step forward of a recurrent next-grid predictor (module docstring)."""

    deterministic_stats = True     # Predictor: rollout_stats comes from the model, no sampling

    # ---- defined by each baseline --------------------------------------------------------------
    def init_state(self, batch: int, device=None, dtype=None):
        raise NotImplementedError

    def observe(self, x, state):
        raise NotImplementedError

    def next_logits(self, state):
        raise NotImplementedError

    # ---- shared ---------------------------------------------------------------------------------
    def _check(self, frames):
        n = self.cfg.grid_size
        if frames.dim() != 4 or frames.shape[-2:] != (n, n):
            raise ValueError(f"frames must be [B,T,{n},{n}], got {list(frames.shape)}")

    def rollout_logits(self, frames, horizon: int):
        """frames [B,T,H,W] (oldest first) -> logits [B,n,H,W] of steps 1..n, each prediction fed back."""
        self._check(frames)
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        state = self.init_state(frames.shape[0], frames.device)
        for t in range(frames.shape[1]):                            # the observed window
            state = self.observe(frames[:, t], state)
        out = []
        for k in range(horizon):
            a = self.next_logits(state).float()                     # [B,H,W]
            out.append(a)
            if k + 1 < horizon:                                     # feed the predicted map back
                state = self.observe(torch.sigmoid(a), state)
        return torch.stack(out, 1)                                  # [B,n,H,W]

    def forward(self, frames, m=None, return_logits: bool = False):
        """frames [B,T,H,W] -> occupancy probability (or logits) of the next frame [B,H,W]; m is ignored."""
        a = self.rollout_logits(frames, 1)[:, 0]
        return a if return_logits else torch.sigmoid(a)

    def rollout_stats(self, frames, m, horizon: int, return_logits: bool = False):
        """frames [B,T,H,W] -> (mean, std) [B,n,H,W] for steps 1..n; std is 0 (one deterministic
        prediction). ``m`` is ignored. ``return_logits``: (logits, std) instead."""
        a = self.rollout_logits(frames, horizon)
        std = torch.zeros_like(a)
        return (a, std) if return_logits else (torch.sigmoid(a), std)

    def regularizers(self) -> dict:
        """Training-time terms besides the BCE, {name: (weight, unweighted value)}; none by default."""
        return {}


def baseline_loss(model: RecurrentBaseline, logits, target):
    """Training loss of a baseline: logits, target [B,H,W] -> (total, bce, {name: unweighted term}).
    BCE summed over cells, averaged over the batch, + each of ``model.regularizers()`` with its weight
    (PhyDNet's moment loss); fp32 outside autocast."""
    if logits.shape != target.shape:
        raise ValueError(f"prediction {list(logits.shape)} and target {list(target.shape)} differ in shape")
    with torch.autocast(device_type=logits.device.type, enabled=False):
        bce = F.binary_cross_entropy_with_logits(logits.float(), target.float(), reduction="sum") / logits.shape[0]
        total, terms = bce, {}
        for name, (weight, value) in model.regularizers().items():
            value = value.float()
            terms[name] = value
            total = total + weight * value
        return total, bce, terms
