"""Markdown rows of a Fig. 3 table, read from one `sogmp eval` directory's metrics.json (so no number is typed):
one row per model, WMSE / SSIM / OSPA means at the chosen horizons, the best value of each column in bold.

    python docs/experiments/fig3_table.py EVAL_DIR [--horizons 1 3 6 10] [--label NAME=TEXT ...]

--label gives a model's row a readable name (NAME as metrics.json spells it, e.g. sogmp:sogmp_1500); repeat it.
--readable names the rows of Fig. 3's models as docs/results.md does (READABLE below; --label overrides).
"""
import argparse
import json
from pathlib import Path

ap = argparse.ArgumentParser()
ap.add_argument("eval_dir")
ap.add_argument("--horizons", type=int, nargs="+", default=[1, 3, 6, 10])
ap.add_argument("--label", action="append", default=[], metavar="NAME=TEXT")
ap.add_argument("--readable", action="store_true")
READABLE = {"sogmp:sogmp_1500": "SOGMP (`sogmp_1500.pt`)", "sogmp++:sogmp_pp_2000": "SOGMP++ (`sogmp_pp_2000.pt`)",
            "sogmp_nemc:sogmp_nemc": "SOGMP_NEMC (`models/sogmp_nemc.pt`)",
            "deeptracking:deeptracking": "DeepTracking (`models/deeptracking.pt`)",
            "convlstm:convlstm_s27": "ConvLSTM (`convlstm_s27.pt`: session 7's command, retrained)",
            "convlstm:convlstm": "ConvLSTM (`convlstm.pt`)",
            "sogmp:sogmp_indoor": "SOGMP trained on this world (`sogmp_indoor.pt`)", "last-frame": "last frame", "local-map": "local map m",
            "last-or-map": "max(last frame, m)"}
a = ap.parse_args()
d = json.loads((Path(a.eval_dir) / "metrics.json").read_text())
models, hs = d["models"], a.horizons
labels = dict(x.split("=", 1) for x in a.label if "=" in x)
if len(labels) != len(a.label) or set(labels) - set(models):
    ap.error(f"--label takes NAME=TEXT with NAME one of {', '.join(models)}")
if a.readable:
    labels = {**{k: v for k, v in READABLE.items() if k in models}, **labels}
if max(hs) > d["horizons"] or min(hs) < 1:
    ap.error(f"horizons must be in 1..{d['horizons']}")
cols = [(m, h) for m in ("wmse", "ssim", "ospa") for h in hs]
fmt = {"wmse": "{:.3f}", "ssim": "{:.3f}", "ospa": "{:.2f}"}
best = {}
for m, h in cols:
    vals = [fmt[m].format(v[m]["mean"][h - 1]) for v in models.values()]
    best[m, h] = max(vals, key=float) if m == "ssim" else min(vals, key=float)
print(f"{d['windows']} windows, {d['samples']} samples, split {d['split']} of {d['data']}")
print("| model | " + " | ".join(f"{m.upper()} h{h}" for m, h in cols) + " |")
print("|---" * (len(cols) + 1) + "|")
for name, v in models.items():
    cells = []
    for m, h in cols:
        s = fmt[m].format(v[m]["mean"][h - 1])
        cells.append(f"**{s}**" if s == best[m, h] else s)
    print(f"| {labels.get(name, name)} | " + " | ".join(cells) + " |")
