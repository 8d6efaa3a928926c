"""What a field recording measured, checked: joint positions (and velocities when recorded) at
their own stamps, and optionally a reference point and a platform pose at theirs; and how the
log's per-cycle values are made from them (velocities differentiated over the stamps when not
recorded, the reference and the pose interpolated to the joint stamps)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from birm_logs.errors import ImportInputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

VELOCITY_MEASURED = "measured"
VELOCITY_DIFFERENTIATED = "differentiated"


@dataclass(frozen=True)
class Track:
    """One recorded quantity other than the joints: stamps (ns) and values (N, width)."""

    topic: str
    stamps_ns: IntArray
    values: FloatArray


@dataclass(frozen=True)
class Measured:
    """The joints of a recording, in URDF joint order, at strictly increasing stamps."""

    stamps_ns: IntArray
    q: FloatArray
    dq: FloatArray | None
    """As recorded (None: the recording has no velocities)."""
    stamps: str
    """Where the stamps come from (``header``: the messages' header stamps)."""
    reference: Track | None = None
    pose: Track | None = None


def check_joints(
    stamps_ns: IntArray,
    q: FloatArray,
    dq: FloatArray | None,
    joint_names: Sequence[str],
    what: str,
    path: Path,
) -> None:
    """Refuse a recording the log could not hold truthfully: no samples, stamps that do not
    strictly increase, non-finite positions or velocities (each named with its row)."""
    if stamps_ns.size == 0:
        raise ImportInputError(f"{what} holds no samples", path)
    if stamps_ns.size < 2:
        raise ImportInputError(f"{what} holds a single sample; a log needs at least two", path)
    back = np.flatnonzero(np.diff(stamps_ns) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise ImportInputError(
            f"{what}: stamps do not strictly increase at sample {i} "
            f"({stamps_ns[i] / 1e9:.9f} s after {stamps_ns[i - 1] / 1e9:.9f} s; "
            f"{back.size} such step(s))",
            path,
        )
    for arr, kind in ((q, "position"), (dq, "velocity")):
        if arr is None:
            continue
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            row, col = (int(v) for v in bad[0])
            raise ImportInputError(
                f"{what}: {kind} of joint {joint_names[col]!r} is {arr[row, col]} at sample "
                f"{row} ({len(bad)} non-finite value(s))",
                path,
            )


def check_track(track: Track, path: Path) -> None:
    if track.stamps_ns.size == 0:
        raise ImportInputError(f"topic {track.topic} holds no messages", path)
    if (np.diff(track.stamps_ns) <= 0).any():
        raise ImportInputError(f"topic {track.topic}: stamps do not strictly increase", path)
    if not np.isfinite(track.values).all():
        raise ImportInputError(f"topic {track.topic} holds non-finite values", path)


def velocities(m: Measured) -> tuple[FloatArray, str]:
    """The joint velocities of every sample and how they were obtained: as recorded, or
    differentiated over the stamps (second-order central differences on the uneven grid,
    one-sided at the ends)."""
    if m.dq is not None:
        return m.dq, VELOCITY_MEASURED
    t = (m.stamps_ns - m.stamps_ns[0]) / 1e9
    return np.gradient(m.q, t, axis=0), VELOCITY_DIFFERENTIATED


def next_stamps(stamps_ns: IntArray) -> IntArray:
    """t_{k+1} of each sample (a birm cycle holds the reference for the next cycle's time);
    the last sample's is one median step later."""
    step = int(np.median(np.diff(stamps_ns)))
    return np.concatenate([stamps_ns[1:], stamps_ns[-1:] + step])


def interpolate(track: Track, at_ns: IntArray) -> FloatArray:
    """The track's values at ``at_ns``, linear between its samples and held at its ends."""
    x = (track.stamps_ns - track.stamps_ns[0]).astype(float)
    xi = (at_ns - track.stamps_ns[0]).astype(float)
    return np.column_stack([np.interp(xi, x, v) for v in track.values.T])


def reference_rows(track: Track, stamps_ns: IntArray) -> tuple[FloatArray, FloatArray]:
    """x_ref(t_{k+1}) and ẋ_ref(t_{k+1}) (differentiated over the reference's own stamps)."""
    at = next_stamps(stamps_ns)
    if track.stamps_ns.size > 1:
        t = (track.stamps_ns - track.stamps_ns[0]) / 1e9
        rate = np.gradient(track.values, t, axis=0)
    else:
        rate = np.zeros_like(track.values)
    return interpolate(track, at), interpolate(Track(track.topic, track.stamps_ns, rate), at)


def pose_rows(track: Track, stamps_ns: IntArray) -> FloatArray:
    """Platform pose (xyz, quaternion xyzw) at each joint stamp: position linear, orientation
    normalised linear interpolation (signs aligned first, so q and -q do not average to 0)."""
    quats = track.values[:, 3:7].copy()
    for i in range(1, len(quats)):
        if quats[i] @ quats[i - 1] < 0:
            quats[i] = -quats[i]
    norms = np.linalg.norm(quats, axis=1)
    if (norms < 1e-9).any():
        raise ImportInputError(f"topic {track.topic} holds a zero quaternion")
    aligned = Track(track.topic, track.stamps_ns, np.hstack([track.values[:, :3], quats]))
    out = interpolate(aligned, stamps_ns)
    out[:, 3:7] /= np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
    return out
