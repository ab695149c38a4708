"""The live lab's exports and plots, from the server side (no browser).

Exports reproduce: the lab records every parameter change with its step, so the exported .toml
(the settings at the reset plus ``[[changes]]``) run headless gives the downloaded CSV bit for
bit. Also: the export's span and format choices and their sizes, gzip CSVs, the plots' data
(log |e| with the TBG law), the colour key, the glyphs, the typed number boxes and the preset
dropdown's check.
"""

from __future__ import annotations

import csv
import gzip
import io
import math

import numpy as np
import pytest
from labtools import PATIENCE, wait_for

from haptic_lab.files_panel import FORMATS, SPANS
from haptic_lab.gui import COLOUR_KEY, E_FLOOR, colour_key_html
from haptic_lab.server import Lab
from haptic_model.presets import load_preset
from haptic_model.run import sidecar_path
from haptic_model.simulation import simulate


@pytest.fixture(scope="module")
def lab():
    # a short ring buffer (2 s), so the export is the tail of a longer run
    from labtools import SocketTab

    lab = Lab.start("paper", host="127.0.0.1", port=0, window=2.0, speed=math.inf)
    tab = SocketTab(lab.url)  # the lab draws (plots, sizes) only while a tab is connected
    wait_for(lambda: lab.server.get_clients(), what="the tab to connect")
    yield lab
    tab.close()
    lab.close()


def handle(lab, key):
    return next(h for p, h in lab.gui.params if p.key == key)


def csv_rows(data: bytes) -> tuple[list[str], np.ndarray]:
    """Header and numeric rows of a CSV (the phase letters as 0/1/2)."""
    rows = list(csv.reader(io.StringIO(data.decode("utf-8"))))
    header = rows[0]
    ip = header.index("phase")
    body = [[("abc".index(v) if i == ip else float(v)) for i, v in enumerate(r)] for r in rows[1:]]
    return header, np.array(body, dtype=float)


def run_rows(run, header) -> np.ndarray:
    return np.column_stack([run[c] for c in header])


def export(lab, tmp_path, span="all held", name="lab.csv"):
    run = lab.gui.files.export_run(span)
    path = run.to_csv(tmp_path / name)
    return run, path


# ----------------------------------------------------------------------------- reproduce


def test_an_export_with_two_slider_changes_reproduces_bit_for_bit(lab, tmp_path):
    """Play, change k and t_b through the panel's job path mid-run, export: simulate() of the
    exported .toml gives the CSV's rows exactly (the CSV is the tail of a longer run)."""
    sim = lab.sim
    sim.reset()
    sim.play()
    assert lab.gui.wait_idle(PATIENCE)
    wait_for(lambda: sim.status()["t"] > 0.8, what="0.8 s of run")
    handle(lab, "object.k").value = 300.0  # as the browser would: fires on_update -> job
    assert lab.gui.wait_idle(PATIENCE)
    wait_for(lambda: sim.status()["t"] > 1.6, what="1.6 s of run")
    handle(lab, "tbg.t_b").value = 2.0
    assert lab.gui.wait_idle(PATIENCE)
    wait_for(lambda: sim.status()["t"] > 3.0, what="3 s of run")
    sim.pause()
    assert lab.gui.wait_idle(PATIENCE)
    run, path = export(lab, tmp_path)
    cfg = load_preset(sidecar_path(path))
    steps = [c.step for c in cfg.changes]
    assert [c.set for c in cfg.changes] == [{"object.k": 300.0}, {"tbg.t_b": 2.0}]
    assert [c.rearm for c in cfg.changes] == [False, True]  # t_b re-arms the TBG
    assert 800 <= steps[0] < steps[1] and run.meta["first_step"] > steps[1] - 2000
    assert cfg.object.k != 300.0 and cfg.tbg.t_b != 2.0  # the settings at the reset
    assert run.meta["first_step"] > 0  # the ring buffer dropped the first rows
    header, held = csv_rows(path.read_bytes())
    again = simulate(cfg)
    assert len(again) == run.meta["steps"]
    np.testing.assert_array_equal(run_rows(again, header)[-len(held) :], held)
    desc = cfg.description
    assert f"rows {run.meta['first_step']} ... {run.meta['steps'] - 1}" in desc
    assert "bit for bit" in desc
    sim.play()


