"""Tests of qftopt.io: TOML problem files in, JSON results out."""

from __future__ import annotations

import copy
import dataclasses
import enum
import json
import math
import os
from pathlib import Path

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qftopt as qft
from qftopt.bounds import DEFAULT_PHASES_DEG
from qftopt.exceptions import InputError, ProblemFileError
from qftopt.io import (
    ControllerTable,
    PrefilterTable,
    Problem,
    dumps_problem,
    load_problem,
    to_jsonable,
    write_json,
)

EXAMPLE_FILES = [qft.examples.path(n) for n in qft.examples.names()]
# plant matrices (MimoProblem, with .loops) are tested in tests/test_mimo_io.py
SISO_EXAMPLE_FILES = [p for p in EXAMPLE_FILES if not hasattr(load_problem(p), "loops")]
EX2 = qft.examples.path("benchmark_ex2")
EX2_OMEGA = [0.1, 0.5, 1.0, 15.0, 100.0]
TRACK_OMEGA = [0.1, 0.5, 1.0, 15.0]


def tf_coefs(g):
    return np.asarray(g.num[0][0], float).tolist(), np.asarray(g.den[0][0], float).tolist()


# ---------------------------------------------------------------------------------------
# The examples
# ---------------------------------------------------------------------------------------


def test_there_are_examples():
    names = {f.name for f in EXAMPLE_FILES}
    assert "benchmark_ex2.toml" in names
    assert len(names) >= 3


@pytest.mark.parametrize("path", SISO_EXAMPLE_FILES, ids=lambda p: p.name)
def test_every_example_loads_with_feasible_bounds(path):
    problem = load_problem(path)
    assert problem.source == path
    assert problem.controller is not None
    ts = problem.templates
    assert ts.values.shape[0] == problem.omega.size
    assert ts.n_plants >= 2
    bounds = qft.compute_bounds(problem.templates, problem.specs)  # raises if infeasible
    assert bounds.feasible
    assert problem.compute_bounds().feasible
    # bounds are not trivial: some frequency forbids some magnitude at some phase
    assert any(np.any(np.isfinite(fb.lo_db) | np.isfinite(fb.hi_db)) for fb in bounds.bounds)


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.name)
def test_every_example_round_trips(path, tmp_path):
    problem = load_problem(path)
    doc = problem.to_dict()
    again = load_problem(problem.to_toml())
    assert again.to_dict() == doc
    assert Problem.from_dict(doc).to_dict() == doc
    np.testing.assert_array_equal(again.templates.values, problem.templates.values)
    assert again.templates.nominal_index == problem.templates.nominal_index
    # through a file, by str and by Path
    out = tmp_path / "copy.toml"
    out.write_text(dumps_problem(problem))
    assert load_problem(str(out)).to_dict() == doc
    assert load_problem(out).source == out
    # the document is JSON: to_jsonable of the problem is its document
    assert json.loads(json.dumps(to_jsonable(problem), allow_nan=False)) == doc


# A stable controller of the file's structure inside every bound, found by a global
# search when the examples were written: the examples are designable, not merely
# feasible frequency by frequency.
WITNESSES = {
    "benchmark_ex2.toml": ([9.9794, 10.925], [3.6031e-06, 0.0041263, 1.0]),
    # the files' structures have one more zero-pole pair than these witnesses were found with: the
    # witness is padded with a cancelling pair at -100 (the same transfer function)
    "operating_points.toml": ([2.45882, 247.06832, 118.632], [0.0006, 0.23023, 18.023, 100.0, 0.0]),
    "random_three_param.toml": ([0.23884, 25.29798, 143.47024, 207.224], [4e-05, 0.02485, 4.48222, 240.722, 100.0]),
    "unstable_nmp_delay.toml": ([0.09484, 1.06925, 2.55759], [2e-05, 0.00609, 0.56731, 1.0]),
}


@pytest.mark.parametrize("name", sorted(WITNESSES))
def test_examples_are_designable(name):
    from qftopt.templates import loop_response

    problem = load_problem(qft.examples.path(name))
    num, den = WITNESSES[name]
    c = problem.controller
    assert len(num) - 1 == c.zeros and len(den) - 1 == c.poles + c.integrators
    G = control.tf(num, den)
    L0, phase = loop_response(problem.templates, G, problem.omega)
    assert problem.compute_bounds().contains(problem.omega, phase, 20 * np.log10(np.abs(L0))).all()
    models = problem.templates.models
    for i in range(len(models)):  # every sampled closed loop is stable (Pade for delays)
        pn, pd = np.trim_zeros(models.num[i], "f"), np.trim_zeros(models.den[i], "f")
        if models.delay[i] > 0:
            a, b = control.pade(models.delay[i], 6)
            pn, pd = np.polymul(pn, a), np.polymul(pd, b)
        char = np.polyadd(np.polymul(den, pd), np.polymul(num, pn))
        assert np.roots(char).real.max() < 0


