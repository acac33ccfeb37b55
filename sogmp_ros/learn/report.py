"""Markdown tables from ``sogmp eval`` / ``sogmp replay`` metrics.json files (for docs/results.md)."""
from __future__ import annotations

import json
import sys
from pathlib import Path


def eval_table(path, metrics=("wmse", "ssim", "ospa"), horizons=(1, 3, 6, 10)) -> str:
    res = json.loads(Path(path).read_text())
    hs = [h for h in horizons if h <= res["horizons"]]
    head = "| model | " + " | ".join(f"{m.upper()} h{h}" for m in metrics for h in hs) + " |"
    lines = [head, "|" + "---|" * (1 + len(metrics) * len(hs))]
    for name, ms in res["models"].items():
        cells = []
        for m in metrics:
            for h in hs:
                mean, ci = ms[m]["mean"][h - 1], ms[m]["ci95"][h - 1]
                fmt = ".2f" if m == "ospa" else ".4f" if m == "wmse" else ".3f"
                cells.append(f"{mean:{fmt}} ± {ci:{fmt}}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def replay_table(paths: dict, metrics=("wmse", "ssim", "ospa")) -> str:
    """paths: {label: metrics.json of a replay}; rows: each model plus the last-frame predictor once."""
    rows, first = [], None
    for label, p in paths.items():
        res = json.loads(Path(p).read_text())
        first = first or res
        rows.append((label, res["per_horizon"]["model"]))
    rows.append(("last-frame (compensated)", first["per_horizon"]["last-frame"]))
    H = first["horizon"]
    head = "| predictor | " + " | ".join(f"{m.upper()} h{h}" for m in metrics for h in range(1, H + 1)) + " |"
    lines = [head, "|" + "---|" * (1 + len(metrics) * H)]
    for label, ph in rows:
        cells = []
        for m in metrics:
            fmt = ".2f" if m == "ospa" else ".4f" if m == "wmse" else ".3f"
            cells += ["–" if v is None else f"{v:{fmt}}" for v in ph[m]["mean"]]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    for a in sys.argv[1:]:
        print(eval_table(a))
