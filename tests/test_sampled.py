"""Sampled plant families (qftopt.sampled.SampledPlant) and sampled templates (TemplateSet.dt).

References, all independent of qftopt's ZOH code: ``control.c2d(..., "zoh")`` plant by plant, the
closed forms of the ZOH equivalents of ``k a/(s(s+a))`` and of ``a/(s+a) e^{-tau s}`` (a delay that is
not a multiple of T, the modified z-transform), and direct numpy evaluation of plants given in z.
"""
from __future__ import annotations

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.exceptions import ExpressionError, InputError
from qftopt.sampled import SampledPlant
from qftopt.wplane import warp
from qftopt.zoh import SampledModels

SERVO = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})


def _grid(T: float, n: int = 200, start: float = 0.01) -> np.ndarray:
    return np.linspace(start, np.pi / T, n)


def _params(ps, i):
    return {k: float(ps.values[i, j]) for j, k in enumerate(ps.names)}


# --------------------------------------------------------------------------- ZOH against c2d
@pytest.mark.parametrize("expr, params", [
    ("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}),
    ("(s-2)/((s-1)*(s+3))", {}),
    ("(5*s+1)/((s+1)*(s**2+0.4*s+4))", {}),
    ("(s+2)/(s+5)", {}),
])
@pytest.mark.parametrize("T", [0.05, 0.1, 0.5])
def test_responses_match_c2d_plant_by_plant(expr, params, T):
    plant = qft.UncertainPlant.from_expression(expr, params)
    sp = plant.discretize(T)
    ps = sp.sample("grid", points=6)
    w = _grid(T)
    H = sp.frequency_response(w, ps)
    assert H.shape == (w.size, len(ps))
    worst = 0.0
    for i in range(len(ps)):
        G = control.c2d(plant.rational_models(_params(ps, i)).tf(0), T, "zoh")
        ref = G(np.exp(1j * w * T))
        worst = max(worst, float(np.max(np.abs(H[:, i] - ref) / np.abs(ref))))
    print(f"{expr} T={T}: max relative deviation from control.c2d {worst:.2e}")
    assert worst < 1e-10


@pytest.mark.parametrize("T", [0.001, 0.01, 0.1])
def test_servo_box_against_closed_form(T):
    """k a/(s(s+a)): H(z) = k (b1 z + b0) / (a (z - 1)(z - e)), e = exp(-aT), b1 = aT - 1 + e,
    b0 = 1 - e - aT e (by their series for small aT, where the differences cancel).

    At T = 0.01 control.c2d itself is only ~2e-9 accurate (tests/test_zoh.py), hence the closed form.
    The coefficients are compared relative to the largest of their polynomial; the responses relative
    to the first-order effect of coefficient errors, (sum|b_i| + |H| sum|d_i|) / |D(z)| (the error must
    be below 1e-10 of it): near z = 1 at T = 0.001 the monic denominator
    z^2 - (1 + e) z + e nearly vanishes and near z = -1 the numerator does (N(-1) ~ -k (aT)^3 / 6), so a
    plain relative comparison there measures the conditioning of the polynomial form, not the ZOH."""
    sp = SERVO.discretize(T)
    ps = sp.sample("grid", points=7)
    k, a = ps.values[:, 0], ps.values[:, 1]
    x = a * T
    e = np.exp(-x)
    n = np.arange(2, 13)[:, None]
    fact = np.array([float(np.prod(np.arange(1, m + 1))) for m in range(2, 13)])[:, None]
    b1 = np.where(x < 0.2, np.sum((-x) ** n / fact, axis=0), x - 1 + e)
    b0 = np.where(x < 0.2, np.sum((-1) ** n * (n - 1) * x ** n / fact, axis=0), 1 - e - x * e)
    num_ref = np.stack([np.zeros_like(k), k * b1 / a, k * b0 / a], axis=1)
    den_ref = np.stack([np.ones_like(k), -(1 + e), e], axis=1)
    m = sp.rational_models({"k": k, "a": a})
    num, den = m.num[:, -3:], m.den[:, -3:]
    assert np.all(m.num[:, :-3] == 0) and np.all(m.den[:, :-3] == 0)
    err_n = float(np.max(np.abs(num - num_ref) / np.max(np.abs(num_ref), axis=1, keepdims=True)))
    err_d = float(np.max(np.abs(den - den_ref)))
    w = _grid(T, 150)
    z = np.exp(1j * w * T)[:, None]
    D = a * (z - 1) * (z - e)
    ref = k * (b1 * z + b0) / D
    H = sp.frequency_response(w, ps)
    bound = (k * (np.abs(b1) + np.abs(b0)) + np.abs(ref) * a * (2 + 2 * e)) / np.abs(D)
    rel = float(np.max(np.abs(H - ref) / bound))
    print(f"T={T}: coefficients {err_n:.1e} (num), {err_d:.1e} (den); responses {rel:.1e} of the bound")
    assert err_n < 1e-12 and err_d < 1e-14
    assert rel < 1e-10


@pytest.mark.parametrize("a, T, tau", [(2.0, 0.1, 0.03), (2.0, 0.1, 0.23), (0.5, 0.05, 0.11), (3.0, 0.2, 0.6)])
def test_fractional_delay_against_closed_form(a, T, tau):
    """a/(s+a) e^{-tau s}, tau = k T + theta: H(z) = ((1 - e^{-a(T-theta)}) z + e^{-a(T-theta)} - e^{-aT})
    / (z (z - e^{-aT})) z^-k (docs/discrete.md); theta = 0 is the plain ZOH times z^-k."""
    plant = qft.UncertainPlant.from_expression("a/(s+a)", {"a": a}, delay=tau)
    H = plant.discretize(T).frequency_response(_grid(T, 120))[:, 0]
    w = _grid(T, 120)
    z = np.exp(1j * w * T)
    kd = int(np.floor(tau / T + 1e-9))
    theta = tau - kd * T
    if theta > 1e-12:
        e1 = np.exp(-a * (T - theta))
        ref = ((1 - e1) * z + e1 - np.exp(-a * T)) / (z * (z - np.exp(-a * T)))
    else:
        ref = (1 - np.exp(-a * T)) / (z - np.exp(-a * T))
    ref = ref * z ** (-kd)
    err = float(np.max(np.abs(H - ref)))
    print(f"a={a} T={T} tau={tau}: max deviation from the closed form {err:.2e}")
    assert err < 1e-12


def test_uncertain_delay_box_against_closed_form():
    """An uncertain delay (the parameter 'delay') over whole and fractional periods, vectorized."""
    T, a = 0.1, 2.0
    plant = qft.UncertainPlant.from_expression("a/(s+a)", {"a": a}, delay=(0.0, 0.35))
    sp = plant.discretize(T)
    assert sp.parameter_names == ("a", "delay") and sp.delay_parameter is None and sp.fixed_delay == 0.0
    ps = sp.sample("grid", points=8)
    w = _grid(T, 80)
    z = np.exp(1j * w * T)[:, None]
    tau = ps.values[:, 1]
    kd = np.floor(tau / T + 1e-9)
    theta = tau - kd * T
    e1 = np.exp(-a * (T - theta))
    frac = ((1 - e1) * z + e1 - np.exp(-a * T)) / (z * (z - np.exp(-a * T)))
    whole = (1 - np.exp(-a * T)) / (z - np.exp(-a * T))
    ref = np.where(theta > 1e-12, frac, whole) * z ** (-kd)
    assert np.max(np.abs(sp.frequency_response(w, ps) - ref)) < 1e-12


# --------------------------------------------------------------------------- plants given in z
def test_z_expression_against_direct_numpy():
    sp = SampledPlant.from_expression("k*(1-a)/(z-a)", {"k": (1, 2), "a": (0.2, 0.9)}, dt=0.1)
    assert sp.continuous is None and sp.method is None and sp.dt == 0.1 and sp.expression is None
    ps = sp.sample("grid", points=4)
    w = _grid(0.1, 90, start=0.0)
    z = np.exp(1j * w * 0.1)[:, None]
    k, a = ps.values[:, 0], ps.values[:, 1]
    ref = k * (1 - a) / (z - a)
    np.testing.assert_allclose(sp.frequency_response(w, ps), ref, rtol=1e-13, atol=0)
    m = sp.rational_models({"k": k, "a": a})
    np.testing.assert_allclose(m.num, np.stack([np.zeros_like(k), k * (1 - a)], axis=1), rtol=1e-14)
    np.testing.assert_allclose(m.den, np.stack([np.ones_like(a), -a], axis=1), rtol=1e-14)
    # evaluate at arbitrary z, broadcast against parameter arrays
    zz = np.array([[0.3 + 0.2j], [2.0], [-1.0]])
    np.testing.assert_allclose(sp.evaluate(zz, {"k": k, "a": a}), k * (1 - a) / (zz - a), rtol=1e-13)


def test_z_expression_negative_powers_and_constant_exp():
    T = 0.05
    sp = SampledPlant.from_expression("b*z**-2/(1 - exp(-c*0.05)*z**-1)", {"b": (1, 3), "c": (1, 4)}, dt=T)
    ps = sp.sample("edges", points=3)
    w = _grid(T, 70)
    z = np.exp(1j * w * T)[:, None]
    b, c = ps.values[:, 0], ps.values[:, 1]
    ref = b * z ** -2 / (1 - np.exp(-c * T) / z)
    np.testing.assert_allclose(sp.frequency_response(w, ps), ref, rtol=1e-12)
    # the form of the models: 2 / (z (z - e^{-cT})), the common power of z (z**-2 / (1 - e z**-1) =
    # z / (z^3 - e z^2)) cancelled
    m = sp.rational_models({"b": 2.0, "c": 2.0})
    np.testing.assert_allclose(np.trim_zeros(m.num[0], "f"), [2.0], atol=1e-15)
    np.testing.assert_allclose(np.trim_zeros(m.den[0], "f"), [1.0, -np.exp(-2 * T), 0.0], atol=1e-15)


def test_z_expression_same_as_discretized_plant():
    """The ZOH of k/(s+1) written in z by hand equals UncertainPlant.discretize."""
    T = 0.2
    by_hand = SampledPlant.from_expression("k*(1-exp(-0.2))/(z-exp(-0.2))", {"k": (1, 3)}, dt=T)
    zoh = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 3)}).discretize(T)
    w = _grid(T, 40)
    np.testing.assert_allclose(by_hand.frequency_response(w, by_hand.sample(points=5)),
                               zoh.frequency_response(w, zoh.sample(points=5)), rtol=1e-13)


