"""Tests of the FJR under a sampled slow controller (issue 19, point 5).

The sampled simulation (qftopt.fjr.simulate with a discrete controller) against: the
continuous simulation as T -> 0, a plain-Python period-by-period solve_ivp integration of the
hand-written robot and law, python-control's discrete closed loop on the ZOH of the linear
plant (g = 0), and the brute-force limit of a smoothed jump of u0.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete

from qftopt.discretize import discretize_controller
from qftopt.exceptions import InputError
from qftopt.fjr.model import FJRParameters, composite_slow_plant
from qftopt.fjr.paper import paper_design
from qftopt.fjr.simulate import _sampled_robot, simulate, simulate_sampled

# The automatic 2/2 design of `qftopt fjr` (docs/fjr.md section 4.2; benchmarks/results/synthesis.json).
G_AUTO = control.tf(2840.4476557084295 * np.real(np.poly([-1.897220170022409 + 2.6295440821877003j,
                                                          -1.897220170022409 - 2.6295440821877003j])),
                    np.poly([-50.28439573366276, -0.004052139286159376]))
F3 = paper_design()["F3"]
MISMATCH = FJRParameters().perturbed(I=0.1, J=-0.1, eps=0.1)


def _at_instants(sim, T: float, n: int) -> np.ndarray:
    """q1 at t = kT, k = 0..n-1 (q1 is continuous: either side of a duplicated instant)."""
    idx = np.searchsorted(sim.t, T * np.arange(n) - 1e-12 * T)
    assert np.allclose(sim.t[idx], T * np.arange(n), rtol=0, atol=1e-12)
    return sim.q1[idx]


# ------------------------------------------------------------- convergence to the continuous loop

def test_sampled_simulation_converges_to_the_continuous_one_as_T_shrinks():
    """Tustin of G and F3 at T -> 0: the sampled loop tends to the continuous one, at first order in T."""
    t_final = 2.0
    cont = simulate(G_AUTO, F3, "sin8", t_final=t_final)
    errs, de2 = [], []
    for T in (2e-3, 1e-3, 5e-4):
        sim = simulate(discretize_controller(G_AUTO, T, "tustin"), discretize_controller(F3, T, "tustin"),
                       "sin8", t_final=t_final)
        n = int(round(t_final / T))
        tk = T * np.arange(n)
        errs.append(float(np.max(np.abs(_at_instants(sim, T, n) - np.interp(tk, cont.t, cont.q1)))))
        de2.append(abs(sim.metrics()["e2"] - cont.metrics()["e2"]))
    print("max |q1_sampled - q1_continuous| at T = 2, 1, 0.5 ms:", errs, "|de2|:", de2)
    # measured 3.8e-3, 1.9e-3, 9.5e-4 rad: the half-period delay of the hold, O(T)
    assert errs[2] < 1.2e-3
    for a, b in zip(errs, errs[1:]):
        assert 1.8 < a / b < 2.2
    assert de2[0] > de2[1] > de2[2]


# ------------------------------------------------------------- independent period-by-period solve_ivp

def _hand_law_rhs(p: FJRParameters, n: FJRParameters, u0: float, ref, du0: float = 0.0, ddu0: float = 0.0):
    """Spong's robot in (q1, q1', q2, q2') closed by the composite law with a held u0 (and the law's held
    u0', u0''), by hand."""
    gc = n.m * n.g * n.L / n.I
    S = 1 / n.I + 1 / n.J
    Bh = 1 / n.J
    mgl = p.m * p.g * p.L

    def f(t, x):
        q, dq, q2, dq2 = x[:4]
        z = p.k * (q - q2)
        dz = p.k * (dq - dq2)
        ddq = -(mgl * np.sin(q) + z) / p.I
        h0 = -(gc * np.sin(q) + Bh * u0) / S
        dh0 = -(gc * np.cos(q) * dq + Bh * du0) / S
        ddh0 = -(gc * (np.cos(q) * ddq - np.sin(q) * dq ** 2) + Bh * ddu0) / S
        u = (z - h0) + (dz - dh0) + u0 + (1 / n.k) * (-ddh0 / Bh)
        return [dq, ddq, dq2, (z + u) / p.J, (ref(t) - q) ** 2]

    return f


