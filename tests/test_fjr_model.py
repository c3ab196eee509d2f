"""Tests of qftopt.fjr.model: parameters, singular-perturbation form, manifold,
composite law and its linear analysis."""

from __future__ import annotations

import control
import numpy as np
import pytest

from qftopt.exceptions import InputError
from qftopt.fjr.model import (
    FJRParameters,
    composite_slow_plant,
    composite_terms,
    fast_poles,
    manifold_h0,
    reduced_acceleration,
    rigid_plant,
    singular_perturbation_rhs,
)

# The paper's slow controller (Taghirad & Rahimi 2005).
K_G = 2889567.08
G_PAPER = control.tf(K_G * np.polymul([1, 69.3], [1, 36.63]),
                     np.polymul([1, 1861], [1, 577.2]))
D_G = K_G  # feedthrough lim_{s->oo} G(s)


def _random_params(rng: np.random.Generator) -> FJRParameters:
    return FJRParameters(m=rng.uniform(0.5, 2), I=rng.uniform(0.5, 2), J=rng.uniform(0.5, 2),
                         L=rng.uniform(0.5, 2), g=rng.uniform(0, 10),
                         k=rng.uniform(50, 5000))


# ---------------------------------------------------------------- parameters

def test_defaults_are_the_papers_nominal():
    p = FJRParameters()
    assert (p.m, p.I, p.J, p.L, p.g, p.k) == (1.0, 1.0, 1.0, 1.0, 9.8, 100.0)
    assert p.eps == pytest.approx(0.01, rel=1e-15)
    assert (p.A, p.B) == (1.0, 1.0)
    assert p.mgl == pytest.approx(9.8)


@pytest.mark.parametrize("bad", [dict(m=0.0), dict(I=-1.0), dict(J=float("nan")),
                                 dict(L=float("inf")), dict(k=0.0), dict(g=-9.8),
                                 dict(m="one"), dict(k=True)])
def test_invalid_parameters_raise(bad):
    with pytest.raises(InputError):
        FJRParameters(**bad)


def test_g_zero_is_allowed_and_frozen():
    p = FJRParameters(g=0)
    assert p.g == 0.0 and isinstance(p.g, float)
    with pytest.raises(AttributeError):
        p.m = 2.0  # type: ignore[misc]


def test_perturbed_scales_eps_not_k():
    p = FJRParameters().perturbed(I=0.1, m=-0.1, eps=0.1)
    assert p.I == pytest.approx(1.1, rel=1e-14)
    assert p.m == pytest.approx(0.9, rel=1e-14)
    assert p.eps == pytest.approx(0.011, rel=1e-14)
    assert p.k == pytest.approx(100 / 1.1, rel=1e-14)
    with pytest.raises(InputError):
        FJRParameters().perturbed(k=0.1, eps=0.1)
    with pytest.raises(InputError):
        FJRParameters().perturbed(mass=0.1)
    with pytest.raises(InputError):
        FJRParameters().perturbed(I=-1.0)


def test_replace_with_eps():
    assert FJRParameters().replace(eps=1e-3).k == pytest.approx(1000.0, rel=1e-14)
    with pytest.raises(InputError):
        FJRParameters().replace(foo=1.0)


def test_box_corners_are_the_32_signed_combinations():
    corners = FJRParameters().box_corners(0.1)
    assert len(corners) == 32
    keys = {(round(c.I, 9), round(c.J, 9), round(c.m, 9), round(c.L, 9), round(c.eps, 12))
            for c in corners}
    assert len(keys) == 32
    for c in corners:
        for name in ("I", "J", "m", "L"):
            assert getattr(c, name) == pytest.approx(1.0 + 0.1 * np.sign(getattr(c, name) - 1),
                                                     rel=1e-14)
        assert abs(c.eps / 0.01 - 1) == pytest.approx(0.1, rel=1e-12)
        assert c.g == 9.8


def test_monte_carlo_is_seeded_and_inside_the_box():
    a = FJRParameters().monte_carlo(10, rel=0.1, seed=3)
    b = FJRParameters().monte_carlo(10, rel=0.1, seed=3)
    c = FJRParameters().monte_carlo(10, rel=0.1, seed=4)
    assert a == b and a != c
    assert len(a) == 42
    assert a[:32] == FJRParameters().box_corners(0.1)
    for p in a:
        for name in ("I", "J", "m", "L"):
            assert 0.9 - 1e-12 <= getattr(p, name) <= 1.1 + 1e-12
        assert 0.009 - 1e-15 <= p.eps <= 0.011 + 1e-15
    assert len(FJRParameters().monte_carlo(5, include_corners=False)) == 5
    with pytest.raises(InputError):
        FJRParameters().monte_carlo(-1)
    with pytest.raises(InputError):
        FJRParameters().monte_carlo(3, rel=1.5)


