"""The studio's widgets and page layout (Panel + Bokeh), with the DOM hooks the browser tests use.

Every interactive element carries a ``qs-*`` CSS class (see docs/studio.md and the studio spec):
``qs-nichols``, ``qs-pzmap``, ``qs-elements``, ``qs-badge``, ``qs-verify-table``, ``qs-warnings``,
``qs-undo``, ``qs-redo``, ``qs-optimize``, ``qs-structure``, ``qs-cancel``, ``qs-progress``,
``qs-sweep``, ``qs-sweep-orders``, ``qs-sweep-chart``, ``qs-sweep-select``, ``qs-sweep-load``,
``qs-save``, ``qs-save-format``, ``qs-save-path``, ``qs-download``, ``qs-load``, ``qs-load-path``,
``qs-load-file``, ``qs-prefilter-view``, ``qs-prefilter-elements``, ``qs-design-prefilter``,
``qs-analysis``, ``qs-message``, ``qs-version``, ``qs-state`` (hidden JSON), ``qs-add-kind``,
``qs-add``, ``qs-remove``, ``qs-freq-toggles``, ``qs-spec-layer``, ``qs-templates-toggle``.
"""
from __future__ import annotations

import io
import logging
from typing import Any

from .nichols_js import marker_drag_callback, prefilter_marker_callback, prefilter_pz_callback, pz_drag_callback

_log = logging.getLogger(__name__)

__all__ = ["widgets", "page"]


def _html(cls: str, text: str = "", **kw: Any) -> Any:
    import panel as pn

    return pn.pane.HTML(text, css_classes=[cls], **kw)


def _button(st: Any, name: str, cls: str, fn: Any, color: str = "default") -> Any:
    import panel as pn

    b = pn.widgets.Button(label=name, css_classes=[cls], color=color)
    b.on_click(lambda event: _guard(st, fn))
    return b


def _guard(st: Any, fn: Any) -> None:
    """Run a button's action on the session's next tick (under Bokeh's document lock); an error
    becomes a message, never a dead session.

    Panel runs a widget's event callback as an asyncio task, outside the document lock, whenever a
    property change of the same document is still pending (after a drag on a Bokeh tool, say): a
    model changed there raises Bokeh's ``_pending_writes should be non-None`` and the click is lost.
    """
    st.later(fn)


def _key_component(st: Any) -> Any:
    from .keys import KeyShortcuts

    keys = KeyShortcuts(width=0, height=0, margin=0)
    keys.param.watch(lambda e: _guard(st, st.undo), "undo_count")
    keys.param.watch(lambda e: _guard(st, st.redo), "redo_count")
    return keys


def _element_table(source: Any, cls: str) -> Any:
    import panel as pn
    from bokeh.models import DataTable, NumberEditor, ScientificFormatter, StringFormatter, TableColumn

    fmt = ScientificFormatter(precision=5, power_limit_high=5, power_limit_low=-4, nan_format="")
    cols = [TableColumn(field="index", title="#", width=28, formatter=StringFormatter()),
            TableColumn(field="label", title="element", width=130),
            TableColumn(field="names", title="parameters", width=90),
            TableColumn(field="p1", title="1st", editor=NumberEditor(step=1e-9), formatter=fmt, width=90),
            TableColumn(field="p2", title="2nd", editor=NumberEditor(step=1e-9), formatter=fmt, width=90),
            TableColumn(field="p3", title="3rd", editor=NumberEditor(step=1e-9), formatter=fmt, width=90)]
    table = DataTable(source=source, columns=cols, editable=True, selectable=True, index_position=None,
                      width=530, height=190, reorderable=False, sortable=False)
    return table, pn.Column(pn.pane.Bokeh(table), css_classes=[cls])


