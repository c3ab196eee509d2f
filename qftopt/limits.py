"""The limits omega -> 0 and omega -> inf of QFT specs, exactly, from rational models.

A spec without a band holds on the whole axis ``(0, inf)``.  No grid reaches
its ends, but rational functions have monomial asymptotes there: near
``omega = 0`` and ``omega = inf`` every magnitude is ``|f(j omega)| ~ A
omega^q``, read off the lowest (highest) nonzero coefficients of the
polynomials.  A spec margin ``20 log10(|N/(1+L)| / |W|)`` then tends to a
constant (``q = 0``) or to ``+-inf``, exactly.  A pure delay ``exp(-s tau)``
has unit magnitude and tends to 1 at DC; at infinity it only matters for a
biproper loop, where ``1 + L ~ s^n (a + b exp(-j omega tau))`` sweeps every
phase: the supremum of ``|N/(1+L)|`` then uses the worst phase,
``||a| - |b||``.

Two uses:

* :func:`spec_limits` gives the limit margins of every spec for every plant
  with a given controller (the verification);
* :func:`structural_violations` finds specs that *no* controller of a
  structure can meet in a limit, e.g. ``|S| <= W < 1`` as ``omega -> inf``
  with a strictly proper loop (``|S| -> 1``) or ``|T| <= M < 1`` at DC with an
  integrator (``|T| -> 1``): synthesis reports them before any solve.

Polynomials are 2-D arrays ``(n_rows, n_coef)``, highest power first, padded
with leading zeros; a 1-D array is one row.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ["Asymptote", "spec_limits", "structural_violations", "LimitViolation", "loop_asymptotes"]

DB = 20.0 / math.log(10.0)
_ZERO_RTOL = 1e-12
_ENDS = ("0", "inf")


@dataclass(frozen=True)
class Asymptote:
    """``|f(j omega)| ~ exp(log_a) * omega^q`` near one end of the axis, per row.

    Examples
    --------
    >>> a = poly_asymptote(np.array([[1.0, 2.0, 0.0]]), "0")     # s^2 + 2 s ~ 2 s at DC
    >>> float(np.exp(a.log_a[0])), int(a.q[0])
    (2.0, 1)
    """

    log_a: np.ndarray
    q: np.ndarray

    def __truediv__(self, other: "Asymptote") -> "Asymptote":
        return Asymptote(self.log_a - other.log_a, self.q - other.q)

    def __mul__(self, other: "Asymptote") -> "Asymptote":
        return Asymptote(self.log_a + other.log_a, self.q + other.q)


def _rows(c: Any) -> np.ndarray:
    c = np.asarray(c, dtype=float)
    return c[None, :] if c.ndim == 1 else c


def _pad(c: np.ndarray, width: int) -> np.ndarray:
    return np.pad(c, ((0, 0), (width - c.shape[1], 0))) if c.shape[1] < width else c


def polymul_rows(a: Any, b: Any) -> np.ndarray:
    """Row-wise products of polynomials (rows broadcast: one row times many).

    Examples
    --------
    >>> polymul_rows([[1.0, 1.0], [1.0, 2.0]], [1.0, 3.0]).tolist()
    [[1.0, 4.0, 3.0], [1.0, 5.0, 6.0]]
    """
    a, b = _rows(a), _rows(b)
    n = max(a.shape[0], b.shape[0])
    a = np.broadcast_to(a, (n, a.shape[1]))
    b = np.broadcast_to(b, (n, b.shape[1]))
    out = np.zeros((n, a.shape[1] + b.shape[1] - 1))
    for j in range(b.shape[1]):
        out[:, j:j + a.shape[1]] += a * b[:, j:j + 1]
    return out


def poly_asymptote(c: Any, end: str, scale: Any = None) -> Asymptote:
    """Monomial asymptote of polynomial rows at ``end`` (``"0"`` or ``"inf"``).

    A coefficient counts as zero when it is below ``1e-12`` times ``scale``
    (same shape: the magnitude of the terms it was summed from) or exactly 0.
    A zero row gives ``log_a = -inf``.
    """
    c = _rows(c)
    ref = np.abs(c) if scale is None else np.maximum(np.abs(c), _rows(scale))
    nz = np.abs(c) > _ZERO_RTOL * ref
    nz &= c != 0
    n = c.shape[1] - 1
    has = nz.any(axis=1)
    if end == "0":
        idx = n - np.argmax(nz[:, ::-1], axis=1)
    else:
        idx = np.argmax(nz, axis=1)
    coef = c[np.arange(c.shape[0]), idx]
    with np.errstate(divide="ignore"):
        log_a = np.where(has, np.log(np.abs(coef)), -np.inf)
    return Asymptote(log_a, np.where(has, n - idx, 0))


def _closed_loop_parts(nc: np.ndarray, dc: np.ndarray, num: np.ndarray, den: np.ndarray
                       ) -> dict[str, np.ndarray]:
    """The polynomials of the loop: ``nn = nG nP``, ``dd = dG dP``, their sum ``char`` and the
    numerators ``N (1 + L) -> M / char`` of each closed-loop function (delays aside)."""
    nn = polymul_rows(num, nc)
    dd = polymul_rows(den, dc)
    w = max(nn.shape[1], dd.shape[1])
    nn, dd = _pad(nn, w), _pad(dd, w)
    return {"nn": nn, "dd": dd, "char": nn + dd, "char_scale": np.abs(nn) + np.abs(dd),
            "L": nn, "1": dd, "P": polymul_rows(num, dc), "G": polymul_rows(den, nc)}


def _char_asymptote(parts: dict, delay: np.ndarray, end: str) -> Asymptote:
    """Asymptote of ``|d_G d_P + n_G n_P e^{-s tau}|``; at infinity with a delay and a biproper loop,
    the worst phase ``||a| - |b|| omega^n``."""
    ch = poly_asymptote(parts["char"], end, parts["char_scale"])
    if end == "0":
        return ch
    a = poly_asymptote(parts["dd"], "inf")
    b = poly_asymptote(parts["nn"], "inf")
    neutral = (delay > 0) & (a.q == b.q) & np.isfinite(b.log_a)
    if not np.any(neutral):
        return ch
    with np.errstate(divide="ignore"):
        worst = np.log(np.abs(np.exp(a.log_a) - np.exp(b.log_a)))
    return Asymptote(np.where(neutral, worst, ch.log_a), np.where(neutral, a.q, ch.q))


def weight_asymptote(weight: Any, end: str, n: int) -> Asymptote:
    """Asymptote of a :class:`~qftopt.specs.Weight` (scalar, array clamped beyond its ends, or TF)."""
    kind = weight.kind
    if kind == "scalar":
        return Asymptote(np.full(n, math.log(weight.value)), np.zeros(n, dtype=int))
    if kind == "array":
        v = weight.value[0] if end == "0" else weight.value[-1]
        return Asymptote(np.full(n, math.log(v)), np.zeros(n, dtype=int))
    return tf_asymptote(weight.value, end, n)


def tf_asymptote(sys: Any, end: str, n: int) -> Asymptote:
    """Asymptote of a SISO ``control.TransferFunction`` magnitude, repeated over ``n`` rows."""
    num = np.trim_zeros(np.asarray(sys.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(sys.den[0][0], float), "f")
    a = poly_asymptote(num if num.size else np.zeros(1), end) / poly_asymptote(den, end)
    return Asymptote(np.repeat(a.log_a, n), np.repeat(a.q, n))


def _tolerance_asymptote(tol: Any, end: str, n: int) -> Asymptote:
    from .specs import Weight

    return weight_asymptote(tol, end, n) if isinstance(tol, Weight) else tf_asymptote(tol, end, n)


def end_value_db(log_a: np.ndarray, q: np.ndarray, end: str) -> np.ndarray:
    """Limit of ``DB * log_a + 20 q log10(omega)`` at ``end``: constant for ``q = 0``, else +-inf.

    Examples
    --------
    >>> end_value_db(np.array([0.0, 0.0]), np.array([0, 1]), "inf").tolist()
    [0.0, inf]
    """
    q = np.asarray(q)
    sign = np.sign(q) if end == "inf" else -np.sign(q)
    with np.errstate(invalid="ignore"):
        out = np.where(q == 0, DB * np.asarray(log_a, float), np.inf * sign)
    return np.where(np.isnan(out), -np.inf, out)


def loop_asymptotes(rows: Sequence[tuple], nc: np.ndarray, dc: np.ndarray) -> dict[str, Asymptote]:
    """``|L(j omega)|`` asymptotes of every plant row ``(num, den, delay)`` with the controller.

    Examples
    --------
    >>> a = loop_asymptotes([(np.array([1.0]), np.array([1.0, 0.0]), 0.0)], np.array([2.0]), np.array([1.0]))
    >>> int(a["0"].q[0]), int(a["inf"].q[0])       # 2/s: omega^-1 at both ends
    (-1, -1)
    """
    num, den, _ = _stack(rows)
    parts = _closed_loop_parts(nc, dc, num, den)
    return {end: poly_asymptote(parts["nn"], end) / poly_asymptote(parts["dd"], end) for end in _ENDS}


def _stack(rows: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(num, den, delay)`` arrays from rational models (``.num``, ``.den``, ``.delay``) or rows."""
    if hasattr(rows, "num") and hasattr(rows, "den"):
        return (np.asarray(rows.num, float), np.asarray(rows.den, float), np.asarray(rows.delay, float))
    wn = max(np.size(r[0]) for r in rows)
    wd = max(np.size(r[1]) for r in rows)
    num = np.array([np.pad(np.atleast_1d(r[0]).astype(float), (wn - np.size(r[0]), 0)) for r in rows])
    den = np.array([np.pad(np.atleast_1d(r[1]).astype(float), (wd - np.size(r[1]), 0)) for r in rows])
    return num, den, np.array([float(r[2]) for r in rows])


