"""History: scrubbing the held window and restoring the full state at a logged step.

Headless (no server, no browser): the simulation thread's snapshots (plant ``st``, controller
``cs``, external reference and the configuration in force) and the re-stepping from the last
snapshot must rebuild the state the log recorded at step k BIT FOR BIT, and a run resumed from
k must repeat the original run row for row.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from labtools import PATIENCE, wait_for

from haptic_lab.simthread import SNAPSHOT_EVERY, SimThread
from haptic_model import load_preset
from haptic_model.columns import COLUMNS, L_QD
from haptic_model.loop import ST_Q, ST_W
from haptic_model.presets import apply_overrides

PAPER = load_preset("paper")
Q = [COLUMNS.index(c) for c in ("q1", "q2", "q3")]
QD = [L_QD, L_QD + 1, L_QD + 2]  # joint velocities (layout of haptic_model.columns)


@pytest.fixture
def sim():
    th = SimThread(PAPER, window=30.0, playing=False).start()
    yield th
    assert th.stop(timeout=PATIENCE)


def settle(th: SimThread) -> None:
    assert th.wait_idle(PATIENCE), "the simulation thread did not take the commands"


def steps(th: SimThread, n: int) -> None:
    """Advance exactly n control steps, paused."""
    k0 = th.status()["k"]
    th.step_once(n)
    settle(th)
    assert th.status()["k"] == k0 + n


def rows_of(th: SimThread, a: int, b: int) -> np.ndarray:
    """Logged rows of steps a .. b-1 (whole rows, every column)."""
    with th._lock:
        eng = th.engine
        assert eng.first_held() <= a and b <= eng.k
        return eng.log[np.arange(a, b) % eng.capacity].copy()


def state_q_qd(th: SimThread) -> tuple[np.ndarray, np.ndarray]:
    with th._lock:
        return th.engine.st[ST_Q : ST_Q + 3].copy(), th.engine.st[ST_W : ST_W + 3].copy()


def restore(th: SimThread, k: int) -> None:
    th.restore(k)
    settle(th)
    st = th.status()
    assert not st["error"], st["error"]
    assert st["k"] == k and not st["playing"]


def test_restored_state_equals_the_logged_row_bit_for_bit(sim):
    """Run at 5x (periodic snapshots every SNAPSHOT_EVERY steps), pause, and restore to steps
    between snapshots: q and qd of the restored state are the log's row k exactly. (Not flat
    out: the engine is fast enough to run past the held window before the pause lands.)"""
    sim.set_speed(5.0)
    sim.play()
    wait_for(lambda: sim.status()["k"] > 6 * SNAPSHOT_EVERY + 50, what="the run to advance")
    sim.pause()
    settle(sim)
    end = sim.status()["k"]
    logged = rows_of(sim, 0, end)
    with sim._lock:
        snap_ks = [s.k for s in sim._snaps]
    assert len(snap_ks) >= 3  # the periodic snapshots were taken

    def between(k: int) -> int:
        """k, or the next step that is no snapshot: snapshots are taken at the end of the
        first burst SNAPSHOT_EVERY steps after the last, so where they fall depends on the
        wall clock (here once at 100, 201, 302, ...: 2 * SNAPSHOT_EVERY + 1 was one)."""
        while k in snap_ks:
            k += 1
        assert k < end - 1
        return k

    for k in (end - 1, between(4 * SNAPSHOT_EVERY + 37), between(2 * SNAPSHOT_EVERY + 1), 17):
        restore(sim, k)
        q, qd = state_q_qd(sim)
        assert np.array_equal(q, logged[k, Q]), (k, q - logged[k, Q])
        assert np.array_equal(qd, logged[k, QD]), (k, qd - logged[k, QD])


def test_a_run_resumed_from_k_repeats_the_original_rows_after_k(sim):
    """Nothing changed: restore to k, step on to the old end; every row from k on is the
    original row (all columns, bit for bit)."""
    steps(sim, 1234)
    original = rows_of(sim, 0, 1234)
    k = 777
    restore(sim, k)
    lo, hi = sim.held()
    assert (lo, hi) == (0, k)  # the log after k is dropped
    assert len(sim.window(10.0)["t"]) == k
    steps(sim, 1234 - k)
    again = rows_of(sim, 0, 1234)
    assert np.array_equal(again, original, equal_nan=True)


def test_restore_uses_the_configuration_in_force_at_k(sim):
    """A slider change at step 1000: a restore before it re-steps (from the snapshot at 0)
    under the OLD configuration and one after it under the new; both equal the log, and the
    engine's configuration afterwards is the one that was in force at k."""
    steps(sim, 1000)
    new = apply_overrides(PAPER, [("controller.gamma_p", 0.2), ("object.k", 3000.0)])
    sim.set_config(new)
    settle(sim)
    steps(sim, 1000)
    logged = rows_of(sim, 0, 2000)
    for k, cfg in ((2000 - 1, new), (1500, new), (1000, new), (900, PAPER)):
        restore(sim, k)
        q, qd = state_q_qd(sim)
        assert np.array_equal(q, logged[k, Q]) and np.array_equal(qd, logged[k, QD]), k
        assert sim.config.controller.gamma_p == cfg.controller.gamma_p, k
        assert sim.config.object.k == cfg.object.k, k
    # the run resumed from 900 (under the old configuration) repeats the
    # original up to the change, and differs after it (the change is not applied again)
    steps(sim, 1100)
    again = rows_of(sim, 900, 2000)
    assert np.array_equal(again[:100], logged[900:1000], equal_nan=True)
    assert not np.array_equal(again[100:, Q], logged[1000:2000, Q])


