"""The engine: packed parameters, state and log of one lab; it steps the compiled loop.

:func:`pack_config` validates a :class:`~haptic_model.config.LabConfig` and packs it into the
argument groups of :func:`haptic_model.loop.run_loop`; :class:`Engine` owns one packed
configuration, the plant and controller state and the log (a ring buffer), and is driven both
by :func:`haptic_model.simulation.simulate` (headless) and by the live lab's simulation thread.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from .columns import COLUMNS, NCOL
from .config import LabConfig
from .controllers import CS_PHASE, CS_REARM, PHASE_NAMES
from .device import DP_L1, DP_L2, Phantom
from .loop import (
    DIVERGED,
    HP_BH,
    HP_DELAY,
    HP_KH,
    HP_MAXW,
    HP_ON,
    HP_SIZE,
    ST_DIV,
    ST_K,
    ST_NSUB,
    ST_Q,
    ST_QL,
    ST_SIZE,
    ST_WL,
    project_on_surface,
    run_loop,
)
from .run import Run
from .sensors import CS_TOTAL
from .trajectories import desired
from .workspace import validate_workspace


def jacobian_estimate(dp: np.ndarray, err: float) -> np.ndarray:
    """Packed device of the controller's Jacobian ESTIMATE: link lengths off by ``err``."""
    dph = dp.copy()
    dph[DP_L1] *= 1.0 + err
    dph[DP_L2] *= 1.0 + err
    return dph


def external_home(cfg: LabConfig) -> np.ndarray:
    """Initial reference of kind "external" (before anyone writes it): at rest at (h, k, z1)."""
    return cfg.trajectory.external_home()


def initial_state(cfg: LabConfig, surface, device: Phantom) -> np.ndarray:
    """q(0): the tip at X_d(0) + initial_offset (on the surface when starting in contact)."""
    tr = cfg.trajectory
    tp, table = tr.pack(cfg.resolved_base())
    kind, sp, grid = surface.pack()
    ext = external_home(cfg)
    xd = np.array(desired(tp, table, ext, 0.0)[:3])
    if tr.on_surface:
        xd = np.array(project_on_surface(kind, sp, grid, *xd, 0.0, 0.0, 0.0)[:3])
    x0 = xd + np.asarray(tr.initial_offset)
    if tr.start_in_contact:
        g = surface.gradient(x0)
        off = np.asarray(tr.initial_offset)
        off_t = off - (off @ g) / (g @ g) * g  # offset in the tangent plane
        x0 = np.array(project_on_surface(kind, sp, grid, *(xd + off_t), 0.0, 0.0, 0.0)[:3])
    try:
        return device.inverse_kinematics(x0)
    except ValueError as exc:
        raise ValueError(f"initial tip position {np.round(x0, 4).tolist()} m: {exc}") from None


@dataclass
class PackedConfig:
    """A checked configuration and its packed kernel arrays (``arrays`` by name; ``remote``,
    ``local`` the argument groups of :func:`~haptic_model.loop.run_loop`)."""

    cfg: LabConfig
    device: Phantom
    surface: object
    arrays: dict

    @property
    def remote(self) -> tuple:
        a = self.arrays
        return (a["dp"], a["dph"], a["kind"], a["sp"], a["grid"], a["op"], a["cp"])

    @property
    def local(self) -> tuple:
        a = self.arrays
        return (a["dpl"], a["kindl"], a["spl"], a["gridl"], a["opl"], a["hp"])


def pack_config(cfg: LabConfig) -> PackedConfig:
    """Validate ``cfg`` and pack it for :func:`~haptic_model.loop.run_loop`; raises ValueError
    on bad input (the live lab's path: the same checks as loading a preset)."""
    validate_workspace(cfg)
    device = Phantom(cfg.device)
    surface = cfg.surface.build(cfg.resolved_base())
    kind, sp, grid = surface.pack()
    tp, table = cfg.trajectory.pack(cfg.resolved_base())
    g = cfg.guided
    hp = np.zeros(HP_SIZE)
    hp[HP_KH], hp[HP_BH] = g.hand_stiffness, g.hand_damping
    hp[HP_DELAY] = round(g.delay / cfg.sim.dt)
    hp[HP_ON] = float(g.enabled)
    hp[HP_MAXW] = cfg.sim.max_joint_speed
    arrays = dict(
        dp=device.dp,
        dph=jacobian_estimate(device.dp, cfg.controller.jacobian_error),
        kind=kind,
        sp=sp,
        grid=grid,
        op=cfg.object.pack(),
        cp=np.concatenate(
            [cfg.controller.pack(cfg.tbg), cfg.sensors.pack(cfg.sim.dt, cfg.device.tau_max)]
        ),
        tp=tp,
        table=table,
        dpl=device.dp,
        kindl=kind,
        spl=sp,
        gridl=grid,
        opl=g.local_object.pack(),
        hp=hp,
    )
    return PackedConfig(copy.deepcopy(cfg), device, surface, arrays)


