"""Distil a SOGMP++ sampler into the one-pass student (core/models/student.py).

    sogmp train --model sogmp_student --teacher models/sogmp_pp.pt --data D [--weight W ...] --out S.pt

1. Targets. ``windows`` training windows are drawn (seeded, datasets mixed by ``weights`` as in
   ``sogmp train``) and put through the shared pipeline exactly as at inference: compensated into the
   frame predicted for t + ``horizon``, local map m, then the teacher's fast exact rollout with
   ``teacher_samples`` samples; its per-step sample mean and std (population) are the targets. They are
   computed once and kept in memory (and in ``cache``, an .npz reused when teacher, data, windows,
   samples, horizon and seed are the same), as are ``val_windows`` windows of the val split.
2. Training. The student starts with the teacher's ConvLSTM cell (same shape; its first-step state is then
   the teacher's) and a fresh head, or from a shipped student (``init``, for staged training). Adam on the
   student's own rollout (its mean fed back), loss ``student_loss`` over steps
   1..horizon, cosine lr from ``lr`` to ``lr_final``; validation loss and the mean's / std's mean
   absolute error against the teacher on the val windows every ``val_every`` steps.
3. Export: fp16 state dict + card (teacher, data, targets, steps, validation).
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from ..core.models import (SOGMPStudent, StudentConfig, load_model, num_parameters, save_model, stats_from_logits,
                           student_loss)
from ..core.pipeline import Predictor, autocast_context, resolve_precision
from .train import OBSERVED, Windows


@dataclass
class DistillConfig:
    teacher: str
    data: list[str]
    out: str                                     # the exported student (.pt + .json card)
    weights: list[float] | None = None
    val: str | None = None                       # dataset whose val split validates (default: first data)
    windows: int = 1500                          # training windows with teacher targets
    val_windows: int = 128
    teacher_samples: int = 16
    horizon: int = 6
    steps: int = 1000
    batch_size: int = 16
    lr: float = 1e-3
    lr_final: float = 1e-5
    weight_decay: float = 0.0
    std_weight: float = 10.0
    precision: str = "auto"                      # student training autocast (auto: bf16 where native, else fp32)
    teacher_precision: str = "auto"              # teacher rollouts (targets), likewise
    device: str = "cpu"
    seed: int = 0
    val_every: int = 250
    cache: str | None = None
    chunk: int = 8                               # windows per teacher rollout call
    init: str | None = None                      # warm start from a shipped student (.pt)
    init_cell: bool = True                       # else: start the student's ConvLSTM cell as the teacher's


def draw_windows(windows: Windows, n: int, seed: int) -> np.ndarray:
    """``n`` distinct window indices (or all of them, if fewer), datasets drawn by ``part_weights``."""
    rng = np.random.default_rng(seed)
    total = len(windows)
    if n >= total:
        return np.arange(total)
    if windows.part_weights is None:
        return np.sort(rng.choice(total, n, replace=False))
    per_part = rng.multinomial(n, windows.part_weights)
    idx = [windows.offsets[k] + rng.choice(size, min(c, size), replace=False)
           for k, (c, size) in enumerate(zip(per_part, windows.sizes)) if c and size]
    return np.sort(np.concatenate(idx))


@torch.no_grad()
def teacher_targets(teacher: Predictor, windows: Windows, indices: np.ndarray, horizon: int, samples: int,
                    seed: int, chunk: int = 8, progress: bool = True) -> dict[str, np.ndarray]:
    """Inputs and teacher statistics of ``indices``: grids [N,tau,X,Y] u8, m [N,X,Y] u8, mean / std
    [N,n,X,Y] fp16 (per-step sample mean and population std of the teacher's rollout)."""
    from tqdm import tqdm
    out = {"grids": [], "m": [], "mean": [], "std": []}
    g = torch.Generator().manual_seed(seed)
    for s in tqdm(range(0, len(indices), chunk), disable=not progress, desc="teacher targets", unit="chunk"):
        for layout, b in windows.groups(indices[s:s + chunk]):
            obs = teacher.observe(b["scans"][:, :OBSERVED], layout, b["poses"][:, :OBSERVED],
                                  b["velocities"][:, :OBSERVED], horizon=horizon, with_map=True)
            mean, std = teacher.rollout_stats(obs, horizon, samples, generator=g, return_steps=True)
            out["grids"].append(obs.grids.to(torch.uint8).cpu().numpy())
            out["m"].append(obs.local_map.to(torch.uint8).cpu().numpy())
            out["mean"].append(mean.half().cpu().numpy())
            out["std"].append(std.half().cpu().numpy())
    return {k: np.concatenate(v) for k, v in out.items()}


class Distiller:
    def __init__(self, cfg: DistillConfig, progress: bool = True):
        self.device = torch.device(cfg.device)
        cfg = replace(cfg, precision=resolve_precision(cfg.precision, self.device),
                      teacher_precision=resolve_precision(cfg.teacher_precision, self.device))
        self.cfg, self.progress = cfg, progress
        teacher_model, self.teacher_card = load_model(cfg.teacher, expected_type="sogmp++", device=self.device)
        self.teacher = Predictor(teacher_model, device=self.device, precision=cfg.teacher_precision)
        self.train_windows = Windows(cfg.data, "train", weights=cfg.weights)
        self.val_windows = Windows([cfg.val or cfg.data[0]], "val", dt=self.train_windows.dt)
        torch.manual_seed(cfg.seed)
        self.model = SOGMPStudent(StudentConfig(std_weight=cfg.std_weight)).to(self.device)
        self.started_from = self._warm_start(teacher_model)
        if self.device.type == "cpu":
            self.model = self.model.to(memory_format=torch.channels_last)
        self.opt = torch.optim.Adam(self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.history: list[dict] = []
        self.step = 0

    def _warm_start(self, teacher_model) -> str:
        """``init``: the weights of a shipped student; else (``init_cell``) the teacher's ConvLSTM cell, which
        has the same shape, so the student's first-step state is the teacher's and only the head starts fresh."""
        c = self.cfg
        if c.init:
            student, _ = load_model(c.init, expected_type="sogmp_student", device=self.device)
            self.model.load_state_dict(student.state_dict())
            return f"student {c.init}"
        if c.init_cell:
            self.model.cell.load_state_dict(teacher_model.cell.state_dict())
            return "teacher's ConvLSTM cell, fresh head"
        return "random"

    # ------------------------------------------------------------------ targets
    def _key(self) -> str:
        c = self.cfg
        d = {"teacher": hashlib.sha256(Path(c.teacher).read_bytes()).hexdigest(), "data": [str(p) for p in c.data],
             "weights": c.weights, "windows": c.windows, "val": c.val, "val_windows": c.val_windows,
             "samples": c.teacher_samples, "horizon": c.horizon, "seed": c.seed, "precision": c.teacher_precision}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()

    def targets(self) -> None:
        c = self.cfg
        key = self._key()
        if c.cache and Path(c.cache).is_file():
            z = np.load(c.cache)
            if str(z["key"]) == key:
                self.tr = {k[3:]: z[k] for k in z.files if k.startswith("tr_")}
                self.va = {k[3:]: z[k] for k in z.files if k.startswith("va_")}
                return
        tr_idx = draw_windows(self.train_windows, c.windows, c.seed)
        n_val = min(len(self.val_windows), c.val_windows)
        va_idx = np.linspace(0, len(self.val_windows) - 1, n_val).round().astype(np.int64)
        self.tr = teacher_targets(self.teacher, self.train_windows, tr_idx, c.horizon, c.teacher_samples, c.seed,
                                  c.chunk, self.progress)
        self.va = teacher_targets(self.teacher, self.val_windows, va_idx, c.horizon, c.teacher_samples, c.seed + 1,
                                  c.chunk, self.progress)
        if c.cache:
            Path(c.cache).parent.mkdir(parents=True, exist_ok=True)
            np.savez(c.cache, key=key, **{f"tr_{k}": v for k, v in self.tr.items()},
                     **{f"va_{k}": v for k, v in self.va.items()})

    def _batch(self, d, idx):
        f = lambda k: torch.from_numpy(d[k][idx]).to(self.device).float()  # noqa: E731
        return f("grids"), f("m"), f("mean"), f("std")

    # ------------------------------------------------------------------ training
    def lr_at(self, step: int) -> float:
        c = self.cfg
        return c.lr_final + 0.5 * (c.lr - c.lr_final) * (1 + math.cos(math.pi * min(step / max(c.steps, 1), 1.0)))

    @torch.no_grad()
    def validate(self) -> dict:
        self.model.eval()
        tot = {"loss": 0.0, "bce": 0.0, "std_se": 0.0, "mean_mae": 0.0, "std_mae": 0.0}
        n = len(self.va["grids"])
        for s in range(0, n, 32):
            idx = np.arange(s, min(s + 32, n))
            grids, m, tm, ts = self._batch(self.va, idx)
            with autocast_context(self.device, self.cfg.precision):
                a, b = self.model.rollout_stats(grids, m, self.cfg.horizon, return_logits=True)
            loss, bce, se = student_loss(a, b, tm, ts, self.cfg.std_weight)
            mu, sd = stats_from_logits(a, b)                    # the same rollout, not run twice
            for k, v in (("loss", loss), ("bce", bce), ("std_se", se)):
                tot[k] += float(v) * len(idx)
            tot["mean_mae"] += float((mu - tm).abs().mean()) * len(idx)
            tot["std_mae"] += float((sd - ts).abs().mean()) * len(idx)
        self.model.train()
        return {k: v / n for k, v in tot.items()}

    def fit(self, log_csv: str | Path | None = None) -> dict:
        from tqdm import tqdm
        c = self.cfg
        self.targets()
        rng = np.random.default_rng(c.seed + 7)
        n = len(self.tr["grids"])
        writer = None
        if log_csv:
            Path(log_csv).parent.mkdir(parents=True, exist_ok=True)
            fh = open(log_csv, "w", newline="")
            writer = csv.writer(fh)
            writer.writerow(["kind", "step", "loss", "bce", "std_se", "mean_mae", "std_mae", "lr"])
        self.model.train()
        bar = tqdm(total=c.steps, disable=not self.progress, desc="distill", unit="step")
        t0 = time.perf_counter()
        while self.step < c.steps:
            idx = rng.choice(n, min(c.batch_size, n), replace=False)
            grids, m, tm, ts = self._batch(self.tr, idx)
            if rng.random() < 0.5:                       # mirror y (left <-> right): the grid is symmetric in y
                grids, m, tm, ts = (t.flip(-1) for t in (grids, m, tm, ts))
            lr = self.lr_at(self.step)
            for group in self.opt.param_groups:
                group["lr"] = lr
            with autocast_context(self.device, c.precision):
                a, b = self.model.rollout_stats(grids, m, c.horizon, return_logits=True)
            loss, bce, se = student_loss(a, b, tm, ts, c.std_weight)
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), 100.0)
            self.opt.step()
            self.step += 1
            bar.update(1)
            if writer and self.step % 20 == 0:
                writer.writerow(["train", self.step, loss.item(), bce.item(), se.item(), "", "", lr])
            if self.step % c.val_every == 0 or self.step == c.steps:
                v = self.validate()
                self.history.append({"step": self.step, **v})
                bar.set_postfix(val=f"{v['loss']:.1f}", mean_mae=f"{v['mean_mae']:.4f}")
                if writer:
                    writer.writerow(["val", self.step, v["loss"], v["bce"], v["std_se"], v["mean_mae"], v["std_mae"], lr])
                    fh.flush()
                if self.step < c.steps:
                    self.seconds = time.perf_counter() - t0
                    self.export()                        # a stop mid-way still leaves the latest student
        bar.close()
        if writer:
            fh.close()
        self.seconds = time.perf_counter() - t0
        return self.history[-1] if self.history else {}

    def export(self, path: str | Path | None = None) -> Path:
        c = self.cfg
        card = {
            "model_type": "sogmp_student",
            "parameters": num_parameters(self.model),
            "teacher": {"path": str(c.teacher), "model_type": "sogmp++",
                        "training": (self.teacher_card or {}).get("training", {}).get("data")},
            "training": {"kind": "distillation", "data": self.train_windows.sources, "weights": c.weights,
                         "windows": int(len(self.tr["grids"])), "teacher_samples": c.teacher_samples,
                         "horizon": c.horizon, "teacher_precision": c.teacher_precision, "steps": self.step,
                         "batch_size": c.batch_size, "lr": c.lr, "lr_final": c.lr_final,
                         "std_weight": c.std_weight, "precision": c.precision, "seed": c.seed,
                         "started_from": self.started_from,
                         "seconds": round(getattr(self, "seconds", 0.0), 1)},
            "validation": {"val": c.val or c.data[0], "windows": int(len(self.va["grids"])), "history": self.history},
        }
        return save_model(path or c.out, self.model, card)
