"""Keyboard shortcuts of the studio page: Ctrl+Z (undo) and Ctrl+Shift+Z (redo); the keyboard focus
of the element tables' cell editors.

A Panel ``ReactiveHTML`` component (defined once, at import, so that every session's page knows its
model): a document-wide ``keydown`` listener counts the presses into two parameters that the
session watches.  Keys typed into a text field are left alone (the field's own undo).

The same script gives a table cell's editor the keyboard focus.  Bokeh's ``DataTable`` opens its
cell editor (double click, or Enter on the active cell) inside the shadow roots of Panel's page, and
its own ``focus()`` leaves the keyboard on SlickGrid's hidden focus sink: the typed digits went
nowhere and Enter committed the old value (found by the browser tests, Bokeh 3.9 / Panel 1.9).  After
a double click on a cell, or Enter outside a text field, the editor's ``<input>`` is focused and its
text selected.
"""
from __future__ import annotations

import panel as pn
import param

__all__ = ["KeyShortcuts"]


class KeyShortcuts(pn.reactive.ReactiveHTML):
    """Counts Ctrl+Z (``undo_count``) and Ctrl+Shift+Z / Ctrl+Y (``redo_count``) presses on the page;
    focuses the element tables' cell editors (see the module's docstring)."""

    undo_count = param.Integer(default=0)
    redo_count = param.Integer(default=0)
    _template = '<div id="keys" class="qs-keys" style="display:none"></div>'
    _scripts = {"render": """
        const onkey = (e) => {
          if (!(e.ctrlKey || e.metaKey)) return;
          const k = e.key.toLowerCase();
          if (k !== 'z' && k !== 'y') return;
          const t = e.composedPath ? e.composedPath()[0] : e.target;
          if (t && (t.tagName === 'INPUT' || t.tagName === 'TEXTAREA')) return;
          e.preventDefault();
          if (e.shiftKey || k === 'y') data.redo_count = data.redo_count + 1;
          else data.undo_count = data.undo_count + 1;
        };
        if (window._qs_keys) document.removeEventListener('keydown', window._qs_keys);
        window._qs_keys = onkey;
        document.addEventListener('keydown', onkey);
        const deepInput = (root) => {
          for (const n of root.querySelectorAll('*')) {
            if (n.tagName === 'INPUT') return n;
            if (n.shadowRoot) { const f = deepInput(n.shadowRoot); if (f) return f; }
          }
          return null;
        };
        const focusEditor = (e) => {
          if (e.type === 'keydown' && e.key !== 'Enter') return;
          const path = e.composedPath ? e.composedPath() : [e.target];
          const t = path[0];
          if (t && (t.tagName === 'INPUT' || t.tagName === 'TEXTAREA')) return;
          const cell = path.find(n => n.classList && n.classList.contains('slick-cell'));
          const root = cell != null ? null : (t && t.getRootNode ? t.getRootNode() : null);
          const tries = (k) => {
            const c = cell != null ? cell : (root && root.querySelector ? root.querySelector('.slick-cell.active') : null);
            const inp = c != null ? deepInput(c) : null;
            if (inp != null) { inp.focus(); inp.select(); }
            else if (k < 20) setTimeout(() => tries(k + 1), 10);
          };
          setTimeout(() => tries(0), 0);
        };
        if (window._qs_editor_focus) {
          document.removeEventListener('dblclick', window._qs_editor_focus, true);
          document.removeEventListener('keydown', window._qs_editor_focus, true);
        }
        window._qs_editor_focus = focusEditor;
        document.addEventListener('dblclick', focusEditor, true);
        document.addEventListener('keydown', focusEditor, true);
    """}
