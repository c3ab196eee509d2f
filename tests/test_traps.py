"""Traps as tests (issue 8, point 4): controllers that meet every design frequency and fail elsewhere.

Every trap of :mod:`traps` is checked three ways:

* ``qft.verify`` rejects it: ``success`` and ``feasible`` False, the failing
  spec named with a positive margin no smaller than the brute-force worst margin
  minus the trap's tolerance, at a frequency where the brute force finds that
  margin (the DC limit may be reported as ``at_omega == 0.0``, the infinite one
  as ``inf``); the specs that hold everywhere are reported as holding;
* ``qftopt verify PROBLEM.toml --num ... --den ...`` exits with 1 and its output
  names the violated spec, a frequency and a plant that do violate it (checked
  by the brute force at the printed place);
* ``qft.synthesize`` on the same problem either fails or returns a controller
  that passes the independent brute-force check of :mod:`brute_check` (numpy
  only: very wide grid, dense parameter grid with the box edges, closed-loop
  poles); on the two impossible problems of issue 8 it fails fast, as
  "infeasible", naming the spec and the limit.

The expectations come from the brute force, not from qftopt: the catalogue
records its numbers and ``test_catalogue_matches_brute_force`` (slow)
recomputes them.
"""
from __future__ import annotations

import functools
import json
import math
import re

import numpy as np
import pytest

import qftopt as qft
from qftopt.cli import main

from brute_check import BruteSpec, _Family, brute_check
from traps import TRAPS, Trap, trap

IDS = [t.name for t in TRAPS]
#: the CLI runs its own verification: the delayed trap (the costliest, ~15 s) is in the slow set there
CLI_TRAPS = [pytest.param(t, id=t.name, marks=pytest.mark.slow) if t.delay is not None else pytest.param(t, id=t.name)
             for t in TRAPS]
FEASIBLE = [t for t in TRAPS if t.feasible is not False]
IMPOSSIBLE = [t for t in TRAPS if t.feasible is False]


# ----------------------------------------------------------------------------- helpers
@functools.lru_cache(maxsize=None)
def _verification(name: str):
    t = trap(name)
    return qft.verify(t.plant(), t.qft_specs(), t.controller_tf(), design_omega=list(t.design_omega))


_CLI: dict[str, tuple[int, str, dict | None]] = {}


def _cli_verify(name: str, tmp_path_factory) -> tuple[int, str, dict | None]:
    """``qftopt verify`` on the trap's problem file: (exit code, printed output, JSON or None)."""
    if name not in _CLI:
        t = trap(name)
        d = tmp_path_factory.mktemp(name)
        problem = d / "problem.toml"
        problem.write_text(t.toml())
        js = d / "verify.json"
        num, den = t.cli_coefficients()
        import contextlib
        import io

        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = main(["verify", str(problem), "--num", num, "--den", den, "--json", str(js)])
        data = json.loads(js.read_text()) if js.exists() else None
        _CLI[name] = (rc, buf.getvalue(), data)
    return _CLI[name]


def _margin_at(t: Trap, spec_index: int, omega: float, params: dict) -> float:
    """Brute-force margin (dB) of one spec for one plant at one frequency (omega may be 0 or inf)."""
    spec = t.specs[spec_index]
    p = {k: np.array([float(params.get(k, t.nominal[k]))]) for k in t.parameters}
    if math.isinf(omega):
        lim = _Family(t.brute_plant(), t.controller).limits_inf(p, 1)[spec.kind][0]
        with np.errstate(divide="ignore"):
            return float(20 * math.log10(lim) - 20 * math.log10(spec.bound)) if lim > 0 else -math.inf
    r = brute_check(t.brute_plant(), [BruteSpec(spec.kind, spec.bound)], t.controller, omega=[omega], params=p,
                    stability=False)
    return r.specs[0].margin_db


def _in_window(at_omega: float, window: tuple[float, float]) -> bool:
    lo, hi = window
    return bool(lo <= at_omega <= hi)


# ----------------------------------------------------------------------------- the catalogue itself
@pytest.mark.parametrize("t", TRAPS, ids=IDS)
def test_brute_plant_is_the_expression(t):
    """The coefficient functions of the brute force describe the same plant as the qftopt expression."""
    grid = t.design_grid()
    omega = np.logspace(-3, 3, 31)
    P = t.plant().evaluate(1j * omega[:, None], {k: v[None, :] for k, v in grid.items()})
    nG, dG, nP, dP = _Family(t.brute_plant(), t.controller).parts(1j * omega[:, None],
                                                                   {k: v[None, :] for k, v in grid.items()})
    np.testing.assert_allclose(nP / dP, P, rtol=1e-9)


@pytest.mark.parametrize("t", TRAPS, ids=IDS)
def test_trap_meets_every_spec_at_the_design_frequencies(t):
    """The trap is a trap: every spec holds at its design frequencies for the design plant grid."""
    got = t.brute_design()
    assert all(m <= 0 for m in got), got
    np.testing.assert_allclose(got, t.design_margins_db, atol=2e-4)


