"""The live lab in real browser tabs: one frame shows one instant, every tab gets controls,
a reload keeps the view. Playwright (sync API) driving Debian's Chromium, rendering in
software; every wait is generous (a wait ends as soon as its condition holds)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from labtools import ARGS, CHROMIUM, PATIENCE, wait_for

from haptic_lab.scene import ARROW_OFFSET
from haptic_lab.server import Lab
from haptic_lab.tab_view import CAMERA_KEY

pytestmark = [pytest.mark.browser, pytest.mark.timeout(1200)]
PAGE_TIMEOUT = 240_000  # [ms] for each Playwright action
CONTROLS = "Time base generator"  # a folder label of the panel
TIP = "/phantom/visual/turret/proximal_link/distal_link/stylus_tip"

# In ONE evaluation (between two of the page's frames, so both come from the same applied
# batch): the drawn stylus tip (the URDF's stylus_tip frame as three.js holds it, in viser's
# world frame) and the start of the f_r arrow the page holds, with its visibility.
DRAWN = """(tip) => {
  const m = window.__viserMutable, tree = window.__viserSceneTree;
  if (!m || !tree) return null;
  const obj = m.nodeRefFromName[tip], root = m.nodeRefFromName[""];
  const fr = tree.getState()["/forces/f_r"];
  if (!obj || !root || !fr || !fr.message.props.points) return null;
  obj.updateWorldMatrix(true, false);
  const p = obj.getWorldPosition(obj.position.clone());
  root.worldToLocal(p);
  const a = fr.message.props.points;
  return {tip: [p.x, p.y, p.z], start: [a[0], a[1], a[2]], end: [a[3], a[4], a[5]],
          visible: fr.effectiveVisibility ?? fr.visibility};
}"""


@pytest.fixture(scope="module")
def lab():
    lab = Lab.start("paper", host="127.0.0.1", port=0)
    yield lab
    lab.close()


@pytest.fixture(scope="module")
def browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:  # pragma: no cover
        pytest.fail(f"playwright (python) is not installed: {exc}")
    if not Path(CHROMIUM).exists() and not shutil.which("chromium"):
        pytest.fail(f"Chromium not found at {CHROMIUM}")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        yield b
        b.close()


def open_tab(context, url):
    page = context.new_page()
    page.set_default_timeout(PAGE_TIMEOUT)
    page.goto(url)
    return page


def test_the_f_r_arrow_starts_at_the_drawn_stylus_in_every_frame(lab, browser):
    """Samples of a RUNNING lab, each read in one evaluation of the page: the arrow the page
    holds starts ARROW_OFFSET beside the tip of the stylus it draws (forward kinematics of
    the drawn pose: the URDF's stylus_tip frame), however far the device moved between
    samples."""
    context = browser.new_context(viewport={"width": 900, "height": 650})
    try:
        page = open_tab(context, lab.url)
        page.get_by_text(CONTROLS, exact=True).first.wait_for()
        wait_for(
            lambda: (page.evaluate(DRAWN, TIP) or {}).get("visible"),
            timeout=4 * PATIENCE,
            what="the f_r arrow on the page",
        )
        samples = []
        end_t = lab.sim.status()["t"] + 6.0  # six simulated seconds of a running lab
        while lab.sim.status()["t"] < end_t or len(samples) < 20:
            s = page.evaluate(DRAWN, TIP)
            if s and s["visible"]:
                samples.append(s)
            page.wait_for_timeout(150)
            if len(samples) > 200:
                break
        tips = np.array([s["tip"] for s in samples])
        starts = np.array([s["start"] for s in samples])
        assert np.ptp(tips, axis=0).max() > 5e-3, "the device did not move: not a running lab"
        gap = np.linalg.norm(starts - tips, axis=1)
        # f_r is drawn ARROW_OFFSET beside the tip (off the link), from the same row
        assert np.all(np.abs(gap - ARROW_OFFSET) < 1e-3), (gap.min(), gap.max(), len(gap))
    finally:
        context.close()


def test_three_tabs_of_one_browser_all_get_controls(lab, browser):
    context = browser.new_context(viewport={"width": 900, "height": 650})
    try:
        pages = [open_tab(context, lab.url) for _ in range(3)]
        for page in pages:
            page.get_by_text(CONTROLS, exact=True).first.wait_for(timeout=PAGE_TIMEOUT)
        wait_for(lambda: len(lab.server.get_clients()) >= 3, what="three connected tabs")
    finally:
        context.close()


# What the page shows: its camera's position and orbit target, in viser's world frame.
SHOWN = """() => {
  const m = window.__viserMutable;
  if (!m || !m.camera || !m.cameraControl || !m.nodeRefFromName[""]) return null;
  const root = m.nodeRefFromName[""];
  root.updateWorldMatrix(true, false);
  const p = root.worldToLocal(m.camera.position.clone());
  const t = root.worldToLocal(m.cameraControl.getTarget(m.camera.position.clone()));
  return {position: [p.x, p.y, p.z], look_at: [t.x, t.y, t.z]};
}"""
# The view the browser keeps for the lab (viser prefixes its localStorage keys).
STORED = """(key) => {
  for (const [k, v] of Object.entries(localStorage)) if (k.endsWith(key)) return v;
  return null;
}"""


def is_view(v, view, atol=2e-3) -> bool:
    """True when ``v`` (a dict with position and look_at, or None) is the view ``view``."""
    return (
        v is not None
        and np.allclose(v["position"], view[0], atol=atol)
        and np.allclose(v["look_at"], view[1], atol=atol)
    )


def shows(page, view) -> bool:
    return is_view(page.evaluate(SHOWN), view)


def stores(page, view) -> bool:
    text = page.evaluate(STORED, CAMERA_KEY)
    return text is not None and is_view(json.loads(text), view)


def test_a_reload_restores_the_view(lab, browser):
    """The user's view (moved away from the initial one) is what the reloaded page shows,
    what its tab reports, and what stays stored once the page has settled."""
    context = browser.new_context(viewport={"width": 900, "height": 650})
    try:
        page = open_tab(context, lab.url)
        page.get_by_text(CONTROLS, exact=True).first.wait_for()
        wait_for(lambda: len(lab.server.get_clients()) == 1, what="the tab to connect")
        (client,) = lab.server.get_clients().values()
        view = np.array([0.31, -0.52, 0.27]), np.array([0.10, 0.02, -0.08])
        wait_for(
            lambda: lab.tab_view(client.client_id).settled,
            timeout=4 * PATIENCE,
            what="the tab's view memory to be ready (none stored)",
        )
        init = lab.server.initial_camera
        wait_for(
            lambda: shows(page, (init.position, init.look_at)),
            timeout=4 * PATIENCE,
            what="the page to have moved itself to the initial view (its start-up)",
        )
        client.camera.position = tuple(view[0])  # as if the user had moved the view
        client.camera.look_at = tuple(view[1])  # (setting the position moves look_at)
        wait_for(lambda: shows(page, view), timeout=4 * PATIENCE, what="the page to show it")
        wait_for(lambda: stores(page, view), timeout=4 * PATIENCE, what="the view stored")
        before = set(lab.server.get_clients())
        page.reload()
        page.get_by_text(CONTROLS, exact=True).first.wait_for()

        def new_client():
            new = {k: c for k, c in lab.server.get_clients().items() if k not in before}
            return next(iter(new.values()), None)

        wait_for(lambda: new_client() is not None, what="the reloaded tab to connect")
        c = new_client()
        wait_for(
            lambda: lab.tab_view(c.client_id).settled,
            timeout=4 * PATIENCE,
            what="the reloaded tab to show the restored view",
        )
        wait_for(
            lambda: (
                shows(page, view)
                and is_view({"position": c.camera.position, "look_at": c.camera.look_at}, view)
            ),
            timeout=4 * PATIENCE,
            what="the reloaded tab to show the view it had",
        )
        assert stores(page, view), page.evaluate(STORED, CAMERA_KEY)
    finally:
        context.close()
