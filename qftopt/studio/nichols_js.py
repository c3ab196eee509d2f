"""The browser side of the live redraw: the elements' responses in JavaScript and the drag callbacks.

The nominal plant's response is sent once (``p0`` source: ``omega``, ``mag_db``, ``phase_deg``);
while the pointer moves, the browser recomputes ``L0(j omega) = G(j omega) P0(j omega)`` from the
element parameters (``elements`` source: ``kind``, ``p1``, ``p2``, ``p3``) with exactly the
formulas of :mod:`qftopt.studio.elements` (DC-normalized factors, ``G = k prod(factors)``), and
redraws the loop, its markers and the pole-zero map.  Nothing is sent to the server while
dragging: Bokeh's ``PointDrawTool`` syncs its source at the release only, and the Python side
then computes the authoritative new controller (:func:`elements.gain_for`,
:func:`elements.retarget`, or the dragged root), pushes a new state and verifies it.

The parameters ``p1, p2, p3`` of each kind are in the order of :data:`PARAMS`.  The elements are
evaluated at ``s = j nu`` with ``nu`` the ``p0`` (and ``T``) source's column of that name: the
frequency itself for a continuous problem, the w' frequency ``warp(omega, T)`` for a sampled one
(whose elements are factors in w').
The phase of ``G`` is the sum of the factors' phases (each continuous); the loop's phase is
shifted by the multiple of 360 degrees that keeps it on the branch of the loop last drawn by
the server (:func:`qftopt.templates.loop_response`).
"""
from __future__ import annotations

from typing import Any

__all__ = ["PARAMS", "ELEMENT_JS", "marker_drag_callback", "pz_drag_callback", "prefilter_pz_callback",
           "prefilter_marker_callback"]

#: Parameter names of each element kind, in the order of the ``p1, p2, p3`` columns.
PARAMS: dict[str, tuple[str, ...]] = {
    "gain": ("k",),
    "real_pole": ("omega",),
    "real_zero": ("omega",),
    "complex_pole": ("wn", "zeta"),
    "complex_zero": ("wn", "zeta"),
    "lead_lag": ("omega_zero", "omega_pole"),
    "notch": ("wn", "zeta_zero", "zeta_pole"),
    "integrator": ("count",),
    "differentiator": ("count",),
}

