"""
Case study: the flexible-joint robot, in brief
==============================================

Taghirad and Rahimi (ICEE 2005) designed a QFT controller for Spong's
single-link flexible-joint robot (link inertia :math:`I`, motor inertia
:math:`J`, spring :math:`k = 100`, gravity :math:`mgL \\sin q_1`), with
:math:`\\pm 10\\,\\%` uncertainty in :math:`I, J, m, L` and :math:`1/k`.  A
composite control law (a fast PD on the spring torque plus an
integral-manifold corrective term) makes the slow dynamics those of a rigid
robot; the QFT slow controller :math:`G(s)` and a prefilter :math:`F(s)`
close the loop on the link angle :math:`q_1`.

:mod:`qftopt.fjr` reproduces the study (:doc:`/fjr`): the robot, as the slow
controller sees it, is replaced by a family of *linear time-invariant
equivalents* (LTIE, one per acceptable output and parameter set), the
paper's specs are robust stability :math:`|T| \\le 1.2` and tracking between
two fourth-order tolerance models, and the closed loops are validated by
nonlinear simulation.  This script runs a quick version: the paper's design
and its verification, an automatic 2/2 design on the same templates, and the
:math:`\\sin(8t)` tracking of the paper's Table 1.  The full study is
``qftopt fjr``.
"""

import time

import matplotlib

matplotlib.use("Agg")  # headless

import matplotlib.pyplot as plt
import numpy as np

import qftopt as qft
from qftopt import fjr, plotting
from qftopt.fjr.front import effort_prefilter

t_start = time.perf_counter()

# %%
# The paper's problem
# -------------------
# :func:`qftopt.fjr.paper_problem` builds the LTIE templates (297 plants:
# 9 acceptable outputs times 33 parameter sets, each with a rational fit
# for the stability checks) at the paper's ten design frequencies, and the
# paper's specs.

templates, specs = fjr.paper_problem()
print("LTIE templates:", templates.values.shape[1], "plants at", templates.omega.tolist(), "rad/s")
for spec in specs:
    print(" -", spec.describe())

# %%
# The paper's hand design
# -----------------------
# :math:`G(s) = 2889567 (s + 69.3)(s + 36.63)/((s + 1861)(s + 577.2))` and the
# prefilters :math:`F_1` (steps), :math:`F_2 = 0.9803` and
# :math:`F_3 = 0.9965 \cdot 10^8/(s + 100)^4`.  Its cost of feedback is
# :math:`k_{hf} = 2.89 \cdot 10^6`, 129 dB.  :func:`qftopt.verify` checks it on
# the whole frequency axis for all 297 plants: robust stability holds and
# every closed loop is stable, but the tracking *spread* misses by 0.005 dB
# at 0.1 rad/s: the bound there is active, at the resolution of a hand
# design on a Nichols chart.

paper = fjr.paper_design()
G_paper = paper["G"]
print("paper's G(s):", G_paper)
print(f"k_hf = {G_paper.num[0][0][0]:.4g} ({20 * np.log10(G_paper.num[0][0][0]):.2f} dB)")
v_paper = qft.verify(templates, specs, G_paper)
print("verification.success:", v_paper.success, "| every closed loop stable:", v_paper.stable)
print(v_paper.message)
for row in v_paper.specs:
    print(f"  {row.kind:17s} worst margin {row.worst_margin_db:+.4f} dB at {row.at_omega:.4g} rad/s")

# %%
# An automatic 2/2 design
# -----------------------
# The same templates, specs and structure (two zeros, two poles), synthesized
# by :func:`qftopt.synthesize` with the least :math:`k_{hf}`, warm-started at
# the paper's :math:`G` (:doc:`/synthesis`).  Two complex zeros and an
# almost-integrator pole let it cross over at 25 rad/s instead of 494, for
# 60 dB less high-frequency gain.  It is verified on the 297 template plants
# (LTIE families are samples, not a parameter box; ``qftopt fjr`` verifies
# on a denser family of 833).

result = qft.synthesize(templates, specs, qft.ControllerStructure(2, 2), warm_start=G_paper)
G_auto = result.controller
print(result)
print("automatic G(s):", G_auto)
print(f"k_hf = {result.hf_gain:.4g} ({result.hf_gain_db:.2f} dB), "
      f"{20 * np.log10(G_paper.num[0][0][0]) - result.hf_gain_db:.1f} dB below the paper's; "
      f"crossover {result.crossover:.3g} rad/s")