@pytest.mark.parametrize("expr, match", [
    ("k*z/(1)", "not causal"),
    ("k*z**2/(z-a)", "not causal"),
    ("z**0.5", "not rational in z"),
    ("exp(-a*z)/(z-a)", "exp"),
])
def test_z_expression_bad_input(expr, match):
    with pytest.raises(InputError, match=match) as err:
        SampledPlant.from_expression(expr, {"k": (1, 2), "a": (0.2, 0.8)}, dt=0.1)
    assert expr in str(err.value)


def test_z_expression_syntax_names_the_token():
    with pytest.raises(ExpressionError, match="'s' is not z") as err:
        SampledPlant.from_expression("k*s/(z-a)", {"k": (1, 2), "a": 0.5}, dt=0.1)
    assert err.value.token == "s"
    with pytest.raises(ExpressionError, match="reserved") as err:
        SampledPlant.from_expression("z/(z-0.5)", {"z": (1, 2)}, dt=0.1)
    assert err.value.token == "z"
    with pytest.raises(ExpressionError, match="not allowed"):
        SampledPlant.from_expression("__import__('os')", {}, dt=0.1)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("T", [0.0, -0.1, float("nan"), float("inf"), "0.1", True, None])
def test_bad_sample_time_names_the_value(T):
    with pytest.raises(InputError, match="sample time") as err:
        SERVO.discretize(T)
    assert str(T) in str(err.value)


