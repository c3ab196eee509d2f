"""BilinearBound: |(alpha + beta L)/(1 + L)| <= W in every SISO engine, against independent computations."""
from __future__ import annotations

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.bilinear import BilinearBound, bilinear_quadratic
from qftopt.exceptions import SpecError
from qftopt.plant import RationalModels
from qftopt.problem import DesignProblem

# ----------------------------------------------------------------------------- fixtures
PLANT = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 4), "a": (1, 3)})
OMEGA = [0.5, 2.0, 10.0]


def _ts():
    return qft.TemplateSet.from_plant(PLANT, OMEGA, points=3)


def _const(a: complex, b: complex, n: int = 1):
    return lambda w: (np.full((np.size(w), n), a, complex), np.full((np.size(w), n), b, complex))


def _random_coefficients(ts, seed=0):
    """alpha, beta complex, plant- and frequency-dependent, smooth in omega."""
    rng = np.random.default_rng(seed)
    n = ts.n_plants
    a0, a1 = rng.normal(size=(2, n)) + 1j * rng.normal(size=(2, n))
    b0, b1 = rng.normal(size=(2, n)) + 1j * rng.normal(size=(2, n))

    def coef(w):
        lw = np.log(np.atleast_1d(np.asarray(w, float)))[:, None]
        return a0 + a1 * np.sin(lw), b0 + b1 * np.cos(lw)
    return coef


def _x(st):
    return st.spread_start(0.5, 10.0, gain=2.0)


# ----------------------------------------------------------------------------- 2 x 2 plant, loop 2 last
# P = [[k1/(s+1), 0.5/(s+2)], [0.4/(s+1), k2/(s+3)]], g1 = 10 (s+1)/s known; loop 2 on
# p_e = p22 - p12 p21 g1/(1 + p11 g1) = (k2 (s+10k1)(s+2) - 2(s+3)) / ((s+3)(s+2)(s+10k1)); s_11 of the
# MIMO loop is (alpha + beta L)/(1 + L) with alpha = S0_11, beta = M_11/p_e (mimo_design.md).
K1, K2 = (v.ravel() for v in np.meshgrid([1.0, 1.5, 2.0], [1.0, 2.0, 3.0], indexing="ij"))


def _P(w):
    s = 1j * np.atleast_1d(np.asarray(w, float))[:, None]
    P = np.empty(s.shape[:1] + (K1.size, 2, 2), complex)
    P[..., 0, 0], P[..., 0, 1] = K1 / (s + 1), 0.5 / (s + 2)
    P[..., 1, 0], P[..., 1, 1] = 0.4 / (s + 1), K2 / (s + 3)
    return P


def _g1(w):
    s = 1j * np.atleast_1d(np.asarray(w, float))
    return 10 * (s + 1) / s


def _closing_loop_2(w):
    P = _P(w)
    G0 = np.zeros_like(P)
    G0[..., 0, 0] = _g1(w)[:, None]
    S0 = np.linalg.inv(np.eye(2) + P @ G0)
    S0P = S0 @ P
    pe = S0P[..., 1, 1]
    M11 = S0[..., 0, 0] * pe - S0P[..., 0, 1] * S0[..., 1, 0]
    return S0[..., 0, 0], M11 / pe, pe


def _s11_coefficients(w):
    a, b, _ = _closing_loop_2(w)
    return a, b


def _pe(w):
    return _closing_loop_2(w)[2]


def _pe_models():
    num, den = [], []
    for k1, k2 in zip(K1, K2):
        n = np.polysub(k2 * np.polymul([1, 10 * k1], [1, 2]), 2 * np.array([1, 3.0]))
        num.append(np.r_[np.zeros(4 - n.size), n])
        den.append(np.polymul(np.polymul([1, 3.0], [1, 2.0]), [1, 10 * k1]))
    return RationalModels(np.array(num), np.array(den), np.zeros(K1.size))


def _pe_templates(omega):
    om = np.asarray(omega, float)
    return qft.TemplateSet(omega=om, values=_pe(om), nominal_index=0, models=_pe_models(), response_fn=_pe)


def _full_S(w, g2):
    P = _P(w)
    G = np.zeros_like(P)
    G[..., 0, 0] = _g1(w)[:, None]
    G[..., 1, 1] = np.asarray(g2, complex)[:, None]
    return np.linalg.inv(np.eye(2) + P @ G)


