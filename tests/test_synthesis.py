"""Controller structures, the backend-neutral formulation, and synthesis with IPOPT."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qftopt as qft
from qftopt.controllers import ControllerStructure, lead_lag, pid
from qftopt.problem import DesignProblem, build_pool, routh_first_column, shift_scale_matrix
from qftopt.synthesis import BACKENDS

from problems import CATALOGUE, EXAMPLES, tolerance_tf


# ------------------------------------------------------------------ structures
@settings(max_examples=40, deadline=None)
@given(z=st.integers(0, 3), extra=st.integers(0, 2), integ=st.integers(0, 1), seed=st.integers(0, 10_000))
def test_structure_round_trip(z, extra, integ, seed):
    """parameters -> transfer function -> parameters, for every real/complex split."""
    rng = np.random.default_rng(seed)
    base = ControllerStructure(z, z + extra, integrators=integ)
    for sv in base.variants():
        lo, hi = sv.bounds(1e-2, 1e3)
        x = lo + (hi - lo) * rng.uniform(0.05, 0.95, sv.n_params)
        x[0] = rng.uniform(-3, 3)
        G = sv.to_tf(x)
        x2 = sv.from_tf(G)
        G2 = sv.to_tf(x2)
        w = np.geomspace(1e-2, 1e3, 30)
        np.testing.assert_allclose(G2(1j * w), G(1j * w), rtol=1e-6)
        assert sv.hf_gain(x2) == pytest.approx(math.exp(x[0]), rel=1e-9)
        # stable and minimum phase by construction
        assert np.all(G.poles().real[np.abs(G.poles()) > 1e-9] < 0)
        assert np.all(G.zeros().real < 0)
        # log_response is the exact frequency response with a continuous phase
        lm, ph = sv.log_response(x, w)
        np.testing.assert_allclose(np.exp(lm + 1j * ph), G(1j * w), rtol=1e-9)
        assert np.all(np.abs(np.diff(ph)) < np.pi)


def test_structure_errors_and_named_cases():
    with pytest.raises(qft.InputError, match="improper"):
        ControllerStructure(3, 1)
    with pytest.raises(qft.InputError, match="non-negative"):
        ControllerStructure(-1, 1)
    with pytest.raises(qft.InputError, match="right|left half plane"):
        ControllerStructure(1, 1).from_tf(control.tf([1, -1], [1, 1]))
    with pytest.raises(qft.InputError, match="poles at s = 0"):
        ControllerStructure(1, 1).from_tf(control.tf([1, 1], [1, 0]))
    with pytest.raises(qft.InputError, match="expected 3 parameters"):
        ControllerStructure(1, 1).to_tf([0.0, 1.0])
    assert lead_lag().label == "1/1"
    assert pid().integrators == 1 and pid().zeros == 2
    # the hf gain is lim s^r G(s)
    st_ = ControllerStructure(1, 3, complex_pairs=False)
    x = np.log([7.0, 2.0, 3.0, 5.0, 11.0])
    G = st_.to_tf(x)
    s = 1e6j
    assert abs(G(s) * s ** st_.relative_degree) == pytest.approx(7.0, rel=1e-5)


# ------------------------------------------------------------------ formulation
def test_routh_matches_eigenvalues():
    rng = np.random.default_rng(1)
    for _ in range(200):
        n = rng.integers(1, 8)
        c = np.r_[1.0, rng.uniform(0.01, 5, n)]
        first = routh_first_column(list(c))
        stable = np.all(np.roots(c).real < 0)
        assert (min(first) > 0) == stable


def test_shift_scale_matrix_is_a_substitution():
    c = np.array([1.0, 3.0, -2.0, 0.5])
    M = shift_scale_matrix(3, 0.7, 2.5)
    for s in (0.3, -1.2, 2.0):
        assert np.polyval(c @ M, s) == pytest.approx(np.polyval(c, 2.5 * s - 0.7))


def test_margins_equal_the_specs_own_evaluation():
    ts, specs, structure = CATALOGUE[0].build()
    prob = DesignProblem(ts, specs, structure)
    x = structure.spread_start(0.1, 30.0, gain=3.0)
    G = structure.to_tf(x)
    M = prob.margins(x)
    P = ts.response(prob.pool.omega)
    L = G(1j * prob.pool.omega)[:, None] * P
    for spec, Mi, m in zip(specs, M, prob.pool.applies):
        ref = spec.margin_db(prob.pool.omega[m], L[m], P[m], G(1j * prob.pool.omega[m]))
        np.testing.assert_allclose(Mi[m], ref, atol=1e-9)
        assert np.all(np.isnan(Mi[~m]))


def test_closed_loop_max_real_against_python_control():
    ts, specs, structure = CATALOGUE[0].build()
    prob = DesignProblem(ts, specs, structure)
    x = structure.spread_start(0.1, 30.0, gain=3.0)
    G = structure.to_tf(x)
    got = prob.closed_loop_max_real(x)
    for k in range(ts.n_plants):
        cl = control.feedback(G * ts.models.tf(k), 1)
        assert got[k] == pytest.approx(np.max(cl.poles().real), abs=1e-9)


# ------------------------------------------------------------------ synthesis
def _independent_check(ts, specs, res):
    """Re-verify with python-control: dense frequency grid, every template plant, closed-loop poles."""
    G = res.controller
    w = np.union1d(np.geomspace(ts.omega.min() / 10, ts.omega.max() * 10, 1500), ts.omega)
    P = ts.response(w)
    L = G(1j * w)[:, None] * P
    for spec in specs:
        band = spec.applies(w, design=False)
        m = spec.margin_db(w[band], L[band], P[band], G(1j * w[band]))
        assert np.max(m) <= 1e-6, spec.kind
    for k in range(ts.n_plants):
        cl = control.feedback(G * ts.models.tf(k), 1)
        assert np.max(cl.poles().real) < 0


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", [c for c in CATALOGUE if not c.slow], ids=lambda c: c.name)
def test_catalogue(case, backend):
    ts, specs, structure = case.build()
    res = qft.synthesize(ts, specs, structure, backend=backend)
    assert res.success and res.status in (qft.Status.OPTIMAL, qft.Status.OPTIMAL_INACCURATE)
    assert res.verification.success and res.verification.stable
    _independent_check(ts, specs, res)
    d = res.to_dict()
    assert d["success"] and d["controller"]["num"] and d["timings"]["total_s"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", [c for c in CATALOGUE if c.slow], ids=lambda c: c.name)
def test_catalogue_slow(case, backend):
    ts, specs, structure = case.build()
    res = qft.synthesize(ts, specs, structure, backend=backend)
    assert res.success
    _independent_check(ts, specs, res)


def test_lead_lag_is_no_worse_than_a_brute_force_grid():
    """Servo problem: the synthesized k_hf against a grid over (zero, pole) with the least
    feasible gain for each (bisection on the exact pool margins and stability)."""
    ts, specs, structure = CATALOGUE[0].build()
    res = qft.synthesize(ts, specs, structure)
    prob = DesignProblem(ts, specs, ControllerStructure(1, 1))
    best = math.inf
    for z in np.geomspace(0.01, 100, 25):
        for p in np.geomspace(0.01, 1000, 25):
            def ok(lk):
                x = np.array([lk, math.log(z), math.log(p)])
                return prob.worst_margin(x) <= 0 and prob.closed_loop_poles_max_real(x) < 0
            grid = np.linspace(-12, 12, 97)
            feas = [lk for lk in grid if ok(lk)]
            if feas:
                best = min(best, math.exp(feas[0]))
    assert res.hf_gain <= best * 1.02


@pytest.mark.slow
def test_infeasible_specs_raise_naming_a_frequency():
    """|T| <= 1.01 with a narrow tracking band on Example 2's plant: no controller exists."""
    pr = qft.load_problem(EXAMPLES / "benchmark_ex2.toml")
    lo, hi = tolerance_tf()
    specs = [qft.RobustStability(1.01), qft.Tracking(lo, lo * 1.05, omega=[0.1, 0.5, 1.0, 15.0])]
    with pytest.raises(qft.SynthesisError) as exc:
        qft.synthesize(pr.templates, specs, ControllerStructure(1, 2))
    msg = str(exc.value)
    assert "rad/s" in msg and "omega" in msg
    res = exc.value.result
    assert res.status == qft.Status.INFEASIBLE and not res.success
    # the binding spec and frequency are named (from the bounds check, or from the
    # least-violating candidate on the dense grid)
    assert res.binding and res.binding[0]["omega"] > 0
    assert f"{res.binding[0]['omega']:.4g}" in msg and res.binding[0]["kind"] in msg


