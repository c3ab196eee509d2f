"""
Disturbance rejection: sensitivity and input-disturbance specs
==============================================================

The servo

.. math:: P(s) = \\frac{k a}{s (s + a)}, \\qquad k \\in [1, 4],\\ a \\in [1, 4],

is disturbed at its output (a sensor offset, a load acting on the output)
and at its input (a load torque added to the actuator's).  With
:math:`S = 1/(1+L)` the closed-loop responses are

.. math:: y = S\\, d_o \\qquad \\text{and} \\qquad y = P S\\, d_i .

The specs bound both on the whole frequency axis with frequency-shaped
weights given as transfer functions, plus robust stability:

* :math:`|S(j\\omega)| \\le |W_s(j\\omega)|`, :math:`W_s(s) = 2 s/(s + 1)`
  (``qft.Sensitivity``): at low frequency :math:`|S| \\le 2\\omega`, at high
  frequency a 6 dB peak;
* :math:`|P S(j\\omega)| \\le |W_d(j\\omega)|`, :math:`W_d(s) = 0.5 s/(s + 2)`
  (``qft.InputDisturbance``): :math:`W_d(0) = 0`, so a *constant* input
  disturbance must be rejected completely;
* :math:`|L/(1+L)| \\le 1.3` (``qft.RobustStability``).

The plant's integrator rejects constant output disturbances by itself, but
not input disturbances: at DC :math:`P S \\to 1/G(0)`, so the controller needs
an integrator of its own.  And with two integrators in the loop, the
controller needs two zeros to bring the phase back above -180 degrees at
crossover.  The structure is therefore two zeros, two poles and one
integrator: ``ControllerStructure(2, 2, integrators=1)``.
"""

import matplotlib

matplotlib.use("Agg")  # headless

import control
import matplotlib.pyplot as plt
import numpy as np

import qftopt as qft
from qftopt import plotting

plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 4), "a": (1, 4)}, nominal={"k": 1, "a": 1})
omega = [0.1, 0.5, 1, 2, 5, 10, 50]
templates = qft.TemplateSet.from_plant(plant, omega, points=4)
Ws = control.tf([2, 0], [1, 1])
Wd = control.tf([0.5, 0], [1, 2])
specs = [qft.RobustStability(1.3), qft.Sensitivity(Ws), qft.InputDisturbance(Wd)]
for spec in specs:
    print(" -", spec.describe())

# %%
# Synthesis
# ---------

structure = qft.ControllerStructure(2, 2, integrators=1)
result = qft.synthesize(templates, specs, structure)
G = result.controller
print(result)
print("controller G(s):", G)
print(f"k_hf = {result.hf_gain:.4g} ({result.hf_gain_db:.2f} dB), crossover {result.crossover:.3g} rad/s")
v = result.verification
print("verification.success:", v.success, "| every closed loop stable:", v.stable)
print(v.message)
for row in v.specs:
    where = "omega -> 0" if row.at_omega == 0 else ("omega -> inf" if np.isinf(row.at_omega) else
                                                    f"{row.at_omega:.4g} rad/s")
    print(f"  {row.kind:17s} worst margin {row.worst_margin_db:+.4f} dB at {where}")
print("warnings:", result.warnings)

# %%
# The input-disturbance spec binds in the limit :math:`\omega \to 0`: there
# :math:`|P S| \approx \omega / K_i` with :math:`K_i = \lim_{s\to 0} s G(s)`, and
# :math:`|W_d| \approx 0.25\,\omega`, so the spec is a minimum integral gain
# :math:`K_i \ge 4` (the plant's DC gain :math:`k a / a \ge 1`).

Ki = float(np.real((control.tf([1, 0], [1]) * G)(1e-9)))
print(f"integral gain K_i = lim s G(s) = {Ki:.4g} (needed: 4)")

