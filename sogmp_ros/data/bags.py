"""Rosbags of simulator runs (ROS 2 sqlite3 / mcap, ROS 1) and a generic LaserScan + Odometry reader.

Written topics (``topics='default'``; ``'scand-jackal'`` renames scan/odom as in SCAND's Jackal bags,
meant for the ROS 1 format so replay presets can be tested):

==========================  ======================================  ==================================
topic                       type                                    frames
==========================  ======================================  ==================================
/scan                       sensor_msgs/LaserScan                   header.frame_id ``base_link``
  (/velodyne_2dscan)
/odom                       nav_msgs/Odometry                       ``odom`` -> child ``base_link``;
  (/jackal_velocity_...                                             twist in the robot frame
  controller/odom)
/pedestrians                geometry_msgs/PoseArray                 ``odom`` (ground truth; the
                                                                    orientation is the walking
                                                                    direction)
==========================  ======================================  ==================================

The simulated lidar sits at the robot's centre, so the scan is published directly in ``base_link``
(no TF is needed to use it; a real robot would publish ``base_scan`` plus a static transform).
With ``odom_noise`` the simulator's odometry drifts from the ground truth; the pedestrians are then
published in ``map`` (the world frame). Message and header stamps are the frame stamps; the bag's
own (log) time of every message equals its header stamp. ROS 2 bags use the Jazzy type store and
rosbag2 format version 9, ROS 1 bags the Noetic type store.

:func:`iter_scan_odom` reads scan and odometry from any ROS 1 / ROS 2 bag through
``rosbags.highlevel.AnyReader`` and yields them merged in header-stamp order; problems raise
:class:`BagError` with a one-line message naming the bag and topic.
"""
from __future__ import annotations

import heapq
import math
import os
import shutil
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

TOPIC_PRESETS = {
    "default": {"scan": "/scan", "odom": "/odom", "pedestrians": "/pedestrians"},
    "scand-jackal": {"scan": "/velodyne_2dscan", "odom": "/jackal_velocity_controller/odom",
                     "pedestrians": "/pedestrians"},
}
FORMATS = ("ros1", "sqlite3", "mcap")
LASERSCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
POSEARRAY = "geometry_msgs/msg/PoseArray"


class BagError(ValueError):
    """A bag cannot be used (missing, truncated, missing topic, wrong type, empty)."""


def _stamp_parts(stamp: float) -> tuple[int, int]:
    ns = int(round(float(stamp) * 1e9))
    if ns < 0:
        raise ValueError(f"negative stamp {stamp}")
    return ns // 10 ** 9, ns % 10 ** 9


def _yaw_quaternion(yaw):
    return 0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2))


def quaternion_yaw(q) -> float:
    """Yaw (rad) of a quaternion message (x, y, z, w)."""
    return float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)))


