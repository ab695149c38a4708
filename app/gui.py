"""The lab's control panel: status, run controls, plots and the folders of parameters.

Every control is server-global (one shared lab for every tab). A control's callback only
posts a job (:mod:`app.jobs`) and returns; the panel's one job worker builds the new
configuration with :func:`haptic_model.presets.apply_overrides`, hands it to
``SimThread.set_config`` and, when either refuses it (ValueError naming the key, the value and
the allowed range), shows the message as a notification and puts the control back: the running
simulation is untouched. Several updates of one control waiting in the queue (a slider being
dragged) collapse into one.

The other folders (Guide: :mod:`app.guide_panel`; Preset and Export:
:mod:`app.files_panel`) use only the public methods of :class:`LabGui` listed under "the
panel's interface"; this module does not import the guide (``app.server.Lab`` composes them).
"""

from __future__ import annotations

import copy
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from viser import Icon

from haptic_model.config import SURFACE_KINDS
from haptic_model.presets import apply_overrides

from .files_panel import FilesPanel
from .jobs import Debounce, Job, JobQueue, Quiet, decimate, error_text, notify
from .scene import C_FD, C_FR, C_FT, C_LOCAL, C_PATH, C_TRAIL, C_XD

SPEEDS = {
    "0.1x": 0.1,
    "0.25x": 0.25,
    "0.5x": 0.5,
    "1x": 1.0,
    "2x": 2.0,
    "4x": 4.0,
    "8x": 8.0,
    "as fast as possible": math.inf,
}
PLOT_SECONDS = 8.0  # rolling window of the plots [s]
E_FLOOR = 1e-6  # smallest |e| drawn on the log axis [µm] (log(0) has no place on it)
LATEST_EVERY = 3  # plot updates per refresh of the "latest" values under the plots
TYPE_DELAY = 0.6  # a typed number is read once its box has been still this long [s]

# The colour key of the 3-D view: (what, kind, RGB of app.scene).
COLOUR_KEY = (
    ("f_r contact force", "arrow", C_FR),
    ("f_d desired force", "arrow", C_FD),
    ("f_T friction", "arrow", C_FT),
    ("x_d desired point", "ball", C_XD),
    ("trail of the stylus", "line", C_TRAIL),
    ("desired path", "line", C_PATH),
    ("local station (guided)", "ball", C_LOCAL),
)

# Page style the panel adds (a <style> in an HTML element): the slider's own number box is
# hidden, because the browser's number box turns "1e9" into 19 before the server sees it (each
# parameter has a text box read on the server instead); a plot's legend values show only while
# the cursor is on the plot (uPlot shows "--" otherwise; the latest values are written under it).
PAGE_STYLE = (
    "<style>"
    ".mantine-Slider-root + .mantine-NumberInput-root { display: none !important; }"
    ".uplot:not(:hover) .u-legend .u-value { display: none; }"
    "</style>"
)


def _hex(rgb) -> str:
    return "#{:02x}{:02x}{:02x}".format(*(int(c) for c in rgb))


def colour_key_html() -> str:
    """The colour key of the 3-D view (HTML: a swatch per arrow, marker and line)."""
    shapes = {
        "arrow": "width:1.4em;height:0.35em",
        "ball": "width:0.7em;height:0.7em;border-radius:50%",
        "line": "width:1.4em;height:0.18em",
    }
    items = [
        f"<span style='white-space:nowrap;margin-right:0.8em'>"
        f"<span data-key='{what.split()[0]}' data-colour='{_hex(rgb)}' style='display:"
        f"inline-block;vertical-align:middle;{shapes[kind]};background:{_hex(rgb)}'>"
        f"</span> {what}</span>"
        for what, kind, rgb in COLOUR_KEY
    ]
    return (
        "<div style='font-size:0.8em;line-height:1.7em'><b>3-D view:</b> "
        + " ".join(items)
        + "</div>"
    )


def format_value(v: float) -> str:
    """A parameter's value as its text box shows it (up to 10 significant digits)."""
    return f"{float(v):.10g}"


def parse_number(label: str, text: str) -> float:
    """The number typed in a parameter's text box (Python's float syntax: ``2e-3``, ``1e9``);
    ValueError naming the parameter otherwise."""
    try:
        v = float(str(text).strip())
    except ValueError:
        raise ValueError(
            f"{label} = {str(text)[:40]!r} is not a number (type e.g. 0.5, 2e-3 or 1e3)"
        ) from None
    if not math.isfinite(v):
        raise ValueError(f"{label} = {text!r} is not allowed: a finite number")
    return v


def format_vector(v) -> str:
    """A vector parameter's value as its text box shows it: ``x, y, z`` (each as
    :func:`format_value`)."""
    return ", ".join(format_value(float(x) + 0.0) for x in v)  # + 0.0: no "-0"