def _difference_equation(G: control.TransferFunction):
    """A stepping function e[k] -> y[k] of the transfer function in z (direct form)."""
    num = np.trim_zeros(np.asarray(G.num[0][0], float), "f")
    den = np.asarray(G.den[0][0], float)
    num = np.concatenate([np.zeros(den.size - num.size), num]) / den[0]
    den = den / den[0]
    ein, yout = [0.0] * den.size, [0.0] * den.size

    def step(e: float) -> float:
        ein.insert(0, e)
        ein.pop()
        y = sum(num[i] * ein[i] for i in range(den.size)) - sum(den[i] * yout[i - 1] for i in range(1, den.size))
        yout.insert(0, y)
        yout.pop()
        return y

    return step


@pytest.mark.parametrize("params, derivatives, t_final", [
    (FJRParameters(), "impulsive", 0.6),
    (MISMATCH, "held", 0.3),
    (MISMATCH, "differences", 0.6),
])
def test_sampled_simulation_against_solve_ivp_period_by_period(params, derivatives, t_final):
    """Nominal robot with the impulsive jump (z += dh0, derived by hand), a mismatched one held."""
    T = 2e-3
    nom = FJRParameters()
    Gd = discretize_controller(G_AUTO, T, "tustin")
    Fd = discretize_controller(F3, T, "zoh")
    sim = simulate(Gd, Fd, "sin8", params=params, t_final=t_final, derivatives=derivatives, rtol=1e-12,
                   atol=1e-12)
    ctrl, pre = _difference_equation(Gd), _difference_equation(Fd)
    ref = lambda t: np.sin(8 * t)  # noqa: E731
    x = np.zeros(5)
    u_prev = u_prev2 = 0.0
    q_inst = []
    n = int(round(t_final / T))
    for k in range(n):
        q_inst.append(x[0])
        u0 = ctrl(pre(np.sin(8 * k * T)) - x[0])
        if derivatives == "impulsive" and k > 0:
            dh0 = -(1 / nom.J) * (u0 - u_prev) / (1 / nom.I + 1 / nom.J)
            x[2] -= dh0 / params.k                        # the spring torque follows the manifold
        d1, d2 = ((u0 - u_prev) / T, (u0 - 2 * u_prev + u_prev2) / T**2) if derivatives == "differences" else (0, 0)
        sol = solve_ivp(_hand_law_rhs(params, nom, u0, ref, d1, d2), (k * T, (k + 1) * T), x, method="DOP853",
                        rtol=1e-12, atol=1e-14)
        assert sol.status == 0
        x = sol.y[:, -1]
        u_prev, u_prev2 = u0, u_prev
    q_ref = np.array(q_inst)
    dev = np.max(np.abs(_at_instants(sim, T, n) - q_ref))
    print(f"{derivatives}: max |q1 - q1_solve_ivp| = {dev:.2e} rad over {n} periods; e2 {sim.e2_quadrature:.8f} "
          f"vs {np.sqrt(x[4]):.8f}")
    # measured 4e-11 (nominal, impulsive) and 1e-11 (mismatched, held); the default tolerances
    # (1e-10) restarted every period give 2.7e-8 in the first case
    assert dev < 1e-9
    assert sim.e2_quadrature == pytest.approx(np.sqrt(x[4]), rel=1e-7)


# ------------------------------------------------------------- linear robot: the ZOH of the linear plant

def _zoh_loop(P: control.TransferFunction, Gd, Fd, T: float, n: int) -> np.ndarray:
    """y[k] of the sampled loop G_d with the exact ZOH of P (state space, scipy), stepped by hand."""
    ss = control.ss(P)
    Ad, Bd, Cd, _, _ = cont2discrete((np.asarray(ss.A), np.asarray(ss.B), np.asarray(ss.C), np.asarray(ss.D)),
                                     T, "zoh")
    ctrl, pre = _difference_equation(Gd), _difference_equation(Fd)
    x = np.zeros(Ad.shape[0])
    y = np.zeros(n)
    for k in range(n):
        y[k] = (Cd @ x).item()
        x = Ad @ x + Bd.ravel() * ctrl(pre(np.sin(8 * k * T)) - y[k])
    return y


