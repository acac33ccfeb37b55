# config/planner.yaml with: the 0.3 m footprint (the default since session 10; named for the runs that used it)
# (a partial file: every parameter not named here keeps its default; written in full in session 10, shortened in
# session 12 to the lines that differ, with the same effective parameters)
sogmp_planner:
  ros__parameters:
    robot_radius: 0.3