def parse_vector(label: str, text: str, n: int = 3) -> tuple[float, ...]:
    """The ``n`` numbers typed in a vector parameter's text box, separated by commas (each
    read as :func:`parse_number` reads one: ``1e-2, 0, 0`` is (0.01, 0, 0); enclosing
    brackets are allowed); ValueError naming the parameter, the value and what is allowed
    otherwise."""
    raw = str(text)
    shown = raw if len(raw) <= 60 else raw[:57] + "..."
    allowed = f"{n} finite numbers separated by commas, e.g. 1e-2, 0, 0"
    body = raw.strip()
    if body[:1] + body[-1:] in ("()", "[]"):
        body = body[1:-1]
    parts = [c.strip() for c in body.split(",")]
    names = list("xyz") if n == 3 else [f"#{i + 1}" for i in range(n)]
    out = []
    for k, c in enumerate(parts):
        what = f"{names[k]} = {c[:20]!r}" if len(parts) == n else repr(c[:20])
        try:
            v = float(c)
        except ValueError:
            why = "nothing typed" if raw.strip() == "" else f"{what} is not a number"
            raise ValueError(f"{label} = {shown!r} is not allowed ({why}): {allowed}") from None
        if not math.isfinite(v):
            raise ValueError(
                f"{label} = {shown!r} is not allowed ({what} is not finite): {allowed}"
            )
        out.append(v)
    if len(out) != n:
        raise ValueError(f"{label} = {shown!r} is not allowed ({len(out)} numbers): {allowed}")
    return tuple(out)


def tbg_law(
    t: np.ndarray, t0: np.ndarray, e0: np.ndarray, t_b: float, alpha0: float, delta: float
) -> np.ndarray:
    """The TBG law |e(t)| = |e(t0)| ((1 - xi + delta)/(1 + delta))^alpha0 (eq. 30, with the
    quintic xi of eq. 28) on t0 <= t <= t0 + t_b; NaN elsewhere."""
    s = (t - t0) / t_b
    inside = (s >= 0.0) & (s <= 1.0 + 1e-12)
    s = np.clip(s, 0.0, 1.0)
    xi = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    law = e0 * ((1.0 - xi + delta) / (1.0 + delta)) ** alpha0
    return np.where(inside, law, np.nan)


def _decade_range(lo: float, hi: float) -> tuple[float, float]:
    """Whole decades around [lo, hi] (a log axis that changes only when a decade does)."""
    lo = max(lo, E_FLOOR)
    hi = max(hi, lo * 10)
    return 10.0 ** math.floor(math.log10(lo)), 10.0 ** math.ceil(math.log10(hi))


def _nice_range(hi: float) -> tuple[float, float]:
    """[0, a 1-2-5 step above hi] (a linear axis that changes only by those steps)."""
    if not hi > 0:
        return 0.0, 1.0
    d = 10.0 ** math.floor(math.log10(hi))
    return 0.0, next(m * d for m in (1, 2, 5, 10) if m * d >= hi)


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
    kind: str = "slider"  # "slider", "dropdown", "vector3" (a text box "x, y, z")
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
        assert self.get is not None  # set by __post_init__
        v = self.get(cfg)
        if self.kind == "slider":
            return float(v)
        if self.kind == "vector3":
            return tuple(float(x) for x in v)
        return v


def _kd_get(cfg):
    return float(cfg.controller.K_d[0])


