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
                 peds_frame: str | None = None, pedestrians: bool = True, overwrite: bool = False,
                 odom_as: str = "topic"):
        from rosbags.typesys import Stores, get_typestore

        if fmt not in FORMATS:
            raise ValueError(f"bag format must be one of {', '.join(FORMATS)}, got {fmt!r}")
        if odom_as not in ("topic", "tf"):
            raise ValueError(f"odom_as must be topic or tf, got {odom_as!r}")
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
        self.odom_as = odom_as
        self.conn = {"scan": self.writer.add_connection(self.topics["scan"], LASERSCAN, typestore=self.ts)}
        if odom_as == "topic":
            self.conn["odom"] = self.writer.add_connection(self.topics["odom"], ODOMETRY, typestore=self.ts)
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

    def write_static_transforms(self, stamp: float, transforms) -> None:
        """One ``/tf_static`` message (tf2_msgs/TFMessage) at ``stamp``: ``transforms`` is a list of
        (parent, child, (x, y, z), quaternion (x, y, z, w)), e.g. where the lidar sits on the robot."""
        self.write_transforms(stamp, transforms, "tf_static")

    def write_transforms(self, stamp: float, transforms, topic: str = "tf") -> None:
        """One ``/tf`` (or ``/tf_static``) message at ``stamp``, ``transforms`` as :meth:`write_static_transforms`."""
        T = self.T
        if topic not in self.conn:
            if "tf2_msgs/msg/TFMessage" not in T:     # rosbags' ROS 1 store lacks it: the one-line definition
                from rosbags.typesys import get_types_from_msg
                self.ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                                    "tf2_msgs/msg/TFMessage"))
                T = self.T = self.ts.types
            self.conn[topic] = self.writer.add_connection("/" + topic, "tf2_msgs/msg/TFMessage", typestore=self.ts)
        sec, nsec = _stamp_parts(stamp)
        out = []
        for parent, child, xyz, q in transforms:
            out.append(T["geometry_msgs/msg/TransformStamped"](
                header=self._header(sec, nsec, parent), child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                                               w=float(q[3])))))
        self._put(topic, T["tf2_msgs/msg/TFMessage"](transforms=out), "tf2_msgs/msg/TFMessage", sec * 10 ** 9 + nsec)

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
        """One Odometry at ``stamp`` (s): pose [x, y, theta] in odom, velocity [v, w] in the robot frame.
        With ``odom_as="tf"`` the pose goes to ``/tf`` as the transform odom -> base instead (no twist)."""
        T = self.T
        sec, nsec = _stamp_parts(stamp)
        t_ns = sec * 10 ** 9 + nsec
        x, y, th = (float(v) for v in pose)
        qx, qy, qz, qw = _yaw_quaternion(th)
        if self.odom_as == "tf":
            self.write_transforms(stamp, [(self.odom_frame, self.base_frame, (x, y, 0.0), (qx, qy, qz, qw))])
            return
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
    """The header stamp in seconds, computed as the node does (``core.stream.stamp_to_ns``)."""
    from ..core.stream import stamp_to_ns
    return stamp_to_ns(msg.header.stamp) * 1e-9


def open_reader(path: Path):
    """An opened ``rosbags`` AnyReader of a ROS 1 or ROS 2 bag (Jazzy types where the bag has none);
    :class:`BagError` (one line) for a missing or unreadable bag."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise BagError(f"{path}: bag not found")
    reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
    try:
        reader.open()
    except Exception as e:  # rosbags raises several reader errors; all mean "unusable file"
        raise BagError(f"{path}: cannot open bag, truncated or not a bag? ({type(e).__name__}: "
                       f"{str(e).splitlines()[0] if str(e) else ''})") from None
    return reader


TFMESSAGE = {"tf2_msgs/msg/TFMessage", "tf2_msgs/TFMessage"}


@dataclass
class MountLookup:
    """Where a bag's lidar sits on the robot (:func:`find_sensor_mount`)."""
    scan_frame: str               # the first scan's header.frame_id
    base_frame: str               # the first odometry's child_frame_id
    mount: object | None          # core.scan.SensorMount, or None: no transform between the two frames
    message: str                  # one line saying what was found


def _matrix(translation, rotation) -> np.ndarray:
    """4 x 4 homogeneous matrix of a transform (translation x, y, z; quaternion x, y, z, w, normalised)."""
    from scipy.spatial.transform import Rotation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([float(v) for v in rotation]).as_matrix()
    T[:3, 3] = [float(v) for v in translation]
    return T


