"""The limits omega -> 0 and omega -> inf (qftopt.limits) against direct evaluation, and the
structural infeasibility check of the synthesis."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qftopt as qft
from qftopt.limits import end_value_db, spec_limits, structural_violations

SPECS = [qft.RobustStability(1.2), qft.Sensitivity(2.0), qft.InputDisturbance(0.5), qft.ControlEffort(3.0)]


def _margin_at(spec, num, den, tau, nc, dc, w):
    """The spec's margin (dB) from its textbook definition, at frequencies w (no qftopt code)."""
    s = 1j * w
    P = np.polyval(num, s) / np.polyval(den, s) * np.exp(-s * tau)
    G = np.polyval(nc, s) / np.polyval(dc, s)
    L = G * P
    N = {"robust_stability": L, "sensitivity": 1.0, "input_disturbance": P, "control_effort": G}[spec.kind]
    return 20 * np.log10(np.abs(N / (1 + L))) - 20 * np.log10(spec.bound.value)


@settings(max_examples=60, deadline=None)
@given(integ=st.integers(0, 2), unstable=st.booleans(), biproper=st.booleans(),
       k=st.floats(0.1, 10.0), a=st.floats(0.5, 5.0), g=st.floats(0.1, 10.0), c_int=st.integers(0, 1))
def test_limits_match_direct_evaluation_far_beyond_every_scale(integ, unstable, biproper, k, a, g, c_int):
    # plant k (s + 2)^b / ((s -+ a) s^integ); controller g (s + 1) / ((s + 3) s^c_int)
    num = np.polymul([k], [1.0, 2.0]) if biproper else np.array([k])
    den = np.polymul([1.0, a if not unstable else -a], np.r_[1.0, np.zeros(integ)])
    if biproper and integ == 0:
        num = np.array([k, 2 * k])
    nc, dc = np.array([g, g]), np.polymul([1.0, 3.0], np.r_[1.0, np.zeros(c_int)])
    rows = [(num, den, 0.0)]
    for spec in SPECS:
        lim = spec_limits(spec, rows, (nc, dc))
        for end, w in (("0", np.array([1e-7, 1e-8])), ("inf", np.array([1e8, 1e9]))):
            m = _margin_at(spec, num, den, 0.0, nc, dc, w)
            want = lim[end][0]
            if math.isinf(want):
                # a monomial: the margin keeps growing (or falling) by its slope, about 20 q dB a decade
                assert np.sign(m[1] - m[0]) == np.sign(want) or abs(m[1] - m[0]) > 5.0
            elif np.isfinite(m).all():
                assert m[1] == pytest.approx(want, abs=1e-4), (spec.kind, end)


def test_biproper_loop_with_a_delay_takes_the_worst_phase_at_infinity():
    # L = 0.5 e^{-s}: |T| sweeps [0.5/1.5, 0.5/0.5] as omega grows; the limit is the supremum, |T| -> 1
    rows = [(np.array([0.5]), np.array([1.0]), 1.0)]
    lim = spec_limits(qft.RobustStability(1.0), rows, (np.array([1.0]), np.array([1.0])))
    assert lim["inf"][0] == pytest.approx(0.0, abs=1e-12)
    w = np.linspace(1e4, 1e4 + 20, 200001)
    assert _margin_at(qft.RobustStability(1.0), [0.5], [1.0], 1.0, [1.0], [1.0], w).max() == pytest.approx(0.0,
                                                                                                           abs=1e-6)
    # |S| -> sup 1/(1 - 0.5) = 2 (6.02 dB over 1)
    assert spec_limits(qft.Sensitivity(1.0), rows, (np.array([1.0]), np.array([1.0])))["inf"][0] == \
        pytest.approx(20 * math.log10(2.0))


def test_tracking_spread_limits():
    lo, up = control.tf([1.0], [1.0, 1.0]), control.tf([2.0], [1.0, 1.0])     # |Tu/Tl| = 2 (6.02 dB) at every w
    spec = qft.Tracking(lo, up)
    rows = [(np.array([k]), np.array([1.0, 1.0, 0.0]), 0.0) for k in (1.0, 3.0)]     # type 1: T(0) = 1 for both
    lim = spec_limits(spec, rows, (np.array([1.0]), np.array([1.0])))
    assert lim["0"][0] == pytest.approx(-20 * math.log10(2.0), abs=1e-9)       # no spread at DC
    # at infinity T_k ~ k / s^2: a spread of 20 log10 3 = 9.54 dB against 6.02 dB
    assert lim["inf"][0] == pytest.approx(20 * math.log10(3.0) - 20 * math.log10(2.0), abs=1e-9)


def test_end_values():
    assert end_value_db(np.array([0.0]), np.array([-1]), "0")[0] == math.inf
    assert end_value_db(np.array([0.0]), np.array([-1]), "inf")[0] == -math.inf
    assert end_value_db(np.array([math.log(10.0)]), np.array([0]), "0")[0] == pytest.approx(20.0)


