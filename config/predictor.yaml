# Parameters of the `predictor` node (ROS 2 params format):
#   ros2 run sogmp_ros predictor --ros-args --params-file config/predictor.yaml
sogmp_predictor:
  ros__parameters:
    model_type: "sogmp++"     # sogmp | sogmp++
    model_path: ""            # empty: the packaged model for model_type (share/sogmp_ros/models)
    num_samples: 8            # samples of the future grid drawn per prediction
    horizon: 6                # prediction steps of dt (6 x 0.1 s = 0.6 s)
    history: 10               # observed frames
    dt: 0.1                   # frame interval (s); faster lidars are decimated by stamp
    device: "auto"            # auto | cpu | cuda
    precision: "fp32"         # fp32 | bf16 | fp16
    compile: false            # torch.compile the ConvLSTM gates at start-up (one-off compile; ~1.3x with bf16 on CPU)
    engine: "auto"            # auto (openvino on the CPU if installed, else torch) | torch | onnxruntime (fp32) | openvino (CPU, fp32 | bf16); pip packages onnx + onnxruntime / openvino
    seed: -1                  # >= 0: seeded sampling (replay and node agree)
    publish_debug: false      # also publish prediction/input and prediction/local_map
    publish_steps: false      # also every step's grids on prediction/step_<k>/mean|std, k = 1..horizon
                              # (for the planner's prediction_timing: matched)
    # prediction/costmap: the prediction for a nav2 costmap (config/nav2_local_costmap.yaml): axis-aligned
    # in the odometry frame, values 0..98 = round(100 / 254 * max(G(d_pred), G(d_unc))), -1 = unknown
    publish_costmap: true
    costmap_mode: "dwa_pu"    # dwa_p (mean only) | dwa_pu (mean and std)
    costmap_resolution: 0.05  # m, match the nav2 costmap's resolution
    prediction_threshold: 0.5 # as config/planner.yaml: mean p above which a cell gets a Gaussian cost
    uncertainty_threshold: 0.15   # std sigma above which a cell gets a Gaussian cost
    gaussian_amplitude: 200.0 # cost of 254 at such a cell: never lethal
    gaussian_covariance: 0.25 # m^2
    gaussian_cutoff: 10.0
    max_odom_gap: 0.5         # s: odometry farther than this from a scan is stale (scan skipped)
    twist_in_odom_frame: false  # true when the driver publishes the twist in the odom frame (Spot)
    velocity_source: twist    # eq. 10's velocity: twist, or poses (the odometry poses' motion) when the twist is
                              # zero or wrong (the node warns twist_mismatch when twist and poses disagree)
    pose_source: auto         # scan-match if the first 30 frames of motion show that the odometry misregisters the
                              # scans (logged once), else odometry; or force one: odometry, or scan-match (each
                              # frame's pose corrected by matching its scan on the last frames', core/scanmatch.py)
    # where the lidar sits: x, y (m), yaw (rad) of the scan's frame in the odometry's child frame (its static
    # transform; there is no tf2 lookup). A scan frame other than that child frame with the default is warned about.
    sensor_mount: [0.0, 0.0, 0.0]
    sensor_upside_down: false   # mounted rolled by pi: beams turn clockwise seen from above
