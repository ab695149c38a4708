"""Desired trajectories X_d(t), Xd_d(t) and f_d(t) for the remote station.

* ``paper``: the simulation section's set, x = h + r cos(w t), y = k + r sin(w t),
  z = z1 + z2 sin(w2 t), f_d = f1 + f2 sin(w3 t), every constant a parameter;
* ``waypoints``: rows (t, x, y, z, f) joined by the quintic TBG shape xi of eq. (29), so a
  two-row table is a point-to-point motion that arrives in finite time;
* ``replay``: a recorded CSV (columns t, x_d, y_d, z_d, f_d, or a run's t, x, y, z, f_r),
  linearly interpolated (velocity: the slope of each segment);
* ``external``: the reference is written live by the caller (the lab's guide handle), or by the
  local station of the guided configuration.

With ``on_surface`` the desired point is projected onto the remote surface every step (Newton
steps along grad phi), so a path given in x, y follows the shape of a curved object.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .checks import one_of, vec3
from .jit import njit
from .smoothing import DEFAULT_CUTOFF, smooth_recording
from .tbg import xi_quintic

KINDS = {"paper": 0, "waypoints": 1, "replay": 2, "external": 3}

TP_KIND, TP_H, TP_K, TP_R, TP_Z1, TP_Z2 = 0, 1, 2, 3, 4, 5
TP_W, TP_W2, TP_W3, TP_F1, TP_F2, TP_ONS, TP_LOOP = 6, 7, 8, 9, 10, 11, 12
TP_SIZE = 13

# columns of the packed table (waypoints and replay)
TB_T, TB_X, TB_Y, TB_Z, TB_F = range(5)
TB_VX, TB_VY, TB_VZ = 5, 6, 7  # a smoothed replay's velocity columns


#: upper bounds of |omega|, |omega2|, |omega3| [rad/s] and why (measured with the paper preset,
#: 3 s runs, dt = 1 ms; the cross-check with the control period is presets.check_rates)
OMEGA_MAX = {
    "omega": (
        50.0,
        "the arm cannot follow a faster circle: at 100 rad/s the paper's 5 cm "
        "circle saturates the motors (device.tau_max) 88 % of the time",
    ),
    "omega2": (
        200.0,
        "the arm cannot follow a faster z sinusoid: at 300 rad/s (z2 = 5 mm) "
        "the motors saturate 29 % of the time",
    ),
    "omega3": (
        600.0,
        "a period of the desired force must span at least 10 control steps of "
        "the 1 kHz loop (2 pi / 10 ms = 628 rad/s)",
    ),
}


@dataclass
class TrajectoryParams:
    """Desired motion and force of the remote station.

    Attributes:
        kind: "paper", "waypoints", "replay" or "external".
        h: circle centre x [m] (the paper's 0.3 is out of reach: docs/model.md §2).
        k: circle centre y [m].
        r: circle radius [m].
        z1: height of the path [m].
        z2: amplitude of the z sinusoid [m].
        omega: circle rate w [rad/s], |w| <= 50 (OMEGA_MAX).
        omega2: z sinusoid rate w2 [rad/s], |w2| <= 200.
        omega3: force sinusoid rate w3 [rad/s], |w3| <= 600.
        f1: mean desired contact force [N].
        f2: amplitude of the desired force sinusoid [N].
        waypoints: rows [t, x, y, z, f] ([s, m, m, m, N]), times increasing.
        replay: path of a CSV to replay (kind "replay").
        replay_cutoff: the replay's smoothing filter f_c [Hz] (haptic_model.smoothing: a
            critically damped low-pass, lag 2/(2 pi f_c), X_d and Xdot_d from its state);
            0 joins the samples by straight lines as recorded.
        loop: replay/waypoints start again after the last row.
        on_surface: project X_d onto the surface each step.
        initial_offset: start of the tip relative to X_d(0) [m] (projected onto the tangent
            plane when starting in contact).
        start_in_contact: start the tip on the surface (phi = 0) at rest.
    """

    kind: str = "paper"
    h: float = 0.16
    k: float = 0.0
    r: float = 0.05
    z1: float = -0.10
    z2: float = 0.0
    omega: float = math.pi / 4
    omega2: float = 10.0
    omega3: float = 5.0
    f1: float = 5.0
    f2: float = 1.1
    waypoints: list = field(default_factory=list)
    replay: str = ""
    replay_cutoff: float = DEFAULT_CUTOFF
    loop: bool = False
    on_surface: bool = False
    initial_offset: tuple[float, float, float] = (0.02, 0.0, 0.0)
    start_in_contact: bool = True

    def __post_init__(self) -> None:
        one_of("kind", self.kind, KINDS)
        for name in ("h", "k", "r", "z1", "z2", "omega", "omega2", "omega3", "f1", "f2"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"{name} = {v!r} is not allowed: it must be a finite number")
        for name, (top, why) in OMEGA_MAX.items():
            v = getattr(self, name)
            if abs(v) > top:
                raise ValueError(
                    f"{name} = {v!r} is not allowed: |{name}| must be <= {top:g} rad/s ({why})"
                )
        if self.r < 0:
            raise ValueError(f"r = {self.r!r} is not allowed: the radius must be >= 0 m")
        off = np.asarray(self.initial_offset, float)
        if off.shape != (3,) or not np.all(np.isfinite(off)) or np.linalg.norm(off) > 0.1:
            raise ValueError(
                f"initial_offset = {self.initial_offset!r} is not allowed: 3 finite numbers "
                "with norm <= 0.1 m"
            )
        self.initial_offset = vec3(off)
        if self.kind == "waypoints":
            w = np.asarray(self.waypoints, float)
            if w.ndim != 2 or w.shape[1] != 5 or w.shape[0] < 2:
                raise ValueError(
                    f"waypoints = {self.waypoints!r} is not allowed: it needs >= 2 rows "
                    "[t, x, y, z, f]"
                )
            if np.any(np.diff(w[:, 0]) <= 0) or not np.all(np.isfinite(w)):
                raise ValueError("waypoints: times must be finite and strictly increasing")
        if not (
            isinstance(self.replay_cutoff, (int, float)) and 0.0 <= self.replay_cutoff <= 100.0
        ):
            raise ValueError(
                f"replay_cutoff = {self.replay_cutoff!r} is not allowed: it must lie in "
                "[0, 100] Hz (0 = the recorded samples joined by straight lines)"
            )
        if self.kind == "replay" and not self.replay:
            raise ValueError("replay = '' is not allowed with kind = 'replay': give a CSV path")

    def external_home(self) -> np.ndarray:
        """Initial reference of kind "external" before anyone writes it: at rest at (h, k, z1),
        as (x_d, y_d, z_d, xdot_d, ydot_d, zdot_d, f_d)."""
        return np.array([self.h, self.k, self.z1, 0.0, 0.0, 0.0, 0.0])

    def pack(self, base_dir: Path | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(tp, table) for the kernel :func:`desired`."""
        tp = np.zeros(TP_SIZE)
        tp[TP_KIND] = KINDS[self.kind]
        tp[TP_H], tp[TP_K], tp[TP_R], tp[TP_Z1], tp[TP_Z2] = (
            self.h,
            self.k,
            self.r,
            self.z1,
            self.z2,
        )
        tp[TP_W], tp[TP_W2], tp[TP_W3], tp[TP_F1], tp[TP_F2] = (
            self.omega,
            self.omega2,
            self.omega3,
            self.f1,
            self.f2,
        )
        tp[TP_ONS] = float(self.on_surface)
        tp[TP_LOOP] = float(self.loop)
        table = np.zeros((2, 5))
        if self.kind == "waypoints":
            w = np.asarray(self.waypoints, float)
            table = w.copy()
        elif self.kind == "replay":
            table = load_replay_table(self.replay, base_dir)
            if self.replay_cutoff > 0.0:
                table = smooth_recording(table, self.replay_cutoff)
        return tp, np.ascontiguousarray(table)


