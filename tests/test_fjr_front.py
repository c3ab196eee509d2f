"""Time-domain FJR prefilters: least effort for sin(8t) and the step envelope, checked by independent simulation."""

import math

import control
import numpy as np
import pytest

from qftopt.exceptions import InputError
from qftopt.fjr import FJRParameters, simulate
from qftopt.fjr.front import (STEP_TOLERANCE, EffortFront, effort_prefilter, linear_loop, step_envelope,
                              step_prefilter, torque_operator)
from qftopt.fjr.front_study import front_rows, paper_comparison
from qftopt.fjr.paper import tolerance_lower, tolerance_upper
from qftopt.prefilter.time_domain import ReferenceSignal, cascade_prefilter, reference_responses

# Loops (inputs to the tests, from qftopt's 2/2 syntheses): the least-k_hf loop and the front's loop
G_MIN = control.tf([2840.447656, 10777.90917, 29864.31456], [1.0, 50.28844787, 0.2037593754])
G_FRONT = control.tf([54776.48278, 647646.5666, 9718465.106], [1.0, 216.9521061, 99.23704587])


def test_linear_model_predicts_the_nonlinear_robot_at_small_amplitude():
    """q1 and the motor torque u of the simulator against the LP's linear model (loop + inverse dynamics)."""
    poles = np.array([300.0, 60.0, 12.0, 3.0])
    n = np.array([0.0, 0.0, 0.4, -0.3, 0.9])
    F = cascade_prefilter(n, poles)
    a = 1e-3                                             # small: gravity and the law's nonlinear terms vanish
    sim = simulate(G_FRONT, F, lambda t: (a * np.sin(8 * t), 8 * a * np.cos(8 * t), -64 * a * np.sin(8 * t)),
                   t_final=2.0)
    R = reference_responses(linear_loop(G_FRONT), poles, sim.t, ReferenceSignal(a, 8.0), derivatives=4)
    m0, m2, m4 = torque_operator(FJRParameters())
    q1 = R[0, 0].T @ n
    u = (m4 * R[0, 4] + m2 * R[0, 2] + m0 * R[0, 0]).T @ n
    assert np.max(np.abs(sim.q1 - q1)) < 2e-5 * np.max(np.abs(q1))      # integrator tolerance + O(a^2)
    assert np.max(np.abs(sim.u - u)) < 1e-3 * np.max(np.abs(u))        # measured 4.5e-4 (u holds q1 derivatives)


def test_least_effort_prefilter_at_the_paper_f3_accuracy():
    res = effort_prefilter(G_MIN, 0.323, spreads=(8.0,))
    assert res.success and res.status.value == "optimal"
    # independent re-simulation of the returned prefilter
    m = simulate(G_MIN, res.prefilter, "sin8", t_final=5.0).metrics()
    assert m["e_inf"] == pytest.approx(res.e_inf, rel=1e-9) and m["u_inf"] == pytest.approx(res.u_inf, rel=1e-9)
    assert m["e_inf"] <= 0.323
    # the paper's F3 row: ||u||inf 1e4 at ||e||inf 0.323; the floor LP gives 2903 N m at 0.323 (docs/fjr.md)
    assert m["u_inf"] <= 0.5e4
    assert m["u_inf"] >= 2903 * 0.99                     # nothing beats the floor
    F = res.prefilter
    assert np.all(F.poles().real < 0)
    assert len(F.den[0][0]) - len(np.trim_zeros(F.num[0][0], "f")) >= 2      # relative degree >= 2


