"""After verification: a structure in disguise is reported as the lower structure it is.

A controller root that the optimizer parked on the *upper* bound of its search range
(``root_range`` x the design band, :meth:`~qftopt.synthesis.settings.Settings.root_bounds`)
wanted to go further: far above the crossover a real zero ``(s + z)`` acts as the constant
``z`` (a pole ``1/(s + p)`` as ``1/p``, a pair ``s^2 + 2 zeta w s + w^2`` as ``w^2``). Widening
``root_range`` only moves it to the new bound and lowers ``k_hf = lim s^r G(s)`` with the same
loop: ``k_hf`` then measures where the search range ends, not the design.

:func:`reduce_structure` removes such roots one at a time (zeros first, the farthest first),
rescales the gain so that the loop is unchanged at low frequency (each removed factor is
replaced by its value at ``s = 0``, the limit the optimizer was moving towards), and verifies
the reduced controller with :func:`qftopt.verify` with the options of the synthesis' own
verification. A reduction that verifies is kept: the result is then the lower structure (its
``structure``, ``hf_gain`` at its own relative degree, ``params``, verification and warnings),
with a :class:`Reduction` saying what was removed and why. A root whose removal fails
verification stays, and the result's warning says why it is needed.

Only the ``hf_gain`` objective is reduced (for ``crossover`` and ``noise`` a far root does not
distort the objective); roots on the *lower* bound are left as they are (a pole there is an
integrator in disguise, a different structure, and the warning says so). With a ``time_limit``
the reduction runs only in the time the call has left (none left: the design as found).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..controllers import ControllerStructure
from ..specs import Spec
from ..templates import TemplateSet
from .result import Status, SynthesisResult

__all__ = ["Reduction", "RemovedRoot", "parked_roots", "remove_root", "reduce_structure", "AT_BOUND_REL"]

#: A root magnitude within this relative distance of a bound sits on it (as in the diagnostics' warning).
AT_BOUND_REL = 1e-3


@dataclass(frozen=True)
class RemovedRoot:
    """One removed factor: ``kind`` ``"zero"`` or ``"pole"``, its ``magnitude`` (rad/s), its damping
    (``None`` for a real root) and the constant it was replaced by (its value at ``s = 0``)."""

    kind: str
    magnitude: float
    damping: float | None
    constant: float

    @property
    def pair(self) -> bool:
        return self.damping is not None

    def describe(self) -> str:
        what = (f"complex {self.kind} pair |p| = {self.magnitude:.4g} rad/s, zeta = {self.damping:.3g}" if self.pair
                else f"real {self.kind} {-self.magnitude:.4g}")
        return what

    def to_dict(self) -> dict:
        return {"kind": self.kind, "magnitude": self.magnitude, "damping": self.damping, "constant": self.constant}


@dataclass(frozen=True)
class Reduction:
    """What :func:`reduce_structure` removed from the verified design, and why.

    Attributes
    ----------
    removed : tuple of RemovedRoot
    original_structure, structure : ControllerStructure
        The structure searched and the (lower) structure reported.
    original_hf_gain, hf_gain : float
        ``k_hf`` of each at its own relative degree.
    original_relative_degree, relative_degree : int
    root_bound : float
        The upper bound of the root search range (rad/s) the roots sat on.
    reason : str

    Examples
    --------
    >>> r = Reduction((RemovedRoot("zero", 100.0, None, 100.0),), ControllerStructure(1, 1), 0.5, 0,
    ...               ControllerStructure(0, 1), 50.0, 1, 100.0, "")
    >>> r.to_dict()["structure"]["zeros"], round(r.hf_gain_db_change, 1)
    (0, 40.0)
    """

    removed: tuple
    original_structure: ControllerStructure
    original_hf_gain: float
    original_relative_degree: int
    structure: ControllerStructure
    hf_gain: float
    relative_degree: int
    root_bound: float
    reason: str

    @property
    def hf_gain_db_change(self) -> float:
        """``20 log10(k_hf / k_hf_original)`` (the two at different relative degrees)."""
        return 20 * math.log10(self.hf_gain / self.original_hf_gain)

    def to_dict(self) -> dict:
        return {"removed": [r.to_dict() for r in self.removed],
                "original_structure": self.original_structure.to_dict(), "original_hf_gain": self.original_hf_gain,
                "original_relative_degree": self.original_relative_degree, "structure": self.structure.to_dict(),
                "hf_gain": self.hf_gain, "relative_degree": self.relative_degree, "root_bound": self.root_bound,
                "reason": self.reason}


def _layout(structure: ControllerStructure) -> list[tuple[str, int, bool]]:
    """``(kind, index of the magnitude parameter, is a pair)`` of every root factor of the layout."""
    s = structure._slices()
    out = []
    for kind, real, pairs in (("zero", s["zr"], s["zc"]), ("pole", s["pr"], s["pc"])):
        out += [(kind, i, False) for i in range(real.start, real.stop)]
        out += [(kind, i, True) for i in range(pairs.start, pairs.stop, 2)]
    return out


def parked_roots(structure: ControllerStructure, x: Any, upper: float) -> list[tuple[str, int, bool]]:
    """The root factors of ``x`` whose magnitude sits on ``upper`` (rad/s), zeros first, farthest first.

    Examples
    --------
    >>> st = ControllerStructure(2, 2, complex_pairs=False)
    >>> parked_roots(st, np.log([1.0, 100.0, 2.0, 5.0, 99.99]), 100.0)
    [('zero', 1, False), ('pole', 4, False)]
    """
    x = np.asarray(x, float)
    found = [(k, i, p) for k, i, p in _layout(structure) if math.exp(x[i]) >= upper * (1 - AT_BOUND_REL)]
    return sorted(found, key=lambda f: (f[0] != "zero", -x[f[1]]))


def remove_root(structure: ControllerStructure, x: Any, factor: tuple[str, int, bool]
                ) -> tuple[ControllerStructure, np.ndarray, RemovedRoot]:
    """The structure and parameters without the root factor ``factor`` (of :func:`parked_roots`), the
    gain rescaled by the factor's value at ``s = 0`` (the loop unchanged at low frequency).

    Examples
    --------
    >>> st = ControllerStructure(1, 1)
    >>> low, x, rem = remove_root(st, np.log([0.5, 100.0, 2.0]), ("zero", 1, False))
    >>> low.label, round(low.hf_gain(x), 6), round(rem.constant, 9)
    ('0/1', 50.0, 100.0)
    """
    x = np.asarray(x, float)
    kind, i, pair = factor
    w = math.exp(x[i])
    zeta = float(x[i + 1]) if pair else None
    c = w * w if pair else w
    drop = [i, i + 1] if pair else [i]
    x_new = np.delete(x, drop)
    x_new[0] = x[0] + (math.log(c) if kind == "zero" else -math.log(c))
    n = 2 if pair else 1
    zeros = structure.zeros - (n if kind == "zero" else 0)
    poles = structure.poles - (n if kind == "pole" else 0)
    zp = structure.zero_pairs - (1 if pair and kind == "zero" else 0)
    pp = structure.pole_pairs - (1 if pair and kind == "pole" else 0)
    low = ControllerStructure(zeros, poles, structure.integrators, structure.complex_pairs, zp, pp, structure.damping,
                              structure.dt)
    return low, x_new, RemovedRoot(kind, w, zeta, c)


def _reason(rem: Sequence[RemovedRoot], upper: float, crossover: float) -> str:
    what = "; ".join(r.describe() for r in rem)
    return (f"{what} sat on the upper bound {upper:.4g} rad/s of the root search range, "
            f"{upper / crossover:.3g} x above the crossover {crossover:.4g} rad/s: there it acts as a constant "
            "(widening root_range only moves it to the new bound and lowers k_hf with the same loop); removed, "
            "the gain rescaled to keep the low-frequency loop, and the reduced controller verified again")


def reduce_structure(res: SynthesisResult, templates: TemplateSet, specs: Sequence[Spec], settings: Any,
                     verification: Any = None) -> SynthesisResult:
    """The verified ``res`` as the lower structure it is, when roots parked on the upper bound of the
    root search range can be removed (see the module docstring); else ``res`` (with a warning saying
    why each parked root is needed).

    Parameters
    ----------
    res : SynthesisResult
        A verified result of :func:`qftopt.synthesize` (anything else is returned as it is).
    templates, specs, verification
        As given to :func:`qftopt.synthesize` (the reduced controller is verified on the same family
        with the same :func:`qftopt.verify` options).
    settings : Settings

    Returns
    -------
    SynthesisResult

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)}, nominal={"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=4)
    >>> specs = [qft.RobustStability(1.3), qft.Sensitivity(0.1, omega=[0.1])]
    >>> res = qft.synthesize(ts, specs, qft.ControllerStructure(2, 2))   # its zero parks at 100 rad/s
    >>> res.structure.label, res.reduction.original_structure.label, res.relative_degree
    ('1/2', '2/2', 1)
    """
    if not res.success or settings.objective != "hf_gain" or res.params is None:
        return res
    if settings.time_limit is not None and res.timings.get("total_s", 0.0) >= settings.time_limit:
        return res                          # the call's time limit is spent: the design as found
    t0 = time.perf_counter()
    out = _reduce(res, templates, specs, settings, verification)
    if out is res:
        return res
    dt = time.perf_counter() - t0
    timings = {**res.timings, "reduce_s": dt, "total_s": res.timings.get("total_s", 0.0) + dt}
    return dataclasses.replace(out, timings=timings)


def _reduce(res: SynthesisResult, templates: TemplateSet, specs: Sequence[Spec], settings: Any,
            verification: Any) -> SynthesisResult:
    w = np.asarray(templates.omega, float)
    t0 = time.perf_counter()
    st, x = res.structure, np.asarray(res.params, float)
    # the roots' upper bound in their own units (w', nu, for a discrete structure: at most its root cap)
    upper = st.root_range(float(w.min()) * settings.root_range[0], float(w.max()) * settings.root_range[1])[1]
    removed: list[RemovedRoot] = []
    needed: list[tuple[RemovedRoot, str]] = []
    v_best = None
    for factor in parked_roots(st, x, upper):
        # the indices move as factors are removed: find this factor again by its magnitude
        f = _find(st, x, res.params[factor[1]], factor)
        if not _removable(st, f):
            continue                        # a pole that keeps the controller proper: the warning stays
        low, x_low, rem = remove_root(st, x, f)
        v = _verify(templates, specs, low.to_tf(x_low), settings, verification)
        if not v.success:
            # the loop moved by a hair (the removed root's phase at the crossover): re-solve the lower
            # structure from the reduced controller (one start), verified by its own synthesis
            polished = _polish(templates, specs, low, x_low, settings, verification, _time_left(res, settings, t0))
            if polished is not None and polished.success:
                removed.append(rem)
                return _from_polish(res, polished, removed, upper)
            needed.append((rem, v.message.split("\n")[0]))
            continue
        st, x, v_best = low, x_low, v
        removed.append(rem)
    if not removed:
        return _with_needed(res, templates, settings, needed) if needed else res
    return _reduced_result(res, templates, settings, st, x, v_best, removed, needed, upper)


def _options(settings: Any, **override: Any) -> dict:
    """The options dict of ``settings`` (the synthesis' own), with ``override``."""
    from .settings import OPTIONS

    out = {}
    for key in OPTIONS:
        if not hasattr(settings, key):
            continue                        # an option Settings keeps under another name: its default
        v = getattr(settings, key)
        out[key] = dict(v) if hasattr(v, "keys") else v
    return {**out, **override}


def _time_left(res: SynthesisResult, settings: Any, t0: float) -> float | None:
    """Seconds of the call's ``time_limit`` left (None: no limit)."""
    if settings.time_limit is None:
        return None
    return max(0.0, settings.time_limit - res.timings.get("total_s", 0.0) - (time.perf_counter() - t0))


def _polish(templates: TemplateSet, specs: Sequence[Spec], low: ControllerStructure, x_low: np.ndarray,
            settings: Any, verification: Any, time_left: float | None = None) -> SynthesisResult | None:
    """The synthesis of the lower structure from the reduced controller alone (``n_starts = 0``, no global
    phase, no rescue, its real/complex split kept), within the time left of the call's ``time_limit``."""
    from . import synthesize

    if time_left is not None and time_left <= 0:
        return None
    # a local polish of the reduced controller: no global scan and no rescue (the warm start is the point)
    opts = _options(settings, n_starts=0, explore_pairs=False, global_phase=False, rescue=0,
                    **({} if time_left is None else {"time_limit": time_left}))
    return synthesize(templates, specs, low, backend=settings.backend, objective=settings.objective, options=opts,
                      warm_start=low.to_tf(x_low), verification=verification, raise_on_failure=False)


def _from_polish(res: SynthesisResult, polished: SynthesisResult, removed: list, upper: float) -> SynthesisResult:
    """The original result replaced by the verified synthesis of the lower structure."""
    prior = polished.reduction
    removed = removed + (list(prior.removed) if prior is not None else [])
    st = polished.structure
    red = Reduction(tuple(removed), res.structure, res.hf_gain, res.relative_degree, st, polished.hf_gain,
                    st.relative_degree, upper,
                    _reason(removed, upper, polished.crossover if math.isfinite(polished.crossover) else res.crossover)
                    .replace("the reduced controller verified again",
                             "the lower structure solved again from the reduced controller (which missed a spec "
                             "by a hair) and verified"))
    msg = (f"{polished.message.split(' Reported as the ')[0]} Reported as the {st.label} structure (relative degree "
           f"{st.relative_degree}, k_hf = {polished.hf_gain:.4g}), reduced from the {res.structure.label} design "
           f"(k_hf = {res.hf_gain:.4g} at relative degree {res.relative_degree}): {red.reason}.")
    timings = {**res.timings, "reduce_s": polished.timings.get("total_s", 0.0)}
    return dataclasses.replace(polished, message=msg, reduction=red, timings=timings,
                               n_starts=res.n_starts + polished.n_starts, n_solves=res.n_solves + polished.n_solves,
                               candidates=list(res.candidates) + list(polished.candidates))


def _removable(st: ControllerStructure, factor: tuple) -> bool:
    """Whether the structure stays proper without ``factor``."""
    kind, _, pair = factor
    n = 2 if pair else 1
    return kind == "zero" or st.zeros <= st.poles - n + st.integrators


def _find(st: ControllerStructure, x: np.ndarray, log_mag: float, factor: tuple) -> tuple:
    kind, _, pair = factor
    for k, i, p in _layout(st):
        if (k, p) == (kind, pair) and abs(x[i] - log_mag) <= 1e-12 * max(1.0, abs(log_mag)):
            return (k, i, p)
    raise AssertionError("the parked root is no longer in the layout")   # pragma: no cover


def _verify(templates: TemplateSet, specs: Sequence[Spec], G: Any, settings: Any, verification: Any) -> Any:
    from ..verify import verify
    from .verification import verification_target

    target, kw = verification_target(templates, verification, dict(settings.verify))
    return verify(target, specs, G, design_omega=templates.omega, **kw)


def _warnings(templates: TemplateSet, G: Any, settings: Any, crossover: float, needed: list) -> list[str]:
    from .diagnostics import design_warnings

    from ..timebase import timebase_of

    w = np.asarray(templates.omega, float)
    dt = timebase_of(G)
    rr = ControllerStructure(0, 1, dt=None if dt is None or isinstance(dt, str) else dt).root_range(
        float(w.min()) * settings.root_range[0], float(w.max()) * settings.root_range[1])
    return design_warnings(templates, G, root_range=rr, crossover=crossover,
                           needed=[(r.kind, r.magnitude, why) for r, why in needed])


def _with_needed(res: SynthesisResult, templates: TemplateSet, settings: Any, needed: list) -> SynthesisResult:
    return dataclasses.replace(res, warnings=_warnings(templates, res.controller, settings, res.crossover, needed))


def _reduced_result(res: SynthesisResult, templates: TemplateSet, settings: Any, st: ControllerStructure,
                    x: np.ndarray, v: Any, removed: list, needed: list, upper: float) -> SynthesisResult:
    k = st.hf_gain(x)
    wc = math.nan if v.nominal_margins is None else float(v.nominal_margins.crossover)
    ref = wc if math.isfinite(wc) and wc > 0 else res.crossover
    red = Reduction(tuple(removed), res.structure, res.hf_gain, res.relative_degree, st, k, st.relative_degree,
                    upper, _reason(removed, upper, ref))
    G = st.to_tf(x)
    noise = res.noise_rms_gain
    if st.dt is not None:
        from ..discretize import noise_rms_gain

        noise = noise_rms_gain(G)
    msg = (f"verified: {v.message} Reported as the {st.label} structure (relative degree {st.relative_degree}, "
           f"k_hf = {k:.4g}), reduced from the {res.structure.label} design (k_hf = {res.hf_gain:.4g} at relative "
           f"degree {res.relative_degree}): {red.reason}.")
    # the reduced structure was not solved for: verified, not certified optimal
    return dataclasses.replace(res, status=Status.VERIFIED, message=msg, controller=G, structure=st, params=x,
                               hf_gain=k, hf_gain_db=20 * math.log10(k), relative_degree=st.relative_degree,
                               crossover=wc, objective_value=math.log(k), verification=v,
                               warnings=_warnings(templates, G, settings, wc, needed), reduction=red,
                               noise_rms_gain=noise)
