"""The MIMO verification against independent computations (polynomial roots, numpy inversion, SISO verify)."""
import json

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.exceptions import InputError, SpecError
from qftopt.mimo import MatrixPlant
from qftopt.mimo.stability import mimo_stability, nyquist_count
from qftopt.mimo.verify import verify_mimo

D = "(s*s+0.03*a*s+10)"
DOM = [0.01, 0.1, 1, 5, 7.5, 10, 100]
OM = [0.01, 0.1, 1, 5, 7.5, 10]


def _ex15():
    return MatrixPlant.from_expressions([[f"a/{D}", f"(3+0.5*a)/{D}"], [f"1/{D}", f"8/{D}"]], {"a": (6, 8)}, {"a": 6})


def _ex15_specs():
    w1, w2 = control.tf([0.01, 0], [1]), control.tf([0.005, 0], [1])
    return ([qft.Sensitivity(1.8, element=(i, i)) for i in (1, 2)]
            + [qft.Sensitivity(w1, omega=OM, element=(i, i)) for i in (1, 2)]
            + [qft.Sensitivity(w2, omega=OM, element=e) for e in ((1, 2), (2, 1))])


def _pi(k, z=2.0, p=20.0):
    return control.tf([k, k * z], [1, p, 0])


def _char_max_real(a, k1, k2, z=2.0, p=20.0):
    """Independent: roots of det(d d_G I + N n_G) for P = N/d, g_i = n_gi/d_G (polynomial algebra)."""
    dd = np.array([1, 0.03 * a, 10])
    N = [[a, 3 + 0.5 * a], [1, 8]]
    ng = [np.array([k1, z * k1]), np.array([k2, z * k2])]
    dg = np.array([1, p, 0])
    M = [[np.polyadd(np.polymul(dd, dg) * (i == j), N[i][j] * ng[j]) for j in range(2)] for i in range(2)]
    return np.roots(np.polysub(np.polymul(M[0][0], M[1][1]), np.polymul(M[0][1], M[1][0]))).real.max()


@pytest.mark.parametrize("k1,k2", [(0.5, 0.5), (0.5, 2.0), (3.0, 3.0)])
def test_stability_against_characteristic_polynomial_on_201_plants(k1, k2):
    plant = _ex15()
    a = np.linspace(6, 8, 201)
    smp = plant.sample("list", points=a[:, None])
    st = mimo_stability(plant, smp, [_pi(k1), _pi(k2)])
    ref = np.array([_char_max_real(x, k1, k2) for x in a])
    np.testing.assert_allclose(st.max_real_pole, ref, atol=1e-7)
    assert st.n_states == (8,) * 201          # 4 plant states (one denominator d per column) + 2 x 2 (controllers)
    np.testing.assert_array_equal(np.array(st.status), ref < 0)
    if (k1, k2) == (0.5, 2.0):                  # part of the box unstable (a near 6), part stable (a near 8)
        assert 0 < np.sum(ref > 0) < 201


def test_verify_mimo_unstable_part_matches_independent_grid():
    plant = _ex15()
    g = [_pi(0.5), _pi(2.0)]
    v = verify_mimo(plant, _ex15_specs()[:2], g, design_omega=DOM)
    a = v.plant_parameters[:, 0]
    ref_unstable = {j for j, x in enumerate(a) if _char_max_real(x, 0.5, 2.0) > 0}
    assert set(v.unstable_plants) == ref_unstable and ref_unstable
    assert v.stable is False and not v.success and "unstable" in v.message


def test_example15_margins_against_dense_numpy():
    plant = _ex15()
    g = [_pi(0.5), _pi(0.5)]
    specs = _ex15_specs()
    v = verify_mimo(plant, specs, g, design_omega=DOM)
    assert v.stable is True
    # independent: |s_ij| on a fine (a, omega) grid by np.linalg.inv, per element
    a = np.linspace(6, 8, 101)
    w = np.logspace(-3, 3, 6001)
    s = 1j * w
    d = s[:, None] ** 2 + 0.03 * a[None, :] * s[:, None] + 10
    P = np.empty((w.size, a.size, 2, 2), complex)
    P[..., 0, 0], P[..., 0, 1] = a / d, (3 + 0.5 * a) / d
    P[..., 1, 0], P[..., 1, 1] = 1 / d, 8 / d
    G = np.stack([np.asarray(gi(s)).ravel() for gi in g], axis=-1)
    S = np.linalg.inv(np.eye(2) + P * G[:, None, None, :])
    for spec, row in zip(specs, v.specs):
        i, j = spec.element
        band = spec.applies(w, design=False)
        m = 20 * np.log10(np.abs(S[band][..., i - 1, j - 1]) / spec.weight(w[band])[:, None])
        ref = float(m.max())
        assert row.worst_margin_db >= ref - 1e-6                       # never misses what numpy sees
        assert row.worst_margin_db <= ref + 0.02                       # ... and finds the same peak
    assert v.worst_element == specs[int(np.argmax([r.worst_margin_db for r in v.specs]))].element
    d = v.to_dict()
    assert [r["element"] for r in d["specs"]] == [list(s_.element) for s_ in specs]
    json.dumps(d, allow_nan=False)
    assert "|S_12|" in v.report()


