"""The panel's "Preset" and "Export" folders: load, open and save presets; download runs.

Loading a preset (by name or from an uploaded .toml) is a job on the panel's worker: the new
configuration restarts the run, every control shows its values and the other folders are
told (``LabGui.adopt``). The dropdown's value is checked against its listed bundled names
first: a crafted message naming any other file is refused.

Exports (the CSV of the run since the reset, a headless run of the current settings, the
preset as .toml) run on the panel's export pool so they never hold up a control; a run is sent
as two downloads, the CSV and the preset .toml that reproduces it. "Download CSV" sends the
span asked for (the last 10 s, the last 60 s or all the ring buffer holds) as ``.csv`` or
``.csv.gz``; its size is shown before downloading. Its .toml is the settings at the run's
start (the reset) plus every change since as ``[[changes]]`` with ``sim.duration`` ending at
the last row: ``haptic-lab run`` of it computes the whole run, whose last rows are the CSV's,
bit for bit (:meth:`app.simthread.SimThread.recorded_run`).
"""

from __future__ import annotations

import copy
import shutil
import tempfile
import time
import weakref
from pathlib import Path

from viser import Icon

from haptic_model.mesh_sdf import clear_caches
from haptic_model.presets import (
    PresetError,
    bundled_preset,
    dumps_preset,
    load_preset,
    load_uploaded_preset,
    preset_names,
)

from .jobs import notify, send_download
from .replay import download_replay

CSV_NAME = "haptic-lab-run.csv"
HEADLESS_NAME = "haptic-lab-headless.csv"
SPANS = {"last 10 s": 10.0, "last 60 s": 60.0, "all held": None}  # [s] (None: the whole ring)
FORMATS = (".csv", ".csv.gz")
SIZE_SAMPLE = 1000  # rows encoded to measure the bytes per row of each format
SIZE_EVERY = 60  # status updates (4 Hz) per new measure of the bytes per row (15 s): the
# rows' sizes change slowly, and encoding SIZE_SAMPLE rows costs tens of ms of the drawing loop


