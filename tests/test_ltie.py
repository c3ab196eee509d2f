"""Tests of qftopt.ltie against independent computations.

References used: closed-form Laplace transforms; exact partial fractions of
the paper's Y_a (rational residues, evaluated in extended precision);
python-control's step/impulse responses; finite differences; and, for the
LTIE, linear plants whose frequency response is known exactly.
"""

from __future__ import annotations

import math
from fractions import Fraction

import control
import numpy as np
import pytest

from qftopt.exceptions import InputError
from qftopt.ltie import (
    AcceptableOutput,
    InverseDynamics,
    InverseTerm,
    fit_rational,
    fit_rational_auto,
    laplace_transform,
    laplace_transform_samples,
    ltie_from_signals,
    ltie_from_transforms,
    ltie_response,
    multiplier_response,
    transform_terms,
)

#: The paper's design frequencies (rad/s).
W_PAPER = np.array([0.1, 1, 5, 8, 20, 50, 100, 200, 500, 1000.0])
A_PAPER = [10.0, 50.0, 200.0]
W_WIDE = np.logspace(-2, 4, 25)

# 4th-order plant with a zero: P2 = K (s + z) / ((s+1)(s+5)(s^2+4s+100))
K2, Z2 = 500.0, 2.0
D2 = np.polymul(np.polymul([1.0, 1.0], [1.0, 5.0]), [1.0, 4.0, 100.0])


def p1(w):
    return 1.0 / (2.0 * (1j * w) ** 2 + 9.8)


def p2(w):
    s = 1j * w
    return K2 * (s + Z2) / np.polyval(D2, s)


def rel(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)) / np.abs(np.asarray(b))


# ----------------------------------------------------------------- laplace_transform
A_DECAY = 4.0
T_DECAY = 12.0  # e^{-48} ~ 1e-21


@pytest.mark.parametrize("case", ["exp", "step", "step_exp", "t_exp"])
def test_laplace_transform_closed_forms(case):
    a, s = A_DECAY, 1j * W_WIDE
    if case == "exp":
        f, fv, exact, l1 = (lambda t: np.exp(-a * t)), 0.0, 1 / (s + a), 1 / a
    elif case == "step":
        f, fv, exact, l1 = (lambda t: np.ones_like(t)), 1.0, 1 / s, 0.0
    elif case == "step_exp":
        f, fv, exact, l1 = (lambda t: 1 - np.exp(-a * t)), 1.0, 1 / s - 1 / (s + a), 1 / a
    else:
        f, fv, exact, l1 = (lambda t: t * np.exp(-a * t)), 0.0, 1 / (s + a) ** 2, 1 / a ** 2
    X = laplace_transform(f, W_WIDE, t_final=T_DECAY, final_value=fv)
    err = np.abs(X - exact)
    # relative 1e-10, plus the double-precision floor of any quadrature of a
    # signal with L1 norm l1 (matters only where |X| << l1, i.e. at high w)
    assert np.all(err <= 1e-10 * np.abs(exact) + 1e-15 * l1), err / np.abs(exact)
    if case == "exp":
        assert np.max(err / np.abs(exact)) < 1e-12        # measured ~1e-14


def test_laplace_transform_high_frequency_relative():
    # w up to 1e4 with t_final of a few seconds: relative 1e-10 where |X| is O(1/w)
    w = np.array([1e3, 2e3, 5e3, 1e4])
    X = laplace_transform(lambda t: np.exp(-10 * t) * np.cos(30 * t), w, t_final=4.0)
    s = 1j * w
    exact = (s + 10) / ((s + 10) ** 2 + 900)
    assert np.max(rel(X, exact)) < 1e-10


def test_laplace_transform_complex_signal_and_zero_frequency():
    w = np.array([0.0, 1.0, 50.0])
    X = laplace_transform(lambda t: np.exp((-1 + 3j) * t), w, t_final=40.0)
    assert np.max(rel(X, 1 / (1j * w + 1 - 3j))) < 1e-12