#: Shared JavaScript: element responses (dB, deg), the loop recomputation, roots for the pole-zero map.
ELEMENT_JS = r"""
function qs_first(w, om) {          // (s/om + 1) at s = j w: [dB, deg]
  const r = w / om;
  return [10 * Math.log10(1 + r * r), Math.atan2(r, 1) * 180 / Math.PI];
}
function qs_second(w, wn, z) {      // (s^2/wn^2 + 2 z s/wn + 1) at s = j w
  const r = w / wn, re = 1 - r * r, im = 2 * z * r;
  return [10 * Math.log10(re * re + im * im), Math.atan2(im, re) * 180 / Math.PI];
}
function qs_element(kind, p1, p2, p3, w) {
  let a, b;
  switch (kind) {
    case "gain": return [20 * Math.log10(Math.abs(p1)), p1 < 0 ? -180 : 0];
    case "real_pole": a = qs_first(w, p1); return [-a[0], -a[1]];
    case "real_zero": return qs_first(w, p1);
    case "complex_pole": a = qs_second(w, p1, p2); return [-a[0], -a[1]];
    case "complex_zero": return qs_second(w, p1, p2);
    case "lead_lag": a = qs_first(w, p1); b = qs_first(w, p2); return [a[0] - b[0], a[1] - b[1]];
    case "notch": a = qs_second(w, p1, p2); b = qs_second(w, p1, p3); return [a[0] - b[0], a[1] - b[1]];
    case "integrator": return [-20 * p1 * Math.log10(w), -90 * p1];
    case "differentiator": return [20 * p1 * Math.log10(w), 90 * p1];
  }
  return [0, 0];
}
function qs_controller(el, w, skip, alt) {   // G(j w) [dB, deg]; element `skip` replaced by `alt` params
  let m = 0, p = 0;
  const kind = el.data.kind;
  for (let i = 0; i < kind.length; i++) {
    const q = (i === skip) ? alt : [el.data.p1[i], el.data.p2[i], el.data.p3[i]];
    const v = qs_element(kind[i], q[0], q[1], q[2], w);
    m += v[0]; p += v[1];
  }
  return [m, p];
}
function qs_redraw(p0, el, loop, markers, emit) {
  const om = p0.data.omega, nu = p0.data.nu, pm = p0.data.mag_db, pp = p0.data.phase_deg;
  const n = om.length, x = new Array(n), y = new Array(n);
  for (let i = 0; i < n; i++) {
    const g = qs_controller(el, nu[i], -1, null);
    y[i] = pm[i] + g[0]; x[i] = pp[i] + g[1];
  }
  const lx = loop.data.x, ly = loop.data.y;      // in place: nothing is sent to the server
  const shift = (lx.length === n) ? 360 * Math.round((lx[0] - x[0]) / 360) : 0;
  for (let i = 0; i < n; i++) {
    lx[i] = x[i] + shift; ly[i] = Math.min(1e3, Math.max(-1e3, y[i]));
  }
  loop.change.emit();
  const mw = markers.data.omega;
  for (let j = 0; j < mw.length; j++) {
    let best = 0;
    for (let i = 1; i < n; i++) if (Math.abs(om[i] - mw[j]) < Math.abs(om[best] - mw[j])) best = i;
    markers.data.x[j] = lx[best]; markers.data.y[j] = ly[best];
  }
  if (emit) markers.change.emit();
  return shift;
}
function qs_move_root(el, pz, j) {    // element of root j follows its new position; false: not movable
  const i = pz.data.element[j];
  const kind = el.data.kind[i];
  const x = pz.data.x[j], y = pz.data.y[j];
  const tiny = 1e-6;
  const r = Math.max(Math.hypot(x, y), tiny);
  const wnew = Math.max(-x, tiny);
  const what = pz.data.what[j];
  const rhp = el.data.rhp[i];                   // a right-half-plane root (from a loaded design) stays there
  if (kind === "real_pole" || kind === "real_zero") el.data.p1[i] = rhp ? Math.min(-x, -tiny) : wnew;
  else if (kind === "lead_lag") { if (what === "zero") el.data.p1[i] = wnew; else el.data.p2[i] = wnew; }
  else if (kind === "complex_pole" || kind === "complex_zero") {
    el.data.p1[i] = r;
    el.data.p2[i] = rhp ? Math.min(0, Math.max(-x / r, -1)) : Math.min(1, Math.max(-x / r, 1e-3));
  } else if (kind === "notch") {
    el.data.p1[i] = r;
    const z = Math.min(1, Math.max(-x / r, 0));
    if (what === "zero") el.data.p2[i] = Math.min(z, el.data.p3[i] * 0.999);
    else el.data.p3[i] = Math.max(z, el.data.p2[i] * 1.001, 1e-3);
  } else return false;
  return true;
}
function qs_keep_root(el, pz, j, keep) {      // the dragged root under the pointer (real roots on the axis)
  const kind = el.data.kind[pz.data.element[j]];
  pz.data.x[j] = keep[0];
  pz.data.y[j] = (kind === "real_pole" || kind === "real_zero" || kind === "lead_lag") ? 0 : keep[1];
  for (let q = 0; q < pz.data.drag.length; q++) pz.data.drag[q] = (q === j) ? 1 : 0;
}
function qs_table(el, table) {     // the element table follows at most every 100 ms (a grid redraw is costly)
  const now = performance.now();
  if (window.qs_table_t == null || now - window.qs_table_t > 100) {
    window.qs_table_t = now;
    el.change.emit();
    if (table != null) table.view.change.emit();   // the DataTable redraws its cells on its view's change only
  }
}
function qs_roots(el, pz, emit = true) {   // pole-zero map from the elements, in place (same roots, moved)
  const X = [], Y = [], E = [], W = [], M = [];
  const push = (i, what, re, im) => { X.push(re); Y.push(im); E.push(i); W.push(what); M.push(what === "pole" ? "x" : "circle"); };
  const pair = (i, what, wn, z) => {
    const re = -z * wn, im = wn * Math.sqrt(Math.max(0, 1 - z * z));
    push(i, what, re, im); push(i, what, re, -im);
  };
  const d = el.data;
  for (let i = 0; i < d.kind.length; i++) {
    const k = d.kind[i], a = d.p1[i], b = d.p2[i], c = d.p3[i];
    if (k === "real_pole") push(i, "pole", -a, 0);
    else if (k === "real_zero") push(i, "zero", -a, 0);
    else if (k === "complex_pole") pair(i, "pole", a, b);
    else if (k === "complex_zero") pair(i, "zero", a, b);
    else if (k === "lead_lag") { push(i, "zero", -a, 0); push(i, "pole", -b, 0); }
    else if (k === "notch") { pair(i, "zero", a, b); pair(i, "pole", a, c); }
    else if (k === "integrator") for (let j = 0; j < a; j++) push(i, "pole", 0, 0);
  }
  if (X.length === pz.data.x.length) {
    for (let i = 0; i < X.length; i++) { pz.data.x[i] = X[i]; pz.data.y[i] = Y[i]; }
    if (emit) pz.change.emit();
  }
}
"""