def find_sensor_mount(path: str | os.PathLike, scan_topic: str = "/scan", odom_topic: str = "/odom", *,
                      tf_messages: int = 2000) -> MountLookup:
    """The lidar's pose on the robot from a bag's static transforms (no tf2 here: read from the bag).

    The scan's frame (its first message's ``header.frame_id``) is looked up from the odometry's child
    frame (``child_frame_id``) through the transforms of ``/tf_static`` (and, for frames it lacks, the
    first of each among the first ``tf_messages`` of ``/tf``; the odometry frame's own transform is
    never used). Same frame: the
    lidar is at the robot's origin. Frames that differ with no chain between them: ``mount`` None
    (the caller warns and assumes the robot's origin). A tilted lidar raises :class:`BagError`.
    """
    from ..core.scan import ROBOT_ORIGIN, SensorMount

    path = Path(path)
    reader = open_reader(path)
    scan_frame = base_frame = odom_frame = ""
    if (from_tf := tf_odometry(odom_topic)) is not None:    # odometry from /tf: its frames are given
        odom_frame, base_frame = from_tf
    edges: dict[str, tuple[str, np.ndarray]] = {}          # child -> (parent, parent_T_child)
    try:
        for topic, attr in ((scan_topic, "scan"), (odom_topic, "odom")):
            conns = [c for c in reader.connections if c.topic == topic]
            for conn, _, raw in reader.messages(connections=conns) if conns else ():   # none: not all topics
                msg = reader.deserialize(raw, conn.msgtype)
                if attr == "scan":
                    scan_frame = msg.header.frame_id.lstrip("/")
                else:
                    base_frame, odom_frame = msg.child_frame_id.lstrip("/"), msg.header.frame_id.lstrip("/")
                break
        for topic in ("/tf_static", "/tf"):
            conns = [c for c in reader.connections if c.topic == topic and c.msgtype in TFMESSAGE]
            for n, (conn, _, raw) in enumerate(reader.messages(connections=conns) if conns else ()):
                if n >= tf_messages:                        # /tf of a long bag: its start has the mounts
                    break
                for tf in reader.deserialize(raw, conn.msgtype).transforms:
                    child, parent = tf.child_frame_id.lstrip("/"), tf.header.frame_id.lstrip("/")
                    if child in edges or child == base_frame and parent == odom_frame:
                        continue                            # first wins; odom -> base moves
                    tr, q = tf.transform.translation, tf.transform.rotation
                    try:
                        edges[child] = (parent, _matrix((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w)))
                    except ValueError:                      # a zero / non-finite quaternion: not a transform
                        continue
    except Exception as e:  # noqa: BLE001
        raise BagError(f"{path}: cannot read its transforms ({type(e).__name__}: {e})") from None
    finally:
        reader.close()
    if not scan_frame or not base_frame:
        return MountLookup(scan_frame, base_frame, ROBOT_ORIGIN, "no frame ids to compare (scan "
                           f"{scan_frame or '(none)'!r}, odometry child {base_frame or '(none)'!r}): lidar at the robot's origin")
    if scan_frame == base_frame:
        return MountLookup(scan_frame, base_frame, ROBOT_ORIGIN,
                           f"scan frame {scan_frame!r} is the odometry's child frame: lidar at the robot's origin")

    def to_root(frame):                                      # root_T_frame and the chain's root
        T, seen = np.eye(4), set()
        while frame in edges and frame not in seen:
            seen.add(frame)
            parent, pTc = edges[frame]
            T = pTc @ T
            frame = parent
        return frame, T
    root_s, T_s = to_root(scan_frame)
    root_b, T_b = to_root(base_frame)
    if root_s != root_b:
        return MountLookup(scan_frame, base_frame, None,
                           f"scan frame {scan_frame!r} differs from the odometry's child frame {base_frame!r} and the "
                           f"bag's transforms do not connect them")
    bTs = np.linalg.inv(T_b) @ T_s
    try:
        from scipy.spatial.transform import Rotation
        mount = SensorMount.from_transform(bTs[:3, 3], Rotation.from_matrix(bTs[:3, :3]).as_quat())
    except ValueError as e:
        raise BagError(f"{path}: lidar frame {scan_frame!r}: {e}") from None
    return MountLookup(scan_frame, base_frame, mount,
                       f"lidar frame {scan_frame!r} in {base_frame!r} from the bag's transforms: {mount}")


