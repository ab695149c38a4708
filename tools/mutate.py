"""Mutation testing: plant known bugs, one at a time, and check that the test suite fails.

    python tools/mutate.py                      # every mutant, the default test subset
    python tools/mutate.py --only C3 T1         # some mutants
    python tools/mutate.py --tests tests/test_closed_loop.py -- -k tbg
    python tools/mutate.py --list               # the planted bugs, nothing run

Each mutant is (id, file, exact source snippet, replacement, description). The snippet must
occur EXACTLY ONCE in the file (the script stops with a clear error otherwise, before running
anything), so a mutant cannot silently miss its target after the source changes. For each
mutant the checkout's files (git's tracked and untracked-but-not-ignored files) are copied to a
temporary folder, the one edit is applied THERE (never to the working tree), and
``pytest -x -q`` runs the chosen tests in the copy with a private numba cache (the kernels
compile once per mutant). The unmutated copy runs first: if it fails, nothing is reported.

A mutant is "caught" when pytest fails (or times out); "MISSED" when the tests pass. The
report is a Markdown table (stdout, and ``--out FILE`` if given). Exit status 0 when every
mutant is caught, 1 when any is missed, 2 on a bad mutant list or a failing baseline.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# in the order that stops most mutants soonest (-x) with the least compiling: the desired
# trajectory against its documented law (a fraction of a second), the controller against its
# matrix form, the contact and device kernels against their numpy forms (the contact's also
# catch the analytic surfaces' bugs), the engine against the independent reference (plant and
# controller), then the closed-loop physics; last the surfaces against finite differences and
# closed forms (~6 s, building mesh grids), which alone catch the mesh kernel's bugs
DEFAULT_TESTS = [
    "tests/test_trajectories.py",
    "tests/test_control_reference.py",
    "tests/test_contact.py",
    "tests/test_device.py",
    "tests/test_engine.py",
    "tests/test_closed_loop.py",
    "tests/test_control.py",
    "tests/test_step_kernels.py",
    "tests/test_sensors.py",
    "tests/test_compliant.py",
    "tests/test_laws.py",
    "tests/test_surfaces.py",
]
DEFAULT_MARK = "not slow and not browser"


@dataclass(frozen=True)
class Mutant:
    id: str
    file: str
    snippet: str
    replacement: str
    description: str


MUTANTS = [
    # --- controllers.py (eqs. 16-27 and the switching rules)
    Mutant(
        "C1",
        "haptic_model/controllers.py",
        "            tbg.alpha0,\n            tbg.delta,\n            tbg.alpha_after,",
        "            1.0,\n            tbg.delta,\n            tbg.alpha_after,",
        "alpha0 = 1.0 passed to the controller instead of the preset's value",
    ),
    Mutant(
        "C2",
        "haptic_model/controllers.py",
        "pr = (jp1 * r1 + jp2 * r2 + jp3 * r3) / n2",
        "pr = 0.0 * (jp1 * r1 + jp2 * r2 + jp3 * r3) / n2",
        "Q projection of eq. 21 removed (qd_r = J_hat^-1 Xdot_r + beta ...)",
    ),
    Mutant(
        "C3",
        "haptic_model/controllers.py",
        "xrx = vxd - alpha * ex + sdx - gp * cs[CS_SIGP]\n"
        "    xry = vyd - alpha * ey + sdy - gp * cs[CS_SIGP + 1]\n"
        "    xrz = vzd - alpha * ez + sdz - gp * cs[CS_SIGP + 2]",
        "xrx = vxd - alpha * ex - sdx - gp * cs[CS_SIGP]\n"
        "    xry = vyd - alpha * ey - sdy - gp * cs[CS_SIGP + 1]\n"
        "    xrz = vzd - alpha * ez - sdz - gp * cs[CS_SIGP + 2]",
        "sign of S_d flipped in Xdot_r (eq. 17)",
    ),
    Mutant(
        "C4",
        "haptic_model/controllers.py",
        " + cp[CP_G2] * (sg_f + cp[CP_ETA] * cs[CS_SIGF])) / N",
        ") / N",
        "gamma_2 term of eq. 19 deleted",
    ),
    Mutant(
        "C5",
        "haptic_model/controllers.py",
        "beta = cp[CP_BETA] * svf / N",
        "beta = 0.0 * svf / N",
        "beta term of eq. 23 deleted",
    ),
    Mutant(
        "C6",
        "haptic_model/controllers.py",
        "t - cs[CS_T0] >= cp[CP_TB]:",
        "t - cs[CS_T0] >= 0.0:",
        "re-arm rule: a bounce within t_b re-arms the TBG",
    ),
    Mutant(
        "C7",
        "haptic_model/controllers.py",
        "return math.tanh(cp[CP_MU] * s)",
        "return math.tanh(s)",
        "tanh slope mu ignored in sgn(mu s)",
    ),
    Mutant(
        "C8",
        "haptic_model/controllers.py",
        "pn = (cs[CS_SIGP] * gx + cs[CS_SIGP + 1] * gy + cs[CS_SIGP + 2] * gz) / g2",
        "pn = 0.0 * (cs[CS_SIGP] * gx + cs[CS_SIGP + 1] * gy + cs[CS_SIGP + 2] * gz) / g2",
        "position integral not kept on the tangent plane in contact",
    ),
    Mutant(
        "C9",
        "haptic_model/controllers.py",
        "tau3 = min(max(tau3, -tmax), tmax)",
        "tau3 = min(tau3, tmax)",
        "no lower saturation of tau3",
    ),
    Mutant(
        "C10",
        "haptic_model/controllers.py",
        "cs[CS_DF] += dt * (f_s - fd)",
        "cs[CS_DF] += dt * (fd - f_s)",
        "sign of the force error in dF = int (f_r - f_d)",
    ),
    Mutant(
        "C11",
        "haptic_model/controllers.py",
        "cs[CS_DF0] = cs[CS_DF]",
        "cs[CS_DF0] = 0.0",
        "re-arming does not take S_F(t0) for S_dF",
    ),
    # --- tbg.py (eqs. 28-31)
    Mutant(
        "T1",
        "haptic_model/tbg.py",
        "return alpha0 * dxi / ((1.0 - xi) + delta)",
        "return alpha0 * dxi / ((1.0 - xi) + 2.0 * delta)",
        "delta of eq. 29 doubled",
    ),
    Mutant(
        "T2",
        "haptic_model/tbg.py",
        "dxi = 30.0 * s2 * (1.0 - 2.0 * s + s2) / t_b",
        "dxi = 30.0 * s2 * (1.0 - 2.0 * s + s2)",
        "xi' not divided by t_b",
    ),
    # --- device.py (eq. 1)
    Mutant(
        "D1",
        "haptic_model/device.py",
        "-0.5 * a3 * w1 * w1 - p * w2 * w2,",
        "-0.5 * a3 * w1 * w1 + p * w2 * w2,",
        "sign of C32 (the Coriolis/centrifugal p qd2^2 term) in C qd",
    ),
    Mutant(
        "D2",
        "haptic_model/device.py",
        "        a2 * w1 * w2 + a3 * w1 * w3,",
        "        a2 * w1 * w2,",
        "a Coriolis term (dM11/dq3 qd1 qd3) dropped from C qd",
    ),
    Mutant(
        "D3",
        "haptic_model/device.py",
        "return 0.0, dp[DP_G2] * T[2], dp[DP_G3] * T[5]",
        "return 0.0, -dp[DP_G2] * T[2], dp[DP_G3] * T[5]",
        "gravity sign of joint 2 in the engine's G(q)",
    ),
    Mutant(
        "D4",
        "haptic_model/device.py",
        "ax = rdd * c1 - 2.0 * rd * s1 * w1 - r * c1 * w1 * w1",
        "ax = rdd * c1 - 1.0 * rd * s1 * w1 - r * c1 * w1 * w1",
        "Coriolis factor 2 of J' qd (x component)",
    ),
    # --- contact.py (eq. 9): the existing lines of the multiplier formula
    Mutant(
        "K1",
        "haptic_model/contact.py",
        "rhs = -(op[OP_B] * phid + op[OP_K] * phi) / op[OP_M] - jpdqd",
        "rhs = -(op[OP_B] * phid) / op[OP_M] - jpdqd",
        "k phi term of eq. 9 dropped",
    ),
    Mutant(
        "K2",
        "haptic_model/contact.py",
        "lam = (ct[15] - (jp1 * b1 + jp2 * b2 + jp3 * b3)) / ct[14]",
        "lam = (ct[15] + (jp1 * b1 + jp2 * b2 + jp3 * b3)) / ct[14]",
        "sign of J_phi M^-1 (tau - h) in eq. 9",
    ),
    Mutant(
        "K3",
        "haptic_model/contact.py",
        "        + gx * ax\n        + gy * ay\n        + gz * az\n",
        "\n",
        "grad(phi) . J' qd dropped from J_phi' qd in eq. 9",
    ),
    # the compliant object's sub-steps: the only thing that keeps a stiff spring stable at a
    # long control period (the validation no longer bounds k by sim.dt; test_compliant)
    Mutant(
        "K4",
        "haptic_model/contact.py",
        "    need = int(math.ceil(dt * rate))",
        "    need = int(math.ceil(dt * rate / 8.0))",
        "the compliant object's RK4 sub-steps 8x too few",
    ),
    # --- the baseline laws (hybrid.py: Raibert-Craig; impedance.py: Hogan)
    Mutant(
        "H1",
        "haptic_model/hybrid.py",
        "+ g[HY_KVF] * (vx * nx + vy * ny + vz * nz)",
        "- g[HY_KVF] * (vx * nx + vy * ny + vz * nz)",
        "sign of the hybrid law's active damping along the normal (k_vf)",
    ),
    Mutant(
        "H2",
        "haptic_model/hybrid.py",
        "px, py, pz = px - pn * nx, py - pn * ny, pz - pn * nz",
        "px, py, pz = px - 0.0 * pn * nx, py - 0.0 * pn * ny, pz - 0.0 * pn * nz",
        "the hybrid law's selection S = I - n n^T dropped (the PD also acts along n in contact)",
    ),
    Mutant(
        "H3",
        "haptic_model/hybrid.py",
        "    e_f = fd - f_s\n",
        "    e_f = f_s - fd\n",
        "sign of the hybrid law's force error e_F",
    ),
    Mutant(
        "I1",
        "haptic_model/impedance.py",
        "return xd - s * nx, yd - s * ny, zd - s * nz",
        "return xd + s * nx, yd + s * ny, zd + s * nz",
        "the impedance law's rest point above the surface instead of f_d / K below it",
    ),
    Mutant(
        "I2",
        "haptic_model/impedance.py",
        "fz = k * (z0 - z) + d * (vzd - vz)",
        "fz = k * (z0 - z) + d * (vzd + vz)",
        "sign of the tip velocity in the impedance law's damping (z)",
    ),
    Mutant(
        "I3",
        "haptic_model/impedance.py",
        "        J[0] * fx + J[3] * fy + J[6] * fz,\n",
        "        J[0] * fx + J[1] * fy + J[2] * fz,\n",
        "the impedance law's tau_1 from J_hat's first row, not its column (J_hat, not J_hat^T)",
    ),
    # --- loop.py: the RK4 stages' trig from the sub-step's, the one solve for two torques
    Mutant(
        "L1",
        "haptic_model/loop.py",
        "        T[1] * c1 + T[0] * s1,",
        "        T[1] * c1 - T[0] * s1,",
        "sign in the angle-sum formula of sin(q1 + d1) of an RK4 stage",
    ),
    Mutant(
        "L2",
        "haptic_model/loop.py",
        "    s = 1.0 - d2 * _R42 * s",
        "    s = 1.0 - d2 * _R56 * s",
        "wrong factorial ratio (d^7 term) in the small-increment sine",
    ),
    Mutant(
        "L3",
        "haptic_model/contact.py",
        "    b1, b2, b3 = mi_apply(mi, r1 - jp1 * tex_n, r2 - jp2 * tex_n, r3 - jp3 * tex_n)",
        "    b1, b2, b3 = mi_apply(mi, r1, r2, r3)",
        "texture (eq. 14) dropped from the multiplier's torque",
    ),
    # --- sensors.py: what the controller is given when the joints are sensed
    Mutant(
        "S1",
        "haptic_model/sensors.py",
        "cp, op, dph, cs, t, tc, meas_s, T_s, ref, f_s, surf_s, surf_d",
        "cp, op, dph, cs, t, tc, meas_s, T, ref, f_s, surf_s, surf_d",
        "J_hat from the true joint angles' trig, not the sensed (quantised) ones",
    ),
    Mutant(
        "S2",
        "haptic_model/sensors.py",
        "cp, op, dph, cs, t, tc, meas_s, T_s, ref, f_s, surf_s, surf_d",
        "cp, op, dph, cs, t, tc, meas, T_s, ref, f_s, surf_s, surf_d",
        "the law given the true joint state instead of the sensed one",
    ),
    # --- loop.py: the friction's sub-steps (stable_substeps): the fast tier's bound test
    # (test_step_kernels) catches both; of the slow tier's reference tests only L5
    # (python tools/mutate.py --only L4 L5 --tests tests/test_engine.py -m "" -- -k friction)
    Mutant(
        "L4",
        "haptic_model/loop.py",
        "* (tr - tr_along * (v_t * v_t / s2))",
        "* (tr - tr_along)",
        "the sliding direction's credit taken at every speed, near rest too",
    ),
    Mutant(
        "L5",
        "haptic_model/loop.py",
        "* (tr - tr_along * (v_t * v_t / s2))",
        "* (tr + tr_along * (v_t * v_t / s2))",
        "sign of the sliding direction's credit (more sub-steps than the bound asks)",
    ),
    # --- surfaces.py: the analytic surfaces' phi, gradient and Hessian (test_surfaces checks
    # them against finite differences and closed forms, at points off the origin's axes)
    Mutant(
        "F1",
        "haptic_model/surfaces.py",
        "        -ux * uy * inv,\n",
        "        ux * uy * inv,\n",
        "sign of the sphere's Hessian xy entry",
    ),
    Mutant(
        "F2",
        "haptic_model/surfaces.py",
        "hx, hy = a * kx * cu * cv, -a * ky * su * sv",
        "hx, hy = a * kx * cu * cv, -a * su * sv",
        "wavy gradient's y entry without the wavenumber k_y (not d phi / dy)",
    ),
    Mutant(
        "F3",
        "haptic_model/surfaces.py",
        "ny * (y - sp[SP_P + 1])",
        "ny * y",
        "plane's phi measured from y = 0, not from its point's y (gradient still right)",
    ),
    Mutant(
        "F4",
        "haptic_model/surfaces.py",
        "ky * (y - sp[SP_P + 1])",
        "ky * y",
        "wavy phi's phase along y from y = 0, not from its origin's y",
    ),
    # --- mesh_sdf.py: the tricubic spline kernel and its extension outside the sampled box
    Mutant(
        "M1",
        "haptic_model/mesh_sdf.py",
        "        fxy = -ux * uy * id_",
        "        fxy = ux * uy * id_",
        "sign of the distance term's Hessian xy entry outside a corner of the box",
    ),
    Mutant(
        "M2",
        "haptic_model/mesh_sdf.py",
        "max(x - (o + (n - 1) * h), 0.0)",
        "max(x - (o + n * h), 0.0)",
        "the box's upper face one grid step too far out (phi jumps there)",
    ),
    Mutant(
        "M3",
        "haptic_model/mesh_sdf.py",
        "    out[-1] = 2.0 * c[-1] - c[-2]",
        "    out[-1] = c[-1]",
        "the upper ghost coefficient without the natural end condition",
    ),
    # --- trajectories.py: X_d, Xdot_d and f_d of the kernel desired()
    Mutant(
        "P1",
        "haptic_model/trajectories.py",
        "-r * w * sw, r * w * cw, vzd, fd",
        "-r * sw, r * w * cw, vzd, fd",
        "the circle's x velocity without omega (not the derivative of x_d)",
    ),
    Mutant(
        "P2",
        "haptic_model/trajectories.py",
        "            vzd = z2 * w2 * math.cos(w2 * t)",
        "            vzd = z2 * math.cos(w2 * t)",
        "the z sinusoid's velocity without omega2",
    ),
    Mutant(
        "P3",
        "haptic_model/trajectories.py",
        "            fd += tp[TP_F2] * math.sin(w3 * t)",
        "            fd += tp[TP_F2] * math.cos(w3 * t)",
        "f_d = f1 + f2 cos(w3 t) instead of the paper's f1 + f2 sin(w3 t)",
    ),
    Mutant(
        "P4",
        "haptic_model/trajectories.py",
        "        dx * dxi,\n        dy * dxi,",
        "        dx * xi,\n        dy * dxi,",
        "a waypoint segment's x velocity from the blend xi, not its rate",
    ),
]


def check_mutants(mutants, root: Path) -> list[str]:
    """Every snippet occurs exactly once in its file, ids are unique: the list of problems."""
    problems, seen = [], set()
    for m in mutants:
        if m.id in seen:
            problems.append(f"{m.id}: duplicate id")
        seen.add(m.id)
        path = root / m.file
        if not path.is_file():
            problems.append(f"{m.id}: file {m.file} does not exist")
            continue
        n = path.read_text().count(m.snippet)
        if n != 1:
            problems.append(
                f"{m.id}: snippet occurs {n} times in {m.file} (must be exactly "
                f"once): {m.snippet!r}"
            )
        if m.snippet == m.replacement:
            problems.append(f"{m.id}: replacement equals the snippet")
    return problems


def source_files(root: Path) -> list[str]:
    """The checkout's files as git sees them: tracked and untracked-but-not-ignored."""
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=root,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return [f for f in out.splitlines() if f and (root / f).is_file()]


