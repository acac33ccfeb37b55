# config/planner.yaml with three changes (a partial file: every other parameter keeps its default): time-matched
# prediction costs, a narrow Gaussian (as planner_matched_narrow.yaml), and prediction_reject_time 0.6 s: a trajectory
# pose inside the footprint of an obstacle predicted for its own time (steps 1..6) is inadmissible.
sogmp_planner:
  ros__parameters:
    prediction_timing: "matched"
    gaussian_covariance: 0.05
    prediction_reject_time: 0.6