def test_the_mixed_example_is_what_it_claims():
    w = np.logspace(-3, 4, 300)
    m = _pe_models()
    pe_m = np.array([np.polyval(m.num[k], 1j * w) / np.polyval(m.den[k], 1j * w) for k in range(K1.size)]).T
    np.testing.assert_allclose(pe_m, _pe(w), rtol=1e-12)
    g2 = 3 * (1j * w + 1) / (1j * w * (1j * w / 50 + 1))
    a, b, pe = _closing_loop_2(w)
    L = pe * g2[:, None]
    S = _full_S(w, g2)
    np.testing.assert_allclose((a + b * L) / (1 + L), S[..., 0, 0], atol=1e-12)
    ratio = np.abs(b / a)           # genuinely mixed: |beta/alpha| from 1 to 1.43, complex, plant dependent
    assert ratio.min() > 0.99 and ratio.max() > 1.4 and np.ptp(np.angle(b / a)) > 0.05


# ----------------------------------------------------------------------------- spec object
def test_margin_equals_direct_complex_evaluation():
    ts = _ts()
    coef = _random_coefficients(ts)
    w = np.logspace(-1, 1.5, 17)
    L = 3.0 * np.exp(1j * np.linspace(-3, 0, 17))[:, None] * ts.response(w)
    a, b = coef(w)
    W = control.tf([0.01, 0], [1])             # a growing weight |W| = 0.01 omega
    for wp in (False, True):
        spec = BilinearBound(W, coef, worst_phase=wp, label="s_11")
        N = np.abs(a) + np.abs(b) * np.abs(L) if wp else np.abs(a + b * L)
        ref = 20 * np.log10(N / np.abs(1 + L) / (0.01 * w[:, None]))
        np.testing.assert_allclose(spec.margin_db(w, L), ref, atol=1e-10)
        np.testing.assert_allclose(spec.closed_loop(w, L), N / np.abs(1 + L), rtol=1e-12)


def test_worst_phase_is_the_max_over_phases():
    ts = _ts()
    coef = _random_coefficients(ts, seed=3)
    w = np.logspace(-1, 1.5, 9)
    L = 1.7 * np.exp(1j * np.linspace(-3.1, 0.3, 9))[:, None] * ts.response(w)
    a, b = coef(w)
    phi = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    brute = np.max(np.abs(a[..., None] + np.exp(1j * phi) * (b * L)[..., None]), axis=-1) / np.abs(1 + L)
    m = BilinearBound(0.8, coef, worst_phase=True).margin_db(w, L)
    np.testing.assert_allclose(m, 20 * np.log10(brute / 0.8), atol=2e-4)   # 720 phases: within 0.5 deg
    assert np.all(m >= 20 * np.log10(brute / 0.8) - 1e-12)


def test_zero_numerator_is_finite():
    spec = BilinearBound(1.0, _const(1.0, 1.0))
    m = spec.margin_db([1.0], [[-1.0 + 0j]])        # 0/0 at L = -1: +inf (as the other specs)
    assert m[0, 0] == np.inf
    m = BilinearBound(1.0, _const(2.0, 1.0)).margin_db([1.0], [[-2.0 + 0j]])   # N = 0 exactly
    assert np.isfinite(m[0, 0]) and m[0, 0] < -150


def test_describe_and_dict():
    spec = BilinearBound(control.tf([0.01, 0], [1]), _const(1, 0), omega=[1.0, 10.0], worst_phase=True, label="s_21")
    assert spec.describe() == "bilinear: |s_21| = (|alpha| + |beta||L|)/|1+L| <= W(s) (omega in [1, 10])"
    d = spec.to_dict()
    assert d["kind"] == "bilinear" and d["label"] == "s_21" and d["worst_phase"] is True
    assert d["bound"] == {"num": [0.01, 0.0], "den": [1.0]} and d["omega"] == [1.0, 10.0]


@pytest.mark.parametrize("coef, match", [
    (lambda w: (np.ones((np.size(w) + 1, 2)), np.zeros((np.size(w) + 1, 2))), r"s_12.*alpha has shape \(3, 2\)"),
    (lambda w: (np.ones((np.size(w), 2)), np.zeros((np.size(w), 3))), r"s_12.*same plant columns"),
    (lambda w: (np.where(np.asarray(w)[:, None] > 1.5, np.nan, 1.0) * np.ones((1, 3)), 0.0),
     r"s_12.*not finite at omega = 2 rad/s"),
    (lambda w: 1.0, r"s_12.*must return \(alpha, beta\)"),
])
def test_bad_coefficients_name_the_spec_and_frequency(coef, match):
    spec = BilinearBound(1.0, coef, label="s_12")
    with pytest.raises(SpecError, match=match):
        spec.coefficients_at([1.0, 2.0], 3)


