"""Every shipped problem file goes through ``qftopt design`` and ends in a verified design."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from qftopt.cli import main

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SLOW = {"unstable_nmp_delay.toml", "random_three_param.toml"}      # ~170 s (convex backend) and ~50 s
FILES = sorted(p.name for p in EXAMPLES.glob("*.toml"))


def test_every_problem_file_is_listed():
    assert {"benchmark_ex2.toml", "operating_points.toml", "random_three_param.toml",
            "unstable_nmp_delay.toml"} <= set(FILES)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in FILES])
def test_problem_file_designs_and_verifies(name, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "design.json"
    assert main(["design", str(EXAMPLES / name), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["success"] is True and d["status"] in ("optimal", "verified")
