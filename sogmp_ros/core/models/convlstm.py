"""ConvLSTM encoder-forecaster baseline: Shi et al., "Convolutional LSTM Network: A Machine Learning
Approach for Precipitation Nowcasting", NeurIPS 2015. Written from the paper, for 64 x 64 binary grids.

The cell (paper eq. 3), all inputs and states 3-D tensors, * a convolution, o the Hadamard product:

    i_t = sigmoid(W_xi * x_t + W_hi * h_{t-1} + w_ci o c_{t-1} + b_i)
    f_t = sigmoid(W_xf * x_t + W_hf * h_{t-1} + w_cf o c_{t-1} + b_f)
    c_t = f_t o c_{t-1} + i_t o tanh(W_xc * x_t + W_hc * h_{t-1} + b_c)
    o_t = sigmoid(W_xo * x_t + W_ho * h_{t-1} + w_co o c_t + b_o)
    h_t = o_t o tanh(c_t)

The peephole weights w_c. are one number per channel (broadcast over the grid): with that reading this
module's counting gives 7,585,296 parameters, the "7.585M" the paper reports for its Moving-MNIST
network (3 layers 128-64-64, 5 x 5 kernels, 16 x 16 x 16 patches), a check on the structure.

The network (paper section 3, Fig. 3), as in the paper's Moving-MNIST setup each 64 x 64 grid is cut
into 4 x 4 patches, i.e. a 16-channel 16 x 16 tensor (space-to-depth):

    x_t  [B,1,64,64] -> pixel_unshuffle(4) -> [B,16,16,16]
    encoder      3 stacked cells, hidden 128-128-64, 5 x 5 kernels; layer l reads layer l-1's h
    forecaster   3 stacked cells of its own (same widths) whose states are copied from the encoder's
                 last states; its first layer has no input (as in the paper), layer l reads l-1's h
    prediction   cat of the forecaster's 3 hidden states [B,320,16,16] -> conv1x1 -> [B,16,16,16]
                 -> pixel_shuffle(4) -> logits [B,1,64,64] (sigmoid: per-cell occupancy)

Widths: the paper's Moving-MNIST network (128-64-64) has 7.59M parameters; the SOGMP paper's Table 1
quotes 12.44M for its ConvLSTM baseline without saying its layers, so the middle layer is widened to
128: 12,502,416 parameters, 0.5 % above Table 1.

Multi-step prediction (shared with the other baselines, ``baselines.py``): the forecaster predicts one
step; the prediction p_1 is fed back into the encoder (its states carry on), and the forecaster
predicts again from the new encoder states. So the forecaster always does what it was trained for (one
step from the encoder's states); the paper's forecaster instead runs n steps without input.
Training: one step, teacher-forced, BCE against o_{t+1} (``baselines.baseline_loss``).

Shapes: B batch, T frames, grid 64 x 64 (indexed [i, j], see ``core/grid.py``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn as nn
import torch.nn.functional as F

from .baselines import RecurrentBaseline
from .sogmp import config_from_dict

CONVLSTM_TYPES = ("convlstm",)


@dataclass
class ConvLSTMConfig:
    model_type: str = "convlstm"
    grid_size: int = 64
    history: int = 10              # tau, observed frames per window (as SOGMP)
    patch: int = 4                 # 64 x 64 x 1 -> 16 x 16 x 16 (space-to-depth)
    hidden: tuple = (128, 128, 64)  # hidden channels per layer, encoder and forecaster alike
    kernel_size: int = 5
    use_map: bool = field(init=False)
    compensate: bool = field(init=False)

    def __post_init__(self):
        if self.model_type not in CONVLSTM_TYPES:
            raise ValueError(f"unknown ConvLSTM model_type {self.model_type!r}; expected one of {CONVLSTM_TYPES}")
        self.hidden = tuple(int(h) for h in self.hidden)     # a JSON list -> tuple
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden must be a non-empty list of positive widths, got {self.hidden}")
        if self.grid_size % self.patch:
            raise ValueError(f"grid_size {self.grid_size} is not divisible by patch {self.patch}")
        self.use_map = False       # takes no local map
        self.compensate = True     # the same compensated windows as SOGMP

    @classmethod
    def from_dict(cls, d: dict) -> "ConvLSTMConfig":
        return config_from_dict(cls, d)


class PeepholeConvLSTMCell(nn.Module):
    """Shi et al.'s cell (module docstring): one conv over cat([x, h]) gives the 4 gate pre-activations
    (i, f, c~, o); per-channel peepholes from c. ``in_channels`` may be 0 (the forecaster's first layer)."""

    def __init__(self, in_channels: int, hidden: int, kernel_size: int):
        super().__init__()
        self.in_channels, self.hidden = in_channels, hidden
        self.conv = nn.Conv2d(in_channels + hidden, 4 * hidden, kernel_size, padding=kernel_size // 2)
        self.peep = nn.Parameter(torch.zeros(3, hidden, 1, 1))      # w_ci, w_cf, w_co

    def forward(self, x, state):
        h, c = state                                                # [B,hid,H,W] each; c in fp32
        inp = h if x is None else torch.cat([x.to(h.dtype), h], 1)  # [B,C_in+hid,H,W]
        gates = self.conv(inp)                                      # [B,4*hid,H,W] (bf16 under autocast)
        low = gates.dtype
        gi, gf, gc, go = gates.float().chunk(4, 1)                  # gate arithmetic and c in fp32
        c = c.float()
        i = torch.sigmoid(gi + self.peep[0] * c)
        f = torch.sigmoid(gf + self.peep[1] * c)
        c = f * c + i * torch.tanh(gc)
        o = torch.sigmoid(go + self.peep[2] * c)
        return (o * torch.tanh(c)).to(low), c


class ConvLSTMBaseline(RecurrentBaseline):
    """Encoder-forecaster ConvLSTM next-grid predictor (module docstring)."""

    def __init__(self, cfg: ConvLSTMConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg if cfg is not None else ConvLSTMConfig()
        p2, hid, k = cfg.patch ** 2, cfg.hidden, cfg.kernel_size
        self.encoder = nn.ModuleList(
            [PeepholeConvLSTMCell(p2 if l == 0 else hid[l - 1], hid[l], k) for l in range(len(hid))])
        self.forecaster = nn.ModuleList(
            [PeepholeConvLSTMCell(0 if l == 0 else hid[l - 1], hid[l], k) for l in range(len(hid))])
        self.head = nn.Conv2d(sum(hid), p2, 1)                       # [B,320,16,16] -> [B,16,16,16]

    def init_state(self, batch: int, device=None, dtype=None):
        """Zero (h, c) per encoder layer, each [B, hid_l, 16, 16]."""
        w = self.head.weight
        device = w.device if device is None else device
        n = self.cfg.grid_size // self.cfg.patch
        return [tuple(torch.zeros((batch, h, n, n), device=device, dtype=w.dtype if dtype is None else dtype)
                      for _ in range(2)) for h in self.cfg.hidden]

    def observe(self, x, state):
        """x [B,64,64] -> patches [B,16,16,16] -> through the encoder layers -> new state."""
        x = F.pixel_unshuffle(x.reshape(x.shape[0], 1, *x.shape[-2:]), self.cfg.patch)   # [B,16,16,16]
        new = []
        for cell, s in zip(self.encoder, state):
            s = cell(x, s)
            new.append(s)
            x = s[0]                                                # layer l's h feeds layer l+1
        return new

    def next_logits(self, state):
        """One forecaster step from (copies of) the encoder states -> logits [B,64,64]."""
        x, hs = None, []
        for cell, s in zip(self.forecaster, state):
            h, _ = cell(x, s)
            hs.append(h)
            x = h
        patches = self.head(torch.cat(hs, 1))                       # [B,16,16,16]
        return F.pixel_shuffle(patches, self.cfg.patch)[:, 0]       # [B,64,64]
