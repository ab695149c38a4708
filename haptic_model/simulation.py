"""The fixed-step engine: controller at the haptic rate, device integrated by RK4 sub-steps.

Each control step k (t = k dt): read the sensors (q, qd, x(q), xdot, f_r), compute tau with
:func:`controllers.control_step`, hold it (zero-order hold) while the DAE (1)-(2) with the
constrained Lagrangian (eq. 15) is integrated over dt in ``substeps`` RK4 steps, and log one row.
In the guided configuration the local station is stepped first and its position and force
become the remote's references (delayed by whole steps).

The loop :func:`run_loop` is compiled (numba, no GIL, no allocation per step) and writes into a
preallocated log that is a ring buffer: a headless run sizes it to the run, the live lab keeps
the last minutes. :class:`Engine` owns the packed parameters and state; :func:`simulate` returns
a :class:`Run`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import LabConfig
from .contact import OP_MU, OP_VSLIP, constrained_dynamics_t
from .controllers import (
    CS_MODE,
    CS_PHASE,
    CS_REARM,
    CS_SIZE,
    PHASE_NAMES,
    control_step,
)
from .device import (
    DP_L1,
    DP_L2,
    Phantom,
    fk_t,
    gravity3_t,
    jacobian9_t,
    mass4_t,
    minv_apply,
    passive_torque,
    tip_velocity,
    trig,
)
from .jit import njit
from .surfaces import surface_eval
from .trajectories import TP_F1, TP_F2, TP_ONS, desired

# ----------------------------------------------------------------------------- layout

COLUMNS = (
    "t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "x", "y", "z", "x_d", "y_d", "z_d",
    "e_x", "e_y", "e_z", "f_r", "f_d", "e_f", "phi", "phidot", "phase", "alpha",
    "tau1", "tau2", "tau3", "f_T", "mode", "xdot", "ydot", "zdot", "xdot_d", "ydot_d", "zdot_d",
    "x_l", "y_l", "z_l", "xdot_l", "ydot_l", "zdot_l", "f_l",
)
COL = {name: i for i, name in enumerate(COLUMNS)}
NCOL = len(COLUMNS)
LOCAL_COLUMNS = ("x_l", "y_l", "z_l", "xdot_l", "ydot_l", "zdot_l", "f_l")

ST_Q, ST_W, ST_FS, ST_QL, ST_WL, ST_FL, ST_DIV, ST_K = 0, 3, 6, 7, 10, 13, 14, 15
ST_SIZE = 16
HP_KH, HP_BH, HP_DELAY, HP_ON, HP_MAXW = 0, 1, 2, 3, 4
HP_SIZE = 5

DIVERGED = {0: "", 1: "the state became NaN or infinite",
            2: "a joint exceeded the maximum joint speed"}


# ----------------------------------------------------------------------------- kernels


@njit
def device_rates(dp, op, kind, sp, grid, t, q1, q2, q3, w1, w2, w3, t1, t2, t3):
    """Right-hand side of the DAE for one station: (qdd1..3, f_r, f_T, phi, phidot)."""
    T = trig(q1, q2, q3)
    x, y, z = fk_t(dp, T)
    surf = surface_eval(kind, sp, grid, x, y, z)
    p1, p2, p3 = passive_torque(dp, q1, q2, q3, w1, w2, w3)
    return constrained_dynamics_t(dp, op, t, T, w1, w2, w3,
                                  t1 + p1, t2 + p2, t3 + p3, x, y, z, surf)


@njit
def rk4_hold(dp, op, kind, sp, grid, t, h, nsub, q1, q2, q3, w1, w2, w3, t1, t2, t3):
    """Integrate one station over ``nsub`` RK4 steps of size h with tau held (zero-order hold).

    Returns the new (q, qd) and (f_r, f_T, phidot) at the start of the interval (the first
    RK4 stage), which is what the log reports for that instant.
    """
    fr0, ft0, pd0 = 0.0, 0.0, 0.0
    for j in range(nsub):
        a = device_rates(dp, op, kind, sp, grid, t, q1, q2, q3, w1, w2, w3, t1, t2, t3)
        if j == 0:
            fr0, ft0, pd0 = a[3], a[4], a[6]
        hh = 0.5 * h
        b = device_rates(dp, op, kind, sp, grid, t + hh,
                         q1 + hh * w1, q2 + hh * w2, q3 + hh * w3,
                         w1 + hh * a[0], w2 + hh * a[1], w3 + hh * a[2], t1, t2, t3)
        bw1, bw2, bw3 = w1 + hh * a[0], w2 + hh * a[1], w3 + hh * a[2]
        c = device_rates(dp, op, kind, sp, grid, t + hh,
                         q1 + hh * bw1, q2 + hh * bw2, q3 + hh * bw3,
                         w1 + hh * b[0], w2 + hh * b[1], w3 + hh * b[2], t1, t2, t3)
        cw1, cw2, cw3 = w1 + hh * b[0], w2 + hh * b[1], w3 + hh * b[2]
        d = device_rates(dp, op, kind, sp, grid, t + h,
                         q1 + h * cw1, q2 + h * cw2, q3 + h * cw3,
                         w1 + h * c[0], w2 + h * c[1], w3 + h * c[2], t1, t2, t3)
        dw1, dw2, dw3 = w1 + h * c[0], w2 + h * c[1], w3 + h * c[2]
        s6 = h / 6.0
        q1 += s6 * (w1 + 2.0 * bw1 + 2.0 * cw1 + dw1)
        q2 += s6 * (w2 + 2.0 * bw2 + 2.0 * cw2 + dw2)
        q3 += s6 * (w3 + 2.0 * bw3 + 2.0 * cw3 + dw3)
        w1 += s6 * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0])
        w2 += s6 * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1])
        w3 += s6 * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2])
        t += h
    return q1, q2, q3, w1, w2, w3, fr0, ft0, pd0


@njit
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


@njit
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
    return (J[0] * Fx + J[3] * Fy + J[6] * Fz,
            J[1] * Fx + J[4] * Fy + J[7] * Fz + g2,
            J[2] * Fx + J[5] * Fy + J[8] * Fz + g3)


@njit
def friction_substeps(dp, op, T, J, f_s, dt, nsub):
    """Sub-steps that keep the smoothed friction inside RK4's stability region.

    Below ``slip_velocity`` the friction of eq. (13) acts as a damper mu f_r / v_s on the tip;
    with the tip's inverse mass bounded by trace(J M^-1 J^T) its rate must satisfy
    h * rate <= 1 (RK4 is stable to 2.8). Returns max(nsub, that count), at most 256.
    """
    mu = op[OP_MU]
    if mu == 0.0 or f_s <= 0.0:
        return nsub
    m11, m22, m23, m33 = mass4_t(dp, T)
    tr = 0.0
    for i in range(3):  # trace of J M^-1 J^T: row i of J through M^-1
        a1, a2, a3 = minv_apply(m11, m22, m23, m33, J[3 * i], J[3 * i + 1], J[3 * i + 2])
        tr += J[3 * i] * a1 + J[3 * i + 1] * a2 + J[3 * i + 2] * a3
    rate = mu * f_s / op[OP_VSLIP] * tr
    need = int(math.ceil(dt * rate))
    return min(max(nsub, need), 256)


@njit
def run_loop(n, dt, nsub, dp, dph, kind, sp, grid, op, cp, tp, table, ext,
             dpl, kindl, spl, gridl, opl, hp, st, cs, log, interrupt):
    """Run up to n control steps from step st[ST_K]; rows go to log[k % len(log)].

    Returns the number of steps done: fewer than n when ``interrupt[0]`` is set by another
    thread (new parameters waiting) or when the state diverges (st[ST_DIV] says why).
    """
    cap = log.shape[0]
    guided = hp[HP_ON] == 1.0
    dsteps = int(hp[HP_DELAY])
    wmax = hp[HP_MAXW]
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
            Tl = trig(l1, l2, l3)
            xl, yl, zl = fk_t(dpl, Tl)
            Jl = jacobian9_t(dpl, Tl)
            vxl, vyl, vzl = tip_velocity(Jl, v1, v2, v3)
            ht1, ht2, ht3 = hand_torque(dpl, hp, kindl, spl, gridl, tp, table, ext, t, Tl,
                                        xl, yl, zl, Jl, vxl, vyl, vzl)
            f_est = max(st[ST_FL], tp[TP_F1] + abs(tp[TP_F2]))  # sensor or the hand's press
            nsl = friction_substeps(dpl, opl, Tl, Jl, f_est, dt, nsub)
            nl = rk4_hold(dpl, opl, kindl, spl, gridl, t, dt / nsl, nsl, l1, l2, l3, v1, v2, v3,
                          ht1, ht2, ht3)
            log[row, 34], log[row, 35], log[row, 36] = xl, yl, zl
            log[row, 37], log[row, 38], log[row, 39] = vxl, vyl, vzl
            log[row, 40] = nl[6]
            st[ST_FL] = nl[6]
            for j in range(3):
                st[ST_QL + j] = nl[j]
                st[ST_WL + j] = nl[3 + j]
            kd = k - dsteps
            if kd < 0:
                kd = 0
            if k - kd >= cap:
                kd = k - cap + 1
            rd = kd % cap
            xd, yd, zd = log[rd, 34], log[rd, 35], log[rd, 36]
            vxd, vyd, vzd, fd = log[rd, 37], log[rd, 38], log[rd, 39], log[rd, 40]
        else:
            if tp[TP_ONS] == 1.0:
                xd, yd, zd, vxd, vyd, vzd, fd = desired_on_surface(kind, sp, grid, tp, table,
                                                                   ext, t)
            else:
                xd, yd, zd, vxd, vyd, vzd, fd = desired(tp, table, ext, t)
        # ---- remote station: sensors
        q1, q2, q3 = st[ST_Q], st[ST_Q + 1], st[ST_Q + 2]
        w1, w2, w3 = st[ST_W], st[ST_W + 1], st[ST_W + 2]
        T = trig(q1, q2, q3)
        x, y, z = fk_t(dp, T)
        J = jacobian9_t(dp, T)
        vx, vy, vz = tip_velocity(J, w1, w2, w3)
        surf = surface_eval(kind, sp, grid, x, y, z)
        surf_d = surface_eval(kind, sp, grid, xd, yd, zd)
        tau1, tau2, tau3, alpha, phase = control_step(
            cp, op, dph, cs, t, dt, q1, q2, q3, w1, w2, w3, x, y, z, vx, vy, vz,
            xd, yd, zd, vxd, vyd, vzd, fd, st[ST_FS], surf, surf_d)
        # integrate; nq[6:9] is the contact at t with the new torque (the log's f_r(t))
        ns = friction_substeps(dp, op, T, J, max(st[ST_FS], fd), dt, nsub)  # sensor or demand
        nq = rk4_hold(dp, op, kind, sp, grid, t, dt / ns, ns, q1, q2, q3, w1, w2, w3,
                      tau1, tau2, tau3)
        # force sensor for the next step: contact force just before the next torque update
        rs = device_rates(dp, op, kind, sp, grid, t + dt, nq[0], nq[1], nq[2],
                          nq[3], nq[4], nq[5], tau1, tau2, tau3)
        st[ST_FS] = rs[3]
        # ---- log
        log[row, 0] = t
        log[row, 1], log[row, 2], log[row, 3] = q1, q2, q3
        log[row, 4], log[row, 5], log[row, 6] = w1, w2, w3
        log[row, 7], log[row, 8], log[row, 9] = x, y, z
        log[row, 10], log[row, 11], log[row, 12] = xd, yd, zd
        log[row, 13], log[row, 14], log[row, 15] = x - xd, y - yd, z - zd
        log[row, 16], log[row, 17], log[row, 18] = nq[6], fd, nq[6] - fd
        log[row, 19], log[row, 20] = surf[0], nq[8]
        log[row, 21], log[row, 22] = phase, alpha
        log[row, 23], log[row, 24], log[row, 25] = tau1, tau2, tau3
        log[row, 26], log[row, 27] = nq[7], cs[CS_MODE]
        log[row, 28], log[row, 29], log[row, 30] = vx, vy, vz
        log[row, 31], log[row, 32], log[row, 33] = vxd, vyd, vzd
        if not guided:
            for j in range(34, 41):
                log[row, j] = math.nan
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


# ----------------------------------------------------------------------------- run data


@dataclass
class Run:
    """A finished (or live) run: one row per control step, and the config that made it.

    ``columns`` maps each name of :data:`COLUMNS` to an array (SI units; ``phase`` is 0/1/2
    for a/b/c, see :attr:`phases`). ``diverged`` is empty or says why the run stopped early.
    """

    columns: dict[str, np.ndarray]
    config: LabConfig
    diverged: str = ""
    meta: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __len__(self) -> int:
        return len(self.columns["t"])

    @property
    def t(self) -> np.ndarray:
        return self.columns["t"]

    @property
    def phases(self) -> np.ndarray:
        """Phase letters a/b/c per row."""
        return np.array(PHASE_NAMES)[self.columns["phase"].astype(int)]

    @property
    def guided(self) -> bool:
        return bool(self.config.guided.enabled)

    def csv_columns(self) -> list[str]:
        """Columns written by :meth:`to_csv` (the local station's only in guided runs)."""
        return [c for c in COLUMNS if self.guided or c not in LOCAL_COLUMNS]

    def to_csv(self, path, write_preset: bool = True) -> Path:
        """Write the CSV (header row, SI units, one row per control step) and, beside it, the
        resolved preset ``<same name>.toml`` that reproduces the run. Each file is written whole
        or not at all (temporary file, then an atomic rename)."""
        from .presets import dumps_preset

        path = Path(path)
        cols = self.csv_columns()
        data = [self.columns[c] for c in cols]
        lines = [",".join(cols)]
        phase_idx = cols.index("phase")
        letters = self.phases
        for i in range(len(self)):
            vals = [repr(float(d[i])) for d in data]
            vals[phase_idx] = letters[i]
            lines.append(",".join(vals))
        atomic_write_text(path, "\n".join(lines) + "\n")
        if write_preset:
            atomic_write_text(path.with_suffix(".toml"), dumps_preset(self.config))
        return path

    def summary(self) -> dict:
        """The finite-time figures: error at t0 and t_b against the TBG prediction, max errors
        after t_b, phases seen."""
        return run_summary(self)


def atomic_write_text(path: Path, text: str) -> None:
    """Write text to path whole or not at all."""
    path = Path(path)
    if not path.parent.exists():
        raise ValueError(f"path = {str(path)!r}: folder {str(path.parent)!r} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def error_norm(run: Run) -> np.ndarray:
    """||X - X_d|| per row [m]."""
    return np.sqrt(run["e_x"] ** 2 + run["e_y"] ** 2 + run["e_z"] ** 2)


def run_summary(run: Run, settle: float = 0.5) -> dict:
    cfg = run.config
    t = run.t
    e = error_norm(run)
    t_b = cfg.tbg.t_b
    t_start = float(t[0]) if len(t) else 0.0
    # the TBG restarts at first contact when it is armed on contact: find that instant
    mode = run["mode"]
    t0 = t_start
    if cfg.controller.rearm_on_contact and np.any(mode > 0) and mode[0] == 0:
        t0 = float(t[np.argmax(mode > 0)])
    i0 = int(np.searchsorted(t, t0))
    ib = int(np.searchsorted(t, t0 + t_b - 1e-9))
    reached = ib < len(t)  # the run lasted beyond t0 + t_b
    after = t >= t0 + t_b + settle
    e0 = float(e[i0]) if len(e) else math.nan
    contact_after = after & (run["mode"] > 0)
    return {
        "t0": t0,
        "t_b": t_b,
        "e_t0": e0,
        "e_tb": float(e[ib]) if reached else math.nan,
        "e_tb_predicted": cfg.tbg.prediction(e0),
        "max_e_after": float(np.max(e[after])) if np.any(after) else math.nan,
        "max_ef_after": float(np.max(np.abs(run["e_f"][contact_after])))
        if np.any(contact_after) else math.nan,
        "peak_tau": float(np.max(np.abs(np.column_stack(
            [run["tau1"], run["tau2"], run["tau3"]])))) if len(t) else math.nan,
        "phases": "".join(sorted(set(run.phases.tolist()))),
        "diverged": run.diverged,
        "settle": settle,
    }


# ----------------------------------------------------------------------------- engine


def _jacobian_estimate(dp: np.ndarray, err: float) -> np.ndarray:
    dph = dp.copy()
    dph[DP_L1] *= 1.0 + err
    dph[DP_L2] *= 1.0 + err
    return dph


def external_home(cfg: LabConfig) -> np.ndarray:
    """Initial reference of kind "external" (before anyone writes it): at rest at (h, k, z1)."""
    tr = cfg.trajectory
    return np.array([tr.h, tr.k, tr.z1, 0.0, 0.0, 0.0, 0.0])


def initial_state(cfg: LabConfig, surface, device: Phantom) -> np.ndarray:
    """q(0): the tip at X_d(0) + initial_offset (on the surface when starting in contact)."""
    tr = cfg.trajectory
    tp, table = tr.pack(cfg.resolved_base())
    kind, sp, grid = surface.pack()
    ext = external_home(cfg)
    xd = np.array(desired(tp, table, ext, 0.0)[:3])
    if tr.on_surface:
        xd = np.array(project_on_surface(kind, sp, grid, *xd, 0.0, 0.0, 0.0)[:3])
    x0 = xd + np.asarray(tr.initial_offset)
    if tr.start_in_contact:
        g = surface.gradient(x0)
        off = np.asarray(tr.initial_offset)
        off_t = off - (off @ g) / (g @ g) * g  # offset in the tangent plane
        x0 = np.array(project_on_surface(kind, sp, grid, *(xd + off_t), 0.0, 0.0, 0.0)[:3])
    try:
        return device.inverse_kinematics(x0)
    except ValueError as exc:
        raise ValueError(f"initial tip position {np.round(x0, 4).tolist()} m: {exc}") from None


@dataclass
class PackedConfig:
    """A checked configuration and its packed kernel arrays."""

    cfg: LabConfig
    device: Phantom
    surface: object
    arrays: dict


def pack_config(cfg: LabConfig) -> PackedConfig:
    """Validate ``cfg`` and pack it for :func:`run_loop`; raises ValueError on bad input."""
    validate_workspace(cfg)
    device = Phantom(cfg.device)
    surface = cfg.surface.build(cfg.resolved_base())
    kind, sp, grid = surface.pack()
    tp, table = cfg.trajectory.pack(cfg.resolved_base())
    g = cfg.guided
    hp = np.zeros(HP_SIZE)
    hp[HP_KH], hp[HP_BH] = g.hand_stiffness, g.hand_damping
    hp[HP_DELAY] = round(g.delay / cfg.sim.dt)
    hp[HP_ON] = float(g.enabled)
    hp[HP_MAXW] = cfg.sim.max_joint_speed
    arrays = dict(
        dp=device.dp, dph=_jacobian_estimate(device.dp, cfg.controller.jacobian_error),
        kind=kind, sp=sp, grid=grid, op=cfg.object.pack(),
        cp=cfg.controller.pack(cfg.tbg), tp=tp, table=table,
        dpl=device.dp, kindl=kind, spl=sp, gridl=grid, opl=g.local_object.pack(), hp=hp,
    )
    return PackedConfig(copy.deepcopy(cfg), device, surface, arrays)


class Engine:
    """Packed parameters, state and log of one lab; steps the compiled loop.

    The live lab's simulation thread and :func:`simulate` both drive it. ``capacity`` is the
    number of rows the log keeps (a ring buffer).
    """

    def __init__(self, cfg: LabConfig, capacity: int | None = None):
        self.capacity = int(capacity or round(cfg.sim.duration / cfg.sim.dt) + 1)
        self.log = np.empty((self.capacity, NCOL))  # reset() fills it with NaN
        self.interrupt = np.zeros(1, np.int64)
        self.ext = external_home(cfg)
        self.configure(cfg)
        self.reset()

    # parameters -------------------------------------------------------------------------
    def configure(self, cfg: LabConfig) -> None:
        """Apply a new configuration from the next control step on (state is kept).

        Everything is validated and packed first; on error nothing changes.
        """
        self.apply_packed(pack_config(cfg))

    def apply_packed(self, packed: PackedConfig) -> None:
        """Install a configuration already checked by :func:`pack_config` (cheap)."""
        was_guided = getattr(self, "cfg", None) is not None and self.cfg.guided.enabled
        self.cfg, self.device, self.surface, self.p = (
            packed.cfg, packed.device, packed.surface, packed.arrays)
        if hasattr(self, "st") and self.cfg.guided.enabled and not was_guided:
            # the local station appears where the remote is
            self.st[ST_QL:ST_QL + 3] = self.st[ST_Q:ST_Q + 3]
            self.st[ST_WL:ST_WL + 3] = 0.0

    def rearm(self) -> None:
        """Restart the TBG from the current instant at the next control step."""
        self.cs[CS_REARM] = 1.0

    # state ------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to t = 0 with the current configuration; the log is cleared."""
        q0 = initial_state(self.cfg, self.surface, self.device)
        st = np.zeros(ST_SIZE)
        st[ST_Q:ST_Q + 3] = q0
        if self.cfg.guided.enabled:
            st[ST_QL:ST_QL + 3] = q0
        self.st = st
        self.cs = np.zeros(CS_SIZE)
        self.cs[CS_REARM] = 1.0
        self.log[:] = np.nan

    @property
    def k(self) -> int:
        return int(self.st[ST_K])

    @property
    def t(self) -> float:
        return self.k * self.cfg.sim.dt

    @property
    def diverged(self) -> str:
        return DIVERGED[int(self.st[ST_DIV])]

    @property
    def phase(self) -> str:
        return PHASE_NAMES[int(self.cs[CS_PHASE])]

    def step(self, n: int = 1) -> int:
        """Run up to n control steps; returns how many ran (fewer on divergence/interrupt)."""
        if self.diverged or n <= 0:
            return 0
        p = self.p
        s = self.cfg.sim
        return run_loop(int(n), s.dt, s.substeps, p["dp"], p["dph"], p["kind"], p["sp"],
                        p["grid"], p["op"], p["cp"], p["tp"], p["table"], self.ext,
                        p["dpl"], p["kindl"], p["spl"], p["gridl"], p["opl"], p["hp"],
                        self.st, self.cs, self.log, self.interrupt)

    def rows(self, last: int | None = None) -> np.ndarray:
        """Logged rows in time order (the whole ring, or the ``last`` n), as a copy."""
        return self._rows(last, copy=True)

    def _rows(self, last: int | None, copy: bool) -> np.ndarray:
        k, cap = self.k, self.capacity
        n = min(k, cap) if last is None else min(k, cap, last)
        lo, hi = (k - n) % cap, k % cap
        if lo < hi or n == 0:
            view = self.log[lo:lo + n]
            return view.copy() if copy else view
        return np.concatenate([self.log[lo:], self.log[:hi]])

    def run(self, last: int | None = None) -> Run:
        """The logged span as a :class:`Run` (what Download CSV exports)."""
        data = self._rows(last, copy=False)
        by_col = np.ascontiguousarray(data.T)  # one copy, column-major: the Run's own
        cols = {name: by_col[i] for i, name in enumerate(COLUMNS)}
        meta = {"span": (float(data[0, 0]), float(data[-1, 0])) if len(data) else (0.0, 0.0),
                "rows_dropped": max(0, self.k - self.capacity)}
        # the engine never mutates its cfg (configure replaces it), so the Run may share it
        return Run(cols, self.cfg, self.diverged, meta)


@njit
def sample_path(tp, table, ext, ts):
    """X_d at each time of ts, shape (len(ts), 3)."""
    out = np.empty((ts.shape[0], 3))
    for i in range(ts.shape[0]):
        x, y, z, _, _, _, _ = desired(tp, table, ext, ts[i])
        out[i, 0], out[i, 1], out[i, 2] = x, y, z
    return out


def validate_workspace(cfg: LabConfig, samples: int = 400) -> None:
    """A desired path must stay inside the reach of the device (MODEL-NOTES §2).

    Samples X_d(t) over the run and raises ValueError naming the time, the point and the reach.
    """
    tr = cfg.trajectory
    dev = cfg.device
    reach = dev.l1 + dev.l2
    tp, table = tr.pack(cfg.resolved_base())
    ts = np.linspace(0.0, cfg.sim.duration, samples)
    path = sample_path(tp, table, external_home(cfg), ts)
    dist = np.linalg.norm(path, axis=1)
    bad = np.flatnonzero((dist <= abs(dev.l1 - dev.l2) + 1e-3) | (dist >= reach - 1e-3))
    if len(bad):
        t, x, d = float(ts[bad[0]]), path[bad[0]], float(dist[bad[0]])
        raise ValueError(
                f"trajectory leaves the workspace: at t = {t:.3f} s the desired point "
                f"{np.round(x, 4).tolist()} m is {d:.4f} m from the shoulder, beyond the reach "
                f"{reach:.4f} m (l1 + l2) of the PHANToM (world frame: origin at the shoulder)")


def simulate(cfg: LabConfig, duration: float | None = None) -> Run:
    """Run ``cfg`` headless for ``duration`` seconds (default ``cfg.sim.duration``)."""
    if duration is not None:
        cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, duration=float(duration)))
    n = int(round(cfg.sim.duration / cfg.sim.dt))
    eng = Engine(cfg, capacity=n)
    done = eng.step(n)
    run = eng.run()
    if done < n and run.diverged:
        run.meta["stopped_at"] = float(run.t[-1])
    return run


__all__ = ["COLUMNS", "Engine", "Run", "simulate", "validate_workspace"]
