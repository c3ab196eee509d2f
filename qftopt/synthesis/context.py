"""The mutable state of one synthesis run (:class:`RunContext`): timings, counters, the time
limit and progress reporting.

Every step of :func:`~qftopt.synthesis.synthesize` takes the context: it adds
its time to ``timings`` (:meth:`RunContext.timed`), its solves, rounds and
refinements to the counters, asks :meth:`RunContext.out_of_time` before it
starts new work, and reports through :meth:`RunContext.say` (a message that
is always sent) and :meth:`RunContext.heartbeat` (sent only when nothing was
said for ``progress_interval`` seconds: long phases call it often, after every
pre-solve and IPOPT solve and from inside IPOPT at every iteration).
"""
from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

from ..controllers import ControllerStructure
from .settings import Settings

__all__ = ["RunContext", "variant_label"]


def variant_label(structure: ControllerStructure) -> str:
    """``"1/2 (0 zero / 1 pole pairs)"``: a structure variant in progress messages."""
    return f"{structure.label} ({structure.zero_pairs} zero / {structure.pole_pairs} pole pairs)"


@dataclass(eq=False)
class RunContext:
    """Timings, counters, deadline and progress of one :func:`synthesize` call.

    Examples
    --------
    >>> from qftopt.synthesis.settings import Settings
    >>> msgs = []
    >>> ctx = RunContext(Settings.from_options({"time_limit": 0}, objective="hf_gain", backend="ipopt"),
    ...                  progress=msgs.append)
    >>> ctx.out_of_time("the pre-solve"), ctx.time_limit_hit
    (True, 'the pre-solve')
    >>> ctx.say("hello"); msgs[-1].startswith("  hello [")
    True
    """

    settings: Settings
    progress: Callable[[str], None] | None = None
    t_start: float = field(default_factory=time.perf_counter)
    timings: dict = field(default_factory=lambda: {"build_s": 0.0, "solve_s": 0.0, "verify_s": 0.0})
    n_starts: int = 0
    n_solves: int = 0
    rounds: int = 0
    refinements: int = 0
    #: least objective of the outcomes so far that meet the whole pool (for progress messages)
    best_objective: float = math.inf
    #: what the run is doing now (the heartbeat says it)
    activity: str = ""
    #: the step that the time limit kept from starting (None: the limit was not reached)
    time_limit_hit: str | None = None
    #: what was running when the time limit was noticed, and when (s since the start)
    time_limit_during: str = ""
    time_limit_at: float = math.nan
    #: why refinements could not restore feasibility (one line each, for the failure message)
    refine_failures: list = field(default_factory=list)
    #: what the global phase covered (:class:`~qftopt.synthesis.global_phase.GlobalCoverage`; None: not run)
    global_coverage: Any = None
    #: IPOPT polishes run (for the coverage)
    n_polished: int = 0
    _last_message: float = field(default=math.nan, repr=False)

    def __post_init__(self) -> None:
        if math.isnan(self._last_message):
            self._last_message = self.t_start

    # ------------------------------------------------------------------ time
    @property
    def deadline(self) -> float | None:
        """``time.perf_counter()`` value at which the time limit is reached (None: no limit)."""
        limit = self.settings.time_limit
        return None if limit is None else self.t_start + limit

    def elapsed(self) -> float:
        return time.perf_counter() - self.t_start

    def remaining(self) -> float | None:
        """Seconds left before the time limit (None: no limit; never negative)."""
        d = self.deadline
        return None if d is None else max(0.0, d - time.perf_counter())

    def out_of_time(self, where: str) -> bool:
        """True once the time limit is reached: the caller starts no new work. The first call that
        finds it reached records ``where`` (the step that was about to start) for the message."""
        if self.time_limit_hit is not None:
            return True
        d = self.deadline
        if d is None or time.perf_counter() < d:
            return False
        self.time_limit_hit, self.time_limit_during, self.time_limit_at = where, self.activity, self.elapsed()
        self.say(f"time limit reached: {self.time_limit_message()}; no new work is started")
        return True

    def time_limit_message(self) -> str:
        """Where the time limit was reached: the last step that ran and the step not started."""
        last = f"last step: {self.time_limit_during}; " if self.time_limit_during else ""
        return (f"time limit of {self.settings.time_limit:g} s reached after {self.time_limit_at:.3g} s "
                f"({last}not started: {self.time_limit_hit})")

    @contextlib.contextmanager
    def timed(self, key: str) -> Iterator[None]:
        """Add the time spent in the block to ``timings[key]``."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[key] += time.perf_counter() - t0

    def finish_timings(self) -> dict:
        """``timings`` with ``total_s`` set to the time since the start."""
        self.timings["total_s"] = self.elapsed()
        return self.timings

    # -------------------------------------------------------------- progress
    def say(self, msg: str) -> None:
        """Send a progress message (with the elapsed time)."""
        self._last_message = time.perf_counter()
        if self.progress is not None:
            self.progress(f"  {msg} [{self.elapsed():.1f} s]")

    def doing(self, activity: str) -> None:
        """Set what the run is doing (said by the next heartbeat) and beat."""
        self.activity = activity
        self.heartbeat()

    def heartbeat(self, detail: str = "") -> None:
        """Say what is going on if nothing was said for ``progress_interval`` seconds."""
        if self.progress is None or time.perf_counter() - self._last_message < self.settings.progress_interval:
            return
        best = f"; best objective so far {self.best_objective:.5g}" if math.isfinite(self.best_objective) else ""
        self.say(f"... {self.activity}{detail}{best}")

    def ipopt_iteration(self, iteration: int, objective: float) -> None:
        """Called by the IPOPT model at every iteration (only when progress is reported)."""
        if self.progress is not None and \
                time.perf_counter() - self._last_message >= self.settings.progress_interval:
            self.heartbeat(f", IPOPT iteration {iteration}, objective {objective:.5g}")

    def note_objective(self, value: float) -> None:
        """Record the objective of an outcome that meets the whole pool."""
        if math.isfinite(value):
            self.best_objective = min(self.best_objective, float(value))

    # -------------------------------------------------------------- counters
    def counters(self) -> dict[str, Any]:
        """The result's counter fields."""
        return {"n_starts": self.n_starts, "n_solves": self.n_solves, "rounds": self.rounds,
                "refinements": self.refinements}
