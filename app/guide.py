"""The lab's "Guide" folder: guide the remote PHANToM yourself with a draggable handle.

Configuration 3 of the paper (haptic guided exploration) with a person at the local station:
the handle (a viser transform gizmo, translation only) is the LOCAL station's stylus. A guide
worker thread (:data:`RATE` Hz, never a GUI callback) reads the handle's position and the
simulation time, moves the local stylus after the handle (a first-order lag of
:data:`HANDLE_SMOOTHING`, so the steps of a browser drag do not reach the remote), feeds it to
:class:`haptic_model.guide.GuideSession` (the local force sensor computed from the local object
model: stiffness, damping, texture, friction mu f_n) and hands the delayed reference (X_d,
Xdot_d, f_d) to ``SimThread.set_external`` continuously, so velocity and force stay current
while the handle rests. The remote runs the paper's controller with trajectory kind
``external`` on the preset's own surface and object.

* Guide mode on: trajectory kind "external" (set_config without reset, TBG re-armed); the
  handle appears at the remote tip, so the remote starts where it is and does not jump.
  Off: back to the preset's own trajectory (the TBG re-armed, no reset).
* The TBG restarts when the remote's reference first asks for contact (the local touch, after
  the transmission delay): ``sim.rearm()`` there, because the engine skips its own re-arm on
  contact when the TBG was armed less than t_b ago.
* Local object and delay controls, the local reading, local force arrows and a local trail
  (purple) in the scene, and three guide plots (local vs remote force, local vs remote path,
  both errors) that exist while guide mode is on.
* Record / Stop, "Save demonstration as preset" (two downloads: the replay CSV and its .toml,
  written by ``GuideSession.save``) and "Replay demonstration" (loads the replay preset into
  the live sim with a reset; "Run headless and download" then runs it headless).
* A per-client "Role" control: "guide" (the default) or "watch remote": a watching tab's camera
  follows the remote tip, and the handle is hidden for it.

Like the rest of the panel, callbacks only queue work: mode changes, parameters and replays run
on the panel's worker (``LabGui._post``), downloads on its export pool.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import tempfile
import threading
import time
import traceback
from collections import deque
from pathlib import Path

import numpy as np
from viser import Icon

from app.scene import C_LOCAL, polyline_segments
from haptic_model.checks import in_range
from haptic_model.contact import ObjectParams
from haptic_model.device import Phantom
from haptic_model.guide import GuideSession
from haptic_model.presets import apply_overrides, load_preset

RATE = 200.0  # guide worker updates per second [Hz]
HISTORY_SECONDS = 60.0  # local samples kept for plots and trail [s]
HANDLE_SCALE = 0.045  # length of the gizmo's arrows [m]
MAX_DELAY = 0.5  # transmission delay slider range [s]
DEMO_NAME = "guided-demo"
ROLES = ("guide", "watch remote")
FOLLOW_EVERY = 3  # draw frames between camera updates of watching tabs (10 Hz)
WORKSPACE_MARGIN = 0.005  # the handle is kept this far inside the reach shell [m]
HANDLE_SMOOTHING = 0.02  # time constant of the stylus following the gizmo [s]: a browser
# moves the gizmo in steps (one per drag event, 60 Hz or less); the stylus, like a real one
# in a hand, moves continuously, so the remote's X_d and a recording have no steps

# C_LOCAL (app.scene): local stylus, local normal force, local trail
C_LOCAL_FT = (230, 120, 200)  # local friction

LOCAL_PARAMS = (  # field of ObjectParams, label, lo, hi, step (None: dropdown)
    ("k", "local k [N/m]", 0.0, 20000.0, 50.0),
    ("b", "local b [N s/m]", 0.0, 200.0, 1.0),
    ("mu", "local μ friction [-]", 0.0, 1.0, 0.01),
    ("texture", "local texture", None, None, None),
    ("texture_amp", "local texture amp [N]", 0.0, 2.0, 0.01),
    ("texture_freq", "local texture freq [Hz]", 0.0, 100.0, 0.5),
    ("texture_period", "local texture period [m]", 0.001, 0.1, 0.001),
)


class LabGuide:
    """The Guide folder of ``labgui`` (an :class:`app.gui.LabGui`), its worker and its nodes."""

    def __init__(self, labgui, gui):
        self.g = labgui
        self.lab = labgui.lab
        self.server = labgui.server
        self.sim = labgui.sim
        cfg = labgui.cfg
        self.local_obj: ObjectParams = copy_obj(
            cfg.guided.local_object if cfg.guided.enabled else cfg.object)
        self.delay = 0.0
        self.active = False  # guide mode applied to the sim
        self.session: GuideSession | None = None
        self.saved_traj: tuple | None = None  # (kind, on_surface, guided.enabled) before on
        self.saved_demo: tuple[Path, Path] | None = None  # (csv, toml) of the last save
        self.history: deque = deque(maxlen=int(RATE * HISTORY_SECONDS))  # (t, x, y, z, f_n,
        # f_T, phi, xd, yd, zd, f_d)
        self.local_contacts: list[float] = []  # sim times of local touches [s]
        self.rearms: list[float] = []  # sim times of the re-arms sent at contact [s]
        self.roles: dict[int, str] = {}  # client id -> role
        self.role_controls: dict[int, object] = {}  # client id -> its Role dropdown
        self.error = ""  # last exception of the guide worker
        self.ticks = 0
        self.last_export = None  # Future of the last save (tests)
        self._take = 0  # recordings started so far
        self._saved_take = -1  # the recording that saved_demo holds
        self._remote_contact = False
        self._xf: np.ndarray | None = None  # the smoothed handle position (local stylus)
        self._lock = threading.Lock()
        self._role_lock = threading.Lock()
        self._stop = threading.Event()
        self._demo_root = Path(tempfile.mkdtemp(prefix="haptic-lab-guide-"))
        self._drawn_active = None
        self._reading_text = ""
        self.plots: list = []
        self._build(gui)
        self._build_scene()
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self._worker = threading.Thread(target=self._run, name="haptic-lab-guide", daemon=True)
        self._worker.start()

    # ------------------------------------------------------------------ building
    def _build(self, gui) -> None:
        with gui.add_folder("Guide", expand_by_default=False) as folder:
            self.folder = folder
            self.intro = gui.add_markdown(
                "Drag the handle's arrows (or squares) in the scene: the "
                "<span style='color:#a03cc8'>**purple ball**</span> is the LOCAL station's "
                "stylus on the local object. The remote PHANToM gets its position and force "
                "reading (after the delay) as X_d and f_d.")
            self._role_order = self.intro.order + 0.5
            self.toggle = gui.add_checkbox(
                "Guide mode", False,
                hint="on: trajectory kind 'external' driven by the handle; off: the preset's "
                     "own trajectory")
            self.toggle.on_update(lambda ev: self._post(self._apply_mode, self.toggle, ev))
            self.reading_md = gui.add_markdown("guide mode is off")
            self.delay_slider = gui.add_slider(
                "transmission delay [s]", min=0.0, max=MAX_DELAY, step=0.005,
                initial_value=0.0, hint="local → remote delay of position and force")
            self.delay_slider.on_update(
                lambda ev: self._post(self._apply_delay, self.delay_slider, ev))
            self.local_handles = {}
            with gui.add_folder("Local object", expand_by_default=False):
                for name, label, lo, hi, step in LOCAL_PARAMS:
                    v = getattr(self.local_obj, name)
                    if step is None:
                        h = gui.add_dropdown(label, ("none", "time", "spatial"),
                                             initial_value=v,
                                             hint="local texture: none, time (eq. 14) or "
                                                  "spatial")
                    else:
                        h = gui.add_slider(label, min=min(lo, v), max=max(hi, v), step=step,
                                           initial_value=float(v))
                    h.on_update(lambda ev, n=name, h=h: self._post(
                        lambda job, n=n, h=h: self._apply_local(job, n, h), h, ev))
                    self.local_handles[name] = h
            self.record_button = gui.add_button("Record", icon=Icon.PLAYER_RECORD,
                                                hint="record the handle's motion and force")
            self.record_button.on_click(lambda ev: self._post(self._apply_record, None, ev))
            self.stop_button = gui.add_button("Stop recording", icon=Icon.PLAYER_STOP)
            self.stop_button.on_click(lambda ev: self._post(self._apply_stop, None, ev))
            self.record_md = gui.add_markdown("no recording")
            self.save_button = gui.add_button(
                "Save demonstration as preset", icon=Icon.DEVICE_FLOPPY,
                hint="download the recording as a replay preset (.csv + .toml)")
            self.save_button.on_click(
                lambda ev: self._submit_save(ev.client))
            self.replay_button = gui.add_button(
                "Replay demonstration", icon=Icon.PLAYER_PLAY,
                hint="load the saved replay preset into the live sim (restarts the run)")
            self.replay_button.on_click(lambda ev: self._post(self._apply_replay, None, ev))
            gui.add_markdown("scene: <span style='color:#a03cc8'>■ local force, — local "
                             "trail</span> <span style='color:#e678c8'>■ local friction</span>"
                             " · <span style='color:#1e5adc'>— remote trail</span>")
            self.plot_folder = gui.add_folder("Guide plots", expand_by_default=True)
            with self.plot_folder:
                self.plot_note = gui.add_markdown("(the guide plots appear in guide mode)")

    def _build_scene(self) -> None:
        scene = self.server.scene
        home = self._home()
        self.handle = scene.add_transform_controls(
            "/guide/handle", scale=HANDLE_SCALE, line_width=3.0, disable_rotations=True,
            depth_test=False, position=tuple(home), visible=False)
        self.stylus = scene.add_icosphere("/guide/stylus", radius=0.003, color=C_LOCAL,
                                          subdivisions=2, position=tuple(home), visible=False)
        kw = dict(shaft_radius=0.0012, head_radius=0.0035, head_length=0.008)
        self.arrow_fn = scene.add_arrows("/guide/f_local", np.zeros((1, 2, 3)), C_LOCAL,
                                         visible=False, **kw)
        self.arrow_ft = scene.add_arrows("/guide/f_T_local", np.zeros((1, 2, 3)), C_LOCAL_FT,
                                         visible=False, **kw)
        self.trail = scene.add_line_segments("/guide/trail", np.zeros((1, 2, 3)), C_LOCAL,
                                             thickness=2.5, thickness_units="screen",
                                             visible=False)

    def _home(self) -> np.ndarray:
        tr = self.g.cfg.trajectory
        return np.array([tr.h, tr.k, tr.z1 + 0.01])

    # ------------------------------------------------------------------ roles (per tab)
    def _on_connect(self, client) -> None:
        with self._role_lock, self.folder:
            dd = client.gui.add_dropdown(
                "Role", ROLES, initial_value="guide", order=self._role_order,
                hint="this tab only: guide (drag the handle) or watch remote (the camera "
                     "follows the remote device)")
        self.roles[client.client_id] = "guide"
        self.role_controls[client.client_id] = dd
        dd.on_update(lambda ev, c=client, d=dd: self._set_role(c, d.value))

    def _on_disconnect(self, client) -> None:
        self.roles.pop(client.client_id, None)
        self.role_controls.pop(client.client_id, None)

    def _set_role(self, client, role: str) -> None:
        """Cheap (a dict entry and one scene message): done in the callback itself."""
        self.roles[client.client_id] = role
        try:
            if role == "watch remote":  # hide the handle for this tab: a client-scoped node
                client.scene.add_frame("/guide/handle", show_axes=False)  # shadows it
            else:
                client.scene.remove_by_name("/guide/handle")
        except Exception:
            pass

    def _follow_cameras(self, row: dict) -> None:
        """Watching tabs: look at the remote tip, keeping each tab's own view offset."""
        if not row or not math.isfinite(row.get("x", math.nan)):
            return
        tip = np.array([row["x"], row["y"], row["z"]])
        clients = self.server.get_clients()
        for cid, role in list(self.roles.items()):
            c = clients.get(cid)
            if c is None or role != "watch remote":
                continue
            try:
                cam = c.camera
                offset = np.asarray(cam.position) - np.asarray(cam.look_at)
                if np.linalg.norm(np.asarray(cam.look_at) - tip) < 2e-4:
                    continue
                with c.atomic():
                    cam.position = tip + offset  # moves look_at by the same amount
                    cam.look_at = tip
            except (AssertionError, ValueError, RuntimeError):
                pass  # no camera state from this tab yet, or it just closed

    # ------------------------------------------------------------------ queueing
    def _post(self, fn, handle, event) -> None:
        from app.gui import _Job

        if self.g._is_quiet():
            return
        self.g._post(_Job("call", handle=handle, client=getattr(event, "client", None),
                          payload=fn))

    def _submit_save(self, client) -> None:
        self.last_export = self.g._exports.submit(self._save_demo, client)

    def _notify(self, client, title, body, color="red", seconds=8.0):
        from app.gui import _notify

        return _notify(self.server, client, title, body, color=color, seconds=seconds)

    def _refuse(self, label: str, handle, client, exc: Exception, value) -> None:
        msg = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
        self.g.last_error = f"{label}: {msg}"
        self.g.refused += 1
        if handle is not None:
            self.g._set_quietly(handle, value)
        self._notify(client, f"{label} not applied", msg)

    # ------------------------------------------------------------------ jobs (panel worker)
    def _apply_mode(self, job) -> None:
        on = bool(self.toggle.value)
        if on == self.active:
            return
        try:
            self._enter() if on else self._leave()
        except Exception as exc:
            self._refuse("Guide mode", self.toggle, job.client, exc, self.active)
            return
        self.g.accepted += 1

    def _start_point(self, cfg, surface) -> np.ndarray:
        """Where the handle appears: at the remote tip; when the remote presses on its object,
        pressed into the local object by f_r / k_local along -n, so the local reading starts at
        the remote's force (position and force both continue where they are)."""
        row = self.sim.latest()
        x = None
        if row and math.isfinite(row.get("x", math.nan)):
            x = np.array([row["x"], row["y"], row["z"]])
        if x is None or not np.all(np.isfinite(x)):
            try:
                x = np.asarray(Phantom(cfg.device).forward_kinematics(row["q_now"]), float)
            except Exception:
                return self._home()
        f_r = row.get("f_r", 0.0) if row else 0.0
        k = self.local_obj.k
        if math.isfinite(f_r) and f_r > 0.0 and k > 0.0 and surface.phi(x) <= 1e-3:
            gr = np.asarray(surface.gradient(x), float)
            n = gr / max(float(np.linalg.norm(gr)), 1e-12)
            x = x - n * (max(0.0, surface.phi(x)) + min(f_r / k, 0.02))
        return x

    def _enter(self) -> None:
        g = self.g
        old = g.cfg
        tr = old.trajectory
        saved = (tr.kind, bool(tr.on_surface), bool(old.guided.enabled))
        new = apply_overrides(old, [("trajectory.kind", "external"),
                                    ("trajectory.on_surface", False),
                                    ("guided.enabled", False)])
        surface = new.surface.build(new.resolved_base())
        session = GuideSession(surface, self.local_obj, delay=self.delay)
        if self.session is not None:  # keep a recording made earlier
            session.recording = self.session.recording
        x0 = self._clamp(self._start_point(new, surface), new)
        t = float(self.sim.status()["t"])
        xd, vd, fd, started = session.update(t, x0)
        self.sim.set_config(new, rearm=True)  # ValueError: nothing changed
        self.sim.set_external(xd, np.zeros(3), fd)
        if self.sim.status()["speed"] == math.inf:  # a person guides in real time
            self.sim.set_speed(1.0)
            g._set_quietly(g.speed, "1x")
        with self._lock:
            self.session = session
            self.saved_traj = saved
            self.history.clear()
            self._record_sample(session, xd, fd)
            self._remote_contact = fd > 0.0
            self._xf = x0
            if started:
                self.local_contacts.append(t)
                self.rearms.append(t)
            self.active = True
        self.handle.position = tuple(x0)
        self.stylus.position = tuple(x0)
        self.handle.visible = True
        g.cfg = new
        g._scene_follow(old, new)
        self._make_plots()

    def _leave(self) -> None:
        g = self.g
        old = g.cfg
        kind, ons, guided = self.saved_traj or ("paper", False, False)
        new = apply_overrides(old, [("trajectory.kind", kind), ("trajectory.on_surface", ons),
                                    ("guided.enabled", guided)])
        self.sim.set_config(new, rearm=True)
        self._deactivate()
        g.cfg = new
        g._scene_follow(old, new)

    def _deactivate(self) -> None:
        with self._lock:
            self.active = False
            if self.session is not None:
                self.session.stop_recording()
        self.handle.visible = False
        self.g._set_quietly(self.toggle, False)
        self._remove_plots()

    def config_replaced(self) -> None:
        """A preset was loaded (reset): guide mode ends, local controls follow the preset."""
        if self.active:
            self._deactivate()
        cfg = self.g.cfg
        obj = cfg.guided.local_object if cfg.guided.enabled else cfg.object
        with self._lock:
            self.local_obj = copy_obj(obj)
            if self.session is not None:
                self.session.obj = self.local_obj
        for name, h in self.local_handles.items():
            v = getattr(self.local_obj, name)
            if not isinstance(v, str):
                v = float(v)
                h.min, h.max = min(h.min, v), max(h.max, v)
            self.g._set_quietly(h, v)

    def config_changed(self, old, new) -> None:
        """A control changed the remote's configuration: the local surface follows its shape."""
        if self.active and old.surface != new.surface:
            surface = new.surface.build(new.resolved_base())
            with self._lock:
                if self.session is not None:
                    self.session.surface = surface

    def _apply_delay(self, job) -> None:
        v = self.delay_slider.value
        try:
            in_range("delay", v, 0.0, MAX_DELAY, unit="s")
        except ValueError as exc:
            self._refuse("transmission delay", self.delay_slider, job.client, exc, self.delay)
            return
        with self._lock:
            self.delay = float(v)
            if self.session is not None:
                self.session.delay = self.delay
        self.g.accepted += 1

    def _apply_local(self, job, name: str, h) -> None:
        v = h.value
        if getattr(self.local_obj, name) == v:
            return
        try:
            new = dataclasses.replace(self.local_obj, **{name: v})  # checks the range
        except Exception as exc:
            label = next(p[1] for p in LOCAL_PARAMS if p[0] == name)
            self._refuse(label, h, job.client, exc, getattr(self.local_obj, name))
            return
        with self._lock:
            self.local_obj = new
            if self.session is not None:
                self.session.obj = new
        self.g.accepted += 1

    def _apply_record(self, job) -> None:
        if not self.active:
            self._notify(job.client, "Not recording", "turn Guide mode on first")
            return
        with self._lock:
            self.session.start_recording()
            self._take += 1  # a new recording: the saved demonstration is out of date
        self._notify(job.client, "Recording", "move the handle; press Stop recording to end",
                     color="blue", seconds=3.0)

    def _apply_stop(self, job) -> None:
        with self._lock:
            n = self.session.stop_recording() if self.session is not None else 0
        self._notify(job.client, "Recording stopped", f"{n} samples", color="blue",
                     seconds=3.0)

    def _write_demo(self) -> tuple[Path, Path]:
        """The recording as a replay preset in a fresh folder of the lab's temp dir."""
        with self._lock:
            session = self.session
            if session is None:
                raise ValueError("nothing recorded yet: turn Guide mode on and press Record")
            session.stop_recording()
            rec = GuideSession(session.surface, session.obj)
            rec.recording = list(session.recording)
            take = self._take
        cfg = apply_overrides(self.g.cfg, [("trajectory.on_surface", False)])
        folder = Path(tempfile.mkdtemp(prefix="demo-", dir=self._demo_root))
        csv_path, toml_path = rec.save(cfg, folder, name=DEMO_NAME)
        self.saved_demo = (csv_path, toml_path)
        self._saved_take = take
        return csv_path, toml_path

    def _save_demo(self, client) -> None:  # on the export pool
        try:
            csv_path, toml_path = self._write_demo()
            self.g._send(client, csv_path.name, csv_path.read_bytes())
            self.g._send(client, toml_path.name, toml_path.read_bytes())
            n = len(csv_path.read_text().splitlines()) - 1
            self._notify(client, "Demonstration saved",
                         f"{csv_path.name} ({n} samples) and {toml_path.name}: load the .toml "
                         "as a preset to replay it", color="green", seconds=6.0)
        except Exception as exc:
            self.g.last_error = f"save demonstration: {exc}"
            self._notify(client, "Demonstration not saved", str(exc))

    def _apply_replay(self, job) -> None:
        g = self.g
        try:
            if self.saved_demo is None or self._saved_take != self._take:
                self._write_demo()  # the newest recording, saved or not
            cfg = load_preset(self.saved_demo[1])
            self.sim.set_config(cfg, reset=True)
        except Exception as exc:
            msg = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
            g.last_error = f"replay: {msg}"
            g.refused += 1
            self._notify(job.client, "Replay not started", msg)
            return
        if self.active:
            self._deactivate()
        old, g.cfg = g.cfg, cfg
        g.accepted += 1
        g._sync_controls()
        g._scene_follow(old, cfg, force=True)
        self._notify(job.client, "Replaying the demonstration",
                     f"{cfg.description}; 'Run headless and download' runs it headless",
                     color="blue", seconds=5.0)

    # ------------------------------------------------------------------ the guide worker
    def _clamp(self, x: np.ndarray, cfg=None) -> np.ndarray:
        """Keep the reference inside the remote's reach shell (radially from the shoulder)."""
        dev = (cfg or self.g.cfg).device
        lo = abs(dev.l1 - dev.l2) + WORKSPACE_MARGIN
        hi = dev.l1 + dev.l2 - WORKSPACE_MARGIN
        r = float(np.linalg.norm(x))
        if r < 1e-9:
            return np.array([lo, 0.0, 0.0])
        return x * (min(max(r, lo), hi) / r)

    def _run(self) -> None:
        period = 1.0 / RATE
        next_t = time.perf_counter()
        while not self._stop.is_set():
            if self.active:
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
        x = self._clamp(np.asarray(self.handle.position, float))
        rearm = False
        with self._lock:
            s = self.session
            if s is None or not self.active:
                return
            last_t = s.samples[-1].t if s.samples else -math.inf
            if t < last_t - 1e-9:  # the run was reset: a fresh local history
                s.samples.clear()
                s.in_contact = False
                self._remote_contact = False
                self.history.clear()
                if s.recording_on:
                    s.stop_recording()
                last_t = -math.inf
            if t <= last_t:  # paused: nothing new to tell the remote
                return
            if self._xf is None or last_t == -math.inf:
                self._xf = x
            else:  # the stylus moves continuously even when the gizmo moves in steps
                a = 1.0 - math.exp(-(t - last_t) / HANDLE_SMOOTHING)
                self._xf = self._xf + a * (x - self._xf)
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

    def _record_sample(self, s: GuideSession, xd, fd) -> None:
        last = s.samples[-1]
        self.history.append((last.t, *last.x, last.f_n, last.f_T, last.phi, *xd, fd))

    def local_history(self, seconds: float | None = None) -> np.ndarray:
        """(n, 11) rows t, x, y, z, f_n, f_T, phi, x_d, y_d, z_d, f_d of the local station."""
        with self._lock:
            h = np.array(self.history, float) if self.history else np.zeros((0, 11))
        if seconds is not None and len(h):
            h = h[h[:, 0] >= h[-1, 0] - seconds]
        return h

    def reading(self) -> dict:
        """The local station's latest reading (tests, status)."""
        with self._lock:
            s = self.session
            if s is None or not s.samples:
                return {}
            last = s.samples[-1]
            return {"t": last.t, "x": last.x.copy(), "v": last.v.copy(), "f_n": last.f_n,
                    "f_T": last.f_T, "phi": last.phi}

    # ------------------------------------------------------------------ drawing (draw loop)
    def draw(self, row: dict, k: int) -> None:
        """Local stylus, local forces and trail (30 Hz); watching tabs' cameras (10 Hz)."""
        if k % FOLLOW_EVERY == 0 and self.roles:
            self._follow_cameras(row)
        active = self.active
        if not active:
            if self._drawn_active:
                for node in (self.stylus, self.arrow_fn, self.arrow_ft, self.trail):
                    node.visible = False
                self._drawn_active = False
            return
        self._drawn_active = True
        r = self.reading()
        if not r:
            return
        x = r["x"]  # the local stylus (it follows the gizmo within HANDLE_SMOOTHING)
        self.stylus.position = tuple(x)
        if not self.stylus.visible:
            self.stylus.visible = True
        opt = self.lab.scene.options
        s = 1.0 / max(opt.force_scale, 1e-9)
        n = self._normal(r["x"])
        self._arrow(self.arrow_fn, x, n * r["f_n"] * s)
        v = r["v"]
        vt = v - (v @ n) * n
        vtn = float(np.linalg.norm(vt))
        if vtn > 1e-6 and r["f_T"] > 0.0:
            self._arrow(self.arrow_ft, x, -vt / vtn * r["f_T"] * s)
        else:
            self._arrow(self.arrow_ft, x, np.zeros(3))
        if opt.show_trail:
            h = self.local_history(opt.trail_seconds)
            if len(h) > 1:
                self.trail.points = polyline_segments(h[:, 1:4], 300)
        if self.trail.visible != bool(opt.show_trail):
            self.trail.visible = bool(opt.show_trail)

    def _normal(self, x) -> np.ndarray:
        with self._lock:
            surf = self.session.surface if self.session is not None else None
        if surf is None:
            return np.array([0.0, 0.0, 1.0])
        gr = np.asarray(surf.gradient(np.asarray(x, float)), float)
        gn = float(np.linalg.norm(gr))
        return gr / gn if gn > 1e-12 else np.array([0.0, 0.0, 1.0])

    @staticmethod
    def _arrow(handle, origin, vec) -> None:
        visible = float(np.linalg.norm(vec)) > 1e-4
        if visible:
            handle.points = np.array([[origin, origin + vec]], np.float32)
        if handle.visible != visible:
            handle.visible = visible

    def update_status(self, row: dict) -> None:
        """The reading shown in the folder (5 Hz)."""
        if not self.active:
            text = "guide mode is off"
        else:
            r = self.reading()
            if not r:
                return
            depth = max(0.0, -r["phi"])
            text = (f"**local reading f = {r['f_n']:.3f} N** · friction {r['f_T']:.3f} N · "
                    f"depth {depth * 1e3:.2f} mm")
            if row and math.isfinite(row.get("f_r", math.nan)):
                e = math.dist(r["x"], (row["x"], row["y"], row["z"]))
                text += (f"  \nremote f_r = {row['f_r']:.3f} N (f_d = {row['f_d']:.3f} N) · "
                         f"|X_local − X_remote| = {e * 1e3:.2f} mm · delay {self.delay:g} s")
        s = self.session
        rec = s.recording if s is not None else []
        if s is not None and s.recording_on:
            rtext = f"● recording: {len(rec)} samples"
        elif len(rec) >= 2:
            span = rec[-1][0] - rec[0][0]
            rtext = f"recorded {len(rec)} samples ({span:.2f} s)"
        else:
            rtext = "no recording"
        if self.saved_demo is not None:
            rtext += f" · saved: {self.saved_demo[1].name}"
        if text != self._reading_text:
            self.reading_md.content = text
            self._reading_text = text
        if rtext != getattr(self, "_record_text", ""):
            self.record_md.content = rtext
            self._record_text = rtext

    # ------------------------------------------------------------------ plots
    def _make_plots(self) -> None:
        if self.plots:
            return
        gui = self.server.gui
        empty, t = np.zeros(2), np.array([0.0, 1e-3])
        axes = ({"space": 40}, {"scale": "y", "size": 60, "space": 18})
        scales = {"x": {"time": False}}

        def line(label, color, width=1.5, dash=None, scale=None):
            s = {"label": label, "stroke": color, "width": width, "points": {"show": False}}
            if dash:
                s["dash"] = dash
            if scale:
                s["scale"] = scale
            return s

        with self.plot_folder:
            self.plot_f = gui.add_uplot(
                (t, empty, empty, empty),
                ({"label": "t [s]"}, line("f local", "#a03cc8", 2.0),
                 line("f_d (received)", "#2ca02c", 1.2, (5, 4)), line("f_r remote", "#d62728")),
                title="local force vs remote f_r [N]", scales=scales, axes=axes, aspect=2.4)
            self.plot_p = gui.add_uplot(
                (t, empty, empty, empty, empty, empty, empty),
                ({"label": "t [s]"}, line("x local", "#d62728", 2.0),
                 line("y local", "#2ca02c", 2.0), line("z local", "#1f77b4", 2.0),
                 line("x remote", "#d62728", 1.0, (4, 3)),
                 line("y remote", "#2ca02c", 1.0, (4, 3)),
                 line("z remote", "#1f77b4", 1.0, (4, 3))),
                title="local (handle) vs remote tip [mm]", scales=scales, axes=axes,
                aspect=2.0)
            self.plot_err = gui.add_uplot(
                (t, empty, empty),
                ({"label": "t [s]"}, line("|X_local − X_remote| [mm]", "#1f77b4", 1.5, None,
                                          "mm"),
                 line("f_local − f_r [N]", "#d62728", 1.5, None, "N")),
                title="errors: position [mm] (left), force [N] (right)",
                scales={"x": {"time": False}, "mm": {}, "N": {}},
                axes=({"space": 40}, {"scale": "mm", "size": 50, "space": 18},
                      {"scale": "N", "side": 1, "size": 50, "space": 18,
                       "grid": {"show": False}}),
                aspect=2.4)
        self.plots = [self.plot_f, self.plot_p, self.plot_err]
        self.plot_note.visible = False

    def _remove_plots(self) -> None:
        plots, self.plots = self.plots, []
        for p in plots:
            p.remove()
        self.plot_note.visible = True

    def update_plots(self, w: dict) -> None:
        """The guide plots from the sim's log window and the local history (10 Hz)."""
        plots = self.plots
        if not plots or not self.active:
            return
        from app.gui import _decimate

        h = self.local_history()
        t = w["t"]
        if len(h) < 2 or len(t) < 2:
            return
        keep = t >= h[0, 0]
        if keep.sum() < 2:
            return
        sl = _decimate(int(keep.sum()))
        ts = np.ascontiguousarray(t[keep][sl])

        def remote(name, scale=1.0):
            return np.nan_to_num(np.ascontiguousarray(w[name][keep][sl]) * scale)

        loc = [np.interp(ts, h[:, 0], h[:, j]) for j in (1, 2, 3, 4)]
        xr, yr, zr = remote("x"), remote("y"), remote("z")
        f_r = remote("f_r")
        err = np.sqrt((loc[0] - xr) ** 2 + (loc[1] - yr) ** 2 + (loc[2] - zr) ** 2)
        try:
            self.plot_f.data = (ts, loc[3], remote("f_d"), f_r)
            self.plot_p.data = (ts, loc[0] * 1e3, loc[1] * 1e3, loc[2] * 1e3,
                                xr * 1e3, yr * 1e3, zr * 1e3)
            self.plot_err.data = (ts, err * 1e3, loc[3] - f_r)
        except Exception:  # removed by guide mode turning off meanwhile
            pass

    # ------------------------------------------------------------------ stopping
    def close(self) -> None:
        self._stop.set()
        self._worker.join(1.0)
        shutil.rmtree(self._demo_root, ignore_errors=True)


def copy_obj(obj: ObjectParams) -> ObjectParams:
    return dataclasses.replace(obj)


__all__ = ["LabGuide", "RATE", "ROLES"]
