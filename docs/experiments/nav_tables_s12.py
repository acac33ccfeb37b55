"""The session-12 navigation table of docs/results.md (issue 13): session 11's cells plus the distilled student
(`models/sogmp_student.pt`) in the loop with the paper's layers and with matched timing + the narrow Gaussian,
over the same 100 seeded trials per density, 0.3 m footprint.

    python docs/experiments/nav_tables_s12.py
"""
from nav_tables_s11 import CELLS, PAIRS, table

STUDENT = [
    ("DWA-PU, student", "planner_r03.yaml", ["table2_r03_student.json"], "dwa_pu:student"),
    ("DWA-PU, student, matched timing + narrow Gaussian", "planner_matched_narrow.yaml",
     ["table2_r03_matched_narrow_student.json"], "dwa_pu:student"),
]

if __name__ == "__main__":
    table(CELLS + STUDENT, PAIRS + [("DWA-PU, student, matched timing + narrow Gaussian", "DWA-PU, student"),
                                    ("DWA-PU, student, matched timing + narrow Gaussian",
                                     "DWA-PU, SOGMP sampler, matched timing + narrow Gaussian")])
