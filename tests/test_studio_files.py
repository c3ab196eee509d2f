"""Studio files: a saved problem file and design JSON re-verify identically through `qftopt verify`.

Also the problem-file keys `[controller] num/den` and `[prefilter] num/den`, `qftopt verify --design`,
the python-control snippet and loading a design back.
"""
from __future__ import annotations

import json

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.cli import main
from qftopt.design_file import read_design
from qftopt.exceptions import InputError, ProblemFileError
from qftopt.studio.files import (design_json, load_design, problem_with_design, python_snippet, save_design,
                                 tf_coefficients)

EX2 = qft.examples.path("benchmark_ex2")
# the verified 1/2 design and 0/2 prefilter of `qftopt design benchmark_ex2` (docs/cli.md)
G_OK = control.tf([2770224.3284581583, 10523726.912535653], [1.0, 1193.7122915660416, 704320.1774318471])
F_OK = control.tf([26.29357711429719], [1.0, 10.973424297811354, 26.29357711429344])
G_BAD = control.tf([6.0, 30.0], [0.00333, 1.0])      # violates robust stability above 300 rad/s


@pytest.fixture(scope="module")
def problem():
    return qft.load_problem(EX2)


def _cli_verify(args, tmp_path, name):
    out = tmp_path / f"{name}.json"
    rc = main(["verify", *args, "--json", str(out)])
    return rc, json.loads(out.read_text())


def _same_verification(doc_v, cli_v):
    assert cli_v["worst_margin_db"] == pytest.approx(doc_v["worst_margin_db"], abs=1e-9)
    assert cli_v["feasible"] == doc_v["feasible"] and cli_v["stable"] == doc_v["stable"]
    for a, b in zip(doc_v["specs"], cli_v["specs"], strict=True):
        assert a["kind"] == b["kind"]
        assert b["worst_margin_db"] == pytest.approx(a["worst_margin_db"], abs=1e-9)
        assert b["at_omega"] == pytest.approx(a["at_omega"], rel=1e-12)


def test_saved_design_reverifies_identically_from_the_cli(problem, tmp_path, capsys):
    doc = design_json(problem, G_OK, F_OK)
    assert doc["status"] == "verified" and doc["success"] is True and doc["backend"] == "studio"
    assert doc["prefilter"]["success"] is True and doc["prefilter"]["num"] == tf_coefficients(F_OK)[0]
    toml = save_design(tmp_path / "saved.toml", problem, G_OK, F_OK)
    rc, v_toml = _cli_verify([str(toml)], tmp_path, "v_toml")
    assert rc == 0
    assert "verifying the controller and prefilter of [controller] num/den" in capsys.readouterr().out
    _same_verification(doc["verification"], v_toml)
    js = save_design(tmp_path / "design.json", problem, G_OK, F_OK)
    rc, v_json = _cli_verify([str(EX2), "--design", str(js)], tmp_path, "v_json")
    assert rc == 0
    _same_verification(doc["verification"], v_json)
    # and the explicit coefficients give the same verification too
    (gn, gd), (fn, fd) = tf_coefficients(G_OK), tf_coefficients(F_OK)
    rc, v_flags = _cli_verify([str(EX2), "--num", " ".join(map(repr, gn)), "--den", " ".join(map(repr, gd)),
                               "--fnum", " ".join(map(repr, fn)), "--fden", " ".join(map(repr, fd))], tmp_path, "v")
    assert rc == 0
    _same_verification(doc["verification"], v_flags)


def test_a_failing_design_is_saved_as_qftopt_design_writes_a_failure(problem, tmp_path):
    doc = design_json(problem, G_BAD)
    assert doc["status"] == "verification_failed" and doc["controller"] is None
    cand = doc["best_infeasible_candidate"]
    assert cand["num"] == [6.0, 30.0] and cand["worst_violation"]["spec"] == "robust_stability"
    js = tmp_path / "bad.json"
    js.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="the design failed"):
        read_design(js)
    rc, v_json = _cli_verify([str(EX2), "--design", str(js)], tmp_path, "vj")
    assert rc == 1
    _same_verification(doc["verification"], v_json)
    toml = save_design(tmp_path / "bad.toml", problem, G_BAD)
    rc, v_toml = _cli_verify([str(toml)], tmp_path, "vt")
    assert rc == 1
    _same_verification(doc["verification"], v_toml)


