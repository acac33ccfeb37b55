"""The predictor node in-process over real DDS: a robot drives past walls; grids, frames, bad input, flood."""
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from nav_msgs.msg import OccupancyGrid, Odometry
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import LaserScan

import torch

from sogmp_ros.core.models import SOGMP, ModelConfig, ModelLoadError, load_model, save_model
from sogmp_ros.core.occgrid import grid_origin, to_grid_message
from sogmp_ros.core.pipeline import Predictor, seeded_generator
from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.core.transforms import quaternion_to_yaw, yaw_to_quaternion
from sogmp_ros.nodes.predictor import LatestSlot, PredictorNode, StartupError, choose_device
from sogmp_ros.paths import config_file, packaged_model

from ros_harness import NodeHarness, wait_for

pytestmark = pytest.mark.timeout(60)

REPO = Path(__file__).resolve().parents[1]
RES = 0.1
# walls (segments A -> B in the odometry frame): one along the robot's left, one across its path
WALLS = np.array([[[-5.0, 1.5], [15.0, 1.5]], [[5.5, -3.0], [5.5, 1.5]]])
V, W, TH0 = 0.5, 0.1, 0.2           # forward speed, yaw rate, initial heading
T0 = 1000.0                          # stamp of the first frame (s)
FULL = dict(angle_min=-math.pi, angle_increment=2 * math.pi / 720, n=720)
OTHER = dict(angle_min=-math.radians(135), angle_increment=math.radians(270) / 360, n=360)


def robot_pose(t):
    """Exact arc with constant v, w from (0, 0, TH0) at t = 0 (t relative to T0)."""
    th = TH0 + W * t
    return np.array([(V / W) * (math.sin(th) - math.sin(TH0)), -(V / W) * (math.cos(th) - math.cos(TH0)), th])


def ray_ranges(pose, layout, range_max=10.0):
    """Analytic ranges [N] of beams from ``pose`` against WALLS (inf: no hit within range_max)."""
    b = layout["angle_min"] + np.arange(layout["n"]) * layout["angle_increment"] + pose[2]
    u = np.stack([np.cos(b), np.sin(b)], -1)                             # [N, 2]
    c = pose[:2]
    best = np.full(layout["n"], np.inf)
    for a, bb in WALLS:                                                  # 2 segments, vectorised over beams
        d = bb - a
        den = u[:, 0] * d[1] - u[:, 1] * d[0]
        ac = a - c
        with np.errstate(divide="ignore", invalid="ignore"):
            r = (ac[0] * d[1] - ac[1] * d[0]) / den
            s = (ac[0] * u[:, 1] - ac[1] * u[:, 0]) / den
        hit = (np.abs(den) > 1e-12) & (r > 0) & (s >= 0) & (s <= 1) & (r <= range_max)
        best = np.where(hit & (r < best), r, best)
    return best


def predicted_pose(t, horizon, dt=0.1):
    """Eq. 10 from the odometry at t (the node's reference frame)."""
    x, y, th = robot_pose(t)
    s = horizon * dt
    return np.array([x + V * math.cos(th) * s, y + V * math.sin(th) * s, th + W * s])


def expected_cells(t, layout, horizon, margin=1e-3):
    """Cells (i, j) the newest scan at t occupies in the predicted frame: (certain, possible) sets;
    'possible' adds the cells of points within ``margin`` cells of a boundary (float32 rounding)."""
    pose = robot_pose(t)
    r = ray_ranges(pose, layout).astype(np.float32).astype(np.float64)
    ok = np.isfinite(r)
    b = layout["angle_min"] + np.arange(layout["n"]) * layout["angle_increment"] + pose[2]
    px, py = pose[0] + r[ok] * np.cos(b[ok]), pose[1] + r[ok] * np.sin(b[ok])
    ref = predicted_pose(t, horizon)
    c, s = math.cos(ref[2]), math.sin(ref[2])
    lx = (c * (px - ref[0]) + s * (py - ref[1])) / RES
    ly = (-s * (px - ref[0]) + c * (py - ref[1]) + 3.2) / RES
    certain, possible = set(), set()
    for dx in (-margin, 0.0, margin):
        for dy in (-margin, 0.0, margin):
            i, j = np.floor(lx + dx).astype(int), np.floor(ly + dy).astype(int)
            keep = (i >= 0) & (i < 64) & (j >= 0) & (j < 64)
            cells = set(zip(i[keep].tolist(), j[keep].tolist()))
            possible |= cells
            if dx == 0.0 and dy == 0.0:
                fi, fj = lx - np.floor(lx), ly - np.floor(ly)
                sure = keep & (fi > margin) & (fi < 1 - margin) & (fj > margin) & (fj < 1 - margin)
                certain = set(zip(i[sure].tolist(), j[sure].tolist()))
    return certain, possible