_TYPE_ALIASES = {LASERSCAN: {LASERSCAN, "sensor_msgs/LaserScan"}, ODOMETRY: {ODOMETRY, "nav_msgs/Odometry"}}


TF_ODOMETRY_PREFIX = "/tf:"


def tf_odometry(odom_topic: str | None):
    """``"/tf:PARENT->CHILD"`` (odometry read from the bag's /tf transforms PARENT -> CHILD, for bags with no
    Odometry topic) -> (PARENT, CHILD) without leading slashes; any other topic -> None."""
    if not odom_topic or not odom_topic.startswith(TF_ODOMETRY_PREFIX):
        return None
    parent, sep, child = odom_topic[len(TF_ODOMETRY_PREFIX):].partition("->")
    parent, child = parent.strip().lstrip("/"), child.strip().lstrip("/")
    if not sep or not parent or not child or parent == child:
        raise BagError(f"odometry {odom_topic!r}: expected /tf:PARENT->CHILD, e.g. /tf:odom->base_link")
    return parent, child


def _odometry_from_transform(tf):
    """A TransformStamped read as an Odometry message (pose only: a transform has no twist)."""
    from types import SimpleNamespace
    zero = SimpleNamespace(x=0.0, y=0.0, z=0.0)
    return SimpleNamespace(header=tf.header, child_frame_id=tf.child_frame_id,
                           pose=SimpleNamespace(pose=SimpleNamespace(position=tf.transform.translation,
                                                                     orientation=tf.transform.rotation)),
                           twist=SimpleNamespace(twist=SimpleNamespace(linear=zero, angular=zero)))


