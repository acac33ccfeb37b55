"""Training SOGMP / SOGMP++ / SOGMP_NEMC (paper section 2.6, appendix B), and the paper's learned baselines
ConvLSTM / PhyDNet / DeepTracking (``model_type`` in BASELINE_TYPES, core/models/baselines.py).

A training sample is a 20-frame window (10 observed + 10 future). The inputs go through the same
``Predictor.observe`` as the live node (compensation into the frame predicted at t+1, grids, and
for SOGMP++ the local map computed on the fly by the batched mapper); the target is the scan at
t+1 with its own odometry pose, in that frame (``Predictor.targets``). Loss: BCE summed over cells,
mean over the batch, + beta KL (beta = 0.01). Optional, ours (``ssim_weight`` > 0, off by default): +
ssim_weight x (1 - SSIM(p, target)) averaged over the batch (the metric of core/metrics.py, eq. 16), a
sharpness term: BCE alone rewards a blurred but calibrated map, which SSIM scores below a sharp last scan.
Optional, ours (``gap_weight`` W > 0, off by default): the BCE of the target's gap cells (free cells between two
occupied ones, ``core.metrics.gap_cells``) counts 1 + W times, i.e. + W x their BCE summed over cells, mean over the
batch. A blurred map above 0.3 there joins two objects into one, and OSPA charges the cut-off for the one it lost
(docs/results.md, session 21); the weighting is that of U-Net's border weight map (Ronneberger et al. 2015).
``gap_near="off-map"`` (SOGMP++ only) keeps only the gap cells next to an occupied target cell that the local
static map m does not explain (``core.metrics.off_map_cells``: people, unseen structure), so that the term leaves
the gaps between two pieces of mapped wall alone (session 28).
Optional, ours (``object_weight`` W > 0, off by default): the BCE of the target's small isolated objects
(occupied cells with at most 3 occupied cells, themselves included, within 3 cells (Chebyshev), so each belongs to
an object of at most 3 cells, ``core.metrics.small_object_cells``: a walking person's leg) counts 1 + W times. The calibrated mean map spreads
such an object below OSPA's 0.3, and OSPA charges the cut-off for each one lost (docs/results.md, sessions 8
and 35). ``object_near="off-map"`` (SOGMP++ only) keeps only those that the local static map m does not explain;
``"off-map-free"`` only those of them on cells that the inputs' log-odds map calls free (l < 0: seen free more
often than hit, ``Observation.seen_free``): a person on floor the scans saw empty, not structure coming into view
(on the real mine the off-map set has about as many cells per map as on the lobby, this one 5-8x fewer; session 38).
Optional, ours (``ssim_spare_objects``, needs both terms): the SSIM term leaves out of each map's mean every
11 x 11 window that holds a cell the object term weighs (``spared_windows``), so that the sharpness term does not
push back the faint objects the object term raises; the rest of the map keeps it (session 42).
Optional, ours (``map_weight`` W > 0, SOGMP++ only, off by default): the BCE of the occupied target cells that the
local static map m (binarised, as the model reads it) holds counts 1 + W times (``on_map_cells``). Where a cell of m
is seen occupied again with probability q, the minimiser of that weighted BCE is p = r q / (r q + 1 - q), r = 1 + W: the
model leans towards calling mapped structure occupied, and only there. WMSE (eq. 15) weighs an occupied cell ~80x a
free one on the real mine, so a calibrated mean map loses WMSE to max(last frame, m) on the walls it is unsure will
be seen. Read post hoc, the lean on m's cells only is a little more efficient than on every cell; trained, the model
gets lower WMSE than either reading at the same SSIM, and pays in SSIM at h3 and in OSPA (docs/results.md, session 43).
With a lean head (``lean`` R > 0, ``core/models/sogmp.py``) every loss term applies to the published map, which is
the fed-back map plus the head's logits: trained alone on a frozen model (``train_only=("lean.",)``), the head takes
the lean and the rollout's fed-back frames stay the frozen model's (session 44). Rollout training (K > 1) is refused
for it: its steps would feed back the published map.

Optional, ours (``rollout_steps`` K > 1, off by default; the paper trains one step): every training window
becomes the K-step rollout that ``sogmp eval``, replay and the node run at horizon K. The observed frames,
the local map and the targets t+1 .. t+K are put into the frame of t+K (``make_batch(steps=K)``); step k
feeds the window with the model's own probabilities of steps < k, as ``Predictor.rollout_authors`` does,
with gradients through them; the loss is the mean over the K steps of the per-step negative ELBO. The
one-step model never sees its own blurred output as input, and fades in a rollout (docs/results.md,
session 9: from step 2-3 on it puts too little probability where the last scan saw something).
Validation stays one step, so its numbers compare with earlier stages.

The baselines train on the same windows, inputs and t+1 targets (``make_batch``), one step, teacher-forced:
loss = the same BCE (no KL: they are deterministic) + PhyDNet's moment regulariser
(``baselines.baseline_loss``); the optional SSIM term applies to them too. ``--skip`` / ``--skip-last``
are SOGMP heads and are refused for them; ``--init`` takes a model of the same type and config.

Exact resume: the checkpoint holds model, optimizer, step, the position in the epoch's permutation
(the permutation is a function of (seed, epoch)) and the torch RNG state that draws the VAE noise.
Distributed: under ``torchrun`` (env RANK / WORLD_SIZE) each rank takes its slice of every global
batch and gradients are averaged by DistributedDataParallel (gloo on CPU, nccl on CUDA).
"""
from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..core.metrics import gap_cells, off_map_cells, small_object_cells, ssim_map
from ..core.models import (BASELINE_TYPES, SOGMP, ModelConfig, baseline_loss, build_model, loss_fn,
                           num_parameters, save_model)
