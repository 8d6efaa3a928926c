"""One DAQP workspace kept for a block of QPs, each solved from the state `daqp_quadprog` would
give it: the same iterations and results bit for bit, without its allocation and freeing per
call (~40 mallocs and frees, about a microsecond of a ~10 µs open-loop cycle).

`daqp_quadprog` (csrc/src/api.c of daqp 0.11.0) sets a workspace up on its stack
(`setup_daqp_main`: `allocate_daqp_workspace`, `allocate_daqp_ldp`, then `daqp_update_ldp` with
the full update mask), solves (`daqp_solve`) and frees it. What the allocation leaves in the
workspace does not depend on the QP's data, only on n, the number of soft and binary
constraints (none here: `sense` holds 0 and equalities only) and the problem's size: the struct's
fields (pointers, counters, state, settings), `u` and `prox_mask` zeroed (calloc), the first ms
entries of `scaling` set to 1; every other buffer is uninitialised memory, which daqp writes
before it reads (else its own results would not be reproducible). So `workspace_setup` runs the
two allocations once, with room for the largest problem of the block, and keeps the struct's
bytes; before each QP, `solve_in_workspace` puts those bytes back, zeroes `u` and `prox_mask`
and sets `scaling`'s first entries, then runs `daqp_update_ldp` and `daqp_solve` as
`daqp_quadprog` runs them, and frees what the solve allocated (the equality elimination,
`free_daqp_eq`), as `daqp_quadprog`'s `free_daqp_ldp` does. Nothing else is carried from one
QP to the next: no working set, factorisation, proximal or soft state.

The struct is laid out by hand from types.h (`_Workspace`); `layout_ok()` checks it against the
installed library (the fields the allocation sets, read back) and `daqp_direct.available()`
requires it, so a different layout turns the compiled path off rather than being misread.
tests/planner/test_open_loop_batch.py holds the results to `daqp_quadprog`'s and to the
cycle-by-cycle path's.
"""

from __future__ import annotations

import ctypes
from typing import Any, cast

import llvmlite.binding as llvm
import numpy as np
from numba import carray, types
from numba.extending import intrinsic
from numpy.typing import NDArray

from planner.jit import njit, njit_inline

_P = ctypes.c_void_p
_WORKSPACE_FIELDS = (
    ("qp", _P), ("n", ctypes.c_int), ("m", ctypes.c_int), ("ms", ctypes.c_int),
    ("M", _P), ("dupper", _P), ("dlower", _P), ("Rinv", _P), ("v", _P), ("sense", _P),
    ("scaling", _P), ("RinvD", _P), ("x", _P), ("xold", _P), ("lam", _P), ("lam_star", _P),
    ("u", _P), ("fval", ctypes.c_double), ("L", _P), ("D", _P), ("xldl", _P), ("zldl", _P),
    ("reuse_ind", ctypes.c_int), ("WS", _P), ("n_active", ctypes.c_int),
    ("iterations", ctypes.c_int), ("sing_ind", ctypes.c_int), ("prox_mask", _P),
    ("n_prox", ctypes.c_int), ("soft_slack", ctypes.c_double), ("settings", _P), ("bnb", _P),
    ("outer_iter", ctypes.c_int), ("hierarchy", _P), ("avi", _P), ("eq", _P), ("timer", _P),
    ("Mu", _P), ("rho_ls", _P), ("rho_us", _P), ("w_ls", _P), ("w_us", _P),
    ("state", ctypes.c_int),
)  # fmt: skip


class _Workspace(ctypes.Structure):
    """DAQPWorkspace of csrc/include/types.h (daqp 0.11.0)."""

    _fields_ = _WORKSPACE_FIELDS


