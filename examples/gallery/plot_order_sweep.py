"""
Controller order against the cost of feedback: an order sweep
=============================================================

How much does one more zero-pole pair buy?  :func:`qftopt.order_sweep`
synthesizes and verifies the least-:math:`k_{hf}` controller of every
structure in a list and returns the trade-off between controller order and
the *cost of feedback*, the high-frequency gain
:math:`k_{hf} = \\lim_{s\\to\\infty} s^r G(s)` (:doc:`/sweep`).

The problem is QFT Toolbox Example 2 (``qft.examples.load("benchmark_ex2")``: the
servo :math:`k a/(s(s+a))`, :math:`k, a \\in [1, 10]`, robust stability and
tracking).  :math:`k_{hf}` is a gain of :math:`G \\approx k_{hf}/s^r` at high
frequency, so values are comparable only between structures of the same
relative degree :math:`r`: the sweep runs each relative degree as a *chain*
(1/1, 2/2 and 0/1, 1/2, 2/3). Each structure gets its own cold synthesis;
when that does not beat the previous structure of its chain, the previous
verified controller, padded with a cancelling zero-pole pair, is the warm
start, so :math:`k_{hf}` never rises along a chain.
"""

import concurrent.futures as cf

import matplotlib

matplotlib.use("Agg")  # headless

import matplotlib.pyplot as plt
from matplotlib.ticker import FormatStrFormatter

import qftopt as qft
from qftopt import plotting


problem = qft.examples.load("benchmark_ex2")
templates = problem.templates

# %%
# The sweep
# ---------
# Five structures on two worker processes (the two chains run in parallel).
# ``limit_poles=6`` adds, per relative degree, the *asymptote*: a verified
# convex design with 6 fixed poles started from the best point of that
# relative degree (:func:`qftopt.hf_gain_limit`), an estimate of what a
# much higher order could still gain.  A structure is ``infeasible`` only
# with a proof (a spec pair impossible at one frequency, a limit, a plant no
# controller of the structure stabilizes); a search that finds nothing is
# ``not_found``, with its least violation as evidence (:doc:`/sweep`).

orders = "0/1,1/1,1/2,2/2,2/3"
with cf.ProcessPoolExecutor(max_workers=2) as pool:
    sweep = qft.order_sweep(templates, problem.specs, orders, executor=pool, limit_poles=6)
print(sweep)
print(sweep.to_markdown())

# %%
# Each point is a verified design: its controller is at hand.

best = sweep.point(2, 3)
print(f"2/3: k_hf = {best.hf_gain_db:.2f} dB, crossover {best.crossover:.3g} rad/s, "
      f"worst margin {best.worst_margin_db:+.4f} dB")
print("G(s) =", best.tf())
print("0/1:", sweep.point(0, 1).status, "-", sweep.point(0, 1).message)

# %%
# The Pareto chart
# ----------------
# Left: :math:`k_{hf}` against the number of controller poles, one line per
# relative degree, with the 6-pole asymptotes dashed and failed structures
# as crosses below; right: the crossover frequencies.  For relative degree 0
# (biproper controllers), going from 1/1 to 2/2 saves 8 dB (62.3 to 54.3 dB);
# for relative degree 1, 2/3 saves about 19.5 dB over 1/2 (128.9 to 109.4 dB).
# The dashed asymptotes show what a much higher order could still buy.  (A
# 3/3 asked for on this problem comes back as the 2/3 it is: its third zero
# parks on the root range's bound, :doc:`/synthesis`.)  The crossover
# hardly moves: the specs fix the bandwidth, and more order buys a cheaper
# way of reaching it.

axes = sweep.plot()
axes[0].set_title("Example 2: cost of feedback against controller order")
axes[1].set_title("nominal crossover")
# cosmetics: plain numbers on the crossover's narrow log axis (matplotlib's
# default writes 5 x 10^0), and room for the labels of the last column
for axis in (axes[1].yaxis.set_major_formatter, axes[1].yaxis.set_minor_formatter):
    axis(FormatStrFormatter("%g"))
for ax in axes:
    ax.margins(x=0.1)
plt.tight_layout()

# %%
# The chosen design on the Nichols chart
# --------------------------------------
# The 2/2 controller: the last structure that buys a substantial saving.

G = sweep.point(2, 2).tf()
fig, ax = plt.subplots(figsize=(10, 7))
plotting.plot_nichols(templates, problem.compute_bounds(), G, ax,
                      title=f"Example 2: the 2/2 design of the sweep, k_hf = {sweep.point(2, 2).hf_gain_db:.1f} dB")
plt.tight_layout()

# %%
# A sweep point carries the controller and its verdict.  For the full
# :class:`~qftopt.SynthesisResult` of a chosen structure (its verification
# rows and design warnings), synthesize it again, warm-started from the
# sweep's controller: the result is never worse than the warm start.

result = qft.synthesize(templates, problem.specs, qft.ControllerStructure(2, 2), warm_start=G)
print(result)
print("controller G(s):", result.controller)
print(f"k_hf = {result.hf_gain_db:.2f} dB | verification.success: {result.verification.success}")
print("warnings:", result.warnings)
