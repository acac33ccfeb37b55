"""FrameBuffer: decimation by stamp, odometry pairing, skip reasons and resets (no ROS)."""
import math

import numpy as np
import pytest

from sogmp_ros.core.scan import ScanLayout
from sogmp_ros.core.stream import WARNING_CODES, FrameBuffer

L = ScanLayout.from_fields(-math.pi / 2, math.pi / 179, 180, 0.05, 10.0)
L720 = ScanLayout.from_fields(-math.pi, 2 * math.pi / 720, 720, 0.05, 10.0)


def ranges(n=180, value=2.0):
    return np.full(n, value, dtype=np.float32)


HEADING = -0.38
TWIST = (0.5, 0.0)      # what line_pose does: 0.5 m/s forward, no turn (the twist check agrees with it)


def line_pose(t):
    """A robot driving straight at 0.5 m/s along heading -0.38 rad (interpolation is exact)."""
    return np.array([0.5 * t * math.cos(HEADING), 0.5 * t * math.sin(HEADING), HEADING])


def feed(buf, scan_stamps, odom_stamps, pose=line_pose, twist=TWIST, layout=L):
    """Messages in stamp order (odometry first on ties); returns every notice."""
    events = sorted([(t, 0) for t in odom_stamps] + [(t, 1) for t in scan_stamps])
    notices = []
    for t, kind in events:
        up = buf.add_odom(t, pose(t), twist) if kind == 0 else buf.add_scan(t, ranges(layout.num_beams), layout)
        notices += up.notices
    return notices


def accepted_stamps(notices):
    return [n.stamp for n in notices if n.code == "accepted"]


def test_40hz_lidar_is_decimated_to_every_100ms_by_stamp():
    buf = FrameBuffer(history=10, dt=0.1)
    rng = np.random.default_rng(0)
    scans = np.arange(60) * 0.025 + 100.0 + rng.uniform(-0.002, 0.002, 60)   # 40 Hz, +-2 ms jitter
    odom = np.arange(0, 1.6, 0.01) + 99.99
    notices = feed(buf, scans, odom)
    got = accepted_stamps(notices)
    np.testing.assert_allclose(got, scans[::4])                                # exactly every 4th scan
    assert sum(n.code == "decimated" for n in notices) == 60 - 15
    w = buf.window()
    np.testing.assert_allclose(w.stamps, scans[::4][-10:])
    assert not any(n.warning for n in notices)


def test_20hz_and_irregular_10hz_stamps():
    buf = FrameBuffer(dt=0.1)
    scans = 5.0 + np.arange(30) * 0.05                                         # 20 Hz -> every 2nd
    got = accepted_stamps(feed(buf, scans, np.arange(4.9, 6.6, 0.02)))
    np.testing.assert_allclose(got, scans[::2])
    buf = FrameBuffer(dt=0.1)
    gaps = np.array([0.098, 0.102, 0.085, 0.115, 0.098] * 3)                   # irregular ~10 Hz: keep all
    scans = 7.0 + np.concatenate([[0.0], np.cumsum(gaps)])
    got = accepted_stamps(feed(buf, scans, np.arange(6.9, 8.8, 0.02)))
    np.testing.assert_allclose(got, scans)


def test_30hz_lidar_keeps_every_third_scan():
    buf = FrameBuffer(dt=0.1)
    rng = np.random.default_rng(3)
    scans = 2.0 + np.arange(90) / 30.0 + rng.uniform(-0.003, 0.003, 90)
    got = accepted_stamps(feed(buf, scans, np.arange(1.95, 5.1, 0.01)))
    np.testing.assert_allclose(got, scans[::3])


@pytest.mark.parametrize("hz", [9.0, 10.0, 11.0])
def test_jittery_9_to_11hz_lidar_keeps_at_least_97_percent(hz):
    """A logged lidar whose stamps jitter by +-25 ms around its period (the shipped real bags:
    56-144 ms intervals around 98 ms) and that has the odd pair of scans 5 ms apart."""
    rng = np.random.default_rng(int(hz))
    n = 400
    scans = np.sort(10.0 + np.arange(n) / hz + rng.uniform(-0.025, 0.025, n))
    scans = np.sort(np.concatenate([scans, scans[[50, 200]] + 0.005]))        # two near-duplicates
    buf = FrameBuffer(dt=0.1)
    notices = feed(buf, scans, np.arange(9.9, scans[-1] + 0.2, 0.02))
    got = np.array(accepted_stamps(notices))
    assert len(got) >= 0.97 * len(scans)
    assert np.diff(got).min() >= 0.05 - 1e-9                                   # never closer than dt / 2
    assert not any(n.warning for n in notices)
    # the old fixed rule (tolerance 0.2 dt) dropped every interval under 80 ms
    old = np.array(accepted_stamps(feed(FrameBuffer(dt=0.1, tolerance=0.02), scans,
                                        np.arange(9.9, scans[-1] + 0.2, 0.02))))
    assert len(old) < len(got)