def test_example2_plant_and_templates():
    problem = load_problem(EX2)
    plant = problem.plant
    assert plant.expression == "k*a/(s*(s+a))"
    assert plant.bounds == {"k": (1.0, 10.0), "a": (1.0, 10.0)}
    assert plant.nominal == {"k": 1.0, "a": 1.0}
    assert plant.delay_parameter is None and plant.fixed_delay == 0.0
    assert problem.sampling == {"method": "grid", "points": 10}
    assert problem.omega.tolist() == EX2_OMEGA
    assert problem.phase_step_deg == 1.0
    np.testing.assert_array_equal(problem.phases_deg, DEFAULT_PHASES_DEG)
    assert problem.name == "QFT Toolbox Example 2"

    direct_plant = qft.UncertainPlant.from_expression(
        "k*a/(s*(s+a))", parameters={"k": (1, 10), "a": (1, 10)}, nominal={"k": 1, "a": 1})
    direct = qft.TemplateSet.from_plant(direct_plant, EX2_OMEGA, sampling="grid", points=10)
    ts = problem.templates
    assert ts.values.shape == (5, 100)
    assert ts.nominal_index == direct.nominal_index
    np.testing.assert_array_equal(ts.values, direct.values)
    np.testing.assert_array_equal(ts.phase_deg, direct.phase_deg)
    np.testing.assert_array_equal(ts.parameters, direct.parameters)
    # the nominal P0(j w) = 1 / (j w (j w + 1)) by hand
    w = np.array(EX2_OMEGA)
    np.testing.assert_allclose(ts.nominal, 1.0 / (1j * w * (1j * w + 1.0)), rtol=1e-12)
    assert problem.templates is ts  # cached


def test_example2_specs_against_hand_values():
    problem = load_problem(EX2)
    assert len(problem.specs) == 2
    rs, tr = problem.specs
    assert isinstance(rs, qft.RobustStability) and rs.omega is None
    assert rs.bound.kind == "scalar"
    np.testing.assert_array_equal(rs.weight(EX2_OMEGA), [1.2] * 5)
    assert rs.applies(EX2_OMEGA).all()

    assert isinstance(tr, qft.Tracking)
    assert tr.omega.tolist() == TRACK_OMEGA
    assert tr.applies(EX2_OMEGA).tolist() == [True, True, True, True, False]
    assert tf_coefs(tr.lower) == ([120.0], [1.0, 17.0, 82.0, 120.0])
    assert tf_coefs(tr.upper) == ([0.6584, 19.752], [1.0, 4.0, 19.752])
    lo, hi = tr.tolerances(TRACK_OMEGA)
    # |Tl(jw)| = |120 / ((jw)^3 + 17 (jw)^2 + 82 jw + 120)|, |Tu(jw)| likewise, by hand
    np.testing.assert_allclose(lo, [0.999083, 0.977556, 0.91579, 0.02803], atol=5e-7)
    np.testing.assert_allclose(hi, [1.000307, 1.007675, 1.030724, 0.103272], atol=5e-7)
    np.testing.assert_allclose(tr.delta_db(TRACK_OMEGA), [0.0106, 0.2636, 1.0269, 11.3272],
                               atol=5e-5)

    assert problem.controller == ControllerTable(zeros=1, poles=2)
    assert problem.controller.integrators == 0 and problem.controller.complex_pairs is True
    assert problem.prefilter == PrefilterTable(zeros=0, poles=2)
    assert problem.synthesis == {"backend": "ipopt", "objective": "hf_gain", "seed": 0,
                                 "options": {}}
    assert [s.kind for s in problem.tracking] == ["tracking"]


def test_example2_bounds_equal_bounds_built_in_python():
    problem = load_problem(EX2)
    plant = qft.UncertainPlant.from_expression(
        "k*a/(s*(s+a))", parameters={"k": (1, 10), "a": (1, 10)}, nominal={"k": 1, "a": 1})
    ts = qft.TemplateSet.from_plant(plant, EX2_OMEGA, points=10)
    specs = [qft.RobustStability(1.2),
             qft.Tracking(control.tf([120], [1, 17, 82, 120]),
                          control.tf([0.6584, 19.752], [1, 4, 19.752]), omega=TRACK_OMEGA)]
    expected = qft.compute_bounds(ts, specs)
    got = problem.compute_bounds()
    for a, b in zip(got.bounds, expected.bounds):
        np.testing.assert_array_equal(a.lo_db, b.lo_db)
        np.testing.assert_array_equal(a.hi_db, b.hi_db)


def test_other_examples_exercise_features():
    nmp = load_problem(qft.examples.path("unstable_nmp_delay"))
    assert nmp.plant.delay_parameter == "delay"
    assert nmp.plant.bounds["delay"] == (0.0, 0.02)
    assert nmp.sampling["points"] == {"k": 3, "p": 3, "z": 2, "delay": 3}
    kinds = [s.kind for s in nmp.specs]
    assert kinds == ["robust_stability", "sensitivity", "control_effort"]
    assert nmp.specs[1].bound.kind == "tf"
    assert nmp.specs[2].bound.kind == "array"
    assert nmp.synthesis["backend"] == "convex"
    assert nmp.synthesis["options"] == {"convex": {"max_iter": 200}}
    assert nmp.verify_omega.size == 400
    rnd = load_problem(qft.examples.path("random_three_param"))
    assert rnd.sampling == {"method": "random", "samples": 300, "seed": 7}
    assert rnd.templates.n_plants == 301  # the nominal is added
    assert rnd.phases_deg.size == 181
    ops = load_problem(qft.examples.path("operating_points"))
    assert ops.sampling["method"] == "list" and len(ops.sampling["points"]) == 5
    assert ops.plant.fixed_delay == 0.2
    assert ops.controller.integrators == 1


