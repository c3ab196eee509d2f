"""Tests of qftopt.zoh: exact ZOH equivalents against independent computations.

References: ``control.c2d(..., method="zoh")`` (scipy's cont2discrete on a state space
of its own), the closed form of the modified z-transform of a first-order lag, and a
fine-step exact (zero-order-hold) time simulation of the continuous plant by
``scipy.signal.lsim`` compared with ``scipy.signal.lfilter`` on the pulse transfer
function.
"""

from __future__ import annotations

import time

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal
import scipy.special

from qftopt import zoh
from qftopt.exceptions import InputError
from qftopt.plant import RationalModels, UncertainPlant
from qftopt.zoh import SampledModels, nyquist_omega, split_delay, zoh_equivalent

SAMPLE_TIMES = (0.01, 0.1, 0.5)


def models_of(tfs, delays=None) -> RationalModels:
    """RationalModels of a list of ``(num, den)`` pairs (left zero padding)."""
    wn = max(len(n) for n, _ in tfs)
    wd = max(len(d) for _, d in tfs)
    num = np.array([np.pad(np.asarray(n, float), (wn - len(n), 0)) for n, _ in tfs])
    den = np.array([np.pad(np.asarray(d, float), (wd - len(d), 0)) for _, d in tfs])
    lead = np.array([np.trim_zeros(d, "f")[0] for d in den])[:, None]
    delay = np.zeros(len(tfs)) if delays is None else np.asarray(delays, float)
    return RationalModels(num / lead, den / lead, delay)


def trimmed(row: np.ndarray) -> np.ndarray:
    t = np.trim_zeros(row, "f")
    return t if t.size else np.zeros(1)


def assert_matches_c2d(h: SampledModels, models: RationalModels, T: float,
                       rtol: float = 1e-10) -> None:
    """Every sample against control.c2d: coefficients and a dense frequency response."""
    omega = np.linspace(0.0, np.pi / T, 401)[1:]
    z = np.exp(1j * omega * T)
    resp = h.freqresp(omega)
    for i in range(len(models)):
        ref = control.c2d(models.tf(i), T, method="zoh")
        rn, rd = np.asarray(ref.num[0][0], float), np.asarray(ref.den[0][0], float)
        rn, rd = rn / rd[0], rd / rd[0]
        rn = trimmed(rn)
        hn, hd = trimmed(h.num[i]), trimmed(h.den[i])
        assert hd.size == rd.size, (i, hd, rd)
        assert np.max(np.abs(hd - rd)) <= rtol * np.max(np.abs(rd))
        # c2d keeps the leading numerator coefficient a round-off may leave; align on
        # the denominator's degree
        rn = np.pad(rn, (max(0, rd.size - rn.size), 0))[-rd.size:]
        hn = np.pad(hn, (rd.size - hn.size, 0))
        assert np.max(np.abs(hn - rn)) <= rtol * np.max(np.abs(rn)), (i, hn, rn)
        # the response to the accuracy of the coefficients: where |H| is small (the
        # sampling zero near z = -1) c2d's own round-off dominates
        rd_z = np.polyval(rd, z)
        ref_resp = np.polyval(rn, z) / rd_z
        scale = (np.sum(np.abs(rn)) + np.sum(np.abs(rd)) * np.abs(ref_resp)) / np.abs(rd_z)
        assert np.all(np.abs(resp[:, i] - ref_resp) <= rtol * scale)


# ---------------------------------------------------------------------------------------
# Against control.c2d
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("T", SAMPLE_TIMES)
def test_box_integrator_plant_matches_c2d(T):
    plant = UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)})
    kk, aa = np.meshgrid(np.linspace(1, 10, 6), np.linspace(1, 10, 6))
    models = plant.rational_models({"k": kk.ravel(), "a": aa.ravel()})
    h = zoh_equivalent(models, T)
    assert len(h) == 36 and h.dt == T
    assert_matches_c2d(h, models, T)