def test_bad_arguments():
    ts, specs, structure = CATALOGUE[0].build()
    with pytest.raises(qft.InputError, match="backend"):
        qft.synthesize(ts, specs, structure, backend="simplex")
    with pytest.raises(qft.InputError, match="option"):
        qft.synthesize(ts, specs, structure, options={"n_strats": 3})
    with pytest.raises(qft.InputError, match="objective"):
        qft.synthesize(ts, specs, structure, objective="bandwidth")


def test_contradictory_specs_fail_fast_naming_the_frequency():
    """|S| <= 0.1 and |T| <= 0.5 at 2 rad/s contradict |S + T| = 1: infeasible at that frequency."""
    ts, _, structure = CATALOGUE[0].build()
    specs = [qft.RobustStability(0.5, omega=[2.0]), qft.Sensitivity(0.1, omega=[2.0])]
    with pytest.raises(qft.SynthesisError, match=r"omega=2 rad/s") as exc:
        qft.synthesize(ts, specs, structure)
    res = exc.value.result
    assert res.status == qft.Status.INFEASIBLE and res.controller is None
    assert res.binding[0]["omega"] == 2.0
    out = qft.synthesize(ts, specs, structure, raise_on_failure=False)
    assert not out.success and not out


def test_denser_template_set_for_verification():
    """Design on 2 plants, verify on 12 (TemplateSets without a plant): plants of the denser set
    that bind are merged into the design set until the result passes on all 12."""
    import dataclasses

    p = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 4), "a": (1, 3)}, nominal={"k": 1, "a": 1})
    w = [0.5, 2.0, 10.0]
    strip = lambda ts: dataclasses.replace(ts, plant=None, samples=None)  # noqa: E731
    coarse = strip(qft.TemplateSet.from_plant(p, w, sampling="list",
                                              points=[{"k": 1, "a": 1}, {"k": 2, "a": 2}]))
    dense = strip(qft.TemplateSet.from_plant(p, w, points={"k": 4, "a": 3}))
    specs = [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])]
    res = qft.synthesize(coarse, specs, ControllerStructure(1, 1), verification=dense)
    assert res.success and res.verification.n_plants == dense.n_plants
    assert res.refinements >= 1  # the 2-plant design fails on the dense set first
    _independent_check(dense, specs, res)