from ..core.pipeline import Predictor, autocast_context, resolve_precision
from ..core.scan import ScanLayout
from ..data.dataset import DatasetError, WindowIndex, load_dataset

OBSERVED = 10


GAP_NEAR = ("all", "off-map")                    # --gap-near: which gap cells the gap term weighs
OBJECT_NEAR = ("all", "off-map", "off-map-free")  # --object-near: which small objects the object term weighs


@dataclass
class TrainConfig:
    model_type: str = "sogmp"
    data: list = field(default_factory=list)     # dataset directories or collections (train split of each)
    weights: list | None = None                  # sampling weight of each ``data`` entry (None: by size)
    val: str | None = None                       # dataset directory whose val split validates
    out: str = "checkpoints/sogmp.ckpt"
    batch_size: int = 32                         # global batch (split across ranks)
    lr: float = 5e-4
    lr_final: float | None = None                # None: constant lr; else cosine decay lr -> lr_final
    decay_start: int = 0                         # step at which the cosine decay begins
    weight_decay: float = 1e-3
    beta: float = 0.01
    epochs: int | None = None                    # None: 1, or as many as max_steps needs
    max_steps: int = 0                           # 0: epochs decide
    precision: str = "auto"                      # auto (bf16 where native, else fp32) | fp32 | bf16 | fp16 (CUDA)
    device: str = "auto"
    seed: int = 0
    val_every: int = 500                         # steps; validation also runs at each epoch end
    val_windows: int = 512                       # fixed subset of the val split
    ckpt_every: int = 200                        # steps
    train_split: str = "train"                   # train | all
    stride: int = 1                              # window stride within an episode
    grad_clip: float = 100.0
    log_dir: str | None = None                   # TensorBoard + CSV logs (default: next to out)
    init: str | None = None                      # warm start: weights of a shipped model (fresh optimizer)
    skip: bool = False                           # add the full-resolution skip head (ModelConfig.skip)
    skip_last: bool = False                      # ... reading the newest frame too (ModelConfig.skip_last)
    skip_context: int = 0                        # ... with a dilated context branch of R channels (ModelConfig)
    lean: int = 0                                # add a lean head of R channels on the published map (ModelConfig)
    publisher: bool = False                      # add a second VAE for the published map (ModelConfig.publisher)
    train_only: tuple[str, ...] = ()             # train just the parameters whose names start so; the rest frozen
    ssim_weight: float = 0.0                     # + ssim_weight * (1 - SSIM) per window (module docstring)
    gap_weight: float = 0.0                      # gap cells' BCE counts 1 + gap_weight times (module docstring)
    gap_near: str = "all"                        # which gap cells: "all", or "off-map" (next to cells m lacks)
    object_weight: float = 0.0                   # small isolated objects' BCE counts 1 + object_weight times
    object_near: str = "all"                     # which of them: OBJECT_NEAR (module docstring)
    ssim_spare_objects: bool = False             # the SSIM term leaves out the windows holding those cells
    map_weight: float = 0.0                      # occupied target cells that m holds: BCE counts 1 + map_weight times
    time_limit: float = 0.0                      # s of fit(); > 0: stop at the first step boundary past it
    rollout_steps: int = 1                       # SOGMP: > 1 trains K-step rollouts (module docstring)


def _bag_pose_source(sources: list[dict]) -> str | None:
    """The one pose source of the training sets extracted from bags, or None (none, or mixed)."""
    bags = {s["pose_source"] for s in sources if isinstance(s.get("source"), dict)
            and s["source"].get("tool") == "sogmp extract"}
    return bags.pop() if len(bags) == 1 else None


def describe_source(path, d, split: str | None) -> dict:
    """What a model card says of one training dataset: where it came from, not just its path."""
    scen = d.meta.get("scenario")
    eps = d.split_episodes(split) if split else sorted(set(np.unique(d.episodes).tolist()))
    src = d.meta.get("source")
    # poses corrected by scan matching: by `sogmp extract --pose-source` (source) or docs/experiments/rematch_dataset.py
    poses = d.meta.get("pose_source") or (src.get("pose_source") if isinstance(src, dict) else None) or "odometry"
    return {"path": str(path), "source": src, "pose_source": poses,
            "scenario": scen.get("name") if isinstance(scen, dict) else scen, "seed": d.meta.get("seed"),
            "frames": int(len(d.episodes)), "split": split or "all", "episodes": len(eps),
            "split_frames": int(np.isin(d.episodes, eps).sum())}


