"""The compiled controller ``control_step`` against its independent matrix-form writing.

``haptic_model.control_reference`` writes eqs. 16-27 and the documented switching rules again
in numpy (Q as a 3x3 projector, J_hat^-1 by a linear solve, J_phi^T / N as a vector) without
importing ``controllers.py``. Both are driven here from thousands of random states: random q
within the joint limits (away from singularities), qd, references, force readings, surfaces
(plane, sphere, wavy) placed so that every phase and every switching rule occurs, both signs
(sgn, tanh), both normalisers, random gains with beta > 0, gamma_2 > 0 and an inexact J_hat.
tau, alpha, the phase and the whole controller state after the step must agree to 1e-9.
"""

from __future__ import annotations

import numpy as np
import pytest

from haptic_model.contact import ObjectParams
from haptic_model.control_reference import ControllerState, J_hat, control_reference
from haptic_model.controllers import (
    CS_DF,
    CS_DF0,
    CS_MODE,
    CS_PHASE,
    CS_REARM,
    CS_S0,
    CS_SIGF,
    CS_SIGP,
    CS_SIZE,
    CS_T0,
    ControllerParams,
    control_step,
)
from haptic_model.device import DP_L1, DP_L2, DP_TAUMAX, DeviceParams, Phantom, trig
from haptic_model.surfaces import Plane, Sphere, Wavy
from haptic_model.tbg import TBGParams

RTOL = 1e-9


def to_state(cs: np.ndarray) -> ControllerState:
    return ControllerState(
        t0=float(cs[CS_T0]),
        S0=cs[CS_S0 : CS_S0 + 3].copy(),
        sigma_p=cs[CS_SIGP : CS_SIGP + 3].copy(),
        dF=float(cs[CS_DF]),
        dF0=float(cs[CS_DF0]),
        sigma_f=float(cs[CS_SIGF]),
        constrained=bool(cs[CS_MODE]),
        rearm=bool(cs[CS_REARM]),
        phase=int(cs[CS_PHASE]),
    )


def state_vector(s: ControllerState) -> np.ndarray:
    cs = np.zeros(CS_SIZE)
    cs[CS_T0], cs[CS_S0 : CS_S0 + 3], cs[CS_SIGP : CS_SIGP + 3] = s.t0, s.S0, s.sigma_p
    cs[CS_DF], cs[CS_DF0], cs[CS_SIGF] = s.dF, s.dF0, s.sigma_f
    cs[CS_MODE], cs[CS_REARM], cs[CS_PHASE] = float(s.constrained), float(s.rearm), s.phase
    return cs


def surf_tuple(surface, x) -> tuple:
    g = surface.gradient(x)
    H = surface.hessian(x)
    return (surface.phi(x), g[0], g[1], g[2], H[0, 0], H[0, 1], H[0, 2], H[1, 1], H[1, 2], H[2, 2])


def random_surface(rng, x, phi_target):
    """A plane, sphere or wavy surface placed so that phi(x) is about phi_target."""
    kind = rng.integers(3)
    if kind == 0:
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        return Plane(point=tuple(x - phi_target * n), normal=tuple(n))
    if kind == 1:
        R = rng.uniform(0.02, 0.1)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        return Sphere(center=tuple(x - (R + phi_target) * u), radius=R)
    lx = rng.uniform(0.02, 0.08)
    ly = rng.choice([0.0, rng.uniform(0.02, 0.08)])
    w = Wavy(
        origin=(x[0] + rng.uniform(-0.05, 0.05), x[1] + rng.uniform(-0.05, 0.05), 0.0),
        amplitude=rng.uniform(0.0, 0.01),
        wavelength_x=lx,
        wavelength_y=ly,
    )
    shift = w.phi(x) - phi_target  # phi is z - z0 - h: move z0 to get phi(x) = phi_target
    return Wavy(
        origin=(w.origin[0], w.origin[1], shift),
        amplitude=w.amplitude,
        wavelength_x=lx,
        wavelength_y=ly,
    )


