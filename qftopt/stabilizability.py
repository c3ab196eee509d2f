"""Plants that no controller of qftopt's class can stabilize, proven before any solve.

qftopt's controllers are ``G(s) = k N(s) / (D(s) s^I)`` with ``k > 0``, ``N``
and ``D`` Hurwitz (stable, minimum-phase roots in the search range) and ``I``
integrators.  Two exact tests prove that no such controller puts a plant in a
stable loop, so that the synthesis can answer *infeasible* at once instead of
searching:

* **Parity interlacing** (Youla, Bongiorno & Lu, 1974).  A plant is
  stabilizable by a stable controller only if its denominator has the same
  sign at every real zero of the plant in ``[0, +inf]`` (the zero at
  ``+inf`` of a strictly proper or delayed plant included): an odd number of
  real unstable poles between two such zeros cannot be stabilized.  The
  integrators of the controller change no sign on ``(0, inf]``; a plant zero
  at ``s = 0`` with an integrator is an unstable cancellation.
* **Pure gain** (structure ``0/0``, with or without integrators, rational
  plant).  The closed-loop poles of ``den s^I + k num`` change stability only
  at the gains where a root crosses the imaginary axis or the degree drops;
  testing one gain inside each interval between them gives the exact set of
  stabilizing gains ``k > 0``, and the intersection over the plants.

Examples
--------
>>> import numpy as np, qftopt as qft
>>> rows = [(np.array([1.0, -1.0]), np.array([1.0, -1.0, -2.0]), 0.0)]   # (s-1)/((s-2)(s+1))
>>> print(stabilizability_obstructions(rows, qft.ControllerStructure(1, 2))[0].reason)
its real zeros in the closed right half-plane at s = 1 and s = +inf enclose 1 real unstable pole (2), which no controller with stable poles (and integrators) can stabilize (parity interlacing)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ["StabilizabilityObstruction", "parity_violations", "stabilizability_obstructions", "stabilizing_gains"]

_REAL_TOL = 1e-9      # relative |Im| below which a root counts as real
_SIGN_TOL = 1e-9      # relative |den(z)| below which the sign is ambiguous (no claim made)


@dataclass(frozen=True)
class StabilizabilityObstruction:
    """Why no controller of the structure can put one plant (or the family) in a stable loop.

    Examples
    --------
    >>> StabilizabilityObstruction(0, "parity interlacing", "...").plant
    0
    """

    plant: int          #: template plant index (-1: the family as a whole)
    test: str           #: ``"parity interlacing"``, ``"integrator cancellation"`` or ``"pure gain"``
    reason: str

    def who(self, describe: Any = None) -> str:
        """``"plant 3 (k=1, a=2)"``: the plant (``describe(i)`` gives its parameters)."""
        who = "the plant family" if self.plant < 0 else f"plant {self.plant}"
        if describe is not None and self.plant >= 0:
            who += f" ({describe(self.plant)})"
        return who

    def headline(self, describe: Any = None) -> str:
        """The short form (the first line of a failure message): the plant and the test.

        Examples
        --------
        >>> StabilizabilityObstruction(3, "parity interlacing", "...").headline()
        'plant 3 cannot be stabilized by any controller of this structure (parity interlacing)'
        """
        test = "pure gain, exact root-locus test" if self.test == "pure gain" else self.test
        return f"{self.who(describe)} cannot be stabilized by any controller of this structure ({test})"

    def message(self, describe: Any = None) -> str:
        """One sentence naming the plant (``describe(i)`` gives its parameters) and the reason."""
        return f"{self.who(describe)} cannot be stabilized by any controller of this structure: {self.reason}"


def _fmt(x: float) -> str:
    return "+inf" if np.isinf(x) else f"{x:.4g}"


def _real_rhp(roots: np.ndarray) -> np.ndarray:
    """The real roots with Re >= 0, sorted."""
    r = roots[np.abs(roots.imag) <= _REAL_TOL * np.maximum(1.0, np.abs(roots))].real
    return np.sort(r[r >= -_REAL_TOL])


def _parity(num: np.ndarray, den: np.ndarray, delay: float, integrators: int) -> tuple[str, str] | None:
    """The parity-interlacing or integrator-cancellation obstruction of one plant, or None."""
    zeros = _real_rhp(np.roots(num)) if num.size > 1 else np.empty(0)
    if integrators and np.any(np.abs(zeros) <= _REAL_TOL):
        return ("integrator cancellation", f"its zero at s = 0 cancels the controller's integrator "
                                           f"(an unstable hidden mode)")
    scale = np.max(np.abs(den))
    signs, where = [], []
    for z in zeros:
        v = np.polyval(den, z)
        if abs(v) <= _SIGN_TOL * scale * max(1.0, abs(z)) ** (den.size - 1):
            return None            # a pole on the zero: ambiguous, claim nothing
        signs.append(np.sign(v))
        where.append(float(z))
    if num.size < den.size or delay > 0:
        signs.append(np.sign(den[0]))
        where.append(np.inf)
    for a in range(len(signs) - 1):
        if signs[a] != signs[a + 1]:
            lo, hi = where[a], where[a + 1]
            poles = _real_rhp(np.roots(den)) if den.size > 1 else np.empty(0)
            inside = poles[(poles > lo) & (poles < hi)]
            listed = ", ".join(_fmt(p) for p in inside)
            return ("parity interlacing",
                    f"its real zeros in the closed right half-plane at s = {_fmt(lo)} and s = {_fmt(hi)} "
                    f"enclose {inside.size} real unstable pole{'s' if inside.size != 1 else ''} ({listed}), which "
                    f"no controller with stable poles (and integrators) can stabilize (parity interlacing)")
    return None


def _padded(rows: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(num, den, delay)`` left-zero-padded arrays from rational models or ``(num, den, delay)`` rows."""
    if hasattr(rows, "num") and hasattr(rows, "den"):
        return np.asarray(rows.num, float), np.asarray(rows.den, float), np.asarray(rows.delay, float)
    wn = max(np.size(r[0]) for r in rows)
    wd = max(np.size(r[1]) for r in rows)
    num = np.array([np.pad(np.atleast_1d(np.asarray(r[0], float)), (wn - np.size(r[0]), 0)) for r in rows])
    den = np.array([np.pad(np.atleast_1d(np.asarray(r[1], float)), (wd - np.size(r[1]), 0)) for r in rows])
    return num.reshape(len(rows), wn), den.reshape(len(rows), wd), np.array([float(r[2]) for r in rows])


