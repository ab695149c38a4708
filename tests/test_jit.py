"""The compiled kernels: those only other kernels call have no Python wrapper, yet stay callable.

A kernel that Python never calls in a run is compiled without numba's Python wrapper (a cold
compile takes less time: ``bench/compile.py``); a call from Python (a test, a debugger) goes
to a twin of it compiled with the wrapper. The kernels a run does call from Python are
declared ``njit(from_python=True)``: a run must never reach the twin (it would compile while
the lab is running).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from haptic_model import jit, load_preset, loop, simulate
from haptic_model.engine import Engine

pytestmark = pytest.mark.skipif(not jit.JIT, reason="nothing is compiled without numba")


def test_a_kernel_only_kernels_call_gives_its_python_result_when_called_from_python():
    assert isinstance(loop.slowest_point, jit.KernelDispatcher)
    for a, b in [
        ((0.3, -0.2, 0.1), (-0.1, 0.4, 0.0)),
        ((1.0, 0.0, 0.0), (1.0, 0.0, 0.0)),  # a point: no segment
        ((2.0, 1.0, -1.0), (3.0, 1.5, -2.0)),  # the nearest point is an end
    ]:
        got = loop.slowest_point(*a, *b)
        assert got == loop.slowest_point.py_func(*a, *b)
    # a tuple argument and a tuple result (unboxed and boxed by the twin's wrapper)
    T = tuple(v for q in (0.3, -0.7, 1.1) for v in (math.cos(q), math.sin(q)))
    got = loop.trig_shift(T, 1e-3, -0.2, 0.05)
    want = loop.trig_shift.py_func(T, 1e-3, -0.2, 0.05)
    assert isinstance(got, tuple) and np.array_equal(got, want)


def test_the_python_twin_of_a_kernel_is_cached_apart_from_the_kernel():
    """Sharing numba's cache files would let a later process load the wrapperless code for a
    call from Python (a crash): the twin has its own name and its own index file."""
    kernel = loop.slowest_point
    twin = kernel.from_python
    assert twin.py_func.__qualname__ == "slowest_point__from_python"
    assert twin.py_func.__code__ is kernel.py_func.__code__  # the same source
    kernel.from_python(0.0, 0.0, 0.0, 1.0, 1.0, 1.0)
    index = twin._cache._cache_file._index_path
    assert index != kernel._cache._cache_file._index_path
    assert "slowest_point__from_python" in index
    assert twin.signatures  # the Python call ran (and compiled) the twin


def test_a_run_calls_from_python_only_kernels_declared_from_python(monkeypatch):
    """Every preset's run, headless and through the engine the lab steps, and the device's
    kinematics: no call from Python reaches a kernel compiled for kernels only."""
    called: list[str] = []
    inner = jit.KernelDispatcher.__call__

    def record(self, *args, **kwargs):
        called.append(self.py_func.__qualname__)
        return inner(self, *args, **kwargs)

    monkeypatch.setattr(jit.KernelDispatcher, "__call__", record)
    from haptic_model.presets import preset_names

    for name in preset_names():
        cfg = load_preset(name)
        run = simulate(cfg, duration=0.02)
        assert len(run.t) == 20
        eng = Engine(cfg, capacity=8)
        eng.step(3)
        q, qd = eng.st[loop.ST_Q : loop.ST_Q + 3], eng.st[loop.ST_W : loop.ST_W + 3]
        dev = eng.device
        dev.forward_kinematics(q)
        dev.jacobian(q)
        dev.jacobian_dot_qdot(q, qd)
        dev.mass_matrix(q)
        dev.coriolis(q, qd)
        dev.gravity(q)
        dev.potential_energy(q)
        dev.friction(q, qd)
    assert called == []
