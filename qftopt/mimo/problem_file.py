"""The MIMO parts of a problem file: a plant matrix, element specs, one controller per loop.

:func:`qftopt.load_problem` (through :meth:`qftopt.Problem.from_dict`) hands a document whose
``[plant]`` has a ``matrix`` key to :meth:`MimoProblem.from_dict`, and returns the
:class:`MimoProblem`; a SISO document is read as before, except that a spec ``element`` on it is
an error naming the spec (:func:`check_siso_document`). The format (``docs/problem-files.md``,
section "Plant matrices (MIMO)")::

    [plant]
    matrix = [["a/(s*s+0.03*a*s+10)", "(3+0.5*a)/(s*s+0.03*a*s+10)"],
              ["1/(s*s+0.03*a*s+10)", "8/(s*s+0.03*a*s+10)"]]   # n x n expressions, "0" a zero
    parameters = { a = [6, 8] }          # one box for every element (as a SISO plant)
    nominal = { a = 6 }
    delay = 0.1                          # optional, common to every element (one element's own
                                         # delay is written in it: "exp(-0.5*s)/(s+1)")
    sampling = { method = "grid", points = 5 }

    [[specs]]
    kind = "sensitivity"
    bound = 1.8
    element = [1, 1]                     # required on a plant matrix (1-based, as s_ij)

    [controller]                         # optional (qftopt design needs it)
    loops = [{ zeros = 4, poles = 4, integrators = 1 },    # one [controller] table per loop,
             { zeros = 4, poles = 4, integrators = 1 }]    # g_1 ... g_n (num/den: a hand design)
    order = [1, 2]                       # optional: the loop-closing order, a permutation of 1..n
    precompensator = "dynamic"           # optional: a decoupling Kp before diag(g) ("constant", "dynamic",
                                         # or { kind = "constant", omega = 0.1 }; docs/mimo_heat_exchanger.md)

    [prefilter]                          # optional: the diagonal prefilter F = diag(f_1..f_n)
    channels = [{ zeros = 0, poles = 2 }, {}]   # one [prefilter] table per channel; {}: f_i = 1

A 1 x 1 matrix is allowed (its specs may omit ``element``: it is (1, 1)). Not supported on a plant
matrix (each an error naming the key): ``expression`` with ``matrix``, ``variable = "z"``,
``[design] sample_time``, ``[design] reduce_templates = true`` and a ``[reference]`` table.

Examples
--------
>>> from qftopt import load_problem
>>> p = load_problem('''
... [plant]
... matrix = [["1/(s+a)", "0.1/(s+1)"], ["0.2/(s+1)", "2/(s+a)"]]
... parameters = { a = [1, 2] }
... [design]
... frequencies = [0.1, 1]
... [[specs]]
... kind = "sensitivity"
... bound = 2
... element = [1, 1]
... [controller]
... loops = [{ zeros = 0, poles = 1 }, { zeros = 1, poles = 1, integrators = 1 }]
... ''')
>>> type(p).__name__, p.n, p.specs[0].element, [lp.integrators for lp in p.loops]
('MimoProblem', 2, (1, 1), [0, 1])
>>> p.templates.values.shape
(2, 5, 2, 2)
"""
from __future__ import annotations

import functools
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ExpressionError, InputError, ProblemFileError, SpecError
from ..plant import UncertainPlant
from ..specs import Spec, check_elements
from .plant import MatrixPlant, MatrixTemplateSet, check_square_matrix

__all__ = ["MimoProblem", "is_mimo_document", "check_siso_document", "parse_matrix_plant",
           "MATRIX_PLANT_KEYS", "MIMO_CONTROLLER_KEYS", "MIMO_PREFILTER_KEYS", "MIMO_TABLES"]

#: Keys of ``[plant]`` for a plant matrix.
MATRIX_PLANT_KEYS: tuple[str, ...] = ("matrix", "variable", "parameters", "nominal", "delay", "sampling", "name")
#: Keys of ``[controller]`` for a plant matrix.
MIMO_CONTROLLER_KEYS: tuple[str, ...] = ("loops", "order", "precompensator")
#: Keys of a ``[controller] precompensator`` table.
PRECOMPENSATOR_KEYS: tuple[str, ...] = ("kind", "omega", "fast_pole", "digits")
#: Keys of ``[prefilter]`` for a plant matrix.
MIMO_PREFILTER_KEYS: tuple[str, ...] = ("channels",)
#: Tables of a MIMO problem file.
MIMO_TABLES: tuple[str, ...] = ("plant", "design", "specs", "controller", "prefilter", "synthesis")


