"""A tab's view across a reload, without a browser: a fake tab that moves its camera the way
viser's page does while it starts (viser's default view, then the lab's initial view, which
can come after the stored view was put back) and reports it, as viser does, by replacing the
server's camera state with what it shows."""

from __future__ import annotations

import contextlib
import json

import numpy as np
import pytest

from haptic_lab.tab_view import (
    CAMERA_KEY,
    RESTORE_REPORTS,
    RESTORE_TRIES,
    TabView,
    parse_view,
)

DEFAULT = {"position": [3.0, 3.0, 3.0], "look_at": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0]}
INITIAL = {"position": [0.56, -0.44, 0.14], "look_at": [0.12, 0.04, -0.10], "up": [0, 0, 1.0]}
STORED = {"position": [0.31, -0.52, 0.27], "look_at": [0.10, 0.02, -0.08], "up": [0, 0, 1.0]}
MOVED = {"position": [0.45, 0.35, 0.20], "look_at": [0.05, -0.03, -0.10], "up": [0, 0, 1.0]}


class FakeCamera:
    """The server's view of the tab's camera: what the tab last reported, or what the
    server last set (each set is also sent to the tab, as viser's setters do)."""

    def __init__(self, tab):
        self._tab = tab
        self._state = dict(DEFAULT)

    def _get(self, key):
        return np.array(self._state[key], dtype=float)

    def _set(self, key, value):
        value = [float(v) for v in value]
        if np.allclose(value, self._state[key]):
            return  # viser's setters send nothing when the value is already there
        self._state[key] = value
        self._tab.inbox.append((key, value))

    position = property(lambda s: s._get("position"), lambda s, v: s._set("position", v))
    look_at = property(lambda s: s._get("look_at"), lambda s, v: s._set("look_at", v))
    up_direction = property(lambda s: s._get("up"), lambda s, v: s._set("up", v))


class FakeStorage:
    def __init__(self, items):
        self.items = dict(items)
        self.writes = []

    def set_item(self, key, value):
        self.items[key] = value
        self.writes.append(json.loads(value))

    def get_item(self, key, timeout=None):
        return self.items.get(key)


class FakeTab:
    """A browser tab and its viser client handle: ``shown`` is what the page shows,
    ``inbox`` the camera messages sent to it and not yet applied."""

    client_id = 7

    def __init__(self, stored: str | None):
        self.shown = dict(DEFAULT)
        self.inbox: list = []
        self.camera = FakeCamera(self)
        self.local_storage = FakeStorage({CAMERA_KEY: stored} if stored else {})
        self.view = TabView(self, INITIAL)

    def atomic(self):
        return contextlib.nullcontext()

    def apply_messages(self):
        """The page applies the camera messages it got."""
        for key, value in self.inbox:
            self.shown[key] = value
        self.inbox.clear()

    def report(self):
        """The page reports what it shows (viser replaces the server's state with it)."""
        self.camera._state = {k: list(v) for k, v in self.shown.items()}
        self.view.report(self.camera)

    def move_to(self, view):
        """The page's camera moves by itself (its start-up) or by the user, and reports."""
        self.shown = dict(view)
        self.report()

    def connect(self):
        """A reloaded tab connects: it reports viser's default view, the lab reads the
        stored view (the page answers before it has moved itself to the initial view)
        and puts it back; the page applies it and reports it."""
        self.report()
        self.view.restore(self.local_storage.get_item(CAMERA_KEY))
        self.apply_messages()
        self.report()

    def stored(self):
        text = self.local_storage.items.get(CAMERA_KEY)
        return parse_view(text) if text else None


def close(a, b):
    return a is not None and all(np.allclose(a[k], b[k], atol=1e-6) for k in a)


