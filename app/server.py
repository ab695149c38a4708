"""``haptic-lab serve``: the browser lab.

One :class:`Lab` is shared by every tab that connects: a viser server (scene and GUI are
server-global), the background :class:`~app.simthread.SimThread` that owns stepping and pacing,
the 3-D view (:mod:`app.scene`), the control panel (:mod:`app.gui`, with its job worker), the
Guide folder (:mod:`app.guide_panel`, with the 200 Hz guide worker, asleep while guide mode is
off, and the guide's drawing) and a drawing thread that never steps the engine. While at least
one tab is connected it draws 20 frames a second, each from ONE copy of the log (the frame's row
is the copy's last row and the trail is the window ending there), sent to the browsers as one
``server.atomic()`` batch holding only what changed (the device's link frames that moved, the
arrows and markers that moved by more than a micrometre); the trail at 10 Hz, plots at 5 Hz
(when the log moved on), the status at 4 Hz (when its text changed). With no tab connected it
waits and sends nothing.
``haptic-lab serve`` goes through :class:`LabStarter`: the page answers at once, the kernels
compile (or load) in the background while the status says so, then the simulation starts.
Each tab's view is kept in its browser's localStorage, so a reload shows the view it had.
The lab composes them: the panel and the guide know each other only through the panel's
public methods.

The threads and what each owns (the lock beside it):

* simulation thread (``SimThread``): the engine and its log (``SimThread._lock``);
* job worker (``app.jobs.JobQueue``): applies controls; ``LabGui.cfg`` and its counters
  (``LabGui._lock``), the scene's surface and path (``LabScene.lock``);
* guide worker (``GuideWorker``): the guide session and local history (``GuideWorker._lock``);
* drawing loop (:meth:`Lab.draw_once`): only reads copies; it draws under ``LabScene.lock``.

The lab binds 127.0.0.1 unless another host is asked for, opens no share tunnel, and says
which URL it really serves: viser moves to the next free port when the asked one is taken.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import signal
import socket
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np

from haptic_model.config import LabConfig
from haptic_model.presets import load_preset

from .simthread import SimThread
from .tab_view import CAMERA_KEY, TabView

LOOPBACK = ("127.0.0.1", "localhost", "::1")
FPS = 20.0  # scene frames per second (while a tab is connected)
TRAIL_EVERY = 2  # frames per trail / live path update (10 Hz)
PLOT_EVERY = 4  # frames per plot update (5 Hz)
STATUS_EVERY = 5  # frames per status check (4 Hz; sent only when its text changes)
IDLE_WAIT = 0.5  # [s] the drawing loop's wait while no tab is connected


def _last_seconds(w: dict, seconds: float) -> dict:
    """The columns of window ``w`` over its last ``seconds`` (views, no copy)."""
    t = w["t"]
    i = int(np.searchsorted(t, t[-1] - seconds, side="left"))
    return {name: col[i:] for name, col in w.items()}


def port_is_free(host: str, port: int) -> bool:
    """True when ``host:port`` can be bound now (checked the way the server binds it)."""
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _url(host: str, port: int) -> str:
    shown = "127.0.0.1" if host in ("0.0.0.0", "", "::") else host
    if ":" in shown:
        shown = f"[{shown}]"
    return f"http://{shown}:{port}"


def _no_share(server) -> None:
    """No share tunnel, ever: the browser's share request is answered with nothing."""
    server.request_share_url = lambda *a, **k: None


