"""Plants given directly in z in problem files: ``[plant] variable = "z"`` with ``[design] sample_time``
(issue 19). Loading (templates against the closed form), the round trip through ``to_toml``, the errors
(naming the key and the symbol; CLI exit 2), and the command line end to end: ``qftopt verify`` of a
``[controller]`` in z, ``qftopt design`` checked by an independent numpy computation."""
from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.cli import main
from qftopt.exceptions import ProblemFileError
from qftopt.io import Problem, load_problem
from qftopt.zoh import SampledModels

T = 0.1
NYQ = np.pi / T
# P(z) = k (1 - a)/(z - a): DC gain k, a pole at z = a in (0, 1)
ZFILE = """
[plant]
expression = "k*(1-a)/(z-a)"
variable = "z"
parameters = { k = [1, 3], a = [0.5, 0.8] }
nominal = { k = 1, a = 0.5 }
sampling = { method = "grid", points = 4 }

[design]
frequencies = [0.5, 2, 10]
sample_time = 0.1

[[specs]]
kind = "robust_stability"
bound = 1.3

[[specs]]
kind = "sensitivity"
bound = 0.6
frequencies = [0.5]
"""
# G(z) = g z/(z - 1) (an integrator at z = 1); checked below by numpy: g = 0.09 passes both specs (margins
# -0.40 dB and -0.77 dB), g = 0.3 violates robust stability (|T| peaks at 2.12 for k = 3, a = 0.8: +4.26 dB)
G_PASS = "[controller]\nnum = [0.09, 0.0]\nden = [1.0, -1.0]\n"
G_FAIL = "[controller]\nnum = [0.3, 0.0]\nden = [1.0, -1.0]\n"


