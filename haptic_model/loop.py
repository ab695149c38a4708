"""The compiled 1 kHz loop: controller at the haptic rate, device integrated by RK4 sub-steps.

Each control step k (t = k dt): read the sensors (q, qd, x(q), xdot, f_r), compute tau with
:func:`laws.law_step` (the law of ``controller.law``), hold it (zero-order hold) while the
DAE (1)-(2) with the constrained Lagrangian (eq. 15) is integrated over dt by RK4, and log
one row. One RK4 step per period (``substeps``, a minimum) is what the paper's object and arm
need at 1 kHz; :func:`integrate_station` uses more where the plant is stiff (the smoothed
friction near rest, a stiff object, a compliant object, Coulomb joint friction:
:func:`stable_substeps`) and in the period in which the contact starts or ends, checked on
the state the period ends in. The state a step ends in is evaluated once for the force
sensor and that evaluation's geometry (trig, tip, surface, passive torque) serves the next
step's first RK4 stage. In the guided configuration the local station is stepped first and
its position and force become the remote's references (delayed by whole steps).

:func:`run_loop` is compiled (numba, no GIL, no allocation per step) and writes into a
preallocated log that is a ring buffer (columns: :mod:`haptic_model.columns`). Its arguments
come in groups, packed by :func:`haptic_model.engine.pack_config`:

* ``remote = (dp, dph, kind, sp, grid, op, cp)``: the remote device, the device of the
  controller's Jacobian ESTIMATE, the surface, the object and the controller gains;
* ``ref = (tp, table, ext)``: the desired trajectory (``ext`` the live "external" reference);
* ``local = (dpl, kindl, spl, gridl, opl, hp)``: the local station of guided exploration;
* ``state = (st, cs, log, interrupt)``: the plant state ``st`` (layout ``ST_*``), the
  controller state ``cs``, the log and the interrupt flag another thread may set.
"""

from __future__ import annotations

import math

from .columns import (
    L_ALPHA,
    L_E,
    L_EF,
    L_FD,
    L_FL,
    L_FR,
    L_FS,
    L_FT,
    L_LAW,
    L_LOCAL,
    L_MODE,
    L_PHASE,
    L_PHI,
    L_PHID,
    L_Q,
    L_QD,
    L_QDS,
    L_QS,
    L_T,
    L_T0,
    L_TAU,
    L_V,
    L_VD,
    L_VL,
    L_X,
    L_XD,
    L_XL,
    N_LOCAL,
)
from .contact import (
    OP_B,
    OP_EPS,
    OP_K,
    OP_M,
    OP_MODEL,
    OP_MU,
    OP_VSLIP,
    compliant_substeps,
    contact_terms,
    inverse_tip_inertia_trace,
    mi_apply,
    rates_with,
)
from .controllers import CS_MODE, CS_T0
from .device import (
    DP_FC,
    DP_VEPS,
    fk_t,
    gravity3_t,
    jacobian9_t,
    passive_torque,
    trig,
)
from .jit import njit
from .laws import CS_LAW
from .sensors import sense_and_control
from .surfaces import surface_eval
from .trajectories import TP_F1, TP_F2, TP_ONS, desired

# plant state ``st``: remote q, qd, force sensor; local q, qd, sensor; divergence; step index;
# RK4 sub-steps used so far, both stations (a diagnostic: what a run cost)
ST_Q, ST_W, ST_FS, ST_QL, ST_WL, ST_FL, ST_DIV, ST_K, ST_NSUB = 0, 3, 6, 7, 10, 13, 14, 15, 16
ST_SIZE = 17
# guided exploration ``hp``: hand stiffness and damping, delay in steps, on, max joint speed
HP_KH, HP_BH, HP_DELAY, HP_ON, HP_MAXW = 0, 1, 2, 3, 4
HP_SIZE = 5

