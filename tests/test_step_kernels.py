"""The pieces that make one control step cheap, each against what it must equal.

* The RK4 stages take trig(q + dq) from trig(q) by the angle-sum formulas with short Taylor
  series for small increments: they must agree with the library's sine and cosine to an ulp.
* A state is solved once (``contact_terms``) for every torque applied to it
  (``rates_with``): the contact force for each torque must equal eq. (9) written literally
  in numpy (``contact_force_eq9``), so nothing of the torque may hide in the shared terms.
* ``Engine.substeps_done`` counts the RK4 sub-steps a run needed: one per control step where
  the plant is not stiff, more where the smoothed friction is stiff (near rest).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from haptic_model import ObjectParams, Phantom, Plane, load_preset
from haptic_model.contact import (
    contact_force_eq9,
    contact_terms,
    inverse_mass,
    inverse_tip_inertia_trace,
    rates_with,
)
from haptic_model.device import jacobian9_t, mass4_t, trig
from haptic_model.engine import Engine
from haptic_model.loop import inverse_inertia_along, small_sincos, stable_substeps, trig_shift

SEED = 20261216


@pytest.mark.parametrize("d", [0.0, 1e-12, -3e-7, 2e-4, -0.004, 0.03, -0.0999, 0.1, 0.25, -2.0])
def test_small_increment_sine_and_cosine_agree_with_the_library_within_an_ulp(d):
    s, c = small_sincos(d)
    assert abs(s - math.sin(d)) <= math.ulp(math.sin(d)) or s == math.sin(d)
    assert abs(c - math.cos(d)) <= math.ulp(math.cos(d))


def test_small_increment_series_hold_an_ulp_over_their_whole_range():
    """Dense over |d| < 0.1, where the series are used: a wrong factorial ratio in any term
    up to d^9 would show as an error far above an ulp near the range's end."""
    worst = 0.0
    for d in np.linspace(-0.0999999, 0.0999999, 4001):
        s, c = small_sincos(float(d))
        if d != 0.0:
            worst = max(worst, abs(s - math.sin(d)) / math.ulp(math.sin(d)))
        worst = max(worst, abs(c - math.cos(d)) / math.ulp(math.cos(d)))
    assert worst <= 1.0


def test_shifted_trig_equals_trig_of_the_shifted_angles():
    rng = np.random.default_rng(SEED)
    for _ in range(500):
        q = rng.uniform(-math.pi, math.pi, 3)
        d = rng.uniform(-0.3, 0.3, 3) * rng.choice([1e-4, 1e-2, 1.0])
        got = np.array(trig_shift(trig(*q), *d))
        want = np.array(trig(*(q + d)))
        assert np.max(np.abs(got - want)) <= 4e-16, (q, d)


def test_one_solve_of_a_state_gives_eq9_force_for_every_torque():
    """The shared terms carry no torque: two very different torques on one solve give the
    contact forces of two separate literal eq. (9) solves (no friction, no texture, where
    eq. 9 is the whole story)."""
    dev = Phantom()
    plane = Plane(point=(0.16, 0.0, -0.10), normal=(0.0, 0.0, 1.0))
    obj = ObjectParams(m=0.1, b=30.0, k=2000.0)
    rng = np.random.default_rng(SEED)
    checked = 0
    for _ in range(40):
        x = np.array([0.16, 0.0, -0.10]) + rng.uniform(-0.03, 0.03, 3) * [1, 1, 0]
        x[2] += rng.uniform(-2e-4, 0.0)  # in the band, slightly inside
        q = dev.inverse_kinematics(x)
        qd = rng.uniform(-1.0, 1.0, 3)
        g, H = plane.gradient(x), plane.hessian(x)
        surf = (plane.phi(x), *g, H[0, 0], H[0, 1], H[0, 2], H[1, 1], H[1, 2], H[2, 2])
        ct = contact_terms(dev.dp, obj.pack(), 0.0, trig(*q), *qd, *x, surf)
        friction = dev.friction(q, qd)
        for tau in (rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.3, 0.3, 3) - [0.0, 0.5, 0.2]):
            out = rates_with(ct, *(tau + friction))
            want = contact_force_eq9(dev, plane, obj, q, qd, tau)
            if want > 0.0:  # active contact: the compiled solve must give eq. (9)'s force
                assert out[3] == pytest.approx(want, rel=1e-9, abs=1e-12)
                checked += 1
            else:  # eq. (9) pulls: the unilateral contact lets go
                assert out[3] == 0.0
    assert checked >= 20


