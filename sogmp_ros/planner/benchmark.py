"""Navigation benchmark: several methods x crowd densities on the same seeded trials (paper Table 2).

The paper's Table 2 (``sogmp sim --navigate``, see navigate.py for one trial)::

    sogmp sim --navigate --methods dwa dwa_p dwa_pu dwa_p:last-frame dwa_pu:student \\
        --densities 35 45 --trials 100 --workers 2 --seed 0 --json docs/nav/table2.json

Methods (``--methods M [M ...]``): a costmap mode ``dwa``, ``dwa_p`` or ``dwa_pu`` (the predictor
is ``--model`` or the packaged sogmp model, as with ``--mode``), or ``MODE:PREDICTOR`` with
PREDICTOR one of ``last-frame`` (the compensated newest observed grid as the mean, std 0;
``local-map`` / ``last-or-map`` work too), ``oracle`` (the simulator's own future, planner/oracle.py:
what a perfect predictor would give), ``student`` (the packaged distilled student,
models/sogmp_student.pt), a packaged model name (``sogmp``, ``sogmp++``, ...) or a model file.
``--densities K [K ...]`` runs every method at each crowd size (``--peds K`` stays the one-density
form; ``--peds`` is also the data generator's flag and takes one value).

Paired trials: every (density, method) cell runs trials 0..N-1 of ``Simulation(seed=seed)``, so
trial k has the same start, goal and crowd in every method (at one density). ``--workers W`` plays
the trials in W spawned processes; each trial depends only on (seed, k), so the records are the
same for any W.

Statistics per cell: success rate with its 95 % Wilson score interval, collisions and timeouts
counted apart, mean time, path length and speed over the successful trials. Between two methods
on the same trials: the exact McNemar test (two-sided binomial test of the discordant pairs),
for dwa_pu vs dwa when both run and for every ``--mcnemar A B`` pair.

Output: a markdown table (rows density x method) and the McNemar lines on stdout; ``--json FILE``
writes the table, the tests and every per-trial record (method, density, trial, seed, outcome,
time, length, ...). The table is recomputed from records alone (:func:`table_rows`), so the records
of runs over other trials or densities can be concatenated and summarised again.
"""
from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from .costmap import MODES
from .navigate import NavigationConfig, TrialResult, TrialRunner, check_config, make_predictor

FORMAT = "sogmp_ros/nav_benchmark1"
PACKAGED_PREDICTORS = {"student": "sogmp_student"}   # short names; every packaged model type works too
DEFAULT_MCNEMAR = ("dwa_pu", "dwa")


# ------------------------------------------------------------------------------------------- methods
@dataclass(frozen=True)
class Method:
    label: str                            # as given: dwa_pu, dwa_p:last-frame, dwa_pu:student, ...
    mode: str
    trivial: str | None = None            # a trivial predictor name
    model_path: str | None = None         # None: the packaged sogmp model (random weights if absent)

    def config(self, base: NavigationConfig, num_peds: int | None) -> NavigationConfig:
        return replace(base, mode=self.mode, num_peds=num_peds, trivial=self.trivial, model_path=self.model_path)


def parse_method(text: str, default_model: str | None = None) -> Method:
    """``MODE`` or ``MODE:PREDICTOR`` -> Method; ValueError (one line) for an unknown mode or
    predictor, a predictor on ``dwa`` or a missing model file."""
    from ..core.pipeline import TRIVIAL_GRIDS
    from ..paths import MODEL_FILES, packaged_model
    from .oracle import ORACLES

    mode, colon, name = text.partition(":")
    names = ", ".join([*TRIVIAL_GRIDS, *ORACLES, *PACKAGED_PREDICTORS, *MODEL_FILES])
    if mode not in MODES:
        raise ValueError(f"unknown method {text!r}: expected {', '.join(MODES)} or MODE:PREDICTOR "
                         f"(PREDICTOR: {names} or a model file)")
    if not colon:
        return Method(text, mode, model_path=default_model if MODES[mode] else None)
    if not MODES[mode]:
        raise ValueError(f"method {text!r}: mode {mode} uses no predictor")
    if name in TRIVIAL_GRIDS or name in ORACLES:
        return Method(text, mode, trivial=name)
    model_type = PACKAGED_PREDICTORS.get(name, name)
    path = packaged_model(model_type) if model_type in MODEL_FILES else Path(name)
    if not path.is_file():
        why = f"packaged model {path} not found" if model_type in MODEL_FILES else "no such model file"
        raise ValueError(f"method {text!r}: unknown predictor {name!r} ({why}); expected {names} or a model file")
    return Method(text, mode, model_path=str(path))


