"""The studio's Bokeh figures and the data behind them (no QFT logic: every number comes from the library).

Each ``*_data`` function turns library objects into plain column dicts for a Bokeh
``ColumnDataSource`` (and is what the server-side tests check against
:mod:`qftopt.bounds` / :mod:`qftopt.plotting`); each ``*_figure`` function builds a figure
around given sources.  The visual conventions are those of :mod:`qftopt.plotting`: x = phase
(deg, continuous), y = magnitude (dB); lower bounds solid, upper bounds dashed, one colour per
design frequency shared by its bounds, its template and its marker on the nominal loop; grey
M-contours; the critical point as a crimson cross.

Examples
--------
>>> import qftopt as qft
>>> from qftopt.studio.views import loop_grid
>>> loop_grid([0.1, 1.0, 10.0]).size
403
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["LOOP_POINTS", "NYQUIST_FRACTION", "loop_grid", "element_frequency", "frequency_hex", "bound_data",
           "mcontour_data", "template_data", "nominal_plant_data", "loop_data", "marker_data", "bound_columns",
           "nichols_figure", "pzmap_figure", "pz_data",
           "closed_loop_data", "bode_figure", "step_data", "step_figure", "sweep_figure"]

#: Points of the dense loop grid sent to the browser (the design frequencies come on top).
LOOP_POINTS = 400


#: A sampled loop's grid ends this fraction below pi/T (z = -1, where the w' frequency is infinite).
NYQUIST_FRACTION = 0.999


def loop_grid(omega: Sequence[float], points: int = LOOP_POINTS, dt: float | None = None) -> np.ndarray:
    """The loop's frequency grid: ``points`` log-spaced from a decade below the lowest to a decade
    above the highest design frequency, plus the design frequencies themselves (rad/s); for a sampled
    loop (``dt = T``) it ends at :data:`NYQUIST_FRACTION` ``* pi/T`` at the latest.

    Examples
    --------
    >>> g = loop_grid([1.0, 10.0], points=5)
    >>> g.size, float(g[0]), float(g[-1])
    (7, 0.1, 100.0)
    >>> round(float(loop_grid([1.0, 10.0], points=5, dt=0.1)[-1]), 4)     # 0.999 pi/T
    31.3845
    """
    w = np.asarray(omega, dtype=float)
    top = w.max() * 10.0 if dt is None else min(w.max() * 10.0, NYQUIST_FRACTION * math.pi / dt)
    dense = np.logspace(math.log10(w.min() / 10.0), math.log10(top), points)
    return np.union1d(dense, w)


def element_frequency(omega: Any, dt: float | None = None) -> np.ndarray:
    """The frequency at which the studio's elements are evaluated: ``omega`` itself (``s = j omega``), or
    for a sampled problem the w' frequency ``nu = warp(omega, T)`` (the elements of a discrete controller
    are factors in w', as :class:`qftopt.ControllerStructure` with ``dt = T`` has them).

    Examples
    --------
    >>> element_frequency([1.0]).tolist(), element_frequency([1.0], 0.1).round(6).tolist()
    ([1.0], [1.000834])
    """
    if dt is None:
        return np.asarray(omega, float)
    from ..wplane import warp

    return np.asarray(warp(np.asarray(omega, float), dt), float)


def frequency_hex(omega: Sequence[float]) -> dict[float, str]:
    """The design frequencies' colours (:func:`qftopt.plotting.frequency_colors`) as ``#rrggbb``.

    Examples
    --------
    >>> frequency_hex([1.0, 2.0])[1.0]
    '#1f77b4'
    """
    import matplotlib.colors as mcolors

    from ..plotting import frequency_colors

    return {float(w): mcolors.to_hex(c) for w, c in frequency_colors(np.asarray(omega, float)).items()}


def _shifts(phases: np.ndarray, window: tuple[float, float]) -> list[float]:
    from ..plotting import _period_shifts

    return _period_shifts(phases, window)


def bound_data(bounds: Any, window: tuple[float, float]) -> list[dict[str, Any]]:
    """Every bound curve of ``bounds`` (a :class:`~qftopt.bounds.BoundSet`), combined and per spec.

    One entry per (layer, design frequency, kind): ``{"spec": None | j, "omega": w, "kind":
    "lower" | "upper" | "closure", "xs": [...], "ys": [...]}`` where ``xs``/``ys`` are lists of
    polylines (phase deg, dB) from :func:`qftopt.plotting.bound_curves`, repeated by 360 degrees
    to cover ``window``.  ``spec=None`` is the combined bound of all specs.

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 10)}, {"k": 1})
    >>> bs = qft.compute_bounds(qft.TemplateSet.from_plant(p, [1.0], points=3), [qft.RobustStability(1.2)])
    >>> sorted({d["kind"] for d in bound_data(bs, (-360.0, 0.0))})
    ['closure', 'lower', 'upper']
    """
    from ..plotting import bound_curves

    out: list[dict[str, Any]] = []
    layers: list[tuple[int | None, list]] = [(None, list(bounds.bounds))]
    if len(bounds.specs) > 1:
        layers += [(j, list(bounds.per_spec[j])) for j in range(len(bounds.specs))]
    for j, fbs in layers:
        for w, fb in zip(bounds.omega, fbs):
            if fb is None:
                continue
            curves = bound_curves(fb.phases_deg, fb.lo_db, fb.hi_db)
            shifts = _shifts(np.asarray(fb.phases_deg, float), window)
            for kind in ("lower", "upper", "closure"):
                polys = [p + np.array([s, 0.0]) for s in shifts for p in curves[kind]]
                out.append({"spec": j, "omega": float(w), "kind": kind,
                            "xs": [p[:, 0].tolist() for p in polys],
                            "ys": [np.clip(p[:, 1], -1e3, 1e3).tolist() for p in polys]})
    return out


def mcontour_data(window: tuple[float, float], levels: Sequence[float] | None = None) -> dict[str, list]:
    """M-contours ``|L/(1+L)| = M`` over the phase window (levels in dB, default
    :data:`qftopt.plotting.DEFAULT_M_CONTOURS_DB`), as multi-line columns ``xs``, ``ys``, ``m_db``.

    Examples
    --------
    >>> d = mcontour_data((-360.0, 0.0), [6.0])
    >>> len(d["xs"]) == len(d["ys"]) == len(d["m_db"]) >= 1
    True
    """
    from ..plotting import DEFAULT_M_CONTOURS_DB, _m_contour_curves

    xs, ys, ms = [], [], []
    for m in (DEFAULT_M_CONTOURS_DB if levels is None else levels):
        for c in _m_contour_curves(float(m), window):
            xs.append(c[:, 0].tolist())
            ys.append(np.clip(c[:, 1], -1e3, 1e3).tolist())
            ms.append(float(m))
    return {"xs": xs, "ys": ys, "m_db": ms}


def template_data(templates: Any, colors: dict[float, str]) -> dict[str, list]:
    """The plant templates at the design frequencies: columns ``x`` (phase deg), ``y`` (dB),
    ``omega``, ``color``, ``nominal`` (bool), from the :class:`~qftopt.templates.TemplateSet`.

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)}, {"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [1.0], points=3)
    >>> len(template_data(ts, frequency_hex(ts.omega))["x"])
    3
    """
    ph = np.asarray(templates.phase_deg, float)
    mag = np.asarray(templates.mag_db, float)
    n_w, n_p = ph.shape
    om = np.repeat(np.asarray(templates.omega, float), n_p)
    nominal = np.tile(np.arange(n_p) == templates.nominal_index, n_w)
    return {"x": ph.ravel().tolist(), "y": mag.ravel().tolist(), "omega": om.tolist(),
            "color": [colors[float(w)] for w in om], "nominal": nominal.tolist()}


def nominal_plant_data(templates: Any, grid: np.ndarray) -> dict[str, list]:
    """The nominal plant's response on ``grid``, sent to the browser once: ``omega``, ``mag_db``,
    ``phase_deg`` (continuous, :meth:`TemplateSet.nominal_response`), and ``nu``, the frequency the
    browser evaluates the elements at (:func:`element_frequency` of the templates' ``dt``).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("1/(s+1)", {})
    >>> d = nominal_plant_data(qft.TemplateSet.from_plant(p, [1.0]), np.array([1.0]))
    >>> round(d["phase_deg"][0], 3)
    -45.0
    """
    vals, ph = templates.nominal_response(grid)
    with np.errstate(divide="ignore"):
        mag = 20.0 * np.log10(np.abs(vals))
    return {"omega": np.asarray(grid, float).tolist(), "mag_db": mag.tolist(), "phase_deg": np.asarray(ph).tolist(),
            "nu": element_frequency(grid, getattr(templates, "dt", None)).tolist()}


def loop_data(templates: Any, controller: Any, grid: np.ndarray) -> dict[str, list]:
    """The nominal loop ``L0 = G P0`` on ``grid`` (:func:`qftopt.templates.loop_response`):
    columns ``omega``, ``x`` (phase deg), ``y`` (dB).

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("1/(s*(s+1))", {})
    >>> d = loop_data(qft.TemplateSet.from_plant(p, [1.0]), 2.0, np.array([1.0]))
    >>> round(d["x"][0], 1), round(d["y"][0], 2)
    (-135.0, 3.01)
    """
    from ..templates import loop_response

    L, ph = loop_response(templates, controller, grid)
    with np.errstate(divide="ignore"):
        mag = 20.0 * np.log10(np.abs(L))
    return {"omega": np.asarray(grid, float).tolist(), "x": np.asarray(ph, float).tolist(),
            "y": np.clip(mag, -1e3, 1e3).tolist()}


def marker_data(loop: dict[str, list], omega: Sequence[float], colors: dict[float, str]) -> dict[str, list]:
    """The loop's markers at the design frequencies (taken from ``loop``, whose grid holds them).

    Examples
    --------
    >>> marker_data({"omega": [1.0, 2.0], "x": [-90.0, -100.0], "y": [0.0, -3.0]}, [2.0], {2.0: "#000000"})["y"]
    [-3.0]
    """
    grid = np.asarray(loop["omega"], float)
    idx = [int(np.argmin(np.abs(grid - w))) for w in omega]
    return {"omega": [float(w) for w in omega], "x": [loop["x"][i] for i in idx], "y": [loop["y"][i] for i in idx],
            "color": [colors[float(w)] for w in omega], "label": [f"{w:g}" for w in omega]}


# ----------------------------------------------------------------------------- figures
def _critical_points(window: tuple[float, float]) -> list[float]:
    ks = range(math.floor((window[0] + 180.0) / 360.0), math.ceil((window[1] + 180.0) / 360.0) + 1)
    return [-180.0 + 360.0 * k for k in ks if window[0] <= -180.0 + 360.0 * k <= window[1]]


def bound_columns(items: list[dict[str, Any]], spec: int | None, omega: Sequence[float], kind: str,
                  colors: dict[float, str]) -> dict[str, list]:
    """Multi-line columns (``xs``, ``ys``, ``omega``, ``color``) of the bound curves of one kind for
    one layer (``spec``: None = the combined bound) at the frequencies ``omega`` (from :func:`bound_data`).

    Examples
    --------
    >>> items = [{"spec": None, "omega": 1.0, "kind": "lower", "xs": [[-180.0, -170.0]], "ys": [[1.0, 2.0]]}]
    >>> bound_columns(items, None, [1.0], "lower", {1.0: "#000000"})["color"]
    ['#000000']
    """
    keep = {float(w) for w in omega}
    out: dict[str, list] = {"xs": [], "ys": [], "omega": [], "color": []}
    for d in items:
        if d["spec"] == spec and d["kind"] == kind and d["omega"] in keep:
            out["xs"].extend(d["xs"])
            out["ys"].extend(d["ys"])
            out["omega"].extend([d["omega"]] * len(d["xs"]))
            out["color"].extend([colors[d["omega"]]] * len(d["xs"]))
    return out


def nichols_figure(*, bounds: dict[str, Any], mcontours: dict[str, list], templates: Any, loop: Any,
                   markers: Any, window: tuple[float, float], mag_window: tuple[float, float]) -> tuple[Any, dict]:
    """The Nichols chart: M-contours, the critical point, bounds (``bounds``: one source per kind,
    ``"lower"`` solid, ``"upper"`` dashed, ``"closure"`` thin), templates, the nominal loop
    (``loop`` source) and its design markers (``markers``, dragged by the caller's tool), hover
    readout (ω, dB, deg), zoom and pan.  Returns the figure and its renderers by role.
    """
    from bokeh.models import ColumnDataSource, HoverTool, Range1d
    from bokeh.plotting import figure

    fig = figure(width=760, height=560, x_axis_label="Open-loop phase (deg)",
                 y_axis_label="Open-loop magnitude (dB)", tools="pan,wheel_zoom,box_zoom,reset,save",
                 active_scroll="wheel_zoom", x_range=Range1d(*window), y_range=Range1d(*mag_window))
    fig.grid.grid_line_color = "#e6e6e6"
    rend: dict[str, Any] = {}
    rend["mcontours"] = fig.multi_line("xs", "ys", source=ColumnDataSource(mcontours), line_color="#b8b8b8",
                                       line_width=0.7)
    crit = _critical_points(window)
    rend["critical"] = fig.scatter(crit, [0.0] * len(crit), marker="cross", size=12, line_color="crimson",
                                   line_width=3)
    style = {"lower": ("solid", 1.6), "upper": ("dashed", 1.6), "closure": ("solid", 1.0)}
    for kind, src in bounds.items():
        dash, lw = style[kind]
        rend[f"bound-{kind}"] = fig.multi_line("xs", "ys", source=src, line_color="color", line_dash=dash,
                                               line_width=lw)
    rend["templates"] = fig.scatter("x", "y", source=templates, size=3, color="color", alpha=0.55)
    rend["loop"] = fig.line("x", "y", source=loop, line_color="black", line_width=1.8)
    rend["markers"] = fig.scatter("x", "y", source=markers, size=11, fill_color="color", line_color="black",
                                  line_width=1.2)
    fig.text("x", "y", text="label", source=markers, x_offset=7, y_offset=-4, text_font_size="9pt")
    rend["hover"] = HoverTool(renderers=[rend["loop"], rend["markers"]],
                              tooltips=[("ω", "@omega{0.000g} rad/s"), ("phase", "@x{0.0} deg"),
                                        ("magnitude", "@y{0.00} dB")])
    fig.add_tools(rend["hover"])
    return fig, rend


def pz_data(roots: Sequence[tuple[int, str, complex]]) -> dict[str, list]:
    """Pole-zero map columns from ``(element index, "pole" | "zero", root)`` triples: ``x`` (Re),
    ``y`` (Im), ``element``, ``what``, ``marker``.

    Examples
    --------
    >>> pz_data([(1, "pole", -2 + 0j)])["marker"]
    ['x']
    """
    return {"x": [float(r.real) for _, _, r in roots], "y": [float(r.imag) for _, _, r in roots],
            "element": [int(i) for i, _, _ in roots], "what": [w for _, w, _ in roots],
            "marker": ["x" if w == "pole" else "circle" for _, w, _ in roots]}


def pzmap_figure(source: Any, omega: Sequence[float], variable: str = "s") -> tuple[Any, Any]:
    """The controller's pole-zero map (poles x, zeros o) around the design band (``omega``: in the
    plane's frequency, ``variable`` ``"s"`` or ``"w'"``); returns ``(figure, renderer)`` (the renderer
    is what a ``PointDrawTool`` drags)."""
    from bokeh.models import HoverTool, Range1d, Span
    from bokeh.plotting import figure

    top = 1.5 * float(max(omega))
    fig = figure(width=420, height=360, x_axis_label=f"Re {variable} (rad/s)", y_axis_label=f"Im {variable} (rad/s)",
                 tools="pan,wheel_zoom,reset", active_scroll="wheel_zoom",
                 x_range=Range1d(-top, 0.1 * top), y_range=Range1d(-0.6 * top, 0.6 * top))
    fig.add_layout(Span(location=0, dimension="width", line_color="#999999", line_width=1))
    fig.add_layout(Span(location=0, dimension="height", line_color="#999999", line_width=1))
    r = fig.scatter("x", "y", source=source, marker="marker", size=13, line_width=2.5, line_color="#1f4e9e",
                    fill_color="white")
    fig.add_tools(HoverTool(renderers=[r], tooltips=[("", "@what (element @element)"), (variable, "@x{0.000g} + @y{0.000g}j")]))
    return fig, r


def closed_loop_data(templates: Any, controller_value: Any, prefilter_value: Any, grid: np.ndarray) -> dict[str, dict]:
    """Bode magnitudes of the closed-loop family on ``grid`` from the plants' responses
    (:meth:`TemplateSet.response`): envelopes (min/max over plants, dB) of ``|T|``, ``|S|`` and
    ``|F T|``; ``controller_value``/``prefilter_value`` are callables ``s -> G(s)``/``F(s)`` (F may
    be None), called at ``s = j nu`` with ``nu`` the :func:`element_frequency` (for sampled templates
    the w' frequency: the shapes of a discrete design are in w'); ``T`` also holds ``nu``.

    Examples
    --------
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)}, {"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [1.0], points=2)
    >>> d = closed_loop_data(ts, lambda s: 1.0 + 0 * s, None, np.array([1.0]))
    >>> round(d["T"]["max"][0], 3)          # |2/(j + 3)| in dB: the plant k = 2
    -3.979
    """
    nu = element_frequency(grid, getattr(templates, "dt", None))
    s = 1j * nu
    P = np.asarray(templates.response(grid), complex)
    G = np.asarray(controller_value(s), complex)[:, None]
    L = G * P
    with np.errstate(divide="ignore", invalid="ignore"):
        T = L / (1.0 + L)
        S = 1.0 / (1.0 + L)
        F = 1.0 if prefilter_value is None else np.asarray(prefilter_value(s), complex)[:, None]
        out = {}
        for name, X in (("T", T), ("S", S), ("FT", F * T)):
            db = 20.0 * np.log10(np.abs(X))
            out[name] = {"omega": grid.tolist(), "max": np.max(db, axis=1).tolist(), "min": np.min(db, axis=1).tolist()}
    out["T"]["nu"] = nu.tolist()
    return out


def bode_figure(title: str, y_label: str = "Magnitude (dB)") -> Any:
    """An empty log-frequency magnitude figure."""
    from bokeh.plotting import figure

    return figure(width=560, height=330, x_axis_type="log", title=title, x_axis_label="ω (rad/s)",
                  y_axis_label=y_label, tools="pan,wheel_zoom,box_zoom,reset,save", active_scroll="wheel_zoom")


def step_data(templates: Any, controller_tf: Any, prefilter_tf: Any, t: np.ndarray,
              max_plants: int = 60) -> dict[str, list]:
    """Step responses of ``F T`` over (up to ``max_plants`` of) the template plants with rational
    models, as multi-line columns ``xs``, ``ys``; empty without models.  Sampled templates (a
    discrete controller and prefilter): the responses at the sampling instants of ``t``'s span.

    Examples
    --------
    >>> import qftopt as qft, control
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)}, {"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [1.0], points=2)
    >>> d = step_data(ts, control.tf([1], [1]), None, np.linspace(0, 5, 6))
    >>> len(d["xs"])
    2
    """
    import control

    models = templates.models
    if models is None:
        return {"xs": [], "ys": []}
    n = templates.n_plants
    pick = np.unique(np.linspace(0, n - 1, min(n, max_plants)).round().astype(int))
    xs, ys = [], []
    F = 1 if prefilter_tf is None else prefilter_tf
    dt = getattr(templates, "dt", None)
    if dt is not None:                        # the sampling instants (every k-th shown: at most 1000)
        t = np.arange(0.0, float(t[-1]) + 0.5 * dt, dt * max(1, math.ceil(float(t[-1]) / dt / 1000)))
    for k in pick:
        if dt is None and np.any(np.asarray(models.delay)[k] != 0):
            continue
        P = control.tf(np.trim_zeros(np.asarray(models.num[k], float), "f"),
                       np.trim_zeros(np.asarray(models.den[k], float), "f"), *(() if dt is None else (dt,)))
        T = control.feedback(controller_tf * P, 1) * F
        with np.errstate(all="ignore"):                # an unstable loop's response grows: clipped below
            resp = control.step_response(T, T=t)
        xs.append(np.asarray(resp.time, float).tolist())
        ys.append(np.clip(np.asarray(resp.outputs, float).ravel(), -1e6, 1e6).tolist())
    return {"xs": xs, "ys": ys}


def step_figure() -> Any:
    """An empty step-response figure."""
    from bokeh.plotting import figure

    return figure(width=560, height=330, title="Step responses of F T over the plants", x_axis_label="t (s)",
                  y_axis_label="y", tools="pan,wheel_zoom,box_zoom,reset,save", active_scroll="wheel_zoom")


def sweep_figure(source: Any) -> tuple[Any, Any]:
    """The order sweep's Pareto chart: controller order vs high-frequency gain (dB), one point per
    structure (selectable to load it)."""
    from bokeh.models import HoverTool
    from bokeh.plotting import figure

    fig = figure(width=560, height=330, title="Order sweep: order vs high-frequency gain",
                 x_axis_label="controller poles", y_axis_label="k_hf (dB)", tools="tap,pan,wheel_zoom,reset")
    r = fig.scatter("poles", "hf_gain_db", source=source, size=12, color="color")
    fig.text("poles", "hf_gain_db", text="label", source=source, x_offset=8, y_offset=-4, text_font_size="9pt")
    fig.add_tools(HoverTool(renderers=[r], tooltips=[("structure", "@label"), ("k_hf", "@hf_gain_db{0.00} dB"),
                                                     ("status", "@status")]))
    return fig, r
