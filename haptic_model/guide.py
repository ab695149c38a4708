"""Guide it yourself: a person moves the local (master) station's stylus, the remote follows.

Haptic guided exploration, configuration 3 of the paper, with the local stylus driven by a
person (the lab's draggable handle) instead of a simulated operator. The local station's force
sensor reading is computed from the local object model for the probe at x:

    penetration p = -phi(x) > 0,  f_n = k p + b p' (>= 0)  + texture (eq. 14, in contact)
    f_T = mu f_n opposing the tangential velocity (eqs. 10-13)

and the remote PHANToM takes X_d = x_local(t - delay), Xdot_d, f_d = f_n(t - delay) as its
references (trajectory kind ``external``), running the paper's controller on its own object.

A session records the guide's motion; :meth:`GuideSession.save` writes it as a replay preset
(a CSV of t, x_d, y_d, z_d, f_d plus its ``.toml``) that runs headless like any other.
"""

from __future__ import annotations

import copy
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .checks import in_range
from .config import LabConfig
from .contact import ObjectParams, texture_value
from .files import atomic_write_text
from .surfaces import Surface


@dataclass
class GuideSample:
    """One reading of the local station: time [s], tip [m], velocity [m/s], forces [N]."""

    t: float
    x: np.ndarray
    v: np.ndarray
    f_n: float
    f_T: float
    phi: float


def probe_force(surface, obj: ObjectParams, x, v, t: float) -> tuple[float, float, float]:
    """Force sensor reading of the local station for a probe at x moving at v.

    Returns (f_n, f_T, phi): the normal contact force [N] from the object's spring-damper and
    texture, the friction magnitude mu f_n [N] and phi(x).
    """
    x = np.asarray(x, float)
    v = np.asarray(v, float)
    phi = surface.phi(x)
    if phi >= 0.0:
        return 0.0, 0.0, phi
    g = surface.gradient(x)
    n = g / np.linalg.norm(g)
    p_dot = -float(n @ v)  # penetration rate
    f_n = obj.k * (-phi) + obj.b * p_dot
    f_n = max(0.0, f_n) + texture_value(obj.pack(), t, x[0], x[1], x[2])
    return float(f_n), float(obj.mu * f_n), float(phi)


@dataclass
class GuideSession:
    """The person-driven local station: forces, delayed references and a recording.

    Attributes:
        surface: the local object's shape (a Surface).
        obj: the local object's dynamics, roughness and texture.
        delay: transmission delay local -> remote [s].
        velocity_filter: time constant of the velocity estimate [s].
    """

    surface: Surface
    obj: ObjectParams
    delay: float = 0.0
    velocity_filter: float = 0.02
    samples: deque = field(default_factory=lambda: deque(maxlen=200000))
    recording: list = field(default_factory=list)
    recording_on: bool = False
    in_contact: bool = False

    def __post_init__(self) -> None:
        in_range("delay", self.delay, 0.0, 1.0, unit="s")

    def update(self, t: float, x) -> tuple[np.ndarray, np.ndarray, float, bool]:
        """Feed the handle position at time t; returns (X_d, Xdot_d, f_d, contact_started)
        for the remote: the local reading of ``delay`` seconds ago."""
        x = np.asarray(x, float)
        if x.shape != (3,) or not np.all(np.isfinite(x)):
            raise ValueError(f"guide position {x.tolist()} must be 3 finite numbers [m]")
        if self.samples:
            last = self.samples[-1]
            dt = t - last.t
            if dt <= 0:
                v = last.v
            else:
                raw = (x - last.x) / dt
                a = dt / (self.velocity_filter + dt)
                v = last.v + a * (raw - last.v)
        else:
            v = np.zeros(3)
        f_n, f_T, phi = probe_force(self.surface, self.obj, x, v, t)
        s = GuideSample(t, x, v, f_n, f_T, phi)
        self.samples.append(s)
        started = f_n > 0.0 and not self.in_contact
        self.in_contact = f_n > 0.0
        if self.recording_on:
            self.recording.append((t, *x, f_n))
        d = self.delayed(t)
        return d.x, d.v, d.f_n, started

    def delayed(self, t: float) -> GuideSample:
        """The newest sample at or before t - delay (the oldest one if none is that old)."""
        target = t - self.delay
        for s in reversed(self.samples):
            if s.t <= target + 1e-12:
                return s
        return self.samples[0]

    # recording ------------------------------------------------------------------------
    def start_recording(self) -> None:
        self.recording = []
        self.recording_on = True

    def stop_recording(self) -> int:
        self.recording_on = False
        return len(self.recording)

    def save(self, cfg: LabConfig, folder, name: str = "guided-demo") -> tuple[Path, Path]:
        """Write the recording as a replay preset: ``name.csv`` (t, x_d, y_d, z_d, f_d, time
        from 0) and ``name.toml`` (cfg with trajectory kind "replay" on that CSV)."""
        from .presets import dumps_preset, loads_preset

        if len(self.recording) < 2:
            raise ValueError("the recording holds fewer than 2 samples: record a motion first")
        folder = Path(folder)
        rec = np.asarray(self.recording, float)
        rec[:, 0] -= rec[0, 0]
        keep = np.concatenate([[True], np.diff(rec[:, 0]) > 0])
        rec = rec[keep]
        lines = ["t,x_d,y_d,z_d,f_d"] + [",".join(repr(float(v)) for v in row) for row in rec]
        csv_path = folder / f"{name}.csv"
        new = copy.deepcopy(cfg)
        new.name = name
        new.description = f"Replay of a recorded guide demonstration ({rec[-1, 0]:.2f} s)"
        new.trajectory.kind = "replay"
        new.trajectory.replay = csv_path.name
        new.trajectory.initial_offset = (0.0, 0.0, 0.0)
        new.trajectory.start_in_contact = bool(rec[0, 4] > 0)
        new.guided.enabled = False
        new.sim.duration = float(max(rec[-1, 0], cfg.sim.dt * 10))
        text = dumps_preset(new)
        atomic_write_text(csv_path, "\n".join(lines) + "\n")
        toml_path = folder / f"{name}.toml"
        try:
            loads_preset(text, base_dir=folder)  # it must load before it is kept
            atomic_write_text(toml_path, text)
        except ValueError:
            csv_path.unlink(missing_ok=True)
            raise
        return csv_path, toml_path