def spec_limits(spec: Any, rows: Sequence[tuple], controller: tuple, prefilter: tuple | None = None, *,
                nyquist_omega: float | None = None) -> dict[str, np.ndarray]:
    """Margins (dB) of a spec in the limits ``omega -> 0`` and ``omega -> inf``, per plant.

    For a sampled loop the rows, controller and prefilter are the w' images
    (:mod:`qftopt.wplane`) and ``nyquist_omega = pi/T``: the end ``"0"``
    is ``z = 1`` (``nu -> 0``, where the physical ``omega`` and ``nu`` agree
    to first order, so the tolerances' asymptotes are unchanged) and the end
    ``"inf"`` is ``z = -1`` (``nu -> inf``, ``omega -> pi/T``), where the
    tolerances are their values at ``pi/T``.

    Parameters
    ----------
    spec : Spec
    rows : sequence of (num, den, delay)
        The plants' rational models.
    controller : (num, den)
    prefilter : (num, den), optional
        For tracking: absolute tolerances ``|Tl| <= |F T| <= |Tu|``.
    nyquist_omega : float, optional
        ``pi/T`` of a sampled loop given by its w' images (see above).

    Returns
    -------
    dict
        ``{"0": margins, "inf": margins}``, arrays over the plants (a
        tracking spread without prefilter gives the same value for every
        plant).  ``+inf`` means violated without bound.  An empty dict for a
        :class:`~qftopt.bilinear.BilinearBound` (numerator ``"AB"``): its
        coefficients are a callable, not rational functions, so its limits
        are not analysed (the verification grid covers it alone).

    Examples
    --------
    >>> import qftopt as qft
    >>> rows = [(np.array([1.0]), np.array([1.0, 1.0, 0.0]), 0.0)]          # 1/(s(s+1))
    >>> lim = spec_limits(qft.Sensitivity(0.5), rows, (np.array([1.0]), np.array([1.0])))
    >>> round(float(lim["inf"][0]), 3), float(lim["0"][0])                # |S| -> 1 > 0.5; |S| -> 0
    (6.021, -inf)

    A sampled loop: ``|T| -> 1`` at ``z = 1`` (an integrator), and ``|T| <= W(j omega)`` with
    ``W = 2/(s/100 + 1)`` checked at ``pi/T`` (``T = 0.01``):

    >>> import control
    >>> spec = qft.RobustStability(control.tf([2.0], [0.01, 1.0]))
    >>> w_rows = [(np.array([0.0, 1.0]), np.array([1.0, 0.0]), 0.0)]              # 1/w: an integrator at z = 1
    >>> lim = spec_limits(spec, w_rows, (np.array([1.0]), np.array([1.0])), nyquist_omega=np.pi / 0.01)
    >>> round(float(lim["0"][0]), 3), bool(lim["inf"][0] == -np.inf)         # -6.021 dB at z = 1; T -> 0 at z = -1
    (-6.021, True)
    """
    from .specs import Tracking

    if getattr(spec, "numerator", None) == "AB" or getattr(spec, "bilinear_like", False):
        return {}
    nc, dc = (np.asarray(c, float) for c in controller)
    num, den, delay = _stack(rows)
    parts = _closed_loop_parts(nc, dc, num, den)
    n = num.shape[0]
    out = {}
    for end in _ENDS:
        char = _char_asymptote(parts, delay, end)
        at = nyquist_omega if end == "inf" else None
        if isinstance(spec, Tracking):
            out[end] = _tracking_limit(spec, parts, char, delay, end, n, prefilter, at)
            continue
        f = poly_asymptote(parts[spec.numerator], end) / char
        m = f / (weight_asymptote(spec.bound, end, n) if at is None else _constant_asymptote(spec.bound, at, n))
        out[end] = end_value_db(m.log_a, m.q, end)
    return out