def random_case(rng):
    # a quarter of the cases with the actuators' saturation, the rest with it out of the way
    # (so that the unsaturated torque is compared)
    dev = Phantom(DeviceParams(tau_max=2.0 if rng.random() < 0.25 else 1e6))
    lo, hi = dev.joint_limits
    while True:
        q = rng.uniform(lo, hi)
        if np.linalg.cond(dev.jacobian(q)) < 200:
            break
    err = rng.choice([0.0, rng.uniform(-0.2, 0.2)])
    sign = str(rng.choice(["sgn", "tanh"]))
    gains = ControllerParams(
        K_d=tuple(rng.uniform(0.05, 2.0, 3)),
        kappa=rng.uniform(1, 100),
        gamma_p=rng.uniform(0, 2),
        gamma_f=rng.uniform(0, 2),
        beta=rng.uniform(0, 2),
        eta=rng.uniform(0, 50),
        gamma_2=rng.uniform(0, 0.5),
        mu=rng.choice([rng.uniform(1, 50), rng.uniform(100, 5000)]),
        sign=sign,
        lift_band=rng.choice([0.0, rng.uniform(0, 3e-3)]),
        rearm_on_contact=bool(rng.integers(2)),
        jacobian_error=err,
    )
    tbg = TBGParams(
        t_b=rng.uniform(0.2, 3),
        alpha0=rng.uniform(1.001, 3),
        delta=rng.uniform(1e-3, 0.1),
        alpha_after=rng.uniform(0, 40),
    )
    eps = rng.choice([1e-6, rng.uniform(0, 1e-3)])
    obj = ObjectParams(epsilon=eps, normaliser=str(rng.choice(["newton", "paper"])))
    x = dev.forward_kinematics(q)
    # phi(x) in every phase, exactly on the band edges now and then
    phi_t = rng.choice([rng.uniform(-3, 3) * eps, eps, -eps, 0.0, rng.uniform(-5e-3, 5e-3)])
    surface = random_surface(rng, x, phi_t)
    X_d = x + rng.normal(scale=rng.choice([1e-4, 1e-2]), size=3)
    if rng.random() < 0.5:  # reference on or near the object (phi(X_d) about lift_band)
        g = surface.gradient(X_d)
        X_d = X_d - (surface.phi(X_d) - rng.uniform(-2, 2) * max(gains.lift_band, 1e-4)) * g / (
            g @ g
        )
    qd = rng.normal(scale=rng.choice([0.01, 1.0]), size=3)
    case = dict(
        q=q,
        qd=qd,
        x=x,
        xdot=dev.jacobian(q) @ qd,
        X_d=X_d,
        Xdot_d=rng.normal(scale=0.05, size=3),
        f_d=rng.choice([0.0, rng.uniform(-1, 8)]),
        f_s=rng.uniform(-1, 10),
        t=rng.uniform(0, 10),
        dt=rng.choice([1e-3, 5e-4, 2e-3]),
        surf=surf_tuple(surface, x),
        surf_d=surf_tuple(surface, X_d),
    )
    cs = np.zeros(CS_SIZE)
    # t - t0 in the TBG, after it, at exactly t_b, or far after
    since = rng.choice([rng.uniform(0, 1.2) * tbg.t_b, tbg.t_b, rng.uniform(1, 4) * tbg.t_b])
    cs[CS_T0] = case["t"] - since
    cs[CS_S0 : CS_S0 + 3] = rng.normal(scale=0.05, size=3)
    cs[CS_SIGP : CS_SIGP + 3] = rng.normal(scale=0.1, size=3)
    cs[CS_DF], cs[CS_DF0], cs[CS_SIGF] = rng.normal(scale=0.5, size=3)
    cs[CS_MODE] = float(rng.integers(2))
    cs[CS_REARM] = float(rng.random() < 0.15)
    cs[CS_PHASE] = float(rng.integers(3))
    return dev, gains, tbg, obj, err, case, cs


