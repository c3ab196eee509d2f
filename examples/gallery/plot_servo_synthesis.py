"""
Automatic loop shaping of a small servo
=======================================

The servo :math:`P(s) = k / (s (s + 2))` with an uncertain gain
:math:`k \\in [1, 4]` (nominal :math:`k = 1`) must meet robust stability
:math:`|L/(1+L)| \\le 1.3` at every design frequency and the sensitivity spec
:math:`|1/(1+L)| \\le 0.5` at 0.5 rad/s.  :func:`qftopt.synthesize` finds the
controller of a given structure (here one zero, one pole) with the least
high-frequency gain that meets both, and verifies it on the whole frequency
axis against the worst plant of the box (:doc:`/synthesis`,
:doc:`/verification`).
"""

import matplotlib

matplotlib.use("Agg")  # headless

import matplotlib.pyplot as plt

import qftopt as qft
from qftopt import plotting

plant = qft.UncertainPlant.from_expression("k/(s*(s+2))", {"k": (1, 4)}, nominal={"k": 1})
templates = qft.TemplateSet.from_plant(plant, [0.5, 2.0, 10.0], points=4)
specs = [qft.RobustStability(1.3), qft.Sensitivity(0.5, omega=[0.5])]

# %%
# Synthesis
# ---------

result = qft.synthesize(templates, specs, qft.ControllerStructure(1, 1))
print(result)
print("controller:", result.controller)
print(f"high-frequency gain: {result.hf_gain_db:.2f} dB")
print("verified:", result.verification.success, "| every plant stable:", result.verification.stable)

# %%
# The Nichols chart
# -----------------
# The bounds of both specs, the templates and the nominal loop
# :math:`L_0 = G P_0` of the synthesized controller, with the design
# frequencies marked on it: the loop clears every bound.

bounds = qft.compute_bounds(templates, specs)
ax = plotting.plot_nichols(templates, bounds, result.controller,
                           title=f"k/(s(s+2)), k in [1, 4]: synthesized {result.structure.label} controller")
plt.tight_layout()
