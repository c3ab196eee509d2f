"""FJR case study: LTIE templates, the paper's problem and design, the report and `qftopt fjr`."""
from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from qftopt import verify
from qftopt.fjr import (
    DESIGN_FREQUENCIES,
    FJRParameters,
    acceptable_output_tf,
    composite_slow_plant,
    fit_quality,
    ltie_templates,
    paper_design,
    paper_family,
    paper_specs,
    tolerance_lower,
    tolerance_upper,
)
from qftopt.fjr.equivalent import LTIEFamily

W = np.array([0.1, 1.0, 8.0, 50.0, 500.0])


@pytest.fixture(scope="module")
def small_templates():
    """3 outputs x 33 parameter sets (nominal + 32 corners) at the design frequencies."""
    return ltie_templates(DESIGN_FREQUENCIES, a_points=3)


# ----------------------------------------------------------------- LTIE

def test_ltie_of_gravity_free_robot_is_the_linear_composite_loop():
    """With g = 0 the robot is linear: every LTIE equals q/u0 of the linear loop, for any output."""
    nominal = FJRParameters(g=0.0)
    params = (nominal,) + tuple(nominal.box_corners(0.1))[::7]
    fam = LTIEFamily(np.array([10.0, 55.0, 200.0]), params, nominal)
    P = fam.response(W)
    for j, p in enumerate(params):
        ref = composite_slow_plant(p, nominal)(1j * W)
        for i in range(3):
            np.testing.assert_allclose(P[:, i * len(params) + j], ref, rtol=1e-9)


def test_nominal_ltie_against_time_domain_quadrature():
    """P = Y/U0 with U0 = (I+J) s^2 Y + m g L L[sin y] (nominal robot: the slow model is rigid),
    L[sin y] by brute-force trapezoidal quadrature of a python-control step response."""
    a = 30.0
    fam = LTIEFamily(np.array([a]), (FJRParameters(),))
    P = fam.response(W)[:, 0]
    Ya = acceptable_output_tf(a)
    t = np.linspace(0.0, 12.0, 600_001)
    _, y = control.step_response(Ya, t)
    f = np.sin(y)
    s = 1j * W
    # integral over [0, T] plus the tail of the (settled) final value
    Lsin = np.array([np.trapezoid(f * np.exp(-sk * t), t) for sk in s]) + np.sin(y[-1]) * np.exp(-s * t[-1]) / s
    Y = Ya(s) / s
    U0 = 2.0 * s ** 2 * Y + 9.8 * Lsin
    # (the trapezoid's own error at 500 rad/s, omega*dt = 0.01, is ~2e-6)
    np.testing.assert_allclose(P, Y / U0, rtol=1e-5)


def test_paper_family_layout():
    fam, nom = paper_family()
    assert fam.n_plants == 297 and nom == 132
    lab = fam.labels()[nom]
    assert lab["a"] == pytest.approx(math.sqrt(2000.0))
    assert all(lab[k] == 1.0 for k in ("m", "I", "J", "L")) and lab["k"] == 100.0
    # corners: every combination of +/-10 % in I, J, m, L and eps = 1/k
    corners = fam.params[1:]
    assert len({(p.m, p.I, p.J, p.L, p.k) for p in corners}) == 32
    assert {round(p.m, 12) for p in corners} == {0.9, 1.1}
    assert {round(1 / p.k, 12) for p in corners} == {0.009, 0.011}


def test_ltie_templates_and_fits(small_templates):
    ts = small_templates
    assert ts.values.shape == (10, 99)
    np.testing.assert_allclose(ts.omega, DESIGN_FREQUENCIES)
    # the stored values are the exact LTIE responses
    np.testing.assert_allclose(ts.values, ts.response_fn(ts.omega), rtol=1e-12)
    # phases match the complex values modulo 360 deg
    ph = np.radians(ts.phase_deg)
    np.testing.assert_allclose(np.exp(1j * ph), ts.values / np.abs(ts.values), atol=1e-9)
    rep = fit_quality(ts)
    assert (rep.zeros, rep.poles) == (2, 4)
    assert rep.max_rel_error < 5e-3
    # an independent check of the fit report: evaluate the models with python-control
    k = rep.worst_plant
    tf = control.tf(ts.models.num[k], ts.models.den[k])
    grid = np.geomspace(1e-2, 1e4, 400)
    err = np.max(np.abs(tf(1j * grid) / ts.response_fn(grid)[:, k] - 1))
    assert err == pytest.approx(rep.max_rel_error, rel=1e-6)


# ------------------------------------------------------------- the paper

