"""The guide worker: the gizmo handle -> the local station -> the remote's reference, at 200 Hz.

Configuration 3 of the paper (haptic guided exploration) with a person at the local station.
A thread of its own (:data:`RATE` Hz, never a GUI callback) reads the handle's position and
the simulation time, moves the local stylus after the handle (through
:class:`haptic_model.smoothing.ReferenceFilter`, the filter replays use too, with a lag of
:data:`HANDLE_SMOOTHING`, so the steps of a browser drag do not reach the remote), feeds it to
:class:`haptic_model.guide.GuideSession` (the local force sensor from the local object model:
stiffness, damping, texture, friction mu f_n) and hands the delayed reference (X_d, Xdot_d,
f_d) to ``SimThread.set_external`` continuously, so velocity and force stay current while the
handle rests. When the remote's reference first asks for contact (the local touch, after the
transmission delay) it re-arms the TBG (``sim.rearm()``), because the engine skips its own
re-arm on contact when the TBG was armed less than t_b ago. While guide mode is off the thread
sleeps on an event (no polling): switching guide mode on wakes it, and
:meth:`GuideWorker.close` wakes it to stop.

:class:`GuideWorker` owns the live session and the local history; every other thread (the
panel's worker changing the local object or the delay, the drawing loop reading the local
stylus) goes through its methods, which take its lock. This module does not import viser.
"""

from __future__ import annotations

import math
import threading
import time
import traceback
from collections import deque

import numpy as np

from haptic_model.guide import GuideSession
from haptic_model.smoothing import ReferenceFilter

RATE = 200.0  # guide worker updates per second [Hz]
HISTORY_SECONDS = 60.0  # local samples kept for plots and trail [s]
WORKSPACE_MARGIN = 0.005  # the handle is kept this far inside the reach shell [m]
HANDLE_SMOOTHING = 0.02  # lag of the stylus following the gizmo [s]: a browser
# moves the gizmo in steps (one per drag event, 60 Hz or less); the stylus, like a real one
# in a hand, moves continuously, so the remote's X_d and a recording have no steps
HANDLE_CUTOFF = 2.0 / (2.0 * math.pi * HANDLE_SMOOTHING)  # the filter's f_c for that lag [Hz]
HISTORY_COLUMNS = ("t", "x", "y", "z", "f_n", "f_T", "phi", "x_d", "y_d", "z_d", "f_d")


def clamp_to_reach(x: np.ndarray, device) -> np.ndarray:
    """``x`` moved radially from the shoulder into the reach shell of ``device`` (DeviceParams:
    |l1 - l2| < |x| < l1 + l2), :data:`WORKSPACE_MARGIN` inside it."""
    lo = abs(device.l1 - device.l2) + WORKSPACE_MARGIN
    hi = device.l1 + device.l2 - WORKSPACE_MARGIN
    r = float(np.linalg.norm(x))
    if r < 1e-9:
        return np.array([lo, 0.0, 0.0])
    return x * (min(max(r, lo), hi) / r)


