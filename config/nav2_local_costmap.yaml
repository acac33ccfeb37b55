# A nav2 rolling local costmap that takes the SOGMP prediction (ROS 2 params format). Merge the
# `local_costmap` section into your nav2 params file (nav2_bringup's nav2_params.yaml layout), or pass
# it to controller_server's costmap. The predictor publishes `prediction/costmap` (sogmp_ros/planner/nav2.py):
#   - nav_msgs/OccupancyGrid in the odometry frame, origin yaw 0, origin snapped to its resolution,
#     reliable + transient-local, depth 1 (a costmap that starts later still gets the last grid);
#   - values 0..98 = round(100/254 * cost), cost = max(A exp(-d_p^2 / 2 s2), A exp(-d_u^2 / 2 s2)),
#     d_p / d_u the distance to the nearest cell with mean p > 0.5 / std > 0.15, A = 200, s2 = 0.25 m^2
#     (the project's planner weights, config/predictor.yaml); -1 only outside the predicted area.
#
# What nav2 does with it (read from nav2_costmap_2d's StaticLayer; know this before you tune):
#   - trinary_costmap: false keeps the costs graded: value v < lethal_cost_threshold (100) becomes
#     cost v / 100 * 254. The predictor never publishes 99 (nav2's inscribed_obstacle_cost_value, read
#     as INSCRIBED) or 100 (lethal): a prediction is a soft cost, never a hard obstacle.
#   - Graded costs are not inflated: the InflationLayer spreads only LETHAL cells, so the Gaussian
#     spread of the prediction is already in the grid. Keep the inflation layer last.
#   - use_maximum: true keeps max(existing, prediction) per cell, so the prediction never erases an
#     obstacle the obstacle layer saw. Beware unknown: with track_unknown_space: true the -1 cells are
#     NO_INFORMATION (255), which with use_maximum wins over every cost in nav2 releases up to Jazzy
#     (newer nav2 skips unknown cells). Hence track_unknown_space: false below: -1 reads as free.
#   - The StaticLayer puts the grid into the costmap with the latest odom <- grid-frame TF, not the
#     grid's stamp; with the grid in the odometry frame (as here) that transform is the identity.
#   - The layer replaces its grid whenever a new one arrives (its size may change from grid to grid).
local_costmap:
  local_costmap:
    ros__parameters:
      update_frequency: 10.0
      publish_frequency: 5.0
      global_frame: odom            # the frame the predictor's grids are in (its Odometry header frame)
      robot_base_frame: base_link
      rolling_window: true
      width: 8                      # m
      height: 8
      resolution: 0.05              # = the predictor's costmap_resolution
      robot_radius: 0.3             # a 0.18 m Turtlebot2 + 0.12 m: a 2D lidar sees people's legs, not the body
                                    # around them (the project's planner measured this: docs/results.md, session 10)
      track_unknown_space: false    # -1 (outside the prediction) reads as free, see above
      trinary_costmap: false        # graded costs
      use_maximum: true
      lethal_cost_threshold: 100
      # layer order: observations, then the prediction (max with them), inflation of the observed last
      plugins: ["obstacle_layer", "sogmp_prediction_layer", "inflation_layer"]
      obstacle_layer:
        plugin: "nav2_costmap_2d::ObstacleLayer"
        enabled: true
        observation_sources: scan
        scan:
          topic: /scan
          data_type: "LaserScan"
          marking: true
          clearing: true
          max_obstacle_height: 2.0
          raytrace_max_range: 6.0
          obstacle_max_range: 5.5
      sogmp_prediction_layer:
        plugin: "nav2_costmap_2d::StaticLayer"
        enabled: true
        map_topic: /prediction/costmap   # absolute: the costmap's own namespace is not prepended
        map_subscribe_transient_local: true
        subscribe_to_updates: false
        footprint_clearing_enabled: false
      inflation_layer:
        plugin: "nav2_costmap_2d::InflationLayer"
        cost_scaling_factor: 3.0
        inflation_radius: 0.55
      always_send_full_costmap: true