def test_scan_period_is_measured_and_reset_by_a_time_jump():
    buf = FrameBuffer(dt=0.1)
    assert buf.scan_period is None and buf.tolerance == pytest.approx(0.05)
    for t in 3.0 + np.arange(8) * 0.025:
        buf.add_scan(t, ranges(), L)
    assert buf.scan_period == pytest.approx(0.025) and buf.tolerance == pytest.approx(0.0125)
    up = buf.add_scan(1.0, ranges(), L)                                        # bag loop
    assert "time_backwards" in up.codes() and buf.scan_period is None


def test_a_real_gap_still_restarts_the_window():
    buf = FrameBuffer(history=4, dt=0.1)
    scans = np.concatenate([np.arange(6) * 0.1, 1.5 + np.arange(3) * 0.1])     # 0.9 s without scans
    notices = feed(buf, scans, np.arange(-0.05, 1.8, 0.02))
    assert [n.code for n in notices].count("frame_gap") == 1
    assert len(buf) == 3 and not buf.ready


def test_interpolation_linear_xy_shortest_arc_yaw_and_twist():
    buf = FrameBuffer(history=2, dt=0.1)
    buf.add_odom(0.0, [0.0, 0.0, 3.0], [1.0, 0.0])
    buf.add_odom(0.2, [1.0, 2.0, -3.0], [2.0, 1.0])      # yaw crosses +-pi: the short way is +0.2832 rad
    a = buf.add_scan(0.05, ranges(), L)
    b = buf.add_scan(0.15, ranges(), L)
    assert a.accepted == 1 and b.accepted == 1
    w = buf.window()
    d = 2 * math.pi - 6.0                                 # shortest arc from 3.0 to -3.0
    np.testing.assert_allclose(w.poses[0], [0.25, 0.5, 3.0 + 0.25 * d], atol=1e-12)
    np.testing.assert_allclose(w.poses[1], [0.75, 1.5, 3.0 + 0.75 * d - 2 * math.pi], atol=1e-12)
    np.testing.assert_allclose(w.velocities, [[1.25, 0.25], [1.75, 0.75]], atol=1e-12)
    assert w.ranges.shape == (2, 180) and w.ranges.dtype == np.float32
    assert w.layout == L


@pytest.mark.parametrize("odom_rate", [80.0, 5.0])
def test_fast_and_slow_odometry_give_the_pose_at_the_scan_stamp(odom_rate):
    buf = FrameBuffer(history=10, dt=0.1)
    scans = 20.003 + np.arange(12) * 0.1
    odom = 20.0 + np.arange(int(1.5 * odom_rate)) / odom_rate
    notices = feed(buf, scans, odom)
    w = buf.window()
    assert w is not None
    np.testing.assert_allclose(w.stamps, scans[-10:])
    np.testing.assert_allclose(w.poses, np.stack([line_pose(t) for t in scans[-10:]]), atol=1e-9)
    np.testing.assert_allclose(w.velocities, np.tile(TWIST, (10, 1)))
    if odom_rate == 5.0:   # odometry arrives after the scans it brackets: they waited, none was lost
        assert "waiting" in [n.code for n in notices]
    assert not any(n.warning for n in notices)


def test_scan_waits_then_extrapolates_within_limit_else_stale():
    buf = FrameBuffer(history=10, dt=0.1, max_wait=0.2, max_extrapolation=0.1)
    buf.add_odom(0.0, [1.0, 0.0, 0.0], [1.0, 0.5])
    up = buf.add_scan(0.05, ranges(), L)
    assert up.codes() == ["waiting"] and buf.pending == 1
    assert buf.add_scan(0.15, ranges(), L).accepted == 0          # 0.05 waited 0.1 s only
    up = buf.add_scan(0.26, ranges(), L)                          # 0.05 waited 0.21 s > max_wait
    assert up.accepted == 1 and len(buf) == 1
    f = buf._frames[0]
    np.testing.assert_allclose(f.pose, [1.05, 0.0, 0.025])         # eq. 10 over 0.05 s
    up = buf.flush()                                               # 0.15 and 0.26: 0.15 s, 0.26 s > 0.1 s
    assert up.codes() == ["odom_stale", "odom_stale"] and buf.pending == 0
    assert "0.150 s older" in up.notices[0].message


