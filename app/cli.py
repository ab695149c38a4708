"""``haptic-lab``: the command line.

    haptic-lab                         serve the lab (same as ``haptic-lab serve paper``)
    haptic-lab serve [PRESET] [--host H] [--port P]
    haptic-lab run PRESET_OR_PATH [--duration S] [--set key=value ...] [--csv out.csv] [--force]
    haptic-lab presets
    haptic-lab sweep PRESET --grid t_b=0.25:2:0.25 --grid alpha0=1.01,1.5 [--csv sweep.csv]
    haptic-lab report PRESET_OR_PATH --out DIR [--force] [--replay]
    haptic-lab compare PRESET_OR_PATH --out DIR [--laws tbg hybrid ...] [--force]
    haptic-lab compile
    haptic-lab bench [--quick] [--json PATH]

Every bad input is one line on stderr, ``haptic-lab: error: ...`` naming the parameter or path,
the value and what is allowed, with exit code 2 and no file written. Outputs are checked before
any simulation (folder, writability, not an input, not each other) and an existing output is
replaced only with ``--force``. Exit codes: 0 done, 1 a run diverged (``run``, ``report``),
2 bad input, 130 interrupted (Ctrl-C; an interrupted sweep writes its finished rows, marked
incomplete).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

#: native thread pools limited to one thread unless the environment says otherwise: set before
#: numpy (and scipy, each with its own OpenBLAS) is first imported, or the pools' idle threads
#: spin beside every small matrix product of the lab and the runs (3x3 matrices gain nothing)
NATIVE_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
for _var in NATIVE_THREAD_VARS:
    os.environ.setdefault(_var, "1")

#: a headless run shows a progress bar (stderr, terminal only) once it has taken this long [s]
PROGRESS_AFTER = 3.0
MAX_DURATION = 3600.0  # [s], as sim.duration
COMMANDS = ("serve", "run", "presets", "sweep", "report", "compare", "compile", "bench")


class UsageError(Exception):
    """A bad command line (argparse's complaint), printed as one line."""


class Parser(argparse.ArgumentParser):
    """argparse without the usage dump: an error is one line (see :func:`main`)."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        import re

        m = re.match(r"argument [^:]+: (--.*)$", message)  # our own type messages name it
        raise UsageError(
            m.group(1)
            if m
            else f"{message} (see 'haptic-lab {self.prog.split()[-1]} --help')"
            if " " in self.prog
            else f"{message} (see 'haptic-lab --help')"
        )


def _say(line: str) -> None:
    print(f"haptic-lab: {line}", file=sys.stderr, flush=True)


def one_line(msg: object) -> str:
    """A message (``str(msg)``: a string or an exception) on one line (its lines joined by
    '; ')."""
    parts = [p.strip() for p in str(msg).splitlines() if p.strip()]
    return "; ".join(parts) or "(no message)"


# ----------------------------------------------------------------------------- value types


def duration_arg(text: str) -> float:
    """--duration: a finite number of seconds in (0, 3600] (the lower bound, one control
    step, is checked against the preset's sim.dt once it is loaded)."""
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and 0.0 < v <= MAX_DURATION):
        raise argparse.ArgumentTypeError(
            f"--duration {text!r} is not allowed: a number of seconds, at least one control "
            f"step (sim.dt, 0.001 s in the bundled presets) and at most {MAX_DURATION:g} s"
        )
    return v


def workers_arg(text: str) -> int:
    from haptic_model.sweep import check_workers, max_workers

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--workers {text!r} is not allowed: an integer in [1, {max_workers()}] (processes)"
        ) from None
    try:
        check_workers(v)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return v


