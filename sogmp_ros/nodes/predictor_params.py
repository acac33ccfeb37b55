"""The ``sogmp_predictor`` node's parameters: one table, declared read-only with descriptions and ranges
(``nodes/common.declare_read_only``); defaults also in config/predictor.yaml:

``model_type`` (sogmp | sogmp++ | sogmp_nemc | sogmp_student: the distilled one-pass predictor of
mean and std, core/models/student.py, which ignores ``num_samples`` | convlstm | phydnet | deeptracking:
the paper's deterministic baselines, std 0), ``model_path`` (empty: packaged model), ``num_samples`` 8 (1..256),
``horizon`` 6 (1..50), ``history`` 10 (1..100), ``dt`` 0.1 (0.01..2.0 s), ``device`` (auto | cpu | cuda),
``precision`` (fp32 | bf16 | fp16), ``compile`` false (torch.compile the gate arithmetic at start-up),
``engine`` (auto | torch | onnxruntime | openvino: what runs the network, see core/engines.py; ``auto``,
the default, is openvino's fused rollout graph for the sampling models on the CPU when ``onnx`` and
``openvino`` are installed (the fastest exact engine measured, docs/performance.md), else torch; a
named engine that cannot run, e.g. its package is missing, stops the start-up with one line),
``seed`` -1 (>= 0: seeded by (seed, newest scan stamp)),
``publish_debug`` false; ``publish_steps`` false (every step's mean and std on
``prediction/step_<k>/mean|std``, k = 1..horizon, same stamp and origin as ``prediction/mean``);
``publish_costmap`` true (``prediction/costmap``: the prediction resampled axis-aligned into the
odometry frame as graded costs 0..98, -1 unknown, for a nav2 StaticLayer; see planner/nav2.py and
config/nav2_local_costmap.yaml) with ``costmap_mode`` (dwa_p | dwa_pu), ``costmap_resolution`` 0.05 m and
the planner's Gaussian-cost parameters (``prediction_threshold``, ``uncertainty_threshold``,
``gaussian_amplitude``, ``gaussian_covariance``, ``gaussian_cutoff``; same meaning and defaults as
config/planner.yaml); and for odd odometry sources ``max_odom_gap`` 0.5 s and
``twist_in_odom_frame`` false and ``velocity_source`` twist | poses and ``pose_source`` auto | odometry | scan-match
(see core/stream.py); where the lidar sits, ``sensor_mount`` [x, y, yaw]
(default [0, 0, 0]: at the odometry's child frame) and ``sensor_upside_down`` false (core/scan.py
``SensorMount``; a scan frame other than the odometry's child frame with no mount set is warned about,
``scan_frame``). ``device: auto`` runs CUDA with fp16 autocast when
torch sees a GPU (bf16 if asked), else the CPU in ``precision`` (see :func:`choose_device`); with an
engine other than torch, ``auto`` is the CPU.
"""
from __future__ import annotations

from .common import float_range, int_range


