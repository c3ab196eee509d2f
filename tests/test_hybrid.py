"""Tests of qftopt.hybrid: the hybrid (continuous plant, ZOH, sampled controller) loop.

References are independent of the simulation code: the sampled closed loop of the ZOH
equivalents simulated by python-control (at the instants), scipy's ``lsim`` with a
zero-order-hold input on a grid containing every switching instant (between the
instants), and the closed form of a first-order plant under a held input.
"""

from __future__ import annotations

import numpy as np
import pytest
import control
from scipy import signal

from qftopt.exceptions import InputError
from qftopt.hybrid import HybridResponse, hybrid_step
from qftopt.plant import RationalModels
from qftopt.zoh import zoh_equivalent

T = 0.1


def _models(nums, dens, delays=None) -> RationalModels:
    width = max(max(len(n) for n in nums), max(len(d) for d in dens))
    num = np.array([[0.0] * (width - len(n)) + list(n) for n in nums])
    den = np.array([[0.0] * (width - len(d)) + list(d) for d in dens])
    delay = np.zeros(len(nums)) if delays is None else np.asarray(delays, float)
    return RationalModels(num, den, delay)


# name: (num, den, delay, controller num, controller den)
CASES = {
    "stable": ([2.0], [1.0, 3.0, 2.0], 0.0, [0.6, -0.45], [1.0, -1.0]),
    "integrating": ([2.0], [1.0, 2.0, 0.0], 0.0, [1.2, -0.9], [1.0, -0.5]),
    "unstable": ([1.0], [1.0, -1.0], 0.0, [3.0, -2.2], [1.0, -0.6]),
    "delay_1.4T": ([2.0], [1.0, 3.0, 2.0], 1.4 * T, [0.3, -0.2], [1.0, -1.0]),
    "biproper": ([1.0, 2.0], [1.0, 3.0], 0.0, [0.5], [1.0, -1.0]),
    # switch at 0.35 T: inside a fine sub-interval of the points_per_sample=10 grid
    "delay_2.35T": ([2.0], [1.0, 3.0, 2.0], 2.35 * T, [0.2, -0.15], [1.0, -1.0]),
}


def _sampled_reference(models, i, G, F=None, n=61):
    pd = zoh_equivalent(models, T)
    P = control.tf(pd.num[i], pd.den[i], T)
    cl = control.feedback(G * P)
    if F is not None:
        cl = F * cl
    return control.forced_response(cl, np.arange(n) * T, np.ones(n)).outputs


