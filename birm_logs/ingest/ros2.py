"""Reading a ROS 2 bag (sqlite3 or MCAP storage, a bag directory or its single storage file) with
``rosbags``, no ROS installation: ``sensor_msgs/msg/JointState`` on the joint topic, and
optionally a platform pose (``geometry_msgs/msg/PoseStamped``, ``nav_msgs/msg/Odometry`` or
``tf2_msgs/msg/TFMessage``) and a reference point (``geometry_msgs/msg/PointStamped``).

Stamps are the messages' header stamps (the bag's receive times only when every header stamp of
the joint topic is unset, and the log says so). A ROS 1 bag is refused, naming the
``rosbags-convert`` command that turns it into a ROS 2 bag: rosbags could read it, but a
second input path (ROS 1 serialization, its own type store) would need its own tests, and the
conversion is one command."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from birm_logs.errors import ImportInputError
from birm_logs.ingest.measured import Measured, Track, check_joints, check_track
from birm_logs.ingest.robot import joint_order

JOINT_STATE = "sensor_msgs/msg/JointState"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "tf2_msgs/msg/TFMessage",
)
ROS1_MAGIC = b"#ROSBAG V2.0"
STAMPS_HEADER = "header"
STAMPS_RECEIVED = "bag receive time (every header stamp was unset)"


@dataclass(frozen=True)
class BagTopics:
    joints: str = "/joint_states"
    pose: str | None = None
    pose_frame: str | None = None
    """The child frame of the platform in a /tf (TFMessage) pose topic."""
    reference: str | None = None


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _refuse_ros1(path: Path) -> None:
    if path.is_file():
        try:
            with path.open("rb") as f:
                head = f.read(len(ROS1_MAGIC))
        except OSError as exc:
            raise ImportInputError(f"cannot read the bag: {exc.strerror or exc}", path) from None
        if head == ROS1_MAGIC:
            raise ImportInputError(
                "a ROS 1 bag; birm imports ROS 2 bags (sqlite3 or MCAP storage): convert it "
                f"first with `rosbags-convert --src {path} --dst {path.with_suffix('')}-ros2`",
                path,
            )


class _Bag:
    """An open bag: its connections by topic and a typed message iterator."""

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_typestore

        self.path = path
        try:
            self.reader = Reader(path)
            self.reader.open()
        except Exception as exc:  # rosbags raises ReaderError, FileNotFoundError, YAML errors
            raise ImportInputError(f"not a readable ROS 2 bag: {exc}", path) from None
        # every type read here is a standard one, the same in every ROS 2 distribution
        self.store = get_typestore(Stores.ROS2_HUMBLE)

    def close(self) -> None:
        self.reader.close()

    def topics(self) -> dict[str, str]:
        return {c.topic: c.msgtype for c in self.reader.connections}

    def messages(self, topic: str, types: tuple[str, ...]) -> Iterator[tuple[int, Any]]:
        """(bag time ns, message) of ``topic``; an absent topic or another type is an error."""
        known = self.topics()
        if topic not in known:
            listed = ", ".join(f"{t} ({m})" for t, m in sorted(known.items())) or "none"
            raise ImportInputError(f"no topic {topic} in the bag (its topics: {listed})", self.path)
        if known[topic] not in types:
            raise ImportInputError(
                f"topic {topic} holds {known[topic]}, not {' or '.join(types)}", self.path
            )
        conns = [c for c in self.reader.connections if c.topic == topic]
        for conn, t_ns, raw in self.reader.messages(connections=conns):
            try:
                yield t_ns, self.store.deserialize_cdr(raw, conn.msgtype)
            except Exception as exc:
                raise ImportInputError(
                    f"a {conn.msgtype} message on {topic} does not decode: {exc}", self.path
                ) from None


def _joints(
    bag: _Bag, topic: str, urdf_joints: list[str], joint_map: dict[str, str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, str]:
    """Stamps, positions and velocities (URDF order) of the joint topic, and where the stamps
    come from: the header stamps, or the bag's receive times when a driver left every header
    stamp unset (zero)."""
    stamps: list[int] = []
    q: list[np.ndarray] = []
    dq: list[np.ndarray] = []
    with_velocity = True
    order: np.ndarray | None = None
    last_names: list[str] = []
    received: list[int] = []
    for k, (t_bag, msg) in enumerate(bag.messages(topic, (JOINT_STATE,))):
        names = list(msg.name)
        if order is None or names != last_names:  # the order may change between messages
            order = joint_order(names, urdf_joints, joint_map, f"{topic} message {k}", bag.path)
            last_names = names
        pos = np.asarray(msg.position, dtype=float)
        if pos.size != len(names):
            raise ImportInputError(
                f"{topic} message {k}: {pos.size} positions for {len(names)} joint names", bag.path
            )
        stamps.append(_stamp_ns(msg.header))
        received.append(t_bag)
        q.append(pos[order])
        vel = np.asarray(msg.velocity, dtype=float)
        with_velocity = with_velocity and vel.size == len(names)
        if with_velocity:
            dq.append(vel[order])
    unset = bool(stamps) and not any(stamps)
    return (
        np.asarray(received if unset else stamps, dtype=np.int64),
        np.asarray(q, dtype=float).reshape(len(q), len(urdf_joints)),
        np.asarray(dq, dtype=float) if with_velocity and dq else None,
        STAMPS_RECEIVED if unset else STAMPS_HEADER,
    )


def _pose_of(msg: Any, msgtype: str, frame: str | None) -> tuple[int, list[float]] | None:
    if msgtype == "tf2_msgs/msg/TFMessage":
        for tf in msg.transforms:
            if tf.child_frame_id == frame:
                p, r = tf.transform.translation, tf.transform.rotation
                return _stamp_ns(tf.header), [p.x, p.y, p.z, r.x, r.y, r.z, r.w]
        return None
    pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
    p, r = pose.position, pose.orientation
    return _stamp_ns(msg.header), [p.x, p.y, p.z, r.x, r.y, r.z, r.w]


def _track(
    bag: _Bag,
    topic: str,
    types: tuple[str, ...],
    row: Callable[[Any], Any],
    width: int,
    what: str | None = None,
) -> Track:
    stamps: list[int] = []
    values: list[list[float]] = []
    read = 0
    for _, msg in bag.messages(topic, types):
        read += 1
        got = row(msg)
        if got is not None:
            stamps.append(got[0])
            values.append(got[1])
    if read and not stamps:  # only a TFMessage topic skips messages: none had the frame
        raise ImportInputError(
            f"topic {topic}: no transform to child frame {what!r} in its {read} messages", bag.path
        )
    track = Track(
        topic, np.asarray(stamps, dtype=np.int64), np.asarray(values, float).reshape(-1, width)
    )
    check_track(track, bag.path)
    return track


def read_ros2_bag(
    path: Path, urdf_joints: list[str], joint_map: dict[str, str], topics: BagTopics
) -> tuple[Measured, dict[str, Any]]:
    """The measured joints (URDF order) and optional tracks of a ROS 2 bag, and what was read
    (for the run description)."""
    if not path.exists():
        raise ImportInputError("no such bag", path)
    _refuse_ros1(path)
    bag = _Bag(path)
    try:
        if bag.reader.message_count == 0:
            raise ImportInputError("the bag holds no messages", path)
        stamps, q, dq, stamp_source = _joints(bag, topics.joints, urdf_joints, joint_map)
        check_joints(stamps, q, dq, urdf_joints, f"topic {topics.joints}", path)
        reference = pose = None
        if topics.reference:
            reference = _track(
                bag,
                topics.reference,
                (POINT_STAMPED,),
                lambda m: (_stamp_ns(m.header), [m.point.x, m.point.y, m.point.z]),
                3,
            )
        if topics.pose:
            msgtype = bag.topics().get(topics.pose, "")
            if msgtype == "tf2_msgs/msg/TFMessage" and not topics.pose_frame:
                raise ImportInputError(
                    f"{topics.pose} is a TFMessage topic: name the platform's child frame "
                    "with --pose-frame",
                    path,
                )
            pose = _track(
                bag,
                topics.pose,
                POSE_TYPES,
                lambda m: _pose_of(m, msgtype, topics.pose_frame),
                7,
                topics.pose_frame,
            )
        storage = sorted({_STORAGE.get(f.suffix, f.suffix) for f in _storage_files(path)})
    finally:
        bag.close()
    settings = {
        "imported_from": str(path),
        "format": "ros2 bag (" + ", ".join(storage or ["?"]) + ")",
        "joint_topic": topics.joints,
        "reference_topic": topics.reference,
        "pose_topic": topics.pose,
        "pose_frame": topics.pose_frame,
        "joint_map": joint_map,
    }
    return Measured(stamps, q, dq, stamp_source, reference, pose), settings


_STORAGE = {".db3": "sqlite3", ".mcap": "mcap"}


def _storage_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    return [p for p in path.iterdir() if p.suffix in _STORAGE]