class Windows:
    """Windows of several dataset directories (collections expanded into their parts) behind one
    index; grids are layout-free, so the datasets may have different beam layouts, but they must
    share the frame interval dt. ``weights`` (one per entry of ``paths``) set how often each entry
    is drawn (see ``Trainer.permutation``); a collection's weight is shared by its parts by size."""

    def __init__(self, paths, split: str | None, stride: int = 1, weights=None, dt: float | None = None):
        from ..data.dataset import DatasetError, expand_collections
        self.parts, self.layouts, self.sources, owner = [], [], [], []
        if weights is not None and len(weights) != len(paths):
            raise ValueError(f"{len(weights)} weights for {len(paths)} --data entries: give one --weight per --data")
        if weights is not None and (min(weights) < 0 or sum(weights) <= 0):
            raise ValueError(f"weights must be >= 0 with a positive sum, got {list(weights)}")
        for p, k in expand_collections(paths):
            d = load_dataset(p)
            d_dt = float(d.meta.get("dt", 0.1))
            if dt is None:
                dt = d_dt
            elif abs(d_dt - dt) > 1e-6:
                raise DatasetError(f"{p}: frames are {d_dt} s apart, the other training data {dt} s; "
                                   "datasets of different frame intervals cannot be mixed (extract with --dt)")
            self.parts.append(WindowIndex(d, split=split, length=2 * OBSERVED, stride=stride))
            self.layouts.append(ScanLayout.from_meta(d.meta))
            self.sources.append(describe_source(p, d, split))
            owner.append(k)
        self.dt = dt
        self.sizes = np.array([len(w) for w in self.parts], dtype=np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)])
        if self.offsets[-1] == 0:
            raise ValueError(f"no {split or ''} windows of {2 * OBSERVED} frames in {', '.join(map(str, paths))}")
        self.part_weights = None                     # probability of drawing from each part
        if weights is not None:
            owner = np.asarray(owner)
            w = np.zeros(len(self.parts))
            for k, wk in enumerate(weights):
                mine = owner == k
                tot = self.sizes[mine].sum()
                if wk > 0 and tot == 0:
                    raise ValueError(f"{paths[k]}: weight {wk} but no {split or ''} windows")
                if tot:
                    w[mine] = wk * self.sizes[mine] / tot
            self.part_weights = w / w.sum()
            for src, pw in zip(self.sources, self.part_weights):
                src["sampling_weight"] = round(float(pw), 6)

    def __len__(self):
        return int(self.offsets[-1])

    def groups(self, indices: np.ndarray):
        """Yield (layout, batch dict of torch tensors) per dataset for global ``indices``."""
        which = np.searchsorted(self.offsets, indices, side="right") - 1
        for k in np.unique(which):
            local = indices[which == k] - self.offsets[k]
            b = self.parts[k].batch(local)
            yield self.layouts[k], {n: torch.from_numpy(v) for n, v in b.items()}


def make_batch(pred: Predictor, windows: Windows, indices: np.ndarray, steps: int = 1, with_free: bool = False):
    """Model inputs and targets of the windows ``indices`` through the shared pipeline.

    steps 1: the t+1 target [B, X, Y], inputs compensated into the frame of t+1. steps K > 1: the targets
    t+1 .. t+K [B, K, X, Y], inputs and targets in the frame of t+K, as a K-step rollout of eval / the node
    sees them. ``with_free``: a fourth item, the cells the inputs' log-odds map calls free [B, X, Y] bool
    (``Observation.seen_free``, for ``--object-near off-map-free``)."""
    grids, maps, targets, free = [], [], [], []
    for layout, b in windows.groups(indices):
        if b["scans"].shape[1] < OBSERVED + steps:
            raise ValueError(f"{steps} rollout steps need windows of {OBSERVED + steps} frames, "
                             f"these have {b['scans'].shape[1]}")
        obs = pred.observe(b["scans"][:, :OBSERVED], layout, b["poses"][:, :OBSERVED],
                           b["velocities"][:, :OBSERVED], horizon=steps, with_free=with_free)
        tgt = pred.targets(b["scans"][:, OBSERVED:OBSERVED + steps], layout, b["poses"][:, OBSERVED:OBSERVED + steps],
                           obs.reference)
        grids.append(obs.grids)
        maps.append(obs.local_map)
        targets.append(tgt[:, 0] if steps == 1 else tgt)
        free.append(obs.seen_free)
    m = None if maps[0] is None else torch.cat(maps)
    out = (torch.cat(grids), m, torch.cat(targets))
    return (*out, torch.cat(free)) if with_free else out


def _dist_info():
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    return world, rank, int(os.environ.get("LOCAL_RANK", "0"))


def cells_bce(logits: torch.Tensor, cells: torch.Tensor, occupied: bool) -> torch.Tensor:
    """BCE(p, 1) (``occupied``) or BCE(p, 0) summed over ``cells`` [B, X, Y] bool, mean over the batch: the extra
    weight of the gap, object and map terms (module docstring). logits [B, X, Y]."""
    x = logits.float()
    return (F.softplus(-x if occupied else x) * cells).sum((-2, -1)).mean()


def gap_bce(logits: torch.Tensor, target: torch.Tensor, local_map: torch.Tensor | None = None) -> torch.Tensor:
    """The gap term's BCE(p, 0) summed over the target's gap cells, mean over the batch (module docstring).

    logits, target [B, X, Y]; local_map [B, X, Y] or None. With the local map, only the gap cells next to an
    occupied target cell that m does not explain count (``--gap-near off-map``)."""
    near = None if local_map is None else off_map_cells(target, local_map)
    return cells_bce(logits, gap_cells(target, near=near), occupied=False)


def object_cells(target: torch.Tensor, local_map: torch.Tensor | None = None,
                 seen_free: torch.Tensor | None = None) -> torch.Tensor:
    """The cells the object term weighs: the target's small isolated objects [B, X, Y] bool. local_map [B, X, Y]
    or None: with it, only the cells that m does not explain (``--object-near off-map``); seen_free [B, X, Y] bool
    or None (needs local_map): of those, only the cells the inputs saw free (``--object-near off-map-free``)."""
    near = None if local_map is None else off_map_cells(target, local_map)
    if seen_free is not None:
        near = near & seen_free
    return small_object_cells(target, near=near)


def object_bce(logits: torch.Tensor, target: torch.Tensor, local_map: torch.Tensor | None = None,
               seen_free: torch.Tensor | None = None) -> torch.Tensor:
    """The object term's BCE(p, 1) summed over ``object_cells`` (same arguments), mean over the batch (module
    docstring). logits, target [B, X, Y]."""
    return cells_bce(logits, object_cells(target, local_map, seen_free), occupied=True)


