"""Verification in z (issue 19, points 3 and 4): a sampled family under a discrete controller.

The references never go through qftopt's sampled code: python-control's ``c2d`` for the ZOH
equivalents, ``numpy.roots`` of the characteristic polynomial formed with ``numpy.polymul`` for the
closed-loop poles in z, ``numpy.polyval`` at ``z = exp(j omega T)`` on dense grids of ``[0, pi/T]``
for the spec margins, the closed forms of the limits at ``z = 1`` and the direct evaluation at
``z = -1``, and ``qftopt.hybrid.hybrid_step`` (tested against ``control.forced_response`` in
tests/test_hybrid.py) between the samples.
"""
from __future__ import annotations

import functools
import json
import math

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.exceptions import InputError
from qftopt.verify import c2d_check, intersample
from qftopt.zoh import SampledModels

T = 0.01
EXPR, PARAMS, NOMINAL = "k*a/(s*(s+a))", {"k": (1.0, 3.0), "a": (2.0, 5.0)}, {"k": 1.0, "a": 2.0}
G_CONT = control.tf([1.0, 1.0], [0.1, 1.0])          # lead (s + 1)/(0.1 s + 1), verified in s below
SPECS = [qft.RobustStability(1.4), qft.Sensitivity(2.0)]
DOM = [0.1, 1.0, 10.0]


def _plant():
    return qft.UncertainPlant.from_expression(EXPR, PARAMS, NOMINAL)


@functools.lru_cache(maxsize=None)
def _c2d(k, a, dt=T):
    """(num, den) in z of the ZOH equivalent of k a / (s (s + a)), by python-control."""
    k, a = float(k), float(a)
    pd = control.c2d(control.tf([k * a], [1.0, a, 0.0]), dt, "zoh")
    return np.asarray(pd.num[0][0], float), np.asarray(pd.den[0][0], float)


def _coefs(g):
    return np.asarray(g.num[0][0], float), np.asarray(g.den[0][0], float)


def _max_abs_root(num_p, den_p, num_g, den_g):
    char = np.polyadd(np.polymul(den_g, den_p), np.polymul(num_g, num_p))
    return float(np.max(np.abs(np.roots(char))))


def _dense_omega(dt=T):
    nyq = math.pi / dt
    return np.unique(np.concatenate([np.geomspace(1e-3, nyq, 20000), nyq * (1 - np.geomspace(1e-9, 0.2, 400)),
                                     [nyq]]))


def _margins(spec, L, P, G, omega):
    """Independent spec margins (dB) for loop values L (n_omega, n_plants)."""
    if isinstance(spec, qft.RobustStability):
        f = np.abs(L / (1 + L))
    elif isinstance(spec, qft.Sensitivity):
        f = np.abs(1 / (1 + L))
    elif isinstance(spec, qft.InputDisturbance):
        f = np.abs(P / (1 + L))
    else:
        raise NotImplementedError
    b = spec.bound.value
    w = np.abs(b(1j * omega))[:, None] if hasattr(b, "num") else b
    return 20 * np.log10(f / w)


@pytest.fixture(scope="module")
def design():
    """The continuous design (verified in s), its Tustin discretization at T = 0.01 and its verification in z."""
    p = _plant()
    vc = qft.verify(p, SPECS, G_CONT, design_omega=DOM)
    assert vc.success
    sp = p.discretize(T)
    Gd = qft.discretize_controller(G_CONT, T, "tustin")
    v = qft.verify(sp, SPECS, Gd, design_omega=DOM)
    return p, sp, Gd, v