class Lab:
    """The live lab: ``Lab(server, sim)`` builds the scene and GUI and starts drawing.

    Use :meth:`Lab.start` to create the server and simulation thread too, and :meth:`close`
    to stop everything (the simulation thread is joined within ``timeout``).
    """

    def __init__(self, server, sim: SimThread, fps: float = FPS):
        from .gui import PLOT_SECONDS, LabGui
        from .guide_panel import GuidePanel
        from .history_panel import HistoryPanel
        from .scene import LabScene

        self.server = server
        self.sim = sim
        self.fps = float(fps)
        _no_share(server)
        self.scene = LabScene(server, sim.config)
        self.gui = LabGui(server, sim, self.scene)
        self.guide = GuidePanel(
            server, sim, self.gui, self.scene.options, order=self.gui.guide_order
        )
        self.history = HistoryPanel(server, sim, self.gui, order=self.gui.guide_order - 0.25)
        self._plot_seconds = PLOT_SECONDS
        self._plotted_t = math.nan  # the log time the plots show (drawing loop)
        self._stop = threading.Event()
        self._clients_changed = threading.Event()  # wakes the idle drawing loop
        self._tab_views: dict[int, TabView] = {}  # client id -> its view memory
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)
        self._frame_times: deque = deque(maxlen=300)
        self.draw_error = ""
        self._closed = False
        self._draw = threading.Thread(target=self._draw_loop, name="haptic-lab-draw", daemon=True)
        self._draw.start()

    @classmethod
    def start(
        cls,
        preset: str | Path | LabConfig = "paper",
        host: str = "127.0.0.1",
        port: int = 8080,
        window: float = 120.0,
        speed: float = 1.0,
        playing: bool = True,
        quiet: bool = True,
        fps: float = FPS,
    ) -> Lab:
        """Load ``preset``, start the simulation thread and a viser server on ``host:port``
        (0 = any free port) and build the lab. Raises ValueError on a bad preset."""
        import viser

        cfg = preset if isinstance(preset, LabConfig) else load_preset(preset)
        sim = SimThread(cfg, window=window, speed=speed, playing=playing)
        out = io.StringIO() if quiet else sys.stdout
        with contextlib.redirect_stdout(out):  # viser prints its own banner
            server = viser.ViserServer(host=host, port=port, verbose=False)
        try:
            sim.start()
            lab = cls(server, sim, fps=fps)
        except BaseException:
            sim.stop(1.0)
            server.stop()
            raise
        return lab

    # ------------------------------------------------------------------ facts
    @property
    def host(self) -> str:
        return self.server.get_host()

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        return _url(self.host, self.port)

    def draw_rate(self) -> float:
        """Scene frames per second achieved over the last few seconds."""
        ts = list(self._frame_times)
        if len(ts) < 2 or ts[-1] <= ts[0]:
            return 0.0
        return (len(ts) - 1) / (ts[-1] - ts[0])

    # ------------------------------------------------------------------ drawing
    def _draw_loop(self) -> None:
        period = 1.0 / self.fps
        k = 0
        next_t = time.perf_counter()
        while not self._stop.is_set():
            if not self.server.get_clients():  # nobody looks: draw nothing, send nothing
                self._clients_changed.wait(IDLE_WAIT)
                self._clients_changed.clear()
                next_t = time.perf_counter()
                k = 0  # the first frame for a new tab refreshes plots and status too
                continue
            try:
                self.draw_once(k)
            except Exception as exc:  # keep drawing; remember why a frame failed
                self.draw_error = f"{type(exc).__name__}: {exc}"
            k += 1
            self._frame_times.append(time.perf_counter())
            next_t += period
            delay = next_t - time.perf_counter()
            if delay < -period:  # far behind: re-anchor instead of bursting
                next_t = time.perf_counter()
                delay = 0.0
            # sleep at least a little each frame: the websocket thread needs the GIL too
            self._stop.wait(max(0.2 * period, delay))

    def frame_data(self, seconds: float, at: int | None = None) -> tuple[dict, dict | None]:
        """ONE copy of the log: the window of the last ``seconds`` and its last row (the
        instant the frame shows). Before any row is logged: the live state, no window.
        ``at``: the step the History folder scrubbed to (the window then ends there)."""
        sim = self.sim
        w: dict[str, np.ndarray] | None
        if at is not None:
            w = sim.window_until(at, max(seconds, sim.config.sim.dt))
            if len(w["t"]) == 0:
                return sim.row_at(at), None
            return {name: float(col[-1]) for name, col in w.items()}, w
        w = sim.window(max(seconds, sim.config.sim.dt)) if seconds > 0 else None
        if w is None or len(w["t"]) == 0:
            return sim.latest(), None
        row = {name: float(col[-1]) for name, col in w.items()}
        return row, w

    def draw_once(self, k: int = 0) -> None:
        """One frame from one logged row: the device, surface, forces, markers and (every
        TRAIL_EVERY frames) the trail ending at that row, sent as one atomic batch; every
        few frames the plots (when the log moved on) and the status (when its text
        changed)."""
        sim, opt = self.sim, self.scene.options
        trail_due = k % TRAIL_EVERY == 0
        plots_due = k % PLOT_EVERY == 0
        need_window = trail_due and (
            opt.show_trail or (opt.show_path and not self.scene.path_static)
        )
        seconds = max(
            opt.trail_seconds if need_window else 0.0, self._plot_seconds if plots_due else 0.0
        )
        at = self.history.cursor()  # paused and scrubbed: draw that logged step
        row, w = self.frame_data(seconds, at)
        trail = None
        if need_window and w is not None:
            trail = _last_seconds(w, opt.trail_seconds)
        guide = self.guide
        with self.server.atomic():  # one frame, one instant
            self.scene.update(row, trail, trail_due=trail_due)
            guide.scene.draw(row, k, trail_due=trail_due)
        if plots_due and w is not None:
            t_last = float(w["t"][-1])
            if t_last != self._plotted_t or guide.active:
                self._plotted_t = t_last
                pw = _last_seconds(w, self._plot_seconds)
                self.gui.update_plots(pw)
                guide.plots.update(pw)
        if k % STATUS_EVERY == 0:
            self.gui.update_status(sim.status(), row)
            guide.update_status(row)
            self.history.update_status(sim.status())

    # ------------------------------------------------------------------ tabs
    def _on_connect(self, client) -> None:
        """A tab connected (viser's thread pool): wake the drawing loop, put back the view
        this browser last had (its localStorage) and keep saving it as it changes.

        The tab's camera reports go to its :class:`~app.tab_view.TabView` in the order they
        came (an async callback runs in the server's event loop). The browser answers the
        storage request once it has applied the messages sent before it, but it moves its
        own camera to the initial view later still (see :mod:`app.tab_view`), so this may
        take a while on a slow machine; nothing else waits for it."""
        self._clients_changed.set()
        self._plotted_t = math.nan  # the new tab gets fresh plots at the next plot frame
        init = self.server.initial_camera
        tab = TabView(client, {"position": init.position, "look_at": init.look_at})
        self._tab_views[client.client_id] = tab

        async def on_camera(cam) -> None:
            tab.report(cam)

        client.camera.on_update(on_camera)
        saved = None
        with contextlib.suppress(Exception):  # an old browser, no storage, a tab closed
            saved = client.local_storage.get_item(CAMERA_KEY, timeout=4 * 60.0)
        tab.restore(saved)

    def tab_view(self, client_id: int) -> TabView | None:
        """The view memory of the connected tab ``client_id`` (None once it is gone)."""
        return self._tab_views.get(client_id)

    def _on_disconnect(self, client) -> None:
        self._tab_views.pop(client.client_id, None)
        self._clients_changed.set()

    # ------------------------------------------------------------------ stopping
    def close(self, timeout: float = 1.0) -> bool:
        """Stop drawing, the job and guide workers, the simulation thread (True when it
        joined within ``timeout`` s) and the server."""
        if self._closed:
            return not self.sim.alive
        self._closed = True
        self._stop.set()
        joined = self.sim.stop(timeout)
        self._draw.join(1.0)
        self.gui.close()
        self.guide.close()
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
        return joined

    def __enter__(self) -> Lab:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------------------- start-up


