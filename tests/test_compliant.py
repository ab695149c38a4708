"""The compliant (Kelvin-Voigt) contact model, against what a spring-damper object must do.

Expected values come from theory, not from the code: the statics of a spring (a steady press f
sinks delta = f / k), the closed-form impact of a unilateral linear spring-damper on a mass
(restitution and contact time), unilaterality (the object never pulls), the Cartesian
decomposition of the generalized contact force (normal f_n, friction mu f_n against sliding,
texture added to f_n), the stability limit of RK4 (|lambda| h <= 2.83 on the imaginary axis),
and an independent stiff solver (the numpy ReferencePlant under Radau).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from haptic_model import (
    DeviceParams,
    ObjectParams,
    Phantom,
    Plane,
    PresetError,
    Sphere,
    Wavy,
    load_preset,
    simulate,
)
from haptic_model.contact import (
    COMPLIANT_B_MAX,
    COMPLIANT_K_MAX,
    M_EFF_MIN,
    OP_EPS,
    OP_MODEL,
    OP_SIZE,
    compliant_substeps,
    constrained_dynamics,
    tip_mass_bound,
)
from haptic_model.controllers import PHASE_C, phase_of
from haptic_model.device import jacobian9, trig
from haptic_model.loop import NSUB_SWITCH, integrate_station, station_geometry
from haptic_model.reference import ReferencePlant, simulate_reference
from haptic_model.simulation import rk4_hold

SEED = 20261216
PLANE = Plane(point=(0.16, 0.0, -0.10), normal=(0.0, 0.0, 1.0))


def compliant(**kw) -> ObjectParams:
    return ObjectParams(model="compliant", **kw)


@pytest.fixture(scope="module")
def dev() -> Phantom:
    return Phantom()


@pytest.fixture(scope="module")
def lossless() -> Phantom:
    """The PHANToM without joint friction: an impact then loses energy only to the object."""
    return Phantom(DeviceParams(B0=(0.0, 0.0, 0.0)))


def surf_tuple(surface, x) -> tuple:
    g, H = surface.gradient(x), surface.hessian(x)
    return (surface.phi(x), g[0], g[1], g[2], H[0, 0], H[0, 1], H[0, 2], H[1, 1], H[1, 2], H[2, 2])


def kernel(dev, obj, surface, q, qd, tau, t=0.0):
    """The engine's contact kernel with every non-contact torque: tau + friction/stops."""
    q, qd, tau = (np.asarray(v, float) for v in (q, qd, tau))
    applied = tau + dev.friction(q, qd)
    x = dev.forward_kinematics(q)
    out = constrained_dynamics(
        dev.dp,
        obj.pack(),
        t,
        q[0],
        q[1],
        q[2],
        qd[0],
        qd[1],
        qd[2],
        applied[0],
        applied[1],
        applied[2],
        x[0],
        x[1],
        x[2],
        surf_tuple(surface, x),
    )
    return np.array(out[:3]), out[3], out[4], out[5], out[6]


def tip_force(dev, q, qd, tau, qdd) -> np.ndarray:
    """F at the tip with J^T F = M qdd - (tau + friction - C qd - G): what the object applies."""
    tau_c = dev.mass_matrix(q) @ qdd - (
        tau + dev.friction(q, qd) - dev.coriolis(q, qd) @ qd - dev.gravity(q)
    )
    return np.linalg.solve(dev.jacobian(q).T, tau_c)


def tip_mass(dev, q, n) -> float:
    """m_eff = 1 / (n^T J M^-1 J^T n): the tip's inertia along n."""
    J = dev.jacobian(q)
    return 1.0 / float(n @ J @ np.linalg.solve(dev.mass_matrix(q), J.T @ n))


def normal_at(surface, x) -> np.ndarray:
    g = surface.gradient(x)
    return g / np.linalg.norm(g)


def press_statically(dev, obj, surface, x0, f, T=1.0, dt=1e-3, nsub=2, check=True, engine=False):
    """From rest on the surface at x0, push the tip with f along -n (n at the tip, updated each
    control step dt, the weight carried: tau = G + J^T (-f n)) through RK4: ``nsub`` fixed
    sub-steps a period, or with ``engine`` the engine's own period integrator
    (:func:`~haptic_model.loop.integrate_station`: ``nsub`` is then its minimum, and it adds
    what the plant needs). Returns the final q, the phases seen after the first 0.2 s and the
    deepest penetration seen [m]."""
    kind, sp, grid = surface.pack()
    op = obj.pack()
    q, qd = dev.inverse_kinematics(x0), np.zeros(3)
    phases = set()
    deepest = 0.0
    for i in range(int(round(T / dt))):
        x = dev.forward_kinematics(q)
        deepest = max(deepest, -surface.phi(x))
        if i * dt >= 0.2:
            phases.add(phase_of(op, surface.phi(x)))
        tau = dev.gravity(q) + dev.jacobian(q).T @ (-f * normal_at(surface, x))
        if engine:
            g = station_geometry(dev.dp, op, kind, sp, grid, i * dt, *q, *qd)
            out = integrate_station(
                dev.dp, op, kind, sp, grid, i * dt, dt, nsub, NSUB_SWITCH,
                (*q, *qd), tuple(tau), g, f, (i + 1) * dt,
            )[0]  # fmt: skip
        else:
            out = rk4_hold(dev.dp, op, kind, sp, grid, i * dt, dt / nsub, nsub, *q, *qd, *tau)
        q, qd = np.array(out[:3]), np.array(out[3:6])
        if not np.all(np.isfinite(q)) or np.abs(qd).max() > 200.0:
            assert not check, f"diverged at t = {i * dt:.3f} s"
            break
    return q, phases, deepest