@pytest.mark.parametrize("T", SAMPLE_TIMES)
@pytest.mark.parametrize("num,den", [
    ([1.0, -2.0], np.polymul([1.0, -1.0], [1.0, 3.0])),          # unstable, NMP
    ([1.0, 2.0], [1.0, 5.0]),                                     # biproper
    ([5.0, 1.0], np.polymul([1.0, 1.0], [1.0, 0.4, 4.0])),        # third order, complex
    ([2.0, 0.0, 1.0, 3.0], np.polymul([1.0, 2.0], [1.0, 0.2, 9.0])),  # biproper, 3rd
], ids=["unstable_nmp", "biproper", "third_order", "biproper_third"])
def test_single_plants_match_c2d(T, num, den):
    models = models_of([(num, den)])
    assert_matches_c2d(zoh_equivalent(models, T), models, T)


@pytest.mark.parametrize("T", (0.001,) + SAMPLE_TIMES)
def test_box_integrator_plant_closed_form(T):
    """k a/(s (s+a)): k ((aT-1+e) z + (1-e-aTe)) / (a (z-1)(z-e)), e = exp(-aT)."""
    plant = UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)})
    kk, aa = (g.ravel() for g in np.meshgrid(np.linspace(1, 10, 6), np.linspace(1, 10, 6)))
    h = zoh_equivalent(plant.rational_models({"k": kk, "a": aa}), T)
    e = np.exp(-aa * T)
    num = kk[:, None] / aa[:, None] * np.stack([aa * T + np.expm1(-aa * T),
                                                -np.expm1(-aa * T) - aa * T * e], axis=1)
    den = np.stack([np.ones_like(e), -(1 + e), e], axis=1)
    assert h.num.shape == (36, 3) and np.all(h.num[:, 0] == 0)
    err = np.max(np.abs(h.num[:, 1:] - num), axis=1) / np.max(np.abs(num), axis=1)
    assert np.max(err) <= 1e-12
    np.testing.assert_allclose(h.den, den, rtol=0, atol=1e-14)


@pytest.mark.parametrize("T", [0.001, 0.01, 0.1, 1.0])
@pytest.mark.parametrize("order,a", [(3, 1.0), (3, 3.0), (5, 1.0), (5, 3.0)])
def test_repeated_poles_against_step_response(order, a, T):
    """a^n/(s+a)^n: the Markov parameters are differences of the step response.

    The step response is the regularized incomplete gamma function P(n, a t) (accurate
    for small t), so N(z) = sum_i a_i h_{j-i} with h_j = y(jT) - y((j-1)T) and
    D(z) = (z - e^{-aT})^n. control.c2d is not a reference here: its numerator is a
    difference of characteristic polynomials, 3e1 relative off for n = 5, T = 1e-3.
    """
    h = zoh_equivalent(models_of([([a**order], np.poly([-a] * order))]), T)
    markov = np.diff(scipy.special.gammainc(order, a * T * np.arange(order + 1)))
    den = np.poly([np.exp(-a * T)] * order)
    num = np.array([np.dot(den[j::-1], markov[:j + 1]) for j in range(order)])
    assert np.max(np.abs(h.num[0, -order:] - num)) <= 1e-12 * np.max(np.abs(num))
    np.testing.assert_allclose(h.den[0], den, rtol=0, atol=1e-14)


def test_mixed_orders_and_vanishing_leading_coefficient():
    """k/(b s^2 + s + 1) with b = 0 for some samples: lower-order rows, padded."""
    plant = UncertainPlant.from_expression("k/(b*s**2 + s + 1)", {"k": (1, 3), "b": (0, 2)})
    models = plant.rational_models({"k": [1.0, 2.0, 3.0, 1.5], "b": [0.0, 1.0, 0.0, 2.0]})
    assert models.den[0, 0] == 0.0
    h = zoh_equivalent(models, 0.1)
    assert h.num.shape == h.den.shape == (4, 3)
    assert h.den[0, 0] == 0.0 and h.den[2, 0] == 0.0       # first order: padded row
    assert_matches_c2d(h, models, 0.1)


