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
module or an object with ``log``, ``exp``, ``atan2``, ``cos``, ``sin`` (and
``tan`` for a discrete structure evaluated at symbolic frequencies).

Discrete controllers (``dt = T``)
---------------------------------
With ``dt = T`` the same parameters describe ``G_w(w)``, the controller in the
w' plane ``w = (2/T)(z - 1)/(z + 1)`` (:mod:`qftopt.wplane`, an exact change
of variable): real roots ``-exp(theta)`` and pairs ``(omega_n, zeta)`` of
``G_w`` in the open left half w'-plane, integrators at ``w = 0``. In z that is
a controller with every pole and zero inside the unit circle (stable and
minimum phase by construction, real and complex roots) and integrators at
``z = 1``. Frequencies stay physical: :meth:`ControllerStructure.log_response`
takes ``omega`` in rad/s and evaluates ``G_w(j nu)`` at ``nu = warp(omega, T) =
(2/T) tan(omega T/2)``, which *is* ``G(exp(j omega T))``; :meth:`to_tf` returns
the discrete transfer function in z; :meth:`polynomials` and
:meth:`polynomial_coefficients` stay in w' (what the stability machinery, written
for s-polynomials, needs: a closed loop is stable in z if and only if its w'
image is Hurwitz). Root magnitudes (``factors``, ``bounds``) are in w' units
(rad/s of ``nu``), equal to rad/s of ``omega`` to first order at low frequency.

The high-frequency cost of a discrete controller is its gain at the Nyquist
frequency, ``|G(-1)|`` (``z = -1`` is ``w = inf``): ``G(-1) = k`` when the w'
relative degree is 0. For a w' relative degree ``r >= 1``, ``G`` has ``r`` zeros
at ``z = -1`` (``G(-1) = 0``) and :meth:`hf_gain` is the w' high-frequency gain
``k = lim nu^r |G_w(j nu)|``, the factor that multiplies sensor noise just
below Nyquist. In both cases it is the leading coefficient ratio ``exp(x[0])``,
so the synthesis objective stays linear.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .exceptions import InputError

__all__ = ["ControllerStructure", "lead_lag", "pid", "ROOT_CAP_FACTOR", "ROOT_CAP_OMEGA"]