def test_bad_method_lists_the_valid_ones():
    with pytest.raises(InputError, match="'tustin'.*valid methods: 'zoh'"):
        SERVO.discretize(0.1, method="tustin")


def test_non_rational_plant_cannot_be_discretized():
    plant = qft.UncertainPlant(lambda s, k: k / np.sqrt(s + 1.0), {"k": (1, 2)})
    assert not plant.is_rational
    with pytest.raises(InputError, match="not rational times a delay.*cannot be discretized"):
        plant.discretize(0.1)


def test_frequency_response_outside_nyquist_names_omega_and_pi_over_T():
    sp = SERVO.discretize(0.1)
    with pytest.raises(InputError, match=r"omega = 40\.0 rad/s is outside \[0, pi/T\] = \[0, 31\.4159\]"):
        sp.frequency_response([1.0, 40.0])
    with pytest.raises(InputError, match="outside"):
        sp.frequency_response([-1.0])
    # pi/T itself is z = -1: allowed, and the value is real
    v = sp.frequency_response([np.pi / 0.1])[0, 0]
    assert abs(v.imag) < 1e-12 * abs(v)


def test_integrator_pole_at_omega_zero_is_reported():
    sp = SERVO.discretize(0.1)
    with pytest.raises(InputError, match="not finite at omega=0 .*unit circle"):
        sp.frequency_response([0.0])
    assert np.isinf(np.abs(sp.frequency_response([0.0], check_finite=False)[0, 0]))


