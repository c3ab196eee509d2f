"""Order sweeps (docs/benchmarks.md), from benchmarks/results/sweep.json (python benchmarks/sweep.py)."""

import matplotlib.pyplot as plt
import numpy as np

from _figdata import results
from qftopt.plotting import plot_order_sweep

data = results("sweep")
fig, axes = plt.subplots(2, 2, figsize=(10.5, 7.6))

ax = axes[0, 0]
timing = data["timing"]
names = [t["run"].replace(" (", "\n(") for t in timing]
walls = [t["wall_s"] for t in timing]
bars = ax.bar(names, walls, color=["0.6", "tab:blue", "tab:orange"], width=0.55)
for b, t in zip(bars, timing):
    ax.text(b.get_x() + b.get_width() / 2, t["wall_s"] + 3, f"{t['wall_s']:.1f} s\n{t['speedup_over_serial']:.2f}×",
            ha="center", fontsize=8.5)
ax.set_ylim(0, max(walls) * 1.3)
ax.set_ylabel("wall time (s)")
ax.set_title("FJR sweep 0/1 … 4/5 (19 structures), 2 cores", fontsize=10)
ax.tick_params(axis="x", labelsize=8)

ax = axes[0, 1]
pts = data["fjr"]["points"]
serial = {(p["zeros"], p["poles"]): p["time_s"] for p in data["fjr_serial"]["points"]}
x = np.arange(len(pts))
ax.bar(x - 0.2, [serial[(p["zeros"], p["poles"])] for p in pts], 0.4, color="0.6", label="serial")
ax.bar(x + 0.2, [p["time_s"] for p in pts], 0.4, color=["tab:blue" if p["success"] else "tab:red" for p in pts],
       label="process pool (red: no verified design)")
ax.set_xticks(x, [f"{p['zeros']}/{p['poles']}" for p in pts], fontsize=7, rotation=90)
ax.set_ylabel("time per structure (s)")
ax.set_title("FJR sweep: time of each structure", fontsize=10)
ax.legend(fontsize=8, loc="upper left")

plot_order_sweep(data["fjr"]["points"], data["fjr"].get("asymptote", []), ax=axes[1, 0])
axes[1, 0].set_title("FJR paper problem: order against k_hf", fontsize=10)
plot_order_sweep(data["ex2"]["points"], data["ex2"].get("asymptote", []), ax=axes[1, 1])
axes[1, 1].set_title("Example 2: order against k_hf (dashed: 10-pole limit)", fontsize=10)
for ax, right in ((axes[1, 0], 5.45), (axes[1, 1], 4.45)):     # room for the labels of the failed points
    ax.set_xlim(0.7, right)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=7.5, frameon=False)
for ax in axes.ravel():
    ax.grid(True, axis="y", color="0.9", lw=0.5)
    ax.set_axisbelow(True)
fig.tight_layout()
