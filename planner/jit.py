"""The one place the planner compiles its per-cycle inner loops (numba).

Why numba: a control cycle works on arrays of 3–50 numbers, where every numpy call costs about a
microsecond of dispatch whatever its size; the collision rows alone took ~40 numpy calls (≈ 170 µs)
and the joint bounds ~20 (≈ 20 µs). The same arithmetic as compiled scalar loops takes a few
microseconds, and numba ships as wheels (no compiler needed on the user's machine).

`cache=True` keeps the machine code in `__pycache__` (or numba's user cache when the package is
read-only), so only the first run on a machine pays the compile (a few seconds). Setting
`NUMBA_DISABLE_JIT=1` runs the same functions as plain Python (for debugging; slow).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

from numba import njit as _numba_njit

F = TypeVar("F", bound=Callable[..., Any])


def njit(fn: F) -> F:
    """Compile `fn` for the cycle: cached, releases the GIL, numpy error semantics (a 0/0 gives
    NaN, no exception; callers check finiteness), no fast-math (results must match the numpy
    reference implementations in the tests to rounding)."""
    return cast(F, _numba_njit(cache=True, nogil=True, error_model="numpy")(fn))


def njit_inline(fn: F) -> F:
    """`njit`, and inlined into its compiled callers (numba IR inlining): a small helper called
    per pair would otherwise pay a call with a reference-count update per array argument."""
    return cast(F, _numba_njit(cache=True, nogil=True, error_model="numpy", inline="always")(fn))