# ----------------------------------------------------------------------------- the switch


def test_constrained_stays_the_default_model_and_the_paper_presets_model():
    """The paper's model is what a preset gets unless it asks for the compliant one, and the
    packed layout only grew at its end (OP_EPS keeps its index)."""
    assert ObjectParams().model == "constrained"
    assert load_preset("paper").object.model == "constrained"
    assert OP_EPS == 13 and OP_MODEL == OP_SIZE - 1 == 14
    assert ObjectParams().pack()[OP_MODEL] == 0.0 and compliant().pack()[OP_MODEL] == 1.0
    assert load_preset("deformable").object.model == "compliant"


def test_the_two_models_differ_where_they_must(dev):
    """Same state 2 mm inside a plane, pressing 3 N, at rest: the constrained multiplier holds
    the tip (eq. 6 pulls phi back to 0 whatever the press), the spring pushes k delta."""
    q = dev.inverse_kinematics(np.array([0.16, 0.0, -0.102]))
    tau = dev.gravity(q) + dev.jacobian(q).T @ np.array([0.0, 0.0, -3.0])
    _, f_kv, *_ = kernel(dev, compliant(k=300.0, b=12.0), PLANE, q, np.zeros(3), tau)
    assert f_kv == pytest.approx(300.0 * 0.002, rel=1e-9)
    obj = ObjectParams(k=300.0, b=12.0, m=0.1)
    _, f_con, *_ = kernel(dev, obj, PLANE, q, np.zeros(3), tau)
    assert f_con > 3.0  # eq. 9: the press plus what drives phi'' = -k phi / m back out


# ----------------------------------------------------------------------------- statics


@pytest.mark.parametrize(
    "k, b, f", [(300.0, 12.0, 3.0), (2000.0, 30.0, 5.0), (2.0e4, 30.0, 2.0), (3.0e5, 80.0, 4.0)]
)
def test_static_press_on_plane_settles_at_depth_f_over_k(dev, k, b, f):
    """tau = G(q) + J^T (-f n), 1 s at the engine's 1 ms x 2 RK4: depth f/k within 2 %
    (measured within 1e-5), and the press stays in phase c (phi < -epsilon) throughout."""
    q, phases, _ = press_statically(dev, compliant(k=k, b=b), PLANE, (0.16, 0.0, -0.10), f)
    depth = -PLANE.phi(dev.forward_kinematics(q))
    assert depth == pytest.approx(f / k, rel=0.02)
    assert phases == {PHASE_C}


def test_static_press_on_sphere_settles_at_depth_f_over_k(dev):
    sphere = Sphere(center=(0.16, 0.0, -0.16), radius=0.06)
    x0 = np.array([0.16, 0.0, -0.16]) + 0.06 * np.array([0.3, 0.2, 1.0]) / math.sqrt(1.13)
    q, phases, _ = press_statically(dev, compliant(k=1000.0, b=20.0), sphere, x0, 4.0)
    x = dev.forward_kinematics(q)
    depth = 0.06 - float(np.linalg.norm(x - np.array([0.16, 0.0, -0.16])))
    assert depth == pytest.approx(4.0 / 1000.0, rel=0.02)
    assert phases == {PHASE_C}


def distance_to_wavy(surface: Wavy, x) -> float:
    """The true distance from x to the wavy surface z = z0 + A sin(kx (x - x0)) cos(...)."""
    ox, oy, oz = surface.origin
    A, lx = surface.amplitude, surface.wavelength_x

    def d2(u):
        z = oz + A * math.sin(2 * math.pi * (u - ox) / lx)
        return (u - x[0]) ** 2 + (z - x[2]) ** 2

    us = np.linspace(x[0] - 0.02, x[0] + 0.02, 40001)
    u0 = us[int(np.argmin([d2(u) for u in us]))]
    from scipy.optimize import minimize_scalar

    return math.sqrt(minimize_scalar(d2, bracket=(u0 - 1e-6, u0, u0 + 1e-6)).fun)