def _kernel_cache_dir() -> Path:
    import haptic_model.jit  # noqa: F401  (sets NUMBA_CACHE_DIR when it is not set)

    return Path(os.environ.get("NUMBA_CACHE_DIR") or ".")


def _record_path() -> Path:
    """Where the lab keeps how long its last kernel warm-up took (beside the cache)."""
    return _kernel_cache_dir().parent / "lab-warm-up.json"


def kernels_cached() -> bool | None:
    """True when the compiled kernels are in the cache (a start only loads them), False when
    they must be compiled, None when unknown. Asks ``haptic_model.jit.cache_is_warm`` when
    the model provides it, else looks for numba's index files in the cache folder."""
    import haptic_model.jit as jit

    ask = getattr(jit, "is_warm", None)
    if callable(ask):
        with contextlib.suppress(Exception):
            return bool(ask())
    if not getattr(jit, "JIT", True):
        return True  # plain Python: nothing to compile
    folder = _kernel_cache_dir()  # the 1 kHz loop's index: the long compile is that one
    return folder.is_dir() and any(folder.rglob("loop.run_loop*.nbi"))


def last_warm_up_seconds() -> float | None:
    """Seconds the last compile took (``haptic_model.jit.last_compile_seconds`` when the
    model records it, else the lab's own record), None when never measured here."""
    import haptic_model.jit as jit

    ask = getattr(jit, "last_compile_seconds", None)
    if callable(ask):
        with contextlib.suppress(Exception):
            v = ask()
            if v is not None:
                return float(v)
    with contextlib.suppress(Exception):
        return float(json.loads(_record_path().read_text())["compile_seconds"])
    return None


