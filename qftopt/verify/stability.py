"""Closed-loop stability of every plant of a family: realizations, eigenvalues, Padé, Nyquist.

For every plant with a rational model, the plant and the controller are
realized *separately* (scaled controller-canonical forms), connected in
negative unity feedback, and the eigenvalues of the closed-loop state matrix
decide.  Roots of the characteristic polynomial ``d_G d_P + n_G n_P`` are
deliberately not used: at high order (or high gain) its coefficients lose the
information the roots depend on.  Plants are grouped by state dimension and
each group's closed-loop matrices are stacked into one ``(n_plants, m, m)``
array for a single :func:`numpy.linalg.eigvals` call (LAPACK ``geev``, which
also balances).  Eigenvalues of such matrices can still be badly wrong (a
high-gain controller around a double integrator: condition numbers ~1e11,
a complex pair returned as two real eigenvalues), so they are only starting
points: all poles of a plant are refined together by the Aberth-Ehrlich
iteration (Newton with implicit deflation) on ``d_G d_P + n_G n_P``, every
block polynomial evaluated on its own (the product is never expanded), and
each pole gets a rigorous error bound from Gerschgorin discs of the
Weierstrass corrections, valid for clusters and multiple poles too
(:func:`_polish`).  A plant is stable if every pole's real part is below
minus its bound, unstable if some real part is >= 0 (a pole on the axis is
not asymptotically stable), and otherwise (a bound reaching the axis) the
Nyquist count decides, or the plant stays undecided.  A pure delay is
replaced by a diagonal Padé approximant (realized as its own block in series
with the plant), and the result is cross-checked by an independent Nyquist
count of the encirclements of ``-1``.  Frequency-domain margins alone never
prove stability.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..exceptions import InputError
from ._common import _index_list, _principal, _strip, _system_coefficients

__all__ = ["closed_loop_poles", "pade_coefficients", "family_stability", "FamilyStability", "plant_rows"]

_STAB_RTOL = 1e3 * np.finfo(float).eps  # |Re p| below this x max|p| is "on the axis"
_AXIS_RTOL = 1e-8          # open-loop root on the jw axis (Nyquist indentation) if |Re| <= this x |root|
_AXIS_POLE_MIN_GAIN = 10.0  # ... and |L| must exceed this at the grid points next to it
_PADE_TOL_DEG = 1.0        # Padé order: phase error below this ...
_PADE_FACTOR = 3.0         # ... up to this multiple of the highest gain-one frequency
_PADE_MAX = 20
_NYQUIST_DELAYED = 24      # Nyquist cross-check of at most this many delayed plants (nearest to instability)


def pade_coefficients(tau: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal Padé approximant of ``exp(-tau s)``: ``(num, den)``, highest power first.

    ``den(x) = sum_k q_k x^k`` with ``q_k = (2n-k)! n! / ((2n)! k! (n-k)!)`` and
    ``x = tau s``; ``num(x) = den(-x)``.  Normalized so that ``den(0) = 1``.

    Parameters
    ----------
    tau : float
        Delay in seconds (> 0).
    order : int
        Order ``n >= 1``.

    Returns
    -------
    num, den : ndarray

    Examples
    --------
    >>> num, den = pade_coefficients(1.0, 1)
    >>> num.tolist(), den.tolist()
    ([-0.5, 1.0], [0.5, 1.0])
    """
    n = int(order)
    if n < 1:
        raise InputError(f"Padé order must be >= 1, got {order!r}")
    k = np.arange(n + 1)
    q = np.array([math.factorial(2 * n - j) * math.factorial(n)
                  / (math.factorial(2 * n) * math.factorial(j) * math.factorial(n - j)) for j in k])
    q = q * float(tau) ** k
    den = q[::-1].copy()
    num = (q * (-1.0) ** k)[::-1].copy()
    return num, den


def _pade_phase_error_deg(order: int, x_max: float) -> float:
    """Largest phase error (deg) of the order-n diagonal Padé of exp(-x s) for s = j y, y in [0, x_max]."""
    y = np.linspace(0.0, x_max, 4000)
    _, den = pade_coefficients(1.0, order)
    ph = -2.0 * np.unwrap(np.angle(np.polyval(den, 1j * y)))
    return float(np.degrees(np.max(np.abs(ph + y))))


def _choose_pade_order(x_max: float) -> tuple[int, float]:
    """Smallest order (>= 2) with phase error <= _PADE_TOL_DEG up to x_max = omega tau; (order, error)."""
    x_max = max(float(x_max), 1.0)
    err = np.inf
    for n in range(2, _PADE_MAX + 1):
        err = _pade_phase_error_deg(n, x_max)
        if err <= _PADE_TOL_DEG:
            return n, err
    return _PADE_MAX, err