def widgets(st: Any) -> dict[str, Any]:
    """Every widget of the page, by name, wired to the studio ``st``."""
    import panel as pn

    w: dict[str, Any] = {}
    w["badge"] = _html("qs-badge", sizing_mode="stretch_width")
    w["table"] = _html("qs-verify-table", sizing_mode="stretch_width")
    w["warnings"] = pn.pane.Markdown("", css_classes=["qs-warnings"], sizing_mode="stretch_width")
    w["message"] = _html("qs-message", sizing_mode="stretch_width")
    w["version"] = _html("qs-version")
    w["state"] = _html("qs-state", styles={"display": "none"})
    w["progress"] = _html("qs-progress", sizing_mode="stretch_width")
    w["undo"] = _button(st, "↶ Undo", "qs-undo", st.undo)
    w["redo"] = _button(st, "↷ Redo", "qs-redo", st.redo)
    w["structure"] = pn.widgets.TextInput(label="structure (Z/P; empty: from the elements)", value="",
                                          css_classes=["qs-structure"], width=230)
    w["optimize"] = _button(st, "Optimize from here", "qs-optimize", lambda: st.optimize(w["structure"].value),
                            "primary")
    w["cancel"] = _button(st, "Cancel", "qs-cancel", st.cancel, "warning")
    w["orders"] = pn.widgets.TextInput(label="sweep orders", value="0/1,1/1,1/2,2/2,2/3",
                                       css_classes=["qs-sweep-orders"], width=230)
    w["sweep"] = _button(st, "Order sweep", "qs-sweep", lambda: st.sweep(w["orders"].value))
    w["sweep_select"] = pn.widgets.Select(label="sweep point", options={}, css_classes=["qs-sweep-select"],
                                          width=230)
    w["sweep_load"] = _button(st, "Load point", "qs-sweep-load",
                              lambda: st.load_sweep_point(w["sweep_select"].value)
                              if w["sweep_select"].value is not None else st.message("no sweep point", error=True))
    w["design_prefilter"] = _button(st, "Design prefilter", "qs-design-prefilter", st.design_prefilter)
    w["add_kind"] = pn.widgets.Select(label="add element", options=_kinds(), value="real_pole",
                                      css_classes=["qs-add-kind"], width=160)
    w["add"] = _button(st, "Add", "qs-add", lambda: st.add_element(w["add_kind"].value))
    w["remove"] = _button(st, "Remove selected", "qs-remove", lambda: _remove_selected(st))
    w["f_add"] = _button(st, "Add to F", "qs-prefilter-add", lambda: st.add_element(w["add_kind"].value,
                                                                                    prefilter=True))
    w["save_format"] = pn.widgets.Select(label="format", options=["toml", "json", "python"], value="toml",
                                         css_classes=["qs-save-format"], width=100)
    w["save_path"] = pn.widgets.TextInput(label="save to (path)", placeholder="design.toml",
                                          css_classes=["qs-save-path"], width=260)
    w["save"] = _button(st, "Save", "qs-save", lambda: st.save(w["save_path"].value,
                                                             default_fmt=w["save_format"].value)
                        if w["save_path"].value
                        else st.message("save: type a file name (.toml, .json, .py)", error=True))
    w["download"] = pn.widgets.FileDownload(callback=lambda: io.StringIO(st.document(w["save_format"].value)),
                                            filename="design.toml", label="Download", css_classes=["qs-download"],
                                            width=160)
    w["save_format"].param.watch(lambda e: setattr(w["download"], "filename", "design." + {
        "toml": "toml", "json": "json", "python": "py"}[e.new]), "value")
    w["load_path"] = pn.widgets.TextInput(label="load (path)", placeholder="design.toml",
                                          css_classes=["qs-load-path"], width=260)
    w["load"] = _button(st, "Load", "qs-load", lambda: st.load(w["load_path"].value))
    w["plant_text"] = pn.widgets.TextAreaInput(label="[plant] (problem-file TOML)", value=st.plant_text(),
                                               css_classes=["qs-plant-toml"], height=150, width=640)
    w["plant_apply"] = _button(st, "Apply plant (opens a new page)", "qs-plant-apply",
                               lambda: st.apply_plant(w["plant_text"].value))
    w["load_file"] = pn.widgets.FileInput(accept=".toml,.json", css_classes=["qs-load-file"], width=260)
    w["load_file"].param.watch(lambda e: _guard(st, lambda: st.load_bytes(e.new, w["load_file"].filename)),
                               "value")
    w["keys"] = _key_component(st)
    return w


def _kinds() -> list[str]:
    from .app import _KIND_CHOICES

    return list(_KIND_CHOICES)


def _remove_selected(st: Any) -> None:
    sel = list(st.sources["elements"].selected.indices)
    if not sel:
        st.message("select an element row first", error=True)
        return
    st.remove_element(int(sel[0]))


def _nichols(st: Any) -> tuple[Any, dict]:
    from bokeh.models import PointDrawTool

    from . import views

    fig, rend = views.nichols_figure(bounds={k: st.sources[f"bound-{k}"] for k in ("lower", "upper", "closure")},
                                     mcontours=st.sources["mcontours"], templates=st.sources["templates"],
                                     loop=st.sources["loop"], markers=st.sources["markers"], window=st.window,
                                     mag_window=_mag_window(st, st.sources["loop"].data["y"]))
    tool = PointDrawTool(renderers=[rend["markers"]], add=False, description="drag a loop marker")
    fig.add_tools(tool)
    fig.toolbar.active_drag = tool
    st.sources["markers"].js_on_change("change", marker_drag_callback(st.sources, rend["hover"],
                                                                      st.tables.get("elements")))
    return fig, rend