def test_missing_stale_nan_and_out_of_order_odometry_reasons():
    buf = FrameBuffer(history=3, dt=0.1)
    buf.add_scan(1.0, ranges(), L)
    up = buf.flush()
    assert up.codes() == ["odom_missing"] and "no odometry" in up.notices[0].message

    buf = FrameBuffer(history=3, dt=0.1, max_odom_gap=0.5)
    buf.add_odom(0.0, [0, 0, 0], [0, 0])
    buf.add_odom(1.0, [1, 0, 0], [0, 0])
    up = buf.add_scan(0.4, ranges(), L)                            # bracket 0.4 s before, 0.6 s after
    assert up.codes() == ["odom_stale"] and "max_odom_gap" in up.notices[0].message
    up = buf.add_odom(1.1, [np.nan, 0, 0], [0, 0])
    assert up.codes() == ["odom_nan"] and buf.odom_samples == 2
    assert buf.add_odom(1.05, [0, 0, np.inf], [0, 0]).codes() == ["odom_nan"]
    assert buf.add_odom(0.9, [0, 0, 0], [0, 0]).codes() == ["odom_out_of_order"]
    assert buf.add_odom(1.0, [0, 0, 0], [0, 0]).codes() == ["odom_out_of_order"]
    buf.add_odom(1.2, [1.4, 0, 0], [0, 0])
    up = buf.add_scan(1.15, ranges(), L)                          # the skipped 0.4 does not block 1.15
    assert up.codes() == ["accepted"]
    np.testing.assert_allclose(buf._frames[-1].pose, [1.3, 0, 0])  # 1.0 + 0.75 * (1.4 - 1.0)
    # the scan before all odometry (by more than max_extrapolation) has no odometry
    buf = FrameBuffer()
    buf.add_odom(2.0, [0, 0, 0], [0, 0])
    assert buf.add_scan(1.5, ranges(), L).codes() == ["odom_missing"]
    assert set(buf.counts) <= set(WARNING_CODES) | {"accepted", "waiting", "decimated"}


def test_time_backwards_resets_and_the_buffer_refills():
    buf = FrameBuffer(history=10, dt=0.1)
    scans = 30.0 + np.arange(10) * 0.1
    feed(buf, scans, np.arange(29.95, 31.0, 0.05))
    assert buf.ready
    up = buf.add_scan(0.0, ranges(), L)                            # the bag looped
    assert up.codes()[0] == "time_backwards" and up.reset and "30.900 s to 0.000 s" in up.notices[0].message
    assert len(buf) == 0 and buf.window() is None and buf.odom_samples == 0
    notices = feed(buf, np.arange(10) * 0.1 + 0.001, np.arange(0, 1.1, 0.05))
    assert buf.ready and accepted_stamps(notices)[-1] == pytest.approx(0.901)
    # the odometry stream looping resets too
    up = buf.add_odom(0.0, [0, 0, 0], [0, 0])
    assert up.codes() == ["time_backwards"] and len(buf) == 0
    # a small step back of a scan is only out of order
    feed(buf, [0.1], [0.05, 0.15])
    assert buf.add_scan(0.08, ranges(), L).codes() == ["scan_out_of_order"] and len(buf) == 1


def test_layout_change_restarts_and_other_layouts_work():
    buf = FrameBuffer(history=4, dt=0.1)
    feed(buf, [0.0, 0.1, 0.2], np.arange(-0.05, 0.6, 0.05))
    assert len(buf) == 3
    up = buf.add_scan(0.3, ranges(720), L720)
    assert up.codes() == ["layout_changed", "accepted"] and len(buf) == 1 and buf.layout == L720
    for t in (0.4, 0.5, 0.6):
        buf.add_odom(t + 0.01, line_pose(t + 0.01), TWIST)
        buf.add_scan(t, ranges(720), L720)
    w = buf.window()
    assert w.ranges.shape == (4, 720) and w.layout == L720
    # ranges that do not match the layout are rejected, not buffered
    assert buf.add_scan(0.7, ranges(100), L720).codes() == ["bad_scan"]


def test_gap_in_frames_restarts_the_window():
    buf = FrameBuffer(history=3, dt=0.1)
    notices = feed(buf, [0.0, 0.1, 0.6, 0.7], np.arange(-0.05, 0.8, 0.05))
    assert [n.code for n in notices if n.warning] == ["frame_gap"]
    assert len(buf) == 2


def test_twist_in_odometry_frame_is_rotated_into_the_robot_frame():
    robot = FrameBuffer(history=1)
    odomf = FrameBuffer(history=1, twist_in_odom_frame=True)
    for b in (robot, odomf):
        b.add_odom(0.0, [0, 0, math.pi / 2], [0.0, 1.0, 0.3])        # vx = 0, vy = 1 (m/s), w = 0.3
        b.add_scan(0.0, ranges(), L, stamp_ns=123)
    np.testing.assert_allclose(robot.window().velocities[0], [0.0, 0.3])
    np.testing.assert_allclose(odomf.window().velocities[0], [1.0, 0.3], atol=1e-12)  # moving forward along +y
    assert robot.window().stamps_ns[-1] == 123
    ranges_, poses, velocities, stamps, layout = robot.window()       # unpacks as the 5-tuple
    assert stamps[0] == 0.0 and layout == L and ranges_.shape == (1, 180)


def test_bounded_memory_under_a_flood():
    buf = FrameBuffer(history=10, dt=0.1, odom_buffer=2.0)
    t = 0.0
    for k in range(4000):                      # 400 Hz odometry, 40 Hz scans for 10 s
        t = k * 0.0025
        buf.add_odom(t, line_pose(t), TWIST)
        if k % 10 == 0:
            buf.add_scan(t + 0.001, ranges(), L)
        assert buf.pending <= 1 and buf.odom_samples <= 2.0 / 0.0025 + 2 and len(buf) <= 10
    assert buf.counts["accepted"] == 100 and buf.ready