def test_laplace_transform_errors():
    f = lambda t: np.exp(-t)  # noqa: E731
    with pytest.raises(InputError, match="settled"):
        laplace_transform(f, [1.0], t_final=5.0)            # e^-5 tail not negligible
    with pytest.raises(InputError, match="settled"):
        laplace_transform(lambda t: 1 - np.exp(-t), [1.0], t_final=40.0)  # wrong final value
    assert np.isfinite(laplace_transform(f, [1.0], t_final=5.0, check_tail=False)).all()
    with pytest.raises(InputError, match="omega"):
        laplace_transform(f, [0.0], t_final=40.0, final_value=1.0)
    with pytest.raises(InputError, match="t_final"):
        laplace_transform(f, [1.0], t_final=-1.0)
    with pytest.raises(InputError, match="shape"):
        laplace_transform(lambda t: np.ones(3), [1.0], t_final=1.0, check_tail=False)
    with pytest.raises(InputError, match="non-finite"):
        laplace_transform(lambda t: np.full_like(t, np.nan), [1.0], t_final=1.0)
    # a kink defeats the accuracy target within a small node budget
    kink = lambda t: np.abs(t - 0.3 * math.pi) * np.exp(-5 * t)  # noqa: E731
    with pytest.raises(InputError, match="max_nodes"):
        laplace_transform(kink, [1.0], t_final=12.0, max_nodes=2 ** 12)


# ----------------------------------------------------------------- samples
def test_samples_piecewise_linear_exact():
    # triangle pulse: X(s) = (1 - e^{-s})^2 / s^2, reproduced exactly by degree=1
    t = np.array([0.0, 0.25, 1.0, 1.5, 2.0, 3.0])
    x = np.interp(t, [0, 1, 2, 3], [0, 1, 0, 0])
    s = 1j * W_WIDE
    exact = np.expm1(-s) ** 2 / s ** 2
    X = laplace_transform_samples(t, x, W_WIDE, degree=1)
    # exact up to rounding (absolute floor: eps times the L1 norm, which is 1)
    assert np.all(np.abs(X - exact) <= 1e-12 * np.abs(exact) + 1e-15)


def test_samples_cubic_exact_both_branches():
    # a cubic on [0, 1] then constant: not-a-knot cubic interpolation is exact
    p = np.array([2.0, -3.0, 0.5, 1.0])                       # 2t^3 - 3t^2 + t/2 + 1
    t = np.array([0.0, 0.1, 0.35, 0.5, 0.8, 1.0])
    x = np.polyval(p, t)
    w = np.logspace(-2, 4, 61)                                # kappa = w h spans the switch at 1
    X = laplace_transform_samples(t, x, w)
    ref = laplace_transform(lambda tt: np.where(tt < 1, np.polyval(p, np.minimum(tt, 1)),
                                                np.polyval(p, 1.0)),
                            w[w < 50], t_final=1.0, final_value=np.polyval(p, 1.0))
    assert np.max(rel(X[w < 50], ref)) < 1e-12
    s = 1j * w[w >= 50]                                        # closed form, no cancellation
    derivs = [p, np.polyder(p), np.polyder(p, 2), np.polyder(p, 3)]
    exact = sum((np.polyval(d, 0.0) - np.polyval(d, 1.0) * np.exp(-s)) / s ** (k + 1)
                for k, d in enumerate(derivs)) + np.polyval(p, 1.0) * np.exp(-s) / s
    assert np.max(rel(X[w >= 50], exact)) < 1e-11


@pytest.mark.parametrize("degree, tol", [(3, 1e-6), (5, 1e-8)])
def test_samples_smooth_signal(degree, tol):
    # h = 1e-3: interpolation error O(h^4) (cubic) / O(h^6) (quintic); |X| ~ 4/w^3
    # is 4e-9 at 1000 rad/s, so this is the hard end (measured 2e-7 / 4e-9)
    a, s = A_DECAY, 1j * W_PAPER
    t = np.linspace(0.0, T_DECAY, 25001)
    X = laplace_transform_samples(t, 1 - np.exp(-a * t) * (1 + a * t), W_PAPER, degree=degree)
    exact = 1 / s - 1 / (s + a) - a / (s + a) ** 2
    assert np.max(rel(X, exact)) < tol
    # non-uniform grid, denser where the signal moves
    tn = np.unique(np.concatenate([np.geomspace(1e-4, 2.0, 6000), np.linspace(2.0, T_DECAY, 2301),
                                   [0.0]]))
    Xn = laplace_transform_samples(tn, 1 - np.exp(-a * tn) * (1 + a * tn), W_PAPER[:6],
                                   degree=degree)
    assert np.max(rel(Xn, exact[:6])) < 1e-6                   # measured 3e-7 / 4e-7