# INLINED: the four kernels that pass a station's geometry (trig, tip, surface, passive
# torque and the 21 contact terms) are inlined in numba's IR: called, each would pass that
# tuple through memory; inlined, the loop took ~10-20 % less time a step at the same compile
# time (33 s CPU cold). Inlining the small arithmetic kernels too gave a few % more for 1.6x
# the compile time (runs of paper, texture, guided side by side; 2026-12-16).

# sub-steps of a control period in which the contact set changes (touch, lift-off)
NSUB_SWITCH = 8

DIVERGED = {
    0: "",
    1: "the state became NaN or infinite",
    2: "a joint exceeded the maximum joint speed",
}


@njit(inline="always")  # see INLINED
def station_geometry(dp, op, kind, sp, grid, t, q1, q2, q3, w1, w2, w3):
    """What every right-hand-side evaluation at one state (q, qd) and time t shares, whatever
    the torque: (trig(q), x, y, z, surface_eval at x, passive torque of friction and hard
    stops, :func:`contact.contact_terms`)."""
    return geometry_t(dp, op, kind, sp, grid, t, trig(q1, q2, q3), q1, q2, q3, w1, w2, w3)


@njit(inline="always")  # see INLINED
def geometry_t(dp, op, kind, sp, grid, t, T, q1, q2, q3, w1, w2, w3):
    """:func:`station_geometry` with trig(q) given."""
    x, y, z = fk_t(dp, T)
    surf = surface_eval(kind, sp, grid, x, y, z)
    p = passive_torque(dp, q1, q2, q3, w1, w2, w3)
    ct = contact_terms(dp, op, t, T, w1, w2, w3, x, y, z, surf)
    return T, x, y, z, surf, p, ct


@njit(inline="always")  # see INLINED
def rates_at(g, t1, t2, t3):
    """The right-hand side of one station (qdd1..3, f_r, f_T, phi, phidot) for the torque
    t1..t3 at a state whose :func:`station_geometry` ``g`` is known."""
    p = g[5]
    return rates_with(g[6], t1 + p[0], t2 + p[1], t3 + p[2])


_R6, _R12, _R20, _R30, _R42, _R56, _R72 = (1.0 / n for n in (6, 12, 20, 30, 42, 56, 72))


@njit
def small_sincos(d):
    """(sin d, cos d) by their Taylor series for |d| < 0.1, else by the library: the small
    joint increments of one RK4 stage. The series stop where the remainder falls below half
    an ulp: sin to d^9 (remainder < d^11 / 11! = 2.6e-19), cos to d^8 (< d^10 / 10! = 2.8e-17).
    """
    if abs(d) >= 0.1:
        return math.sin(d), math.cos(d)
    d2 = d * d  # Horner in d^2, multiplying by the reciprocal factorial ratios
    s = 1.0 - d2 * _R72
    s = 1.0 - d2 * _R42 * s
    s = 1.0 - d2 * _R20 * s
    s = d * (1.0 - d2 * _R6 * s)
    c = 1.0 - d2 * _R56
    c = 1.0 - d2 * _R30 * c
    c = 1.0 - d2 * _R12 * c
    c = 1.0 - d2 * 0.5 * c
    return s, c


@njit
def trig_shift(T, d1, d2, d3):
    """trig(q + d) from T = trig(q) by the angle-sum formulas (one RK4 stage's state)."""
    s1, c1 = small_sincos(d1)
    s2, c2 = small_sincos(d2)
    s3, c3 = small_sincos(d3)
    return (
        T[0] * c1 - T[1] * s1,
        T[1] * c1 + T[0] * s1,
        T[2] * c2 - T[3] * s2,
        T[3] * c2 + T[2] * s2,
        T[4] * c3 - T[5] * s3,
        T[5] * c3 + T[4] * s3,
    )


@njit(inline="always")  # see INLINED
def stage_rates(dp, op, kind, sp, grid, t, T0, q1, q2, q3, d1, d2, d3, w1, w2, w3, t1, t2, t3):
    """The right-hand side at (q + d, w): one RK4 stage from a state of trig T0 = trig(q)."""
    g = geometry_t(
        dp, op, kind, sp, grid, t, trig_shift(T0, d1, d2, d3), q1 + d1, q2 + d2, q3 + d3, w1, w2, w3
    )
    return rates_at(g, t1, t2, t3)


