"""Readable ``repr`` for result dataclasses: scalars in full, everything bulky summarized.

A result's ``repr`` is read in a terminal or a notebook: it should say at a
glance whether the run succeeded and what it found, in a line or two, never
print a time series or a 33 KB array.  :func:`compact_repr` is assigned as
``__repr__`` of the result classes.
"""
from __future__ import annotations

import dataclasses
import enum
from typing import Any

import numpy as np

__all__ = ["compact_repr"]

_TEXT = 70       # characters of a string field shown
_ITEMS = 4       # a sequence or mapping longer than this is summarized


def _short(v: Any) -> str:
    if isinstance(v, enum.Enum):
        return repr(v.value)
    if isinstance(v, (bool, int, type(None))):
        return repr(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, str):
        return repr(v if len(v) <= _TEXT else v[:_TEXT - 3] + "...")
    if isinstance(v, np.ndarray):
        return f"array(shape={v.shape})" if v.size > _ITEMS else np.array2string(v, precision=4, separator=", ")
    if hasattr(v, "num") and hasattr(v, "den") and hasattr(v, "poles"):       # an LTI system
        try:
            return f"<{type(v).__name__} of order {len(np.atleast_1d(v.poles()))}>"
        except Exception:  # an exotic system: no order
            return f"<{type(v).__name__}>"
    if isinstance(v, (list, tuple)):
        if len(v) > _ITEMS or any(dataclasses.is_dataclass(x) for x in v):
            return f"<{len(v)} items>"
        return "(" + ", ".join(_short(x) for x in v) + ("," if len(v) == 1 else "") + ")"
    if isinstance(v, dict):
        if len(v) > _ITEMS:
            return f"<dict of {len(v)}>"
        return "{" + ", ".join(f"{k!r}: {_short(x)}" for k, x in v.items()) + "}"
    if dataclasses.is_dataclass(v):
        return f"<{type(v).__name__}>"
    text = repr(v)
    return text if len(text) <= _TEXT else f"<{type(v).__name__}>"


def compact_repr(self: Any) -> str:
    """``Name(field=value, ...)`` over the dataclass's repr fields, bulky values summarized.

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> import numpy as np
    >>> @dataclass
    ... class R:
    ...     success: bool
    ...     t: np.ndarray
    ...     __repr__ = compact_repr
    >>> R(True, np.zeros(5000))
    R(success=True, t=array(shape=(5000,)))
    """
    parts = [f"{f.name}={_short(getattr(self, f.name))}" for f in dataclasses.fields(self) if f.repr]
    return f"{type(self).__name__}({', '.join(parts)})"
