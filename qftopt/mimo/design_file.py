"""MIMO design documents (``qftopt design --json`` on a plant matrix): writing, reading back, verifying.

The document is :meth:`~.sequential.MimoSynthesisResult.to_dict` with ``"mimo": true`` and ``"n"``::

    {"mimo": true, "n": 2, "success": true, "status": "success", "message": "...",
     "controller": {"loops": [{"num": [...], "den": [...]}, ...]},     # g_1 .. g_n (null: not designed)
     "prefilter": {"loops": [{"num": [...], "den": [...]} or null, ...]} or null,
     "hf_gain": [k_1, ..., k_n], "order": [1, 2], "loop_designs": [...],
     "verification": {..., "specs": [{"element": [i, j], ...}, ...]}, "timings": {...}}

:func:`read_mimo_design` reads it back (``qftopt verify FILE --design design.json``), checking the loop
count against the problem's matrix; on a 1 x 1 matrix a SISO document (``controller = {num, den}``) is
its one loop. :func:`design_mimo_problem` and :func:`verify_mimo_problem` are what the CLI runs on a
:class:`~.problem_file.MimoProblem`.

Examples
--------
>>> d = read_mimo_design({"controller": {"loops": [{"num": [2.0], "den": [1.0, 0.0]},
...                                                {"num": [1.0, 1.0], "den": [1.0, 0.0]}]}}, n=2)
>>> [g.den[0][0].tolist() for g in d.controllers], d.prefilters
([[1.0, 0.0], [1.0, 0.0]], None)
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

from ..exceptions import InputError

__all__ = ["SavedMimoDesign", "read_mimo_design", "mimo_design_document", "design_mimo_problem",
           "verify_mimo_problem", "is_mimo_design"]


def is_mimo_design(doc: Any) -> bool:
    """Whether a design document is a MIMO one (``controller.loops``).

    Examples
    --------
    >>> is_mimo_design({"controller": {"loops": []}}), is_mimo_design({"controller": {"num": [1], "den": [1]}})
    (True, False)
    """
    ctrl = doc.get("controller") if isinstance(doc, Mapping) else None
    if ctrl is None and isinstance(doc, Mapping):
        ctrl = doc.get("best_infeasible_candidate")
    return isinstance(ctrl, Mapping) and "loops" in ctrl


@dataclass(frozen=True)
class SavedMimoDesign:
    """A MIMO design read back from its document (:func:`read_mimo_design`).

    Attributes
    ----------
    controllers : list of control.TransferFunction
        ``g_1 .. g_n``.
    prefilters : list of (TransferFunction or None), or None
        ``f_1 .. f_n`` (None on a channel without one), None without any.
    success : bool or None
    status : str or None
    document : dict
    source : pathlib.Path or None
    """

    controllers: list
    prefilters: list | None
    success: bool | None
    status: str | None
    document: dict
    source: Path | None = None


def read_mimo_design(path_or_doc: Any, *, n: int) -> SavedMimoDesign:
    """Read a MIMO ``qftopt design --json`` document back for an ``n x n`` plant matrix.

    Parameters
    ----------
    path_or_doc : path or mapping
    n : int
        Loops the problem has; a document with another number of loops is an error.

    Raises
    ------
    InputError
        Not a design document; a SISO design for ``n > 1``; a loop count that does not match; a
        loop that was not designed (null); a coefficient that is not a number.

    Examples
    --------
    >>> try:
    ...     read_mimo_design({"controller": {"loops": [{"num": [1.0], "den": [1.0, 0.0]}]}}, n=2)
    ... except InputError as err:
    ...     print(err)
    design document: 1 loop in controller.loops but the problem's plant matrix is 2 x 2 (one controller per loop)
    """
    from ..design_file import _load_document, _tf, _where

    doc, source = _load_document(path_or_doc)
    where = _where(source)
    if "controller" not in doc:
        raise InputError(f"{where}: no 'controller' key (not a qftopt design --json document)")
    ctrl = doc["controller"]
    if ctrl is None:
        raise InputError(f"{where}: the design failed (status {doc.get('status')!r}) and has no controller")
    if not isinstance(ctrl, Mapping):
        raise InputError(f"{where}: 'controller' must be an object, got {ctrl!r}")
    if "loops" not in ctrl:
        if n == 1 and "num" in ctrl:       # a SISO design is the one loop of a 1 x 1 matrix
            return SavedMimoDesign([_tf(ctrl, where, "controller")], _siso_prefilter(doc, where),
                                   _success(doc), _status(doc), doc, source)
        raise InputError(f"{where}: a SISO design (controller num/den) for a {n} x {n} plant matrix: a MIMO design "
                         "has controller = {\"loops\": [{\"num\", \"den\"}, ...]}, one per loop")
    loops = ctrl["loops"]
    if not isinstance(loops, list):
        raise InputError(f"{where}: controller.loops must be a list of {{num, den}} objects, got {loops!r}")
    if len(loops) != n:
        raise InputError(f"{where}: {len(loops)} loop{'s' if len(loops) != 1 else ''} in controller.loops but the "
                         f"problem's plant matrix is {n} x {n} (one controller per loop)")
    controllers = []
    for k, block in enumerate(loops):
        if block is None:
            raise InputError(f"{where}: controller.loops[{k}] (g_{k + 1}) is null: loop {k + 1} was not designed "
                             f"(status {doc.get('status')!r})")
        if not isinstance(block, Mapping):
            raise InputError(f"{where}: controller.loops[{k}] must be an object with num and den, got {block!r}")
        controllers.append(_tf(block, where, f"controller.loops[{k}]"))
    prefilters = None
    pre = doc.get("prefilter")
    if isinstance(pre, Mapping):
        blocks = pre.get("loops")
        if not isinstance(blocks, list) or len(blocks) != n:
            raise InputError(f"{where}: prefilter.loops must be a list of {n} {{num, den}} objects (or null), "
                             f"got {blocks!r}")
        prefilters = [None if b is None else _tf(b, where, f"prefilter.loops[{k}]") for k, b in enumerate(blocks)]
        if all(f is None for f in prefilters):
            prefilters = None
    elif pre is not None:
        raise InputError(f"{where}: prefilter must be {{\"loops\": [...]}} or null, got {pre!r}")
    return SavedMimoDesign(controllers, prefilters, _success(doc), _status(doc), doc, source)


def _siso_prefilter(doc: Mapping, where: str) -> list | None:
    from ..design_file import _tf

    pre = doc.get("prefilter")
    if isinstance(pre, Mapping) and pre.get("num") is not None:
        return [_tf(pre, where, "prefilter")]
    return None


def _success(doc: Mapping) -> bool | None:
    s = doc.get("success")
    return s if isinstance(s, bool) else None


def _status(doc: Mapping) -> str | None:
    s = doc.get("status")
    return s if isinstance(s, str) else None


def mimo_design_document(res: Any) -> dict:
    """The ``qftopt design --json`` document of a :class:`~.sequential.MimoSynthesisResult`.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> d = mimo_design_document(NS(to_dict=lambda: {"controller": {"loops": [None, None]}, "success": False}))
    >>> d["mimo"], d["n"]
    (True, 2)
    """
    out = dict(res.to_dict())
    loops = (out.get("controller") or {}).get("loops") or []
    return {"mimo": True, "n": len(loops), **out}


def _verify_keywords(problem: Any) -> dict:
    kw: dict[str, Any] = {"design_omega": problem.omega}
    if problem.verify_omega is not None:
        kw["extra_omega"] = problem.verify_omega   # added to the verification grid, as for SISO
    return kw


def verify_mimo_problem(problem: Any, controllers: Any, prefilters: Any = None) -> Any:
    """:func:`~.verify.verify_mimo` of given controllers (and prefilters) on a MIMO problem, as
    ``qftopt verify`` runs it: the plant's box, every element spec, the design frequencies.

    Raises
    ------
    InputError
        A number of controllers (or prefilters) that is not the matrix size.
    """
    n = problem.n
    if len(controllers) != n:
        raise InputError(f"{len(controllers)} controllers for a {n} x {n} plant matrix (one per loop)")
    if prefilters is not None and len(prefilters) != n:
        raise InputError(f"{len(prefilters)} prefilters for a {n} x {n} plant matrix (one per channel)")
    from .verify import verify_mimo

    pc = getattr(problem, "design_precompensator", None)
    plant = problem.plant if pc is None else pc.apply(problem.plant)   # the loop P Kp diag(g)
    return verify_mimo(plant, problem.specs, list(controllers), prefilters=prefilters,
                       **_verify_keywords(problem))


def design_mimo_problem(problem: Any, *, backend: str | None = None, options: dict | None = None,
                        zeros: int | None = None, poles: int | None = None,
                        progress: Callable[[str], None] | None = None) -> Any:
    """:func:`~.sequential.synthesize_mimo` on a MIMO problem, as ``qftopt design`` runs it: the problem's
    templates, specs, ``[controller] loops`` (``zeros``/``poles`` override every loop), ``order`` and
    ``[synthesis]`` backend and options.

    Raises
    ------
    InputError
        No ``[controller] loops`` (and no ``zeros``/``poles``), or a ``[synthesis]`` objective other than
        ``hf_gain`` (sequential loop closing minimizes each loop's k_hf).
    """
    from ..controllers import ControllerStructure
    from .sequential import synthesize_mimo

    n = problem.n
    structures = problem.structures
    if zeros is not None or poles is not None:
        base = structures or [None] * n
        tables = problem.loops or [None] * n
        structures = []
        for b, t in zip(base, tables):
            z = zeros if zeros is not None else (b.zeros if b is not None else None)
            p = poles if poles is not None else (b.poles if b is not None else None)
            if z is None or p is None:
                raise InputError("--zeros and --poles: give both, or [controller] loops in the problem file")
            structures.append(ControllerStructure(z, p, integrators=t.integrators if t else 0,
                                                  complex_pairs=t.complex_pairs if t else True))
    if structures is None:
        raise InputError(f"no controller structure: give [controller] loops = [{{ zeros = .., poles = .. }}, ...] "
                         f"(one per loop, {n} in all) in the problem file, or --zeros and --poles for every loop")
    syn = dict(problem.synthesis or {})
    if syn.get("objective", "hf_gain") != "hf_gain":
        raise InputError(f"[synthesis] objective = {syn['objective']!r}: a MIMO (sequential) design minimizes the "
                         "high-frequency gain of each loop; only objective = \"hf_gain\" is supported")
    opts = dict(syn.get("options") or {})
    opts.update(options or {})
    return synthesize_mimo(problem.templates, problem.specs, structures, order=problem.order,
                           backend=backend or syn.get("backend", "ipopt"), options=opts or None,
                           verify_options=_verify_keywords(problem), progress=progress,
                           precompensator=getattr(problem, "design_precompensator", None))