def test_the_start_up_move_to_the_initial_view_after_a_restore_is_undone_not_saved():
    """The page moves itself to the lab's initial view AFTER the stored view was put back
    (its start-up effect ran late): the restored view comes back and stays stored."""
    tab = FakeTab(json.dumps(STORED))
    tab.connect()
    assert close(tab.shown, STORED)
    tab.move_to(INITIAL)  # the page's late start-up move
    tab.apply_messages()  # ... and the view the lab sent back
    tab.report()
    assert close(tab.shown, STORED), "the reloaded tab lost its view"
    assert close(tab.stored(), STORED), "the initial view was saved over the stored one"
    assert tab.local_storage.writes == []  # nothing to save: the tab shows what is stored
    assert tab.view.settled


def test_a_report_of_the_initial_view_in_flight_during_the_restore_is_stale():
    """The page's report of its initial view crosses the restored view on the wire: the
    server hears the initial view after it sent the restored one."""
    tab = FakeTab(json.dumps(STORED))
    tab.report()
    tab.view.restore(tab.local_storage.get_item(CAMERA_KEY))
    tab.move_to(INITIAL)  # sent before the page got the restored view
    tab.apply_messages()
    tab.report()
    assert close(tab.shown, STORED)
    assert close(tab.stored(), STORED)
    assert tab.local_storage.writes == []  # not even for a moment (a reload then loses it)
    assert tab.view.settled


def test_views_on_the_way_to_the_restored_one_are_not_saved():
    tab = FakeTab(json.dumps(STORED))
    tab.report()
    tab.view.restore(tab.local_storage.get_item(CAMERA_KEY))
    halfway = {k: list((np.array(DEFAULT[k]) + STORED[k]) / 2) for k in DEFAULT}
    tab.move_to(halfway)  # the page's transition toward the restored view
    tab.apply_messages()
    tab.report()
    assert close(tab.stored(), STORED)
    assert tab.local_storage.writes == []


def test_after_the_restore_the_users_moves_are_saved_and_a_later_reset_view_too():
    tab = FakeTab(json.dumps(STORED))
    tab.connect()
    tab.move_to(MOVED)  # the user moves the view
    assert close(tab.stored(), MOVED)
    tab.move_to(INITIAL)  # ... then presses Reset View: the user's, it is kept
    tab.apply_messages()
    assert close(tab.shown, INITIAL)
    assert close(tab.stored(), INITIAL)


def test_with_nothing_stored_the_view_is_saved_from_the_first_report():
    tab = FakeTab(None)
    tab.connect()
    tab.move_to(INITIAL)
    assert close(tab.stored(), INITIAL)
    tab.move_to(MOVED)
    assert close(tab.stored(), MOVED)


@pytest.mark.parametrize("junk", ["not json", '{"position": [1, 2]}', '{"a": 1}', "[]"])
def test_a_stored_value_that_is_not_a_view_is_replaced(junk):
    tab = FakeTab(junk)
    tab.connect()
    tab.move_to(MOVED)
    assert close(tab.stored(), MOVED)


def test_a_tab_that_keeps_going_back_to_the_initial_view_is_fought_a_bounded_number_of_times():
    """A page that never keeps the restored view: the lab puts it back RESTORE_TRIES times,
    then keeps what the page shows (and saves it), instead of fighting it forever."""
    tab = FakeTab(json.dumps(STORED))
    tab.connect()
    sends = 0
    for _ in range(RESTORE_TRIES + RESTORE_REPORTS + 5):
        tab.move_to(INITIAL)
        sends += bool(tab.inbox)
        tab.inbox.clear()  # the page ignores it
    assert sends == RESTORE_TRIES
    assert close(tab.stored(), INITIAL)


def test_a_user_who_drags_before_the_restored_view_shows_is_saved_in_the_end():
    """Reports that never reach the restored view (the user took over) stop being held
    back after RESTORE_REPORTS of them."""
    tab = FakeTab(json.dumps(STORED))
    tab.report()
    tab.view.restore(tab.local_storage.get_item(CAMERA_KEY))
    tab.inbox.clear()  # the user's drag wins over the restored view
    for i in range(RESTORE_REPORTS + 1):
        tab.move_to({**MOVED, "position": [0.45, 0.35, 0.20 + 1e-2 * i]})
    assert tab.stored() is not None and not close(tab.stored(), STORED)
    assert tab.view.settled