def _bump_plant():
    # p11 has the gain 7.5 - 14 (a - 0.5)^2: 4 at the vertices a = 0, 1, 7.5 at a = 0.5
    return MatrixPlant.from_expressions([["(7.5-14*(a-0.5)**2)/(s+1)**3", "0.1/(s+2)"], ["0", "1/(s+2)"]],
                                        {"a": (0.0, 1.0)}, {"a": 0.0})


def test_search_finds_a_violation_between_the_sampled_plants():
    plant = _bump_plant()
    # |s_11| peak: about 2.5 dB at the vertices, far more at a = 0.5; the bound lets the vertices pass
    spec = qft.Sensitivity(4.0, element=(1, 1))
    g = [1.0, 1.0]
    grid_only = verify_mimo(plant, [spec], g, design_omega=[0.1, 1, 10], plants={"points": 2}, search=False)
    assert grid_only.feasible
    v = verify_mimo(plant, [spec], g, design_omega=[0.1, 1, 10], plants={"points": 2})
    assert not v.feasible
    w = v.specs[0].worst
    assert w.source == "search" and abs(w.parameters["a"] - 0.5) < 1e-3
    # independent: |1/(1 + p11)| at a = 0.5 (the off-diagonal p12 does not enter s_11 here: p21 = 0)
    om = np.logspace(-1, 1, 20001)
    ref = np.max(20 * np.log10(np.abs(1 / (1 + 7.5 / (1j * om + 1) ** 3)) / 4.0))
    assert abs(v.specs[0].worst_margin_db - ref) < 1e-4


def test_box_search_finds_instability_between_the_samples():
    # gain 9 - 20 (a - 0.5)^2 > 8 (unstable with g1 = 1) only for |a - 0.5| < 0.224
    plant = MatrixPlant.from_expressions([["(9-20*(a-0.5)**2)/(s+1)**3", "0.1/(s+2)"], ["0", "1/(s+2)"]],
                                         {"a": (0.0, 1.0)}, {"a": 0.0})
    v = verify_mimo(plant, [qft.Sensitivity(100.0, element=(1, 1))], [1.0, 1.0], design_omega=[0.1, 1, 10],
                    plants={"points": 2})
    assert v.box_stability.status == "violated" and v.stable is False
    a = v.box_stability.counterexample["a"]
    assert abs(a - 0.5) < 0.224 and v.box_stability.counterexample_max_real_pole > 0
    assert abs(abs(v.box_stability.boundary["a"] - 0.5) - np.sqrt(0.05)) < 1e-3
    assert "between the samples" in v.message
    # a stable box: searched, not proven
    ok = verify_mimo(_ex15(), _ex15_specs()[:1], [_pi(0.5), _pi(0.5)], design_omega=DOM, plants={"points": 5})
    assert ok.box_stability.status == "sampled" and "none found" in ok.box_stability.reason


def test_one_by_one_matrix_equals_siso_verify():
    expr, par, nom = "k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1}
    G = control.tf([30 / 5, 30], [1 / 300, 1])
    specs = [qft.RobustStability(1.2), qft.Sensitivity(2.0), qft.Sensitivity(control.tf([1, 0], [1, 1]),
                                                                             omega=[0.1, 1, 10]),
             qft.InputDisturbance(0.1, omega=[0.1, 10]), qft.ControlEffort(40.0)]
    siso = qft.verify(qft.UncertainPlant.from_expression(expr, par, nom), specs, G, design_omega=[0.1, 1, 10])
    mimo = qft.verify(MatrixPlant.from_expressions([[expr]], par, nom), specs, [G], design_omega=[0.1, 1, 10])
    assert type(mimo).__name__ == "MimoVerification"
    for a, b in zip(siso.specs, mimo.specs):
        assert abs(a.worst_margin_db - b.worst_margin_db) < 1e-9
        assert a.worst.parameters == pytest.approx(b.worst.parameters, rel=1e-9)
    assert siso.stable == mimo.stable is True and siso.feasible == mimo.feasible
    assert siso.worst_margin_db == pytest.approx(mimo.worst_margin_db, abs=1e-9)
    assert siso.unstable_plants == mimo.unstable_plants


