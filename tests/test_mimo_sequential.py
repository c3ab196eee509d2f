"""Sequential loop closing: equivalent plants, exact bilinear bounds and the covering bounds, against
brute force on the full MIMO closed loop (np.linalg.inv per plant)."""
from __future__ import annotations

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.mimo import MatrixPlant, MatrixTemplateSet
from qftopt.mimo.equivalent import (close_loops, controller_values, element_coefficients, equivalent_models,
                                    equivalent_plant)
from qftopt.mimo.loops import _row_covering, loop_problem


def _random_plants(rng: np.random.Generator, n: int, n_w: int = 3, n_p: int = 4) -> np.ndarray:
    return rng.normal(size=(n_w, n_p, n, n)) + 1j * rng.normal(size=(n_w, n_p, n, n))


def _brute(P: np.ndarray, g: np.ndarray, kind: str) -> np.ndarray:
    n = P.shape[-1]
    out = np.empty(P.shape, dtype=complex)
    for w in range(P.shape[0]):
        G = np.diag(g[w])
        for p in range(P.shape[1]):
            S = np.linalg.inv(np.eye(n) + P[w, p] @ G)
            out[w, p] = {"S": S, "T": S @ P[w, p] @ G, "PS": P[w, p] @ S, "GS": G @ S}[kind]
    return out


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("kind", ["S", "T", "PS", "GS"])
def test_element_coefficients_are_exact(n, kind):
    rng = np.random.default_rng(3 + n)
    P = _random_plants(rng, n)
    g = rng.normal(size=(3, n)) + 1j * rng.normal(size=(3, n))
    ref = _brute(P, g, kind)
    for k in range(n):
        for i in range(n):
            for j in range(n):
                a, b, pe = element_coefficients(P, g, k, kind, i, j)
                L = pe * g[:, k][:, None]
                np.testing.assert_allclose((a + b * L) / (1 + L), ref[..., i, j], rtol=1e-9, atol=1e-12)


def test_equivalent_plant_2x2_closed_form():
    rng = np.random.default_rng(1)
    P = _random_plants(rng, 2)
    g = rng.normal(size=(3, 2)) + 1j * rng.normal(size=(3, 2))
    p = P
    ref = p[..., 1, 1] - p[..., 0, 1] * p[..., 1, 0] * g[:, 0, None] / (1 + p[..., 0, 0] * g[:, 0, None])
    np.testing.assert_allclose(equivalent_plant(P, g, 1), ref, rtol=1e-12)
    # s_22 = 1/(1 + p22e g2) on the full loop
    S = _brute(P, g, "S")
    np.testing.assert_allclose(1 / (1 + ref * g[:, 1, None]), S[..., 1, 1], rtol=1e-10)


def test_close_loops_is_the_schur_complement():
    rng = np.random.default_rng(2)
    P = _random_plants(rng, 3)
    g = rng.normal(size=(3, 3)) + 1j * rng.normal(size=(3, 3))
    Q, rest = close_loops(P, g, [2, 0])
    assert rest == [1]
    D = [0, 2]
    for w in range(3):
        for p in range(4):
            Pw = P[w, p]
            GD = np.diag(g[w, D])
            ref = Pw[1, 1] - Pw[1, D] @ GD @ np.linalg.inv(np.eye(2) + Pw[np.ix_(D, D)] @ GD) @ Pw[D, 1]
            assert np.isclose(Q[w, p, 0, 0], ref, rtol=1e-10)


