"""The `planner` node over real DDS (rclpy wheels; conftest keeps DDS on localhost, own domain)."""
import math
import threading
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import LaserScan

from sogmp_ros.core.occgrid import to_grid_message
from sogmp_ros.core.transforms import yaw_to_quaternion
from sogmp_ros.nodes.planner import PlannerNode, StartupError
from sogmp_ros.paths import config_file

from ros_harness import NodeHarness, wait_for

GRID_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
N_BEAMS = 360


class Harness(NodeHarness):
    """Planner node + a test node feeding odometry and scans at 20 Hz (what to send is switchable)."""

    def __init__(self, args=None, **params):
        super().__init__(PlannerNode, "sogmp_planner_test_io", args, **params)
        self.pub_odom = self.io.create_publisher(Odometry, "odom", 10)
        self.pub_scan = self.io.create_publisher(LaserScan, "scan", 10)
        self.pub_goal = self.io.create_publisher(PoseStamped, "goal_pose", 10)
        self.pub_mean = self.io.create_publisher(OccupancyGrid, "prediction/mean", GRID_QOS)
        self.lock = threading.Lock()
        self.cmds, self.costmaps = [], []
        self.io.create_subscription(Twist, "cmd_vel", lambda m: self._keep(self.cmds, (time.monotonic(), m)), 50)
        self.io.create_subscription(OccupancyGrid, "costmap", lambda m: self._keep(self.costmaps, m), GRID_QOS)
        self.pose = np.zeros(3)
        self.send = {"odom": True, "scan": True}
        self.drive = None                              # (v, w): poses on that arc from t = 0 (the twist stays 0)
        self.io.create_timer(0.05, self._tick)
        self.start()
        assert wait_for(lambda: self.pub_goal.get_subscription_count() >= 1 and self.pub_scan.get_subscription_count() >= 1
                        and self.node.pub_cmd.get_subscription_count() >= 1)

    def _keep(self, store, item):
        with self.lock:
            store.append(item)

    def _tick(self):
        stamp = self.io.get_clock().now().to_msg()
        if self.drive is not None:
            (v, w), t = self.drive, stamp.sec + 1e-9 * stamp.nanosec - self.t0
            self.pose = np.array([v / w * math.sin(w * t), v / w * (1 - math.cos(w * t)), w * t])
        if self.send["odom"]:
            m = Odometry()
            m.header.frame_id, m.header.stamp, m.child_frame_id = "odom", stamp, "base_link"
            m.pose.pose.position.x, m.pose.pose.position.y = float(self.pose[0]), float(self.pose[1])
            o = m.pose.pose.orientation
            o.x, o.y, o.z, o.w = yaw_to_quaternion(float(self.pose[2]))
            self.pub_odom.publish(m)
        if self.send["scan"]:
            s = LaserScan()
            s.header.frame_id, s.header.stamp = "base_link", stamp
            s.angle_min, s.angle_increment = -math.pi, 2 * math.pi / N_BEAMS
            s.angle_max = s.angle_min + (N_BEAMS - 1) * s.angle_increment
            s.range_min, s.range_max = 0.1, 30.0
            s.ranges = [math.inf] * N_BEAMS           # open space: no returns
            self.pub_scan.publish(s)

    def goal(self, x, y, frame="odom"):
        g = PoseStamped()
        g.header.frame_id = frame
        g.pose.position.x, g.pose.position.y = float(x), float(y)
        g.pose.orientation.w = 1.0
        self.pub_goal.publish(g)

    def cmds_since(self, t):
        with self.lock:
            return [m for (tt, m) in self.cmds if tt >= t]


@pytest.fixture
def harness():
    made = []

    def make(**params):
        made.append(Harness(**params))
        return made[-1]
    yield make
    for h in made:
        h.close()


def moving(cmds):
    return [m for m in cmds if m.linear.x > 1e-6 or abs(m.angular.z) > 1e-6]


