"""Time base generator: the time-varying feedback gain alpha(t) of eqs. (28)-(31).

Parra-Vega's quintic TBG (docs/model.md §3): xi(t) = 10 s^3 - 15 s^4 + 6 s^5, s = (t - t0)/t_b,
xi = 1 after t_b, xi' bell-shaped and zero at both ends. With

    alpha(t) = alpha0 xi' / ((1 - xi) + delta)                       (29)

the solution of z' = -alpha(t) z (eq. 28, sign corrected) is

    z(t) = z(t0) [((1 - xi) + delta) / (1 + delta)]^alpha0           (30, normalised)

so z(t0 + t_b) = z(t0) (delta / (1 + delta))^alpha0 (eq. 31). After t_b the gain is the constant
``alpha_after`` (eq. 29 alone would give alpha = 0 there), reached smoothly over 0.2 t_b.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .checks import in_range
from .jit import njit


@dataclass
class TBGParams:
    """Time base generator parameters.

    Attributes:
        t_b: convergence time [s] (> 0), counted from the TBG's start t0.
        alpha0: gain exponent alpha0 = 1 + epsilon [-], epsilon > 0 (the paper's condition;
            it takes 0 < epsilon << 1): alpha0 <= 1 is refused.
        delta: offset 0 < delta << 1 [-] that keeps alpha(t) well posed.
        alpha_after: constant gain used from t0 + t_b on (blended in over 0.2 t_b) [1/s].
    """

    t_b: float = 1.0
    alpha0: float = 1.01
    delta: float = 0.01
    alpha_after: float = 20.0

    def __post_init__(self) -> None:
        in_range("t_b", self.t_b, 1e-3, 100.0, unit="s")
        if not (
            isinstance(self.alpha0, (int, float))
            and not isinstance(self.alpha0, bool)
            and 1.0 < self.alpha0 <= 100.0
        ):
            raise ValueError(
                f"alpha0 = {self.alpha0!r} is not allowed: the TBG needs alpha0 = 1 + epsilon "
                "with epsilon > 0 (the paper's condition), i.e. alpha0 in (1, 100]; the paper "
                "takes 0 < epsilon << 1, e.g. 1.01"
            )
        in_range("delta", self.delta, 1e-9, 10.0)
        in_range("alpha_after", self.alpha_after, 0.0, 1e4, unit="1/s")

    def prediction(self, z0: float) -> float:
        """|z(t0 + t_b)| predicted by eq. (31) with the 1 + delta normalisation."""
        return abs(z0) * (self.delta / (1.0 + self.delta)) ** self.alpha0

    def solution(self, t, z0: float = 1.0, t0: float = 0.0) -> np.ndarray:
        """z(t) of eq. (30) up to t0 + t_b (then held; alpha_after takes over in closed loop)."""
        t = np.asarray(t, float)
        xi = np.array([xi_quintic(tt, t0, self.t_b)[0] for tt in np.ravel(t)]).reshape(t.shape)
        return z0 * ((1.0 - xi + self.delta) / (1.0 + self.delta)) ** self.alpha0


@njit(from_python=True)
def xi_quintic(t, t0, t_b):
    """The TBG xi(t) and its bell-shaped derivative xi'(t) (the user-provided TBG of eq. 29)."""
    s = (t - t0) / t_b
    if s <= 0.0:
        return 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0
    s2 = s * s
    xi = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
    dxi = 30.0 * s2 * (1.0 - 2.0 * s + s2) / t_b
    return xi, dxi


RAMP = 0.2  # alpha_after is reached over RAMP * t_b after t0 + t_b


@njit(from_python=True)
def alpha_tbg(t, t0, t_b, alpha0, delta, alpha_after):
    """alpha(t) = alpha0 xi'/((1 - xi) + delta) (eq. 29) up to t0 + t_b; then alpha_after,
    blended in by the same quintic over RAMP t_b (eq. 29 ends at alpha = 0: a step to
    alpha_after would kick the force channel)."""
    if t - t0 >= t_b:
        return alpha_after * xi_quintic(t, t0 + t_b, RAMP * t_b)[0]
    xi, dxi = xi_quintic(t, t0, t_b)
    return alpha0 * dxi / ((1.0 - xi) + delta)
