"""Evaluation per prediction horizon (paper section 3.1, appendix B.1): WMSE, SSIM, OSPA, entropy.

For every test window (10 observed frames + H future frames of one episode) each predictor
predicts through the shared pipeline, in one of two ways (``frames``):

- ``shared`` (default): compensate into the frame predicted for t + H, roll out H steps with S
  samples; the sample mean of step h is scored against the scan at t + h with its own odometry pose
  put into that frame (``Predictor.targets``). One rollout per window: H steps of work.
- ``per-horizon``: for each h separately, compensate into the frame predicted for t + h and roll out
  h steps, exactly the node's job at horizon h. H (H + 1) / 2 steps of work (5.5x for H = 10).

For the uncompensated SOGMP_NEMC pipeline every scan, and the ground truth, stays in its own robot
frame.

Conventions: metrics are computed on the sample-mean grid (the product the node publishes);
values are averaged over test windows with a 95 % Student-t confidence interval over windows
(``metrics.mean_ci95``). Trivial predictors: ``last-frame`` (the newest observed grid compensated
into the future frame), ``last-frame-nemc`` (the newest grid left in its own frame), ``local-map``
(the SOGMP++ local static map m, binarised as the model sees it: is the static structure alone
enough?) and ``last-or-map`` (the cell-wise max of the last frame and m).

Provenance: ``model_files`` in the result maps each model's name to the sha256 of the file it was loaded
from. A resumed run and the merges refuse a model whose file changed (session 25: a shard had loaded the
previous ``models/deeptracking.pt`` under the same name).
"""
from __future__ import annotations

import csv
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..core import metrics as M
from ..core.models import SOGMP, ModelConfig, load_model
from ..core.pipeline import Predictor, seeded_generator, trivial_grid
from ..data.dataset import WindowIndex, load_dataset
from ..core.scan import ScanLayout
from ..paths import resolve_model_path

OBSERVED = 10
TRIVIAL = {"last-frame": "sogmp", "last-frame-nemc": "sogmp_nemc", "local-map": "sogmp++", "last-or-map": "sogmp++"}
METRICS = ("wmse", "ssim", "ospa", "entropy", "targets", "targets_true")
# targets / targets_true: clusters (OSPA's objects) in the predicted mean / the true map, per window


def trivial_prediction(name: str, obs) -> torch.Tensor:
    """The grid [B, X, Y] a trivial predictor ``name`` (TRIVIAL) predicts for every horizon."""
    return trivial_grid(name, obs.grids[:, -1], obs.local_map)   # last-frame-nemc: its own frame


@dataclass
class Contender:
    name: str
    predictor: Predictor
    trivial: bool
    file_sha256: str | None = None       # of the model file (None: a trivial predictor)


def resolve(name_or_path: str, device="cpu", precision="fp32", engine="torch") -> Contender:
    """A model file, a packaged model name (sogmp, sogmp++), or a trivial predictor name.
    ``engine`` runs a model's rollouts (core/engines.py); trivial predictors never roll out."""
    if name_or_path in TRIVIAL:
        model = SOGMP(ModelConfig(model_type=TRIVIAL[name_or_path]))  # only its pipeline flags are used
        return Contender(name_or_path, Predictor(model, device=device, precision=precision), True)
    path = resolve_model_path(name_or_path)
    model, card = load_model(path, device=device)
    label = name_or_path if name_or_path in ("sogmp", "sogmp++") else f"{model.cfg.model_type}:{path.stem}"
    return Contender(label, Predictor(model, device=device, precision=precision, engine=engine), False,
                     hashlib.sha256(Path(path).read_bytes()).hexdigest())


def select_windows(data, split: str, length: int, max_windows: int = 0, name="dataset"):
    """The windows of ``length`` frames an evaluation scores -> (WindowIndex, positions): those of ``split``
    (every window when the dataset has no such split), ``max_windows`` of them evenly spread (deterministic;
    0: all). ValueError when there is none."""
    try:
        win = WindowIndex(data, split=split, length=length)
    except ValueError:
        win = WindowIndex(data, split=None, length=length)
    if len(win) == 0:                     # e.g. a dataset without that split: use every window
        win = WindowIndex(data, split=None, length=length)
    if len(win) == 0:
        raise ValueError(f"{name}: no window of {length} frames")
    idx = np.arange(len(win))
    if max_windows and len(idx) > max_windows:   # evenly spread over the split, deterministic
        idx = np.linspace(0, len(win) - 1, max_windows).round().astype(np.int64)
    return win, idx


