"""Published designs on our reference problems, verified the same way as ours.

Example 2 is the QFT Toolbox's tracking example (``qftex2``, Borghesani, Chait &
Yaniv; P = k a / (s (s + a)), k, a in [1, 10]). Its design
``G = (3.0787e6 s^2 + 3.5365e8 s + 3.8529e8) / (s^3 + 1528.8 s^2 + 1.0636e6 s + 4.2810e7)``
(a 2 zero / 3 pole controller) is verified on ``qftopt.examples.path("benchmark_ex2")`` (dense
plant set, >= 1000 frequencies) and compared with the latest synthesis results in
``benchmarks/results/synthesis.json`` when present. Writes
``benchmarks/results/published.json`` and ``.md``.

    python benchmarks/published.py
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import control

import qftopt as qft

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"

QFT_TOOLBOX_EX2_G = control.tf([3.0787e6, 3.5365e8, 3.8529e8], [1.0, 1.5288e3, 1.0636e6, 4.2810e7])


def main() -> None:
    pr = qft.load_problem(qft.examples.path("benchmark_ex2"))
    v = qft.verify(pr.templates.plant, pr.specs, QFT_TOOLBOX_EX2_G, design_omega=pr.templates.omega, plants="dense")
    k = float(QFT_TOOLBOX_EX2_G.num[0][0][0] / QFT_TOOLBOX_EX2_G.den[0][0][0])
    row = {"case": "example2", "design": "QFT Toolbox qftex2 (published)", "structure": "2/3", "hf_gain": k,
           "hf_gain_db": 20 * math.log10(k), "crossover": float(v.nominal_margins.crossover),
           "verified": bool(v.success), "stable": bool(v.stable), "worst_margin_db": float(v.worst_margin_db),
           "n_omega": int(v.omega.size), "n_plants": int(v.n_plants)}
    ours = []
    syn = RESULTS / "synthesis.json"
    if syn.exists():
        ours = [r for r in json.loads(syn.read_text()) if r["case"] == "example2" and r["success"]]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "published.json").write_text(json.dumps({"published": [row], "ours": ours}, indent=2, default=str))
    lines = ["# Published designs against qftopt", "",
             "| problem | design | structure | verified | k_hf (dB) | crossover (rad/s) | worst margin (dB) |",
             "|---|---|---|---|---:|---:|---:|",
             f"| Example 2 | {row['design']} | 2/3 | {row['verified']} ({row['n_omega']} freq. x {row['n_plants']} "
             f"plants, stable: {row['stable']}) | {row['hf_gain_db']:.2f} | {row['crossover']:.4g} | "
             f"{row['worst_margin_db']:.4f} |"]
    for r in ours:
        lines.append(f"| Example 2 | qftopt (IPOPT) | {r['structure']} | True | {r['hf_gain_db']:.2f} | "
                     f"{r['crossover']:.4g} | {r['worst_margin_db']:.4f} |")
    for r in ours:
        lines.append(f"\nqftopt {r['structure']}: {row['hf_gain_db'] - r['hf_gain_db']:.1f} dB below the published 2/3.")
    (RESULTS / "published.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