@njit
def rk4_from(dp, op, kind, sp, grid, t, h, nsub, q1, q2, q3, w1, w2, w3, t1, t2, t3, a, T0):
    """``nsub`` classical RK4 steps of size h with tau held (zero-order hold), given the rates
    ``a`` at (t, q, qd) (the first stage, which the caller has already evaluated) and
    T0 = trig(q); each stage's trig comes from its sub-step's by :func:`trig_shift`."""
    for j in range(nsub):
        if j > 0:
            T0 = trig(q1, q2, q3)
            g = geometry_t(dp, op, kind, sp, grid, t, T0, q1, q2, q3, w1, w2, w3)
            a = rates_at(g, t1, t2, t3)
        hh = 0.5 * h
        hw1, hw2, hw3 = hh * w1, hh * w2, hh * w3
        bw1, bw2, bw3 = w1 + hh * a[0], w2 + hh * a[1], w3 + hh * a[2]
        b = stage_rates(
            dp, op, kind, sp, grid, t + hh, T0, q1, q2, q3, hw1, hw2, hw3, bw1, bw2, bw3, t1, t2, t3
        )
        cw1, cw2, cw3 = w1 + hh * b[0], w2 + hh * b[1], w3 + hh * b[2]
        c = stage_rates(
            dp,
            op,
            kind,
            sp,
            grid,
            t + hh,
            T0,
            q1,
            q2,
            q3,
            hh * bw1,
            hh * bw2,
            hh * bw3,
            cw1,
            cw2,
            cw3,
            t1,
            t2,
            t3,
        )
        dw1, dw2, dw3 = w1 + h * c[0], w2 + h * c[1], w3 + h * c[2]
        d = stage_rates(
            dp,
            op,
            kind,
            sp,
            grid,
            t + h,
            T0,
            q1,
            q2,
            q3,
            h * cw1,
            h * cw2,
            h * cw3,
            dw1,
            dw2,
            dw3,
            t1,
            t2,
            t3,
        )
        s6 = h / 6.0
        q1 += s6 * (w1 + 2.0 * bw1 + 2.0 * cw1 + dw1)
        q2 += s6 * (w2 + 2.0 * bw2 + 2.0 * cw2 + dw2)
        q3 += s6 * (w3 + 2.0 * bw3 + 2.0 * cw3 + dw3)
        w1 += s6 * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0])
        w2 += s6 * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1])
        w3 += s6 * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2])
        t += h
    return q1, q2, q3, w1, w2, w3


@njit(from_python=True)
def rk4_hold(dp, op, kind, sp, grid, t, h, nsub, q1, q2, q3, w1, w2, w3, t1, t2, t3):
    """Integrate one station over ``nsub`` RK4 steps of size h with tau held (zero-order hold).

    Returns the new (q, qd) and (f_r, f_T, phidot) at the start of the interval (the first
    RK4 stage), which is what the log reports for that instant.
    """
    g = station_geometry(dp, op, kind, sp, grid, t, q1, q2, q3, w1, w2, w3)
    a = rates_at(g, t1, t2, t3)
    n = rk4_from(dp, op, kind, sp, grid, t, h, nsub, q1, q2, q3, w1, w2, w3, t1, t2, t3, a, g[0])
    return n[0], n[1], n[2], n[3], n[4], n[5], a[3], a[4], a[6]


@njit
def tangential_velocity(g):
    """The tip velocity's part in the surface's tangent plane at a state of geometry ``g``."""
    surf, ct = g[4], g[6]
    vx, vy, vz = ct[18], ct[19], ct[20]
    gx, gy, gz = surf[1], surf[2], surf[3]
    vn = (vx * gx + vy * gy + vz * gz) / (gx * gx + gy * gy + gz * gz)
    return vx - vn * gx, vy - vn * gy, vz - vn * gz


