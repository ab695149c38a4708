"""One tab's view kept across reloads: read from the browser's localStorage when the tab
connects, put back, and saved again whenever the user moves it.

The browser moves its own camera while it starts: to viser's default view first, then (an
effect of the page, run when the lab's initial-camera messages have landed) to the lab's
initial view. That last move can come seconds after the stored view was read and put back
(a loaded machine renders and runs the page's effects late), so the tab would jump back to
the initial view and, had that report been saved, lose the stored view for good. A
:class:`TabView` therefore saves nothing until the tab has shown the restored view, and
afterwards takes the tab's first report of the initial view (before any other move) for that
start-up move: it puts the restored view back instead of saving it (at most
``RESTORE_TRIES`` times in all).

Viser calls :meth:`TabView.report` in the order the tab's camera reports arrive (an async
camera callback runs in the server's event loop); :meth:`TabView.restore` runs on the thread
that read the storage. A lock orders the two.
"""

from __future__ import annotations

import contextlib
import json
import threading

import numpy as np

CAMERA_KEY = "haptic-lab-camera"  # the tab's localStorage key of its last view
VIEW_TOL = 1e-3  # [m] two views whose points all agree within this are the same view
RESTORE_TRIES = 5  # times a restored view is put back after the tab's start-up moved it
RESTORE_REPORTS = 100  # reports waited for the restored view before taking what it shows

ASKING, RESTORING, GUARDING, SAVING = "asking", "restoring", "guarding", "saving"


def view_of(cam) -> dict:
    """The view a camera shows: ``position``, ``look_at`` and ``up`` (lists, 6 decimals)."""
    return {
        "position": [round(float(v), 6) for v in cam.position],
        "look_at": [round(float(v), 6) for v in cam.look_at],
        "up": [round(float(v), 6) for v in cam.up_direction],
    }


def parse_view(text: str | None) -> dict | None:
    """The view stored as ``text`` (JSON with ``position``, ``look_at``, ``up``, 3 numbers
    each, finite), or None when there is none or it is not one (an old or foreign value)."""
    if not text:
        return None
    try:
        raw = json.loads(text)
        view = {k: [float(v) for v in raw[k]] for k in ("position", "look_at", "up")}
    except (ValueError, TypeError, KeyError):
        return None
    arr = np.array([view["position"], view["look_at"], view["up"]])
    if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
        return None
    if np.linalg.norm(arr[1] - arr[0]) == 0.0 or np.linalg.norm(arr[2]) == 0.0:
        return None
    return view


def same_view(a: dict, b: dict, keys=("position", "look_at", "up")) -> bool:
    """True when views ``a`` and ``b`` agree within VIEW_TOL on every one of ``keys``."""
    return all(np.allclose(a[k], b[k], rtol=0.0, atol=VIEW_TOL) for k in keys)


class TabView:
    """The view memory of one connected tab (``client``: a viser ``ClientHandle``).

    ``initial`` is the lab's initial view (``position`` and ``look_at``), the one the
    browser moves itself to while it starts. Stages: ``asking`` (the stored view is being
    read), ``restoring`` (put back, the tab has not shown it yet: nothing is saved),
    ``guarding`` (shown; the tab's first report of the initial view is its start-up move and
    is undone), ``saving`` (every change of the view is saved).
    """

    def __init__(self, client, initial: dict):
        self.client = client
        self.initial = {k: [float(v) for v in initial[k]] for k in ("position", "look_at")}
        self.stage = ASKING
        self.target: dict | None = None  # the view being restored
        self.saved = ""  # the JSON text last stored (or read) for this tab
        self.tries = RESTORE_TRIES
        self.waited = 0  # reports seen while restoring
        self._lock = threading.Lock()

    @property
    def settled(self) -> bool:
        """True once the stored view was read and (if there was one) the tab showed it."""
        return self.stage in (GUARDING, SAVING)

    def restore(self, stored: str | None) -> None:
        """The tab's stored view was read (``stored``; None when there is none): put it back,
        or start saving at once when there is nothing to put back."""
        view = parse_view(stored)
        with self._lock:
            if view is None:
                self.stage = SAVING
                return
            self.target = view
            self.saved = json.dumps(view)
            self.stage = RESTORING
            self._apply()

    def report(self, cam) -> None:
        """The tab reported its camera ``cam`` (called in the order the reports came)."""
        with self._lock:  # (read under the lock: never half of a restore's setters)
            view = view_of(cam)
            if self.stage == ASKING:
                return  # the browser's own start-up views: nothing is known yet
            if self.stage in (RESTORING, GUARDING):
                assert self.target is not None  # restore() set it before either stage
                if same_view(view, self.target):
                    self.stage = GUARDING  # the tab shows the restored view
                    return
                if self.tries > 0 and same_view(view, self.initial, ("position", "look_at")):
                    self.tries -= 1  # the start-up move to the initial view, after the restore
                    self.stage = RESTORING
                    self._apply()
                    return
                if self.stage == RESTORING and self.waited < RESTORE_REPORTS:
                    self.waited += 1  # on its way to the restored view (or a stale report)
                    return
                self.stage = SAVING  # the user moved the view (or it never came): keep it
            self._save(view)

    def _apply(self) -> None:
        """Send the restored view to the tab (under the lock)."""
        target = self.target
        assert target is not None  # restore() sets it before it applies it
        cam = self.client.camera
        with contextlib.suppress(Exception), self.client.atomic():  # a tab closed
            # up first; position before look_at: setting the position moves look_at along
            cam.up_direction = tuple(target["up"])
            cam.position = tuple(target["position"])
            cam.look_at = tuple(target["look_at"])

    def _save(self, view: dict) -> None:
        text = json.dumps(view)
        if text != self.saved:
            self.saved = text
            with contextlib.suppress(Exception):  # a tab closed
                self.client.local_storage.set_item(CAMERA_KEY, text)