def test_a_rearm_and_a_reset_are_recorded(lab, tmp_path):
    sim = lab.sim
    sim.pause()
    sim.reset()
    sim.step_once(300)
    sim.rearm()  # the Re-arm button: a change with no settings
    sim.step_once(200)
    assert sim.wait_idle(PATIENCE)
    run, path = export(lab, tmp_path)
    cfg = load_preset(sidecar_path(path))
    assert [(c.step, c.set, c.rearm) for c in cfg.changes][-1] == (300, {}, True)
    header, held = csv_rows(path.read_bytes())
    np.testing.assert_array_equal(run_rows(simulate(cfg), header), held)
    assert run.armings.tolist()[:2] == [0.0, pytest.approx(0.3)]
    sim.reset()  # a reset starts a new record
    sim.step_once(10)
    assert sim.wait_idle(PATIENCE)
    assert lab.gui.files.export_run("all held").config.changes == []
    sim.play()


def test_a_guide_drag_export_says_it_cannot_be_reproduced(lab, tmp_path):
    sim = lab.sim
    sim.pause()
    assert lab.gui.wait_idle(PATIENCE)
    handle(lab, "trajectory.r")  # exists
    from haptic_model.presets import apply_overrides

    cfg = apply_overrides(lab.gui.cfg, [("trajectory.kind", "external")])
    sim.set_config(cfg, reset=True)
    sim.step_once(50)
    assert sim.wait_idle(PATIENCE)
    run, path = export(lab, tmp_path)
    desc = load_preset(sidecar_path(path)).description
    assert "NOT reproducible" in desc and "kind = 'replay'" in desc
    header, _ = csv_rows(path.read_bytes())
    assert {"t", "x_d", "y_d", "z_d", "f_d"} <= set(header)  # what a replay needs
    sim.set_config(lab.gui.cfg, reset=True)  # back to the panel's settings
    sim.play()
    assert lab.gui.wait_idle(PATIENCE)


# ----------------------------------------------------------------------------- small exports


def test_export_spans_formats_and_sizes(lab, tmp_path):
    sim = lab.sim
    wait_for(lambda: sim.status()["t"] > 2.5, what="a full ring buffer")
    sim.pause()
    assert lab.gui.wait_idle(PATIENCE)
    files = lab.gui.files
    dt = sim.config.sim.dt
    short = files.export_run("last 10 s")  # more than the 2 s ring: all it holds
    assert len(short) == round(2.0 / dt)
    sizes = files.export_sizes()
    assert set(sizes) == {(s, f) for s in SPANS for f in FORMATS}
    run, plain = export(lab, tmp_path, "all held", "a.csv")
    _, gz = export(lab, tmp_path, "all held", "a.csv.gz")
    assert gzip.decompress(gz.read_bytes()) == plain.read_bytes()
    assert sidecar_path(gz).name == "a.toml"
    for fmt, path in ((".csv", plain), (".csv.gz", gz)):
        est = sizes[("all held", fmt)]
        assert abs(est - path.stat().st_size) < 0.1 * path.stat().st_size, (fmt, est)
    assert gz.stat().st_size < 0.6 * plain.stat().st_size
    text = files.size_md.content
    assert "last 10 s .csv" in text and ("kB" in text or "MB" in text)
    sim.play()


def test_the_status_re_encodes_the_size_sample_only_every_size_every_updates(lab, monkeypatch):
    """The sizes shown follow the status (4 Hz) but the CSV sample behind the bytes per row is
    encoded once per SIZE_EVERY updates (the drawing loop's cost), counted, not timed."""
    from haptic_lab.files_panel import SIZE_EVERY

    files = lab.gui.files
    calls = {"update": 0, "measure": 0}
    update, measure = files.update_span, files.measure_bytes_per_row

    def counted_update(*a, **k):
        calls["update"] += 1
        return update(*a, **k)

    def counted_measure():
        calls["measure"] += 1
        return measure()

    monkeypatch.setattr(files, "measure_bytes_per_row", counted_measure)
    monkeypatch.setattr(files, "update_span", counted_update)
    st, dt = lab.sim.status(), lab.sim.config.sim.dt
    for _ in range(3 * SIZE_EVERY):
        files.update_span(st, dt)
    assert calls["update"] >= 3 * SIZE_EVERY
    assert 1 <= calls["measure"] <= calls["update"] // SIZE_EVERY + 1
    assert SIZE_EVERY >= 20  # at 4 Hz: a new measure every 5 s or longer