def grid_of(msg):
    """OccupancyGrid -> int array [i, j] (i along the grid's x = columns)."""
    return np.asarray(msg.data, dtype=np.int16).reshape(msg.info.height, msg.info.width).T


def stamp_s(msg):
    """A message's header stamp [s], or a builtin_interfaces Time's."""
    t = getattr(msg, "header", None)
    t = msg if t is None else t.stamp
    return t.sec + t.nanosec * 1e-9


def rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("models")
    paths = {}
    for t in ("sogmp", "sogmp++"):
        torch.manual_seed(0)
        model = SOGMP(ModelConfig(model_type=t))
        with torch.no_grad():       # sharpen the random weights: outputs then depend on inputs and noise
            for p in model.parameters():
                p.mul_(2.0)
        paths[t] = save_model(d / f"{t.replace('+', 'p')}.pt", model, {})
    bad = d / "corrupt.pt"
    bad.write_bytes(b"PK\x03\x04 this is not a torch file")
    paths["corrupt"] = bad
    return paths


class Harness(NodeHarness):
    """Predictor node + a test node on one context, spun by a SingleThreadedExecutor in a thread."""

    def __init__(self, args=None, **params):
        super().__init__(PredictorNode, "sogmp_test_io", args, **params)
        self.scan_pub = self.io.create_publisher(LaserScan, "scan", 10)
        self.odom_pub = self.io.create_publisher(Odometry, "odom", 50)
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        self.got = {k: [] for k in ("mean", "std", "input", "local_map")}
        self.lock = threading.Lock()
        for k in self.got:
            self.io.create_subscription(OccupancyGrid, f"prediction/{k}", self._keep(k), qos)
        self.diag = []
        from diagnostic_msgs.msg import DiagnosticArray
        self.io.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self.diag.append(m), 10)
        self.start()
        assert wait_for(lambda: self.scan_pub.get_subscription_count() >= 1
                        and self.node.pub_mean.get_subscription_count() >= 1, 10)

    def listen(self, topic):
        """Also keep the messages of ``prediction/<topic>`` in ``got[topic]``."""
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        with self.lock:
            self.got[topic] = []
        self.io.create_subscription(OccupancyGrid, f"prediction/{topic}", self._keep(topic), qos)

    def _keep(self, k):
        def cb(msg):
            with self.lock:
                self.got[k].append(msg)
        return cb

    def n(self, k):
        with self.lock:
            return len(self.got[k])

    def send_odom(self, t, pose=None, frame="odom", v=V, w=W):
        pose = robot_pose(t - T0) if pose is None else pose
        m = Odometry()
        m.header.frame_id, m.child_frame_id = frame, "base_link"
        ns = int(round(t * 1e9))
        m.header.stamp.sec, m.header.stamp.nanosec = ns // 10**9, ns % 10**9
        m.pose.pose.position.x, m.pose.pose.position.y = float(pose[0]), float(pose[1])
        qx, qy, qz, qw = yaw_to_quaternion(float(pose[2])) if np.isfinite(pose[2]) else (0, 0, math.nan, 1)
        o = m.pose.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        m.twist.twist.linear.x, m.twist.twist.angular.z = v, w
        self.odom_pub.publish(m)

    def send_scan(self, t, layout=FULL, ranges=None, intensities=0):
        m = LaserScan()
        m.header.frame_id = "laser"
        ns = int(round(t * 1e9))
        m.header.stamp.sec, m.header.stamp.nanosec = ns // 10**9, ns % 10**9
        m.angle_min, m.angle_increment = layout["angle_min"], layout["angle_increment"]
        m.angle_max = layout["angle_min"] + (layout["n"] - 1) * layout["angle_increment"]
        m.range_min, m.range_max = 0.05, 10.0
        r = ray_ranges(robot_pose(t - T0), layout) if ranges is None else ranges
        m.ranges = np.asarray(r, dtype=np.float32).tolist()
        m.intensities = [1.0] * intensities
        self.scan_pub.publish(m)

    def frame(self, t, layout=FULL, pace=0.04, **kw):
        """Odometry at t - 0.05 and t, then the scan at t (paced in wall time)."""
        self.send_odom(t - 0.05)
        self.send_odom(t)
        self.send_scan(t, layout, **kw)
        time.sleep(pace)


