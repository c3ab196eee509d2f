"""IPOPT against the convex backend, per case (docs/benchmarks.md), from benchmarks/results/backends.json."""

import matplotlib.pyplot as plt
import numpy as np

from _figdata import results

data = results("backends")
rows = data["rows"]
labels = [f"{r['case']}\n{r['structure']}" for r in rows]
runs = [("ipopt", "IPOPT, cold multistart", "tab:blue"), ("convex", "convex (SCP)", "tab:orange"),
        ("ipopt_warm_only", "IPOPT from the convex design only", "tab:green")]
x = np.arange(len(rows))
fig, (ax_k, ax_t) = plt.subplots(1, 2, figsize=(10.5, 4.3))
width = 0.27
for j, (key, name, c) in enumerate(runs):
    ref = np.array([r["ipopt"]["hf_gain_db"] for r in rows])
    val = np.array([r[key]["hf_gain_db"] if r[key]["success"] else np.nan for r in rows])
    if key != "ipopt":
        ax_k.bar(x + (j - 1.5) * width + width / 2, val - ref, width, color=c, label=name)
    ax_t.bar(x + (j - 1) * width, [r[key]["wall_s"] for r in rows], width, color=c, label=name)
ax_k.axhline(0, color="k", lw=0.8)
ax_k.set_xticks(x, labels, fontsize=8)
ax_k.set_ylabel("k_hf − k_hf of cold IPOPT (dB)")
ax_k.set_title("verified k_hf against cold IPOPT (lower is better)", fontsize=10)
ax_k.legend(fontsize=8, loc="lower left")
ax_t.set_yscale("log")
ax_t.set_xticks(x, labels, fontsize=8)
ax_t.set_ylabel("wall time (s)")
ax_t.set_title("wall time of one verified design", fontsize=10)
ax_t.legend(fontsize=8, loc="upper left")
for ax in (ax_k, ax_t):
    ax.grid(True, axis="y", color="0.9", lw=0.5)
    ax.set_axisbelow(True)
fig.tight_layout()
