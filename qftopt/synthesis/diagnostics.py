"""What a QFT engineer should know about a verified design that verification does not flag.

:func:`design_warnings` inspects a controller against the template plants:

* closed-loop poles that are very slow (a disturbance step takes ``4 / sigma`` to settle) or lightly
  damped (``zeta < 0.1``), over every template plant with a rational model;
* near pole-zero cancellations in the controller (a zero within 5 % of a pole), and slow closed-loop
  poles nearly cancelled by a controller zero (a dipole: hidden in the reference response, excited by
  disturbances);
* controller roots on the bound of the synthesis' search range (``root_range`` x the design band):
  the optimizer wanted them further;
* a nominal crossover outside the design frequencies;
* the interval of gain factors ``c`` for which ``c G`` keeps every closed loop stable (both gain
  margins; for an open-loop unstable plant the lower one is the gain below which it goes unstable).

A discrete controller on sampled templates is inspected in the w' plane (the plants'
``w_models`` and :func:`qftopt.wplane.tf_to_w` of the controller): poles, zeros and the root
range are then w' values (nu units, rad/s to first order at low frequency), stability is the
same (Hurwitz in w' is ``|z| < 1``), and the messages say "(w' plane)".
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..exceptions import InputError

__all__ = ["design_warnings", "stable_gain_interval", "SLOW_FACTOR", "DAMPING_MIN"]

#: A closed-loop pole slower than this fraction of the lowest design frequency is flagged.
SLOW_FACTOR = 0.1
#: Complex closed-loop poles damped less than this are flagged.
DAMPING_MIN = 0.1
#: A controller zero within this relative distance of a pole is a near cancellation.
CANCEL_REL = 0.05


def _rows(templates: Any) -> list | None:
    from .discrete import plane_models

    models = plane_models(templates)         # the w' images of sampled plants
    if models is None:
        return None
    from ..verify.stability import plant_rows

    return plant_rows(models)


def _max_real(rows: list, G: Any) -> float:
    from ..verify.stability import closed_loop_poles

    try:
        return float(max(np.max(p.real) if p.size else -math.inf for p in closed_loop_poles(rows, G)))
    except InputError:
        return math.inf


def stable_gain_interval(templates: Any, G: Any, *, span: float = 1e4, steps: int = 14) -> tuple[float, float] | None:
    """``(c_lo, c_hi)``: the gain factors around 1 for which ``c G`` stabilizes every template plant with
    a rational model (``0`` / ``inf`` when stable down to ``1/span`` / up to ``span``); None without
    models or when ``G`` itself does not stabilize them. Bisection on the edges (``steps`` halvings
    of the log interval).

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1)*(s+2))", {"k": (1, 2)})
    >>> ts = qft.TemplateSet.from_plant(p, [0.1, 1.0], points=2)
    >>> lo, hi = stable_gain_interval(ts, control.tf([1.0], [1.0]))
    >>> lo, round(hi, 3)                      # k_max = 6: 6 / 2 = 3 for the k = 2 plant
    (0.0, 3.0)
    """
    from .discrete import plane_tf

    rows = _rows(templates)
    G = plane_tf(G)                          # a discrete controller: its w' form, with the w' plant rows
    if rows is None or not _max_real(rows, G) < 0:
        return None

    def stable(c: float) -> bool:
        return _max_real(rows, G * c) < 0

    def edge(far: float) -> float:
        if stable(far):
            return far
        a, b = 0.0, math.log(far)        # log c: stable at a, unstable at b
        for _ in range(steps):
            m = 0.5 * (a + b)
            a, b = (m, b) if stable(math.exp(m)) else (a, m)
        return math.exp(a)

    lo, hi = edge(1.0 / span), edge(span)
    return (0.0 if lo <= 1.0 / span else lo), (math.inf if hi >= span else hi)


def design_warnings(templates: Any, G: Any, *, root_range: tuple[float, float] | None = None,
                    crossover: float | None = None, needed: Sequence[tuple[str, float, str]] = ()) -> list[str]:
    """Plain-language warnings about the verified controller ``G`` on ``templates`` (empty: none).

    ``root_range``: the root search range in rad/s (the option ``root_range``'s factors times the lowest
    and highest design frequencies); ``needed``: ``(kind, magnitude, why)`` of roots on its upper bound
    whose removal failed verification (:func:`qftopt.synthesis.reduce.reduce_structure`), said with
    their warning.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
    >>> ts = qft.TemplateSet.from_plant(p, [1.0, 10.0], points=2)
    >>> w = design_warnings(ts, control.tf([1.0, 0.001], [1.0, 0.00104]))     # a zero near a slow pole
    >>> any("slowest closed-loop pole" in s for s in w), any("cancellation" in s for s in w)
    (True, True)
    """
    from .discrete import plane_tf

    out: list[str] = []
    discrete = plane_tf(G) is not G
    G = plane_tf(G)                          # a discrete controller: inspected in the w' plane
    omega = np.asarray(templates.omega, float)
    band = crossover if crossover is not None and math.isfinite(crossover) and crossover > 0 else float(omega.min())
    out += _closed_loop_warnings(templates, G, float(omega.min()), band)
    out += _cancellation_warnings(G)
    if root_range is not None:
        out += _range_warnings(G, root_range, (float(omega.min()), float(omega.max())), band, needed)
    if crossover is not None and math.isfinite(crossover) and not (omega.min() <= crossover <= omega.max()):
        out.append(f"the nominal crossover {crossover:.4g} rad/s lies outside the design frequencies "
                   f"[{omega.min():g}, {omega.max():g}] rad/s: the templates and bounds there were not designed for")
    gi = stable_gain_interval(templates, G)
    if gi is not None and (gi[0] > 0 or math.isfinite(gi[1])):
        lo = "0" if gi[0] == 0 else f"{gi[0]:.4g} ({20 * math.log10(gi[0]):+.1f} dB)"
        hi = "inf" if math.isinf(gi[1]) else f"{gi[1]:.4g} ({20 * math.log10(gi[1]):+.1f} dB)"
        out.append(f"gain margins: every template loop stays stable for gain factors in [{lo}, {hi}]")
    if discrete:                             # poles, zeros and ranges above are w' values
        out = [m if m.startswith("gain margins") or "crossover" in m.split(":")[0] else f"{m} (w' plane)"
               for m in out]
    return out


def _closed_loop_warnings(templates: Any, G: Any, w_min: float, w_c: float) -> list[str]:
    rows = _rows(templates)
    if rows is None:
        return []
    from ..verify.stability import closed_loop_poles

    try:
        poles = closed_loop_poles(rows, G)
    except InputError:
        return []
    allp = np.concatenate([p for p in poles if p.size]) if poles else np.zeros(0)
    if allp.size == 0:
        return []
    out = []
    slow = float(np.max(allp.real))
    if slow < 0 and -slow < SLOW_FACTOR * w_min:
        k = int(np.argmax([np.max(p.real) if p.size else -math.inf for p in poles]))
        out.append(f"slowest closed-loop pole at {slow:.3g} rad/s (plant {k}): a disturbance step takes about "
                   f"{4 / -slow:.3g} s to settle, slower than {SLOW_FACTOR:g} x the lowest design frequency")
    out += _dipole_warnings(poles, G, w_c, w_min)
    cplx = allp[np.abs(allp.imag) > 1e-9 * np.abs(allp)]
    if cplx.size:
        zeta = -cplx.real / np.abs(cplx)
        i = int(np.argmin(zeta))
        if zeta[i] < DAMPING_MIN:
            out.append(f"lightly damped closed-loop poles: zeta = {zeta[i]:.3g} at |p| = {abs(cplx[i]):.4g} rad/s "
                       f"(below {DAMPING_MIN:g})")
    return out


def _root(r: complex) -> str:
    """``-0.0838`` for a real root, ``-1.2+3.4j`` for a complex one."""
    r = complex(r)
    return f"{r.real:.4g}" if abs(r.imag) <= 1e-12 * max(1.0, abs(r)) else f"{r.real:.4g}{r.imag:+.4g}j"


def _dipole_warnings(poles: list, G: Any, w_c: float, w_min: float) -> list[str]:
    """The slowest closed-loop pole below the design band (``w_min``) and a fifth of the crossover
    ``w_c``, within ``CANCEL_REL`` of a controller zero: the zero hides it from the reference response,
    a disturbance excites it."""
    z = np.atleast_1d(G.zeros())
    best = None
    for k, pk in enumerate(poles):
        for p in np.atleast_1d(pk):
            if p.real >= 0 or abs(p) >= min(0.2 * w_c, w_min) or z.size == 0:
                continue
            d = np.abs(z - p) / np.maximum(np.abs(z), 1e-300)
            j = int(np.argmin(d))
            if d[j] <= CANCEL_REL and (best is None or p.real > best[0].real):
                best = (p, z[j], k)
    if best is None:
        return []
    p, zj, k = best
    return [f"closed-loop pole {_root(p)} (plant {k}) nearly cancelled by the controller zero {_root(zj)}, far below the "
            f"crossover {w_c:.3g} rad/s and the design band: the reference response hides it, but a disturbance step excites it and "
            f"takes about {4 / -p.real:.3g} s to settle"]


def _cancellation_warnings(G: Any) -> list[str]:
    z, p = np.atleast_1d(G.zeros()), np.atleast_1d(G.poles())
    out = []
    for zi in z:
        for pi in p:
            scale = max(abs(pi), 1e-12)
            if abs(zi - pi) <= CANCEL_REL * scale:
                out.append(f"near pole-zero cancellation in the controller: zero {zi:.4g} and pole {pi:.4g} "
                           f"({abs(zi - pi) / scale:.1%} apart)")
    return out


def _range_warnings(G: Any, root_range: tuple[float, float], design: tuple[float, float], w_c: float,
                    needed: Sequence[tuple[str, float, str]] = ()) -> list[str]:
    """Roots on the bound of the search range, the range said in the option's units (the factors of
    ``root_range`` on the lowest / highest design frequency) and in rad/s, with what widening would do."""
    lo, hi = root_range
    f_lo, f_hi = lo / design[0], hi / design[1]
    rng = (f"root_range = ({f_lo:g}, {f_hi:g}), i.e. [{f_lo:g} x {design[0]:g}, {f_hi:g} x {design[1]:g}] = "
           f"[{lo:.4g}, {hi:.4g}] rad/s")
    out = []
    for kind, roots in (("zero", np.atleast_1d(G.zeros())), ("pole", np.atleast_1d(G.poles()))):
        for r in roots:
            m = abs(r)
            if m == 0:
                continue
            if m >= hi * (1 - 1e-3):
                why = next((w for k, mag, w in needed if k == kind and abs(mag - m) <= 1e-6 * m), None)
                if why is not None:
                    what = (f"it is needed: the structure without it (the gain rescaled to keep the low-frequency "
                            f"loop) fails verification ({why})")
                elif kind == "zero":
                    what = (f"{m / w_c:.3g} x above the crossover {w_c:.4g} rad/s it acts as a constant gain: widening "
                            "the upper factor of root_range only moves it to the new bound and lowers k_hf with "
                            "the same loop")
                else:
                    what = ("widening the upper factor of root_range lets it move up (less phase lag at high "
                            "frequency, a higher k_hf)")
                out.append(f"controller {kind} {_root(r)} sits on the upper bound of the search range "
                           f"({rng}): the optimizer wanted it further; {what}")
            elif m <= lo * (1 + 1e-3):
                what = ("a pole there acts as an integrator in the band: widening the lower factor of root_range "
                        "moves it closer to s = 0 (a structure with an integrator, integrators = 1, is what it "
                        "wants)" if kind == "pole" else
                        "a zero there acts as a differentiator in the band: widening the lower factor of "
                        "root_range moves it closer to s = 0")
                out.append(f"controller {kind} {_root(r)} sits on the lower bound of the search range "
                           f"({rng}): the optimizer wanted it further; {what}")
    return out