def _batched_roots(coef: np.ndarray) -> np.ndarray:
    """Roots of every row of ``coef`` (left-zero-padded, highest power first), NaN-padded to a
    common width: companion-matrix eigenvalues (as :func:`numpy.roots`), one batch per degree."""
    n, w = coef.shape
    out = np.full((n, max(w - 1, 0)), np.nan + 0j)
    nz = coef != 0
    first = np.where(nz.any(axis=1), np.argmax(nz, axis=1), w)
    deg = w - 1 - first
    for d in np.unique(deg[deg >= 1]):
        idx = np.flatnonzero(deg == d)
        c = coef[idx, w - 1 - d:]
        comp = np.zeros((idx.size, d, d))
        comp[:, 0, :] = -c[:, 1:] / c[:, :1]
        comp[:, np.arange(1, d), np.arange(d - 1)] = 1.0
        out[idx, :d] = np.linalg.eigvals(comp)
    return out


def parity_violations(rows: Any, integrators: int = 0) -> np.ndarray:
    """Indices of the plants that no controller with stable poles (and ``integrators``) stabilizes.

    The vectorized screen of the parity-interlacing and integrator-cancellation
    tests (the same tolerances as :func:`stabilizability_obstructions`, which
    words the reason): the numerators' roots by batched companion-matrix
    eigenvalues, the denominators' signs at the real zeros in ``[0, +inf]`` by
    Horner's rule on all plants at once; a plant is flagged when the signs
    differ (an odd number of real unstable poles between two of those zeros)
    and no pole sits on a zero (an ambiguous sign claims nothing).

    Parameters
    ----------
    rows : RationalModels or sequence of (num, den, delay)
    integrators : int
        Integrators of the controller (a plant zero at ``s = 0`` then cancels one).

    Returns
    -------
    ndarray of int
        Sorted plant indices.

    Examples
    --------
    >>> import numpy as np
    >>> rows = [(np.array([-1.0, 10.0]), np.polymul([1.0, -p], [1.0, 1.0]), 0.0) for p in (0.5, 12.0)]
    >>> parity_violations(rows).tolist()        # (10 - s)/((s - p)(s + 1)): the pole 12 lies beyond the zero 10
    [1]
    """
    if len(rows) == 0:
        return np.empty(0, dtype=int)
    num, den, delay = _padded(rows)
    z = _batched_roots(num)
    mag = np.abs(z)
    real = np.isfinite(z) & (np.abs(z.imag) <= _REAL_TOL * np.maximum(1.0, mag)) & (z.real >= -_REAL_TOL)
    x = np.where(real, z.real, 0.0)
    cancel = (integrators > 0) & np.any(real & (np.abs(x) <= _REAL_TOL), axis=1)
    v = np.zeros_like(x)
    for c in den.T:                                    # Horner on every (plant, zero) pair
        v = v * x + c[:, None]
    nzd = den != 0
    deg_d = den.shape[1] - 1 - np.argmax(nzd, axis=1)
    lead = den[np.arange(den.shape[0]), np.argmax(nzd, axis=1)]
    scale = np.max(np.abs(den), axis=1)[:, None] * np.maximum(1.0, np.abs(x)) ** deg_d[:, None]
    ambiguous = np.any(real & (np.abs(v) <= _SIGN_TOL * scale), axis=1)
    sign = np.where(real, np.sign(v), 0.0)
    deg_n = num.shape[1] - 1 - np.argmax(num != 0, axis=1)
    at_inf = ((deg_n < deg_d) | (delay > 0))[:, None] * np.sign(lead)[:, None]
    sign = np.concatenate([sign, at_inf], axis=1)
    differ = np.any(sign > 0, axis=1) & np.any(sign < 0, axis=1)
    return np.flatnonzero(cancel | (differ & ~ambiguous))


