"""A real device's imperfections between the plant and the controller (preset section
``[sensors]``, :class:`haptic_model.config.SensorParams`; all off by default).

The controller sees only the sensed values; the plant is integrated with the torque that
actually reaches the motors. Per control instant (every ``control_period`` = n dt):

* encoder quantisation of each joint angle, resolution r = 2 pi / (counts ratio) [rad]:
  q_s = r round(q / r) (the nearest count);
* joint rates from the quantised positions by a first-order filtered backward difference
  (the usual estimate on haptic devices: Colgate and Schenkel 1997; Chawda, Celik and
  O'Malley, J. Dyn. Sys. Meas. Control 137, 2015):
  v_k = (q_s,k - q_s,k-1) / T_c,  qd_s,k = qd_s,k-1 + a (v_k - qd_s,k-1),
  a = 1 - exp(-2 pi f_c T_c) (the exact discretisation of 1/(1 + s / (2 pi f_c)));
* the force sensor: a first-order lag of bandwidth f_b on the true contact force, updated
  every dt (a_f = 1 - exp(-2 pi f_b dt)), plus a bias and Gaussian noise:
  f_s = f_lag + bias + sigma N(0, 1);
* a control rate other than 1/dt: the controller runs every n steps and its (quantised) torque
  is held in between (zero-order hold);
* a torque DAC of B bits over +-R: tau = clip(s round(tau_c / s), -R, R), s = 2 R / 2^B.

Noise comes from a seeded generator inside the compiled loop (Marsaglia's xorshift32,
J. Stat. Softw. 8(14), 2003; Box-Muller for the normal deviate) whose state lives in the
controller state array, so the same preset (``seed`` included) gives the same run bit for
bit, in one call or in chunks. The generator and the filters start at the first control step
after a reset.

The PHANToM 1.0A's resolution: Massie and Salisbury (ASME DSC 55-1, 1994) give a nominal
position resolution of about 0.03 mm at the tip; the encoder and capstan figures behind it are
not published in a form we could check. We take a documented value: 2000 counts per motor
revolution (a 500-line encoder read in quadrature) through a 13:1 cable (capstan) drive, i.e.
26 000 counts per joint revolution, r = 2.42e-4 rad, 0.034 mm at the 0.14 m link: consistent
with the nominal figure. Change ``encoder_counts`` and ``drive_ratio`` for another device.
"""

from __future__ import annotations

import math

from .controllers import CP_SIZE, CS_PHASE
from .device import fk_t, jacobian9_t, tip_velocity, trig
from .jit import njit
from .laws import CS_LAWS_SIZE, law_step
from .surfaces import surface_eval

# packed sensor parameters, after the controller's CP_SIZE entries of cp
SN_ON = CP_SIZE  # 1 when any imperfection is on (else the sensed values are the true ones)
SN_RES = CP_SIZE + 1  # encoder resolution [rad], 0 = ideal
SN_VA = CP_SIZE + 2  # velocity filter coefficient a, 0 = the true joint rates
SN_FA = CP_SIZE + 3  # force-lag coefficient a_f per dt, 1 = no lag
SN_SIG, SN_BIAS = CP_SIZE + 4, CP_SIZE + 5  # force noise sigma [N], bias [N]
SN_NCTL = CP_SIZE + 6  # control period in steps of dt
SN_DSTEP, SN_DRANGE = CP_SIZE + 7, CP_SIZE + 8  # DAC step [N m] (0 = ideal), range [N m]
SN_SEED = CP_SIZE + 9
SN_SIZE = 10

# sensor state, after the laws' state in cs (kept across law switches)
CSN_INIT = CS_LAWS_SIZE  # 0 until the first control step after a reset
CSN_RNG = CS_LAWS_SIZE + 1  # xorshift32 state (an integer < 2^32, exact in a float)
CSN_QS = CS_LAWS_SIZE + 2  # 2..4: last sensed joint angles [rad]
CSN_WS = CS_LAWS_SIZE + 5  # 5..7: sensed (filtered) joint rates [rad/s]
CSN_FL = CS_LAWS_SIZE + 8  # force-sensor lag state [N]
CSN_FS = CS_LAWS_SIZE + 9  # last sensed force [N]
CSN_TAU = CS_LAWS_SIZE + 10  # 10..12: torque held between control instants [N m]
CSN_ALPHA = CS_LAWS_SIZE + 13  # alpha of the last control instant [1/s]
CS_TOTAL = CS_LAWS_SIZE + 14

_M32 = 0xFFFFFFFF


@njit
def seed_state(seed):
    """A non-zero xorshift32 state from a seed (a golden-ratio scramble of its low 32 bits)."""
    s = (int(seed) * 2654435761 + 0x9E3779B9) & _M32
    return 1 if s == 0 else s


@njit
def xorshift32(s):
    """Marsaglia's xorshift32 (shifts 13, 17, 5): the next state, an integer in [1, 2^32)."""
    s ^= (s << 13) & _M32
    s ^= s >> 17
    s ^= (s << 5) & _M32
    return s


