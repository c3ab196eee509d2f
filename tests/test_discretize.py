"""qft.discretize_controller against independent computations (issue 19, point 4)."""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.signal
from numpy.polynomial import polynomial as P
from scipy.optimize import linear_sum_assignment

import qftopt as qft
from qftopt.exceptions import InputError

T = 0.02

# name -> (num, den) in s, highest power first
CONTROLLERS = {
    # lead (s+2)/(s+20) times lag (s+0.5)/(s+0.05): biproper
    "lead_lag": (3.0 * np.polymul([1, 2], [1, 0.5]), np.polymul([1, 20], [1, 0.05])),
    # PI with an integrator and a real pole: 4 (s+1)/(s (s/30+1)), strictly proper
    "pi": (4.0 * 30 * np.array([1.0, 1.0]), np.array([1.0, 30.0, 0.0])),
    # lightly damped complex pole pair, zeta = 0.02, wn = 15: relative degree 2
    "light_pair": (np.array([225.0]), np.array([1.0, 2 * 0.02 * 15, 225.0])),
    # non-minimum-phase zero at s = +3: -(s-3)/((s+1)(s+10))
    "nmp": (np.array([-1.0, 3.0]), np.polymul([1, 1], [1, 10])),
}


def _tf(name: str) -> control.TransferFunction:
    num, den = CONTROLLERS[name]
    return control.tf(num, den)


def _coeffs(G: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) normalized to a monic den, num padded to den's length."""
    num = np.trim_zeros(np.asarray(G.num[0][0], float), "f")
    den = np.asarray(G.den[0][0], float)
    num = np.concatenate([np.zeros(den.size - num.size), num])
    return num / den[0], den / den[0]


def _substitute(num: np.ndarray, den: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray]:
    """num(s)/den(s) at s = c (z - 1)/(z + 1), by numpy polynomial arithmetic.

    Both are multiplied by (z + 1)^N, N = deg den:
    p(s) -> sum_k p_k c^k (z - 1)^k (z + 1)^(N - k).
    """
    n = den.size - 1

    def sub(p_high: np.ndarray) -> np.ndarray:
        p = p_high[::-1]                                       # ascending powers of s
        out = np.zeros(1)
        for k, pk in enumerate(p):
            term = P.polymul(P.polypow([-1.0, 1.0], k), P.polypow([1.0, 1.0], n - k))
            out = P.polyadd(out, pk * c**k * term)
        return out[::-1]                                       # highest power of z first

    num_z, den_z = sub(num), sub(den)
    num_z = np.concatenate([np.zeros(den_z.size - num_z.size), num_z])
    return num_z / den_z[0], den_z / den_z[0]


def _freq(G: control.TransferFunction, w: float) -> complex:
    """G at s = j w (continuous) or z = exp(j w T) (discrete), from the coefficients."""
    x = 1j * w if G.dt == 0 else np.exp(1j * w * G.dt)
    return complex(np.polyval(G.num[0][0], x) / np.polyval(G.den[0][0], x))


def _assert_same_roots(actual: np.ndarray, expected: np.ndarray, tol: float) -> None:
    actual, expected = np.asarray(actual, complex), np.asarray(expected, complex)
    assert actual.size == expected.size, (actual, expected)
    dist = np.abs(actual[:, None] - expected[None, :])
    rows, cols = linear_sum_assignment(dist)
    assert np.max(dist[rows, cols], initial=0.0) < tol, (actual, expected)


# ---------------------------------------------------------------- tustin ----

