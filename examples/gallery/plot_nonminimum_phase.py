"""
A non-minimum-phase plant: the bandwidth limit of a right-half-plane zero
=========================================================================

The plant

.. math:: P(s) = \\frac{k (1 - s/z)}{s (s + a)}, \\qquad
          k \\in [1, 2],\\ a \\in [1, 2],\\ z \\in [4, 8],

has an uncertain *right-half-plane* zero at :math:`s = z`.  Specs: robust
stability :math:`|L/(1+L)| \\le 1.3` at every frequency and output-disturbance
rejection :math:`|S| = |1/(1+L)| \\le 0.2` at 0.1 rad/s.

A right-half-plane zero adds phase lag :math:`-\\arctan(\\omega/z)` that no
controller can remove (cancelling it would make the loop internally
unstable), and it fixes :math:`T(z) = 0`, :math:`S(z) = 1` for every
controller.  Feedback therefore cannot act much beyond :math:`\\omega \\approx
z/2`: a higher crossover makes the sensitivity peak grow without bound.
Low-frequency disturbance rejection, which needs loop gain and hence
bandwidth, is limited by the *slowest* zero of the family.
"""

import matplotlib

matplotlib.use("Agg")  # headless

import control
import matplotlib.pyplot as plt
import numpy as np

import qftopt as qft
from qftopt import plotting

params = {"k": (1, 2), "a": (1, 2), "z": (4, 8)}
plant = qft.UncertainPlant.from_expression("k*(1-s/z)/(s*(s+a))", params, nominal={"k": 1, "a": 1, "z": 4})
omega = [0.1, 0.3, 1, 3, 10, 30]
templates = qft.TemplateSet.from_plant(plant, omega, points=3)
specs = [qft.RobustStability(1.3), qft.Sensitivity(0.2, omega=[0.1])]

# %%
# Templates
# ---------
# Around :math:`\omega \approx z` the uncertain zero spreads the templates
# in phase (and, unlike a minimum-phase zero, it adds lag while the
# magnitude rises); at high frequency each plant tends to
# :math:`-k/(z s)`, at -270 degrees: 90 degrees more lag than a
# minimum-phase :math:`k/(s(s+a))`.

fig, ax = plt.subplots(figsize=(8, 6))
plotting.plot_templates(templates, ax)
ax.set_title(r"$k(1-s/z)/(s(s+a))$: templates")
plt.tight_layout()

# %%
# Synthesis
# ---------

result = qft.synthesize(templates, specs, qft.ControllerStructure(1, 2))
G = result.controller
print(result)
print("controller G(s):", G)
print(f"k_hf = {result.hf_gain:.4g} ({result.hf_gain_db:.2f} dB), nominal crossover {result.crossover:.3g} rad/s")
v = result.verification
print("verification.success:", v.success, "| every closed loop stable:", v.stable)
print(v.message)
print("warnings:", result.warnings)

# %%
# How far the loop reaches
# ------------------------
# The crossover of every template plant's loop (where :math:`|L_k|` falls
# to 1), against the slowest zero of the family.  The nominal loop must
# cross over high enough for :math:`|S(j0.1)| \le 0.2`, and the plant gain
# may be twice the nominal, so the fastest loop crosses over almost an
# octave higher, a little below :math:`z_{min}/2`.  Above it, where the zero's lag
# adds to the roll-off, the robust-stability spec binds: the Nichols chart
# shows the nominal loop grazing the stability contours at 3 to 10 rad/s.

w = np.logspace(-2, 2, 2001)
L = np.asarray(templates.models.freqresp(w)) * G(1j * w)[:, None]
above = np.abs(L) >= 1.0
crossovers = np.array([w[np.flatnonzero(above[:, k])[-1]] for k in range(L.shape[1])])
print(f"template loops cross over between {crossovers.min():.3g} and {crossovers.max():.3g} rad/s; "
      f"slowest right-half-plane zero z_min = {params['z'][0]} rad/s, z_min/2 = {params['z'][0] / 2:g} rad/s")
print("worst margins:", {row.kind: f"{row.worst_margin_db:+.4f} dB at {row.at_omega:.3g} rad/s" for row in v.specs})

bounds = qft.compute_bounds(templates, specs)
fig, ax = plt.subplots(figsize=(10, 7))
plotting.plot_nichols(templates, bounds, G, ax,
                      title=f"Right-half-plane zero: {result.structure.label} controller, crossover "
                            f"{result.crossover:.2f} rad/s")
plt.tight_layout()

# %%
# The inverse response
# --------------------
# The time-domain signature of a right-half-plane zero: every step response
# first moves the *wrong way*.  The faster the loop, the deeper this
# undershoot, another face of the same limit.

t = np.linspace(0.0, 10.0, 501)
steps = np.array([control.step_response(control.feedback(G * templates.models.tf(k), 1), t).outputs
                  for k in range(len(templates.models))])
print(f"step responses: undershoot down to {steps.min():.3f}, overshoot up to {steps.max():.3f}")
fig, ax = plt.subplots(figsize=(8, 4))
plotting.plot_step_family(t, steps.T, ax=ax)
ax.axhline(0.0, color="0.4", lw=0.8)
ax.set_title(f"Reference steps, {len(steps)} plants: the initial undershoot of a RHP zero")
plt.tight_layout()

# %%
# A slower zero, the same specs
# -----------------------------
# With the zero in :math:`[1, 2]` rad/s the loop would have to cross over
# near 0.5 rad/s, too slow for :math:`|S(j0.1)| \le 0.2` with robust
# stability: the synthesis reports the conflict, naming the binding specs
# and frequencies.  (A local solver's verdict on this structure, not a
# proof; here the conflict is the classical one.)

slower = qft.UncertainPlant.from_expression("k*(1-s/z)/(s*(s+a))", {**params, "z": (1, 2)},
                                            nominal={"k": 1, "a": 1, "z": 1})
try:
    qft.synthesize(qft.TemplateSet.from_plant(slower, omega, points=3), specs, qft.ControllerStructure(1, 2))
except qft.SynthesisError as err:
    print("z in [1, 2]:", err.result.status.value, "-", err)
