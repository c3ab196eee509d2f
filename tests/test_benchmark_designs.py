"""The designs recorded by the other benchmarks (``backends.json``, ``synthesis.json``,
``published.json``) are reproduced, as ``test_benchmark_reproduction.py`` does for the cold calls.

Synthesis is a deterministic function of its inputs (no wall-clock budget without ``time_limit``),
so every IPOPT design recorded on the benchmark machine must come back on a fresh checkout to 1e-6
relative. Two kinds of check:

* records against records (no computation): a design that two benchmarks obtain from the same call
  (Example 2 cold, default options) must be the same design in both files;
* records against a new run: the IPOPT designs of ``backends.json`` (cold, and warm-started from
  the recorded convex controller, which is read from the file, so the convex run itself, bounded by
  a wall-clock ``time_limit``, is not repeated) and the verification of the published design.

The Example 2 2/3 and FJR rows of ``backends.json`` take 5-17 s each and are marked ``slow``.
"""
from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import control
import numpy as np
import pytest

import qftopt as qft

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def _module(name: str):
    spec = importlib.util.spec_from_file_location(f"qftopt_bench_{name}", ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


BACKENDS = json.loads((RESULTS / "backends.json").read_text())["rows"]
COLD = json.loads((RESULTS / "synthesis_cold_after.json").read_text())
SYNTHESIS = json.loads((RESULTS / "synthesis.json").read_text())
PUBLISHED = json.loads((RESULTS / "published.json").read_text())
SLOW_CASES = {"ex2_2_3", "fjr_2_2", "fjr_3_3"}   # ex2_2_3 cold is also in test_benchmark_reproduction
COLUMNS = ("ipopt", "ipopt_warm", "ipopt_warm_only")


def _normalized(num, den) -> np.ndarray:
    num, den = np.asarray(num, float), np.asarray(den, float)
    return np.concatenate([num / den[0], den / den[0]])


def _assert_same(num, den, want_num, want_den) -> None:
    got, want = _normalized(num, den), _normalized(want_num, want_den)
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=0.0)


def _row(case: str) -> dict:
    return next(r for r in BACKENDS if r["case"] == case)


def _cold(case: str, structure: str) -> dict:
    return next(r for r in COLD if r["case"] == case and r["structure"] == structure)


@pytest.mark.parametrize("case,structure", [("ex2_1_2", "1/2"), ("ex2_2_3", "2/3")])
def test_backends_cold_ipopt_designs_are_the_cold_benchmark_designs(case, structure):
    """backends.py's IPOPT column is the same cold default call as synthesis.py --cold."""
    got, want = _row(case)["ipopt"], _cold("example2", structure)
    assert got["success"] and want["success"]
    _assert_same(got["controller"]["num"], got["controller"]["den"], want["num"], want["den"])
    assert got["hf_gain"] == pytest.approx(want["hf_gain"], rel=1e-6)


@pytest.mark.parametrize("structure", ["1/2", "2/3"])
def test_synthesis_and_published_example2_rows_are_the_cold_design(structure):
    """synthesis.py's repeated Example 2 calls and published.py's 'ours' rows record the cold design."""
    want = _cold("example2", structure)
    rows = [r for r in SYNTHESIS if r.get("case") == "example2" and r.get("structure") == structure]
    ours = [r for r in PUBLISHED["ours"] if r["structure"] == structure]
    assert rows and ours
    for r in rows + ours:
        assert r["success"]
        assert r["hf_gain"] == pytest.approx(want["hf_gain"], rel=1e-6)
        poles = np.sort_complex(np.array([complex(p) for p in r["poles"]]))
        np.testing.assert_allclose(poles, np.sort_complex(np.roots(want["den"])), rtol=1e-6)


def _backend_params():
    out = []
    for r in BACKENDS:
        for col in COLUMNS:
            if r.get(col) is None or not r[col]["success"]:
                continue
            marks = [pytest.mark.slow] if r["case"] in SLOW_CASES else []
            out.append(pytest.param(r["case"], col, marks=marks, id=f"{r['case']}-{col}"))
    return out


@pytest.mark.parametrize("case,column", _backend_params())
def test_backends_ipopt_design_is_reproduced(case, column):
    bench = _module("backends")
    sys.path.insert(0, str(ROOT / "tests"))
    row = _row(case)
    ts, specs, st = bench._cases()[case]()
    kw: dict = {}
    if column != "ipopt":
        conv = row["convex"]["controller"]
        kw["warm_start"] = control.tf(conv["num"], conv["den"])
        if column == "ipopt_warm_only":
            kw["options"] = {"n_starts": 0}
    res = qft.synthesize(ts, specs, st, raise_on_failure=False, **kw)
    rec = row[column]
    assert res.status.value == rec["status"] and res.success, res.message
    _assert_same(res.controller.num[0][0], res.controller.den[0][0], rec["controller"]["num"], rec["controller"]["den"])
    assert res.hf_gain == pytest.approx(rec["hf_gain"], rel=1e-6)