# ------------------------------------------------------------------ point 3: a discrete design, independently
def test_a_discrete_design_against_an_independent_numpy_computation(design):
    p, sp, Gd, v = design
    ng, dg = _coefs(Gd)
    assert v.success and v.stable and v.dt == T and v.feasible
    assert "sampling instants" in v.message and "T = 0.01 s" in v.message
    # closed-loop roots in z of a fine parameter grid (21 x 21), by numpy: all inside the unit circle
    K, A = np.meshgrid(np.linspace(1, 3, 21), np.linspace(2, 5, 21))
    mags = np.array([_max_abs_root(*_c2d(k, a), ng, dg) for k, a in zip(K.ravel(), A.ravel())])
    assert np.all(mags < 1) and mags.max() > 0.99           # slow integrating loop at T = 0.01
    # the verification's own closed-loop poles are the z roots: against numpy for 40 of its plants
    par = v.plant_parameters
    idx = np.linspace(0, v.n_plants - 1, 40).astype(int)
    ref = np.array([_max_abs_root(*_c2d(*par[j]), ng, dg) for j in idx])
    assert np.max(np.abs(v.max_pole_magnitude[idx] - ref)) < 1e-9
    assert np.max(np.abs(v.max_real_pole[idx] - (ref - 1))) < 1e-9
    for j in idx[:5]:
        char = np.polyadd(np.polymul(dg, _c2d(*par[j])[1]), np.polymul(ng, _c2d(*par[j])[0]))
        np.testing.assert_allclose(np.sort_complex(v.closed_loop_poles[j]), np.sort_complex(np.roots(char)),
                                   atol=1e-9)
    # every spec on a dense grid of [0, pi/T] for the 21 x 21 plants: the verification found the worst
    om = _dense_omega()
    z = np.exp(1j * om * T)
    P = np.stack([np.polyval(n, z) / np.polyval(d, z) for n, d in (_c2d(k, a) for k, a in zip(K.ravel(), A.ravel()))],
                 axis=1)
    L = (np.polyval(ng, z) / np.polyval(dg, z))[:, None] * P
    for spec, check in zip(SPECS, v.specs):
        dense = float(np.max(_margins(spec, L, P, None, om)))
        print(spec.kind, "dense", dense, "verified", check.worst_margin_db, "at", check.at_omega)
        assert check.band == (0.0, math.pi / T)
        assert dense <= check.worst_margin_db + 1e-9
        assert check.worst_margin_db <= dense + 0.02
    assert v.omega[-1] == math.pi / T and v.omega[0] > 0 and v.omega.size > 1000
    # dense near pi/T as near 0 (the grid is planned in nu = warp(omega))
    assert np.sum(v.omega > 0.999 * math.pi / T) >= 50


def test_the_result_says_what_it_certifies(design):
    p, sp, Gd, v = design
    text = v.summary()
    assert "This certifies the loop at the sampling instants (T = 0.01 s)" in text
    assert "no interval proof of zero exclusion for sampled plants" in text
    assert "roots in z" in text and "largest closed-loop |z|" in text
    assert v.coverage.dt == T and "sampling instants" in v.coverage.describe()
    assert v.box_stability.status == "sampled" and v.stability_coverage == "sampled"
    d = v.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["dt"] == T and d["coverage"]["dt"] == T and 0.99 < d["max_pole_magnitude"] < 1
    assert "dt=0.01" in repr(v)


def test_a_template_set_of_sampled_models_is_a_sampled_family(design):
    """TemplateSet(omega, values, models=SampledModels) built from c2d: same margins and poles as the box."""
    p, sp, Gd, v = design
    pts = [(k, a) for k in (1.0, 2.0, 3.0) for a in (2.0, 3.5, 5.0)]
    rows = [_c2d(k, a) for k, a in pts]
    num = np.array([np.pad(n, (3 - n.size, 0)) for n, _ in rows])
    den = np.array([d for _, d in rows])
    models = SampledModels(num, den, T)
    ts = qft.TemplateSet(np.array(DOM), models.freqresp(DOM), 0, models=models)
    vs = qft.verify(ts, SPECS, Gd)
    vb = qft.verify(sp, SPECS, Gd, design_omega=DOM, plants={"method": "list", "points": [dict(k=k, a=a) for k, a in pts]},
                    search=False)
    assert vs.coverage.family == "sampled" and vs.dt == T and vs.success
    for a, b in zip(vs.specs, vb.specs):
        assert a.worst_margin_db == pytest.approx(b.worst_margin_db, abs=1e-9)
    assert np.nanmax(vs.max_pole_magnitude) == pytest.approx(np.nanmax(vb.max_pole_magnitude), abs=1e-12)
    # the templates built by qftopt on the sampled plant: a box family, verified like the plant
    tsp = qft.TemplateSet.from_plant(sp, DOM, sampling="grid", points=3)
    vt = qft.verify(tsp, SPECS, Gd)
    assert vt.coverage.family == "box" and vt.success and vt.n_plants == len(tsp.samples)