def _mag_window(st: Any, loop_db: list[float]) -> tuple[float, float]:
    import math

    import numpy as np

    vals = []
    for d in st.bound_items:
        if d["spec"] is None:
            for ys in d["ys"]:
                vals.extend(y for y in ys if abs(y) < 150)
    grid = np.asarray(st.sources["loop"].data["omega"])
    band = (grid >= st.omega.min()) & (grid <= st.omega.max())
    vals.extend(np.asarray(loop_db)[band][np.abs(np.asarray(loop_db)[band]) < 150].tolist())
    lo, hi = (min(vals), max(vals)) if vals else (-60.0, 40.0)
    lo, hi = min(lo, -30.0), max(hi, 30.0)
    pad = 0.06 * (hi - lo)
    return 10 * math.floor((lo - pad) / 10), 10 * math.ceil((hi + pad) / 10)


def _toggles(st: Any, rend: dict) -> Any:
    import panel as pn

    labels = {f"{w:g}": float(w) for w in st.bounds.omega}
    freq = pn.widgets.CheckButtonGroup(label="design frequencies", options=list(labels), value=list(labels),
                                       css_classes=["qs-freq-toggles"])
    layers = {"all specs": None}
    if len(st.problem.specs) > 1:
        layers.update({f"{j}: {s.kind}": j for j, s in enumerate(st.problem.specs)})
    layer = pn.widgets.RadioButtonGroup(label="bounds of", options=list(layers), value="all specs",
                                        css_classes=["qs-spec-layer"])
    tmpl = pn.widgets.Checkbox(label="templates", value=True, css_classes=["qs-templates-toggle"])

    def update(*_: Any) -> None:
        st.show_bounds(layers[layer.value], [labels[x] for x in freq.value], tmpl.value)

    for wdg in (freq, layer, tmpl):
        wdg.param.watch(update, "value")
    return pn.Row(freq, layer, tmpl)


def _pzmap(st: Any) -> Any:
    import panel as pn
    from bokeh.models import HoverTool, PointDrawTool

    from . import views

    fig, r = views.pzmap_figure(st.sources["pz"], st.nu(st.omega), "s" if st.dt is None else "w'")
    st.pz_ranges["pz"] = (fig.x_range, fig.y_range)
    st.fit_pz_ranges()
    tool = PointDrawTool(renderers=[r], add=False, description="drag a pole or zero")
    fig.add_tools(tool)
    fig.toolbar.active_drag = tool
    st.sources["pz"].js_on_change("change", pz_drag_callback(st.sources, st.tables.get("elements"),
                                                             fig.select_one(HoverTool)))
    return pn.Column(pn.pane.Bokeh(fig), css_classes=["qs-pzmap"])


def _prefilter_pzmap(st: Any) -> Any:
    import panel as pn
    from bokeh.models import HoverTool, PointDrawTool

    from . import views

    fig, r = views.pzmap_figure(st.sources["fpz"], st.nu(st.omega), "s" if st.dt is None else "w'")
    st.pz_ranges["fpz"] = (fig.x_range, fig.y_range)
    st.fit_pz_ranges()
    fig.height, fig.width = 300, 360
    fig.title.text = "Prefilter poles and zeros (drag them)"
    tool = PointDrawTool(renderers=[r], add=False, description="drag a pole or zero of F")
    fig.add_tools(tool)
    fig.toolbar.active_drag = tool
    st.sources["fpz"].js_on_change("change", prefilter_pz_callback(st.sources, st.tables.get("prefilter"),
                                                                   fig.select_one(HoverTool)))
    return pn.Column(pn.pane.Bokeh(fig), css_classes=["qs-prefilter-pzmap"])


def _prefilter_view(st: Any) -> Any:
    import panel as pn
    from bokeh.models import PointDrawTool

    from . import views

    fig = views.bode_figure("Prefilter: max and min |F T| over the plants vs the tracking tolerances")
    src = st.sources["ft"]
    fig.varea("omega", "min", "max", source=src, fill_color="#1f77b4", fill_alpha=0.25, legend_label="|F T| spread")
    fig.line("omega", "max", source=src, line_color="#1f77b4", line_width=1.5)
    fig.line("omega", "min", source=src, line_color="#1f77b4", line_width=1.5)
    fig.line("omega", "tu", source=src, line_color="black", line_dash="dashed", line_width=1.5,
             legend_label="|Tu|, |Tl|")
    fig.line("omega", "tl", source=src, line_color="black", line_dash="dashed", line_width=1.5)
    r = fig.scatter("x", "y", source=st.sources["fmarkers"], size=10, fill_color="white", line_color="#1f77b4",
                    line_width=2, legend_label="drag: F's gain")
    tool = PointDrawTool(renderers=[r], add=False, description="drag a marker: the prefilter's gain")
    fig.add_tools(tool)
    fig.toolbar.active_drag = tool
    st.sources["fmarkers"].js_on_change("change", prefilter_marker_callback(st.sources, st.tables.get("prefilter")))
    fig.legend.location = "bottom_left"
    return pn.Column(pn.pane.Bokeh(fig), css_classes=["qs-prefilter-view"])