@pytest.mark.parametrize("mismatch, sensing", [(False, "torque"), (True, "torque"), (True, "encoders")])
def test_impulsive_linear_loop_is_the_zoh_of_the_linear_plant(mismatch, sensing):
    """g = 0: the sampled loop (impulsive derivatives) is exactly G_d with the ZOH of q/u0."""
    T, n = 1e-3, 1000
    nom = FJRParameters(g=0.0)
    p = nom.perturbed(I=0.1, J=-0.1, eps=0.1) if mismatch else nom
    Gd = discretize_controller(G_AUTO, T, "tustin")
    Fd = discretize_controller(F3, T, "zoh")                     # strictly proper: u0[0] = 0
    sim = simulate(Gd, Fd, "sin8", params=p, nominal=nom, t_final=n * T, sensing=sensing)
    y = _zoh_loop(composite_slow_plant(p, nom, sensing=sensing), Gd, Fd, T, n)
    dev = np.max(np.abs(_at_instants(sim, T, n) - y))
    print(f"mismatch={mismatch}, {sensing}: max |q1 - ZOH loop| = {dev:.2e} (max |q1| {np.max(np.abs(y)):.3f})")
    # measured 1.5e-8 (nominal), 9e-10, 2e-10
    assert dev < 1e-7


def test_held_linear_loop_is_the_zoh_of_the_held_plant():
    """g = 0, nominal, derivatives="held": q/u0 = 3 / (2 s^2 (0.01 s^2 + s + 3)) (no cancellation)."""
    T, n = 1e-3, 500
    nom = FJRParameters(g=0.0)
    P_held = control.tf([3.0], np.polymul([2.0, 0.0, 0.0], [0.01, 1.0, 3.0]))
    Gd = discretize_controller(G_AUTO, T, "tustin")
    Fd = discretize_controller(F3, T, "zoh")
    sim = simulate(Gd, Fd, "sin8", params=nom, nominal=nom, t_final=n * T, derivatives="held")
    assert np.max(np.abs(_at_instants(sim, T, n) - _zoh_loop(P_held, Gd, Fd, T, n))) < 1e-7
    # and that loop is unstable (the hold without the impulses breaks the corrective term);
    # the loop on the rigid plant (what the impulsive law gives) is stable
    ss = control.ss(control.feedback(Gd * control.c2d(control.ss(P_held), T, "zoh"), 1))
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(ss.A)))) > 1.0
    ss = control.ss(control.feedback(Gd * control.c2d(control.ss(control.tf([1.0], [2.0, 0.0, 9.8])), T), 1))
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(ss.A)))) < 1.0


@pytest.mark.parametrize("mismatch, sensing", [(False, "torque"), (True, "torque"), (True, "encoders")])
def test_differences_linear_loop_is_the_zoh_of_three_held_inputs(mismatch, sensing):
    """g = 0, derivatives="differences": q = (w0 u0 + w1 u0' + w2 u0'')/den(s) with the three inputs held and
    u0' = (u0[k] - u0[k-1])/T, u0'' = (u0[k] - 2 u0[k-1] + u0[k-2])/T^2 (w0 = kp B/S + 1, w1 = kd B/S,
    w2 = eps/S: the numerator of q/u0)."""
    T, n = 1e-3, 1000
    nom = FJRParameters(g=0.0)
    p = nom.perturbed(I=0.1, J=-0.1, eps=0.1) if mismatch else nom
    P = composite_slow_plant(p, nom, sensing=sensing)
    S = 1 / nom.I + 1 / nom.J
    w = np.array([nom.eps / S, (1 / nom.J) / S, (1 / nom.J) / S + 1.0])      # s^2, s, 1 (kp = kd = 1)
    np.testing.assert_allclose(np.asarray(P.num[0][0], float) / P.den[0][0][0], w / P.den[0][0][0], rtol=1e-12)
    ss = control.ss(control.tf([1.0], P.den[0][0]))
    Ad, Bd, Cd, _, _ = cont2discrete((np.asarray(ss.A), np.asarray(ss.B), np.asarray(ss.C), np.asarray(ss.D)),
                                     T, "zoh")
    Gd = discretize_controller(G_AUTO, T, "tustin")
    Fd = discretize_controller(F3, T, "zoh")
    ctrl, pre = _difference_equation(Gd), _difference_equation(Fd)
    x = np.zeros(Ad.shape[0])
    u1 = u2 = 0.0
    y = np.zeros(n)
    for k in range(n):
        y[k] = (Cd @ x).item()
        u = ctrl(pre(np.sin(8 * k * T)) - y[k])
        v = w[2] * u + w[1] * (u - u1) / T + w[0] * (u - 2 * u1 + u2) / T**2
        x = Ad @ x + Bd.ravel() * v
        u1, u2 = u, u1
    sim = simulate(Gd, Fd, "sin8", params=p, nominal=nom, t_final=n * T, sensing=sensing, derivatives="differences")
    dev = np.max(np.abs(_at_instants(sim, T, n) - y))
    print(f"differences, mismatch={mismatch}, {sensing}: max |q1 - ZOH loop| = {dev:.2e}")
    assert dev < 1e-7