def _write(tmp_path: Path, text: str, name: str = "z.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[0].startswith("qftopt: error:")
    return err[0]


def _plant_grid(n: int = 25) -> tuple[np.ndarray, np.ndarray]:
    k, a = np.meshgrid(np.linspace(1, 3, n), np.linspace(0.5, 0.8, n))
    return k.ravel(), a.ravel()


def _numpy_check(num: list[float], den: list[float]) -> dict[str, float]:
    """An independent check of G = num/den (in z) on a 25 x 25 grid of the box: the largest closed-loop
    |z| (roots of (z - a) den + k (1 - a) num), max |T| on 4001 frequencies of (0, pi/T], max |S| at 0.5 rad/s."""
    k, a = _plant_grid()
    num, den = np.asarray(num, float), np.asarray(den, float)
    radius = 0.0
    for kk, aa in zip(k, a):
        char = np.polyadd(np.polymul([1.0, -aa], den), kk * (1 - aa) * num)
        radius = max(radius, float(np.max(np.abs(np.roots(char)))))
    w = np.linspace(NYQ / 4001, NYQ, 4001)
    z = np.exp(1j * w * T)[:, None]
    L = np.polyval(num, z) / np.polyval(den, z) * k * (1 - a) / (z - a)
    zs = np.exp(1j * 0.5 * T)
    Ls = np.polyval(num, zs) / np.polyval(den, zs) * k * (1 - a) / (zs - a)
    return {"radius": radius, "max_T": float(np.max(np.abs(L / (1 + L)))),
            "max_S_05": float(np.max(np.abs(1 / (1 + Ls))))}


# --------------------------------------------------------------------------- loading
def test_a_plant_in_z_loads_with_its_closed_form_templates():
    p = load_problem(ZFILE + G_PASS)
    assert p.plant_variable == "z" and isinstance(p.plant, qft.SampledPlant)
    assert p.plant.continuous is None and p.plant.z_expression == "k*(1-a)/(z-a)" and p.plant.dt == T
    assert p.sampled_plant is p.plant and p.design_plant is p.plant and p.dt == T
    ts = p.templates
    assert ts.dt == T and isinstance(ts.models, SampledModels) and ts.n_plants == 16
    k, a = ts.parameters[:, 0], ts.parameters[:, 1]
    z = np.exp(1j * np.asarray(p.omega) * T)[:, None]
    np.testing.assert_allclose(ts.values, k * (1 - a) / (z - a), rtol=1e-12)
    G = p.controller.tf
    assert G.dt == T and np.asarray(G.num[0][0]).tolist() == [0.09, 0.0]
    # the structure counted in the w' plane: one integrator (z = 1), the zero at z = 0 a finite w' zero
    assert (p.controller.zeros, p.controller.poles, p.controller.integrators) == (1, 0, 1)
    assert "(in z)" in repr(p) and "sample_time=0.1" in repr(p)


def test_negative_powers_of_z_and_a_delay_of_samples():
    text = ZFILE.replace('"k*(1-a)/(z-a)"', '"k*(1-a)*z**-2/(1 - a*z**-1)"')
    p = load_problem(text)
    k, a = p.templates.parameters[:, 0], p.templates.parameters[:, 1]
    z = np.exp(1j * np.asarray(p.omega) * T)[:, None]
    np.testing.assert_allclose(p.templates.values, k * (1 - a) / (z * (z - a)), rtol=1e-12)


def test_round_trip_through_to_toml():
    p = load_problem(ZFILE + G_PASS)
    doc = p.to_dict()
    assert doc["plant"]["variable"] == "z" and doc["plant"]["expression"] == "k*(1-a)/(z-a)"
    assert "delay" not in doc["plant"] and doc["design"]["sample_time"] == T
    text = p.to_toml()
    assert 'variable = "z"' in text
    q = load_problem(text)
    assert q.plant_variable == "z" and q.sample_time == T and q.plant.bounds == p.plant.bounds
    assert q.plant.nominal == p.plant.nominal and q.sampling == p.sampling
    np.testing.assert_array_equal(q.templates.values, p.templates.values)
    assert np.asarray(q.controller.tf.den[0][0]).tolist() == [1.0, -1.0] and q.controller.tf.dt == T
    assert load_problem(q.to_toml()).to_dict() == q.to_dict()


def test_a_continuous_problem_is_unchanged():
    p = qft.examples.load("benchmark_ex2")
    assert p.plant_variable == "s" and "variable" not in p.to_dict()["plant"]
    assert p.sampled_plant is None and p.design_plant is p.plant
    explicit = load_problem(qft.examples.path("benchmark_ex2").read_text().replace(
        'expression = "k*a/(s*(s+a))"', 'expression = "k*a/(s*(s+a))"\nvariable = "s"'))
    np.testing.assert_array_equal(explicit.templates.values, p.templates.values)
    # a parameter named z is still allowed in a plant in s
    q = load_problem({"plant": {"expression": "z/(s+1)", "parameters": {"z": [1, 2]}},
                      "design": {"frequencies": [1.0]}, "specs": [{"kind": "sensitivity", "bound": 2}]})
    assert q.plant.parameter_names == ("z",)


def test_problem_built_from_a_sampled_plant():
    zp = qft.SampledPlant.from_expression("k*(1-a)/(z-a)", {"k": (1, 3), "a": (0.5, 0.8)}, dt=T)
    specs = [qft.RobustStability(1.3)]
    p = Problem(zp, [0.5, 2.0], specs, sample_time=T)
    assert p.plant is zp and p.templates.dt == T
    with pytest.raises(ProblemFileError) as err:
        Problem(zp, [0.5, 2.0], specs)
    assert err.value.key == "sample_time" and "dt = 0.1 s" in str(err.value)
    with pytest.raises(ProblemFileError) as err:
        Problem(zp, [0.5, 2.0], specs, sample_time=0.05)
    assert err.value.key == "sample_time" and "0.05 s" in str(err.value) and "dt = 0.1 s" in str(err.value)
    # a ZOH-discretized plant is its continuous plant with the sample time
    cont = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
    q = Problem(cont.discretize(T), [0.5, 2.0], specs, sample_time=T)
    assert q.plant is cont and q.plant_variable == "s" and q.templates.dt == T


# --------------------------------------------------------------------------- errors
BAD = {
    "no sample time": (ZFILE.replace("sample_time = 0.1\n", ""), "sample_time", "design",
                       ['[design] sample_time: missing', 'variable = "z"']),
    "s in a z plant": (ZFILE.replace("(z-a)", "(s-a)"), "expression", "plant",
                       ["[plant] expression", "'s' (the Laplace variable)", 'variable = "z"']),
    "z in an s plant": (ZFILE.replace('variable = "z"\n', ""), "expression", "plant",
                        ["[plant] expression", "'z' in a plant in s", 'add variable = "z"']),
    "parameter named z": (ZFILE.replace("a = [0.5, 0.8]", "a = [0.5, 0.8], z = 2"), "parameters.z", "plant",
                          ["parameter name 'z' is reserved"]),
    "a delay in seconds": (ZFILE.replace('variable = "z"', 'variable = "z"\ndelay = 0.2'), "delay", "plant",
                           ["z**-k"]),
    "unknown variable": (ZFILE.replace('variable = "z"', 'variable = "w"'), "variable", "plant",
                         ["'w'", "s, z"]),
    "variable not a string": (ZFILE.replace('variable = "z"', "variable = 1"), "variable", "plant",
                              ["variable"]),
    "not causal": (ZFILE.replace("(z-a)", "(z-a)*z**2"), "expression", "plant", ["not causal"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_z_plant_names_the_key_and_the_symbol(case):
    text, key, table, parts = BAD[case]
    with pytest.raises(ProblemFileError) as err:
        load_problem(text)
    assert err.value.key == key and err.value.table == table
    for part in parts:
        assert part in str(err.value), (part, str(err.value))


@pytest.mark.parametrize("case", ["no sample time", "s in a z plant", "z in an s plant"])
@pytest.mark.parametrize("command", ["bounds", "verify"])
def test_cli_bad_z_plant_exits_2(tmp_path, capsys, case, command):
    text, _, _, parts = BAD[case]
    path = _write(tmp_path, text + G_PASS)
    assert main([command, str(path)]) == 2
    line = _one_line_error(capsys)
    assert all(part in line for part in parts), line


# --------------------------------------------------------------------------- the command line
def test_the_controllers_in_the_file_by_numpy():
    """The references of the CLI tests below, computed independently."""
    ok = _numpy_check([0.09, 0.0], [1.0, -1.0])
    assert ok["radius"] < 0.95 and ok["max_T"] < 1.3 * 10 ** (-0.3 / 20) and ok["max_S_05"] < 0.6 * 10 ** (-0.5 / 20)
    bad = _numpy_check([0.3, 0.0], [1.0, -1.0])
    assert bad["radius"] < 1.0 and bad["max_T"] > 1.3 * 10 ** (4.0 / 20)   # stable, |T| misses by > 4 dB


def test_cli_verify_a_controller_in_z(tmp_path, capsys):
    path = _write(tmp_path, ZFILE + G_PASS)
    js = tmp_path / "v.json"
    assert main(["verify", str(path), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "[controller] num/den" in out and "SUCCESS" in out and "sampling instants" in out
    v = json.loads(js.read_text())
    assert v["success"] is True and v["stable"] is True
    ref = _numpy_check([0.09, 0.0], [1.0, -1.0])
    rs = next(c for c in v["specs"] if c["kind"] == "robust_stability")
    # the verifier's worst |T| against the dense numpy grid (a 25 x 25 grid of the box: at most as large)
    assert 20 * np.log10(ref["max_T"] / 1.3) <= rs["worst_margin_db"] + 1e-6
    assert rs["worst_margin_db"] - 20 * np.log10(ref["max_T"] / 1.3) < 0.05
    # the same plant with the failing gain: exit 1, robust stability violated
    path = _write(tmp_path, ZFILE + G_FAIL, "bad.toml")
    assert main(["verify", str(path), "--json", str(js)]) == 1
    v = json.loads(js.read_text())
    rs = next(c for c in v["specs"] if c["kind"] == "robust_stability")
    bad = _numpy_check([0.3, 0.0], [1.0, -1.0])
    assert v["success"] is False and rs["worst_margin_db"] == pytest.approx(20 * np.log10(bad["max_T"] / 1.3),
                                                                            abs=0.02)
    # --num/--den are in z for this problem too
    assert main(["verify", str(path), "--num", "0.09 0", "--den", "1 -1"]) == 0


def test_cli_design_of_a_z_plant_end_to_end(tmp_path, capsys):
    """qftopt design on the z plant (structure from --zeros/--poles, an integrator from the file), the
    discrete JSON checked by numpy, then qftopt verify --design re-verifies it."""
    path = _write(tmp_path, ZFILE + "[controller]\nzeros = 1\npoles = 0\nintegrators = 1\n")
    js = tmp_path / "d.json"
    assert main(["design", str(path), "--json", str(js)]) == 0
    assert "sampled design: T = 0.1 s" in capsys.readouterr().out
    d = json.loads(js.read_text())
    assert d["status"] == "verified" and d["controller"]["dt"] == T
    num, den = d["controller"]["num"], d["controller"]["den"]
    assert den[-1] == pytest.approx(-den[0]) and len(den) == 2            # the integrator: a pole at z = 1
    ref = _numpy_check(num, den)
    assert ref["radius"] < 1.0 and ref["max_T"] <= 1.3 * (1 + 1e-6) and ref["max_S_05"] <= 0.6 * (1 + 1e-6)
    assert main(["verify", str(path), "--design", str(js)]) == 0
    assert main(["bounds", str(path)]) == 0
