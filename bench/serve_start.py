"""How soon a new user's lab answers: ``python bench/serve_start.py [--runs N] [--cold-runs M]``.

Starts ``haptic-lab serve paper`` as a child process on a free loopback port and prints, per
case, the seconds from the process's start to

* the first HTTP 200 of the page (the issue asks: within 2 s, even with a cold kernel cache),
* the line saying the kernels are compiling or loading, and
* the line ``kernels ready``: the simulation runs from then on.

Cases: a cold kernel cache (a fresh ``XDG_CACHE_HOME``, so the kernels compile, as on a fresh
install or after an edit) and a warm one (this machine's cache, filled first). It also times
the first ``haptic-lab run paper`` with a cold cache: the seconds to its first line of output
(the "compiling" line) and to its end. Each figure is given as min / median / max over the
runs, with the load average, since the machine's load moves them.

The lab is the installed ``haptic_lab``; with ``HAPTIC_LAB_TEST_SOURCE=1`` (as for the tests)
this checkout's ``app`` is run instead.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = os.environ.get("HAPTIC_LAB_TEST_SOURCE", "") not in ("", "0")
MODULE = "app.cli" if SOURCE else "haptic_lab.cli"
LIMIT = 900.0  # [s] a case that takes longer than this is reported as failed


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def answers(port: int) -> bool:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as r:
            return r.status == 200
    except OSError:
        return False


class Child:
    """A child process whose output lines are time-stamped (seconds since its start)."""

    def __init__(self, args: list[str], env: dict[str, str]):
        self.t0 = time.perf_counter()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", MODULE, *args],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: list[tuple[float, str]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in iter(self.proc.stdout.readline, ""):
            self.lines.append((time.perf_counter() - self.t0, line.rstrip()))

    def when(self, text: str) -> float | None:
        """Seconds from the start to the first line holding ``text`` (None: not yet)."""
        return next((t for t, line in self.lines if text in line), None)

    def output(self) -> str:
        return "\n".join(line for _, line in self.lines)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(5)


def environment(cache_home: str | None) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("HAPTIC_LAB_NO_JIT", None)
    env.pop("NUMBA_CACHE_DIR", None)
    if cache_home is not None:
        env["XDG_CACHE_HOME"] = cache_home
    return env


def serve_once(cache_home: str | None) -> dict[str, float | None]:
    """One ``serve`` from start to ``kernels ready``: the seconds to each milestone."""
    port = free_port()
    child = Child(["serve", "paper", "--port", str(port)], environment(cache_home))
    first_http = None
    try:
        while time.perf_counter() - child.t0 < LIMIT:
            if child.proc.poll() is not None:
                raise RuntimeError(f"serve exited with {child.proc.returncode}:\n{child.output()}")
            if first_http is None and answers(port):
                first_http = time.perf_counter() - child.t0
            if first_http is not None and child.when("kernels ready") is not None:
                break
            time.sleep(0.02)
        else:
            raise RuntimeError(f"serve not ready after {LIMIT:.0f} s:\n{child.output()}")
        status = child.when("compiling") or child.when("loading")
        return {"http": first_http, "status": status, "ready": child.when("kernels ready")}
    finally:
        child.stop()


def run_once(cache_home: str) -> dict[str, float | None]:
    """One cold ``haptic-lab run paper``: seconds to its first line and to its end."""
    with tempfile.TemporaryDirectory() as out:
        child = Child(
            ["run", "paper", "--csv", str(Path(out) / "paper.csv")], environment(cache_home)
        )
        try:
            rc = child.proc.wait(LIMIT)
        finally:
            child.stop()
        if rc != 0:
            raise RuntimeError(f"run exited with {rc}:\n{child.output()}")
        first = child.lines[0][0] if child.lines else None
        return {"first_line": first, "end": time.perf_counter() - child.t0}


def spread(values: list[float | None]) -> str:
    v = [x for x in values if x is not None]
    if not v:
        return "n/a"
    return f"{min(v):6.2f} / {statistics.median(v):6.2f} / {max(v):6.2f} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="warm serves")
    ap.add_argument("--cold-runs", type=int, default=1, help="cold serves (and cold runs)")
    args = ap.parse_args()
    load = os.getloadavg()
    print(f"haptic-lab start-up ({MODULE}); load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")
    cold, cold_run = [], []
    for i in range(args.cold_runs):
        with tempfile.TemporaryDirectory() as home:
            cold.append(serve_once(home))
        with tempfile.TemporaryDirectory() as home:
            cold_run.append(run_once(home))
        print(f"  cold {i + 1}: serve {cold[-1]}, run {cold_run[-1]}", flush=True)
    serve_once(None)  # fill this machine's cache (compiles once if it is not already warm)
    warm = [serve_once(None) for _ in range(args.runs)]
    rows = [
        ("serve, cold cache: first HTTP 200", [c["http"] for c in cold], "<= 2 s"),
        ("serve, cold cache: 'compiling' line", [c["status"] for c in cold], ""),
        ("serve, cold cache: kernels ready", [c["ready"] for c in cold], ""),
        ("serve, warm cache: first HTTP 200", [c["http"] for c in warm], "<= 2 s"),
        ("serve, warm cache: kernels ready", [c["ready"] for c in warm], ""),
        ("run paper, cold cache: first line", [c["first_line"] for c in cold_run], ""),
        ("run paper, cold cache: whole run", [c["end"] for c in cold_run], ""),
    ]
    print(
        f"\nseconds from process start, min / median / max "
        f"({args.cold_runs} cold, {args.runs} warm)"
    )
    for name, values, target in rows:
        print(f"  {name:40s} {spread(values):28s} {target}")
    load = os.getloadavg()
    print(f"load average after: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")


if __name__ == "__main__":
    main()
