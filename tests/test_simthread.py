"""The lab's simulation thread, driven headless (no browser, no server)."""

from __future__ import annotations

import gc
import math
import threading
import time

import numpy as np
import pytest
from labtools import PATIENCE, wait_for

from haptic_lab.simthread import BURST, SimThread
from haptic_model import load_preset
from haptic_model.presets import apply_overrides

PAPER = load_preset("paper")


@pytest.fixture
def sim():
    th = SimThread(PAPER, window=30.0).start()
    yield th
    assert th.stop(timeout=PATIENCE)


def runs_on(th: SimThread, seconds: float = 0.1) -> None:
    """The simulation advances by ``seconds`` of simulated time (however slow the machine)."""
    t0 = th.status()["t"]
    wait_for(lambda: th.status()["t"] > t0 + seconds, what="the simulation to advance")


@pytest.mark.parametrize("speed", [1.0, 4.0])
def test_thread_paces_simulated_time_to_the_wall_clock(sim, speed):
    """Simulated time never runs ahead of wall time x speed (+ one burst), and it advances.
    (How closely it keeps up is a figure of bench/lab_rates.py, not a test.)"""
    dt = PAPER.sim.dt
    sim.pause()
    sim.set_speed(speed)
    assert sim.wait_idle(PATIENCE)
    t0 = sim.status()["t"]
    w0 = time.perf_counter()  # before play: the thread anchors its clock after this
    sim.play()
    ahead = []
    while time.perf_counter() - w0 < 1.5:
        t = sim.status()["t"]
        ahead.append((t - t0) - (time.perf_counter() - w0) * speed)
        time.sleep(0.01)
    assert max(ahead) <= speed * BURST + 2 * dt, max(ahead)
    runs_on(sim)


def test_as_fast_as_possible_never_waits_for_the_clock(sim):
    """At speed inf the thread steps back to back: stepping fills most of its wall time
    (paced at 1x it steps a few per cent of it), and it runs past the paced limit."""
    sim.set_speed(math.inf)
    assert sim.wait_idle(PATIENCE)
    st0, w0 = sim.status(), time.perf_counter()
    wait_for(lambda: sim.status()["t"] > st0["t"] + 2.0, what="2 s simulated flat out")
    st1, w1 = sim.status(), time.perf_counter()
    assert st1["busy"] - st0["busy"] > 0.5 * (w1 - w0)


def test_bad_speed_is_refused_and_the_run_goes_on(sim):
    with pytest.raises(ValueError, match="speed"):
        sim.set_speed(-1.0)
    assert sim.status()["speed"] == 1.0
    runs_on(sim)


def test_pause_stops_time_and_step_advances_exactly_n_steps(sim):
    sim.pause()
    assert sim.wait_idle(PATIENCE)
    k0 = sim.status()["k"]
    time.sleep(0.2)
    assert sim.status()["k"] == k0
    sim.step_once(5)
    assert sim.wait_idle(PATIENCE)
    assert sim.status()["k"] == k0 + 5
    assert not sim.status()["playing"]


def test_reset_goes_back_to_t0_with_an_empty_log(sim):
    runs_on(sim, 0.1)
    sim.pause()
    sim.reset()
    assert sim.wait_idle(PATIENCE)
    assert sim.status()["k"] == 0
    assert len(sim.window(10.0)["t"]) == 0


def test_parameter_change_takes_effect_at_the_next_control_step(sim):
    runs_on(sim, 0.1)
    new = apply_overrides(PAPER, ["trajectory.f1=3.0"])
    sim.set_config(new)
    assert sim.wait_idle(PATIENCE)
    k = sim.applied_at[-1]
    wait_for(lambda: sim.status()["k"] > k + 2, what="steps after the change")
    w = sim.window(30.0)
    t, fd = w["t"], w["f_d"]
    i = int(np.searchsorted(t, k * PAPER.sim.dt - 1e-9))
    tr = PAPER.trajectory
    old = tr.f1 + tr.f2 * np.sin(tr.omega3 * t[i - 1])
    assert fd[i - 1] == pytest.approx(old, abs=1e-12)  # the last step before: old f1
    assert fd[i] == pytest.approx(3.0 + tr.f2 * np.sin(tr.omega3 * t[i]), abs=1e-12)


def test_a_command_is_stepped_at_once_without_waiting_for_the_burst(monkeypatch):
    """Bursts made endless (the paced loop on its own never steps): a parameter change still
    wakes the thread, which applies it and steps the steps due with it at once."""
    import haptic_lab.simthread as simthread

    monkeypatch.setattr(simthread, "BURST", 1e4)
    monkeypatch.setattr(simthread, "MAX_LAG", 1e9)
    th = SimThread(PAPER, window=30.0).start()
    try:
        time.sleep(0.1)
        assert th.status()["k"] == 0  # nothing steps until a burst is due
        new = apply_overrides(PAPER, ["trajectory.f1=3.0"])
        th.set_config(new)
        wait_for(lambda: th.status()["k"] > 0, what="the steps due after the change")
        assert th.applied_at == [0]
        w = th.window(30.0)
        tr = PAPER.trajectory
        np.testing.assert_allclose(w["f_d"], 3.0 + tr.f2 * np.sin(tr.omega3 * w["t"]), atol=1e-12)
    finally:
        assert th.stop(timeout=PATIENCE)


