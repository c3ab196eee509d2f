"""Saving and loading studio designs: problem files, design JSON, python-control snippets.

Every file written here re-verifies identically from the command line:

- :func:`problem_with_design` — the problem file (``Problem.to_toml()``) with the controller and
  prefilter as ``[controller] num/den`` and ``[prefilter] num/den``: ``qftopt verify SAVED.toml``
  verifies them (no ``--num``/``--den``);
- :func:`design_json` — a document of the same form as ``qftopt design --json`` (the same keys, built
  by :func:`qftopt.design_file.design_document` from the verification ``qftopt verify`` runs):
  ``qftopt verify PROBLEM.toml --design design.json`` reads it back;
- :func:`python_snippet` — python-control code rebuilding both transfer functions exactly;
- :func:`load_design` — a saved TOML or JSON back to (problem, controller, prefilter);
- :func:`save_design` — one of the three by the file's suffix (``.toml``, ``.json``, ``.py``).

Nothing is written except by :func:`save_design`, to the path it is given.

Examples
--------
>>> import control, qftopt as qft
>>> print(python_snippet(control.tf([2.0, 1.0], [1.0, 3.0]), None).splitlines()[-2])
G = control.tf([2.0, 1.0], [1.0, 3.0])
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..design_file import design_document, read_design, verify_design
from ..exceptions import InputError

__all__ = ["problem_with_design", "design_json", "python_snippet", "load_design", "save_design",
           "tf_coefficients"]


def tf_coefficients(G: Any, what: str = "controller", dt: float | None = None) -> tuple[list[float], list[float]]:
    """``(num, den)`` of a SISO transfer function as float lists (leading zeros dropped): continuous, or
    discrete with the sample time ``dt`` of a sampled problem (coefficients in z).

    Examples
    --------
    >>> import control
    >>> tf_coefficients(control.tf([0.0, 2.0], [1.0, 1.0]))
    ([2.0], [1.0, 1.0])
    >>> tf_coefficients(control.tf([0.5], [1.0, -0.5], 0.1), dt=0.1)
    ([0.5], [1.0, -0.5])
    """
    try:
        if G.ninputs != 1 or G.noutputs != 1:
            raise InputError(f"the {what} must be SISO, got {G.noutputs}x{G.ninputs}")
        if dt is None and G.dt not in (0, None):
            raise InputError(f"the {what} must be continuous-time for a continuous problem (dt = {G.dt}); a "
                             "sampled problem ([design] sample_time) holds discrete ones")
        if dt is not None:
            from ..timebase import check_timebase

            check_timebase(G, dt, f"the {what}", "the problem")
        num = np.trim_zeros(np.atleast_1d(np.asarray(G.num[0][0], float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(G.den[0][0], float)), "f")
    except AttributeError:
        raise InputError(f"the {what} must be a control.TransferFunction, got {type(G).__name__}") from None
    if num.size == 0 or den.size == 0 or not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError(f"the {what}'s coefficients must be finite and not all zero")
    if num.size > den.size:
        raise InputError(f"the {what} is improper (numerator degree {num.size - 1} > denominator {den.size - 1})")
    return num.tolist(), den.tolist()


def _controller_table(problem: Any, G: Any) -> dict[str, Any]:
    from ..io import ControllerTable

    dt = getattr(problem, "sample_time", None)
    num, den = tf_coefficients(G, "controller", dt)
    pairs = problem.controller.complex_pairs if problem.controller is not None else True
    return ControllerTable.from_table({"num": num, "den": den, "complex_pairs": pairs}, dt=dt).to_dict()


def _prefilter_table(problem: Any, F: Any) -> dict[str, Any] | None:
    from ..io import PrefilterTable

    old = problem.prefilter
    if F is None:
        if old is None:
            return None
        d = old.to_dict()
        d.pop("num", None)
        d.pop("den", None)
        return d
    dt = getattr(problem, "sample_time", None)
    num, den = tf_coefficients(F, "prefilter", dt)
    table: dict[str, Any] = {"num": num, "den": den}
    if old is not None:
        table["objective"] = old.objective
        if old.bandwidth is not None:
            table["bandwidth"] = old.bandwidth
    return PrefilterTable.from_table(table, dt=dt).to_dict()


def problem_with_design(problem: Any, controller_tf: Any, prefilter_tf: Any = None) -> str:
    """The problem file of ``problem`` with the design in it (``[controller]``/``[prefilter]`` num/den).

    The ``[controller]`` structure is counted from the controller (so ``qftopt design`` on the saved
    file designs that structure); a ``[prefilter]`` keeps the problem's objective and bandwidth. The
    text is read back before it is returned.

    Parameters
    ----------
    problem : qftopt.Problem
        With a plant built from an expression (the others cannot be written to a file).
    controller_tf : control.TransferFunction
    prefilter_tf : control.TransferFunction, optional

    Returns
    -------
    str
        TOML text.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.examples.load("benchmark_ex2")
    >>> text = problem_with_design(p, control.tf([6.0, 30.0], [0.00333, 1.0]), None)
    >>> qft.load_problem(text).controller.tf.num[0][0].tolist()
    [6.0, 30.0]
    """
    from ..io import dumps_problem, load_problem

    doc = problem.to_dict()
    doc["controller"] = _controller_table(problem, controller_tf)
    pre = _prefilter_table(problem, prefilter_tf)
    if pre is None:
        doc.pop("prefilter", None)
    else:
        doc["prefilter"] = pre
    ordered = {k: doc[k] for k in ("plant", "design", "specs", "controller", "prefilter", "reference", "synthesis")
               if k in doc}
    label = problem.name or (problem.source.name if problem.source is not None else "problem")
    text = f"# {label}: a design saved by qftopt studio (qftopt verify FILE verifies it)\n\n" + dumps_problem(ordered)
    load_problem(text)
    return text


def _plane_coefficients(G: Any, dt: float | None) -> tuple[list[float], list[float]]:
    """``(num, den)`` in the controller's plane: s, or w' for a discrete ``G`` (its structure and its
    high-frequency gain are those of the w' form, as for ``ControllerStructure(dt=T)``)."""
    if dt is None:
        return tf_coefficients(G)
    from ..wplane import tf_to_w

    tf_coefficients(G, dt=dt)
    return tf_coefficients(tf_to_w(G))


def _structure(G: Any, dt: float | None = None) -> Any:
    from ..controllers import ControllerStructure

    num, den = _plane_coefficients(G, dt)
    integ = 0
    while integ < len(den) - 1 and den[len(den) - 1 - integ] == 0.0:
        integ += 1
    zp = int(np.sum(np.roots(num).imag > 0)) if len(num) > 1 else 0
    pp = int(np.sum(np.roots(den[: len(den) - integ]).imag > 0)) if len(den) - integ > 1 else 0
    try:
        return ControllerStructure(len(num) - 1, len(den) - 1 - integ, integrators=integ, zero_pairs=zp,
                                   pole_pairs=pp, dt=dt)
    except InputError:
        return ControllerStructure(len(num) - 1, len(den) - 1 - integ, integrators=integ, dt=dt)


def _controller_result(problem: Any, G: Any, v: Any, seconds: float) -> Any:
    from ..synthesis import Status, SynthesisResult
    from ..synthesis.diagnostics import design_warnings

    dt = getattr(problem, "sample_time", None)
    num, den = _plane_coefficients(G, dt)             # discrete: k_hf of the w' form (|G(-1)| at degree 0)
    r = len(den) - len(num)
    k = num[0] / den[0]
    wc = math.nan
    if v.nominal_margins is not None:
        wc = float(v.nominal_margins.crossover)
    warnings = design_warnings(problem.templates, G, crossover=wc) if v.success else []
    first = str(v.message).splitlines()[0] if v.message else ""
    return SynthesisResult(
        success=bool(v.success), status=Status.VERIFIED if v.success else Status.VERIFICATION_FAILED,
        message=f"a design from qftopt studio, verified by qftopt.verify: {first}", controller=G,
        structure=_structure(G, dt), params=None, hf_gain=float(k),
        hf_gain_db=20 * math.log10(k) if k > 0 else math.nan, relative_degree=r, crossover=wc,
        objective="hf_gain", objective_value=float(k), verification=v, backend="studio",
        timings={"build_s": 0.0, "solve_s": 0.0, "verify_s": seconds, "total_s": seconds}, warnings=warnings)


def _prefilter_result(problem: Any, F: Any, v: Any, seconds: float) -> Any:
    from ..prefilter import PrefilterResult, PrefilterStructure
    from ..synthesis import Status

    num, den = tf_coefficients(F, "prefilter", getattr(problem, "sample_time", None))
    rows = [c for c in v.specs if c.kind == "tracking"]
    worst = max((c.worst_margin_db for c in rows), default=math.nan)
    ok = bool(rows) and all(c.ok for c in rows) and v.prefilter_stable is not False
    bands = [s.omega for s in problem.tracking if s.omega is not None]
    band = (float(min(b[0] for b in bands)), float(max(b[-1] for b in bands))) if bands else (0.0, math.inf)
    return PrefilterResult(
        success=ok, status=Status.VERIFIED if ok else Status.VERIFICATION_FAILED,
        message="a prefilter from qftopt studio, verified with the controller by qftopt.verify",
        prefilter=F, structure=PrefilterStructure(len(num) - 1, len(den) - 1), margin_fraction=math.nan,
        worst_margin_db=float(worst), objective="studio", objective_value=math.nan, band=band,
        verification=v, timings={"total_s": seconds})


def design_json(problem: Any, controller_tf: Any, prefilter_tf: Any = None, *, verification: Any = None) -> dict:
    """A design document of the same form as ``qftopt design --json`` for a given controller (and prefilter).

    The verification is :func:`qftopt.design_file.verify_design` (what ``qftopt verify`` runs) unless
    one is given; status ``verified`` or ``verification_failed``, backend ``"studio"``. A design that
    fails has ``controller: null`` and the controller under ``best_infeasible_candidate``, as
    ``qftopt design`` writes it.

    Parameters
    ----------
    problem : qftopt.Problem
    controller_tf, prefilter_tf : control.TransferFunction (prefilter optional)
    verification : Verification, optional
        Of exactly this controller and prefilter by :func:`~qftopt.design_file.verify_design`.

    Returns
    -------
    dict
        Plain JSON values (:func:`qftopt.to_jsonable`).

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.examples.load("benchmark_ex2")
    >>> d = design_json(p, control.tf([6.0, 30.0], [0.00333, 1.0]))
    >>> d["status"], d["controller"], d["best_infeasible_candidate"]["worst_violation"]["spec"]
    ('verification_failed', None, 'robust_stability')
    """
    from ..io import to_jsonable

    dt = getattr(problem, "sample_time", None)
    tf_coefficients(controller_tf, dt=dt)
    if prefilter_tf is not None:
        tf_coefficients(prefilter_tf, "prefilter", dt)
    t0 = time.perf_counter()
    v = verification if verification is not None else verify_design(problem, controller_tf, prefilter_tf)
    seconds = time.perf_counter() - t0
    out = design_document(_controller_result(problem, controller_tf, v, seconds))
    out["prefilter"] = None if prefilter_tf is None else _prefilter_result(problem, prefilter_tf, v, seconds).to_dict()
    return to_jsonable(out)


def _list(c: list[float]) -> str:
    return "[" + ", ".join(repr(float(x)) for x in c) + "]"


def python_snippet(controller_tf: Any, prefilter_tf: Any = None, *, title: str | None = None) -> str:
    """python-control code that rebuilds the controller ``G`` and the prefilter ``F`` (exact coefficients).

    Examples
    --------
    >>> import control
    >>> code = python_snippet(control.tf([1.0], [1.0, 2.0]), control.tf([4.0], [1.0, 4.0]))
    >>> ns = {}
    >>> exec(code, ns)
    >>> ns["F"].den[0][0].tolist()
    [1.0, 4.0]
    """
    dt = None if controller_tf.dt in (0, None) else float(controller_tf.dt)
    gn, gd = tf_coefficients(controller_tf, dt=dt)
    tail = "" if dt is None else f", {dt!r}"            # a discrete design: coefficients in z, sample time dt
    lines = [f'"""{title or "A QFT design saved by qftopt studio"}: controller G and prefilter F."""',
             "import control", "", f"G = control.tf({_list(gn)}, {_list(gd)}{tail})"]
    if prefilter_tf is None:
        lines.append("F = None")
    else:
        fn, fd = tf_coefficients(prefilter_tf, "prefilter", dt)
        lines.append(f"F = control.tf({_list(fn)}, {_list(fd)}{tail})")
    return "\n".join(lines) + "\n"


def _is_json(path: Path) -> bool:
    if path.suffix.lower() == ".json":
        return True
    if path.suffix.lower() == ".toml":
        return False
    try:
        return path.read_text(encoding="utf-8").lstrip().startswith("{")
    except OSError as exc:
        raise InputError(f"cannot read '{path}': {exc.strerror or exc}") from None


def load_design(path: str | os.PathLike[str], problem: Any = None) -> tuple[Any, Any, Any]:
    """A saved design back: ``(problem, controller, prefilter)``.

    A problem file (TOML) gives its problem and its ``[controller]``/``[prefilter]`` num/den (None
    where the file has none: a plain problem file); a design JSON gives its controller and prefilter
    (a failed design: its best infeasible candidate), with ``problem`` passed through (the JSON holds
    no problem).

    Parameters
    ----------
    path : path
    problem : qftopt.Problem, optional
        Returned with a JSON design.

    Returns
    -------
    tuple
        ``(Problem or None, control.TransferFunction or None, control.TransferFunction or None)``.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.examples.load("benchmark_ex2")
    >>> _, G, F = load_design(qft.examples.path("benchmark_ex2"))
    >>> G is None and F is None
    True
    """
    from ..io import load_problem

    path = Path(path)
    if _is_json(path):
        saved = read_design(path, candidate=True)
        return problem, saved.controller, saved.prefilter
    loaded = load_problem(path)
    G = loaded.controller.tf if loaded.controller is not None else None
    F = loaded.prefilter.tf if loaded.prefilter is not None else None
    return loaded, G, F


def save_design(path: str | os.PathLike[str], problem: Any, controller_tf: Any, prefilter_tf: Any = None, *,
                verification: Any = None) -> Path:
    """Write the design to ``path``: ``.toml`` a problem file, ``.json`` a design document, ``.py`` a snippet.

    Returns
    -------
    pathlib.Path
        The path written.

    Examples
    --------
    >>> import control, qftopt as qft, tempfile, pathlib
    >>> p = qft.examples.load("benchmark_ex2")
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "g.py"
    >>> save_design(out, p, control.tf([1.0], [1.0, 1.0])).read_text().count("control.tf")
    1
    """
    from ..io import write_json

    path = Path(path)
    kind = path.suffix.lower()
    if kind == ".toml":
        text = problem_with_design(problem, controller_tf, prefilter_tf)
    elif kind == ".py":
        text = python_snippet(controller_tf, prefilter_tf, title=problem.name if problem is not None else None)
    elif kind == ".json":
        write_json(path, design_json(problem, controller_tf, prefilter_tf, verification=verification))
        return path
    else:
        raise InputError(f"save_design: '{path.name}' needs the suffix .toml (problem file), .json (design "
                         "document) or .py (python-control snippet)")
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path