def _hurwitz(poly: np.ndarray) -> bool:
    p = np.trim_zeros(poly, "f")
    if p.size <= 1:
        return p.size == 1
    return bool(np.all(np.roots(p).real < -1e-9 * max(1.0, np.max(np.abs(np.roots(p))))))


def stabilizing_gains(num: np.ndarray, den: np.ndarray, integrators: int = 0) -> list[tuple[float, float]]:
    """The gains ``k > 0`` for which ``k / s^I`` puts the rational plant ``num/den`` in a stable loop.

    The closed-loop polynomial ``den s^I + k num`` changes its number of
    unstable roots only where a root is on the imaginary axis (``k =
    -den(jw)(jw)^I / num(jw)`` real and positive) or its degree drops; one gain
    inside each interval between those breakpoints decides the interval.

    Parameters
    ----------
    num, den : array_like
        Plant coefficients, highest power first.
    integrators : int
        Integrators of the controller.

    Returns
    -------
    list of (lo, hi)
        Open intervals of stabilizing gains (``hi`` may be ``inf``); empty when none.

    Examples
    --------
    >>> stabilizing_gains([1.0], [1.0, 1.0, -2.0])           # 1/((s+2)(s-1)): k > 2
    [(2.0, inf)]
    >>> stabilizing_gains([1.0], [1.0, 0.0, -1.0])           # 1/(s^2 - 1): never
    []
    """
    num = np.trim_zeros(np.asarray(num, float), "f")
    dcl = np.polymul(np.trim_zeros(np.asarray(den, float), "f"), np.r_[1.0, np.zeros(integrators)])
    breaks = _crossing_gains(num, dcl)
    edges = np.r_[0.0, breaks, np.inf]
    out: list[tuple[float, float]] = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        k = (lo * 2.0 if lo > 0 else 1e-6 * (breaks[0] if breaks.size else 1.0)) if np.isinf(hi) else (
            np.sqrt(lo * hi) if lo > 0 else hi * 1e-3)
        if _hurwitz(np.polyadd(dcl, k * num)):
            if out and out[-1][1] == lo:
                out[-1] = (out[-1][0], float(hi))
            else:
                out.append((float(lo), float(hi)))
    return out


def _crossing_gains(num: np.ndarray, dcl: np.ndarray) -> np.ndarray:
    """Positive gains where ``dcl + k num`` has an imaginary-axis root or drops degree, sorted."""
    ks: list[float] = []
    if num.size == dcl.size and num[0] != 0:
        ks.append(-dcl[0] / num[0])
    # dcl(jw) conj(num(jw)) real  <=>  Im(...) = 0: a polynomial in w
    jn = np.polyval(np.poly1d(num), np.poly1d([1j, 0]))
    jd = np.polyval(np.poly1d(dcl), np.poly1d([1j, 0]))
    prod = jd * np.poly1d(np.conj(jn.coeffs))
    im = np.trim_zeros(np.imag(prod.coeffs), "f")
    ws = [0.0]
    if im.size > 1 and np.any(im != 0):
        ws += [float(w.real) for w in _real_rhp(np.roots(im))]
    for w in ws:
        nv = np.polyval(num, 1j * w)
        if abs(nv) <= 1e-14 * max(1.0, np.max(np.abs(num))):
            continue
        k = -np.polyval(dcl, 1j * w) / nv
        if abs(k.imag) <= 1e-7 * max(1.0, abs(k)):
            ks.append(float(k.real))
    k = np.array([x for x in ks if np.isfinite(x) and x > 0])
    return np.unique(np.round(k, 12)) if k.size else k


