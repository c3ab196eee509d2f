"""Closed-loop stability of an uncertain plant matrix with a diagonal controller.

**Eigenvalues of the interconnection** (:func:`mimo_stability`). For every sampled plant the
plant matrix is realized in state space, each controller ``g_i`` separately (the scaled
controller-canonical form of :mod:`qftopt.verify.stability`), the two are connected in negative
unity feedback (``u = G (r - y)``) and the eigenvalues of the closed-loop state matrix decide:
stable if every real part is below ``-1e3 eps max |lambda|``, unstable if one is ``>= 0`` (a pole
on the axis is not asymptotically stable; or ``I + D_P D_G`` is singular: an ill-posed loop),
undecided in between (a pole within rounding of the axis, on its left: the SISO check polishes
such poles with error bounds and may decide them, this one leaves them undecided).

*Realization of P.* Element-wise realizations would duplicate a pole shared by the elements of a
column (or a row): an unstable shared pole then becomes an uncontrollable (unobservable) unstable
mode and a stabilizable plant would be declared unstable. The plant is therefore realized by
**common denominators**: column ``j`` as one single-input, ``n``-output controller-canonical block
over the product of the *distinct* denominators of its nonzero elements (elements whose monic
denominators agree to ``1e-12`` share one factor), or, dually, row by row (observer form); the
orientation with fewer states is used. For Example 15 (one denominator ``d`` for the four elements)
this is the minimal 4-state realization. What is *not* detected: distinct denominators that share a
factor (``(s - 1)(s + 2)`` and ``(s - 1)(s + 3)`` in one column and in one row), which keeps a
duplicated mode; write such a plant with a common denominator.

*Delays.* An element ``p_ij e^{-tau_ij s}`` enters the eigenvalue check as
``p_ij`` times a diagonal Padé approximant of ``e^{-tau_ij s}`` (its denominator joins the
element's denominator, so elements with equal delay and denominator still share one factor), of
the order the SISO verification would choose for the diagonal loops ``g_j p_jj`` (the smallest
with <= 1 deg phase error up to three times the highest gain-one frequency), or ``pade_order``.
This is for the stability check only; the frequency responses are exact. The verdict for a
delayed plant is cross-checked by the generalized Nyquist criterion (:func:`nyquist_count`, the
winding of ``det(I + P G)(j omega)`` around the origin).

**Zero exclusion over the box** (:func:`det_distance`, :func:`search_det_zero`): a plant of the box
whose closed loop is unstable while the anchor plant's is stable must have, for some parameter
between them, a closed-loop pole crossing the imaginary axis, i.e. ``det(I + P G)(j omega) = 0``
for some ``omega`` in ``[0, inf]`` (the MIMO analogue of the SISO ``1 + L = 0``; for the limits,
``det(I + P G)(inf) = det(I + D_P D_G)``). The search minimizes the normalized distance
``|det(I + P G)| / prod_i (1 + ||row_i(P G)||)`` over (parameters, frequency) from the grid's
smallest values; a zero found is confirmed by the eigenvalues of the plants next to it.

Examples
--------
>>> import control, qftopt as qft
>>> from qftopt.mimo import MatrixPlant
>>> P = MatrixPlant.from_expressions([["1/(s-1)", "0"], ["0", "1/(s+1)"]], {})
>>> st = mimo_stability(P, P.sample("grid"), [control.tf([2], [1]), control.tf([1], [1])])
>>> st.status, round(float(st.max_real_pole[0]), 6), st.n_states
((True,), -1.0, (2,))
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..exceptions import InputError
from ..verify._common import _index_list
from ..verify.stability import _choose_pade_order, _PADE_FACTOR, _PADE_TOL_DEG, _realize, pade_coefficients

__all__ = ["MimoStability", "mimo_stability", "realize_plants", "controller_realization", "closed_loop_matrix",
           "det_distance", "nyquist_count", "choose_pade_order", "DEN_RTOL"]

_STAB_RTOL = 1e3 * np.finfo(float).eps
DEN_RTOL = 1e-12
"""Monic denominators of two elements are one factor when they agree to this (relative)."""


# ------------------------------------------------------------------ polynomial helpers (row-wise)
def _polymul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise product of polynomial rows (k, p) and (k, q)."""
    k = max(a.shape[0], b.shape[0])
    a = np.broadcast_to(a, (k, a.shape[1]))
    b = np.broadcast_to(b, (k, b.shape[1]))
    out = np.zeros((k, a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i:i + b.shape[1]] += a[:, i:i + 1] * b
    return out


def _pad(c: np.ndarray, width: int) -> np.ndarray:
    return c if c.shape[1] == width else np.concatenate([np.zeros((c.shape[0], width - c.shape[1])), c], axis=1)


def _trim(c: np.ndarray) -> np.ndarray:
    """Drop leading columns that are zero in every row (keep one)."""
    nz = np.any(c != 0, axis=0)
    if not nz.any():
        return c[:, -1:]
    return c[:, int(np.argmax(nz)):]


def _monic(den: np.ndarray) -> np.ndarray:
    """Rows divided by their leading nonzero coefficient."""
    lead = den[np.arange(den.shape[0]), np.argmax(den != 0, axis=1)]
    return den / lead[:, None]


def _degree(c: np.ndarray) -> np.ndarray:
    """Degree of every row (-1 for a zero row)."""
    nz = c != 0
    return np.where(nz.any(axis=1), c.shape[1] - 1 - np.argmax(nz, axis=1), -1)


# ------------------------------------------------------------------ Padé order
def choose_pade_order(plant: Any, models: list[list[Any]], controllers: Sequence[tuple], w_lo: float,
                      w_hi: float, pade_order: int | None, notes: list) -> int | None:
    """The Padé order for the element delays: given, or the SISO verification's rule applied to the
    delayed elements ``g_j p_ij`` (the smallest order with <= 1 deg phase error up to three times the
    highest frequency where some ``|g_j p_ij| >= 1``)."""
    taus = [m.delay for row in models for m in row]
    if not any(np.any(t > 0) for t in taus):
        return None
    if pade_order is not None:
        if int(pade_order) < 1:
            raise InputError(f"pade_order must be >= 1, got {pade_order!r}")
        return int(pade_order)
    tmax = max(float(np.max(t)) for t in taus)
    tmin = min(float(np.min(t[t > 0])) for t in taus if np.any(t > 0))
    w = np.logspace(math.log10(min(w_lo, 1.0 / tmax) * 1e-3), math.log10(max(w_hi, 1.0 / tmin) * 1e3), 3000)
    s = 1j * w
    x_max = 0.0
    for i, row in enumerate(models):
        for j, m in enumerate(row):
            d = m.delay > 0
            if not np.any(d):
                continue
            nc, dc = controllers[j]
            with np.errstate(all="ignore"):
                g = np.abs(np.polyval(nc, s) / np.polyval(dc, s))
                num, den = m.num[d], m.den[d]
                mag = g[None, :] * np.abs(_polyval(num, s) / _polyval(den, s))
            above = mag >= 1.0
            last = np.where(above.any(axis=1), w.size - 1 - np.argmax(above[:, ::-1], axis=1), -1)
            wg = np.where(last >= 0, w[np.maximum(last, 0)], 0.0)
            x_max = max(x_max, float(np.max(_PADE_FACTOR * wg * m.delay[d])))
    order, err = _choose_pade_order(x_max)
    if err > _PADE_TOL_DEG:
        notes.append(f"Padé order {order} has a {err:.2g} deg phase error up to omega*tau = {x_max:.3g}: the "
                     "Padé stability verdict is approximate")
    return order


def _polyval(coef: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rows of ``coef`` (k, p) at ``s`` (m,) -> (k, m)."""
    acc = np.zeros((coef.shape[0], s.size), dtype=complex) + coef[:, :1]
    for j in range(1, coef.shape[1]):
        acc = acc * s[None, :] + coef[:, j:j + 1]
    return acc


# ------------------------------------------------------------------ realizations
@dataclass(frozen=True, eq=False)
class Realization:
    """State-space realizations of ``k`` plants of equal state dimension: ``A (k, m, m)``,
    ``B (k, m, n)``, ``C (k, n, m)``, ``D (k, n, n)``; ``plants`` their indices in the family."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    plants: np.ndarray
    orientation: str = "columns"


def _element_rows(models: list[list[Any]], pade: int | None) -> tuple[list[list[np.ndarray]], list[list[np.ndarray]]]:
    """Numerators and denominators (k, .) of every element, the Padé factor of its delay included."""
    n = len(models)
    nums = [[None] * n for _ in range(n)]
    dens = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(n):
            m = models[i][j]
            num, den = np.asarray(m.num, float), np.asarray(m.den, float)
            tau = np.asarray(m.delay, float)
            if pade is not None and np.any(tau > 0):
                # the Padé coefficients are polynomial in tau: build them row-wise
                pn1, pd1 = pade_coefficients(1.0, pade)
                powers = tau[:, None] ** np.arange(pade, -1, -1)[None, :]
                pn, pd = pn1[None, :] * powers, pd1[None, :] * powers
                zero = tau <= 0
                pn[zero] = 0.0
                pn[zero, -1] = 1.0
                pd[zero] = 0.0
                pd[zero, -1] = 1.0
                num, den = _polymul(num, pn), _polymul(den, pd)
            nums[i][j] = _trim(num)
            dens[i][j] = _trim(den)
    return nums, dens


def _column_structure(nums: list, dens: list, n: int, k: int) -> tuple[np.ndarray, list]:
    """Per plant and column, the denominator class of every element (-1 for a zero element) and
    the state count; returns (signature (k, n*n + n*n), list of states per plant)."""
    sig = np.zeros((k, n, n), dtype=int)
    deg = np.zeros((k, n, n), dtype=int)
    states = np.zeros(k, dtype=int)
    for j in range(n):
        width = max(dens[i][j].shape[1] for i in range(n))
        mon = [_pad(_monic(dens[i][j]), width) for i in range(n)]
        zero = [np.all(nums[i][j] == 0, axis=1) for i in range(n)]
        cls = np.full((k, n), -1, dtype=int)
        for i in range(n):
            cls[:, i] = np.where(zero[i], -1, i)
            for i2 in range(i):
                same = np.all(np.abs(mon[i] - mon[i2]) <= DEN_RTOL * np.maximum(np.abs(mon[i]).max(axis=1,
                                                                                                  keepdims=True), 1.0),
                              axis=1)
                take = same & ~zero[i] & ~zero[i2] & (cls[:, i] == i)
                cls[take, i] = cls[take, i2]
        sig[:, :, j] = cls
        for i in range(n):
            d = _degree(dens[i][j])
            deg[:, i, j] = d
            states += np.where(cls[:, i] == i, d, 0)
    return np.concatenate([sig.reshape(k, -1), deg.reshape(k, -1)], axis=1), states


def _realize_columns(nums: list, dens: list, n: int, idx: np.ndarray, cls: np.ndarray) -> tuple:
    """Column-wise common-denominator realization of the plants ``idx`` (one structure ``cls[i, j]``)."""
    k = idx.size
    blocks = []
    for j in range(n):
        reps = sorted({int(c) for c in cls[:, j] if c >= 0})
        if not reps:
            blocks.append((np.zeros((k, 0, 0)), np.zeros((k, 0)), np.zeros((k, n, 0)), np.zeros((k, n))))
            continue
        common = np.ones((k, 1))
        for r in reps:
            common = _polymul(common, _monic(dens[r][j][idx]))
        common = _trim(common)
        width = common.shape[1]
        Cj, Dj = np.zeros((k, n, width - 1)), np.zeros((k, n))
        A = B = None
        for i in range(n):
            c = cls[i, j]
            if c < 0:
                continue
            num = nums[i][j][idx] / dens[i][j][idx][np.arange(k), np.argmax(dens[i][j][idx] != 0, axis=1)][:, None]
            for r in reps:
                if r != c:
                    num = _polymul(num, _monic(dens[r][j][idx]))
            num = _trim(num)
            if num.shape[1] > width:
                raise InputError(f"plant matrix element ({i + 1}, {j + 1}) is improper: it cannot be realized")
            A, B, C, D = _realize(_pad(num, width), common)
            Cj[:, i, :] = C
            Dj[:, i] = D
        blocks.append((A, B, Cj, Dj))
    m = sum(b[0].shape[1] for b in blocks)
    A = np.zeros((k, m, m))
    B = np.zeros((k, m, n))
    C = np.zeros((k, n, m))
    D = np.zeros((k, n, n))
    o = 0
    for j, (Aj, Bj, Cj, Dj) in enumerate(blocks):
        d = Aj.shape[1]
        A[:, o:o + d, o:o + d] = Aj
        B[:, o:o + d, j] = Bj
        C[:, :, o:o + d] = Cj
        D[:, :, j] = Dj
        o += d
    return A, B, C, D


def realize_plants(models: list[list[Any]], pade: int | None = None) -> list[Realization]:
    """Common-denominator realizations of every plant (see the module docstring), grouped by state
    dimension and structure so that each group is one stacked array.

    Parameters
    ----------
    models : list of list of RationalModels
        ``models[i][j]`` the rational models of element ``(i, j)`` for every plant
        (:meth:`MatrixPlant.rational_models`).
    pade : int, optional
        Padé order for the delays (required when some element has one).

    Examples
    --------
    >>> from qftopt.mimo import MatrixPlant
    >>> P = MatrixPlant.from_expressions([["a/(s*s+s+10)", "2/(s*s+s+10)"], ["1/(s*s+s+10)", "8/(s*s+s+10)"]],
    ...                                  {"a": (6, 8)})
    >>> [r.A.shape for r in realize_plants(P.rational_models(P.sample("grid", points=3)))]
    [(3, 4, 4)]
    """
    n = len(models)
    k = len(models[0][0])
    if pade is None and any(np.any(np.asarray(m.delay) > 0) for row in models for m in row):
        raise InputError("an element has a delay: give the Padé order")
    nums, dens = _element_rows(models, pade)
    # both orientations: columns of P, or columns of P^T (rows of P)
    numsT = [[nums[j][i] for j in range(n)] for i in range(n)]
    densT = [[dens[j][i] for j in range(n)] for i in range(n)]
    sig_c, st_c = _column_structure(nums, dens, n, k)
    sig_r, st_r = _column_structure(numsT, densT, n, k)
    use_rows = st_r < st_c
    out: list[Realization] = []
    for orient, mask in (("columns", ~use_rows), ("rows", use_rows)):
        if not np.any(mask):
            continue
        sig = sig_r if orient == "rows" else sig_c
        keys, inv = np.unique(sig[mask], axis=0, return_inverse=True)
        plants_all = np.flatnonzero(mask)
        for g in range(keys.shape[0]):
            idx = plants_all[inv.ravel() == g]
            cls = keys[g][:n * n].reshape(n, n)
            if orient == "rows":
                A, B, C, D = _realize_columns(numsT, densT, n, idx, cls)
                A, B, C, D = (np.swapaxes(A, 1, 2), np.swapaxes(C, 1, 2), np.swapaxes(B, 1, 2),
                              np.swapaxes(D, 1, 2))
            else:
                A, B, C, D = _realize_columns(nums, dens, n, idx, cls)
            out.append(Realization(A, B, C, D, idx, orient))
    return out


def controller_realization(controllers: Sequence[tuple]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Block-diagonal realization of ``diag(g_1, ..., g_n)`` from ``[(num, den), ...]``: ``A_G (q, q)``,
    ``B_G (q, n)``, ``C_G (n, q)``, ``D_G (n, n)``.

    Examples
    --------
    >>> A, B, C, D = controller_realization([(np.array([1.0]), np.array([1.0, 0.0])), (np.array([2.0]), np.array([1.0]))])
    >>> A.shape, D.tolist()
    ((1, 1), [[0.0, 0.0], [0.0, 2.0]])
    """
    n = len(controllers)
    parts = []
    for nc, dc in controllers:
        parts.append(_realize(np.atleast_2d(nc), np.atleast_2d(dc)))
    q = sum(p[0].shape[1] for p in parts)
    A, B, C, D = np.zeros((q, q)), np.zeros((q, n)), np.zeros((n, q)), np.zeros((n, n))
    o = 0
    for i, (Ai, Bi, Ci, Di) in enumerate(parts):
        d = Ai.shape[1]
        A[o:o + d, o:o + d] = Ai[0]
        B[o:o + d, i] = Bi[0]
        C[i, o:o + d] = Ci[0]
        D[i, i] = Di[0]
        o += d
    return A, B, C, D


def closed_loop_matrix(plant: Realization | tuple, ctrl: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop state matrices ``(k, m + q, m + q)`` of stacked plants with ``u = G (r - y)``, and a
    boolean (k,) mask of ill-posed loops (``I + D_P D_G`` singular).

    With ``E = (I + D_P D_G)^-1``::

        A = [[A_P - B_P D_G E C_P,   B_P (I - D_G E D_P) C_G],
             [-B_G E C_P,            A_G - B_G E D_P C_G    ]]
    """
    if isinstance(plant, Realization):
        Ap, Bp, Cp, Dp = plant.A, plant.B, plant.C, plant.D
    else:
        Ap, Bp, Cp, Dp = plant
    Ag, Bg, Cg, Dg = ctrl
    k, m, n = Bp.shape
    q = Ag.shape[0]
    M = np.eye(n)[None] + Dp @ Dg[None]
    det = np.abs(np.linalg.det(M))
    ill = det <= 1e-12 * np.prod(np.maximum(np.linalg.norm(M, axis=-1), 1e-300), axis=-1)
    E = np.linalg.inv(np.where(ill[:, None, None], np.eye(n)[None], M))
    A = np.zeros((k, m + q, m + q))
    A[:, :m, :m] = Ap - Bp @ Dg[None] @ E @ Cp
    A[:, :m, m:] = Bp @ (np.eye(n)[None] - Dg[None] @ E @ Dp) @ Cg[None]
    A[:, m:, :m] = -(Bg[None] @ E @ Cp)
    A[:, m:, m:] = Ag[None] - Bg[None] @ E @ Dp @ Cg[None]
    return A, ill


# ------------------------------------------------------------------ the verdicts
@dataclass(frozen=True, eq=False)
class MimoStability:
    """Closed-loop stability of every sampled plant of a plant matrix with a diagonal controller.

    Attributes
    ----------
    status : tuple of (bool or None)
        Per plant: True stable, False unstable (or ill-posed), None undecided.
    max_real_pole : ndarray (n_plants,)
    poles : tuple of ndarray
        The closed-loop eigenvalues of every plant.
    n_states : tuple of int
        State dimension of every plant's closed loop (plant realization + controller).
    ill_posed, delay_plants, disagreements : tuple of int
    pade_order : int or None
    nyquist_rhp : ndarray (n_plants,)
        Closed right-half-plane poles from the generalized Nyquist count (nan where not run).
    notes : tuple of str
    """

    status: tuple
    max_real_pole: np.ndarray
    poles: tuple
    n_states: tuple = ()
    ill_posed: tuple = ()
    delay_plants: tuple = ()
    disagreements: tuple = ()
    pade_order: int | None = None
    nyquist_rhp: np.ndarray = field(default_factory=lambda: np.empty(0))
    notes: tuple = ()

    @property
    def unstable(self) -> tuple[int, ...]:
        return tuple(j for j, s in enumerate(self.status) if s is False)

    @property
    def unproven(self) -> tuple[int, ...]:
        return tuple(j for j, s in enumerate(self.status) if s is None)

    @property
    def improper(self) -> tuple:
        return ()

    @property
    def pole_bounds(self) -> tuple:
        return ()


def _controllers(controllers: Sequence[Any], n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    from ..verify._common import _system_coefficients

    out = []
    for i, g in enumerate(controllers):
        if isinstance(g, tuple) and len(g) == 2 and not hasattr(g, "num"):
            out.append((np.atleast_1d(np.asarray(g[0], float)), np.atleast_1d(np.asarray(g[1], float))))
        else:
            out.append(_system_coefficients(g, f"controller {i + 1} (g_{i + 1})"))
    if len(out) != n:
        raise InputError(f"{len(out)} controller{'s' if len(out) != 1 else ''} for a {n} x {n} plant: a diagonal "
                         f"controller needs one per loop")
    return out


def eigen_verdicts(models: list[list[Any]], ctrl: Sequence[tuple], pade: int | None
                   ) -> tuple[list, np.ndarray, list, list, set]:
    """(status, max real part, poles, states, ill-posed) per plant from the closed-loop eigenvalues."""
    k = len(models[0][0])
    status: list = [None] * k
    max_re = np.full(k, np.nan)
    poles: list = [np.empty(0, complex)] * k
    states = [0] * k
    ill_set: set = set()
    creal = controller_realization(ctrl)
    for real in realize_plants(models, pade):
        A, ill = closed_loop_matrix(real, creal)
        ev = np.linalg.eigvals(A) if A.shape[1] else np.zeros((A.shape[0], 0), complex)
        for r, j in enumerate(real.plants):
            lam = ev[r]
            states[j] = A.shape[1]
            poles[j] = np.sort_complex(lam)
            if ill[r]:
                status[j] = False
                ill_set.add(int(j))
                continue
            if lam.size == 0:
                status[j], max_re[j] = True, -np.inf
                continue
            mr = float(np.max(lam.real))
            band = _STAB_RTOL * max(float(np.max(np.abs(lam))), 1e-300)
            max_re[j] = mr
            # as the SISO check: a real part >= 0 is unstable (a pole on the axis is not asymptotically
            # stable); within rounding of the axis on the left, undecided
            status[j] = True if mr < -band else (False if mr >= 0 else None)
    return status, max_re, poles, states, ill_set


def mimo_stability(plant: Any, samples: Any, controllers: Sequence[Any], *, w_lo: float = 1.0, w_hi: float = 1.0,
                   pade_order: int | None = None, nyquist: bool | None = None) -> MimoStability | None:
    """Closed-loop stability of every sampled plant (eigenvalues of the interconnection).

    Parameters
    ----------
    plant : MatrixPlant
    samples : PlantSamples
    controllers : sequence of control.TransferFunction, float or (num, den)
        ``g_1, ..., g_n``.
    w_lo, w_hi : float
        Reference band (rad/s) for the Padé order and the Nyquist contour.
    pade_order : int, optional
    nyquist : bool, optional
        Generalized Nyquist cross-check for every plant (True), none (False) or the plants with a delay
        (None, default).

    Returns
    -------
    MimoStability or None
        None when some element is not rational (times a delay).

    Examples
    --------
    >>> import control
    >>> from qftopt.mimo import MatrixPlant
    >>> P = MatrixPlant.from_expressions([["1/(s-1)", "1/(s-1)"], ["0", "1/(s+2)"]], {})
    >>> mimo_stability(P, P.sample("grid"), [5.0, 1.0]).status       # the shared unstable pole is one mode
    (True,)
    """
    ctrl = _controllers(controllers, plant.n)
    models = plant.rational_models(samples)
    if models is None:
        return None
    notes: list[str] = []
    pade = choose_pade_order(plant, models, ctrl, w_lo, w_hi, pade_order, notes)
    k = len(models[0][0])
    status, max_re, poles, states, ill = eigen_verdicts(models, ctrl, pade)
    tau = np.max(np.stack([np.asarray(m.delay, float) for row in models for m in row]), axis=0)
    delay_plants = tuple(int(j) for j in np.flatnonzero(tau > 0))
    nyq = np.full(k, np.nan)
    disagree: list[int] = []
    check = (list(range(k)) if nyquist is True else [] if nyquist is False else list(delay_plants))
    check = [j for j in check if j not in ill]
    if check:
        from ..plant import PlantSamples

        sub = PlantSamples(samples.names, samples.values[check], None, None, samples.method)
        counts = nyquist_count(plant, sub, ctrl, w_lo, w_hi, models=[[m.subset(check) for m in row]
                                                                      for row in models])
        for r, j in enumerate(check):
            c = counts[r]
            nyq[j] = np.nan if c is None else c
            if c is None:
                continue
            verdict = c == 0
            if status[j] is None:
                status[j] = verdict
            elif status[j] != verdict:
                disagree.append(j)
                status[j] = None
        if disagree:
            notes.append(f"the generalized Nyquist count and the Padé eigenvalues disagree for plants "
                         f"{_index_list(disagree)}: their stability is undecided")
    if pade is not None:
        notes.append(f"element delays of {len(delay_plants)} plants replaced by order-{pade} Padé approximants for "
                     "the eigenvalues only (the frequency responses are exact), cross-checked by the generalized "
                     f"Nyquist criterion (winding of det(I + P G)) for {int(np.sum(np.isfinite(nyq)))} of them")
    return MimoStability(tuple(status), max_re, tuple(poles), tuple(states), tuple(sorted(ill)), delay_plants,
                         tuple(disagree), pade, nyq, tuple(notes))


# ------------------------------------------------------------------ frequency-domain tools
def det_distance(P: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Normalized distance of ``I + P G`` from singularity, ``|det(I + P G)| / prod_i (1 + ||(P G)_i||)``
    (``(P G)_i`` row ``i``); for 1 x 1 it is the SISO ``|1 + L| / (1 + |L|)``. Shape (n_omega, n_plants).

    Examples
    --------
    >>> float(det_distance(np.full((1, 1, 1, 1), -0.5 + 0j), np.array([[1.0]]))[0, 0])
    0.3333333333333333
    """
    from .closed_loop import loop_matrix

    L = loop_matrix(P, G)
    n = L.shape[-1]
    with np.errstate(all="ignore"):
        det = np.abs(np.linalg.det(np.eye(n) + np.where(np.isfinite(L), L, 0.0)))
        scale = np.prod(1.0 + np.linalg.norm(L, axis=-1), axis=-1)
        out = det / scale
    return np.where(np.all(np.isfinite(L), axis=(-2, -1)), out, np.nan)


def nyquist_count(plant: Any, samples: Any, ctrl: Sequence[tuple], w_lo: float, w_hi: float, *,
                  models: list[list[Any]] | None = None, points: int = 20000) -> list[int | None]:
    """Closed right-half-plane closed-loop poles by the generalized Nyquist criterion (None: undecided).

    ``Z = P_ol + N`` with ``P_ol`` the open-loop poles in Re s > 0 (of the realization: the plant's
    common-denominator factors and the controllers' poles) and ``N`` the clockwise windings of
    ``det(I + P G)(s)`` around 0 along the Nyquist contour: a small arc of radius ``w_lo/1e4``
    around the origin to the right (open-loop poles at the origin are outside), the axis up to
    ``w_hi*1e4`` (``points`` log-spaced, mirrored by conjugate symmetry) where every ``|g_j p_ij|``
    must be below 0.1 (else undecided). A phase increment above ``pi/4`` between two points (an axis
    pole or a fast delay phase too coarsely sampled) leaves the plant undecided. The delays are exact.
    """
    from .closed_loop import loop_matrix

    n = plant.n
    if models is None:
        models = plant.rational_models(samples)
    k = len(models[0][0])
    lo, hi = w_lo * 1e-4, w_hi * 1e4
    p_ol = _open_loop_rhp(models, ctrl)
    w = np.logspace(math.log10(lo), math.log10(hi), points)
    arc = lo * np.exp(1j * np.linspace(-math.pi / 2, math.pi / 2, 801))
    s = np.concatenate([arc, 1j * w[1:]])

    def det_at(sv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Pw = np.stack([np.stack([_eval_models(models[i][j], sv) for j in range(n)], axis=-1) for i in range(n)],
                      axis=-2)                                    # (k, m, n, n)
        Pw = np.moveaxis(Pw, 0, 1)
        Gw = np.stack([np.polyval(nc, sv) / np.polyval(dc, sv) for nc, dc in ctrl], axis=-1)
        with np.errstate(all="ignore"):
            L = loop_matrix(Pw, Gw)
            return np.linalg.det(np.eye(n) + L), np.max(np.abs(L), axis=(-2, -1))

    with np.errstate(all="ignore"):
        det, mag = det_at(s)                                     # (m, k)
    out: list[int | None] = []
    na = arc.size
    for r in range(k):
        d = det[:, r]
        if not np.all(np.isfinite(d)) or np.any(d == 0) or mag[-1, r] >= 0.1:
            out.append(None)
            continue
        ph = np.unwrap(np.angle(d))
        if np.max(np.abs(np.diff(ph))) > math.pi / 4:
            out.append(None)
            continue
        # arc from -j lo to +j lo, then the positive axis; the negative axis mirrors the positive one
        total = (ph[na - 1] - ph[0]) + 2.0 * (ph[-1] - ph[na - 1])
        turns = -total / (2 * math.pi)                           # clockwise windings
        nint = round(turns)
        if abs(turns - nint) > 0.05:
            out.append(None)
            continue
        out.append(int(p_ol[r] + nint))
    return out


def _eval_models(m: Any, s: np.ndarray) -> np.ndarray:
    """Rational models at complex ``s`` (m,): (k, m), delay included."""
    with np.errstate(all="ignore"):
        v = _polyval(np.asarray(m.num, float), s) / _polyval(np.asarray(m.den, float), s)
        tau = np.asarray(m.delay, float)
        if np.any(tau):
            v = v * np.exp(-tau[:, None] * s[None, :])
    return v


def _open_loop_rhp(models: list[list[Any]], ctrl: Sequence[tuple]) -> np.ndarray:
    """Open-loop poles in Re s > 0 of every plant's realization and of the controllers."""
    n = len(models)
    k = len(models[0][0])
    nums = [[_trim(np.asarray(m.num, float)) for m in row] for row in models]
    dens = [[_trim(np.asarray(m.den, float)) for m in row] for row in models]
    sig, st = _column_structure(nums, dens, n, k)
    numsT = [[nums[j][i] for j in range(n)] for i in range(n)]
    densT = [[dens[j][i] for j in range(n)] for i in range(n)]
    sigT, stT = _column_structure(numsT, densT, n, k)
    count = np.zeros(k, dtype=int)
    for r in range(k):
        use_rows = stT[r] < st[r]
        cls = (sigT if use_rows else sig)[r][:n * n].reshape(n, n)
        D = densT if use_rows else dens
        for j in range(n):
            for c in sorted({int(c) for c in cls[:, j] if c >= 0}):
                roots = np.roots(np.trim_zeros(D[c][j][r], "f"))
                count[r] += int(np.sum(roots.real > 1e-9 * max(1.0, float(np.max(np.abs(roots), initial=0)))))
    for nc, dc in ctrl:
        roots = np.roots(np.trim_zeros(np.asarray(dc, float), "f")) if np.size(dc) > 1 else np.zeros(0)
        count += int(np.sum(roots.real > 1e-9 * max(1.0, float(np.max(np.abs(roots), initial=0)))))
    return count


# ------------------------------------------------------------------ stability between the samples
def _box_of(plant: Any) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    names = tuple(plant.uncertain_names)
    lo = np.array([plant.bounds[k][0] for k in names], dtype=float)
    hi = np.array([plant.bounds[k][1] for k in names], dtype=float)
    return names, lo, hi


def _matrix_at(plant: Any, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Plant matrices (m, 1, n, n) at parameter rows ``theta`` (uncertain parameters) and ``omega`` (m,)."""
    names = plant.uncertain_names
    with np.errstate(all="ignore"):
        V = np.asarray(plant.evaluate(1j * np.asarray(omega, float), {k: theta[:, j] for j, k in enumerate(names)}),
                       dtype=complex)
    return V[:, None, :, :]


def _det_residual(plant: Any, g_eval: Callable, lo: np.ndarray, span: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``det(I + P G) / prod_i (1 + ||(P G)_i||)`` as (real, imaginary) rows at ``X = [z, log10 omega]``."""
    from .closed_loop import loop_matrix

    d = lo.size
    th = lo + X[:, :d] * span
    w = 10.0 ** X[:, d]
    with np.errstate(all="ignore"):
        L = loop_matrix(_matrix_at(plant, th, w), g_eval(w))[:, 0]
        n = L.shape[-1]
        fin = np.all(np.isfinite(L), axis=(-2, -1))
        L = np.where(fin[:, None, None], L, 0.0)
        r = np.linalg.det(np.eye(n) + L) / np.prod(1.0 + np.linalg.norm(L, axis=-1), axis=-1)
    r = np.where(fin & np.isfinite(r), r, 1.0 + 0j)
    return np.stack([r.real, r.imag], axis=1)


def _status_of(plant: Any, samples_of: Callable, theta: np.ndarray, ctrl: Sequence[tuple], ref: tuple,
               pade: int | None, nyquist: bool | None = False) -> tuple[list, np.ndarray]:
    st = mimo_stability(plant, samples_of(theta), ctrl, w_lo=ref[0], w_hi=ref[1], pade_order=pade, nyquist=nyquist)
    if st is None:
        return [None] * theta.shape[0], np.full(theta.shape[0], np.nan)
    return list(st.status), np.asarray(st.max_real_pole, float)


def confirm_unstable_mimo(plant: Any, samples_of: Callable, theta: np.ndarray, anchor: np.ndarray,
                          ctrl: Sequence[tuple], ref: tuple, pade: int | None) -> tuple | None:
    """An unstable plant near ``theta`` (a near-zero of ``det(I + P G)``), by the MIMO eigenvalues: the
    steps of :func:`qftopt.verify.zero_exclusion.confirm_unstable` (coordinate and radial, 1e-9 .. 1e-2 of
    the box), then the boundary on the segment from the stable ``anchor`` by bisection. Returns
    ``(theta_unstable, max_real_pole, theta_boundary)`` or None."""
    from ..verify.zero_exclusion import _STEPS

    names, lo, hi = _box_of(plant)
    d = len(names)
    span = np.where(hi > lo, hi - lo, 1.0)
    z = (np.asarray(theta, float) - lo) / span
    za = (np.asarray(anchor, float) - lo) / span
    cand = [z]
    for h in _STEPS:
        for k in range(d):
            e = np.zeros(d)
            e[k] = h
            cand += [z + e, z - e]
        r = z - za
        nr = np.max(np.abs(r)) if d else 0.0
        if nr > 0:
            cand += [z + h * r / nr, z - h * r / nr]
    Zc = np.unique(np.clip(np.array(cand), 0.0, 1.0), axis=0)
    status, max_re = _status_of(plant, samples_of, lo + Zc * span, ctrl, ref, pade)
    bad = sorted((i for i, s in enumerate(status) if s is False),
                 key=lambda q: -(max_re[q] if np.isfinite(max_re[q]) else -np.inf))
    for i in bad[:3]:      # confirmed with the Nyquist cross-check when delayed
        if _status_of(plant, samples_of, (lo + Zc[i] * span)[None, :], ctrl, ref, pade, None)[0][0] is False:
            break
    else:
        return None
    zu = Zc[i]
    t_lo, t_hi = 0.0, 1.0
    for _ in range(5):
        t = np.linspace(t_lo, t_hi, 16)
        st, _ = _status_of(plant, samples_of, lo + (za + t[:, None] * (zu - za)) * span, ctrl, ref, pade)
        first = next((q for q, s in enumerate(st) if s is False), None)
        if first is None or first == 0:
            break
        t_lo, t_hi = float(t[first - 1]), float(t[first])
    boundary = lo + (za + 0.5 * (t_lo + t_hi) * (zu - za)) * span
    return lo + zu * span, float(max_re[i]), boundary


def box_stability(fam: Any, stab: MimoStability, grid: np.ndarray, ctrl: Sequence[tuple], g_eval: Callable,
                  ref: tuple, *, starts: int | None = None) -> Any:
    """Search the box for a plant on the stability boundary, ``det(I + P G)(j omega) = 0``.

    From the ``starts`` smallest (spread-out) values of the normalized distance :func:`det_distance` on
    the grid (every sampled plant), the SISO box-projected Levenberg-Marquardt iteration
    (:mod:`qftopt.verify.zero_exclusion`) minimizes the complex residual ``det(I + P G) / prod_i (1 +
    ||(P G)_i||)`` over the normalized parameters and ``log10 omega``; a distance below ``1e-2`` is checked
    for an unstable plant next to it by eigenvalues (:func:`confirm_unstable_mimo`). Every sampled plant
    stable and no zero found: ``"sampled"`` (searched, not proved: there is no interval proof for plant
    matrices), with the smallest distance found. ``det(I + P G)`` sees the modes of a minimal
    realization only: a mode cancelled between a plant element and a controller is caught by the sampled
    eigenvalues, not by this search.

    Returns
    -------
    BoxStability
    """
    from ..verify.zero_exclusion import (_CONFIRM_BELOW, _MAX_ITER, _STARTS, BoxStability, ZeroSearch,
                                         _grid_starts, _levenberg_marquardt)
    import time

    t0 = time.perf_counter()
    status = stab.status
    ok = [j for j, s in enumerate(status) if s is True]
    if not ok or len(ok) != len(status):
        return BoxStability("sampled", "not every sampled plant is proven stable, so no plant anchors the search",
                            time_s=time.perf_counter() - t0)
    plant = fam.plant
    names, lo, hi = _box_of(plant)
    span = np.where(hi > lo, hi - lo, 1.0)
    cols = [fam.samples.names.index(k) for k in names]
    theta = np.asarray(fam.samples.values[:, cols], float)
    anchor = fam.nominal_index if fam.nominal_index in ok else ok[0]
    # grid minima of the distance, per plant
    iw = dmin = None
    nn = plant.n * plant.n
    chunk = max(1, 200_000 // max(len(status) * nn, 1))
    for a in range(0, grid.size, chunk):
        w = grid[a:a + chunk]
        D = det_distance(fam.evaluate(w), g_eval(w))
        D = np.where(np.isfinite(D), D, np.inf)
        i = np.argmin(D, axis=0)
        m = D[i, np.arange(D.shape[1])]
        if dmin is None:
            iw, dmin = i + a, m
        else:
            better = m < dmin
            iw, dmin = np.where(better, i + a, iw), np.where(better, m, dmin)
    Z = (theta - lo) / span
    zs = ZeroSearch()
    j0 = int(np.argmin(dmin))
    zs.distance, zs.theta, zs.omega = float(dmin[j0]), theta[j0], float(grid[iw[j0]])
    st = _grid_starts(iw, dmin, Z, starts or _STARTS)
    if st:
        u_lo, u_hi = math.log10(grid[0]), math.log10(grid[-1])
        u0 = np.array([math.log10(grid[i]) for i, _ in st])
        x0 = np.column_stack([Z[[j for _, j in st]], u0])
        blo = np.column_stack([np.zeros((len(st), len(names))), np.maximum(u_lo, u0 - 1.0)])
        bhi = np.column_stack([np.ones((len(st), len(names))), np.minimum(u_hi, u0 + 1.0)])
        x, dist, evals = _levenberg_marquardt(lambda X: _det_residual(plant, g_eval, lo, span, X), x0, blo, bhi,
                                              _MAX_ITER)
        zs.starts, zs.evaluations = len(st), evals
        for q in range(len(st)):
            th, w = lo + x[q, :len(names)] * span, float(10.0 ** x[q, len(names)])
            if dist[q] < zs.distance:
                zs.distance, zs.theta, zs.omega = float(dist[q]), th, w

    def samples_of(th: np.ndarray) -> Any:
        base = np.array([plant.nominal[k] for k in fam.samples.names], dtype=float)
        vals = np.tile(base, (th.shape[0], 1))
        for jj, k in enumerate(names):
            vals[:, fam.samples.names.index(k)] = th[:, jj]
        return plant.sample("list", points=vals, include_nominal=False)

    at = dict(zip(names, map(float, zs.theta)))
    common = dict(min_distance=zs.distance, at_omega=zs.omega, at_parameters=at, search_starts=zs.starts,
                  search_evaluations=zs.evaluations)
    if zs.distance < _CONFIRM_BELOW and plant.is_rational:
        found = confirm_unstable_mimo(plant, samples_of, zs.theta, theta[anchor], ctrl, ref, stab.pade_order)
        if found is not None:
            thu, re, b = found
            return BoxStability("violated", "found by the search from the grid's smallest normalized |det(I + P G)|",
                                counterexample=dict(zip(names, map(float, thu))), counterexample_max_real_pole=re,
                                boundary=dict(zip(names, map(float, b))), time_s=time.perf_counter() - t0, **common)
    return BoxStability("sampled", f"searched between the samples for det(I + P G)(j omega) = 0, none found "
                                   f"(smallest normalized |det| {zs.distance:.3g} at omega = {zs.omega:.4g} rad/s); "
                                   "there is no interval proof of zero exclusion for plant matrices",
                        time_s=time.perf_counter() - t0, **common)