def test_tolerances_and_design_match_the_paper():
    tu, tl = tolerance_upper(), tolerance_lower()
    assert tu.dcgain() == pytest.approx(1.0, rel=1e-12)
    assert tl.dcgain() == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(np.sort(tl.zeros().real), [-200.0])
    np.testing.assert_allclose(np.sort(tu.zeros().real), [-10.0])
    d = paper_design()
    np.testing.assert_allclose(np.sort(d["G"].zeros().real), [-69.3, -36.63])
    np.testing.assert_allclose(np.sort(d["G"].poles().real), [-1861.0, -577.2])
    num, den = d["G"].num[0][0], d["G"].den[0][0]
    assert num[0] / den[0] == pytest.approx(2889567.08, rel=1e-12)
    assert float(np.real(d["F2"].dcgain() if hasattr(d["F2"], "dcgain") else d["F2"])) == pytest.approx(0.9803)
    assert d["F3"].dcgain() == pytest.approx(0.9965e8 / 1e8)
    assert d["F1"].dcgain() == pytest.approx(1012079 / (53.91 * 47.84 * 28.29 * 13.87), rel=1e-12)
    specs = paper_specs()
    assert [s.kind for s in specs] == ["robust_stability", "tracking"]


def test_paper_design_margins_against_brute_force(small_templates):
    """qft.verify at the design frequencies against a direct evaluation of the template values."""
    ts = small_templates
    G = paper_design()["G"]
    v = verify(ts, paper_specs(), G)
    L = G(1j * ts.omega)[:, None] * ts.values
    T = np.abs(L / (1 + L))
    rs = 20 * np.log10(T.max(axis=1) / 1.2)
    got = v.specs[0].design_margins_db
    np.testing.assert_allclose([got[w] for w in ts.omega], rs, atol=1e-9)
    # tracking spread: 20 log10((max|T| / min|T|) / (|Tu| / |Tl|)), attributed per plant as
    # the spec class documents; its worst over plants is the template-wide spread margin
    spread = 20 * np.log10(T.max(axis=1) / T.min(axis=1))
    allowed = 20 * np.log10(np.abs(tolerance_upper()(1j * ts.omega)) / np.abs(tolerance_lower()(1j * ts.omega)))
    got = v.specs[1].design_margins_db
    np.testing.assert_allclose([got[w] for w in ts.omega], spread - allowed, atol=1e-9)
    # the paper's G keeps every closed loop stable and |T| <= 1.2 with room everywhere
    assert v.stable is True
    assert v.specs[0].worst_margin_db < -0.5


@pytest.mark.slow
def test_paper_design_on_the_full_templates():
    """The numbers of the closing note: 297 plants, dense grid."""
    from qftopt.fjr import paper_problem

    ts, specs = paper_problem()
    v = verify(ts, specs, paper_design()["G"])
    assert v.stable is True and v.n_plants == 297
    rs, tr = v.specs
    assert rs.worst_margin_db == pytest.approx(-0.650, abs=0.01)
    assert rs.at_omega == pytest.approx(29, rel=0.05)
    # the hand design violates the tracking spread at 0.1 rad/s, by a hair
    assert 0 < tr.design_margins_db[0.1] < 0.02
    assert tr.design_margins_db[1000.0] < -20


# ---------------------------------------------------------------- report

def test_cli_fjr_rejects_bad_arguments(capsys):
    from qftopt.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["fjr", "--random", "-3"])
    assert exc.value.code != 0
    assert "--random" in capsys.readouterr().err


