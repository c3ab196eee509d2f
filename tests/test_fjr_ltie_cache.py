"""LTIE response caches: cached responses equal uncached ones, whatever the batch or the process.

``qftopt fjr`` evaluates the LTIE family thousands of times (verification grids, peak
refinement, every sweep structure in its worker). Three caches make that cheap: the acceptable
outputs with their quadrature horizons (``equivalent._OUTPUTS``), the transforms ``L[sin y_a]``
per output and frequency (``equivalent._SIN_TRANSFORMS``, shipped to worker processes with a
pickled family), and nothing else. These tests compare against a cold computation.
"""
from __future__ import annotations

import pickle

import numpy as np
import pytest

from qftopt.fjr import FJRParameters
from qftopt.fjr import equivalent as eq
from qftopt.fjr.equivalent import LTIEFamily
from qftopt.ltie import AcceptableOutput, laplace_transform

A_VALUES = np.array([10.0, 44.72135954999579, 200.0])
PARAMS = (FJRParameters(), FJRParameters().perturbed(I=0.1, eps=-0.1), FJRParameters().perturbed(J=-0.1, m=0.1))
#: Low, mid and high frequencies (the quadrature's hardest: |L[sin y]| ~ 1e-12 near 1e4 rad/s).
OMEGA = np.geomspace(0.05, 1e4, 23)


def _cold(omega: np.ndarray) -> np.ndarray:
    """Responses with every cache empty (the outputs rebuilt, every transform integrated)."""
    saved = dict(eq._OUTPUTS)
    eq._OUTPUTS.clear()
    try:
        return LTIEFamily(A_VALUES, PARAMS, _cache={}).response(omega)
    finally:
        eq._OUTPUTS.clear()
        eq._OUTPUTS.update(saved)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a / b - 1.0)))


def test_cached_responses_equal_uncached_ones():
    ref = _cold(OMEGA)
    fam = LTIEFamily(A_VALUES, PARAMS, _cache={})
    # fill the transform cache from other batches first: every other frequency, then single ones
    fam.response(OMEGA[::2])
    for w in OMEGA[1::6]:
        fam.response(np.array([w]))
    warm = fam.response(OMEGA)
    assert _rel(warm, ref) <= 1e-12
    # and once more from the caches only, in another order
    assert _rel(fam.response(OMEGA[::-1])[::-1], ref) <= 1e-12


def test_shared_output_cache_gives_the_cold_outputs():
    out, t_final = eq._acceptable_output(A_VALUES[0])
    assert eq._acceptable_output(A_VALUES[0])[0] is out
    fresh = AcceptableOutput.step(eq.acceptable_output_tf(A_VALUES[0]))
    assert fresh.decay_time(1e-16) == t_final
    t = np.linspace(0.0, t_final, 2001)
    assert np.array_equal(fresh.derivatives(t, 2), out.derivatives(t, 2))


def test_laplace_transform_does_not_depend_on_the_batch():
    """One frequency alone, in small groups or all together: the same transform, to the last bit."""
    out, t_final = eq._acceptable_output(10.0)

    def f(t):
        return np.sin(out.derivatives(t, 0)[0])

    fv = float(np.sin(out.final_value))
    together = laplace_transform(f, OMEGA, t_final=t_final, final_value=fv)
    alone = np.array([laplace_transform(f, OMEGA[i:i + 1], t_final=t_final, final_value=fv)[0]
                      for i in range(OMEGA.size)])
    groups = np.concatenate([laplace_transform(f, OMEGA[i:i + 5], t_final=t_final, final_value=fv)
                             for i in range(0, OMEGA.size, 5)])
    assert np.array_equal(together, alone)
    assert np.array_equal(together, groups)


def test_pickled_family_joins_the_process_cache_and_keeps_its_transforms():
    fam = LTIEFamily(A_VALUES, PARAMS, _cache={})
    w = OMEGA[:4]
    P = fam.response(w)
    clone = pickle.loads(pickle.dumps(fam))
    assert clone._cache is eq._SIN_TRANSFORMS
    for a in A_VALUES:
        assert set(map(float, w)) <= set(eq._SIN_TRANSFORMS[float(a)])
    assert np.array_equal(clone.response(w), P)
    assert (clone.a_values == fam.a_values).all() and clone.params == fam.params and clone.sensing == fam.sensing


@pytest.mark.slow
def test_cached_paper_templates_equal_uncached_ones():
    """The paper's templates at the design frequencies and on a verification-like grid."""
    from qftopt.fjr import paper_problem

    ts, _ = paper_problem()
    fam = ts.response_fn.__self__
    grid = np.union1d(np.geomspace(0.01, 1e4, 97), ts.omega)
    warm = ts.response_fn(grid)
    saved = dict(eq._OUTPUTS)
    eq._OUTPUTS.clear()
    try:
        cold = LTIEFamily(fam.a_values, fam.params, fam.nominal, fam.kp, fam.kd, fam.sensing, _cache={}).response(grid)
    finally:
        eq._OUTPUTS.clear()
        eq._OUTPUTS.update(saved)
    assert _rel(warm, cold) <= 1e-12
