"""The `planner` executable (`ros2 run sogmp_ros planner`): node ``sogmp_planner``.

ROS glue around the ROS-free planner core (:mod:`sogmp_ros.planner`):

    odom (Odometry) ─────────┐
    scan (LaserScan) ────────┤                                        ┌─ cmd_vel (Twist)
    goal_pose (PoseStamped) ─┼─ 10 Hz timer: CostmapBuilder + DWAPlanner ─┤
    prediction/mean ─────────┤   (mode dwa | dwa_p | dwa_pu)              └─ costmap (OccupancyGrid, for RViz)
    prediction/std ──────────┤
    prediction/step_<k>/... ─┘   (only with prediction_timing: matched; the predictor's publish_steps)

* QoS: odom and scan with the sensor-data profile; the prediction grids reliable + transient-local
  depth 1 (as the predictor publishes them); goal_pose reliable depth 10.
* Frames: grids, goal and the costmap are in the odometry frame (the Odometry header's frame_id);
  a goal or grid in another frame is rejected with a warning (no TF lookups). The scan is placed at
  the latest odometry pose moved by ``sensor_mount`` / ``sensor_upside_down`` (as the predictor's:
  where the lidar sits on the robot; default its origin).
* Safety: zero twist when the goal is reached (the goal is then cleared), when odometry or the scan
  is missing for more than ``input_timeout`` (0.5 s, node clock, i.e. receipt time) while a goal is
  active, and when no admissible trajectory exists (after at most ``recovery_time`` s of rotating in
  place). Prediction grids whose stamp is more than ``prediction_timeout`` (1 s) older than the
  latest scan's stamp are ignored (the planner then runs on the observed layer only).
* ``prediction_timing: matched``: a pose reached at time t meets step k = 1..``prediction_steps`` nearest t (topics
  ``prediction/step_<k>/mean|std``, the predictor's ``publish_steps``; time = the step's ``info.map_load_time``, or
  stamp + k ``prediction_dt`` where it is unset; a warning when the two disagree). Steps missing, stale, in another
  frame or of different predictions: the horizon's grid, with one throttled warning.
* Without a goal the node publishes nothing on cmd_vel (teleoperation is not overridden).
* ``velocity_source: poses``: the dynamic window starts from the odometry poses' motion (``core.stream.PoseVelocity``),
  not the twist, for odometry whose twist is zero or wrong. Parameters: ``nodes/planner_params.py`` (config/planner.yaml).
"""
from __future__ import annotations

import math
import sys

import numpy as np

from ..planner.costmap import MODES, CostmapBuilder, CostmapConfig
from ..planner.dwa import DWAConfig, DWAPlanner
from ..core.runtime import sensor_mount
from ..core.stream import VELOCITY_SOURCES, PoseVelocity
from .common import (StartupError, Throttle, declare_read_only, grid_from_msg, occupancy_grid_msg, run_node,
                     stamp_seconds, step_times, step_topic)
from .planner_params import planner_parameters

NODE_NAME = "sogmp_planner"

try:  # the node class needs rclpy at class definition time
    from rclpy.node import Node as _Node
except ImportError:  # pragma: no cover
    _Node = object


