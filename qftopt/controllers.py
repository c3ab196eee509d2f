"""Fixed-order controller structures: parameters <-> transfer function, high-frequency gain.

A :class:`ControllerStructure` describes

.. math::

    G(s) = k\\,\\frac{\\prod_i (s + z_i) \\prod_j (s^2 + 2\\zeta_j \\omega_j s + \\omega_j^2)}
                 {s^{n_I} \\prod_i (s + p_i) \\prod_j (s^2 + 2\\zeta_j \\omega_j s + \\omega_j^2)}

with every root in the open left half plane by construction: real roots are
``-exp(theta)``, complex pairs are given by their natural frequency
``exp(theta)`` and damping ``zeta`` in ``[zeta_min, zeta_max]`` (default
``(0.05, 1.0]``; see ``docs/synthesis.md``). All factors are monic, so the
leading coefficient ratio ``k`` *is* the high-frequency gain
``k_hf = lim_{s->oo} s^r G(s)`` (``r`` the relative degree), and the
synthesis objective ``log k_hf`` is linear in the parameters.

The parameter vector is laid out as ``[log k, log z_1, ..., (log w_j, zeta_j),
..., log p_1, ..., (log w_j, zeta_j), ...]`` (real zeros, zero pairs, real
poles, pole pairs).

The same formulas serve numpy (verification, starting points) and CasADi
(symbolic constraints): functions taking ``ops`` accept either the numpy
module or an object with ``log``, ``exp``, ``atan2``, ``cos``, ``sin``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .exceptions import InputError

__all__ = ["ControllerStructure", "lead_lag", "pid"]


def _nonneg_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise InputError(f"ControllerStructure: {name} must be a non-negative integer, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class ControllerStructure:
    """A fixed-order, stable and minimum-phase controller parametrization.

    Parameters
    ----------
    zeros, poles : int
        Number of finite zeros and of non-integrator poles.
    integrators : int, default 0
        Poles at ``s = 0``.
    complex_pairs : bool, default True
        Allow complex pairs: roots are grouped into as many pairs as possible
        (``zeros // 2`` and ``poles // 2``) unless ``zero_pairs`` /
        ``pole_pairs`` say otherwise.  ``False``: every root is real.
    zero_pairs, pole_pairs : int, optional
        Explicit number of complex-pair factors among the zeros / poles.
    damping : (float, float), default (0.05, 1.0)
        Bounds on the damping ratio of the pair factors.

    Examples
    --------
    >>> st = ControllerStructure(2, 2)
    >>> st.n_params, st.relative_degree, (st.zero_pairs, st.pole_pairs)
    (5, 0, (1, 1))
    >>> real = ControllerStructure(2, 2, complex_pairs=False)
    >>> import control
    >>> x = real.from_tf(control.tf([10, 30, 20], [1, 110, 1000]))
    >>> round(real.hf_gain(x), 6), np.exp(x[1:]).round(6).tolist()
    (10.0, [1.0, 2.0, 10.0, 100.0])
    """

    zeros: int
    poles: int
    integrators: int = 0
    complex_pairs: bool = True
    zero_pairs: int | None = None
    pole_pairs: int | None = None
    damping: tuple[float, float] = (0.05, 1.0)

    def __post_init__(self) -> None:
        z = _nonneg_int(self.zeros, "zeros")
        p = _nonneg_int(self.poles, "poles")
        i = _nonneg_int(self.integrators, "integrators")
        if z > p + i:
            raise InputError(
                f"ControllerStructure {z}/{p}: more zeros than poles (with {i} integrators) is improper")
        zp = (z // 2 if self.complex_pairs else 0) if self.zero_pairs is None else \
            _nonneg_int(self.zero_pairs, "zero_pairs")
        pp = (p // 2 if self.complex_pairs else 0) if self.pole_pairs is None else \
            _nonneg_int(self.pole_pairs, "pole_pairs")
        if 2 * zp > z or 2 * pp > p:
            raise InputError(f"ControllerStructure {z}/{p}: {zp} zero pairs / {pp} pole pairs do not fit")
        lo, hi = (float(v) for v in self.damping)
        if not (0.0 < lo <= hi) or not math.isfinite(hi):
            raise InputError(f"ControllerStructure: damping bounds must satisfy 0 < min <= max, got {self.damping}")
        object.__setattr__(self, "zero_pairs", zp)
        object.__setattr__(self, "pole_pairs", pp)
        object.__setattr__(self, "damping", (lo, hi))

    # ------------------------------------------------------------ layout
    @property
    def real_zeros(self) -> int:
        return self.zeros - 2 * self.zero_pairs

    @property
    def real_poles(self) -> int:
        return self.poles - 2 * self.pole_pairs

    @property
    def n_params(self) -> int:
        """Length of the parameter vector (gain, roots, pair dampings)."""
        return 1 + self.real_zeros + 2 * self.zero_pairs + self.real_poles + 2 * self.pole_pairs

    @property
    def relative_degree(self) -> int:
        """``poles + integrators - zeros``."""
        return self.poles + self.integrators - self.zeros

    @property
    def label(self) -> str:
        """``"zeros/poles"`` (with ``+Ni`` for integrators), e.g. ``"2/2"``."""
        return f"{self.zeros}/{self.poles}" + (f"+{self.integrators}i" if self.integrators else "")

    def _slices(self) -> dict[str, slice]:
        o = 1
        out = {}
        for name, n in (("zr", self.real_zeros), ("zc", 2 * self.zero_pairs),
                        ("pr", self.real_poles), ("pc", 2 * self.pole_pairs)):
            out[name] = slice(o, o + n)
            o += n
        return out

    def damping_indices(self) -> np.ndarray:
        """Indices of the damping parameters in the parameter vector."""
        s = self._slices()
        idx = [i for key in ("zc", "pc") for i in range(s[key].start + 1, s[key].stop, 2)]
        return np.array(idx, dtype=int)

    def bounds(self, omega_min: float = 1e-6, omega_max: float = 1e9,
               gain: tuple[float, float] = (1e-20, 1e20)) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the parameter vector.

        Root magnitudes within ``[omega_min, omega_max]`` (rad/s), the gain
        within ``gain``, dampings within ``damping``.

        Examples
        --------
        >>> lo, hi = ControllerStructure(0, 1).bounds(1.0, 100.0)
        >>> np.exp(lo[1]).round(6), np.exp(hi[1]).round(6)
        (np.float64(1.0), np.float64(100.0))
        """
        if not (0 < omega_min < omega_max) or not (0 < gain[0] < gain[1]):
            raise InputError("ControllerStructure.bounds: need 0 < omega_min < omega_max and 0 < gain")
        lo = np.full(self.n_params, math.log(omega_min))
        hi = np.full(self.n_params, math.log(omega_max))
        lo[0], hi[0] = math.log(gain[0]), math.log(gain[1])
        d = self.damping_indices()
        lo[d], hi[d] = self.damping
        return lo, hi

    def _check(self, x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=float).ravel()
        if x.size != self.n_params:
            raise InputError(f"ControllerStructure {self.label}: expected {self.n_params} parameters, got {x.size}")
        if not np.all(np.isfinite(x)):
            raise InputError(f"ControllerStructure {self.label}: parameters must be finite")
        return x

    # -------------------------------------------------------- conversion
    def factors(self, x: Any) -> dict[str, list]:
        """Decode a parameter vector: gain, real roots and ``(omega_n, zeta)`` pairs.

        Examples
        --------
        >>> ControllerStructure(1, 1).factors([0.0, 0.0, np.log(10.0)])["real_poles"]
        [10.000000000000002]
        """
        x = self._check(x)
        s = self._slices()
        zc, pc = x[s["zc"]], x[s["pc"]]
        return {"gain": float(np.exp(x[0])),
                "real_zeros": [float(v) for v in np.exp(x[s["zr"]])],
                "zero_pairs": [(float(np.exp(zc[i])), float(zc[i + 1])) for i in range(0, zc.size, 2)],
                "real_poles": [float(v) for v in np.exp(x[s["pr"]])],
                "pole_pairs": [(float(np.exp(pc[i])), float(pc[i + 1])) for i in range(0, pc.size, 2)]}

    def polynomials(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator coefficients (highest power first)."""
        f = self.factors(x)
        num = np.array([f["gain"]])
        den = np.array([1.0])
        for r in f["real_zeros"]:
            num = np.polymul(num, [1.0, r])
        for w, z in f["zero_pairs"]:
            num = np.polymul(num, [1.0, 2 * z * w, w * w])
        for r in f["real_poles"]:
            den = np.polymul(den, [1.0, r])
        for w, z in f["pole_pairs"]:
            den = np.polymul(den, [1.0, 2 * z * w, w * w])
        den = np.polymul(den, np.r_[1.0, np.zeros(self.integrators)])
        return num, den

    def to_tf(self, x: Any) -> "control.TransferFunction":
        """The controller as a ``control.TransferFunction``.

        Examples
        --------
        >>> G = ControllerStructure(0, 1, integrators=1).to_tf([np.log(5.0), np.log(2.0)])
        >>> G.den[0][0].tolist()
        [1.0, 2.0, 0.0]
        """
        import control

        num, den = self.polynomials(x)
        return control.tf(num, den)

    def hf_gain(self, x: Any) -> float:
        """``k_hf = lim s^r G(s)`` (the gain parameter, since all factors are monic)."""
        return float(np.exp(self._check(x)[0]))

    def from_tf(self, G: Any, *, tol: float = 1e-6) -> np.ndarray:
        """Parameters of a transfer function that fits this structure.

        Raises
        ------
        InputError
            If ``G`` has right-half-plane or imaginary-axis roots (other than
            the structure's integrators), the wrong numbers of roots, a
            negative gain, or complex roots where the structure has none.
        """
        if isinstance(G, (int, float, np.floating, np.integer)):
            import control

            G = control.tf([float(G)], [1.0])
        num = np.trim_zeros(np.asarray(G.num[0][0], float), "f")
        den = np.trim_zeros(np.asarray(G.den[0][0], float), "f")
        if num.size == 0:
            raise InputError("from_tf: the controller is zero")
        k = num[0] / den[0]
        if k <= 0:
            raise InputError(f"from_tf: the high-frequency gain {k:g} is not positive")
        zr = np.roots(num) if num.size > 1 else np.zeros(0, complex)
        pr = np.roots(den) if den.size > 1 else np.zeros(0, complex)
        scale = max(1.0, *np.abs(pr)) if pr.size else 1.0
        at0 = np.abs(pr) <= tol * scale
        if int(at0.sum()) != self.integrators:
            raise InputError(f"from_tf: {int(at0.sum())} poles at s = 0, the structure has {self.integrators}")
        pr = pr[~at0]
        out = [math.log(k)]
        for what, roots, n_pairs, n in (("zeros", zr, self.zero_pairs, self.zeros),
                                        ("poles", pr, self.pole_pairs, self.poles)):
            if roots.size != n:
                raise InputError(f"from_tf: {roots.size} {what}, the structure has {n}")
            if np.any(roots.real >= 0):
                raise InputError(f"from_tf: {what} must be in the open left half plane, got {roots}")
            real = sorted(float(-r.real) for r in roots if abs(r.imag) <= tol * abs(r))
            cplx = sorted((r for r in roots if r.imag > tol * abs(r)), key=abs)
            pairs = [(abs(r), -r.real / abs(r)) for r in cplx]
            # real roots may fill pair factors (zeta >= 1 up to the damping bound)
            while len(pairs) < n_pairs and len(real) >= 2:
                a, b = real.pop(0), real.pop(0)
                w = math.sqrt(a * b)
                pairs.append((w, (a + b) / (2 * w)))
            if len(pairs) != n_pairs:
                raise InputError(f"from_tf: {len(pairs)} complex pairs of {what}, the structure has {n_pairs}")
            for w, z in pairs:
                if not (self.damping[0] - 1e-9 <= z <= self.damping[1] + 1e-9):
                    raise InputError(f"from_tf: a pair of {what} has damping {z:.4g} outside {self.damping}")
            out += [math.log(r) for r in real]
            for w, z in pairs:
                out += [math.log(w), float(np.clip(z, *self.damping))]
        return np.array(out)

    # ------------------------------------------------ frequency response
    def log_response(self, x: Any, omega: Any, ops: Any = np) -> tuple[Any, Any]:
        """``(ln|G(j omega)|, arg G(j omega))`` with a continuous phase (radians).

        ``x`` may be a numpy vector (``ops=np``) or a CasADi symbol
        (``ops=casadi``); ``omega`` is a numpy vector.

        Examples
        --------
        >>> st = ControllerStructure(1, 2)
        >>> x = np.log([3.0, 2.0, 10.0, 50.0])
        >>> lm, ph = st.log_response(x, np.array([1.0, 20.0]))
        >>> G = st.to_tf(x)(1j * np.array([1.0, 20.0]))
        >>> bool(np.allclose(np.exp(lm + 1j * ph), G))
        True
        """
        om = np.asarray(omega, dtype=float) if ops is np else omega
        s = self._slices()
        w2 = om * om
        lm = x[0] + 0 * om
        ph = 0 * om
        for key, sign in (("zr", 1.0), ("pr", -1.0)):
            for i in range(s[key].start, s[key].stop):
                r = ops.exp(x[i])
                lm = lm + sign * 0.5 * ops.log(w2 + r * r)
                ph = ph + sign * ops.atan2(om, r)
        for key, sign in (("zc", 1.0), ("pc", -1.0)):
            for i in range(s[key].start, s[key].stop, 2):
                wn = ops.exp(x[i])
                re = wn * wn - w2
                im = 2.0 * x[i + 1] * wn * om
                lm = lm + sign * 0.5 * ops.log(re * re + im * im)
                ph = ph + sign * ops.atan2(im, re)
        if self.integrators:
            lm = lm - self.integrators * ops.log(om)
            ph = ph - self.integrators * (math.pi / 2)
        return lm, ph

    def log_response_jacobian(self, x: Any, omega: Any) -> tuple[np.ndarray, np.ndarray]:
        """Derivatives of ``(ln|G(j omega)|, arg G(j omega))`` with respect to ``x``.

        Returns two arrays of shape ``(len(omega), n_params)`` (analytic, numpy).

        Examples
        --------
        >>> st = ControllerStructure(2, 2, zero_pairs=1, pole_pairs=0)
        >>> x, om = np.array([0.5, np.log(3.0), 0.4, np.log(20.0), 1.0]), np.array([1.0, 5.0])
        >>> Jm, Jp = st.log_response_jacobian(x, om)
        >>> h = 1e-6 * np.eye(5)[2]
        >>> fd = (st.log_response(x + h, om)[1] - st.log_response(x - h, om)[1]) / 2e-6
        >>> bool(np.allclose(Jp[:, 2], fd, atol=1e-8))
        True
        """
        x = np.asarray(x, dtype=float)
        om = np.asarray(omega, dtype=float)
        s = self._slices()
        w2 = om * om
        Jm = np.zeros((om.size, self.n_params))
        Jp = np.zeros((om.size, self.n_params))
        Jm[:, 0] = 1.0
        for key, sign in (("zr", 1.0), ("pr", -1.0)):
            for i in range(s[key].start, s[key].stop):
                r = math.exp(x[i])
                d = w2 + r * r
                Jm[:, i] = sign * r * r / d
                Jp[:, i] = -sign * om * r / d
        for key, sign in (("zc", 1.0), ("pc", -1.0)):
            for i in range(s[key].start, s[key].stop, 2):
                wn, z = math.exp(x[i]), x[i + 1]
                re = wn * wn - w2
                im = 2.0 * z * wn * om
                d = re * re + im * im
                dre, dim = 2.0 * wn * wn, im          # d/d(ln wn)
                dim_z = 2.0 * wn * om                  # d/d(zeta)
                Jm[:, i] = sign * (re * dre + im * dim) / d
                Jp[:, i] = sign * (re * dim - im * dre) / d
                Jm[:, i + 1] = sign * im * dim_z / d
                Jp[:, i + 1] = sign * re * dim_z / d
        return Jm, Jp

    def polynomial_coefficients(self, x: Any, ops: Any = np) -> tuple[list, list]:
        """Numerator and denominator coefficients as lists (highest power
        first) of numpy floats or CasADi expressions (for in-solve stability
        conditions)."""
        s = self._slices()

        def mul(a: list, b: list) -> list:
            out = [0] * (len(a) + len(b) - 1)
            for i, ai in enumerate(a):
                for j, bj in enumerate(b):
                    out[i + j] = out[i + j] + ai * bj
            return out

        num: list = [ops.exp(x[0])]
        den: list = [1.0]
        for key, target in (("zr", "num"), ("pr", "den")):
            for i in range(s[key].start, s[key].stop):
                f = [1.0, ops.exp(x[i])]
                if target == "num":
                    num = mul(num, f)
                else:
                    den = mul(den, f)
        for key, target in (("zc", "num"), ("pc", "den")):
            for i in range(s[key].start, s[key].stop, 2):
                wn = ops.exp(x[i])
                f = [1.0, 2.0 * x[i + 1] * wn, wn * wn]
                if target == "num":
                    num = mul(num, f)
                else:
                    den = mul(den, f)
        den = den + [0.0] * self.integrators
        return num, den

    # ------------------------------------------------------ start points
    def spread_start(self, omega_low: float, omega_high: float, position: float = 0.5,
                     gain: float = 1.0, width: float = 1.0) -> np.ndarray:
        """A deterministic starting point: zeros log-spaced below, poles above ``position``.

        ``position`` in (0, 1) places the split between zeros and poles within
        the log band ``[omega_low, omega_high]``; ``width`` in (0, 1] is the
        fraction of the band on each side that the roots spread over; pairs
        start at damping 0.7 (clipped to the bounds).

        Examples
        --------
        >>> st = ControllerStructure(1, 1)
        >>> np.exp(st.spread_start(1.0, 100.0)[1:]).round(3).tolist()
        [3.162, 31.623]
        """
        a, b = math.log(omega_low), math.log(omega_high)
        mid = a + position * (b - a)
        zeta = float(np.clip(0.7, *self.damping))
        zr = np.linspace(mid - width * (mid - a), mid, self.real_zeros + self.zero_pairs + 2)[1:-1]
        pr = np.linspace(mid, mid + width * (b - mid), self.real_poles + self.pole_pairs + 2)[1:-1]
        out = [math.log(gain)]
        out += list(zr[:self.real_zeros])
        for v in zr[self.real_zeros:]:
            out += [v, zeta]
        out += list(pr[:self.real_poles])
        for v in pr[self.real_poles:]:
            out += [v, zeta]
        return np.array(out)

    def variants(self) -> list["ControllerStructure"]:
        """Every split of the roots into real roots and pairs allowed by this structure.

        ``ControllerStructure(2, 2)`` (one zero pair and one pole pair at
        most) has four variants: pairs or real roots, for zeros and poles.

        Examples
        --------
        >>> [(v.zero_pairs, v.pole_pairs) for v in ControllerStructure(2, 3).variants()]
        [(1, 1), (1, 0), (0, 1), (0, 0)]
        """
        return [ControllerStructure(self.zeros, self.poles, self.integrators, True, zp, pp, self.damping)
                for zp in range(self.zero_pairs, -1, -1) for pp in range(self.pole_pairs, -1, -1)]

    def to_dict(self) -> dict:
        return {"zeros": self.zeros, "poles": self.poles, "integrators": self.integrators,
                "complex_pairs": self.complex_pairs, "zero_pairs": self.zero_pairs,
                "pole_pairs": self.pole_pairs, "damping": list(self.damping)}


def lead_lag(*, integrators: int = 0) -> ControllerStructure:
    """Lead or lag compensator ``k (s + z)/(s + p)`` (which one is decided by the solver).

    Examples
    --------
    >>> lead_lag().label
    '1/1'
    """
    return ControllerStructure(1, 1, integrators=integrators)


def pid(*, filtered: bool = True) -> ControllerStructure:
    """PID ``k (s^2 + 2 zeta w s + w^2) / (s (s + p))`` (derivative filter pole ``p``).

    With ``filtered=False`` the improper ideal PID is not representable; a
    PI ``k (s + z)/s`` is returned instead.

    Examples
    --------
    >>> pid().label, pid(filtered=False).label
    ('2/1+1i', '1/0+1i')
    """
    if filtered:
        return ControllerStructure(2, 1, integrators=1, damping=(0.05, 10.0))
    return ControllerStructure(1, 0, integrators=1)


