"""PhyDNet baseline: Le Guen & Thome, "Disentangling Physical Dynamics from Unknown Factors for
Unsupervised Video Prediction", CVPR 2020. Written from the paper, for 64 x 64 binary grids.

PhyDNet splits a shared latent space into two recurrent branches (paper Fig. 2, section 3):

    E(u_t)                   shared encoder  [B,1,64,64] -> [B,F,16,16]
    PhyCell  on E_p(E(u_t))  the physical branch: latent dynamics constrained to a linear PDE
    ConvLSTM on E_r(E(u_t))  the residual branch: what the PDE does not explain
    u^_{t+1} = D(D_p(h^p_t) + D_r(h^r_t))   shared decoder of the sum of both branches

PhyCell (paper eqs. 4-6), h the F-channel latent, e_t = E_p(E(u_t)):

    h~    = h_{t-1} + Phi(h_{t-1})                     prediction: one Euler step of dh/dt = Phi(h)
    K_t   = sigmoid(W * cat[h~, e_t] + b)              gain, in (0, 1)
    h_t   = h~ + K_t o (e_t - h~)                      correction with the observation
    Phi(h)= sum_{i,j < q} c_{i,j} N(d^{i+j} h / dx^i dy^j)

The partial derivatives are q x q = 7 x 7 = 49 convolution filters w_{i,j} (i, j = 0..6, i along
the grid's first axis), the same 49 filters applied to every channel of h; a 1 x 1 convolution over
the F x 49 derivative maps gives the coefficients c_{i,j} (a linear combination of every channel's
derivatives per output channel). N is a GroupNorm over the derivative maps (q groups of q maps per
channel: the maps of one order i), as in the authors' code, which normalises its derivative features
before the 1 x 1 combination. It is needed: the exact high-order filters have taps up to 400, so
without it the Euler step multiplies h by ~200 per frame as soon as training moves c off zero
(measured after two Adam steps at lr 1e-3: |h| 3 -> 1e29 over 14 frames, NaN in the rollout). The gain
is a sigmoid, as in the authors' code (the paper writes tanh): h_t is then a convex combination of
h~ and e_t, while a tanh gain near -1 doubles h~ every frame (|h| 1e8 after 30 frames even with N).

A filter w_{i,j} is a derivative d^{i+j}/dx^i dy^j when its moment matrix
M(w)_{a,b} = sum_{u,v} w[u,v] u^a v^b / (a! b!) (u, v = -3..3 the offsets from the centre) is the
Kronecker delta Delta_{i,j}; the moment loss sum_{i,j} ||M(w_{i,j}) - Delta_{i,j}||_F^2 keeps them so,
as a training-time regulariser (``moment_weight``). The filters start at the exact solution
(the inverse of the moment map) and the 1 x 1 combination at zero, so the cell starts as h~ = h.

Layers (ours; the paper's widths are for other data), F = 128 latent channels at 16 x 16:

    E            conv3x3(1 -> 32) + GN + LReLU, conv3x3/2(32 -> 64) + GN + LReLU,
                 conv3x3/2(64 -> 128) + GN + LReLU                          [B,128,16,16]
    E_p, E_r     conv3x3(128 -> 128) + GN + LReLU each
    PhyCell      49 filters 7x7, GN(7 x 128 groups), conv1x1(128*49 -> 128), gain conv3x3(256 -> 128)
    ConvLSTM     3 cells (core/models/sogmp.ConvLSTMCell, without peepholes), hidden 256-256-256,
                 5 x 5 kernels, over E_r's output
    D_p, D_r     conv3x3(128 -> 128), conv3x3(256 -> 128), + GN + LReLU
    D            convT4x4/2(128 -> 64) + GN + LReLU, convT4x4/2(64 -> 32) + GN + LReLU,
                 conv3x3(32 -> 1): logits [B,1,64,64]
    total        38,157,154 parameters; the SOGMP paper's Table 1 quotes 37.17M without the layers
                 (2.7 % more here; the ConvLSTM branch holds 36.0M of them).

GroupNorm (8 groups) rather than BatchNorm: the same in training and at inference, for any batch.
Multi-step prediction (``baselines.py``): the predicted grid is fed back as the next input u (PhyDNet's
own rollout). Training: one step, teacher-forced, BCE against o_{t+1} plus ``moment_weight`` x the
moment loss (the paper trains with teacher forcing / scheduled sampling on whole sequences).

Shapes: B batch, T frames, grid 64 x 64 (indexed [i, j], see ``core/grid.py``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import torch.nn as nn
import torch.nn.functional as F

from .baselines import RecurrentBaseline
from .sogmp import ConvLSTMCell, config_from_dict

PHYDNET_TYPES = ("phydnet",)


@dataclass
class PhyDNetConfig:
    model_type: str = "phydnet"
    grid_size: int = 64
    history: int = 10              # tau, observed frames per window (as SOGMP)
    channels: int = 128            # F, latent channels at grid_size / 4
    moment_kernel: int = 7         # q: PhyCell's q x q derivative filters (q^2 of them)
    lstm_hidden: tuple = (256, 256, 256)
    lstm_kernel: int = 5
    moment_weight: float = 1.0     # weight of the moment loss in training
    use_map: bool = field(init=False)
    compensate: bool = field(init=False)

    def __post_init__(self):
        if self.model_type not in PHYDNET_TYPES:
            raise ValueError(f"unknown PhyDNet model_type {self.model_type!r}; expected one of {PHYDNET_TYPES}")
        self.lstm_hidden = tuple(int(h) for h in self.lstm_hidden)
        if not self.lstm_hidden or min(self.lstm_hidden) < 1:
            raise ValueError(f"lstm_hidden must be a non-empty list of positive widths, got {self.lstm_hidden}")
        if self.grid_size % 4:
            raise ValueError(f"grid_size must be divisible by 4 (two stride-2 stages), got {self.grid_size}")
        if self.moment_kernel % 2 == 0 or self.channels % 8:
            raise ValueError("moment_kernel must be odd and channels a multiple of 8 (GroupNorm)")
        self.use_map = False
        self.compensate = True

    @classmethod
    def from_dict(cls, d: dict) -> "PhyDNetConfig":
        return config_from_dict(cls, d)


def moment_map(q: int) -> torch.Tensor:
    """A [q*q, q*q]: row (a, b), column (u, v) -> (u - q//2)^a (v - q//2)^b / (a! b!), float64; so
    M(w) = A @ w.flatten() is the moment matrix of a q x q filter w, flattened."""
    off = torch.arange(q, dtype=torch.float64) - q // 2
    v = torch.stack([off ** a / math.factorial(a) for a in range(q)])         # [q, q]: 1-D moments
    return torch.kron(v, v)                                                   # (a,b) x (u,v)


def block(cin: int, cout: int, conv=nn.Conv2d, **kw):
    return nn.Sequential(conv(cin, cout, **kw), nn.GroupNorm(8, cout), nn.LeakyReLU(0.2))


class PhyCell(nn.Module):
    """The physically constrained cell (module docstring): h [B,F,16,16], e [B,F,16,16] -> h'."""

    def __init__(self, channels: int, q: int):
        super().__init__()
        self.q = q
        a = moment_map(q)
        self.register_buffer("moments", a.float(), persistent=False)          # [q^2, q^2], not a weight
        # filter k = (i, j) has moments Delta_{i,j}: column k of A^-1
        self.filters = nn.Parameter(torch.linalg.inv(a).T.reshape(q * q, 1, q, q).float())
        self.norm = nn.GroupNorm(channels * q, channels * q * q)              # N: q groups of q maps per channel
        self.combine = nn.Conv2d(channels * q * q, channels, 1)               # the c_{i,j}
        nn.init.zeros_(self.combine.weight)
        nn.init.zeros_(self.combine.bias)
        self.gain = nn.Conv2d(2 * channels, channels, 3, padding=1)

    def phi(self, h):
        """sum c_{i,j} N(d^{i+j} h): [B,F,H,W] -> [B,F,H,W]."""
        f = h.shape[1]
        d = F.conv2d(h, self.filters.repeat(f, 1, 1, 1).to(h.dtype), padding=self.q // 2, groups=f)  # [B,F*49,H,W]
        return self.combine(self.norm(d))

    def forward(self, e, h):
        h = h.float()
        h_pred = h + self.phi(h).float()                                      # prediction (fp32 state)
        k = torch.sigmoid(self.gain(torch.cat([h_pred, e.to(h_pred.dtype)], 1)).float())
        return h_pred + k * (e.float() - h_pred)                              # correction

    def moment_loss(self):
        """sum over the q^2 filters of ||M(w_k) - Delta_k||_F^2 (fp32 scalar)."""
        m = self.filters.float().reshape(self.q * self.q, -1) @ self.moments.T  # [k, (a,b)]
        return (m - torch.eye(self.q * self.q, device=m.device)).square().sum()


class PhyDNetBaseline(RecurrentBaseline):
    """PhyCell + ConvLSTM over a shared encoder / decoder (module docstring)."""

    def __init__(self, cfg: PhyDNetConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg if cfg is not None else PhyDNetConfig()
        ch, hid, k = cfg.channels, cfg.lstm_hidden, cfg.lstm_kernel
        self.encoder = nn.Sequential(
            block(1, 32, kernel_size=3, padding=1),                           # -> [B,32,64,64]
            block(32, 64, kernel_size=3, stride=2, padding=1),                # -> [B,64,32,32]
            block(64, ch, kernel_size=3, stride=2, padding=1),                # -> [B,128,16,16]
        )
        self.enc_p = block(ch, ch, kernel_size=3, padding=1)                  # E_p
        self.enc_r = block(ch, ch, kernel_size=3, padding=1)                  # E_r
        self.phycell = PhyCell(ch, cfg.moment_kernel)
        self.lstm = nn.ModuleList([ConvLSTMCell(ch if l == 0 else hid[l - 1], hid[l], k) for l in range(len(hid))])
        self.dec_p = block(ch, ch, kernel_size=3, padding=1)                  # D_p
        self.dec_r = block(hid[-1], ch, kernel_size=3, padding=1)             # D_r
        self.decoder = nn.Sequential(
            block(ch, 64, nn.ConvTranspose2d, kernel_size=4, stride=2, padding=1),   # -> [B,64,32,32]
            block(64, 32, nn.ConvTranspose2d, kernel_size=4, stride=2, padding=1),   # -> [B,32,64,64]
            nn.Conv2d(32, 1, 3, padding=1),                                           # -> [B,1,64,64] logits
        )

    def init_state(self, batch: int, device=None, dtype=None):
        """(h^p [B,F,16,16] fp32, [(h, c) per ConvLSTM layer])."""
        w = self.phycell.gain.weight
        device = w.device if device is None else device
        dtype = w.dtype if dtype is None else dtype
        n = self.cfg.grid_size // 4
        hp = torch.zeros((batch, self.cfg.channels, n, n), device=device, dtype=torch.float32)
        return hp, [tuple(torch.zeros((batch, h, n, n), device=device, dtype=dtype) for _ in range(2))
                    for h in self.cfg.lstm_hidden]

    def observe(self, x, state):
        """u_t [B,64,64] -> E -> (PhyCell on E_p, ConvLSTM on E_r) -> new state."""
        hp, lstm_state = state
        z = self.encoder(x.reshape(x.shape[0], 1, *x.shape[-2:]))              # [B,128,16,16]
        hp = self.phycell(self.enc_p(z), hp)                                  # [B,128,16,16]
        x, new = self.enc_r(z), []
        for cell, s in zip(self.lstm, lstm_state):
            s = cell(x, s)
            new.append(s)
            x = s[0]
        return hp, new

    def next_logits(self, state):
        hp, lstm_state = state
        z = self.dec_p(hp.to(lstm_state[-1][0].dtype)) + self.dec_r(lstm_state[-1][0])  # [B,128,16,16]
        return self.decoder(z)[:, 0]                                          # [B,64,64]

    def moment_loss(self):
        return self.phycell.moment_loss()

    def regularizers(self) -> dict:
        return {"moment": (self.cfg.moment_weight, self.moment_loss())}