def test_samples_of_another_plant_refused():
    other = qft.UncertainPlant.from_expression("b/(s+1)", {"b": (1, 2)})
    with pytest.raises(InputError, match="another plant"):
        SERVO.discretize(0.1).frequency_response([1.0], other.sample())


# --------------------------------------------------------------------------- caching
def test_zoh_computed_once_per_samples(monkeypatch):
    import qftopt.sampled as sampled

    calls = []
    real = sampled.zoh_equivalent
    monkeypatch.setattr(sampled, "zoh_equivalent", lambda m, T: calls.append(len(m)) or real(m, T))
    sp = SERVO.discretize(0.05)
    ps_c = SERVO.sample("grid", points=5)          # drawn from the continuous plant: no SampledModels
    w = _grid(0.05, 30)
    first = sp.frequency_response(w, ps_c)
    for _ in range(5):
        np.testing.assert_array_equal(sp.frequency_response(w, ps_c), first)
    assert calls == [25]
    ps = sp.sample("grid", points=5)               # carries its SampledModels: no ZOH at evaluation
    calls.clear()
    for _ in range(5):
        sp.frequency_response(w, ps)
    assert calls == []
    np.testing.assert_allclose(sp.frequency_response(w, ps), first, rtol=1e-14)
    # a subset of the samples keeps its models
    assert isinstance(ps.subset([0, 3]).models, SampledModels)


def test_evaluate_broadcasts_like_uncertain_plant():
    T = 0.1
    sp = SERVO.discretize(T)
    ps = sp.sample("grid", points=3)
    w = _grid(T, 20)
    z = np.exp(1j * w * T)[:, None]
    np.testing.assert_allclose(sp.evaluate(z, ps.param_arrays()), sp.frequency_response(w, ps), rtol=1e-13)
    assert complex(sp.evaluate(z[3, 0])) == pytest.approx(complex(sp.frequency_response([w[3]])[0, 0]), rel=1e-13)


# --------------------------------------------------------------------------- templates
def test_templates_of_a_sampled_plant_are_h_of_exp_jwt():
    T = 0.05
    omega = [0.1, 0.5, 1, 15, 60]
    sp = SERVO.discretize(T)
    ts = qft.TemplateSet.from_plant(sp, omega, points=4)
    assert ts.dt == T and isinstance(ts.models, SampledModels) and ts.models.dt == T
    for i in range(ts.n_plants):
        k, a = ts.parameters[i]
        G = control.c2d(control.tf([k * a], [1, a, 0]), T, "zoh")
        np.testing.assert_allclose(ts.values[:, i], G(np.exp(1j * np.asarray(omega) * T)), rtol=1e-10)
    # the w' models give the same values at j warp(omega)
    np.testing.assert_allclose(ts.w_models.freqresp(warp(np.asarray(omega, float), T)), ts.values, rtol=1e-9)
    # continuous phases consistent with the values; the phase of the ZOH (-wT/2) below the continuous one
    err = np.angle(np.exp(1j * np.radians(ts.phase_deg)) / ts.values)
    assert np.max(np.abs(err)) < 1e-9
    cont = qft.TemplateSet.from_plant(SERVO, omega, points=4)
    lag = cont.phase_deg - ts.phase_deg
    assert np.all(lag > 0) and lag[0, 0] < 1.0
    assert ts.dt is not None and cont.dt is None and cont.w_models is cont.models