def test_a_discrete_prefilter_against_the_tracking_tolerances(design):
    """|Tl| <= |F_d T_k| <= |Tu| on the band [0.1, 5] rad/s, F_d the Tustin of 1/(0.5 s + 1): the verified
    margin against numpy on a dense band grid for a 15 x 15 parameter grid; an unstable prefilter fails."""
    p, sp, Gd, _ = design
    lo, up = control.tf([0.8], [1.0, 1.0]), control.tf([1.3], [0.2, 1.0])
    spec = qft.Tracking(lo, up, omega=[0.1, 0.5, 1.0, 5.0])
    Fd = qft.discretize_controller(control.tf([1.0], [0.5, 1.0]), T, "tustin")
    v = qft.verify(sp, [spec], Gd, prefilter=Fd, design_omega=DOM + [0.5, 5.0])
    assert v.prefilter_stable is True and v.stable
    om = np.unique(np.concatenate([np.geomspace(0.1, 5.0, 8000), [0.5, 1.0]]))
    z = np.exp(1j * om * T)
    ng, dg = _coefs(Gd)
    nf, df = _coefs(Fd)
    K, A = np.meshgrid(np.linspace(1, 3, 15), np.linspace(2, 5, 15))
    P = np.stack([np.polyval(n, z) / np.polyval(d, z) for n, d in (_c2d(k, a) for k, a in zip(K.ravel(), A.ravel()))],
                 axis=1)
    L = (np.polyval(ng, z) / np.polyval(dg, z))[:, None] * P
    FT = np.abs((np.polyval(nf, z) / np.polyval(df, z))[:, None] * L / (1 + L))
    tl, tu = np.abs(lo(1j * om))[:, None], np.abs(up(1j * om))[:, None]
    dense = float(np.max(np.maximum(20 * np.log10(FT / tu), 20 * np.log10(tl / FT))))
    c = v.specs[0]
    print("tracking with prefilter: dense", dense, "verified", c.worst_margin_db, c.worst.describe())
    assert dense <= c.worst_margin_db + 1e-9 and c.worst_margin_db <= dense + 0.02
    bad = qft.verify(sp, [spec], Gd, prefilter=control.tf([0.1], [1.0, -1.1], T), design_omega=DOM + [0.5, 5.0],
                     search=False)
    assert bad.prefilter_stable is False and bad.stable is False and "the prefilter is unstable" in bad.message