@njit
def slowest_point(ax, ay, az, bx, by, bz):
    """The point of the segment a-b nearest 0: the slowest tangential velocity over a control
    period when it goes from a to b along a straight line."""
    dx, dy, dz = bx - ax, by - ay, bz - az
    dd = dx * dx + dy * dy + dz * dz
    s = 0.0
    if dd > 0.0:
        s = min(1.0, max(0.0, -(ax * dx + ay * dy + az * dz) / dd))
    return ax + s * dx, ay + s * dy, az + s * dz


@njit
def inverse_inertia_along(J, mi, vx, vy, vz):
    """l^T J M^-1 J^T l for l = v / |v| [1/kg]: the tip's inverse inertia along the sliding
    direction (0 for v = 0: no direction, and no credit taken for one)."""
    v2 = vx * vx + vy * vy + vz * vz
    if v2 == 0.0:
        return 0.0
    u1 = J[0] * vx + J[3] * vy + J[6] * vz  # J^T v
    u2 = J[1] * vx + J[4] * vy + J[7] * vz
    u3 = J[2] * vx + J[5] * vy + J[8] * vz
    a1, a2, a3 = mi_apply(mi, u1, u2, u3)
    return (u1 * a1 + u2 * a2 + u3 * a3) / v2


@njit
def stable_substeps(dp, op, tr, tr_along, mi, f_r, v_t, in_band, dt, nsub):
    """RK4 sub-steps per control period that keep the stiff parts of the plant resolved.

    * Roughness (eq. 13): the friction mu f_r v_t / sqrt(|v_t|^2 + v_s^2) is, as a function
      of the tip's velocity, a damper K of rate k_c = mu f_r / s across the sliding
      direction and k_l = mu f_r v_s^2 / s^3 along it (l), s = sqrt(|v_t|^2 + v_s^2):
      stiffest at rest. Through the tip's inverse inertia A = J M^-1 J^T the velocity sees
      the rate rho(A K) <= trace(K^1/2 A K^1/2), which with K taken k_c along the normal too
      is k_c (trace A - l^T A l) + k_l l^T A l = k_c (trace A - l^T A l |v_t|^2 / s^2):
      k_c trace A at rest, less the along-direction's share while sliding. RK4 is stable to
      h lambda = 2.8; we ask h lambda_f <= 1. Tighter bounds were measured and rejected:
      the tangent plane's largest eigenvalue at rest (~0.65 of the trace on the texture
      preset) moved the engine from 3e-11 to 2e-9 m of the stiff reference from rest, and
      dropping the normal's share while sliding (K is 0 along n) to 2.2e-9 m.
      ``v_t`` is the least tangential speed over the period, ``tr_along`` l^T A l there
      (:func:`inverse_inertia_along`), ``f_r`` the largest normal force expected.
    * The object's normal dynamics (eq. 6) m phi'' + b phi' + k phi = 0 imposed in contact:
      roots of m s^2 + b s + k, asked h |s| <= 0.5 while in the contact band.
    * A compliant object (docs/model.md §6): the tip's least mass 1 / trace(J M^-1 J^T) on the
      Kelvin-Voigt spring-damper, :func:`contact.compliant_substeps`, while in the band.
    * Coulomb joint friction Fc tanh(qd / v): at rest a damper Fc / v on M_ii, h rate <= 1.

    ``tr`` is trace(A) (:func:`contact.inverse_tip_inertia_trace`) and ``mi`` M^-1
    (:func:`contact.inverse_mass`) at the state. Returns max(nsub, that count), at most 256.
    """
    need = 0.0
    mu = op[OP_MU]
    if mu != 0.0 and f_r > 0.0 and in_band:
        vs = op[OP_VSLIP]
        s2 = v_t * v_t + vs * vs
        need = dt * mu * f_r / math.sqrt(s2) * (tr - tr_along * (v_t * v_t / s2))
    if op[OP_MODEL] == 1.0:
        if in_band:
            need = max(need, float(compliant_substeps(op, 1.0 / tr, dt, 0)))
    elif in_band:
        m, b, k = op[OP_M], op[OP_B], op[OP_K]
        disc = b * b - 4.0 * m * k
        s_max = (b + math.sqrt(disc)) / (2.0 * m) if disc > 0.0 else math.sqrt(k / m)
        need = max(need, dt * s_max / 0.5)
    veps = dp[DP_VEPS]
    need = max(  # (M^-1)_ii: m33 / det and m22 / det for joints 2 and 3
        need,
        dt * dp[DP_FC] / veps * mi[0],
        dt * dp[DP_FC + 1] / veps * mi[1],
        dt * dp[DP_FC + 2] / veps * mi[3],
    )
    return min(max(nsub, int(math.ceil(need))), 256)