# ------------------------------------------------------------------ realizations
def _realize(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Scaled controller-canonical realizations of ``num[k]/den[k]`` (rows of equal degree).

    ``den`` has shape (k, n+1) with nonzero leading column; ``num`` at most
    n+1 columns (zero-padded on the left).  With ``sigma`` the largest
    ``|a_{n-i}|^(1/i)`` (an estimate of the largest root magnitude), the
    realization is that of the frequency-scaled system ``H(sigma s~)``: every
    companion coefficient is at most 1 in magnitude, then ``A = sigma A~``,
    ``B = sqrt(sigma) e1``, ``C = sqrt(sigma) c~``.

    Returns
    -------
    A : (k, n, n), B : (k, n), C : (k, n), D : (k,)
    """
    den = np.asarray(den, dtype=float)
    num = np.asarray(num, dtype=float)
    k, n1 = den.shape
    n = n1 - 1
    if num.shape[1] < n1:
        num = np.concatenate([np.zeros((k, n1 - num.shape[1])), num], axis=1)
    lead = den[:, :1]
    a = den[:, 1:] / lead
    b = num / lead
    D = b[:, 0].copy()
    if n == 0:
        return np.zeros((k, 0, 0)), np.zeros((k, 0)), np.zeros((k, 0)), D
    c = b[:, 1:] - D[:, None] * a
    i = np.arange(1, n + 1, dtype=float)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        sig = np.max(np.abs(a) ** (1.0 / i)[None, :], axis=1)
    sig = np.where(np.isfinite(sig) & (sig > 0), sig, 1.0)
    pw = sig[:, None] ** i[None, :]
    at = a / pw
    ct = c / pw
    A = np.zeros((k, n, n))
    A[:, 0, :] = -at
    if n > 1:
        A[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    A *= sig[:, None, None]
    r = np.sqrt(sig)
    B = np.zeros((k, n))
    B[:, 0] = r
    C = ct * r[:, None]
    return A, B, C, D


def _series(first: tuple, second: tuple) -> tuple:
    """Series connection ``u -> first -> second`` of stacked realizations."""
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    k, n1 = B1.shape
    n2 = B2.shape[1]
    A = np.zeros((k, n1 + n2, n1 + n2))
    A[:, :n1, :n1] = A1
    A[:, n1:, :n1] = B2[:, :, None] * C1[:, None, :]
    A[:, n1:, n1:] = A2
    B = np.concatenate([B1, B2 * D1[:, None]], axis=1)
    C = np.concatenate([D2[:, None] * C1, C2], axis=1)
    return A, B, C, D2 * D1


def _feedback_matrices(plant: tuple, ctrl: tuple) -> np.ndarray:
    """Closed-loop state matrices, shape (k, m, m), of plants (stacked) with one controller, ``u = -G y``.

    With ``Delta = 1/(1 + D_p D_c)``::

        A = [[A_p - Delta D_c B_p C_p,   Delta B_p C_c          ],
             [-Delta B_c C_p,            A_c - Delta D_p B_c C_c]]
    """
    Ap, Bp, Cp, Dp = plant
    Ac, Bc, Cc, Dc = ctrl  # single controller: Ac (nc, nc), Bc (nc,), Cc (nc,), Dc scalar
    k, n_p = Bp.shape
    nc = Bc.shape[0]
    delta = 1.0 / (1.0 + Dp * Dc)
    A = np.zeros((k, n_p + nc, n_p + nc))
    A[:, :n_p, :n_p] = Ap - (delta * Dc)[:, None, None] * Bp[:, :, None] * Cp[:, None, :]
    A[:, :n_p, n_p:] = delta[:, None, None] * Bp[:, :, None] * Cc[None, None, :]
    A[:, n_p:, :n_p] = -delta[:, None, None] * Bc[None, :, None] * Cp[:, None, :]
    A[:, n_p:, n_p:] = Ac[None, :, :] - (delta * Dp)[:, None, None] * Bc[None, :, None] * Cc[None, None, :]
    return A


def plant_rows(models: Any) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """``[(num, den, delay), ...]`` of rational models, leading zeros stripped.

    Examples
    --------
    >>> from qftopt.plant import RationalModels
    >>> plant_rows(RationalModels(np.array([[0.0, 2.0]]), np.array([[1.0, 1.0]]), np.zeros(1)))[0][0].tolist()
    [2.0]
    """
    num, den = np.asarray(models.num, float), np.asarray(models.den, float)
    fn = np.where(np.any(num != 0, axis=1), np.argmax(num != 0, axis=1), num.shape[1] - 1)
    fd = np.argmax(den != 0, axis=1)
    delay = np.asarray(models.delay, float)
    return [(num[i, fn[i]:], den[i, fd[i]:], float(delay[i])) for i in range(num.shape[0])]


def closed_loop_poles(plant: Any, controller: Any, *, pade_order: int | None = None) -> list[np.ndarray]:
    """Poles of the negative unity-feedback loops of one controller with several rational plants.

    Each plant (and a Padé approximant of its delay, as a separate block in
    series) and the controller are realized separately in scaled
    controller-canonical form and connected; the poles are the eigenvalues of
    the closed-loop state matrix, computed group-wise (plants of equal state
    dimension stacked into one array), then refined together (Aberth-Ehrlich
    iteration) on the separately evaluated block polynomials; see
    :func:`family_stability` for their error bounds and the verdicts.

    Parameters
    ----------
    plant : control.TransferFunction, RationalModels or sequence of (num, den[, delay])
        The plants.
    controller : control.TransferFunction or float
        The controller ``G`` (proper).
    pade_order : int, optional
        Padé order for plants with a delay (default 6).

    Returns
    -------
    list of ndarray
        The closed-loop poles of each plant.

    Raises
    ------
    InputError
        For an improper plant or controller, or an ill-posed loop
        (``1 + G(inf) P(inf) = 0``).

    Examples
    --------
    >>> import control
    >>> p = closed_loop_poles(control.tf([1], [1, 0]), 2.0)[0]
    >>> p.round(12).tolist()
    [(-2+0j)]
    """
    import control

    if isinstance(plant, control.TransferFunction):
        num, den = _system_coefficients(plant, "plant")
        rows = [(num, den, 0.0)]
    elif hasattr(plant, "num") and hasattr(plant, "den") and hasattr(plant, "delay"):
        rows = plant_rows(plant)
    else:
        rows = []
        for r in plant:
            num, den = _strip(r[0]), _strip(r[1])
            rows.append((num, den, float(r[2]) if len(r) > 2 else 0.0))
    for j, (num, den, _) in enumerate(rows):
        if num.size > den.size:
            raise InputError(f"plant {j} is improper: it cannot be realized")
    nc, dc = _system_coefficients(controller, "controller")
    order = 6 if pade_order is None else int(pade_order)
    poles, _, ill = _eig_poles(rows, nc, dc, order)
    if ill:
        raise InputError(f"the loop with plant {ill[0]} is ill-posed: 1 + G(inf) P(inf) = 0")
    return poles


def _horner(coef: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-wise polynomial values, derivatives and absolute-value bounds.

    ``coef`` (k, d+1) highest power first (or (d+1,) shared by all rows),
    ``s`` (k, m).  Returns ``p(s)``, ``p'(s)`` and ``sum |c_i| |s|^i``.
    """
    coef = np.asarray(coef, dtype=float)
    if coef.ndim == 1:
        coef = np.broadcast_to(coef, (s.shape[0], coef.size))
    a = np.abs(s)
    ca = np.abs(coef)
    p = np.zeros(s.shape, dtype=complex) + coef[:, :1]
    pa = np.zeros(s.shape) + ca[:, :1]
    dp = np.zeros(s.shape, dtype=complex)
    for i in range(1, coef.shape[1]):
        dp = dp * s + p
        p = p * s + coef[:, i:i + 1]
        pa = pa * a + ca[:, i:i + 1]
    return p, dp, pa


# ------------------------------------------------------------------ polishing and error bounds
# Why the eigenvalues alone are not enough: the closed-loop state matrix of a
# high-gain controller around a lightly damped or integrating plant has
# eigenvalues spread over many decades whose condition numbers reach 1e9..1e11
# even after LAPACK's balancing (measured: a pole pair at 2e-3 rad/s next to
# poles at 6e3 rad/s came out as two *real* eigenvalues +-6.7e-3; neither a
# different frequency scale of the plant and controller blocks nor a diagonal
# scaling between them changed that by more than a factor 2).  The poles are
# well determined by the block polynomials, though, so the eigenvalues are
# only starting points: all of them are refined together by the Aberth-Ehrlich
# iteration (Newton's method with implicit deflation of the other roots) on
# the separately evaluated blocks, and every pole gets a rigorous inclusion.
_ABERTH_MAXIT = 80
_CLUSTER_TURN = 0.4   # rad: fallback start, a cluster turned by this about its centre
_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class _CharPoly:
    """``f(s) = sum_t prod_b p_tb(s)`` for a stack of k plants, in the scaled variable ``x = s / scale``.

    ``terms[t][b]`` (shape (k, d+1), highest power first) holds the
    coefficients ``c_i scale^-i`` of block ``p_tb`` (i.e. ``p(scale x) /
    scale^d``), the first block of a term of degree ``N_t`` also multiplied by
    ``scale^(N_t - N)``; so the blocks evaluate ``f(scale x) / scale^N``, a
    polynomial of degree ``N`` with leading coefficient ``lead`` (k,).  With
    ``scale`` a power of two this scaling is exact.
    """

    terms: tuple
    lead: np.ndarray
    degree: int
    ncoef: int

    @classmethod
    def build(cls, factors: Sequence[Sequence[np.ndarray]], scale: np.ndarray) -> "_CharPoly":
        k = scale.size
        degs = [sum(np.shape(c)[-1] - 1 for c in term) for term in factors]
        n = max(degs)
        terms, lead = [], np.zeros(k)
        for term, nt in zip(factors, degs):
            blocks = [np.broadcast_to(np.asarray(c, float), (k, np.shape(c)[-1])) for c in term]
            blocks = [c * scale[:, None] ** -np.arange(c.shape[1], dtype=float) for c in blocks]
            blocks[0] = blocks[0] * (scale ** float(nt - n))[:, None]
            terms.append(tuple(blocks))
            if nt == n:
                lead = lead + np.prod([c[:, 0] for c in blocks], axis=0)
        return cls(tuple(terms), lead, n, sum(np.shape(c)[-1] for t in factors for c in t))

    def rows(self, idx: np.ndarray) -> "_CharPoly":
        """The same polynomials for the plants ``idx`` only."""
        return _CharPoly(tuple(tuple(c[idx] for c in t) for t in self.terms), self.lead[idx], self.degree,
                         self.ncoef)

    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``f(x)``, ``f'(x)`` and a bound on the rounding error of the computed ``f``, each (k, m).

        The bound ``4 ncoef eps sum_t prod_b sum_i |c_tbi| |x|^i`` covers Horner's
        rule in complex arithmetic (at most ~3.3 eps per step and coefficient),
        the products of the blocks and the sum of the terms, to first order.
        """
        f = np.zeros(x.shape, dtype=complex)
        df = np.zeros(x.shape, dtype=complex)
        fa = np.zeros(x.shape)
        for term in self.terms:
            vals = [_horner(c, x) for c in term]
            prod = np.prod([v for v, _, _ in vals], axis=0)
            dprod = sum(np.prod([dv if i == j else v for j, (v, _, _) in enumerate(vals)], axis=0)
                        for i, (_, dv, _) in enumerate(vals))
            f, df = f + prod, df + dprod
            fa = fa + np.prod([va for _, _, va in vals], axis=0)
        return f, df, 4.0 * self.ncoef * _EPS * fa


def _off_diagonal(x: np.ndarray, fill: float) -> np.ndarray:
    """``x_i - x_j`` for every plant, shape (k, m, m), with ``fill`` on the diagonal."""
    d = x[:, :, None] - x[:, None, :]
    m = x.shape[1]
    d[:, np.arange(m), np.arange(m)] = fill
    return d


def _separate(x: np.ndarray) -> np.ndarray:
    """Move points that (numerically) coincide with an earlier one apart by ~1.5e-8 relative."""
    m = x.shape[1]
    near = np.abs(_off_diagonal(x, np.inf)) <= 4 * _EPS * np.maximum(np.abs(x)[:, :, None], np.abs(x)[:, None, :])
    dup = np.any(np.triu(near, 1), axis=1)
    nudge = 2.0 ** -26 * np.maximum(np.abs(x), 2.0 ** -26) * np.exp(1j * (0.5 + 2.4 * np.arange(m)))
    return np.where(dup, x + nudge, x)


def _inclusion_radii(cp: _CharPoly, x: np.ndarray) -> np.ndarray:
    """Radii ``m |W_i|`` of discs about distinct points ``x_i`` (k, m = degree) that enclose the roots.

    Weierstrass corrections ``W_i = f(x_i) / (lead prod_{j != i} (x_i - x_j))``
    (Lagrange interpolation at the ``x_i``) give ``f(s) = lead prod_j (s - x_j)
    (1 + sum_i W_i / (s - x_i))``, so the roots of ``f`` are the eigenvalues of
    ``diag(x) - W 1^T`` and Gerschgorin's theorem puts them in the discs
    ``|s - x_i| <= m |W_i|``, a connected union of ``q`` discs apart from the
    others holding exactly ``q`` roots (Braess & Hadeler 1973, Carstensen 1991).
    ``|f(x_i)|`` is replaced by ``|computed f| + rounding bound``, so the
    discs only grow and the statement stays true.  Non-finite radii become inf.
    """
    f, _, e = cp.evaluate(x)
    logd = np.sum(np.log(np.abs(_off_diagonal(x, 1.0))), axis=2)
    w = np.exp(np.log(np.abs(f) + e) - np.log(np.abs(cp.lead))[:, None] - logd)
    r = cp.degree * w * (1.0 + 4.0 * (cp.degree + 4) * _EPS)
    return np.where(np.isfinite(r) & np.isfinite(x), r, np.inf)


def _components(x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Connected components of the discs ``(x_i, r_i)``: ``conn[:, i, j]`` (k, m, m) if discs i and j
    lie in one component (transitive closure of the overlaps by repeated squaring)."""
    m = x.shape[1]
    conn = (np.abs(_off_diagonal(x, 0.0)) <= r[:, :, None] + r[:, None, :]) | np.eye(m, dtype=bool)
    for _ in range(max(m, 1).bit_length() + 1):
        new = conn @ conn
        if np.array_equal(new, conn):
            break
        conn = new
    return conn


def _reach(conn: np.ndarray, x: np.ndarray, r: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Error bound of every reported pole ``y_i``: the largest ``|y_i - x_j| + r_j`` over the component of disc i.

    The ``q`` discs of a component hold ``q`` roots of ``f`` (see
    :func:`_inclusion_radii`), each within ``bound_i`` of *every* ``y_i`` of
    the component, whatever the ``y_i``: so the reported poles may be any
    estimates, and the bound also holds at (nearly) multiple roots, where a
    first-order Newton bound ``|f| / |f'|`` is meaningless.
    """
    reach = np.abs(y[:, :, None] - x[:, None, :]) + r[:, None, :]
    bound = np.max(np.where(conn, reach, 0.0), axis=2)
    return np.where(np.isfinite(bound), bound, np.inf)


def _centres(x: np.ndarray, conn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Size and centre of the cluster (component) of every point, each (k, m)."""
    size = conn.sum(axis=2)
    return size, np.sum(np.where(conn, x[:, None, :], 0.0), axis=2) / size


def _spread_clusters(cp: _CharPoly, x: np.ndarray, conn: np.ndarray) -> np.ndarray:
    """Each cluster of ``q >= 2`` points replaced by a regular q-gon about its centre ``c``.

    Its radius ``rho = ((|f(c)| + e(c)) / (|lead| prod_{j outside} |c - x_j|))^(1/q)``
    (``lead prod_outside`` estimates ``f^(q)(c) / q!``) is the distance from
    ``c`` of the cluster's roots if they nearly coincide, and at least where
    ``|f|`` rises above the evaluation error ``e``.  As starting points of the
    iteration the q-gon reaches roots far from poor eigenvalues (a complex
    pair returned as two real eigenvalues; eigenvalues stuck at open-loop
    poles); as disc centres it gives discs of radius ~ ``m rho``, i.e. the
    classical ``(q! (|f| + e) / |f^(q)|)^(1/q)`` accuracy of a q-fold root,
    where points closer together than that (eigenvalues of a multiple pole
    are often more accurate than the polynomial can certify) would give huge
    Weierstrass corrections.
    """
    size, centre = _centres(x, conn)
    f, _, e = cp.evaluate(centre)
    far = np.where(conn, 0.0, np.log(np.abs(centre[:, :, None] - x[:, None, :])))
    rho = np.exp((np.log(np.abs(f) + e) - np.log(np.abs(cp.lead))[:, None] - np.sum(far, axis=2)) / size)
    rank = np.sum(np.tril(conn, -1), axis=2)
    pts = centre + rho * np.exp(1j * (2 * np.pi * rank / size + 0.3))
    return np.where((size > 1) & np.isfinite(pts), pts, x)


def _turn_clusters(x: np.ndarray, conn: np.ndarray) -> np.ndarray:
    """Each cluster (component of >= 2 discs) turned by ``_CLUSTER_TURN`` about its centre.

    The fallback start where a cluster's q-gon radius is not finite: turning
    breaks the conjugate symmetry of real starting points (the iteration on a
    real polynomial would otherwise never leave the real axis, so two real
    eigenvalues could not become the complex pair they approximate).
    """
    size, centre = _centres(x, conn)
    return np.where(size > 1, centre + (x - centre) * np.exp(1j * _CLUSTER_TURN), x)


def _aberth_step(cp: _CharPoly, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``f(x)``, its rounding bound and the Aberth-Ehrlich step ``f / (f' - f sum_{j != i} 1 / (x_i - x_j))``."""
    f, df, e = cp.evaluate(x)
    return f, e, f / (df - f * np.sum(1.0 / _off_diagonal(x, np.inf), axis=2))


def _aberth(cp: _CharPoly, x: np.ndarray, maxit: int, final: int = 2) -> np.ndarray:
    """Simultaneous Aberth-Ehrlich iteration (Newton's method with implicit deflation of the other roots).

    A root stops once its step is at the rounding level or its residual
    below the evaluation error bound; only plants with a moving root are
    evaluated.  ``final`` more steps are then taken by every root whose step
    is small against its distance to the others (simple roots: the error
    bound is pessimistic, and these steps reach their last digits), each
    kept only if it lowers that root's residual.
    """
    x = x.copy()
    active = np.isfinite(x)
    for _ in range(maxit):
        rows = np.flatnonzero(np.any(active, axis=1))
        if rows.size == 0:
            break
        z = x[rows]
        f, e, step = _aberth_step(cp.rows(rows), z)
        go = active[rows] & np.isfinite(step) & (np.abs(f) > e)
        z = _separate(np.where(go, z - np.where(go, step, 0.0), z))  # large steps can merge close points
        x[rows] = z
        active[rows] = go & (np.abs(step) > 2 * _EPS * np.abs(z))
    best, best_f = x, np.full(x.shape, np.inf)
    for _ in range(final + 1):
        f, _, step = _aberth_step(cp, x)
        better = np.abs(f) < best_f
        best, best_f = np.where(better, x, best), np.where(better, np.abs(f), best_f)
        sep = np.min(np.abs(_off_diagonal(x, np.inf)), axis=2) if x.shape[1] > 1 else np.full(x.shape, np.inf)
        x = np.where(np.isfinite(step) & (np.abs(step) < 0.1 * sep), x - step, x)
    return best


def _score(y: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Per plant, the sum of the logarithms of the relative error bounds (to choose between
    candidate pole sets: every pole counts, not only the worst)."""
    return np.sum(np.log(np.maximum(bound, 2.0 ** -1074) / np.maximum(np.abs(y), 2.0 ** -40)), axis=1)


def _pick_estimates(sets: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Per plant, the candidate pole set ``(points, radii)`` whose own inclusion discs are the
    smallest (:func:`_score` of the radii: a component's bound cannot tell estimates apart), and
    the components of its discs: ``(points, conn)``."""
    best = None
    for x, r in sets:
        cand = (x, r, _score(x, r))
        if best is not None:
            better = cand[2] < best[2]
            cand = tuple(np.where(better.reshape((-1,) + (1,) * (c.ndim - 1)), c, o) for c, o in zip(cand, best))
        best = cand
    return best[0], _components(best[0], best[1])


def _tightest_discs(discs: list[tuple[np.ndarray, np.ndarray]], y: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per plant, the inclusion discs ``(centres, radii)`` giving the estimates ``y`` the tightest
    bounds (:func:`_reach`): ``(bound, centres, radii, conn)``."""
    best = None
    for x, r in discs:
        conn = _components(x, r)
        b = _reach(conn, x, r, y)
        cand = (b, x, r, conn, _score(y, b))
        if best is not None:
            better = cand[4] < best[4]
            cand = tuple(np.where(better.reshape((-1,) + (1,) * (c.ndim - 1)), c, o) for c, o in zip(cand, best))
        best = cand
    return best[:4]


def _cluster_centres(y: np.ndarray, x: np.ndarray, r: np.ndarray, conn: np.ndarray, lam: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Size, centre and spread of the component of every disc.

    From the eigenvalues ``lam`` in its discs if there are as many as discs
    (a backward-stable eigensolver keeps the mean of a cluster, a
    well-conditioned quantity, accurate), else from the estimates ``y`` of
    the component; the spread is the largest distance of those from the centre.
    """
    size, centre = _centres(y, conn)
    spread = np.max(np.where(conn, np.abs(y[:, None, :] - centre[:, :, None]), 0.0), axis=2)
    inside = np.abs(lam[:, :, None] - x[:, None, :]) <= r[:, None, :]     # (k, eigenvalue, disc)
    own = conn @ np.swapaxes(inside, 1, 2)                                # (k, disc i, eigenvalue)
    n_own = own.sum(axis=2)
    mean = np.sum(np.where(own, lam[:, None, :], 0.0), axis=2) / np.maximum(n_own, 1)
    eig_spread = np.max(np.where(own, np.abs(lam[:, None, :] - mean[:, :, None]), 0.0), axis=2)
    use = n_own == size
    return size, np.where(use, mean, centre), np.where(use, eig_spread, spread)


def _merge_unresolved(cp: _CharPoly, y: np.ndarray, x: np.ndarray, r: np.ndarray, conn: np.ndarray,
                      lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Report an unresolved cluster as a multiple pole at its centre; returns the poles and their bounds.

    A cluster (:func:`_cluster_centres`) spread less than a quarter of its
    noise radius ``(e(c) / (|lead| prod_outside |c - y_j|))^(1/q)`` is rounding
    noise about a (nearly) multiple root: its centre is the better estimate
    of each of its poles, and keeps a tiny stable cluster near the imaginary
    axis from being reported on the wrong side of it.  (Wider clusters are
    distinct roots the pessimistic rounding bound cannot separate, e.g. a
    high-order plant given by its coefficients: their estimates stay.)  The
    bounds (:func:`_reach`) hold for any estimate.
    """
    size, centre, spread = _cluster_centres(y, x, r, conn, lam)
    _, _, e = cp.evaluate(centre)
    far = np.where(conn, 0.0, np.log(np.abs(centre[:, :, None] - y[:, None, :])))
    noise = np.exp((np.log(e) - np.log(np.abs(cp.lead))[:, None] - np.sum(far, axis=2)) / size)
    merge = (size > 1) & np.isfinite(centre) & (spread <= 0.25 * noise)
    y = np.where(merge, centre, y)
    return y, _reach(conn, x, r, y)


def _polish(lam: np.ndarray, factors: list[tuple[np.ndarray, ...]], iters: int = _ABERTH_MAXIT
            ) -> tuple[np.ndarray, np.ndarray]:
    """Refine the eigenvalues ``lam`` (k, m) to the roots of ``f = sum_t prod_b p_tb`` and bound their errors.

    ``factors`` lists the terms of the characteristic function, e.g.
    ``[(d_G, d_P), (n_G, n_P)]``; each block polynomial is evaluated on its
    own (the product is never expanded).  In a power-of-two frequency scale
    per plant: coincident eigenvalues are moved apart, the clusters of their
    inclusion discs replaced by q-gons (:func:`_spread_clusters`) and all
    poles refined together (:func:`_aberth`).  Per plant, the eigenvalues or
    the refined poles are reported, whichever have the smaller inclusion
    discs (:func:`_inclusion_radii`, :func:`_pick_estimates`); the bounds
    (:func:`_reach`) come from the tightest of those discs and of discs about
    the reported clusters spread out (:func:`_tightest_discs`); an unresolved cluster
    is reported as a multiple pole at its centre (:func:`_merge_unresolved`).
    A pole whose imaginary part is below its bound is reported real (bound
    grown by ``|Im|``).  Returns the poles and their error bounds (``inf``:
    none).
    """
    with np.errstate(all="ignore"):
        mx = np.max(np.abs(lam), axis=1)
        scale = np.where(np.isfinite(mx) & (mx > 0), 2.0 ** np.round(np.log2(mx)), 1.0)
        cp = _CharPoly.build(factors, scale)
        x0 = _separate(lam / scale[:, None])
        r0 = _inclusion_radii(cp, x0)
        conn0 = _components(x0, r0)
        x1 = _separate(_aberth(cp, _spread_clusters(cp, _turn_clusters(x0, conn0), conn0), iters))
        discs = [(x0, r0), (x1, _inclusion_radii(cp, x1))]
        y, conn_y = _pick_estimates(discs)
        if np.any(conn_y.sum(axis=2) > 1):
            xs = _spread_clusters(cp, y, conn_y)
            discs.append((xs, _inclusion_radii(cp, xs)))
        bound, x, r, conn = _tightest_discs(discs, y)
        if np.any(conn.sum(axis=2) > 1):
            y, bound = _merge_unresolved(cp, y, x, r, conn, x0)
        real = np.abs(y.imag) <= bound
        y, bound = np.where(real, y.real + 0j, y), np.where(real, bound + np.abs(y.imag), bound)
    return y * scale[:, None], bound * scale[:, None]


def _eig_poles(rows: list, nc: np.ndarray, dc: np.ndarray, pade_order: int
               ) -> tuple[list[np.ndarray], list[np.ndarray], list[int]]:
    """Closed-loop poles of every row (num, den, delay) with the controller (nc, dc).

    Returns (poles, error bounds, ill-posed indices).  Plants of equal state
    dimension are stacked and their closed-loop matrices go through one
    ``eigvals`` call; the eigenvalues are then polished (:func:`_polish`).
    """
    ctrl = _realize(nc[None, :], dc[None, :])
    ctrl1 = (ctrl[0][0], ctrl[1][0], ctrl[2][0], float(ctrl[3][0]))
    n = len(rows)
    poles: list[np.ndarray] = [np.empty(0, dtype=complex)] * n
    bounds: list[np.ndarray] = [np.empty(0)] * n
    ill: list[int] = []
    groups: dict[tuple[int, int], list[int]] = {}
    for j, (num, den, tau) in enumerate(rows):
        groups.setdefault((den.size - 1, pade_order if tau > 0 else 0), []).append(j)
    for (deg, nd), idx in groups.items():
        num = np.stack([np.concatenate([np.zeros(deg + 1 - rows[j][0].size), rows[j][0]]) for j in idx])
        den = np.stack([rows[j][1] for j in idx])
        plant = _realize(num, den)
        pn = pd = None
        if nd:
            pn, pd = (np.stack(x) for x in zip(*(pade_coefficients(rows[j][2], nd) for j in idx)))
            plant = _series(_realize(pn, pd), plant)
        loop_d = plant[3] * ctrl1[3]
        bad = np.abs(1.0 + loop_d) <= 1e-12 * np.maximum(1.0, np.abs(loop_d))
        ill.extend(j for j, b in zip(idx, bad) if b)
        good = ~bad
        if not np.any(good):
            continue
        gidx = [j for j, g in zip(idx, good) if g]
        A = _feedback_matrices(tuple(x[good] for x in plant), ctrl1)
        if A.shape[1] == 0:
            continue
        ev = np.linalg.eigvals(A).astype(complex)
        if nd:
            factors = [(dc, den[good], pd[good]), (nc, num[good], pn[good])]
        else:
            factors = [(dc, den[good]), (nc, num[good])]
        ev, eb = _polish(ev, factors)
        for r, j in enumerate(gidx):
            poles[j] = ev[r]
            bounds[j] = eb[r]
    return poles, bounds, sorted(ill)


# ------------------------------------------------------------------ Nyquist
def _axis_roots(roots: np.ndarray) -> tuple[int, list[float], np.ndarray]:
    """Split roots: (# strictly in the RHP, list of omega0 > 0 of roots on the +j axis, all nonzero magnitudes)."""
    if roots.size == 0:
        return 0, [], np.empty(0)
    mag = np.abs(roots)
    on_axis = np.abs(roots.real) <= _AXIS_RTOL * mag
    rhp = int(np.sum((roots.real > 0) & ~on_axis))
    w0 = sorted(float(r.imag) for r in roots[on_axis] if r.imag > 0)
    return rhp, w0, mag[mag > 0]


def _cluster(values: list[float], rtol: float = 1e-6) -> list[tuple[float, int]]:
    out: list[list[float]] = []
    for v in sorted(values):
        if out and abs(v - out[-1][0]) <= rtol * max(abs(v), 1e-300):
            out[-1][1] += 1
        else:
            out.append([v, 1])
    return [(float(a), int(b)) for a, b in out]


def _trailing_zeros(c: np.ndarray) -> tuple[int, np.ndarray]:
    c = _strip(c)
    if not np.any(c):
        return 0, c
    r = c.size - 1 - int(np.flatnonzero(c)[-1])
    return r, c[:c.size - r] if r else c


def _gain_one_frequency(eval_loop: Callable[[np.ndarray], np.ndarray], lo: float, hi: float) -> float:
    """Highest frequency in [lo, hi] where |L| >= 1 on a log grid (0 if never)."""
    w = np.logspace(np.log10(lo), np.log10(hi), 3000)
    mag = np.abs(eval_loop(w))
    hit = np.flatnonzero(mag >= 1.0)
    return float(w[hit[-1]]) if hit.size else 0.0


class _LoopData:
    """Open-loop facts of one plant with the controller (for Nyquist and the Padé order)."""

    def __init__(self, num_p: np.ndarray, den_p: np.ndarray, tau: float, nc: np.ndarray, dc: np.ndarray):
        self.np_, self.dp, self.tau, self.nc, self.dc = num_p, den_p, tau, nc, dc
        r_dp, dp0 = _trailing_zeros(den_p)
        r_dc, dc0 = _trailing_zeros(dc)
        r_np, np0 = _trailing_zeros(num_p)
        r_nc, nc0 = _trailing_zeros(nc)
        self.zero_loop = not (np.any(num_p) and np.any(nc))
        rd = [np.roots(dp0) if dp0.size > 1 else np.empty(0), np.roots(dc0) if dc0.size > 1 else np.empty(0)]
        rn = [np.roots(np0) if np0.size > 1 and np.any(np0) else np.empty(0),
              np.roots(nc0) if nc0.size > 1 and np.any(nc0) else np.empty(0)]
        droots = np.concatenate(rd)
        nroots = np.concatenate(rn)
        self.p_ol, w_d, mag_d = _axis_roots(droots)
        _, w_n, mag_n = _axis_roots(nroots)
        # self.p_ol: RHP open-loop poles, including any cancelled by zeros (they stay closed-loop poles)
        nz0 = (r_np + r_nc) if not self.zero_loop else 0
        self.r0 = max(r_dp + r_dc - nz0, 0)
        self.zero_at_origin = nz0 > r_dp + r_dc  # L(0) = 0
        self.hidden = min(r_dp + r_dc, nz0)  # modes at s = 0 cancelled between G and P
        # the gain of the lowest-order term at s -> 0 (for the start of the contour)
        if self.zero_loop:
            self.k0 = 0.0
        else:
            self.k0 = float(np0[-1] * nc0[-1] / (dp0[-1] * dc0[-1]))
        self.axis: list[tuple[float, int]] = []
        dcl, ncl = _cluster(w_d), _cluster(w_n)
        for w0, md in dcl:
            mn = sum(m for w, m in ncl if abs(w - w0) <= 1e-6 * w0) if not self.zero_loop else 0
            if md > mn:
                self.axis.append((w0, md - mn))
            self.hidden += min(md, mn)
        self.scales = np.concatenate([mag_d, mag_n, [1.0 / tau] if tau > 0 else []])
        self.light = [(abs(r.imag), abs(r.real) / abs(r)) for r in np.concatenate([droots, nroots])
                      if r.imag > 0 and abs(r.real) < 0.1 * abs(r)]
        # loop value at infinity (rational part)
        dl = nc[0] / dc[0] if nc.size == dc.size else 0.0
        dpp = num_p[0] / den_p[0] if num_p.size == den_p.size else 0.0
        self.d_inf = float(dl * dpp)

    def loop(self, w: np.ndarray, delay: bool = True) -> np.ndarray:
        s = 1j * np.asarray(w, dtype=float)
        with np.errstate(all="ignore"):
            val = np.polyval(self.nc, s) / np.polyval(self.dc, s) * np.polyval(self.np_, s) / np.polyval(self.dp, s)
            if delay and self.tau > 0:
                val = val * np.exp(-s * self.tau)
        return val

    def frequency_range(self, w_lo: float, w_hi: float) -> tuple[float, float]:
        sc = self.scales[np.isfinite(self.scales) & (self.scales > 0)]
        lo = min([w_lo] + list(sc)) * 1e-3
        hi = max([w_hi] + list(sc)) * 1e3
        if self.r0 > 0 and self.k0 != 0:
            lo = min(lo, (abs(self.k0) / 1e3) ** (1.0 / self.r0))
        return lo, hi


def _nyquist_rhp(ld: _LoopData, w_lo: float, w_hi: float) -> tuple[int | None, str]:
    """Closed-loop poles in the closed RHP by the Nyquist criterion (None if inconclusive), and a note.

    The upper half of the Nyquist contour (indented to the right of the
    open-loop poles on the imaginary axis) is traversed with an adaptively
    refined grid; the phase change of ``1 + L`` over it is ``pi (P - Z)`` by
    the argument principle (conjugate symmetry gives the lower half).
    """
    if ld.zero_loop:  # the closed-loop poles are the open-loop ones
        return ld.p_ol + ld.r0 + sum(r for _, r in ld.axis), "zero loop"
    if ld.tau > 0 and ld.d_inf != 0:
        return None, "neutral-type loop (biproper with a delay): Nyquist count not attempted"
    lo, hi = ld.frequency_range(w_lo, w_hi)
    base = np.logspace(np.log10(lo), np.log10(hi), int(np.ceil(200 * np.log10(hi / lo))) + 1)
    extra = []
    for w0, z in ld.light:
        z = max(z, 1e-9)
        extra.append(w0 * (1.0 + z * np.linspace(-30, 30, 121)))
        extra.append(w0 * (1.0 + np.array([-1, 1])[:, None] * np.logspace(-9, -1, 33)[None, :]).ravel())
    if ld.tau > 0:
        wg = _gain_one_frequency(lambda w: 2.0 * ld.loop(w, delay=False), lo, hi)
        if wg > 0:
            npts = min(int(np.ceil(1.5 * wg * ld.tau / 0.1)) + 2, 400_000)
            extra.append(np.linspace(lo, 1.5 * wg, npts))
    w = np.concatenate([base] + extra) if extra else base
    w = np.unique(w[(w > 0) & (w >= lo) & (w <= hi)])
    for w0, _ in ld.axis:  # never evaluate on an axis pole
        w = w[np.abs(w - w0) > 1e-12 * w0]
    f = 1.0 + ld.loop(w)
    for _ in range(10):
        ok = np.isfinite(f)
        if not np.all(ok):
            w, f = w[ok], f[ok]
        d = np.angle(f[1:] / f[:-1])
        big = np.abs(d) > np.pi / 4
        for w0, _ in ld.axis:
            k = np.searchsorted(w, w0)
            if 0 < k < w.size:
                big[k - 1] = False
        if not np.any(big) or w.size > 2_000_000:
            break
        i = np.flatnonzero(big)
        t = np.linspace(0, 1, 9)[1:-1]
        new = (w[i, None] * (w[i + 1, None] / w[i, None]) ** t[None, :]).ravel()
        w2 = np.concatenate([w, new])
        order = np.argsort(w2)
        w = w2[order]
        f = np.concatenate([f, 1.0 + ld.loop(new)])[order]
    for w0, _ in ld.axis:  # the indentation argument needs |L| large on both sides of the pole
        k = np.searchsorted(w, w0)
        if 0 < k < w.size and min(abs(f[k - 1] - 1.0), abs(f[k] - 1.0)) < _AXIS_POLE_MIN_GAIN:
            return None, (f"open-loop pole at {w0:.6g}j taken to be on the imaginary axis, but |L| stays "
                          "small next to it (a pole just off the axis?)")
    d = np.angle(f[1:] / f[:-1])
    if np.any(np.abs(d) > np.pi / 2):
        worst = np.abs(d)
        for w0, _ in ld.axis:
            k = np.searchsorted(w, w0)
            if 0 < k < w.size:
                worst[k - 1] = 0
        if np.any(worst > np.pi / 2):
            return None, "phase of 1+L not resolved (closed-loop pole on or very near the imaginary axis?)"
    for w0, r in ld.axis:
        k = np.searchsorted(w, w0)
        if 0 < k < w.size:
            d[k - 1] = _principal(d[k - 1] + r * np.pi) - r * np.pi
    total = float(np.sum(d))
    if ld.r0 == 0:
        f0 = 1.0 + (0.0 if ld.zero_at_origin else ld.k0)  # L(0) from the reduced polynomials
        if abs(f0) <= 1e-12:
            return None, "1 + L(0) = 0: closed-loop pole at s = 0"
        theta0 = 0.0 if f0 > 0 else np.pi
        total += float(_principal(np.angle(f[0]) - theta0))
    else:
        theta0 = 0.0 if ld.k0 > 0 else np.pi
        target = theta0 - ld.r0 * np.pi / 2
        total += -ld.r0 * np.pi / 2 + float(_principal(np.angle(f[0]) - target))
    f_inf = 1.0 + ld.d_inf
    if f_inf == 0:
        return None, "1 + L(inf) = 0"
    total += float(_principal(np.angle(f_inf / f[-1])))
    wind = total / np.pi
    n_int = int(round(wind))
    if abs(wind - n_int) > 0.05:
        return None, f"non-integer winding {wind:.3f}"
    z = ld.p_ol - n_int + ld.hidden
    if z < 0:
        return None, f"inconsistent count (Z = {z})"
    return z, f"{w.size} frequencies"




# ------------------------------------------------------------------ family verdicts
@dataclass(frozen=True, eq=False)
class FamilyStability:
    """Closed-loop stability of every plant of a family with one controller.

    Attributes
    ----------
    status : tuple of (bool or None)
        Per plant: ``True`` proven stable, ``False`` unstable (or ill-posed),
        ``None`` undecided (no usable model, Padé/Nyquist disagreement, ...).
    max_real_pole : ndarray, shape (n_plants,)
        Largest real part of each plant's closed-loop poles (``nan`` without a model).
    poles : tuple of ndarray
        The closed-loop poles of every plant (empty without a model).
    ill_posed, improper, delay_plants, disagreements : tuple of int
    pade_order : int or None
        Padé order used for the delays (None: no delay).
    nyquist_rhp : ndarray, shape (n_plants,)
        Closed right-half-plane poles by the Nyquist count (``nan`` where not run).
    notes : tuple of str
    pole_bounds : tuple of ndarray
        An error bound of every pole in ``poles`` (see :func:`_polish`):
        the closed-loop poles are within these distances of the reported
        ones (``inf``: no bound).
    """

    status: tuple
    max_real_pole: np.ndarray
    poles: tuple
    ill_posed: tuple = ()
    improper: tuple = ()
    delay_plants: tuple = ()
    disagreements: tuple = ()
    pade_order: int | None = None
    nyquist_rhp: np.ndarray = field(default_factory=lambda: np.empty(0))
    notes: tuple = ()
    pole_bounds: tuple = ()

    @property
    def unstable(self) -> tuple[int, ...]:
        """Plants whose closed loop is unstable (or ill-posed)."""
        return tuple(j for j, s in enumerate(self.status) if s is False)

    @property
    def unproven(self) -> tuple[int, ...]:
        """Plants whose stability could not be decided."""
        return tuple(j for j, s in enumerate(self.status) if s is None)


def _delay_pade_order(rows: Sequence[tuple], delay_plants: Sequence[int], nc: np.ndarray, dc: np.ndarray,
                      pade_order: int | None, w_lo: float, w_hi: float, notes: list) -> int | None:
    """The Padé order for the delays: given, or the smallest with <= 1 deg phase error up to
    three times the highest gain-one frequency of the delayed loops (one vectorized scan)."""
    if not delay_plants:
        return None
    if pade_order is not None:
        if int(pade_order) < 1:
            raise InputError(f"pade_order must be >= 1, got {pade_order!r}")
        return int(pade_order)
    taus = np.array([rows[j][2] for j in delay_plants])
    lo = min(w_lo, 1.0 / taus.max()) * 1e-3
    hi = max(w_hi, 1.0 / taus.min()) * 1e3
    w = np.logspace(np.log10(lo), np.log10(hi), 3000)
    s = 1j * w
    with np.errstate(all="ignore"):
        g = np.abs(np.polyval(nc, s) / np.polyval(dc, s))
        mag = np.stack([g * np.abs(np.polyval(rows[j][0], s) / np.polyval(rows[j][1], s)) for j in delay_plants])
    above = mag >= 1.0
    last = np.where(above.any(axis=1), w.size - 1 - np.argmax(above[:, ::-1], axis=1), -1)
    wg = np.where(last >= 0, w[np.maximum(last, 0)], 0.0)
    x_max = float(np.max(_PADE_FACTOR * wg * taus))
    order, err = _choose_pade_order(x_max)
    if err > _PADE_TOL_DEG:
        notes.append(f"Padé order {order} has a {err:.2g} deg phase error up to omega*tau = "
                     f"{x_max:.3g}: the Padé stability verdict is approximate")
    return order


def _nyquist_plants(rows: Sequence[tuple], ok_rows: Sequence[int], nyquist: bool | None,
                    max_re: np.ndarray) -> list[int]:
    """Plants for the Nyquist cross-check: every one (True), none (False), or (None) the delayed
    plants whose Padé closed loops are nearest to instability (at most ``_NYQUIST_DELAYED``)."""
    if nyquist is True:
        return list(ok_rows)
    if nyquist is False:
        return []
    delayed = [j for j in ok_rows if rows[j][2] > 0]
    if len(delayed) <= _NYQUIST_DELAYED:
        return delayed
    mr = np.where(np.isnan(max_re[delayed]), np.inf, max_re[delayed])
    return sorted(int(delayed[i]) for i in np.argsort(-mr)[:_NYQUIST_DELAYED])


def family_stability(rows: Sequence[tuple], controller: tuple[np.ndarray, np.ndarray], *, w_lo: float = 1.0,
                     w_hi: float = 1.0, pade_order: int | None = None, nyquist: bool | None = None
                     ) -> FamilyStability:
    """Closed-loop stability of plants ``rows = [(num, den, delay), ...]`` with one controller.

    Every plant's poles come with error bounds (:func:`_polish`).  The verdict
    agrees with them: ``True`` if every ``Re p + bound < 0``; ``False`` if some
    ``Re p >= 0`` (a pole on the imaginary axis is not asymptotically
    stable), or the loop is ill-posed; otherwise (all real parts negative, a
    bound reaching the axis) the Nyquist count decides (0: stable, > 0:
    unstable) or, if inconclusive, the plant is undecided (``None``) with a
    note naming the pole and its bound.  A delayed plant whose Nyquist count
    disagrees with its Padé eigenvalues is undecided.

    Parameters
    ----------
    rows : sequence of (num, den, delay)
        Plant models, coefficients highest power first.
    controller : (num, den)
        Controller coefficients (proper).
    w_lo, w_hi : float
        Reference band (rad/s) for the Nyquist contour and the Padé order.
    pade_order : int, optional
        Padé order of the delays (default: chosen from the loop bandwidth).
    nyquist : bool, optional
        Nyquist cross-check for every plant (True), none (False), or (None)
        the delayed plants, the 24 nearest to instability (by their Padé
        poles) when there are more.  The tie-breaking count above is run
        whenever it is needed.

    Returns
    -------
    FamilyStability

    Examples
    --------
    >>> fs = family_stability([(np.array([1.0]), np.array([1.0, -1.0]), 0.0)], (np.array([2.0]), np.array([1.0])))
    >>> fs.status, float(fs.max_real_pole[0]), bool(fs.pole_bounds[0][0] < 1e-13)
    ((True,), -1.0, True)

    A double pole with a negligible controller gain is a cluster; its bound
    is about the square root of the rounding level, not infinite:

    >>> fs = family_stability([(np.array([1.0]), np.array([1.0, 2.0, 1.0]), 0.0)],
    ...                       (np.array([1e-20]), np.array([1.0])))
    >>> fs.status, bool(np.all(np.abs(fs.poles[0] + 1) < 1e-6)), bool(fs.pole_bounds[0].max() < 1e-5)
    ((True,), True, True)
    """
    nc, dc = controller
    n = len(rows)
    notes: list[str] = []
    improper = [j for j, r in enumerate(rows) if r[0].size > r[1].size]
    delay_plants = [j for j, r in enumerate(rows) if r[2] > 0]
    if improper:
        notes.append(f"plants {_index_list(improper)} are improper and cannot be realized: stability not decided")
    ok_rows = [j for j in range(n) if j not in set(improper)]
    used_pade = _delay_pade_order(rows, [j for j in delay_plants if j in set(ok_rows)], nc, dc, pade_order,
                                  w_lo, w_hi, notes)
    poles, pbounds, ill = _eig_poles([rows[j] for j in ok_rows], nc, dc, used_pade or 2)
    ev = _EigenVerdicts.of(rows, ok_rows, poles, pbounds, {ok_rows[i] for i in ill}, nc, dc)
    check_nyq = _nyquist_plants(rows, ok_rows, nyquist, ev.max_re)
    loopdata = {j: _LoopData(rows[j][0], rows[j][1], rows[j][2], nc, dc) for j in check_nyq}
    nyq = np.full(n, np.nan)
    _tie_break(ev, rows, nc, dc, loopdata, w_lo, w_hi, nyq, notes)
    disagree = _cross_check(ev, rows, [j for j in check_nyq if j not in ev.straddle], loopdata, w_lo, w_hi,
                            nyq, notes)
    if used_pade is not None:
        n_chk = sum(1 for j in check_nyq if rows[j][2] > 0)
        notes.append(f"delays of {len(delay_plants)} plants replaced by order-{used_pade} Padé approximants "
                     "for the eigenvalues" + ("" if not n_chk else
                                              f", cross-checked by a Nyquist count for {n_chk} of them"
                                              + (" (those nearest to instability)" if n_chk < len(delay_plants)
                                                 else "")))
    return FamilyStability(tuple(ev.status), ev.max_re, tuple(ev.poles), tuple(sorted(set(ev.ill_posed))),
                           tuple(improper), tuple(delay_plants), tuple(disagree), used_pade, nyq, tuple(notes),
                           tuple(ev.bounds))


def _pole_verdicts(poles: list[np.ndarray], bounds: list[np.ndarray]) -> tuple[list, np.ndarray]:
    """Per plant, from its poles and their error bounds: True if every ``Re p + bound < 0``;
    False if some ``Re p >= 0`` (a pole on the imaginary axis is not asymptotically stable);
    None otherwise (a pole with negative real part within its error bound of the axis: for the
    Nyquist count).  Also the largest real parts (``-inf`` without poles)."""
    sizes = np.array([p.size for p in poles], dtype=int)
    unstable, stable = np.zeros(sizes.size, bool), np.ones(sizes.size, bool)
    max_re = np.full(sizes.size, -np.inf)
    full = sizes > 0
    if np.any(full):
        re = np.concatenate([p.real for p in poles])
        b = np.concatenate(bounds)
        at = (np.cumsum(sizes) - sizes)[full]
        unstable[full] = np.logical_or.reduceat(re >= 0, at)
        stable[full] = np.logical_and.reduceat(re + b < 0, at)
        max_re[full] = np.maximum.reduceat(re, at)
    return [False if u else True if s else None for u, s in zip(unstable, stable)], max_re


@dataclass
class _EigenVerdicts:
    """Per-plant verdicts of the eigenvalue route (mutable: the Nyquist steps update ``status``)."""

    status: list
    poles: list
    bounds: list
    max_re: np.ndarray
    ill_posed: list
    straddle: list

    @classmethod
    def of(cls, rows: Sequence[tuple], ok_rows: Sequence[int], poles: list, pbounds: list, ill: set,
           nc: np.ndarray, dc: np.ndarray) -> "_EigenVerdicts":
        n = len(rows)
        out = cls([None] * n, [np.empty(0, dtype=complex)] * n, [np.empty(0)] * n, np.full(n, np.nan), [], [])
        dc_inf = nc[0] / dc[0] if nc.size == dc.size else 0.0
        verdicts, max_re = _pole_verdicts(poles, pbounds)
        for i, j in enumerate(ok_rows):
            num, den, tau = rows[j]
            dp_inf = num[0] / den[0] if num.size == den.size else 0.0
            if j in ill or (tau > 0 and abs(dc_inf * dp_inf) >= 1.0):  # 1 + L(inf) = 0, or a neutral delay loop
                out.ill_posed.append(j)
                out.status[j] = False
                if j in ill:
                    continue
            out.poles[j], out.bounds[j], out.max_re[j] = poles[i], pbounds[i], max_re[i]
            if out.status[j] is None:
                out.status[j] = verdicts[i]
                if verdicts[i] is None:
                    out.straddle.append(j)
        return out


def _tie_break(ev: _EigenVerdicts, rows: Sequence[tuple], nc: np.ndarray, dc: np.ndarray, loopdata: dict,
               w_lo: float, w_hi: float, nyq: np.ndarray, notes: list) -> None:
    """Decide the plants whose poles all have negative real parts but some error bound reaches
    the imaginary axis by the Nyquist count: 0 stable, > 0 unstable, inconclusive undecided."""
    decided = []
    for j in ev.straddle:
        if j not in loopdata:
            loopdata[j] = _LoopData(rows[j][0], rows[j][1], rows[j][2], nc, dc)
        z, why = _nyquist_rhp(loopdata[j], w_lo, w_hi)
        p, b = ev.poles[j], ev.bounds[j]
        k = int(np.argmax(p.real + b))
        if z is None:
            notes.append(f"plant {j}: pole {complex(p[k]):.6g} has error bound {float(b[k]):.2g}, reaching the "
                         f"imaginary axis, and the Nyquist count is inconclusive ({why}): stability undecided")
            continue
        nyq[j] = z
        ev.status[j] = z == 0
        decided.append(j)
        if z:
            notes.append(f"plant {j}: every pole has a negative real part but pole {complex(p[k]):.6g} is within "
                         f"its error bound {float(b[k]):.2g} of the axis; the Nyquist count finds {z} in the "
                         "closed right half-plane: unstable")
    if decided:
        notes.append(f"plants {_index_list(decided)}: a pole within its error bound of the imaginary axis; "
                     "decided by the Nyquist count")


def _cross_check(ev: _EigenVerdicts, rows: Sequence[tuple], check: Sequence[int], loopdata: dict, w_lo: float,
                 w_hi: float, nyq: np.ndarray, notes: list) -> list[int]:
    """Nyquist count of the plants ``check``; a delayed plant whose count is inconclusive or
    disagrees with its Padé eigenvalues becomes undecided.  Returns the disagreements."""
    disagree = []
    for j in check:
        if j in ev.ill_posed:
            continue
        z, why = _nyquist_rhp(loopdata[j], w_lo, w_hi)
        if z is None:
            if rows[j][2] > 0:
                ev.status[j] = None
                notes.append(f"plant {j}: Nyquist check inconclusive ({why})")
            continue
        nyq[j] = z
        if (z == 0) != bool(ev.status[j]):
            disagree.append(j)
            if rows[j][2] > 0:
                ev.status[j] = None
    if disagree:
        notes.append(f"eigenvalue and Nyquist verdicts disagree for plants {_index_list(disagree)}")
    return disagree


def prefilter_stable(num: np.ndarray, den: np.ndarray) -> bool:
    """Whether a prefilter ``num/den`` is asymptotically stable (eigenvalues of its realization).

    Examples
    --------
    >>> prefilter_stable(np.array([1.0]), np.array([1.0, 1.0])), prefilter_stable(np.array([1.0]), np.array([1.0, -1.0]))
    (True, False)
    """
    A, _, _, _ = _realize(np.asarray(num, float)[None, :], np.asarray(den, float)[None, :])
    ev = np.linalg.eigvals(A[0]) if A.shape[1] else np.empty(0)
    return bool(ev.size == 0 or np.max(ev.real) < -_STAB_RTOL * max(np.max(np.abs(ev)), 1e-300))