def test_step_prefilter_puts_the_family_inside_the_tolerances():
    nominal = FJRParameters()
    sets = [nominal, nominal.perturbed(I=0.1, J=-0.1, m=-0.1, L=-0.1, eps=0.1),
            nominal.perturbed(I=-0.1, J=0.1, m=0.1, L=0.1, eps=-0.1)]
    res = step_prefilter(G_FRONT, sets, rounds=2)
    assert res.success, res.message
    # independent check: python-control step responses of Tl and Tu, fresh nonlinear simulations
    t = np.linspace(0.0, 3.0, 3001)
    lo = control.step_response(tolerance_lower(), t).outputs
    hi = control.step_response(tolerance_upper(), t).outputs
    a, b = np.minimum(lo, hi), np.maximum(lo, hi)
    worst = 0.0
    for p in sets:
        sim = simulate(G_FRONT, res.prefilter, "step", params=p, t_final=3.0, rtol=1e-9, atol=1e-9)
        y = np.interp(t, sim.t, sim.q1)
        worst = max(worst, float(np.max(np.maximum(np.maximum(y - b, a - y), 0.0))))
    assert worst <= STEP_TOLERANCE
    assert worst == pytest.approx(res.worst_excursion, abs=5e-5)
    lo2, hi2 = step_envelope(t)
    assert np.max(np.abs(lo2 - a)) < 1e-9 and np.max(np.abs(hi2 - b)) < 1e-9


def test_the_least_khf_loop_cannot_hold_the_step_family_linear_bound():
    """Its slow-tail spread (|S| ~ 0.04 at 3 rad/s) leaves ~1 % between the family's tails; the LP says so."""
    from qftopt.fjr.front import _responses
    from qftopt.fjr.simulate import _time_grid
    from qftopt.prefilter.lp import envelope_lp

    nominal = FJRParameters()
    sets = [nominal, nominal.perturbed(I=0.1, J=-0.1, m=-0.1, L=-0.1, eps=0.1)]
    t = _time_grid(3.0)
    lo, hi = step_envelope(t)
    poles = np.geomspace(0.5, 1000.0, 16)[::-1]
    Y = np.stack([_responses(G_MIN, p, nominal, "torque", poles, t, ReferenceSignal(1.0, 0.0), False)[0]
                  for p in sets])
    out = envelope_lp(Y, lo, hi, width_floor=1.0)
    assert out.ok and out.value > 3 * STEP_TOLERANCE


def test_front_rows_and_the_paper_comparison():
    class P:
        def __init__(self, e, u):
            self.e_inf, self.u_inf, self.e2, self.e_max, self.success = e, u, 2 * e, e, True
            self.name = f"front e<={e:g}"

        def to_dict(self):
            return {"name": self.name, "e2": self.e2, "e_inf": self.e_inf, "u_inf": self.u_inf,
                    "success": True}

    class Curve:
        points = tuple(type("R", (), {"e_max": e, "u_peak": 84.1 * e ** -3.1, "success": True})()
                       for e in (0.04, 0.1, 0.4))

    step = type("S", (), {"worst_excursion": 5e-4, "success": True,
                          "to_dict": lambda self: {"prefilter": {"num": [1.0], "den": [1.0, 1.0]}}})()
    rows = front_rows(type("F", (), {"points": (P(0.0409, 2e6), P(0.3228, 3500.0))})(), Curve(), step)
    fl = 84.1 * 0.0409 ** -3.1                                   # log-log interpolation of a power law is exact
    assert rows[0]["floor_u"] == pytest.approx(fl, rel=1e-9)
    assert rows[0]["ratio_to_floor"] == pytest.approx(2e6 / fl, rel=1e-9)
    cmp = {c["paper"]: c for c in paper_comparison(rows)}
    assert cmp["QFT (F2)"]["ours"] == "front e<=0.0409" and cmp["QFT (F2)"]["u_reduction"] == pytest.approx(9.95)
    assert cmp["QFT (F3)"]["ours"] == "front e<=0.3228" and cmp["QFT (F3)"]["meets_targets"]
    assert cmp["QFT (F2)"]["wins"]["e2"] == "paper"                # 0.0818 > 0.014
    assert EffortFront((), 0.0).success


def test_bad_input_is_named():
    with pytest.raises(InputError, match="e_max"):
        effort_prefilter(G_MIN, -0.1)
    with pytest.raises(InputError, match="e_max"):
        effort_prefilter(G_MIN, math.nan)
    with pytest.raises(InputError, match="spreads"):
        effort_prefilter(G_MIN, 0.3, spreads=())
    with pytest.raises(InputError, match="n_poles"):
        effort_prefilter(G_MIN, 0.3, n_poles=1)
    with pytest.raises(InputError, match="parameter_sets"):
        step_prefilter(G_MIN, [])
    with pytest.raises(InputError, match="sensing"):
        effort_prefilter(G_MIN, 0.3, sensing="strain")
