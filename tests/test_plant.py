"""Tests of qftopt.plant: parameter box, safe expressions, rational models, sampling."""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from qftopt.exceptions import ExpressionError, InputError
from qftopt.plant import (
    SAMPLING_METHODS,
    PlantSamples,
    RationalArray,
    RationalModels,
    UncertainPlant,
)

OMEGA = np.array([0.01, 0.1, 0.5, 1.0, 3.0, 15.0, 100.0])
BOX_KA = {"k": (1, 10), "a": (1, 10)}


def control_response(num, den, omega, tau=0.0):
    """Independent reference: python-control's evaluation times the delay factor."""
    g = control.TransferFunction(num, den)
    return np.asarray(g(1j * omega)).ravel() * np.exp(-1j * omega * tau)


def assert_close(actual, expected, rtol=1e-12):
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape
    assert np.all(np.abs(actual - expected) <= rtol * np.abs(expected) + 1e-300)


# ---------------------------------------------------------------------------------------
# Values against python-control
# ---------------------------------------------------------------------------------------


def test_integrator_plant_values_match_control():
    plant = UncertainPlant.from_expression("k*a/(s*(s+a))", BOX_KA, {"k": 1, "a": 1})
    samples = plant.sample("grid", points=4)
    resp = plant.frequency_response(OMEGA, samples)
    assert resp.shape == (OMEGA.size, len(samples))
    for i, p in enumerate(samples.as_dicts()):
        k, a = p["k"], p["a"]
        assert_close(resp[:, i], control_response([k * a], [1, a, 0], OMEGA))
        # rational model: hand-computed coefficients (den leading coefficient 1)
        np.testing.assert_allclose(np.trim_zeros(samples.models.num[i], "f"), [k * a],
                                   rtol=1e-15)
        np.testing.assert_allclose(samples.models.den[i], [1, a, 0], rtol=1e-15)
        assert samples.models.delay[i] == 0
    assert_close(samples.models.freqresp(OMEGA), resp, rtol=1e-12)


@pytest.mark.parametrize("form", ["expression-exp", "delay-interval", "delay-name", "callable"])
def test_uncertain_delay_plant_values_match_control(form):
    if form == "expression-exp":
        plant = UncertainPlant.from_expression("exp(-tau*s)/(s+1)", {"tau": (0, 0.5)})
        name = "tau"
    elif form == "delay-interval":
        plant = UncertainPlant.from_expression("1/(s+1)", {}, delay=(0, 0.5))
        name = "delay"
        assert plant.delay_parameter == "delay"
        assert plant.bounds == {"delay": (0.0, 0.5)}
    elif form == "delay-name":
        plant = UncertainPlant.from_expression("1/(s+1)", {"tau": (0, 0.5)}, delay="tau")
        name = "tau"
        assert plant.delay_parameter == "tau"
    else:
        plant = UncertainPlant(lambda s, tau: np.exp(-tau * s) / (s + 1), {"tau": (0, 0.5)})
        name = "tau"
    assert plant.is_rational
    samples = plant.sample("grid", points=5)
    resp = plant.frequency_response(OMEGA, samples)
    taus = samples.param_arrays()[name]
    np.testing.assert_allclose(taus, np.linspace(0, 0.5, 5))
    np.testing.assert_array_equal(samples.models.delay, taus)
    for i, tau in enumerate(taus):
        assert_close(resp[:, i], control_response([1], [1, 1], OMEGA, tau))
        np.testing.assert_array_equal(samples.models.num[i], [1.0])
        np.testing.assert_array_equal(samples.models.den[i], [1.0, 1.0])
    assert_close(samples.models.freqresp(OMEGA), resp)


def test_fixed_delay_multiplies_plant():
    plant = UncertainPlant.from_expression("k/(s+2)", {"k": (1, 2)}, delay=0.3)
    samples = plant.sample("edges")
    resp = plant.frequency_response(OMEGA, samples)
    for i, k in enumerate(samples.param_arrays()["k"]):
        assert_close(resp[:, i], control_response([k], [1, 2], OMEGA, 0.3))
    np.testing.assert_array_equal(samples.models.delay, 0.3)
    assert plant.fixed_delay == 0.3 and plant.delay_parameter is None


