"""DAQP's C entry point `daqp_quadprog` called from compiled code (numba), for batches of cycles.

`daqp.solve` (the Cython wrapper `DaqpSolver` uses) spends most of its ~4 µs in Python: argument
conversion, the settings' keyword arguments, the result dict. An open-loop replay solves thousands
of independent QPs, so `quadprog` below calls the same C function the wrapper calls, on the same
data and settings: the results are the wrapper's bit for bit (tests/planner/test_open_loop_batch.py
holds a whole recorded log to that).

The three C structs are laid out by hand (`DAQPProblem`, `DAQPSettings`, `DAQPResult` of the
installed daqp's csrc/include/types.h and api.h). They are checked against the daqp versions read
(`LAYOUT_VERSIONS`); for any other version `available()` is False and the callers keep the
wrapper, so a changed layout can never be misread. A block of QPs can also be solved in one
workspace kept for all of them, with `daqp_quadprog`'s results (daqp_workspace.py, whose
struct `available()` also checks against the library).
"""

from __future__ import annotations

import ctypes
import inspect
from collections.abc import Mapping
from functools import cache
from importlib import metadata
from typing import Any

import llvmlite.binding as llvm
import numpy as np
from numba import types
from numpy.typing import NDArray

from planner.jit import njit_inline
from planner.qp.solvers import daqp_workspace
from planner.qp.solvers.daqp_workspace import solve_in_workspace

FloatArray = NDArray[np.float64]

LAYOUT_VERSIONS = ("0.11.0",)
"""daqp releases whose struct layout this module was written against (types.h, api.h)."""

SETTINGS_FIELDS = (
    ("primal_tol", ctypes.c_double),
    ("dual_tol", ctypes.c_double),
    ("zero_tol", ctypes.c_double),
    ("pivot_tol", ctypes.c_double),
    ("progress_tol", ctypes.c_double),
    ("cycle_tol", ctypes.c_int),
    ("iter_limit", ctypes.c_int),
    ("fval_bound", ctypes.c_double),
    ("eps_prox", ctypes.c_double),
    ("eta_prox", ctypes.c_double),
    ("rho_soft", ctypes.c_double),
    ("rel_subopt", ctypes.c_double),
    ("abs_subopt", ctypes.c_double),
    ("sing_tol", ctypes.c_double),
    ("refactor_tol", ctypes.c_double),
    ("time_limit", ctypes.c_double),
    ("w_soft", ctypes.c_double),
    ("eq_reduction", ctypes.c_int),
    ("presolve", ctypes.c_int),
)


class _Settings(ctypes.Structure):
    _fields_ = SETTINGS_FIELDS


PROBLEM_WORDS = 10
"""DAQPProblem as 8-byte words: (n | m << 32), ms, H, f, A, bupper, blower, sense, break_points,
(nh | problem_type << 32)."""
RESULT_WORDS = 8
"""DAQPResult as 8-byte words: x, lam, fval, soft_slack, (exitflag | iter << 32), nodes,
solve_time, setup_time."""


@cache
def _library() -> ctypes.CDLL | None:
    """The loaded daqp extension when its structs are the ones laid out here and in
    daqp_workspace.py (checked against the library), else None."""
    try:
        import daqp

        if metadata.version("daqp") not in LAYOUT_VERSIONS:
            return None
        lib = ctypes.CDLL(str(daqp.__file__))
        if not daqp_workspace.layout_ok(lib, _Settings()):
            return None
        return lib
    except (ImportError, OSError, AttributeError, metadata.PackageNotFoundError):
        return None


def _entry() -> int:
    """Address of `daqp_quadprog` in the loaded daqp extension, 0 when it cannot be used."""
    lib = _library()
    return 0 if lib is None else int(ctypes.cast(lib.daqp_quadprog, ctypes.c_void_p).value or 0)


def available() -> bool:
    """The C entry points are there and their structs are the ones laid out here."""
    return _entry() != 0


def settings_struct(settings: Mapping[str, Any]) -> ctypes.Structure:
    """DAQPSettings as `daqp.solve(..., **settings)` fills it: its keyword defaults, then
    `settings`. A key the struct does not have raises TypeError, as the wrapper does."""
    import daqp

    defaults = {
        name: p.default
        for name, p in inspect.signature(daqp.solve).parameters.items()
        if p.default is not inspect.Parameter.empty
    }
    fields = {name for name, _ in SETTINGS_FIELDS}
    unknown = set(settings) - set(defaults)
    if unknown:
        raise TypeError(f"daqp.solve() got unexpected keyword arguments {sorted(unknown)}")
    values = {**{k: v for k, v in defaults.items() if k in fields}, **settings}
    extra = set(settings) - fields
    if extra:  # a wrapper option (warm start, …) without a struct field: not a plain solve
        raise TypeError(f"daqp settings {sorted(extra)} have no field in DAQPSettings")
    return _Settings(**{k: values[k] for k in fields})


_SYMBOL = "daqp_quadprog"
_quadprog_c: Any = types.ExternalFunction(_SYMBOL, types.void(types.intp, types.intp, types.intp))
"""`daqp_quadprog(DAQPResult*, DAQPProblem*, DAQPSettings*)` by its symbol name, so the compiled
callers can be cached (a ctypes pointer in a closure cannot); the pointers go as machine words,
which the x86-64 and AArch64 C ABIs pass as they pass pointers."""


def _register() -> None:
    address = _entry()
    lib = _library()
    if address and lib is not None:
        llvm.add_symbol(_SYMBOL, address)
        daqp_workspace.register(lib)


_register()


@njit_inline
def quadprog(
    H: FloatArray,
    f: FloatArray,
    A: FloatArray,
    bupper: FloatArray,
    blower: FloatArray,
    sense: NDArray[np.intc],
    n: int,
    settings_address: int,
    x: FloatArray,
    lam: FloatArray,
    problem: NDArray[np.int64],
    result: NDArray[np.int64],
    workspace: NDArray[np.int64],
) -> tuple[int, int]:
    """One `daqp_quadprog` call (requires `available()`), with the inputs as `daqp.solve`
    passes them: H (n, n), A (rows, n) C-contiguous, bupper / blower / sense (intc) of length
    m = n + rows, the first n entries simple bounds; `settings_address` of `settings_struct`;
    `problem` (PROBLEM_WORDS,) and `result` (RESULT_WORDS,) int64 scratch; `workspace`
    (daqp_workspace.WORKSPACE_WORDS,) int64: solved there when it is set up for this problem
    (`daqp_workspace.workspace_setup`, the same results), by `daqp_quadprog` otherwise. Writes
    x (n,) and lam (m,); returns (exit flag, iterations)."""
    m = bupper.shape[0]
    problem[0] = n | (m << 32)
    problem[1] = n
    problem[2] = H.ctypes.data
    problem[3] = f.ctypes.data
    problem[4] = A.ctypes.data if A.shape[0] > 0 else 0
    problem[5] = bupper.ctypes.data
    problem[6] = blower.ctypes.data
    problem[7] = sense.ctypes.data
    problem[8] = 0
    problem[9] = 0
    result[0] = x.ctypes.data
    result[1] = lam.ctypes.data
    for i in range(2, RESULT_WORDS):
        result[i] = 0
    result_address = result.ctypes.data
    if not solve_in_workspace(workspace, n, n, sense, problem.ctypes.data, result_address, result):
        _quadprog_c(result_address, problem.ctypes.data, settings_address)
    word = result[4]
    flag = np.int32(word & 0xFFFFFFFF)
    iters = np.int32((word >> 32) & 0xFFFFFFFF)
    return int(flag), int(iters)
