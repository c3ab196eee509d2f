"""Nichols bounds: exactness against brute force, properties, kernels, errors."""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st, HealthCheck

import qftopt as qft
from qftopt.bounds import complement_flat, quadratic_forbidden_db, union_flat

from brute import brute_allowed, edge_distance

TL = control.tf([120], [1, 17, 82, 120])
TU = control.tf([0.6584, 19.752], [1, 4, 19.752])
EX2_OMEGA = [0.1, 0.5, 1.0, 15.0, 100.0]


@pytest.fixture(scope="module")
def ex2():
    plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    return qft.TemplateSet.from_plant(plant, EX2_OMEGA, points=10)


@pytest.fixture(scope="module")
def nmp_delay():
    plant = qft.UncertainPlant.from_expression(
        "k*(1-s/4)/(s*(s-a))*exp(-tau*s)", {"k": (1, 3), "a": (0.5, 2), "tau": (0.0, 0.1)},
        {"k": 2, "a": 1, "tau": 0.05})
    return qft.TemplateSet.from_plant(plant, [0.3, 1.0, 3.0, 10.0], sampling="edges", points=4)


def _brute_specs(specs, omega):
    out = []
    for s in specs:
        if not s.applies([omega])[0]:
            continue
        if isinstance(s, qft.Tracking):
            tl, tu = s.tolerances([omega])
            out.append(("tracking", (tl[0], tu[0])))
        else:
            out.append((s.kind, s.weight([omega])[0]))
    return out


def _check_against_brute(ts, specs, phases, mags, tol_db=0.05):
    bs = qft.compute_bounds(ts, specs, phases_deg=phases)
    worst = 0.0
    for fb in bs.bounds:
        i = ts.index_of(fb.omega)
        mask = brute_allowed(ts, _brute_specs(specs, fb.omega), i, phases, mags)
        worst = max(worst, edge_distance(fb, mask, mags))
    assert worst <= tol_db, f"largest brute-force deviation {worst:.4f} dB"
    return worst


def test_ex2_bounds_match_brute_force(ex2):
    specs = [qft.RobustStability(1.2), qft.Tracking(TL, TU, omega=[0.1, 0.5, 1, 15])]
    phases = np.linspace(-360, 0, 37)
    mags = np.arange(-60.0, 80.0, 0.02)
    _check_against_brute(ex2, specs, phases, mags)


@pytest.mark.slow
def test_ex2_bounds_match_brute_force_fine(ex2):
    specs = [qft.RobustStability(1.2), qft.Tracking(TL, TU, omega=[0.1, 0.5, 1, 15])]
    _check_against_brute(ex2, specs, np.linspace(-360, 0, 361), np.arange(-60.0, 80.0, 0.005), tol_db=0.01)


def test_every_closed_loop_kind_matches_brute_force(nmp_delay):
    W = control.tf([1, 0.5], [1, 5])  # frequency-dependent sensitivity weight
    specs = [qft.RobustStability(1.3), qft.Sensitivity(W), qft.InputDisturbance(0.8),
             qft.ControlEffort(20.0, omega=[3.0, 10.0]), qft.NoiseRejection(0.5, omega=[10.0])]
    phases = np.linspace(-360, 0, 37)
    mags = np.arange(-50.0, 50.0, 0.02)
    _check_against_brute(nmp_delay, specs, phases, mags)


def test_random_cloud_tracking_and_sensitivity_match_brute_force():
    rng = np.random.default_rng(7)
    w = np.array([0.5, 2.0, 8.0])
    s = 1j * w[:, None]
    k, a, b = rng.uniform(1, 10, 150), rng.uniform(1, 10, 150), rng.uniform(2, 20, 150)
    vals = k * a * b / (s * (s + a) * (s + b))
    ts = qft.TemplateSet.from_frd(w, np.concatenate([np.full((3, 1), 1.0) * (50 / (s * (s + 5) * (s + 10))), vals], 1))
    specs = [qft.Sensitivity(2.0), qft.Tracking(0.7, 1.1)]
    _check_against_brute(ts, specs, np.linspace(-360, 0, 25), np.arange(-40.0, 60.0, 0.02))


def test_tracking_bound_is_single_valued_low_frequency_ex2(ex2):
    # classic shape: at 0.1 rad/s the tracking bound is a lower bound near 57 dB
    bs = qft.compute_bounds(ex2, [qft.Tracking(TL, TU, omega=[0.1])])
    fb = bs.at(0.1)
    assert np.all(np.isfinite(fb.lo_db[:, 0])) and np.all(np.isinf(fb.hi_db[:, 0]))
    assert 55 < fb.lo_db[180, 0] < 60


