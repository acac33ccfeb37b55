# config/planner.yaml with: the max of the costs along a trajectory instead of their mean (0.3 m footprint)
# (a partial file: every parameter not named here keeps its default; written in full in session 10, shortened in
# session 12 to the lines that differ, with the same effective parameters)
sogmp_planner:
  ros__parameters:
    robot_radius: 0.3
    obstacle_score: "max"