def test_one_by_one_unstable_matches_siso():
    expr, par = "k/(s+1)**3", {"k": (1, 12)}
    siso = qft.verify(qft.UncertainPlant.from_expression(expr, par), [qft.Sensitivity(3.0)], 1.0,
                      design_omega=[1.0], plants={"points": 22})
    mimo = verify_mimo(MatrixPlant.from_expressions([[expr]], par), [qft.Sensitivity(3.0)], [1.0],
                       design_omega=[1.0], plants={"points": 22})
    # (22 points: no plant at the critical gain k = 8 exactly, a pole on the axis that the SISO check
    # calls unstable and the eigenvalues alone leave undecided)
    assert siso.unstable_plants == mimo.unstable_plants and len(mimo.unstable_plants) > 0
    np.testing.assert_allclose(mimo.max_real_pole, siso.max_real_pole, atol=1e-9)


def test_shared_unstable_pole_is_one_mode():
    # both elements of column 1 share the unstable pole 1/(s-1): element-wise realizations would
    # duplicate it as an uncontrollable unstable mode; the column realization has it once
    P = MatrixPlant.from_expressions([["1/(s-1)", "0"], ["2/(s-1)", "1/(s+1)"]], {})
    st = mimo_stability(P, P.sample("grid"), [3.0, 1.0])
    # independent: closed loop det(I + P G) numerator: (s - 1 + 3)(s + 1 + 1) -> poles -2, -2
    assert st.status == (True,) and st.n_states == (2,)
    np.testing.assert_allclose(np.sort(st.poles[0].real), [-2.0, -2.0], atol=1e-7)


def test_delay_elements_pade_and_nyquist_agree_with_siso():
    for k in (1.0, 3.0):        # p11 = e^{-0.5 s}/(s+1) with gain k: stable for k < 3.8, decoupled from loop 2
        P = MatrixPlant.from_expressions([["exp(-0.5*s)/(s+1)", "0"], ["1/(s+3)", "1/(s+2)"]], {})
        st = mimo_stability(P, P.sample("grid"), [k, 1.0], nyquist=True)
        siso = qft.verify(qft.UncertainPlant.from_expression("exp(-0.5*s)/(s+1)", {}), [qft.Sensitivity(100.0)],
                          k, design_omega=[1.0])
        assert st.status[0] is siso.stable is True
        assert st.pade_order is not None and st.nyquist_rhp[0] == 0
    st = mimo_stability(P, P.sample("grid"), [5.0, 1.0], nyquist=True)
    assert st.status == (False,) and st.nyquist_rhp[0] == 2


def test_nyquist_count_with_unstable_open_loop():
    P = MatrixPlant.from_expressions([["2/(s-1)", "0.5/(s+1)"], ["0", "1/(s+1)"]], {})
    ctrl = [(np.array([1.0]), np.array([1.0])), (np.array([1.0]), np.array([1.0]))]
    # closed loop: s - 1 + 2 = s + 1 (stable) and s + 2: Z = 0 with one open-loop RHP pole
    assert nyquist_count(P, P.sample("grid"), ctrl, 0.1, 10.0) == [0]
    ctrl[0] = (np.array([0.25]), np.array([1.0]))          # s - 1 + 0.5: one RHP pole
    assert nyquist_count(P, P.sample("grid"), ctrl, 0.1, 10.0) == [1]


def test_input_errors():
    plant = _ex15()
    g = [_pi(0.5), _pi(0.5)]
    with pytest.raises(InputError, match="1 controller for a 2 x 2 plant"):
        verify_mimo(plant, _ex15_specs(), g[:1], design_omega=DOM)
    with pytest.raises(InputError, match="3 controllers for a 2 x 2 plant"):
        qft.verify(plant, _ex15_specs(), g + g[:1], design_omega=DOM)
    with pytest.raises(SpecError, match=r"spec 1 \(sensitivity\) has no element on a 2 x 2"):
        verify_mimo(plant, [qft.Sensitivity(1.8)], g, design_omega=DOM)
    with pytest.raises(SpecError, match=r"element \(1, 3\) is outside the 2 x 2"):
        verify_mimo(plant, [qft.Sensitivity(1.8, element=(1, 3))], g, design_omega=DOM)
    with pytest.raises(InputError, match="continuous"):
        verify_mimo(plant, _ex15_specs(), [control.tf([1], [1, 0.5], 0.1), g[1]], design_omega=DOM)
