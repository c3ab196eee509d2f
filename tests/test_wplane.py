"""The w' plane change of variable and the time-base checks, against direct evaluation in z."""
from __future__ import annotations

import control
import numpy as np
import pytest

from qftopt.exceptions import InputError
from qftopt.timebase import ANY, check_timebase, timebase_of
from qftopt.wplane import sampled_to_w, tf_from_w, tf_to_w, unwarp, w_to_z, warp, z_to_w
from qftopt.zoh import SampledModels


def _random_rows(rng: np.random.Generator, n: int, deg: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random proper z-transfer functions with roots in |z| < 1.2."""
    zr = rng.uniform(0.05, 1.2, (n, deg)) * np.exp(1j * rng.uniform(-np.pi, np.pi, (n, deg)))
    pr = rng.uniform(0.05, 1.2, (n, deg)) * np.exp(1j * rng.uniform(-np.pi, np.pi, (n, deg)))
    zr[:, 1::2] = np.conj(zr[:, 0::2])[:, : zr[:, 1::2].shape[1]]
    pr[:, 1::2] = np.conj(pr[:, 0::2])[:, : pr[:, 1::2].shape[1]]
    num = np.array([np.real(np.poly(r)) for r in zr]) * rng.uniform(0.5, 2.0, (n, 1))
    den = np.array([np.real(np.poly(r)) for r in pr])
    return num, den


@pytest.mark.parametrize("T", [1e-3, 0.01, 0.1, 1.0])
def test_w_form_equals_z_form_on_the_unit_circle(T: float) -> None:
    rng = np.random.default_rng(7)
    num, den = _random_rows(rng, 20, 4)
    nw, dw = z_to_w(num, den, T)
    omega = np.linspace(0.01, 0.99, 57) * np.pi / T
    z = np.exp(1j * omega * T)
    nu = warp(omega, T)
    for i in range(num.shape[0]):
        hz = np.polyval(num[i], z) / np.polyval(den[i], z)
        hw = np.polyval(nw[i], 1j * nu) / np.polyval(dw[i], 1j * nu)
        np.testing.assert_allclose(hw, hz, rtol=1e-9, atol=0)


def test_round_trip_and_stability_map() -> None:
    rng = np.random.default_rng(3)
    num, den = _random_rows(rng, 50, 3)
    nw, dw = z_to_w(num, den, 0.05)
    nz, dz = w_to_z(nw, dw, 0.05)
    np.testing.assert_allclose(nz, num / den[:, :1], rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(dz, den / den[:, :1], rtol=1e-9, atol=1e-11)
    for i in range(den.shape[0]):
        inside = bool(np.all(np.abs(np.roots(den[i])) < 1))
        lhp = bool(np.all(np.roots(np.trim_zeros(dw[i], "f")).real < 0))
        assert inside == lhp


def test_warp_unwarp_closed_form() -> None:
    T = 0.02
    w = np.array([0.0, 1.0, 10.0, 100.0, 150.0])
    np.testing.assert_allclose(warp(w, T), 2 / T * np.tan(w * T / 2), rtol=1e-15)
    np.testing.assert_allclose(unwarp(warp(w, T), T), w, rtol=1e-13, atol=1e-15)
    assert np.isinf(warp(np.pi / T, T)) and unwarp(np.inf, T) == pytest.approx(np.pi / T, rel=1e-15)
    with pytest.raises(InputError, match="sample time"):
        warp(1.0, 0.0)


def test_tf_conversions_and_the_nyquist_limit() -> None:
    T = 0.1
    G = control.tf([2.0, -1.0], [1.0, -1.0], T)        # integrator at z = 1
    Gw = tf_to_w(G)
    assert Gw.dt == 0
    # z = -1 is w = infinity: the w' high-frequency gain is G(-1)
    assert Gw.num[0][0][0] / Gw.den[0][0][0] == pytest.approx(abs(G(-1.0)), rel=1e-12)
    assert abs(Gw.den[0][0][-1]) < 1e-12                 # pole at w = 0
    back = tf_from_w(Gw, T)
    z = np.exp(1j * np.array([0.3, 1.0, 20.0]) * T)
    np.testing.assert_allclose(back(z), G(z), rtol=1e-12)
    with pytest.raises(InputError, match="continuous"):
        tf_to_w(control.tf([1.0], [1.0, 1.0]))
    with pytest.raises(InputError, match="continuous"):
        tf_from_w(G, T)


def test_sampled_models_to_w() -> None:
    h = SampledModels(np.array([[0.0, 0.3, 0.1]]), np.array([[1.0, -1.2, 0.35]]), 0.01)
    m = sampled_to_w(h)
    omega = np.array([1.0, 50.0, 300.0])
    np.testing.assert_allclose(m.freqresp(warp(omega, 0.01)), h.freqresp(omega), rtol=1e-10)
    assert np.all(m.delay == 0)


def test_pole_at_minus_one_is_refused() -> None:
    with pytest.raises(InputError, match="z = -1"):
        z_to_w([1.0, 0.0], [1.0, 1.0], 0.1)


def test_timebase_checks() -> None:
    Gd, Gc = control.tf([1], [1, -0.5], 0.1), control.tf([1], [1, 1])
    assert timebase_of(Gd) == 0.1 and timebase_of(Gc) is None and timebase_of(3) == ANY
    assert check_timebase(2.0, 0.1, "controller", "the templates") == ANY
    with pytest.raises(InputError, match=r"controller is discrete \(dt = 0.1 s\) but the templates are continuous"):
        check_timebase(Gd, None, "controller", "the templates")
    with pytest.raises(InputError, match=r"dt = 0.2 s.*dt = 0.1 s"):
        check_timebase(control.tf([1], [1, -0.5], 0.2), 0.1, "prefilter", "the templates")
    with pytest.raises(InputError, match="unspecified"):
        timebase_of(control.tf([1], [1, -0.5], True))


def test_rows_of_lower_degree_get_no_spurious_pole_at_2_over_T() -> None:
    # a delay-free plant padded to the width of a delayed one (SampledModels rows share a width): its
    # w' form must keep its own degree, not gain the common factor (1 - w T/2) (a pole at w = +2/T)
    T = 0.005
    num = np.array([[0.0, 0.0, -4.708e-4, 5.2036e-4], [0.0, -9.883e-5, -2.6323e-4, 4.1162e-4]])
    den = np.array([[0.0, 1.0, -1.9827018, 0.98265224], [1.0, -1.9827018, 0.98265224, 0.0]])
    nw, dw = z_to_w(num, den, T)
    poles0 = np.roots(np.trim_zeros(dw[0], "f"))
    assert poles0.size == 2 and not np.any(np.isclose(poles0, 2 / T, rtol=1e-6))
    assert np.trim_zeros(dw[1], "f").size == 4          # the delayed row keeps its degree 3
    omega = np.array([0.5, 20.0, 300.0])
    z = np.exp(1j * omega * T)
    for i in range(2):
        np.testing.assert_allclose(np.polyval(nw[i], 1j * warp(omega, T)) / np.polyval(dw[i], 1j * warp(omega, T)),
                                   np.polyval(num[i], z) / np.polyval(den[i], z), rtol=1e-9)
