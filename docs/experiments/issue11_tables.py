"""Issue-11 tables from `sogmp replay` / `sogmp eval` outputs: one markdown row per model, the trivial predictors
of the first source, bold where a model beats the compensated last frame (WMSE, OSPA lower; SSIM not lower), and
one line per issue target.

    python docs/experiments/issue11_tables.py replay "shipped generic=docs/eval/real/mines1_skip" "new=DIR" ...
    python docs/experiments/issue11_tables.py eval "shipped=docs/eval/lobby48_skip:sogmp++:skip" "new=DIR:sogmp++:skip" ...

A replay source is LABEL=DIR (its metrics.json's `model`); an eval source is LABEL=DIR:MODEL (a key of `models`).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

METRICS = ("wmse", "ssim", "ospa")
TRIVIAL = ("last-frame", "local-map", "last-or-map")


def load(kind: str, spec: str) -> tuple[str, dict, dict]:
    """(label, the model's metrics, every entry of the file) of one source."""
    label, _, where = spec.rpartition("=")   # the label may hold "=", a path does not
    if kind == "replay":
        d = json.loads((Path(where) / "metrics.json").read_text())["per_horizon"]
        return label, d["model"], d
    path, _, model = where.partition(":")
    d = json.loads((Path(path) / "metrics.json").read_text())["models"]
    return label, d[model], d


def mean(entry: dict, metric: str) -> list[float]:
    v = entry[metric]
    return v["mean"] if isinstance(v, dict) else v


def better(metric: str, value: float, last: float) -> bool:
    return value >= last if metric == "ssim" else value < last


def table(kind: str, specs: list[str], steps: list[int]) -> str:
    sources = [load(kind, s) for s in specs]
    first = sources[0][2]
    last = first["last-frame"]
    head = "| predictor | " + " | ".join(f"{m.upper()} h{k}" for m in METRICS for k in steps) + " |"
    lines = [head, "|" + "---|" * (1 + len(METRICS) * len(steps))]
    rows = [(label, entry, True) for label, entry, _ in sources]
    rows += [(name, first[name], False) for name in TRIVIAL if name in first]
    for label, entry, is_model in rows:
        cells = []
        for m in METRICS:
            vals, ref = mean(entry, m), mean(last, m)
            for k in steps:
                v = vals[k - 1]
                text = f"{v:.3f}" if m == "ssim" else f"{v:.2f}" if m == "ospa" else f"{v:.4f}"
                cells.append(f"**{text}**" if is_model and better(m, v, ref[k - 1]) else text)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def targets(kind: str, specs: list[str]) -> str:
    """The issue's targets for each model row: which steps meet them."""
    out = []
    for label, entry, d in (load(kind, s) for s in specs):
        last = d["last-frame"]
        n = len(mean(entry, "wmse"))
        goals = ({"wmse": range(1, 7), "ssim": range(1, 4)} if kind == "replay"
                 else {"wmse": [1], "ospa": range(2, n + 1), "ospa (h3..)": range(3, n + 1)})
        parts = []
        for name, ks in goals.items():
            m = name.split()[0]
            ok = [k for k in ks if better(m, mean(entry, m)[k - 1], mean(last, m)[k - 1])]
            miss = [k for k in ks if k not in ok]
            parts.append(f"{name}: {'met' if not miss else 'missed at h' + ','.join(map(str, miss))}")
        if kind == "eval":
            gain = 1 - mean(entry, "wmse")[0] / mean(last, "wmse")[0]
            parts.append(f"WMSE h1 {100 * gain:.1f} % below the last frame")
        else:   # the WMSE margins the text quotes: below the last frame, above max(last frame, m)
            w = mean(entry, "wmse")
            parts.append("WMSE below the last frame by " + " / ".join(
                f"{100 * (1 - a / b):.1f}" for a, b in zip(w, mean(last, "wmse"))) + " %")
            if "last-or-map" in d:
                parts.append("above last-or-map by " + " / ".join(
                    f"{100 * (a / b - 1):.1f}" for a, b in zip(w, mean(d["last-or-map"], "wmse"))) + " %")
        out.append(f"- {label}: " + "; ".join(parts))
    return "\n".join(out)


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] not in ("replay", "eval"):
        print(__doc__)
        return 2
    kind, specs = argv[0], argv[1:]
    steps = [1, 2, 3, 4, 5, 6] if kind == "replay" else [1, 2, 3, 6, 10]
    print(table(kind, specs, steps))
    print()
    print(targets(kind, specs))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