def test_unstable_nonminimum_phase_plant():
    expr = "k*(1-s)/(s*(s-a))"
    plant = UncertainPlant.from_expression(expr, BOX_KA, {"k": 1, "a": 1})
    samples = plant.sample("random", samples=15, seed=3)
    resp = plant.frequency_response(OMEGA, samples)
    values = samples.param_arrays()
    for i in range(len(samples)):
        k, a = values["k"][i], values["a"][i]
        assert_close(resp[:, i], control_response([-k, k], [1, -a, 0], OMEGA))
        np.testing.assert_allclose(samples.models.num[i], [-k, k], rtol=1e-15)
        np.testing.assert_allclose(samples.models.den[i], [1, -a, 0], rtol=1e-15)
        g = samples.models.tf(i)
        np.testing.assert_allclose(np.sort(g.poles().real), np.sort([0.0, a]), atol=1e-12)
        np.testing.assert_allclose(g.zeros().real, [1.0])


def test_callable_path_equals_expression_path():
    box = {"k": (1, 10), "a": (1, 10), "tau": (0.0, 0.2)}
    expr = UncertainPlant.from_expression("k*a/(s*(s+a))*exp(-tau*s)", box)
    func = UncertainPlant(lambda s, k, a, tau: k * a / (s * (s + a)) * np.exp(-tau * s), box)
    assert expr.is_rational and func.is_rational
    points = expr.sample("edges", points=3)
    same = func.sample("edges", points=3)
    np.testing.assert_array_equal(points.values, same.values)
    for attr in ("num", "den", "delay"):
        np.testing.assert_allclose(getattr(points.models, attr), getattr(same.models, attr),
                                   rtol=1e-14, atol=0)
    assert_close(func.frequency_response(OMEGA, same), expr.frequency_response(OMEGA, points))


def test_callable_with_numpy_array_times_s_and_ufuncs():
    plant = UncertainPlant(
        lambda s, k: np.multiply(k, np.power(s + 1.0, -2)) * np.exp(np.negative(0.1) * s)
        + np.subtract(0.0, 0.0),
        {"k": (1, 2)})
    assert plant.is_rational
    m = plant.sample("grid", points=2).models
    np.testing.assert_allclose(m.den[0], [1, 2, 1])
    np.testing.assert_allclose(m.delay, 0.1)


def test_non_rational_callable_still_evaluates():
    plant = UncertainPlant(lambda s, k: k / (np.sqrt(s) + 1), {"k": (1, 2)})
    assert not plant.is_rational
    samples = plant.sample("grid", points=3)
    assert samples.models is None
    resp = plant.frequency_response(OMEGA, samples)
    k = samples.param_arrays()["k"]
    assert_close(resp, k / (np.sqrt(1j * OMEGA[:, None]) + 1))


@pytest.mark.parametrize("expr", [
    "s**0.5/(s+1)",                 # non-integer power of s
    "exp(-s)/(s+1) + exp(-2*s)",    # sum of terms with different delays
    "exp(k*s)/(s+1)",               # positive s coefficient: prediction
    "exp(-s*s/1000)",               # exponent non-linear in s
    "exp(1/(s+1))",
])
def test_non_rational_expressions_evaluate_numerically(expr):
    plant = UncertainPlant.from_expression(expr, {"k": (1, 2)})
    assert not plant.is_rational
    samples = plant.sample()
    assert samples.models is None
    s = 1j * OMEGA[:, None]
    k = samples.param_arrays()["k"]
    namespace = {"s": s, "k": k, "exp": np.exp}
    expected = eval(expr, {"__builtins__": {}}, namespace)  # test oracle, trusted input
    expected = np.broadcast_to(expected, (OMEGA.size, k.size))
    assert_close(plant.frequency_response(OMEGA, samples), expected)


