"""The prefilter in z (issue 19): ``qft.synthesize_prefilter`` on a sampled family with a discrete controller.

Every design is checked by an independent numpy computation: the closed-form ZOH equivalent of
``k a/(s(s+a))``, ``(k/a)((aT - 1 + E) z + 1 - E - aTE)/((z - 1)(z - E))`` with ``E = exp(-aT)``, on a fine
parameter grid, the controller and the prefilter evaluated by ``numpy.polyval`` at ``z = exp(j omega T)``
on a dense grid (and at ``z = -1`` itself), the tolerances at the physical ``omega``.
"""
from __future__ import annotations

import json
import math
from types import SimpleNamespace

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.cli import _design_prefilter, main
from qftopt.design_file import read_design
from qftopt.exceptions import InputError
from qftopt.io import load_problem
from qftopt.prefilter import nyquist_degrees, nyquist_obstruction
from qftopt.verify.family import family_of
from qftopt.wplane import warp

EX2_TEXT = qft.examples.path("benchmark_ex2").read_text()
TL_EX2 = control.tf([120.0], [1, 17, 82, 120])
TU_EX2 = control.tf([0.6584, 19.752], [1, 4, 19.752])

# the verified 2/3 z design of Example 2 at T = 1 ms (qftopt design, IPOPT; reported as 2/2: a pole parked on
# its search bound removed), |G(-1)| = 6851
T_EX2 = 0.001
G_EX2 = control.tf([3854.5942825015254, -5726.9880385943125, 1879.8495901689562],
                   [1.0, -0.5868159860520472, 0.08608825037155918], T_EX2)

# a small sampled loop: k a/(s(s+a)), k in [1, 3], a in [2, 5], the Tustin image of a lead at T = 0.06 s
# (biproper: G(-1) = 10), a tracking spec without a band (it holds on the whole interval (0, pi/T])
T_S = 0.06
TL_S = control.tf([1.0], np.polymul(np.polymul([1.0, 1.0], [1 / 3, 1.0]), [0.1, 1.0]))
TU_S = control.tf([1.2 / 30, 1.2], [1 / 8, 1.0])


def _small():
    p = qft.UncertainPlant.from_expression("k*a/(s*(s+a))", {"k": (1, 3), "a": (2, 5)}, nominal={"k": 1, "a": 2})
    ts = qft.TemplateSet.from_plant(p.discretize(T_S), [0.1, 0.5, 1.0, 3.0, 10.0, 30.0], points=5)
    G = qft.discretize_controller(control.tf([1.0, 1.0], [0.1, 1.0]), T_S, "tustin")
    return p, ts, G, qft.Tracking(TL_S, TU_S)


def _ex2_problem(**replace: str):
    text = EX2_TEXT.replace("phase_step_deg = 1.0", f"phase_step_deg = 1.0\nsample_time = {T_EX2}", 1)
    text = text.replace("[controller]\nzeros = 1\npoles = 2", "[controller]\nzeros = 2\npoles = 3", 1)
    for a, b in replace.items():
        text = text.replace(a, b)
    return text


def _zoh(k: np.ndarray, a: np.ndarray, T: float, z: np.ndarray) -> np.ndarray:
    """The closed-form ZOH equivalent of k a/(s(s+a)) at z, (n_z, n_plants)."""
    aT = a * T
    E = np.exp(-aT)
    b1 = aT + np.expm1(-aT)                  # aT - 1 + E
    b0 = -np.expm1(-aT) - aT * E             # 1 - E - aT E
    z = np.asarray(z)[:, None]
    return (k / a) * (b1 * z + b0) / ((z - 1.0) * (z - E))