def port_arg(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = -1
    if not 1 <= v <= 65535:
        raise argparse.ArgumentTypeError(
            f"--port {text!r} is not allowed: an integer in [1, 65535] (TCP port)"
        )
    return v


def _check_duration(duration: float | None, cfg) -> None:
    if duration is not None and duration < cfg.sim.dt:
        raise ValueError(
            f"--duration {duration!r} is too short: the minimum is one control "
            f"step, sim.dt = {cfg.sim.dt!r} s (and the maximum {MAX_DURATION:g} s)"
        )


# ----------------------------------------------------------------------------- run


def simulate_with_progress(cfg, duration: float | None = None, progress: bool = False):
    """:func:`haptic_model.simulate`, stepping the engine in chunks with a tqdm bar on stderr
    once the run has taken :data:`PROGRESS_AFTER` seconds (the same Run, bit for bit: the
    engine keeps its state between chunks)."""
    import dataclasses

    from haptic_model.engine import Engine
    from haptic_model.simulation import simulate

    if not progress:
        return simulate(cfg, duration=duration)
    if duration is not None:
        cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, duration=float(duration)))
    dt = cfg.sim.dt
    n = int(round(cfg.sim.duration / dt))
    eng = Engine(cfg, capacity=n)
    chunk = max(50, n // 200)
    from tqdm import tqdm

    done = 0
    with tqdm(
        total=round(n * dt, 6),
        file=sys.stderr,
        delay=PROGRESS_AFTER,
        unit="s",
        desc="run",
        leave=False,
        dynamic_ncols=True,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s simulated "
        "[{elapsed}<{remaining}]",
    ) as bar:
        while done < n:
            k = eng.step(min(chunk, n - done))
            done += k
            bar.update(k * dt)
            if k == 0 or eng.diverged:
                break
    run = eng.run(share=True)  # the engine ends here: the Run may keep its log
    if done < n and run.diverged:
        run.meta["stopped_at"] = float(run.t[-1])
    return run


def cmd_run(args) -> int:
    from haptic_model.files import check_outputs
    from haptic_model.presets import input_files, load_preset, resolve_preset_path

    preset_file = resolve_preset_path(args.preset)
    cfg = load_preset(args.preset, overrides=args.set)
    _check_duration(args.duration, cfg)
    if args.csv is not None:
        csv_path = Path(args.csv)
        sidecar = csv_path.with_suffix(".toml") if csv_path.name else csv_path
        check_outputs(
            [("--csv", args.csv), ("--csv's preset sidecar", sidecar)],
            input_files(cfg, preset_file),
            force=args.force,
        )
    from haptic_model.sweep import load_kernels

    load_kernels(_say)
    try:
        run = simulate_with_progress(cfg, args.duration, progress=sys.stderr.isatty())
    except KeyboardInterrupt:
        _say("run interrupted: nothing written")
        return 130
    if len(run) == 0:
        raise ValueError(
            f"the run has no control step: duration {args.duration!r} s with "
            f"sim.dt = {cfg.sim.dt!r} s"
        )
    s = run.summary()
    print(
        f"preset {cfg.name!r}: {len(run)} control steps, {run.t[-1] + cfg.sim.dt:.3f} s "
        f"simulated at dt = {cfg.sim.dt} s"
    )
    print(
        f"  TBG from t0 = {s['t0']:.3f} s, t_b = {s['t_b']} s, alpha0 = {cfg.tbg.alpha0}, "
        f"delta = {cfg.tbg.delta}"
    )
    print(f"  |e(t0)|                 = {s['e_t0']:.3e} m")
    ratio = s["e_tb"] / s["e_tb_predicted"] if s["e_tb_predicted"] > 0 else float("nan")
    if math.isnan(s["e_tb"]):
        print(
            f"  |e(t0 + t_b)|           = (the run ended before t0 + t_b; TBG prediction "
            f"{s['e_tb_predicted']:.3e} m)"
        )
    else:
        print(
            f"  |e(t0 + t_b)|           = {s['e_tb']:.3e} m   (TBG prediction "
            f"{s['e_tb_predicted']:.3e} m, ratio {ratio:.2f})"
        )
    print(f"  max |e| after t_b+{s['settle']} s = {s['max_e_after']:.3e} m")
    print(f"  max |e_f| after t_b+{s['settle']} s (in contact) = {s['max_ef_after']:.3e} N")
    print(f"  peak |tau|              = {s['peak_tau']:.3f} N m")
    print(f"  phases seen             = {', '.join(s['phases'])}")
    if run.diverged:
        print(f"  DIVERGED at t = {run.t[-1]:.3f} s: {run.diverged}")
    if args.csv is not None:
        from haptic_model.run import sidecar_path

        path = run.to_csv(args.csv)
        print(f"wrote {path} and {sidecar_path(path)}")
    return 1 if run.diverged else 0


# ----------------------------------------------------------------------------- the others


def cmd_presets(args) -> int:
    from haptic_model.presets import list_presets

    rows = list_presets()
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return 0


def cmd_serve(args) -> int:
    from .server import serve

    return serve(args.preset, host=args.host, port=args.port)


def cmd_sweep(args) -> int:
    from haptic_model.sweep import main_sweep

    return main_sweep(args)


def cmd_report(args) -> int:
    from haptic_model.report import main_report

    rc = main_report(args)
    if getattr(args, "replay", False):  # the run again (deterministic), recorded for viser
        from haptic_model.presets import load_preset
        from haptic_model.simulation import simulate

        from .replay import write_replay

        run = simulate(
            load_preset(args.preset, overrides=list(args.set or [])), duration=args.duration
        )
        folder = write_replay(run, args.out)
        size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
        print(
            f"wrote {folder} ({size / 1e6:.1f} MB): serve it with "
            f"python -m http.server --directory {folder} and open http://127.0.0.1:8000/"
        )
    return rc


COMPARE_FILES = ("compare.csv", "compare.png", "compare.md")


def cmd_compare(args) -> int:
    from haptic_model.files import check_output_folder
    from haptic_model.presets import input_files, load_preset, resolve_preset_path

    preset_file = resolve_preset_path(args.preset)
    cfg = load_preset(args.preset, overrides=args.set)
    _check_duration(args.duration, cfg)
    check_output_folder(args.out, COMPARE_FILES, input_files(cfg, preset_file), args.force)
    from haptic_model.compare import main_compare

    return main_compare(args)


def cmd_compile(args) -> int:
    from haptic_model.sweep import load_kernels

    seconds, compiled = load_kernels(_say)
    if compiled:
        print(f"compiled the simulation kernels in {seconds:.1f} s (cached for later runs)")
    else:
        print(
            f"the simulation kernels were already compiled: loaded from the cache in "
            f"{seconds:.1f} s"
        )
    return 0


def bench_script() -> Path:
    """bench/run.py of the source checkout this package runs from."""
    return Path(__file__).resolve().parent.parent / "bench" / "run.py"


def cmd_bench(args) -> int:
    import runpy

    script = bench_script()
    if not script.is_file():
        raise ValueError(
            f"bench: {str(script)!r} is not there: the benchmarks are part of the "
            "source checkout, not of the installed package; run haptic-lab bench "
            "from a clone of the repository"
        )
    argv = (["--quick"] if args.quick else []) + (["--json", args.json] if args.json else [])
    mod = runpy.run_path(str(script), run_name="haptic_lab_bench")
    return int(mod["main"](argv) or 0)


# ----------------------------------------------------------------------------- parser


SET_HELP = (
    "override a preset value, section.key=value with the value in TOML, e.g. "
    "--set tbg.t_b=0.5 --set 'surface.kind=\"sphere\"' (repeatable; default: none)"
)
DURATION_HELP = (
    "seconds to simulate, from one control step (sim.dt) to 3600 s "
    "(default: the preset's sim.duration)"
)
FORCE_HELP = "replace outputs that exist already (default: refuse, naming them)"


def _preset_help(default: str | None = None) -> str:
    tail = f" (default: {default})" if default else ""
    return (
        "a bundled preset's name (see 'haptic-lab presets') or the path of a preset "
        ".toml file" + tail
    )


def build_parser() -> argparse.ArgumentParser:
    from haptic_model.sweep import MAX_RUNS, MAX_SECONDS

    p = Parser(
        prog="haptic-lab",
        description="Finite-time force-position control of a simulated PHANToM 1.0A "
        "(haptic guided exploration), in the browser and headless. Bad input is one line "
        "'haptic-lab: error: ...' with exit code 2.",
    )
    sub = p.add_subparsers(
        dest="command",
        metavar="COMMAND",
        help="serve (the default), run, presets, sweep, report, compare, "
        "compile, bench; 'haptic-lab COMMAND --help' for each",
    )

    s = sub.add_parser(
        "serve",
        help="serve the lab in the browser (the default command)",
        description="Serve the lab in the browser until Ctrl-C.",
    )
    s.add_argument("preset", nargs="?", default="paper", help=_preset_help("paper"))
    s.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default: 127.0.0.1, this machine only)",
    )
    s.add_argument(
        "--port",
        type=port_arg,
        default=8080,
        help="TCP port; a taken port moves to the next free one and says so (default: 8080)",
    )
    s.set_defaults(func=cmd_serve)

    r = sub.add_parser(
        "run",
        help="run a preset headless and print its finite-time summary",
        description="Run a preset headless and print its finite-time summary "
        "(error at t0 and t0 + t_b against the TBG prediction). A progress bar "
        "shows on stderr when it is a terminal and the run takes over "
        f"{PROGRESS_AFTER:g} s. Exit code 1 when the run diverged.",
    )
    r.add_argument("preset", help=_preset_help())
    r.add_argument("--duration", type=duration_arg, default=None, metavar="S", help=DURATION_HELP)
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)
    r.add_argument(
        "--csv",
        default=None,
        metavar="PATH",
        help="write the run to this CSV (one row per control step, SI units) and "
        "the preset that reproduces it beside it as PATH with .toml "
        "(default: write nothing)",
    )
    r.add_argument("--force", action="store_true", help=FORCE_HELP)
    r.set_defaults(func=cmd_run)

    ps = sub.add_parser(
        "presets",
        help="list the bundled presets",
        description="List the bundled presets, one line each.",
    )
    ps.set_defaults(func=cmd_presets)

    sw = sub.add_parser(
        "sweep",
        help="run a grid of parameter variants on every core",
        description="Run every combination of the --grid values (first key slowest) and "
        "write one CSV row per run. Columns carry their units in the header, as "
        "'name [unit]' (e.g. 'e_tb [m]', 'tbg.t_b [s]'); dimensionless columns have none. "
        "The cost (runs, estimated time and memory) is stated before starting; more than "
        f"{MAX_RUNS:,} runs or an estimated {MAX_SECONDS / 3600:g} h need --yes. Ctrl-C "
        "writes the finished rows, marked incomplete in a '#' first line, exit code 130.",
    )
    sw.add_argument("preset", help=_preset_help())
    sw.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=SPEC",
        help="values of one parameter: start:stop:step (stop included) or "
        "v1,v2,... ; KEY as in --set, a bare key is searched in every "
        "section (repeatable, at least one)",
    )
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)
    sw.add_argument("--duration", type=duration_arg, default=None, metavar="S", help=DURATION_HELP)
    sw.add_argument(
        "--csv",
        default="sweep.csv",
        metavar="PATH",
        help="the CSV to write, one row per run (default: sweep.csv)",
    )
    sw.add_argument("--force", action="store_true", help=FORCE_HELP)
    sw.add_argument(
        "--workers",
        type=workers_arg,
        default=None,
        metavar="N",
        help="processes, 1 to twice the cores; 1 runs in this process (default: all cores)",
    )
    sw.add_argument(
        "--yes",
        action="store_true",
        help=f"run a sweep over the caps ({MAX_RUNS:,} runs or an estimated "
        f"{MAX_SECONDS / 3600:g} h) without asking (default: refuse)",
    )
    sw.add_argument(
        "--dask",
        default=None,
        metavar="ADDRESS",
        help="run on an existing Dask distributed scheduler, e.g. "
        "tcp://10.0.0.5:8786 (default: a local process pool)",
    )
    sw.set_defaults(func=cmd_sweep)

    rp = sub.add_parser(
        "report",
        help="regenerate the paper's figures 3-9 (and 10, 11) from a preset",
        description="Run a preset and write into a folder: run.csv and run.toml, one PNG a "
        "figure and summary.md. Everything is written to a temporary folder and moved in at "
        "the end; files of the report that exist are replaced only with --force.",
    )
    rp.add_argument("preset", help=_preset_help())
    rp.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="folder to write into (created with its parents if missing; required)",
    )
    rp.add_argument("--duration", type=duration_arg, default=None, metavar="S", help=DURATION_HELP)
    rp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)
    rp.add_argument("--force", action="store_true", help=FORCE_HELP)
    rp.add_argument(
        "--replay",
        action="store_true",
        help="also write DIR/replay/: the run as a viser recording with the viser "
        "client, playable from any static file server (default: no replay)",
    )
    rp.set_defaults(func=cmd_report)

    cm = sub.add_parser(
        "compare",
        help="the same scenario under every control law",
        description="Run one preset under several control laws and write "
        "compare.csv, compare.png and compare.md into a folder; files that "
        "exist are replaced only with --force.",
    )
    cm.add_argument("preset", help=_preset_help())
    cm.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="folder to write compare.csv/.png/.md into (created if missing; required)",
    )
    cm.add_argument(
        "--laws",
        nargs="+",
        default=None,
        metavar="LAW",
        help="laws to run (default: tbg constant_alpha hybrid impedance)",
    )
    cm.add_argument("--duration", type=duration_arg, default=None, metavar="S", help=DURATION_HELP)
    cm.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=SET_HELP)
    cm.add_argument("--force", action="store_true", help=FORCE_HELP)
    cm.set_defaults(func=cmd_compare)

    c = sub.add_parser(
        "compile",
        help="compile (or load) the simulation kernels now",
        description="Compile the numba kernels (15-60 s the first time after "
        "an install or an edit; then they load from the cache), printing the "
        "seconds taken.",
    )
    c.set_defaults(func=cmd_compile)

    b = sub.add_parser(
        "bench",
        help="run the benchmarks of bench/run.py (source checkout)",
        description="Run bench/run.py of the source checkout: one table of "
        "speed figures against their targets.",
    )
    b.add_argument(
        "--quick", action="store_true", help="fewer repeats, shorter runs (default: full)"
    )
    b.add_argument(
        "--json",
        default=None,
        metavar="PATH",
        help="also write the figures as JSON to PATH (default: table only)",
    )
    b.set_defaults(func=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        parser = build_parser()
        if not argv or (argv[0] not in COMMANDS and argv[0] not in ("-h", "--help")):
            argv = ["serve"] + argv  # no command: serve (a bare preset name serves it)
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help
            return int(exc.code or 0)
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"haptic-lab: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except ValueError as exc:  # bad input: a clear message, no traceback
        print(f"haptic-lab: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path the user gave (a folder vanished, a disk full)
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"haptic-lab: error: {where}{one_line(exc.strerror or exc)}", file=sys.stderr)
        return 2
    except RecursionError:
        print("haptic-lab: error: input nested too deep to read", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("haptic-lab: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
