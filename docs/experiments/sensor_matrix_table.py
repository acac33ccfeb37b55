"""The table of deploy/cpu/sensor_matrix.sh: per sensor profile, the model against the compensated last frame.

    python docs/experiments/sensor_matrix_table.py docs/eval/sensor_matrix [MODEL_KEY]

One row per sensor directory (a `sogmp eval` output): WMSE / SSIM / OSPA of the model and of the last frame at
h1, h3 and h10 (model / last), and the horizons 1-10 at which the model is worse (WMSE, OSPA higher; SSIM lower).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

STEPS = (1, 3, 10)


def row(d: Path, key: str) -> str:
    m = json.loads((d / "metrics.json").read_text())["models"]
    model, last = m[key], m["last-frame"]
    cells = [d.name]
    for metric in ("wmse", "ssim", "ospa"):
        a, b = model[metric]["mean"], last[metric]["mean"]
        fmt = "{:.3f}" if metric != "ospa" else "{:.2f}"
        cells += [f"{fmt.format(a[h - 1])} / {fmt.format(b[h - 1])}" for h in STEPS]
        worse = [h + 1 for h in range(len(a)) if (a[h] < b[h] if metric == "ssim" else a[h] > b[h])]
        cells.append(",".join(map(str, worse)) or "none")
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str]) -> None:
    root, key = Path(argv[0]), (argv[1] if len(argv) > 1 else "sogmp++:sogmp_pp")
    head = ["sensor"]
    for metric in ("WMSE", "SSIM", "OSPA"):
        head += [f"{metric} h{h}" for h in STEPS] + [f"{metric} worse at"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for d in sorted(p for p in root.iterdir() if (p / "metrics.json").exists()):
        print(row(d, key))


if __name__ == "__main__":
    main(sys.argv[1:])