def test_published_design_verification_is_reproduced():
    bench = _module("published")
    want = PUBLISHED["published"][0]
    pr = qft.examples.load("benchmark_ex2")
    v = qft.verify(pr.templates.plant, pr.specs, bench.QFT_TOOLBOX_EX2_G, design_omega=pr.templates.omega,
                   plants="dense")
    assert bool(v.success) == want["verified"] and bool(v.stable) == want["stable"]
    assert (int(v.omega.size), int(v.n_plants)) == (want["n_omega"], want["n_plants"])
    assert v.worst_margin_db == pytest.approx(want["worst_margin_db"], rel=1e-6)


STRUCTURES = json.loads((RESULTS / "fjr_structures.json").read_text())


def _fjr_rows():
    rows = [r for r in SYNTHESIS if r.get("case") in ("fjr", "fjr (IPOPT only)")]
    rows += [{**r, "_from": "fjr_structures"} for r in STRUCTURES if r["success"]]
    return [pytest.param(r, marks=pytest.mark.slow,
                         id=f"{r.get('_from', 'synthesis')}-{r['case']}-{r['structure']}") for r in rows]


@pytest.fixture(scope="module")
def fjr_problem():
    from qftopt.fjr import paper_design, paper_problem
    from qftopt.fjr.report import VERIFICATION_FAMILY

    ts, specs = paper_problem()
    dense, _ = paper_problem(**VERIFICATION_FAMILY)
    return ts, specs, dense, paper_design()["G"]


@pytest.mark.parametrize("row", _fjr_rows())
def test_fjr_benchmark_design_is_reproduced(row, fjr_problem):
    """synthesis.py --fjr --compare (warm from the paper's G) and --structures (warm for 2/2 only),
    verified on the dense LTIE family: the same k_hf and roots."""
    ts, specs, dense, G = fjr_problem
    z, p = (int(v) for v in row["structure"].split("/"))
    warm = G if row.get("_from") is None or (z, p) == (2, 2) else None
    res = qft.synthesize(ts, specs, qft.ControllerStructure(z, p), raise_on_failure=False, warm_start=warm,
                         verification=dense, options=row.get("options") or None)
    assert res.status.value == row["status"] and res.success == row["success"], res.message
    assert res.hf_gain == pytest.approx(row["hf_gain"], rel=1e-6)
    for key, got in (("zeros", res.controller.zeros()), ("poles", res.controller.poles())):
        want = np.sort_complex(np.array([complex(v) for v in row[key]]))
        np.testing.assert_allclose(np.sort_complex(np.asarray(got, complex)), want, rtol=1e-6)


SWEEP = json.loads((RESULTS / "sweep.json").read_text())


@pytest.mark.parametrize("other", ["fjr_serial", "fjr_dask"])
def test_sweep_benchmark_gives_the_same_points_on_every_executor(other):
    """benchmarks/sweep.py's FJR sweep ran serially, on a process pool and on Dask: the same points
    (status, effective structure, k_hf and controller to 1e-9)."""
    if SWEEP.get(other) is None:
        pytest.fail(f"sweep.json has no {other} run")
    for a, b in zip(SWEEP["fjr"]["points"], SWEEP[other]["points"], strict=True):
        assert (a["zeros"], a["poles"], a["status"]) == (b["zeros"], b["poles"], b["status"])
        if a["controller"] is not None:
            _assert_same(a["controller"]["num"], a["controller"]["den"], b["controller"]["num"], b["controller"]["den"])
            assert a["hf_gain"] == pytest.approx(b["hf_gain"], rel=1e-9)


def _sweep_heads():
    """The Example 2 sweep points that are a chain's first structure: a cold synthesis each."""
    pts = SWEEP["ex2"]["points"]
    heads = [p for p in pts if p.get("warm_from") is None and p["source"] == "cold" and p["controller"]]
    return [pytest.param(p, id=f"{p['zeros']}/{p['poles']}",
                         marks=[pytest.mark.slow] if p["time_s"] > 5 else []) for p in heads]


@pytest.mark.parametrize("point", _sweep_heads())
def test_sweep_benchmark_cold_point_is_reproduced(point):
    pr = qft.examples.load("benchmark_ex2")
    res = qft.synthesize(pr.templates, pr.specs, qft.ControllerStructure(point["zeros"], point["poles"]),
                         raise_on_failure=False)
    assert res.success, res.message
    _assert_same(res.controller.num[0][0], res.controller.den[0][0], point["controller"]["num"],
                 point["controller"]["den"])
    assert res.hf_gain == pytest.approx(point["hf_gain"], rel=1e-6)
