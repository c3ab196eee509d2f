"""Problem files with a plant matrix (qftopt/mimo/problem_file.py): the format, Example 15, the round trip,
and the bad-input catalogue (each error a ProblemFileError naming table, key and element or plant)."""
from __future__ import annotations

import json

import numpy as np
import pytest

import qftopt as qft
from qftopt.exceptions import ProblemFileError
from qftopt.io import Problem, dumps_problem, load_problem, to_jsonable
from qftopt.mimo.problem_file import MimoProblem

EX15_MATRIX = '''[["a/(s*s+0.03*a*s+10)", "(3+0.5*a)/(s*s+0.03*a*s+10)"],
          ["1/(s*s+0.03*a*s+10)", "8/(s*s+0.03*a*s+10)"]]'''


def mimo_text(*, matrix: str = '[["1/(s+a)", "0.1/(s+1)"], ["0.2/(s+1)", "2/(s+a)"]]', plant_extra: str = "",
              specs: str | None = None, controller: str | None = None, extra: str = "") -> str:
    specs = specs if specs is not None else '[[specs]]\nkind = "sensitivity"\nbound = 2\nelement = [1, 1]\n'
    text = (f"[plant]\nmatrix = {matrix}\nparameters = {{ a = [1, 2] }}\nsampling = {{ method = \"grid\", "
            f"points = 3 }}\n{plant_extra}\n[design]\nfrequencies = [0.1, 1, 10]\n\n{specs}\n")
    if controller is not None:
        text += f"[controller]\n{controller}\n"
    return text + extra


def load_error(text: str) -> ProblemFileError:
    with pytest.raises(ProblemFileError) as exc:
        load_problem(text)
    return exc.value


# ------------------------------------------------------------------------------------------ the format
def test_a_matrix_plant_file_gives_a_mimo_problem_with_its_loops_and_order():
    p = load_problem(mimo_text(controller="loops = [{ zeros = 1, poles = 2 }, { zeros = 0, poles = 1, integrators = 1 }]"
                                          "\norder = [2, 1]"))
    assert isinstance(p, MimoProblem) and p.n == 2
    assert [(t.zeros, t.poles, t.integrators) for t in p.loops] == [(1, 2, 0), (0, 1, 1)]
    assert p.order == (2, 1)
    assert [s.label for s in p.structures] == ["1/2", "0/1+1i"] and p.structures[1].integrators == 1
    assert p.controllers is None          # structures, no given num/den
    assert p.specs[0].element == (1, 1)
    # templates: values[n_omega, n_plants, n, n] equal to the closed form at every sampled a
    ts = p.templates
    a = ts.samples.values[:, 0]
    w = np.array([0.1, 1, 10.0])[:, None]
    s = 1j * w
    np.testing.assert_allclose(ts.values[:, :, 0, 0], 1 / (s + a), rtol=1e-13)
    np.testing.assert_allclose(ts.values[:, :, 0, 1], 0.1 / (s + 1) + 0 * a, rtol=1e-13)
    np.testing.assert_allclose(ts.values[:, :, 1, 0], 0.2 / (s + 1) + 0 * a, rtol=1e-13)
    np.testing.assert_allclose(ts.values[:, :, 1, 1], 2 / (s + a), rtol=1e-13)