@pytest.fixture
def harness(model_files):
    made = []

    def make(**params):
        params.setdefault("model_path", str(model_files["sogmp++"]))
        made.append(Harness(**params))
        return made[-1]
    yield make
    for h in made:
        h.close()


def test_grids_after_full_buffer_in_odom_frame_at_predicted_pose(harness):
    H = 3
    h = harness(num_samples=4, horizon=H, publish_debug=True, seed=5)
    stamps = T0 + 0.1 * np.arange(12)
    for t in stamps[:9]:
        h.frame(t)
    assert wait_for(lambda: len(h.node.buffer) == 9, 5)
    time.sleep(0.3)
    assert h.n("mean") == h.n("std") == h.n("input") == 0 and h.node.counts["windows"] == 0
    h.frame(stamps[9])
    assert wait_for(lambda: h.n("local_map") >= 1 and h.n("std") >= 1 and h.n("input") >= 1, 20)
    mean, std, inp, lmap = (h.got[k][0] for k in ("mean", "std", "input", "local_map"))
    t = stamps[9]
    ref = predicted_pose(t - T0, H)
    ox, oy, oyaw = grid_origin(ref)
    for m in (mean, std, inp, lmap):
        assert m.header.frame_id == "odom"
        assert m.header.stamp.sec == int(t) and abs(m.header.stamp.nanosec - round((t % 1) * 1e9)) <= 1
        assert (m.info.width, m.info.height) == (64, 64) and m.info.resolution == pytest.approx(RES)
        assert m.info.origin.position.x == pytest.approx(ox, abs=1e-4)
        assert m.info.origin.position.y == pytest.approx(oy, abs=1e-4)
        q = m.info.origin.orientation
        assert quaternion_to_yaw(q.x, q.y, q.z, q.w) == pytest.approx(oyaw, abs=1e-5)
    g_mean, g_std = grid_of(mean), grid_of(std)
    assert g_mean.min() >= 0 and g_mean.max() <= 100 and g_std.min() >= 0 and g_std.max() <= 100
    # the debug input grid: exactly the cells the newest scan's wall points fall in
    occupied = set(zip(*np.nonzero(grid_of(inp) == 100)))
    assert set(np.unique(grid_of(inp)).tolist()) <= {0, 100}
    certain, possible = expected_cells(t - T0, FULL, H)
    assert len(certain) > 60
    assert certain <= occupied <= possible
    # ... and, through info.origin (with its yaw), every occupied cell lies on a wall
    i, j = np.array(sorted(occupied)).T
    lx, ly = (i + 0.5) * RES, (j + 0.5) * RES
    wx = ox + math.cos(oyaw) * lx - math.sin(oyaw) * ly
    wy = oy + math.sin(oyaw) * lx + math.cos(oyaw) * ly
    dist = np.full(len(wx), np.inf)
    for a, b in WALLS:
        d = b - a
        s = np.clip(((wx - a[0]) * d[0] + (wy - a[1]) * d[1]) / (d @ d), 0, 1)
        dist = np.minimum(dist, np.hypot(wx - a[0] - s * d[0], wy - a[1] - s * d[1]))
    assert dist.max() <= RES / math.sqrt(2) + 1e-6
    # the local static map (SOGMP++) covers the wall cells of the newest scan
    assert (grid_of(lmap)[tuple(np.array(sorted(certain)).T)] > 50).mean() > 0.9
    # seeded: the same grids as the shared pipeline gives for that window with seeded_generator(5, stamp)
    model, _ = load_model(h.node.model_path, "sogmp++")
    ts = stamps[:10] - T0
    win = [torch.from_numpy(np.stack(x))[None] for x in ([ray_ranges(robot_pose(tk), FULL).astype(np.float32) for tk in ts],
                                                          [robot_pose(tk) for tk in ts], [[V, W]] * 10)]
    ns = int(round(t * 1e9))
    pred = Predictor(model).predict(win[0], ScanLayout.from_fields(FULL["angle_min"], FULL["angle_increment"], 720, 0.05, 10.0),
                                    win[1], win[2], H, 4, generator=seeded_generator(5, ns))
    ref_mean = to_grid_message(pred.mean[0], pred.observation.reference[0].double().numpy()).data
    assert np.abs(np.asarray(mean.data, dtype=np.int16) - ref_mean).max() <= 1
    other = Predictor(model).predict(win[0], ScanLayout.from_fields(FULL["angle_min"], FULL["angle_increment"], 720, 0.05, 10.0),
                                     win[1], win[2], H, 4, generator=seeded_generator(6, ns))
    assert np.abs(np.asarray(mean.data, dtype=np.int16) - to_grid_message(other.mean[0], ref).data).max() > 1
    # a later window moves the origin with the robot
    for t2 in stamps[10:]:
        h.frame(t2)
    assert wait_for(lambda: any(stamp_s(m) == pytest.approx(stamps[-1], abs=1e-6) for m in list(h.got["mean"])), 20)
    last = [m for m in h.got["mean"] if stamp_s(m) == pytest.approx(stamps[-1], abs=1e-6)][0]
    assert last.info.origin.position.x == pytest.approx(grid_origin(predicted_pose(stamps[-1] - T0, H))[0], abs=1e-4)
    assert wait_for(lambda: any(s.values for m in h.diag for s in m.status), 5)
    keys = {kv.key for m in h.diag for s in m.status for kv in s.values}
    assert {"latency_ms", "rate_hz", "dropped_windows"} <= keys