def _keys(d):
    return set(d) if isinstance(d, dict) else set()


@pytest.mark.slow
def test_design_json_has_the_form_of_qftopt_design_json(problem, tmp_path):
    real_path = tmp_path / "real.json"
    assert main(["design", str(EX2), "--json", str(real_path)]) == 0
    real = json.loads(real_path.read_text())
    ours = design_json(problem, G_OK, F_OK)
    assert _keys(ours) == _keys(real)
    for key in ("controller", "verification", "prefilter", "structure"):
        assert _keys(ours[key]) == _keys(real[key]), key
    assert _keys(ours["verification"]["specs"][0]) == _keys(real["verification"]["specs"][0])
    assert _keys(ours["prefilter"]["verification"]) == _keys(real["prefilter"]["verification"])
    assert {"total_s", "verify_s"} <= _keys(ours["timings"]) & _keys(real["timings"])
    # the real document is read back by read_design and re-verifies through --design
    saved = read_design(real_path)
    assert saved.success and saved.prefilter is not None
    assert main(["verify", str(EX2), "--design", str(real_path)]) == 0


def test_design_json_form_without_running_a_synthesis(problem):
    """The keys `qftopt design --json` writes (the DESIGN.md list and SynthesisResult.to_dict) are all there."""
    ours = design_json(problem, G_OK, F_OK)
    for key in ("status", "success", "backend", "controller", "hf_gain", "hf_gain_db", "crossover", "prefilter",
                "verification", "timings", "time_limit_reached", "structure", "warnings", "message"):
        assert key in ours
    assert {"num", "den", "zeros", "poles", "gain"} <= _keys(ours["controller"])
    assert {"feasible", "stable", "worst_margin_db", "specs"} <= _keys(ours["verification"])
    assert ours["hf_gain"] == pytest.approx(2770224.3284581583, rel=1e-12)
    assert ours["structure"]["zeros"] == 1 and ours["structure"]["poles"] == 2
    assert ours["crossover"] == pytest.approx(4.882, rel=1e-3)


def test_problem_file_round_trip_and_load_design(problem, tmp_path):
    text = problem_with_design(problem, G_OK, F_OK)
    back = qft.load_problem(text)
    assert back.plant.expression == problem.plant.expression
    np.testing.assert_array_equal(back.omega, problem.omega)
    assert [s.kind for s in back.specs] == [s.kind for s in problem.specs]
    assert (back.controller.zeros, back.controller.poles, back.controller.integrators) == (1, 2, 0)
    assert back.prefilter.objective == problem.prefilter.objective
    np.testing.assert_array_equal(back.templates.values, problem.templates.values)
    path = tmp_path / "d.toml"
    path.write_text(text)
    p2, G, F = load_design(path)
    assert tf_coefficients(G) == tf_coefficients(G_OK) and tf_coefficients(F) == tf_coefficients(F_OK)
    js = save_design(tmp_path / "d.json", problem, G_OK, F_OK)
    p3, G3, F3 = load_design(js, problem)
    assert p3 is problem and tf_coefficients(G3) == tf_coefficients(G_OK) and tf_coefficients(F3) == tf_coefficients(F_OK)
    # a plain problem file has no design in it; without a prefilter the [prefilter] structure stays
    assert load_design(EX2)[1:] == (None, None)
    no_f = qft.load_problem(problem_with_design(problem, G_OK))
    assert no_f.prefilter.tf is None and (no_f.prefilter.zeros, no_f.prefilter.poles) == (0, 2)