def evaluate(data_dir, models: list[str], horizons: int = 10, samples: int = 32, split: str = "test",
             max_windows: int = 0, batch: int = 8, seed: int = 0, device: str = "cpu", precision: str = "fp32",
             progress: bool = True, frames: str = "shared", engine: str = "torch", shard: tuple[int, int] = (0, 1),
             state_path=None) -> dict:
    """-> {"windows": n, "models": {name: {metric: {"mean": [H], "ci95": [H]}}}, "calibration": ...} and, under
    the key ``"_per_window"``, the per-window values (what ``write_outputs`` keeps in per_window.npz).

    Work is cut into chunks of ``batch`` windows, each with its own seeded noise, so any subset of chunks gives
    the values the whole run gives for them: ``shard = (k, n)`` evaluates chunks k, k + n, k + 2n, ... (merge the
    n shards with :func:`merge_shards`), and ``state_path`` (an .npz) keeps the finished chunks after each one,
    so a run that stopped resumes where it was when started again with the same arguments."""
    from tqdm import tqdm
    data = load_dataset(data_dir)
    k_shard, n_shards = shard
    if not 0 <= k_shard < n_shards:
        raise ValueError(f"shard {k_shard}/{n_shards}: need 0 <= K < N")
    win, idx = select_windows(data, split, OBSERVED + horizons, max_windows, data_dir)
    layout = ScanLayout.from_meta(data.meta)
    contenders = [resolve(m, device, precision, engine) for m in models]
    out = {"data": str(data_dir), "split": split, "windows": int(len(idx)), "horizons": horizons,
           "samples": samples, "seed": seed, "frames": frames, "batch": batch,
           "model_files": {c.name: c.file_sha256 for c in contenders if not c.trivial}, "models": {}}
    starts = list(range(0, len(idx), batch))[k_shard::n_shards]          # this shard's chunks
    key = json.dumps({**{k: out[k] for k in (*PROTOCOL_KEYS, "batch")}, "models": list(models),
                      "precision": precision, "engine": engine, "shard": list(shard),
                      "model_files": out["model_files"]}, sort_keys=True)
    values = {c.name: {k: np.full((len(idx), horizons), np.nan) for k in METRICS} for c in contenders}
    # reliability of the published std, per horizon (shared frames, models only): M.std_calibration sums
    calib = {c.name: [None] * horizons for c in contenders if not c.trivial and frames == "shared"}
    done = _load_state(state_path, key, values, calib)
    todo = [s for s in starts if s not in done]
    bar = tqdm(total=len(starts) * len(contenders), initial=(len(starts) - len(todo)) * len(contenders),
               disable=not progress, desc="eval", unit="chunk")
    for s in todo:
        chunk = idx[s:s + batch]
        b = {k: torch.from_numpy(v) for k, v in win.batch(chunk).items()}
        for c in contenders:
            pairs = _score_pairs(c, b, layout, horizons, samples, seed, s, frames, calib.get(c.name))
            for h, mean, truth in pairs:
                v = values[c.name]
                v["wmse"][s:s + len(chunk), h - 1] = M.wmse(mean, truth).numpy()
                v["ssim"][s:s + len(chunk), h - 1] = M.ssim(mean, truth).numpy()
                o, n_p, n_t = M.ospa(mean, truth, return_counts=True)
                v["ospa"][s:s + len(chunk), h - 1] = o
                v["targets"][s:s + len(chunk), h - 1] = n_p
                v["targets_true"][s:s + len(chunk), h - 1] = n_t
                v["entropy"][s:s + len(chunk), h - 1] = M.entropy(mean).numpy()
            bar.update(1)
        done.add(s)
        _save_state(state_path, key, values, calib, done)
    bar.close()
    mine = np.concatenate([np.arange(s, min(s + batch, len(idx))) for s in starts]) if starts else np.zeros(0, int)
    if n_shards > 1:
        out["shard"] = [k_shard, n_shards]
    return summarize(out, {n: {k: a[mine] for k, a in v.items()} for n, v in values.items()}, calib, mine)