def test_equivalent_models_match_the_response():
    P = MatrixPlant.from_expressions(
        [["a/(s*s+0.03*a*s+10)", "(3+0.5*a)/(s*s+0.03*a*s+10)", "0.2/(s+1)"],
         ["1/(s*s+0.03*a*s+10)", "8/(s*s+0.03*a*s+10)", "0"],
         ["0.1/(s+3)", "0.3/(s+3)", "2/(s+a)"]], {"a": (6, 8)})
    smp = P.sample("grid", points=3)
    ctrls = [control.tf([50.0, 20.0], [1.0, 0.0]), None, control.tf([5.0], [1.0, 1.0])]
    m = equivalent_models(P.rational_models(smp), ctrls, 1)
    om = np.array([0.05, 0.7, 3.1, 40.0])
    ref = equivalent_plant(P.frequency_response(om, smp), controller_values(ctrls, om), 1)
    got = np.array([[np.polyval(m.num[i], 1j * w) / np.polyval(m.den[i], 1j * w) for i in range(len(smp))]
                    for w in om])
    np.testing.assert_allclose(got, ref, rtol=1e-8)
    assert m.den.shape[1] - 1 == 10        # Delta_0: columns d (s + 3), d, (s + 1)(s + a) with loops 1, 3 closed


@pytest.mark.parametrize("kind", ["S", "T"])
def test_row_covering_bounds_the_true_element(kind):
    """Whatever the unknown loops are, if they meet |s_mj| <= b_mj (here b = the true |s_mj|), the covering
    bound of row k is >= the true |x_kj| (x = s or t)."""
    rng = np.random.default_rng(11)
    n = 3
    worst_ratio = 0.0
    for trial in range(40):
        P = _random_plants(rng, n, n_w=1, n_p=1)
        g = (rng.normal(size=(1, n)) + 1j * rng.normal(size=(1, n))) * 3
        S = _brute(P, g, "S")[0, 0]
        T = np.eye(n) - S
        om = np.array([1.0])
        specs = [qft.Sensitivity(abs(S[i, j]) * (1 + 1e-12) + 1e-300, om, element=(i + 1, j + 1))
                 for i in range(n) for j in range(n)]
        for k in range(n):
            g0 = g.copy()
            closed = [m for m in range(n) if m < k]      # loops before k known, the others unknown
            for j in range(n):
                if j in closed:
                    continue
                a, b, d = _row_covering(P, g0, closed, k, j, kind, specs, om, n)
                Q, rest = close_loops(P, g0, closed)
                pe = Q[0, 0, rest.index(k), rest.index(k)]
                L = pe * g[0, k]
                bound = (a[0, 0] + b[0, 0] * abs(L)) / abs(1 + d[0, 0] * L)
                true = abs((S if kind == "S" else T)[k, j])
                assert bound >= true * (1 - 1e-9), (trial, k, j, bound, true)
                worst_ratio = max(worst_ratio, true / bound)
    assert worst_ratio > 0.3          # not vacuous: the bound is close to the truth for some cases


def test_loop_problem_last_loop_is_exact_against_brute_force():
    P = MatrixPlant.from_expressions([["a/(s+1)", "0.5/(s+1)"], ["0.3/(s+2)", "2/(s+2)"]], {"a": (1, 2)})
    mt = MatrixTemplateSet.from_plant(P, [0.1, 1.0, 10.0], points=3)
    specs = [qft.Sensitivity(2.0, element=(i, j)) for i in (1, 2) for j in (1, 2)] + \
            [qft.RobustStability(1.3, element=(1, 2)), qft.InputDisturbance(0.5, element=(2, 1))]
    g1 = control.tf([5.0, 1.0], [1.0, 0.0])
    lp = loop_problem(mt, specs, [g1, None], 1, [0])
    assert lp.exact
    g2 = control.tf([3.0, 2.0], [1.0, 4.0, 0.0])
    om = np.logspace(-2, 2, 37)
    Pw = P.frequency_response(om, mt.samples)
    g = controller_values([g1, g2], om)
    L = lp.templates.response(om) * g[:, 1, None]
    kinds = {"sensitivity": "S", "robust_stability": "T", "input_disturbance": "PS"}
    for spec, row in zip(specs, lp.specs):
        ref = _brute(Pw, g, kinds[spec.kind])[..., spec.element[0] - 1, spec.element[1] - 1]
        got = row.closed_loop(om, L)
        np.testing.assert_allclose(got, np.abs(ref), rtol=1e-9)