def test_not_callable_and_plant_count_mismatch():
    with pytest.raises(SpecError, match="s_12.*callable"):
        BilinearBound(1.0, np.ones(3), label="s_12")
    spec = BilinearBound(1.0, _const(1.0, 0.0, n=4), label="s_12")
    with pytest.raises(SpecError, match="4 plant columns but the family has 9 plants"):
        qft.verify(_ts(), [spec], control.tf([1.0], [1.0, 1.0]), design_omega=OMEGA)


# ----------------------------------------------------------------------------- problem.py
@pytest.mark.parametrize("std, ab", [
    (qft.Sensitivity(1.5), (1.0, 0.0)),
    (qft.RobustStability(1.3), (0.0, 1.0)),
    (qft.Sensitivity(0.3, omega=[0.5]), (1.0, 0.0)),
])
def test_standard_equivalents_give_the_same_rows(std, ab):
    ts = _ts()
    st = qft.ControllerStructure(1, 2)
    spec = BilinearBound(std.bound, _const(*ab), omega=std.omega)
    p1, p2 = DesignProblem(ts, [std], st), DesignProblem(ts, [spec], st)
    x = _x(st)
    np.testing.assert_allclose(p2.margins(x)[0], p1.margins(x)[0], atol=1e-12, equal_nan=True)
    v1, J1, _ = p1.pool_constraints(x)
    v2, J2, _ = p2.pool_constraints(x)
    np.testing.assert_allclose(v2, v1, atol=1e-12)
    np.testing.assert_allclose(J2, J1, atol=1e-12)
    g = np.linspace(-3, 3, 7)
    np.testing.assert_allclose(p2._start_scores(x, g), p1._start_scores(x, g), atol=1e-9)


def test_input_disturbance_equivalent():
    ts = _ts()
    st = qft.ControllerStructure(1, 2)
    spec = BilinearBound(0.5, lambda w: (ts.response(w), np.zeros((np.size(w), ts.n_plants))))
    p1, p2 = DesignProblem(ts, [qft.InputDisturbance(0.5)], st), DesignProblem(ts, [spec], st)
    x = _x(st)
    np.testing.assert_allclose(p2.margins(x)[0], p1.margins(x)[0], atol=1e-9)
    v1, J1, _ = p1.pool_constraints(x)
    v2, J2, _ = p2.pool_constraints(x)
    np.testing.assert_allclose(v2, v1, atol=1e-9)
    np.testing.assert_allclose(J2, J1, atol=1e-9)


@pytest.mark.parametrize("worst_phase", [False, True])
def test_pool_constraint_gradients_match_finite_differences(worst_phase):
    ts = _ts()
    st = qft.ControllerStructure(2, 2)
    spec = BilinearBound(0.9, _random_coefficients(ts, seed=1), worst_phase=worst_phase)
    prob = DesignProblem(ts, [spec], st)
    x = st.spread_start(0.5, 10.0, gain=1.5)
    v, J, _ = prob.pool_constraints(x)
    # the margins of the pool agree with a direct evaluation of |alpha + beta L|/|1+L| on the pool
    pool = prob.pool
    G = np.asarray(st.to_tf(x)(1j * pool.omega)).ravel()
    L = G[:, None] * np.exp(pool.log_mag + 1j * pool.phase)
    np.testing.assert_allclose(prob.margins(x)[0], spec.margin_db(pool.omega, L), atol=1e-9)
    h = 1e-6
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        vp, _, _ = prob.pool_constraints(x + e)
        vm, _, _ = prob.pool_constraints(x - e)
        fd = (vp - vm) / (2 * h)
        scale = np.maximum(np.abs(J[:, j]), 1.0)
        assert np.max(np.abs(fd - J[:, j]) / scale) < 1e-5, j


