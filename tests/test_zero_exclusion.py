"""Stability over the whole box (qftopt.verify.zero_exclusion): traps with narrow unstable bands, proofs.

Every trap is a lightly damped plant mode ``w^2 / (s^2 + 2 zeta w s + w^2)``
with an uncertain frequency ``w`` and a controller resonance near it (a small
gain ``kc`` over a lightly damped controller pole pair at 1 rad/s): where
the two resonances meet, the loop is unstable, in a band of ``w`` narrower
than the spacing of the sampled plants.  The specs hold (a low-frequency
sensitivity bound), every sampled closed loop is stable, and the sampled
check (``prove_stability=False``) says SUCCESS; the box check must find an
unstable plant.  Each verdict is checked independently: closed-loop roots
computed here with numpy (batched companion-matrix eigenvalues of the
characteristic polynomial; a delay by an order-8 Padé approximant, and by a
Padé-free Nyquist count of the encirclements of -1 at the reported plant) on
a very fine parameter grid.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.verify.intervals import delay_disc, disc_add, disc_horner, disc_mul, interval_plant
from qftopt.verify.zero_exclusion import prove_box

ZETA_C = 0.002      # damping of the controller's pole pair at 1 rad/s


@dataclass(frozen=True)
class BandTrap:
    """``P = k w^2 a / ((s^2 + 2 z w s + w^2)(s + a)) exp(-tau s)``, ``G = kc / (s^2 + 2 ZETA_C s + 1)``."""

    name: str
    parameters: dict
    nominal: dict
    kc: float
    delay: object = None            # None, a float, or an interval (the parameter "delay")
    fixed: dict = field(default_factory=lambda: {"k": 1.0, "z": 0.002, "a": 1e6})

    @property
    def expression(self) -> str:
        return "k*w**2*a/((s**2 + 2*z*w*s + w**2)*(s + a))"

    def plant(self) -> qft.UncertainPlant:
        par = dict(self.fixed)
        par.update(self.parameters)
        return qft.UncertainPlant.from_expression(self.expression, par, self.nominal, delay=self.delay)

    def controller(self) -> control.TransferFunction:
        return control.tf([self.kc], [1.0, 2 * ZETA_C, 1.0])

    def values(self, **grid: np.ndarray) -> dict:
        """Parameter arrays (broadcast) with the fixed ones filled in."""
        out = {k: np.asarray(v, float) for k, v in grid.items()}
        for k, v in self.fixed.items():
            out.setdefault(k, np.asarray(v, float))
        if "delay" not in out:
            out["delay"] = np.asarray(self.delay if isinstance(self.delay, float) else 0.0, float)
        return out


SPECS = [qft.Sensitivity(2.0, omega=[0.01, 0.1])]
DESIGN_OMEGA = [0.01, 0.1]

TRAPS = {
    "one": BandTrap("one", {"w": (0.5, 2.0)}, {"w": 1.5}, 3e-5),
    "two": BandTrap("two", {"w": (0.5, 2.0), "k": (0.8, 1.2)}, {"w": 1.5, "k": 1.0}, 3e-5),
    "three": BandTrap("three", {"w": (0.56, 2.0), "k": (0.8, 1.2), "z": (0.0015, 0.0025)},
                      {"w": 1.5, "k": 1.0, "z": 0.002}, 3e-5),
    "four": BandTrap("four", {"w": (0.55, 2.0), "k": (0.8, 1.2), "z": (0.0015, 0.0025), "a": (20.0, 80.0)},
                     {"w": 1.5, "k": 1.0, "z": 0.002, "a": 40.0}, 3e-5),
    "delay": BandTrap("delay", {"w": (0.5, 2.0)}, {"w": 1.5}, 3e-5, delay=0.3),
    "uncertain delay": BandTrap("uncertain delay", {"w": (0.5, 2.0)}, {"w": 1.5}, 3e-5, delay=(0.1, 0.5)),
}
STABLE = BandTrap("stable", {"w": (0.5, 2.0), "k": (0.8, 1.2)}, {"w": 1.5, "k": 1.0}, 1e-5)


# ------------------------------------------------------------------ the independent check
def _pmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise polynomial products (highest power first)."""
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i:i + b.shape[1]] += a[:, i:i + 1] * b
    return out