# ------------------------------------------------------------------ the limits at z = 1 and z = -1
def test_the_limits_at_z_plus_and_minus_one_against_direct_evaluation():
    """Limits from the w' machinery against the closed forms at z = 1 and the value at z = -1, on 9 plants
    given by their c2d models (a TF weight is evaluated at the physical pi/T)."""
    pts = [(k, a) for k in (1.0, 2.0, 3.0) for a in (2.0, 3.5, 5.0)]
    rows = [_c2d(k, a) for k, a in pts]
    models = SampledModels(np.array([np.pad(n, (3 - n.size, 0)) for n, _ in rows]), np.array([d for _, d in rows]), T)
    ts = qft.TemplateSet(np.array(DOM), models.freqresp(DOM), 0, models=models)
    Gd = qft.discretize_controller(G_CONT, T, "zoh")
    ng, dg = _coefs(Gd)
    W = control.tf([1.0, 30.0], [1.0, 300.0]) * 20.0      # |W| from 2 (DC) to 20 (high frequency)
    specs = [qft.RobustStability(1.4), qft.Sensitivity(W), qft.InputDisturbance(control.tf([1.0], [0.01, 1.0]))]
    v = qft.verify(ts, specs, Gd)
    g1, gm1 = np.polyval(ng, 1.0) / np.polyval(dg, 1.0), np.polyval(ng, -1.0) / np.polyval(dg, -1.0)
    Pm1 = np.array([np.polyval(n, -1.0) / np.polyval(d, -1.0) for n, d in rows])
    Lm1 = gm1 * Pm1
    nyq = math.pi / T
    # z = 1: |T| -> 1 (integrator in the plant), |S| -> 0, |P/(1+L)| -> 1/|G(1)| (over a weight 1 at DC)
    assert v.specs[0].limits_db["0"] == pytest.approx(20 * math.log10(1 / 1.4), abs=1e-9)
    assert v.specs[1].limits_db["0"] == -math.inf
    assert v.specs[2].limits_db["0"] == pytest.approx(-20 * math.log10(abs(g1)), abs=1e-9)
    # z = -1: the values there (the weights at the physical pi/T)
    wS, wP = abs(complex(W(1j * nyq))), abs(complex(specs[2].bound.value(1j * nyq)))
    ref = [np.max(20 * np.log10(np.abs(Lm1 / (1 + Lm1)) / 1.4)), np.max(20 * np.log10(np.abs(1 / (1 + Lm1)) / wS)),
           np.max(20 * np.log10(np.abs(Pm1 / (1 + Lm1)) / wP))]
    for c, r in zip(v.specs, ref):
        print(c.kind, c.limits_db, r)
        assert c.limits_db["inf"] == pytest.approx(r, abs=1e-9)
    # ... and pi/T is a grid point where the same values are evaluated directly
    i = int(np.flatnonzero(v.specs[1].omega == nyq)[0])
    assert v.specs[1].margin_db[i] == pytest.approx(ref[1], abs=1e-9)


def test_a_pole_of_the_loop_at_z_minus_one_is_handled_by_its_limit():
    """A controller pole at z = -1 puts L -> inf at pi/T: the grid drops pi/T and the w' limit gives
    |T| -> 1, |S| -> 0 there, which direct evaluation just below pi/T approaches."""
    sp = _plant().discretize(T)
    Gd = qft.discretize_controller(G_CONT, T, "tustin") * control.tf([2.0, 0.0], [1.0, 1.0], T)
    v = qft.verify(sp, [qft.RobustStability(1.4), qft.Sensitivity(2.0)], Gd, design_omega=DOM,
                   plants={"method": "grid", "points": 3}, search=False)
    assert v.specs[0].limits_db["inf"] == pytest.approx(20 * math.log10(1 / 1.4), abs=1e-9)
    assert v.specs[1].limits_db["inf"] == -math.inf
    # at pi/T itself exp(j pi) = -1 + 1.2e-16 j: |L| ~ 1e16 there, the margin is the limit's
    nyq = math.pi / T
    assert v.omega[-1] == nyq and np.all(np.diff(v.omega) > 0)
    i = int(np.flatnonzero(v.specs[0].omega == nyq)[0])
    assert v.specs[0].margin_db[i] == pytest.approx(20 * math.log10(1 / 1.4), abs=1e-9)
    # direct: approaching pi/T, |T| of every plant tends to 1 (|L| grows as 1/(pi/T - omega))
    ng, dg = _coefs(Gd)
    err = []
    for eps in (1e-6, 1e-9, 1e-12):
        z = np.exp(1j * nyq * (1 - eps) * T)
        L = np.array([np.polyval(ng, z) / np.polyval(dg, z) * np.polyval(n, z) / np.polyval(d, z)
                      for n, d in (_c2d(k, a) for k in (1, 2, 3) for a in (2, 3.5, 5))])
        err.append(np.max(np.abs(20 * np.log10(np.abs(L / (1 + L)) / 1.4) - 20 * math.log10(1 / 1.4))))
    print("distance to the limit at 1e-6, 1e-9, 1e-12 below pi/T:", err)
    assert err[0] > err[1] > err[2] and err[2] < 1e-4


