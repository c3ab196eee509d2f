"""TOML problem files in, JSON results out.

A *problem file* describes a QFT design problem: the uncertain plant, the design
frequencies, the specifications and the controller (and prefilter) structure.  It
is read with :func:`load_problem` (or :meth:`Problem.from_toml`) into a frozen
:class:`Problem`, validated in full: any unknown key, wrong type or wrong value
raises :class:`~qftopt.exceptions.ProblemFileError` naming the key (``.key``, a
dotted path inside its table, e.g. ``"parameters.k"`` or ``"frequencies[2]"``)
and the table it sits in (``.table``: ``"plant"``, ``"design"``, ``"specs[1]"``,
``"controller"``, ``"prefilter"``, ``"synthesis"``; ``None`` at the top level).

Problem file reference
----------------------
::

    [plant]                                   # required
    expression = "k*a/(s*(s+a))"              # required; safe arithmetic in s and the
                                              # parameters: + - * / **, exp(...)
    variable = "s"                            # optional: "s" (default) or "z": a plant given
                                              # directly in z (pulse transfer function, e.g.
                                              # "k*(1-a)/(z-a)"); needs [design] sample_time
    parameters = { k = [1, 10], a = [1, 10] } # name -> [lo, hi] or a fixed number
    nominal = { k = 1, a = 1 }                # optional; missing names: midpoint
    delay = [0, 0.1]                          # optional: seconds, [lo, hi] (adds the
                                              # parameter "delay") or a parameter name
    name = "servo"                            # optional label
    sampling = { method = "grid", points = 10 }
        # method = "grid"   points = int >= 1 or { name = int, ... } (default 5)
        # method = "edges"  points = int >= 2 or { name = int, ... } (default 5)
        # method = "random" samples = int >= 1 (default 100), seed = int >= 0 (default 0)
        # method = "list"   points = [ { k = 1, a = 2 }, ... ] (missing names: nominal)
        # default: { method = "grid", points = 5 }

    [design]                                  # required
    frequencies = [0.1, 0.5, 1, 15, 100]      # required; rad/s, positive, increasing
    phase_step_deg = 1.0                      # optional; Nichols phase grid step, must
                                              # divide 360 (grid over [-360, 0])
    name = "..."                              # optional label for reports
    description = "..."                       # optional free text
    verify_frequencies = { min = 0.01, max = 1000, points = 500 }
                                              # optional frequencies (rad/s) added to the
                                              # verification's own coverage (never replacing
                                              # it): a list, or log-spaced {min, max, points}
    reduce_templates = false                  # optional; keep only the template points
                                              # that can matter (TemplateSet.reduced)
    sample_time = 0.01                        # optional: a digital controller at T seconds;
                                              # the templates are the sampled plant's (exact
                                              # ZOH), every frequency < pi/T, and [controller]
                                              # / [prefilter] num, den are in z

    [[specs]]                                 # at least one
    kind = "robust_stability"                 # robust_stability | sensitivity |
    bound = 1.2                               # input_disturbance | control_effort |
                                              # noise_rejection: `bound` is required
    frequencies = [0.1, 1]                    # optional; each a [design] frequency
                                              # (default: every design frequency)
    [[specs]]
    kind = "tracking"                         # tracking: `lower` and `upper` required
    lower = { num = [120], den = [1, 17, 82, 120] }
    upper = { num = [0.6584, 19.752], den = [1, 4, 19.752] }

    [controller]                              # optional here (design/sweep need it)
    zeros = 1                                 # int >= 0
    poles = 2                                 # int >= 0 (zeros <= poles + integrators)
    integrators = 0                           # optional int >= 0 (default 0)
    complex_pairs = true                      # optional bool (default true)
    num = [6.0, 30.0]                         # optional: a given controller G (highest power
    den = [0.00333, 1.0, 0.0]                 # first, proper); qftopt verify uses it. Without
                                              # zeros/poles its structure is counted from it

    [prefilter]                               # optional: qftopt design designs F
    zeros = 0                                 # int >= 0          (needs a tracking spec)
    poles = 2                                 # int >= zeros
    objective = "margin"                      # optional: "margin" | "bandwidth" | "effort"
    bandwidth = 8.0                           # optional: tolerances only up to it (rad/s)
    num = [1.0]                               # optional: a given prefilter F (proper), as for
    den = [0.25, 1.0, 1.0]                    # [controller]; qftopt verify uses it

    [reference]                               # optional: the least-peak-input prefilter for a reference
    e_max = 0.05                              # |r - y| <= e_max for every plant (from from_time on)
    t_final = 10.0                            # horizon (s)
    omega = 1.0                               # optional: r = amplitude sin(omega t); 0 (default) a step
    amplitude = 1.0                           # optional
    from_time = 0.0                           # optional (a step cannot be followed from t = 0)
    poles = 10                                # optional: prefilter poles (log-spaced about the crossover)
    relative_degree = 1                       # optional: least relative degree of F

    [synthesis]                               # optional; defaults shown
    backend = "ipopt"                         # "ipopt" | "convex"
    objective = "hf_gain"                     # "hf_gain" | "crossover" | "noise"
    seed = 0                                  # int >= 0
    options = { }                             # free-form table for the backend

A bound (and a tracking tolerance) is a positive number (linear magnitude), an
array with one positive value per entry of the spec's ``frequencies`` (per
``[design]`` frequency when the spec has none; the spec's band is then the design
frequencies), or a transfer function table ``{ num = [...], den = [...] }`` with
coefficients highest power first (python-control order; ``num`` may be a single
number).  Numbers must be finite (TOML ``inf``/``nan`` are rejected).

JSON output
-----------
:func:`to_jsonable` turns results into plain JSON values (numpy arrays and
scalars, ``+-inf`` as the strings ``"inf"``/``"-inf"``, NaN as ``null``, complex
numbers as ``{"re": .., "im": ..}``, transfer functions as ``{"num", "den"}``,
objects with a ``to_dict()`` method and dataclasses); :func:`write_json` writes
them atomically.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import functools
import json
import keyword
import math
import numbers
import os
import re
import sys
import tempfile
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import ExpressionError, InputError, ProblemFileError, SpecError
from .plant import SAMPLING_METHODS, UncertainPlant
from .sampled import SampledPlant
from .specs import SPEC_KINDS, ClosedLoopBound, Spec, Tracking, Weight, check_elements
from .templates import TemplateSet

__all__ = [
    "Problem",
    "ControllerTable",
    "PrefilterTable",
    "ReferenceTable",
    "load_problem",
    "dumps_problem",
    "to_jsonable",
    "write_json",
    "SYNTHESIS_BACKENDS",
    "SYNTHESIS_OBJECTIVES",
    "PLANT_VARIABLES",
]

#: Valid ``backend`` values of the ``[synthesis]`` table.
SYNTHESIS_BACKENDS: tuple[str, ...] = ("ipopt", "convex")
#: Valid ``objective`` values of the ``[synthesis]`` table.
SYNTHESIS_OBJECTIVES: tuple[str, ...] = ("hf_gain", "crossover", "noise")

_TABLES = ("plant", "design", "specs", "controller", "prefilter", "reference", "synthesis")
_PLANT_KEYS = ("expression", "variable", "parameters", "nominal", "delay", "sampling", "name")
#: Valid ``variable`` values of the ``[plant]`` table: a plant in s (continuous) or given directly in z.
PLANT_VARIABLES: tuple[str, ...] = ("s", "z")
_DESIGN_KEYS = ("frequencies", "phase_step_deg", "name", "description", "verify_frequencies",
                "reduce_templates", "sample_time")
_CONTROLLER_KEYS = ("zeros", "poles", "integrators", "complex_pairs", "num", "den")
_PREFILTER_KEYS = ("zeros", "poles", "objective", "bandwidth", "num", "den")
_REFERENCE_KEYS = ("e_max", "t_final", "omega", "amplitude", "from_time", "poles", "relative_degree")
_SYNTHESIS_KEYS = ("backend", "objective", "seed", "options")
_SAMPLING_KEYS = {"grid": ("method", "points"), "edges": ("method", "points"),
                  "random": ("method", "samples", "seed"), "list": ("method", "points")}
_TF_KEYS = ("num", "den")
_CLOSED_LOOP_KEYS = ("kind", "bound", "frequencies")
_TRACKING_KEYS = ("kind", "lower", "upper", "frequencies")

_DEFAULT_POINTS = 5
_DEFAULT_SAMPLES = 100
_DEFAULT_SEED = 0
#: Largest number of sampled plants a problem file may ask for.
MAX_PLANTS = 200_000
_FREQ_RTOL = 1e-9  # a spec frequency within this relative distance *is* the design frequency


# --------------------------------------------------------------------------------------
# Error helpers
# --------------------------------------------------------------------------------------


def _show(value: Any) -> str:
    """Short repr of a TOML value for error messages (booleans spelled as in TOML)."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _suggest(word: str, options: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


class _Ctx:
    """Where we are in the file: builds ProblemFileErrors naming key and table."""

    def __init__(self, table: str | None, label: str | None = None):
        self.table = table
        if label is not None:
            self.label = label
        else:
            self.label = f"[{table}]" if table is not None else "top level"

    def error(self, key: str | None, message: str) -> ProblemFileError:
        where = f"{self.label} {key}" if key else self.label
        if self.table is not None and self.table.startswith("specs["):
            where = f"{self.label}: {key}" if key else self.label
        return ProblemFileError(f"{where}: {message}", key=key, table=self.table)

    def unknown(self, key: str, valid: Sequence[str]) -> ProblemFileError:
        leaf = key.rsplit(".", 1)[-1]
        hint = _suggest(leaf, valid) + f" (valid keys: {', '.join(valid)})"
        if self.table is not None and self.table.startswith("specs["):
            msg = f"{self.label}: unknown key {key!r}{hint}"
        elif self.table is None:
            msg = f"unknown top-level key {key!r}{hint}"
        else:
            msg = f"unknown key {key!r} in table {self.label}{hint}"
        return ProblemFileError(msg, key=key, table=self.table)

    def missing(self, key: str) -> ProblemFileError:
        if self.table is not None and self.table.startswith("specs["):
            msg = f"{self.label}: missing required key {key!r}"
        else:
            msg = f"missing required key {key!r} in table {self.label}"
        return ProblemFileError(msg, key=key, table=self.table)

    def check_keys(self, table: Mapping[str, Any], valid: Sequence[str], prefix: str = "") -> None:
        for key in table:
            if key not in valid:
                raise self.unknown(prefix + key, valid)


