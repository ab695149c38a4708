"""One switch for the compiled hot loop, and the folder its compiled code is kept in.

The 1 kHz kernels are plain Python on floats (``math``, tuples), compiled by numba when it is
installed and ``HAPTIC_LAB_NO_JIT`` is unset; the same source then runs as ordinary Python, which
is how a reader can step through it in a debugger.

What is compiled
----------------
numba compiles each kernel on its own (type inference, lowering, LLVM) and links the code of
the kernels it calls into it, where LLVM optimises them again. A kernel that only other
kernels call is a :class:`KernelDispatcher`: compiled without numba's Python wrapper (and
without the C callback wrapper, which no kernel needs), so a cold compile does less; called
from Python (a test, a debugger), it runs a twin compiled with the wrapper. The kernels that
Python code calls in a run (the loop, the desired path, the device's kinematics...) are
declared ``njit(from_python=True)``. ``bench/compile.py`` says where a cold compile's time goes.

The cache folder
----------------
Compiled code goes to ``$XDG_CACHE_HOME/haptic-lab/numba/<hash>/`` (``~/.cache`` without
``XDG_CACHE_HOME``), ``<hash>`` a hash of every kernel module's source, so any edit compiles
afresh into a new folder (``NUMBA_CACHE_DIR``, when set, is used as it is instead).

* Stale folders are removed on import (:func:`remove_stale_caches`): only the direct children
  of ``haptic-lab/numba/`` named like a hash (16 hex digits), never the current one, and only
  when nothing in them changed for :data:`STALE_AFTER` seconds. Each import marks its own
  folder as used (the mtime of its ``used`` file), so a folder another process of other
  sources is using right now is never one of them. A process that runs for longer than that
  with old sources keeps its kernels in memory; should it need a new specialisation, numba
  makes the folder again.
* ``last-compile.json`` beside the folders records how long the last compile took (it
  survives the removal of old folders: a new edit's compile takes about as long as the last).
* ``compiled-<checkout>.json`` in the folder says that :func:`haptic_model.simulation.warm_up`
  compiled these sources for that checkout; with numba's rule that a kernel recompiles when
  its source file's mtime or size changes, it stores those too (:func:`is_warm`).
* The hash also covers this module (the options the kernels are compiled with) and
  ``NUMBA_OPT``; a kernel's twin (:class:`KernelDispatcher`) has cache files of its own,
  named ``<kernel>__from_python``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import shutil
import time
import types
from pathlib import Path

_DISABLED = os.environ.get("HAPTIC_LAB_NO_JIT", "") not in ("", "0")
_PACKAGE = Path(__file__).resolve().parent
STALE_AFTER = 3600.0  # [s] a cache folder untouched for this long may be removed
_HASH_NAME = re.compile(r"[0-9a-f]{16}")
LAST_COMPILE = "last-compile.json"


def _kernel_modules() -> list[Path]:
    """The modules that hold compiled kernels (their source keys the cache folder)."""
    here = Path(__file__).resolve()
    return [f for f in sorted(_PACKAGE.glob("*.py")) if f != here and b"@njit" in f.read_bytes()]


def _source_hash() -> str:
    """A hash of every kernel module, of this module (the options :func:`njit` compiles
    with) and of ``NUMBA_OPT`` (LLVM's optimisation level): numba's own cache key has none
    of them, and each changes the compiled code."""
    h = hashlib.sha1()
    for f in [*_kernel_modules(), Path(__file__).resolve()]:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    h.update(f"NUMBA_OPT={os.environ.get('NUMBA_OPT', '')}".encode())
    return h.hexdigest()[:16]


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/haptic-lab/numba`` (or ``~/.cache/haptic-lab/numba``)."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "haptic-lab" / "numba"


def _cache_dir() -> str:
    """Compiled-code cache keyed by the kernels' source.

    numba's own cache only notices edits to the file of the cached function, not to the
    kernels it calls from other modules; keying the folder by a hash of every module here
    makes any edit recompile.
    """
    return str(cache_root() / _source_hash())


def cache_dir() -> Path:
    """The folder numba caches compiled kernels in for this process."""
    return Path(os.environ.get("NUMBA_CACHE_DIR") or _cache_dir())


def _newest_mtime(folder: Path) -> float:
    newest = folder.lstat().st_mtime
    for top, dirs, files in os.walk(folder):
        for name in dirs + files:
            try:
                newest = max(newest, os.lstat(os.path.join(top, name)).st_mtime)
            except OSError:  # removed meanwhile
                pass
    return newest


def remove_stale_caches(
    root: Path | None = None,
    keep: Path | None = None,
    max_age: float = STALE_AFTER,
    now: float | None = None,
) -> list[Path]:
    """Remove the cache folders of other sources that nothing touched for ``max_age`` s.

    Only direct children of ``root`` (default :func:`cache_root`) whose name is a source hash
    (16 hex digits) are candidates, real folders (no symlinks), never ``keep`` (default the
    current folder). Returns the folders removed. Errors (a folder another process removes
    at the same time, permissions) leave that folder alone.
    """
    root = Path(root) if root is not None else cache_root()
    keep = Path(keep) if keep is not None else Path(_cache_dir())
    now = time.time() if now is None else now
    removed: list[Path] = []
    try:
        children = list(root.iterdir())
    except OSError:
        return removed
    for child in children:
        try:
            if (
                not _HASH_NAME.fullmatch(child.name)
                or child.is_symlink()
                or not child.is_dir()
                or child.name == keep.name
                and child.parent == keep.parent
            ):
                continue
            if now - _newest_mtime(child) < max_age:
                continue
            shutil.rmtree(child)
            removed.append(child)
        except OSError:
            continue
    return removed


def _mark_used(folder: Path) -> None:
    """Touch ``folder/used`` so that other processes see the folder is in use."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "used").touch()
    except OSError:
        pass


def _marker() -> Path:
    key = hashlib.sha1(str(_PACKAGE).encode()).hexdigest()[:8]
    return cache_dir() / f"compiled-{key}.json"


def _stamps() -> dict[str, list[float]]:
    return {f.name: [f.stat().st_mtime, f.stat().st_size] for f in _kernel_modules()}


def is_warm() -> bool:
    """True when the kernels of these sources are compiled and cached for this checkout
    (or when nothing is compiled at all: ``HAPTIC_LAB_NO_JIT`` or no numba)."""
    if not JIT:
        return True
    try:
        data = json.loads(_marker().read_text())
    except (OSError, ValueError):
        return False
    return data.get("stamps") == _stamps() and any(cache_dir().rglob("loop.run_loop-*.nbi"))


def last_compile_seconds() -> float | None:
    """How long the last compile of the kernels took [s], None when none is recorded."""
    try:
        value = float(json.loads((cache_root() / LAST_COMPILE).read_text())["seconds"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return value if value > 0 else None


def record_compiled(seconds: float | None) -> None:
    """Mark these sources as compiled for this checkout; ``seconds``, when given, is how long
    the compile took (kept in ``last-compile.json``). Best effort: a read-only cache is fine."""
    info = {
        "seconds": seconds,
        "sources": _source_hash(),
        "package": str(_PACKAGE),
        "at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    try:
        cache_dir().mkdir(parents=True, exist_ok=True)
        _marker().write_text(json.dumps({**info, "stamps": _stamps()}, indent=1) + "\n")
        if seconds is not None:
            cache_root().mkdir(parents=True, exist_ok=True)
            tmp = cache_root() / f".{LAST_COMPILE}.{os.getpid()}"
            tmp.write_text(json.dumps(info, indent=1) + "\n")
            os.replace(tmp, cache_root() / LAST_COMPILE)
    except OSError:
        pass


try:  # pragma: no cover - exercised by whichever branch the machine takes
    if _DISABLED:
        raise ImportError
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = _cache_dir()
        _mark_used(Path(os.environ["NUMBA_CACHE_DIR"]))
        remove_stale_caches()
    import numba as _numba

    _numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]  # type: ignore[attr-defined]

    from numba.core.caching import NullCache as _NullCache
    from numba.core.registry import CPUDispatcher as _CPUDispatcher

    class KernelDispatcher(_CPUDispatcher):
        """A kernel that other kernels call: compiled without numba's Python wrapper.

        numba compiles, with every kernel, a wrapper that unboxes its arguments from Python
        objects and boxes its result (for the kernels returning a station's geometry, a
        tuple of some 40 floats): lowered, optimised by LLVM and made machine code, although
        a kernel that only other kernels call never runs it (they call the kernel itself).
        Without it (``no_cpython_wrapper``) a cold compile takes about a tenth less CPU
        (``bench/compile.py``), and the loop's machine code is the same instruction for
        instruction. Such a kernel cannot be called from Python (numba would jump to a
        wrapper that is not there), so a call from Python goes to :attr:`from_python`: the
        same function compiled with its wrapper, cached under its own name, compiled on the
        first such call (tests, a debugger). The kernels Python calls in a run are declared
        ``njit(from_python=True)`` and are plain numba kernels, which
        :func:`haptic_model.simulation.warm_up` compiles.
        """

        _twin = None

        @property
        def from_python(self):
            """This kernel's twin with a Python wrapper: its function under the name
            ``<name>__from_python`` (its own cache files), compiled on its first call."""
            if self._twin is None:
                fn = self.py_func
                twin = types.FunctionType(
                    fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__
                )
                twin.__qualname__ = fn.__qualname__ + "__from_python"
                twin.__module__, twin.__doc__ = fn.__module__, fn.__doc__
                twin.__kwdefaults__ = fn.__kwdefaults__
                opts = {k: v for k, v in self.targetoptions.items() if k != "nopython"}
                opts["no_cpython_wrapper"] = False
                self._twin = _numba.njit(cache=self._cached, **opts)(twin)
            return self._twin

        @property
        def _cached(self) -> bool:
            # numba's Dispatcher sets _cache in __init__ (a NullCache until enable_caching)
            return not isinstance(getattr(self, "_cache", None), (_NullCache, type(None)))

        def __call__(self, *args, **kwargs):
            return self.from_python(*args, **kwargs)

    def _compile(fn, from_python: bool, opts: dict):
        if from_python:
            return _numba.njit(**opts)(fn)
        target = {k: v for k, v in opts.items() if k != "cache"}
        kernel = KernelDispatcher(
            py_func=fn, targetoptions={**target, "nopython": True, "no_cpython_wrapper": True}
        )
        if opts.get("cache"):
            kernel.enable_caching()
        functools.update_wrapper(kernel, fn)
        return kernel

    def njit(fn=None, *, from_python: bool = False, **kw):
        """``numba.njit`` with the project's defaults (cached, fastmath off, no GIL, no NRT,
        no C callback wrapper; no Python wrapper unless ``from_python``).

        ``_nrt=False``: the kernels allocate nothing, so they need no reference counting of
        the arrays they are passed; with it numba increfs and decrefs every array argument
        on entry to and exit from each kernel that is not inlined (atomic operations:
        ``surface_eval`` took 65 ns a call for a plane instead of 3 ns, and the loop 1.5x
        its time). A kernel that does allocate (``trajectories.sample_path``) asks for
        ``_nrt=True``; one that forgets fails to compile, it cannot go wrong silently.

        ``no_cfunc_wrapper=True``: numba otherwise compiles, for every kernel, a second entry
        point with a C calling convention, used only when a kernel is passed as a
        first-class function value (none is); kernels call each other directly. Without it
        a cold compile takes about 5 % less CPU (``bench/compile.py``).

        ``from_python=True`` for a kernel that Python code calls in a run (the loop, the
        device's kinematics, the desired path...): it keeps numba's Python wrapper. Any
        other kernel is a :class:`KernelDispatcher`, compiled for other kernels only; it can
        still be called from Python (through a second compile of it, with the wrapper).
        """
        opts = {
            "cache": True,
            "nogil": True,
            "fastmath": False,
            "error_model": "numpy",
            "_nrt": False,
            "no_cfunc_wrapper": True,
        }
        opts.update(kw)
        if fn is None:
            return lambda f: _compile(f, from_python, opts)
        return _compile(fn, from_python, opts)

    JIT = True
except ImportError:  # pragma: no cover

    def njit(fn=None, *, from_python: bool = False, **kw):
        if fn is None:
            return lambda f: f
        return fn

    JIT = False