class Engine:
    """Packed parameters, state and log of one lab; steps the compiled loop.

    The live lab's simulation thread and :func:`~haptic_model.simulation.simulate` both drive
    it. ``capacity`` is the number of rows the log keeps (a ring buffer).
    """

    cfg: LabConfig  # the configuration in force (replaced whole, never mutated)
    st: np.ndarray  # plant state (layout ST_* of haptic_model.loop)
    cs: np.ndarray  # controller state (layout CS_* of haptic_model.controllers)

    def __init__(self, cfg: LabConfig, capacity: int | None = None):
        self.capacity = int(capacity or round(cfg.sim.duration / cfg.sim.dt) + 1)
        self.log = np.empty((self.capacity, NCOL))  # reset() fills it with NaN
        self.interrupt = np.zeros(1, np.int64)
        self.ext = external_home(cfg)
        self.configure(cfg)
        self.reset()

    # parameters -------------------------------------------------------------------------
    def configure(self, cfg: LabConfig) -> None:
        """Apply a new configuration from the next control step on (state is kept).

        Everything is validated and packed first; on error nothing changes.
        """
        self.apply_packed(pack_config(cfg))

    def apply_packed(self, packed: PackedConfig) -> None:
        """Install a configuration already checked by :func:`pack_config` (cheap)."""
        was_guided = hasattr(self, "cfg") and self.cfg.guided.enabled
        self.cfg, self.device, self.surface, self.p = (
            packed.cfg,
            packed.device,
            packed.surface,
            packed.arrays,
        )
        self._remote, self._local = packed.remote, packed.local
        self._ref = (self.p["tp"], self.p["table"], self.ext)
        if hasattr(self, "st") and self.cfg.guided.enabled and not was_guided:
            # the local station appears where the remote is
            self.st[ST_QL : ST_QL + 3] = self.st[ST_Q : ST_Q + 3]
            self.st[ST_WL : ST_WL + 3] = 0.0

    def rearm(self) -> None:
        """Restart the TBG from the current instant at the next control step."""
        self.cs[CS_REARM] = 1.0

    # state ------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to t = 0 with the current configuration; the log is cleared."""
        q0 = initial_state(self.cfg, self.surface, self.device)
        st = np.zeros(ST_SIZE)
        st[ST_Q : ST_Q + 3] = q0
        if self.cfg.guided.enabled:
            st[ST_QL : ST_QL + 3] = q0
        self.st = st
        self.cs = np.zeros(CS_TOTAL)
        self.cs[CS_REARM] = 1.0
        self.log[:] = np.nan
        self.held_from = 0  # step of the oldest row the log may hold (see drop_after)
        self._state = (self.st, self.cs, self.log, self.interrupt)

    def first_held(self) -> int:
        """Step index of the oldest row the log holds (rows first_held() .. k - 1)."""
        return max(self.held_from, self.k - self.capacity, 0)

    def drop_after(self, k_old: int) -> None:
        """After the state was set back from step ``k_old`` to the current k: the rows of
        steps k .. k_old - 1 are dropped (NaN), and rows the ring had already overwritten with
        them are no longer reported (the held span starts at ``k_old - capacity``)."""
        first = max(self.first_held(), k_old - self.capacity)
        for j in range(self.k, k_old):
            self.log[j % self.capacity] = np.nan
        self.held_from = first

    @property
    def k(self) -> int:
        return int(self.st[ST_K])

    @property
    def t(self) -> float:
        return self.k * self.cfg.sim.dt

    @property
    def substeps_done(self) -> int:
        """RK4 sub-steps done since the last reset, both stations (what the run cost)."""
        return int(self.st[ST_NSUB])

    @property
    def diverged(self) -> str:
        return DIVERGED[int(self.st[ST_DIV])]

    @property
    def phase(self) -> str:
        return PHASE_NAMES[int(self.cs[CS_PHASE])]

    def step(self, n: int = 1) -> int:
        """Run up to n control steps; returns how many ran (fewer on divergence/interrupt)."""
        if self.diverged or n <= 0:
            return 0
        s = self.cfg.sim
        return run_loop(int(n), s.dt, s.substeps, self._remote, self._ref, self._local, self._state)

    def rows(self, last: int | None = None) -> np.ndarray:
        """Logged rows in time order (the whole ring, or the ``last`` n), as a copy."""
        return self._rows(last, copy=True)

    def _rows(self, last: int | None, copy: bool) -> np.ndarray:
        k, cap = self.k, self.capacity
        held = k - self.first_held()
        n = held if last is None else min(held, last)
        lo, hi = (k - n) % cap, k % cap
        if lo < hi or n == 0 or hi == 0:  # one contiguous span (hi == 0: it ends the ring)
            view = self.log[lo : lo + n]
            return view.copy() if copy else view
        return np.concatenate([self.log[lo:], self.log[:hi]])

    def run(self, last: int | None = None, share: bool = False) -> Run:
        """The logged span as a :class:`~haptic_model.run.Run` (what Download CSV exports).

        The Run's columns are a copy of the log (one copy, column-major), unless ``share``:
        then, where the span is one piece of the ring, they are views of the log itself
        (strided), which saves a second log's memory and its page faults (a 10 s run's log is
        4 MB, ~1000 pages that each cost the operating system a few microseconds the first
        time they are written). ``share`` is for a caller that steps the engine no more, as
        :func:`~haptic_model.simulation.simulate` does at its end: the next step or reset
        would write into the Run."""
        data = self._rows(last, copy=False)
        if share and np.may_share_memory(data, self.log):  # a view (one piece of the ring)
            by_col = data.T  # views of the log's columns
        else:
            by_col = np.ascontiguousarray(data.T)  # one copy, column-major: the Run's own
        cols = {name: by_col[i] for i, name in enumerate(COLUMNS)}
        meta = {
            "span": (float(data[0, 0]), float(data[-1, 0])) if len(data) else (0.0, 0.0),
            "rows_dropped": self.first_held(),
        }
        # the engine never mutates its cfg (configure replaces it), so the Run may share it
        return Run(cols, self.cfg, self.diverged, meta)


__all__ = [
    "Engine",
    "PackedConfig",
    "external_home",
    "initial_state",
    "jacobian_estimate",
    "pack_config",
]
