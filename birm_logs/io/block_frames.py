"""The recorder's ``/birm/cycle`` messages of a run of cycles of a `CycleBlock`
(planner/planners/cycle_block.py) in one compiled call: `frame_cycle` of each cycle, as
`CycleFrames.write` calls it for that cycle's record, so the bytes are the same.

Why: a block's cycles are contiguous arrays already; a `CycleRecord` per cycle, its ~20 fields
read back and a 43-argument compiled call unboxed per cycle cost ~15 µs of a ~35 µs cycle.
`frame_cycles` loops over the block in compiled code and calls the compiled `frame_cycle` with
the argument types it was compiled for (no second copy of the encoder to compile).
"""

from __future__ import annotations

import sys
from typing import Any, Final

import numpy as np
from numba import njit as _numba_njit
from numpy.typing import NDArray

from birm_logs.format.names import STATUS_VALUES
from birm_logs.io.cycle_frames import NO_ROOM, OK, CycleFrames, frame_cycle
from birm_logs.mcap.chunk_buffer import POS
from planner.planners.cycle_block import CycleBlock

I64 = NDArray[np.int64]
F64 = NDArray[np.float64]
_NO_PLAN: Final = np.zeros(0)
_MAX_T_S: Final = 1e9
"""Cycle times below this (s) give log times that fit an int64 after any start time."""


@_numba_njit(cache=True, nogil=False, error_model="numpy")
def frame_cycles(
    buf: NDArray[np.uint8],
    idx: NDArray[np.uint64],
    state: I64,
    n_joints: int,
    channel: int,
    sequence: int,
    log_times: I64,
    publish_time: int,
    first: int,
    stop: int,
    chunk_limit: int,
    t: F64,
    index: I64,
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
    iterations: I64,
    residual: F64,
    solve_time: F64,
    status: I64,
    kinetic_energy: F64,
    min_clearance: F64,
    plan_velocity: F64,
    a_rows: F64,
    b: F64,
    n_rows: I64,
    distances: F64,
    n_distances: I64,
    points: bytes,
    n_points: int,
    obstacles: bytes,
    n_obstacles: int,
    active: bytes,
    active_at: I64,
    fox: bool,
    tf_channel: int,
    js_channel: int,
    chain: F64,
    fox_tpl: NDArray[np.uint8],
    fox_lay: I64,
) -> tuple[int, int]:
    """Cycles first … stop − 1 of a block into the open chunk, cycle j with sequence number
    ``sequence + j − first`` and log time ``log_times[j − first]``; ``status`` the wire codes,
    ``active[active_at[j]:active_at[j + 1]]`` cycle j's active set as bytes. Stops after the
    cycle that fills the chunk to ``chunk_limit`` bytes, or before one `frame_cycle` answers
    NO_ROOM or NO_FIT for: (cycles written, that answer or OK)."""
    for j in range(first, stop):
        r = n_rows[j]
        got = frame_cycle(
            buf,
            idx,
            state,
            n_joints,
            channel,
            sequence + j - first,
            log_times[j - first],
            publish_time,
            t[j],
            index[j],
            q[j],
            dq[j],
            dq_cmd[j],
            lower[j],
            upper[j],
            x[j],
            x_ref[j],
            xdot_ref[j],
            xdot_task[j],
            base_pose[j],
            iterations[j],
            residual[j],
            solve_time[j],
            status[j],
            kinetic_energy[j],
            min_clearance[j],
            -1,
            plan_velocity,
            0,
            a_rows[j, :r],
            b[j, :r],
            distances[j, : n_distances[j]],
            points,
            n_points,
            obstacles,
            n_obstacles,
            active[active_at[j] : active_at[j + 1]],
            fox,
            tf_channel,
            js_channel,
            chain,
            fox_tpl,
            fox_lay,
        )
        if got != OK:
            return j - first, got
        if state[POS] >= chunk_limit:
            return j + 1 - first, OK
    return stop - first, OK


_ready: list[bool] = []


def compile_frame_cycles(n_joints: int) -> None:
    """Have `frame_cycles` compiled (or loaded from numba's cache) before a run's first block,
    by a call that writes nothing, with the argument types a block gives it: a cold compile
    inside the loop would stall the run (and its progress bar) mid-way."""
    if _ready:
        return
    n, f1, f2 = n_joints, np.zeros(1), np.zeros((1, 1))
    i1 = np.zeros(2, np.int64)
    vec = np.zeros((1, n))
    kernel: Any = frame_cycles
    kernel(
        np.zeros(1, np.uint8), np.zeros((1, 3), np.uint64), np.zeros(2, np.int64), n, 0, 0, i1, 0,
        0, 0, 1, f1, i1, vec, vec, vec, vec, vec, f2, f2, f2, f2, f2, i1, f1, f1, i1, f1, f1,
        _NO_PLAN, np.zeros((1, 1, n)), f2, i1, f2, i1, b"", 0, b"", 0, b"", i1, False, 0, 0,
        f1, np.zeros((5, 0), np.uint8), np.zeros(0, np.int64),
    )  # fmt: skip
    _ready.append(True)