def test_callable_mis_modelled_symbolically_is_not_rational():
    # symbolic evaluation takes a different branch than numeric evaluation: the
    # verification against numeric values must reject the model
    def func(s, k):
        if isinstance(s, np.ndarray):
            return k / (s + 1)
        return k / (s + 2)

    plant = UncertainPlant(func, {"k": (1, 2)})
    assert not plant.is_rational
    assert plant.sample().models is None


def test_exp_constant_argument_is_a_numeric_factor():
    plant = UncertainPlant.from_expression("exp(-k)*exp(-0.5*s - 1)/(s+a)",
                                           {"k": (0, 1), "a": 2.0}, {"k": 0})
    m = plant.sample("grid", points=3).models
    np.testing.assert_allclose(m.num[:, -1], np.exp(-np.array([0.0, 0.5, 1.0]) - 1))
    np.testing.assert_allclose(m.delay, 0.5)


def test_integer_powers_and_vanishing_leading_coefficient():
    plant = UncertainPlant.from_expression("(c*s**2 + s + 1)*(s+2)**-2", {"c": (0, 1)},
                                           {"c": 0})
    samples = plant.sample("grid", points=3)
    m = samples.models
    np.testing.assert_allclose(m.num, [[0, 1, 1], [0.5, 1, 1], [1, 1, 1]])
    np.testing.assert_allclose(m.den, [[1, 4, 4]] * 3)
    g = m.tf(0)  # c = 0: the leading zero is stripped
    np.testing.assert_array_equal(g.num[0][0], [1.0, 1.0])
    assert_close(np.asarray(g(1j * OMEGA)).ravel(), (1j * OMEGA + 1) / (1j * OMEGA + 2) ** 2)
    # a parameter = 0 multiplying the highest power of the denominator
    plant = UncertainPlant.from_expression("1/(c*s**2 + s + 1)", {"c": (0, 1)}, {"c": 0})
    m = plant.sample("grid", points=2).models
    np.testing.assert_allclose(m.den, [[0, 1, 1], [1, 1, 1]])
    np.testing.assert_array_equal(m.tf(0).den[0][0], [1.0, 1.0])


def test_denominator_normalized_to_monic():
    plant = UncertainPlant.from_expression("3/(2*s + 4)", {})
    m = plant.sample().models
    np.testing.assert_allclose(m.num, [[1.5]])
    np.testing.assert_allclose(m.den, [[1.0, 2.0]])


def test_from_transfer_function():
    g = control.TransferFunction([2, 1], [3, 1, 0])
    plant = UncertainPlant.from_transfer_function(g, delay=0.2)
    assert plant.parameter_names == () and plant.is_rational
    samples = plant.sample()
    assert len(samples) == 1 and samples.nominal_index == 0
    assert_close(plant.frequency_response(OMEGA)[:, 0], control_response([2, 1], [3, 1, 0],
                                                                          OMEGA, 0.2))
    np.testing.assert_allclose(samples.models.num, [[2 / 3, 1 / 3]])
    np.testing.assert_allclose(samples.models.den, [[1, 1 / 3, 0]])
    np.testing.assert_allclose(samples.models.delay, [0.2])
    with pytest.raises(InputError, match="SISO"):
        UncertainPlant.from_transfer_function(control.tf([[[1]], [[1]]], [[[1, 1]], [[1, 2]]]))
    with pytest.raises(InputError, match="continuous"):
        UncertainPlant.from_transfer_function(control.tf([1], [1, 0.5], 0.1))
    with pytest.raises(InputError, match="TransferFunction"):
        UncertainPlant.from_transfer_function("1/(s+1)")