def test_every_step_is_published_with_publish_steps(harness):
    H = 3
    h = harness(num_samples=4, horizon=H, seed=5, publish_steps=True)
    names = [f"step_{k}/{kind}" for k in range(1, H + 1) for kind in ("mean", "std")]
    for name in names:
        h.listen(name)
    assert wait_for(lambda: all(pub.get_subscription_count() >= 1 for pair in h.node.pub_steps for pub in pair), 10)
    assert len(h.node.pub_steps) == H
    stamps = T0 + 0.1 * np.arange(10)
    for t in stamps:
        h.frame(t)
    assert wait_for(lambda: h.n("mean") >= 1 and all(h.n(n) >= 1 for n in names), 20)
    mean = h.got["mean"][0]
    for name in names:       # one prediction: the newest scan's stamp and the t + horizon grid's origin for every step
        m = h.got[name][0]
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (mean.header.stamp.sec, mean.header.stamp.nanosec)
        assert m.header.frame_id == "odom" and m.info.origin == mean.info.origin and len(m.data) == 64 * 64
        k = int(name.split("/")[0][len("step_"):])   # info.map_load_time: the time step k predicts, stamp + k dt
        assert stamp_s(m.info.map_load_time) == pytest.approx(stamps[-1] + 0.1 * k, abs=1e-6), name
    assert stamp_s(mean.info.map_load_time) == pytest.approx(stamps[-1], abs=1e-6)  # the other grids: their stamp
    assert list(h.got[f"step_{H}/mean"][0].data) == list(mean.data)            # the last step is the horizon's grid
    assert list(h.got[f"step_{H}/std"][0].data) == list(h.got["std"][0].data)
    # each step: the same draws as the shared pipeline's return_steps for that window and seed
    model, _ = load_model(h.node.model_path, "sogmp++")
    ts = stamps - T0
    win = [torch.from_numpy(np.stack(x))[None] for x in ([ray_ranges(robot_pose(tk), FULL).astype(np.float32) for tk in ts],
                                                          [robot_pose(tk) for tk in ts], [[V, W]] * 10)]
    layout = ScanLayout.from_fields(FULL["angle_min"], FULL["angle_increment"], 720, 0.05, 10.0)
    pred = Predictor(model).predict(win[0], layout, win[1], win[2], H, 4,
                                    generator=seeded_generator(5, int(round(stamps[-1] * 1e9))), return_steps=True)
    ref = pred.observation.reference[0].double().numpy()
    diffs = []
    for k in range(H):
        want = to_grid_message(pred.mean_steps[0, k], ref).data
        got = np.asarray(h.got[f"step_{k + 1}/mean"][0].data, dtype=np.int16)
        assert np.abs(got - want).max() <= 1, k
        diffs.append(np.abs(got - np.asarray(mean.data, dtype=np.int16)).max())
    assert max(diffs[:-1]) > 1                              # the earlier steps are not copies of the horizon's grid