class BlockColumns:
    """What the recorder writes of a block beyond its arrays: the status wire codes, each
    cycle's active set as bytes, the log times before they are made monotonic."""

    def __init__(self, block: CycleBlock, status: I64, active: bytes, at: I64, ns: I64) -> None:
        self.block = block
        self.status = status
        self.active = active
        self.active_at = at
        self.log_ns = ns

    @classmethod
    def of(cls, block: CycleBlock, t0_ns: int) -> BlockColumns | None:
        """The block's columns for a log started at ``t0_ns``, or None when some cycle must be
        written from its record (a status the format does not know, an active index ≥ 256, a
        time whose log time would not fit)."""
        n = block.count
        codes = [STATUS_VALUES.get(s) for s in block.status_names]
        if n == 0 or None in codes or sys.byteorder != "little":
            return None
        status = np.array(codes, np.int64)[block.status[:n]]
        n_active = block.n_active[:n]
        flat = block.active[:n][np.arange(block.active.shape[1]) < n_active[:, None]]
        if flat.size and not 0 <= int(flat.min()) <= int(flat.max()) < 256:
            return None
        at = np.zeros(n + 1, np.int64)
        np.cumsum(n_active, out=at[1:])
        t = block.t[:n]
        if not np.all(np.abs(t) < _MAX_T_S):  # (NaN too)
            return None
        # the recorder's `_log_time`: the start plus round(t · 1e9), half to even as round()
        ns = t0_ns + np.rint(t * 1e9).astype(np.int64)
        return cls(block, status, flat.astype(np.uint8).tobytes(), at, ns)

    def quiet_until(self, first: int, stop: int, next_scene_t: float, status: str) -> int:
        """The first cycle from ``first`` (before ``stop``) at which Foxglove's channels add a
        message beyond /tf and /joint_states (a nearest-pair line due at ``next_scene_t``, a
        status other than ``status``), else ``stop``."""
        block = self.block
        names = block.status_names
        code = names.index(status) if status in names else -1  # type: ignore[arg-type]
        due = (block.t[first:stop] >= next_scene_t) | (block.status[first:stop] != code)
        hit = int(np.argmax(due)) if due.size else 0
        return first + hit if due.size and due[hit] else stop


def write_cycles(
    frames: CycleFrames,
    cols: BlockColumns,
    first: int,
    stop: int,
    log_times: I64,
    sequence: int,
    publish_time: int,
    chunk_limit: int,
) -> int:
    """Cycles first … stop − 1 of ``cols.block`` into ``frames.chunk`` (see `frame_cycles`), with
    their /tf and /joint_states when ``frames`` writes those: how many were written. Fewer than
    asked when the chunk fills to ``chunk_limit`` or the Foxglove layout changes with the second
    of log time; 0 when the first must be written from its record."""
    fox = frames.foxglove_layout(int(log_times[0]))
    if fox is None:
        return 0
    on, chain, tpl, lay = fox
    if on:  # the layout holds for log times below its upper end
        stop = first + int(np.searchsorted(log_times[: stop - first], frames.layout_end, "left"))
    block, c = cols.block, frames.chunk
    kernel: Any = frame_cycles
    done = 0
    while first + done < stop:
        at = first + done
        got, code = kernel(
            c.buf,
            c.idx,
            c.state,
            frames.n_joints,
            frames.channel,
            sequence + done,
            log_times[done:],
            publish_time,
            at,
            stop,
            chunk_limit,
            *_arrays(block, cols),
            frames.points,
            frames.n_points,
            frames.obstacles,
            frames.n_obstacles,
            cols.active,
            cols.active_at,
            on,
            *frames.fox_channels,
            chain,
            tpl,
            lay,
        )
        done += got
        if code == NO_ROOM:
            r = int(block.n_rows[first + done])
            c.reserve((1 << 16) + 24 * (r * frames.n_joints + 2 * r), 3)
        elif code != OK or c.size >= chunk_limit:
            break
    return done


def _arrays(block: CycleBlock, cols: BlockColumns) -> tuple[Any, ...]:
    return (
        block.t,
        block.index,
        block.q,
        block.dq,
        block.dq_cmd,
        block.lower,
        block.upper,
        block.x,
        block.x_ref,
        block.xdot_ref,
        block.xdot_task,
        block.base_pose,
        block.iterations,
        block.residual,
        block.solve_time,
        cols.status,
        block.kinetic_energy,
        block.min_clearance,
        _NO_PLAN,
        block.a_rows,
        block.b,
        block.n_rows,
        block.distances,
        block.n_distances,
    )