class GuideWorker:
    """The 200 Hz thread of guide mode (asleep while it is off) and the state it shares with
    the rest of the lab.

    Args:
        sim: the :class:`~app.simthread.SimThread` (``status``, ``set_external``, ``rearm``).
        handle: the gizmo; only its ``position`` is read (set by a browser drag or a test).

    Attributes (read them from any thread):
        ticks: guide updates handed to the simulation so far (worker thread only writes it).
        wakeups: passes of the thread's loop so far, ticking or not (none while guide mode
            is off: the thread then sleeps until :meth:`activate` or :meth:`close`).
        error: the traceback of the last tick that raised ("" when none did).
        local_contacts: sim times of the local stylus touching the local object [s].
        rearms: sim times of the TBG re-arms sent at the remote's first contact [s].
    """

    def __init__(self, sim, handle):
        self.sim = sim
        self.handle = handle
        self.ticks = 0
        self.wakeups = 0
        self.error = ""
        # everything below: guarded by _lock (worker, panel worker, drawing loop)
        self._lock = threading.Lock()
        self._session: GuideSession | None = None
        self._active = False
        self._device = None  # DeviceParams of the remote while active (its reach shell)
        self._history: deque = deque(maxlen=int(RATE * HISTORY_SECONDS))  # HISTORY_COLUMNS
        self._xf: np.ndarray | None = None  # the smoothed handle position (local stylus)
        self._filter: ReferenceFilter | None = None  # its smoothing filter (worker thread)
        self._remote_contact = False
        self._take = 0  # recordings started so far
        self.local_contacts: list[float] = []
        self.rearms: list[float] = []
        self._stop = threading.Event()
        self._on = threading.Event()  # set while active (and by close): the thread runs
        self._thread = threading.Thread(target=self._run, name="haptic-lab-guide", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ state (any thread)
    @property
    def alive(self) -> bool:
        """True while the worker thread runs (until :meth:`close`)."""
        return self._thread.is_alive()

    @property
    def active(self) -> bool:
        """True while guide mode drives the simulation."""
        return self._active

    @property
    def session(self) -> GuideSession | None:
        """The live (or last) session; mutate it only through this class's methods."""
        return self._session

    @property
    def take(self) -> int:
        """Number of recordings started so far (a saved demonstration of an older take is
        out of date)."""
        return self._take

    def activate(
        self, session: GuideSession, x0: np.ndarray, device, t: float, first: tuple
    ) -> None:
        """Guide mode on with ``session`` whose first update at sim time ``t`` from the
        stylus at ``x0`` returned ``first = (xd, vd, fd, started)``; ``device`` is the
        remote's DeviceParams. A recording made in an earlier session is kept."""
        xd, _, fd, started = first
        with self._lock:
            if self._session is not None:
                session.recording = self._session.recording
            self._session = session
            self._device = device
            self._history.clear()
            self._record_sample(session, xd, fd)
            self._remote_contact = fd > 0.0
            self._xf = np.asarray(x0, float)
            self._filter = ReferenceFilter(HANDLE_CUTOFF, self._xf)
            if started:
                self.local_contacts.append(t)
                self.rearms.append(t)
            self._active = True
            self._on.set()

    def deactivate(self) -> None:
        """Guide mode off: the worker stops feeding the simulation; a recording stops."""
        with self._lock:
            self._active = False
            if not self._stop.is_set():
                self._on.clear()  # the thread sleeps after its current pass
            if self._session is not None:
                self._session.stop_recording()

    def set_object(self, obj) -> None:
        """The local object model (ObjectParams) of the session, from the next tick on."""
        with self._lock:
            if self._session is not None:
                self._session.obj = obj

    def set_delay(self, delay: float) -> None:
        """The local -> remote transmission delay [s], from the next tick on."""
        with self._lock:
            if self._session is not None:
                self._session.delay = delay

    def set_surface(self, surface) -> None:
        """The local surface follows the remote's (a control changed its shape)."""
        with self._lock:
            if self._session is not None:
                self._session.surface = surface

    def start_recording(self) -> None:
        """Start a new recording (a new take). ValueError when guide mode is off."""
        with self._lock:
            if not self._active or self._session is None:
                raise ValueError("turn Guide mode on first")
            self._session.start_recording()
            self._take += 1

    def stop_recording(self) -> int:
        """Stop recording; the number of samples recorded."""
        with self._lock:
            return self._session.stop_recording() if self._session is not None else 0

    def recording_copy(self) -> tuple[GuideSession, int]:
        """Stop recording and return (a session holding a copy of the recording, its take).
        ValueError when nothing was ever recorded."""
        with self._lock:
            s = self._session
            if s is None:
                raise ValueError("nothing recorded yet: turn Guide mode on and press Record")
            s.stop_recording()
            rec = GuideSession(s.surface, s.obj)
            rec.recording = list(s.recording)
            return rec, self._take

    def recording_status(self) -> tuple[bool, int, float]:
        """(recording now, samples recorded, recorded span [s])."""
        with self._lock:
            s = self._session
            if s is None:
                return False, 0, 0.0
            rec = s.recording
            span = rec[-1][0] - rec[0][0] if len(rec) >= 2 else 0.0
            return bool(s.recording_on), len(rec), span

    def local_history(self, seconds: float | None = None) -> np.ndarray:
        """(n, 11) rows of :data:`HISTORY_COLUMNS` of the local station (a copy)."""
        with self._lock:
            h = np.array(self._history, float) if self._history else np.zeros((0, 11))
        if seconds is not None and len(h):
            h = h[h[:, 0] >= h[-1, 0] - seconds]
        return h

    def reading(self) -> dict:
        """The local station's latest reading: t, x, v, f_n, f_T, phi ({} before any)."""
        with self._lock:
            s = self._session
            if s is None or not s.samples:
                return {}
            last = s.samples[-1]
            return {
                "t": last.t,
                "x": last.x.copy(),
                "v": last.v.copy(),
                "f_n": last.f_n,
                "f_T": last.f_T,
                "phi": last.phi,
            }

    def surface_normal(self, x) -> np.ndarray:
        """Unit outward normal of the local surface at ``x`` (+z without a session)."""
        with self._lock:
            surf = self._session.surface if self._session is not None else None
        if surf is None:
            return np.array([0.0, 0.0, 1.0])
        gr = np.asarray(surf.gradient(np.asarray(x, float)), float)
        gn = float(np.linalg.norm(gr))
        return gr / gn if gn > 1e-12 else np.array([0.0, 0.0, 1.0])

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        period = 1.0 / RATE
        next_t = time.perf_counter()
        while not self._stop.is_set():
            if not self._on.is_set():  # guide mode off: sleep until it is on (or close)
                self._on.wait()
                next_t = time.perf_counter()
                continue
            self.wakeups += 1
            if self._active:
                try:
                    self.tick()
                except Exception:  # keep guiding; remember why a tick failed
                    self.error = traceback.format_exc(limit=3)
            next_t += period
            delay = next_t - time.perf_counter()
            if delay < -period:
                next_t = time.perf_counter()
                delay = 0.0
            self._stop.wait(max(0.0, delay))

    def tick(self) -> None:
        """One guide update: handle position at the sim's time -> the remote's reference."""
        t = float(self.sim.status()["t"])
        handle_x = np.asarray(self.handle.position, float)
        rearm = False
        with self._lock:
            s = self._session
            if s is None or not self._active:
                return
            x = clamp_to_reach(handle_x, self._device)
            last_t = s.samples[-1].t if s.samples else -math.inf
            if t < last_t - 1e-9:  # the run was reset: a fresh local history
                s.samples.clear()
                s.in_contact = False
                self._remote_contact = False
                self._history.clear()
                if s.recording_on:
                    s.stop_recording()
                last_t = -math.inf
            if t <= last_t:  # paused: nothing new to tell the remote
                return
            if self._xf is None or self._filter is None or last_t == -math.inf:
                self._xf = np.asarray(x, float)
                self._filter = ReferenceFilter(HANDLE_CUTOFF, self._xf)
            else:  # the stylus moves continuously even when the gizmo moves in steps
                self._xf, _ = self._filter.step(x, t - last_t)
            xd, vd, fd, started = s.update(t, self._xf)
            self._record_sample(s, xd, fd)
            if started:
                self.local_contacts.append(t)
            if fd > 0.0 and not self._remote_contact:  # the remote's reference touches
                rearm = True
                self.rearms.append(t)
            self._remote_contact = fd > 0.0
        self.sim.set_external(xd, vd, fd)
        if rearm:
            self.sim.rearm()
        self.ticks += 1

    def _record_sample(self, s: GuideSession, xd, fd) -> None:  # under _lock
        last = s.samples[-1]
        self._history.append((last.t, *last.x, last.f_n, last.f_T, last.phi, *xd, fd))

    def close(self, timeout: float = 1.0) -> None:
        """Stop the thread (waking it when it sleeps) and join it."""
        self._stop.set()
        self._on.set()
        self._thread.join(timeout)


__all__ = ["GuideWorker", "clamp_to_reach", "RATE", "HISTORY_COLUMNS"]