# ------------------------------------------------------------- the jump at an instant

@pytest.mark.parametrize("sensing", ["torque", "encoders"])
@pytest.mark.parametrize("coordinates", ["manifold", "physical"])
def test_impulsive_jump_is_the_limit_of_a_smoothed_jump(sensing, coordinates):
    """A C2 ramp of u0 by 2 over tau = 1e-6 s in the continuous law lands on the distributional jump."""
    tau, D = 1e-6, 2.0

    def ref(t):
        x = np.clip(np.asarray(t, float) / tau, 0, 1)
        return (D * (10 * x**3 - 15 * x**4 + 6 * x**5), D * (30 * x**2 - 60 * x**3 + 30 * x**4) / tau,
                D * (60 * x - 180 * x**2 + 120 * x**3) / tau**2)

    # controller = 1, prefilter = 1: u0 = r - q1 with q1 = O(tau^2)
    sim = simulate(1.0, 1.0, ref, params=MISMATCH, t_final=tau, dt=tau / 20, method="Radau", sensing=sensing,
                   coordinates=coordinates, rtol=1e-10, atol=1e-12)
    robot = _sampled_robot(MISMATCH, FJRParameters(), "derived", 1.0, 1.0, coordinates, "true", True, sensing,
                           "impulsive")
    x_rest = np.zeros(4)               # at rest with u0 = 0, both coordinates
    np.testing.assert_allclose(sim.states[2:4, -1], x_rest[2:] + D * robot.jump_impulsive[2:], rtol=2e-3)
    assert np.all(np.abs(sim.states[:2, -1]) < 1e-5)


def test_nominal_robot_spring_torque_follows_the_manifold_exactly():
    """Nominal parameters: the impulsive law keeps eta continuous (eta = 0 from a consistent start)."""
    T = 1e-3
    sim = simulate(discretize_controller(G_AUTO, T, "tustin"), discretize_controller(F3, T, "zoh"), "sin8",
                   t_final=0.5)
    assert np.max(np.abs(sim.eta)) < 1e-9
    assert sim.stats["max_spring_torque_jump"] == pytest.approx(0.5 * sim.stats["max_u0_jump"], rel=1e-9)


# ------------------------------------------------------------- bad input

def test_sampled_simulation_bad_input_names_the_problem():
    T = 1e-3
    Gd = discretize_controller(G_AUTO, T, "tustin")
    with pytest.raises(InputError, match="prefilter is continuous"):
        simulate(Gd, F3, "sin8")
    with pytest.raises(InputError, match="controller is continuous"):
        simulate(G_AUTO, discretize_controller(F3, T, "tustin"), "sin8")
    with pytest.raises(InputError, match="dt = 0.002"):
        simulate(Gd, discretize_controller(F3, 2e-3, "tustin"), "sin8")
    with pytest.raises(InputError, match="method must be one of"):
        simulate(Gd, 1.0, "sin8", method="Radau")
    with pytest.raises(InputError, match="points_per_sample"):
        simulate(Gd, 1.0, "sin8", points_per_sample=0)
    with pytest.raises(InputError, match="derivatives must be one of"):
        simulate(Gd, 1.0, "sin8", derivatives="smooth")
    with pytest.raises(InputError, match="options of a sampled simulation"):
        simulate(G_AUTO, F3, "sin8", derivatives="held")
    with pytest.raises(InputError, match="give sample_time"):
        simulate_sampled(100.0, 1.0, "step")
    with pytest.raises(InputError, match="not causal"):
        simulate(control.tf([1.0, 0.0, 0.0], [1.0, 0.5], T), 1.0, "step")
    with pytest.raises(InputError, match="shorter than one sampling period"):
        simulate(Gd, 1.0, "step", t_final=1e-4)


