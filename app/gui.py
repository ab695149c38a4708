"""The lab's control panel: status, plots, and the folders of controls.

Every control is server-global (one shared lab for every tab). A control's callback only
queues the change and returns; one worker thread (:class:`LabGui` ``_work``) builds the new
configuration with :func:`haptic_model.presets.apply_overrides`, hands it to
``SimThread.set_config`` and, when either refuses it (ValueError naming the key, the value and
the allowed range), shows the message as a notification and puts the control back: the running
simulation is untouched. Several updates of one control waiting in the queue (a slider being
dragged) collapse into one.

Exports (CSV of the run, headless run) run on their own worker so they never hold up a control.
"""

from __future__ import annotations

import copy
import math
import tempfile
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from viser import Icon

from haptic_model.config import SURFACE_KINDS
from haptic_model.presets import (
    apply_overrides,
    dumps_preset,
    load_preset,
    loads_preset,
    preset_names,
)

SPEEDS = {"0.1x": 0.1, "0.25x": 0.25, "0.5x": 0.5, "1x": 1.0, "2x": 2.0, "4x": 4.0,
          "8x": 8.0, "as fast as possible": math.inf}
PLOT_SECONDS = 8.0  # rolling window of the plots [s]
PLOT_POINTS = 600  # points per plotted series (decimated)

CSV_NAME = "haptic-lab-run.csv"
HEADLESS_NAME = "haptic-lab-headless.csv"


# ----------------------------------------------------------------------------- parameters


def _getter(path: str) -> Callable:
    section, name = path.split(".")

    def get(cfg):
        return getattr(getattr(cfg, section), name)

    return get


@dataclass
class Param:
    """One GUI control bound to a preset key.

    ``get`` reads the control's value from a LabConfig and ``put`` turns the control's value
    into the override value (default: identity on the key ``key``).
    """

    key: str
    label: str
    lo: float = 0.0
    hi: float = 1.0
    step: float = 0.01
    kind: str = "slider"  # "slider", "dropdown", "vector3"
    options: tuple = ()
    hint: str | None = None
    rearm: bool = False
    reset: bool = False
    get: Callable | None = None
    put: Callable | None = None

    def __post_init__(self):
        if self.get is None:
            self.get = _getter(self.key)
        if self.put is None:
            self.put = (lambda v: list(v)) if self.kind == "vector3" else (lambda v: v)

    def value_of(self, cfg) -> Any:
        v = self.get(cfg)
        if self.kind == "slider":
            return float(v)
        if self.kind == "vector3":
            return tuple(float(x) for x in v)
        return v


def _kd_get(cfg):
    return float(cfg.controller.K_d[0])


