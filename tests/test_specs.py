"""Specs: margins against closed forms, weights, bands, errors."""

from __future__ import annotations

import control
import numpy as np
import pytest

import qftopt as qft


def test_closed_loop_margins_closed_form():
    L = np.array([[1.0 + 1.0j, -0.5 + 0.1j]])
    P = np.array([[0.2 - 0.3j, 2.0 + 0j]])
    G = L / P
    om = [2.0]
    cases = {
        qft.RobustStability(1.2): np.abs(L / (1 + L)) / 1.2,
        qft.Sensitivity(2.0): np.abs(1 / (1 + L)) / 2.0,
        qft.InputDisturbance(0.5): np.abs(P / (1 + L)) / 0.5,
        qft.ControlEffort(3.0): np.abs(G / (1 + L)) / 3.0,
        qft.NoiseRejection(0.7): np.abs(L / (1 + L)) / 0.7,
    }
    for spec, ratio in cases.items():
        np.testing.assert_allclose(spec.margin_db(om, L, P), 20 * np.log10(ratio), rtol=1e-12)
        np.testing.assert_allclose(spec.margin_db(om, L, P, controller=G), 20 * np.log10(ratio), rtol=1e-12)


def test_controller_as_transfer_function():
    G = control.tf([2, 1], [1, 3])
    w = np.array([0.5, 4.0])
    P = np.array([[1.0 / (1j * 0.5 + 1)], [1.0 / (4j + 1)]])
    g = np.array([G(1j * x) for x in w])[:, None]
    L = g * P
    m = qft.ControlEffort(1.0).margin_db(w, L, P, controller=G)
    np.testing.assert_allclose(m, 20 * np.log10(np.abs(g / (1 + L))), rtol=1e-12)


def test_weights_scalar_array_tf():
    w = np.array([1.0, 10.0])
    assert np.allclose(qft.Sensitivity(2.0).weight(w), 2.0)
    arr = qft.Sensitivity([0.5, 2.0], omega=w)
    np.testing.assert_allclose(arr.weight(w), [0.5, 2.0])
    # log-log interpolation between the listed frequencies, constant beyond
    np.testing.assert_allclose(arr.weight([np.sqrt(10.0), 100.0]), [1.0, 2.0])
    W = control.tf([1, 0], [1, 1])
    tfw = qft.Sensitivity(W)
    np.testing.assert_allclose(tfw.weight([1.0]), [np.sqrt(0.5)])
    with pytest.raises(qft.SpecError, match="omega"):
        qft.Sensitivity([1.0, 2.0])
    with pytest.raises(qft.SpecError, match="2 values but omega has 3"):
        qft.Sensitivity([1.0, 2.0], omega=[1, 2, 3])
    with pytest.raises(qft.SpecError, match="positive"):
        qft.RobustStability(-1.0)
    with pytest.raises(qft.SpecError, match="omega=2"):
        qft.Sensitivity([1.0, 0.0], omega=[1, 2])
    with pytest.raises(qft.SpecError, match="zero or infinite at omega=0"):
        qft.Sensitivity(control.tf([1, 0], [1, 1])).weight([0.0])


def test_bands():
    spec = qft.Tracking(0.9, 1.1, omega=[0.1, 1.0])
    assert spec.applies([0.1, 0.5, 1.0]).tolist() == [True, False, True]
    assert spec.applies([0.05, 0.5, 2.0], design=False).tolist() == [False, True, False]
    with pytest.raises(qft.SpecError, match="positive"):
        qft.RobustStability(1.2, omega=[-1.0])
    with pytest.raises(qft.SpecError, match="repeated"):
        qft.RobustStability(1.2, omega=[1.0, 1.0])


def test_tracking_spread_and_prefilter_margins():
    tl = control.tf([120], [1, 17, 82, 120])
    tu = control.tf([0.6584, 19.752], [1, 4, 19.752])
    spec = qft.Tracking(tl, tu)
    w = np.array([1.0])
    L = np.array([[2.0 + 0.5j, 5.0 - 1j, 10.0 + 0j]])
    t = 20 * np.log10(np.abs(L / (1 + L)))
    delta = 20 * np.log10(abs(tu(1j)) / abs(tl(1j)))
    m = spec.margin_db(w, L)
    assert m.max() == pytest.approx(t.max() - t.min() - delta, abs=1e-12)
    np.testing.assert_allclose(m, np.maximum(t.max() - t, t - t.min()) - delta, atol=1e-12)
    F = 0.9 + 0.1j
    mf = spec.margin_db(w, L, prefilter=np.array([F]))
    tf_ = t + 20 * np.log10(abs(F))
    ref = np.maximum(tf_ - 20 * np.log10(abs(tu(1j))), 20 * np.log10(abs(tl(1j))) - tf_)
    np.testing.assert_allclose(mf, ref, atol=1e-12)
    Ftf = control.tf([1], [0.1, 1])
    mt = spec.margin_db(w, L, prefilter=Ftf)
    np.testing.assert_allclose(mt, np.maximum(t + 20 * np.log10(abs(Ftf(1j))) - 20 * np.log10(abs(tu(1j))),
                                              20 * np.log10(abs(tl(1j))) - t - 20 * np.log10(abs(Ftf(1j)))))


def test_tracking_tolerances_validated():
    with pytest.raises(qft.SpecError, match="upper tolerance is below the lower one at omega=1"):
        qft.Tracking(2.0, 1.0, omega=[1.0])
    with pytest.raises(qft.SpecError, match="required"):
        qft.Tracking(None, 1.0)


def test_critical_point_gives_infinite_margin():
    m = qft.RobustStability(1.2).margin_db([1.0], [[-1.0 + 0j]])
    assert np.isinf(m).all() and (m > 0).all()


def test_describe_and_to_dict():
    s = qft.Sensitivity(control.tf([1], [1, 1]), omega=[1.0, 2.0])
    assert "sensitivity" in s.describe() and "W(s)" in s.describe()
    d = s.to_dict()
    assert d["kind"] == "sensitivity" and d["bound"] == {"num": [1.0], "den": [1.0, 1.0]}