def test_example_15_is_bundled_and_reads_as_the_toolbox_problem():
    p = qft.examples.load("qft_toolbox_ex15")
    assert isinstance(p, MimoProblem) and p.source == qft.examples.path("qft_toolbox_ex15")
    assert p.omega.tolist() == [0.01, 0.1, 1, 5, 7.5, 10, 100]
    assert p.plant.nominal == {"a": 6.0} and p.plant.bounds == {"a": (6.0, 8.0)}
    assert [(s.kind, s.element) for s in p.specs] == [("sensitivity", (1, 1)), ("sensitivity", (2, 2))] + [
        ("sensitivity", e) for e in [(1, 1), (2, 2), (1, 2), (2, 1)]]
    band = [0.01, 0.1, 1, 5, 7.5, 10]
    assert p.specs[0].omega is None and p.specs[0].weight(p.omega).tolist() == [1.8] * 7
    np.testing.assert_allclose(p.specs[2].weight(band), 0.01 * np.array(band), rtol=1e-14)   # 0.01 w
    np.testing.assert_allclose(p.specs[4].weight(band), 0.005 * np.array(band), rtol=1e-14)  # 0.005 w
    assert p.specs[2].omega.tolist() == band
    assert [(t.zeros, t.poles, t.integrators) for t in p.loops] == [(4, 4, 1), (4, 4, 1)] and p.order == (1, 2)
    # P = (1/d) [[a, 3 + 0.5 a], [1, 8]], d = s^2 + 0.03 a s + 10 at every sampled plant
    ts = p.templates
    a = ts.samples.values[:, 0]
    assert a.size == 11 and np.isclose(a[ts.nominal_index], 6.0)
    s = 1j * p.omega[:, None]
    d = s ** 2 + 0.03 * a * s + 10
    want = np.stack([np.stack([a / d, (3 + 0.5 * a) / d], -1), np.stack([1 / d, 8 / d], -1)], -2)
    np.testing.assert_allclose(ts.values, want, rtol=1e-12)
    assert "Example 15" in qft.examples.describe("qft_toolbox_ex15")


def test_mimo_problems_round_trip_through_toml_and_json(tmp_path):
    text = mimo_text(controller='loops = [{ num = [2.0, 1.0], den = [1.0, 0.0] }, { zeros = 1, poles = 1 }]\n'
                                'order = [2, 1]',
                     plant_extra='delay = [0, 0.05]\nname = "two tanks"',
                     extra='[prefilter]\nchannels = [{ zeros = 0, poles = 1 }, {}]\n')
    p = load_problem(text)
    assert p.prefilters[1] is None and p.prefilters[0].poles == 1
    assert p.loops[0].tf is not None and p.controllers is None
    doc = p.to_dict()
    again = load_problem(p.to_toml())
    assert isinstance(again, MimoProblem) and again.to_dict() == doc
    assert Problem.from_dict(doc).to_dict() == doc
    assert json.loads(json.dumps(to_jsonable(p), allow_nan=False)) == doc
    np.testing.assert_array_equal(again.templates.values, p.templates.values)
    out = tmp_path / "m.toml"
    out.write_text(dumps_problem(p))
    assert load_problem(out).to_dict() == doc and load_problem(out).source == out
    ex15 = qft.examples.load("qft_toolbox_ex15")
    assert load_problem(ex15.to_toml()).to_dict() == ex15.to_dict()


def test_a_common_delay_multiplies_every_element():
    p = load_problem(mimo_text(plant_extra="delay = 0.1"))
    q = load_problem(mimo_text())
    w = np.array([0.1, 1, 10.0])
    np.testing.assert_allclose(p.templates.values, q.templates.values * np.exp(-0.1j * w)[:, None, None, None],
                               rtol=1e-12)


def test_given_loops_are_the_controllers():
    p = load_problem(mimo_text(controller="loops = [{ num = [2.0, 1.0], den = [1.0, 0.0] }, "
                                          "{ num = [3.0], den = [1.0, 1.0] }]"))
    G = p.controllers
    assert len(G) == 2 and G[0].num[0][0].tolist() == [2.0, 1.0] and G[1].den[0][0].tolist() == [1.0, 1.0]
    assert (p.loops[0].zeros, p.loops[0].poles, p.loops[0].integrators) == (1, 0, 1)


def test_a_1x1_matrix_is_the_siso_problem():
    siso = load_problem('[plant]\nexpression = "k/(s*(s+2))"\nparameters = { k = [1, 4] }\n'
                        '[design]\nfrequencies = [0.5, 2]\n[[specs]]\nkind = "robust_stability"\nbound = 1.3\n')
    mimo = load_problem('[plant]\nmatrix = [["k/(s*(s+2))"]]\nparameters = { k = [1, 4] }\n'
                        '[design]\nfrequencies = [0.5, 2]\n[[specs]]\nkind = "robust_stability"\nbound = 1.3\n')
    assert isinstance(mimo, MimoProblem) and mimo.specs[0].element == (1, 1)     # default on a 1 x 1 matrix
    np.testing.assert_array_equal(mimo.templates.values[:, :, 0, 0], siso.templates.values)
    assert mimo.templates.nominal_index == siso.templates.nominal_index