def test_rational_models_object():
    m = RationalModels(np.array([[0.0, 2.0], [1.0, 3.0]]), np.array([[1.0, 1.0], [1.0, 2.0]]),
                       np.array([0.0, 0.1]))
    assert len(m) == 2
    resp = m.freqresp(OMEGA)
    assert_close(resp[:, 0], control_response([2], [1, 1], OMEGA))
    assert_close(resp[:, 1], control_response([1, 3], [1, 2], OMEGA, 0.1))
    sub = m.subset([1])
    assert len(sub) == 1 and sub.delay[0] == 0.1
    assert m.tf(-1).num[0][0].tolist() == [1.0, 3.0]
    with pytest.raises(InputError, match="out of range"):
        m.tf(2)
    with pytest.raises(InputError, match="delay"):
        RationalModels(np.ones((1, 1)), np.ones((1, 1)), np.array([-1.0]))
    with pytest.raises(InputError, match="denominator of sample 0"):
        RationalModels(np.ones((1, 1)), np.zeros((1, 2)), np.zeros(1))
    pole = RationalModels(np.ones((1, 1)), np.array([[1.0, 0.0, 1.0]]), np.zeros(1))
    with pytest.raises(InputError, match="omega=1"):
        pole.freqresp([1.0])
    assert not np.isfinite(pole.freqresp([1.0], check_finite=False)).all()


def test_rational_array_arithmetic():
    s = RationalArray.variable()
    k = np.array([1.0, 2.0, 3.0])
    g = (k * s + 1) ** 2 / (s - k) - 1
    np.testing.assert_allclose(g.num[1], [4, 3, 3])  # (2s+1)^2 - (s-2) = 4s^2+3s+3
    np.testing.assert_allclose(g.den[1], [1, -2])
    h = (s + 1) ** -1
    np.testing.assert_allclose(h.num, [[1.0]])
    np.testing.assert_allclose(h.den, [[1.0, 1.0]])
    assert len(RationalArray.constant(k)) == 3
    with pytest.raises(TypeError):
        np.sqrt(s)
    with pytest.raises(Exception):
        s ** 0.5
    with pytest.raises(Exception):
        np.exp(s) + np.exp(-s)


# ---------------------------------------------------------------------------------------
# Property: rational model == numeric evaluation for random rational expressions
# ---------------------------------------------------------------------------------------

_consts = st.sampled_from(["0.5", "1", "2", "3", "1.5", "0.25"])
_leaves = st.one_of(st.just("s"), st.just("k"), st.just("a"), _consts)


def _combine(children):
    binary = st.tuples(children, st.sampled_from(["+", "-", "*", "/"]), children).map(
        lambda t: f"({t[0]} {t[1]} {t[2]})")
    power = st.tuples(children, st.integers(-2, 3)).map(lambda t: f"({t[0]})**{t[1]}")
    negate = children.map(lambda c: f"-({c})")
    return st.one_of(binary, binary, power, negate)


_expressions = st.recursive(_leaves, _combine, max_leaves=8)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(expr=_expressions, delayed=st.booleans())
@example(expr="-(((k - 1))**-1)", delayed=False)   # singular at the low corner k = 1 (once crashed)
def test_property_rational_model_matches_numeric(expr, delayed):
    if delayed:
        expr = f"exp(-tau*s)*({expr})"
    try:
        plant = UncertainPlant.from_expression(expr, {"k": (1, 3), "a": (0.5, 2), "tau": (0, 0.3)})
    except InputError as exc:
        # improper expressions are refused at construction, naming the degrees
        assert "improper" in str(exc) and "numerator degree" in str(exc)
        return
    samples = plant.sample("random", samples=4, seed=0)
    omega = np.array([0.013, 0.29, 3.3, 27.0])
    ref = plant.frequency_response(omega, samples, check_finite=False)
    assume(np.all(np.isfinite(ref)))
    scale = np.max(np.abs(ref))
    assume(scale == 0 or np.min(np.abs(ref)) > 1e-6 * scale)  # no catastrophic cancellation
    assert plant.is_rational
    assert samples.models is not None
    got = samples.models.freqresp(omega, check_finite=False)
    assert np.all(np.abs(got - ref) <= 1e-7 * np.abs(ref) + 1e-300)


