"""Sampled problems: ``[design] sample_time`` in problem files, discrete controllers in the design JSON,
and the command line on them (exit 2 with the message on bad input)."""
from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.cli import main
from qftopt.design_file import check_design_timebase, design_document, read_design
from qftopt.exceptions import InputError, ProblemFileError
from qftopt.io import ControllerTable, Problem, load_problem
from qftopt.zoh import SampledModels

EX2 = qft.examples.path("benchmark_ex2")
EX2_TEXT = EX2.read_text()


def _with_design(extra: str, text: str = EX2_TEXT) -> str:
    """The Example 2 file with lines added to its [design] table."""
    return text.replace("phase_step_deg = 1.0", "phase_step_deg = 1.0\n" + extra, 1)


def _write(tmp_path: Path, text: str, name: str = "p.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- parsing
def test_sample_time_gives_sampled_templates():
    p = load_problem(_with_design("sample_time = 0.01"))
    assert p.sample_time == 0.01 and p.dt == 0.01
    assert p.sampled_plant.dt == 0.01 and p.sampled_plant.continuous is p.plant
    assert p.design_plant is p.sampled_plant
    ts = p.templates
    assert ts.dt == 0.01 and isinstance(ts.models, SampledModels) and ts.n_plants == 100
    omega = np.asarray(p.omega)
    for i in (0, 37, 99):
        k, a = ts.parameters[i]
        G = control.c2d(control.tf([k * a], [1, a, 0]), 0.01, "zoh")
        np.testing.assert_allclose(ts.values[:, i], G(np.exp(1j * omega * 0.01)), rtol=1e-8)
    assert "sample_time=0.01" in repr(p)
    # continuous problem: nothing sampled
    c = load_problem(EX2_TEXT)
    assert c.sample_time is None and c.sampled_plant is None and c.templates.dt is None and c.design_plant is c.plant


def test_sample_time_round_trips_through_toml():
    p = load_problem(_with_design("sample_time = 0.02"))
    doc = p.to_dict()
    assert doc["design"]["sample_time"] == 0.02
    assert "sample_time" not in doc.get("controller", {}) and "dt" not in doc.get("controller", {})
    q = load_problem(p.to_toml())
    assert q.sample_time == 0.02
    np.testing.assert_array_equal(q.templates.values, p.templates.values)


@pytest.mark.parametrize("value, shown", [("0", "got 0"), ("-0.01", "got -0.01"), ("nan", "got nan"),
                                          ("inf", "got inf"), ('"0.01"', "got '0.01'"), ("true", "got true"),
                                          ("[0.01]", "got [0.01]")])
def test_bad_sample_time_names_the_value(value, shown):
    with pytest.raises(ProblemFileError) as err:
        load_problem(_with_design(f"sample_time = {value}"))
    assert err.value.key == "sample_time" and err.value.table == "design"
    assert "[design] sample_time" in str(err.value) and shown in str(err.value)


def test_design_frequency_at_or_above_nyquist():
    # pi/T = 62.83 rad/s < 100 rad/s
    with pytest.raises(ProblemFileError) as err:
        load_problem(_with_design("sample_time = 0.05"))
    msg = str(err.value)
    assert err.value.key == "frequencies[4]" and err.value.table == "design"
    assert "100 rad/s is at or above the Nyquist frequency pi/T = 62.8319 rad/s" in msg and "0.05 s" in msg
    # exactly at pi/T
    with pytest.raises(ProblemFileError, match="100 rad/s is at or above"):
        load_problem(_with_design(f"sample_time = {math.pi / 100!r}"))
    # just below is fine
    assert load_problem(_with_design(f"sample_time = {math.pi / 100.001!r}")).sample_time == pytest.approx(math.pi / 100.001)


def test_spec_band_at_or_above_nyquist_names_the_spec():
    # pi/T = 12.57 rad/s: the tracking spec (specs[1]) has 15 rad/s in its band
    with pytest.raises(ProblemFileError) as err:
        load_problem(_with_design("sample_time = 0.25"))
    msg = str(err.value)
    assert err.value.table == "specs[1]" and msg.startswith("specs[1] (tracking)")
    assert "15 rad/s" in msg and "pi/T = 12.5664 rad/s" in msg and "sample_time = 0.25 s" in msg


def test_verify_frequencies_above_nyquist():
    text = _with_design("sample_time = 0.01\nverify_frequencies = { min = 0.01, max = 1000, points = 2 }")
    with pytest.raises(ProblemFileError, match=r"verify_frequencies: 1000 rad/s is above the Nyquist frequency pi/T = 314\.159"):
        load_problem(text)
    ok = load_problem(_with_design(f"sample_time = 0.01\nverify_frequencies = [1, 100, {math.pi / 0.01!r}]"))
    assert ok.verify_omega[-1] == pytest.approx(math.pi / 0.01)


def test_non_rational_plant_cannot_be_sampled():
    plant = qft.UncertainPlant(lambda s, k: k / np.sqrt(s + 1.0), {"k": (1, 2)})
    with pytest.raises(ProblemFileError, match="not rational times a delay") as err:
        Problem(plant, [1.0], [qft.Sensitivity(2.0)], sample_time=0.1)
    assert err.value.key == "sample_time"
    Problem(plant, [1.0], [qft.Sensitivity(2.0)])      # continuous: fine


def test_given_controller_and_prefilter_are_in_z():
    text = _with_design("sample_time = 0.01").replace(
        "[controller]\nzeros = 1\npoles = 2", "[controller]\nnum = [20.0, -19.6, 0.0]\nden = [1.0, -1.5, 0.5]").replace(
        "[prefilter]\nzeros = 0\npoles = 2", "[prefilter]\nnum = [0.01, 0.01]\nden = [1.0, -0.98]")
    p = load_problem(text)
    G, F = p.controller.tf, p.prefilter.tf
    assert G.dt == 0.01 and F.dt == 0.01
    np.testing.assert_allclose(G.num[0][0], [20.0, -19.6, 0.0])
    # counted in the w' plane: den (z - 1)(z - 0.5): one integrator at z = 1, one pole; num: 2 zeros (none at -1)
    assert (p.controller.zeros, p.controller.poles, p.controller.integrators) == (2, 1, 1)
    assert "dt" not in p.controller.to_dict() and "dt" not in p.prefilter.to_dict()
    q = load_problem(p.to_toml())
    assert q.controller.tf.dt == 0.01 and q.prefilter.tf.dt == 0.01
    # a zero at z = -1 is a w' zero at infinity: not counted
    t = ControllerTable.from_table({"num": [1.0, 1.0], "den": [1.0, -0.5]}, dt=0.1)
    assert (t.zeros, t.poles, t.integrators) == (0, 1, 0)
    # continuous problem: the same numbers are in s
    c = load_problem(EX2_TEXT.replace("[controller]\nzeros = 1\npoles = 2",
                                      "[controller]\nnum = [6.0, 30.0]\nden = [0.00333, 1.0]"))
    assert c.controller.tf.dt == 0


def test_problem_built_in_python_gives_its_tables_the_sample_time():
    plant = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
    p = Problem(plant, [1.0, 10.0], [qft.Sensitivity(2.0)], sample_time=0.1,
                controller=ControllerTable(0, 1, num=(1.0,), den=(1.0, -0.5)))
    assert p.controller.dt == 0.1 and p.controller.tf.dt == 0.1
    with pytest.raises(ProblemFileError, match="sample_time"):
        Problem(plant, [1.0], [qft.Sensitivity(2.0)], sample_time=-1.0)


# --------------------------------------------------------------------------- design JSON
def _stub_result(G):
    return SimpleNamespace(success=True, controller=G, message="verified",
                           to_dict=lambda: {"status": "verified", "success": True,
                                            "controller": {"num": np.asarray(G.num[0][0]).tolist(),
                                                           "den": np.asarray(G.den[0][0]).tolist()},
                                            "prefilter": None})


def test_design_document_of_a_discrete_controller_has_dt(tmp_path):
    Gd = control.tf([2.0, -1.8], [1.0, -1.0], 0.01)
    doc = design_document(_stub_result(Gd))
    assert doc["controller"]["dt"] == 0.01 and doc["controller"]["num"] == [2.0, -1.8]
    doc_c = design_document(_stub_result(control.tf([6.0, 30.0], [0.00333, 1.0])))
    assert "dt" not in doc_c["controller"]
    # written as JSON and read back: the discrete controller comes back discrete
    path = tmp_path / "d.json"
    qft.write_json(path, doc)
    back = read_design(path)
    assert back.controller.dt == 0.01
    np.testing.assert_allclose(back.controller.num[0][0], [2.0, -1.8])
    np.testing.assert_allclose(back.controller.den[0][0], [1.0, -1.0])
    assert read_design(doc_c).controller.dt == 0


@pytest.mark.parametrize("dt, continuous", [(None, True), (0, True), (0.05, False)])
def test_read_design_time_base(dt, continuous):
    block = {"num": [1.0], "den": [1.0, -0.5]}
    if dt is not None:
        block["dt"] = dt
    G = read_design({"controller": block, "prefilter": {**block, "status": "optimal"}}).controller
    assert (G.dt == 0) is continuous and (continuous or G.dt == 0.05)


@pytest.mark.parametrize("dt", ["0.01", -0.01, True, float("nan"), [0.01]])
def test_read_design_bad_dt_names_it(dt):
    with pytest.raises(InputError, match=r"controller\.dt = .* is not a sample time") as err:
        read_design({"controller": {"num": [1.0], "den": [1.0, -0.5], "dt": dt}})
    assert repr(dt) in str(err.value)


def test_read_design_non_causal_discrete_controller():
    with pytest.raises(InputError, match="not causal"):
        read_design({"controller": {"num": [1.0, 0.0, 0.0], "den": [1.0, -0.5], "dt": 0.1}})


def test_check_design_timebase_both_ways():
    sampled = load_problem(_with_design("sample_time = 0.01"))
    cont = load_problem(EX2_TEXT)
    Gc, Gd = control.tf([6.0, 30.0], [0.00333, 1.0]), control.tf([2.0, -1.8], [1.0, -1.0], 0.01)
    with pytest.raises(InputError, match=r"controller of x is continuous but the problem is discrete \(dt = 0.01 s\)"):
        check_design_timebase(sampled, Gc, where="x")
    with pytest.raises(InputError, match=r"controller of x is discrete \(dt = 0.01 s\) but the problem is continuous"):
        check_design_timebase(cont, Gd, where="x")
    with pytest.raises(InputError, match=r"discrete \(dt = 0.02 s\).*discrete \(dt = 0.01 s\)"):
        check_design_timebase(sampled, control.tf([1.0], [1.0, -0.5], 0.02))
    with pytest.raises(InputError, match="the prefilter of the design is continuous"):
        check_design_timebase(sampled, Gd, control.tf([1.0], [1.0, 1.0]))
    check_design_timebase(sampled, Gd, 1.0)
    check_design_timebase(cont, Gc)
    check_design_timebase(sampled, 2.0)          # a gain fits both


# --------------------------------------------------------------------------- command line
def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[0].startswith("qftopt: error:")
    return err[0]


@pytest.mark.parametrize("command", ["bounds", "design", "verify"])
def test_cli_bad_sample_time_exits_2(tmp_path, capsys, command):
    path = _write(tmp_path, _with_design("sample_time = -0.5"))
    assert main([command, str(path)]) == 2
    line = _one_line_error(capsys)
    assert "[design] sample_time" in line and "got -0.5" in line


@pytest.mark.parametrize("command", ["bounds", "design", "verify"])
def test_cli_frequency_at_nyquist_exits_2(tmp_path, capsys, command):
    path = _write(tmp_path, _with_design("sample_time = 0.05"))
    assert main([command, str(path)]) == 2
    line = _one_line_error(capsys)
    assert "frequencies[4]" in line and "100 rad/s" in line and "62.8319" in line


def test_cli_spec_band_above_nyquist_exits_2(tmp_path, capsys):
    path = _write(tmp_path, _with_design("sample_time = 0.25"))
    assert main(["design", str(path)]) == 2
    line = _one_line_error(capsys)
    assert "specs[1] (tracking)" in line and "15 rad/s" in line and "12.5664" in line


def test_cli_bounds_of_a_sampled_problem(tmp_path, capsys):
    path = _write(tmp_path, _with_design("sample_time = 0.01"))
    js = tmp_path / "b.json"
    assert main(["bounds", str(path), "--json", str(js)]) == 0
    assert "(sampled plants, T = 0.01 s)" in capsys.readouterr().out
    data = json.loads(js.read_text())
    bs = qft.compute_bounds(load_problem(path).templates, load_problem(path).specs)
    lo = np.array([[np.nan if v is None else float(v) for v in row] for row in data["bounds"][0]["lo_db"]])
    np.testing.assert_allclose(lo, bs.bounds[0].lo_db, equal_nan=True)


def test_cli_verify_continuous_design_on_sampled_problem_exits_2(tmp_path, capsys):
    path = _write(tmp_path, _with_design("sample_time = 0.01"))
    design = tmp_path / "cont.json"
    design.write_text(json.dumps({"controller": {"num": [6.0, 30.0], "den": [0.00333, 1.0]}, "prefilter": None}))
    assert main(["verify", str(path), "--design", str(design)]) == 2
    line = _one_line_error(capsys)
    assert f"the controller of the design {design} is continuous but the problem is discrete (dt = 0.01 s)" in line


def test_cli_verify_discrete_design_on_continuous_problem_exits_2(tmp_path, capsys):
    design = tmp_path / "disc.json"
    design.write_text(json.dumps({"controller": {"num": [2.0, -1.8], "den": [1.0, -1.0], "dt": 0.01}}))
    assert main(["verify", str(EX2), "--design", str(design)]) == 2
    line = _one_line_error(capsys)
    assert "is discrete (dt = 0.01 s) but the problem is continuous" in line
    # a design of another sample time
    path = _write(tmp_path, _with_design("sample_time = 0.02"))
    assert main(["verify", str(path), "--design", str(design)]) == 2
    assert "discrete (dt = 0.01 s) but the problem is discrete (dt = 0.02 s)" in _one_line_error(capsys)


def test_cli_verify_bad_dt_in_design_exits_2(tmp_path, capsys):
    path = _write(tmp_path, _with_design("sample_time = 0.01"))
    design = tmp_path / "bad.json"
    design.write_text(json.dumps({"controller": {"num": [2.0, -1.8], "den": [1.0, -1.0], "dt": "fast"}}))
    assert main(["verify", str(path), "--design", str(design)]) == 2
    assert "controller.dt = 'fast' is not a sample time" in _one_line_error(capsys)


def test_cli_structure_of_a_sampled_problem_is_discrete(tmp_path):
    from qftopt.cli import _structure_from

    p = load_problem(_with_design("sample_time = 0.01"))
    st = _structure_from(p, SimpleNamespace(zeros=None, poles=None))
    assert st.dt == 0.01 and (st.zeros, st.poles) == (1, 2)
    assert _structure_from(load_problem(EX2_TEXT), SimpleNamespace(zeros=None, poles=None)).dt is None




# --------------------------------------------------------------------------- verify of a sampled problem
SIMPLE = """
[plant]
expression = "k/(s+1)"
parameters = { k = [1, 2] }
sampling = { method = "grid", points = 3 }
[design]
frequencies = [0.5, 2, 10]
sample_time = 0.1
[[specs]]
kind = "sensitivity"
bound = 2
[controller]
num = [1.0]
den = [1.0]
"""


def test_cli_verify_sampled_problem_with_the_files_controller(tmp_path, capsys):
    """The file's controller (a gain, dt = T) on the sampled box: |S| = |1/(1 + H)| of the ZOH of
    k/(s+1) stays below 2 on (0, pi/T] (checked here on a dense grid too)."""
    path = _write(tmp_path, SIMPLE)
    js = tmp_path / "v.json"
    assert main(["verify", str(path), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "sampling instants" in out and "T = 0.1 s" in out
    T = 0.1
    w = np.linspace(1e-3, np.pi / T, 4000)
    z = np.exp(1j * w * T)[:, None]
    k = np.linspace(1, 2, 41)
    e = np.exp(-T)
    S = 1.0 / (1.0 + k * (1 - e) / (z - e))
    assert np.max(np.abs(S)) < 2.0
    assert json.loads(js.read_text())["success"] is True


def test_cli_verify_sampled_problem_num_den_in_z_fails_with_exit_1(tmp_path, capsys):
    """Example 2 at T = 1 ms: the Tustin image of the continuous 1/2 design (verified in continuous
    time) misses robust stability on the sampled box (the ZOH lag): exit 1, and the numbers are those
    of qft.verify on problem.sampled_plant."""
    G = control.tf([2770224.3284581583, 10523726.912535653], [1.0, 1193.7122915660416, 704320.1774318471])
    Gd = qft.discretize_controller(G, 0.001, "tustin")
    path = _write(tmp_path, _with_design("sample_time = 0.001"))
    num = " ".join(repr(float(c)) for c in Gd.num[0][0])
    den = " ".join(repr(float(c)) for c in Gd.den[0][0])
    js = tmp_path / "v.json"
    assert main(["verify", str(path), "--num", num, "--den", den, "--json", str(js)]) == 1
    out = capsys.readouterr().out
    assert "robust_stability" in out and "VIOLATED" in out and "sampling instants" in out
    p = load_problem(path)
    v = qft.verify(p.sampled_plant, p.specs, Gd, design_omega=p.omega)
    data = json.loads(js.read_text())
    assert data["success"] is False and not v.success
    worst = max(c.worst_margin_db for c in v.specs)
    assert worst > 1.0
    assert max(c["worst_margin_db"] for c in data["specs"]) == pytest.approx(worst, abs=1e-9)
    # the same through a --design JSON of the discrete controller
    design = tmp_path / "d.json"
    qft.write_json(design, {"controller": Gd, "prefilter": None})
    assert json.loads(design.read_text())["controller"]["dt"] == 0.001
    assert main(["verify", str(path), "--design", str(design)]) == 1
    assert "VIOLATED" in capsys.readouterr().out


def test_cli_sweep_of_a_sampled_problem_designs_discrete_controllers(tmp_path):
    path = _write(tmp_path, SIMPLE)
    js = tmp_path / "sw.json"
    assert main(["sweep", str(path), "--orders", "0/1", "--jobs", "1", "--limit", "0", "--json", str(js)]) == 0
    (pt,) = json.loads(js.read_text())["points"]
    assert pt["success"] is True and pt["controller"]["dt"] == 0.1


QUICK = """
[plant]
expression = "k/(s*(s+2))"
parameters = { k = [1, 4] }
nominal = { k = 1 }
sampling = { method = "grid", points = 4 }
[design]
frequencies = [0.5, 2, 10]
sample_time = 0.05
[[specs]]
kind = "robust_stability"
bound = 1.3
[controller]
zeros = 1
poles = 1
"""


def test_cli_design_of_a_sampled_problem_end_to_end(tmp_path, capsys):
    """qftopt design builds the discrete structure, writes a discrete controller (num, den in z, dt) that an
    independent numpy check accepts (closed-form ZOH of k/(s(s+2)), closed-loop roots of 201 plants in
    |z| < 1, |T| <= 1.3 on 4001 frequencies of (0, pi/T]), and qftopt verify --design re-verifies it (the
    prefilter in z: tests/test_prefilter_discrete.py)."""
    path = _write(tmp_path, QUICK)
    js = tmp_path / "d.json"
    assert main(["design", str(path), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "sampled design: T = 0.05 s" in out
    doc = json.loads(js.read_text())
    assert doc["success"] is True and doc["prefilter"] is None
    ctrl = doc["controller"]
    assert ctrl["dt"] == 0.05
    T, a = 0.05, 2.0
    gn, gd = np.asarray(ctrl["num"], float), np.asarray(ctrl["den"], float)
    k = np.linspace(1, 4, 201)
    E = math.exp(-a * T)
    pn = (k / a)[:, None] * np.array([a * T - 1 + E, 1 - E - a * T * E])[None, :]
    pd = np.array([1.0, -(1 + E), E])
    roots = [np.roots(np.polyadd(np.polymul(pd, gd), np.polymul(n, gn))) for n in pn]
    assert max(np.max(np.abs(r)) for r in roots) < 1.0
    w = np.linspace(1e-3, np.pi / T, 4001)
    z = np.exp(1j * w * T)[:, None]
    L = (np.polyval(gn, z) / np.polyval(gd, z)) * (pn[:, 0] * z + pn[:, 1]) / np.polyval(pd, z)
    assert np.max(np.abs(L / (1 + L))) <= 1.3 * (1 + 1e-6)
    assert main(["verify", str(path), "--design", str(js)]) == 0
    assert "SUCCESS" in capsys.readouterr().out
