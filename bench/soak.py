"""Soak the live lab: the server process's CPU with no tab, one tab and five tabs, and its
memory over a long session.

    python bench/soak.py                      # 60 s per CPU case, then a 10 min memory soak
    python bench/soak.py --minutes 60         # the hour-long memory soak
    python bench/soak.py --phase 30 --minutes 2 --no-browser   # CPU idle only, quick

Starts the lab in-process on a free loopback port (the paper preset at 1x) and opens headless
tabs of Debian's Chromium through Playwright (each tab renders the scene in software, in
Chromium's own processes: only the lab's process is measured). Prints, for each case, the
lab process's CPU (user + system time over wall time, % of one core), the scene frames and the
messages queued per second; then the resident memory (VmRSS) every ``--every`` seconds of the
soak (one tab connected) and its growth per hour fitted over the second half (the first
minutes hold warm-up: the ring buffer filling). Stops by itself after
``3 * --phase + 60 * --minutes`` seconds (plus start-up), whatever happens. ``--threads``
adds each case's CPU by thread (from /proc/self/task: the lab's named threads, viser's,
OpenBLAS's and numba's).

The lab layer is imported as ``haptic_lab`` (the installed package); with
``HAPTIC_LAB_TEST_SOURCE=1`` (as for the tests) this checkout's ``app/`` and ``haptic_model/``
are imported instead. Like the ``haptic-lab`` command, this limits OpenBLAS / OpenMP / MKL to
one thread unless the environment sets ``OPENBLAS_NUM_THREADS`` (etc.) itself.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import threading
import time
from pathlib import Path

if os.environ.get("HAPTIC_LAB_TEST_SOURCE", "") not in ("", "0"):  # this checkout's sources
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import app  # noqa: E402

    sys.modules["haptic_lab"] = app

# the lab's entry point first: it sets the native thread pools' sizes before numpy loads
import haptic_lab.cli  # noqa: E402, F401

# isort: split
import numpy as np  # noqa: E402

from haptic_lab.server import Lab  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system


def thread_cpu() -> dict[str, float]:
    """CPU seconds (user + system) of each live thread of this process, by name (Python's
    thread name when it is a Python thread, else the kernel's ``comm``; same names summed)."""
    names = {t.native_id: t.name for t in threading.enumerate()}
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {}
    for task in Path("/proc/self/task").iterdir():
        try:
            stat = (task / "stat").read_text()
        except OSError:
            continue  # the thread ended
        comm = stat[stat.index("(") + 1 : stat.rindex(")")]
        fields = stat[stat.rindex(")") + 2 :].split()
        secs = (int(fields[11]) + int(fields[12])) / tick  # utime, stime
        name = names.get(int(task.name), comm)
        name = re.sub(r"[-_ ]?\d+$", "", name) or name  # pools: one line per kind
        out[name] = out.get(name, 0.0) + secs
    return out


def print_threads(shares: dict[str, float] | None) -> None:
    for name, pct in sorted(shares.items(), key=lambda kv: -kv[1]):
        if pct >= 0.05:
            print(f"         {pct:5.1f} %  {name}", flush=True)


def sent(lab) -> int:
    return lab.server._websock_server._broadcast_buffer.message_counter


def measure(lab, seconds: float, threads: bool = False) -> tuple:
    """(CPU % of one core, scene frames/s, messages queued/s, CPU % by thread name or None
    unless ``threads``) of this process."""
    th0 = thread_cpu() if threads else None
    c0, w0, f0, m0 = cpu_seconds(), time.perf_counter(), lab.scene.frames, sent(lab)
    time.sleep(seconds)
    w = time.perf_counter() - w0
    shares = None
    if th0 is not None:
        th1 = thread_cpu()
        shares = {k: (th1[k] - th0.get(k, 0.0)) / w * 100.0 for k in th1}
    return (
        (cpu_seconds() - c0) / w * 100.0,
        (lab.scene.frames - f0) / w,
        (sent(lab) - m0) / w,
        shares,
    )


def wait_clients(lab, n: int, timeout: float = 600.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if len(lab.server.get_clients()) >= n:
            return True
        time.sleep(0.2)
    return False


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--phase",
        type=float,
        default=60.0,
        help="seconds measured per CPU case (no tab, 1 tab, 5 tabs)",
    )
    ap.add_argument(
        "--minutes", type=float, default=10.0, help="length of the memory soak with one tab [min]"
    )
    ap.add_argument("--every", type=float, default=30.0, help="seconds between RSS samples")
    ap.add_argument("--no-browser", action="store_true", help="the no-tab case only")
    ap.add_argument("--threads", action="store_true", help="print each case's CPU by thread")
    args = ap.parse_args()
    settle = 10.0  # [s] after tabs connect, before measuring

    load = os.getloadavg()
    print(
        f"machine: {os.cpu_count()} cores, load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}",
        flush=True,
    )
    lab = Lab.start("paper", port=0)
    pw = browser = None
    try:
        time.sleep(settle)
        cpu, fps, mps, th = measure(lab, args.phase, args.threads)
        print(
            f"no tab : CPU {cpu:5.1f} % of a core, {fps:5.1f} frames/s, {mps:6.1f} messages/s",
            flush=True,
        )
        if args.threads:
            print_threads(th)
        if args.no_browser:
            return 0
        from playwright.sync_api import sync_playwright

        pw = sync_playwright().start()
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        pages = []
        for n in (1, 5):
            while len(pages) < n:
                page = context.new_page()
                page.goto(lab.url)
                pages.append(page)
            if not wait_clients(lab, n):
                print(f"{n} tabs did not all connect within 600 s", flush=True)
                return 1
            time.sleep(settle)
            cpu, fps, mps, th = measure(lab, args.phase, args.threads)
            print(
                f"{n} tab{'s' if n > 1 else ' '}: CPU {cpu:5.1f} % of a core, "
                f"{fps:5.1f} frames/s, {mps:6.1f} messages/s",
                flush=True,
            )
            if args.threads:
                print_threads(th)
        for page in pages[1:]:
            page.close()
        print(f"memory soak, one tab, {args.minutes:g} min", flush=True)
        print(
            f"{'min':>6} {'RSS MB':>8} {'CPU %':>6} {'rtf':>6} {'frames/s':>9} {'sim t s':>9}",
            flush=True,
        )
        t0 = time.perf_counter()
        samples = []
        while True:
            el = time.perf_counter() - t0
            st = lab.sim.status()
            samples.append((el, rss_mb()))
            left = args.minutes * 60 - el
            if left <= 0:
                print(f"{el / 60:6.1f} {samples[-1][1]:8.1f}", flush=True)
                break
            cpu, fps, _, _ = measure(lab, min(args.every, left))
            print(
                f"{el / 60:6.1f} {samples[-1][1]:8.1f} {cpu:6.1f} {st['rtf']:6.3f} "
                f"{fps:9.1f} {st['t']:9.1f}",
                flush=True,
            )
        t = np.array([s[0] for s in samples])
        m = np.array([s[1] for s in samples])
        half = t >= t[-1] / 2
        slope = np.polyfit(t[half], m[half], 1)[0] * 3600 if half.sum() >= 2 else float("nan")
        print(
            f"RSS first {m[0]:.1f} MB, last {m[-1]:.1f} MB, max {m.max():.1f} MB; "
            f"growth over the second half: {slope:+.1f} MB/hour",
            flush=True,
        )
    finally:
        if browser is not None:
            browser.close()
        if pw is not None:
            pw.stop()
        lab.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
