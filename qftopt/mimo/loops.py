"""The SISO problem of one loop of sequential loop closing: its equivalent-plant templates and the
element specs of the MIMO closed loop turned into bounds on ``g_k`` (:mod:`.equivalent`).

* The loop closed last (every other loop known): every element spec is exact, a
  :class:`~qftopt.bilinear.BilinearBound` ``|(alpha + beta L)/(1 + L)| <= W`` (``S_kk`` and
  ``T_kk`` are plain :class:`~qftopt.specs.Sensitivity` / :class:`~qftopt.specs.RobustStability`
  on the equivalent plant, tracking on ``(k, k)`` a plain :class:`~qftopt.specs.Tracking`).
* A loop closed while later loops are unknown: the S and T specs of row ``k`` are covered
  conservatively, whatever the later loops turn out to be as long as they meet their own specs:
  row ``k`` of ``(Pi + G) S = Pi`` on the plant of the remaining loops (``Pi`` its inverse; the
  loops already designed closed) gives ``s_kj = (pi_kj - sum_{m != k} pi_km s_mj)/(pi_kk + g_k)``,
  bounded with ``|s_mj| <= b_mj`` and ``|t_jj| <= tau_jj`` (``1 + b_jj`` or a T spec) by
  ``(alpha + beta |L|)/|1 + delta L|``, ``L = p_e g_k``, ``delta = 1/(p_e pi_kk)`` (Yaniv and
  Horowitz's inverse-plant relation). Where a needed bound is missing (outside the band of its
  spec), the rows take the two extremes of the later loops, open and at infinite gain (as the
  toolbox's Example 15 does for its margins); for the other kinds of row ``k`` the row assumes the
  later loops open (heuristics: the loop closed last and the MIMO verification are exact). Specs outside row
  ``k`` wait for the loop closed last.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..exceptions import InputError, SpecError
from ..specs import ClosedLoopBound, RobustStability, Sensitivity, Spec, Tracking, TrackingError
from ..templates import TemplateSet, _dense_unwrapped_phase, unwrap_family_phase
from .equivalent import (close_loops, controller_values, element_coefficients,
                         equivalent_models, equivalent_plant, sensitivity_bounds)
from .plant import MatrixTemplateSet

__all__ = ["LoopProblem", "loop_problem", "matrix_kind"]

_KIND_OF_NUMERATOR = {"1": "S", "L": "T", "P": "PS", "G": "GS"}


def matrix_kind(spec: Spec) -> str:
    """The closed-loop matrix an element spec bounds: ``"S"``, ``"T"``, ``"PS"``, ``"GS"`` or ``"track"``.

    Examples
    --------
    >>> matrix_kind(Sensitivity(2.0, element=(1, 2)))
    'S'
    """
    if isinstance(spec, Tracking):
        return "track"
    if isinstance(spec, TrackingError):
        raise SpecError(f"{spec.kind}: not available on a MIMO plant (give tracking tolerances on (i, i))")
    if isinstance(spec, ClosedLoopBound):
        return _KIND_OF_NUMERATOR[spec.numerator]
    raise SpecError(f"spec kind {spec.kind!r} has no MIMO meaning")


@dataclass(frozen=True, eq=False)
class LoopProblem:
    """Loop ``k`` (0-based) of sequential loop closing as a SISO problem.

    Attributes
    ----------
    loop : int
        0-based loop index.
    templates : TemplateSet
        The equivalent plant of every sampled plant (its columns are the MIMO plant samples).
    specs : tuple of Spec
        The loop's SISO specs (standard kinds and :class:`~qftopt.bilinear.BilinearBound`).
    exact : bool
        Every other loop is known: the bounds are exact.
    notes : tuple of str
        What was covered how (for the report).
    """

    loop: int
    templates: TemplateSet
    specs: tuple
    exact: bool
    notes: tuple


class _Evaluator:
    """``P(j omega)`` of the sampled plants and the known loops' ``g``, cached by frequency vector."""

    def __init__(self, mt: MatrixTemplateSet, controllers: Sequence[Any]):
        self.mt = mt
        self.controllers = list(controllers)
        self._key = None
        self._val = None

    def __call__(self, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        om = np.atleast_1d(np.asarray(omega, dtype=float))
        key = om.tobytes()
        if key != self._key:
            self._val = (self.mt.response(om), controller_values(self.controllers, om))
            self._key = key
        return self._val


def _band_mask(spec: Spec, design: np.ndarray) -> np.ndarray:
    return spec.applies(design, design=True) if spec.omega is not None else np.ones(design.size, bool)


def _with_band(spec_factory: Callable[[Any], Spec], design: np.ndarray, mask: np.ndarray, full: bool) -> Spec | None:
    """The spec on the design frequencies of ``mask`` (``None`` band where it is the whole axis)."""
    if full:
        return spec_factory(None)
    if not mask.any():
        return None
    return spec_factory(design[mask])


def _exact_rows(spec: Spec, i: int, j: int, k: int, ev: _Evaluator, design: np.ndarray) -> Spec | None:
    from ..bilinear import BilinearBound

    kind = matrix_kind(spec)
    band = spec.omega
    if kind == "track":
        if i != k or j != k:
            return None
        return Tracking(spec.lower, spec.upper, band)
    if (i, j) == (k, k) and kind == "S":
        return Sensitivity(spec.bound, band)
    if (i, j) == (k, k) and kind == "T":
        return RobustStability(spec.bound, band)

    def coefficients(om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        P, g = ev(om)
        a, b, _ = element_coefficients(P, g, k, kind, i, j)
        return a, b

    label = f"{kind}_{i + 1}{j + 1}"
    return BilinearBound(spec.bound, coefficients, band, label=label)


def _t_bounds(specs: Sequence[Spec], omega: np.ndarray, n: int, b: np.ndarray) -> np.ndarray:
    """``tau_jj(omega)`` >= |t_jj| = |1 - s_jj|: the complementary-sensitivity spec on ``(j, j)`` or
    ``1 + b_jj``, whichever is smaller; shape (n_w, n)."""
    tau = 1.0 + np.diagonal(b, axis1=1, axis2=2).copy()
    for spec in specs:
        if type(spec) is RobustStability and spec.element is not None and spec.element[0] == spec.element[1]:
            j = spec.element[0] - 1
            m = spec.applies(omega, design=False)
            tau[m, j] = np.minimum(tau[m, j], spec.weight(omega[m]))
    return tau


def _row_covering(P: np.ndarray, g: np.ndarray, closed: Sequence[int], k: int, j: int, kind: str,
                  specs: Sequence[Spec], omega: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(alpha, beta, delta)`` (alpha, beta >= 0 real) of the covering bound on element ``(k, j)`` of S or T
    while the remaining loops other than ``k`` are unknown: from row ``k`` of ``(Pi + G) S = Pi`` on the
    plant of the remaining loops (``Pi`` its inverse), with ``|s_mj| <= b_mj`` and ``|t_jj| <= tau_jj``,
    ``X_kj <= (alpha + beta |L|) / |1 + delta L|``, ``L = p_e g_k``, ``delta = 1 / (p_e pi_kk)``.
    ``alpha = inf`` where a needed bound is missing."""
    Q, rest = close_loops(P, g, closed)
    kk, jj = rest.index(k), rest.index(j)
    Pi = np.linalg.inv(Q)
    pe = Q[:, :, kk, kk]
    pkk = Pi[:, :, kk, kk]
    delta = 1.0 / (pe * pkk)
    b = sensitivity_bounds(specs, omega, n)
    tau = _t_bounds(specs, omega, n, b)
    ratio = np.abs(Pi[:, :, kk, :]) / np.abs(pkk)[..., None]              # |pi_km / pi_kk|, (n_w, n_p, r)
    acc = np.zeros(pe.shape)
    with np.errstate(invalid="ignore"):
        for m in range(len(rest)):
            if m == kk or (m == jj and jj != kk):
                continue
            acc = acc + np.where(ratio[:, :, m] > 0, ratio[:, :, m] * b[:, rest[m], j][:, None], 0.0)
        if jj == kk:
            alpha = (1.0 + acc) if kind == "S" else acc
            beta = np.zeros(pe.shape) if kind == "S" else np.abs(delta)
        else:
            alpha = ratio[:, :, jj] * tau[:, j][:, None] + acc     # t_kj = -s_kj off the diagonal
            beta = np.zeros(pe.shape)
    return alpha, beta, delta


def _covering_rows(spec: Spec, j: int, k: int, kind: str, specs: Sequence[Spec], ev: _Evaluator,
                   closed: Sequence[int], design: np.ndarray, n: int) -> list[Spec]:
    """Rows of a row-``k`` S or T spec while later loops are unknown (see module docstring)."""
    from ..bilinear import BilinearBound

    def covered(om: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        P, g = ev(om)
        a, b, d = _row_covering(P, g, closed, k, j, kind, specs, om, n)
        return a.astype(complex), b.astype(complex), d

    def assume_open(om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        P, g = ev(om)
        a, b, _ = element_coefficients(P, g, k, kind, k, j)
        return a, b

    P_d, g_d = ev(design)
    alpha, _, _ = _row_covering(P_d, g_d, closed, k, j, kind, specs, design, n)
    inband = _band_mask(spec, design)
    valid = np.all(np.isfinite(alpha), axis=1) & inband
    label = f"{kind}_{k + 1}{j + 1}"
    out: list[Spec] = []
    if valid.any():
        full = bool(valid.all()) and spec.omega is None and _whole_axis_covered(specs, k, j, closed, n)
        out.append(BilinearBound(spec.bound, covered, None if full else design[valid], worst_phase=kind == "T",
                                 label=label + " (covering)"))
        if full:
            return out
    rest_mask = inband & ~valid
    if rest_mask.any():
        # where a needed bound is missing: the two extremes of the later loops, open and infinite gain
        # (rows m of S vanish as g_m -> inf: s_kj -> pi_kj / (pi_kk + g_k), t_kj = delta_kj - s_kj)
        def infinite_gain(om: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            P, g = ev(om)
            Q, rest = close_loops(P, g, closed)
            kk, jj = rest.index(k), rest.index(j)
            Pi = np.linalg.inv(Q)
            d = 1.0 / (Q[:, :, kk, kk] * Pi[:, :, kk, kk])
            a = Pi[:, :, kk, jj] / Pi[:, :, kk, kk]
            if kind == "T":
                if jj == kk:
                    return np.zeros_like(a), d, d        # t_kk -> delta L / (1 + delta L)
                return -a, np.zeros_like(a), d
            return a, np.zeros_like(a), d

        band = None if spec.omega is None else design[rest_mask]      # a whole-axis spec: the whole axis
        out.append(BilinearBound(spec.bound, infinite_gain, band, label=label + " (later loops at infinite gain)"))
        if (k, j) == (k, k) and kind == "S":
            out.append(Sensitivity(spec.bound, design[rest_mask]))
        elif (k, j) == (k, k) and kind == "T":
            out.append(RobustStability(spec.bound, design[rest_mask]))
        else:
            out.append(BilinearBound(spec.bound, assume_open, design[rest_mask], label=label + " (later loops open)"))
    return out


def _whole_axis_covered(specs: Sequence[Spec], k: int, j: int, closed: Sequence[int], n: int) -> bool:
    """Every bound the covering of element ``(k, j)`` needs comes from a spec without a band."""
    rest = [m for m in range(n) if m not in closed]

    def unbanded(i: int, jj: int) -> bool:
        return any(type(s) is Sensitivity and s.element == (i + 1, jj + 1) and s.omega is None for s in specs)

    for m in rest:
        if m == k or (m == j and j != k):
            continue
        if not unbanded(m, j):
            return False
    return j == k or unbanded(j, j)


def _loop_templates(mt: MatrixTemplateSet, controllers: Sequence[Any], k: int, pade_order: int) -> TemplateSet:
    """Templates of the equivalent plant of loop ``k`` with the known loops closed, the others open."""
    ev = _Evaluator(mt, controllers)

    def response(om: Any) -> np.ndarray:
        P, g = ev(np.atleast_1d(np.asarray(om, float)))
        return equivalent_plant(P, g, k)

    values = response(mt.omega)
    models = None
    if mt.plant is not None and mt.plant.is_rational:
        elem = mt.plant.rational_models(mt.samples)
        models = equivalent_models(elem, controllers, k, pade_order=pade_order)
    if np.any(values == 0) or not np.all(np.isfinite(values)):
        i, p = np.argwhere((values == 0) | ~np.isfinite(values))[0]
        raise InputError(f"loop {k + 1}: the equivalent plant of plant {p} is zero or infinite at "
                         f"omega = {mt.omega[i]:g} rad/s: this loop cannot be closed there in this order")
    phase = unwrap_family_phase(_dense_unwrapped_phase(response, mt.omega), mt.nominal_index)
    names = mt.samples.names if mt.samples is not None else ()
    params = mt.samples.values if mt.samples is not None else None
    return TemplateSet(mt.omega, values, mt.nominal_index, phase_deg=phase, models=models, parameters=params,
                       parameter_names=tuple(names), response_fn=response)


def _inverse_templates(mt: MatrixTemplateSet, k: int, pade_order: int) -> TemplateSet:
    """Templates of ``q_kk = 1 / (P^-1)_kk`` (the equivalent plant of loop ``k`` with every other loop at
    infinite gain, Yaniv and Horowitz's loop transmission for the first loop), with rational models
    ``det N / (c_k det N_(-k,-k))`` from the column MFD ``P = N diag(c)^-1``."""
    from .equivalent import _column_mfd, _element_fractions, _pdet, _trim

    def response(om: Any) -> np.ndarray:
        P = mt.response(np.atleast_1d(np.asarray(om, float)))
        return 1.0 / np.linalg.inv(P)[:, :, k, k]

    values = response(mt.omega)
    if not np.all(np.isfinite(values)) or np.any(values == 0):
        i, p = np.argwhere(~np.isfinite(values) | (values == 0))[0]
        raise InputError(f"loop {k + 1}: 1/(P^-1)_kk of plant {p} is zero or infinite at omega = {mt.omega[i]:g} "
                         "rad/s (a singular minor): close another loop first (order = [...])")
    models = None
    if mt.plant is not None and mt.plant.is_rational:
        from ..plant import RationalModels
        from .equivalent import _pmul

        fr = _element_fractions(mt.plant.rational_models(mt.samples), pade_order)
        N, cols = _column_mfd(fr)
        n = len(N)
        rest = [i for i in range(n) if i != k]
        num = _trim(_pdet(N))
        den = _trim(_pmul(cols[k], _pdet([[N[i][j] for j in rest] for i in rest])))
        lead = den[:, :1]
        if np.all(lead != 0):
            models = RationalModels(num / lead, den / lead, np.zeros(den.shape[0]))
    phase = unwrap_family_phase(_dense_unwrapped_phase(response, mt.omega), mt.nominal_index)
    names = mt.samples.names if mt.samples is not None else ()
    params = mt.samples.values if mt.samples is not None else None
    return TemplateSet(mt.omega, values, mt.nominal_index, phase_deg=phase, models=models, parameters=params,
                       parameter_names=tuple(names), response_fn=response)


def _first_loop_problem(mt: MatrixTemplateSet, specs: Sequence[Spec], k: int, pade_order: int) -> LoopProblem:
    """The first loop closed (every other loop unknown) on ``q_kk = 1/(P^-1)_kk``: the covering rows of
    row ``k`` are ``(alpha + beta |L_q|)/|1 + L_q|``, ``L_q = q_kk g_k`` (no ``delta``); where a needed
    bound is missing, the row with the later loops at infinite gain (exact on ``q_kk``)."""
    from ..bilinear import BilinearBound, WeightedSensitivity

    n = mt.n
    ev = _Evaluator(mt, [None] * n)
    design = mt.omega
    out: list[Spec] = []
    notes: list[str] = []
    for spec in specs:
        if spec.element is None:
            raise SpecError(f"{spec.kind}: a spec on a MIMO plant needs element = [i, j]")
        i, j = spec.element[0] - 1, spec.element[1] - 1
        if i != k:
            continue
        kind = matrix_kind(spec)
        if kind == "track":
            if j == k:
                out.append(Tracking(spec.lower, spec.upper, spec.omega))
                notes.append(f"{spec.describe()}: on 1/(P^-1)_kk (the later loops at infinite gain)")
            continue
        if kind not in ("S", "T"):
            notes.append(f"{spec.describe()}: not bounded in the first loop (the loop closed last is exact)")
            continue

        def covered(om: np.ndarray, j: int = j, kind: str = kind) -> tuple[np.ndarray, np.ndarray]:
            P, g = ev(om)
            a, b, d = _row_covering(P, g, [], k, j, kind, specs, om, n)
            return a.astype(complex), (b / np.abs(d)).astype(complex)      # beta |L| = (beta/|delta|) |L_q|

        def infinite_gain(om: np.ndarray, j: int = j, kind: str = kind) -> tuple[np.ndarray, np.ndarray]:
            P, _ = ev(om)
            Pi = np.linalg.inv(P)
            a = Pi[:, :, k, j] / Pi[:, :, k, k]
            if kind == "T":
                return (np.zeros_like(a), np.ones_like(a)) if j == k else (-a, np.zeros_like(a))
            return a, np.zeros_like(a)

        P_d, g_d = ev(design)
        alpha, _, _ = _row_covering(P_d, g_d, [], k, j, kind, specs, design, n)
        inband = _band_mask(spec, design)
        valid = np.all(np.isfinite(alpha), axis=1) & inband
        label = f"{kind}_{k + 1}{j + 1}"
        full = bool(valid.all()) and spec.omega is None and _whole_axis_covered(specs, k, j, [], n)
        # S rows have beta = 0: sensitivity rows with a per-plant weight (WeightedSensitivity)
        make = BilinearBound if kind == "T" else WeightedSensitivity
        if valid.any():
            kw = {"worst_phase": True} if kind == "T" else {}
            out.append(make(spec.bound, covered, None if full else design[valid], label=label + " (covering)", **kw))
        rest_mask = inband & ~valid
        if rest_mask.any() and not full:
            # a spec on the whole axis: the infinite-gain row on the whole axis too (a band of its own would
            # leave the loop free between the design frequencies where the covering stops and beyond them)
            band = None if spec.omega is None else design[rest_mask]
            out.append(make(spec.bound, infinite_gain, band, label=label + " (later loops at infinite gain)"))
            notes.append(f"{spec.describe()}: at {', '.join(f'{w:g}' for w in design[rest_mask])} rad/s no spec "
                         "bounds the unknown elements; the row takes the later loops at infinite gain (heuristic)")
    if not out:
        raise SpecError(f"loop {k + 1}: no spec bounds this loop (give element specs on row {k + 1})")
    return LoopProblem(k, _inverse_templates(mt, k, pade_order), tuple(out), False, tuple(notes))


def loop_problem(mt: MatrixTemplateSet, specs: Sequence[Spec], controllers: Sequence[Any], k: int,
                 designed: Sequence[int], *, pade_order: int = 3) -> LoopProblem:
    """The SISO problem of loop ``k`` (0-based) with the loops ``designed`` (0-based, in their order)
    closed with ``controllers[m]``; the loops neither designed nor ``k`` are still unknown.

    Examples
    --------
    >>> import control
    >>> from qftopt.mimo import MatrixPlant, MatrixTemplateSet
    >>> P = MatrixPlant.from_expressions([["a/(s+1)", "0.2/(s+1)"], ["0.1/(s+2)", "1/(s+2)"]], {"a": (1, 2)})
    >>> mt = MatrixTemplateSet.from_plant(P, [0.1, 1.0, 10.0], points=3)
    >>> specs = [Sensitivity(2.0, element=(i, j)) for i in (1, 2) for j in (1, 2)]
    >>> lp = loop_problem(mt, specs, [control.tf([5.0], [1.0, 0.0]), None], 1, [0])
    >>> lp.exact, len(lp.specs), lp.templates.n_plants
    (True, 4, 3)
    """
    n = mt.n
    unknown = [m for m in range(n) if m != k and m not in designed]
    if unknown and not designed:
        return _first_loop_problem(mt, specs, k, pade_order)
    ctrls = [controllers[m] if m in designed else None for m in range(n)]
    ev = _Evaluator(mt, ctrls)
    design = mt.omega
    exact = not unknown
    out: list[Spec] = []
    notes: list[str] = []
    for spec in specs:
        if spec.element is None:
            raise SpecError(f"{spec.kind}: a spec on a MIMO plant needs element = [i, j]")
        i, j = spec.element[0] - 1, spec.element[1] - 1
        kind = matrix_kind(spec)
        if exact:
            row = _exact_rows(spec, i, j, k, ev, design)
            if row is None:
                notes.append(f"{spec.describe()}: not a bound on g_{k + 1} (checked by the verification)")
            else:
                out.append(row)
            continue
        if i != k or j in designed:
            continue                     # not in this loop's row, or a column of a closed loop: the last loop
        if kind in ("S", "T"):
            out.extend(_covering_rows(spec, j, k, kind, specs, ev, list(designed), design, n))
        elif kind == "track":
            if i == k:
                out.append(Tracking(spec.lower, spec.upper, spec.omega))
                notes.append(f"{spec.describe()}: on the equivalent plant with the later loops open")
        else:
            row = _exact_rows(spec, i, j, k, ev, design)
            if row is not None:
                out.append(row)
                notes.append(f"{spec.describe()}: with the later loops open (heuristic)")
    if not out:
        raise SpecError(f"loop {k + 1}: no spec bounds this loop (give element specs on column {k + 1})")
    templates = _loop_templates(mt, ctrls, k, pade_order)
    return LoopProblem(k, templates, tuple(out), exact, tuple(notes))