# ------------------------------------------------------------------ stability: an unstable loop, named
def test_an_unstable_closed_loop_is_detected_and_the_plant_named():
    sp = _plant().discretize(T)
    Gd = qft.discretize_controller(G_CONT, T, "tustin") * 40.0          # too much gain for the large k, a
    grid = {"method": "grid", "points": 5}
    v = qft.verify(sp, SPECS, Gd, design_omega=DOM, plants=grid)
    ng, dg = _coefs(Gd)
    ref = np.array([_max_abs_root(*_c2d(*row), ng, dg) for row in v.plant_parameters])
    unstable = set(np.flatnonzero(ref > 1).tolist())
    print(v.message, sorted(unstable), ref.round(4))
    assert 0 < len(unstable) < v.n_plants                      # the box is partly unstable
    assert v.stable is False and not v.success
    assert set(v.unstable_plants) == unstable
    np.testing.assert_allclose(v.max_pole_magnitude, ref, atol=1e-9)
    j = v.unstable_plants[0]
    k, a = v.plant_parameters[j]
    assert f"plant {j} (k = {k:.6g}, a = {a:.6g})" in v.message
    assert "largest closed-loop |z|" in v.message and "sampling instants" in v.message


def test_the_stability_verdicts_are_cross_checked_in_w():
    from qftopt.verify.discrete import sampled_loop, sampled_stability, w_image

    sp = _plant().discretize(T)
    ps = sp.sample("grid", points=7)
    for gain, stable in ((1.0, True), (40.0, None)):
        loop = sampled_loop(qft.discretize_controller(G_CONT, T, "tustin") * gain, None, T)
        st = sampled_stability(ps.models, w_image(ps.models), loop, (0.1, 10.0))
        # the w' image's continuous verdict (Re w < 0) agrees with |z| < 1 for every plant
        z_ok = st.magnitude < 1
        w_ok = np.array([s for s in st.w.status])
        assert np.array_equal(z_ok, w_ok) and not st.family.disagreements
        if stable:
            assert all(st.family.status)
        else:
            assert not all(st.family.status) and any(st.family.status)


# ------------------------------------------------------------------ the box: a violation between the grid plants
def test_a_violation_between_the_grid_plants_is_found_by_the_search():
    from traps import BETWEEN_PLANTS as trap

    sp = trap.plant().discretize(T)
    Gd = qft.discretize_controller(trap.controller_tf(), T, "tustin")
    grid = {"method": "grid", "points": 4}
    blind = qft.verify(sp, trap.qft_specs(), Gd, design_omega=trap.design_omega, plants=grid, search=False)
    v = qft.verify(sp, trap.qft_specs(), Gd, design_omega=trap.design_omega, plants=grid)
    w = v.specs[0].worst
    print(blind.worst_margin_db, w)
    assert blind.success and blind.worst_margin_db < -0.4          # 4 points an axis see nothing
    assert not v.success and w.source == "search" and w.plant == -1 and w.margin_db > 0.1
    assert 0.5 < w.parameters["wp"] < 20 and w.parameters["wp"] not in np.linspace(0.5, 20, 4)
    # independent: that plant's ZOH equivalent evaluated in state space, C (zI - Phi)^-1 Gamma with Phi,
    # Gamma from scipy's expm (the coefficient forms in z lose digits near z = 1 for this 4th-order plant at
    # omega T = 0.0099: measured 1.1e-7 relative for qftopt's pulse transfer function, 3.5e-7 for c2d's)
    from scipy.linalg import expm

    pr = w.parameters
    ss = control.tf2ss(control.tf(trap.num(**pr), trap.den(**pr)))
    n = ss.A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = ss.A * T, ss.B * T
    E = expm(M)
    z = np.exp(1j * w.omega * T)
    H = complex((ss.C @ np.linalg.solve(z * np.eye(n) - E[:n, :n], E[:n, n:]))[0, 0] + ss.D[0, 0])
    L = complex(Gd(z)) * H
    assert 20 * math.log10(abs(L / (1 + L)) / 1.21) == pytest.approx(w.margin_db, abs=1e-5)
    assert v.coverage.search_plants > 0 and "searched, not proven" in v.coverage.describe()


