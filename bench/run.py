"""haptic-lab benchmarks: ``python bench/run.py [--quick] [--json PATH]`` (or ``haptic-lab bench``).

Prints one table: each figure is the median of several repeats after a warm-up (the compiled
kernels load from numba's cache, or compile, before anything is timed), with its target and
whether it is met. Figures whose code is not there (the stiff reference, the live simulation
thread, the mesh surface) say so in their row instead of stopping the run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for p in (str(HERE), str(ROOT)):
    if p not in sys.path:
        sys.path.insert(0, p)

# the kernels are single-threaded and the matrices tiny: BLAS threads would only spin and
# count in the process's CPU time (set before numpy loads; a user's own setting wins)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from haptic_model import load_preset, simulate  # noqa: E402
from haptic_model.simulation import NCOL, Engine  # noqa: E402

# the mesh variants: the same task on a mesh instead of the analytic surface.
# box: the paper preset's path on the top face of a box mesh at the plane's height (z = -0.10);
# icosphere: the sphere preset's sphere as a mesh (same centre and radius).
BOX_OVERRIDES = [
    'surface.kind="mesh"',
    'surface.mesh_primitive="box"',
    "surface.center=[0.16, 0.0, -0.18]",
    "surface.mesh_scale=0.08",
]
MESH_OVERRIDES = [
    'surface.kind="mesh"',
    'surface.mesh_primitive="icosphere"',
    "surface.center=[0.16, 0.0, -0.16]",
    "surface.mesh_scale=0.06",
]


class Table:
    def __init__(self):
        self.rows: list[dict] = []

    def add(self, name, value=None, unit="", target=None, note="", fmt="{:.3g}", cpu=None):
        """target: None or (op, bound) with op '<=' or '>='; cpu: the same figure measured in
        process CPU time (what the code costs when the machine is shared)."""
        met = None
        if target is not None and isinstance(value, (int, float)) and math.isfinite(value):
            op, bound = target
            met = value <= bound if op == "<=" else value >= bound
        row = {
            "figure": name,
            "value": value,
            "unit": unit,
            "target": f"{target[0]} {target[1]:g}" if target else "",
            "met": met,
            "cpu": cpu,
            "note": note,
        }
        row["_text"] = (
            fmt.format(value)
            if isinstance(value, (int, float))
            else ("n/a" if value is None else str(value))
        )
        row["_cpu"] = fmt.format(cpu) if isinstance(cpu, (int, float)) else "-"
        self.rows.append(row)
        print(f"  {name}: {row['_text']} {unit} {note}".rstrip(), file=sys.stderr, flush=True)
        return row

    def render(self) -> str:
        head = ["figure", "value", "unit", "target", "met", "cpu", "note"]
        body = [
            [
                r["figure"],
                r["_text"],
                r["unit"],
                r["target"] or "-",
                {True: "yes", False: "NO", None: "-"}[r["met"]],
                r["_cpu"],
                r["note"],
            ]
            for r in self.rows
        ]
        widths = [max(len(head[i]), *(len(b[i]) for b in body)) for i in range(len(head) - 1)]
        align = ["<", ">", "<", "<", "<", ">"]

        def line(cells):
            parts = [f"{c:{a}{w}}" for c, a, w in zip(cells, align, widths)]
            return "  ".join(parts + [cells[-1]]).rstrip()

        out = [line(head), "  ".join("-" * w for w in widths) + "  " + "-" * 4]
        out += [line(b) for b in body]
        return "\n".join(out)

    def as_json(self) -> list[dict]:
        return [{k: v for k, v in r.items() if not k.startswith("_")} for r in self.rows]


def median_time(fn, repeats: int, setup=None) -> tuple[float, float]:
    """Median wall time and median process CPU time of fn() over repeats (setup() untimed
    before each)."""
    ts, cs = [], []
    for _ in range(repeats):
        if setup is not None:
            setup()
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    return statistics.median(ts), statistics.median(cs)


def cpu_model() -> str:
    """The processor's model name (Linux /proc/cpuinfo): the figures depend on it, and the
    machines a project runs on change."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return " ".join(line.split(":", 1)[1].split())
    except OSError:
        pass
    return "cpu ?"


def short_error(exc: BaseException) -> str:
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {msg}"[:110]


# ----------------------------------------------------------------------------- figures