FOLDERS: list[tuple[str, bool, list[Param]]] = [
    (
        "Time base generator",
        True,
        [
            Param(
                "tbg.t_b",
                "t_b [s]",
                0.05,
                5.0,
                0.05,
                rearm=True,
                hint="convergence time of the TBG; changing it re-arms the TBG now",
            ),
            Param(
                "tbg.alpha0",
                "α₀ [-]",
                1.001,
                3.0,
                0.001,
                rearm=True,
                hint="alpha0 = 1 + epsilon (the paper: 0 < epsilon << 1)",
            ),
            Param(
                "tbg.delta",
                "δ [-]",
                0.001,
                0.5,
                0.001,
                rearm=True,
                hint="0 < delta << 1 keeps alpha(t) well posed",
            ),
            Param(
                "tbg.alpha_after",
                "α after t_b [1/s]",
                0.0,
                100.0,
                0.5,
                rearm=True,
                hint="constant gain used from t0 + t_b on",
            ),
        ],
    ),
    (
        "Gains",
        False,
        [
            Param(
                "controller.K_d",
                "K_d [N m s/rad]",
                0.01,
                1.0,
                0.01,
                get=_kd_get,
                put=lambda v: [v, v, v],
                hint="diagonal of K_d (all three joints)",
            ),
            Param("controller.kappa", "κ [1/s]", 1.0, 200.0, 1.0, hint="decay of S_d and S_dF"),
            Param(
                "controller.gamma_p",
                "γ_p [m/s]",
                0.0,
                0.5,
                0.005,
                hint="position integral gain (eqs. 17, 22)",
            ),
            Param(
                "controller.gamma_f", "γ_f [-]", 0.0, 5.0, 0.05, hint="force integral gain (eq. 23)"
            ),
            Param("controller.beta", "β [-]", 0.0, 5.0, 0.01, hint="force manifold gain (eq. 20)"),
            Param("controller.eta", "η [1/s]", 0.0, 100.0, 0.5, hint="force integral feedback"),
            Param(
                "controller.gamma_2", "γ₂ [N]", 0.0, 0.5, 0.005, hint="force sliding gain (eq. 19)"
            ),
            Param(
                "controller.mu",
                "μ tanh slope [-]",
                1.0,
                2000.0,
                1.0,
                hint="slope of tanh(mu s) when sign = tanh",
            ),
            Param(
                "controller.law",
                "control law",
                kind="dropdown",
                options=("tbg", "constant_alpha", "hybrid", "impedance"),
                rearm=True,
                hint="the paper's TBG law, the same with a constant alpha, Raibert-Craig hybrid "
                "or Hogan impedance control; switching re-arms cleanly",
            ),
            Param(
                "controller.sign",
                "sign",
                kind="dropdown",
                options=("tanh", "sgn"),
                hint="tanh (smooth) or sgn (signum) for every sgn(.)",
            ),
        ],
    ),
    (
        "Object",
        True,
        [
            Param("object.m", "m object [kg]", 0.01, 2.0, 0.01, hint="object mass of eq. 5"),
            Param("object.b", "b damping [N s/m]", 0.0, 200.0, 1.0),
            Param("object.k", "k stiffness [N/m]", 50.0, 20000.0, 50.0),
            Param(
                "object.mu",
                "friction μ [-]",
                0.0,
                1.0,
                0.01,
                hint="friction coefficient s/P_m of eq. 12 (0 = frictionless)",
            ),
            Param(
                "object.texture",
                "texture",
                kind="dropdown",
                options=("none", "time", "spatial"),
                hint="none, time (eq. 14) or spatial (period in metres)",
            ),
            Param("object.texture_amp", "texture amp [N]", 0.0, 2.0, 0.01),
            Param("object.texture_freq", "texture freq [Hz]", 0.0, 100.0, 0.5),
            Param("object.texture_period", "spatial period [m]", 0.001, 0.1, 0.001),
            Param(
                "surface.kind",
                "surface kind",
                kind="dropdown",
                options=SURFACE_KINDS,
                reset=True,
                hint="changing the surface restarts the run",
            ),
            Param(
                "surface.size",
                "surface size [m]",
                0.05,
                0.4,
                0.01,
                hint="side of the displayed plane / wavy patch",
            ),
            Param("surface.radius", "sphere radius [m]", 0.02, 0.12, 0.005, reset=True),
            Param("surface.amplitude", "wave amplitude [m]", 0.0, 0.02, 0.0005),
            Param("surface.wavelength_x", "wavelength x [m]", 0.01, 0.2, 0.005),
        ],
    ),
    (
        "Trajectory",
        False,
        [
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
            Param(
                "trajectory.initial_offset",
                "initial offset [m]",
                kind="vector3",
                hint="start of the tip relative to X_d(0); used at Reset",
            ),
        ],
    ),
    (
        "Model mismatch",
        False,
        [
            Param(
                "controller.jacobian_error",
                "J estimate: link error [-]",
                -0.3,
                0.3,
                0.01,
                hint="relative error of the link lengths in the controller's Jacobian estimate",
            ),
        ],
    ),
]


def _length(e: float) -> str:
    return f"{e * 1e3:.3f} mm" if e >= 1e-3 else f"{e * 1e6:.3f} µm"


# ----------------------------------------------------------------------------- the panel


