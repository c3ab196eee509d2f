"""QFT toolbox Example 15 (2 x 2 MIMO, sequential loop closing): the toolbox's hand design against qftopt's.

The problem is the bundled ``qft_toolbox_ex15`` (P = (1/d) [[a, 3 + 0.5 a], [1, 8]],
d = s^2 + 0.03 a s + 10, a in [6, 8]; |s_ii| <= 1.8 everywhere, |s_ii| <= 0.01 w and
|s_ij| <= 0.005 w for w <= 10; two loops of 4 zeros, 4 poles and an integrator; loop 1 first).

* **published**: the toolbox's g_1, g_2 (``qft_toolbox_ex15_published.json``), verified by
  :func:`qftopt.mimo.verify_mimo` (every element spec on its whole band, the worst plant of the box,
  the eigenvalues of the interconnection);
* **qftopt (ipopt)** and **qftopt (convex)**: :func:`qftopt.mimo.synthesize_mimo` with each backend,
  verified the same way.

Per design: k_hf of each loop, the nominal crossover of each loop on its equivalent plant with the
other loop closed, the worst margin of every element spec (and where), the worst closed-loop pole,
and the family's step responses (reference and output disturbance: overshoot, settling, coupling
peaks); times of each design and verification. An independent numpy check recomputes every
design's element margins on 101 values of a x 4001 frequencies by ``np.linalg.inv``. Writes
``benchmarks/results/mimo_example15.{json,md}`` and ``docs/figures/mimo_ex15_{elements,steps}.png``.

    python benchmarks/mimo_example15.py             # both backends
    python benchmarks/mimo_example15.py --backends ipopt
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import control
import numpy as np

import qftopt as qft
from qftopt.mimo.design_file import design_mimo_problem, read_mimo_design
from qftopt.mimo.equivalent import controller_values, equivalent_plant
from qftopt.mimo.responses import step_responses
from qftopt.mimo.verify import verify_mimo

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
FIGURES = HERE.parent / "docs" / "figures"


def _tf_doc(g: Any) -> dict:
    return {"num": np.asarray(g.num[0][0], float).tolist(), "den": np.asarray(g.den[0][0], float).tolist()}


def _hf_gain(g: Any) -> float:
    num = np.trim_zeros(np.asarray(g.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(g.den[0][0], float), "f")
    return float(num[0] / den[0])


def _crossovers(problem: Any, controllers: list) -> list[float]:
    """Nominal crossover of each loop: |p_ii^e g_i| = 1 with every other loop closed (the first
    frequency from above, on a dense grid refined by interpolation in log-log)."""
    P = problem.plant
    nom = P.sample("list", points=[P.nominal])
    om = np.logspace(-3, 5, 8001)
    Pw = P.frequency_response(om, nom)
    g = controller_values(controllers, om)
    out = []
    for k in range(P.n):
        L = np.abs(equivalent_plant(Pw, g, k)[:, 0] * g[:, k])
        above = np.flatnonzero(L >= 1.0)
        if above.size == 0 or above[-1] == om.size - 1:
            out.append(float("nan"))
            continue
        i = above[-1]
        x0, x1 = np.log(om[i]), np.log(om[i + 1])
        y0, y1 = np.log(L[i]), np.log(L[i + 1])
        out.append(float(np.exp(x0 - y0 * (x1 - x0) / (y1 - y0))))
    return out


def _numpy_margins(problem: Any, controllers: list) -> dict:
    """Independent check: worst |s_ij| / W_ij (dB) over 101 values of a x 4001 frequencies, np.linalg.inv."""
    P = problem.plant
    a = np.linspace(6.0, 8.0, 101)
    om = np.logspace(-3, 4, 4001)
    s = 1j * om[:, None]
    d = s * s + 0.03 * a[None, :] * s + 10.0
    M = np.empty(d.shape + (2, 2), dtype=complex)
    M[..., 0, 0], M[..., 0, 1] = a / d, (3 + 0.5 * a) / d
    M[..., 1, 0], M[..., 1, 1] = 1 / d, 8 / d
    g = controller_values(controllers, om)
    S = np.linalg.inv(np.eye(2) + M * g[:, None, None, :])
    out = {}
    for spec in problem.specs:
        i, j = spec.element[0] - 1, spec.element[1] - 1
        band = spec.applies(om, design=False) if spec.omega is not None else np.ones(om.size, bool)
        W = spec.weight(om[band])
        marg = 20 * np.log10(np.abs(S[band, :, i, j]).max(axis=1) / W)
        out[spec.describe()] = float(marg.max())
    del P
    return out


def _element_curves(problem: Any, controllers: list, om: np.ndarray) -> np.ndarray:
    """max over 41 plants of |s_ij(j w)|, shape (n_w, 2, 2)."""
    P = problem.plant
    smp = P.sample("grid", points=41)
    Pw = P.frequency_response(om, smp)
    g = controller_values(controllers, om)
    S = np.linalg.inv(np.eye(2) + Pw * g[:, None, None, :])
    return np.abs(S).max(axis=1)


def _row(label: str, problem: Any, controllers: list, ver: Any, t_design: float | None, t_verify: float,
         extra: dict | None = None) -> dict:
    t = np.linspace(0.0, 2.0, 2001)
    smp = problem.plant.sample("grid", points=11)
    resp = step_responses(problem.plant, smp, controllers, t)
    checks = [{"element": list(c.element) if getattr(c, "element", None) else None, "spec": c.description,
               "worst_margin_db": c.worst_margin_db, "at_omega": c.at_omega} for c in ver.specs]
    row = {"design": label, "verified": bool(ver.success), "stable": ver.stable,
           "hf_gain": [_hf_gain(g) for g in controllers],
           "hf_gain_db": [20 * np.log10(_hf_gain(g)) for g in controllers],
           "crossover": _crossovers(problem, controllers),
           "worst_margin_db": ver.worst_margin_db, "specs": checks,
           "max_real_pole": float(np.max(ver.max_real_pole)) if np.size(ver.max_real_pole) else None,
           "numpy_check_db": _numpy_margins(problem, controllers),
           "steps": resp.summary(), "design_s": t_design, "verify_s": t_verify,
           "controller": {"loops": [_tf_doc(g) for g in controllers]}}
    row.update(extra or {})
    return row, resp


def run(backends: list[str]) -> dict:
    problem = qft.examples.load("qft_toolbox_ex15")
    pub = read_mimo_design(Path(qft.examples.path("qft_toolbox_ex15")).with_name("qft_toolbox_ex15_published.json"),
                           n=2)
    rows, resps = [], {}
    t0 = time.perf_counter()
    ver = verify_mimo(problem.plant, problem.specs, list(pub.controllers), design_omega=problem.omega)
    row, resp = _row("toolbox (published)", problem, list(pub.controllers), ver, None, time.perf_counter() - t0)
    rows.append(row)
    resps["toolbox (published)"] = resp
    print(f"published: verified={ver.success} worst {ver.worst_margin_db:.4f} dB", flush=True)
    for be in backends:
        t0 = time.perf_counter()
        res = design_mimo_problem(problem, backend=be, progress=lambda m: print("  ", m, flush=True))
        t_design = time.perf_counter() - t0
        label = f"qftopt ({be})"
        if not res.success or any(g is None for g in res.controllers):
            rows.append({"design": label, "verified": False, "message": res.message, "design_s": t_design,
                         "loop_designs": res.to_dict()["loop_designs"]})
            print(f"{label}: FAILED {res.message}", flush=True)
            continue
        t1 = time.perf_counter()
        ver = verify_mimo(problem.plant, problem.specs, list(res.controllers), design_omega=problem.omega)
        row, resp = _row(label, problem, list(res.controllers), ver, t_design, time.perf_counter() - t1,
                         {"refinements": res.refinements, "loop_times_s": {k: v for k, v in res.timings.items()}})
        rows.append(row)
        resps[label] = resp
        print(f"{label}: verified={ver.success} k_hf {row['hf_gain']} worst {ver.worst_margin_db:.4f} dB "
              f"({t_design:.1f} s)", flush=True)
    _figures(problem, rows, resps)
    return {"problem": "qft_toolbox_ex15", "rows": rows}


def _figures(problem: Any, rows: list, resps: dict) -> None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        from qftopt.plotting import plot_mimo_elements, plot_mimo_steps
    except ImportError:          # plotting functions not there yet
        return
    om = np.logspace(-2, 3, 600)
    curves = {}
    for r in rows:
        if "controller" not in r:
            continue
        ctrls = [control.tf(l["num"], l["den"]) for l in r["controller"]["loops"]]
        curves[r["design"]] = _element_curves(problem, ctrls, om)
    bounds = []
    for spec in problem.specs:
        band = om[spec.applies(om, design=False)] if spec.omega is not None else om
        bounds.append((spec.element[0], spec.element[1], band, spec.weight(band), spec.describe()))
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig = plot_mimo_elements(om, curves, bounds, title="Example 15: worst |s_ij| over the family")
    fig = getattr(fig, "figure", fig)
    fig.savefig(FIGURES / "mimo_ex15_elements.png", dpi=110)
    t = next(iter(resps.values())).t
    for kind in ("reference", "disturbance"):
        fig = plot_mimo_steps(t, resps, kind=kind)
        fig = getattr(fig, "figure", fig)
        fig.savefig(FIGURES / f"mimo_ex15_steps_{kind}.png", dpi=110)


def _cell(text: Any) -> str:
    """A markdown table cell: pipes escaped (spec descriptions hold |S_ij|)."""
    return str(text).replace("|", "\\|")


def _markdown(out: dict) -> str:
    rows = [r for r in out["rows"] if "hf_gain" in r]
    lines = ["| design | verified | k_hf g_1 | k_hf g_2 | crossover loop 1 (rad/s) | crossover loop 2 (rad/s) | "
             "worst margin (dB) | max Re(pole) | design (s) | verify (s) |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        ds = "" if r["design_s"] is None else f"{r['design_s']:.1f}"
        lines.append(f"| {r['design']} | {'yes' if r['verified'] else 'no'} | {r['hf_gain'][0]:.4g} "
                     f"({r['hf_gain_db'][0]:.2f} dB) | {r['hf_gain'][1]:.4g} ({r['hf_gain_db'][1]:.2f} dB) | "
                     f"{r['crossover'][0]:.4g} | {r['crossover'][1]:.4g} | {r['worst_margin_db']:.4f} | "
                     f"{r['max_real_pole']:.4g} | {ds} | {r['verify_s']:.2f} |")
    for r in out["rows"]:
        if "hf_gain" not in r:
            lines.append(f"| {r['design']} | no ({_cell(r.get('message', ''))}) | | | | | | | {r['design_s']:.1f} | |")
    lines += ["", "Worst margin of every element spec (dB, qftopt's verification / independent numpy check on "
              "101 values of a x 4001 frequencies):", ""]
    specs = [c["spec"] for c in rows[0]["specs"]]
    lines.append("| spec | " + " | ".join(r["design"] for r in rows) + " |")
    lines.append("|---|" + "---:|" * len(rows))
    for k, sp in enumerate(specs):
        cells = []
        for r in rows:
            c = r["specs"][k]
            cells.append(f"{c['worst_margin_db']:.3f} / {r['numpy_check_db'].get(sp, float('nan')):.3f}")
        lines.append(f"| {_cell(sp)} | " + " | ".join(cells) + " |")
    lines += ["", "Step responses of the family (11 plants): worst over the family.", ""]
    keys = list(rows[0]["steps"])
    lines.append("| quantity | " + " | ".join(r["design"] for r in rows) + " |")
    lines.append("|---|" + "---:|" * len(rows))
    for key in keys:
        lines.append(f"| {key} | " + " | ".join(f"{r['steps'][key]:.4g}" for r in rows) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backends", nargs="+", default=["ipopt", "convex"])
    ap.add_argument("--part", help="write benchmarks/results/mimo_example15.<PART>.json only (a parallel run)")
    ap.add_argument("--merge", nargs="+", metavar="PART", help="merge the parts' rows into the results and figures")
    args = ap.parse_args(argv)
    RESULTS.mkdir(exist_ok=True)
    if args.merge:
        rows = []
        for part in args.merge:
            for r in json.loads((RESULTS / f"mimo_example15.{part}.json").read_text())["rows"]:
                if all(r["design"] != q["design"] for q in rows):
                    rows.append(r)
        out = {"problem": "qft_toolbox_ex15", "rows": rows}
        problem = qft.examples.load("qft_toolbox_ex15")
        t = np.linspace(0.0, 2.0, 2001)
        smp = problem.plant.sample("grid", points=11)
        resps = {r["design"]: step_responses(problem.plant, smp, [control.tf(l["num"], l["den"])
                                                                   for l in r["controller"]["loops"]], t)
                 for r in rows if "controller" in r}
        _figures(problem, rows, resps)
    else:
        out = run(args.backends)
        if args.part:
            (RESULTS / f"mimo_example15.{args.part}.json").write_text(json.dumps(out, indent=2, default=float))
            return
    (RESULTS / "mimo_example15.json").write_text(json.dumps(out, indent=2, default=float))
    (RESULTS / "mimo_example15.md").write_text(_markdown(out))
    print(_markdown(out))


if __name__ == "__main__":
    main()
