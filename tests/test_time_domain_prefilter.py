"""Time-domain prefilter machinery: exact basis responses and the two LPs, against independent computations."""

import control
import numpy as np
import pytest
import scipy.signal

from qftopt.exceptions import InputError
from qftopt.prefilter.lp import envelope_lp, reference_lp
from qftopt.prefilter.time_domain import ReferenceSignal, cascade_prefilter, reference_responses


def _lsim(sys_tf, t, u):
    num, den = np.asarray(sys_tf.num[0][0], float), np.asarray(sys_tf.den[0][0], float)
    return scipy.signal.lsim((num, den), u, t)[1]


def test_step_response_of_first_basis_elements_closed_form():
    # loop 1/(s + 1), F = B_1 = 3/(s + 3): y = 1 - 1.5 e^-t + 0.5 e^-3t
    t = np.linspace(0.0, 4.0, 41)
    R = reference_responses(control.tf([1.0], [1.0, 1.0]), [3.0], t)
    exact = 1 - 1.5 * np.exp(-t) + 0.5 * np.exp(-3 * t)
    assert np.max(np.abs(R[0, 0, 1] - exact)) < 1e-12
    assert np.max(np.abs(R[0, 0, 0] - (1 - np.exp(-t)))) < 1e-12        # B_0 = 1


def test_sine_responses_and_derivatives_match_lsim_on_a_nonuniform_grid():
    loop = control.tf([2.0, 20.0], [1.0, 3.0, 20.0])
    poles = [40.0, 9.0, 2.0]
    t = np.unique(np.concatenate([np.geomspace(1e-5, 0.01, 30), np.linspace(0, 3, 3001)]))
    R = reference_responses(loop, poles, t, ReferenceSignal(0.7, 5.0), derivatives=2)
    tu = np.linspace(0, 3, 30001)
    for i in range(4):
        n = np.zeros(4)
        n[i] = 1.0
        ref = _lsim(loop * cascade_prefilter(n, poles), tu, 0.7 * np.sin(5 * tu))
        assert np.max(np.abs(np.interp(tu, t, R[0, 0, i]) - ref)) < 2e-4
    # derivatives against the derivative's own system (s * loop * B_3 is proper)
    n = np.array([0.0, 0.0, 0.0, 1.0])
    d1 = _lsim(control.tf([1.0, 0.0], [1.0]) * loop * cascade_prefilter(n, poles), tu, 0.7 * np.sin(5 * tu))
    assert np.max(np.abs(np.interp(tu, t, R[0, 1, 3]) - d1)) < 2e-3


def test_cascade_prefilter_equals_the_basis_sum():
    poles = np.array([50.0, 7.0, 1.5])
    n = np.array([0.3, -1.0, 2.0, 0.5])
    F = cascade_prefilter(n, poles)
    s = 1j * np.geomspace(0.01, 1e3, 40)
    B = [np.ones_like(s)]
    for p in poles:
        B.append(B[-1] * p / (s + p))
    assert np.max(np.abs(F(s) - np.array(B).T @ n)) < 1e-12 * np.max(np.abs(np.array(B).T @ n)) + 1e-12


def test_reference_lp_least_peak_matches_a_brute_force_search():
    # two basis responses; the optimum of min max|u| s.t. |r - y| <= e over a fine grid of coefficients
    t = np.linspace(0, 1, 21)
    r = np.sin(3 * t)
    Y = np.stack([t, np.sin(3 * t) ** 2 + 0.2 * t], axis=1)[None]
    U = np.stack([np.ones_like(t), 3 * t], axis=1)[None]
    e = 0.3
    out = reference_lp(Y, U, r, e)
    assert out.ok
    a, b = np.meshgrid(np.linspace(-2, 3, 501), np.linspace(-2, 3, 501), indexing="ij")
    X = np.stack([a.ravel(), b.ravel()], axis=1)
    feas = np.all(np.abs(r[None] - X @ Y[0].T) <= e, axis=1)
    brute = np.min(np.max(np.abs(X[feas] @ U[0].T), axis=1))
    assert out.value <= brute + 1e-6
    assert out.value >= brute - 0.02          # grid step 0.01 in the coefficients
    assert np.all(np.abs(r - Y[0] @ out.x) <= e + 1e-7)


def test_envelope_lp_centres_two_cases_and_reports_a_violation():
    t = np.linspace(0.25, 1.0, 4)
    Y = t[None, :, None] * np.array([1.0, 1.2])[:, None, None]
    inside = envelope_lp(Y, 0.9 * t, 1.3 * t)
    assert inside.ok and inside.value == 0.0 and inside.t == pytest.approx(-0.25, abs=1e-7)
    tight = envelope_lp(Y, 0.95 * t, 1.05 * t, width_floor=1.0)     # spread 0.2 t > width 0.1 t: absolute
    assert tight.ok and tight.value == pytest.approx(0.95 - 2 / 2.2, abs=1e-6)   # n = 2/2.2 balances both


def test_bad_input_is_named():
    with pytest.raises(InputError, match="poles"):
        reference_responses(control.tf([1.0], [1.0, 1.0]), [0.0], [0.0, 1.0])
    with pytest.raises(InputError, match="increasing"):
        reference_responses(control.tf([1.0], [1.0, 1.0]), [1.0], [1.0, 0.5])
    with pytest.raises(InputError, match="coefficients"):
        cascade_prefilter([1.0], [1.0, 2.0])
    with pytest.raises(InputError, match="omega"):
        ReferenceSignal(1.0, -1.0)