# ------------------------------------------------------------------------------------------ bad input
def test_a_non_square_matrix_names_the_key():
    err = load_error(mimo_text(matrix='[["1/(s+a)", "1", "2"], ["1", "2/(s+a)", "3"]]'))
    assert (err.table, err.key) == ("plant", "matrix")
    assert "[plant] matrix" in str(err) and "2 x 3 is not square" in str(err)


def test_rows_of_unequal_length_name_the_row():
    err = load_error(mimo_text(matrix='[["1/(s+a)", "1"], ["1"]]'))
    assert (err.table, err.key) == ("plant", "matrix")
    assert "row 2 has 1 element but row 1 has 2" in str(err)


def test_an_element_that_does_not_parse_names_the_element():
    err = load_error(mimo_text(matrix='[["1/(s+a)", "1"], ["1/(s+", "2/(s+a)"]]'))
    assert (err.table, err.key) == ("plant", "matrix[1][0]")
    assert "element (2, 1) '1/(s+'" in str(err) and "does not parse" in str(err)
    err = load_error(mimo_text(matrix='[["1/(s+a)", "b"], ["1", "2/(s+a)"]]'))
    assert err.key == "matrix[0][1]" and "element (1, 2) 'b'" in str(err) and "'b'" in str(err)
    err = load_error(mimo_text(matrix='[["1/(s+a)", 3], ["1", "2/(s+a)"]]'))
    assert err.key == "matrix[0][1]" and "element (1, 2) must be an expression string" in str(err)


def test_expression_and_matrix_together_is_an_error():
    err = load_error(mimo_text(plant_extra='expression = "1/(s+a)"'))
    assert (err.table, err.key) == ("plant", "expression") and "not both" in str(err)


def test_an_element_index_outside_the_matrix_names_the_spec():
    specs = ('[[specs]]\nkind = "sensitivity"\nbound = 2\nelement = [1, 1]\n\n'
             '[[specs]]\nkind = "robust_stability"\nbound = 1.2\nelement = [3, 1]\n')
    err = load_error(mimo_text(specs=specs))
    assert (err.table, err.key) == ("specs[1]", "element")
    assert str(err).startswith("specs[1] (robust_stability): element: [3, 1] is outside the 2 x 2 plant matrix")
    for bad, what in (("[0, 1]", "outside"), ("[1]", "expected [i, j]"), ('"1,1"', "expected [i, j]"),
                      ("[1.0, 2]", "expected [i, j]"), ("[true, 1]", "expected [i, j]")):
        err = load_error(mimo_text(specs=f'[[specs]]\nkind = "sensitivity"\nbound = 2\nelement = {bad}\n'))
        assert (err.table, err.key) == ("specs[0]", "element") and what in str(err), bad


def test_a_spec_without_element_on_a_matrix_is_an_error():
    err = load_error(mimo_text(specs='[[specs]]\nkind = "sensitivity"\nbound = 2\n'))
    assert (err.table, err.key) == ("specs[0]", "element") and "every spec names its closed-loop element" in str(err)


def test_a_spec_element_on_a_siso_plant_names_the_spec():
    text = ('[plant]\nexpression = "1/(s+a)"\nparameters = { a = [1, 2] }\n[design]\nfrequencies = [1]\n'
            '[[specs]]\nkind = "robust_stability"\nbound = 1.2\n'
            '[[specs]]\nkind = "sensitivity"\nbound = 2\nelement = [1, 2]\n')
    err = load_error(text)
    assert (err.table, err.key) == ("specs[1]", "element")
    assert "specs[1] (sensitivity): element: element = [1, 2] is given but the plant is SISO" in str(err)
    plant = qft.UncertainPlant.from_expression("1/(s+a)", {"a": (1, 2)})
    with pytest.raises(ProblemFileError, match=r"spec 1 \(sensitivity\): element \[1, 1\] is given but the plant "
                                               "is SISO"):
        Problem(plant, [1.0], [qft.Sensitivity(2.0, element=(1, 1))])