@pytest.mark.parametrize("spec, structure, end, forced", [
    (qft.Sensitivity(0.5), (1, 1, 0), "inf", 20 * math.log10(2.0)),          # |S| -> 1 (strictly proper loop)
    (qft.RobustStability(0.9), (1, 1, 0), "0", -20 * math.log10(0.9)),       # |T| -> 1 (plant integrator)
    (qft.NoiseRejection(0.5), (0, 1, 0), "0", 20 * math.log10(2.0)),
])
def test_structural_violations_name_the_spec_and_the_limit(spec, structure, end, forced):
    rows = [(np.array([k]), np.array([1.0, a, 0.0]), 0.0) for k in (1.0, 5.0) for a in (1.0, 3.0)]
    bad = structural_violations([spec], rows, qft.ControllerStructure(*structure))
    assert len(bad) == 1 and bad[0].end == end and bad[0].kind == spec.kind
    assert bad[0].margin_db == pytest.approx(forced, abs=1e-9)
    assert ("omega -> 0" if end == "0" else "omega -> inf") in bad[0].message()


def test_no_structural_violation_where_a_controller_can_meet_the_limit():
    rows = [(np.array([1.0]), np.array([1.0, 1.0, 0.0]), 0.0)]
    ok = [qft.RobustStability(1.2), qft.Sensitivity(1.5), qft.Sensitivity(0.5, omega=[1.0]),
          qft.InputDisturbance(0.5), qft.ControlEffort(10.0)]
    assert structural_violations(ok, rows, qft.ControllerStructure(1, 1)) == []
    # with an integrator in the controller, |G/(1+L)| -> 1/|P(0)| for a type-0 plant: 1/2 > 0.3
    rows0 = [(np.array([2.0]), np.array([1.0, 1.0]), 0.0)]
    bad = structural_violations([qft.ControlEffort(0.3)], rows0, qft.ControllerStructure(0, 0, integrators=1))
    assert len(bad) == 1 and bad[0].end == "0" and bad[0].margin_db == pytest.approx(20 * math.log10(0.5 / 0.3))


def test_synthesis_reports_a_limit_infeasibility_before_any_solve():
    p = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 5), "a": (1, 3)})
    ts = qft.TemplateSet.from_plant(p, [0.1, 1, 10], points=3)
    res = qft.synthesize(ts, [qft.RobustStability(1.2), qft.Sensitivity(0.5)], qft.ControllerStructure(1, 1),
                         raise_on_failure=False)
    assert res.status == qft.synthesis.Status.INFEASIBLE and res.n_solves == 0
    assert "sensitivity" in res.message and "omega -> inf" in res.message
    assert res.binding[0]["omega"] == math.inf and (res.n_starts, res.rounds) == (0, 0) and res.proof


# ---------------------------------------------------------------------------------------
# Order limits: the closed-loop function's power of omega is fixed by the structure, the weight's
# falls off faster, so every gain fails; checked against the margin of random controllers
# ---------------------------------------------------------------------------------------
_W0 = control.tf([0.5, 0.0], [1.0, 2.0])               # zero at DC: ~ 0.25 omega
_W00 = control.tf([1.0, 0.0, 0.0], [1.0, 2.0, 1.0])    # double zero at DC: ~ omega^2
_WINF = control.tf([1.0], [1.0, 1.0])                  # ~ 1/omega at infinity


@pytest.mark.parametrize("spec, plant, structure, end, forced", [
    (qft.InputDisturbance(_W0), "k/(s*(s+a))", qft.ControllerStructure(1, 1), "0", True),     # |PS| -> 1/G(0)
    (qft.InputDisturbance(_W0), "k/(s*(s+a))", qft.ControllerStructure(1, 1, integrators=1), "0", False),
    (qft.Sensitivity(_W00), "k/(s*(s+a))", qft.ControllerStructure(1, 1), "0", True),         # |S| ~ omega/k
    (qft.Sensitivity(_W00), "k/(s*(s+a))", qft.ControllerStructure(1, 1, integrators=1), "0", False),
    (qft.ControlEffort(_WINF), "k/(s+a)", qft.ControllerStructure(1, 1), "inf", True),        # |G S| -> k_hf
    (qft.ControlEffort(_WINF), "k/(s+a)", qft.ControllerStructure(1, 2), "inf", False),
])
def test_order_limits_against_random_controllers(spec, plant, structure, end, forced):
    p = qft.UncertainPlant.from_expression(plant, {"k": (1, 3), "a": (1, 2)})
    ts = qft.TemplateSet.from_plant(p, [1.0], points=2)
    rows = [(np.asarray(ts.models.num[i], float), np.asarray(ts.models.den[i], float), 0.0)
            for i in range(ts.n_plants)]
    got = structural_violations([spec], rows, structure)
    assert bool(got) == forced
    if forced:
        assert got[0].end == end and math.isinf(got[0].margin_db) and "for any gain" in got[0].reason
        assert "grows without bound" in got[0].message()
    # brute force: random controllers of the structure; the margin far out grows (forced) or can be met
    rng = np.random.default_rng(0)
    w_far = np.array([1e-5, 1e-7]) if end == "0" else np.array([1e5, 1e7])
    P = ts.models.freqresp(w_far)[:, 0]
    met_somewhere = False
    for _ in range(40):
        zs = -rng.uniform(0.1, 10, structure.zeros)
        ps = -rng.uniform(0.1, 10, structure.poles)
        k = 10 ** rng.uniform(-2, 4)
        G = k * control.tf(np.poly(zs), np.polymul(np.poly(ps), np.r_[1.0, np.zeros(structure.integrators)]))
        Gv = np.array([complex(G(1j * w)) for w in w_far])
        m = spec.margin_db(w_far, (Gv * P)[:, None], P[:, None], Gv[:, None])[:, 0]
        if forced:
            assert m[1] > m[0] + 30 and m[0] > 0            # >= 40 dB per two decades: diverges
        met_somewhere |= bool(np.all(m <= 0))
    assert met_somewhere or forced
