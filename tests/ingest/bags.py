"""ROS 2 (and ROS 1) bags written by rosbags for the import tests: a smooth joint motion of the
BIRM at ~100 Hz with header-stamp jitter, joints named and out of URDF order."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

JOINTS = ["joint1", "joint2", "joint3", "joint4", "joint5"]
BAG_ORDER = [3, 0, 4, 2, 1]
"""The bag lists the joints in this order of the URDF's (joint4, joint1, joint5, ...)."""
T0_NS = 1_765_000_000_123_456_789
Q0 = np.array([0.0, 0.399863636853, 0.000371011163, -0.303445430860, 0.000573269992])
SECONDS = 3.0
AMP = np.array([0.1, 0.06, 0.05, 0.12, 0.2])
FREQ_HZ = np.array([1, 2, 1, 1, 2]) / SECONDS
"""Whole periods over SECONDS: the motion starts and ends at rest."""


def motion(t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """q(t), q̇(t) of the test motion (URDF order), t in s from the first stamp: rest to rest,
    within the BIRM's velocity limits."""
    w = 2 * np.pi * FREQ_HZ
    q = Q0 + AMP * (1 - np.cos(w * t[:, None])) / 2
    dq = AMP * w * np.sin(w * t[:, None]) / 2
    return q, dq


def stamps_ns(
    seconds: float = SECONDS, rate_hz: float = 100.0, jitter_s: float = 0.002
) -> NDArray[np.int64]:
    """Header stamps at rate_hz from 0 to ``seconds`` with uniform ±jitter_s jitter (seeded;
    none on the first and last)."""
    n = round(seconds * rate_hz) + 1
    rng = np.random.default_rng(7)
    nominal = np.arange(n) / rate_hz
    jit = rng.uniform(-jitter_s, jitter_s, n)
    jit[0] = jit[-1] = 0.0
    return T0_NS + np.round((nominal + jit) * 1e9).astype(np.int64)


def write_bag(
    path: Path,
    storage: str = "sqlite3",
    *,
    stamps: NDArray[np.int64] | None = None,
    names: Sequence[str] | None = None,
    velocity: bool = True,
    edit: Callable[[int, FloatArray], FloatArray] | None = None,
    joint_topic: str = "/joint_states",
    extra: Callable[..., None] | None = None,
    messages: bool = True,
    joints: tuple[FloatArray, FloatArray] | None = None,
    received: NDArray[np.int64] | None = None,
) -> Path:
    """A ROS 2 bag at ``path`` (a directory) with JointState on ``joint_topic``: the test motion
    of the BIRM in BAG_ORDER, or ``joints`` (q, q̇ of each stamp, in the order of ``names``);
    ``edit(k, q)`` may change the positions of message k; ``extra(writer, typestore, stamps)``
    may add topics; ``received``: the bag (receive) times, by default just after the stamps."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    js = ts.types["sensor_msgs/msg/JointState"]
    header, stamp = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    stamps = stamps_ns() if stamps is None else stamps
    t = (stamps - stamps[0]) / 1e9
    q, dq = motion(t)
    q, dq = (q[:, BAG_ORDER], dq[:, BAG_ORDER]) if joints is None else joints
    names = [JOINTS[i] for i in BAG_ORDER] if names is None else list(names)
    received = np.sort(stamps) + 300_000 if received is None else received
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conn = w.add_connection(joint_topic, js.__msgtype__, typestore=ts)
        for k in range(len(stamps) if messages else 0):
            ns = int(stamps[k])
            pos = np.ascontiguousarray(q[k])
            if edit is not None:
                pos = edit(k, pos.copy())
            msg = js(
                header=header(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                name=names,
                position=pos,
                velocity=np.ascontiguousarray(dq[k]) if velocity else np.zeros(0),
                effort=np.zeros(0),
            )
            # bag (receive) time in message order, a little after the stamps, as a recorder's
            w.write(conn, int(received[k]), ts.serialize_cdr(msg, js.__msgtype__))
        if extra is not None:
            extra(w, ts, stamps)
    return path


def write_ros1_bag(path: Path) -> Path:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    js = ts.types["sensor_msgs/msg/JointState"]
    header, stamp = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    with Writer(path) as w:
        conn = w.add_connection("/joint_states", js.__msgtype__, typestore=ts)
        for k in range(10):
            ns = T0_NS + k * 10_000_000
            msg = js(
                header=header(seq=k, stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                name=JOINTS,
                position=Q0.copy(),
                velocity=np.zeros(5),
                effort=np.zeros(0),
            )
            w.write(conn, ns, ts.serialize_ros1(msg, js.__msgtype__))
    return path
