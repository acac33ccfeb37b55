# Predictor parameters for a Jetson Orin (CUDA, fp16). Not measured on Jetson hardware (none was
# available to this project): start here, then watch /diagnostics (latency, rate, dropped windows).
sogmp_predictor:
  ros__parameters:
    model_type: "sogmp++"
    model_path: ""            # the packaged model; your fine-tuned file after `sogmp train ... --export`
    num_samples: 8
    horizon: 6
    history: 10
    dt: 0.1
    device: "cuda"            # the Orin's GPU (falls back with one clear error line if torch sees none)
    precision: "fp16"         # CUDA autocast fp16; use fp32 to compare
    compile: false
    engine: "torch"           # torch; or onnxruntime (needs onnxruntime-gpu from NVIDIA's Jetson index)
    seed: -1
    publish_debug: false
    max_odom_gap: 0.5
    twist_in_odom_frame: false
