"""Sampled plant families: the pulse transfer functions ``H(z; p)`` of an uncertain plant.

A :class:`SampledPlant` is the discrete-time counterpart of :class:`~qftopt.plant.UncertainPlant`:
the same box of real parameters ``p`` and nominal point, and for every point of the box a pulse
transfer function ``H(z; p)`` with the sample time ``dt = T`` (``z = exp(j omega T)``, ``omega``
in ``[0, pi/T]``). It is made in one of two ways:

* :meth:`UncertainPlant.discretize` (``SampledPlant.from_continuous``): the exact zero-order-hold
  (ZOH) equivalent of every continuous plant ``P(s; p)`` of the box, by
  :func:`qftopt.zoh.zoh_equivalent` on the plant's rational models (batched over the plants; a
  delay that is not a multiple of ``T`` is exact, by the modified z-transform);
* :meth:`SampledPlant.from_expression`: a plant given directly in ``z``, a safe expression in the
  variable ``z`` and the parameters (the same whitelist parser as
  :meth:`UncertainPlant.from_expression`; ``z**-1`` and ``exp`` of constants allowed), whose
  rational models are extracted with the same vectorized :class:`~qftopt.plant.RationalArray`
  machinery and checked against direct numeric evaluation.

It is duck-compatible with :class:`~qftopt.plant.UncertainPlant` where a plant is consumed
(:meth:`TemplateSet.from_plant <qftopt.templates.TemplateSet.from_plant>`, the verifier's box
family, the worst-case search): :meth:`sample` returns :class:`~qftopt.plant.PlantSamples` whose
``models`` are a :class:`~qftopt.zoh.SampledModels`, :meth:`frequency_response` evaluates
``H(exp(j omega T))``, :meth:`evaluate` takes ``z`` itself. There is no delay parameter (the delay
is inside the pulse transfer functions) and no expression in ``s`` (:attr:`expression` is None, so
no interval proof of zero exclusion is attempted on a sampled box).
"""
from __future__ import annotations

import weakref
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .exceptions import ExpressionError, InputError
from .plant import (PlantSamples, RationalArray, RationalModels, UncertainPlant, _compile_expression,
                    _parse_parameters, _rational_exp)
from .zoh import SampledModels, check_sample_time, zoh_equivalent

__all__ = ["SampledPlant", "DISCRETIZATION_METHODS"]

#: Valid values of ``method`` in :meth:`UncertainPlant.discretize` / :class:`SampledPlant`.
DISCRETIZATION_METHODS: tuple[str, ...] = ("zoh",)

# Points (on and off the unit circle) where the rational models extracted from a z-expression are
# checked against direct numeric evaluation; "odd" values, unlikely to be poles of a user model.
_VERIFY_Z = np.concatenate([np.exp(1j * np.array([0.0731, 0.519, 1.93, 2.77])), [0.37 + 0.21j, -1.73 + 0.4j]])
_VERIFY_RTOL = 1e-8
_OMEGA_RTOL = 4 * np.finfo(float).eps   # pi/T computed two ways differs by rounding


def _check_method(method: Any) -> str:
    if not isinstance(method, str) or method not in DISCRETIZATION_METHODS:
        raise InputError(f"unknown discretization method {method!r} for a plant; valid methods: "
                         f"{', '.join(repr(m) for m in DISCRETIZATION_METHODS)} (a plant is driven through a "
                         "zero-order hold; the controller methods are in qft.discretize_controller)")
    return method


def _pad_to(a: np.ndarray, width: int) -> np.ndarray:
    return a if a.shape[1] == width else np.concatenate([np.zeros((a.shape[0], width - a.shape[1])), a], axis=1)


def _degrees(coef: np.ndarray) -> np.ndarray:
    nz = coef != 0
    return np.where(nz.any(axis=1), coef.shape[1] - 1 - np.argmax(nz, axis=1), -1)


def _trailing_zeros(coef: np.ndarray) -> np.ndarray:
    """Number of exactly zero trailing coefficients of every row (the power of z dividing it)."""
    nz = coef[:, ::-1] != 0
    return np.where(nz.any(axis=1), np.argmax(nz, axis=1), coef.shape[1])