def _constant_asymptote(tol: Any, omega: float, n: int) -> Asymptote:
    """A tolerance (a Weight or a transfer function) frozen at its value at ``omega`` (rad/s)."""
    from .specs import Weight

    if isinstance(tol, Weight):
        mag = float(tol.at(np.array([float(omega)]))[0])
    else:
        mag = float(np.abs(np.asarray(tol(1j * float(omega)), dtype=complex)).ravel()[0])
    with np.errstate(divide="ignore"):
        return Asymptote(np.full(n, math.log(mag) if mag > 0 else -math.inf), np.zeros(n, dtype=int))


def _tracking_limit(spec: Any, parts: dict, char: Asymptote, delay: np.ndarray, end: str, n: int,
                    prefilter: tuple | None, at_omega: float | None = None) -> np.ndarray:
    """Tracking margin at one end: spread of ``|T_k|`` against ``|Tu/Tl|``, or, with a prefilter,
    the larger excess of ``|F T_k|`` over the tolerances."""
    t_hi = poly_asymptote(parts["L"], end) / char
    t_lo = t_hi
    if end == "inf":   # biproper loop with a delay: |T| takes every value in [b/(a+b), b/|a-b|]
        a = poly_asymptote(parts["dd"], "inf")
        b = poly_asymptote(parts["nn"], "inf")
        neutral = (delay > 0) & (a.q == b.q) & np.isfinite(b.log_a)
        best = np.log(np.exp(a.log_a) + np.exp(b.log_a))
        t_lo = Asymptote(np.where(neutral, b.log_a - best, t_hi.log_a), t_hi.q)
    if at_omega is None:
        lo = _tolerance_asymptote(spec.lower, end, n)
        up = _tolerance_asymptote(spec.upper, end, n)
    else:   # a sampled loop at z = -1: the tolerances at pi/T
        lo = _constant_asymptote(spec.lower, at_omega, n)
        up = _constant_asymptote(spec.upper, at_omega, n)
    if prefilter is not None:
        f = poly_asymptote(np.asarray(prefilter[0], float), end) / poly_asymptote(np.asarray(prefilter[1], float), end)
        f = Asymptote(np.repeat(f.log_a, n), np.repeat(f.q, n))
        over = (t_hi * f) / up
        under = lo / (t_lo * f)
        return np.maximum(end_value_db(over.log_a, over.q, end), end_value_db(under.log_a, under.q, end))
    # the dominant plants at this end: largest |T| (smallest q at 0, largest q at inf; then log_a)
    sgn = -1 if end == "0" else 1
    i_hi = np.lexsort((t_hi.log_a, sgn * t_hi.q))[-1]
    i_lo = np.lexsort((-t_lo.log_a, -sgn * t_lo.q))[-1]
    spread = Asymptote(np.array([t_hi.log_a[i_hi] - t_lo.log_a[i_lo]]), np.array([t_hi.q[i_hi] - t_lo.q[i_lo]]))
    m = spread / (up / lo)
    v = float(end_value_db(m.log_a[:1], m.q[:1], end)[0]) if n else -np.inf
    return np.full(n, v)


