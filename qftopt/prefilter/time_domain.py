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

**Sampled loops** (a discrete loop with sample time ``T``): the cascade basis in z,
``B_0 = 1``, ``B_i(z) = prod_{j <= i} (1 - q_j) / (z - q_j)`` with ``q_j = exp(-p_j T)``
(the poles ``-p_j`` mapped by ``z = exp(s T)``; every ``B_i`` has unit DC gain and relative
degree ``i`` in z), :func:`cascade_prefilter_z`; :func:`sampled_reference_responses` gives
the responses of a discrete loop at the sampling instants ``t_k = k T``, exactly (the
difference equations, second-order sections), to the sampled reference ``r(k T)``.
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

__all__ = ["ReferenceSignal", "cascade_prefilter", "reference_responses", "cascade_prefilter_z",
           "sampled_reference_responses", "z_poles"]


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


# ----------------------------------------------------------------------------- sampled loops
def z_poles(poles: Sequence[float], dt: float) -> np.ndarray:
    """The z-plane poles ``q_j = exp(-p_j dt)`` of the basis poles ``-p_j`` (rad/s, ``p_j > 0``).

    Examples
    --------
    >>> z_poles([1.0, 10.0], 0.1).round(6).tolist()
    [0.904837, 0.367879]
    """
    from ..zoh import check_sample_time

    return np.exp(-_check_poles(poles) * check_sample_time(dt, "dt"))


def cascade_prefilter_z(coefficients: Sequence[float], poles: Sequence[float], dt: float
                        ) -> control.TransferFunction:
    """``F(z) = sum_i n_i B_i(z)`` of the cascade basis in z (module docstring), ``dt`` the sample time.

    Parameters
    ----------
    coefficients : sequence of float
        ``n_0 .. n_n``.
    poles : sequence of float
        ``p_1 .. p_n`` (rad/s, > 0): the poles of ``F`` are ``q_j = exp(-p_j dt)``.
    dt : float
        Sample time (s).

    Examples
    --------
    >>> F = cascade_prefilter_z([0.0, 1.0], [np.log(2.0)], 1.0)     # B_1 = (1 - 0.5)/(z - 0.5)
    >>> F.num[0][0].round(12).tolist(), F.den[0][0].round(12).tolist(), F.dt
    ([0.5], [1.0, -0.5], 1.0)
    """
    import control

    q = z_poles(poles, dt)
    c = np.asarray(coefficients, float)
    if c.shape != (q.size + 1,) or not np.all(np.isfinite(c)):
        raise InputError(f"need {q.size + 1} finite coefficients for {q.size} poles, got {c.size}")
    den = np.poly(q)
    num = np.zeros(q.size + 1)
    for i in range(q.size + 1):
        term = np.prod(1.0 - q[:i]) * np.poly(q[i:])      # B_i * den
        num = np.polyadd(num, c[i] * term)
    num = np.trim_zeros(num, "f")
    return control.tf(num if num.size else [0.0], den, float(dt))


def _sos(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, int]:
    """``(sos, d)``: second-order sections of ``z^d num(z)/den(z)`` (biproper) and the delay ``d`` (the
    relative degree in z) of a causal ``num(z)/den(z)`` (coefficients in z, highest power first).

    Examples
    --------
    >>> sos, d = _sos(np.array([2.0]), np.array([1.0, -0.5]))          # 2/(z - 0.5) = z^-1 2/(1 - 0.5 z^-1)
    >>> d, sos.round(12).tolist()
    (1, [[2.0, 0.0, 0.0, 1.0, -0.5, 0.0]])
    """
    import scipy.signal

    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    if num.size == 0:
        return np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]]), 0
    if num.size > den.size:
        raise InputError(f"the loop is not causal (numerator degree {num.size - 1} > denominator degree "
                         f"{den.size - 1} in z)")
    if den.size == 1:
        return np.array([[num[0] / den[0], 0.0, 0.0, 1.0, 0.0, 0.0]]), 0
    zeros = np.roots(num) if num.size > 1 else np.zeros(0)
    # zpk2sos pads the missing zeros at z = 0: the sections are z^d num/den, biproper
    return scipy.signal.zpk2sos(zeros, np.roots(den), num[0] / den[0]), den.size - num.size


def sampled_reference_responses(loop: tuple[Any, Any], poles: Sequence[float], n_steps: int, dt: float,
                                reference: ReferenceSignal = ReferenceSignal()) -> np.ndarray:
    """Responses at ``t_k = k dt`` (``k = 0 .. n_steps``) of a discrete loop to ``B_i r`` for every basis
    prefilter ``B_i`` of :func:`cascade_prefilter_z`, from rest, ``r`` sampled: ``r_k = r(k dt)``.

    Parameters
    ----------
    loop : (num, den)
        Coefficients in z (highest power first) of the causal loop from the filtered reference.
    poles : sequence of float
        ``p_1 .. p_n`` (rad/s): the basis poles ``exp(-p_j dt)``.
    n_steps : int
    dt : float
    reference : ReferenceSignal

    Returns
    -------
    ndarray, shape (n + 1, n_steps + 1)
        ``[i, k]``: the output at ``t_k`` when the prefilter is ``B_i``.

    Examples
    --------
    >>> R = sampled_reference_responses(([1.0], [1.0]), [np.log(2.0)], 3, 1.0)   # loop 1, B_1 = 0.5/(z - 0.5)
    >>> R[1].round(12).tolist()                                                     # 1 - 0.5^k
    [0.0, 0.5, 0.75, 0.875]
    """
    import scipy.signal

    q = z_poles(poles, dt)
    if not (isinstance(n_steps, (int, np.integer)) and n_steps >= 1):
        raise InputError(f"n_steps must be an integer >= 1, got {n_steps!r}")
    r = reference.values(np.arange(n_steps + 1) * float(dt))
    basis = np.empty((q.size + 1, n_steps + 1))
    basis[0] = r
    for i, qi in enumerate(q):
        basis[i + 1] = scipy.signal.lfilter([0.0, 1.0 - qi], [1.0, -qi], basis[i])
    sos, d = _sos(*loop)
    y = scipy.signal.sosfilt(sos, basis, axis=-1)
    if d:                                   # the relative degree: d samples of delay (from rest)
        y = np.concatenate([np.zeros((y.shape[0], min(d, y.shape[1]))), y[:, :max(y.shape[1] - d, 0)]], axis=1)
    return y