def test_step_responses_match_python_control():
    """Reference and output-disturbance steps of the Example 15 loop (the toolbox's g_1, g_2) against
    python-control's state-space interconnection of the four SISO elements."""
    from qftopt.mimo.responses import step_responses

    d = "(s*s+0.03*a*s+10)"
    P = MatrixPlant.from_expressions([[f"a/{d}", f"(3+0.5*a)/{d}"], [f"1/{d}", f"8/{d}"]], {"a": (6, 8)}, {"a": 6})
    g1 = control.tf(2.0532e6 * np.array([1, 173.4, 1.361077e4, 2.75809e4, 1.1270886e5]),
                    [1, 854.43, 2.5363e5, 2.87192337e7, 7.5729623405e8, 0])
    g2 = control.tf(6.086878e5 * np.array([1, 173.4, 1.36108e4, 2.75809e4, 1.1270886e5]),
                    [1, 718.65, 1.785867e5, 1.6925058e7, 4.165129287e8, 0])
    smp = P.sample("grid", points=3)
    t = np.linspace(0, 1.5, 301)
    r = step_responses(P, smp, [g1, g2], t)
    for p, (a,) in enumerate(smp.values):
        den = [1, 0.03 * a, 10]
        els = [control.ss(control.tf([c], den)) for c in (a, 3 + 0.5 * a, 1, 8)]
        Pss = control.ss([], [], [], np.array([[1, 1, 0, 0], [0, 0, 1, 1]])) * control.append(*els) \
            * control.ss([], [], [], np.array([[1, 0], [0, 1], [1, 0], [0, 1]]))
        L = Pss * control.append(control.ss(g1), control.ss(g2))
        _, yT = control.step_response(control.feedback(L, np.eye(2)), t)
        _, yS = control.step_response(control.feedback(control.ss([], [], [], np.eye(2)), L), t)
        np.testing.assert_allclose(r.reference[p], np.moveaxis(yT, 2, 0), atol=1e-9)
        np.testing.assert_allclose(r.disturbance[p], np.moveaxis(yS, 2, 0), atol=1e-9)
    s = r.summary()
    assert s["d1->y1 peak"] == pytest.approx(1.0, abs=1e-9)       # an output step passes at t = 0+


def test_one_by_one_matrix_gives_the_siso_design():
    """A 1 x 1 plant matrix is the SISO problem: the same controller and k_hf as qft.synthesize."""
    from qftopt.mimo.sequential import synthesize_mimo

    expr, box = "k/(s*(s+a))", {"k": (1, 3), "a": (1, 2)}
    om = [0.5, 2.0, 10.0]
    P = MatrixPlant.from_expressions([[expr]], box)
    specs = [qft.RobustStability(1.3), qft.Sensitivity(0.5, [0.5])]
    st = qft.ControllerStructure(1, 1)
    res = synthesize_mimo(P, [s.at_element(1, 1) for s in specs], st, omega=om, sampling={"points": 3})
    ts = qft.TemplateSet.from_plant(qft.UncertainPlant.from_expression(expr, box), om, points=3)
    ref = qft.synthesize(ts, specs, st)
    assert res.success and ref.success
    assert res.hf_gains[0] == pytest.approx(ref.hf_gain, rel=1e-12)
    np.testing.assert_allclose(res.controllers[0].num[0][0], ref.controller.num[0][0], rtol=1e-12)
    np.testing.assert_allclose(res.controllers[0].den[0][0], ref.controller.den[0][0], rtol=1e-12)
    # and its MIMO verification equals the SISO verification of the same controller
    siso = qft.verify(qft.UncertainPlant.from_expression(expr, box), specs, ref.controller, design_omega=om)
    assert res.verification.worst_margin_db == pytest.approx(siso.worst_margin_db, abs=1e-9)


