"""Discrete controller structures (issue 19, point 2): ControllerStructure(..., dt=T).

The parameters are those of the w'-plane form G_w(w) (w = (2/T)(z - 1)/(z + 1)); every check
here is against an independent evaluation in z: the returned discrete transfer function at
z = exp(j omega T) (numpy polyval of its coefficients and python-control's own frequency
response), its roots (numpy), and numerical quadrature for the noise RMS gain.
"""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.integrate import quad

import qftopt as qft
from qftopt.controllers import ROOT_CAP_FACTOR, ROOT_CAP_OMEGA, ControllerStructure
from qftopt.discretize import noise_rms_gain
from qftopt.wplane import tf_from_w, warp

STRUCTURES = [(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 2, 0), (2, 2, 0), (2, 3, 1), (3, 3, 0), (1, 1, 1), (0, 2, 1),
              (2, 4, 0), (4, 4, 2)]


def _random_params(st: ControllerStructure, rng: np.random.Generator, omega_band=(0.5, 50.0),
                   widen: bool = False) -> np.ndarray:
    """Uniform within the bounds for the band (``widen``: the synthesis' root range, 0.01 to 10 times
    the band: roots within 1e-5 of z = 1, where z coefficients lose digits; for the root checks)."""
    f = (0.01, 10.0) if widen else (1.0, 1.0)
    lo, hi = st.bounds(omega_band[0] * f[0], omega_band[1] * f[1], gain=(1e-3, 1e3))
    return rng.uniform(lo, hi)


def _z_response(G, omega, T):
    num, den = np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float)
    z = np.exp(1j * np.asarray(omega) * T)
    return np.polyval(num, z) / np.polyval(den, z)


def _condition(G, omega, T):
    """Relative condition number of evaluating G's z coefficients at exp(j omega T):
    sum_k |c_k| / |p(z)| for the numerator plus the denominator (polyval, and the coefficients'
    own rounding, lose this many ulps near z = 1 when the roots cluster there)."""
    z = np.exp(1j * np.asarray(omega) * T)
    out = 0.0
    for c in (np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float)):
        with np.errstate(divide="ignore"):
            out = out + np.sum(np.abs(c)) / np.abs(np.polyval(c, z))
    return out


@pytest.mark.parametrize("T", [0.01, 0.05, 0.2])
@pytest.mark.parametrize("zpi", STRUCTURES)
def test_response_equals_discrete_tf_on_the_unit_circle(T, zpi):
    """log_response at omega = G(exp(j omega T)) of to_tf (numpy and python-control), to 1e-10,
    on (0, pi/T] including pi/T itself, for every real/complex split."""
    z, p, i = zpi
    rng = np.random.default_rng(100 * z + 10 * p + i)
    nyq = math.pi / T
    omega = np.r_[np.geomspace(1e-3 * nyq, 0.999 * nyq, 37), nyq]
    worst = [0.0, 0.0]        # largest error, and largest where the reference is well conditioned
    for st in ControllerStructure(z, p, integrators=i, dt=T).variants():
        for _ in range(3):
            x = _random_params(st, rng)
            G = st.to_tf(x)
            assert G.dt == T
            lm, ph = st.log_response(x, omega)
            mine = np.exp(lm + 1j * ph)
            ref = _z_response(G, omega, T)
            ctl = G.frequency_response(omega[:-1]).complex.ravel()
            scale = np.maximum(np.abs(ref), 1e-300)
            err = np.abs(mine - ref) / scale
            # the reference's own rounding: 1e-10, or more where the z coefficients are ill-conditioned
            # (roots clustered near z = 1, evaluated near z = 1)
            tol = 1e-10 + 20 * np.finfo(float).eps * _condition(G, omega, T)
            # a zero at z = -1 (w' relative degree >= 1): G(-1) = 0 exactly, compared absolutely
            if st.relative_degree >= 1:
                assert lm[-1] == -np.inf and abs(ref[-1]) <= 1e-9 * np.max(np.abs(ref))
                err, tol = err[:-1], tol[:-1]
            assert np.all(err <= tol), (st.label, np.max(err / tol))
            assert np.all(np.abs(mine[:-1] - ctl) / np.abs(ctl) <= tol[:len(ctl)])
            worst[0] = max(worst[0], float(np.max(err)))
            worst[1] = max(worst[1], float(np.max(err[tol[:err.size] <= 2e-10]))) if np.any(tol <= 2e-10) else worst[1]
    print(f"{z}/{p}+{i}i T={T}: max relative error {worst[0]:.2e}, {worst[1]:.2e} where well conditioned")
    assert worst[1] <= 1e-10


