"""The synthesis driver: options honoured exactly (max_refinements, time_limit), progress
heartbeats, the single-frequency spec regression of the IPOPT backend, and a bounded
crossover-objective run."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

import qftopt as qft
from qftopt.exceptions import InputError, SynthesisError
from qftopt.problem import DesignProblem
from qftopt.synthesis import BACKENDS, OPTIONS, Status, SynthesisResult
from qftopt.synthesis.ipopt import IpoptModel, _take
from qftopt.synthesis.settings import Settings

from problems import tolerance_tf


def _example2():
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    return pr.templates, pr.specs


def _small_servo():
    """k/(s (s+a)), a 3 x 3 template grid: a fast problem (well under a second)."""
    p = qft.UncertainPlant.from_expression("k/(s*(s+a))", {"k": (1, 5), "a": (1, 3)}, nominal={"k": 1, "a": 1})
    return qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=3)


class _Recorder:
    """A progress callback that keeps (time, message)."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self.items: list[tuple[float, str]] = []

    def __call__(self, msg: str) -> None:
        assert isinstance(msg, str) and "\n" not in msg
        self.items.append((time.perf_counter(), msg))

    def count(self, word: str) -> int:
        return sum(word in m for _, m in self.items)

    def max_gap(self, t_end: float) -> float:
        ts = [self.t0] + [t for t, _ in self.items] + [t_end]
        return max(b - a for a, b in zip(ts, ts[1:]))


# --------------------------------------------------------------------- public API
def test_public_api_and_option_defaults_are_unchanged():
    assert qft.synthesize is qft.synthesis.synthesize
    assert qft.Status is Status and qft.SynthesisResult is SynthesisResult
    assert BACKENDS == ("ipopt", "convex")
    defaults = {k: v for k, (v, _) in OPTIONS.items()}
    assert defaults == {"n_starts": 3, "presolve": True, "global_phase": True, "polish": 1, "rescue": 1, "fallback": True, "max_rounds": 8,
                        "max_refinements": 3,
                        "per_decade": 20.0, "backoff_db": 1e-2, "explore_pairs": True, "stability": True,
                        "verify_candidates": 3, "ipopt": None, "convex": None, "verify": None, "pool_tol_db": 1e-6,
                        "root_range": (1e-2, 10.0), "time_limit": None, "progress_interval": 2.0}
    s = Settings.from_options(None, objective="hf_gain", backend="ipopt")
    assert (s.max_refinements, s.time_limit, s.per_decade, s.root_range) == (3, None, 20.0, (0.01, 10.0))


@pytest.mark.parametrize("options, match", [({"n_start": 2}, "unknown synthesis option"),
                                            ({"time_limit": -1.0}, "time_limit"),
                                            ({"time_limit": float("nan")}, "time_limit"),
                                            ({"max_refinements": -1}, "max_refinements"),
                                            ({"progress_interval": 0}, "progress_interval")])
def test_bad_options_raise(options, match):
    ts = _small_servo()
    with pytest.raises(InputError, match=match):
        qft.synthesize(ts, [qft.RobustStability(1.2)], qft.ControllerStructure(1, 1), options=options)


# ------------------------------------------------------------- max_refinements
@pytest.mark.parametrize("max_refinements, objective", [(0, "hf_gain"), (1, "hf_gain"), (2, "hf_gain"),
                                                         (3, "hf_gain"), (2, "crossover"), (2, "noise")])
def test_max_refinements_is_a_limit_for_the_whole_call(max_refinements, objective):
    # a verification that asks for 1 dB of room where the pool leaves 0.01 dB: every candidate
    # fails, every refinement is used, and the limit holds over all candidates together
    ts = _small_servo()
    specs = [qft.RobustStability(1.2), qft.Sensitivity(0.5, omega=[0.1])]
    rec = _Recorder()
    res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1), objective=objective, raise_on_failure=False,
                         progress=rec, options={"max_refinements": max_refinements, "verify": {"tol_db": -1.0}})
    assert res.status is Status.VERIFICATION_FAILED and not res.success
    assert res.refinements == max_refinements
    # the refinements announced (the heartbeats of a loaded machine also name the refinement running)
    assert rec.count(f"(of at most {max_refinements})") == max_refinements
    assert rec.count("verifying candidate") >= 1
    assert res.to_dict()["refinements"] == max_refinements


