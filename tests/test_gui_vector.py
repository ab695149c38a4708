"""The lab's vector parameter (the initial offset) from the server side, no browser.

The offset is one text box ``x, y, z`` read on the server: each component as a typed number is
read (``1e-2`` is 0.01, never 12 as viser's own number boxes make it), and a wrong count, a
non-number, nan/inf or an offset out of range is refused with one line naming the parameter,
the value and what is allowed; the offset in force stays and is shown again, and the running
simulation runs on. No control of the panel is one of viser's number boxes.
"""

from __future__ import annotations

import numpy as np
import pytest
from labtools import PATIENCE, SocketTab, wait_for

from haptic_lab.server import Lab

KEY = "trajectory.initial_offset"
NUMBER_BOXES = ("add_number", "add_vector2", "add_vector3")


@pytest.fixture(scope="module")
def built():
    """The lab, with a tab connected (it draws only for one), and the labels of every viser
    number-box control built on the way (none should be)."""
    import viser

    boxes: list[str] = []
    with pytest.MonkeyPatch.context() as mp:
        for name in NUMBER_BOXES:
            original = getattr(viser.GuiApi, name)

            def spy(self, label, *args, _original=original, **kw):
                boxes.append(label)
                return _original(self, label, *args, **kw)

            mp.setattr(viser.GuiApi, name, spy)
        lab = Lab.start("paper", host="127.0.0.1", port=0)
        tab = SocketTab(lab.url)
        wait_for(lambda: lab.server.get_clients(), what="the tab to connect")
        wait_for(lambda: lab.scene.frames > 0, what="the lab to draw for the tab")
    yield lab, boxes
    tab.close()
    lab.close()


@pytest.fixture
def lab(built):
    return built[0]


def box(lab):
    return lab.gui.texts[KEY]


def offset(lab) -> tuple:
    return tuple(lab.sim.config.trajectory.initial_offset)


def runs_on(lab) -> None:
    """The simulation keeps running: time advances, playing, no error."""
    t0 = lab.sim.status()["t"]
    wait_for(lambda: lab.sim.status()["t"] > t0 + 0.05, what="the sim to run on")
    st = lab.sim.status()
    assert st["playing"] and st["alive"] and not st["error"], st


def type_offset(lab, text: str) -> None:
    box(lab).value = text  # as the browser would: fires on_update
    assert lab.gui.wait_idle(PATIENCE)


def test_no_control_is_one_of_viser_number_boxes(built):
    # viser's number boxes strip the "e" in the page: "1e-2" reaches the server as 12
    lab, boxes = built
    assert boxes == []
    assert lab.gui.texts[KEY] is next(h for p, h in lab.gui.params if p.key == KEY)


def test_the_offset_box_shows_the_preset_offset_as_x_y_z(lab):
    x, y, z = (float(c) for c in box(lab).value.split(","))
    assert (x, y, z) == offset(lab) == (0.02, 0.0, 0.0)  # presets/paper.toml


def test_a_typed_offset_in_scientific_notation_is_the_number_it_is(lab):
    lab.sim.play()
    applied = lab.gui.accepted
    type_offset(lab, "1e-2, 0, 0")
    assert offset(lab) == (0.01, 0.0, 0.0)  # 1e-2 m, not 12 m
    assert lab.gui.accepted == applied + 1
    assert box(lab).value == "0.01, 0, 0"
    type_offset(lab, "[0, -2.5e-3, 1E-3]")  # brackets and a capital E too
    assert offset(lab) == (0.0, -0.0025, 0.001)
    assert box(lab).value == "0, -0.0025, 0.001"
    runs_on(lab)


def test_a_reset_starts_the_tip_at_the_typed_offset(lab):
    # paper preset: starts on the plane z = z1 at rest, the offset in the tangent plane, so
    # e(0) = x(0) - x_d(0) is the typed offset itself
    type_offset(lab, "1e-2, -5e-3, 0")
    lab.sim.pause()
    lab.sim.reset()
    assert lab.sim.wait_idle(PATIENCE)
    lab.sim.step_once(1)
    assert lab.sim.wait_idle(PATIENCE)
    w = lab.sim.window(1.0)
    e0 = np.array([w["e_x"][0], w["e_y"][0], w["e_z"][0]])
    assert w["t"][0] == 0.0
    np.testing.assert_allclose(e0, [0.01, -0.005, 0.0], atol=2e-4)
    lab.sim.play()
    runs_on(lab)


@pytest.mark.parametrize(
    "typed, names",
    [
        ("abc", ["'abc'", "not a number", "3 finite numbers"]),
        ("1, 2", ["'1, 2'", "2 numbers", "3 finite numbers"]),
        ("1, 2, 3, 4", ["'1, 2, 3, 4'", "4 numbers", "3 finite numbers"]),
        ("0, 0, x", ["'0, 0, x'", "z = 'x'", "not a number"]),
        ("nan, 0, 0", ["'nan, 0, 0'", "x = 'nan'", "not finite"]),
        ("0, inf, 0", ["'0, inf, 0'", "y = 'inf'", "not finite"]),
        ("", ["nothing typed", "3 finite numbers"]),
        ("1e9, 0, 0", ["1000000000", "norm <= 0.1 m"]),  # out of range
        ("0.08, 0.08, 0", ["0.08", "norm <= 0.1 m"]),  # each in range, the norm not
    ],
)
def test_a_bad_offset_is_refused_with_its_message_and_the_old_one_kept(lab, typed, names):
    lab.sim.play()
    type_offset(lab, "0.015, 0, 0")
    before, refused = offset(lab), lab.gui.refused
    assert before == (0.015, 0.0, 0.0)
    type_offset(lab, typed)
    assert lab.gui.refused == refused + 1
    msg = lab.gui.last_error
    assert "\n" not in msg and "initial" in msg and "offset" in msg, msg  # names the parameter
    for name in names:  # the value and what is allowed
        assert name in msg, (name, msg)
    assert offset(lab) == before  # the offset in force is kept ...
    assert box(lab).value == "0.015, 0, 0"  # ... and shown again
    runs_on(lab)


def test_loading_a_preset_shows_its_offset_in_the_box(lab):
    type_offset(lab, "0, 0.01, 0")
    files = lab.gui.files
    files.preset.value = "paper"
    files.load_button.value = True  # a click
    assert lab.gui.wait_idle(PATIENCE)
    wait_for(lambda: offset(lab) == (0.02, 0.0, 0.0), what="the preset's offset")
    assert box(lab).value == "0.02, 0, 0"
