"""The lab's simulation thread, driven headless (no browser, no server)."""

from __future__ import annotations

import gc
import math
import threading
import time

import numpy as np
import pytest

from app.simthread import SimThread
from haptic_model import load_preset
from haptic_model.presets import apply_overrides

PAPER = load_preset("paper")


@pytest.fixture
def sim():
    th = SimThread(PAPER, window=30.0).start()
    yield th
    assert th.stop(timeout=1.0)


def sim_rate(th: SimThread, wall: float) -> float:
    t0, w0 = th.status()["t"], time.perf_counter()
    time.sleep(wall)
    return (th.status()["t"] - t0) / (time.perf_counter() - w0)


@pytest.mark.parametrize("speed", [1.0, 4.0])
def test_thread_paces_simulated_time_to_the_wall_clock(sim, speed):
    sim.set_speed(speed)
    assert sim.wait_idle()
    time.sleep(0.2)
    rate = sim_rate(sim, 1.5)
    assert rate == pytest.approx(speed, rel=0.10)
    assert not sim.status()["lagging"]


def test_as_fast_as_possible_runs_far_ahead_of_real_time(sim):
    sim.set_speed(math.inf)
    assert sim.wait_idle()
    assert sim_rate(sim, 0.5) > 20.0


def test_bad_speed_is_refused_and_the_run_goes_on(sim):
    with pytest.raises(ValueError, match="speed"):
        sim.set_speed(-1.0)
    assert sim_rate(sim, 0.3) > 0.5


def test_pause_stops_time_and_step_advances_exactly_n_steps(sim):
    sim.pause()
    assert sim.wait_idle()
    k0 = sim.status()["k"]
    time.sleep(0.2)
    assert sim.status()["k"] == k0
    sim.step_once(5)
    assert sim.wait_idle()
    time.sleep(0.05)
    assert sim.status()["k"] == k0 + 5
    assert not sim.status()["playing"]


def test_reset_goes_back_to_t0_with_an_empty_log(sim):
    time.sleep(0.3)
    assert sim.status()["t"] > 0.1
    sim.pause()
    sim.reset()
    assert sim.wait_idle()
    time.sleep(0.05)
    assert sim.status()["k"] == 0
    assert len(sim.window(10.0)["t"]) == 0


def test_parameter_change_takes_effect_at_the_next_control_step(sim):
    time.sleep(0.2)
    new = apply_overrides(PAPER, ["trajectory.f1=3.0"])
    sim.set_config(new)
    assert sim.wait_idle()
    k = sim.applied_at[-1]
    time.sleep(0.1)
    w = sim.window(30.0)
    t, fd = w["t"], w["f_d"]
    i = int(np.searchsorted(t, k * PAPER.sim.dt - 1e-9))
    tr = PAPER.trajectory
    old = tr.f1 + tr.f2 * np.sin(tr.omega3 * t[i - 1])
    assert fd[i - 1] == pytest.approx(old, abs=1e-12)  # the last step before: old f1
    assert fd[i] == pytest.approx(3.0 + tr.f2 * np.sin(tr.omega3 * t[i]), abs=1e-12)


def test_a_bad_value_is_refused_and_the_running_config_is_untouched(sim):
    with pytest.raises(ValueError, match="k = -5"):
        sim.set_config(apply_overrides(PAPER, ["object.k=-5"]))
    assert sim.config.object.k == PAPER.object.k
    assert sim_rate(sim, 0.3) > 0.5


def test_rearming_the_tbg_from_an_arbitrary_state_converges_within_t_b(sim):
    sim.set_speed(math.inf)
    time.sleep(0.3)  # somewhere after the first convergence
    sim.pause()
    assert sim.wait_idle()
    # a new reference 1.5 cm away, TBG re-armed at that instant
    new = apply_overrides(PAPER, ["trajectory.h=0.175", "tbg.t_b=0.5"])
    sim.set_config(new, rearm=True)
    assert sim.wait_idle()
    t_r = sim.applied_at[-1] * PAPER.sim.dt
    sim.step_once(700)
    assert sim.wait_idle()
    time.sleep(0.05)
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
    wild = apply_overrides(PAPER, ["sim.dt=0.01", "controller.K_d=50.0",
                                   "device.tau_max=1000.0"])
    th = SimThread(wild, speed=math.inf).start()
    try:
        end = time.perf_counter() + 5.0
        while not th.status()["diverged"] and time.perf_counter() < end:
            time.sleep(0.02)
        st = th.status()
        assert "joint" in st["diverged"] or "NaN" in st["diverged"]
        assert not st["playing"] and st["alive"]
        k = st["k"]
        time.sleep(0.1)
        assert th.status()["k"] == k  # paused
        w = th.window(5.0)
        assert np.all(np.isfinite(w["q1"]))
    finally:
        assert th.stop(timeout=1.0)


def test_stop_joins_and_repeated_start_stop_leaks_no_thread():
    base = threading.active_count()
    for _ in range(5):
        th = SimThread(PAPER, window=5.0).start()
        time.sleep(0.05)
        t0 = time.perf_counter()
        assert th.stop(timeout=1.0)
        assert time.perf_counter() - t0 < 1.0
        assert not th.alive
    del th
    gc.collect()
    assert threading.active_count() == base


def test_exported_run_holds_the_span_since_reset(sim):
    time.sleep(0.5)
    run = sim.run_since_reset()
    st = sim.status()
    assert len(run) > 300
    assert run.t[0] == 0.0
    assert run.t[-1] <= st["t"]
    assert run.meta["rows_dropped"] == 0


def test_memory_is_bounded_by_the_window_and_the_export_says_what_it_holds():
    th = SimThread(PAPER, window=1.0, speed=math.inf).start()
    try:
        while th.status()["t"] < 3.0:
            time.sleep(0.02)
        nbytes = th.engine.log.nbytes
        run = th.run_since_reset()
    finally:
        assert th.stop(timeout=1.0)
    assert nbytes == 1000 * th.engine.log.shape[1] * 8  # one second of rows, however long
    assert len(run) == 1000
    assert np.all(np.diff(run.t) > 0)
    assert run.meta["rows_dropped"] > 0
    assert run.meta["span"][1] - run.meta["span"][0] == pytest.approx(0.999)