@pytest.mark.slow
def test_crossover_objective_stays_within_max_refinements():
    # the mechanism of the reported 150 s run: candidates failing verification again and again.
    # Before: max_refinements per candidate (here 6 refinements) with the pool density doubling
    # with the *global* count (20 * 2**6 per decade: 6561 pool frequencies, 10 s per IPOPT solve).
    templates, specs = _example2()
    t0 = time.perf_counter()
    res = qft.synthesize(templates, specs, qft.ControllerStructure(1, 2), objective="crossover",
                         raise_on_failure=False, options={"verify": {"tol_db": -0.02}})
    wall = time.perf_counter() - t0
    assert res.refinements <= 3
    assert res.status is Status.VERIFICATION_FAILED
    assert wall < 60.0


# ------------------------------------------------------------------- time_limit
@pytest.mark.parametrize("limit", [0.0, 0.05, 0.5])
def test_tiny_time_limit_returns_quickly_with_max_iter(limit):
    templates, specs = _example2()
    rec = _Recorder()
    t0 = time.perf_counter()
    res = qft.synthesize(templates, specs, qft.ControllerStructure(1, 2), raise_on_failure=False, progress=rec,
                         options={"time_limit": limit})
    wall = time.perf_counter() - t0
    assert wall < limit + 3.0
    assert res.success or res.status is Status.MAX_ITER
    if not res.success:
        assert "time limit" in res.message and "not started:" in res.message
        assert res.timings["total_s"] > 0
        assert rec.count("time limit reached") == 1


def test_time_limit_failure_raises_carrying_the_result():
    templates, specs = _example2()
    with pytest.raises(SynthesisError, match="time limit") as err:
        qft.synthesize(templates, specs, qft.ControllerStructure(1, 2), options={"time_limit": 0.0})
    assert err.value.result.status is Status.MAX_ITER


def test_time_limit_stops_ipopt_and_later_work():
    # the IPOPT-only path (long solves): the limit lands inside an IPOPT run, which stops there
    templates, specs = _example2()
    t0 = time.perf_counter()
    res = qft.synthesize(templates, specs, qft.ControllerStructure(1, 2), raise_on_failure=False,
                         options={"time_limit": 1.0, "presolve": False})
    wall = time.perf_counter() - t0
    assert wall < 1.0 + 2.5
    assert res.success or res.status is Status.MAX_ITER


def test_a_generous_time_limit_changes_nothing():
    ts = _small_servo()
    specs = [qft.RobustStability(1.2), qft.Sensitivity(0.5, omega=[0.1])]
    a = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1))
    b = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1), options={"time_limit": 600.0},
                       progress=lambda m: None)
    assert a.success and b.success and a.status == b.status
    assert abs(a.hf_gain_db - b.hf_gain_db) < 1e-9


def test_ipopt_model_stops_at_its_deadline():
    ts = _small_servo()
    prob = DesignProblem(ts, [qft.RobustStability(1.2)], qft.ControllerStructure(1, 1))
    x0 = prob.structure.spread_start(0.05, 30.0, gain=1.0)
    model = IpoptModel(prob, prob.initial_active(x0), x0, deadline=time.perf_counter() - 1.0)
    t0 = time.perf_counter()
    out = model.solve(x0, elastic=True)
    assert time.perf_counter() - t0 < 1.0
    assert out.status == "max_iter" and "Time_Limit" in out.ipopt_status