def test_static_press_on_wavy_slope_sinks_f_over_k_along_the_normal(dev):
    """On the wavy height field |grad phi| = sqrt(1 + h_x^2) = 1.18 on its steepest slope; the
    model's delta = -phi/|grad phi| makes the true distance to the surface f/k within 2 %
    (using -phi would sink only 1/1.18 of it)."""
    wavy = Wavy(origin=(0.15, 0.0, -0.10), amplitude=0.005, wavelength_x=0.05, wavelength_y=0.0)
    x0 = np.array([0.15, 0.0, -0.10])  # an inflection: steepest slope, no curvature
    assert np.linalg.norm(wavy.gradient(x0)) == pytest.approx(math.hypot(1, 0.2 * math.pi))
    k, f = 1000.0, 2.0
    q, phases, _ = press_statically(dev, compliant(k=k, b=20.0), wavy, x0, f)
    x = dev.forward_kinematics(q)
    assert wavy.phi(x) < 0
    assert distance_to_wavy(wavy, x) == pytest.approx(f / k, rel=0.02)
    assert phases == {PHASE_C}


# ----------------------------------------------------------------------------- impact


def unilateral_restitution(zeta: float) -> tuple[float, float]:
    """(e, theta*) of m delta'' + b delta' + k delta = 0 entered at speed v0 with the force
    clipped at 0: the force k delta + b delta' vanishes at omega_d t = theta* =
    pi - atan2(2 zeta s, 1 - 2 zeta^2), s = sqrt(1 - zeta^2), where the exit speed is
    e v0 = v0 exp(-zeta theta* / s) (Schwager & Poschel, Granular Matter 9, 465 (2007)).
    The bilateral oscillator, which pulls on the stylus until delta = 0 at theta = pi, gives
    the textbook exp(-zeta pi / s) instead."""
    s = math.sqrt(1.0 - zeta * zeta)
    theta = math.pi - math.atan2(2.0 * zeta * s, 1.0 - 2.0 * zeta * zeta)
    return math.exp(-zeta * theta / s), theta


def impact_start(dev, v0, gap=1e-3):
    x0 = np.array([0.16, 0.0, -0.10 + gap])
    q = dev.inverse_kinematics(x0)
    qd = np.linalg.solve(dev.jacobian(q), np.array([0.0, 0.0, -v0]))
    return q, qd


def kv_force(dev, obj, q, qd) -> float:
    """k delta + b delta' on the plane (unclipped), from the definition of the object."""
    x = dev.forward_kinematics(q)
    return obj.k * -PLANE.phi(x) - obj.b * float((dev.jacobian(q) @ qd)[2])


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.6, 0.85])
def test_impact_rebounds_with_unilateral_spring_damper_restitution(lossless, zeta):
    """The stylus hits the plane at v0 = 5 cm/s, weight carried (tau = G(q)), no joint
    friction. Along n the tip is m_eff delta'' = -f_n, m_eff = 1/(n^T J M^-1 J^T n), so with
    b = 2 zeta sqrt(k m_eff) the exit speed is e v0 and the force lasts theta*/omega_d (see
    unilateral_restitution). Tolerance 1 %: m_eff changes by < 0.1 % over the 0.5 mm
    indentation, and the velocity-product terms (J' qd, C qd ~ v0^2 / l) are < 0.2 % of the
    contact force at 5 cm/s (measured: e within 0.1 %, contact time within 0.08 %). The
    bilateral formula exp(-zeta pi/s)
    is 2-60 % lower and must NOT match: the object does not pull the stylus back."""
    dev = lossless
    v0, k = 0.05, 2000.0
    q0, qd0 = impact_start(dev, v0)
    n = np.array([0.0, 0.0, 1.0])
    m_eff = tip_mass(dev, dev.inverse_kinematics(np.array([0.16, 0.0, -0.10])), n)
    b = 2.0 * zeta * math.sqrt(k * m_eff)
    obj = compliant(k=k, b=b)

    def rhs(_t, y):
        return np.concatenate([y[3:], kernel(dev, obj, PLANE, y[:3], y[3:], dev.gravity(y[:3]))[0]])

    def touch(_t, y):
        return PLANE.phi(dev.forward_kinematics(y[:3]))

    touch.terminal, touch.direction = True, -1.0
    first = solve_ivp(
        rhs,
        (0.0, 0.1),
        np.concatenate([q0, qd0]),
        method="DOP853",
        rtol=1e-11,
        atol=1e-13,
        events=touch,
    )
    t_in, y_in = first.t_events[0][0], first.y_events[0][0]
    v_in = -(dev.jacobian(y_in[:3]) @ y_in[3:])[2]

    def release(_t, y):
        return kv_force(dev, obj, y[:3], y[3:])

    release.terminal, release.direction = True, -1.0
    inside = solve_ivp(
        rhs,
        (t_in, t_in + 0.2),
        y_in,
        method="DOP853",
        rtol=1e-11,
        atol=1e-13,
        events=release,
        dense_output=True,
    )
    t_out, y_out = inside.t_events[0][0], inside.y_events[0][0]
    v_out = (dev.jacobian(y_out[:3]) @ y_out[3:])[2]
    # the force was positive all along and the tip indented, never deeper than v0/omega
    ts = np.linspace(t_in, t_out, 400)[1:-1]
    forces = [
        kernel(dev, obj, PLANE, y[:3], y[3:], dev.gravity(y[:3]))[1] for y in inside.sol(ts).T
    ]
    assert min(forces) > 0.0
    e, theta = unilateral_restitution(zeta)
    omega = math.sqrt(k / m_eff)
    omega_d = omega * math.sqrt(1.0 - zeta * zeta)
    assert v_out / v_in == pytest.approx(e, rel=0.01)
    assert t_out - t_in == pytest.approx(theta / omega_d, rel=0.01)
    bilateral = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    assert v_out / v_in > bilateral * 1.015
    # after the release the stylus flies out, still inside for a while, with no force
    after = solve_ivp(
        rhs,
        (t_out, t_out + 2e-3),
        y_out,
        method="DOP853",
        rtol=1e-11,
        atol=1e-13,
        t_eval=np.linspace(t_out, t_out + 2e-3, 41)[1:],
    )
    still_inside = [y for y in after.y.T if PLANE.phi(dev.forward_kinematics(y[:3])) < 0]
    assert still_inside
    for y in still_inside:
        assert kernel(dev, obj, PLANE, y[:3], y[3:], dev.gravity(y[:3]))[1] == 0.0


