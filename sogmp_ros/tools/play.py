"""Publish a bag's LaserScan and Odometry over DDS with their original timing (``sogmp play``).

There is no ``ros2 bag play`` in a pip-only ROS 2; this is enough to drive the live ``predictor``
end to end from a recording. Messages keep their header stamps; with ``loop`` the stamps repeat
(the predictor then sees time jump back and restarts its buffer, as with a looped rosbag2 play).
"""
from __future__ import annotations

import array
import time

from ..core.stream import stamp_to_ns
from ..data.bags import iter_scan_odom


def _to_ros(kind: str, m, LaserScan, Odometry):
    """rosbags message -> rclpy message (field by field)."""
    if kind == "scan":
        out = LaserScan()
        out.angle_min, out.angle_max = float(m.angle_min), float(m.angle_max)
        out.angle_increment, out.time_increment = float(m.angle_increment), float(m.time_increment)
        out.scan_time, out.range_min, out.range_max = float(m.scan_time), float(m.range_min), float(m.range_max)
        out.ranges = array.array("f", m.ranges.astype("float32").tobytes()) if hasattr(m.ranges, "astype") \
            else [float(x) for x in m.ranges]
        out.intensities = array.array("f", m.intensities.astype("float32").tobytes()) \
            if hasattr(m.intensities, "astype") else [float(x) for x in m.intensities]
    else:
        out = Odometry()
        out.child_frame_id = m.child_frame_id
        p, q = m.pose.pose.position, m.pose.pose.orientation
        op, oq = out.pose.pose.position, out.pose.pose.orientation
        op.x, op.y, op.z = float(p.x), float(p.y), float(p.z)
        oq.x, oq.y, oq.z, oq.w = float(q.x), float(q.y), float(q.z), float(q.w)
        tl, ta = m.twist.twist.linear, m.twist.twist.angular
        out.twist.twist.linear.x, out.twist.twist.linear.y, out.twist.twist.linear.z = float(tl.x), float(tl.y), float(tl.z)
        out.twist.twist.angular.x, out.twist.twist.angular.y, out.twist.twist.angular.z = float(ta.x), float(ta.y), float(ta.z)
    out.header.frame_id = m.header.frame_id
    out.header.stamp.sec, out.header.stamp.nanosec = int(m.header.stamp.sec), int(m.header.stamp.nanosec)
    return out


def _events(bag, scan_topic, odom_topic, scan_repeat: int, scan_period: float):
    """(stamp s, kind, rclpy message) in time order; scans repeated as ``play`` describes."""
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan
    if scan_repeat == 1:
        for m in iter_scan_odom(bag, scan_topic, odom_topic):
            yield m.stamp, m.kind, _to_ros(m.kind, m.msg, LaserScan, Odometry)
        return
    events = []
    for m in iter_scan_odom(bag, scan_topic, odom_topic):
        events.append((m.stamp, m.kind, _to_ros(m.kind, m.msg, LaserScan, Odometry)))
        if m.kind == "scan":
            for k in range(1, scan_repeat):
                copy = _to_ros(m.kind, m.msg, LaserScan, Odometry)
                ns = stamp_to_ns(copy.header.stamp)
                ns += int(round(k * scan_period / scan_repeat * 1e9))
                copy.header.stamp.sec, copy.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
                events.append((m.stamp + k * scan_period / scan_repeat, m.kind, copy))
    events.sort(key=lambda e: e[0])
    yield from events


def play(bag, scan_topic="/scan", odom_topic="/odom", rate=1.0, loop=False, out_scan=None, out_odom=None,
         max_loops: int | None = None, node=None, progress=False, wait_for_subscribers: float = 5.0,
         scan_repeat: int = 1, scan_period: float = 0.1, until: float | None = None) -> int:
    """Publish; returns the number of messages sent. ``node``: an existing rclpy node (tests).

    ``scan_repeat`` k > 1 makes a k times faster lidar out of a ``scan_period`` one: every scan is also
    sent k - 1 more times, stamped (and timed) ``scan_period / k`` apart (the soak's 40 Hz stream).
    ``until``: stop at this ``time.monotonic()``, mid-loop if need be.

    A new publisher is not yet matched with the subscribers (DDS discovery), so messages sent at once
    would be lost: wait up to ``wait_for_subscribers`` seconds for both topics to have one."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import LaserScan
    if rate <= 0:
        raise ValueError(f"rate must be > 0, got {rate}")
    if scan_repeat < 1:
        raise ValueError(f"scan_repeat must be >= 1, got {scan_repeat}")
    own = node is None
    if own:
        rclpy.init()
        node = rclpy.create_node("sogmp_play")
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {"scan": node.create_publisher(LaserScan, out_scan or scan_topic, qos),
            "odom": node.create_publisher(Odometry, out_odom or odom_topic, qos)}
    sent, loops = 0, 0
    deadline = time.monotonic() + wait_for_subscribers
    while time.monotonic() < deadline and min(p.get_subscription_count() for p in pubs.values()) < 1:
        time.sleep(0.05)
    if wait_for_subscribers > 0:
        time.sleep(0.2)     # matched on our side; give the other side's reader a moment too
    try:
        while True:
            t_bag0 = t_wall0 = None
            for stamp, kind, msg in _events(bag, scan_topic, odom_topic, scan_repeat, scan_period):
                if t_bag0 is None:
                    t_bag0, t_wall0 = stamp, time.monotonic()
                if until is not None and time.monotonic() >= until:
                    return sent
                delay = t_wall0 + (stamp - t_bag0) / rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                pubs[kind].publish(msg)
                sent += 1
            loops += 1
            if not loop or (max_loops is not None and loops >= max_loops):
                break
    except KeyboardInterrupt:
        pass
    finally:
        if own:
            node.destroy_node()
            rclpy.try_shutdown()
    return sent
