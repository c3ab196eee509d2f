"""Bounds: speed of the vectorized library against a per-plant loop, and accuracy against brute force
(docs/benchmarks.md), from benchmarks/results/bounds.json and bounds_accuracy.json."""

import matplotlib.pyplot as plt
import numpy as np

from _figdata import results

speed = results("bounds")
acc = results("bounds_accuracy")
fig, (ax_s, ax_a) = plt.subplots(1, 2, figsize=(10.0, 3.9), gridspec_kw={"width_ratios": [1, 1.3]})
names = ["qftopt\n(vectorized)", "per-plant\nPython loop"]
vals = [speed["vectorized_s"]["total"], speed["loop_s"]["total"]]
bars = ax_s.bar(names, vals, color=["tab:blue", "0.6"], width=0.55)
for b, v in zip(bars, vals):
    ax_s.text(b.get_x() + b.get_width() / 2, v * 1.15, f"{v:.3g} s", ha="center", fontsize=9)
ax_s.set_yscale("log")
ax_s.set_ylim(0.05, 100)
ax_s.set_ylabel("templates + bounds, median (s)")
p = speed["problem"]
ax_s.set_title(f"{p['n_omega']} frequencies × {p['n_plants']} plants × {p['n_phases']} phases: "
               f"{speed['speedup_total']:.1f}× faster", fontsize=9.5)
rows = acc["rows"]
y = np.arange(len(rows))
ax_a.barh(y, [r["max_deviation_db"] for r in rows], color="tab:green", height=0.5)
ax_a.set_yticks(y, [r["problem"].replace(": ", ":\n") for r in rows], fontsize=8)
ax_a.invert_yaxis()
ax_a.set_xscale("log")
ax_a.set_xlim(1e-10, 1e-3)
ax_a.set_xlabel("largest deviation from brute force (dB)")
for yi, r in zip(y, rows):
    ax_a.text(r["max_deviation_db"] * 1.3, yi, f"{r['max_deviation_db']:.2g} dB, "
              f"{r['spurious_edges']}/{r['edges_checked']} spurious edges", va="center", fontsize=8)
ax_a.set_title("accuracy (every phase of a 1° grid, every template point)", fontsize=9.5)
for ax in (ax_s, ax_a):
    ax.grid(True, axis="x" if ax is ax_a else "y", color="0.9", lw=0.5)
    ax.set_axisbelow(True)
fig.tight_layout()
