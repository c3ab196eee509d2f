"""Synthesis benchmarks (docs/benchmarks.md), from benchmarks/results/synthesis.json,
fjr_structures.json and published.json."""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from _figdata import results

# (the "cold" entry holds the before/after single cold calls, docs/synthesis.md; not charted here)
syn = {(r["case"], r["structure"]): r for r in results("synthesis") if "structure" in r}
cases = [("example2", "1/2", "Example 2, 1/2"), ("example2", "2/3", "Example 2, 2/3"), ("fjr", "2/2", "FJR, 2/2")]
fig, axes = plt.subplots(2, 2, figsize=(10.5, 7.6))

# (a) wall time with the pre-solve against IPOPT only
ax = axes[0, 0]
x = np.arange(len(cases))
fast = [syn[(c, s)]["wall_median_s"] for c, s, _ in cases]
slow = [syn[(f"{c} (IPOPT only)", s)]["wall_median_s"] for c, s, _ in cases]
ax.bar(x - 0.2, fast, 0.4, color="tab:blue", label="pre-solve (SLSQP) + IPOPT polish, the default")
ax.bar(x + 0.2, slow, 0.4, color="0.6", label="IPOPT multistart only (presolve=False)")
for xi, f, s in zip(x, fast, slow):
    ax.text(xi + 0.2, s * 1.12, f"{s / f:.1f}×", ha="center", fontsize=9)
ax.set_yscale("log")
ax.set_ylim(0.3, 600)
ax.set_xticks(x, [f"{lab}\n{syn[(c, st)]['hf_gain_db']:.2f}/{syn[(c + ' (IPOPT only)', st)]['hf_gain_db']:.2f}"
                 for c, st, lab in cases], fontsize=8)
ax.set_ylabel("wall time, median (s)")
ax.set_title("one verified design (k_hf in dB: default/IPOPT only)", fontsize=10)
ax.legend(fontsize=8, loc="upper left")

# (b) where the time goes (medians, default path)
ax = axes[0, 1]
bottom = np.zeros(len(cases))
for key, name, c in (("build_median_s", "build", "tab:purple"), ("solve_median_s", "solve", "tab:blue"),
                     ("verify_median_s", "verify", "tab:green")):
    v = np.array([syn[(cc, s)][key] for cc, s, _ in cases])
    ax.bar(x, v, 0.5, bottom=bottom, color=c, label=name)
    bottom += v
ax.set_xticks(x, [lab for *_, lab in cases])
ax.set_ylabel("median (s)")
ax.set_title("default path: build / solve / verify", fontsize=10)
ax.legend(fontsize=8, loc="upper left")

# (c) the FJR structure table
ax = axes[1, 0]
rows = [r for r in results("fjr_structures")]
colors = {0: "tab:blue", 1: "tab:orange", 2: "tab:green", 3: "tab:red"}
labels = []
for i, r in enumerate(rows):
    z, p = (int(v) for v in r["structure"].split("/"))
    labels.append(r["structure"])
    if r["success"]:
        ax.bar(i, r["hf_gain_db"], 0.7, color=colors[p - z])
    else:
        ax.text(i, 5, "infeasible" if r["status"] == "infeasible" else r["status"], rotation=90,
                ha="center", va="bottom", fontsize=7.5, color="0.4")
ax.axhline(129.2, color="k", ls="--", lw=1.0)
ax.set_xticks(range(len(rows)), labels, fontsize=8)
ax.set_ylabel("verified k_hf (dB)")
ax.set_title("FJR paper problem, every structure z/p (one run each)", fontsize=10)
ax.legend(handles=[Patch(color=c, label=f"relative degree {d}") for d, c in colors.items()]
          + [Line2D([], [], color="k", ls="--", lw=1.0, label="paper's G (2/2): 129.2 dB")],
          fontsize=7.5, loc="upper left", ncol=2)
ax.set_xlim(-0.7, len(rows) - 0.3)
ax.set_ylim(0, 460)

# (d) Example 2: the published design against qftopt's
ax = axes[1, 1]
pub = results("published")
items = [(f"{r['design']}\n{r['structure']}", r["hf_gain_db"], "0.6") for r in pub["published"]]
items += [(f"qftopt (IPOPT)\n{r['structure']}", r["hf_gain_db"], "tab:blue") for r in pub["ours"]]
y = np.arange(len(items))
ax.barh(y, [v for _, v, _ in items], color=[c for *_, c in items], height=0.55)
for yi, (_, v, _) in zip(y, items):
    ax.text(v + 1.5, yi, f"{v:.2f} dB", va="center", fontsize=9)
ax.set_yticks(y, [n for n, _, _ in items], fontsize=8.5)
ax.invert_yaxis()
ax.set_xlim(0, 160)
ax.set_xlabel("verified k_hf (dB)")
ax.set_title("Example 2: the QFT Toolbox's design against qftopt's", fontsize=10)
for ax in axes.ravel():
    ax.grid(True, axis="x" if ax is axes[1, 1] else "y", color="0.9", lw=0.5)
    ax.set_axisbelow(True)
fig.tight_layout()
