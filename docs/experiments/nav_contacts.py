"""Who runs into whom: the geometry of every pedestrian collision of a navigation benchmark (issue 13, session 14).

Replays the collision trials of committed benchmark JSONs (`sogmp sim --navigate --json`) with the settings,
planner and costmap recorded in each file (a trial depends only on (seed, k), so the replay is the same trial;
the script checks that the outcome and time match the record) and prints, per collision,
``planner/navigate.py::contact_record``: the robot's speed and the part of it that closes the gap, the same for
the pedestrian, the pedestrian's bearing from the robot's heading, and whether it was inside the lidar's field of
view at contact and during the whole last second. Then a summary per method: how many contacts the pedestrian
closed faster than the robot, how many came from outside the field of view, and the robot's mean speed.
The benchmark runs with ``--workers 2`` gave each worker one thread; the replay does the same (``torch`` and the
engine), since a model in the loop gives slightly different numbers, and so other trajectories, with other thread
counts.

    python docs/experiments/nav_contacts.py OUT.json FILE.json:METHOD[,METHOD] [FILE.json:METHOD ...]
"""
import json
import sys
from dataclasses import fields

import numpy as np
import torch

from sogmp_ros.planner.benchmark import parse_method
from sogmp_ros.planner.costmap import CostmapConfig
from sogmp_ros.planner.dwa import DWAConfig
from sogmp_ros.planner.navigate import NavigationConfig, TrialRunner


def make(cls, d):
    names = {f.name for f in fields(cls)}
    return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in names})


out_path, specs = sys.argv[1], sys.argv[2:]
torch.set_num_threads(1)                 # as each of the benchmark's two workers
rows = []
for spec in specs:
    path, _, labels = spec.partition(".json:")
    path += ".json"
    bench = json.load(open(path))
    base = make(NavigationConfig, bench["settings"])
    planner, costmap = make(DWAConfig, bench["planner"]), make(CostmapConfig, bench["costmap"])
    for label in labels.split(","):
        recs = [r for r in bench["per_trial"] if r["method"] == label and r["collided_with"] == "pedestrian"]
        for density in sorted({r["density"] for r in recs}):
            cfg = parse_method(label).config(base, density)
            cell = TrialRunner(cfg, planner, costmap, log=lambda *a: None)
            for r in (x for x in recs if x["density"] == density):
                res = cell.run(r["trial"])
                same = res.outcome == r["outcome"] and abs(res.time - r["time"]) < 1e-6
                rows.append({"file": path, "method": label, "density": density, "trial": r["trial"],
                             "replayed_as_recorded": bool(same), "time": res.time, **res.contact})
                c = res.contact
                print(f"{label:>16} {density} peds trial {r['trial']:3d}: robot {c.get('robot_speed', 0):.2f} m/s"
                      f" (closing {c.get('robot_approach', 0):+.2f}), pedestrian {c.get('ped_speed', 0):.2f} m/s"
                      f" (closing {c.get('ped_approach', 0):+.2f}), bearing {c.get('bearing_deg', 0):+6.1f} deg,"
                      f" in FOV {c.get('in_fov')}, whole last s {c.get('in_fov_last_s')}"
                      f"{'' if same else '  (REPLAY DIFFERS FROM THE RECORD)'}", flush=True)
json.dump({"specs": specs, "contacts": rows}, open(out_path, "w"), indent=1)

print("\n| method | peds | pedestrian collisions | pedestrian closes faster | outside FOV at contact"
      " | out of FOV at some point of the last s | robot speed [m/s] | pedestrian speed [m/s] |")
print("|---|---:|---:|---:|---:|---:|---:|---:|")
for key in sorted({(r["method"], r["density"]) for r in rows}):
    g = [r for r in rows if (r["method"], r["density"]) == key]
    faster = sum(r["ped_approach"] > r["robot_approach"] for r in g)
    print(f"| {key[0]} | {key[1]} | {len(g)} | {faster} | {sum(not r['in_fov'] for r in g)}"
          f" | {sum(not r['in_fov_last_s'] for r in g)} | {np.mean([r['robot_speed'] for r in g]):.2f}"
          f" | {np.mean([r['ped_speed'] for r in g]):.2f} |")