_SLACK_WORDS = 32
"""Zeroed words after the struct: room should the library's struct be longer than this one
(`layout_ok` also checks that the allocation left them untouched)."""
_STRUCT_WORDS = (ctypes.sizeof(_Workspace) + 7) // 8 + _SLACK_WORDS
_READY, _U, _PROX, _SCALING, _N, _M_MAX = range(6)
_HEADER = 8
_LIVE = _HEADER
_SNAPSHOT = _LIVE + _STRUCT_WORDS
WORKSPACE_WORDS = _SNAPSHOT + _STRUCT_WORDS
"""Length of the int64 array `workspace_setup` takes: a header (set up or not, the addresses
of u, prox_mask and scaling, n, the largest m), the live struct, the struct as allocated."""
_OFF_SETTINGS = _Workspace.settings.offset // 8
_OFF_U = _Workspace.u.offset // 8
_OFF_PROX = _Workspace.prox_mask.offset // 8
_OFF_SCALING = _Workspace.scaling.offset // 8
_OFF_MU = _Workspace.Mu.offset // 8
_FULL_SETUP_MASK = 1 | 2 | 4 | 8 | 16 | 64 | 128
"""`setup_daqp_ldp`'s mask as `daqp_quadprog` gives it: Rinv, M, v, d, sense (H and f given),
unconstrained and eliminate (DAQP_UPDATE_* of constants.h)."""
_NOT_PLAIN_SENSE = 8 | 16
"""DAQP_SOFT | DAQP_BINARY: constraints that change what the allocation reserves."""

_SYMBOLS = {
    "allocate_daqp_workspace": types.void(types.intp, types.intc, types.intc),
    "allocate_daqp_ldp": types.void(
        types.intp, types.intc, types.intc, types.intc, types.intc, types.intc
    ),
    "daqp_update_ldp": types.intc(types.intc, types.intp, types.intp),
    "daqp_solve": types.void(types.intp, types.intp),
    "free_daqp_eq": types.void(types.intp),
    "free_daqp_ldp": types.void(types.intp),
    "free_daqp_workspace": types.void(types.intp),
}
"""The daqp functions called, by symbol (as `daqp_direct` calls `daqp_quadprog`); the pointers
go as machine words."""
_C: dict[str, Any] = {name: types.ExternalFunction(name, sig) for name, sig in _SYMBOLS.items()}
_allocate_workspace = _C["allocate_daqp_workspace"]
_allocate_ldp = _C["allocate_daqp_ldp"]
_update_ldp = _C["daqp_update_ldp"]
_solve = _C["daqp_solve"]
_free_eq = _C["free_daqp_eq"]
_free_ldp = _C["free_daqp_ldp"]
_free_workspace = _C["free_daqp_workspace"]


def register(lib: ctypes.CDLL) -> None:
    """Make the daqp functions above known to the compiled code (the loaded extension `lib`)."""
    for name in _SYMBOLS:
        llvm.add_symbol(name, int(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value or 0))


