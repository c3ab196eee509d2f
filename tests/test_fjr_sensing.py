"""Spring-torque sensing of the FJR composite law: a torque sensor or link and motor encoders.

With encoders the law forms ``z_hat = k_nominal (q1 - q2) = rho z``, ``rho = k_nominal / k``
(issue 9, point 5).  Checked here: torque sensing is the default and unchanged; encoders equal
torque sensing when the true stiffness is the nominal one; the encoder LTIE against independent
computations (the linear loop and its simulation for g = 0, a small-amplitude simulation with
gravity, and the LTIE's exact inverse dynamics on a large-amplitude nonlinear simulation); bad
values raise.
"""
from __future__ import annotations

import control
import numpy as np
import pytest

from qftopt.exceptions import InputError
from qftopt.fjr import (
    SENSINGS,
    FJRParameters,
    composite_slow_plant,
    composite_terms,
    ltie_templates,
    paper_design,
    paper_family,
    paper_problem,
    sensing_gain,
    simulate,
)
from qftopt.fjr.equivalent import (
    LTIEFamily,
    _cancelling_rhp_pair,
    _multiplier_values,
    _without_cancelling_rhp_pairs,
    composite_multipliers,
)

NOMINAL = FJRParameters()
#: the issue's worst corner: I +10 %, J, m, L -10 %, eps +10 % (true k = 90.9; the law uses 100)
CORNER = NOMINAL.perturbed(I=0.1, J=-0.1, m=-0.1, L=-0.1, eps=0.1)
#: mismatched in everything but the stiffness
SAME_K = NOMINAL.perturbed(I=0.1, J=-0.1, m=0.1, L=-0.1)
#: the automatic 2/2 design of `qftopt fjr` (report.json)
G_AUTO = control.tf([2840.4476557084295, 10777.909168605796, 29864.314556679437],
                    [1.0, 50.28844787294892, 0.20375937543315978])
D_AUTO = 2840.4476557084295
_D = paper_design()
F1, F3 = _D["F1"], _D["F3"]
W = np.array([0.1, 1.0, 8.0, 50.0, 500.0])


