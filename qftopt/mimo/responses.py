"""Time responses of a MIMO loop family: reference steps (``y = T r``, with a diagonal prefilter
``y = T F r``) and output-disturbance steps (``y = S d``) of every sampled plant.

The plants are realized by :func:`qftopt.mimo.stability.realize_plants` (the common-denominator
realizations the verification uses; delays by Padé), the controllers by
:func:`~qftopt.mimo.stability.controller_realization`; the closed loop ``u = G (r - y)``,
``y = P u + d`` is simulated exactly for step inputs (zero-order-hold discretization of the
closed loop by the matrix exponential, stacked over the plants of one realization group).

Examples
--------
>>> import control
>>> from qftopt.mimo import MatrixPlant
>>> P = MatrixPlant.from_expressions([["1/(s+1)", "0"], ["0", "2/(s+1)"]], {})
>>> r = step_responses(P, P.sample("grid", points=1), [control.tf([1.0], [1.0, 0.0])] * 2, np.linspace(0, 30, 301))
>>> round(float(r.reference[0, -1, 0, 0]), 3), round(float(r.reference[0, -1, 1, 0]), 3)
(1.0, 0.0)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy.linalg import expm

from ..exceptions import InputError

__all__ = ["StepResponses", "step_responses"]


@dataclass(frozen=True, eq=False)
class StepResponses:
    """Step responses of a loop family.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
    reference : ndarray, shape (n_plants, n_t, n, n)
        ``[p, :, i, j]``: output ``i`` for a unit step on reference ``j`` (through the prefilter if any).
    disturbance : ndarray, shape (n_plants, n_t, n, n)
        Output ``i`` for a unit step of the output disturbance ``j``.
    parameters : ndarray, shape (n_plants, n_params)
    """

    t: np.ndarray
    reference: np.ndarray
    disturbance: np.ndarray
    parameters: np.ndarray

    def summary(self) -> dict:
        """Worst over the family: overshoot and 2 % settling time of each diagonal reference response, peak
        of each off-diagonal one (coupling), peak and final value of each disturbance response."""
        out: dict = {}
        n = self.reference.shape[-1]
        t = self.t
        for i in range(n):
            y = self.reference[:, :, i, i]
            final = y[:, -1:]
            out[f"r{i + 1}->y{i + 1} overshoot %"] = float(np.max((y.max(axis=1) / final[:, 0] - 1.0) * 100.0))
            bad = np.abs(y - final) > 0.02 * np.abs(final)
            last = np.where(bad.any(axis=1), t[np.minimum(bad.shape[1] - 1, bad.shape[1] - 1 - np.argmax(bad[:, ::-1],
                                                                                                          axis=1))], 0.0)
            out[f"r{i + 1}->y{i + 1} settling s"] = float(np.max(last))
            for j in range(n):
                if j != i:
                    out[f"r{j + 1}->y{i + 1} peak"] = float(np.max(np.abs(self.reference[:, :, i, j])))
            for j in range(n):
                d = self.disturbance[:, :, i, j]
                out[f"d{j + 1}->y{i + 1} peak"] = float(np.max(np.abs(d)))
                out[f"d{j + 1}->y{i + 1} final"] = float(np.max(np.abs(d[:, -1])))
        return out


def _closed_loop_ss(Ap, Bp, Cp, Dp, Ag, Bg, Cg, Dg):
    """Closed loop ``u = G (r - y)``, ``y = P u + d``: stacked (A, B, C, D) with inputs ``[r, d]``, output ``y``."""
    k, m, n = Bp.shape
    q = Ag.shape[0]
    E = np.linalg.inv(np.eye(n)[None] + Dg[None] @ Dp)            # (I + D_g D_p)^-1, per plant
    # u = E (C_g x_g - D_g C_p x_p + D_g (r - d))
    Ux = np.concatenate([-E @ Dg[None] @ Cp, E @ np.broadcast_to(Cg, (k,) + Cg.shape)], axis=2)   # (k, n, m+q)
    Ur = E @ np.broadcast_to(Dg, (k,) + Dg.shape)
    Ud = -Ur
    # y = C_p x_p + D_p u + d
    Yx = np.concatenate([Cp, np.zeros((k, n, q))], axis=2) + Dp @ Ux
    Yr = Dp @ Ur
    Yd = np.eye(n)[None] + Dp @ Ud
    # e = r - y
    A = np.zeros((k, m + q, m + q))
    A[:, :m, :m] = Ap
    A += np.concatenate([Bp @ Ux, np.zeros((k, q, m + q))], axis=1)
    Bgk = np.broadcast_to(Bg, (k,) + Bg.shape)
    A[:, m:, :] += np.concatenate([np.zeros((k, q, m)), np.broadcast_to(Ag, (k, q, q))], axis=2) - Bgk @ Yx
    B = np.zeros((k, m + q, 2 * n))
    B[:, :m, :n] = Bp @ Ur
    B[:, :m, n:] = Bp @ Ud
    B[:, m:, :n] = Bgk @ (np.eye(n)[None] - Yr)
    B[:, m:, n:] = -Bgk @ Yd
    C = Yx
    D = np.concatenate([Yr, Yd], axis=2)
    return A, B, C, D


def _simulate_steps(A, B, C, D, t):
    """Unit-step responses of every input, exact for steps: (k, n_t, n_out, n_in)."""
    k, nx, ni = B.shape
    dt = np.diff(t)
    if np.any(dt <= 0) or not np.allclose(dt, dt[0], rtol=1e-9):
        raise InputError("step_responses: t must be increasing and equally spaced")
    h = float(dt[0])
    Phi = np.empty((k, nx, nx))
    Gam = np.empty((k, nx, ni))
    for p in range(k):                     # one expm per plant, then the stepping is stacked
        M = np.zeros((nx + ni, nx + ni))
        M[:nx, :nx], M[:nx, nx:] = A[p], B[p]
        E = expm(M * h)
        Phi[p], Gam[p] = E[:nx, :nx], E[:nx, nx:]
    x = np.zeros((k, nx, ni))
    out = np.empty((k, t.size, C.shape[1], ni))
    for it in range(t.size):
        out[:, it] = C @ x + D
        x = Phi @ x + Gam
    return out


def step_responses(plant: Any, samples: Any, controllers: Sequence[Any], t: Any, *,
                   prefilters: Sequence[Any] | None = None, pade_order: int = 3) -> StepResponses:
    """Reference and output-disturbance step responses of every sampled plant of a MIMO loop.

    Parameters
    ----------
    plant : MatrixPlant
    samples : PlantSamples
    controllers : sequence of control.TransferFunction
        ``g_1 .. g_n`` (proper, continuous).
    t : array_like
        Equally spaced times from 0 (s).
    prefilters : sequence, optional
        A diagonal prefilter (TFs or None = 1); the reference responses are then ``T F``.
    """
    from .stability import _controllers, controller_realization, realize_plants

    t = np.asarray(t, dtype=float)
    n = plant.n
    models = plant.rational_models(samples)
    if models is None:
        raise InputError("step_responses needs rational plant elements (times delays)")
    ctrl = controller_realization(_controllers(list(controllers), n))
    groups = realize_plants(models, pade_order)
    ref = np.empty((len(samples), t.size, n, n))
    dist = np.empty((len(samples), t.size, n, n))
    for grp in groups:
        A, B, C, D = _closed_loop_ss(grp.A, grp.B, grp.C, grp.D, *ctrl)
        y = _simulate_steps(A, B, C, D, t)
        ref[grp.plants] = y[..., :n]
        dist[grp.plants] = y[..., n:]
    if prefilters is not None:
        ref = _filter_inputs(ref, prefilters, t)
    return StepResponses(t, ref, dist, np.asarray(samples.values))


def _filter_inputs(ref: np.ndarray, prefilters: Sequence[Any], t: np.ndarray) -> np.ndarray:
    """Reference responses through a diagonal prefilter: column ``j`` convolved with ``f_j``'s impulse
    response (the step response of ``T F`` is ``T`` applied to ``F``'s step response, by linearity)."""
    import control

    out = ref.copy()
    for j, f in enumerate(prefilters):
        if f is None:
            continue
        _, fs = control.step_response(f, t)
        df = np.diff(np.concatenate([[0.0], np.asarray(fs).ravel()]))      # increments of F's step response
        # y(t_k) = sum_m df_m * y_step(t_k - t_m)
        col = ref[:, :, :, j]
        acc = np.zeros_like(col)
        for mth in np.flatnonzero(np.abs(df) > 1e-15 * max(1.0, np.abs(df).max())):
            acc[:, mth:] += df[mth] * col[:, :col.shape[1] - mth]
        out[:, :, :, j] = acc
    return out
