"""qft.reference_prefilter: this accuracy on this reference at the least peak input, for a plant family."""

import control
import numpy as np
import pytest
import scipy.signal

import qftopt as qft
from qftopt.exceptions import InputError


def _lsim_error_and_input(P, G, F, t, r):
    T = control.feedback(G * P, 1) * F
    S = control.feedback(G, P) * F
    y = scipy.signal.lsim((np.asarray(T.num[0][0], float), np.asarray(T.den[0][0], float)), r, t)[1]
    u = scipy.signal.lsim((np.asarray(S.num[0][0], float), np.asarray(S.den[0][0], float)), r, t)[1]
    return np.max(np.abs(r - y)), np.max(np.abs(u))


PLANTS = [control.tf([k], [1.0, a, 0.0]) for k in (1.0, 2.0) for a in (0.5, 1.5)]
G = control.tf([10.0, 10.0], [0.05, 1.0])


def test_sine_accuracy_for_every_plant_checked_by_lsim():
    ref = qft.ReferenceSignal(1.0, 1.0)
    res = qft.reference_prefilter(PLANTS, G, 0.05, reference=ref, t_final=10.0)
    assert res.success and res.status == "optimal"
    t = np.linspace(0, 10, 100001)
    worst_e, worst_u = 0.0, 0.0
    for P in PLANTS:
        e, u = _lsim_error_and_input(P, G, res.prefilter, t, np.sin(t))
        worst_e, worst_u = max(worst_e, e), max(worst_u, u)
    assert worst_e <= 0.05 * (1 + 1e-4)
    assert worst_e == pytest.approx(res.e_inf, rel=2e-3) and worst_u == pytest.approx(res.u_inf, rel=2e-3)
    assert np.all(res.prefilter.poles().real < 0)


def test_least_input_is_no_worse_than_the_unit_prefilter_that_meets_the_same_accuracy():
    """F = 1 is in the basis (relative_degree = 0): the optimum cannot need more input."""
    ref = qft.ReferenceSignal(1.0, 1.0)
    t = np.linspace(0, 10, 100001)
    e1, u1 = zip(*(_lsim_error_and_input(P, G, control.tf([1.0], [1.0]), t, np.sin(t)) for P in PLANTS))
    e_max = 1.01 * max(e1)
    res = qft.reference_prefilter(PLANTS, G, e_max, reference=ref, t_final=10.0, relative_degree=0)
    assert res.success
    assert res.u_inf <= max(u1) * (1 + 1e-3)


def test_step_from_a_time_on_non_minimum_phase_plant_with_a_delay():
    # unstable, non-minimum-phase plant with a delay, stabilized by G
    plants = qft.TemplateSet.from_plant(
        qft.UncertainPlant.from_expression("k*(1 - 0.5*s)/(s - 0.2)*exp(-tau*s)", {"k": (1.0, 1.4), "tau": (0.0, 0.05)}),
        [0.1, 1.0], points=2)
    Gs = control.tf([1.2, 0.6], [1.0, 0.0])
    res = qft.reference_prefilter(plants, Gs, 0.1, reference=qft.ReferenceSignal(1.0, 0.0), t_final=20.0,
                                  from_time=4.0)
    assert res.pade and "Pade" in res.message
    assert res.success, res.message
    assert res.e_inf <= 0.1
    # holding y near 1 needs at least the steady-state input |1/P_k(0)| = 0.2/k of the weakest plant (k = 1)
    assert res.u_inf >= 0.9 * 0.2 * 0.9


def test_bad_input():
    with pytest.raises(InputError, match="e_max"):
        qft.reference_prefilter(PLANTS, G, 0.0)
    with pytest.raises(InputError, match="plant 0 is unstable"):
        qft.reference_prefilter([control.tf([1.0], [1.0, -5.0])], control.tf([1.0], [1.0]), 0.1)
    with pytest.raises(InputError, match="from_time"):
        qft.reference_prefilter(PLANTS, G, 0.1, t_final=5.0, from_time=6.0)
    with pytest.raises(InputError, match="TransferFunction"):
        qft.reference_prefilter([], G, 0.1)