@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_tustin_equals_the_bilinear_substitution(name):
    num, den = CONTROLLERS[name]
    Gd = qft.discretize_controller(_tf(name), T, "tustin")
    assert Gd.dt == T
    num_d, den_d = _coeffs(Gd)
    num_x, den_x = _substitute(num, den, 2.0 / T)
    np.testing.assert_allclose(den_d, den_x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(num_d, num_x, rtol=0, atol=1e-10 * max(1.0, np.abs(num_x).max()))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_tustin_agrees_with_control_c2d(name):
    Gd = qft.discretize_controller(_tf(name), T, "tustin")
    ref = control.c2d(_tf(name), T, method="tustin")
    for a, b in zip(_coeffs(Gd), _coeffs(ref)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * max(1.0, np.abs(b).max()))


# -------------------------------------------------------- tustin_prewarp ----

@pytest.mark.parametrize("name", sorted(CONTROLLERS))
@pytest.mark.parametrize("w", [1.0, 15.0, 120.0])
def test_prewarp_matches_G_exactly_at_the_prewarp_frequency(name, w):
    G = _tf(name)
    Gd = qft.discretize_controller(G, T, "tustin_prewarp", prewarp_omega=w)
    g = _freq(G, w)
    assert abs(_freq(Gd, w) - g) <= 1e-12 * abs(g)
    num, den = CONTROLLERS[name]
    num_x, den_x = _substitute(num, den, w / math.tan(w * T / 2))
    num_d, den_d = _coeffs(Gd)
    np.testing.assert_allclose(den_d, den_x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(num_d, num_x, rtol=0, atol=1e-10 * max(1.0, np.abs(num_x).max()))
    ref = control.c2d(G, T, method="bilinear", prewarp_frequency=w)
    for a, b in zip(_coeffs(Gd), _coeffs(ref)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * max(1.0, np.abs(b).max()))


def test_plain_tustin_misses_G_at_a_high_frequency_where_prewarp_does_not():
    G, w = _tf("light_pair"), 15.0          # the resonance: warping moves it
    plain = qft.discretize_controller(G, T, "tustin")
    warped = qft.discretize_controller(G, T, "tustin_prewarp", prewarp_omega=w)
    g = _freq(G, w)
    assert abs(_freq(plain, w) - g) > 1e-3 * abs(g)
    assert abs(_freq(warped, w) - g) <= 1e-12 * abs(g)


# --------------------------------------------------------------- matched ----

@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_matched_maps_every_pole_and_zero_by_exp(name):
    G = _tf(name)
    Gd = qft.discretize_controller(G, T, "matched")
    num, den = CONTROLLERS[name]
    n_inf = (den.size - 1) - (np.trim_zeros(num, "f").size - 1)
    _assert_same_roots(Gd.poles(), np.exp(np.roots(den) * T), 1e-12)
    expected_zeros = np.concatenate([np.exp(np.roots(num) * T), -np.ones(max(n_inf - 1, 0))])
    _assert_same_roots(Gd.zeros(), expected_zeros, 1e-12)
    # exactly one zero at infinity kept when G is strictly proper: relative degree 1
    num_d = np.trim_zeros(np.asarray(Gd.num[0][0], float), "f")
    assert (Gd.den[0][0].size - num_d.size) == min(n_inf, 1)


@pytest.mark.parametrize("name", ["lead_lag", "light_pair", "nmp"])
def test_matched_dc_gain_equals_G0(name):
    G = _tf(name)
    Gd = qft.discretize_controller(G, T, "matched")
    num, den = CONTROLLERS[name]
    g0 = num[-1] / den[-1]
    gd1 = np.polyval(Gd.num[0][0], 1.0) / np.polyval(Gd.den[0][0], 1.0)
    assert abs(gd1 - g0) <= 1e-12 * abs(g0)


def test_matched_with_an_integrator_matches_the_low_frequency_asymptote():
    # G = 120 (s+1)/(s (s+30)): lim s G(s) = 4 at s = 0; documented match:
    # lim ((z-1)/T) G_d(z) at z = 1 equals it, i.e. G_d/G -> 1 as w -> 0.
    G = _tf("pi")
    Gd = qft.discretize_controller(G, T, "matched")
    num_d, den_d = np.asarray(Gd.num[0][0], float), np.asarray(Gd.den[0][0], float)
    quotient, remainder = np.polydiv(den_d, [1.0, -1.0])
    assert np.abs(remainder).max() < 1e-14
    residue = np.polyval(num_d, 1.0) / np.polyval(quotient, 1.0) / T
    assert abs(residue - 4.0) < 1e-12
    w = 1e-6
    assert abs(_freq(Gd, w) / _freq(G, w) - 1.0) < 1e-6


def test_matched_against_control_matched():
    # control's matched keeps every zero at infinity and matches the DC gain:
    # ours = theirs * ((z + 1)/2)^(r - 1), r the relative degree.
    for name, r in [("lead_lag", 0), ("nmp", 1), ("light_pair", 2)]:
        G = _tf(name)
        ours = qft.discretize_controller(G, T, "matched")
        theirs = control.c2d(G, T, method="matched")
        for w in [0.1, 3.0, 40.0, 150.0]:
            z = np.exp(1j * w * T)
            expected = _freq(theirs, w) * ((z + 1) / 2) ** max(r - 1, 0)
            assert abs(_freq(ours, w) - expected) <= 1e-10 * abs(expected), (name, w)


def test_matched_zero_at_origin_low_frequency_match():
    # a washout s/(s+5): G/s -> 1/5 at 0; G_d/((z-1)/T) -> 1/5 at z = 1
    G = control.tf([1.0, 0.0], [1.0, 5.0])
    Gd = qft.discretize_controller(G, T, "matched")
    _assert_same_roots(Gd.zeros(), [1.0], 1e-15)
    w = 1e-6
    assert abs(_freq(Gd, w) / _freq(G, w) - 1.0) < 1e-6


# ------------------------------------------------------------------- zoh ----

def _discrete_step(Gd: control.TransferFunction, n: int) -> np.ndarray:
    num, den = _coeffs(Gd)
    return scipy.signal.lfilter(num, den, np.ones(n))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_zoh_is_step_invariant(name):
    num, den = CONTROLLERS[name]
    Gd = qft.discretize_controller(_tf(name), T, "zoh")
    n = 400
    t = T * np.arange(n)
    _, y = scipy.signal.step((num, den), T=t)
    yd = _discrete_step(Gd, n)
    np.testing.assert_allclose(yd, y, rtol=0, atol=1e-10 * max(1.0, np.abs(y).max()))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_zoh_agrees_with_control_c2d(name):
    Gd = qft.discretize_controller(_tf(name), T, "zoh")
    ref = control.c2d(_tf(name), T, method="zoh")
    for a, b in zip(_coeffs(Gd), _coeffs(ref)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * max(1.0, np.abs(b).max()))


def test_zoh_of_the_pi_against_its_closed_form_step_response():
    # 120 (s+1)/(s (s+30)) = 4/s + 116/(s+30): step response 4 t + (116/30)(1 - e^{-30 t})
    Gd = qft.discretize_controller(_tf("pi"), T, "zoh")
    k = np.arange(300)
    y = 4 * k * T + 116 / 30 * (1 - np.exp(-30 * k * T))
    np.testing.assert_allclose(_discrete_step(Gd, k.size), y, rtol=0, atol=1e-10)


# ------------------------------------------------------- integrator z = 1 ----

@pytest.mark.parametrize("method,kw", [("zoh", {}), ("tustin", {}), ("matched", {}),
                                       ("tustin_prewarp", {"prewarp_omega": 10.0})])
def test_integrator_goes_to_z_equal_one_for_every_method(method, kw):
    Gd = qft.discretize_controller(_tf("pi"), T, method, **kw)
    den_d = np.asarray(Gd.den[0][0], float)
    assert den_d[0] == 1.0
    assert abs(np.polyval(den_d, 1.0)) < 1e-15
    assert np.min(np.abs(Gd.poles() - 1.0)) < 1e-12
    # and the other pole where the method puts it
    other = {"zoh": math.exp(-30 * T), "matched": math.exp(-30 * T),
             "tustin": (2 / T - 30) / (2 / T + 30)}
    if method in other:
        assert np.min(np.abs(Gd.poles() - other[method])) < 1e-12


def test_static_gain_and_zero():
    for method in ("zoh", "tustin", "matched"):
        Gd = qft.discretize_controller(control.tf([2.5], [1.0]), T, method)
        assert abs(_freq(Gd, 7.0) - 2.5) < 1e-14
        Z = qft.discretize_controller(control.tf([0.0], [1.0, 1.0]), T, method)
        assert _freq(Z, 7.0) == 0


# ------------------------------------------------------------- bad input ----

@pytest.mark.parametrize("G,match", [
    (control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), "TransferFunction, got StateSpace"),
    (2.0, "TransferFunction, got float"),
    ([[1.0], [1.0, 1.0]], "TransferFunction, got list"),
    (control.tf([[[1.0], [1.0]]], [[[1.0, 1.0], [1.0, 2.0]]]), "SISO, got 1 outputs x 2 inputs"),
    (control.tf([1.0], [1.0, 0.5], 0.1), r"already discrete \(dt = 0.1\)"),
    (control.tf([1.0], [1.0, 0.5], True), r"already discrete \(dt = True\)"),
    (control.tf([1.0, 0.0, 0.0], [1.0, 1.0]),
     r"improper \(numerator degree 2 > denominator degree 1\)"),
    (control.tf([1.0, np.nan], [1.0, 1.0]), "non-finite coefficients"),
])
def test_bad_controller(G, match):
    with pytest.raises(InputError, match=match):
        qft.discretize_controller(G, T)


@pytest.mark.parametrize("bad", [0, 0.0, -0.01, float("nan"), float("inf"), "0.1", True, None])
def test_bad_sample_time(bad):
    with pytest.raises(InputError, match=r"sample time T must be ") as info:
        qft.discretize_controller(_tf("lead_lag"), bad)
    assert repr(bad) in str(info.value)


def test_unknown_method_lists_the_known_ones():
    with pytest.raises(InputError, match=r"unknown method 'euler'; known methods: "
                                         r"zoh, tustin, tustin_prewarp, matched"):
        qft.discretize_controller(_tf("lead_lag"), T, "euler")


@pytest.mark.parametrize("w", [0.0, -1.0, math.pi / T, 200.0, float("nan"), float("inf")])
def test_prewarp_out_of_range(w):
    msg = r"prewarp_omega = .* must be in \(0, pi/T\) = \(0, 157.08\)"
    with pytest.raises(InputError, match=msg) as info:
        qft.discretize_controller(_tf("lead_lag"), T, "tustin_prewarp", prewarp_omega=w)
    assert repr(w) in str(info.value)


def test_prewarp_missing_or_misused():
    with pytest.raises(InputError, match="needs prewarp_omega"):
        qft.discretize_controller(_tf("lead_lag"), T, "tustin_prewarp")
    with pytest.raises(InputError, match="must be a real number, got '10'"):
        qft.discretize_controller(_tf("lead_lag"), T, "tustin_prewarp", prewarp_omega="10")
    msg = r"prewarp_omega = 10.0 is only used by method='tustin_prewarp' \(method is 'tustin'\)"
    with pytest.raises(InputError, match=msg):
        qft.discretize_controller(_tf("lead_lag"), T, "tustin", prewarp_omega=10.0)


def test_pole_on_the_bilinear_singularity_is_refused():
    G = control.tf([1.0], [1.0, -2.0 / T])          # pole at s = 2/T = 100
    with pytest.raises(InputError, match=r"pole at s = 100, .* with T = 0.02"):
        qft.discretize_controller(G, T, "tustin")
    # the other methods handle it (an unstable pole maps to exp(100 T) = e^2)
    Gd = qft.discretize_controller(G, T, "matched")
    _assert_same_roots(Gd.poles(), [math.exp(2.0)], 1e-12)


def test_zero_on_the_bilinear_singularity_goes_to_infinity():
    # (s - 100)/(s + 1)^2 at T = 0.02: the zero maps to z = infinity; compare to the substitution
    num, den = np.array([1.0, -100.0]), np.array([1.0, 2.0, 1.0])
    Gd = qft.discretize_controller(control.tf(num, den), T, "tustin")
    num_x, den_x = _substitute(num, den, 2.0 / T)
    num_d, den_d = _coeffs(Gd)
    np.testing.assert_allclose(den_d, den_x, atol=1e-10)
    np.testing.assert_allclose(num_d, num_x, atol=1e-10 * np.abs(num_x).max())


def test_errors_are_value_errors():
    with pytest.raises(ValueError):
        qft.discretize_controller(_tf("lead_lag"), -1.0)