# ----------------------------------------------------------------------------- Nichols bounds
@pytest.mark.parametrize("worst_phase", [False, True])
def test_nichols_bounds_against_brute_force(worst_phase):
    ts = _ts()
    coef = _random_coefficients(ts, seed=2)
    spec = BilinearBound(3.0, coef, worst_phase=worst_phase)
    ph = np.linspace(-360, 0, 73)
    bs = qft.compute_bounds(ts, [spec], phases_deg=ph, raise_on_infeasible=False)
    mags = np.linspace(-40, 40, 401)
    for i, w in enumerate(ts.omega):
        a, b = coef(np.array([w]))
        L0 = 10 ** (mags[None, :, None] / 20) * np.exp(1j * np.radians(ph))[:, None, None]    # (phase, mag, 1)
        L = L0 * ts.relative[i][None, None, :]
        N = np.abs(a) + np.abs(b) * np.abs(L) if worst_phase else np.abs(a + b * L)
        ok = np.all(N / np.abs(1 + L) <= 3.0, axis=2)
        got = bs.at(w).allowed(np.broadcast_to(mags, (ph.size, mags.size)))
        # away from the bound's edge (a grid point within 1e-6 dB of it may fall either way)
        assert np.mean(ok != got) == 0.0, (w, int(np.sum(ok != got)))
        assert 0.05 < ok.mean() < 0.95


def test_quadratic_helper_matches_the_closed_loop():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=2) + 1j * rng.normal(size=2)
    r, phase, W = 1.3, 2.2, 0.7
    g = np.geomspace(0.01, 100, 50)
    L = g * r * np.exp(1j * phase)
    for wp in (False, True):
        a2, a1, a0 = bilinear_quadratic(a, b, W, r, phase, wp)
        N2 = (abs(a) + abs(b) * np.abs(L)) ** 2 if wp else np.abs(a + b * L) ** 2
        np.testing.assert_allclose(a2 * g ** 2 + a1 * g + a0, N2 - W ** 2 * np.abs(1 + L) ** 2, atol=1e-12)


# ----------------------------------------------------------------------------- synthesis
def test_standard_equivalent_gives_the_same_hf_gain_ipopt():
    ts = _ts()
    st = qft.ControllerStructure(1, 2)
    std = [qft.RobustStability(1.3), qft.Sensitivity(0.3, omega=[0.5])]
    bil = [BilinearBound(1.3, _const(0, 1), label="t"), BilinearBound(0.3, _const(1, 0), omega=[0.5], label="s")]
    r1 = qft.synthesize(ts, std, st)
    r2 = qft.synthesize(ts, bil, st)
    assert r1.success and r2.success
    assert abs(20 * np.log10(r2.hf_gain / r1.hf_gain)) < 0.5


def _mixed_specs():
    W11 = control.tf([1.27, 0], [1, 10])
    return [qft.RobustStability(1.3), qft.Sensitivity(control.tf([1, 0], [1, 2]), omega=[0.1, 1.0]),
            BilinearBound(W11, _s11_coefficients, omega=[1.0, 2.0, 5.0], label="s_11")], W11


def _check_mixed(res, W11):
    assert res.success, res.message
    w = np.logspace(-3, 4, 4000)
    band = (w >= 1.0) & (w <= 5.0)
    S = _full_S(w, np.asarray(res.controller(1j * w)).ravel())
    ratio = np.abs(S[band][..., 0, 0]) / np.abs(np.asarray(W11(1j * w[band])).ravel())[:, None]
    assert ratio.max() <= 10 ** (res.verification.tol_db / 20)      # every plant, the dense grid
    assert ratio.max() > 0.99                                        # the s_11 spec binds
    # the MIMO closed loop is stable for every plant: roots of det(I + P G) numerator (2 x 2, rational)
    n2, d2 = (np.asarray(c, float).ravel() for c in (res.controller.num[0][0], res.controller.den[0][0]))
    s = control.tf("s")
    g1 = 10 * (s + 1) / s
    g2 = control.tf(n2, d2)
    G = control.append(control.ss(g1), control.ss(g2))
    for k1, k2 in zip(K1, K2):
        # one state per element (states of p11, p12, p21, p22): the extra modes are the stable -1, -2, -3
        P = control.ss(np.diag([-1.0, -2.0, -1.0, -3.0]), [[1, 0], [0, 1], [1, 0], [0, 1]],
                       [[k1, 0.5, 0, 0], [0, 0, 0.4, k2]], np.zeros((2, 2)))
        cl = control.feedback(P * G, np.eye(2))
        assert np.max(np.linalg.eigvals(cl.A).real) < 0


