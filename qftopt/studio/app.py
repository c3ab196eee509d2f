"""The studio's page for one design session: state, Bokeh sources, widgets and their callbacks.

:class:`Studio` holds one problem and one design history.  It owns the Bokeh data sources the
browser draws from (the nominal plant's response, sent once; the elements; the loop and its
markers; the pole-zero map; the bounds) and the Python side of every interaction:

* a typed edit of the element table is validated (:func:`elements.element_from_dict`); a refused
  value leaves the design as it was and shows the message in ``qs-message``;
* a released drag (a loop marker: :func:`elements.gain_for`, or :func:`elements.retarget_info`
  for the selected element; a pole or zero on the pole-zero map) becomes a new state;
* every new state is pushed on the :class:`~qftopt.studio.state.History` and verified (debounced)
  in the session's :class:`~qftopt.studio.jobs.JobRunner` with :func:`qftopt.verify` and
  :func:`qftopt.synthesis.diagnostics.design_warnings`; a result is shown only while its tag is
  the version shown (else it is discarded as stale), the badge says "verifying vN" meanwhile;
* "Optimize from here" (:func:`qftopt.synthesize` warm-started from the current controller), the
  order sweep (:func:`qftopt.order_sweep`) and "design prefilter"
  (:func:`qftopt.synthesize_prefilter`) run in the same runner, with progress and cancel;
* save and load go through :mod:`qftopt.studio.files`.

Nothing here computes QFT quantities: bounds, loops, verification, synthesis and the family's
responses all come from the library (see :mod:`qftopt.studio.views` for the drawing data).

A sampled problem (``[design] sample_time = T``) is shaped in z: the loop is ``L0 = G P0`` at
``z = exp(j omega T)`` up to ``pi/T``; the elements are the DC-normalized factors of G in the w' plane
(as ``ControllerStructure(dt=T)`` has them), evaluated at ``nu = warp(omega, T)`` and mapped to the
discrete controller by :func:`qftopt.wplane.tf_from_w` (:meth:`Studio.tf`, :meth:`Studio.shape_of`);
the optimizer, the sweep and the prefilter design work on the sampled family (discrete structures, F in
z designed in w' by :func:`qftopt.synthesize_prefilter`).

Examples
--------
>>> import qftopt as qft
>>> from qftopt.studio.app import Studio
>>> st = Studio(qft.examples.load("benchmark_ex2"), verify_on_start=False)
>>> st.state.version, st.sources["loop"].data["x"][:1] == st.loop_now()["x"][:1]
(0, True)
"""
from __future__ import annotations

import dataclasses
import html
import json
import math
import logging
import threading
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..exceptions import InputError, QFTError
from . import views
from .elements import (ELEMENT_KINDS, ComplexPole, ComplexZero, Differentiator, Gain, Integrator, LeadLag, Notch,
                       RealPole, RealZero, Shape, element_from_dict, gain_for, retarget_info, shape_from_tf)
from .nichols_js import PARAMS
from .state import DesignState, History

_log = logging.getLogger(__name__)

__all__ = ["Studio", "badge_text", "verification_html", "shape_columns", "DEFAULT_ORDERS"]

#: The order sweep's default structures.
DEFAULT_ORDERS = "0/1,1/1,1/2,2/2,2/3"
_NAMES = {"k": "k", "omega": "ω", "wn": "ωn", "zeta": "ζ", "omega_zero": "ωz", "omega_pole": "ωp",
          "zeta_zero": "ζz", "zeta_pole": "ζp", "count": "n"}
_KIND_CHOICES = [k for k in ELEMENT_KINDS if k != "gain"]


def badge_text(verification: Any, version: int) -> str:
    """The verification badge: ``PASS``/``FAIL``, the state version, the worst spec with its
    frequency, plant and margin (dB), and closed-loop stability.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> plant = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
    >>> v = qft.verify(plant, [qft.RobustStability(1.3)], control.tf([0.5], [1]), design_omega=[0.1, 1, 10])
    >>> badge_text(v, 4).split(" ")[:2]
    ['PASS', 'v4:']
    """
    rows = [c for c in verification.specs if not math.isnan(c.worst_margin_db)]
    head = f"{'PASS' if verification.success else 'FAIL'} v{version}:"
    if rows:
        c = max(rows, key=lambda r: r.worst_margin_db)
        where = c.worst.describe() if c.worst is not None else f"at omega = {c.at_omega:.5g} rad/s (plant {c.at_plant})"
        head += f" worst {c.kind} margin {c.worst_margin_db:+.6f} dB {where}"
    if verification.stable is False:
        n = len(verification.unstable_plants)
        head += f"; closed loop UNSTABLE ({n} plant{'s' if n != 1 else ''} of the checked set)" if n else \
            "; closed loop UNSTABLE"
    elif verification.stable is None:
        head += "; stability undecided for some plants"
    else:
        head += "; every closed loop stable"
    return head


def verification_html(v: Any) -> str:
    """The verification as an HTML table (one row per spec, as ``qftopt verify`` prints it), the
    margins at the design frequencies, stability and the one-sentence verdict.

    Examples
    --------
    >>> import control, qftopt as qft
    >>> plant = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 2)})
    >>> v = qft.verify(plant, [qft.RobustStability(1.3)], control.tf([0.5], [1]), design_omega=[0.1, 1, 10])
    >>> "<table" in verification_html(v)
    True
    """
    e = html.escape
    head = ("<tr><th>spec</th><th>band (rad/s)</th><th>worst margin (dB)</th><th>at ω (rad/s)</th>"
            "<th>plant</th><th>band violated</th><th>verdict</th></tr>")
    rows = []
    for c in v.specs:
        who = c.worst.describe() if c.worst is not None else f"plant {c.at_plant}"
        rows.append(f"<tr><td>{e(c.description)}</td><td>[{c.band[0]:.4g}, {c.band[1]:.4g}]</td>"
                    f"<td style='text-align:right'>{c.worst_margin_db:.4f}</td><td>{c.at_omega:.5g}</td>"
                    f"<td>{e(who)}</td><td>{100 * c.violated_fraction:.1f}%</td>"
                    f"<td><b>{'ok' if c.ok else 'VIOLATED'}</b></td></tr>")
    dw = sorted({float(w) for c in v.specs for w in c.design_margins_db})
    dm = "<tr><th>spec</th>" + "".join(f"<th>{w:g}</th>" for w in dw) + "</tr>"
    for c in v.specs:
        dm += f"<tr><td>{e(c.kind)}</td>" + "".join(
            f"<td style='text-align:right'>{c.design_margins_db[w]:.3f}</td>" if w in c.design_margins_db
            else "<td></td>" for w in dw) + "</tr>"
    stab = {True: "every closed loop checked is stable", False: "UNSTABLE",
            None: "stability undecided for some plants"}[v.stable]
    style = "border-collapse:collapse;font-size:12px"
    return (f"<table class='qs-spec-rows' border='1' cellpadding='3' style='{style}'>{head}{''.join(rows)}</table>"
            f"<p>Margin (dB, worst over plants) at the design frequencies:</p>"
            f"<table border='1' cellpadding='3' style='{style}'>{dm}</table>"
            f"<p>Closed-loop stability over {v.n_plants} plants: {stab}. {e(v.message)}</p>")


