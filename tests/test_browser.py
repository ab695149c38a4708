"""The lab in a real browser: Playwright (sync API) driving Debian's Chromium.

Finds the sliders by their labels, changes them from the page and checks the simulation got
the new values, watches the plots update, downloads the CSV of the run and saves a screenshot
(also to docs/screenshot.png for the README). Chromium missing is a FAILURE, not a skip.
"""

from __future__ import annotations

import csv
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from labtools import ARGS, CHROMIUM, CONTRACT, PATIENCE, wait_for

from haptic_lab.server import Lab

# generous: headless Chromium renders in software, and a loaded machine makes it slower still
pytestmark = [pytest.mark.browser, pytest.mark.timeout(900)]
PAGE_TIMEOUT = 120_000  # [ms] for each Playwright action

DOCS_SHOT = Path(__file__).resolve().parents[1] / "docs" / "screenshot.png"


@pytest.fixture(scope="module")
def lab():
    lab = Lab.start("paper", host="127.0.0.1", port=0)
    yield lab
    lab.close()


@pytest.fixture(scope="module")
def page(lab):
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:  # pragma: no cover
        pytest.fail(f"playwright (python) is not installed: {exc}")
    if not Path(CHROMIUM).exists() and not shutil.which("chromium"):
        pytest.fail(
            f"Chromium not found at {CHROMIUM}: install Debian's chromium package "
            "(apt-get install chromium) to run the browser tests"
        )
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        context = browser.new_context(
            viewport={"width": 1500, "height": 950}, accept_downloads=True
        )
        page = context.new_page()
        page.set_default_timeout(PAGE_TIMEOUT)
        page.goto(lab.url)
        page.locator("label", has_text="t_b [s]").first.wait_for()
        yield page
        context.close()
        browser.close()


# One round trip per query: headless Chromium renders the scene in software (SwiftShader),
# so every Playwright action that waits on the page is slow; plain DOM lookups are not.
ROW = """const row = (t) => {
  const label = [...document.querySelectorAll('label')].find(l => l.textContent === t);
  return label ? label.closest('.mantine-Flex-root') : null;
};"""
FIND = (
    "(texts) => {"
    + ROW
    + """
  return texts.map(t => {
    const r = row(t);
    if (!r) return null;
    const shown = (sel) => [...r.querySelectorAll(sel)].filter(e => e.offsetParent !== null);
    return {texts: shown('input.mantine-TextInput-input').length,
            sliders: r.querySelectorAll('[role=slider]').length,
            numberboxes: shown('input.mantine-NumberInput-input').length,
            value: r.querySelector('input.mantine-TextInput-input')?.value};
  });
}"""
)
FOCUS = (
    "(text) => {"
    + ROW
    + """
  const el = row(text).querySelector('input.mantine-TextInput-input');
  el.scrollIntoView({block: 'center'});
  el.focus();
  el.select();
  return document.activeElement === el;
}"""
)


def find(page, *texts):
    return dict(zip(texts, page.evaluate(FIND, list(texts))))


def type_into(page, text: str, value: str) -> None:
    """Replace the text in the box labelled ``text`` by ``value``, as typed.

    (Typed text, not arrow keys: viser's viewer also moves the camera on arrow keys pressed
    over a slider thumb, which would spoil the screenshot.)
    """
    assert page.evaluate(FOCUS, text), text
    page.keyboard.insert_text(value)


def param(lab, key):
    return next(h for p, h in lab.gui.params if p.key == key)


def test_parameters_are_found_by_label_and_reach_the_sim(page, lab):
    labels = ("t_b [s]", "α₀ [-]", "δ [-]", "k stiffness [N/m]", "texture freq [Hz]")
    found = find(page, *labels)
    for text in labels:
        assert found[text] is not None, f"no control labelled {text!r}"
        assert found[text]["texts"] == 1, (text, found[text])
    sliders = find(page, "t_b slider", "k stiffness slider")
    for text, f in sliders.items():
        # the slider drags; its own number box (which reads "1e9" as 19) is hidden
        assert f is not None and f["sliders"] == 1 and f["numberboxes"] == 0, (text, f)
    assert float(found["t_b [s]"]["value"]) == lab.sim.config.tbg.t_b
    type_into(page, "t_b [s]", "1.5")
    wait_for(lambda: lab.sim.config.tbg.t_b == 1.5, what="t_b in the sim")
    type_into(page, "δ [-]", "0.02")
    wait_for(lambda: lab.sim.config.tbg.delta == 0.02, what="δ in the sim")
    type_into(page, "k stiffness [N/m]", "3.5e3")
    wait_for(lambda: lab.sim.config.object.k == 3500.0, what="k in the sim")
    type_into(page, "texture freq [Hz]", "40")
    wait_for(lambda: lab.sim.config.object.texture_freq == 40.0, what="texture freq in the sim")
    assert param(lab, "object.k").value == 3500.0
    assert param(lab, "tbg.t_b").value == 1.5  # the slider follows the typed value
    assert lab.gui.last_error == ""
    assert lab.sim.status()["playing"]


