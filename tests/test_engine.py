"""The fixed-step engine: against an independent stiff solver, run export and its guarantees.

``haptic_model.reference.simulate_reference`` integrates the plant with scipy's Radau (rtol
1e-10, atol 1e-12) on a numpy transcription of eq. (1) with the multiplier of eq. (9)/(15), and
runs the controller written a second time in matrix form (``haptic_model.control_reference``,
nothing shared with ``controllers.control_step``); the engine (one RK4 step per 1 ms control
period, more where the plant is stiff or the contact switches: loop.stable_substeps, and the
compiled controller) must agree with it, so the comparison checks plant and controller.
"""

from __future__ import annotations

import builtins
import csv
import io
import math
import os

import numpy as np
import pytest
from labtools import CONTRACT

from haptic_model import COLUMNS, Engine, load_preset, simulate
from haptic_model.reference import simulate_reference
from haptic_model.simulation import DIVERGED

LOCAL = ("x_l", "y_l", "z_l", "xdot_l", "ydot_l", "zdot_l", "f_l")


def tip(run) -> np.ndarray:
    return np.column_stack([run["x"], run["y"], run["z"]])


def assert_runs_identical(a, b) -> None:
    assert len(a) == len(b)
    assert a.diverged == b.diverged
    for c in COLUMNS:
        np.testing.assert_array_equal(a[c], b[c], err_msg=c)


# ----------------------------------------------------------------------------- reference


def assert_engine_matches_reference(run, ref, n, pos, joint, force, torque):
    assert not run.diverged and not ref.diverged
    assert len(run) == len(ref) == n
    np.testing.assert_array_equal(run.t, ref.t)
    np.testing.assert_array_equal(run["x_d"], ref["x_d"])
    dpos = np.linalg.norm(tip(run) - tip(ref), axis=1)
    assert np.max(dpos) <= pos, np.max(dpos)
    for c in ("q1", "q2", "q3"):
        assert np.max(np.abs(run[c] - ref[c])) <= joint, c
    assert np.max(np.abs(run["f_r"] - ref["f_r"])) <= force
    for c in ("tau1", "tau2", "tau3"):
        assert np.max(np.abs(run[c] - ref[c])) <= torque, c
    np.testing.assert_array_equal(run["alpha"], ref["alpha"])
    np.testing.assert_array_equal(run["phase"], ref["phase"])
    np.testing.assert_array_equal(run["mode"], ref["mode"])


@pytest.fixture(scope="module")
def paper_pair_short():
    cfg = load_preset("paper")
    return simulate(cfg, duration=0.3), simulate_reference(cfg, duration=0.3)


def test_engine_matches_stiff_reference_solver_and_controller_in_tbg_transient(paper_pair_short):
    """0.3 s of the paper preset (the start of the TBG transient, ~10 s of Radau).

    Measured max differences (one RK4 step per 1 ms period): tip 4.9e-11 m, joints 4.3e-10
    rad, f_r 2.9e-10 N, torques 8.7e-10 N m (bounds 10x that; with 2 RK4 steps of 0.5 ms:
    3.0e-12 m, 2.6e-11 rad, 1.8e-11 N, 5.3e-11 N m). A controller slip in either writing
    shows here at once.
    """
    run, ref = paper_pair_short
    assert_engine_matches_reference(run, ref, 300, pos=5e-10, joint=5e-9, force=3e-9, torque=9e-9)


@pytest.fixture(scope="module")
def paper_pair():
    cfg = load_preset("paper")
    return simulate(cfg, duration=2.0), simulate_reference(cfg, duration=2.0)


@pytest.mark.slow
def test_engine_matches_stiff_reference_solver_on_paper_preset(paper_pair):
    """2 s of the paper preset (through the TBG transient and 1 s of tracking; ~70 s).

    Measured max differences (engine one RK4 step of 1 ms vs Radau rtol 1e-10, controller vs
    its matrix-form writing): tip position 1.7e-10 m, joint angles 1.3e-9 rad, f_r 1.2e-9 N,
    torques 1.7e-9 N m (bounds 10x that; with 2 RK4 steps of 0.5 ms: 1.0e-11 m, 8e-11 rad,
    3e-11 N, 1e-10 N m).
    """
    run, ref = paper_pair
    assert_engine_matches_reference(run, ref, 2000, pos=2e-9, joint=2e-8, force=1.2e-8, torque=2e-8)


