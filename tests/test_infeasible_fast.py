"""Infeasible in seconds, no run without an end (issue 17, point 5).

The reproducer: P = k (10 - s) / ((s - p)(s + 1)), k in [1, 2], p in [0.5, 20]. For p > 10 the
unstable pole lies beyond the right-half-plane zero at s = 10 (parity interlacing fails: no
controller with stable poles stabilizes it); the problem file lists only samples with p <= 1, all
stabilizable, so the template check passes. Before, the verification found hundreds of unstable
plants and refinement re-solved IPOPT on 608 added plants (106 s for one refinement); now the
verification's plants are tested before any solve and the run is refused as infeasible.
"""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

import qftopt as qft
from qftopt.cli import build_parser, main, time_limit_arg

REPRO = '''
[plant]
expression = "k*(10 - s)/((s - p)*(s + 1))"
parameters = { k = [1, 2], p = [0.5, 20] }
nominal = { k = 1, p = 0.5 }
sampling = { method = "list", points = [ { k = 1, p = 0.5 }, { k = 2, p = 0.5 }, { k = 1, p = 1 }, { k = 2, p = 1 } ] }

[design]
frequencies = [0.1, 0.3, 1, 3]

[[specs]]
kind = "robust_stability"
bound = 4.0

[controller]
zeros = 1
poles = 1
'''
_LISTED = [{"k": 1.0, "p": 0.5}, {"k": 2.0, "p": 0.5}, {"k": 1.0, "p": 1.0}, {"k": 2.0, "p": 1.0}]


def _plant():
    return qft.UncertainPlant.from_expression("k*(10 - s)/((s - p)*(s + 1))", {"k": (1, 2), "p": (0.5, 20)},
                                              nominal={"k": 1, "p": 0.5})


def _parity_fails(k: float, p: float) -> bool:
    """Independent parity-interlacing check by numpy roots: the real zeros of P in [0, +inf] (the
    zero at +inf of a strictly proper plant included) must enclose an even number of real unstable
    poles between each consecutive pair."""
    num = np.array([-k, 10.0 * k])
    den = np.polymul([1.0, -p], [1.0, 1.0])
    z = np.roots(num)
    zeros = np.sort(np.r_[z[(np.abs(z.imag) < 1e-12) & (z.real >= 0)].real, np.inf])
    poles = np.roots(den)
    rhp = poles[(np.abs(poles.imag) < 1e-12) & (poles.real > 0)].real
    return any(np.sum((rhp > a) & (rhp < b)) % 2 == 1 for a, b in zip(zeros[:-1], zeros[1:]))


def test_the_listed_samples_are_stabilizable_but_the_box_is_not():
    assert not any(_parity_fails(**d) for d in _LISTED)
    assert _parity_fails(1.0, 12.0) and not _parity_fails(1.0, 9.0)


def test_cli_refuses_the_reproducer_as_infeasible_in_seconds_naming_an_unstabilizable_plant(tmp_path, capsys):
    f = tmp_path / "repro.toml"
    f.write_text(REPRO)
    out = tmp_path / "d.json"
    rc = main(["design", str(f), "--json", str(out)])
    assert rc == 2
    err = capsys.readouterr().err.rstrip().splitlines()
    assert err[0].startswith("qftopt: error: no controller can meet the specs: plant") and len(err[0]) < 200
    assert "parity interlacing" in err[0] and "of the verification set" in err[0]
    m = re.search(r"k=([0-9.eE+-]+), p=([0-9.eE+-]+)", err[0])
    assert m, err[0]
    k, p = float(m.group(1)), float(m.group(2))
    assert 1 <= k <= 2 and 0.5 <= p <= 20 and _parity_fails(k, p)          # checked independently
    d = json.loads(out.read_text())
    assert d["status"] == "infeasible" and d["success"] is False and d["controller"] is None
    assert d["proof"] == "stabilizability" and d["binding"][0]["kind"] == "parity interlacing"
    assert (d["n_solves"], d["refinements"]) == (0, 0)                       # refused before any solve