def test_typed_scientific_notation_is_the_number_it_is_or_refused(page, lab):
    """1e9 is refused (t_b's range), 2e-3 is 0.002, abc is refused: never another value."""
    before = lab.sim.config.tbg.t_b
    shown = lambda: find(page, "t_b [s]")["t_b [s]"]["value"]  # noqa: E731
    refused = lab.gui.refused
    type_into(page, "t_b [s]", "1e9")
    wait_for(lambda: lab.gui.refused == refused + 1, what="1e9 to be refused")
    assert "1000000000" in lab.gui.last_error and "t_b" in lab.gui.last_error
    assert lab.sim.config.tbg.t_b == before
    wait_for(lambda: shown() == f"{before:.10g}", what="the box to show t_b again")
    type_into(page, "t_b [s]", "2e-3")
    wait_for(lambda: lab.sim.config.tbg.t_b == 0.002, what="t_b = 0.002 in the sim")
    wait_for(lambda: shown() == "0.002", what="the box to show 0.002")
    type_into(page, "t_b [s]", "abc")
    wait_for(lambda: lab.gui.refused == refused + 2, what="abc to be refused")
    assert "not a number" in lab.gui.last_error
    assert lab.sim.config.tbg.t_b == 0.002
    wait_for(lambda: shown() == "0.002", what="the box to show 0.002 again")
    type_into(page, "t_b [s]", "1")  # back to the preset's value for the other tests
    wait_for(lambda: lab.sim.config.tbg.t_b == 1.0, what="t_b back to 1")
    lab.gui.last_error = ""


# the first input of a labelled row, whatever its kind (a text box, or viser's number boxes)
FOCUS_FIRST = (
    "(text) => {"
    + ROW
    + """
  const el = row(text).querySelector('input');
  el.scrollIntoView({block: 'center'});
  el.focus();
  el.select();
  return document.activeElement === el;
}"""
)
FIRST_VALUE = (
    "(text) => {"
    + ROW
    + """
  const el = row(text)?.querySelector('input');
  return el && el.offsetParent !== null ? el.value : null;
}"""
)
# number boxes of the page that are not a slider's own (hidden) one
NUMBER_BOXES = """() => [...document.querySelectorAll('input.mantine-NumberInput-input')]
  .filter(e => !e.closest('.mantine-NumberInput-root').previousElementSibling
    ?.classList.contains('mantine-Slider-root')).length"""
NOTES = """() => [...document.querySelectorAll('.mantine-Notification-root')]
  .map(n => n.textContent)"""


def test_a_typed_offset_is_read_on_the_server_as_the_numbers_it_is(page, lab):
    """A person types "1e-2, 0, 0" in the initial-offset box and presses Enter: the server
    holds 0.01 m (viser's own number boxes made it 12); "abc" shows the error on the page and
    the offset stays."""
    label = "initial offset [m]"
    offset = lambda: tuple(lab.sim.config.trajectory.initial_offset)  # noqa: E731
    shown = lambda: page.evaluate(FIRST_VALUE, label)  # noqa: E731
    page.get_by_text("Trajectory", exact=True).first.click()  # open its folder
    wait_for(lambda: shown() is not None, what="the offset box to show")
    try:
        assert offset() == (0.02, 0.0, 0.0) and float(shown().split(",")[0]) == 0.02
        assert page.evaluate(FOCUS_FIRST, label)
        page.keyboard.insert_text("1e-2, 0, 0")  # one input event (see type_into)
        page.keyboard.press("Enter")
        try:
            wait_for(lambda: offset() == (0.01, 0.0, 0.0))
        except AssertionError:
            raise AssertionError(f"the server holds {offset()} m, not (0.01, 0, 0)") from None
        wait_for(lambda: shown() == "0.01, 0, 0", what="the box to show 0.01, 0, 0")
        assert page.evaluate(NUMBER_BOXES) == 0  # none left that strips the "e"
        refused = lab.gui.refused
        assert page.evaluate(FOCUS_FIRST, label)
        page.keyboard.insert_text("abc")
        page.keyboard.press("Enter")
        wait_for(lambda: lab.gui.refused == refused + 1, what="abc to be refused")
        wait_for(
            lambda: any(
                "initial offset [m]" in n and "'abc' is not a number" in n and "3 finite" in n
                for n in page.evaluate(NOTES)
            ),
            what="the error message on the page",
        )
        assert offset() == (0.01, 0.0, 0.0)
        wait_for(lambda: shown() == "0.01, 0, 0", what="the box to show the offset again")
        assert lab.sim.status()["playing"]
    finally:
        box = lab.gui.texts.get("trajectory.initial_offset")
        if box is not None:
            box.value = "0.02, 0, 0"  # the preset's again
            assert lab.gui.wait_idle(PATIENCE)
        lab.gui.last_error = ""
        page.get_by_text("Trajectory", exact=True).first.click()  # close the folder