def test_mixed_bilinear_synthesis_ipopt():
    specs, W11 = _mixed_specs()
    ts = _pe_templates([0.1, 1.0, 2.0, 5.0, 20.0, 100.0])
    res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 2, integrators=1))
    _check_mixed(res, W11)
    free = qft.synthesize(ts, specs[:2], qft.ControllerStructure(1, 2, integrators=1))
    assert 20 * np.log10(res.hf_gain / free.hf_gain) > 5        # the bilinear row costs gain


@pytest.mark.slow
def test_mixed_bilinear_synthesis_convex():
    specs, W11 = _mixed_specs()
    ts = _pe_templates([0.1, 1.0, 2.0, 5.0, 20.0, 100.0])
    res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 2, integrators=1), backend="convex")
    _check_mixed(res, W11)


# ----------------------------------------------------------------------------- a general denominator 1 + delta L
def _with_delta(coef, delta):
    """``coef`` (a 2-tuple callable) with the denominator coefficient ``delta(w)`` appended."""
    return lambda w: (*coef(w), delta(w))


def _random_delta(ts, seed=7):
    """delta complex, plant- and frequency-dependent, |delta| in about [0.3, 2.5], smooth in omega."""
    rng = np.random.default_rng(seed)
    n = ts.n_plants
    m0, m1 = rng.uniform(-0.6, 0.6, size=(2, n))
    p0, p1 = rng.uniform(-1.5, 1.5, size=(2, n))

    def delta(w):
        lw = np.log(np.atleast_1d(np.asarray(w, float)))[:, None]
        return np.exp(m0 + m1 * np.sin(lw) + 1j * (p0 + p1 * np.cos(lw)))
    return delta


@pytest.mark.parametrize("worst_phase", [False, True])
def test_delta_one_gives_the_two_tuple_results(worst_phase):
    ts = _ts()
    st = qft.ControllerStructure(2, 2)
    coef = _random_coefficients(ts, seed=1)
    ones = lambda w: np.ones((np.size(w), ts.n_plants), complex)          # noqa: E731
    s2 = BilinearBound(0.9, coef, worst_phase=worst_phase)
    s3 = BilinearBound(0.9, _with_delta(coef, ones), worst_phase=worst_phase)
    assert not s2.has_delta() and s3.has_delta()
    assert s3.describe().endswith("/|1+delta L| <= 0.9 (all omega)" if worst_phase else "/(1+delta L)| <= 0.9 (all omega)")
    w = np.logspace(-1, 1.5, 17)
    L = 2.0 * np.exp(1j * np.linspace(-3, 0, 17))[:, None] * ts.response(w)
    np.testing.assert_allclose(s3.margin_db(w, L), s2.margin_db(w, L), atol=1e-10)
    np.testing.assert_allclose(s3.closed_loop(w, L), s2.closed_loop(w, L), rtol=1e-12)
    np.testing.assert_allclose(s3.phase_free_margin_db(w, L), s2.phase_free_margin_db(w, L), atol=1e-12)
    p2, p3 = DesignProblem(ts, [s2], st), DesignProblem(ts, [s3], st)
    assert p2.pool.bilinear[0].delta is None and p3.pool.bilinear[0].delta is not None
    x = st.spread_start(0.5, 10.0, gain=1.5)
    np.testing.assert_allclose(p3.margins(x)[0], p2.margins(x)[0], atol=1e-10)
    v2, J2, _ = p2.pool_constraints(x)
    v3, J3, _ = p3.pool_constraints(x)
    np.testing.assert_allclose(v3, v2, atol=1e-10)
    np.testing.assert_allclose(J3, J2, atol=1e-9)
    v2, J2, _ = p2.pool_constraints(x, plants=[0, 4, 8])
    v3, J3, _ = p3.pool_constraints(x, plants=[0, 4, 8])
    np.testing.assert_allclose(v3, v2, atol=1e-10)
    np.testing.assert_allclose(J3, J2, atol=1e-9)
    g = np.linspace(-3, 3, 7)
    np.testing.assert_allclose(p3._start_scores(x, g), p2._start_scores(x, g), atol=1e-9)