@pytest.mark.slow
def test_reference_run_has_engine_columns_and_tracks(paper_pair):
    _, ref = paper_pair
    assert set(ref.columns) == set(COLUMNS)
    for c in COLUMNS:
        assert len(ref[c]) == len(ref)
        if c in LOCAL:
            assert np.all(np.isnan(ref[c]))
        else:
            assert np.all(np.isfinite(ref[c])), c
    # the reference is a solver in its own right: it converges as the TBG predicts
    cfg = ref.config
    e = np.sqrt(ref["e_x"] ** 2 + ref["e_y"] ** 2 + ref["e_z"] ** 2)
    i_b = int(np.argmin(np.abs(ref.t - cfg.tbg.t_b)))
    predicted = e[0] * (cfg.tbg.delta / (1 + cfg.tbg.delta)) ** cfg.tbg.alpha0
    assert abs(e[i_b] - predicted) <= 0.25 * predicted


@pytest.fixture(scope="module")
def deformable_pair():
    cfg = load_preset("deformable")
    return simulate(cfg, duration=1.2), simulate_reference(cfg, duration=1.2)


@pytest.mark.slow
def test_engine_matches_reference_through_free_to_contact_switch(deformable_pair):
    """The deformable preset approaches in free motion and touches the soft (compliant) object
    at 0.705 s. The reference locates the touch by event location; the engine steps through
    it, in NSUB_SWITCH sub-steps in that period. Measured: 5.9e-7 m, f_r 4.9e-4 N (2.3e-6 m,
    1.9e-3 N with one RK4 step through the touch)."""
    run, ref = deformable_pair
    assert ref.meta["switches"] >= 1  # a located contact switch
    assert run.phases[0] == "a" and set(run.phases[-100:]) <= {"b", "c"}
    np.testing.assert_array_equal(run["phase"], ref["phase"])
    dpos = float(np.max(np.linalg.norm(tip(run) - tip(ref), axis=1)))
    assert dpos <= 1e-5, f"tip position differs by {dpos:.3g} m"
    assert np.max(np.abs(run["f_r"] - ref["f_r"])) <= 1e-2


@pytest.mark.slow
def test_period_in_which_contact_starts_is_integrated_in_fine_sub_steps():
    """The deformable preset's path with the paper's constrained object (b = 12 N s/m) touches
    at 0.705 s. One RK4 step of 1 ms through the touch is 2.3e-6 m off the reference (the
    right-hand side jumps inside the step); the engine redoes that period in NSUB_SWITCH
    sub-steps: measured 1.7e-8 m (the same with 2 sub-steps in every period)."""
    cfg = load_preset("deformable", overrides=['object.model="constrained"', "object.b=12.0"])
    run = simulate(cfg, duration=1.2)
    ref = simulate_reference(cfg, duration=1.2)
    assert ref.meta["switches"] >= 1
    np.testing.assert_array_equal(run["phase"], ref["phase"])
    dpos = float(np.max(np.linalg.norm(tip(run) - tip(ref), axis=1)))
    assert dpos <= 2e-7, f"tip position differs by {dpos:.3g} m"
    assert np.max(np.abs(run["f_r"] - ref["f_r"])) <= 2e-4


def test_reference_rejects_guided_configuration():
    with pytest.raises(ValueError, match="guided"):
        simulate_reference(load_preset("guided"), duration=0.01)


@pytest.fixture(scope="module")
def texture_reference():
    """0.5 s of the texture preset by the stiff reference: from rest (the first 0.2 s, where
    the friction is stiffest) into sliding along the circle. The reference integrates each
    control period on its own, so its first rows are those of a shorter run."""
    return simulate_reference(load_preset("texture"), duration=0.5)


def first(run, n: int) -> dict:
    """The first n rows of the columns the texture tests compare."""
    return {c: run[c][:n] for c in ("x", "y", "z", "f_T", "f_r")}


