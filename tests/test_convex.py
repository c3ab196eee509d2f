"""The convex backend (qftopt.synthesis.convex): one step against a hand solution, the preservation
of feasibility and stability along a run, the basis, and the driver contract. The conformance suite
(every catalogue problem on both backends) is in test_synthesis.py (parametrized over BACKENDS)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.exceptions import InputError
from qftopt.problem import DesignProblem, build_pool
from qftopt.synthesis import convex as cx
from qftopt.synthesis.starts import scored_starts

sys.path.insert(0, str(Path(__file__).resolve().parent))
from problems import CATALOGUE  # noqa: E402


def test_basis_round_trip_and_hf_gain():
    b = cx.FixedPoleBasis([-1.0, -10.0, -100.0], 2, omega=np.geomspace(0.1, 1000, 30))
    num = np.array([3.0, 33.0, 30.0])                 # 3 (s + 1)(s + 10)
    y = b.coefficients_of(num)
    assert np.allclose(b.numerator(y), num)
    assert math.isclose(b.hf_gain(y), 3.0)
    w = np.array([0.3, 7.0])
    G = control.tf(num, b.den)
    assert np.allclose(b.response(w) @ y, G(1j * w))
    # pairs: a basis polynomial of every degree, all monic
    bp = cx.FixedPoleBasis([-1 + 2j, -1 - 2j, -5.0], 3)
    assert [q.size for q in bp.q] == [1, 2, 3, 4] and all(q[0] == 1 for q in bp.q)


def test_one_step_matches_the_hand_solution():
    """One plant P = 1 at one frequency w = 1, G = c/(s + 2), the sensitivity spec |1/(1+L)| <= W:
    the programme is the LP  min c  s.t.  Re(conj(u0)(1 + c a)) >= 1/(beta W),  |c - c0| <= rho c0
    (a = 1/(j + 2), u0 = (1 + c0 a)/|1 + c0 a|), solved here by hand."""
    W, w, p = 0.5, 1.0, 2.0
    ts = qft.TemplateSet.from_frd([w], np.array([[1.0 + 0j]]))
    prob = DesignProblem(ts, [qft.Sensitivity(W)], qft.ControllerStructure(0, 1), stability=False)
    basis = cx.FixedPoleBasis([-p], 0, omega=prob.pool.omega)
    c0 = 20.0
    y0 = basis.coefficients_of([c0])
    opts = cx.ConvexOptions(max_iter=1, rho0=0.9, gain_scan=False)       # exactly one step from y0
    out = cx.scp(prob, basis, y0, options=opts, backoff_db=0.01)
    step = out.history[1]
    a = 1.0 / (1j * w + p)
    u0 = (1 + c0 * a) / abs(1 + c0 * a)
    beta = 10 ** (-0.01 / 20)
    c_lin = (1 / (beta * W) - np.real(np.conj(u0))) / np.real(np.conj(u0) * a)
    c_hand = max(c_lin, (1 - 0.9) * c0)
    assert c_lin > (1 - 0.9) * c0                      # the spec binds, not the trust region
    assert step.accepted
    assert math.isclose(step.hf_gain, c_hand, rel_tol=1e-6)
    # the tangent is an inner approximation: the new point meets the spec, with the backoff
    assert abs(1 + c_hand * a) >= 1 / (beta * W) - 1e-9


def _start(case_name: str, placement: int = 0):
    case = [c for c in CATALOGUE if c.name == case_name][0]
    ts, specs, st = case.build()
    pool = build_pool(ts, specs, per_decade=20)
    real = qft.ControllerStructure(st.zeros, st.poles, st.integrators, complex_pairs=False)
    prob = DesignProblem(ts, specs, real, pool=pool)
    x = scored_starts(prob)[placement][2]
    num, den = real.polynomials(x)
    basis = cx.FixedPoleBasis(np.roots(den), st.zeros, omega=pool.omega)
    return ts, specs, prob, basis, basis.coefficients_of(num)


@pytest.mark.parametrize("case_name, placement, moving", [("servo_lead_lag", 0, False), ("first_order_lag", 0, False),
                                                          ("first_order_lag", 3, False), ("servo_lead_lag", 0, True),
                                                          ("first_order_lag", 3, True)])
def test_every_accepted_iterate_is_stable_and_stays_feasible(case_name, placement, moving):
    """Along a whole run, checked independently of the backend's own measurements: closed-loop poles
    by python-control for every template plant, pool margins by DesignProblem.margins of the
    ControllerStructure the iterate maps to. After the first feasible iterate, every accepted one
    is feasible; every accepted iterate is stable; k_hf never rises in phase 2. With fixed poles
    and with poles that move (``pole_range``: the denominator changes along the run)."""
    ts, specs, prob, basis, y0 = _start(case_name, placement)
    lo, hi = prob.omega_band
    rng = (0.01 * lo, 10 * hi)
    out = cx.scp(prob, basis, y0, zero_range=rng, pole_range=rng if moving else None)
    assert out.feasible and len(out.history) > 2
    accepted = [it for it in out.history if it.accepted]
    if moving:
        assert len({tuple(np.round(it.den, 9)) for it in accepted}) > 1     # the poles did move
    feasible_seen = False
    last_k = math.inf
    for it in accepted:
        num, den = it.num, it.den
        G = control.tf(num, den)
        for k in range(ts.n_plants):
            assert np.max(control.feedback(G * ts.models.tf(k), 1).poles().real) < 0
        st, x = cx.to_structure(num, den)
        worst = prob.worst_margin(x) if st == prob.structure else DesignProblem(
            prob.templates, prob.specs, st, pool=prob.pool).worst_margin(x)
        if feasible_seen:
            assert worst <= -0.01 + 1e-4              # feasible, with (almost all of) the backoff
            assert it.phase == 2 and it.hf_gain <= last_k * (1 + 1e-9)
            last_k = it.hf_gain
        elif it.merit <= 1e-6:                        # the backend's own verdict: feasible with the backoff
            assert worst <= -0.01 + 1e-4
            feasible_seen, last_k = True, it.hf_gain
    assert feasible_seen
    assert math.isclose(out.hf_gain, accepted[-1].hf_gain)
    assert np.allclose(out.den, accepted[-1].den)


def test_unstable_start_is_refused():
    ts, specs, prob, basis, y0 = _start("servo_lead_lag")
    # a large negative-feedback gain with these poles destabilizes some plant? use a sign flip instead
    out = cx.scp(prob, basis, -y0)
    assert not out.feasible and "start" in out.message


def test_convex_backend_contract():
    ts, specs, st = CATALOGUE[0].build()
    res = qft.synthesize(ts, specs, st, backend="convex", options={"convex": {"placements": 2,
                                                                              "pole_search": False}})
    assert res.success and res.backend == "convex"
    assert res.verification.success and res.verification.stable
    d = res.to_dict()
    assert d["backend"] == "convex" and d["controller"]["num"]
    with pytest.raises(InputError, match="hf_gain only"):
        qft.synthesize(ts, specs, st, backend="convex", objective="noise")
    with pytest.raises(InputError, match="unknown convex option"):
        qft.synthesize(ts, specs, st, backend="convex", options={"convex": {"max_iters": 3}})


def test_start_in_basis_is_exact_and_the_limit_never_rises():
    """The high-order start represents the low-order design exactly (the added poles are cancelled);
    the limit design is verified independently on the whole axis and is no worse than its start."""
    from qftopt.synthesis.limit import start_in_basis

    ts, specs, st = CATALOGUE[0].build()
    low = qft.synthesize(ts, specs, st)
    num, den = start_in_basis(low.controller, (0.1, 10.0), 6)
    w = np.logspace(-3, 4, 200)
    np.testing.assert_allclose(np.polyval(num, 1j * w) / np.polyval(den, 1j * w),
                               low.controller(1j * w).ravel(), rtol=1e-9)
    assert den.size - 1 == 6 and np.all(np.roots(den).real < 0)
    lim = qft.hf_gain_limit(ts, specs, low.controller, 6)
    assert lim.success, lim.message
    assert lim.structure.poles == 6 and lim.structure.zeros == 6 - st.relative_degree
    assert lim.hf_gain <= low.hf_gain * (1 + 1e-6)
    v = qft.verify(ts, specs, lim.controller)
    assert v.success and v.stable and v.worst_margin_db <= 0
    with pytest.raises(InputError, match="more than n_poles"):
        qft.hf_gain_limit(ts, specs, low.controller, 0)


def test_sweep_cli_writes_the_asymptote_and_the_chart(tmp_path):
    """``qftopt sweep --limit`` adds the high-order limit per relative degree, never above the best
    verified point of that relative degree, to the JSON and the chart."""
    import json

    from qftopt.cli import main

    problem = tmp_path / "servo.toml"          # the catalogue's servo_lead_lag as a problem file
    problem.write_text('[plant]\nexpression = "k/(s*(s+2))"\nparameters = { k = [1, 4] }\nnominal = { k = 1 }\n'
                       'sampling = { method = "grid", points = 4 }\n[design]\nfrequencies = [0.5, 2, 10]\n'
                       '[[specs]]\nkind = "robust_stability"\nbound = 1.3\n'
                       '[[specs]]\nkind = "sensitivity"\nbound = 0.5\nfrequencies = [0.5]\n')
    out, png = tmp_path / "sweep.json", tmp_path / "sweep.png"
    assert main(["sweep", str(problem), "--orders", "0/1,1/1", "--limit", "4", "--json", str(out),
                 "--plot", str(png)]) == 0
    d = json.loads(out.read_text())
    ok = [p for p in d["points"] if p["success"]]
    assert ok and d["asymptote"]
    for a in d["asymptote"]:
        same = [p["hf_gain"] for p in ok if p["poles"] - p["zeros"] == a["relative_degree"]]
        assert a["success"] and a["hf_gain"] <= min(same) * (1 + 1e-6)
    assert png.stat().st_size > 1000


def test_a_structure_without_pairs_keeps_real_poles_and_its_structure():
    """complex_pairs=False: the convex backend never returns a complex pole (its moving pole pairs keep
    a damping of at least 1) and the reported structure is the one asked for. Without the restriction
    this problem's best 1/2 design has the poles -9.09 +- 23.0j and the structure flips to a pair."""
    p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    ts = qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4)
    st = qft.ControllerStructure(1, 2, complex_pairs=False)
    res = qft.synthesize(ts, [qft.RobustStability(1.2), qft.Sensitivity(0.1, omega=[0.5])], st, backend="convex")
    assert res.success and res.verification.success
    poles = np.roots(res.controller.den[0][0])
    assert np.all(np.abs(poles.imag) <= 1e-6 * np.abs(poles)), poles
    assert res.structure == st and res.to_dict()["structure"] == st.to_dict()
    zeros = np.roots(res.controller.num[0][0])
    assert np.all(np.abs(zeros.imag) <= 1e-6 * np.maximum(1.0, np.abs(zeros))), zeros
    assert cx.pair_damping(cx.ConvexOptions(real_poles=True))[0] == 1.0


def test_to_structure_refuses_complex_roots_for_a_structure_without_pairs():
    st, _ = cx.to_structure([1.0, 2.0], [1.0, 3.0, 2.0], complex_pairs=False)
    assert st.complex_pairs is False and (st.zero_pairs, st.pole_pairs) == (0, 0)
    with pytest.raises(InputError, match="complex_pairs=False"):
        cx.to_structure([1.0], [1.0, 1.0, 1.0], complex_pairs=False)
    assert cx.to_structure([1.0], [1.0, 1.0, 1.0])[0].pole_pairs == 1