# the screen box of a labelled row's first element matching a selector (scrolled into view)
BOX = (
    "([text, sel]) => {"
    + ROW
    + """
  const el = row(text).querySelector(sel);
  el.scrollIntoView({block: 'center'});
  const r = el.getBoundingClientRect();
  return [r.x, r.y, r.width, r.height];
}"""
)


SHOWN = (
    "([text, sel]) => {"
    + ROW
    + """
  const el = row(text)?.querySelector(sel);
  return !!el && el.offsetParent !== null;
}"""
)


def open_folder(page, title: str, label: str, sel: str = "input") -> None:
    """Open the folder ``title`` by its header, until the row ``label`` shows ``sel``."""
    page.get_by_text(title, exact=True).first.click()
    wait_for(lambda: page.evaluate(SHOWN, [label, sel]), what=f"{title} to open")


def test_the_law_chosen_in_the_gains_folder_reaches_the_running_sim(page, lab):
    """Choose "hybrid" in the Gains folder's law dropdown: the server's law changes and the
    run goes on."""
    label = "control law"
    assert lab.sim.config.controller.law == "tbg"
    open_folder(page, "Gains", label)
    try:
        x, y, w, h = page.evaluate(BOX, [label, "input"])
        page.mouse.click(x + w / 2, y + h / 2)  # the dropdown opens
        page.get_by_role("option", name="hybrid", exact=True).click()
        wait_for(lambda: lab.sim.config.controller.law == "hybrid", what="the law on the server")
        assert page.evaluate(FIRST_VALUE, label) == "hybrid"
        t = lab.sim.status()["t"]
        wait_for(lambda: lab.sim.status()["t"] > t + 0.2, what="the run to go on")
        st = lab.sim.status()
        assert st["playing"] and not st["error"] and not st["diverged"], st
        assert lab.gui.last_error == ""
    finally:
        param(lab, "controller.law").value = "tbg"  # the preset's law again
        assert lab.gui.wait_idle(PATIENCE)
        page.get_by_text("Gains", exact=True).first.click()  # close the folder


def test_scrubbing_back_in_the_history_folder_resumes_from_there(page, lab):
    """Pause, drag the History slider back to about a third of the held window and press
    "Resume from here": the run restarts from that instant and plays."""
    label = "history t [s]"
    # (a click event on the button itself: a notification may lie over it on a slow page)
    page.get_by_role("button", name="Pause", exact=True).dispatch_event("click")
    wait_for(lambda: not lab.sim.status()["playing"], what="the run to pause")
    open_folder(page, "History", label, ".mantine-Slider-root")
    try:
        t_paused = lab.sim.status()["t"]
        wait_for(lambda: not lab.history.slider.disabled, what="the slider to be enabled")
        wait_for(lambda: lab.history.slider.max > t_paused - 0.01, what="its range")
        lo, hi = lab.sim.held(restorable=True)
        x, y, w, h = page.evaluate(BOX, [label, ".mantine-Slider-root"])
        page.mouse.click(x + 0.35 * w, y + h / 2)  # a click on the track: scrubbed back
        wait_for(lambda: lab.history.cursor() is not None, what="the cursor to move back")
        k = lab.history.cursor()
        dt = lab.sim.config.sim.dt
        # about a third into the held window (it may start after 0: the ring buffer)
        assert lo <= k < lo + 0.6 * (hi - lo), (k, lo, hi)
        assert not lab.sim.status()["playing"]
        page.get_by_role("button", name="Resume from here").dispatch_event("click")
        wait_for(lambda: lab.sim.status()["playing"], what="the run to play again")
        t_resumed = lab.sim.status()["t"]
        assert k * dt <= t_resumed < t_paused  # restarted from the scrubbed instant
        wait_for(lambda: lab.sim.status()["t"] > t_resumed + 0.2, what="the run to go on")
        assert lab.history.cursor() is None and not lab.sim.status()["error"]
    finally:
        lab.sim.play()
        page.get_by_text("History", exact=True).first.click()  # close the folder