# ---------------------------------------------------------------------------------------
# Loading details
# ---------------------------------------------------------------------------------------

SMALL = """
[plant]
expression = "k/(s*(s+a))"
parameters = { k = [1, 4], a = [1, 3] }
[design]
frequencies = [0.5, 2]
[[specs]]
kind = "robust_stability"
bound = 1.3
"""


def test_defaults():
    p = load_problem(SMALL)
    assert p.source is None
    assert p.plant.nominal == {"k": 2.5, "a": 2.0}  # midpoints
    assert p.sampling == {"method": "grid", "points": 5}
    assert p.templates.n_plants == 25  # 5 x 5 grid; the midpoint nominal is on it
    assert p.controller is None and p.prefilter is None
    assert p.synthesis == {"backend": "ipopt", "objective": "hf_gain", "seed": 0, "options": {}}
    assert p.phase_step_deg == 1.0 and p.verify_omega is None and not p.reduce_templates
    assert p.name is None and p.description is None


def test_problem_is_frozen_and_from_toml_is_load_problem():
    p = Problem.from_toml(SMALL)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.omega = np.array([1.0])  # type: ignore[misc]
    assert not p.omega.flags.writeable
    assert Problem.from_toml(SMALL).to_dict() == load_problem(SMALL).to_dict()


def test_load_from_bytes_and_mapping():
    p = load_problem(SMALL.encode())
    assert p.omega.tolist() == [0.5, 2.0]
    q = load_problem({"plant": {"expression": "1/(s+1)"}, "design": {"frequencies": [1]},
                      "specs": [{"kind": "sensitivity", "bound": 2}]})
    assert q.templates.n_plants == 1


def test_sampling_variants():
    base = SMALL.replace("[design]", "sampling = SAMPLING\n[design]")
    grid = load_problem(base.replace("SAMPLING", '{ method = "grid", points = { k = 3 } }'))
    assert grid.sampling == {"method": "grid", "points": {"k": 3, "a": 5}}
    assert grid.templates.n_plants == 15  # 3 x 5; the midpoint nominal is on the grid
    edges = load_problem(base.replace("SAMPLING", '{ method = "edges", points = 2 }'))
    assert edges.templates.n_plants == 5  # 4 vertices + the nominal
    rnd = load_problem(base.replace("SAMPLING", '{ method = "random", samples = 10 }'))
    assert rnd.sampling == {"method": "random", "samples": 10, "seed": 0}
    again = load_problem(base.replace("SAMPLING", '{ method = "random", samples = 10 }'))
    np.testing.assert_array_equal(rnd.templates.values, again.templates.values)
    lst = load_problem(base.replace("SAMPLING", '{ method = "list", points = [{ k = 1 }, { k = 4, a = 3 }] }'))
    assert lst.sampling["points"] == [{"k": 1.0}, {"k": 4.0, "a": 3.0}]
    np.testing.assert_array_equal(lst.templates.parameters,
                                  [[2.5, 2.0], [1.0, 2.0], [4.0, 3.0]])


def test_sampling_as_subtable():
    text = SMALL.replace("[design]", '[plant.sampling]\nmethod = "edges"\npoints = 3\n[design]')
    assert load_problem(text).sampling == {"method": "edges", "points": 3}


def test_delay_forms():
    def plant(delay, extra=""):
        text = SMALL.replace('parameters = { k = [1, 4], a = [1, 3] }',
                             f'parameters = {{ k = [1, 4], a = [1, 3]{extra} }}\ndelay = {delay}')
        return load_problem(text).plant

    assert plant("0.1").fixed_delay == 0.1
    p = plant("[0, 0.1]")
    assert p.delay_parameter == "delay" and p.bounds["delay"] == (0.0, 0.1)
    q = plant('"tau"', extra=", tau = [0.01, 0.02]")
    assert q.delay_parameter == "tau"
    np.testing.assert_allclose(
        q.evaluate(1j, {"tau": 0.015}), p.evaluate(1j, {"delay": 0.015}) * 1, rtol=1e-12)


def test_design_options():
    text = SMALL.replace("frequencies = [0.5, 2]", """frequencies = [0.5, 2]
phase_step_deg = 5
name = "demo"
description = "a demo"
verify_frequencies = [0.1, 1, 10]
reduce_templates = true""")
    p = load_problem(text)
    assert p.phases_deg.size == 73 and p.phases_deg[0] == -360.0 and p.phases_deg[-1] == 0.0
    assert p.verify_omega.tolist() == [0.1, 1.0, 10.0]
    assert p.templates.active is not None
    assert (p.name, p.description) == ("demo", "a demo")
    table = text.replace("verify_frequencies = [0.1, 1, 10]",
                         "verify_frequencies = { min = 0.1, max = 100, points = 4 }")
    np.testing.assert_allclose(load_problem(table).verify_omega, [0.1, 1, 10, 100])


def test_spec_frequency_snaps_to_design_frequency():
    text = SMALL + 'frequencies = [2.0000000000001]\n'
    spec = load_problem(text).specs[0]
    assert spec.omega.tolist() == [2.0]


