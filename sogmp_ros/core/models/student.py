"""SOGMP-S: a distilled SOGMP++ that predicts the sampler's mean AND std in one pass per step (ours).

The SOGMP++ sampler (``sogmp.py``) draws S latent samples and rolls each one out: for 8 samples at
horizon 6 that is 8 x 6 decoder passes plus the ConvLSTM over every sample's predictions. The
authors' follow-up (SCOPE, T-RO 2025) distils it into a deterministic ConvLSTM + 1x1 conv predicting
one map and takes the uncertainty from fixed lookup tables. This student predicts both statistics of
the teacher's S-sample rollout, per cell and per step, from the same inputs (the compensated window
o_{t-tau:t} and the local static map m):

    ConvLSTM cell     conv3x3(1 + 32 -> 4*32) over cat([x, h])                 (as the teacher's)
    head              cat[h, m] -> conv3x3(33 -> 32) + ReLU -> conv3x3(32 -> 32) + ReLU
                      -> conv1x1(32 -> 2): (a, b) per cell
    mean              mu    = sigmoid(a)
    std               sigma = sigmoid(b) * sqrt(mu (1 - mu))   (the largest std a [0, 1] variable of
                                                                mean mu can have; so 0 <= sigma <= 0.5)

Rollout: the cell runs over the tau observed frames; at step k the head gives (mu_k, sigma_k) and mu_k
is fed back as the next frame (one cell step + one head per step; the state carries on, no window
re-run). Training (``learn/distill.py``): teacher rollouts of many samples on the training windows,
loss = BCE(mu_k, teacher mean_k) + ``std_weight`` * squared error(sigma_k, teacher std_k), summed over
cells, averaged over steps 1..n and windows.

Shapes: B batch, T frames, grid 64 x 64 (indexed [i, j], see ``core/grid.py``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn as nn
import torch.nn.functional as F

from .sogmp import ConvLSTMCell, config_from_dict

STUDENT_TYPES = ("sogmp_student",)


@dataclass
class StudentConfig:
    model_type: str = "sogmp_student"
    grid_size: int = 64
    history: int = 10              # tau, observed frames per window
    hidden: int = 32               # ConvLSTM hidden channels (as the teacher)
    kernel_size: int = 3
    head_channels: int = 32
    std_weight: float = 10.0       # weight of the std term of the distillation loss
    use_map: bool = field(init=False)
    compensate: bool = field(init=False)

    def __post_init__(self):
        if self.model_type not in STUDENT_TYPES:
            raise ValueError(f"unknown student model_type {self.model_type!r}; expected one of {STUDENT_TYPES}")
        self.use_map = True        # distilled from SOGMP++: reads the local map m
        self.compensate = True

    @classmethod
    def from_dict(cls, d: dict) -> "StudentConfig":
        return config_from_dict(cls, d)


def stats_from_logits(a, b, eps: float = 0.0):
    """Head logits (a, b) -> (mean, std): mu = sigmoid(a), sigma = sigmoid(b) sqrt(mu (1 - mu))
    (``eps`` keeps the sqrt's gradient finite in training)."""
    mu = torch.sigmoid(a)
    return mu, torch.sigmoid(b) * torch.sqrt((mu * (1 - mu)).clamp_min(eps))


class StatsHead(nn.Module):
    """cat[h, m] [B,33,64,64] -> (mean logit a, std logit b) [B,2,64,64]."""

    def __init__(self, in_channels: int, channels: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, channels, 3, padding=1),              # -> [B,32,64,64]
            nn.ReLU(),
            nn.Conv2d(channels, channels, 3, padding=1),                 # -> [B,32,64,64]
            nn.ReLU(),
            nn.Conv2d(channels, 2, 1),                                   # -> [B,2,64,64]
        )

    def forward(self, x):
        return self.net(x)


class SOGMPStudent(nn.Module):
    """Deterministic predictor of the SOGMP++ sample mean and std (module docstring)."""

    deterministic_stats = True     # Predictor: rollout_stats comes from the model, no sampling

    def __init__(self, cfg: StudentConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg if cfg is not None else StudentConfig()
        self.cell = ConvLSTMCell(1, cfg.hidden, cfg.kernel_size)
        self.head = StatsHead(cfg.hidden + 1, cfg.head_channels)

    def init_state(self, batch: int, device=None, dtype=None):
        w = self.cell.conv.weight
        device = w.device if device is None else device
        dtype = w.dtype if dtype is None else dtype
        n = self.cfg.grid_size
        fmt = torch.channels_last if w.is_contiguous(memory_format=torch.channels_last) else torch.contiguous_format
        return tuple(torch.zeros((batch, self.cfg.hidden, n, n), device=device, dtype=dtype)
                     .contiguous(memory_format=fmt) for _ in range(2))

    def stats(self, h, m, return_logits: bool = False):
        """h [B,hidden,H,W], m [B,H,W] -> (mean, std) [B,H,W] each (or the raw (a, b) logits)."""
        if m is None or m.shape[0] != h.shape[0] or m.shape[-2:] != h.shape[-2:]:
            raise ValueError(f"the student needs the local map m [B,{h.shape[-2]},{h.shape[-1]}] with "
                             f"B={h.shape[0]}, got {None if m is None else list(m.shape)}")
        ab = self.head(torch.cat([h, m.reshape(h.shape[0], 1, *h.shape[-2:]).to(h.dtype)], 1)).float()
        a, b = ab[:, 0], ab[:, 1]                                  # [B,H,W] each, fp32
        return (a, b) if return_logits else stats_from_logits(a, b)

    def rollout_stats(self, frames, m, horizon: int, return_logits: bool = False):
        """frames [B,T,H,W] (oldest first), m [B,H,W] -> (mean, std) [B,n,H,W] for steps 1..n
        (``return_logits``: (a, b) logits [B,n,H,W] instead, for the loss)."""
        if frames.dim() != 4 or frames.shape[-2:] != (self.cfg.grid_size,) * 2:
            raise ValueError(f"frames must be [B,T,{self.cfg.grid_size},{self.cfg.grid_size}], got {list(frames.shape)}")
        state = self.init_state(frames.shape[0], frames.device)
        for t in range(frames.shape[1]):
            state = self.cell(frames[:, t:t + 1].to(state[0].dtype), state)
        out_a, out_b = [], []
        for k in range(horizon):
            a, b = self.stats(state[0], m, return_logits=True)
            out_a.append(a)
            out_b.append(b)
            if k + 1 < horizon:                                     # feed the predicted mean back
                state = self.cell(torch.sigmoid(a).unsqueeze(1).to(state[0].dtype), state)
        a, b = torch.stack(out_a, 1), torch.stack(out_b, 1)
        return (a, b) if return_logits else stats_from_logits(a, b)


def student_loss(a, b, teacher_mean, teacher_std, std_weight: float = 10.0):
    """Distillation loss: a, b logits [B,n,H,W]; teacher mean / std [B,n,H,W] -> (total, bce, std_se).
    BCE of the mean against the teacher's (soft) mean plus std_weight x squared error of the std,
    summed over cells, averaged over batch and steps; fp32 outside autocast."""
    with torch.autocast(device_type=a.device.type, enabled=False):
        a, b, tm, ts = a.float(), b.float(), teacher_mean.float(), teacher_std.float()
        norm = a.shape[0] * a.shape[1]
        bce = F.binary_cross_entropy_with_logits(a, tm, reduction="sum") / norm
        sigma = stats_from_logits(a, b, eps=1e-12)[1]
        se = (sigma - ts).square().sum() / norm
        return bce + std_weight * se, bce, se