OVER = """() => {
  const over = document.querySelector('.uplot .u-over');
  over.scrollIntoView({block: 'center'});
  const r = over.getBoundingClientRect();
  return [r.x, r.y, r.width, r.height];
}"""
LEGENDS = """() => [...document.querySelectorAll('.uplot')].map(u =>
  [...u.querySelectorAll('.u-legend .u-value')].map(e =>
    [e.textContent, getComputedStyle(e).display !== 'none']))"""


def test_plot_legends_show_numbers_never_dashes(page, lab):
    x, y, w, h = page.evaluate(OVER)
    page.mouse.move(x + 0.7 * w, y + 0.5 * h)  # the cursor on the first plot

    def hovered_numbers():
        page.wait_for_timeout(200)
        first = page.evaluate(LEGENDS)[0]
        return all(shown for _, shown in first) and all(
            _is_number(v) for v, _ in first[:2]
        )  # t [s] and |e| at the cursor

    wait_for(hovered_numbers, what="the hovered legend to show numbers")
    for plot in page.evaluate(LEGENDS):  # nowhere a visible "--"
        assert all(not shown or _is_number(v) for v, shown in plot), plot
    page.mouse.move(5, 5)  # off the plots: the latest values are written under each
    latest = page.evaluate("""() => [...document.querySelectorAll('small')]
      .map(e => e.textContent).filter(t => t.startsWith('latest'))""")
    assert len(latest) == 4 and all(
        "--" not in t and any(c.isdigit() for c in t) for t in latest
    ), latest
    for plot in page.evaluate(LEGENDS):
        assert not any(shown for v, shown in plot if not _is_number(v)), plot


def _is_number(text: str) -> bool:
    try:
        float(text.replace(",", ""))
    except ValueError:
        return False
    return True


LAST_X = """() => Object.values(window.__viserTestpoints?.uplots ?? {})
  .map(u => u.chart.data[0][u.chart.data[0].length - 1])"""
PIXELS = """() => [...document.querySelectorAll('.uplot canvas')].map(c => c.toDataURL())"""


def test_plots_update(page, lab):
    t1 = lab.sim.window(1.0)["t"][-1]
    n1 = lab.gui.plot_updates
    xs1, px1 = page.evaluate(LAST_X), page.evaluate(PIXELS)
    assert len(px1) >= 3 and len(xs1) >= 3  # three uPlot charts on the page
    # sim side: the data flows on and the panel sends new plot data
    wait_for(lambda: lab.sim.window(1.0)["t"][-1] > t1 + 0.5, what="the sim to run on")
    wait_for(lambda: lab.gui.plot_updates >= n1 + 5, what="five plot updates")

    # page side: every chart's data and pixels move on
    def moved():
        page.wait_for_timeout(250)  # let the page draw between looks
        xs2, px2 = page.evaluate(LAST_X), page.evaluate(PIXELS)
        return (
            len(xs1) == len(xs2)
            and all(b > a for a, b in zip(xs1, xs2))
            and all(a != b for a, b in zip(px1, px2))
        )

    wait_for(moved, what="every chart's data and pixels to move on")


def test_download_csv(page, lab, tmp_path):
    downloads = []
    page.on("download", downloads.append)
    # a fresh run (Reset), so the export holds it all: a slow machine may have run the lab
    # past its 120 s ring buffer by now
    lab.sim.reset()
    assert lab.sim.wait_idle(PATIENCE)
    wait_for(lambda: lab.sim.status()["t"] > 1.0, what="a second of the new run")
    t_before = lab.sim.status()["t"]
    page.get_by_role("button", name="Download CSV").click()
    want = {"haptic-lab-run.csv", "haptic-lab-run.toml"}
    wait_for(
        lambda: want <= {d.suggested_filename for d in downloads} or page.wait_for_timeout(100),
        timeout=PAGE_TIMEOUT / 1000,
        what="the CSV and its .toml",
    )
    t_after = lab.sim.status()["t"]
    by_name = {d.suggested_filename: d for d in downloads}
    assert set(by_name) == {"haptic-lab-run.csv", "haptic-lab-run.toml"}, list(by_name)
    path = tmp_path / "run.csv"
    by_name["haptic-lab-run.csv"].save_as(path)
    by_name["haptic-lab-run.toml"].save_as(tmp_path / "run.toml")
    assert "[tbg]" in (tmp_path / "run.toml").read_text()
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    for c in CONTRACT:
        assert c in header, c
    dt = lab.sim.config.sim.dt
    # one row per control step since the reset: the run held once the button was pressed
    assert t_before - 0.05 <= len(body) * dt <= t_after + dt, (len(body), t_before, t_after)
    t = [float(r[header.index("t")]) for r in body]
    assert t[0] == 0.0 and all(b > a for a, b in zip(t, t[1:]))
    assert {r[header.index("phase")] for r in body} <= {"a", "b", "c"}


