"""What the slow controller sees (docs/fjr.md): q/u0 of the robot linearized about q = 0 and closed
by the composite law, with the derived signs and with the signs printed in the paper
(qftopt.fjr.composite_slow_plant, nominal parameters, g = 0)."""

import matplotlib.pyplot as plt
import numpy as np

from qftopt import fjr
from qftopt.templates import tf_phase_deg

w = np.logspace(-1, 3, 800)
p = fjr.FJRParameters(g=0.0)     # g = 0: the linearization is exact (the paper's sign check)
cases = {"derived signs: 1/(2 s²), the rigid robot": ("derived", "k", "-"),
         "signs as printed: (s² − 100 s + 100)/(2 s² (s² + 100 s + 300))": ("printed", "tab:red", "--")}
fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(8.0, 5.4), sharex=True)
for label, (conv, c, ls) in cases.items():
    P = fjr.composite_slow_plant(p, convention=conv)
    h, ph = tf_phase_deg(P, w)
    ph = ph - 360 * np.round((ph[0] + 180) / 360)      # both start at -180 deg (1/s^2 at DC)
    ax_m.semilogx(w, 20 * np.log10(np.abs(h)), color=c, ls=ls, lw=1.5, label=label)
    ax_p.semilogx(w, ph, color=c, ls=ls, lw=1.5)
ax_m.set_ylabel("|q/u0| (dB)")
ax_m.legend(fontsize=8.5)
ax_m.set_title("q/u0 with the composite law (nominal robot, g = 0): the two sign conventions", fontsize=10)
ax_p.set_ylabel("phase (deg)")
ax_p.set_xlabel("Frequency (rad/s)")
for ax in (ax_m, ax_p):
    ax.grid(True, which="both", color="0.92", lw=0.5)
fig.tight_layout()