# ---------------------------------------------------------------------------------------
# The expression parser rejects unsafe input
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("expr, token", [
    ("__import__('os')", "__import__"),
    ("s.real", "real"),
    ("open('x')", "open"),
    ("[1]", "[1]"),
    ("lambda: 1", "lambda"),
    ("sqrt(s)", "sqrt"),
    ("k if s else a", "if"),
    ("'a'", "'a'"),
    ("1j*s", "1j"),
    ("b*s", "b"),
    ("os", "os"),
    ("k.__class__", "__class__"),
    ("np.exp(s)", "np.exp"),
    ("s[0]", "s[0]"),
    ("s < 1", "<"),
    ("s and k", "and"),
    ("s ^ 2", "^"),
    ("s // 2", "//"),
    ("not s", "not"),
    ("exp(s, 2)", "exp"),
    ("exp(x=s)", "exp"),
    ("exp", "exp"),
    ("True", "True"),
    ("2**s", "s"),
    ("(s := 1)", "s := 1"),
    ("1e999", "1e999"),
    ("s +* 2", "*"),
    ("s)", ")"),
])
def test_parser_rejects_unsafe_input(expr, token):
    with pytest.raises(ExpressionError) as info:
        UncertainPlant.from_expression(expr, {"k": (1, 2), "a": 1.0})
    assert info.value.token == token
    assert token in str(info.value)
    assert "column" in str(info.value)
    assert isinstance(info.value, ValueError)


def test_parser_error_column_and_message():
    with pytest.raises(ExpressionError, match=r"name 'os' is not s, a parameter or exp.*"
                                              r"column 1\)"):
        UncertainPlant.from_expression("os", {})
    with pytest.raises(ExpressionError, match=r"'foo'.*column 7\)"):
        UncertainPlant.from_expression("k*s + foo(s)", {"k": 1.0})
    with pytest.raises(ExpressionError, match=r"'\.imag'.*column 5\)"):
        UncertainPlant.from_expression("  s.imag", {})


def test_parser_never_executes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for expr in ["open('pwned', 'w')", "__import__('os').system('touch pwned')",
                 "(lambda: open('pwned', 'w'))()", "[c for c in ().__class__.__bases__]"]:
        with pytest.raises(ExpressionError):
            UncertainPlant.from_expression(expr, {})
    assert not (tmp_path / "pwned").exists()


def test_parser_reserved_and_delay_names():
    for reserved in ("s", "exp"):
        with pytest.raises(ExpressionError, match=reserved):
            UncertainPlant.from_expression("1/(s+1)", {reserved: (1, 2)})
    with pytest.raises(ExpressionError, match="delay") as info:
        UncertainPlant.from_expression("exp(-tau*s)/(s+1)", {"tau": (0, 1)}, delay="tau")
    assert info.value.token == "tau"
    with pytest.raises(ExpressionError, match="empty"):
        UncertainPlant.from_expression("   ", {})
    with pytest.raises(ExpressionError, match="string"):
        UncertainPlant.from_expression(3, {})


def test_parser_accepts_whitespace_and_newlines():
    plant = UncertainPlant.from_expression("  k*a /\n (s*(s + a)) ", BOX_KA)
    assert plant.expression == "  k*a /\n (s*(s + a)) "
    assert plant.is_rational


# ---------------------------------------------------------------------------------------
# Construction and validation
# ---------------------------------------------------------------------------------------


def test_box_properties_and_default_nominal():
    plant = UncertainPlant.from_expression("k/(s+a) + 0*m", {"k": (1, 3), "a": 2, "m": [0, 1]},
                                           {"m": 0.25}, name="demo")
    assert plant.parameter_names == ("k", "a", "m")
    assert plant.bounds == {"k": (1.0, 3.0), "a": (2.0, 2.0), "m": (0.0, 1.0)}
    assert plant.nominal == {"k": 2.0, "a": 2.0, "m": 0.25}
    assert plant.uncertain_names == ("k", "m")
    assert plant.name == "demo" and "demo" in repr(plant)


