"""The prediction pipeline: one object shared by the live node, bag replay, training and evaluation.

    scans + odometry of the last ``history`` frames
      -> k(): compensate into the robot frame predicted at t + n       (motion.compensate)
      -> c(): binary grids o_{t-tau:t}                                  (conversion.points_to_grid)
      -> g(): local static map m (SOGMP++ only)                        (mapping.local_map)
      -> SOGMP / SOGMP++: n autoregressive steps for S samples at once  (Predictor.rollout)
      -> mean and std over the samples

Autoregression (paper section 2.2): at step k = 1..n the model sees the last ``history`` frames of
[o_1 .. o_tau, p_1 .. p_{k-1}] and draws p_k. Every sample's prediction is the decoder's Bernoulli
probability map, fed back as the newest frame; mean and std are taken over the S maps (a model with a lean head
publishes its leaned map and feeds back the unleaned one, core/models/sogmp.py).

Exact speed-ups over re-running the window per sample (``rollout_naive``, the authors' demo loop):
  1. the S samples run as one batch;
  2. the observed part o_k .. o_tau of each step's window is the same for every sample, so the
     ConvLSTM states of all n observed prefixes are computed once, together, in one pass of tau
     steps (a prefix that starts later is held at the zero state until its start);
  3. only the predicted frames p_1 .. p_{k-1} are run per sample.
The random draws are generated up front in the same order for both, so both give the same result.
"""
from __future__ import annotations

import contextlib
import hashlib
from dataclasses import dataclass

import torch

from .conversion import points_to_grid
from .engines import EngineError, auto_engine, make_engine
from .grid import DEFAULT_GRID, GridSpec
from .mapping import MapperConfig, binary_map, map_logodds
from .motion import compensate
from .scan import ScanLayout

LATENT_SHAPE = (2, 16, 16)


def seeded_generator(seed: int, stamp_ns: int = 0) -> torch.Generator:
    """A CPU generator whose state depends only on (seed, stamp): the node and replay draw the same
    samples for the same scan, whichever frames either of them dropped before."""
    digest = hashlib.sha256(f"{int(seed)}:{int(stamp_ns)}".encode()).digest()
    return torch.Generator(device="cpu").manual_seed(int.from_bytes(digest[:8], "little") & ((1 << 63) - 1))


@dataclass
class Observation:
    """Model inputs of a batch of windows, all in the frame the prediction is made in."""
    grids: torch.Tensor        # [B, T, X, Y] binary grids o_{t-tau:t}
    local_map: torch.Tensor | None  # [B, X, Y] binary static map m (SOGMP++), else None
    reference: torch.Tensor    # [B, 3] pose of that frame in the odometry frame
    seen_free: torch.Tensor | None = None  # [B, X, Y] bool: log-odds < 0, seen free more often than hit
                                           # (``observe(..., with_free=True)`` only; training's object term)


TRIVIAL_GRIDS = ("last-frame", "local-map", "last-or-map")


def trivial_grid(name: str, last: torch.Tensor, local_map: torch.Tensor | None) -> torch.Tensor:
    """A trivial predictor's grid [..., X, Y] for every horizon, from the newest observed grid and the
    local map m: ``last-frame``, ``local-map`` (m binarised, as SOGMP++ sees it) or ``last-or-map``
    (their cell-wise max)."""
    if name == "local-map":
        return local_map
    if name == "last-or-map":
        return torch.maximum(last, local_map)
    return last


@dataclass
class Prediction:
    samples: torch.Tensor      # [B, S, X, Y] per-sample probability maps at t + n (the student: its mean, S = 1)
    mean: torch.Tensor         # [B, X, Y]
    std: torch.Tensor          # [B, X, Y] (population std over the S samples)
    observation: Observation
    mean_steps: torch.Tensor | None = None   # [B, n, X, Y] every step's mean (``predict(return_steps=True)``)
    std_steps: torch.Tensor | None = None    # [B, n, X, Y]


def resolve_device(device: str = "auto") -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("device 'cuda' requested but torch sees no CUDA device")
    return torch.device(device)