def on_map_cells(target: torch.Tensor, local_map: torch.Tensor) -> torch.Tensor:
    """The cells the map term weighs: occupied in the target and in the local static map m, [B, X, Y] bool.

    The same cell in both, with no slack: the lean is meant for the cells the model reads as mapped (its input m), so
    this is not the complement of ``core.metrics.off_map_cells``, whose 1-cell slack absorbs registration error."""
    return (target >= 0.5) & (local_map >= 0.5)


def map_bce(logits: torch.Tensor, target: torch.Tensor, local_map: torch.Tensor) -> torch.Tensor:
    """The map term's BCE(p, 1) summed over ``on_map_cells``, mean over the batch (module docstring). logits,
    target, local_map [B, X, Y]."""
    return cells_bce(logits, on_map_cells(target, local_map), occupied=True)


def spared_windows(cells: torch.Tensor, window: int = 11) -> torch.Tensor:
    """The SSIM window positions (``valid``, as ``core.metrics.ssim_map``) whose window holds one of ``cells``:
    [B, X, Y] bool -> [B, X - window + 1, Y - window + 1] bool (``--ssim-spare-objects``)."""
    return F.max_pool2d(cells.float()[:, None], window, stride=1)[:, 0] > 0


def dissimilarity(logits: torch.Tensor, target: torch.Tensor, spare: torch.Tensor | None = None) -> torch.Tensor:
    """The SSIM term: 1 - SSIM(sigmoid(logits), target) per map, mean over the batch. logits, target [B, X, Y];
    spare [B, X', Y'] bool or None: the window positions left out of each map's mean (``spared_windows``); a map
    with every position spared adds 0."""
    s = ssim_map(torch.sigmoid(logits.float()), target.float())              # [B, X', Y']
    if spare is None:
        return (1.0 - s).mean()
    keep = (~spare).to(s.dtype)
    return (((1.0 - s) * keep).sum((-2, -1)) / keep.sum((-2, -1)).clamp_min(1.0)).mean()


def head_gains(src, mine) -> set | None:
    """What a warm start from a model of config ``src`` adds to it to become ``mine`` (two ``ModelConfig``): the set
    of head parts gained, of "skip" (the whole skip head), "skip_last", "skip_context", "lean" (a lean head) and
    "publisher" (a second VAE, copied from the first: so only with no skip part gained at once); empty if the
    configs are equal, None if they differ in anything else. The rule: the heads may only gain parts; every part the
    source has, and everything outside the heads, stays as it is."""
    head = dict(skip=mine.skip, skip_channels=mine.skip_channels, skip_last=mine.skip_last,
                skip_context=mine.skip_context, lean=mine.lean, publisher=mine.publisher)
    if replace(src, **head) != mine or (src.skip and not mine.skip) or (src.publisher and not mine.publisher):
        return None
    if mine.publisher and not src.publisher:
        rest = head_gains(replace(src, publisher=True), mine)
        return None if rest is None or rest - {"lean"} else rest | {"publisher"}
    gains = set()
    if src.lean != mine.lean:
        if src.lean:                                   # lost, or another width: not a gain
            return None
        gains.add("lean")
    if not src.skip:                                   # the whole head is new (with whatever parts it has)
        return gains | ({"skip"} if mine.skip else set())
    if src.skip_channels != mine.skip_channels:
        return None
    for part in ("skip_last", "skip_context"):
        have, want = getattr(src, part), getattr(mine, part)
        if have != want:
            if have:                                   # lost, or another width: not a gain
                return None
            gains.add(part)
    return gains


