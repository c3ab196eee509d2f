"""`qftopt design` and `qftopt verify` on a small problem file."""
from __future__ import annotations

import json

import numpy as np
import pytest

import qftopt as qft
from qftopt.cli import main

SERVO = """
[plant]
expression = "k/(s*(s+2))"
parameters = { k = [1, 4] }
nominal = { k = 1 }
sampling = { method = "grid", points = 4 }

[design]
frequencies = [0.5, 2.0, 10.0]

[[specs]]
kind = "robust_stability"
bound = 1.3

[[specs]]
kind = "sensitivity"
bound = 0.5
frequencies = [0.5]

[controller]
zeros = 1
poles = 1
"""


def test_design_then_verify(tmp_path, capsys):
    prob = tmp_path / "servo.toml"
    prob.write_text(SERVO)
    out = tmp_path / "design.json"
    assert main(["design", str(prob), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    for key in ("status", "success", "backend", "controller", "hf_gain", "hf_gain_db", "crossover", "prefilter",
                "verification", "timings"):
        assert key in d
    assert d["success"] and d["backend"] == "ipopt" and d["verification"]["stable"]
    assert d["verification"]["worst_margin_db"] <= 0
    assert d["hf_gain_db"] == pytest.approx(20 * np.log10(d["hf_gain"]))
    num = " ".join(str(c) for c in d["controller"]["num"])
    den = " ".join(str(c) for c in d["controller"]["den"])
    # the designed controller passes an independent `qftopt verify`; a 10x lower gain does not
    assert main(["verify", str(prob), "--num", num, "--den", den]) == 0
    low = " ".join(str(c / 10) for c in d["controller"]["num"])
    assert main(["verify", str(prob), "--num", low, "--den", den]) == 1


def test_design_errors(tmp_path, capsys):
    prob = tmp_path / "servo.toml"
    prob.write_text(SERVO)
    assert main(["design", str(prob), "--zeros", "3", "--poles", "1"]) != 0
    assert "improper" in capsys.readouterr().err
    assert main(["verify", str(prob), "--num", "x y", "--den", "1 1"]) != 0
    assert "--num" in capsys.readouterr().err


def test_verify_frequencies_are_added_to_the_coverage(tmp_path):
    # issue 8: the problem file's verify_frequencies were parsed and then ignored by design and verify
    prob = tmp_path / "servo.toml"
    prob.write_text(SERVO.replace("frequencies = [0.5, 2.0, 10.0]",
                                  "frequencies = [0.5, 2.0, 10.0]\nverify_frequencies = [0.123456, 77.7]"))
    out = tmp_path / "design.json"
    assert main(["design", str(prob), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    cov = d["verification"]["coverage"]
    assert cov["extra_omega"] == [0.123456, 77.7]
    assert cov["omega_range"][0] < 1e-3 and cov["omega_range"][1] > 1e4      # added to, not replacing, the coverage
    num = " ".join(str(c) for c in d["controller"]["num"])
    den = " ".join(str(c) for c in d["controller"]["den"])
    vj = tmp_path / "verify.json"
    assert main(["verify", str(prob), "--num", num, "--den", den, "--json", str(vj)]) == 0
    assert json.loads(vj.read_text())["coverage"]["extra_omega"] == [0.123456, 77.7]


def test_design_with_a_prefilter_table_then_verify_with_the_prefilter(tmp_path, capsys):
    # issue 9: the [prefilter] table was accepted and dropped ("prefilter": null)
    ex2 = qft.examples.path("benchmark_ex2")
    out = tmp_path / "design.json"
    assert main(["design", str(ex2), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    pf = d["prefilter"]
    assert pf is not None and pf["success"] and pf["structure"]["poles"] == 2 and pf["structure"]["zeros"] == 0
    assert pf["verification"]["prefilter_stable"] and pf["worst_margin_db"] <= 0
    args = ["--num", " ".join(map(str, d["controller"]["num"])), "--den", " ".join(map(str, d["controller"]["den"]))]
    vj = tmp_path / "v.json"
    assert main(["verify", str(ex2), *args, "--fnum", " ".join(map(str, pf["num"])),
                 "--fden", " ".join(map(str, pf["den"])), "--json", str(vj)]) == 0
    v = json.loads(vj.read_text())
    track = [s for s in v["specs"] if s["kind"] == "tracking"][0]
    assert track["description"].startswith("tracking: |Tl| <= |F T| <= |Tu|") and track["ok"]
    # without the prefilter the same check is the spread, and says so
    assert main(["verify", str(ex2), *args, "--json", str(vj)]) == 0
    track = [s for s in json.loads(vj.read_text())["specs"] if s["kind"] == "tracking"][0]
    assert track["description"].startswith("tracking spread")
    # a prefilter of twice the gain leaves the tolerances: exit code 1, naming tracking
    assert main(["verify", str(ex2), *args, "--fnum", " ".join(str(2 * c) for c in pf["num"]),
                 "--fden", " ".join(map(str, pf["den"]))]) == 1
    assert "tracking is violated" in capsys.readouterr().out
    assert main(["verify", str(ex2), *args, "--fnum", "1"]) == 2


def test_design_with_a_reference_table_gives_the_least_input_prefilter(tmp_path, capsys):
    """[reference]: sin(0.1 t) to 0.2 for every plant (the loop leaves a 23 % spread of T_k there) at the least peak input, checked by lsim here."""
    import control
    import scipy.signal

    prob = tmp_path / "servo_ref.toml"
    prob.write_text(SERVO + "\n[reference]\ne_max = 0.2\nt_final = 30.0\nomega = 0.1\n")
    out = tmp_path / "design.json"
    assert main(["design", str(prob), "--json", str(out)]) == 0
    rep = json.loads(out.read_text())
    rp = rep["reference_prefilter"]
    assert rp["success"] and rp["e_inf"] <= 0.2
    G = control.tf(rep["controller"]["num"], rep["controller"]["den"])
    F = control.tf(rp["prefilter"]["num"], rp["prefilter"]["den"])
    t = np.linspace(0.0, 30.0, 60001)
    for k in (1.0, 4.0):                                   # the ends of the gain interval
        T = control.feedback(G * control.tf([k], [1.0, 2.0, 0.0]), 1) * F
        y = scipy.signal.lsim((np.asarray(T.num[0][0], float), np.asarray(T.den[0][0], float)), np.sin(0.1 * t), t)[1]
        assert np.max(np.abs(np.sin(0.1 * t) - y)) <= 0.2 * (1 + 1e-4)
    assert "reference prefilter: optimal" in capsys.readouterr().out


def test_reference_table_errors_name_the_key(tmp_path, capsys):
    prob = tmp_path / "bad.toml"
    prob.write_text(SERVO + "\n[reference]\ne_max = 0.05\nt_final = 10.0\nfrom_time = 12.0\n")
    assert main(["design", str(prob)]) == 2
    err = capsys.readouterr().err
    assert "from_time" in err and "reference" in err


_NO_GAIN_FITS = ('[plant]\nexpression = "k/(s*(s+2))"\nparameters = { k = [1, 4] }\n'
                 'sampling = { method = "grid", points = 4 }\n[design]\nfrequencies = [0.5, 2, 10]\n'
                 '[[specs]]\nkind = "robust_stability"\nbound = 1.05\n[[specs]]\nkind = "sensitivity"\n'
                 'bound = 0.01\nfrequencies = [0.5]\n[controller]\nzeros = 0\npoles = 0\n')


def test_a_failed_design_prints_no_design_and_the_best_infeasible_candidate(tmp_path, capsys):
    """|S(0.5j)| <= 0.01 needs a gain that breaks |T| <= 1.05 at high frequency: no 0/0 design. The
    output says "no design", then the least-violating candidate, labelled as such, with its worst
    violation; never a "controller" with "crossover nan". The JSON has controller null."""
    f = tmp_path / "p.toml"
    f.write_text(_NO_GAIN_FITS)
    out = tmp_path / "d.json"
    assert main(["design", str(f), "--json", str(out)]) == 1
    cap = capsys.readouterr()
    lines = [ln for ln in cap.out.splitlines() if not ln.startswith("  ") or "worst violation" in ln]
    assert "status: infeasible: no design" in lines                  # (progress lines are indented)
    assert "crossover nan" not in cap.out and not any(ln.startswith("controller") for ln in lines)
    assert any(ln.startswith("best infeasible candidate (not a design) 0/0: num") for ln in lines)
    worst = [ln for ln in lines if "its worst violation:" in ln]
    assert len(worst) == 1 and "robust_stability by" in worst[0]
    first = cap.err.splitlines()[0]
    assert first.startswith("qftopt: design failed: no feasible 0/0 controller found") and len(first) < 200
    d = json.loads(out.read_text())
    assert d["success"] is False and d["controller"] is None and d["time_limit_reached"] is False
    cand = d["best_infeasible_candidate"]
    assert cand["num"] and cand["worst_violation"]["spec"] == "robust_stability"
    assert cand["worst_violation"]["margin_db"] > 0
    # the candidate really violates the spec there: |T| of the worst plant against the bound, from numpy
    w = cand["worst_violation"]["omega"]
    k = np.linspace(1, 4, 301)
    L = cand["num"][0] / cand["den"][0] * k / (1j * w * (1j * w + 2))
    # (the reported margin is the worst over the template plants: the box holds worse ones)
    assert 20 * np.log10(np.max(np.abs(L / (1 + L))) / 1.05) >= cand["worst_violation"]["margin_db"] - 0.05