@njit
def integrate_station(dp, op, kind, sp, grid, t, dt, nsub, nswitch, y, tau, g, f_est, t_next):
    """One control period of one station with tau held: RK4 in as few sub-steps as the plant
    allows (:func:`stable_substeps`), checked after the step and redone finer when needed.

    ``y`` = (q1..3, qd1..3) is the start state, ``tau`` = (tau1..3) the torque held,
    ``g`` the :func:`station_geometry` at the start state, ``f_est`` the normal force the
    caller expects (sensor or demand), ``t_next`` the next control instant (the time of the
    returned geometry: the next step's first stage uses it as it is). The period is redone
    from its start when the state it ended in asks for more sub-steps than were used: the
    tangential speed fell lower, or the normal force rose higher, than the start promised,
    or the contact set changed (touch, lift-off: the right-hand side is discontinuous
    there), which gets ``nswitch`` sub-steps.
    Returns (q, qd at t + dt, rates at the start, rates at t + dt under the same tau, the
    geometry at t + dt, RK4 sub-steps done, a redone period's included).
    """
    q1, q2, q3, w1, w2, w3 = y
    t1, t2, t3 = tau
    a = rates_at(g, t1, t2, t3)
    eps = op[OP_EPS]
    band0 = g[4][0] <= eps
    f0 = max(f_est, a[3])
    # the sliding speed and the tip's inverse inertia matter only with friction or the
    # compliant object (stable_substeps reads them there alone)
    rough = op[OP_MU] != 0.0
    ax, ay, az, v0 = 0.0, 0.0, 0.0, 0.0
    if rough:
        ax, ay, az = tangential_velocity(g)
        v0 = math.sqrt(ax * ax + ay * ay + az * az)
    mi0 = g[6][0]
    tr0, tl0 = 0.0, 0.0
    J0 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # J(q), formed only when needed
    if rough or op[OP_MODEL] == 1.0:
        J0 = jacobian9_t(dp, g[0])
        tr0 = inverse_tip_inertia_trace(J0, mi0)
        if rough:
            tl0 = inverse_inertia_along(J0, mi0, ax, ay, az)
    ns = stable_substeps(dp, op, tr0, tl0, mi0, f0, v0, band0, dt, nsub)
    work = 0
    for attempt in range(2):
        work += ns
        n = rk4_from(
            dp, op, kind, sp, grid, t, dt / ns, ns, q1, q2, q3, w1, w2, w3, t1, t2, t3, a, g[0]
        )
        g1 = station_geometry(dp, op, kind, sp, grid, t_next, n[0], n[1], n[2], n[3], n[4], n[5])
        r1 = rates_at(g1, t1, t2, t3)
        if attempt == 1:
            break
        v_low, tl = 0.0, 0.0
        if rough:
            bx, by, bz = tangential_velocity(g1)
            px, py, pz = slowest_point(ax, ay, az, bx, by, bz)
            v_low = math.sqrt(px * px + py * py + pz * pz)
            # the least along-direction inertia of the period's directions (start, slowest,
            # end): the bound holds whichever way the tip slides in between
            tl = min(
                tl0,
                inverse_inertia_along(J0, mi0, px, py, pz),
                inverse_inertia_along(J0, mi0, bx, by, bz),
            )
        band = band0 or g1[4][0] <= eps
        need = stable_substeps(dp, op, tr0, tl, mi0, max(f0, r1[3]), v_low, band, dt, nsub)
        if (a[3] > 0.0) != (r1[3] > 0.0):
            need = max(need, nswitch)
        if need <= ns:
            break
        ns = need
    return n, a, r1, g1, work