def native_bf16(device) -> bool:
    """Whether ``device`` runs bf16 in hardware: CUDA with bf16 support, or a CPU with AMX or AVX-512 BF16.
    Elsewhere (AVX2-only x86, most ARM boards) torch emulates bf16 convolutions: a SOGMP++ training step
    took 5.3x as long as in fp32 on a 2-core AVX2 EPYC (docs/performance.md, session 15)."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    cpu = getattr(torch, "cpu", None)
    probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
    return any(bool(getattr(cpu, n, lambda: False)()) for n in probes)


def resolve_precision(precision: str, device) -> str:
    """``auto`` -> bf16 where the device runs it natively (:func:`native_bf16`), else fp32; other
    values are returned as given (checked by :func:`autocast_context`)."""
    if precision != "auto":
        return precision
    return "bf16" if native_bf16(device) else "fp32"


def autocast_context(device: torch.device, precision: str):
    """bf16 autocast on CPU (AMX), fp16/bf16 autocast on CUDA; fp32 runs plain."""
    if precision == "fp32":
        return contextlib.nullcontext()
    if precision not in ("bf16", "fp16"):
        raise ValueError(f"precision must be fp32, bf16 or fp16, got {precision!r}")
    if device.type == "cpu" and precision == "fp16":
        raise ValueError("fp16 is a CUDA precision; use bf16 on the CPU")
    dtype = torch.bfloat16 if precision == "bf16" else torch.float16
    return torch.autocast(device.type, dtype=dtype)


def vae_step(model, h, m_s, eps, newest):
    """One step of the VAE from the ConvLSTM state h with noise eps [B*S, 2, 16, 16] -> (fed back, published)
    probabilities [B*S, X, Y], fp32. The same map twice unless the model feeds back another map than it publishes
    (``feeds_apart``, core/models/sogmp.py: its ``step_pair``); ``model`` may be an engine (encode / decode)."""
    if getattr(model, "feeds_apart", False):
        fed, pub = model.step_pair(h, m_s, eps, newest)
        return fed.float(), pub.float()
    mu, logvar = model.encode(h, m_s)
    p = model.decode(mu + eps * torch.exp(0.5 * logvar), h, m_s, newest).float()
    return p, p


def exact_rollout(model, grids: torch.Tensor, local_map: torch.Tensor | None, eps: torch.Tensor, zero_state):
    """The exact fast rollout (speed-ups 1-3 of the module docstring) as a function of tensors only, so
    that the torch engine runs it and ``core/engines.py`` traces it into one graph.

    ``model``: anything with ``convlstm_step`` / ``encode`` / ``decode`` (the model or an engine);
    grids [B, tau, X, Y], local_map [B, X, Y] (SOGMP++) or None, eps [n, B, S, 2, 16, 16] (all draws);
    ``zero_state(ref)`` -> a zero (h, c) with ref.shape[0] rows. -> probabilities [n, B, S, X, Y], fp32,
    all in the frame of t + n."""
    n, S = eps.shape[0], eps.shape[2]
    tau, X, Y = grids.shape[1], grids.shape[2], grids.shape[3]
    m_s = None if local_map is None else local_map.repeat_interleave(S, 0)                 # [B*S, X, Y]
    # observed prefixes o_k .. o_tau for k = 1 .. min(n, tau), all in one pass of tau steps:
    # prefix k joins the batch (zero state) at frame k, so step j runs only the live ones
    K = min(n, tau)
    h = c = None                                                                            # [live*B,hid,X,Y]
    for j in range(tau):
        if j < K:
            h0, c0 = zero_state(grids[:, 0])
            h, c = (h0, c0) if h is None else (torch.cat([h, h0]), torch.cat([c, c0]))
        live = min(j + 1, K)
        h, c = model.convlstm_step(grids[:, j:j + 1].repeat(live, 1, 1, 1), (h, c))
    prefix = (h.reshape(K, -1, *h.shape[1:]), c.reshape(K, -1, *c.shape[1:]))                # row k*B+b
    preds, published = [], []                                             # fed back / published p_1 .. [B*S, X, Y]
    last_obs = grids[:, -1].repeat_interleave(S, 0)                                        # [B*S, X, Y]
    for k in range(n):
        if k < tau:
            state = (prefix[0][k].repeat_interleave(S, 0), prefix[1][k].repeat_interleave(S, 0))
            todo = preds
        else:                                                                               # window: predictions only
            state = zero_state(last_obs)
            todo = preds[k - tau:]
        for p in todo:
            state = model.convlstm_step(p.unsqueeze(1), state)
        newest = preds[-1] if preds else last_obs                                           # the window's last frame
        fed, pub = vae_step(model, state[0], m_s, eps[k].reshape(-1, *LATENT_SHAPE), newest)
        preds.append(fed)
        published.append(pub)
    return torch.stack(published, 0).reshape(n, -1, S, X, Y)


class Predictor:
    """SOGMP / SOGMP++ multi-sample prediction at horizon n from raw scans and odometry.

    ``engine``: what runs the network in the rollouts: "torch" (the model), "onnxruntime" or
    "openvino" (its exported graphs, see core/engines.py; EngineError if unavailable), or "auto"
    (``engines.auto_engine``: openvino on the CPU for the sampling models when installed, else torch)."""

    def __init__(self, model: torch.nn.Module, grid: GridSpec = DEFAULT_GRID, mapper: MapperConfig = MapperConfig(),
                 history: int = 10, dt: float = 0.1, device: str | torch.device = "cpu", precision: str = "fp32",
                 compile: bool = False, engine: str = "torch"):
        self.device = device if isinstance(device, torch.device) else resolve_device(device)
        self.model = model.to(self.device).eval()
        if self.device.type == "cpu":   # oneDNN convolutions run faster in NHWC (same values)
            self.model = self.model.to(memory_format=torch.channels_last)
        cfg = getattr(model, "cfg", None)
        self.use_map = bool(getattr(cfg, "use_map", False))
        # the distilled student (core/models/student.py) predicts mean and std itself: no sampling
        self.deterministic = bool(getattr(model, "deterministic_stats", False))
        if self.deterministic and engine not in ("torch", "auto"):
            raise EngineError(f"engine {engine!r} runs the sampling models' graphs; the student runs on engine 'torch'")
        self.compensate = bool(getattr(cfg, "compensate", True))
        self.grid, self.mapper, self.history, self.dt = grid, mapper, history, dt
        self.precision = precision
        autocast_context(self.device, precision)  # validate early
        # what the rollouts run: the model itself ("torch") or its exported graphs (core/engines.py)
        if engine == "auto":            # openvino's fused graph on the CPU when installed, else torch
            engine, _ = auto_engine(self.device.type, precision, getattr(cfg, "model_type", ""))
        self.engine_name = engine
        self.engine = make_engine(engine, self.model, precision, self.device)
        self.compiled = False
        self.compile_error: str | None = None
        if compile:
            self.compile_gates()

    def compile_gates(self) -> bool:
        """Fuse the ConvLSTM gate arithmetic with ``torch.compile`` and compile it now, on a dummy
        rollout that exercises the batch shapes a rollout uses (so the node pays the compile time at
        start-up, tens of seconds on a small CPU, cached on disk for later runs, not on its first
        scan). On any failure (no C++ compiler, unsupported backend) the eager cell stays,
        ``compile_error`` says why and False is returned. Applies to the torch engine only."""
        if self.engine is not self.model:
            self.compile_error = f"torch.compile applies to engine 'torch' only, not {self.engine_name!r}"
            return False
        cell = getattr(self.model, "cell", None)
        if cell is None or not hasattr(cell, "compile_pointwise"):
            self.compile_error = "model has no ConvLSTM cell to compile"
            return False
        try:
            cell.compile_pointwise()
            X, Y = self.grid.shape
            obs = Observation(grids=torch.zeros((1, self.history, X, Y), device=self.device),
                              local_map=torch.zeros((1, X, Y), device=self.device) if self.use_map else None,
                              reference=torch.zeros((1, 3), device=self.device))
            self.rollout_stats(obs, horizon=3, num_samples=2, generator=torch.Generator().manual_seed(0))
        except Exception as e:  # noqa: BLE001 - fall back to eager, say why
            cell.eager_pointwise()
            self.compile_error = " ".join(f"{type(e).__name__}: {e}".split())[:300]
            return False
        self.compiled = True
        return True

    def warm_up(self, horizon: int, num_samples: int, batch: int = 1) -> float:
        """One rollout of zero inputs with the shapes a job will use, so that a graph engine exports and
        compiles its fused rollout graph (seconds) now, at start-up, and not on the first scan. -> seconds."""
        import time
        t0 = time.perf_counter()
        X, Y = self.grid.shape
        obs = Observation(grids=torch.zeros((batch, self.history, X, Y), device=self.device),
                          local_map=torch.zeros((batch, X, Y), device=self.device) if self.use_map else None,
                          reference=torch.zeros((batch, 3), device=self.device))
        self.rollout_stats(obs, horizon, num_samples, generator=torch.Generator().manual_seed(0))
        return time.perf_counter() - t0

    # ---------------------------------------------------------------- inputs
    def observe(self, ranges: torch.Tensor, layout: ScanLayout, poses: torch.Tensor, velocities: torch.Tensor,
                horizon: int, with_map: bool | None = None, with_free: bool = False) -> Observation:
        """k() + c() + g(): ranges [B, T, N], poses [B, T, 3], velocities [B, T, 2] -> model inputs.
        ``with_map``: compute the local map m even for a model without one (the trivial predictors
        ``local-map`` / ``last-or-map`` of eval and replay); default: when the model uses it.
        ``with_free``: also the cells the window's log-odds map calls free (``Observation.seen_free``)."""
        if ranges.dim() != 3 or poses.shape[:2] != ranges.shape[:2] or velocities.shape[:2] != ranges.shape[:2]:
            raise ValueError(f"expected ranges [B,T,N], poses [B,T,3], velocities [B,T,2]; got "
                             f"{tuple(ranges.shape)}, {tuple(poses.shape)}, {tuple(velocities.shape)}")
        ranges, poses, velocities = (t.to(self.device, torch.float32) for t in (ranges, poses, velocities))
        comp = compensate(ranges, layout, poses, velocities, horizon=horizon, dt=self.dt, compensate=self.compensate)
        grids = points_to_grid(comp.x, comp.y, comp.valid, self.grid)
        need_map = self.use_map if with_map is None else with_map
        logodds = map_logodds(comp, layout, self.grid, self.mapper) if need_map or with_free else None
        m = binary_map(logodds, self.mapper, dtype=comp.x.dtype) if need_map else None     # = mapping.local_map
        return Observation(grids=grids, local_map=m, reference=comp.reference,
                           seen_free=(logodds < 0) if with_free else None)

    def targets(self, ranges: torch.Tensor, layout: ScanLayout, poses: torch.Tensor,
                reference: torch.Tensor) -> torch.Tensor:
        """Ground truth: future scans [B, F, N] with their own odometry poses [B, F, 3], put into the
        frame a prediction was made in (``Observation.reference``) -> binary grids [B, F, X, Y].
        Without compensation (SOGMP_NEMC) each future scan stays in its own robot frame."""
        ranges, poses = ranges.to(self.device, torch.float32), poses.to(self.device, torch.float32)
        comp = compensate(ranges, layout, poses, torch.zeros_like(poses[..., :2]), compensate=self.compensate,
                          reference=reference.to(self.device, torch.float32))
        return points_to_grid(comp.x, comp.y, comp.valid, self.grid)

    def draw_noise(self, batch: int, horizon: int, num_samples: int, generator: torch.Generator | None = None):
        """All random draws of a rollout: eps [n, B, S, 2, 16, 16], made on the CPU for reproducibility."""
        eps = torch.randn((horizon, batch, num_samples, *LATENT_SHAPE), generator=generator)
        return eps.to(self.device)

    # ---------------------------------------------------------------- rollouts
    @torch.no_grad()
    def rollout_stats(self, obs: Observation, horizon: int, num_samples: int, generator: torch.Generator | None = None,
                      return_steps: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, std) [B, X, Y] at step ``horizon`` (``return_steps``: [B, n, X, Y], every step): over
        ``num_samples`` samples of :meth:`rollout`, or straight from a distilled student (which
        ignores ``num_samples`` and ``generator``)."""
        if self.deterministic:
            with autocast_context(self.device, self.precision):
                mean, std = self.model.rollout_stats(obs.grids, obs.local_map, horizon)
            mean, std = mean.float(), std.float()
            return (mean, std) if return_steps else (mean[:, -1], std[:, -1])
        s = self.rollout(obs, horizon, num_samples, generator=generator, return_steps=True)   # [B, n, S, X, Y]
        if not return_steps:
            s = s[:, -1:]
        mean = s.mean(2)
        std = s.std(2, unbiased=False) if num_samples > 1 else torch.zeros_like(mean)
        return (mean, std) if return_steps else (mean[:, 0], std[:, 0])

    @torch.no_grad()
    def rollout(self, obs: Observation, horizon: int, num_samples: int, eps: torch.Tensor | None = None,
                generator: torch.Generator | None = None, return_steps: bool = False) -> torch.Tensor:
        """Fast exact rollout -> samples [B, S, X, Y] at step ``horizon``
        (``return_steps``: every step, [B, n, S, X, Y], all in the frame of t + horizon)."""
        model, B = self.engine, obs.grids.shape[0]
        eps = self.draw_noise(B, horizon, num_samples, generator) if eps is None else eps
        if getattr(model, "fused", False):              # an engine running the whole rollout as one graph
            p = model.fused_rollout(obs.grids, obs.local_map, eps)                             # [n, B, S, X, Y]
        else:
            zeros = lambda ref: model.init_state(ref.shape[0], self.device, torch.float32)    # noqa: E731
            with autocast_context(self.device, self.precision):
                p = exact_rollout(model, obs.grids, obs.local_map, eps, zeros)
        return p.transpose(0, 1) if return_steps else p[-1]

    @torch.no_grad()
    def rollout_naive(self, obs: Observation, horizon: int, num_samples: int, eps: torch.Tensor | None = None,
                      generator: torch.Generator | None = None) -> torch.Tensor:
        """The authors' demo algorithm one sample at a time: :meth:`rollout_authors` per sample."""
        eps = self.draw_noise(obs.grids.shape[0], horizon, num_samples, generator) if eps is None else eps
        return torch.cat([self.rollout_authors(obs, horizon, 1, eps[:, :, s:s + 1]) for s in range(num_samples)], 1)

    @torch.no_grad()
    def rollout_authors(self, obs: Observation, horizon: int, num_samples: int, eps: torch.Tensor | None = None,
                        generator: torch.Generator | None = None) -> torch.Tensor:
        """The authors' algorithm as their demo code runs it: the S samples as one batch, and at every
        step the ConvLSTM re-run over the whole window of the last ``tau`` frames. Same draws and
        result as :meth:`rollout` (the speed baseline of ``sogmp bench``)."""
        model = self.engine
        B, S, n = obs.grids.shape[0], num_samples, horizon
        tau = obs.grids.shape[1]
        eps = self.draw_noise(B, n, S, generator) if eps is None else eps
        window = obs.grids.repeat_interleave(S, 0)                                   # [B*S, tau, X, Y]
        m_s = None if obs.local_map is None else obs.local_map.repeat_interleave(S, 0)
        with autocast_context(self.device, self.precision):
            for k in range(n):
                h, _ = model.convlstm(window)
                fed, p = vae_step(model, h, m_s, eps[k].reshape(B * S, *LATENT_SHAPE), window[:, -1])
                window = torch.cat([window[:, 1:], fed.unsqueeze(1)], 1)
        return p.view(B, S, *p.shape[-2:])

    # ---------------------------------------------------------------- the job
    def predict(self, ranges: torch.Tensor, layout: ScanLayout, poses: torch.Tensor, velocities: torch.Tensor,
                horizon: int = 6, num_samples: int = 8, generator: torch.Generator | None = None,
                naive: bool | str = False, return_steps: bool = False) -> Prediction:
        """``naive``: False (the fast exact rollout), True / "per-sample" (:meth:`rollout_naive`) or
        "authors" (:meth:`rollout_authors`); all give the same samples for the same generator.
        ``return_steps`` (fast rollout only): also every step's mean and std (``Prediction.mean_steps``),
        from the same draws, at no extra model cost."""
        obs = self.observe(ranges, layout, poses, velocities, horizon)
        if return_steps and naive:
            raise ValueError("return_steps needs the fast rollout (naive=False)")
        if self.deterministic:
            if naive:
                raise ValueError("the authors' / per-sample rollouts are the sampler's; the student has one pass")
            ms, ss = self.rollout_stats(obs, horizon, num_samples, return_steps=True)
            mean, std = ms[:, -1], ss[:, -1]
            return Prediction(samples=mean[:, None], mean=mean, std=std, observation=obs,
                              mean_steps=ms if return_steps else None, std_steps=ss if return_steps else None)
        if return_steps:
            s = self.rollout(obs, horizon, num_samples, generator=generator, return_steps=True)   # [B, n, S, X, Y]
            ms = s.mean(2)
            ss = s.std(2, unbiased=False) if num_samples > 1 else torch.zeros_like(ms)
            return Prediction(samples=s[:, -1], mean=ms[:, -1], std=ss[:, -1], observation=obs,
                              mean_steps=ms, std_steps=ss)
        roll = (self.rollout_authors if naive == "authors" else self.rollout_naive if naive else self.rollout)
        samples = roll(obs, horizon, num_samples, generator=generator)
        mean = samples.mean(1)
        std = samples.std(1, unbiased=False) if num_samples > 1 else torch.zeros_like(mean)
        return Prediction(samples=samples, mean=mean, std=std, observation=obs)
