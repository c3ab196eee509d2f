"""The prefilter's linear programme for Example 2 (docs/formulations.md).

With the loop G fixed, |Tl| <= |F T_k| <= |Tu| for every plant is, at each frequency, an interval
for |F|: from |Tl| / min_k |T_k| to |Tu| / max_k |T_k|.  With the poles of F fixed, |F(jw)|^2 is
linear in the coefficients of the numerator's spectral polynomial, so these intervals are linear
rows.  The corridor is drawn for the 100 template plants; F is qftopt.synthesize_prefilter's
0/2 prefilter (verified on the box).
"""

import matplotlib.pyplot as plt
import numpy as np

from _figdata import example2, example2_design

pr, _ = example2()
res, pre = example2_design()
tracking = pr.tracking[0]
w = np.logspace(-2, 2, 400)
G = res.controller
Gj = np.array([complex(G(1j * x)) for x in w])
L = Gj[:, None] * pr.templates.response(w)
T = np.abs(L / (1 + L))
lo_tol, hi_tol = tracking.tolerances(w)
lo = 20 * np.log10(lo_tol / T.min(axis=1))
hi = 20 * np.log10(hi_tol / T.max(axis=1))
F = pre.prefilter
Fdb = 20 * np.log10(np.abs([complex(F(1j * x)) for x in w]))
band = (w >= tracking.omega.min()) & (w <= tracking.omega.max())

fig, ax = plt.subplots(figsize=(8.6, 4.2))
ax.fill_between(w[band], lo[band], hi[band], color="#cfe2f3", label="allowed |F| (every plant), on the band")
ax.semilogx(w, lo, color="#1f4e79", lw=1.0, ls="--", label="|Tl| / min_k |T_k|")
ax.semilogx(w, hi, color="#1f4e79", lw=1.0, label="|Tu| / max_k |T_k|")
ax.semilogx(w, Fdb, color="k", lw=1.8, label=f"|F|, the {pre.structure.label} prefilter found")
for x in tracking.omega:
    ax.axvline(x, color="0.75", lw=0.7, zorder=0)
ax.set_xlim(w[0], w[-1])
ax.set_ylim(-45, 10)
ax.grid(True, which="both", color="0.93", lw=0.5)
ax.set_xlabel("Frequency (rad/s)")
ax.set_ylabel("Magnitude (dB)")
ax.set_title("Example 2: the prefilter's corridor (tracking band 0.1–15 rad/s, grey lines)")
ax.legend(loc="lower left", fontsize=8.5)
fig.tight_layout()