@pytest.mark.slow
def test_engine_matches_reference_with_roughness_from_rest(texture_reference):
    """The texture preset (mu = 0.2, spatial texture) from rest, at the preset's 1 kHz x 2 RK4
    sub-steps. Below slip_velocity the friction acts as a damper mu f_r / v_s ~ 840 N s/m on a
    tip of ~0.05-0.08 kg, h lambda ~ 5-8 for h = 0.5 ms: beyond RK4's stability limit (2.8).
    This test first failed (tip 3.2e-5 m off, f_T 0.58 N instead of 0.04 N at t = 3 ms); the
    engine now adds sub-steps where the friction needs them (loop.stable_substeps, from the
    slowest tangential speed over the period). Measured: tip 2.7e-11 m, f_T 9e-8 N.
    """
    ref = first(texture_reference, 200)
    run = simulate(load_preset("texture"), duration=0.2)
    dpos = float(np.max(np.linalg.norm(tip(run) - tip(ref), axis=1)))
    dft = float(np.max(np.abs(run["f_T"] - ref["f_T"])))
    assert dpos <= 1e-5, f"tip position differs by {dpos:.3g} m (f_T by {dft:.3g} N)"
    assert dft <= 0.01, f"friction force differs by {dft:.3g} N"


@pytest.mark.slow
def test_friction_sub_steps_from_the_slowest_sliding_speed_keep_engine_within_1nm(
    texture_reference,
):
    """The sub-step count follows the friction's rate mu f_r / sqrt(|v_t|^2 + v_s^2) at the
    slowest tangential speed of the period, h lambda <= 1: measured 2.7e-11 m from the
    reference (the old worst-case count, mu f_r / v_s always: 8e-12 m). The same rule at
    h lambda <= 3 gives 2.1e-9 m, the speed taken 10x too high 1.0e-8 m, no friction
    sub-steps 5.3e-6 m: all beyond this bound. (Measured 1.2e-10 m since the count takes
    credit for the sliding direction: the next test.)"""
    ref = first(texture_reference, 200)
    run = simulate(load_preset("texture"), duration=0.2)
    dpos = float(np.max(np.linalg.norm(tip(run) - tip(ref), axis=1)))
    assert dpos <= 1e-9, f"tip position differs by {dpos:.3g} m"
    assert np.max(np.abs(run["f_T"] - ref["f_T"])) <= 1e-6


@pytest.mark.slow
def test_engine_converges_to_reference_with_roughness_when_sub_steps_resolve_friction(
    texture_reference,
):
    """Same as above with 8 sub-steps (h lambda ~ 1.3-2): agreement to 1e-9 m (measured 9e-11 m),
    which shows that the reference's roughness and texture are the engine's model."""
    ref = first(texture_reference, 200)
    run = simulate(load_preset("texture", overrides=["sim.substeps=8"]), duration=0.2)
    assert np.max(np.linalg.norm(tip(run) - tip(ref), axis=1)) <= 1e-9
    assert np.max(np.abs(run["f_T"] - ref["f_T"])) <= 1e-4
    assert np.max(np.abs(run["f_r"] - ref["f_r"])) <= 1e-4


@pytest.mark.slow
def test_sliding_friction_in_one_sub_step_keeps_engine_within_2_5nm_of_reference(
    texture_reference,
):
    """While the tip slides (after 0.25 s) the friction's rate along the sliding direction is
    k_l = mu f_r v_s^2 / s^3, far below the across rate mu f_r / s, and the sub-step count
    takes credit for it (loop.stable_substeps: trace A - l^T A l |v_t|^2 / s^2 in place of
    trace A): one RK4 step a period here, where the trace alone asked 1.32 on average. The
    engine stays within 2.5 nm of the stiff reference over the 0.5 s (measured 1.75e-9 m;
    1.16e-9 m with the trace alone; 3.8e-9 m over 0.6 s if the normal's share is dropped
    too)."""
    ref = texture_reference
    cfg = load_preset("texture")
    eng = Engine(cfg)
    eng.step(250)
    before = eng.substeps_done
    eng.step(250)
    assert (eng.substeps_done - before) / 250 == 1.0
    run = simulate(cfg, duration=0.5)
    dpos = float(np.max(np.linalg.norm(tip(run) - tip(ref), axis=1)))
    assert dpos <= 2.5e-9, f"tip position differs by {dpos:.3g} m"
    assert np.max(np.abs(run["f_T"] - ref["f_T"])) <= 1e-6
    assert np.max(np.abs(run["f_r"] - ref["f_r"])) <= 2e-6


# ----------------------------------------------------------------------------- CSV


