"""Time-domain responses of a linear loop through a prefilter basis (exact, on any time grid).

With the prefilter's poles fixed, ``F = sum_i n_i B_i`` with the cascade basis::

    B_0 = 1,   B_i(s) = prod_{j <= i} p_j / (s + p_j)     (i = 1 .. n)

(``B_i`` has relative degree ``i``; the span of ``B_1 .. B_n`` is every
strictly proper ``N(s) / prod_j (s + p_j)``), and every response of a linear
loop to a reference through ``F`` is linear in the coefficients ``n_i``.
:func:`reference_responses` computes those responses, and any number of their
time derivatives, *exactly* on an arbitrary time grid: the reference
generator (a step: ``r' = 0``; a sinusoid: ``r'' = -omega^2 r``), the basis
cascade and one copy of the loop per basis element form one autonomous
linear system ``x' = A x`` started from rest, ``x(t_j) = expm(A (t_j -
t_{j-1})) x(t_{j-1})``, and the ``k``-th derivative of an output ``C x`` is
``C A^k x``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from ..exceptions import InputError

if TYPE_CHECKING:                     # python-control imports matplotlib.pyplot: import it lazily
    import control

__all__ = ["ReferenceSignal", "cascade_prefilter", "reference_responses"]


@dataclass(frozen=True)
class ReferenceSignal:
    """``r(t) = amplitude`` (``omega = 0``: a step) or ``amplitude sin(omega t)``, for ``t >= 0``.

    Examples
    --------
    >>> ReferenceSignal(1.0, 8.0).values(np.array([0.0, np.pi / 16])).round(12).tolist()
    [0.0, 1.0]
    """

    amplitude: float = 1.0
    omega: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.amplitude) and math.isfinite(self.omega) and self.omega >= 0):
            raise InputError(f"reference needs a finite amplitude and omega >= 0, got "
                             f"amplitude={self.amplitude!r}, omega={self.omega!r}")

    def values(self, t: np.ndarray) -> np.ndarray:
        """``r(t)``."""
        t = np.asarray(t, float)
        return np.full(t.shape, self.amplitude) if self.omega == 0 else self.amplitude * np.sin(self.omega * t)

    def generator(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_g, x_g(0), c_g)``: ``r = c_g x_g`` with ``x_g' = A_g x_g``."""
        if self.omega == 0:
            return np.zeros((1, 1)), np.array([self.amplitude]), np.array([1.0])
        w = self.omega
        return np.array([[0.0, 1.0], [-w * w, 0.0]]), np.array([0.0, self.amplitude * w]), np.array([1.0, 0.0])


def cascade_prefilter(coefficients: Sequence[float], poles: Sequence[float]) -> control.TransferFunction:
    """``F = sum_i n_i B_i`` of the cascade basis as a TransferFunction.

    Parameters
    ----------
    coefficients : sequence of float
        ``n_0 .. n_n``.
    poles : sequence of float
        ``p_1 .. p_n`` (> 0): the poles of ``F`` are ``-p_j``.

    Returns
    -------
    control.TransferFunction

    Examples
    --------
    >>> F = cascade_prefilter([0.0, 0.0, 1.0], [1.0, 2.0])      # B_2 = 2 / ((s + 1)(s + 2))
    >>> F.num[0][0].tolist(), F.den[0][0].tolist()
    ([2.0], [1.0, 3.0, 2.0])
    """
    import control

    p = _check_poles(poles)
    c = np.asarray(coefficients, float)
    if c.shape != (p.size + 1,) or not np.all(np.isfinite(c)):
        raise InputError(f"need {p.size + 1} finite coefficients for {p.size} poles, got {c.size}")
    den = np.poly(-p)
    num = np.zeros(p.size + 1)
    for i in range(p.size + 1):
        term = np.prod(p[:i]) * np.poly(-p[i:])          # B_i * den
        num = np.polyadd(num, c[i] * term)
    num = np.trim_zeros(num, "f")
    return control.tf(num if num.size else [0.0], den)


def _check_poles(poles: Sequence[float]) -> np.ndarray:
    p = np.asarray(poles, float).ravel()
    if p.size == 0 or not np.all(np.isfinite(p)) or np.any(p <= 0):
        raise InputError(f"prefilter basis poles must be finite and > 0 (poles at -p), got {p.tolist()}")
    return p


def _system_matrices(loop: Any) -> tuple[np.ndarray, ...]:
    import control

    try:
        ss = control.ss(loop) if not isinstance(loop, control.StateSpace) else loop
    except Exception as exc:  # noqa: BLE001 - python-control raises several types
        raise InputError(f"the loop must be a proper LTI system: {exc}") from None
    if ss.ninputs != 1:
        raise InputError(f"the loop must have one input (the filtered reference), got {ss.ninputs}")
    return (np.asarray(ss.A, float), np.asarray(ss.B, float).reshape(-1), np.asarray(ss.C, float),
            np.asarray(ss.D, float).reshape(ss.noutputs))


