"""Background jobs of a studio session, tagged with the design state they belong to.

One :class:`JobRunner` per browser session runs verifications, syntheses, sweeps and prefilter
designs away from the page's event loop. Every job carries a ``tag`` (the
:class:`~qftopt.studio.state.DesignState` version it was started for) and ends in exactly one
:class:`JobResult` with status ``"done"``, ``"failed"`` or ``"cancelled"``; a result whose tag is not
the runner's current tag (:meth:`JobRunner.set_current`) when it ends is flagged ``stale`` — the page
shows a result only if ``result.tag`` is the version it shows (:meth:`JobResult.is_current`).

Two kinds of workers:

- ``"thread"`` (default for verification and anything short): a thread of the session (one by
  default, so jobs run one after the other). Cancelling a job that has not started means it never
  runs; a running one is told through its ``progress`` callback (the next call raises), and its
  result is discarded in any case — a function that never calls ``progress`` runs to its end.
- ``"process"`` (default for ``synthesize``, ``sweep`` and ``prefilter``): a child process of its own
  (``forkserver`` start, ``qftopt`` preloaded, so a start costs a fork, not the imports), leading its
  own process group. Cancelling kills the group (SIGKILL) and waits for it: the synthesis and any
  pool it started (``order_sweep``'s) stop consuming CPU at once, wherever they are. Cancellation
  through the ``progress`` callback alone cannot promise that: the synthesis calls it only between
  steps (the global phase's scans and an IPOPT iteration are not interruptible), so the process is
  the mechanism for the long jobs. Function and arguments must be picklable (module-level functions
  such as :func:`qftopt.synthesize`); progress arguments and the result come back through a pipe.

Callbacks (``on_done(result)``, ``on_progress(*args)``) run through the runner's ``dispatch``
(default: called directly, from a worker or monitor thread): a Panel/Bokeh page passes e.g.
``dispatch=lambda f: doc.add_next_tick_callback(f)`` so they run on the page's event loop.

Examples
--------
>>> import math
>>> runner = JobRunner()
>>> job = runner.submit("compute", math.sqrt, 2.0, tag=3)
>>> r = runner.wait(job)
>>> r.status, round(r.value, 6), r.tag, r.is_current(3)
('done', 1.414214, 3, True)
>>> runner.shutdown()
"""
from __future__ import annotations

import atexit
import itertools
import multiprocessing as mp
import os
import signal
import threading
import time
import traceback
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable

from ..exceptions import InputError

__all__ = ["JobRunner", "JobResult", "JobCancelled", "DEFAULT_WORKERS", "STATUSES", "group_alive"]

#: the worker of each job kind when ``submit`` is not told (other kinds: ``"thread"``)
DEFAULT_WORKERS = {"synthesize": "process", "sweep": "process", "prefilter": "process"}
#: the statuses a job ends with
STATUSES = ("done", "failed", "cancelled")
#: imported once by the forkserver, so that a process job starts with them loaded (a missing one is skipped)
_PRELOAD = ["qftopt", "control", "qftopt.synthesis", "qftopt.synthesis.ipopt", "qftopt.verify", "qftopt.sweep",
            "qftopt.prefilter", "qftopt.design_file", "casadi"]


class JobCancelled(Exception):
    """Raised by a thread job's ``progress`` callback once the job is cancelled (the job should let it pass)."""


@dataclass(frozen=True)
class JobResult:
    """How a job ended.

    Attributes
    ----------
    kind : str
    tag : int or None
        The state version the job was started for.
    status : str
        ``"done"``, ``"failed"`` or ``"cancelled"``.
    value : object
        The function's return value (``"done"`` only; else None).
    message : str
        ``"failed"``: the error's first line; ``"cancelled"``: why; ``"done"``: empty.
    job_id : int
        The id :meth:`JobRunner.submit` returned.
    stale : bool
        The runner's current tag was not ``tag`` when the job ended (the page must not show it as current).
    detail : str
        The traceback of a failure.
    """

    kind: str
    tag: Any
    status: str
    value: Any = None
    message: str = ""
    job_id: int = 0
    stale: bool = False
    detail: str = ""

    def is_current(self, version: Any) -> bool:
        """Whether the result belongs to ``version`` (the state shown).

        Examples
        --------
        >>> JobResult("verify", 4, "done").is_current(5)
        False
        """
        return self.tag == version


class _Job:
    """A job's mutable bookkeeping (private to the runner)."""

    def __init__(self, job_id: int, kind: str, tag: Any, worker: str, on_done: Callable | None,
                 on_progress: Callable | None) -> None:
        self.job_id, self.kind, self.tag, self.worker = job_id, kind, tag, worker
        self.on_done, self.on_progress = on_done, on_progress
        self.cancelled = threading.Event()
        self.finished = threading.Event()
        self.result: JobResult | None = None
        self.future: Any = None
        self.process: Any = None
        self.lock = threading.Lock()


