"""Assemble docs/eval/* and docs/results.md from the evaluation runs of a training session.

    python docs/make_results.py --evals /work/notes/eval [--summary docs/results_summary.md]

Each model was evaluated in its own process (``sogmp eval ... --out EVALS/<set>_<model>``, commands
below); this merges runs of the same protocol (``sogmp eval --merge``), writes the tables with the
issue's target checks, and puts the per-horizon means into the model cards under ``models/``.
"""
from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from sogmp_ros.learn.evaluate import merge_results, write_outputs
from sogmp_ros.learn.report import eval_table, replay_table, target_checks

ROOT = Path(__file__).resolve().parents[1]
M = "--horizons 10"
LOBBY_W = 144          # windows of the lobby test split in the main table (the ablation: 48)
SETS = {  # docs/eval/<key>: (title, [(eval dir, command)])
    "lobby_test": (f"Simulated lobby, test split (10 held-out episodes), {LOBBY_W} windows, 32 samples", [
        ("lobby_sogmp", f"sogmp eval --data /work/data/lobby --split test --model models/sogmp.pt last-frame last-frame-nemc {M} --samples 32 --max-windows {LOBBY_W} --out EVALS/lobby_sogmp"),
        ("lobby_pp", f"sogmp eval --data /work/data/lobby --split test --model models/sogmp_pp.pt {M} --samples 32 --max-windows {LOBBY_W} --out EVALS/lobby_pp")]),
    "ablation_nemc": ("Ablation on the lobby test split: SOGMP vs SOGMP_NEMC, both after the same 1,500 steps, 48 windows, 32 samples", [
        ("abl_sogmp", f"sogmp eval --data /work/data/lobby --split test --model sogmp_1500.pt {M} --samples 32 --max-windows 48 --out EVALS/abl_sogmp"),
        ("abl_nemc", f"sogmp eval --data /work/data/lobby --split test --model models/sogmp_nemc.pt {M} --samples 32 --max-windows 48 --out EVALS/abl_nemc"),
        ("abl_trivial", f"sogmp eval --data /work/data/lobby --split test --model last-frame last-frame-nemc {M} --samples 32 --max-windows 48 --out EVALS/abl_trivial")]),
    "outdoor": ("Simulated outdoor plaza (Jackal profile, up to 2 m/s; never trained on), 24 windows, 16 samples", [
        ("outdoor_sogmp", f"sogmp eval --data /work/data/outdoor --split test --model models/sogmp.pt last-frame last-frame-nemc {M} --samples 16 --max-windows 24 --out EVALS/outdoor_sogmp"),
        ("outdoor_pp", f"sogmp eval --data /work/data/outdoor --split test --model models/sogmp_pp.pt {M} --samples 16 --max-windows 24 --out EVALS/outdoor_pp")]),
    "indoor": ("Simulated indoor corridors and hall (Spot profile, up to 1.6 m/s; never trained on), 24 windows, 16 samples", [
        ("indoor_sogmp", f"sogmp eval --data /work/data/indoor --split test --model models/sogmp.pt last-frame last-frame-nemc {M} --samples 16 --max-windows 24 --out EVALS/indoor_sogmp"),
        ("indoor_pp", f"sogmp eval --data /work/data/indoor --split test --model models/sogmp_pp.pt {M} --samples 16 --max-windows 24 --out EVALS/indoor_pp")]),
}
CARD_LABELS = {"sogmp": "sogmp:sogmp", "sogmp_pp": "sogmp++:sogmp_pp", "sogmp_nemc": "sogmp_nemc:sogmp_nemc"}


def build(evals: Path) -> dict:
    """Merge every set whose runs exist -> {key: metrics.json path}."""
    done = {}
    for key, (_, runs) in SETS.items():
        parts = [evals / d / "metrics.json" for d, _ in runs]
        have = [json.loads(p.read_text()) for p in parts if p.exists()]
        if not have:
            continue
        res = merge_results(have)
        write_outputs(res, ROOT / "docs" / "eval" / key)
        done[key] = ROOT / "docs" / "eval" / key / "metrics.json"
    return done