def _spec_message(exc: SpecError, kind: str) -> str:
    """A SpecError message without its own ``kind ...:`` prefix (the context names it)."""
    msg = str(exc)
    for prefix in (f"{kind} bound: ", "tracking lower: ", "tracking upper: ", f"{kind}: "):
        if msg.startswith(prefix):
            return msg[len(prefix):]
    return msg


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(
        x, (bool, np.bool_))


def _number(ctx: _Ctx, key: str, value: Any, *, positive: bool = False,
            nonnegative: bool = False) -> float:
    if not _is_number(value):
        raise ctx.error(key, f"expected a number, got {_show(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise ctx.error(key, f"must be finite, got {_show(value)}")
    if positive and x <= 0:
        raise ctx.error(key, f"must be positive, got {value!r}")
    if nonnegative and x < 0:
        raise ctx.error(key, f"must be >= 0, got {value!r}")
    return x


def _integer(ctx: _Ctx, key: str, value: Any, minimum: int = 0) -> int:
    if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
        raise ctx.error(key, f"expected an integer >= {minimum}, got {_show(value)}")
    if value < minimum:
        raise ctx.error(key, f"expected an integer >= {minimum}, got {value!r}")
    return int(value)


def _string(ctx: _Ctx, key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ctx.error(key, f"expected a string, got {_show(value)}")
    return value


def _boolean(ctx: _Ctx, key: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ctx.error(key, f"expected true or false, got {_show(value)}")
    return bool(value)


def _table(ctx: _Ctx, key: str, value: Any, what: str = "a table") -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ctx.error(key, f"expected {what}, got {_show(value)}")
    return value


def _choice(ctx: _Ctx, key: str, value: Any, options: Sequence[str], what: str) -> str:
    if not isinstance(value, str) or value not in options:
        hint = _suggest(value, options) if isinstance(value, str) else ""
        raise ctx.error(key, f"unknown {what} {_show(value)}{hint} (valid: "
                        f"{', '.join(options)})")
    return value


def _frequency_list(ctx: _Ctx, key: str, value: Any) -> np.ndarray:
    """A non-empty, positive, finite, strictly increasing list of frequencies (rad/s)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise ctx.error(key, f"expected an array of frequencies in rad/s, got {_show(value)}")
    if not value:
        raise ctx.error(key, "is empty: give at least one frequency in rad/s")
    out = np.empty(len(value))
    for i, w in enumerate(value):
        k = f"{key}[{i}]"
        if not _is_number(w):
            raise ctx.error(k, f"expected a frequency in rad/s (a number), got {_show(w)}")
        if not math.isfinite(float(w)) or float(w) <= 0:
            raise ctx.error(k, f"frequency must be positive and finite, got {w!r}")
        out[i] = float(w)
        if i and out[i] <= out[i - 1]:
            raise ctx.error(k, f"frequencies must be strictly increasing: {w!r} follows "
                            f"{value[i - 1]!r}")
    return out


# --------------------------------------------------------------------------------------
# Controller / prefilter / synthesis tables
# --------------------------------------------------------------------------------------


def _given_coefficients(ctx: _Ctx, key: str, value: Any) -> tuple[float, ...]:
    """The ``num`` or ``den`` of a given controller/prefilter: finite numbers, leading zeros dropped, not all 0."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if _is_number(value):
        value = [value]
    if not isinstance(value, (list, tuple)) or not value:
        raise ctx.error(key, f"expected an array of coefficients (highest power first), got {_show(value)}")
    out = [_number(ctx, f"{key}[{i}]", c) for i, c in enumerate(value)]
    while out and out[0] == 0.0:
        out.pop(0)
    if not out:
        raise ctx.error(key, "the coefficients are all zero")
    return tuple(out)


def _given_tf(ctx: _Ctx, what: str, num: Any, den: Any) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    """Validated ``(num, den)`` of a given transfer function (both or neither; proper), or None."""
    if num is None and den is None:
        return None
    if num is None or den is None:
        raise ctx.missing("den" if num is not None else "num")
    n = _given_coefficients(ctx, "num", num)
    d = _given_coefficients(ctx, "den", den)
    if len(n) > len(d):
        raise ctx.error("num", f"the given {what} is improper (numerator degree {len(n) - 1} > denominator "
                        f"degree {len(d) - 1})")
    return n, d


def _trailing_zeros(c: Sequence[float]) -> int:
    n = 0
    while n < len(c) - 1 and c[len(c) - 1 - n] == 0.0:
        n += 1
    return n


def _tf_of(num: tuple[float, ...] | None, den: tuple[float, ...] | None, dt: float | None = None) -> Any:
    if num is None or den is None:
        return None
    import control

    return control.tf(list(num), list(den)) if dt is None else control.tf(list(num), list(den), dt)


def _root_multiplicity(c: Sequence[float], root: float) -> int:
    """How many times ``root`` (1 or -1) is a root of the polynomial ``c`` (highest power first), by
    deflation with a relative tolerance of 1e-9."""
    poly = np.asarray(c, dtype=float)
    n = 0
    while poly.size > 1:
        q, r = np.polydiv(poly, np.array([1.0, -root]))
        if abs(float(r[-1])) > 1e-9 * float(np.sum(np.abs(poly))):
            break
        poly, n = q, n + 1
    return n


def _check_table_dt(ctx: "_Ctx", dt: Any) -> float | None:
    if dt is None:
        return None
    return _parse_sample_time(ctx, dt, key="dt")


@dataclass(frozen=True)
class ControllerTable:
    """The validated ``[controller]`` table: the structure of the controller ``G``.

    The synthesis layer builds a ``ControllerStructure`` from it.

    Parameters
    ----------
    zeros, poles : int
        Numbers of (finite, non-integrator) zeros and poles, >= 0.
    integrators : int, default 0
        Number of poles at the origin.
    complex_pairs : bool, default True
        Whether zeros and poles may form complex-conjugate pairs.
    num, den : sequence of float, optional
        A given controller ``G = num/den`` (coefficients highest power first, proper), which
        ``qftopt verify`` verifies; :attr:`tf` is it as a ``control.TransferFunction``.
    dt : float, optional
        Not a file key: the ``[design] sample_time`` of a sampled problem, whose given ``num``,
        ``den`` are in z (:attr:`tf` is then discrete). Counted from a discrete ``num``/``den``
        (without ``zeros``/``poles``) the structure is that of the w' plane of
        ``ControllerStructure(..., dt=T)``: the integrators are the roots at z = 1, and the roots of
        ``num`` at z = -1 (w' zeros at infinity) are not counted as zeros.

    Raises
    ------
    ProblemFileError
        On a wrong type or value (``table="controller"``), or an improper structure
        (``zeros > poles + integrators``) or given controller.

    Examples
    --------
    >>> ControllerTable(1, 2).to_dict()
    {'zeros': 1, 'poles': 2, 'integrators': 0, 'complex_pairs': True}
    >>> t = ControllerTable.from_table({"num": [6, 30], "den": [0.00333, 1, 0]})
    >>> (t.zeros, t.poles, t.integrators), t.tf.num[0][0].tolist()
    ((1, 1, 1), [6.0, 30.0])
    """

    zeros: int
    poles: int
    integrators: int = 0
    complex_pairs: bool = True
    num: tuple[float, ...] | None = None
    den: tuple[float, ...] | None = None
    dt: float | None = None

    def __post_init__(self) -> None:
        ctx = _Ctx("controller")
        object.__setattr__(self, "dt", _check_table_dt(ctx, self.dt))
        given = _given_tf(ctx, "controller", self.num, self.den)
        object.__setattr__(self, "num", None if given is None else given[0])
        object.__setattr__(self, "den", None if given is None else given[1])
        object.__setattr__(self, "zeros", _integer(ctx, "zeros", self.zeros))
        object.__setattr__(self, "poles", _integer(ctx, "poles", self.poles))
        object.__setattr__(self, "integrators", _integer(ctx, "integrators", self.integrators))
        object.__setattr__(self, "complex_pairs",
                           _boolean(ctx, "complex_pairs", self.complex_pairs))
        if self.zeros > self.poles + self.integrators:
            raise ctx.error("zeros", f"{self.zeros} zeros with {self.poles} poles and "
                            f"{self.integrators} integrators is an improper controller "
                            "(need zeros <= poles + integrators)")

    @classmethod
    def from_table(cls, table: Any, *, dt: float | None = None) -> ControllerTable:
        """Validate a parsed ``[controller]`` table (``dt``: the sample time of a sampled problem).

        Examples
        --------
        >>> ControllerTable.from_table({"zeros": 0, "poles": 1, "integrators": 1}).integrators
        1
        >>> t = ControllerTable.from_table({"num": [2.0, -1.8], "den": [1.0, -1.0]}, dt=0.1)
        >>> (t.zeros, t.poles, t.integrators), t.tf.dt
        ((1, 0, 1), 0.1)
        """
        ctx = _Ctx("controller")
        if not isinstance(table, Mapping):
            raise ProblemFileError(f"[controller] must be a table, got {_show(table)}",
                                   key="controller", table=None)
        ctx.check_keys(table, _CONTROLLER_KEYS)
        given = _given_tf(ctx, "controller", table.get("num"), table.get("den"))
        if given is not None and "zeros" not in table and "poles" not in table:
            num, den = given
            if dt is None:
                integ = _trailing_zeros(den)
                zeros = len(num) - 1
            else:   # the w' structure: integrators at z = 1, no zeros at z = -1 (w = infinity)
                integ = _root_multiplicity(den, 1.0)
                zeros = len(num) - 1 - _root_multiplicity(num, -1.0)
            return cls(zeros, len(den) - 1 - integ, table.get("integrators", integ),
                       table.get("complex_pairs", True), num, den, dt)
        for key in ("zeros", "poles"):
            if key not in table:
                raise ctx.missing(key)
        return cls(table["zeros"], table["poles"], table.get("integrators", 0),
                   table.get("complex_pairs", True), *(given or (None, None)), dt)

    @property
    def tf(self) -> Any:
        """The given controller as a ``control.TransferFunction`` (None without ``num``/``den``;
        discrete with ``dt`` when the problem is sampled)."""
        return _tf_of(self.num, self.den, self.dt)

    def to_dict(self) -> dict[str, Any]:
        """The table as a dict (problem-file keys; ``num``/``den`` only when given)."""
        out = dataclasses.asdict(self)
        del out["dt"]                 # [design] sample_time, not a key of this table
        for key in ("num", "den"):
            if out[key] is None:
                del out[key]
            else:
                out[key] = list(out[key])
        return out


@dataclass(frozen=True)
class PrefilterTable:
    """The validated ``[prefilter]`` table: the structure of the prefilter ``F``.

    Parameters
    ----------
    zeros, poles : int
        Numbers of zeros and poles, ``0 <= zeros <= poles``.
    objective : str
        ``"margin"`` (default), ``"bandwidth"`` (roll-off above the band) or
        ``"effort"`` (see :func:`qftopt.synthesize_prefilter`).
    bandwidth : float, optional
        Impose the tolerances only up to this frequency (rad/s).
    num, den : sequence of float, optional
        A given prefilter ``F = num/den`` (highest power first, proper), which ``qftopt verify``
        verifies; :attr:`tf` is it as a ``control.TransferFunction``.
    dt : float, optional
        Not a file key: the ``[design] sample_time`` of a sampled problem (``num``, ``den`` in z).

    Examples
    --------
    >>> PrefilterTable(0, 2)
    PrefilterTable(zeros=0, poles=2, objective='margin', bandwidth=None, num=None, den=None, dt=None)
    >>> PrefilterTable.from_table({"num": [1.0], "den": [0.25, 1.0, 1.0]}).poles
    2
    """

    zeros: int
    poles: int
    objective: str = "margin"
    bandwidth: float | None = None
    num: tuple[float, ...] | None = None
    den: tuple[float, ...] | None = None
    dt: float | None = None

    def __post_init__(self) -> None:
        ctx = _Ctx("prefilter")
        object.__setattr__(self, "dt", _check_table_dt(ctx, self.dt))
        given = _given_tf(ctx, "prefilter", self.num, self.den)
        object.__setattr__(self, "num", None if given is None else given[0])
        object.__setattr__(self, "den", None if given is None else given[1])
        object.__setattr__(self, "zeros", _integer(ctx, "zeros", self.zeros))
        object.__setattr__(self, "poles", _integer(ctx, "poles", self.poles))
        if self.zeros > self.poles:
            raise ctx.error("zeros", f"{self.zeros} zeros with {self.poles} poles is an "
                            "improper prefilter (need zeros <= poles)")
        object.__setattr__(self, "objective", _choice(ctx, "objective", self.objective,
                                                      ("margin", "bandwidth", "effort"), "a prefilter objective"))
        if self.bandwidth is not None:
            object.__setattr__(self, "bandwidth", _number(ctx, "bandwidth", self.bandwidth, positive=True))

    @classmethod
    def from_table(cls, table: Any, *, dt: float | None = None) -> PrefilterTable:
        """Validate a parsed ``[prefilter]`` table.

        Examples
        --------
        >>> PrefilterTable.from_table({"zeros": 1, "poles": 3}).poles
        3
        """
        ctx = _Ctx("prefilter")
        if not isinstance(table, Mapping):
            raise ProblemFileError(f"[prefilter] must be a table, got {_show(table)}",
                                   key="prefilter", table=None)
        ctx.check_keys(table, _PREFILTER_KEYS)
        given = _given_tf(ctx, "prefilter", table.get("num"), table.get("den"))
        if given is not None and "zeros" not in table and "poles" not in table:
            return cls(len(given[0]) - 1, len(given[1]) - 1, table.get("objective", "margin"),
                       table.get("bandwidth"), *given, dt)
        for key in ("zeros", "poles"):
            if key not in table:
                raise ctx.missing(key)
        return cls(table["zeros"], table["poles"], table.get("objective", "margin"), table.get("bandwidth"),
                   *(given or (None, None)), dt)

    @property
    def tf(self) -> Any:
        """The given prefilter as a ``control.TransferFunction`` (None without ``num``/``den``;
        discrete with ``dt`` when the problem is sampled)."""
        return _tf_of(self.num, self.den, self.dt)

    def to_dict(self) -> dict[str, Any]:
        """The table as a dict (problem-file keys; unset options left out)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()
                if v is not None and k != "dt"}


@dataclass(frozen=True)
class ReferenceTable:
    """The validated ``[reference]`` table (:func:`qftopt.reference_prefilter`).

    Examples
    --------
    >>> ReferenceTable.from_table({"e_max": 0.05, "t_final": 10.0, "omega": 1.0}).omega
    1.0
    """

    e_max: float
    t_final: float
    omega: float = 0.0
    amplitude: float = 1.0
    from_time: float = 0.0
    poles: int = 10
    relative_degree: int = 1

    def __post_init__(self) -> None:
        ctx = _Ctx("reference")
        for key in ("e_max", "t_final"):
            object.__setattr__(self, key, _number(ctx, key, getattr(self, key), positive=True))
        object.__setattr__(self, "omega", _number(ctx, "omega", self.omega))
        if self.omega < 0:
            raise ctx.error("omega", f"must be >= 0 (0: a step), got {self.omega!r}")
        object.__setattr__(self, "amplitude", _number(ctx, "amplitude", self.amplitude))
        object.__setattr__(self, "from_time", _number(ctx, "from_time", self.from_time))
        if not (0.0 <= self.from_time < self.t_final):
            raise ctx.error("from_time", f"must be in [0, t_final = {self.t_final:g}), got {self.from_time!r}")
        object.__setattr__(self, "poles", _integer(ctx, "poles", self.poles, minimum=1))
        object.__setattr__(self, "relative_degree", _integer(ctx, "relative_degree", self.relative_degree))

    @classmethod
    def from_table(cls, table: Any) -> "ReferenceTable":
        """Validate a parsed ``[reference]`` table.

        Examples
        --------
        >>> ReferenceTable.from_table({"e_max": 0.1, "t_final": 5.0}).poles
        10
        """
        ctx = _Ctx("reference")
        if not isinstance(table, Mapping):
            raise ProblemFileError(f"[reference] must be a table, got {_show(table)}", key="reference", table=None)
        ctx.check_keys(table, _REFERENCE_KEYS)
        for key in ("e_max", "t_final"):
            if key not in table:
                raise ctx.missing(key)
        return cls(**{k: table[k] for k in _REFERENCE_KEYS if k in table})

    def to_dict(self) -> dict[str, Any]:
        """The table as a dict (problem-file keys)."""
        return dataclasses.asdict(self)


def _plain_value(ctx: _Ctx, key: str, value: Any) -> Any:
    """Deep copy of a TOML value (options table), rejecting non-TOML objects."""
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ctx.error(f"{key}", f"keys must be strings, got {_show(k)}")
            out[k] = _plain_value(ctx, f"{key}.{k}", v)
        return out
    if isinstance(value, (list, tuple)):
        return [_plain_value(ctx, f"{key}[{i}]", v) for i, v in enumerate(value)]
    if isinstance(value, (bool, str, int, float)) or value is None:
        if isinstance(value, float) and not math.isfinite(value):
            raise ctx.error(key, f"must be finite, got {value!r}")
        return value
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    raise ctx.error(key, f"unsupported value {_show(value)} (use numbers, strings, booleans, "
                    "arrays and tables)")


def _parse_synthesis(table: Any) -> dict[str, Any]:
    """Validate the ``[synthesis]`` table; fill defaults."""
    if table is None:
        table = {}
    if not isinstance(table, Mapping):
        raise ProblemFileError(f"[synthesis] must be a table, got {_show(table)}",
                               key="synthesis", table=None)
    ctx = _Ctx("synthesis")
    ctx.check_keys(table, _SYNTHESIS_KEYS)
    out: dict[str, Any] = {
        "backend": _choice(ctx, "backend", table.get("backend", "ipopt"), SYNTHESIS_BACKENDS,
                           "backend"),
        "objective": _choice(ctx, "objective", table.get("objective", "hf_gain"),
                             SYNTHESIS_OBJECTIVES, "objective"),
        "seed": _integer(ctx, "seed", table.get("seed", _DEFAULT_SEED)),
    }
    options = table.get("options", {})
    _table(ctx, "options", options, "a table of backend options")
    out["options"] = _plain_value(ctx, "options", options)
    return out


# --------------------------------------------------------------------------------------
# [plant]
# --------------------------------------------------------------------------------------


def _parse_parameters(ctx: _Ctx, value: Any, variable: str = "s") -> dict[str, tuple[float, float] | float]:
    table = _table(ctx, "parameters", value, "a table name -> [lo, hi] or a number")
    out: dict[str, tuple[float, float] | float] = {}
    reserved = ("s", "exp") if variable == "s" else ("s", "z", "exp")
    for name, spec in table.items():
        key = f"parameters.{name}"
        if not name.isidentifier() or keyword.iskeyword(name) or name in reserved:
            why = ("is reserved (the Laplace variable s / the function exp)" if variable == "s" else
                   "is reserved (the variables z and s / the function exp)") if name in reserved else \
                "is not a valid identifier"
            raise ctx.error(key, f"parameter name {name!r} {why}")
        if _is_number(spec):
            out[name] = _number(ctx, key, spec)
            continue
        if isinstance(spec, (list, tuple)):
            if len(spec) != 2 or not all(_is_number(v) for v in spec):
                raise ctx.error(key, f"expected [lo, hi] or a number, got {_show(spec)}")
            lo = _number(ctx, key, spec[0])
            hi = _number(ctx, key, spec[1])
            if lo > hi:
                raise ctx.error(key, f"lower bound {lo:g} is greater than upper bound {hi:g}")
            out[name] = (lo, hi)
            continue
        raise ctx.error(key, f"expected [lo, hi] or a number, got {_show(spec)}")
    return out


def _parse_delay(ctx: _Ctx, value: Any, params: Mapping[str, Any]) -> Any:
    if isinstance(value, str):
        if value not in params:
            raise ctx.error("delay", f"{value!r} is not a parameter (parameters: "
                            f"{', '.join(params) or 'none'}){_suggest(value, list(params))}")
        box = params[value]
        lo = box[0] if isinstance(box, tuple) else box
        if lo < 0:
            raise ctx.error("delay", f"delay parameter {value!r} must be >= 0 (seconds)")
        return value
    if _is_number(value):
        return _number(ctx, "delay", value, nonnegative=True)
    if isinstance(value, (list, tuple)):
        if len(value) != 2 or not all(_is_number(v) for v in value):
            raise ctx.error("delay", f"expected seconds, [lo, hi] or a parameter name, got "
                            f"{_show(value)}")
        lo = _number(ctx, "delay", value[0], nonnegative=True)
        hi = _number(ctx, "delay", value[1], nonnegative=True)
        if lo > hi:
            raise ctx.error("delay", f"lower bound {lo:g} is greater than upper bound {hi:g}")
        if "delay" in params:
            raise ctx.error("delay", "an uncertain delay [lo, hi] adds a parameter named "
                            "'delay', but one already exists; write delay = \"delay\"")
        return (lo, hi)
    raise ctx.error("delay", f"expected seconds, [lo, hi] or a parameter name, got "
                    f"{_show(value)}")


def _parse_nominal(ctx: _Ctx, value: Any, box: Mapping[str, Any]) -> dict[str, float]:
    table = _table(ctx, "nominal", value, "a table name -> number")
    out: dict[str, float] = {}
    for name, v in table.items():
        key = f"nominal.{name}"
        if name not in box:
            raise ctx.error(key, f"{name!r} is not a parameter (parameters: "
                            f"{', '.join(box) or 'none'}){_suggest(name, list(box))}")
        x = _number(ctx, key, v)
        b = box[name]
        lo, hi = b if isinstance(b, tuple) else (b, b)
        if not lo <= x <= hi:
            raise ctx.error(key, f"nominal value {x:g} is outside the interval "
                            f"[{lo:g}, {hi:g}]")
        out[name] = x
    return out


def _wrong_variable(ctx: _Ctx, variable: str, exc: ExpressionError) -> ProblemFileError | None:
    """The error for an expression that uses the other variable (``s`` in a plant given in z, ``z`` in a
    plant in s), naming the key and the symbol; None for any other expression error."""
    token = getattr(exc, "token", None)
    if variable == "z" and token == "s":
        msg = ("'s' (the Laplace variable) in a plant given in z ([plant] variable = \"z\"): write the "
               "expression in z (e.g. \"k*(1-a)/(z-a)\"), or drop variable = \"z\" for a plant in s")
    elif variable == "s" and token == "z":
        msg = ("'z' in a plant in s (the default [plant] variable = \"s\"): for a plant given directly in z "
               "add variable = \"z\" to [plant] and [design] sample_time = T; in s, 'z' is neither s, a "
               "parameter nor exp")
    else:
        return None
    err = ctx.error("expression", msg)
    err.token = token  # type: ignore[attr-defined]
    return err


def _parse_plant(table: Any, sample_time: float | None = None) -> tuple[UncertainPlant | SampledPlant, Any]:
    """Build the plant from ``[plant]`` (a :class:`SampledPlant` for ``variable = "z"``, which needs the
    problem's ``sample_time``); return it with the raw ``sampling`` value."""
    if not isinstance(table, Mapping):
        raise ProblemFileError(f"[plant] must be a table, got {_show(table)}", key="plant",
                               table=None)
    ctx = _Ctx("plant")
    ctx.check_keys(table, _PLANT_KEYS)
    if "expression" not in table:
        raise ctx.missing("expression")
    expression = _string(ctx, "expression", table["expression"])
    variable = _choice(ctx, "variable", table.get("variable", "s"), PLANT_VARIABLES, "plant variable")
    params = _parse_parameters(ctx, table.get("parameters", {}), variable)
    if variable == "z":
        if "delay" in table:
            raise ctx.error("delay", "a plant given in z has its delay in the expression (z**-k: k samples); "
                            "[plant] delay (seconds) is for a plant in s")
        if sample_time is None:
            raise ProblemFileError(
                "[design] sample_time: missing: the plant is given in z ([plant] variable = \"z\"), and a plant "
                "in z needs the sample time T of z = exp(s T): add sample_time = T (seconds) to [design]",
                key="sample_time", table="design")
    delay = _parse_delay(ctx, table["delay"], params) if "delay" in table else None
    box = dict(params)
    if isinstance(delay, tuple):
        box["delay"] = delay
    nominal = _parse_nominal(ctx, table.get("nominal", {}), box)
    name = _string(ctx, "name", table["name"]) if "name" in table else None
    try:
        if variable == "z":
            plant: UncertainPlant | SampledPlant = SampledPlant.from_expression(
                expression, params, nominal, dt=sample_time, name=name)
        else:
            plant = UncertainPlant.from_expression(expression, params, nominal, delay=delay, name=name)
    except ExpressionError as exc:
        wrong = _wrong_variable(ctx, variable, exc)
        if wrong is not None:
            raise wrong from None
        msg = str(exc)
        msg = msg[len("plant expression: "):] if msg.startswith("plant expression: ") else msg
        err = ctx.error("expression", msg)
        err.token = exc.token  # type: ignore[attr-defined]
        raise err from None
    except InputError as exc:
        raise ctx.error("expression", f"cannot build the plant: {exc}") from None
    return plant, table.get("sampling")


def _parse_sampling(ctx: _Ctx, value: Any, plant: UncertainPlant | SampledPlant) -> dict[str, Any]:
    """Validate ``[plant] sampling`` against the plant's parameter box; fill defaults."""
    if value is None:
        value = {}
    table = _table(ctx, "sampling", value, "a table { method = ..., ... }")
    method = _choice(ctx, "sampling.method", table.get("method", "grid"), SAMPLING_METHODS,
                     "sampling method")
    valid = _SAMPLING_KEYS[method]
    for key in table:
        if key not in valid:
            users = [m for m, keys in _SAMPLING_KEYS.items() if key in keys]
            if users:
                raise ctx.error(f"sampling.{key}", f"is only used by method "
                                f"{' or '.join(repr(u) for u in users)}, not {method!r}")
            raise ctx.unknown(f"sampling.{key}", valid)
    unc = plant.uncertain_names
    bounds = plant.bounds
    out: dict[str, Any] = {"method": method}
    if method in ("grid", "edges"):
        minimum = 1 if method == "grid" else 2
        points = table.get("points", _DEFAULT_POINTS)
        if isinstance(points, Mapping):
            counts: dict[str, int] = {}
            for name, n in points.items():
                key = f"sampling.points.{name}"
                if name not in bounds:
                    raise ctx.error(key, f"{name!r} is not a parameter (uncertain parameters: "
                                    f"{', '.join(unc) or 'none'}){_suggest(name, list(unc))}")
                if name not in unc:
                    raise ctx.error(key, f"parameter {name!r} is fixed; it is not sampled")
                counts[name] = _integer(ctx, key, n, minimum)
            for name in unc:
                counts.setdefault(name, _DEFAULT_POINTS)
            out["points"] = {name: counts[name] for name in unc}
            per_axis = [counts[name] for name in unc]
        else:
            out["points"] = _integer(ctx, "sampling.points", points, minimum)
            per_axis = [out["points"]] * len(unc)
        if method == "grid":
            total = math.prod(per_axis)
        else:
            d = len(per_axis)
            total = 2 ** d + sum(2 ** max(d - 1, 0) * c for c in per_axis) if d else 1
        if total > MAX_PLANTS:
            raise ctx.error("sampling.points", f"asks for {total} plants; at most {MAX_PLANTS}")
    elif method == "random":
        samples = _integer(ctx, "sampling.samples", table.get("samples", _DEFAULT_SAMPLES), 1)
        if samples > MAX_PLANTS:
            raise ctx.error("sampling.samples", f"asks for {samples} plants; at most "
                            f"{MAX_PLANTS}")
        out["samples"] = samples
        out["seed"] = _integer(ctx, "sampling.seed", table.get("seed", _DEFAULT_SEED))
    else:  # list
        if "points" not in table:
            raise ctx.missing("sampling.points")
        pts = table["points"]
        if not isinstance(pts, (list, tuple)) or not pts:
            raise ctx.error("sampling.points", "method 'list' needs points = [ { name = value, "
                            f"... }}, ... ] (at least one), got {_show(pts)}")
        if len(pts) > MAX_PLANTS:
            raise ctx.error("sampling.points", f"lists {len(pts)} plants; at most {MAX_PLANTS}")
        listed = []
        for i, point in enumerate(pts):
            key = f"sampling.points[{i}]"
            point = _table(ctx, key, point, "a table { name = value, ... }")
            row: dict[str, float] = {}
            for name, v in point.items():
                k = f"{key}.{name}"
                if name not in bounds:
                    raise ctx.error(k, f"{name!r} is not a parameter (parameters: "
                                    f"{', '.join(bounds) or 'none'})"
                                    f"{_suggest(name, list(bounds))}")
                x = _number(ctx, k, v)
                lo, hi = bounds[name]
                if not lo <= x <= hi:
                    raise ctx.error(k, f"value {x:g} is outside the interval [{lo:g}, {hi:g}]")
                row[name] = x
            listed.append(row)
        out["points"] = listed
    return out


# --------------------------------------------------------------------------------------
# [design]
# --------------------------------------------------------------------------------------


def _parse_phase_step(ctx: _Ctx, value: Any) -> float:
    step = _number(ctx, "phase_step_deg", value, positive=True)
    n = 360.0 / step
    if step > 90 or abs(n - round(n)) > 1e-9 * n:
        raise ctx.error("phase_step_deg", f"must divide 360 degrees and be at most 90 "
                        f"(e.g. 0.5, 1, 2, 5), got {value!r}")
    return step


def _parse_verify_frequencies(ctx: _Ctx, value: Any) -> np.ndarray:
    key = "verify_frequencies"
    if isinstance(value, Mapping):
        ctx.check_keys(value, ("min", "max", "points"), prefix=f"{key}.")
        for k in ("min", "max", "points"):
            if k not in value:
                raise ctx.missing(f"{key}.{k}")
        lo = _number(ctx, f"{key}.min", value["min"], positive=True)
        hi = _number(ctx, f"{key}.max", value["max"], positive=True)
        if hi <= lo:
            raise ctx.error(f"{key}.max", f"must be greater than min ({lo:g}), got {hi:g}")
        n = _integer(ctx, f"{key}.points", value["points"], 2)
        if n > 1_000_000:
            raise ctx.error(f"{key}.points", f"at most 1000000, got {n}")
        return np.logspace(np.log10(lo), np.log10(hi), n)
    if isinstance(value, (list, tuple, np.ndarray)):
        return _frequency_list(ctx, key, value)
    raise ctx.error(key, f"expected an array of frequencies or a table {{ min, max, points }}, "
                    f"got {_show(value)}")


def _parse_sample_time(ctx: _Ctx, value: Any, key: str = "sample_time") -> float:
    """A sample time: a finite number of seconds > 0."""
    if not _is_number(value):
        raise ctx.error(key, f"expected a sample time in seconds (a number), got {_show(value)}")
    x = float(value)
    if not math.isfinite(x) or x <= 0:
        raise ctx.error(key, f"the sample time must be a finite number of seconds > 0, got {_show(value)}")
    return x


def _check_nyquist(problem: "Problem") -> None:
    """Every frequency of a sampled problem below pi/T: the specs' bands (naming the spec), the design
    frequencies, the verification frequencies (at most pi/T)."""
    T = problem.sample_time
    nyq = math.pi / T
    tail = f"the Nyquist frequency pi/T = {nyq:.6g} rad/s of sample_time = {T:g} s"
    for i, spec in enumerate(problem.specs):
        if spec.omega is not None and np.any(spec.omega >= nyq * (1 - 1e-12)):
            w = float(spec.omega[np.flatnonzero(spec.omega >= nyq * (1 - 1e-12))[0]])
            raise ProblemFileError(f"specs[{i}] ({spec.kind}): its band reaches {w:g} rad/s, at or above {tail}; "
                                   "a sampled loop is defined on (0, pi/T)", key="frequencies", table=f"specs[{i}]")
    design = _Ctx("design")
    bad = np.flatnonzero(problem.omega >= nyq * (1 - 1e-12))
    if bad.size:
        raise design.error(f"frequencies[{int(bad[0])}]", f"{float(problem.omega[bad[0]]):g} rad/s is at or above "
                           f"{tail}; the design frequencies of a sampled problem must be below pi/T")
    if problem.verify_omega is not None:
        bad = np.flatnonzero(problem.verify_omega > nyq * (1 + 1e-12))
        if bad.size:
            raise design.error("verify_frequencies", f"{float(problem.verify_omega[bad[0]]):g} rad/s is above "
                               f"{tail}; the verification of a sampled loop covers (0, pi/T]")


def _parse_design(table: Any) -> dict[str, Any]:
    if not isinstance(table, Mapping):
        raise ProblemFileError(f"[design] must be a table, got {_show(table)}", key="design",
                               table=None)
    ctx = _Ctx("design")
    ctx.check_keys(table, _DESIGN_KEYS)
    if "frequencies" not in table:
        raise ctx.missing("frequencies")
    out: dict[str, Any] = {"omega": _frequency_list(ctx, "frequencies", table["frequencies"])}
    out["phase_step_deg"] = _parse_phase_step(ctx, table.get("phase_step_deg", 1.0))
    out["name"] = _string(ctx, "name", table["name"]) if "name" in table else None
    out["description"] = (_string(ctx, "description", table["description"])
                          if "description" in table else None)
    out["verify_omega"] = (_parse_verify_frequencies(ctx, table["verify_frequencies"])
                           if "verify_frequencies" in table else None)
    out["reduce_templates"] = _boolean(ctx, "reduce_templates",
                                       table.get("reduce_templates", False))
    out["sample_time"] = (_parse_sample_time(ctx, table["sample_time"]) if "sample_time" in table
                          else None)
    return out


# --------------------------------------------------------------------------------------
# [[specs]]
# --------------------------------------------------------------------------------------


def _coefficients(ctx: _Ctx, key: str, value: Any) -> np.ndarray:
    if _is_number(value):
        value = [value]
    if not isinstance(value, (list, tuple)) or not value:
        raise ctx.error(key, f"expected an array of coefficients (highest power first), got "
                        f"{_show(value)}")
    out = np.empty(len(value))
    for i, c in enumerate(value):
        out[i] = _number(ctx, f"{key}[{i}]", c)
    return out


def _parse_tf(ctx: _Ctx, key: str, value: Mapping[str, Any]) -> Any:
    import control

    ctx.check_keys(value, _TF_KEYS, prefix=f"{key}.")
    for k in _TF_KEYS:
        if k not in value:
            raise ctx.missing(f"{key}.{k}")
    num = _coefficients(ctx, f"{key}.num", value["num"])
    den = _coefficients(ctx, f"{key}.den", value["den"])
    if not np.any(num):
        raise ctx.error(f"{key}.num", "the numerator is zero")
    if not np.any(den):
        raise ctx.error(f"{key}.den", "the denominator is zero")
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    return control.TransferFunction(num, den)


def _parse_weight(ctx: _Ctx, key: str, value: Any, n_freq: int, per: str) -> Any:
    """A positive number, an array of ``n_freq`` positive numbers, or a TF table."""
    if _is_number(value):
        return _number(ctx, key, value, positive=True)
    if isinstance(value, (list, tuple)):
        if len(value) != n_freq:
            raise ctx.error(key, f"array has {len(value)} values, expected {n_freq} (one per "
                            f"{per})")
        return np.array([_number(ctx, f"{key}[{i}]", v, positive=True)
                         for i, v in enumerate(value)])
    if isinstance(value, Mapping):
        return _parse_tf(ctx, key, value)
    raise ctx.error(key, f"expected a positive number, an array over the spec's frequencies "
                    f"or a transfer function {{ num = [...], den = [...] }}, got {_show(value)}")


def _parse_spec(index: int, table: Any, design_omega: np.ndarray) -> Spec:
    table_name = f"specs[{index}]"
    if not isinstance(table, Mapping):
        raise ProblemFileError(f"{table_name}: expected a table, got {_show(table)}",
                               key=table_name, table=None)
    ctx = _Ctx(table_name, label=table_name)
    if "kind" not in table:
        raise ctx.missing("kind")
    kind = table["kind"]
    kinds = list(SPEC_KINDS)
    if not isinstance(kind, str) or kind not in SPEC_KINDS:
        hint = _suggest(kind, kinds) if isinstance(kind, str) else ""
        raise ctx.error("kind", f"unknown spec kind {_show(kind)}{hint}\nvalid kinds: {', '.join(kinds)}")
    ctx = _Ctx(table_name, label=f"{table_name} ({kind})")
    cls = SPEC_KINDS[kind]
    tracking = issubclass(cls, Tracking)
    valid = _TRACKING_KEYS if tracking else _CLOSED_LOOP_KEYS
    ctx.check_keys(table, valid)
    for key in valid:
        if key not in ("kind", "frequencies") and key not in table:
            raise ctx.missing(key)

    omega: np.ndarray | None = None
    if "frequencies" in table:
        raw = _frequency_list(ctx, "frequencies", table["frequencies"])
        omega = np.empty_like(raw)
        for j, w in enumerate(raw):
            hit = np.flatnonzero(np.isclose(design_omega, w, rtol=_FREQ_RTOL, atol=0.0))
            if hit.size == 0:
                raise ctx.error(f"frequencies[{j}]", f"{w:g} rad/s is not one of the [design] "
                                f"frequencies ({', '.join(f'{x:g}' for x in design_omega)})")
            omega[j] = design_omega[hit[0]]
        n_freq, per = omega.size, "entry of the spec's frequencies"
    else:
        n_freq, per = design_omega.size, "[design] frequency"

    names = ("lower", "upper") if tracking else ("bound",)
    weights = {name: _parse_weight(ctx, name, table[name], n_freq, per) for name in names}
    if omega is None and any(isinstance(w, np.ndarray) for w in weights.values()):
        omega = design_omega.copy()  # an array is over the design frequencies
    check_omega = design_omega if omega is None else omega
    try:
        if tracking:
            spec = cls(weights["lower"], weights["upper"], omega=omega)
        else:
            spec = cls(weights["bound"], omega=omega)
    except SpecError as exc:
        raise ctx.error(names[-1], _spec_message(exc, kind)) from None
    # evaluate transfer-function weights where the spec applies: zero/infinite values
    # (or crossing tracking tolerances) are errors of the file, found now.
    if tracking:
        try:
            spec.delta_db(check_omega)
        except SpecError as exc:
            raise ctx.error("upper", _spec_message(exc, kind)) from None
    else:
        try:
            spec.weight(check_omega)
        except SpecError as exc:
            raise ctx.error("bound", _spec_message(exc, kind)) from None
    return spec


def _parse_specs(value: Any, design_omega: np.ndarray) -> tuple[Spec, ...]:
    if value is None:
        raise ProblemFileError("missing [[specs]]: give at least one specification", key="specs",
                               table=None)
    if isinstance(value, Mapping):
        raise ProblemFileError("specs must be an array of tables: write [[specs]] (double "
                               "brackets) once per specification, not [specs]", key="specs",
                               table=None)
    if not isinstance(value, (list, tuple)) or not value:
        raise ProblemFileError(f"specs must be a non-empty array of tables [[specs]], got "
                               f"{_show(value)}", key="specs", table=None)
    return tuple(_parse_spec(i, t, design_omega) for i, t in enumerate(value))


def _spec_to_dict(spec: Spec) -> dict[str, Any]:
    """A spec as a ``[[specs]]`` table (problem-file keys)."""
    out: dict[str, Any] = {"kind": spec.kind}
    if isinstance(spec, Tracking):
        for name in ("lower", "upper"):
            obj = getattr(spec, name)
            out[name] = obj.to_dict() if isinstance(obj, Weight) else Weight(obj).to_dict()
    elif isinstance(spec, ClosedLoopBound):
        out["bound"] = spec.bound.to_dict()
    else:  # pragma: no cover - every SPEC_KINDS class is one of the two
        out.update({k: v for k, v in spec.to_dict().items() if k not in ("kind", "omega")})
    if spec.omega is not None:
        out["frequencies"] = spec.omega.tolist()
    return out


# --------------------------------------------------------------------------------------
# Problem
# --------------------------------------------------------------------------------------


def _default_sampling() -> dict[str, Any]:
    return {"method": "grid", "points": _DEFAULT_POINTS}


def _default_synthesis() -> dict[str, Any]:
    return _parse_synthesis({})


@dataclass(frozen=True, eq=False, repr=False)
class Problem:
    """A validated QFT design problem (the contents of a problem file).

    Build it with :func:`load_problem` / :meth:`from_toml` (or :meth:`from_dict`);
    constructing it directly validates the same way.

    Parameters
    ----------
    plant : UncertainPlant or SampledPlant
        The uncertain plant: in s, or given directly in z (a :class:`~qftopt.sampled.SampledPlant`
        from :meth:`~qftopt.sampled.SampledPlant.from_expression`, ``[plant] variable = "z"``; then
        ``sample_time`` is required and must be the plant's ``dt``). A ZOH-discretized
        ``SampledPlant`` is taken as its continuous plant with that sample time.
    omega : array_like
        Design frequencies in rad/s (positive, strictly increasing).
    specs : sequence of Spec
        The specifications; every spec frequency must be a design frequency.
    sampling : dict, optional
        How the parameter box is sampled for the templates: ``{"method": "grid",
        "points": 5}`` (default), ``{"method": "edges", "points": n}``,
        ``{"method": "random", "samples": n, "seed": s}`` or ``{"method": "list",
        "points": [{name: value}, ...]}``; defaults are filled in.
    controller : ControllerTable, optional
        The ``[controller]`` structure (None if the file has none).
    prefilter : PrefilterTable, optional
        The ``[prefilter]`` structure, or None.
    reference : ReferenceTable, optional
        The ``[reference]`` table, or None.
    synthesis : dict, optional
        ``{"backend", "objective", "seed", "options"}`` (defaults filled in).
    phase_step_deg : float, default 1.0
        Step of the Nichols phase grid over [-360, 0] (must divide 360).
    source : pathlib.Path, optional
        The file the problem was read from.
    name, description : str, optional
        Labels for reports.
    verify_omega : ndarray, optional
        Frequencies (rad/s) added to the verification's own coverage
        (``verify(..., extra_omega=...)``), or None.
    reduce_templates : bool, default False
        Whether :attr:`templates` keeps only the points that can matter
        (:meth:`TemplateSet.reduced`).
    sample_time : float, optional
        ``[design] sample_time``: the design is digital at this sample time
        (s). The templates are then those of the sampled plant
        (:attr:`sampled_plant`, the exact ZOH equivalent), every design and
        spec frequency must be below ``pi/T`` (verification frequencies at
        most ``pi/T``), and the given controller and prefilter are in z
        (their tables get ``dt = T``). None: continuous.

    Examples
    --------
    >>> import qftopt as qft
    >>> plant = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
    >>> p = Problem(plant, [0.5, 2.0], [qft.RobustStability(1.2)],
    ...             sampling={"method": "grid", "points": 3})
    >>> p.templates.values.shape, p.phases_deg.size
    ((2, 3), 361)
    """

    plant: UncertainPlant | SampledPlant
    omega: np.ndarray
    specs: tuple[Spec, ...]
    sampling: dict[str, Any] = field(default_factory=_default_sampling)
    controller: ControllerTable | None = None
    prefilter: PrefilterTable | None = None
    synthesis: dict[str, Any] = field(default_factory=_default_synthesis)
    reference: ReferenceTable | None = None
    phase_step_deg: float = 1.0
    source: Path | None = None
    name: str | None = None
    description: str | None = None
    verify_omega: np.ndarray | None = None
    reduce_templates: bool = False
    sample_time: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.plant, SampledPlant):
            self._check_sampled_plant()
        elif not isinstance(self.plant, UncertainPlant):
            raise ProblemFileError(f"plant must be an UncertainPlant or a SampledPlant, got "
                                   f"{type(self.plant).__name__}", key="plant", table=None)
        design = _Ctx("design")
        omega = _frequency_list(design, "frequencies", self.omega)
        omega.setflags(write=False)
        object.__setattr__(self, "omega", omega)
        specs = tuple(self.specs) if isinstance(self.specs, (list, tuple)) else (self.specs,)
        if not specs:
            raise ProblemFileError("a problem needs at least one spec", key="specs", table=None)
        for i, spec in enumerate(specs):
            if not isinstance(spec, Spec):
                raise ProblemFileError(f"specs[{i}]: expected a Spec, got "
                                       f"{type(spec).__name__}", key=f"specs[{i}]", table=None)
            try:
                spec.check_frequencies(omega)
            except SpecError as exc:
                raise ProblemFileError(f"specs[{i}] ({spec.kind}): {exc}", key="frequencies",
                                       table=f"specs[{i}]") from None
        try:
            check_elements(specs, None)       # an element spec needs a plant matrix (MimoProblem)
        except SpecError as exc:
            raise ProblemFileError(str(exc), key="element", table=None) from None
        object.__setattr__(self, "specs", specs)
        object.__setattr__(self, "sampling",
                           _parse_sampling(_Ctx("plant"), self.sampling, self.plant))
        if self.controller is not None and not isinstance(self.controller, ControllerTable):
            object.__setattr__(self, "controller", ControllerTable.from_table(self.controller))
        if self.prefilter is not None and not isinstance(self.prefilter, PrefilterTable):
            object.__setattr__(self, "prefilter", PrefilterTable.from_table(self.prefilter))
        if self.reference is not None and not isinstance(self.reference, ReferenceTable):
            object.__setattr__(self, "reference", ReferenceTable.from_table(self.reference))
        object.__setattr__(self, "synthesis", _parse_synthesis(self.synthesis))
        object.__setattr__(self, "phase_step_deg",
                           _parse_phase_step(design, self.phase_step_deg))
        if self.source is not None:
            object.__setattr__(self, "source", Path(self.source))
        for attr in ("name", "description"):
            if getattr(self, attr) is not None:
                _string(design, attr, getattr(self, attr))
        if self.verify_omega is not None:
            vo = _parse_verify_frequencies(design, self.verify_omega)
            vo.setflags(write=False)
            object.__setattr__(self, "verify_omega", vo)
        object.__setattr__(self, "reduce_templates",
                           _boolean(design, "reduce_templates", self.reduce_templates))
        if self.sample_time is not None:
            object.__setattr__(self, "sample_time", _parse_sample_time(design, self.sample_time))
            _check_nyquist(self)
            if not self.plant.is_rational:
                raise design.error("sample_time", "the plant is not rational times a delay: its zero-order-hold "
                                   "equivalent has no exact form, so a sampled design cannot be made from it")
        for attr in ("controller", "prefilter"):
            table = getattr(self, attr)
            if table is not None and table.dt != self.sample_time:
                object.__setattr__(self, attr, dataclasses.replace(table, dt=self.sample_time))

    def _check_sampled_plant(self) -> None:
        """A plant given in z needs ``sample_time`` equal to its ``dt``; a ZOH-discretized one becomes its
        continuous plant (the problem then discretizes it the same way)."""
        plant = self.plant
        if self.sample_time is None:
            raise ProblemFileError(f"[design] sample_time: missing: the plant is sampled (dt = {plant.dt:g} s; "
                                   "a plant in z needs the sample time of z = exp(s T)): give sample_time = "
                                   f"{plant.dt!r}", key="sample_time", table="design")
        T = _parse_sample_time(_Ctx("design"), self.sample_time)
        if not math.isclose(T, plant.dt, rel_tol=1e-12, abs_tol=0.0):
            raise ProblemFileError(f"[design] sample_time: {T:g} s is not the sample time of the sampled plant "
                                   f"(dt = {plant.dt:g} s)", key="sample_time", table="design")
        if plant.continuous is not None:
            object.__setattr__(self, "plant", plant.continuous)

    @property
    def plant_variable(self) -> str:
        """``"z"`` when the plant is given directly in z (``[plant] variable = "z"``), else ``"s"``."""
        return "z" if isinstance(self.plant, SampledPlant) else "s"

    def __repr__(self) -> str:
        if isinstance(self.plant, SampledPlant):
            what = f"{self.plant.z_expression} (in z)"
        else:
            what = self.plant.expression if self.plant.expression is not None else self.plant
        parts = [f"plant={what!r}", f"omega={self.omega.tolist()}",
                 f"specs=[{', '.join(s.kind for s in self.specs)}]", f"sampling={self.sampling}"]
        if self.controller is not None:
            parts.append(f"controller={self.controller.zeros}/{self.controller.poles}")
        if self.sample_time is not None:
            parts.append(f"sample_time={self.sample_time!r}")
        if self.name is not None:
            parts.insert(0, f"name={self.name!r}")
        if self.source is not None:
            parts.append(f"source='{self.source}'")
        return f"Problem({', '.join(parts)})"

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path_or_text: str | os.PathLike[str] | bytes) -> Problem:
        """Read a problem file (a path, or TOML text); see :func:`load_problem`.

        Examples
        --------
        >>> p = Problem.from_toml('''
        ... [plant]
        ... expression = "1/(s+a)"
        ... parameters = { a = [1, 2] }
        ... [design]
        ... frequencies = [1, 10]
        ... [[specs]]
        ... kind = "sensitivity"
        ... bound = 2
        ... ''')
        >>> p.specs[0].kind, p.omega.tolist()
        ('sensitivity', [1.0, 10.0])
        """
        return load_problem(path_or_text)

    @classmethod
    def from_dict(cls, document: Mapping[str, Any], *, source: str | os.PathLike[str] | None = None
                  ) -> Problem:
        """Build a problem from a parsed problem file (a dict with the file's tables).

        Parameters
        ----------
        document : mapping
            As returned by ``tomllib.load`` or :meth:`to_dict`.
        source : path, optional
            Recorded in :attr:`source`.

        Returns
        -------
        Problem

        Raises
        ------
        ProblemFileError
            On any unknown key, wrong type or value (see the module docstring).

        Notes
        -----
        A document with ``[plant] matrix`` (a plant matrix) is returned as a
        :class:`qftopt.mimo.problem_file.MimoProblem` instead.

        Examples
        --------
        >>> doc = {"plant": {"expression": "2/(s+1)"}, "design": {"frequencies": [1.0]},
        ...        "specs": [{"kind": "robust_stability", "bound": 1.3}]}
        >>> Problem.from_dict(doc).specs[0].weight([1.0]).tolist()
        [1.3]
        """
        if not isinstance(document, Mapping):
            raise ProblemFileError(f"a problem must be a table of tables, got "
                                   f"{type(document).__name__}", key=None, table=None)
        from .mimo.problem_file import MimoProblem, check_siso_document, is_mimo_document

        if is_mimo_document(document):       # [plant] matrix: a MimoProblem (qftopt/mimo/problem_file.py)
            return MimoProblem.from_dict(document, source=source)  # type: ignore[return-value]
        check_siso_document(document)        # a spec element on a SISO plant names the spec
        top = _Ctx(None)
        for key in document:
            if key not in _TABLES:
                hint = _suggest(key, _TABLES)
                if isinstance(document[key], Mapping):
                    raise ProblemFileError(f"unknown table [{key}]{hint} (valid tables: "
                                           f"{', '.join(_TABLES)})", key=key, table=None)
                raise top.unknown(key, _TABLES)
        for key in ("plant", "design"):
            if key not in document:
                raise ProblemFileError(f"missing required table [{key}]", key=key, table=None)
        raw_plant = document["plant"]
        in_z = isinstance(raw_plant, Mapping) and raw_plant.get("variable") == "z"
        design = _parse_design(document["design"]) if in_z else None     # a plant in z needs its sample time
        plant, sampling = _parse_plant(raw_plant, None if design is None else design["sample_time"])
        if design is None:
            design = _parse_design(document["design"])
        specs = _parse_specs(document.get("specs"), design["omega"])
        dt = design["sample_time"]
        controller = (ControllerTable.from_table(document["controller"], dt=dt)
                      if "controller" in document else None)
        prefilter = (PrefilterTable.from_table(document["prefilter"], dt=dt)
                     if "prefilter" in document else None)
        synthesis = _parse_synthesis(document.get("synthesis"))
        reference = ReferenceTable.from_table(document["reference"]) if "reference" in document else None
        return cls(plant=plant, omega=design["omega"], specs=specs, sampling=sampling,
                   controller=controller, prefilter=prefilter, synthesis=synthesis, reference=reference,
                   phase_step_deg=design["phase_step_deg"],
                   source=None if source is None else Path(source), name=design["name"],
                   description=design["description"], verify_omega=design["verify_omega"],
                   reduce_templates=design["reduce_templates"], sample_time=dt)

    # -- derived --------------------------------------------------------------------------
    @property
    def dt(self) -> float | None:
        """The time base: :attr:`sample_time` (None: continuous)."""
        return self.sample_time

    @functools.cached_property
    def sampled_plant(self) -> Any:
        """The sampled plant family ``plant.discretize(sample_time)`` (None for a continuous problem); for
        a plant given in z (``[plant] variable = "z"``) the plant itself.

        Examples
        --------
        >>> p = load_problem({"plant": {"expression": "k/(s+1)", "parameters": {"k": [1, 2]}},
        ...                   "design": {"frequencies": [1, 10], "sample_time": 0.1},
        ...                   "specs": [{"kind": "sensitivity", "bound": 2}]})
        >>> p.sampled_plant.dt, p.templates.dt
        (0.1, 0.1)
        """
        if self.sample_time is None:
            return None
        if isinstance(self.plant, SampledPlant):          # given in z ([plant] variable = "z")
            return self.plant
        try:
            return self.plant.discretize(self.sample_time)
        except InputError as exc:
            raise ProblemFileError(f"[design] sample_time: cannot discretize the plant: {exc}", key="sample_time",
                                   table="design") from exc

    @property
    def design_plant(self) -> Any:
        """The plant family the design is made and verified against: :attr:`sampled_plant` for a
        sampled problem, :attr:`plant` otherwise."""
        return self.plant if self.sample_time is None else self.sampled_plant

    @functools.cached_property
    def templates(self) -> TemplateSet:
        """The plant templates at :attr:`omega` (computed on first access, then cached); those of
        :attr:`sampled_plant` (``dt = sample_time``) for a sampled problem.

        Raises
        ------
        ProblemFileError
            If the plant cannot be evaluated at a design frequency (a pole on the
            imaginary axis, a zero response...).
        """
        s = self.sampling
        method = s["method"]
        try:
            ts = TemplateSet.from_plant(self.design_plant, self.omega, sampling=method,
                                        points=s.get("points"), samples=s.get("samples"),
                                        seed=s.get("seed") if method == "random" else None)
        except InputError as exc:
            raise ProblemFileError(f"[design] frequencies: cannot compute the plant templates: "
                                   f"{exc}", key="frequencies", table="design") from exc
        return ts.reduced() if self.reduce_templates else ts

    @property
    def phases_deg(self) -> np.ndarray:
        """Nichols phase grid in degrees: ``phase_step_deg`` steps over [-360, 0].

        Examples
        --------
        >>> import qftopt as qft
        >>> p = Problem(qft.UncertainPlant.from_expression("1/(s+1)", {}), [1.0],
        ...             [qft.Sensitivity(2.0)], phase_step_deg=90)
        >>> p.phases_deg.tolist()
        [-360.0, -270.0, -180.0, -90.0, 0.0]
        """
        n = int(round(360.0 / self.phase_step_deg))
        return np.linspace(-360.0, 0.0, n + 1)

    @property
    def tracking(self) -> tuple[Tracking, ...]:
        """The tracking specs (what a prefilter is designed against)."""
        return tuple(s for s in self.specs if isinstance(s, Tracking))

    def compute_bounds(self, **kwargs: Any) -> Any:
        """:func:`qftopt.compute_bounds` of this problem's templates, specs and phase grid.

        Parameters
        ----------
        **kwargs
            Passed on (e.g. ``raise_on_infeasible=False``).

        Returns
        -------
        BoundSet

        Examples
        --------
        >>> p = load_problem('''
        ... [plant]
        ... expression = "k/(s*(s+1))"
        ... parameters = { k = [1, 4] }
        ... [design]
        ... frequencies = [0.5, 2]
        ... phase_step_deg = 5
        ... [[specs]]
        ... kind = "robust_stability"
        ... bound = 1.2
        ... ''')
        >>> bs = p.compute_bounds()
        >>> bs.feasible, bs.phases_deg.size
        (True, 73)
        """
        from .bounds import compute_bounds

        return compute_bounds(self.templates, self.specs, phases_deg=self.phases_deg, **kwargs)

    # -- output ---------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The problem as a problem-file document (``Problem.from_dict`` reads it back).

        Only plants built from an expression can be written back; for others
        ``plant.expression`` is None.

        Examples
        --------
        >>> doc = {"plant": {"expression": "2/(s+1)"}, "design": {"frequencies": [1.0]},
        ...        "specs": [{"kind": "robust_stability", "bound": 1.3}]}
        >>> Problem.from_dict(doc).to_dict()["specs"]
        [{'kind': 'robust_stability', 'bound': 1.3}]
        """
        plant = self.plant
        params: dict[str, Any] = {}
        for name, (lo, hi) in plant.bounds.items():
            params[name] = lo if lo == hi else [lo, hi]
        if isinstance(plant, SampledPlant):
            plant_table: dict[str, Any] = {"expression": plant.z_expression, "variable": "z",
                                           "parameters": params, "nominal": plant.nominal}
        else:
            plant_table = {"expression": plant.expression, "parameters": params, "nominal": plant.nominal}
        if plant.delay_parameter is not None:
            plant_table["delay"] = plant.delay_parameter
        elif plant.fixed_delay:
            plant_table["delay"] = plant.fixed_delay
        if plant.name is not None:
            plant_table["name"] = plant.name
        plant_table["sampling"] = json.loads(json.dumps(self.sampling))
        design: dict[str, Any] = {"frequencies": self.omega.tolist(),
                                  "phase_step_deg": self.phase_step_deg}
        if self.name is not None:
            design["name"] = self.name
        if self.description is not None:
            design["description"] = self.description
        if self.verify_omega is not None:
            design["verify_frequencies"] = self.verify_omega.tolist()
        if self.reduce_templates:
            design["reduce_templates"] = True
        if self.sample_time is not None:
            design["sample_time"] = self.sample_time
        out: dict[str, Any] = {"plant": plant_table, "design": design,
                               "specs": [_spec_to_dict(s) for s in self.specs]}
        if self.controller is not None:
            out["controller"] = self.controller.to_dict()
        if self.prefilter is not None:
            out["prefilter"] = self.prefilter.to_dict()
        if self.reference is not None:
            out["reference"] = self.reference.to_dict()
        out["synthesis"] = json.loads(json.dumps(self.synthesis))
        return out

    def to_toml(self) -> str:
        """The problem as problem-file text (see :func:`dumps_problem`).

        Examples
        --------
        >>> doc = {"plant": {"expression": "2/(s+1)"}, "design": {"frequencies": [1.0]},
        ...        "specs": [{"kind": "robust_stability", "bound": 1.3}]}
        >>> print(Problem.from_dict(doc).to_toml().splitlines()[1])
        expression = "2/(s+1)"
        """
        return dumps_problem(self)


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------

_TOML_WHERE = re.compile(r"\(at line (\d+), column (\d+)\)")
_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z_\"'][A-Za-z0-9_.\-\"' ]*?)\s*\]\]?\s*(#.*)?$")
_KEYLINE = re.compile(r"^\s*([A-Za-z0-9_\-\.\"' ]+?)\s*=")


def _syntax_error(exc: tomllib.TOMLDecodeError, text: str) -> ProblemFileError:
    """A ProblemFileError for a TOML syntax error, with line/column and the table."""
    msg = str(exc)
    m = _TOML_WHERE.search(msg)
    line = column = None
    table = key = None
    if m:
        line, column = int(m.group(1)), int(m.group(2))
        lines = text.splitlines()
        counts: dict[str, int] = {}
        for raw in lines[:line - 1]:
            h = _HEADER.match(raw)
            if h:
                name = h.group(2).strip()
                if h.group(1) == "[[":
                    counts[name] = counts.get(name, -1) + 1
                    table = f"{name}[{counts[name]}]"
                else:
                    table = name
        if 0 < line <= len(lines):
            k = _KEYLINE.match(lines[line - 1])
            if k and not _HEADER.match(lines[line - 1]):
                key = k.group(1).strip()
        where = f"line {line}, column {column}"
        base = _TOML_WHERE.sub("", msg).strip()
    else:
        where = "end of document" if "end of document" in msg else "unknown position"
        base = re.sub(r"\s*\(at end of document\)", "", msg).strip()
    inside = f" (in table [{table}])" if table else ""
    err = ProblemFileError(f"TOML syntax error at {where}{inside}: {base}", key=key, table=table)
    err.line = line  # type: ignore[attr-defined]
    err.column = column  # type: ignore[attr-defined]
    return err


def _looks_like_toml(text: str) -> bool:
    return "\n" in text or "=" in text or text.lstrip().startswith("[")


def load_problem(path_or_text: str | os.PathLike[str] | bytes | Mapping[str, Any]) -> Problem:
    """Read and validate a TOML problem file.

    Parameters
    ----------
    path_or_text : str, path-like, bytes or mapping
        A path to a ``.toml`` file, TOML text (a ``str`` containing a newline, ``=``
        or starting with ``[`` is taken as text unless it names an existing file),
        UTF-8 bytes, or an already parsed document.

    Returns
    -------
    Problem
        With :attr:`Problem.source` set to the path when one was read.

    Raises
    ------
    ProblemFileError
        If the file cannot be read, is not valid TOML (the message gives line and
        column; ``.line``/``.column`` are set), or has an unknown key, a wrong type
        or value, or a missing required key (``.key`` and ``.table`` name it). The
        exception's ``.source`` is the path (or None).

    Examples
    --------
    >>> p = load_problem('''
    ... [plant]
    ... expression = "k*a/(s*(s+a))"
    ... parameters = { k = [1, 10], a = [1, 10] }
    ... nominal = { k = 1, a = 1 }
    ... sampling = { method = "grid", points = 4 }
    ... [design]
    ... frequencies = [0.1, 1, 10]
    ... [[specs]]
    ... kind = "robust_stability"
    ... bound = 1.2
    ... ''')
    >>> p.templates.values.shape
    (3, 16)
    >>> try:
    ...     load_problem('[design]\\nfrequncies = [1]\\n[plant]\\nexpression = "1/s"')
    ... except ProblemFileError as err:
    ...     print(err.key, err.table)
    frequncies design
    """
    source: Path | None = None
    try:
        if isinstance(path_or_text, Mapping):
            return Problem.from_dict(path_or_text)
        if isinstance(path_or_text, bytes):
            try:
                text = path_or_text.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ProblemFileError(f"problem file is not valid UTF-8: {exc}", key=None,
                                       table=None) from None
        elif isinstance(path_or_text, os.PathLike) or (
                isinstance(path_or_text, str) and not _is_toml_text(path_or_text)):
            source = Path(path_or_text)
            try:
                data = source.read_bytes()
            except OSError as exc:
                raise ProblemFileError(f"cannot read problem file '{source}': "
                                       f"{exc.strerror or exc}", key=None, table=None) from None
            try:
                text = data.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ProblemFileError(f"problem file '{source}' is not valid UTF-8: {exc}",
                                       key=None, table=None) from None
        elif isinstance(path_or_text, str):
            text = path_or_text
        else:
            raise ProblemFileError(f"load_problem needs a path or TOML text, got "
                                   f"{type(path_or_text).__name__}", key=None, table=None)
        try:
            document = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise _syntax_error(exc, text) from None
        return Problem.from_dict(document, source=source)
    except ProblemFileError as err:
        err.source = source  # type: ignore[attr-defined]
        for attr in ("line", "column"):
            if not hasattr(err, attr):
                setattr(err, attr, None)
        raise


def _is_toml_text(text: str) -> bool:
    if not _looks_like_toml(text):
        return False
    try:
        return not Path(text).is_file()
    except (OSError, ValueError):
        return True


# --------------------------------------------------------------------------------------
# Writing TOML
# --------------------------------------------------------------------------------------

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else _toml_string(key)


def _toml_string(text: str) -> str:
    out = json.dumps(text, ensure_ascii=True)  # JSON escapes are valid TOML basic-string escapes
    return out.replace("\x7f", "\\u007f")


def _toml_value(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        x = float(value)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, Mapping):
        if not value:
            return "{}"
        return "{ " + ", ".join(f"{_toml_key(str(k))} = {_toml_value(v)}"
                                for k, v in value.items()) + " }"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if value is None:
        raise TypeError("TOML has no null value")
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def dumps_problem(problem: Problem | Mapping[str, Any]) -> str:
    """Problem-file TOML text for a problem (or a problem-file document).

    :func:`load_problem` reads the text back into an equivalent problem.

    Parameters
    ----------
    problem : Problem or mapping
        A :class:`Problem` (written via :meth:`Problem.to_dict`) or a document.

    Returns
    -------
    str

    Examples
    --------
    >>> doc = {"plant": {"expression": "2/(s+1)"}, "design": {"frequencies": [1.0]},
    ...        "specs": [{"kind": "robust_stability", "bound": 1.3}]}
    >>> text = dumps_problem(doc)
    >>> print(text.split("[[specs]]")[1].strip())
    kind = "robust_stability"
    bound = 1.3
    >>> load_problem(text).specs[0].kind
    'robust_stability'
    """
    doc = problem.to_dict() if not isinstance(problem, Mapping) else problem   # a Problem or a MimoProblem
    if doc.get("plant", {}).get("expression", "") is None:
        raise InputError("dumps_problem: the plant was not built from an expression; it "
                         "cannot be written to a problem file")
    chunks: list[str] = []
    for name, value in doc.items():
        if isinstance(value, Mapping):
            lines = [f"[{_toml_key(name)}]"]
            lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()]
            chunks.append("\n".join(lines))
        elif isinstance(value, (list, tuple)) and value and all(
                isinstance(v, Mapping) for v in value):
            for item in value:
                lines = [f"[[{_toml_key(name)}]]"]
                lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in item.items()]
                chunks.append("\n".join(lines))
        else:
            chunks.insert(0, f"{_toml_key(name)} = {_toml_value(value)}")
    return "\n\n".join(chunks) + "\n"


# --------------------------------------------------------------------------------------
# JSON out
# --------------------------------------------------------------------------------------


def _json_float(x: float) -> Any:
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def _tf_to_dict(sys_: Any) -> dict[str, Any]:
    import control

    if isinstance(sys_, control.StateSpace):
        sys_ = control.ss2tf(sys_)
    def coef(c: Any) -> np.ndarray:
        arr = np.asarray(c)
        return arr if arr.dtype.kind == "c" else arr.astype(float)

    if sys_.ninputs == 1 and sys_.noutputs == 1:
        num = coef(sys_.num[0][0])
        den = coef(sys_.den[0][0])
    else:
        num = [[coef(c) for c in row] for row in sys_.num]
        den = [[coef(c) for c in row] for row in sys_.den]
    out = {"num": to_jsonable(num), "den": to_jsonable(den)}
    dt = getattr(sys_, "dt", 0)
    if dt not in (0, None):
        out["dt"] = to_jsonable(dt)
    return out


def _encode(obj: Any, path: str, seen: set[int]) -> Any:
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, enum.Enum):
        return _encode(obj.value, path, seen)
    if isinstance(obj, numbers.Integral):
        return int(obj)
    if isinstance(obj, numbers.Real):
        return _json_float(float(obj))
    if isinstance(obj, numbers.Complex):
        c = complex(obj)
        return {"re": _json_float(c.real), "im": _json_float(c.imag)}
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, np.ndarray):
        if obj.ndim == 0:
            return _encode(obj[()], path, seen)
        if obj.dtype.kind in "biufc":
            return [_encode(v, f"{path}[{i}]", seen) for i, v in enumerate(obj)] \
                if obj.ndim > 1 else _encode_flat(obj)
        return [_encode(v, f"{path}[{i}]", seen) for i, v in enumerate(obj.tolist())]
    if isinstance(obj, np.generic):
        return _encode(obj.item(), path, seen)
    if id(obj) in seen:
        raise TypeError(f"to_jsonable: circular reference at {path}")
    seen = seen | {id(obj)}
    try:
        import control

        if isinstance(obj, (control.TransferFunction, control.StateSpace)):
            return _tf_to_dict(obj)
    except ImportError:  # pragma: no cover - control is a dependency
        pass
    if isinstance(obj, Mapping):
        out = {}
        for k, v in obj.items():
            key = k if isinstance(k, str) else (
                str(k.value) if isinstance(k, enum.Enum) else str(_encode(k, path, seen)))
            out[key] = _encode(v, f"{path}.{key}", seen)
        return out
    if isinstance(obj, (list, tuple)):
        return [_encode(v, f"{path}[{i}]", seen) for i, v in enumerate(obj)]
    if isinstance(obj, (set, frozenset)):
        items = [_encode(v, f"{path}[{i}]", seen) for i, v in enumerate(obj)]
        try:
            return sorted(items)
        except TypeError:
            return items
    to_dict = getattr(obj, "to_dict", None)
    if callable(to_dict) and not isinstance(obj, type):
        return _encode(to_dict(), path, seen)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _encode(getattr(obj, f.name), f"{path}.{f.name}", seen)
                for f in dataclasses.fields(obj)}
    raise TypeError(f"to_jsonable: cannot encode an object of type {type(obj).__name__} "
                    f"at {path}")


def _encode_flat(arr: np.ndarray) -> list[Any]:
    if arr.dtype.kind == "b":
        return [bool(v) for v in arr]
    if arr.dtype.kind in "iu":
        return [int(v) for v in arr]
    if arr.dtype.kind == "f":
        return [_json_float(float(v)) for v in arr]
    return [{"re": _json_float(float(v.real)), "im": _json_float(float(v.imag))} for v in arr]


def to_jsonable(obj: Any) -> Any:
    """Convert results to plain JSON values (strict JSON: no NaN/Infinity tokens).

    ========================================  ===========================================
    input                                     output
    ========================================  ===========================================
    ``None``, bool, str, int                  unchanged
    float, numpy float                        float; ``inf``/``-inf`` as the strings
                                              ``"inf"``/``"-inf"``, NaN as ``null``
    complex, numpy complex                    ``{"re": .., "im": ..}`` (floats as above)
    numpy array                               nested lists
    ``control.TransferFunction``/StateSpace   ``{"num": [...], "den": [...]}`` (SISO;
                                              nested lists for MIMO; ``"dt"`` if discrete)
    mapping                                   dict with string keys
    list, tuple, set                          list (sets sorted when possible)
    object with ``to_dict()``                 its ``to_dict()``, converted
    dataclass                                 dict of its fields, converted
    enum member, path                         its value, ``str(path)``
    ========================================  ===========================================

    Parameters
    ----------
    obj : object

    Returns
    -------
    object
        Made of dict, list, str, int, float, bool and None only.

    Raises
    ------
    TypeError
        For an object of another type (naming it and where it sits) or a cycle.

    Examples
    --------
    >>> import numpy as np, control
    >>> to_jsonable({"x": np.array([1.0, np.inf, np.nan]), "z": 1 - 2j})
    {'x': [1.0, 'inf', None], 'z': {'re': 1.0, 'im': -2.0}}
    >>> to_jsonable(control.tf([2], [1, 3]))
    {'num': [2.0], 'den': [1.0, 3.0]}
    """
    return _encode(obj, "$", set())


def write_json(path: str | os.PathLike[str], obj: Any, *, indent: int | None = 2,
               sort_keys: bool = False) -> Path | None:
    """Write ``to_jsonable(obj)`` as JSON, atomically (temporary file, then rename).

    The file is complete or absent: the JSON is written to a temporary file in the
    target directory, flushed to disk, then renamed over ``path``. Missing parent
    directories are created. A new file gets mode 0o644 (an existing file keeps
    its mode). ``path="-"`` writes to standard output.

    Parameters
    ----------
    path : str or path-like
        Output file, or ``"-"`` for standard output.
    obj : object
        Anything :func:`to_jsonable` accepts.
    indent : int or None, default 2
        Pretty-printing indent (None: compact).
    sort_keys : bool, default False
        Sort the keys of every object.

    Returns
    -------
    pathlib.Path or None
        The path written (None for standard output).

    Examples
    --------
    >>> import json, tempfile, pathlib, numpy as np
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "result.json"
    >>> _ = write_json(out, {"gain_db": np.float64(-np.inf)})
    >>> json.loads(out.read_text())
    {'gain_db': '-inf'}
    """
    text = json.dumps(to_jsonable(obj), indent=indent, sort_keys=sort_keys, allow_nan=False,
                      ensure_ascii=False) + "\n"
    if os.fspath(path) == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return None
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        mode = target.stat().st_mode & 0o7777
    except OSError:
        mode = 0o644
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return target