@pytest.mark.slow
@pytest.mark.parametrize("t", TRAPS, ids=IDS)
def test_catalogue_matches_brute_force(t):
    """The recorded violations (margin, place, plant) and stability are what the brute force finds."""
    r = t.brute()
    assert r.stable is t.stable, (r.max_real_pole, r.worst_pole_params)
    got = [s.margin_db for s in r.specs]
    np.testing.assert_allclose(got, t.spec_margins_db, atol=2e-4, rtol=1e-5)
    for v in t.violations:
        s = r.specs[v.spec]
        assert s.kind == v.kind
        assert s.margin_db > 0
        assert s.margin_db == pytest.approx(v.margin_db, abs=2e-4, rel=1e-5)
        if v.omega == 0.0 or math.isinf(v.omega):
            assert s.omega == v.omega
        else:
            assert s.omega == pytest.approx(v.omega, rel=1e-4)
        for k, val in v.params.items():
            lo, hi = t.parameters[k]
            assert s.params[k] == pytest.approx(val, abs=1e-3 * (hi - lo)), k
    violated = {v.spec for v in t.violations}
    assert all(m <= 0 for i, m in enumerate(got) if i not in violated)
    if t.witness is not None:
        w = t.brute(controller=t.witness)
        assert w.passes(), w


def test_catalogue_covers_the_trap_classes():
    names = {t.name for t in TRAPS}
    assert {"above_band", "dc_unstable", "between_plants", "resonance", "delay_hf",
            "issue8_f1", "issue8_f2", "issue8_f3"} <= names
    assert trap("between_plants").points == 4 and len(trap("between_plants").parameters) == 5
    assert trap("delay_hf").delay is not None


# ----------------------------------------------------------------------------- qft.verify
@pytest.mark.parametrize("t", TRAPS, ids=IDS)
def test_verify_rejects_trap(t):
    v = _verification(t.name)
    assert v.success is False, v.message
    assert v.feasible is False, v.message
    # every closed loop of the box is stable (brute force): no false instability
    if t.stable:
        if t.delay is None:
            assert v.stable is True, v.message
        else:
            assert v.stable is not False, v.message
    worst = max(x.margin_db for x in t.violations)
    assert v.worst_margin_db >= worst - max(x.tol_db for x in t.violations if x.margin_db == worst)


@pytest.mark.parametrize("t", TRAPS, ids=IDS)
def test_box_stability_agrees_with_the_brute_force(t):
    """The zero-exclusion check never calls a box unstable that the brute force finds stable, and never
    proves a box stable that holds an unstable plant; a counterexample it names is unstable."""
    v = _verification(t.name)
    box = v.box_stability
    assert box is not None and box.status in ("proved", "violated", "sampled")
    if t.stable:
        assert box.status != "violated", box.describe()
    else:
        assert box.status != "proved", box.describe()
    if box.status == "violated":
        assert box.counterexample in v.unstable_parameters and v.stable is False


@pytest.mark.parametrize("t", TRAPS, ids=IDS)
def test_verify_names_spec_margin_and_frequency(t):
    v = _verification(t.name)
    for viol in t.violations:
        sc = v.specs[viol.spec]
        assert sc.kind == viol.kind
        assert not sc.ok
        assert sc.worst_margin_db >= viol.margin_db - viol.tol_db, (
            f"{viol.kind}: verify reports {sc.worst_margin_db:.4f} dB at {sc.at_omega:.6g} rad/s; the brute "
            f"force finds {viol.margin_db:+.4f} dB at {viol.omega:.6g} rad/s ({viol.params})")
        window = t.omega_window(viol)
        assert _in_window(sc.at_omega, window), (
            f"{viol.kind}: worst reported at {sc.at_omega:.6g} rad/s, the brute-force worst "
            f"({viol.margin_db:+.4f} dB) is at {viol.omega:.6g} rad/s (window {window[0]:.6g}..{window[1]:.6g})")
        # the reported place really is that bad (brute force at the reported plant, when it is named)
        params = getattr(getattr(sc, "worst", None), "parameters", None)
        if params:
            m = _margin_at(t, viol.spec, sc.at_omega, params)
            assert m > 0, (params, sc.at_omega, m)


@pytest.mark.parametrize("t", TRAPS, ids=IDS)
def test_verify_does_not_flag_specs_that_hold(t):
    """Specs that hold on the whole axis for the whole box (brute force, with room) are reported ok."""
    v = _verification(t.name)
    violated = {x.spec for x in t.violations}
    for i, m in enumerate(t.spec_margins_db):
        if i not in violated and m < -0.005:
            assert v.specs[i].ok, (v.specs[i].kind, v.specs[i].worst_margin_db, v.specs[i].at_omega)