#: largest replay CSV read [bytes]
MAX_REPLAY_BYTES = 64 * 1024 * 1024


def load_replay_table(path, base_dir: Path | None = None) -> np.ndarray:
    """Read a replay CSV into the packed table (t, x, y, z, f).

    Accepts the columns t, x_d, y_d, z_d, f_d, or a run's t, x, y, z, f_r.
    """
    p = Path(path)
    if not p.is_absolute() and base_dir is not None and not p.exists():
        p = Path(base_dir) / p
    if p.is_dir():
        raise ValueError(f"replay = {str(path)!r} is a folder: it must name a CSV file")
    if p.exists() and not p.is_file():
        raise ValueError(f"replay = {str(path)!r} is not a regular file: it must name a CSV")
    if not p.is_file():
        raise ValueError(f"replay = {str(path)!r}: no such file")
    size = p.stat().st_size
    if size > MAX_REPLAY_BYTES:
        raise ValueError(
            f"replay = {str(path)!r} is {size:,} bytes: at most "
            f"{MAX_REPLAY_BYTES:,} (MAX_REPLAY_BYTES, about a million rows)"
        )
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            cols = reader.fieldnames or []
            pick = None
            for names in (("t", "x_d", "y_d", "z_d", "f_d"), ("t", "x", "y", "z", "f_r")):
                if all(n in cols for n in names):
                    pick = names
                    break
            if pick is None:
                raise ValueError(
                    f"replay = {str(path)!r}: needs the columns t, x_d, y_d, z_d, f_d "
                    f"(or t, x, y, z, f_r); it has {cols[:12]}"
                )
            rows = []
            for line, r in enumerate(reader, start=2):
                try:
                    rows.append([float(r[n]) for n in pick])
                except (TypeError, ValueError):
                    raise ValueError(
                        f"replay = {str(path)!r} line {line}: a value of "
                        f"{', '.join(pick)} is not a number"
                    ) from None
    except UnicodeDecodeError:
        raise ValueError(
            f"replay = {str(path)!r} is not a UTF-8 text CSV (a binary file?)"
        ) from None
    except csv.Error as exc:
        raise ValueError(f"replay = {str(path)!r} is not a readable CSV: {exc}") from None
    data = np.asarray(rows, float)
    if len(data) < 2 or np.any(np.diff(data[:, 0]) <= 0):
        raise ValueError(f"replay = {str(path)!r}: needs >= 2 rows with increasing t")
    return data


