"""The session-10 navigation tables of docs/results.md (issue 13), from the committed per-trial JSONs.

    python docs/experiments/nav_tables_s10.py

Prints the footprint table, the prediction table and the paired tests (McNemar + paired difference with
its 95 % interval) across files: each pair is matched by (density, trial).
"""
import json
from sogmp_ros.planner.benchmark import cell_row, mcnemar_exact

def recs(f, method=None):
    return [r for r in json.load(open(f))["per_trial"] if method is None or r["method"] == method]

def by(rs):
    return {(r["density"], r["trial"]): r for r in rs}

old = by(recs("docs/nav/table2_sogmp_35.json", "dwa") + recs("docs/nav/table2_sogmp_45_pu.json", "dwa"))
oldpu = by(recs("docs/nav/table2_sogmp_35.json", "dwa_pu:sogmp") + recs("docs/nav/table2_sogmp_45_pu.json", "dwa_pu:sogmp"))
r03 = by(recs("docs/nav/dwa_r03.json"))
r04 = by(recs("docs/nav/dwa_r04.json"))
pu = {}
for d in (35, 45):
    try:
        pu.update(by(recs(f"docs/nav/table2_r03_{d}.json", "dwa_pu:sogmp")))
        assert all(r03[k]["outcome"] == r["outcome"] for k, r in by(recs(f"docs/nav/table2_r03_{d}.json", "dwa")).items())
    except FileNotFoundError:
        pass

def row(label, cell, d, radius):
    rs = [cell[k] for k in sorted(cell) if k[0] == d]
    if not rs:
        return None
    c = cell_row(rs)
    ped = "n/a" if c["pedestrian_collisions"] is None else c["pedestrian_collisions"]
    return (f"| {d} | {radius} | {label} | {c['trials']} | {c['success_rate']:.2f} | [{c['wilson_95'][0]:.2f}, "
            f"{c['wilson_95'][1]:.2f}] | {c['collisions']} | {ped} | {c['timeouts']} | {c['time_s']:.2f} | "
            f"{c['length_m']:.2f} | {c['speed_mps']:.2f} |")

HEAD = ("| peds | robot_radius [m] | method | trials | success | 95 % Wilson CI | collisions | of them pedestrians | timeouts | time [s] | length [m] | speed [m/s] |\n"
        "|---:|---:|---|---:|---:|---|---:|---:|---:|---:|---:|---:|")
for rows in ((("DWA (session 9)", old, 0.2), ("DWA", r03, 0.3), ("DWA", r04, 0.4)),
             (("DWA (session 9)", old, 0.2), ("DWA-PU, SOGMP sampler (session 9)", oldpu, 0.2),
              ("DWA", r03, 0.3), ("DWA-PU, SOGMP sampler", pu, 0.3))):
    print(HEAD)
    for d in (35, 45):
        for label, cell, radius in rows:
            s = row(label, cell, d, radius)
            if s:
                print(s)
    print()
print("| pair (A vs B) | 35 peds: only A / only B, p | difference A - B [95 % CI] | 45 peds: only A / only B, p | difference A - B [95 % CI] |")
print("|---|---|---|---|---|")
for label, a, b in (("DWA 0.3 m vs DWA 0.2 m", r03, old), ("DWA 0.4 m vs DWA 0.2 m", r04, old),
                    ("DWA-PU 0.3 m vs DWA 0.3 m", pu, r03), ("DWA-PU 0.3 m vs DWA-PU 0.2 m", pu, oldpu),
                    ("DWA-PU 0.2 m vs DWA 0.2 m (session 9)", oldpu, old)):
    cells = []
    for d in (35, 45):
        ks = sorted(k for k in a if k[0] == d and k in b)
        if not ks:
            cells += ["not run", ""]
            continue
        t = mcnemar_exact([a[k]["success"] for k in ks], [b[k]["success"] for k in ks])
        cells += [f"{t['only_a']} / {t['only_b']}, p = {t['p_value']:.3f}",
                  f"{t['difference']:+.2f} [{t['difference_ci95'][0]:+.2f}, {t['difference_ci95'][1]:+.2f}]"]
    print(f"| {label} | " + " | ".join(cells) + " |")

print()
print("last-scan layer (dwa_p:last-frame) vs DWA, robot_radius 0.3, same run:")
for f in ("table2_r03_lastframe", "table2_r03_max_lastframe", "table2_r03_amp100_lastframe"):
    rs = recs(f"docs/nav/{f}.json")
    for d in (35, 45):
        a = {r["trial"]: r for r in rs if r["density"] == d and r["method"] == "dwa_p:last-frame"}
        b = {r["trial"]: r for r in rs if r["density"] == d and r["method"] == "dwa"}
        ks = sorted(a)
        t = mcnemar_exact([a[k]["success"] for k in ks], [b[k]["success"] for k in ks])
        print(f"{f} {d} peds: DWA {cell_row(list(b.values()))['success_rate']:.2f}, P {cell_row(list(a.values()))['success_rate']:.2f}, "
              f"{t['only_a']} / {t['only_b']}, p = {t['p_value']:.3f}, {t['difference']:+.2f} "
              f"[{t['difference_ci95'][0]:+.2f}, {t['difference_ci95'][1]:+.2f}]")