print("verification.success:", result.verification.success, "|", result.verification.message)
print("warnings:", result.warnings)

# %%
# The Nichols chart
# -----------------
# The LTIE templates and the bounds at five of the ten design frequencies,
# with the nominal loops of both controllers.  Both clear the bounds drawn;
# at 1000 rad/s the automatic loop lies some 50 dB below the paper's: that is
# the saving in :math:`k_{hf}`.

shown = [0.1, 5, 20, 100, 1000]
bounds = qft.compute_bounds(templates, specs)
fig, ax = plt.subplots(figsize=(10, 7))
plotting.plot_nichols(templates, bounds, {"paper's G": G_paper, "automatic 2/2": G_auto}, ax, omega=shown,
                      title="Flexible-joint robot: LTIE templates, bounds and the two loops")
plt.tight_layout()

# %%
# Nonlinear simulation: sin(8t), the paper's Table 1
# --------------------------------------------------
# :func:`qftopt.fjr.simulate` integrates the nonlinear robot under the
# composite law (CVODES, nominal parameters, 5 s) and
# :meth:`~qftopt.fjr.FJRSimulation.metrics` gives the norms of Table 1:
# :math:`\|e\|_2`, :math:`\|e\|_\infty` of the error :math:`e = \sin 8t - q_1`
# and the peak torque :math:`\|u\|_\infty`.
#
# * The paper's :math:`G` with :math:`F_3` reproduces the paper's row.  With
#   the pure gain :math:`F_2` the reference derivative jumps at
#   :math:`t = 0`; the paper's error norms correspond to a start on the
#   integral manifold (``initial="manifold"``, the state an ideal impulsive
#   torque would create), and its :math:`\|u\|_\infty` depends on how the
#   first milliseconds were resolved (:doc:`/fjr`, section 5).
# * For the automatic loop, :func:`qftopt.fjr.front.effort_prefilter`
#   designs the prefilter with the least peak torque that reaches the
#   paper's accuracies :math:`\|e\|_\infty = 0.323` and :math:`0.041` (a
#   linear programme over a 12-pole basis with nonlinear corrections).

runs = {
    "paper G, F3": fjr.simulate(G_paper, paper["F3"], "sin8"),
    "paper G, F2 (manifold start)": fjr.simulate(G_paper, paper["F2"], "sin8", initial="manifold"),
}
for e_max in (0.323, 0.041):
    front = effort_prefilter(G_auto, e_max)
    print(f"effort prefilter for e_inf <= {e_max}: {front.success}, {len(front.poles)} poles")
    runs[f"automatic 2/2, least-torque F (e_inf <= {e_max})"] = fjr.simulate(G_auto, front.prefilter, "sin8")

print(f"{'design':48s} {'||e||_2':>9s} {'||e||_inf':>10s} {'||u||_inf':>11s}")
for name, table_row in (("paper's Table 1, QFT (F3)", fjr.TABLE1["QFT (F3)"]),
                        ("paper's Table 1, QFT (F2)", fjr.TABLE1["QFT (F2)"])):
    print(f"{name:48s} {table_row['e2']:9.4f} {table_row['e_inf']:10.4f} {table_row['u_inf']:11.3g}")
for name, sim in runs.items():
    m = sim.metrics()
    print(f"{name:48s} {m['e2']:9.4f} {m['e_inf']:10.4f} {m['u_inf']:11.3g}")

# %%
# The tracking errors and the torques.  The least-torque prefilters reach
# the paper's accuracies with far less torque than the paper's design: at
# :math:`\|e\|_\infty = 0.323` less than half of :math:`F_3`'s peak, at
# 0.041 two orders of magnitude below the :math:`F_2` run (whose peak is the
# corrective term's response to the reference jump at :math:`t = 0^+`).

fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 7.5))
times = {name: sim.t for name, sim in runs.items()}
plotting.plot_time_series(times, {name: sim.e for name, sim in runs.items()}, ax=ax1,
                          ylabel="error sin(8t) - q1 (rad)", title="sin(8t) tracking on the nonlinear robot")
plotting.plot_time_series(times, {name: sim.u for name, sim in runs.items()}, ax=ax2,
                          ylabel="|u| (N m)", logy=True, title="torque (log time: the peaks come in the first ms)")
ax1.get_legend().remove()
ax2.set_xscale("log")
ax2.set_xlim(1e-4, 5.0)
ax2.legend(fontsize=7, loc="lower left")
plt.tight_layout()

print(f"total run time {time.perf_counter() - t_start:.1f} s")
