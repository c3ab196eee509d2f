"""Synthesis in z (issue 19, point 2): sampled templates, a discrete ControllerStructure, both backends.

The designs are checked by an independent numpy computation that shares nothing with qftopt
but the returned controller's z coefficients: the exact ZOH equivalent of Example 2's plant
k a/(s (s + a)) in closed form, the closed-loop roots in z of a fine parameter grid, and
every spec on a dense grid of (0, pi/T] (pi/T itself included).

Example 2's own specs need a loop that crosses over near 650 rad/s for the plant k = a = 10
(the continuous 1/2 design): at T = 0.01 s the ZOH's w' zero at 2/T = 200 rad/s leaves no
room (measured: the least violation 1/2 8.5 dB, 2/2 2.2 dB, 2/3 2.3 dB, 3/3 1.5 dB, all at
the tracking spec at 15 rad/s; the tustin c2d of the continuous design is unstable). The
designs here keep Example 2's plant, its robust-stability bound and its tracking models,
with the tolerance models slowed down by a factor c (design and tracking frequencies divided
by c): c = 4 at T = 0.01 s (c = 3: no design found, 4 dB short) and c = 20 at T = 0.05 s. At
T = 0.01 s the feasible set is thin (high gains that meet every row are unstable in z): IPOPT
finds it after its pre-solve misses it (about 50 s), the convex backend in about 70 s; both
are marked slow.
"""
from __future__ import annotations

import math
import time

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.problem import build_pool
from qftopt.synthesis.discrete import POOL_TOP
from qftopt.wplane import warp


