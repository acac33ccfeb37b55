# Parameters of the `planner` node (ROS 2 params format):
#   ros2 run sogmp_ros planner --ros-args --params-file config/planner.yaml
sogmp_planner:
  ros__parameters:
    mode: "dwa_pu"            # dwa | dwa_p | dwa_pu
    max_vel_x: 0.5
    min_vel_x: 0.0
    max_vel_theta: 1.0
    acc_lim_x: 1.0
    acc_lim_theta: 2.0
    sim_time: 1.2
    vx_samples: 10
    vtheta_samples: 20
    robot_radius: 0.2