def _io() -> Any:
    from .. import io

    return io


def is_mimo_document(document: Any) -> bool:
    """Whether a parsed problem file has a plant matrix (``[plant] matrix``).

    Examples
    --------
    >>> is_mimo_document({"plant": {"matrix": [["1/(s+1)"]]}}), is_mimo_document({"plant": {"expression": "1"}})
    (True, False)
    """
    plant = document.get("plant") if isinstance(document, Mapping) else None
    return isinstance(plant, Mapping) and "matrix" in plant


def check_siso_document(document: Mapping[str, Any]) -> None:
    """Raise a :class:`ProblemFileError` naming the spec when a SISO document has a spec ``element``.

    Examples
    --------
    >>> try:
    ...     check_siso_document({"plant": {"expression": "1/s"},
    ...                          "specs": [{"kind": "sensitivity", "bound": 2, "element": [1, 2]}]})
    ... except ProblemFileError as err:
    ...     print(err.table, err.key)
    specs[0] element
    """
    specs = document.get("specs")
    if not isinstance(specs, (list, tuple)):
        return
    for i, table in enumerate(specs):
        if isinstance(table, Mapping) and "element" in table:
            kind = table.get("kind")
            label = f"specs[{i}] ({kind})" if isinstance(kind, str) else f"specs[{i}]"
            raise ProblemFileError(
                f"{label}: element: element = {_show(table['element'])} is given but the plant is SISO "
                "([plant] expression); element specs need a plant matrix: [plant] matrix = [[\"...\", \"...\"], "
                "[\"...\", \"...\"]]", key="element", table=f"specs[{i}]")


def _show(value: Any) -> str:
    return _io()._show(value)


# ------------------------------------------------------------------------------------- [plant]
def parse_matrix_plant(table: Any) -> tuple[MatrixPlant, Any]:
    """The :class:`MatrixPlant` of a ``[plant]`` table with ``matrix`` and its raw ``sampling`` value.

    Errors name the key: ``matrix`` (not square, rows of unequal length), ``matrix[i][j]`` (0-based
    in the key, the element ``(i+1, j+1)`` in the message) for an element that does not parse.

    Examples
    --------
    >>> P, _ = parse_matrix_plant({"matrix": [["1/(s+k)", "0"], ["1", "2"]], "parameters": {"k": [1, 2]}})
    >>> P.n, P.element(1, 0).expression
    (2, '1')
    >>> try:
    ...     parse_matrix_plant({"matrix": [["1/(s+k)", "0"], ["1", "2/(s+"]], "parameters": {"k": [1, 2]}})
    ... except ProblemFileError as err:
    ...     print(err.key)
    matrix[1][1]
    """
    io = _io()
    if not isinstance(table, Mapping):
        raise ProblemFileError(f"[plant] must be a table, got {_show(table)}", key="plant", table=None)
    ctx = io._Ctx("plant")
    if "expression" in table:
        raise ctx.error("expression", "give either expression (a SISO plant) or matrix (a plant matrix), not both")
    ctx.check_keys(table, MATRIX_PLANT_KEYS)
    if table.get("variable", "s") != "s":
        raise ctx.error("variable", f"a plant matrix is in s; variable = {_show(table['variable'])} (a plant "
                        "given in z) is for SISO plants only")
    try:
        rows = check_square_matrix(table["matrix"], "plant matrix")
    except InputError as exc:
        raise ctx.error("matrix", str(exc).removeprefix("plant matrix: ")) from None
    params = io._parse_parameters(ctx, table.get("parameters", {}))
    delay = io._parse_delay(ctx, table["delay"], params) if "delay" in table else None
    box = dict(params)
    if isinstance(delay, tuple):
        box["delay"] = delay
    nominal = io._parse_nominal(ctx, table.get("nominal", {}), box)
    name = io._string(ctx, "name", table["name"]) if "name" in table else None
    elements: list[list[UncertainPlant]] = []
    for i, row in enumerate(rows):
        out = []
        for j, expr in enumerate(row):
            key, label = f"matrix[{i}][{j}]", f"element ({i + 1}, {j + 1})"
            if not isinstance(expr, str):
                raise ctx.error(key, f"{label} must be an expression string, got {_show(expr)}")
            if not expr.strip():
                raise ctx.error(key, f"{label} is empty (write \"0\" for a zero element)")
            try:
                out.append(UncertainPlant.from_expression(expr, params, nominal, delay=delay,
                                                          name=f"p{i + 1}{j + 1}"))
            except ExpressionError as exc:
                msg = str(exc).removeprefix("plant expression: ")
                err = ctx.error(key, f"{label} {expr!r} does not parse: {msg}")
                err.token = getattr(exc, "token", None)  # type: ignore[attr-defined]
                raise err from None
            except InputError as exc:
                raise ctx.error(key, f"{label} {expr!r}: cannot build it: {exc}") from None
        elements.append(out)
    try:
        plant = MatrixPlant(elements, name=name)
    except InputError as exc:
        raise ctx.error("matrix", str(exc)) from None
    return plant, table.get("sampling")