def test_planner_with_matched_timing_uses_the_predictors_steps(harness):
    """The two nodes wired as on the robot: publish_steps -> prediction_timing matched (dwa_pu)."""
    from geometry_msgs.msg import PoseStamped

    from sogmp_ros.nodes.planner import PlannerNode
    h = harness(num_samples=4, horizon=6, seed=5, publish_steps=True)
    planner = PlannerNode(context=h.ctx, parameter_overrides=[Parameter("prediction_timing", value="matched"),
                                                              Parameter("prediction_timeout", value=5.0)])
    try:
        h.ex.add_node(planner)
        goal_pub = h.io.create_publisher(PoseStamped, "goal_pose", 10)
        assert wait_for(lambda: goal_pub.get_subscription_count() >= 1
                        and h.node.pub_steps[-1][1].get_subscription_count() >= 1, 10)
        goal = PoseStamped()
        goal.header.frame_id = "odom"
        goal.pose.position.x, goal.pose.orientation.w = 3.0, 1.0
        goal_pub.publish(goal)
        def matched():
            return planner.last_costmap is not None and planner.last_costmap.timed is not None
        for t in T0 + 0.1 * np.arange(150):       # frames keep coming (the planner stops on inputs older than 0.5 s)
            h.frame(t, pace=0.1)
            if matched():
                break
        assert matched()
        cm = planner.last_costmap
        assert cm.timed.shape[0] == 6 and np.all(np.diff(cm.timed_stamps) == pytest.approx(0.1))
        with h.lock:        # step 1 predicts the scan 0.1 s after the stamp of one of the published predictions
            assert any(abs(stamp_s(m) + 0.1 - cm.timed_stamps[0]) < 1e-6 for m in h.got["mean"])
    finally:
        h.ex.remove_node(planner)
        idle = h.ex.create_task(lambda: None)   # runs after a planner callback already in flight
        wait_for(idle.done, 5)
        planner.destroy_node()


@pytest.mark.skipif(not packaged_model("sogmp++").is_file(), reason="no packaged (trained) SOGMP++ model yet")
def test_trained_model_mean_grid_shows_the_walls(harness):
    h = harness(model_path="", num_samples=8, horizon=6, seed=1)
    stamps = T0 + 0.1 * np.arange(10)
    for t in stamps:
        h.frame(t)
    assert wait_for(lambda: h.n("mean") >= 1, 30)
    g = grid_of(h.got["mean"][-1]) / 100.0
    certain, _ = expected_cells(stamps[-1] - T0, FULL, 6)
    wall = np.zeros((64, 64), bool)
    wall[tuple(np.array(sorted(certain)).T)] = True
    near = np.zeros_like(wall)
    for di in range(-3, 4):
        for dj in range(-3, 4):
            near |= np.roll(np.roll(wall, di, 0), dj, 1)
    assert g[wall].mean() > 3 * g[~near].mean()