#: A discrete structure's root magnitudes (in w', nu units) are at most ``ROOT_CAP_FACTOR`` times
#: ``warp(ROOT_CAP_OMEGA * pi/T)``: ``4 warp(0.9 pi/T) = 50.5/T``, a real root at ``z = -0.924``. The
#: synthesis' frequency grid reaches ``nu = warp(0.999 pi/T) = 1273/T``, 25 times further: no root is
#: parked beyond what the grid sees (in z every root stays inside the unit circle anyway).
ROOT_CAP_FACTOR = 4.0
ROOT_CAP_OMEGA = 0.9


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
    dt : float, optional
        Sample time (s) of a discrete controller: the parameters are then those of
        its w'-plane form ``G_w(w)`` (see the module docstring); ``None``: continuous.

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

    A discrete 1/1 controller at ``T = 0.1`` s: its pole and zero lie inside the unit circle.

    >>> d = ControllerStructure(1, 1, dt=0.1)
    >>> Gd = d.to_tf(np.log([2.0, 1.0, 5.0]))
    >>> Gd.dt, bool(np.all(np.abs(np.r_[Gd.poles(), Gd.zeros()]) < 1))
    (0.1, True)
    """

    zeros: int
    poles: int
    integrators: int = 0
    complex_pairs: bool = True
    zero_pairs: int | None = None
    pole_pairs: int | None = None
    damping: tuple[float, float] = (0.05, 1.0)
    dt: float | None = None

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
        if self.dt is not None:
            from .zoh import check_sample_time

            object.__setattr__(self, "dt", check_sample_time(self.dt, "ControllerStructure: dt"))

    # ------------------------------------------------------------ time base
    @property
    def discrete(self) -> bool:
        """True for a discrete structure (``dt`` set)."""
        return self.dt is not None

    @property
    def nyquist(self) -> float:
        """``pi / dt`` (rad/s) of a discrete structure, ``inf`` for a continuous one."""
        return math.inf if self.dt is None else math.pi / self.dt

    def plane_frequency(self, omega: Any) -> np.ndarray:
        """The frequency at which the structure's rational is evaluated: ``omega`` itself (s plane) or,
        for a discrete structure, ``nu = warp(omega, dt) = (2/dt) tan(omega dt/2)`` (w' plane; ``inf``
        at ``omega = pi/dt``).

        Examples
        --------
        >>> ControllerStructure(0, 1, dt=0.1).plane_frequency([0.0, 5 * np.pi]).round(6).tolist()
        [0.0, 20.0]
        """
        om = np.asarray(omega, dtype=float)
        if self.dt is None:
            return om
        from .wplane import warp

        return warp(om, self.dt)

    def _plane(self, omega: Any, ops: Any) -> Any:
        """``plane_frequency`` for numeric ``omega``; for a symbolic one, ``(2/T) tan(omega T/2)``."""
        if ops is np or isinstance(omega, (np.ndarray, list, tuple, float, int, np.floating, np.integer)):
            return self.plane_frequency(omega)
        if self.dt is None:
            return omega
        return (2.0 / self.dt) * ops.tan(omega * (self.dt / 2.0))

    def root_cap(self) -> float:
        """Largest root magnitude a discrete structure allows (w', nu units):
        ``ROOT_CAP_FACTOR * warp(ROOT_CAP_OMEGA * pi/dt)``; ``inf`` for a continuous structure.

        Examples
        --------
        >>> round(ControllerStructure(1, 1, dt=0.01).root_cap(), 1)
        5051.0
        """
        if self.dt is None:
            return math.inf
        return ROOT_CAP_FACTOR * (2.0 / self.dt) * math.tan(ROOT_CAP_OMEGA * math.pi / 2.0)

    def root_range(self, omega_min: float, omega_max: float) -> tuple[float, float]:
        """Root magnitudes (the structure's own units) for the physical band ``[omega_min, omega_max]``
        (rad/s): the band itself (continuous) or, for a discrete structure, its w' image
        ``[warp(omega_min), warp(omega_max)]`` with the upper end at most :meth:`root_cap` (an
        ``omega_max`` at or above ``pi/dt`` gives the cap).

        Examples
        --------
        >>> ControllerStructure(1, 1).root_range(0.1, 1e3)
        (0.1, 1000.0)
        >>> lo, hi = ControllerStructure(1, 1, dt=0.01).root_range(0.1, 1e3)
        >>> round(lo, 6), round(hi, 1)
        (0.1, 5051.0)
        """
        lo, hi = float(omega_min), float(omega_max)
        if not (0 < lo < hi):
            raise InputError(f"ControllerStructure: need 0 < omega_min < omega_max, got [{omega_min}, {omega_max}]")
        if self.dt is None:
            return lo, hi
        cap = self.root_cap()
        nyq = self.nyquist
        nlo = float(self.plane_frequency(min(lo, 0.5 * nyq)))
        nhi = cap if hi >= nyq else min(float(self.plane_frequency(hi)), cap)
        if not nhi > nlo:
            nhi = max(nlo * 10.0, cap)
        return nlo, nhi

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
        """``"zeros/poles"`` (with ``+Ni`` for integrators), e.g. ``"2/2"``; a discrete structure adds
        its sample time, ``"2/2 (dt = 0.01 s)"``."""
        out = f"{self.zeros}/{self.poles}" + (f"+{self.integrators}i" if self.integrators else "")
        return out if self.dt is None else f"{out} (dt = {self.dt:g} s)"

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
        within ``gain``, dampings within ``damping``. For a discrete structure
        the band is physical and the roots (in w') lie within its image
        :meth:`root_range`: ``[warp(omega_min), warp(omega_max)]``, the upper
        end at most :meth:`root_cap` (``4 warp(0.9 pi/T)``).

        Examples
        --------
        >>> lo, hi = ControllerStructure(0, 1).bounds(1.0, 100.0)
        >>> np.exp(lo[1]).round(6), np.exp(hi[1]).round(6)
        (np.float64(1.0), np.float64(100.0))
        >>> lo, hi = ControllerStructure(0, 1, dt=0.01).bounds(1.0, 1000.0)   # 1000 > pi/T: the cap
        >>> np.exp(hi[1]).round(1)
        np.float64(5051.0)
        """
        if not (0 < omega_min < omega_max) or not (0 < gain[0] < gain[1]):
            raise InputError("ControllerStructure.bounds: need 0 < omega_min < omega_max and 0 < gain")
        rlo, rhi = self.root_range(omega_min, omega_max)
        lo = np.full(self.n_params, math.log(rlo))
        hi = np.full(self.n_params, math.log(rhi))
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
        """Numerator and denominator coefficients (highest power first), in ``s`` or, for a discrete
        structure, in ``w'`` (the coefficients in z are those of :meth:`to_tf`)."""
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
        """The controller as a ``control.TransferFunction`` (continuous, or discrete with ``dt`` and
        coefficients in z: :func:`qftopt.wplane.tf_from_w` of the w' form).

        Examples
        --------
        >>> G = ControllerStructure(0, 1, integrators=1).to_tf([np.log(5.0), np.log(2.0)])
        >>> G.den[0][0].tolist()
        [1.0, 2.0, 0.0]
        >>> Gd = ControllerStructure(0, 0, integrators=1, dt=0.1).to_tf([np.log(5.0)])   # 5/w
        >>> [round(float(c), 6) for c in Gd.num[0][0]], Gd.den[0][0].tolist()      # 0.25 (z + 1)/(z - 1)
        ([0.25, 0.25], [1.0, -1.0])
        """
        import control

        num, den = self.polynomials(x)
        if self.dt is None:
            return control.tf(num, den)
        from .wplane import tf_from_w

        return tf_from_w(control.tf(num, den), self.dt)

    def hf_gain(self, x: Any) -> float:
        """``k_hf = lim s^r G(s)`` (the gain parameter, since all factors are monic).

        For a discrete structure the same parameter is the w' high-frequency gain
        ``lim nu^r |G_w(j nu)|``: the gain at the Nyquist frequency ``|G(-1)|`` when the w' relative
        degree is 0 (for ``r >= 1`` ``G(-1) = 0``; see the module docstring).

        Examples
        --------
        >>> d = ControllerStructure(1, 1, dt=0.05)
        >>> x = np.log([3.0, 2.0, 40.0])
        >>> round(d.hf_gain(x), 12), round(abs(complex(d.to_tf(x)(-1.0))), 12)
        (3.0, 3.0)
        """
        return float(np.exp(self._check(x)[0]))

    def _tf_polynomials(self, G: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` of ``G`` in the structure's plane (``s``, or ``w'`` via :func:`tf_to_w`)."""
        import control

        from .timebase import check_timebase

        if isinstance(G, (int, float, np.floating, np.integer)) and not isinstance(G, bool):
            return np.array([float(G)]), np.array([1.0])
        if not isinstance(G, control.TransferFunction) and not (hasattr(G, "num") and hasattr(G, "den")):
            raise InputError(f"from_tf: expected a control.TransferFunction or a number, got {type(G).__name__}")
        check_timebase(G, self.dt, "from_tf: the transfer function", f"the structure {self.label}")
        if self.dt is not None:
            from .wplane import tf_to_w

            G = tf_to_w(G)
        return np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float)

    def from_tf(self, G: Any, *, tol: float = 1e-6) -> np.ndarray:
        """Parameters of a transfer function that fits this structure.

        A discrete structure takes a discrete ``G`` of the same sample time (its
        w' form is fitted, :func:`qftopt.wplane.tf_to_w`); a plain number is a
        gain for either.

        Raises
        ------
        InputError
            If ``G`` has right-half-plane or imaginary-axis roots (other than
            the structure's integrators), the wrong numbers of roots, a
            negative gain, or complex roots where the structure has none; a
            continuous ``G`` for a discrete structure and the reverse.

        Examples
        --------
        >>> d = ControllerStructure(1, 1, dt=0.05)
        >>> x = np.log([3.0, 2.0, 40.0])
        >>> bool(np.allclose(d.from_tf(d.to_tf(x)), x, atol=1e-9))
        True
        """
        num, den = self._tf_polynomials(G)
        return self.from_polynomials(num, den, tol=tol)

    def from_polynomials(self, num: Any, den: Any, *, tol: float = 1e-6) -> np.ndarray:
        """Parameters of ``num / den`` given in the structure's own plane (``s``, or ``w'`` for a
        discrete structure; highest power first): :meth:`from_tf` without the conversion.

        Examples
        --------
        >>> ControllerStructure(0, 1, dt=0.1).from_polynomials([2.0], [1.0, 4.0]).round(6).tolist()
        [0.693147, 1.386294]
        """
        num = np.trim_zeros(np.asarray(num, float).ravel(), "f")
        den = np.trim_zeros(np.asarray(den, float).ravel(), "f")
        if den.size == 0:
            raise InputError("from_tf: the denominator is zero")
        if num.size == 0:
            raise InputError("from_tf: the controller is zero")
        k = num[0] / den[0]
        if k <= 0:
            raise InputError(f"from_tf: the high-frequency gain {k:g} is not positive")
        zr = np.roots(num) if num.size > 1 else np.zeros(0, complex)
        pr = np.roots(den) if den.size > 1 else np.zeros(0, complex)
        scale = max(1.0, *np.abs(pr)) if pr.size else 1.0
        at0 = np.abs(pr) <= tol * scale
        origin, half = ("s = 0", "the open left half plane") if self.dt is None else \
            ("z = 1 (w' = 0)", "the open unit disc (the open left half w'-plane)")
        if int(at0.sum()) != self.integrators:
            raise InputError(f"from_tf: {int(at0.sum())} poles at {origin}, the structure has {self.integrators}")
        if self.integrators and den.size - 1 > self.integrators:
            # the other poles from the denominator without its trailing coefficients (exact for exact
            # integrators; for nearly exact ones, e.g. a discrete controller's w' form, far more accurate
            # than the roots of the whole denominator, which perturb a cluster at 0 by sqrt(eps))
            pr = np.roots(den[:den.size - self.integrators])
        else:
            pr = pr[~at0]
        out = [math.log(k)]
        for what, roots, n_pairs, n in (("zeros", zr, self.zero_pairs, self.zeros),
                                        ("poles", pr, self.pole_pairs, self.poles)):
            if roots.size != n:
                raise InputError(f"from_tf: {roots.size} {what}, the structure has {n}")
            if np.any(roots.real >= 0):
                raise InputError(f"from_tf: {what} must be in {half}, got {roots}"
                                 + (" (w' roots)" if self.dt is not None else ""))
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
        (``ops=casadi``); ``omega`` is a numpy vector (or, with CasADi, a
        symbol). For a discrete structure ``omega`` is physical (rad/s, in
        ``[0, pi/dt]``) and the value is ``G(exp(j omega dt)) = G_w(j nu)``,
        ``nu = warp(omega, dt)``; at ``omega = pi/dt`` (``nu = inf``) the exact
        limit: ``ln k`` and phase 0 for a w' relative degree 0, ``-inf`` and
        ``-r pi/2`` otherwise.

        Examples
        --------
        >>> st = ControllerStructure(1, 2)
        >>> x = np.log([3.0, 2.0, 10.0, 50.0])
        >>> lm, ph = st.log_response(x, np.array([1.0, 20.0]))
        >>> G = st.to_tf(x)(1j * np.array([1.0, 20.0]))
        >>> bool(np.allclose(np.exp(lm + 1j * ph), G))
        True
        >>> d = ControllerStructure(1, 2, dt=0.01)
        >>> w = np.array([1.0, 200.0, 100 * np.pi])
        >>> lm, ph = d.log_response(x, w)
        >>> bool(np.allclose(np.exp(lm + 1j * ph), d.to_tf(x)(np.exp(1j * w * 0.01)), rtol=1e-10, atol=1e-14))
        True
        """
        if self.dt is None:
            om = np.asarray(omega, dtype=float) if ops is np else omega
            return self._plane_log_response(x, om, ops)
        nu = self._plane(omega, ops)
        if not isinstance(nu, np.ndarray):
            return self._plane_log_response(x, nu, ops)           # a symbolic frequency: finite by construction
        inf = np.isinf(nu)
        if not inf.any():
            return self._plane_log_response(x, nu, ops)
        fin = (~inf).astype(float)
        lm, ph = self._plane_log_response(x, np.where(inf, 1.0, nu), ops)
        r = self.relative_degree
        lm = lm * fin + (x[0] * (1.0 - fin) if r == 0 else np.where(inf, -np.inf, 0.0))
        ph = ph * fin + (1.0 - fin) * (-r * math.pi / 2)
        return lm, ph

    def _plane_log_response(self, x: Any, om: Any, ops: Any) -> tuple[Any, Any]:
        """``(ln|G_p(j om)|, arg G_p(j om))`` of the rational in the structure's plane at ``om``."""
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
        om = self.plane_frequency(omega)
        inf = np.isinf(om)
        if inf.any():
            om = np.where(inf, 1.0, om)
        Jm, Jp = self._plane_jacobian(x, om)
        if inf.any():      # omega = pi/dt: the limit depends on the gain alone
            Jm[inf], Jp[inf] = 0.0, 0.0
            Jm[inf, 0] = 1.0
        return Jm, Jp

    def _plane_jacobian(self, x: np.ndarray, om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`log_response_jacobian` at the plane frequencies ``om`` (finite)."""
        om = np.atleast_1d(om)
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
        conditions); in ``w'`` for a discrete structure (as :meth:`polynomials`)."""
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
        start at damping 0.7 (clipped to the bounds). For a discrete structure
        the band is physical and the roots are spread over its w' image
        (:meth:`root_range`, at most :meth:`root_cap`).

        Examples
        --------
        >>> st = ControllerStructure(1, 1)
        >>> np.exp(st.spread_start(1.0, 100.0)[1:]).round(3).tolist()
        [3.162, 31.623]
        """
        lo, hi = self.root_range(omega_low, omega_high) if omega_low < omega_high else (omega_low, omega_high)
        a, b = math.log(lo), math.log(hi)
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
        return [ControllerStructure(self.zeros, self.poles, self.integrators, True, zp, pp, self.damping, self.dt)
                for zp in range(self.zero_pairs, -1, -1) for pp in range(self.pole_pairs, -1, -1)]

    def to_dict(self) -> dict:
        """JSON-ready description (``dt``: ``None`` for a continuous structure).

        Examples
        --------
        >>> ControllerStructure(1, 2, dt=0.01).to_dict()["dt"]
        0.01
        """
        return {"zeros": self.zeros, "poles": self.poles, "integrators": self.integrators,
                "complex_pairs": self.complex_pairs, "zero_pairs": self.zero_pairs,
                "pole_pairs": self.pole_pairs, "damping": list(self.damping), "dt": self.dt}


def lead_lag(*, integrators: int = 0, dt: float | None = None) -> ControllerStructure:
    """Lead or lag compensator ``k (s + z)/(s + p)`` (which one is decided by the solver).

    Examples
    --------
    >>> lead_lag().label, lead_lag(dt=0.01).label
    ('1/1', '1/1 (dt = 0.01 s)')
    """
    return ControllerStructure(1, 1, integrators=integrators, dt=dt)


def pid(*, filtered: bool = True, dt: float | None = None) -> ControllerStructure:
    """PID ``k (s^2 + 2 zeta w s + w^2) / (s (s + p))`` (derivative filter pole ``p``).

    With ``filtered=False`` the improper ideal PID is not representable; a
    PI ``k (s + z)/s`` is returned instead.

    Examples
    --------
    >>> pid().label, pid(filtered=False).label
    ('2/1+1i', '1/0+1i')
    """
    if filtered:
        return ControllerStructure(2, 1, integrators=1, damping=(0.05, 10.0), dt=dt)
    return ControllerStructure(1, 0, integrators=1, dt=dt)