def test_goal_odometry_scan_give_a_command_then_zero_at_the_goal(harness):
    h = harness(mode="dwa")
    t0 = time.monotonic()
    time.sleep(0.3)
    assert h.cmds_since(t0) == []                         # no goal: nothing on cmd_vel
    h.goal(2.0, 0.0)
    assert wait_for(lambda: any(m.linear.x > 0.05 for m in h.cmds_since(t0)), 5.0)
    first = moving(h.cmds_since(t0))[0]
    assert 0.0 < first.linear.x <= 0.1 + 1e-9              # the dynamic window from rest: a_v * 0.1 s
    assert wait_for(lambda: len(h.costmaps) > 0, 5.0)
    cm = h.costmaps[-1]
    assert cm.header.frame_id == "odom" and (cm.info.width, cm.info.height) == (160, 160)
    assert cm.info.resolution == pytest.approx(0.05) and max(cm.data) == 0          # open space
    # the robot arrives (odometry within the 0.3 m tolerance): a zero twist, then silence
    h.pose = np.array([1.85, 0.05, 0.0])
    t1 = time.monotonic()
    assert wait_for(lambda: h.node.goal is None, 5.0)
    after = h.cmds_since(t1)
    assert after and after[-1].linear.x == 0.0 and after[-1].angular.z == 0.0
    time.sleep(0.4)
    assert len(h.cmds_since(t1)) == len(after)            # idle: no more commands
    assert h.node.state == "idle"


def test_stale_odometry_or_scan_stops_the_robot(harness):
    h = harness(mode="dwa", input_timeout=0.5)
    h.goal(5.0, 0.0)
    t0 = time.monotonic()
    assert wait_for(lambda: any(m.linear.x > 0.05 for m in h.cmds_since(t0)), 5.0)
    for missing in ("scan", "odom"):
        h.send[missing] = False
        t1 = time.monotonic()
        assert wait_for(lambda: h.node.state == "stale", 3.0), missing
        stop_t = time.monotonic()
        assert stop_t - t1 > 0.4                          # not before the 0.5 s timeout (+- one tick)
        time.sleep(0.3)
        late = h.cmds_since(stop_t)
        assert late and all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in late), missing
        h.send[missing] = True
        t2 = time.monotonic()
        assert wait_for(lambda: any(m.linear.x > 0.0 for m in h.cmds_since(t2)), 3.0), missing
        assert h.node.state == "driving"


def grid_msg(values, stamp_ns, frame="odom", load_ns=None):
    """A robot-frame grid at the odometry origin; ``load_ns``: info.map_load_time (default: left unset)."""
    gm = to_grid_message(values, (0.0, 0.0, 0.0))
    m = OccupancyGrid()
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = stamp_ns // 10**9, stamp_ns % 10**9
    if load_ns is not None:
        m.info.map_load_time.sec, m.info.map_load_time.nanosec = load_ns // 10**9, load_ns % 10**9
    m.info.resolution, m.info.width, m.info.height = 0.1, 64, 64
    m.info.origin.position.x, m.info.origin.position.y = gm.origin_x, gm.origin_y
    m.info.origin.orientation.w = 1.0
    m.data = gm.data.astype(np.int8).tolist()
    return m


def test_prediction_grids_enter_the_costmap_unless_stale(harness):
    h = harness(mode="dwa_pu", prediction_timeout=1.0)
    h.goal(5.0, 0.0)
    g = np.zeros((64, 64))
    g[20:24, 30:34] = 0.9                                 # robot frame x 2.0..2.4, y -0.2..0.2

    def publish(age):
        h.pub_mean.publish(grid_msg(g, h.io.get_clock().now().nanoseconds - int(age * 1e9)))

    def peak_near(x, y):
        with h.lock:
            cm = h.costmaps[-1]
        col = int((x - cm.info.origin.position.x) / cm.info.resolution)
        row = int((y - cm.info.origin.position.y) / cm.info.resolution)
        return np.asarray(cm.data, dtype=np.int16).reshape(cm.info.height, cm.info.width)[row, col]

    publish(age=0.0)
    # amplitude 200 of 254 -> 1 + (200 - 1) * 97 // 251 = 77 in OccupancyGrid values (never 99/100)
    assert wait_for(lambda: h.costmaps and peak_near(2.2, 0.0) == 77, 5.0)
    publish(age=3.0)                                      # 3 s older than the scans: ignored
    n = len(h.costmaps)
    assert wait_for(lambda: len(h.costmaps) > n + 2 and peak_near(2.2, 0.0) == 0, 5.0)
    assert h.node.counts.get("mean_stale", 0) > 0