def _score_pairs(c: Contender, b, layout, horizons, samples, seed, s, frames, calib):
    """One chunk, one contender -> [(h, mean [B,X,Y], truth [B,X,Y])] for h = 1..H (module docstring);
    adds the std reliability sums of each step to ``calib`` (a list per horizon) when given."""
    obs_s, obs_p, obs_v = b["scans"][:, :OBSERVED], b["poses"][:, :OBSERVED], b["velocities"][:, :OBSERVED]
    if frames == "shared":
        # one rollout to the last horizon, in the frame predicted for t + H; step k is scored
        # against the scan at t + k put into that frame
        obs = c.predictor.observe(obs_s, layout, obs_p, obs_v, horizon=horizons)
        truth = c.predictor.targets(b["scans"][:, OBSERVED:], layout, b["poses"][:, OBSERVED:],
                                    obs.reference).float().cpu()                    # [B, H, X, Y]
        if c.trivial:
            means = trivial_prediction(c.name, obs)[:, None].expand(-1, horizons, -1, -1)
        else:
            g = seeded_generator(seed, s)
            means, stds = c.predictor.rollout_stats(obs, horizons, samples, generator=g, return_steps=True)
            for h in range(horizons):
                part = M.std_calibration(means[:, h].float().cpu(), stds[:, h].float().cpu(), truth[:, h])
                calib[h] = part if calib[h] is None else {k: calib[h][k] + v for k, v in part.items()}
        return [(h, means[:, h - 1].float().cpu(), truth[:, h - 1]) for h in range(1, horizons + 1)]
    pairs = []
    for h in range(1, horizons + 1):
        obs = c.predictor.observe(obs_s, layout, obs_p, obs_v, horizon=h)
        truth = c.predictor.targets(b["scans"][:, OBSERVED + h - 1:OBSERVED + h], layout,
                                    b["poses"][:, OBSERVED + h - 1:OBSERVED + h], obs.reference)[:, 0]
        if c.trivial:
            mean = trivial_prediction(c.name, obs)
        else:
            g = seeded_generator(seed, s * 1000 + h)       # same draws for every model
            mean = c.predictor.rollout_stats(obs, h, samples, generator=g)[0]
        pairs.append((h, mean.float().cpu(), truth.float().cpu()))
    return pairs


def summarize(meta: dict, values: dict, calib: dict, positions) -> dict:
    """Per-window values {model: {metric: [N, H]}} of the windows at ``positions`` (of the protocol's list)
    -> ``meta`` + per-model means and 95 % CIs + the calibration table, with the raw values under
    ``"_per_window"`` (positions, values, calibration sums) for ``write_outputs`` and :func:`merge_shards`."""
    out = dict(meta, models={})
    for name, v in values.items():
        out["models"][name] = {}
        for k, arr in v.items():
            mean, ci = M.mean_ci95(arr, axis=0)
            out["models"][name][k] = {"mean": [round(float(x), 6) for x in mean],
                                      "ci95": [round(float(x), 6) for x in ci]}
    calib = {n: per_h for n, per_h in calib.items() if any(a is not None for a in per_h)}
    if calib:
        out["calibration"] = {name: calibration_table(per_h) for name, per_h in calib.items()}
    out["_per_window"] = {"positions": np.asarray(positions), "values": values, "calib": calib}
    return out


def _state_arrays(values, calib, done) -> dict:
    a = {"done": np.array(sorted(done), dtype=np.int64)}
    for n, v in values.items():
        a.update({f"v|{n}|{k}": arr for k, arr in v.items()})
    for n, per_h in calib.items():
        for h, acc in enumerate(per_h):
            if acc is not None:
                a.update({f"c|{n}|{h}|{k}": arr for k, arr in acc.items()})
    return a


def _save_state(path, key, values, calib, done) -> None:
    if not path:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, key=key, **_state_arrays(values, calib, done))
    tmp.replace(path)                                      # atomic: a stop mid-write keeps the last state


def _load_state(path, key, values, calib) -> set:
    """Fill ``values`` / ``calib`` from a state file written by the same protocol -> chunk starts done."""
    if not path or not Path(path).is_file():
        return set()
    z = np.load(path)
    if str(z["key"]) != key:
        raise ValueError(f"{path}: an evaluation state of other settings; delete it or use another --out")
    for f in z.files:
        kind, *rest = f.split("|")
        if kind == "v":
            values[rest[0]][rest[1]][...] = z[f]
        elif kind == "c":
            n, h, k = rest
            calib[n][int(h)] = calib[n][int(h)] or {}
            calib[n][int(h)][k] = z[f]
    return set(int(s) for s in z["done"])