@pytest.mark.parametrize("worst_phase", [False, True])
def test_delta_margins_and_gradients_against_numpy(worst_phase):
    ts = _ts()
    st = qft.ControllerStructure(2, 2)
    coef, delta = _random_coefficients(ts, seed=1), _random_delta(ts)
    spec = BilinearBound(0.9, _with_delta(coef, delta), worst_phase=worst_phase)
    # the spec object against |alpha + beta L| / |1 + delta L| evaluated with complex numpy
    w = np.logspace(-1, 1.5, 17)
    L = 2.0 * np.exp(1j * np.linspace(-3, 0, 17))[:, None] * ts.response(w)
    a, b = coef(w)
    dl = delta(w)
    N = np.abs(a) + np.abs(b) * np.abs(L) if worst_phase else np.abs(a + b * L)
    ref = N / np.abs(1 + dl * L)
    np.testing.assert_allclose(spec.closed_loop(w, L), ref, rtol=1e-12)
    np.testing.assert_allclose(spec.margin_db(w, L), 20 * np.log10(ref / 0.9), atol=1e-10)
    # the pool: margins equal a direct evaluation, gradients equal central differences of the values
    prob = DesignProblem(ts, [spec], st)
    pool = prob.pool
    x = st.spread_start(0.5, 10.0, gain=1.5)
    G = np.asarray(st.to_tf(x)(1j * pool.omega)).ravel()
    Lp = G[:, None] * np.exp(pool.log_mag + 1j * pool.phase)
    a, b = coef(pool.omega)
    Np = np.abs(a) + np.abs(b) * np.abs(Lp) if worst_phase else np.abs(a + b * Lp)
    direct = 20 * np.log10(Np / np.abs(1 + delta(pool.omega) * Lp) / 0.9)
    np.testing.assert_allclose(prob.margins(x)[0], direct, atol=1e-9)
    v, J, _ = prob.pool_constraints(x)
    np.testing.assert_allclose(v, direct.max(axis=1), atol=1e-9)
    h = 1e-6
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        fd = (prob.pool_constraints(x + e)[0] - prob.pool_constraints(x - e)[0]) / (2 * h)
        scale = np.maximum(np.abs(J[:, j]), 1.0)
        assert np.max(np.abs(fd - J[:, j]) / scale) < 1e-5, j
    # the derivative of ln|1 + delta L|^2 alone (not masked by the numerator): alpha = 1, beta = 0
    one = BilinearBound(0.9, lambda w: (1.0, 0.0, delta(w)))
    p1 = DesignProblem(ts, [one], st)
    v, J, _ = p1.pool_constraints(x)
    assert np.ptp(v) > 5                        # delta matters: not the constant of a Sensitivity-like row
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        fd = (p1.pool_constraints(x + e)[0] - p1.pool_constraints(x - e)[0]) / (2 * h)
        assert np.max(np.abs(fd - J[:, j]) / np.maximum(np.abs(J[:, j]), 1.0)) < 1e-5, j
    # start scores: the sum over design frequencies of the worst positive margin, by numpy
    gains = np.linspace(-2, 2, 5)
    dsg = np.flatnonzero(pool.is_design)
    x1 = np.array(x)
    x1[0] = 0.0
    G1 = np.asarray(st.to_tf(x1)(1j * pool.omega[dsg])).ravel()
    ref_scores = []
    for lk in gains:
        L1 = np.exp(lk) * G1[:, None] * np.exp(pool.log_mag[dsg] + 1j * pool.phase[dsg])
        a, b = coef(pool.omega[dsg])
        N1 = np.abs(a) + np.abs(b) * np.abs(L1) if worst_phase else np.abs(a + b * L1)
        M = 20 * np.log10(N1 / np.abs(1 + delta(pool.omega[dsg]) * L1) / 0.9).max(axis=1)
        ref_scores.append(np.maximum(M, 0).sum())
    np.testing.assert_allclose(prob._start_scores(x, gains), ref_scores, atol=1e-8)


def test_delta_phase_free_margin_is_the_supremum_over_phases():
    ts = _ts()
    coef, delta = _random_coefficients(ts, seed=4), _random_delta(ts, seed=5)
    w = np.logspace(-1, 1.5, 7)
    u = np.abs(1.3 * ts.response(w))
    a, b = coef(w)
    dl = delta(w)
    phi = np.linspace(0, 2 * np.pi, 361, endpoint=False)
    # the phase of L and the phase of beta against alpha both free: brute force on a 361 x 361 grid
    L = u[..., None, None] * np.exp(1j * phi)[:, None]
    Nb = np.abs(a[..., None, None] + np.abs(b)[..., None, None] * np.exp(1j * phi)[None, :] * L)
    brute = (Nb / np.abs(1 + dl[..., None, None] * L)).max(axis=(-2, -1))
    m = BilinearBound(0.8, _with_delta(coef, delta)).phase_free_margin_db(w, u)
    ref = 20 * np.log10(brute / 0.8)
    assert np.all(m >= ref - 1e-9)
    finite = np.abs(np.abs(dl) * u - 1) > 0.2    # away from |delta L| = 1 (where the supremum is infinite)
    assert finite.mean() > 0.5
    np.testing.assert_allclose(m[finite], ref[finite], atol=0.02)


