"""The studio's model: elements against python-control, shape_from_tf, the drag helpers, the history.

Every element's value is compared with a transfer function built here from its defining formula and
evaluated by python-control; retarget is checked on the loop value it reaches.
"""
from __future__ import annotations

import cmath
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qftopt.exceptions import InputError
from qftopt.studio.elements import (ComplexPole, ComplexZero, Differentiator, Gain, Integrator, LeadLag, Notch,
                                    RealPole, RealZero, Shape, element_from_dict, gain_for, retarget,
                                    retarget_info, shape_from_dict, shape_from_tf)
from qftopt.studio.state import DesignState, History

W = np.logspace(-3, 4, 57)
S = np.concatenate([1j * W, -0.3 + 2j * W, [0.7 + 0.1j]])


def _reference(el) -> control.TransferFunction:
    """The element's transfer function from its defining formula (poles/zeros form, not DC-normalized)."""
    if isinstance(el, Gain):
        return control.tf([el.k], [1])
    if isinstance(el, RealPole):
        return control.tf([el.omega], [1, el.omega])
    if isinstance(el, RealZero):
        return control.tf([1, el.omega], [el.omega])
    if isinstance(el, ComplexPole):
        return control.tf([el.wn ** 2], [1, 2 * el.zeta * el.wn, el.wn ** 2])
    if isinstance(el, ComplexZero):
        return control.tf([1, 2 * el.zeta * el.wn, el.wn ** 2], [el.wn ** 2])
    if isinstance(el, LeadLag):
        return control.tf([el.omega_pole, el.omega_pole * el.omega_zero], [el.omega_zero, el.omega_zero * el.omega_pole])
    if isinstance(el, Notch):
        w = el.wn
        return control.tf([1, 2 * el.zeta_zero * w, w * w], [1, 2 * el.zeta_pole * w, w * w])
    if isinstance(el, Integrator):
        return control.tf([1], [1] + [0] * el.count)
    if isinstance(el, Differentiator):
        return control.tf([1] + [0] * el.count, [1])
    raise AssertionError(el)


ELEMENTS = [Gain(-3.5), Gain(2e3), RealPole(0.7), RealPole(-4.0, rhp=True), RealZero(12.0), RealZero(-0.2, rhp=True),
            ComplexPole(3.0, 0.2), ComplexPole(50.0, 1.0), ComplexPole(2.0, -0.3, rhp=True), ComplexPole(2.0, 0.0, rhp=True),
            ComplexZero(0.4, 0.7), ComplexZero(9.0, -1.0, rhp=True), LeadLag(1.0, 10.0), LeadLag(30.0, 2.0),
            Notch(5.0, 0.0, 0.5), Notch(0.8, 0.05, 1.0), Integrator(1), Integrator(3), Differentiator(2)]


@pytest.mark.parametrize("el", ELEMENTS, ids=lambda e: repr(e))
def test_element_value_and_tf_match_python_control(el):
    ref = np.asarray(_reference(el)(S), complex)
    got = el.value(S)
    assert got.shape == S.shape
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0)
    np.testing.assert_allclose(np.asarray(el.tf()(S), complex), ref, rtol=1e-12, atol=0)
    assert element_from_dict(el.to_dict()) == el


def test_shape_value_is_product_and_tf_matches():
    G = Shape((Gain(4.0), Integrator(1), RealZero(2.0), ComplexPole(30.0, 0.4), Notch(8.0, 0.1, 0.6),
               LeadLag(0.5, 0.05)))
    ref = control.tf([4.0], [1])
    for el in G.elements[1:]:
        ref = ref * _reference(el)
    np.testing.assert_allclose(G.value(S), np.asarray(ref(S), complex), rtol=1e-11)
    np.testing.assert_allclose(np.asarray(G.tf()(S), complex), np.asarray(ref(S), complex), rtol=1e-11)
    st = G.structure()
    assert G.counts() == (4, 5, 1) and (st.zeros, st.poles, st.integrators) == (4, 5, 1)
    assert (st.zero_pairs, st.pole_pairs) == (1, 2)             # the notch's two pairs and the complex pole
    # the structure's parameters reproduce the shape (a warm start maps onto it exactly)
    x = st.from_tf(G.tf())
    np.testing.assert_allclose(np.asarray(st.to_tf(x)(S), complex), G.value(S), rtol=1e-9)
    assert shape_from_dict(G.to_dict()) == G