# --------------------------------------------------------------------- progress
def test_progress_is_reported_at_least_every_interval():
    # the IPOPT multistart from raw starts has solves of a second or more: heartbeats from inside IPOPT
    templates, specs = _example2()
    rec = _Recorder()
    res = qft.synthesize(templates, specs, qft.ControllerStructure(1, 2), raise_on_failure=False, progress=rec,
                         options={"presolve": False, "n_starts": 2, "progress_interval": 0.5})
    t_end = time.perf_counter()
    assert res.success
    # 0.5 s asked; model builds, the global phase's scans and one verification are not interruptible, so
    # the gap is bounded loosely (a run without heartbeats would show one gap as long as the call)
    assert rec.max_gap(t_end) < 15.0
    assert all(m.rstrip().endswith(" s]") for _, m in rec.items)   # elapsed time in every message
    assert rec.count("IPOPT iteration") >= 1                       # heartbeats inside long solves
    assert rec.count("verifying candidate") >= 1 and rec.count("verified:") == 1


def test_heartbeat_names_variant_round_and_best_objective():
    from qftopt.synthesis.context import RunContext

    msgs: list[str] = []
    ctx = RunContext(Settings.from_options({"progress_interval": 1e-9}, objective="hf_gain", backend="ipopt"),
                     progress=msgs.append)
    ctx.note_objective(14.8)
    ctx.doing("IPOPT multistart, 1/2 (0 zero / 1 pole pairs): round 2, point 1/3")
    time.sleep(1e-3)
    ctx.ipopt_iteration(57, 15.2)
    assert "round 2" in msgs[-1] and "IPOPT iteration 57" in msgs[-1] and "best objective so far 14.8" in msgs[-1]


# ------------------------------------------------------ single-frequency specs
def test_take_gives_columns_for_every_casadi_symbol_size():
    import casadi as ca

    for Sym in (ca.SX, ca.MX):
        for n in (1, 3):
            v = Sym.sym("v", n)
            assert _take(v, np.array([0, 0, 0])).shape == (3, 1)
            assert _take(v, [n - 1]).shape == (1, 1)
        with pytest.raises(ValueError):
            _take(Sym.sym("r", 1, 3), [0])


@pytest.mark.parametrize("objective", ["hf_gain", "crossover", "noise"])
@pytest.mark.parametrize("mapped", [False, True])
def test_ipopt_model_with_specs_on_one_frequency(objective, mapped):
    # a tracking spec on one frequency (1x1 t_max/t_min) and a closed-loop spec there too (one
    # active frequency: 1x1 log-response symbols)
    ts = _small_servo()
    Tl, Tu = tolerance_tf()
    for specs in ([qft.RobustStability(1.2), qft.Tracking(Tl, Tu, omega=[1.0])],
                  [qft.Sensitivity(2.0, omega=[1.0])],
                  [qft.Sensitivity(2.0, omega=[1.0]), qft.Tracking(Tl, Tu, omega=[1.0])]):
        prob = DesignProblem(ts, specs, qft.ControllerStructure(1, 1), objective)
        x0 = prob.structure.spread_start(0.05, 30.0, gain=1.0)
        model = IpoptModel(prob, prob.initial_active(x0), x0, mapped=mapped)
        out = model.solve(x0, elastic=True)
        assert np.all(np.isfinite(out.x)) and out.status in ("optimal", "optimal_inaccurate", "infeasible",
                                                             "max_iter")


@pytest.mark.parametrize("presolve", [True, False])
def test_single_frequency_tracking_spec_synthesizes(presolve):
    # regression: the IPOPT backend crashed ("x is 2x1, while y is 1x2") on Tracking(omega=[1.0])
    ts = _small_servo()
    Tl, Tu = tolerance_tf()
    specs = [qft.RobustStability(1.2), qft.Tracking(Tl, Tu, omega=[1.0])]
    res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1), options={"presolve": presolve})
    assert res.success and res.verification.success


@pytest.mark.slow
def test_example2_with_single_frequency_tracking():
    templates, specs = _example2()
    specs = [qft.Tracking(s.lower, s.upper, omega=[1.0]) if isinstance(s, qft.Tracking) else s for s in specs]
    for presolve in (True, False):
        res = qft.synthesize(templates, specs, qft.ControllerStructure(1, 2), options={"presolve": presolve})
        assert res.success