_MARKER_DRAG = r"""
// CustomJS callbacks run asynchronously: our own redraws of this source call us again later, and are
// recognized by the dragged marker being where we put it
const sel = markers.selected.indices;
if (sel.length === 0) {                        // not a drag (a push from the server, a redraw): the end of one
  window.qs_drag = null;
  if (hover != null && !hover.active) hover.active = true;
  return;
}
if (hover != null && hover.active) hover.active = false;   // no hit-testing of the loop while dragging
const j = sel[0];
// the pointer: the tool adds each move to the marker, which we put back on the loop after every move
let st = window.qs_drag;
if (st != null && st.j === j && markers.data.x[j] === st.sx && markers.data.y[j] === st.sy) return;
if (st == null || st.j !== j) st = {j: j, tx: markers.data.x[j], ty: markers.data.y[j], sx: markers.data.x[j], sy: markers.data.y[j]};
st.tx += markers.data.x[j] - st.sx; st.ty += markers.data.y[j] - st.sy;
const tx = st.tx, ty = st.ty;
// where the loop is now at w (before this move)
let best = 0;
const om = p0.data.omega, mw = markers.data.omega[j];
for (let i = 1; i < om.length; i++) if (Math.abs(om[i] - mw) < Math.abs(om[best] - mw)) best = i;
const w = p0.data.nu[best];                    // the elements' frequency there (w' for a sampled loop)
const g = qs_controller(el, w, -1, null);
const shift = 360 * Math.round((loop.data.x[best] - (p0.data.phase_deg[best] + g[1])) / 360);
const P0m = p0.data.mag_db[best], P0p = p0.data.phase_deg[best] + shift;
const esel = el.selected.indices;
const idx = (esel.length > 0 && el.data.kind[esel[0]] !== "gain" && el.data.kind[esel[0]] !== "integrator")
            ? esel[0] : -1;
if (idx < 0) {                                 // vertical drag: the gain
  const gi = el.data.kind.indexOf("gain");
  const k = el.data.p1[gi];
  el.data.p1[gi] = k * Math.pow(10, (ty - (P0m + g[0])) / 20);
} else {                                       // the selected element moves L0(j w) towards the pointer
  const kind = el.data.kind[idx];
  const q = [el.data.p1[idx], el.data.p2[idx], el.data.p3[idx]];
  const names = params[kind];
  // as elements.retarget: the element's parameters for the target (the phase only for a real root),
  // then the gain takes the remaining magnitude
  const phase_only = (kind === "real_pole" || kind === "real_zero");
  const cost = (qq) => {
    const v = qs_controller(el, w, idx, qq);
    const dm = phase_only ? 0 : P0m + v[0] - ty, dp = (P0p + v[1] - tx) / 5;   // 5 deg weigh like 1 dB
    return dm * dm + dp * dp;
  };
  for (let round = 0; round < 4; round++) {
    for (let a = 0; a < names.length; a++) {
      const isz = names[a].startsWith("zeta");
      let lo = isz ? Math.log(1e-3) : Math.log(q[a]) - Math.log(100), hi = isz ? 0 : Math.log(q[a]) + Math.log(100);
      if (kind === "notch" && a === 1) hi = Math.log(Math.max(1e-3, q[2] * 0.999));
      if (kind === "notch" && a === 2) lo = Math.log(Math.min(1, Math.max(q[1] * 1.001, 1e-3)));
      for (let it = 0; it < 40; it++) {            // golden section on log(parameter)
        const m1 = hi - 0.618 * (hi - lo), m2 = lo + 0.618 * (hi - lo);
        const c1 = q.slice(), c2 = q.slice();
        c1[a] = Math.exp(m1); c2[a] = Math.exp(m2);
        if (cost(c1) < cost(c2)) hi = m2; else lo = m1;
      }
      q[a] = Math.exp(0.5 * (lo + hi));
    }
  }
  el.data.p1[idx] = q[0]; el.data.p2[idx] = q[1]; el.data.p3[idx] = q[2];
  const gi = el.data.kind.indexOf("gain");
  const v = qs_controller(el, w, -1, null);
  el.data.p1[gi] = el.data.p1[gi] * Math.pow(10, (ty - (P0m + v[0])) / 20);
}
qs_redraw(p0, el, loop, markers, false);
st.sx = markers.data.x[j]; st.sy = markers.data.y[j];
window.qs_drag = st;
// what the server reads at the release: which marker, and the pointer
for (let i = 0; i < markers.data.drag.length; i++) markers.data.drag[i] = (i === j) ? 1 : 0;
markers.data.tx[j] = tx; markers.data.ty[j] = ty;
qs_table(el, typeof table === 'undefined' ? null : table); markers.change.emit(); qs_roots(el, pz);
if (window.qs_perf) window.qs_perf.push(performance.now());
"""

