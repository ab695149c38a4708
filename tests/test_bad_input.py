"""Every bad input is one line: exit code 2, ``haptic-lab: error: ...`` naming the parameter or
path and the value, no traceback, no usage dump, and no file created or changed.

Each case runs through ``main([...])`` in this process, in a fresh folder holding the files
of :func:`_workdir` (the working folder is that folder, so relative outputs land there), and
a handful run again as a real ``haptic-lab`` subprocess.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from haptic_lab.cli import main
from haptic_model.resources import presets_dir

ROOT = Path(__file__).resolve().parents[1]
PAPER = (presets_dir() / "paper.toml").read_text()


def t(assignment: str) -> list[str]:
    return ["--set", f"trajectory.{assignment}"]


def _replay_csv() -> str:
    """The paper preset's circle as a replay table (t, x_d, y_d, z_d, f_d), 3 s."""
    rows = ["t,x_d,y_d,z_d,f_d"]
    for i in range(31):
        t = 0.1 * i
        w = math.pi / 4
        rows.append(f"{t},{0.16 + 0.05 * math.cos(w * t)},{0.05 * math.sin(w * t)},-0.1,5.0")
    return "\n".join(rows) + "\n"


OPEN_STL = """solid open
facet normal 0 0 1
 outer loop
  vertex 0 0 0
  vertex 1 0 0
  vertex 0 1 0
 endloop
endfacet
endsolid open
"""


