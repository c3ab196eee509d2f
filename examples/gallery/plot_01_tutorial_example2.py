"""
Tutorial: from a problem file to a verified controller and prefilter
====================================================================

This tutorial walks through a complete two-degree-of-freedom QFT design with
qftopt, on Example 2 of the QFT Frequency Domain Control Design Toolbox
(Borghesani, Chait & Yaniv): the servo

.. math:: P(s) = \\frac{k a}{s (s + a)}, \\qquad k \\in [1, 10],\\ a \\in [1, 10],
          \\quad \\text{nominal } k = a = 1,

with

* robust stability :math:`|L/(1+L)| \\le 1.2` at every frequency (at least
  49 degrees of phase margin and 5.3 dB of gain margin for every plant), and
* tracking: for every plant the closed loop from reference to output must lie
  between the tolerance models

  .. math:: T_l(s) = \\frac{120}{s^3 + 17 s^2 + 82 s + 120}, \\qquad
            T_u(s) = \\frac{0.6584 (s + 30)}{s^2 + 4 s + 19.752}

  at 0.1, 0.5, 1 and 15 rad/s.

The steps are those of the classical QFT procedure: **templates** (the plant
uncertainty at each design frequency), **bounds** (the specs turned into
regions of the Nichols chart for the nominal loop), **loop shaping** (the
controller :math:`G`, here found automatically by :func:`qftopt.synthesize`),
**verification** (on the whole frequency axis, for the worst plant of the box)
and the **prefilter** :math:`F` (:func:`qftopt.synthesize_prefilter`).
"""

import matplotlib

matplotlib.use("Agg")  # headless

import control
import matplotlib.pyplot as plt
import numpy as np

import qftopt as qft
from qftopt import plotting


# %%
# 1. The problem file
# -------------------
# The whole problem lives in a TOML file (format: :doc:`/problem-files`): the
# plant expression and its parameter box, how the box is sampled for the
# templates (a 10 x 10 grid), the design frequencies, the specs and the
# structures of the controller (1 zero, 2 poles) and of the prefilter
# (2 poles).  This one ships with qftopt as the bundled example
# ``benchmark_ex2``: :func:`qftopt.examples.load` reads it by name
# (:func:`qftopt.examples.path` gives the file, to copy and edit; your own
# file goes to :func:`qftopt.load_problem`).  Both validate it: an unknown
# key or a wrong value raises a :class:`qftopt.ProblemFileError` naming the
# table and the key.

problem = qft.examples.load("benchmark_ex2")
print(problem)
for spec in problem.specs:
    print(" -", spec.describe())
print("controller structure:", problem.controller)
print("prefilter structure: ", problem.prefilter)

# %%
# 2. Templates
# ------------
# At each design frequency the responses :math:`P(j\omega)` of the 100 sampled
# plants, drawn as phase (deg) against magnitude (dB), form the *template*
# of that frequency; the nominal plant is the black-edged square.  At low
# frequency the template is nearly a vertical segment, 20 dB long
# (:math:`P \approx k/s`: only :math:`k` matters); around 1 rad/s the
# uncertain pole :math:`a` spreads it in phase;
# at high frequency :math:`P \approx k a / s^2` and the template is again
# a vertical line, 40 dB long (:math:`k a \in [1, 100]`).

templates = problem.templates
print("design frequencies (rad/s):", templates.omega.tolist())
print("plants per template:", templates.values.shape[1])

fig, ax = plt.subplots(figsize=(8, 6))
plotting.plot_templates(templates, ax)
ax.set_title("Example 2: plant templates")
plt.tight_layout()

# %%
# 3. Bounds
# ---------
# Every spec, at every design frequency, becomes a *bound* on the nominal
# loop :math:`L_0 = G P_0`: at each phase the set of magnitudes for which the
# spec holds for every plant of the template (:doc:`/bounds`).  Solid lines
# are lower bounds (the loop must pass above them), dashed lines upper bounds
# (below them); the robust-stability bounds are the closed contours around
# the critical point (-180 deg, 0 dB).  The tracking bounds are the
# *spread* part of the spec: they ask the loop to make the family's
# :math:`|T_k|` tight enough that a prefilter can then place it between the
# tolerances.

bounds = problem.compute_bounds()
print("bounds feasible:", bounds.feasible)

fig, ax = plt.subplots(figsize=(10, 6))  # room for the legend beside the chart
plotting.plot_bounds(bounds, ax)
ax.set_title("Example 2: combined QFT bounds")
plt.tight_layout()

# %%
# Each spec's own bounds (thick: robust stability, thin: tracking), at the
# tracking frequencies: at 0.1 to 1 rad/s the tracking bounds dominate (high
# loop gain is needed to shrink the spread of the closed loops); at 15 rad/s
# the tracking bound still sets the level away from -180 degrees and the
# stability contour near it.  At 100 rad/s (not drawn here: no tracking spec
# there) only robust stability applies.

fig, ax = plt.subplots(figsize=(12, 6))  # the per-spec legend is wider
plotting.plot_bounds(bounds, ax, per_spec=True, omega=[0.1, 0.5, 1, 15])
ax.set_title("Example 2: bounds per spec")
plt.tight_layout()

# %%
# 4. Loop shaping: the controller
# -------------------------------
# :func:`qftopt.synthesize` finds the controller of the given structure with
# the least *cost of feedback*, the high-frequency gain
# :math:`k_{hf} = \lim_{s \to \infty} s^r G(s)` (:math:`r` its relative degree):
# it amplifies sensor noise and drives the actuator.  The specs are imposed on
# every plant of the templates on a dense frequency grid, not only at the
# design frequencies (:doc:`/synthesis`), and the closed loop of every plant
# must be stable.

