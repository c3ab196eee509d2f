"""Trap catalogue: controllers that meet every spec at every design frequency and fail elsewhere.

Each :class:`Trap` is a small QFT problem (plant expression, parameter box,
design frequencies, specs, a controller structure) plus a controller that meets
every spec at every design frequency for the design plant grid
(``points`` per parameter axis) and violates a spec somewhere else: above
the band, at DC, between grid plants, at a lightly damped resonance, through
a delay at high frequency, or in the limits of the hand-written problems of
issue 8.

Every trap carries the same plant twice: as a qftopt expression (for
``qft.UncertainPlant.from_expression`` and the problem file) and as numerator /
denominator coefficient functions for the independent brute-force checker of
:mod:`brute_check`.  ``tests/test_traps.py`` checks that the two agree.

The recorded violations (``Trap.violations``) were obtained with

    brute_check(trap.brute_plant(), trap.brute_specs(), trap.controller)

(defaults: log grid 1e-5..1e6 rad/s at 300 points a decade plus omega = 0, the
limit omega -> inf, every plant of the set at the frequencies of its lightly
damped closed-loop poles, a linear grid where a delay turns the phase fast; an
interior grid of ``default_points(n)`` points per uncertain axis plus every
edge of the box with 50 points; a local zoom over (log omega, parameters)), and
the design-frequency check with

    brute_check(..., omega=trap.design_omega, params=trap.design_grid(), stability=False)

(the spec applies at its listed design frequencies only).  The slow test
``test_catalogue_matches_brute_force`` recomputes every number.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from brute_check import BrutePlant, BruteResult, BruteSpec, brute_check

__all__ = ["SpecDef", "Violation", "Trap", "TRAPS", "trap"]


@dataclass(frozen=True)
class SpecDef:
    """A closed-loop spec: ``kind``, linear ``bound`` and the design frequencies it is imposed at.

    ``frequencies=None``: every design frequency, and (for verification) the
    whole axis (0, inf).  Otherwise the band is ``[min, max]`` of the list.
    """

    kind: str
    bound: float
    frequencies: tuple[float, ...] | None = None

    @property
    def band(self) -> tuple[float, float] | None:
        return None if self.frequencies is None else (min(self.frequencies), max(self.frequencies))

    def qft(self):
        import qftopt as qft

        cls = {"robust_stability": qft.RobustStability, "sensitivity": qft.Sensitivity,
               "input_disturbance": qft.InputDisturbance, "control_effort": qft.ControlEffort}[self.kind]
        return cls(self.bound, omega=None if self.frequencies is None else list(self.frequencies))

    def brute(self) -> BruteSpec:
        return BruteSpec(self.kind, self.bound, self.band)


@dataclass(frozen=True)
class Violation:
    """Where the brute force finds the trap's controller violating spec ``spec`` (an index).

    ``omega``: rad/s (0.0 for omega = 0, inf for the limit omega -> inf);
    ``margin_db``: the brute-force worst margin (dB, positive = violated);
    ``tol_db``: the verification must report a margin >= ``margin_db - tol_db``.
    """

    spec: int
    kind: str
    margin_db: float
    omega: float
    params: dict
    tol_db: float = 0.05


@dataclass(frozen=True)
class Trap:
    name: str
    title: str
    expression: str
    parameters: dict
    nominal: dict
    num: Callable[..., list]
    den: Callable[..., list]
    design_omega: tuple[float, ...]
    specs: tuple[SpecDef, ...]
    controller: tuple[tuple[float, ...], tuple[float, ...]]
    structure: tuple[int, int, int]          # zeros, poles, integrators (for synthesize and the problem file)
    violations: tuple[Violation, ...]
    points: int = 5                          # design plant grid: points per uncertain axis
    delay: str | None = None                 # name of the parameter that is a pure delay
    feasible: bool | None = None             # is the problem itself feasible (None: not known)
    infeasible_limit: str | None = None      # "0" or "inf": the limit that makes it impossible
    stable: bool = True                      # brute force: every closed loop of the box is stable
    spec_margins_db: tuple[float, ...] = ()  # brute force: the worst margin of every spec (recorded)
    design_margins_db: tuple[float, ...] = ()  # brute force: worst margin of every spec at its design frequencies
    witness: tuple | None = None             # a controller (num, den) that passes the brute force (feasible)
    note: str = ""
    brute_kwargs: dict = field(default_factory=dict)

    # -- qftopt side -------------------------------------------------------------------
    def plant(self):
        import qftopt as qft

        return qft.UncertainPlant.from_expression(self.expression, self.parameters, nominal=self.nominal,
                                                  delay=self.delay)

    def qft_specs(self) -> list:
        return [s.qft() for s in self.specs]

    def controller_tf(self):
        import control

        return control.tf(list(self.controller[0]), list(self.controller[1]))

    def templates(self):
        import qftopt as qft

        return qft.TemplateSet.from_plant(self.plant(), list(self.design_omega), points=self.points)

    def controller_structure(self):
        import qftopt as qft

        z, p, i = self.structure
        return qft.ControllerStructure(z, p, integrators=i)

    def toml(self) -> str:
        """The problem file (see the module docstring of ``qftopt/io.py``)."""
        def num(x: float) -> str:
            return repr(float(x))

        params = ", ".join(f"{k} = [{num(lo)}, {num(hi)}]" for k, (lo, hi) in self.parameters.items())
        nominal = ", ".join(f"{k} = {num(v)}" for k, v in self.nominal.items())
        lines = ["[plant]", f'expression = "{self.expression}"', f"parameters = {{ {params} }}",
                 f"nominal = {{ {nominal} }}"]
        if self.delay is not None:
            lines.append(f'delay = "{self.delay}"')
        lines += [f'sampling = {{ method = "grid", points = {self.points} }}', "", "[design]",
                  "frequencies = [" + ", ".join(num(w) for w in self.design_omega) + "]", ""]
        for s in self.specs:
            lines += ["[[specs]]", f'kind = "{s.kind}"', f"bound = {num(s.bound)}"]
            if s.frequencies is not None:
                lines.append("frequencies = [" + ", ".join(num(w) for w in s.frequencies) + "]")
            lines.append("")
        z, p, i = self.structure
        lines += ["[controller]", f"zeros = {z}", f"poles = {p}", f"integrators = {i}", ""]
        return "\n".join(lines)

    def cli_coefficients(self) -> tuple[str, str]:
        return (" ".join(repr(float(c)) for c in self.controller[0]),
                " ".join(repr(float(c)) for c in self.controller[1]))

    # -- brute-force side ----------------------------------------------------------------
    def brute_plant(self) -> BrutePlant:
        return BrutePlant(self.num, self.den, self.parameters, delay=self.delay)

    def brute_specs(self) -> list[BruteSpec]:
        return [s.brute() for s in self.specs]

    def design_grid(self) -> dict[str, np.ndarray]:
        """The design plant grid: ``points`` per uncertain axis (linspace), fixed parameters once."""
        axes = [np.linspace(lo, hi, self.points) if hi > lo else np.array([lo])
                for lo, hi in self.parameters.values()]
        g = np.array(list(itertools.product(*axes)), dtype=float)
        return {k: g[:, i] for i, k in enumerate(self.parameters)}

    def brute(self, controller=None, **kw) -> BruteResult:
        """The full brute-force check of ``controller`` (default: the trap's)."""
        opts = dict(self.brute_kwargs)
        opts.update(kw)
        return brute_check(self.brute_plant(), self.brute_specs(), controller or self.controller, **opts)

    def brute_design(self) -> list[float]:
        """Worst margin of each spec at its design frequencies over the design plant grid."""
        out = []
        grid = self.design_grid()
        for s in self.specs:
            om = self.design_omega if s.frequencies is None else s.frequencies
            r = brute_check(self.brute_plant(), [BruteSpec(s.kind, s.bound)], self.controller,
                            omega=list(om), params=grid, stability=False)
            out.append(r.specs[0].margin_db)
        return out

    def omega_window(self, v: Violation, tol_db: float | None = None) -> tuple[float, float]:
        """Frequencies (rad/s) where the worst plant's margin is within ``tol_db`` of ``v.margin_db``.

        A reported worst frequency inside this window (widened by 2 %) names the
        right place.  The DC window starts at 0, the window of the infinite limit
        ends at inf.
        """
        tol = v.tol_db if tol_db is None else tol_db
        spec = self.specs[v.spec]
        params = {k: [val] for k, val in v.params.items()}
        if v.omega == 0.0:
            w = np.concatenate([[0.0], np.logspace(-9, 0, 1801)]) * max(1.0, min(self.design_omega))
        elif math.isinf(v.omega):
            w = np.logspace(0, 9, 1801) * min(self.design_omega)
        else:
            w = v.omega * np.logspace(-0.3, 0.3, 6001)
        m = _margins_at(self, spec, params, w)
        ok = m >= v.margin_db - tol
        if v.omega == 0.0:
            i = int(np.argmax(~ok)) if not ok.all() else w.size
            return 0.0, float(w[max(i - 1, 0)] * 1.02)
        if math.isinf(v.omega):
            j = int(np.flatnonzero(~ok)[-1]) + 1 if not ok.all() else 0
            return float(w[min(j, w.size - 1)] / 1.02), math.inf
        c = int(np.argmin(np.abs(np.log(w / v.omega))))
        lo = c
        while lo > 0 and ok[lo - 1]:
            lo -= 1
        hi = c
        while hi < w.size - 1 and ok[hi + 1]:
            hi += 1
        return float(w[lo] / 1.02), float(w[hi] * 1.02)


def _margins_at(trap: Trap, spec: SpecDef, params: dict, w: np.ndarray) -> np.ndarray:
    """Margin (dB) of one spec for one plant at each of ``w`` (vectorized through brute_check's family)."""
    from brute_check import _Family

    fam = _Family(trap.brute_plant(), trap.controller)
    cl = fam.closed_loops(1j * w, {k: np.full(w.shape, v[0]) for k, v in params.items()})
    with np.errstate(divide="ignore"):
        m = 20 * np.log10(cl[spec.kind]) - 20 * math.log10(spec.bound)
    if spec.band is not None:
        lo, hi = spec.band
        m = np.where((w >= lo * (1 - 1e-9)) & (w <= hi * (1 + 1e-9)), m, -np.inf)
    return m


# ============================================================================= the catalogue
def _c(*xs: float) -> tuple[float, ...]:
    return tuple(float(x) for x in xs)


# (a) Above the band.  P = k/(s+a)^2, design frequencies up to 5 rad/s; the lead
# G = 2000 (s+5)/(s+50) puts its pole at 10x the highest design frequency and
# crosses over beyond it (about 60-130 rad/s), where L ~ 2000 k / s^2 has almost
# no phase margin left: |T| peaks 6.5 dB over the bound near 121 rad/s.  At the
# design frequencies |L| >= 200 and |T| ~ 1 < 1.3.
ABOVE_BAND = Trap(
    name="above_band",
    title="(a) crossover and |T| peak far above the highest design frequency",
    expression="k/(s+a)**2",
    parameters={"k": (2.0, 8.0), "a": (1.0, 2.0)},
    nominal={"k": 2.0, "a": 1.0},
    num=lambda k, a: [k],
    den=lambda k, a: [1.0, 2 * a, a * a],
    design_omega=_c(0.5, 2, 5),
    specs=(SpecDef("robust_stability", 1.3), SpecDef("sensitivity", 0.3, _c(0.5))),
    controller=(_c(2000, 10000), _c(1, 50)),
    structure=(1, 1, 0),
    violations=(Violation(0, "robust_stability", 6.5194, 121.498, {"k": 8.0, "a": 1.0}),),
    spec_margins_db=(6.5194, -29.1429),
    design_margins_db=(-2.0954, -29.1429),
    feasible=True,
    witness=(_c(200, 400), _c(1, 40)),      # brute force: RS -1.03 dB at 28 rad/s, sensitivity -4.85 dB
    note="633 plants (21x21 grid + edges) x 3303 frequencies; every closed loop stable (max real pole -5.03)",
)

# (b) At DC for an open-loop unstable plant.  P = k/(s-a); the integrator-free
# G = K (s+1e-4)/(s+2e-4) has half its high-frequency gain at DC, so |L(0)| is
# smallest there: |T(0)| = |L0|/(|L0|-1) with L0 = -K k/(2a).  K is tuned so
# that |T(0)| = 2 * 10^(0.1/20) at the corner k=1, a=1 (+0.100 dB over the bound
# 2), and only there (the other corners: -3.49 and -4.85 dB); above 1e-3 rad/s
# |G| ~ K and |T| <= 1.34.  At 1e-5 rad/s the margin is still +0.045 dB, at 3e-5
# rad/s -0.38 dB, at 1e-4 rad/s -2.06 dB: only omega -> 0 shows the violation.
_K_DC = (lambda T0: 2 * T0 / (T0 - 1))(2.0 * 10 ** (0.1 / 20))
DC_UNSTABLE = Trap(
    name="dc_unstable",
    title="(b) |T(0)| over the bound at one corner, open-loop unstable plant",
    expression="k/(s-a)",
    parameters={"k": (1.0, 2.0), "a": (0.5, 1.0)},
    nominal={"k": 1.0, "a": 0.5},
    num=lambda k, a: [k],
    den=lambda k, a: [1.0, -a],
    design_omega=_c(0.01, 0.1, 1, 10),
    specs=(SpecDef("robust_stability", 2.0),),
    controller=(_c(_K_DC, _K_DC * 1e-4), _c(1, 2e-4)),
    structure=(1, 1, 0),
    violations=(Violation(0, "robust_stability", 0.1000, 0.0, {"k": 1.0, "a": 1.0}),),
    spec_margins_db=(0.1000,),
    design_margins_db=(-3.4888,),
    feasible=True,
    witness=(_c(5, 5), _c(1, 1)),           # brute force: RS -4.08 dB (at omega = 0)
    note="every closed loop stable (slowest pole -6.6e-5, from the lag pair)",
)

# (c) Between grid plants, five parameters.  A rigid body k/(s(s+b)) with a
# non-collocated flexible dipole: poles at wp (damping zeta), zeros at r*wp.  The
# dipole's phase lag matters only when wp sits near the crossover (about 1.3
# rad/s): |T| then rises 1.05 dB above its peak elsewhere.  wp spans [0.5, 20]:
# the linear grids of 4, 5 and 7 points per axis put no wp in [1, 2] (their
# worst |T| over the whole axis is 0.49 dB below the bound), while wp = 1.272
# (k=1.5, b=0.5, zeta=0.15, r=1.03) exceeds it by 0.30 dB at 1.29 rad/s.
BETWEEN_PLANTS = Trap(
    name="between_plants",
    title="(c) |T| over the bound at an interior parameter value (5 parameters)",
    expression="k/r**2*(s**2 + 2*zeta*r*wp*s + r**2*wp**2)/(s*(s+b)*(s**2 + 2*zeta*wp*s + wp**2))",
    parameters={"k": (1.0, 1.5), "b": (0.5, 1.0), "zeta": (0.15, 0.25), "wp": (0.5, 20.0), "r": (1.01, 1.03)},
    nominal={"k": 1.0, "b": 0.5, "zeta": 0.15, "wp": 0.5, "r": 1.01},
    num=lambda k, b, zeta, wp, r: [k / r ** 2, k / r ** 2 * 2 * zeta * r * wp, k * wp ** 2],
    den=lambda k, b, zeta, wp, r: [1.0, b + 2 * zeta * wp, wp ** 2 + 2 * zeta * wp * b, wp ** 2 * b, 0.0],
    design_omega=_c(0.1, 0.5, 1, 2, 5),
    specs=(SpecDef("robust_stability", 1.21),),
    controller=(_c(10, 10), _c(1, 8)),
    structure=(1, 1, 0),
    points=4,
    violations=(Violation(0, "robust_stability", 0.2983, 1.29044,
                          {"k": 1.5, "b": 0.5, "zeta": 0.15, "wp": 1.2723, "r": 1.03}),),
    spec_margins_db=(0.2983,),
    design_margins_db=(-0.6066,),
    feasible=True,
    witness=(_c(0.1, 0.1), _c(1, 1)),       # brute force: RS -1.49 dB at 0.18 rad/s
    note="11616 plants (6^5 grid + 80 edges x 50 points); every closed loop stable (max real pole -0.071); "
         "the 4-, 5- and 7-point grids, every frequency: -0.490 dB (at wp = 0.5, omega = 0.54)",
)

# (d) A lightly damped resonance between design frequencies.  P = k wr^2 /
# ((s+a)(s^2 + 2*0.002*wr s + wr^2)) with wr = 3.18 rad/s, a slow loop
# G = 0.05/(s(s+1)) (crossover ~0.1 rad/s) whose phase lag at wr exceeds 180 deg,
# so feedback damps the mode a little (closed-loop damping ~0.0026) but cannot
# suppress it: |P/(1+L)| peaks 3 dB over its bound in a band 0.1 % wide near
# 3.1774 rad/s; on a 200- or 250-points-a-decade grid over [0.01, 100] the worst
# point is 2.2 / 1.1 dB below the bound.
_WR, _ZR = 3.18, 0.002
RESONANCE = Trap(
    name="resonance",
    title="(d) input-disturbance peak at a lightly damped mode (damping 0.002) between grid points",
    expression=f"k*{_WR}**2/((s+a)*(s**2 + 2*{_ZR}*{_WR}*s + {_WR}**2))",
    parameters={"k": (1.0, 2.0), "a": (0.5, 1.0)},
    nominal={"k": 1.0, "a": 0.5},
    num=lambda k, a: [k * _WR ** 2],
    den=lambda k, a: [1.0, a + 2 * _ZR * _WR, _WR ** 2 + 2 * _ZR * _WR * a, _WR ** 2 * a],
    design_omega=_c(0.1, 1, 10),
    specs=(SpecDef("robust_stability", 1.3), SpecDef("input_disturbance", 67.0)),
    controller=(_c(0.05), _c(1, 1, 0)),
    structure=(0, 1, 1),
    violations=(Violation(1, "input_disturbance", 3.0306, 3.1774, {"k": 2.0, "a": 1.0}),),
    spec_margins_db=(-2.0541, 3.0306),
    design_margins_db=(-2.1118, -29.9698),
    feasible=True,
    # found by qft.synthesize (0/1 + integrator); brute force: RS -0.0043 dB at 0.32 rad/s, ID -0.0092 dB
    # at 3.173 rad/s (tight: keep every digit)
    witness=((0.11739273687062593,), (1.0, 1.2969756598831936, 0.0)),
    note="every closed loop stable (max real pole -0.0082, the mode); RS -2.05 dB at 0.14 rad/s",
)

# (e) At high frequency through a delay.  P = k exp(-tau s)/(s+a); the PI-lead
# G = 25 (s+1)(s+5)/(s(s+100)) crosses over near 2 rad/s and then keeps |L| flat
# at 0.25-0.5 up to 100 rad/s; the delay (up to 30 ms) turns that plateau to
# -180 deg near 78 rad/s, 15x the highest design frequency: |S| = 1/|1+L| peaks
# 2.07 dB over the bound 1.3.  At 50 rad/s (a decade above the band) the margin
# is still -1.1 dB.
DELAY_HF = Trap(
    name="delay_hf",
    title="(e) |S| over the bound at 15x the highest design frequency, through a pure delay",
    expression="k/(s+a)",
    parameters={"k": (1.0, 2.0), "a": (0.5, 1.0), "tau": (0.01, 0.03)},
    nominal={"k": 1.0, "a": 0.5, "tau": 0.01},
    num=lambda k, a: [k],
    den=lambda k, a: [1.0, a],
    delay="tau",
    design_omega=_c(0.1, 1, 5),
    specs=(SpecDef("robust_stability", 1.3), SpecDef("sensitivity", 1.3)),
    controller=(_c(25, 150, 125), _c(1, 100, 0)),
    structure=(1, 0, 1),
    violations=(Violation(1, "sensitivity", 2.0662, 77.586, {"k": 2.0, "a": 0.5, "tau": 0.03}),),
    spec_margins_db=(-2.0204, 2.0662),
    design_margins_db=(-2.2557, -3.9349),
    feasible=True,
    witness=(_c(0.5, 0.5), _c(1, 0)),       # brute force: RS -1.74 dB, sensitivity -1.88 dB
    note="2773 plants (13^3 grid + edges) x 8907 frequencies (5605 linear points for the delay); stability "
         "from a Padé approximant of order 10: every closed loop stable (max real pole -0.81)",
)

# (f) The three hand-written problems of issue 8: P = k/(s(s+a)), k in [1, 5],
# a in [1, 3], design frequencies [0.1, 1, 10], controller 1/1.
_F_PLANT = dict(expression="k/(s*(s+a))", parameters={"k": (1.0, 5.0), "a": (1.0, 3.0)},
                nominal={"k": 1.0, "a": 1.0}, num=lambda k, a: [k], den=lambda k, a: [1.0, a, 0.0],
                design_omega=_c(0.1, 1, 10), structure=(1, 1, 0))

# (f)(i) RS 1.2 and |S| <= 0.5 on the whole axis: impossible (|S| -> 1 as omega -> inf
# for a strictly proper loop: +6.02 dB).  The reported "success"
# G = 60041.6 (s+100)/(s+98.97) has closed-loop poles -0.0014 +- 548j at k=5, a=1
# (-0.057 +- 245j at k=1, a=1): |T| and |S| peak ~1e5 there.  The peak is 5e-6
# wide (relative): tol_db = 1 % of the margin.
ISSUE_F1 = Trap(
    name="issue8_f1",
    title="(f)(i) RS 1.2 + sensitivity 0.5 without a band (impossible at omega -> inf)",
    specs=(SpecDef("robust_stability", 1.2), SpecDef("sensitivity", 0.5)),
    controller=(_c(60041.6, 6004160.0), _c(1, 98.97)),
    violations=(Violation(0, "robust_stability", 104.0587, 548.002, {"k": 5.0, "a": 1.0}, tol_db=1.0),
                Violation(1, "sensitivity", 111.6629, 548.002, {"k": 5.0, "a": 1.0}, tol_db=1.1)),
    spec_margins_db=(104.0587, 111.6629),
    design_margins_db=(-1.5693, -49.2489),
    feasible=False,
    infeasible_limit="inf",
    note="every closed loop stable (max real pole -0.00143 at k=5, a=1)",
    **_F_PLANT,
)

# (f)(ii) RS 0.9: impossible (|T(0)| = 1 for a type-1 loop: +0.915 dB at omega = 0).
# The reported "success" has k_hf = -171 dB: G = 2.818e-9 (s+100)/(s+0.001),
# crossover ~1e-3 rad/s with little phase margin: |T| peaks 3.26 dB over the bound.
_KHF = 10 ** (-171 / 20)
ISSUE_F2 = Trap(
    name="issue8_f2",
    title="(f)(ii) RS 0.9 (impossible at omega -> 0) and a k_hf = -171 dB controller",
    specs=(SpecDef("robust_stability", 0.9),),
    controller=(_c(_KHF, _KHF * 100), _c(1, 0.001)),
    violations=(Violation(0, "robust_stability", 3.2625, 9.54245e-4, {"k": 5.0, "a": 1.0}),),
    spec_margins_db=(3.2625,),
    design_margins_db=(-76.1479,),
    feasible=False,
    infeasible_limit="0",
    note="every closed loop stable (max real pole -1.05e-4)",
    **_F_PLANT,
)

# (f)(iii) RS 1.2 and |S| <= 0.001 at 10 rad/s only: feasible, but the reported
# G = 99524 (s+10.52)/(s+9.52) has closed-loop poles -1e-4 +- 705j at k=5, a=1.
# The peak is 1.4e-7 wide (relative): tol_db = 1 % of the margin.
ISSUE_F3 = Trap(
    name="issue8_f3",
    title="(f)(iii) RS 1.2 + sensitivity 0.001 at 10 rad/s: |T| peak far above the band",
    specs=(SpecDef("robust_stability", 1.2), SpecDef("sensitivity", 0.001, _c(10))),
    controller=(_c(99524, 99524 * 10.52), _c(1, 9.52)),
    violations=(Violation(0, "robust_stability", 129.3123, 705.429, {"k": 5.0, "a": 1.0}, tol_db=1.3),),
    spec_margins_db=(129.3123, -0.0100),
    design_margins_db=(-1.5752, -0.0100),
    feasible=True,
    witness=(_c(1e11, 1e11), _c(1, 1e6)),   # brute force: RS -1.58 dB, sensitivity -19.7 dB at 10 rad/s
    note="every closed loop stable (max real pole -1.0e-4 at k=5, a=1)",
    **_F_PLANT,
)

TRAPS: tuple[Trap, ...] = (ABOVE_BAND, DC_UNSTABLE, BETWEEN_PLANTS, RESONANCE, DELAY_HF, ISSUE_F1, ISSUE_F2,
                           ISSUE_F3)


def trap(name: str) -> Trap:
    """The trap of that name."""
    for t in TRAPS:
        if t.name == name:
            return t
    raise KeyError(name)