@pytest.mark.parametrize("make, message", [
    (lambda: ComplexPole(1.0, 1.3), "complex pole pair: zeta = 1.3 is outside (0, 1]"),
    (lambda: ComplexZero(1.0, 0.0), "complex zero pair: zeta = 0 is outside (0, 1]"),
    (lambda: ComplexPole(-2.0, 0.5), "complex pole pair: wn = -2 must be > 0"),
    (lambda: RealPole(-2), "real pole: omega = -2 must be > 0"),
    (lambda: RealZero(0.0), "real zero: omega = 0 must be > 0"),
    (lambda: RealPole(2.0, rhp=True), "real pole (right half-plane): omega = 2 must be < 0"),
    (lambda: Gain(0.0), "gain: k = 0"),
    (lambda: Gain(float("inf")), "gain: k = inf must be finite"),
    (lambda: Gain(True), "gain: k must be a real number"),
    (lambda: LeadLag(3.0, 3.0), "lead/lag: omega_zero = 3 equals omega_pole"),
    (lambda: Notch(1.0, 0.5, 0.5), "notch: zeta_zero = 0.5 is outside [0, zeta_pole = 0.5)"),
    (lambda: Notch(1.0, -0.1, 0.5), "notch: zeta_zero = -0.1"),
    (lambda: Notch(1.0, 0.1, 1.5), "notch: zeta_pole = 1.5 is outside (0, 1]"),
    (lambda: Integrator(0), "integrator: count = 0 must be an integer >= 1"),
    (lambda: Integrator(1.5), "integrator: count = 1.5"),
    (lambda: Shape((RealPole(1.0),)), "a shape needs a gain as its first element"),
    (lambda: Shape((Gain(1.0), Gain(2.0))), "exactly one gain"),
    (lambda: element_from_dict({"kind": "real_pole", "omega": 1, "zeta": 2}), "real pole: unknown key(s) ['zeta']"),
    (lambda: element_from_dict({"kind": "complex_pole", "wn": 1}), "complex pole pair: missing zeta"),
    (lambda: element_from_dict({"kind": "pole"}), "unknown element kind 'pole'"),
    (lambda: element_from_dict({"kind": "real_pole", "omega": float("nan")}), "real pole: omega = nan must be finite"),
])
def test_invalid_elements_are_refused_naming_element_and_value(make, message):
    with pytest.raises(InputError) as err:
        make()
    assert message in str(err.value)


def test_shape_edits():
    G = Shape((Gain(1.0), RealPole(1.0)))
    assert G.insert(RealZero(2.0), 1)[1] == RealZero(2.0)
    assert G.remove(1) == Shape((Gain(1.0),))
    with pytest.raises(InputError, match="gain cannot be removed"):
        G.remove(0)
    with pytest.raises(InputError, match="outside 0..1"):
        G.replace(2, RealPole(3.0))
    with pytest.raises(InputError, match="exactly one gain"):
        G.replace(1, Gain(2.0))
    with pytest.raises(InputError, match="right-half-plane"):
        G.replace(1, RealPole(-1.0, rhp=True)).structure()