class BagWriter:
    """Write frames of a run into a bag (see module docstring).

    ``fmt``: ``ros1`` (``path`` is the .bag file), ``sqlite3`` or ``mcap`` (``path`` is the rosbag2
    directory). ``lidar``: a :class:`~sogmp_ros.sim.lidar.LidarConfig` or its ``to_dict()``.
    """

    def __init__(self, path: str | os.PathLike, fmt: str = "mcap", *, lidar, topics: str = "default",
                 scan_frame: str = "base_link", odom_frame: str = "odom", base_frame: str = "base_link",
                 peds_frame: str | None = None, pedestrians: bool = True, overwrite: bool = False):
        from rosbags.typesys import Stores, get_typestore

        if fmt not in FORMATS:
            raise ValueError(f"bag format must be one of {', '.join(FORMATS)}, got {fmt!r}")
        if topics not in TOPIC_PRESETS:
            raise ValueError(f"topic preset must be one of {', '.join(TOPIC_PRESETS)}, got {topics!r}")
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise BagError(f"{self.path}: exists (use overwrite)")
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fmt = fmt
        self.topics = TOPIC_PRESETS[topics]
        self.lidar = lidar.to_dict() if hasattr(lidar, "to_dict") else dict(lidar)
        self.scan_frame, self.odom_frame, self.base_frame = scan_frame, odom_frame, base_frame
        self.peds_frame = peds_frame or odom_frame
        self.ros1 = fmt == "ros1"
        self.ts = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_JAZZY)
        self.T = self.ts.types
        if self.ros1:
            from rosbags.rosbag1 import Writer

            self.writer = Writer(self.path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer(self.path, version=9, storage_plugin=plugin)
        self.writer.open()
        self.conn = {"scan": self.writer.add_connection(self.topics["scan"], LASERSCAN, typestore=self.ts),
                     "odom": self.writer.add_connection(self.topics["odom"], ODOMETRY, typestore=self.ts)}
        if pedestrians:
            self.conn["pedestrians"] = self.writer.add_connection(self.topics["pedestrians"], POSEARRAY,
                                                                  typestore=self.ts)
        self.seq = 0
        self.count = 0
        #: seconds added to the bag's receive (log) time of each message, not to its header stamp: lets a
        #: test write a recording whose header clock jumps back while the log time runs on (a looped sim)
        self.log_offset = 0.0
        self._zeros_f32 = np.zeros(0, dtype=np.float32)
        self._cov = np.zeros(36, dtype=np.float64)

    def _header(self, sec, nsec, frame):
        T = self.T
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        if self.ros1:
            return T["std_msgs/msg/Header"](seq=self.seq, stamp=stamp, frame_id=frame)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def _put(self, key, msg, msgtype, t_ns):
        t_ns += int(round(self.log_offset * 1e9))
        data = self.ts.serialize_ros1(msg, msgtype) if self.ros1 else self.ts.serialize_cdr(msg, msgtype)
        self.writer.write(self.conn[key], t_ns, data)

    def write_scan(self, stamp: float, scan: np.ndarray) -> None:
        """One LaserScan at ``stamp`` (s), ranges float32 [B] in the writer's lidar layout."""
        T, lid = self.T, self.lidar
        sec, nsec = _stamp_parts(stamp)
        t_ns = sec * 10 ** 9 + nsec
        ranges = np.asarray(scan, dtype=np.float32)
        if ranges.shape != (lid["num_beams"],):
            raise ValueError(f"{self.path}: scan has shape {ranges.shape}, lidar has {lid['num_beams']} beams")
        rate = lid.get("rate_hz", 10.0)
        msg = T[LASERSCAN](header=self._header(sec, nsec, self.scan_frame), angle_min=float(lid["angle_min"]),
                           angle_max=float(lid["angle_max"]), angle_increment=float(lid["angle_increment"]),
                           time_increment=0.0, scan_time=float(1.0 / rate), range_min=float(lid["range_min"]),
                           range_max=float(lid["range_max"]), ranges=ranges, intensities=self._zeros_f32)
        self._put("scan", msg, LASERSCAN, t_ns)

    def write_odom(self, stamp: float, pose, velocity) -> None:
        """One Odometry at ``stamp`` (s): pose [x, y, theta] in odom, velocity [v, w] in the robot frame."""
        T = self.T
        sec, nsec = _stamp_parts(stamp)
        t_ns = sec * 10 ** 9 + nsec
        x, y, th = (float(v) for v in pose)
        qx, qy, qz, qw = _yaw_quaternion(th)
        P, Q, V = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"]
        odom = T[ODOMETRY](
            header=self._header(sec, nsec, self.odom_frame), child_frame_id=self.base_frame,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](position=P(x=x, y=y, z=0.0), orientation=Q(x=qx, y=qy, z=qz, w=qw)),
                covariance=self._cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=V(x=float(velocity[0]), y=0.0, z=0.0),
                                                   angular=V(x=0.0, y=0.0, z=float(velocity[1]))),
                covariance=self._cov))
        self._put("odom", odom, ODOMETRY, t_ns)

    def write(self, stamp: float, scan: np.ndarray, pose: np.ndarray, velocity: np.ndarray,
              pedestrians: np.ndarray | None = None, ped_velocities: np.ndarray | None = None) -> None:
        """One frame: scan float32 [B], pose [3], velocity [2], pedestrians [K, 2] (optional)."""
        self.write_scan(stamp, scan)
        self.write_odom(stamp, pose, velocity)
        sec, nsec = _stamp_parts(stamp)
        t_ns = sec * 10 ** 9 + nsec
        T = self.T
        P, Q = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
        if "pedestrians" in self.conn and pedestrians is not None:
            peds = np.asarray(pedestrians, dtype=np.float64).reshape(-1, 2)
            if ped_velocities is None:
                yaw = np.zeros(len(peds))
            else:
                pv = np.asarray(ped_velocities, dtype=np.float64).reshape(-1, 2)
                yaw = np.arctan2(pv[:, 1], pv[:, 0])
            poses = []
            for (px, py), a in zip(peds, yaw):  # one Pose object per pedestrian (message building)
                qx, qy, qz, qw = _yaw_quaternion(a)
                poses.append(T["geometry_msgs/msg/Pose"](position=P(x=float(px), y=float(py), z=0.0),
                                                         orientation=Q(x=qx, y=qy, z=qz, w=qw)))
            self._put("pedestrians", T[POSEARRAY](header=self._header(sec, nsec, self.peds_frame), poses=poses),
                      POSEARRAY, t_ns)
        self.seq += 1
        self.count += 1

    def write_arrays(self, arrays: dict) -> None:
        """A block of frames as produced by ``sogmp_ros.sim.runner.stack_frames``."""
        peds = arrays.get("pedestrians")
        pvel = arrays.get("ped_velocities")
        for k in range(len(arrays["scans"])):
            self.write(arrays["stamps"][k], arrays["scans"][k], arrays["poses"][k], arrays["velocities"][k],
                       None if peds is None else peds[k], None if pvel is None else pvel[k])

    def close(self) -> Path:
        self.writer.close()
        return self.path

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_bag(path, frames: Iterable, fmt: str = "mcap", *, lidar, topics: str = "default",
              overwrite: bool = False, **kwargs) -> int:
    """Write ``sogmp_ros.sim.Frame`` objects to a bag; returns the number of frames."""
    with BagWriter(path, fmt, lidar=lidar, topics=topics, overwrite=overwrite, **kwargs) as w:
        for f in frames:
            w.write(f.stamp, f.scan, f.pose, f.velocity, f.pedestrians, f.ped_velocities)
        return w.count


