"""A run that plays without Python: viser's recorded scene and its client, as static files.

:func:`record_run` draws a :class:`~haptic_model.run.Run` frame by frame into a private,
loopback-only viser server through the lab's own :class:`~app.scene.LabScene` (the device,
surface with its dent, the force arrows f_r / f_d / f_T, x_d and the trail), with viser's scene
serializer recording every change and a sleep of the frame's simulated time between frames, so
the recording plays at 1x simulated time with the client's play/pause and timeline.

:func:`write_replay` writes ``DIR/replay/`` whole or not at all::

    replay/index.html        opens the client with the recording (a redirect)
    replay/recording.viser   the recorded scene (viser's .viser format, zstd-compressed)
    replay/client/           the viser client build shipped inside the installed viser wheel
    replay/README.txt        how to open it

Any static file server then plays it: ``python -m http.server -d DIR/replay`` and open
``http://127.0.0.1:8000/``. (Opened as a ``file://`` page the browser refuses to fetch the
recording: it must be served.)
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from haptic_model.run import Run

REPLAY_DIR = "replay"
ZIP_NAME = "haptic-lab-replay.zip"
RECORDING = "recording.viser"
CLIENT_DIR = "client"
FPS = 30.0  # frames per second of simulated time
TRAIL_SECONDS = 3.0
TRAIL_KEYS = ("t", "x", "y", "z", "x_d", "y_d", "z_d")

INDEX_HTML = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>haptic-lab replay: {name}</title>
<meta http-equiv="refresh" content="0; url={target}">
<script>window.location.replace({target_js});</script>
</head>
<body>
<p>haptic-lab replay of <b>{name}</b> ({span}). Opening the
<a href="{target}">viser player</a>…</p>
<p>This page must be served over HTTP (for example <code>python -m http.server</code> in this
folder); a browser will not load the recording from a <code>file://</code> page.</p>
</body>
</html>
"""

README = """haptic-lab replay of {name} ({span}, {frames} frames at {fps:g} fps of simulated time)

Serve this folder with any static file server and open it in a browser, e.g.

    python -m http.server --directory . 8000
    # then open http://127.0.0.1:8000/

The player (client/, the viser {version} client) plays recording.viser with play/pause and a
timeline: the PHANToM, the surface (dented in the deformation phase), the contact force f_r
(red), the desired force f_d (green), friction f_T (orange), the desired point x_d and the
stylus trail of the last {trail:g} s.
"""


def client_build() -> Path:
    """The viser client build folder shipped inside the installed viser package."""
    import viser

    build = Path(viser.__file__).resolve().parent / "client" / "build"
    if not (build / "index.html").is_file():
        raise RuntimeError(f"the installed viser has no client build at {build}")
    return build


def _check_fps(fps: float) -> float:
    fps = float(fps)
    if not (math.isfinite(fps) and 1.0 <= fps <= 120.0):
        raise ValueError(
            f"fps = {fps!r} is not allowed: a frame rate in [1, 120] per second of simulated time"
        )
    return fps


def frame_rows(run: Run, fps: float) -> np.ndarray:
    """Indices of the rows drawn as frames: one every 1/fps of simulated time, and the last."""
    n = len(run)
    if n == 0:
        raise ValueError("nothing to replay: the run has no rows")
    dt = float(run.config.sim.dt)
    every = max(1, int(round(1.0 / (fps * dt))))
    idx = np.arange(0, n, every)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def record_run(run: Run, fps: float = FPS, trail_seconds: float = TRAIL_SECONDS) -> bytes:
    """Draw ``run`` into a private viser server and return the recording (.viser bytes).

    Frames are the rows every 1/fps of simulated time; the recording sleeps the simulated
    time between them, so it lasts as long as the run.
    """
    import viser

    from .scene import LabScene

    fps = _check_fps(fps)
    idx = frame_rows(run, fps)
    cols = run.columns
    t = np.asarray(cols["t"], float)
    trail_n = max(2, int(trail_seconds / run.config.sim.dt))
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints its own banner
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        scene = LabScene(server, run.config)
        serializer = server.get_scene_serializer()
        prev = None
        for i in idx:
            if prev is not None:
                serializer.insert_sleep(max(0.0, float(t[i] - t[prev])))
            row = {name: float(col[i]) for name, col in cols.items()}
            lo = max(0, i + 1 - trail_n)
            trail = {k: np.asarray(cols[k][lo : i + 1]) for k in TRAIL_KEYS}
            scene.update(row, trail)
            prev = i
        return serializer.serialize()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def _span(run: Run) -> str:
    t = run.t
    return f"t = {float(t[0]):.3f} … {float(t[-1]):.3f} s" if len(t) else "empty"


