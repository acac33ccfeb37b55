# config/planner.yaml with one change (a partial file: every parameter not named here keeps its default,
# which equals config/planner.yaml's): each DWA trajectory pose is costed by the prediction step of its time.
sogmp_planner:
  ros__parameters:
    prediction_timing: "matched"
