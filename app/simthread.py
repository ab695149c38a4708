"""The lab's background simulation thread: it owns stepping and pacing.

The GUI never touches the engine directly: its callbacks validate a new configuration (so a bad
value is refused at once with a message, and the running lab is untouched) and hand it over;
the thread applies it before its next control step (the running compiled loop is interrupted
at a step boundary). Drawing reads copies taken under the same lock the thread steps under, so
it never sees a half-written row.

Pacing: the thread keeps simulated time on the wall clock times ``speed`` (1 kHz control
steps run in bursts of :data:`BURST` of wall time, 20 ms: the thread wakes 50 times a second,
and the simulated instant lags the wall clock by at most one burst, under the 50 ms of a drawn
frame; :data:`BURST_EXTERNAL`, 4 ms, while the guide's 200 Hz worker writes an external
reference), or runs flat out with ``speed = inf``. A command (a new configuration, a re-arm, play,
a speed) wakes the sleeping thread at once: it is applied and the steps due are stepped with
it right away, without waiting for the rest of the burst. While paused the thread sleeps until
a command comes. When it cannot keep up it says so (``lagging``) and re-anchors instead of
piling up debt. A diverging state pauses the run with the reason; an unexpected exception is
caught, reported in ``status()['error']`` and pauses the run: the thread and the server live on.
The engine's log is a ring buffer, so memory stays flat however long the lab runs.

History: beside the log the thread keeps a bounded ring of :class:`Snapshot` s of the full
state (every ``SNAPSHOT_EVERY`` steps and at every command that changes the state or the
configuration) and the external reference's writes, so :meth:`SimThread.restore` can rebuild
any held step bit for bit by re-stepping the deterministic loop from the last snapshot before
it (``bench/history_memory.py`` prints what it costs).

This module does not import viser: the headless tests drive it directly.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
import traceback
from collections import deque

import numpy as np

from haptic_model.config import LabConfig, TimedChange
from haptic_model.controllers import CS_T0
from haptic_model.simulation import COLUMNS, Engine, PackedConfig, Run, pack_config, simulate

BURST = 0.02  # wall seconds of simulated steps per burst at finite speed (50 wake-ups/s)
BURST_EXTERNAL = 0.004  # the same while an external reference drives the run (the guide
# worker writes it at 200 Hz): bursts shorter than its period, so each write reaches the steps
# after it instead of one write in four
PAUSED_WAIT = 1.0  # [s] longest sleep while paused (a command wakes the thread at once)
MAX_LAG = 0.25  # wall seconds behind before re-anchoring (and flagging lagging)
FAST_CHUNK = 250  # steps per burst with speed = inf
SNAPSHOT_EVERY = 100  # control steps between periodic snapshots of the full state (100 ms)
EXT_EVENTS_PER_S = 250  # external-reference writes kept per second of window (guide: 200 Hz)


class Snapshot:
    """The full engine state at the start of step ``k``: plant ``st``, controller ``cs``, the
    external reference ``ext`` and the configuration in force (shared, never mutated).
    ``seq`` orders snapshots and external-reference writes taken at the same step."""

    __slots__ = ("seq", "k", "st", "cs", "ext", "packed")

    def __init__(self, seq: int, k: int, st, cs, ext, packed: PackedConfig):
        self.seq, self.k, self.packed = seq, k, packed
        self.st, self.cs, self.ext = st.copy(), cs.copy(), ext.copy()

    @property
    def nbytes(self) -> int:
        """Bytes of state this snapshot holds (the configuration is shared, not counted)."""
        return self.st.nbytes + self.cs.nbytes + self.ext.nbytes


class SimThread:
    """Run an :class:`~haptic_model.simulation.Engine` in the background, paced to the clock.

    Args:
        cfg: the configuration to start with (validated here: ValueError on bad input).
        window: seconds of log kept (ring buffer) [s].
        speed: simulated seconds per wall second (``math.inf`` = as fast as possible).
        playing: start running (else paused).
    """

    def __init__(
        self, cfg: LabConfig, window: float = 120.0, speed: float = 1.0, playing: bool = True
    ):
        packed = pack_config(cfg)
        simulate(packed.cfg, duration=2 * cfg.sim.dt)  # load the compiled loop before pacing
        self.engine = Engine(packed.cfg, capacity=int(round(window / cfg.sim.dt)))
        # _lock guards the engine (state, log, ext): the thread steps under it, readers copy
        # under it. _pending: appended by any thread, popped and applied under _lock. The
        # fields below it are written by the simulation thread only (status() reads them
        # under _lock).
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._pending: deque = deque()
        self._stop = False
        self._playing = playing
        self._speed = self._check_speed(speed)
        self._lagging = False
        self._error = ""
        self._rtf = 0.0
        self._applied_at: list[int] = []
        # the record of the current run (simulation thread writes, readers copy under _lock):
        # the configuration at its start (the reset) and every change since, with its step
        self._record_base: LabConfig = packed.cfg
        self._record: list[TimedChange] = []
        self._record_external = packed.cfg.trajectory.kind == "external"
        self._busy_time = 0.0
        # history (simulation thread only, under _lock): periodic and on-change snapshots of
        # the full state, and the external reference's writes, so any held step can be
        # restored bit for bit by re-stepping from the last snapshot before it
        n_snap = int(window / cfg.sim.dt) // SNAPSHOT_EVERY + 1
        self._snaps: deque[Snapshot] = deque(maxlen=2 * n_snap + 16)
        self._ext_events: deque = deque(maxlen=int(EXT_EVENTS_PER_S * window) + 16)
        self._seq = 0
        self._snapshot()
        self._thread = threading.Thread(target=self._run, name="haptic-lab-sim", daemon=True)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> SimThread:
        self._thread.start()
        return self

    def stop(self, timeout: float = 1.0) -> bool:
        """Stop the thread; True when it joined within ``timeout`` seconds."""
        self._stop = True
        self.engine.interrupt[0] = 1
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    # ------------------------------------------------------------------ commands
    @staticmethod
    def _check_speed(speed: float) -> float:
        speed = float(speed)
        if not (speed == math.inf or (math.isfinite(speed) and 0.01 <= speed <= 100.0)):
            raise ValueError(
                f"speed = {speed!r} is not allowed: it must lie in [0.01, 100] or be inf "
                "(as fast as possible)"
            )
        return speed

    def _post(self, *cmd) -> None:
        self._pending.append(cmd)
        self.engine.interrupt[0] = 1
        self._wake.set()

    def set_config(self, cfg: LabConfig, rearm: bool = False, reset: bool = False) -> None:
        """Validate ``cfg`` now (ValueError, nothing changes) and apply it at the next step.

        ``rearm`` restarts the TBG from that instant; ``reset`` starts the run again.
        """
        packed = pack_config(cfg)
        self._post("config", packed, rearm, reset)

    def rearm(self) -> None:
        """Restart the TBG (t0 = now) at the next control step."""
        self._post("rearm")

    def reset(self) -> None:
        """Back to t = 0 (log cleared), keeping the configuration and play state."""
        self._post("reset")

    def play(self) -> None:
        self._post("play", True)

    def pause(self) -> None:
        self._post("play", False)

    def step_once(self, n: int = 1) -> None:
        """Pause and advance exactly n control steps."""
        if not (isinstance(n, int) and 1 <= n <= 100000):
            raise ValueError(f"n = {n!r} is not allowed: an integer in [1, 100000]")
        self._post("step", n)

    def set_speed(self, speed: float) -> None:
        self._post("speed", self._check_speed(speed))

    def set_external(self, xd, vd, fd: float) -> None:
        """Reference for trajectory kind "external" (the guide handle): X_d, Xdot_d, f_d."""
        vals = np.concatenate([np.asarray(xd, float), np.asarray(vd, float), [float(fd)]])
        if vals.shape != (7,) or not np.all(np.isfinite(vals)):
            raise ValueError(f"external reference {vals.tolist()} must be 7 finite numbers")
        with self._lock:
            self.engine.ext[:] = vals
            self._seq += 1
            self._ext_events.append((self._seq, self.engine.k, vals))

    def restore(self, k: int, play: bool = False) -> None:
        """Set the run back to the start of step ``k`` (a held row): the full state (q, qd,
        force sensor, controller state, external reference and the configuration in force
        then) is rebuilt from the last snapshot at or before k by re-stepping the
        deterministic loop, and the log after k is dropped. Pauses, unless ``play``.

        ValueError when k is not a restorable step (:meth:`held`).
        """
        lo, hi = self.held(restorable=True)
        if not (isinstance(k, (int, np.integer)) and lo <= k <= hi):
            raise ValueError(
                f"k = {k!r} is not allowed: a step in [{lo}, {hi}] (the held "
                "history that can be restored)"
            )
        self._post("restore", int(k), bool(play))

    def wait_idle(self, timeout: float = 2.0) -> bool:
        """Block until every posted command has been applied (for tests and scripts)."""
        end = time.perf_counter() + timeout
        while self._pending and time.perf_counter() < end:
            time.sleep(0.001)
        with self._lock:  # a command is popped before it is applied, both under the lock
            return not self._pending

    # ------------------------------------------------------------------ reading
    def status(self) -> dict:
        eng = self.engine
        with self._lock:
            return {
                "t": eng.t,
                "k": eng.k,
                "phase": eng.phase,
                "playing": self._playing,
                "speed": self._speed,
                "rtf": self._rtf,
                "lagging": self._lagging,
                "diverged": eng.diverged,
                "error": self._error,
                "alive": self.alive,
                "span": (eng.first_held() * eng.cfg.sim.dt, eng.t),
                "window": eng.capacity * eng.cfg.sim.dt,
                "t0": float(eng.cs[CS_T0]),
                "busy": self._busy_time,
            }

    @property
    def applied_at(self) -> list[int]:
        """Engine step index at which each posted configuration took effect."""
        return list(self._applied_at)

    @property
    def config(self) -> LabConfig:
        return self.engine.cfg

    def window(self, seconds: float) -> dict[str, np.ndarray]:
        """Columns of the last ``seconds`` of log (copies, consistent)."""
        with self._lock:
            n = int(seconds / self.engine.cfg.sim.dt)
            rows = self.engine.rows(n)
        return {name: rows[:, i] for i, name in enumerate(COLUMNS)}

    def latest(self) -> dict[str, float | np.ndarray]:
        """The most recent logged row (floats), plus the live state: the joint angles
        ``q_now`` and ``q_local_now`` (arrays)."""
        with self._lock:
            rows = self.engine.rows(1)
            q = self.engine.st[0:3].copy()
            ql = self.engine.st[7:10].copy()
        out: dict[str, float | np.ndarray] = (
            {name: float(rows[0, i]) for i, name in enumerate(COLUMNS)} if len(rows) else {}
        )
        out["q_now"], out["q_local_now"] = q, ql
        return out

    # ------------------------------------------------------------------ history (reading)
    def held(self, restorable: bool = False) -> tuple[int, int]:
        """Steps (first, last) whose rows the log holds; ``last`` is the current step k
        (its row not written yet). With ``restorable`` the first is no earlier than the
        oldest snapshot (a row before it can be shown but not restored)."""
        with self._lock:
            lo, hi = self.engine.first_held(), self.engine.k
            if restorable and self._snaps:
                lo = max(lo, self._snaps[0].k)
        return lo, hi

    def row_at(self, k: int) -> dict[str, float]:
        """The logged row of step ``k`` (empty when it is not held)."""
        with self._lock:
            eng = self.engine
            if not eng.first_held() <= k < eng.k:
                return {}
            row = eng.log[k % eng.capacity].copy()
        return {name: float(row[i]) for i, name in enumerate(COLUMNS)}

    def window_until(self, k: int, seconds: float) -> dict[str, np.ndarray]:
        """Columns of the held rows in the ``seconds`` up to and including step ``k``."""
        with self._lock:
            eng = self.engine
            hi = min(int(k) + 1, eng.k)
            lo = max(eng.first_held(), hi - int(seconds / eng.cfg.sim.dt))
            idx = np.arange(lo, max(lo, hi)) % eng.capacity
            rows = eng.log[idx]
        return {name: rows[:, i] for i, name in enumerate(COLUMNS)}

    def history_memory(self) -> dict:
        """What the history costs: snapshots held and their bytes (state arrays only; the
        configurations are shared with the engine), external-reference writes held."""
        with self._lock:
            snaps = list(self._snaps)
            n_ext = len(self._ext_events)
        configs = len({id(s.packed.arrays) for s in snaps})
        return {
            "snapshots": len(snaps),
            "snapshot_bytes": sum(s.nbytes for s in snaps),
            "configs": configs,
            "ext_events": n_ext,
            "ext_bytes": n_ext * 7 * 8,
            "max_snapshots": self._snaps.maxlen,
        }

    def run_since_reset(self) -> Run:
        """The run held in memory (since the last reset, up to the window) as a Run."""
        with self._lock:
            return self.engine.run()

    def recorded_run(self, last: int | None = None) -> Run:
        """The run held in memory (its ``last`` rows; default all the ring holds) as a Run
        whose config reproduces it: the settings at the run's start (the reset) with every
        change since as timed changes (:class:`~haptic_model.config.TimedChange`) and
        ``sim.duration`` ending at the last logged row, so ``simulate(run.config)`` computes
        the whole run and its last ``len(run)`` rows are these, bit for bit.

        ``run.meta`` adds ``first_step`` (step index of the first row held), ``steps`` (rows
        of the whole run) and ``reproducible`` (False when the reference was written live:
        trajectory kind "external", the guide handle).
        """
        with self._lock:
            run = self.engine.run(last)
            base, changes = self._record_base, list(self._record)
            external = self._record_external
            k = self.engine.k
        dt = base.sim.dt
        sim = base.sim
        if 0 < k * dt <= 3600.0:
            sim = dataclasses.replace(base.sim, duration=k * dt)
        run.config = dataclasses.replace(base, sim=sim, changes=changes)
        run.meta.update(
            first_step=k - len(run),
            steps=k,
            reproducible=not external,
            fits_duration=sim is not base.sim,
        )
        return run

    def _new_record(self) -> None:
        """A reset (or a preset load): the record starts again from the config in force."""
        self._record_base = self.engine.cfg
        self._record = []
        self._record_external = self.engine.cfg.trajectory.kind == "external"

    def _record_change(self, old: LabConfig, new: LabConfig, rearm: bool) -> None:
        """A change applied before step ``k``: its overrides (the preset keys whose values
        differ between ``old`` and ``new``) and whether it re-armed the TBG."""
        from haptic_model.presets import config_to_dict

        changed = _changed_keys(config_to_dict(old), config_to_dict(new))
        for key in ("name", "description", "changes"):
            changed.pop(key, None)
        if changed or rearm:
            self._record.append(TimedChange(step=self.engine.k, set=changed, rearm=rearm))
        if new.trajectory.kind == "external":
            self._record_external = True

    # ------------------------------------------------------------------ the thread
    def _apply_pending(self) -> int:
        """Apply every posted command (under _lock); the number applied."""
        eng = self.engine
        applied = 0
        while self._pending:
            applied += 1
            cmd = self._pending.popleft()
            kind = cmd[0]
            if kind == "config":
                _, packed, rearm, reset = cmd
                old = eng.cfg
                eng.apply_packed(packed)
                if reset:
                    eng.reset()
                    self._new_record()
                    self._anchor()
                else:
                    if rearm:
                        eng.rearm()
                    self._record_change(old, packed.cfg, rearm)
                self._applied_at.append(eng.k)
                self._snapshot()
            elif kind == "rearm":
                eng.rearm()
                self._record.append(TimedChange(step=eng.k, set={}, rearm=True))
                self._snapshot()
            elif kind == "reset":
                eng.reset()
                self._new_record()
                self._error = ""
                self._anchor()
                self._snapshot()
            elif kind == "play":
                self._playing = cmd[1]
                if self._playing and eng.diverged:
                    eng.reset()  # a diverged run restarts on play
                    self._new_record()
                    self._snapshot()
                self._anchor()
            elif kind == "step":
                self._playing = False
                eng.interrupt[0] = 0
                eng.step(cmd[1])
                self._snapshot()
            elif kind == "speed":
                self._speed = cmd[1]
                self._anchor()
            elif kind == "restore":
                self._playing = False
                try:
                    self._restore(cmd[1])
                except ValueError as exc:
                    self._error = f"restore: {exc}"
                    continue
                self._error = ""
                self._playing = cmd[2]
                self._anchor()
        return applied

    def _snapshot(self) -> None:
        """Keep the full state at the current step (under _lock); a snapshot of the same
        step replaces the previous one (the state in force at that step is the last)."""
        eng = self.engine
        if eng.k == 0:  # a (re)start: the history before it is gone
            self._snaps.clear()
            self._ext_events.clear()
        self._seq += 1
        packed = PackedConfig(eng.cfg, eng.device, eng.surface, eng.p)
        if self._snaps and self._snaps[-1].k == eng.k:
            self._snaps.pop()
        self._snaps.append(Snapshot(self._seq, eng.k, eng.st, eng.cs, eng.ext, packed))

    def _restore(self, k: int) -> None:
        """Rebuild the state at the start of step k (under _lock): last snapshot <= k, its
        configuration, then the loop re-run to k applying the external-reference writes at
        the steps they were made; rows, snapshots and writes after k are dropped."""
        eng = self.engine
        k_old = eng.k
        snap = next((s for s in reversed(self._snaps) if s.k <= k), None)
        if snap is None or not eng.first_held() <= k <= k_old:
            raise ValueError(f"step {k} is no longer held (held: {eng.first_held()} .. {k_old})")
        eng.apply_packed(snap.packed)
        eng.st[:] = snap.st
        eng.cs[:] = snap.cs
        eng.ext[:] = snap.ext
        writes = [(kk, v) for seq, kk, v in self._ext_events if seq > snap.seq and kk <= k]
        for kk, v in writes + [(k, None)]:
            while eng.k < kk:
                eng.interrupt[0] = 0
                if eng.step(kk - eng.k) == 0:
                    raise RuntimeError(
                        f"re-stepping to step {k} stopped at {eng.k} "
                        f"({eng.diverged or 'no progress'})"
                    )
            if v is not None:
                eng.ext[:] = v
        eng.drop_after(k_old)
        while self._snaps and self._snaps[-1].k > k:
            self._snaps.pop()
        while self._ext_events and self._ext_events[-1][1] > k:
            self._ext_events.pop()
        # the run's record of changes (the export's [[changes]]) loses those after k too
        self._record = [c for c in self._record if c.step <= k]
        self._snapshot()

    def _anchor(self) -> None:
        self._anchor_wall = time.perf_counter()
        self._anchor_k = self.engine.k

    def _run(self) -> None:
        eng = self.engine
        dt = eng.cfg.sim.dt
        self._anchor()
        last_k, last_wall = eng.k, time.perf_counter()
        while not self._stop:
            try:
                with self._lock:
                    eng.interrupt[0] = 0
                    commanded = self._apply_pending() > 0
                if not self._playing:
                    self._wake.wait(PAUSED_WAIT)
                    self._wake.clear()
                    last_k, last_wall = eng.k, time.perf_counter()
                    continue
                now = time.perf_counter()
                if self._speed == math.inf:
                    n = FAST_CHUNK
                else:
                    live = eng.cfg.trajectory.kind == "external"  # the guide writes it
                    burst = BURST_EXTERNAL if live else BURST
                    due = self._anchor_k + int((now - self._anchor_wall) * self._speed / dt)
                    n = due - eng.k
                    if n * dt / self._speed > MAX_LAG:
                        self._lagging = True
                        self._anchor()
                        n = int(burst * self._speed / dt) + 1
                    # sleep until a burst is due, unless a command just came: then the steps
                    # due are stepped at once (a change shows without waiting for the burst)
                    if n < (1 if commanded else max(1, int(burst * self._speed / dt))):
                        wait = (max(1, int(burst * self._speed / dt)) - max(n, 0)) * dt
                        self._wake.wait(min(wait / self._speed, 0.05))
                        self._wake.clear()
                        continue
                t_busy = time.perf_counter()
                with self._lock:
                    eng.step(n)
                    if not self._snaps or eng.k - self._snaps[-1].k >= SNAPSHOT_EVERY:
                        self._snapshot()
                self._busy_time += time.perf_counter() - t_busy
                if eng.diverged:
                    self._playing = False
                now = time.perf_counter()
                if now - last_wall >= 0.25:
                    self._rtf = (eng.k - last_k) * dt / (now - last_wall)
                    if self._speed != math.inf and self._rtf > 0.9 * self._speed:
                        self._lagging = False
                    last_k, last_wall = eng.k, now
            except Exception:  # never let the thread die: report and pause
                self._error = traceback.format_exc(limit=4)
                self._playing = False


def _changed_keys(old: dict, new: dict, prefix: str = "") -> dict:
    """The preset keys (``section.key``, nested tables joined by dots) whose values differ."""
    out = {}
    for key, value in new.items():
        path = f"{prefix}{key}"
        before = old.get(key)
        if isinstance(value, dict) and isinstance(before, dict):
            out.update(_changed_keys(before, value, path + "."))
        elif value != before:
            out[path] = value
    return out