def test_samples_errors():
    t = np.linspace(0, 1, 11)
    with pytest.raises(InputError, match="t\\[0\\]"):
        laplace_transform_samples(t + 1, t, [1.0])
    with pytest.raises(InputError, match="increasing"):
        laplace_transform_samples(np.array([0.0, 0.5, 0.4, 1.0]), np.ones(4), [1.0])
    with pytest.raises(InputError, match="degree"):
        laplace_transform_samples(t, t, [1.0], degree=2)
    with pytest.raises(InputError, match="equal length"):
        laplace_transform_samples(t, t[:-1], [1.0])


# ----------------------------------------------------------------- acceptable outputs
def _paper_reference(a, t, order):
    """Exact residues of Y_a (rational arithmetic), summed in extended precision."""
    poles = [0, -20, -21, -22, -25]
    tl = np.asarray(t, dtype=np.longdouble)
    out = np.zeros((order + 1, t.size), dtype=np.longdouble)
    for p in poles:
        r = Fraction(231000) / Fraction(a) * (p + Fraction(a))
        for q in poles:
            if q != p:
                r /= (p - q)
        rl = np.longdouble(r.numerator) / np.longdouble(r.denominator)
        e = np.exp(np.longdouble(p) * tl)
        for n in range(order + 1):
            out[n] += rl * np.longdouble(p) ** n * e
    return out.astype(float)


@pytest.mark.parametrize("a", A_PAPER)
def test_paper_output_derivatives_exact(a):
    y = AcceptableOutput.paper(a)
    assert y.final_value == pytest.approx(1.0, rel=1e-14)
    assert y.relative_degree == 4
    t = np.linspace(0.0, 3.0, 3001)
    D = y.derivatives(t, 4)
    ref = _paper_reference(int(a), t, 4)
    for n in range(5):
        err = np.max(np.abs(D[n] - ref[n])) / np.max(np.abs(ref[n]))
        assert err < 1e-12, (n, err)                          # measured <= 5e-14
    # initial values: y, y', y'' = 0, y'''(0+) = 231000/a (the jump)
    assert np.max(np.abs(D[:3, 0])) < 1e-9
    assert D[3, 0] == pytest.approx(231000.0 / a, rel=1e-12)


def test_derivatives_against_python_control_and_finite_differences():
    T = control.tf([231000.0 / 50, 231000.0], np.poly([-20.0, -21.0, -22.0, -25.0]))
    y = AcceptableOutput.step(T)
    t = np.linspace(0.0, 2.0, 2001)
    D = y.derivatives(t, 3)
    step = control.step_response(T, T=t).outputs
    imp = control.impulse_response(T, T=t).outputs
    assert np.max(np.abs(D[0] - step)) < 1e-10
    assert np.max(np.abs(D[1] - imp)) / np.max(np.abs(imp)) < 1e-10
    h = 2e-5
    tm = np.linspace(0.05, 2.0, 400)
    for k in range(3):
        fd = (y.derivatives(tm + h, k)[k] - y.derivatives(tm - h, k)[k]) / (2 * h)
        ex = y.derivatives(tm, k + 1)[k + 1]
        assert np.max(np.abs(fd - ex)) / np.max(np.abs(ex)) < 1e-6