def parse_methods(texts, default_model: str | None = None) -> list[Method]:
    methods = [parse_method(t, default_model) for t in texts]
    labels = [m.label for m in methods]
    dup = next((x for x in labels if labels.count(x) > 1), None)
    if dup is not None:
        raise ValueError(f"method {dup!r} given twice")
    return methods


# ---------------------------------------------------------------------------------------- statistics
def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion successes / n."""
    from scipy.stats import norm

    if n < 1:
        return (0.0, 1.0)
    z = float(norm.ppf(0.5 + confidence / 2))
    p, z2 = successes / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def mcnemar_exact(a_success, b_success) -> dict:
    """Exact McNemar test of paired outcomes (bool arrays, trial k of A with trial k of B): the
    two-sided binomial test (p = 1/2) of the discordant pairs; p = 1 when there are none.

    Also the paired difference of success rates d = (only_a - only_b) / n with its 95 % Wald interval,
    var(d) = ((only_a + only_b) / n - d^2) / n: what effect sizes the trials rule out."""
    from scipy.stats import binomtest

    a, b = np.asarray(a_success, bool), np.asarray(b_success, bool)
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    p = binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0
    n = max(int(a.size), 1)
    d = (only_a - only_b) / n
    half = 1.959964 * math.sqrt(max((only_a + only_b) / n - d * d, 0.0) / n)
    return {"pairs": int(a.size), "only_a": only_a, "only_b": only_b, "p_value": float(p),
            "difference": round(d, 4), "difference_ci95": [round(d - half, 4), round(d + half, 4)]}


def cell_row(records: list[dict]) -> dict:
    """One cell's per-trial records -> its table row (means over the successful trials)."""
    outcome = np.array([r["outcome"] for r in records])
    ok = outcome == "success"
    n, k = len(records), int(ok.sum())

    def mean(key):
        return round(float(np.mean([r[key] for r, s in zip(records, ok) if s])), 4) if k else None

    lo, hi = wilson_interval(k, n)
    # what the collisions hit (records before session 10 do not say: None)
    known = all("collided_with" in r for r in records)
    peds = sum(r["collided_with"] == "pedestrian" for r in records) if known else None
    return {"trials": n, "successes": k, "success_rate": round(k / n, 4) if n else None,
            "wilson_95": [round(lo, 4), round(hi, 4)],
            "collisions": int(np.sum(outcome == "collision")), "pedestrian_collisions": peds,
            "timeouts": int(np.sum(outcome == "timeout")),
            "time_s": mean("time"), "length_m": mean("length"), "speed_mps": mean("speed")}


def _cells(records: list[dict]) -> dict:
    """(density, method) -> that cell's records sorted by trial, in first-seen order."""
    cells: dict = {}
    for r in records:
        cells.setdefault((r["density"], r["method"]), []).append(r)
    return {key: sorted(rs, key=lambda r: r["trial"]) for key, rs in cells.items()}


def table_rows(records: list[dict]) -> list[dict]:
    """Per-trial records -> one row per (density, method), densities ascending, methods as given."""
    cells = _cells(records)
    keys = sorted(cells, key=lambda key: key[0])                  # stable: methods keep their order
    return [{"density": d, "method": m, **cell_row(cells[(d, m)])} for d, m in keys]


