"""
A plant with an uncertain time delay
====================================

A positioning servo with a transport delay,

.. math:: P(s) = \\frac{k a}{s (s + a)} e^{-\\tau s}, \\qquad
          k \\in [1, 4],\\ a \\in [2, 5],\\ \\tau \\in [0.05, 0.15]\\ \\text{s},

must keep :math:`|L/(1+L)| \\le 1.2` at every frequency (robust stability) and
reject output disturbances at low frequency: :math:`|S| = |1/(1+L)| \\le 0.15`
at 0.1 rad/s and :math:`\\le 0.4` at 0.3 rad/s.

A delay adds the phase :math:`-\\omega \\tau` without changing the magnitude,
so an *uncertain* delay widens the templates in phase in proportion to the
frequency: at 30 rad/s the 0.1 s of delay uncertainty alone spreads the
template over 172 degrees.  The loop must have crossed over well before the
templates get that wide, which caps the achievable bandwidth, and with it the
disturbance rejection.
"""

import matplotlib

matplotlib.use("Agg")  # headless

import control
import matplotlib.pyplot as plt
import numpy as np

import qftopt as qft
from qftopt import plotting

# %%
# The plant and its templates
# ---------------------------
# ``delay=(lo, hi)`` makes the delay an uncertain parameter named ``"delay"``
# (in seconds; the nominal is the midpoint unless ``nominal`` names it).  A
# fixed delay is a number, and ``delay="name"`` uses an existing parameter.
# The templates sample the three-dimensional box on a grid with 3 values of
# ``k`` and ``a`` and 5 of the delay: at high frequency each delay value gives
# one column of the template, and the columns lie
# :math:`\omega \Delta\tau` apart in phase.

plant = qft.UncertainPlant.from_expression(
    "k*a/(s*(s+a))", {"k": (1, 4), "a": (2, 5)}, nominal={"k": 1, "a": 2}, delay=(0.05, 0.15))
print("parameters:", plant.parameter_names, "nominal:", plant.nominal)

omega = [0.1, 0.3, 1, 3, 10, 30]
points = {"k": 3, "a": 3, "delay": 5}
templates = qft.TemplateSet.from_plant(plant, omega, points=points)
print("templates:", templates.values.shape[1], "plants at", templates.omega.tolist(), "rad/s")
phase = templates.phase_deg
print("phase spread of each template (deg):",
      np.round(phase.max(axis=1) - phase.min(axis=1), 1).tolist())

fig, ax = plt.subplots(figsize=(9, 6))
plotting.plot_templates(templates, ax)
ax.set_title(r"$k a\, e^{-\tau s}/(s(s+a))$: templates widen in phase with frequency")
plt.tight_layout()

# %%
# Synthesis
# ---------
# A lead compensator (one zero, one pole) is enough.  In the solve, the
# synthesis keeps the closed loops of the critical plants stable (Routh
# conditions on Padé approximants of the delays; any plant a solve
# destabilizes joins them), and the verification proves the stability of
# every closed loop from the eigenvalues of Padé models (the order chosen
# for the frequency range), cross-checked by a Nyquist count for the delayed
# plants nearest to instability (:doc:`/verification`).

specs = [qft.RobustStability(1.2), qft.Sensitivity([0.15, 0.4], omega=[0.1, 0.3])]
result = qft.synthesize(templates, specs, qft.ControllerStructure(1, 1))
G = result.controller
print(result)
print("controller G(s):", G)
print(f"k_hf = {result.hf_gain:.4g} ({result.hf_gain_db:.2f} dB), crossover {result.crossover:.3g} rad/s")
v = result.verification
print("verification.success:", v.success, "| every closed loop stable:", v.stable,
      "| Pade order of the delays:", v.pade_order)
print(v.message)
for row in v.specs:
    print(f"  {row.kind:17s} worst margin {row.worst_margin_db:+.4f} dB at {row.at_omega:.4g} rad/s")
print("warnings:", result.warnings)

# %%
# The Nichols chart
# -----------------
# The crossover sits near 0.7 rad/s, where the delay costs at most
# 6 degrees; at 3 rad/s it already costs up to 26 degrees, and the
# robust-stability bounds (the closed contours around -180 deg) of the
# wide high-frequency templates are the ones the loop has to pass.

bounds = qft.compute_bounds(templates, specs)
fig, ax = plt.subplots(figsize=(10, 7))
plotting.plot_nichols(templates, bounds, G, ax, title=f"Uncertain delay: {result.structure.label} lead controller")
plt.tight_layout()

# %%
# The worst margin of each spec over the plants, on the verification's dense
# grid: robust stability is active over a wide band around the crossover, the
# sensitivity spec at 0.3 rad/s (at 0.1 rad/s it has 0.8 dB to spare).

fig, ax = plt.subplots(figsize=(8, 4))
result.plot(ax)
plt.tight_layout()

# %%
# Step responses
# --------------
# Reference steps for every template plant, the delays replaced by 6th-order
# Padé approximants (``control.pade``): the delay shows as the dead time at
# the start, the plant uncertainty as the spread of rise times and overshoots.

t = np.linspace(0.0, 12.0, 601)
steps = []
for k in range(len(templates.models)):
    num, den = control.pade(float(templates.models.delay[k]), 6)
    L = G * templates.models.tf(k) * control.tf(num, den)
    steps.append(control.step_response(control.feedback(L, 1), t).outputs)
steps = np.array(steps)
print(f"peak of the step family {steps.max():.3f}, "
      f"output at t = 12 s between {steps[:, -1].min():.3f} and {steps[:, -1].max():.3f}")

fig, ax = plt.subplots(figsize=(8, 4))
plotting.plot_step_family(t, steps.T, ax=ax)
ax.set_title(rf"Step responses $T_k = L_k/(1+L_k)$, {len(steps)} plants (Padé delays)")
plt.tight_layout()

# %%
# More delay, same specs
# ----------------------
# With the delay interval stretched to [0.05, 0.3] s the delay's share of each
# template's phase spread grows 2.5-fold (the templates are 1.4 to 2.5 times as
# wide, from 0.1 to 30 rad/s) and no 1/1 controller meets the specs
# any more: the synthesis says which spec binds where.  (This is the answer
# of a local solver, not a certificate of infeasibility: a richer structure,
# or looser low-frequency specs, would be the designer's next step.)

longer = qft.UncertainPlant.from_expression(
    "k*a/(s*(s+a))", {"k": (1, 4), "a": (2, 5)}, nominal={"k": 1, "a": 2}, delay=(0.05, 0.3))
try:
    qft.synthesize(qft.TemplateSet.from_plant(longer, omega, points=points), specs, qft.ControllerStructure(1, 1))
except qft.SynthesisError as err:
    print("delay in [0.05, 0.3] s:", err.result.status.value, "-", err)