def test_array_bound_without_spec_frequencies_is_over_design_frequencies():
    text = SMALL.replace("bound = 1.3", "bound = [1.2, 1.5]")
    spec = load_problem(text).specs[0]
    assert spec.omega.tolist() == [0.5, 2.0]
    np.testing.assert_array_equal(spec.weight([0.5, 2.0]), [1.2, 1.5])


def test_tf_table_numerator_may_be_a_number():
    text = SMALL.replace("bound = 1.3", "bound = { num = 2, den = [1, 1] }")
    spec = load_problem(text).specs[0]
    assert tf_coefs(spec.bound.value) == ([2.0], [1.0, 1.0])
    np.testing.assert_allclose(spec.weight([1.0]), [2 / math.sqrt(2)])


def test_problem_constructed_in_python_is_validated():
    plant = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
    p = Problem(plant, [1.0, 2.0], [qft.Sensitivity(2.0, omega=[2.0])],
                controller={"zeros": 0, "poles": 1})
    assert p.controller == ControllerTable(0, 1)
    assert p.specs[0].omega.tolist() == [2.0]
    with pytest.raises(ProblemFileError) as exc:
        Problem(plant, [1.0], [qft.Sensitivity(2.0, omega=[3.0])])
    assert exc.value.table == "specs[0]" and "3 rad/s" in str(exc.value)
    with pytest.raises(ProblemFileError) as exc:
        Problem(plant, [1.0], [qft.Sensitivity(2.0)], sampling={"method": "grd"})
    assert exc.value.key == "sampling.method" and exc.value.table == "plant"
    with pytest.raises(ProblemFileError):
        Problem(plant, [1.0], [])


def test_templates_error_is_a_problem_file_error():
    text = SMALL.replace('"k/(s*(s+a))"', '"k/((s*s + 4)*(s+a))"')  # pole at 2 rad/s
    p = load_problem(text)
    with pytest.raises(ProblemFileError) as exc:
        p.templates
    assert exc.value.table == "design" and exc.value.key == "frequencies"


def test_dumps_problem_refuses_callable_plants():
    plant = qft.UncertainPlant(lambda s, k: k / (s + 1), {"k": (1, 2)})
    p = Problem(plant, [1.0], [qft.Sensitivity(2.0)])
    assert p.to_dict()["plant"]["expression"] is None
    with pytest.raises(InputError):
        p.to_toml()


# ---------------------------------------------------------------------------------------
# Broken files
# ---------------------------------------------------------------------------------------

BASE = {
    "plant": {
        "expression": "k*a/(s*(s+a))",
        "parameters": {"k": [1, 10], "a": [1, 10]},
        "nominal": {"k": 1, "a": 1},
        "sampling": {"method": "grid", "points": 3},
    },
    "design": {"frequencies": [0.1, 0.5, 1, 15, 100]},
    "specs": [
        {"kind": "robust_stability", "bound": 1.2},
        {"kind": "tracking", "lower": {"num": [120], "den": [1, 17, 82, 120]},
         "upper": {"num": [0.6584, 19.752], "den": [1, 4, 19.752]},
         "frequencies": [0.1, 0.5, 1, 15]},
    ],
    "controller": {"zeros": 1, "poles": 2},
    "prefilter": {"zeros": 0, "poles": 2},
    "synthesis": {"backend": "ipopt"},
}


def test_base_document_is_valid():
    assert load_problem(dumps_problem(BASE)).templates.n_plants == 9


def _set(*path_value):
    *path, value = path_value

    def mutate(doc):
        node = doc
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = value
    return mutate


def _del(*path):
    def mutate(doc):
        node = doc
        for p in path[:-1]:
            node = node[p]
        del node[path[-1]]
    return mutate