def _row_dict(data: dict[str, list], i: int) -> dict[str, Any]:
    kind = data["kind"][i]
    d: dict[str, Any] = {"kind": kind}
    for n, col in zip(PARAMS[kind], ("p1", "p2", "p3")):
        v = data[col][i]
        if v is None or (isinstance(v, float) and math.isnan(v)):
            raise InputError(f"element {i} ({kind.replace('_', ' ')}): {n} is empty")
        d[n] = int(round(float(v))) if n == "count" else float(v)
    if data["rhp"][i]:
        d["rhp"] = True
    return d


def shape_columns(shape: Shape | None) -> dict[str, list]:
    """The element table's columns (``kind``, ``label``, ``names``, ``p1..p3``, ``rhp``) of a shape.

    Examples
    --------
    >>> shape_columns(Shape((Gain(2.0), ComplexPole(3.0, 0.5))))["p2"][1]
    0.5
    """
    cols: dict[str, list] = {"index": [], "kind": [], "label": [], "names": [], "p1": [], "p2": [], "p3": [],
                             "rhp": []}
    for i, e in enumerate(shape.elements if shape is not None else ()):
        d = e.to_dict()
        names = PARAMS[e.kind]
        vals = [float(d[n]) for n in names] + [math.nan] * (3 - len(names))
        cols["index"].append(i)
        cols["kind"].append(e.kind)
        cols["label"].append(type(e).label + (" (RHP)" if d.get("rhp") else ""))
        cols["names"].append(", ".join(_NAMES[n] for n in names))
        for c, v in zip(("p1", "p2", "p3"), vals):
            cols[c].append(v)
        cols["rhp"].append(bool(d.get("rhp", False)))
    return cols


def _roots(shape: Shape) -> list[tuple[int, str, complex]]:
    """Roots of every factor (element index, pole/zero, root), for the pole-zero map: zeros before
    poles, the upper root of a pair first (the order the browser redraws them in)."""
    out: list[tuple[int, str, complex]] = []
    for i, e in enumerate(shape.elements):
        n, d = e.num_den()
        for what, coefs in (("zero", n), ("pole", d)):
            roots = np.roots(np.asarray(coefs, float)) if len(coefs) > 1 else np.zeros(0, complex)
            for r in sorted(roots, key=lambda z: -z.imag):
                out.append((i, what, complex(r)))
    return out


def _same_problem(a: Any, b: Any) -> bool:
    """Whether two problems are the same design problem (plant, frequencies, specs; whatever their
    controller or prefilter tables)."""
    if a is b:
        return True
    if a is None or b is None:
        return False
    from ..io import to_jsonable

    def key(p: Any) -> str:
        d = p.to_dict()
        return json.dumps(to_jsonable({k: d.get(k) for k in ("plant", "design", "specs")}), sort_keys=True)

    try:
        return key(a) == key(b)
    except (QFTError, TypeError, ValueError):
        return False


def _tf_dict(G: Any) -> dict[str, list] | None:
    if G is None:
        return None
    num, den = (np.trim_zeros(np.atleast_1d(np.asarray(c[0][0], float)), "f") for c in (G.num, G.den))
    return {"num": [float(x) for x in num / den[0]], "den": [float(x) for x in den / den[0]]}


def _default_element(kind: str, omega: np.ndarray) -> Any:
    """A new element of ``kind`` at the geometric middle of the design band."""
    w = float(np.sqrt(omega.min() * omega.max()))
    return {"real_pole": lambda: RealPole(10 * w), "real_zero": lambda: RealZero(w),
            "complex_pole": lambda: ComplexPole(10 * w, 0.7), "complex_zero": lambda: ComplexZero(w, 0.7),
            "lead_lag": lambda: LeadLag(w / 3, 3 * w), "notch": lambda: Notch(w, 0.05, 0.5),
            "integrator": lambda: Integrator(1), "differentiator": lambda: Differentiator(1)}[kind]()


