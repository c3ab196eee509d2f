"""Studio jobs: tags and stale results, failures, cancellation that stops the work.

No timed assertions: "the work stopped" is a work counter that does not move once `cancel` has
returned (another job run to its end in between); waits have generous timeouts as safety nets only.
The counters are shared without a lock (a process killed while holding a lock would never release
it): concurrent increments may be lost, but the count never decreases and nothing writes after a kill.
"""
from __future__ import annotations

import concurrent.futures as cf
import os
import threading

import pytest

import qftopt as qft
from qftopt.design_file import verify_design
from qftopt.exceptions import InputError
from qftopt.studio.jobs import JobRunner, group_alive

SAFETY_S = 120.0


# ----------------------------------------------------------------------------- job functions (module level: picklable)
def count_forever(counter, progress=None):
    """Increment ``counter`` forever, reporting the pid (and the count) every 1000 steps."""
    n = 0
    while True:
        counter.value += 1
        n += 1
        if progress is not None and n % 1000 == 1:
            progress(os.getpid(), n)


_SHARED: dict = {}


def _init_shared(counter):  # pragma: no cover - runs in the pool
    _SHARED["c"] = counter


def _pool_worker():  # pragma: no cover - runs in the pool
    counter = _SHARED["c"]
    while True:
        counter.value += 1


def pool_forever(counter, progress=None):
    """Start a process pool whose two workers count forever (what order_sweep's pool does to the CPU)."""
    ex = cf.ProcessPoolExecutor(max_workers=2, initializer=_init_shared, initargs=(counter,))
    for _ in range(2):
        ex.submit(_pool_worker)
    while True:
        if counter.value > 0 and progress is not None:
            progress(os.getpid(), counter.value)
            progress = None


def boom(x):
    raise ValueError(f"bad value {x}\nsecond line")


def square(x, progress=None):
    if progress is not None:
        progress("squaring", x)
    return x * x


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture
def runner():
    r = JobRunner()
    yield r
    r.shutdown()


def test_results_carry_their_tag_and_older_ones_are_stale(runner):
    gate = threading.Event()
    runner.set_current(1)

    def wait_then(x):
        assert gate.wait(SAFETY_S)
        return x

    done = []
    j1 = runner.submit("verify", wait_then, "old", tag=1, on_done=done.append)
    runner.set_current(2)                                  # the page moved on before the job ended
    j2 = runner.submit("verify", wait_then, "new", tag=2, on_done=done.append)
    gate.set()
    r1, r2 = runner.wait(j1, SAFETY_S), runner.wait(j2, SAFETY_S)
    assert (r1.status, r1.value, r1.tag, r1.stale, r1.is_current(2)) == ("done", "old", 1, True, False)
    assert (r2.status, r2.value, r2.tag, r2.stale, r2.is_current(2)) == ("done", "new", 2, False, True)
    assert done == [r1, r2]                                 # on_done once each, in order (one thread)


def test_failures_are_results_and_the_runner_keeps_working(runner):
    r = runner.wait(runner.submit("verify", boom, 3, tag=0), SAFETY_S)
    assert r.status == "failed" and r.message == "ValueError: bad value 3" and "Traceback" in r.detail
    r = runner.wait(runner.submit("synthesize", boom, 4, tag=0), SAFETY_S)       # in a process
    assert r.status == "failed" and r.message == "ValueError: bad value 4" and "boom" in r.detail
    assert runner.wait(runner.submit("verify", square, 5, tag=0), SAFETY_S).value == 25


def test_progress_and_dispatch(runner):
    calls = []
    r2 = JobRunner(dispatch=lambda f: calls.append(("dispatched", f)))
    try:
        j = r2.submit("verify", square, 3, tag=0, on_progress=lambda *a: None, on_done=lambda r: None)
        r2.wait(j, SAFETY_S)
        assert [c[0] for c in calls] == ["dispatched", "dispatched"]          # progress, then done
    finally:
        r2.shutdown()
    seen = []
    r = runner.wait(runner.submit("prefilter", square, 6, tag=0, on_progress=lambda *a: seen.append(a)), SAFETY_S)
    assert r.value == 36 and seen == [("squaring", 6)]                        # from the worker process


def test_cancelled_thread_job_stops_at_its_next_progress_call(runner):
    counter = runner.mp_context.Value("q", 0, lock=False)
    started = threading.Event()
    done = []
    j = runner.submit("verify", count_forever, counter, tag=0, on_progress=lambda *a: started.set(),
                      on_done=done.append)
    assert started.wait(SAFETY_S)
    assert runner.cancel(j) is True
    at_cancel = counter.value
    r = runner.wait(j, SAFETY_S)
    assert r.status == "cancelled" and done == [r]
    # the single job thread is free again only once the cancelled job has returned
    assert runner.wait(runner.submit("verify", square, 2, tag=0), SAFETY_S).value == 4
    after = counter.value
    assert after - at_cancel <= 1000                       # at most up to its next progress call
    assert counter.value == after
    assert runner.cancel(j) is False                       # already ended