def test_derivatives_repeated_and_complex_poles():
    t = np.linspace(0.0, 8.0, 801)
    e = np.exp(-t)
    y = AcceptableOutput(control.tf([1.0], [1.0, 3.0, 3.0, 1.0, 0.0]))   # 1/(s (s+1)^3)
    D = y.derivatives(t, 3)
    ref = [1 - e * (1 + t + t ** 2 / 2), e * t ** 2 / 2, e * (t - t ** 2 / 2),
           e * (1 - 2 * t + t ** 2 / 2)]
    for n in range(4):
        assert np.max(np.abs(D[n] - ref[n])) < 1e-13
    # six-fold pole: roots come out split by ~1e-3, the cascade does not care
    y6 = AcceptableOutput.step(control.tf([20.0 ** 6], np.poly([-20.0] * 6)))
    tt = np.linspace(0.0, 2.0, 401)
    ref6 = 1 - np.exp(-20 * tt) * sum((20 * tt) ** k / math.factorial(k) for k in range(6))
    assert np.max(np.abs(y6.derivatives(tt, 0)[0] - ref6)) < 1e-13
    yc = AcceptableOutput.step(control.tf([100.0], [1.0, 2.0, 100.0]))
    wd = math.sqrt(99.0)
    refc = 1 - np.exp(-t) * (np.cos(wd * t) + np.sin(wd * t) / wd)
    assert np.max(np.abs(yc.derivatives(t, 0)[0] - refc)) < 1e-14
    # the transient decays with relative accuracy (no 1e-16 floor from y_inf)
    late = AcceptableOutput.step(control.tf([1.0], [1.0, 1.0])).derivatives([30.0], 0)[0, 0]
    assert abs((late - 1.0) + math.exp(-30.0)) < 1e-16 * math.exp(-30.0) * 10 + 1e-16


def test_acceptable_output_basics_and_errors():
    y = AcceptableOutput(control.tf([1.0], [1.0, 0.0]))                     # unit step
    np.testing.assert_allclose(y.derivatives([0.0, 1.0], 2), [[1, 1], [0, 0], [0, 0]])
    assert y.decay_time() == 0.0
    assert complex(y.laplace(2j)) == pytest.approx(1 / 2j)
    ycancel = AcceptableOutput(control.tf([3.0, 0.0], [1.0, 3.0, 0.0, 0.0]))  # = 3/(s(s+3))
    assert ycancel.final_value == pytest.approx(1.0)
    assert ycancel.relative_degree == 2
    with pytest.raises(InputError, match="strictly proper"):
        AcceptableOutput(control.tf([1.0, 1.0], [1.0, 2.0]))
    with pytest.raises(InputError, match="multiplicity 2"):
        AcceptableOutput(control.tf([1.0], [1.0, 0.0, 0.0]))
    with pytest.raises(InputError, match="Re >= 0"):
        AcceptableOutput(control.tf([1.0], [1.0, -1.0, 0.0]))
    with pytest.raises(InputError, match="proper"):
        AcceptableOutput.step(control.tf([1.0, 0.0, 0.0], [1.0, 1.0]))
    with pytest.raises(InputError, match="t must be"):
        y.derivatives([-1.0])
    with pytest.raises(InputError, match="order"):
        y.derivatives([1.0], -1)


def test_decay_time():
    y = AcceptableOutput.paper(10.0)
    T = y.decay_time(1e-12)
    tt = np.linspace(T, 3 * T, 2000)
    D = y.derivatives(tt, 3)
    D[0] -= 1.0
    assert np.max(np.abs(D)) <= 1e-12
    D = y.derivatives(np.array([0.9 * T]), 3)
    D[0] -= 1.0
    assert np.max(np.abs(D)) > 1e-12
    e = AcceptableOutput.step(control.tf([1.0], [1.0, 1.0]))
    assert e.decay_time(1e-8, order=0) == pytest.approx(8 * math.log(10), abs=0.01)


# ----------------------------------------------------------------- LTIE
@pytest.mark.parametrize("a", A_PAPER)
def test_ltie_linear_plant_polynomial_multiplier(a):
    y = AcceptableOutput.paper(a)
    P = ltie_response(y, InverseDynamics([(control.tf([2.0, 0.0, 9.8], [1.0]), None)]), W_PAPER)
    assert np.max(rel(P, p1(W_PAPER))) < 1e-12
    inv2 = InverseDynamics([(control.tf(D2, [K2, K2 * Z2]), None)])       # improper M = 1/P2
    assert np.max(rel(ltie_response(y, inv2, W_PAPER), p2(W_PAPER))) < 1e-12