def test_python_snippet_rebuilds_both_exactly():
    ns: dict = {}
    exec(python_snippet(G_OK, F_OK), ns)
    assert tf_coefficients(ns["G"]) == tf_coefficients(G_OK) and tf_coefficients(ns["F"]) == tf_coefficients(F_OK)
    ns = {}
    exec(python_snippet(control.tf([1.0], [1.0, 0.0])), ns)
    assert ns["F"] is None and tf_coefficients(ns["G"]) == ([1.0], [1.0, 0.0])


def test_save_design_refuses_unknown_suffix_and_discrete(problem, tmp_path):
    with pytest.raises(InputError, match="suffix"):
        save_design(tmp_path / "x.txt", problem, G_OK)
    assert not (tmp_path / "x.txt").exists()
    with pytest.raises(InputError, match="continuous-time"):
        problem_with_design(problem, control.tf([1.0], [1.0, 0.5], 0.1))


# ----------------------------------------------------------------------------- io keys and CLI options
BASE = EX2.read_text().split("[controller]")[0]


@pytest.mark.parametrize("table, key, message", [
    ("[controller]\nnum = [1, 2]\n", "den", "missing"),
    ("[controller]\nnum = [1, 2, 3]\nden = [1, 1]\n", "num", "improper"),
    ("[controller]\nnum = [0, 0]\nden = [1, 1]\n", "num", "all zero"),
    ("[controller]\nnum = [1, \"a\"]\nden = [1, 1]\n", "num[1]", "expected a number"),
    ("[prefilter]\nnum = [1]\nden = [0.0]\n", "den", "all zero"),
    ("[prefilter]\nden = [1, 1]\n", "num", "missing"),
])
def test_given_controller_keys_are_validated(table, key, message):
    with pytest.raises(ProblemFileError) as err:
        qft.load_problem(BASE + table)
    assert err.value.key == key and message in str(err.value)


def test_given_controller_with_a_structure_keeps_the_structure():
    p = qft.load_problem(BASE + "[controller]\nzeros = 2\npoles = 3\nnum = [6, 30]\nden = [0.00333, 1, 0]\n")
    assert (p.controller.zeros, p.controller.poles, p.controller.integrators) == (2, 3, 0)
    assert p.controller.tf.den[0][0].tolist() == [0.00333, 1.0, 0.0]
    p = qft.load_problem(BASE + "[controller]\nnum = [6, 30]\nden = [0.00333, 1, 0]\n")
    assert (p.controller.zeros, p.controller.poles, p.controller.integrators) == (1, 1, 1)
    assert qft.load_problem(p.to_toml()).controller == p.controller


def test_verify_option_errors_are_one_line(tmp_path, capsys):
    assert main(["verify", str(EX2)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no controller to verify" in err[0]
    js = tmp_path / "d.json"
    js.write_text(json.dumps({"controller": {"num": [1.0], "den": [1.0, 1.0]}, "prefilter": None}))
    assert main(["verify", str(EX2), "--design", str(js), "--num", "1", "--den", "1 1"]) == 2
    assert "give one of them" in capsys.readouterr().err
    assert main(["verify", str(EX2), "--num", "1"]) == 2
    assert "--num and --den go together" in capsys.readouterr().err
    js.write_text("[1, 2]")
    assert main(["verify", str(EX2), "--design", str(js)]) == 2
    assert "expected a JSON object" in capsys.readouterr().err


@pytest.mark.parametrize("name", [n for n in qft.examples.names() if not hasattr(qft.examples.load(n), "loops")])   # SISO
def test_every_bundled_problem_is_written_back_unchanged(name):
    """Delays, operating-point lists, random sampling, verify_frequencies: the saved file is the same problem."""
    p = qft.examples.load(name)
    q = qft.load_problem(problem_with_design(p, G_BAD, F_OK))
    a, b = p.to_dict(), q.to_dict()
    assert b["controller"]["num"] == [6.0, 30.0] and b["prefilter"]["den"] == tf_coefficients(F_OK)[1]
    for d in (a, b):
        d.pop("controller", None)
        d.pop("prefilter", None)
    assert a == b
    np.testing.assert_array_equal(q.templates.values, p.templates.values)