# ----------------------------------------------------------------------------- independent model
def zoh_ex2(k: np.ndarray, a: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH equivalent of k a/(s (s + a)), in closed form:
    H(z) = (k/a) [(a T - 1 + E) z + (1 - E - a T E)] / ((z - 1)(z - E)),  E = exp(-a T)."""
    E = np.exp(-a * T)
    num = (k / a)[:, None] * np.stack([a * T - 1 + E, 1 - E - a * T * E], axis=1)
    den = np.stack([np.ones_like(E), -(1 + E), E], axis=1)
    return num, den


def test_closed_form_zoh_matches_control_c2d():
    T = 0.05
    for k, a in ((1.0, 1.0), (10.0, 10.0), (3.0, 7.0)):
        num, den = zoh_ex2(np.array([k]), np.array([a]), T)
        ref = control.c2d(control.tf([k * a], [1.0, a, 0.0]), T, "zoh")
        w = np.array([0.3, 3.0, 30.0])
        z = np.exp(1j * w * T)
        mine = np.polyval(num[0], z) / np.polyval(den[0], z)
        assert np.allclose(mine, ref(z), rtol=1e-12)


def scaled_specs(c: float) -> tuple[np.ndarray, list]:
    """Example 2's design frequencies and specs with the tracking models slowed down by ``c``."""
    Tl = control.tf([120.0], [c ** 3, 17 * c ** 2, 82 * c, 120.0])
    Tu = control.tf([0.6584 * c, 19.752], [c ** 2, 4 * c, 19.752])
    omega = np.array([0.1, 0.5, 1.0, 15.0, 100.0]) / c
    return omega, [qft.RobustStability(1.2), qft.Tracking(Tl, Tu, omega=np.array([0.1, 0.5, 1.0, 15.0]) / c)]


#: the slow-down of the tracking models at each sample time (see the module docstring)
SLOWDOWN = {0.01: 4.0, 0.05: 20.0}


def sampled_problem(T: float):
    c = SLOWDOWN[T]
    omega, specs = scaled_specs(c)
    plant = qft.examples.load("benchmark_ex2").plant.discretize(T)
    omega = omega[omega < math.pi / T]
    return qft.TemplateSet.from_plant(plant, omega, points=10), specs, c


def independent_check(G, T: float, specs: list, n_grid: int = 25) -> dict:
    """Closed-loop roots in z and every spec on a dense grid of (0, pi/T], over a fine (k, a) grid."""
    k, a = (v.ravel() for v in np.meshgrid(np.linspace(1, 10, n_grid), np.linspace(1, 10, n_grid)))
    pn, pd = zoh_ex2(k, a, T)
    gn = np.asarray(G.num[0][0], float)
    gd = np.asarray(G.den[0][0], float)
    # characteristic polynomial den_P den_G + num_P num_G of every plant: batched companion eigenvalues
    char = np.array([np.polyadd(np.polymul(d, gd), np.polymul(n, gn)) for n, d in zip(pn, pd)])
    char = char / char[:, :1]
    m = char.shape[1] - 1
    comp = np.zeros((char.shape[0], m, m))
    comp[:, 0, :] = -char[:, 1:]
    comp[:, np.arange(1, m), np.arange(m - 1)] = 1.0
    max_abs_z = float(np.max(np.abs(np.linalg.eigvals(comp))))
    # the dense grid on (0, pi/T], pi/T itself (z = -1) included
    nyq = math.pi / T
    w = np.r_[np.geomspace(1e-4, nyq * (1 - 1e-9), 3000), nyq]
    z = np.exp(1j * w * T)
    zp = z[:, None]
    P = (pn[:, 0] * zp + pn[:, 1]) / (zp * zp + pd[:, 1] * zp + pd[:, 2])
    Gz = np.polyval(gn, z) / np.polyval(gd, z)
    L = Gz[:, None] * P
    Tcl = L / (1 + L)
    out = {"max_abs_z": max_abs_z, "n_plants": k.size, "n_omega": w.size}
    for spec in specs:
        if isinstance(spec, qft.Tracking):
            band = (w >= spec.omega[0]) & (w <= spec.omega[-1])
            t = 20 * np.log10(np.abs(Tcl[band]))
            allowed = 20 * np.log10(np.abs(spec.upper(1j * w[band])) / np.abs(spec.lower(1j * w[band])))
            out["tracking_margin_db"] = float(np.max(t.max(axis=1) - t.min(axis=1) - allowed))
        else:
            out["rs_margin_db"] = float(np.max(20 * np.log10(np.abs(Tcl) / 1.2)))
    out["G_at_minus_1"] = abs(complex(G(-1.0)))
    return out


# ----------------------------------------------------------------------------- the designs
CASES = [pytest.param(0.01, "ipopt", marks=pytest.mark.slow),       # ~50 s on the shared 2-core machine
         pytest.param(0.01, "convex", marks=pytest.mark.slow),      # ~70 s
         (0.05, "ipopt"), (0.05, "convex")]                         # ~4 s, ~16 s


@pytest.mark.parametrize("T,backend", CASES)
def test_example2_discrete_design_verified_independently(T, backend):
    ts, specs, c = sampled_problem(T)
    assert ts.dt == T
    st = qft.ControllerStructure(1, 2, dt=T)
    t0 = time.perf_counter()
    res = qft.synthesize(ts, specs, st, backend=backend)
    elapsed = time.perf_counter() - t0
    assert res.success and res.verification.success
    G = res.controller
    assert G.dt == T and res.structure.dt == T
    chk = independent_check(G, T, specs)
    print(f"\nT = {T} s, {backend}: c = {c:g}, k_hf (w') = {res.hf_gain:.6g} ({res.hf_gain_db:.2f} dB), "
          f"|G(-1)| = {chk['G_at_minus_1']:.3g}, noise RMS = {res.noise_rms_gain:.4g}, "
          f"{elapsed:.1f} s; max |z| = {chk['max_abs_z']:.6f} over {chk['n_plants']} plants; "
          f"RS margin {chk['rs_margin_db']:.4f} dB, tracking margin {chk['tracking_margin_db']:.4f} dB "
          f"on {chk['n_omega']} frequencies")
    # every closed loop of the fine grid stable in z; every spec met on the dense grid (the synthesis
    # backs every row off by 0.01 dB; the grid plants lie between the verification's)
    assert chk["max_abs_z"] < 1.0
    assert chk["rs_margin_db"] <= 1e-3
    assert chk["tracking_margin_db"] <= 1e-3
    # 1/2 in w' has relative degree 1: a zero at z = -1 (G(-1) = 0); k_hf is the w' gain
    assert chk["G_at_minus_1"] <= 1e-9 * res.hf_gain
    assert math.isclose(res.hf_gain, res.structure.hf_gain(res.params), rel_tol=1e-12)
    poles = np.roots(np.asarray(G.den[0][0], float))
    zeros = np.roots(np.trim_zeros(np.asarray(G.num[0][0], float), "f"))
    assert np.all(np.abs(poles) < 1) and np.all(np.abs(zeros[np.abs(zeros + 1) > 1e-6]) < 1)
    # the JSON carries the sample time; the noise RMS gain is that of the controller
    d = res.to_dict()
    assert d["controller"]["dt"] == T and d["dt"] == T
    assert math.isclose(res.noise_rms_gain, qft.discretize.noise_rms_gain(G), rel_tol=1e-12)


def test_convex_from_the_ipopt_design_is_no_worse():
    """The convex backend warm-started from IPOPT's design: within 0.5 dB of it (both verified)."""
    pytest.importorskip("cvxpy")
    ts, specs, _ = sampled_problem(0.05)
    st = qft.ControllerStructure(1, 2, dt=0.05)
    a = qft.synthesize(ts, specs, st)
    b = qft.synthesize(ts, specs, st, backend="convex", options={"convex": {"placements": 2, "presolved": 1}},
                       warm_start=a.controller)
    assert a.success and b.success
    print(f"\nipopt {a.hf_gain_db:.3f} dB, convex (warm from ipopt) {b.hf_gain_db:.3f} dB")
    assert b.hf_gain_db <= a.hf_gain_db + 0.5


def test_discrete_design_with_integrator_and_crossover_objective():
    """A z-plant family (given directly in z), a PI-like discrete structure (integrator at z = 1) and the
    crossover objective (the IPOPT crossover row in w'): verified, the integrator at z = 1 exactly."""
    T = 0.1
    plant = qft.SampledPlant.from_expression("k*(1-a)/(z-a)", {"k": (1, 3), "a": (0.5, 0.9)}, dt=T)
    ts = qft.TemplateSet.from_plant(plant, [0.1, 0.5, 2.0, 10.0], points=4)
    specs = [qft.RobustStability(1.3), qft.Sensitivity(0.3, omega=[0.1, 0.5])]
    st = qft.ControllerStructure(1, 0, integrators=1, dt=T)
    for objective in ("hf_gain", "crossover"):
        res = qft.synthesize(ts, specs, st, objective=objective)
        assert res.success
        den = np.asarray(res.controller.den[0][0], float)
        assert abs(np.polyval(den, 1.0)) <= 1e-12
        assert res.noise_rms_gain == math.inf          # an integrator: infinite noise RMS of the controller alone
        # the specs on a dense grid, by direct evaluation in z over a fine (k, a) grid
        k, a = (v.ravel() for v in np.meshgrid(np.linspace(1, 3, 15), np.linspace(0.5, 0.9, 15)))
        w = np.r_[np.geomspace(1e-3, math.pi / T * (1 - 1e-9), 1500), math.pi / T]
        z = np.exp(1j * w * T)
        P = (k * (1 - a))[None, :] / (z[:, None] - a[None, :])
        L = res.controller(z)[:, None] * P
        S = 1 / (1 + L)
        assert np.max(20 * np.log10(np.abs(L * S) / 1.3)) <= 1e-3
        band = (w >= 0.1) & (w <= 0.5)
        assert np.max(20 * np.log10(np.abs(S[band]) / 0.3)) <= 1e-3


# ----------------------------------------------------------------------------- pieces
def test_pool_of_a_sampled_set_is_laid_out_in_nu():
    T = 0.01
    ts, specs, _ = sampled_problem(T)
    pool = build_pool(ts, specs, per_decade=20, extra_omega=[math.pi / T])
    top = POOL_TOP * math.pi / T
    assert math.isclose(pool.omega.max(), top, rel_tol=1e-12)       # pi/T itself moved to the top
    assert not pool.extra_specs                                       # no roll-off rows
    # near the Nyquist frequency the grid is log-spaced in nu, not in omega
    nu = warp(pool.omega[pool.omega > 100.0], T)
    ratios = nu[1:] / nu[:-1]
    assert np.max(ratios) <= 10 ** (1 / 20) * (1 + 1e-9)
    assert nu.max() > 1000 / T                                        # nu reaches 1273/T
    # the pool's plant values are those of the sampled plants at z = exp(j omega T)
    assert np.allclose(np.exp(pool.log_mag + 1j * pool.phase), ts.response(pool.omega), rtol=1e-12)


def test_continuous_pool_is_unchanged():
    pr = qft.examples.load("benchmark_ex2")
    pool = build_pool(pr.templates, pr.specs, per_decade=20)
    assert pool.omega.max() == pytest.approx(1e5) and pool.extra_specs == ()


def test_parity_interlacing_in_z_is_a_proof():
    """(z - 2)/((z - 3)(z - 0.5)): the real zeros outside the unit circle at z = 2 and z = inf (w' = 6.67
    and 20) enclose the unstable pole z = 3 (w' = 10): no stable discrete controller stabilizes it."""
    T = 0.1
    plant = qft.SampledPlant.from_expression("(z - 2)/((z - 3)*(z - 0.5))", {}, dt=T)
    ts = qft.TemplateSet.from_plant(plant, [0.5, 2.0, 10.0])
    with pytest.raises(qft.SynthesisError, match="parity interlacing") as exc:
        qft.synthesize(ts, [qft.RobustStability(2.0)], qft.ControllerStructure(1, 1, dt=T))
    res = exc.value.result
    assert res.proof == "stabilizability" and not res.success
    assert "z = 2" in res.message and "z = 3" in res.message


def test_structural_limit_at_nyquist_uses_the_bound_at_pi_over_t():
    """|S| <= W(j omega) with W = 2 s/(s + 100): continuous W -> 2 (a strictly proper loop's |S| -> 1 is
    fine), but at pi/T = 31.4 rad/s W = 0.6 < 1: every discrete controller of w' relative degree >= 1
    violates it at z = -1, reported before any solve."""
    T = 0.1
    plant = qft.SampledPlant.from_expression("k*(1-a)/(z-a)", {"k": (1, 3), "a": (0.5, 0.9)}, dt=T)
    ts = qft.TemplateSet.from_plant(plant, [0.5, 2.0], points=3)
    W = control.tf([2.0, 0.0], [1.0, 100.0])
    with pytest.raises(qft.SynthesisError, match="pi/T") as exc:
        qft.synthesize(ts, [qft.Sensitivity(W)], qft.ControllerStructure(0, 1, dt=T))
    assert exc.value.result.proof == "limits"
    assert "z = -1" in exc.value.result.message


def test_time_base_mismatch_is_refused():
    T = 0.05
    ts, specs, _ = sampled_problem(T)
    with pytest.raises(qft.InputError, match="continuous but the templates are discrete"):
        qft.synthesize(ts, specs, qft.ControllerStructure(1, 2))
    with pytest.raises(qft.InputError, match="0.01"):
        qft.synthesize(ts, specs, qft.ControllerStructure(1, 2, dt=0.01))
    pr = qft.examples.load("benchmark_ex2")
    with pytest.raises(qft.InputError, match="discrete .* but the templates are continuous"):
        qft.synthesize(pr.templates, pr.specs, qft.ControllerStructure(1, 2, dt=T))
    with pytest.raises(qft.InputError, match="warm_start is continuous"):
        qft.synthesize(ts, specs, qft.ControllerStructure(1, 2, dt=T), warm_start=control.tf([1.0], [1.0, 1.0]))


def test_convex_basis_in_w_prime_is_the_z_response():
    from qftopt.synthesis.convex import FixedPoleBasis

    T = 0.02
    b = FixedPoleBasis([-3.0, -40.0, -40.0], 2, np.array([1.0, 10.0]), dt=T)
    y = np.array([0.3, -0.2, 1.7])
    num = b.numerator(y)
    st = qft.ControllerStructure(2, 3, complex_pairs=False, dt=T)
    G = qft.wplane.tf_from_w(control.tf(num, b.den), T)
    w = np.array([0.5, 5.0, 50.0, 150.0])
    assert np.allclose(b.response(w) @ y, G(np.exp(1j * w * T)), rtol=1e-12)
    assert st.n_params == 6


def test_order_sweep_pads_discrete_designs_in_w_prime():
    """The sweep's warm start for the next structure of a chain: the predecessor with a cancelling
    zero-pole pair (exactly the same controller, in z) and a warm start with every root of the larger
    structure; both discrete, both in the class (roots inside the unit circle)."""
    from qftopt.sweep import _point_of, _warm_of

    T = 0.1
    plant = qft.SampledPlant.from_expression("k*(1-a)/(z-a)", {"k": (1, 3), "a": (0.5, 0.9)}, dt=T)
    ts = qft.TemplateSet.from_plant(plant, [0.1, 0.5, 2.0, 10.0], points=4)
    specs = [qft.RobustStability(1.3), qft.Sensitivity(0.3, omega=[0.1, 0.5])]
    res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1, dt=T))
    prev = _point_of(1, 1, res, None)
    assert prev.controller["dt"] == T and prev.tf().dt == T
    warm = _warm_of(prev, (2, 2), ts, {})
    exact = control.tf(warm["num"], warm["den"], T)
    w = np.array([0.05, 0.5, 5.0, 30.0])
    z = np.exp(1j * w * T)
    assert np.allclose(exact(z), res.controller(z), rtol=1e-10)
    st = qft.ControllerStructure(2, 2, complex_pairs=False, dt=T)      # the padded roots are real
    for num, den in ((warm["num"], warm["den"]), (warm["warm_num"], warm["warm_den"])):
        x = st.from_tf(control.tf(num, den, T))          # in the class: every root inside the unit circle
        assert np.all(np.isfinite(x))
    # the sweep itself on the chain 1/1 -> 2/2 (no high-order limit)
    sw = qft.order_sweep(ts, specs, "1/1,2/2", limit_poles=0)
    assert all(p.success for p in sw.points)
    assert all(p.controller["dt"] == T for p in sw.points)
    # the larger structure is never worse in the sweep's order (it can inherit the padded predecessor)
    assert sw.points[1].rank() <= sw.points[0].rank()