@pytest.mark.parametrize("a", A_PAPER)
def test_ltie_linear_plant_quadrature_terms(a):
    y = AcceptableOutput.paper(a)
    inv = InverseDynamics([(2.0, lambda D: D[2], 2), (9.8, lambda D: D[0], 0)])
    P = ltie_response(y, inv, W_PAPER)
    assert np.max(rel(P, p1(W_PAPER))) < 1e-9                # measured <= 2e-12
    # 4th-order plant: y, y', y'', y''' by quadrature, the s^4 term (impulse in
    # y'''') exactly through the multiplier
    terms = [(control.tf([D2[0], 0, 0, 0, 0], [K2, K2 * Z2]), None)]
    terms += [InverseTerm(control.tf([D2[4 - k]], [K2, K2 * Z2]), (lambda D, k=k: D[k]), k)
              for k in range(4)]
    P2 = ltie_response(y, InverseDynamics(terms), W_PAPER)
    assert np.max(rel(P2, p2(W_PAPER))) < 1e-9               # measured <= 5e-14


def _dense_grid(t_end):
    # h = 5e-5 while the transient is fast, then 1e-3 (w h = 1 at 1000 rad/s: beyond
    # that, the cubic's own third-derivative jumps add 1/w^4 content comparable
    # to that of the signal)
    return np.unique(np.concatenate([np.linspace(0.0, 1.0, 20001),
                                     np.linspace(1.0, t_end, int(1000 * (t_end - 1)) + 1)]))


@pytest.mark.parametrize("a", A_PAPER)
def test_ltie_from_signals_linear_plants(a):
    y = AcceptableOutput.paper(a)
    # u = L^-1[Y / P] exactly (an AcceptableOutput itself), y analytic
    U1 = AcceptableOutput(control.tf(np.polymul(y.num, [2.0, 0.0, 9.8]), y.den))
    U2 = AcceptableOutput(control.tf(np.polymul(y.num, D2), np.polymul(y.den, [K2, K2 * Z2])))
    t = _dense_grid(max(U2.decay_time(1e-15), y.decay_time(1e-15)) + 1.0)
    yy = y.derivatives(t, 0)[0]
    P1s = ltie_from_signals(t, yy, U1.derivatives(t, 0)[0], W_PAPER)
    P2s = ltie_from_signals(t, yy, U2.derivatives(t, 0)[0], W_PAPER)
    assert np.max(rel(P1s, p1(W_PAPER))) < 1e-6               # measured <= 4e-9
    assert np.max(rel(P2s, p2(W_PAPER))) < 1e-6               # measured <= 4e-9


def test_ltie_from_signals_forced_response():
    # y simulated by python-control from the exact inverse input; its first-order
    # hold makes an O(h^2) simulation error, which dominates here
    y = AcceptableOutput.paper(50.0)
    d3 = np.polymul([1.0, 5.0], [1.0, 20.0])                 # P3 = 100 / ((s+5)(s+20))
    U3 = AcceptableOutput(control.tf(np.polymul(y.num, d3), np.polymul(y.den, [100.0])))
    t = np.linspace(0.0, 4.0, 40001)
    u = U3.derivatives(t, 0)[0]
    ysim = control.forced_response(control.tf([100.0], d3), t, u).outputs
    P = ltie_from_signals(t, ysim, u, W_PAPER)
    assert np.max(rel(P, 100.0 / np.polyval(d3, 1j * W_PAPER))) < 1e-4   # measured 1.1e-5


def test_ltie_nonlinear_quadrature_matches_sampled_signals():
    # rigid slow FJR model 2 q'' + 9.8 sin q = u: Laplace-domain inverse dynamics
    # vs the sampled input u(t) = 2 y'' + 9.8 sin y (two independent transforms)
    y = AcceptableOutput.paper(10.0)
    inv = InverseDynamics([(control.tf([2.0, 0.0, 0.0], [1.0]), None),
                           (9.8, lambda D: np.sin(D[0]), 0)])
    P = ltie_response(y, inv, W_PAPER)
    t = _dense_grid(4.0)
    D = y.derivatives(t, 2)
    Ps = ltie_from_signals(t, D[0], 2 * D[2] + 9.8 * np.sin(D[0]), W_PAPER)
    assert np.max(rel(P, Ps)) < 1e-6
    # not the linear plant: sin is active at q ~ 1 rad
    assert np.max(rel(P, p1(W_PAPER))) > 1e-3