@pytest.mark.parametrize("parameters, nominal, match", [
    ({"k": (3, 1)}, None, "parameter 'k'.*greater"),
    ({"k": (1, np.inf)}, None, "parameter 'k'.*finite"),
    ({"k": (1, 2, 3)}, None, "parameter 'k'"),
    ({"k": "1"}, None, "parameter 'k'"),
    ({"1k": (1, 2)}, None, "'1k'.*identifier"),
    ({"lambda": (1, 2)}, None, "'lambda'"),
    ({"s": (1, 2)}, None, "'s'"),
    ({"k": (1, 2)}, {"k": 3}, "parameter 'k' = 3 is outside"),
    ({"k": (1, 2)}, {"q": 1}, "'q' is not a parameter"),
    ({"k": 2.0}, {"k": 1.0}, "parameter 'k' = 1 is outside"),
    ({"k": (1, 2)}, {"k": float("nan")}, "parameter 'k'"),
])
def test_invalid_parameters(parameters, nominal, match):
    with pytest.raises(InputError, match=match):
        UncertainPlant(lambda s, **p: 1 / (s + 1), parameters, nominal)


@pytest.mark.parametrize("delay, match", [
    (-0.1, "delay"), ((0.2, 0.1), "delay"), ((-1, 1), "delay"),
    ("tau", "'tau' is not a parameter"),
    ("k", "'k' must be >= 0"), (float("inf"), "delay"),
])
def test_invalid_delay(delay, match):
    with pytest.raises(InputError, match=match):
        UncertainPlant(lambda s, k: k / (s + 1), {"k": (-1, 1)}, delay=delay)


def test_uncertain_delay_interval_conflicts_with_existing_name():
    with pytest.raises(InputError, match="delay='delay'"):
        UncertainPlant(lambda s, delay: 1 / (s + 1), {"delay": (0, 1)}, delay=(0, 1))
    plant = UncertainPlant(lambda s: 1 / (s + 1), {}, {"delay": 0.1}, delay=(0, 1))
    assert plant.nominal == {"delay": 0.1}


def test_func_that_does_not_broadcast_is_an_input_error():
    with pytest.raises(InputError, match="broadcast"):
        UncertainPlant(lambda s, k: np.ravel(s) * 0 + 1.0, {"k": (1, 2)})
    with pytest.raises(InputError, match="failed"):
        UncertainPlant(lambda s, k: float(k) / (s + 1), {"k": (1, 2)})
    with pytest.raises(InputError, match="callable"):
        UncertainPlant("1/(s+1)", {})


def test_evaluate_broadcasting_and_defaults():
    plant = UncertainPlant.from_expression("k*a/(s*(s+a))", BOX_KA, {"k": 1, "a": 1})
    s = 1j * OMEGA[:, None]
    k = np.array([1.0, 5.0, 10.0])
    out = plant.evaluate(s, {"k": k})
    assert out.shape == (OMEGA.size, 3)
    assert_close(out, k * 1.0 / (s * (s + 1.0)))
    assert_close(plant.evaluate(2j), 1.0 / (2j * (2j + 1)))
    with pytest.raises(InputError, match="'q' is not a parameter"):
        plant.evaluate(1j, {"q": 1})
    with pytest.raises(InputError, match="not finite at s=0"):
        plant.evaluate(0.0)
    assert not np.isfinite(plant.evaluate(0.0, check_finite=False))


def test_frequency_response_checks():
    plant = UncertainPlant.from_expression("1/(s**2 + a)", {"a": (1, 4)}, {"a": 1})
    samples = plant.sample("grid", points=2)
    with pytest.raises(InputError, match="omega=1 rad/s for sample 0"):
        plant.frequency_response([0.5, 1.0], samples)
    resp = plant.frequency_response([0.5, 1.0], samples, check_finite=False)
    assert not np.all(np.isfinite(resp))
    other = UncertainPlant.from_expression("1/(s + b)", {"b": (1, 4)})
    with pytest.raises(InputError, match="another plant"):
        other.frequency_response([1.0], samples)
    with pytest.raises(InputError, match="omega"):
        plant.frequency_response([[1.0, 2.0]], samples)
    assert plant.frequency_response([2.0]).shape == (1, 1)  # nominal only