@njit
def normal(cs):
    """One N(0, 1) deviate by Box-Muller from two xorshift32 draws; advances cs[CSN_RNG]."""
    s1 = xorshift32(int(cs[CSN_RNG]))
    s2 = xorshift32(s1)
    cs[CSN_RNG] = float(s2)
    u1 = (s1 + 0.5) / 4294967296.0
    u2 = (s2 + 0.5) / 4294967296.0
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit
def quantise(v, step):
    """v rounded to the nearest multiple of step (step 0: v unchanged)."""
    if step == 0.0:
        return v
    return step * math.floor(v / step + 0.5)


@njit
def dac(cp, tau):
    """The torque a B-bit DAC over +-R delivers for the command tau."""
    s = cp[SN_DSTEP]
    if s == 0.0:
        return tau
    r = cp[SN_DRANGE]
    return min(max(quantise(tau, s), -r), r)


@njit
def sense_and_control(
    cp, op, dp, dph, kind, sp, grid, cs, k, t, dt, meas, T, ref, f_true, surf, surf_d
):
    """The sensors and the law of one control step k; returns (tau1..3, alpha, phase,
    q_s1..3, qd_s1..3, f_s): the torque to apply over [t, t + dt] and what the controller saw.

    ``meas`` = (q1..3, qd1..3, x, y, z, xdot1..3) is the true state, ``T`` = trig(q) and
    ``surf`` the surface at the true tip, ``ref`` = (X_d, Xdot_d, f_d), ``f_true`` the true
    contact force before this step. With every imperfection off this is exactly
    :func:`~haptic_model.laws.law_step` on the true values.
    """
    q1, q2, q3, w1, w2, w3 = meas[0], meas[1], meas[2], meas[3], meas[4], meas[5]
    if cp[SN_ON] == 0.0:
        tau1, tau2, tau3, alpha, phase = law_step(
            cp, op, dph, cs, t, dt, meas, T, ref, f_true, surf, surf_d
        )
        return tau1, tau2, tau3, alpha, float(phase), q1, q2, q3, w1, w2, w3, f_true
    n = int(cp[SN_NCTL])
    tc = n * dt
    first = cs[CSN_INIT] == 0.0
    # the force sensor's lag runs at the plant's rate
    if first:
        cs[CSN_FL] = f_true
    else:
        cs[CSN_FL] += cp[SN_FA] * (f_true - cs[CSN_FL])
    if first or k % n == 0:
        res = cp[SN_RES]
        s1, s2, s3 = quantise(q1, res), quantise(q2, res), quantise(q3, res)
        if cp[SN_VA] == 0.0:
            v1, v2, v3 = w1, w2, w3
        elif first:
            v1, v2, v3 = w1, w2, w3  # the filter starts at rest with the device
        else:
            a = cp[SN_VA]
            v1 = cs[CSN_WS] + a * ((s1 - cs[CSN_QS]) / tc - cs[CSN_WS])
            v2 = cs[CSN_WS + 1] + a * ((s2 - cs[CSN_QS + 1]) / tc - cs[CSN_WS + 1])
            v3 = cs[CSN_WS + 2] + a * ((s3 - cs[CSN_QS + 2]) / tc - cs[CSN_WS + 2])
        if first:
            cs[CSN_RNG] = float(seed_state(cp[SN_SEED]))
            cs[CSN_INIT] = 1.0
        f_s = cs[CSN_FL] + cp[SN_BIAS]
        if cp[SN_SIG] != 0.0:
            f_s += cp[SN_SIG] * normal(cs)
        cs[CSN_QS], cs[CSN_QS + 1], cs[CSN_QS + 2] = s1, s2, s3
        cs[CSN_WS], cs[CSN_WS + 1], cs[CSN_WS + 2] = v1, v2, v3
        cs[CSN_FS] = f_s
        if res == 0.0 and cp[SN_VA] == 0.0:  # exact joints: reuse the true kinematics
            meas_s, T_s, surf_s = meas, T, surf
        else:
            T_s = trig(s1, s2, s3)
            xs, ys, zs = fk_t(dp, T_s)
            vxs, vys, vzs = tip_velocity(jacobian9_t(dp, T_s), v1, v2, v3)
            meas_s = (s1, s2, s3, v1, v2, v3, xs, ys, zs, vxs, vys, vzs)
            surf_s = surface_eval(kind, sp, grid, xs, ys, zs)
        tau1, tau2, tau3, alpha, phase = law_step(
            cp, op, dph, cs, t, tc, meas_s, T_s, ref, f_s, surf_s, surf_d
        )
        cs[CSN_TAU], cs[CSN_TAU + 1], cs[CSN_TAU + 2] = dac(cp, tau1), dac(cp, tau2), dac(cp, tau3)
        cs[CSN_ALPHA] = alpha
        cs[CS_PHASE] = phase
    return (
        cs[CSN_TAU],
        cs[CSN_TAU + 1],
        cs[CSN_TAU + 2],
        cs[CSN_ALPHA],
        cs[CS_PHASE],
        cs[CSN_QS],
        cs[CSN_QS + 1],
        cs[CSN_QS + 2],
        cs[CSN_WS],
        cs[CSN_WS + 1],
        cs[CSN_WS + 2],
        cs[CSN_FS],
    )


__all__ = ["CS_TOTAL", "SN_SIZE", "sense_and_control"]
