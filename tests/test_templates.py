"""Templates: values against python-control, continuous phases, FRD input, reduction bookkeeping."""

from __future__ import annotations

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.templates import loop_response, tf_phase_deg


def _tf_of(expr_num, expr_den):
    return control.tf(expr_num, expr_den)


def test_ex2_values_equal_python_control():
    plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    omega = np.array([0.1, 0.5, 1, 15, 100])
    ts = qft.TemplateSet.from_plant(plant, omega, points=10)
    assert ts.values.shape == (5, 100)
    names = ts.parameter_names
    for j in range(ts.n_plants):
        p = dict(zip(names, ts.parameters[j]))
        sys = control.tf([p["k"] * p["a"]], [1, p["a"], 0])
        ref = np.array([sys(1j * w) for w in omega])
        np.testing.assert_allclose(ts.values[:, j], ref, rtol=1e-12)
    nom = ts.parameters[ts.nominal_index]
    assert dict(zip(names, nom)) == {"k": 1.0, "a": 1.0}


def test_unstable_nmp_delay_values_and_models():
    plant = qft.UncertainPlant.from_expression(
        "k*(1-s)/(s*(s-a))*exp(-tau*s)", {"k": (1, 3), "a": (0.5, 2), "tau": (0.0, 0.2)},
        {"k": 1, "a": 1, "tau": 0.1})
    omega = np.array([0.1, 1.0, 10.0])
    ts = qft.TemplateSet.from_plant(plant, omega, sampling="edges", points=3)
    assert ts.models is not None
    for j in range(ts.n_plants):
        p = dict(zip(ts.parameter_names, ts.parameters[j]))
        sys = control.tf([-p["k"], p["k"]], [1, -p["a"], 0])
        ref = np.array([sys(1j * w) for w in omega]) * np.exp(-1j * omega * p["tau"])
        np.testing.assert_allclose(ts.values[:, j], ref, rtol=1e-12)
        np.testing.assert_allclose(ts.models.delay[j], p["tau"])
    # the nominal is (1-s)/(s(s-1)) exp(-0.1 s) = -exp(-0.1 s)/s: phase -270 - 0.1 w (deg)
    np.testing.assert_allclose(ts.nominal_phase_deg, -270.0 - np.degrees(0.1 * omega), atol=1e-9)


def test_phases_consistent_and_continuous():
    plant = qft.UncertainPlant.from_expression(
        "k*w0**2/(s**2 + 2*z*w0*s + w0**2)*exp(-tau*s)",
        {"k": (1, 2), "w0": (0.8, 1.2), "z": (0.001, 0.05), "tau": (0.0, 0.5)},
        {"k": 1, "w0": 1, "z": 0.01, "tau": 0.1})
    omega = np.logspace(-1, 1.5, 200)
    ts = qft.TemplateSet.from_plant(plant, omega, sampling="edges", points=2)
    # modulo-360 consistency with the values
    err = np.angle(np.exp(1j * np.radians(ts.phase_deg)) / np.exp(1j * np.angle(ts.values)))
    assert np.max(np.abs(err)) < 1e-9
    # continuity along frequency: the dense grid never jumps by 180 deg or more except at resonances
    # of the lightest damping, where the true phase changes by ~180 deg within a few grid points
    jumps = np.abs(np.diff(ts.phase_deg, axis=0))
    assert np.max(jumps) < 180
    # the exact phase of the lightly damped nominal (k = w0 = 1, z = 0.01, tau = 0.1) everywhere:
    # -arg(1 - w^2 + 0.02 j w) - tau w, with arg in (0, 180) deg: no 360-degree ambiguity
    expected = -np.degrees(np.angle(1 - omega ** 2 + 0.02j * omega)) - np.degrees(0.1 * omega)
    np.testing.assert_allclose(ts.nominal_phase_deg, expected, atol=1e-9)