# ------------------------------------------------------------------------------------- [[specs]]
def _parse_element(ctx: Any, value: Any, n: int) -> tuple[int, int]:
    if (isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence) or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        raise ctx.error("element", f"expected [i, j], two integer indices (1-based, as s_ij), got {_show(value)}")
    i, j = (int(v) for v in value)
    if not (1 <= i <= n and 1 <= j <= n):
        raise ctx.error("element", f"[{i}, {j}] is outside the {n} x {n} plant matrix (indices are 1-based, "
                        f"1..{n})")
    return i, j


def _parse_specs(value: Any, design_omega: np.ndarray, n: int) -> tuple[Spec, ...]:
    io = _io()
    if isinstance(value, (list, tuple)):
        stripped = []
        for t in value:
            stripped.append({k: v for k, v in t.items() if k != "element"} if isinstance(t, Mapping) else t)
    else:
        stripped = value
    specs = io._parse_specs(stripped, design_omega)   # every check of a SISO spec, by io
    out = []
    for k, (table, spec) in enumerate(zip(value, specs)):
        ctx = io._Ctx(f"specs[{k}]", label=f"specs[{k}] ({spec.kind})")
        if "element" in table:
            i, j = _parse_element(ctx, table["element"], n)
        elif n == 1:
            i, j = 1, 1
        else:
            raise ctx.error(
                "element", f"missing: on a {n} x {n} plant matrix every spec names its closed-loop element, "
                "element = [i, j] (1-based, as s_ij)")
        try:
            out.append(spec.at_element(i, j))
        except SpecError as exc:
            raise ctx.error("element", str(exc)) from None
    return tuple(out)


# ------------------------------------------------------------------------------------- [controller]
def _relabel(err: ProblemFileError, table: str, entry: str, key_prefix: str) -> ProblemFileError:
    msg = str(err)
    head = f"[{table}]"
    msg = f"{head} {entry}" + msg[len(head):] if msg.startswith(head) else f"{head} {entry}: {msg}"
    key = f"{key_prefix}.{err.key}" if err.key and err.key != table else key_prefix
    return ProblemFileError(msg, key=key, table=table)