class LabGui:
    """Builds the lab's control panel and keeps it live.

    Args:
        server: the viser server.
        sim: the :class:`~app.simthread.SimThread` the controls command.
        scene: the :class:`~app.scene.LabScene` (its display options; it follows the config).

    Shared state: :attr:`cfg` (the last accepted configuration) and the counters
    ``accepted``, ``refused``, ``last_error`` and ``latencies`` belong to this class and are
    written under ``_lock``, by jobs on the job worker (and ``report_error`` from the export
    pool); ``cfg`` is replaced, never changed in place, so any thread may read it.
    """

    def __init__(self, server, sim, scene):
        self.server = server
        self.sim = sim
        self.scene = scene
        self._lock = threading.Lock()  # guards _cfg, accepted, refused, last_error, latencies
        self._cfg = copy.deepcopy(sim.config)
        self.params: list[tuple[Param, Any]] = []
        self.last_error = ""
        self.refused = 0
        self.accepted = 0
        self.latencies: deque = deque(maxlen=200)  # (posted -> handed over) [s]
        self.plot_updates = 0  # drawing loop only
        self._listeners: list[Callable] = []
        self._quiet = Quiet()
        self._jobs = JobQueue(on_error=self.report_error)
        self._exports = ThreadPoolExecutor(max_workers=2, thread_name_prefix="haptic-lab-export")
        self._status_text = ""  # drawing loop only
        self._playing_shown = None  # drawing loop only
        self.texts: dict[str, Any] = {}  # preset key -> its text box (sliders, vectors)
        self._typed = Debounce(TYPE_DELAY)
        self.e_log = True  # |e| plot on a log axis (the Plots folder's checkbox)
        self._e_range: tuple | None = None  # y range the |e| plot was given (drawing loop)
        self._e0_cache: dict[float, float] = {}  # TBG start t0 -> |e(t0)| [µm] (drawing loop)
        self.plot_data: dict[str, dict] = {}  # the last data sent to each plot, by series
        self.files = FilesPanel(server, sim, self)
        gui = server.gui
        gui.configure_theme(
            control_width="large", show_share_button=False, dark_mode=False, show_logo=False
        )
        gui.set_panel_label("haptic-lab · PHANToM 1.0A")
        self.page_style = gui.add_html(PAGE_STYLE)
        self._build_status(gui)
        self._build_run(gui)
        self._build_plots(gui)
        # the Guide folder (app.guide_panel, built by app.server.Lab) sits here
        self.guide_order = self._plots_folder.order + 0.5
        self.files.build_preset(gui)
        for title, expanded, params in FOLDERS:
            with gui.add_folder(title, expand_by_default=expanded):
                for p in params:
                    self._add_param(gui, p)
        self._build_display(gui)
        self.files.build_export(gui)

    # ------------------------------------------------------------------ the panel's interface
    # (for the Guide, Preset and Export folders; the job methods run on the job worker)
    @property
    def cfg(self):
        """The last accepted configuration (what the controls show)."""
        return self._cfg

    def post_call(self, fn: Callable[[Job], None], handle, event) -> None:
        """From a control's callback: run ``fn(job)`` on the job worker, unless the control
        is being set quietly (:meth:`set_quietly`). Jobs of one ``handle`` collapse."""
        if self._quiet.on:
            return
        self._jobs.post(Job(fn, handle=handle, client=getattr(event, "client", None)))

    def set_quietly(self, handle, value) -> None:
        """Show ``value`` in a control without its callback posting a job."""
        self._quiet.set(handle, value)

    def adopt(self, new, *, replaced: bool = False, announce: bool = True):
        """Job: ``new`` (already taken by ``sim.set_config``) is the accepted configuration.

        The scene follows it; with ``replaced`` (a preset or replay: the run restarted) every
        control shows its values. ``announce`` tells the listeners
        (:meth:`add_config_listener`). Returns the previous configuration.
        """
        with self._lock:
            old, self._cfg = self._cfg, new
        if replaced:
            self._sync_controls()
        self._scene_follow(old, new, force=replaced)
        if announce:
            for fn in self._listeners:
                fn(old, new, replaced)
        return old

    def note_accepted(self, posted: float | None = None) -> None:
        """Job: count one accepted change (``posted``: when its job was posted, for the
        latency figures)."""
        with self._lock:
            self.accepted += 1
            if posted is not None:
                self.latencies.append(time.perf_counter() - posted)

    def refuse(
        self, label: str, exc: Exception, client, handle=None, value=None, title: str | None = None
    ) -> None:
        """Job: a change was refused: remember and count it, put ``handle`` back to
        ``value`` (quietly) and tell the tab that acted (``title``, default "<label> not
        applied")."""
        msg = error_text(exc)
        with self._lock:
            self.last_error = f"{label}: {msg}"
            self.refused += 1
        if handle is not None:
            self.set_quietly(handle, value)
        notify(self.server, client, title or f"{label} not applied", msg)

    def report_error(self, text: str) -> None:
        """Any thread: show ``text`` as the last error (not counted as a refusal)."""
        with self._lock:
            self.last_error = text

    def show_speed(self, speed: float) -> None:
        """Show ``speed`` in the speed dropdown (the caller has set it on the sim)."""
        self.set_quietly(self.speed, next(k for k, v in SPEEDS.items() if v == speed))

    def submit_export(self, fn: Callable, client) -> Future:
        """Run ``fn(client)`` on the export pool (downloads, headless runs)."""
        return self._exports.submit(fn, client)

    def add_config_listener(self, fn: Callable) -> None:
        """``fn(old, new, replaced)`` runs on the job worker after each :meth:`adopt`."""
        self._listeners.append(fn)

    def wait_idle(self, timeout: float = 5.0) -> bool:
        """Block until every queued change has been handed to the simulation (tests)."""
        end = time.perf_counter() + timeout
        while self._typed.pending() and time.perf_counter() < end:
            time.sleep(0.01)  # typed numbers still waiting for the typing to stop
        if not self._jobs.wait_idle(max(0.0, end - time.perf_counter())):
            return False
        return self.sim.wait_idle(max(0.0, end - time.perf_counter()))

    # ------------------------------------------------------------------ building
    def _build_status(self, gui) -> None:
        with gui.add_folder("Status"):
            self.status_md = gui.add_markdown("starting…")
            self.colour_key = gui.add_html(colour_key_html())

    def _build_run(self, gui) -> None:
        with gui.add_folder("Run"):
            self.play_button = gui.add_button(
                "Pause", icon=Icon.PLAYER_PAUSE, hint="play / pause the simulation"
            )
            self.play_button.on_click(self._on_play)
            step = gui.add_button(
                "Step 1 ms", icon=Icon.PLAYER_TRACK_NEXT, hint="pause and advance one control step"
            )
            step.on_click(lambda _: self.sim.step_once(1))
            reset = gui.add_button(
                "Reset", icon=Icon.REFRESH, hint="back to t = 0 (the log is cleared)"
            )
            reset.on_click(lambda _: self.sim.reset())
            rearm = gui.add_button("Re-arm TBG", hint="restart the time base generator now")
            rearm.on_click(lambda _: self.sim.rearm())
            speed = self.sim.status()["speed"]
            initial = next((k for k, v in SPEEDS.items() if v == speed), "1x")
            self.speed = gui.add_dropdown(
                "speed",
                tuple(SPEEDS),
                initial_value=initial,
                hint="simulated seconds per wall second",
            )
            self.speed.on_update(lambda _: self.sim.set_speed(SPEEDS[self.speed.value]))

    def _build_plots(self, gui) -> None:
        empty = np.zeros(2)
        t = np.array([0.0, 1e-3])
        self._band = {
            "label": "t_b window",
            "scale": "tb",
            "stroke": "rgba(255,150,0,0.35)",
            "fill": "rgba(255,150,0,0.12)",
            "width": 0.5,
            "points": {"show": False},
        }

        def line(label, color, width=1.5, **kw):
            return {
                "label": label,
                "stroke": color,
                "width": width,
                "points": {"show": False},
                **kw,
            }

        def axes(ylabel):
            return (
                {"label": "t [s]", "labelSize": 18, "space": 40},
                {"scale": "y", "label": ylabel, "labelSize": 18, "size": 56, "space": 18},
            )

        def scales(y=None):
            out = {"x": {"time": False}, "tb": {"auto": False, "range": (0.0, 1.0)}}
            if y is not None:
                out["y"] = y
            return out

        self._axes_e = axes("|e| [µm]")
        self._scales = scales
        with gui.add_folder("Plots") as self._plots_folder:
            self.log_e = gui.add_checkbox(
                "log scale for |e|",
                self.e_log,
                hint="a log axis shows the TBG's convergence over every decade",
            )
            self.log_e.on_update(lambda _: self._set_e_log(bool(self.log_e.value)))
            self.plot_norm = gui.add_uplot(
                (t, empty + 1.0, empty + 1.0, empty),
                (
                    {"label": "t [s]"},
                    line("|e|", "#1f77b4", 1.8),
                    line("TBG law", "#ff7f0e", 1.5, dash=(6, 4)),
                    self._band,
                ),
                title="tracking error |e| = |x - x_d| and the TBG law",
                scales=self._e_scales(),
                axes=self._axes_e,
                aspect=1.8,
            )
            self.norm_md = gui.add_markdown("")
            self.plot_e = gui.add_uplot(
                (t, empty, empty, empty, empty),
                (
                    {"label": "t [s]"},
                    line("e_x", "#d62728"),
                    line("e_y", "#2ca02c"),
                    line("e_z", "#1f77b4"),
                    self._band,
                ),
                title="Cartesian error e = x - x_d",
                scales=scales(),
                axes=axes("e [µm]"),
                aspect=2.0,
            )
            self.e_md = gui.add_markdown("")
            self.plot_ef = gui.add_uplot(
                (t, empty, empty),
                ({"label": "t [s]"}, line("e_f", "#9467bd"), self._band),
                title="force error e_f = f_r - f_d",
                scales=scales(),
                axes=axes("e_f [mN]"),
                aspect=2.4,
            )
            self.ef_md = gui.add_markdown("")
            self.plot_f = gui.add_uplot(
                (t, empty, empty, empty),
                (
                    {"label": "t [s]"},
                    line("f_r", "#d62728"),
                    line("f_d", "#2ca02c", 1.5, dash=(5, 4)),
                    self._band,
                ),
                title="contact force f_r and desired f_d",
                scales=scales(),
                axes=axes("f [N]"),
                aspect=2.4,
            )
            self.f_md = gui.add_markdown("")

    def _e_scales(self, rng: tuple | None = None) -> dict:
        """Scales of the |e| plot: log (distr 3) or linear, with a y range set from the data
        (whole decades or 1-2-5 steps, so it changes rarely: each change rebuilds the chart)."""
        y: dict = {"distr": 3, "log": 10} if self.e_log else {}
        y["auto"] = False
        y["range"] = rng or ((1.0, 1e5) if self.e_log else (0.0, 1.0))
        return self._scales(y)

    def _set_e_log(self, on: bool) -> None:
        """Log or linear axis for the |e| plot (the next plot update sends its range)."""
        self.e_log = on
        self._e_range = None

    def _read_typed(self, p, box) -> None:
        """``box`` is the text box of parameter ``p``: what is typed in it is read on the server
        (:meth:`_apply_text`) once the typing pauses; the box is ``self.texts[p.key]``."""
        box.on_update(
            lambda ev: (
                None
                if self._quiet.on
                else self._typed(
                    p.key,
                    lambda: self.post_call(lambda job: self._apply_text(job, p), box, ev),
                )
            )
        )
        self.texts[p.key] = box

    def _add_param(self, gui, p: Param) -> None:
        v = p.value_of(self.cfg)
        if p.kind == "slider":
            # the text box is where a number is typed (read on the server with float(), so
            # 2e-3 is 0.002 and 1e9 is refused with the range); the slider below it drags
            text = gui.add_text(
                p.label,
                format_value(v),
                hint=(p.hint + "; " if p.hint else "") + "type a number "
                "(0.5, 2e-3, 1e3) or drag the slider below",
            )
            lo, hi = min(p.lo, v), max(p.hi, v)
            h = gui.add_slider(
                f"{p.label.split(' [')[0]} slider",
                min=lo,
                max=hi,
                step=p.step,
                initial_value=v,
                hint=p.hint,
            )
            self._read_typed(p, text)
        elif p.kind == "dropdown":
            opts = tuple(p.options) if v in p.options else tuple(p.options) + (v,)
            h = gui.add_dropdown(p.label, opts, initial_value=v, hint=p.hint)
        elif p.kind == "vector3":
            # one text box "x, y, z" read on the server (viser's own vector3 is three number
            # boxes, which turn "1e-2" into 12 before the server sees it)
            h = gui.add_text(
                p.label,
                format_vector(v),
                hint=(p.hint + "; " if p.hint else "") + "type three numbers x, y, z "
                "(e.g. 0.02, 0, 0 or 1e-2, 0, 0)",
            )
            self._read_typed(p, h)
            self.params.append((p, h))
            return
        else:  # pragma: no cover
            raise ValueError(p.kind)
        h.on_update(
            lambda ev, p=p, h=h: self.post_call(lambda job: self._apply_param(job, p), h, ev)
        )
        self.params.append((p, h))

    def _build_display(self, gui) -> None:
        opt = self.scene.options
        with gui.add_folder("Display", expand_by_default=False):
            for attr, label in (
                ("show_fr", "contact force f_r"),
                ("show_fd", "desired force f_d"),
                ("show_fT", "friction f_T"),
                ("show_trail", "stylus trail"),
                ("show_path", "desired path"),
            ):
                cb = gui.add_checkbox(label, getattr(opt, attr))
                cb.on_update(lambda _, a=attr, c=cb: setattr(opt, a, bool(c.value)))
            self.force_scale = gui.add_slider(
                "force scale [N/m]",
                min=10.0,
                max=1000.0,
                step=10.0,
                initial_value=opt.force_scale,
                hint="newtons per metre of arrow",
            )
            self.scale_md = gui.add_markdown(self._scale_text(opt.force_scale))

            def on_scale(_):
                opt.force_scale = float(self.force_scale.value)
                self.scale_md.content = self._scale_text(opt.force_scale)

            self.force_scale.on_update(on_scale)
            trail = gui.add_slider(
                "trail [s]", min=0.5, max=10.0, step=0.5, initial_value=opt.trail_seconds
            )
            trail.on_update(lambda _: setattr(opt, "trail_seconds", float(trail.value)))
            dent = gui.add_slider(
                "dent exaggeration [×]",
                min=1.0,
                max=20.0,
                step=1.0,
                initial_value=opt.deform_gain,
                hint="scales the displayed deformation (phase c) only",
            )
            dent.on_update(lambda _: setattr(opt, "deform_gain", float(dent.value)))

    @staticmethod
    def _scale_text(scale: float) -> str:
        return f"force scale: **{scale:g} N per metre** (1 cm of arrow = {scale / 100:g} N)"

    # ------------------------------------------------------------------ callbacks (cheap)
    def _on_play(self, _event) -> None:
        if self.sim.status()["playing"]:
            self.sim.pause()
        else:
            self.sim.play()

    # ------------------------------------------------------------------ jobs (job worker)
    def _apply_param(self, job: Job, p: Param) -> None:
        h = job.handle
        value = h.value  # the newest value of the control
        if p.kind == "dropdown" and value not in h.options:
            # a crafted message: only the listed options are accepted
            self.refuse(
                p.label,
                ValueError(
                    f"{p.label} = {str(value)[:40]!r} is not allowed: one of {list(h.options)}"
                ),
                job.client,
                h,
                p.value_of(self._cfg),
            )
            return
        self._apply_value(job, p, value, h)

    @staticmethod
    def _as_text(p: Param, v) -> str:
        """``p``'s value ``v`` as its text box shows it."""
        return format_vector(v) if p.kind == "vector3" else format_value(v)

    def _apply_text(self, job: Job, p: Param) -> None:
        """Job: the number (a slider's box) or the numbers ``x, y, z`` (a vector's box) typed
        in ``p``'s text box (read with float(); refused with the parameter's message
        otherwise, and the box shows the value in force again)."""
        text = job.handle
        value: tuple[float, ...] | float
        try:
            if p.kind == "vector3":
                value = parse_vector(p.label, text.value)
            else:
                value = parse_number(p.label, text.value)
        except ValueError as exc:
            self.refuse(p.label, exc, job.client, text, self._as_text(p, p.value_of(self._cfg)))
            return
        self._apply_value(job, p, value, text)

    def _apply_value(self, job: Job, p: Param, value, h) -> None:
        """Apply ``value`` of ``p`` (from control ``h``); refused: ``h`` goes back."""
        cfg = self._cfg
        shown = p.value_of(cfg)
        is_text = p.key in self.texts and h is self.texts[p.key]
        if shown == (tuple(value) if p.kind == "vector3" else value):
            if is_text:
                self.set_quietly(h, self._as_text(p, shown))
            return
        assert p.put is not None  # set by Param.__post_init__
        try:
            new = apply_overrides(cfg, [(p.key, p.put(value))])
            self.sim.set_config(new, rearm=p.rearm, reset=p.reset)
        except Exception as exc:  # ValueError from the presets/engine, anything else too
            self.refuse(p.label, exc, job.client, h, self._as_text(p, shown) if is_text else shown)
            return
        self.note_accepted(job.posted)
        self.adopt(new)
        self._show_value(p, new)

    def _show_value(self, p: Param, cfg) -> None:
        """Show ``p``'s value of ``cfg`` in its slider (its range widened to hold it) and its
        text box, without their callbacks."""
        v = p.value_of(cfg)
        h = next(h for q, h in self.params if q is p)
        if p.kind == "slider":
            if v < h.min:
                h.min = v
            if v > h.max:
                h.max = v
            if h.value != v:
                self.set_quietly(h, v)
            text = self.texts.get(p.key)
            if text is not None and text.value != format_value(v):
                self.set_quietly(text, format_value(v))
        elif p.kind == "vector3" and h.value != format_vector(v):
            self.set_quietly(h, format_vector(v))

    def _scene_follow(self, old, new, force: bool = False) -> None:
        """Rebuild what the scene draws from the config (surface mesh, planned path)."""
        if (
            force
            or old.surface != new.surface
            or old.trajectory != new.trajectory
            or old.sim != new.sim
            or old.guided != new.guided
        ):
            self.scene.set_config(new, surface_changed=force or old.surface != new.surface)

    def _sync_controls(self) -> None:
        """Show the values of the accepted config in every control (without firing their
        callbacks)."""
        cfg = self._cfg
        for p, h in self.params:
            v = p.value_of(cfg)
            if p.kind in ("slider", "vector3"):
                self._show_value(p, cfg)
                continue
            if p.kind == "dropdown" and v not in h.options:
                h.options = tuple(h.options) + (v,)
            self.set_quietly(h, v)

    # ------------------------------------------------------------------ live updates
    def plot_series(self, w: dict) -> dict:
        """What the plots show for a log window (columns of :meth:`SimThread.window`): per
        plot, the decimated series by label, in plot units (|e|, e in µm; e_f in mN; f in N).

        The |e| plot has ``|e|`` (floored at :data:`E_FLOOR` µm on the log axis) and the
        TBG law |e(t0)| ((1 - xi + delta)/(1 + delta))^alpha0 over t0 ... t0 + t_b, with t0
        each row's logged arming (column ``t0``) and |e(t0)| the logged error at that row
        (NaN outside the window).
        """
        t = w["t"]
        sl = decimate(len(t))
        ts = np.ascontiguousarray(t[sl])
        cfg = self._cfg
        tbg = cfg.tbg
        t0_col = np.ascontiguousarray(w["t0"][sl])
        band = ((ts >= t0_col) & (ts <= t0_col + tbg.t_b)).astype(np.float64)

        def col(name, scale=1.0):
            return np.nan_to_num(np.ascontiguousarray(w[name][sl]) * scale, nan=0.0)

        e_full = np.sqrt(w["e_x"] ** 2 + w["e_y"] ** 2 + w["e_z"] ** 2) * 1e6
        norm = np.nan_to_num(e_full[sl], nan=E_FLOOR)
        e0 = np.array([self._e_at(t0, t, e_full) for t0 in t0_col])
        law = tbg_law(ts, t0_col, e0, tbg.t_b, tbg.alpha0, tbg.delta)
        return {
            "norm": {
                "t": ts,
                "|e|": np.maximum(norm, E_FLOOR) if self.e_log else norm,
                "TBG law": law,
                "t_b window": band,
            },
            "e": {
                "t": ts,
                "e_x": col("e_x", 1e6),
                "e_y": col("e_y", 1e6),
                "e_z": col("e_z", 1e6),
                "t_b window": band,
            },
            "ef": {"t": ts, "e_f": col("e_f", 1e3), "t_b window": band},
            "f": {"t": ts, "f_r": col("f_r"), "f_d": col("f_d"), "t_b window": band},
        }

    def _e_at(self, t0: float, t: np.ndarray, e_full: np.ndarray) -> float:
        """|e(t0)| [µm]: the logged error at the row of time t0 (cached per arming; a t0
        before the window is read from the log)."""
        if not math.isfinite(t0):
            return math.nan
        hit = self._e0_cache.get(t0)
        if hit is not None:
            return hit
        i = int(np.searchsorted(t, t0 - 1e-9))
        if i < len(t) and abs(t[i] - t0) < 1e-9:
            e0 = float(e_full[i])
        else:  # before this window: read it from the log
            dt = self._cfg.sim.dt
            ww = self.sim.window(max(0.0, float(t[-1]) - t0) + 2 * dt)
            j = int(np.searchsorted(ww["t"], t0 - 1e-9))
            e0 = (
                float(np.sqrt(ww["e_x"][j] ** 2 + ww["e_y"][j] ** 2 + ww["e_z"][j] ** 2)) * 1e6
                if j < len(ww["t"]) and abs(ww["t"][j] - t0) < 1e-9
                else math.nan
            )
        if len(self._e0_cache) > 64:
            self._e0_cache.clear()
        self._e0_cache[t0] = e0
        return e0

    def update_plots(self, w: dict) -> None:
        """Rolling plots from a log window (called by the drawing loop at ~10 Hz)."""
        if len(w["t"]) < 2:
            return
        data = self.plot_series(w)
        norm = data["norm"]
        law = norm["TBG law"]
        finite = law[np.isfinite(law)]
        both = np.concatenate([norm["|e|"], finite])
        if self.e_log:
            rng = _decade_range(float(np.min(both[both > 0], initial=1.0)), float(np.max(both)))
            below = rng[0] * 1e-3  # outside its window the law is drawn below the axis
        else:
            rng = _nice_range(float(np.max(both)))
            below = -rng[1]
        if self._e_range_changes(rng):  # a new range rebuilds the chart: only when needed
            self.plot_norm.scales = self._e_scales(rng)
            self._e_range = rng
        self.plot_norm.data = (
            norm["t"],
            norm["|e|"],
            np.where(np.isfinite(law), law, below),
            norm["t_b window"],
        )
        e, ef, f = data["e"], data["ef"], data["f"]
        self.plot_e.data = (e["t"], e["e_x"], e["e_y"], e["e_z"], e["t_b window"])
        self.plot_ef.data = (ef["t"], ef["e_f"], ef["t_b window"])
        self.plot_f.data = (f["t"], f["f_r"], f["f_d"], f["t_b window"])
        self.plot_data = data
        self.plot_updates += 1
        if self.plot_updates % LATEST_EVERY != 1:
            return
        t_last = norm["t"][-1]
        law_now = f"{law[-1]:.4g} µm" if math.isfinite(law[-1]) else "(after t0 + t_b)"
        self.norm_md.content = (
            f"<small>latest (t = {t_last:.3f} s): |e| = "
            f"{norm['|e|'][-1]:.4g} µm · TBG law = {law_now}</small>"
        )
        self.e_md.content = (
            f"<small>latest: e_x = {e['e_x'][-1]:.4g} µm · e_y = "
            f"{e['e_y'][-1]:.4g} µm · e_z = {e['e_z'][-1]:.4g} µm</small>"
        )
        self.ef_md.content = f"<small>latest: e_f = {ef['e_f'][-1]:.4g} mN</small>"
        self.f_md.content = (
            f"<small>latest: f_r = {f['f_r'][-1]:.4g} N · f_d = {f['f_d'][-1]:.4g} N</small>"
        )

    def _e_range_changes(self, rng: tuple) -> bool:
        """True when the |e| plot needs ``rng``: the data left the current range, or (log)
        it would shrink by two decades or more (hysteresis: a converging error does not
        rebuild the chart at every decade)."""
        cur = self._e_range
        if cur is None or rng[0] < cur[0] or rng[1] > cur[1]:
            return True
        if self.e_log:
            return math.log10(cur[1] / cur[0]) - math.log10(rng[1] / rng[0]) >= 2
        return rng[1] <= cur[1] / 4

    def _tbg_t0(self) -> float:
        """Start t0 of the current TBG window [s]."""
        return float(self.sim.status()["t0"])

    def update_status(self, st: dict, row: dict) -> None:
        """Status text and the play button label (called by the drawing loop at ~5 Hz)."""
        text = self.status_text(st, row)
        if text != self._status_text:
            self.status_md.content = text
            self._status_text = text
        playing = bool(st.get("playing"))
        if playing != self._playing_shown:
            self.play_button.label = "Pause" if playing else "Play"
            self.play_button.icon = Icon.PLAYER_PAUSE if playing else Icon.PLAYER_PLAY
            self._playing_shown = playing
        self.files.update_span(st, self._cfg.sim.dt)

    def status_text(self, st: dict, row: dict) -> str:
        """The status markdown for a SimThread status and its latest row (plain words and
        Latin-1 symbols only: every default font has them)."""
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
            lines.append(
                f"|e| = {_length(e)} · f_r = {row['f_r']:.3f} N · "
                f"f_d = {row['f_d']:.3f} N · α = {row['alpha']:.2f}"
            )
        t0 = self._tbg_t0()
        lines.append(f"TBG: t0 = {t0:.3f} s, window until {t0 + self._cfg.tbg.t_b:.3f} s")
        if st.get("lagging"):
            lines.append("**WARNING: cannot keep up** with the requested speed")
        if st.get("diverged"):
            lines.append(f"**PAUSED: diverged** - {st['diverged']} (Play restarts)")
        if st.get("error"):
            err = st["error"].strip().splitlines()[-1] if st["error"].strip() else ""
            lines.append(f"**PAUSED: error** - `{err}`")
        if not st.get("playing") and not st.get("diverged") and not st.get("error"):
            lines.append("**PAUSED** (press Play)")
        if self.last_error:
            lines.append(f"<small>last refused change: {self.last_error}</small>")
        return "  \n".join(lines)

    def close(self) -> None:
        """Stop the job worker and the export pool (queued work is dropped)."""
        self._typed.cancel()
        self._jobs.close(1.0)
        self._exports.shutdown(wait=False, cancel_futures=True)


__all__ = ["LabGui", "Param", "FOLDERS", "SPEEDS", "PLOT_SECONDS"]
