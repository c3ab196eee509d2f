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

from problems import CATALOGUE, tolerance_tf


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
    assert res.success and res.status in (qft.Status.OPTIMAL, qft.Status.VERIFIED)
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
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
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


# ------------------------------------------------------- pre-solve machinery
@settings(max_examples=30, deadline=None)
@given(z=st.integers(0, 3), extra=st.integers(0, 2), integ=st.integers(0, 1), seed=st.integers(0, 10_000))
def test_log_response_jacobian_matches_finite_differences(z, extra, integ, seed):
    rng = np.random.default_rng(seed)
    p = z + extra
    if p + integ == 0:
        p = 1
    zp = int(rng.integers(0, z // 2 + 1))
    pp = int(rng.integers(0, p // 2 + 1))
    s = ControllerStructure(z, p, integ, zero_pairs=zp, pole_pairs=pp)
    x = np.r_[rng.normal(), rng.uniform(-2, 4, s.n_params - 1)]
    d = s.damping_indices()
    x[d] = rng.uniform(0.1, 0.95, d.size)
    om = np.geomspace(1e-2, 1e3, 40)
    Jm, Jp = s.log_response_jacobian(x, om)
    for i in range(s.n_params):
        h = 1e-6 * np.eye(s.n_params)[i]
        a, b = s.log_response(x + h, om), s.log_response(x - h, om)
        np.testing.assert_allclose(Jm[:, i], (a[0] - b[0]) / 2e-6, atol=1e-6)
        np.testing.assert_allclose(Jp[:, i], (a[1] - b[1]) / 2e-6, atol=1e-6)


def test_pool_constraints_are_the_worst_margins_with_their_gradient():
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    prob = DesignProblem(pr.templates, pr.specs, ControllerStructure(2, 3, zero_pairs=1, pole_pairs=0))
    x = prob.structure.spread_start(0.03, 300.0, 0.4, gain=50.0)
    v, J, which = prob.pool_constraints(x)
    # values: per spec and frequency, the worst plant's margin (tracking: spread excess / delta)
    for i, (spec, M) in enumerate(zip(prob.specs, prob.margins(x))):
        rows = np.flatnonzero(prob.pool.applies[i])
        worst = np.nanmax(M[rows], axis=1)
        if isinstance(spec, qft.Tracking):
            worst = worst / np.clip(prob.pool.delta_db[i][rows], 1e-4, 1.0)
        np.testing.assert_allclose(v[which == i], worst, rtol=1e-9, atol=1e-9)
    # gradient: central differences (the worst plant does not switch for a 1e-6 step here)
    fd = np.array([(prob.pool_constraints(x + h)[0] - prob.pool_constraints(x - h)[0]) / 2e-6
                   for h in 1e-6 * np.eye(x.size)]).T
    assert np.max(np.abs(J - fd) / (1 + np.abs(fd))) < 1e-5


def test_vectorized_gain_scan_matches_pointwise_evaluation():
    from qftopt.problem import _hurwitz_shifted, _max_real_root

    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    prob = DesignProblem(pr.templates, pr.specs, ControllerStructure(2, 3, zero_pairs=0, pole_pairs=1))
    x = prob.structure.spread_start(0.03, 300.0, 0.4)
    gains = np.linspace(-5.0, 15.0, 41)
    plants = prob.initial_stability_plants()
    scores, stable = prob._start_scores(x, gains), prob._stable_for_gains(x, gains, plants)
    for k, sc, stb in zip(gains, scores, stable):
        x[0] = k
        assert sc == pytest.approx(prob.start_score(x), abs=1e-9)
        assert stb == (prob.closed_loop_poles_max_real(x, plants) < -prob.stability_margin)
    assert stable.any() and not stable.all()
    # the Routh test of the shifted polynomial agrees with eigenvalues on random polynomials
    rng = np.random.default_rng(3)
    for n in range(1, 8):
        C = np.array([np.real(np.poly(-np.exp(rng.normal(0, 1.5, n)) + rng.normal(0, 0.4, n)))
                      for _ in range(300)])
        np.testing.assert_array_equal(_hurwitz_shifted(C, 0.05), _max_real_root(C) < -0.05)


def test_presolve_reaches_a_point_that_meets_the_whole_pool():
    from qftopt.synthesis.presolve import presolve

    ts, specs, structure = CATALOGUE[0].build()
    prob = DesignProblem(ts, specs, structure)
    lo, hi = structure.bounds(5e-3, 100.0)
    out = presolve(prob, structure.spread_start(0.2, 30.0, gain=1.0), prob.initial_stability_plants(), lo, hi)
    assert out.feasible and out.stable and out.slack == 0.0
    assert prob.worst_margin(out.x) <= -0.5e-3          # the 1e-3 dB backoff, up to SLSQP's tolerance
    assert prob.closed_loop_poles_max_real(out.x) < 0


@pytest.mark.parametrize("presolve", [True, False], ids=["presolve", "ipopt-only"])
def test_catalogue_with_and_without_presolve(presolve):
    """Both paths of the IPOPT backend reach a verified controller of (nearly) the same cost."""
    ts, specs, structure = CATALOGUE[0].build()
    res = qft.synthesize(ts, specs, structure, options={"presolve": presolve})
    assert res.success
    _independent_check(ts, specs, res)
    ref = qft.synthesize(ts, specs, structure, options={"presolve": not presolve})
    assert abs(res.hf_gain_db - ref.hf_gain_db) < 6.0


def _noise_peak_db(G, ts, w):
    P0 = ts.response(w)[:, ts.nominal_index]
    Gw = G(1j * w)
    return float(np.max(20 * np.log10(np.abs(Gw / (1 + Gw * P0)))))


@pytest.mark.parametrize("objective", ["crossover", "noise"])
def test_other_objectives_improve_on_the_hf_gain_design(objective):
    """Warm-started at the hf_gain optimum (which meets the pool), the crossover / noise
    designs are verified and no worse than it in their own objective, measured independently
    on a dense grid."""
    ts, specs, structure = CATALOGUE[0].build()
    base = qft.synthesize(ts, specs, structure)
    res = qft.synthesize(ts, specs, structure, objective=objective, warm_start=base.controller)
    assert res.success and res.objective == objective
    _independent_check(ts, specs, res)
    w = np.geomspace(ts.omega.min() / 10, ts.omega.max() * 10, 4000)
    if objective == "crossover":
        assert res.crossover <= base.crossover * 1.01
    else:
        assert _noise_peak_db(res.controller, ts, w) <= _noise_peak_db(base.controller, ts, w) + 0.05


@pytest.mark.slow
def test_fjr_automatic_design_beats_the_paper():
    """Issue target: the automatic 2/2 design meets every spec on the LTIE templates (box corners
    included) with k_hf <= 1.45e5 (103 dB); the paper's G has 129.2 dB."""
    from qftopt.fjr import paper_design, paper_problem
    from qftopt.fjr.report import VERIFICATION_FAMILY

    case = next(c for c in CATALOGUE if c.name == "fjr_2_2")
    ts, specs, structure = case.build()
    dense, _ = paper_problem(**VERIFICATION_FAMILY)
    res = qft.synthesize(ts, specs, structure, warm_start=paper_design()["G"], verification=dense)
    assert res.success and res.verification.stable
    assert res.verification.n_plants >= dense.n_plants > ts.n_plants and res.verification.omega.size >= 1000
    assert res.hf_gain <= 1.45e5
    paper_k = 2889567.08
    assert 20 * math.log10(paper_k / res.hf_gain) >= 26.0


@pytest.mark.slow
def test_example2_beats_the_published_qft_toolbox_design():
    """The QFT Toolbox's Example 2 controller meets our Example 2 specs (so it is a fair
    reference); our verified 2/3 design has a k_hf at least 10 dB lower."""
    from problems import PUBLISHED_EX2_G

    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    v = qft.verify(pr.templates.plant, pr.specs, PUBLISHED_EX2_G, design_omega=pr.templates.omega, plants="dense")
    assert v.success and v.stable
    k_pub = 3.0787e6
    res = qft.synthesize(pr.templates, pr.specs, ControllerStructure(2, 3))
    assert res.success
    _independent_check(pr.templates, pr.specs, res)
    assert 20 * math.log10(k_pub / res.hf_gain) >= 10.0


@pytest.mark.parametrize("objective", ["hf_gain", "noise", "crossover"])
def test_mapped_and_expanded_nlp_graphs_agree(objective):
    """The MX graph of mapped scalar functions (used for short runs) and the SX expression graph
    are the same NLP: equal constraint values, and IPOPT takes the same iterates on both."""
    from qftopt.synthesis.ipopt import IpoptModel
    from qftopt.synthesis.presolve import presolve

    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    st_ = ControllerStructure(1, 2, zero_pairs=0, pole_pairs=1)
    prob = DesignProblem(pr.templates, pr.specs, st_, objective, pool=build_pool(pr.templates, pr.specs, per_decade=10))
    lo, hi = st_.bounds(1e-3, 1e3)
    x0 = st_.spread_start(0.03, 300.0, 0.4)
    x0, _, _ = prob.gain_for_start(x0)
    x = presolve(prob, x0, prob.nearly_unstable_plants(x0), lo, hi, backoff_db=0.01).x
    act = prob.initial_active(x).union(prob.violations(x)[0])
    stab = prob.nearly_unstable_plants(x)
    opts = {"max_iter": 8}
    a = IpoptModel(prob, act, x, stability_plants=stab, backoff_db=0.01, mapped=False, options=opts)
    b = IpoptModel(prob, act, x, stability_plants=stab, backoff_db=0.01, mapped=True, options=opts)
    assert a.n_constraints == b.n_constraints
    w = np.r_[x, a._initial_aux(x), 0.3]
    np.testing.assert_allclose(np.asarray(a._g(w)).ravel(), np.asarray(b._g(w)).ravel(), rtol=1e-10, atol=1e-10)
    ra, rb = a.solve(x, elastic=False), b.solve(x, elastic=False)
    assert ra.iterations == rb.iterations > 0 and ra.ipopt_status == rb.ipopt_status
    np.testing.assert_allclose(ra.x, rb.x, rtol=1e-6, atol=1e-6)


def test_routh_stability_flags_agree_with_eigenvalues():
    """closed_loop_stable (shifted Routh test) against companion-matrix eigenvalues, on the
    servo and Example 2 families over a gain sweep that crosses the stability boundary."""
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    for ts, specs, structure in (CATALOGUE[0].build(), (pr.templates, pr.specs, ControllerStructure(1, 2))):
        prob = DesignProblem(ts, specs, structure)
        x = structure.spread_start(0.05, 500.0, 0.3)
        seen = set()
        for k in np.linspace(-6.0, 16.0, 45):
            x[0] = k
            flags = prob.closed_loop_stable(x)
            ref = prob.closed_loop_max_real(x) < -prob.stability_margin
            np.testing.assert_array_equal(flags, ref)
            seen.update(flags.tolist())
        assert seen == {True, False}
