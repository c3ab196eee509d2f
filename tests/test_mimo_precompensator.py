"""Decoupling pre-compensators (qftopt.mimo.precompensator): the constant and dynamic kinds against closed
forms and brute force, P Kp composed exactly, synthesize_mimo / problem files with a precompensator, and the
verification of the full loop with the non-diagonal controller G = Kp diag(g) against an independent numpy
computation (S = inv(I + P Kp G) on a dense grid over a parameter grid, closed-loop eigenvalues of a state-space
interconnection built element by element)."""
from __future__ import annotations

import itertools

import control
import numpy as np
import pytest

import qftopt as qft
from qftopt.exceptions import InputError, ProblemFileError, SpecError
from qftopt.mimo import MatrixPlant
from qftopt.mimo.precompensator import Precompensator, decoupling_precompensator
from qftopt.mimo.sequential import synthesize_mimo
from qftopt.mimo.verify import verify_mimo

HX = [["k11/(tau11*s+1)", "k12/(tau12*s+1)"], ["k21/(tau21*s+1)", "k22/(tau22*s+1)"]]
HX_BOX = {"k11": (6.3, 7.7), "tau11": (3.6, 4.4), "k12": (8.9, 9.1), "tau12": (4.9, 5.1),
          "k21": (2.9, 3.1), "tau21": (7.9, 8.1), "k22": (4.5, 5.5), "tau22": (1.8, 2.2)}
HX_NOM = {"k11": 7, "tau11": 4, "k12": 9, "tau12": 5, "k21": 3, "tau21": 8, "k22": 5, "tau22": 2}


def hx() -> MatrixPlant:
    return MatrixPlant.from_expressions(HX, HX_BOX, HX_NOM)


def p0(s):
    """The nominal heat exchanger by hand."""
    s = np.asarray(s, dtype=complex)
    return np.stack([np.stack([7 / (4 * s + 1), 9 / (5 * s + 1)], -1),
                     np.stack([3 / (8 * s + 1), 5 / (2 * s + 1)], -1)], -2)


# ------------------------------------------------------------------------------------ the kinds
def test_constant_is_the_inverse_of_the_nominal_dc_gain():
    Kp = decoupling_precompensator(hx())
    assert Kp.kind == "constant" and Kp.omega == 0.0
    np.testing.assert_allclose(Kp.dc_gain(), np.array([[5, -9], [-3, 7]]) / 8, rtol=1e-13)
    np.testing.assert_allclose(Kp.frequency_response([0.3, 30.0]), np.broadcast_to(Kp.dc_gain(), (2, 2, 2)))


def test_constant_at_a_frequency_is_the_best_real_rotation_of_the_inverse():
    w = 0.2
    Kp = decoupling_precompensator(hx(), "constant", omega=w)
    M = np.linalg.inv(p0(1j * w))
    phis = np.linspace(-np.pi, 0, 36001)
    norms = [np.linalg.norm(np.real(np.exp(1j * f) * M)) for f in phis]     # brute force over the phase
    best = phis[int(np.argmax(norms))]
    np.testing.assert_allclose(Kp.dc_gain(), np.real(np.exp(1j * best) * M), atol=2e-3 * np.abs(M).max())
    # the dropped imaginary part is the smallest over all phases
    assert np.linalg.norm(np.imag(np.exp(1j * best) * M)) == pytest.approx(min(
        np.linalg.norm(np.imag(np.exp(1j * f) * M)) for f in phis), rel=1e-6)