def bench_headless(tab: Table, repeats: int) -> tuple[float, float]:
    cfg = load_preset("paper")
    simulate(cfg, duration=0.05)  # warm-up: load the compiled loop
    wall, cpu = median_time(lambda: simulate(cfg), repeats)
    tab.add(
        "paper 10 s headless: simulate() wall",
        wall * 1e3,
        "ms",
        ("<=", 33.3),
        f"median of {repeats}",
        cpu=cpu * 1e3,
    )
    tab.add(
        "paper 10 s headless: real-time factor",
        cfg.sim.duration / wall,
        "x",
        (">=", 300.0),
        fmt="{:.0f}",
        cpu=cfg.sim.duration / cpu,
    )
    n = int(round(cfg.sim.duration / cfg.sim.dt))
    tab.add(
        "paper 10 s headless: us per control step",
        wall / n * 1e6,
        "us",
        ("<=", 3.33),
        "simulate() / steps (set-up and copies incl.)",
        fmt="{:.2f}",
        cpu=cpu / n * 1e6,
    )
    return wall, cpu


def step_cost(cfg, n: int, repeats: int) -> tuple[float, float]:
    """Median (wall, CPU) seconds per control step of Engine.step (the compiled loop only)."""
    eng = Engine(cfg, capacity=n)
    eng.step(20)  # warm-up
    eng.reset()

    def go():
        done = eng.step(n)
        if done < n:
            raise RuntimeError(f"stopped after {done} of {n} steps: {eng.diverged}")

    wall, cpu = median_time(go, repeats, setup=eng.reset)
    return wall / n, cpu / n


def bench_steps(tab: Table, repeats: int, n: int) -> None:
    cases = [
        ("free motion (free-motion)", "free-motion", []),
        ("plane contact (paper)", "paper", []),
        ("roughness + spatial texture (texture)", "texture", []),
        ("sphere (sphere)", "sphere", []),
        ("mesh box (paper path, kind=mesh)", "paper", BOX_OVERRIDES),
        ("mesh icosphere (sphere + kind=mesh)", "sphere", MESH_OVERRIDES),
        ("guided, two devices (guided)", "guided", []),
    ]
    cost = {}
    for label, preset, ov in cases:
        key = preset if not ov else ("mesh" if ov is BOX_OVERRIDES else "mesh_sphere")
        try:
            cfg = load_preset(preset, overrides=ov)
            c, cpu = step_cost(cfg, n, repeats)
            cost[key] = (c, cpu)
            tab.add(
                f"us per control step: {label}",
                c * 1e6,
                "us",
                note=f"{n} steps",
                fmt="{:.2f}",
                cpu=cpu * 1e6,
            )
        except Exception as exc:  # the mesh kind may not exist yet: say so and go on
            tab.add(f"us per control step: {label}", "error", "", note=short_error(exc))
    if "mesh" in cost and "paper" in cost:
        tab.add(
            "ratio mesh / plane per step (same path)",
            cost["mesh"][0] / cost["paper"][0],
            "x",
            ("<=", 2.0),
            fmt="{:.2f}",
            cpu=cost["mesh"][1] / cost["paper"][1],
        )
    else:
        tab.add("ratio mesh / plane per step", None, "x", ("<=", 2.0), note="mesh row failed")
    if "mesh_sphere" in cost and "sphere" in cost:
        tab.add(
            "ratio icosphere mesh / analytic sphere per step",
            cost["mesh_sphere"][0] / cost["sphere"][0],
            "x",
            fmt="{:.2f}",
            cpu=cost["mesh_sphere"][1] / cost["sphere"][1],
            note="each on_surface step projects X_d: 12 more surface calls",
        )
    return cost


# a 3-link arm of the PHANToM's lengths and masses (Table 1 of the paper): base yaw about z,
# the proximal link l1 (coupler and body df) and the distal link l2 (link a) about y, capsules,
# a motor on each joint; 1 ms steps, MuJoCo's default integrator, no contact
MJCF_ARM = """
<mujoco model="phantom-like 3-link arm">
  <option timestep="0.001" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="base">
      <joint name="yaw" type="hinge" axis="0 0 1" damping="5e-4"/>
      <geom type="capsule" fromto="0 0 -0.03 0 0 0.03" size="0.02" mass="0.2214"/>
      <body name="proximal">
        <joint name="shoulder" type="hinge" axis="0 1 0" damping="5e-4"/>
        <geom type="capsule" fromto="0 0 0 0.1397 0 0" size="0.006" mass="0.121"/>
        <body name="distal" pos="0.1397 0 0">
          <joint name="elbow" type="hinge" axis="0 1 0" damping="5e-4"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.1397" size="0.005" mass="0.0175"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="yaw" ctrlrange="-2 2"/>
    <motor joint="shoulder" ctrlrange="-2 2"/>
    <motor joint="elbow" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
"""