def _tracking_excess_db(G, F, T, lower, upper, omega, k_vals, a_vals, *, at_nyquist=False):
    """Per frequency, the largest excess over the plants of |F T_k| beyond [|Tl|, |Tu|] (dB; <= 0: met)."""
    K, A = np.meshgrid(k_vals, a_vals)
    k, a = K.ravel(), A.ravel()
    z = np.exp(1j * np.asarray(omega) * T)
    if at_nyquist:
        z = np.where(np.isclose(omega, math.pi / T, rtol=1e-14, atol=0), -1.0 + 0j, z)
    ev = lambda S, x: np.polyval(np.asarray(S.num[0][0], float), x) / np.polyval(np.asarray(S.den[0][0], float), x)  # noqa: E731
    L = ev(G, z)[:, None] * _zoh(k, a, T, z)
    FT = 20 * np.log10(np.abs(ev(F, z)[:, None] * L / (1 + L)))
    tl = 20 * np.log10(np.abs(lower(1j * np.asarray(omega))))[:, None]
    tu = 20 * np.log10(np.abs(upper(1j * np.asarray(omega))))[:, None]
    return np.max(np.maximum(FT - tu, tl - FT), axis=1)


# --------------------------------------------------------------------------- Example 2 at T = 1 ms
def test_example2_at_1ms_prefilter_in_z_checked_by_numpy():
    """The 0/2 prefilter of Example 2 at T = 1 ms on the verified 2/3 z controller: a discrete, stable F(z)
    whose tracking margin on [0.1, 15] rad/s, by the closed-form ZOH of a 41 x 41 parameter grid on 2001
    frequencies, equals the verification's; designed in w': its poles are the w' poles mapped by
    z = (1 - pT/2)/(1 + pT/2), its magnitude that of F_w at nu = warp(omega, T)."""
    prob = load_problem_text(_ex2_problem())
    res = qft.synthesize_prefilter(prob.templates, G_EX2, prob.tracking[0], qft.PrefilterStructure(0, 2))
    F = res.prefilter
    assert res.success and res.dt == T_EX2 and F.dt == T_EX2 and res.verification.dt == T_EX2
    assert res.verification.prefilter_stable and res.verification.stable
    assert np.all(np.abs(F.poles()) < 1.0)
    # w' relative degree 2: both zeros at z = -1 (F(-1) = 0), the roll-off at the Nyquist frequency
    np.testing.assert_allclose(F.zeros(), [-1.0, -1.0], atol=1e-6)
    assert abs(complex(F(1.0)) - 1.0) < 1e-6                    # Tl(0) = Tu(0) = T_k(1) = 1
    w = np.geomspace(0.1, 15.0, 2001)
    ex = _tracking_excess_db(G_EX2, F, T_EX2, TL_EX2, TU_EX2, w, np.linspace(1, 10, 41), np.linspace(1, 10, 41))
    assert ex.max() <= 1e-6
    assert ex.max() == pytest.approx(res.worst_margin_db, abs=2e-3)
    # the w' plane: real w' poles -p_i <-> z = (1 - p T/2)/(1 + p T/2); |F(exp(j omega T))| = |F_w(j nu)|
    p = np.array(res.structure.poles_at)
    np.testing.assert_allclose(np.sort(F.poles().real), np.sort((1 - p * T_EX2 / 2) / (1 + p * T_EX2 / 2)),
                               rtol=0, atol=1e-9)
    nu = warp(w, T_EX2)
    Fw = np.prod(p) / ((1j * nu[:, None] + p[None, :]).prod(axis=1))
    Fz = np.array([complex(F(np.exp(1j * x * T_EX2))) for x in w])
    np.testing.assert_allclose(np.abs(Fz), np.abs(Fw), rtol=1e-7)
    # the JSON block carries dt and reads back as a prefilter in z
    doc = res.to_dict()
    assert doc["dt"] == T_EX2 and doc["status"] == "optimal"
    back = read_design({"controller": {"num": list(G_EX2.num[0][0]), "den": list(G_EX2.den[0][0]), "dt": T_EX2},
                        "prefilter": doc}).prefilter
    assert back.dt == T_EX2 and np.allclose(back.den[0][0], F.den[0][0])


def load_problem_text(text: str):
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "p.toml"
        path.write_text(text)
        return load_problem(path)


