# config/planner.yaml with: the old 0.2 m footprint and an uncertainty threshold of 0.05
# (a partial file: every parameter not named here keeps its default; written in full in session 10, shortened in
# session 12 to the lines that differ, with the same effective parameters)
sogmp_planner:
  ros__parameters:
    robot_radius: 0.2
    uncertainty_threshold: 0.05
