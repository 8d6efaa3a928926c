"""The recorder's per-cycle ``/birm/cycle`` message in one compiled call: the length check,
the ``birm.Cycle`` bytes (birm_logs.format.cycle_wire) and the MCAP Message record, written
straight into the writer's open chunk (birm_logs.mcap.chunk_buffer).

`CycleFrames.write` takes the records every planner makes (ndarray fields, a known status,
integers and floats in range); for anything else it answers False and the recorder encodes the
record with the reference encoder (birm_logs.format.cycle_encoder), which also words the
errors. The bytes are the same either way (tests/logs/test_cycle_wire.py).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, Final

import numpy as np
from numba import njit as _numba_njit
from numpy.typing import NDArray

from birm_logs.format.cycle_wire import cycle_size_bound, put_cycle
from birm_logs.format.foxglove_robot import put_joint_states, put_tf
from birm_logs.format.names import PLAN_STATUS_VALUES, STATUS_VALUES
from birm_logs.mcap.chunk_buffer import MESSAGE_HEAD, POS, ROWS, ChunkBuffer, frame_message
from planner.planners.cycle_record import CycleRecord

OK, NO_ROOM, NO_FIT, OK_WITHOUT_FOXGLOVE = 0, 1, 2, 3
_ND: Final = np.ndarray
_U32: Final = 1 << 32
_I63: Final = 1 << 63
_STATUS_CODE: Final = dict(STATUS_VALUES)
_PLAN_CODE: Final = {"": -1, **PLAN_STATUS_VALUES}
_LITTLE: Final = sys.byteorder == "little"
U8 = NDArray[np.uint8]
F64 = NDArray[np.float64]
_compiled: list[bool] = []


@_numba_njit(cache=True, nogil=False, error_model="numpy")
def frame_cycle(
    buf: U8,
    idx: NDArray[np.uint64],
    state: NDArray[np.int64],
    n_joints: int,
    channel: int,
    sequence: int,
    log_time: int,
    publish_time: int,
    t: float,
    index: int,
    q: F64,
    dq: F64,
    dq_cmd: F64,
    lower: F64,
    upper: F64,
    x: F64,
    x_ref: F64,
    xdot_ref: F64,
    xdot_task: F64,
    base_pose: F64,
    iterations: int,
    residual: float,
    solve_time: float,
    status: int,
    kinetic_energy: float,
    min_clearance: float,
    plan_status: int,
    plan_velocity: F64,
    plan_version: int,
    a_rows: F64,
    b: F64,
    distances: F64,
    points: bytes,
    n_points: int,
    obstacles: bytes,
    n_obstacles: int,
    active: bytes,
    fox: bool,
    tf_channel: int,
    js_channel: int,
    chain: F64,
    fox_tpl: NDArray[np.uint8],
    fox_lay: NDArray[np.int64],
) -> int:
    """One Cycle message into the chunk (compiled holding the GIL, unlike planner.jit's
    kernels: a ~1 µs call gains nothing from releasing it, and each release lets the I/O
    thread take the GIL from the control loop for up to a switch interval).

    OK; NO_ROOM (nothing written: grow the chunk, call again); NO_FIT (the record does not
    fit the URDF: nothing written, the reference path words the error). With ``fox``, the
    cycle's /tf and /joint_states follow it (foxglove_robot.put_tf, put_joint_states);
    OK_WITHOUT_FOXGLOVE: a cycle without a base pose, written without them."""
    n = n_joints
    nd = distances.size
    if not (
        n > 0
        and q.size == n
        and dq.size == n
        and (dq_cmd.size == 0 or dq_cmd.size == n)
        and (lower.size == 0 or lower.size == n)
        and (upper.size == 0 or upper.size == n)
        and (plan_velocity.size == 0 or plan_velocity.size == n)
        and (x.size == 0 or x.size == 3)
        and (x_ref.size == 0 or x_ref.size == 3)
        and (xdot_ref.size == 0 or xdot_ref.size == 3)
        and (xdot_task.size == 0 or xdot_task.size == 3)
        and (base_pose.size == 0 or base_pose.size == 7)
        and a_rows.size == n * b.size
        and n_points == nd
        and n_obstacles == nd
    ):
        return NO_FIT
    n_doubles = 4 * n + 5 * 3 + 7 + a_rows.size + b.size + nd + 2
    bound = MESSAGE_HEAD + cycle_size_bound(n_doubles, len(points) + len(obstacles) + len(active))
    fox = fox and base_pose.size == 7
    if fox:
        bound += 2 * MESSAGE_HEAD + fox_tpl.shape[1]
    at = state[POS]
    if at + bound > buf.size or state[ROWS] + 3 > idx.shape[0]:
        return NO_ROOM
    end = put_cycle(
        buf,
        at + MESSAGE_HEAD,
        t,
        index,
        q,
        dq,
        dq_cmd,
        lower,
        upper,
        x,
        x_ref,
        xdot_ref,
        xdot_task,
        base_pose,
        iterations,
        residual,
        solve_time,
        status,
        kinetic_energy,
        min_clearance,
        plan_status,
        plan_velocity,
        plan_version,
        a_rows,
        b,
        distances,
        points,
        obstacles,
        active,
    )
    frame_message(buf, idx, state, channel, sequence, log_time, publish_time, end)
    if not fox:
        return OK if fox_tpl.shape[1] == 0 else OK_WITHOUT_FOXGLOVE
    end = put_tf(buf, state[POS] + MESSAGE_HEAD, log_time, base_pose, q, chain, fox_tpl, fox_lay)
    frame_message(buf, idx, state, tf_channel, 0, log_time, publish_time, end)
    end = put_joint_states(buf, state[POS] + MESSAGE_HEAD, log_time, q, dq, fox_tpl, fox_lay)
    frame_message(buf, idx, state, js_channel, 0, log_time, publish_time, end)
    return OK


def _usual_types_only() -> None:
    """Compile `frame_cycle` for the planners' records only (float64 C-contiguous arrays, the
    name payloads and ``active`` bytes objects) and no others: a
    record of other dtypes or layouts is refused by the dispatcher (TypeError) and goes to the
    reference path, instead of a compile of seconds inside a control loop or a kernel that
    would copy the bytes of a float32 array as if they were doubles."""
    if not hasattr(frame_cycle, "disable_compile"):  # NUMBA_DISABLE_JIT=1: a plain function
        return
    from numba import types as nt

    u8, u8ro = nt.Array(nt.uint8, 1, "C"), nt.Bytes(nt.uint8, 1, "C", readonly=True)
    f1, f2, i, f = nt.Array(nt.float64, 1, "C"), nt.Array(nt.float64, 2, "C"), nt.int64, nt.float64
    head = (u8, nt.Array(nt.uint64, 2, "C"), nt.Array(nt.int64, 1, "C"), i, i, i, i, i, f, i)
    arrays = (f1,) * 10
    scalars = (i, f, f, i, f, f, i, f1, i, f2, f1, f1, u8ro, i, u8ro, i, u8ro)
    fox = (nt.boolean, i, i, f1, nt.Array(nt.uint8, 2, "C"), nt.Array(nt.int64, 1, "C"))
    kernel: Any = frame_cycle
    kernel.compile((*head, *arrays, *scalars, *fox))
    kernel.disable_compile()


Packed = tuple[F64, NDArray[np.uint8], NDArray[np.int64]]
_NO_FOX: Final = (np.zeros(0), np.zeros((5, 0), np.uint8), np.zeros(0, np.int64))


class CycleFrames:
    """Writes a run's cycles on ``channel`` into ``chunk`` (the writer's open chunk), and
    with `with_foxglove` their /tf and /joint_states in the same call."""

    def __init__(self, chunk: ChunkBuffer, channel: int, n_joints: int) -> None:
        if not _compiled:
            _usual_types_only()
            _compiled.append(True)
        self.chunk = chunk
        self.channel = channel
        self.n_joints = n_joints
        self.points = b""
        self.n_points = 0
        self.obstacles = b""
        self.n_obstacles = 0
        self._fox: Callable[[int], Packed | None] | None = None
        self._fox_channels = (0, 0)
        self._packed: Packed = _NO_FOX
        self._packed_ns = (0, 0)  # the log times the packed layout is for

    def set_names(self, points: bytes, n_points: int, obstacles: bytes, n_obstacles: int) -> None:
        """The packed payloads of the name ids the next cycles carry (and how many ids)."""
        self.points = bytes(points)
        self.n_points = n_points
        self.obstacles = bytes(obstacles)
        self.n_obstacles = n_obstacles

    def with_foxglove(
        self, tf_channel: int, js_channel: int, packed: Callable[[int], Packed | None]
    ) -> None:
        """Write /tf and /joint_states too, with `FoxgloveRun.packed`'s arrays at each
        cycle's log time (None from it: leave them to the caller)."""
        self._fox = packed
        self._fox_channels = (tf_channel, js_channel)
        self._packed_ns = (0, 0)

    @property
    def fox_channels(self) -> tuple[int, int]:
        """The /tf and /joint_states channels (0, 0 without them)."""
        return self._fox_channels

    @property
    def layout_end(self) -> int:
        """The log time from which the Foxglove layout `foxglove_layout` gave no longer holds."""
        return self._packed_ns[1]

    def foxglove_layout(self, log_time: int) -> tuple[bool, F64, U8, NDArray[np.int64]] | None:
        """What `write` passes for /tf and /joint_states at ``log_time``: (written with the cycle,
        chain, templates, layout); None when the caller must write them from here (`write` then
        answers OK_WITHOUT_FOXGLOVE)."""
        if self._fox is None:
            return (False, *_NO_FOX)
        lo, hi = self._packed_ns
        if not lo <= log_time < hi and not self._refresh(log_time):
            return None
        return (True, *self._packed)

    def _refresh(self, log_time: int) -> bool:
        """The packed layout for ``log_time`` (it changes when the seconds' varint length
        does); False: no Foxglove messages from here."""
        assert self._fox is not None
        got = self._fox(log_time)
        if got is None:
            return False
        self._packed = got
        lo = log_time - log_time % 1_000_000_000
        self._packed_ns = (lo, lo + 1_000_000_000)  # re-asked once per second of log time
        return True

    def write(self, rec: CycleRecord, sequence: int, log_time: int, publish_time: int) -> int:
        """Append ``rec`` to the open chunk: OK (with its /tf and /joint_states when asked
        for), OK_WITHOUT_FOXGLOVE (the cycle alone: the caller writes the Foxglove messages
        its own way), or NO_FIT (nothing written: encode it with the reference encoder)."""
        try:
            status = _STATUS_CODE.get(rec.status)  # type: ignore[call-overload]
            plan_status = _PLAN_CODE.get(rec.plan_status)
            listed = rec.active
            active = bytes(listed) if type(listed) is list or type(listed) is tuple else None
            if status is None or plan_status is None or active is None or not _LITTLE:
                return NO_FIT
            index, iterations = int(rec.index), int(rec.iterations)
            version = int(rec.plan_version) if plan_status >= 0 else 0
        except (TypeError, ValueError, OverflowError):  # (an active index >= 256: bytes())
            return NO_FIT
        if not (0 <= index < _I63 and 0 <= iterations < _U32 and 0 <= version < _U32):
            return NO_FIT
        fox = self._fox is not None
        if fox:
            lo, hi = self._packed_ns
            if not lo <= log_time < hi:
                fox = self._refresh(log_time)
        chain, tpl, lay = self._packed if fox else _NO_FOX
        c = self.chunk
        try:
            got = frame_cycle(
                c.buf,
                c.idx,
                c.state,
                self.n_joints,
                self.channel,
                sequence,
                log_time,
                publish_time,
                rec.t,
                index,
                rec.q,
                rec.dq,
                rec.dq_cmd,
                rec.lower,
                rec.upper,
                rec.x,
                rec.x_ref,
                rec.xdot_ref,
                rec.xdot_task,
                rec.base_pose,
                iterations,
                rec.residual,
                rec.solve_time,
                status,
                rec.kinetic_energy,
                rec.min_clearance,
                plan_status,
                rec.plan_velocity,
                version,
                rec.a_rows,
                rec.b,
                rec.distances,
                self.points,
                self.n_points,
                self.obstacles,
                self.n_obstacles,
                active,
                fox,
                *self._fox_channels,
                chain,
                tpl,
                lay,
            )
        except (TypeError, ValueError, OverflowError):
            # not the usual types (see _usual_types_only): the reference path
            return NO_FIT
        if got == NO_ROOM:
            c.reserve((1 << 16) + 24 * (rec.a_rows.size + 2 * rec.b.size), 3)
            return self.write(rec, sequence, log_time, publish_time)
        if got == OK and self._fox is not None and not fox:
            return OK_WITHOUT_FOXGLOVE
        return int(got)
