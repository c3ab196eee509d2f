"""Tests of qftopt.fjr.floor (the physical floor of issue 9).

* The generic least-peak-input LP on cases with a closed-form answer: the double
  integrator moved rest to rest (``4 d / T^2``), with a constant bias (gravity), with a
  per-interval (LTV) input gain, and catching a ramp within a band (``v^2 / (2 E)``).
* The exact discretization against the robot's own simulator (``g = 0``: linear).
* The FJR floor at e_max = 0.3 re-simulated independently: CVODES through
  ``simulate_open_loop`` with a CasADi piecewise-constant torque (not the floor's
  segment-wise DOP853 check, not its linear model).
* The floor decreasing in e_max, its log-log exponent, statuses, bad input, the chart.
"""

from __future__ import annotations

import json
import math

import casadi as ca
import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from qftopt.exceptions import InputError  # noqa: E402
from qftopt.fjr import TABLE1, FJRParameters, simulate_open_loop  # noqa: E402
from qftopt.fjr.floor import (  # noqa: E402
    discretize,
    floor_grid,
    min_peak_input,
    steady_state_torque,
    torque_floor,
    torque_floor_curve,
)

DI_A = [[0.0, 1.0], [0.0, 0.0]]
DI_B = [0.0, 1.0]
# The floor at e_max = 0.3 (default grid, 5 s), measured: 3693.88 N m.
FLOOR_03 = 3693.88
# Fast settings for several e_max: the floor is set by the catch-up transient (bang-bang
# until 0.06 s at e_max = 0.04, 0.47 s at 0.3, 0.89 s at 0.5); a 1 s horizon gives the
# 5 s value to 4e-7 (measured at 0.04, 0.1, 0.3 and 0.5).
FAST = {"t_final": 1.0, "n_intervals": 100}


# ------------------------------------------------------------ generic LP: known answers

