"""Benchmark: templates + QFT bounds, vectorized library vs a per-plant Python loop.

Problem: 10 design frequencies (0.1 to 100 rad/s) x 1000 plants
(P = k a b / (s (s + a)(s + b)), k, a in [1, 10], b in [2, 20], a 10 x 10 x 10
grid) x a 1-degree nominal-phase grid (361 phases), robust stability
|T| <= 1.2 plus tracking between the QFT Toolbox Example-2 tolerances at every
frequency.

Both versions are timed in the same run (median of ``--repeat`` runs each);
the loop version is written here, straightforwardly: one Python iteration per
plant, each vectorized over the phase grid only, computing the same exact
quadratic-inequality bounds (tracking pairs against the convex-hull vertices
of 1/q), followed by a per-phase interval merge.  The two results are
compared edge by edge.

Usage::

    python benchmarks/bounds.py [--repeat 7] [--out benchmarks/results]

Writes ``bounds.json`` and ``bounds.md`` in the output folder.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import control
import numpy as np

import qftopt as qft
from qftopt.geometry import hull_indices

OMEGA = np.logspace(-1, 2, 10)
PHASES = np.linspace(-360.0, 0.0, 361)
TL = control.tf([120], [1, 17, 82, 120])
TU = control.tf([0.6584, 19.752], [1, 4, 19.752])


def make_plant() -> qft.UncertainPlant:
    return qft.UncertainPlant.from_expression(
        "k*a*b/(s*(s+a)*(s+b))", {"k": (1, 10), "a": (1, 10), "b": (2, 20)}, {"k": 1, "a": 1, "b": 2})


def specs():
    return [qft.RobustStability(1.2), qft.Tracking(TL, TU)]


def vectorized(plant):
    t0 = time.perf_counter()
    ts = qft.TemplateSet.from_plant(plant, OMEGA, points=10)
    t1 = time.perf_counter()
    bs = qft.compute_bounds(ts, specs(), phases_deg=PHASES)
    t2 = time.perf_counter()
    return ts, bs, t1 - t0, t2 - t1


# ----------------------------------------------------------------------------- loop version
def _interval_roots(A, B, C):
    """Forbidden (lo, hi) in dB of A g^2 + B g + C > 0 with A < 0 (vector over phases)."""
    D = B * B - 4 * A * C
    out_lo = np.full(A.shape, np.nan)
    out_hi = np.full(A.shape, np.nan)
    ok = D > 0
    sq = np.sqrt(np.where(ok, D, 0.0))
    qq = -0.5 * (B + np.copysign(sq, B))  # cancellation-free roots
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = qq / A
        r2 = C / qq
    lo, hi = np.minimum(r1, r2), np.maximum(r1, r2)
    with np.errstate(divide="ignore", invalid="ignore"):
        out_lo[ok] = np.where(lo[ok] > 0, 20 * np.log10(np.abs(lo[ok])), -np.inf)
        out_hi[ok] = np.where(hi[ok] > 0, 20 * np.log10(np.abs(hi[ok])), -np.inf)
    return out_lo, out_hi


def loop_version(plant):
    t0 = time.perf_counter()
    samples = plant.sample("grid", points=10)
    names = samples.names
    vals = np.empty((OMEGA.size, len(samples)), dtype=complex)
    s = 1j * OMEGA
    for j, row in enumerate(samples.values):  # one plant at a time
        p = dict(zip(names, row))
        vals[:, j] = p["k"] * p["a"] * p["b"] / (s * (s + p["a"]) * (s + p["b"]))
    nom = samples.nominal_index
    t1 = time.perf_counter()
    phases = np.radians(PHASES)
    result = []
    M = 1.2
    for i, w in enumerate(OMEGA):
        q = vals[i] / vals[i, nom]
        r, psi = np.abs(q), np.angle(q)
        d2 = (abs(TU(1j * w)) / abs(TL(1j * w))) ** 2
        hull = hull_indices(1.0 / q)
        los, his = [], []
        for k in range(q.size):  # robust stability, plant by plant
            a = phases + psi[k]
            lo, hi = _interval_roots(np.full(phases.shape, (1 - M * M) * r[k] ** 2),
                                     -2 * M * M * r[k] * np.cos(a), np.full(phases.shape, -M * M))
            los.append(lo)
            his.append(hi)
        for i2 in range(q.size):  # tracking: plant i2 against every hull vertex
            for k in hull:
                if k == i2:
                    continue
                ai, ak = phases + psi[i2], phases + psi[k]
                A = np.full(phases.shape, r[i2] ** 2 * r[k] ** 2 * (1 - d2))
                B = 2 * r[i2] * r[k] * (r[i2] * np.cos(ak) - d2 * r[k] * np.cos(ai))
                C = np.full(phases.shape, r[i2] ** 2 - d2 * r[k] ** 2)
                lo, hi = _interval_roots(A, B, C)
                los.append(lo)
                his.append(hi)
        LO, HI = np.array(los).T, np.array(his).T
        per_phase = []
        for p_ in range(PHASES.size):  # merge, phase by phase
            ok = LO[p_] < HI[p_]
            iv = sorted(zip(LO[p_][ok], HI[p_][ok]))
            merged = []
            for a, b in iv:
                if merged and a <= merged[-1][1]:
                    merged[-1][1] = max(merged[-1][1], b)
                else:
                    merged.append([a, b])
            per_phase.append(merged)
        result.append(per_phase)
    t2 = time.perf_counter()
    return result, t1 - t0, t2 - t1


def compare(bs, loop_result) -> float:
    """Largest difference (dB) between the forbidden-interval ends of both versions."""
    worst = 0.0
    for fb, per_phase in zip(bs.bounds, loop_result):
        for p_, merged in enumerate(per_phase):
            allowed_lo = [-np.inf] + [b for _, b in merged]
            allowed_hi = [a for a, _ in merged] + [np.inf]
            mine = sorted((a, b) for a, b in zip(fb.lo_db[p_], fb.hi_db[p_]) if not np.isnan(a))
            ref = sorted((a, b) for a, b in zip(allowed_lo, allowed_hi) if a < b)
            if len(mine) != len(ref):
                return np.inf
            for (a1, b1), (a2, b2) in zip(mine, ref):
                for x, y in ((a1, a2), (b1, b2)):
                    if np.isfinite(x) or np.isfinite(y):
                        worst = max(worst, abs(x - y))
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--loop-repeat", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results"))
    args = ap.parse_args(argv)
    plant = make_plant()
    vectorized(plant)  # warm-up (imports, caches)
    vt, vb, vtot = [], [], []
    loop_t, loop_b, loop_tot = [], [], []
    for _ in range(args.repeat):
        ts, bs, a, b = vectorized(plant)
        vt.append(a), vb.append(b), vtot.append(a + b)
    for _ in range(args.loop_repeat):
        res, a, b = loop_version(plant)
        loop_t.append(a), loop_b.append(b), loop_tot.append(a + b)
    diff = compare(bs, res)
    med = statistics.median
    out = {
        "problem": {"n_omega": int(OMEGA.size), "n_plants": int(ts.n_plants), "n_phases": int(PHASES.size),
                    "specs": ["robust_stability 1.2", "tracking (Example-2 tolerances)"]},
        "vectorized_s": {"templates": med(vt), "bounds": med(vb), "total": med(vtot), "runs": vtot},
        "loop_s": {"templates": med(loop_t), "bounds": med(loop_b), "total": med(loop_tot), "runs": loop_tot},
        "speedup_total": med(loop_tot) / med(vtot),
        "speedup_bounds": med(loop_b) / med(vb),
        "max_edge_difference_db": diff,
        "target": {"total_s": 0.5, "speedup": 20},
        "machine": {"python": sys.version.split()[0], "numpy": np.__version__, "platform": platform.platform(),
                    "cpus": os.cpu_count()},
    }
    out["meets_targets"] = bool(out["vectorized_s"]["total"] < 0.5 and out["speedup_total"] >= 20 and diff < 1e-6)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    with open(Path(args.out) / "bounds.json", "w") as f:
        json.dump(out, f, indent=2)
    md = [
        "# Bounds benchmark",
        "",
        f"{OMEGA.size} frequencies x {ts.n_plants} plants x {PHASES.size} phases, robust stability + tracking.",
        f"Medians of {args.repeat} (vectorized) and {args.loop_repeat} (loop) runs in one process.",
        "",
        "| version | templates (s) | bounds (s) | total (s) |",
        "|---|---|---|---|",
        f"| qftopt (vectorized) | {med(vt):.4f} | {med(vb):.4f} | {med(vtot):.4f} |",
        f"| per-plant Python loop | {med(loop_t):.4f} | {med(loop_b):.4f} | {med(loop_tot):.4f} |",
        "",
        f"Speed-up (total): **{out['speedup_total']:.1f}x**; bounds only: {out['speedup_bounds']:.1f}x.",
        f"Largest difference between the two results: {diff:.2e} dB.",
        f"Targets: total < 0.5 s and >= 20x: {'met' if out['meets_targets'] else 'NOT met'}.",
        "",
    ]
    (Path(args.out) / "bounds.md").write_text("\n".join(md))
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