def layout_ok(lib: ctypes.CDLL, settings: ctypes.Structure) -> bool:
    """The installed library's allocation fills `_Workspace`'s fields as api.c's does (n = 5,
    m = 9 of which 5 bounds); the struct's slack left untouched."""
    words = np.zeros(_STRUCT_WORDS, dtype=np.int64)
    ws = _Workspace.from_address(words.ctypes.data)
    ws.settings = ctypes.addressof(settings)
    ptr = ctypes.c_void_p(words.ctypes.data)
    lib.allocate_daqp_workspace(ptr, ctypes.c_int(5), ctypes.c_int(0))
    ok = (
        ws.n == 5
        and bool(ws.u)
        and ws.x == ws.u
        and all(getattr(ws, f) for f in ("lam", "lam_star", "WS", "D", "xldl", "zldl", "L"))
        and all(getattr(ws, f) for f in ("xold", "prox_mask"))
        and (ws.n_prox, ws.state, ws.soft_slack, ws.outer_iter) == (0, 0, 0.0, 1)
        and (ws.sing_ind, ws.n_active, ws.reuse_ind) == (-1, 0, 0)
        and not any(getattr(ws, f) for f in ("Rinv", "RinvD", "v", "scaling", "Mu", "bnb"))
        and not any(getattr(ws, f) for f in ("hierarchy", "avi", "eq", "timer", "rho_ls"))
        and ws.settings == ctypes.addressof(settings)
    )
    lib.allocate_daqp_ldp(ptr, *(ctypes.c_int(v) for v in (5, 9, 5, 1, 1)))
    ok = ok and all(getattr(ws, f) for f in ("M", "dupper", "dlower", "Rinv", "v", "sense"))
    ok = ok and bool(ws.scaling) and bool(ws.Mu) and not ws.RinvD
    if ok:
        ok = list((ctypes.c_double * 5).from_address(ws.scaling)) == [1.0] * 5
    ok = ok and not words[(ctypes.sizeof(_Workspace) + 7) // 8 :].any()
    ws.settings = None  # the caller's (free_daqp_workspace frees a settings it finds)
    lib.free_daqp_ldp(ptr)
    lib.free_daqp_workspace(ptr)
    return bool(ok)


def _pointer_intrinsic(dtype: Any) -> Any:
    """An intrinsic taking a machine word to a pointer to `dtype` (for `numba.carray`)."""

    def typer(typingctx: Any, address: Any) -> Any:
        sig = cast(Any, types.CPointer(dtype))(types.intp)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

        return sig, codegen

    return intrinsic(typer)


_f64_at: Any = _pointer_intrinsic(types.float64)
_i32_at: Any = _pointer_intrinsic(types.int32)


@njit
def workspace_setup(
    workspace: NDArray[np.int64], n: int, m_max: int, settings_address: int
) -> None:
    """Allocate, as `daqp_quadprog` would, a workspace for QPs of n variables (all of them with
    simple bounds) and up to m_max constraints into `workspace` (WORKSPACE_WORDS, int64), and
    keep its struct; `workspace_free` frees it. Requires `daqp_direct.available()`."""
    live = workspace[_LIVE:_SNAPSHOT]
    snapshot = workspace[_SNAPSHOT:]
    live[:] = 0
    live[_OFF_SETTINGS] = settings_address
    address = live.ctypes.data
    _allocate_workspace(address, n, 0)
    _allocate_ldp(address, n, m_max, n, 1, 1)
    snapshot[:] = live
    workspace[_U] = live[_OFF_U]
    workspace[_PROX] = live[_OFF_PROX]
    workspace[_SCALING] = live[_OFF_SCALING]
    workspace[_N] = n
    workspace[_M_MAX] = m_max
    workspace[_READY] = 1


@njit
def workspace_free(workspace: NDArray[np.int64]) -> None:
    """Free what `workspace_setup` allocated (nothing if it was not set up)."""
    if workspace[_READY] == 0:
        return
    live = workspace[_LIVE:_SNAPSHOT]
    live[:] = workspace[_SNAPSHOT:]
    live[_OFF_SETTINGS] = 0  # the caller's settings (free_daqp_workspace frees one it finds)
    _free_ldp(live.ctypes.data)
    _free_workspace(live.ctypes.data)
    workspace[_READY] = 0


@njit_inline
def solve_in_workspace(
    workspace: NDArray[np.int64],
    n: int,
    ms: int,
    sense: NDArray[np.intc],
    problem_address: int,
    result_address: int,
    result: NDArray[np.int64],
) -> bool:
    """`daqp_quadprog(result, problem, settings)` in the set-up `workspace` (see above): False,
    and nothing done, when the workspace is not set up or not made for this problem (n, m,
    soft or binary constraints); `result` is the DAQPResult words at `result_address`, zeroed
    from its third word on."""
    m = sense.shape[0]
    if workspace[_READY] == 0 or workspace[_N] != n or m > workspace[_M_MAX]:
        return False
    for i in range(m):
        if sense[i] & _NOT_PLAIN_SENSE:
            return False
    live = workspace[_LIVE:_SNAPSHOT]
    live[:] = workspace[_SNAPSHOT:]
    u = carray(_f64_at(workspace[_U]), n)
    u[:] = 0.0
    prox_mask = carray(_i32_at(workspace[_PROX]), n)
    prox_mask[:] = 0
    scaling = carray(_f64_at(workspace[_SCALING]), ms)
    scaling[:] = 1.0
    if m == ms:  # allocate_daqp_ldp leaves Mu NULL without general constraints
        live[_OFF_MU] = 0
    address = live.ctypes.data
    flag = _update_ldp(_FULL_SETUP_MASK, address, problem_address)
    if flag < 0:  # setup_daqp_main's failure: the exit flag, nothing solved
        result[4] = np.int64(flag) & 0xFFFFFFFF
    else:
        _solve(result_address, address)
    _free_eq(address)
    return True
