"""The global phase of the synthesis (qftopt.synthesis.global_phase): the gain scan against an
independent brute force over the placement grid, determinism, and what the coverage says."""
from __future__ import annotations

import math

import numpy as np
import pytest

import qftopt as qft
from qftopt.problem import DesignProblem
from qftopt.synthesis import global_phase as gp
from qftopt.synthesis.context import RunContext
from qftopt.synthesis.settings import Settings


def _servo():
    p = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 5), "a": (1, 3)}, nominal={"k": 1, "a": 1})
    ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=3)
    specs = [qft.RobustStability(1.2), qft.Sensitivity(0.5, omega=[0.1])]
    return ts, specs


def _ctx(**options):
    return RunContext(Settings.from_options(options or None, objective="hf_gain", backend="ipopt"))


def _brute_least_gain(prob: DesignProblem, x: np.ndarray, backoff: float) -> float:
    """The least ln k whose design-frequency rows all hold with ``backoff`` and whose closed loops (the
    scan's stability plants) are stable, point by point with DesignProblem.margins and
    closed_loop_stable (no code shared with the scan): a grid of step 0.2 on [-10, 10], then a grid
    of step 1e-3 below the first feasible point found."""
    plants = prob.initial_stability_plants()
    dsg = prob.pool.is_design

    def ok(lnk: float) -> bool:
        y = np.array(x, float)
        y[0] = lnk
        worst = max(float(np.nanmax(m[dsg])) for m in prob.margins(y, design_only=True) if np.any(~np.isnan(m[dsg])))
        return worst <= -backoff and bool(np.all(prob.closed_loop_stable(y, plants)))

    coarse = next((v for v in np.linspace(-10.0, 10.0, 101) if ok(v)), None)
    if coarse is None:
        return math.inf
    return float(next((v for v in np.linspace(coarse - 0.2, coarse, 201) if ok(v)), coarse))


def test_gain_scan_matches_a_brute_force_over_the_placement_grid():
    ts, specs = _servo()
    prob = DesignProblem(ts, specs, qft.ControllerStructure(1, 1))
    s = Settings.from_options(None, objective="hf_gain", backend="ipopt")
    lower, upper = s.root_bounds(prob)
    X = gp.placement_grid(prob, lower, upper)
    assert X.shape == (gp.ZERO_POINTS * gp.POLE_POINTS, 3)
    lnk, _ = gp.GainScan(prob, prob.pool.is_design, backoff_db=s.backoff_db).least(X)
    brute = np.array([_brute_least_gain(prob, x, s.backoff_db) for x in X])
    assert np.isfinite(brute).sum() >= 3
    # the optimum over the placement grid, and the placement that attains it, are the brute force's
    assert int(np.argmin(lnk)) == int(np.argmin(brute))
    assert abs(float(np.min(lnk)) - float(np.min(brute))) <= 2e-3
    both = np.isfinite(lnk) & np.isfinite(brute)
    assert np.all(lnk[both] >= brute[both] - 2e-3)      # the scan never claims a gain the rows refuse


def test_global_phase_hands_off_distinct_starts_and_says_what_it_covered():
    ts, specs = _servo()
    ctx = _ctx()
    prob = DesignProblem(ts, specs, qft.ControllerStructure(1, 2, zero_pairs=0, pole_pairs=1))
    starts, cov = gp.global_phase(ctx, [prob])
    v = cov.variants[0]
    lower, upper = ctx.settings.root_bounds(prob)
    assert v.coarse_placements == gp.placement_grid(prob, lower, upper).shape[0]
    assert v.refined_placements > 0 and v.levels == gp.LEVELS and v.handed_off == len(starts[0]) >= 1
    assert v.root_range == pytest.approx((math.exp(lower[1]), math.exp(upper[1])))
    # coarse placements met the design-frequency rows; the refinement's finer rows may refuse them all
    assert v.feasible >= 1 and (math.isnan(v.best_objective) or math.isfinite(v.best_objective))
    for x in starts[0]:
        assert np.all(x[1:] >= lower[1:] - 1e-12) and np.all(x[1:] <= upper[1:] + 1e-12)
    d = cov.to_dict()
    assert d["placements"] == v.coarse_placements + v.refined_placements and d["skipped"] == ""


