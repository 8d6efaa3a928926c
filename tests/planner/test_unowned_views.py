"""`planner.jit.unowned`: views without a reference, of the same numba type, over the same memory
(the batched open loop hands them to the per-cycle kernels, open_loop_kernel.py)."""

from __future__ import annotations

from collections import namedtuple

import numba
import numpy as np
import pytest
from numba import njit

from planner.jit import unowned

Pair = namedtuple("Pair", "a b")


@njit(cache=False)
def _write_through(t: tuple) -> tuple:  # type: ignore[type-arg]
    arr, pair, k, flag, nothing = unowned(t)
    arr[1, 2] = 7.0  # a write through the view reaches the owner
    pair.a[0] = k
    return arr.shape, arr.strides, pair.b, flag, nothing is None


@njit(cache=False)
def _same_values(a: np.ndarray) -> float:
    v = unowned(a[:, 1:])  # a strided view keeps its strides
    s = 0.0
    for i in range(v.shape[0]):
        for j in range(v.shape[1]):
            s += v[i, j] * (i + 1) - a[i, j + 1] * (i + 1)
    return s + v.shape[1]


def test_views_write_to_the_owner_and_keep_shape_and_strides() -> None:
    arr = np.zeros((3, 4))
    pair = Pair(np.zeros(2, dtype=np.int64), 2.5)
    shape, strides, b, flag, was_none = _write_through((arr, pair, 9, True, None))
    assert arr[1, 2] == 7.0 and pair.a[0] == 9
    assert shape == (3, 4) and strides == arr.strides
    assert (b, flag, was_none) == (2.5, True, True)
    a = np.arange(12.0).reshape(3, 4)
    assert _same_values(a) == 3.0


def test_the_view_has_the_owners_numba_type() -> None:
    """The callees of a block loop compile once for views and owned arrays (typed only: a view
    is never handed back to Python)."""

    @njit(cache=False)
    def view_of(t):  # type: ignore[no-untyped-def]
        return unowned(t)

    t = (np.zeros((2, 2)), Pair(np.zeros(3, dtype=np.int64), 1.0), 3, None)
    view_of.compile((numba.typeof(t),))
    assert view_of.nopython_signatures[0].return_type == numba.typeof(t)


def test_a_value_holding_references_is_refused() -> None:
    @njit(cache=False)
    def with_list(x):  # type: ignore[no-untyped-def]
        return unowned(x)

    with pytest.raises(numba.core.errors.TypingError):
        with_list([np.zeros(1)])