def _parse_loops(value: Any, n: int) -> tuple[tuple[Any, ...] | None, tuple[int, ...] | None]:
    io = _io()
    if not isinstance(value, Mapping):
        raise ProblemFileError(f"[controller] must be a table, got {_show(value)}", key="controller", table=None)
    ctx = io._Ctx("controller")
    siso = [k for k in value if k in io._CONTROLLER_KEYS]
    if siso:
        raise ctx.error(siso[0], f"a {n} x {n} plant matrix has one controller per loop (G = diag(g_1..g_{n})): "
                        "write loops = [{ zeros = .., poles = .., integrators = .. }, ...], one table per loop")
    ctx.check_keys(value, MIMO_CONTROLLER_KEYS)
    if "loops" not in value:
        raise ctx.missing("loops")
    loops_raw = value["loops"]
    if not isinstance(loops_raw, (list, tuple)) or not all(isinstance(t, Mapping) for t in loops_raw):
        raise ctx.error("loops", f"expected an array of tables [{{ zeros = .., poles = .. }}, ...], one per loop, "
                        f"got {_show(loops_raw)}")
    if len(loops_raw) != n:
        raise ctx.error("loops", f"{len(loops_raw)} loop table{'s' if len(loops_raw) != 1 else ''} for a {n} x {n} "
                        f"plant matrix: give one per loop (g_1 .. g_{n}), {n} in all")
    loops = []
    for k, t in enumerate(loops_raw):
        try:
            loops.append(io.ControllerTable.from_table(t))
        except ProblemFileError as err:
            raise _relabel(err, "controller", f"loops[{k}] (loop {k + 1}, g_{k + 1})", f"loops[{k}]") from None
    order = None
    if "order" in value:
        order = _parse_order(ctx, value["order"], n)
    return tuple(loops), order