def mujoco_step_cost(n: int, repeats: int, integrator: str | None = None):
    """Median (wall, CPU) seconds per ``mj_step`` of :data:`MJCF_ARM`, driven from Python:
    set ctrl, call mj_step, n times. None when mujoco is not installed."""
    try:
        import mujoco
    except ImportError:
        return None
    xml = (
        MJCF_ARM
        if integrator is None
        else MJCF_ARM.replace('timestep="0.001"', f'timestep="0.001" integrator="{integrator}"')
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    ctrl = data.ctrl
    tau = np.array([0.02, 0.1, 0.03])

    def go():
        mujoco.mj_resetData(model, data)
        for k in range(n):
            ctrl[:] = tau * math.sin(1e-3 * k)  # a changing torque, as a controller gives
            mujoco.mj_step(model, data)

    go()
    wall, cpu = median_time(go, repeats)
    return wall / n, cpu / n


def scenario_cost(preset: str, repeats: int) -> tuple[float, float, float]:
    """Median (wall, CPU) seconds per control step over the preset's whole run (its
    ``sim.duration``: approach, contact and sliding, as a user runs it), and the RK4
    sub-steps per control step the run needed (both stations)."""
    cfg = load_preset(preset)
    n = int(round(cfg.sim.duration / cfg.sim.dt))
    wall, cpu = step_cost(cfg, n, repeats)
    eng = Engine(cfg, capacity=n)
    eng.step(n)
    return wall, cpu, eng.substeps_done / n


def bench_real_time(tab: Table, repeats: int, n: int) -> None:
    """Real-time factor of each preset's whole run and the ratio engine / MuJoCo mj_step per
    control step."""
    targets = {"paper": 1000.0, "texture": 300.0, "guided": 300.0}
    mj = mujoco_step_cost(n, repeats)
    if mj is None:
        tab.add(
            "MuJoCo mj_step (3-link arm, 1 ms)",
            "skipped",
            "",
            note="mujoco is not installed: pip install 'haptic-lab[bench]' (or mujoco)",
        )
    else:
        tab.add(
            "MuJoCo mj_step (3-link arm, 1 ms, Euler)",
            mj[0] * 1e6,
            "us",
            note=f"{n} steps driven from Python (ctrl + mj_step)",
            fmt="{:.2f}",
            cpu=mj[1] * 1e6,
        )
        rk = mujoco_step_cost(n, repeats, "RK4")
        tab.add(
            "MuJoCo mj_step (3-link arm, 1 ms, RK4)",
            rk[0] * 1e6,
            "us",
            note="the same arm with MuJoCo's RK4",
            fmt="{:.2f}",
            cpu=rk[1] * 1e6,
        )
    for preset, bound in targets.items():
        try:
            wall, cpu, subs = scenario_cost(preset, repeats)
        except Exception as exc:
            tab.add(f"{preset}: real-time factor", "error", "x", note=short_error(exc))
            continue
        cfg = load_preset(preset)
        dt = cfg.sim.dt
        tab.add(
            f"{preset}: real-time factor (compiled loop, whole run)",
            dt / wall,
            "x",
            (">=", bound),
            f"{cfg.sim.duration:g} s; {subs:.2f} RK4 sub-steps per control step",
            fmt="{:.0f}",
            cpu=dt / cpu,
        )
        if mj is not None:
            tab.add(
                f"{preset}: engine / MuJoCo time per control step",
                wall / mj[0],
                "x",
                ("<=", 0.5),
                "Euler mj_step",
                fmt="{:.2f}",
                cpu=cpu / mj[1],
            )


def bench_cli(tab: Table, repeats: int) -> None:
    exe = Path(sys.executable).parent / "haptic-lab"
    cmd = (
        [str(exe), "run", "paper"]
        if exe.exists()
        else [sys.executable, "-m", "haptic_lab", "run", "paper"]
    )
    env = dict(os.environ)

    def go():
        r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
        if r.returncode != 0:
            last = (r.stderr.strip().splitlines() or [""])[-1]
            raise RuntimeError(f"`haptic-lab run paper` exited {r.returncode}: {last}")

    def child_cpu() -> float:
        try:
            import resource
        except ImportError:  # not POSIX
            return math.nan
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        return ru.ru_utime + ru.ru_stime

    try:
        go()  # warm-up: page cache, numba cache index
        walls, cpus = [], []
        for _ in range(repeats):
            c0, t0 = child_cpu(), time.perf_counter()
            go()
            walls.append(time.perf_counter() - t0)
            cpus.append(child_cpu() - c0)
        tab.add(
            "CLI `haptic-lab run paper` (process start incl.)",
            statistics.median(walls),
            "s",
            ("<=", 1.5),
            f"median of {repeats}; cpu = the child's",
            fmt="{:.2f}",
            cpu=statistics.median(cpus),
        )
    except Exception as exc:
        tab.add(
            "CLI `haptic-lab run paper` (process start incl.)",
            "error",
            "s",
            ("<=", 1.5),
            short_error(exc),
        )


def bench_memory(tab: Table) -> None:
    import tracemalloc

    cfg = load_preset("paper")
    rows = int(round(60.0 / cfg.sim.dt))
    theory = rows * NCOL * 8
    tab.add(
        "log memory per simulated minute (rows x cols x 8)",
        theory / 1e6,
        "MB",
        note=f"{rows} rows x {NCOL} columns x 8 B",
        fmt="{:.2f}",
    )
    simulate(cfg, duration=0.05)
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        run = simulate(cfg, duration=60.0)
        cur, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    kept = sum(a.nbytes for a in run.columns.values())
    tab.add(
        "simulate(60 s): tracemalloc peak",
        (peak - base) / 1e6,
        "MB",
        note=f"{(peak - base) / theory:.1f}x the log",
        fmt="{:.2f}",
    )
    tab.add(
        "simulate(60 s): retained by the Run",
        (cur - base) / 1e6,
        "MB",
        note=f"columns {kept / 1e6:.2f} MB",
        fmt="{:.2f}",
    )


def bench_reference(tab: Table, engine_10s: tuple[float, float], seconds: float) -> None:
    try:
        from haptic_model.reference import simulate_reference
    except ImportError as exc:
        tab.add(
            "stiff reference (scipy) vs engine",
            "missing",
            "",
            note=f"haptic_model.reference.simulate_reference: {short_error(exc)}",
        )
        return
    cfg = load_preset("paper")
    try:
        c0, t0 = time.process_time(), time.perf_counter()
        simulate_reference(cfg, duration=seconds)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    except Exception as exc:
        tab.add("stiff reference (scipy) vs engine", "error", "", note=short_error(exc))
        return
    tab.add(
        f"stiff reference: wall for {seconds:g} s of paper",
        wall,
        "s",
        note="1 run (slow)",
        fmt="{:.2f}",
        cpu=cpu,
    )
    per_s = [v / cfg.sim.duration for v in engine_10s]
    tab.add(
        "ratio reference / engine per simulated s",
        wall / seconds / per_s[0],
        "x",
        fmt="{:.0f}",
        cpu=cpu / seconds / per_s[1],
    )


def bench_numpy(tab: Table, repeats: int, compiled_free: tuple[float, float] | None) -> None:
    import numpy_step as ns

    from haptic_model import Phantom

    cfg = load_preset("free-motion")
    dev = Phantom(cfg.device)
    q = np.array([0.1, 0.3, 0.5])
    qd = np.array([0.5, -0.3, 0.2])
    tau = np.array([0.05, 0.1, -0.05])
    a = ns.rk4_hold(dev, q, qd, tau, cfg.sim.dt, cfg.sim.substeps)
    b = ns.compiled_rk4_hold(dev, q, qd, tau, cfg.sim.dt, cfg.sim.substeps)
    diff = max(float(np.max(np.abs(a[0] - b[0]))), float(np.max(np.abs(a[1] - b[1]))))
    n = 300
    ns.control_step(dev, q, qd, tau, cfg.sim.dt, cfg.sim.substeps)

    def go():
        s = (q, qd)
        for _ in range(n):
            qn, qdn, _, _ = ns.control_step(dev, s[0], s[1], tau, cfg.sim.dt, cfg.sim.substeps)
            s = (qn, qdn)

    per, per_cpu = (v / n for v in median_time(go, repeats))
    tab.add(
        "numpy plant step (free motion, RK4 x2)",
        per * 1e6,
        "us",
        note=f"bench/numpy_step.py; |diff vs compiled| = {diff:.1e}",
        fmt="{:.0f}",
        cpu=per_cpu * 1e6,
    )
    if compiled_free:
        tab.add(
            "ratio numpy plant step / compiled full step",
            per / compiled_free[0],
            "x",
            note="compiled step includes controller + log",
            fmt="{:.0f}",
            cpu=per_cpu / compiled_free[1],
        )


def bench_simthread(tab: Table, seconds: float) -> None:
    name = "live SimThread at 1x: share of a core"
    try:  # the installed package, else this checkout's app/ (an editable install)
        try:
            from haptic_lab.simthread import SimThread
        except ModuleNotFoundError:
            from app.simthread import SimThread
    except Exception as exc:
        tab.add(name, None, "%", note=f"n/a: app.simthread not importable ({short_error(exc)})")
        return
    try:
        th = SimThread(load_preset("paper"))
        th.set_speed(1.0)
        th.start()
        time.sleep(0.3)  # let it anchor
        c0, w0, k0 = time.process_time(), time.perf_counter(), th.status()["k"]
        time.sleep(seconds)
        c1, w1 = time.process_time(), time.perf_counter()
        st = th.status()
        th.stop()
    except Exception as exc:
        tab.add(name, None, "%", note=f"n/a: {short_error(exc)}")
        return
    share = (c1 - c0) / (w1 - w0) * 100.0
    steps = st["k"] - k0
    extra = f"; error: {st['error'].strip().splitlines()[-1]}" if st.get("error") else ""
    tab.add(
        name,
        share,
        "%",
        note=f"process CPU over {w1 - w0:.1f} s wall, "
        f"{steps / (w1 - w0) * 1e-3:.2f} k steps/s{extra}",
        fmt="{:.2f}",
    )


# ----------------------------------------------------------------------------- main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, shorter runs")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--"]:  # `haptic-lab bench -- --quick`
        argv = argv[1:]
    args = ap.parse_args(argv)
    rep = 2 if args.quick else 5
    t_start = time.perf_counter()
    tab = Table()
    print("warming up the compiled kernels ...", file=sys.stderr, flush=True)
    for preset in ("paper", "free-motion", "sphere", "guided"):
        simulate(load_preset(preset), duration=0.05)

    engine = bench_headless(tab, rep)
    bench_cli(tab, 3 if args.quick else 5)
    cost = bench_steps(tab, rep, 2000 if args.quick else 5000)
    for fn in (
        lambda: bench_real_time(tab, rep, 2000 if args.quick else 5000),
        lambda: bench_memory(tab),
        lambda: bench_reference(tab, engine, 0.5 if args.quick else 1.0),
        lambda: bench_numpy(tab, rep, cost.get("free-motion")),
        lambda: bench_simthread(tab, 1.5 if args.quick else 3.0),
    ):
        try:
            fn()
        except Exception as exc:  # one broken figure must not hide the others
            traceback.print_exc()
            tab.add("(bench error)", "error", note=short_error(exc))

    print()
    load = "/".join(f"{v:.1f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    print(
        f"haptic-lab bench ({'quick, ' if args.quick else ''}median of {rep} unless noted; "
        f"{cpu_model()}, {os.cpu_count()} cores, load average {load}; "
        f"python {sys.version.split()[0]}; "
        f"{time.perf_counter() - t_start:.0f} s)"
    )
    print(
        "value: wall clock (targets judge it); cpu: the same from process CPU time, lower "
        "when the machine is shared"
    )
    print(tab.render())
    if args.json:
        from haptic_model.simulation import atomic_write_text

        atomic_write_text(
            Path(args.json),
            json.dumps(
                {"quick": args.quick, "repeats": rep, "cpu": cpu_model(), "figures": tab.as_json()},
                indent=2,
            )
            + "\n",
        )
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
