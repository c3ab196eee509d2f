"""The FJR physical floor benchmark (docs/benchmarks.md), from benchmarks/results/fjr_floor.json
(python benchmarks/fjr_floor.py)."""

import matplotlib.pyplot as plt
import numpy as np

from _figdata import results

data = results("fjr_floor")
pts = [p for p in data["points"] if p["success"]]
e = np.array([p["e_max"] for p in pts])
u = np.array([p["u_peak"] for p in pts])
fig, (ax_u, ax_t) = plt.subplots(1, 2, figsize=(10.0, 4.0))
ax_u.loglog(e, u, "o-", color="k", ms=4, lw=1.4, label="floor: LP optimum, checked on the nonlinear robot")
ee = np.geomspace(e.min(), e.max(), 50)
ax_u.loglog(ee, data["coefficient"] * ee ** data["exponent"], "--", color="tab:orange", lw=1.2,
            label=f"fit {data['coefficient']:.1f} e^{data['exponent']:.3f} (rms log10 residual {data['fit_rms_log10']:.3f})")
for row in data["paper"]:
    ax_u.loglog(row["e_inf"], row["u_inf"], "s", color="tab:red", ms=6)
    ax_u.annotate(f"{row['name']}: {row['ratio']:.1f}× the floor", (row["e_inf"], row["u_inf"]),
                  xytext=(6, 4), textcoords="offset points", fontsize=7.5, color="tab:red")
ax_u.set_xlabel("e_max (rad)")
ax_u.set_ylabel("least peak torque (N m)")
ax_u.set_title("|sin 8t − q1| ≤ e_max on [0, 5 s], nominal robot from rest", fontsize=9.5)
ax_u.set_xlim(0.03, 0.8)
ax_u.set_ylim(3e2, 1e8)
ax_u.set_xticks([0.04, 0.1, 0.2, 0.3, 0.5], ["0.04", "0.1", "0.2", "0.3", "0.5"])
ax_u.xaxis.set_minor_formatter(plt.NullFormatter())
ax_u.legend(fontsize=7.5, loc="lower left")
x = np.arange(len(pts))
ax_t.bar(x, [p["wall_s"] for p in pts], color=["tab:blue" if p["iterations"] == 1 else "tab:purple" for p in pts])
ax_t.set_xticks(x, [f"{v:g}" for v in e], fontsize=8)
ax_t.set_xlabel("e_max (rad)")
ax_t.set_ylabel("wall time (s)")
ax_t.set_title(f"time per point (blue: 1 LP, purple: 2 LPs); whole curve {data['curve_wall_s']:.0f} s", fontsize=9.5)
for ax in (ax_u, ax_t):
    ax.grid(True, which="major", color="0.9", lw=0.5)
    ax.set_axisbelow(True)
fig.tight_layout()
