"""Dense-grid verification: independent checks of specs between design frequencies and of stability.

References used here never go through qftopt's stability code: closed-form
second-order responses, python-control's closed-loop poles, an exact Routh
count on the characteristic polynomial (rational arithmetic), exact roots
of a quasi-polynomial by Newton's method, and a 60-digit Newton refinement
of closed-loop poles from exactly formed characteristic polynomials.
"""

from __future__ import annotations

import json
import math
from decimal import Decimal, localcontext
from fractions import Fraction

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.exceptions import InputError
from qftopt.plant import RationalModels
from qftopt.verify import NominalMargins, Verification, closed_loop_poles, pade_coefficients, verify

EX2_OMEGA = [0.1, 0.5, 1, 15, 100]


# ----------------------------------------------------------------------------- references
def _polymul(a, b):
    out = [Fraction(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def _polyadd(a, b):
    n = max(len(a), len(b))
    a = [Fraction(0)] * (n - len(a)) + list(a)
    b = [Fraction(0)] * (n - len(b)) + list(b)
    return [x + y for x, y in zip(a, b)]


def _exact_char_poly(num_g, den_g, num_p, den_p):
    """d_G d_P + n_G n_P, exactly, from the float coefficients (as Fractions)."""
    fr = lambda c: [Fraction(float(x)) for x in c]  # noqa: E731
    return _polyadd(_polymul(fr(den_g), fr(den_p)), _polymul(fr(num_g), fr(num_p)))


def _routh_rhp(coef):
    """Number of roots in the open RHP by the Routh array (exact; None if a first-column zero occurs)."""
    c = [Fraction(x) for x in coef]
    while c and c[0] == 0:
        c.pop(0)
    if c[0] < 0:
        c = [-x for x in c]
    rows = [c[0::2], c[1::2]]
    n = len(c) - 1
    while len(rows) < n + 1:
        a, b = rows[-2], rows[-1]
        b = b + [Fraction(0)] * (len(a) - len(b))
        if b[0] == 0:
            return None
        new = [(b[0] * a[i + 1] - a[0] * b[i + 1]) / b[0] for i in range(len(a) - 1)]
        rows.append(new if new else [Fraction(0)])
    first = [r[0] for r in rows]
    if any(x == 0 for x in first):
        return None
    return sum(1 for x, y in zip(first, first[1:]) if (x > 0) != (y > 0))


def _hp_roots(coef, guesses, digits=60, iters=300):
    """Roots of an exact polynomial, Newton-refined in `digits`-digit complex arithmetic."""
    with localcontext() as ctx:
        ctx.prec = digits
        c = [Decimal(x.numerator) / Decimal(x.denominator) for x in coef]
        deg = len(c) - 1
        dc = [c[i] * (deg - i) for i in range(deg)]
        out = []
        for g in guesses:
            zr, zi = Decimal(float(g.real)), Decimal(float(g.imag))
            for _ in range(iters):
                pr, pi_, qr, qi = Decimal(0), Decimal(0), Decimal(0), Decimal(0)
                for a in c:
                    pr, pi_ = pr * zr - pi_ * zi + a, pr * zi + pi_ * zr
                for a in dc:
                    qr, qi = qr * zr - qi * zi + a, qr * zi + qi * zr
                den = qr * qr + qi * qi
                sr, si = (pr * qr + pi_ * qi) / den, (pi_ * qr - pr * qi) / den
                zr, zi = zr - sr, zi - si
                if sr * sr + si * si <= (zr * zr + zi * zi + 1) * Decimal(10) ** (-2 * digits + 10):
                    break
            out.append(complex(float(zr), float(zi)))
    return np.array(out)


def _match_rel(got, ref):
    """Largest relative distance after matching each computed pole to a distinct reference pole."""
    ref = list(ref)
    worst = 0.0
    for z in got:
        j = int(np.argmin([abs(z - r) for r in ref]))
        worst = max(worst, abs(z - ref[j]) / abs(ref[j]))
        ref.pop(j)
    return worst


def _G_fjr():
    return control.tf(control.zpk([-69.3, -36.63], [-1861, -577.2], 2889567.08))


# ----------------------------------------------------------------------------- specs between design frequencies
def test_resonance_between_design_frequencies_is_caught():
    # L = 9/(s (s + 0.3)): T = w_n^2/(s^2 + 2 zeta w_n s + w_n^2), w_n = 3, zeta = 0.05
    plant = qft.UncertainPlant.from_expression("1/s", {})
    G = control.tf([9.0], [1.0, 0.3])
    design = [1.0, 10.0]
    ts = qft.TemplateSet.from_plant(plant, design)
    spec = qft.RobustStability(1.2)
    # the bounds' view: met at both design frequencies
    Gd = np.array([G(1j * w) for w in design])
    direct = spec.margin_db(design, Gd[:, None] * ts.values, ts.values, Gd)
    assert np.all(direct < 0)

    v = verify(ts, [spec], G)
    c = v.specs[0]
    zeta, wn = 0.05, 3.0
    peak_db = 20 * np.log10(1 / (2 * zeta * np.sqrt(1 - zeta**2)) / 1.2)
    w_peak = wn * np.sqrt(1 - 2 * zeta**2)
    assert max(c.design_margins_db.values()) < 0
    assert not v.feasible and not v.success and v.stable is True
    assert c.worst_margin_db == pytest.approx(peak_db, abs=1e-3)
    assert c.at_omega == pytest.approx(w_peak, rel=1e-3)
    # |T| > 1.2 exactly between the roots of x^2 - 17.91 x + 24.75 = 0 (x = omega^2)
    x1, x2 = np.sort(np.roots([1, -(18 - 0.09), 81 - 81 / 1.44]))
    frac = np.log(np.sqrt(x2 / x1)) / np.log(v.omega[-1] / v.omega[0])
    assert c.violated_fraction == pytest.approx(frac, abs=3e-3)
    assert "robust_stability is violated" in v.message and "2.99" in v.message


def test_default_grid_follows_the_scales_of_the_loop():
    # scales: the design band [0.5, 30], the plant pole 1, the closed-loop pole 2: dense (200 a decade) from a
    # decade below to a decade above them, sparse out to four decades beyond
    plant = qft.UncertainPlant.from_expression("1/(s+1)", {})
    v = verify(plant, [qft.Sensitivity(2.0)], 1.0, design_omega=[0.5, 2.0, 30.0])
    assert v.omega[0] == pytest.approx(0.5e-4) and v.omega[-1] == pytest.approx(30.0e4)
    dense = v.omega[(v.omega >= 0.05) & (v.omega <= 300.0)]
    assert np.max(np.diff(np.log10(dense))) <= 1 / 200 + 1e-9
    sparse = v.omega[v.omega > 300.0]
    assert np.max(np.diff(np.log10(sparse))) <= 1 / 20 + 1e-9
    assert np.all(np.isin([0.5, 2.0, 30.0], v.omega))
    assert np.all(np.diff(v.omega) > 0)
    assert v.coverage.limits == "exact" and v.specs[0].limits_db == {"0": pytest.approx(-12.0412, abs=1e-3),  # |S(0)| = 1/2 of 2
                                                                     "inf": pytest.approx(-6.0206, abs=1e-3)}


def test_grid_reaches_a_crossover_far_above_the_design_band():
    # L = 1e6 / (s (s + 1)): crossover near 1e3 rad/s, three decades above the design band
    plant = qft.UncertainPlant.from_expression("1/(s*(s+1))", {})
    v = verify(plant, [qft.RobustStability(1.2)], 1e6, design_omega=[0.1, 1.0])
    assert v.omega[-1] > 1e5 and not v.feasible
    assert v.specs[0].at_omega == pytest.approx(1e3, rel=0.05)


def test_explicit_grid_is_used_as_given():
    plant = qft.UncertainPlant.from_expression("1/(s+1)", {})
    w = np.logspace(-1, 1, 7)
    v = verify(plant, [qft.Sensitivity(2.0)], 1.0, omega=w)
    np.testing.assert_allclose(v.omega, w)


# ----------------------------------------------------------------------------- unstable loops that look fine
def test_unstable_plant_with_fine_margins_is_caught():
    # P = k/(s - 1), G = 1: closed-loop pole at 1 - k.  For k = 0.5 it is unstable although
    # |T| = 0.5/|j w - 0.5| <= 1 everywhere; k = 4, 6 are stable.
    plant = qft.UncertainPlant.from_expression("k/(s-1)", {"k": (0.5, 6)}, {"k": 4})
    ts = qft.TemplateSet.from_plant(plant, [1.0, 10.0], sampling="list", points=[{"k": 0.5}, {"k": 4}, {"k": 6}])
    spec = qft.RobustStability(1.5, omega=[1.0, 10.0])
    v = verify(ts, [spec], 1.0)
    assert v.feasible and v.specs[0].worst_margin_db < 0
    k = ts.parameters[:, 0]
    bad = int(np.flatnonzero(k == 0.5)[0])
    assert v.stable is False and not v.success
    assert v.unstable_plants == (bad,)
    assert v.max_real_pole[bad] == pytest.approx(0.5, rel=1e-12)
    for j in range(ts.n_plants):
        ref = control.feedback(ts.models.tf(j), 1).poles()
        assert _match_rel(v.closed_loop_poles[j], ref) < 1e-12
    assert "unstable for 1 of 3 plants" in v.message and f"plant {bad}" in v.message


def test_non_minimum_phase_loop_unstable_and_violated_between_design_frequencies():
    # P = (2 - s)/(s (s + 1)), G = 2: s^2 - s + 4 = 0, poles 0.5 +- 1.94j.
    plant = qft.UncertainPlant.from_expression("(2-s)/(s*(s+1))", {})
    ts = qft.TemplateSet.from_plant(plant, [0.1, 10.0])
    v = verify(ts, [qft.RobustStability(1.2)], 2.0, nyquist=True)
    assert max(v.specs[0].design_margins_db.values()) < 0      # fine at the design frequencies
    assert not v.feasible and v.stable is False
    assert v.unstable_plants == (0,)
    np.testing.assert_allclose(np.sort_complex(v.closed_loop_poles[0]), np.sort_complex(np.roots([1, -1, 4])),
                               rtol=1e-12)
    assert v.nyquist_rhp[0] == 2 and v.nyquist_disagreements == ()


# ----------------------------------------------------------------------------- agreement with references
def test_stability_agrees_with_python_control_and_routh():
    rng = np.random.default_rng(20240607)
    w = np.array([0.1, 1.0, 10.0])
    n_checked = n_routh = 0
    verdicts = set()
    for _ in range(25):
        npl = 4
        deg = int(rng.integers(1, 5))
        den = np.concatenate([np.ones((npl, 1)), rng.normal(size=(npl, deg)) * rng.choice([0.3, 1, 3], (npl, 1))], 1)
        num = rng.normal(size=(npl, int(rng.integers(1, deg + 1))))
        models = RationalModels(num, den, np.zeros(npl))
        ts = qft.TemplateSet.from_frd(w, models.freqresp(w, check_finite=False), models=models)
        cd = int(rng.integers(0, 3))
        ng, dg = rng.normal(size=cd + 1), np.concatenate([[1.0], np.abs(rng.normal(size=cd)) + 0.1])
        G = control.tf(ng, dg)
        v = verify(ts, [], G, nyquist=True)
        for j in range(npl):
            P = models.tf(j)
            ref_poles = control.feedback(G * P, 1).poles()
            if np.min(np.abs(ref_poles.real)) < 1e-6:
                continue  # too close to the axis for a float reference
            rhp_ref = int(np.sum(ref_poles.real > 0))
            routh = _routh_rhp(_exact_char_poly(ng, dg, P.num[0][0], P.den[0][0]))
            assert routh is None or routh == rhp_ref
            n_routh += routh is not None
            got = v.closed_loop_poles[j]
            assert int(np.sum(got.real > 0)) == rhp_ref
            assert _match_rel(got, ref_poles) < 1e-7
            assert (j in v.unstable_plants) == (rhp_ref > 0)
            assert v.nyquist_rhp[j] == rhp_ref
            verdicts.add(rhp_ref > 0)
            n_checked += 1
        assert v.nyquist_disagreements == ()
    assert n_checked > 80 and n_routh > 0.9 * n_checked and verdicts == {True, False}


@pytest.mark.parametrize("expr, G, params, nominal", [
    ("k/(s**2*(s+1))", control.tf([1, 0.1], [1, 10]), {"k": (0.5, 20)}, None),       # double integrator
    ("(s**2+1)/(s*(s**2+4))", 2.0, {}, None),                                        # poles/zeros on the axis
    ("(s**2+1)/(s*(s**2+4))", -2.0, {}, None),
    ("k*(s-2)/(s*(s-1))", control.tf([-1, -1], [0.1, 1]), {"k": (0.1, 20)}, None),   # unstable and NMP
    ("k/(s*(s-1))", control.tf([5, 1], [0.1, 1]), {"k": (0.1, 20)}, None),
])
def test_nyquist_count_matches_eigenvalues(expr, G, params, nominal):
    plant = qft.UncertainPlant.from_expression(expr, params, nominal)
    v = verify(plant, [], G, design_omega=[0.1, 1, 10], plants={"points": 7}, nyquist=True)
    samples = plant.sample("grid", points=7)
    for j in range(v.n_plants):
        ref = control.feedback(G * samples.models.tf(j), 1).poles()
        rhp = int(np.sum(ref.real > 0))
        assert int(np.sum(v.closed_loop_poles[j].real > 0)) == rhp
        assert v.nyquist_rhp[j] == rhp
    assert v.nyquist_disagreements == ()


def test_hidden_mode_of_a_cancellation_makes_the_loop_unstable():
    # G = s/(s+1) cancels the integrator of P = 1/(s (s+1)): T looks fine, the loop is not internally stable
    plant = qft.UncertainPlant.from_expression("1/(s*(s+1))", {})
    v = verify(plant, [qft.RobustStability(2.0)], control.tf([1, 0], [1, 1]), design_omega=[0.1, 10], nyquist=True)
    assert v.stable is False and v.unstable_plants == (0,)
    assert abs(v.max_real_pole[0]) < 1e-12
    assert v.nyquist_rhp[0] == 1 and v.nyquist_disagreements == ()


def test_ill_posed_loop():
    plant = qft.UncertainPlant.from_expression("-(s+1)/(s+2)", {})
    v = verify(plant, [], 1.0, design_omega=[1.0])
    assert v.stable is False and v.ill_posed_plants == (0,) and v.unstable_plants == (0,)
    assert "ill-posed" in v.message
    with pytest.raises(InputError, match="ill-posed"):
        closed_loop_poles(control.tf([-1, -1], [1, 2]), 1.0)


# ----------------------------------------------------------------------------- delays
def _exact_delay_root(z, tau, a, k):
    """Newton on (s - a) + k exp(-s tau) = 0 (loop k exp(-s tau)/(s - a)) from z."""
    for _ in range(100):
        z = z - ((z - a) + k * np.exp(-z * tau)) / (1 - k * tau * np.exp(-z * tau))
    return z


@pytest.mark.parametrize("a, k, tau_margin", [
    (0.0, 1.0, np.pi / 2),                            # e^{-s tau}/s: delay margin pi/2
    (1.0, 2.0, (np.pi / 3) / np.sqrt(3.0)),            # 2 e^{-s tau}/(s - 1): |L| = 1 at sqrt(3), PM = 60 deg
])
@pytest.mark.parametrize("factor", [0.95, 1.05])
def test_delay_pade_and_nyquist_agree_near_the_delay_margin(a, k, tau_margin, factor):
    tau = factor * tau_margin
    plant = qft.UncertainPlant.from_expression(f"exp(-tau*s)/(s-{a})", {"tau": tau})
    v = verify(plant, [], k, design_omega=[0.1, 1, 10])
    expect_stable = factor < 1
    assert v.stable is expect_stable
    assert v.delay_plants == (0,) and v.pade_order is not None and v.pade_order >= 2
    assert v.nyquist_rhp[0] == (0 if expect_stable else 2)
    assert v.nyquist_disagreements == ()
    # the rightmost Padé pole approximates the rightmost root of the quasi-polynomial
    p = v.closed_loop_poles[0]
    z0 = p[np.argmax(p.real)]
    z = _exact_delay_root(z0, tau, a, k)
    assert abs(z0 - z) < 1e-4 * abs(z)
    assert (z.real < 0) == expect_stable


def test_uncertain_delay_family_names_the_unstable_plants():
    plant = qft.UncertainPlant.from_expression("exp(-tau*s)/s", {"tau": (1.3, 1.8)}, {"tau": 1.4})
    v = verify(plant, [], 1.0, design_omega=[0.1, 1, 10], plants={"points": 11})
    tau = plant.sample("grid", points=11).values[:, 0]
    assert set(v.unstable_plants) == set(np.flatnonzero(tau > np.pi / 2).tolist())
    assert v.nyquist_disagreements == () and v.unproven_plants == ()


def test_pade_coefficients_match_python_control():
    for n in (1, 3, 6):
        num, den = pade_coefficients(0.7, n)
        rn, rd = control.pade(0.7, n)
        np.testing.assert_allclose(num / den[-1], np.asarray(rn) / rd[-1], rtol=1e-12)
        np.testing.assert_allclose(den / den[-1], np.asarray(rd) / rd[-1], rtol=1e-12)


def test_explicit_pade_order_is_used():
    plant = qft.UncertainPlant.from_expression("exp(-0.2*s)/(s+1)", {})
    v = verify(plant, [], 2.0, design_omega=[1.0], pade_order=7)
    assert v.pade_order == 7 and v.closed_loop_poles[0].size == 8 and v.stable is True


# ----------------------------------------------------------------------------- QFT Toolbox Example 2
def test_example2_design_on_dense_grid():
    """G = 30(s/5+1)/(s/300+1) for k a/(s(s+a)), k, a in [1, 10]: the design-frequency check passes, the dense one does not.

    Finding: the closed loops are all stable and the tracking spread holds,
    but RobustStability(1.2) is violated (a) between the design frequencies
    1 and 15 rad/s for the nominal plant (0.27 dB at 4.25 rad/s) and (b) above
    the last design frequency, 1.84 dB at ~367 rad/s for k = a = 10.
    """
    plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    G = control.tf([30 / 5, 30], [1 / 300, 1])
    lo = control.tf([120], [1, 17, 82, 120])
    up = control.tf([0.6584, 19.752], [1, 4, 19.752])
    specs = [qft.RobustStability(1.2), qft.RobustStability(1.2, omega=EX2_OMEGA),
             qft.Tracking(lo, up, omega=[0.1, 0.5, 1, 15])]
    v = verify(plant, specs, G, design_omega=EX2_OMEGA, plants={"method": "grid", "points": 20})
    assert v.n_plants == 400 and v.stable is True and v.unstable_plants == ()
    assert np.nanmax(v.max_real_pole) < -1.0
    for c in v.specs:                                   # the team's design-frequency check
        assert max(c.design_margins_db.values()) < 0
    rs_all, rs_band, track = v.specs
    assert track.worst_margin_db < 0
    samples = plant.sample("grid", points=20)
    params = dict(zip(samples.names, samples.values[rs_all.at_plant]))
    assert params == {"k": 10.0, "a": 10.0}
    assert rs_all.worst_margin_db == pytest.approx(1.842, abs=2e-3)
    assert rs_all.at_omega == pytest.approx(367.3, rel=2e-3)
    assert rs_band.at_plant == samples.nominal_index
    assert rs_band.worst_margin_db == pytest.approx(0.273, abs=2e-3)
    assert rs_band.at_omega == pytest.approx(4.25, rel=5e-3)
    assert not v.feasible and not v.success
    # independent brute force for the two worst plants
    s = control.tf("s")
    for (k, a), (w_lo, w_hi), m_ref, w_ref in [((10, 10), (100, 1000), rs_all.worst_margin_db, rs_all.at_omega),
                                               ((1, 1), (1, 15), rs_band.worst_margin_db, rs_band.at_omega)]:
        w = np.logspace(np.log10(w_lo), np.log10(w_hi), 200001)
        L = (G * k * a / (s * (s + a)))(1j * w)
        m = 20 * np.log10(np.abs(L / (1 + L)) / 1.2)
        assert m.max() == pytest.approx(m_ref, abs=1e-6)
        assert w[np.argmax(m)] == pytest.approx(w_ref, rel=1e-3)
    gm, pm, wc = v.nominal_margins
    ref = control.stability_margins(G * 1 / (s * (s + 1)))
    assert pm == pytest.approx(ref[1], abs=1e-6) and wc == pytest.approx(ref[4], rel=1e-9) and gm == np.inf


# ----------------------------------------------------------------------------- design-frequency margins
def test_design_margins_equal_direct_margin_db():
    plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    ts = qft.TemplateSet.from_plant(plant, EX2_OMEGA, points=6)
    G = control.tf([30 / 5, 30], [1 / 300, 1])
    F = control.tf([1], [1 / 2, 1])
    lo = control.tf([120], [1, 17, 82, 120])
    up = control.tf([0.6584, 19.752], [1, 4, 19.752])
    specs = [qft.RobustStability(1.2), qft.Sensitivity(2.0, omega=[0.5, 1, 15]), qft.InputDisturbance(0.1, omega=[1, 15]),
             qft.ControlEffort(50.0), qft.Tracking(lo, up, omega=[0.1, 0.5, 1, 15])]
    w = np.asarray(EX2_OMEGA)
    Gw = np.array([G(1j * x) for x in w])
    Fw = np.array([F(1j * x) for x in w])
    L = Gw[:, None] * ts.values
    for pf in (None, F):
        v = verify(ts, specs, G, prefilter=pf)
        for spec, c in zip(specs, v.specs):
            ap = spec.applies(w)
            fw = Fw[ap] if (pf is not None and isinstance(spec, qft.Tracking)) else None
            ref = spec.margin_db(w[ap], L[ap], ts.values[ap], Gw[ap], fw).max(axis=1)
            assert sorted(c.design_margins_db) == pytest.approx(w[ap].tolist())
            np.testing.assert_allclose([c.design_margins_db[x] for x in w[ap]], ref, rtol=1e-12, atol=1e-12)
            # the dense-grid worst is at least the worst at the design frequencies
            assert c.worst_margin_db >= ref.max() - 1e-12


def test_tracking_with_prefilter_checks_absolute_tolerances():
    plant = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
    lo, up = control.tf([0.5], [1, 1]), control.tf([2], [0.1, 1])
    spec = qft.Tracking(lo, up, omega=[0.1, 1, 10])
    F = control.tf([1], [0.1, 1])
    v = verify(plant, [spec], 10.0, prefilter=F)
    # independent: max over the band and plants of the absolute tolerance excess
    w = v.specs[0].omega
    k = plant.sample("grid", points=20).values[:, 0]
    T = np.abs(10 * k[None, :] / (1j * w[:, None] + 1 + 10 * k[None, :])) * np.abs(F(1j * w))[:, None]
    ref = np.maximum(20 * np.log10(T / np.abs(up(1j * w))[:, None]), 20 * np.log10(np.abs(lo(1j * w))[:, None] / T))
    assert v.specs[0].worst_margin_db == pytest.approx(ref.max(), abs=1e-9)
    assert v.success and v.prefilter_stable is True
    bad = verify(plant, [spec], 10.0, prefilter=control.tf([1], [1, -1]))
    assert bad.prefilter_stable is False and bad.stable is False and "prefilter is unstable" in bad.message


# ----------------------------------------------------------------------------- conditioning
@pytest.mark.parametrize("zeros, poles, gain, pnum, pden", [
    ([-69.3, -36.63], [-1861, -577.2], 2889567.08, [0.5], [1, 0, 4.9]),          # the FJR-like design
    ([-0.1, -0.2, -0.3, -0.4], [-1e3, -2e3, -3e3, -4e3, -5e3], 1e14, [1, 2], [1, 0.01, 1, 0, 0]),
])
def test_closed_loop_poles_match_high_precision_reference(zeros, poles, gain, pnum, pden):
    G = control.tf(control.zpk(zeros, poles, gain))
    ng, dg = G.num[0][0], G.den[0][0]
    char = _exact_char_poly(ng, dg, pnum, pden)
    ref = _hp_roots(char, np.roots([float(x) for x in char]), digits=80)
    got = closed_loop_poles(control.tf(pnum, pden), G)[0]
    assert got.size == len(char) - 1
    assert _match_rel(got, ref) < 1e-8
    plant = qft.UncertainPlant.from_transfer_function(control.tf(pnum, pden))
    v = verify(plant, [], G, design_omega=[1.0, 100.0])
    assert v.stable is True and _match_rel(v.closed_loop_poles[0], ref) < 1e-8


def test_fjr_like_family_vectorized_groups():
    # plants of different state dimensions (a parameter multiplying s**3 vanishes at one end)
    plant = qft.UncertainPlant.from_expression("0.5/(c*s**3 + s**2 + 4.9)", {"c": (0.0, 1e-4)})
    v = verify(plant, [qft.RobustStability(3.0, omega=[1, 100])], _G_fjr(), plants={"points": 5})
    samples = plant.sample("grid", points=5)
    sizes = {p.size for p in v.closed_loop_poles}
    assert sizes == {4, 5}
    for j in range(v.n_plants):
        ref = control.feedback(_G_fjr() * samples.models.tf(j), 1).poles()
        assert _match_rel(v.closed_loop_poles[j], ref) < 1e-8
        assert (j in v.unstable_plants) == bool(np.any(ref.real > 0))


# ----------------------------------------------------------------------------- unmodeled plants, results
def test_frd_only_family_cannot_be_proven_stable():
    w = np.array([0.1, 1.0, 10.0])
    vals = 1 / (1j * w[:, None] + np.array([1.0, 2.0]))
    ts = qft.TemplateSet.from_frd(w, vals)
    v = verify(ts, [qft.RobustStability(1.2)], 1.0)
    assert v.feasible and v.stable is None and not v.success and not v.dense
    assert np.all(np.isnan(v.max_real_pole)) and "not proven" in v.message
    a = verify(ts, [qft.RobustStability(1.2)], 1.0, assume_stable=True)
    assert a.success and a.stable is None and a.stability_assumed and "assumed, not proven" in a.message
    with pytest.raises(InputError):
        verify(ts, [qft.RobustStability(1.2)], 1.0, omega=np.logspace(-1, 1, 50))


def test_response_function_family_is_checked_densely_but_not_proven_stable():
    def fn(w):
        return 1 / (1j * np.asarray(w)[:, None] + np.array([1.0, 2.0]))

    w = np.array([0.1, 1.0, 10.0])
    ts = qft.TemplateSet(omega=w, values=fn(w), response_fn=fn)
    v = verify(ts, [qft.RobustStability(1.2)], 1.0)
    assert v.dense and v.omega.size >= 1000 and v.stable is None and not v.success


def test_result_exports():
    plant = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
    v = verify(plant, [qft.RobustStability(1.3), qft.Sensitivity(1.5, omega=[0.1, 1])], control.tf([0.5], [1]),
               design_omega=[0.1, 1, 10])
    assert isinstance(v, Verification) and isinstance(v.nominal_margins, NominalMargins)
    d = v.to_dict()
    json.dumps(d, allow_nan=False)
    for key in ("feasible", "stable", "worst_margin_db", "specs", "success", "unstable_plants", "message"):
        assert key in d
    for row in d["specs"]:
        assert {"kind", "worst_margin_db", "at_omega"} <= set(row)
    assert d["worst_margin_db"] == pytest.approx(v.worst_margin_db)
    assert v.worst_margin_db == max(c.worst_margin_db for c in v.specs)
    text = v.summary()
    assert text.count("\n| robust_stability") == 2 and "| 0.1 | 1 | 10 |" in text
    assert v.message.startswith("Verified") and v.message.count(".") >= 1
    with pytest.raises(AttributeError):
        v.feasible = False
    from qftopt import plotting

    if not hasattr(plotting, "plot_verification"):
        with pytest.raises(NotImplementedError):
            v.plot()


def test_nominal_margins_match_python_control():
    s = control.tf("s")
    plant = qft.UncertainPlant.from_expression("4/((s+1)*(s+2)*(s+3))", {})
    G = control.tf([2.0, 1.0], [1.0, 0.0])
    v = verify(plant, [], G, design_omega=[0.1, 1, 10])
    gm, pm, wc = v.nominal_margins
    ref = control.stability_margins(G * 4 / ((s + 1) * (s + 2) * (s + 3)))
    assert gm == pytest.approx(20 * np.log10(ref[0]), abs=1e-6)
    assert pm == pytest.approx(ref[1], abs=1e-6)
    assert wc == pytest.approx(ref[4], rel=1e-9)


def test_bad_inputs():
    plant = qft.UncertainPlant.from_expression("1/(s+1)", {})
    with pytest.raises(InputError, match="improper"):
        verify(plant, [], control.tf([1, 0], [1]), design_omega=[1.0])
    with pytest.raises(InputError, match="continuous"):
        verify(plant, [], control.tf([1], [1, 0.5], 0.1), design_omega=[1.0])
    with pytest.raises(InputError, match="omega"):
        verify(plant, [qft.Sensitivity(2.0)], 1.0)
    with pytest.raises(InputError, match="sampling option"):
        verify(plant, [], 1.0, design_omega=[1.0], plants={"pts": 3})
    with pytest.raises(InputError):
        verify("not a plant", [], 1.0)