def _workdir(d: Path) -> None:
    """The files the cases refer to (``{d}`` in an argument is this folder)."""
    (d / "my.toml").write_text(PAPER + "# mine\n")
    (d / "nested.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    (d / "deep17.toml").write_text("a = " + "[" * 17 + "]" * 17 + "\n")
    (d / "binary.toml").write_bytes(b"\x7fELF\x02\x01\x01\x00" + bytes(range(256)))
    (d / "latin1.toml").write_bytes(b'name = "caf\xe9"\n')
    (d / "invalid.toml").write_text("name = \n")
    (d / "unknown_key.toml").write_text("[tbg]\ntb = 1.0\n")
    (d / "wrongtype.toml").write_text('[tbg]\nt_b = "one"\n')
    (d / "section_not_table.toml").write_text("surface = 3\n")
    (d / "unknown_section.toml").write_text("[tbgg]\nt_b = 1.0\n")
    (d / "big.toml").write_text(("# " + "x" * 98 + "\n") * 21000)
    (d / "junk.stl").write_bytes(os.urandom(2000))
    (d / "open.stl").write_text(OPEN_STL)
    (d / "rec.csv").write_text(_replay_csv())
    (d / "badcols.csv").write_text("a,b\n1,2\n")
    (d / "onerow.csv").write_text("t,x_d,y_d,z_d,f_d\n0,0.2,0,-0.1,5\n")
    (d / "nonnum.csv").write_text("t,x_d,y_d,z_d,f_d\n0,0.2,0,-0.1,5\n0.1,abc,0,-0.1,5\n")
    (d / "existing.csv").write_text("mine\n")
    (d / "afile").write_text("not a folder")
    (d / "sub").mkdir()
    (d / "rep").mkdir()
    (d / "rep" / "summary.md").write_text("an earlier report")
    (d / "rep" / "run.toml").write_text(PAPER)
    (d / "cmpin").mkdir()
    (d / "cmpin" / "compare.md").write_text(PAPER)  # a preset, whatever its name
    (d / "cmp").mkdir()
    (d / "cmp" / "compare.csv").write_text("an earlier comparison")


MESH = ["--set", 'surface.kind="mesh"']
SPHERE = ["--set", 'surface.kind="sphere"']
REPLAY = ["--set", 'trajectory.kind="replay"']
SW = ["sweep", "paper", "--grid", "t_b=1"]

# (case id, argv with {d} for the folder, words the message must hold)
CASES = [
    # --- the command line itself
    ("duration-abc", ["run", "paper", "--duration", "abc"], ["--duration", "'abc'", "3600"]),
    (
        "duration-0.0004",
        ["run", "paper", "--duration", "0.0004"],
        ["--duration", "0.0004", "one control step", "0.001"],
    ),
    (
        "duration-1e-9",
        ["run", "paper", "--duration", "1e-9"],
        ["--duration", "1e-09", "one control step"],
    ),
    ("duration-0", ["run", "paper", "--duration", "0"], ["--duration", "'0'"]),
    ("duration-negative", ["run", "paper", "--duration", "-1"], ["--duration", "'-1'"]),
    ("duration-nan", ["run", "paper", "--duration", "nan"], ["--duration", "'nan'"]),
    ("duration-inf", ["run", "paper", "--duration", "inf"], ["--duration", "'inf'"]),
    ("duration-over-an-hour", ["run", "paper", "--duration", "4000"], ["--duration", "'4000'"]),
    ("duration-missing-value", ["run", "paper", "--duration"], ["--duration"]),
    (
        "duration-below-a-coarse-dt",
        ["run", "paper", "--set", "sim.dt=0.01", "--duration", "0.005"],
        ["--duration", "0.005", "0.01"],
    ),
    ("run-without-preset", ["run"], ["preset"]),
    ("run-unknown-option", ["run", "paper", "--bogus"], ["--bogus"]),
    ("run-extra-argument", ["run", "paper", "extra"], ["extra"]),
    ("workers-negative", SW + ["--workers", "-3"], ["--workers", "-3", "[1,"]),
    ("workers-zero", SW + ["--workers", "0"], ["--workers", "0", "[1,"]),
    ("workers-abc", SW + ["--workers", "abc"], ["--workers", "'abc'"]),
    ("workers-fraction", SW + ["--workers", "1.5"], ["--workers", "'1.5'"]),
    ("workers-1000", SW + ["--workers", "1000"], ["--workers", "1000", "cores"]),
    ("port-abc", ["serve", "paper", "--port", "abc"], ["--port", "'abc'", "65535"]),
    ("port-70000", ["serve", "paper", "--port", "70000"], ["--port", "'70000'", "65535"]),
    ("port-0", ["serve", "paper", "--port", "0"], ["--port", "'0'"]),
    ("report-without-out", ["report", "paper"], ["--out"]),
    ("sweep-duration-too-short", SW + ["--duration", "0.0004"], ["--duration", "0.0004"]),
    (
        "report-duration-too-short",
        ["report", "paper", "--out", "{d}/r", "--duration", "0.0004"],
        ["--duration", "0.0004"],
    ),
    ("serve-unknown-preset", ["serve", "nosuch"], ["nosuch"]),
    ("no-command-unknown-preset", ["nosuch-preset"], ["nosuch-preset", "paper"]),
    # --- presets: names, paths, files
    ("unknown-preset", ["run", "nosuch"], ["unknown preset 'nosuch'"]),
    ("misspelt-preset", ["run", "papr"], ["'papr'", "Did you mean 'paper'"]),
    ("dev-null", ["run", "/dev/null"], ["'/dev/null'", "character device"]),
    ("preset-folder", ["run", "{d}/sub/"], ["sub/'", "is a folder"]),
    ("preset-dot", ["run", "."], ["'.'", "is a folder"]),
    ("missing-preset-file", ["run", "{d}/missing.toml"], ["missing.toml", "does not exist"]),
    ("nested-toml", ["run", "{d}/nested.toml"], ["nested.toml", "5000 deep", "16"]),
    ("nested-17", ["run", "{d}/deep17.toml"], ["deep17.toml", "17 deep"]),
    ("binary-preset", ["run", "{d}/binary.toml"], ["binary.toml", "binary"]),
    ("latin1-preset", ["run", "{d}/latin1.toml"], ["latin1.toml", "UTF-8", "0xe9"]),
    ("invalid-toml", ["run", "{d}/invalid.toml"], ["invalid.toml", "not valid TOML"]),
    ("unknown-key-in-file", ["run", "{d}/unknown_key.toml"], ["tbg.tb", "Did you mean 't_b'"]),
    ("wrong-type-in-file", ["run", "{d}/wrongtype.toml"], ["t_b", "'one'", "number"]),
    ("section-not-a-table", ["run", "{d}/section_not_table.toml"], ["[surface]", "table"]),
    ("unknown-section", ["run", "{d}/unknown_section.toml"], ["'tbgg'", "Did you mean 'tbg'"]),
    ("preset-over-2-MiB", ["run", "{d}/big.toml"], ["big.toml", "bytes", "2,097,152"]),
    # --- --set: every section
    ("set-misspelt-key", ["run", "paper", "--set", "tbg.tb=0.3"], ["tb", "Did you mean 't_b'"]),
    ("set-without-equals", ["run", "paper", "--set", "tbg.t_b"], ["--set", "'tbg.t_b'", "="]),
    ("set-unknown-section", ["run", "paper", "--set", "nosection.x=1"], ["'nosection'"]),
    ("set-into-a-value", ["run", "paper", "--set", "tbg.t_b.x=1"], ["t_b", "not a table"]),
    ("t_b-zero", ["run", "paper", "--set", "tbg.t_b=0"], ["t_b = 0", "[0.001, 100.0]"]),
    ("t_b-1000", ["run", "paper", "--set", "tbg.t_b=1000"], ["t_b = 1000", "100.0"]),
    ("t_b-nan", ["run", "paper", "--set", "tbg.t_b=nan"], ["t_b = nan"]),
    ("t_b-inf", ["run", "paper", "--set", "tbg.t_b=inf"], ["t_b = inf"]),
    ("t_b-string", ["run", "paper", "--set", "tbg.t_b=one"], ["t_b = 'one'", "number"]),
    ("t_b-bool", ["run", "paper", "--set", "tbg.t_b=true"], ["t_b = True", "number"]),
    (
        "alpha0-0.5",
        ["run", "paper", "--set", "tbg.alpha0=0.5"],
        ["alpha0 = 0.5", "1 + epsilon", "epsilon > 0"],
    ),
    ("alpha0-1", ["run", "paper", "--set", "tbg.alpha0=1.0"], ["alpha0 = 1.0", "(1, 100]"]),
    ("alpha0-int-1", ["run", "paper", "--set", "tbg.alpha0=1"], ["alpha0 = 1.0"]),
    ("alpha0-negative", ["run", "paper", "--set", "tbg.alpha0=-2"], ["alpha0 = -2.0"]),
    ("alpha0-200", ["run", "paper", "--set", "tbg.alpha0=200"], ["alpha0 = 200.0"]),
    ("delta-0", ["run", "paper", "--set", "tbg.delta=0"], ["delta = 0"]),
    ("alpha_after-negative", ["run", "paper", "--set", "tbg.alpha_after=-1"], ["alpha_after = -1"]),
    ("object-k-negative", ["run", "paper", "--set", "object.k=-1"], ["k = -1.0 is not allowed"]),
    ("object-m-zero", ["run", "paper", "--set", "object.m=0"], ["m = 0", "kg"]),
    ("object-mu-3", ["run", "paper", "--set", "object.mu=3"], ["mu = 3"]),
    ("object-epsilon", ["run", "paper", "--set", "object.epsilon=1"], ["epsilon = 1"]),
    ("object-texture", ["run", "paper", "--set", "object.texture=plaid"], ["texture", "plaid"]),
    (
        "omega-1e9",
        ["run", "paper", *t("omega=1e9")],
        ["omega = 1000000000.0", "50 rad/s", "saturates"],
    ),
    ("omega-51", ["run", "paper", *t("omega=51")], ["omega = 51", "50"]),
    ("omega-negative-100", ["run", "paper", *t("omega=-100")], ["omega = -100"]),
    ("omega2-1e9", ["run", "paper", *t("omega2=1e9")], ["omega2", "200 rad/s"]),
    ("omega3-1e9", ["run", "paper", *t("omega3=1e9")], ["omega3", "600 rad/s", "10 control"]),
    (
        "omega3-vs-coarse-dt",
        ["run", "paper", *t("omega3=500"), "--set", "sim.dt=0.005"],
        ["omega3 = 500", "sim.dt = 0.005", "125.7"],
    ),
    ("omega-nan", ["run", "paper", *t("omega=nan")], ["omega = nan", "finite"]),
    ("circle-out-of-reach", ["run", "paper", *t("h=0.3"), *t("k=0.2")], ["leaves the workspace"]),
    ("radius-negative", ["run", "paper", *t("r=-0.01")], ["r = -0.01"]),
    ("offset-1-m", ["run", "paper", *t("initial_offset=[1,0,0]")], ["initial_offset", "0.1 m"]),
    ("offset-two-numbers", ["run", "paper", *t("initial_offset=[0,0]")], ["initial_offset"]),
    ("trajectory-kind", ["run", "paper", *t('kind="spiral"')], ["kind = 'spiral'"]),
    ("waypoints-missing", ["run", "paper", *t('kind="waypoints"')], ["waypoints"]),
    (
        "waypoints-backwards",
        [
            "run",
            "paper",
            *t('kind="waypoints"'),
            *t("waypoints=[[1,0.2,0,-0.1,5],[0,0.2,0,-0.1,5]]"),
        ],
        ["waypoints", "increasing"],
    ),
    ("replay-empty", ["run", "paper"] + REPLAY, ["replay = ''"]),
    (
        "replay-missing-file",
        ["run", "paper"] + REPLAY + [*t('replay="{d}/nope.csv"')],
        ["[trajectory]", "nope.csv", "no such file"],
    ),
    (
        "replay-folder",
        ["run", "paper"] + REPLAY + [*t('replay="{d}/sub"')],
        ["[trajectory]", "sub", "folder"],
    ),
    (
        "replay-binary",
        ["run", "paper"] + REPLAY + [*t('replay="{d}/junk.stl"')],
        ["[trajectory]", "junk.stl"],
    ),
    (
        "replay-columns",
        ["run", "paper"] + REPLAY + [*t('replay="{d}/badcols.csv"')],
        ["badcols.csv", "columns"],
    ),
    (
        "replay-one-row",
        ["run", "paper"] + REPLAY + [*t('replay="{d}/onerow.csv"')],
        ["onerow.csv", ">= 2 rows"],
    ),
    (
        "replay-not-a-number",
        ["run", "paper"] + REPLAY + [*t('replay="{d}/nonnum.csv"')],
        ["nonnum.csv", "line 3", "not a number"],
    ),
    ("dt-zero", ["run", "paper", "--set", "sim.dt=0"], ["dt = 0"]),
    ("dt-one-second", ["run", "paper", "--set", "sim.dt=1"], ["dt = 1"]),
    ("substeps-zero", ["run", "paper", "--set", "sim.substeps=0"], ["substeps = 0"]),
    ("substeps-fraction", ["run", "paper", "--set", "sim.substeps=1.5"], ["substeps = 1.5"]),
    (
        "preset-duration-below-dt",
        ["run", "paper", "--set", "sim.duration=0.0004"],
        ["duration = 0.0004", "one control step"],
    ),
    ("preset-duration-zero", ["run", "paper", "--set", "sim.duration=0"], ["duration = 0"]),
    ("K_d-two-numbers", ["run", "paper", "--set", "controller.K_d=[1,2]"], ["K_d", "3 numbers"]),
    ("controller-sign", ["run", "paper", "--set", 'controller.sign="nope"'], ["sign = 'nope'"]),
    ("tau_max-negative", ["run", "paper", "--set", "device.tau_max=-1"], ["tau_max = -1"]),
    ("guided-delay-5", ["run", "paper", "--set", "guided.delay=5"], ["delay = 5", "[0.0, 1.0]"]),
    (
        "hand-stiffness-negative",
        ["run", "paper", "--set", "guided.hand_stiffness=-1"],
        ["hand_stiffness = -1"],
    ),
    (
        "surface-kind-cube",
        ["run", "paper", "--set", 'surface.kind="cube"'],
        ["[surface]", "kind = 'cube'"],
    ),
    (
        "sphere-radius-negative",
        ["run", "paper"] + SPHERE + ["--set", "surface.radius=-1"],
        ["[surface] radius = -1.0"],
    ),
    (
        "sphere-radius-zero",
        ["run", "paper"] + SPHERE + ["--set", "surface.radius=0"],
        ["[surface] radius = 0"],
    ),
    (
        "plane-normal-zero",
        ["run", "paper", "--set", "surface.normal=[0,0,0]"],
        ["[surface] normal"],
    ),
    (
        "wavy-wavelength-zero",
        ["run", "paper", "--set", 'surface.kind="wavy"', "--set", "surface.wavelength_x=0"],
        ["[surface] wavelength_x = 0"],
    ),
    (
        "mesh-resolution-500",
        ["run", "paper"] + MESH + ["--set", "surface.mesh_resolution=500"],
        ["[surface] mesh_resolution = 500", "[8, 160]", "98 s", "33 MB"],
    ),
    (
        "mesh-resolution-4",
        ["run", "paper"] + MESH + ["--set", "surface.mesh_resolution=4"],
        ["[surface] mesh_resolution = 4"],
    ),
    (
        "mesh-scale-negative",
        ["run", "paper"] + MESH + ["--set", "surface.mesh_scale=-1"],
        ["[surface] mesh_scale = -1"],
    ),
    (
        "mesh-primitive",
        ["run", "paper"] + MESH + ["--set", 'surface.mesh_primitive="dodeca"'],
        ["[surface] mesh_primitive = 'dodeca'"],
    ),
    (
        "mesh-missing-file",
        ["run", "paper"] + MESH + ["--set", 'surface.mesh_path="{d}/no.stl"'],
        ["[surface] mesh_path", "no.stl", "no such mesh file"],
    ),
    (
        "mesh-junk-file",
        ["run", "paper"] + MESH + ["--set", 'surface.mesh_path="{d}/junk.stl"'],
        ["[surface] mesh_path", "junk.stl"],
    ),
    (
        "mesh-not-watertight",
        ["run", "paper"] + MESH + ["--set", 'surface.mesh_path="{d}/open.stl"'],
        ["[surface] mesh_path", "watertight"],
    ),
    (
        "mesh-folder",
        ["run", "paper"] + MESH + ["--set", 'surface.mesh_path="{d}/sub"'],
        ["[surface] mesh_path", "folder"],
    ),
    # --- outputs: never over an input, never over another output, checked before running
    (
        "csv-named-toml",
        ["run", "paper", "--duration", "0.2", "--csv", "x.toml"],
        ["--csv 'x.toml'", "sidecar 'x.toml'", "same file"],
    ),
    (
        "sidecar-is-the-input",
        ["run", "{d}/my.toml", "--csv", "{d}/my.csv"],
        ["sidecar", "my.toml", "input preset"],
    ),
    ("csv-is-the-input", ["run", "{d}/my.toml", "--csv", "{d}/my.toml"], ["my.toml"]),
    (
        "csv-is-the-input-even-forced",
        ["run", "{d}/my.toml", "--csv", "{d}/my.toml", "--force"],
        ["my.toml", "input preset"],
    ),
    ("csv-relative-is-the-input", ["run", "my.toml", "--csv", "./my.csv"], ["input preset"]),
    ("csv-in-sys", ["run", "paper", "--csv", "/sys/o.csv"], ["/sys/o.csv", "not writable"]),
    ("csv-a-folder", ["run", "paper", "--csv", "{d}/sub"], ["--csv", "sub", "folder"]),
    ("csv-a-folder-slash", ["run", "paper", "--csv", "{d}/newdir/"], ["newdir/", "folder"]),
    (
        "csv-missing-folder",
        ["run", "paper", "--csv", "{d}/missing/run.csv"],
        ["missing/run.csv", "does not exist"],
    ),
    ("csv-empty", ["run", "paper", "--csv", ""], ["--csv ''", "folder"]),
    (
        "csv-exists",
        ["run", "paper", "--csv", "{d}/existing.csv"],
        ["existing.csv", "exists", "--force"],
    ),
    ("csv-dev-null", ["run", "paper", "--csv", "/dev/null"], ["/dev/null", "character device"]),
    ("csv-under-a-file", ["run", "paper", "--csv", "{d}/afile/x.csv"], ["afile", "not a folder"]),
    (
        "csv-is-the-replay",
        ["run", "paper"] + REPLAY + [*t('replay="{d}/rec.csv"'), "--csv", "{d}/rec.csv", "--force"],
        ["rec.csv", "trajectory.replay"],
    ),
    (
        "mesh-is-the-csv",
        ["run", "paper"]
        + MESH
        + ["--set", 'surface.mesh_path="{d}/open.stl"', "--csv", "{d}/open.stl"],
        ["open.stl"],
    ),
    ("sweep-csv-exists", SW + ["--csv", "{d}/existing.csv"], ["existing.csv", "--force"]),
    ("sweep-csv-in-sys", SW + ["--csv", "/sys/o.csv"], ["/sys/o.csv", "not writable"]),
    (
        "sweep-csv-is-the-input",
        ["sweep", "{d}/my.toml", "--grid", "t_b=1", "--csv", "{d}/my.toml", "--force"],
        ["my.toml", "input preset"],
    ),
    ("sweep-csv-a-folder", SW + ["--csv", "{d}/sub"], ["sub", "folder"]),
    ("report-out-a-file", ["report", "paper", "--out", "{d}/afile"], ["afile", "not a folder"]),
    (
        "report-out-under-a-file",
        ["report", "paper", "--out", "{d}/afile/r"],
        ["afile", "not a folder"],
    ),
    ("report-out-in-sys", ["report", "paper", "--out", "/sys/rep"], ["/sys/rep"]),
    (
        "report-over-a-report",
        ["report", "paper", "--out", "{d}/rep"],
        ["rep", "earlier report", "--force"],
    ),
    (
        "report-over-its-input",
        ["report", "{d}/rep/run.toml", "--out", "{d}/rep", "--force"],
        ["run.toml", "input preset"],
    ),
    ("compare-out-a-file", ["compare", "paper", "--out", "{d}/afile"], ["afile", "not a folder"]),
    ("compare-out-in-sys", ["compare", "paper", "--out", "/sys/cmp"], ["/sys/cmp", "writable"]),
    (
        "compare-over-its-input",
        ["compare", "{d}/cmpin/compare.md", "--out", "{d}/cmpin", "--force"],
        ["compare.md", "input preset"],
    ),
    ("compare-files-exist", ["compare", "paper", "--out", "{d}/cmp"], ["compare.csv", "--force"]),
    (
        "compare-duration-too-short",
        ["compare", "paper", "--out", "{d}/x", "--duration", "1e-9"],
        ["--duration", "1e-09"],
    ),
    # --- sweep grids and limits
    ("sweep-without-grid", ["sweep", "paper"], ["--grid"]),
    ("grid-without-equals", ["sweep", "paper", "--grid", "t_b"], ["'t_b'", "KEY=SPEC"]),
    ("grid-backwards", ["sweep", "paper", "--grid", "t_b=1:0:0.5"], ["t_b=1:0:0.5"]),
    ("grid-step-zero", ["sweep", "paper", "--grid", "t_b=0:1:0"], ["step"]),
    ("grid-two-parts", ["sweep", "paper", "--grid", "t_b=0:1"], ["start:stop:step"]),
    ("grid-empty-spec", ["sweep", "paper", "--grid", "t_b="], ["empty grid spec"]),
    ("grid-empty-value", ["sweep", "paper", "--grid", "t_b=1,,2"], ["empty value"]),
    ("grid-unknown-key", ["sweep", "paper", "--grid", "nosuch=1"], ["'nosuch'"]),
    ("grid-ambiguous-key", ["sweep", "paper", "--grid", "mu=0.1"], ["ambiguous", "object.mu"]),
    ("grid-twice", ["sweep", "paper", "--grid", "t_b=1", "--grid", "tbg.t_b=2"], ["already swept"]),
    (
        "grid-999991000-runs",
        ["sweep", "paper", "--grid", "t_b=0.001:100:0.0001", "--grid", "alpha0=0.01:10:0.01"],
        ["999,991,000 runs", "--yes", "2,000"],
    ),
    ("grid-9991-runs", ["sweep", "paper", "--grid", "t_b=0.1:100:0.01"], ["9,991", "--yes"]),
    ("grid-range-1e9-points", ["sweep", "paper", "--grid", "t_b=0:1e9:1"], ["too many"]),
    (
        "grid-over-memory-even-with-yes",
        [
            "sweep",
            "paper",
            "--grid",
            "t_b=0.001:100:0.0001",
            "--grid",
            "alpha0=0.01:10:0.01",
            "--yes",
        ],
        ["999,991,000 runs", "memory", "available"],
    ),
    (
        "grid-over-an-hour",
        ["sweep", "paper", "--grid", "t_b=0.1:100:0.1", "--duration", "3600", "--workers", "1"],
        ["1,000 runs", "3,600,000 steps", "--yes"],
    ),
    (
        "sweep-bad-set",
        ["sweep", "paper", "--grid", "t_b=1", "--set", "tbg.alpha0=0.5"],
        ["alpha0 = 0.5"],
    ),
    ("sweep-unknown-preset", ["sweep", "nosuch", "--grid", "t_b=1"], ["'nosuch'"]),
    ("sweep-preset-folder", ["sweep", "{d}/sub", "--grid", "t_b=1"], ["is a folder"]),
]

IDS = [c[0] for c in CASES]
assert len(CASES) >= 100 and len(set(IDS)) == len(IDS)


def _listing(d: Path) -> dict[str, bytes | None]:
    """Every path under d with its content (None for folders)."""
    return {
        str(p.relative_to(d)): (None if p.is_dir() else p.read_bytes())
        for p in sorted(d.rglob("*"))
    }


def _argv(argv: list[str], d: Path) -> list[str]:
    return [a.replace("{d}", str(d)) for a in argv]


def _check(rc: int, out: str, err: str, words: list[str], before: dict, after: dict) -> None:
    assert rc == 2, (rc, out, err)
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("haptic-lab: error: "), err
    assert "Traceback" not in err and "usage:" not in err
    assert out == "", out  # no usage dump, no half a summary
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert after.keys() == before.keys(), sorted(set(after) ^ set(before))
    assert after == before  # nothing created, nothing changed


#: seconds a control step in the sweep's estimate for "grid-over-an-hour": its 1,000 runs of
#: 3,600,000 steps are 1 h at 1 us a step, so with the measured step time (sweep.calibrate) a
#: fast machine estimated less than the hour and the sweep ran for real (2026-12-18: 0.92 us a
#: step, the test timed out); this case is about the refusal, so the step time is fixed
OVER_AN_HOUR_STEP = 2e-6


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_bad_input_is_one_line_exit_2_and_no_file(case, tmp_path, monkeypatch, capsys):
    name, argv, words = case
    if name == "grid-over-an-hour":
        import haptic_model.sweep as sweep

        monkeypatch.setattr(sweep, "calibrate", lambda base: OVER_AN_HOUR_STEP)
    _workdir(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = _listing(tmp_path)
    rc = main(_argv(argv, tmp_path))
    cap = capsys.readouterr()
    _check(
        rc,
        cap.out,
        cap.err,
        [w.replace("{d}", str(tmp_path)) for w in words],
        before,
        _listing(tmp_path),
    )


SUBPROCESS = [
    "duration-abc",
    "duration-0.0004",
    "dev-null",
    "csv-named-toml",
    "nested-toml",
    "workers-negative",
    "csv-in-sys",
    "grid-999991000-runs",
]


def _command() -> tuple[list[str], dict]:
    env = dict(os.environ)
    if os.environ.get("HAPTIC_LAB_TEST_SOURCE", "") not in ("", "0"):
        env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
        return [sys.executable, "-m", "app.cli"], env
    return [sys.executable, "-m", "haptic_lab"], env


@pytest.mark.parametrize("name", SUBPROCESS)
def test_bad_input_in_a_real_process_is_one_line_exit_2(name, tmp_path):
    _, argv, words = CASES[IDS.index(name)]
    _workdir(tmp_path)
    before = _listing(tmp_path)
    cmd, env = _command()
    res = subprocess.run(
        cmd + _argv(argv, tmp_path),
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    _check(res.returncode, res.stdout, res.stderr, words, before, _listing(tmp_path))


def test_bench_without_the_checkout_says_so_in_one_line(monkeypatch, tmp_path, capsys):
    import haptic_lab.cli as cli

    monkeypatch.setattr(cli, "bench_script", lambda: tmp_path / "bench" / "run.py")
    assert main(["bench", "--quick"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "source checkout" in err[0] and "not of the installed" in err[0]