# --------------------------------------------------------------------------- the whole interval (0, pi/T]
def test_band_less_spec_holds_on_the_whole_interval_up_to_z_minus_1():
    """A tracking spec without a band holds on (0, pi/T]: the 2/2 prefilter in z (w' relative degree 0, so
    F(-1) != 0) meets it for every plant of a 41 x 41 grid on 4000 frequencies of (0, pi/T) and at z = -1
    itself, where |Tl(j pi/T)| <= |F(-1) T_k(-1)| <= |Tu(j pi/T)|."""
    _, ts, G, spec = _small()
    res = qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(2, 2))
    F = res.prefilter
    assert res.success and F.dt == T_S
    assert res.band == (0.1, pytest.approx(math.pi / T_S))        # the fit covers the whole interval
    assert np.all(np.abs(F.poles()) < 1.0) and np.all(np.abs(F.zeros()) < 1.0)   # stable, minimum phase
    nyq = math.pi / T_S
    w = np.r_[np.geomspace(1e-3, 0.2 * nyq, 2000), np.linspace(0.2 * nyq, nyq, 2001)[1:]]
    kv, av = np.linspace(1, 3, 41), np.linspace(2, 5, 41)
    ex = _tracking_excess_db(G, F, T_S, TL_S, TU_S, w, kv, av, at_nyquist=True)
    assert ex.max() <= 1e-6
    assert ex.max() == pytest.approx(res.worst_margin_db, abs=0.02)
    # at z = -1 itself: the value that the LP row at nu = inf fixed
    ex_nyq = _tracking_excess_db(G, F, T_S, TL_S, TU_S, np.array([nyq]), kv, av, at_nyquist=True)
    assert ex_nyq[0] < 0
    assert abs(complex(F(-1.0))) > 0.1


def test_counterexamples_in_z_join_the_fit():
    """A coarse LP grid (2 rows a decade of nu) misses the tolerances between its rows; the verification's
    counterexamples (physical omega, on (0, pi/T]) join the rows and the refit is verified, checked by numpy."""
    _, ts, G, spec = _small()
    res = qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(2, 2), options={"per_decade": 2})
    assert res.success and res.refinements >= 1
    nyq = math.pi / T_S
    w = np.r_[np.geomspace(1e-3, nyq, 3000), nyq]
    ex = _tracking_excess_db(G, res.prefilter, T_S, TL_S, TU_S, w, np.linspace(1, 3, 21), np.linspace(2, 5, 21),
                             at_nyquist=True)
    assert ex.max() <= 1e-6


def test_obstruction_at_z_minus_1_names_the_nyquist_frequency():
    """z = -1 is the w' limit nu -> inf: a prefilter with fewer zeros than poles vanishes there, below the
    finite |Tl(j pi/T)|; a controller with G(-1) = 0 makes every T_k(-1) = 0, so no prefilter can."""
    _, ts, G, spec = _small()
    nyq = math.pi / T_S
    tl_nyq = abs(complex(TL_S(1j * nyq)))
    assert tl_nyq > 1e-4                                            # the tolerance is finite and nonzero there
    r = qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(0, 2), raise_on_failure=False)
    assert not r.success and r.status.value == "infeasible" and r.timings["lp_s"] == 0.0
    assert "at z = -1 (omega = pi/T = 52.3599 rad/s)" in r.message
    assert "w' relative degree 2 (F(-1) = 0)" in r.message and "as many zeros as poles" in r.message
    assert f"{tl_nyq:.4g}" in r.message
    with pytest.raises(qft.SynthesisError, match="z = -1"):
        qft.synthesize_prefilter(ts, G, spec, qft.PrefilterStructure(1, 2))
    # a strictly proper continuous controller by Tustin: a zero at z = -1, G(-1) = 0 (numpy), T_k(-1) = 0
    G0 = qft.discretize_controller(control.tf([1.0, 1.0], np.polymul([0.1, 1.0], [0.01, 1.0])), T_S, "tustin")
    assert abs(np.polyval(G0.num[0][0], -1.0)) < 1e-12 * np.max(np.abs(G0.num[0][0]))
    r0 = qft.synthesize_prefilter(ts, G0, spec, qft.PrefilterStructure(2, 2), raise_on_failure=False)
    assert not r0.success and "no prefilter can" in r0.message and "G(-1) != 0" in r0.message
    fam = family_of(ts, "dense", ts.omega)
    c0 = (np.asarray(G0.num[0][0], float), np.asarray(G0.den[0][0], float))
    c1 = (np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float))
    assert set(nyquist_degrees(fam, c0, T_S).tolist()) == {1} and set(nyquist_degrees(fam, c1, T_S).tolist()) == {0}
    # the same family with a banded spec: no claim at z = -1
    banded = qft.Tracking(TL_S, TU_S, omega=[0.1, 1.0, 3.0])
    assert nyquist_obstruction(fam, c0, banded, qft.PrefilterStructure(0, 2), T_S) == ""