# ------------------------------------------------------- the crossover objective
@pytest.mark.slow
def test_crossover_objective_on_example2_is_bounded():
    # reported: past 150 s through 5 refinements. Measured now: 1-2 s when the pre-solve finds feasible
    # points, 7-9 s through the IPOPT multistart (with multithreaded BLAS, see the report)
    templates, specs = _example2()
    rec = _Recorder()
    t0 = time.perf_counter()
    res = qft.synthesize(templates, specs, qft.ControllerStructure(1, 2), objective="crossover", progress=rec)
    wall = time.perf_counter() - t0
    assert res.success and res.refinements <= 3
    assert wall < 60.0
    assert math.isfinite(res.crossover) and res.crossover > 0
    assert rec.max_gap(time.perf_counter()) < 5.0
    # the crossover design crosses over lower than the hf_gain design of the same problem (4.88 rad/s)
    assert res.crossover < 4.88


def test_crossover_objective_on_a_small_problem_is_quick():
    ts = _small_servo()
    specs = [qft.RobustStability(1.2), qft.Sensitivity(0.5, omega=[0.1])]
    t0 = time.perf_counter()
    res = qft.synthesize(ts, specs, qft.ControllerStructure(1, 1), objective="crossover")
    assert time.perf_counter() - t0 < 20.0
    assert res.success and res.refinements <= 3 and res.objective == "crossover"


def test_example2_1_2_reaches_the_best_known_design_with_the_complex_pole_variant():
    """Example 2, 1/2: the best verified design known is 128.85 dB, in the complex-pole variant (the
    SLSQP pre-solve from the three local starts misses that variant; the global phase's placements and
    the IPOPT rescue reach it). Asserted on the final design only, so it holds on every machine."""
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    res = qft.synthesize(pr.templates, pr.specs, qft.ControllerStructure(1, 2))
    assert res.success and res.verification.success and res.verification.stable
    assert res.hf_gain_db <= 128.85 + 0.01
    assert res.structure.pole_pairs == 1


def test_without_a_time_limit_no_result_depends_on_the_clock(monkeypatch):
    """No wall-clock budget without ``time_limit``: with a clock that jumps 1000 s at every reading
    (as on a machine a million times slower), the design is the same, to the last bit."""
    ts = _small_servo()
    specs = [qft.RobustStability(1.2), qft.Sensitivity(0.5, omega=[0.1])]
    st = qft.ControllerStructure(1, 1)
    ref = qft.synthesize(ts, specs, st)
    real = time.perf_counter
    ticks = iter(range(1, 10**9))

    def slow_clock() -> float:
        return real() + 1000.0 * next(ticks)

    monkeypatch.setattr(time, "perf_counter", slow_clock)
    slow = qft.synthesize(ts, specs, st)
    monkeypatch.setattr(time, "perf_counter", real)
    assert ref.success and slow.success and slow.status == ref.status
    assert slow.structure == ref.structure and np.array_equal(slow.params, ref.params)
    assert slow.timings["total_s"] > 1000.0     # the clock did jump


def test_ipopt_gets_a_deadline_only_from_an_explicit_time_limit():
    import inspect

    from qftopt.synthesis.context import RunContext
    from qftopt.synthesis.cutting_planes import make_model, run_ipopt

    assert "budget_s" not in inspect.signature(run_ipopt).parameters
    ts = _small_servo()
    prob = DesignProblem(ts, [qft.RobustStability(1.2)], qft.ControllerStructure(1, 1))
    x0 = prob.structure.spread_start(0.05, 30.0, gain=1.0)
    for limit, has in ((None, False), (600.0, True)):
        ctx = RunContext(Settings.from_options({"time_limit": limit}, objective="hf_gain", backend="ipopt"))
        model = make_model(ctx, prob, prob.initial_active(x0), x0, prob.initial_stability_plants(), mapped=True)
        assert (model._callback is not None) is has