@njit(from_python=True)
def desired(tp, table, ext, t):
    """X_d, Xd_d and f_d at time t: (xd, yd, zd, vxd, vyd, vzd, fd)."""
    kind = tp[TP_KIND]
    if kind == 0.0:
        h, k, r, w = tp[TP_H], tp[TP_K], tp[TP_R], tp[TP_W]
        z1, z2, w2, w3 = tp[TP_Z1], tp[TP_Z2], tp[TP_W2], tp[TP_W3]
        cw, sw = math.cos(w * t), math.sin(w * t)
        zd, vzd, fd = z1, 0.0, tp[TP_F1]
        if z2 != 0.0:  # the height's oscillation (skipped when flat: two fewer sines a step)
            zd += z2 * math.sin(w2 * t)
            vzd = z2 * w2 * math.cos(w2 * t)
        if tp[TP_F2] != 0.0:
            fd += tp[TP_F2] * math.sin(w3 * t)
        return h + r * cw, k + r * sw, zd, -r * w * sw, r * w * cw, vzd, fd
    if kind == 3.0:
        return ext[0], ext[1], ext[2], ext[3], ext[4], ext[5], ext[6]
    n = table.shape[0]
    t_first, t_last = table[0, TB_T], table[n - 1, TB_T]
    if tp[TP_LOOP] == 1.0 and t > t_last:
        span = t_last - t_first
        t = t_first + (t - t_first) % span
    if t <= t_first:
        i = 0
        s = 0.0
    elif t >= t_last:
        return (
            table[n - 1, TB_X],
            table[n - 1, TB_Y],
            table[n - 1, TB_Z],
            0.0,
            0.0,
            0.0,
            table[n - 1, TB_F],
        )
    else:
        lo, hi = 0, n - 1
        while hi - lo > 1:  # bisection for the segment holding t
            mid = (lo + hi) // 2
            if table[mid, TB_T] <= t:
                lo = mid
            else:
                hi = mid
        i = lo
        s = t - table[i, TB_T]
    T = table[i + 1, TB_T] - table[i, TB_T]
    if kind == 1.0:  # quintic TBG blend between waypoints
        xi, dxi = xi_quintic(s, 0.0, T)
    else:  # linear interpolation of the recording
        xi, dxi = s / T, 1.0 / T
    dx = table[i + 1, TB_X] - table[i, TB_X]
    dy = table[i + 1, TB_Y] - table[i, TB_Y]
    dz = table[i + 1, TB_Z] - table[i, TB_Z]
    df = table[i + 1, TB_F] - table[i, TB_F]
    if kind == 2.0 and table.shape[1] >= 8:  # a smoothed replay: Xdot_d from its filter
        return (
            table[i, TB_X] + dx * xi,
            table[i, TB_Y] + dy * xi,
            table[i, TB_Z] + dz * xi,
            table[i, TB_VX] + (table[i + 1, TB_VX] - table[i, TB_VX]) * xi,
            table[i, TB_VY] + (table[i + 1, TB_VY] - table[i, TB_VY]) * xi,
            table[i, TB_VZ] + (table[i + 1, TB_VZ] - table[i, TB_VZ]) * xi,
            table[i, TB_F] + df * xi,
        )
    return (
        table[i, TB_X] + dx * xi,
        table[i, TB_Y] + dy * xi,
        table[i, TB_Z] + dz * xi,
        dx * dxi,
        dy * dxi,
        dz * dxi,
        table[i, TB_F] + df * xi,
    )


@njit(from_python=True, _nrt=True)  # it returns a new array
def sample_path(tp, table, ext, ts):
    """X_d at each time of ts, shape (len(ts), 3)."""
    out = np.empty((ts.shape[0], 3))
    for i in range(ts.shape[0]):
        x, y, z, _, _, _, _ = desired(tp, table, ext, ts[i])
        out[i, 0], out[i, 1], out[i, 2] = x, y, z
    return out