FOLDERS: list[tuple[str, bool, list[Param]]] = [
    ("Time base generator", True, [
        Param("tbg.t_b", "t_b [s]", 0.05, 5.0, 0.05, rearm=True,
              hint="convergence time of the TBG; changing it re-arms the TBG now"),
        Param("tbg.alpha0", "α₀ [-]", 0.5, 3.0, 0.01, rearm=True,
              hint="alpha0 = 1 + epsilon (the paper: 0 < epsilon << 1)"),
        Param("tbg.delta", "δ [-]", 0.001, 0.5, 0.001, rearm=True,
              hint="0 < delta << 1 keeps alpha(t) well posed"),
        Param("tbg.alpha_after", "α after t_b [1/s]", 0.0, 100.0, 0.5, rearm=True,
              hint="constant gain used from t0 + t_b on"),
    ]),
    ("Gains", False, [
        Param("controller.K_d", "K_d [N m s/rad]", 0.01, 1.0, 0.01, get=_kd_get,
              put=lambda v: [v, v, v], hint="diagonal of K_d (all three joints)"),
        Param("controller.kappa", "κ [1/s]", 1.0, 200.0, 1.0, hint="decay of S_d and S_dF"),
        Param("controller.gamma_p", "γ_p [m/s]", 0.0, 0.5, 0.005,
              hint="position integral gain (eqs. 17, 22)"),
        Param("controller.gamma_f", "γ_f [-]", 0.0, 5.0, 0.05,
              hint="force integral gain (eq. 23)"),
        Param("controller.beta", "β [-]", 0.0, 5.0, 0.01, hint="force manifold gain (eq. 20)"),
        Param("controller.eta", "η [1/s]", 0.0, 100.0, 0.5, hint="force integral feedback"),
        Param("controller.gamma_2", "γ₂ [N]", 0.0, 0.5, 0.005,
              hint="force sliding gain (eq. 19)"),
        Param("controller.mu", "μ tanh slope [-]", 1.0, 2000.0, 1.0,
              hint="slope of tanh(mu s) when sign = tanh"),
        Param("controller.sign", "sign", kind="dropdown", options=("tanh", "sgn"),
              hint="tanh (smooth) or sgn (signum) for every sgn(.)"),
    ]),
    ("Object", True, [
        Param("object.m", "m object [kg]", 0.01, 2.0, 0.01, hint="object mass of eq. 5"),
        Param("object.b", "b damping [N s/m]", 0.0, 200.0, 1.0),
        Param("object.k", "k stiffness [N/m]", 50.0, 20000.0, 50.0),
        Param("object.mu", "friction μ [-]", 0.0, 1.0, 0.01,
              hint="friction coefficient s/P_m of eq. 12 (0 = frictionless)"),
        Param("object.texture", "texture", kind="dropdown", options=("none", "time", "spatial"),
              hint="none, time (eq. 14) or spatial (period in metres)"),
        Param("object.texture_amp", "texture amp [N]", 0.0, 2.0, 0.01),
        Param("object.texture_freq", "texture freq [Hz]", 0.0, 100.0, 0.5),
        Param("object.texture_period", "spatial period [m]", 0.001, 0.1, 0.001),
        Param("surface.kind", "surface kind", kind="dropdown", options=SURFACE_KINDS,
              reset=True, hint="changing the surface restarts the run"),
        Param("surface.size", "surface size [m]", 0.05, 0.4, 0.01,
              hint="side of the displayed plane / wavy patch"),
        Param("surface.radius", "sphere radius [m]", 0.02, 0.12, 0.005, reset=True),
        Param("surface.amplitude", "wave amplitude [m]", 0.0, 0.02, 0.0005),
        Param("surface.wavelength_x", "wavelength x [m]", 0.01, 0.2, 0.005),
    ]),
    ("Trajectory", False, [
        Param("trajectory.r", "r radius [m]", 0.0, 0.08, 0.001),
        Param("trajectory.omega", "ω [rad/s]", 0.0, 6.0, 0.01),
        Param("trajectory.z2", "z₂ amplitude [m]", 0.0, 0.03, 0.001),
        Param("trajectory.omega2", "ω₂ [rad/s]", 0.0, 30.0, 0.1),
        Param("trajectory.f1", "f₁ mean force [N]", -2.0, 10.0, 0.1),
        Param("trajectory.f2", "f₂ force ampl. [N]", 0.0, 5.0, 0.1),
        Param("trajectory.omega3", "ω₃ [rad/s]", 0.0, 30.0, 0.1),
        Param("trajectory.h", "h centre x [m]", 0.05, 0.25, 0.005),
        Param("trajectory.k", "k centre y [m]", -0.1, 0.1, 0.005),
        Param("trajectory.z1", "z₁ height [m]", -0.2, 0.05, 0.001),
        Param("trajectory.initial_offset", "initial offset [m]", -0.05, 0.05, 0.001,
              kind="vector3", hint="start of the tip relative to X_d(0); used at Reset"),
    ]),
    ("Model mismatch", False, [
        Param("controller.jacobian_error", "Ĵ link error [-]", -0.3, 0.3, 0.01,
              hint="relative error of the link lengths in the controller's Jacobian estimate"),
    ]),
]


@dataclass
class _Job:
    kind: str
    param: Param | None = None
    handle: Any = None
    client: Any = None
    payload: Any = None
    posted: float = field(default_factory=time.perf_counter)


def _notify(server, client, title: str, body: str, color: str = "red",
            seconds: float | None = 8.0, loading: bool = False):
    """A notification to the client that acted (or every client when set from Python)."""
    targets = [client] if client is not None else list(server.get_clients().values())
    handles = []
    for c in targets:
        try:
            handles.append(c.add_notification(title, body, color=color, loading=loading,
                                              auto_close_seconds=seconds))
        except Exception:  # a tab that just closed
            pass
    return handles