def test_first_loop_template_is_the_inverse_plant_element():
    """Loop 1 closed first is designed on q_11 = 1/(P^-1)_11; its rational model is exact, and its covering rows
    bound the true |s_1j| of the full loop for later loops that meet their specs."""
    d = "(s*s+0.03*a*s+10)"
    P = MatrixPlant.from_expressions([[f"a/{d}", f"(3+0.5*a)/{d}"], [f"1/{d}", f"8/{d}"]], {"a": (6, 8)}, {"a": 6})
    om = [0.01, 0.1, 1, 5, 7.5, 10, 100]
    band = om[:-1]
    W1, W2 = control.tf([0.01, 0], [1]), control.tf([0.005, 0], [1])
    specs = [qft.Sensitivity(1.8, element=(1, 1)), qft.Sensitivity(1.8, element=(2, 2)),
             qft.Sensitivity(W1, band, element=(1, 1)), qft.Sensitivity(W1, band, element=(2, 2)),
             qft.Sensitivity(W2, band, element=(1, 2)), qft.Sensitivity(W2, band, element=(2, 1))]
    mt = MatrixTemplateSet.from_plant(P, om, points=5)
    lp = loop_problem(mt, specs, [None, None], 0, [])
    assert not lp.exact
    w = np.array([0.05, 3.0, 40.0])
    Pw = P.frequency_response(w, mt.samples)
    q = 1 / np.linalg.inv(Pw)[:, :, 0, 0]
    np.testing.assert_allclose(lp.templates.response(w), q, rtol=1e-12)
    m = lp.templates.models
    got = np.array([[np.polyval(m.num[i], 1j * x) / np.polyval(m.den[i], 1j * x) for i in range(len(m))] for x in w])
    np.testing.assert_allclose(got, q, rtol=1e-10)
    # det P / p22 for this plant: q_11 = (7.5 a - 3) / (8 d)
    a = mt.samples.values[:, 0]
    np.testing.assert_allclose(q[1], (7.5 * a - 3) / (8 * ((3j) ** 2 + 0.03 * a * 3j + 10)), rtol=1e-12)
    # the rows: covering on [0.01, 10] for all three row-1 specs, the infinite-gain row on the whole axis for 1.8
    labels = sorted(s.label for s in lp.specs)
    assert labels == ["S_11 (covering)", "S_11 (covering)", "S_11 (later loops at infinite gain)", "S_12 (covering)"]
    # a loop-2 controller of any gain meeting |s_21| <= b21, |s_22| <= b22: the covering bound holds on the truth
    g1 = control.tf(2.0532e6 * np.array([1, 173.4, 1.361077e4, 2.75809e4, 1.1270886e5]),
                    [1, 854.43, 2.5363e5, 2.87192337e7, 7.5729623405e8, 0])
    g2 = control.tf(6.086878e5 * np.array([1, 173.4, 1.36108e4, 2.75809e4, 1.1270886e5]),
                    [1, 718.65, 1.785867e5, 1.6925058e7, 4.165129287e8, 0])
    wd = np.logspace(-2, 1, 61)
    Pd = P.frequency_response(wd, mt.samples)
    g = controller_values([g1, g2], wd)
    S = _brute(Pd, g, "S")
    Lq = lp.templates.response(wd) * g[:, 0, None]
    for row in lp.specs:
        if row.label.endswith("(covering)"):
            a_, _ = row.coefficients_at(wd, mt.n_plants)
            bound = np.abs(a_) / np.abs(1 + Lq)
            j = int(row.label[3]) - 1
            b = np.abs(S[..., 1, j] if j == 1 else S[..., 1, 0])     # the s_2j the covering took as bounded
            spec_b = (0.01 if j == 1 else 0.005) * wd[:, None]
            assert np.all(b <= spec_b)                              # the published loop 2 meets them
            assert np.all(np.abs(S[..., 0, j]) <= bound * (1 + 1e-9))