def test_bad_input_warns_skips_and_recovers(harness, capfd):
    h = harness(num_samples=2, horizon=2)
    # mismatched intensities: rejected
    h.send_scan(T0, intensities=7)
    assert wait_for(lambda: h.node.counts["intensities_mismatch"] == 1, 5)
    # another layout (360 beams over 270 deg) with NaN, inf and negative ranges works
    t = T0 + 0.1 * np.arange(10)
    for k, tk in enumerate(t):
        r = ray_ranges(robot_pose(tk - T0), OTHER).astype(np.float32)
        r[k::7], r[k + 1::11], r[k + 2::13] = np.nan, np.inf, -1.0
        h.frame(tk, OTHER, ranges=r)
    assert wait_for(lambda: any(stamp_s(m) == pytest.approx(t[-1], abs=1e-6) for m in list(h.got["mean"])), 20)
    assert h.node.buffer.layout.num_beams == 360
    # odometry goes silent for 1 s of stamps, then a NaN pose: skipped scans, no grid for those stamps
    silent = t[-1] + 0.05 + 0.1 * np.arange(1, 11)      # first one 0.15 s after the odometry: > max_extrapolation
    for tk in silent:
        h.send_scan(tk)
        time.sleep(0.03)
    h.send_odom(silent[-1] + 0.05, pose=np.array([np.nan, 0.0, 0.0]))
    h.send_odom(silent[-1] + 0.06, pose=np.array([0.0, 0.0, np.nan]))
    assert wait_for(lambda: h.node.counts["odom_nan"] == 2 and h.node.counts["odom_stale"] >= 5, 5)
    assert h.node.counts["layout_changed"] == 1   # the 720-beam scans after the 360-beam ones
    # time jumps backwards (bag loop): reset, then predictions from the new time line
    t2 = 50.0 + 0.1 * np.arange(10)
    for tk in t2:
        h.frame(tk, pace=0.03)
    assert wait_for(lambda: any(stamp_s(m) == pytest.approx(t2[-1], abs=1e-6) for m in list(h.got["mean"])), 20)
    assert h.node.counts["time_backwards"] == 1
    stamps = [stamp_s(m) for m in h.got["mean"]]
    assert not any(silent[0] - 1e-6 <= s <= silent[-1] + 1e-6 for s in stamps)
    assert h.node._worker.is_alive() and h.node.counts["inference_error"] == 0
    err = capfd.readouterr().err
    for phrase in ("intensities rejected", "odometry", "non-finite", "jumped backwards", "layout changed"):
        assert phrase in err, phrase


def test_auto_that_never_judged_warns_at_shutdown_for_a_scan_matched_model(harness, model_files, tmp_path, capfd):
    # a model whose card says it learned on scan-matched poses, run with the default pose_source (auto) on a stream
    # too short to judge (12 frames < auto_frames): the frames kept the odometry's poses, said once at shutdown
    torch.manual_seed(0)
    sm = save_model(tmp_path / "sm.pt", SOGMP(ModelConfig(model_type="sogmp++")), {"pose_source": "scan-match"})
    for path, warned in ((sm, True), (model_files["sogmp++"], False)):
        h = harness(model_path=str(path), num_samples=1, horizon=1)
        assert h.node.cfg["pose_source"] == "auto"
        for tk in T0 + 0.1 * np.arange(12):
            h.frame(tk)
        assert wait_for(lambda: h.n("mean") >= 1, 20) and h.node.buffer.pose_source_used is None
        h.node.close()
        err = capfd.readouterr().err
        assert ("pose_source auto never judged" in err and "pose_source=scan-match" in err) == warned, err
        h.node.close()   # a second call (as the fixture's teardown makes) does nothing: no second warning
        assert "never judged" not in capfd.readouterr().err
    # two concurrent calls: the second, made while the first is still stopping the worker, returns at once
    h = harness(model_path=str(sm), num_samples=1, horizon=1)
    inside, release, real_close = threading.Event(), threading.Event(), h.node.slot.close
    h.node.slot.close = lambda: (inside.set(), release.wait(10), real_close())
    first = threading.Thread(target=h.node.close)
    first.start()
    assert inside.wait(10)
    h.node.close()                                      # does not wait for the first call, and does not warn again
    assert first.is_alive()
    release.set()
    first.join(10)
    assert not first.is_alive() and not h.node._worker.is_alive()
    assert capfd.readouterr().err.count("pose_source auto never judged") == 1