def test_integrators_closed_form():
    """k/s -> k T / (z - 1); 1/s^2 -> T^2 (z + 1) / (2 (z - 1)^2)."""
    T = 0.2
    h = zoh_equivalent(models_of([([3.0], [1.0, 0.0]), ([1.0], [1.0, 0.0, 0.0])]), T)
    np.testing.assert_allclose(h.num[0], [0.0, 0.0, 3 * T], rtol=1e-14, atol=0)
    np.testing.assert_allclose(h.den[0], [0.0, 1.0, -1.0], rtol=1e-14, atol=0)
    np.testing.assert_allclose(h.num[1], [0.0, T**2 / 2, T**2 / 2], rtol=1e-13, atol=0)
    np.testing.assert_allclose(h.den[1], [1.0, -2.0, 1.0], rtol=1e-14, atol=1e-15)
    with pytest.raises(InputError, match="pole on the unit circle"):
        h.freqresp([0.0])


def test_pure_gain_with_and_without_delay():
    T = 0.1
    models = models_of([([4.0], [1.0])] * 4, delays=[0.0, 2 * T, 0.25 * T, 2.5 * T])
    h = zoh_equivalent(models, T)
    # 4, 4 z^-2, 4 z^-1 (the held input seen at kT is the previous one), 4 z^-3
    expected_den = [[0, 0, 0, 1], [0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 0]]
    np.testing.assert_array_equal(h.den, expected_den)
    np.testing.assert_array_equal(h.num, np.tile([0, 0, 0, 4.0], (4, 1)))


# ---------------------------------------------------------------------------------------
# Delays
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("a,T,frac", [(2.0, 0.1, 0.4), (1.0, 0.5, 0.01), (10.0, 0.05, 0.93),
                                      (0.3, 1.0, 0.5)])
