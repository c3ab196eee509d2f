"""The command line: results, files written, one-line errors with non-zero exit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import qftopt as qft
from qftopt.cli import main
from qftopt.io import load_problem

ROOT = Path(__file__).resolve().parents[1]
EX2 = qft.examples.path("benchmark_ex2")


def test_bounds_command_writes_plot_and_json(tmp_path, capsys):
    png, js = tmp_path / "b.png", tmp_path / "b.json"
    rc = main(["bounds", str(EX2), "--plot", str(png), "--json", str(js)])
    assert rc == 0
    assert png.stat().st_size > 10_000
    data = json.loads(js.read_text())
    assert data["feasible"] is True
    assert [b["omega"] for b in data["bounds"]] == [0.1, 0.5, 1.0, 15.0, 100.0]
    # the JSON bounds are the library's bounds
    problem = load_problem(EX2)
    bs = qft.compute_bounds(problem.templates, problem.specs)
    lo = np.array([[np.nan if v is None else float(v) for v in row] for row in data["bounds"][0]["lo_db"]])
    np.testing.assert_allclose(lo, bs.bounds[0].lo_db, equal_nan=True)
    out = capsys.readouterr().out
    assert "100 plants x 5 design frequencies" in out


def test_missing_file_is_one_line_error(capsys):
    rc = main(["bounds", "/nonexistent/problem.toml"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("qftopt: error:")


def test_bad_key_names_key_and_table(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(EX2.read_text().replace("frequencies = [0.1, 0.5, 1, 15, 100]", "frequncies = [0.1, 1]"))
    rc = main(["bounds", str(bad)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "frequncies" in err and "design" in err and len(err.strip().splitlines()) == 1


def test_infeasible_problem_exits_nonzero_naming_frequency(tmp_path, capsys):
    bad = tmp_path / "inf.toml"
    # extra specs go before the [controller] table
    head, tail = EX2.read_text().split("[controller]")
    text = head + ("[[specs]]\nkind = \"sensitivity\"\nbound = 0.05\nfrequencies = [15]\n\n"
                   "[[specs]]\nkind = \"control_effort\"\nbound = 0.001\nfrequencies = [15]\n\n[controller]" + tail)
    bad.write_text(text)
    rc = main(["bounds", str(bad)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "omega=15" in err and "sensitivity" in err


def test_console_script_runs(tmp_path):
    exe = Path(sys.executable).with_name("qftopt")
    if not exe.exists():
        pytest.skip("console script not installed in this environment")
    res = subprocess.run([str(exe), "bounds", str(EX2)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "omega =" in res.stdout