def test_contains_agrees_with_intervals(ex2):
    specs = [qft.RobustStability(1.2), qft.Tracking(TL, TU, omega=[0.1, 0.5, 1, 15])]
    bs = qft.compute_bounds(ex2, specs)
    rng = np.random.default_rng(0)
    for fb in bs.bounds:
        j = rng.integers(0, fb.phases_deg.size, 200)
        m = rng.uniform(-40, 70, 200)
        inside = np.array([fb.allowed(np.full(fb.phases_deg.size, mm))[jj] for mm, jj in zip(m, j)])
        exact = bs.contains(fb.omega, fb.phases_deg[j], m)
        # disagreements only within 1e-6 dB of an edge
        for mm, jj, a, b in zip(m, j, inside, exact):
            if a != b:
                edges = np.concatenate([fb.lo_db[jj], fb.hi_db[jj]])
                assert np.nanmin(np.abs(edges - mm)) < 1e-6


# --------------------------------------------------------------------------- properties
points = st.lists(st.tuples(st.floats(-12, 12), st.floats(-60, 60)), min_size=1, max_size=25)


def _frd_from(pts):
    q = np.array([10 ** (m / 20) * np.exp(1j * np.radians(p)) for m, p in pts])
    vals = np.concatenate([[1.0 + 0j], q]) * (0.5 - 2j)
    return qft.TemplateSet.from_frd([2.0], vals[None, :])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(points, st.floats(1.05, 3.0), st.floats(0.0, 1.0))
def test_tighter_spec_never_enlarges_allowed_set(pts, M, frac):
    ts = _frd_from(pts)
    M_tight = 1.0 + (M - 1.0) * frac
    phases = np.linspace(-360, 0, 25)
    mags = np.linspace(-40, 40, 801)
    loose = qft.compute_bounds(ts, [qft.RobustStability(M)], phases_deg=phases).bounds[0]
    tight = qft.compute_bounds(ts, [qft.RobustStability(M_tight)], phases_deg=phases).bounds[0]
    grid = np.broadcast_to(mags, (phases.size, mags.size))
    a_l, a_t = loose.allowed(grid), tight.allowed(grid)
    assert not np.any(a_t & ~a_l)
    # tracking: a narrower tolerance never enlarges the set
    lo = qft.compute_bounds(ts, [qft.Tracking(1.0, 1.5)], phases_deg=phases,
                            raise_on_infeasible=False).bounds[0].allowed(grid)
    hi = qft.compute_bounds(ts, [qft.Tracking(1.0, 1.0 + 0.5 * frac)], phases_deg=phases,
                            raise_on_infeasible=False).bounds[0].allowed(grid)
    assert not np.any(hi & ~lo)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(points, st.floats(1.05, 2.5), st.floats(0.3, 3.0), st.integers(0, 2 ** 31 - 1))
def test_loop_inside_allowed_set_meets_every_spec(pts, M, ws, seed):
    ts = _frd_from(pts)
    specs = [qft.RobustStability(M), qft.Sensitivity(max(ws, 1.01)), qft.Tracking(1.0, 1.0 + ws)]
    bs = qft.compute_bounds(ts, specs, phases_deg=np.linspace(-360, 0, 37), raise_on_infeasible=False)
    fb = bs.bounds[0]
    rng = np.random.default_rng(seed)
    # sample magnitudes strictly inside the allowed intervals
    r, c = np.nonzero(~np.isnan(fb.lo_db))
    if r.size == 0:
        return
    lo = np.maximum(fb.lo_db[r, c], -80.0)
    hi = np.minimum(fb.hi_db[r, c], 80.0)
    ok = hi - lo > 2e-6
    r, lo, hi = r[ok], lo[ok], hi[ok]
    u = rng.uniform(size=r.size)
    m = lo + 1e-6 + u * (hi - lo - 2e-6)
    L0 = 10 ** (m / 20) * np.exp(1j * np.radians(fb.phases_deg[r]))
    L = L0[:, None] * ts.relative[0][None, :]
    P = np.broadcast_to(ts.values[0], L.shape)
    G = (L0 / ts.nominal[0])[:, None]
    om = np.full(r.size, 2.0)
    for spec in specs:
        marg = spec.margin_db(om, L, P, G)
        assert np.all(marg <= 1e-6), spec.kind


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(points)
def test_reduced_template_gives_the_same_bounds_random_clouds(pts):
    ts = _frd_from(pts)
    specs = [qft.RobustStability(1.2), qft.Tracking(1.0, 1.4)]
    phases = np.linspace(-360, 0, 73)
    full = qft.compute_bounds(ts, specs, phases_deg=phases).bounds[0]
    red = qft.compute_bounds(ts.reduced(), specs, phases_deg=phases).bounds[0]
    mags = np.linspace(-60, 60, 4801)
    grid = np.broadcast_to(mags, (phases.size, mags.size))
    diff = full.allowed(grid) != red.allowed(grid)
    assert diff.sum(axis=1).max() * (mags[1] - mags[0]) <= 0.05