def test_partial_last_period_and_output_grid():
    """A horizon that is not a whole number of periods ends with a partial one; instants appear twice."""
    T = 3e-3
    sim = simulate(discretize_controller(G_AUTO, T, "tustin"), 1.0, "step", t_final=0.1, points_per_sample=3)
    assert sim.t[-1] == pytest.approx(0.1, abs=1e-15)
    assert sim.stats["periods"] == 34 and sim.t.size == 34 * 4
    assert np.all(np.diff(sim.t) >= 0)
    assert np.sum(np.isclose(sim.t, 10 * T, rtol=0, atol=1e-15)) == 2
    assert sim.sample_time == T and sim.derivatives == "impulsive"


# ------------------------------------------------------------- sampled LTIE templates

@pytest.fixture(scope="module")
def ltie_small():
    from qftopt.fjr import ltie_templates

    return ltie_templates([1.0, 8.0, 100.0], a_points=3)     # 99 plants, with fits


def test_sampled_ltie_templates_are_the_zoh_of_the_fits(ltie_small):
    from qftopt.fjr.sampled import sampled_ltie_templates

    T = 5e-3
    om = np.array([1.0, 8.0, 100.0, 600.0])
    ts = sampled_ltie_templates(om, T, continuous=ltie_small)
    assert ts.dt == T and ts.n_plants == ltie_small.n_plants and ts.nominal_index == ltie_small.nominal_index
    for k in (0, ts.nominal_index, 61, ts.n_plants - 1):
        Gd = control.c2d(control.tf(ltie_small.models.num[k], ltie_small.models.den[k]), T, "zoh")
        ref = np.array([Gd(np.exp(1j * w * T)) for w in om])
        # 2e-8 measured: the polynomials in z of slow poles sampled fast are ill-conditioned (both ways)
        np.testing.assert_allclose(ts.values[:, k], ref, rtol=1e-6)
    # phases continuous and consistent: the hold's lag omega T / 2 below the continuous fit's phase
    # (to the fit's own sampling distortion, which grows towards pi/T)
    cont_ph = np.degrees(np.unwrap(np.angle(ltie_small.models.freqresp(np.geomspace(1e-2, 600.0, 2000))),
                                   axis=0))
    cont_at = np.array([np.interp(w, np.geomspace(1e-2, 600.0, 2000), cont_ph[:, ts.nominal_index]) for w in om])
    lag = ts.phase_deg[:, ts.nominal_index] - (cont_at - np.degrees(om * T / 2))
    assert np.all(np.abs(lag[:3]) < 0.5)
    np.testing.assert_allclose(np.exp(1j * np.radians(ts.phase_deg)), ts.values / np.abs(ts.values), atol=1e-9)


def test_sampled_ltie_templates_refuse_frequencies_at_nyquist(ltie_small):
    from qftopt.fjr.sampled import sampled_design_frequencies, sampled_ltie_templates, sampled_paper_specs

    with pytest.raises(InputError, match=r"1000 rad/s is at or above pi/T = 628\.3"):
        sampled_ltie_templates([1.0, 1000.0], 1 / 200, continuous=ltie_small)
    with pytest.raises(InputError, match="sample time must be finite"):
        sampled_ltie_templates([1.0], -1e-3, continuous=ltie_small)
    assert sampled_design_frequencies(1 / 200)[-1] == 500.0
    assert sampled_design_frequencies(1e-3)[-1] == 1000.0
    assert np.all(sampled_paper_specs(1 / 200)[1].omega < np.pi * 200)
    with pytest.raises(InputError, match="no design frequency below pi/T"):
        sampled_design_frequencies(100.0)


def test_aliasing_sum_is_the_zoh_equivalent_of_rational_plants(ltie_small):
    """Poisson's formula over the fits (36 of 99 with right-half-plane poles) against zoh_equivalent."""
    from qftopt.fjr.sampled import aliased_zoh_response
    from qftopt.zoh import zoh_equivalent

    assert sum(np.any(np.roots(d).real > 0) for d in ltie_small.models.den) > 10
    T = 5e-3
    om = np.geomspace(0.1, 0.99 * np.pi / T, 40)
    exact = zoh_equivalent(ltie_small.models, T).freqresp(om)
    errs = [np.max(np.abs(aliased_zoh_response(ltie_small.models.freqresp, om, T, aliases=n) / exact - 1))
            for n in (50, 200)]
    print("aliasing sum vs zoh_equivalent, 50 and 200 aliases:", errs)   # measured 1.6e-5, 2.5e-7: O(n^-3)
    assert errs[1] < 1e-6 and errs[0] > 10 * errs[1]


