"""Write the issue-11 evaluations into a model card's ``evaluation`` block (the shipped cards' format):

    python docs/experiments/card_add_evaluation.py models/sogmp_pp.json \
        mines_exp1_replay=DIR lobby48=DIR:sogmp++:skip heldout_indoor_rplidar=DIR:sogmp++:skip

KEY=DIR is a `sogmp replay` output (its model and the trivial predictors); KEY=DIR:MODEL a `sogmp eval` output
(MODEL and last-frame). Per-step means of WMSE, SSIM and OSPA, rounded as in the shipped cards; the run's
settings (bag or data, samples, horizon, windows) come from its metrics.json. ``--like CARD`` (first) also copies
that card's hand-written ``architecture`` block (parameter counts against the paper and the authors' code) into a
card that lacks it, as a freshly exported one does.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path


def means(entry: dict) -> dict:
    return {m: [round(v, 6) for v in (entry[m]["mean"] if isinstance(entry[m], dict) else entry[m])]
            for m in ("wmse", "ssim", "ospa")}


def block(spec: str) -> tuple[str, dict]:
    key, _, where = spec.partition("=")
    path, _, model = where.partition(":")
    d = json.loads((Path(path) / "metrics.json").read_text())
    if not model:          # replay
        ph = d["per_horizon"]
        out = {"kind": "replay", "bag": d["bag"], "samples": d["samples"], "horizon": d["horizon"],
               "every": d["every"], "predictions": d["predictions"], "command_out": path}
        out.update({name: means(ph[name]) for name in ("model", "last-frame", "local-map", "last-or-map") if name in ph})
        return key, out
    out = {"kind": "eval", "data": d["data"], "split": d["split"], "windows": d["windows"], "samples": d["samples"],
           "horizons": d["horizons"], "command_out": path}
    out.update({name: means(d["models"][name]) for name in (model, "last-frame")})
    return key, out


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__)
        return 2
    like = None
    if argv[0] == "--like":
        like, argv = json.loads(Path(argv[1]).read_text()), argv[2:]
    card_path = Path(argv[0])
    card = json.loads(card_path.read_text())
    if like is not None and "architecture" in like and "architecture" not in card:
        card = {"architecture": like["architecture"], **card}
    card["evaluation"] = dict(block(s) for s in argv[1:])
    card_path.write_text(json.dumps(card, indent=2) + "\n")
    print(f"{card_path}: evaluation {', '.join(card['evaluation'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