@pytest.mark.parametrize("worst_phase", [False, True])
def test_delta_nichols_bounds_against_brute_force(worst_phase):
    ts = _ts()
    coef, delta = _random_coefficients(ts, seed=2), _random_delta(ts, seed=3)
    spec = BilinearBound(3.0, _with_delta(coef, delta), worst_phase=worst_phase)
    ph = np.linspace(-360, 0, 73)
    bs = qft.compute_bounds(ts, [spec], phases_deg=ph, raise_on_infeasible=False)
    mags = np.linspace(-40, 40, 401)
    for i, w in enumerate(ts.omega):
        a, b = coef(np.array([w]))
        dl = delta(np.array([w]))
        L0 = 10 ** (mags[None, :, None] / 20) * np.exp(1j * np.radians(ph))[:, None, None]    # (phase, mag, 1)
        L = L0 * ts.relative[i][None, None, :]
        N = np.abs(a) + np.abs(b) * np.abs(L) if worst_phase else np.abs(a + b * L)
        ok = np.all(N / np.abs(1 + dl * L) <= 3.0, axis=2)
        got = bs.at(w).allowed(np.broadcast_to(mags, (ph.size, mags.size)))
        assert np.mean(ok != got) == 0.0, (w, int(np.sum(ok != got)))
        assert 0.05 < ok.mean() < 0.95


def test_delta_quadratic_helper_matches_the_closed_loop():
    rng = np.random.default_rng(6)
    a, b, dl = rng.normal(size=3) + 1j * rng.normal(size=3)
    r, phase, W = 1.3, 2.2, 0.7
    g = np.geomspace(0.01, 100, 50)
    L = g * r * np.exp(1j * phase)
    for wp in (False, True):
        a2, a1, a0 = bilinear_quadratic(a, b, W, r, phase, wp, delta=dl)
        N2 = (abs(a) + abs(b) * np.abs(L)) ** 2 if wp else np.abs(a + b * L) ** 2
        np.testing.assert_allclose(a2 * g ** 2 + a1 * g + a0, N2 - W ** 2 * np.abs(1 + dl * L) ** 2, atol=1e-12)
        np.testing.assert_array_equal(bilinear_quadratic(a, b, W, r, phase, wp, delta=1.0),
                                      bilinear_quadratic(a, b, W, r, phase, wp))


@pytest.mark.parametrize("coef, match", [
    (lambda w: (1.0, 0.0, np.ones((np.size(w) + 1, 3))), r"s_12.*delta has shape \(3, 3\)"),
    (lambda w: (np.ones((np.size(w), 3)), 0.0, np.ones((np.size(w), 2))), r"s_12.*delta \(2, 2\).*same plant columns"),
    (lambda w: (1.0, 0.0, np.where(np.asarray(w)[:, None] > 1.5, np.inf, 1.0)), r"s_12.*delta is not finite at omega = 2"),
    (lambda w: (1.0, 0.0, 1.0, 1.0), r"s_12.*must return \(alpha, beta\) or \(alpha, beta, delta\): got 4"),
])
def test_bad_delta_names_the_spec_and_frequency(coef, match):
    with pytest.raises(SpecError, match=match):
        BilinearBound(1.0, coef, label="s_12").coefficients_at([1.0, 2.0], 3, with_delta=True)


# the 2 x 2 example with loop 2 designed on the diagonal element p22 = k2/(s+3) instead of p_e: L' = p22 g2,
# L = p_e g2 = (p_e/p22) L', so s_11 = (alpha + beta L)/(1 + L) = (alpha + beta' L')/(1 + delta L') with
# beta' = beta p_e/p22, delta = p_e/p22 (complex, plant dependent).
def _p22(w):
    s = 1j * np.atleast_1d(np.asarray(w, float))[:, None]
    return K2 / (s + 3)


def _s11_on_p22(w):
    a, b, pe = _closing_loop_2(w)
    kappa = pe / _p22(w)
    return a, b * kappa, kappa


