# Predictor parameters for a Jetson Orin with the distilled one-pass student (models/sogmp_student.pt):
# mean and std straight from one ConvLSTM + head pass per step, no sampling. Not measured on Jetson
# hardware (none was available to this project); on the 2-core development CPU it is the configuration
# that reaches the lidar's 10 Hz (docs/performance.md).
sogmp_predictor:
  ros__parameters:
    model_type: "sogmp_student"
    model_path: ""            # the packaged student
    num_samples: 8            # unused by the student (kept for the diagnostics)
    horizon: 6
    history: 10
    dt: 0.1
    device: "cuda"
    precision: "fp16"
    compile: false
    engine: "torch"           # the student runs on torch only
    seed: -1
    publish_debug: false
    publish_costmap: true
    max_odom_gap: 0.5
    twist_in_odom_frame: false