@pytest.fixture(scope="module")
def short_run():
    return simulate(load_preset("paper"), duration=0.5)


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def test_csv_round_trip_has_contract_columns_and_full_precision(tmp_path, short_run):
    run = short_run
    path = run.to_csv(tmp_path / "run.csv")
    header, rows = read_csv(path)
    assert set(CONTRACT) <= set(header)
    assert len(header) == len(set(header))
    assert not set(LOCAL) & set(header)  # the local station's columns only in guided runs
    assert len(rows) == len(run) == round(0.5 / run.config.sim.dt)  # one row per step
    assert all(len(r) == len(header) for r in rows)
    idx = {c: i for i, c in enumerate(header)}
    phases = [r[idx["phase"]] for r in rows]
    assert set(phases) <= {"a", "b", "c"}
    assert phases == list(run.phases)
    for c in header:
        if c == "phase":
            continue
        values = np.array([float(r[idx[c]]) for r in rows])
        np.testing.assert_array_equal(values, run[c], err_msg=c)  # bit-exact floats


def test_guided_csv_carries_local_station_columns(tmp_path):
    run = simulate(load_preset("guided"), duration=0.05)
    header, rows = read_csv(run.to_csv(tmp_path / "guided.csv"))
    assert set(CONTRACT) | set(LOCAL) <= set(header)
    f_l = np.array([float(r[header.index("f_l")]) for r in rows])
    np.testing.assert_array_equal(f_l, run["f_l"])


@pytest.mark.parametrize("preset", ["paper", "guided", "deformable"])
def test_preset_written_beside_csv_reproduces_run_bit_for_bit(tmp_path, preset):
    run = simulate(load_preset(preset), duration=0.3)
    path = run.to_csv(tmp_path / "out.csv")
    toml_path = path.with_suffix(".toml")
    assert toml_path.is_file()
    again = simulate(load_preset(toml_path))
    assert_runs_identical(run, again)


def test_to_csv_into_missing_folder_raises_and_leaves_no_file(tmp_path, short_run):
    target = tmp_path / "missing" / "run.csv"
    with pytest.raises(ValueError, match="missing"):
        short_run.to_csv(target)
    assert not (tmp_path / "missing").exists()
    assert list(tmp_path.iterdir()) == []


