"""Each spec's own bound at two design frequencies of Example 2 (docs/formulations.md).

At a fixed nominal phase every spec is a quadratic inequality in g = |L0|: the forbidden
magnitudes are at most two intervals per template point, and the allowed set is a union of
intervals (multi-valued at 15 rad/s).  Drawn with qftopt.plotting.bound_curves from the
per-spec bounds of qftopt.compute_bounds.
"""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

from _figdata import example2
from qftopt.plotting import bound_curves

pr, bounds = example2()
ts = pr.templates
COLORS = {"robust_stability": "tab:blue", "tracking": "tab:orange"}
NAMES = {"robust_stability": "robust stability |L/(1+L)| ≤ 1.2",
         "tracking": "tracking spread max|T|/min|T| ≤ |Tu/Tl|"}

fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.4))
for ax, w, ylim in zip(axes, (1.0, 15.0), ((-5, 35), (-60, 25))):
    col = int(np.flatnonzero(np.isclose(bounds.omega, w))[0])
    i = ts.index_of(w)
    ax.scatter(ts.phase_deg[i], ts.mag_db[i], s=9, color="0.6", zorder=2, linewidths=0)
    k0 = ts.nominal_index
    ax.scatter(ts.phase_deg[i, k0], ts.mag_db[i, k0], s=45, marker="s", color="0.35", ec="k", zorder=3)
    for spec, fbs in zip(bounds.specs, bounds.per_spec):
        fb = fbs[col]
        if fb is None:
            continue
        c = COLORS[spec.kind]
        curves = bound_curves(fb.phases_deg, fb.lo_db, fb.hi_db)
        for line in curves["lower"]:
            ax.plot(line[:, 0], line[:, 1], color=c, lw=1.8)
        for line in curves["upper"]:
            ax.plot(line[:, 0], line[:, 1], color=c, lw=1.8, ls="--")
        for seg in curves["closure"]:
            ax.plot(seg[:, 0], seg[:, 1], color=c, lw=1.8, ls=":")
    ax.set_xlim(-360, 0)
    ax.set_xticks(np.arange(-360, 1, 45))
    ax.set_ylim(*ylim)
    ax.grid(True, color="0.92", lw=0.6)
    ax.set_xlabel("Nominal open-loop phase (deg)")
    ax.set_ylabel("Nominal open-loop magnitude (dB)")
    ax.set_title(f"ω = {w:g} rad/s")
handles = [Line2D([], [], color=COLORS[k], lw=1.8, label=NAMES[k]) for k in COLORS]
handles += [Line2D([], [], color="k", lw=1.4, label="lower bound (allowed above)"),
            Line2D([], [], color="k", lw=1.4, ls="--", label="upper bound (allowed below)"),
            Line2D([], [], marker="o", color="0.6", lw=0, label="template points P_k(jω)"),
            Line2D([], [], marker="s", color="0.35", mec="k", lw=0, label="nominal P_0(jω)")]
fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8.5, frameon=False)
fig.tight_layout(rect=(0, 0.12, 1, 1))