# ----------------------------------------------------------------------------------------------
# reading
# ----------------------------------------------------------------------------------------------


@dataclass
class BagMessage:
    kind: str  # "scan" or "odom"
    stamp: float  # header stamp (s)
    log_time: int  # bag receive time (ns)
    topic: str
    msg: object  # deserialised LaserScan / Odometry


def scan_ranges(msg) -> np.ndarray:
    """LaserScan -> float32 ranges [B] (as stored)."""
    return np.asarray(msg.ranges, dtype=np.float32)


def scan_angles(msg) -> np.ndarray:
    """LaserScan -> beam angles [B] (rad)."""
    return msg.angle_min + np.arange(len(msg.ranges)) * msg.angle_increment


def odom_pose_velocity(msg) -> tuple[np.ndarray, np.ndarray]:
    """Odometry -> (pose [x, y, yaw], velocity [v, w]) float64; twist as given (child frame)."""
    p = msg.pose.pose
    pose = np.array([p.position.x, p.position.y, quaternion_yaw(p.orientation)])
    vel = np.array([msg.twist.twist.linear.x, msg.twist.twist.angular.z])
    return pose, vel


def header_stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


_TYPE_ALIASES = {LASERSCAN: {LASERSCAN, "sensor_msgs/LaserScan"}, ODOMETRY: {ODOMETRY, "nav_msgs/Odometry"}}


def iter_scan_odom(path: str | os.PathLike, scan_topic: str = "/scan", odom_topic: str = "/odom", *,
                   reorder: int = 64, time_jump: float = 1.0) -> Iterator[BagMessage]:
    """Yield LaserScan and Odometry messages of a ROS 1 or ROS 2 bag in header-stamp order.

    Messages come from ``AnyReader`` in log-time order and pass a heap of ``reorder`` messages, so
    stamps out of order by fewer than that many messages are sorted. A stamp more than ``time_jump``
    seconds before the newest one seen (a bag whose clock jumps back) first flushes the heap, so the
    two stretches are not interleaved. Raises :class:`BagError` for a
    missing bag or topic, a topic of the wrong type, a topic without messages and a truncated or
    corrupt file.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: bag not found")
    reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
    try:
        reader.open()
    except Exception as e:  # rosbags raises several reader errors; all mean "unusable file"
        raise BagError(f"{path}: cannot open bag, truncated or not a bag? ({type(e).__name__}: "
                       f"{str(e).splitlines()[0] if str(e) else ''})") from None
    try:
        topics = {c.topic: c for c in reader.connections}
        wanted = {}
        for kind, topic, mtype in (("scan", scan_topic, LASERSCAN), ("odom", odom_topic, ODOMETRY)):
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns:
                avail = ", ".join(sorted(topics)) or "none"
                raise BagError(f"{path}: no topic {topic} (topics: {avail})")
            bad = [c.msgtype for c in conns if c.msgtype not in _TYPE_ALIASES[mtype]]
            if bad:
                raise BagError(f"{path}: topic {topic} has type {bad[0]}, expected {mtype}")
            if sum(c.msgcount for c in conns) == 0:
                raise BagError(f"{path}: topic {topic} has no messages (empty bag?)")
            for c in conns:
                wanted[c.id] = kind
        conns = [c for c in reader.connections if c.id in wanted]
        heap: list = []
        n = 0
        newest = -math.inf
        try:
            for conn, t_ns, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                item = BagMessage(wanted[conn.id], header_stamp(msg), int(t_ns), conn.topic, msg)
                if heap and item.stamp < newest - time_jump:   # the clock jumped back (a looped bag):
                    while heap:                                # emit the old stretch first, do not mix
                        yield heapq.heappop(heap)[2]
                newest = item.stamp if not heap else max(newest, item.stamp)
                heapq.heappush(heap, (item.stamp, n, item))
                n += 1
                if len(heap) > reorder:
                    yield heapq.heappop(heap)[2]
        except BagError:
            raise
        except Exception as e:
            raise BagError(f"{path}: truncated or corrupt bag after {n} messages ({type(e).__name__}: "
                           f"{str(e).splitlines()[0] if str(e) else ''})") from None
        while heap:
            yield heapq.heappop(heap)[2]
    finally:
        reader.close()
