# config/planner.yaml with the 0.3 m footprint and slow reversing allowed (session 15: min_vel_x -0.2 m/s), a partial
# file: every parameter not named here keeps its default
sogmp_planner:
  ros__parameters:
    robot_radius: 0.3
    min_vel_x: -0.2