# ----------------------------------------------------------------------------- shape_from_tf
def _random_tf(rng: np.random.Generator, unstable: bool) -> tuple[control.TransferFunction, tuple[int, int, int]]:
    n_real_p, n_pair_p = rng.integers(0, 3), rng.integers(0, 2)
    n_int = int(rng.integers(0, 2))
    deg_p = n_real_p + 2 * n_pair_p + n_int
    max_z = deg_p
    n_real_z = int(rng.integers(0, min(2, max_z) + 1))
    n_pair_z = int(rng.integers(0, (max_z - n_real_z) // 2 + 1)) if max_z - n_real_z >= 2 else 0
    if deg_p == 0:
        n_real_p, deg_p = 1, 1

    def real_roots(n, allow_rhp):
        mags = 10 ** rng.uniform(-1, 2, n)
        sign = np.where(allow_rhp & (rng.random(n) < 0.5), 1.0, -1.0)
        return list(sign * mags)

    def pair_roots(n, allow_rhp):
        out = []
        for _ in range(n):
            wn, zeta = 10 ** rng.uniform(-1, 2), rng.uniform(0.05, 0.95)
            if allow_rhp and rng.random() < 0.5:
                zeta = -zeta
            r = wn * (-zeta + 1j * math.sqrt(1 - zeta ** 2))
            out += [r, np.conj(r)]
        return out

    poles = real_roots(n_real_p, unstable) + pair_roots(n_pair_p, unstable) + [0.0] * n_int
    zeros = real_roots(n_real_z, unstable) + pair_roots(n_pair_z, unstable)
    k = 10 ** rng.uniform(-2, 2) * (1 if rng.random() < 0.7 else -1)
    G = control.tf(k * np.real(np.poly(zeros)) if zeros else [k], np.real(np.poly(poles)))
    return G, (len(zeros), len(poles) - n_int, n_int)


@pytest.mark.parametrize("unstable", [False, True])
def test_shape_from_tf_round_trip_random(unstable):
    rng = np.random.default_rng(20261222 + unstable)
    for _ in range(200):
        G, counts = _random_tf(rng, unstable)
        sh = shape_from_tf(G)
        s = np.concatenate([1j * np.logspace(-2, 3, 40), [0.3 + 0.2j]])
        ref = np.asarray(G(s), complex)
        np.testing.assert_allclose(sh.value(s), ref, rtol=1e-8)
        np.testing.assert_allclose(np.asarray(sh.tf()(s), complex), ref, rtol=1e-8)
        assert sh.counts() == counts
        assert any(getattr(e, "rhp", False) for e in sh.elements) == bool(
            np.any(np.real(G.poles()) > 0) or np.any(np.real(G.zeros()) > 0))


def test_shape_from_tf_kinds_and_refusals():
    G = control.tf([2.0, 0.0], [1.0, 3.0, 0.0, 0.0])      # 2 s / (s^2 (s + 3)) = (2/3) / (s (s/3 + 1))
    assert shape_from_tf(G).to_dict() == [{"kind": "gain", "k": 2 / 3}, {"kind": "integrator", "count": 1},
                                          {"kind": "real_pole", "omega": 3.0}]
    washout = shape_from_tf(control.tf([1.0, 0.0], [1.0, 1.0]))
    assert isinstance(washout[1], Differentiator)
    with pytest.raises(InputError, match="improper"):
        shape_from_tf(control.tf([1.0, 0.0, 1.0], [1.0, 1.0]))
    with pytest.raises(InputError, match="continuous"):
        shape_from_tf(control.tf([1.0], [1.0, 0.5], 0.1))
    assert shape_from_tf(2.5) == Shape((Gain(2.5),))


# ----------------------------------------------------------------------------- drag helpers
P0 = control.tf([10.0], [1.0, 1.0, 0.0])        # a servo k a / (s (s + a))


def _loop(shape: Shape, w: float) -> complex:
    return complex(P0(1j * w)) * complex(shape.value(1j * w))


def test_gain_for_sets_the_magnitude_and_keeps_the_phase():
    G = Shape((Gain(-2.0), RealZero(3.0), ComplexPole(40.0, 0.3)))
    w = 2.0
    G2 = gain_for(G, complex(P0(1j * w)), -7.5, omega=w)
    L1, L2 = _loop(G, w), _loop(G2, w)
    assert 20 * math.log10(abs(L2)) == pytest.approx(-7.5, abs=1e-12)
    assert cmath.phase(L2) == pytest.approx(cmath.phase(L1), abs=1e-12)
    assert G2.gain < 0 and G2.elements[1:] == G.elements[1:]


BASE = Shape((Gain(3.0), RealZero(2.0), RealPole(30.0), ComplexPole(8.0, 0.4), ComplexZero(1.5, 0.6),
              LeadLag(0.3, 0.03), Notch(20.0, 0.05, 0.5), Integrator(1), RealPole(-5.0, rhp=True)))


def _perturbed(el, rng):
    f = lambda: 10 ** rng.uniform(-0.6, 0.6)         # noqa: E731
    if isinstance(el, (RealPole, RealZero)):
        return type(el)(el.omega * f(), rhp=el.rhp)
    if isinstance(el, (ComplexPole, ComplexZero)):
        return type(el)(el.wn * f(), rng.uniform(0.05, 1.0), rhp=el.rhp)
    if isinstance(el, LeadLag):
        return LeadLag(el.omega_zero * f(), el.omega_pole * f())
    if isinstance(el, Notch):
        zp = rng.uniform(0.1, 1.0)
        return Notch(el.wn, zp * rng.uniform(0, 0.9), zp)
    return el


@pytest.mark.parametrize("index", range(len(BASE)))
def test_retarget_reaches_reachable_targets(index):
    """A target made by another value of the element's parameters (and, where the gain compensates, of the
    gain) is reached to 1e-6."""
    rng = np.random.default_rng(index)
    el = BASE[index]
    gain_free = not isinstance(el, (LeadLag, Notch))   # their exact solve keeps the gain: targets with it fixed
    for _ in range(25):
        w = float(10 ** rng.uniform(-1.5, 2))
        new = _perturbed(el, rng)
        k = BASE.gain * (10 ** rng.uniform(-1, 1) if gain_free else 1.0)
        target_shape = BASE.replace(index, new).with_gain(k) if index else BASE.with_gain(k)
        Lt = _loop(target_shape, w)
        r = retarget_info(BASE, index, w, Lt, P0_value=complex(P0(1j * w)))
        if isinstance(el, (Gain, Integrator)):
            assert r.status == "exact"                      # only the magnitude asked: the gain does it
        else:
            assert r.status == "exact", r.message
        assert abs(_loop(r.shape, w) - Lt) <= 1e-6 * abs(Lt)
        assert r.shape.elements[1:index] == BASE.elements[1:index]
        assert r.shape.elements[index + 1:] == BASE.elements[index + 1:]
        assert retarget(BASE, index, w, Lt, P0_value=complex(P0(1j * w))) == r.shape


def test_retarget_leadlag_fallback_and_pair_fallback_reach_with_the_gain():
    rng = np.random.default_rng(7)
    for index in (3, 4, 5):
        el = BASE[index]
        for _ in range(20):
            w = float(10 ** rng.uniform(-1, 1.5))
            new = (LeadLag(el.omega_zero * 10 ** rng.uniform(-0.5, 0.5), el.omega_pole) if index == 5
                   else type(el)(el.wn * 10 ** rng.uniform(-0.5, 0.5), el.zeta))
            Lt = _loop(BASE.replace(index, new).with_gain(BASE.gain * 10 ** rng.uniform(-1, 1)), w)
            r = retarget_info(BASE, index, w, Lt, P0_value=complex(P0(1j * w)))
            assert r.status == "exact" and abs(r.achieved - Lt) <= 1e-6 * abs(Lt)


def test_retarget_clamps_out_of_reach_and_says_so():
    w = 1.0
    P = complex(P0(1j * w))
    L0 = _loop(BASE, w)
    # a real pole cannot add phase lead: ask it for +60 deg
    r = retarget_info(BASE, 2, w, L0 * cmath.exp(1j * math.radians(60)), P0_value=P)
    assert r.status == "clamped" and "real pole" in r.message and "clamped" in r.message
    assert isinstance(r.shape[2], RealPole) and r.shape[2].omega > 0
    assert abs(r.achieved) == pytest.approx(abs(L0), rel=1e-12)         # the gain still matches the magnitude
    # its most lead is reached by moving it out to the upper limit: the factor's phase -> ~0
    assert r.shape[2].omega == pytest.approx(w * 1e4, rel=1e-9)
    # a gain moves the magnitude only
    r = retarget_info(BASE, 0, w, 2 * L0 * cmath.exp(0.5j), P0_value=P)
    assert r.status == "magnitude only" and abs(r.achieved) == pytest.approx(2 * abs(L0), rel=1e-12)
    assert cmath.phase(r.achieved) == pytest.approx(cmath.phase(L0), abs=1e-12)
    # a complex pole pair keeps zeta in range when the exact solution would need zeta > 1
    r = retarget_info(BASE, 3, 8.0, _loop(BASE, 8.0) * cmath.exp(-3.1j), P0_value=complex(P0(8j)))
    assert 0 < r.shape[3].zeta <= 1
    # the right-half-plane pole stays one
    r = retarget_info(BASE, 8, 2.0, _loop(BASE, 2.0) * cmath.exp(0.2j), P0_value=complex(P0(2j)))
    assert r.shape[8].rhp and r.shape[8].omega < 0 and r.status == "exact"


# ----------------------------------------------------------------------------- history
OPS = st.lists(st.one_of(st.tuples(st.just("edit"), st.floats(0.5, 100.0)), st.just(("undo",)), st.just(("redo",)),
                         st.tuples(st.just("noop"))), max_size=60)


@settings(max_examples=200, deadline=None)
@given(ops=OPS, depth=st.integers(1, 8))
def test_history_matches_a_list_model(ops, depth):
    h = History(DesignState(Shape((Gain(1.0),)), None, 0), max_depth=depth)
    model, pos = [1.0], 0
    handed: list[int] = [0]
    for op in ops:
        if op[0] == "edit":
            before = h.current
            s = h.edit(controller=Shape((Gain(op[1]),)), label="k")
            if op[1] == model[pos]:
                assert s is before
                continue
            assert s.version > max(handed)
            handed.append(s.version)
            model = model[: pos + 1] + [op[1]]
            model = model[-depth:]
            pos = len(model) - 1
        elif op[0] == "noop":
            s = h.edit(controller=h.current.controller)
            assert s is h.current
        elif op[0] == "undo":
            if pos == 0:
                assert not h.can_undo
                with pytest.raises(InputError, match="nothing to undo"):
                    h.undo()
            else:
                pos -= 1
                assert h.undo().controller.gain == model[pos]
        else:
            if pos == len(model) - 1:
                assert not h.can_redo
                with pytest.raises(InputError, match="nothing to redo"):
                    h.redo()
            else:
                pos += 1
                assert h.redo().controller.gain == model[pos]
        assert [x.controller.gain for x in h.states()] == model
        assert h.position == pos and h.current.controller.gain == model[pos]
        assert h.can_undo == (pos > 0) and h.can_redo == (pos < len(model) - 1)
        versions = [x.version for x in h.states()]
        assert versions == sorted(set(versions))


def test_history_refuses_old_versions_and_keeps_prefilter():
    F = Shape((Gain(1.0), RealPole(4.0)))
    h = History(DesignState(Shape((Gain(1.0),)), F, 5))
    s = h.edit(controller=Shape((Gain(2.0),)))
    assert s.prefilter == F and s.version == 6
    assert h.edit(prefilter=None).prefilter is None
    with pytest.raises(InputError, match="not above the last version"):
        h.push(DesignState(Shape((Gain(9.0),)), None, 6))
    _ = h.undo()
    _ = h.undo()
    s = h.push(h.new_state(controller=Shape((Gain(3.0),))))
    assert s.version == 8 and not h.can_redo and len(h) == 2


@settings(max_examples=300, deadline=None)
@given(index=st.integers(0, len(BASE) - 1), log_w=st.floats(-2.0, 3.0), gain_db=st.floats(-60.0, 60.0),
       phase_deg=st.floats(-179.9, 180.0))
def test_retarget_any_target_gives_a_valid_shape_at_the_target_magnitude(index, log_w, gain_db, phase_deg):
    """Whatever the pointer, the new shape is valid (it was constructed), only element `index` and the gain
    changed, the loop's magnitude is the target's (the gain compensates), and "exact" means exact."""
    w = 10.0 ** log_w
    P = complex(P0(1j * w))
    Lt = _loop(BASE, w) * 10 ** (gain_db / 20) * cmath.exp(1j * math.radians(phase_deg))
    r = retarget_info(BASE, index, w, Lt, P0_value=P)
    assert r.status in ("exact", "clamped", "magnitude only") and r.message
    assert abs(abs(_loop(r.shape, w)) / abs(Lt) - 1) <= 1e-9
    assert abs(r.achieved - _loop(r.shape, w)) <= 1e-12 * abs(Lt)
    if r.status == "exact":
        assert abs(r.achieved - Lt) <= 1e-9 * abs(Lt)
    for i, (a, b) in enumerate(zip(BASE.elements, r.shape.elements, strict=True)):
        if i not in (0, index):
            assert a == b
        assert type(a) is type(b) and getattr(a, "rhp", False) == getattr(b, "rhp", False)