def test_sampled_fit_error_is_measured_against_the_exact_ltie(ltie_small):
    from qftopt.fjr.sampled import sampled_fit_error

    rep = sampled_fit_error(ltie_small, 1e-3, np.geomspace(0.1, 0.99 * np.pi / 1e-3, 25))
    print(rep)
    # the fits' continuous error is ~1.5e-3; sampling leaves it of that order (aliases of the fits above 1e4)
    assert 1e-4 < rep.max_rel_error < 5e-3
    assert 1e-4 < rep.continuous_max_rel_error < 3e-3
    assert rep.max_db < 0.05 and rep.max_deg < 0.3


# ------------------------------------------------------------- the study

def test_nyquist_cost_is_the_gain_at_z_minus_one_or_the_w_plane_hf_gain():
    from qftopt.fjr.sampled import nyquist_cost
    from qftopt.wplane import tf_to_w

    G = discretize_controller(G_AUTO, 1e-3, "tustin")                   # biproper in w': G(-1) = k_hf
    k, what = nyquist_cost(G)
    assert what == "|G(-1)|" and k == pytest.approx(abs(G(-1.0)), rel=1e-12)
    assert k == pytest.approx(2840.4476557084295, rel=1e-9)            # tustin keeps lim_{s->oo} G
    Gs = discretize_controller(control.tf([100.0], [1.0, 10.0]), 1e-2, "tustin")   # zero at z = -1
    k, what = nyquist_cost(Gs)
    Gw = tf_to_w(Gs)
    assert what == "w' k_hf" and k == pytest.approx(100.0, rel=1e-9)    # w' image of 100/(s+10) is 100/(w+10)
    assert abs(Gs(-1.0)) < 1e-12 and np.asarray(Gw.den[0][0]).size == 2


def test_lowest_rate_search_doubles_then_bisects(monkeypatch):
    """The search on a fake synthesis verified below T = 23 ms: 5, 10, 20 ok, 40 fails, 4 bisections."""
    import qftopt.fjr.sampled as fs

    class _Res:
        def __init__(self, ok):
            self.success = ok
            self.hf_gain = 1000.0 if ok else None
            self.status = type("S", (), {"value": "verified" if ok else "infeasible"})()
            self.message = "verified" if ok else "no feasible 2/2 controller found: ...\nbinding: ..."
            self.proof = ""

    calls = []
    monkeypatch.setattr(fs, "z_domain_design", lambda T, inputs: calls.append(T) or _Res(T < 0.023))
    rs = fs.lowest_rate(None, T_start=5e-3, bisections=4)
    assert calls[:4] == pytest.approx([5e-3, 1e-2, 2e-2, 4e-2])
    assert len(calls) == 8
    assert rs.lowest_T < 0.023 < rs.first_failed_T and rs.first_failed_T / rs.lowest_T == pytest.approx(2 ** (1 / 16))
    assert [r["status"] for r in rs.tried].count("verified") == 3 + sum(c < 0.023 for c in calls[4:])
    assert "| 40 | 25 |" in rs.to_markdown()
    assert rs.tried[3]["status"] == "infeasible (no proof)" and rs.tried[3]["message"].startswith("no feasible")


def test_fjr_cli_sample_time_bad_values_exit_2(capsys):
    from qftopt.cli import main

    for bad in ("-1e-3", "0", "nan", "inf"):
        assert main(["fjr", f"--sample-time={bad}", "--out", "/tmp/qftopt-never-written"]) == 2
        assert "--sample-time must be finite and > 0" in capsys.readouterr().err


@pytest.fixture(scope="module")
def study_1khz():
    from qftopt.fjr.sampled import continuous_inputs, sampled_study

    inputs = continuous_inputs(automatic=G_AUTO)
    return inputs, sampled_study(1e-3, inputs, fit_error=False, held=False)


def _cl_check(Gd, models, T: float, omega: np.ndarray) -> tuple[float, float]:
    """Independent numpy check of a discrete loop on sampled plants: max |T| on omega, max closed-loop |z|."""
    gn = np.asarray(Gd.num[0][0], float)
    gd = np.asarray(Gd.den[0][0], float)
    z = np.exp(1j * omega * T)
    G = np.polyval(gn, z) / np.polyval(gd, z)
    worst_t, worst_root = 0.0, 0.0
    for k in range(len(models)):
        pn, pdn = np.trim_zeros(models.num[k], "f"), np.trim_zeros(models.den[k], "f")
        L = G * np.polyval(pn, z) / np.polyval(pdn, z)
        worst_t = max(worst_t, float(np.max(np.abs(L / (1 + L)))))
        char = np.polyadd(np.polymul(gd, pdn), np.polymul(gn, pn))
        worst_root = max(worst_root, float(np.max(np.abs(np.roots(char)))))
    return worst_t, worst_root