@pytest.mark.parametrize("zpi", STRUCTURES)
def test_roots_inside_the_unit_circle_and_integrators_at_one(zpi):
    """Random parameters within bounds: every pole and zero in |z| < 1, the integrators at z = 1."""
    z, p, i = zpi
    T = 0.02
    rng = np.random.default_rng(7 + z + 3 * p + 11 * i)
    for st in ControllerStructure(z, p, integrators=i, dt=T).variants():
        for _ in range(20):
            x = _random_params(st, rng, (0.5, 100.0))
            G = st.to_tf(x)
            num = np.trim_zeros(np.asarray(G.num[0][0], float), "f")
            den = np.asarray(G.den[0][0], float)
            # the integrators are factors (z - 1): the remainder of the division vanishes
            rest = den
            for _ in range(i):
                rest, rem = np.polydiv(rest, [1.0, -1.0])
                assert abs(rem[-1]) <= 1e-12 * np.sum(np.abs(den))
            poles = np.roots(rest) if rest.size > 1 else np.zeros(0)
            assert np.all(np.abs(poles) < 1.0)
            zeros = np.roots(num) if num.size > 1 else np.zeros(0)
            # the w' relative degree puts r zeros at z = -1 (on the circle); every other zero is inside
            at_m1 = np.abs(zeros + 1.0) <= 1e-5
            assert int(at_m1.sum()) == st.relative_degree
            assert np.all(np.abs(zeros[~at_m1]) < 1.0)


def test_integrator_is_exactly_z_minus_one():
    st = ControllerStructure(0, 0, integrators=1, dt=0.1)
    G = st.to_tf([math.log(5.0)])                      # 5/w = 0.25 (z + 1)/(z - 1)
    assert np.allclose(G.den[0][0], [1.0, -1.0], rtol=0, atol=1e-15)
    assert np.allclose(G.num[0][0], [0.25, 0.25], rtol=1e-14)


@pytest.mark.parametrize("zpi", STRUCTURES)
def test_from_tf_round_trip(zpi):
    z, p, i = zpi
    T = 0.05
    rng = np.random.default_rng(zpi[0] * 7 + zpi[1] * 5 + zpi[2])
    for st in ControllerStructure(z, p, integrators=i, dt=T).variants():
        for _ in range(3):
            # keep the roots within a few decades of each other so that the z coefficients are exact
            x = _random_params(st, rng, (1.0, 10.0))
            G = st.to_tf(x)
            x2 = st.from_tf(G)
            G2 = st.to_tf(x2)
            w = np.geomspace(0.01, 0.99 * math.pi / T, 50)
            # 1e-8, or more where the z coefficients are ill-conditioned (integrators at z = 1, low omega)
            tol = 1e-8 + 20 * np.finfo(float).eps * (_condition(G, w, T) + _condition(G2, w, T))
            assert np.all(np.abs(_z_response(G2, w, T) / _z_response(G, w, T) - 1) <= tol)
            assert abs(x2[0] - x[0]) <= 1e-8


def test_from_tf_of_a_c2d_controller():
    """A tustin-discretized lead controller is in the class (its roots are inside the unit circle)."""
    T = 0.01
    Gc = control.tf([10.0, 20.0], [1.0, 100.0])
    Gd = qft.discretize_controller(Gc, T, "tustin")
    st = ControllerStructure(1, 1, dt=T)
    x = st.from_tf(Gd)
    # tustin is the w' map with nu = omega: the w' roots are the continuous ones, the gain too
    assert np.allclose(np.exp(x), [10.0, 2.0, 100.0], rtol=1e-9)
    assert math.isclose(st.hf_gain(x), abs(complex(Gd(-1.0))), rel_tol=1e-12)


@pytest.mark.parametrize("zpi", [(1, 1, 0), (2, 2, 0), (3, 2, 1), (0, 0, 0), (2, 0, 2), (4, 3, 1)])
def test_hf_gain_is_the_gain_at_nyquist(zpi):
    """w' relative degree 0: hf_gain = |G(-1)|, evaluated on the returned z transfer function."""
    z, p, i = zpi
    assert z == p + i
    rng = np.random.default_rng(3)
    for st in ControllerStructure(z, p, integrators=i, dt=0.01).variants():
        for _ in range(5):
            x = _random_params(st, rng)
            G = st.to_tf(x)
            assert math.isclose(st.hf_gain(x), abs(complex(G(-1.0))), rel_tol=1e-9)
            assert complex(G(-1.0)).real > 0