def test_scan_flood_is_decimated_and_memory_stays_bounded(harness):
    h = harness(num_samples=2, horizon=1)
    t, k, sizes = T0, 0, []
    # warm-up: a full window and a first prediction
    while h.node.counts["published"] < 1 and k < 400:
        t = T0 + 0.025 * k
        h.send_odom(t)
        h.send_scan(t + 0.001)
        k += 1
        time.sleep(0.025)
    assert h.node.counts["published"] >= 1
    rss0, pub0, scans0 = rss_mb(), h.node.counts["published"], h.node.buffer.counts.copy()
    start = time.monotonic()
    # 40 Hz scans, 80 Hz odometry: for 3 s, and on until 3 more predictions (however slow the CPU is)
    while time.monotonic() < start + 3.0 or (h.node.counts["published"] - pub0 < 3 and time.monotonic() < start + 30):
        t = T0 + 0.025 * k
        h.send_odom(t - 0.0125)
        h.send_odom(t)
        h.send_scan(t + 0.001)
        k += 1
        sizes.append(h.node.queue_sizes())
        time.sleep(0.025)
    time.sleep(0.2)
    c = h.node.buffer.counts
    accepted, decimated = c["accepted"] - scans0["accepted"], c["decimated"] - scans0["decimated"]
    assert accepted >= 10 and 2.5 * accepted <= decimated <= 3.5 * accepted + 4   # every 4th scan kept
    assert h.node.counts["published"] - pub0 >= 3                                   # still predicting
    assert max(s["slot"] for s in sizes) <= LatestSlot.capacity
    assert max(s["pending_scans"] for s in sizes) <= 3
    assert max(s["odom_samples"] for s in sizes) <= 2.0 * 80 + 3
    assert max(s["frames"] for s in sizes) <= 10
    windows, published, dropped = (h.node.counts["windows"], h.node.counts["published"], h.node.slot.dropped)
    # each window was published, dropped, or is still in the slot / being predicted
    assert windows - 2 <= published + dropped <= windows
    assert rss_mb() - rss0 < 60.0


def test_parameters_have_descriptors_and_the_config_file_loads(model_files):
    h = Harness(args=["--ros-args", "--params-file", str(config_file("predictor.yaml")),
                      "-p", f"model_path:={model_files['sogmp++']}", "-p", "num_samples:=3"])
    try:
        n = h.node
        assert n.cfg["num_samples"] == 3 and n.cfg["horizon"] == 6 and n.cfg["dt"] == 0.1
        assert n.cfg["model_type"] == "sogmp++" and n.cfg["seed"] == -1 and n.cfg["publish_debug"] is False and n.cfg["publish_steps"] is False
        assert n.cfg["compile"] is False and not n.predictor.compiled
        for name in ("model_type", "model_path", "num_samples", "horizon", "history", "dt", "device",
                     "precision", "compile", "seed", "publish_debug", "publish_steps"):
            d = n.describe_parameter(name)
            assert d.description and d.read_only, name
        assert n.describe_parameter("num_samples").integer_range[0].from_value == 1
        assert n.describe_parameter("dt").floating_point_range[0].to_value == 2.0
        assert n.device_note.startswith("cpu fp32")
        assert n.cfg["publish_costmap"] is True and n.cfg["costmap_mode"] == "dwa_pu"
        assert n.costmap_cfg.resolution == 0.05 and n.costmap_cfg.gaussian_amplitude == 200.0
    finally:
        h.close()


def msg_to_core(msg):
    from sogmp_ros.core.occgrid import GridMessage
    q = msg.info.origin.orientation
    return GridMessage(width=msg.info.width, height=msg.info.height, resolution=msg.info.resolution,
                       origin_x=msg.info.origin.position.x, origin_y=msg.info.origin.position.y,
                       origin_yaw=quaternion_to_yaw(q.x, q.y, q.z, q.w), data=np.asarray(msg.data, dtype=np.int8))


