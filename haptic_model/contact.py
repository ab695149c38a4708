"""The object and its contact force: the paper's constrained Lagrangian (eqs. 5-9), or a
compliant Kelvin-Voigt penalty object (docs/model.md §6); roughness and texture (eqs. 10-15).

``ObjectParams.model`` selects the contact model: ``"constrained"`` (the paper's, the default,
described first) or ``"compliant"`` (described at the end of this docstring).

The object is a mass-spring-damper along the surface normal (eq. 5); keeping the stylus on it
means the device obeys m phi'' + b phi' + k phi = 0 (eq. 6). Writing the contact term of eq. (1)
as J_phi^T lambda, f_r = N lambda, the multiplier that enforces eq. (6) given the applied torque
is eq. (9) (docs/model.md §5):

    lambda = [(-b phi' - k phi)/m - J_phi' qd - J_phi M^-1 (tau - h)] / (J_phi M^-1 J_phi^T)

with h = (B0 + C) qd + G and J_phi = grad(phi)^T J. The normaliser N is selectable:

* ``"newton"`` (default): N = |grad phi|, so J_phi^T / N f_r = J^T n f_r and f_r is the normal
  force at the stylus tip in newtons (the unit a user reads and the paper's f_d = 5 N means);
* ``"paper"``: N = ||J_phi J_phi^T|| as printed in eqs. (1), (9), (15).

The contact is unilateral: where the multiplier comes out negative the surface would have to
hold the stylus (adhesion), so the stylus leaves it instead (f_r = 0). It is active only within
the band phi <= epsilon (phase b/c of the switching algorithm).

Roughness (eqs. 10-13a): sliding friction f_T = mu W along -v_t (W = f_r the load, v_t the tip's
tangential velocity, its direction smoothed over ``slip_velocity``; mu = s / P_m of eq. 12 is
dimensionless), mapped to joints as tau_r = J^T f_T (eq. 13a). It is linear in f_r, so it is
solved together with the multiplier (the full eq. 15) rather than lagged.

Texture (eq. 14): tau_tex = Amp (sin(2 pi f t) + 1) as printed, in time, or a spatial texture
Amp (sin(2 pi s / period) + 1) with s the position along ``texture_direction`` (a texture is a
property of the surface: period in metres). It acts along the normal, into the object, like a
pressing torque: tau_tex = -J_phi^T / N * T, so in contact it shows one-for-one in f_r (eq. 15).

Compliant model (``model = "compliant"``, docs/model.md §6): the object is a Kelvin-Voigt
spring-damper that the stylus indents. With n = grad phi / |grad phi| at the tip,

    delta = -phi / |grad phi|            penetration [m] (> 0 inside)
    delta' = -n . xdot                   penetration rate [m/s]
    f_n = max(0, k delta + b delta') + T   while delta > 0, else 0
    tau_c = J^T (f_n n + f_T),  f_T = -mu f_n vt_hat   (roughness, eq. 13a, as above)

so a steady press f gives delta = f / k. For a signed-distance surface (plane, sphere, mesh:
|grad phi| = 1) delta is the depth and delta' its exact rate. For the wavy height field
(|grad phi| = sqrt(1 + h_x^2 + h_y^2) >= 1) -phi/|grad phi| is the first-order normal
distance to the surface (exact at phi = 0, error O(delta^2 curvature)); delta' is then the
normal approach speed -n . xdot rather than d(delta)/dt (they differ by phi d(1/|grad phi|)/dt,
zero at the surface), which keeps the damper strictly dissipative: its power is
-b (n . xdot)^2 <= 0. The contact is active while delta > 0 (phi < 0): the spring force starts
from zero at the surface, whereas an active band phi <= epsilon above it would let the damper
pull or push before the stylus touches. The controller's phases are unchanged (phase c is
phi < -epsilon), so a press of depth f/k >> epsilon stays in phase c for as long as it lasts.
The clip max(0, .) keeps the contact unilateral (no adhesion while the material recovers
slower than the stylus leaves). Texture T of eq. (14) (time or spatial, >= 0) is a force the
surface adds along n while touched, as a surface ripple of height T/k would; it shows
one-for-one in f_n, as in the constrained model. The object mass m plays no part (a penalty
object has no inertia of its own: the dynamics along n are the tip's, m_eff = 1 /
(n^T J M^-1 J^T n)). The kernel returns the constrained branch's tuple (qdd, f_r = f_n, f_T,
phi, phidot).

Stability: along n the tip is a mass-spring-damper m_eff delta'' + b delta' + k delta = -F
whose eigenvalues have |lambda| <= max(sqrt(k / m_eff), b / m_eff); RK4 with step h is stable
for |lambda| h <= 2.6 in every direction of the left half plane. The engine chooses its RK4
sub-steps for that itself, at any control period: :func:`compliant_substeps` gives the
sub-steps that keep |lambda| h <= 1 (stable with margin, and accurate) for the state's lower
bound of the tip mass, 1 / trace(J M^-1 J^T) (for the bounds below about 50 a period at the
longest one, sim.dt = 10 ms, under the engine's cap of 256). The bounds
COMPLIANT_K_MAX and COMPLIANT_B_MAX that ObjectParams enforces are the range of the model:
the spring and damper that RK4 at 0.5 ms resolves for the least tip mass of the PHANToM over
its joint range (M_EFF_MIN), about 5 sub-steps a 1 ms period at the bound. A stiffer object is
better described by the constrained model (it costs that model nothing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .checks import in_range, one_of, vec3
from .device import (
    coriolis_qd_t,
    gravity3_t,
    jacobian9_t,
    jdot_qdot_t,
    mass4_t,
    tip_velocity,
    trig,
)
from .jit import njit

TEXTURE_KINDS = {"none": 0, "time": 1, "spatial": 2}
NORMALISERS = {"newton": 0, "paper": 1}
MODELS = {"constrained": 0, "compliant": 1}

# Layout of the packed object vector ``op``.
OP_M, OP_B, OP_K, OP_MU, OP_VSLIP = 0, 1, 2, 3, 4
OP_TEX, OP_TAMP, OP_TFREQ, OP_TPER = 5, 6, 7, 8
OP_TDIR = 9  # 9, 10, 11
OP_NORM, OP_EPS = 12, 13
OP_MODEL = 14
OP_SIZE = 15

# Bounds of the compliant model (see the module docstring, "Stability").
M_EFF_MIN = 0.02  # least tip mass 1 / lambda_max(J M^-1 J^T) over the joint range [kg]
# (0.0238 kg for the default PHANToM 1.0A, sampled over its joint limits; rounded down)
H_DEFAULT = 5e-4  # the RK4 step the bounds are set for [s]
RK4_MARGIN = 2.0  # |lambda| h allowed at the bounds (RK4 is stable to 2.6 in every direction)
COMPLIANT_K_MAX = M_EFF_MIN * (RK4_MARGIN / H_DEFAULT) ** 2  # 3.2e5 N/m
COMPLIANT_B_MAX = M_EFF_MIN * RK4_MARGIN / H_DEFAULT  # 80 N s/m


@dataclass
class ObjectParams:
    """The object explored: its contact model, normal dynamics (eq. 5), roughness and texture.

    Attributes:
        model: "constrained" (the paper's constrained Lagrangian, eqs. 5-9) or "compliant"
            (a Kelvin-Voigt penalty object: steady penetration f/k, docs/model.md §6).
        m: object mass [kg] (> 0); used by the constrained model only.
        b: object damping [N s/m] (>= 0; compliant: at most COMPLIANT_B_MAX = 80).
        k: object stiffness [N/m] (>= 0; compliant: > 0 and at most COMPLIANT_K_MAX = 3.2e5).
        mu: friction coefficient s/P_m of eq. (12) [-], 0 = frictionless (shape only).
        slip_velocity: speed below which friction direction is smoothed [m/s] (> 0).
        texture: "none", "time" (eq. 14 as printed) or "spatial" (period in metres).
        texture_amp: Amp of eq. (14): half the peak texture force [N] (>= 0).
        texture_freq: f of eq. (14) [Hz] (time texture).
        texture_period: spatial period along ``texture_direction`` [m] (spatial texture).
        texture_direction: direction along which the spatial texture varies [-].
        normaliser: "newton" (f_r in N at the tip) or "paper" (||J_phi J_phi^T|| as printed).
        epsilon: contact band of the switching algorithm [m] (phase b is |phi| <= epsilon).
    """

    model: str = "constrained"
    m: float = 0.1
    b: float = 30.0
    k: float = 2000.0
    mu: float = 0.0
    slip_velocity: float = 5e-3
    texture: str = "none"
    texture_amp: float = 0.0
    texture_freq: float = 10.0
    texture_period: float = 0.01
    texture_direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    normaliser: str = "newton"
    epsilon: float = 1e-6

    def __post_init__(self) -> None:
        in_range("m", self.m, 0.0, 1e3, lo_open=True, unit="kg")
        in_range("b", self.b, 0.0, 1e6, unit="N s/m")
        in_range("k", self.k, 0.0, 1e8, unit="N/m")
        in_range("mu", self.mu, 0.0, 2.0)
        in_range("slip_velocity", self.slip_velocity, 0.0, 1.0, lo_open=True, unit="m/s")
        in_range("texture_amp", self.texture_amp, 0.0, 20.0, unit="N")
        in_range("texture_freq", self.texture_freq, 0.0, 500.0, unit="Hz")
        in_range("texture_period", self.texture_period, 0.0, 1.0, lo_open=True, unit="m")
        in_range("epsilon", self.epsilon, 0.0, 1e-2, unit="m")
        one_of("texture", self.texture, TEXTURE_KINDS)
        one_of("normaliser", self.normaliser, NORMALISERS)
        one_of("model", self.model, MODELS)
        if self.model == "compliant":
            why = (
                f"(model = 'compliant': the range of the Kelvin-Voigt object, sqrt(k/m_eff) h "
                f"and b h / m_eff at most {RK4_MARGIN:g} for h = {H_DEFAULT * 1e3:g} ms and the "
                f"least tip mass m_eff = {M_EFF_MIN} kg; a stiffer object: model = 'constrained')"
            )
            in_range("k", self.k, 0.0, COMPLIANT_K_MAX, lo_open=True, unit=f"N/m {why}")
            in_range("b", self.b, 0.0, COMPLIANT_B_MAX, unit=f"N s/m {why}")
        d = np.asarray(self.texture_direction, float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise ValueError(
                f"texture_direction = {self.texture_direction!r} is not allowed: "
                "it must be 3 finite numbers, not all zero"
            )
        self.texture_direction = vec3(d / np.linalg.norm(d))

    def pack(self) -> np.ndarray:
        op = np.zeros(OP_SIZE)
        op[OP_M], op[OP_B], op[OP_K] = self.m, self.b, self.k
        op[OP_MU], op[OP_VSLIP] = self.mu, self.slip_velocity
        op[OP_TEX] = TEXTURE_KINDS[self.texture]
        op[OP_TAMP], op[OP_TFREQ], op[OP_TPER] = (
            self.texture_amp,
            self.texture_freq,
            self.texture_period,
        )
        op[OP_TDIR : OP_TDIR + 3] = self.texture_direction
        op[OP_NORM] = NORMALISERS[self.normaliser]
        op[OP_EPS] = self.epsilon
        op[OP_MODEL] = MODELS[self.model]
        return op


@njit(from_python=True)
def texture_value(op, t, x, y, z):
    """Texture force T of eq. (14) [N]: Amp (sin(2 pi f t) + 1), or its spatial version."""
    kind = op[OP_TEX]
    if kind == 1.0:
        return op[OP_TAMP] * (math.sin(2.0 * math.pi * op[OP_TFREQ] * t) + 1.0)
    if kind == 2.0:
        s = op[OP_TDIR] * x + op[OP_TDIR + 1] * y + op[OP_TDIR + 2] * z
        return op[OP_TAMP] * (math.sin(2.0 * math.pi * s / op[OP_TPER]) + 1.0)
    return 0.0


@njit
def normaliser(op, gnorm, jp1, jp2, jp3):
    """N of J_phi^T / N: |grad phi| ("newton") or ||J_phi J_phi^T|| ("paper")."""
    if op[OP_NORM] == 1.0:
        return jp1 * jp1 + jp2 * jp2 + jp3 * jp3
    return gnorm


@njit
def constrained_dynamics(dp, op, t, q1, q2, q3, w1, w2, w3, t1, t2, t3, x, y, z, surf):
    """Joint accelerations of the DAE (1)-(2) with the full constrained Lagrangian (eq. 15).

    ``t1..t3`` is every applied joint torque except contact (control, friction, stops);
    ``x, y, z`` the tip position and ``surf`` the 10-tuple of ``surface_eval`` there. Returns
    (qdd1, qdd2, qdd3, f_r, f_T, phi, phidot) with f_r = 0 when the contact is not active.
    """
    return constrained_dynamics_t(
        dp, op, t, trig(q1, q2, q3), w1, w2, w3, t1, t2, t3, x, y, z, surf
    )


@njit
def constrained_dynamics_t(dp, op, t, T, w1, w2, w3, t1, t2, t3, x, y, z, surf):
    """:func:`constrained_dynamics` with the joint angles given as ``trig(q)``.

    With ``model = "compliant"`` the contact is the Kelvin-Voigt object of
    :func:`compliant_force` instead of the multiplier of eq. (15) (same returned tuple).
    The work is split in two: :func:`contact_terms` (everything that does not depend on the
    torque) and :func:`rates_with` (the torque's part), so that a state is solved once for
    several torques.
    """
    return rates_with(contact_terms(dp, op, t, T, w1, w2, w3, x, y, z, surf), t1, t2, t3)


@njit
def inverse_mass(m11, m22, m23, m33):
    """M(q)^-1 for the block structure of M (joint 1 decoupled, a 2x2 block for joints 2-3):
    ((M^-1)11, (M^-1)22, (M^-1)23, (M^-1)33)."""
    det = m22 * m33 - m23 * m23
    return 1.0 / m11, m33 / det, -m23 / det, m22 / det


@njit
def mi_apply(mi, v1, v2, v3):
    """M^-1 v with M^-1 from :func:`inverse_mass`."""
    return mi[0] * v1, mi[1] * v2 + mi[2] * v3, mi[2] * v2 + mi[3] * v3


# what contact_terms says of the contact: none possible, the multiplier of eq. (15), or the
# Kelvin-Voigt force of docs/model.md section 6 (which does not depend on the torque)
CT_FREE, CT_MULTIPLIER, CT_FORCE = 0.0, 1.0, 2.0


@njit
def contact_terms(dp, op, t, T, w1, w2, w3, x, y, z, surf):
    """The part of eqs. (1), (15) at one state (q, qd) that does not depend on the torque.

    ``T`` is trig(q), ``x, y, z`` the tip and ``surf`` the 10-tuple of ``surface_eval``
    there. Returns (M^-1, h1..3, kind, phi, phidot, J_phi 1..3, T/N, u1..3, d, rhs, N, s_T,
    v1..3) with h = C qd + G (eq. 1; B0 qd and the stops are passive torques the caller adds
    to tau) and, for the multiplier (kind CT_MULTIPLIER, eq. 15 with W^T = J_phi^T - mu N J^T
    vt_hat): T/N the texture over the normaliser (eq. 14), u = M^-1 W^T, d = J_phi M^-1 W^T
    (bounded below against jamming), rhs = -(b phidot + k phi) / m - J_phi' qd (eq. 6) and
    s_T = mu |vt_hat| (f_T = s_T f_r, eq. 13); for the Kelvin-Voigt force (kind CT_FORCE)
    u = M^-1 J^T F, N = f_n and s_T = |f_T|. v is the tip velocity J qd.
    """
    J = jacobian9_t(dp, T)
    vx, vy, vz = tip_velocity(J, w1, w2, w3)
    m11, m22, m23, m33 = mass4_t(dp, T)
    mi = inverse_mass(m11, m22, m23, m33)
    c1, c2, c3 = coriolis_qd_t(dp, T, w1, w2, w3)
    _, g2, g3 = gravity3_t(dp, T)
    h1, h2, h3 = c1, c2 + g2, c3 + g3
    phi = surf[0]
    gx, gy, gz = surf[1], surf[2], surf[3]
    phid = gx * vx + gy * vy + gz * vz
    if op[OP_MODEL] == 1.0:  # the compliant (Kelvin-Voigt) object instead of eq. (15)
        Fx, Fy, Fz, f_n, f_T = compliant_force(op, t, x, y, z, vx, vy, vz, surf)
        if f_n == 0.0:
            return (mi, h1, h2, h3, CT_FREE, phi, phid, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                    1.0, 0.0, 1.0, 0.0, vx, vy, vz)  # fmt: skip
        u1, u2, u3 = mi_apply(  # M^-1 J^T F
            mi,
            J[0] * Fx + J[3] * Fy + J[6] * Fz,
            J[1] * Fx + J[4] * Fy + J[7] * Fz,
            J[2] * Fx + J[5] * Fy + J[8] * Fz,
        )
        return (mi, h1, h2, h3, CT_FORCE, phi, phid, 0.0, 0.0, 0.0, 0.0, u1, u2, u3,
                1.0, 0.0, f_n, f_T, vx, vy, vz)  # fmt: skip
    if phi > op[OP_EPS]:
        return (mi, h1, h2, h3, CT_FREE, phi, phid, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                1.0, 0.0, 1.0, 0.0, vx, vy, vz)  # fmt: skip
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    # J_phi = grad(phi)^T J  (1 x 3)
    jp1 = gx * J[0] + gy * J[3] + gz * J[6]
    jp2 = gx * J[1] + gy * J[4] + gz * J[7]
    jp3 = gx * J[2] + gy * J[5] + gz * J[8]
    N = normaliser(op, gn, jp1, jp2, jp3)
    # J_phi' qd = xd^T H xd + grad(phi) . (J' qd)
    ax, ay, az = jdot_qdot_t(dp, T, w1, w2, w3)
    jpdqd = (
        surf[4] * vx * vx
        + surf[7] * vy * vy
        + surf[9] * vz * vz
        + 2.0 * (surf[5] * vx * vy + surf[6] * vx * vz + surf[8] * vy * vz)
        + gx * ax
        + gy * ay
        + gz * az
    )
    # texture (eq. 14) as a pressing torque -J_phi^T / N * T, only while in contact
    tex_n = texture_value(op, t, x, y, z) / N
    # roughness (eq. 13, 13a): f_T = -mu f_r vt_hat, vt_hat the smoothed sliding direction
    mu = op[OP_MU]
    if mu != 0.0:
        nx, ny, nz = gx / gn, gy / gn, gz / gn
        vn = vx * nx + vy * ny + vz * nz
        tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz
        vs = op[OP_VSLIP]
        inv = 1.0 / math.sqrt(tx * tx + ty * ty + tz * tz + vs * vs)
        tx, ty, tz = tx * inv, ty * inv, tz * inv
        # contact generalised force W^T lambda, W^T = J_phi^T - mu N J^T vt_hat
        k1 = mu * N * (J[0] * tx + J[3] * ty + J[6] * tz)
        k2 = mu * N * (J[1] * tx + J[4] * ty + J[7] * tz)
        k3 = mu * N * (J[2] * tx + J[5] * ty + J[8] * tz)
        s_T = mu * math.sqrt(tx * tx + ty * ty + tz * tz)
    else:
        k1, k2, k3, s_T = 0.0, 0.0, 0.0, 0.0
    u1, u2, u3 = mi_apply(mi, jp1 - k1, jp2 - k2, jp3 - k3)
    dW = jp1 * u1 + jp2 * u2 + jp3 * u3
    if mu != 0.0:  # without friction W = J_phi and dW is J_phi M^-1 J_phi^T > 0
        d0m = mi_apply(mi, jp1, jp2, jp3)
        d0 = jp1 * d0m[0] + jp2 * d0m[1] + jp3 * d0m[2]
        if dW < 0.2 * d0:  # friction so large the contact would jam (Painleve): bound it
            dW = 0.2 * d0
    rhs = -(op[OP_B] * phid + op[OP_K] * phi) / op[OP_M] - jpdqd
    return (mi, h1, h2, h3, CT_MULTIPLIER, phi, phid, jp1, jp2, jp3, tex_n, u1, u2, u3,
            dW, rhs, N, s_T, vx, vy, vz)  # fmt: skip


@njit
def rates_with(ct, t1, t2, t3):
    """Joint accelerations and contact force of eqs. (1), (15) for the torque t1..t3 (every
    applied torque except contact) at a state whose :func:`contact_terms` are ``ct``:
    (qdd1..3, f_r, f_T, phi, phidot), f_r = 0 when the contact is not active (lambda <= 0:
    the unilateral cut)."""
    mi = ct[0]
    r1, r2, r3 = t1 - ct[1], t2 - ct[2], t3 - ct[3]
    a1, a2, a3 = mi_apply(mi, r1, r2, r3)
    kind, phi, phid = ct[4], ct[5], ct[6]
    if kind == CT_FREE:
        return a1, a2, a3, 0.0, 0.0, phi, phid
    u1, u2, u3 = ct[11], ct[12], ct[13]
    if kind == CT_FORCE:
        return a1 + u1, a2 + u2, a3 + u3, ct[16], ct[17], phi, phid
    jp1, jp2, jp3, tex_n = ct[7], ct[8], ct[9], ct[10]
    b1, b2, b3 = mi_apply(mi, r1 - jp1 * tex_n, r2 - jp2 * tex_n, r3 - jp3 * tex_n)
    lam = (ct[15] - (jp1 * b1 + jp2 * b2 + jp3 * b3)) / ct[14]
    if lam <= 0.0:  # unilateral: the stylus leaves the surface
        return a1, a2, a3, 0.0, 0.0, phi, phid
    f_r = ct[16] * lam
    return b1 + u1 * lam, b2 + u2 * lam, b3 + u3 * lam, f_r, ct[17] * f_r, phi, phid


@njit
def compliant_force(op, t, x, y, z, vx, vy, vz, surf):
    """Kelvin-Voigt contact force at the tip (docs/model.md §6; roughness eq. 13, texture 14).

    delta = -phi/|grad phi|, delta' = -n . xdot, f_n = max(0, k delta + b delta') + T while
    delta > 0; f_T = -mu f_n vt_hat with vt_hat the smoothed sliding direction (as eq. 13 in
    the constrained model). Returns (Fx, Fy, Fz, f_n, |f_T|): the Cartesian force the object
    applies to the tip, f_n >= 0 and the friction magnitude. The object mass m is not used.
    """
    phi = surf[0]
    if phi >= 0.0:  # delta <= 0: not touching
        return 0.0, 0.0, 0.0, 0.0, 0.0
    gx, gy, gz = surf[1], surf[2], surf[3]
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    nx, ny, nz = gx / gn, gy / gn, gz / gn
    vn = vx * nx + vy * ny + vz * nz
    delta = -phi / gn
    f_n = op[OP_K] * delta - op[OP_B] * vn  # k delta + b delta', delta' = -n . xdot
    if f_n < 0.0:  # unilateral: the material does not pull the stylus back
        f_n = 0.0
    f_n += texture_value(op, t, x, y, z)
    if f_n == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    # roughness (eq. 13): f_T = -mu f_n vt_hat, vt_hat = v_t / sqrt(|v_t|^2 + v_slip^2)
    tx, ty, tz = vx - vn * nx, vy - vn * ny, vz - vn * nz
    vs = op[OP_VSLIP]
    inv = 1.0 / math.sqrt(tx * tx + ty * ty + tz * tz + vs * vs)
    tx, ty, tz = tx * inv, ty * inv, tz * inv
    ft = op[OP_MU] * f_n
    return (
        f_n * nx - ft * tx,
        f_n * ny - ft * ty,
        f_n * nz - ft * tz,
        f_n,
        ft * math.sqrt(tx * tx + ty * ty + tz * tz),
    )


@njit
def inverse_tip_inertia_trace(J, mi):
    """trace(J M^-1 J^T) [1/kg]: a bound of the tip's inverse inertia in every direction
    (``mi`` is M^-1 from :func:`inverse_mass`)."""
    tr = 0.0
    for i in range(3):  # row i of J through M^-1
        a1, a2, a3 = mi_apply(mi, J[3 * i], J[3 * i + 1], J[3 * i + 2])
        tr += J[3 * i] * a1 + J[3 * i + 1] * a2 + J[3 * i + 2] * a3
    return tr


@njit
def tip_mass_bound(dp, T, J):
    """A lower bound of the tip's apparent mass m_eff = 1 / (n^T J M^-1 J^T n) in every
    direction n: 1 / trace(J M^-1 J^T) [kg] (the trace bounds the largest eigenvalue)."""
    m11, m22, m23, m33 = mass4_t(dp, T)
    return 1.0 / inverse_tip_inertia_trace(J, inverse_mass(m11, m22, m23, m33))


@njit
def compliant_substeps(op, m_eff, dt, nsub):
    """RK4 sub-steps per control period dt that resolve the Kelvin-Voigt contact.

    Along n the tip is m_eff delta'' + b delta' + k delta = 0, eigenvalues |lambda| <=
    max(sqrt(k / m_eff), b / m_eff); sub-steps h = dt / n with |lambda| h <= 1 (RK4 is stable
    to 2.6 in every direction; at 1 the amplitude error is < 0.7 % a step). Returns
    max(nsub, that count), at most 256; nsub for the constrained model.
    """
    if op[OP_MODEL] != 1.0:
        return nsub
    rate = max(math.sqrt(op[OP_K] / m_eff), op[OP_B] / m_eff)
    need = int(math.ceil(dt * rate))
    return min(max(nsub, need), 256)


def contact_force_eq9(device, surface, obj: ObjectParams, q, qd, tau) -> float:
    """f_r of eq. (9) computed literally with numpy (no roughness, no texture).

    An independent, readable transcription used to check the compiled solver: returns the
    multiplier's f_r, negative values included (the unilateral cut is not applied here).
    """
    q, qd, tau = (np.asarray(v, float) for v in (q, qd, tau))
    x = device.forward_kinematics(q)
    J = device.jacobian(q)
    grad = surface.gradient(x)
    H = surface.hessian(x)
    J_phi = grad @ J
    xdot = J @ qd
    phi = surface.phi(x)
    phidot = grad @ xdot
    J_phi_dot_qd = xdot @ H @ xdot + grad @ device.jacobian_dot_qdot(q, qd)
    M = device.mass_matrix(q)
    Minv = np.linalg.inv(M)
    B0 = np.diag(device.params.B0)
    h = (B0 + device.coriolis(q, qd)) @ qd + device.gravity(q)
    norm = float(np.linalg.norm(grad)) if obj.normaliser == "newton" else float(J_phi @ J_phi)
    m, b, k = obj.m, obj.b, obj.k
    return float(
        norm
        / (m * J_phi @ Minv @ J_phi)
        * (-b * phidot - k * phi - m * J_phi_dot_qd + m * J_phi @ Minv @ (h - tau))
    )
