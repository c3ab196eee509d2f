"""Keyboard shortcuts of the studio page: Ctrl+Z (undo) and Ctrl+Shift+Z (redo).

A Panel ``ReactiveHTML`` component (defined once, at import, so that every session's page knows its
model): a document-wide ``keydown`` listener counts the presses into two parameters that the
session watches.  Keys typed into a text field are left alone (the field's own undo).
"""
from __future__ import annotations

import panel as pn
import param

__all__ = ["KeyShortcuts"]


class KeyShortcuts(pn.reactive.ReactiveHTML):
    """Counts Ctrl+Z (``undo_count``) and Ctrl+Shift+Z / Ctrl+Y (``redo_count``) presses on the page."""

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
    """}
