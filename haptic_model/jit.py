"""One switch for the compiled hot loop.

The 1 kHz kernels are plain Python on floats (``math``, tuples), compiled by numba when it is
installed and ``HAPTIC_LAB_NO_JIT`` is unset; the same source then runs as ordinary Python, which
is how a reader can step through it in a debugger.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_DISABLED = os.environ.get("HAPTIC_LAB_NO_JIT", "") not in ("", "0")


def _cache_dir() -> str:
    """Compiled-code cache keyed by the kernels' source.

    numba's own cache only notices edits to the file of the cached function, not to the
    kernels it calls from other modules; keying the folder by a hash of every module here
    makes any edit recompile.
    """
    h = hashlib.sha1()
    for f in sorted(Path(__file__).resolve().parent.glob("*.py")):
        src = f.read_bytes()
        if b"@njit" in src:  # only the modules that hold compiled kernels
            h.update(f.name.encode())
            h.update(src)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return str(base / "haptic-lab" / "numba" / h.hexdigest()[:16])

try:  # pragma: no cover - exercised by whichever branch the machine takes
    if _DISABLED:
        raise ImportError
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = _cache_dir()
    import numba as _numba

    _numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]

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
