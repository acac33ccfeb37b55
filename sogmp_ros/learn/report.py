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
    """paths: {label: metrics.json of a replay}; rows: each model plus the trivial predictors once."""
    rows, first = [], None
    for label, p in paths.items():
        res = json.loads(Path(p).read_text())
        first = first or res
        rows.append((label, res["per_horizon"]["model"]))
    for name, label in (("last-frame", "last-frame (compensated)"), ("local-map", "local map m (binarised)"),
                        ("last-or-map", "max(last frame, m)")):
        if name in first["per_horizon"]:
            rows.append((label, first["per_horizon"][name]))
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


def target_checks(path) -> list[str]:
    """The issue's targets on one eval: models vs the compensated last frame, SOGMP++ vs SOGMP."""
    res = json.loads(Path(path).read_text())
    ms = res["models"]
    base = ms.get("last-frame")
    names = [n for n in ms if n not in ("last-frame", "last-frame-nemc", "local-map", "last-or-map")]
    out = []
    H = res["horizons"]
    for n in names if base is not None else ():     # a table without the trivial predictors: skip
        w = [h + 1 for h in range(H) if ms[n]["wmse"]["mean"][h] < base["wmse"]["mean"][h]]
        o = [h + 1 for h in range(2, H) if ms[n]["ospa"]["mean"][h] < base["ospa"]["mean"][h]]
        out.append(f"{n}: WMSE below last-frame at {len(w)}/{H} horizons {w}; OSPA below at {len(o)}/{H - 2} of h3..h{H} {o}")
    pp = next((n for n in names if n.startswith("sogmp++")), None)
    s = next((n for n in names if n.startswith("sogmp:")), None)
    if pp and s:
        hs = [h + 1 for h in range(5, H) if ms[pp]["ssim"]["mean"][h] >= ms[s]["ssim"]["mean"][h]]
        out.append(f"SOGMP++ SSIM >= SOGMP at {len(hs)}/{H - 5} of h6..h{H} {hs}")
    ne = next((n for n in names if n.startswith("sogmp_nemc")), None)
    if ne and s:                       # the ablation: ego-motion compensation helps
        better = {m: [h + 1 for h in range(H) if (ms[s][m]["mean"][h] > ms[ne][m]["mean"][h]) == (m == "ssim")
                      and ms[s][m]["mean"][h] != ms[ne][m]["mean"][h]] for m in ("wmse", "ssim", "ospa")}
        out.append("SOGMP better than SOGMP_NEMC: " + "; ".join(
            f"{m.upper()} at {len(v)}/{H} horizons" for m, v in better.items()))
    return out


if __name__ == "__main__":
    for a in sys.argv[1:]:
        print(eval_table(a))