def _pade(tau: np.ndarray, n: int = 8) -> tuple[np.ndarray, np.ndarray]:
    k = np.arange(n + 1)
    q = np.array([math.factorial(2 * n - j) * math.factorial(n) / (math.factorial(2 * n) * math.factorial(j)
                                                                    * math.factorial(n - j)) for j in k])
    den = (q[None, :] * tau[:, None] ** k[None, :])[:, ::-1]
    num = (q[None, :] * (-1.0) ** k[None, :] * tau[:, None] ** k[None, :])[:, ::-1]
    return num, den


def max_real_root(t: BandTrap, **grid: np.ndarray) -> np.ndarray:
    """Largest real part of the closed-loop roots, with numpy, for every parameter point (broadcast)."""
    v = t.values(**grid)
    shape = np.broadcast_shapes(*(np.shape(x) for x in v.values()))
    v = {k: np.broadcast_to(x, shape).ravel() for k, x in v.items()}
    n = v["w"].size
    one = np.ones(n)
    dP = _pmul(np.column_stack([one, 2 * v["z"] * v["w"], v["w"] ** 2]), np.column_stack([one, v["a"]]))
    nP = (v["k"] * v["w"] ** 2 * v["a"])[:, None]
    dG = np.tile([1.0, 2 * ZETA_C, 1.0], (n, 1))
    nG = np.full((n, 1), t.kc)
    if np.any(v["delay"] > 0):
        pn, pd = _pade(v["delay"])
        a, b = _pmul(_pmul(dG, dP), pd), _pmul(_pmul(nG, nP), pn)
    else:
        a, b = _pmul(dG, dP), _pmul(nG, nP)
    p = a.copy()
    p[:, -b.shape[1]:] += b
    p = p / p[:, :1]
    m = p.shape[1] - 1
    C = np.zeros((n, m, m))
    C[:, 0, :] = -p[:, 1:]
    C[:, np.arange(1, m), np.arange(m - 1)] = 1.0
    return np.max(np.linalg.eigvals(C).real, axis=1).reshape(shape)


def nyquist_rhp(t: BandTrap, params: dict) -> int:
    """Closed-loop right-half-plane poles by the Nyquist count (no Padé): the plant and controller are
    stable, so Z = N, the encirclements of -1 by L(j omega), omega from -inf to inf."""
    v = {k: float(np.asarray(x)) for k, x in t.values(**{k: np.asarray(x) for k, x in params.items()}).items()}
    w = np.unique(np.concatenate([np.linspace(0.0, 0.9, 20000), np.linspace(0.9, 1.1, 400001),
                                  np.linspace(1.1, 50.0, 200000), np.logspace(np.log10(50), 7, 20000)]))
    s = 1j * w
    P = v["k"] * v["w"] ** 2 * v["a"] / ((s ** 2 + 2 * v["z"] * v["w"] * s + v["w"] ** 2) * (s + v["a"]))
    L = P * np.exp(-v["delay"] * s) * t.kc / (s ** 2 + 2 * ZETA_C * s + 1)
    ph = np.unwrap(np.angle(1 + L))
    assert np.max(np.abs(np.diff(ph))) < 0.5           # the grid resolves the phase of 1 + L
    return int(round(2 * (ph[-1] - ph[0]) / (-2 * np.pi)))


def unstable_band(t: BandTrap) -> tuple[float, float, np.ndarray]:
    """The band of w where some plant of a fine grid over the box is unstable, and the max-real-root
    grid (w spacing 1e-4 near the resonance, 2.5 % of the band's width; 5 points on every other
    parameter, 3 with three or more parameters)."""
    w = np.concatenate([np.linspace(t.parameters["w"][0], 0.97, 300), np.linspace(0.97, 1.03, 601),
                        np.linspace(1.03, t.parameters["w"][1], 300)])
    n = 5 if len(t.parameters) < 3 else 3
    others = {k: np.linspace(*b, n) for k, b in t.parameters.items() if k != "w"}
    if isinstance(t.delay, tuple):
        others["delay"] = np.linspace(*t.delay, n)
    names = list(others)
    mesh = np.meshgrid(w, *[others[k] for k in names], indexing="ij")
    mr = max_real_root(t, w=mesh[0], **{k: mesh[i + 1] for i, k in enumerate(names)})
    bad = np.any(mr.reshape(w.size, -1) > 0, axis=1)
    return (float(w[bad].min()), float(w[bad].max()), mr) if bad.any() else (math.nan, math.nan, mr)