@pytest.mark.parametrize("digits, tol", [(None, 1e-11), (5, 2e-4)])
def test_dynamic_decouples_the_nominal_at_every_frequency(digits, tol):
    Kp = decoupling_precompensator(hx(), "dynamic", digits=digits)
    assert Kp.filter_order == 1 and Kp.fast_pole == pytest.approx(50.0)   # 100 x the fastest (1/tau22 = 0.5)
    w = np.logspace(-4, 4, 400)
    prod = p0(1j * w) @ Kp.frequency_response(w)
    want = np.eye(2)[None] / (1j * w / Kp.fast_pole + 1)[:, None, None]
    assert np.max(np.abs(prod - want)) < tol
    for i, j in itertools.product(range(2), repeat=2):       # proper and stable
        assert Kp.num[i][j].size <= Kp.den[i][j].size
        assert np.all(np.roots(Kp.den[i][j]).real < 0)
    # its poles: the transmission zeros of the nominal (1184 s^2 + 293 s + 8) and the fast pole
    np.testing.assert_allclose(np.sort(np.roots(Kp.den[0][0]).real), np.sort(np.r_[np.roots([1184, 293, 8]), -50.0]),
                               rtol=1e-4)


def test_apply_is_P_times_Kp_exactly():
    P = hx()
    smp = P.sample("random", samples=20, seed=3)
    w = np.logspace(-3, 3, 25)
    for kind in ("constant", "dynamic"):
        Kp = decoupling_precompensator(P, kind)
        Pp = Kp.apply(P)
        assert Pp.parameter_names == P.parameter_names and Pp.nominal == P.nominal
        want = P.frequency_response(w, smp) @ Kp.frequency_response(w)[:, None]
        np.testing.assert_allclose(Pp.frequency_response(w, smp), want, rtol=1e-12, atol=1e-15)
        # rational models of every element (the in-solve stability and the eigenvalue check need them)
        assert all(m is not None for row in Pp.rational_models(smp) for m in row)


def test_full_controller_is_Kp_diag_g():
    Kp = decoupling_precompensator(hx(), "dynamic")
    g = [control.tf([2.0, 1.0], [1.0, 0.0]), control.tf([3.0], [0.1, 1.0])]
    G = Kp.controller(g)
    w = np.array([0.01, 0.7, 20.0])
    got = np.array([[[complex(G[i][j](1j * x)) for j in range(2)] for i in range(2)] for x in w])
    want = Kp.frequency_response(w) @ np.array([np.diag([complex(gk(1j * x)) for gk in g]) for x in w])
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_given_matrix_and_bad_input():
    with pytest.raises(InputError, match="kind = 'inverse'"):
        decoupling_precompensator(hx(), "inverse")
    nmp = MatrixPlant.from_expressions([["1/(s+1)", "2/(s+3)"], ["1/(s+1)", "1/(s+1)"]], {})
    with pytest.raises(InputError, match="right half-plane"):        # det = (1-s)/((s+1)^2 (s+3)): zero at s = 1
        decoupling_precompensator(nmp, "dynamic")
    decoupling_precompensator(nmp, "constant")                         # the constant kind is still possible
    sing = MatrixPlant.from_expressions([["1/(s+1)", "1/(s+1)"], ["2/(s+1)", "2/(s+1)"]], {})
    with pytest.raises(InputError, match="singular"):
        decoupling_precompensator(sing)
    integ = MatrixPlant.from_expressions([["1/s", "0"], ["0", "1/(s+1)"]], {})
    with pytest.raises(InputError, match="not finite at omega = 0"):
        decoupling_precompensator(integ)
    assert decoupling_precompensator(integ, omega=1.0).dc_gain().shape == (2, 2)
    delayed = MatrixPlant.from_expressions([["exp(-s)/(s+1)", "0"], ["0", "1/(s+1)"]], {})
    with pytest.raises(InputError, match="delay"):
        decoupling_precompensator(delayed, "dynamic")
    with pytest.raises(InputError, match="improper"):
        Precompensator.from_matrix([[control.tf([1, 0], [1]), 0], [0, 1]])
    with pytest.raises(InputError, match="cannot follow"):
        decoupling_precompensator(hx()).apply(MatrixPlant.from_expressions([["1/(s+1)"]], {}))