def _analysis(st: Any) -> Any:
    import panel as pn

    from . import views

    figs = []
    for name, title in (("T", "|T| = |L/(1+L)| over the plants"), ("S", "|S| = |1/(1+L)| over the plants")):
        f = views.bode_figure(title)
        src = st.sources[name]
        f.varea("omega", "min", "max", source=src, fill_color="#444444", fill_alpha=0.2)
        f.line("omega", "max", source=src, line_color="black", line_width=1.4)
        f.line("omega", "min", source=src, line_color="black", line_width=1.0, line_dash="dotted")
        figs.append(f)
    sf = views.step_figure()
    sf.multi_line("xs", "ys", source=st.sources["step"], line_color="#1f77b4", line_alpha=0.35)
    sf.line("t", "lower", source=st.sources["step_tol"], line_color="black", line_dash="dashed", line_width=1.6)
    sf.line("t", "upper", source=st.sources["step_tol"], line_color="black", line_dash="dashed", line_width=1.6)
    figs.append(sf)
    from bokeh.layouts import column

    return pn.Column(pn.pane.Bokeh(column(*figs)), css_classes=["qs-analysis"])


def _sweep_chart(st: Any) -> Any:
    import panel as pn

    from . import views

    fig, r = views.sweep_figure(st.sources["sweep"])

    def tapped(attr: str, old: Any, new: Any) -> None:
        if new:
            idx = st.sources["sweep"].data["index"][new[0]]
            st.w["sweep_select"].value = idx

    st.sources["sweep"].selected.on_change("indices", tapped)
    return pn.Column(pn.pane.Bokeh(fig), css_classes=["qs-sweep-chart"])


def page(st: Any) -> Any:
    """The whole page of one studio session."""
    import panel as pn

    w = st.w
    table, table_pane = _element_table(st.sources["elements"], "qs-elements")
    st.tables["elements"] = table
    fig, rend = _nichols(st)
    title = st.problem.name or (st.problem.source.name if st.problem.source is not None else "problem")
    header = pn.Row(pn.pane.HTML(f"<h2 style='margin:4px 0'>qftopt studio: {title}</h2>"), w["version"],
                    w["undo"], w["redo"], w["keys"])
    left = pn.Column(pn.Column(pn.pane.Bokeh(fig), css_classes=["qs-nichols"]), _toggles(st, rend), w["badge"],
                     w["message"], w["warnings"], w["state"], width=790)
    plane = "" if st.dt is None else (f" (sampled, T = {st.dt:g} s: the elements are factors in w' = "
                                      "(2/T)(z-1)/(z+1), evaluated at nu = (2/T) tan(omega T/2))")
    elements = pn.Column(f"### Controller G (type to edit; select a row to drag that element){plane}",
                         table_pane,
                         pn.Row(w["add_kind"], w["add"], w["remove"]), _pzmap(st))
    optimize = pn.Column("### Optimizer", pn.Row(w["structure"], w["optimize"], w["cancel"]), w["progress"],
                         pn.Row(w["orders"], w["sweep"]), pn.Row(w["sweep_select"], w["sweep_load"]))
    files = pn.Column("### Files", pn.Row(w["save_format"], w["save_path"], w["save"], w["download"]),
                      pn.Row(w["load_path"], w["load"], w["load_file"]))
    verification = pn.Column("### Verification", w["table"])

    ftable, ftable_pane = _element_table(st.sources["prefilter"], "qs-prefilter-elements")
    st.tables["prefilter"] = ftable
    prefilter = pn.Column(ftable_pane, pn.Row(w["f_add"], w["design_prefilter"]),
                          pn.Row(_prefilter_view(st), _prefilter_pzmap(st)))
    # the views below the editor are tabs, each drawn when first shown (Panel's dynamic tabs): a page of
    # 8 figures took 2.9 s from the URL to the loop drawn, on 2 cores (browser tests, 2026-12-22)
    views_below = pn.Tabs(("Analysis: |T|, |S|, steps", _analysis(st)), ("Prefilter F", prefilter),
                          ("Order sweep", _sweep_chart(st)),
                          ("Plant", pn.Column("The plant as in a problem file: the expression in s (in z with "
                                              "variable = \"z\") and the parameters, read by the problem "
                                              "files' safe parser.",
                                              w["plant_text"], w["plant_apply"])),
                          dynamic=True, css_classes=["qs-views"])
    return pn.Column(header, pn.Row(left, pn.Column(elements, optimize, files)), verification, views_below,
                     css_classes=["qs-page"])
