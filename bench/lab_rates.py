"""The live lab's speed figures (the tests assert behaviour only; the rates live here).

    python bench/lab_rates.py               # paper preset, about 30 s
    python bench/lab_rates.py --seconds 5   # longer windows per figure

Starts the lab in-process on a free loopback port, no browser, and prints:

* pacing: simulated seconds per wall second at 1x and 4x (target = the speed), and how far
  simulated time ever ran ahead of wall time x speed (bounded by one burst, 20 ms);
* flat out: simulated seconds per wall second at speed = inf;
* the draw loop's frame rate (target 20 Hz) and plot updates per second (target 5 Hz, when
  the log moved on), with one websocket tab connected (the lab draws only for tabs);
* the guide worker's rate in guide mode (target 200 Hz);
* latency of a slider change: callback -> handed to the simulation (panel worker), and
  callback -> applied in the engine (next control step);
* how long ``Lab.close`` takes to join the simulation thread.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

# the installed packages (run with the lab's environment, e.g. .venv/bin/python bench/...)
from haptic_lab.server import Lab


def pacing(lab, speed: float, seconds: float) -> tuple[float, float]:
    """(simulated / wall seconds, max lead over wall x speed [s]) over ``seconds``."""
    sim = lab.sim
    sim.pause()
    sim.set_speed(speed)
    sim.wait_idle(30.0)
    t0, w0 = sim.status()["t"], time.perf_counter()
    sim.play()
    lead = -math.inf
    while time.perf_counter() - w0 < seconds:
        t = sim.status()["t"]
        if speed != math.inf:
            lead = max(lead, (t - t0) - (time.perf_counter() - w0) * speed)
        time.sleep(0.005)
    return (sim.status()["t"] - t0) / (time.perf_counter() - w0), lead


def per_second(count, seconds: float) -> float:
    n0, w0 = count(), time.perf_counter()
    time.sleep(seconds)
    return (count() - n0) / (time.perf_counter() - w0)


def slider_latency(lab, changes: int = 20) -> tuple[list[float], list[float]]:
    """Wall seconds from a t_b change (as the browser makes it) to (handed over, applied)."""
    h = next(h for p, h in lab.gui.params if p.key == "tbg.t_b")
    handed, applied = [], []
    for i in range(changes):
        n = len(lab.sim.applied_at)
        lab.gui.latencies.clear()
        w0 = time.perf_counter()
        h.value = 0.5 + 0.05 * (i % 2)
        while len(lab.sim.applied_at) == n and time.perf_counter() - w0 < 10.0:
            time.sleep(0.0002)
        applied.append(time.perf_counter() - w0)
        lab.gui.wait_idle(10.0)
        handed.extend(lab.gui.latencies)
        time.sleep(0.05)
    return handed, applied


def ms(xs: list[float]) -> str:
    if not xs:
        return "n/a"
    return (
        f"median {statistics.median(xs) * 1e3:.1f} ms, max {max(xs) * 1e3:.1f} ms "
        f"({len(xs)} changes)"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="window per figure [s]")
    args = ap.parse_args()
    T = args.seconds

    lab = Lab.start("paper", port=0)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from labtools import SocketTab  # a minimal viser client: the lab draws only for tabs

    tab = SocketTab(lab.url)
    try:
        lab.sim.wait_idle(30.0)
        time.sleep(1.0)  # warm up: first frames, first plots
        for speed in (1.0, 4.0):
            rate, lead = pacing(lab, speed, T)
            print(
                f"pacing at {speed:g}x: {rate:.3f} simulated s per wall s "
                f"({(rate / speed - 1) * 100:+.1f} %), max lead {lead * 1e3:.1f} ms"
            )
        rate, _ = pacing(lab, math.inf, T)
        print(f"flat out (speed inf): {rate:.1f} simulated s per wall s")
        lab.sim.set_speed(1.0)
        lab.gui.wait_idle(30.0)
        print(
            f"draw loop: {per_second(lambda: lab.scene.frames, T):.1f} frames/s (target 20), "
            f"{per_second(lambda: lab.gui.plot_updates, T):.1f} plot updates/s (target 5)"
        )
        handed, applied = slider_latency(lab)
        print(f"slider change -> handed to the sim: {ms(handed)}")
        print(f"slider change -> applied in the engine: {ms(applied)}")
        g = lab.guide
        g.toggle.value = True
        lab.gui.wait_idle(30.0)
        if not g.active:
            print(f"guide mode did not start: {lab.gui.last_error}")
        else:
            print(f"guide worker: {per_second(lambda: g.worker.ticks, T):.1f} ticks/s (target 200)")
    finally:
        tab.close()
        w0 = time.perf_counter()
        joined = lab.close(timeout=5.0)
        print(
            f"close: {'joined' if joined else 'NOT joined'} in "
            f"{(time.perf_counter() - w0) * 1e3:.0f} ms"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