def test_tracking_per_channel_with_a_diagonal_prefilter():
    """Tracking tolerances on (1,1) and (2,2): the loops and a diagonal prefilter, checked by numpy on the full
    loop (|Tl| <= |(T F)_ii| <= |Tu| on 9 plants x 200 frequencies of the band)."""
    from qftopt.mimo.equivalent import controller_values
    from qftopt.mimo.sequential import synthesize_mimo

    P = MatrixPlant.from_expressions([["k/(s+1)", "0.2/(s+1)"], ["0.1/(s+2)", "2/(s+2)"]], {"k": (1, 2)})
    Tl, Tu = control.tf([0.25], [1, 1.2, 0.25]), control.tf([4.8], [1, 2.4, 4])
    specs = [qft.Sensitivity(2.0, element=(i, i)) for i in (1, 2)] + \
            [qft.Sensitivity(0.2, [0.1], element=(i, i)) for i in (1, 2)] + \
            [qft.Tracking(Tl, Tu, [0.1, 1.0], element=(i, i)) for i in (1, 2)]
    res = synthesize_mimo(P, specs, qft.ControllerStructure(1, 1, integrators=1), omega=[0.1, 1.0, 5.0],
                          sampling={"points": 3}, passes=0)
    assert res.success, res.message
    assert res.prefilters is not None and all(f is not None for f in res.prefilters)
    w = np.logspace(-1, 0, 200)
    Pw = P.frequency_response(w, P.sample("grid", points=9))
    g = controller_values(res.controllers, w)
    f = controller_values(res.prefilters, w)
    S = np.linalg.inv(np.eye(2) + Pw * g[:, None, None, :])
    TF = (np.eye(2) - S) * f[:, None, None, :]
    lo = np.abs(control.frequency_response(Tl, w).frdata[0, 0])[:, None]
    hi = np.abs(control.frequency_response(Tu, w).frdata[0, 0])[:, None]
    for i in range(2):
        m = np.abs(TF[:, :, i, i])
        assert np.all(m >= lo * (1 - 1e-6)) and np.all(m <= hi * (1 + 1e-6))


@pytest.mark.slow
def test_three_by_three_sequential_design_checked_by_numpy():
    """A 3 x 3 plant: loop 1 on 1/(P^-1)_11 (covering), loop 2 on the plant with loop 1 closed (general covering
    rows with delta), loop 3 exact; the design is checked by numpy inversion on 21 plants (~140 s)."""
    from qftopt.mimo.equivalent import controller_values
    from qftopt.mimo.sequential import synthesize_mimo

    P = MatrixPlant.from_expressions([["k/(s+1)", "0.2/(s+1)", "0.1/(s+3)"], ["0.1/(s+2)", "2/(s+2)", "0.2/(s+1)"],
                                      ["0.1/(s+1)", "0.1/(s+2)", "1.5/(s+k)"]], {"k": (1, 2)})
    specs = [qft.Sensitivity(2.0, element=(i, i)) for i in (1, 2, 3)] + \
            [qft.Sensitivity(0.1, [0.1], element=(i, i)) for i in (1, 2, 3)] + \
            [qft.Sensitivity(0.05, [0.1], element=(i, j)) for i in (1, 2, 3) for j in (1, 2, 3) if i != j]
    res = synthesize_mimo(P, specs, qft.ControllerStructure(1, 1, integrators=1), omega=[0.1, 1.0, 10.0],
                          sampling={"points": 3})
    assert res.success, res.message
    assert [d.exact for d in res.loops[:3]] == [False, False, True]
    w = np.concatenate([[0.1], np.logspace(-3, 3, 601)])
    Pw = P.frequency_response(w, P.sample("grid", points=21))
    g = controller_values(res.controllers, w)
    S = np.abs(np.linalg.inv(np.eye(3) + Pw * g[:, None, None, :]))
    assert S[:, :, [0, 1, 2], [0, 1, 2]].max() <= 2.0 * (1 + 1e-6)
    at = S[0].max(axis=0)
    assert np.all(np.diag(at) <= 0.1 * (1 + 1e-6))
    assert np.all(at[~np.eye(3, dtype=bool)] <= 0.05 * (1 + 1e-6))