def stabilizability_obstructions(rows: Sequence[tuple], structure: Any) -> list[StabilizabilityObstruction]:
    """Plants (``(num, den, delay)`` rows) that no controller of ``structure`` stabilizes.

    Parameters
    ----------
    rows : sequence of (num, den, delay), or RationalModels
        Rational models of the plants (e.g. the templates' ``models``, or
        :func:`qftopt.verify.stability.plant_rows` of them).
    structure : ControllerStructure

    Returns
    -------
    list of StabilizabilityObstruction
        Empty when no obstruction is proven (which does not prove that a
        stabilizing controller exists).

    Examples
    --------
    >>> import numpy as np, qftopt as qft
    >>> rows = [(np.array([1.0]), np.array([1.0, 0.0, -1.0]), 0.0)]          # 1/(s^2 - 1)
    >>> [o.test for o in stabilizability_obstructions(rows, qft.ControllerStructure(0, 0))]
    ['pure gain']
    >>> stabilizability_obstructions(rows, qft.ControllerStructure(1, 1))    # a lead can
    []
    """
    integ = int(structure.integrators)
    dt = getattr(structure, "dt", None)        # a discrete structure: the rows are w' images, said in z too
    out: list[StabilizabilityObstruction] = []
    for i in parity_violations(rows, integ):          # vectorized screen; the reason worded per flagged plant
        num, den, delay = _row(rows, int(i))
        hit = _parity(num, den, delay, integ)
        if hit is not None:
            out.append(StabilizabilityObstruction(int(i), hit[0], hit[1] if dt is None else _in_z(hit[1], dt)))
    delays = np.asarray(rows.delay, float) if hasattr(rows, "num") else np.array([float(r[2]) for r in rows])
    if out or structure.zeros or structure.poles or np.any(delays > 0):
        return out
    return _pure_gain([_row(rows, i) for i in range(delays.size)], integ)


def _in_z(reason: str, dt: float) -> str:
    """A parity reason about w' rows worded for the sampled plant: ``s = 6.667`` becomes
    ``w' = 6.667 (z = 2)``, the half-plane the unit circle's outside.

    Examples
    --------
    >>> _in_z("its real zeros in the closed right half-plane at s = 6.667 and s = +inf enclose 1 real "
    ...       "unstable pole (10)", 0.1)
    "its real zeros in the closed right half w'-plane (on or outside the unit circle) at w' = 6.667 (z = 2) and w' = +inf (z = -1) enclose 1 real unstable pole (10, z = 3)"
    """
    import re

    def z_of(w: float) -> str:
        return "-1" if np.isinf(w) else f"{(1 + w * dt / 2) / (1 - w * dt / 2):.4g}" if w * dt != 2 else "inf"

    def root(m: re.Match) -> str:
        w = float(m.group(1).replace("+inf", "inf"))
        return f"w' = {m.group(1)} (z = {z_of(w)})"

    out = re.sub(r"\bs = ([+-]?(?:inf|[0-9.eE+-]+))", root, reason)
    out = out.replace("the closed right half-plane", "the closed right half w'-plane (on or outside the unit circle)")
    return re.sub(r"unstable pole(s?) \(([0-9.eE+, -]*)\)",
                  lambda m: f"unstable pole{m.group(1)} ({m.group(2)}, z = " +
                  ", ".join(z_of(float(v)) for v in m.group(2).split(", ") if v) + ")", out)


def _row(rows: Any, i: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Plant ``i`` as ``(num, den, delay)`` with leading zeros stripped (rows or rational models)."""
    if hasattr(rows, "num"):
        num, den = np.asarray(rows.num[i], float), np.asarray(rows.den[i], float)
        num = np.trim_zeros(num, "f") if np.any(num) else num[-1:]
        return num, np.trim_zeros(den, "f"), float(np.asarray(rows.delay, float)[i])
    num, den, delay = rows[i]
    return np.asarray(num, float), np.asarray(den, float), float(delay)


def _pure_gain(rows: Sequence[tuple], integ: int) -> list[StabilizabilityObstruction]:
    """The pure-gain obstruction: a plant with no stabilizing gain, or no gain common to all."""
    common: list[tuple[float, float]] = [(0.0, np.inf)]
    for i, (num, den, _) in enumerate(rows):
        sets = stabilizing_gains(num, den, integ)
        ctl = "k" if integ == 0 else f"k/s^{integ}"
        if not sets:
            return [StabilizabilityObstruction(i, "pure gain", f"no gain k > 0 of the controller {ctl} gives a "
                                                              f"stable loop (exact root-locus test)")]
        common = [(max(a, c), min(b, d)) for a, b in common for c, d in sets if max(a, c) < min(b, d)]
        if not common:
            return [StabilizabilityObstruction(-1, "pure gain", f"no single gain k > 0 of the controller {ctl} "
                                                               f"stabilizes every plant (plant {i} leaves none "
                                                               f"of the gains the earlier plants allow)")]
    return []
