"""Parameter sweeps: grid parsing, figures against direct runs, divergence, executors, CLI."""

from __future__ import annotations

import csv
import math
import re

import pytest

from haptic_model import load_preset, simulate
from haptic_model.presets import config_to_dict
from haptic_model.sweep import (
    parse_grid,
    parse_spec,
    resolve_key,
    rows_to_csv,
    run_variant,
    sweep,
    toml_value,
)

DURATION = 2.5
GRID = {"t_b": [0.5, 1.0], "alpha0": [1.01, 1.5]}


@pytest.fixture(scope="module")
def paper_data():
    return config_to_dict(load_preset("paper"))


@pytest.fixture(scope="module")
def pool_rows():
    return sweep("paper", GRID, duration=DURATION, workers=2, progress=False)


def same(a, b) -> bool:
    """Equal rows, NaN == NaN."""
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y:
            return False
    return True


# ----------------------------------------------------------------------------- grid parsing


def test_range_inclusive_of_stop_and_free_of_float_noise():
    assert parse_spec("0.25:2:0.25") == [0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0]
    vals = parse_spec("0:1:0.1")
    assert len(vals) == 11 and vals[3] == 0.3 and vals[-1] == 1.0
    assert parse_spec("0:0.95:0.1")[-1] == 0.9  # stop off the grid: not included
    assert parse_spec("1:0:-0.5") == [1.0, 0.5, 0.0]
    assert parse_spec("1:4:1") == [1, 2, 3, 4] and all(
        isinstance(v, int) for v in parse_spec("1:4:1")
    )
    assert parse_spec("1e-3:3e-3:1e-3") == [0.001, 0.002, 0.003]
    assert parse_spec("0.5:0.5:0.1") == [0.5]


@pytest.mark.parametrize("spec", ["1:0:0.5", "0:1:0", "0:1", ""])
def test_bad_ranges(spec):
    with pytest.raises(ValueError):
        parse_spec(spec)


def test_value_lists():
    assert parse_spec("1.01,1.5, 2") == [1.01, 1.5, 2]
    assert parse_spec("plane,sphere") == ["plane", "sphere"]
    assert parse_spec('"tanh","sgn"') == ["tanh", "sgn"]
    assert parse_spec("true,false") == [True, False]
    assert parse_spec("[0.2,0.2,0.2],[0.5, 0.5, 0.5]") == [[0.2, 0.2, 0.2], [0.5, 0.5, 0.5]]
    assert parse_spec("0.5") == [0.5]


def test_keys_full_and_bare(paper_data):
    assert resolve_key("tbg.t_b", paper_data) == "tbg.t_b"
    assert resolve_key("t_b", paper_data) == "tbg.t_b"
    assert resolve_key("alpha0", paper_data) == "tbg.alpha0"
    assert resolve_key("K_d", paper_data) == "controller.K_d"
    assert resolve_key("guided.local_object.mu", paper_data) == "guided.local_object.mu"
    grid = parse_grid(["t_b=0.5:1:0.5", "alpha0=1.01,1.5"], data=paper_data)
    assert grid == {"tbg.t_b": [0.5, 1.0], "tbg.alpha0": [1.01, 1.5]}
    assert list(grid) == ["tbg.t_b", "tbg.alpha0"]
    assert parse_grid(["t_b=0.5"], preset="paper") == {"tbg.t_b": [0.5]}


def test_ambiguous_bare_key_lists_the_sections(paper_data):
    with pytest.raises(ValueError, match="ambiguous") as exc:
        resolve_key("mu", paper_data)
    msg = str(exc.value)
    assert "object.mu" in msg and "controller.mu" in msg


def test_unknown_keys_suggest(paper_data):
    with pytest.raises(ValueError, match="Did you mean 't_b'"):
        resolve_key("t_bb", paper_data)
    with pytest.raises(ValueError, match="Did you mean 'tbg.alpha0'"):
        resolve_key("tbg.alpha", paper_data)
    with pytest.raises(ValueError, match="unknown grid key"):
        resolve_key("nothing_like_it_xyz", paper_data)
    with pytest.raises(ValueError, match="KEY=SPEC"):
        parse_grid(["t_b"], data=paper_data)
    with pytest.raises(ValueError, match="already swept"):
        parse_grid(["t_b=1", "tbg.t_b=2"], data=paper_data)


def test_toml_value_round_trips():
    from haptic_model.presets import parse_assignment

    for v in [0.5, 1e-5, 3, True, "plane", [0.2, 0.2, 0.2], 'a "q"']:
        assert parse_assignment(f"k={toml_value(v)}")[1] == v


# ----------------------------------------------------------------------------- the sweep