_RUNNERS: "weakref.WeakSet[JobRunner]" = weakref.WeakSet()


@atexit.register
def _kill_all_workers() -> None:
    """At exit, kill every worker process still running (a non-daemon child would hold the exit up)."""
    for runner in list(_RUNNERS):
        runner.shutdown()


def _child_main(conn: Any, fn: Callable, args: tuple, kwargs: dict, progress_arg: str | None) -> None:
    """The process worker: lead a process group, run ``fn``, send progress and the outcome through ``conn``."""
    try:
        os.setpgid(0, 0)
    except OSError:  # pragma: no cover - already a group leader
        pass

    def report(*a: Any) -> None:
        try:
            conn.send(("progress", a))
        except Exception:          # an argument that does not pickle: send its text
            conn.send(("progress", tuple(repr(x) for x in a)))

    kw = dict(kwargs)
    if progress_arg is not None:
        kw[progress_arg] = report
    try:
        value = fn(*args, **kw)
    except BaseException as exc:  # noqa: BLE001 - everything is reported to the parent
        conn.send(("failed", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
        return
    try:
        conn.send(("done", value))
    except Exception as exc:       # noqa: BLE001
        conn.send(("failed", f"the result could not be sent back from the worker process: {exc}", ""))


class JobRunner:
    """The background jobs of one session.

    Parameters
    ----------
    dispatch : callable, optional
        ``dispatch(f)`` runs the zero-argument callable ``f`` where callbacks must run (the page's event
        loop); default: ``f()`` at once, in the worker's thread.
    threads : int, default 1
        Threads for ``"thread"`` jobs (1: one after the other).
    start_method : str, optional
        Of the process workers: ``"forkserver"`` (default where available, else ``"spawn"``).
    keep : int, default 100
        Ended jobs whose results stay available to :meth:`wait` and :meth:`result` (the oldest are
        forgotten: a session verifies on every release, and each result holds its verification).

    Examples
    --------
    >>> runner = JobRunner()
    >>> runner.set_current(2)
    >>> r = runner.wait(runner.submit("verify", sum, [1, 2], tag=1))
    >>> r.value, r.stale
    (3, True)
    >>> runner.shutdown()
    """

    def __init__(self, *, dispatch: Callable[[Callable[[], None]], Any] | None = None, threads: int = 1,
                 start_method: str | None = None, keep: int = 100) -> None:
        for name, v in (("threads", threads), ("keep", keep)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"JobRunner: {name} = {v!r} must be an integer >= 1")
        self._keep = keep
        methods = mp.get_all_start_methods()
        method = start_method or ("forkserver" if "forkserver" in methods else "spawn")
        if method not in methods:
            raise InputError(f"JobRunner: start method {method!r} is not available here ({', '.join(methods)})")
        self._ctx = mp.get_context(method)
        if method == "forkserver":
            self._ctx.set_forkserver_preload(_PRELOAD)
        self._dispatch = dispatch or (lambda f: f())
        self._threads = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="qftopt-studio-job")
        self._jobs: dict[int, _Job] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._current: Any = None
        self._closed = False
        _RUNNERS.add(self)

    # ----------------------------------------------------------------- state
    @property
    def mp_context(self) -> Any:
        """The multiprocessing context of the process workers (for shared values passed to a job)."""
        return self._ctx

    @property
    def current(self) -> Any:
        """The current tag (the version the page shows), or None."""
        return self._current

    def set_current(self, tag: Any) -> None:
        """Set the current tag: jobs of other tags that end from now on are flagged stale."""
        self._current = tag

    def active(self) -> list[int]:
        """Ids of the jobs not ended yet (pending or running), oldest first."""
        with self._lock:
            return [i for i, j in self._jobs.items() if not j.finished.is_set()]

    def pid(self, job_id: int) -> int | None:
        """The worker process id of a process job (the id of its process group too), else None."""
        with self._lock:
            job = self._jobs.get(job_id)
        return None if job is None or job.process is None else job.process.pid

    def live_processes(self) -> int:
        """How many worker processes are alive."""
        with self._lock:
            procs = [j.process for j in self._jobs.values() if j.process is not None]
        return sum(1 for p in procs if p.is_alive())

    # ----------------------------------------------------------------- submitting
    def submit(self, kind: str, fn: Callable, *args: Any, tag: Any = None, on_done: Callable | None = None,
               on_progress: Callable | None = None, kwargs: dict | None = None, worker: str | None = None,
               progress_arg: str | None = "progress", supersede: bool = False) -> int:
        """Run ``fn(*args, **kwargs)`` in the background; returns the job id.

        Parameters
        ----------
        kind : str
            What it is (``"verify"``, ``"synthesize"``, ``"sweep"``, ``"prefilter"``, ...).
        fn : callable
            For a process worker: picklable (a module-level function).
        tag : object
            The state version the job belongs to.
        on_done : callable, optional
            ``on_done(JobResult)``, once, through ``dispatch``.
        on_progress : callable, optional
            ``on_progress(*args)`` for each call of the ``progress`` callback the job receives as the
            keyword ``progress_arg`` (given only when ``on_progress`` is; ``progress_arg=None``: never).
        kwargs : dict, optional
        worker : {"thread", "process"}, optional
            Default: :data:`DEFAULT_WORKERS` by kind, else ``"thread"``.
        supersede : bool
            Cancel the session's other jobs of the same kind first (a new verification replaces the
            one of an older state).

        Raises
        ------
        InputError
            After :meth:`shutdown`, on an unknown worker, or a process job that cannot be pickled.

        Examples
        --------
        >>> runner = JobRunner()
        >>> runner.wait(runner.submit("x", divmod, 7, 2, tag=0)).value
        (3, 1)
        >>> runner.shutdown()
        """
        if self._closed:
            raise InputError("the job runner is shut down (its session has ended)")
        worker = worker or DEFAULT_WORKERS.get(kind, "thread")
        if worker not in ("thread", "process"):
            raise InputError(f"worker must be 'thread' or 'process', got {worker!r}")
        if supersede:
            self.cancel_kind(kind, message=f"superseded by a newer {kind} job")
        job = _Job(next(self._ids), kind, tag, worker, on_done, on_progress)
        arg = progress_arg if on_progress is not None else None
        with self._lock:
            self._jobs[job.job_id] = job
        try:
            if worker == "thread":
                job.future = self._threads.submit(self._run_thread, job, fn, args, dict(kwargs or {}), arg)
            else:
                self._start_process(job, fn, args, dict(kwargs or {}), arg)
        except Exception:
            with self._lock:
                self._jobs.pop(job.job_id, None)
            raise
        return job.job_id

    def _run_thread(self, job: _Job, fn: Callable, args: tuple, kwargs: dict, progress_arg: str | None) -> None:
        if job.cancelled.is_set():
            return

        def report(*a: Any) -> None:
            if job.cancelled.is_set():
                raise JobCancelled(f"job {job.job_id} ({job.kind}) was cancelled")
            self._progress(job, a)

        if progress_arg is not None:
            kwargs[progress_arg] = report
        try:
            value = fn(*args, **kwargs)
        except JobCancelled:
            self._finish(job, "cancelled", message="cancelled")
        except Exception as exc:  # noqa: BLE001 - reported as the job's failure
            self._finish(job, "failed", message=_first_line(exc), detail=traceback.format_exc())
        else:
            self._finish(job, "done", value=value)

    def _start_process(self, job: _Job, fn: Callable, args: tuple, kwargs: dict, progress_arg: str | None) -> None:
        recv, send = self._ctx.Pipe(duplex=False)
        proc = self._ctx.Process(target=_child_main, args=(send, fn, args, kwargs, progress_arg),
                                 name=f"qftopt-studio-{job.kind}-{job.job_id}")
        try:
            proc.start()
        except Exception as exc:
            recv.close()
            send.close()
            raise InputError(f"{job.kind} job: cannot start its worker process ({type(exc).__name__}: {exc}); "
                             "a process job needs a module-level function and picklable arguments") from exc
        send.close()
        job.process = proc
        threading.Thread(target=self._monitor, args=(job, recv), daemon=True,
                         name=f"qftopt-studio-monitor-{job.job_id}").start()

    def _monitor(self, job: _Job, conn: Any) -> None:
        final = None
        try:
            while True:
                try:
                    msg = conn.recv()
                except (EOFError, OSError):
                    break
                if msg[0] == "progress":
                    if not job.cancelled.is_set():
                        self._progress(job, msg[1])
                else:
                    final = msg
                    break
        finally:
            conn.close()
        job.process.join()
        if job.cancelled.is_set():
            return                                   # cancel() has reported it
        if final is None:
            self._finish(job, "failed", message=f"the worker process ended without a result "
                                                f"(exit code {job.process.exitcode})")
        elif final[0] == "done":
            self._finish(job, "done", value=final[1])
        else:
            self._finish(job, "failed", message=str(final[1]).splitlines()[0] if final[1] else "failed",
                         detail=final[2])

    # ----------------------------------------------------------------- ending
    def _progress(self, job: _Job, args: tuple) -> None:
        cb = job.on_progress
        if cb is not None:
            self._dispatch(lambda: cb(*args))

    def _finish(self, job: _Job, status: str, *, value: Any = None, message: str = "", detail: str = "") -> bool:
        with job.lock:
            if job.finished.is_set():
                return False
            stale = job.tag != self._current if self._current is not None else False
            job.result = JobResult(job.kind, job.tag, status, value if status == "done" else None, message,
                                   job.job_id, stale, detail)
            self._forget_old(job.job_id)
            job.finished.set()
        cb = job.on_done
        if cb is not None:
            res = job.result
            self._dispatch(lambda: cb(res))
        return True

    def _forget_old(self, ending: int) -> None:
        """Drop the oldest ended jobs beyond ``keep`` (``ending``: the job being ended now counts as ended)."""
        with self._lock:
            ended = [i for i, j in self._jobs.items() if j.finished.is_set() or i == ending]
            for i in ended[: max(0, len(ended) - self._keep)]:
                del self._jobs[i]

    def cancel(self, job_id: int, *, message: str = "cancelled") -> bool:
        """Cancel a job: it ends ``"cancelled"`` (reported at once); a process worker is killed first.

        Returns
        -------
        bool
            False if the job had already ended (or is unknown).

        Examples
        --------
        >>> runner = JobRunner()
        >>> j = runner.submit("x", abs, -1, tag=0)
        >>> runner.wait(j).status, runner.cancel(j)
        ('done', False)
        >>> runner.shutdown()
        """
        with self._lock:
            job = self._jobs.get(job_id)
        if job is None or job.finished.is_set():
            return False
        job.cancelled.set()
        if job.future is not None:
            job.future.cancel()
        if job.process is not None:
            _kill_group(job.process)
        return self._finish(job, "cancelled", message=message)

    def cancel_kind(self, kind: str, *, message: str = "cancelled") -> list[int]:
        """Cancel every active job of ``kind``; returns their ids."""
        with self._lock:
            ids = [i for i, j in self._jobs.items() if j.kind == kind and not j.finished.is_set()]
        return [i for i in ids if self.cancel(i, message=message)]

    def wait(self, job_id: int, timeout: float | None = None) -> JobResult:
        """Block until the job ends and return its result (for scripts and tests; a page uses ``on_done``).

        Raises
        ------
        InputError
            An unknown job, or ``timeout`` seconds passed first.
        """
        with self._lock:
            job = self._jobs.get(job_id)
        if job is None:
            raise InputError(f"no job {job_id!r} in this session")
        if not job.finished.wait(timeout):
            raise InputError(f"job {job_id} ({job.kind}) has not ended after {timeout} s")
        assert job.result is not None
        return job.result

    def result(self, job_id: int) -> JobResult | None:
        """The job's result, or None while it runs."""
        with self._lock:
            job = self._jobs.get(job_id)
        return None if job is None else job.result

    def shutdown(self) -> None:
        """End the session: cancel every job (killing the worker processes) and stop the threads.

        Called when the tab closes; :meth:`submit` refuses new jobs afterwards. Idempotent.
        """
        self._closed = True
        for job_id in self.active():
            self.cancel(job_id, message="the session ended")
        self._threads.shutdown(wait=False, cancel_futures=True)
        _RUNNERS.discard(self)


def group_alive(pgid: int) -> bool:
    """Whether a process of group ``pgid`` is still running (zombies, which use no CPU, do not count).

    Examples
    --------
    >>> group_alive(os.getpgid(0))
    True
    """
    proc = "/proc"
    if os.path.isdir(proc):
        for name in os.listdir(proc):
            if not name.isdigit():
                continue
            try:
                with open(f"{proc}/{name}/stat", "rb") as fh:
                    fields = fh.read().rsplit(b")", 1)[1].split()
            except (OSError, IndexError):
                continue
            if len(fields) > 2 and int(fields[2]) == pgid and fields[0] not in (b"Z", b"X"):
                return True
        return False
    try:                                           # pragma: no cover - systems without /proc
        os.killpg(pgid, 0)
    except ProcessLookupError:                     # pragma: no cover
        return False
    return True                                    # pragma: no cover


def _kill_group(proc: Any) -> None:
    """SIGKILL the worker's process group (it leads one: its own pool dies with it), reap the worker and
    wait (at most ~10 s) until no process of the group runs."""
    pid = proc.pid
    grouped = False
    if pid is not None:
        try:
            grouped = os.getpgid(pid) == pid
            if grouped:
                os.killpg(pid, signal.SIGKILL)
            else:                                  # not yet its own group leader: the process alone
                proc.kill()
        except (ProcessLookupError, PermissionError, OSError):
            proc.kill()
    proc.join()
    if grouped:
        for _ in range(2000):
            if not group_alive(pid):
                break
            time.sleep(0.005)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    first = text.splitlines()[0] if text else ""
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__
