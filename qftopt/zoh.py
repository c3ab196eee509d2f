"""Exact zero-order-hold (ZOH) equivalents of sampled plants, vectorized over the plants.

:func:`zoh_equivalent` maps the :class:`~qftopt.plant.RationalModels` of ``n`` plants
``P_i(s) = num_i(s) / den_i(s) * exp(-tau_i s)`` to their pulse transfer functions
``H_i(z)`` for a sample time ``T`` (a :class:`SampledModels`): ``H_i`` maps a sequence
``u[k]`` held constant on ``[kT, (k+1)T)`` to the plant output sampled at ``t = kT``.
The result is exact (no approximation beyond floating point), including a delay that is
not a multiple of ``T``, by the modified z-transform.

Method, per plant (the linear algebra is batched over the plants that share a state
dimension; no Python loop runs over plants):

* controllable canonical realization ``(A, B, C, D)`` of ``num/den`` (a biproper plant
  has ``D != 0``; a pure gain has no state);
* the delay is split as ``tau = k T + theta`` with ``k`` an integer and
  ``0 <= theta < T``; with the state sampled at the instants and the input delayed by
  ``theta`` inside the period, ``x[k+1] = Phi x[k] + Gamma0 u[k] + Gamma1 u[k-1]``
  where ``Phi = e^{A T}``, ``Gamma0 = int_0^{T-theta} e^{A s} ds B`` and
  ``Gamma1 = e^{A (T-theta)} int_0^{theta} e^{A s} ds B``, both integrals read off the
  matrix exponential of the augmented matrix ``[[A, B], [0, 0]]`` (Pade scaling and
  squaring, the method of ``scipy.linalg.expm``, as stacked numpy operations); the
  output is ``y[k] = C x[k] + D u[k-1]`` if ``theta > 0`` (the input seen at
  ``t = kT`` is the previous sample), ``C x[k] + D u[k]`` otherwise;
* the pulse transfer function is then ``C (zI - Phi)^-1 (Gamma0 + Gamma1 / z) + D / z``
  (``theta > 0``) or ``C (zI - Phi)^-1 Gamma0 + D`` (``theta = 0``), times ``z^-k``.

Form of the result: ``H(z) = N(z) / D(z)`` with
``D(z) = z^(k + [theta > 0]) * prod_j (z - exp(p_j T))`` (``p_j`` the continuous poles;
the powers of ``z`` of the delay are in ``D``), ``D`` monic, ``deg N <= deg D``.
``N`` is obtained from the Markov parameters ``C Phi^j Gamma`` (no difference of
characteristic polynomials, which would lose the small numerator coefficients of a
short sample time).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from qftopt.exceptions import InputError
from qftopt.plant import RationalModels

__all__ = ["SampledModels", "zoh_equivalent", "nyquist_omega", "check_sample_time",
           "split_delay"]

# A delay within this relative distance (in periods) of a whole number of periods is that
# whole number: 0.3 / 0.1 is 2.9999999999999996 in floating point and means 3 periods.
_DELAY_SNAP = 1e-12


def check_sample_time(T: object, where: str = "sample time") -> float:
    """Return ``T`` as a float after checking that it is a finite number > 0.

    Parameters
    ----------
    T : object
        The sample time in seconds.
    where : str, optional
        What the value is, for the error message.

    Returns
    -------
    float

    Raises
    ------
    InputError
        ``T`` is not a real number, not finite, or ``<= 0`` (the message names the value).

    Examples
    --------
    >>> check_sample_time(0.01)
    0.01
    """
    if not isinstance(T, (numbers.Real, np.floating, np.integer)) or isinstance(T, bool):
        raise InputError(f"{where} must be a real number of seconds, got {T!r}")
    t = float(T)
    if not np.isfinite(t) or t <= 0:
        raise InputError(f"{where} must be finite and > 0 seconds, got {t!r}")
    return t


def nyquist_omega(T: float) -> float:
    """Nyquist frequency ``pi / T`` in rad/s of the sample time ``T``.

    Parameters
    ----------
    T : float
        Sample time in seconds (finite, > 0).

    Returns
    -------
    float

    Examples
    --------
    >>> round(nyquist_omega(0.01), 6)
    314.159265
    """
    return float(np.pi / check_sample_time(T))


def split_delay(delay: ArrayLike, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Split delays ``tau = k T + theta`` into whole periods ``k`` and ``0 <= theta < T``.

    A delay within ``1e-12`` periods (relative) of a whole number of periods is that
    whole number (``theta = 0`` exactly).

    Parameters
    ----------
    delay : array_like
        Delays in seconds (>= 0, finite).
    T : float
        Sample time in seconds.

    Returns
    -------
    k : ndarray of int
    theta : ndarray of float

    Examples
    --------
    >>> k, theta = split_delay([0.3, 0.023], 0.01)
    >>> k.tolist(), np.round(theta, 12).tolist()
    ([30, 2], [0.0, 0.003])
    """
    T = check_sample_time(T)
    tau = np.atleast_1d(np.asarray(delay, dtype=float))
    bad = ~(np.isfinite(tau) & (tau >= 0))
    if np.any(bad):
        raise InputError(f"split_delay: delays must be finite and >= 0 seconds, got "
                         f"{tau[bad][0]!r}")
    r = tau / T
    near = np.round(r)
    whole = np.abs(r - near) <= _DELAY_SNAP * np.maximum(1.0, r)
    k = np.where(whole, near, np.floor(r)).astype(np.int64)
    theta = np.where(whole, 0.0, tau - k * T)
    # floor(r) may leave theta a rounding error outside [0, T): clip into the period
    theta = np.clip(theta, 0.0, np.nextafter(T, 0.0))
    return k, theta