def test_synthesize_mimo_refuses_specs_that_need_the_full_controller():
    P = hx()
    Kp = decoupling_precompensator(P)
    specs = [qft.RobustStability(1.2, element=(1, 1)), qft.InputDisturbance(0.5, element=(2, 1), omega=[0.1])]
    with pytest.raises(SpecError, match="P S of the real loop"):
        synthesize_mimo(P, specs, qft.ControllerStructure(1, 1, integrators=1), omega=[0.1, 1.0], precompensator=Kp,
                        sampling={"points": 2})
    with pytest.raises(InputError, match="must be a Precompensator"):
        synthesize_mimo(P, specs[:1], qft.ControllerStructure(1, 1), omega=[0.1, 1.0], precompensator=np.eye(2),
                        sampling={"points": 2})


def test_problem_file_precompensator_key():
    p = qft.examples.load("heat_exchanger")
    assert p.precompensator is None and p.design_precompensator is None
    doc = p.to_dict()
    doc["controller"]["precompensator"] = "dynamic"
    q = qft.load_problem(doc)
    assert q.precompensator == {"kind": "dynamic"} and q.design_precompensator.kind == "dynamic"
    assert qft.load_problem(q.to_dict()).precompensator == {"kind": "dynamic"}          # round trip
    doc["controller"]["precompensator"] = {"kind": "constant", "omega": 0.2}
    assert qft.load_problem(doc).design_precompensator.omega == 0.2
    for bad, msg in ((["dynamic"], "expected"), ({"kind": "dynamic", "omega": 1.0}, "omega is for"),
                     ({"kind": "full"}, "kind = "), ({"kind": "dynamic", "pole": 3}, "unknown key 'pole'"),
                     ({"kind": "dynamic", "digits": 0}, "digits")):
        doc["controller"]["precompensator"] = bad
        with pytest.raises(ProblemFileError, match=msg) as exc:
            qft.load_problem(doc)
        assert exc.value.table == "controller" and exc.value.key == "precompensator"


# ------------------------------------------------------------------- independent check of the loop
def _ss(tf):
    """(A, B, C, D) of a SISO TF (control.tf2ss works without slycot for SISO)."""
    if isinstance(tf, (int, float)):
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[float(tf)]])
    sys = control.tf2ss(tf)
    return np.atleast_2d(sys.A), np.atleast_2d(sys.B).reshape(-1, 1), np.atleast_2d(sys.C).reshape(1, -1), \
        np.atleast_2d(sys.D)


def _matrix_ss(elements):
    """A (non-minimal) realization of a matrix of SISO systems: one state block per element."""
    n, m = len(elements), len(elements[0])
    blocks = [[_ss(e) for e in row] for row in elements]
    sizes = [b[0].shape[0] for row in blocks for b in row]
    N = sum(sizes)
    A, B, C, D = np.zeros((N, N)), np.zeros((N, m)), np.zeros((n, N)), np.zeros((n, m))
    at = 0
    for i in range(n):
        for j in range(m):
            a, b, c, d = blocks[i][j]
            k = a.shape[0]
            A[at:at + k, at:at + k] = a
            B[at:at + k, j] = b[:, 0]
            C[i, at:at + k] = c[0]
            D[i, j] = d[0, 0]
            at += k
    return A, B, C, D


def _series(first, second):
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    A = np.block([[A1, np.zeros((A1.shape[0], A2.shape[0]))], [B2 @ C1, A2]])
    return A, np.vstack([B1, B2 @ D1]), np.hstack([D2 @ C1, C2]), D2 @ D1


def _closed_loop_poles(Pel, Kel, g):
    """Eigenvalues of the unity negative feedback around L = P Kp diag(g), built from the elements."""
    n = len(g)
    Gd = [[g[i] if i == j else 0.0 for j in range(n)] for i in range(n)]
    A, B, C, D = _series(_series(_matrix_ss(Gd), _matrix_ss(Kel)), _matrix_ss(Pel))
    inv = np.linalg.inv(np.eye(n) + D)
    return np.linalg.eigvals(A - B @ inv @ C)