def run_both(dev, gains, tbg, obj, err, c, cs):
    dph = dev.dp.copy()
    dph[DP_L1] *= 1 + err
    dph[DP_L2] *= 1 + err
    cp = gains.pack(tbg)
    op = obj.pack()
    cs_k = cs.copy()
    out_k = control_step(
        cp,
        op,
        dph,
        cs_k,
        c["t"],
        c["dt"],
        (*c["q"], *c["qd"], *c["x"], *c["xdot"]),
        trig(*c["q"]),
        (*c["X_d"], *c["Xdot_d"], c["f_d"]),
        c["f_s"],
        c["surf"],
        c["surf_d"],
    )
    state = to_state(cs)
    tau, alpha, phase = control_reference(
        gains,
        tbg,
        obj,
        (dph[DP_L1], dph[DP_L2]),
        dph[DP_TAUMAX],
        state,
        c["t"],
        c["dt"],
        c["q"],
        c["qd"],
        c["x"],
        c["xdot"],
        c["X_d"],
        c["Xdot_d"],
        c["f_d"],
        c["f_s"],
        c["surf"][0],
        c["surf"][1:4],
        c["surf_d"][0],
        c["surf_d"][1:4],
    )
    return np.array(out_k[:3]), out_k[3], out_k[4], cs_k, tau, alpha, phase, state


N_CASES = 3000


@pytest.fixture(scope="module")
def cases():
    rng = np.random.default_rng(20261216)
    out = []
    for _ in range(N_CASES):
        case = random_case(rng)
        out.append((case, run_both(*case)))
    return out


def test_reference_jacobian_is_the_devices_for_exact_lengths():
    dev = Phantom(DeviceParams())
    rng = np.random.default_rng(1)
    lo, hi = dev.joint_limits
    for _ in range(50):
        q = rng.uniform(lo, hi)
        np.testing.assert_allclose(
            J_hat(dev.params.l1, dev.params.l2, q), dev.jacobian(q), rtol=0, atol=1e-15
        )


def test_matrix_form_controller_gives_control_step_torque_at_random_states(cases):
    worst = 0.0
    for (_, _, _, _, _, c, _), (tau_k, *_rest, tau_r, _a, _p, _s) in cases:
        scale = max(np.max(np.abs(tau_r)), 1e-3)
        d = np.max(np.abs(tau_k - tau_r)) / scale
        worst = max(worst, d)
        assert d <= RTOL, (tau_k, tau_r, c)
    assert worst <= RTOL


def test_matrix_form_controller_gives_control_step_alpha_phase_and_state(cases):
    for (_, _g, _, _, _, c, _), (_, a_k, p_k, cs_k, _, a_r, p_r, state) in cases:
        assert p_k == p_r
        assert a_k == pytest.approx(a_r, rel=RTOL, abs=1e-12)
        np.testing.assert_allclose(state_vector(state), cs_k, rtol=RTOL, atol=1e-12, err_msg=str(c))


def test_random_states_cover_every_phase_law_and_switching_rule(cases):
    """The random set is only a proof if it meets every branch."""
    phases, laws, starts, rearms, approach, saturated = set(), set(), 0, 0, 0, 0
    signs, norms = set(), set()
    for (dev, gains, _t, obj, _, c, cs), (tau_k, _, p_k, cs_k, *_r) in cases:
        phases.add(int(p_k))
        laws.add(int(cs_k[CS_MODE]))
        signs.add(gains.sign)
        norms.add(obj.normaliser)
        if cs_k[CS_MODE] == 1 and cs[CS_MODE] == 0:
            starts += 1
        if cs_k[CS_T0] == c["t"]:
            rearms += 1
        if cs_k[CS_MODE] == 0 and c["surf_d"][0] <= gains.lift_band and c["f_d"] > 0:
            approach += 1
        if np.any(np.abs(tau_k) == dev.params.tau_max):
            saturated += 1
    assert phases == {0, 1, 2} and laws == {0, 1}
    assert signs == {"sgn", "tanh"} and norms == {"newton", "paper"}
    for count in (starts, rearms, approach, saturated):
        assert count >= 30, (starts, rearms, approach, saturated)