def predictor_parameters() -> list:
    """[(name, default, description, descriptor fields)] of the predictor node."""
    return [  # name, default, description, extra descriptor fields
        ("model_type", "sogmp++", "model architecture: sogmp | sogmp++ | sogmp_nemc | sogmp_student (distilled: one pass per step, num_samples unused) | convlstm | phydnet | deeptracking (the paper's deterministic baselines: std 0, num_samples unused)", {"additional_constraints": "sogmp, sogmp++, sogmp_nemc, sogmp_student, convlstm, phydnet, deeptracking"}),
        ("model_path", "", "model file (.pt); empty: the packaged model for model_type", {}),
        ("num_samples", 8, "future grids sampled per prediction (mean and std over them)", int_range(1, 256)),
        ("horizon", 6, "prediction horizon in steps of dt (6 x 0.1 s = 0.6 s ahead)", int_range(1, 50)),
        ("history", 10, "observed frames per window (tau)", int_range(1, 100)),
        ("dt", 0.1, "frame interval in seconds; faster lidars are decimated by stamp", float_range(0.01, 2.0)),
        ("device", "auto", "auto (CUDA with fp16 if available, else CPU) | cpu | cuda", {"additional_constraints": "auto, cpu, cuda"}),
        ("precision", "fp32", "fp32 | bf16 (CPU with AMX, or CUDA) | fp16 (CUDA)", {"additional_constraints": "fp32, bf16, fp16"}),
        ("compile", False, "fuse the ConvLSTM gate arithmetic with torch.compile at start-up (compiles once, tens of seconds on a small CPU; faster inference, mostly with bf16)", {}),
        ("engine", "auto", "what runs the network: auto (openvino on the CPU for the sampling models when installed, else torch) | torch | onnxruntime (fp32) | openvino (CPU, fp32 or bf16); graph engines export the model file at start-up", {"additional_constraints": "auto, torch, onnxruntime, openvino"}),
        ("seed", -1, ">= 0: sampling seeded by (seed, newest scan stamp), so replay and node agree; -1: unseeded", int_range(-1, 2**62)),
        ("publish_debug", False, "also publish prediction/input and prediction/local_map", {}),
        ("publish_steps", False, "also publish every step's grids on prediction/step_<k>/mean and /std, k = 1..horizon "
                                 "(the planner's prediction_timing: matched)", {}),
        ("publish_costmap", True, "publish prediction/costmap: the prediction as graded costs 0..98 in an axis-aligned odometry-frame grid for a nav2 StaticLayer", {}),
        ("costmap_mode", "dwa_pu", "prediction/costmap from the mean only (dwa_p) or mean and std (dwa_pu)", {"additional_constraints": "dwa_p, dwa_pu"}),
        ("costmap_resolution", 0.05, "cell size of prediction/costmap (m); match the nav2 costmap's", float_range(0.01, 1.0)),
        ("prediction_threshold", 0.5, "mean p above which a cell gets a Gaussian cost (as the planner)", float_range(0.0, 1.0)),
        ("uncertainty_threshold", 0.15, "std sigma above which a cell gets a Gaussian cost (as the planner)", float_range(0.0, 0.5)),
        ("gaussian_amplitude", 200.0, "cost (of 254) at a predicted / uncertain cell", float_range(0.0, 252.0)),
        ("gaussian_covariance", 0.25, "isotropic variance of the Gaussian cost (m^2)", float_range(1e-4, 10.0)),
        ("gaussian_cutoff", 10.0, "Gaussian costs below this are dropped", float_range(0.0, 252.0)),
        ("max_odom_gap", 0.5, "skip a scan when the odometry it is paired with is further than this (s)", float_range(0.01, 10.0)),
        ("twist_in_odom_frame", False, "the odometry twist is in the odometry frame (e.g. Spot), not the robot frame", {}),
        ("velocity_source", "twist", "velocity of the future-frame prediction (eq. 10): the odometry twist, or poses (the "
                                     "motion of the odometry poses, for a source whose twist is zero or wrong; warned about "
                                     "as twist_mismatch)", {"additional_constraints": "twist, poses"}),
        ("pose_source", "auto", "the frames' poses: auto (scan-match if the first 30 frames of motion show the "
                                "odometry misregisters the scans, else odometry; logged once), odometry (as received) "
                                "or scan-match (each corrected by matching its scan on the last frames', "
                                "core/scanmatch.py: for wheel odometry that slips)",
         {"additional_constraints": "odometry, scan-match, auto"}),
        *SENSOR_MOUNT_PARAMETERS,
    ]


# where the lidar sits on the robot (core/scan.py SensorMount): the predictor's and the planner's
SENSOR_MOUNT_PARAMETERS = [
    ("sensor_mount", [0.0, 0.0, 0.0], "the lidar's pose on the robot: x, y (m) and yaw (rad) of the scan's frame in the "
                                      "odometry's child frame, as its static transform says (no tf2 lookup here)", {}),
    ("sensor_upside_down", False, "the lidar is mounted upside down (rolled by pi): its beams turn clockwise seen "
                                  "from above", {}),
]