def _box_grid(box, points):
    names = list(box)
    axes = [np.linspace(*box[k], points) for k in names]
    return names, np.array(list(itertools.product(*axes)))


@pytest.mark.parametrize("box, expect_stable", [
    ({"a": (2.6, 3.4), "b": (1.6, 2.4)}, True),
    # wider: at the vertex a = 2, b = 1 the high-frequency gain matrix of P Kp has a negative eigenvalue
    # (P Kp -> (500/s) [[a - 2, 6 - 2a], [1 - b/2, 1.5 b - 2]]): the full loop is unstable there
    ({"a": (2.0, 4.0), "b": (1.0, 3.0)}, False)])
def test_verify_on_P_Kp_is_the_loop_with_the_full_controller(box, expect_stable):
    """A coupled 2 x 2 plant (two uncertain gains), a dynamic Kp and hand controllers: verify_mimo on P Kp with
    diag(g) against numpy on the non-diagonal loop: |s_ij|, |t_11| = |inv(I + P Kp G)|, |S P Kp G| on 2000
    frequencies x a 9 x 9 parameter grid, and closed-loop eigenvalues of every grid plant from a state-space
    interconnection built element by element."""
    expr = [["a/(s+1)", "2/(s+2)"], ["1/(s+1)", "b/(2*s+1)"]]
    P = MatrixPlant.from_expressions(expr, box, {"a": 3.0, "b": 2.0})
    Kp = decoupling_precompensator(P, "dynamic")
    assert Kp.fast_pole == pytest.approx(500.0)          # 100 x the transmission zero at s = -5
    Pp = Kp.apply(P)
    specs = [qft.Sensitivity(1.6, element=(1, 1)), qft.Sensitivity(1.6, element=(2, 2)),
             qft.Sensitivity(0.6, element=(1, 2)), qft.Sensitivity(0.6, element=(2, 1)),
             qft.RobustStability(1.3, element=(1, 1))]
    names, grid = _box_grid(box, 9)
    w = np.logspace(-3, 3, 2000)
    Kw = Kp.frequency_response(w)
    g = [control.tf([2.0, 3.0], [1, 0]) * control.tf([1], [0.02, 1]),
         control.tf([2.0, 1.6], [1, 0]) * control.tf([1], [0.05, 1])]
    ver = verify_mimo(Pp, specs, g, design_omega=[0.1, 1.0, 10.0])
    Gw = np.zeros((w.size, 2, 2), complex)
    for k in range(2):
        Gw[:, k, k] = g[k](1j * w)
    worst = np.full(len(specs), -np.inf)
    unstable = []
    for row in grid:
        prm = dict(zip(names, row))
        Pw = P.evaluate(1j * w, prm)
        S = np.linalg.inv(np.eye(2) + Pw @ Kw @ Gw)
        T = S @ Pw @ Kw @ Gw
        for m, sp in enumerate(specs):
            i, j = sp.element
            val = np.abs((S if isinstance(sp, qft.Sensitivity) else T)[:, i - 1, j - 1])
            worst[m] = max(worst[m], np.max(20 * np.log10(np.maximum(val, 1e-300) / sp.weight(w))))
        Pel = [[control.tf([prm["a"]], [1, 1]), control.tf([2.0], [1, 2])],
               [control.tf([1.0], [1, 1]), control.tf([prm["b"]], [2, 1])]]
        if np.max(_closed_loop_poles(Pel, Kp.matrix, g).real) >= 0:
            unstable.append(tuple(row))
    assert (not unstable) is expect_stable
    assert ver.stable is expect_stable
    if expect_stable:
        assert (2.0, 1.0) not in unstable
        got = np.array([c.worst_margin_db for c in ver.specs])
        # the verification searches the whole box and axis: never below the grid, and close to it here
        # (the worst plants are vertices of this box, which the grid has)
        assert np.all(got >= worst - 0.01), (got, worst)
        assert np.all(got <= worst + 0.05), (got, worst)
        assert ver.success is bool(np.all(worst <= 0))
    else:
        assert (2.0, 1.0) in unstable and not ver.success