# ------------------------------------------------------------------- physics

def test_energy_formula():
    p = FJRParameters(m=2, I=3, J=4, L=0.5, g=9.8, k=50)
    x = np.array([0.3, -0.2, 0.1, 0.5])
    expected = (0.5 * 3 * 0.04 + 0.5 * 4 * 0.25 + 0.5 * 50 * 0.04
                + 2 * 9.8 * 0.5 * (1 - np.cos(0.3)))
    assert float(p.energy(x)) == pytest.approx(expected, rel=1e-14)


def test_singular_perturbation_form_equals_spong_model():
    """Eq. (3) with A = 1/I, B = 1/J, G = m g L sin(q)/I reproduces eq. (2)."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        p = _random_params(rng)
        q1, dq1, q2, dq2, u = rng.normal(size=5)
        d = p.rhs([q1, dq1, q2, dq2], u)
        z = p.k * (q1 - q2)
        ddq, ddz = singular_perturbation_rhs(p, q1, z, u)
        assert float(ddq) == pytest.approx(d[1], rel=1e-12, abs=1e-12)
        assert float(ddz) == pytest.approx(p.k * (d[1] - d[3]), rel=1e-10, abs=1e-9)


def test_nominal_manifold_is_minus_4p9_sin_q_minus_half_u0():
    q = np.linspace(-3, 3, 13)
    u0 = np.linspace(-50, 50, 13)
    np.testing.assert_allclose(manifold_h0(FJRParameters(), q, u0),
                               -4.9 * np.sin(q) - u0 / 2, rtol=1e-14, atol=1e-13)
    np.testing.assert_allclose(manifold_h0(FJRParameters(), q, u0, "printed"),
                               -4.9 * np.sin(q) + u0 / 2, rtol=1e-14, atol=1e-13)
    with pytest.raises(InputError):
        manifold_h0(FJRParameters(), q, u0, "other")


def test_h0_solves_the_zeroth_order_manifold_condition():
    """0 = -(A + B) h0 - G - B u0 (order eps^0 of eq. 5); the printed sign does not."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        p = _random_params(rng)
        q, u0 = rng.normal(size=2) * 3
        h0 = manifold_h0(p, q, u0)
        res = -(p.A + p.B) * h0 - p.gravity(q) - p.B * u0
        assert abs(float(res)) < 1e-12 * (1 + abs(u0) + p.mgl / p.I)
        hp = manifold_h0(p, q, u0, "printed")
        resp = -(p.A + p.B) * hp - p.gravity(q) - p.B * u0
        assert float(resp) == pytest.approx(-2 * p.B * u0, rel=1e-10)


def test_manifold_is_invariant_with_the_derived_corrective_term():
    """On z = h0, z' = h0' with u = u0 + eps u1, u1 = -h0''/B: eps z'' = eps h0''.

    Evaluated pointwise for random states, with the controller knowing the
    true parameters; the printed u1 = +h0'' (or the printed h0) violates it.
    """
    rng = np.random.default_rng(2)
    for _ in range(20):
        p = _random_params(rng)
        q, dq, u0, du0, ddu0 = rng.normal(size=5) * np.array([1, 2, 10, 100, 1000])
        h0 = manifold_h0(p, q, u0)
        # h0' from the derivative formula, z = h0 and z' = h0' (on the manifold)
        t = composite_terms(p, q, dq, h0, 0.0, u0, du0, ddu0)
        z, dz = h0, t.h0_dot
        t = composite_terms(p, q, dq, z, dz, u0, du0, ddu0)
        assert abs(float(t.eta)) < 1e-12 and abs(float(t.eta_dot)) < 1e-9
        assert float(t.u_f) == pytest.approx(0.0, abs=1e-9)
        _, ddz = singular_perturbation_rhs(p, q, z, t.u)
        scale = abs(float(t.h0_ddot)) + 1.0
        assert abs(float(ddz) - float(t.h0_ddot)) < 1e-7 * scale / p.eps
        tp = composite_terms(p, q, dq, z, dz, u0, du0, ddu0, convention="printed")
        _, ddzp = singular_perturbation_rhs(p, q, z, tp.u)
        assert abs(float(ddzp) - float(t.h0_ddot)) > 1e-3 * scale