def engine_impact(dev, obj, v0, nsub, dt=1e-3, T=0.08):
    """The same impact through the engine's integrator; returns (v_in, v_out, f_r samples)."""
    kind, sp, grid = PLANE.pack()
    op = obj.pack()
    q, qd = impact_start(dev, v0)
    vz, fr = [], []
    for i in range(int(round(T / dt))):
        vz.append(float((dev.jacobian(q) @ qd)[2]))
        out = rk4_hold(
            dev.dp, op, kind, sp, grid, i * dt, dt / nsub, nsub, *q, *qd, *dev.gravity(q)
        )
        fr.append(out[6])
        q, qd = np.array(out[:3]), np.array(out[3:6])
    vz, fr = np.array(vz), np.array(fr)
    touched = np.flatnonzero(fr > 0)
    return -vz[touched[0] - 1], vz[touched[-1] + 2], fr


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.6])
def test_engine_impact_restitution_within_the_force_jump_bound(lossless, zeta):
    """At the engine's 1 ms x 2 RK4 sub-steps the Kelvin-Voigt force jumps from 0 to b v0 at
    the touch inside one sub-step h; RK4's stage weights (1/6, 1/3, 1/3, 1/6) misplace at most
    1/3 of that impulse, b v0 h / 3, so |e_engine - e| <= b h / (3 m_eff) plus 0.5 % for the
    model's own deviation (above). Measured: e off by 0.2-1.4 %, at most 16 % of the bound."""
    dev = lossless
    v0, k = 0.05, 2000.0
    m_eff = tip_mass(
        dev, dev.inverse_kinematics(np.array([0.16, 0.0, -0.10])), np.array([0.0, 0.0, 1.0])
    )
    b = 2.0 * zeta * math.sqrt(k * m_eff)
    v_in, v_out, fr = engine_impact(dev, compliant(k=k, b=b), v0, nsub=2)
    assert v_in == pytest.approx(v0, rel=5e-3)  # free flight to the touch: J varies
    assert np.all(fr >= 0.0)
    e, _ = unilateral_restitution(zeta)
    bound = b * 5e-4 / (3.0 * m_eff) + 0.005 * e
    assert abs(v_out / v_in - e) <= bound


# ----------------------------------------------------------------------------- unilateral