# ------------------------------------------------------------------ structural infeasibility
@dataclass(frozen=True)
class LimitViolation:
    """A spec that no controller of a structure can meet in a limit.

    Examples
    --------
    >>> v = LimitViolation(0, "sensitivity", "inf", 6.02, 3, "|S| -> 1")
    >>> v.end
    'inf'
    """

    spec_index: int
    kind: str
    end: str            #: ``"0"`` or ``"inf"``
    margin_db: float    #: the margin the limit forces (dB, > 0)
    plant: int          #: the plant where it is largest
    reason: str
    #: a sampled loop: the Nyquist frequency ``pi/T`` (rad/s) that the end ``"inf"`` stands for (w' rows)
    nyquist: float | None = None

    def message(self) -> str:
        """One sentence naming the spec and the limit."""
        where = "omega -> 0" if self.end == "0" else (
            "omega -> inf" if self.nyquist is None else f"omega -> pi/T = {self.nyquist:.6g} rad/s (z = -1)")
        m = "by a margin that grows without bound" if math.isinf(self.margin_db) else f"by {self.margin_db:.3g} dB"
        return (f"{self.kind} cannot hold as {where}: {self.reason}, above its bound {m} "
                f"(plant {self.plant}) for every controller of this structure")


def structural_violations(specs: Sequence[Any], rows: Sequence[tuple], structure: Any,
                          tol_db: float = 1e-6, *, dt: float | None = None) -> list[LimitViolation]:
    """Band-less specs that every controller of ``structure`` violates in a limit.

    The controller's limits are known up to its (free, positive) gain: near
    DC ``G ~ k0 s^-I`` (``I`` integrators), near infinity ``G ~ k_hf
    s^-r``.  Where a closed-loop function tends to a value that does not
    depend on those gains (``|S| -> 1`` for a strictly proper loop, ``|T| ->
    1`` with an integrator in the loop, ``|P/(1+L)| -> |P|`` for a strictly
    proper loop, ``|G/(1+L)| -> 1/|P|`` with the integrator in the
    controller), the limit margin is fixed and, when positive, no controller
    of the structure can meet the spec.  A
    :class:`~qftopt.bilinear.BilinearBound` is not analysed (its coefficients
    are not rational functions): it never appears here.

    Examples
    --------
    >>> import qftopt as qft
    >>> rows = [(np.array([1.0]), np.array([1.0, 1.0, 0.0]), 0.0)]          # 1/(s(s+1)): an integrator
    >>> bad = structural_violations([qft.RobustStability(0.9)], rows, qft.ControllerStructure(1, 1))
    >>> bad[0].end, round(bad[0].margin_db, 3)
    ('0', 0.915)

    Sampled plants (``dt = T``): ``rows`` and ``structure`` are the w' images (``omega -> pi/T`` is
    ``nu -> inf``, ``omega -> 0`` is ``nu -> 0``), and the end ``"inf"`` compares with the bound at
    ``pi/T`` itself (the bounds are functions of the physical ``omega``).
    """
    if not rows:
        return []
    nyquist = None if dt is None else math.pi / float(dt)
    num, den, delay = _stack(rows)
    n = num.shape[0]
    out: list[LimitViolation] = []
    r_g = int(structure.relative_degree)
    i_g = int(structure.integrators)
    for k, spec in enumerate(specs):
        if getattr(spec, "omega", None) is not None or getattr(spec, "numerator", "AB") == "AB" \
                or getattr(spec, "bilinear_like", False):
            continue
        for end in _ENDS:
            m, why = _forced_limit(spec, num, den, delay, end, r_g, i_g, n, nyquist)
            if m is None:
                continue
            j = int(np.nanargmax(m))
            if m[j] > tol_db:
                out.append(LimitViolation(k, spec.kind, end, float(m[j]), j, why,
                                          nyquist if end == "inf" else None))
    return out


