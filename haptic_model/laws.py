"""The remote station's control law, selected by ``controller.law``: one dispatcher the loop calls.

    "tbg"             the paper's switched force-position law with the TBG gain alpha(t)
                      (eqs. 16-27, 29; :func:`haptic_model.controllers.control_step`)
    "constant_alpha"  the same law with a constant alpha (``controller.alpha_const``)
    "hybrid"          Raibert-Craig hybrid force/position control (:mod:`haptic_model.hybrid`)
    "impedance"       Hogan impedance control (:mod:`haptic_model.impedance`)

Every law sees the same sensed values (q, qd, x(q), xdot, f_s, phi and grad phi at x and at
X_d) and the same estimated Jacobian J_hat, and its torque saturates at tau_max. The contact
detection is the paper's switching rule (phases a/b/c, :func:`controllers.phase_of`): the
constrained branch runs while the tip is in the contact band or deeper and the reference lies
on the object; in free motion with such a reference and f_d > 0 X_d is aimed ``lift_band`` into
the object, so every law makes contact instead of hovering (the TBG law does the same inside
``control_step``). Hogan's law has no branches; its ``mode`` column only says "in contact".

Switching laws re-arms cleanly: when ``controller.law`` differs from the law that ran last
(``cs[CS_LAW]``), the controller state is cleared and the new law starts from its own initial
state at that step (the TBG laws re-armed with t0 = now, the hybrid force integral at zero);
``t0`` in the log is the start of the law in force (or of the TBG window).
"""

from __future__ import annotations

import math

from .controllers import (
    CP_HY,
    CP_IM,
    CP_LAW,
    CP_LIFT,
    CS_MODE,
    CS_PHASE,
    CS_REARM,
    CS_SIZE,
    CS_T0,
    LAW_CONSTANT,
    LAW_HYBRID,
    PHASE_A,
    control_step,
    phase_of,
)
from .device import DP_TAUMAX, jacobian9_t
from .hybrid import HY_SIZE, hybrid_torque
from .impedance import IM_SIZE, impedance_torque
from .jit import njit

# controller state beyond the TBG law's CS_SIZE entries
CS_LAW = CS_SIZE  # the law that ran at the last step (LAWS code)
CS_IF = CS_SIZE + 1  # hybrid: force integral I_F = int (f_d - f_s) dt [N s]
CS_LAWS_SIZE = CS_SIZE + 2


@njit
def start_law(cs, law):
    """The law's initial state: controller state cleared, the TBG re-armed at the next step."""
    for i in range(CS_LAWS_SIZE):
        cs[i] = 0.0
    cs[CS_LAW] = law
    cs[CS_REARM] = 1.0


@njit
def law_step(cp, op, dph, cs, t, dt, meas, T, ref, f_s, surf, surf_d):
    """One control step of the law ``cp[CP_LAW]``; same arguments and result as
    :func:`~haptic_model.controllers.control_step`: (tau1..3, alpha, phase)."""
    law = cp[CP_LAW]
    if cs[CS_LAW] != law:
        start_law(cs, law)
    if law <= LAW_CONSTANT:
        return control_step(cp, op, dph, cs, t, dt, meas, T, ref, f_s, surf, surf_d)
    phase = phase_of(op, surf[0])
    on_object = surf_d[0] <= cp[CP_LIFT]
    mode = 1.0 if (phase != PHASE_A and on_object) else 0.0
    gd = math.sqrt(surf_d[1] * surf_d[1] + surf_d[2] * surf_d[2] + surf_d[3] * surf_d[3])
    ndx, ndy, ndz = surf_d[1] / gd, surf_d[2] / gd, surf_d[3] / gd  # unit normal at X_d
    if cs[CS_REARM] == 1.0:  # the law starts (or Engine.rearm): log its start as t0
        cs[CS_T0] = t
        cs[CS_REARM] = 0.0
    if mode == 1.0 and cs[CS_MODE] == 0.0:  # contact starts: the force integral restarts
        cs[CS_IF] = 0.0
    cs[CS_MODE] = mode
    cs[CS_PHASE] = phase
    Jh = jacobian9_t(dph, T)
    xd, yd, zd, vxd, vyd, vzd, fd = ref
    if law == LAW_HYBRID:
        if mode == 0.0 and on_object and fd > 0.0:  # approach: aim lift_band into the object
            push = cp[CP_LIFT]
            xd, yd, zd = xd - push * ndx, yd - push * ndy, zd - push * ndz
        g = math.sqrt(surf[1] * surf[1] + surf[2] * surf[2] + surf[3] * surf[3])
        tau1, tau2, tau3, di = hybrid_torque(
            cp[CP_HY : CP_HY + HY_SIZE],
            dph,
            mode,
            cs[CS_IF],
            T,
            Jh,
            meas,
            (xd, yd, zd, vxd, vyd, vzd, fd),
            f_s,
            surf[1] / g,
            surf[2] / g,
            surf[3] / g,
        )
        cs[CS_IF] += dt * di
    else:
        tau1, tau2, tau3 = impedance_torque(
            cp[CP_IM : CP_IM + IM_SIZE],
            dph,
            T,
            Jh,
            meas,
            (xd, yd, zd, vxd, vyd, vzd, fd if on_object else 0.0),
            ndx,
            ndy,
            ndz,
        )
    tmax = dph[DP_TAUMAX]
    tau1 = min(max(tau1, -tmax), tmax)
    tau2 = min(max(tau2, -tmax), tmax)
    tau3 = min(max(tau3, -tmax), tmax)
    return tau1, tau2, tau3, 0.0, phase


__all__ = ["CS_IF", "CS_LAW", "CS_LAWS_SIZE", "law_step", "start_law"]
