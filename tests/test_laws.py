"""The baseline laws (``controller.law``) against what their theory fixes, never their own output.

* hybrid (Raibert-Craig): the command is the selection-matrix form S F_p + S' F_f of Raibert and
  Craig (numpy matrices at random states); a PI force loop has zero steady-state force error
  for a constant f_d, even when the feed-forward is wrong (an estimated Jacobian 10 % off);
* impedance (Hogan): at rest against a rigid surface the normal force is K times the depth of
  the rest point X_0 = X_d - n f_d / K below the tip (static f = K dx);
* constant_alpha: with S_q held at 0 the error obeys de/dt = -alpha e once S_d has died out,
  so ||e|| decays at the rate alpha (fitted on a log scale);
* switching laws mid-run starts the new law from its own initial state (the TBG re-armed:
  alpha(t_s) = 0 and the finite-time prediction holds from t_s).
"""

from __future__ import annotations

import numpy as np
import pytest

from haptic_model import Engine, load_preset, simulate
from haptic_model.presets import PresetError, apply_overrides
from haptic_model.simulation import error_norm

STILL = ["trajectory.omega=0.0", "trajectory.f2=0.0"]  # a fixed point and a constant f_d


def test_hybrid_command_is_raibert_craigs_selection_form_at_random_states():
    """The kernel's Cartesian command against Raibert-Craig's matrix form, built in numpy at
    200 random states: in contact S [K_p (X_d - X) + K_v (Xdot_d - Xdot)] with S = I - n n^T,
    plus -n [f_d + k_pf e_F + k_if I_F] - k_vf n n^T Xdot on the normal (S' = n n^T), e_F =
    f_d - f_s; in free motion the PD on all three axes and no force channel. (The closed-loop
    tests cannot see the selection or the damping's sign: the force integral hides both at
    steady state.)"""
    from haptic_model.hybrid import HY_KIF, HY_KP, HY_KPF, HY_KV, HY_KVF, hybrid_force

    rng = np.random.default_rng(20261218)
    for _ in range(200):
        g = rng.uniform([100.0, 0.0, 0.0, 0.0, 0.0], [3000.0, 50.0, 1.0, 100.0, 20.0])
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        X, Xd = rng.uniform(-0.2, 0.2, 3), rng.uniform(-0.2, 0.2, 3)
        V, Vd = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, 3)
        f_d, f_s, i_f = rng.uniform(0.0, 5.0), rng.uniform(0.0, 5.0), rng.uniform(-0.1, 0.1)
        meas = (0.1, 0.2, 0.3, 0.0, 0.0, 0.0, *X, *V)
        ref = (*Xd, *Vd, f_d)
        pd = g[HY_KP] * (Xd - X) + g[HY_KV] * (Vd - V)
        S, Sf = np.eye(3) - np.outer(n, n), np.outer(n, n)
        e_f = f_d - f_s
        want = S @ pd - n * (f_d + g[HY_KPF] * e_f + g[HY_KIF] * i_f) - g[HY_KVF] * Sf @ V
        got = hybrid_force(g, 1.0, i_f, meas, ref, f_s, *n)
        np.testing.assert_allclose(got[:3], want, rtol=1e-12, atol=1e-9)
        assert got[3] == pytest.approx(e_f, abs=1e-15)
        free = hybrid_force(g, 0.0, i_f, meas, ref, f_s, *n)
        np.testing.assert_allclose(free[:3], pd, rtol=1e-12, atol=1e-12)
        assert free[3] == 0.0


@pytest.mark.parametrize("jac_err", [0.0, 0.1])
def test_hybrid_pi_force_loop_has_zero_steady_state_force_error_on_a_plane(jac_err):
    cfg = load_preset(
        "paper", ["controller.law='hybrid'", *STILL, f"controller.jacobian_error={jac_err}"]
    )
    run = simulate(cfg, duration=3.0)
    assert not run.diverged
    late = run.t >= 2.5
    assert np.all(run["mode"][late] == 1)
    assert np.max(np.abs(run["e_f"][late])) <= 1e-4
    assert np.all(run["law"] == 2)