class PlannerNode(_Node):
    """``sogmp_planner`` (module docstring). ``**node_kwargs`` go to rclpy's Node."""

    def __init__(self, **node_kwargs):
        from geometry_msgs.msg import PoseStamped, Twist
        from nav_msgs.msg import OccupancyGrid, Odometry
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan

        super().__init__(NODE_NAME, **node_kwargs)
        try:
            self.params = declare_read_only(self, planner_parameters())
            p = self.params
            for name, choices in (("mode", MODES), ("velocity_source", VELOCITY_SOURCES)):
                if p[name] not in choices:
                    raise StartupError(f"parameter {name}={p[name]!r}: expected one of {', '.join(choices)}")
            try:
                self.dwa_cfg = DWAConfig.from_dict(p)
                self.costmap_cfg = CostmapConfig.from_dict(p)
                self.mount = sensor_mount(p["sensor_mount"], p["sensor_upside_down"])   # where the lidar sits
            except ValueError as e:
                raise StartupError(str(e)) from None
        except Exception:
            self.destroy_node()
            raise
        self.mode = p["mode"]
        self.builder = CostmapBuilder(self.costmap_cfg, self.mode)
        self.planner = DWAPlanner(self.dwa_cfg)
        self._Twist = Twist
        self.odom = None      # (pose [3], vel [2], frame_id, receipt s)
        self.pose_velocity = PoseVelocity() if p["velocity_source"] == "poses" else None   # else: the twist
        self.scan = None      # (ranges, angles, range_min, range_max, stamp s, receipt s)
        self.grids = {"mean": None, "std": None}   # name under prediction/ -> (GridMessage, stamp, frame_id, load time)
        kinds = [k for k, layer in (("mean", "prediction"), ("std", "uncertainty")) if layer in MODES[self.mode]]
        self.step_names = {kind: [step_topic(k, kind)[len("prediction/"):] for k in range(1, p["prediction_steps"] + 1)]
                           for kind in kinds if self.costmap_cfg.prediction_timing == "matched"}
        self.goal, self.state = None, "idle"   # goal [2]; state: idle | driving | stale | recovery | blocked
        self.last_result = self.last_costmap = None
        self.counts, self._throttle = {}, Throttle(5.0)

        grid_qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_cmd = self.create_publisher(Twist, "cmd_vel", 10)
        self.pub_costmap = self.create_publisher(OccupancyGrid, "costmap", grid_qos)
        self.create_subscription(Odometry, "odom", self._on_odom, qos_profile_sensor_data)
        self.create_subscription(LaserScan, "scan", self._on_scan, qos_profile_sensor_data)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, 10)
        for name in ["mean", "std"] + sum(self.step_names.values(), []):
            self.grids[name] = None
            self.create_subscription(OccupancyGrid, f"prediction/{name}", lambda m, n=name: self._on_grid(n, m), grid_qos)
        self.timer = self.create_timer(1.0 / p["control_frequency"], self._control)
        self.get_logger().info(f"mode {self.mode} (layers: observed{''.join(' + ' + x for x in MODES[self.mode])}); "
                               f"{p['control_frequency']:g} Hz; max {self.dwa_cfg.max_vel_x} m/s; "
                               f"costmap {self.costmap_cfg.size} m at {self.costmap_cfg.resolution} m")

    # ------------------------------------------------------------------ input
    def _warn(self, code: str, message: str, throttle: bool = True) -> None:
        self.counts[code] = self.counts.get(code, 0) + 1
        if not throttle or self._throttle(code)[0]:          # one line per code and 5 s, or each (rare events)
            self.get_logger().warning(message)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_odom(self, msg) -> None:
        from ..core.transforms import quaternion_to_yaw
        p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        yaw = quaternion_to_yaw(q.x, q.y, q.z, q.w)
        pose = np.array([p.x, p.y, yaw], dtype=np.float64)
        vel = np.array([tw.linear.x, tw.angular.z], dtype=np.float64)
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(vel))):
            self._warn("odom_nonfinite", f"{self.resolve_topic_name('odom')}: Odometry with non-finite pose or "
                                         f"twist rejected")
            return
        if self.pose_velocity is not None:                   # velocity_source poses: their motion, 0 at first
            vel = np.array(self.pose_velocity.update(stamp_seconds(msg.header.stamp), pose) or (0.0, 0.0))
        self.odom = (pose, vel, msg.header.frame_id or "odom", self._now())

    def _on_scan(self, msg) -> None:
        n = len(msg.ranges)
        if n == 0 or not (math.isfinite(msg.angle_min) and math.isfinite(msg.angle_increment)) \
                or msg.angle_increment == 0.0:
            self._warn("bad_scan", f"{self.resolve_topic_name('scan')}: LaserScan with {n} ranges, angle_min "
                                   f"{msg.angle_min}, angle_increment {msg.angle_increment} rejected")
            return
        ranges = np.asarray(msg.ranges, dtype=np.float64)
        angles = msg.angle_min + np.arange(n) * msg.angle_increment
        self.scan = (ranges, angles, float(msg.range_min), float(msg.range_max), stamp_seconds(msg.header.stamp),
                     self._now())

    def _on_goal(self, msg) -> None:
        frame = msg.header.frame_id
        odom_frame = self.odom[2] if self.odom is not None else None
        if frame and odom_frame and frame != odom_frame:
            self._warn("goal_frame", f"{self.resolve_topic_name('goal_pose')}: goal in frame {frame!r} rejected; "
                                     f"expected the odometry frame {odom_frame!r} (no TF lookups)", throttle=False)
            return
        g = np.array([msg.pose.position.x, msg.pose.position.y], dtype=np.float64)
        if not np.all(np.isfinite(g)):
            self._warn("goal_nonfinite", f"{self.resolve_topic_name('goal_pose')}: non-finite goal rejected", throttle=False)
            return
        self.goal = g
        self.planner.reset()
        self.state = "driving"
        self.get_logger().info(f"new goal ({g[0]:.2f}, {g[1]:.2f}) in {frame or odom_frame or 'odom'}")

    def _on_grid(self, name: str, msg) -> None:
        try:
            g = grid_from_msg(msg)
        except ValueError as e:
            self._warn(f"bad_{name}", f"{self.resolve_topic_name(f'prediction/{name}')}: {e}")
            return
        self.grids[name] = (g, stamp_seconds(msg.header.stamp), msg.header.frame_id, stamp_seconds(msg.info.map_load_time))

    # ------------------------------------------------------------------ control
    def _publish(self, v: float, w: float) -> None:
        t = self._Twist()
        t.linear.x, t.angular.z = float(v), float(w)
        self.pub_cmd.publish(t)

    def _unusable(self, item, scan_stamp: float, frame: str):
        """(code, why) when a stored grid cannot be costed now (missing, another frame, stale), else None."""
        if item is None:
            return "missing", "missing"
        if item[2] and item[2] != frame:
            return "frame", f"in frame {item[2]!r}, odometry in {frame!r}"
        age = scan_stamp - item[1]
        return ("stale", f"{age:.2f} s older than the scan") if age > self.params["prediction_timeout"] else None

    def _fresh_grid(self, name: str, scan_stamp: float, frame: str):
        item = self.grids[name]
        bad = self._unusable(item, scan_stamp, frame)
        if bad is not None and bad[0] != "missing":
            self._warn(f"{name}_{bad[0]}", f"{self.resolve_topic_name('prediction/' + name)}: grid {bad[1]}: ignored "
                                           "(planning on observed obstacles)")
        return None if bad is not None else item[0]

    def _steps(self, scan_stamp: float, frame: str):
        """(means, stds, times) of one prediction's steps for ``matched`` timing, or None (module docstring)."""
        if not self.step_names:
            return None
        items = {n: self.grids[n] for names in self.step_names.values() for n in names}
        bad = next(filter(None, (self._unusable(i, scan_stamp, frame) for i in items.values())), None)
        stamps = {i[1] for i in items.values() if i is not None}
        why = bad[1] if bad is not None else "from different predictions" if len(stamps) != 1 else None
        if why:
            self._warn("steps_incomplete", f"prediction_timing matched: {self.resolve_topic_name('prediction')}/step_"
                                           f"1..{self.params['prediction_steps']} grids {why}; costing with the horizon's grid")
            return None
        stamp, dt = stamps.pop(), self.params["prediction_dt"]
        times, agrees = step_times(stamp, [items[n][3] for n in self.step_names["mean"]], dt)
        if not agrees:
            self._warn("steps_dt", f"prediction_timing matched: the step grids predict {np.round(times - stamp, 3).tolist()} s "
                                   f"ahead (info.map_load_time), not k x prediction_dt = {dt} s: costing at the grids' times")
        grids = {kind: [items[n][0] for n in names] for kind, names in self.step_names.items()}
        return grids["mean"], grids.get("std", [None] * len(times)), times

    def _control(self) -> None:
        if self.goal is None:
            return
        now = self._now()
        timeout = self.params["input_timeout"]
        missing = [name for name, item, i in (("odom", self.odom, 3), ("scan", self.scan, 5))
                   if item is None or now - item[i] > timeout]
        if missing:
            self.state = "stale"
            self._publish(0.0, 0.0)
            self._warn("stale_input", f"stopping: no {' and no '.join(self.resolve_topic_name(m) for m in missing)} "
                                      f"for more than {timeout} s")
            return
        pose, vel, frame, _ = self.odom
        ranges, angles, rmin, rmax, scan_stamp, _ = self.scan
        mean = self._fresh_grid("mean", scan_stamp, frame) if "prediction" in MODES[self.mode] else None
        std = self._fresh_grid("std", scan_stamp, frame) if "uncertainty" in MODES[self.mode] else None
        self.last_costmap = cm = self.builder.build(pose, ranges, angles, mean, std, range_min=rmin, range_max=rmax,
                                                    steps=self._steps(scan_stamp, frame), mount=self.mount)
        self.last_result = res = self.planner.plan(pose, vel, cm, self.goal, now)
        self._publish(res.v, res.w)
        if self.params["publish_costmap"]:
            self.pub_costmap.publish(occupancy_grid_msg(cm.to_grid_message(), frame, self.get_clock().now().to_msg()))
        if res.status == "goal_reached":
            self.get_logger().info(f"goal ({self.goal[0]:.2f}, {self.goal[1]:.2f}) reached")
            self.goal, self.state = None, "idle"
        elif res.status in ("recovery", "blocked"):
            self.state = res.status
            self._warn(res.status, "no admissible trajectory: " + ("rotating in place" if res.status == "recovery" else "stopped"))
        else:
            self.state = "driving"


def main(args=None) -> int:
    import rclpy
    return run_node(PlannerNode, NODE_NAME, args, on_stop=lambda node: rclpy.ok() and node._publish(0.0, 0.0))  # stopped


if __name__ == "__main__":
    sys.exit(main())
