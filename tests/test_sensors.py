"""[sensors]: what the controller sees, against the sensor models' definitions.

Expected values come from the definitions (a count is 2 pi / (counts ratio) rad; a B-bit DAC
over +-R has steps 2 R / 2^B; a zero-order hold repeats the torque; Gaussian noise has the
given mean and spread; a first-order low-pass delays a slow signal by 1 / (2 pi f_c)), and the
reproducibility promise (the same preset gives the same run, bit for bit).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from haptic_model import Engine, load_preset, simulate
from haptic_model.columns import SENSED_COLUMNS
from haptic_model.presets import PresetError, dumps_preset, loads_preset

EPS = ["object.epsilon=1e-4"]  # a contact band wider than the encoder's tip resolution
NOISY = EPS + [
    "sensors.encoder_counts=2000",
    "sensors.velocity_cutoff=100.0",
    "sensors.force_sigma=0.05",
    "sensors.force_bandwidth=200.0",
    "sensors.dac_bits=12",
    "sensors.seed=7",
]


def all_columns(run) -> np.ndarray:
    return np.column_stack([run[c] for c in run.csv_columns()])


def test_sensors_off_by_default_and_controller_sees_the_truth():
    run = simulate(load_preset("paper"), duration=0.5)
    assert not run.config.sensors.active
    assert not set(SENSED_COLUMNS) & set(run.csv_columns())
    for j in (1, 2, 3):
        np.testing.assert_array_equal(run[f"q{j}_s"], run[f"q{j}"])
        np.testing.assert_array_equal(run[f"qd{j}_s"], run[f"qd{j}"])


def test_same_preset_gives_the_same_noisy_run_bit_for_bit_in_one_go_or_in_chunks():
    cfg = load_preset("paper", NOISY)
    a = simulate(cfg, duration=1.0)
    b = simulate(loads_preset(dumps_preset(cfg)), duration=1.0)  # through its saved .toml
    np.testing.assert_array_equal(all_columns(a), all_columns(b))
    eng = Engine(cfg)
    for n in (1, 333, 17, 649):
        eng.step(n)
    np.testing.assert_array_equal(all_columns(eng.run()), all_columns(a))
    c = simulate(load_preset("paper", NOISY + ["sensors.seed=8"]), duration=1.0)
    assert not np.array_equal(c["f_s"], a["f_s"])
    assert set(SENSED_COLUMNS) <= set(a.csv_columns())


def test_encoder_reports_whole_counts_of_the_documented_resolution():
    cfg = load_preset("paper", EPS + ["sensors.encoder_counts=2000", "sensors.drive_ratio=13.0"])
    r = 2 * math.pi / (2000 * 13.0)
    assert cfg.sensors.resolution == pytest.approx(r)
    run = simulate(cfg, duration=1.0)
    for j in (1, 2, 3):
        qs, q = run[f"q{j}_s"], run[f"q{j}"]
        counts = qs / r
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
        assert np.max(np.abs(qs - q)) <= r / 2 + 1e-12
    assert np.any(run["q1_s"] != run["q1"])


def test_dac_delivers_torques_on_its_grid_and_within_its_range():
    cfg = load_preset("paper", ["sensors.dac_bits=10", "sensors.dac_range=1.5"])
    run = simulate(cfg, duration=1.0)
    step = 2 * 1.5 / 2**10
    for j in (1, 2, 3):
        levels = run[f"tau{j}"] / step
        np.testing.assert_allclose(levels, np.round(levels), atol=1e-9)
        assert np.max(np.abs(run[f"tau{j}"])) <= 1.5


@pytest.mark.parametrize("n", [2, 5])
def test_torque_is_held_between_control_instants(n):
    cfg = load_preset("paper", [f"sensors.control_period={n * 1e-3}"])
    run = simulate(cfg, duration=0.3)
    tau = run["tau2"]
    blocks = tau[: len(tau) // n * n].reshape(-1, n)
    np.testing.assert_array_equal(blocks, blocks[:, :1].repeat(n, axis=1))
    assert len(np.unique(blocks[:, 0])) > 10  # and it does change at the control instants


def test_control_period_must_be_a_multiple_of_dt():
    cfg = load_preset("paper", ["sensors.control_period=0.0015"])
    with pytest.raises(ValueError, match="control_period = 0.0015.*multiple of sim.dt"):
        simulate(cfg, duration=0.01)
    with pytest.raises(PresetError, match="dac_bits = 40"):
        load_preset("paper", ["sensors.dac_bits=40"])


def test_force_sensor_noise_has_the_given_bias_and_spread():
    """In free motion (the true force is 0) the reading is bias + sigma N(0, 1)."""
    cfg = load_preset("free-motion", ["sensors.force_sigma=0.2", "sensors.force_bias=0.3"])
    run = simulate(cfg, duration=2.0)
    free = run["f_r"] == 0.0
    fs = run["f_s"][free]
    assert len(fs) > 1500
    assert np.mean(fs) == pytest.approx(0.3, abs=4 * 0.2 / math.sqrt(len(fs)))
    assert np.std(fs) == pytest.approx(0.2, rel=0.06)
    # white: successive readings uncorrelated
    d = fs - fs.mean()
    assert abs(np.corrcoef(d[:-1], d[1:])[0, 1]) <= 0.08


def test_filtered_difference_velocity_lags_the_true_rate_by_the_filter_time_constant():
    """A first-order low-pass delays a slow signal by 1/(2 pi f_c), the backward difference by
    half a control period: the sensed joint rate best matches the true one shifted by that."""
    fc = 40.0
    cfg = load_preset(
        "paper", EPS + ["sensors.encoder_counts=200000", f"sensors.velocity_cutoff={fc}"]
    )
    run = simulate(cfg, duration=4.0)
    m = run.t >= 1.5  # steady circling: slow joint rates
    w, ws = run["qd1"][m], run["qd1_s"][m]
    lags = np.arange(0, 15)
    err = [np.sqrt(np.mean((ws[L:] - w[: len(w) - L]) ** 2)) for L in lags]
    best = lags[int(np.argmin(err))] * 1e-3
    expected = 1 / (2 * math.pi * fc) + 0.5e-3
    assert best == pytest.approx(expected, abs=1.1e-3)


def law_torque(packed, cp, q, w, t, ref, f_true):
    """(tau, the sensed q, the sensed qd) of sense_and_control at a first control instant for
    the joint state (q, w), its tip, tip velocity and the surface there (numpy kinematics)."""
    from haptic_model.device import trig
    from haptic_model.sensors import CS_TOTAL, sense_and_control
    from haptic_model.surfaces import surface_eval

    a, dev = packed.arrays, packed.device
    x = dev.forward_kinematics(q)
    v = dev.jacobian(q) @ w
    surf = surface_eval(a["kind"], a["sp"], a["grid"], *x)
    surf_d = surface_eval(a["kind"], a["sp"], a["grid"], *ref[:3])
    meas = (*q, *w, *x, *v)
    out = sense_and_control(
        cp, a["op"], a["dp"], a["dph"], a["kind"], a["sp"], a["grid"], np.zeros(CS_TOTAL), 0,
        t, packed.cfg.sim.dt, meas, trig(*q), ref, f_true, surf, surf_d,
    )  # fmt: skip
    return np.array(out[:3]), np.array(out[5:8]), np.array(out[8:11])


def test_the_law_is_given_the_sensed_joints_and_their_kinematics_not_the_true_ones():
    """With a coarse encoder (200 counts, 13:1: 2.4e-3 rad a count) the law must act on the
    quantised angles q_s = r round(q / r) alone: its torque at the first control instant is
    the torque the same law gives, with ideal sensors, to the state q_s (the true joint rates:
    no velocity filter), its tip fk(q_s), tip velocity J(q_s) qd and the surface there. The
    sensed state is rebuilt here with numpy (the numpy Phantom, the documented resolution)."""
    from haptic_model.engine import pack_config
    from haptic_model.sensors import SN_ON, SN_RES
    from haptic_model.trajectories import desired

    packed = pack_config(load_preset("paper", overrides=EPS + ["sensors.encoder_counts=200"]))
    a = packed.arrays
    r = 2.0 * math.pi / (200 * 13.0)
    assert a["cp"][SN_RES] == pytest.approx(r, rel=1e-15)
    ideal = a["cp"].copy()
    ideal[SN_ON] = 0.0
    rng = np.random.default_rng(11)
    differ = 0
    for _ in range(30):
        x = np.array([0.16, 0.0, -0.1]) + rng.uniform(-0.03, 0.03, 3) * [1, 1, 0.1]
        q = packed.device.inverse_kinematics(x) + rng.uniform(-0.4, 0.4, 3) * r
        w = rng.uniform(-0.5, 0.5, 3)
        t = float(rng.uniform(0.0, 3.0))
        ref = desired(a["tp"], a["table"], np.zeros(7), t)
        f_true = float(rng.uniform(0.0, 6.0))
        q_s = r * np.floor(q / r + 0.5)
        got, seen_q, seen_w = law_torque(packed, a["cp"], q, w, t, ref, f_true)
        np.testing.assert_array_equal(seen_q, q_s)  # what the controller saw
        np.testing.assert_array_equal(seen_w, w)
        want, _, _ = law_torque(packed, ideal, q_s, w, t, ref, f_true)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
        truth, _, _ = law_torque(packed, ideal, q, w, t, ref, f_true)
        differ += not np.allclose(got, truth, rtol=1e-9, atol=1e-12)
    assert differ >= 20  # the quantisation changes the torque: the check has teeth