def load_per_window(out_dir) -> dict:
    """metrics.json + per_window.npz of an evaluation directory -> the result with ``"_per_window"``."""
    out_dir = Path(out_dir)
    res = json.loads((out_dir / "metrics.json").read_text())
    z = np.load(out_dir / "per_window.npz")
    values, calib = {}, {}
    for f in z.files:
        kind, *rest = f.split("|")
        if kind == "v":
            values.setdefault(rest[0], {})[rest[1]] = z[f]
        elif kind == "c":
            n, h, k = rest
            per_h = calib.setdefault(n, [None] * res["horizons"])
            per_h[int(h)] = per_h[int(h)] or {}
            per_h[int(h)][k] = z[f]
    res["_per_window"] = {"positions": z["positions"], "values": values, "calib": calib}
    return res


def merged_model_files(results: list[dict]) -> dict:
    """The ``model_files`` of several results, joined -> {name: sha256}; ValueError when a model name was loaded
    from different files. Results from before session 25 have none and add nothing."""
    files = {}
    for r in results:
        for name, sha in (r.get("model_files") or {}).items():
            if files.setdefault(name, sha) != sha:
                raise ValueError(f"model {name!r} was loaded from different files (sha256 {files[name][:12]} vs "
                                 f"{sha[:12]}): evaluate it again from one file")
    return files


def merge_shards(results: list[dict]) -> dict:
    """The shards k = 0..n-1 of one evaluation (results with ``"_per_window"``, see ``load_per_window``) -> the
    result the unsharded run gives: the same protocol and models, every shard once, else ValueError."""
    shards = sorted(results, key=lambda r: r.get("shard", [0, 1])[0])
    n = shards[0].get("shard", [0, 1])[1]
    if sorted(r.get("shard", [0, 1])[0] for r in shards) != list(range(n)) or any(
            r.get("shard", [0, 1])[1] != n for r in shards):
        raise ValueError(f"need each of the {n} shards exactly once, got "
                         + ", ".join(str(r.get("shard", "unsharded")) for r in shards))
    meta = {k: v for k, v in shards[0].items() if k not in ("models", "calibration", "_per_window", "shard")}
    meta["model_files"] = merged_model_files(shards)
    for r in shards[1:]:
        diff = [k for k in (*PROTOCOL_KEYS, "batch") if r.get(k) != meta.get(k)]
        if diff or list(r["models"]) != list(shards[0]["models"]):
            raise ValueError("cannot merge shards of different evaluations: " + (", ".join(diff) or "models"))
    pos = np.concatenate([r["_per_window"]["positions"] for r in shards])
    order = np.argsort(pos, kind="stable")
    values = {name: {k: np.concatenate([r["_per_window"]["values"][name][k] for r in shards])[order]
                     for k in shards[0]["_per_window"]["values"][name]} for name in shards[0]["models"]}
    calib = {}
    for name in shards[0]["_per_window"]["calib"]:
        per = [r["_per_window"]["calib"][name] for r in shards]
        calib[name] = [None if all(p[h] is None for p in per) else
                       {k: sum(p[h][k] for p in per if p[h] is not None) for k in next(p[h] for p in per if p[h] is not None)}
                       for h in range(meta["horizons"])]
    return summarize(meta, values, calib, pos[order])


def calibration_table(per_horizon: list[dict]) -> dict:
    """Summed ``M.std_calibration`` per horizon -> {"std_bins": edges, "horizons": {h: per-bin count,
    mean |error|, Brier, occupied rate}, "spearman_bins": rank correlation of bin order and error}."""
    from scipy.stats import spearmanr
    out = {"std_bins": [float(x) for x in M.STD_BINS], "horizons": {}}
    for h, acc in enumerate(per_horizon, start=1):
        if acc is None:
            continue
        n = acc["count"]
        ok = n > 0
        mae = np.where(ok, acc["abs_err"] / np.maximum(n, 1), np.nan)
        rows = {"count": [int(x) for x in n], "mae": [round(float(x), 5) for x in mae],
                "brier": [round(float(x), 5) for x in np.where(ok, acc["sq_err"] / np.maximum(n, 1), np.nan)],
                "occupied_rate": [round(float(x), 5) for x in np.where(ok, acc["occupied"] / np.maximum(n, 1), np.nan)],
                "brier_all": round(float(acc["sq_err"].sum() / max(n.sum(), 1)), 6)}
        if ok.sum() >= 3:
            rows["spearman_std_vs_error"] = round(float(spearmanr(np.arange(ok.sum()), mae[ok]).statistic), 3)
        out["horizons"][str(h)] = rows
    return out


PROTOCOL_KEYS = ("data", "split", "windows", "horizons", "samples", "seed", "frames")