TF_S2_PLUS_1 = {"num": [1, 0, 1], "den": [1, 2, 1]}  # zero on the jw axis at 1 rad/s
CASES = [
    # (id, mutation, key, table, fragments of the message)
    # -- top level
    ("unknown-table", _set("desing", {"frequencies": [1]}), "desing", None,
     ["unknown table [desing]", "did you mean 'design'"]),
    ("unknown-top-key", _set("title", "x"), "title", None, ["unknown top-level key 'title'"]),
    ("missing-plant", _del("plant"), "plant", None, ["missing required table [plant]"]),
    ("missing-design", _del("design"), "design", None, ["missing required table [design]"]),
    ("missing-specs", _del("specs"), "specs", None, ["[[specs]]"]),
    ("specs-not-array", _set("specs", {"kind": "sensitivity", "bound": 2}), "specs", None,
     ["[[specs]]"]),
    ("controller-not-table", _set("controller", 3), "controller", None, ["[controller]"]),
    # -- [plant]
    ("plant-unknown-key", _set("plant", "expresion", "1/s"), "expresion", "plant",
     ["unknown key 'expresion' in table [plant]", "did you mean 'expression'"]),
    ("plant-missing-expression", _del("plant", "expression"), "expression", "plant",
     ["missing required key 'expression' in table [plant]"]),
    ("expression-not-string", _set("plant", "expression", 42), "expression", "plant",
     ["[plant] expression", "expected a string"]),
    ("unsafe-expression", _set("plant", "expression", "__import__('os').system('ls')"),
     "expression", "plant", ["[plant] expression", "not allowed"]),
    ("unsafe-attribute", _set("plant", "expression", "k.__class__"), "expression", "plant",
     ["[plant] expression", "attribute"]),
    ("expression-syntax", _set("plant", "expression", "k*(s+"), "expression", "plant",
     ["[plant] expression", "syntax error"]),
    ("expression-unknown-name", _set("plant", "expression", "k*b/s"), "expression", "plant",
     ["[plant] expression", "'b'"]),
    ("parameter-string", _set("plant", "parameters", "k", "x"), "parameters.k", "plant",
     ["[plant] parameters.k: expected [lo, hi] or a number, got 'x'"]),
    ("parameter-reversed", _set("plant", "parameters", "k", [10, 1]), "parameters.k", "plant",
     ["[plant] parameters.k", "greater than"]),
    ("parameter-three", _set("plant", "parameters", "k", [1, 2, 3]), "parameters.k", "plant",
     ["expected [lo, hi] or a number"]),
    ("parameter-inf", _set("plant", "parameters", "k", [1, math.inf]), "parameters.k", "plant",
     ["finite"]),
    ("parameter-named-s", _set("plant", "parameters", "s", [1, 2]), "parameters.s", "plant",
     ["reserved"]),
    ("parameters-not-table", _set("plant", "parameters", [1, 2]), "parameters", "plant",
     ["[plant] parameters"]),
    ("nominal-unknown", _set("plant", "nominal", "b", 1), "nominal.b", "plant",
     ["[plant] nominal.b", "not a parameter"]),
    ("nominal-outside", _set("plant", "nominal", "k", 20), "nominal.k", "plant",
     ["[plant] nominal.k", "outside the interval [1, 10]"]),
    ("nominal-string", _set("plant", "nominal", "k", "1"), "nominal.k", "plant",
     ["expected a number, got '1'"]),
    ("delay-unknown-parameter", _set("plant", "delay", "tau"), "delay", "plant",
     ["[plant] delay", "'tau' is not a parameter"]),
    ("delay-negative", _set("plant", "delay", -1), "delay", "plant", [">= 0"]),
    ("delay-reversed", _set("plant", "delay", [0.2, 0.1]), "delay", "plant", ["greater than"]),
    ("delay-bool", _set("plant", "delay", True), "delay", "plant", ["[plant] delay"]),
    ("sampling-method", _set("plant", "sampling", "method", "grd"), "sampling.method", "plant",
     ["[plant] sampling.method", "'grd'", "did you mean 'grid'"]),
    ("sampling-unknown-key", _set("plant", "sampling", "pionts", 3), "sampling.pionts",
     "plant", ["unknown key 'sampling.pionts' in table [plant]"]),
    ("sampling-samples-with-grid", _set("plant", "sampling", "samples", 3), "sampling.samples",
     "plant", ["only used by method 'random'"]),
    ("sampling-points-zero", _set("plant", "sampling", "points", 0), "sampling.points",
     "plant", ["integer >= 1"]),
    ("sampling-points-float", _set("plant", "sampling", "points", 2.5), "sampling.points",
     "plant", ["integer"]),
    ("sampling-edges-one", _set("plant", "sampling", {"method": "edges", "points": 1}),
     "sampling.points", "plant", ["integer >= 2"]),
    ("sampling-points-unknown-parameter", _set("plant", "sampling", "points", {"b": 3}),
     "sampling.points.b", "plant", ["'b' is not a parameter"]),
    ("sampling-too-many", _set("plant", "sampling", "points", 1000), "sampling.points",
     "plant", ["1000000 plants"]),
    ("sampling-random-zero", _set("plant", "sampling", {"method": "random", "samples": 0}),
     "sampling.samples", "plant", ["integer >= 1"]),
    ("sampling-random-seed", _set("plant", "sampling", {"method": "random", "seed": -1}),
     "sampling.seed", "plant", ["integer >= 0"]),
    ("sampling-list-missing", _set("plant", "sampling", {"method": "list"}), "sampling.points",
     "plant", ["missing required key 'sampling.points'"]),
    ("sampling-list-outside", _set("plant", "sampling", {"method": "list", "points": [
        {"k": 1}, {"k": 20}]}), "sampling.points[1].k", "plant", ["outside the interval"]),
    ("sampling-list-unknown", _set("plant", "sampling", {"method": "list", "points": [
        {"b": 1}]}), "sampling.points[0].b", "plant", ["not a parameter"]),
    ("sampling-not-table", _set("plant", "sampling", "grid"), "sampling", "plant",
     ["[plant] sampling"]),
    # -- [design]
    ("design-unknown-key", _set("design", "frequncies", [1]), "frequncies", "design",
     ["unknown key 'frequncies' in table [design]", "did you mean 'frequencies'"]),
    ("design-missing-frequencies", _del("design", "frequencies"), "frequencies", "design",
     ["missing required key 'frequencies' in table [design]"]),
    ("frequency-decreasing", _set("design", "frequencies", [0.1, 1, 0.5]), "frequencies[2]",
     "design", ["[design] frequencies[2]", "0.5", "increasing"]),
    ("frequency-negative", _set("design", "frequencies", [-1, 1]), "frequencies[0]", "design",
     ["[design] frequencies[0]", "-1", "positive"]),
    ("frequency-zero", _set("design", "frequencies", [0, 1]), "frequencies[0]", "design",
     ["positive"]),
    ("frequency-string", _set("design", "frequencies", [0.1, "a"]), "frequencies[1]", "design",
     ["'a'"]),
    ("frequencies-empty", _set("design", "frequencies", []), "frequencies", "design",
     ["empty"]),
    ("frequencies-scalar", _set("design", "frequencies", 1), "frequencies", "design",
     ["expected an array"]),
    ("phase-step-not-divisor", _set("design", "phase_step_deg", 0.7), "phase_step_deg",
     "design", ["divide 360"]),
    ("phase-step-negative", _set("design", "phase_step_deg", -1), "phase_step_deg", "design",
     ["positive"]),
    ("reduce-not-bool", _set("design", "reduce_templates", "yes"), "reduce_templates",
     "design", ["true or false"]),
    ("verify-reversed", _set("design", "verify_frequencies", {"min": 10, "max": 1,
                                                              "points": 5}),
     "verify_frequencies.max", "design", ["greater than min"]),
    ("verify-unknown", _set("design", "verify_frequencies", {"min": 1, "max": 10, "n": 5}),
     "verify_frequencies.n", "design", ["unknown key 'verify_frequencies.n'"]),
    # -- [[specs]]
    ("spec-unknown-key", _set("specs", 0, "bund", 1.2), "bund", "specs[0]",
     ["specs[0] (robust_stability): unknown key 'bund'", "did you mean 'bound'"]),
    ("tracking-unknown-key", lambda d: d["specs"][1].update(uper=d["specs"][1].pop("upper")),
     "uper", "specs[1]", ["specs[1] (tracking): unknown key 'uper'"]),
    ("spec-missing-kind", _del("specs", 0, "kind"), "kind", "specs[0]",
     ["specs[0]: missing required key 'kind'"]),
    ("spec-unknown-kind", _set("specs", 0, "kind", "robust_stabilty"), "kind", "specs[0]",
     ["specs[0]", "'robust_stabilty'", "did you mean 'robust_stability'"]),
    ("spec-kind-number", _set("specs", 0, "kind", 3), "kind", "specs[0]", ["unknown spec kind"]),
    ("spec-missing-bound", _del("specs", 0, "bound"), "bound", "specs[0]",
     ["specs[0] (robust_stability): missing required key 'bound'"]),
    ("bound-zero", _set("specs", 0, "bound", 0), "bound", "specs[0]",
     ["specs[0] (robust_stability): bound", "positive"]),
    ("bound-negative", _set("specs", 0, "bound", -1.2), "bound", "specs[0]", ["positive"]),
    ("bound-string", _set("specs", 0, "bound", "big"), "bound", "specs[0]", ["'big'"]),
    ("bound-array-length", _set("specs", 0, "bound", [1.2, 1.2, 1.2]), "bound", "specs[0]",
     ["3 values, expected 5", "[design] frequency"]),
    ("bound-array-length-spec", lambda d: d["specs"][0].update(bound=[1.2, 1.3],
                                                               frequencies=[0.1, 0.5, 1]),
     "bound", "specs[0]", ["2 values, expected 3", "spec's frequencies"]),
    ("bound-array-entry", _set("specs", 0, "bound", [1.2, 0, 1.2, 1.2, 1.2]), "bound[1]",
     "specs[0]", ["bound[1]", "positive"]),
    ("bound-tf-unknown", _set("specs", 0, "bound", {"num": [1], "dne": [1, 1]}), "bound.dne",
     "specs[0]", ["unknown key 'bound.dne'", "did you mean 'den'"]),
    ("bound-tf-missing-den", _set("specs", 0, "bound", {"num": [1]}), "bound.den", "specs[0]",
     ["missing required key 'bound.den'"]),
    ("bound-tf-zero-num", _set("specs", 0, "bound", {"num": [0], "den": [1, 1]}), "bound.num",
     "specs[0]", ["zero"]),
    ("bound-tf-coefficient", _set("specs", 0, "bound", {"num": ["a"], "den": [1, 1]}),
     "bound.num[0]", "specs[0]", ["expected a number"]),
    ("bound-tf-zero-on-axis", _set("specs", 0, "bound", TF_S2_PLUS_1), "bound", "specs[0]",
     ["specs[0] (robust_stability): bound: transfer-function weight is zero or infinite",
      "omega=1"]),
    ("tracking-missing-upper", _del("specs", 1, "upper"), "upper", "specs[1]",
     ["specs[1] (tracking): missing required key 'upper'"]),
    ("tracking-crossed", lambda d: d["specs"][1].update(lower=d["specs"][1]["upper"],
                                                        upper=d["specs"][1]["lower"]),
     "upper", "specs[1]", ["specs[1] (tracking): upper: upper tolerance is below the lower"]),
    ("tracking-array-length", _set("specs", 1, "lower", [0.9, 0.9]), "lower", "specs[1]",
     ["2 values, expected 4"]),
    ("spec-frequency-not-design", _set("specs", 1, "frequencies", [0.1, 2]), "frequencies[1]",
     "specs[1]", ["specs[1] (tracking): frequencies[1]", "2 rad/s",
                  "not one of the [design] frequencies"]),
    ("spec-frequency-decreasing", _set("specs", 1, "frequencies", [1, 0.5]), "frequencies[1]",
     "specs[1]", ["increasing"]),
    ("spec-not-table", _set("specs", [1, 2]), "specs[0]", None, ["specs[0]: expected a table"]),
    # -- [controller], [prefilter], [synthesis]
    ("controller-unknown-key", _set("controller", "zeroes", 1), "zeroes", "controller",
     ["unknown key 'zeroes' in table [controller]", "did you mean 'zeros'"]),
    ("controller-missing-poles", _del("controller", "poles"), "poles", "controller",
     ["missing required key 'poles' in table [controller]"]),
    ("controller-negative", _set("controller", "zeros", -1), "zeros", "controller",
     ["[controller] zeros", "integer >= 0"]),
    ("controller-float", _set("controller", "poles", 1.5), "poles", "controller", ["integer"]),
    ("controller-bool-integrators", _set("controller", "integrators", True), "integrators",
     "controller", ["integer", "got true"]),
    ("controller-complex-pairs", _set("controller", "complex_pairs", 1), "complex_pairs",
     "controller", ["true or false"]),
    ("controller-improper", _set("controller", {"zeros": 3, "poles": 1}), "zeros", "controller",
     ["improper"]),
    ("prefilter-unknown-key", _set("prefilter", "integrators", 1), "integrators", "prefilter",
     ["unknown key 'integrators' in table [prefilter]"]),
    ("prefilter-improper", _set("prefilter", {"zeros": 2, "poles": 1}), "zeros", "prefilter",
     ["improper"]),
    ("synthesis-backend", _set("synthesis", "backend", "gurobi"), "backend", "synthesis",
     ["[synthesis] backend", "'gurobi'", "ipopt, convex"]),
    ("synthesis-objective", _set("synthesis", "objective", "fast"), "objective", "synthesis",
     ["hf_gain, crossover, noise"]),
    ("synthesis-seed", _set("synthesis", "seed", -1), "seed", "synthesis", ["integer >= 0"]),
    ("synthesis-unknown-key", _set("synthesis", "solver", "x"), "solver", "synthesis",
     ["unknown key 'solver' in table [synthesis]"]),
    ("synthesis-options", _set("synthesis", "options", 3), "options", "synthesis",
     ["[synthesis] options"]),
]


