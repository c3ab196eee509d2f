"""The command line on plant matrices: the bad-input catalogue (exit 2, one message naming the element, the
plant, the key), qftopt design / verify wiring and the design JSON round trip (controller.loops)."""
from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.cli import main
from qftopt.mimo import design_file as mdf

GOOD_MATRIX = '[["k/(s+1)", "0.1/(s+1)"], ["0.2/(s+2)", "2/(s+2)"]]'
GOOD_SPECS = ('[[specs]]\nkind = "sensitivity"\nbound = 2\nelement = [1, 1]\n\n'
              '[[specs]]\nkind = "sensitivity"\nbound = 2\nelement = [2, 2]\n')
GOOD_LOOPS = "loops = [{ zeros = 0, poles = 1, integrators = 1 }, { zeros = 0, poles = 1, integrators = 1 }]"


def problem_text(*, matrix: str = GOOD_MATRIX, specs: str = GOOD_SPECS, controller: str | None = GOOD_LOOPS,
                 plant_extra: str = "") -> str:
    text = (f"[plant]\nmatrix = {matrix}\nparameters = {{ k = [1, 2] }}\nsampling = {{ method = \"grid\", "
            f"points = 3 }}\n{plant_extra}\n[design]\nfrequencies = [0.1, 1, 10]\n\n{specs}\n")
    if controller is not None:
        text += f"[controller]\n{controller}\n"
    return text