def _fill(folder: Path, run: Run, fps: float) -> None:
    """Write the replay's files into ``folder`` (which exists and is empty)."""
    import viser

    data = record_run(run, fps)
    (folder / RECORDING).write_bytes(data)
    shutil.copytree(client_build(), folder / CLIENT_DIR)
    target = f"{CLIENT_DIR}/index.html?playbackPath=../{RECORDING}"
    name = run.config.name or "haptic-lab run"
    (folder / "index.html").write_text(
        INDEX_HTML.format(name=name, span=_span(run), target=target, target_js=repr(target)),
        encoding="utf-8",
    )
    (folder / "README.txt").write_text(
        README.format(
            name=name,
            span=_span(run),
            frames=len(frame_rows(run, fps)),
            fps=fps,
            version=viser.__version__,
            trail=TRAIL_SECONDS,
        ),
        encoding="utf-8",
    )
    for p in [folder, *folder.rglob("*")]:  # mkdtemp makes a private folder: usual modes
        os.chmod(p, 0o755 if p.is_dir() else 0o644)


def write_replay(run: Run, out_dir, fps: float = FPS) -> Path:
    """Write ``out_dir/replay/`` for ``run`` (replacing an older one) whole or not at all;
    returns the replay folder. ValueError for an unusable ``out_dir`` or an empty run."""
    out = Path(out_dir)
    if not out.is_dir():
        raise ValueError(f"--out {str(out)!r}: the folder does not exist")
    dest = out / REPLAY_DIR
    if dest.exists() and not dest.is_dir():
        raise ValueError(f"--out {str(out)!r}: {str(dest)!r} exists and is not a folder")
    _check_fps(fps)
    tmp = Path(tempfile.mkdtemp(prefix=f".{REPLAY_DIR}.", suffix=".tmp", dir=out))
    placed = False  # True once tmp is the replay folder (nothing to clean up)
    old = None
    try:
        _fill(tmp, run, fps)
        if dest.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{REPLAY_DIR}.old.", dir=out))
            os.rename(dest, old / REPLAY_DIR)
        try:
            os.rename(tmp, dest)
        except OSError:
            if old is not None:  # put the older replay back
                os.rename(old / REPLAY_DIR, dest)
            raise
        placed = True
    finally:
        if not placed:
            shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    return dest


def replay_zip(run: Run, fps: float = FPS) -> bytes:
    """The replay folder of ``run`` as the bytes of a .zip (files under ``replay/``)."""
    with tempfile.TemporaryDirectory(prefix="haptic-lab-replay-") as tmp:
        folder = write_replay(run, tmp, fps)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for p in sorted(folder.rglob("*")):
                if p.is_file():
                    zf.write(p, Path(REPLAY_DIR) / p.relative_to(folder))
        return buf.getvalue()


def download_replay(server, sim, client, fps: float = FPS) -> None:
    """Export pool: the held run (since the reset, up to the window) as a replay .zip sent to
    ``client``, with notifications (the lab's Export folder)."""
    from .jobs import notify, send_download

    note = notify(
        server,
        client,
        "Preparing replay…",
        "recording the held run into a viser scene",
        color="blue",
        seconds=None,
        loading=True,
    )
    try:
        run = sim.run_since_reset()
        data = replay_zip(run, fps)
        send_download(server, client, ZIP_NAME, data)
        notify(
            server,
            client,
            "Replay ready",
            f"{_span(run)}, {len(frame_rows(run, fps))} frames, {len(data) / 1e6:.1f} MB: "
            "unzip, then serve replay/ with python -m http.server",
            color="green",
            seconds=8.0,
        )
    except Exception as exc:
        notify(server, client, "Replay not written", str(exc))
    finally:
        for n in note:
            n.remove()


__all__ = [
    "FPS",
    "RECORDING",
    "REPLAY_DIR",
    "ZIP_NAME",
    "client_build",
    "download_replay",
    "frame_rows",
    "record_run",
    "replay_zip",
    "write_replay",
]
