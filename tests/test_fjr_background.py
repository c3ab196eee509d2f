"""The case study's background work: the order sweep on the pool beside the caller gives the same
points as the sweep run in place (controllers to the last digit, statuses, sine metrics)."""
from __future__ import annotations

import concurrent.futures as cf

import pytest


@pytest.mark.slow
def test_background_sweep_equals_the_sweep_run_in_place():
    from qftopt.fjr import paper_problem
    from qftopt.fjr.sweep_study import BackgroundSweep, sweep_study

    ts, specs = paper_problem()
    orders = "1/1,2/2"
    here = sweep_study(ts, specs, lambda m: None, orders=orders)
    with cf.ProcessPoolExecutor(2) as ex:
        bg = BackgroundSweep(ts, specs, ex, orders=orders)
        ts.response_fn(ts.omega * 1.01)          # the caller keeps filling its own LTIE cache meanwhile
        lines: list[str] = []
        there = sweep_study(ts, specs, lines.append, executor=ex, background=bg)
    assert len(lines) == 3 and lines[-1].startswith("  sweep: ")
    a, b = here["sweep"]["points"], there["sweep"]["points"]
    assert [(p["zeros"], p["poles"], p["status"]) for p in a] == [(p["zeros"], p["poles"], p["status"]) for p in b]
    for p, q in zip(a, b):
        assert p["controller"] == q["controller"]
    assert here["sine"] == there["sine"]
