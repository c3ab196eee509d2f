"""The design document of ``qftopt design --json``: writing it, reading it back, verifying it.

:func:`design_document` turns a :class:`~qftopt.synthesis.SynthesisResult` into the ``--json`` document
of ``qftopt design`` (the CLI and the studio write it the same way); :func:`read_design` reads such a
document back into its controller and prefilter (``qftopt verify FILE --design design.json``);
:func:`verify_design` is the verification ``qftopt verify`` runs on a problem, so that a design saved
anywhere re-verifies identically from the command line.

Time base: a discrete controller (or prefilter) is ``{"num", "den", "dt"}``, the coefficients in z
(highest power first) and ``dt`` the sample time in seconds; a continuous one has no ``dt`` key
(``"dt": null`` and ``"dt": 0`` are read as continuous too). :func:`check_design_timebase` is the
check that a design read back fits its problem (a continuous design for a sampled problem, or the
reverse, is an :class:`~qftopt.exceptions.InputError`).

Examples
--------
>>> import control
>>> doc = {"status": "verified", "success": True,
...        "controller": {"num": [6.0, 30.0], "den": [0.00333, 1.0]}, "prefilter": None}
>>> d = read_design(doc)
>>> d.controller.num[0][0].tolist(), d.prefilter is None
([6.0, 30.0], True)
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .exceptions import InputError

__all__ = ["design_document", "read_design", "verify_design", "SavedDesign", "worst_violation",
           "time_limit_reached", "check_design_timebase"]


def time_limit_reached(res: Any) -> bool:
    """Whether the run's time limit stopped the search (the result's message says so).

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> time_limit_reached(NS(message="time limit of 60 s reached after 60.2 s"))
    True
    """
    return "time limit of" in res.message and " reached" in res.message


def worst_violation(res: Any) -> dict | None:
    """The worst violation of a failed result's best candidate: ``{"spec", "omega", "margin_db"}``
    (from its verification, else from the constraint pool's ``binding``); None without one.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> worst_violation(NS(verification=None, binding=[{"kind": "sensitivity", "omega": 2.0, "margin_db": 1.5}]))
    {'spec': 'sensitivity', 'omega': 2.0, 'margin_db': 1.5}
    """
    v = res.verification
    if v is not None and v.specs:
        c = max(v.specs, key=lambda c: -np.inf if np.isnan(c.worst_margin_db) else c.worst_margin_db)
        if not np.isnan(c.worst_margin_db) and c.worst_margin_db > v.tol_db:
            return {"spec": c.kind, "omega": float(c.at_omega),
                    "margin_db": float(c.worst_margin_db)}
    rows = [b for b in (res.binding or []) if not np.isnan(b.get("margin_db", np.nan))]
    if rows:
        b = max(rows, key=lambda b: b["margin_db"])
        return {"spec": b.get("kind", b.get("spec")), "omega": float(b.get("omega", np.nan)),
                "margin_db": float(b["margin_db"])}
    return None


def design_document(res: Any) -> dict:
    """The ``--json`` document of ``qftopt design`` for a synthesis result (before its prefilter).

    ``res.to_dict()`` plus ``time_limit_reached``; a failed run has ``controller: null`` and, when there
    is one, its least-violating candidate under ``best_infeasible_candidate`` (with its worst
    violation). The CLI then sets ``prefilter`` (and ``reference_prefilter``) from their results.
    A discrete controller (and candidate) carries ``dt``, the sample time: its ``num``, ``den`` are in z.

    Parameters
    ----------
    res : SynthesisResult

    Returns
    -------
    dict

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [0.5, 2.0, 10.0], points=4)
    >>> res = qft.synthesize(ts, [qft.RobustStability(1.3)], qft.ControllerStructure(0, 1))
    >>> d = design_document(res)
    >>> d["success"], d["time_limit_reached"], sorted(d["controller"])
    (True, False, ['den', 'gain', 'num', 'poles', 'zeros'])
    """
    out = res.to_dict()
    dt = _dt_of(res.controller)
    if dt is not None and isinstance(out.get("controller"), Mapping):
        out["controller"] = {**out["controller"], "dt": dt}
    out["time_limit_reached"] = time_limit_reached(res)
    if not res.success:
        cand = out.get("controller")
        out["controller"] = None
        out["best_infeasible_candidate"] = None if cand is None else {
            **cand, "structure": res.structure.to_dict(), "hf_gain_db": res.hf_gain_db,
            "worst_violation": worst_violation(res)}
    return out


@dataclass(frozen=True)
class SavedDesign:
    """A design read back from a design document (:func:`read_design`).

    Attributes
    ----------
    controller : control.TransferFunction
    prefilter : control.TransferFunction or None
    success : bool or None
        What the document says of its own verification (None when it does not say).
    status : str or None
    document : dict
        The whole document.
    source : pathlib.Path or None
    candidate : bool
        The controller is the failed design's best infeasible candidate (``read_design(...,
        candidate=True)``), not a design.
    """

    controller: Any
    prefilter: Any
    success: bool | None
    status: str | None
    document: dict
    source: Path | None = None
    candidate: bool = False


def _dt_of(system: Any) -> float | None:
    """The sample time of a discrete transfer function (None: continuous or None)."""
    dt = getattr(system, "dt", None)
    return None if dt in (None, 0) or isinstance(dt, bool) else float(dt)


def _where(source: Path | None) -> str:
    return f"design file '{source}'" if source is not None else "design document"


def _coefs(block: Any, key: str, where: str, what: str) -> list[float]:
    value = block.get(key) if isinstance(block, Mapping) else None
    if not isinstance(value, list) or not value:
        raise InputError(f"{where}: {what}.{key} must be a list of coefficients, got {value!r}")
    out = []
    for i, c in enumerate(value):
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(float(c)):
            raise InputError(f"{where}: {what}.{key}[{i}] = {c!r} is not a finite number")
        out.append(float(c))
    if not any(out):
        raise InputError(f"{where}: {what}.{key} is all zeros")
    return out


def _tf(block: Mapping[str, Any], where: str, what: str) -> Any:
    import control

    num, den = _coefs(block, "num", where, what), _coefs(block, "den", where, what)
    dt = block.get("dt")
    if dt is None or (not isinstance(dt, bool) and isinstance(dt, (int, float)) and dt == 0):
        return control.tf(num, den)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(float(dt)) or dt < 0:
        raise InputError(f"{where}: {what}.dt = {dt!r} is not a sample time (a finite number of seconds > 0; "
                         "absent or null for a continuous controller)")
    while len(num) > 1 and num[0] == 0.0:
        num = num[1:]
    if len(num) > len(den):
        raise InputError(f"{where}: the discrete {what} is not causal (numerator degree {len(num) - 1} > "
                         f"denominator degree {len(den) - 1} in z)")
    return control.tf(num, den, float(dt))


def _load_document(path_or_doc: Any) -> tuple[dict, Path | None]:
    if isinstance(path_or_doc, Mapping):
        return dict(path_or_doc), None
    if not isinstance(path_or_doc, (str, os.PathLike)):
        raise InputError(f"read_design needs a path or a document, got {type(path_or_doc).__name__}")
    source = Path(path_or_doc)
    try:
        text = source.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read design file '{source}': {exc.strerror or exc}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"design file '{source}' is not JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise InputError(f"design file '{source}': expected a JSON object (a qftopt design --json document)")
    return doc, source


def read_design(path_or_doc: str | os.PathLike[str] | Mapping[str, Any], *, candidate: bool = False) -> SavedDesign:
    """Read a ``qftopt design --json`` document back: its controller and prefilter.

    Parameters
    ----------
    path_or_doc : path or mapping
        The JSON file, or the parsed document.
    candidate : bool
        For a failed design (``controller: null``), read its ``best_infeasible_candidate`` instead of
        raising (``SavedDesign.candidate`` then says so).

    Returns
    -------
    SavedDesign

    Raises
    ------
    InputError
        The file cannot be read or is not such a document; the design failed (``controller`` is
        null) and ``candidate`` is False or it has no candidate; a coefficient is not a number.

    Examples
    --------
    >>> d = read_design({"controller": {"num": [1.0], "den": [1.0, 1.0]},
    ...                  "prefilter": {"num": [4.0], "den": [1.0, 4.0], "status": "optimal"}})
    >>> d.prefilter.den[0][0].tolist()
    [1.0, 4.0]
    """
    doc, source = _load_document(path_or_doc)
    where = _where(source)
    if "controller" not in doc:
        raise InputError(f"{where}: no 'controller' key (not a qftopt design --json document)")
    ctrl = doc["controller"]
    best = doc.get("best_infeasible_candidate")
    is_candidate = ctrl is None and candidate and isinstance(best, Mapping)
    if is_candidate:
        ctrl = best
    if ctrl is None:
        hint = ("; its best infeasible candidate is under 'best_infeasible_candidate'"
                if isinstance(best, Mapping) else "")
        raise InputError(f"{where}: the design failed (status {doc.get('status')!r}) and has no controller{hint}")
    if not isinstance(ctrl, Mapping):
        raise InputError(f"{where}: 'controller' must be an object with num and den, got {ctrl!r}")
    if "loops" in ctrl:
        raise InputError(f"{where}: a MIMO design (controller.loops) is not read here")
    G = _tf(ctrl, where, "controller")
    pre = doc.get("prefilter")
    F = None
    if isinstance(pre, Mapping) and pre.get("num") is not None:
        F = _tf(pre, where, "prefilter")
    success = doc.get("success")
    return SavedDesign(G, F, success if isinstance(success, bool) else None,
                       doc.get("status") if isinstance(doc.get("status"), str) else None, doc, source,
                       is_candidate)


def check_design_timebase(problem: Any, controller: Any, prefilter: Any = None, *, where: str = "the design"
                          ) -> None:
    """Raise unless the controller (and prefilter) have the problem's time base.

    A sampled problem (``[design] sample_time = T``) needs discrete ones with ``dt = T``, a continuous
    problem continuous ones (a plain gain fits both).

    Parameters
    ----------
    problem : qftopt.Problem
    controller, prefilter : control.TransferFunction (prefilter optional)
    where : str
        Names the design in the message (e.g. ``"the design d.json"``).

    Raises
    ------
    InputError
        ``"the controller of the design d.json is continuous but the problem is discrete (dt = 0.01 s)"``
        and the like.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.load_problem({"plant": {"expression": "1/(s+1)"},
    ...                       "design": {"frequencies": [1.0], "sample_time": 0.1},
    ...                       "specs": [{"kind": "sensitivity", "bound": 2}]})
    >>> try:
    ...     check_design_timebase(p, control.tf([1.0], [1.0, 1.0]))
    ... except qft.InputError as e:
    ...     print(str(e).split(":")[0])
    the controller of the design is continuous but the problem is discrete (dt = 0.1 s)
    """
    from .timebase import check_timebase

    dt = getattr(problem, "sample_time", None)
    check_timebase(controller, dt, f"the controller of {where}", "the problem")
    if prefilter is not None:
        check_timebase(prefilter, dt, f"the prefilter of {where}", "the problem")


def verify_design(problem: Any, controller: Any, prefilter: Any = None) -> Any:
    """:func:`qftopt.verify` of a controller (and prefilter) on a problem, as ``qftopt verify`` runs it.

    The plant's box, every spec, the problem's design frequencies and its ``verify_frequencies``; for a
    sampled problem the box of the sampled plant (``problem.design_plant``), with a discrete controller
    (:func:`check_design_timebase` first).

    Parameters
    ----------
    problem : qftopt.Problem
    controller, prefilter : control.TransferFunction (prefilter optional)

    Returns
    -------
    Verification

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.load_problem('''
    ... [plant]
    ... expression = "k/(s+1)"
    ... parameters = { k = [1, 2] }
    ... [design]
    ... frequencies = [1, 10]
    ... [[specs]]
    ... kind = "sensitivity"
    ... bound = 2
    ... ''')
    >>> verify_design(p, control.tf([1.0], [1.0])).success
    True
    """
    from .verify import verify

    check_design_timebase(problem, controller, prefilter, where="the design verified")
    plant = getattr(problem, "design_plant", problem.plant)
    return verify(plant, problem.specs, controller, prefilter=prefilter, design_omega=problem.omega,
                  extra_omega=problem.verify_omega)