@pytest.mark.parametrize("case", ["ex2", "grid3", "random3"])
def test_reduced_template_gives_the_same_bounds(case, ex2):
    rng = np.random.default_rng(1)
    w = np.array([0.1, 0.5, 1, 2, 5, 15, 100.0])
    s = 1j * w[:, None]
    if case == "ex2":
        ts = ex2
        w = ts.omega
    elif case == "grid3":
        k, a, b = [x.ravel() for x in np.meshgrid(np.linspace(1, 10, 8), np.linspace(1, 10, 8), np.linspace(2, 20, 8))]
        ts = qft.TemplateSet.from_frd(w, k * a * b / (s * (s + a) * (s + b)))
    else:
        k, a, b = rng.uniform(1, 10, 400), rng.uniform(1, 10, 400), rng.uniform(2, 20, 400)
        ts = qft.TemplateSet.from_frd(w, k * a * b / (s * (s + a) * (s + b)))
    specs = [qft.RobustStability(1.2), qft.Sensitivity(2.0), qft.Tracking(TL, TU, omega=[x for x in w if x <= 15])]
    red = ts.reduced()
    assert red.active.sum() < ts.values.size
    assert np.all(red.active[:, ts.nominal_index])
    b_full = qft.compute_bounds(ts, specs)
    b_red = qft.compute_bounds(red, specs)
    mags = np.linspace(-80, 120, 8001)
    grid = np.broadcast_to(mags, (361, mags.size))
    for f1, f2 in zip(b_full.bounds, b_red.bounds):
        diff = f1.allowed(grid) != f2.allowed(grid)
        assert diff.sum(axis=1).max() * (mags[1] - mags[0]) <= 0.05, f1.omega


# --------------------------------------------------------------------------- kernels
@pytest.mark.parametrize("A,B,C", [(-1, 3, -2), (1, -3, 2), (1, 0, 1), (-1, 0, -1), (0, 2, -1), (0, -2, 1),
                                   (0, 0, 1), (0, 0, -1), (2, 1, -3), (-2, 1, 3), (1e-12, 1, -1)])
def test_quadratic_forbidden_matches_brute_force(A, B, C):
    iv = quadratic_forbidden_db(np.array(A, float), np.array(B, float), np.array(C, float))
    g_db = np.linspace(-100, 100, 200001)
    g = 10 ** (g_db / 20)
    forbidden = A * g * g + B * g + C > 0
    mine = np.zeros_like(forbidden)
    for lo, hi in iv:
        if lo < hi:
            mine |= (g_db > lo) & (g_db < hi)
    assert np.mean(mine != forbidden) < 1e-4


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2), st.floats(-10, 10), st.floats(0, 5)), min_size=0, max_size=15))
def test_union_and_complement_match_brute_force(ivs):
    x = np.linspace(-12, 17, 5801)
    row = np.array([r for r, _, _ in ivs], dtype=int)
    lo = np.array([a for _, a, _ in ivs], float)
    hi = np.array([a + d for _, a, d in ivs], float)
    r_, s_, e_ = union_flat(row, lo, hi)
    a_lo, a_hi = complement_flat(3, r_, s_, e_)
    for r in range(3):
        covered = np.zeros(x.size, bool)
        for a, b in zip(lo[row == r], hi[row == r]):
            covered |= (x > a) & (x < b)
        mine = np.zeros(x.size, bool)
        for a, b in zip(s_[r_ == r], e_[r_ == r]):
            mine |= (x > a) & (x < b)
        assert np.mean(mine != covered) < 2e-3
        # components are disjoint and sorted
        ss, ee = s_[r_ == r], e_[r_ == r]
        assert np.all(ss[1:] > ee[:-1])
        allowed = np.zeros(x.size, bool)
        for a, b in zip(a_lo[r], a_hi[r]):
            if not np.isnan(a):
                allowed |= (x >= a) & (x <= b)
        assert np.mean(allowed == covered) < 2e-3


# --------------------------------------------------------------------------- errors
def test_infeasible_combination_names_frequency_and_specs(ex2):
    specs = [qft.Sensitivity(0.05, omega=[15.0]), qft.ControlEffort(1e-3, omega=[15.0])]
    with pytest.raises(qft.InfeasibleSpecError) as err:
        qft.compute_bounds(ex2, specs)
    msg = str(err.value)
    assert "omega=15" in msg and "sensitivity" in msg and "control_effort" in msg
    assert err.value.omega == 15.0
    bs = err.value.result
    assert not bs.feasible and bs.infeasible[0][0] == 15.0
    bs2 = qft.compute_bounds(ex2, specs, raise_on_infeasible=False)
    assert not bs2.feasible


def test_spec_frequency_must_be_a_design_frequency(ex2):
    with pytest.raises(qft.SpecError, match="2 rad/s is not one of the design frequencies"):
        qft.compute_bounds(ex2, [qft.RobustStability(1.2, omega=[2.0])])


def test_bad_inputs(ex2):
    with pytest.raises(qft.SpecError):
        qft.compute_bounds(ex2, [])
    with pytest.raises(qft.InputError):
        qft.compute_bounds(ex2, [qft.RobustStability(1.2)], phases_deg=[np.nan])
    with pytest.raises(qft.InputError):
        qft.compute_bounds("not templates", [qft.RobustStability(1.2)])