# ------------------------------------------------------------------------- the heat exchanger design
@pytest.mark.slow
def test_heat_exchanger_design_with_a_constant_precompensator_is_verified_independently():
    """synthesize_mimo on P Kp (constant Kp = P0(0)^-1) for Garcia-Sanz's Example 8.1 (2.5-10 min): verified, and
    checked with
    numpy on the real loop with the full controller G = Kp diag(g): |s_ii| and |t_ii| margins on 600
    frequencies x the 256 vertices and 40 random plants of the box, tracking |(T F)_ii| between its bounds,
    closed-loop eigenvalues of every vertex from an element-wise state-space interconnection."""
    p = qft.examples.load("heat_exchanger")
    Kp = decoupling_precompensator(p.plant, "constant")
    res = synthesize_mimo(p.templates, p.specs, p.structures, order=[1, 2], precompensator=Kp,
                          verify_options={"design_omega": p.omega})
    assert res.success, res.message
    assert res.precompensator is Kp and res.verification.stable is True
    g, f = list(res.controllers), list(res.prefilters)
    G = res.full_controller
    w = np.logspace(-3, 3, 600)
    Gw = np.array([[[complex(G[i][j](1j * x)) for j in range(2)] for i in range(2)] for x in w])
    Fw = np.zeros((w.size, 2, 2), complex)
    for k in range(2):
        Fw[:, k, k] = 1.0 if f[k] is None else f[k](1j * w)
    names = p.plant.parameter_names
    verts = np.array(list(itertools.product(*[p.plant.bounds[n] for n in names])))
    rng = np.random.default_rng(7)
    lo, hi = np.array([p.plant.bounds[n] for n in names]).T
    pts = np.vstack([verts, lo + (hi - lo) * rng.random((40, len(names)))])
    tol = 10 ** (0.02 / 20)                     # 0.02 dB: the verification's grid is finer than ours
    for row in pts:
        prm = dict(zip(names, row))
        Pw = p.plant.evaluate(1j * w, prm)
        S = np.linalg.inv(np.eye(2) + Pw @ Gw)
        T = S @ Pw @ Gw
        TF = T @ Fw
        for sp in p.specs:
            i, j = (e - 1 for e in sp.element)
            lo_w, hi_w = (0, np.inf) if sp.omega is None else (min(sp.omega), max(sp.omega))
            band = (w >= lo_w) & (w <= hi_w)
            if isinstance(sp, qft.Sensitivity):
                assert np.all(np.abs(S[band, i, j]) <= tol * sp.weight(w[band])), prm
            elif isinstance(sp, qft.RobustStability):
                assert np.all(np.abs(T[band, i, j]) <= tol * sp.weight(w[band])), prm
            else:                                   # tracking on (i, i), its band
                mag = np.abs(TF[band, i, i])
                upper = np.abs(np.polyval([2, 1.02], 1j * w[band]) / np.polyval([0.8, 1.7, 1], 1j * w[band]))
                lower = np.abs(0.98 / np.polyval([0.4, 2, 1], 1j * w[band]))
                assert np.all(mag <= tol * upper) and np.all(mag >= lower / tol), prm
    for row in verts:
        prm = dict(zip(names, row))
        Pel = [[control.tf([prm[f"k{i}{j}"]], [prm[f"tau{i}{j}"], 1]) for j in (1, 2)] for i in (1, 2)]
        assert np.max(_closed_loop_poles(Pel, Kp.matrix, g).real) < 0, prm