def test_transform_reuse_for_parameter_variants():
    y = AcceptableOutput.paper(50.0)
    Y, Fsin = transform_terms(y, [None, (lambda D: np.sin(D[0]), 0)], W_PAPER)
    np.testing.assert_array_equal(Y, y.laplace(1j * W_PAPER))
    s2 = multiplier_response(control.tf([1.0, 0.0, 0.0], [1.0]), W_PAPER)
    for inertia, mgl in [(2.0, 9.8), (1.8, 8.82), (2.2, 10.78)]:
        P = ltie_from_transforms(Y, [(inertia * s2, Y), (mgl, Fsin)])
        direct = ltie_response(y, InverseDynamics([
            (control.tf([inertia, 0.0, 0.0], [1.0]), None),
            (mgl, lambda D: np.sin(D[0]), 0)]), W_PAPER)
        assert np.max(rel(P, direct)) < 1e-13


def test_ltie_errors():
    y = AcceptableOutput.paper(10.0)
    with pytest.raises(InputError, match="impulses"):
        transform_terms(y, [(lambda D: D[4], 4)], W_PAPER)
    with pytest.raises(InputError, match="one term"):
        InverseDynamics((2.0, None))
    with pytest.raises(InputError, match="at least one"):
        InverseDynamics([])
    with pytest.raises(InputError, match="multiplier"):
        InverseDynamics([("s^2", None)])
    with pytest.raises(InputError, match="zero"):
        ltie_from_transforms(np.ones(2), [(0.0, np.ones(2))])
    with pytest.raises(InputError, match="shapes"):
        ltie_from_transforms(np.ones(2), [(1.0, np.ones(3))])


# ----------------------------------------------------------------- rational fit
W_FIT = np.logspace(-1, 3, 40)
NUM2 = np.array([K2, K2 * Z2])


@pytest.mark.parametrize("omega", [W_FIT, W_PAPER])
def test_fit_recovers_rational_plant(omega):
    fit = fit_rational(omega, p2(omega), zeros=1, poles=4)
    np.testing.assert_allclose(fit.num, NUM2, rtol=1e-8)
    np.testing.assert_allclose(fit.den, D2, rtol=1e-8)
    assert fit.max_rel_error < 1e-10 and fit.rms_rel_error < 1e-10
    assert fit.stable and fit.reflected == 0
    np.testing.assert_allclose(np.sort_complex(fit.poles),
                               np.sort_complex(np.roots(D2)), rtol=1e-8)
    np.testing.assert_allclose(fit.zeros, [-Z2], rtol=1e-8)
    tf = fit.tf
    assert isinstance(tf, control.TransferFunction)
    np.testing.assert_allclose(tf(1j * 3.0), p2(np.array([3.0]))[0], rtol=1e-10)


def test_fit_with_integrators():
    s = 1j * W_FIT
    fit = fit_rational(W_FIT, 5 * (s + 2) / (s ** 2 * (s ** 2 + 3 * s + 10)),
                       zeros=1, poles=2, integrators=2)
    np.testing.assert_allclose(fit.num, [5.0, 10.0], rtol=1e-8)
    np.testing.assert_allclose(fit.den, [1.0, 3.0, 10.0, 0.0, 0.0], rtol=1e-8, atol=1e-12)
    assert fit.integrators == 2 and np.sum(fit.poles == 0) == 2
    # with noise the relative error (not |s|^2 times it) is what gets minimized
    rng = np.random.default_rng(3)
    exact = 5 * (s + 2) / (s ** 2 * (s ** 2 + 3 * s + 10))
    noisy = exact * (1 + 0.01 * rng.standard_normal(s.size))
    fn = fit_rational(W_FIT, noisy, zeros=1, poles=2, integrators=2)
    assert 0.005 < fn.rms_rel_error < 0.015
    np.testing.assert_allclose(fn.den[:3], [1.0, 3.0, 10.0], rtol=0.05)
    # marginal (imaginary-axis) poles count as stable
    f1 = fit_rational(W_FIT, p1(W_FIT), zeros=0, poles=2)
    np.testing.assert_allclose(f1.den, [1.0, 0.0, 4.9], atol=1e-10)
    assert f1.stable