def test_slow_model_is_the_rigid_robot():
    """q'' = -A h0 - G on the manifold equals eq. (11) and (I+J) q'' + m g L sin q = u0."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = _random_params(rng)
        q, u0 = rng.normal(size=2) * 3
        on_manifold = -p.A * manifold_h0(p, q, u0) - p.gravity(q)
        rigid = (u0 - p.mgl * np.sin(q)) / (p.I + p.J)
        eq11 = reduced_acceleration(p, q, u0)
        assert float(on_manifold) == pytest.approx(rigid, rel=1e-12, abs=1e-12)
        assert float(eq11) == pytest.approx(rigid, rel=1e-12, abs=1e-12)
    # nominal: -4.9 sin q + u0/2
    assert float(reduced_acceleration(FJRParameters(), 0.7, 3.0)) == pytest.approx(
        -4.9 * np.sin(0.7) + 1.5, rel=1e-14)


def test_composite_terms_validation():
    with pytest.raises(InputError):
        composite_terms(FJRParameters(), 0, 0, 0, 0, 0, 0, 0, convention="paper")


# ------------------------------------------------------------- fast subsystem

def test_fast_poles_nominal():
    poles = fast_poles()
    assert poles[0] == pytest.approx(-3.0958424, abs=1e-6)
    assert poles[1] == pytest.approx(-96.9041576, abs=1e-6)
    # eps s^2 + B kd s + (A + B + B kp)
    np.testing.assert_allclose(np.sort(np.roots([0.01, 1.0, 3.0])), np.sort(poles), rtol=1e-12)
    # a stiffer joint leaves the slow mode near -3 (it does not speed up with k)
    assert fast_poles(FJRParameters(k=1e4))[0] == pytest.approx(-3.0009, abs=1e-3)
    # a stronger derivative gain makes it slower still; kp moves it
    assert fast_poles(kp=10.0)[0] < -10.0


# ------------------------------------------------------ linear slow plant q/u0

def _freq_close(a: control.TransferFunction, b: control.TransferFunction, rtol: float) -> None:
    w = np.logspace(-2, 4, 200)
    ra, rb = a(1j * w), b(1j * w)
    np.testing.assert_allclose(ra, rb, rtol=rtol)


def test_composite_slow_plant_nominal_is_rigid():
    """Derived signs, true = nominal: q/u0 = 1/((I + J) s^2 + m g L) exactly."""
    P = composite_slow_plant()
    _freq_close(P, rigid_plant(), 1e-9)
    P0 = composite_slow_plant(FJRParameters(g=0.0))
    _freq_close(P0, control.tf([1.0], [2.0, 0.0, 0.0]), 1e-9)
    # the fast polynomial eps s^2 + s + 3 cancels
    np.testing.assert_allclose(np.sort(P.zeros().real), np.sort(fast_poles()), rtol=1e-9)
    # feedthrough has no effect when the model acceleration is exact
    _freq_close(composite_slow_plant(controller_feedthrough=D_G), rigid_plant(), 1e-9)
    # other parameters, other stiffness
    p = FJRParameters(m=1.3, I=0.7, J=1.8, L=0.6, k=700.0)
    _freq_close(composite_slow_plant(p), rigid_plant(p), 1e-8)


def test_printed_signs_give_rhp_zeros_and_an_unstable_loop():
    Pp = composite_slow_plant(convention="printed")
    z = np.sort(Pp.zeros().real)
    np.testing.assert_allclose(z, [50 - np.sqrt(2400), 50 + np.sqrt(2400)], rtol=1e-9)
    assert np.all(z > 0)
    # DC gain of the printed scheme is 1/3 of the rigid one (gain u0/6 vs u0/2 at g = 0)
    P0 = composite_slow_plant(FJRParameters(g=0.0), convention="printed")
    num, den = P0.num[0][0], P0.den[0][0]
    assert num[-1] / den[-3] == pytest.approx(1 / 6, rel=1e-12)
    # closed with the paper's G: poles at about +1.02 and +58.9 rad/s
    cl = control.feedback(G_PAPER * Pp)
    unstable = np.sort(cl.poles().real[cl.poles().real > 0])
    np.testing.assert_allclose(unstable, [1.0171, 58.921], rtol=1e-3)
    cl_ok = control.feedback(G_PAPER * composite_slow_plant())
    assert np.max(cl_ok.poles().real) < 0


def test_model_acceleration_mismatch_amplified_by_feedthrough():
    """With q''_hat from the model, u0'' errs by D (q'' - q''_hat): a 10 % error in I
    destabilizes the paper's loop; with the true acceleration it stays stable."""
    p = FJRParameters().perturbed(I=-0.1)

    def max_re(acc: str) -> float:
        P = composite_slow_plant(p, FJRParameters(), controller_feedthrough=D_G,
                                 acceleration=acc)
        return float(np.max(control.feedback(G_PAPER * P).poles().real))

    assert max_re("model") > 100.0
    assert max_re("true") < 0.0
    with pytest.raises(InputError):
        composite_slow_plant(p, acceleration="measured")  # type: ignore[arg-type]
