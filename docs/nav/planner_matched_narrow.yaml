# config/planner.yaml with two changes (a partial file: every parameter not named here keeps its default):
# time-matched prediction costs, and a narrow Gaussian (sigma 0.22 m instead of 0.5 m) around each
# predicted cell, so a predicted person costs the poses that would meet them, not a 1 m halo.
sogmp_planner:
  ros__parameters:
    prediction_timing: "matched"
    gaussian_covariance: 0.05
