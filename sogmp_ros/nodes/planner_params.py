"""The ``sogmp_planner`` node's parameters: one table, declared read-only with descriptions and ranges
(``nodes/common.declare_read_only``); defaults also in config/planner.yaml: ``mode``, ``control_frequency``,
``input_timeout``, ``prediction_timeout``, ``publish_costmap``, ``prediction_steps``, ``prediction_dt``, ``velocity_source``, the predictor's
``sensor_mount`` / ``sensor_upside_down`` (where the lidar sits) and every field of
:class:`~sogmp_ros.planner.dwa.DWAConfig` and :class:`~sogmp_ros.planner.costmap.CostmapConfig`."""
from __future__ import annotations

from dataclasses import fields

from ..planner.costmap import CostmapConfig
from ..planner.dwa import DWAConfig
from .common import float_range, int_range
from .predictor_params import SENSOR_MOUNT_PARAMETERS

_DESCRIPTIONS = {
    "max_vel_x": "maximum forward speed (m/s)", "min_vel_x": "minimum forward speed (m/s; 0: no reversing)",
    "max_vel_theta": "maximum yaw rate (rad/s)", "acc_lim_x": "forward acceleration limit (m/s^2)",
    "acc_lim_theta": "yaw acceleration limit (rad/s^2)",
    "control_period": "time the dynamic window spans (s; the control period)",
    "sim_time": "forward simulation horizon of each (v, w) sample (s)", "sim_dt": "forward simulation step (s)",
    "vx_samples": "forward speed samples in the dynamic window", "vtheta_samples": "yaw rate samples in the window",
    "goal_weight": "cost per m of geodesic distance from the trajectory end to the local goal",
    "align_weight": "cost per m of geodesic distance from the forward point (heading term)",
    "forward_point_distance": "forward point ahead of the trajectory end (m)",
    "path_weight": "cost per m from the global path (unused: the node has a goal, no path)",
    "obstacle_weight": "cost per unit of the normalised costmap cost along the trajectory",
    "obstacle_score": "mean | max of the costmap costs along a trajectory",
    "field_cost_weight": "goal field edges weigh length x (1 + this x cost / 252): progress around costly cells",
    "speed_weight": "cost per unit of (max_vel_x - v) / max_vel_x",
    "xy_goal_tolerance": "goal reached within this distance (m)",
    "lookahead": "local goal at most this far along the line to the goal (m)",
    "window_margin": "local goal stays this far inside the costmap window (m)",
    "field_stride": "geodesic goal field at this many costmap cells per field cell",
    "recovery_time": "rotate-in-place recovery at most this long before stopping (s)",
    "recovery_vel_theta": "yaw rate of the rotate-in-place recovery (rad/s)",
    "size": "side of the rolling local costmap (m)", "resolution": "costmap resolution (m/cell)",
    "robot_radius": "circular footprint radius = inscribed radius (m)",
    "inflation_radius": "inflation of observed obstacles ends here (m)",
    "cost_scaling_factor": "exponential decay of the inflation cost (1/m)",
    "obstacle_range": "scan returns further away do not mark obstacles (m)",
    "prediction_threshold": "mean-grid cells with p above this get a Gaussian cost",
    "uncertainty_threshold": "std-grid cells with sigma above this get a Gaussian cost (sigma <= 0.5)",
    "gaussian_amplitude": "Gaussian cost at a predicted/uncertain cell (0..252, below lethal)",
    "gaussian_covariance": "isotropic variance of the Gaussian cost (m^2)",
    "gaussian_cutoff": "Gaussian costs below this are dropped",
    "prediction_clearance": "predicted/uncertain cells this close to an observed obstacle get no Gaussian "
                            "(m; 0 = off, the paper's layers)",
    "prediction_timing": "horizon (the paper's: every trajectory pose meets the t + horizon grids) | matched "
                         "(each pose meets the step of its time; the node reads prediction/step_<k>/*: the predictor's "
                         "publish_steps)",
    "prediction_reject_time": "with matched timing: trajectory poses up to this far ahead (s) inside the footprint of "
                              "an obstacle predicted for their time are inadmissible (0 = off, the paper's layers)",
}
_CHOICES = {"obstacle_score": "mean, max", "prediction_timing": "horizon, matched"}


def planner_parameters() -> list:
    """[(name, default, description, descriptor fields)] of the planner node."""
    spec = [
        ("mode", "dwa_pu", "dwa (observed obstacles) | dwa_p (+ prediction) | dwa_pu (+ prediction and "
                           "uncertainty)", {"additional_constraints": "dwa, dwa_p, dwa_pu"}),
        ("control_frequency", 10.0, "control loop rate (Hz)", float_range(0.5, 100.0)),
        ("input_timeout", 0.5, "stop when odometry or the scan is older than this (s, receipt time)",
         float_range(0.01, 10.0)),
        ("prediction_timeout", 1.0, "ignore prediction grids older than this relative to the latest scan (s)",
         float_range(0.0, 10.0)),
        ("publish_costmap", True, "publish the combined costmap on `costmap` every cycle", {}),
        ("prediction_steps", 6, "with prediction_timing matched: read prediction/step_1..N (the predictor's horizon, "
                                "with its publish_steps: true)", int_range(1, 50)),
        ("prediction_dt", 0.1, "with prediction_timing matched: the predictor's dt (s); step k predicts grid stamp + "
                               "k dt where its info.map_load_time is unset (a warning if they disagree)",
         float_range(0.01, 2.0)),
        ("velocity_source", "twist", "the robot's own velocity for the dynamic window: the odometry twist, or poses "
                                     "(their motion over >= 0.1 s) for odometry whose twist is zero or wrong",
         {"additional_constraints": "twist, poses"}),
        *SENSOR_MOUNT_PARAMETERS,
    ]
    for cls in (DWAConfig, CostmapConfig):
        for f in fields(cls):
            default = f.default
            if isinstance(default, str):
                extra = {"additional_constraints": _CHOICES[f.name]}
            elif isinstance(default, int) and not isinstance(default, bool):
                extra = int_range(1, 1000)
            else:
                default = float(default)
                lo = -10.0 if f.name in ("min_vel_x",) else 0.0
                extra = float_range(lo, 1000.0)
            spec.append((f.name, default, _DESCRIPTIONS.get(f.name, f.name), extra))
    return spec