def test_pending_thread_job_never_runs_when_cancelled(runner):
    gate = threading.Event()
    ran = []
    j1 = runner.submit("verify", lambda: gate.wait(SAFETY_S), tag=0)
    j2 = runner.submit("verify", lambda: ran.append(1), tag=0)
    assert runner.cancel(j2)
    gate.set()
    runner.wait(j1, SAFETY_S)
    runner.wait(runner.submit("verify", square, 1, tag=0), SAFETY_S)
    assert ran == [] and runner.result(j2).status == "cancelled"


def test_cancelled_process_job_stops_consuming_cpu(runner):
    counter = runner.mp_context.Value("q", 0, lock=False)
    pids = []
    started = threading.Event()
    j = runner.submit("synthesize", count_forever, counter, tag=0,
                      on_progress=lambda pid, n: (pids.append(pid), started.set()))
    assert started.wait(SAFETY_S) and runner.live_processes() == 1 and runner.pid(j) == pids[0]
    assert runner.cancel(j)
    at_cancel = counter.value
    assert runner.result(j).status == "cancelled" and runner.live_processes() == 0
    assert not group_alive(pids[0])
    # another job, run to its end, and the counter has not moved
    assert runner.wait(runner.submit("synthesize", square, 9, tag=0), SAFETY_S).value == 81
    assert counter.value == at_cancel


def test_cancel_kills_the_pool_a_process_job_started(runner):
    counter = runner.mp_context.Value("q", 0, lock=False)
    started = threading.Event()
    pids = []
    j = runner.submit("sweep", pool_forever, counter, tag=0,
                      on_progress=lambda pid, n: (pids.append(pid), started.set()))
    assert started.wait(SAFETY_S)
    runner.cancel(j)
    at_cancel = counter.value
    assert not group_alive(pids[0])                          # the job and its two pool workers
    assert runner.wait(runner.submit("sweep", square, 3, tag=0), SAFETY_S).value == 9
    assert counter.value == at_cancel


def test_supersede_and_shutdown(runner):
    gate = threading.Event()
    j1 = runner.submit("verify", lambda: gate.wait(SAFETY_S), tag=1)
    j2 = runner.submit("verify", square, 4, tag=2, supersede=True)
    assert runner.result(j1).status == "cancelled" and "superseded" in runner.result(j1).message
    gate.set()
    assert runner.wait(j2, SAFETY_S).value == 16
    counter = runner.mp_context.Value("q", 0, lock=False)
    started = threading.Event()
    j3 = runner.submit("synthesize", count_forever, counter, tag=3, on_progress=lambda *a: started.set())
    assert started.wait(SAFETY_S)
    runner.shutdown()
    assert runner.result(j3).status == "cancelled" and runner.live_processes() == 0
    with pytest.raises(InputError, match="shut down"):
        runner.submit("verify", square, 1, tag=4)


def test_old_results_are_forgotten_beyond_keep():
    r = JobRunner(keep=3)
    try:
        ids = [r.submit("verify", square, i, tag=i) for i in range(6)]
        assert r.wait(ids[-1], SAFETY_S).value == 25
        assert [r.result(i) is not None for i in ids] == [False, False, False, True, True, True]
        with pytest.raises(InputError, match="no job"):
            r.wait(ids[0])
    finally:
        r.shutdown()


def test_unpicklable_process_job_is_refused_with_a_message(runner):
    with pytest.raises(InputError, match="module-level function and picklable arguments"):
        runner.submit("synthesize", lambda: 1, tag=0)
    with pytest.raises(InputError, match="worker must be"):
        runner.submit("verify", square, 1, tag=0, worker="gpu")


# ----------------------------------------------------------------------------- the library's own jobs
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
"""


def test_verification_job_equals_verify(runner):
    p = qft.load_problem(qft.examples.path("benchmark_ex2"))
    import control

    G = control.tf([6.0, 30.0], [0.00333, 1.0])
    r = runner.wait(runner.submit("verify", verify_design, p, G, tag=7), SAFETY_S)
    assert r.status == "done" and r.value.worst_margin_db == verify_design(p, G).worst_margin_db


def test_synthesis_in_a_process_returns_the_result_and_a_cancelled_one_stops(runner):
    p = qft.load_problem(SERVO)
    messages = []
    r = runner.wait(runner.submit("synthesize", qft.synthesize, p.templates, p.specs, qft.ControllerStructure(1, 1),
                                  kwargs={"raise_on_failure": False}, tag=1, on_progress=messages.append), SAFETY_S)
    assert r.status == "done" and r.value.success and messages
    direct = qft.synthesize(p.templates, p.specs, qft.ControllerStructure(1, 1))
    assert r.value.hf_gain == pytest.approx(direct.hf_gain, rel=1e-9)
    # the benchmark problem: cancel at its first progress message
    ex2 = qft.load_problem(qft.examples.path("benchmark_ex2"))
    started = threading.Event()
    j = runner.submit("synthesize", qft.synthesize, ex2.templates, ex2.specs, qft.ControllerStructure(2, 3),
                      kwargs={"raise_on_failure": False}, tag=2, on_progress=lambda m: started.set())
    assert started.wait(SAFETY_S)
    pid = runner.pid(j)
    assert group_alive(pid)
    assert runner.cancel(j) and runner.result(j).status == "cancelled" and runner.live_processes() == 0
    assert not group_alive(pid)