def _p22_templates(omega):
    om = np.asarray(omega, float)
    models = RationalModels(np.c_[np.zeros(K2.size), K2], np.tile([1.0, 3.0], (K2.size, 1)), np.zeros(K2.size))
    return qft.TemplateSet(omega=om, values=_p22(om), nominal_index=0, models=models, response_fn=_p22)


def test_the_delta_example_is_what_it_claims():
    w = np.logspace(-3, 4, 300)
    a, b, dl = _s11_on_p22(w)
    g2 = 3 * (1j * w + 1) / (1j * w * (1j * w / 50 + 1))
    Lp = _p22(w) * g2[:, None]
    S = _full_S(w, g2)
    np.testing.assert_allclose((a + b * Lp) / (1 + dl * Lp), S[..., 0, 0], atol=1e-12)
    assert np.abs(dl - 1).max() > 0.29 and np.ptp(np.angle(dl)) > 0.1    # delta in [0.7, 1], complex: not 1


def _delta_specs():
    W11 = control.tf([1.24, 0], [1, 10])        # 1.2 is infeasible for 1/2+1i (measured)
    return [qft.RobustStability(1.3), qft.Sensitivity(control.tf([1, 0], [1, 2]), omega=[0.1, 1.0]),
            BilinearBound(W11, _s11_on_p22, omega=[1.0, 2.0, 5.0], label="s_11")], W11


def _check_delta(res, W11):
    assert res.success, res.message
    w = np.logspace(-3, 4, 4000)
    band = (w >= 1.0) & (w <= 5.0)
    g2 = np.asarray(res.controller(1j * w)).ravel()
    a, b, dl = _s11_on_p22(w[band])
    Lp = _p22(w[band]) * g2[band, None]
    W = np.abs(np.asarray(W11(1j * w[band])).ravel())[:, None]
    ratio = np.abs(a + b * Lp) / np.abs(1 + dl * Lp) / W                       # the formula, dense numpy
    np.testing.assert_allclose(ratio, np.abs(_full_S(w[band], g2[band])[..., 0, 0]) / W, rtol=1e-9)   # = |s_11|
    assert ratio.max() <= 10 ** (res.verification.tol_db / 20)      # every plant, the dense grid
    assert ratio.max() > 0.99                                        # the s_11 spec binds
    # the verification's worst margin is the s_11 row's, and it agrees with the dense numpy maximum
    assert abs(res.verification.worst_margin_db - 20 * np.log10(ratio.max())) < 0.05
    return ratio


def test_delta_bilinear_synthesis_ipopt():
    specs, W11 = _delta_specs()
    ts = _p22_templates([0.1, 1.0, 2.0, 5.0, 20.0, 100.0])
    res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 2, integrators=1))
    _check_delta(res, W11)
    free = qft.synthesize(ts, specs[:2], qft.ControllerStructure(1, 2, integrators=1))
    assert 20 * np.log10(res.hf_gain / free.hf_gain) > 3        # the bilinear row costs gain


def test_delta_bilinear_synthesis_convex():         # ~3-5 s (measured)
    specs, W11 = _delta_specs()
    ts = _p22_templates([0.1, 1.0, 2.0, 5.0, 20.0, 100.0])
    res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 2, integrators=1), backend="convex")
    _check_delta(res, W11)
    ref = qft.synthesize(ts, specs, qft.ControllerStructure(1, 2, integrators=1))
    assert abs(20 * np.log10(res.hf_gain / ref.hf_gain)) < 1.0        # both backends near the same optimum


def test_verify_on_a_box_with_per_plant_coefficients():
    """A TemplateSet with a plant box: the worst-case search cannot evaluate coefficients given per sampled
    plant at other plants; it skips the spec (said in the notes) and the samples give its margin."""
    ts = _ts()
    coef, delta = _random_coefficients(ts, seed=8), _random_delta(ts, seed=9)
    spec = BilinearBound(3.0, _with_delta(coef, delta), label="s_12")
    g = control.tf([0.3], [1.0])
    v = qft.verify(ts, [spec], g, design_omega=OMEGA)
    assert any("skips the bilinear spec(s) s_12" in n for n in v.notes)
    w = np.logspace(-4, 4, 20001)
    L = 0.3 * ts.response(w)
    a, b = coef(w)
    ref = 20 * np.log10((np.abs(a + b * L) / np.abs(1 + delta(w) * L) / 3.0).max())
    assert ref - 0.01 <= v.worst_margin_db <= ref + 0.05
