"""The remote station's controllers: the free-motion Cartesian sliding PID (eqs. 16-18), the
constrained force-position controller (eqs. 19-27) and the stable switching between them
(phases a/b/c).

Neither law uses the device model or inverse kinematics: they read q, qd (joint sensors),
x(q), xdot (forward kinematics, "GHOST"), f_r (force sensor), phi and grad phi at x (the user's
surface) and an ESTIMATE J_hat of the Jacobian (link lengths off by ``jacobian_error``).

Free motion (docs/model.md §4), with alpha = alpha(t) of the TBG (eqs. 28-31):

    dX = X - X_d,  S = dXdot + alpha dX,  S_d = S(t0) exp(-kappa (t - t0)),  S_q = S - S_d
    Xdot_r = Xdot_d - alpha dX + S_d - gamma_p int sgn(S_q)                (17, 18)
    tau = -K_d (qd - J_hat^-1 Xdot_r)                                       (16)

Constrained motion, J_phi = grad(phi)^T J_hat, N the contact normaliser (see contact.py):

    Q = I - J_phi^T (J_phi J_phi^T)^-1 J_phi
    dF = int (f_r - f_d),  S_qF = dF - dF(t0) exp(-kappa (t - t0)),
    S_vf = S_qF + gamma_f int sgn(S_qF)
    qd_r = Q J_hat^-1 Xdot_r + beta J_phi^T / N S_vf                         (20-23)
    S_r = qd - qd_r                                                         (24-27)
    tau = -K_d S_r + J_phi^T / N (-f_d + eta dF)
          + gamma_2 J_phi^T / N (sgn(mu S_qF) + eta int sgn(S_qF))          (19)

``sign = "tanh"`` replaces every sgn(s) by tanh(mu s) (the smooth input the paper claims);
``sign = "sgn"`` keeps the discontinuous signum. Every int sgn(.) is a controller state.

In contact the position integral int sgn(S_q) is kept on the tangent plane (its normal part is
dropped), since along the normal the force channel rules.

Switching: phase a (phi > epsilon) free law; phase b (|phi| <= epsilon, collision) and phase c
(phi < -epsilon, deformation) the constrained law, as long as the reference itself lies on or
inside the object (phi(X_d) <= ``lift_band``; otherwise the free law lifts the stylus off).
In phase a with such a reference and f_d > 0 the free law aims ``lift_band`` into the object,
so the stylus makes contact instead of hovering above it.
Entering contact re-arms the TBG (unless it was armed less than t_b ago: a bounce is not a
new touch) and restarts the force integrals, so force and position converge within t_b of the
first touch. Torques saturate at the device's tau_max.

``law`` selects the remote station's controller (dispatched by :mod:`haptic_model.laws`):
"tbg" (the paper's, this module), "constant_alpha" (this module's law with alpha = alpha_const
for all t instead of the TBG's alpha(t); at its start S_d(t0) = S(t0) = dXdot + alpha dX, so
S_q(t0) = 0 as with the TBG), "hybrid" (:mod:`haptic_model.hybrid`) and "impedance"
(:mod:`haptic_model.impedance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .checks import in_range, one_of, vec3
from .contact import OP_EPS, normaliser
from .device import DP_TAUMAX, jacobian9_t
from .hybrid import HY_SIZE, HybridParams
from .impedance import IM_SIZE, ImpedanceParams
from .jit import njit
from .tbg import alpha_tbg

SIGNS = {"sgn": 0, "tanh": 1}
LAWS = {"tbg": 0, "constant_alpha": 1, "hybrid": 2, "impedance": 3}
LAW_TBG, LAW_CONSTANT, LAW_HYBRID, LAW_IMPEDANCE = 0, 1, 2, 3

CP_KD = 0  # 0, 1, 2
CP_KAPPA, CP_GP, CP_GF, CP_BETA, CP_ETA, CP_G2, CP_MU, CP_SIGN = 3, 4, 5, 6, 7, 8, 9, 10
CP_TB, CP_A0, CP_DELTA, CP_AAFTER, CP_LIFT, CP_REARM_CONTACT = 11, 12, 13, 14, 15, 16
CP_LAW, CP_ACONST = 17, 18
CP_HY = 19  # HY_SIZE gains of the hybrid law (haptic_model.hybrid)
CP_IM = CP_HY + HY_SIZE  # IM_SIZE gains of the impedance law (haptic_model.impedance)
CP_SIZE = CP_IM + IM_SIZE

# controller state
CS_T0 = 0
CS_S0 = 1  # 1, 2, 3
CS_SIGP = 4  # 4, 5, 6
CS_DF, CS_DF0, CS_SIGF, CS_MODE, CS_REARM, CS_PHASE = 7, 8, 9, 10, 11, 12
CS_SIZE = 13

PHASE_A, PHASE_B, PHASE_C = 0, 1, 2
PHASE_NAMES = ("a", "b", "c")


@dataclass
class ControllerParams:
    """Gains of eqs. (16)-(27) and the switching options.

    Attributes:
        K_d: diagonal of K_d, one a joint [N m s/rad] (> 0).
        kappa: decay rate of S_d and S_dF [1/s] (> 0).
        gamma_p: position integral gain gamma_p of eq. (17) and (22) [m/s].
        gamma_f: force integral gain gamma_f of eq. (23) [N s / s].
        beta: force-manifold gain beta of eq. (20) [rad/(N s^2)]-like, >= 0.
        eta: force-integral gain eta of eq. (19) [1/s].
        gamma_2: gain of the force sliding term of eq. (19) [N].
        mu: slope of tanh(mu s) when sign = "tanh" [-] (> 0).
        sign: "tanh" (smooth) or "sgn" (signum) for every sgn(.) of eqs. (17)-(27).
        lift_band: the constrained law is used only while phi(X_d) <= lift_band [m].
        rearm_on_contact: re-arm the TBG (t0 = now) when contact starts.
        jacobian_error: relative error of the link lengths in J_hat [-] (0 = exact).
        law: the controller: "tbg" (the paper's), "constant_alpha", "hybrid" or "impedance".
        alpha_const: the constant gain of law "constant_alpha" [1/s]; 0 = the TBG's average
            gain over [t0, t0 + t_b], ln((1 + delta)/delta) alpha0 / t_b.
        hybrid: gains of law "hybrid" (Raibert-Craig).
        impedance: target impedance of law "impedance" (Hogan).
    """

    K_d: tuple[float, float, float] = (0.3, 0.3, 0.3)
    kappa: float = 30.0
    gamma_p: float = 0.3
    gamma_f: float = 0.5
    beta: float = 0.0
    eta: float = 20.0
    gamma_2: float = 0.02
    mu: float = 2000.0
    sign: str = "tanh"
    lift_band: float = 1e-3
    rearm_on_contact: bool = True
    jacobian_error: float = 0.0
    law: str = "tbg"
    alpha_const: float = 0.0
    hybrid: HybridParams = field(default_factory=HybridParams)
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)

    def __post_init__(self) -> None:
        self.K_d = vec3(np.broadcast_to(np.asarray(self.K_d, float), (3,)))
        for i, v in enumerate(self.K_d):
            in_range(f"K_d[{i}]", v, 0.0, 50.0, lo_open=True, unit="N m s/rad")
        in_range("kappa", self.kappa, 0.0, 1e4, lo_open=True, unit="1/s")
        in_range("gamma_p", self.gamma_p, 0.0, 100.0)
        in_range("gamma_f", self.gamma_f, 0.0, 1e3)
        in_range("beta", self.beta, 0.0, 1e3)
        in_range("eta", self.eta, 0.0, 1e4)
        in_range("gamma_2", self.gamma_2, 0.0, 100.0)
        in_range("mu", self.mu, 0.0, 1e6, lo_open=True)
        in_range("lift_band", self.lift_band, 0.0, 1.0, unit="m")
        in_range("jacobian_error", self.jacobian_error, -0.5, 0.5)
        one_of("sign", self.sign, SIGNS)
        one_of("law", self.law, LAWS)
        in_range("alpha_const", self.alpha_const, 0.0, 1e4, unit="1/s")

    def alpha_constant(self, tbg) -> float:
        """alpha of law "constant_alpha": alpha_const, or the TBG's average gain when 0."""
        if self.alpha_const > 0.0:
            return self.alpha_const
        return math.log((1.0 + tbg.delta) / tbg.delta) * tbg.alpha0 / tbg.t_b

    def pack(self, tbg) -> np.ndarray:
        cp = np.zeros(CP_SIZE)
        cp[CP_KD : CP_KD + 3] = self.K_d
        cp[CP_KAPPA], cp[CP_GP], cp[CP_GF] = self.kappa, self.gamma_p, self.gamma_f
        cp[CP_BETA], cp[CP_ETA], cp[CP_G2] = self.beta, self.eta, self.gamma_2
        cp[CP_MU], cp[CP_SIGN] = self.mu, SIGNS[self.sign]
        cp[CP_TB], cp[CP_A0], cp[CP_DELTA], cp[CP_AAFTER] = (
            tbg.t_b,
            tbg.alpha0,
            tbg.delta,
            tbg.alpha_after,
        )
        cp[CP_LIFT], cp[CP_REARM_CONTACT] = self.lift_band, float(self.rearm_on_contact)
        cp[CP_LAW], cp[CP_ACONST] = LAWS[self.law], self.alpha_constant(tbg)
        cp[CP_HY : CP_HY + HY_SIZE] = self.hybrid.pack()
        cp[CP_IM : CP_IM + IM_SIZE] = self.impedance.pack()
        return cp


@njit
def sgn(cp, s):
    """sgn(s) of eqs. (17)-(27): the signum, or tanh(mu s) when the smooth option is chosen."""
    if cp[CP_SIGN] == 1.0:
        return math.tanh(cp[CP_MU] * s)
    if s > 0.0:
        return 1.0
    if s < 0.0:
        return -1.0
    return 0.0


@njit
def inv3_apply(J, v1, v2, v3):
    """J^-1 v for a row-major 3x3 J (Cramer's rule; J_hat is full rank off singularities)."""
    a, b, c, d, e, f, g, h, i = J
    A, B, C = e * i - f * h, -(d * i - f * g), d * h - e * g
    det = a * A + b * B + c * C
    D, E, F = -(b * i - c * h), a * i - c * g, -(a * h - b * g)
    G, H, I = b * f - c * e, -(a * f - c * d), a * e - b * d
    return (
        (A * v1 + D * v2 + G * v3) / det,
        (B * v1 + E * v2 + H * v3) / det,
        (C * v1 + F * v2 + I * v3) / det,
    )


@njit
def phase_of(op, phi):
    """Phase of the switching algorithm: a (phi > eps), b (|phi| <= eps), c (phi < -eps)."""
    eps = op[OP_EPS]
    if phi > eps:
        return PHASE_A
    if phi >= -eps:
        return PHASE_B
    return PHASE_C


@njit
def rearm(cs, t, evx, evy, evz):
    """Restart the TBG at t0 = t (alpha(t0) = 0, so S(t0) = dXdot(t0))."""
    cs[CS_T0] = t
    cs[CS_S0], cs[CS_S0 + 1], cs[CS_S0 + 2] = evx, evy, evz
    cs[CS_DF0] = cs[CS_DF]
    cs[CS_REARM] = 0.0


@njit
def control_step(cp, op, dph, cs, t, dt, meas, T, ref, f_s, surf, surf_d):
    """One 1 kHz step of the switched controller; updates ``cs``, returns (tau1..3, alpha, phase).

    ``meas`` is what the controller measures, (q1..3, qd1..3, x, y, z, xdot1..3) (joint
    sensors and forward kinematics), ``T`` = trig(q) of those joint angles, ``ref`` the
    reference (X_d, Xdot_d, f_d) as :func:`~haptic_model.trajectories.desired` returns it,
    ``f_s`` the force sensor reading; ``dph`` is the packed device of the ESTIMATED Jacobian,
    ``surf`` the surface at x and ``surf_d`` at X_d.
    """
    _, _, _, w1, w2, w3, x, y, z, vx, vy, vz = meas
    xd, yd, zd, vxd, vyd, vzd, fd = ref
    # switching algorithm, phases a/b/c: free law (16)-(18) in a, constrained (19)-(27) in b, c
    phase = phase_of(op, surf[0])
    on_object = surf_d[0] <= cp[CP_LIFT]
    mode = 1.0 if (phase != PHASE_A and on_object) else 0.0
    if mode == 0.0 and on_object and fd > 0.0:
        # approach: the reference lies on the object and asks for a force, so aim lift_band
        # into it; otherwise the free law would hover just above the surface, never touching
        gn = math.sqrt(surf_d[1] * surf_d[1] + surf_d[2] * surf_d[2] + surf_d[3] * surf_d[3])
        push = cp[CP_LIFT] / gn
        xd, yd, zd = xd - push * surf_d[1], yd - push * surf_d[2], zd - push * surf_d[3]
    ex, ey, ez = x - xd, y - yd, z - zd  # Delta X of eq. (17)
    evx, evy, evz = vx - vxd, vy - vyd, vz - vzd  # Delta Xdot
    if mode == 1.0 and cs[CS_MODE] == 0.0:  # contact starts: restart the force channel
        cs[CS_DF], cs[CS_SIGF] = 0.0, 0.0
        # re-arm the TBG, unless it was armed less than t_b ago (a bounce, not a new touch)
        if cp[CP_REARM_CONTACT] == 1.0 and t - cs[CS_T0] >= cp[CP_TB]:
            cs[CS_REARM] = 1.0
    cs[CS_MODE] = mode
    cs[CS_PHASE] = phase
    # law "constant_alpha": alpha = alpha_const for all t, and S(t0) = dXdot + alpha dX
    a_c = cp[CP_ACONST] if cp[CP_LAW] == LAW_CONSTANT else 0.0
    if cs[CS_REARM] == 1.0:  # TBG restarts at t0 = t (eqs. 28-31)
        rearm(cs, t, evx + a_c * ex, evy + a_c * ey, evz + a_c * ez)
    t0 = cs[CS_T0]
    if a_c > 0.0:
        alpha = a_c
    else:  # alpha(t) of the TBG, eq. (29)
        alpha = alpha_tbg(t, t0, cp[CP_TB], cp[CP_A0], cp[CP_DELTA], cp[CP_AAFTER])
    decay = math.exp(-cp[CP_KAPPA] * (t - t0))
    # position manifold (17)-(18), (22): S_d = S(t0) exp(-kappa (t - t0)), S_q = S - S_d (18)
    sdx, sdy, sdz = cs[CS_S0] * decay, cs[CS_S0 + 1] * decay, cs[CS_S0 + 2] * decay
    sqx = evx + alpha * ex - sdx
    sqy = evy + alpha * ey - sdy
    sqz = evz + alpha * ez - sdz
    gp = cp[CP_GP]
    # Xdot_r = Xdot_d - alpha dX + S_d - gamma_p int sgn(S_q): eq. (17), (22)
    xrx = vxd - alpha * ex + sdx - gp * cs[CS_SIGP]
    xry = vyd - alpha * ey + sdy - gp * cs[CS_SIGP + 1]
    xrz = vzd - alpha * ez + sdz - gp * cs[CS_SIGP + 2]
    Jh = jacobian9_t(dph, T)
    r1, r2, r3 = inv3_apply(Jh, xrx, xry, xrz)  # J_hat^-1 Xdot_r of eqs. (16), (21)
    kd1, kd2, kd3 = cp[CP_KD], cp[CP_KD + 1], cp[CP_KD + 2]
    if mode == 0.0:  # free motion: tau = -K_d (qd - J_hat^-1 Xdot_r), eq. (16)
        tau1 = -kd1 * (w1 - r1)
        tau2 = -kd2 * (w2 - r2)
        tau3 = -kd3 * (w3 - r3)
    else:  # constrained motion, eqs. (19)-(27)
        gx, gy, gz = surf[1], surf[2], surf[3]
        # J_phi = grad(phi)^T J_hat (eq. 2), N its normaliser (eq. 19)
        jp1 = gx * Jh[0] + gy * Jh[3] + gz * Jh[6]
        jp2 = gx * Jh[1] + gy * Jh[4] + gz * Jh[7]
        jp3 = gx * Jh[2] + gy * Jh[5] + gz * Jh[8]
        n2 = jp1 * jp1 + jp2 * jp2 + jp3 * jp3
        N = normaliser(op, math.sqrt(gx * gx + gy * gy + gz * gz), jp1, jp2, jp3)
        cs[CS_DF] += dt * (f_s - fd)  # Delta F = int (f_r - f_d), eq. (20)
        dF = cs[CS_DF]
        sqf = dF - cs[CS_DF0] * decay  # S_qF = Delta F - S_dF
        svf = sqf + cp[CP_GF] * cs[CS_SIGF]  # S_vf, eq. (27)
        # Q J_hat^-1 Xdot_r (eq. 21, Q = I - J_phi^T (J_phi J_phi^T)^-1 J_phi): remove the
        # joint-space component along J_phi^T; + beta J_phi^T / N S_vf: qd_r of eq. (23)
        pr = (jp1 * r1 + jp2 * r2 + jp3 * r3) / n2
        beta = cp[CP_BETA] * svf / N
        qr1 = r1 - jp1 * pr + beta * jp1
        qr2 = r2 - jp2 * pr + beta * jp2
        qr3 = r3 - jp3 * pr + beta * jp3
        # force channel of eq. (19): J_phi^T / N [(-f_d + eta dF)
        #                                        + gamma_2 (sgn(mu S_qF) + eta int sgn(S_qF))]
        sg_f = sgn(cp, sqf)
        uf = (-fd + cp[CP_ETA] * dF + cp[CP_G2] * (sg_f + cp[CP_ETA] * cs[CS_SIGF])) / N
        # tau = -K_d S_r + ..., S_r = qd - qd_r (eqs. 24-25): eq. (19)
        tau1 = -kd1 * (w1 - qr1) + jp1 * uf
        tau2 = -kd2 * (w2 - qr2) + jp2 * uf
        tau3 = -kd3 * (w3 - qr3) + jp3 * uf
        cs[CS_SIGF] += dt * sg_f  # int sgn(S_qF) of eqs. (19), (23), (27)
        # in contact the normal direction is force-controlled: keep the position integral on
        # the tangent plane (no wind-up against the surface that would hold the stylus down
        # at lift-off)
        g2 = gx * gx + gy * gy + gz * gz
        sn = (sqx * gx + sqy * gy + sqz * gz) / g2
        sqx, sqy, sqz = sqx - sn * gx, sqy - sn * gy, sqz - sn * gz
        pn = (cs[CS_SIGP] * gx + cs[CS_SIGP + 1] * gy + cs[CS_SIGP + 2] * gz) / g2
        cs[CS_SIGP] -= pn * gx
        cs[CS_SIGP + 1] -= pn * gy
        cs[CS_SIGP + 2] -= pn * gz
    cs[CS_SIGP] += dt * sgn(cp, sqx)  # int sgn(S_q) of eqs. (17), (22), (26)
    cs[CS_SIGP + 1] += dt * sgn(cp, sqy)
    cs[CS_SIGP + 2] += dt * sgn(cp, sqz)
    tmax = dph[DP_TAUMAX]  # actuator saturation
    tau1 = min(max(tau1, -tmax), tmax)
    tau2 = min(max(tau2, -tmax), tmax)
    tau3 = min(max(tau3, -tmax), tmax)
    return tau1, tau2, tau3, alpha, phase
