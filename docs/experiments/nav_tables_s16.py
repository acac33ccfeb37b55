"""The session-16 navigation table of docs/results.md (issue 13): predicted obstacles reject poses at their time.

    python docs/experiments/nav_tables_s16.py

``planner_matched_reject.yaml`` is session 11's time-matched, narrow layers plus ``prediction_reject_time: 0.6``
(planner/costmap.py): a DWA pose reached at t + s (s <= 0.6 s) that lies within the footprint of an obstacle
predicted for t + s is inadmissible, as an observed obstacle is. Same 100 seeded trials per density as every
cell since session 10 (0.3 m footprint). The predictor with the new planner is the distilled student
(models/sogmp_student.pt, one pass, 0.16 s per prediction on one AVX2 core) because the SOGMP sampler takes
1.4 s per prediction there (fp32, OpenVINO), about 3 CPU hours per 100-trial cell. Files that do not exist yet
are reported as not run.
"""
from nav_tables_s11 import table

CELLS = [
    ("DWA", "planner_r03.yaml", ["dwa_r03.json"], "dwa"),
    ("DWA-PU, SOGMP sampler, matched timing + narrow Gaussian", "planner_matched_narrow.yaml",
     ["table2_r03_matched_narrow_35.json", "table2_r03_matched_narrow_45.json"], "dwa_pu:sogmp"),
    ("DWA-P, oracle, matched timing + narrow Gaussian", "planner_matched_narrow.yaml",
     ["table2_r03_matched_narrow_oracle.json", "table2_r03_matched_narrow_oracle_45.json"], "dwa_p:oracle"),
    ("DWA-P, oracle, + rejection", "planner_matched_reject.yaml",
     ["table2_reject_oracle_35.json", "table2_reject_oracle_45.json"], "dwa_p:oracle"),
    ("DWA-P, last frame, + rejection", "planner_matched_reject.yaml",
     ["table2_reject_lastframe_35.json", "table2_reject_lastframe_45.json"], "dwa_p:last-frame"),
    ("DWA-PU, student, matched timing + narrow Gaussian", "planner_matched_narrow.yaml",
     ["table2_r03_matched_narrow_student.json"], "dwa_pu:student"),
    ("DWA-P, student, + rejection", "planner_matched_reject.yaml",
     ["table2_reject_student_p_35.json", "table2_reject_student_p_45.json"], "dwa_p:student"),
    ("DWA-PU, student, + rejection", "planner_matched_reject.yaml",
     ["table2_reject_student_pu_35.json", "table2_reject_student_pu_45.json"], "dwa_pu:student"),
]
PAIRS = [("DWA-P, oracle, + rejection", "DWA-P, oracle, matched timing + narrow Gaussian"),
         ("DWA-PU, student, + rejection", "DWA-PU, student, matched timing + narrow Gaussian"),
         ("DWA-PU, student, + rejection", "DWA-P, student, + rejection"),
         ("DWA-PU, student, + rejection", "DWA-P, last frame, + rejection"),
         ("DWA-P, oracle, + rejection", "DWA-PU, student, + rejection")]

if __name__ == "__main__":
    table(CELLS, PAIRS)