def test_matched_timing_reads_every_step_of_one_prediction(harness):
    K = 3
    h = harness(mode="dwa_p", prediction_timing="matched", prediction_steps=K, prediction_dt=0.2, prediction_timeout=5.0,
                prediction_reject_time=0.4)
    assert sorted(h.node.step_names) == ["mean"]                # dwa_p: no std steps
    pubs = [h.io.create_publisher(OccupancyGrid, f"prediction/step_{k}/mean", GRID_QOS) for k in range(1, K + 1)]
    assert wait_for(lambda: all(p.get_subscription_count() >= 1 for p in pubs), 5.0)
    h.goal(5.0, 0.0)
    # no steps yet: every pose meets the horizon grid (none here), with a warning
    assert wait_for(lambda: h.node.counts.get("steps_incomplete", 0) > 0 and h.node.last_costmap is not None, 5.0)
    assert h.node.last_costmap.timed is None

    def publish(ks, stamp_ns):
        for k in ks:              # step k: a person at robot-frame x = 1.0 + 0.5 k
            g = np.zeros((64, 64))
            i = int(round((1.0 + 0.5 * k) / 0.1))
            g[i - 1:i + 1, 31:33] = 0.9
            pubs[k - 1].publish(grid_msg(g, stamp_ns))

    ns = h.io.get_clock().now().nanoseconds
    publish([1, 2], ns)           # step 3 missing: still the fallback
    time.sleep(0.4)
    assert h.node.last_costmap.timed is None
    publish([3], ns + 10**8)      # from the next prediction (0.1 s later): still the fallback
    time.sleep(0.4)
    assert h.node.last_costmap.timed is None
    publish([3], ns)              # now all three steps carry one stamp
    assert wait_for(lambda: h.node.last_costmap.timed is not None, 5.0)
    cm = h.node.last_costmap
    assert cm.timed.shape[0] == K
    assert np.allclose(cm.timed_stamps, ns * 1e-9 + 0.2 * np.arange(1, K + 1), atol=1e-6)
    # each step's layer holds its own person (the robot is at the odometry origin, heading +x)
    for k in range(1, K + 1):
        peaks = [cm.timed[k - 1][cm.world_to_index(np.array([1.0 + 0.5 * j - 0.05]), np.array([0.0]))[:2]].max()
                 for j in range(1, K + 1)]
        assert peaks[k - 1] == 200 and all(v < 200 for j, v in enumerate(peaks) if j != k - 1), (k, peaks)
    # prediction_reject_time 0.4 s = steps 1 and 2 (dt 0.2): their persons' footprints reject poses at their times
    assert cm.timed_block.shape[0] == 2
    at = lambda k, x: bool(cm.timed_block[k][cm.world_to_index(np.array([x]), np.array([0.0]))[:2]][0])  # noqa: E731
    assert at(0, 1.45) and at(1, 1.95) and not at(0, 2.3) and not at(1, 1.2)
    t1 = ns * 1e-9 + 0.2
    assert cm.trajectory_cost(np.array([[1.45, 1.45]]), np.zeros((1, 2)), [t1, t1 + 0.2]).tolist()[0][0] == 253