def test_an_unstable_plant_between_the_samples_is_found_by_the_boundary_search():
    """k/(s+1)^3 under a gain: the sampled loop is unstable for k above a threshold inside the box, between
    two grid plants; the zero search finds it and its closed-loop roots confirm it."""
    p = qft.UncertainPlant.from_expression("k/(s+1)**3", {"k": (1.0, 10.0)}, {"k": 1.0})
    sp = p.discretize(0.05)
    Gd = control.tf([0.9], [1.0], 0.05)
    # the threshold by bisection on numpy roots of the c2d loop
    def mag(k):
        n, d = (np.asarray(c, float) for c in (lambda pd: (pd.num[0][0], pd.den[0][0]))(
            control.c2d(control.tf([k], [1, 3, 3, 1]), 0.05, "zoh")))
        return _max_abs_root(n, d, np.array([0.9]), np.array([1.0]))
    lo, hi = 1.0, 10.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mag(mid) < 1 else (lo, mid)
    k_crit = 0.5 * (lo + hi)
    assert 1.0 * 0.9 < k_crit * 0.9 < 10 * 0.9 and mag(1.0) < 1 and mag(10.0) > 1
    # sampled so that every sampled plant is stable: k in {1, 1.5 ... } below the threshold only
    pts = [{"k": k} for k in np.linspace(1.0, 0.95 * k_crit, 4)]
    v = qft.verify(sp, [qft.RobustStability(20.0)], Gd, design_omega=[0.1, 1.0], plants={"method": "list",
                                                                                         "points": pts})
    print(k_crit, v.message)
    assert v.box_stability.status == "violated" and v.stable is False
    ce = v.box_stability.counterexample["k"]
    assert ce > k_crit and mag(ce) > 1
    assert abs(1 + v.box_stability.counterexample_max_real_pole - mag(ce)) < 1e-9
    assert v.box_stability.boundary["k"] == pytest.approx(k_crit, rel=1e-3)
    assert "largest closed-loop |z|" in v.message


# ------------------------------------------------------------------ bad input
def test_mixing_continuous_and_discrete_objects_is_refused():
    p = _plant()
    sp = p.discretize(T)
    Gd = qft.discretize_controller(G_CONT, T, "tustin")
    with pytest.raises(InputError, match=r"controller is continuous but the plant family is discrete \(dt = 0.01 s\)"):
        qft.verify(sp, SPECS, G_CONT, design_omega=DOM)
    with pytest.raises(InputError, match=r"controller is discrete \(dt = 0.01 s\) but the plant family is continuous"):
        qft.verify(p, SPECS, Gd, design_omega=DOM)
    with pytest.raises(InputError, match=r"prefilter is continuous but the plant family is discrete"):
        qft.verify(sp, SPECS, Gd, prefilter=control.tf([1.0], [1.0, 1.0]), design_omega=DOM)
    with pytest.raises(InputError, match=r"prefilter is discrete \(dt = 0.01 s\) but the plant family is continuous"):
        qft.verify(p, SPECS, G_CONT, prefilter=control.tf([0.5], [1.0, -0.5], T), design_omega=DOM)
    with pytest.raises(InputError, match=r"controller is discrete \(dt = 0.02 s\) but the plant family is discrete "
                                         r"\(dt = 0.01 s\)"):
        qft.verify(sp, SPECS, qft.discretize_controller(G_CONT, 0.02, "tustin"), design_omega=DOM)
    assert qft.verify(sp, SPECS, 0.5, design_omega=DOM).dt == T          # a number fits both