def _on_grid(sim, tt: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values of sim.q1 and y at the simulation times that lie on the grid tt."""
    idx = np.clip(np.searchsorted(tt, sim.t), 0, tt.size - 1)
    ok = np.abs(tt[idx] - sim.t) < 1e-12
    return sim.q1[ok], np.asarray(y)[idx[ok]]


# ------------------------------------------------------------------ the option

def test_sensing_gain():
    assert SENSINGS == ("torque", "encoders")
    assert sensing_gain(CORNER, NOMINAL, "torque") == 1.0
    assert sensing_gain(CORNER, NOMINAL, "encoders") == pytest.approx(1.1, rel=1e-14)
    assert sensing_gain(SAME_K, NOMINAL, "encoders") == 1.0
    soft = NOMINAL.perturbed(eps=-0.1)                       # stiffer robot: z_hat under-reads
    assert sensing_gain(soft, NOMINAL, "encoders") == pytest.approx(0.9, rel=1e-14)


_CALLS = {
    "sensing_gain": lambda v: sensing_gain(CORNER, NOMINAL, v),
    "composite_terms": lambda v: composite_terms(NOMINAL, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0,
                                                 sensing=v, params=CORNER),
    "composite_slow_plant": lambda v: composite_slow_plant(CORNER, NOMINAL, sensing=v),
    "composite_multipliers": lambda v: composite_multipliers(CORNER, sensing=v),
    "LTIEFamily": lambda v: LTIEFamily(np.array([10.0]), (CORNER,), sensing=v),
    "paper_family": lambda v: paper_family(a_points=1, sensing=v),
    "ltie_templates": lambda v: ltie_templates([8.0], a_points=1, fit=False, sensing=v),
    "paper_problem": lambda v: paper_problem(a_points=1, fit=False, sensing=v),
    "simulate": lambda v: simulate(100.0, 1.0, "step", t_final=0.01, sensing=v),
}


@pytest.mark.parametrize("where", sorted(_CALLS))
@pytest.mark.parametrize("bad", ["encoder", "Torque", "", None, 1])
def test_bad_sensing_raises(where, bad):
    with pytest.raises(InputError, match=f"sensing must be 'torque' or 'encoders', got {bad!r}"):
        _CALLS[where](bad)


def test_encoders_need_the_true_parameters_in_composite_terms():
    with pytest.raises(InputError, match="params"):
        composite_terms(NOMINAL, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, sensing="encoders")


# ------------------------------------------------------- torque sensing unchanged

def test_torque_sensing_is_the_default_and_unchanged():
    # regression anchor: paper_family(a_points=3) at 8 and 100 rad/s before `sensing` existed
    fam, _ = paper_family(a_points=3)
    P = fam.response(np.array([8.0, 100.0]))
    before = {0: (-0.008341744671052982 - 3.096215857448276e-05j, -5.002424278877285e-05 + 7.893116343063534e-10j),
              38: (-0.009322410808359806 - 0.00019492857439408687j, -6.070413578292481e-05 - 6.562060131182749e-06j),
              97: (-0.007757750065510776 - 0.00010861971642527597j, -4.571040596463671e-05 - 2.3676210669805558e-07j)}
    for j, vals in before.items():
        np.testing.assert_allclose(P[:, j], vals, rtol=1e-12)
    # explicit "torque" is the default, bit for bit
    fam_t, _ = paper_family(a_points=3, sensing="torque")
    assert np.array_equal(fam_t.response(np.array([8.0, 100.0])), P)
    for acc in ("true", "model"):
        a = composite_slow_plant(CORNER, NOMINAL, controller_feedthrough=D_AUTO, acceleration=acc)
        b = composite_slow_plant(CORNER, NOMINAL, controller_feedthrough=D_AUTO, acceleration=acc,
                                 sensing="torque")
        assert np.array_equal(a.num[0][0], b.num[0][0]) and np.array_equal(a.den[0][0], b.den[0][0])
    a = composite_terms(NOMINAL, 0.3, 0.2, -1.0, 0.5, 2.0, 0.1, 0.3)
    b = composite_terms(NOMINAL, 0.3, 0.2, -1.0, 0.5, 2.0, 0.1, 0.3, sensing="torque", params=CORNER)
    assert a.u == b.u and a.eta == b.eta and b.z_sensed == -1.0
    s1 = simulate(G_AUTO, 0.98, "sin8", params=CORNER, t_final=0.3)
    s2 = simulate(G_AUTO, 0.98, "sin8", params=CORNER, t_final=0.3, sensing="torque")
    assert s1.sensing == s2.sensing == "torque"
    assert np.array_equal(s1.q1, s2.q1) and np.array_equal(s1.u, s2.u)


# ------------------------------------------------- encoders with the nominal stiffness

def test_encoders_equal_torque_sensing_when_the_stiffness_is_nominal():
    w = np.array([1.0, 8.0])
    fam_t = LTIEFamily(np.array([10.0, 200.0]), (NOMINAL, SAME_K, CORNER))
    fam_e = LTIEFamily(np.array([10.0, 200.0]), (NOMINAL, SAME_K, CORNER), sensing="encoders")
    Pt, Pe = fam_t.response(w), fam_e.response(w)
    same = [0, 1, 3, 4]                                       # k = k_nominal: identical
    assert np.array_equal(Pt[:, same], Pe[:, same])
    assert np.all(np.abs(Pe[:, [2, 5]] / Pt[:, [2, 5]] - 1) > 1e-3)   # eps +10 %: not
    for acc in ("true", "model"):
        a = composite_slow_plant(SAME_K, NOMINAL, controller_feedthrough=D_AUTO, acceleration=acc)
        b = composite_slow_plant(SAME_K, NOMINAL, controller_feedthrough=D_AUTO, acceleration=acc,
                                 sensing="encoders")
        np.testing.assert_allclose(b(1j * W), a(1j * W), rtol=1e-14)
    a = composite_terms(NOMINAL, 0.3, 0.2, -1.0, 0.5, 2.0, 0.1, 0.3)
    b = composite_terms(NOMINAL, 0.3, 0.2, -1.0, 0.5, 2.0, 0.1, 0.3, sensing="encoders", params=SAME_K)
    assert a.u == b.u and a.eta == b.eta
    for coordinates in ("manifold", "physical"):
        for initial in ("rest", "manifold"):
            kw = dict(params=SAME_K, t_final=0.3, coordinates=coordinates, initial=initial)
            s1 = simulate(G_AUTO, 0.98, "sin8", **kw)
            s2 = simulate(G_AUTO, 0.98, "sin8", sensing="encoders", **kw)
            np.testing.assert_allclose(s2.q1, s1.q1, rtol=0, atol=1e-13)
            np.testing.assert_allclose(s2.u, s1.u, rtol=1e-12, atol=1e-10)


# --------------------------------------------------- the encoder LTIE, independently

def test_encoder_multipliers_vectorized_equal_the_polynomials():
    fam, _ = paper_family(a_points=1, sensing="encoders")
    s = 1j * W
    MY, MS, D = _multiplier_values(fam.params, NOMINAL, s, 1.0, 1.0, "encoders")
    for j, p in enumerate(fam.params):
        my, ms, d = composite_multipliers(p, NOMINAL, sensing="encoders")
        np.testing.assert_allclose(MY[j], my(s), rtol=1e-13)
        np.testing.assert_allclose(MS[j], ms(s), rtol=1e-13)
        np.testing.assert_allclose(D[j], d(s), rtol=1e-13)
    # only fac = 1 + rho pd + J s^2/k changes: M_Y(enc) - M_Y(torque) = (rho - 1) pd I s^2
    my_t, _, d_t = composite_multipliers(CORNER, NOMINAL)
    my_e, _, d_e = composite_multipliers(CORNER, NOMINAL, sensing="encoders")
    x = np.polynomial.Polynomial([0.0, 1.0])
    np.testing.assert_allclose((my_e - my_t).coef, (0.1 * (1 + x) * CORNER.I * x ** 2).coef, atol=1e-13)
    np.testing.assert_allclose(d_e.coef, d_t.coef, rtol=0)


def test_encoder_ltie_of_gravity_free_robot_is_the_linear_composite_loop():
    """g = 0: the robot is linear, so every LTIE is q/u0 of the linear loop (composite_slow_plant,
    an independent Laplace-domain derivation), whatever the output."""
    nominal = FJRParameters(g=0.0)
    params = (nominal,) + tuple(nominal.box_corners(0.1))[::5]
    fam = LTIEFamily(np.array([10.0, 200.0]), params, nominal, sensing="encoders")
    P = fam.response(W)
    n_differ = 0
    for j, p in enumerate(params):
        ref = composite_slow_plant(p, nominal, sensing="encoders")(1j * W)
        torque = composite_slow_plant(p, nominal)(1j * W)
        n_differ += bool(np.max(np.abs(torque / ref - 1)) > 1e-3)
        for i in range(2):
            np.testing.assert_allclose(P[:, i * len(params) + j], ref, rtol=1e-9)
    assert n_differ >= len(params) - 2               # the check tells the two sensings apart


@pytest.mark.parametrize("acceleration", ["true", "model"])
def test_encoder_linear_simulation_matches_python_control(acceleration):
    """g = 0, encoders: the nonlinear simulator's q1 equals forced_response of
    F G P/(1 + G P), P = composite_slow_plant(..., sensing="encoders"); the
    torque-sensing P misses it by orders of magnitude more."""
    nominal = FJRParameters(g=0.0)
    params = nominal.perturbed(I=0.1, J=-0.1, m=-0.1, L=-0.1, eps=0.1)
    tt = np.linspace(0.0, 2.0, 20001)
    errs = {}
    for sensing in ("encoders", "torque"):
        P = composite_slow_plant(params, nominal, controller_feedthrough=D_AUTO,
                                 acceleration=acceleration, sensing=sensing)
        T = control.feedback(control.ss(G_AUTO) * control.ss(P), 1) * control.ss(F3)
        assert np.max(np.linalg.eigvals(T.A).real) < 0
        y = control.forced_response(T, tt, np.sin(8 * tt)).outputs
        errs[sensing] = y
    sim = simulate(G_AUTO, F3, "sin8", params=params, nominal=nominal, t_final=2.0,
                   acceleration=acceleration, sensing="encoders")
    q1, y_enc = _on_grid(sim, tt, errs["encoders"])
    _, y_tq = _on_grid(sim, tt, errs["torque"])
    assert q1.size == 2001
    assert np.max(np.abs(q1 - y_enc)) < 1e-6
    assert np.max(np.abs(q1 - y_tq)) > 1e-3


def test_encoder_small_amplitude_simulation_matches_the_linearized_loop():
    """With gravity, amplitude 1e-3 rad: the simulation is the linearized loop to O(amplitude^3)."""
    amp = 1e-3
    P = composite_slow_plant(CORNER, NOMINAL, sensing="encoders")
    T = control.feedback(control.ss(G_AUTO) * control.ss(P), 1) * control.ss(F3)
    tt = np.linspace(0.0, 2.0, 20001)
    y = control.forced_response(T, tt, amp * np.sin(8 * tt)).outputs
    ref = lambda t: (amp * np.sin(8 * t), amp * 8 * np.cos(8 * t), -amp * 64 * np.sin(8 * t))  # noqa: E731
    sim = simulate(G_AUTO, F3, ref, params=CORNER, t_final=2.0, sensing="encoders")
    q1, yref = _on_grid(sim, tt, y)
    assert np.max(np.abs(q1 - yref)) < 1e-5 * amp          # measured 1.6e-7 amp
    yt = control.forced_response(
        control.feedback(control.ss(G_AUTO) * control.ss(composite_slow_plant(CORNER, NOMINAL)), 1)
        * control.ss(F3), tt, amp * np.sin(8 * tt)).outputs
    _, yt = _on_grid(sim, tt, yt)
    assert np.max(np.abs(q1 - yt)) > 1e-2 * amp            # torque-sensing P: 4 % off


def _laplace(t, x, s):
    return np.array([np.trapezoid(x * np.exp(-sk * t), t) for sk in s])


@pytest.mark.parametrize("sensing", ["encoders", "torque"])
def test_ltie_inverse_dynamics_hold_on_the_nonlinear_simulation(sensing):
    """The LTIE is P = Y/U0 with U0 = (M_Y Y + M_S L[sin y]) / D (exact nonlinear inverse dynamics).
    On a nonlinear closed-loop step response from rest (|q1| up to 1.09 rad, the issue's corner),
    the simulated u0 and q1 satisfy that identity with the multipliers of the sensing simulated
    (to the trapezoid's error), not with those of the other one (8 % off)."""
    sim = simulate(G_AUTO, F1, "step", params=CORNER, sensing=sensing, t_final=6.0, dt=2e-4)
    assert np.max(np.abs(sim.q1)) > 1.0
    s = np.array([4.0, 4.0 + 2j, 4.0 + 8j, 4.0 + 20j])  # Re s = 4: the tail beyond 6 s is ~4e-11
    Q, Sq, U0 = _laplace(sim.t, sim.q1, s), _laplace(sim.t, np.sin(sim.q1), s), _laplace(sim.t, sim.u0, s)
    res = {}
    for sens in ("encoders", "torque"):
        MY, MS, D = composite_multipliers(CORNER, NOMINAL, sensing=sens)
        res[sens] = np.max(np.abs(D(s) * U0 - (MY(s) * Q + MS(s) * Sq)) / np.abs(D(s) * U0))
    other = "torque" if sensing == "encoders" else "encoders"
    assert res[sensing] < 1e-6
    assert res[other] > 0.05


def test_encoder_fits_drop_cancelling_right_half_plane_pairs():
    """A random parameter set of the verification family (k within 2 % of nominal) whose 2/4 fit of
    the encoder LTIE parks a redundant pole-zero pair at +2.3 (a spurious closed-loop pole): the
    templates' fit is free of it, as accurate, and its loop with the automatic G is stable."""
    p = NOMINAL.monte_carlo(16, rel=0.1, seed=1, include_corners=False)[14]
    assert abs(p.k / 98.2414377478924 - 1) < 1e-9
    fam = LTIEFamily(np.array([np.sqrt(2000.0)]), (p,), sensing="encoders")
    from qftopt.ltie import fit_rational

    grid = np.geomspace(1e-2, 1e4, 400)
    vals = fam.response(grid)[:, 0]
    raw = fit_rational(grid, vals, zeros=2, poles=4, stable=False)
    fit = _without_cancelling_rhp_pairs(grid, vals, raw)
    assert not _cancelling_rhp_pair(fit.num, fit.den)
    if _cancelling_rhp_pair(raw.num, raw.den):           # (as measured with this fitter)
        assert (len(fit.num), len(fit.den)) == (2, 4)
    assert fit.max_rel_error < 5e-3
    cl = control.feedback(G_AUTO * control.tf(fit.num, fit.den), 1)
    assert np.max(cl.poles().real) < 0
    # the linearized loop agrees: stable
    assert np.max(control.feedback(G_AUTO * composite_slow_plant(p, NOMINAL, sensing="encoders"),
                                   1).poles().real) < 0


# ------------------------------------------------------------- the numbers

@pytest.mark.slow
def test_automatic_design_margins_under_both_sensings():
    """Issue 9: the automatic 2/2 design meets |T| <= 1.2 under torque sensing and misses it under
    encoder sensing, by 0.14 dB at 8 rad/s (+0.15 dB at 7.1 rad/s between design frequencies), at
    a = 10, I +10 %, J, m, L -10 %, eps +10 %."""
    import qftopt as qft

    out = {}
    for sensing in ("torque", "encoders"):
        ts, specs = paper_problem(sensing=sensing)
        v = qft.verify(ts, specs, G_AUTO)
        out[sensing] = (ts, v)
    ts, v = out["torque"]
    rs = v.specs[0]
    assert rs.kind == "robust_stability" and rs.worst_margin_db <= 1e-6 and v.stable
    ts, v = out["encoders"]
    rs = v.specs[0]
    assert rs.worst_margin_db == pytest.approx(0.15, abs=0.01)
    assert 6.5 < rs.at_omega < 8.0
    assert rs.design_margins_db[8.0] == pytest.approx(0.14, abs=0.01)
    lab = dict(zip(ts.parameter_names, ts.parameters[rs.at_plant]))
    assert lab["a"] == pytest.approx(10.0)
    np.testing.assert_allclose([lab["I"], lab["J"], lab["m"], lab["L"], 1 / lab["k"]],
                               [1.1, 0.9, 0.9, 0.9, 0.011], rtol=1e-9)