# --------------------------------------------------------------------------- time bases
def test_mixed_time_bases_and_frequencies_at_nyquist_are_refused():
    p, ts, G, spec = _small()
    Gc = control.tf([1.0, 1.0], [0.1, 1.0])
    st = qft.PrefilterStructure(2, 2)
    with pytest.raises(InputError, match=r"controller is continuous but the plant family is discrete \(dt = 0.06 s\)"):
        qft.synthesize_prefilter(ts, Gc, spec, st)
    ts_c = qft.TemplateSet.from_plant(p, [0.1, 1.0, 10.0], points=3)
    with pytest.raises(InputError, match=r"controller is discrete \(dt = 0.06 s\) but the plant family is continuous"):
        qft.synthesize_prefilter(ts_c, G, spec, st)
    G5 = qft.discretize_controller(Gc, 0.05, "tustin")
    with pytest.raises(InputError, match=r"discrete \(dt = 0.05 s\) but the plant family is discrete \(dt = 0.06 s\)"):
        qft.synthesize_prefilter(ts, G5, spec, st)
    with pytest.raises(InputError, match="the verification family is continuous but the plant family is discrete"):
        qft.synthesize_prefilter(ts, G, spec, st, verification=p)
    with pytest.raises(InputError, match="the verification family is discrete"):
        qft.synthesize_prefilter(ts_c, Gc, spec, st, verification=p.discretize(T_S))
    nyq = math.pi / T_S
    with pytest.raises(InputError, match=r"band reaches 60 rad/s, at or above the Nyquist frequency pi/T = 52.3599"):
        qft.synthesize_prefilter(ts, G, qft.Tracking(TL_S, TU_S, omega=[1.0, 60.0]), st)
    with pytest.raises(InputError, match=r"bandwidth = 53.0 rad/s is at or above"):
        qft.synthesize_prefilter(ts, G, spec, st, bandwidth=53.0)
    with pytest.raises(InputError, match=r"design frequency 52.3599 rad/s is at or above"):
        qft.synthesize_prefilter(p.discretize(T_S), G, spec, st, design_omega=[1.0, nyq])
    # a plain number fits either time base (a unit controller: the loop of the bare plant)
    assert qft.PrefilterStructure(2, 2).label == "2/2"


# --------------------------------------------------------------------------- the command line
def test_cli_prefilter_step_of_a_sampled_problem_designs_in_z(capsys):
    """The CLI's prefilter step (``qftopt design`` after a verified controller) designs the prefilter in z
    for a sampled problem and prints its coefficients in z."""
    text = """
[plant]
expression = "k*a/(s*(s+a))"
parameters = { k = [1, 3], a = [2, 5] }
nominal = { k = 1, a = 2 }
sampling = { method = "grid", points = 5 }
[design]
frequencies = [0.1, 0.5, 1, 3, 10, 30]
sample_time = 0.06
[[specs]]
kind = "tracking"
lower = { num = [1.0], den = [0.03333333333333333, 0.4666666666666667, 1.4333333333333333, 1.0] }
upper = { num = [0.04, 1.2], den = [0.125, 1.0] }
[controller]
zeros = 1
poles = 1
[prefilter]
zeros = 2
poles = 2
"""
    prob = load_problem_text(text)
    _, _, G, _ = _small()
    pres = _design_prefilter(prob, SimpleNamespace(controller=G))
    out = capsys.readouterr().out
    assert "prefilter 2/2 in z (T = 0.06 s, designed in the w' plane)" in out and "(in z, dt = 0.06 s)" in out
    assert pres.success and pres.prefilter.dt == 0.06 and pres.to_dict()["dt"] == 0.06
    nyq = math.pi / T_S
    w = np.r_[np.geomspace(1e-3, nyq, 3000), nyq]
    ex = _tracking_excess_db(G, pres.prefilter, T_S, TL_S, TU_S, w, np.linspace(1, 3, 21), np.linspace(2, 5, 21),
                             at_nyquist=True)
    assert ex.max() <= 1e-6