class _DyingFile:
    """A text file that writes part of what it is given and then fails (disk full)."""

    def __init__(self, fh, hits):
        self._fh, self._hits = fh, hits

    def write(self, s):
        self._hits.append(len(s))
        self._fh.write(s[: max(1, len(s) // 2)])
        self._fh.flush()
        raise OSError(28, "No space left on device (injected)")

    def writelines(self, lines):
        for s in lines:
            self.write(s)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._fh.close()
        return False

    def __iter__(self):
        return iter(self._fh)

    def __getattr__(self, name):
        return getattr(self._fh, name)


@pytest.mark.parametrize("existing", [False, True])
def test_crash_while_writing_csv_leaves_no_partial_file(tmp_path, monkeypatch, short_run, existing):
    target = tmp_path / "run.csv"
    if existing:  # an earlier export must survive a failed overwrite intact
        target.write_text("old,contents\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    hits: list[int] = []
    real_fdopen, real_open, real_io_open = os.fdopen, builtins.open, io.open

    def dying(opener):
        def wrapped(file, mode="r", *args, **kwargs):
            fh = opener(file, mode, *args, **kwargs)
            inside = isinstance(file, int) or str(tmp_path) in str(file)
            if inside and any(m in mode for m in "wxa"):
                return _DyingFile(fh, hits)
            return fh

        return wrapped

    monkeypatch.setattr(os, "fdopen", dying(real_fdopen))
    monkeypatch.setattr(builtins, "open", dying(real_open))
    monkeypatch.setattr(io, "open", dying(real_io_open))
    with pytest.raises(OSError, match="injected"):
        short_run.to_csv(target)
    monkeypatch.undo()
    assert hits, "the injected write failure was never reached"
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no temporary left over
    if existing:
        assert target.read_text() == "old,contents\n"
    else:
        assert not target.exists()
        assert not target.with_suffix(".toml").exists()


# ----------------------------------------------------------------------------- divergence


def test_diverging_configuration_stops_early_with_reason_and_finite_log():
    cfg = load_preset("paper", overrides=["controller.K_d=[50, 50, 50]", "device.tau_max=1000.0"])
    n = round(1.0 / cfg.sim.dt)
    run = simulate(cfg, duration=1.0)
    assert run.diverged in set(DIVERGED.values()) - {""}
    assert 0 < len(run) < n
    assert run.meta["stopped_at"] == pytest.approx(run.t[-1])
    for c in run.csv_columns():
        assert np.all(np.isfinite(run[c])), c  # the log holds no NaN/inf
    summary = run.summary()
    assert summary["diverged"] == run.diverged
    assert math.isfinite(summary["peak_tau"])
    # the engine refuses to go on, without crashing
    eng = Engine(cfg)
    done = eng.step(n)
    assert done == len(run)
    assert eng.diverged == run.diverged
    assert eng.step(10) == 0
    assert eng.k == done


def test_healthy_run_reports_no_divergence(short_run):
    assert short_run.diverged == ""
    assert "stopped_at" not in short_run.meta


# ----------------------------------------------------------------------------- ring buffer


def test_ring_buffer_smaller_than_run_keeps_last_rows_in_order():
    cfg = load_preset("paper")
    full = simulate(cfg, duration=0.4)
    eng = Engine(cfg, capacity=100)
    assert eng.step(250) == 250
    rows = eng.rows()
    assert rows.shape == (100, len(COLUMNS))
    np.testing.assert_array_equal(rows[:, 0], full.t[150:250])
    # go on across the wrap-around of the ring by an odd count
    assert eng.step(137) == 137
    run = eng.run()
    assert len(run) == 100
    assert run.meta["rows_dropped"] == 387 - 100
    assert np.all(np.diff(run.t) > 0)
    for c in COLUMNS:
        np.testing.assert_array_equal(run[c], full[c][287:387], err_msg=c)
    last = eng.rows(last=7)
    np.testing.assert_array_equal(last[:, 0], full.t[380:387])


def test_a_shared_run_is_the_copied_run_and_only_simulate_shares_the_log():
    """Engine.run(share=True) (what simulate and the CLI's run use, their engine ending
    there) gives the very columns of the copying run(), as views of the log where the span
    is one piece of the ring and as a copy where it wraps; a copied Run does not change when
    the engine steps on (the live lab's exports), and simulate's Run holds no second log."""
    cfg = load_preset("paper")
    eng = Engine(cfg, capacity=300)
    assert eng.step(250) == 250
    copied, shared = eng.run(), eng.run(share=True)
    assert not np.shares_memory(copied["t"], eng.log)
    assert all(np.shares_memory(shared[c], eng.log) for c in COLUMNS)
    for c in COLUMNS:
        np.testing.assert_array_equal(shared[c], copied[c], err_msg=c)
    before = {c: copied[c].copy() for c in COLUMNS}
    eng.reset()
    eng.step(50)
    for c in COLUMNS:
        np.testing.assert_array_equal(copied[c], before[c], err_msg=c)
    assert eng.step(300) == 300  # 350 steps in a ring of 300: the span wraps
    wrapped = eng.run(share=True)
    assert not np.shares_memory(wrapped["t"], eng.log)
    np.testing.assert_array_equal(wrapped.t, eng.run().t)
    assert np.all(np.diff(wrapped.t) > 0)
    run = simulate(cfg, duration=0.2)
    assert run["t"].base is not None and run["t"].base.shape == (len(run), len(COLUMNS))


@pytest.mark.parametrize("preset", ["texture", "guided"])
def test_stepping_in_pieces_gives_the_rows_of_one_call_bit_for_bit(preset):
    """run_loop hands the geometry of the state a step ends in (trig, tip, surface, passive
    torque), computed for the force sensor, to the next step's first RK4 stage, and computes
    it afresh at the start of each call: stepping 1, 7, 50, ... steps at a time (the live
    lab's way) must give the very rows of one call, with friction sub-steps and, in guided,
    both stations."""
    cfg = load_preset(preset)
    n = 300
    whole = Engine(cfg, capacity=n)
    assert whole.step(n) == n
    parts = Engine(cfg, capacity=n)
    for m in (1, 1, 7, 50, 41, 200):
        assert parts.step(m) == m
    np.testing.assert_array_equal(parts.rows(), whole.rows())
    np.testing.assert_array_equal(parts.st, whole.st)
