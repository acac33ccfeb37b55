"""The session-15 navigation table of docs/results.md (issue 13): a perfect predictor in the loop.

    python docs/experiments/nav_tables_s15.py

``dwa_p:oracle`` (planner/oracle.py) feeds the planner the simulator's own future: the scans the lidar
will see over the next 0.6 s, robot at constant velocity, std 0. The rows are the 0.3 m cells of
session 13 (paper's layers, ``planner_r03.yaml``) and session 11 (time-matched, narrow costs,
``planner_matched_narrow.yaml``) next to the oracle with the same planner file, on the same 100 seeded
trials per density. Files that do not exist yet are reported as not run.
"""
from nav_tables_s11 import table

CELLS = [
    ("DWA", "planner_r03.yaml", ["dwa_r03.json"], "dwa"),
    ("DWA-P, SOGMP sampler", "planner_r03.yaml", ["table2_r03_35_p.json", "table2_r03_45_p.json"], "dwa_p:sogmp"),
    ("DWA-P, last frame", "planner_r03.yaml", ["table2_r03_lastframe.json"], "dwa_p:last-frame"),
    ("DWA-P, oracle", "planner_r03.yaml", ["table2_r03_oracle.json"], "dwa_p:oracle"),
    ("DWA-PU, SOGMP sampler, matched timing + narrow Gaussian", "planner_matched_narrow.yaml",
     ["table2_r03_matched_narrow_35.json", "table2_r03_matched_narrow_45.json"], "dwa_pu:sogmp"),
    ("DWA-P, oracle, matched timing + narrow Gaussian", "planner_matched_narrow.yaml",
     ["table2_r03_matched_narrow_oracle.json", "table2_r03_matched_narrow_oracle_45.json"], "dwa_p:oracle"),
]
PAIRS = [("DWA-P, oracle", "DWA-P, SOGMP sampler"),
         ("DWA-P, oracle", "DWA-P, last frame"),
         ("DWA-P, oracle, matched timing + narrow Gaussian", "DWA-PU, SOGMP sampler, matched timing + narrow Gaussian")]

if __name__ == "__main__":
    table(CELLS, PAIRS)