# %%
# The Nichols chart
# -----------------
# A band-less spec gives a bound at every design frequency.  At 0.1 to
# 1 rad/s the input-disturbance bounds are the highest (loop gain is what
# rejects the disturbance), around crossover the robust-stability contours
# take over.

bounds = qft.compute_bounds(templates, specs)
fig, ax = plt.subplots(figsize=(10, 7))
plotting.plot_nichols(templates, bounds, G, ax, title="Disturbance rejection: 2/2 controller with an integrator")
plt.tight_layout()

# %%
# The closed-loop disturbance responses against their weights
# ------------------------------------------------------------
# :math:`|S_k|` and :math:`|P_k S_k|` of every template plant on a dense
# grid, with the bounds :math:`|W_s|` and :math:`|W_d|`: both families stay
# below their weights on the whole axis (the verification checked hundreds
# of plants of the box on more than a thousand frequencies, and the limits).
# The input-disturbance response of the weakest plant (:math:`k = 1`) runs
# along its bound over the whole band below 1 rad/s.

w = np.logspace(-3, 3, 600)
Pw = np.asarray(templates.models.freqresp(w))
Sw = 1.0 / (1.0 + G(1j * w)[:, None] * Pw)
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5), sharex=True)
for axis, resp, weight, name in ((ax1, Sw, Ws, "|S_k| = |1/(1+L_k)|"), (ax2, Pw * Sw, Wd, "|P_k S_k|")):
    axis.semilogx(w, 20 * np.log10(np.abs(resp)), color="tab:blue", lw=0.6, alpha=0.5)
    axis.semilogx([], [], color="tab:blue", label=f"${name}$, {resp.shape[1]} plants")
    axis.semilogx(w, 20 * np.log10(np.abs(weight(1j * w))), "k--", lw=1.8, label="bound (weight)")
    axis.set_ylim(-80, 20)
    axis.grid(True, which="both", color="0.9")
    axis.set_xlabel("Frequency (rad/s)")
    axis.legend(fontsize=8, loc="upper right")
ax1.set_ylabel("Magnitude (dB)")
ax1.set_title("output disturbance: $|S|$ against $|W_s|$")
ax2.set_title("input disturbance: $|PS|$ against $|W_d|$")
plt.tight_layout()

# %%
# Time-domain check
# -----------------
# A unit step of input disturbance for every template plant (python-control,
# ``y = feedback(P, G) d``): the controller's integrator drives every
# output back to zero.

t = np.linspace(0.0, 10.0, 1001)
y_in = np.array([control.step_response(control.feedback(templates.models.tf(k), G), t).outputs
                 for k in range(len(templates.models))])
print(f"input-disturbance step: peak |y| {np.abs(y_in).max():.4f}, |y(10 s)| <= {np.abs(y_in[:, -1]).max():.2e}")
fig, ax = plt.subplots(figsize=(8, 4))
plotting.plot_step_family(t, y_in.T, ax=ax)
ax.set_ylabel("output y")
ax.get_legend().set_loc("upper right")
ax.set_title(f"Unit input-disturbance step, {len(y_in)} plants")
plt.tight_layout()

# %%
# Why the integrator is needed
# ----------------------------
# Replace the controller's integrator :math:`1/s` by a lag
# :math:`1/(s + 0.01)` (everything else unchanged) and verify again: the
# loop is unchanged above 1 rad/s, but below it :math:`|P S|` levels off at
# :math:`1/G(0)` while :math:`|W_d|` keeps falling, and :func:`qftopt.verify`
# reports the input-disturbance spec violated over the low band (the
# fraction is in log frequency over the verification grid) and as
# :math:`\omega \to 0`: a constant input disturbance leaves an offset.

num, den = np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float)
lag = control.tf(num, np.polymul(den[:-1], [1, 0.01]))     # den = s * (...): the factor s -> s + 0.01
print("controller with a lag:", lag)
check = qft.verify(templates, specs, lag)
print("with a lag instead of the integrator:", check.success)
print(check.message)
