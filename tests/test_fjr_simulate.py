"""Tests of qftopt.fjr.simulate: realization, integrator accuracy, linear
cross-checks against python-control, singular-perturbation limit, Table 1."""

from __future__ import annotations

import control
import numpy as np
import pytest

from qftopt.exceptions import InputError, SimulationError
from qftopt.fjr.model import FJRParameters, composite_slow_plant
from qftopt.fjr.simulate import (
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    monte_carlo,
    realize,
    simulate,
    simulate_open_loop,
    simulate_rigid,
)

# The paper's design (Taghirad & Rahimi 2005).
K_G = 2889567.08
G = control.tf(K_G * np.polymul([1, 69.3], [1, 36.63]), np.polymul([1, 1861], [1, 577.2]))
F1 = control.tf([1012079.0], np.polymul(np.polymul([1, 53.91], [1, 47.84]),
                                        np.polymul([1, 28.29], [1, 13.87])))
F2 = 0.9803
F3 = control.tf([0.9965e8], np.polymul(np.polymul([1, 100], [1, 100]),
                                       np.polymul([1, 100], [1, 100])))


def _on_grid(sim, tt: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values of sim.q1 and y at the simulation times that lie on the grid tt."""
    idx = np.clip(np.searchsorted(tt, sim.t), 0, tt.size - 1)
    ok = np.abs(tt[idx] - sim.t) < 1e-12
    return sim.q1[ok], y[idx[ok]]


# ------------------------------------------------------------- realization

@pytest.mark.parametrize("sys", [
    G, F1, F3,
    control.tf([3.0, 1.0, 5.0], [1.0, 0.4, 9.0, 2.0]),            # complex pair + real
    control.tf([1.0, 0.0], [1.0, 10.0]),                            # zero at the origin
    control.tf([2.0, 3.0], [1.0, 0.0]),                             # integrator (PI)
    control.tf([1.0, 2.0, 5.0], [1.0, 3.0, 2.0]),                   # complex zeros, real poles
])
def test_cascade_realization_reproduces_the_transfer_function(sys):
    R = realize(sys)
    w = np.logspace(-2, 5, 300)
    ref = sys(1j * w)
    np.testing.assert_allclose(R.frequency_response(w), ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(ref)))
    assert R.order == len(sys.poles())


def test_cascade_realization_is_better_scaled_than_companion_form():
    """G: companion form has ||A|| ~ 1e6, ||C|| ~ 3e12; the cascade keeps states ~ e."""
    Rc, Rt = realize(G), realize(G, form="tf2ss")
    assert np.linalg.norm(Rc.A) < 1e5 < np.linalg.norm(Rt.A)
    assert np.linalg.norm(Rc.C) < 1e7 < 1e12 < np.linalg.norm(Rt.C)
    assert Rc.D == pytest.approx(K_G, rel=1e-12)
    # unit-DC-gain sections: the DC gain from e to every state is 1
    dc = np.linalg.solve(-Rc.A, Rc.B)
    np.testing.assert_allclose(dc, np.ones(2), rtol=1e-12)
    # F3 = 0.9965 (100/(s+100))^4, a repeated pole (numerically two close complex
    # pairs): states are low-passed copies of r (DC gain 1) or their scaled rates (0)
    dc3 = np.linalg.solve(-realize(F3).A, realize(F3).B)
    assert np.all(np.abs(dc3) <= 1 + 1e-6) and abs(dc3[0] - 1) < 1e-6
    R3 = realize(F3)
    assert np.linalg.norm(R3.A) < 1e3 and np.linalg.norm(R3.C) < 10


def test_realize_static_and_invalid():
    assert realize(None).D == 1.0 and realize(None).order == 0
    assert realize(0.9803).D == 0.9803
    assert realize(control.tf([2.0], [4.0])).D == 0.5
    with pytest.raises(InputError):
        realize(control.tf([1.0, 0.0, 0.0], [1.0, 1.0]))           # improper
    with pytest.raises(InputError):
        realize("G")  # type: ignore[arg-type]
    with pytest.raises(InputError):
        realize(float("nan"))


# --------------------------------------------------------------- open loop

def test_open_loop_conserves_energy():
    """u = 0, no damping: relative energy drift below 1e-6 over 5 s (CVODES defaults)."""
    for x0 in ([0.5, 0.0, 0.3, 0.0], [1.0, 2.0, 0.8, -1.0]):
        sim = simulate_open_loop(x0, t_final=5.0)
        assert sim.t[-1] == pytest.approx(5.0)
        assert sim.energy_drift() < 1e-6
        # the motion is not trivial: energy sloshes between link, motor and spring
        assert np.ptp(sim.states[0]) > 0.5


# --------------------------------------------- linear cross-check (g = 0)

@pytest.mark.parametrize("case", ["nominal", "mismatch_model", "mismatch_true"])
def test_linear_case_matches_python_control(case):
    """With g = 0 the FJR closed by the composite law is linear; its q1 equals
    forced_response of F * G P_eff / (1 + G P_eff), P_eff from the Laplace-domain
    derivation (composite_slow_plant), to 1e-6 rad."""
    nominal = FJRParameters(g=0.0)
    acc = "model"
    if case == "nominal":
        params = nominal
    elif case == "mismatch_model":
        params = nominal.perturbed(I=0.1, J=-0.1, eps=0.1)
    else:
        params = nominal.perturbed(I=-0.1, J=0.1, eps=-0.1)
        acc = "true"
    P = composite_slow_plant(params, nominal, controller_feedthrough=K_G, acceleration=acc)
    T = control.feedback(control.ss(G) * control.ss(P), 1) * control.ss(F3)
    assert np.max(np.linalg.eigvals(T.A).real) < 0
    tt = np.linspace(0.0, 2.0, 20001)
    y = control.forced_response(T, tt, np.sin(8 * tt)).outputs
    sim = simulate(G, F3, "sin8", params=params, nominal=nominal, t_final=2.0,
                   acceleration=acc)
    q1, yref = _on_grid(sim, tt, y)
    assert q1.size == 2001
    assert np.max(np.abs(q1 - yref)) < 1e-6
    if case == "nominal":   # ... and the nominal slow loop is exactly the rigid 1/(2 s^2)
        Tr = control.feedback(control.ss(G) * control.ss(control.tf([1], [2, 0, 0])), 1) \
            * control.ss(F3)
        yr = control.forced_response(Tr, tt, np.sin(8 * tt)).outputs
        q1, yref = _on_grid(sim, tt, yr)
        assert np.max(np.abs(q1 - yref)) < 1e-6


def test_rigid_simulation_matches_python_control_step():
    """simulate_rigid with g = 0 vs control.step_response of F1 G P/(1 + G P)."""
    p = FJRParameters(g=0.0)
    T = control.feedback(control.ss(G) * control.ss(control.tf([1], [2, 0, 0])), 1) \
        * control.ss(F1)
    tt = np.linspace(0.0, 2.0, 20001)
    y = control.forced_response(T, tt, np.ones_like(tt)).outputs
    sim = simulate_rigid(G, F1, "step", params=p, t_final=2.0)
    q1, yref = _on_grid(sim, tt, y)
    assert np.max(np.abs(q1 - yref)) < 1e-7
    info = sim.step_info()
    ref = control.step_info(T, T=tt)
    assert info.rise_time == pytest.approx(ref["RiseTime"], rel=1e-2)
    assert info.overshoot == pytest.approx(ref["Overshoot"], abs=0.05)


# ------------------------------------------------ singular-perturbation limit

def test_full_model_approaches_rigid_model_as_k_grows():
    """Corrective law, consistent start: the full FJR follows the rigid model exactly
    (integral manifold invariant) for every k. Zeroth-order law (no eps u1): the
    deviation is O(eps) = O(1/k)."""
    rigid = simulate_rigid(G, F3, "sin8")
    err_full, err_zero = [], []
    for k in (100.0, 1000.0, 10000.0):
        p = FJRParameters(k=k)
        full = simulate(G, F3, "sin8", params=p, nominal=p)
        zero = simulate(G, F3, "sin8", params=p, nominal=p, corrective=False)
        err_full.append(np.max(np.abs(full.q1 - rigid.q1)))
        err_zero.append(np.max(np.abs(zero.q1 - rigid.q1)))
    assert max(err_full) < 1e-6
    assert 5e-3 < err_zero[0] < 2e-2
    for a, b in zip(err_zero, err_zero[1:]):
        assert 8.0 < a / b < 12.5          # ~ 1/k


@pytest.mark.slow
def test_inconsistent_start_boundary_layer_shrinks_with_k():
    """F2 (pure gain), sin(8t), robot at rest: e'(0+) = 0.98*8 kicks eta' by
    D e'(0)/2 ~ 1.1e7; the link deviation from the rigid loop scales like 1/k."""
    rigid = simulate_rigid(G, F2, "sin8")
    errs = []
    for k in (100.0, 1000.0, 10000.0):
        p = FJRParameters(k=k)
        errs.append(np.max(np.abs(simulate(G, F2, "sin8", params=p, nominal=p).q1 - rigid.q1)))
    assert errs[0] > 10.0
    for a, b in zip(errs, errs[1:]):
        assert 8.0 < a / b < 12.5


# ------------------------------------------------------ integrator accuracy

@pytest.mark.parametrize("prefilter,reference,initial", [
    (F3, "sin8", "rest"), (F2, "sin8", "manifold"), (F1, "step", "rest")])
def test_metrics_converge_when_tolerances_are_tightened(prefilter, reference, initial):
    base = simulate(G, prefilter, reference, initial=initial).metrics()
    tight = simulate(G, prefilter, reference, initial=initial, rtol=DEFAULT_RTOL / 10,
                     atol=DEFAULT_ATOL / 10).metrics()
    for key, rel in (("e2", 1e-6), ("e_inf", 1e-6), ("u_inf", 1e-5)):
        assert tight[key] == pytest.approx(base[key], rel=rel)


def test_coordinates_agree():
    a = simulate(G, F3, "sin8", t_final=1.0, coordinates="manifold")
    b = simulate(G, F3, "sin8", t_final=1.0, coordinates="physical")
    assert np.max(np.abs(a.q1 - b.q1)) < 5e-8
    assert np.max(np.abs(a.u - b.u)) < 1e-4 * np.max(np.abs(a.u))
    np.testing.assert_allclose(a.q2, b.q2, atol=2e-7)


@pytest.mark.slow
def test_cvodes_agrees_with_scipy_radau():
    a = simulate(G, F3, "sin8", t_final=1.0)
    b = simulate(G, F3, "sin8", t_final=1.0, method="Radau", rtol=1e-8, atol=1e-10)
    assert np.max(np.abs(a.q1 - b.q1)) < 1e-7
    for key, val in a.metrics().items():
        assert b.metrics()[key] == pytest.approx(val, rel=1e-4)


def test_quadrature_and_grid_norms_agree():
    sim = simulate(G, F3, "sin8")
    e2_grid = float(np.sqrt(np.trapezoid(sim.e ** 2, sim.t)))
    assert sim.metrics()["e2"] == pytest.approx(e2_grid, rel=1e-5)
    # a shorter horizon uses the grid
    m2 = sim.metrics(t_final=2.0)
    assert m2["e2"] < sim.metrics()["e2"]


# --------------------------------------------------------------- Table 1

def test_table1_qft_f3():
    """Paper: ||e||2 = 0.507, ||e||inf = 0.323, ||u||inf = 0.001e7 (one digit)."""
    m = simulate(G, F3, "sin8").metrics()
    assert m["e2"] == pytest.approx(0.507, rel=0.01)
    assert m["e_inf"] == pytest.approx(0.323, rel=0.01)
    assert 5e3 < m["u_inf"] < 1.5e4


def test_table1_qft_f2_error_norms_need_the_ideal_start():
    """F2 is a pure gain: r_f' jumps to 0.98*8 at t = 0. Started on the manifold (the
    state an ideal impulsive torque creates), e-norms match the paper (0.014, 0.041);
    started at rest the unexcited slow mode (-3.1 rad/s) of the fast PD is kicked and the
    error is tens of radians. ||u||inf = eps |C B| e'(0+)/2 at t = 0+ in both cases."""
    ideal = simulate(G, F2, "sin8", initial="manifold")
    m = ideal.metrics()
    assert m["e2"] == pytest.approx(0.014, rel=0.05)
    assert m["e_inf"] == pytest.approx(0.041, rel=0.05)
    R = realize(G)
    cb = float(R.C @ R.B)
    assert m["u_inf"] == pytest.approx(0.01 * abs(cb) * F2 * 8 / 2, rel=1e-9)
    assert m["u_inf"] == pytest.approx(abs(ideal.u[0]), rel=1e-12)
    rest = simulate(G, F2, "sin8", initial="rest").metrics()
    assert rest["e_inf"] > 10.0


def test_step_with_f1_lies_between_the_tracking_bounds():
    """Paper Fig. 5: the F1 step response stays between T_l and T_u step responses
    (up to the 0.11 % steady-state error: G has no integrator and gravity acts)."""
    den = np.polymul(np.polymul([1, 20], [1, 21]), np.polymul([1, 22], [1, 25]))
    Tu = control.tf([23100, 231000], den)
    Tl = control.tf([1155, 231000], den)
    sim = simulate(G, F1, "step")
    tt = np.linspace(0.0, 5.0, 5001)
    q1 = np.interp(tt, sim.t, sim.q1)
    yu = control.forced_response(Tu, tt, np.ones_like(tt)).outputs
    yl = control.forced_response(Tl, tt, np.ones_like(tt)).outputs
    assert np.all(q1 <= yu + 1e-9)
    assert np.all(q1 >= yl - 2e-3)
    info = sim.step_info()
    assert 0.115 < info.rise_time < 0.227          # between T_u's and T_l's rise times
    assert info.overshoot < 1e-9


@pytest.mark.slow
def test_printed_signs_diverge():
    with pytest.raises(SimulationError, match="diverged|failed between"):
        simulate(G, F3, "sin8", convention="printed")
    with pytest.raises(SimulationError, match="diverged"):
        simulate(G, F3, "sin8", convention="printed", rtol=1e-8, atol=1e-10)


def test_model_acceleration_with_10pct_inertia_error_diverges():
    with pytest.raises(SimulationError):
        simulate(G, F3, "sin8", params=FJRParameters().perturbed(I=-0.1), t_final=1.0, acceleration="model")
    ok = simulate(G, F3, "sin8", params=FJRParameters().perturbed(I=-0.1), t_final=1.0,
                  acceleration="true")
    assert ok.metrics()["e_inf"] < 0.35


# ---------------------------------------------------------- Monte Carlo, API

def test_monte_carlo_small():
    mc = monte_carlo(G, F3, "sin8", n=3, rel=0.1, seed=0, include_corners=False,
                     t_final=1.0, acceleration="true")
    assert mc.n == 3 and not mc.failures
    for key in ("e2", "e_inf", "u_inf"):
        assert mc.worst[key] == max(m[key] for m in mc.metrics)
        assert mc.worst[key] == pytest.approx(mc.nominal_metrics[key], rel=0.2)
    again = monte_carlo(G, F3, "sin8", n=3, rel=0.1, seed=0, include_corners=False,
                        t_final=1.0, acceleration="true")
    assert again.worst == mc.worst
    with pytest.raises(InputError):
        monte_carlo(G, F3, "sin8", n=1, params=FJRParameters())


@pytest.mark.slow
def test_family_tolerance_is_converged_on_the_stiffest_corner():
    """The report's parameter families run at 1e-9: check it on the corner
    that needs the most steps (m = I = J = 0.9, L = 1.1, eps = 0.9/100)."""
    from qftopt.fjr.report import MC_TOL

    p = FJRParameters(m=0.9, I=0.9, J=0.9, L=1.1, k=100 / 0.9)
    for F, ref in ((F1, "step"), (F3, "sin8")):
        a = simulate(G, F, ref, params=p, t_final=3.0, rtol=MC_TOL, atol=MC_TOL).metrics()
        b = simulate(G, F, ref, params=p, t_final=3.0, rtol=MC_TOL / 10, atol=MC_TOL / 10).metrics()
        for key in a:
            assert a[key] == pytest.approx(b[key], rel=1e-4)


@pytest.mark.slow
def test_monte_carlo_box_with_true_acceleration():
    """Paper's +/-10 % box (32 corners + 8 samples), F3: robust if q'' is available."""
    mc = monte_carlo(G, F3, "sin8", n=8, rel=0.1, seed=0, acceleration="true")
    assert mc.n == 40 and not mc.failures
    assert mc.worst["e2"] < 1.01 * mc.nominal_metrics["e2"]
    assert mc.worst["e_inf"] < 1.01 * mc.nominal_metrics["e_inf"]
    assert mc.worst["u_inf"] < 1.3 * mc.nominal_metrics["u_inf"]


def test_callable_reference_matches_builtin():
    def sin8(t):
        return np.sin(8 * t), 8 * np.cos(8 * t), -64 * np.sin(8 * t)

    a = simulate(G, F3, "sin8", t_final=0.5)
    b = simulate(G, F3, sin8, t_final=0.5)
    np.testing.assert_allclose(a.q1, b.q1, atol=1e-12)
    assert b.reference == "sin8"

    def opaque(t):
        t = np.asarray(t, dtype=float)  # not traceable by CasADi
        return np.sin(8 * t), 8 * np.cos(8 * t), -64 * np.sin(8 * t)

    with pytest.raises(InputError, match="traced"):
        simulate(G, F3, opaque, t_final=0.2)


def test_outputs_and_conventions():
    sim = simulate(G, F3, "sin8", t_final=1.0)
    assert sim.t[0] == 0.0 and sim.t[-1] == pytest.approx(1.0)
    assert np.all(np.diff(sim.t) > 0)
    np.testing.assert_allclose(sim.r, np.sin(8 * sim.t), atol=1e-15)
    np.testing.assert_allclose(sim.e, sim.r - sim.q1, atol=1e-15)
    np.testing.assert_allclose(sim.u, sim.u_f + sim.u0 + sim.eps_u1, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(sim.z, 100.0 * (sim.q1 - sim.q2), rtol=1e-7, atol=1e-7)
    assert np.max(np.abs(sim.eta)) < 1e-5       # consistent start stays on the manifold
    assert sim.states.shape == (4 + 2 + 4, sim.t.size)


@pytest.mark.parametrize("kwargs", [
    dict(reference="ramp"), dict(reference=3.0), dict(t_final=0.0), dict(t_final=float("nan")),
    dict(rtol=0.0), dict(atol=-1.0), dict(method="euler"), dict(initial="moving"),
    dict(convention="paper"), dict(coordinates="polar"), dict(acceleration="measured"),
    dict(prefilter="F2"), dict(max_steps=0), dict(params={"k": 100}),
])
def test_invalid_arguments(kwargs):
    args = {"controller": G, "prefilter": F3, "reference": "sin8", "t_final": 0.2}
    args.update(kwargs)
    with pytest.raises(InputError):
        simulate(**args)


def test_invalid_controller():
    with pytest.raises(InputError):
        simulate(control.tf([1.0, 0.0, 0.0], [1.0, 1.0]), F3, "sin8")
    with pytest.raises(InputError):
        simulate(None, F3, "sin8")  # type: ignore[arg-type]