def write(tmp_path: Path, text: str, name: str = "p.toml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def run_error(argv: list[str], capsys) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert err.startswith("qftopt: error:"), err
    return err


# ------------------------------------------------------------------------------------------ the catalogue
CATALOGUE = [
    # (what, file text, words the message must hold)
    ("non-square matrix", problem_text(matrix='[["1/(s+k)", "1", "1"], ["1", "1/(s+2)", "1"]]'),
     ["[plant] matrix", "2 x 3 is not square"]),
    ("rows of unequal length", problem_text(matrix='[["1/(s+k)", "1"], ["1"]]'),
     ["[plant] matrix", "row 2 has 1 element but row 1 has 2"]),
    ("element outside the matrix", problem_text(specs=GOOD_SPECS + '\n[[specs]]\nkind = "sensitivity"\n'
                                                'bound = 0.1\nelement = [1, 3]\n'),
     ["specs[2] (sensitivity): element", "[1, 3] is outside the 2 x 2 plant matrix"]),
    ("element expression that does not parse", problem_text(matrix='[["1/(s+k)", "1"], ["1", "2/(s+"]]'),
     ["[plant] matrix[1][1]", "element (2, 2) '2/(s+'", "does not parse"]),
    ("loop count", problem_text(controller="loops = [{ zeros = 0, poles = 1 }]"),
     ["[controller] loops", "1 loop table for a 2 x 2 plant matrix"]),
    ("order not a permutation", problem_text(controller=GOOD_LOOPS + "\norder = [2, 2]"),
     ["[controller] order", "[2, 2] is not a permutation of 1..2"]),
    ("spec without element", problem_text(specs='[[specs]]\nkind = "sensitivity"\nbound = 2\n'),
     ["specs[0] (sensitivity): element", "every spec names its closed-loop element"]),
]


@pytest.mark.parametrize("command", ["bounds", "design", "verify"])
@pytest.mark.parametrize("what,text,words", CATALOGUE, ids=[c[0] for c in CATALOGUE])
def test_bad_mimo_input_exits_2_naming_the_element_or_key(what, text, words, command, tmp_path, capsys):
    err = run_error([command, write(tmp_path, text)], capsys)
    for w in words:
        assert w in err, (what, w, err)


@pytest.mark.parametrize("command", ["bounds", "design", "verify"])
def test_a_spec_element_on_a_siso_plant_exits_2_naming_the_spec(command, tmp_path, capsys):
    text = ('[plant]\nexpression = "k/(s+1)"\nparameters = { k = [1, 2] }\n[design]\nfrequencies = [1]\n'
            '[[specs]]\nkind = "sensitivity"\nbound = 2\nelement = [2, 1]\n[controller]\nzeros = 0\npoles = 1\n')
    err = run_error([command, write(tmp_path, text)], capsys)
    assert "specs[0] (sensitivity): element: element = [2, 1] is given but the plant is SISO" in err


@pytest.mark.parametrize("command", ["bounds", "design", "verify"])
def test_a_plant_matrix_singular_for_some_plant_exits_2_naming_the_plant(command, tmp_path, capsys):
    # det P = (k - 1)/(s+1)^2 = 0 at k = 1, a corner of the box
    text = problem_text(matrix='[["1/(s+1)", "1/(s+1)"], ["1/(s+1)", "k/(s+1)"]]',
                        controller='loops = [{ num = [1.0], den = [1.0, 0.0] }, { num = [1.0], den = [1.0, 0.0] }]')
    err = run_error([command, write(tmp_path, text)], capsys)
    assert "[plant] matrix" in err and "singular at omega = 0.1 rad/s for plant 0 (k=1)" in err


def test_bounds_and_sweep_on_a_plant_matrix_say_why_not(tmp_path, capsys):
    path = write(tmp_path, problem_text())
    err = run_error(["bounds", path], capsys)
    assert "bounds of a 2 x 2 plant matrix" in err and "sequential loop closing" in err
    err = run_error(["sweep", path, "--orders", "0/1"], capsys)
    assert "sweep of a 2 x 2 plant matrix" in err


def test_verify_needs_controllers_for_every_loop(tmp_path, capsys):
    err = run_error(["verify", write(tmp_path, problem_text())], capsys)
    assert "no controllers to verify" in err
    err = run_error(["verify", write(tmp_path, problem_text()), "--num", "1", "--den", "1 0"], capsys)
    assert "--num/--den" in err and "2 x 2 plant matrix takes --design" in err


# ------------------------------------------------------------------------------------------ design documents
def mimo_doc(loops: list) -> dict:
    return {"mimo": True, "n": len(loops), "success": True, "status": "success",
            "controller": {"loops": loops}, "prefilter": None, "hf_gain": [1.0] * len(loops)}


def test_design_documents_that_do_not_fit_the_problem_exit_2(tmp_path, capsys):
    path = write(tmp_path, problem_text())
    g = {"num": [1.0], "den": [1.0, 0.0]}
    cases = [
        (mimo_doc([g, g, g]), "3 loops in controller.loops but the problem's plant matrix is 2 x 2"),
        ({"success": True, "controller": g, "prefilter": None}, "a SISO design (controller num/den) for a 2 x 2"),
        (mimo_doc([g, None]), "controller.loops[1] (g_2) is null: loop 2 was not designed"),
        (mimo_doc([g, {"num": ["x"], "den": [1.0]}]), "controller.loops[1].num[0] = 'x' is not a finite number"),
        ({"success": False, "status": "loop_failed", "controller": None}, "the design failed"),
    ]
    for k, (doc, words) in enumerate(cases):
        d = tmp_path / f"d{k}.json"
        d.write_text(json.dumps(doc))
        err = run_error(["verify", path, "--design", str(d)], capsys)
        assert words in err and str(d) in err, (words, err)
    # a MIMO design on a SISO problem
    siso = write(tmp_path, '[plant]\nexpression = "k/(s+1)"\nparameters = { k = [1, 2] }\n[design]\n'
                           'frequencies = [1]\n[[specs]]\nkind = "sensitivity"\nbound = 2\n', "siso.toml")
    d = tmp_path / "m.json"
    d.write_text(json.dumps(mimo_doc([g, g])))
    err = run_error(["verify", siso, "--design", str(d)], capsys)
    assert "MIMO design" in err


class FakeVerification:
    """Stands in for MimoVerification: records what it was asked to verify."""

    def __init__(self, controllers, prefilters, success=True):
        self.controllers, self.prefilters, self.success = controllers, prefilters, success
        self.feasible = self.stable = success
        self.message = "fake verification"

    def report(self) -> str:
        return f"MIMO verification: {'verified' if self.success else 'FAILED'} (fake)"

    def to_dict(self) -> dict:
        return {"success": self.success, "specs": [{"element": [1, 1], "margin_db": 1.0}]}


@pytest.fixture
def fake_verify(monkeypatch):
    """qftopt.mimo.verify.verify_mimo replaced by a recorder (the real one is another helper's module)."""
    calls = []

    def verify_mimo(plant, specs, controllers, *, prefilters=None, **kw):
        calls.append({"plant": plant, "specs": specs, "controllers": controllers, "prefilters": prefilters, **kw})
        return FakeVerification(controllers, prefilters)

    mod = types.ModuleType("qftopt.mimo.verify")
    mod.verify_mimo = verify_mimo
    monkeypatch.setitem(sys.modules, "qftopt.mimo.verify", mod)
    import qftopt.mimo

    monkeypatch.setattr(qftopt.mimo, "verify", mod, raising=False)
    return calls


def test_verify_takes_the_loops_of_the_problem_file(tmp_path, capsys, fake_verify):
    text = problem_text(controller='loops = [{ num = [2.0, 1.0], den = [1.0, 0.0] }, { num = [3.0], den = [1.0, 0.0] }]')
    out_json = tmp_path / "v.json"
    assert main(["verify", write(tmp_path, text), "--json", str(out_json)]) == 0
    (call,) = fake_verify
    assert [np.asarray(g.num[0][0]).tolist() for g in call["controllers"]] == [[2.0, 1.0], [3.0]]
    assert call["prefilters"] is None and np.asarray(call["design_omega"]).tolist() == [0.1, 1, 10]
    assert [s.element for s in call["specs"]] == [(1, 1), (2, 2)]
    out = capsys.readouterr().out
    assert "verifying the 2 loop controllers of [controller] loops num/den" in out and "(fake)" in out
    assert json.loads(out_json.read_text())["specs"][0]["element"] == [1, 1]


def test_design_json_round_trips_through_verify_design(tmp_path, capsys, monkeypatch, fake_verify):
    """qftopt design --json on a plant matrix writes controller.loops, hf_gain a list, the verification; qftopt
    verify --design reads the same controllers back (synthesize_mimo replaced by a result of known loops)."""
    from qftopt.mimo import sequential

    g1 = control.tf([2.5, 1.0], [0.01, 1.0, 0.0])
    g2 = control.tf([4.0], [1.0, 0.0])
    f1 = control.tf([1.0], [0.5, 1.0])
    seen = {}

    def synthesize_mimo(templates, specs, structures, **kw):
        seen.update(templates=templates, specs=specs, structures=structures, **kw)
        return sequential.MimoSynthesisResult(True, "success", "every loop synthesized and the MIMO loop verified",
                                              (g1, g2), (f1, None), (250.0, 4.0), (2, 1), (),
                                              FakeVerification([g1, g2], None), 0, {"total_s": 1.5})

    monkeypatch.setattr(sequential, "synthesize_mimo", synthesize_mimo)
    path = write(tmp_path, problem_text(controller=GOOD_LOOPS + "\norder = [2, 1]"))
    d = tmp_path / "d.json"
    assert main(["design", path, "--json", str(d)]) == 0
    assert [s.integrators for s in seen["structures"]] == [1, 1] and seen["order"] == (2, 1)
    assert seen["templates"].values.shape == (3, 3, 2, 2) and seen["backend"] == "ipopt"
    doc = json.loads(d.read_text())
    assert doc["mimo"] is True and doc["n"] == 2 and doc["success"] is True
    assert doc["controller"] == {"loops": [{"num": [2.5, 1.0], "den": [0.01, 1.0, 0.0]}, {"num": [4.0], "den": [1.0, 0.0]}]}
    assert doc["prefilter"] == {"loops": [{"num": [1.0], "den": [0.5, 1.0]}, None]}
    assert doc["hf_gain"] == [250.0, 4.0] and doc["order"] == [2, 1]
    assert doc["verification"]["specs"][0]["element"] == [1, 1] and doc["timings"] == {"total_s": 1.5}
    capsys.readouterr()
    fake_verify.clear()
    assert main(["verify", path, "--design", str(d)]) == 0
    (call,) = fake_verify
    for got, want in zip(call["controllers"], (g1, g2)):
        np.testing.assert_array_equal(got.num[0][0], want.num[0][0])
        np.testing.assert_array_equal(got.den[0][0], want.den[0][0])
    np.testing.assert_array_equal(call["prefilters"][0].den[0][0], [0.5, 1.0])
    assert call["prefilters"][1] is None
    assert f"of the design {d}" in capsys.readouterr().out


def test_a_failed_mimo_design_exits_1(tmp_path, capsys, monkeypatch, fake_verify):
    from qftopt.mimo import sequential

    def synthesize_mimo(templates, specs, structures, **kw):
        return sequential.MimoSynthesisResult(False, "loop_failed", "loop 2 (exact bounds): infeasible: no design",
                                              (control.tf([1.0], [1.0, 0.0]), None), None, (1.0,), (1, 2), (), None)

    monkeypatch.setattr(sequential, "synthesize_mimo", synthesize_mimo)
    d = tmp_path / "d.json"
    assert main(["design", write(tmp_path, problem_text()), "--json", str(d)]) == 1
    assert "design failed: loop 2 (exact bounds)" in capsys.readouterr().err
    doc = json.loads(d.read_text())
    assert doc["success"] is False and doc["controller"]["loops"][1] is None
    err = run_error(["verify", write(tmp_path, problem_text()), "--design", str(d)], capsys)
    assert "loop 2 was not designed" in err


def test_design_options_reach_synthesize_mimo(tmp_path, capsys, monkeypatch, fake_verify):
    from qftopt.mimo import sequential

    seen = {}

    def synthesize_mimo(templates, specs, structures, **kw):
        seen.update(structures=structures, **kw)
        return sequential.MimoSynthesisResult(False, "loop_failed", "stop", (None, None), None, (), (1, 2), (), None)

    monkeypatch.setattr(sequential, "synthesize_mimo", synthesize_mimo)
    path = write(tmp_path, problem_text())
    assert main(["design", path, "--zeros", "1", "--poles", "2", "--backend", "convex", "--time-limit", "30"]) == 1
    assert [(s.zeros, s.poles, s.integrators) for s in seen["structures"]] == [(1, 2, 1), (1, 2, 1)]
    assert seen["backend"] == "convex" and seen["options"]["time_limit"] == 30
    capsys.readouterr()
    err = run_error(["design", path, "--objective", "noise"], capsys)
    assert "only hf_gain" in err
    err = run_error(["design", write(tmp_path, problem_text(controller=None))], capsys)
    assert "no controller structure" in err and "[controller] loops" in err


# ------------------------------------------------------------------------------------------ for real
DECOUPLED = ('[plant]\nmatrix = [["k/(s+1)", "0"], ["0", "2/(s+2)"]]\nparameters = {{ k = [1, 2] }}\n'
             'sampling = {{ method = "grid", points = 3 }}\n[design]\nfrequencies = [0.1, 1, 10]\n\n'
             '[[specs]]\nkind = "sensitivity"\nbound = 0.5\nfrequencies = [0.1]\nelement = [1, 1]\n\n'
             '[[specs]]\nkind = "sensitivity"\nbound = 2\nelement = [2, 2]\n\n'
             '[controller]\nloops = [{{ num = [{c}], den = [1.0] }}, {{ num = [1.0], den = [1.0] }}]\n')


@pytest.mark.parametrize("c,code", [(3.0, 0), (1.0, 1)])
def test_verify_of_the_file_loops_against_the_closed_form(c, code, tmp_path, capsys):
    """A decoupled plant matrix, g_1 = c: s_11 = (s + 1)/(s + 1 + k c), worst at k = 1 at omega = 0.1:
    |s_11| = sqrt(1.01/(0.01 + (1 + c)^2)); c = 3 meets |s_11| <= 0.5 there (-5.98 dB), c = 1 misses it
    (+0.0325 dB); s_22 = (s + 2)/(s + 4), |s_22| < 1 <= 2 everywhere."""
    out = tmp_path / "v.json"
    rc = main(["verify", write(tmp_path, DECOUPLED.format(c=c)), "--json", str(out)])
    assert rc == code
    v = json.loads(out.read_text())
    row = next(r for r in v["specs"] if r["element"] == [1, 1])
    want = 20 * np.log10(np.sqrt(1.01 / (0.01 + (1 + c) ** 2)) / 0.5)
    assert abs(row["worst_margin_db"] - want) < 1e-3, (row["worst_margin_db"], want)
    assert v["success"] is (code == 0) and v["stable"] is True
    assert "| (1,1) |" in capsys.readouterr().out


def test_the_studio_refuses_a_plant_matrix():
    pytest.importorskip("bokeh")
    from qftopt.exceptions import InputError
    from qftopt.studio.app import Studio

    with pytest.raises(InputError, match="the studio shapes one SISO loop; .*qft_toolbox_ex15.toml has a 2 x 2 plant "
                                         "matrix"):
        Studio(qft.examples.load("qft_toolbox_ex15"), verify_on_start=False)


def test_verify_of_the_published_example_15_design(tmp_path, capsys):
    """qftopt verify qft_toolbox_ex15 --design (the toolbox's published g_1, g_2): exit 0, a row per element spec,
    and the worst margin of |s_ii| <= 1.8 as an independent numpy computation says (inv(I + P G) on a dense grid)."""
    design = Path(qft.examples.__file__).parent / "qft_toolbox_ex15_published.json"
    if not design.is_file():
        pytest.skip("the published design JSON is not bundled")
    out = tmp_path / "v.json"
    assert main(["verify", "qft_toolbox_ex15", "--design", str(design), "--json", str(out)]) == 0
    v = json.loads(out.read_text())
    assert v["success"] is True and v["stable"] is True
    assert [r["element"] for r in v["specs"]] == [[1, 1], [2, 2], [1, 1], [2, 2], [1, 2], [2, 1]]
    doc = json.loads(design.read_text())
    g = [control.tf(lp["num"], lp["den"]) for lp in doc["controller"]["loops"]]
    w = np.logspace(-2, 4, 60001)
    a = np.linspace(6, 8, 81)[:, None]
    s = 1j * w[None, :]
    d = s ** 2 + 0.03 * a * s + 10
    P = np.empty(d.shape + (2, 2), complex)
    P[..., 0, 0], P[..., 0, 1], P[..., 1, 0], P[..., 1, 1] = a / d, (3 + 0.5 * a) / d, 1 / d, 8 / d
    G = np.zeros(P.shape, complex)
    G[..., 0, 0] = np.broadcast_to(g[0](s[0]), d.shape)
    G[..., 1, 1] = np.broadcast_to(g[1](s[0]), d.shape)
    S = np.linalg.inv(np.eye(2) + P @ G)
    for k in (0, 1):
        want = 20 * np.log10(np.abs(S[..., k, k]).max() / 1.8)
        assert abs(v["specs"][k]["worst_margin_db"] - want) < 0.01, (k, v["specs"][k]["worst_margin_db"], want)
    capsys.readouterr()
