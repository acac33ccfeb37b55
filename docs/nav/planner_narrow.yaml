# config/planner.yaml with one change (a partial file: every parameter not named here keeps its default):
# a narrow Gaussian (variance 0.05 m^2, sigma 0.22 m, instead of 0.25 m^2, sigma 0.5 m) around each
# predicted or uncertain cell.
sogmp_planner:
  ros__parameters:
    gaussian_covariance: 0.05
