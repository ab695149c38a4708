"""Impedance control (Hogan), a baseline beside the paper's TBG law.

Source: N. Hogan, "Impedance control: an approach to manipulation, Parts I-III", ASME J. Dyn.
Sys., Meas., Control 107(1):1-24, 1985 (the target impedance at the end point, Part I §4 and
the "simple impedance controller" of Part II); B. Siciliano, L. Sciavicco, L. Villani,
G. Oriolo, *Robotics: Modelling, Planning and Control*, Springer 2009, §9.3 (compliance and
impedance control, the static f = K dx).

The tip is given a target stiffness K and damping D about a rest point X_0; no switching, the
same law in free motion and in contact (Hogan's point). The force reference enters through a
penetration offset of the rest point along the surface normal n_d at X_d (unit, outward):

    X_0 = X_d - n_d f_d / K
    F   = K (X_0 - X) + D (Xdot_d - Xdot)
    tau = J_hat^T F + G_hat(q)

with J_hat the controller's estimated Jacobian and G_hat(q) the gravity of the device model
(eq. 1) the controller knows (Hogan's controller shapes the impedance of the device after its
gravity is compensated). At rest on a rigid surface through X_d (X = X_d, Xdot = 0) the tip
pushes with K n_d . (X - X_0) = f_d into it: the static f = K dx, dx the depth of the rest point
below the tip. This is the stiffness-and-damping form: no inertia shaping, so no force sensor
is read. Torques saturate at the device's tau_max (the dispatcher does it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .checks import in_range
from .device import gravity3_t
from .jit import njit

IM_K, IM_D = 0, 1
IM_SIZE = 2


@dataclass
class ImpedanceParams:
    """Target impedance of the Hogan law (``controller.law = "impedance"``).

    Attributes:
        K: target stiffness at the tip, the same on every axis [N/m] (> 0).
        D: target damping at the tip [N s/m] (>= 0).
    """

    K: float = 1000.0
    D: float = 10.0

    def __post_init__(self) -> None:
        in_range("K", self.K, 0.0, 1e5, lo_open=True, unit="N/m")
        in_range("D", self.D, 0.0, 1e4, unit="N s/m")

    def pack(self) -> np.ndarray:
        g = np.zeros(IM_SIZE)
        g[IM_K], g[IM_D] = self.K, self.D
        return g


@njit
def rest_point(g, xd, yd, zd, fd, nx, ny, nz):
    """X_0 = X_d - n_d f_d / K: the rest point, f_d / K below the surface at X_d."""
    s = fd / g[IM_K]
    return xd - s * nx, yd - s * ny, zd - s * nz


@njit
def impedance_torque(g, dph, T, J, meas, ref, nx, ny, nz):
    """tau = J_hat^T [K (X_0 - X) + D (Xdot_d - Xdot)] + G_hat(q) (module docstring).

    ``meas``, ``ref`` as for :func:`~haptic_model.controllers.control_step`, ``T`` trig(q)
    of the measured joint angles; ``n`` is the unit outward normal at X_d, ``J`` the
    estimated Jacobian (row-major 3x3).
    """
    x, y, z, vx, vy, vz = meas[6], meas[7], meas[8], meas[9], meas[10], meas[11]
    xd, yd, zd, vxd, vyd, vzd, fd = ref
    x0, y0, z0 = rest_point(g, xd, yd, zd, fd, nx, ny, nz)
    k, d = g[IM_K], g[IM_D]
    fx = k * (x0 - x) + d * (vxd - vx)
    fy = k * (y0 - y) + d * (vyd - vy)
    fz = k * (z0 - z) + d * (vzd - vz)
    _, g2, g3 = gravity3_t(dph, T)
    return (
        J[0] * fx + J[3] * fy + J[6] * fz,
        J[1] * fx + J[4] * fy + J[7] * fz + g2,
        J[2] * fx + J[5] * fy + J[8] * fz + g3,
    )


__all__ = ["IM_SIZE", "ImpedanceParams", "impedance_torque", "rest_point"]