def test_an_externally_driven_run_keeps_short_bursts(monkeypatch):
    """The paced loop's long bursts made endless: a run whose reference is written live (the
    guide's 200 Hz worker, trajectory kind "external") still steps on its own, in
    BURST_EXTERNAL bursts, so each write reaches the steps after it; the guide's writes go on
    being recorded with their steps."""
    import haptic_lab.simthread as simthread

    monkeypatch.setattr(simthread, "BURST", 1e4)
    monkeypatch.setattr(simthread, "MAX_LAG", 1e9)
    assert simthread.BURST_EXTERNAL <= 0.005  # no longer than the guide worker's period
    ext = apply_overrides(
        PAPER,
        [
            'trajectory.kind="external"',
            "trajectory.start_in_contact=false",
            "trajectory.initial_offset=[0.0, 0.0, 0.0]",
        ],
    )
    th = SimThread(ext, window=30.0).start()
    try:
        wait_for(lambda: "x" in th.latest(), what="a logged row")
        row = th.latest()
        for i in range(5):
            k = th.status()["k"]
            th.set_external([row["x"], row["y"], row["z"] + 0.001 * i], [0.0, 0.0, 0.0], 0.0)
            wait_for(lambda k=k: th.status()["k"] > k, what="steps after an external write")
        assert th.history_memory()["ext_events"] == 5
    finally:
        assert th.stop(timeout=PATIENCE)


def test_a_paused_thread_wakes_for_a_command(sim, monkeypatch):
    """Paused, the thread sleeps until a command comes (no polling timeout needed)."""
    import haptic_lab.simthread as simthread

    monkeypatch.setattr(simthread, "PAUSED_WAIT", 1e4)
    sim.pause()
    assert sim.wait_idle(PATIENCE)
    time.sleep(0.1)  # asleep now, with its endless timeout
    k0 = sim.status()["k"]
    sim.step_once(3)
    wait_for(lambda: sim.status()["k"] == k0 + 3, what="three steps")
    sim.play()
    runs_on(sim)


def test_a_bad_value_is_refused_and_the_running_config_is_untouched(sim):
    with pytest.raises(ValueError, match="k = -5"):
        sim.set_config(apply_overrides(PAPER, ["object.k=-5"]))
    assert sim.config.object.k == PAPER.object.k
    runs_on(sim)


def test_rearming_the_tbg_from_an_arbitrary_state_converges_within_t_b(sim):
    sim.set_speed(math.inf)
    runs_on(sim, 1.5)  # somewhere after the first convergence (t_b = 1 s)
    sim.pause()
    assert sim.wait_idle(PATIENCE)
    # a new reference 1.5 cm away, TBG re-armed at that instant
    new = apply_overrides(PAPER, ["trajectory.h=0.175", "tbg.t_b=0.5"])
    sim.set_config(new, rearm=True)
    assert sim.wait_idle(PATIENCE)
    t_r = sim.applied_at[-1] * PAPER.sim.dt
    sim.step_once(700)
    assert sim.wait_idle(PATIENCE)
    w = sim.window(30.0)
    t = w["t"]
    e = np.sqrt(w["e_x"] ** 2 + w["e_y"] ** 2 + w["e_z"] ** 2)
    i0 = int(np.searchsorted(t, t_r - 1e-9))
    ib = int(np.searchsorted(t, t_r + 0.5 - 1e-9))
    assert sim.status()["t0"] == pytest.approx(t_r)
    assert e[i0] > 0.01
    predicted = new.tbg.prediction(e[i0])
    assert e[ib] <= 1.25 * predicted


def test_a_diverging_state_pauses_the_run_with_a_reason():
    wild = apply_overrides(PAPER, ["sim.dt=0.01", "controller.K_d=50.0", "device.tau_max=1000.0"])
    th = SimThread(wild, speed=math.inf).start()
    try:
        wait_for(lambda: th.status()["diverged"], what="the divergence")
        st = th.status()
        assert "joint" in st["diverged"] or "NaN" in st["diverged"]
        assert not st["playing"] and st["alive"]
        k = st["k"]
        time.sleep(0.1)
        assert th.status()["k"] == k  # paused
        w = th.window(5.0)
        assert np.all(np.isfinite(w["q1"]))
    finally:
        assert th.stop(timeout=PATIENCE)


def test_stop_joins_and_repeated_start_stop_leaks_no_thread():
    base = threading.active_count()
    for _ in range(5):
        th = SimThread(PAPER, window=5.0).start()
        runs_on(th, 0.01)
        assert th.stop(timeout=PATIENCE)
        assert not th.alive
    del th
    gc.collect()
    assert threading.active_count() == base


def test_exported_run_holds_the_span_since_reset(sim):
    runs_on(sim, 0.4)
    run = sim.run_since_reset()
    st = sim.status()
    assert len(run) > 300
    assert run.t[0] == 0.0
    assert run.t[-1] <= st["t"]
    assert run.meta["rows_dropped"] == 0


def test_memory_is_bounded_by_the_window_and_the_export_says_what_it_holds():
    th = SimThread(PAPER, window=1.0, speed=math.inf).start()
    try:
        wait_for(lambda: th.status()["t"] >= 3.0, what="3 s simulated")
        nbytes = th.engine.log.nbytes
        run = th.run_since_reset()
    finally:
        assert th.stop(timeout=PATIENCE)
    assert nbytes == 1000 * th.engine.log.shape[1] * 8  # one second of rows, however long
    assert len(run) == 1000
    assert np.all(np.diff(run.t) > 0)
    assert run.meta["rows_dropped"] > 0
    assert run.meta["span"][1] - run.meta["span"][0] == pytest.approx(0.999)
