"""Cold compile of the 1 kHz kernels: ``python bench/compile.py [--runs N] [--top K]``.

Each run compiles :func:`haptic_model.simulation.warm_up` in a child process with a fresh,
empty cache (its own ``XDG_CACHE_HOME``, so nothing is shared with other checkouts or
sessions), then loads it again in a second child from that cache (the warm start every later
process sees). Printed: the cold compile's wall and CPU time (median over the runs), the
kernels and signatures compiled and cached, where the CPU time goes (numba's passes, its
Python-side lowering, LLVM's optimisation and machine code), the kernels that cost most
(their own time, the compiles of their callees not included), how many LLVM modules each
callee is optimised in again (numba links every callee's module into each caller's and
optimises the whole), and the warm load time.

The figures are CPU seconds of the compiling thread unless marked wall: on a shared machine
the wall time mostly says how busy it is. The time of each stage is measured with numba's
event API (``numba:compile``, ``numba:run_pass``) and timers around numba's lowering and
LLVM calls; the timers cost a few per cent.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


# -- the child: one cold compile (or warm load) with timers --------------------------------


def _kernel_name(dispatcher) -> str:
    f = dispatcher.py_func
    return f"{f.__module__.rsplit('.', 1)[-1]}.{f.__qualname__}"


def _install_timers():
    """Timers on the stages of numba's compile; returns (self_time, calls, linked, compiled):
    CPU seconds and call counts by (kernel, stage) (each stage's own time, what it calls
    not included), the libraries each finalized library links (transitively), and the
    signatures compiled by kernel."""
    from numba.core import caching, codegen, lowering
    from numba.core import event as ev

    clock = time.thread_time
    stack: list[list] = []  # [kernel, stage, t0, time of the nested stages]
    self_time: dict = collections.defaultdict(float)
    calls: collections.Counter = collections.Counter()
    linked: dict[str, set] = {}
    compiled: dict[str, list] = collections.defaultdict(list)

    def kernel() -> str:
        for frame in reversed(stack):
            if frame[1] == "compile":
                return frame[0]
        return "(outside a compile)"

    def push(name: str, stage: str) -> None:
        stack.append([name, stage, clock(), 0.0])

    def pop() -> None:
        name, stage, t0, nested = stack.pop()
        took = clock() - t0
        self_time[(name, stage)] += took - nested
        calls[(name, stage)] += 1
        if stack:
            stack[-1][3] += took

    def timed(cls, method: str, stage: str) -> None:
        inner = getattr(cls, method)

        def wrapper(*args, **kwargs):
            push(kernel(), stage)
            try:
                return inner(*args, **kwargs)
            finally:
                pop()

        setattr(cls, method, wrapper)

    timed(lowering.Lower, "lower", "lowering (numba, Python)")
    timed(lowering.Lower, "create_cpython_wrapper", "Python wrapper lowering")
    timed(lowering.Lower, "create_cfunc_wrapper", "cfunc wrapper lowering")
    timed(codegen.CPUCodeLibrary, "_optimize_functions", "LLVM function passes")
    timed(codegen.CPUCodeLibrary, "_optimize_final_module", "LLVM module passes")
    timed(codegen.JITCodeLibrary, "_finalize_specific", "LLVM machine code")
    timed(caching.Cache, "save_overload", "cache save")
    timed(caching.Cache, "load_overload", "cache load")

    finalize = codegen.CPUCodeLibrary.finalize

    def finalize_and_record(self):
        seen, todo = set(), list(self._linking_libraries)
        while todo:
            lib = todo.pop()
            if lib.name not in seen:
                seen.add(lib.name)
                todo.extend(lib._linking_libraries)
        linked[self.name] = seen
        return finalize(self)

    codegen.CPUCodeLibrary.finalize = finalize_and_record

    class Timer(ev.Listener):
        def __init__(self, kind: str):
            self.kind = kind

        def on_start(self, event):
            if self.kind == "compile":
                name = _kernel_name(event.data["dispatcher"])
                compiled[name].append(str(event.data["args"]))
                push(name, "compile")
            else:
                push(kernel(), "pass " + event.data["name"].split(" [")[0])

        def on_end(self, event):
            pop()

    ev.register("numba:compile", Timer("compile"))
    ev.register("numba:run_pass", Timer("pass"))
    return self_time, calls, linked, compiled


def child(mode: str) -> None:
    sys.path.insert(0, str(ROOT))
    t0, c0 = time.perf_counter(), time.process_time()
    timers = _install_timers() if mode == "cold" else None
    from haptic_model import jit
    from haptic_model.simulation import warm_up

    t1, c1, tt1 = time.perf_counter(), time.process_time(), time.thread_time()
    warm_up()
    t2, c2, tt2 = time.perf_counter(), time.process_time(), time.thread_time()
    folder = jit.cache_dir()
    out = {
        "mode": mode,
        "jit": jit.JIT,
        "import_wall": t1 - t0,
        "import_cpu": c1 - c0,
        "wall": t2 - t1,
        "cpu": c2 - c1,
        "thread_cpu": tt2 - tt1,
        "cached_kernels": len(list(folder.rglob("*.nbi"))),
        "cached_signatures": len(list(folder.rglob("*.nbc"))),
        "cache_bytes": sum(f.stat().st_size for f in folder.rglob("*.nb[ic]")),
    }
    if timers is not None:
        self_time, calls, linked, compiled = timers
        stages: dict = collections.defaultdict(float)
        by_kernel: dict = collections.defaultdict(lambda: collections.defaultdict(float))
        for (name, stage), s in self_time.items():
            stages[stage] += s
            by_kernel[name][stage] += s
        optimised_in = collections.Counter(n for deps in linked.values() for n in deps)
        out.update(
            stages=dict(stages),
            stage_calls={st: sum(c for (_, s), c in calls.items() if s == st) for st in stages},
            kernels={k: dict(v) for k, v in by_kernel.items()},
            signatures=dict(compiled),
            optimised_again=dict(optimised_in),
        )
    print(json.dumps(out))


# -- the parent: fresh caches, children, the table ------------------------------------------


def run_child(mode: str, cache_home: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "HAPTIC_LAB_NO_JIT")}
    env.update(XDG_CACHE_HOME=cache_home, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--child", mode],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        sys.exit(f"the {mode} child failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2, help="cold compiles, each with a fresh cache")
    ap.add_argument("--top", type=int, default=12, help="kernels listed")
    ap.add_argument("--json", help="write every run's figures here")
    ap.add_argument("--child", choices=("cold", "warm"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child)
        return
    colds, warms = [], []
    for i in range(args.runs):
        with tempfile.TemporaryDirectory(prefix="haptic-lab-compile-") as home:
            t = time.strftime("%H:%M:%S")
            colds.append(run_child("cold", home))
            warms.append(run_child("warm", home))
            load = os.getloadavg()[0]
            c, w = colds[-1], warms[-1]
            print(
                f"run {i + 1} ({t}, load {load:.1f}): cold {c['cpu']:.1f} s CPU "
                f"({c['wall']:.1f} s wall), warm load {w['cpu']:.2f} s CPU",
                flush=True,
            )
    if not colds[0]["jit"]:
        sys.exit("numba is not installed or HAPTIC_LAB_NO_JIT is set: nothing is compiled")
    med = statistics.median
    last = colds[-1]
    opt = os.environ.get("NUMBA_OPT", "default")
    print(f"\ncold compile of warm_up(), median of {len(colds)} (NUMBA_OPT {opt}):")
    print(
        f"  CPU  {med(c['cpu'] for c in colds):7.1f} s   (runs: "
        + ", ".join(f"{c['cpu']:.1f}" for c in colds)
        + ")"
    )
    print(
        f"  wall {med(c['wall'] for c in colds):7.1f} s   load average now {os.getloadavg()[0]:.1f}"
    )
    nsig = sum(len(v) for v in last["signatures"].values())
    multi = {k: v for k, v in last["signatures"].items() if len(v) > 1}
    print(
        f"  {len(last['signatures'])} dispatchers compiled, {nsig} signatures; cached: "
        f"{last['cached_kernels']} kernels, {last['cached_signatures']} signatures, "
        f"{last['cache_bytes'] / 1e6:.1f} MB"
    )
    if multi:
        print(
            "  compiled for more than one signature: "
            + ", ".join(f"{k} ({len(v)})" for k, v in sorted(multi.items()))
        )
    print(
        f"warm load (import + warm_up from the cache): "
        f"{med(w['import_cpu'] + w['cpu'] for w in warms):.2f} s CPU, "
        f"warm_up alone {med(w['cpu'] for w in warms):.2f} s CPU "
        f"({med(w['wall'] for w in warms):.2f} s wall)"
    )

    total = sum(last["stages"].values())
    print(f"\nwhere the CPU goes (run {len(colds)}; {total:.1f} s timed):")
    passes = {k: v for k, v in last["stages"].items() if k.startswith("pass ")}
    rows = {k: v for k, v in last["stages"].items() if not k.startswith("pass ")}
    rows["numba: type inference"] = passes.pop("pass nopython_type_inference", 0.0)
    rows["numba: other passes"] = sum(passes.values())
    rows["compile (bookkeeping)"] = rows.pop("compile", 0.0)
    for name, s in sorted(rows.items(), key=lambda kv: -kv[1]):
        n = last["stage_calls"].get(name)
        print(f"  {s:6.1f} s {100 * s / total:4.0f} %  {name}" + (f" ({n})" if n else ""))

    print(f"\nkernels by their own compile time (top {args.top}; CPU s):")
    print(f"  {'total':>6} {'infer':>6} {'lower':>6} {'LLVM':>6}  optimised in  kernel")
    for name, st in sorted(last["kernels"].items(), key=lambda kv: -sum(kv[1].values()))[
        : args.top
    ]:
        llvm = sum(v for k, v in st.items() if k.startswith("LLVM"))
        lower = sum(v for k, v in st.items() if "lowering" in k)
        short = name.rsplit(".", 1)[-1]
        again = last["optimised_again"].get(short, 0)
        print(
            f"  {sum(st.values()):6.2f} {st.get('pass nopython_type_inference', 0):6.2f} "
            f"{lower:6.2f} {llvm:6.2f}  {again + 1:5d}         {name}"
        )
    most = sorted(last["optimised_again"].items(), key=lambda kv: -kv[1])[:6]
    print(
        "LLVM modules a callee is optimised in (its own and each caller's, transitively): "
        + ", ".join(f"{k} {v + 1}" for k, v in most)
    )
    if args.json:
        Path(args.json).write_text(json.dumps({"cold": colds, "warm": warms}, indent=1) + "\n")


if __name__ == "__main__":
    main()