@dataclass(frozen=True, eq=False)
class SampledModels:
    """Pulse transfer functions ``H_i(z) = num[i](z) / den[i](z)`` of ``n`` sampled plants.

    Coefficients in ``z``, highest power first (python-control order), rows zero-padded
    on the left to a common width; each row is normalized so that the leading nonzero
    denominator coefficient is 1 (the constructor divides by it). ``dt`` is the sample
    time: ``z = exp(j omega dt)``, ``omega`` in ``[0, pi/dt]``.

    Parameters
    ----------
    num : ndarray, shape (n, width)
    den : ndarray, shape (n, width)
        The same width as ``num``; ``deg num[i] <= deg den[i]`` (causal).
    dt : float
        Sample time in seconds (finite, > 0).

    Examples
    --------
    >>> import numpy as np
    >>> h = SampledModels(np.array([[0.0, 0.5]]), np.array([[1.0, -0.5]]), 0.1)
    >>> len(h), h.tf(0).dt
    (1, 0.1)
    """

    num: np.ndarray
    den: np.ndarray
    dt: float

    def __post_init__(self) -> None:
        dt = check_sample_time(self.dt, "SampledModels: dt")
        num, den = np.asarray(self.num), np.asarray(self.den)
        for label, arr in (("num", num), ("den", den)):
            if arr.dtype.kind not in "iuf":
                raise InputError(f"SampledModels: {label} must be real numbers")
            if arr.ndim != 2 or arr.shape[1] == 0:
                raise InputError(f"SampledModels: {label} must have shape (n, degree + 1), "
                                 f"got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise InputError(f"SampledModels: {label} must be finite")
        if num.shape != den.shape:
            raise InputError(f"SampledModels: num has shape {num.shape} but den {den.shape}")
        zero = np.all(den == 0, axis=1)
        if np.any(zero):
            raise InputError(f"SampledModels: denominator of sample "
                             f"{int(np.flatnonzero(zero)[0])} is zero")
        deg_num, deg_den = _degrees(num), _degrees(den)
        if np.any(deg_num > deg_den):
            i = int(np.flatnonzero(deg_num > deg_den)[0])
            raise InputError(f"SampledModels: sample {i} is not causal (degree "
                             f"{deg_num[i]} numerator over degree {deg_den[i]} denominator)")
        lead = den[np.arange(den.shape[0]), den.shape[1] - 1 - deg_den][:, None]
        object.__setattr__(self, "num", _readonly(num / lead))
        object.__setattr__(self, "den", _readonly(den / lead))
        object.__setattr__(self, "dt", dt)

    def __len__(self) -> int:
        return self.num.shape[0]

    def tf(self, i: int):
        """Discrete transfer function of sample ``i`` (leading zeros stripped).

        Parameters
        ----------
        i : int
            Sample index (negative counts from the end).

        Returns
        -------
        control.TransferFunction
            With ``dt`` equal to the sample time.

        Examples
        --------
        >>> import numpy as np
        >>> h = SampledModels(np.array([[0.0, 1.0]]), np.array([[1.0, 0.0]]), 0.5)
        >>> g = h.tf(0)
        >>> g.num[0][0].tolist(), g.den[0][0].tolist(), g.dt
        ([1.0], [1.0, 0.0], 0.5)
        """
        import control

        n = len(self)
        if not isinstance(i, (numbers.Integral, np.integer)) or isinstance(i, bool):
            raise InputError(f"SampledModels.tf: sample index must be an int, got {i!r}")
        if not -n <= i < n:
            raise InputError(f"SampledModels.tf: sample index {i} out of range for {n} samples")
        num = np.trim_zeros(self.num[i], "f")
        den = np.trim_zeros(self.den[i], "f")
        return control.TransferFunction(num if num.size else np.zeros(1), den, self.dt)

    def freqresp(self, omega: ArrayLike, *, check_finite: bool = True) -> np.ndarray:
        """Frequency response ``H_i(exp(j omega dt))`` of every sample.

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s, shape ``(n_omega,)``, each in ``[0, pi/dt]``.
        check_finite : bool, default True
            Raise :class:`~qftopt.exceptions.InputError` if a value is not finite (a
            pole on the unit circle at one of the frequencies, e.g. an integrator at
            ``omega = 0``).

        Returns
        -------
        ndarray of complex, shape (n_omega, n)

        Examples
        --------
        >>> import numpy as np
        >>> h = SampledModels(np.array([[0.0, 0.5]]), np.array([[1.0, -0.5]]), 0.1)
        >>> np.round(h.freqresp([0.0]), 12).tolist()
        [[(1+0j)]]
        """
        w = np.atleast_1d(np.asarray(omega))
        if w.dtype.kind not in "iuf" or w.ndim != 1 or w.size == 0:
            raise InputError(f"SampledModels.freqresp: omega must be a non-empty 1-D array "
                             f"of real frequencies in rad/s, got {omega!r}")
        w = w.astype(float)
        nyq = np.pi / self.dt
        bad = ~((w >= 0) & (w <= nyq * (1 + 4 * np.finfo(float).eps)))
        if np.any(bad):
            raise InputError(f"SampledModels.freqresp: omega = {float(w[bad][0])!r} rad/s "
                             f"is outside [0, pi/dt] = [0, {nyq!r}] (dt = {self.dt!r} s)")
        z = np.exp(1j * np.minimum(w, nyq) * self.dt)[:, None]
        with np.errstate(all="ignore"):
            resp = _polyval_rows(self.num, z) / _polyval_rows(self.den, z)
        if check_finite and not np.all(np.isfinite(resp)):
            k, i = np.argwhere(~np.isfinite(resp))[0]
            raise InputError(f"SampledModels.freqresp: sample {i} has a pole on the unit "
                             f"circle at omega = {float(w[k])!r} rad/s")
        return resp

    def subset(self, indices: ArrayLike) -> SampledModels:
        """The samples at ``indices`` (an index array or a boolean mask).

        Parameters
        ----------
        indices : array_like of int or bool

        Returns
        -------
        SampledModels

        Examples
        --------
        >>> import numpy as np
        >>> h = SampledModels(np.array([[0.0, 1.0], [0.0, 2.0]]), np.ones((2, 2)), 0.1)
        >>> h.subset([1]).num.tolist()
        [[0.0, 2.0]]
        """
        idx = np.asarray(indices)
        n = len(self)
        if idx.dtype == bool:
            if idx.shape != (n,):
                raise InputError(f"SampledModels.subset: mask of shape {idx.shape} for {n} "
                                 "samples")
            idx = np.flatnonzero(idx)
        elif idx.dtype.kind not in "iu" or idx.ndim != 1:
            raise InputError(f"SampledModels.subset: indices must be a 1-D array of ints, "
                             f"got {indices!r}")
        if idx.size and (idx.min() < -n or idx.max() >= n):
            raise InputError(f"SampledModels.subset: index out of range for {n} samples")
        return SampledModels(self.num[idx], self.den[idx], self.dt)


def zoh_equivalent(models: RationalModels, T: float) -> SampledModels:
    """Exact zero-order-hold equivalents ``H_i(z)`` of every plant of ``models``.

    Delays that are not a multiple of ``T`` are exact (modified z-transform); the delay's
    powers of ``z`` are in the denominator (see the module docstring for the form).

    Parameters
    ----------
    models : RationalModels
        ``n`` plants ``num_i(s) / den_i(s) * exp(-delay_i s)``, each proper.
    T : float
        Sample time in seconds (finite, > 0).

    Returns
    -------
    SampledModels
        ``n`` pulse transfer functions with ``dt = T``.

    Raises
    ------
    InputError
        ``T`` not finite or ``<= 0``, ``models`` not a RationalModels, or an improper
        plant (the message names the sample).

    Examples
    --------
    >>> import numpy as np
    >>> from qftopt.plant import RationalModels
    >>> m = RationalModels(np.array([[1.0]]), np.array([[1.0, 1.0]]), np.zeros(1))
    >>> h = zoh_equivalent(m, 0.1)
    >>> np.round(h.num, 6).tolist(), np.round(h.den, 6).tolist()
    ([[0.0, 0.095163]], [[1.0, -0.904837]])
    """
    T = check_sample_time(T)
    if not isinstance(models, RationalModels):
        raise InputError(f"zoh_equivalent: models must be a RationalModels, got "
                         f"{type(models).__name__}")
    num, den, order = _normalized(models)
    k, theta = split_delay(models.delay, T)
    frac = theta > 0
    n_plants = len(models)
    # one spare leading column: a theta == 0 group block has a leading zero column
    width = int(np.max(order + k + frac)) + 2 if n_plants else 2
    out_num = np.zeros((n_plants, width))
    out_den = np.zeros((n_plants, width))
    for n_states in np.unique(order):
        rows = np.flatnonzero(order == n_states)
        w = int(n_states) + 1
        gnum, gden = _group_pulse(num[rows, -w:], den[rows, -w:], theta[rows], T)
        start = width - gnum.shape[1] + np.zeros_like(k[rows])
        _place(out_num, rows, gnum, start)
        _place(out_den, rows, gden, start - k[rows])   # z^k: whole periods of delay
    return SampledModels(out_num[:, 1:], out_den[:, 1:], T)


# -- internals --------------------------------------------------------------------------
def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _degrees(coef: np.ndarray) -> np.ndarray:
    """Degree of every row's polynomial (-1 for a zero row)."""
    nz = coef != 0
    first = np.argmax(nz, axis=1)
    return np.where(nz.any(axis=1), coef.shape[1] - 1 - first, -1)


def _polyval_rows(coef: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Evaluate every row of ``coef`` (n, p) at ``z`` (k, 1) -> (k, n)."""
    acc = np.empty((z.shape[0], coef.shape[0]), dtype=complex)
    acc[...] = coef[:, 0]
    for j in range(1, coef.shape[1]):
        acc = acc * z + coef[:, j]
    return acc


def _normalized(models: RationalModels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Numerator and monic denominator on a common width, and each plant's order."""
    order = _degrees(models.den)
    deg_num = _degrees(models.num)
    if np.any(deg_num > order):
        i = int(np.flatnonzero(deg_num > order)[0])
        raise InputError(f"zoh_equivalent: plant {i} is improper (numerator degree "
                         f"{deg_num[i]} > denominator degree {order[i]}); a ZOH equivalent "
                         "needs a proper plant")
    width = max(models.num.shape[1], models.den.shape[1])
    num = np.zeros((len(models), width))
    den = np.zeros((len(models), width))
    num[:, width - models.num.shape[1]:] = models.num
    den[:, width - models.den.shape[1]:] = models.den
    lead = den[np.arange(len(models)), width - 1 - order][:, None]
    return num / lead, den / lead, order


def _place(out: np.ndarray, rows: np.ndarray, block: np.ndarray, start: np.ndarray) -> None:
    """Write ``block[j]`` into ``out[rows[j], start[j]:start[j] + block.shape[1]]``."""
    cols = start[:, None] + np.arange(block.shape[1])
    out[rows[:, None], cols] = block


def _group_pulse(num: np.ndarray, den: np.ndarray, theta: np.ndarray, T: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Pulse transfer functions of ``m`` plants of one order ``n`` (delay periods excluded).

    ``num``, ``den``: (m, n + 1), ``den`` monic. Returns ``(N, P)`` of shape (m, n + 2)
    with ``H = N / P``; ``P = z * prod(z - e^{pT})`` where ``theta > 0`` and
    ``prod(z - e^{pT})`` (a leading zero column) where ``theta == 0``.
    """
    m, n = num.shape[0], num.shape[1] - 1
    d = num[:, 0]
    c = num[:, 1:] - d[:, None] * den[:, 1:]          # (m, n)
    frac = theta > 0
    poles_poly = np.ones((m, 1))
    n0 = n1 = np.zeros((m, 0))
    if n > 0:
        a_mat = np.zeros((m, n, n))
        a_mat[:, 0, :] = -den[:, 1:]
        a_mat[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        phi, gamma0, gamma1 = _sampled_state(a_mat, theta, T)
        poles_poly = _poly_from_roots(np.exp(np.linalg.eigvals(a_mat) * T))
        n0, n1 = _markov_numerators(phi, np.stack([gamma0, gamma1], axis=2), c,
                                    poles_poly)
    # theta > 0: z*N0 + N1 + D*P over z*P (length n + 2); theta = 0: N0 + D*P over P
    ext_num = np.zeros((m, n + 2))
    ext_num[:, 1:n + 1] += n0
    ext_num[:, 2:] += n1
    ext_num[frac, 1:] += d[frac, None] * poles_poly[frac]      # D u[k-1]
    ext_num[~frac, :n + 1] += d[~frac, None] * poles_poly[~frac]  # D u[k]: z D P / z P
    ext_den = np.zeros((m, n + 2))
    ext_den[:, :n + 1] = poles_poly
    # theta == 0 rows: gamma1 = 0 and the common factor z cancels (drop the trailing 0)
    ext_num[~frac] = np.concatenate([np.zeros((np.sum(~frac), 1)),
                                     ext_num[~frac, :n + 1]], axis=1)
    ext_den[~frac] = np.concatenate([np.zeros((np.sum(~frac), 1)),
                                     ext_den[~frac, :n + 1]], axis=1)
    return ext_num, ext_den


# Pade(13) scaling and squaring (Higham, SIAM J. Matrix Anal. Appl. 26 (2005) 1179-1193)
_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
           1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
           33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def _expm_batched(a: np.ndarray) -> np.ndarray:
    """Matrix exponentials of stacked matrices (m, p, p), vectorized over the stack.

    ``scipy.linalg.expm`` accepts a stack but runs its Pade step matrix by matrix in
    Python; this is the same scaling-and-squaring method (degree 13, each matrix scaled
    by its own power of 2) with every step a stacked numpy operation. The only loop is
    over the squarings (at most ``log2(max norm / 5.37)``).
    """
    m, p = a.shape[0], a.shape[1]
    norm = np.max(np.sum(np.abs(a), axis=1), axis=1)          # 1-norm of every matrix
    with np.errstate(divide="ignore"):
        squarings = np.maximum(0, np.ceil(np.log2(norm / _THETA13))).astype(np.int64)
    squarings[norm == 0] = 0
    a = a / np.exp2(squarings)[:, None, None]
    b = _PADE13
    eye = np.broadcast_to(np.eye(p), (m, p, p))
    a2 = a @ a
    a4 = a2 @ a2
    a6 = a4 @ a2
    u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2)
             + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * eye)
    v = a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 \
        + b[0] * eye
    r = np.linalg.solve(v - u, v + u)
    for j in range(int(squarings.max(initial=0))):
        more = squarings > j
        r[more] = r[more] @ r[more]
    return r


def _sampled_state(a_mat: np.ndarray, theta: np.ndarray, T: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Phi``, ``Gamma0``, ``Gamma1`` of (m, n, n) companion matrices (``B = e1``)."""
    m, n = a_mat.shape[0], a_mat.shape[1]
    aug = np.zeros((m, n + 1, n + 1))
    aug[:, :n, :n] = a_mat
    aug[:, 0, n] = 1.0
    e_main = _expm_batched(aug * (T - theta)[:, None, None])
    e_frac = _expm_batched(aug * theta[:, None, None])
    e_frac[theta == 0] = np.eye(n + 1)              # exactly: no fraction of a period
    phi_main = e_main[:, :n, :n]
    phi = phi_main @ e_frac[:, :n, :n]
    gamma0 = e_main[:, :n, n]
    gamma1 = np.einsum("mij,mj->mi", phi_main, e_frac[:, :n, n])
    return phi, gamma0, gamma1


def _poly_from_roots(roots: np.ndarray) -> np.ndarray:
    """Monic real polynomials (m, n + 1) with the given roots (m, n) (conjugate pairs)."""
    m, n = roots.shape
    coef = np.zeros((m, n + 1), dtype=complex)
    coef[:, 0] = 1.0
    for j in range(n):
        coef[:, 1:j + 2] = coef[:, 1:j + 2] - roots[:, j:j + 1] * coef[:, :j + 1]
    return coef.real


def _markov_numerators(phi: np.ndarray, gammas: np.ndarray, c: np.ndarray,
                       poles_poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Numerators of ``C (zI - Phi)^-1 Gamma`` over ``poles_poly`` from Markov parameters.

    With ``h_j = C Phi^j Gamma`` and ``P(z) = sum_i a_i z^(n-i)``, the numerator's
    coefficient of ``z^(n-1-j)`` is ``sum_{i<=j} a_i h_{j-i}`` (j = 0..n-1).
    """
    n = phi.shape[1]
    markov = np.empty((phi.shape[0], n, gammas.shape[2]))
    vec = gammas
    for j in range(n):
        markov[:, j] = np.einsum("mi,mik->mk", c, vec)
        vec = phi @ vec
    numer = np.zeros_like(markov)
    for j in range(n):
        numer[:, j] = np.einsum("mi,mik->mk", poles_poly[:, j::-1], markov[:, :j + 1])
    return numer[:, :, 0], numer[:, :, 1]