def _forced_limit(spec: Any, num: np.ndarray, den: np.ndarray, delay: np.ndarray, end: str, r_g: int,
                  i_g: int, n: int, nyquist: float | None = None) -> tuple[np.ndarray | None, str]:
    """The limit margin of a closed-loop spec when it does not depend on the controller's gains
    (``nyquist``: w' rows of sampled plants, the end ``"inf"`` is ``omega = nyquist``)."""
    pn, pd = poly_asymptote(num, end), poly_asymptote(den, end)
    p = pn / pd                              # |P| ~ A omega^q
    g_q = -(r_g if end == "inf" else i_g)    # |G| ~ k omega^g_q, k free
    l_q = p.q + g_q
    if end == "inf" and nyquist is not None:   # the bound at pi/T, a constant of nu
        w = Asymptote(np.full(n, math.log(float(np.asarray(spec.bound.at([nyquist]), float).ravel()[0]))),
                      np.zeros(n, dtype=int))
    else:
        w = weight_asymptote(spec.bound, end, n)
    one = Asymptote(np.zeros(n), np.zeros(n, dtype=int))
    small = l_q < 0 if end == "inf" else l_q > 0      # |L| -> 0
    large = l_q > 0 if end == "inf" else l_q < 0      # |L| -> inf
    kind = spec.numerator
    if kind == "1" and np.all(small):
        f, why = one, "|1/(1+L)| -> 1 (the loop is strictly proper)" if end == "inf" else \
            "|1/(1+L)| -> 1 (the loop has a zero at s = 0)"
    elif kind == "L" and np.all(large):
        f, why = one, "|L/(1+L)| -> 1 (the loop has an integrator)" if end == "0" else "|L/(1+L)| -> 1"
    elif kind == "P" and np.all(small):
        f, why = p, "|P/(1+L)| -> |P| (the loop gain vanishes)"
    elif kind == "G" and np.all(large):
        f, why = one / p, ("|G/(1+L)| -> 1/|P| (the controller has an integrator)" if i_g > 0 else
                           "|G/(1+L)| -> 1/|P| (the loop gain grows without bound)")
    else:
        return _order_limit(kind, end, w, l_q, g_q, small, large, n)
    m = f / w
    return end_value_db(m.log_a, m.q, end), why


