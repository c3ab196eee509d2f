"""The designs recorded in ``benchmarks/results/synthesis_cold_after.json`` are reproduced.

``benchmarks/synthesis.py --cold after`` records each single cold call's controller
(coefficients, highest power first) on the machine that ran it. Synthesis is a
deterministic function of its inputs (no wall-clock budget without ``time_limit``), so a
fresh checkout, CI included, must give the same controllers: coefficients and k_hf to 1e-6
relative. A design that depended on the machine or its load fails here.
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
RECORD = ROOT / "benchmarks" / "results" / "synthesis_cold_after.json"


def _benchmark_module():
    spec = importlib.util.spec_from_file_location("qftopt_bench_synthesis", ROOT / "benchmarks" / "synthesis.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


BENCH = _benchmark_module()
ROWS = json.loads(RECORD.read_text())
CASES = {(name, f"{z}/{p}"): (z, p, builder) for name, z, p, builder in BENCH.COLD_CASES}


def test_every_case_of_the_benchmark_is_recorded_with_its_design():
    recorded = {(r["case"], r["structure"]) for r in ROWS}
    assert recorded == set(CASES)
    for r in ROWS:
        if r["success"]:
            assert r["num"] and r["den"] and r["hf_gain"] > 0, r["case"]


def _normalized(num, den) -> np.ndarray:
    num, den = np.asarray(num, float), np.asarray(den, float)
    return np.concatenate([num / den[0], den / den[0]])


def _params():
    """Every recorded row; the FJR rows (40-50 s each on a loaded 2-core CI machine, which holds .ci/run
    under its 20 minutes) are ``slow``: the same reproduction, run with ``-m slow``."""
    return [pytest.param(r, id=f"{r['case']} {r['structure']}",
                         marks=[pytest.mark.slow] if r["case"].startswith("fjr") else []) for r in ROWS]


@pytest.mark.parametrize("row", _params())
def test_recorded_design_is_reproduced(row):
    z, p, builder = CASES[(row["case"], row["structure"])]
    res = BENCH.cold_call(z, p, builder)
    assert res.status.value == row["status"] and res.success == row["success"], res.message
    assert res.structure.label == row["found_structure"]
    if not row["success"]:
        return
    num = np.asarray(res.controller.num[0][0], float)
    den = np.asarray(res.controller.den[0][0], float)
    got, want = _normalized(num, den), _normalized(row["num"], row["den"])
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=0.0)
    assert res.hf_gain == pytest.approx(row["hf_gain"], rel=1e-6)