@pytest.mark.slow
def test_sampled_study_at_1khz(study_1khz):
    """The study at 1 kHz: the z-domain design is verified, and an independent numpy check agrees (~40 s)."""
    from qftopt.fjr.sampled import sampled_ltie_templates, sampled_design_frequencies

    inputs, st = study_1khz
    T = 1e-3
    assert [d.name for d in st.designs][:2] == ["z-domain 2/2", "qftopt 2/2, zoh"] and len(st.designs) == 9
    z = st.z_design
    assert z.status == "verified" and z.controller.dt == T and z.metrics["differences"] is not None
    # independent: |T| <= 1.2 on a dense grid of (0, pi/T] and closed-loop roots in |z| < 1, 833 sampled fits
    vts = sampled_ltie_templates(sampled_design_frequencies(T), T, continuous=inputs.verification)
    om = np.concatenate([np.geomspace(1e-3, np.pi / T, 3000), [np.pi / T]])
    worst_t, worst_root = _cl_check(z.controller, vts.models, T, om)
    print(f"z-domain design: max |T| {worst_t:.6f}, max closed-loop |z| {worst_root:.6f}; "
          f"|G(-1)| {z.nyquist_gain:.1f}")
    assert worst_t <= 1.2 * (1 + 1e-5) and worst_root < 1.0
    # its own prefilter in z meets the absolute tolerances on the tracking band for every sampled plant
    pf = z.info["prefilter"]
    assert pf["status"] == "verified"
    F = control.tf(pf["num"], pf["den"], T)
    band = np.geomspace(0.1, 1000.0, 400)
    zz = np.exp(1j * band * T)
    Fv = np.polyval(pf["num"], zz) / np.polyval(pf["den"], zz)
    Gv = np.polyval(np.asarray(z.controller.num[0][0], float), zz) / np.polyval(np.asarray(z.controller.den[0][0], float), zz)
    P = vts.models.freqresp(band)
    FT = np.abs(Fv[:, None] * Gv[:, None] * P / (1 + Gv[:, None] * P))
    from qftopt.fjr.paper import tolerance_lower, tolerance_upper

    lo, hi = np.abs(tolerance_lower()(1j * band)), np.abs(tolerance_upper()(1j * band))
    print(f"prefilter {pf['structure']}: min |FT|/|Tl| {np.min(FT / lo[:, None]):.6f}, max |FT|/|Tu| "
          f"{np.max(FT / hi[:, None]):.6f}")
    assert np.all(FT >= lo[:, None] * (1 - 1e-5)) and np.all(FT <= hi[:, None] * (1 + 1e-5)) and F.dt == T
    # the discretized automatic design misses the specs it was designed at the limit of (0.08 dB at 1 kHz)
    tus = next(d for d in st.designs if d.name == "qftopt 2/2, tustin")
    assert tus.status == "violated" and 0.01 < tus.worst_margin_db < 0.3
    assert tus.nyquist_gain == pytest.approx(2840.4476557084295, rel=1e-9)
    # the sin(8t) error norms approach the continuous ones at 1 kHz (the hold's half-period lag); the torque
    # with the differences is finite and of the continuous loop's order, the impulsive loop's regular part is not
    for mode in ("differences", "impulsive"):
        assert tus.metrics[mode]["e2"] == pytest.approx(st.continuous["qftopt 2/2"]["e2"], rel=5e-3)
    assert 0.5 < tus.metrics["differences"]["u_inf"] / st.continuous["qftopt 2/2"]["u_inf"] < 2
    md = st.to_markdown()
    assert "| z-domain 2/2 | verified |" in md and "\\|G(-1)\\|" in md
    import json

    from qftopt.io import to_jsonable

    d = json.loads(json.dumps(to_jsonable(st.to_dict()), allow_nan=False))
    assert d["designs"][0]["controller"]["dt"] == T and d["designs"][0]["verified"] is True