def test_matched_timing_takes_the_step_times_the_grids_carry_and_one_warning_for_stale_steps(harness):
    K = 3
    h = harness(mode="dwa_p", prediction_timing="matched", prediction_steps=K, prediction_dt=0.1, prediction_timeout=1.0)
    pubs = [h.io.create_publisher(OccupancyGrid, f"prediction/step_{k}/mean", GRID_QOS) for k in range(1, K + 1)]
    assert wait_for(lambda: all(p.get_subscription_count() >= 1 for p in pubs), 5.0)
    h.goal(5.0, 0.0)
    g = np.zeros((64, 64))

    def publish(stamp_ns, dt=None):        # dt: the predictor's step spacing in info.map_load_time (None: unset)
        for k in range(1, K + 1):
            pubs[k - 1].publish(grid_msg(g, stamp_ns, load_ns=None if dt is None else stamp_ns + int(k * dt * 1e9)))

    ns = h.io.get_clock().now().nanoseconds
    publish(ns, dt=0.2)                     # a predictor at 5 Hz: the grids' times win, with a warning
    assert wait_for(lambda: h.node.last_costmap is not None and h.node.last_costmap.timed is not None, 5.0)
    assert np.allclose(h.node.last_costmap.timed_stamps, ns * 1e-9 + 0.2 * np.arange(1, K + 1), atol=1e-6)
    assert h.node.counts.get("steps_dt", 0) > 0
    n_dt = h.node.counts["steps_dt"]
    ns = h.io.get_clock().now().nanoseconds
    publish(ns, dt=0.1)                     # agrees with prediction_dt: no warning
    assert wait_for(lambda: np.allclose(h.node.last_costmap.timed_stamps, ns * 1e-9 + 0.1 * np.arange(1, K + 1),
                                        atol=1e-6), 5.0)
    time.sleep(0.3)
    n_ok = h.node.counts["steps_dt"]
    time.sleep(0.3)
    assert h.node.counts["steps_dt"] == n_ok and n_ok - n_dt <= 2   # (a tick or two in flight when the grids changed)
    publish(h.io.get_clock().now().nanoseconds - 3 * 10**9)   # 3 s older than the scans, map_load_time unset
    assert wait_for(lambda: h.node.last_costmap.timed is None, 5.0)
    # a stale prediction is one warning (steps_incomplete), not one per step grid as well
    assert h.node.counts.get("steps_incomplete", 0) > 0
    assert not any(k.startswith("step_") for k in h.node.counts), h.node.counts
    ns = h.io.get_clock().now().nanoseconds
    publish(ns)                             # map_load_time unset: stamp + k prediction_dt
    assert wait_for(lambda: h.node.last_costmap.timed is not None, 5.0)
    assert np.allclose(h.node.last_costmap.timed_stamps, ns * 1e-9 + 0.1 * np.arange(1, K + 1), atol=1e-6)


def test_velocity_source_poses_gives_the_dynamic_window_the_poses_motion():
    # odometry whose poses drive an arc at v = 0.4 m/s, w = 0.5 rad/s while its twist says 0 (a SLAM front end)
    for source, want in (("twist", (0.0, 0.0)), ("poses", (0.4, 0.5))):
        h = Harness(mode="dwa", velocity_source=source)
        try:
            t = h.io.get_clock().now().to_msg()
            h.t0, h.drive = t.sec + 1e-9 * t.nanosec, (0.4, 0.5)
            time.sleep(0.6)
            assert wait_for(lambda: h.node.odom is not None, 5.0)
            assert np.allclose(h.node.odom[1], want, atol=0.02), (source, h.node.odom[1])
        finally:
            h.close()


def test_goal_in_another_frame_is_rejected(harness):
    h = harness(mode="dwa")
    assert wait_for(lambda: h.node.odom is not None, 5.0)
    h.goal(2.0, 0.0, frame="map")
    time.sleep(0.5)
    assert h.node.goal is None and h.node.counts.get("goal_frame", 0) == 1


def test_parameters_have_descriptors_and_the_config_file_loads():
    h = Harness(args=["--ros-args", "--params-file", str(config_file("planner.yaml")), "-p", "mode:=dwa_p"])
    try:
        p = h.node.params
        assert p["mode"] == "dwa_p" and p["max_vel_x"] == 0.5 and p["vtheta_samples"] == 20
        assert h.node.dwa_cfg.max_vel_x == 0.5 and h.node.costmap_cfg.gaussian_amplitude == 200.0
        for name in ("mode", "max_vel_x", "sim_time", "vx_samples", "robot_radius", "gaussian_covariance",
                     "input_timeout", "prediction_timeout"):
            d = h.node.describe_parameter(name)
            assert d.description and d.read_only, name
        assert h.node.describe_parameter("input_timeout").floating_point_range[0].from_value == pytest.approx(0.01)
    finally:
        h.close()
    for bad in ({"mode": "fast"}, {"max_vel_x": 0.0}, {"gaussian_amplitude": 254.0}, {"prediction_timing": "later"},
                {"prediction_steps": 0}, {"prediction_reject_time": 0.6},     # (this one needs matched timing)
                {"sensor_mount": [0.1, 0.2, 0.3, 0.4]}, {"velocity_source": "imu"}):
        ctx = Context()
        rclpy.init(context=ctx)
        try:
            with pytest.raises(StartupError, match=next(iter(bad))):
                PlannerNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in bad.items()])
        finally:
            rclpy.shutdown(context=ctx)