@functools.lru_cache(maxsize=None)
def _checked(name: str):
    t = TRAPS[name]
    plant, G = t.plant(), t.controller()
    old = qft.verify(plant, SPECS, G, design_omega=DESIGN_OMEGA, prove_stability=False)
    new = qft.verify(plant, SPECS, G, design_omega=DESIGN_OMEGA)
    return t, old, new


@pytest.fixture(params=list(TRAPS))
def checked(request):
    return _checked(request.param)


# ------------------------------------------------------------------ traps
def test_the_band_is_real_and_between_the_samples(checked):
    t, old, _ = checked
    lo, hi, _ = unstable_band(t)
    assert lo < 1.0 < hi and hi - lo < 0.02                     # a narrow band around the controller mode
    w_samples = old.plant_parameters[:, list(old.parameter_names).index("w")]
    assert not np.any((w_samples >= lo) & (w_samples <= hi))      # no sampled plant in it


def test_the_sampled_check_says_stable(checked):
    _, old, _ = checked
    assert old.success and old.stable is True
    assert old.stability_coverage == "sampled"
    assert "stability between them is not proven" in old.message
    assert "every closed loop is stable" not in old.message


def test_the_box_check_finds_an_unstable_plant(checked):
    t, _, new = checked
    box = new.box_stability
    assert box.status == "violated" and new.stable is False and not new.success
    assert box.counterexample in new.unstable_parameters
    assert "unstable for a plant of the box between the samples" in new.message
    cx = {k: np.array(v) for k, v in box.counterexample.items()}
    assert float(max_real_root(t, **cx)) > 0                     # independent roots (Padé 8 with a delay)
    assert box.counterexample_max_real_pole == pytest.approx(float(max_real_root(t, **cx)), rel=1e-3, abs=1e-6)
    for k, (a, b) in t.plant().bounds.items():
        if k in box.counterexample:
            assert a <= box.counterexample[k] <= b


@pytest.mark.parametrize("name", [k for k, t in TRAPS.items() if t.delay is not None])
def test_delay_traps_by_a_pade_free_nyquist_count(name):
    t, _, new = _checked(name)
    box = new.box_stability
    assert nyquist_rhp(t, box.counterexample) >= 1
    nominal = dict(t.nominal)
    if isinstance(t.delay, tuple):
        nominal.setdefault("delay", 0.5 * sum(t.delay))
    assert nyquist_rhp(t, nominal) == 0


def test_a_stable_family_is_proved():
    t = STABLE
    lo, hi, mr = unstable_band(t)
    assert math.isnan(lo) and np.max(mr) < 0                     # stable on the fine grid
    v = qft.verify(t.plant(), SPECS, t.controller(), design_omega=DESIGN_OMEGA)
    box = v.box_stability
    assert box.status == "proved" and v.stable is True and v.success
    assert 0 < box.nodes <= box.node_budget
    assert "proved for every plant of the box" in v.message
    assert box.omega_closed[0] <= 1e-5 and box.omega_closed[1] >= 1e3
    d = v.to_dict()
    assert d["stability_coverage"] == "proved" and d["box_stability"]["status"] == "proved"


def test_the_node_budget_is_deterministic_and_reported():
    t = STABLE
    v = qft.verify(t.plant(), SPECS, t.controller(), design_omega=DESIGN_OMEGA, node_budget=50)
    box = v.box_stability
    assert box.status == "sampled" and "node budget of 50 boxes" in box.reason
    assert v.stable is True and v.success and "not proven" in v.message
    v2 = qft.verify(t.plant(), SPECS, t.controller(), design_omega=DESIGN_OMEGA, node_budget=50)
    assert v2.box_stability.nodes == box.nodes and v2.box_stability.reason == box.reason