def merge_results(results: list[dict]) -> dict:
    """One table from evaluations run separately (e.g. one process per model) under the same
    protocol: the same dataset, split, windows, horizons, samples, seed and frames, else ValueError."""
    if not results:
        raise ValueError("nothing to merge")
    out = {k: results[0].get(k) for k in PROTOCOL_KEYS}
    out["model_files"] = merged_model_files(results)
    out["models"] = {}
    for r in results:
        diff = [k for k in PROTOCOL_KEYS if r.get(k) != out[k]]
        if diff:
            raise ValueError("cannot merge evaluations with different " + ", ".join(
                f"{k} ({out[k]!r} vs {r.get(k)!r})" for k in diff))
        for name, ms in r["models"].items():
            if name in out["models"] and ms != out["models"][name]:
                raise ValueError(f"model {name!r} appears twice with different results")
            out["models"][name] = ms
        if r.get("calibration"):
            out.setdefault("calibration", {}).update(r["calibration"])
    return out


def merge_models(results: list[dict]) -> dict:
    """:func:`merge_results` with the per-window values (results with ``"_per_window"``, see
    ``load_per_window``): evaluations of other models over the same protocol and the same windows -> one result
    whose per_window.npz holds every model, so that paired tests (``docs/experiments/fig3_claims.py``) can
    compare a model run later with the ones run before. A predictor in several runs must have the same values."""
    merged = merge_results(results)               # the protocol check and the duplicate check of the means
    meta = {k: v for k, v in results[0].items() if k not in ("models", "calibration", "_per_window", "shard")}
    meta["model_files"] = merged["model_files"]
    pos = results[0]["_per_window"]["positions"]
    values, calib = {}, {}
    for r in results:
        raw = r["_per_window"]
        if not np.array_equal(raw["positions"], pos):
            raise ValueError("cannot merge evaluations of different windows (per_window.npz positions differ)")
        for name, v in raw["values"].items():
            if name in values and any(not np.array_equal(values[name][k], v[k], equal_nan=True) for k in v):
                raise ValueError(f"model {name!r} appears twice with different per-window values")
            values[name] = v
        calib.update(raw["calib"])
    return summarize(meta, {n: values[n] for n in merged["models"]}, calib, pos)


def write_outputs(result: dict, out_dir) -> list[Path]:
    """metrics.json, metrics.csv (model, metric, horizon, mean, ci95) and a Fig. 3-like PNG."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    raw = result.get("_per_window")
    result = {k: v for k, v in result.items() if k != "_per_window"}
    (out / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    files = [out / "metrics.json", out / "metrics.csv"]
    if raw is not None:                            # per-window values: what merging shards needs
        np.savez_compressed(out / "per_window.npz", positions=raw["positions"],
                            **_state_arrays(raw["values"], raw["calib"], ()))
        files.append(out / "per_window.npz")
    with (out / "metrics.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["model", "metric", "horizon", "mean", "ci95"])
        for name, ms in result["models"].items():
            for k, d in ms.items():
                for h, (m, c) in enumerate(zip(d["mean"], d["ci95"]), start=1):
                    w.writerow([name, k, h, m, c])
    if result.get("calibration"):                  # reliability of the published std, one row per bin
        with (out / "calibration.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["model", "horizon", "std_from", "std_to", "cells", "mean_abs_error", "brier", "occupied_rate"])
            for name, tab in result["calibration"].items():
                e = tab["std_bins"]
                for h, rows in tab["horizons"].items():
                    for b in range(len(e) - 1):
                        w.writerow([name, h, e[b], e[b + 1], rows["count"][b], rows["mae"][b], rows["brier"][b],
                                    rows["occupied_rate"][b]])
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    hs = np.arange(1, result["horizons"] + 1)
    for ax, k, title in zip(axes, ("wmse", "ssim", "ospa"), ("WMSE (lower is better)", "SSIM (higher is better)",
                                                              "OSPA, cells (lower is better)")):
        for name, ms in result["models"].items():
            m, c = np.array(ms[k]["mean"]), np.nan_to_num(np.array(ms[k]["ci95"]))
            ax.plot(hs, m, marker="o", ms=3, label=name)
            ax.fill_between(hs, m - c, m + c, alpha=0.2)
        ax.set_title(title)
        ax.set_xlabel("prediction step (x 0.1 s)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{Path(result['data']).name}: {result['windows']} windows, {result['samples']} samples")
    fig.tight_layout()
    png = out / "metrics.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return [*files, png]