def test_sampled_template_phase_is_continuous_along_frequency():
    """A lightly damped sampled plant: the factor-angle phase equals the phase unwrapped on a fine grid."""
    T = 0.02
    plant = qft.UncertainPlant.from_expression("w0**2/(s**2+0.04*w0*s+w0**2)", {"w0": (5, 20)})
    sp = plant.discretize(T)
    dense = np.linspace(0.05, 0.999 * np.pi / T, 20000)
    ts = qft.TemplateSet.from_plant(sp, dense[::500], points=3)
    ref = np.degrees(np.unwrap(np.angle(sp.frequency_response(dense, ts.samples)), axis=0))[::500]
    shift = ts.phase_deg[0] - ref[0]
    np.testing.assert_allclose(ts.phase_deg - shift, ref, atol=1e-6)


def test_from_plant_refuses_frequencies_at_or_above_nyquist():
    sp = SERVO.discretize(0.1)
    with pytest.raises(InputError, match=r"omega = 40 rad/s is at or above the Nyquist frequency pi/T = 31\.4159"):
        qft.TemplateSet.from_plant(sp, [1.0, 40.0])
    with pytest.raises(InputError, match="at or above"):
        qft.TemplateSet.from_plant(sp, [np.pi / 0.1])


def test_subset_select_reduced_keep_the_time_base():
    ts = qft.TemplateSet.from_plant(SERVO.discretize(0.05), [0.5, 1.0, 15.0], points=5)
    for derived in (ts.subset([0, 3, 7]), ts.select([1.0, 15.0]), ts.reduced()):
        assert derived.dt == 0.05
        assert isinstance(derived.models, SampledModels) and derived.models.dt == 0.05
    sub = ts.subset([0, 3, 7])
    np.testing.assert_allclose(sub.response([2.0]), ts.response([2.0])[:, [0, 3, 7]], rtol=1e-14)


def test_response_of_a_sampled_set_evaluates_z():
    T = 0.05
    ts = qft.TemplateSet.from_plant(SERVO.discretize(T), [1.0], points=3)
    w = np.array([0.3, 7.0, 50.0, np.pi / T])
    ref = np.array([[control.c2d(control.tf([k * a], [1, a, 0]), T, "zoh")(np.exp(1j * x * T))
                     for k, a in ts.parameters] for x in w])
    np.testing.assert_allclose(ts.response(w), ref, rtol=1e-10)
    # through the models alone (no plant)
    bare = qft.TemplateSet(ts.omega, ts.values, ts.nominal_index, models=ts.models)
    assert bare.dt == T
    np.testing.assert_allclose(bare.response(w), ref, rtol=1e-10)
    with pytest.raises(InputError, match="outside"):
        ts.response([1.1 * np.pi / T])


