"""Independent brute-force references for the bound tests.

Nothing here uses qftopt's bound algebra: each spec is evaluated from its
definition on a fine magnitude grid at each phase over every template point.
"""

from __future__ import annotations

import numpy as np


def closed_loop_value(kind: str, L: np.ndarray, P: np.ndarray, G: np.ndarray) -> np.ndarray:
    """|N/(1+L)| from the textbook definitions."""
    if kind == "robust_stability" or kind == "noise_rejection":
        return np.abs(L / (1 + L))
    if kind == "sensitivity":
        return np.abs(1 / (1 + L))
    if kind == "input_disturbance":
        return np.abs(P / (1 + L))
    if kind == "control_effort":
        return np.abs(G / (1 + L))
    raise ValueError(kind)


def brute_allowed(templates, specs, i: int, phases_deg: np.ndarray, mags_db: np.ndarray) -> np.ndarray:
    """Allowed mask (n_phase, n_mag) at design-frequency index ``i``.

    ``specs`` is a list of (kind, weight_linear) for closed-loop specs or
    ("tracking", (tl_mag, tu_mag)) with the tolerance magnitudes at this
    frequency.
    """
    P = templates.values[i]
    P0 = templates.nominal[i]
    ok = np.ones((phases_deg.size, mags_db.size), dtype=bool)
    for chunk in np.array_split(np.arange(phases_deg.size), max(1, phases_deg.size // 8)):
        L0 = 10 ** (mags_db[None, :] / 20) * np.exp(1j * np.radians(phases_deg[chunk]))[:, None]
        G = L0 / P0
        L = G[..., None] * P[None, None, :]
        for kind, w in specs:
            if kind == "tracking":
                tl, tu = w
                T = np.abs(L / (1 + L))
                ok[chunk] &= T.max(axis=2) / T.min(axis=2) <= tu / tl
            else:
                val = closed_loop_value(kind, L, P[None, None, :], G[..., None])
                ok[chunk] &= np.all(val <= w, axis=2)
    return ok


def transitions(mask_row: np.ndarray, mags_db: np.ndarray) -> np.ndarray:
    """Magnitudes (midpoints) where an allowed mask row switches."""
    d = np.flatnonzero(mask_row[1:] != mask_row[:-1])
    return 0.5 * (mags_db[d] + mags_db[d + 1])


def edge_distance(fb, brute_mask: np.ndarray, mags_db: np.ndarray) -> float:
    """Largest distance (dB) between a brute-force transition and the nearest computed edge, and back.

    Only edges inside the magnitude grid count.
    """
    worst = 0.0
    lo_m, hi_m = mags_db[0], mags_db[-1]
    for r in range(brute_mask.shape[0]):
        tb = transitions(brute_mask[r], mags_db)
        edges = np.concatenate([fb.lo_db[r], fb.hi_db[r]])
        edges = edges[np.isfinite(edges) & (edges > lo_m) & (edges < hi_m)]
        if tb.size == 0 and edges.size == 0:
            continue
        if tb.size == 0 or edges.size == 0:
            return np.inf
        worst = max(worst, float(np.max(np.min(np.abs(tb[:, None] - edges[None, :]), axis=1))))
        worst = max(worst, float(np.max(np.min(np.abs(edges[:, None] - tb[None, :]), axis=1))))
    return worst