def test_hybrid_without_force_integral_keeps_a_static_force_error():
    """The P-only loop with a wrong Jacobian settles off f_d: the integral is what removes it
    (the check that the test above can fail)."""
    cfg = load_preset(
        "paper",
        [
            "controller.law='hybrid'",
            *STILL,
            "controller.jacobian_error=0.1",
            "controller.hybrid.k_if=0.0",
        ],
    )
    run = simulate(cfg, duration=3.0)
    late = run.t >= 2.5
    assert np.min(np.abs(run["e_f"][late])) >= 0.05


@pytest.mark.parametrize("K", [600.0, 1500.0])
@pytest.mark.parametrize("height", [0.0, 5e-4, -5e-4])
def test_impedance_static_normal_force_is_stiffness_times_rest_point_depth(K, height):
    """X_d ``height`` above the plane (z = -0.10): the tip rests on the plane, the rest point
    lies f_d/K below X_d, so f_r = K (z - z_0) = f_d - K height."""
    f1 = 3.0
    cfg = load_preset(
        "paper",
        [
            "controller.law='impedance'",
            *STILL,
            f"trajectory.f1={f1}",
            "trajectory.on_surface=false",
            f"trajectory.z1={-0.10 + height}",
            f"controller.impedance.K={K}",
        ],
    )
    run = simulate(cfg, duration=3.0)
    assert not run.diverged
    i = len(run) - 1
    n = np.array([0.0, 0.0, 1.0])
    X = np.array([run["x"][i], run["y"][i], run["z"][i]])
    X0 = np.array([run["x_d"][i], run["y_d"][i], run["z_d"][i]]) - n * f1 / K
    depth = float(n @ (X - X0))
    assert run["f_r"][i] == pytest.approx(K * depth, rel=1e-4)
    assert run["f_r"][i] == pytest.approx(f1 - K * height, rel=1e-3)
    assert abs(run["phi"][i]) <= 1e-6  # the tip is on the rigid plane


@pytest.mark.parametrize("alpha", [3.0, 6.0])
def test_constant_alpha_error_decays_at_rate_alpha(alpha):
    cfg = load_preset(
        "paper", ["controller.law='constant_alpha'", f"controller.alpha_const={alpha}"]
    )
    run = simulate(cfg, duration=1.2)
    e = error_norm(run)
    m = (run.t >= 0.25) & (run.t <= 1.0)  # after S_d (kappa = 30 1/s) has died out
    rate = -np.polyfit(run.t[m], np.log(e[m]), 1)[0]
    assert rate == pytest.approx(alpha, rel=0.03)
    assert np.all(run["alpha"] == alpha)


def test_constant_alpha_defaults_to_the_tbg_average_gain():
    cfg = load_preset("paper", ["controller.law='constant_alpha'"])
    g = cfg.tbg
    run = simulate(cfg, duration=0.05)
    assert run["alpha"][0] == pytest.approx(np.log((1 + g.delta) / g.delta) * g.alpha0 / g.t_b)


def test_switching_law_mid_run_starts_the_new_law_from_its_initial_state():
    cfg = load_preset("paper", ["sim.duration=6.0"])
    eng = Engine(cfg)
    eng.step(1500)
    eng.configure(apply_overrides(cfg, ["controller.law='impedance'"]))
    eng.step(1000)
    t_s = eng.t  # back to the paper's law: the TBG restarts here
    eng.configure(cfg)
    eng.configure(apply_overrides(cfg, ["trajectory.h=0.17"]))  # and a far reference
    eng.step(int(round((cfg.tbg.t_b + 0.1) / cfg.sim.dt)))
    run = eng.run()
    i_imp = np.argmin(np.abs(run.t - 1.5))
    i_s = np.argmin(np.abs(run.t - t_s))
    assert run["law"][i_imp] == 3 and run["t0"][i_imp] == pytest.approx(1.5)
    assert run["law"][i_s] == 0
    assert run["t0"][i_s] == pytest.approx(t_s) and run["alpha"][i_s] == 0.0
    e = error_norm(run)
    assert e[i_s] > 5e-3
    g = cfg.tbg
    predicted = e[i_s] * (g.delta / (1 + g.delta)) ** g.alpha0
    i_b = np.argmin(np.abs(run.t - (t_s + g.t_b)))
    assert abs(e[i_b] - predicted) <= 0.25 * predicted


def test_unknown_law_is_a_clear_error():
    with pytest.raises(PresetError, match="law = 'pid'.*tbg"):
        load_preset("paper", ["controller.law='pid'"])