@njit(from_python=True)
def project_on_surface(kind, sp, grid, x, y, z, vx, vy, vz):
    """Newton steps x <- x - phi grad/|grad|^2 onto phi = 0; velocity made tangent."""
    for _ in range(3):
        s = surface_eval(kind, sp, grid, x, y, z)
        g2 = s[1] * s[1] + s[2] * s[2] + s[3] * s[3]
        x -= s[0] * s[1] / g2
        y -= s[0] * s[2] / g2
        z -= s[0] * s[3] / g2
    s = surface_eval(kind, sp, grid, x, y, z)
    g2 = s[1] * s[1] + s[2] * s[2] + s[3] * s[3]
    vn = (vx * s[1] + vy * s[2] + vz * s[3]) / g2
    return x, y, z, vx - vn * s[1], vy - vn * s[2], vz - vn * s[3]


@njit(from_python=True)
def desired_on_surface(kind, sp, grid, tp, table, ext, t):
    """X_d projected onto phi = 0, and Xdot_d as the derivative of that projected path
    (central difference), so position and velocity references agree on a curved surface."""
    xd, yd, zd, vx, vy, vz, fd = desired(tp, table, ext, t)
    x0, y0, z0, _, _, _ = project_on_surface(kind, sp, grid, xd, yd, zd, vx, vy, vz)
    h = 1e-4
    a = desired(tp, table, ext, t + h)
    b = desired(tp, table, ext, t - h)
    xa, ya, za, _, _, _ = project_on_surface(kind, sp, grid, a[0], a[1], a[2], 0.0, 0.0, 0.0)
    xb, yb, zb, _, _, _ = project_on_surface(kind, sp, grid, b[0], b[1], b[2], 0.0, 0.0, 0.0)
    return (x0, y0, z0, (xa - xb) / (2 * h), (ya - yb) / (2 * h), (za - zb) / (2 * h), fd)


@njit
def hand_torque(dp, hp, kind, sp, grid, tp, table, ext, t, T, x, y, z, J, vx, vy, vz):
    """The local operator: an impedance on the trajectory plus a pressing force along -n.

    ``T`` is trig(q), x the tip, J the Jacobian and v the tip velocity of the local station.
    """
    if tp[TP_ONS] == 1.0:
        xh, yh, zh, vxh, vyh, vzh, fh = desired_on_surface(kind, sp, grid, tp, table, ext, t)
    else:
        xh, yh, zh, vxh, vyh, vzh, fh = desired(tp, table, ext, t)
    s = surface_eval(kind, sp, grid, x, y, z)
    gn = math.sqrt(s[1] * s[1] + s[2] * s[2] + s[3] * s[3])
    kh, bh = hp[HP_KH], hp[HP_BH]
    Fx = kh * (xh - x) + bh * (vxh - vx) - fh * s[1] / gn
    Fy = kh * (yh - y) + bh * (vyh - vy) - fh * s[2] / gn
    Fz = kh * (zh - z) + bh * (vzh - vz) - fh * s[3] / gn
    _, g2, g3 = gravity3_t(dp, T)  # the operator carries the device's weight
    return (
        J[0] * Fx + J[3] * Fy + J[6] * Fz,
        J[1] * Fx + J[4] * Fy + J[7] * Fz + g2,
        J[2] * Fx + J[5] * Fy + J[8] * Fz + g3,
    )