def test_hf_gain_with_relative_degree_is_the_w_prime_high_frequency_gain():
    """r >= 1: G(-1) = 0 and hf_gain = lim nu^r |G_w(j nu)| (checked just below Nyquist in z)."""
    T = 0.01
    st = ControllerStructure(1, 3, dt=T)
    x = np.log([7.0, 3.0, 20.0, 50.0, 90.0])
    G = st.to_tf(x)
    assert abs(complex(G(-1.0))) <= 1e-12
    w = math.pi / T * (1 - 1e-4)
    nu = float(warp(w, T))          # 1.3e6: G_w(j nu) (j nu)^2 / k = 1 + O((|root| / nu)^2) = 1 + O(1e-8)
    assert math.isclose(nu ** 2 * abs(complex(G(np.exp(1j * w * T)))), st.hf_gain(x), rel_tol=1e-6)


def test_polynomials_are_in_w_prime():
    T = 0.05
    st = ControllerStructure(2, 2, dt=T)
    x = np.log([2.0, 3.0, 0.4, 30.0, 0.6])
    x[2], x[4] = 0.4, 0.6                   # dampings
    num, den = st.polynomials(x)
    Gw = control.tf(num, den)
    G = st.to_tf(x)
    w = np.array([0.3, 3.0, 30.0])
    assert np.allclose(Gw(1j * warp(w, T)), _z_response(G, w, T), rtol=1e-12)
    cn, cd = st.polynomial_coefficients(x)
    assert np.allclose(np.array(cn, float), num) and np.allclose(np.array(cd, float), den)
    assert np.allclose(tf_from_w(Gw, T).num[0][0], G.num[0][0])


def test_jacobian_matches_finite_differences():
    T = 0.02
    st = ControllerStructure(2, 3, integrators=1, zero_pairs=1, pole_pairs=1, dt=T)
    x = np.array([0.3, math.log(4.0), 0.5, math.log(30.0), math.log(60.0), 0.3])
    om = np.array([0.5, 5.0, 50.0, 150.0, math.pi / T])
    Jm, Jp = st.log_response_jacobian(x, om)
    h = 1e-6
    for k in range(x.size):
        e = np.zeros(x.size)
        e[k] = h
        lp, pp = st.log_response(x + e, om[:-1])
        lm_, pm = st.log_response(x - e, om[:-1])
        assert np.allclose(Jm[:-1, k], (lp - lm_) / (2 * h), atol=1e-6)
        assert np.allclose(Jp[:-1, k], (pp - pm) / (2 * h), atol=1e-6)
    # at pi/T the limit depends on the gain alone
    assert Jm[-1].tolist() == [1.0] + [0.0] * (x.size - 1) and not np.any(Jp[-1])


def test_casadi_evaluation_matches_numpy():
    ca = pytest.importorskip("casadi")
    from qftopt.synthesis.ipopt import _CasadiOps

    T = 0.01
    st = ControllerStructure(2, 2, integrators=1, dt=T)
    x0 = np.array([0.2, math.log(3.0), 0.4, math.log(80.0), 0.7])
    om = np.array([0.2, 2.0, 20.0, 200.0, 300.0])
    ops = _CasadiOps(ca)
    xs = ca.SX.sym("x", x0.size)
    lm, ph = st.log_response(xs, om, ops)                     # numeric omega
    f = ca.Function("f", [xs], [lm, ph])
    a, b = (np.asarray(v, float).ravel() for v in f(x0))
    ws = ca.SX.sym("w")
    lms, phs = st.log_response(xs, ws, ops)                   # symbolic omega (the mapped IPOPT graph)
    g = ca.Function("g", [xs, ws], [lms, phs])
    ref_m, ref_p = st.log_response(x0, om)
    assert np.allclose(a, ref_m, rtol=1e-12) and np.allclose(b, ref_p, rtol=1e-12)
    for k, w in enumerate(om):
        c, d = (float(v) for v in g(x0, w))
        assert math.isclose(c, ref_m[k], rel_tol=1e-12) and math.isclose(d, ref_p[k], rel_tol=1e-12)