@pytest.mark.parametrize("solver", ["highs", "highs-ds", "highs-ipm"])
@pytest.mark.parametrize("d, T, N", [(1.0, 2.0, 10), (0.5, 3.0, 30), (2.0, 1.0, 8)])
def test_rest_to_rest_double_integrator_is_4d_over_T2(d, T, N, solver):
    """min max|u| from rest to rest over d in T is 4 d / T^2, bang-bang switching at T/2."""
    r = min_peak_input(DI_A, DI_B, np.linspace(0.0, T, N + 1), [0.0, 0.0], x_final=[d, 0.0], solver=solver)
    a = 4 * d / T**2
    assert r.success and r.status == "optimal"
    assert r.u_peak == pytest.approx(a, rel=1e-7)
    np.testing.assert_allclose(r.u[: N // 2], a, rtol=1e-6)
    np.testing.assert_allclose(r.u[N // 2:], -a, rtol=1e-6)
    np.testing.assert_allclose(r.x[-1], [d, 0.0], atol=1e-9)


def test_rest_to_rest_with_a_bias_uses_the_affine_term():
    """x'' = u - g: accelerate with u = U for t1, brake with u = -U for t2, so that
    U = 2D/T^2 + sqrt(4D^2/T^4 + g^2). g = 1, D = 6, T = 3 gives U = 3, t1 = 2 (on the grid)."""
    r = min_peak_input(DI_A, DI_B, np.linspace(0.0, 3.0, 31), [0.0, 0.0], d=[0.0, -1.0], x_final=[6.0, 0.0])
    assert r.success
    assert r.u_peak == pytest.approx(3.0, rel=1e-7)
    np.testing.assert_allclose(r.u[:20], 3.0, rtol=1e-6)
    np.testing.assert_allclose(r.u[20:], -3.0, rtol=1e-6)


def test_per_interval_matrices_match_the_lti_case_and_scale_with_the_gain():
    """A stack of identical A (LTV path) = the LTI answer; an input gain of 2 halves the peak."""
    N = 30
    t = np.linspace(0.0, 3.0, N + 1)
    lti = min_peak_input(DI_A, DI_B, t, [0.0, 0.0], d=[0.0, -1.0], x_final=[6.0, 0.0])
    ltv = min_peak_input(np.repeat(np.array(DI_A)[None], N, axis=0), np.tile([0.0, 2.0], (N, 1)), t,
                         [0.0, 0.0], d=np.tile([0.0, -1.0], (N, 1)), x_final=[6.0, 0.0])
    assert lti.u_peak == pytest.approx(3.0, rel=1e-7)
    assert ltv.u_peak == pytest.approx(1.5, rel=1e-7)


def test_catching_a_ramp_within_a_band_is_v2_over_2E():
    """Track r = v t from rest with |r - x| <= E: the error e'' = -u must stop e' = v
    before e reaches E, so min max|u| = v^2 / (2 E) (v = 1, E = 0.5: 1, the error peaks at t = 1)."""
    r = min_peak_input(DI_A, DI_B, np.linspace(0.0, 3.0, 31), [0.0, 0.0],
                       lower=lambda s: s - 0.5, upper=lambda s: s + 0.5)
    assert r.success
    assert r.u_peak == pytest.approx(1.0, rel=1e-7)
    np.testing.assert_allclose(r.u[:10], 1.0, rtol=1e-6)   # full acceleration until t = 1


def test_an_infeasible_lp_is_a_status_not_a_success():
    r = min_peak_input(DI_A, DI_B, np.linspace(0.0, 2.0, 11), [0.0, 0.0], x_final=[1.0, 0.0], upper=0.5)
    assert r.status == "infeasible" and not r.success
    assert math.isnan(r.u_peak) and r.u.size == 0


def test_second_stages_keep_the_optimal_peak():
    t = np.linspace(0.0, 3.0, 31)
    base = min_peak_input(DI_A, DI_B, t, [0.0, 0.0], lower=lambda s: s - 0.5, upper=lambda s: s + 0.5)
    for second in ("input", "centre", "input+centre"):
        r = min_peak_input(DI_A, DI_B, t, [0.0, 0.0], lower=lambda s: s - 0.5, upper=lambda s: s + 0.5,
                           second=second)
        assert r.success
        assert r.u_peak <= base.u_peak * (1 + 1.1e-6)


def test_exact_discretization_matches_the_robot_simulator_when_linear():
    """g = 0: the FJR is linear; x_{j+1} = Phi x_j + Gamma u must equal the CVODES trajectory."""
    p = FJRParameters(g=0.0)
    A = [[0, 1, 0, 0], [-p.k / p.I, 0, p.k / p.I, 0], [0, 0, 0, 1], [p.k / p.J, 0, -p.k / p.J, 0]]
    t = np.linspace(0.0, 0.5, 11)
    D = discretize(A, [0, 0, 0, 1 / p.J], t, n_check=1)
    x = np.zeros(4)
    xs = [x]
    for j in range(t.size - 1):
        x = D.phi[j] @ x + D.gamma[j] * 3.0
        xs.append(x)
    sim = simulate_open_loop([0, 0, 0, 0], params=p, torque=3.0, t_final=0.5, dt=0.05)
    np.testing.assert_allclose(np.array(xs), sim.states.T, atol=1e-8)


def test_floor_grid_is_geometric_then_uniform():
    g = floor_grid(5.0)
    h = np.diff(g)
    assert g[0] == 0.0 and g[-1] == 5.0
    assert h[0] == pytest.approx(1e-5)
    np.testing.assert_allclose(h[1:20] / h[:19], 1.05)
    assert h.max() == pytest.approx(0.01, rel=1e-3)
    assert 600 < h.size < 650


def test_steady_state_torque_is_the_inverse_dynamics():
    """Applied from the matching state, u_ss makes q1 follow sin 8t (checked over 1 s)."""
    p = FJRParameters()
    t = np.linspace(0.0, 1.0, 5)
    # initial state on the steady-state trajectory: q2 = q1 + (I q1'' + mgl sin q1)/k
    w = 8.0
    x0 = [0.0, w, 0.0, w + (p.I * (-w**3) + p.mgl * w) / p.k]   # q2' at t = 0
    sim = simulate_open_loop(x0, params=p, torque=lambda s: _u_ss_casadi(s, p), t_final=1.0, dt=0.25)
    np.testing.assert_allclose(sim.q1, np.sin(8 * t), atol=1e-6)
    tt = np.linspace(0, 2 * np.pi / 8, 4001)
    assert 80.0 < np.max(np.abs(steady_state_torque(tt))) < 85.0     # about 1e2 (82.2)


def _u_ss_casadi(s, p):
    w = 8.0
    q, dq, ddq, d4q = ca.sin(w * s), w * ca.cos(w * s), -w**2 * ca.sin(w * s), w**4 * ca.sin(w * s)
    ddq2 = ddq + (p.I * d4q + p.mgl * (ca.cos(q) * ddq - ca.sin(q) * dq**2)) / p.k
    return p.J * ddq2 + p.I * ddq + p.mgl * ca.sin(q)


# ------------------------------------------------------------------------ the FJR floor

@pytest.fixture(scope="module")
def floor03():
    return torque_floor(0.3)


def test_floor_at_0_3_meets_the_bound_on_its_own_check(floor03):
    r = floor03
    assert r.success and r.status == "optimal"
    assert r.e_inf <= 0.3 * (1 + 1e-3)
    assert r.u_inf == pytest.approx(r.u_peak, rel=1e-12)
    assert r.u_peak == pytest.approx(FLOOR_03, rel=2e-3)
    assert r.e_lp <= 0.3 and r.iterations >= 1
    json.dumps(r.to_dict(signals=True))


def test_floor_at_0_3_resimulated_independently(floor03):
    """CVODES (simulate_open_loop) under the LP torque as a CasADi piecewise constant, on a
    1e-4 s output grid: the error stays within e_max to 1e-3 and touches it (the bound is active)."""
    r = floor03
    torque = lambda s: ca.pw_const(s, ca.SX(ca.DM(r.t[1:-1])), ca.SX(ca.DM(r.u)))  # noqa: E731
    sim = simulate_open_loop([0.0, 0.0, 0.0, 0.0], torque=torque, t_final=5.0, dt=1e-4)
    e = np.abs(np.sin(8 * sim.t) - sim.q1)
    assert e.max() <= 0.3 * (1 + 1e-3)
    assert e.max() >= 0.3 * (1 - 1e-3)
    # after the transient the torque is the steady-state one and the error small (measured < 1e-3)
    assert np.max(e[sim.t > 1.0]) < 0.01


@pytest.fixture(scope="module")
def fast_curve():
    return torque_floor_curve([0.1, 0.3, 0.5], **FAST)


def test_floor_decreases_with_e_max_and_its_exponent(fast_curve, floor03):
    c = fast_curve
    assert all(r.success for r in c.points)
    u = c.u_values
    assert u[0] > u[1] > u[2]
    # the 1 s horizon reproduces the 5 s floor (measured to 4e-7 relative)
    assert u[1] == pytest.approx(floor03.u_peak, rel=1e-4)
    # measured: -3.185 over these 3 points (the benchmark, 0.04..0.5: -3.105; local slopes
    # -3.01 near 0.04 to -3.57 near 0.5); the band [-3.6, -2.6] is broad on purpose
    assert -3.6 < c.exponent < -2.6
    md = c.to_markdown()
    assert md.count("\n| ") == 3 and "e_max^" in md     # 3 data rows
    json.dumps(c.to_dict())


def test_an_unmet_nonlinear_check_is_not_a_success():
    """One LP about the reference only: at e_max = 0.5 the nonlinear error exceeds the bound
    (measured 0.515) and the result says so."""
    r = torque_floor(0.5, max_iter=1, **FAST)
    assert r.status == "not_converged" and not r.success
    assert r.e_inf > 0.5 * (1 + 1e-3)
    assert "not met" in r.message


@pytest.mark.parametrize("bad", [0.0, -0.1, math.nan, math.inf, "x", True, None])
def test_bad_e_max_raises_input_error(bad):
    with pytest.raises(InputError, match="e_max"):
        torque_floor(bad)


@pytest.mark.parametrize("kwargs, name", [
    ({"t_final": 0.0}, "t_final"), ({"t_final": math.inf}, "t_final"), ({"reference": (1.0,)}, "reference"),
    ({"reference": (1.0, -8.0)}, "omega"), ({"n_intervals": 0}, "n_intervals"), ({"growth": 1.0}, "growth"),
    ({"h_min": 1.0}, "h_min"), ({"solver": "cvxpy"}, "solver"), ({"params": "robot"}, "params"),
    ({"max_iter": 0}, "max_iter"), ({"n_check": -1}, "n_check"), ({"tol": -1.0}, "tol"),
])
def test_bad_arguments_raise_input_error_naming_them(kwargs, name):
    with pytest.raises(InputError, match=name):
        torque_floor(0.3, **kwargs)


def test_bad_curve_and_lp_input():
    with pytest.raises(InputError, match="empty"):
        torque_floor_curve([])
    with pytest.raises(InputError, match="e_values"):
        torque_floor_curve([0.1, -1.0])
    with pytest.raises(InputError, match="A must"):
        min_peak_input([1.0, 2.0], DI_B, [0, 1], [0, 0])
    with pytest.raises(InputError, match="t_grid"):
        min_peak_input(DI_A, DI_B, [0, 0], [0, 0])
    with pytest.raises(InputError, match="x0"):
        min_peak_input(DI_A, DI_B, [0, 1], [0, 0, 0])
    with pytest.raises(InputError, match="second"):
        min_peak_input(DI_A, DI_B, [0, 1], [0, 0], second="fuel")


def test_floor_module_does_not_use_cvxpy():
    import qftopt.fjr.floor as floor

    src = open(floor.__file__, encoding="utf-8").read()
    assert "import cvxpy" not in src and "from cvxpy" not in src


# ------------------------------------------------------------------------------ the chart

def test_plot_effort_accuracy(fast_curve):
    import matplotlib.pyplot as plt

    from qftopt.plotting import plot_effort_accuracy

    names = {"QFT (F2)": "QFT (F2)", "QFT (F3)": "QFT (F3)", "Robust PID": "Robust PID",
             "Composite H-infinity": "Composite H-inf"}
    rows = [{"name": names[k], "e_inf": v["e_inf"], "u_inf": v["u_inf"], "kind": "paper"}
            for k, v in TABLE1.items()]
    rows.append({"name": "qftopt 2/2", "e_inf": 0.2, "u_inf": 3e4, "kind": "qftopt"})
    ax = plot_effort_accuracy(fast_curve, rows)
    gids = {a.get_gid(): a for a in ax.get_lines()}
    floor, three = gids["qft-floor"], gids["qft-floor-3x"]
    np.testing.assert_allclose(three.get_ydata(), 3 * floor.get_ydata())
    assert ax.get_xscale() == ax.get_yscale() == "log"
    assert gids["qft-effort-row:QFT (F2)"].get_marker() != gids["qft-effort-row:qftopt 2/2"].get_marker()
    labels = [t for t in ax.texts if str(t.get_gid()).startswith("qft-effort-label:")]
    assert len(labels) == len(rows)
    r = ax.figure.canvas.get_renderer()
    boxes = [t.get_window_extent(r) for t in labels]
    assert not any(boxes[i].overlaps(boxes[j]) for i in range(len(boxes)) for j in range(i))
    # its to_dict() works as well, and an existing Axes is used
    fig, ax2 = plt.subplots()
    assert plot_effort_accuracy(fast_curve.to_dict(), ax=ax2).ax is ax2
    with pytest.raises(InputError, match="rows"):
        plot_effort_accuracy(fast_curve, [{"name": "x", "e_inf": -1.0, "u_inf": 1.0}])
    with pytest.raises(InputError, match="lacks"):
        plot_effort_accuracy(fast_curve, [{"name": "x"}])
    plt.close("all")
