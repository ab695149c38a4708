"""Headless runs: :func:`simulate` a configuration and get a :class:`~haptic_model.run.Run`.

The pieces live one job per module: :mod:`~haptic_model.loop` (the compiled 1 kHz loop),
:mod:`~haptic_model.engine` (:class:`Engine`, :func:`pack_config`), :mod:`~haptic_model.run`
(the :class:`Run` data object), :mod:`~haptic_model.columns` (the log's columns),
:mod:`~haptic_model.files` (atomic writing) and :mod:`~haptic_model.workspace`
(reachability). This module is the entry point and re-exports their public names.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

from . import jit
from .columns import COLUMNS, LOCAL_COLUMNS, NCOL
from .config import LabConfig
from .engine import Engine, PackedConfig, external_home, initial_state, pack_config
from .files import atomic_write_text
from .loop import (
    DIVERGED,
    ST_Q,
    ST_W,
    desired_on_surface,
    project_on_surface,
    rk4_hold,
    run_loop,
)
from .run import Run, error_norm, run_summary
from .workspace import validate_workspace


def simulate(cfg: LabConfig, duration: float | None = None) -> Run:
    """Run ``cfg`` headless for ``duration`` seconds (default ``cfg.sim.duration``).

    Timed changes (``cfg.changes``, recorded by the live lab) are applied before their control
    step exactly as the lab applied them, so the run reproduces the lab's bit for bit; the
    returned Run's config is ``cfg`` itself (with its changes).
    """
    from .presets import apply_overrides, without_changes

    if duration is not None:
        cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, duration=float(duration)))
    n = int(round(cfg.sim.duration / cfg.sim.dt))
    current = without_changes(cfg)
    eng = Engine(current, capacity=n)
    done = 0
    for ch in cfg.changes:
        if ch.step >= n:
            break
        done += eng.step(ch.step - eng.k)
        if eng.k < ch.step:  # diverged before the change
            break
        if ch.set:
            current = apply_overrides(current, list(ch.set.items()))
            eng.configure(current)
        if ch.rearm:
            eng.rearm()
    if not eng.diverged:
        done += eng.step(n - eng.k)
    run = eng.run(share=True)  # the engine ends here: the Run may keep its log
    run.config = cfg
    if done < n and run.diverged:
        run.meta["stopped_at"] = float(run.t[-1])
    return run


def kernels_warm() -> bool:
    """True when the compiled kernels of these sources are in the cache (nothing to compile:
    :func:`warm_up` will only load them), or when nothing is compiled at all."""
    return jit.is_warm()


def warm_up(say: Callable[[str], None] | None = None) -> float:
    """Load (or compile, the first time) every kernel a run uses; returns the seconds taken.

    The loop is one compiled entry point for every surface kind and for the guided
    configuration (they are run-time branches), so one short run loads it all; after it, runs
    and the live lab start without compiling. When the kernels are not yet compiled for these
    sources, ``say`` (if given) is called once with one line saying so, and how long the last
    compile took, before compiling.
    """
    from .presets import load_preset

    cold = not jit.is_warm()
    if cold and say is not None:
        last = jit.last_compile_seconds()
        took = f"; took {last:.0f} s last time" if last is not None else ""
        say(f"compiling the 1 kHz kernels (first run after an install or an edit{took})\u2026")
    t = time.perf_counter()
    simulate(load_preset("guided"), duration=0.002)
    seconds = time.perf_counter() - t
    if cold and jit.JIT:
        stats = getattr(run_loop, "stats", None)
        compiled = stats is not None and sum(stats.cache_misses.values()) > 0
        jit.record_compiled(seconds if compiled else None)
    return seconds


__all__ = [
    "COLUMNS",
    "DIVERGED",
    "Engine",
    "LOCAL_COLUMNS",
    "NCOL",
    "PackedConfig",
    "Run",
    "ST_Q",
    "ST_W",
    "atomic_write_text",
    "desired_on_surface",
    "error_norm",
    "external_home",
    "initial_state",
    "kernels_warm",
    "pack_config",
    "project_on_surface",
    "rk4_hold",
    "run_loop",
    "run_summary",
    "simulate",
    "validate_workspace",
    "warm_up",
]