_PZ_DRAG = r"""
const hv = (typeof hover === 'undefined') ? null : hover;   // the map's HoverTool (absent: none)
const sel = pz.selected.indices;
if (sel.length === 0) {                         // not a drag: the end of one
  window.qs_pzdrag = null;
  if (hv != null && !hv.active) hv.active = true;
  return;
}
if (hv != null && hv.active) hv.active = false;   // no tooltip following the dragged root
const j = sel[0];
const last = window.qs_pzdrag;                  // our own redraw (callbacks run asynchronously)
if (last != null && last.j === j && pz.data.x[j] === last.x && pz.data.y[j] === last.y) return;
const keep = [pz.data.x[j], pz.data.y[j]];     // the dragged point stays under the pointer
if (!qs_move_root(el, pz, j)) return;           // gain, integrator: not dragged here
qs_redraw(p0, el, loop, markers, true);
qs_roots(el, pz, false);
qs_keep_root(el, pz, j, keep);
window.qs_pzdrag = {j: j, x: pz.data.x[j], y: pz.data.y[j]};
qs_table(el, typeof table === 'undefined' ? null : table); pz.change.emit();
if (window.qs_perf) window.qs_perf.push(performance.now());
"""

_FPZ_DRAG = r"""
const hv = (typeof hover === 'undefined') ? null : hover;   // the map's HoverTool (absent: none)
const sel = pz.selected.indices;
if (sel.length === 0) {
  window.qs_fpzdrag = null;
  if (hv != null && !hv.active) hv.active = true;
  return;
}
if (hv != null && hv.active) hv.active = false;
const j = sel[0];
const last = window.qs_fpzdrag;
if (last != null && last.j === j && pz.data.x[j] === last.x && pz.data.y[j] === last.y) return;
const keep = [pz.data.x[j], pz.data.y[j]];
if (!qs_move_root(el, pz, j)) return;
// |F T| over the plants: F is common to them, so its envelope is the |T| envelope shifted by |F| (dB)
const nu = T.data.nu;
for (let i = 0; i < nu.length; i++) {
  const f = qs_controller(el, nu[i], -1, null)[0];
  ft.data.max[i] = T.data.max[i] + f; ft.data.min[i] = T.data.min[i] + f;
}
ft.change.emit();
qs_roots(el, pz, false);
qs_keep_root(el, pz, j, keep);
window.qs_fpzdrag = {j: j, x: pz.data.x[j], y: pz.data.y[j]};
qs_table(el, typeof table === 'undefined' ? null : table); pz.change.emit();
"""


