"""lz4 frames decompressed into a buffer the caller reuses.

Why: ``lz4.frame.decompress`` returns a new bytes object per chunk, and its pages fault on first
touch (every page, every chunk, on this machine): ~0.7 GB/s against ~6 GB/s for the same frames
decompressed into a reused buffer, so the faults, not lz4, would be most of a read's floor. The
lz4 package has no "into" call, but its extension carries liblz4 and exports liblz4's frame API
(``LZ4F_*``); this calls that API through ctypes. Where the symbols are missing (another build of
the package), `decompress_into` answers None and the caller decompresses the usual way.
"""

from __future__ import annotations

import ctypes
import threading
from typing import Any

import lz4.frame  # type: ignore[import-not-found]
import numpy as np

_LZ4F_VERSION = 100
"""LZ4F_VERSION of lz4frame.h: the context's API version."""

_size_p = ctypes.POINTER(ctypes.c_size_t)
_local = threading.local()


def _library() -> Any:
    """liblz4's frame API as the lz4 package's extension exports it, or None."""
    try:
        lib = ctypes.CDLL(lz4.frame._frame.__file__)
        create = lib.LZ4F_createDecompressionContext
        step = lib.LZ4F_decompress
        is_error = lib.LZ4F_isError
        reset = lib.LZ4F_resetDecompressionContext
    except (OSError, AttributeError):
        return None
    create.argtypes = [ctypes.POINTER(ctypes.c_void_p), ctypes.c_uint]
    create.restype = ctypes.c_size_t
    step.argtypes = [
        ctypes.c_void_p,
        ctypes.c_void_p,
        _size_p,
        ctypes.c_void_p,
        _size_p,
        ctypes.c_void_p,
    ]
    step.restype = ctypes.c_size_t
    is_error.argtypes = [ctypes.c_size_t]
    is_error.restype = ctypes.c_uint
    reset.argtypes = [ctypes.c_void_p]
    reset.restype = None
    return lib


_LIB = _library()


def _context() -> ctypes.c_void_p | None:
    """This thread's decompression context, made once (a context is for one thread at a time;
    it lives as long as the thread: a few hundred bytes)."""
    ctx: ctypes.c_void_p | None = getattr(_local, "lz4", None)
    if ctx is None:
        ctx = ctypes.c_void_p()
        if _LIB.LZ4F_isError(
            _LIB.LZ4F_createDecompressionContext(ctypes.byref(ctx), _LZ4F_VERSION)
        ):
            return None
        _local.lz4 = ctx
    return ctx


def decompress_into(comp: memoryview, out: memoryview) -> bool:
    """Whether the lz4 frame ``comp`` (all of it, nothing after it) decompressed to exactly
    ``len(out)`` bytes into ``out``. False for anything else (a damaged or longer frame, bytes
    after it, no liblz4 symbols): the caller then decides with ``lz4.frame.decompress``, so a
    damaged chunk gets the answer it gets without a buffer."""
    ctx = None if _LIB is None else _context()
    if ctx is None:
        return False
    src = np.frombuffer(comp, np.uint8)
    dst = np.frombuffer(out, np.uint8)
    dst_size = ctypes.c_size_t(len(dst))
    src_size = ctypes.c_size_t(len(src))
    hint = _LIB.LZ4F_decompress(
        ctx, dst.ctypes.data, ctypes.byref(dst_size), src.ctypes.data, ctypes.byref(src_size), None
    )
    if _LIB.LZ4F_isError(hint) or hint != 0:  # an error, or the frame is not done: start afresh
        _LIB.LZ4F_resetDecompressionContext(ctx)
        return False
    return dst_size.value == len(dst) and src_size.value == len(src)