def test_fixed_parameters_and_no_uncertainty():
    plant = UncertainPlant.from_expression("k/(s+a)", {"k": 2.0, "a": (3, 3)})
    assert plant.uncertain_names == ()
    for method in ("grid", "edges", "random"):
        samples = plant.sample(method)
        assert len(samples) == 1 and samples.nominal_index == 0
        np.testing.assert_array_equal(samples.values, [[2.0, 3.0]])


# ---------------------------------------------------------------------------------------
# Sampling
# ---------------------------------------------------------------------------------------


def test_grid_sampling_counts_and_nominal():
    plant = UncertainPlant.from_expression("k*a/(s*(s+a))", BOX_KA, {"k": 1, "a": 1})
    samples = plant.sample("grid", points=10)
    assert len(samples) == 100 and samples.nominal_index == 0
    np.testing.assert_array_equal(samples.values[0], [1.0, 1.0])
    assert samples.method == "grid"
    assert len(np.unique(samples.values, axis=0)) == 100
    np.testing.assert_allclose(np.unique(samples.values[:, 0]), np.arange(1, 11))
    # default nominal = midpoint 5.5: not on a 10-point grid -> inserted at index 0
    mid = UncertainPlant.from_expression("k*a/(s*(s+a))", BOX_KA)
    samples = mid.sample("grid", points=10)
    assert len(samples) == 101 and samples.nominal_index == 0
    np.testing.assert_array_equal(samples.values[0], [5.5, 5.5])
    # on a 5-point grid the midpoint is a grid point: found, not duplicated
    samples = mid.sample("grid", points=5)
    assert len(samples) == 25
    np.testing.assert_array_equal(samples.values[samples.nominal_index], [5.5, 5.5])
    assert samples.nominal_index == 12
    # per-parameter counts
    samples = plant.sample("grid", points={"k": 3, "a": 4})
    assert len(samples) == 12
    samples = mid.sample("grid", points={"k": 1})  # one point: the nominal value
    assert len(samples) == 5 and np.all(samples.values[:, 0] == 5.5)


def _on_an_edge(values, lo, hi):
    at_bound = np.isclose(values, lo) | np.isclose(values, hi)
    return np.sum(~at_bound, axis=1) <= 1


def test_edges_sampling_counts():
    two = UncertainPlant.from_expression("k*a/(s*(s+a))", BOX_KA, {"k": 1, "a": 1})
    samples = two.sample("edges")  # 4 vertices + 4 edges x 3 interior points
    assert len(samples) == 16 and samples.nominal_index == 0
    assert np.all(_on_an_edge(samples.values, 1, 10))
    assert len(np.unique(samples.values, axis=0)) == 16
    assert len(two.sample("edges", points=2)) == 4
    three = UncertainPlant.from_expression("k*a/(s*(s+a)) + c", {**BOX_KA, "c": (0, 1)})
    samples = three.sample("edges", points=5)  # 8 + 12 x 3 = 44, + the midpoint nominal
    assert len(samples) == 45 and samples.nominal_index == 0
    assert np.all(_on_an_edge(samples.values[1:], np.array([1, 1, 0]), np.array([10, 10, 1])))
    assert len(three.sample("edges", points=3)) == 1 + 8 + 12
    with pytest.raises(InputError, match="points"):
        two.sample("edges", points=1)


def test_random_sampling_reproducible():
    plant = UncertainPlant.from_expression("k*a/(s*(s+a))", BOX_KA)
    a = plant.sample("random", samples=50, seed=42)
    b = plant.sample("random", samples=50, seed=42)
    c = plant.sample("random", samples=50, seed=43)
    assert len(a) == 51 and a.nominal_index == 0
    np.testing.assert_array_equal(a.values, b.values)
    assert not np.array_equal(a.values, c.values)
    assert np.all((a.values >= 1) & (a.values <= 10))
    assert len(plant.sample("random", seed=0)) == 101
    assert plant.sample("random", samples=5, seed=1, include_nominal=False).nominal_index is None