def test_frequencies_at_or_above_nyquist_are_refused():
    sp = _plant().discretize(T)
    Gd = qft.discretize_controller(G_CONT, T, "tustin")
    nyq = math.pi / T
    with pytest.raises(InputError, match=r"design frequency 400 rad/s is at or above the Nyquist frequency "
                                         r"pi/T = 314.159"):
        qft.verify(sp, SPECS, Gd, design_omega=[1.0, 400.0])
    with pytest.raises(InputError, match=r"spec 1 \(sensitivity\): its band reaches 314.159 rad/s"):
        qft.verify(sp, [SPECS[0], qft.Sensitivity(2.0, omega=[1.0, nyq])], Gd, design_omega=[1.0, 10.0])
    with pytest.raises(InputError, match=r"omega: 500 rad/s is above"):
        qft.verify(sp, SPECS, Gd, omega=[1.0, 500.0])
    with pytest.raises(InputError, match=r"controller is not causal"):
        qft.verify(sp, SPECS, control.tf([1.0, 0.0, 0.0], [1.0, 0.5], T), design_omega=DOM)


# ------------------------------------------------------------------ point 4: the c2d of a continuous design
def test_c2d_check_tustin_passes_where_zoh_fails():
    p = _plant()
    Tc = 0.06
    r = c2d_check(p, SPECS, G_CONT, Tc, design_omega=DOM)
    print(r.summary())
    assert [row.method for row in r.rows] == ["zoh", "tustin", "tustin_prewarp", "matched"]
    assert r.continuous.success and r.continuous.verification.dt is None
    assert r["tustin"].success and not r["zoh"].success
    assert r["zoh"].misses_by_db > 1.0 and r["tustin"].misses_by_db == 0
    assert r["tustin"].worst_margin_db < -0.5
    assert "tustin" in r.success and "zoh" not in r.success
    for row in r.rows:          # the check is qft.verify of discretize_controller on the sampled family
        Gd = qft.discretize_controller(G_CONT, Tc, row.method,
                                       **({"prewarp_omega": r.prewarp_omega} if row.method == "tustin_prewarp" else {}))
        np.testing.assert_allclose(_coefs(row.controller)[0], _coefs(Gd)[0], rtol=1e-12)
        assert row.k_nyquist == pytest.approx(abs(complex(Gd(-1.0))), rel=1e-12)
        if row.method in ("zoh", "tustin"):
            v = qft.verify(p.discretize(Tc), SPECS, Gd, design_omega=DOM)
            assert row.worst_margin_db == pytest.approx(v.worst_margin_db, abs=1e-12)
    # k at Nyquist: the Tustin lead keeps its high-frequency gain 10 at z = -1 (20 dB)
    assert r["tustin"].k_nyquist_db == pytest.approx(20.0, abs=1e-9)
    text = r.summary()
    assert "| zoh | NO |" in text and "| tustin | yes |" in text and "| continuous | yes |" in text
    json.dumps(r.to_dict(), allow_nan=False)
    assert qft.verify.c2d_check is c2d_check


def test_c2d_check_bad_input():
    p = _plant()
    with pytest.raises(InputError, match="unknown method 'euler'"):
        c2d_check(p, SPECS, G_CONT, 0.05, ("euler",), design_omega=DOM)
    with pytest.raises(InputError, match="continuous control.TransferFunction"):
        c2d_check(p, SPECS, qft.discretize_controller(G_CONT, 0.05), 0.05, design_omega=DOM)
    with pytest.raises(InputError, match=r"dt = 0.01 s but T = 0.05 s"):
        c2d_check(p.discretize(0.01), SPECS, G_CONT, 0.05, design_omega=DOM)