def test_a_loop_count_that_does_not_match_the_matrix():
    err = load_error(mimo_text(controller="loops = [{ zeros = 1, poles = 2 }]"))
    assert (err.table, err.key) == ("controller", "loops")
    assert "1 loop table for a 2 x 2 plant matrix" in str(err)
    err = load_error(mimo_text(controller="loops = [{ zeros = 1, poles = 2 }, { zeros = 1, poles = 2 }, "
                                          "{ zeros = 1, poles = 2 }]"))
    assert "3 loop tables for a 2 x 2 plant matrix" in str(err)
    err = load_error(mimo_text(controller="order = [1, 2]"))
    assert (err.table, err.key) == ("controller", "loops") and "missing required key 'loops'" in str(err)
    err = load_error(mimo_text(controller='loops = "4/4"'))
    assert err.key == "loops" and "an array of tables" in str(err)


def test_a_bad_loop_table_names_the_loop():
    err = load_error(mimo_text(controller="loops = [{ zeros = 1, poles = 2 }, { zeros = 3, poles = 1 }]"))
    assert (err.table, err.key) == ("controller", "loops[1].zeros")
    assert str(err).startswith("[controller] loops[1] (loop 2, g_2) zeros: 3 zeros with 1 poles")
    err = load_error(mimo_text(controller="loops = [{ zeros = 1, poles = 2, integrator = 1 }, { zeros = 1, poles = 1 }]"))
    assert err.key == "loops[0].integrator" and "loops[0] (loop 1, g_1)" in str(err) and "integrators" in str(err)


def test_siso_controller_keys_on_a_matrix_say_loops():
    err = load_error(mimo_text(controller="zeros = 4\npoles = 4"))
    assert (err.table, err.key) == ("controller", "zeros") and "one controller per loop" in str(err)


def test_an_order_that_is_not_a_permutation():
    for bad in ("[1, 1]", "[1, 3]", "[0, 1]", "[1]", "[1, 2, 3]"):
        err = load_error(mimo_text(controller=f"loops = [{{ zeros = 1, poles = 2 }}, {{ zeros = 1, poles = 2 }}]\n"
                                              f"order = {bad}"))
        assert (err.table, err.key) == ("controller", "order")
        assert f"{bad} is not a permutation of 1..2" in str(err), bad
    err = load_error(mimo_text(controller='loops = [{ zeros = 1, poles = 2 }, { zeros = 1, poles = 2 }]\norder = "12"'))
    assert err.key == "order" and "an array of loop numbers" in str(err)


def test_a_plant_matrix_singular_for_some_plant_of_the_box_names_the_plant():
    p = load_problem(mimo_text(matrix='[["1/(s+1)", "1/(s+1)"], ["1/(s+1)", "a/(s+1)"]]'))   # det = 0 at a = 1
    with pytest.raises(ProblemFileError) as exc:
        p.templates
    err = exc.value
    assert (err.table, err.key) == ("plant", "matrix")
    assert "singular at omega = 0.1 rad/s for plant 0 (a=1)" in str(err)


def test_prefilter_channels_are_checked():
    err = load_error(mimo_text(extra="[prefilter]\nchannels = [{ zeros = 0, poles = 1 }]\n"))
    assert (err.table, err.key) == ("prefilter", "channels") and "1 channel table for a 2 x 2" in str(err)
    err = load_error(mimo_text(extra="[prefilter]\nzeros = 0\npoles = 2\n"))
    assert (err.table, err.key) == ("prefilter", "zeros") and "one prefilter per channel" in str(err)
    err = load_error(mimo_text(extra="[prefilter]\nchannels = [{}, { zeros = 2, poles = 1 }]\n"))
    assert err.key.startswith("channels[1].") and "channels[1] (channel 2, f_2)" in str(err)


def test_what_a_plant_matrix_does_not_support_is_named():
    err = load_error(mimo_text(plant_extra='variable = "z"'))
    assert (err.table, err.key) == ("plant", "variable")
    err = load_error(mimo_text().replace("frequencies = [0.1, 1, 10]", "frequencies = [0.1, 1, 10]\nsample_time = 0.01"))
    assert (err.table, err.key) == ("design", "sample_time") and "not supported" in str(err)
    err = load_error(mimo_text(extra="[reference]\ne_max = 0.1\nt_final = 5\n"))
    assert err.key == "reference" and "SISO" in str(err)
    err = load_error(mimo_text(plant_extra="expresion = 1"))
    assert (err.table, err.key) == ("plant", "expresion") and "valid keys: matrix" in str(err)
