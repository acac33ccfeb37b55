"""Uncertainty of the predicted distribution (paper Fig. 4, appendix "Experiment Details for Uncertainty
Characterization"): the mean per-cell Shannon entropy of the probabilistic OGM made from S samples.

Protocol. For each evaluated window (10 observed frames + ``horizon`` future frames) the inputs are
compensated into the frame predicted for t + horizon (the node's job at that horizon) and a sampling model
(SOGMP, SOGMP++, SOGMP_NEMC) rolls out ``max_samples`` samples with :meth:`Predictor.rollout` on the chosen
engine; step ``horizon`` is kept. The probabilistic OGM of k samples is the cell-wise mean of the first k
of these same draws (nested: k = 1, 2, 4, ..., max_samples), and its entropy is ``metrics.entropy``
(nats; a uniform map, p = 0.5 everywhere, has ln 2). Values are averaged over windows with a 95 %
Student-t CI (``metrics.mean_ci95``).

(a) entropy vs number of samples k; (b) with all max_samples samples, entropy vs the number of objects in
the ground-truth grid at t + horizon, objects being OSPA's targets (``metrics.ospa``'s clusters of the true
grid); every object count with at least ``MIN_BIN`` windows is reported, with its window count.

Differences from the paper: (1) windows are evenly spaced over the split (``windows``) and binned by their
object count afterwards, instead of 20 sequences chosen per count (1 to 12), so bins hold unequal numbers of
windows and rare counts are missing; (2) the paper combines *binary* OGM samples, our decoder's samples are
Bernoulli probability maps, so two variants are reported: ``binary`` (each sample thresholded at p > 0.5
first; one sample gives entropy exactly 0) and ``prob`` (the mean of the samples' probabilities, the map
the node publishes).
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import torch

from ..core import metrics as M
from ..core.pipeline import seeded_generator
from ..core.scan import ScanLayout
from ..data.dataset import load_dataset
from .evaluate import OBSERVED, resolve, select_windows

UNIFORM = math.log(2.0)       # entropy of a uniform map (p = 0.5 everywhere), nats
MIN_BIN = 3                   # windows an object count needs to be reported
VARIANTS = ("binary", "prob")


def sample_counts(max_samples: int) -> list[int]:
    """1, 2, 4, ... up to ``max_samples`` (which ends the list even when it is not a power of 2)."""
    ks = [2 ** i for i in range(int(math.log2(max_samples)) + 1) if 2 ** i <= max_samples]
    return ks if ks[-1] == max_samples else ks + [max_samples]


def nested_entropy(chunks, counts) -> dict[str, np.ndarray]:
    """Sample chunks [B, s, X, Y] (probability maps, consecutive along the sample axis) -> per variant the
    entropy [B, len(counts)] of the mean of the first k samples, k in ``counts`` (running sums, so any
    chunking gives the same values)."""
    total, seen = {v: None for v in VARIANTS}, 0
    out = {v: [None] * len(counts) for v in VARIANTS}
    for c in chunks:
        c = c.double()
        for v, x in (("binary", (c > 0.5).double()), ("prob", c)):
            cum = x.cumsum(1) + (0 if total[v] is None else total[v][:, None])       # sums of the first k
            for i, k in enumerate(counts):
                if seen < k <= seen + c.shape[1]:
                    out[v][i] = M.entropy(cum[:, k - seen - 1] / k).numpy()
            total[v] = cum[:, -1]
        seen += c.shape[1]
    if seen < max(counts):
        raise ValueError(f"{seen} samples given, counts go up to {max(counts)}")
    return {v: np.stack(e, 1) for v, e in out.items()}


def object_counts(truth) -> np.ndarray:
    """Ground-truth grids [B, X, Y] -> the number of OSPA targets (``metrics.ospa``'s extraction) per grid."""
    truth = torch.as_tensor(truth).float()
    return M.ospa(torch.zeros_like(truth), truth, return_counts=True)[2].astype(np.int64)


def by_objects(values, objects, min_bin: int = MIN_BIN) -> dict:
    """Per-window values [W] and object counts [W] -> mean and CI per count with >= ``min_bin`` windows."""
    values, objects = np.asarray(values, np.float64), np.asarray(objects, np.int64)
    counts, n = np.unique(objects, return_counts=True)
    counts = counts[n >= min_bin]
    stats = [M.mean_ci95(values[objects == c]) for c in counts]
    return {"counts": [int(c) for c in counts], "windows": [int((objects == c).sum()) for c in counts],
            "mean": [round(float(m), 6) for m, _ in stats], "ci95": [round(float(c), 6) for _, c in stats]}


def entropy_study(data_dir, models: list[str], horizon: int = 5, max_samples: int = 64, windows: int = 0,
                  split: str = "test", batch: int = 8, seed: int = 0, engine: str = "auto", precision: str = "fp32",
                  progress: bool = True, device: str = "cpu", max_rows: int = 256) -> dict:
    """The module docstring's two studies for each sampling model -> a JSON-ready dict: protocol keys,
    ``uniform_entropy`` (ln 2), ``sample_counts``, ``positions`` (window indices) and per model
    ``samples`` {variant: {mean, ci95}} (one value per sample count), ``objects`` {variant: {counts,
    windows, mean, ci95}} and ``per_window`` {objects [W], variant: [W][K]}. Noise is seeded per chunk of
    ``batch`` windows (``seeded_generator(seed, chunk start)``, drawn up front for all samples); a rollout
    call runs at most ``max_rows`` windows x samples (memory), which does not change the values."""
    from tqdm import tqdm
    if horizon < 1 or max_samples < 1:
        raise ValueError(f"need horizon >= 1 and samples >= 1, got horizon {horizon}, samples {max_samples}")
    contenders = [resolve(m, device, precision, engine) for m in models]
    for given, c in zip(models, contenders):
        if c.trivial or c.predictor.deterministic:
            raise ValueError(f"{given} ({c.name}) is a deterministic predictor: the entropy study needs a sampling "
                             f"model (sogmp, sogmp++, sogmp_nemc)")
    data = load_dataset(data_dir)
    win, idx = select_windows(data, split, OBSERVED + horizon, windows, data_dir)
    layout = ScanLayout.from_meta(data.meta)
    ks = sample_counts(max_samples)
    W = len(idx)
    raw = {c.name: {"objects": np.zeros(W, np.int64), **{v: np.zeros((W, len(ks))) for v in VARIANTS}}
           for c in contenders}
    starts = range(0, W, batch)
    bar = tqdm(total=len(starts) * len(contenders), disable=not progress, desc="entropy", unit="chunk")
    for s in starts:
        b = {k: torch.from_numpy(v) for k, v in win.batch(idx[s:s + batch]).items()}
        B = b["scans"].shape[0]
        for c in contenders:
            p = c.predictor
            obs = p.observe(b["scans"][:, :OBSERVED], layout, b["poses"][:, :OBSERVED],
                            b["velocities"][:, :OBSERVED], horizon=horizon)
            truth = p.targets(b["scans"][:, -1:], layout, b["poses"][:, -1:], obs.reference)[:, 0].cpu()
            eps = p.draw_noise(B, horizon, max_samples, seeded_generator(seed, s))   # [n, B, S, 2, 16, 16]
            step = max(1, max_rows // B)
            chunks = (p.rollout(obs, horizon, min(step, max_samples - j), eps=eps[:, :, j:j + step].contiguous())
                      .float().cpu() for j in range(0, max_samples, step))          # [B, s, X, Y] each
            for v, e in nested_entropy(chunks, ks).items():
                raw[c.name][v][s:s + B] = e
            raw[c.name]["objects"][s:s + B] = object_counts(truth)
            bar.update(1)
    bar.close()
    out = {"data": str(data_dir), "split": split, "windows": int(W), "horizon": horizon,
           "max_samples": max_samples, "seed": seed, "batch": batch, "precision": precision,
           "uniform_entropy": UNIFORM, "sample_counts": ks, "positions": [int(i) for i in idx], "models": {}}
    for c in contenders:
        r = raw[c.name]
        stats = {v: M.mean_ci95(r[v], axis=0) for v in VARIANTS}
        out["models"][c.name] = {
            "engine": c.predictor.engine_name,
            "samples": {v: {"mean": [round(float(x), 6) for x in m], "ci95": [round(float(x), 6) for x in ci]}
                        for v, (m, ci) in stats.items()},
            "objects": {v: by_objects(r[v][:, -1], r["objects"]) for v in VARIANTS},
            "per_window": {"objects": r["objects"].tolist(),
                           **{v: np.round(r[v], 6).tolist() for v in VARIANTS}}}
    return out


def write_entropy_outputs(res: dict, out_dir) -> list[Path]:
    """entropy.json, entropy.csv (model, study, variant, x, mean, ci95, windows) and entropy.png (Fig. 4)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "entropy.json").write_text(json.dumps(res, indent=2) + "\n")
    with (out / "entropy.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["model", "study", "variant", "x", "mean", "ci95", "windows"])
        for name, r in res["models"].items():
            for v in VARIANTS:
                for k, m, c in zip(res["sample_counts"], r["samples"][v]["mean"], r["samples"][v]["ci95"]):
                    w.writerow([name, "samples", v, k, m, c, res["windows"]])
                o = r["objects"][v]
                for x, m, c, n in zip(o["counts"], o["mean"], o["ci95"], o["windows"]):
                    w.writerow([name, "objects", v, x, m, c, n])
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    ks = np.array(res["sample_counts"])
    n_lines = len(res["models"]) * len(VARIANTS)
    for i, (name, r) in enumerate(res["models"].items()):
        for j, v in enumerate(VARIANTS):
            label, style = f"{name} ({v})", "-" if v == "binary" else "--"
            m, c = np.array(r["samples"][v]["mean"]), np.nan_to_num(np.array(r["samples"][v]["ci95"]))
            line, = left.plot(ks, m, style, marker="o", ms=3, label=label)
            left.fill_between(ks, m - c, m + c, alpha=0.2, color=line.get_color())
            o = r["objects"][v]
            shift = 0.3 * ((i * len(VARIANTS) + j) / max(n_lines - 1, 1) - 0.5)   # keep error bars apart
            right.errorbar(np.array(o["counts"]) + shift, o["mean"], yerr=np.nan_to_num(np.array(o["ci95"])),
                           fmt="o" + style, ms=3, capsize=3, color=line.get_color(), label=label)
    top = max(max(r["samples"][v]["mean"]) for r in res["models"].values() for v in VARIANTS)
    if top > 0.2 * res["uniform_entropy"]:           # else the line would squash the curves: say it in the title
        left.axhline(res["uniform_entropy"], color="k", lw=1, ls=":", label="uniform map (ln 2)")
    left.set_xscale("log", base=2)
    left.set_xticks(ks, [str(k) for k in ks])
    counts = sorted({c for r in res["models"].values() for v in VARIANTS for c in r["objects"][v]["counts"]})
    if counts:
        right.set_xticks(counts)
        right.set_xlim(counts[0] - 0.6, counts[-1] + 0.6)
    left.set_xlabel("number of samples")
    right.set_xlabel("number of objects (ground truth)")
    left_title = "entropy vs samples" + ("" if top > 0.2 * res["uniform_entropy"] else
                                         f" (uniform map: ln 2 = {res['uniform_entropy']:.3f}, off the scale)")
    for ax, title in ((left, left_title), (right, f"entropy vs objects, {res['max_samples']} samples")):
        ax.set_ylabel("entropy (nats)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    left.legend(fontsize=7)
    fig.suptitle(f"{Path(res['data']).name}: {res['windows']} windows, step {res['horizon']}")
    fig.tight_layout()
    fig.savefig(out / "entropy.png", dpi=110)
    plt.close(fig)
    return [out / "entropy.json", out / "entropy.csv", out / "entropy.png"]


def entropy_table(res: dict) -> list[str]:
    """A few lines for the terminal: entropy at each sample count, and per object count."""
    lines = [f"{res['windows']} windows of {res['data']} ({res['split']}), step {res['horizon']}, "
             f"uniform map {res['uniform_entropy']:.4f} nats"]
    lines.append(f"  {'model':>24} {'variant':>7}  " + " ".join(f"k={k:<6}" for k in res["sample_counts"]))
    for name, r in res["models"].items():
        for v in VARIANTS:
            lines.append(f"  {name:>24} {v:>7}  " + " ".join(f"{m:<8.4f}" for m in r["samples"][v]["mean"]))
    for name, r in res["models"].items():
        for v in VARIANTS:
            o = r["objects"][v]
            cells = "  ".join(f"{c}: {m:.4f} (n={n})" for c, m, n in zip(o["counts"], o["mean"], o["windows"]))
            lines.append(f"  {name:>24} {v:>7}  objects  {cells or '(no count with >= %d windows)' % MIN_BIN}")
    return lines