# ----------------------------------------------------------------------------- qftopt verify (CLI)
@pytest.mark.parametrize("t", CLI_TRAPS)
def test_cli_verify_exits_1_naming_the_violated_spec(t, tmp_path_factory):
    rc, out, data = _cli_verify(t.name, tmp_path_factory)
    assert rc == 1, out
    for viol in t.violations:
        lines = [ln for ln in out.splitlines() if viol.kind in ln]
        assert lines, f"{viol.kind} not named in the output:\n{out}"
        assert any(re.search(r"violat", ln, re.I) for ln in lines), (
            f"no line names {viol.kind} as violated:\n{out}")
    if data is not None:
        assert data["success"] is False and data["feasible"] is False
        for viol in t.violations:
            row = data["specs"][viol.spec]
            assert row["kind"] == viol.kind
            m = float(row["worst_margin_db"]) if row["worst_margin_db"] not in (None, "inf") else math.inf
            assert m >= viol.margin_db - viol.tol_db


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def _printed_place(line: str, names) -> tuple[float | None, dict]:
    """(frequency, {parameter: value}) printed in one line (None where not found)."""
    w = None
    if re.search(r"omega\s*->\s*0\b|omega\s*=\s*0(?:\.0*)?\s*\(DC\)", line):
        w = 0.0
    elif re.search(r"omega\s*->\s*inf", line):
        w = math.inf
    else:
        m = re.search(r"omega\s*=\s*(" + _NUM + ")", line) or re.search(r"(" + _NUM + r")\s*rad/s", line)
        if m:
            w = float(m.group(1))
    params = {}
    for k in names:
        m = re.search(r"(?<![A-Za-z_])" + re.escape(k) + r"\s*=\s*(" + _NUM + ")", line)
        if m:
            params[k] = float(m.group(1))
    return w, params


@pytest.mark.parametrize("t", CLI_TRAPS)
def test_cli_verify_names_frequency_and_plant(t, tmp_path_factory):
    """The printed output says where: some line naming the violated spec gives a frequency and the
    plant's parameters, and the brute force confirms that this plant violates the spec there."""
    rc, out, _ = _cli_verify(t.name, tmp_path_factory)
    names = [k for k, (lo, hi) in t.parameters.items() if hi > lo]
    for viol in t.violations:
        places = []
        for ln in out.splitlines():
            if viol.kind not in ln:
                continue
            w, params = _printed_place(ln, names)
            if w is not None and set(params) == set(names):
                places.append((w, params))
        assert places, f"no line names a frequency and the plant ({', '.join(names)}) of {viol.kind}:\n{out}"
        margins = [_margin_at(t, viol.spec, w, p) for w, p in places]
        assert max(margins) > 0, (places, margins)


# ----------------------------------------------------------------------------- synthesize
def _synthesize(t: Trap):
    return qft.synthesize(t.templates(), t.qft_specs(), t.controller_structure(), raise_on_failure=False)


def _tf_coefficients(G) -> tuple[list[float], list[float]]:
    return (np.asarray(G.num[0][0], float).tolist(), np.asarray(G.den[0][0], float).tolist())


def _synthesize_in_process(name: str) -> dict:
    """The outcome of synthesize on trap ``name``, with the work it did (starts, solves, rounds)."""
    t = trap(name)
    res = qft.synthesize(t.templates(), t.qft_specs(), t.controller_structure(), raise_on_failure=False)
    return {"success": bool(res.success), "status": getattr(res.status, "value", str(res.status)),
            "message": str(res.message), "n_starts": res.n_starts, "n_solves": res.n_solves,
            "rounds": res.rounds, "proof": res.proof}


@pytest.mark.parametrize("t", IMPOSSIBLE, ids=[t.name for t in IMPOSSIBLE])
def test_synthesize_fails_fast_on_an_impossible_limit(t):
    """(f)(i): |S| <= 0.5 cannot hold as omega -> inf; (f)(ii): |T| <= 0.9 cannot hold as omega -> 0.

    Reported as infeasible before any solve (no start, no solve, no round: the answer costs the
    limit check only, on any machine), naming the spec and the limit.
    """
    res = _synthesize_in_process(t.name)
    assert res["success"] is False, res
    assert res["status"] == "infeasible", res
    kind = "sensitivity" if t.infeasible_limit == "inf" else "robust_stability"
    assert kind in res["message"], res["message"]
    assert t.infeasible_limit in res["message"], res["message"]
    assert (res["n_starts"], res["n_solves"], res["rounds"]) == (0, 0, 0), res
    assert res["proof"], res


@pytest.mark.slow
@pytest.mark.parametrize("t", FEASIBLE, ids=[t.name for t in FEASIBLE])
def test_synthesize_result_passes_the_brute_force(t):
    """Either a failure or a controller that passes the independent brute-force check."""
    res = _synthesize(t)
    if not res.success:
        return
    assert res.controller is not None
    r = t.brute(controller=_tf_coefficients(res.controller))
    assert r.stable is True, (res.controller, r.max_real_pole, r.worst_pole_params)
    assert r.worst_margin_db <= 1e-3, (res.controller, r.specs)