def test_fractional_delay_first_order_closed_form(a, T, frac):
    """a/(s+a) e^{-theta s}.

    H(z) = ((1 - e^{-a(T-theta)}) z + e^{-a(T-theta)} - e^{-aT}) / (z (z - e^{-aT})).
    """
    theta = frac * T
    h = zoh_equivalent(models_of([([a], [1.0, a])], delays=[theta]), T)
    ea, eb = np.exp(-a * (T - theta)), np.exp(-a * T)
    np.testing.assert_allclose(h.num[0], [0.0, 1 - ea, ea - eb], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(h.den[0], [1.0, -eb, 0.0], rtol=1e-12, atol=1e-15)


def test_box_with_uncertain_delay_closed_form():
    """k/(s+a) e^{-tau s}, tau in [0, 3T] (whole and fractional), from an UncertainPlant."""
    T = 0.01
    plant = UncertainPlant.from_expression("k/(s+a)", {"k": (1, 2), "a": (1, 5)},
                                           delay=(0.0, 3 * T))
    tau = np.array([0.0, 0.004, T, 0.013, 2 * T, 0.0299])
    k_, a_ = np.linspace(1, 2, tau.size), np.linspace(1, 5, tau.size)
    models = plant.rational_models({"k": k_, "a": a_, "delay": tau})
    np.testing.assert_array_equal(models.delay, tau)
    h = zoh_equivalent(models, T)
    whole, theta = split_delay(tau, T)
    for i in range(tau.size):
        gain = models.num[i, -1] / models.den[i, -1]          # k / a
        pole = models.den[i, -1]
        ea, eb = np.exp(-pole * (T - theta[i])), np.exp(-pole * T)
        if theta[i] > 0:
            num, den = gain * np.array([1 - ea, ea - eb]), [1.0, -eb, 0.0]
        else:
            num, den = gain * np.array([1 - eb]), [1.0, -eb]
        den = np.concatenate([den, np.zeros(whole[i])])
        np.testing.assert_allclose(trimmed(h.den[i]), den, rtol=0, atol=1e-15)
        np.testing.assert_allclose(trimmed(h.num[i]), num, rtol=1e-12)


def test_whole_period_delay_is_z_power_times_c2d():
    """tau = 3 T exactly, and 0.3 with T = 0.1 (3 periods up to rounding): z^-3 c2d."""
    num, den = [1.0, 2.0], [1.0, 3.0, 5.0]
    for T, tau in ((0.1, 0.3), (0.25, 0.75)):
        k, theta = split_delay([tau], T)
        assert k.tolist() == [3] and theta.tolist() == [0.0]
        h = zoh_equivalent(models_of([(num, den)], delays=[tau]), T)
        ref = control.c2d(control.tf(num, den), T, method="zoh")
        rd = np.polymul(ref.den[0][0], [1.0, 0.0, 0.0, 0.0])
        np.testing.assert_allclose(trimmed(h.den[0]), rd / rd[0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(trimmed(h.num[0]), ref.num[0][0] / ref.den[0][0][0],
                                   rtol=1e-12)


def test_theta_zero_has_no_extra_z():
    h = zoh_equivalent(models_of([([1.0], [1.0, 1.0])] * 2, delays=[0.0, 1e-3]), 0.1)
    assert trimmed(h.den[0]).size == 2 and trimmed(h.den[1]).size == 3


def simulate_held(num, den, tau, T, u):
    """Continuous plant, input u[k] held on [kT,(k+1)T) and delayed by tau, sampled at kT.

    Exact: scipy.signal.lsim with zero-order-hold interpolation on a grid of T/10 that
    contains every switching instant of the delayed input (tau a multiple of T/10).
    """
    sub = 10
    shift = int(round(tau / T * sub))
    assert abs(shift - tau / T * sub) < 1e-9
    n_fine = len(u) * sub
    idx = np.arange(n_fine) - shift
    u_fine = np.where(idx >= 0, u[np.clip(idx // sub, 0, len(u) - 1)], 0.0)
    t = np.arange(n_fine) * (T / sub)
    _, y, _ = scipy.signal.lsim((num, den), u_fine, t, interp=False)
    return y[::sub]


@pytest.mark.parametrize("num,den", [([4.0], [1.0, 1.2, 4.0]),
                                     ([1.0, -3.0], [1.0, 2.0, 2.0]),
                                     ([2.0, 1.0, 8.0], [1.0, 0.5, 4.0])],
                         ids=["lag2", "nmp2", "biproper2"])
def test_delay_2p3_periods_against_time_simulation(num, den):
    T = 0.1
    tau = 2.3 * T
    rng = np.random.default_rng(19)
    u = rng.standard_normal(80)
    h = zoh_equivalent(models_of([(num, den)], delays=[tau]), T)
    k, theta = split_delay([tau], T)
    assert k[0] == 2 and np.isclose(theta[0], 0.3 * T, rtol=1e-12)
    assert trimmed(h.den[0]).size == 2 + 2 + 1 + 1           # z^3 (z^2 + ...)
    y_ref = simulate_held(num, den, tau, T, u)
    lead = np.flatnonzero(h.den[0])[0]        # lfilter: same length, powers of z^-1
    y = scipy.signal.lfilter(h.num[0, lead:], h.den[0, lead:], u)
    assert np.max(np.abs(y - y_ref)) <= 1e-9 * np.max(np.abs(y_ref))


# ---------------------------------------------------------------------------------------
# Vectorization
# ---------------------------------------------------------------------------------------

def random_box(n: int, rng: np.random.Generator, T: float) -> RationalModels:
    """n plants of mixed orders 0..3 (some biproper), delays mixed whole/fractional."""
    order = rng.integers(0, 4, n)
    width = 4
    num = np.zeros((n, width))
    den = np.zeros((n, width))
    for i, o in enumerate(order):               # building the test data only
        den[i, width - 1 - o:] = np.poly(-rng.uniform(0.1, 20, o)) if o else [1.0]
        nd = rng.integers(0, o + 1)
        num[i, width - 1 - nd:] = rng.uniform(-5, 5, nd + 1)
    delay = np.where(rng.random(n) < 0.5, rng.integers(0, 4, n) * T,
                     rng.uniform(0, 4 * T, n))
    return RationalModels(num, den, delay)


def test_batched_equals_one_plant_at_a_time():
    T = 0.05
    models = random_box(60, np.random.default_rng(3), T)
    h = zoh_equivalent(models, T)
    for i in range(len(models)):
        one = zoh_equivalent(models.subset([i]), T)
        hn, hd = trimmed(h.num[i]), trimmed(h.den[i])
        assert trimmed(one.den[0]).size == hd.size
        np.testing.assert_allclose(np.pad(trimmed(one.num[0]), (hd.size, 0))[-hd.size:],
                                   np.pad(hn, (hd.size, 0))[-hd.size:], rtol=0, atol=1e-13)
        np.testing.assert_allclose(trimmed(one.den[0]), hd, rtol=0, atol=1e-13)
    omega = np.linspace(0.0, np.pi / T, 50)[1:]
    z = np.exp(1j * omega * T)
    resp = h.freqresp(omega)
    for i in range(0, len(models), 7):
        ref = np.asarray(h.tf(i)(z)).ravel()
        np.testing.assert_allclose(resp[:, i], ref, rtol=1e-12)


def test_500_plants_without_a_loop_over_plants(monkeypatch):
    """500 plants of 4 orders: the stacked expm runs twice per order (main, fractional)."""
    T = 0.01
    models = random_box(500, np.random.default_rng(7), T)
    calls = []
    real_expm = zoh._expm_batched

    def counting_expm(a):
        calls.append(a.shape)
        return real_expm(a)

    monkeypatch.setattr(zoh, "_expm_batched", counting_expm)
    t0 = time.perf_counter()
    h = zoh_equivalent(models, T)
    elapsed = time.perf_counter() - t0
    print(f"zoh_equivalent: 500 plants in {elapsed * 1e3:.1f} ms")
    assert len(h) == 500
    assert len(calls) == 2 * 3                   # orders 1, 2, 3 (order 0 needs none)
    dynamic = int(np.sum(np.any(models.den[:, :-1] != 0, axis=1)))   # order >= 1
    assert sum(shape[0] for shape in calls) == 2 * dynamic   # every plant in one batch
    for i in np.random.default_rng(8).choice(500, 25, replace=False):
        if models.delay[i] == 0 and np.any(models.den[i, :-1]):   # c2d: gain -> k(z-1)/(z-1)
            assert_matches_c2d(h.subset([i]), models.subset([i]), T)


@pytest.mark.parametrize("scale", [0.0, 1e-3, 0.1, 1.0, 5.0, 40.0])
def test_batched_expm_against_scipy(scale):
    """The stacked Pade(13) exponential against scipy.linalg.expm matrix by matrix."""
    rng = np.random.default_rng(11)
    n = 40
    a = np.zeros((n, 4, 4))
    a[:, 0, :3] = -np.array([np.poly(-rng.uniform(0.1, 3, 3))[1:] for _ in range(n)])
    a[:, 1, 0] = a[:, 2, 1] = 1.0
    a[:, 0, 3] = 1.0                                  # augmented [[A, B], [0, 0]]
    a[:5] = rng.standard_normal((5, 4, 4))            # and a few general matrices
    a = a * scale * rng.uniform(0.5, 1.0, n)[:, None, None]
    got = zoh._expm_batched(a)
    for i in range(n):
        ref = scipy.linalg.expm(a[i])
        # general matrices of norm 40 have exponentials of e^47 and non-normal rounding
        tol = 1e-13 if i >= 5 else 1e-11
        assert np.max(np.abs(got[i] - ref)) <= tol * max(1.0, np.max(np.abs(ref)))
    nil = np.zeros((1, 3, 3))
    nil[0, 0, 1] = nil[0, 1, 2] = 0.3                 # nilpotent: exact series
    np.testing.assert_allclose(zoh._expm_batched(nil)[0],
                               [[1, 0.3, 0.045], [0, 1, 0.3], [0, 0, 1]], rtol=1e-15, atol=0)


# ---------------------------------------------------------------------------------------
# SampledModels and bad input
# ---------------------------------------------------------------------------------------

def test_sampled_models_normalizes_and_subsets():
    h = SampledModels(np.array([[0.0, 2.0], [1.0, 1.0]]), np.array([[2.0, -1.0], [4.0, 0.0]]),
                      0.1)
    np.testing.assert_array_equal(h.den, [[1.0, -0.5], [1.0, 0.0]])
    np.testing.assert_array_equal(h.num, [[0.0, 1.0], [0.25, 0.25]])
    assert h.subset(np.array([False, True])).num.tolist() == [[0.25, 0.25]]
    assert h.tf(-1).dt == 0.1
    with pytest.raises(InputError, match="out of range"):
        h.subset([2])
    with pytest.raises(InputError, match="out of range"):
        h.tf(2)


def test_sampled_models_limits_at_z_plus_minus_one():
    h = zoh_equivalent(models_of([([1.0], [1.0, 1.0])]), 0.1)
    r = h.freqresp([0.0, np.pi / 0.1])
    assert np.isclose(r[0, 0], 1.0, rtol=1e-13)                 # DC gain preserved
    e = np.exp(-0.1)
    assert np.isclose(r[1, 0], (1 - e) / (-1 - e), rtol=1e-13)  # z = -1


@pytest.mark.parametrize("T", [0, 0.0, -1.0, np.nan, np.inf, -np.inf])
def test_bad_sample_time(T):
    models = models_of([([1.0], [1.0, 1.0])])
    with pytest.raises(InputError, match=f"got {float(T)!r}"):
        zoh_equivalent(models, T)
    with pytest.raises(InputError, match="sample time"):
        nyquist_omega(T)
    with pytest.raises(InputError, match="dt"):
        SampledModels(np.ones((1, 1)), np.ones((1, 1)), T)


@pytest.mark.parametrize("T", [True, "0.1", None])
def test_sample_time_not_a_number(T):
    with pytest.raises(InputError, match="real number"):
        zoh_equivalent(models_of([([1.0], [1.0, 1.0])]), T)


def test_omega_outside_nyquist_band():
    T = 0.1
    h = zoh_equivalent(models_of([([1.0], [1.0, 1.0])]), T)
    h.freqresp(np.linspace(0.0, np.pi / T, 11))                # the closed band is fine
    for w in (np.pi / T * 1.001, 40.0, -1.0):
        with pytest.raises(InputError, match=f"omega = {w!r}"):
            h.freqresp([1.0, w])
    with pytest.raises(InputError, match="omega"):
        h.freqresp([])


def test_improper_plant_and_noncausal_sampled_model():
    with pytest.raises(InputError, match="plant 1 is improper"):
        zoh_equivalent(models_of([([1.0], [1.0, 1.0]), ([1.0, 0.0, 0.0], [1.0, 1.0])]), 0.1)
    with pytest.raises(InputError, match="not causal"):
        SampledModels(np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]), 0.1)
    with pytest.raises(InputError, match="RationalModels"):
        zoh_equivalent("1/(s+1)", 0.1)


def test_split_delay_bad_input():
    with pytest.raises(InputError, match="-0.5"):
        split_delay([-0.5], 0.1)