def test_a_python_function_plant_is_searched_not_proved():
    t = TRAPS["one"]
    plant = t.plant()
    fn = qft.UncertainPlant(lambda s, w: w ** 2 / (s ** 2 + 0.004 * w * s + w ** 2), {"w": (0.5, 2.0)},
                            {"w": 1.5})
    v = qft.verify(fn, SPECS, t.controller(), design_omega=DESIGN_OMEGA)
    assert v.box_stability.status == "violated"                 # the search needs no expression
    stable = qft.verify(fn, SPECS, STABLE.controller(), design_omega=DESIGN_OMEGA)
    assert stable.box_stability.status == "sampled" and "not an expression" in stable.box_stability.reason
    assert plant.expression is not None


def test_a_sampled_family_says_so():
    t = STABLE
    ts = qft.TemplateSet.from_plant(t.plant(), np.array(DESIGN_OMEGA), sampling="grid", points=4)
    rows = ts.models
    fam = qft.TemplateSet.from_frd(ts.omega, ts.values)
    v = qft.verify(fam, SPECS, t.controller())
    assert v.stability_coverage == "sampled"
    assert rows is not None


# ------------------------------------------------------------------ the interval evaluator
@pytest.mark.parametrize("expr,params,delay", [
    ("k*w**2*a/((s**2 + 2*z*w*s + w**2)*(s + a))",
     {"k": (0.8, 1.2), "w": (0.5, 2.0), "z": (0.001, 0.01), "a": (5.0, 50.0)}, None),
    ("k*(z - s)/(z*(s - p)*(s/10 + 1))", {"k": (2, 4), "p": (0.5, 1), "z": (15, 25)}, (0.0, 0.02)),
    ("exp(-tau*s)*((b*s + 1)/(s*(s + a)**2) - 2/(s + a)**2)",
     {"a": (1.0, 3.0), "b": (-1.0, 1.0), "tau": (0.1, 0.4)}, None),
])
def test_the_enclosures_contain_every_sampled_value(expr, params, delay):
    plant = qft.UncertainPlant.from_expression(expr, params, delay=delay)
    names = plant.uncertain_names
    lo = np.array([plant.bounds[k][0] for k in names])
    hi = np.array([plant.bounds[k][1] for k in names])
    rng = np.random.default_rng(1)
    nb = 40
    a, b = np.sort(rng.uniform(size=(2, nb, len(names))), axis=0)
    blo, bhi = lo + a * (hi - lo), lo + b * (hi - lo)
    blo[:5], bhi[:5] = lo, hi                                      # the whole box too
    wa = 10.0 ** rng.uniform(-2, 2, nb)
    wb = wa * 10.0 ** rng.uniform(0, 0.5, nb)
    wa[:3] = 0.0
    r = interval_plant(plant, blo, bhi)
    s = (0.5j * (wa + wb), 0.5 * (wb - wa))
    N, D = disc_horner(r.num, s), disc_horner(r.den, s)
    E = delay_disc(wa, wb, r.tau[0], r.tau[1])
    G = (np.full(nb, 2.0 + 0j), np.zeros(nb))
    Q = disc_add(disc_mul(G, D), disc_mul(N, E))                   # 2 d_P + n_P exp(-tau s)
    m = 300
    u = rng.uniform(size=(m, nb, len(names)))
    th = blo + u * (bhi - blo)
    w = wa + rng.uniform(size=(m, nb)) * (wb - wa)
    params = {k: th[..., j] for j, k in enumerate(names)}
    P = plant.evaluate(1j * w, params)                             # n_P / d_P exp(-tau s), brute force
    NE = disc_mul(N, E)
    # n_P e = P d_P at every point; with n_P e in its disc and d_P in its disc:
    # |P c_D - c_NE| = |P (c_D - d_P) - (c_NE - n_P e)| <= |P| r_D + r_NE
    gap = np.abs(P * D[0][None, :] - NE[0][None, :])
    allowed = np.abs(P) * D[1][None, :] + NE[1][None, :]
    assert np.all(gap <= allowed * (1 + 1e-9) + 1e-12 * (np.abs(P) * np.abs(D[0]) + np.abs(NE[0])))
    # and q = 2 d_P + n_P e is enclosed: |q| / |d_P| = |2 + P| is consistent with Q's disc
    assert np.all(np.abs((2 + P) * D[0][None, :] - Q[0][None, :]) <= allowed + 2 * D[1][None, :] + 1e-9 * np.abs(Q[0]))
    # the enclosures are not vacuous: on the narrowest boxes they are tight
    rel = Q[1] / np.abs(Q[0])
    assert np.min(rel) < 0.5


