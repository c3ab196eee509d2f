"""TrackingError: reference accuracy |1 - F T_k| at given frequencies (spec, bounds, synthesis)."""
from __future__ import annotations

import control
import numpy as np
import pytest

import qftopt as qft


def _plant():
    return qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 4), "a": (1, 3)}, nominal={"k": 2, "a": 2})


def test_margin_with_and_without_a_prefilter_against_the_definition():
    spec = qft.TrackingError(0.1, omega=[1.0, 2.0])
    w = np.array([1.0, 2.0])
    L = np.array([[2.0 + 1j, 3.0 - 0.5j], [0.5 - 1j, 0.7 + 0.2j]])
    F = np.array([1.1 + 0.1j, 0.9 - 0.2j])
    T = L / (1 + L)
    got = spec.margin_db(w, L, prefilter=F)
    np.testing.assert_allclose(got, 20 * np.log10(np.abs(1 - F[:, None] * T) / 0.1), rtol=1e-12)
    ref = T[:, 0]
    np.testing.assert_allclose(spec.margin_db(w, L, reference=ref), 20 * np.log10(np.abs(T / ref[:, None] - 1) / 0.1),
                               rtol=1e-12)
    with pytest.raises(qft.SpecError, match="reference"):
        spec.margin_db(w, L)
    with pytest.raises(qft.SpecError, match="frequencies"):
        qft.TrackingError(0.1)


def test_bounds_match_a_brute_force_grid_of_nominal_loops():
    ts = qft.TemplateSet.from_plant(_plant(), [1.0], points=5)
    spec = qft.TrackingError(0.2, omega=[1.0])
    bounds = qft.compute_bounds(ts, [spec], raise_on_infeasible=False)
    fb = bounds.bounds[0]
    phases = fb.phases_deg                    # the bound's own phase grid: test its intervals directly
    mags = np.linspace(-30.0, 40.0, 141)
    P, P0 = ts.values[0], ts.nominal[0]
    q = P / P0
    Ph, M = np.meshgrid(phases, mags, indexing="ij")
    L0 = 10 ** (M / 20) * np.exp(1j * np.radians(Ph))
    err = np.abs(q[None, None, :] - 1) / np.abs(1 + L0[..., None] * q[None, None, :])
    brute = np.all(err <= 0.2, axis=2)
    got = fb.allowed(M)                       # the computed intervals lo_db/hi_db, not a re-evaluation
    # agreement away from the edges (one magnitude step)
    edge = np.zeros_like(brute)
    edge[:, 1:] |= brute[:, 1:] != brute[:, :-1]
    edge[:, :-1] |= brute[:, 1:] != brute[:, :-1]
    assert np.array_equal(got[~edge], brute[~edge])
    assert brute.any() and (~brute).any()


def test_synthesis_meets_the_reference_accuracy_for_every_plant():
    p = _plant()
    ts = qft.TemplateSet.from_plant(p, [0.2, 1.0, 10.0], points=4)
    eps = 0.03
    specs = [qft.RobustStability(1.3), qft.TrackingError(eps, omega=[1.0])]
    res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1))
    assert res.success
    G = res.controller
    # independent: |T_k / T_0 - 1| at 1 rad/s over a fine plant grid (numpy, python-control)
    K, A = np.meshgrid(np.linspace(1, 4, 61), np.linspace(1, 3, 61))
    s = 1j * 1.0
    L = complex(G(s)) * K / (s * (s + A))
    L0 = complex(G(s)) * 2 / (s * (s + 2))
    dev = np.abs((L / (1 + L)) / (L0 / (1 + L0)) - 1)
    assert dev.max() <= eps * (1 + 1e-4)
    assert dev.max() >= 0.5 * eps          # the spec binds (else the test would not test it)
    # with the prefilter F = 1/T_0 at 1 rad/s the reference error is the same
    F = 1 / (L0 / (1 + L0))
    v = qft.verify(p, [qft.TrackingError(eps, omega=[1.0])], G, prefilter=control.tf([abs(F)], [1.0]))
    assert v.specs[0].kind == "tracking_error"


def test_problem_file_kind():
    pr = qft.load_problem("""
[plant]
expression = "k/(s*(s+a))"
parameters = { k = [1, 4], a = [1, 3] }
[design]
frequencies = [0.2, 1, 10]
[[specs]]
kind = "tracking_error"
bound = 0.05
frequencies = [1]
""")
    assert isinstance(pr.specs[0], qft.TrackingError) and pr.specs[0].omega.tolist() == [1.0]
