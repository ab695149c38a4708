"""The guide worker's thread, headless (a stand-in simulation and handle): it sleeps while
guide mode is off, runs while it is on, and stops when closed, asleep or not.

Counts, never times: ``wakeups`` counts the passes of the worker's loop, ``ticks`` the
references it handed over. A worker that polled while off (the old 200 Hz loop ticking for
nothing) would count passes during the waits below."""

from __future__ import annotations

import threading
import time

import numpy as np
from labtools import PATIENCE, wait_for

from haptic_lab.guide_worker import GuideWorker
from haptic_model import ObjectParams, load_preset
from haptic_model.guide import GuideSession

QUIET = 0.3  # [s] a wait for passes that must not come (200 Hz would make ~60)


class FakeSim:
    """What the worker uses of a SimThread: its time moves on 5 ms at each status()."""

    def __init__(self):
        self.t = 0.0
        self.external = []
        self.lock = threading.Lock()

    def status(self) -> dict:
        with self.lock:
            self.t += 0.005
            return {"t": self.t}

    def set_external(self, xd, vd, fd) -> None:
        self.external.append((np.asarray(xd, float).copy(), float(fd)))

    def rearm(self) -> None:
        pass


class Handle:
    position = (0.16, 0.0, -0.05)  # above the paper preset's plane: no contact


def make_worker():
    cfg = load_preset("paper")
    surface = cfg.surface.build(cfg.resolved_base())
    sim = FakeSim()
    worker = GuideWorker(sim, Handle())
    return worker, sim, surface, cfg.device


def switch_on(worker, sim, surface, device) -> None:
    session = GuideSession(surface, ObjectParams(k=2000.0, b=30.0))
    x0 = np.asarray(Handle.position, float)
    t = sim.status()["t"]
    worker.activate(session, x0, device, t, session.update(t, x0))


def test_the_worker_sleeps_while_guide_mode_is_off():
    worker, sim, _, _ = make_worker()
    try:
        time.sleep(QUIET)
        assert worker.alive
        assert worker.wakeups == 0 and worker.ticks == 0 and sim.external == []
    finally:
        worker.close(PATIENCE)


def test_switching_guide_on_wakes_the_worker_and_off_puts_it_back_to_sleep():
    worker, sim, surface, device = make_worker()
    try:
        switch_on(worker, sim, surface, device)
        wait_for(lambda: worker.ticks >= 5, what="five guide ticks after switching on")
        assert len(sim.external) >= 5 and worker.error == ""
        worker.deactivate()
        wait_for(lambda: not worker.active, what="guide mode off")
        time.sleep(0.05)  # the pass under way when it was switched off ends
        passes, ticks = worker.wakeups, worker.ticks
        time.sleep(QUIET)
        assert worker.wakeups == passes and worker.ticks == ticks
        switch_on(worker, sim, surface, device)  # and it wakes again
        wait_for(lambda: worker.ticks >= ticks + 5, what="ticks after switching on again")
    finally:
        worker.close(PATIENCE)
    assert not worker.alive


def test_close_stops_a_sleeping_worker():
    worker, _, _, _ = make_worker()
    worker.close(PATIENCE)
    assert not worker.alive
    assert worker.wakeups == 0


def test_close_stops_a_running_worker_and_deactivate_after_close_does_not_hang():
    worker, sim, surface, device = make_worker()
    switch_on(worker, sim, surface, device)
    wait_for(lambda: worker.ticks >= 1, what="a guide tick")
    worker.close(PATIENCE)
    assert not worker.alive
    worker.deactivate()  # the panel may switch guide off while the lab closes
    assert not worker.alive