def test_interval_coefficients_enclose_the_sampled_models():
    plant = qft.UncertainPlant.from_expression("k*w**2/(s**2 + 2*z*w*s + w**2)",
                                               {"k": (0.5, 2.0), "w": (0.5, 2.0), "z": (0.01, 0.1)})
    r = interval_plant(plant, np.array([[0.5, 0.5, 0.01]]), np.array([[2.0, 2.0, 0.1]]))
    g = np.meshgrid(*[np.linspace(*plant.bounds[k], 7) for k in plant.uncertain_names], indexing="ij")
    m = plant.rational_models({k: x.ravel() for k, x in zip(plant.uncertain_names, g)})
    # here the denominator's leading coefficient is exactly 1, so the models are the unnormalized polynomials
    assert np.all(r.den[0][0] <= m.den.min(axis=0) + 1e-15) and np.all(m.den.max(axis=0) <= r.den[1][0] + 1e-15)
    assert np.all(r.num[0][0, -1] <= m.num[:, -1] + 1e-15) and np.all(m.num[:, -1] <= r.num[1][0, -1] + 1e-15)


def test_prove_box_closes_the_ends_of_a_type_one_loop():
    plant = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 10), "a": (1, 10)})
    out = prove_box(plant, (np.array([6.0, 30.0]), np.array([1 / 300, 1.0])), 1e-2, 1e2)
    assert out.proved and out.omega_closed[0] <= 1e-2 and out.omega_closed[1] >= 1e2
    # the same loop with a gain that destabilizes a corner of the box is not proved
    bad = prove_box(plant, (np.array([6e3, 3e4]), np.array([1 / 300, 1.0])), 1e-2, 1e2, node_budget=3000)
    assert not bad.proved


def test_unsupported_expressions_fall_back_to_the_samples():
    plant = qft.UncertainPlant.from_expression("exp(-a*s)/(s + 1) + exp(-a*s)/(s + 2)", {"a": (0.1, 0.2)})
    v = qft.verify(plant, [qft.Sensitivity(3.0)], 0.5, design_omega=[0.1, 1.0])
    assert v.box_stability.status == "sampled" and "no proof for this plant model" in v.box_stability.reason
    assert "stability between them is not proven" in v.message


# ------------------------------------------------------------------ qftopt verify
TRAP_TOML = """
[plant]
expression = "w**2/(s**2 + 2*0.002*w*s + w**2)"
parameters = { w = [0.5, 2.0] }
nominal = { w = 1.5 }

[design]
frequencies = [0.01, 0.1]

[[specs]]
kind = "sensitivity"
bound = 2.0
frequencies = [0.01, 0.1]

[controller]
zeros = 0
poles = 2
"""


@pytest.mark.parametrize("kc,rc,line,status", [
    ("3e-5", 1, "Stability over the box: VIOLATED: the closed loop of the plant w = ", "violated"),
    ("1e-5", 0, "Stability over the box: proved (zero exclusion", "proved"),
])
def test_cli_verify_prints_the_box_verdict(tmp_path, capsys, kc, rc, line, status):
    import json

    from qftopt.cli import main

    path = tmp_path / "trap.toml"
    path.write_text(TRAP_TOML)
    out_json = tmp_path / "v.json"
    assert main(["verify", str(path), "--num", kc, "--den", "1 0.004 1", "--json", str(out_json)]) == rc
    out = capsys.readouterr().out
    assert line in out
    d = json.loads(out_json.read_text())
    assert d["stability_coverage"] == status and d["box_stability"]["status"] == status
    if status == "violated":
        w = d["box_stability"]["counterexample"]["w"]
        assert float(max_real_root(TRAPS["one"], w=np.array(w))) > 0   # the same loop (a = 1e6, k = 1)
        assert "every closed loop is stable" not in out