class Studio:
    """One studio page: a problem, its design history, the sources and widgets, the callbacks.

    Parameters
    ----------
    problem : qftopt.Problem
    controller, prefilter : control.TransferFunction or Shape, optional
        The starting design (default: the gain 1, and no prefilter).
    runner : JobRunner, optional
        The session's background runner (default: a new one; :meth:`close` shuts it down).
    debounce_s : float
        Delay between a release and the start of its verification (later releases restart it).
    verify_on_start : bool
        Verify the starting design at once.
    doc : bokeh Document, optional
        The session's document: background results are applied on its event loop.  Without one
        (tests, scripts) results are applied in the worker thread that produced them.
    first_version : int
        The version of the starting state (a session that opens another problem goes on counting).

    Examples
    --------
    >>> import qftopt as qft
    >>> st = Studio(qft.examples.load("benchmark_ex2"), verify_on_start=False)
    >>> st.commit(controller=st.state.controller.with_gain(5.0)).version
    1
    """

    def __init__(self, problem: Any, *, controller: Any = None, prefilter: Any = None, runner: Any = None,
                 debounce_s: float = 0.25, verify_on_start: bool = True, doc: Any = None,
                 first_version: int = 0) -> None:
        from ..bounds import compute_bounds
        from ..mimo.problem_file import MimoProblem
        from .jobs import JobRunner

        if isinstance(problem, MimoProblem):
            raise InputError(f"the studio shapes one SISO loop; {problem.source or 'this problem'} has a {problem.n} x "
                             f"{problem.n} plant matrix: design it with qftopt design (sequential loop closing)")
        self.problem = problem
        self.templates = problem.templates
        self.omega = np.asarray(problem.omega, float)
        self.bounds = compute_bounds(self.templates, problem.specs, phases_deg=problem.phases_deg,
                                     raise_on_infeasible=False)
        self.colors = views.frequency_hex(self.templates.omega)
        #: the sample time of a sampled problem (None: continuous); its elements are then factors in w'
        self.dt = getattr(problem, "sample_time", None)
        self.grid = views.loop_grid(self.omega, dt=self.dt)
        self.runner = runner if runner is not None else JobRunner()
        self._own_runner = runner is None
        self.debounce_s = float(debounce_s)
        self._doc = doc
        self._pushing = False
        self._lock = threading.RLock()
        self._idle = threading.Condition()
        self._outstanding = 0
        self._closed = False
        #: the element tables' DataTable models (set by the layout)
        self.tables: dict[str, Any] = {}
        #: the pole-zero maps' (x_range, y_range), by source name (set by the layout)
        self.pz_ranges: dict[str, tuple[Any, Any]] = {}
        self._table_tick = 0
        self._timer: Any = None
        self._results: dict[int, tuple[str, str, str]] = {}   # version -> (badge, table, warnings)
        self._jobs: dict[str, Any] = {}                       # kind -> job id of the running job
        self.last_verification: Any = None
        self.last_result: dict[str, Any] = {}
        self.messages: list[str] = []
        self.sweep_points: list[Any] = []
        #: set by a served session: open a loaded (problem, G, F) in a new page
        self.on_open: Callable[[Any, Any, Any], None] | None = None
        G = self._as_shape(controller) if controller is not None else Shape((Gain(1.0),))
        F = self._as_shape(prefilter) if prefilter is not None else None
        self.history = History(DesignState(G, F, int(first_version), "start"))
        self._build_sources()
        self._build_widgets()
        self._push_views()
        self._text("message", "drag a loop marker (the gain; select an element row to move that element), "
                              "a pole or zero on the map, or type into the table")
        self._text("progress", "")
        if verify_on_start:
            self.schedule_verification(immediate=True)

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> DesignState:
        """The state shown."""
        return self.history.current

    def _as_shape(self, x: Any) -> Shape:
        return x if isinstance(x, Shape) else self.shape_of(x)

    # ------------------------------------------------------------------ the plane of the elements
    def nu(self, omega: Any) -> np.ndarray:
        """The elements' frequency at ``omega`` (rad/s): ``omega``, or ``warp(omega, T)`` (w') when sampled."""
        return views.element_frequency(omega, self.dt)

    def tf(self, shape: Shape | None) -> Any:
        """The transfer function of a shape (None: None): continuous, or for a sampled problem the
        discrete one of its w' form (:func:`qftopt.wplane.tf_from_w`, as ``ControllerStructure(dt=T)``)."""
        if shape is None:
            return None
        if self.dt is None:
            return shape.tf()
        from ..wplane import tf_from_w

        return tf_from_w(shape.tf(), self.dt)

    def shape_of(self, G: Any) -> Shape:
        """The shape (elements) of a transfer function: a discrete ``G`` of a sampled problem is taken to
        the w' plane first (:func:`qftopt.wplane.tf_to_w`), a time base that does not fit is refused."""
        if self.dt is not None and not isinstance(G, (int, float)):
            from ..timebase import check_timebase
            from ..wplane import tf_to_w

            check_timebase(G, self.dt, "the controller", "the problem")
            G = tf_to_w(G)
        return shape_from_tf(G)

    def commit(self, *, controller: Shape | None = None, prefilter: Any = "keep", label: str = "") -> DesignState:
        """Push a new state (if the design changed), redraw, and schedule its verification."""
        before = self.state
        st = self.history.edit(controller=controller, prefilter=prefilter, label=label)
        self._push_views()
        if st is not before:
            _log.info("v%d: %s", st.version, label or "edited")
            if label:
                self.message(f"v{st.version}: {label}")
            self.schedule_verification()
        return st

    def undo(self, *_: Any) -> DesignState | None:
        """Back one state (nothing when there is none)."""
        if not self.history.can_undo:
            return None
        st = self.history.undo()
        self._after_move()
        return st

    def redo(self, *_: Any) -> DesignState | None:
        """Forward one state (nothing when there is none)."""
        if not self.history.can_redo:
            return None
        st = self.history.redo()
        self._after_move()
        return st

    def _after_move(self) -> None:
        self._push_views()
        if self.state.version in self._results:
            self._show_result(self.state.version)
        else:
            self.schedule_verification()

    def message(self, text: str, *, error: bool = False) -> None:
        """Show ``text`` in ``qs-message`` (and keep it in :attr:`messages`)."""
        self.messages.append(text)
        colour = "#b00020" if error else "#1b5e20"
        self._text("message", text, colour)

    def _text(self, name: str, text: str, colour: str | None = None, attrs: dict[str, Any] | None = None) -> None:
        """Set a text pane: the text (escaped) in a ``<div class="qs-text">`` (what the tests read),
        with ``attrs`` as its (``data-*``) attributes."""
        style = f' style="color:{colour};font-weight:bold"' if colour else ""
        extra = "".join(f' {k}="{html.escape(str(v), quote=True)}"' for k, v in (attrs or {}).items())
        self.w[name].object = f'<div class="qs-text"{style}{extra}>{html.escape(text)}</div>'

    # ------------------------------------------------------------------ threads
    def _track(self, handler: Callable[[Any], None]) -> Callable[[Any], None]:
        """``on_done`` for a job: ``handler(result)`` on the page's loop, counted for :meth:`wait_idle`."""
        with self._idle:
            self._outstanding += 1

        def done(res: Any) -> None:
            def run() -> None:
                try:
                    handler(res)
                except Exception as exc:  # noqa: BLE001 - shown in the page; the session keeps serving
                    self.message(f"{res.kind}: {type(exc).__name__}: {exc}", error=True)
                finally:
                    with self._idle:
                        self._outstanding -= 1
                        self._idle.notify_all()
            self._soon(run)

        return done

    def _submit(self, kind: str, fn: Callable, *args: Any, handler: Callable[[Any], None], **kw: Any) -> int:
        """Submit a job whose result goes to ``handler`` (counted for :meth:`wait_idle`)."""
        done = self._track(handler)
        try:
            return self.runner.submit(kind, fn, *args, on_done=done, **kw)
        except Exception:
            with self._idle:
                self._outstanding -= 1
            raise

    def wait_idle(self, timeout: float = 120.0) -> bool:
        """Block until every submitted job has ended and its result was applied (scripts, tests)."""
        with self._idle:
            return self._idle.wait_for(lambda: self._outstanding == 0, timeout)

    def later(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` (a browser edit, a button's action) on the session's next tick, under Bokeh's
        document lock and after the current document event; without a document, now.  An error in
        ``fn`` becomes a message in the page (and a logged traceback); the session keeps serving.

        Examples
        --------
        >>> import qftopt as qft
        >>> from qftopt.studio.app import Studio
        >>> st = Studio(qft.examples.load("benchmark_ex2"), verify_on_start=False)
        >>> st.later(lambda: st.add_element("real_pole"))
        >>> st.state.version, [e.kind for e in st.state.controller]
        (1, ['gain', 'real_pole'])
        >>> st.close()
        """
        def run() -> None:
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 - shown in the page; the session keeps serving
                _log.exception("studio: an action failed")
                self.message(f"{type(exc).__name__}: {exc}", error=True)

        if self._doc is None:
            run()
        else:
            self._doc.add_next_tick_callback(run)

    def _soon(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the session's event loop (or now, without a document); nothing once closed."""
        if self._closed:
            with self._idle:
                self._outstanding = 0
                self._idle.notify_all()
            return
        if self._doc is None:
            with self._lock:
                fn()
        else:
            try:
                self._doc.add_next_tick_callback(fn)
            except Exception:  # noqa: BLE001 - the session's document is gone (the tab closed)
                self._closed = True

    # ------------------------------------------------------------------ sources
    def _build_sources(self) -> None:
        from bokeh.models import ColumnDataSource

        window = self._phase_window()
        self.window = window
        self.bound_items = views.bound_data(self.bounds, window)
        self.sources: dict[str, Any] = {
            "p0": ColumnDataSource(views.nominal_plant_data(self.templates, self.grid)),
            "elements": ColumnDataSource(shape_columns(self.state.controller)),
            "prefilter": ColumnDataSource(shape_columns(self.state.prefilter)),
            "loop": ColumnDataSource({"omega": [], "x": [], "y": []}),
            "markers": ColumnDataSource({"omega": [], "x": [], "y": [], "color": [], "label": [], "drag": [],
                                         "tx": [], "ty": []}),
            "pz": ColumnDataSource({"x": [], "y": [], "element": [], "what": [], "marker": [], "drag": []}),
            "fpz": ColumnDataSource({"x": [], "y": [], "element": [], "what": [], "marker": [], "drag": []}),
            "templates": ColumnDataSource(views.template_data(self.templates, self.colors)),
            "bound-lower": ColumnDataSource(), "bound-upper": ColumnDataSource(), "bound-closure": ColumnDataSource(),
            "mcontours": views.mcontour_data(window),
            "ft": ColumnDataSource({"omega": [], "max": [], "min": [], "tl": [], "tu": []}),
            "fmarkers": ColumnDataSource({"omega": [], "x": [], "y": [], "drag": [], "ty": []}),
            "T": ColumnDataSource({"omega": [], "max": [], "min": [], "nu": []}),
            "S": ColumnDataSource({"omega": [], "max": [], "min": []}),
            "step": ColumnDataSource({"xs": [], "ys": []}),
            "step_tol": ColumnDataSource({"t": [], "lower": [], "upper": []}),
            "sweep": ColumnDataSource({"poles": [], "zeros": [], "hf_gain_db": [], "label": [], "status": [],
                                       "color": [], "index": []}),
        }
        for key, src in self.sources.items():        # found by name in the browser: doc.get_model_by_name("qs-src-loop")
            if hasattr(src, "name"):
                src.name = f"qs-src-{key}"
        self._all_templates = views.template_data(self.templates, self.colors)
        self.show_bounds(None, self.bounds.omega, True)
        self.sources["markers"].on_change("data", self._on_marker_data)
        self.sources["pz"].on_change("data", self._on_pz_data)
        self.sources["fpz"].on_change("data", self._on_fpz_data)
        self.sources["fmarkers"].on_change("data", self._on_fmarker_data)
        self.sources["elements"].on_change("data", self._on_elements_data)
        self.sources["prefilter"].on_change("data", self._on_prefilter_data)

    def show_bounds(self, spec: int | None, omega: Any, templates: bool = True) -> None:
        """Draw the bounds of one layer (``spec``: None = every spec combined) at the frequencies
        ``omega`` (the per-frequency toggles), and the templates there (or none)."""
        keep = [float(w) for w in omega]
        self.shown = {"spec": spec, "omega": keep, "templates": bool(templates)}
        for kind in ("lower", "upper", "closure"):
            self._set(f"bound-{kind}", views.bound_columns(self.bound_items, spec, keep, kind, self.colors))
        t = self._all_templates
        idx = [i for i, w in enumerate(t["omega"]) if templates and w in set(keep)]
        self._set("templates", {k: [v[i] for i in idx] for k, v in t.items()})

    def _phase_window(self) -> tuple[float, float]:
        from ..templates import loop_response

        ph = np.asarray(self.templates.phase_deg, float)
        lo, hi = float(np.nanmin(ph)), float(np.nanmax(ph))
        _, lph = loop_response(self.templates, self.tf(self.state.controller), self.grid)
        band = (self.grid >= self.omega.min()) & (self.grid <= self.omega.max())
        lo, hi = min(lo, float(np.min(lph[band]))), max(hi, float(np.max(lph[band])))
        return min(-360.0, 90.0 * math.floor((lo - 5.0) / 90.0)), max(0.0, 90.0 * math.ceil((hi + 5.0) / 90.0))

    def loop_now(self) -> dict[str, list]:
        """The nominal loop of the current controller on the loop grid (library: ``loop_response``)."""
        return views.loop_data(self.templates, self.tf(self.state.controller), self.grid)

    def _set(self, name: str, data: dict[str, list]) -> None:
        self._pushing = True
        try:
            self.sources[name].data = data
        finally:
            self._pushing = False

    def _push_views(self) -> None:
        """Every view from the current state (Python side; the browser follows)."""
        st = self.state
        loop = self.loop_now()
        markers = views.marker_data(loop, self.omega, self.colors)
        markers.update(drag=[0] * len(self.omega), tx=list(markers["x"]), ty=list(markers["y"]))
        pz = views.pz_data(_roots(st.controller))
        pz["drag"] = [0] * len(pz["x"])
        self._set("loop", loop)
        self._set("markers", markers)
        self._set("pz", pz)
        fpz = views.pz_data(_roots(st.prefilter) if st.prefilter is not None else [])
        fpz["drag"] = [0] * len(fpz["x"])
        self._set("fpz", fpz)
        self._set("elements", shape_columns(st.controller))
        self._set("prefilter", shape_columns(st.prefilter))
        self._table_tick += 1
        for table in self.tables.values():    # a DataTable redraws same-size data only when the model changes
            table.tags = [self._table_tick]
        self._markers_sent = markers
        self._pz_sent = pz
        self.fit_pz_ranges()
        self._push_frequency_views()
        w = self.w
        self._text("version", f"v{st.version}")
        self._text("state", json.dumps(self.state_json()))
        w["undo"].disabled = not self.history.can_undo
        w["redo"].disabled = not self.history.can_redo
        if st.version not in self._results:
            self._text("badge", f"verifying v{st.version} ...", "#555555")
            w["table"].object = ""
            w["warnings"].object = ""

    def fit_pz_ranges(self) -> None:
        """Widen a pole-zero map whose view leaves out one of its roots (a root beyond 1.5 times the
        highest design frequency, from the optimizer or a loaded file): the view then spans 1.3 times
        the farthest root; a view that shows every root (the user's zoom included) is kept."""
        for name, (xr, yr) in self.pz_ranges.items():
            d = self.sources[name].data
            xs, ys = np.asarray(d["x"], float), np.asarray(d["y"], float)
            if xs.size == 0:
                continue
            inside = (xs >= xr.start) & (xs <= xr.end) & (ys >= yr.start) & (ys <= yr.end)
            if inside.all():
                continue
            top = max(1.5 * float(self.nu(self.omega).max()), 1.3 * float(np.max(np.hypot(xs, ys))))
            xr.start, xr.end = -top, 0.1 * top + max(0.0, 1.3 * float(xs.max()))
            half = max(0.6 * top, 1.3 * float(np.max(np.abs(ys))))
            yr.start, yr.end = -half, half

    def state_json(self) -> dict[str, Any]:
        """``{"version", "controller": {"num", "den"}, "prefilter": {"num", "den"} | None}`` (``qs-state``)."""
        st = self.state
        return {"version": st.version, "controller": _tf_dict(self.tf(st.controller)),
                "prefilter": _tf_dict(self.tf(st.prefilter))}

    def _push_frequency_views(self) -> None:
        st = self.state
        grid = views.loop_grid(self.omega, points=300, dt=self.dt)
        Fv = None if st.prefilter is None else st.prefilter.value
        try:
            d = views.closed_loop_data(self.templates, st.controller.value, Fv, grid)
        except InputError as exc:       # FRD data: no response between the design frequencies
            self.message(f"closed-loop views: {exc}", error=True)
            return
        self._set("T", d["T"])
        self._set("S", d["S"])
        ft = dict(d["FT"])
        tr = self.problem.tracking
        if tr:
            lo, up = tr[0].tolerances(grid)
            with np.errstate(divide="ignore"):
                ft["tl"] = (20 * np.log10(lo)).tolist()
                ft["tu"] = (20 * np.log10(up)).tolist()
        else:
            ft["tl"] = [math.nan] * grid.size
            ft["tu"] = [math.nan] * grid.size
        self._set("ft", ft)
        top = self._ft_max_db(st)
        self._set("fmarkers", {"omega": self.omega.tolist(), "x": self.omega.tolist(), "y": top.tolist(),
                               "drag": [0] * self.omega.size, "ty": top.tolist()})

    def _ft_max_db(self, st: DesignState) -> np.ndarray:
        """max over the plants of ``|F T|`` (dB) at the design frequencies, for the state ``st``."""
        Fv = None if st.prefilter is None else st.prefilter.value
        return np.asarray(views.closed_loop_data(self.templates, st.controller.value, Fv, self.omega)["FT"]["max"])

    # ------------------------------------------------------------------ browser edits (Python side)
    def _on_marker_data(self, attr: str, old: Any, new: Any) -> None:
        if self._pushing:
            return
        drag = list(new.get("drag", []))
        if 1 not in drag:
            self.later(self._push_views)
            return
        j = drag.index(1)
        tx, ty = float(new["tx"][j]), float(new["ty"][j])
        self.later(lambda: self.release_marker(j, tx, ty))

    def release_marker(self, j: int, phase_deg: float, mag_db: float, element: int | None = None) -> DesignState:
        """A loop marker released at (phase, dB): the gain (no element selected, or a gain/integrator
        selected), else the selected element retargeted (:func:`elements.retarget_info`)."""
        w = float(self.omega[j])
        P0 = complex(self.templates.nominal_response([w])[0][0])
        wn = float(self.nu(w)[()])                      # the elements' frequency (w' for a sampled loop)
        shape = self.state.controller
        if element is None:
            sel = list(self.sources["elements"].selected.indices)
            element = sel[0] if sel else None
        try:
            if element is None or element == 0 or isinstance(shape[element], (Gain, Integrator, Differentiator)):
                new = gain_for(shape, P0, mag_db, omega=wn)
                label = f"gain: |L0| = {mag_db:.2f} dB at {w:g} rad/s"
            else:
                target = 10.0 ** (mag_db / 20.0) * np.exp(1j * math.radians(phase_deg))
                info = retarget_info(shape, element, wn, complex(target), P0_value=P0)
                new = info.shape
                label = f"{shape[element].label} moved: L0({w:g} rad/s) -> {info.status}"
                if info.message:
                    self.message(info.message)
        except InputError as exc:
            self.message(str(exc), error=True)
            self._push_views()
            return self.state
        return self.commit(controller=new, label=label)

    def _on_pz_data(self, attr: str, old: Any, new: Any) -> None:
        if self._pushing:
            return
        drag = list(new.get("drag", []))
        if 1 not in drag:                 # a root that does not move (at the origin): put it back
            self.later(self._push_views)
            return
        j = drag.index(1)
        i, what, s = int(new["element"][j]), str(new["what"][j]), complex(float(new["x"][j]), float(new["y"][j]))
        self.later(lambda: self.release_root(i, what, s))

    def _on_fpz_data(self, attr: str, old: Any, new: Any) -> None:
        if self._pushing:
            return
        drag = list(new.get("drag", []))
        if 1 not in drag:
            self.later(self._push_views)
            return
        j = drag.index(1)
        i, what, s = int(new["element"][j]), str(new["what"][j]), complex(float(new["x"][j]), float(new["y"][j]))
        self.later(lambda: self.release_root(i, what, s, prefilter=True))

    def _on_fmarker_data(self, attr: str, old: Any, new: Any) -> None:
        if self._pushing:
            return
        drag = list(new.get("drag", []))
        if 1 not in drag:
            self.later(self._push_views)
            return
        j = drag.index(1)
        ty = float(new["ty"][j])
        self.later(lambda: self.release_prefilter_marker(j, ty))

    def release_prefilter_marker(self, j: int, mag_db: float) -> DesignState:
        """A marker of the prefilter's Bode view (on max ``|F T|`` at design frequency ``j``) released
        at ``mag_db``: F's gain moves the whole ``|F T|`` band by the difference (F is common to the
        plants); no prefilter yet: F becomes that gain."""
        w = float(self.omega[j])
        now = float(self._ft_max_db(self.state)[j])
        F = self.state.prefilter if self.state.prefilter is not None else Shape((Gain(1.0),))
        if not (math.isfinite(mag_db) and math.isfinite(now)):
            self.message(f"prefilter: max |F T| at {w:g} rad/s is {now} dB, the pointer at {mag_db} dB: "
                         "not moved", error=True)
            self._push_views()
            return self.state
        new = F.with_gain(F.gain * 10.0 ** ((mag_db - now) / 20.0))
        return self.commit(prefilter=new, label=f"prefilter gain: max |F T| = {mag_db:.2f} dB at {w:g} rad/s")

    def release_root(self, index: int, what: str, s: complex, *, prefilter: bool = False) -> DesignState:
        """A pole or zero of element ``index`` (of G, or of F with ``prefilter``) released at ``s``
        on the pole-zero map."""
        shape = self.state.prefilter if prefilter else self.state.controller
        if shape is None:
            return self.state
        el = shape[index]
        r = abs(s)
        try:
            if isinstance(el, (RealPole, RealZero)):
                new = type(el)(-s.real, rhp=el.rhp)
            elif isinstance(el, LeadLag):
                new = LeadLag(-s.real, el.omega_pole) if what == "zero" else LeadLag(el.omega_zero, -s.real)
            elif isinstance(el, (ComplexPole, ComplexZero)):
                new = type(el)(r, -s.real / r if r > 0 else 0.0, rhp=el.rhp)
            elif isinstance(el, Notch):
                z = -s.real / r if r > 0 else 0.0
                new = Notch(r, z, el.zeta_pole) if what == "zero" else Notch(r, el.zeta_zero, z)
            else:
                self.message(f"{el.label}: its roots at the origin do not move", error=True)
                self._push_views()
                return self.state
        except InputError as exc:
            self.message(str(exc), error=True)
            self._push_views()
            return self.state
        if prefilter:
            return self.commit(prefilter=shape.replace(index, new), label=f"prefilter {el.label} dragged to {s:.4g}")
        return self.commit(controller=shape.replace(index, new), label=f"{el.label} dragged to {s:.4g}")

    def _shape_from_table(self, data: dict[str, list]) -> Shape:
        return Shape(tuple(element_from_dict(_row_dict(data, i)) for i in range(len(data["kind"]))))

    def _on_elements_data(self, attr: str, old: Any, new: Any) -> None:
        if self._pushing:
            return
        data = {k: list(v) for k, v in new.items()}
        self.later(lambda: self.edit_table(data))

    def edit_table(self, data: dict[str, list]) -> DesignState:
        """A typed edit of the controller's table: validated, else refused with its message."""
        return self._typed_edit(data, "controller")

    def _typed_edit(self, data: dict[str, list], which: str) -> DesignState:
        """Commit the table ``data`` as the ``which`` ("controller" or "prefilter") shape, or refuse it."""
        try:
            shape = self._shape_from_table(data)
        except InputError as exc:
            self.message(f"refused{'' if which == 'controller' else ' (prefilter)'}: {exc}", error=True)
            self._push_views()
            return self.state
        label = "typed" if which == "controller" else "prefilter typed"
        return self.commit(**{which: shape}, label=label)

    def _on_prefilter_data(self, attr: str, old: Any, new: Any) -> None:
        if self._pushing:
            return
        data = {k: list(v) for k, v in new.items()}
        if data.get("kind"):
            self.later(lambda: self.edit_prefilter_table(data))

    def edit_prefilter_table(self, data: dict[str, list]) -> DesignState:
        """A typed edit of the prefilter's table: validated, else refused with its message."""
        return self._typed_edit(data, "prefilter")

    def add_element(self, kind: str, *, prefilter: bool = False) -> DesignState:
        """Append a default element of ``kind`` (at the middle of the design band)."""
        el = _default_element(kind, self.nu(self.omega))
        if prefilter:
            base = self.state.prefilter if self.state.prefilter is not None else Shape((Gain(1.0),))
            return self.commit(prefilter=base.insert(el), label=f"prefilter: {el.label} added")
        return self.commit(controller=self.state.controller.insert(el), label=f"{el.label} added")

    def remove_element(self, index: int, *, prefilter: bool = False) -> DesignState:
        """Remove element ``index`` (not the gain)."""
        try:
            if prefilter:
                if self.state.prefilter is None:
                    raise InputError("there is no prefilter")
                return self.commit(prefilter=self.state.prefilter.remove(index), label="prefilter element removed")
            return self.commit(controller=self.state.controller.remove(index), label="element removed")
        except InputError as exc:
            self.message(str(exc), error=True)
            return self.state

    # ------------------------------------------------------------------ verification
    def schedule_verification(self, *, immediate: bool = False) -> None:
        """Verify the current state after :attr:`debounce_s` (a later call restarts the delay)."""
        version = self.state.version
        if self._doc is None or immediate or self.debounce_s <= 0:
            self._start_verification(version)
            return
        if self._timer is not None:
            try:
                self._doc.remove_timeout_callback(self._timer)
            except ValueError:
                pass
        self._timer = self._doc.add_timeout_callback(lambda: self._start_verification(version),
                                                     int(1000 * self.debounce_s))

    def _start_verification(self, version: int) -> None:
        self._timer = None
        if version != self.state.version or version in self._results:
            return
        st = self.state
        self.runner.set_current(version)
        self._submit("verify", _verify_job, self.problem, self.tf(st.controller),
                           self.tf(st.prefilter), tag=version, supersede=True,
                           handler=self._verified)
        self._submit("analysis", _step_job, self.problem, self.tf(st.controller),
                           self.tf(st.prefilter), tag=version, supersede=True,
                           handler=self._analysed)

    def _verified(self, res: Any) -> None:
        if res.status != "done":
            self._results.pop(res.tag, None)
            if res.status == "cancelled" and res.tag != self.state.version:
                return                          # superseded by the verification of a newer state
            if res.tag == self.state.version:
                self._text("badge", f"verification of v{res.tag} {res.status}", "#b00020")
            self.message(f"verification of v{res.tag} {res.status}: {res.message}", error=res.status == "failed")
            return
        v, warnings = res.value
        badge = badge_text(v, res.tag)
        colour = "#1b5e20" if v.success else "#b00020"
        table = verification_html(v)
        warn = ("**Design warnings**\n\n" + "\n".join(f"* {w}" for w in warnings)) if warnings else \
            "no design warnings"
        margins = [c.worst_margin_db for c in v.specs if not math.isnan(c.worst_margin_db)]
        attrs = {"data-version": res.tag, "data-status": "PASS" if v.success else "FAIL",
                 "data-worst-margin-db": repr(float(max(margins))) if margins else "nan"}
        self._results[res.tag] = ((badge, colour, attrs), table, warn)
        if res.tag != self.state.version:
            self.message(f"verification of v{res.tag}: stale (the design is now v{self.state.version}), "
                         f"not shown; kept for an undo to v{res.tag}")
            return
        self.last_verification = v
        self._show_result(res.tag)

    def _show_result(self, version: int) -> None:
        badge, table, warn = self._results[version]
        self._text("badge", badge[0], badge[1], badge[2])
        self.w["table"].object = table
        self.w["warnings"].object = warn

    def _analysed(self, res: Any) -> None:
        if res.status != "done" or res.tag != self.state.version:
            return
        steps, tol = res.value
        self._set("step", steps)
        self._set("step_tol", tol)

    # ------------------------------------------------------------------ optimizer, sweep, prefilter
    def optimize(self, structure: str = "") -> str | None:
        """Run :func:`qftopt.synthesize` warm-started from the current controller (its structure,
        or ``structure`` given as ``"Z/P"``) in the background; the verified result becomes a new state."""
        from ..controllers import ControllerStructure

        st = self.state
        try:
            if structure.strip():
                z, p = (int(x) for x in structure.strip().split("/"))
                _, _, n = st.controller.counts()
                struct = ControllerStructure(z, p, integrators=max(n, 0), dt=self.dt)
            else:
                struct = dataclasses.replace(st.controller.structure(), dt=self.dt)   # in w' when sampled
                table = self.problem.controller
                if struct.zeros == 0 and struct.poles == 0 and struct.integrators == 0 and table is not None:
                    # a pure gain: the problem file's structure, warm-started from the gain
                    struct = ControllerStructure(table.zeros, table.poles, integrators=table.integrators,
                                                 complex_pairs=table.complex_pairs, dt=self.dt)
        except (InputError, ValueError) as exc:
            self.message(f"optimize: {exc}", error=True)
            return None
        self._text("progress", f"optimizing {struct.label} from v{st.version} ...")
        job = self._submit("synthesize", _synthesize_job, self.problem, struct, self.tf(st.controller), tag=st.version,
                                 handler=self._optimized,
                                 on_progress=lambda msg: self._soon(lambda: self._progress(msg)))
        self._jobs["optimize"] = job
        return job

    def _progress(self, msg: Any) -> None:
        self._text("progress", str(msg))

    def _optimized(self, res: Any) -> None:
        self._jobs.pop("optimize", None)
        if res.status != "done":
            self._text("progress", f"optimizer {res.status}")
            self.message(f"optimizer {res.status}: {res.message}", error=res.status == "failed")
            return
        r = res.value
        self.last_result["optimize"] = r
        if not r.success or r.controller is None:
            self._text("progress", f"optimizer: {r.status.value}")
            self.message(f"optimizer: no verified design ({r.message.splitlines()[0]})", error=True)
            return
        self._text("progress", f"optimizer: {r.status.value}, k_hf = {r.hf_gain_db:.2f} dB "
                               f"({r.timings.get('total_s', float('nan')):.1f} s)")
        self.commit(controller=self.shape_of(r.controller), label=f"optimized from v{res.tag}")

    def cancel(self, *_: Any) -> None:
        """Cancel the running optimizer / sweep / prefilter design."""
        for kind in ("optimize", "sweep", "prefilter"):
            job = self._jobs.get(kind)
            if job is not None:
                self.runner.cancel(job)

    def sweep(self, orders: str = DEFAULT_ORDERS) -> str | None:
        """The order sweep of the problem (:func:`qftopt.order_sweep`) in the background."""
        self._text("progress", f"sweep {orders} ...")
        job = self._submit("sweep", _sweep_job, self.problem, orders, tag=self.state.version,
                                 handler=self._swept,
                                 on_progress=lambda msg: self._soon(lambda: self._progress(msg)))
        self._jobs["sweep"] = job
        return job

    def _swept(self, res: Any) -> None:
        self._jobs.pop("sweep", None)
        if res.status != "done":
            self._text("progress", f"sweep {res.status}")
            self.message(f"sweep {res.status}: {res.message}", error=res.status == "failed")
            return
        pts = list(res.value.points)
        self.sweep_points = pts
        ok = [p for p in pts if p.success and p.controller is not None]
        self._set("sweep", {"poles": [p.poles for p in ok], "zeros": [p.zeros for p in ok],
                            "hf_gain_db": [p.hf_gain_db for p in ok], "label": [p.label for p in ok],
                            "status": [p.status for p in ok], "color": ["#1f77b4"] * len(ok),
                            "index": [pts.index(p) for p in ok]})
        self.w["sweep_select"].options = {f"{p.label}: {p.hf_gain_db:.2f} dB": pts.index(p) for p in ok}
        self._text("progress", f"sweep done: {len(ok)} of {len(pts)} structures verified")

    def load_sweep_point(self, index: int) -> DesignState | None:
        """Load the controller of sweep point ``index`` into the editor (a new state)."""
        import control

        p = self.sweep_points[index]
        if p.controller is None:
            self.message(f"sweep point {p.label} has no design", error=True)
            return None
        G = control.tf(p.controller["num"], p.controller["den"], *(() if self.dt is None else (self.dt,)))
        return self.commit(controller=self.shape_of(G), label=f"sweep point {p.label}")

    def design_prefilter(self, *_: Any) -> str | None:
        """:func:`qftopt.synthesize_prefilter` for the current controller (the problem's
        ``[prefilter]`` structure, default 0/2) in the background."""
        if not self.problem.tracking:
            self.message("design prefilter: the problem has no tracking spec", error=True)
            return None
        self._text("progress", "designing the prefilter ...")
        job = self._submit("prefilter", _prefilter_job, self.problem, self.tf(self.state.controller),
                                 tag=self.state.version,
                                 handler=self._prefiltered)
        self._jobs["prefilter"] = job
        return job

    def _prefiltered(self, res: Any) -> None:
        self._jobs.pop("prefilter", None)
        if res.status != "done":
            self.message(f"prefilter design {res.status}: {res.message}", error=res.status == "failed")
            self._text("progress", f"prefilter {res.status}")
            return
        r = res.value
        self.last_result["prefilter"] = r
        if r.prefilter is None or not r.success:
            self.message(f"prefilter: {r.status.value}: {r.message.splitlines()[0]}", error=True)
            self._text("progress", f"prefilter: {r.status.value}")
            return
        if res.tag != self.state.version:
            self.message(f"prefilter designed for v{res.tag}, the design is now v{self.state.version}: discarded")
            return
        self._text("progress", f"prefilter: {r.status.value}")
        self.commit(prefilter=self.shape_of(r.prefilter), label="prefilter designed")

    # ------------------------------------------------------------------ files
    def document(self, fmt: str) -> str:
        """The current design as text: ``"toml"`` (problem file with controller and prefilter),
        ``"json"`` (as ``qftopt design --json``) or ``"python"`` (a python-control snippet)."""
        from . import files
        from ..io import to_jsonable

        st = self.state
        G = self.tf(st.controller)
        F = self.tf(st.prefilter)
        if fmt == "toml":
            return files.problem_with_design(self.problem, G, F)
        if fmt == "json":
            return json.dumps(to_jsonable(files.design_json(self.problem, G, F)), indent=2) + "\n"
        if fmt == "python":
            return files.python_snippet(G, F)
        raise InputError(f"save: unknown format {fmt!r} (toml, json, python)")

    def save(self, path: str, fmt: str | None = None, *, default_fmt: str | None = None) -> Path | None:
        """Write the design to ``path`` (format ``fmt``, else from the suffix .toml, .json, .py, else
        ``default_fmt``)."""
        p = Path(str(path).strip()).expanduser()
        fmt = fmt or {".toml": "toml", ".json": "json", ".py": "python"}.get(p.suffix.lower()) or default_fmt
        if fmt is None:
            self.message(f"save: give a .toml, .json or .py file name (got {str(p)!r})", error=True)
            return None
        try:
            text = self.document(fmt)
            p.write_text(text, encoding="utf-8")
        except (QFTError, OSError) as exc:
            self.message(f"save: {exc}", error=True)
            return None
        self.message(f"saved v{self.state.version} to {p}")
        return p

    def load(self, path: str) -> DesignState | None:
        """Load a saved design (problem TOML with controller/prefilter, or design JSON).

        In a served session the page is rebuilt for the loaded problem (:attr:`on_open`); here, the
        loaded controller and prefilter become a new state of this history."""
        from . import files

        if not str(path).strip():
            self.message("load: type the path of a saved design (.toml or .json)", error=True)
            return None
        try:
            problem, G, F = files.load_design(Path(str(path).strip()).expanduser(), problem=self.problem)
        except (QFTError, OSError) as exc:
            self.message(f"load: {exc}", error=True)
            return None
        if not _same_problem(problem, self.problem) and self.on_open is not None:   # another problem: a new page
            self.on_open(problem, G, F)
            return None
        st = self.commit(controller=self.shape_of(G) if G is not None else None,
                         prefilter=self.shape_of(F) if F is not None else "keep", label=f"loaded {path}")
        self.message(f"loaded {path} as v{st.version}")
        return st

    def plant_text(self) -> str:
        """The problem's ``[plant]`` table as problem-file TOML (what the plant editor shows first)."""
        from ..io import dumps_problem

        return dumps_problem({"plant": self.problem.to_dict()["plant"]})

    def apply_plant(self, text: str) -> Any:
        """Open the problem with its ``[plant]`` table replaced by ``text`` (TOML: a ``[plant]`` table,
        or its keys alone), the current controller and prefilter kept: the text goes through the
        problem-file reader, so an expression through its safe parser (:mod:`ast` whitelist, never
        evaluated as Python).  In a served session the page is rebuilt for the new problem
        (:attr:`on_open`); returns the new :class:`qftopt.Problem`, or None when refused (the
        message says why)."""
        import tomllib

        from ..io import load_problem

        try:
            table = tomllib.loads(str(text))
        except tomllib.TOMLDecodeError as exc:
            self.message(f"plant: not TOML ({exc})", error=True)
            return None
        table = table.get("plant", table)
        doc = self.problem.to_dict()
        doc["plant"] = table
        try:
            problem = load_problem(doc)
        except QFTError as exc:
            self.message(f"plant: {exc}", error=True)
            return None
        if self.on_open is None:
            self.message("plant: a new plant opens a new page, which needs a served session (qftopt studio)",
                         error=True)
            return problem
        st = self.state
        self.on_open(problem, self.tf(st.controller), self.tf(st.prefilter))
        return problem

    def load_bytes(self, data: bytes | None, filename: str | None) -> DesignState | None:
        """Load an uploaded file (kept in a temporary directory only while it is read)."""
        import tempfile

        if not data:
            return None
        name = Path(filename or "design.toml").name
        with tempfile.TemporaryDirectory(prefix="qftopt-studio-") as tmp:
            p = Path(tmp) / name
            p.write_bytes(data)
            return self.load(str(p))

    # ------------------------------------------------------------------ widgets and layout
    def _build_widgets(self) -> None:
        from . import layout

        self.w = layout.widgets(self)

    def view(self) -> Any:
        """The page (a Panel layout), built once (later calls return the same page)."""
        from . import layout

        if getattr(self, "_page", None) is None:
            self._page = layout.page(self)
        return self._page

    def attach(self, doc: Any) -> None:
        """Serve this studio (built without a document, before any tab asked for it) in the session
        document ``doc``: browser edits, timers and the worker's results go through ``doc`` from now."""
        self._doc = doc

    def close(self) -> None:
        """Stop the session's background work (the tab closed): no result is applied any more."""
        self._closed = True
        if self._own_runner:
            self.runner.shutdown()


# ---------------------------------------------------------------------- background jobs (pure functions)
def _verify_job(problem: Any, G: Any, F: Any) -> tuple[Any, list[str]]:
    """``qft.verify`` as ``qftopt verify`` runs it, and the design warnings."""
    from ..synthesis.diagnostics import design_warnings
    from ..verify import verify

    v = verify(problem.design_plant, problem.specs, G, prefilter=F, design_omega=problem.omega,
               extra_omega=problem.verify_omega)
    wc = v.nominal_margins.crossover if v.nominal_margins is not None else None
    return v, design_warnings(problem.templates, G, crossover=wc)


def _step_job(problem: Any, G: Any, F: Any) -> tuple[dict, dict]:
    """Step responses of the family and the tracking tolerances' (when they are transfer functions)."""
    import control

    w = np.asarray(problem.omega, float)
    t = np.linspace(0.0, 8.0 / max(float(w.min()), 1e-3) if w.min() > 0.5 else 10.0, 400)
    steps = views.step_data(problem.templates, G, F, t)
    tol: dict[str, list] = {"t": [], "lower": [], "upper": []}
    tr = problem.tracking
    if tr and hasattr(tr[0].lower, "den") and hasattr(tr[0].upper, "den"):
        lo = control.step_response(tr[0].lower, T=t)
        up = control.step_response(tr[0].upper, T=t)
        tol = {"t": t.tolist(), "lower": np.ravel(lo.outputs).tolist(), "upper": np.ravel(up.outputs).tolist()}
    return steps, tol


def _synthesize_job(problem: Any, structure: Any, G0: Any, progress: Callable[[str], None] | None = None) -> Any:
    from ..synthesis import synthesize

    syn = dict(problem.synthesis or {})
    options = dict(syn.get("options") or {})
    options.setdefault("time_limit", 600.0)
    if problem.verify_omega is not None:
        options["verify"] = {**dict(options.get("verify") or {}), "extra_omega": problem.verify_omega}
    return synthesize(problem.templates, problem.specs, structure, backend=syn.get("backend", "ipopt"),
                      objective=syn.get("objective", "hf_gain"), options=options, warm_start=G0,
                      raise_on_failure=False, progress=progress)


def _sweep_job(problem: Any, orders: str, progress: Callable[[str], None] | None = None) -> Any:
    from ..sweep import order_sweep

    syn = dict(problem.synthesis or {})

    def cb(pt: Any, done: int, total: int) -> None:
        if progress is not None:
            progress(f"sweep [{done}/{total}] {pt.label}: {pt.status}")

    return order_sweep(problem.templates, problem.specs, orders, backend=syn.get("backend", "ipopt"),
                       options=dict(syn.get("options") or {}) or None, progress=cb)


def _prefilter_job(problem: Any, G: Any) -> Any:
    from ..prefilter import PrefilterStructure, synthesize_prefilter

    table = problem.prefilter
    struct = PrefilterStructure(table.zeros, table.poles) if table is not None else PrefilterStructure(0, 2)
    kwargs: dict[str, Any] = {}
    if table is not None:
        kwargs = {"objective": table.objective, "bandwidth": table.bandwidth}
    return synthesize_prefilter(problem.templates, G, problem.tracking[0], struct, raise_on_failure=False, **kwargs)