def test_rows_match_direct_simulations(pool_rows):
    combos = [(tb, a0) for tb in GRID["t_b"] for a0 in GRID["alpha0"]]
    assert [(r["tbg.t_b"], r["tbg.alpha0"]) for r in pool_rows] == combos  # grid order
    for r, (tb, a0) in zip(pool_rows, combos):
        run = simulate(
            load_preset("paper", overrides=[f"tbg.t_b={tb}", f"tbg.alpha0={a0}"]), duration=DURATION
        )
        s = run.summary()
        assert len(run) == r["steps"] == round(DURATION / 1e-3)
        for k in ("e_t0", "e_tb", "e_tb_predicted", "max_e_after", "max_ef_after", "peak_tau"):
            assert r[k] == pytest.approx(s[k], rel=1e-12, abs=0.0), k
        assert r["ratio"] == pytest.approx(s["e_tb"] / s["e_tb_predicted"], rel=1e-12)
        assert r["phases"] == s["phases"]
        assert r["diverged"] is False and r["reason"] == "" and r["error"] == ""
    # the figures do depend on the swept values
    assert len({r["e_tb_predicted"] for r in pool_rows}) == 2
    assert len({r["e_tb"] for r in pool_rows}) == 4


def test_diverging_and_rejected_points_are_rows_not_crashes():
    # dt = 10 ms with huge gains and no torque limit: the joint speed runs away
    rows = sweep(
        "paper",
        {"device.tau_max": [2.0, 1000.0], "tbg.t_b": [1.0, 0.0]},
        sets=["sim.dt=0.01", "controller.K_d=[50,50,50]"],
        duration=1.0,
        workers=1,
        progress=False,
    )
    assert len(rows) == 4
    ok, rejected, diverged, rejected2 = rows
    assert not ok["diverged"] and not ok["error"] and ok["steps"] == 100
    assert diverged["diverged"] is True
    assert "maximum joint speed" in diverged["reason"]
    assert diverged["steps"] < 100 and diverged["stopped_at"] < 1.0
    assert math.isnan(diverged["max_e_after"])
    for r in (rejected, rejected2):  # t_b = 0 is out of range: the message names it
        assert r["error"] and "t_b" in r["error"]
        assert r["diverged"] is False and math.isnan(r["e_tb"]) and r["steps"] == 0
    # direct check of the diverging point
    run = simulate(
        load_preset(
            "paper", overrides=["sim.dt=0.01", "controller.K_d=[50,50,50]", "device.tau_max=1000.0"]
        ),
        duration=1.0,
    )
    assert run.diverged == diverged["reason"] and len(run) == diverged["steps"]


def test_worker_takes_plain_data():
    import pickle

    from haptic_model import sweep as sweep_mod

    assert pickle.loads(pickle.dumps(sweep_mod.run_variant)) is run_variant
    r = run_variant("paper", ["tbg.t_b=0.5"], 0.3)
    assert r["steps"] == 300 and not r["error"]
    bad = run_variant("paper", ["tbg.nope=1"], 0.3)
    assert "nope" in bad["error"]


def test_bad_sets_fail_fast():
    with pytest.raises(ValueError, match="t_b"):
        sweep("paper", {"alpha0": [1.01]}, sets=["tbg.t_b=-1"], progress=False)
    with pytest.raises(ValueError, match="ambiguous"):
        sweep("paper", {"mu": [0.1]}, progress=False)


def test_dask_local_cluster_gives_identical_rows(pool_rows):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, processes=False, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        rows = sweep(
            "paper", GRID, duration=DURATION, dask_address=cluster.scheduler_address, progress=False
        )
    assert len(rows) == len(pool_rows)
    assert all(same(a, b) for a, b in zip(rows, pool_rows))
    assert rows_to_csv(rows) == rows_to_csv(pool_rows)


def test_spawned_pool_equals_forked_pool(pool_rows, monkeypatch):
    import multiprocessing

    from haptic_model import sweep as sweep_mod

    monkeypatch.setattr(sweep_mod, "_mp_context", lambda: multiprocessing.get_context("spawn"))
    rows = sweep("paper", GRID, duration=DURATION, workers=2, progress=False)
    assert all(same(a, b) for a, b in zip(rows, pool_rows))


def test_in_process_equals_process_pool(pool_rows):
    rows = sweep("paper", GRID, duration=DURATION, workers=1, progress=False)
    assert all(same(a, b) for a, b in zip(rows, pool_rows))


# ----------------------------------------------------------------------------- CLI