@pytest.mark.parametrize("name", list(CASES))
def test_instants_equal_sampled_closed_loop(name):
    num, den, delay, cn, cd = CASES[name]
    models = _models([num], [den], [delay])
    G = control.tf(cn, cd, T)
    r = hybrid_step(models, G, t_end=6.0, points_per_sample=7)
    ref = _sampled_reference(models, 0, G)
    assert r.status == "ok" and r.y_samples.shape == (1, 61)
    assert np.max(np.abs(ref)) < 1e3            # the loop is stable for these designs
    print(f"{name}: max |y(kT) - sampled loop| = {np.max(np.abs(r.y_samples[0] - ref)):.3g}")
    np.testing.assert_allclose(r.y_samples[0], ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(r.y[:, ::7], r.y_samples)
    np.testing.assert_allclose(r.t[::7], np.arange(61) * T, rtol=0, atol=0)


def test_prefilter_acts_on_the_reference():
    num, den, delay, cn, cd = CASES["stable"]
    models = _models([num], [den], [delay])
    G, F = control.tf(cn, cd, T), control.tf([0.3], [1.0, -0.7], T)
    r = hybrid_step(models, G, F, t_end=6.0, points_per_sample=3)
    np.testing.assert_allclose(r.y_samples[0], _sampled_reference(models, 0, G, F),
                               rtol=0, atol=1e-9)


def _lsim_held(num, den, delay, r: HybridResponse, refine=2):
    """Continuous plant driven by the held, delayed u: scipy lsim with a ZOH input.

    The reference grid is uniform, ``refine`` times finer than ``r.t``, and contains
    every switching instant ``kT + delay`` (the cases are chosen so), where the held
    input (``interp=False``) is exact.
    """
    n_per = r.y_samples.shape[1] - 1
    pts = (r.t.size - 1) // n_per
    h = T / (pts * refine)
    shift = delay / h
    assert abs(shift - round(shift)) < 1e-9          # switches on the reference grid
    j = np.arange(n_per * pts * refine + 1)
    grid = j * h
    u_k = r.u[0, ::pts]                              # u[k], k = 0..N
    idx = (j - int(round(shift))) // (pts * refine)  # period of the delayed input
    v = np.where(idx >= 0, u_k[np.clip(idx, 0, n_per)], 0.0)
    _, y, _ = signal.lsim((num, den), v, grid, interp=False)
    return y[::refine]


@pytest.mark.parametrize("name", list(CASES))
def test_between_samples_equal_lsim_with_held_input(name):
    num, den, delay, cn, cd = CASES[name]
    models = _models([num], [den], [delay])
    r = hybrid_step(models, control.tf(cn, cd, T), t_end=4.0, points_per_sample=10)
    y_ref = _lsim_held(num, den, delay, r)
    scale = max(1.0, np.max(np.abs(y_ref)))
    err = np.max(np.abs(r.y[0] - y_ref))
    print(f"{name}: max |y - lsim| = {err:.3g}")
    assert err <= 1e-6 * scale


def test_first_order_closed_form_under_held_input():
    a = 3.0
    models = _models([[a]], [[1.0, a]])
    r = hybrid_step(models, control.tf([0.8, -0.5], [1.0, -1.0], T), t_end=3.0,
                    points_per_sample=8)
    s = r.t % T
    s[np.isclose(s, T)] = 0.0
    k = np.round((r.t - s) / T).astype(int)
    y_k = r.y_samples[0, k]
    u_k = r.u[0]
    closed = y_k * np.exp(-a * s) + u_k * (1.0 - np.exp(-a * s))
    np.testing.assert_allclose(r.y[0], closed, rtol=0, atol=1e-12)
    # u is held: constant on every period
    per = r.u[0, :-1].reshape(-1, 8)
    assert np.all(per == per[:, :1])


def test_vectorized_equals_each_plant_alone():
    nums = [c[0] for c in CASES.values()] + [[5.0]]
    dens = [c[1] for c in CASES.values()] + [[1.0]]
    delays = [c[2] for c in CASES.values()] + [0.23]
    models = _models(nums, dens, delays)
    G = control.tf([0.4, -0.3], [1.0, -0.9], T)
    r = hybrid_step(models, G, t_end=3.0, points_per_sample=5)
    for i in range(len(nums)):
        alone = hybrid_step(_models([nums[i]], [dens[i]], [delays[i]]), G, t_end=3.0,
                            points_per_sample=5)
        np.testing.assert_allclose(r.y[i], alone.y[0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(r.u[i], alone.u[0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(r.ripple[i], alone.ripple[0], rtol=0, atol=1e-13)


def _ripple_of_lightly_damped(Ts):
    wn, zeta = 10.0, 0.05
    models = _models([[wn ** 2]], [[1.0, 2 * zeta * wn, wn ** 2]])
    G = control.tf([0.15 * Ts / 0.1, 0.0], [1.0, -1.0], Ts)   # integral, same 1/s gain
    return hybrid_step(models, G, t_end=4.0, points_per_sample=40)


def test_ripple_larger_when_sampled_slowly():
    slow, fast = _ripple_of_lightly_damped(0.25), _ripple_of_lightly_damped(0.01)
    print(f"ripple: T = 0.25 s -> {slow.ripple[0]:.4g}, T = 0.01 s -> {fast.ripple[0]:.4g}")
    assert slow.status == fast.status == "ok"
    assert slow.ripple[0] > 0.1
    assert slow.ripple[0] > 10 * fast.ripple[0]


def test_ripple_zero_for_pure_gain():
    models = _models([[2.0], [0.5]], [[1.0], [1.0]], [0.0, 0.37])
    r = hybrid_step(models, control.tf([0.3, 0.0], [1.0, -1.0], T), t_end=3.0)
    print(f"pure gain ripple: {r.ripple}")
    assert np.all(r.ripple <= 1e-15)
    assert np.ptp(r.y_samples[0]) > 0.5          # the output does move


def test_unstable_loop_reports_nonfinite_or_grows():
    models = _models([[1.0]], [[1.0, -10.0]])     # sampled pole e^1; 0.01 cannot hold it
    r = hybrid_step(models, control.tf([0.01], [1.0], T), t_end=100.0,
                    points_per_sample=1)
    assert r.status == "nonfinite" and not r.success and "unstable" in r.message


# -- bad input ---------------------------------------------------------------------------
GOOD = _models([[1.0]], [[1.0, 1.0]])
GD = control.tf([0.5], [1.0, -1.0], T)


@pytest.mark.parametrize("kwargs, match", [
    (dict(controller=control.tf([1.0], [1.0, 1.0])), "discrete"),
    (dict(controller=control.tf([1.0], [1.0, 1.0], True)), "discrete"),
    (dict(controller=control.tf([1.0, 0, 0], [1.0, -1.0], T)), "improper"),
    (dict(controller="pid"), "TransferFunction"),
    (dict(dt=0.2), "differs"),
    (dict(prefilter=control.tf([1.0], [1.0, -0.5], 0.2)), "prefilter"),
    (dict(prefilter=control.tf([1.0], [1.0, 1.0])), "prefilter"),
    (dict(t_end=0.0), "t_end"),
    (dict(t_end=-1.0), "t_end"),
    (dict(points_per_sample=0), "points_per_sample"),
    (dict(points_per_sample=2.5), "points_per_sample"),
    (dict(plants=_models([[1.0, 0.0, 0.0]], [[1.0, 1.0]])), "improper"),
    (dict(plants="plant"), "RationalModels"),
])
def test_bad_input(kwargs, match):
    args = dict(plants=GOOD, controller=GD, prefilter=None, t_end=1.0,
                points_per_sample=4)
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        hybrid_step(args.pop("plants"), args.pop("controller"), args.pop("prefilter"),
                    **args)


def test_ill_posed_algebraic_loop():
    models = _models([[1.0, 0.0]], [[1.0, 1.0]])      # D = 1
    with pytest.raises(InputError, match="ill-posed"):
        hybrid_step(models, control.tf([-1.0], [1.0], T), t_end=1.0)


def test_matching_dt_is_accepted():
    r = hybrid_step(GOOD, GD, control.tf([1.0], [1.0, 0.0], T), t_end=1.0, dt=T)
    assert r.dt == T and r.t[-1] == pytest.approx(1.0)


def test_repr_is_compact():
    r = hybrid_step(GOOD, GD, t_end=20.0, points_per_sample=50)
    text = repr(r)
    assert len(text) < 200 and "1 plants" in text and "200 periods" in text