def _order_limit(kind: str, end: str, w: Asymptote, l_q: np.ndarray, g_q: int, small: np.ndarray,
                 large: np.ndarray, n: int) -> tuple[np.ndarray | None, str]:
    """A gain-dependent limit that still diverges past the bound: near ``end`` the closed-loop function
    is ``c omega^e`` with ``c > 0`` set by the gains but ``e`` fixed by the structure, so when the
    bound's weight vanishes faster (``omega^q`` with ``q`` beyond ``e`` in the direction of ``end``)
    the margin grows without bound for every controller of the structure."""
    l_q = np.broadcast_to(np.asarray(l_q), (n,))
    if kind == "1" and np.all(large):
        e, why = -l_q, "|1/(1+L)| ~ 1/|L|"
    elif kind == "L" and np.all(small):
        e, why = l_q, "|L/(1+L)| ~ |L|"
    elif kind == "P" and np.all(large):
        e, why = np.full(n, -g_q), "|P/(1+L)| ~ 1/|G|"
    elif kind == "G" and np.all(small):
        e, why = np.full(n, g_q), "|G/(1+L)| ~ |G|"
    else:
        return None, ""
    m = Asymptote(np.zeros(n), e) / w
    val = end_value_db(m.log_a, m.q, end)
    forced = np.isposinf(val)
    if not np.any(forced):
        return None, ""
    j = int(np.argmax(forced))
    return (np.where(forced, np.inf, -np.inf),
            f"{why} ~ omega^{int(e[j])} for any gain, but its bound goes as omega^{int(w.q[j])}")