# ------------------------------------------------------------------ between the samples
def test_intersample_ripple_of_the_family(design):
    p, sp, Gd, _ = design
    from qftopt.hybrid import hybrid_step

    v = qft.verify(sp, SPECS, Gd, design_omega=DOM, intersample=True)
    c = v.intersample
    assert c is not None and c.status == "ok" and 5 <= c.n_plants <= 50
    assert {"k": 3.0, "a": 5.0} in c.parameters and {"k": 1.0, "a": 2.0} in c.parameters
    # independent: the worst plant's hybrid loop, simulated alone
    wp = c.worst_parameters
    r = hybrid_step(p.rational_models(wp), Gd, t_end=c.t_end, points_per_sample=c.points_per_sample)
    assert c.worst_ripple == pytest.approx(float(r.ripple[0]), rel=1e-9, abs=1e-15)
    assert c.worst_ripple < 1e-3                      # T = 0.01: a smooth response between samples
    print(c.describe(), f"{c.time_s:.3f} s")
    assert "between them: hybrid-loop step responses" in v.summary()
    json.dumps(v.to_dict(), allow_nan=False)


def test_intersample_ripple_of_a_slowly_sampled_light_mode():
    """100/(s^2 + s + 100) under an integral controller at T = 0.25: the mode rings between the samples
    (tests/test_hybrid.py and docs/discrete.md measure 0.248 with the same loop)."""
    p = qft.UncertainPlant.from_expression("100/(s**2 + s + 100)", {})
    c = intersample(p, control.tf([0.375, 0.0], [1.0, -1.0], 0.25), t_end=4.0, points_per_sample=40)
    print(c.describe())
    assert c.status == "ok" and c.n_plants == 1 and c.worst_ripple == pytest.approx(0.248, abs=1e-3)
    assert c.peak_excess >= 0 and np.all(c.peak >= c.peak_samples)
    with pytest.raises(InputError, match="continuous plants are not known"):
        m = SampledModels(np.array([[0.0, 0.5]]), np.array([[1.0, -0.5]]), 0.25)
        intersample(qft.TemplateSet(np.array([1.0]), m.freqresp([1.0]), models=m), control.tf([1], [1], 0.25))


def test_a_plant_given_in_z_against_closed_forms():
    """H(z) = k (1 - a)/(z - a) under G = 0.3 z/(z - 1): the closed-loop poles solve the quadratic
    z^2 - (1 + a - c) z + a = 0, c = 0.3 k (1 - a); |S| on a dense grid; no continuous plant to simulate."""
    sp = qft.SampledPlant.from_expression("k*(1-a)/(z-a)", {"k": (1.0, 2.0), "a": (0.5, 0.8)}, dt=0.1)
    G = control.tf([0.3, 0.0], [1.0, -1.0], 0.1)
    v = qft.verify(sp, [qft.Sensitivity(2.0)], G, design_omega=[0.1, 1.0, 10.0], intersample=True)
    k, a = v.plant_parameters.T
    c = 0.3 * k * (1 - a)
    b = 1 + a - c
    disc = np.sqrt((b ** 2 - 4 * a).astype(complex))
    ref = np.maximum(np.abs((b + disc) / 2), np.abs((b - disc) / 2))
    np.testing.assert_allclose(v.max_pole_magnitude, ref, atol=1e-12)
    assert v.stable and np.all(ref < 1)
    om = np.linspace(1e-3, math.pi / 0.1, 20001)
    z = np.exp(1j * om * 0.1)[:, None]
    Kg, Ag = np.meshgrid(np.linspace(1, 2, 21), np.linspace(0.5, 0.8, 21))
    L = 0.3 * z / (z - 1) * Kg.ravel() * (1 - Ag.ravel()) / (z - Ag.ravel())
    dense = float(np.max(20 * np.log10(np.abs(1 / (1 + L)) / 2.0)))
    print("plant in z: dense", dense, "verified", v.worst_margin_db)
    assert dense <= v.worst_margin_db + 1e-9 and v.worst_margin_db <= dense + 1e-3
    assert v.intersample is None and any("inter-sample check was not run" in n for n in v.notes)
