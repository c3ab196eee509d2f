"""The worst-case search between the sampled plants, and what the verification reports about it."""
from __future__ import annotations

import json

import numpy as np
import pytest

import qftopt as qft
from qftopt.verify.worst_case import SearchStart, search_box
from traps import BETWEEN_PLANTS


def test_search_finds_the_interior_violation_that_the_grid_misses():
    t = BETWEEN_PLANTS
    grid = {"method": "grid", "points": 4}
    blind = qft.verify(t.plant(), t.qft_specs(), t.controller_tf(), design_omega=t.design_omega, plants=grid,
                       search=False)
    v = qft.verify(t.plant(), t.qft_specs(), t.controller_tf(), design_omega=t.design_omega, plants=grid)
    ref = t.violations[0]
    assert blind.success and blind.worst_margin_db < -0.4         # 4 points an axis see nothing
    assert not v.success and v.specs[0].worst.source == "search" and v.specs[0].at_plant == -1
    assert v.specs[0].worst_margin_db == pytest.approx(ref.margin_db, abs=0.01)
    assert v.specs[0].at_omega == pytest.approx(ref.omega, rel=0.01)
    assert v.specs[0].worst.parameters["wp"] == pytest.approx(ref.params["wp"], rel=0.02)
    assert v.counterexamples and v.coverage.search_starts >= 1 and v.coverage.search_plants > 0


def test_search_box_maximizes_over_parameters_and_frequency():
    # |T| of k/(s^2 + 0.02 w s + w^2) with G = 1: the resonance peak ~ k / (2 zeta_cl w_cl^2); worst at k = 2
    p = qft.UncertainPlant.from_expression("k/(s**2 + 0.02*w*s + w**2)", {"k": (1, 2), "w": (1, 3)})
    g = lambda om: np.ones(np.shape(om), dtype=complex)               # noqa: E731
    out = search_box(p, qft.RobustStability(1.0), [SearchStart(np.array([1.8, 1.2]), 1.5)], g, None, (0.1, 10.0))
    k, w = out.theta[0]
    # brute force over a fine grid of the box and frequency
    K, W = np.meshgrid(np.linspace(1, 2, 101), np.linspace(1, 3, 201), indexing="ij")
    om = np.geomspace(0.5, 5, 20001)
    best = -np.inf
    for kk, ww in zip(K.ravel()[::7], W.ravel()[::7]):
        L = kk / (-om ** 2 + 0.02j * ww * om + ww ** 2)
        best = max(best, float(np.max(20 * np.log10(np.abs(L / (1 + L))))))
    assert out.margin_db[0] >= best - 0.01
    assert k == pytest.approx(2.0) and out.starts == 1 and len(out.visited) > 1


def test_tracking_spread_searches_both_plants():
    import control

    p = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    lo, up = control.tf([120], [1, 17, 82, 120]), control.tf([0.6584, 19.752], [1, 4, 19.752])
    spec = qft.Tracking(lo, up, omega=[0.1, 0.5, 1, 15])
    G = control.tf([30 / 5, 30], [1 / 300, 1])
    v = qft.verify(p, [spec], G, design_omega=[0.1, 0.5, 1, 15, 100], plants={"points": 3})
    w = v.specs[0].worst
    assert w.parameters is not None and w.parameters_low is not None
    # independent: the spread max_k t_k - min_k t_k at the reported frequency over a fine parameter grid is
    # at most what the verification reports (it found the extremes) and close to it
    K, A = np.meshgrid(np.linspace(1, 10, 61), np.linspace(1, 10, 61))
    s = 1j * v.specs[0].at_omega
    L = complex(G(s)) * K * A / (s * (s + A))
    t = 20 * np.log10(np.abs(L / (1 + L)))
    spread = t.max() - t.min() - spec.delta_db([v.specs[0].at_omega])[0]
    assert v.specs[0].worst_margin_db == pytest.approx(spread, abs=0.02)


def test_worst_cases_and_coverage_in_the_json():
    p = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)})
    import control

    v = qft.verify(p, [qft.RobustStability(1.2)], control.tf([30 / 5, 30], [1 / 300, 1]), design_omega=[0.1, 10])
    d = json.loads(json.dumps(v.to_dict(), allow_nan=False))
    assert d["worst_cases"][0]["kind"] == "robust_stability" and d["worst_cases"][0]["parameters"] is not None
    cov = d["coverage"]
    assert cov["family"] == "box" and cov["limits"] == "exact" and cov["n_edge_plants"] > 0
    assert cov["omega_range"][0] <= 1e-4 and cov["omega_range"][1] >= 1e5
    assert "worst-case search" in cov["text"]
    assert d["specs"][0]["band"] == [0.0, "inf"]
