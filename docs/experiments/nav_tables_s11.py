"""The session-11 navigation tables of docs/results.md (issue 13), from the committed per-trial JSONs.

    python docs/experiments/nav_tables_s11.py

Every row is one cell (method and planner file) over the same 100 seeded trials per density (seed 0),
all with the 0.3 m footprint (the default since session 10). The planner files are in docs/nav/;
planner_r03.yaml equals config/planner.yaml, the others are partial files that change one or two
values. Paired tests against plain DWA (McNemar and the paired difference with its 95 % interval)
match trials by (density, trial). Files that do not exist yet are reported as not run.
"""
import json
import os

from sogmp_ros.planner.benchmark import cell_row, mcnemar_exact

N = "docs/nav/"
#: (label, planner file, json files, method)
CELLS = [
    ("DWA", "planner_r03.yaml", ["dwa_r03.json"], "dwa"),
    ("DWA-P, SOGMP sampler", "planner_r03.yaml", ["table2_r03_35_p.json", "table2_r03_45_p.json"], "dwa_p:sogmp"),
    ("DWA-PU, SOGMP sampler", "planner_r03.yaml", ["table2_r03_35.json", "table2_r03_45.json"], "dwa_pu:sogmp"),
    ("DWA-P, last frame", "planner_r03.yaml", ["table2_r03_lastframe.json"], "dwa_p:last-frame"),
    ("DWA-P, last frame, narrow Gaussian", "planner_narrow.yaml", ["table2_r03_narrow_lastframe.json"],
     "dwa_p:last-frame"),
    ("DWA-PU, SOGMP sampler, matched timing + narrow Gaussian", "planner_matched_narrow.yaml",
     ["table2_r03_matched_narrow_35.json", "table2_r03_matched_narrow_45.json"], "dwa_pu:sogmp"),
]


def records(files, method):
    out = {}
    for f in files:
        if os.path.exists(N + f):
            for r in json.load(open(N + f))["per_trial"]:
                if r["method"] == method:
                    out[(r["density"], r["trial"])] = r
    return out


PAIRS = [("DWA-PU, SOGMP sampler, matched timing + narrow Gaussian", "DWA-PU, SOGMP sampler"),
         ("DWA-P, last frame, narrow Gaussian", "DWA-P, last frame"),
         ("DWA-PU, SOGMP sampler", "DWA-P, SOGMP sampler")]


def table(spec=CELLS, pairs=PAIRS):
    """Print the markdown table of the cells ``spec`` (the first is the DWA reference) and the paired tests of
    ``pairs`` (labels A, B)."""
    cells = [(label, plan, records(files, method)) for label, plan, files, method in spec]
    dwa = cells[0][2]
    print("| peds | method | planner file | trials | success | 95 % Wilson CI | collisions (pedestrians) | timeouts "
          "| time [s] | length [m] | speed [m/s] | vs DWA: only A / only DWA, p | difference [95 % CI] |")
    print("|---:|---|---|---:|---:|---|---:|---:|---:|---:|---:|---|---|")
    for d in (35, 45):
        for label, plan, cell in cells:
            rs = [cell[k] for k in sorted(cell) if k[0] == d]
            if not rs:
                print(f"| {d} | {label} | `{plan}` | not run | | | | | | | | | |")
                continue
            c = cell_row(rs)
            test = diff = ""
            if cell is not dwa:
                ks = sorted(k for k in cell if k[0] == d and k in dwa)
                t = mcnemar_exact([cell[k]["success"] for k in ks], [dwa[k]["success"] for k in ks])
                test = f"{t['only_a']} / {t['only_b']}, p = {t['p_value']:.3f}"
                diff = f"{t['difference']:+.2f} [{t['difference_ci95'][0]:+.2f}, {t['difference_ci95'][1]:+.2f}]"
            print(f"| {d} | {label} | `{plan}` | {c['trials']} | {c['success_rate']:.2f} | [{c['wilson_95'][0]:.2f}, "
                  f"{c['wilson_95'][1]:.2f}] | {c['collisions']} ({c['pedestrian_collisions']}) | {c['timeouts']} | "
                  f"{c['time_s']:.2f} | {c['length_m']:.2f} | {c['speed_mps']:.2f} | {test} | {diff} |")

    # the planner changes against the layers they change (same trials)
    by_label = {label: cell for label, _, cell in cells}
    print()
    print("| pair (A vs B), 100 paired trials | peds | only A / only B, p | difference A - B [95 % CI] |")
    print("|---|---:|---|---|")
    for a, b in pairs:
        for d in (35, 45):
            ks = sorted(k for k in by_label[a] if k[0] == d and k in by_label[b])
            if not ks:
                print(f"| {a} vs {b} | {d} | not run | |")
                continue
            t = mcnemar_exact([by_label[a][k]["success"] for k in ks], [by_label[b][k]["success"] for k in ks])
            print(f"| {a} vs {b} | {d} | {t['only_a']} / {t['only_b']}, p = {t['p_value']:.3f} | {t['difference']:+.2f} "
                  f"[{t['difference_ci95'][0]:+.2f}, {t['difference_ci95'][1]:+.2f}] |")


if __name__ == "__main__":
    table()
