"""The heat exchanger of Garcia-Sanz's Example 8.1 (qftopt/examples/heat_exchanger.toml): sequential loop
closing on the raw plant and on P Kp with a decoupling pre-compensator (constant, dynamic), loop orders
[1, 2] and [2, 1], both SISO backends; and the book's hand design (its pre-compensator G_alpha and
g_1, g_2, f_1 = f_2) verified on the whole MIMO loop.

Writes benchmarks/results/mimo_heat_exchanger.{json,md}.

    python benchmarks/mimo_heat_exchanger.py                   # every configuration
    python benchmarks/mimo_heat_exchanger.py --backends ipopt  # one backend
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import control
import numpy as np

import qftopt as qft
from qftopt.mimo.precompensator import Precompensator, decoupling_precompensator
from qftopt.mimo.sequential import synthesize_mimo
from qftopt.mimo.verify import verify_mimo

OUT = Path(__file__).resolve().parent / "results"
DENSE = np.logspace(-4, 4, 801)


def _tf_rows(g):
    return None if g is None else {"num": np.asarray(g.num[0][0], float).tolist(),
                                   "den": np.asarray(g.den[0][0], float).tolist()}


def _crossovers(plant, controllers):
    """Nominal crossover of the diagonal loop element (P G)_kk = p_kk g_k (rad/s), first downward 0 dB."""
    P0 = plant.evaluate(1j * DENSE)                       # (n_w, n, n)
    out = []
    for k, g in enumerate(controllers):
        if g is None:
            out.append(None)
            continue
        L = np.abs(P0[:, k, k] * g(1j * DENSE))
        idx = np.flatnonzero((L[:-1] >= 1) & (L[1:] < 1))
        out.append(float(DENSE[idx[0]]) if idx.size else None)
    return out


def _verification_rows(ver):
    if ver is None:
        return None
    rows = []
    for chk in ver.specs:
        rows.append({"spec": chk.description, "element": list(getattr(chk, "element", None) or []) or None,
                     "worst_margin_db": float(chk.worst_margin_db), "at_omega": float(chk.at_omega),
                     "passed": bool(chk.worst_margin_db <= chk.tol_db)})
    return {"success": bool(ver.success), "stable": ver.stable, "message": ver.message, "specs": rows}


def run_design(problem, kind, order, backend):
    Kp = None if kind == "none" else decoupling_precompensator(problem.plant, kind)
    t0 = time.perf_counter()
    try:
        res = synthesize_mimo(problem.templates, problem.specs, problem.structures, order=order, backend=backend,
                              precompensator=Kp, verify_options={"design_omega": problem.omega})
    except Exception as exc:   # recorded, not hidden
        return {"precompensator": kind, "order": order, "backend": backend, "status": "error",
                "message": f"{type(exc).__name__}: {exc}", "time_s": time.perf_counter() - t0}
    dt = time.perf_counter() - t0
    plant = problem.plant if Kp is None else Kp.apply(problem.plant)
    return {
        "precompensator": kind, "order": order, "backend": backend,
        "precompensator_note": None if Kp is None else Kp.note,
        "success": res.success, "status": res.status, "message": res.message[:600], "time_s": dt,
        "hf_gain": [float(h) for h in res.hf_gains],
        "loops": [{"loop": d.loop, "exact": d.exact, "status": str(d.result.status),
                   "hf_gain": float(d.result.hf_gain), "time_s": d.time_s,
                   "message": str(d.result.message)[:300]} for d in res.loops],
        "controllers": [_tf_rows(g) for g in res.controllers],
        "crossovers_rad_s": _crossovers(plant, res.controllers),
        "timings": res.timings,
        "verification": _verification_rows(res.verification),
    }


def book_design(problem):
    """Garcia-Sanz's hand design of Example 8.1 as the moe93/QFT script has it (Method 2)."""
    s = control.tf("s")
    Ga = Precompensator.from_matrix([[control.tf([1.24, 0.16], [1, 0.01]), -control.tf([1.53, 0.19], [1, 0.01])],
                                     [-control.tf([0.18, 0.1], [1, 0.01]), control.tf([1.24, 0.16], [1, 0.01])]],
                                    note="Garcia-Sanz Example 8.1 G_alpha (hand design)")
    g1 = 0.9 * (s / 0.24 + 1) / (s * (s / 40 + 1))
    g2 = 0.4 * (s / 0.1 + 1) / (s * (s / 40 + 1))
    f = (s / 20 + 1) / (s / 2 + 1)
    plant = Ga.apply(problem.plant)
    t0 = time.perf_counter()
    ver = verify_mimo(plant, problem.specs, [g1, g2], prefilters=[f, f], design_omega=problem.omega)
    dt = time.perf_counter() - t0
    hf = [float(g.num[0][0][0] / g.den[0][0][0]) for g in (g1, g2)]
    return {"precompensator": "book G_alpha", "order": None, "backend": "hand design", "success": ver.success,
            "status": "verified" if ver.success else "not_verified", "message": ver.message[:600], "time_s": dt,
            "hf_gain": hf, "controllers": [_tf_rows(g1), _tf_rows(g2)], "crossovers_rad_s": _crossovers(plant, [g1, g2]),
            "verification": _verification_rows(ver)}


