"""Same inputs, same design: the results do not depend on the load of the machine.

Every budget of qftopt's searches is counted in iterations, rounds or evaluations, never
in seconds (unless the caller sets ``time_limit``). These tests run the same calls on an
idle machine and with CPU-burning processes on every core, and ask for identical results
(1e-9 relative): a budget in seconds would give a slower machine fewer iterations and, at
a knife-edge between basins, another local optimum.
"""
from __future__ import annotations

import multiprocessing as mp
import os
from contextlib import contextmanager

import numpy as np
import pytest

import qftopt as qft


def _burn(stop) -> None:  # pragma: no cover - runs in a child process
    x = 0.0
    while not stop.is_set():
        for i in range(20000):
            x += (i % 7) * 1e-9


@contextmanager
def cpu_burners(n: int | None = None):
    """``n`` processes (default: one per core) spinning until the block ends."""
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    procs = [ctx.Process(target=_burn, args=(stop,), daemon=True) for _ in range(n or os.cpu_count() or 2)]
    for p in procs:
        p.start()
    try:
        yield procs
    finally:
        stop.set()
        for p in procs:
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()


def _coeffs(tf) -> np.ndarray:
    num = np.atleast_1d(np.squeeze(tf.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(tf.den[0][0])).astype(float)
    return np.concatenate([num / den[0], den / den[0]])


def assert_same_tf(a, b, rtol: float = 1e-9) -> None:
    ca, cb = _coeffs(a), _coeffs(b)
    assert ca.shape == cb.shape, f"different orders: {a} vs {b}"
    scale = np.maximum(np.abs(ca), np.abs(cb))
    assert np.all(np.abs(ca - cb) <= rtol * scale + 1e-300), f"{a}\nvs\n{b}"


def test_burners_load_every_core():
    """The load is real: the burner processes run while the block runs."""
    with cpu_burners() as procs:
        assert procs and all(p.is_alive() for p in procs)
    assert not any(p.is_alive() for p in procs)


def _example2(zeros: int, poles: int):
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    return pr.templates, list(pr.specs), qft.ControllerStructure(zeros, poles)


def _design_and_prefilter():
    ts, specs, st = _example2(1, 2)
    res = qft.synthesize(ts, specs, st)
    track = next(s for s in specs if isinstance(s, qft.Tracking))
    pre = qft.synthesize_prefilter(ts, res.controller, track, qft.PrefilterStructure(0, 2))
    return res, pre


def test_synthesis_and_prefilter_identical_under_cpu_load():
    """Example 2 1/2 (the case whose design once depended on the machine) and its prefilter: idle and
    with every core busy, the same controller and prefilter to 1e-9 relative."""
    idle_res, idle_pre = _design_and_prefilter()
    with cpu_burners():
        busy_res, busy_pre = _design_and_prefilter()
    assert idle_res.success and busy_res.success
    assert_same_tf(idle_res.controller, busy_res.controller)
    assert idle_res.hf_gain == pytest.approx(busy_res.hf_gain, rel=1e-9)
    assert idle_pre.success and busy_pre.success
    assert_same_tf(idle_pre.prefilter, busy_pre.prefilter)


def test_reference_prefilter_identical_under_cpu_load():
    """The time-domain prefilter (an LP on a simulated family) is the same idle and busy."""
    import control

    plants = [control.tf([k], [1.0, a, 0.0]) for k in (1.0, 2.0) for a in (0.5, 1.5)]
    g = control.tf([10.0, 10.0], [0.05, 1.0])
    ref = qft.ReferenceSignal(1.0, 1.0)
    idle = qft.reference_prefilter(plants, g, 0.05, reference=ref, t_final=10.0)
    with cpu_burners():
        busy = qft.reference_prefilter(plants, g, 0.05, reference=ref, t_final=10.0)
    assert idle.success and busy.success
    assert_same_tf(idle.prefilter, busy.prefilter)
    assert idle.u_inf == pytest.approx(busy.u_inf, rel=1e-9)


def test_synthesis_in_a_worker_thread_equals_the_main_thread():
    """The servo 1/2 (a knife-edge: with a threaded BLAS its design fails verification) run in the
    main thread and then in a worker thread: the one-BLAS-thread limit holds in both."""
    import concurrent.futures as cf

    p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    ts = qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4)
    specs = [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])]
    run = lambda: qft.synthesize(ts, specs, qft.ControllerStructure(1, 2), raise_on_failure=False)  # noqa: E731
    main = run()
    with cf.ThreadPoolExecutor(1) as ex:
        worker = ex.submit(run).result()
    assert main.status == worker.status and main.success
    assert_same_tf(main.controller, worker.controller)


def test_concurrent_syntheses_in_threads_keep_one_blas_thread_each():
    """Two syntheses on a thread pool: the BLAS limit is process-wide and counted, so the first call
    to finish does not give the second a threaded BLAS in mid-solve (its iterates would then depend
    on timing); both equal the serial design."""
    import concurrent.futures as cf

    from threadpoolctl import threadpool_info

    blas = lambda: [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]  # noqa: E731
    ts, specs, _ = _example2(1, 1)
    structures = [qft.ControllerStructure(1, 1), qft.ControllerStructure(0, 1)]
    serial = [qft.synthesize(ts, specs, st, raise_on_failure=False) for st in structures]
    with cpu_burners(), cf.ThreadPoolExecutor(2) as ex:
        threaded = list(ex.map(lambda st: qft.synthesize(ts, specs, st, raise_on_failure=False), structures))
    for a, b in zip(serial, threaded):
        assert a.status == b.status
        if a.success:
            assert_same_tf(a.controller, b.controller)
    # (the BLAS thread count is restored by the last call to leave; OpenBLAS ignores a raise of its
    # thread count made from a worker thread, so it is not asserted here)
    assert all(n >= 1 for n in blas())


def test_order_sweep_identical_under_cpu_load():
    """A small sweep (serial, so the burners compete with the solves) gives the same points."""
    import concurrent.futures as cf

    ts, specs, _ = _example2(1, 1)
    orders = [(1, 1), (1, 2)]     # two chains (relative degrees 0 and 1), one structure each
    with cf.ThreadPoolExecutor(1) as ex:
        idle = qft.order_sweep(ts, specs, orders, executor=ex, prefilter=None, limit_poles=None)
    with cpu_burners(), cf.ThreadPoolExecutor(1) as ex:
        busy = qft.order_sweep(ts, specs, orders, executor=ex, prefilter=None, limit_poles=None)
    for a, b in zip(idle.points, busy.points):
        assert (a.zeros, a.poles, a.status) == (b.zeros, b.poles, b.status)
        if a.success:
            assert_same_tf(a.tf(), b.tf())