def _remember_warm_up(seconds: float, compiled: bool) -> None:
    if not compiled:
        return  # only a compile is worth announcing next time
    with contextlib.suppress(OSError):
        path = _record_path()
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"compile_seconds": round(seconds, 1)}))


def _warm_up(say) -> float:
    from haptic_model.simulation import warm_up

    try:
        return warm_up(say=say)
    except TypeError:  # the model's warm_up does not take ``say`` (yet)
        return warm_up()


class LabStarter:
    """``haptic-lab serve``'s start: a page at once, the simulation when its kernels are ready.

    The viser server is created first (it answers HTTP within moments) with a "Starting"
    status that says the kernels are compiling (or loading) and how long the last compile
    took; a background thread runs ``warm_up`` (compile, or load from the cache), then
    starts the :class:`~app.simthread.SimThread` and builds the :class:`Lab`. ``lab`` is None
    until then; ``ready`` is set when the lab runs or the start failed (``error``).

    Args:
        cfg: the configuration to serve, or a function returning it (run on the start
            thread: checking a preset compiles small kernels too).
        warm_up: replaces the kernel warm-up (tests); called with ``say``.
        say: prints a progress line (the CLI's stdout).
    """

    def __init__(
        self,
        cfg,
        host: str = "127.0.0.1",
        port: int = 8080,
        *,
        window: float = 120.0,
        speed: float = 1.0,
        playing: bool = True,
        fps: float = FPS,
        quiet: bool = True,
        warm_up=None,
        say=None,
        start: bool = True,
    ):
        import viser

        self.cfg = cfg
        self._say = say or (lambda msg: None)
        self._window, self._speed, self._playing = window, speed, playing  # the SimThread's
        self._fps = fps
        self._warm = warm_up or _warm_up
        self._record = warm_up is None  # only the real warm-up's time is remembered
        self.lab: Lab | None = None
        self.error = ""
        self.ready = threading.Event()
        self._closed = False
        self._lock = threading.Lock()  # lab / _closed: the start thread and close()
        out = io.StringIO() if quiet else sys.stdout
        with contextlib.redirect_stdout(out):
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        _no_share(self.server)
        self.server.gui.configure_theme(
            control_width="large", show_share_button=False, dark_mode=False, show_logo=False
        )
        cached, last = kernels_cached(), last_warm_up_seconds()
        self.compiling = cached is False
        if self.compiling:
            when = (
                f" (last time {last:.0f} s)"
                if last is not None
                else " (the first start after an install or an edit: up to a minute or two)"
            )
            text = f"compiling the simulation kernels{when}…"
        else:
            text = "loading the compiled simulation kernels…"
        self.status_text = text
        with self.server.gui.add_folder("Starting") as self._folder:
            self.status_md = self.server.gui.add_markdown(
                f"**haptic-lab is starting**: {text}  \nThe controls appear when the "
                "simulation runs."
            )
        self._thread = threading.Thread(target=self._start, name="haptic-lab-start", daemon=True)
        if start:
            self.start()

    def start(self) -> LabStarter:
        """Begin the warm-up (once; the constructor does it unless ``start=False``)."""
        if not self._thread.is_alive() and not self.ready.is_set():
            self._thread.start()
        return self

    @property
    def url(self) -> str:
        return _url(self.server.get_host(), int(self.server.get_port()))

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def _start(self) -> None:
        sim = None
        try:
            t = time.perf_counter()
            if callable(self.cfg):
                self.cfg = self.cfg()
            self._warm(self._say)
            secs = time.perf_counter() - t
            if self._record:
                _remember_warm_up(secs, self.compiling)
            sim = SimThread(self.cfg, window=self._window, speed=self._speed, playing=self._playing)
            with self._lock:
                if self._closed:
                    return
                sim.start()
                self.lab = Lab(self.server, sim, fps=self._fps)
            self._folder.remove()
            self._say(f"kernels ready in {secs:.1f} s; the simulation runs")
        except Exception as exc:
            self.error = f"{type(exc).__name__}: {exc}"
            if sim is not None and self.lab is None:
                sim.stop(1.0)
            with contextlib.suppress(Exception):
                self.status_md.content = f"**the lab could not start**: `{self.error}`"
            self._say(f"could not start: {self.error}")
        finally:
            self.ready.set()

    def wait(self, timeout: float | None = None) -> Lab | None:
        """Block until the lab runs (or the start failed); returns it (None on failure)."""
        self.ready.wait(timeout)
        return self.lab

    def close(self, timeout: float = 1.0) -> bool:
        """Stop the lab (or the start) and the server; True when the sim thread joined."""
        with self._lock:
            self._closed = True
            lab = self.lab
        if lab is not None:
            return lab.close(timeout)
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
        return True