def test_template_cloud_contiguous_around_nominal():
    plant = qft.UncertainPlant.from_expression("k/(s+a)", {"k": (-2, -1), "a": (1, 3)}, {"k": -1.5, "a": 2})
    ts = qft.TemplateSet.from_plant(plant, [0.5, 5.0], points=5)
    rel = ts.phase_deg - ts.nominal_phase_deg[:, None]
    assert np.all(np.abs(rel) < 180)
    assert -360 < ts.nominal_phase_deg[0] <= 0


def test_from_frd_unwraps_and_validates():
    w = np.logspace(-1, 2, 400)
    sys = control.tf([1], [1, 2, 1, 0])
    vals = np.array([sys(1j * x) for x in w])[:, None] * np.array([1.0, 1.5])[None, :]
    ts = qft.TemplateSet.from_frd(w, vals, nominal_index=1)
    assert ts.nominal_index == 1
    assert ts.phase_deg[-1, 1] == pytest.approx(-90 - 2 * np.degrees(np.arctan(w[-1])), abs=1e-6)
    with pytest.raises(qft.InputError, match="non-finite"):
        qft.TemplateSet.from_frd([1.0], [[np.nan]])
    with pytest.raises(qft.InputError, match="zero response"):
        qft.TemplateSet.from_frd([1.0], [[0.0]])
    with pytest.raises(qft.InputError, match="strictly increasing"):
        qft.TemplateSet.from_frd([2.0, 1.0], [[1.0], [1.0]])
    with pytest.raises(qft.InputError, match="nominal_index"):
        qft.TemplateSet.from_frd([1.0], [[1.0]], nominal_index=3)
    with pytest.raises(qft.InputError, match="shape"):
        qft.TemplateSet.from_frd([1.0, 2.0], [[1.0, 2.0, 3.0]])


def test_select_and_subset_keep_structure():
    plant = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    ts = qft.TemplateSet.from_plant(plant, [0.1, 1, 10], points=4)
    sub = ts.select([1.0, 10.0])
    np.testing.assert_array_equal(sub.values, ts.values[1:])
    keep = [ts.nominal_index, 3, 5]
    s2 = ts.subset(keep)
    np.testing.assert_array_equal(s2.values, ts.values[:, keep])
    assert s2.nominal_index == 0 and len(s2.models) == 3
    with pytest.raises(qft.InputError, match="nominal"):
        ts.subset([3, 5])
    with pytest.raises(qft.InputError, match="not a design frequency"):
        ts.select([2.0])


def test_tf_phase_and_loop_response_consistent_with_templates():
    plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    omega = np.array([0.1, 0.5, 1, 15, 100])
    ts = qft.TemplateSet.from_plant(plant, omega, points=4)
    G = control.tf([30, 60], [0.02, 1, 0])  # lead with an integrator
    L, ph = loop_response(ts, G, omega)
    g, phg = tf_phase_deg(G, omega)
    np.testing.assert_allclose(L, g * ts.nominal, rtol=1e-12)
    np.testing.assert_allclose(ph, phg + ts.nominal_phase_deg, atol=1e-9)
    dense = np.logspace(-2, 3, 2000)
    _, phd = loop_response(ts, G, dense)
    assert np.max(np.abs(np.diff(phd))) < 5.0


def test_reduced_marks_points_and_keeps_values():
    plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    ts = qft.TemplateSet.from_plant(plant, [0.5, 15.0], points=10)
    red = ts.reduced()
    np.testing.assert_array_equal(red.values, ts.values)
    assert red.active.shape == ts.values.shape
    assert np.all(red.active[:, ts.nominal_index])
    # all four corners of the parameter box are extreme points of every template
    corners = [j for j, p in enumerate(ts.parameters) if set(p) <= {1.0, 10.0} and len(set(p)) <= 2]
    assert np.all(red.active[:, corners])
    assert red.active.sum() < 0.8 * ts.values.size