def mcnemar_tests(records: list[dict], pairs) -> list[dict]:
    """The exact McNemar test of each (A, B) pair at every density where both ran, on the trials
    both ran."""
    cells, out = _cells(records), []
    for d in sorted({d for d, _ in cells}):
        for a, b in pairs:
            if (d, a) not in cells or (d, b) not in cells:
                continue
            ra = {r["trial"]: r["outcome"] == "success" for r in cells[(d, a)]}
            rb = {r["trial"]: r["outcome"] == "success" for r in cells[(d, b)]}
            common = sorted(ra.keys() & rb.keys())
            test = mcnemar_exact([ra[k] for k in common], [rb[k] for k in common])
            out.append({"density": d, "a": a, "b": b, **test})
    return out


def default_pairs(labels, extra=()) -> list[tuple[str, str]]:
    """Every dwa_pu method (``dwa_pu`` or ``dwa_pu:PREDICTOR``) vs dwa when dwa runs, then the asked pairs
    (no repeats, in either order)."""
    pu, base = DEFAULT_MCNEMAR
    pairs = [(x, base) for x in labels if base in labels and x.split(":")[0] == pu]
    for a, b in extra:
        if (a, b) not in pairs and (b, a) not in pairs:
            pairs.append((a, b))
    return pairs


# ------------------------------------------------------------------------------------------- running
_WORKER_CELL: dict = {}


def _init_worker(threads: int) -> None:
    import torch

    torch.set_num_threads(threads)


def _play_one(job) -> tuple[int, TrialResult]:
    """Worker: trial k of a cell (its TrialRunner is built once per process and reused)."""
    cfg, planner_cfg, costmap_cfg, k = job
    key = repr((cfg, planner_cfg, costmap_cfg))
    cell = _WORKER_CELL.get(key)
    if cell is None:
        _WORKER_CELL.clear()
        cell = _WORKER_CELL[key] = TrialRunner(cfg, planner_cfg, costmap_cfg, log=lambda m: None)
    return cell.num_peds, cell.run(k)


def predictor_key(cfg: NavigationConfig):
    return (cfg.trivial, cfg.model_path) if MODES[cfg.mode] else None


def _play(jobs, workers: int, predictors: dict):
    """Yield (num_peds, TrialResult) of each job (cfg, planner_cfg, costmap_cfg, k) in order."""
    if workers <= 1 or len(jobs) <= 1:
        cell = None
        for cfg, planner_cfg, costmap_cfg, k in jobs:
            if cell is None or cell.cfg is not cfg:
                cell = TrialRunner(cfg, planner_cfg, costmap_cfg, predictor=predictors.get(predictor_key(cfg)))
            yield cell.num_peds, cell.run(k)
        return
    import multiprocessing as mp

    import torch

    workers = min(workers, len(jobs))
    threads = max(1, torch.get_num_threads() // workers)
    with mp.get_context("spawn").Pool(workers, initializer=_init_worker, initargs=(threads,)) as pool:
        yield from pool.imap(_play_one, jobs)


def load_predictors(cfgs, log=print) -> tuple[dict, dict]:
    """Each distinct predictor of the cells, loaded once (up front, so a bad model fails before any
    trial) -> (predictor_key -> predictor, predictor_key -> description)."""
    predictors, notes = {}, {}
    for cfg in cfgs:
        key = predictor_key(cfg)
        if key is not None and key not in predictors:
            predictors[key], notes[key] = make_predictor(cfg, log)
    return predictors, notes


def run_cells(cfgs, planner_cfg, costmap_cfg, workers: int = 1, progress: bool = False, log=print,
              desc: str = "navigate", labels=None) -> list[dict]:
    """Trials 0..trials-1 of every cell config -> per cell {"cfg", "peds", "model", "results"}.
    Model errors (ModelLoadError) and bad settings (ValueError) are raised before any trial runs."""
    for cfg in cfgs:
        check_config(cfg)
    predictors, notes = load_predictors(cfgs, log)
    jobs = [(cfg, planner_cfg, costmap_cfg, k) for cfg in cfgs for k in range(cfg.trials)]
    owner = [i for i, cfg in enumerate(cfgs) for _ in range(cfg.trials)]
    labels = labels or [cfg.mode for cfg in cfgs]
    cells = [{"cfg": cfg, "peds": None, "model": notes.get(predictor_key(cfg), "none (mode dwa)"), "results": []}
             for cfg in cfgs]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), desc=desc, unit="trial", dynamic_ncols=True, file=sys.stderr)
    for i, (peds, result) in zip(owner, _play(jobs, workers, predictors)):
        cells[i]["peds"] = peds
        cells[i]["results"].append(result)
        if bar is not None:
            done = cells[i]["results"]
            bar.update(1)
            bar.set_postfix(cell=f"{labels[i]}@{peds}", success=f"{sum(r.success for r in done)}/{len(done)}")
    if bar is not None:
        bar.close()
    return cells


