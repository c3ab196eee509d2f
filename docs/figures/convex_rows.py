"""The convex backend's rows for one plant at one frequency, in the plane of L = G P (docs/formulations.md).

Every closed-loop spec |N/(1+L)| <= W is replaced, around the current loop value L0, by
|N| <= beta W Re(conj(u0) (1 + L)) with u0 = (1 + L0)/|1 + L0| (qftopt/synthesis/convex.py):
an inner approximation that is exact at L0.  Left, N = 1 (sensitivity): a half-plane.  Right,
N = L (robust stability): a second-order cone, the inside of a conic.  The trust region
|G - G0| <= rho |G0| is, for this plant, the disk |L - L0| <= rho |L0|.
"""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

BETA = 10 ** (-0.01 / 20)        # the default backoff, 0.01 dB
RHO = 0.3                         # a trust-region radius (relative)
CASES = [  # (title, N, W, L0, window)
    ("sensitivity |1/(1+L)| ≤ 2: a linear row", "1", 2.0, 1.2 * np.exp(-1j * np.radians(140)),
     (-2.3, 0.7, -2.0, 0.6)),
    ("robust stability |L/(1+L)| ≤ 1.2: a cone", "L", 1.2, 1.6 * np.exp(-1j * np.radians(110)),
     (-6.3, 1.7, -3.4, 3.0)),
]

fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.6))
for ax, (title, kind, W, L0, (x0, x1, y0, y1)) in zip(axes, CASES):
    x, y = np.meshgrid(np.linspace(x0, x1, 600), np.linspace(y0, y1, 600))
    L = x + 1j * y
    N = np.ones_like(L) if kind == "1" else L
    exact = np.abs(N) - W * np.abs(1 + L)                     # <= 0: the spec holds
    u0 = (1 + L0) / abs(1 + L0)
    row = np.abs(N) - BETA * W * np.real(np.conj(u0) * (1 + L))  # <= 0: the convex row holds
    ax.contourf(x, y, exact, levels=[0, np.inf], colors=["#f4c7c3"])
    ax.contour(x, y, exact, levels=[0], colors=["#b03a2e"], linewidths=1.2)
    ax.contourf(x, y, row, levels=[-np.inf, 0], colors=["#cfe2f3"], alpha=0.8)
    ax.contour(x, y, row, levels=[0], colors=["#1f4e79"], linewidths=1.4)
    ax.add_patch(Circle((L0.real, L0.imag), RHO * abs(L0), fill=False, ls="--", lw=1.3, ec="0.2"))
    ax.plot(L0.real, L0.imag, "ko", ms=5)
    ax.annotate("L0", (L0.real, L0.imag), xytext=(6, 6), textcoords="offset points", fontsize=10)
    ax.plot(-1, 0, "P", color="#b03a2e", ms=8)
    ax.annotate("−1", (-1, 0), xytext=(-16, 7), textcoords="offset points", fontsize=9, color="#b03a2e")
    ax.axhline(0, color="0.8", lw=0.6, zorder=0)
    ax.axvline(0, color="0.8", lw=0.6, zorder=0)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_title(title, fontsize=10.5)
handles = [Patch(fc="#f4c7c3", ec="#b03a2e", label="violated: |N/(1+L)| > W"),
           Patch(fc="#cfe2f3", ec="#1f4e79", label="convex row around L0 (inner approximation)"),
           Line2D([], [], color="0.2", ls="--", label="trust region |L − L0| ≤ ρ|L0|, ρ = 0.3")]
fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8.5, frameon=False)
fig.tight_layout(rect=(0, 0.07, 1, 1))