@pytest.mark.slow
def test_qftopt_fjr_end_to_end(tmp_path):
    from qftopt.cli import main

    out = tmp_path / "rep"
    assert main(["fjr", "--out", str(out), "--random", "2"]) == 0
    rep = json.loads((out / "report.json").read_text())
    md = (out / "report.md").read_text()
    assert "Table 1" in md and "paper G" in md
    for name in ("nichols.png", "step_paper_G.png", "sin8_paper_G.png", "margins_paper_G.png"):
        assert (out / name).stat().st_size > 10_000
    rows = {(r["design"], r["prefilter"], r["initial"]): r for r in rep["table1"]}
    f3 = rows[("paper G", "F3", "rest")]
    assert f3["e2"] == pytest.approx(0.507, rel=0.02)
    assert f3["e_inf"] == pytest.approx(0.323, rel=0.02)
    f2 = rows[("paper G", "F2", "manifold")]
    assert f2["e2"] == pytest.approx(0.014, rel=0.05)
    assert f2["e_inf"] == pytest.approx(0.041, rel=0.05)
    # the automatic 2/2 design stands beside the paper's (the default), verified and >= 26 dB cheaper
    auto = [d for d in rep["designs"] if d["name"].startswith("qftopt")]
    assert auto, "qftopt fjr must include the automatic design by default"
    a = auto[0]
    assert a["verification"]["success"] and a["hf_gain"] <= 1.45e5
    paper = next(d for d in rep["designs"] if d["name"] == "paper G")
    assert paper["hf_gain_db"] - a["hf_gain_db"] >= 26.0
    assert any(r["design"] == a["name"] for r in rep["table1"])
    assert (out / f"step_{a['name'].replace(' ', '_').replace('/', '_')}.png").exists() or \
        any(p.name.startswith("step_qftopt") for p in out.iterdir())
    # the order sweep 0/1 ... 3/3 (issues 11, 17): 9 structures, monotone along each effective relative
    # degree, the sin(8t) metrics of every verified one, the chart
    pts = rep["sweep"]["sweep"]["points"]
    assert len(pts) == 9 and (out / "sweep.png").stat().st_size > 10_000
    ok = [p for p in pts if p["success"]]
    assert any((p["zeros"], p["poles"]) == (2, 2) for p in ok)
    assert all(p["status"] in ("not_found", "infeasible") for p in pts if not p["success"])
    for r in range(4):
        chain = sorted((p for p in ok if p["effective_relative_degree"] == r and
                        p["poles"] - p["zeros"] == p["effective_relative_degree"]), key=lambda p: p["poles"])
        assert all(b["hf_gain"] <= a["hf_gain"] * (1 + 1e-9) for a, b in zip(chain, chain[1:]))
    sine = {s_["structure"] for s_ in rep["sweep"]["sine"]}
    assert sine == {f"{p['zeros']}/{p['poles']}" for p in ok}
    assert "Order sweep 0/1" in md
    # the effort-accuracy front (issue 9): entries re-simulated, the paper's rows beaten, the floor beside
    from qftopt.fjr import simulate
    from qftopt.fjr.front import STEP_TOLERANCE

    assert rep["problem"]["sensing"] == "torque" and "Sensing: torque" in md
    front = rep["front"]
    assert [round(r["e_max"], 3) for r in front] == [0.041, 0.1, 0.2, 0.323]
    for r in front:
        G = control.tf(r["controller"]["num"], r["controller"]["den"])
        F = control.tf(r["prefilter"]["num"], r["prefilter"]["den"])
        m = simulate(G, F, "sin8", t_final=5.0).metrics()
        for k in ("e2", "e_inf", "u_inf"):
            assert m[k] == pytest.approx(r[k], rel=1e-6), (r["name"], k)
        assert m["e_inf"] <= r["e_max"] and 1.0 <= r["ratio_to_floor"] <= 3.0
        assert r["step_family_worst_excursion_rad"] <= STEP_TOLERANCE
    cmp = {c["paper"]: c for c in rep["front_summary"]["paper_comparison"]}
    assert cmp["QFT (F2)"]["e_inf"] <= 0.041 and cmp["QFT (F2)"]["u_inf"] <= 1.99e7 / 2
    assert cmp["QFT (F3)"]["e_inf"] <= 0.323 and cmp["QFT (F3)"]["u_inf"] <= 1e4 / 2
    assert all(c["meets_targets"] for c in cmp.values())
    # the step prefilter re-simulated on two corners of the box, against python-control's Tl, Tu steps
    F1 = control.tf(front[0]["step_prefilter"]["num"], front[0]["step_prefilter"]["den"])
    G = control.tf(front[0]["controller"]["num"], front[0]["controller"]["den"])
    t = np.linspace(0.0, 3.0, 3001)
    lo, hi = (control.step_response(T, t).outputs for T in (tolerance_lower(), tolerance_upper()))
    for p in (FJRParameters().perturbed(I=0.1, J=0.1, m=0.1, L=0.1, eps=0.1),
              FJRParameters().perturbed(I=-0.1, J=-0.1, m=-0.1, L=-0.1, eps=-0.1)):
        y = np.interp(t, *(lambda s: (s.t, s.q1))(simulate(G, F1, "step", params=p, t_final=3.0)))
        assert np.max(np.maximum(np.maximum(y - np.maximum(lo, hi), np.minimum(lo, hi) - y), 0)) <= STEP_TOLERANCE
    assert (out / "effort_accuracy.png").stat().st_size > 10_000
    floor = rep["front_summary"]["floor"]
    assert -3.4 < floor["exponent"] < -2.8


@pytest.mark.slow
def test_automatic_design_is_robust_to_encoder_sensing():
    """Designed and verified on encoder-sensing LTIE templates, the 2/2 loop holds there on the dense family."""
    from qftopt.fjr import paper_problem
    from qftopt.fjr.report import VERIFICATION_FAMILY, automatic_designs

    ts, specs = paper_problem(sensing="encoders")
    designs = automatic_designs(ts, specs, progress=lambda m: None, sensing="encoders", front=False)
    assert designs, "no verified encoder-sensing design"
    dense, _ = paper_problem(sensing="encoders", **VERIFICATION_FAMILY)
    v = verify(dense, specs, designs[0].controller)
    assert v.feasible and v.stable and v.worst_margin_db <= 0.0
