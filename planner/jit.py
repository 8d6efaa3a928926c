"""The one place the planner compiles its per-cycle inner loops (numba).

Why numba: a control cycle works on arrays of 3–50 numbers, where every numpy call costs about a
microsecond of dispatch whatever its size; the collision rows alone took ~40 numpy calls (≈ 170 µs)
and the joint bounds ~20 (≈ 20 µs). The same arithmetic as compiled scalar loops takes a few
microseconds, and numba ships as wheels (no compiler needed on the user's machine).

`cache=True` keeps the machine code in `__pycache__` (or numba's user cache when the package is
read-only), so only the first run on a machine pays the compile (about a minute on 2 cores,
planner/sim/warmup.py). Setting `NUMBA_DISABLE_JIT=1` runs the same functions as plain Python
(for debugging; slow).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
from numba import njit as _numba_njit

F = TypeVar("F", bound=Callable[..., Any])


def njit(fn: F) -> F:
    """Compile `fn` for the cycle: cached, releases the GIL, numpy error semantics (a 0/0 gives
    NaN, no exception; callers check finiteness), no fast-math (results must match the numpy
    reference implementations in the tests to rounding)."""
    return cast(F, _numba_njit(cache=True, nogil=True, error_model="numpy")(fn))


def njit_inline(fn: F) -> F:
    """`njit`, and inlined into its compiled callers (numba IR inlining): a small helper called
    per pair would otherwise pay a call with a reference-count update per array argument. Also
    for a large function with one compiled caller: a compiled function's machine code is built
    with that of everything it calls (numba links and re-optimises the callees' code into each
    caller), so a function called from one wrapper is otherwise compiled twice. Each call site
    compiles an inlined body once more: not for a large function called from several places."""
    return cast(F, _numba_njit(cache=True, nogil=True, error_model="numpy", inline="always")(fn))


def njit_keeping_gil(fn: F) -> F:
    """`njit`, but the call keeps the interpreter lock: for the outermost call of a cycle that a
    Python thread runs beside (ke-plan's re-plan worker). Releasing it for a few microseconds
    of compiled work hands the interpreter to that thread, and taking it back waits up to the
    switch interval (planner/planners/replan.py); the functions it calls are compiled into it,
    so only the outermost one decides."""
    return cast(F, _numba_njit(cache=True, nogil=False, error_model="numpy")(fn))


_F64 = np.dtype(np.float64)


def _plain_vector(a: object) -> bool:
    """A float64, 1-D, C-contiguous, aligned, writeable ndarray: one numba type whatever its
    length (Array(float64, 1, 'C'))."""
    if type(a) is not np.ndarray or a.dtype != _F64 or a.ndim != 1:
        return False
    f = a.flags
    return bool(f.c_contiguous and f.aligned and f.writeable)


class BoundKernel:
    """A compiled function called every cycle whose arguments other than those at `vectors`
    keep their numba types from call to call (the caller's contract: the same tables and
    namedtuples of arrays, Python bools and ints); those at `vectors` are float64 vectors.

    Why: numba's dispatcher types every argument on every call, and for namedtuples of arrays
    that costs microseconds (the collision kernel: ~5 µs of a ~10 µs call, measured). After one
    call through the dispatcher this calls the overload it chose directly (the entry point the
    dispatcher itself calls) as long as the vectors are plain, and goes back to the dispatcher
    otherwise, so a vector of another layout or dtype is still typed and compiled for."""

    def __init__(self, dispatcher: Any, vectors: tuple[int, ...]) -> None:
        self._dispatcher = dispatcher
        self._vectors = vectors
        self._entry: Callable[..., Any] | None = None

    def __call__(self, *args: Any) -> Any:
        entry = self._entry
        if entry is not None:
            for i in self._vectors:
                if not _plain_vector(args[i]):
                    return self._dispatcher(*args)
            return entry(*args)
        out = self._dispatcher(*args)
        disp = self._dispatcher
        if hasattr(disp, "overloads") and all(_plain_vector(args[i]) for i in self._vectors):
            # (no `overloads` under NUMBA_DISABLE_JIT=1: a plain function, called as it is)
            cres = disp.overloads.get(tuple(disp.typeof_pyval(a) for a in args))
            self._entry = None if cres is None else cres.entry_point
        return out

    def __reduce__(self) -> tuple[Any, ...]:
        # a copy or a pickle (a planner sent to a worker) resolves its own entry point
        return (BoundKernel, (self._dispatcher, self._vectors))


def _holds_no_reference(ty: Any) -> bool:
    """Arrays, numbers, bools, None, and tuples of those: what `unowned` can copy."""
    from numba.core import types

    if isinstance(ty, types.Array):
        return True
    if isinstance(ty, types.BaseTuple):
        return all(_holds_no_reference(t) for t in cast(Any, ty).types)
    return isinstance(ty, (types.Number, types.Boolean, types.NoneType))


def _unowned_value(context: Any, builder: Any, ty: Any, value: Any) -> Any:
    from numba.core import cgutils, types

    if isinstance(ty, types.Array):
        src = context.make_array(ty)(context, builder, value=value)
        dst = context.make_array(ty)(context, builder)
        dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
        dst.parent = cgutils.get_null_value(dst.parent.type)
        for field in ("nitems", "itemsize", "data", "shape", "strides"):
            setattr(dst, field, getattr(src, field))
        return dst._getvalue()
    if isinstance(ty, types.BaseTuple):
        items = [
            _unowned_value(context, builder, t, builder.extract_value(value, i))
            for i, t in enumerate(cast(Any, ty).types)
        ]
        return context.make_tuple(builder, ty, items)
    return value


def _unowned_intrinsic() -> Any:
    from numba.core import config
    from numba.extending import intrinsic

    if getattr(config, "DISABLE_JIT", False):  # plain Python: the value itself
        return lambda value: value

    @intrinsic
    def unowned(typingctx: Any, value: Any) -> Any:
        if not _holds_no_reference(value):
            return None

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            return _unowned_value(context, builder, sig.args[0], args[0])

        return value(value), codegen

    return unowned


unowned = _unowned_intrinsic()
"""In compiled code, `unowned(x)`: the array x (or every array of the tuple x, nested tuples
and namedtuples included) as a view of the same memory that holds no reference to it (no
meminfo, as `numba.carray` makes; the same numba type, so callees compile once for both).

Why: numba counts references with atomic operations, one increment at a compiled call's entry
and one decrement at its exits for every array it is given (a tuple of 30 arrays: 60), and its
pruning pass cannot remove them from a function with early returns and variables that die
midway. On a view without meminfo those updates are a null test. A block loop that calls the
per-cycle kernels thousands of times hands them such views.

Safety: the views must not outlive the arrays' owner. Use it only on a function's own arguments
(its caller holds them until it returns), never on an array made in the same function, and never
return such a view to Python."""