def test_restore_replays_the_external_reference_writes():
    """Trajectory kind "external" (the guide): the reference written at steps 300 and 500
    is re-applied at those steps when re-stepping, so the restored state is the logged one;
    writes after the restored step are dropped with the rest of that future."""
    cfg = apply_overrides(PAPER, [("trajectory.kind", "external")])
    th = SimThread(cfg, window=10.0, playing=False).start()
    try:
        home = th.engine.ext.copy()
        steps(th, 300)
        th.set_external(home[:3] + [0.004, 0.0, 0.0], [0.0, 0.0, 0.0], home[6] + 0.5)
        steps(th, 200)
        th.set_external(home[:3] + [0.004, 0.006, 0.0], [0.0, 0.0, 0.0], home[6] + 1.0)
        steps(th, 300)
        logged = rows_of(th, 0, 800)
        for k in (799, 650, 420, 250):
            restore(th, k)
            q, qd = state_q_qd(th)
            assert np.array_equal(q, logged[k, Q]) and np.array_equal(qd, logged[k, QD]), k
        # the writes after 250 belong to the dropped future: resumed without them, the run
        # repeats the original up to step 300 and then follows the home reference
        assert np.array_equal(th.engine.ext, home)
        steps(th, 550)
        again = rows_of(th, 0, 800)
        assert np.array_equal(again[:300], logged[:300], equal_nan=True)
        xd = COLUMNS.index("x_d")
        assert np.all(again[300:, xd] == home[0]) and np.all(logged[300:, xd] != home[0])
    finally:
        assert th.stop(timeout=PATIENCE)


def test_history_is_bounded_and_a_step_before_the_snapshots_is_refused():
    """A 1 s window run for 6 s: the snapshot ring stays within its bound, the held span is
    the window, and a step older than the oldest snapshot is refused with a clear error."""
    th = SimThread(PAPER, window=1.0, playing=False).start()
    try:
        for _ in range(6):
            steps(th, 1000)  # a snapshot at each command...
            th.set_speed(math.inf)
        th.play()
        wait_for(lambda: th.status()["k"] > 8000, what="the run to advance")
        th.pause()
        settle(th)
        mem = th.history_memory()
        assert mem["snapshots"] <= mem["max_snapshots"]
        assert mem["snapshot_bytes"] < 64 * mem["max_snapshots"] * 8
        lo, hi = th.held()
        assert hi - lo == th.engine.capacity
        rlo, _ = th.held(restorable=True)
        with pytest.raises(ValueError, match=r"k = 5 is not allowed"):
            th.restore(5)
        restore(th, rlo + 3)
        assert th.status()["span"][0] == pytest.approx(lo * PAPER.sim.dt)
    finally:
        assert th.stop(timeout=PATIENCE)


# ----------------------------------------------------------------------------- the History folder


@pytest.fixture(scope="module")
def lab():
    from labtools import SocketTab

    from haptic_lab.server import Lab

    lab = Lab.start("paper", host="127.0.0.1", port=0)
    tab = SocketTab(lab.url)  # the lab draws (and updates its panel) only while a tab is there
    wait_for(lambda: lab.server.get_clients(), what="the tab to connect")
    yield lab
    tab.close()
    lab.close()


def test_the_history_folder_scrubs_steps_and_resumes_from_the_shown_instant(lab):
    """Paused: the slider shows a logged step (the scene's x_d marker and the plots' last
    instant are that row's), the 1 ms buttons move it, and "Resume from here" restarts the
    simulation from it: the resumed run's rows repeat the original ones bit for bit."""
    sim, hist = lab.sim, lab.history
    wait_for(lambda: sim.status()["k"] > 1500, what="1.5 s simulated")
    sim.pause()
    settle(sim)
    wait_for(lambda: not hist.slider.disabled, what="the history slider to be enabled")
    lo, hi = sim.held()
    original = rows_of(sim, lo, hi)
    k = hi - 700
    hist.slider.value = k * PAPER.sim.dt  # as the browser sets it
    wait_for(lambda: hist.cursor() == k, what="the cursor at k")
    hist.back_button.value = True  # a click
    hist.back_button.value = True
    hist.forward_button.value = True
    wait_for(lambda: hist.cursor() == k - 1, what="two steps back, one forward")
    k -= 1
    lab.draw_once(0)  # a frame with plots
    row = original[k - lo]
    assert lab.scene.xd_marker.position == pytest.approx(
        tuple(row[[COLUMNS.index(c) for c in ("x_d", "y_d", "z_d")]])
    )
    t_plot = lab.gui.plot_e.data[0]
    assert t_plot[-1] <= row[0] + 1e-12 and t_plot[-1] > row[0] - 0.05
    wait_for(
        lambda: f"t = **{k * PAPER.sim.dt:.3f} s**" in hist.md.content,
        what="the History folder to name the shown instant",
    )
    hist.resume_button.value = True  # resume from here
    wait_for(
        lambda: sim.status()["playing"] and sim.status()["k"] > k + 300,
        what="the run resumed from k",
    )
    sim.pause()
    settle(sim)
    again = rows_of(sim, k, k + 300)
    assert np.array_equal(again, original[k - lo : k - lo + 300], equal_nan=True)
    assert hist.cursor() is None


def test_a_step_of_the_run_while_paused_shows_the_new_row(lab):
    """Paused and not scrubbed, a "Step 1 ms" of the Run folder is drawn: the folder follows
    the newest row (the slider moved to it from Python does not pin the cursor)."""
    sim, hist = lab.sim, lab.history
    sim.pause()
    settle(sim)
    for _ in range(2):
        sim.step_once(5)
        settle(sim)
        hi = sim.held()[1]
        wait_for(
            lambda hi=hi: hist.slider.max == pytest.approx((hi - 1) * PAPER.sim.dt),
            what="the slider to reach the newest row",
        )
        assert hist.cursor() is None
