"""Design warnings (qftopt.synthesis.diagnostics) against closed forms."""
from __future__ import annotations

import math

import control
import pytest

import qftopt as qft
from qftopt.synthesis.diagnostics import design_warnings, stable_gain_interval


def _ts(expr, box, omega=(0.5, 5.0)):
    return qft.TemplateSet.from_plant(qft.UncertainPlant.from_expression(expr, box), list(omega), points=2)


def test_unstable_plant_gets_both_gain_margins():
    # P = k/(s - 1), k in [1, 2], G = 3: closed loop s - 1 + 3 c k, stable iff c > 1/(3 k) for every k: c > 1/3
    ts = _ts("k/(s-1)", {"k": (1, 2)})
    lo, hi = stable_gain_interval(ts, control.tf([3.0], [1.0]))
    assert math.isclose(lo, 1 / 3, rel_tol=1e-3) and math.isinf(hi)
    # P = k/((s - 1)(s/10 + 1)): s^2/10 + 0.9 s - 1 + 3 c k, the upper margin is infinite too; a third pole
    # gives a finite one: P = k/((s-1)(s/10+1)^2)
    ts3 = _ts("k/((s-1)*(s/10+1)**2)", {"k": (1, 2)})
    lo3, hi3 = stable_gain_interval(ts3, control.tf([3.0], [1.0]))
    assert lo3 > 0 and math.isfinite(hi3) and lo3 < 1 < hi3
    w = design_warnings(ts3, control.tf([3.0], [1.0]))
    assert any(s.startswith("gain margins") and "dB" in s for s in w)
    assert stable_gain_interval(ts, control.tf([0.1], [1.0])) is None      # G itself does not stabilize


def test_slow_and_lightly_damped_poles_and_range_and_crossover():
    ts = _ts("k/(s+1)", {"k": (1, 2)})
    w = design_warnings(ts, control.tf([1.0, 0.001], [1.0, 0.00104]), root_range=(0.005, 50.0), crossover=100.0)
    assert any("slowest closed-loop pole" in s for s in w)
    assert any("cancellation" in s for s in w)
    assert any("outside the design frequencies" in s for s in w)
    # a lightly damped loop: P = k/(s^2 + 0.02 s + 1) with G = 0.01 keeps zeta ~ 0.01
    ts2 = _ts("k/(s**2+0.02*s+1)", {"k": (1, 2)})
    assert any("lightly damped" in s for s in design_warnings(ts2, control.tf([0.01], [1.0])))
    # a pole on the range's top
    w3 = design_warnings(ts, control.tf([50.0], [1.0, 50.0]), root_range=(0.005, 50.0))
    assert any("sits on the upper bound" in s for s in w3)


def test_range_warning_states_the_option_factors_and_what_widening_does():
    """The range in the units of the option root_range (factors of the lowest / highest design frequency)
    and in rad/s: design frequencies 1 and 10 rad/s, root_range (0.01, 5) -> [0.01, 50] rad/s."""
    ts = _ts("k/(s+1)", {"k": (1, 2)}, (1.0, 10.0))
    zero_top = design_warnings(ts, control.tf([1.0, 50.0], [1.0, 2.0]), root_range=(0.01, 50.0), crossover=2.0)
    [w] = [s for s in zero_top if "search range" in s]
    assert "root_range = (0.01, 5)" in w and "[0.01, 50] rad/s" in w and "0.01 x 1" in w and "5 x 10" in w
    assert "upper bound" in w and "constant gain" in w and "25 x above the crossover" in w
    pole_low = design_warnings(ts, control.tf([1.0], [1.0, 0.01]), root_range=(0.01, 50.0))
    [w] = [s for s in pole_low if "search range" in s]
    assert "lower bound" in w and "integrator" in w
    needed = design_warnings(ts, control.tf([1.0, 50.0], [1.0, 2.0]), root_range=(0.01, 50.0), crossover=2.0,
                             needed=[("zero", 50.0, "Failed: robust_stability is violated by 0.1 dB")])
    [w] = [s for s in needed if "search range" in s]
    assert "it is needed" in w and "violated by 0.1 dB" in w and "constant gain" not in w


def test_synthesis_result_carries_warnings():
    ts = _ts("k/(s*(s+2))", {"k": (1, 4)}, (0.5, 2.0, 10.0))
    res = qft.synthesize(ts, [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])], qft.ControllerStructure(1, 1))
    assert res.success and isinstance(res.warnings, list)
    assert res.to_dict()["warnings"] == res.warnings


def test_dipole_slow_pole_nearly_cancelled_by_a_controller_zero():
    """P = k/(s+1), k in [1, 2]; G = 100 (s + 0.01)/s: each loop has a closed-loop pole at about
    -k/(1 + 100 k), within 1 % of the zero at -0.01 and far below the crossover (~100 rad/s)."""
    import control
    import numpy as np

    p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
    ts = qft.TemplateSet.from_plant(p, [1.0, 10.0], points=3)
    G = control.tf([100.0, 1.0], [1.0, 0.0])
    w = [s for s in design_warnings(ts, G, crossover=100.0) if "nearly cancelled" in s]
    assert len(w) == 1
    # independent: the closed-loop polynomial s (s + 1) + 100 k (s + 0.01) of each template plant
    ks = ts.parameters[:, 0]
    slow = [max(np.roots([1.0, 1.0 + 100 * k, k]).real) for k in ks]
    k_slowest = int(np.argmax(slow))
    assert f"{slow[k_slowest]:.4g}" in w[0] and f"(plant {k_slowest})" in w[0]
    assert "controller zero -0.01" in w[0] and f"{4 / -slow[k_slowest]:.3g} s" in w[0]
    # a PI zero inside the design band (3 rad/s > 1 rad/s) attracts a closed-loop pole too, but that
    # pole belongs to the designed dynamics: no dipole warning
    assert not [s for s in design_warnings(ts, control.tf([100.0, 300.0], [1.0, 0.0]), crossover=100.0)
                if "nearly cancelled" in s]