def random_inside_states(dev, n, seed=SEED):
    """(surface, q, qd, tau) with the tip 0-3 mm inside a plane, sphere or wavy surface, random
    joint speeds (so delta' of either sign, up to ~1 m/s) and random torques."""
    rng = np.random.default_rng(seed)
    lo, hi = dev.joint_limits
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    out = []
    while len(out) < n:
        q = mid + 0.85 * half * rng.uniform(-1, 1, 3)
        if abs(np.linalg.det(dev.jacobian(q))) < 1e-4:
            continue
        x = dev.forward_kinematics(q)
        d = rng.uniform(0.0, 3e-3)
        n_hat = rng.normal(size=3)
        n_hat /= np.linalg.norm(n_hat)
        kind = len(out) % 3
        if kind == 0:
            surface = Plane(point=tuple(x + d * n_hat), normal=tuple(n_hat))
        elif kind == 1:
            R = rng.uniform(0.03, 0.1)
            surface = Sphere(center=tuple(x - (R - d) * n_hat), radius=R)
        else:
            A, lx = rng.uniform(0.002, 0.01), rng.uniform(0.03, 0.1)
            x0 = x[0] + rng.uniform(-0.05, 0.05)
            h = A * math.sin(2 * math.pi * (x[0] - x0) / lx)
            surface = Wavy(
                origin=(x0, 0.0, x[2] - h + d), amplitude=A, wavelength_x=lx, wavelength_y=0.0
            )
        qd = rng.uniform(-6, 6, 3)
        tau = rng.uniform(-0.3, 0.3, 3)
        out.append((surface, q, qd, tau))
    return out


def test_normal_force_is_never_negative_and_zero_force_means_free_motion(dev):
    """Inside the object with the stylus withdrawing faster than the material recovers
    (k delta + b delta' < 0) the object exerts nothing: f_n = 0 and qdd is the free
    dynamics. Otherwise f_n = k delta + b delta' > 0 along n. Never f_n < 0."""
    obj = compliant(k=2000.0, b=30.0)
    pulled = pushed = 0
    for surface, q, qd, tau in random_inside_states(dev, 90):
        x = dev.forward_kinematics(q)
        g = surface.gradient(x)
        n = g / np.linalg.norm(g)
        delta = -surface.phi(x) / np.linalg.norm(g)
        f_kv = obj.k * delta - obj.b * float(n @ dev.jacobian(q) @ qd)
        qdd, f_n, f_T, _, _ = kernel(dev, obj, surface, q, qd, tau)
        assert f_n >= 0.0 and f_T == 0.0
        if f_kv <= 0.0:
            assert f_n == 0.0
            np.testing.assert_allclose(
                qdd, dev.forward_dynamics(q, qd, tau), rtol=1e-12, atol=1e-12
            )
            pulled += 1
        else:
            assert f_n == pytest.approx(f_kv, rel=1e-12)
            F = tip_force(dev, q, qd, tau, qdd)
            np.testing.assert_allclose(F, f_kv * n, rtol=1e-8, atol=1e-9 * f_kv)
            pushed += 1
    assert pulled >= 15 and pushed >= 15


def test_no_force_outside_even_when_moving_in(dev):
    obj = compliant(k=2000.0, b=30.0)
    q, qd = impact_start(dev, 0.5, gap=1e-7)  # 0.1 um above, 0.5 m/s into the plane
    qdd, f_n, _, phi, phidot = kernel(dev, obj, PLANE, q, qd, np.zeros(3))
    assert phi > 0 and phidot < 0 and f_n == 0.0
    np.testing.assert_allclose(qdd, dev.forward_dynamics(q, qd, np.zeros(3)), rtol=1e-12)


# ----------------------------------------------------------------------------- roughness, texture


@pytest.mark.parametrize("mu", [0.1, 0.5])
def test_compliant_roughness_is_mu_f_n_against_sliding(dev, mu):
    """Sliding at 5 cm/s while 2 mm deep: the tip force is f_n n plus a tangential force of
    magnitude mu f_n (eq. 12-13) opposite to the sliding velocity, through J^T (eq. 13a)."""
    obj = compliant(k=1000.0, b=10.0, mu=mu, slip_velocity=1e-4)
    v = np.array([0.04, -0.03, 0.0])
    q = dev.inverse_kinematics(np.array([0.17, 0.01, -0.102]))
    qd = np.linalg.solve(dev.jacobian(q), v)
    tau = dev.gravity(q)
    qdd, f_n, f_T, _, _ = kernel(dev, obj, PLANE, q, qd, tau)
    assert f_n == pytest.approx(1000.0 * 0.002, rel=1e-9)
    assert f_T == pytest.approx(mu * f_n, rel=1e-5)
    F = tip_force(dev, q, qd, tau, qdd)
    assert F[2] == pytest.approx(f_n, rel=1e-9)
    F_t = F[:2]
    assert np.linalg.norm(F_t) == pytest.approx(f_T, rel=1e-9)
    assert F_t @ v[:2] / (np.linalg.norm(F_t) * np.linalg.norm(v)) == pytest.approx(-1.0)