def test_list_sampling():
    plant = UncertainPlant.from_expression("k*a/(s*(s+a)) + 0*c", {**BOX_KA, "c": 0.5},
                                           {"k": 2, "a": 3})
    samples = plant.sample("list", points=[{"k": 4}, {"a": 9, "k": 1}, {"k": 2, "a": 3}])
    assert len(samples) == 3 and samples.nominal_index == 2
    np.testing.assert_array_equal(samples.values, [[4, 3, 0.5], [1, 9, 0.5], [2, 3, 0.5]])
    samples = plant.sample("list", points=np.array([[4.0, 5.0], [6.0, 7.0]]))
    assert len(samples) == 3 and samples.nominal_index == 0
    np.testing.assert_array_equal(samples.values[1:, :2], [[4, 5], [6, 7]])
    samples = plant.sample("list", points=[[4.0, 5.0, 0.5]])
    np.testing.assert_array_equal(samples.values[1], [4, 5, 0.5])
    with pytest.raises(InputError, match=r"points\[1\]: parameter 'a' = 11 is outside"):
        plant.sample("list", points=[{"k": 2}, {"a": 11}])
    with pytest.raises(InputError, match=r"points\[0\]: parameter 'c' = 1 is outside"):
        plant.sample("list", points=[{"c": 1.0}])
    with pytest.raises(InputError, match=r"points\[1\]: parameter 'k' = 0 is outside"):
        plant.sample("list", points=[[1.0, 1.0], [0.0, 1.0]])
    with pytest.raises(InputError, match=r"points\[0\]: 'q' is not a parameter"):
        plant.sample("list", points=[{"q": 1.0}])
    with pytest.raises(InputError, match="shape"):
        plant.sample("list", points=np.ones((2, 4)))
    with pytest.raises(InputError, match="needs points"):
        plant.sample("list")


@pytest.mark.parametrize("kwargs, match", [
    ({"method": "sobol"}, "'grid', 'edges', 'random', 'list'"),
    ({"method": "grid", "points": 0}, "points"),
    ({"method": "grid", "points": 2.5}, "points"),
    ({"method": "grid", "points": True}, "points"),
    ({"method": "grid", "points": {"k": 0}}, "points"),
    ({"method": "grid", "points": {"q": 3}}, "'q'"),
    ({"method": "random", "samples": 0}, "samples"),
    ({"method": "random", "samples": 3.0}, "samples"),
    ({"method": "random", "points": 3}, "samples=N"),
    ({"method": "grid", "samples": 3}, "samples"),
])
def test_invalid_sampling_options(kwargs, match):
    plant = UncertainPlant.from_expression("k*a/(s*(s+a))", BOX_KA)
    with pytest.raises(InputError, match=match):
        plant.sample(**kwargs)
    assert set(SAMPLING_METHODS) == {"grid", "edges", "random", "list"}


def test_plant_samples_subset_and_views():
    plant = UncertainPlant.from_expression("k*a/(s*(s+a))", BOX_KA, {"k": 1, "a": 1})
    samples = plant.sample("grid", points=3)
    assert samples.nominal_index == 0
    sub = samples.subset([4, 0, 8])
    assert len(sub) == 3 and sub.nominal_index == 1
    np.testing.assert_array_equal(sub.values, samples.values[[4, 0, 8]])
    np.testing.assert_array_equal(sub.models.num, samples.models.num[[4, 0, 8]])
    with pytest.raises(InputError, match="nominal"):
        samples.subset([1, 2])
    mask = np.zeros(len(samples), dtype=bool)
    mask[[0, 3]] = True
    assert len(samples.subset(mask)) == 2
    dicts = samples.as_dicts()
    assert dicts[0] == {"k": 1.0, "a": 1.0} and len(dicts) == 9
    arrays = samples.param_arrays()
    assert set(arrays) == {"k", "a"} and arrays["a"].shape == (9,)
    with pytest.raises(ValueError):
        samples.values[0, 0] = 3.0  # read-only
    with pytest.raises(InputError):
        PlantSamples(("k",), np.ones((2, 2)), 0)
    with pytest.raises(InputError, match="nominal_index"):
        PlantSamples(("k",), np.ones((2, 1)), 2)