@pytest.mark.parametrize("mutate, key, table, fragments", [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_broken_file(mutate, key, table, fragments):
    doc = copy.deepcopy(BASE)
    mutate(doc)
    text = dumps_problem(doc)
    with pytest.raises(ProblemFileError) as exc:
        load_problem(text)
    err = exc.value
    message = str(err)
    for fragment in fragments:
        assert fragment in message, message
    assert err.key == key, message
    assert err.table == table, message
    assert isinstance(err, ValueError)
    first = message.splitlines()[0]   # one line first (the CLI's error line), details after
    assert len(first) < 200 and first.strip(), message


def test_missing_nominal_key_is_accepted_with_midpoint():
    doc = copy.deepcopy(BASE)
    del doc["plant"]["nominal"]["a"]
    assert load_problem(dumps_problem(doc)).plant.nominal == {"k": 1.0, "a": 5.5}


def test_unsafe_expression_carries_the_token():
    doc = copy.deepcopy(BASE)
    doc["plant"]["expression"] = "os.system('ls')"
    with pytest.raises(ProblemFileError) as exc:
        load_problem(dumps_problem(doc))
    assert exc.value.token == "os.system"


@pytest.mark.parametrize("text, line, table, key", [
    ('[plant]\nexpression = "1/s"\n[design]\nfrequencies = [0.1, 0.5,, 1]\n', 4, "design",
     "frequencies"),
    ('[plant]\nexpression = 1/s\n', 2, "plant", "expression"),
    ('[plant]\nexpression = "1/s"\n[[specs]]\nkind = "sensitivity"\n[[specs]]\nkind = }\n', 6,
     "specs[1]", "kind"),
    ('[plant\nexpression = "1/s"\n', 1, None, None),
])
def test_toml_syntax_error(text, line, table, key):
    with pytest.raises(ProblemFileError) as exc:
        load_problem(text)
    err = exc.value
    assert str(err).startswith("TOML syntax error at line ")
    assert f"line {line}, column" in str(err)
    assert err.line == line and isinstance(err.column, int)
    assert err.table == table and err.key == key


def test_toml_duplicate_key():
    with pytest.raises(ProblemFileError, match="TOML syntax error"):
        load_problem('[plant]\nexpression = "1/s"\nexpression = "2/s"\n')


def test_unreadable_inputs(tmp_path):
    with pytest.raises(ProblemFileError, match="cannot read problem file") as exc:
        load_problem(tmp_path / "nope.toml")
    assert exc.value.source == tmp_path / "nope.toml"
    with pytest.raises(ProblemFileError, match="cannot read problem file"):
        load_problem(str(tmp_path / "nope.toml"))
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b'[plant]\nexpression = "\xff"\n')
    with pytest.raises(ProblemFileError, match="UTF-8"):
        load_problem(bad)
    with pytest.raises(ProblemFileError):
        load_problem(42)  # type: ignore[arg-type]


def test_error_in_file_records_source(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(SMALL.replace("frequencies", "frequncies"))
    with pytest.raises(ProblemFileError) as exc:
        load_problem(path)
    assert exc.value.source == path
    assert exc.value.key == "frequncies" and exc.value.table == "design"


# ---------------------------------------------------------------------------------------
# JSON
# ---------------------------------------------------------------------------------------


class Color(enum.Enum):
    RED = "red"


@dataclasses.dataclass
class Point:
    x: float
    z: complex


class HasToDict:
    def to_dict(self):
        return {"value": np.float64(np.inf)}


def test_to_jsonable_floats():
    assert to_jsonable(math.inf) == "inf"
    assert to_jsonable(-math.inf) == "-inf"
    assert to_jsonable(math.nan) is None
    assert to_jsonable(np.float32(-np.inf)) == "-inf"
    assert to_jsonable(np.float64(1.5)) == 1.5
    assert to_jsonable(np.int64(3)) == 3 and type(to_jsonable(np.int64(3))) is int
    assert to_jsonable(np.bool_(True)) is True
    assert to_jsonable(np.array([1.0, np.inf, -np.inf, np.nan])) == [1.0, "inf", "-inf", None]
    assert to_jsonable(np.array(2.0)) == 2.0
    assert to_jsonable(np.arange(4).reshape(2, 2)) == [[0, 1], [2, 3]]


def test_to_jsonable_complex():
    assert to_jsonable(1 - 2j) == {"re": 1.0, "im": -2.0}
    assert to_jsonable(np.complex128(complex(np.inf, np.nan))) == {"re": "inf", "im": None}
    assert to_jsonable(np.array([[1j]])) == [[{"re": 0.0, "im": 1.0}]]


def test_to_jsonable_transfer_function():
    g = control.tf([2, 1], [1, 3, 0])
    assert to_jsonable(g) == {"num": [2.0, 1.0], "den": [1.0, 3.0, 0.0]}
    assert to_jsonable({"G": g})["G"]["den"] == [1.0, 3.0, 0.0]
    ss = control.ss([[-1.0]], [[1.0]], [[2.0]], [[0.0]])
    np.testing.assert_allclose(to_jsonable(ss)["num"], [2.0], atol=1e-12)


def test_to_jsonable_containers_and_objects(tmp_path):
    obj = {
        "point": Point(np.inf, 1j),
        "has": HasToDict(),
        "color": Color.RED,
        "path": tmp_path,
        "tuple": (1, 2),
        "set": {3, 1, 2},
        1: "int key",
    }
    out = to_jsonable(obj)
    assert out["point"] == {"x": "inf", "z": {"re": 0.0, "im": 1.0}}
    assert out["has"] == {"value": "inf"}
    assert out["color"] == "red"
    assert out["path"] == str(tmp_path)
    assert out["tuple"] == [1, 2] and out["set"] == [1, 2, 3]
    assert out["1"] == "int key"
    json.dumps(out, allow_nan=False)


def test_to_jsonable_specs_templates_and_bounds():
    p = load_problem(SMALL)
    out = json.loads(json.dumps(to_jsonable({"specs": p.specs, "templates": p.templates,
                                             "bounds": p.compute_bounds()}), allow_nan=False))
    assert out["specs"][0]["kind"] == "robust_stability"
    assert len(out["templates"]["omega"]) == 2
    assert "inf" in json.dumps(out["bounds"])


def test_to_jsonable_rejects_unknown_types_and_cycles():
    with pytest.raises(TypeError, match=r"object.*at \$\.a\[0\]"):
        to_jsonable({"a": [object()]})
    loop: list = []
    loop.append(loop)
    with pytest.raises(TypeError, match="circular"):
        to_jsonable(loop)


@settings(max_examples=60, deadline=None)
@given(st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.complex_numbers()
    | st.text(max_size=5),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.text(max_size=4), children, max_size=4),
    max_leaves=20))
