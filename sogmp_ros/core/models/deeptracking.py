"""DeepTracking baseline: Ondruska & Posner, "Deep Tracking: Seeing Beyond Seeing Using Recurrent Neural
Networks", AAAI 2016. Written from the paper, for 64 x 64 binary grids.

DeepTracking filters a sequence of occupancy observations x_t with a recurrent convolutional network
whose hidden state h_t is the belief over the (partly unobserved) world; a decoder reads the belief
as per-cell occupancy probabilities (paper section 3, Fig. 3):

    encoder    e_t = sigmoid(W_e * x_t + b_e)                 (convolution, full resolution)
    belief     h_t = RNN(e_t, h_{t-1})                        (convolutional recurrence)
    decoder    P(y_t | x_{1:t}) = sigmoid(W_d * h_t + b_d)

The paper's belief update is a plain sigmoid convolution of cat[e_t, h_{t-1}]; here it is a stack of
3 gated (GRU-form) convolutional recurrences, which keep a belief over many steps without the vanishing
of a plain sigmoid recurrence (the authors' follow-up, Deep Tracking in the Wild, IJRR 2018, also
moved to gated units):

    z = sigmoid(W_z * [x, h]),  r = sigmoid(W_r * [x, h]),  h~ = tanh(W_h * [x, r o h]),
    h' = (1 - z) o h + z o h~

Differences from the paper: the paper's input has two channels (visible, occupied) and its network
predicts the occupancy of the *current* scene, trained by dropping inputs; the compensated windows here
have one binary channel (no visibility mask) and the decoder predicts the *next* grid, trained like the
other baselines (one step, teacher-forced, BCE against o_{t+1}; ``baselines.py``). Multi-step
prediction feeds the predicted grid back as the next observation (the paper feeds empty observations
beyond the horizon of the sensor; here every future step is predicted and fed back like SOGMP).

Layers (widths ours, chosen for the SOGMP paper's Table 1, 0.95M, which does not give the layers):

    encoder    conv5x5(1 -> 32) + sigmoid                                  [B,32,64,64]
    belief     3 gated cells, 80 channels, 3 x 3 kernels, at full resolution [B,80,64,64] each
    decoder    conv3x3(80 -> 1): logits [B,1,64,64]
    total      935,393 parameters (1.5 % under Table 1's 0.95M)

Shapes: B batch, T frames, grid 64 x 64 (indexed [i, j], see ``core/grid.py``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn as nn

from .baselines import RecurrentBaseline
from .sogmp import config_from_dict

DEEPTRACKING_TYPES = ("deeptracking",)


@dataclass
class DeepTrackingConfig:
    model_type: str = "deeptracking"
    grid_size: int = 64
    history: int = 10              # tau, observed frames per window (as SOGMP)
    enc_channels: int = 32
    enc_kernel: int = 5
    hidden: int = 80               # belief channels per layer
    layers: int = 3
    kernel_size: int = 3
    use_map: bool = field(init=False)
    compensate: bool = field(init=False)

    def __post_init__(self):
        if self.model_type not in DEEPTRACKING_TYPES:
            raise ValueError(f"unknown DeepTracking model_type {self.model_type!r}; expected one of {DEEPTRACKING_TYPES}")
        if self.layers < 1 or self.kernel_size % 2 == 0 or self.enc_kernel % 2 == 0:
            raise ValueError("layers must be >= 1 and kernel sizes odd")
        self.use_map = False
        self.compensate = True

    @classmethod
    def from_dict(cls, d: dict) -> "DeepTrackingConfig":
        return config_from_dict(cls, d)


class ConvGRUCell(nn.Module):
    """Gated convolutional recurrence (module docstring): x [B,C,H,W], h [B,hid,H,W] -> h' [B,hid,H,W]."""

    def __init__(self, in_channels: int, hidden: int, kernel_size: int):
        super().__init__()
        self.hidden = hidden
        self.gates = nn.Conv2d(in_channels + hidden, 2 * hidden, kernel_size, padding=kernel_size // 2)  # z, r
        self.cand = nn.Conv2d(in_channels + hidden, hidden, kernel_size, padding=kernel_size // 2)       # h~

    def forward(self, x, h):
        x = x.to(h.dtype)
        z, r = torch.sigmoid(self.gates(torch.cat([x, h], 1)).float()).chunk(2, 1)   # [B,hid,H,W] each
        cand = torch.tanh(self.cand(torch.cat([x, (r * h.float()).to(h.dtype)], 1)).float())
        return torch.lerp(h.float(), cand, z)                      # (1 - z) h + z h~, fp32 belief


class DeepTrackingBaseline(RecurrentBaseline):
    """Recurrent convolutional belief tracker predicting the next grid (module docstring)."""

    def __init__(self, cfg: DeepTrackingConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg if cfg is not None else DeepTrackingConfig()
        self.encoder = nn.Conv2d(1, cfg.enc_channels, cfg.enc_kernel, padding=cfg.enc_kernel // 2)
        self.belief = nn.ModuleList([ConvGRUCell(cfg.enc_channels if l == 0 else cfg.hidden, cfg.hidden, cfg.kernel_size)
                                     for l in range(cfg.layers)])
        self.decoder = nn.Conv2d(cfg.hidden, 1, 3, padding=1)

    def init_state(self, batch: int, device=None, dtype=None):
        """Zero belief per layer, each [B, hid, 64, 64] (fp32)."""
        device = self.decoder.weight.device if device is None else device
        n = self.cfg.grid_size
        return [torch.zeros((batch, self.cfg.hidden, n, n), device=device) for _ in range(self.cfg.layers)]

    def observe(self, x, state):
        e = torch.sigmoid(self.encoder(x.reshape(x.shape[0], 1, *x.shape[-2:]).to(self.decoder.weight.dtype)))
        new = []
        for cell, h in zip(self.belief, state):
            h = cell(e, h)
            new.append(h)
            e = h
        return new

    def next_logits(self, state):
        return self.decoder(state[-1])[:, 0]                       # [B,64,64]
