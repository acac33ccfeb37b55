"""SOGMP / SOGMP++ / SOGMP_NEMC: ConvLSTM + VAE occupancy grid map predictor.

Paper sections 2.4-2.6 (eqs. 5-7): a ConvLSTM h(.) runs over the tau = 10 (ego-motion compensated)
binary grids o_{t-tau:t}; its last hidden state is the "predicted dynamic feature" o^_{t+1}.
SOGMP++ concatenates the local static map m (section 2.5) to it. A VAE encoder q_phi(z | o^, m)
maps that to a 2 x 16 x 16 Gaussian latent, and a decoder p_theta(o_{t+1} | z) returns per-cell
occupancy probabilities (eq. 8). The training loss is the negative ELBO (eq. 9) with a beta-weighted
KL term, beta = 0.01 as in the authors' code.

The layer structure follows the authors' public code (TempleRAIL/SOGMP, branches ``sogmp`` and
``sogmp++``), learned from reading it, re-written here:

    ConvLSTM cell   conv3x3(1 + 32 -> 4*32) over cat([x, h])                         38,144 params
    Encoder         conv4x4/2(C_in -> 64)+BN+ReLU, conv4x4/2(64 -> 128)+BN,
                    2 x Residual(128, hidden 64), ReLU, 1x1 heads 128 -> 2 (mu, logvar)
                    (C_in = 32 for SOGMP, 33 for SOGMP++)                   329,540 / 330,564 params
    Decoder         convT1x1(2 -> 128), 2 x Residual(128, hidden 64), ReLU,
                    convT4x4/2(128 -> 64)+BN+ReLU, convT4x4/2(64 -> 64)+BN+ReLU,
                    conv3x3(64 -> 1), sigmoid                                       362,561 params
    total           730,245 (SOGMP, SOGMP_NEMC) / 731,269 (SOGMP++) -- same as the authors' code.

(The paper's table quotes 8.84M / 8.85M parameters; the public code, and this module, have ~0.73M.)

Deliberate differences from the authors' code (none change the parameter count):
- Residual block: ``x + F(relu(x))`` with an out-of-place ReLU. The authors' block starts with
  ``nn.ReLU(inplace=True)``, which overwrites ``x`` itself, so their skip actually adds relu(x) and
  autograd on current torch fails on the in-place edit of a saved tensor.
- The second latent head is read as log-variance (z = mu + eps * exp(0.5 * logvar)); the authors'
  head is log-sigma (= logvar / 2), i.e. the same family with a factor 2 in that head's output.
- KL: analytic KL(q || N(0, I)) instead of their one-sample Monte-Carlo estimate (its expectation).

Optional, ours (``ModelConfig.skip``, off by default, so the default is the authors' network): a
full-resolution skip head. The authors' decoder sees only the 2 x 16 x 16 latent z, 512 numbers for
4,096 cells, so a thin wall, a chair leg or a person 2 cells wide cannot come back sharp; on real
scans the mean map loses small objects and loses to the last scan (docs/results.md). The skip head
adds per-cell logits from the ConvLSTM state itself:

    logits = decoder(z) + skip(cat[h, m])     skip: conv3x3(C_in -> 16) + ReLU + conv3x3(16 -> 1)
                                              (C_in = 32, or 33 with SOGMP++'s map m), 4,913 params

Its last layer starts at zero, so a model warm-started from the authors' network predicts exactly
what that network did until training moves it. The samples still differ only through z. With
``skip_last`` the head also reads the newest frame x the ConvLSTM has consumed (the last observed
grid, or in a rollout the fed-back prediction): cat[h, m, x], C_in + 1 channels, so it can keep the last
scan's thin structure instead of recovering it from h (a warm start gives the new channel zero weights).
With ``skip_context`` = R > 0 the head gains a second branch over the same input, conv3x3(C_in -> R) + ReLU +
conv3x3 dilation 2 (R -> R) + ReLU + conv3x3 dilation 4 (R -> R) + ReLU + conv1x1(R -> 1), whose logits are added too:
a 15 x 15 cell view instead of 5 x 5, to keep two close objects apart (docs/results.md, session 41). Its last layer
starts at zero, so a warm start from a head without it predicts what that head did.
Optional, ours (``ModelConfig.lean`` = R > 0, off by default): a lean head, the skip head's first branch again
(conv3x3(C_in + 1 -> R) + ReLU + conv3x3(R -> 1), last layer at zero) over cat[h, m, x], whose logits are added to
the **published** map only:

    fed back   p_k       = sigmoid(logits)                       (the rollout's next input, as without the head)
    published  p_k^pub   = sigmoid(logits + lean(cat[h, m, x]))  (what forward() returns and the rollouts publish)

A model trained to call mapped structure occupied (``sogmp train --map-weight``) feeds that lean back into the
rollout, where it compounds step by step (docs/results.md, session 43); a lean head trained alone on a frozen model
(``--lean R --train-only lean.``) leans the published maps and leaves every fed-back frame as the frozen model had it.
The other way round, ``ModelConfig.feed_unlean`` = s > 0 (SOGMP++): the published map is the model's own, and the
fed-back frame is sigmoid(logits - s m), the lean taken off m's cells again. A model trained with the map term at weight
W has the minimiser p = r q / (r q + 1 - q), r = 1 + W, on m's cells (``learn/train.py``), i.e. logit(p) = logit(q) +
log r, so s = log(1 + W) feeds back its estimate of q itself (docs/results.md, session 44).
``ModelConfig.publisher`` adds a second VAE, ``pub`` (an encoder, decoder and skip head like the first, drawn with
the same noise eps), over the same ConvLSTM state: the first VAE's map is fed back, the second's is published.
Warm-started from a model without it, ``pub`` is a copy of that model's VAE (the same predictions); trained alone
(``--publisher --train-only pub.``, e.g. with the map term), it publishes a leaned map while the rollout goes on
from the frozen model's own frames. It costs one more encode and decode per step, not another ConvLSTM.
- The decoder can return logits so training uses BCE-with-logits (numerically safe, fp32 under
  autocast); the sigmoid is applied outside the Sequential.

Shapes: B batch, T frames, grid 64 x 64 (indexed [i, j], see ``core/grid.py``).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import torch
import torch.nn as nn
import torch.nn.functional as F

MODEL_TYPES = ("sogmp", "sogmp++", "sogmp_nemc")

# Parameter counts of the authors' public code (TempleRAIL/SOGMP), for the model card and tests.
AUTHORS_PARAMETER_COUNTS = {"sogmp": 730_245, "sogmp++": 731_269, "sogmp_nemc": 730_245}
PAPER_PARAMETERS = {"sogmp": 8.84e6, "sogmp++": 8.85e6}           # paper's table (disagrees with code)
PAPER_PARAMETER_COUNTS = {k: f"{v / 1e6:.2f}M" for k, v in PAPER_PARAMETERS.items()}  # as printed


@dataclass
class ModelConfig:
    """Hyper-parameters of one model; ``use_map`` and ``compensate`` follow from ``model_type``.

    - sogmp:      no map, ego-motion compensated inputs (paper's SOGMP).
    - sogmp++:    local map m concatenated to the ConvLSTM state (paper's SOGMP++).
    - sogmp_nemc: SOGMP without ego-motion compensation (ablation); same network as sogmp, the
                  data pipeline reads ``compensate`` to skip the compensation.
    """

    model_type: str = "sogmp"
    grid_size: int = 64            # H = W of the grids
    history: int = 10              # tau, observed frames per window
    hidden: int = 32               # ConvLSTM hidden channels (authors: num_hiddens // 4)
    kernel_size: int = 3           # ConvLSTM kernel
    enc_channels: int = 128        # num_hiddens: channels at 16 x 16 in encoder and decoder
    res_hidden: int = 64           # num_residual_hiddens
    res_layers: int = 2            # num_residual_layers
    latent_channels: int = 2       # embedding_dim: latent z is [latent_channels, 16, 16]
    beta: float = 0.01             # KL weight of the loss
    skip: bool = False             # full-resolution skip head (ours, see the module docstring)
    skip_channels: int = 16        # its hidden channels
    skip_last: bool = False        # the skip head also reads the newest input frame (ours, module docstring)
    skip_context: int = 0          # > 0: the skip head's dilated context branch, this many channels (ours, docstring)
    lean: int = 0                  # > 0: a lean head of this many channels on the published map only (ours, docstring)
    feed_unlean: float = 0.0       # > 0: logit shift taken off m's cells in the fed-back frames only (ours, docstring)
    publisher: bool = False        # a second VAE (encoder, decoder, skip head) for the published map (ours, docstring)
    use_map: bool = field(init=False)
    compensate: bool = field(init=False)

    def __post_init__(self):
        if self.model_type not in MODEL_TYPES:
            raise ValueError(f"unknown model_type {self.model_type!r}; expected one of {MODEL_TYPES}")
        if self.skip_last and not self.skip:
            raise ValueError("skip_last needs the skip head (skip=True)")
        if self.skip_context < 0 or (self.skip_context and not self.skip):
            raise ValueError(f"skip_context must be 0, or > 0 with the skip head (skip=True), got {self.skip_context}")
        if self.lean < 0:
            raise ValueError(f"lean must be 0 (no lean head) or > 0 channels, got {self.lean}")
        if not (self.feed_unlean >= 0 and self.feed_unlean < float("inf")):
            raise ValueError(f"feed_unlean must be a finite logit shift >= 0, got {self.feed_unlean}")
        if self.feed_unlean and self.model_type != "sogmp++":
            raise ValueError(f"feed_unlean shifts the cells of the local map m, which only sogmp++ has "
                             f"(model {self.model_type!r})")
        if self.grid_size % 4 != 0:
            raise ValueError(f"grid_size must be divisible by 4 (two stride-2 stages), got {self.grid_size}")
        self.use_map = self.model_type == "sogmp++"
        self.compensate = self.model_type != "sogmp_nemc"

    @property
    def latent_size(self) -> int:
        return self.grid_size // 4  # 16

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        return config_from_dict(cls, d)


def config_from_dict(cls, d: dict):
    """Inverse of ``dataclasses.asdict`` for a model config dataclass ``cls``: checks the keys and that
    the derived (``init=False``) flags agree with what ``model_type`` implies."""
    init_names = {f.name for f in fields(cls) if f.init}
    derived = {f.name for f in fields(cls) if not f.init}
    unknown = set(d) - init_names - derived
    if unknown:
        raise ValueError(f"unknown config keys {sorted(unknown)}")
    cfg = cls(**{k: v for k, v in d.items() if k in init_names})
    for k in derived & set(d):
        if d[k] != getattr(cfg, k):
            raise ValueError(f"config {k}={d[k]!r} disagrees with model_type {cfg.model_type!r}")
    return cfg


def lstm_pointwise(gates, c, hidden: int):
    """The ConvLSTM gate arithmetic: gates [B,4*hid,H,W] (order i, f, o, g), c [B,hid,H,W] -> (h', c').

    i, f, o = sigmoid(.), g = tanh(.);  c' = f * c + i * g;  h' = o * tanh(c')
    A free function so that ``ConvLSTMCell.compile_pointwise`` can hand it to ``torch.compile``,
    which fuses these ~8 element-wise passes into one loop (in eager mode they cost more than the
    convolution on CPU, measured: docs/performance.md).
    """
    low = gates.dtype                                            # bf16/fp16 under autocast
    gates = gates.float()                                        # the arithmetic and c in fp32
    ifo = torch.sigmoid(gates[:, :3 * hidden])                   # [B,3*hid,H,W] one op for i, f, o
    g = torch.tanh(gates[:, 3 * hidden:])                        # [B,hid,H,W]
    i, f, o = ifo[:, :hidden], ifo[:, hidden:2 * hidden], ifo[:, 2 * hidden:]
    c = torch.addcmul(f * c.float(), i, g)                       # f * c + i * g
    # h' leaves in the conv's precision: the next conv (and the encoder) would cast it to that
    # under autocast anyway, so values are the same and a cast pass is saved
    return (o * torch.tanh(c)).to(low), c


class ConvLSTMCell(nn.Module):
    """ConvLSTM cell (Shi et al. 2015), one conv over cat([x, h]) giving the 4 gates."""

    def __init__(self, in_channels: int, hidden: int, kernel_size: int = 3):
        super().__init__()
        self.hidden = hidden
        self.conv = nn.Conv2d(in_channels + hidden, 4 * hidden, kernel_size, padding=kernel_size // 2)
        self._pointwise = lstm_pointwise
        # export form (core/engines.py sets it while tracing): one conv per gate, the same weights
        # sliced, so no graph engine has to split the 4*hid gate tensor (OpenVINO splits it with a
        # reference kernel in bf16: 18 % of the fused rollout, measured, docs/performance.md)
        self.split_gates = False

    def compile_pointwise(self) -> None:
        """Fuse the gate arithmetic with ``torch.compile`` (inference speed-up; same math, fp32
        rounding may differ in the last bits). Compilation happens on the first call of each new
        shape (tens of seconds on a small CPU; cached on disk for later processes) and may raise
        there if the backend is unusable: ``Predictor.compile_gates`` warms up and falls back."""
        self._pointwise = torch.compile(lstm_pointwise, dynamic=True)

    def eager_pointwise(self) -> None:
        self._pointwise = lstm_pointwise

    def forward(self, x, state):
        h, c = state                                              # [B,hid,H,W] each
        # Under bf16/fp16 autocast the conv runs in low precision and h is kept in that precision;
        # the gate arithmetic and the cell memory c stay in fp32 (elementwise bf16 ops are slower
        # than fp32 on CPU, measured, and c accumulates over the sequence). Plain fp32 otherwise.
        inp = torch.cat([x.to(h.dtype), h], dim=1)                # [B,C+hid,H,W]
        if self.split_gates:
            w, b, hd = self.conv.weight, self.conv.bias, self.hidden
            i, f, o, g = (F.conv2d(inp, w[k * hd:(k + 1) * hd], b[k * hd:(k + 1) * hd], padding=self.conv.padding)
                          for k in range(4))                       # [B,hid,H,W] each
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
            return torch.sigmoid(o) * torch.tanh(c), c
        gates = self.conv(inp)                                    # [B,4*hid,H,W]
        fmt = torch.channels_last if gates.is_contiguous(memory_format=torch.channels_last) else torch.contiguous_format
        return self._pointwise(gates, c.contiguous(memory_format=fmt), self.hidden)   # one layout throughout


class Residual(nn.Module):
    """x + BN(conv1x1(ReLU(BN(conv3x3(ReLU(x)))))); out-of-place ReLUs (see module docstring)."""

    def __init__(self, channels: int, hidden: int):
        super().__init__()
        self.block = nn.Sequential(
            nn.ReLU(),
            nn.Conv2d(channels, hidden, 3, padding=1, bias=False),
            nn.BatchNorm2d(hidden),
            nn.ReLU(),
            nn.Conv2d(hidden, channels, 1, bias=False),
            nn.BatchNorm2d(channels),
        )

    def forward(self, x):
        return x + self.block(x)


class ResidualStack(nn.Module):
    def __init__(self, channels: int, hidden: int, layers: int):
        super().__init__()
        self.layers = nn.Sequential(*[Residual(channels, hidden) for _ in range(layers)])

    def forward(self, x):
        return F.relu(self.layers(x))


class Encoder(nn.Module):
    """q_phi(z | h, m): [B,C_in,64,64] -> mu, logvar [B,2,16,16]."""

    def __init__(self, in_channels: int, cfg: ModelConfig):
        super().__init__()
        ch = cfg.enc_channels
        self.conv = nn.Sequential(
            nn.Conv2d(in_channels, ch // 2, 4, stride=2, padding=1),   # -> [B,64,32,32]
            nn.BatchNorm2d(ch // 2),
            nn.ReLU(),
            nn.Conv2d(ch // 2, ch, 4, stride=2, padding=1),            # -> [B,128,16,16]
            nn.BatchNorm2d(ch),
        )
        self.res = ResidualStack(ch, cfg.res_hidden, cfg.res_layers)    # -> [B,128,16,16]
        self.mu = nn.Conv2d(ch, cfg.latent_channels, 1)                 # -> [B,2,16,16]
        self.logvar = nn.Conv2d(ch, cfg.latent_channels, 1)             # -> [B,2,16,16]

    def forward(self, x):
        e = self.res(self.conv(x))
        return self.mu(e), self.logvar(e)


class Decoder(nn.Module):
    """p_theta(o | z): z [B,2,16,16] -> logits [B,1,64,64] (sigmoid applied by the caller)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        ch = cfg.enc_channels
        self.proj = nn.ConvTranspose2d(cfg.latent_channels, ch, 1)       # -> [B,128,16,16]
        self.res = ResidualStack(ch, cfg.res_hidden, cfg.res_layers)     # -> [B,128,16,16]
        self.up = nn.Sequential(
            nn.ConvTranspose2d(ch, ch // 2, 4, stride=2, padding=1),     # -> [B,64,32,32]
            nn.BatchNorm2d(ch // 2),
            nn.ReLU(),
            nn.ConvTranspose2d(ch // 2, ch // 2, 4, stride=2, padding=1),  # -> [B,64,64,64]
            nn.BatchNorm2d(ch // 2),
            nn.ReLU(),
            nn.Conv2d(ch // 2, 1, 3, padding=1),                         # -> [B,1,64,64] logits
        )

    def forward(self, z):
        return self.up(self.res(self.proj(z)))


class SkipHead(nn.Module):
    """cat[h, m] [B,C_in,64,64] -> per-cell logits [B,1,64,64] added to the decoder's (ours).

    ``context`` > 0 adds a second branch with dilated convolutions (dilation 1, 2, 4: a 15 x 15 cell view, against
    the first branch's 5 x 5), so the head can tell two close objects and the free cells between them from one
    blob. Its last layer starts at zero, so adding it to a trained head changes no prediction."""

    def __init__(self, in_channels: int, channels: int, context: int = 0):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, channels, 3, padding=1),              # -> [B,16,64,64]
            nn.ReLU(),
            nn.Conv2d(channels, 1, 3, padding=1),                        # -> [B,1,64,64]
        )
        nn.init.zeros_(self.net[-1].weight)                              # starts as "no skip"
        nn.init.zeros_(self.net[-1].bias)
        self.context = None
        if context:
            self.context = nn.Sequential(
                nn.Conv2d(in_channels, context, 3, padding=1),           # -> [B,R,64,64], 3 x 3 view
                nn.ReLU(),
                nn.Conv2d(context, context, 3, padding=2, dilation=2),   # -> [B,R,64,64], 7 x 7
                nn.ReLU(),
                nn.Conv2d(context, context, 3, padding=4, dilation=4),   # -> [B,R,64,64], 15 x 15
                nn.ReLU(),
                nn.Conv2d(context, 1, 1),                                # -> [B,1,64,64]
            )
            nn.init.zeros_(self.context[-1].weight)                      # starts as "no context branch"
            nn.init.zeros_(self.context[-1].bias)

    def forward(self, x):
        if self.context is not None:
            return self.net(x) + self.context(x)
        return self.net(x)


class VAEPart(nn.Module):
    """The VAE of one map: q_phi(z | h, m), p_theta(o | z) and the skip head (``ModelConfig.publisher``'s second copy;
    the first lives in SOGMP itself, so that the authors' state-dict names stay)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        c_in = cfg.hidden + (1 if cfg.use_map else 0)
        self.encoder = Encoder(c_in, cfg)
        self.decoder = Decoder(cfg)
        self.skip = SkipHead(c_in + (1 if cfg.skip_last else 0), cfg.skip_channels, cfg.skip_context) if cfg.skip else None


class SOGMP(nn.Module):
    """The predictor. One forward = one step: frames o_{t-tau+1..t} -> p(o_{t+1})."""

    def __init__(self, cfg: ModelConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg if cfg is not None else ModelConfig()
        self.cell = ConvLSTMCell(1, cfg.hidden, cfg.kernel_size)
        self.encoder = Encoder(cfg.hidden + (1 if cfg.use_map else 0), cfg)
        self.decoder = Decoder(cfg)
        self.skip = (SkipHead(cfg.hidden + (1 if cfg.use_map else 0) + (1 if cfg.skip_last else 0), cfg.skip_channels,
                              cfg.skip_context) if cfg.skip else None)
        self.lean = SkipHead(cfg.hidden + (1 if cfg.use_map else 0) + 1, cfg.lean) if cfg.lean else None
        self.pub = VAEPart(cfg) if cfg.publisher else None

    # ---- recurrent part -------------------------------------------------------------------
    def init_state(self, batch: int, device=None, dtype=None):
        """Zero (h, c), each [B, hidden, H, W]; device / dtype default to the model's weights'."""
        w = self.cell.conv.weight
        device = w.device if device is None else device
        dtype = w.dtype if dtype is None else dtype
        n = self.cfg.grid_size
        shape = (batch, self.cfg.hidden, n, n)
        # same memory layout as the cell's conv (channels-last on CPU), so the gate arithmetic
        # never mixes layouts
        fmt = torch.channels_last if w.is_contiguous(memory_format=torch.channels_last) else torch.contiguous_format
        return (torch.zeros(shape, device=device, dtype=dtype).contiguous(memory_format=fmt),
                torch.zeros(shape, device=device, dtype=dtype).contiguous(memory_format=fmt))

    def convlstm_step(self, x, state):
        """x [B,1,H,W] (or [B,H,W]) -> new state (h, c)."""
        if x.dim() == 3:
            x = x.unsqueeze(1)
        return self.cell(x.to(state[0].dtype), state)

    def convlstm(self, frames, state=None):
        """Run the cell over frames [B,T,H,W] (oldest first) from ``state`` (zeros if None)."""
        if frames.dim() != 4 or frames.shape[-2:] != (self.cfg.grid_size,) * 2:
            raise ValueError(f"frames must be [B,T,{self.cfg.grid_size},{self.cfg.grid_size}], "
                             f"got {list(frames.shape)}")
        if state is None:
            state = self.init_state(frames.shape[0], frames.device)
        for t in range(frames.shape[1]):                          # temporal recursion (sequential)
            state = self.convlstm_step(frames[:, t:t + 1], state)
        return state

    # ---- VAE -----------------------------------------------------------------------------
    def encode(self, h, m=None, part=None):
        """h [B,hidden,H,W], m [B,H,W] / [B,1,H,W] (SOGMP++ only) -> (mu, logvar) [B,2,16,16]; ``part``: the VAE
        (default the model's own; ``self.pub`` for the publisher's)."""
        return (self if part is None else part).encoder(self._features(h, m))

    def _features(self, h, m=None):
        """What the encoder (and the skip head) read: h, or cat[h, m] for SOGMP++ [B,hidden+1,H,W]."""
        if self.cfg.use_map:
            if m is None:
                raise ValueError("model_type 'sogmp++' needs the local map m ([B,64,64]), got None")
            if m.dim() == 3:
                m = m.unsqueeze(1)
            if m.shape[0] != h.shape[0] or m.shape[1:] != (1,) + tuple(h.shape[-2:]):
                raise ValueError(f"local map m must be [B,{h.shape[-2]},{h.shape[-1]}] with B={h.shape[0]}, "
                                 f"got {list(m.shape)}")
            h = torch.cat([h, m.to(h.dtype)], dim=1)              # [B,hidden+1,H,W]
        elif m is not None:
            raise ValueError(f"model_type {self.cfg.model_type!r} takes no local map m; pass m=None")
        return h

    def decode(self, z, h=None, m=None, x=None, return_logits: bool = False, part=None):
        """z [B,2,16,16] -> occupancy probability (or logits) [B,H,W]. ``h`` (the ConvLSTM state z was
        encoded from) and ``m`` are read by the skip head only: required with ``cfg.skip``, else unused;
        ``x`` [B,H,W], the newest frame the state has seen, only with ``cfg.skip_last``. ``part`` as in encode."""
        part = self if part is None else part
        logits = part.decoder(z).squeeze(1)                       # [B,H,W]
        if part.skip is not None:
            if h is None:
                raise ValueError("this model has a skip head (cfg.skip): decode needs the ConvLSTM state h")
            f = self._features(h, m)                              # [B,hidden(+1),H,W]
            if self.cfg.skip_last:
                if x is None or x.shape[0] != h.shape[0] or x.shape[-2:] != h.shape[-2:]:
                    raise ValueError(f"this skip head reads the newest frame (cfg.skip_last): decode needs x "
                                     f"[{h.shape[0]},{h.shape[-2]},{h.shape[-1]}], got "
                                     f"{None if x is None else list(x.shape)}")
                f = torch.cat([f, x.reshape(h.shape[0], 1, *h.shape[-2:]).to(f.dtype)], dim=1)
            logits = logits + part.skip(f).squeeze(1)
        return logits if return_logits else torch.sigmoid(logits)

    def lean_logits(self, h, m=None, x=None):
        """The lean head's logits [B,H,W], added to the published map only: h [B,hidden,H,W], m (SOGMP++), x [B,H,W]
        the newest frame the state has seen (see the module docstring)."""
        if self.lean is None:
            raise ValueError("this model has no lean head (cfg.lean = 0)")
        f = torch.cat([self._features(h, m), x.reshape(h.shape[0], 1, *h.shape[-2:]).to(h.dtype)], dim=1)
        return self.lean(f).squeeze(1)

    @property
    def feeds_apart(self) -> bool:
        """Whether the fed-back map differs from the published one (a lean head, feed_unlean or a publisher)."""
        return self.lean is not None or self.pub is not None or self.cfg.feed_unlean > 0

    def published_logits(self, h, m, eps, x):
        """The published map's logits [B,H,W] and its VAE's (mu, logvar): the publisher's VAE if there is one, plus
        the lean head's logits if there is one; eps None: drawn (``reparameterize``)."""
        mu, logvar = self.encode(h, m, self.pub)
        logits = self.decode(self.reparameterize(mu, logvar, eps), h, m, x, return_logits=True, part=self.pub)
        if self.lean is not None:
            logits = logits + self.lean_logits(h, m, x)
        return logits, mu, logvar

    def step_pair(self, h, m, eps, x):
        """One rollout step from the ConvLSTM state h with noise eps [B,2,16,16] -> (fed back, published)
        probabilities [B,H,W] (the same map twice unless ``feeds_apart``); x: the newest frame h has seen. eps None:
        drawn once, for both VAEs of a publisher."""
        mu, logvar = self.encode(h, m)
        eps = torch.randn_like(mu) if eps is None else eps
        logits = self.decode(self.reparameterize(mu, logvar, eps), h, m, x, return_logits=True)
        fed = logits
        if self.cfg.feed_unlean:                                  # the lean taken off m's cells
            fed = logits - self.cfg.feed_unlean * m.reshape(logits.shape).to(logits.dtype)
        if self.pub is not None:                                  # the second VAE (with the lean head, if any)
            pub = self.published_logits(h, m, eps, x)[0]
        elif self.lean is not None:                               # the same draw, leaned
            pub = logits + self.lean_logits(h, m, x)
        else:
            pub = logits
        return torch.sigmoid(fed), torch.sigmoid(pub)

    @staticmethod
    def reparameterize(mu, logvar, eps=None):
        """z = mu + eps * exp(logvar / 2), eps ~ N(0, I) (drawn if None)."""
        if eps is None:
            eps = torch.randn_like(mu)
        return mu + eps.to(mu.dtype) * torch.exp(0.5 * logvar)

    def forward(self, frames, m=None, eps=None, return_logits: bool = False):
        """frames [B,T,H,W], m [B,H,W] (SOGMP++), eps [B,2,16,16] or None.

        Returns (prob [B,H,W] (logits if return_logits), mu [B,2,16,16], logvar [B,2,16,16]): the published map
        (and its VAE's latent), which is the fed-back one unless the model has a lean head or a publisher.
        """
        h, _ = self.convlstm(frames)
        logits, mu, logvar = self.published_logits(h, m, eps, frames[:, -1])
        return (logits if return_logits else torch.sigmoid(logits)), mu, logvar


def num_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def kl_divergence(mu, logvar):
    """Analytic KL(N(mu, exp(logvar)) || N(0, I)) summed over the latent, per batch item: [B]."""
    mu, logvar = mu.float(), logvar.float()
    return -0.5 * (1.0 + logvar - mu.square() - logvar.exp()).flatten(1).sum(1)


def loss_fn(prob, target, mu, logvar, beta: float = 0.01, *, from_logits: bool = False):
    """Negative ELBO (paper eq. 9): BCE summed over cells + beta * KL, both averaged over batch.

    prob: predicted occupancy probabilities [B,H,W] (or logits with ``from_logits=True``, which is
    the numerically safe choice for training); target [B,H,W] in {0, 1} (soft targets allowed).
    Everything is computed in fp32 with autocast disabled. Returns (total, bce, kl) scalars.
    """
    if prob.shape != target.shape:
        raise ValueError(f"prediction {list(prob.shape)} and target {list(target.shape)} differ in shape")
    with torch.autocast(device_type=prob.device.type, enabled=False):
        p, y = prob.float(), target.float()
        if from_logits:
            bce = F.binary_cross_entropy_with_logits(p, y, reduction="sum")
        else:
            eps = 1e-7  # keeps log finite at p = 0 or 1 (F.binary_cross_entropy also clamps at -100)
            bce = F.binary_cross_entropy(p.clamp(eps, 1.0 - eps), y, reduction="sum")
        bce = bce / prob.shape[0]
        kl = kl_divergence(mu, logvar).mean()
        return bce + beta * kl, bce, kl