@njit(from_python=True)
def run_loop(n, dt, nsub, remote, ref, local, state):
    """Run up to n control steps from step st[ST_K]; rows go to log[k % len(log)].

    Returns the number of steps done: fewer than n when ``interrupt[0]`` is set by another
    thread (new parameters waiting) or when the state diverges (st[ST_DIV] says why).
    """
    dp, dph, kind, sp, grid, op, cp = remote
    tp, table, ext = ref
    dpl, kindl, spl, gridl, opl, hp = local
    st, cs, log, interrupt = state
    cap = log.shape[0]
    guided = hp[HP_ON] == 1.0
    dsteps = int(hp[HP_DELAY])
    wmax = hp[HP_MAXW]
    # geometry of the true state (each step's first RK4 stage), carried from step to step
    t_start = int(st[ST_K]) * dt
    g = station_geometry(
        dp,
        op,
        kind,
        sp,
        grid,
        t_start,
        st[ST_Q],
        st[ST_Q + 1],
        st[ST_Q + 2],
        st[ST_W],
        st[ST_W + 1],
        st[ST_W + 2],
    )
    gl = station_geometry(
        dpl,
        opl,
        kindl,
        spl,
        gridl,
        t_start,
        st[ST_QL],
        st[ST_QL + 1],
        st[ST_QL + 2],
        st[ST_WL],
        st[ST_WL + 1],
        st[ST_WL + 2],
    )
    for i in range(n):
        if interrupt[0] != 0:
            return i
        k = int(st[ST_K])
        t = k * dt
        row = k % cap
        # ---- local station (guided exploration): operator + real object + force sensor
        if guided:
            l1, l2, l3 = st[ST_QL], st[ST_QL + 1], st[ST_QL + 2]
            v1, v2, v3 = st[ST_WL], st[ST_WL + 1], st[ST_WL + 2]
            # trig, tip and tip velocity of the state: the geometry gl the last step ended in
            Tl, xl, yl, zl = gl[0], gl[1], gl[2], gl[3]
            Jl = jacobian9_t(dpl, Tl)
            vxl, vyl, vzl = gl[6][18], gl[6][19], gl[6][20]
            ht1, ht2, ht3 = hand_torque(
                dpl, hp, kindl, spl, gridl, tp, table, ext, t, Tl, xl, yl, zl, Jl, vxl, vyl, vzl
            )
            f_est = max(st[ST_FL], tp[TP_F1] + abs(tp[TP_F2]))  # sensor or the hand's press
            nl, al, _, gl, nsl = integrate_station(
                dpl,
                opl,
                kindl,
                spl,
                gridl,
                t,
                dt,
                nsub,
                NSUB_SWITCH,
                (l1, l2, l3, v1, v2, v3),
                (ht1, ht2, ht3),
                gl,
                f_est,
                (k + 1) * dt,
            )
            log[row, L_XL], log[row, L_XL + 1], log[row, L_XL + 2] = xl, yl, zl
            log[row, L_VL], log[row, L_VL + 1], log[row, L_VL + 2] = vxl, vyl, vzl
            log[row, L_FL] = al[3]
            st[ST_FL] = al[3]
            st[ST_NSUB] += nsl
            for j in range(3):
                st[ST_QL + j] = nl[j]
                st[ST_WL + j] = nl[3 + j]
            kd = k - dsteps
            if kd < 0:
                kd = 0
            if k - kd >= cap:
                kd = k - cap + 1
            rd = kd % cap
            xd, yd, zd = log[rd, L_XL], log[rd, L_XL + 1], log[rd, L_XL + 2]
            vxd, vyd, vzd = log[rd, L_VL], log[rd, L_VL + 1], log[rd, L_VL + 2]
            fd = log[rd, L_FL]
        else:
            if tp[TP_ONS] == 1.0:
                xd, yd, zd, vxd, vyd, vzd, fd = desired_on_surface(
                    kind, sp, grid, tp, table, ext, t
                )
            else:
                xd, yd, zd, vxd, vyd, vzd, fd = desired(tp, table, ext, t)
        # ---- remote station: sensors and the law (haptic_model.sensors, .laws)
        q1, q2, q3 = st[ST_Q], st[ST_Q + 1], st[ST_Q + 2]
        w1, w2, w3 = st[ST_W], st[ST_W + 1], st[ST_W + 2]
        # the true state's trig, tip and surface: the geometry g the last step ended in
        T, x, y, z, surf = g[0], g[1], g[2], g[3], g[4]
        vx, vy, vz = g[6][18], g[6][19], g[6][20]  # J qd, from the contact terms
        surf_d = surface_eval(kind, sp, grid, xd, yd, zd)
        sc = sense_and_control(
            cp,
            op,
            dp,
            dph,
            kind,
            sp,
            grid,
            cs,
            k,
            t,
            dt,
            (q1, q2, q3, w1, w2, w3, x, y, z, vx, vy, vz),
            T,
            (xd, yd, zd, vxd, vyd, vzd, fd),
            st[ST_FS],
            surf,
            surf_d,
        )
        tau1, tau2, tau3, alpha, phase = sc[0], sc[1], sc[2], sc[3], sc[4]
        # integrate; a is the contact at t with the new torque (the log's f_r(t)), rs the
        # force sensor for the next step: the contact force just before the next torque
        # update; g, the geometry at the new state, serves the next step's first stage
        nq, a, rs, g, ns = integrate_station(
            dp,
            op,
            kind,
            sp,
            grid,
            t,
            dt,
            nsub,
            NSUB_SWITCH,
            (q1, q2, q3, w1, w2, w3),
            (tau1, tau2, tau3),
            g,
            max(st[ST_FS], fd),
            (k + 1) * dt,
        )
        st[ST_FS] = rs[3]
        st[ST_NSUB] += ns
        # ---- log
        log[row, L_T] = t
        log[row, L_Q], log[row, L_Q + 1], log[row, L_Q + 2] = q1, q2, q3
        log[row, L_QD], log[row, L_QD + 1], log[row, L_QD + 2] = w1, w2, w3
        log[row, L_X], log[row, L_X + 1], log[row, L_X + 2] = x, y, z
        log[row, L_XD], log[row, L_XD + 1], log[row, L_XD + 2] = xd, yd, zd
        log[row, L_E], log[row, L_E + 1], log[row, L_E + 2] = x - xd, y - yd, z - zd
        log[row, L_FR], log[row, L_FD], log[row, L_EF] = a[3], fd, a[3] - fd
        log[row, L_PHI], log[row, L_PHID] = surf[0], a[6]
        log[row, L_PHASE], log[row, L_ALPHA], log[row, L_T0] = phase, alpha, cs[CS_T0]
        log[row, L_TAU], log[row, L_TAU + 1], log[row, L_TAU + 2] = tau1, tau2, tau3
        log[row, L_FT], log[row, L_MODE] = a[4], cs[CS_MODE]
        log[row, L_V], log[row, L_V + 1], log[row, L_V + 2] = vx, vy, vz
        log[row, L_VD], log[row, L_VD + 1], log[row, L_VD + 2] = vxd, vyd, vzd
        log[row, L_LAW] = cs[CS_LAW]
        log[row, L_QS], log[row, L_QS + 1], log[row, L_QS + 2] = sc[5], sc[6], sc[7]
        log[row, L_QDS], log[row, L_QDS + 1], log[row, L_QDS + 2] = sc[8], sc[9], sc[10]
        log[row, L_FS] = sc[11]
        if not guided:
            for j in range(N_LOCAL):
                log[row, L_LOCAL + j] = math.nan
        for j in range(6):
            st[ST_Q + j] = nq[j]
        st[ST_K] = k + 1
        bad = False
        for j in range(6):
            if not math.isfinite(nq[j]):
                st[ST_DIV] = 1.0
                bad = True
        if not bad and (abs(nq[3]) > wmax or abs(nq[4]) > wmax or abs(nq[5]) > wmax):
            st[ST_DIV] = 2.0
            bad = True
        if bad:
            return i + 1
    return n
