"""Example 2 under a sampled controller: the direct z design against the c2d of the continuous design.

QFT Toolbox Example 2 (``qftopt.examples.path("benchmark_ex2")``: P = k a/(s(s+a)), k, a in [1, 10],
robust stability 1.2 everywhere, tracking spread on [0.1, 15] rad/s), at the sample times of the
issue (T = 0.01, 0.05, 0.1 s) and at the faster ones where a sampled design exists (1, 2, 5 ms):

* **direct**: ``qft.synthesize`` on the sampled templates (the exact ZOH equivalents of the box at
  the design frequencies below pi/T) with ``ControllerStructure(z, p, dt=T)`` for the structures
  1/2, 2/3 and 3/3, each verified in z (``qft.verify``: the whole interval (0, pi/T], the worst
  plant of the box, |z| < 1 for every plant);
* **c2d**: the continuous IPOPT designs 1/2 and 2/3 of the same problem, discretized by the four
  methods of ``qft.discretize_controller`` and verified the same way
  (``qftopt.verify.c2d_check``).

Per row: verified or not, the worst margin (dB, > 0: missed by that much), the gain at the Nyquist
frequency |G(-1)| (the discrete high-frequency cost), the sensor-noise-to-input RMS gain
sqrt((1/pi) int_0^pi |G S|^2) of the nominal plant and its largest over the box's vertices, the
nominal crossover and the time. Writes ``benchmarks/results/discrete.json`` and ``.md`` and the
figure ``docs/figures/discrete_benchmark.png``.

    python benchmarks/discrete.py            # every sample time (about 15-25 min on 2 cores)
    python benchmarks/discrete.py --quick    # T = 0.01 s only
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import control
import numpy as np

import qftopt as qft
from qftopt.discretize import noise_rms_gain
from qftopt.verify import c2d_check

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
FIGURE = HERE.parent / "docs" / "figures" / "discrete_benchmark.png"

ISSUE_T = (0.01, 0.05, 0.1)
FAST_T = (0.001, 0.002, 0.005)
STRUCTURES = ((1, 2), (2, 3), (3, 3))
CONTINUOUS = ((1, 2), (2, 3))
METHODS = ("zoh", "tustin", "tustin_prewarp", "matched")


def _db(x: float) -> float:
    return 20.0 * math.log10(x) if x > 0 and math.isfinite(x) else (-math.inf if x == 0 else math.nan)


def _vertices(plant: Any) -> list[dict]:
    names = plant.uncertain_names
    corners = np.array(np.meshgrid(*[plant.bounds[n] for n in names])).reshape(len(names), -1).T
    return [dict(plant.nominal)] + [dict(plant.nominal, **dict(zip(names, c))) for c in corners]


def _noise(sampled: Any, G: Any) -> tuple[float, float]:
    """Sensor-noise-to-input RMS gain ``||G S||_2`` of the nominal plant, and its largest over the vertices."""
    out = []
    for p in _vertices(sampled):
        m = sampled.rational_models({k: np.array([v]) for k, v in p.items()})
        P = m.tf(0)
        try:
            out.append(noise_rms_gain(control.feedback(G, P)))
        except qft.QFTError:
            out.append(math.nan)
    return out[0], float(np.nanmax(out)) if np.any(np.isfinite(out)) else math.nan


def _crossover(v: Any) -> float:
    nm = getattr(v, "nominal_margins", None)
    return float(getattr(nm, "crossover", math.nan)) if nm is not None else math.nan


def _row(T: float, kind: str, label: str, G: Any, v: Any, seconds: float, sampled: Any, note: str = "") -> dict:
    k = abs(complex(G(-1.0))) if G is not None else math.nan
    n0, nmax = _noise(sampled, G) if G is not None and v is not None and v.stable else (math.nan, math.nan)
    return {"T": T, "kind": kind, "design": label, "verified": bool(v is not None and v.success),
            "stable": None if v is None else v.stable,
            "max_pole_magnitude": math.nan if v is None or getattr(v, "max_pole_magnitude", None) is None
            else float(np.nanmax(v.max_pole_magnitude)),
            "worst_margin_db": math.nan if v is None else float(v.worst_margin_db),
            "k_nyquist": k, "k_nyquist_db": _db(k), "noise_rms_nominal": n0, "noise_rms_worst_vertex": nmax,
            "crossover": math.nan if v is None else _crossover(v), "time_s": seconds,
            "controller": None if G is None else {"num": [float(c) for c in G.num[0][0]],
                                                  "den": [float(c) for c in G.den[0][0]], "dt": T},
            "note": note}


def _continuous_designs(pr: Any) -> dict:
    out = {}
    for z, p in CONTINUOUS:
        t0 = time.perf_counter()
        r = qft.synthesize(pr.templates, pr.specs, qft.ControllerStructure(z, p), raise_on_failure=False)
        out[(z, p)] = (r, time.perf_counter() - t0)
        print(f"continuous {z}/{p}: {r.status}, k_hf {r.hf_gain_db:.2f} dB ({out[(z, p)][1]:.1f} s)", flush=True)
    return out


def _direct(T: float, pr: Any, sampled: Any, omega: np.ndarray) -> list[dict]:
    ts = qft.TemplateSet.from_plant(sampled, omega, sampling="grid", points=10)   # the file's 10 x 10 grid
    rows = []
    for z, p in STRUCTURES:
        t0 = time.perf_counter()
        r = qft.synthesize(ts, pr.specs, qft.ControllerStructure(z, p, dt=T), raise_on_failure=False)
        dt_s = time.perf_counter() - t0
        v = r.verification
        note = "" if r.success else r.message.splitlines()[0]
        rows.append(_row(T, "direct", f"z design {z}/{p}", r.controller if r.success else None,
                         v if r.success else None, dt_s, sampled, note))
        if not r.success:
            rows[-1]["worst_margin_db"] = _least_violation(r)
        print(f"T = {T:g}: direct {z}/{p}: {r.status} ({dt_s:.1f} s) {note}", flush=True)
    return rows


def _least_violation(r: Any) -> float:
    """The violation (dB) the failed synthesis reports for its best candidate (nan when it names none)."""
    import re

    m = re.search(r"violated by ([0-9.]+) dB", r.message)
    return float(m.group(1)) if m else math.nan


def _c2d(T: float, pr: Any, sampled: Any, omega: np.ndarray, designs: dict) -> list[dict]:
    rows = []
    for (z, p), (r, _) in designs.items():
        if not r.success:
            continue
        t0 = time.perf_counter()
        chk = c2d_check(sampled, pr.specs, r.controller, T, METHODS, design_omega=omega)
        dt_s = (time.perf_counter() - t0) / len(METHODS)
        for row in chk.rows:
            if row.method == "continuous":
                continue
            rows.append(_row(T, "c2d", f"c2d {row.method} of continuous {z}/{p}", row.controller, row.verification,
                             dt_s, sampled, row.error or ""))
            print(f"T = {T:g}: c2d {row.method} {z}/{p}: verified {rows[-1]['verified']}, "
                  f"worst {rows[-1]['worst_margin_db']:.3g} dB, |G(-1)| {rows[-1]['k_nyquist_db']:.1f} dB", flush=True)
    return rows


def _w_cost(r: dict) -> tuple[float, int | None]:
    """The w' high-frequency gain ``lim nu^r |G_w(j nu)|`` (dB) and the w' relative degree ``r`` of a row's
    controller (``|G(-1)|`` itself when ``r = 0``), from its recorded z coefficients."""
    c = r.get("controller")
    if not c:
        return math.nan, None
    from qftopt.wplane import z_to_w

    nw, dw = z_to_w(c["num"], c["den"], c["dt"])
    nw, dw = np.trim_zeros(nw[0], "f"), np.trim_zeros(dw[0], "f")
    return _db(abs(nw[0] / dw[0])), int(dw.size - nw.size)


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if math.isnan(x):
            return "-"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return f"{x:.{digits}g}" if abs(x) < 1e4 else f"{x:.3e}"
    return str(x)


def _markdown(rows: list[dict], cont: list[dict], meta: dict) -> str:
    lines = ["# Example 2 under a sampled controller (benchmarks/discrete.py)", "",
             f"{meta['machine']}; {meta['total_s']:.0f} s in all. Design frequencies below pi/T only "
             "(100 rad/s is dropped at T = 0.05 and 0.1 s); the specs hold on the whole (0, pi/T].", "",
             "Continuous designs (IPOPT, verified on the continuous box):", "",
             "| structure | k_hf (dB) | crossover (rad/s) | time (s) |", "|---|---:|---:|---:|"]
    for c in cont:
        lines.append(f"| {c['structure']} | {_fmt(c['hf_gain_db'], 5)} | {_fmt(c['crossover'], 4)} | "
                     f"{_fmt(c['time_s'], 3)} |")
    lines += ["", "| T (s) | pi/T (rad/s) | design | verified | closed loops (max \\|z\\|) | worst margin (dB) | "
              "\\|G(-1)\\| (dB) | w' k_hf (dB), r | noise RMS \\|\\|G S\\|\\|2 nominal / worst vertex | crossover (rad/s) | time (s) |",
              "|---|---:|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        wk, wr = _w_cost(r)
        stab = "-" if r["stable"] is None else (("stable" if r["stable"] else "**unstable**") +
                                                f" ({_fmt(r['max_pole_magnitude'], 4)})")
        margin = _fmt(r["worst_margin_db"], 4) if r["stable"] is not False else "- (unstable)"
        knyq = "0 (zero at z = -1)" if r["k_nyquist_db"] == -math.inf or (
            isinstance(r["k_nyquist_db"], float) and r["k_nyquist_db"] < -200) else _fmt(r["k_nyquist_db"], 4)
        lines.append(f"| {r['T']:g} | {math.pi / r['T']:.4g} | {r['design']} | {_fmt(r['verified'])} | "
                     f"{stab} | {margin} | {knyq} | {_fmt(wk, 4)}{'' if wr is None else f', r = {wr}'} | "
                     f"{_fmt(r['noise_rms_nominal'])} / {_fmt(r['noise_rms_worst_vertex'])} | "
                     f"{_fmt(r['crossover'], 4)} | {_fmt(r['time_s'], 3)} |")
    lines += ["", "|G(-1)| is the gain at the Nyquist frequency; a controller with w' relative degree r >= 1 has r "
              "zeros at z = -1 (|G(-1)| = 0) and its cost is the w' high-frequency gain lim nu^r |G_w(j nu)| "
              "(the synthesis objective), equal to |G(-1)| when r = 0.", "",
              "A failed direct design's worst margin is the least violation its synthesis reports "
              "(its best candidate); |G(-1)| and the noise gains are given for verified or stable controllers."]
    return "\n".join(lines) + "\n"


def _figure(rows: list[dict]) -> None:
    from qftopt.plotting import plot_discrete_benchmark, save_figure

    fig = plot_discrete_benchmark([dict(r, cost_db=_w_cost(r)[0]) for r in rows])
    save_figure(fig, FIGURE)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="T = 0.01 s only")
    ap.add_argument("--tables", action="store_true", help="rewrite the markdown and the figure from the JSON")
    args = ap.parse_args(argv)
    if args.tables:
        doc = json.loads((RESULTS / "discrete.json").read_text())
        md = _markdown(doc["rows"], doc["continuous"], doc["meta"])
        (RESULTS / "discrete.md").write_text(md)
        _figure(doc["rows"])
        print(md)
        return
    t_all = time.perf_counter()
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    plant = pr.templates.plant
    designs = _continuous_designs(pr)
    cont = [{"structure": f"{z}/{p}", "success": r.success, "hf_gain_db": r.hf_gain_db,
             "crossover": float(r.crossover) if r.crossover is not None else math.nan, "time_s": s}
            for (z, p), (r, s) in designs.items()]
    rows: list[dict] = []
    for T in (ISSUE_T[:1] if args.quick else ISSUE_T + FAST_T):
        sampled = plant.discretize(T)
        omega = pr.templates.omega[pr.templates.omega < math.pi / T]
        rows += _direct(T, pr, sampled, omega)
        rows += _c2d(T, pr, sampled, omega, designs)
    rows.sort(key=lambda r: (r["T"], r["kind"] != "direct", r["design"]))
    import os
    import platform

    meta = {"machine": f"Python {platform.python_version()}, {os.cpu_count()} CPUs, load average "
                       f"{os.getloadavg()[0]:.2f}", "total_s": time.perf_counter() - t_all}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "discrete.json").write_text(json.dumps({"meta": meta, "continuous": cont, "rows": rows}, indent=2,
                                                      default=str))
    md = _markdown(rows, cont, meta)
    (RESULTS / "discrete.md").write_text(md)
    _figure(rows)
    print(md)


if __name__ == "__main__":
    main()
