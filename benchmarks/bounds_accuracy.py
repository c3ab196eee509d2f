"""Accuracy of qftopt's bounds against brute force, to 1e-9 dB.

For every design frequency and every nominal phase of a 1-degree grid, each
spec is evaluated from its definition over every template point:

1. on a coarse magnitude grid (0.05 dB) to find where the allowed set
   switches, then each switch is bisected to 1e-10 dB with the same brute
   force; every such brute-force boundary is matched with the nearest edge
   that qftopt computed;
2. every edge qftopt computed is checked to be a real boundary: allowed on one
   side and forbidden on the other, 1e-7 dB away.

The largest deviation of (1) and the count of failures of (2) are written to
``bounds_accuracy.json`` / ``.md``.

Usage::

    python benchmarks/bounds_accuracy.py [--out benchmarks/results]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import control
import numpy as np

import qftopt as qft

PHASES = np.linspace(-360.0, 0.0, 361)


def problems():
    tl = control.tf([120], [1, 17, 82, 120])
    tu = control.tf([0.6584, 19.752], [1, 4, 19.752])
    ex2 = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)}, {"k": 1, "a": 1})
    yield ("Example 2 (100 plants): robust stability + tracking",
           qft.TemplateSet.from_plant(ex2, [0.1, 0.5, 1, 15, 100], points=10),
           [qft.RobustStability(1.2), qft.Tracking(tl, tu, omega=[0.1, 0.5, 1, 15])])
    nmp = qft.UncertainPlant.from_expression(
        "k*(1-s/4)/(s*(s-a))*exp(-tau*s)", {"k": (1, 3), "a": (0.5, 2), "tau": (0.0, 0.1)},
        {"k": 2, "a": 1, "tau": 0.05})
    yield ("unstable NMP plant with uncertain delay: all closed-loop kinds",
           qft.TemplateSet.from_plant(nmp, [0.3, 1.0, 3.0, 10.0], sampling="edges", points=4),
           [qft.RobustStability(1.3), qft.Sensitivity(control.tf([1, 0.5], [1, 5])), qft.InputDisturbance(0.8),
            qft.ControlEffort(20.0, omega=[3.0, 10.0]), qft.NoiseRejection(0.5, omega=[10.0])])
    three = qft.UncertainPlant.from_expression(
        "k*a*b/(s*(s+a)*(s+b))", {"k": (1, 10), "a": (1, 10), "b": (2, 20)}, {"k": 1, "a": 1, "b": 2})
    yield ("3-parameter plant, 300 random plants: sensitivity + tracking",
           qft.TemplateSet.from_plant(three, [0.5, 2.0, 8.0], sampling="random", samples=299, seed=3),
           [qft.Sensitivity(2.0), qft.Tracking(tl, tu)])


def allowed_fn(ts, specs, i):
    w = ts.omega[i]
    active = [s for s in specs if s.applies([w])[0]]
    q, P, P0 = ts.relative[i], ts.values[i], ts.nominal[i]

    def allowed(phase_deg: float, mag_db: np.ndarray) -> np.ndarray:
        mag_db = np.atleast_1d(mag_db)
        L0 = 10 ** (mag_db / 20) * np.exp(1j * np.radians(phase_deg))
        L = L0[:, None] * q[None, :]
        G = (L0 / P0)[:, None]
        ok = np.ones(mag_db.size, bool)
        for s in active:
            if isinstance(s, qft.Tracking):
                tl, tu = s.tolerances([w])
                T = np.abs(L / (1 + L))
                ok &= T.max(1) / T.min(1) <= tu[0] / tl[0]
            else:
                N = {"L": L, "1": 1.0, "P": P[None, :], "G": G}[s.numerator]
                ok &= np.all(np.abs(N / (1 + L)) <= s.weight([w])[0], axis=1)
        return ok

    return allowed


def measure(ts, specs, coarse_step=0.05, lo=-80.0, hi=100.0):
    bs = qft.compute_bounds(ts, specs, phases_deg=PHASES)
    mags = np.arange(lo, hi, coarse_step)
    worst, spurious, n_edges = 0.0, 0, 0
    for fb in bs.bounds:
        i = ts.index_of(fb.omega)
        allowed = allowed_fn(ts, specs, i)
        for r, ph in enumerate(PHASES):
            edges = np.concatenate([fb.lo_db[r], fb.hi_db[r]])
            edges = edges[np.isfinite(edges) & (edges > lo) & (edges < hi)]
            m = allowed(ph, mags)
            sw = np.flatnonzero(m[1:] != m[:-1])
            for j in sw:  # bisect every brute-force switch
                a, b = mags[j], mags[j + 1]
                va = m[j]
                for _ in range(40):
                    c = 0.5 * (a + b)
                    if allowed(ph, c)[0] == va:
                        a = c
                    else:
                        b = c
                x = 0.5 * (a + b)
                d = np.min(np.abs(edges - x)) if edges.size else np.inf
                worst = max(worst, float(d))
            for e in edges:  # every computed edge is a real boundary
                n_edges += 1
                left, right = allowed(ph, np.array([e - 1e-7, e + 1e-7]))
                if left == right:
                    spurious += 1
    return worst, spurious, n_edges


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results"))
    args = ap.parse_args(argv)
    rows = []
    for name, ts, specs in problems():
        worst, spurious, n = measure(ts, specs)
        rows.append({"problem": name, "n_plants": int(ts.n_plants), "n_omega": int(ts.n_omega),
                     "max_deviation_db": worst, "spurious_edges": spurious, "edges_checked": n})
        print(f"{name}: max deviation {worst:.2e} dB, {spurious} spurious of {n} edges")
    out = {"phases": int(PHASES.size), "rows": rows, "max_deviation_db": max(r["max_deviation_db"] for r in rows)}
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "bounds_accuracy.json").write_text(json.dumps(out, indent=2))
    md = ["# Bounds accuracy against brute force", "",
          "| problem | plants | frequencies | max deviation (dB) | spurious edges / checked |", "|---|---|---|---|---|"]
    md += [f"| {r['problem']} | {r['n_plants']} | {r['n_omega']} | {r['max_deviation_db']:.2e} | "
           f"{r['spurious_edges']} / {r['edges_checked']} |" for r in rows]
    (Path(args.out) / "bounds_accuracy.md").write_text("\n".join(md) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