@pytest.mark.parametrize("refine", [False, True])
def test_fit_with_noise_reports_error(refine):
    rng = np.random.default_rng(1)
    sigma = 0.01
    noise = sigma * (rng.standard_normal(W_FIT.size) + 1j * rng.standard_normal(W_FIT.size))
    data = p2(W_FIT) * (1 + noise / np.sqrt(2))
    fit = fit_rational(W_FIT, data, zeros=1, poles=4, refine=refine)
    # the reported error is the data misfit, of the order of the noise ...
    assert 0.5 * sigma < fit.rms_rel_error < 1.5 * sigma
    assert sigma < fit.max_rel_error < 4 * sigma
    # ... while the model itself is closer to the truth than the data
    truth_err = np.max(rel(fit.frequency_response(W_FIT), p2(W_FIT)))
    assert truth_err < fit.max_rel_error
    assert fit.stable


def test_fit_unstable_pole_reflection():
    s = 1j * W_FIT
    data = 10 / ((s - 1) * (s + 10))
    raw = fit_rational(W_FIT, data, zeros=0, poles=2, stable=False)
    np.testing.assert_allclose(np.sort(raw.poles.real), [-10.0, 1.0], rtol=1e-8)
    assert not raw.stable and raw.max_rel_error < 1e-10
    fit = fit_rational(W_FIT, data, zeros=0, poles=2)
    assert fit.stable and fit.reflected == 1
    np.testing.assert_allclose(np.sort(fit.poles.real), [-10.0, -1.0], rtol=1e-8)
    # the all-pass phase mismatch cannot be fitted by the numerator: reported
    assert fit.max_rel_error > 0.5
    # non-minimum-phase zeros are not touched
    nmp = fit_rational(W_FIT, (1 - s) / ((s + 1) * (s + 10)), zeros=1, poles=2)
    np.testing.assert_allclose(nmp.zeros, [1.0], rtol=1e-8)
    assert nmp.reflected == 0


def test_fit_rational_auto():
    fit = fit_rational_auto(W_FIT, p2(W_FIT), tol=1e-8)
    assert (len(fit.poles), len(fit.zeros)) == (4, 1)
    fit = fit_rational_auto(W_FIT, p2(W_FIT), tol=1e-8, relative_degree=3)
    np.testing.assert_allclose(fit.den, D2, rtol=1e-8)
    s = 1j * W_FIT
    fit = fit_rational_auto(W_FIT, 3 / (s ** 2 * (s + 4)), integrators=2, tol=1e-8)
    assert (len(fit.poles), fit.integrators) == (3, 2)
    with pytest.raises(InputError, match="no model"):
        fit_rational_auto(W_FIT, p2(W_FIT), max_order=2, tol=1e-6)


def test_fit_ltie_of_nonlinear_plant():
    # the LTIE of 2 q'' + 9.8 sin q behaves like 1/(2 s^2) at high frequency
    y = AcceptableOutput.paper(50.0)
    inv = InverseDynamics([(control.tf([2.0, 0.0, 0.0], [1.0]), None),
                           (9.8, lambda D: np.sin(D[0]), 0)])
    P = ltie_response(y, inv, W_FIT)
    fit = fit_rational_auto(W_FIT, P, tol=1e-3, relative_degree=2)
    assert fit.max_rel_error <= 1e-3
    assert fit.stable


def test_fit_errors():
    with pytest.raises(InputError, match="match"):
        fit_rational(W_FIT, np.ones(3), zeros=0, poles=1)
    with pytest.raises(InputError, match="real equations"):
        fit_rational(W_FIT[:2], np.ones(2), zeros=2, poles=3)
    with pytest.raises(InputError, match="zeros"):
        fit_rational(W_FIT, np.ones(W_FIT.size), zeros=-1, poles=1)
    with pytest.raises(InputError, match="weights"):
        fit_rational(W_FIT, np.ones(W_FIT.size), zeros=0, poles=1, weights=-np.ones(W_FIT.size))
    with pytest.raises(InputError, match="nonzero"):
        fit_rational(W_FIT, np.zeros(W_FIT.size), zeros=0, poles=1)
