"""One switch for the compiled hot loop.

The 1 kHz kernels are plain Python on floats (``math``, tuples), compiled by numba when it is
installed and ``HAPTIC_LAB_NO_JIT`` is unset; the same source then runs as ordinary Python, which
is how a reader can step through it in a debugger.
"""

from __future__ import annotations

import os

_DISABLED = os.environ.get("HAPTIC_LAB_NO_JIT", "") not in ("", "0")

try:  # pragma: no cover - exercised by whichever branch the machine takes
    if _DISABLED:
        raise ImportError
    import numba as _numba

    def njit(fn=None, **kw):
        """``numba.njit`` with the project's defaults (cached, fastmath off, no GIL)."""
        opts = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
        opts.update(kw)
        if fn is None:
            return lambda f: _numba.njit(**opts)(f)
        return _numba.njit(**opts)(fn)

    JIT = True
except ImportError:  # pragma: no cover

    def njit(fn=None, **kw):
        if fn is None:
            return lambda f: f
        return fn

    JIT = False
