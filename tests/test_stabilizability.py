"""Plants no controller of the structure can stabilize: the exact tests against brute force, and the
synthesis answering infeasible (exit 2 from the CLI) before any solve."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qftopt as qft
from qftopt.cli import main
from qftopt.stabilizability import stabilizability_obstructions, stabilizing_gains


def _stable_by_brute_force(num, den, integrators, gains):
    dcl = np.polymul(den, np.r_[1.0, np.zeros(integrators)])
    return np.array([np.all(np.roots(np.polyadd(dcl, k * np.asarray(num, float))).real < 0) for k in gains])


@pytest.mark.parametrize("num, den, integ, expect", [
    ([1.0], [1.0, 3.0, 3.0, 1.0], 0, [(0.0, 8.0)]),            # 1/(s+1)^3: Routh k < 8
    ([1.0], [1.0, 1.0, -2.0], 0, [(2.0, np.inf)]),             # 1/((s+2)(s-1)): k > 2
    ([1.0], [1.0, 0.0, -1.0], 0, []),                          # 1/(s^2-1): no damping term, never
    ([1.0], [1.0, 1.0, 0.0], 1, []),                           # k/s * 1/(s(s+1)): s^3+s^2+k, never
    ([-1.0, 1.0], [1.0, 1.0], 0, [(0.0, 1.0)]),                # (1-s)/(s+1): (1-k)s + 1+k
    ([1.0, 1.0], [1.0, 0.0, 0.0], 0, [(0.0, np.inf)]),         # (s+1)/s^2: s^2+ks+k
])
def test_stabilizing_gains_closed_forms(num, den, integ, expect):
    got = stabilizing_gains(num, den, integ)
    assert len(got) == len(expect)
    for (a, b), (c, d) in zip(got, expect):
        assert a == pytest.approx(c, abs=1e-9) and (b == d or b == pytest.approx(d, rel=1e-9))


@settings(max_examples=60, deadline=None)
@given(coeffs=st.lists(st.floats(-3, 3).filter(lambda x: abs(x) > 0.05), min_size=2, max_size=4),
       zero=st.floats(-3, 3), integ=st.integers(0, 1))
def test_stabilizing_gains_match_a_dense_gain_scan(coeffs, zero, integ):
    """Membership of 400 log-spaced gains (away from the interval ends) agrees with the roots."""
    den = np.r_[1.0, coeffs]
    num = np.array([1.0, -zero])
    sets = stabilizing_gains(num, den, integ)
    gains = np.logspace(-3, 3, 400)
    inside = np.array([any(a < k < b for a, b in sets) for k in gains])
    ends = np.array([e for a, b in sets for e in (a, b) if 0 < e < np.inf])
    away = np.ones(gains.size, bool) if ends.size == 0 else \
        np.min(np.abs(np.log(gains[:, None] / ends[None, :])), axis=1) > 1e-3
    brute = _stable_by_brute_force(num, den, integ, gains)
    assert np.array_equal(inside[away], brute[away])


def _rows(num, den, delay=0.0):
    return [(np.array(num, float), np.array(den, float), delay)]


@pytest.mark.parametrize("num, den, delay, blocked", [
    ([1.0, -1.0], np.polymul([1, -2], [1, 1]), 0.0, True),      # zeros 1, inf enclose the pole 2
    ([1.0, -1.0], np.polymul([1, -2], [1, -3]), 0.0, False),    # two poles between 1 and inf: even
    ([1.0, -1.0, 0.0], np.polymul([1, -2], [1, 1, 1]), 0.0, True),  # zeros 0 and 1 enclose nothing; 1, inf: pole 2
    ([1.0, 2.0], np.polymul([1, -2], [1, 1]), 0.0, False),      # minimum phase: only the zero at inf
    ([2.0, 1.0], [1.0, -1.0], 0.0, False),                      # biproper (2s+1)/(s-1): no zero at inf
    ([2.0, -1.0], [1.0, -1.0], 0.0, False),                     # (2s-1)/(s-1): zero 0.5 alone
    ([2.0, -1.0], [1.0, -1.0], 0.2, True),                      # ... but a delay is a zero at +inf: 0.5, inf enclose 1
])
def test_parity_interlacing(num, den, delay, blocked):
    got = stabilizability_obstructions(_rows(num, den, delay), qft.ControllerStructure(2, 3))
    assert bool(got) == blocked
    if blocked:
        assert got[0].test == "parity interlacing" and "parity interlacing" in got[0].reason


def test_parity_interlacing_second_case_has_the_pole_between_zero_3_and_nothing():
    # (s-3)/((s-2)(s+1)): zeros 3 and inf; the pole 2 is below 3, so between 3 and inf nothing: stabilizable
    assert not stabilizability_obstructions(_rows([1.0, -3.0], np.polymul([1, -2], [1, 1])),
                                            qft.ControllerStructure(2, 3))


def test_integrator_on_a_plant_zero_at_the_origin_is_an_unstable_cancellation():
    rows = _rows([1.0, 0.0], [1.0, 3.0, 2.0])                   # s/((s+1)(s+2))
    assert not stabilizability_obstructions(rows, qft.ControllerStructure(1, 1))
    got = stabilizability_obstructions(rows, qft.ControllerStructure(1, 1, integrators=1))
    assert got and got[0].test == "integrator cancellation"


def test_pure_gain_needs_one_gain_for_every_plant():
    # 1/((s+1)^3) needs k < 8, 1/((s+2)(s-1)) needs k > 2: k in (2, 8) works for both ...
    both = _rows([1.0], [1.0, 3.0, 3.0, 1.0]) + _rows([1.0], [1.0, 1.0, -2.0])
    assert not stabilizability_obstructions(both, qft.ControllerStructure(0, 0))
    # ... 1/((s+5)(s-4)) needs k > 20: no common gain with k < 8
    worse = _rows([1.0], [1.0, 3.0, 3.0, 1.0]) + _rows([1.0], [1.0, 1.0, -20.0])
    got = stabilizability_obstructions(worse, qft.ControllerStructure(0, 0))
    assert got and got[0].plant == -1 and "every plant" in got[0].reason
    assert not stabilizability_obstructions(worse, qft.ControllerStructure(1, 1))    # a lead is not refused


def test_synthesis_refuses_an_unstabilizable_plant_before_any_solve():
    plant = qft.UncertainPlant.from_expression("k*(s-1)/((s-a)*(s+1))", {"k": (1, 2), "a": (2, 3)})
    ts = qft.TemplateSet.from_plant(plant, [0.5, 1.0, 5.0], points=3)
    res = qft.synthesize(ts, [qft.RobustStability(1.5)], qft.ControllerStructure(2, 3), raise_on_failure=False)
    assert res.status is qft.Status.INFEASIBLE and res.n_solves == 0 and res.controller is None
    assert "nominal, k=1.5, a=2.5" in res.message and "parity interlacing" in res.message
    with pytest.raises(qft.SynthesisError, match="parity interlacing"):
        qft.synthesize(ts, [qft.RobustStability(1.5)], qft.ControllerStructure(2, 3))


def test_synthesis_of_a_stabilizable_unstable_plant_is_not_refused():
    # k/(s^2 - a): no gain stabilizes it (refused for 0/0), a lead does (designed and verified for 1/1)
    plant = qft.UncertainPlant.from_expression("k/(s**2-a)", {"k": (1, 2), "a": (1, 3)})
    ts = qft.TemplateSet.from_plant(plant, [0.5, 1.0, 5.0], points=3)
    spec = [qft.RobustStability(1.5)]
    gain = qft.synthesize(ts, spec, qft.ControllerStructure(0, 0), raise_on_failure=False)
    assert gain.status is qft.Status.INFEASIBLE and gain.n_solves == 0 and "root-locus" in gain.message
    lead = qft.synthesize(ts, spec, qft.ControllerStructure(1, 1))
    assert lead.success and lead.verification.success and lead.verification.stable


def test_cli_unstabilizable_plant_exits_2_with_a_one_line_error_then_details(tmp_path, capsys):
    f = tmp_path / "p.toml"
    f.write_text('[plant]\nexpression = "k*(s-1)/((s-a)*(s+1))"\nparameters = { k = [1, 2], a = [2, 3] }\n'
                 '[design]\nfrequencies = [0.5, 1, 5]\n[[specs]]\nkind = "robust_stability"\nbound = 1.5\n'
                 '[controller]\nzeros = 2\npoles = 3\n')
    assert main(["design", str(f)]) == 2
    err = capsys.readouterr().err.rstrip().splitlines()
    assert err[0].startswith("qftopt: error: no controller can meet the specs: plant") and len(err[0]) < 200
    assert "(nominal, k=1.5, a=2.5)" in err[0] and "parity interlacing" in err[0]
    assert "real unstable pole (2.5)" in err[1] and err[1].startswith("  why: ")       # the details after


def test_vectorized_parity_screen_agrees_with_the_per_plant_test():
    """parity_violations (batched roots, Horner signs) flags exactly the plants the per-plant test
    words an obstruction for, on random plants of mixed degrees, with delays and integrators."""
    from qftopt.stabilizability import _parity, parity_violations

    rng = np.random.default_rng(7)
    rows = []
    for _ in range(400):
        nz, npl = rng.integers(0, 3), rng.integers(1, 4)
        num = np.poly(rng.uniform(-3, 3, nz)) * rng.choice([-1.0, 1.0]) if nz else np.array([rng.uniform(0.5, 2)])
        den = np.poly(rng.uniform(-3, 3, npl))
        rows.append((num, den, float(rng.choice([0.0, 0.1]))))
    for integ in (0, 1):
        want = [i for i, (n, d, t) in enumerate(rows) if _parity(n, d, t, integ) is not None]
        assert parity_violations(rows, integ).tolist() == want
    assert 20 < len(want) < 380                                     # both verdicts occur