def _length(e: float) -> str:
    return f"{e * 1e3:.3f} mm" if e >= 1e-3 else f"{e * 1e6:.3f} µm"


def _decimate(n: int, points: int = PLOT_POINTS) -> slice:
    return slice(None, None, max(1, int(math.ceil(n / points))))


# ----------------------------------------------------------------------------- the panel


class LabGui:
    """Builds the control panel of ``lab`` (an :class:`app.server.Lab`) and keeps it live."""

    def __init__(self, lab):
        self.lab = lab
        self.server = lab.server
        self.sim = lab.sim
        self.cfg = copy.deepcopy(self.sim.config)  # the last accepted configuration
        self.params: list[tuple[Param, Any]] = []
        self.last_error = ""
        self.refused = 0
        self.accepted = 0
        self.latencies: deque = deque(maxlen=200)  # (posted -> handed over) [s]
        self._quiet = threading.local()
        self._queue: deque[_Job] = deque()
        self._cv = threading.Condition()
        self._closing = False
        self._busy = False
        self._exports = ThreadPoolExecutor(max_workers=2, thread_name_prefix="haptic-lab-export")
        self._status_text = ""
        self._playing_shown = None
        gui = self.server.gui
        gui.configure_theme(control_width="large", show_share_button=False,
                            dark_mode=False, show_logo=False)
        gui.set_panel_label("haptic-lab · PHANToM 1.0A")
        self._build_status(gui)
        self._build_run(gui)
        self._build_plots(gui)
        self._build_guide(gui)
        self._build_preset(gui)
        for title, expanded, params in FOLDERS:
            with gui.add_folder(title, expand_by_default=expanded):
                for p in params:
                    self._add_param(gui, p)
        self._build_display(gui)
        self._build_export(gui)
        self._worker = threading.Thread(target=self._work, name="haptic-lab-gui", daemon=True)
        self._worker.start()

    # ------------------------------------------------------------------ building
    def _build_status(self, gui) -> None:
        with gui.add_folder("Status"):
            self.status_md = gui.add_markdown("starting…")

    def _build_run(self, gui) -> None:
        with gui.add_folder("Run"):
            self.play_button = gui.add_button("Pause", icon=Icon.PLAYER_PAUSE,
                                              hint="play / pause the simulation")
            self.play_button.on_click(self._on_play)
            step = gui.add_button("Step 1 ms", icon=Icon.PLAYER_TRACK_NEXT,
                                  hint="pause and advance one control step")
            step.on_click(lambda _: self.sim.step_once(1))
            reset = gui.add_button("Reset", icon=Icon.REFRESH,
                                   hint="back to t = 0 (the log is cleared)")
            reset.on_click(lambda _: self.sim.reset())
            rearm = gui.add_button("Re-arm TBG", hint="restart the time base generator now")
            rearm.on_click(lambda _: self.sim.rearm())
            speed = self.sim.status()["speed"]
            initial = next((k for k, v in SPEEDS.items() if v == speed), "1x")
            self.speed = gui.add_dropdown("speed", tuple(SPEEDS), initial_value=initial,
                                          hint="simulated seconds per wall second")
            self.speed.on_update(lambda _: self.sim.set_speed(SPEEDS[self.speed.value]))

    def _build_plots(self, gui) -> None:
        band = {"label": "t_b window", "scale": "tb", "stroke": "rgba(255,150,0,0.35)",
                "fill": "rgba(255,150,0,0.12)", "width": 0.5, "points": {"show": False}}
        scales = {"x": {"time": False}, "tb": {"auto": False, "range": (0.0, 1.0)}}
        axes = ({"space": 40}, {"scale": "y", "size": 60, "space": 18})
        empty = np.zeros(2)
        t = np.array([0.0, 1e-3])

        def line(label, color, width=1.5):
            return {"label": label, "stroke": color, "width": width, "points": {"show": False}}

        with gui.add_folder("Plots"):
            self.plot_e = gui.add_uplot(
                (t, empty, empty, empty, empty),
                ({"label": "t [s]"}, line("e_x", "#d62728"), line("e_y", "#2ca02c"),
                 line("e_z", "#1f77b4"), band),
                title="Cartesian error e = x − x_d [µm]", scales=scales, axes=axes, aspect=2.0)
            self.plot_ef = gui.add_uplot(
                (t, empty, empty),
                ({"label": "t [s]"}, line("e_f", "#9467bd"), band),
                title="force error e_f = f_r − f_d [mN]", scales=scales, axes=axes, aspect=2.4)
            self.plot_f = gui.add_uplot(
                (t, empty, empty, empty),
                ({"label": "t [s]"}, line("f_r", "#d62728"),
                 dict(line("f_d", "#2ca02c", 1.5), dash=(5, 4)), band),
                title="contact force f_r and desired f_d [N]", scales=scales, axes=axes,
                aspect=2.4)
        self.plot_updates = 0

    def _build_guide(self, gui) -> None:
        """The "Guide" folder (a person drives the local station with a draggable handle,
        haptic_model.guide), between the plots and the presets: :mod:`app.guide`."""
        from app.guide import LabGuide

        self.guide = LabGuide(self, gui)

    def _build_preset(self, gui) -> None:
        names = preset_names()
        initial = self.cfg.name if self.cfg.name in names else names[0]
        with gui.add_folder("Preset", expand_by_default=False):
            self.preset = gui.add_dropdown("preset", tuple(names), initial_value=initial)
            load = self.load_button = gui.add_button(
                "Load preset", hint="load the chosen preset and restart")
            load.on_click(lambda ev: self._post(_Job("preset", client=ev.client,
                                                     payload=self.preset.value)))
            upload = gui.add_upload_button("Open preset file…", mime_type=".toml,text/plain",
                                           hint="load a .toml preset from your computer")
            upload.on_upload(lambda ev: self._post(_Job("preset_text", client=ev.client,
                                                        payload=upload.value)))
            save = gui.add_button("Save preset", icon=Icon.DEVICE_FLOPPY,
                                  hint="download the current settings as .toml")
            save.on_click(lambda ev: self._exports.submit(self._save_preset, ev.client))

    def _add_param(self, gui, p: Param) -> None:
        v = p.value_of(self.cfg)
        if p.kind == "slider":
            lo, hi = min(p.lo, v), max(p.hi, v)
            h = gui.add_slider(p.label, min=lo, max=hi, step=p.step, initial_value=v,
                               hint=p.hint)
        elif p.kind == "dropdown":
            opts = tuple(p.options) if v in p.options else tuple(p.options) + (v,)
            h = gui.add_dropdown(p.label, opts, initial_value=v, hint=p.hint)
        elif p.kind == "vector3":
            h = gui.add_vector3(p.label, v, min=(p.lo,) * 3, max=(p.hi,) * 3, step=p.step,
                                hint=p.hint)
        else:  # pragma: no cover
            raise ValueError(p.kind)
        h.on_update(lambda ev, p=p, h=h: self._on_param(p, h, ev))
        self.params.append((p, h))

    def _build_display(self, gui) -> None:
        opt = self.lab.scene.options
        with gui.add_folder("Display", expand_by_default=False):
            for attr, label in (("show_fr", "contact force f_r"), ("show_fd", "desired force f_d"),
                                ("show_fT", "friction f_T"), ("show_trail", "stylus trail"),
                                ("show_path", "desired path")):
                cb = gui.add_checkbox(label, getattr(opt, attr))
                cb.on_update(lambda _, a=attr, c=cb: setattr(opt, a, bool(c.value)))
            self.force_scale = gui.add_slider("force scale [N/m]", min=10.0, max=1000.0,
                                              step=10.0, initial_value=opt.force_scale,
                                              hint="newtons per metre of arrow")
            self.scale_md = gui.add_markdown(self._scale_text(opt.force_scale))

            def on_scale(_):
                opt.force_scale = float(self.force_scale.value)
                self.scale_md.content = self._scale_text(opt.force_scale)

            self.force_scale.on_update(on_scale)
            trail = gui.add_slider("trail [s]", min=0.5, max=10.0, step=0.5,
                                   initial_value=opt.trail_seconds)
            trail.on_update(lambda _: setattr(opt, "trail_seconds", float(trail.value)))
            dent = gui.add_slider("dent exaggeration [×]", min=1.0, max=20.0, step=1.0,
                                  initial_value=opt.deform_gain,
                                  hint="scales the displayed deformation (phase c) only")
            dent.on_update(lambda _: setattr(opt, "deform_gain", float(dent.value)))
            gui.add_markdown("arrows: <span style='color:#dc2828'>■ f_r</span> "
                             "<span style='color:#28aa3c'>■ f_d</span> "
                             "<span style='color:#f0a014'>■ f_T</span> · "
                             "<span style='color:#1e5adc'>— trail</span> "
                             "<span style='color:#3ca050'>— desired path</span>")

    @staticmethod
    def _scale_text(scale: float) -> str:
        return f"force scale: **{scale:g} N per metre** (1 cm of arrow = {scale / 100:g} N)"

    def _build_export(self, gui) -> None:
        with gui.add_folder("Export"):
            self.span_md = gui.add_markdown("")
            csv = gui.add_button("Download CSV", icon=Icon.DOWNLOAD,
                                 hint="the run since the last reset (+ .toml)")
            csv.on_click(lambda ev: self._exports.submit(self._download_csv, ev.client))
            headless = gui.add_button(
                "Run headless and download",
                hint="simulate the current settings for the preset's duration at full speed")
            headless.on_click(lambda ev: self._exports.submit(self._run_headless, ev.client))

    # ------------------------------------------------------------------ callbacks (cheap)
    def _is_quiet(self) -> bool:
        return getattr(self._quiet, "on", False)

    def _set_quietly(self, handle, value) -> None:
        self._quiet.on = True
        try:
            handle.value = value
        finally:
            self._quiet.on = False

    def _on_param(self, p: Param, handle, event) -> None:
        if self._is_quiet():
            return
        self._post(_Job("param", param=p, handle=handle, client=event.client))

    def _on_play(self, _event) -> None:
        if self.sim.status()["playing"]:
            self.sim.pause()
        else:
            self.sim.play()

    def _post(self, job: _Job) -> None:
        with self._cv:
            self._queue.append(job)
            self._cv.notify()

    # ------------------------------------------------------------------ the worker
    def _work(self) -> None:
        while True:
            with self._cv:
                while not self._queue and not self._closing:
                    self._cv.wait(0.25)
                if self._closing:
                    return
                job = self._queue.popleft()
                if job.kind in ("param", "call") and job.handle is not None and any(
                        j.kind == job.kind and j.handle is job.handle for j in self._queue):
                    continue  # a newer update of the same control is waiting
                self._busy = True
            try:
                if job.kind == "param":
                    self._apply_param(job)
                elif job.kind in ("preset", "preset_text"):
                    self._apply_preset(job)
                elif job.kind == "call":  # a job of the Guide folder (app.guide)
                    job.payload(job)
            except Exception:  # never let the worker die
                self.last_error = traceback.format_exc(limit=3)
            finally:
                self._busy = False

    def _apply_param(self, job: _Job) -> None:
        p, h = job.param, job.handle
        value = h.value  # the newest value of the control
        if p.value_of(self.cfg) == (tuple(value) if p.kind == "vector3" else value):
            return
        try:
            new = apply_overrides(self.cfg, [(p.key, p.put(value))])
            self.sim.set_config(new, rearm=p.rearm, reset=p.reset)
        except Exception as exc:  # ValueError from the presets/engine, anything else too
            self._refuse(p, h, job.client, exc)
            return
        old, self.cfg = self.cfg, new
        self.accepted += 1
        self.latencies.append(time.perf_counter() - job.posted)
        self._scene_follow(old, new)
        self.guide.config_changed(old, new)

    def _refuse(self, p: Param, h, client, exc: Exception) -> None:
        msg = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
        self.last_error = f"{p.label}: {msg}"
        self.refused += 1
        self._set_quietly(h, p.value_of(self.cfg))
        _notify(self.server, client, f"{p.label} not applied", msg)

    def _apply_preset(self, job: _Job) -> None:
        try:
            if job.kind == "preset":
                cfg = load_preset(job.payload)
            else:
                cfg = loads_preset(job.payload.content.decode("utf-8"))
            self.sim.set_config(cfg, reset=True)
        except Exception as exc:
            msg = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
            self.last_error = f"preset: {msg}"
            self.refused += 1
            _notify(self.server, job.client, "Preset not loaded", msg)
            return
        old, self.cfg = self.cfg, cfg
        self.accepted += 1
        self._sync_controls()
        self._scene_follow(old, cfg, force=True)
        self.guide.config_replaced()
        _notify(self.server, job.client, "Preset loaded",
                f"{cfg.name}: {cfg.description}", color="blue", seconds=4.0)

    def _scene_follow(self, old, new, force: bool = False) -> None:
        """Rebuild what the scene draws from the config (surface mesh, planned path)."""
        if force or old.surface != new.surface or old.trajectory != new.trajectory \
                or old.sim != new.sim or old.guided != new.guided:
            self.lab.scene.set_config(new, surface_changed=force or old.surface != new.surface)

    def _sync_controls(self) -> None:
        """Show the values of self.cfg in every control (without firing their callbacks)."""
        for p, h in self.params:
            v = p.value_of(self.cfg)
            if p.kind == "slider":
                if v < h.min:
                    h.min = v
                if v > h.max:
                    h.max = v
            elif p.kind == "dropdown" and v not in h.options:
                h.options = tuple(h.options) + (v,)
            self._set_quietly(h, v)

    def wait_idle(self, timeout: float = 5.0) -> bool:
        """Block until every queued change has been handed to the simulation (tests)."""
        end = time.perf_counter() + timeout
        while time.perf_counter() < end:
            with self._cv:
                if not self._queue and not self._busy:
                    break
            time.sleep(0.002)
        return self.sim.wait_idle(max(0.0, end - time.perf_counter()))

    # ------------------------------------------------------------------ exports (worker)
    def _send(self, client, name: str, data: bytes) -> None:
        if client is not None:
            client.send_file_download(name, data, save_immediately=True)
        else:
            self.server.send_file_download(name, data, save_immediately=True)

    def _save_preset(self, client) -> None:
        text = dumps_preset(self.cfg)
        name = (self.cfg.name or "haptic-lab").replace("/", "_") + ".toml"
        self._send(client, name, text.encode("utf-8"))

    def _send_run(self, client, run, name: str) -> None:
        """Send a run as two downloads: the CSV and the preset .toml that reproduces it."""
        with tempfile.TemporaryDirectory(prefix="haptic-lab-") as tmp:
            path = run.to_csv(Path(tmp) / name)
            csv_bytes = path.read_bytes()
            toml_bytes = path.with_suffix(".toml").read_bytes()
        self._send(client, name, csv_bytes)
        self._send(client, Path(name).with_suffix(".toml").name, toml_bytes)

    def _download_csv(self, client) -> None:
        note = _notify(self.server, client, "Preparing CSV…", "writing the run since the reset",
                       color="blue", seconds=None, loading=True)
        try:
            run = self.sim.run_since_reset()
            if len(run) == 0:
                raise ValueError("nothing to export yet: the run has no rows (press Play)")
            self._send_run(client, run, CSV_NAME)
            a, b = run.meta.get("span", (0.0, 0.0))
            dropped = run.meta.get("rows_dropped", 0)
            extra = f"; the first {dropped} rows fell out of the ring buffer" if dropped else ""
            _notify(self.server, client, "CSV ready",
                    f"{len(run)} rows, t = {a:.3f} … {b:.3f} s{extra}", color="green",
                    seconds=5.0)
        except Exception as exc:
            _notify(self.server, client, "CSV not written", str(exc))
        finally:
            for n in note:
                n.remove()

    def _run_headless(self, client) -> None:
        from haptic_model.simulation import simulate

        cfg = copy.deepcopy(self.cfg)
        note = _notify(self.server, client, "Running headless…",
                       f"{cfg.name}: {cfg.sim.duration:g} s at full speed", color="blue",
                       seconds=None, loading=True)
        try:
            t = time.perf_counter()
            run = simulate(cfg, duration=cfg.sim.duration)
            wall = time.perf_counter() - t
            self._send_run(client, run, HEADLESS_NAME)
            tail = f" — DIVERGED: {run.diverged}" if run.diverged else ""
            _notify(self.server, client, "Headless run ready",
                    f"{len(run)} rows, {cfg.sim.duration:g} s simulated in {wall:.2f} s{tail}",
                    color="orange" if run.diverged else "green", seconds=6.0)
        except Exception as exc:
            _notify(self.server, client, "Headless run failed", str(exc))
        finally:
            for n in note:
                n.remove()

    # ------------------------------------------------------------------ live updates
    def update_plots(self, w: dict) -> None:
        """Rolling plots from a log window (called by the drawing loop at ~10 Hz)."""
        t = w["t"]
        if len(t) < 2:
            return
        sl = _decimate(len(t))
        ts = np.ascontiguousarray(t[sl])
        t0, tb = self._tbg_t0(), self.cfg.tbg.t_b
        band = ((ts >= t0) & (ts <= t0 + tb)).astype(np.float64)

        def col(name, scale=1.0):
            return np.nan_to_num(np.ascontiguousarray(w[name][sl]) * scale, nan=0.0)

        self.plot_e.data = (ts, col("e_x", 1e6), col("e_y", 1e6), col("e_z", 1e6), band)
        self.plot_ef.data = (ts, col("e_f", 1e3), band)
        self.plot_f.data = (ts, col("f_r"), col("f_d"), band)
        self.plot_updates += 1

    def _tbg_t0(self) -> float:
        """Start t0 of the current TBG window [s]."""
        return float(self.sim.status()["t0"])

    def update_status(self, st: dict, row: dict) -> None:
        """Status text and the play button label (called by the drawing loop at ~5 Hz)."""
        phase = st.get("phase", "?")
        names = {"a": "free motion", "b": "collision", "c": "deformation"}
        speed = st["speed"]
        target = "as fast as possible" if speed == math.inf else f"target {speed:g}×"
        lines = [
            f"**t = {st['t']:.3f} s** · phase **{phase}** ({names.get(phase, '')}) · "
            f"**{st['rtf']:.2f}×** real time ({target})",
        ]
        if row and "f_r" in row and math.isfinite(row.get("f_r", math.nan)):
            e = math.sqrt(row["e_x"] ** 2 + row["e_y"] ** 2 + row["e_z"] ** 2)
            lines.append(f"|e| = {_length(e)} · f_r = {row['f_r']:.3f} N · "
                         f"f_d = {row['f_d']:.3f} N · α = {row['alpha']:.2f}")
        t0 = self._tbg_t0()
        lines.append(f"TBG: t0 = {t0:.3f} s, window until {t0 + self.cfg.tbg.t_b:.3f} s")
        if st.get("lagging"):
            lines.append("**⚠ cannot keep up** with the requested speed")
        if st.get("diverged"):
            lines.append(f"**⏸ paused: diverged** — {st['diverged']} (Play restarts)")
        if st.get("error"):
            err = st["error"].strip().splitlines()[-1] if st["error"].strip() else ""
            lines.append(f"**⏸ paused: error** — `{err}`")
        if not st.get("playing") and not st.get("diverged") and not st.get("error"):
            lines.append("⏸ paused")
        if self.last_error:
            lines.append(f"<small>last refused change: {self.last_error}</small>")
        text = "  \n".join(lines)
        if text != self._status_text:
            self.status_md.content = text
            self._status_text = text
        playing = bool(st.get("playing"))
        if playing != self._playing_shown:
            self.play_button.label = "Pause" if playing else "Play"
            self.play_button.icon = Icon.PLAYER_PAUSE if playing else Icon.PLAYER_PLAY
            self._playing_shown = playing
        a, b = st.get("span", (0.0, st["t"]))
        cap = st["window"]
        rows = int(round((b - a) / self.cfg.sim.dt))
        span = (f"The log holds **t = {a:.2f} … {b:.2f} s** ({rows} rows; a ring buffer of "
                f"the last {cap:g} s since the reset).")
        if span != getattr(self, "_span_text", ""):
            self.span_md.content = span
            self._span_text = span

    def close(self) -> None:
        with self._cv:
            self._closing = True
            self._cv.notify_all()
        self._worker.join(1.0)
        self.guide.close()
        self._exports.shutdown(wait=False, cancel_futures=True)