def test_cli_writes_the_csv(tmp_path, capsys):
    from haptic_lab.cli import main

    out = tmp_path / "sweep.csv"
    rc = main(
        [
            "sweep",
            "paper",
            "--grid",
            "t_b=0.5:1:0.5",
            "--grid",
            "alpha0=1.01",
            "--duration",
            "1.5",
            "--csv",
            str(out),
            "--workers",
            "1",
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "2 runs" in text and str(out) in text
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["tbg.t_b [s]"] for r in rows] == ["0.5", "1.0"]  # units in the header
    assert {r["diverged"] for r in rows} == {"false"}
    assert float(rows[0]["e_tb [m]"]) > 0 and float(rows[0]["ratio"]) > 0
    assert "tbg.alpha0" in rows[0] and "peak_tau [N m]" in rows[0]  # alpha0 has no unit
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left no temporary file


def test_cli_reports_bad_grid(capsys):
    from haptic_lab.cli import main

    assert main(["sweep", "paper", "--grid", "mu=0.1"]) == 2
    assert "ambiguous" in capsys.readouterr().err


# ----------------------------------------------------------------------------- limits, Ctrl-C


def _data_rows(path):
    lines = path.read_text().splitlines()
    body = [ln for ln in lines if not ln.startswith("#")]
    return lines, list(csv.DictReader(body))


def test_cli_states_runs_time_and_memory_before_starting(tmp_path, capsys):
    from haptic_lab.cli import main

    out = tmp_path / "s.csv"
    assert (
        main(
            [
                "sweep",
                "paper",
                "--grid",
                "t_b=0.5,1",
                "--duration",
                "0.3",
                "--workers",
                "1",
                "--csv",
                str(out),
            ]
        )
        == 0
    )
    cap = capsys.readouterr()
    first = cap.out.splitlines()[0]
    assert re.search(
        r"2 runs over tbg.t_b on 1 process\(es\); estimated \d+ s and \d+ MB "
        r"\(300 steps a run at [\d.]+ us a step\)",
        first,
    ), first
    assert cap.err == ""  # stderr is not a terminal: no bar to interleave with the table


def test_ctrl_c_writes_the_finished_rows_marked_incomplete(tmp_path, monkeypatch, capsys):
    from haptic_lab.cli import main
    from haptic_model import sweep as sweep_mod

    real, calls = sweep_mod._task, []

    def task(args):
        calls.append(args)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(args)

    monkeypatch.setattr(sweep_mod, "_task", task)
    out = tmp_path / "s.csv"
    rc = main(
        [
            "sweep",
            "paper",
            "--grid",
            "t_b=0.5:2:0.5",
            "--duration",
            "0.3",
            "--workers",
            "1",
            "--csv",
            str(out),
        ]
    )
    assert rc == 130
    lines, rows = _data_rows(out)
    assert lines[0] == (
        "# INCOMPLETE: interrupted after 2 of 4 runs; the rows of the "
        "unfinished grid points are missing"
    )
    assert [r["tbg.t_b [s]"] for r in rows] == ["0.5", "1.0"]
    direct = run_variant("paper", ["tbg.t_b=1.0"], 0.3)
    assert float(rows[1]["e_tb_predicted [m]"]) == direct["e_tb_predicted"]
    assert "interrupted: 2 of 4 runs done" in capsys.readouterr().err
    assert not list(tmp_path.glob(".*.tmp"))


def test_sigint_to_a_real_sweep_keeps_the_finished_rows(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ)
    if os.environ.get("HAPTIC_LAB_TEST_SOURCE", "") not in ("", "0"):
        env["PYTHONPATH"] = str(root) + os.pathsep + env.get("PYTHONPATH", "")
        cmd = [sys.executable, "-m", "app.cli"]
    else:
        cmd = [sys.executable, "-m", "haptic_lab"]
    out = tmp_path / "s.csv"
    p = subprocess.Popen(
        cmd
        + [
            "sweep",
            "paper",
            "--grid",
            "t_b=0.1:10:0.1",
            "--duration",
            "240",  # long enough to be running at the SIGINT however fast the engine is
            "--yes",
            "--workers",
            "2",
            "--csv",
            str(out),
        ],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    first = p.stdout.readline()  # the plan line: the runs have started
    assert "100 runs" in first, first + p.stderr.read()
    time.sleep(4.0)
    p.send_signal(signal.SIGINT)
    rest, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "Traceback" not in err
    lines, rows = _data_rows(out)
    assert lines[0].startswith("# INCOMPLETE: interrupted after")
    assert 1 <= len(rows) < 100
    assert all(r["error"] == "" and r["diverged"] == "false" for r in rows)
    assert not list(tmp_path.glob(".*.tmp"))


def test_grid_one_over_the_run_cap_needs_yes(tmp_path, capsys):
    from haptic_lab.cli import main
    from haptic_model.sweep import MAX_RUNS

    spec = f"t_b=1:{MAX_RUNS + 1}:1"
    assert len(parse_spec(spec.split("=")[1])) == MAX_RUNS + 1
    assert main(["sweep", "paper", "--grid", spec, "--csv", str(tmp_path / "s.csv")]) == 2
    assert f"{MAX_RUNS + 1:,} runs" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_workers_are_bounded():
    from haptic_model.sweep import check_workers, max_workers

    check_workers(1)
    check_workers(max_workers())
    for bad in (0, -3, max_workers() + 1, 1.5, True):
        with pytest.raises(ValueError, match="--workers"):
            check_workers(bad)
