"""Nonlinear validation of the paper's design (docs/fjr.md): qftopt.fjr.simulate, CVODES.

Top: step with F1 from rest, nominal robot and the 32 corners of the +-10 % box in I, J, m, L, eps
(rtol = atol = 1e-9, as the report's families), against the step responses of Tl and Tu; the
nominal torque.  Bottom: Table 1's sin(8t) runs (nominal robot, T = 5 s): F3 from rest and the pure
gain F2 started on the manifold, the error e = sin 8t - q1 and the torque |u|.
"""

import control
import matplotlib.pyplot as plt
import numpy as np

from qftopt import fjr

d = fjr.paper_design()
G = d["G"]
nominal = fjr.FJRParameters()
fig, axes = plt.subplots(2, 2, figsize=(10.0, 7.0))

# step family with F1
ax, ax_dev = axes[0, 0], axes[0, 1]
t = np.linspace(0, 3, 601)
s0 = fjr.simulate(G, d["F1"], "step", t_final=3.0)
for i, p in enumerate(nominal.box_corners(0.1)):
    s = fjr.simulate(G, d["F1"], "step", params=p, t_final=3.0, rtol=1e-9, atol=1e-9)
    ax.plot(s.t, s.q1, color="tab:blue", lw=0.6, alpha=0.6, label="32 corners of the box" if i == 0 else None)
    ax_dev.plot(s.t, s.q1 - np.interp(s.t, s0.t, s0.q1), color="tab:blue", lw=0.6, alpha=0.6)
ax.plot(s0.t, s0.q1, color="k", lw=1.0, label="nominal robot")
for T, ls, name in ((fjr.tolerance_lower(), "--", "Tl step"), (fjr.tolerance_upper(), ":", "Tu step")):
    y = control.step_response(T, t).outputs
    ax.plot(t, y, color="tab:red", ls=ls, lw=1.4, label=name)
    ax_dev.plot(t, y - np.interp(t, s0.t, s0.q1), color="tab:red", ls=ls, lw=1.4)
ax.set_xlim(0, 1.2)
ax.set_xlabel("t (s)")
ax.set_ylabel("link angle q1 (rad)")
ax.set_title(f"step, F1, from rest (nominal: rise {s0.step_info().rise_time:.3f} s, "
             f"peak torque {s0.metrics()['u_inf']:.3g} N m)", fontsize=9.5)
ax.legend(fontsize=8, loc="lower right")
ax_dev.set_xlim(0, 1.2)
ax_dev.set_ylim(-0.012, 0.012)
ax_dev.axhline(0, color="k", lw=1.0)
ax_dev.set_xlabel("t (s)")
ax_dev.set_ylabel("q1 − q1 of the nominal (rad)")
ax_dev.set_title("the same, minus the nominal response (zoom)", fontsize=9.5)

# Table 1: sin(8t)
runs = {"F3, from rest": fjr.simulate(G, d["F3"], "sin8"),
        "F2 = 0.9803, manifold start": fjr.simulate(G, d["F2"], "sin8", initial="manifold")}
colors = {"F3, from rest": "tab:green", "F2 = 0.9803, manifold start": "tab:purple"}
for name, s in runs.items():
    m = s.metrics()
    lab = f"{name}: {m['e2']:.4g} / {m['e_inf']:.4g} / {m['u_inf']:.3g}"
    axes[1, 0].plot(s.t, s.e, color=colors[name], lw=1.0, label=lab)
    pos = s.t > 0
    axes[1, 1].loglog(s.t[pos], np.abs(s.u[pos]), color=colors[name], lw=1.0, label=name)
ax = axes[1, 0]
ax.set_xlim(0, 2)
ax.set_xlabel("t (s)")
ax.set_ylabel("e = sin 8t − q1 (rad)")
ax.set_title("sin(8t), nominal robot (Table 1 runs: ‖e‖₂ / ‖e‖∞ / ‖u‖∞)", fontsize=9.5)
ax.set_ylim(-0.36, 0.5)
ax.legend(fontsize=7.8, loc="upper right", ncol=1)
ax = axes[1, 1]
ax.set_xlabel("t (s), log scale")
ax.set_ylabel("|u| (N m)")
ax.set_title("sin(8t): torque; the peaks are in the first ms", fontsize=10)
ax.grid(True, which="major", color="0.9", lw=0.5)
ax.legend(fontsize=8, loc="upper right")
fig.tight_layout()
