"""The bundled example problems (``qftopt.examples``): package data found by name, each one loads,
computes its templates and (``qftopt design``) ends in a verified design; the command line takes an
example's name for a problem file."""
from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import qftopt as qft
from qftopt.cli import main
from qftopt.exceptions import InputError

SHIPPED = ["benchmark_ex2", "heat_exchanger", "operating_points", "qft_toolbox_ex1", "qft_toolbox_ex15", "random_three_param",
           "unstable_nmp_delay"]
SLOW = {"unstable_nmp_delay", "random_three_param", "qft_toolbox_ex15", "heat_exchanger"}  # ~170 s (convex), ~50 s; ex15: MIMO
ROOT = Path(__file__).resolve().parent.parent


def test_names_lists_the_shipped_problems():
    assert qft.examples.names() == SHIPPED


def test_the_files_live_only_in_the_package():
    package_dir = Path(qft.__file__).resolve().parent / "examples"
    assert sorted(p.stem for p in package_dir.glob("*.toml")) == SHIPPED
    assert not list((ROOT / "examples").glob("*.toml"))        # one canonical copy
    for name in SHIPPED:
        assert qft.examples.path(name) == package_dir / f"{name}.toml"
        assert qft.examples.path(f"{name}.toml") == qft.examples.path(name)


@pytest.mark.parametrize("name", SHIPPED)
def test_each_example_loads_and_computes_its_templates(name):
    pr = qft.examples.load(name)
    assert pr.source == qft.examples.path(name)
    ts = pr.templates
    assert ts.values.shape[0] == pr.omega.size and ts.values.shape[1] >= 2
    assert np.all(np.isfinite(ts.values))
    assert pr.specs and (pr.controller is not None or getattr(pr, "loops", None))   # MIMO: one table per loop


@pytest.mark.parametrize("name", SHIPPED)
def test_each_example_has_a_one_line_description_from_its_file(name):
    text = qft.examples.describe(name)
    doc = tomllib.loads(qft.examples.path(name).read_text())
    assert text == doc["design"]["description"]
    assert 20 < len(text) <= 160 and "\n" not in text


def test_an_unknown_name_lists_the_valid_ones():
    for call in (qft.examples.load, qft.examples.path, qft.examples.describe):
        with pytest.raises(InputError) as exc:
            call("benchmark_ex3")
        msg = str(exc.value)
        assert "unknown example 'benchmark_ex3'" in msg and ", ".join(SHIPPED) in msg
    with pytest.raises(InputError, match="must be a string"):
        qft.examples.load(Path("benchmark_ex2.toml"))


def test_the_cli_takes_an_example_name_where_no_such_file_exists(tmp_path, monkeypatch, capsys):
    def bounds_json(argument: str) -> dict:
        assert main(["bounds", argument, "--json", "b.json"]) == 0
        d = json.loads((tmp_path / "b.json").read_text())
        d.pop("timings")
        return d

    monkeypatch.chdir(tmp_path)
    by_name = bounds_json("benchmark_ex2")
    assert by_name == bounds_json(str(qft.examples.path("benchmark_ex2"))) == bounds_json("benchmark_ex2.toml")
    # an existing file wins over the example of the same name
    (tmp_path / "benchmark_ex2.toml").write_text(qft.examples.path("operating_points").read_text())
    assert bounds_json("benchmark_ex2.toml") == bounds_json(str(qft.examples.path("operating_points")))
    assert bounds_json("benchmark_ex2.toml") != by_name
    capsys.readouterr()
    assert main(["bounds", "benchmark_ex3"]) == 2
    assert "cannot read problem file 'benchmark_ex3'" in capsys.readouterr().err


def test_the_build_ships_the_examples_as_package_data(tmp_path):
    """setuptools' build_py (what ``pip wheel`` runs, offline) on a copy of the checkout copies the examples
    (pyproject's [tool.setuptools.package-data]); without that table only ``__init__.py`` is copied."""
    import shutil
    import subprocess
    import sys

    src = tmp_path / "src"
    shutil.copytree(ROOT / "qftopt", src / "qftopt", ignore=shutil.ignore_patterns("__pycache__"))
    for f in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / f, src / f)
    subprocess.run([sys.executable, "-c", "from setuptools import setup; setup()", "-q", "build_py",
                    "--build-lib", str(tmp_path / "lib")], cwd=src, check=True, capture_output=True)
    built = tmp_path / "lib" / "qftopt" / "examples"
    assert sorted(p.stem for p in built.glob("*.toml")) == SHIPPED
    for name in SHIPPED:
        assert (built / f"{name}.toml").read_bytes() == qft.examples.path(name).read_bytes()


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in SHIPPED])
def test_problem_file_designs_and_verifies(name, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "design.json"
    assert main(["design", name, "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["success"] is True and d["status"] in ("optimal", "verified")