def test_run_to_csv_gz_is_read_back_equal(tmp_path):
    run = simulate(load_preset("paper"), duration=0.3)
    path = run.to_csv(tmp_path / "x.csv.gz")
    assert (tmp_path / "x.toml").exists() and not (tmp_path / "x.csv").exists()
    assert path.read_bytes()[:2] == b"\x1f\x8b"  # gzip
    header, rows = csv_rows(gzip.decompress(path.read_bytes()))
    np.testing.assert_array_equal(rows, run_rows(run, header))
    pd = pytest.importorskip("pandas")
    df = pd.read_csv(path)
    np.testing.assert_array_equal(df["f_r"].to_numpy(), run["f_r"])
    plain = run.to_csv(tmp_path / "y.csv")
    assert plain.read_bytes()[:1] == b"t"  # plain CSV unless .gz is asked


# ----------------------------------------------------------------------------- plots


def test_the_log_plot_shows_the_tbg_law_of_the_logged_arming(lab):
    sim = lab.sim
    sim.pause()
    sim.reset()
    sim.step_once(700)
    assert lab.gui.wait_idle(PATIENCE)
    handle(lab, "tbg.t_b").value = 0.4  # re-arms the TBG at step 700: t0 = 0.7 s
    assert lab.gui.wait_idle(PATIENCE)
    sim.step_once(500)
    assert sim.wait_idle(PATIENCE)
    w = sim.window(0.6)  # 600 rows: no decimation, t0 ... t0 + t_b on the grid
    data = lab.gui.plot_series(w)["norm"]
    assert lab.gui.e_log
    assert np.all(data["|e|"] >= E_FLOOR)  # a log axis needs positive values
    t, law = data["t"], data["TBG law"]
    cfg = sim.config.tbg
    e = np.sqrt(w["e_x"] ** 2 + w["e_y"] ** 2 + w["e_z"] ** 2) * 1e6
    t0 = float(w["t0"][-1])
    assert t0 == pytest.approx(0.7)
    i0 = int(np.argmin(np.abs(w["t"] - t0)))
    ib = int(np.argmin(np.abs(t - (t0 + cfg.t_b))))
    assert abs(t[ib] - (t0 + cfg.t_b)) < 1e-9, "the decimated time axis holds t0 + t_b"
    closed = e[i0] * (cfg.delta / (1.0 + cfg.delta)) ** cfg.alpha0  # xi(t_b) = 1
    assert law[ib] == pytest.approx(closed, rel=1e-9)
    assert law[np.argmin(np.abs(t - t0))] == pytest.approx(e[i0], rel=1e-9)  # starts at e(t0)
    assert np.all(np.isnan(law[t > t0 + cfg.t_b + 1e-9]))  # only over t0 ... t0 + t_b
    # the panel sent it: log scale, a range of whole decades that holds the data
    lab.gui.update_plots(w)
    y = lab.gui.plot_norm.scales["y"]
    assert y["distr"] == 3
    lo, hi = y["range"]
    assert lo <= np.min(data["|e|"]) and hi >= np.max(data["|e|"])
    assert math.log10(lo) == round(math.log10(lo))
    sim.play()


def test_every_plot_has_axis_labels_with_units(lab):
    for plot in (lab.gui.plot_norm, lab.gui.plot_e, lab.gui.plot_ef, lab.gui.plot_f):
        x_axis, y_axis = plot.axes[0], plot.axes[1]
        assert x_axis["label"] == "t [s]"
        assert "[" in y_axis["label"] and y_axis["label"].endswith("]"), y_axis
    assert lab.gui.plot_norm.axes[1]["label"] == "|e| [µm]"


def test_the_latest_values_are_written_under_each_plot(lab):
    n = lab.gui.plot_updates
    wait_for(lambda: lab.gui.plot_updates > n + 2, what="plot updates")
    for md in (lab.gui.norm_md, lab.gui.e_md, lab.gui.ef_md, lab.gui.f_md):
        assert "latest" in md.content and "--" not in md.content
        assert any(ch.isdigit() for ch in md.content)


