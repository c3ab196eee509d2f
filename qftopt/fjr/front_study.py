"""The effort-accuracy front of ``qftopt fjr``: a 2/2 loop, its step prefilter, its least-effort prefilters.

One automatic design carries the front (``docs/fjr.md``, section "The
effort-accuracy front"):

1. the loop: the paper's specs plus a low-frequency spread spec
   :data:`LOOP_SPREAD` (``|T_k/T_0 - 1| <= 1e-3`` at 0.1, 1 and 5 rad/s),
   synthesized at the paper's order 2/2 and verified like every automatic
   design. The spread spec is what lets one prefilter put the whole step
   family inside the tolerance envelope, which narrows to zero width after
   ~0.6 s: the minimum-``k_hf`` 2/2 loop leaves a 1 % spread in the slow
   tails that no prefilter can remove (measured: 0.011 rad at best);
2. the step prefilter: :func:`qftopt.fjr.front.step_prefilter` over the
   report's parameter family;
3. the least-effort prefilters for sin(8t) at the accuracy targets
   :data:`FRONT_TARGETS` (:func:`qftopt.fjr.front.effort_accuracy_front`),
   compared with the physical floor (:func:`qftopt.fjr.floor.torque_floor_curve`)
   and the paper's Table-1 rows.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np

from ..specs import TrackingError
from .front import StepPrefilterResult, effort_accuracy_front, step_prefilter
from .paper import TABLE1, paper_design

__all__ = ["FRONT_TARGETS", "FLOOR_E_VALUES", "LOOP_SPREAD", "front_design", "front_rows", "paper_comparison"]

#: Accuracy targets of the front (rad): the paper's two QFT rows and two between them.
FRONT_TARGETS = (0.041, 0.1, 0.2, 0.323)
#: Where the floor is computed (rad).
FLOOR_E_VALUES = (0.04, 0.041, 0.07, 0.1, 0.2, 0.323, 0.5)
#: The loop's extra spec (see the module docstring).
LOOP_SPREAD = {"error": 1e-3, "omega": (0.1, 1.0, 5.0)}


def _quiet(message: str) -> None:
    """The default progress callback: library code never prints (the CLI passes ``print``)."""


def loop_spread_spec() -> TrackingError:
    """The spread spec :data:`LOOP_SPREAD` as a :class:`~qftopt.specs.TrackingError`.

    Examples
    --------
    >>> loop_spread_spec().describe()
    'tracking_error: |1 - F T| <= 0.001 (omega in [0.1, 5])'
    """
    return TrackingError(LOOP_SPREAD["error"], omega=list(LOOP_SPREAD["omega"]))


def front_design(templates: Any, specs: list, *, verification: Any, parameter_sets: list,
                 sensing: str = "torque", progress: Callable[[str], None] = _quiet) -> Any:
    """The front's design (a :class:`qftopt.fjr.report.Design`), or ``None`` if its loop fails.

    Parameters
    ----------
    templates, specs
        The paper's problem (LTIE templates of the stated sensing).
    verification
        The family the loop is verified on.
    parameter_sets : list of FJRParameters
        The step family.
    sensing : {"torque", "encoders"}
    progress : callable

    Returns
    -------
    Design or None
        ``step_prefilter`` from :func:`~qftopt.fjr.front.step_prefilter`;
        ``sine_prefilters`` the least-effort prefilters at 0.041 and 0.323 rad
        (the paper's F2 and F3 roles); ``info["front"]`` the whole
        :class:`~qftopt.fjr.front.EffortFront` and ``info["step_prefilter"]``
        the step design.
    """
    from ..controllers import ControllerStructure
    from ..synthesis import synthesize
    from .report import Design

    t0 = time.perf_counter()
    res = synthesize(templates, list(specs) + [loop_spread_spec()], ControllerStructure(2, 2),
                     warm_start=paper_design()["G"], raise_on_failure=False, verification=verification,
                     progress=lambda m: progress("  " + m))
    if not res.success:
        progress(f"  front loop 2/2: {res.status.value}: {res.message}")
        return None
    G = res.controller
    progress(f"  front loop 2/2 (with {loop_spread_spec().describe()}): k_hf = {res.hf_gain:.4g} "
             f"({res.hf_gain_db:.1f} dB) in {res.timings['total_s']:.1f} s")
    step = step_prefilter(G, parameter_sets, sensing=sensing, progress=lambda m: progress("  " + m))
    progress(f"  {step.message} ({step.time_s:.1f} s)")
    front = effort_accuracy_front(G, FRONT_TARGETS, sensing=sensing, progress=lambda m: progress("  " + m))
    for p in front.points:
        progress(f"  {p.name}: ||e||2 {p.e2:.4g}, ||e||inf {p.e_inf:.4g}, ||u||inf {p.u_inf:.4g} ({p.time_s:.1f} s)")
    by_target = {p.e_max: p for p in front.points}
    sine = {"front e<=0.041": by_target[0.041].prefilter, "front e<=0.323": by_target[0.323].prefilter}
    info = {"synthesis": {k: v for k, v in res.to_dict().items() if k != "verification"},
            "loop_spread_spec": loop_spread_spec().describe(), "step_prefilter": step.to_dict(),
            "_front": front, "_step": step, "front_time_s": time.perf_counter() - t0}
    return Design("qftopt 2/2 front", G, step.prefilter, sine, f"qftopt ipopt {res.structure.label} + time-domain "
                  "prefilters", info)


def _floor_at(floor: Any, e: float) -> float:
    """The floor at ``e`` from the curve: log-log interpolation between computed points."""
    pts = sorted((r.e_max, r.u_peak) for r in floor.points if r.success and math.isfinite(r.u_peak))
    if not pts:
        return math.nan
    es, us = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    if not (es[0] <= math.log(e) <= es[-1]):
        return math.nan
    return float(np.exp(np.interp(math.log(e), es, us)))


def front_rows(front: Any, floor: Any, step: StepPrefilterResult) -> list[dict]:
    """``report.json`` front entries with the floor at each entry's ``e_inf`` and the step family's excursion.

    Examples
    --------
    >>> front_rows(type("F", (), {"points": ()})(), None, None)
    []
    """
    rows = []
    for p in front.points:
        row = p.to_dict()
        fl = _floor_at(floor, p.e_inf) if floor is not None else math.nan
        row.update({"floor_u": fl, "ratio_to_floor": p.u_inf / fl if fl and math.isfinite(fl) else math.nan,
                    "step_prefilter": step.to_dict()["prefilter"],
                    "step_family_worst_excursion_rad": step.worst_excursion,
                    "step_family_inside": step.success})
        rows.append(row)
    return rows


def paper_comparison(rows: list[dict]) -> list[dict]:
    """For each of the paper's QFT rows: the front design with ``||e||inf`` no worse and the least torque.

    Targets (issue 9): ``||u||inf`` at least 2x lower than the paper's, within
    3x of the floor, and the step family inside the tolerances.

    Examples
    --------
    >>> paper_comparison([])[0]["ours"] is None
    True
    """
    out = []
    for key in ("QFT (F2)", "QFT (F3)"):
        ref = TABLE1[key]
        cands = [r for r in rows if r["e_inf"] <= ref["e_inf"] and r["success"]]
        best = min(cands, key=lambda r: r["u_inf"]) if cands else None
        item: dict[str, Any] = {"paper": key, **{f"paper_{k}": v for k, v in ref.items()}, "ours": None}
        if best is not None:
            item.update({
                "ours": best["name"], "e2": best["e2"], "e_inf": best["e_inf"], "u_inf": best["u_inf"],
                "u_reduction": ref["u_inf"] / best["u_inf"], "ratio_to_floor": best["ratio_to_floor"],
                "wins": {k: ("qftopt" if best[k] < ref[k] else "paper") for k in ("e2", "e_inf", "u_inf")},
                "meets_targets": bool(ref["u_inf"] / best["u_inf"] >= 2.0 and best["ratio_to_floor"] <= 3.0
                                      and best["step_family_inside"]),
            })
        out.append(item)
    return out