def make_copy(root: Path, files: list[str], dest: Path) -> None:
    for f in files:
        target = dest / f
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / f, target)


def run_tests(
    copy: Path, tests: list[str], mark: str, extra: list[str], timeout: float
) -> tuple[str, str, float]:
    """(status, first failing test or note, seconds) for pytest in ``copy``."""
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(copy / ".numba-cache")
    env.pop("PYTHONPATH", None)
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        "-x",
        "-q",
        "-p",
        "no:cacheprovider",
        "-m",
        mark,
        *tests,
        *extra,
    ]
    t = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "caught", "timeout", time.perf_counter() - t
    dt = time.perf_counter() - t
    if p.returncode == 0:
        return "passed", "", dt
    m = re.search(r"^(?:FAILED|ERROR) (\S+)", p.stdout, re.M)
    first = m.group(1) if m else (p.stdout.strip().splitlines() or ["pytest failed"])[-1]
    return "failed", first, dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", metavar="ID", help="run only these mutants")
    ap.add_argument("--tests", nargs="+", default=DEFAULT_TESTS, help="test files to run")
    ap.add_argument("-m", dest="mark", default=DEFAULT_MARK, help="pytest -m expression")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--out", help="also write the Markdown table to this file")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per mutant [s]")
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    ap.add_argument("--jobs", type=int, default=1, help="mutants run in parallel")
    ap.add_argument("extra", nargs="*", help="more pytest arguments (after --)")
    args = ap.parse_args(argv)

    mutants = MUTANTS
    if args.only:
        unknown = sorted(set(args.only) - {m.id for m in MUTANTS})
        if unknown:
            print(
                f"unknown mutant id(s) {unknown}; known: {[m.id for m in MUTANTS]}", file=sys.stderr
            )
            return 2
        mutants = [m for m in MUTANTS if m.id in args.only]
    problems = check_mutants(mutants, ROOT)
    if problems:
        print("bad mutant list:\n  " + "\n  ".join(problems), file=sys.stderr)
        return 2
    if args.list:
        for m in mutants:
            print(f"{m.id:4s} {m.file:28s} {m.description}")
        return 0

    files = source_files(ROOT)
    with tempfile.TemporaryDirectory(prefix="haptic-mutate-") as tmpdir:
        tmp = Path(tmpdir)
        if not args.no_baseline:
            base = tmp / "baseline"
            make_copy(ROOT, files, base)
            status, first, dt = run_tests(base, args.tests, args.mark, args.extra, args.timeout)
            print(
                f"baseline (no mutant): {status} in {dt:.0f} s {first}", file=sys.stderr, flush=True
            )
            if status != "passed":
                print("the unmutated tests fail: fix that first", file=sys.stderr)
                return 2
            shutil.rmtree(base)

        def one(m: Mutant):
            copy = tmp / m.id
            make_copy(ROOT, files, copy)
            path = copy / m.file
            path.write_text(path.read_text().replace(m.snippet, m.replacement, 1))
            status, first, dt = run_tests(copy, args.tests, args.mark, args.extra, args.timeout)
            caught = status != "passed"
            print(
                f"{m.id}: {'caught' if caught else 'MISSED'} in {dt:.0f} s {first}",
                file=sys.stderr,
                flush=True,
            )
            shutil.rmtree(copy)
            return m, caught, first, dt

        with concurrent.futures.ThreadPoolExecutor(max(1, args.jobs)) as pool:
            rows = list(pool.map(one, mutants))
    lines = ["| id | file | planted bug | result | first failing test |", "|---|---|---|---|---|"]
    for m, caught, first, _ in rows:
        lines.append(
            f"| {m.id} | {m.file.split('/')[-1]} | {m.description} | "
            f"{'caught' if caught else '**MISSED**'} | {first or '-'} |"
        )
    n_caught = sum(1 for _, c, _, _ in rows if c)
    lines += [
        "",
        f"{n_caught} of {len(rows)} planted bugs caught "
        f"(tests: {' '.join(args.tests)}; -m {args.mark!r}).",
    ]
    table = "\n".join(lines)
    print(table)
    if args.out:
        Path(args.out).write_text(table + "\n")
    return 0 if n_caught == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