def test_nav2_costmap_reaches_a_late_transient_local_subscriber(harness):
    """prediction/costmap: reliable + transient-local depth 1, so a costmap node that subscribes after the
    prediction was published still gets the latest grid; it is the function of that prediction's mean and
    std (planner/nav2.py), axis-aligned in the odometry frame on the 0.05 m lattice."""
    from sogmp_ros.planner.costmap import CostmapConfig
    from sogmp_ros.planner.nav2 import prediction_costmap
    h = harness(num_samples=4, horizon=3, seed=2)
    stamps = T0 + 0.1 * np.arange(11)
    for t in stamps:
        h.frame(t)
    last = lambda: [m for m in list(h.got["mean"]) if stamp_s(m) == pytest.approx(stamps[-1], abs=1e-6)]  # noqa: E731
    assert wait_for(lambda: bool(last()) and any(stamp_s(m) == pytest.approx(stamps[-1], abs=1e-6)
                                                 for m in list(h.got["std"])), 20)
    time.sleep(0.2)
    got = []
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    h.io.create_subscription(OccupancyGrid, "/prediction/costmap", got.append, qos)   # joins late
    assert wait_for(lambda: len(got) >= 1, 10)
    cm = got[-1]
    assert len(got) == 1 and stamp_s(cm) == pytest.approx(stamps[-1], abs=1e-6)      # the last one only
    assert cm.header.frame_id == "odom" and cm.info.resolution == pytest.approx(0.05)
    q = cm.info.origin.orientation
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    for o in (cm.info.origin.position.x, cm.info.origin.position.y):
        assert abs(o / 0.05 - round(o / 0.05)) < 1e-6
    std = [m for m in list(h.got["std"]) if stamp_s(m) == pytest.approx(stamps[-1], abs=1e-6)][0]
    want = prediction_costmap(msg_to_core(last()[0]), msg_to_core(std), CostmapConfig(resolution=0.05))
    assert (cm.info.width, cm.info.height) == (want.width, want.height)
    assert np.array_equal(np.asarray(cm.data, dtype=np.int8), want.data)
    v = np.asarray(cm.data, dtype=np.int16)
    assert v.max() <= 98 and (v >= 0).mean() > 0.5 and (v > 0).any()


def test_bad_model_or_parameters_fail_with_one_line(model_files, tmp_path):
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        cases = [({"model_path": str(tmp_path / "nope.pt")}, ModelLoadError, "model file not found"),
                 ({"model_path": str(model_files["corrupt"])}, ModelLoadError, "not a readable torch file"),
                 ({"model_path": str(model_files["sogmp"])}, ModelLoadError, "model type is 'sogmp'"),
                 ({"model_path": str(model_files["sogmp"]), "model_type": "big"}, StartupError, "model_type"),
                 ({"model_path": str(model_files["sogmp++"]), "num_samples": 0}, StartupError, "num_samples"),
                 ({"model_path": str(model_files["sogmp++"]), "dt": 1}, StartupError, "dt"),
                 ({"model_path": str(model_files["sogmp++"]), "device": "tpu"}, StartupError, "device"),
                 ({"model_path": str(model_files["sogmp++"]), "velocity_source": "gps"}, StartupError,
                  "velocity_source"),
                 ({"model_path": str(model_files["sogmp++"]), "pose_source": "icp"}, StartupError, "pose_source"),
                 ({"model_path": str(model_files["sogmp++"]), "sensor_mount": [0.3, 0.0]}, StartupError, "sensor_mount"),
                 ({"model_path": str(model_files["sogmp++"]), "sensor_mount": [0.3, float("nan"), 0.0]}, StartupError,
                  "sensor_mount"),
                 ({"model_path": str(model_files["sogmp++"]), "sensor_mount": "ahead"}, StartupError, "sensor_mount")]
        for params, exc, phrase in cases:
            with pytest.raises(exc) as e:
                PredictorNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
            msg = str(e.value)
            assert phrase in msg and "\n" not in msg, msg
            if exc is ModelLoadError:
                assert params["model_path"] in msg and "sogmp++" in msg   # names the file and what was expected
    finally:
        rclpy.shutdown(context=ctx)


def test_choose_device():
    assert choose_device("auto", "fp32", True)[:2] == ("cuda", "fp16")
    assert choose_device("auto", "bf16", True)[:2] == ("cuda", "bf16")
    assert choose_device("auto", "fp32", False)[:2] == ("cpu", "fp32")
    assert choose_device("auto", "bf16", False)[:2] == ("cpu", "bf16")
    assert choose_device("auto", "fp16", False)[:2] == ("cpu", "fp32")
    assert choose_device("cuda", "fp32", True)[:2] == ("cuda", "fp32")
    for args in (("cuda", "fp32", False), ("cpu", "fp16", False), ("gpu", "fp32", True), ("cpu", "int8", False)):
        with pytest.raises(StartupError):
            choose_device(*args)