def test_synthesis_is_deterministic_reports_the_coverage_and_is_never_worse_than_the_local_phase():
    ts, specs = _servo()
    st = qft.ControllerStructure(1, 1)
    a = qft.synthesize(ts, specs, st)
    b = qft.synthesize(ts, specs, st)
    off = qft.synthesize(ts, specs, st, options={"global_phase": False})
    assert a.success and b.success and off.success
    assert np.allclose(a.params, b.params, rtol=1e-12, atol=1e-12) and a.structure == b.structure
    cov = a.global_coverage
    assert cov is not None and [(v.zero_pairs, v.pole_pairs) for v in cov.variants] == \
        [(v.zero_pairs, v.pole_pairs) for v in st.variants()]
    assert a.to_dict()["global_coverage"]["placements"] == cov.placements > 0 and cov.polished >= 1
    assert off.global_coverage.skipped == "global_phase=False" and off.global_coverage.variants == ()
    assert a.hf_gain_db <= off.hf_gain_db + 0.05


@pytest.mark.parametrize("kw, reason", [({"objective": "crossover"}, "objective 'crossover'"),
                                        ({"structure": qft.ControllerStructure(2, 4)}, "4 poles")])
def test_the_coverage_says_why_the_scan_did_not_run(kw, reason):
    ts, specs = _servo()
    ctx = RunContext(Settings.from_options(None, objective=kw.get("objective", "hf_gain"), backend="ipopt"))
    prob = DesignProblem(ts, specs, kw.get("structure", qft.ControllerStructure(1, 1)))
    starts, cov = gp.global_phase(ctx, [prob])
    assert starts == {} and cov.variants == () and cov.skipped.startswith(reason)


def test_toolbox_example1_design_beats_the_hand_design_checked_by_brute_force():
    """QFT Toolbox Example 1 (qftex1, three parameters, output- and input-disturbance specs): the
    local multistart alone ended 7.3 dB above the best verified 1/2 design (its complex-pole
    variant's pre-solve found no feasible start). With the global phase the cold 1/2 design is
    below the toolbox's own hand design (114.82 dB) by more than 3 dB; both are checked here by
    brute force: closed-loop roots and |L/(1+L)| <= 1.2 on a 9 x 9 x 9 parameter grid and a dense
    frequency grid."""
    import control

    pr = qft.load_problem(qft.examples.path("qft_toolbox_ex1"))
    hand = control.tf(379 * np.array([1 / 42, 1]), [1 / 247 ** 2, 1 / 247, 1])
    res = qft.synthesize(pr.templates, list(pr.specs), qft.ControllerStructure(1, 2))
    assert res.success and res.verification.success
    assert 20 * np.log10(379 / 42 * 247 ** 2) == pytest.approx(114.8157, abs=1e-3)
    assert res.hf_gain_db <= 114.82 - 3.0
    k, a, b = np.meshgrid(np.linspace(1, 10, 9), np.linspace(1, 5, 9), np.linspace(20, 30, 9), indexing="ij")
    k, a, b = k.ravel(), a.ravel(), b.ravel()
    w = np.logspace(-3, 5, 4000)
    s = 1j * w[:, None]
    for G in (hand, res.controller):
        ng, dg = np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float)
        L = np.polyval(ng, s) / np.polyval(dg, s) * k / ((s + a) * (s + b))
        assert np.max(np.abs(L / (1 + L))) <= 1.2 * (1 + 1e-3)
        for ki, ai, bi in zip(k, a, b):   # characteristic polynomial dg (s+a)(s+b) + k ng
            char = np.polyadd(np.polymul(dg, np.polymul([1, ai], [1, bi])), ki * ng)
            assert np.max(np.roots(char).real) < 0