def human_size(n: float) -> str:
    """``n`` bytes as "812 kB" / "3.4 MB" (SI units)."""
    for unit, scale in (("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}" if n < 10 * scale else f"{n / scale:.0f} {unit}"
    return f"{int(n)} B"


def export_note(run) -> str:
    """What the exported .toml says about the CSV beside it (added to its description)."""
    m, cfg = run.meta, run.config
    dt = cfg.sim.dt
    first, steps = int(m.get("first_step", 0)), int(m.get("steps", len(run)))
    rows = (
        f"The CSV holds rows {first} ... {steps - 1} (t = {first * dt:.3f} ... "
        f"{(steps - 1) * dt:.3f} s), the last {len(run)} of the {steps} rows of this run"
    )
    if not m.get("reproducible", True):
        return (
            f"Recorded in the live lab; NOT reproducible from this file: the reference "
            f"(X_d, f_d) was written live by the guide handle (trajectory kind "
            f"'external'). {rows}. Its columns t, x_d, y_d, z_d, f_d hold that reference: to "
            f"replay it, set [trajectory] kind = 'replay' and replay = '<the CSV's name>' "
            f"(the replay starts at the CSV's first t; use the settings in force then)."
        )
    if not m.get("fits_duration", True):
        return (
            f"Recorded in the live lab. {rows}; the run is longer than a preset's "
            f"sim.duration allows (3600 s), so `haptic-lab run` of this file does not reach "
            f"it: use a shorter span after a Reset."
        )
    return (
        f"Recorded in the live lab: the settings at the run's start (the reset) and every "
        f"change since ([[changes]]); `haptic-lab run` of this file computes the whole run "
        f"(sim.duration = {steps * dt:g} s). {rows}, bit for bit."
    )


class FilesPanel:
    """The Preset and Export folders of ``panel`` (a :class:`~app.gui.LabGui`).

    The panel builds each folder where it belongs (:meth:`build_preset`,
    :meth:`build_export`); this class holds no state of its own besides its controls.
    """

    def __init__(self, server, sim, panel):
        self.server = server
        self.sim = sim
        self.panel = panel
        self._span_text = ""  # drawing loop only
        self._bytes_per_row: dict[str, float] = {}  # format -> measured (drawing loop only)
        self._size_calls = 0  # drawing loop only
        # meshes uploaded with a preset live here (an uploaded preset may name only these or
        # the bundled meshes: haptic_model.presets.check_untrusted_paths)
        self.mesh_dir = Path(tempfile.mkdtemp(prefix="haptic-lab-uploads-"))
        weakref.finalize(self, shutil.rmtree, self.mesh_dir, True)  # removed with the lab

    # ------------------------------------------------------------------ building
    def build_preset(self, gui) -> None:
        names = preset_names()
        cfg = self.panel.cfg
        initial = cfg.name if cfg.name in names else names[0]
        post = self.panel.post_call
        with gui.add_folder("Preset", expand_by_default=False):
            self.preset = gui.add_dropdown("preset", tuple(names), initial_value=initial)
            self.load_button = gui.add_button(
                "Load preset", hint="load the chosen preset and restart"
            )
            self.load_button.on_click(
                lambda ev: post(
                    lambda job, name=self.preset.value: self._load(
                        job, lambda: load_preset(bundled_preset(self._listed(name)))
                    ),
                    None,
                    ev,
                )
            )
            upload = gui.add_upload_button(
                "Open preset file…",
                mime_type=".toml,text/plain",
                hint="load a .toml preset from your computer",
            )
            upload.on_upload(
                lambda ev: post(
                    lambda job, f=upload.value: self._load(
                        job, lambda: load_uploaded_preset(f.content, mesh_dir=self.mesh_dir)
                    ),
                    None,
                    ev,
                )
            )
            save = gui.add_button(
                "Save preset",
                icon=Icon.DEVICE_FLOPPY,
                hint="download the current settings as .toml",
            )
            save.on_click(lambda ev: self.panel.submit_export(self._save_preset, ev.client))

    def build_export(self, gui) -> None:
        # the buttons come first and the texts that change (sizes, span held) after them, so
        # the buttons never move under the pointer
        with gui.add_folder("Export"):
            self.span = gui.add_dropdown(
                "span",
                tuple(SPANS),
                initial_value="all held",
                hint="how much of the run the CSV holds",
            )
            self.format = gui.add_dropdown(
                "format",
                FORMATS,
                initial_value=".csv",
                hint=".csv.gz: gzip, read as is by pandas.read_csv",
            )
            for h in (self.span, self.format):
                h.on_update(lambda _: self._show_sizes(self.sim.status(), force=False))
            csv = gui.add_button(
                "Download CSV",
                icon=Icon.DOWNLOAD,
                hint="the chosen span of the run since the last reset, with "
                "the .toml that reproduces it",
            )
            csv.on_click(lambda ev: self.panel.submit_export(self._download_csv, ev.client))
            headless = gui.add_button(
                "Run headless and download",
                hint="simulate the current settings for the preset's duration at full speed",
            )
            headless.on_click(lambda ev: self.panel.submit_export(self._run_headless, ev.client))
            replay = gui.add_button(
                "Download replay (.zip)",
                icon=Icon.MOVIE,
                hint="the run since the reset as a viser recording that "
                "plays in a browser without Python (app/replay.py)",
            )
            replay.on_click(
                lambda ev: self.panel.submit_export(
                    lambda client: download_replay(self.server, self.sim, client), ev.client
                )
            )
            self.size_md = gui.add_markdown("")
            self.span_md = gui.add_markdown("")

    # ------------------------------------------------------------------ presets (panel worker)
    def _listed(self, name) -> str:
        """``name`` when it is one of the dropdown's listed bundled presets; else PresetError
        (a crafted message could name any path on the server)."""
        if not isinstance(name, str) or name not in self.preset.options:
            raise PresetError(
                f"preset = {str(name)[:80]!r} is not allowed: choose one of the "
                f"listed presets {list(self.preset.options)}"
            )
        return name

    def _load(self, job, read) -> None:
        try:
            cfg = read()
            self.sim.set_config(cfg, reset=True)
        except Exception as exc:
            self.panel.refuse("preset", exc, job.client, title="Preset not loaded")
            return
        self.panel.adopt(cfg, replaced=True)
        self.panel.note_accepted()
        clear_caches()  # the replaced preset's mesh grids are not kept
        notify(
            self.server,
            job.client,
            "Preset loaded",
            f"{cfg.name}: {cfg.description}",
            color="blue",
            seconds=4.0,
        )

    # ------------------------------------------------------------------ exports (export pool)
    def _save_preset(self, client) -> None:
        cfg = self.panel.cfg
        name = (cfg.name or "haptic-lab").replace("/", "_") + ".toml"
        send_download(self.server, client, name, dumps_preset(cfg).encode("utf-8"))

    def _send_run(self, client, run, name: str) -> None:
        """Send a run as two downloads: the CSV (gzip when ``name`` ends in .gz) and the
        preset .toml that reproduces it."""
        from haptic_model.run import sidecar_path

        with tempfile.TemporaryDirectory(prefix="haptic-lab-") as tmp:
            path = run.to_csv(Path(tmp) / name)
            csv_bytes = path.read_bytes()
            toml = sidecar_path(path)
            toml_bytes = toml.read_bytes()
        send_download(self.server, client, name, csv_bytes)
        send_download(self.server, client, toml.name, toml_bytes)

    def export_run(self, span: str | None = None):
        """The Run "Download CSV" sends for ``span`` (a key of :data:`SPANS`; default the
        dropdown's): the rows held, with the config that reproduces them and a description
        saying which rows the CSV holds."""
        import dataclasses

        seconds = SPANS[span or self.span.value]
        dt = self.sim.config.sim.dt
        run = self.sim.recorded_run(None if seconds is None else int(round(seconds / dt)))
        if len(run) == 0:
            raise ValueError("nothing to export yet: the run has no rows (press Play)")
        desc = run.config.description.strip()
        note = export_note(run)
        run.config = dataclasses.replace(
            run.config, description=f"{desc}\n\n{note}" if desc else note
        )
        return run

    def _download_csv(self, client) -> None:
        note = notify(
            self.server,
            client,
            "Preparing CSV…",
            f"{self.span.value} of the run since the reset, as {self.format.value}",
            color="blue",
            seconds=None,
            loading=True,
        )
        try:
            run = self.export_run()
            self._send_run(
                client, run, CSV_NAME + (".gz" if self.format.value == ".csv.gz" else "")
            )
            a, b = run.meta.get("span", (0.0, 0.0))
            first = run.meta.get("first_step", 0)
            extra = f" (the run's first {first} rows are not in it)" if first else ""
            if not run.meta.get("reproducible", True):
                extra += "; a guide drag: the .toml says how to replay it"
            notify(
                self.server,
                client,
                "CSV ready",
                f"{len(run)} rows, t = {a:.3f} … {b:.3f} s{extra}",
                color="green",
                seconds=5.0,
            )
        except Exception as exc:
            notify(self.server, client, "CSV not written", str(exc))
        finally:
            for n in note:
                n.remove()

    def _run_headless(self, client) -> None:
        from haptic_model.simulation import simulate

        cfg = copy.deepcopy(self.panel.cfg)
        note = notify(
            self.server,
            client,
            "Running headless…",
            f"{cfg.name}: {cfg.sim.duration:g} s at full speed",
            color="blue",
            seconds=None,
            loading=True,
        )
        try:
            t = time.perf_counter()
            run = simulate(cfg, duration=cfg.sim.duration)
            wall = time.perf_counter() - t
            self._send_run(client, run, HEADLESS_NAME)
            tail = f" — DIVERGED: {run.diverged}" if run.diverged else ""
            notify(
                self.server,
                client,
                "Headless run ready",
                f"{len(run)} rows, {cfg.sim.duration:g} s simulated in {wall:.2f} s{tail}",
                color="orange" if run.diverged else "green",
                seconds=6.0,
            )
        except Exception as exc:
            notify(self.server, client, "Headless run failed", str(exc))
        finally:
            for n in note:
                n.remove()

    # ------------------------------------------------------------------ status (draw loop)
    def update_span(self, st: dict, dt: float) -> None:
        """What the log holds, shown above the export buttons, and the size of each export
        choice (at the status rate, 4 Hz; the bytes per row are measured every
        :data:`SIZE_EVERY` calls, 15 s)."""
        a, b = st.get("span", (0.0, st["t"]))
        rows = int(round((b - a) / dt))
        span = (
            f"The log holds **t = {a:.2f} … {b:.2f} s** ({rows} rows; a ring buffer of "
            f"the last {st['window']:g} s since the reset)."
        )
        if span != self._span_text:
            self.span_md.content = span
            self._span_text = span
        self._size_calls += 1
        self._show_sizes(st, force=self._size_calls % SIZE_EVERY == 1)

    def measure_bytes_per_row(self) -> dict[str, float]:
        """Bytes per CSV row of each format, measured by encoding the last
        :data:`SIZE_SAMPLE` rows held (plain and gzip)."""
        import gzip

        run = self.sim.recorded_run(SIZE_SAMPLE)
        if len(run) == 0:
            return {}
        plain = run.csv_bytes()  # encoded once; the .csv.gz is its gzip (as Run.csv_bytes)
        sizes = {".csv": len(plain), ".csv.gz": len(gzip.compress(plain, compresslevel=6, mtime=0))}
        return {fmt: sizes[fmt] / len(run) for fmt in FORMATS}

    def export_sizes(self, st: dict | None = None) -> dict[tuple[str, str], int]:
        """Estimated bytes of every (span, format) choice: rows of the span x the measured
        bytes per row of the format."""
        st = st or self.sim.status()
        if not self._bytes_per_row:
            self._bytes_per_row = self.measure_bytes_per_row()
        dt = self.sim.config.sim.dt
        a, b = st.get("span", (0.0, st["t"]))
        held = int(round((b - a) / dt))
        out = {}
        for span, seconds in SPANS.items():
            rows = held if seconds is None else min(held, int(round(seconds / dt)))
            for fmt, bpr in self._bytes_per_row.items():
                out[(span, fmt)] = int(rows * bpr)
        return out

    def _show_sizes(self, st: dict, force: bool) -> None:
        if force or not self._bytes_per_row:
            self._bytes_per_row = self.measure_bytes_per_row()
        if not self._bytes_per_row:
            text = "Sizes: (nothing held yet)"
        else:
            sizes = self.export_sizes(st)
            span, fmt = self.span.value, self.format.value
            cells = " · ".join(
                ("**" if (s, f) == (span, fmt) else "") + f"{s} {f} ~ "
                f"{human_size(n)}" + ("**" if (s, f) == (span, fmt) else "")
                for (s, f), n in sizes.items()
            )
            text = f"Download size: {cells}"
        if text != getattr(self, "_size_text", ""):
            self.size_md.content = text
            self._size_text = text


__all__ = [
    "FilesPanel",
    "CSV_NAME",
    "HEADLESS_NAME",
    "SPANS",
    "FORMATS",
    "export_note",
    "human_size",
]