def test_bounds_spread_start_and_root_cap():
    T = 0.01
    st = ControllerStructure(1, 2, dt=T)
    cap = ROOT_CAP_FACTOR * (2 / T) * math.tan(ROOT_CAP_OMEGA * math.pi / 2)
    assert math.isclose(st.root_cap(), cap)
    lo, hi = st.bounds(0.001, 1000.0)                        # 1000 rad/s > pi/T: the cap
    assert math.isclose(math.exp(hi[1]), cap) and math.isclose(math.exp(lo[1]), float(warp(0.001, T)))
    lo2, hi2 = st.bounds(0.001, 100.0)
    assert math.isclose(math.exp(hi2[1]), float(warp(100.0, T)))
    x = st.spread_start(0.1, 3000.0)
    assert np.all(x[1:] <= hi[1] + 1e-12) and np.all(x[1:] >= lo[1])
    # the continuous structure is unchanged
    lo_c, hi_c = ControllerStructure(1, 2).bounds(0.001, 1000.0)
    assert math.isclose(math.exp(hi_c[1]), 1000.0) and math.isclose(math.exp(lo_c[1]), 0.001)


def test_label_to_dict_variants_carry_dt():
    st = ControllerStructure(2, 2, integrators=1, dt=0.01)
    assert st.label == "2/2+1i (dt = 0.01 s)"
    assert st.to_dict()["dt"] == 0.01 and ControllerStructure(1, 1).to_dict()["dt"] is None
    assert all(v.dt == 0.01 for v in st.variants())
    assert qft.controllers.lead_lag(dt=0.1).dt == 0.1 and qft.controllers.pid(dt=0.1).dt == 0.1


@pytest.mark.parametrize("bad", [0.0, -0.01, math.inf, math.nan, "0.1", True])
def test_bad_sample_time(bad):
    with pytest.raises(qft.InputError, match="dt"):
        ControllerStructure(1, 1, dt=bad)


def test_time_base_mismatch_in_from_tf():
    st = ControllerStructure(1, 1, dt=0.01)
    with pytest.raises(qft.InputError, match="continuous"):
        st.from_tf(control.tf([1.0, 2.0], [1.0, 3.0]))
    with pytest.raises(qft.InputError, match="0.02"):
        st.from_tf(control.tf([1.0, 0.5], [1.0, -0.2], 0.02))
    with pytest.raises(qft.InputError, match="discrete"):
        ControllerStructure(1, 1).from_tf(control.tf([1.0, 0.5], [1.0, -0.2], 0.01))
    # a zero outside the unit circle is not in the class (it is in the right half w'-plane)
    with pytest.raises(qft.InputError, match="unit disc"):
        st.from_tf(control.tf([1.0, -1.5], [1.0, -0.2], 0.01))
    # a number is a gain for either time base
    assert np.allclose(ControllerStructure(0, 0, dt=0.01).from_tf(3.0), [math.log(3.0)])


# ----------------------------------------------------------------------------- noise RMS gain
def _quadrature_rms(G) -> float:
    f = lambda t: abs(complex(G(np.exp(1j * t)))) ** 2  # noqa: E731
    val, _ = quad(f, 0.0, math.pi, limit=400, epsabs=1e-14, epsrel=1e-12)
    return math.sqrt(val / math.pi)


@pytest.mark.parametrize("seed", range(6))
def test_noise_rms_gain_against_quadrature(seed):
    rng = np.random.default_rng(seed)
    T = 0.01
    st = ControllerStructure(2, 3, dt=T, complex_pairs=bool(seed % 2))
    x = _random_params(st, rng, (1.0, 100.0))
    G = st.to_tf(x)
    ref = _quadrature_rms(G)
    assert math.isclose(noise_rms_gain(G), ref, rel_tol=1e-8), (noise_rms_gain(G), ref)


def test_noise_rms_gain_closed_forms_and_limits():
    # first order: sum of (0.5^k)^2 = 4/3
    assert math.isclose(noise_rms_gain(control.tf([1.0], [1.0, -0.5], 0.1)), math.sqrt(4 / 3), rel_tol=1e-14)
    # a gain, and an integrator (a pole on the unit circle)
    assert noise_rms_gain(2.5) == 2.5
    assert noise_rms_gain(ControllerStructure(1, 1, integrators=1, dt=0.1).to_tf([0.0, 0.0, 1.0])) == math.inf
    # a pole outside the unit circle: the integral is still finite (the reflected pole)
    Gu = control.tf([1.0, 0.3], [1.0, -1.8, 0.5], 0.1)
    assert np.max(np.abs(np.roots([1.0, -1.8, 0.5]))) > 1
    assert math.isclose(noise_rms_gain(Gu), _quadrature_rms(Gu), rel_tol=1e-8)
    with pytest.raises(qft.InputError, match="continuous"):
        noise_rms_gain(control.tf([1.0], [1.0, 1.0]))
    with pytest.raises(qft.InputError, match="causal"):
        noise_rms_gain(control.tf([1.0, 0.0, 0.0], [1.0, 0.5], 0.1))