class Trainer:
    def __init__(self, cfg: TrainConfig, progress: bool = True):
        self.cfg = cfg
        self.world, self.rank, local_rank = _dist_info()
        if cfg.device == "auto":
            dev = f"cuda:{local_rank}" if torch.cuda.is_available() else "cpu"
        else:
            dev = cfg.device
        self.device = torch.device(dev)
        self.cfg = cfg = replace(cfg, precision=resolve_precision(cfg.precision, self.device))  # the card says which
        if self.world > 1 and cfg.rollout_steps != 1:   # K forwards per backward: not run or tested under DDP
            raise ValueError("--rollout-steps > 1 runs in one process; it is not supported under torchrun yet")
        if self.world > 1 and not torch.distributed.is_initialized():
            torch.distributed.init_process_group("nccl" if self.device.type == "cuda" else "gloo")
        if cfg.batch_size % self.world:
            raise ValueError(f"batch size {cfg.batch_size} is not divisible by the {self.world} ranks")
        if not 1 <= cfg.rollout_steps <= 10:
            raise ValueError(f"rollout steps must be 1..10 (the windows' future frames), got {cfg.rollout_steps}")
        for name in ("ssim_weight", "gap_weight", "object_weight", "map_weight"):
            if not (math.isfinite(getattr(cfg, name)) and getattr(cfg, name) >= 0):
                raise ValueError(f"--{name.replace('_', '-')} must be a finite number >= 0, got {getattr(cfg, name)}")
        for name, allowed in (("gap_near", GAP_NEAR), ("object_near", OBJECT_NEAR)):
            flag = "--" + name.replace("_", "-")
            if getattr(cfg, name) not in allowed:
                raise ValueError(f"{flag} must be one of {', '.join(map(repr, allowed))}, got {getattr(cfg, name)!r}")
            if getattr(cfg, name) != "all" and cfg.model_type != "sogmp++":
                raise ValueError(f"{flag} {getattr(cfg, name)} reads the local static map m, which only sogmp++ has "
                                 f"(model {cfg.model_type!r})")
        if cfg.map_weight and cfg.model_type != "sogmp++":
            raise ValueError(f"--map-weight weighs the cells the local static map m holds, which only sogmp++ has "
                             f"(model {cfg.model_type!r})")
        if cfg.ssim_spare_objects and not (cfg.ssim_weight > 0 and cfg.object_weight > 0):
            raise ValueError("--ssim-spare-objects leaves the object term's cells out of the SSIM term: it needs "
                             f"--ssim-weight > 0 and --object-weight > 0 (got {cfg.ssim_weight:g} and "
                             f"{cfg.object_weight:g})")
        torch.manual_seed(cfg.seed)                                  # same initial weights on every rank
        self.baseline = cfg.model_type in BASELINE_TYPES
        if self.baseline:
            if cfg.skip or cfg.skip_last or cfg.skip_context:
                raise ValueError(f"--skip / --skip-last / --skip-context are SOGMP heads; model {cfg.model_type!r} "
                                 "has none")
            if cfg.rollout_steps != 1:
                raise ValueError(f"--rollout-steps trains SOGMP rollouts; model {cfg.model_type!r} trains one step")
            if cfg.lean or cfg.publisher:
                raise ValueError(f"--lean / --publisher are SOGMP heads; model {cfg.model_type!r} has none")
            self.model = build_model({"model_type": cfg.model_type}).to(self.device)
        else:
            # a warm start from a model with the skip head keeps it (--skip adds one to a model without)
            src = self._init_config(cfg.init) if cfg.init else None
            skip_last = cfg.skip_last or bool(src is not None and src.skip_last)
            context = cfg.skip_context or (src.skip_context if src is not None else 0)
            skip = cfg.skip or skip_last or bool(context) or bool(src is not None and src.skip)
            lean = cfg.lean or (src.lean if src is not None else 0)
            publisher = cfg.publisher or bool(src is not None and src.publisher)
            if (lean or publisher) and cfg.rollout_steps != 1:
                raise ValueError("--rollout-steps > 1 with a lean head or a publisher would feed back the published "
                                 "map; they train one step")
            self.model = SOGMP(ModelConfig(model_type=cfg.model_type, beta=cfg.beta, skip=skip,
                                           skip_last=skip_last, skip_context=context, lean=lean,
                                           publisher=publisher)).to(self.device)
        if self.device.type == "cpu":   # oneDNN convolutions are ~1.4x faster in NHWC (measured, bf16)
            self.model = self.model.to(memory_format=torch.channels_last)
        self.pred = Predictor(self.model, device=self.device, precision="fp32")  # data path in fp32
        self.init_card = None
        if cfg.init:
            self.init_card = self.init_from(cfg.init)
        if cfg.train_only:   # e.g. ("skip.context.",): a new head learns on a trained network that stays as it is;
            # set before DDP wraps the model, which registers the parameters that need a gradient
            names = [n for n, _ in self.model.named_parameters()]
            for prefix in cfg.train_only:
                if not any(n.startswith(prefix) for n in names):
                    raise ValueError(f"--train-only {prefix!r}: no parameter of this model starts so "
                                     f"(e.g. {', '.join(sorted({n.rsplit('.', 2)[0] for n in names})[:6])})")
            for n, q in self.model.named_parameters():
                q.requires_grad_(any(n.startswith(prefix) for prefix in cfg.train_only))
        if getattr(self.model, "pub", None) is not None and any(
                q.requires_grad for n, q in self.model.named_parameters() if not n.startswith("pub.")):
            raise ValueError("a model with a publisher trains its second VAE alone (--train-only pub.): every loss "
                             "reads the published map, so the fed-back VAE would get no gradient while the ConvLSTM "
                             "under it moved")
        # BatchNorm layers left with nothing to train stay in eval mode in every step, so that their running
        # statistics, too, stay as the warm start had them: the frozen part predicts exactly what it did
        norms = (mod for mod in self.model.modules() if isinstance(mod, torch.nn.modules.batchnorm._BatchNorm))
        self.frozen_norms = [mod for mod in norms if not any(q.requires_grad for q in mod.parameters())]
        self.net = self.model
        if self.world > 1:
            from torch.nn.parallel import DistributedDataParallel as DDP
            self.net = DDP(self.model, device_ids=[self.device.index] if self.device.type == "cuda" else None)
        self.opt = torch.optim.Adam([q for q in self.model.parameters() if q.requires_grad], lr=cfg.lr,
                                    weight_decay=cfg.weight_decay)
        self.train = Windows(cfg.data, None if cfg.train_split == "all" else "train", cfg.stride, cfg.weights)
        val_src = cfg.val or cfg.data[0]
        try:
            self.val = Windows([val_src], "val", dt=self.train.dt)
        except DatasetError:
            raise
        except ValueError:
            self.val = None
        self.step, self.epoch, self.pos = 0, 0, 0
        self.stopped_early: dict | None = None        # set by fit() when the time limit ends it
        self.best_val = math.inf
        self.history: list[dict] = []
        self.progress = progress and self.rank == 0
        torch.manual_seed(cfg.seed + 1000 * self.rank)               # per-rank noise stream
        self._writer = None
        self._csv = None

    # ------------------------------------------------------------------ bookkeeping
    @property
    def steps_per_epoch(self) -> int:
        return len(self.train) // self.cfg.batch_size

    @property
    def total_steps(self) -> int:
        if self.cfg.epochs is None:                  # --steps alone runs that many steps, over several epochs
            return self.cfg.max_steps or self.steps_per_epoch
        total = self.cfg.epochs * self.steps_per_epoch
        return min(total, self.cfg.max_steps) if self.cfg.max_steps else total

    def lr_at(self, step: int) -> float:
        """Learning rate of ``step``: constant ``lr`` until ``decay_start``, then a half cosine down to
        ``lr_final`` at ``total_steps``. A function of the step only, so a resumed run (which may
        change the schedule, e.g. to decay a model trained at constant lr) is still deterministic."""
        cfg = self.cfg
        if cfg.lr_final is None or step < cfg.decay_start:
            return cfg.lr
        span = max(self.total_steps - cfg.decay_start, 1)
        t = min((step - cfg.decay_start) / span, 1.0)
        return cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1.0 + math.cos(math.pi * t))

    def permutation(self, epoch: int) -> np.ndarray:
        """The window order of ``epoch``, a function of (seed, epoch): a permutation of all windows,
        or with weights as many draws (with replacement) of a part by its weight and a window of it
        uniformly, so that a small dataset (a robot's own bags) is seen as often as its weight says."""
        rng = np.random.default_rng([self.cfg.seed, epoch])
        t = self.train
        if t.part_weights is None:
            return rng.permutation(len(t))
        part = rng.choice(len(t.parts), size=len(t), p=t.part_weights)
        return t.offsets[part] + (rng.random(len(t)) * t.sizes[part]).astype(np.int64)

    def state(self) -> dict:
        return {"format": "sogmp_ros/ckpt1", "config": asdict(self.cfg), "model": self.model.state_dict(),
                "optimizer": self.opt.state_dict(), "step": self.step, "epoch": self.epoch, "pos": self.pos,
                "best_val": self.best_val, "history": self.history, "rng_torch": torch.get_rng_state()}

    def save(self, path: str | Path | None = None) -> Path:
        path = Path(path or self.cfg.out)
        if self.rank != 0:
            return path
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        torch.save(self.state(), tmp)
        os.replace(tmp, path)                                        # never a half-written checkpoint
        return path

    def load(self, path: str | Path) -> None:
        ck = torch.load(path, map_location=self.device, weights_only=False)
        if ck.get("format") != "sogmp_ros/ckpt1":
            raise ValueError(f"{path}: not a sogmp_ros training checkpoint")
        if ck["config"]["model_type"] != self.cfg.model_type:
            raise ValueError(f"{path}: checkpoint is a {ck['config']['model_type']!r} model, "
                             f"training asked for {self.cfg.model_type!r}")
        self.model.load_state_dict(ck["model"])
        self.opt.load_state_dict(ck["optimizer"])
        self.step, self.epoch, self.pos = ck["step"], ck["epoch"], ck["pos"]
        self.best_val, self.history = ck["best_val"], ck["history"]
        torch.set_rng_state(ck["rng_torch"])

    @staticmethod
    def _init_config(path):
        from ..core.models import load_model
        return load_model(path)[0].cfg

    def init_from(self, path: str | Path) -> dict:
        """Warm start from a shipped model (``save_model`` file): its weights, nothing else; the
        optimizer, step, data order and lr schedule start afresh. Returns the model's card."""
        from ..core.models import load_model
        src, card = load_model(path, expected_type=self.cfg.model_type)
        mine = self.model.cfg
        if self.baseline:
            if src.cfg != mine:
                raise ValueError(f"{path}: model config {src.cfg} differs from the one trained here {mine}")
            self.model.load_state_dict(src.state_dict(), strict=True)
            return card
        gains = head_gains(src.cfg, mine)
        if gains is None:
            raise ValueError(f"{path}: model config {src.cfg} differs from the one trained here {mine}")
        state = src.state_dict()
        if "skip_last" in gains:    # each branch's first conv gets a zero-weight input channel for x: same predictions
            for key in ("skip.net.0.weight", "skip.context.0.weight"):
                if key in state:
                    state[key] = torch.cat([state[key], torch.zeros_like(state[key][:, :1])], 1)
        if "publisher" in gains:    # the second VAE starts as a copy of the first: the same published map
            state.update({"pub." + k: v.clone() for k, v in list(state.items())
                          if k.startswith(("encoder.", "decoder.", "skip."))})
        # a new skip head (or context branch, or lean head) starts at zero (same predictions): its weights are the
        # only ones missing
        new = (("skip.",) if "skip" in gains else ("skip.context.",) if "skip_context" in gains else ()) + \
            (("lean.",) if "lean" in gains else ())
        missing, unexpected = self.model.load_state_dict(state, strict=not new)
        if unexpected or any(not k.startswith(new) for k in missing):
            raise ValueError(f"{path}: weights do not fit this model (missing {missing[:3]}, unexpected {unexpected[:3]})")
        return card

    def _init_steps(self) -> int:
        """Steps behind the warm start's weights (its own total when it was warm-started too)."""
        card = self.init_card or {}
        return int(card.get("total_steps") or (card.get("training") or {}).get("steps", 0))

    def _log(self, kind: str, values: dict) -> None:
        if self.rank != 0:
            return
        row = {"kind": kind, "step": self.step, "epoch": self.epoch, **values}
        self.history.append(row)
        log_dir = Path(self.cfg.log_dir or Path(self.cfg.out).with_suffix("").as_posix() + "_logs")
        if self._csv is None:
            log_dir.mkdir(parents=True, exist_ok=True)
            self._csv = log_dir / "log.csv"
            try:
                from torch.utils.tensorboard import SummaryWriter
                self._writer = SummaryWriter(str(log_dir))
            except Exception:  # tensorboard not installed: CSV only
                self._writer = None
        new = not self._csv.exists()
        with self._csv.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["kind", "step", "epoch", "loss", "bce", "kl", "windows_per_s", "lr",
                                              *(["dssim"] if self.cfg.ssim_weight else []),
                                              *(["gap_bce"] if self.cfg.gap_weight else []),
                                              *(["object_bce"] if self.cfg.object_weight else []),
                                              *(["map_bce"] if self.cfg.map_weight else []),
                                              *(["moment"] if self.cfg.model_type == "phydnet" else [])],
                               extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)
        if self._writer is not None:
            for k, v in values.items():
                if isinstance(v, (int, float)):
                    self._writer.add_scalar(f"{kind}/{k}", v, self.step)
            self._writer.flush()

    # ------------------------------------------------------------------ steps
    def train_step(self, indices: np.ndarray) -> dict:
        cfg = self.cfg
        mine = indices[self.rank::self.world]
        lr = self.lr_at(self.step)
        for group in self.opt.param_groups:                 # overrides the lr a checkpoint restored
            group["lr"] = lr
        K = cfg.rollout_steps
        free = cfg.object_weight > 0 and cfg.object_near == "off-map-free"
        grids, m, target, *rest = make_batch(self.pred, self.train, mine, steps=K, with_free=free)
        # what object_cells reads for --object-near: (m or None, the seen-free cells or None)
        obj_near = (m if cfg.object_near != "all" else None, rest[0] if free else None)
        self.net.train()
        for mod in self.frozen_norms:                       # --train-only: the frozen part's BatchNorm as it was
            mod.eval()
        if self.baseline:                                   # one step, teacher-forced (module docstring)
            with autocast_context(self.device, cfg.precision):
                logits = self.net(grids, m, return_logits=True)
            loss, bce, terms = baseline_loss(self.model, logits, target)
            parts = {k: float(v.detach()) for k, v in terms.items()}       # PhyDNet: the moment loss
            step_logits, step_targets = [logits], [target]
        else:                                               # K steps (K = 1: the paper's one step), each fed
            window, step_logits = grids, []                 # the model's own probabilities of the steps before
            step_targets = [target] if K == 1 else list(target.unbind(1))
            loss = bce = kl = 0.0
            for k in range(K):
                with autocast_context(self.device, cfg.precision):
                    logits, mu, logvar = self.net(window, m, return_logits=True)
                l_k, b_k, kl_k = loss_fn(logits, step_targets[k], mu, logvar, cfg.beta, from_logits=True)
                loss, bce, kl = loss + l_k / K, bce + b_k / K, kl + kl_k / K
                step_logits.append(logits)
                if k + 1 < K:
                    window = torch.cat([window[:, 1:], torch.sigmoid(logits.float()).unsqueeze(1)], 1)
            parts = {"kl": float(kl.detach())}
        extra = {}
        if cfg.ssim_weight:
            with torch.autocast(device_type=self.device.type, enabled=False):
                dissim = torch.stack([dissimilarity(lg, tg, spared_windows(object_cells(tg, *obj_near))
                                                    if cfg.ssim_spare_objects else None)
                                      for lg, tg in zip(step_logits, step_targets)]).mean()
            loss = loss + cfg.ssim_weight * dissim
            extra["dssim"] = float(dissim.detach())
        for name, weight, near, term in (("gap_bce", cfg.gap_weight, (m if cfg.gap_near != "all" else None,), gap_bce),
                                         ("object_bce", cfg.object_weight, obj_near, object_bce),
                                         ("map_bce", cfg.map_weight, (m,), map_bce)):
            if weight:                                      # the cell-weighted BCE terms (module docstring)
                with torch.autocast(device_type=self.device.type, enabled=False):
                    v = torch.stack([term(lg, tg, *near) for lg, tg in zip(step_logits, step_targets)]).mean()
                loss = loss + weight * v
                extra[name] = float(v.detach())
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip:
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.opt.step()
        return {"loss": float(loss.detach()), "bce": float(bce.detach()), **parts, "lr": lr, **extra}

    @torch.no_grad()
    def validate(self) -> dict | None:
        if self.val is None or len(self.val) == 0:
            return None
        n = min(len(self.val), self.cfg.val_windows)
        idx = np.linspace(0, len(self.val) - 1, n).round().astype(np.int64)
        g = torch.Generator().manual_seed(12345)                       # same noise every validation
        self.model.eval()
        if self.baseline:
            return self._validate_baseline(idx)
        tot = {"loss": 0.0, "bce": 0.0, "kl": 0.0}
        for s in range(0, n, 64):
            chunk = idx[s:s + 64]
            grids, m, target = make_batch(self.pred, self.val, chunk)
            c = self.model.cfg
            eps = torch.randn((len(chunk), c.latent_channels, c.latent_size, c.latent_size), generator=g)
            eps = eps.to(self.device)
            with autocast_context(self.device, self.cfg.precision):
                logits, mu, logvar = self.model(grids, m, eps=eps, return_logits=True)
            loss, bce, kl = loss_fn(logits, target, mu, logvar, self.cfg.beta, from_logits=True)
            for k, v in zip(("loss", "bce", "kl"), (loss, bce, kl)):
                tot[k] += float(v) * len(chunk)
        return {k: v / n for k, v in tot.items()}

    def _validate_baseline(self, idx: np.ndarray) -> dict:
        """The baselines' validation: their training loss (deterministic, no noise) on the same windows."""
        tot = {}
        for s in range(0, len(idx), 64):
            chunk = idx[s:s + 64]
            grids, m, target = make_batch(self.pred, self.val, chunk)
            with autocast_context(self.device, self.cfg.precision):
                logits = self.model(grids, m, return_logits=True)
            loss, bce, terms = baseline_loss(self.model, logits, target)
            for k, v in {"loss": loss, "bce": bce, **terms}.items():
                tot[k] = tot.get(k, 0.0) + float(v) * len(chunk)
        return {k: v / len(idx) for k, v in tot.items()}

    def _validate_and_keep_best(self):
        v = self.validate()
        if v is None:
            return None
        self._log("val", v)
        if v["loss"] < self.best_val:
            self.best_val = v["loss"]
            self.save(Path(self.cfg.out).with_name(Path(self.cfg.out).stem + "_best.ckpt"))
        return v

    def fit(self) -> dict:
        from tqdm import tqdm
        cfg, B = self.cfg, self.cfg.batch_size
        total = self.total_steps
        if total <= 0:
            raise ValueError(f"nothing to train: {len(self.train)} windows < batch size {B}")
        bar = tqdm(total=total, initial=self.step, disable=not self.progress, desc=f"train {cfg.model_type}",
                   unit="step")
        t0, w0 = time.perf_counter(), 0
        started, last = t0, {}
        while self.step < total and self.stopped_early is None:
            perm = self.permutation(self.epoch)
            while self.pos + B <= len(perm) and self.step < total:
                last = self.train_step(perm[self.pos:self.pos + B])
                self.pos += B
                self.step += 1
                w0 += B
                bar.update(1)
                bar.set_postfix(loss=f"{last['loss']:.1f}", **({"kl": f"{last['kl']:.1f}"} if "kl" in last else {}))
                if self.step % 20 == 0:
                    dt = time.perf_counter() - t0
                    self._log("train", {**last, "windows_per_s": w0 / dt})
                    t0, w0 = time.perf_counter(), 0
                if cfg.val_every and self.step % cfg.val_every == 0:
                    self._validate_and_keep_best()
                if cfg.ckpt_every and self.step % cfg.ckpt_every == 0:
                    self.save()
                if self.step < total and self._out_of_time(started):
                    self.stopped_early = {"reason": f"time limit {cfg.time_limit:g} s", "at_step": self.step,
                                          "of_steps": total}
                    if self.rank == 0:
                        bar.write(f"time limit {cfg.time_limit:g} s reached: stopping at step {self.step} of {total}"
                                  f" (the lr schedule assumed {total}); --resume continues")
                    break
            if self.stopped_early is None and self.pos + B > len(perm):   # epoch finished
                self.epoch += 1
                self.pos = 0
                if not self._validated_now():             # val_every may have just validated this step
                    self._validate_and_keep_best()
                self.save()
        bar.close()
        if cfg.val_every and not self._validated_now():
            self._validate_and_keep_best()                # the card's validation is of the final weights
        self.save()
        return last

    def _validated_now(self) -> bool:
        """Whether the newest validation in the history is of the current step's weights."""
        last = next((h for h in reversed(self.history) if h["kind"] == "val"), None)
        return last is not None and last["step"] == self.step

    def _out_of_time(self, started: float) -> bool:
        """Whether ``time_limit`` has passed since ``started``; every rank takes rank 0's answer, so all stop at
        the same step."""
        if self.cfg.time_limit <= 0:
            return False
        over = time.perf_counter() - started > self.cfg.time_limit
        if self.world > 1:                               # the only case that needs a tensor (and a sync)
            flag = torch.tensor([float(over)], device=self.device)
            torch.distributed.broadcast(flag, src=0)
            over = bool(flag.item())
        return over

    def export(self, path: str | Path, extra_card: dict | None = None) -> Path:
        """The shipped model: fp16 state dict + JSON model card."""
        val = [h for h in self.history if h["kind"] == "val"]
        card = {
            "model_type": self.cfg.model_type,
            "parameters": num_parameters(self.model),
            "training": {"data": self.train.sources, "weights": self.cfg.weights, "val": self.cfg.val,
                         "steps": self.step,
                         "epochs_completed": self.epoch, "windows_seen": self.step * self.cfg.batch_size,
                         "batch_size": self.cfg.batch_size, "lr": self.cfg.lr,
                         "lr_final": self.cfg.lr_final, "decay_start": self.cfg.decay_start,
                         "weight_decay": self.cfg.weight_decay,
                         **({"loss": "one-step teacher-forced BCE (summed over cells)"
                                     + (f" + {self.model.cfg.moment_weight} x moment loss"
                                        if self.cfg.model_type == "phydnet" else "")}
                            if self.baseline else {"beta": self.cfg.beta}),
                         **({"ssim_weight": self.cfg.ssim_weight} if self.cfg.ssim_weight else {}),
                         **({"ssim_spare_objects": True} if self.cfg.ssim_spare_objects else {}),
                         **({"gap_weight": self.cfg.gap_weight, "gap_near": self.cfg.gap_near}
                            if self.cfg.gap_weight else {}),
                         **({"object_weight": self.cfg.object_weight, "object_near": self.cfg.object_near}
                            if self.cfg.object_weight else {}),
                         **({"map_weight": self.cfg.map_weight} if self.cfg.map_weight else {}),
                         **({"rollout_steps": self.cfg.rollout_steps} if self.cfg.rollout_steps > 1 else {}),
                         **({"train_only": list(self.cfg.train_only)} if self.cfg.train_only else {}),
                         "precision": self.cfg.precision, "seed": self.cfg.seed,
                         **({"stopped_early": self.stopped_early} if self.stopped_early else {})},
            # a model trained on recorded bags learns their poses: when all of those were scan-matched, the node and
            # replay warn if it runs on raw odometry (core/runtime.pose_source_mismatch). Simulated sets (clean, or
            # slipping and rematched) are listed per set only: a generic model runs either way.
            **({"pose_source": "scan-match"} if _bag_pose_source(self.train.sources) == "scan-match" else {}),
            **({"init": {"path": str(self.cfg.init), "training": self.init_card.get("training"),
                         "best_validation_loss": self.init_card.get("best_validation_loss")}}
               if self.init_card is not None else {}),
            "total_steps": self.step + self._init_steps(),     # including the warm start's history
            "validation": val[-1] if val else None,
            "best_validation_loss": None if math.isinf(self.best_val) else self.best_val,
            **(extra_card or {}),
        }
        return save_model(path, self.model, card)


def config_json(cfg: TrainConfig) -> str:
    return json.dumps(asdict(cfg), indent=2)