_FMARKER_DRAG = r"""
// a marker of the prefilter's Bode view rides on max |F T| at its design frequency: a vertical drag is
// F's gain, which shifts the whole |F T| band (F is common to the plants) and every marker with it
const sel = markers.selected.indices;
if (sel.length === 0) { window.qs_fmdrag = null; return; }
const j = sel[0];
let st = window.qs_fmdrag;
if (st != null && st.j === j && markers.data.x[j] === st.sx && markers.data.y[j] === st.sy) return;
if (st == null || st.j !== j) st = {j: j, sx: markers.data.omega[j], sy: markers.data.ty[j]};
const d = markers.data.y[j] - st.sy;           // this move, in dB
const gi = el.data.kind.indexOf("gain");
if (gi >= 0) el.data.p1[gi] = el.data.p1[gi] * Math.pow(10, d / 20);
for (let i = 0; i < ft.data.max.length; i++) { ft.data.max[i] += d; ft.data.min[i] += d; }
for (let q = 0; q < markers.data.y.length; q++) {
  if (q !== j) markers.data.y[q] += d;
  markers.data.x[q] = markers.data.omega[q];
  markers.data.ty[q] = markers.data.y[q];
  markers.data.drag[q] = (q === j) ? 1 : 0;
}
st.sx = markers.data.x[j]; st.sy = markers.data.y[j];
window.qs_fmdrag = st;
ft.change.emit();
qs_table(el, typeof table === 'undefined' ? null : table); markers.change.emit();
"""


def _args(sources: dict[str, Any], table: Any = None) -> dict[str, Any]:
    return {"p0": sources["p0"], "el": sources["elements"], "loop": sources["loop"], "markers": sources["markers"],
            "pz": sources["pz"], "table": table}


def marker_drag_callback(sources: dict[str, Any], hover: Any = None, table: Any = None) -> Any:
    """The ``CustomJS`` run on every move of a loop marker (connect to the markers source's ``change``);
    ``hover`` (the chart's HoverTool) is switched off while a marker is dragged."""
    from bokeh.models import CustomJS

    return CustomJS(args={**_args(sources, table), "params": {k: list(v) for k, v in PARAMS.items()}, "hover": hover},
                    code=ELEMENT_JS + _MARKER_DRAG)


def pz_drag_callback(sources: dict[str, Any], table: Any = None, hover: Any = None) -> Any:
    """The ``CustomJS`` run on every move of a pole or zero (connect to the pole-zero source's ``change``);
    ``hover`` (the map's HoverTool) is switched off while a root is dragged: its tooltip, re-placed on
    every move, cost about a seventh of the page's time in a drag (Chromium profile)."""
    from bokeh.models import CustomJS

    return CustomJS(args={**_args(sources, table), "hover": hover}, code=ELEMENT_JS + _PZ_DRAG)


def prefilter_pz_callback(sources: dict[str, Any], table: Any = None, hover: Any = None) -> Any:
    """The ``CustomJS`` run on every move of a prefilter pole or zero: F's table and the |F T| band
    follow (connect to the prefilter's pole-zero source's ``change``)."""
    from bokeh.models import CustomJS

    return CustomJS(args={"el": sources["prefilter"], "pz": sources["fpz"], "T": sources["T"], "ft": sources["ft"],
                          "table": table, "hover": hover},
                    code=ELEMENT_JS + _FPZ_DRAG)


def prefilter_marker_callback(sources: dict[str, Any], table: Any = None) -> Any:
    """The ``CustomJS`` run on every move of a marker of the prefilter's Bode view (connect to the
    ``fmarkers`` source's ``change``): F's gain, the ``|F T|`` band and the markers follow."""
    from bokeh.models import CustomJS

    return CustomJS(args={"el": sources["prefilter"], "markers": sources["fmarkers"], "ft": sources["ft"],
                          "table": table},
                    code=ELEMENT_JS + _FMARKER_DRAG)
