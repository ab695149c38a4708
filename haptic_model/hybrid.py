"""Hybrid force/position control (Raibert and Craig), a baseline beside the paper's TBG law.

Sources: M. H. Raibert and J. J. Craig, "Hybrid position/force control of manipulators",
ASME J. Dyn. Sys., Meas., Control 103(2):126-133, 1981; J. J. Craig, *Introduction to
Robotics: Mechanics and Control*, 3rd ed., Pearson 2005, §11.7 (the hybrid position/force
controller) and §10.8 (Cartesian control through the Jacobian transpose).

The constrained direction is selected by the surface normal at the sensed tip,
n = grad(phi(x)) / |grad(phi(x))| (outward), so the selection matrices of Raibert-Craig are

    S  = I - n n^T   (position-controlled: the tangent plane)
    S' = n n^T       (force-controlled: the normal)

and the Cartesian command, mapped to the joints by the transpose of the ESTIMATED Jacobian
J_hat (the same J_hat the TBG law uses), is

    F_p = S [K_p (X_d - X) + K_v (Xdot_d - Xdot)]                           (PD, tangent plane)
    e_F = f_d - f_s,   I_F = int e_F dt
    F_f = -n [f_d + k_pf e_F + k_if I_F] - k_vf n n^T Xdot                  (PI on force)
    tau = J_hat^T (F_p + F_f) + G_hat(q)

f_s is the force-sensor reading (the normal force the surface exerts on the stylus, along +n),
so pressing with f_d means applying -f_d n; ``k_vf`` is the active damping along the force
direction that Craig's hybrid controller carries in its force loop (it matters only while
the tip moves along n). The textbook form compensates gravity with the model, G_hat(q) =
G(q) of the device model (eq. 1) the controller knows; without it the PD would hold the stylus
off X_d by G / K_p in the tangent plane. In free motion (no contact) S = I: PD on all three
axes, I_F = 0. Entering contact resets I_F (the law's initial state), like the TBG law's force
integrals. Torques saturate at the device's tau_max (the dispatcher does it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .checks import in_range
from .device import gravity3_t
from .jit import njit

# packed gains (a slice of the controller's cp, see controllers.CP_HY)
HY_KP, HY_KV, HY_KPF, HY_KIF, HY_KVF = 0, 1, 2, 3, 4
HY_SIZE = 5


@dataclass
class HybridParams:
    """Gains of the Raibert-Craig hybrid law (``controller.law = "hybrid"``).

    Attributes:
        K_p: position stiffness in the position-controlled directions [N/m] (> 0).
        K_v: position damping in the position-controlled directions [N s/m] (>= 0).
        k_pf: proportional force gain on f_d - f_s [-] (>= 0; < 1 with a stiff contact).
        k_if: integral force gain on int (f_d - f_s) dt [1/s] (>= 0).
        k_vf: active damping along the force-controlled normal [N s/m] (>= 0).
    """

    K_p: float = 1000.0
    K_v: float = 10.0
    k_pf: float = 0.3
    k_if: float = 40.0
    k_vf: float = 5.0

    def __post_init__(self) -> None:
        in_range("K_p", self.K_p, 0.0, 1e5, lo_open=True, unit="N/m")
        in_range("K_v", self.K_v, 0.0, 1e4, unit="N s/m")
        in_range("k_pf", self.k_pf, 0.0, 10.0)
        in_range("k_if", self.k_if, 0.0, 1e4, unit="1/s")
        in_range("k_vf", self.k_vf, 0.0, 1e4, unit="N s/m")

    def pack(self) -> np.ndarray:
        g = np.zeros(HY_SIZE)
        g[HY_KP], g[HY_KV], g[HY_KPF], g[HY_KIF], g[HY_KVF] = (
            self.K_p,
            self.K_v,
            self.k_pf,
            self.k_if,
            self.k_vf,
        )
        return g


@njit
def hybrid_force(g, mode, i_f, meas, ref, f_s, nx, ny, nz):
    """The Cartesian command F_p + F_f of the hybrid law (module docstring) and dI_F/dt.

    ``meas`` and ``ref`` as for :func:`~haptic_model.controllers.control_step` (the tip x,
    xdot are meas[6:12]; X_d, Xdot_d, f_d the reference); ``mode`` 1 is contact
    (S = I - n n^T, force along n), 0 free motion (S = I, no force channel); n is the unit
    outward normal at the tip; ``i_f`` the force integral I_F.
    """
    x, y, z, vx, vy, vz = meas[6], meas[7], meas[8], meas[9], meas[10], meas[11]
    xd, yd, zd, vxd, vyd, vzd, fd = ref
    kp, kv = g[HY_KP], g[HY_KV]
    px = kp * (xd - x) + kv * (vxd - vx)
    py = kp * (yd - y) + kv * (vyd - vy)
    pz = kp * (zd - z) + kv * (vzd - vz)
    if mode == 0.0:
        return px, py, pz, 0.0
    pn = px * nx + py * ny + pz * nz  # S F: drop the normal part of the PD
    px, py, pz = px - pn * nx, py - pn * ny, pz - pn * nz
    e_f = fd - f_s
    push = fd + g[HY_KPF] * e_f + g[HY_KIF] * i_f + g[HY_KVF] * (vx * nx + vy * ny + vz * nz)
    return px - push * nx, py - push * ny, pz - push * nz, e_f


@njit
def hybrid_torque(g, dph, mode, i_f, T, J, meas, ref, f_s, nx, ny, nz):
    """tau = J_hat^T (F_p + F_f) + G_hat(q) of the hybrid law; returns (tau1..3, dI_F/dt).

    ``T`` is trig(q) of the measured joint angles, ``J`` the estimated Jacobian J_hat
    (row-major 3x3), ``dph`` its device model.
    """
    fx, fy, fz, di = hybrid_force(g, mode, i_f, meas, ref, f_s, nx, ny, nz)
    _, g2, g3 = gravity3_t(dph, T)
    return (
        J[0] * fx + J[3] * fy + J[6] * fz,
        J[1] * fx + J[4] * fy + J[7] * fz + g2,
        J[2] * fx + J[5] * fy + J[8] * fz + g3,
        di,
    )


__all__ = ["HY_SIZE", "HybridParams", "hybrid_force", "hybrid_torque"]