def test_the_colour_key_matches_what_the_scene_draws(lab):
    html = colour_key_html()
    sc = lab.scene
    drawn = {
        "f_r": sc.arrow_fr,
        "f_d": sc.arrow_fd,
        "f_T": sc.arrow_fT,
        "x_d": sc.xd_marker,
        "trail": sc.trail,
        "desired": sc.path,
        "local": sc.local_marker,
    }
    for what, _, _rgb in COLOUR_KEY:
        key = what.split()[0]
        node = drawn[key]
        colour = getattr(node, "color", None)
        if colour is None:
            colour = node.colors
        colour = tuple(int(c) for c in np.asarray(colour).reshape(-1, 3)[0])
        hexed = "#{:02x}{:02x}{:02x}".format(*colour)
        assert f"data-key='{key}' data-colour='{hexed}'" in html, (key, hexed)
    assert lab.gui.colour_key.content == html


SAFE = set("…—–₀₁₂₃")


def _unsafe(text: str) -> set[str]:
    """Characters beyond Latin-1, Greek and a few punctuation marks every font has."""
    return {
        ch for ch in text if ord(ch) > 0xFF and not 0x370 <= ord(ch) <= 0x3FF and ch not in SAFE
    }


def test_status_and_labels_use_glyphs_every_default_font_has(lab):
    st = dict(
        lab.sim.status(),
        lagging=True,
        diverged="a joint exceeded the maximum joint speed",
        playing=False,
        error="",
    )
    texts = [
        lab.gui.status_text(st, lab.sim.latest()),
        lab.gui.status_text(dict(st, lagging=False, diverged=""), lab.sim.latest()),
    ]
    assert "PAUSED" in texts[-1] and "WARNING: cannot keep up" in texts[0]
    texts += [h.label for _, h in lab.gui.params] + [t.label for t in lab.gui.texts.values()]
    texts += [lab.gui.files.size_md.content, lab.gui.files.span_md.content]
    texts += [p.title for p in (lab.gui.plot_norm, lab.gui.plot_e, lab.gui.plot_ef, lab.gui.plot_f)]
    texts += [s["label"] for p in (lab.gui.plot_norm, lab.gui.plot_e) for s in p.series]
    for text in texts:
        assert not _unsafe(text), (text, _unsafe(text))


# ----------------------------------------------------------------------------- typed numbers


@pytest.mark.parametrize(
    "typed, applied, shown",
    [
        ("2e-3", 0.002, "0.002"),
        ("1e9", None, None),  # out of range: refused with t_b's message
        ("abc", None, None),  # not a number
        (" 1.25 ", 1.25, "1.25"),
        ("nan", None, None),
    ],
)
def test_a_typed_number_is_read_as_the_number_it_is_or_refused(lab, typed, applied, shown):
    box = lab.gui.texts["tbg.t_b"]
    before = lab.sim.config.tbg.t_b
    refused = lab.gui.refused
    box.value = typed  # as the browser would
    assert lab.gui.wait_idle(PATIENCE)
    if applied is None:
        assert lab.gui.refused == refused + 1
        assert "t_b" in lab.gui.last_error
        assert lab.sim.config.tbg.t_b == before
        assert box.value == f"{before:.10g}"  # the box shows the value in force again
    else:
        assert lab.sim.config.tbg.t_b == applied
        assert box.value == shown
        assert handle(lab, "tbg.t_b").value == applied  # the slider follows
    if typed == "1e9":
        assert "1000000000" in lab.gui.last_error and "100" in lab.gui.last_error


def test_the_preset_dropdown_loads_only_its_listed_presets(lab, tmp_path):
    files = lab.gui.files
    evil = tmp_path / "evil.toml"
    evil.write_text((lab.gui.files.preset.value and "") + 'name = "evil"\n')
    refused = lab.gui.refused
    name = lab.sim.config.name
    files.preset.value = str(evil)  # a crafted message: a path, not a listed name
    files.load_button.value = True  # a click
    assert lab.gui.wait_idle(PATIENCE)
    assert lab.gui.refused == refused + 1
    assert "is not allowed" in lab.gui.last_error and "evil" in lab.gui.last_error
    assert lab.sim.config.name == name != "evil"
    files.preset.value = "paper"