def update_cards(done: dict, evals: Path) -> None:
    for stem, label in CARD_LABELS.items():
        cp = ROOT / "models" / f"{stem}.json"
        if not cp.exists():
            continue
        card = json.loads(cp.read_text())
        ev = {}
        for key, p in done.items():
            r = json.loads(p.read_text())
            if label not in r["models"]:
                continue
            ev[key] = {"data": r["data"], "split": r["split"], "windows": r["windows"], "samples": r["samples"],
                       "frames": r["frames"],
                       **{m: [round(x, 4) for x in r["models"][label][m]["mean"]] for m in ("wmse", "ssim", "ospa")}}
            if "last-frame" in r["models"]:
                ev[key]["last_frame_wmse"] = [round(x, 4) for x in r["models"]["last-frame"]["wmse"]["mean"]]
                ev[key]["last_frame_ospa"] = [round(x, 4) for x in r["models"]["last-frame"]["ospa"]["mean"]]
        rp = evals / f"mines1_{stem}" / "metrics.json"
        if rp.exists():
            r = json.loads(rp.read_text())
            ev["real_mines_exp1_replay"] = {"bag": "mines_exp1.bag", "horizon": r["horizon"], "samples": r["samples"],
                                            "predictions": r["predictions"],
                                            **{m: r["per_horizon"]["model"][m]["mean"] for m in ("wmse", "ssim", "ospa")},
                                            "last_frame_wmse": r["per_horizon"]["last-frame"]["wmse"]["mean"]}
        card["evaluation"] = {"per_horizon_1_to_10": ev, "see": "docs/results.md (commands and CIs)"}
        cp.write_text(json.dumps(card, indent=2) + "\n")


def sections(done: dict, evals: Path) -> str:
    out = []
    for key, (title, runs) in SETS.items():
        if key not in done:
            out.append(f"## {title}\n\nNot run.\n")
            continue
        cmds = "\n".join(c for _, c in runs) + f"\nsogmp eval --merge {' '.join('EVALS/' + d for d, _ in runs)} --out docs/eval/{key}"
        out.append(f"## {title}\n\n```\n{cmds}\n```\n\n{eval_table(done[key])}\n\nAgainst the issue's targets:\n\n"
                   + "\n".join(f"- {c}" for c in target_checks(done[key]))
                   + f"\n\nAll horizons and the entropy: `docs/eval/{key}/metrics.csv`; plot: `docs/eval/{key}/metrics.png`.\n")
    reps = {lab: evals / f"mines1_{m}" / "metrics.json" for lab, m in (("SOGMP", "sogmp"), ("SOGMP++", "sogmp_pp"))}
    reps = {k: v for k, v in reps.items() if v.exists()}
    if reps:
        first = json.loads(next(iter(reps.values())).read_text())
        out.append(f"""## Real data: `mines_exp1.bag` (held out, nothing tuned on it)

A real indoor run (Hokuyo URG-04LX, 682 beams over 240 degrees, 5.6 m range, wheel odometry; see
`data/real/README.md`), replayed exactly as the node would see it:

```
sogmp replay data/real/mines_exp1.bag --scan-topic /scan --odom-topic /odom --model models/<sogmp|sogmp_pp>.pt --samples 8 --horizon 6 --every 10 --seed 0 --out DIR
```

{first['frames']} frames at 10 Hz, {first['full_buffers']} full buffers, a prediction on every 10th
({first['predictions']}); step k of each 6-step rollout (frame predicted for t + 6) against the bag's own
scan k frames later:

{replay_table(reps)}
""")
    return "\n".join(out)


def fill_card_fields(text: str) -> str:
    """``@VAL:<stem>@`` -> the validation loss in ``models/<stem>.json``, so that the hand-written
    head never disagrees with the shipped cards."""
    def val(m):
        card = json.loads((ROOT / "models" / f"{m.group(1)}.json").read_text())
        return f"{card['validation']['loss']:.2f}"
    return re.sub(r"@VAL:(\w+)@", val, text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--evals", required=True, type=Path, help="directory holding the per-model eval runs")
    ap.add_argument("--head", type=Path, default=ROOT / "docs" / "results_head.md",
                    help="hand-written first part of results.md (models, training, protocol)")
    ap.add_argument("--tail", type=Path, default=ROOT / "docs" / "results_tail.md",
                    help="hand-written last part (reading of the numbers, what is missing)")
    a = ap.parse_args()
    done = build(a.evals)
    update_cards(done, a.evals)
    text = fill_card_fields(a.head.read_text()) + "\n" + sections(done, a.evals) + "\n" + a.tail.read_text()
    (ROOT / "docs" / "results.md").write_text(text)
    print("wrote docs/results.md;", ", ".join(done))


if __name__ == "__main__":
    main()
