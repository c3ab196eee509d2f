"""Step 2 of the synthesis: deterministic starting points for every structure variant.

Root placements split at 4 positions of the (widened) log design band x 2
spreads, each with its best stabilizing gain (a vectorized scan of ``ln k``,
:meth:`~qftopt.problem.DesignProblem.gain_for_start`); the ``n_starts`` best,
stable ones first and distinct, plus the warm start when it fits the variant.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import InputError
from ..problem import DesignProblem
from .context import RunContext

__all__ = ["VariantStarts", "scored_starts", "default_starts", "variant_starts", "with_global_starts"]


@dataclass(frozen=True, eq=False)
class VariantStarts:
    """The starting points of one structure variant (``warm`` first among ``points`` when given)."""

    problem: DesignProblem
    points: list
    warm: np.ndarray | None = None
    #: how many of ``points`` (after the warm start) come from the global phase
    n_global: int = 0

    def local_then_global(self, n_global: int) -> list:
        """The warm start, the deterministic starts, then the first ``n_global`` global-phase starts."""
        head = self.points[:1] if self.warm is not None else []
        glob = self.points[len(head):len(head) + self.n_global]
        return head + self.points[len(head) + self.n_global:] + glob[:n_global]


def scored_starts(problem: DesignProblem) -> list[tuple]:
    """Deterministic candidate starts: root placements (split position x spread)
    across the design band, each with its best stabilizing gain, as
    ``(unstable, score, x)`` sorted best first (stable, least design-frequency
    violation)."""
    lo, hi = problem.omega_band
    lo, hi = lo / 3.0, hi * 3.0
    st = problem.structure
    if st.zeros + st.poles == 0:
        x, score, stable = problem.gain_for_start(st.spread_start(lo, hi))
        return [(not stable, score, x)]
    scored = []
    for pos in np.linspace(0.2, 0.8, 4):
        for width in (0.3, 1.0):
            x, score, stable = problem.gain_for_start(st.spread_start(lo, hi, float(pos), width=width))
            scored.append((not stable, score, x))
    scored.sort(key=lambda t: t[:2])
    picked: list = []
    for item in scored:
        if all(np.max(np.abs(item[2] - y[2])) > 0.3 for y in picked):
            picked.append(item)
    return picked


def default_starts(problem: DesignProblem, n: int) -> list[np.ndarray]:
    """The ``n`` best deterministic starts of one structure variant."""
    return [x for _, _, x in scored_starts(problem)[:n]]


def variant_starts(ctx: RunContext, problems: list[DesignProblem], warm_start: Any = None) -> list[VariantStarts]:
    """The ``n_starts`` best starts of every variant, with ``warm_start`` (a transfer function)
    first for each variant that can represent it."""
    out = []
    with ctx.timed("build_s"):
        for prob in problems:
            points = default_starts(prob, ctx.settings.n_starts)
            warm = None
            if warm_start is not None:
                try:
                    warm = prob.structure.from_tf(warm_start)
                    points.insert(0, warm)
                except InputError:
                    pass
            out.append(VariantStarts(prob, points, warm))
    return out


def with_global_starts(ctx: RunContext, variants: list[VariantStarts]) -> list[VariantStarts]:
    """``variants`` with the starts of the global phase (:mod:`qftopt.synthesis.global_phase`) first
    among each scanned variant's points (after a warm start); the coverage goes to ``ctx``. Starts
    closer than 1e-3 to one already there are dropped."""
    from .global_phase import global_phase

    found, coverage = global_phase(ctx, [vs.problem for vs in variants])
    ctx.global_coverage = coverage
    out = []
    for i, vs in enumerate(variants):
        extra = [x for x in found.get(i, []) if all(np.max(np.abs(x - y)) > 1e-3 for y in vs.points)]
        head = vs.points[:1] if vs.warm is not None else []
        out.append(VariantStarts(vs.problem, head + extra + vs.points[len(head):], vs.warm, len(extra)))
    return out