def run_benchmark(methods: list[Method], densities, base: NavigationConfig, planner_cfg, costmap_cfg,
                  workers: int = 1, pairs=(), progress: bool = False, log=print) -> dict:
    """Every method at every density (None: the scenario's crowd) on trials 0..base.trials-1 ->
    {"table", "mcnemar", "per_trial", settings}."""
    grid = [(d, m) for d in densities for m in methods]
    cfgs = [m.config(base, d) for d, m in grid]
    cells = run_cells(cfgs, planner_cfg, costmap_cfg, workers, progress, log, labels=[m.label for _, m in grid])
    records = [{"method": m.label, "density": cell["peds"], "mode": m.mode, "seed": base.seed, **asdict(r)}
               for (_, m), cell in zip(grid, cells) for r in cell["results"]]
    predictors = {}
    for (_, m), cell in zip(grid, cells):
        predictors.setdefault(m.label, cell["model"])
    settings = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(base).items()
                if k not in ("mode", "num_peds", "trivial", "model_path")}
    return {
        "format": FORMAT, "scenario": base.scenario, "seed": base.seed, "trials": base.trials,
        "methods": [{"label": m.label, "mode": m.mode, "layers": ["observed", *MODES[m.mode]],
                     "predictor": predictors[m.label]} for m in methods],
        "densities": sorted({c["peds"] for c in cells}),
        "settings": settings, "planner": asdict(planner_cfg), "costmap": asdict(costmap_cfg),
        "table": table_rows(records),
        "mcnemar": mcnemar_tests(records, default_pairs([m.label for m in methods], pairs)),
        "per_trial": records,
    }


# -------------------------------------------------------------------------------------------- output
def format_table(bench: dict) -> str:
    """The benchmark's markdown table, then one line per McNemar test."""
    def f(x, spec=".2f"):
        return "n/a" if x is None else format(x, spec)

    def hits(r):   # "13" or "13 (12 ped)" when the records say what each collision hit
        peds = r.get("pedestrian_collisions")
        return f"{r['collisions']}" if peds is None else f"{r['collisions']} ({peds} ped)"

    lines = ["| peds | method | trials | success | 95 % Wilson CI | collisions | timeouts | time [s] | length [m] "
             "| speed [m/s] |", "|---:|---|---:|---:|---|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['density']} | {r['method']} | {r['trials']} | {f(r['success_rate'])} ({r['successes']}/"
              f"{r['trials']}) | [{f(r['wilson_95'][0])}, {f(r['wilson_95'][1])}] | {hits(r)} | "
              f"{r['timeouts']} | {f(r['time_s'])} | {f(r['length_m'])} | {f(r['speed_mps'])} |"
              for r in bench["table"]]
    lines += [f"McNemar exact, {t['density']} peds: {t['a']} vs {t['b']}: {t['pairs']} paired trials, "
              f"{t['only_a']} only {t['a']} succeeded, {t['only_b']} only {t['b']}; p = {t['p_value']:.4g}"
              + (f"; success difference {t['difference']:+.2f}, 95 % CI [{t['difference_ci95'][0]:+.2f}, "
                 f"{t['difference_ci95'][1]:+.2f}]" if "difference" in t else "")
              for t in bench["mcnemar"]]
    lines += [f"predictor {m['label']}: {m['predictor']}" for m in bench["methods"] if MODES[m["mode"]]]
    return "\n".join(lines)


def write_json(path: Path, doc: dict) -> None:
    """Write ``doc`` whole or not at all (a temporary file renamed into place)."""
    import json
    import os

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        tmp.write_text(json.dumps(doc, indent=1) + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
