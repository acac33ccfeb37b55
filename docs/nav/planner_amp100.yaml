# config/planner.yaml with: the old 0.2 m footprint and half the Gaussian amplitude
# (a partial file: every parameter not named here keeps its default; written in full in session 10, shortened in
# session 12 to the lines that differ, with the same effective parameters)
sogmp_planner:
  ros__parameters:
    robot_radius: 0.2
    gaussian_amplitude: 100.0