def _augmented(loop: Any, poles: np.ndarray, reference: ReferenceSignal):
    """``(A, x0, C)``: generator, cascade and one loop copy per basis element; ``C`` (n_out, n_b, n_x)."""
    A_s, B_s, C_s, D_s = _system_matrices(loop)
    Ag, xg, cg = reference.generator()
    ng, nb, ns = Ag.shape[0], poles.size, A_s.shape[0]
    n_basis = nb + 1
    N = ng + nb + n_basis * ns
    A = np.zeros((N, N))
    A[:ng, :ng] = Ag
    # basis signal rows: b_0 = r (generator output), b_i = cascade state i
    brow = np.zeros((n_basis, N))
    brow[0, :ng] = cg
    for i in range(nb):
        k = ng + i
        brow[i + 1, k] = 1.0
        A[k] += poles[i] * brow[i]
        A[k, k] -= poles[i]
    base = ng + nb
    for i in range(n_basis):
        sl = slice(base + i * ns, base + (i + 1) * ns)
        A[sl, sl] = A_s
        A[sl] += np.outer(B_s, brow[i])
    C = np.zeros((C_s.shape[0], n_basis, N))
    for i in range(n_basis):
        C[:, i, base + i * ns: base + (i + 1) * ns] = C_s
        C[:, i] += np.outer(D_s, brow[i])
    x0 = np.zeros(N)
    x0[:ng] = xg
    return A, x0, C


def _taylor_step(A: np.ndarray, x: np.ndarray, dt: float, norm: float) -> np.ndarray:
    """``expm(A dt) x`` by substeps of a truncated Taylor series (``||A h||_1 <= 1/2``)."""
    m = max(1, int(math.ceil(norm * dt / 0.5)))
    h = dt / m
    for _ in range(m):
        term, acc = x, x.copy()
        for k in range(1, 31):
            term = (A @ term) * (h / k)
            acc = acc + term
            if not np.any(term):
                break
        x = acc
    return x


def reference_responses(loop: Any, poles: Sequence[float], t: Any, reference: ReferenceSignal = ReferenceSignal(),
                        derivatives: int = 0) -> np.ndarray:
    """Responses of ``loop`` to ``F r`` for every basis prefilter ``B_i``, and their derivatives.

    Parameters
    ----------
    loop : control.StateSpace or TransferFunction
        Proper, one input (the filtered reference), any number of outputs.
    poles : sequence of float
        ``p_1 .. p_n`` of the cascade basis (module docstring).
    t : array_like
        Increasing times ``>= 0``; the loop starts from rest at ``t = 0``.
    reference : ReferenceSignal
    derivatives : int
        Also return the first ``derivatives`` time derivatives.

    Returns
    -------
    ndarray, shape (n_outputs, derivatives + 1, n + 1, n_t)
        ``[o, k, i, j]``: the ``k``-th derivative of output ``o`` at ``t_j``
        when the prefilter is ``B_i``.

    Examples
    --------
    >>> import control
    >>> R = reference_responses(control.tf([1.0], [1.0]), [1.0], [0.0, 1.0])   # F = B_1 = 1/(s+1), step
    >>> np.round(R[0, 0, 1], 6).tolist()                                       # 1 - exp(-t)
    [0.0, 0.632121]
    """
    p = _check_poles(poles)
    tt = np.asarray(t, float).ravel()
    if tt.size == 0 or not np.all(np.isfinite(tt)) or tt[0] < 0 or np.any(np.diff(tt) < 0):
        raise InputError("t must be a non-empty increasing array of finite times >= 0")
    if not (isinstance(derivatives, int) and derivatives >= 0):
        raise InputError(f"derivatives must be an integer >= 0, got {derivatives!r}")
    A, x, C = _augmented(loop, p, reference)
    A, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    x = x / scale                               # balanced coordinates: A_b = S^-1 A S, x_b = S^-1 x
    C = C * scale
    X = np.empty((A.shape[0], tt.size))
    # steps equal to 1e-12 s share one matrix exponential (a uniform grid's
    # steps differ by rounding; the time error this accumulates is < n_t 1e-12 s);
    # a short step seen once is taken by a Taylor series on the vector (substeps of
    # ||A dt||_1 <= 1/2, 30 terms: truncation < 1e-16 relative)
    counts: dict[int, int] = {}
    keys = np.rint(np.diff(np.concatenate([[0.0], tt])) * 1e12).astype(np.int64)
    for k in keys:
        counts[int(k)] = counts.get(int(k), 0) + 1
    norm = float(np.max(np.abs(A).sum(axis=0)))
    cache: dict[int, np.ndarray] = {}
    for j, key in enumerate(keys):
        key = int(key)
        if key > 0:
            dt = key * 1e-12
            if counts[key] > 1 or norm * dt > 8.0:      # many substeps: one expm is cheaper
                E = cache.get(key)
                if E is None:
                    E = cache[key] = scipy.linalg.expm(A * dt)
                x = E @ x
            else:
                x = _taylor_step(A, x, dt, norm)
        X[:, j] = x
    n_out, n_b, _ = C.shape
    out = np.empty((n_out, derivatives + 1, n_b, tt.size))
    Ck = C.reshape(n_out * n_b, -1)
    for k in range(derivatives + 1):
        out[:, k] = (Ck @ X).reshape(n_out, n_b, tt.size)
        Ck = Ck @ A
    return out
