"""MIMO closed-loop matrices and element margins against direct per-plant numpy inversion."""
import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.exceptions import InputError, SpecError
from qftopt.mimo import MatrixPlant
from qftopt.mimo.closed_loop import closed_loop, element_margins, element_of, element_response, element_values

D = "(s*s+0.03*a*s+10)"


def _ex15():
    return MatrixPlant.from_expressions([[f"a/{D}", f"(3+0.5*a)/{D}"], [f"1/{D}", f"8/{D}"]], {"a": (6, 8)}, {"a": 6})


def _random(n_w=7, n_p=5, n=3, seed=0):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n_w, n_p, n, n)) + 1j * rng.normal(size=(n_w, n_p, n, n))
    G = rng.normal(size=(n_w, n)) + 1j * rng.normal(size=(n_w, n))
    F = rng.normal(size=(n_w, n)) + 1j * rng.normal(size=(n_w, n))
    return P, G, F


def test_matrices_against_inverse_per_plant():
    P, G, F = _random()
    cl = closed_loop(P, G, F)
    n = P.shape[-1]
    for w in range(P.shape[0]):
        Gd = np.diag(G[w])
        for k in range(P.shape[1]):
            S = np.linalg.inv(np.eye(n) + P[w, k] @ Gd)
            T = S @ P[w, k] @ Gd
            np.testing.assert_allclose(cl.S[w, k], S, rtol=1e-11, atol=1e-12)
            np.testing.assert_allclose(cl.T[w, k], T, rtol=1e-11, atol=1e-12)
            np.testing.assert_allclose(cl.PS[w, k], P[w, k] @ S, rtol=1e-11, atol=1e-12)
            np.testing.assert_allclose(cl.GS[w, k], Gd @ S, rtol=1e-11, atol=1e-12)
            np.testing.assert_allclose(cl.TF[w, k], T @ np.diag(F[w]), rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(cl.S + cl.T, np.broadcast_to(np.eye(n), cl.S.shape), atol=1e-12)


def test_element_response_1_based():
    P, G, _ = _random(seed=1)
    S = closed_loop(P, G).S
    np.testing.assert_array_equal(element_response("S", P, G, 2, 3), S[..., 1, 2])
    with pytest.raises(InputError, match=r"element \(4, 1\) is outside the 3 x 3"):
        element_response("S", P, G, 4, 1)


def test_singular_return_difference_gives_nan_and_inf_margin():
    P = np.array([[[[-1.0, 0.0], [0.0, 1.0]]]], dtype=complex)     # I + P G singular for G = I
    cl = closed_loop(P, np.ones((1, 2)))
    assert cl.singular[0, 0] and np.all(np.isnan(cl.S))
    m, _ = element_margins(qft.Sensitivity(2.0, element=(2, 2)), [1.0], None, None, cl=cl)
    assert m[0, 0] == np.inf


def test_element_margins_example15_dense_grid_against_loop_over_plants():
    plant = _ex15()
    smp = plant.sample("grid", points=9)
    w = np.logspace(-2, 2, 300)
    P = plant.frequency_response(w, smp)
    g = [control.tf([0.5, 1.0], [1, 20, 0]), control.tf([2.0, 4.0], [1, 20, 0])]
    G = np.stack([np.asarray(gi(1j * w)).ravel() for gi in g], axis=-1)
    f = [control.tf([1], [0.5, 1]), control.tf([1], [0.2, 1])]
    F = np.stack([np.asarray(fi(1j * w)).ravel() for fi in f], axis=-1)
    W = control.tf([0.01, 0], [1])
    specs = {"S": qft.Sensitivity(W, element=(1, 2)), "T": qft.RobustStability(1.2, element=(2, 1)),
             "PS": qft.InputDisturbance(0.3, element=(2, 2)), "GS": qft.ControlEffort(5.0, element=(1, 1)),
             "N": qft.NoiseRejection(0.5, element=(1, 1))}
    ref = {k: np.zeros((w.size, len(smp))) for k in specs}
    for iw in range(w.size):
        Gd = np.diag(G[iw])
        for k in range(len(smp)):
            S = np.linalg.inv(np.eye(2) + P[iw, k] @ Gd)
            T = S @ P[iw, k] @ Gd
            ref["S"][iw, k] = abs(S[0, 1]) / abs(W(1j * w[iw]))
            ref["T"][iw, k] = abs(T[1, 0]) / 1.2
            ref["PS"][iw, k] = abs((P[iw, k] @ S)[1, 1]) / 0.3
            ref["GS"][iw, k] = abs((Gd @ S)[0, 0]) / 5.0
            ref["N"][iw, k] = abs(T[0, 0]) / 0.5
    cl = closed_loop(P, G)
    for key, spec in specs.items():
        m, t = element_margins(spec, w, None, None, cl=cl)
        assert t is None
        np.testing.assert_allclose(m, 20 * np.log10(ref[key]), atol=1e-9)
    # tracking on (2, 2): with the prefilter |T_22 f_2| against the tolerances; without, the spread of |T_22|
    tr = qft.Tracking(control.tf([1], [1, 2, 1]), control.tf([1.2], [0.1, 1]), element=(2, 2))
    t22 = cl.T[..., 1, 1]
    lo, hi = tr.tolerances(w)
    m, _ = element_margins(tr, w, P, G, F)
    tf_db = 20 * np.log10(np.abs(t22 * F[:, 1:2]))
    np.testing.assert_allclose(m, np.maximum(tf_db - 20 * np.log10(hi)[:, None], 20 * np.log10(lo)[:, None] - tf_db),
                               atol=1e-9)
    m, t = element_margins(tr, w, None, None, cl=cl)
    tt = 20 * np.log10(np.abs(t22))
    spread = np.maximum(tt.max(axis=1, keepdims=True) - tt, tt - tt.min(axis=1, keepdims=True)) - tr.delta_db(w)[:, None]
    np.testing.assert_allclose(m, spread, atol=1e-9)
    np.testing.assert_allclose(t, tt, atol=1e-12)
    # tracking error on (1, 1) without prefilter: against the nominal plant's T_11
    te = qft.TrackingError(0.05, omega=[0.1, 1.0], element=(1, 1))
    m, _ = element_margins(te, w, None, None, cl=cl, nominal=smp.nominal_index)
    t11 = cl.T[..., 0, 0]
    err = np.abs(t11 / t11[:, smp.nominal_index:smp.nominal_index + 1] - 1)
    with np.errstate(divide="ignore"):
        np.testing.assert_allclose(m, np.where(err > 0, 20 * np.log10(err / 0.05), -np.inf), atol=1e-9)


def test_one_by_one_equals_siso_margins():
    p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)})
    M = MatrixPlant.from_expressions([["k/(s*(s+2))"]], {"k": (1, 4)})
    smp = p.sample("grid", points=5)
    w = np.logspace(-2, 2, 100)
    Ps = p.frequency_response(w, smp)
    Pm = M.frequency_response(w, M.sample("grid", points=5))
    G = 3.0 * (1j * w + 1) / (1j * w + 10)
    for spec in (qft.Sensitivity(1.5), qft.RobustStability(1.2), qft.InputDisturbance(0.2), qft.ControlEffort(4.0)):
        m_s = spec.margin_db(w, G[:, None] * Ps, Ps, G[:, None] * np.ones_like(Ps))
        m_m, _ = element_margins(spec, w, Pm, G[:, None])
        np.testing.assert_allclose(m_m, m_s, atol=1e-10)


def test_element_of_rules():
    assert element_of(qft.Sensitivity(2.0), 1) == (1, 1)
    with pytest.raises(SpecError, match=r"spec 2 \(sensitivity\) has no element on a 2 x 2 plant matrix"):
        element_of(qft.Sensitivity(2.0), 2, 1)
    with pytest.raises(SpecError, match=r"element \(3, 1\) is outside the 2 x 2"):
        element_of(qft.Sensitivity(2.0, element=(3, 1)), 2)
    with pytest.raises(SpecError, match="tracking applies to a diagonal element"):
        element_of(qft.Tracking(0.9, 1.1, element=(1, 2)), 2)
    P, G, _ = _random(n=2)
    np.testing.assert_array_equal(element_values(qft.RobustStability(1.0, element=(2, 1)), P, G),
                                  closed_loop(P, G).T[..., 1, 0])