def _cancel_powers_of_z(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cancel the common factor ``z^k`` of every row's numerator and denominator (exact: ``z**-1`` in an
    expression makes such factors, e.g. ``z**-2/(1 - a z**-1) = z/(z^3 - a z^2)``)."""
    k = np.minimum(_trailing_zeros(num), _trailing_zeros(den))
    if not np.any(k):
        return num, den
    width = num.shape[1]
    cols = np.arange(width)[None, :] - k[:, None]          # shift each row right by its k
    take = np.clip(cols, 0, width - 1)
    rows = np.arange(num.shape[0])[:, None]
    out_n = np.where(cols >= 0, num[rows, take], 0.0)
    out_d = np.where(cols >= 0, den[rows, take], 0.0)
    return out_n, out_d


def _polyval_at(coef: np.ndarray, idx: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``polyval(coef[idx], z)`` elementwise (``idx`` and ``z`` of one shape)."""
    acc = coef[idx, 0].astype(complex)
    for j in range(1, coef.shape[1]):
        acc = acc * z + coef[idx, j]
    return acc


class SampledPlant:
    """A family of sampled SISO plants ``H(z; p)`` over a box of real parameters, with a nominal point.

    Build it with :meth:`UncertainPlant.discretize` (``SampledPlant(plant, T)`` is the same) or
    :meth:`from_expression` for a plant given in ``z``.

    Parameters
    ----------
    plant : UncertainPlant
        The continuous plant family; it must be rational times a delay.
    T : float
        Sample time in seconds (finite, > 0).
    method : {"zoh"}
        The discretization: the exact zero-order-hold equivalent of every plant.

    Raises
    ------
    InputError
        ``T`` not a finite number > 0 (naming it), an unknown method (listing the valid ones), a
        ``plant`` that is not an :class:`UncertainPlant`, or one that is not rational times a delay
        (a non-rational plant has no exact ZOH equivalent).

    Examples
    --------
    >>> import numpy as np
    >>> import qftopt as qft
    >>> plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)},
    ...                                            {"k": 1, "a": 1})
    >>> sp = SampledPlant(plant, 0.1)
    >>> ps = sp.sample("grid", points=3)
    >>> sp.frequency_response([1.0, 10.0], ps).shape, ps.models.dt
    ((2, 9), 0.1)
    """

    def __init__(self, plant: UncertainPlant, T: float, method: str = "zoh"):
        dt = check_sample_time(T, "sample time T")
        _check_method(method)
        if not isinstance(plant, UncertainPlant):
            raise InputError(f"SampledPlant needs an UncertainPlant to discretize, got {type(plant).__name__}")
        if not plant.is_rational:
            what = repr(plant.expression) if plant.expression is not None else "the plant"
            raise InputError(f"{what} is not rational times a delay: its zero-order-hold equivalent has no "
                             "exact form, so it cannot be discretized (give the plant as a rational "
                             "expression, or directly in z with SampledPlant.from_expression)")
        self._setup(box=plant, dt=dt, continuous=plant, zprogram=None, name=plant.name, method=method)

    def _setup(self, *, box: UncertainPlant, dt: float, continuous: UncertainPlant | None, zprogram: Any,
               name: str | None, method: str | None) -> None:
        self._box = box
        self._dt = dt
        self._continuous = continuous
        self._zprogram = zprogram          # not "_program": that one is an expression in s (interval proof)
        self._name = name
        self._method = method
        self._cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._nominal_cache: PlantSamples | None = None

    def __getstate__(self) -> dict:
        """Pickled without its cache (process pools, the studio's workers): rebuilt on first use."""
        state = self.__dict__.copy()
        state["_cache"] = None
        state["_nominal_cache"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._cache = weakref.WeakKeyDictionary()

    # -- constructors -----------------------------------------------------------------------
    @classmethod
    def from_continuous(cls, plant: UncertainPlant, T: float, method: str = "zoh") -> SampledPlant:
        """The ZOH-equivalent family of a continuous plant (the same as ``plant.discretize(T)``).

        Examples
        --------
        >>> import qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("1/(s+1)", {})
        >>> SampledPlant.from_continuous(p, 0.5).rational_models().den.round(6).tolist()
        [[1.0, -0.606531]]
        """
        return cls(plant, T, method)

    @classmethod
    def from_expression(cls, expression: str, parameters: Mapping[str, Any] | None = None,
                        nominal: Mapping[str, float] | None = None, *, dt: float,
                        name: str | None = None) -> SampledPlant:
        """A sampled plant given directly in ``z``: a safe expression in ``z`` and the parameters.

        The expression is parsed with the whitelist of :meth:`UncertainPlant.from_expression`
        (numbers, ``z``, parameter names, ``+ - * / **`` with exponents independent of ``z``,
        parentheses, ``exp(...)`` of an expression that does not involve ``z``), never executed.
        It must be rational in ``z`` and causal (numerator degree <= denominator degree) at the
        nominal point and the box corners; ``z**-1`` is allowed.

        Parameters
        ----------
        expression : str
            E.g. ``"k*(1-a)/(z-a)"`` or ``"b*z**-2/(1 - a*z**-1)"``.
        parameters : mapping, optional
            ``name -> (lo, hi)`` or a fixed value; names ``z`` and ``exp`` are reserved.
        nominal : mapping, optional
            Missing names take the interval midpoint.
        dt : float
            Sample time in seconds (finite, > 0).
        name : str, optional

        Returns
        -------
        SampledPlant
            With :attr:`continuous` None.

        Raises
        ------
        ExpressionError
            A syntax error or a construct outside the whitelist (the token and its column named).
        InputError
            A bad sample time, parameter box or nominal; an expression that is not rational in ``z``
            or not causal.

        Examples
        --------
        >>> import numpy as np
        >>> sp = SampledPlant.from_expression("k*(1-a)/(z-a)", {"k": (1, 2), "a": 0.5}, dt=0.1)
        >>> complex(np.round(sp.evaluate(1.0), 12))       # DC gain k at the nominal k = 1.5
        (1.5+0j)
        """
        dt = check_sample_time(dt, "SampledPlant.from_expression: dt")
        if parameters is None:
            parameters = {}
        if isinstance(parameters, Mapping):
            for bad in ("z", "s"):
                if bad in parameters:
                    raise ExpressionError(f"parameter name {bad!r} is reserved in a plant given in z "
                                          f"({'the variable z' if bad == 'z' else 'the Laplace variable s'})",
                                          token=bad)
        box_params = _parse_parameters(parameters, reserved=("z", "exp"), error=ExpressionError)
        program = _compile_expression(expression, box_params, variable="z")
        box = UncertainPlant(_one, parameters, nominal, name=name)
        plant = cls.__new__(cls)
        plant._setup(box=box, dt=dt, continuous=None, zprogram=program, name=name, method=None)
        plant._check_expression()
        return plant

    def _check_expression(self) -> None:
        """Rational in z and causal at the nominal point and the two corners of the box."""
        box = self._box
        points = {"nominal": box.nominal,
                  "all parameters low": {k: v[0] for k, v in box.bounds.items()},
                  "all parameters high": {k: v[1] for k, v in box.bounds.items()}}
        for where, vals in points.items():
            self._z_models({k: np.array([float(v)]) for k, v in vals.items()}, where=f"the {where} parameters")

    # -- properties ---------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        """The sample time ``T`` in seconds."""
        return self._dt

    @property
    def nyquist_omega(self) -> float:
        """``pi / T`` in rad/s: the frequency of ``z = -1``."""
        return float(np.pi / self._dt)

    @property
    def continuous(self) -> UncertainPlant | None:
        """The continuous plant this family is the ZOH equivalent of (None for a plant given in z)."""
        return self._continuous

    @property
    def method(self) -> str | None:
        """``"zoh"`` for a discretized plant, None for a plant given in z."""
        return self._method

    @property
    def z_expression(self) -> str | None:
        """The expression in z (:meth:`from_expression`), else None."""
        return None if self._zprogram is None else self._zprogram.text

    @property
    def expression(self) -> None:
        """None: a sampled plant has no expression in ``s`` (no interval proof on a sampled box)."""
        return None

    @property
    def name(self) -> str | None:
        """The plant's label (or None)."""
        return self._name

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """All parameter names, in box order (an uncertain delay of the continuous plant included)."""
        return self._box.parameter_names

    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        """``name -> (lo, hi)`` for every parameter."""
        return self._box.bounds

    @property
    def nominal(self) -> dict[str, float]:
        """``name -> value`` of the nominal point."""
        return self._box.nominal

    @property
    def uncertain_names(self) -> tuple[str, ...]:
        """Names of the parameters with ``lo < hi``."""
        return self._box.uncertain_names

    @property
    def is_rational(self) -> bool:
        """True: every sampled plant is rational in z (the delays are powers of z)."""
        return True

    @property
    def delay_parameter(self) -> None:
        """None: the delay (if any) is inside the pulse transfer functions."""
        return None

    @property
    def fixed_delay(self) -> float:
        """0.0: the delay (if any) is inside the pulse transfer functions."""
        return 0.0

    def __repr__(self) -> str:
        if self._continuous is not None:
            inner = self._continuous.expression or repr(self._continuous)
            what = f"zoh of {inner!r}"
        else:
            what = f"{self.z_expression!r} in z"
        parts = [what, f"dt={self._dt!r}", f"parameters={self.bounds!r}", f"nominal={self.nominal!r}"]
        if self._name is not None:
            parts.append(f"name={self._name!r}")
        return f"SampledPlant({', '.join(parts)})"

    # -- models -------------------------------------------------------------------------------
    def _full_params(self, params: Mapping[str, ArrayLike] | None, what: str) -> dict[str, np.ndarray]:
        """Every parameter as an ``(n,)`` array (scalars broadcast; missing names: nominal)."""
        full = self._box._complete_params(params)
        if any(v.ndim > 1 for v in full.values()):
            raise InputError(f"{what}: parameter values must be scalars or 1-D arrays")
        try:
            n = np.broadcast_shapes(*(np.atleast_1d(v).shape for v in full.values()), (1,))[0]
        except ValueError:
            raise InputError(f"{what}: parameter arrays have different lengths") from None
        return {k: np.broadcast_to(np.atleast_1d(v), (n,)).astype(float) for k, v in full.items()}

    def _z_models(self, full: Mapping[str, np.ndarray], where: str = "") -> SampledModels:
        """The rational models in z of the expression at the parameter rows ``full`` (verified)."""
        program = self._zprogram
        n = max((v.shape[0] for v in full.values()), default=1)
        at = f" (at {where})" if where else ""
        text = program.text
        try:
            with np.errstate(all="ignore"):
                r = RationalArray._coerce(program.run(RationalArray.variable(), full, _rational_exp))
        except InputError:
            raise
        except Exception:
            raise InputError(f"plant {text!r} is not rational in z{at}: a plant given in z must be a ratio of "
                             "polynomials in z (integer powers, exp only of constants)") from None
        if np.any(r.delay != 0):
            raise InputError(f"plant {text!r}: exp(...) of an expression in z is not rational in z{at}")
        num = np.array(np.broadcast_to(r.num, (n, r.num.shape[1])), dtype=float)
        den = np.array(np.broadcast_to(r.den, (n, r.den.shape[1])), dtype=float)
        if np.any(np.all(den == 0, axis=1)) or not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise InputError(f"plant {text!r} has a zero or non-finite denominator{at}")
        width = max(num.shape[1], den.shape[1])
        num, den = _pad_to(num, width), _pad_to(den, width)
        num, den = _cancel_powers_of_z(num, den)
        dn, dd = _degrees(num), _degrees(den)
        if np.any(dn > dd):
            i = int(np.flatnonzero(dn > dd)[0])
            vals = ", ".join(f"{k}={float(v[i]):g}" for k, v in full.items())
            raise InputError(f"plant {text!r} is not causal{at or (' (at ' + vals + ')' if vals else '')}: "
                             f"numerator degree {dn[i]} > denominator degree {dd[i]} in z")
        models = SampledModels(num, den, self._dt)
        # check against direct numeric evaluation
        zz = _VERIFY_Z[:, None]
        with np.errstate(all="ignore"):
            ref = np.broadcast_to(np.asarray(program.run(zz, full, np.exp), dtype=complex), (zz.shape[0], n))
            got = _polyval_at(models.num, np.broadcast_to(np.arange(n), (zz.shape[0], n)), zz) / \
                _polyval_at(models.den, np.broadcast_to(np.arange(n), (zz.shape[0], n)), zz)
        ok = np.isfinite(ref) & np.isfinite(got)
        if np.any(np.abs(got[ok] - ref[ok]) > _VERIFY_RTOL * np.maximum(np.abs(ref[ok]), 1e-300)):
            raise InputError(f"plant {text!r}: its rational model in z does not reproduce the expression{at} "
                             "(cancellation beyond floating point?)")
        return models

    def _models_at(self, full: Mapping[str, np.ndarray], continuous_models: RationalModels | None = None
                   ) -> SampledModels:
        if self._zprogram is not None:
            return self._z_models(full)
        m = continuous_models if continuous_models is not None else self._continuous.rational_models(dict(full))
        if m is None:
            raise InputError("the continuous plant has no rational model at these parameters (a singular "
                             "point of the expression?): it cannot be discretized there")
        return zoh_equivalent(m, self._dt)

    def rational_models(self, params: Mapping[str, ArrayLike] | None = None) -> SampledModels:
        """Pulse transfer functions ``H(z)`` at given parameter points.

        Parameters
        ----------
        params : mapping, optional
            ``name -> (n,) array`` (scalars broadcast; missing names: nominal); default: the nominal.

        Returns
        -------
        SampledModels
            ``n`` rows, ``dt`` the sample time.

        Examples
        --------
        >>> import qftopt as qft
        >>> sp = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)}).discretize(0.5)
        >>> sp.rational_models({"k": [1.0, 2.0]}).num.round(6).tolist()
        [[0.0, 0.393469], [0.0, 0.786939]]
        """
        return self._models_at(self._full_params(params, "rational_models"))

    def w_models(self, params: Mapping[str, ArrayLike] | None = None) -> RationalModels:
        """The plants in the w' plane (:func:`qftopt.wplane.sampled_to_w`): continuous-looking rational
        models in ``w = (2/T)(z - 1)/(z + 1)``, exact (no delay: the powers of z are rational in w').

        Examples
        --------
        >>> import numpy as np, qftopt as qft
        >>> sp = qft.UncertainPlant.from_expression("1/(s+1)", {}).discretize(0.1)
        >>> complex(np.round(sp.w_models().freqresp([0.0])[0, 0], 12))        # DC gain 1
        (1+0j)
        """
        from .wplane import sampled_to_w

        return sampled_to_w(self.rational_models(params))

    def models_of(self, samples: PlantSamples | None = None) -> SampledModels:
        """The pulse transfer functions of ``samples`` (default: the nominal), computed once per samples.

        Samples drawn by :meth:`sample` carry them; other :class:`~qftopt.plant.PlantSamples` of this
        box (e.g. drawn from the continuous plant, or built by a caller) are discretized on first use
        and cached by identity (a weak reference: the cache entry lives as long as the samples).

        Examples
        --------
        >>> import qftopt as qft
        >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
        >>> sp = p.discretize(0.1)
        >>> ps = p.sample("grid", points=3)                 # continuous samples
        >>> sp.models_of(ps) is sp.models_of(ps)
        True
        """
        if samples is None:
            return self._nominal_samples().models
        if not isinstance(samples, PlantSamples):
            raise InputError(f"samples must be PlantSamples (from SampledPlant.sample), got "
                             f"{type(samples).__name__}")
        if samples.names != self.parameter_names:
            raise InputError(f"samples have parameters {samples.names}, but this plant has "
                             f"{self.parameter_names}: they were drawn from another plant")
        m = samples.models
        if isinstance(m, SampledModels) and np.isclose(m.dt, self._dt, rtol=1e-12, atol=0.0):
            return m
        cached = self._cache.get(samples)
        if cached is None:
            cont = m if isinstance(m, RationalModels) and self._continuous is not None else None
            cached = self._models_at({k: samples.values[:, j] for j, k in enumerate(samples.names)}, cont)
            self._cache[samples] = cached
        return cached

    # -- sampling -----------------------------------------------------------------------------
    def _nominal_samples(self) -> PlantSamples:
        if self._nominal_cache is None:
            ps = self._box._nominal_samples()
            models = self._models_at({k: ps.values[:, j] for j, k in enumerate(ps.names)},
                                     ps.models if self._continuous is not None else None)
            self._nominal_cache = PlantSamples(ps.names, ps.values, ps.nominal_index, models, ps.method)
        return self._nominal_cache

    def sample(self, method: str = "grid", *, points: Any = None, samples: int | None = None,
               seed: Any = None, include_nominal: bool = True) -> PlantSamples:
        """Draw plants from the box, as :meth:`UncertainPlant.sample`, with their pulse transfer functions.

        Parameters
        ----------
        method, points, samples, seed, include_nominal
            As in :meth:`UncertainPlant.sample`.

        Returns
        -------
        PlantSamples
            ``models`` is a :class:`~qftopt.zoh.SampledModels` (``dt`` the sample time).

        Examples
        --------
        >>> import qftopt as qft
        >>> sp = qft.UncertainPlant.from_expression("k/(s+a)", {"k": (1, 2), "a": (1, 3)}).discretize(0.1)
        >>> ps = sp.sample("edges", points=2)
        >>> len(ps), type(ps.models).__name__
        (5, 'SampledModels')
        """
        ps = self._box.sample(method, points=points, samples=samples, seed=seed, include_nominal=include_nominal)
        if self._continuous is not None and ps.models is None:
            raise InputError("the continuous plant has no rational model at some sampled parameters (a "
                             "singular point of the expression?): it cannot be discretized there")
        models = self._models_at({k: ps.values[:, j] for j, k in enumerate(ps.names)},
                                 ps.models if self._continuous is not None else None)
        return PlantSamples(ps.names, ps.values, ps.nominal_index, models, ps.method)

    # -- evaluation ---------------------------------------------------------------------------
    def _as_omega(self, omega: ArrayLike, what: str) -> np.ndarray:
        w = np.atleast_1d(np.asarray(omega))
        if w.dtype.kind not in "iuf" or w.ndim != 1 or w.size == 0:
            raise InputError(f"{what}: omega must be a non-empty 1-D array of frequencies in rad/s, got {omega!r}")
        w = w.astype(float)
        nyq = self.nyquist_omega
        bad = ~(np.isfinite(w) & (w >= 0) & (w <= nyq * (1 + _OMEGA_RTOL)))
        if np.any(bad):
            raise InputError(f"{what}: omega = {float(w[bad][0])!r} rad/s is outside [0, pi/T] = "
                             f"[0, {nyq:.6g}] rad/s of the sampled plant (T = {self._dt:g} s)")
        return np.minimum(w, nyq)

    def frequency_response(self, omega: ArrayLike, samples: PlantSamples | None = None, *,
                           check_finite: bool = True) -> np.ndarray:
        """``H(exp(j omega T))`` of every sample.

        Parameters
        ----------
        omega : array_like
            Physical frequencies in rad/s, shape ``(n_omega,)``, each in ``[0, pi/T]``.
        samples : PlantSamples, optional
            Drawn from this plant's box (default: the nominal plant). Their pulse transfer functions
            are computed once (:meth:`models_of`).
        check_finite : bool, default True
            Raise if a value is not finite (a pole on the unit circle, e.g. an integrator at
            ``omega = 0``).

        Returns
        -------
        ndarray of complex, shape (n_omega, n_samples)

        Raises
        ------
        InputError
            An ``omega`` outside ``[0, pi/T]`` (naming it and ``pi/T``), samples of another plant, or a
            non-finite value (naming the frequency and the parameters).

        Examples
        --------
        >>> import numpy as np, qftopt as qft
        >>> sp = qft.UncertainPlant.from_expression("1/(s+1)", {}).discretize(0.1)
        >>> complex(np.round(sp.frequency_response([0.0])[0, 0], 12))
        (1+0j)
        """
        w = self._as_omega(omega, "SampledPlant.frequency_response")
        models = self.models_of(samples)
        resp = models.freqresp(w, check_finite=False)
        if check_finite and not np.all(np.isfinite(resp)):
            k, i = np.argwhere(~np.isfinite(resp))[0]
            ps = samples if samples is not None else self._nominal_samples()
            at = ", ".join(f"{name}={ps.values[i, j]:g}" for j, name in enumerate(ps.names))
            raise InputError(f"sampled plant response is not finite at omega={w[k]:g} rad/s for sample {i}"
                             f"{' (' + at + ')' if at else ''}: a pole on the unit circle?")
        return resp

    def evaluate(self, z: ArrayLike, params: Mapping[str, ArrayLike] | None = None, *,
                 check_finite: bool = True) -> np.ndarray:
        """``H(z; params)`` at arbitrary complex ``z``.

        Parameters
        ----------
        z : array_like of complex
            Any shape (``exp(1j * omega * T)`` for frequency responses).
        params : mapping, optional
            ``name -> value or array``, broadcastable with ``z`` (e.g. ``z`` of shape ``(n_omega, 1)``
            and arrays of shape ``(n_samples,)``); missing names take their nominal values.
        check_finite : bool, default True
            Raise instead of returning a non-finite value (a pole at one of the ``z``).

        Returns
        -------
        ndarray of complex
            Shape: the broadcast of ``z`` and the parameter arrays.

        Examples
        --------
        >>> import numpy as np, qftopt as qft
        >>> sp = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 3)}).discretize(0.1)
        >>> sp.evaluate(np.exp(1j * np.array([[0.5], [1.0]]) * 0.1), {"k": [1.0, 3.0]}).shape
        (2, 2)
        """
        zz = np.asarray(z, dtype=complex)
        full = self._box._complete_params(params)
        try:
            pshape = np.broadcast_shapes(*(v.shape for v in full.values()), ())
            target = np.broadcast_shapes(zz.shape, pshape)
        except ValueError:
            raise InputError(f"z of shape {zz.shape} and parameter arrays of shapes "
                             f"{ {k: v.shape for k, v in full.items()} } do not broadcast together") from None
        if self._zprogram is not None:
            with np.errstate(all="ignore"):
                out = np.broadcast_to(np.asarray(self._zprogram.run(zz, full, np.exp), dtype=complex),
                                      target).copy()
        else:
            n = int(np.prod(pshape))
            flat = {k: np.broadcast_to(v, pshape).reshape(n) for k, v in full.items()}
            models = self._models_at(flat)
            idx = np.broadcast_to(np.arange(n).reshape(pshape), target)
            zb = np.broadcast_to(zz, target)
            with np.errstate(all="ignore"):
                out = _polyval_at(models.num, idx, zb) / _polyval_at(models.den, idx, zb)
        if check_finite and not np.all(np.isfinite(out)):
            pos = np.unravel_index(int(np.argmax(~np.isfinite(out))), out.shape)
            zb = complex(np.broadcast_to(zz, out.shape)[pos])
            at = ", ".join(f"{k}={float(np.broadcast_to(v, out.shape)[pos]):g}" for k, v in full.items())
            raise InputError(f"sampled plant value is not finite at z={zb}{' (' + at + ')' if at else ''}: "
                             "a pole at that point?")
        return out


def _one(s: Any, **params: Any) -> float:
    """The plant function of the parameter box of a plant given in z (the box only, never a response)."""
    return 1.0