def test_nominal_response_and_loop_response_of_a_sampled_set():
    T = 0.05
    ts = qft.TemplateSet.from_plant(SERVO.discretize(T), [0.5, 5.0], points=3)
    w = np.array([0.5, 2.0, 5.0, 30.0])
    v, ph = ts.nominal_response(w)
    P0 = control.c2d(control.tf([1.0], [1, 1, 0]), T, "zoh")
    np.testing.assert_allclose(v, P0(np.exp(1j * w * T)), rtol=1e-10)
    np.testing.assert_allclose(ph[[0, 2]], ts.nominal_phase_deg, atol=1e-9)
    G = control.tf([2.0, -1.8], [1.0, -0.5], T)
    L, lph = qft.templates.loop_response(ts, G, w)
    np.testing.assert_allclose(L, G(np.exp(1j * w * T)) * P0(np.exp(1j * w * T)), rtol=1e-10)
    assert np.max(np.abs(np.angle(np.exp(1j * np.radians(lph)) / L))) < 1e-9
    # above pi/T a sampled loop is not defined: NaN there (a plot stops at Nyquist)
    L2, _ = qft.templates.loop_response(ts, G, [1.0, 100.0])
    assert np.isfinite(L2[0]) and np.isnan(L2[1])
    # a continuous controller with sampled templates, and the reverse
    with pytest.raises(InputError, match="the controller is continuous but the templates are discrete"):
        qft.templates.loop_response(ts, control.tf([1.0], [1.0, 1.0]), w)
    cont = qft.TemplateSet.from_plant(SERVO, [0.5, 5.0], points=3)
    with pytest.raises(InputError, match=r"the controller is discrete \(dt = 0.05 s\) but the templates are continuous"):
        qft.templates.loop_response(cont, G, w)
    # a plain gain fits both
    assert np.allclose(qft.templates.loop_response(ts, 2.0, [0.5])[0], 2 * v[0])


def test_mixing_time_bases_is_refused():
    d = qft.TemplateSet.from_plant(SERVO.discretize(0.05), [1.0, 5.0], points=3)
    d2 = qft.TemplateSet.from_plant(SERVO.discretize(0.1), [1.0, 5.0], points=3)
    c = qft.TemplateSet.from_plant(SERVO, [1.0, 5.0], points=3)
    with pytest.raises(InputError, match=r"the added templates is continuous but these templates are discrete"):
        d.with_plants_of(c, [1])
    with pytest.raises(InputError, match=r"discrete \(dt = 0.1 s\).*discrete \(dt = 0.05 s\)"):
        d.with_plants_of(d2, [1])
    with pytest.raises(InputError, match="continuous"):
        c.with_plants_of(d, [1])
    # same time base: the models are stacked as SampledModels
    both = d.with_plants_of(d, [4, 5])
    assert both.dt == 0.05 and isinstance(both.models, SampledModels) and len(both.models) == d.n_plants + 2
    np.testing.assert_allclose(both.response([2.0])[:, -2:], d.response([2.0])[:, [4, 5]], rtol=1e-14)
    # a TemplateSet built with continuous models and a sample time, or with mismatched ones
    with pytest.raises(InputError, match="continuous and sampled plants do not mix"):
        qft.TemplateSet(c.omega, c.values, models=c.models, dt=0.05)
    with pytest.raises(InputError, match="do not mix"):
        qft.TemplateSet(d.omega, d.values, models=d.models, dt=0.1)
    with pytest.raises(InputError, match="at or above the Nyquist"):
        qft.TemplateSet.from_frd([1.0, 40.0], np.ones((2, 1)), dt=0.1)


def test_timebase_of_sampled_objects():
    from qftopt.timebase import timebase_of

    sp = SERVO.discretize(0.02)
    ts = qft.TemplateSet.from_plant(sp, [1.0], points=2)
    assert timebase_of(sp) == 0.02 and timebase_of(ts) == 0.02
    assert timebase_of(SERVO) is None and timebase_of(qft.TemplateSet.from_plant(SERVO, [1.0], points=2)) is None
    assert "dt=0.02 s" in repr(ts) and ts.to_dict()["dt"] == 0.02


def test_sampled_plants_and_templates_pickle():
    """Process pools and the studio's workers pickle plants and templates: the cache is not pickled."""
    import pickle

    sp = SERVO.discretize(0.05)
    ts = qft.TemplateSet.from_plant(sp, [1.0, 5.0], points=3)
    sp.frequency_response([1.0], SERVO.sample("grid", points=2))          # something in the cache
    back = pickle.loads(pickle.dumps(ts))
    assert back.dt == 0.05 and back.plant.dt == 0.05
    np.testing.assert_array_equal(back.response([2.0]), ts.response([2.0]))
    zp = SampledPlant.from_expression("k/(z-0.5)", {"k": (1, 2)}, dt=0.1)
    zb = pickle.loads(pickle.dumps(zp))
    np.testing.assert_array_equal(zb.frequency_response([1.0, 3.0]), zp.frequency_response([1.0, 3.0]))