def _parse_precompensator(value: Any) -> dict[str, Any]:
    """``[controller] precompensator``: a kind, or a table of :func:`~.precompensator.decoupling_precompensator`
    keywords, as a dict ``{"kind": ..., ...}``."""
    ctx = _io()._Ctx("controller")
    kinds = ("constant", "dynamic")
    table = {"kind": value} if isinstance(value, str) else value
    if not isinstance(table, Mapping):
        raise ctx.error("precompensator", f"expected \"constant\", \"dynamic\" or a table {{ kind = .., omega = .. }}, "
                        f"got {_show(value)}")
    for key in table:
        if key not in PRECOMPENSATOR_KEYS:
            raise ctx.error("precompensator", f"unknown key {key!r} (valid: {', '.join(PRECOMPENSATOR_KEYS)})")
    kind = table.get("kind")
    if kind not in kinds:
        raise ctx.error("precompensator", f"kind = {_show(kind)}: expected \"constant\" or \"dynamic\"")
    out: dict[str, Any] = {"kind": kind}
    for key in ("omega", "fast_pole"):
        if key in table:
            v = table[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ctx.error("precompensator", f"{key} = {_show(v)}: expected a frequency >= 0 (rad/s)")
            out[key] = float(v)
    if "digits" in table:
        v = table["digits"]
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 17:
            raise ctx.error("precompensator", f"digits = {_show(v)}: expected an integer 1..17")
        out["digits"] = v
    if kind == "constant" and ({"fast_pole", "digits"} & set(out)):
        raise ctx.error("precompensator", "fast_pole and digits are for kind = \"dynamic\"")
    if kind == "dynamic" and "omega" in out:
        raise ctx.error("precompensator", "omega is for kind = \"constant\" (the dynamic kind inverts the nominal "
                        "at every frequency)")
    return out


def _parse_order(ctx: Any, value: Any, n: int) -> tuple[int, ...]:
    if (not isinstance(value, (list, tuple)) or
            not all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        raise ctx.error("order", f"expected an array of loop numbers (1-based), e.g. {list(range(1, n + 1))}, "
                        f"got {_show(value)}")
    if sorted(value) != list(range(1, n + 1)):
        raise ctx.error("order", f"{list(value)} is not a permutation of 1..{n} (each loop of the {n} x {n} plant "
                        "matrix once, 1-based)")
    return tuple(int(v) for v in value)


def _parse_prefilters(value: Any, n: int) -> tuple[Any, ...]:
    io = _io()
    if not isinstance(value, Mapping):
        raise ProblemFileError(f"[prefilter] must be a table, got {_show(value)}", key="prefilter", table=None)
    ctx = io._Ctx("prefilter")
    siso = [k for k in value if k in io._PREFILTER_KEYS]
    if siso:
        raise ctx.error(siso[0], f"a {n} x {n} plant matrix has one prefilter per channel (F = diag(f_1..f_{n})): "
                        "write channels = [{ zeros = .., poles = .. }, ...], one table per channel ({} for f_i = 1)")
    ctx.check_keys(value, MIMO_PREFILTER_KEYS)
    if "channels" not in value:
        raise ctx.missing("channels")
    raw = value["channels"]
    if not isinstance(raw, (list, tuple)) or not all(isinstance(t, Mapping) for t in raw):
        raise ctx.error("channels", f"expected an array of tables, one per channel, got {_show(raw)}")
    if len(raw) != n:
        raise ctx.error("channels", f"{len(raw)} channel table{'s' if len(raw) != 1 else ''} for a {n} x {n} plant "
                        f"matrix: give one per channel (f_1 .. f_{n}; {{}} for no prefilter on a channel)")
    out = []
    for k, t in enumerate(raw):
        if not t:
            out.append(None)
            continue
        try:
            out.append(io.PrefilterTable.from_table(t))
        except ProblemFileError as err:
            raise _relabel(err, "prefilter", f"channels[{k}] (channel {k + 1}, f_{k + 1})", f"channels[{k}]") from None
    return tuple(out)


# ------------------------------------------------------------------------------------- the problem
def _default_sampling() -> dict[str, Any]:
    return {"method": "grid", "points": 5}


def _default_synthesis() -> dict[str, Any]:
    return _io()._parse_synthesis({})


@dataclass(frozen=True, eq=False, repr=False)
class MimoProblem:
    """A validated MIMO design problem: a plant matrix, element specs, one controller per loop.

    What :func:`qftopt.load_problem` returns for a problem file with ``[plant] matrix``; the fields
    common with :class:`qftopt.Problem` have the same meaning.

    Parameters
    ----------
    plant : MatrixPlant
    omega : array_like
        Design frequencies (rad/s).
    specs : sequence of Spec
        Each with its ``element`` (checked against the matrix by :func:`qftopt.specs.check_elements`).
    sampling : dict, optional
        As :attr:`qftopt.Problem.sampling`.
    loops : tuple of ControllerTable, optional
        The ``[controller] loops``: the structure (or given ``num``/``den``) of ``g_1 .. g_n``.
    order : tuple of int, optional
        The loop-closing order (1-based permutation), None: the synthesis chooses.
    prefilters : tuple of (PrefilterTable or None), optional
        The ``[prefilter] channels`` (None on a channel without prefilter).
    synthesis : dict, optional
    phase_step_deg : float, default 1.0
    source : pathlib.Path, optional
    name, description : str, optional
    verify_omega : ndarray, optional

    Examples
    --------
    >>> import qftopt as qft
    >>> P = qft.mimo.MatrixPlant.from_expressions([["1/(s+a)", "0"], ["0", "1/(s+1)"]], {"a": (1, 2)})
    >>> p = MimoProblem(P, [1.0], [qft.Sensitivity(2.0, element=(2, 2))], sampling={"method": "grid", "points": 3})
    >>> p.n, p.templates.values.shape, p.controllers
    (2, (1, 3, 2, 2), None)
    """

    plant: MatrixPlant
    omega: np.ndarray
    specs: tuple[Spec, ...]
    sampling: dict[str, Any] = field(default_factory=_default_sampling)
    loops: tuple[Any, ...] | None = None
    order: tuple[int, ...] | None = None
    prefilters: tuple[Any, ...] | None = None
    synthesis: dict[str, Any] = field(default_factory=_default_synthesis)
    phase_step_deg: float = 1.0
    source: Path | None = None
    name: str | None = None
    description: str | None = None
    verify_omega: np.ndarray | None = None
    precompensator: dict[str, Any] | None = None

    #: MIMO problems are continuous (no ``[design] sample_time``).
    sample_time = None
    #: No ``[reference]`` table on a plant matrix.
    reference = None
    reduce_templates = False

    def __post_init__(self) -> None:
        io = _io()
        if not isinstance(self.plant, MatrixPlant):
            raise ProblemFileError(f"plant must be a MatrixPlant, got {type(self.plant).__name__}", key="plant",
                                   table=None)
        design = io._Ctx("design")
        omega = io._frequency_list(design, "frequencies", self.omega)
        omega.setflags(write=False)
        object.__setattr__(self, "omega", omega)
        specs = tuple(self.specs) if isinstance(self.specs, (list, tuple)) else (self.specs,)
        if not specs:
            raise ProblemFileError("a problem needs at least one spec", key="specs", table=None)
        n = self.plant.n
        for i, spec in enumerate(specs):
            if not isinstance(spec, Spec):
                raise ProblemFileError(f"specs[{i}]: expected a Spec, got {type(spec).__name__}", key=f"specs[{i}]",
                                       table=None)
            try:
                spec.check_frequencies(omega)
            except SpecError as exc:
                raise ProblemFileError(f"specs[{i}] ({spec.kind}): {exc}", key="frequencies",
                                       table=f"specs[{i}]") from None
            if spec.element is None:
                if n != 1:
                    raise ProblemFileError(f"specs[{i}] ({spec.kind}): element: missing: on a {n} x {n} plant "
                                           "matrix every spec names its element (element=(i, j), 1-based)",
                                           key="element", table=f"specs[{i}]")
                specs = specs[:i] + (spec.at_element(1, 1),) + specs[i + 1:]
        try:
            check_elements(specs, n)
        except SpecError as exc:
            msg = str(exc)
            k = int(msg.split()[1]) - 1 if msg.startswith("spec ") and msg.split()[1].isdigit() else None
            raise ProblemFileError(msg, key="element", table=None if k is None else f"specs[{k}]") from None
        object.__setattr__(self, "specs", specs)
        object.__setattr__(self, "sampling", io._parse_sampling(io._Ctx("plant"), self.sampling, self.plant))
        if self.loops is not None:
            loops = tuple(t if isinstance(t, io.ControllerTable) else io.ControllerTable.from_table(t)
                          for t in self.loops)
            if len(loops) != n:
                raise ProblemFileError(f"[controller] loops: {len(loops)} loops for a {n} x {n} plant matrix: give "
                                       f"one per loop (g_1 .. g_{n})", key="loops", table="controller")
            object.__setattr__(self, "loops", loops)
        if self.order is not None:
            object.__setattr__(self, "order", _parse_order(io._Ctx("controller"), list(self.order), n))
        if self.prefilters is not None:
            pre = tuple(t if t is None or isinstance(t, io.PrefilterTable) else io.PrefilterTable.from_table(t)
                        for t in self.prefilters)
            if len(pre) != n:
                raise ProblemFileError(f"[prefilter] channels: {len(pre)} channels for a {n} x {n} plant matrix",
                                       key="channels", table="prefilter")
            object.__setattr__(self, "prefilters", pre)
        object.__setattr__(self, "synthesis", io._parse_synthesis(self.synthesis))
        object.__setattr__(self, "phase_step_deg", io._parse_phase_step(design, self.phase_step_deg))
        if self.source is not None:
            object.__setattr__(self, "source", Path(self.source))
        if self.precompensator is not None:
            object.__setattr__(self, "precompensator", _parse_precompensator(self.precompensator))
        if self.verify_omega is not None:
            vo = io._parse_verify_frequencies(design, self.verify_omega)
            vo.setflags(write=False)
            object.__setattr__(self, "verify_omega", vo)

    # -- reading ------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, document: Mapping[str, Any], *, source: str | os.PathLike[str] | None = None
                  ) -> "MimoProblem":
        """Build a MIMO problem from a parsed problem file with ``[plant] matrix``.

        Raises
        ------
        ProblemFileError
            Naming the table and key (see the module docstring).

        Examples
        --------
        >>> doc = {"plant": {"matrix": [["2/(s+1)"]]}, "design": {"frequencies": [1.0]},
        ...        "specs": [{"kind": "sensitivity", "bound": 1.3}]}
        >>> MimoProblem.from_dict(doc).specs[0].element
        (1, 1)
        """
        io = _io()
        if not isinstance(document, Mapping):
            raise ProblemFileError(f"a problem must be a table of tables, got {type(document).__name__}", key=None,
                                   table=None)
        for key in document:
            if key == "reference":
                raise ProblemFileError("[reference] (the least-peak-input reference prefilter) is for SISO "
                                       "problems; a plant matrix cannot have it", key="reference", table=None)
            if key not in MIMO_TABLES:
                hint = io._suggest(key, MIMO_TABLES)
                if isinstance(document[key], Mapping):
                    raise ProblemFileError(f"unknown table [{key}]{hint} (valid tables: {', '.join(MIMO_TABLES)})",
                                           key=key, table=None)
                raise io._Ctx(None).unknown(key, MIMO_TABLES)
        if "design" not in document:
            raise ProblemFileError("missing required table [design]", key="design", table=None)
        plant, sampling = parse_matrix_plant(document["plant"])
        design = io._parse_design(document["design"])
        dctx = io._Ctx("design")
        if design["sample_time"] is not None:
            raise dctx.error("sample_time", "sampled (digital) designs of a plant matrix are not supported: MIMO "
                             "problems are continuous")
        if design["reduce_templates"]:
            raise dctx.error("reduce_templates", "template reduction is for SISO templates; a plant matrix keeps "
                             "every sampled plant")
        n = plant.n
        specs = _parse_specs(document.get("specs"), design["omega"], n)
        loops, order = _parse_loops(document["controller"], n) if "controller" in document else (None, None)
        pre = document["controller"].get("precompensator") if "controller" in document else None
        prefilters = _parse_prefilters(document["prefilter"], n) if "prefilter" in document else None
        return cls(plant=plant, omega=design["omega"], specs=specs, sampling=sampling, loops=loops, order=order,
                   prefilters=prefilters, synthesis=io._parse_synthesis(document.get("synthesis")),
                   phase_step_deg=design["phase_step_deg"], source=None if source is None else Path(source),
                   name=design["name"], description=design["description"], verify_omega=design["verify_omega"],
                   precompensator=None if pre is None else _parse_precompensator(pre))

    # -- derived ------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Size of the plant matrix (inputs = outputs = loops)."""
        return self.plant.n

    @property
    def dt(self) -> None:
        """The time base: always continuous (None)."""
        return None

    @property
    def controller(self) -> None:
        """None: a MIMO problem has :attr:`loops` (one ``[controller]`` table per loop) instead."""
        return None

    @property
    def prefilter(self) -> None:
        """None: a MIMO problem has :attr:`prefilters` (one per channel) instead."""
        return None

    @property
    def design_plant(self) -> MatrixPlant:
        return self.plant

    @functools.cached_property
    def templates(self) -> MatrixTemplateSet:
        """The matrix templates at :attr:`omega` (cached).

        Raises
        ------
        ProblemFileError
            If some plant of the box is singular at a design frequency (naming the plant and its
            parameters) or cannot be evaluated there.
        """
        s = self.sampling
        method = s["method"]
        try:
            return MatrixTemplateSet.from_plant(self.plant, self.omega, sampling=method, points=s.get("points"),
                                                samples=s.get("samples"),
                                                seed=s.get("seed") if method == "random" else None)
        except InputError as exc:
            raise ProblemFileError(f"[plant] matrix: cannot compute the matrix templates at the [design] "
                                   f"frequencies: {exc}", key="matrix", table="plant") from exc

    @functools.cached_property
    def design_precompensator(self) -> Any:
        """The :class:`~.precompensator.Precompensator` of ``[controller] precompensator`` (None without one)."""
        if self.precompensator is None:
            return None
        from .precompensator import decoupling_precompensator

        kw = dict(self.precompensator)
        try:
            return decoupling_precompensator(self.plant, kw.pop("kind"), **kw)
        except InputError as exc:
            raise ProblemFileError(f"[controller] precompensator: {exc}", key="precompensator",
                                   table="controller") from None

    @property
    def phases_deg(self) -> np.ndarray:
        """Nichols phase grid in degrees (as :attr:`qftopt.Problem.phases_deg`)."""
        return np.linspace(-360.0, 0.0, int(round(360.0 / self.phase_step_deg)) + 1)

    @property
    def tracking(self) -> tuple[Spec, ...]:
        from ..specs import Tracking

        return tuple(s for s in self.specs if isinstance(s, Tracking))

    @property
    def structures(self) -> list[Any] | None:
        """The :class:`~qftopt.controllers.ControllerStructure` of every loop (None without ``loops``).

        Examples
        --------
        >>> import qftopt as qft
        >>> doc = {"plant": {"matrix": [["1/(s+1)"]]}, "design": {"frequencies": [1.0]},
        ...        "specs": [{"kind": "sensitivity", "bound": 2}], "controller": {"loops": [{"zeros": 1, "poles": 2}]}}
        >>> [s.label for s in qft.load_problem(doc).structures]
        ['1/2']
        """
        if self.loops is None:
            return None
        from ..controllers import ControllerStructure

        return [ControllerStructure(t.zeros, t.poles, integrators=t.integrators, complex_pairs=t.complex_pairs)
                for t in self.loops]

    @property
    def controllers(self) -> list[Any] | None:
        """The given controllers ``[g_1, ..., g_n]`` (every loop's ``num``/``den``), else None."""
        if self.loops is None or any(t.tf is None for t in self.loops):
            return None
        return [t.tf for t in self.loops]

    @property
    def given_prefilters(self) -> list[Any] | None:
        """The given prefilters ``[f_1, ..., f_n]`` (None on a channel without one; None without any given)."""
        if self.prefilters is None or not any(t is not None and t.tf is not None for t in self.prefilters):
            return None
        return [None if t is None else t.tf for t in self.prefilters]

    def __repr__(self) -> str:
        parts = [f"plant={self.n}x{self.n} matrix{self.plant.parameter_names}", f"omega={self.omega.tolist()}",
                 f"specs=[{', '.join(f'{s.kind}{list(s.element)}' for s in self.specs)}]"]
        if self.loops is not None:
            parts.append(f"loops=[{', '.join(f'{t.zeros}/{t.poles}' for t in self.loops)}]")
        if self.order is not None:
            parts.append(f"order={list(self.order)}")
        if self.name is not None:
            parts.insert(0, f"name={self.name!r}")
        if self.source is not None:
            parts.append(f"source='{self.source}'")
        return f"MimoProblem({', '.join(parts)})"

    # -- writing ------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The problem as a problem-file document (:func:`qftopt.load_problem` reads it back).

        Examples
        --------
        >>> doc = {"plant": {"matrix": [["2/(s+1)"]]}, "design": {"frequencies": [1.0]},
        ...        "specs": [{"kind": "sensitivity", "bound": 1.3}]}
        >>> MimoProblem.from_dict(doc).to_dict()["specs"]
        [{'kind': 'sensitivity', 'bound': 1.3, 'element': [1, 1]}]
        """
        io = _io()
        plant = self.plant
        ref = plant.elements[0][0]
        params: dict[str, Any] = {}
        for name, (lo, hi) in plant.bounds.items():
            params[name] = lo if lo == hi else [lo, hi]
        table: dict[str, Any] = {"matrix": plant.expressions, "parameters": params, "nominal": plant.nominal}
        if ref.delay_parameter is not None:
            table["delay"] = ref.delay_parameter
        elif ref.fixed_delay:
            table["delay"] = ref.fixed_delay
        if plant.name is not None:
            table["name"] = plant.name
        table["sampling"] = json.loads(json.dumps(self.sampling))
        design: dict[str, Any] = {"frequencies": self.omega.tolist(), "phase_step_deg": self.phase_step_deg}
        if self.name is not None:
            design["name"] = self.name
        if self.description is not None:
            design["description"] = self.description
        if self.verify_omega is not None:
            design["verify_frequencies"] = self.verify_omega.tolist()
        specs = []
        for s in self.specs:
            d = io._spec_to_dict(s)
            d["element"] = list(s.element)
            specs.append(d)
        out: dict[str, Any] = {"plant": table, "design": design, "specs": specs}
        if self.loops is not None:
            ctrl: dict[str, Any] = {"loops": [t.to_dict() for t in self.loops]}
            if self.order is not None:
                ctrl["order"] = list(self.order)
            if self.precompensator is not None:
                ctrl["precompensator"] = dict(self.precompensator)
            out["controller"] = ctrl
        if self.prefilters is not None:
            out["prefilter"] = {"channels": [{} if t is None else t.to_dict() for t in self.prefilters]}
        out["synthesis"] = json.loads(json.dumps(self.synthesis))
        return out

    def to_toml(self) -> str:
        """The problem as problem-file text (:func:`qftopt.io.dumps_problem`)."""
        return _io().dumps_problem(self.to_dict())