def _check_tf_pair(path: Path, odom_topic: str, pair, messages: int = 2000) -> None:
    """:class:`BagError` unless one of the first ``messages`` of ``/tf`` has the transform ``pair``."""
    reader = open_reader(path)
    seen: set = set()
    try:
        conns = [c for c in reader.connections if c.topic == "/tf" and c.msgtype in TFMESSAGE]
        for n, (conn, _, raw) in enumerate(reader.messages(connections=conns) if conns else ()):
            if n >= messages:
                break
            for tf in reader.deserialize(raw, conn.msgtype).transforms:
                seen.add((tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/")))
            if pair in seen:
                return
    finally:
        reader.close()
    if not conns:
        raise BagError(f"{path}: odometry {odom_topic}: the bag has no /tf topic")
    have = ", ".join(f"{a}->{b}" for a, b in sorted(seen)[:20]) or "none"
    raise BagError(f"{path}: odometry {odom_topic}: no transform {pair[0]} -> {pair[1]} on /tf (it has {have})")


def resolve_topics(path: str | os.PathLike, scan_topic: str | None = None, odom_topic: str | None = None):
    """-> (scan topic, odometry topic, notes): the given topics; else ``/scan`` and ``/odom``; else, where the
    bag lacks the default, its only LaserScan / Odometry topic (a note says so). Several candidates and no
    default: :class:`BagError` naming them. A bag without any is left to :func:`iter_scan_odom`'s error."""
    path = Path(path)
    reader = open_reader(path)
    try:
        conns = list(reader.connections)
    finally:
        reader.close()
    out, notes = [], []
    for given, default, mtype, flag in ((scan_topic, "/scan", LASERSCAN, "--scan-topic"),
                                        (odom_topic, "/odom", ODOMETRY, "--odom-topic")):
        have = sorted({c.topic for c in conns if c.msgtype in _TYPE_ALIASES[mtype]})
        name = mtype.rsplit("/", 1)[-1]
        if flag == "--odom-topic" and (pair := tf_odometry(given)) is not None:
            _check_tf_pair(path, given, pair)
            out.append(given)
        elif given or default in have or not have:
            out.append(given or default)
        elif len(have) == 1:
            out.append(have[0])
            notes.append(f"{name} topic {have[0]} (the bag's only one; it has no {default})")
        else:
            raise BagError(f"{path}: no topic {default} and {len(have)} {name} topics ({', '.join(have)}): "
                           f"choose one with {flag}")
    return out[0], out[1], notes


def iter_scan_odom(path: str | os.PathLike, scan_topic: str = "/scan", odom_topic: str = "/odom", *,
                   reorder: int = 64, time_jump: float = 1.0) -> Iterator[BagMessage]:
    """Yield LaserScan and Odometry messages of a ROS 1 or ROS 2 bag in header-stamp order.

    Messages come from ``AnyReader`` in log-time order and pass a heap of ``reorder`` messages, so
    stamps out of order by fewer than that many messages are sorted. A stamp more than ``time_jump``
    seconds before the newest one seen (a bag whose clock jumps back) first flushes the heap, so the
    two stretches are not interleaved. Raises :class:`BagError` for a
    missing bag or topic, a topic of the wrong type, a topic without messages and a truncated or
    corrupt file. ``odom_topic`` ``"/tf:PARENT->CHILD"`` reads the odometry poses from the transforms
    PARENT -> CHILD of ``/tf`` instead (:func:`tf_odometry`; zero twist, so use the poses' velocity).
    """
    path = Path(path)
    from_tf = tf_odometry(odom_topic)
    reader = open_reader(path)
    try:
        topics = {c.topic: c for c in reader.connections}
        wanted = {}
        if from_tf:
            conns = [c for c in reader.connections if c.topic == "/tf" and c.msgtype in TFMESSAGE]
            if not conns or sum(c.msgcount for c in conns) == 0:
                raise BagError(f"{path}: odometry {odom_topic}: the bag has no /tf messages (topics: "
                               f"{', '.join(sorted(topics)) or 'none'})")
            for c in conns:
                wanted[c.id] = "tf"
        for kind, topic, mtype in (("scan", scan_topic, LASERSCAN), ("odom", odom_topic, ODOMETRY)):
            if kind == "odom" and from_tf:
                continue
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns:
                avail = ", ".join(sorted(topics)) or "none"
                hint = ("; odometry on /tf? give --odom-topic /tf:PARENT->CHILD, e.g. /tf:odom->base_link"
                        if kind == "odom" and "/tf" in topics else "")
                raise BagError(f"{path}: no topic {topic} (topics: {avail}){hint}")
            bad = [c.msgtype for c in conns if c.msgtype not in _TYPE_ALIASES[mtype]]
            if bad:
                raise BagError(f"{path}: topic {topic} has type {bad[0]}, expected {mtype}")
            if sum(c.msgcount for c in conns) == 0:
                raise BagError(f"{path}: topic {topic} has no messages (empty bag?)")
            for c in conns:
                wanted[c.id] = kind
        conns = [c for c in reader.connections if c.id in wanted]
        heap: list = []
        n = tf_found = 0
        tf_pairs: set = set()
        newest = -math.inf
        try:
            for conn, t_ns, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                if wanted[conn.id] == "tf":                    # odometry from /tf: its PARENT -> CHILD transforms
                    items = []
                    for tf in msg.transforms:
                        pair = (tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/"))
                        if pair == from_tf:
                            items.append(BagMessage("odom", header_stamp(tf), int(t_ns), conn.topic,
                                                    _odometry_from_transform(tf)))
                        elif len(tf_pairs) < 20:
                            tf_pairs.add(pair)
                else:
                    items = [BagMessage(wanted[conn.id], header_stamp(msg), int(t_ns), conn.topic, msg)]
                for item in items:
                    if heap and item.stamp < newest - time_jump:   # the clock jumped back (a looped bag):
                        while heap:                                # emit the old stretch first, do not mix
                            yield heapq.heappop(heap)[2]
                    newest = item.stamp if not heap else max(newest, item.stamp)
                    heapq.heappush(heap, (item.stamp, n, item))
                    n += 1
                    tf_found += item.kind == "odom"
                    if len(heap) > reorder:
                        yield heapq.heappop(heap)[2]
        except BagError:
            raise
        except Exception as e:
            raise BagError(f"{path}: truncated or corrupt bag after {n} messages ({type(e).__name__}: "
                           f"{str(e).splitlines()[0] if str(e) else ''})") from None
        while heap:
            yield heapq.heappop(heap)[2]
        if from_tf and not tf_found:
            seen = ", ".join(f"{a}->{b}" for a, b in sorted(tf_pairs)) or "none"
            raise BagError(f"{path}: odometry {odom_topic}: no transform {from_tf[0]} -> {from_tf[1]} on /tf "
                           f"(it has {seen})")
    finally:
        reader.close()