@pytest.mark.slow
def test_cli_design_of_example2_at_1ms_writes_the_prefilter_in_z(tmp_path, capsys):
    """qftopt design of Example 2 at T = 1 ms (2/3 controller, 0/2 prefilter): the JSON's prefilter is in z
    (dt), meets the tracking tolerances by the numpy check, and qftopt verify --design accepts both."""
    path = tmp_path / "ex2.toml"
    path.write_text(_ex2_problem())
    js = tmp_path / "d.json"
    assert main(["design", str(path), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "prefilter 0/2 in z (T = 0.001 s" in out and "prefilter status: optimal" in out
    doc = json.loads(js.read_text())
    pre, ctrl = doc["prefilter"], doc["controller"]
    assert pre["dt"] == T_EX2 and ctrl["dt"] == T_EX2 and pre["success"] is True
    G = control.tf(ctrl["num"], ctrl["den"], T_EX2)
    F = control.tf(pre["num"], pre["den"], T_EX2)
    assert np.all(np.abs(F.poles()) < 1.0)
    w = np.geomspace(0.1, 15.0, 1001)
    ex = _tracking_excess_db(G, F, T_EX2, TL_EX2, TU_EX2, w, np.linspace(1, 10, 31), np.linspace(1, 10, 31))
    assert ex.max() <= 1e-6 and ex.max() == pytest.approx(pre["worst_margin_db"], abs=2e-3)
    assert main(["verify", str(path), "--design", str(js)]) == 0
    assert "SUCCESS" in capsys.readouterr().out


# --------------------------------------------------------------------------- the reference prefilter in z
def _zoh_polys(k: float, a: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """The closed-form ZOH equivalent of k a/(s(s+a)) as (num, den) in z."""
    aT = a * T
    E = math.exp(-aT)
    return (k / a) * np.array([aT + math.expm1(-aT), -math.expm1(-aT) - aT * E]), np.array([1.0, -(1.0 + E), E])


def test_reference_prefilter_in_z_checked_by_difference_equations_and_the_hybrid_loop():
    """A step followed to 0.05 from t = 3 s by every plant of the sampled templates: the z prefilter's error at
    every sampling instant, by the closed-form ZOH closed loops run as difference equations (scipy lfilter),
    equals the result's and meets e_max; the hybrid loop (the continuous plants under ZOH, qftopt.hybrid)
    gives the same samples."""
    import scipy.signal

    from qftopt.hybrid import hybrid_step

    p, ts, G, _ = _small()
    with pytest.raises(InputError, match=r"use n_poles <= 6 over this range \(\[reference\] poles = 6"):
        qft.reference_prefilter(ts, G, 0.05, reference=qft.ReferenceSignal(1.0, 0.0), t_final=10.0, from_time=3.0,
                                n_poles=10)
    res = qft.reference_prefilter(ts, G, 0.05, reference=qft.ReferenceSignal(1.0, 0.0), t_final=10.0, from_time=3.0)
    F = res.prefilter
    assert res.success and res.dt == T_S and F.dt == T_S and "sampling instants" in res.message
    assert len(res.poles) == 6 and "6 poles (not 10" in res.message
    assert res.e_inf <= 0.05 and not res.pade
    np.testing.assert_allclose(np.sort(np.abs(F.poles())), np.sort(np.exp(-np.array(res.poles) * T_S)), rtol=1e-9)
    n = int(math.floor(10.0 / T_S + 1e-9))              # the instants up to t_final
    k = np.arange(n + 1)
    r = np.ones(n + 1)
    gn, gd = np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float)
    fn, fd = np.asarray(F.num[0][0], float), np.asarray(F.den[0][0], float)
    errs, peaks = [], []
    for kk, aa in ts.samples.values:
        pn, pd = _zoh_polys(kk, aa, T_S)
        char = np.polyadd(np.polymul(gd, pd), np.polymul(gn, pn))
        assert np.max(np.abs(np.roots(char))) < 1.0
        yn, un = np.polymul(np.polymul(gn, pn), fn), np.polymul(np.polymul(gn, pd), fn)
        den = np.polymul(char, fd)
        lf = lambda num: scipy.signal.lfilter(np.r_[np.zeros(den.size - num.size), num], den, r)  # noqa: E731
        y, u = lf(yn), lf(un)
        errs.append(np.max(np.abs(1 - y[k * T_S >= 3.0 - 1e-12])))
        peaks.append(np.max(np.abs(u)))
    assert max(errs) <= 0.05 * (1 + 1e-9)
    assert max(errs) == pytest.approx(res.e_inf, rel=1e-6) and max(peaks) == pytest.approx(res.u_inf, rel=1e-6)
    # the hybrid loop: continuous plants, ZOH, G and F in z; its samples are the sampled loop's
    params = {name: ts.samples.values[:, j] for j, name in enumerate(ts.samples.names)}
    h = hybrid_step(p.rational_models(params), G, F, t_end=10.0, points_per_sample=10)
    ys = h.y_samples[:, : n + 1]
    assert np.max(np.abs(1 - ys[:, k * T_S >= 3.0 - 1e-12])) == pytest.approx(res.e_inf, rel=1e-6)


def test_reference_prefilter_in_z_refuses_mixed_time_bases_and_unrepresentable_poles():
    p, ts, G, _ = _small()
    step = qft.ReferenceSignal(1.0, 0.0)
    with pytest.raises(InputError, match=r"controller is continuous but the plants are discrete \(dt = 0.06 s\)"):
        qft.reference_prefilter(ts, control.tf([1.0, 1.0], [0.1, 1.0]), 0.05, reference=step, from_time=3.0)
    tsc = qft.TemplateSet.from_plant(p, [0.1, 1.0], points=3)
    with pytest.raises(InputError, match=r"controller is discrete \(dt = 0.06 s\) but the plants are continuous"):
        qft.reference_prefilter(tsc, G, 0.05, reference=step, from_time=3.0)
    mixed = [control.tf([1.0], [1.0, 1.0, 0.0]), control.c2d(control.tf([1.0], [1.0, 1.0, 0.0]), T_S)]
    with pytest.raises(InputError, match="the plants mix time bases"):
        qft.reference_prefilter(mixed, G, 0.05, reference=step, from_time=3.0)
    with pytest.raises(InputError, match="shorter than 10 sample periods"):
        qft.reference_prefilter(ts, G, 0.05, reference=step, t_final=0.5, from_time=0.1)
    # ten poles over five decades at T = 1 ms: the coefficients of F(z) cannot hold the poles near z = 1
    prob = load_problem_text(_ex2_problem())
    with pytest.raises(InputError, match=r"not representable by the coefficients of a transfer function in z.*"
                                         r"use n_poles <= 4"):
        qft.reference_prefilter(prob.templates, G_EX2, 0.02, reference=step, t_final=5.0, from_time=1.0, n_poles=10)
    with pytest.raises(InputError, match="give fewer poles or a narrower range"):
        qft.reference_prefilter(prob.templates, G_EX2, 0.02, reference=step, t_final=5.0, from_time=1.0,
                                poles=np.geomspace(0.05, 4000, 8))


def test_cli_reference_prefilter_of_a_sampled_problem_is_designed_in_z(capsys):
    from qftopt.cli import _reference_prefilter

    text = """
[plant]
expression = "k*a/(s*(s+a))"
parameters = { k = [1, 3], a = [2, 5] }
nominal = { k = 1, a = 2 }
sampling = { method = "grid", points = 5 }
[design]
frequencies = [0.1, 0.5, 1, 3, 10, 30]
sample_time = 0.06
[[specs]]
kind = "robust_stability"
bound = 1.5
[controller]
zeros = 1
poles = 1
[reference]
e_max = 0.05
t_final = 10.0
from_time = 3.0
poles = 6
"""
    prob = load_problem_text(text)
    _, _, G, _ = _small()
    rres = _reference_prefilter(prob, SimpleNamespace(controller=G))
    out = capsys.readouterr().out
    assert "reference prefilter in z (T = 0.06 s, at the sampling instants): a step" in out
    assert rres.success and rres.prefilter.dt == 0.06
    doc = rres.to_dict()
    assert doc["dt"] == 0.06 and doc["prefilter"]["dt"] == 0.06
