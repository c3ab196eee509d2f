"""Closed-loop poles and stability verdicts of ``qftopt.verify.stability`` against independent references.

References never go through the code under test: characteristic polynomials
formed exactly (``fractions.Fraction``) from the float coefficients, their
roots by Newton's method in 60-digit ``decimal`` complex arithmetic, by an
exact Taylor shift to a known cluster centre followed by ``np.roots`` (the
cluster's roots are then well conditioned), or by an exact Routh count;
the exact root of a delay loop's quasi-polynomial by Newton's method.
"""
from __future__ import annotations

from decimal import Decimal, localcontext
from fractions import Fraction

import control
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

import qftopt as qft
from qftopt.verify import closed_loop_poles, family_stability
from qftopt.verify.stability import plant_rows


# ----------------------------------------------------------------------------- references
def _mul(a: list, b: list) -> list:
    out = [Fraction(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def _char(nc, dc, num, den) -> list[Fraction]:
    """``dc den + nc num`` exactly (highest power first), leading zeros dropped."""
    fr = lambda c: [Fraction(float(x)) for x in np.atleast_1d(c)]  # noqa: E731
    a, b = _mul(fr(dc), fr(den)), _mul(fr(nc), fr(num))
    b = [Fraction(0)] * (len(a) - len(b)) + b
    out = [x + y for x, y in zip(a, b)]
    while len(out) > 1 and out[0] == 0:
        out.pop(0)
    return out


def _hp_roots(coef: list[Fraction], digits: int = 60, iters: int = 200) -> np.ndarray:
    """Roots of an exact polynomial: np.roots guesses, Newton-refined in ``digits``-digit arithmetic."""
    guesses = np.roots([float(x) for x in coef])
    with localcontext() as ctx:
        ctx.prec = digits
        c = [Decimal(x.numerator) / Decimal(x.denominator) for x in coef]
        n = len(c) - 1
        dc = [c[i] * (n - i) for i in range(n)]
        tol = Decimal(10) ** (-2 * digits + 10)
        out = []
        for g in guesses:
            zr, zi = Decimal(float(g.real)), Decimal(float(g.imag))
            for _ in range(iters):
                pr = pi = qr = qi = Decimal(0)
                for a in c:
                    pr, pi = pr * zr - pi * zi + a, pr * zi + pi * zr
                for a in dc:
                    qr, qi = qr * zr - qi * zi + a, qr * zi + qi * zr
                d = qr * qr + qi * qi
                sr, si = (pr * qr + pi * qi) / d, (pi * qr - pr * qi) / d
                zr, zi = zr - sr, zi - si
                if sr * sr + si * si <= (zr * zr + zi * zi + 1) * tol:
                    break
            out.append(complex(float(zr), float(zi)))
    return np.array(out)


def _shifted_roots(coef: list[Fraction], centre: float) -> np.ndarray:
    """Roots of ``f`` near ``centre``: exact Taylor shift ``f(centre + u)``, then np.roots in ``u``."""
    a, c = list(coef), Fraction(centre)
    n = len(a) - 1
    for i in range(n):
        for j in range(1, n + 1 - i):
            a[j] += a[j - 1] * c
    return centre + np.roots([float(x) for x in a])


def _routh_rhp(coef: list[Fraction]) -> int | None:
    """Roots in the closed right half-plane by an exact Routh array (None on a first-column zero)."""
    c = list(coef) if coef[0] > 0 else [-x for x in coef]
    rows = [c[0::2], c[1::2]]
    while len(rows) < len(c):
        a, b = rows[-2], rows[-1] + [Fraction(0)] * (len(rows[-2]) - len(rows[-1]))
        if b[0] == 0:
            return None
        rows.append([(b[0] * a[i + 1] - a[0] * b[i + 1]) / b[0] for i in range(len(a) - 1)] or [Fraction(0)])
    first = [r[0] for r in rows]
    if any(x == 0 for x in first):
        return None
    return sum((x > 0) != (y > 0) for x, y in zip(first, first[1:]))


def _match(got: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Optimal one-to-one matching: (index into got, |got - ref|) per reference root."""
    cost = np.abs(got[:, None] - ref[None, :])
    r, c = linear_sum_assignment(cost)
    order = np.argsort(c)
    return r[order], cost[r, c][order]


def _coef(tf: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)


# ----------------------------------------------------------------------------- accuracy
def test_high_gain_pair_near_the_origin_matches_60_digit_reference():
    # eigenvalues of the connected realization give +-6.7e-3 (real) for the pair -4.26e-5 +- 2e-3j
    G = control.tf(control.zpk([-0.1, -0.2, -0.3, -0.4], [-1e3, -2e3, -3e3, -4e3, -5e3], 1e14))
    nc, dc = _coef(G)
    num, den = np.array([1.0, 2.0]), np.array([1.0, 0.01, 1.0, 0.0, 0.0])
    ref = _hp_roots(_char(nc, dc, num, den))
    got = closed_loop_poles(control.tf(num, den), G)[0]
    _, err = _match(got, ref)
    assert got.size == 9
    assert np.max(err / np.abs(ref)) < 1e-12
    small = np.argsort(np.abs(ref))[:2]
    np.testing.assert_allclose(np.sort(ref[small].imag), [-1.99892636e-3, 1.99892636e-3], rtol=1e-8)
    fs = family_stability([(num, den, 0.0)], (nc, dc))
    idx, err_fs = _match(fs.poles[0], ref)
    bound = fs.pole_bounds[0][idx]
    assert np.all(err_fs <= bound) and np.all(bound <= 1e-9 * np.abs(ref))
    assert fs.status == (True,) and fs.max_real_pole[0] == pytest.approx(-4.26119615e-05, rel=1e-8)


def test_random_families_match_exact_polynomial_roots_and_bounds_hold():
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(10):
        deg = int(rng.integers(1, 6))
        rows = [(rng.normal(size=int(rng.integers(1, deg + 1))),
                 np.r_[1.0, rng.normal(size=deg) * rng.choice([0.3, 1.0, 3.0])], 0.0) for _ in range(6)]
        cd = int(rng.integers(0, 3))
        nc = rng.normal(size=cd + 1) * 10.0 ** rng.uniform(-1, 2)
        dc = np.r_[1.0, np.abs(rng.normal(size=cd)) + 0.1]
        fs = family_stability(rows, (nc, dc))
        for j, (num, den, _) in enumerate(rows):
            ref = _hp_roots(_char(nc, dc, num, den))
            idx, err = _match(fs.poles[j], ref)
            assert np.all(err <= fs.pole_bounds[j][idx])
            assert np.max(err / np.abs(ref)) < 1e-12
            # well conditioned here: plain np.roots of the exact polynomial agrees to 1e-9
            _, err2 = _match(fs.poles[j], np.roots([float(x) for x in _char(nc, dc, num, den)]))
            assert np.max(err2 / np.abs(ref)) < 1e-9
            checked += 1
            if np.min(np.abs(ref.real)) > 1e-6:
                assert fs.status[j] is bool(np.all(ref.real < 0))
    assert checked == 60


def test_fjr_like_family_poles_and_bounds():
    G = control.tf(control.zpk([-69.3, -36.63], [-1861, -577.2], 2889567.08))
    nc, dc = _coef(G)
    models = qft.UncertainPlant.from_expression("0.5/(c*s**3 + s**2 + 4.9)", {"c": (1e-5, 1e-4)}).sample(
        "grid", points=5).models
    rows = plant_rows(models)
    fs = family_stability(rows, (nc, dc))
    for j, (num, den, _) in enumerate(rows):
        ref = _hp_roots(_char(nc, dc, num, den))
        idx, err = _match(fs.poles[j], ref)
        assert np.max(err / np.abs(ref)) < 1e-12 and np.all(err <= fs.pole_bounds[j][idx])
    assert all(s is True for s in fs.status)


def test_ill_conditioned_high_order_plant_bounds_hold_and_nyquist_decides():
    # a 20th-order plant given by its (rounded) coefficients, prod (s + k): its roots move by O(1) under
    # rounding-level coefficient changes, so the error bounds straddle the axis; the count decides
    den = np.poly(-np.arange(1.0, 21.0))
    nc, dc = np.array([1e-3]), np.array([1.0])
    fs = family_stability([(np.array([1.0]), den, 0.0)], (nc, dc))
    char = _char(nc, dc, [1.0], den)
    ref = _hp_roots(char)
    idx, err = _match(fs.poles[0], ref)
    assert np.all(err <= fs.pole_bounds[0][idx]) and np.all(ref.real < 0)
    assert np.max(fs.pole_bounds[0]) > 1.0 and np.all(fs.poles[0].real < 0)
    assert _routh_rhp(char) == 0
    assert fs.status == (True,) and fs.nyquist_rhp[0] == 0
    assert any("decided by the Nyquist count" in n for n in fs.notes)
    # the well-conditioned small poles stay accurate
    np.testing.assert_allclose(np.sort(fs.poles[0].real)[-3:], np.sort(ref.real)[-3:], rtol=1e-6)


# ----------------------------------------------------------------------------- multiple poles
def test_tiny_gain_double_pole_family_is_stable_with_meaningful_bounds():
    plant = qft.UncertainPlant.from_expression("k/(s+a)**2", {"k": (1, 5), "a": (1, 3)})
    samples = plant.sample("grid", points=20)
    rows = plant_rows(samples.models)
    nc, dc = np.array([1e-20, 1e-20]), np.array([1.0, 2.0])
    fs = family_stability(rows, (nc, dc))
    assert len(rows) >= 400
    assert all(s is True for s in fs.status), fs.notes
    a = samples.values[:, samples.names.index("a")]
    assert np.all(fs.max_real_pole < 0)
    np.testing.assert_allclose(fs.max_real_pole, -np.minimum(a, 2.0), atol=1e-3)
    for j, (num, den, _) in enumerate(rows):
        p, b = fs.poles[j], fs.pole_bounds[j]
        assert np.all(p.real + b < 0) and np.max(b) < 1e-3
        idx, err = _match(p, _shifted_roots(_char(nc, dc, num, den), -a[j]))
        assert np.all(err <= b[idx])


def test_triple_pole_cluster_with_the_controller_pole():
    # P = 3/(s+2)^2, G = 1e-20 (s+1)/(s+2): a triple root at -2 split by ~3e-7
    fs = family_stability([(np.array([3.0]), np.array([1.0, 4.0, 4.0]), 0.0)], (np.array([1e-20, 1e-20]),
                                                                               np.array([1.0, 2.0])))
    ref = _shifted_roots(_char([1e-20, 1e-20], [1.0, 2.0], [3.0], [1.0, 4.0, 4.0]), -2.0)
    idx, err = _match(fs.poles[0], ref)
    assert np.all(err <= fs.pole_bounds[0][idx]) and np.max(fs.pole_bounds[0]) < 1e-2
    assert fs.status == (True,) and fs.max_real_pole[0] < -1.99


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(q=st.integers(1, 4), a=st.floats(0.2, 5.0), log_gain=st.floats(-20, -8), sign=st.sampled_from([-1.0, 1.0]))
def test_clustered_poles_are_enclosed_and_never_called_unstable(q, a, log_gain, sign):
    den = np.poly([-a] * q)
    nc, dc = np.array([sign * 10.0 ** log_gain]), np.array([1.0])
    fs = family_stability([(np.array([1.0]), den, 0.0)], (nc, dc))
    ref = _shifted_roots(_char(nc, dc, [1.0], den), -a)
    idx, err = _match(fs.poles[0], ref)
    assert np.all(err <= fs.pole_bounds[0][idx])
    # every root is -a + O(gain^(1/q)) <= -a + 1e-2: stable; at worst undecided, never unstable
    assert fs.status[0] is not False and np.all(fs.poles[0].real < 0)
    if q <= 3:
        assert fs.status[0] is True


# ----------------------------------------------------------------------------- verdicts
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(den=st.lists(st.integers(-6, 6), min_size=2, max_size=5), num=st.lists(st.integers(-6, 6), min_size=1,
                                                                              max_size=2),
       gain=st.sampled_from([0.5, 1.0, 2.0, -1.0, 10.0]))
def test_verdict_agrees_with_exact_routh_count_and_with_the_poles(den, num, gain):
    den = np.array([1.0] + den[1:], dtype=float)
    num = np.array(num, dtype=float)
    if not np.any(num):
        num = np.array([1.0])
    nc, dc = np.array([gain, gain]), np.array([1.0, 3.0])
    fs = family_stability([(num, den, 0.0)], (nc, dc))
    s, p, b = fs.status[0], fs.poles[0], fs.pole_bounds[0]
    if num.size == den.size and num[0] * gain == -den[0]:  # 1 + G(inf) P(inf) = 0
        assert s is False and fs.ill_posed == (0,)
        return
    assert s is not False or np.any(p.real >= 0) or fs.nyquist_rhp[0] > 0
    assert s is not True or np.all(p.real + b < 0)
    rhp = _routh_rhp(_char(nc, dc, num, den))
    if rhp is not None:
        assert s is (rhp == 0)


def test_pole_exactly_on_the_axis_is_unstable():
    one = np.array([1.0])
    cases = [((one, np.array([1.0, 1.0]), 0.0), (np.array([-1.0]), one)),               # s + 1 - 1 = s
             ((one, np.array([1.0, 1.0, 0.0]), 0.0), (np.array([1.0, 0.0]), np.array([1.0, 1.0]))),  # hidden s = 0
             ((one, np.array([1.0, 0.0]), 0.0), (np.array([0.0]), one))]                 # zero loop, integrator
    for row, ctrl in cases:
        fs = family_stability([row], ctrl)
        assert fs.status == (False,) and fs.max_real_pole[0] == 0.0
    fs = family_stability([(one, np.array([1.0, 0.0]), 0.0)], (one, np.array([1.0, 0.0])))  # 1/s^2: +-j
    assert fs.status[0] is not True
    np.testing.assert_allclose(np.sort(fs.poles[0].imag), [-1.0, 1.0], rtol=1e-14)
    assert np.all(np.abs(fs.poles[0].real) <= fs.pole_bounds[0])


def test_pole_within_its_bound_of_the_axis_is_decided_by_nyquist():
    # a double pair at -d +- j (plant) with a tiny gain: the cluster's bound ~5e-7 exceeds d
    def run(d: float):
        den = np.real(np.poly([-d + 1j, -d - 1j] * 2))
        return family_stability([(np.array([1.0]), den, 0.0)], (np.array([1e-18]), np.array([1.0])), nyquist=False)

    fs = run(1e-5)
    assert fs.status == (True,) and np.isnan(fs.nyquist_rhp[0])
    fs = run(1e-7)
    assert np.max(fs.pole_bounds[0]) > 1e-7 and np.all(fs.poles[0].real < 0)
    assert fs.status == (True,) and fs.nyquist_rhp[0] == 0
    assert any("decided by the Nyquist count" in n for n in fs.notes)
    fs = run(1e-8)  # open-loop poles within 1e-8 of the axis: Nyquist cannot tell either
    assert fs.status == (None,) and fs.unproven == (0,)
    assert any(n.startswith("plant 0: pole") and "error bound" in n and "undecided" in n for n in fs.notes)


def _delay_root(z: complex, tau: float) -> complex:
    """Newton on s + exp(-s tau) = 0 (loop exp(-s tau)/s with unit feedback)."""
    for _ in range(100):
        z = z - (z + np.exp(-z * tau)) / (1 - tau * np.exp(-z * tau))
    return z


@pytest.mark.parametrize("tau, stable", [(1.4, True), (1.8, False)])
def test_delayed_plant_decided_by_pade_and_nyquist(tau, stable):
    fs = family_stability([(np.array([1.0]), np.array([1.0, 0.0]), tau)], (np.array([1.0]), np.array([1.0])),
                          w_lo=0.1, w_hi=10.0)
    assert fs.status == (stable,) and fs.delay_plants == (0,) and fs.pade_order >= 2
    assert fs.nyquist_rhp[0] == (0 if stable else 2) and fs.disagreements == ()
    p = fs.poles[0]
    z0 = p[np.argmax(p.real)]
    z = _delay_root(z0, tau)
    assert abs(z0 - z) < 1e-4 * abs(z) and (z.real < 0) == stable


def test_closed_loop_poles_of_several_plants_and_dimensions():
    rows = [([1.0], [1.0, 1.0]), ([2.0], [1.0, 3.0, 2.0]), ([1.0, 1.0], [1.0, 0.0, 0.0, 4.0])]
    G = control.tf([1.0, 2.0], [1.0, 5.0])
    got = closed_loop_poles(rows, G)
    for (num, den), p in zip(rows, got):
        ref = _hp_roots(_char([1.0, 2.0], [1.0, 5.0], num, den))
        _, err = _match(p, ref)
        assert p.size == len(den) and np.max(err / np.abs(ref)) < 1e-13