def serve(
    preset: str | Path = "paper",
    host: str = "127.0.0.1",
    port: int = 8080,
    *,
    run_for: float | None = None,
    out=None,
) -> int:
    """Serve the lab until Ctrl-C (or for ``run_for`` seconds); returns the exit code.

    The page answers at once: the kernels compile (or load) in the background while the
    status says so, and the simulation starts when they are ready (:class:`LabStarter`).
    Prints the URL really served; when ``port`` is taken viser moves to the next free one and
    this says so. A bad preset raises ValueError (the CLI prints it).
    """
    out = out or sys.stdout

    def say(msg: str) -> None:
        print(f"haptic-lab: {msg}", file=out, flush=True)

    from haptic_model.presets import list_presets

    if not 0 <= int(port) <= 65535:
        raise ValueError(f"--port {port} is not allowed: a port in [0, 65535]")
    known = {name for name, _ in list_presets()}
    cfg: LabConfig | Callable[[], LabConfig]
    if str(preset) in known:
        name, desc = str(preset), dict(list_presets())[str(preset)]
        cfg = lambda: load_preset(preset)  # noqa: E731  (checked on the start thread)
    else:  # a path or a misspelt name: load it now (a clear ValueError)
        loaded = load_preset(preset)
        name, desc, cfg = loaded.name, loaded.description, loaded
    was_free = port == 0 or port_is_free(host, port)
    starter = LabStarter(cfg, host=host, port=port, say=say, start=False)
    try:
        if port != 0 and (starter.port != port or not was_free):
            say(f"port {port} is taken; serving on {starter.url}")
        else:
            say(f"serving on {starter.url}")
        say(f"preset {name!r}: {desc}")
        if host not in LOOPBACK:
            say(f"WARNING: bound to {host}: anyone who can reach this machine can use the lab")
        say("press Ctrl-C to stop")
        say(starter.status_text)
        starter.start()
        _wait(run_for, stop=lambda: bool(starter.error))
    except KeyboardInterrupt:
        pass
    finally:
        joined = starter.close(timeout=1.0)
        say("stopped" + ("" if joined else " (the simulation thread did not join within 1 s)"))
    if starter.error:
        return 2
    return 0 if joined else 1


def _wait(run_for: float | None, stop=lambda: False) -> None:
    """Sleep until Ctrl-C (SIGTERM too, in the main thread) or ``run_for`` seconds."""
    if threading.current_thread() is threading.main_thread():

        def _term(signum, frame):
            raise KeyboardInterrupt

        with contextlib.suppress(ValueError, OSError):
            signal.signal(signal.SIGTERM, _term)
    end = math.inf if run_for is None else time.monotonic() + run_for
    while time.monotonic() < end and not stop():
        time.sleep(min(0.2, max(0.0, end - time.monotonic())))


__all__ = ["Lab", "LabStarter", "serve", "port_is_free", "kernels_cached", "last_warm_up_seconds"]