def test_to_jsonable_always_gives_strict_json(value):
    text = json.dumps(to_jsonable(value), allow_nan=False)
    json.loads(text)


def test_write_json(tmp_path):
    target = tmp_path / "sub" / "result.json"
    obj = {"b": np.array([1.0, np.nan]), "a": -np.inf, "z": 2 + 0j, "G": control.tf([1], [1, 1])}
    assert write_json(target, obj, sort_keys=True) == target
    text = target.read_text()
    data = json.loads(text)
    assert data == {"a": "-inf", "b": [1.0, None], "z": {"re": 2.0, "im": 0.0},
                    "G": {"num": [1.0], "den": [1.0, 1.0]}}
    assert list(data) == ["G", "a", "b", "z"]  # sorted
    assert text.endswith("\n") and "\n  " in text  # pretty
    assert sorted(os.listdir(target.parent)) == ["result.json"]  # no temp file left
    assert target.stat().st_mode & 0o777 == 0o644


def test_write_json_replaces_atomically(tmp_path):
    target = tmp_path / "r.json"
    target.write_text('{"old": true}\n')
    os.chmod(target, 0o600)
    write_json(target, {"new": 1}, indent=None)
    assert json.loads(target.read_text()) == {"new": 1}
    assert target.stat().st_mode & 0o777 == 0o600  # an existing file keeps its mode
    with pytest.raises(TypeError):
        write_json(target, {"bad": object()})
    assert json.loads(target.read_text()) == {"new": 1}  # untouched on failure
    assert os.listdir(tmp_path) == ["r.json"]


def test_write_json_stdout(capsys):
    assert write_json("-", {"x": math.inf}) is None
    assert json.loads(capsys.readouterr().out) == {"x": "inf"}
