"""The parsed options of one :func:`~qftopt.synthesis.synthesize` call (:class:`Settings`).

Every key of the ``options`` dict, its default and its meaning is listed in
:data:`OPTIONS`; :meth:`Settings.from_options` validates and converts them once,
so the steps of the synthesis read typed attributes instead of dict lookups.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping

from ..exceptions import InputError

__all__ = ["OPTIONS", "Settings"]

#: option -> (default, meaning). The defaults are those of ``synthesize(options=None)``.
OPTIONS: Mapping[str, tuple[Any, str]] = MappingProxyType({
    "n_starts": (3, "best deterministic starts per structure variant (the warm start comes on top)"),
    "presolve": (True, "pre-solve every start by dense SQP on the worst-plant rows (qftopt.synthesis.presolve)"),
    "global_phase": (True, "scan root placements coarse to fine before the local phase, for structures with at "
                           "most 3 poles and objective hf_gain (qftopt.synthesis.global_phase)"),
    "polish": (1, "IPOPT polishes the best `polish` pre-solved points (over all variants)"),
    "rescue": (1, "IPOPT from the least-violating pre-solved point of up to `rescue` variants whose pre-solve "
                  "found no feasible start while another's did (nearest to feasible first)"),
    "fallback": (True, "IPOPT multistart from the raw starts when no pre-solved start meets the pool "
                       "(False: the pre-solve's least violation is the answer: infeasible, with the binding spec)"),
    "max_rounds": (8, "cutting-plane rounds of one IPOPT run"),
    "max_refinements": (3, "re-solves after a failed verification, in total over all candidates of the call"),
    "per_decade": (20.0, "frequencies per decade of the constraint pool's dense grid"),
    "backoff_db": (1e-2, "every closed-loop row tightened by this (dB)"),
    "explore_pairs": (True, "search every real/complex split of the roots (structure.variants())"),
    "stability": (True, "closed-loop stability of the template plants inside the solve"),
    "verify_candidates": (3, "candidates verified, best objective first"),
    "ipopt": (None, "dict of IPOPT options"),
    "convex": (None, "dict of convex-backend options (qftopt.synthesis.convex.ConvexOptions)"),
    "verify": (None, "dict of qftopt.verify keywords"),
    "pool_tol_db": (1e-6, "a point meets the pool when its worst margin is <= this (dB)"),
    "root_range": ((1e-2, 10.0), "root magnitudes within [lo min(omega), hi max(omega)]"),
    "time_limit": (None, "wall-clock limit (s) for the whole call; None: no limit"),
    "progress_interval": (2.0, "at most this many seconds between two progress messages in long phases"),
})


@dataclass(frozen=True)
class Settings:
    """Options of one synthesis run, validated (see :data:`OPTIONS`), with ``objective`` and ``backend``.

    Examples
    --------
    >>> s = Settings.from_options({"max_refinements": 1, "time_limit": 30}, objective="hf_gain", backend="ipopt")
    >>> s.max_refinements, s.time_limit, s.n_starts
    (1, 30.0, 3)
    >>> Settings.from_options({"n_start": 2}, objective="hf_gain", backend="ipopt")
    Traceback (most recent call last):
    ...
    qftopt.exceptions.InputError: unknown synthesis option(s) ['n_start']; known: [...]
    """

    objective: str
    backend: str
    n_starts: int
    presolve: bool
    global_phase: bool
    polish: int
    rescue: int
    fallback: bool
    max_rounds: int
    max_refinements: int
    per_decade: float
    backoff_db: float
    explore_pairs: bool
    stability: bool
    verify_candidates: int
    ipopt: Mapping | None
    verify: Mapping
    convex: Mapping
    pool_tol_db: float
    root_range: tuple
    time_limit: float | None
    progress_interval: float

    @classmethod
    def from_options(cls, options: Mapping | None, *, objective: str, backend: str) -> "Settings":
        """Validate ``options`` (unknown keys, negative counts and limits raise :class:`InputError`)."""
        opts = dict(options or {})
        unknown = set(opts) - set(OPTIONS)
        if unknown:
            raise InputError(f"unknown synthesis option(s) {sorted(unknown)}; known: {sorted(OPTIONS)}")
        get = lambda key: opts.get(key, OPTIONS[key][0])  # noqa: E731
        time_limit = get("time_limit")
        if time_limit is not None:
            time_limit = float(time_limit)
            if not time_limit >= 0:  # also NaN
                raise InputError(f"time_limit must be a number of seconds >= 0 or None, got {opts['time_limit']!r}")
        counts = {k: int(get(k)) for k in ("n_starts", "polish", "rescue", "max_rounds", "max_refinements",
                                          "verify_candidates")}
        negative = sorted(k for k, v in counts.items() if v < 0)
        if negative:
            raise InputError(f"synthesis option(s) {negative} must be >= 0")
        interval = float(get("progress_interval"))
        if not interval > 0:
            raise InputError(f"progress_interval must be > 0 s, got {opts['progress_interval']!r}")
        ipopt = get("ipopt")
        return cls(objective=objective, backend=backend, presolve=bool(get("presolve")),
                   global_phase=bool(get("global_phase")), fallback=bool(get("fallback")),
                   per_decade=float(get("per_decade")), backoff_db=float(get("backoff_db")),
                   explore_pairs=bool(get("explore_pairs")), stability=bool(get("stability")),
                   ipopt=None if ipopt is None else MappingProxyType(dict(ipopt)),
                   verify=MappingProxyType(dict(get("verify") or {})),
                   convex=MappingProxyType(dict(get("convex") or {})), pool_tol_db=float(get("pool_tol_db")),
                   root_range=tuple(float(v) for v in get("root_range")), time_limit=time_limit,
                   progress_interval=interval, **counts)

    def root_bounds(self, problem: Any) -> tuple:
        """Parameter bounds of ``problem``'s structure: root magnitudes within ``root_range`` x the design
        band (the same bounds as the IPOPT model's)."""
        lo, hi = problem.omega_band
        return problem.structure.bounds(lo * self.root_range[0], hi * self.root_range[1])