def test_compliant_texture_adds_eq14_to_the_normal_force_only_in_contact(dev):
    amp, freq = 0.4, 25.0
    plain = compliant(k=2000.0, b=30.0)
    tex = compliant(k=2000.0, b=30.0, texture="time", texture_amp=amp, texture_freq=freq)
    rng = np.random.default_rng(SEED + 1)
    checked = 0
    for surface, q, qd, tau in random_inside_states(dev, 30, seed=SEED + 2):
        t = float(rng.uniform(0.0, 2.0))
        T = amp * (math.sin(2 * math.pi * freq * t) + 1)
        f0 = kernel(dev, plain, surface, q, qd, tau, t)[1]
        f1 = kernel(dev, tex, surface, q, qd, tau, t)[1]
        assert f1 - f0 == pytest.approx(T, abs=1e-12)  # clipped spring or not: + T inside
        checked += 1
    assert checked == 30
    q, qd = impact_start(dev, 0.1, gap=1e-4)  # outside: no texture
    assert kernel(dev, tex, PLANE, q, qd, np.zeros(3), 0.01)[1] == 0.0


# ----------------------------------------------------------------------------- reference


@pytest.mark.parametrize(
    "obj",
    [
        compliant(k=2000.0, b=30.0),
        compliant(k=300.0, b=0.0),
        compliant(k=5000.0, b=20.0, mu=0.3, texture="time", texture_amp=0.3, texture_freq=12.0),
        compliant(
            k=800.0,
            b=5.0,
            mu=0.6,
            slip_velocity=0.01,
            texture="spatial",
            texture_amp=0.5,
            texture_period=0.004,
            texture_direction=(0.3, 1.0, 0.2),
        ),
    ],
    ids=["kv", "spring-only", "rough-time-texture", "rough-spatial-texture"],
)
def test_reference_plant_compliant_branch_agrees_with_kernel(dev, obj):
    """The reference's numpy Kelvin-Voigt object (written from the model, matrix form) and the
    compiled kernel give the same accelerations, f_n and f_T at random inside states."""
    rng = np.random.default_rng(SEED + 3)
    for surface, q, qd, tau in random_inside_states(dev, 30, seed=SEED + 4):
        t = float(rng.uniform(0, 1))
        qdd_ref, fr_ref, ft_ref, _, _ = ReferencePlant(dev, surface, obj).rates(t, q, qd, tau)
        qdd, f_r, f_T, _, _ = kernel(dev, obj, surface, q, qd, tau, t)
        assert f_r == pytest.approx(fr_ref, rel=1e-9, abs=1e-12)
        assert f_T == pytest.approx(ft_ref, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(qdd, qdd_ref, rtol=1e-9, atol=1e-9 * np.abs(qdd_ref).max())


def compliant_press_config():
    """Start at rest on the deformable preset's plane, the controller asking 2 N at a fixed
    point: the stylus sinks to 2 N / k = 6.7 mm under the constrained law (phase b, then c)."""
    cfg = load_preset("deformable")
    tr = dataclasses.replace(
        cfg.trajectory,
        waypoints=[[0.0, 0.17, 0.01, -0.10, 2.0], [1.0, 0.17, 0.01, -0.10 - 2 / 300, 2.0]],
        start_in_contact=True,
    )
    return dataclasses.replace(cfg, trajectory=tr)


def test_engine_matches_stiff_reference_on_a_compliant_press():
    """0.1 s of a controlled press into the Kelvin-Voigt object (sinks 5.5 mm, phase b then
    c): the engine (RK4, 2 x 0.5 ms) and the Radau reference (numpy plant, rtol 1e-10) agree;
    measured tip 2.2e-10 m, f_r 9e-8 N."""
    cfg = compliant_press_config()
    run = simulate(cfg, duration=0.1)
    ref = simulate_reference(cfg, duration=0.1)
    assert not run.diverged and not ref.diverged
    assert -run["phi"][-1] > 5e-3  # it did sink
    assert set(run.phases[5:]) == {"c"}
    np.testing.assert_array_equal(run["phase"], ref["phase"])
    tip = np.column_stack([run["x"] - ref["x"], run["y"] - ref["y"], run["z"] - ref["z"]])
    assert np.max(np.linalg.norm(tip, axis=1)) <= 2e-9
    assert np.max(np.abs(run["f_r"] - ref["f_r"])) <= 1e-6


@pytest.mark.parametrize("zeta", [0.2, 0.6])
def test_reference_plant_locates_touch_and_release_and_rebounds_as_theory(zeta):
    """The reference's own event-located integration (touch at phi = 0, release where
    k delta + b delta' = 0, exit through phi = 0) of the impact, gravity and joint friction
    off: exit speed e v0 of the unilateral spring-damper within 1 % (measured 0.1 %)."""
    dev = Phantom(DeviceParams(B0=(0.0, 0.0, 0.0), g=1e-9))
    v0, k = 0.05, 2000.0
    q0, qd0 = impact_start(dev, v0)
    m_eff = tip_mass(
        dev, dev.inverse_kinematics(np.array([0.16, 0.0, -0.10])), np.array([0.0, 0.0, 1.0])
    )
    obj = compliant(k=k, b=2.0 * zeta * math.sqrt(k * m_eff))
    plant = ReferencePlant(dev, PLANE, obj)
    y, ok, _, _, switches = plant.integrate(
        np.zeros(3), 0.0, 0.06, np.concatenate([q0, qd0]), "Radau", 1e-10, 1e-12
    )
    assert ok and switches == 3  # in, released, out
    x = dev.forward_kinematics(y[:3])
    assert PLANE.phi(x) > 0
    v_out = (dev.jacobian(y[:3]) @ y[3:])[2]
    assert v_out / v0 == pytest.approx(unilateral_restitution(zeta)[0], rel=0.01)


# ----------------------------------------------------------------------------- bounds, steps


def worst_tip_mass(dev, samples=4000, seed=SEED):
    """(m_eff, q, n): the least apparent tip mass found by sampling the joint range."""
    rng = np.random.default_rng(seed)
    lo, hi = dev.joint_limits
    best = (math.inf, None, None)
    for _ in range(samples):
        q = lo + (hi - lo) * rng.uniform(0, 1, 3)
        J = dev.jacobian(q)
        if abs(np.linalg.det(J)) < 1e-4:
            continue
        w, V = np.linalg.eigh(J @ np.linalg.solve(dev.mass_matrix(q), J.T))
        if 1.0 / w[-1] < best[0]:
            best = (1.0 / w[-1], q, V[:, -1])
    return best


def test_stiffness_bound_is_stable_at_the_least_tip_mass_and_rk4_limit_is_real(dev):
    """Where the tip is lightest (m_eff ~ 0.024 kg, sampled), a press at the bounds k =
    COMPLIANT_K_MAX and b = COMPLIANT_B_MAX settles at f/k at the engine's step; and the bound
    has meaning: 1.3 x the RK4 limit sqrt(k/m_eff) h = 2.83 (undamped) does not."""
    m, q, n = worst_tip_mass(dev)
    assert M_EFF_MIN <= m < 0.03
    x = dev.forward_kinematics(q)
    plane = Plane(point=tuple(x), normal=tuple(n))
    for k, b in [(COMPLIANT_K_MAX, 0.0), (COMPLIANT_K_MAX, COMPLIANT_B_MAX)]:
        qe, _, _ = press_statically(dev, compliant(k=k, b=b), plane, x, 1.0, T=0.3)
        assert -plane.phi(dev.forward_kinematics(qe)) == pytest.approx(1.0 / k, rel=0.02)
    bad = compliant(k=1.0, b=0.0)
    bad.k = 1.3 * m * (2.83 / 5e-4) ** 2  # past the validation, on purpose
    qe, _, _ = press_statically(dev, bad, plane, x, 1.0, T=0.3, check=False)
    depth = -plane.phi(dev.forward_kinematics(qe)) if np.all(np.isfinite(qe)) else math.nan
    assert not depth == pytest.approx(1.0 / bad.k, rel=0.02)


@pytest.mark.parametrize("key, value", [("k", 1e6), ("k", 0.0), ("b", 200.0), ("b", 100.0)])
def test_unstable_compliant_parameters_are_rejected_naming_the_parameter(key, value):
    with pytest.raises(ValueError, match=rf"^{key} = {value!r} is not allowed.*compliant"):
        compliant(**{key: value})
    with pytest.raises(PresetError, match=rf"{key} = {value!r}"):
        load_preset("deformable", overrides=[f"object.{key}={value}"])


def test_constrained_model_keeps_its_own_range():
    assert ObjectParams(k=1e6, b=200.0).k == 1e6  # the compliant bound does not apply


def test_the_engine_sub_steps_the_stiffest_compliant_object_at_the_longest_control_period(dev):
    """No control period makes a compliant object the validation accepts unstable: the
    engine's period integrator adds the sub-steps the spring needs. Where the tip is lightest
    (m_eff ~ 0.024 kg), k = COMPLIANT_K_MAX pressed 1 N with 10 ms periods (sim.dt's largest)
    and one sub-step asked: with b = COMPLIANT_B_MAX it settles at f/k; undamped it swings
    between the surface and 2 f/k (the energy of a spring pressed from rest), never deeper.
    The same press with one RK4 step a period, the sub-steps left out, does not stay on the
    object (it is thrown off or goes NaN)."""
    m, q, n = worst_tip_mass(dev)
    x = dev.forward_kinematics(q)
    plane = Plane(point=tuple(x), normal=tuple(n))
    k, f = COMPLIANT_K_MAX, 1.0
    load_preset("deformable", overrides=[f"object.k={k}", "sim.dt=0.01"])  # accepted
    qe, _, _ = press_statically(
        dev, compliant(k=k, b=COMPLIANT_B_MAX), plane, x, f, T=0.5, dt=1e-2, nsub=1, engine=True
    )
    assert -plane.phi(dev.forward_kinematics(qe)) == pytest.approx(f / k, rel=0.01)
    _, _, deepest = press_statically(
        dev, compliant(k=k, b=0.0), plane, x, f, T=0.5, dt=1e-2, nsub=1, engine=True
    )
    assert f / k < deepest <= 2.0 * f / k * 1.02
    qe, _, deep = press_statically(
        dev, compliant(k=k, b=0.0), plane, x, f, T=0.5, dt=1e-2, nsub=1, check=False
    )
    held = np.all(np.isfinite(qe)) and abs(plane.phi(dev.forward_kinematics(qe))) <= 2 * f / k
    assert not (held and deep <= 2.0 * f / k * 1.02)  # thrown off, or NaN


def test_compliant_substeps_keep_the_contact_eigenvalue_within_one_step(dev):
    """The helper for the engine: sub-steps h = dt/n with max(sqrt(k/m), b/m) h <= 1, m a lower
    bound of the tip mass (1/trace(J M^-1 J^T) <= m_eff in every direction)."""
    q = dev.inverse_kinematics(np.array([0.16, 0.0, -0.10]))
    T = trig(*q)
    J = np.array(jacobian9(dev.dp, *q))
    m_low = tip_mass_bound(dev.dp, T, J)
    for n_hat in np.eye(3):
        assert m_low <= tip_mass(dev, q, n_hat)
    op = compliant(k=3e5, b=10.0).pack()
    n = compliant_substeps(op, m_low, 1e-3, 2)
    assert math.sqrt(3e5 / m_low) * 1e-3 / n <= 1.0 < math.sqrt(3e5 / m_low) * 1e-3 / (n - 1)
    assert compliant_substeps(compliant(k=300.0, b=80.0).pack(), m_low, 1e-3, 2) >= math.ceil(
        80.0 / m_low * 1e-3
    )
    assert compliant_substeps(compliant(k=300.0, b=1.0).pack(), m_low, 1e-3, 2) == 2
    assert compliant_substeps(ObjectParams(k=1e6).pack(), m_low, 1e-3, 2) == 2


# ----------------------------------------------------------------------------- the preset


def test_deformable_waypoints_are_at_the_depth_their_force_sinks():
    """Every row of the preset that asks a force f_d > 0 lies f_d / k below the surface (the
    old preset asked 4 mm that the stylus never reached)."""
    cfg = load_preset("deformable")
    surface = cfg.surface.build()
    k = cfg.object.k
    rows = np.asarray(cfg.trajectory.waypoints)
    pressing = rows[rows[:, 4] > 0]
    assert len(pressing) >= 3
    for t, x, y, z, f in pressing:
        assert -surface.phi(np.array([x, y, z])) == pytest.approx(f / k, abs=1e-6), t


@pytest.fixture(scope="module")
def deformable_run():
    return simulate(load_preset("deformable"))


def test_deformable_press_sinks_f_over_k_and_stays_in_phase_c(deformable_run):
    """The controller on the compliant object: while it slides pressing 3 -> 4 N (2.0-3.4 s)
    the mean depth is the mean f_r / k and f_d / k within 2 % (measured 0.3 %: the rest is
    b delta' / k while f_d ramps); from t0 + t_b on |e_f| < 0.01 N (measured 2.8 mN) and the
    tangential error < 0.01 mm; phase c never breaks from the touch to the unload, and the run
    ends in free motion."""
    run = deformable_run
    cfg = run.config
    assert not run.diverged
    t, depth, k = run.t, -run["phi"], cfg.object.k
    hold = (t >= 2.0) & (t < 3.4)
    assert np.mean(depth[hold]) == pytest.approx(np.mean(run["f_r"][hold]) / k, rel=0.02)
    assert np.mean(depth[hold]) == pytest.approx(np.mean(run["f_d"][hold]) / k, rel=0.02)
    t0 = float(t[np.argmax(run["f_r"] > 0)])
    tracking = (t >= t0 + cfg.tbg.t_b) & (run["f_d"] > 0.3)
    assert np.count_nonzero(tracking) >= 3000
    assert np.max(np.abs(run["e_f"][tracking])) <= 0.01
    assert np.max(np.hypot(run["e_x"], run["e_y"])[tracking]) <= 1e-5  # plane normal is z
    pressed = np.flatnonzero(run["f_r"] > 0.05)
    first, last = pressed[0], pressed[-1]
    assert set(run.phases[first : last + 1]) == {"c"}
    assert t[last] - t[first] >= 3.0
    assert run.phases[0] == "a" and run.phases[-1] == "a"
    assert "c" in run.summary()["phases"]