def test_library_raises_infeasible_before_any_solve():
    plant = _plant()
    ts = qft.TemplateSet.from_plant(plant, [0.1, 0.3, 1.0, 3.0], sampling="list", points=_LISTED)
    with pytest.raises(qft.SynthesisError) as exc:
        qft.synthesize(ts, [qft.RobustStability(4.0)], qft.ControllerStructure(1, 1))
    res = exc.value.result
    assert res.status is qft.Status.INFEASIBLE and res.n_solves == 0 and res.controller is None
    names = [b["plant_parameters"] for b in res.binding]
    vals = [dict(re.findall(r"(\w+)=([0-9.eE+-]+)", n)) for n in names]
    assert vals and all(_parity_fails(float(v["k"]), float(v["p"])) for v in vals)


def test_a_plant_the_search_finds_between_the_verification_samples_proves_infeasibility():
    """The verification set lists stabilizable plants only (p <= 1): no proof before the solve. The
    worst-case search of the first verification wanders into p > 10, and the plant it hands back to
    refinement is tested: infeasible, naming it, without a refinement."""
    plant = _plant()
    ts = qft.TemplateSet.from_plant(plant, [0.1, 0.3, 1.0, 3.0], sampling="list", points=_LISTED)
    opts = {"verify": {"plants": {"method": "list", "points": _LISTED + [{"k": 1.5, "p": 0.8}]}}}
    res = qft.synthesize(ts, [qft.RobustStability(4.0)], qft.ControllerStructure(1, 1), options=opts,
                         raise_on_failure=False)
    assert res.status is qft.Status.INFEASIBLE and res.proof == "stabilizability" and res.refinements == 0
    first = res.message.splitlines()[0]
    assert "of the verification's counterexamples" in first and len(first) < 200
    v = dict(re.findall(r"(\w+)=([0-9.eE+-]+)", res.binding[0]["plant_parameters"]))
    assert _parity_fails(float(v["k"]), float(v["p"]))


def test_refinement_adds_a_bounded_number_of_plants():
    """A candidate unstable for most of the box: the plants handed back to refinement are the worst
    few per spec and the most unstable few, not hundreds."""
    import control

    from qftopt.synthesis.refine import MAX_PLANTS_PER_SPEC, MAX_UNSTABLE_PLANTS, VerificationFamily

    plant = qft.UncertainPlant.from_expression("k/((s - a)*(s + 1))", {"k": (1, 4), "a": (0.1, 3)})
    ts = qft.TemplateSet.from_plant(plant, [0.1, 1.0, 10.0], points=3)
    specs = [qft.RobustStability(1.3), qft.Sensitivity(2.0)]
    v = qft.verify(plant, specs, control.tf([0.5], [1.0]), design_omega=ts.omega)
    assert len(v.unstable_plants) > 100                                    # the family is mostly unstable
    fam = VerificationFamily(plant, ts, {})
    pts = fam.counterexample_plants(v)
    assert 0 < len(pts) <= 2 * MAX_PLANTS_PER_SPEC * len(specs) + 2 * MAX_UNSTABLE_PLANTS
    assert pts == fam.counterexample_plants(v)                             # deterministic
    worst = v.parameters_of(int(np.nanargmax(v.max_real_pole)))
    assert worst in pts                                                    # the most unstable plant is in


@pytest.mark.parametrize("text, value", [("600", 600.0), ("1.5", 1.5), ("none", "none"), ("0", "none")])
def test_time_limit_flag_parses(text, value):
    assert time_limit_arg(text) == value
    for cmd in (["design", "x.toml"], ["sweep", "x.toml", "--orders", "1/1"]):
        assert build_parser().parse_args(cmd + ["--time-limit", text]).time_limit == value


@pytest.mark.parametrize("bad", ["-1", "soon", "nan"])
def test_time_limit_flag_rejects_bad_values(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["design", "x.toml", "--time-limit", bad])
    assert exc.value.code == 2 and "--time-limit" in capsys.readouterr().err


def test_time_limit_defaults_and_precedence():
    from qftopt.cli import DEFAULT_DESIGN_TIME_LIMIT_S, _with_time_limit

    assert _with_time_limit({}, None, DEFAULT_DESIGN_TIME_LIMIT_S) == {"time_limit": DEFAULT_DESIGN_TIME_LIMIT_S}
    assert _with_time_limit({"time_limit": 30}, None, 600.0) == {"time_limit": 30}      # the file's option
    assert _with_time_limit({"time_limit": 30}, 5.0, 600.0) == {"time_limit": 5.0}     # the flag wins
    assert _with_time_limit({"time_limit": 30}, "none", 600.0) == {}                   # no limit