structure = qft.ControllerStructure(problem.controller.zeros, problem.controller.poles)
result = qft.synthesize(templates, problem.specs, structure)
G = result.controller
print(result)
print("controller G(s):", G)
print(f"k_hf = {result.hf_gain:.4g} ({result.hf_gain_db:.2f} dB), "
      f"nominal crossover {result.crossover:.3g} rad/s")
print("zeros:", np.round(G.zeros(), 3), " poles:", np.round(G.poles(), 3))

# %%
# 5. Verification
# ---------------
# A controller is returned as a success only after :func:`qftopt.verify` has
# checked it independently (:doc:`/verification`): every spec on its whole
# band (robust stability on the whole axis, including
# :math:`\omega \to 0` and :math:`\omega \to \infty`), against many more plants
# than the templates (dense edges and interior of the box plus a worst-case
# search between them), and the stability of every closed loop from the
# eigenvalues of its state-space realization.  A negative margin means the
# spec holds with room.  ``result.warnings`` lists what a verified design
# should be read with; here the gain interval over which every loop stays
# stable.

v = result.verification
print("verification.success:", v.success, "| every closed loop stable:", v.stable)
print(v.message)
for row in v.specs:
    print(f"  {row.kind:17s} worst margin {row.worst_margin_db:+.4f} dB at {row.at_omega:.4g} rad/s")
print("nominal margins:", v.nominal_margins)
print("warnings:", result.warnings)

# %%
# The worst margin of each spec over the plants, against frequency (the
# dots are the design frequencies, the crosses the worst points found): both
# curves stay below 0 dB.

fig, ax = plt.subplots(figsize=(8, 4))
result.plot(ax)
plt.tight_layout()

# %%
# 6. The Nichols chart
# --------------------
# The bounds, the templates and the nominal loop :math:`L_0 = G P_0` with the
# design frequencies marked in their colours: at each frequency the marker
# lies on the allowed side of that frequency's bounds (above the solid
# lines, outside the closed stability contours).  The grey lines are the
# closed-loop M-contours.

fig, ax = plt.subplots(figsize=(10, 7))
plotting.plot_nichols(templates, bounds, G, ax,
                      title=f"Example 2: nominal loop of the {result.structure.label} controller")
plt.tight_layout()

# %%
# 7. The prefilter
# ----------------
# The loop has made the spread of :math:`|T_k| = |L_k/(1+L_k)|` small enough;
# the prefilter :math:`F` now moves the whole family between the tolerances,
# :math:`|T_l| \le |F T_k| \le |T_u|` on the tracking band.  With the poles
# of :math:`F` fixed this is a linear programme in the coefficients of
# :math:`|F|^2`; the poles are searched, and the result is verified like the
# controller (:doc:`/prefilter`).

tracking = problem.tracking[0]
pre = qft.synthesize_prefilter(templates, G, tracking,
                               qft.PrefilterStructure(problem.prefilter.zeros, problem.prefilter.poles))
F = pre.prefilter
print(pre)
print("prefilter F(s):", F)
print("prefilter verified:", pre.verification.success,
      f"| worst tracking margin {pre.worst_margin_db:+.4f} dB")

# %%
# 8. Closed-loop Bode magnitudes
# ------------------------------
# Without the prefilter (left) the family :math:`|T_k|` is tight enough on
# the tracking band (grey) but sits at the wrong place: above :math:`|T_u|`
# from about 5 rad/s on, because the loop's bandwidth (needed to shrink the
# spread) is higher than the tolerances allow.  With the prefilter (right)
# every :math:`|F T_k|` lies between the tolerances on the band.  Above
# 15 rad/s the spec asks nothing, and the family may fall below
# :math:`|T_l|`.

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True)
plotting.plot_closed_loop_bode(templates, G, tracking, ax=ax1)
ax1.set_title("without prefilter: $|T_k|$")
plotting.plot_closed_loop_bode(templates, G, tracking, prefilter=F, ax=ax2)
ax2.set_title("with prefilter: $|F T_k|$")
plt.tight_layout()

# %%
# 9. Step responses
# -----------------
# A time-domain check with python-control: the unit step responses of
# :math:`F T_k` for every template plant (its rational model is
# ``templates.models.tf(k)``), against the step responses of the tolerance
# models.  Frequency-domain tolerances do not bound step responses exactly;
# here the family stays between the two tolerance responses except briefly
# around 1.2-1.8 s, where the upper model's own overshoot swings back below
# 1 while the family settles from a 5 % overshoot.

t = np.linspace(0.0, 4.0, 401)
steps = []
for k in range(len(templates.models)):
    L = G * templates.models.tf(k)
    steps.append(control.step_response(F * control.feedback(L, 1), t).outputs)
lower = control.step_response(tracking.lower, t).outputs
upper = control.step_response(tracking.upper, t).outputs
print(f"step responses: overshoot of the family at most "
      f"{100 * (np.max(steps) - 1):.1f} % (upper tolerance: {100 * (upper.max() - 1):.1f} %)")

fig, ax = plt.subplots(figsize=(8, 4.5))
plotting.plot_step_family(t, np.array(steps).T, lower=lower, upper=upper, ax=ax)
ax.set_title("Step responses of $F T_k$, 100 plants")
plt.tight_layout()
