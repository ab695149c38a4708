"""The PHANToM 1.0A: kinematics and the nonlinear dynamics of eq. (1).

Closed form of Cavusoglu, Feygin & Tendick (Presence 11(6), 2002) with the masses and lengths of
the paper's Table 1 (docs/model.md §1).

World frame (used by every part of haptic-lab: model, presets, CSV, scene)
---------------------------------------------------------------------------
Origin at the shoulder, the point where joint axes 1 (base yaw) and 2 (elevation) meet; z up
(gravity along -z); x forward, from the base towards the user; y to the user's left
(right-handed). Metres, radians, newtons, seconds. It is Cavusoglu's frame rotated and shifted
once: ``(x, y, z)_world = (z_c + l1, x_c, y_c - l2)``.

Joint angles: q1 = base yaw about z; q2 = elevation of the proximal link l1 (0 = horizontal,
positive up); q3 = ABSOLUTE angle of the distal link l2 from the downward vertical (the
parallelogram makes it absolute). At q = 0 the stylus tip is at (l1, 0, -l2).

    x = cos q1 (l1 cos q2 + l2 sin q3)
    y = sin q1 (l1 cos q2 + l2 sin q3)
    z = l1 sin q2 - l2 cos q3

Inertias
--------
Table 1 gives none; Cavusoglu published them only for the PHANToM 1.5. They are ESTIMATES here:
links a (distal, length l2) and c (coupler, length l1) are thin rods, I = m l^2 / 12 about the
transverse axes (this reproduces Cavusoglu's 1.5 values exactly) and his 1.5 ratio for the axial
one; bodies be and df are his 1.5 inertias scaled by the mass ratio m(1.0A)/m(1.5), and the base
by the ratio of total moving mass.

Hot-loop kernels (``fk``, ``jacobian9``, ``mass4``, ...) take a packed parameter vector ``dp``
(see :func:`DeviceParams.pack`) and scalars, and return tuples: they compile with numba and
allocate nothing. :class:`Phantom` wraps them in numpy for notebooks and tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .checks import vec3
from .jit import njit

# ----------------------------------------------------------------------------- parameters

# Cavusoglu's PHANToM 1.5 figures used for the estimates (kg, kg m^2).
_P15 = dict(
    m_a=0.0202,
    m_c=0.0249,
    m_be=0.2359,
    m_df=0.1906,
    I_axx=0.4864e-4,
    I_ayy=0.001843e-4,
    I_cxx=0.959e-4,
    I_czz=0.0051e-4,
    I_bexx=11.09e-4,
    I_beyy=10.06e-4,
    I_bezz=0.591e-4,
    I_dfxx=7.11e-4,
    I_dfyy=0.629e-4,
    I_dfzz=6.246e-4,
    I_baseyy=11.87e-4,
)

# Index of each packed device parameter in ``dp``.
DP_L1, DP_L2, DP_A0, DP_A2, DP_A3, DP_K, DP_M22, DP_M33, DP_G2, DP_G3 = range(10)
DP_B0 = 10  # 10, 11, 12: viscous friction per joint
DP_FC = 13  # 13, 14, 15: Coulomb friction per joint
DP_VEPS = 16
DP_QLO = 17  # 17, 18, 19
DP_QHI = 20  # 20, 21, 22
DP_KSTOP, DP_BSTOP, DP_TAUMAX = 23, 24, 25
DP_SIZE = 26


def _check_positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = value >= 0 if allow_zero else value > 0
    if not (ok and math.isfinite(value)):
        rng = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} = {value!r} is not allowed: it must be finite and {rng}")


@dataclass
class DeviceParams:
    """PHANToM 1.0A parameters (Table 1 of the paper; Cavusoglu's names in brackets).

    Attributes:
        m_a: distal link a mass [kg].
        m_c: coupler link c mass [kg].
        m_be: elevation body be mass [kg].
        m_dr: body df mass [kg] (the paper's m_dr is Cavusoglu's m_df).
        l1: proximal link length [m].
        l2: distal link length [m].
        l3: crank length [m].
        l4: distance of body be's centre of mass BEHIND the shoulder axis [m]
            (Cavusoglu's l5 = -l4).
        l5: distance of body df's centre of mass [m] (Cavusoglu's l6).
        g: gravity [m/s^2].
        B0: viscous joint friction, diagonal of B0 [N m s/rad].
        coulomb: Coulomb joint friction [N m] (0 = off), smoothed by tanh(qd / coulomb_vel).
        coulomb_vel: smoothing speed of the Coulomb term [rad/s].
        q_lower: lower joint limits [rad].
        q_upper: upper joint limits [rad].
        stop_stiffness: hard-stop spring beyond a limit [N m/rad].
        stop_damping: hard-stop damper while beyond a limit [N m s/rad].
        tau_max: actuator saturation per joint [N m].
        inertia_scale: multiplies every estimated inertia [-] (1 = the estimate).
    """

    m_a: float = 17.5e-3
    m_c: float = 10.4e-3
    m_be: float = 0.2214
    m_dr: float = 0.1106
    l1: float = 0.1397
    l2: float = 0.1397
    l3: float = 0.0325
    l4: float = 0.0368
    l5: float = 0.0527
    g: float = 9.81
    B0: tuple[float, float, float] = (5e-4, 5e-4, 5e-4)
    coulomb: tuple[float, float, float] = (0.0, 0.0, 0.0)
    coulomb_vel: float = 0.01
    q_lower: tuple[float, float, float] = (-1.05, -0.45, -0.35)
    q_upper: tuple[float, float, float] = (1.05, 1.20, 1.45)
    stop_stiffness: float = 20.0
    stop_damping: float = 0.05
    tau_max: float = 2.0
    inertia_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in (
            "m_a",
            "m_c",
            "m_be",
            "m_dr",
            "l1",
            "l2",
            "l3",
            "g",
            "coulomb_vel",
            "tau_max",
            "inertia_scale",
        ):
            _check_positive(name, float(getattr(self, name)))
        for name in ("l4", "l5", "stop_stiffness", "stop_damping"):
            _check_positive(name, float(getattr(self, name)), allow_zero=True)
        for name in ("B0", "coulomb"):
            for i, v in enumerate(getattr(self, name)):
                _check_positive(f"{name}[{i}]", v, allow_zero=True)
        for name in ("B0", "coulomb", "q_lower", "q_upper"):
            if len(getattr(self, name)) != 3:
                raise ValueError(
                    f"{name} = {getattr(self, name)!r}: it needs 3 values, one a joint"
                )
        self.B0, self.coulomb = vec3(self.B0), vec3(self.coulomb)
        self.q_lower, self.q_upper = vec3(self.q_lower), vec3(self.q_upper)
        for i in range(3):
            lo, hi = self.q_lower[i], self.q_upper[i]
            if not (-math.pi <= lo < hi <= math.pi):
                raise ValueError(
                    f"q_lower[{i}] = {lo!r}, q_upper[{i}] = {hi!r} (joint limits of q{i + 1}) "
                    "are not allowed: they must satisfy -pi <= q_lower < q_upper <= pi [rad]"
                )

    def inertias(self) -> dict[str, float]:
        """The estimated inertias [kg m^2] (see the module docstring for how)."""
        s = self.inertia_scale
        rod_a = self.m_a * self.l2**2 / 12.0
        rod_c = self.m_c * self.l1**2 / 12.0
        r_be = self.m_be / _P15["m_be"]
        r_df = self.m_dr / _P15["m_df"]
        r_tot = (self.m_a + self.m_c + self.m_be + self.m_dr) / (
            _P15["m_a"] + _P15["m_c"] + _P15["m_be"] + _P15["m_df"]
        )
        return {
            "I_axx": s * rod_a,
            "I_azz": s * rod_a,
            "I_ayy": s * rod_a * _P15["I_ayy"] / _P15["I_axx"],
            "I_cxx": s * rod_c,
            "I_cyy": s * rod_c,
            "I_czz": s * rod_c * _P15["I_czz"] / _P15["I_cxx"],
            "I_bexx": s * _P15["I_bexx"] * r_be,
            "I_beyy": s * _P15["I_beyy"] * r_be,
            "I_bezz": s * _P15["I_bezz"] * r_be,
            "I_dfxx": s * _P15["I_dfxx"] * r_df,
            "I_dfyy": s * _P15["I_dfyy"] * r_df,
            "I_dfzz": s * _P15["I_dfzz"] * r_df,
            "I_baseyy": s * _P15["I_baseyy"] * r_tot,
        }

    def pack(self) -> np.ndarray:
        """Packed vector ``dp`` for the kernels: the constant coefficients of M, G and friction."""
        I = self.inertias()
        m_a, m_c, m_be, m_df = self.m_a, self.m_c, self.m_be, self.m_dr
        l1, l2, l3 = self.l1, self.l2, self.l3
        l5c, l6c = -self.l4, self.l5  # Cavusoglu's l5 (negative) and l6
        dp = np.zeros(DP_SIZE)
        dp[DP_L1], dp[DP_L2] = l1, l2
        dp[DP_A0] = (
            4 * I["I_ayy"]
            + 4 * I["I_azz"]
            + 8 * I["I_baseyy"]
            + 4 * I["I_beyy"]
            + 4 * I["I_bezz"]
            + 4 * I["I_cyy"]
            + 4 * I["I_czz"]
            + 4 * I["I_dfyy"]
            + 4 * I["I_dfzz"]
            + 4 * l1**2 * m_a
            + l2**2 * m_a
            + l1**2 * m_c
            + 4 * l3**2 * m_c
        ) / 8.0
        dp[DP_A2] = (
            4 * I["I_beyy"]
            - 4 * I["I_bezz"]
            + 4 * I["I_cyy"]
            - 4 * I["I_czz"]
            + l1**2 * (4 * m_a + m_c)
        ) / 8.0
        dp[DP_A3] = (
            4 * I["I_ayy"]
            - 4 * I["I_azz"]
            + 4 * I["I_dfyy"]
            - 4 * I["I_dfzz"]
            - l2**2 * m_a
            - 4 * l3**2 * m_c
        ) / 8.0
        dp[DP_K] = l1 * (l2 * m_a + l3 * m_c)
        dp[DP_M22] = (4 * (I["I_bexx"] + I["I_cxx"] + l1**2 * m_a) + l1**2 * m_c) / 4.0
        dp[DP_M33] = (4 * I["I_axx"] + 4 * I["I_dfxx"] + l2**2 * m_a + 4 * l3**2 * m_c) / 4.0
        dp[DP_G2] = 0.5 * self.g * (2 * l1 * m_a + 2 * l5c * m_be + l1 * m_c)
        dp[DP_G3] = 0.5 * self.g * (l2 * m_a + 2 * l3 * m_c - 2 * l6c * m_df)
        dp[DP_B0 : DP_B0 + 3] = self.B0
        dp[DP_FC : DP_FC + 3] = self.coulomb
        dp[DP_VEPS] = self.coulomb_vel
        dp[DP_QLO : DP_QLO + 3] = self.q_lower
        dp[DP_QHI : DP_QHI + 3] = self.q_upper
        dp[DP_KSTOP], dp[DP_BSTOP], dp[DP_TAUMAX] = (
            self.stop_stiffness,
            self.stop_damping,
            self.tau_max,
        )
        return dp


# ----------------------------------------------------------------------------- kernels


@njit(from_python=True)
def trig(q1, q2, q3):
    """(cos q1, sin q1, cos q2, sin q2, cos q3, sin q3): computed once, shared by the kernels."""
    return math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2), math.cos(q3), math.sin(q3)


@njit
def fk_t(dp, T):
    """Forward kinematics x(q) of the stylus tip in the world frame [m], from ``trig(q)``."""
    c1, s1, c2, s2, c3, s3 = T
    l1, l2 = dp[DP_L1], dp[DP_L2]
    r = l1 * c2 + l2 * s3
    return r * c1, r * s1, l1 * s2 - l2 * c3


@njit(from_python=True)
def fk(dp, q1, q2, q3):
    """Forward kinematics x(q) of the stylus tip in the world frame [m]."""
    return fk_t(dp, trig(q1, q2, q3))


@njit
def jacobian9_t(dp, T):
    """Analytic Jacobian J(q) = dx/dq, row-major 9-tuple (the paper's script-J of eq. 1)."""
    c1, s1, c2, s2, c3, s3 = T
    l1, l2 = dp[DP_L1], dp[DP_L2]
    r = l1 * c2 + l2 * s3
    return (
        -r * s1,
        -l1 * s2 * c1,
        l2 * c3 * c1,
        r * c1,
        -l1 * s2 * s1,
        l2 * c3 * s1,
        0.0,
        l1 * c2,
        l2 * s3,
    )


@njit(from_python=True)
def jacobian9(dp, q1, q2, q3):
    """Analytic Jacobian J(q) = dx/dq, row-major 9-tuple."""
    return jacobian9_t(dp, trig(q1, q2, q3))


@njit
def tip_velocity(J, w1, w2, w3):
    """xdot = J qd for a row-major 9-tuple J."""
    return (
        J[0] * w1 + J[1] * w2 + J[2] * w3,
        J[3] * w1 + J[4] * w2 + J[5] * w3,
        J[6] * w1 + J[7] * w2 + J[8] * w3,
    )


@njit
def jdot_qdot_t(dp, T, w1, w2, w3):
    """J'(q, qd) qd: the tip acceleration at zero joint acceleration [m/s^2]."""
    c1, s1, c2, s2, c3, s3 = T
    l1, l2 = dp[DP_L1], dp[DP_L2]
    r = l1 * c2 + l2 * s3
    rd = -l1 * s2 * w2 + l2 * c3 * w3
    rdd = -l1 * c2 * w2 * w2 - l2 * s3 * w3 * w3
    ax = rdd * c1 - 2.0 * rd * s1 * w1 - r * c1 * w1 * w1
    ay = rdd * s1 + 2.0 * rd * c1 * w1 - r * s1 * w1 * w1
    az = -l1 * s2 * w2 * w2 + l2 * c3 * w3 * w3
    return ax, ay, az


@njit(from_python=True)
def jdot_qdot(dp, q1, q2, q3, w1, w2, w3):
    """J'(q, qd) qd [m/s^2]."""
    return jdot_qdot_t(dp, trig(q1, q2, q3), w1, w2, w3)


@njit
def mass4_t(dp, T):
    """Inertia matrix M(q) of eq. (1): (M11, M22, M23, M33); M12 = M13 = 0, M32 = M23."""
    _, _, c2, s2, c3, s3 = T
    m11 = (
        dp[DP_A0]
        + dp[DP_A2] * (c2 * c2 - s2 * s2)
        + dp[DP_A3] * (c3 * c3 - s3 * s3)
        + dp[DP_K] * c2 * s3
    )
    m23 = -0.5 * dp[DP_K] * (s2 * c3 - c2 * s3)  # sin(q2 - q3)
    return m11, dp[DP_M22], m23, dp[DP_M33]


@njit(from_python=True)
def mass4(dp, q2, q3):
    """Inertia matrix M(q) of eq. (1): (M11, M22, M23, M33)."""
    return mass4_t(dp, trig(0.0, q2, q3))


@njit(from_python=True)
def christoffel_terms(dp, T):
    """(dM11/dq2, dM11/dq3, K/2 cos(q2 - q3)): every Christoffel symbol of M is one of them."""
    _, _, c2, s2, c3, s3 = T
    K = dp[DP_K]
    return (
        -4.0 * dp[DP_A2] * s2 * c2 - K * s2 * s3,
        -4.0 * dp[DP_A3] * s3 * c3 + K * c2 * c3,
        0.5 * K * (c2 * c3 + s2 * s3),
    )


@njit
def coriolis_qd_t(dp, T, w1, w2, w3):
    """C(q, qd) qd of eq. (1), C from the Christoffel symbols of M (C32 = -K/2 cos(q2-q3) qd2)."""
    a2, a3, p = christoffel_terms(dp, T)
    return (
        a2 * w1 * w2 + a3 * w1 * w3,
        -0.5 * a2 * w1 * w1 + p * w3 * w3,
        -0.5 * a3 * w1 * w1 - p * w2 * w2,
    )


@njit
def gravity3_t(dp, T):
    """Gravity torque G(q) of eq. (1) [N m]: the gradient of the potential energy."""
    return 0.0, dp[DP_G2] * T[2], dp[DP_G3] * T[5]


@njit(from_python=True)
def gravity3(dp, q2, q3):
    """Gravity torque G(q) of eq. (1) [N m]."""
    return 0.0, dp[DP_G2] * math.cos(q2), dp[DP_G3] * math.sin(q3)


@njit(from_python=True)
def passive_torque(dp, q1, q2, q3, w1, w2, w3):
    """Joint friction -B0 qd - Fc tanh(qd/v) plus the hard stops at the joint limits [N m]."""
    veps = dp[DP_VEPS]
    ks, bs = dp[DP_KSTOP], dp[DP_BSTOP]
    out1 = -dp[DP_B0] * w1
    out2 = -dp[DP_B0 + 1] * w2
    out3 = -dp[DP_B0 + 2] * w3
    if dp[DP_FC] != 0.0 or dp[DP_FC + 1] != 0.0 or dp[DP_FC + 2] != 0.0:
        out1 -= dp[DP_FC] * math.tanh(w1 / veps)
        out2 -= dp[DP_FC + 1] * math.tanh(w2 / veps)
        out3 -= dp[DP_FC + 2] * math.tanh(w3 / veps)
    return (
        out1 + _stop(q1, w1, dp[DP_QLO], dp[DP_QHI], ks, bs),
        out2 + _stop(q2, w2, dp[DP_QLO + 1], dp[DP_QHI + 1], ks, bs),
        out3 + _stop(q3, w3, dp[DP_QLO + 2], dp[DP_QHI + 2], ks, bs),
    )


@njit
def _stop(q, w, lo, hi, ks, bs):
    """Hard stop of one joint: a spring beyond the limit, a damper while moving further out."""
    if q > hi:
        return -ks * (q - hi) - bs * max(w, 0.0)
    if q < lo:
        return -ks * (q - lo) - bs * min(w, 0.0)
    return 0.0


@njit(from_python=True)
def potential(dp, q2, q3):
    """Gravity potential energy U(q) [J], zero at q2 = 0, q3 = pi/2."""
    return dp[DP_G2] * math.sin(q2) - dp[DP_G3] * math.cos(q3)


# ----------------------------------------------------------------------------- numpy API

URDF_JOINTS = ("yaw", "shoulder", "elbow")


@dataclass
class Phantom:
    """The PHANToM 1.0A of Table 1, with numpy in and out (eq. 1).

    >>> dev = Phantom()
    >>> dev.forward_kinematics([0, 0, 0])   # (l1, 0, -l2)
    """

    params: DeviceParams = field(default_factory=DeviceParams)

    def __post_init__(self) -> None:
        self.dp = self.params.pack()

    # kinematics
    def forward_kinematics(self, q) -> np.ndarray:
        """Stylus tip x(q) in the world frame [m], shape (3,)."""
        q = np.asarray(q, float)
        return np.array(fk(self.dp, q[0], q[1], q[2]))

    def jacobian(self, q) -> np.ndarray:
        """J(q) = dx/dq, shape (3, 3)."""
        q = np.asarray(q, float)
        return np.array(jacobian9(self.dp, q[0], q[1], q[2])).reshape(3, 3)

    def jacobian_dot_qdot(self, q, qd) -> np.ndarray:
        """J'(q, qd) qd [m/s^2], shape (3,)."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        return np.array(jdot_qdot(self.dp, q[0], q[1], q[2], qd[0], qd[1], qd[2]))

    def inverse_kinematics(self, x) -> np.ndarray:
        """Joint angles that put the tip at x (elbow-up branch), for setting initial states only.

        Raises ValueError when x is out of reach or the solution breaks a joint limit.
        """
        x = np.asarray(x, float)
        l1, l2 = self.params.l1, self.params.l2
        q1 = math.atan2(x[1], x[0])
        r = math.hypot(x[0], x[1])
        z = x[2]
        d = math.hypot(r, z)
        if not (abs(l1 - l2) < d < l1 + l2):
            raise ValueError(
                f"target x = {x.tolist()} is {d:.4f} m from the shoulder: reachable points lie "
                f"strictly between {abs(l1 - l2):.4f} and {l1 + l2:.4f} m"
            )
        psi = math.atan2(z, r)
        beta = math.acos(max(-1.0, min(1.0, (l1 * l1 + d * d - l2 * l2) / (2 * l1 * d))))
        q2 = psi + beta
        ex, ez = l1 * math.cos(q2), l1 * math.sin(q2)
        q3 = math.atan2(r - ex, -(z - ez))
        q = np.array([q1, q2, q3])
        self.check_in_limits(q, "inverse_kinematics(x)")
        return q

    def check_in_limits(self, q, name: str = "q") -> None:
        """Raise ValueError when q lies outside the joint limits."""
        lo, hi = self.joint_limits
        q = np.asarray(q, float)
        for i in range(3):
            if not (lo[i] <= q[i] <= hi[i]):
                raise ValueError(
                    f"{name}[{i}] = {q[i]:.4f} rad is outside the joint limits of q{i + 1}: "
                    f"allowed [{lo[i]:.4f}, {hi[i]:.4f}] rad"
                )

    # dynamics
    def mass_matrix(self, q) -> np.ndarray:
        """M(q), symmetric positive definite, shape (3, 3)."""
        q = np.asarray(q, float)
        m11, m22, m23, m33 = mass4(self.dp, q[1], q[2])
        return np.array([[m11, 0.0, 0.0], [0.0, m22, m23], [0.0, m23, m33]])

    def coriolis(self, q, qd) -> np.ndarray:
        """C(q, qd) from the Christoffel symbols of M, shape (3, 3); C @ qd is the torque."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        a2, a3, p = christoffel_terms(self.dp, trig(q[0], q[1], q[2]))
        w1, w2, w3 = qd
        return np.array(
            [
                [0.5 * (a2 * w2 + a3 * w3), 0.5 * a2 * w1, 0.5 * a3 * w1],
                [-0.5 * a2 * w1, 0.0, p * w3],
                [-0.5 * a3 * w1, -p * w2, 0.0],
            ]
        )

    def gravity(self, q) -> np.ndarray:
        """G(q) [N m], the gradient of :meth:`potential_energy`."""
        q = np.asarray(q, float)
        return np.array(gravity3(self.dp, q[1], q[2]))

    def potential_energy(self, q) -> float:
        """Gravity potential U(q) [J]."""
        q = np.asarray(q, float)
        return float(potential(self.dp, q[1], q[2]))

    def kinetic_energy(self, q, qd) -> float:
        """1/2 qd^T M(q) qd [J]."""
        qd = np.asarray(qd, float)
        return float(0.5 * qd @ self.mass_matrix(q) @ qd)

    def friction(self, q, qd) -> np.ndarray:
        """Passive joint torque: viscous B0, optional Coulomb, and the joint-limit hard stops."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        return np.array(passive_torque(self.dp, q[0], q[1], q[2], qd[0], qd[1], qd[2]))

    def forward_dynamics(self, q, qd, tau, passive: bool = True) -> np.ndarray:
        """qdd from eq. (1) without contact: M qdd = tau - C qd - G (+ friction and stops)."""
        q, qd, tau = (np.asarray(v, float) for v in (q, qd, tau))
        rhs = tau - self.coriolis(q, qd) @ qd - self.gravity(q)
        if passive:
            rhs = rhs + self.friction(q, qd)
        return np.linalg.solve(self.mass_matrix(q), rhs)

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) joint limits [rad], each shape (3,)."""
        return np.array(self.params.q_lower), np.array(self.params.q_upper)

    def urdf_joint_values(self, q) -> dict[str, float]:
        """URDF joint values that pose ``assets/phantom.urdf`` at q.

        The URDF chain is yaw (q1) -> shoulder (q2) -> elbow, whose value is the RELATIVE angle
        q3 - q2 - pi/2 of the distal link (the model's q3 is absolute).
        """
        q = np.asarray(q, float)
        return {
            "yaw": float(q[0]),
            "shoulder": float(q[1]),
            "elbow": float(q[2] - q[1] - math.pi / 2),
        }