def test_a_tiny_time_limit_gives_a_clear_cut_result(tmp_path, capsys):
    src = qft.examples.path("benchmark_ex2")
    out = tmp_path / "cut.json"
    rc = main(["design", str(src), "--time-limit", "0.05", "--json", str(out)])
    cap = capsys.readouterr()
    assert rc == 1
    assert "status: max_iter: no design" in cap.out and "cut: the run stopped at its time limit" in cap.out
    first = cap.err.splitlines()[0]
    assert first.startswith("qftopt: design failed: time limit of 0.05 s reached") and len(first) < 200
    d = json.loads(out.read_text())
    assert d["success"] is False and d["status"] == "max_iter" and d["time_limit_reached"] is True
    assert d["controller"] is None and "not started:" in d["message"]


_SERVO = ('[plant]\nexpression = "k/(s*(s+2))"\nparameters = { k = [1, 4] }\n'
          'sampling = { method = "grid", points = 4 }\n[design]\nfrequencies = [0.5, 2, 10]\n'
          '[[specs]]\nkind = "robust_stability"\nbound = 1.3\n')


def test_sweep_passes_its_default_time_limit_to_every_structure(tmp_path, monkeypatch):
    import qftopt.sweep
    from qftopt.cli import DEFAULT_SWEEP_TIME_LIMIT_S
    from qftopt.exceptions import QFTError

    f = tmp_path / "servo.toml"
    f.write_text(_SERVO)
    seen = []

    def fake(*args, options=None, **kw):
        seen.append(options)
        raise QFTError("stop here")

    monkeypatch.setattr(qftopt.sweep, "order_sweep", fake)
    assert main(["sweep", str(f), "--orders", "1/1"]) == 2
    assert main(["sweep", str(f), "--orders", "1/1", "--time-limit", "none"]) == 2
    assert seen[0]["time_limit"] == DEFAULT_SWEEP_TIME_LIMIT_S and "time_limit" not in (seen[1] or {})


def test_a_sweep_structure_cut_by_its_time_limit_says_so(tmp_path, capsys):
    f = tmp_path / "servo.toml"
    f.write_text(_SERVO)
    out = tmp_path / "sw.json"
    main(["sweep", str(f), "--orders", "1/1", "--limit", "0", "--time-limit", "0.01", "--jobs", "1",
          "--json", str(out)])
    pt = json.loads(out.read_text())["points"][0]
    assert not pt["success"] and pt["message"].startswith("time limit of 0.01 s reached")
    assert "[1/1] 1/1:" in capsys.readouterr().out


def test_a_failed_verification_message_starts_with_one_short_line():
    """The failure message of a candidate that fails verification: one line naming the worst violated
    spec with its margin and frequency and the unstable closed loops, the verification's account after."""
    import control

    from qftopt.synthesis.report import _verification_headline

    plant = qft.UncertainPlant.from_expression("k/((s - a)*(s + 1))", {"k": (1, 4), "a": (0.1, 3)})
    v = qft.verify(plant, [qft.RobustStability(1.3), qft.Sensitivity(2.0)], control.tf([0.5], [1.0]),
                   design_omega=[0.1, 1.0, 10.0])
    head = _verification_headline(v)
    assert len(v.message) > 200 and len(head) < 150 and "\n" not in head
    worst = max(v.specs, key=lambda c: c.worst_margin_db)
    assert head.startswith(f"{worst.kind} violated by {worst.worst_margin_db:.3g} dB")
    assert f"{len(v.unstable_plants) + len(v.unstable_parameters)} unstable closed loops" in head


def test_a_run_cut_after_its_solves_still_verifies_and_reports_its_best_candidate(monkeypatch):
    """The time limit is reached right after the solves (simulated by moving the run's start back):
    the best candidate is still verified, and the verified design is the result, saying it was cut."""
    import qftopt.synthesis as syn

    real = syn.multistart

    def solves_then_out_of_time(ctx, starts):
        out = real(ctx, starts)
        ctx.t_start -= 1e6          # the clock now reads far past the limit
        return out

    monkeypatch.setattr(syn, "multistart", solves_then_out_of_time)
    p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    ts = qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4)
    res = qft.synthesize(ts, [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])],
                         qft.ControllerStructure(1, 1), options={"time_limit": 1e5})
    assert res.success and res.verification.success and res.controller is not None
    assert "cut by the time limit" in res.message and res.refinements == 0