def full_hf_sigma(run, plant):
    """Largest singular value of the full controller's high-frequency gain matrix lim s^r Kp(s) diag(g(s)) (r the
    relative degree of each g_k): the comparable "k_hf" of designs with and without a pre-compensator."""
    ctrl = run.get("controllers") or []
    if len(ctrl) != 2 or any(c is None for c in ctrl):
        return None
    kind = run["precompensator"]
    if kind == "book G_alpha":
        return None
    W = 1e8
    Kw = np.eye(2) if kind == "none" else decoupling_precompensator(plant, kind).frequency_response([W])[0]
    d = []
    for c in ctrl:
        num, den = np.trim_zeros(np.asarray(c["num"]), "f"), np.trim_zeros(np.asarray(c["den"]), "f")
        d.append(num[0] / den[0])
    H = np.real(Kw) @ np.diag(d)
    return float(np.linalg.svd(H, compute_uv=False)[0])


def _fmt(x, f="{:.4g}"):
    return "-" if x is None else f.format(x)


def markdown(rows, meta):
    plant = qft.examples.load("heat_exchanger").plant
    lines = ["# Heat exchanger (Garcia-Sanz Example 8.1): sequential loop closing with and without a decoupling "
             "pre-compensator", "", f"qftopt {meta['version']}, {meta['date']}; problem `heat_exchanger` "
             f"({meta['n_plants']} plants: the 2^8 vertices of the box and the nominal; {meta['n_omega']} design "
             "frequencies). Loops 2 zeros / 2 poles / 1 integrator. `k_hf` per loop (of g_k, designed on P Kp), the "
             "largest singular value of the full controller's high-frequency gain matrix lim s Kp diag(g) (what "
             "compares across pre-compensators), crossover of the nominal p'_kk g_k, the worst margin of the MIMO "
             "verification (dB, <= 0 passes; over every spec row).", "",
             "| Kp | order | backend | status | k_hf (loop 1, 2) | sigma_max(K_hf) of G = Kp diag(g) | crossovers (rad/s) "
             "| worst margin (dB) | time (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ver = r.get("verification")
        worst = None if not ver else max(c["worst_margin_db"] for c in ver["specs"])
        hf = ", ".join(_fmt(h) for h in r.get("hf_gain", [])) or "-"
        xo = ", ".join(_fmt(x, "{:.3g}") for x in r.get("crossovers_rad_s", [])) or "-"
        lines.append(f"| {r['precompensator']} | {r['order']} | {r['backend']} | {r['status']} | {hf} | "
                     f"{_fmt(full_hf_sigma(r, plant))} | {xo} | {_fmt(worst, '{:.2f}')} | {r['time_s']:.1f} |")
    lines += ["", "## Why each run ended as it did", ""]
    for r in rows:
        lines.append(f"* **{r['precompensator']}, order {r['order']}, {r['backend']}**: {r['status']}: "
                     f"{r['message'].splitlines()[0][:400]}")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backends", nargs="+", default=["ipopt", "convex"])
    ap.add_argument("--kinds", nargs="+", default=["none", "constant", "dynamic"])
    ap.add_argument("--orders", nargs="+", default=["12", "21"])
    ap.add_argument("--part", help="write results/mimo_heat_exchanger.part-PART.json only (runs in parallel), "
                    "without the book's design; --merge joins the parts into the results")
    ap.add_argument("--merge", nargs="*", metavar="PART", help="add these parts' runs to the results and exit")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    if args.merge is not None:
        main_doc = json.loads((OUT / "mimo_heat_exchanger.json").read_text())
        for part in args.merge:
            f = OUT / f"mimo_heat_exchanger.part-{part}.json"
            main_doc["runs"] += json.loads(f.read_text())["runs"]
            f.unlink()
        (OUT / "mimo_heat_exchanger.json").write_text(json.dumps(main_doc, indent=1, default=str))
        (OUT / "mimo_heat_exchanger.md").write_text(markdown(main_doc["runs"], main_doc["meta"]))
        return 0
    problem = qft.examples.load("heat_exchanger")
    meta = {"version": getattr(qft, "__version__", "?"), "date": time.strftime("%Y-%m-%d"),
            "n_plants": int(problem.templates.n_plants), "n_omega": int(problem.omega.size)}
    rows = []

    def save():
        if args.part:
            (OUT / f"mimo_heat_exchanger.part-{args.part}.json").write_text(
                json.dumps({"meta": meta, "runs": rows}, indent=1, default=str))
            return
        (OUT / "mimo_heat_exchanger.json").write_text(json.dumps({"meta": meta, "runs": rows}, indent=1, default=str))
        (OUT / "mimo_heat_exchanger.md").write_text(markdown(rows, meta))

    if not args.part:
        rows.append(book_design(problem))
        print(rows[-1]["status"], rows[-1]["message"][:200], flush=True)
        save()
    for backend in args.backends:
        for kind in args.kinds:
            for o in args.orders:
                order = [int(c) for c in o]
                print(f"{kind} {order} {backend} ...", flush=True)
                rows.append(run_design(problem, kind, order, backend))
                print(f"  {rows[-1]['status']} {rows[-1].get('hf_gain')} {rows[-1]['time_s']:.1f} s "
                      f"{rows[-1]['message'][:200]}", flush=True)
                save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
