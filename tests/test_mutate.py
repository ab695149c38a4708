"""tools/mutate.py: the planted-bug list is checked before anything runs, and a mutant is
applied only to a copy (never to the working tree)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_tool():
    spec = importlib.util.spec_from_file_location("mutate", ROOT / "tools" / "mutate.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["mutate"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_every_planted_bug_targets_exactly_one_place_in_the_current_source():
    tool = load_tool()
    assert tool.check_mutants(tool.MUTANTS, ROOT) == []
    files = {m.file for m in tool.MUTANTS}
    assert {
        "haptic_model/device.py",
        "haptic_model/contact.py",
        "haptic_model/tbg.py",
        "haptic_model/controllers.py",
        "haptic_model/surfaces.py",
        "haptic_model/mesh_sdf.py",
        "haptic_model/trajectories.py",
    } <= files
    assert len(tool.MUTANTS) >= 12


def test_snippet_missing_or_repeated_is_a_clear_error(tmp_path):
    tool = load_tool()
    (tmp_path / "m.py").write_text("a = 1\nb = 2\nb = 2\n")
    bad = [
        tool.Mutant("X1", "m.py", "c = 3", "c = 4", "absent"),
        tool.Mutant("X2", "m.py", "b = 2", "b = 3", "twice"),
        tool.Mutant("X3", "nofile.py", "a", "b", "no file"),
        tool.Mutant("X1", "m.py", "a = 1", "a = 2", "duplicate id"),
    ]
    problems = "\n".join(tool.check_mutants(bad, tmp_path))
    assert "X1: snippet occurs 0 times in m.py" in problems
    assert "X2: snippet occurs 2 times in m.py" in problems
    assert "X3: file nofile.py does not exist" in problems
    assert "X1: duplicate id" in problems
    assert tool.check_mutants([bad[3]], tmp_path) == []


def test_unknown_mutant_id_exits_with_status_2_and_names_it():
    p = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "mutate.py"), "--only", "ZZ9"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert p.returncode == 2
    assert "ZZ9" in p.stderr
