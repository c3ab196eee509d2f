"""
An open-loop unstable plant
===========================

The plant

.. math:: P(s) = \\frac{k}{s (s - a)}, \\qquad k \\in [1, 3],\\ a \\in [0.5, 1],

has an integrator and an *unstable* pole at :math:`s = a` for every
parameter value.  The specs are robust stability :math:`|L/(1+L)| \\le 1.3`
and output-disturbance rejection :math:`|1/(1+L)| \\le 0.2` at 0.1 rad/s.

QFT handles open-loop unstable plants exactly as stable ones: the bounds
are the same quadratic inequalities, and the loop must shape the nominal
:math:`L_0` to clear them.  What changes is *which side* of the critical
point the loop must pass: by the Nyquist criterion, with one unstable
open-loop pole the loop must encircle :math:`-1` once counterclockwise,
which on the Nichols chart means crossing the -180 degree line **above**
0 dB on the way in (a minimum loop gain) before rolling off below it.  The
designed controller is therefore stable only for a finite *interval* of gain
factors, and qftopt's verification proves stability of every closed loop
from its poles: frequency-domain margins alone cannot.
"""

import matplotlib

matplotlib.use("Agg")  # headless

import control
import matplotlib.pyplot as plt
import numpy as np

import qftopt as qft
from qftopt import plotting

plant = qft.UncertainPlant.from_expression("k/(s*(s-a))", {"k": (1, 3), "a": (0.5, 1)}, nominal={"k": 1, "a": 1})
omega = [0.1, 0.5, 1, 2, 5, 10, 50]
templates = qft.TemplateSet.from_plant(plant, omega, points=4)
specs = [qft.RobustStability(1.3), qft.Sensitivity(0.2, omega=[0.1])]
print("open-loop poles of the nominal plant:", templates.models.tf(templates.nominal_index).poles())

# %%
# Synthesis
# ---------
# A controller with one zero and two poles (strictly proper: it rolls off).
# The synthesis starts only from gains that stabilize every checked plant,
# keeps the Routh conditions of their closed loops in the solve, and adds
# any plant whose loop a solve destabilizes (:doc:`/synthesis`).

result = qft.synthesize(templates, specs, qft.ControllerStructure(1, 2))
G = result.controller
print(result)
print("controller G(s):", G)
print(f"k_hf = {result.hf_gain:.4g} ({result.hf_gain_db:.2f} dB), crossover {result.crossover:.3g} rad/s")
v = result.verification
print("verification.success:", v.success, "| every closed loop stable:", v.stable)
print(v.message)
print(f"largest closed-loop pole real part over the {v.n_plants} verified plants: "
      f"{np.nanmax(v.max_real_pole):.4g}")
print("warnings:")
for w in result.warnings:
    print("  -", w)

# %%
# The stabilizing gain interval
# -----------------------------
# The last warning is the interval of gain factors :math:`c` for which
# :math:`c\,G` still stabilizes every template plant
# (:func:`qftopt.synthesis.diagnostics.stable_gain_interval`).  Unlike a
# stable plant's ``[0, hi]``, it has a positive lower end: too little gain
# and the unstable pole wins.

from qftopt.synthesis.diagnostics import stable_gain_interval

lo, hi = stable_gain_interval(templates, G)
print(f"c G stabilizes every template plant for c in [{lo:.3f}, {hi:.3f}] "
      f"({20 * np.log10(lo):+.1f} dB, {20 * np.log10(hi):+.1f} dB)")

# %%
# The Nichols chart
# -----------------
# The nominal loop enters from the left near -270 degrees (integrator plus
# unstable pole), crosses -180 degrees above 0 dB, passes to the right of the
# robust-stability contours and crosses -180 degrees again, below 0 dB, as it
# rolls off.  The loop of :math:`0.15\,G` (below the lower gain limit) crosses
# -180 degrees below 0 dB on the way in: the nominal closed loop is
# unstable, although the loop stays far from the critical point.

bounds = qft.compute_bounds(templates, specs)
fig, ax = plt.subplots(figsize=(10, 7))
plotting.plot_nichols(templates, bounds, {"G (designed)": G, "0.15 G (unstable)": 0.15 * G}, ax,
                      phase_range=(-360, -45), mag_range=(-60, 60),
                      title=r"$k/(s(s-a))$: loops of $G$ and $0.15\,G$")
plt.tight_layout()

# %%
# Closed-loop poles
# -----------------
# The closed-loop poles of every template plant with :math:`G` (python-control;
# the verification used its own state-space realization of each loop), and
# the open-loop poles at 0 and :math:`a` they came from.  The real pole near
# -0.08 rad/s sits next to the controller zero at
# :math:`-318.5/3972 \approx -0.08`: an almost cancelled slow mode, visible
# below as the small slow tail of the disturbance response.

fig, (ax, zoom) = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw={"width_ratios": [2, 1]})
n_unstable_low = 0
for k in range(len(templates.models)):
    P = templates.models.tf(k)
    cl = control.feedback(G * P, 1).poles()
    op = P.poles()
    for a_ in (ax, zoom):
        a_.plot(op.real, op.imag, "o", mfc="none", color="k", ms=7, label="open-loop poles" if k == 0 else None)
        a_.plot(cl.real, cl.imag, "x", color="tab:blue", ms=6, label="closed loop with $G$" if k == 0 else None)
    n_unstable_low += bool(np.max(control.feedback(0.15 * G * P, 1).poles().real) > 0)
print(f"with 0.15 G, {n_unstable_low} of {len(templates.models)} template closed loops are unstable")
ax.set_xlim(-30, 3)
ax.set_title("Closed-loop poles, 16 template plants (left of -30 not shown)")
ax.legend(fontsize=8, loc="upper left")
zoom.set_xlim(-0.3, 1.2)
zoom.set_ylim(-0.5, 0.5)
zoom.set_title("near the origin")
for a_ in (ax, zoom):
    a_.axvline(0.0, color="0.5", lw=0.8)
    a_.set_xlabel("Re(s)")
    a_.grid(True, color="0.9")
ax.set_ylabel("Im(s)")
plt.tight_layout()

# %%
# An output-disturbance step
# --------------------------
# The response :math:`y = S d` to a unit output-disturbance step for every
# template plant (the plant's integrator gives :math:`S(0) = 0`).  It falls
# within about 0.3 s, then undershoots to about -0.3: with an unstable
# open-loop pole the sensitivity must exceed 1 over some band (the Bode
# sensitivity integral is positive), and the loop overreacts there.  The
# undershoot decays slowly (:math:`|y| \approx 0.14` at 8 s) through the almost
# cancelled mode near -0.08 rad/s: a slow closed-loop pole that the design
# warnings flag.

t = np.linspace(0.0, 8.0, 801)
ys = np.array([control.step_response(control.feedback(1, G * templates.models.tf(k)), t).outputs
               for k in range(len(templates.models))])
print(f"output-disturbance step: peak |y| {np.abs(ys).max():.2f}, |y(8 s)| <= {np.abs(ys[:, -1]).max():.3f}")
fig, ax = plt.subplots(figsize=(8, 4))
plotting.plot_step_family(t, ys.T, ax=ax)
ax.set_ylabel("output y")
ax.set_title("Unit output-disturbance step, 16 plants")
plt.tight_layout()
