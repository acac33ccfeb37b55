# Parameters of the `planner` node (ROS 2 params format):
#   ros2 run sogmp_ros planner --ros-args --params-file config/planner.yaml
# `sogmp sim --navigate` reads the same file (DWA and costmap sections).
# Defaults in the spirit of ROS's dwa_local_planner / costmap_2d and the paper's Turtlebot2 setup
# (max 0.5 m/s, appendix B.3); Gaussian prediction/uncertainty costs like the authors' ProxemicLayer.
sogmp_planner:
  ros__parameters:
    mode: "dwa_pu"            # dwa (observed obstacles) | dwa_p (+ prediction) | dwa_pu (+ prediction and uncertainty)
    control_frequency: 10.0   # Hz
    input_timeout: 0.5        # s: zero twist when odometry or the scan is older (receipt time)
    prediction_timeout: 1.0   # s: prediction grids older than this (vs. the latest scan) are ignored
    publish_costmap: true     # the combined costmap on `costmap` (nav_msgs/OccupancyGrid) for RViz
    prediction_steps: 6       # with prediction_timing "matched": read prediction/step_1..6/* (the predictor's
                              # horizon; start it with publish_steps: true)
    prediction_dt: 0.1        # with "matched": the predictor's dt; step k predicts grid stamp + k dt where its
                              # info.map_load_time is unset (the predictor sets it; a warning if they disagree)
    velocity_source: twist    # the robot's velocity for the dynamic window: twist, or poses (the odometry poses'
                              # motion) when the twist is zero or wrong (as the predictor's velocity_source)
    sensor_mount: [0.0, 0.0, 0.0]   # where the lidar sits: x, y (m), yaw (rad) in the odometry's child frame
    sensor_upside_down: false       # (as the predictor's; no tf2 lookup)
    # --- DWA (Fox, Burgard, Thrun 1997) ---
    max_vel_x: 0.5            # m/s
    min_vel_x: 0.0            # m/s (no reversing)
    max_vel_theta: 1.0        # rad/s
    acc_lim_x: 1.0            # m/s^2
    acc_lim_theta: 2.0        # rad/s^2
    control_period: 0.1       # s, the dynamic window spans one control period
    sim_time: 1.5             # s, forward simulation of every (v, w) sample
    sim_dt: 0.1               # s
    vx_samples: 10
    vtheta_samples: 20
    goal_weight: 1.0          # per m of geodesic distance: trajectory end -> local goal (path progress)
    align_weight: 0.6         # per m of geodesic distance from the forward point (heading)
    forward_point_distance: 0.325   # m
    path_weight: 0.2          # per m from a global path (sim trials; the node has no path)
    obstacle_weight: 1.5      # times the normalised cost (0..1) along the trajectory
    obstacle_score: "mean"    # mean | max of the costs along the trajectory (dwa_local_planner: max)
    speed_weight: 0.3         # times (max_vel_x - v) / max_vel_x
    xy_goal_tolerance: 0.3    # m
    lookahead: 3.5            # m of path to the local goal
    window_margin: 0.4        # m, local goal inside the costmap window
    field_stride: 2           # geodesic goal field at 2 x the costmap resolution
    field_cost_weight: 2.0    # goal field edges weigh length x (1 + 2 cost/252): progress around costly cells
    recovery_time: 3.0        # s of rotate-in-place recovery, then stop
    recovery_vel_theta: 0.6   # rad/s
    # --- local costmap (odometry frame, rolling with the robot) ---
    size: 8.0                 # m
    resolution: 0.05          # m/cell
    robot_radius: 0.3         # m: circular footprint = inscribed radius: Turtlebot2 0.18 m + 0.12 m margin,
                              # because a 2D lidar sees people's legs, not the body around them
                              # (0.2 until session 10: docs/results.md, "the planner's footprint")
    inflation_radius: 0.55    # m
    cost_scaling_factor: 10.0 # 1/m (costmap_2d's default)
    obstacle_range: 4.0       # m
    prediction_threshold: 0.5 # mean p above which a cell gets a Gaussian cost
    uncertainty_threshold: 0.15   # std sigma above which a cell gets a Gaussian cost
    gaussian_amplitude: 200.0 # of 254 (lethal): predicted obstacles are not real obstacles
    gaussian_covariance: 0.25 # m^2
    gaussian_cutoff: 10.0
    prediction_clearance: 0.0 # m: no Gaussian on predicted cells this close to an observed obstacle (0 = off)
    prediction_timing: "horizon"  # horizon (the paper's: every trajectory pose meets the t + 0.6 s grids) |
                              # matched (each pose meets the prediction step of its time; needs the
                              # predictor's per-step topics, publish_steps: true)
    prediction_reject_time: 0.0   # s, with "matched": poses up to this far ahead that fall inside the footprint
                              # of an obstacle predicted for their time are inadmissible, like observed ones (0 = off)