def test_run_headless_and_download(page, lab, tmp_path):
    downloads = []
    page.on("download", downloads.append)
    t = lab.sim.status()["t"]
    page.get_by_role("button", name="Run headless and download").click()
    want = {"haptic-lab-headless.csv", "haptic-lab-headless.toml"}
    wait_for(
        lambda: want <= {d.suggested_filename for d in downloads} or page.wait_for_timeout(100),
        timeout=PAGE_TIMEOUT / 1000,
        what="the headless CSV and its .toml",
    )
    by_name = {d.suggested_filename: d for d in downloads}
    # (a late download of an earlier test may arrive here too: only these two are new)
    assert set(by_name) - {"haptic-lab-run.csv", "haptic-lab-run.toml"} == want
    path = tmp_path / "headless.csv"
    by_name["haptic-lab-headless.csv"].save_as(path)
    with open(path, newline="") as fh:
        n = sum(1 for _ in fh) - 1
    cfg = lab.sim.config
    assert n == round(cfg.sim.duration / cfg.sim.dt)  # the preset's duration, in full
    assert lab.sim.status()["t"] > t and lab.sim.status()["playing"]  # the live view ran on


def test_screenshot_shows_device_and_surface(page, lab, tmp_path):
    # close the notifications (e.g. headless Chromium's software-WebGL notice) and scroll the
    # control panel back to the status and plots
    page.evaluate("""() => {
      document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click());
      document.querySelectorAll('*').forEach(e => { if (e.scrollTop > 0) e.scrollTop = 0; });
    }""")
    page.wait_for_timeout(1500)
    assert page.locator("canvas").first.is_visible()
    shot = tmp_path / "lab.png"
    page.screenshot(path=str(shot))
    if os.environ.get("HAPTIC_LAB_UPDATE_DOCS"):  # refresh the README's picture on request
        DOCS_SHOT.parent.mkdir(exist_ok=True)
        shutil.copyfile(shot, DOCS_SHOT)
    assert shot.stat().st_size > 50_000  # a rendered scene, not a blank page
    assert lab.scene.frames > 0 and lab.draw_error == ""
    assert lab.scene.surface_handle.visible and len(lab.scene.base_vertices) > 100
    # the device and the surface are really in the picture: hiding either changes many pixels
    lab.sim.pause()
    assert lab.gui.wait_idle(PATIENCE)
    page.wait_for_timeout(800)
    still = tmp_path / "still.png"
    page.screenshot(path=str(still))
    for handle in (lab.scene.phantom_frame, lab.scene.surface_handle):
        handle.visible = False
        hidden = tmp_path / f"hidden-{handle.name.strip('/')}.png"
        try:  # the page renders the change when it gets to it
            wait_for(
                lambda h=hidden: _shot_changed(page, still, h) > 0.01,
                what=f"hiding {handle.name} to change many pixels",
            )
        finally:
            handle.visible = True
        page.wait_for_timeout(1200)
    lab.sim.play()


def _shot_changed(page, still: Path, path: Path) -> float:
    """A new screenshot at ``path`` after a short wait: its changed fraction against still."""
    page.wait_for_timeout(300)
    page.screenshot(path=str(path))
    return _changed_fraction(still, path)


def _changed_fraction(a: Path, b: Path) -> float:
    """Share of the 3-D view's pixels (left 70 % of the page) that differ between two shots."""
    from PIL import Image

    ia = np.asarray(Image.open(a).convert("RGB"), dtype=int)
    ib = np.asarray(Image.open(b).convert("RGB"), dtype=int)
    w = int(ia.shape[1] * 0.7)
    diff = np.abs(ia[:, :w] - ib[:, :w]).sum(axis=2) > 30
    return float(diff.mean())
