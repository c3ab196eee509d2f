"""Prefilter synthesis (qftopt.prefilter), each result checked by an independent computation."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qftopt as qft
from qftopt.prefilter.spectral import nonnegative_on_axis, spectral_basis, spectral_factor

LO = control.tf([4.0], [1, 3, 4])
UP = control.tf([9.0], [1, 3.6, 9])


def _servo():
    p = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 2), "a": (1, 2)})
    return p, qft.TemplateSet.from_plant(p, [0.1, 1.0, 5.0], points=3)


def _independent_margin(G, F, spec, omega, k_vals, a_vals):
    """max over plants and omega of the tolerance excess (dB), from the definitions (numpy only)."""
    K, A = np.meshgrid(k_vals, a_vals)
    s = 1j * omega[:, None]
    P = K.ravel()[None, :] / (s * (s + A.ravel()[None, :]))
    Gw = np.array([complex(G(1j * w)) for w in omega])[:, None]
    Fw = np.array([complex(F(1j * w)) for w in omega])[:, None]
    L = Gw * P
    FT = 20 * np.log10(np.abs(Fw * L / (1 + L)))
    tl = 20 * np.log10(np.abs(LO(1j * omega)))[:, None]
    tu = 20 * np.log10(np.abs(UP(1j * omega)))[:, None]
    return float(np.max(np.maximum(FT - tu, tl - FT)))


def test_prefilter_meets_the_tolerances_for_every_plant_by_an_independent_check():
    p, ts = _servo()
    spec = qft.Tracking(LO, UP, omega=[0.1, 1.0, 5.0])
    G = control.tf([20.0, 20.0], [0.01, 1.0])
    res = qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(1, 3))
    F = res.prefilter
    assert res.success and res.verification.prefilter_stable and res.verification.coverage.family == "box"
    assert np.all(np.real(F.poles()) < 0) and np.all(np.real(F.zeros()) < 0)         # stable, minimum phase
    assert complex(F(0)).real == pytest.approx(1.0, abs=1e-6)                         # Tl(0) = Tu(0) = T_k(0) = 1
    w = np.geomspace(0.1, 5.0, 3001)
    m = _independent_margin(G, F, spec, w, np.linspace(1, 2, 41), np.linspace(1, 2, 41))
    assert m <= 1e-6 and m == pytest.approx(res.worst_margin_db, abs=2e-3)


def test_an_impossible_tracking_spec_is_named_with_its_frequency():
    p, ts = _servo()
    spec = qft.Tracking(LO, UP, omega=[0.1, 1.0, 5.0])
    G = control.tf([0.5], [1.0])                   # a low gain: the spread of |T_k| is too wide near 1 rad/s
    res = qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(1, 3), raise_on_failure=False)
    assert not res.success and res.status.value == "infeasible"
    assert "spread of |T_k| exceeds the tolerance ratio" in res.message
    w_bad = float(res.message.split("omega = ")[1].split(" rad/s")[0])
    # independent: at that frequency max|T| / min|T| over the plants exceeds |Tu| / |Tl|
    K, A = np.meshgrid(np.linspace(1, 2, 21), np.linspace(1, 2, 21))
    s = 1j * w_bad
    L = 0.5 * K / (s * (s + A))
    T = np.abs(L / (1 + L))
    ratio = abs(UP(s)) / abs(LO(s))
    assert T.max() / T.min() > ratio
    with pytest.raises(qft.SynthesisError):
        qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(1, 3))


def test_bandwidth_meets_the_tolerances_up_to_it_and_the_roll_off_objective_cuts_high_frequencies():
    p, ts = _servo()
    spec = qft.Tracking(LO, UP, omega=[0.1, 1.0, 5.0])
    G = control.tf([20.0, 20.0], [0.01, 1.0])
    marg = qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(1, 3), bandwidth=2.0)
    roll = qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(1, 3), bandwidth=2.0, objective="bandwidth")
    assert marg.success and roll.success and marg.band == (0.1, 2.0)
    w = np.geomspace(0.1, 2.0, 1001)
    assert _independent_margin(G, roll.prefilter, spec, w, np.linspace(1, 2, 21), np.linspace(1, 2, 21)) <= 1e-6
    hf = np.geomspace(2.0, 200.0, 50)
    gain = lambda F: float(np.sum(np.abs(F(1j * hf)) ** 2))          # noqa: E731
    assert gain(roll.prefilter) <= gain(marg.prefilter) * (1 + 1e-6)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.05, 50.0), min_size=1, max_size=4), st.floats(0.1, 10.0))
def test_spectral_factor_recovers_a_minimum_phase_numerator(roots, k):
    N = k * np.real(np.poly(-np.array(roots)))
    w = np.geomspace(0.01, 1e3, 200)
    # R(x) = |N(j sqrt x)|^2 from N(s) N(-s), an even polynomial: R(x) = sum c_{2i} (-1)^i x^i
    m = len(roots)
    Nm = N * (-1.0) ** np.arange(N.size - 1, -1, -1)          # N(-s)
    c = np.polymul(N, Nm)[::-1]                                # lowest power first
    r = np.array([c[2 * i] * (-1) ** i for i in range(m + 1)])
    assert nonnegative_on_axis(r)[0]
    Nf = spectral_factor(r)
    # a repeated root is computed to about sqrt(eps) (the factorization's conditioning)
    np.testing.assert_allclose(np.abs(np.polyval(Nf, 1j * w)), np.abs(np.polyval(N, 1j * w)), rtol=1e-6)
    assert np.all(np.real(np.roots(Nf)) < 0) if Nf.size > 1 else True


def test_spectral_basis_is_the_squared_magnitude():
    D = np.real(np.poly([-1.0, -10.0]))
    r = np.array([4.0, 1.0])                                # N = s + 2
    w = np.geomspace(0.1, 100, 7)
    F = control.tf([1.0, 2.0], D)
    np.testing.assert_allclose(spectral_basis(w, 1, D) @ r, np.abs(F(1j * w)) ** 2, rtol=1e-12)


def test_fixed_poles_and_bad_input():
    p, ts = _servo()
    spec = qft.Tracking(LO, UP, omega=[0.1, 1.0, 5.0])
    G = control.tf([20.0, 20.0], [0.01, 1.0])
    res = qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(1, 3, poles_at=(1.5, 3.0, 30.0)),
                                   raise_on_failure=False)
    assert np.allclose(sorted(np.abs(res.prefilter.poles())), [1.5, 3.0, 30.0]) if res.prefilter is not None else True
    with pytest.raises(qft.InputError, match="improper"):
        qft.PrefilterStructure(3, 2)
    with pytest.raises(qft.InputError, match="poles_at"):
        qft.PrefilterStructure(0, 2, poles_at=(1.0,))
    with pytest.raises(qft.SpecError):
        qft.synthesize_prefilter(ts, G, qft.RobustStability(1.2))
    with pytest.raises(qft.InputError, match="objective"):
        qft.synthesize_prefilter(ts, G, spec, objective="fastest")


def _loop_slope(G, w):
    """Independent: the log-log slope of |T| for one servo plant (k = a = 1) far above the band."""
    def T(x):
        s = 1j * x
        L = complex(G(s)) / (s * (s + 1.0))
        return abs(L / (1 + L))
    return np.log10(T(10 * w) / T(w))


def test_a_band_less_tracking_spec_is_checked_as_omega_goes_to_inf():
    """A tracking spec without a band holds on the whole axis: with |T| ~ omega^-2 and |Tl|, |Tu| ~
    omega^-2, a prefilter of relative degree 2 puts |F T| below |Tl| far above the band, whatever its
    coefficients: refused before any fit, naming the limit and the relative degree needed."""
    p, ts = _servo()
    G = control.tf([20.0, 20.0], [0.01, 1.0])
    assert round(_loop_slope(G, 1e6)) == -2
    assert round(np.log10(abs(LO(1e7j)) / abs(LO(1e6j)))) == -2 == round(np.log10(abs(UP(1e7j)) / abs(UP(1e6j))))
    res = qft.synthesize_prefilter(ts, G, qft.Tracking(LO, UP), qft.PrefilterStructure(1, 3), raise_on_failure=False)
    assert res.status.value == "infeasible" and res.prefilter is None
    first, *details = res.message.splitlines()
    assert first == "no 1/3 prefilter can meet the tracking spec as omega -> inf"
    assert "omega^-4" in details[0] and "a prefilter of relative degree 0 can" in details[0]
    # the same spec on a band is not refused for its limit (the tolerances bind only on the band)
    banded = qft.synthesize_prefilter(ts, G, qft.Tracking(LO, UP, omega=[0.1, 1.0, 5.0]), qft.PrefilterStructure(1, 3))
    assert banded.success


def test_a_band_less_spec_failure_says_which_band_the_fit_used_and_why():
    p, ts = _servo()
    G = control.tf([20.0, 20.0], [0.01, 1.0])
    res = qft.synthesize_prefilter(ts, G, qft.Tracking(LO, UP), qft.PrefilterStructure(0, 0), raise_on_failure=False)
    assert not res.success and res.band == (0.1, 5.0)
    first, detail = res.message.splitlines()[:2]
    assert "band [0.1, 5] rad/s" in first and len(first) < 200
    assert "of the design frequencies" in detail and "the spec has no band: it holds on the whole axis" in detail