def test_sub_step_count_is_one_per_control_step_without_stiff_parts():
    cfg = load_preset("free-motion")
    eng = Engine(cfg)
    assert eng.step(2000) == 2000
    assert eng.substeps_done == 2000


def test_sub_step_count_rises_where_friction_near_rest_is_stiff():
    """The texture preset starts at rest on its way to a rough surface: the periods after the
    touch, with the tip slow and the friction stiff, need several sub-steps; once sliding
    each period needs one or a few."""
    eng = Engine(load_preset("texture"))
    eng.step(1000)
    early = eng.substeps_done
    eng.step(2000)
    sliding = eng.substeps_done - early
    assert early > 1000
    assert 2000 <= sliding < early * 2
    eng.reset()
    assert eng.substeps_done == 0


def test_friction_sub_steps_bound_the_frictions_true_rate_and_equal_the_trace_at_rest():
    """The smoothed friction f_T = -mu f_r P v / s, s = sqrt(|P v|^2 + v_s^2) (P the tangent
    projector), makes the tip velocity's dynamics v' = -A K v locally, A = J M^-1 J^T and
    K = mu f_r (P / s - P v v^T P / s^3) its Jacobian. At random states and sliding speeds
    (numpy, eigenvalues of A K): the count stable_substeps gives is never below
    dt rho(A K) (the bound holds), at rest it is the whole trace's dt mu f_r trace(A) / v_s,
    and at speed it is below the trace's. dt is taken large so that the count (a ceiling)
    resolves the rate to 1 %; the object's own dynamics are switched off (k = b = 0)."""
    dev = Phantom()
    obj = ObjectParams(m=0.1, b=0.0, k=0.0, mu=0.3, slip_velocity=5e-3).pack()
    n = np.array([0.0, 0.0, 1.0])
    P = np.eye(3) - np.outer(n, n)
    rng = np.random.default_rng(SEED)
    f_r, vs = 2.0, 5e-3
    credited = 0
    for _ in range(200):
        x = np.array([0.16, 0.0, -0.10]) + rng.uniform(-0.05, 0.05, 3) * [1, 1, 0.5]
        q = dev.inverse_kinematics(x)
        T = trig(*q)
        J9 = jacobian9_t(dev.dp, T)
        mi = inverse_mass(*mass4_t(dev.dp, T))
        J = np.array(J9).reshape(3, 3)
        A = J @ np.linalg.inv(dev.mass_matrix(q)) @ J.T
        tr = inverse_tip_inertia_trace(J9, mi)
        assert tr == pytest.approx(np.trace(A), rel=1e-12)
        speed = rng.choice([0.0, 5e-4, 1e-3, 5e-3, 0.03, 0.2])
        d = P @ rng.normal(size=3)
        if rng.random() < 0.5:  # the worst direction: the lightest in the tangent plane
            w, V = np.linalg.eigh(P @ A @ P)
            d = V[:, -1]
        v = speed * d / np.linalg.norm(d)
        s = math.sqrt(speed * speed + vs * vs)
        K = 0.3 * f_r * (P / s - np.outer(P @ v, P @ v) / s**3)
        rho = float(np.max(np.abs(np.linalg.eigvals(A @ K))))
        tl = inverse_inertia_along(J9, mi, *v)
        if speed > 0.0:
            assert tl == pytest.approx(v @ A @ v / (v @ v), rel=1e-12)
        dt = 99.5 / (0.3 * f_r / s * tr)  # the trace alone: 99.5, counted 100
        count = stable_substeps(dev.dp, obj, tr, tl, mi, f_r, speed, True, dt, 0)
        assert count >= dt * rho * (1 - 1e-12)
        if speed == 0.0:
            assert count == 100
        else:
            assert count <= 100
            credited += count < 99
    assert credited >= 40  # sliding fast, the along-direction share is taken off
