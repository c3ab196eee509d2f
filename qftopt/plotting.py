"""Plots: templates, bounds and loops on the Nichols chart, closed-loop Bode and step plots.

This is the only module of qftopt that imports matplotlib.  It never selects a
backend: scripts and the CLI choose one (``matplotlib.use("Agg")`` for files).
Every function draws on a given Axes (``ax=``) or on a new figure, and returns
a :class:`QFTPlot`: the Axes it drew on (``.ax``, ``.figure``) and the artists
it added, grouped by role (``.artists["bound-lower"]``, ``["loop"]``, ...).  A
``QFTPlot`` also answers every Axes method and attribute itself, so
``plot_nichols(...).set_title("x")`` and ``save_figure(p.figure, ...)`` work.

Conventions (as in the QFT literature and toolboxes):

* Nichols chart: x = phase in degrees (continuous, not wrapped), y = magnitude
  in dB.
* Bounds: a *lower* bound (allowed above it, forbidden below) is a **solid**
  line, an *upper* bound (allowed below it, forbidden above) is **dashed**;
  one colour per design frequency, the same colour as that frequency's
  template and its marker on the nominal loop.
* Closed forbidden regions (M-circle-like contours) and allowed islands are
  drawn closed: where such a region ends on the phase grid, its lower and upper
  edges are joined by a thin solid "closure" segment.

Artists carry a ``gid`` so that they can be found again (tests, post-editing):
``"qft-bound-lower:<omega>"``, ``"qft-bound-upper:<omega>"``,
``"qft-bound-closure:<omega>"``, ``"qft-template:<omega>"``,
``"qft-template-nominal:<omega>"``, ``"qft-loop"``, ``"qft-loop-marker:<omega>"``,
``"qft-mcontour:<M dB>"``, ``"qft-critical"``, ``"qft-family"``,
``"qft-tolerance-lower"``, ``"qft-tolerance-upper"`` (``<omega>`` formatted
with ``:g``).
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.collections as mcoll
import matplotlib.colors as mcolors
import matplotlib.lines as mlines
import numpy as np

from .exceptions import InputError

__all__ = [
    "QFTPlot",
    "frequency_colors",
    "bound_curves",
    "plot_templates",
    "plot_bounds",
    "plot_nichols",
    "plot_closed_loop_bode",
    "plot_step_family",
    "save_figure",
    "DEFAULT_M_CONTOURS_DB",
]

DEFAULT_M_CONTOURS_DB: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 3.0, 6.0, 0.0, -1.0, -3.0, -6.0, -12.0, -20.0,
                                             -40.0)
"""Closed-loop magnitudes ``|L/(1+L)|`` (dB) of the default Nichols-chart M-contours."""

_MAG_CAP_DB = 150.0  # automatic magnitude limits never go beyond +-this
_M_GREY = "0.72"


# ----------------------------------------------------------------------------- the result
class QFTPlot:
    """What a plot function drew: its Axes and its artists by role.

    Attributes
    ----------
    ax : matplotlib Axes
    figure : matplotlib Figure
    artists : dict of str to list
        The artists the call added, keyed by their role: the ``gid`` without
        its ``"qft-"`` prefix and its ``":<omega>"`` suffix (``"bound-lower"``,
        ``"template"``, ``"loop"``, ``"mcontour"``, ...); artists without a
        ``gid`` (titles, legends, ...) under ``"other"``.

    Notes
    -----
    Any other attribute is the Axes' own (``p.set_xlim(...)``, ``p.lines``),
    so code that treated the return value as the Axes keeps working.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> p = plot_time_series(np.linspace(0, 1, 5), {"y": np.ones(5)})
    >>> p.ax is p.figure.axes[0], len(p.artists["other"]) >= 1
    (True, True)
    """

    __slots__ = ("ax", "figure", "artists")

    def __init__(self, ax: Any, artists: dict[str, list[Any]]) -> None:
        self.ax = ax
        self.figure = ax.figure
        self.artists = artists

    def __getattr__(self, name: str) -> Any:
        return getattr(object.__getattribute__(self, "ax"), name)

    def __repr__(self) -> str:
        roles = ", ".join(f"{k}: {len(v)}" for k, v in self.artists.items())
        return f"QFTPlot({roles})"

    @staticmethod
    def collect(ax: Any, before: set[int]) -> QFTPlot:
        """The plot of the artists of ``ax`` not in ``before`` (ids)."""
        groups: dict[str, list[Any]] = {}
        for a in ax.get_children():
            if id(a) in before:
                continue
            gid = a.get_gid()
            key = "other" if not gid else str(gid).removeprefix("qft-").split(":")[0]
            groups.setdefault(key, []).append(a)
        return QFTPlot(ax, groups)


def _unwrap_ax(ax: Any) -> Any:
    return ax.ax if isinstance(ax, QFTPlot) else ax


def _returns_plot(fn: Any) -> Any:
    """Let a plot function that returns its Axes return the :class:`QFTPlot` of what it added."""
    sig = inspect.signature(fn)

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> QFTPlot:
        bound = sig.bind(*args, **kwargs)
        ax_in = _unwrap_ax(bound.arguments.get("ax"))
        if "ax" in bound.arguments:
            bound.arguments["ax"] = ax_in
        if ax_in is not None and not hasattr(ax_in, "get_children"):
            raise InputError(f"ax must be a matplotlib Axes, got {type(ax_in).__name__}")
        before = set() if ax_in is None else {id(a) for a in ax_in.get_children()}
        ax = _unwrap_ax(fn(*bound.args, **bound.kwargs))
        if ax_in is None:             # our figure: lay it out so that an outside legend is not clipped
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ax.figure.tight_layout()
        return QFTPlot.collect(ax, before)

    return wrapper


# ----------------------------------------------------------------------------- helpers
def _new_axes(ax: Any, figsize: tuple[float, float] = (8.0, 6.0)) -> Any:
    if ax is not None:
        if not hasattr(ax, "add_collection"):
            raise InputError(f"ax must be a matplotlib Axes, got {type(ax).__name__}")
        return ax
    import matplotlib.pyplot as plt  # lazily: never at import time

    _, ax = plt.subplots(figsize=figsize)
    return ax


def _fmt_omega(w: float) -> str:
    return f"{w:g}"


def _omega_label(w: float) -> str:
    return f"ω = {w:g} rad/s"


def _select_omega(reference: np.ndarray, omega: Any, what: str) -> np.ndarray:
    """Indices into ``reference`` of the requested design frequencies (all if None)."""
    if omega is None:
        return np.arange(reference.size)
    req = np.atleast_1d(np.asarray(omega, dtype=float)).ravel()
    idx = []
    for w in req:
        hit = np.flatnonzero(np.isclose(reference, w, rtol=1e-9, atol=0.0))
        if hit.size == 0:
            raise InputError(f"{what}: omega={w:g} rad/s is not one of the design frequencies "
                             f"({', '.join(_fmt_omega(x) for x in reference)})")
        idx.append(int(hit[0]))
    return np.array(sorted(set(idx)), dtype=int)


def frequency_colors(omega: Any, colors: Any = None) -> dict[float, tuple[float, float, float, float]]:
    """One colour per design frequency, shared by templates, bounds and loop markers.

    Parameters
    ----------
    omega : array_like
        All design frequencies (rad/s): colours are assigned by position in
        this list, so that plots of subsets stay consistent.
    colors : None, str, Colormap, sequence or mapping, optional
        ``None``: the qualitative ``tab10`` cycle for up to 10 frequencies,
        else samples of the sequential ``viridis`` colormap (low to high
        frequency).  A colormap (or its name) is sampled over the frequencies;
        a sequence gives one colour per frequency of ``omega``; a mapping
        ``{omega: colour}`` overrides the defaults of the frequencies it names.

    Returns
    -------
    dict
        ``{omega: RGBA tuple}``.

    Examples
    --------
    >>> c = frequency_colors([0.1, 1.0, 10.0])
    >>> len(c), c[1.0] != c[10.0]
    (3, True)
    """
    om = np.atleast_1d(np.asarray(omega, dtype=float)).ravel()
    n = om.size

    def sample(cmap: Any) -> list:
        if n == 1:
            return [cmap(0.1)]
        return [cmap(x) for x in np.linspace(0.0, 0.9, n)]

    base: list
    if colors is None or isinstance(colors, Mapping):
        if n <= 10:
            tab = matplotlib.colormaps["tab10"]
            base = [tab(i) for i in range(n)]
        else:
            base = sample(matplotlib.colormaps["viridis"])
    elif isinstance(colors, str) and colors in matplotlib.colormaps:
        base = sample(matplotlib.colormaps[colors])
    elif isinstance(colors, mcolors.Colormap):
        base = sample(colors)
    elif isinstance(colors, str):
        try:
            base = [mcolors.to_rgba(colors)] * n
        except ValueError:
            raise InputError(f"colors: {colors!r} is neither a colormap name nor a colour") from None
    elif isinstance(colors, Sequence):
        if len(colors) != n:
            raise InputError(f"colors: got {len(colors)} colours for {n} design frequencies")
        base = list(colors)
    else:
        raise InputError(f"colors must be None, a colormap, a sequence or a mapping; got {type(colors).__name__}")
    try:
        out = {float(w): mcolors.to_rgba(c) for w, c in zip(om, base)}
        if isinstance(colors, Mapping):
            for w, c in colors.items():
                hit = np.flatnonzero(np.isclose(om, float(w), rtol=1e-9, atol=0.0))
                if hit.size == 0:
                    raise InputError(f"colors: omega={float(w):g} rad/s is not a design frequency")
                out[float(om[hit[0]])] = mcolors.to_rgba(c)
    except ValueError as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"colors: invalid colour ({exc})") from None
    return out


def _finite(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float).ravel()
    return x[np.isfinite(x)]


# ----------------------------------------------------------------------------- bound geometry
def _forbidden_columns(lo: np.ndarray, hi: np.ndarray) -> list[list[tuple[float, float]]]:
    """Per phase, the sorted forbidden intervals ``(bottom, top)`` between the allowed ones.

    ``bottom`` is the upper end (``hi``) of the allowed interval below (or
    ``-inf``), ``top`` the lower end (``lo``) of the allowed interval above (or
    ``+inf``).
    """
    cols = []
    for lrow, hrow in zip(lo, hi):
        ok = ~(np.isnan(lrow) | np.isnan(hrow))
        lr, hr = lrow[ok], hrow[ok]
        order = np.argsort(lr, kind="stable")
        lr, hr = lr[order], hr[order]
        f = []
        prev = -np.inf
        for a, b in zip(lr, hr):
            if a > prev:
                f.append((prev, float(a)))
            prev = max(prev, float(b))
        if prev < np.inf:
            f.append((prev, np.inf))
        cols.append(f)
    return cols


def _components(A: list[tuple[float, float]], B: list[tuple[float, float]]) -> list[tuple[list[int], list[int]]]:
    """Connected components of the overlap graph between two columns' forbidden intervals."""
    na, nb = len(A), len(B)
    parent = list(range(na + nb))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, (ab, at) in enumerate(A):
        for b, (bb, bt) in enumerate(B):
            if ab < bt and bb < at:
                ra, rb = find(a), find(na + b)
                if ra != rb:
                    parent[rb] = ra
    groups: dict[int, tuple[list[int], list[int]]] = {}
    for x in range(na + nb):
        g = groups.setdefault(find(x), ([], []))
        (g[0] if x < na else g[1]).append(x if x < na else x - na)
    comps = list(groups.values())
    # Fallback for thin regions that move more than their own height in one phase step (no
    # overlap): unmatched finite intervals lying in the same slot between matched groups are
    # paired by rank when both columns have the same number of them and they are close.
    matched = [g for g in comps if g[0] and g[1]]
    lone_a = [g[0][0] for g in comps if not g[1]]
    lone_b = [g[1][0] for g in comps if not g[0]]
    if not lone_a or not lone_b:
        return comps

    def slot(idx: int, side: int) -> int:
        return sum(1 for g in matched if max(g[side]) < idx)

    paired_a: set[int] = set()
    paired_b: set[int] = set()
    extra = []
    for sl in {slot(a, 0) for a in lone_a}:
        sa = [a for a in lone_a if slot(a, 0) == sl and np.all(np.isfinite(A[a]))]
        sb = [b for b in lone_b if slot(b, 1) == sl and np.all(np.isfinite(B[b]))]
        if not sa or len(sa) != len(sb):
            continue
        for a, b in zip(sa, sb):
            (ab, at), (bb, bt) = A[a], B[b]
            gap = max(bb - at, ab - bt)
            if gap <= max(6.0, 3.0 * max(at - ab, bt - bb)):
                extra.append(([a], [b]))
                paired_a.add(a)
                paired_b.add(b)
    if not extra:
        return comps
    keep = [g for g in comps if not ((not g[1] and g[0][0] in paired_a) or (not g[0] and g[1][0] in paired_b))]
    return keep + extra


def bound_curves(phases_deg: Any, lo_db: Any, hi_db: Any) -> dict[str, list[np.ndarray]]:
    """The boundary curves of a multi-valued bound, as polylines on the Nichols chart.

    At each phase the allowed set is a union of intervals; between them lie
    forbidden intervals.  A forbidden interval at phase ``i`` and one at
    phase ``i+1`` belong to the same forbidden region when they overlap in
    magnitude (the 1-D analogue of marching squares: it is exact for the
    connectivity of the piecewise-linear region, needs no threshold and
    handles regions appearing, ending, splitting and merging).  For every
    connected group of overlapping intervals, its lowest edge continues to
    the lowest edge on the next phase and its highest edge to the highest;
    the edges of allowed gaps inside a group, and of forbidden intervals
    without a neighbour, are joined by vertical *closures* at the last phase
    where they exist, so closed contours are drawn closed.  Nothing is
    closed at the ends of the phase grid (the region may continue in the
    next 360-degree period).

    Parameters
    ----------
    phases_deg : array_like, shape (n_phase,)
        Increasing phase grid (deg).
    lo_db, hi_db : array_like, shape (n_phase, K)
        Allowed intervals per phase (NaN padding, ``-inf``/``inf`` for
        unbounded ends), as in :class:`~qftopt.bounds.FrequencyBound`.

    Returns
    -------
    dict
        ``"lower"``: polylines ``(n, 2)`` of (phase, dB) through finite
        ``lo_db`` values (lower bounds: allowed above); ``"upper"``: through
        finite ``hi_db`` values (upper bounds: allowed below); ``"closure"``:
        two-point vertical segments ``[(phase, lo), (phase, hi)]`` joining a
        ``lo_db`` value and a ``hi_db`` value at the same phase (the lo end
        is above the hi end where a forbidden region ends, below it where an
        allowed island ends).

    Examples
    --------
    >>> import numpy as np
    >>> ph = np.array([-200.0, -190.0, -180.0, -170.0])
    >>> lo = np.array([[-np.inf, np.nan], [-np.inf, 6.0], [-np.inf, 8.0], [-np.inf, np.nan]])
    >>> hi = np.array([[np.inf, np.nan], [-3.0, np.inf], [-4.0, np.inf], [np.inf, np.nan]])
    >>> c = bound_curves(ph, lo, hi)          # a closed forbidden island from -190 to -180 deg
    >>> [p.tolist() for p in c["lower"]], [p.tolist() for p in c["upper"]]
    ([[[-190.0, 6.0], [-180.0, 8.0]]], [[[-190.0, -3.0], [-180.0, -4.0]]])
    >>> sorted(s[:, 0].tolist() for s in c["closure"])
    [[-190.0, -190.0], [-180.0, -180.0]]
    """
    ph = np.asarray(phases_deg, dtype=float).ravel()
    lo = np.atleast_2d(np.asarray(lo_db, dtype=float))
    hi = np.atleast_2d(np.asarray(hi_db, dtype=float))
    if lo.shape != hi.shape or lo.shape[0] != ph.size:
        raise InputError(f"bound arrays: lo_db {lo.shape} and hi_db {hi.shape} must both be (n_phase={ph.size}, K)")
    if ph.size > 1 and np.any(np.diff(ph) <= 0):
        order = np.argsort(ph, kind="stable")
        ph, lo, hi = ph[order], lo[order], hi[order]
    cols = _forbidden_columns(lo, hi)
    n = ph.size
    # edges: next_top[(i, a)] = b means top of interval a at phase i continues to top of b at i+1
    next_top: dict[tuple[int, int], int] = {}
    next_bot: dict[tuple[int, int], int] = {}
    has_prev_top: set[tuple[int, int]] = set()
    has_prev_bot: set[tuple[int, int]] = set()
    closures: set[tuple[int, float, float]] = set()

    def close(i: int, hi_value: float, lo_value: float) -> None:
        # joins an upper-bound end (a hi_db value) and a lower-bound end (a lo_db value) at phase i
        if np.isfinite(hi_value) and np.isfinite(lo_value):
            closures.add((i, hi_value, lo_value))

    for i in range(n - 1):
        A, B = cols[i], cols[i + 1]
        for ga, gb in _components(A, B):
            if ga and gb:
                a0, b0 = ga[0], gb[0]
                if np.isfinite(A[a0][0]) and np.isfinite(B[b0][0]):
                    next_bot[(i, a0)] = b0
                    has_prev_bot.add((i + 1, b0))
                a1, b1 = ga[-1], gb[-1]
                if np.isfinite(A[a1][1]) and np.isfinite(B[b1][1]):
                    next_top[(i, a1)] = b1
                    has_prev_top.add((i + 1, b1))
                # allowed gaps inside the group end (left column) or start (right column) here
                for j in range(len(ga) - 1):
                    close(i, A[ga[j + 1]][0], A[ga[j]][1])
                for j in range(len(gb) - 1):
                    close(i + 1, B[gb[j + 1]][0], B[gb[j]][1])
            elif ga:  # forbidden region ends at phase i
                close(i, A[ga[0]][0], A[ga[0]][1])
            else:  # forbidden region starts at phase i + 1
                close(i + 1, B[gb[0]][0], B[gb[0]][1])

    def chains(nxt: dict[tuple[int, int], int], has_prev: set[tuple[int, int]], side: int) -> list[np.ndarray]:
        out = []
        for i in range(n):
            for a, iv in enumerate(cols[i]):
                if not np.isfinite(iv[side]) or (i, a) in has_prev or (i, a) not in nxt:
                    continue
                pts = [(ph[i], iv[side])]
                k, b = i, a
                while (k, b) in nxt:
                    b = nxt[(k, b)]
                    k += 1
                    pts.append((ph[k], cols[k][b][side]))
                out.append(np.array(pts, dtype=float))
        return out

    return {
        "lower": chains(next_top, has_prev_top, 1),
        "upper": chains(next_bot, has_prev_bot, 0),
        "closure": [np.array([[ph[i], lo_value], [ph[i], hi_value]], dtype=float)
                    for i, hi_value, lo_value in sorted(closures)],
    }


def _period_shifts(ph: np.ndarray, phase_range: tuple[float, float] | None) -> list[float]:
    """Multiples of 360 deg by which to repeat data on ``ph`` to cover ``phase_range``."""
    if phase_range is None:
        return [0.0]
    a, b = phase_range
    lo, hi = float(ph.min()), float(ph.max())
    kmin = math.floor((a - hi) / 360.0)
    kmax = math.ceil((b - lo) / 360.0)
    return [360.0 * k for k in range(kmin, kmax + 1) if lo + 360.0 * k < b and hi + 360.0 * k > a]


def _check_phase_range(phase_range: Any, what: str) -> tuple[float, float] | None:
    if phase_range is None:
        return None
    try:
        a, b = (float(x) for x in phase_range)
    except (TypeError, ValueError):
        raise InputError(f"{what}: phase_range must be a pair (min, max) of phases in degrees, "
                         f"got {phase_range!r}") from None
    if not (np.isfinite(a) and np.isfinite(b)) or a >= b:
        raise InputError(f"{what}: phase_range must be finite with min < max, got {phase_range!r}")
    return a, b


def _check_mag_range(mag_range: Any, what: str) -> tuple[float, float] | None:
    if mag_range is None:
        return None
    try:
        a, b = (float(x) for x in mag_range)
    except (TypeError, ValueError):
        raise InputError(f"{what}: mag_range must be a pair (min, max) in dB, got {mag_range!r}") from None
    if not (np.isfinite(a) and np.isfinite(b)) or a >= b:
        raise InputError(f"{what}: mag_range must be finite with min < max, got {mag_range!r}")
    return a, b


# ----------------------------------------------------------------------------- templates
@_returns_plot
def plot_templates(templates: Any, ax: Any = None, *, omega: Any = None, colors: Any = None,
                   annotate: bool = True, **kw: Any) -> Any:
    """Plant templates on the Nichols chart, one colour per design frequency.

    Parameters
    ----------
    templates : TemplateSet
        The templates; plotted at ``(templates.phase_deg, templates.mag_db)``
        (continuous phase, magnitude in dB).
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).
    omega : array_like, optional
        The design frequencies to draw (default: all).
    colors : optional
        See :func:`frequency_colors`.
    annotate : bool
        Label each template with its frequency (rad/s).
    **kw
        Passed to :meth:`~matplotlib.axes.Axes.scatter` for the template
        points (for example ``s=`` or ``marker=``).

    Returns
    -------
    QFTPlot
        The Axes drawn on and the artists added, by role.

    Notes
    -----
    The nominal plant is drawn as a larger black-edged square.  When the
    templates carry a reduction mask (:attr:`TemplateSet.active`, set by
    :meth:`TemplateSet.reduced`), the active points are drawn solid and the
    others small and faint.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 10)}, {"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [0.5, 2.0], points=5)
    >>> ax = plot_templates(ts)
    >>> ax.get_xlabel()
    'Phase (deg)'
    """
    from .templates import TemplateSet

    if not isinstance(templates, TemplateSet):
        raise InputError(f"plot_templates: templates must be a TemplateSet, got {type(templates).__name__}")
    ax = _new_axes(ax)
    cmap = frequency_colors(templates.omega, colors)
    idx = _select_omega(templates.omega, omega, "plot_templates")
    ph_all, mg_all = templates.phase_deg, templates.mag_db
    nom = templates.nominal_index
    size = kw.pop("s", 14.0)
    marker = kw.pop("marker", "o")
    for i in idx:
        w = float(templates.omega[i])
        c = cmap[w]
        ph, mg = ph_all[i], mg_all[i]
        if templates.active is not None:
            act = templates.active[i].copy()
            act[nom] = False
            other = ~templates.active[i]
            if np.any(other):
                ax.scatter(ph[other], mg[other], s=size * 0.35, color=c, alpha=0.3, marker=marker,
                           linewidths=0, gid=f"qft-template-inactive:{_fmt_omega(w)}", zorder=3)
            sel = act
        else:
            sel = np.ones(ph.size, dtype=bool)
            sel[nom] = False
        ax.scatter(ph[sel], mg[sel], s=size, color=c, marker=marker, linewidths=0,
                   gid=f"qft-template:{_fmt_omega(w)}", zorder=3, **kw)
        ax.scatter([ph[nom]], [mg[nom]], s=size * 3.0, color=c, marker="s", edgecolors="k",
                   linewidths=1.0, gid=f"qft-template-nominal:{_fmt_omega(w)}", zorder=4)
        if annotate:
            top = int(np.argmax(mg))
            ax.annotate(_fmt_omega(w), (ph[top], mg[top]), xytext=(0, 4), textcoords="offset points",
                        ha="center", va="bottom", fontsize=8, color=c, zorder=5,
                        gid=f"qft-template-label:{_fmt_omega(w)}",
                        bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.7))
    ax.set_xlabel("Phase (deg)")
    ax.set_ylabel("Magnitude (dB)")
    ax.autoscale_view()
    return ax


# ----------------------------------------------------------------------------- bounds
def _spec_selection(bounds: Any, per_spec: Any) -> list[int]:
    nspec = len(bounds.specs)
    if per_spec is True:
        return list(range(nspec))
    items = per_spec if isinstance(per_spec, (list, tuple)) else [per_spec]
    out = []
    for it in items:
        if isinstance(it, (int, np.integer)) and not isinstance(it, bool):
            if not -nspec <= int(it) < nspec:
                raise InputError(f"plot_bounds: per_spec index {int(it)} out of range for {nspec} specs")
            out.append(int(it) % nspec)
        elif isinstance(it, str):
            hit = [j for j, s in enumerate(bounds.specs) if s.kind == it]
            if not hit:
                raise InputError(f"plot_bounds: no spec of kind {it!r} (kinds: "
                                 f"{', '.join(s.kind for s in bounds.specs)})")
            out.extend(hit)
        else:
            hit = [j for j, s in enumerate(bounds.specs) if s is it]
            if not hit:
                raise InputError(f"plot_bounds: per_spec={it!r} is not a spec of these bounds")
            out.extend(hit)
    return sorted(set(out))


@_returns_plot
def plot_bounds(bounds: Any, ax: Any = None, *, omega: Any = None, colors: Any = None, per_spec: Any = False,
                legend: bool = True, phase_range: Any = None, **kw: Any) -> Any:
    """QFT bounds on the Nichols chart.

    Lower bounds (allowed above, forbidden below: finite ``lo_db`` values)
    are solid lines, upper bounds (allowed below, forbidden above: finite
    ``hi_db`` values) are dashed, one colour per design frequency.
    Multi-valued bounds are traced curve by curve (see :func:`bound_curves`),
    and closed forbidden regions are drawn closed.

    Parameters
    ----------
    bounds : BoundSet
        From :func:`~qftopt.bounds.compute_bounds`.
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).
    omega : array_like, optional
        Design frequencies to draw (default: all that carry bounds).
    colors : optional
        See :func:`frequency_colors` (colours follow the templates' design
        frequencies, as in :func:`plot_templates`).
    per_spec : bool, int, str, Spec or list of them
        ``False``: the combined bound of all specs (default).  ``True``: each
        spec's own bound, every spec with its own line width; or select specs
        by index, kind (``"tracking"``) or object.
    legend : bool
        Add a legend (one entry per frequency, "ω = 0.1 rad/s", and the
        line-style key).
    phase_range : (float, float), optional
        Phase window in degrees.  Default: the bounds' own phase grid
        (usually [-360, 0]).  The bounds are 360-degree periodic and are
        repeated to cover the window (for example (-540, 0)).
    **kw
        Passed to the :class:`~matplotlib.collections.LineCollection` of
        every curve (for example ``linewidths=`` or ``alpha=``).

    Returns
    -------
    QFTPlot
        The Axes drawn on and the artists added, by role.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 10)}, {"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [0.5, 2.0], points=5)
    >>> bs = qft.compute_bounds(ts, [qft.RobustStability(1.2)])
    >>> ax = plot_bounds(bs, phase_range=(-540, 0))
    >>> [float(x) for x in ax.get_xlim()]
    [-540.0, 0.0]
    """
    from .bounds import BoundSet

    if not isinstance(bounds, BoundSet):
        raise InputError(f"plot_bounds: bounds must be a BoundSet, got {type(bounds).__name__}")
    window = _check_phase_range(phase_range, "plot_bounds")
    ax = _new_axes(ax)
    ref = bounds.templates.omega if bounds.templates is not None else bounds.omega
    cmap = frequency_colors(ref, colors)
    idx = _select_omega(bounds.omega, omega, "plot_bounds")
    ph = np.asarray(bounds.phases_deg, dtype=float)
    if window is None:
        window = (float(ph.min()), float(ph.max()))
        shifts = [0.0]
    else:
        shifts = _period_shifts(ph, window)
    if per_spec is False or per_spec is None:
        layers = [(None, [bounds.bounds[i] for i in idx])]
    else:
        layers = [(j, [bounds.per_spec[j][i] for i in idx]) for j in _spec_selection(bounds, per_spec)]
    base_lw = float(kw.pop("linewidths", kw.pop("linewidth", kw.pop("lw", 1.5))))
    nlay = len(layers)
    drawn: list[float] = []
    for li, (j, fbs) in enumerate(layers):
        lw = base_lw * (1.0 + 0.9 * (nlay - 1 - li)) if nlay > 1 else base_lw
        tag = "" if j is None else f":spec{j}"
        for i, fb in zip(idx, fbs):
            if fb is None:
                continue
            w = float(bounds.omega[i])
            c = cmap[w]
            curves = bound_curves(fb.phases_deg, fb.lo_db, fb.hi_db)
            for kind, style, width in (("lower", "solid", lw), ("upper", "dashed", lw),
                                       ("closure", "solid", 0.6 * lw)):
                segs = [p + np.array([s, 0.0]) for s in shifts for p in curves[kind]]
                lc = mcoll.LineCollection(segs, colors=[c], linestyles=style, linewidths=width,
                                          gid=f"qft-bound-{kind}:{_fmt_omega(w)}{tag}", zorder=2, **kw)
                ax.add_collection(lc, autolim=bool(segs))
            if w not in drawn:
                drawn.append(w)
    ax.set_xlim(*window)
    ax.autoscale_view(scalex=False)
    ax.set_xlabel("Phase (deg)")
    ax.set_ylabel("Magnitude (dB)")
    if legend and drawn:
        handles = [mlines.Line2D([], [], color=cmap[w], lw=base_lw, label=_omega_label(w)) for w in drawn]
        handles.append(mlines.Line2D([], [], color="k", lw=base_lw, ls="-", label="lower bound (allowed above)"))
        handles.append(mlines.Line2D([], [], color="k", lw=base_lw, ls="--", label="upper bound (allowed below)"))
        if nlay > 1:
            for li, (j, _) in enumerate(layers):
                handles.append(mlines.Line2D([], [], color="0.4", lw=base_lw * (1.0 + 0.9 * (nlay - 1 - li)),
                                             label=_describe_spec(bounds.specs[j])))
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, framealpha=0.9,
                  borderaxespad=0.0)
    return ax


# ----------------------------------------------------------------------------- Nichols chart
def _m_contour_curves(m_db: float, window: tuple[float, float]) -> list[np.ndarray]:
    """Polylines (phase deg, mag dB) of ``|L/(1+L)| = M`` covering the phase window."""
    a, b = window
    M = 10.0 ** (m_db / 20.0)
    out = []
    if abs(M - 1.0) < 1e-12:
        # Re L = -1/2: |L| = -1 / (2 cos phi), phase in (-270, -90) + 360 k
        # parametrized by |L| (0.5 .. 1e10) so that both branches reach far up their asymptotes
        g = np.logspace(np.log10(0.5), 10.0, 400)
        half = -np.degrees(np.arccos(-1.0 / (2.0 * g)))      # (-180, -90)
        phi0 = np.concatenate([-360.0 - half[::-1], half])      # -270 .. -90
        mag = 20.0 * np.log10(np.concatenate([g[::-1], g]))
        for k in range(math.floor((a + 90.0) / 360.0), math.ceil((b + 270.0) / 360.0) + 1):
            phi = phi0 + 360.0 * k
            if phi[-1] < a or phi[0] > b:
                continue
            out.append(np.column_stack([phi, mag]))
        return out
    if M > 1.0:
        c = -M * M / (M * M - 1.0)
        r = M / (M * M - 1.0)
        th = np.linspace(0.0, 2.0 * np.pi, 721)
        L = c + r * np.exp(1j * th)
        phi0 = np.degrees(np.angle(-L)) - 180.0
        mag = 20.0 * np.log10(np.abs(L))
        for k in range(math.floor((a - 180.0) / 360.0), math.ceil((b + 180.0) / 360.0) + 1):
            phi = phi0 + 360.0 * k
            if phi.max() < a or phi.min() > b:
                continue
            out.append(np.column_stack([phi, mag]))
        return out
    phi = np.arange(a, b + 0.25, 0.5)
    cphi = np.cos(np.radians(phi))
    g = (M * M * cphi + np.sqrt(M ** 4 * cphi ** 2 + M * M * (1.0 - M * M))) / (1.0 - M * M)
    out.append(np.column_stack([phi, 20.0 * np.log10(g)]))
    return out


def _draw_m_contours(ax: Any, levels: Sequence[float], window: tuple[float, float],
                     mag_window: tuple[float, float]) -> None:
    a, b = window
    lo, hi = mag_window
    for m in levels:
        curves = _m_contour_curves(float(m), window)
        lc = mcoll.LineCollection(curves, colors=_M_GREY, linewidths=0.7, zorder=1,
                                  gid=f"qft-mcontour:{float(m):g}")
        ax.add_collection(lc, autolim=False)
        # label: closed contours at their top near the critical point, open ones near the left edge
        M = 10.0 ** (m / 20.0)
        if M > 1.0 + 1e-12:
            ks = [k for k in range(math.floor((a - 180.0) / 360.0), math.ceil((b + 180.0) / 360.0) + 1)
                  if a <= -180.0 + 360.0 * k <= b]
            if not ks:
                continue
            k = min(ks, key=lambda k: abs(-180.0 + 360.0 * k - 0.5 * (a + b)))
            x, y = -180.0 + 360.0 * k, 20.0 * np.log10(M / (M - 1.0))
            va = "bottom"
        elif abs(M - 1.0) <= 1e-12:
            ks = [k for k in range(math.floor((a + 90.0) / 360.0), math.ceil((b + 270.0) / 360.0) + 1)
                  if a <= -110.0 + 360.0 * k <= b]
            if not ks:
                continue
            x = -110.0 + 360.0 * max(ks)
            y = 20.0 * np.log10(-1.0 / (2.0 * np.cos(np.radians(x))))
            va = "center"
        else:
            x = a + 0.02 * (b - a)
            c = np.cos(np.radians(x))
            y = 20.0 * np.log10((M * M * c + np.sqrt(M ** 4 * c * c + M * M * (1 - M * M))) / (1 - M * M))
            va = "bottom"
        if lo <= y <= hi and a <= x <= b:
            ax.text(x, y, f"{m:g} dB", fontsize=6.5, color="0.45", ha="center" if M > 1 else "left", va=va,
                    zorder=1, clip_on=True, gid=f"qft-mcontour-label:{float(m):g}")


def _round_out(a: float, b: float, step: float) -> tuple[float, float]:
    return step * math.floor(a / step + 1e-9), step * math.ceil(b / step - 1e-9)


@_returns_plot
def plot_nichols(templates: Any = None, bounds: Any = None, controller: Any = None, ax: Any = None, *,
                 omega: Any = None, m_contours: Any = True, phase_range: Any = None, mag_range: Any = None,
                 title: str | None = None) -> Any:
    """The full QFT Nichols chart: M-contours, bounds, templates and the nominal loop.

    Parameters
    ----------
    templates : TemplateSet, optional
        Templates to draw (and the nominal plant for the loop).  If omitted,
        the loop uses ``bounds.templates`` and no templates are drawn.
    bounds : BoundSet, optional
        Bounds to draw (see :func:`plot_bounds`).
    controller : control.TransferFunction, float or dict, optional
        The controller ``G`` (or several, as ``{label: G}``): the nominal loop
        ``L0(jw) = G(jw) P0(jw)`` is drawn over a dense log grid from a decade below the lowest to a decade
        above the highest design frequency (continuous phase, from
        :func:`qftopt.templates.loop_response`), with the design frequencies
        marked in their colours.
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).
    omega : array_like, optional
        Design frequencies whose templates, bounds and loop markers are drawn
        (default: all).
    m_contours : bool or sequence of float
        Closed-loop ``|L/(1+L)|`` iso-lines: ``True`` for
        :data:`DEFAULT_M_CONTOURS_DB`, a sequence of levels in dB, or ``False``.
    phase_range : (float, float), optional
        Phase window (deg).  Default: [-360, 0], widened in steps of 90
        degrees to hold the templates and the loop's design band.
    mag_range : (float, float), optional
        Magnitude window (dB).  Default: from the finite content, padded,
        never beyond +-150 dB: the bound endpoints and the loop over the
        design band when a controller is given (the chart zooms to where the
        design is decided; plant templates far below it are cut off), the
        bounds and the templates otherwise.
    title : str, optional
        Axes title.

    Returns
    -------
    QFTPlot
        The Axes drawn on and the artists added, by role.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import control, qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 10)}, {"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [0.5, 2.0], points=5)
    >>> bs = qft.compute_bounds(ts, [qft.RobustStability(1.2)])
    >>> ax = plot_nichols(ts, bs, control.tf([2.0, 1.0], [0.1, 1.0]))
    >>> ax.get_xlabel()
    'Open-loop phase (deg)'
    """
    from .bounds import BoundSet
    from .templates import TemplateSet, loop_response

    if templates is not None and not isinstance(templates, TemplateSet):
        raise InputError(f"plot_nichols: templates must be a TemplateSet, got {type(templates).__name__}")
    if bounds is not None and not isinstance(bounds, BoundSet):
        raise InputError(f"plot_nichols: bounds must be a BoundSet, got {type(bounds).__name__}")
    window = _check_phase_range(phase_range, "plot_nichols")
    mwin = _check_mag_range(mag_range, "plot_nichols")
    base = templates if templates is not None else (bounds.templates if bounds is not None else None)
    if controller is not None and base is None:
        raise InputError("plot_nichols: drawing the loop needs the templates (or bounds computed from them)")
    ax = _new_axes(ax, figsize=(9.0, 7.0))
    ref = base.omega if base is not None else np.zeros(0)
    cmap = frequency_colors(ref) if ref.size else {}
    sel = _select_omega(ref, omega, "plot_nichols") if ref.size else np.zeros(0, int)
    sel_omega = ref[sel]

    # ---- content for default limits
    mags: list[np.ndarray] = []
    phs: list[np.ndarray] = []
    if bounds is not None:
        for i in _select_omega(bounds.omega, None, "plot_nichols"):
            if sel_omega.size and not np.any(np.isclose(sel_omega, bounds.omega[i], rtol=1e-9, atol=0)):
                continue
            fb = bounds.bounds[i]
            mags.append(_finite(fb.lo_db))
            mags.append(_finite(fb.hi_db))
    if templates is not None and controller is None:      # with a loop, zoom to the bounds and the loop
        mags.append(_finite(templates.mag_db[sel]))
        phs.append(_finite(templates.phase_deg[sel]))
    loops = []
    if controller is not None:
        controllers = controller if isinstance(controller, dict) else {"nominal loop $L_0(j\\omega)$": controller}
        lo_w, hi_w = float(base.omega.min()) / 10.0, float(base.omega.max()) * 10.0
        ndec = math.log10(hi_w / lo_w)
        dense = np.union1d(np.logspace(math.log10(lo_w), math.log10(hi_w), int(ndec * 300) + 1), base.omega)
        band = (dense >= base.omega.min() * (1 - 1e-9)) & (dense <= base.omega.max() * (1 + 1e-9))
        for label, ctrl in controllers.items():
            try:
                Lv, Lph = loop_response(base, ctrl, dense)
            except InputError:
                raise
            except Exception as exc:  # noqa: BLE001 - report as an input problem
                raise InputError(f"plot_nichols: cannot evaluate the loop for this controller ({exc})") from None
            with np.errstate(divide="ignore"):
                Lmag = 20.0 * np.log10(np.abs(Lv))
            loops.append((label, ctrl, dense, Lph, Lmag))
            mags.append(_finite(Lmag[band]))
    allm = np.concatenate(mags) if mags else np.zeros(0)
    allm = allm[np.abs(allm) <= _MAG_CAP_DB] if allm.size else allm
    if mwin is None:
        if allm.size:
            lo, hi = float(allm.min()), float(allm.max())
            lo, hi = min(lo, -30.0), max(hi, 30.0)
            pad = 0.06 * (hi - lo)
            lo, hi = _round_out(lo - pad, hi + pad, 10.0)
            mwin = (max(lo, -_MAG_CAP_DB), min(hi, _MAG_CAP_DB))
        else:
            mwin = (-60.0, 40.0)
    for _, _, _, Lph, Lmag in loops:
        vis = (Lmag >= mwin[0]) & (Lmag <= mwin[1]) & np.isfinite(Lph)
        phs.append(Lph[vis])
    if window is None:
        allp = np.concatenate(phs) if phs else np.zeros(0)
        a, b = -360.0, 0.0
        if allp.size:
            pa, pb = _round_out(float(allp.min()) - 5.0, float(allp.max()) + 5.0, 90.0)
            a, b = min(a, pa), max(b, pb)
        window = (a, b)

    # ---- drawing
    if m_contours is not False and m_contours is not None:
        levels = DEFAULT_M_CONTOURS_DB if m_contours is True else tuple(float(x) for x in m_contours)
        _draw_m_contours(ax, levels, window, mwin)
    ks = range(math.floor((window[0] + 180.0) / 360.0), math.ceil((window[1] + 180.0) / 360.0) + 1)
    crit = [-180.0 + 360.0 * k for k in ks if window[0] <= -180.0 + 360.0 * k <= window[1]]
    if crit:
        ax.plot(crit, np.zeros(len(crit)), linestyle="none", marker="P", markersize=9, color="crimson",
                markeredgecolor="k", markeredgewidth=0.6, zorder=6, gid="qft-critical", label="critical point")
    handles = []
    if bounds is not None:
        bsel = [w for w in bounds.omega if not sel_omega.size
                or np.any(np.isclose(sel_omega, w, rtol=1e-9, atol=0))]
        if bsel:
            plot_bounds(bounds, ax=ax, omega=bsel, phase_range=window, legend=False)
    if templates is not None:
        plot_templates(templates, ax=ax, omega=sel_omega)
    # loops in black and greys, told apart by the line style: the colours belong to the frequencies
    loop_styles = [("k", "-"), ("k", "--"), ("0.35", "-."), ("k", ":"), ("0.5", "-")]
    for n_loop, (label, ctrl, dense, Lph, Lmag) in enumerate(loops):
        lc, ls = loop_styles[n_loop % len(loop_styles)]
        ax.plot(Lph, np.clip(Lmag, -1e3, 1e3), color=lc, ls=ls, lw=1.6, zorder=5,
                gid="qft-loop" if n_loop == 0 else f"qft-loop:{n_loop}", label=label)
        Lw, Lwph = loop_response(base, ctrl, sel_omega)
        for w, x, L in zip(sel_omega, Lwph, Lw):
            y = 20.0 * np.log10(abs(L))
            c = cmap[float(w)]
            suffix = "" if n_loop == 0 else f"@{n_loop}"
            ax.plot([x], [y], linestyle="none", marker="o", markersize=7, color=c, markeredgecolor=lc,
                    markeredgewidth=0.8, zorder=7, gid=f"qft-loop-marker:{_fmt_omega(float(w))}{suffix}")
            if mwin[0] <= y <= mwin[1]:
                ax.annotate(_fmt_omega(float(w)), (x, y), xytext=(6, 4), textcoords="offset points", fontsize=8,
                            color="k", zorder=8, gid=f"qft-loop-label:{_fmt_omega(float(w))}{suffix}",
                            bbox=dict(boxstyle="round,pad=0.15", fc="white", ec=c, lw=0.8, alpha=0.85))
        handles.append(mlines.Line2D([], [], color=lc, ls=ls, lw=1.6, label=label))
    # ---- legend, limits, cosmetics
    for w in sel_omega:
        handles.append(mlines.Line2D([], [], color=cmap[float(w)], lw=1.5, marker="o", markersize=5,
                                     label=_omega_label(float(w))))
    if bounds is not None:
        handles.append(mlines.Line2D([], [], color="k", lw=1.2, ls="-", label="lower bound (allowed above)"))
        handles.append(mlines.Line2D([], [], color="k", lw=1.2, ls="--", label="upper bound (allowed below)"))
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, framealpha=0.9,
                  borderaxespad=0.0)
    ax.set_xlim(*window)
    ax.set_ylim(*mwin)
    span = window[1] - window[0]
    step = 45.0 if span <= 450 else 90.0
    ax.set_xticks(np.arange(math.ceil(window[0] / step) * step, window[1] + 1e-9, step))
    ax.grid(True, color="0.9", lw=0.5, zorder=0)
    ax.set_xlabel("Open-loop phase (deg)")
    ax.set_ylabel("Open-loop magnitude (dB)")
    if title:
        ax.set_title(title)
    _declutter_labels(ax)
    return ax


# ----------------------------------------------------------------------------- Bode / step
def _tf_response(sys: Any, omega: np.ndarray, what: str) -> np.ndarray:
    from .templates import tf_phase_deg

    try:
        vals, _ = tf_phase_deg(sys, omega)
    except InputError as exc:
        raise InputError(f"{what}: {exc}") from None
    return np.asarray(vals, dtype=complex)


def _family_response(templates: Any, omega: np.ndarray, plant: Any) -> np.ndarray | None:
    """Plant family responses ``(n_omega, n_plants)`` on a dense grid, or None if unknown."""
    if templates.models is not None:
        return np.asarray(templates.models.freqresp(omega), dtype=complex)
    pl = plant if plant is not None else templates.plant
    if pl is None:
        return None
    from .plant import PlantSamples

    samples = None
    if templates.parameters is not None and tuple(templates.parameter_names) == tuple(pl.parameter_names):
        samples = PlantSamples(tuple(templates.parameter_names), templates.parameters, templates.nominal_index)
    if samples is None:
        samples = pl.sample("grid")
    return np.asarray(pl.frequency_response(omega, samples), dtype=complex)


@_returns_plot
def plot_closed_loop_bode(templates: Any, controller: Any, tracking: Any, prefilter: Any = None, ax: Any = None, *,
                          omega: Any = None, plant: Any = None) -> Any:
    """Closed-loop magnitudes of the plant family against the tracking tolerances.

    Draws ``|F G P_k / (1 + G P_k)|`` in dB for every plant of the family,
    with the tolerances ``|T_l|`` (solid) and ``|T_u|`` (dashed) of the
    tracking spec.

    Parameters
    ----------
    templates : TemplateSet
        The plant family.  On a dense grid, its rational models
        (``templates.models``) are used; else ``plant`` (or
        ``templates.plant``) at the templates' parameter points; else only
        the design frequencies are shown (markers).
    controller : control.TransferFunction or float
        The controller ``G``.
    tracking : Tracking
        The tracking spec (its ``tolerances(omega)`` gives linear magnitudes).
    prefilter : control.TransferFunction or float, optional
        The prefilter ``F`` (default 1).
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).
    omega : array_like, optional
        Frequency grid (rad/s).  Default: 600 log-spaced points from a decade
        below the lowest to a decade above the highest design frequency.
    plant : UncertainPlant, optional
        Used when the templates carry no rational models.

    Returns
    -------
    QFTPlot
        The Axes drawn on and the artists added, by role.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import control, qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s*(s+1))", {"k": (1, 10)}, {"k": 1})
    >>> ts = qft.TemplateSet.from_plant(p, [0.5, 2.0], points=5)
    >>> tr = qft.Tracking(control.tf([1], [1, 2, 1]), control.tf([1.2], [0.5, 1]))
    >>> ax = plot_closed_loop_bode(ts, control.tf([5.0], [0.05, 1.0]), tr)
    >>> ax.get_xscale()
    'log'
    """
    from .specs import Tracking
    from .templates import TemplateSet

    if not isinstance(templates, TemplateSet):
        raise InputError(f"plot_closed_loop_bode: templates must be a TemplateSet, got {type(templates).__name__}")
    if not isinstance(tracking, Tracking):
        raise InputError(f"plot_closed_loop_bode: tracking must be a qftopt.Tracking spec, "
                         f"got {type(tracking).__name__}")
    if omega is None:
        lo_w, hi_w = float(templates.omega.min()) / 10.0, float(templates.omega.max()) * 10.0
        om = np.logspace(math.log10(lo_w), math.log10(hi_w), 600)
    else:
        om = np.atleast_1d(np.asarray(omega, dtype=float)).ravel()
        if om.size == 0 or not np.all(np.isfinite(om)) or np.any(om <= 0):
            raise InputError("plot_closed_loop_bode: omega must be positive finite frequencies in rad/s")
        om = np.sort(om)
    ax = _new_axes(ax)
    P = _family_response(templates, om, plant)
    dense = P is not None
    if not dense:
        om_f = templates.omega
        P = templates.values
    else:
        om_f = om
    G = _tf_response(controller, om_f, "controller")
    F = np.ones(om_f.size, complex) if prefilter is None else _tf_response(prefilter, om_f, "prefilter")
    L = G[:, None] * P
    with np.errstate(divide="ignore", invalid="ignore"):
        T = F[:, None] * L / (1.0 + L)
        Tdb = 20.0 * np.log10(np.abs(T))
    nom = templates.nominal_index
    n = P.shape[1]
    if dense:
        segs = [np.column_stack([om_f, Tdb[:, k]]) for k in range(n)]
        lc = mcoll.LineCollection(segs, colors="tab:blue", linewidths=0.7, alpha=0.45, zorder=2, gid="qft-family")
        ax.add_collection(lc, autolim=True)
        ax.plot(om_f, Tdb[:, nom], color="navy", lw=1.4, zorder=3, gid="qft-family-nominal")
    else:
        ax.plot(np.repeat(om_f, n), Tdb.ravel(), linestyle="none", marker="o", markersize=3, color="tab:blue",
                alpha=0.6, zorder=2, gid="qft-family")
        ax.plot(om_f, Tdb[:, nom], linestyle="none", marker="s", markersize=5, color="navy", zorder=3,
                gid="qft-family-nominal")
    tl, tu = tracking.tolerances(om)
    with np.errstate(divide="ignore"):
        ax.plot(om, 20.0 * np.log10(tl), color="k", lw=1.8, zorder=4, gid="qft-tolerance-lower")
        ax.plot(om, 20.0 * np.log10(tu), color="k", lw=1.8, ls="--", zorder=4, gid="qft-tolerance-upper")
    if tracking.omega is not None:
        ax.axvspan(float(tracking.omega.min()), float(tracking.omega.max()), color="0.93", zorder=0,
                   gid="qft-tracking-band")
    for w in templates.omega:
        ax.axvline(float(w), color="0.75", lw=0.6, ls=":", zorder=1)
    ax.set_xscale("log")
    ax.set_xlim(float(om.min()), float(om.max()))
    # limits: the family everywhere, the tolerances only over the tracking band (they often roll off
    # steeply beyond it and would squash the picture)
    band = np.ones(om.size, bool) if tracking.omega is None else tracking.applies(om, design=False)
    if not np.any(band):
        band[:] = True
    fin = np.concatenate([_finite(Tdb), _finite(20 * np.log10(np.maximum(tl[band], 1e-300))),
                          _finite(20 * np.log10(np.maximum(tu[band], 1e-300)))])
    fin = fin[np.abs(fin) <= _MAG_CAP_DB]
    if fin.size:
        lo, hi = _round_out(float(fin.min()) - 3.0, float(fin.max()) + 3.0, 10.0)
        ax.set_ylim(lo, hi)
    ax.grid(True, which="both", color="0.9", lw=0.5)
    ax.set_xlabel("Frequency (rad/s)")
    ax.set_ylabel("Magnitude (dB)")
    what = "$|T_k| = |L_k/(1+L_k)|$" if prefilter is None else "$|F L_k/(1+L_k)|$"
    handles = [mlines.Line2D([], [], color="tab:blue", lw=0.8, alpha=0.7, label=f"{what}, {n} plants"),
               mlines.Line2D([], [], color="navy", lw=1.4, label="nominal plant"),
               mlines.Line2D([], [], color="k", lw=1.8, label="$|T_l|$ (lower tolerance)"),
               mlines.Line2D([], [], color="k", lw=1.8, ls="--", label="$|T_u|$ (upper tolerance)")]
    ax.legend(handles=handles, loc="lower left", fontsize=8, framealpha=0.9)
    return ax


@_returns_plot
def plot_step_family(t: Any, y_family: Any, lower: Any = None, upper: Any = None, ax: Any = None) -> Any:
    """Step responses of the plant family against tolerance step responses.

    No simulation is done here: pass arrays.

    Parameters
    ----------
    t : array_like, shape (n_t,)
        Time (s).
    y_family : array_like, shape (n_t, n_plants) or (n_plants, n_t) or (n_t,)
        One response per plant.
    lower, upper : array_like, shape (n_t,), optional
        Step responses of the lower and upper tolerance models.
    ax : matplotlib Axes, optional
        Where to draw (default: a new figure).

    Returns
    -------
    QFTPlot
        The Axes drawn on and the artists added, by role.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> t = np.linspace(0, 5, 50)
    >>> y = 1 - np.exp(-np.outer(t, [1.0, 2.0]))
    >>> ax = plot_step_family(t, y, lower=1 - np.exp(-0.5 * t), upper=1 - np.exp(-3 * t))
    >>> len(ax.collections[0].get_segments())
    2
    """
    tt = np.asarray(t, dtype=float).ravel()
    y = np.asarray(y_family, dtype=float)
    if tt.size < 2 or not np.all(np.isfinite(tt)):
        raise InputError("plot_step_family: t must hold at least two finite times")
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2:
        raise InputError(f"plot_step_family: y_family must be 1-D or 2-D, got shape {y.shape}")
    if y.shape[0] != tt.size:
        if y.shape[1] == tt.size:
            y = y.T
        else:
            raise InputError(f"plot_step_family: y_family has shape {y.shape}, but t has {tt.size} samples")
    ax = _new_axes(ax)
    segs = [np.column_stack([tt, y[:, k]]) for k in range(y.shape[1])]
    ax.add_collection(mcoll.LineCollection(segs, colors="tab:blue", linewidths=0.8, alpha=0.6, gid="qft-family"),
                      autolim=True)
    handles = [mlines.Line2D([], [], color="tab:blue", lw=0.8, label=f"family ({y.shape[1]} plants)")]
    for arr, ls, name, gid in ((lower, "-", "lower tolerance", "qft-tolerance-lower"),
                               (upper, "--", "upper tolerance", "qft-tolerance-upper")):
        if arr is None:
            continue
        a = np.asarray(arr, dtype=float).ravel()
        if a.size != tt.size:
            raise InputError(f"plot_step_family: {name} has {a.size} samples, t has {tt.size}")
        ax.plot(tt, a, color="k", lw=1.6, ls=ls, gid=gid)
        handles.append(mlines.Line2D([], [], color="k", lw=1.6, ls=ls, label=name))
    ax.autoscale_view()
    ax.set_xlim(float(tt.min()), float(tt.max()))
    ax.grid(True, color="0.9", lw=0.5)
    ax.set_xlabel("Time (s)")
    ax.set_ylabel("Output")
    ax.legend(handles=handles, loc="lower right", fontsize=8)
    return ax


@_returns_plot
def plot_time_series(t: Any, series: dict, ax: Any = None, *, ylabel: str = "", logy: bool = False,
                     title: str | None = None) -> Any:
    """Several time signals on one axes, one line each (``{label: values}``).

    Parameters
    ----------
    t : array_like or dict
        Time (s), shared, or ``{label: t}`` per series.
    series : dict
        ``{label: values}``.
    ax : matplotlib Axes, optional
    ylabel : str
    logy : bool
        Plot ``|values|`` on a logarithmic axis (for control efforts spanning decades).
    title : str, optional

    Returns
    -------
    QFTPlot
        The Axes drawn on and the artists added, by role.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> t = np.linspace(0, 1, 11)
    >>> ax = plot_time_series(t, {"a": t, "b": t ** 2}, ylabel="y")
    >>> len(ax.get_lines())
    2
    """
    if not isinstance(series, dict) or not series:
        raise InputError("plot_time_series: series must be a non-empty dict {label: values}")
    ax = _new_axes(ax, figsize=(8.0, 4.0))
    peak = 0.0
    for label, y in series.items():
        tt = np.asarray(t[label] if isinstance(t, dict) else t, dtype=float).ravel()
        yy = np.asarray(y, dtype=float).ravel()
        if tt.size != yy.size:
            raise InputError(f"plot_time_series: series {label!r} has {yy.size} samples, t has {tt.size}")
        if logy:
            ax.semilogy(tt, np.maximum(np.abs(yy), 1e-300), lw=1.0, label=str(label))
            finite = np.abs(yy[np.isfinite(yy)])
            peak = max(peak, float(finite.max()) if finite.size else 0.0)
        else:
            ax.plot(tt, yy, lw=1.0, label=str(label))
    if logy and peak > 0:
        # eight decades below the peak: values that start from exactly zero would
        # otherwise stretch the axis down to the clipping floor
        ax.set_ylim(peak * 1e-8, peak * 3.0)
    ax.grid(True, color="0.9", lw=0.5)
    ax.set_xlabel("Time (s)")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.legend(fontsize=8)
    return ax


def _describe_spec(spec: Any) -> str:
    """A spec's label on a bound plot (a tracking bound is the spread of |T|)."""
    from .specs import Tracking

    return spec.describe(spread=True) if isinstance(spec, Tracking) else spec.describe()


@_returns_plot
def plot_verification(verification: Any, ax: Any = None, *, title: str | None = None) -> Any:
    """Worst margin over plants of every spec against frequency (the verification grid), with the
    design-frequency margins (dots) and the worst point found (a cross: refined or searched).

    Parameters
    ----------
    verification : Verification
        From :func:`qftopt.verify`.
    ax : matplotlib Axes, optional
    title : str, optional

    Returns
    -------
    QFTPlot
        The Axes drawn on and the artists added, by role.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import qftopt as qft
    >>> p = qft.UncertainPlant.from_expression("k/(s+1)", {"k": (1, 2)})
    >>> ts = qft.TemplateSet.from_plant(p, [1.0, 10.0], points=3)
    >>> v = qft.verify(ts, [qft.RobustStability(1.5)], 2.0)
    >>> ax = plot_verification(v)
    >>> ax.get_xscale()
    'log'
    """
    ax = _new_axes(ax, figsize=(8.0, 4.0))
    lows, highs = [], []
    for row in verification.specs:
        om = np.asarray(row.omega, dtype=float)
        m = np.asarray(row.margin_db, dtype=float)
        if om.size == 0:
            continue
        line, = ax.semilogx(om, np.clip(m, -200.0, 200.0), lw=1.2, label=f"{row.kind} (worst {row.worst_margin_db:+.2f} dB)")
        fin = m[np.isfinite(m)]
        if fin.size:
            lows.append(float(fin.min()))
            highs.append(float(fin.max()))
        dm = row.design_margins_db
        if dm:
            ax.plot(list(dm.keys()), np.clip(list(dm.values()), -200.0, 200.0), ls="none", marker="o",
                    color=line.get_color(), markersize=5)
        w = row.at_omega
        if np.isfinite(row.worst_margin_db) and 0 < w < np.inf:       # the worst point found (refined / searched)
            ax.plot([w], [np.clip(row.worst_margin_db, -200.0, 200.0)], ls="none", marker="x", ms=9, mew=2,
                    color=line.get_color())
    ax.axhline(0.0, color="crimson", lw=1.0, ls="--", label="margin 0 (violated above)")
    if lows:   # the part near the bound matters: the asymptotic roll-off is clipped at 60 dB below it
        top = max(5.0, max(highs) + 5.0)
        ax.set_ylim(max(min(lows) - 5.0, min(top - 80.0, -60.0)), top)
    ax.grid(True, which="both", color="0.9", lw=0.5)
    ax.set_xlabel("Frequency (rad/s)")
    ax.set_ylabel("Worst margin over plants (dB)")
    stable = verification.stable
    st = "stable" if stable else ("UNSTABLE" if stable is False else "stability unproven")
    ax.set_title(title or f"Verification: {'success' if verification.success else 'FAILED'}, {st}")
    ax.legend(fontsize=8)
    return ax


def save_figure(fig: Any, path: Any, *, dpi: int = 150) -> Path:
    """Save a figure (or the figure of an Axes) with a tight bounding box.

    Parent directories are created.

    Parameters
    ----------
    fig : matplotlib Figure or Axes
    path : str or Path
        The output file; the format follows the suffix (``.png``, ``.pdf``,
        ``.svg``...).
    dpi : int
        Resolution for raster formats.

    Returns
    -------
    Path

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import tempfile, os
    >>> ax = plot_step_family([0, 1], [0, 1])
    >>> p = save_figure(ax, os.path.join(tempfile.mkdtemp(), "step.png"))
    >>> p.suffix
    '.png'
    """
    figure = fig.get_figure() if hasattr(fig, "get_figure") and not hasattr(fig, "savefig") else fig
    if not hasattr(figure, "savefig"):
        raise InputError(f"save_figure: expected a matplotlib Figure or Axes, got {type(fig).__name__}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(p, dpi=dpi, bbox_inches="tight")
    return p


_EFFORT_MARKERS = {"paper": ("s", "tab:red"), "qftopt": ("o", "tab:blue")}


def _floor_points(floor: Any) -> tuple[np.ndarray, np.ndarray, float]:
    """``(e, u, exponent)`` of a floor curve: a FloorCurve, its ``to_dict()`` or ``(e, u)`` pairs."""
    expo = math.nan
    if hasattr(floor, "points") and hasattr(floor, "exponent"):
        pts = [(r.e_max, r.u_peak) for r in floor.points if r.success]
        expo = float(floor.exponent)
    elif isinstance(floor, Mapping) and "points" in floor:
        pts = [(p["e_max"], p["u_peak"]) for p in floor["points"] if p.get("success", True)]
        expo = float(floor.get("exponent", math.nan))
    else:
        try:
            arr = np.asarray(floor, dtype=float)
        except (TypeError, ValueError):
            raise InputError("plot_effort_accuracy: floor must be a FloorCurve, its to_dict() or (e, u) "
                             "pairs") from None
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise InputError(f"plot_effort_accuracy: floor pairs must have shape (n, 2), got {arr.shape}")
        pts = [tuple(r) for r in arr]
    pts = [(float(e), float(u)) for e, u in pts if np.isfinite(e) and np.isfinite(u) and e > 0 and u > 0]
    if not pts:
        raise InputError("plot_effort_accuracy: the floor has no successful point with e > 0 and u > 0")
    pts.sort()
    e, u = (np.array(v) for v in zip(*pts))
    return e, u, expo


_LABEL_OFFSETS = [(6, 4, "left", "bottom"), (6, -4, "left", "top"), (-6, 4, "right", "bottom"),
                  (-6, -4, "right", "top"), (0, 7, "center", "bottom"), (0, -7, "center", "top"),
                  (14, 0, "left", "center"), (-14, 0, "right", "center"), (12, 14, "left", "bottom"),
                  (-12, 14, "right", "bottom"), (12, -14, "left", "top"), (-12, -14, "right", "top"),
                  (0, 22, "center", "bottom"), (0, -22, "center", "top"), (24, 24, "left", "bottom"),
                  (-24, -24, "right", "top")]


def _declutter_labels(ax: Any, prefixes: Sequence[str] = ("qft-loop-label", "qft-template-label")) -> None:
    """Move the frequency labels of the chart (loop labels first, then template labels) to the offset,
    among :data:`_LABEL_OFFSETS`, that overlaps the fewest other labels and plotted points and stays
    inside the axes."""
    try:
        renderer = ax.figure.canvas.get_renderer()
    except AttributeError:          # a backend without a renderer: leave the labels where they are
        return
    pts = [c.get_offset_transform().transform(c.get_offsets()) for c in ax.collections
           if isinstance(c, mcoll.PathCollection) and len(c.get_offsets())]
    pts += [ln.get_transform().transform(np.c_[ln.get_xdata(), ln.get_ydata()]) for ln in ax.lines
            if str(ln.get_gid() or "").startswith(("qft-loop-marker", "qft-critical"))]
    points = np.concatenate(pts) if pts else np.zeros((0, 2))
    points = points[np.all(np.isfinite(points), axis=1)]
    frame = ax.get_window_extent(renderer)
    anns = [t for pre in prefixes for t in ax.texts if str(t.get_gid() or "").startswith(pre)]
    legend = ax.get_legend()
    placed: list[Any] = [] if legend is None else [legend.get_window_extent(renderer)]
    for ann in anns:
        best, best_score = None, math.inf
        for dx, dy, ha, va in _LABEL_OFFSETS:
            ann.xyann = (dx, dy)
            ann.set_ha(ha)
            ann.set_va(va)
            box = ann.get_window_extent(renderer)
            inside = np.sum((points[:, 0] >= box.x0) & (points[:, 0] <= box.x1)
                            & (points[:, 1] >= box.y0) & (points[:, 1] <= box.y1))
            score = 100 * sum(box.overlaps(b) for b in placed) + float(inside)
            score += 1000 * (box.x0 < frame.x0 or box.x1 > frame.x1 or box.y0 < frame.y0 or box.y1 > frame.y1)
            if score < best_score:
                best, best_score = (dx, dy, ha, va), score
            if score == 0:
                break
        dx, dy, ha, va = best
        ann.xyann = (dx, dy)
        ann.set_ha(ha)
        ann.set_va(va)
        placed.append(ann.get_window_extent(renderer))


@_returns_plot
def plot_effort_accuracy(floor: Any, rows: Sequence[Mapping[str, Any]] = (), ax: Any = None) -> Any:
    """Peak torque ``||u||_inf`` against peak error ``||e||_inf`` on log-log axes, with the floor.

    The floor curve (:func:`qftopt.fjr.torque_floor_curve`: the least peak torque
    that can keep ``|r - q1| <= e``) is a solid line; the dashed line is three
    times the floor; ``rows`` are designs (one marker per ``kind``: squares for
    ``"paper"``, circles for ``"qftopt"``, triangles otherwise), each labelled by
    its name with non-overlapping annotations.

    Parameters
    ----------
    floor : FloorCurve, dict or array_like
        A :class:`qftopt.fjr.FloorCurve`, its ``to_dict()``, or ``(e, u)``
        pairs (``shape (n, 2)``). Failed points are skipped.
    rows : sequence of dict
        ``{"name": str, "e_inf": float, "u_inf": float, "kind": str}``
        (``kind`` optional, default ``"other"``); ``e_inf, u_inf > 0``.
    ax : matplotlib Axes, optional

    Returns
    -------
    QFTPlot
        The Axes drawn on and the artists added, by role.
        Artists: ``gid="qft-floor"`` (the floor), ``"qft-floor-3x"``,
        ``"qft-effort-row:<name>"`` (markers) and ``"qft-effort-label:<name>"``.

    Raises
    ------
    InputError
        A malformed floor or row.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> floor = [(0.04, 1.7e6), (0.1, 1.1e5), (0.5, 640.0)]
    >>> rows = [{"name": "QFT (F3)", "e_inf": 0.323, "u_inf": 1e4, "kind": "paper"}]
    >>> ax = plot_effort_accuracy(floor, rows)
    >>> ax.get_xscale(), sorted(a.get_gid() for a in ax.get_lines())[:2]
    ('log', ['qft-effort-row:QFT (F3)', 'qft-floor'])
    """
    e, u, expo = _floor_points(floor)
    parsed = []
    for i, row in enumerate(rows):
        if not isinstance(row, Mapping):
            raise InputError(f"plot_effort_accuracy: rows[{i}] must be a dict, got {type(row).__name__}")
        try:
            name = str(row["name"])
            ei, ui = float(row["e_inf"]), float(row["u_inf"])
        except KeyError as exc:
            raise InputError(f"plot_effort_accuracy: rows[{i}] lacks {exc}") from None
        except (TypeError, ValueError):
            raise InputError(f"plot_effort_accuracy: rows[{i}] e_inf and u_inf must be numbers") from None
        if not (math.isfinite(ei) and math.isfinite(ui) and ei > 0 and ui > 0):
            raise InputError(f"plot_effort_accuracy: rows[{i}] ({name}) needs finite e_inf, u_inf > 0")
        parsed.append((name, ei, ui, str(row.get("kind", "other"))))
    ax = _new_axes(ax, figsize=(8.0, 6.0))
    label = "floor (least peak torque)" + (f", fit ∝ $e^{{{expo:.2f}}}$" if math.isfinite(expo) else "")
    ax.loglog(e, u, "-", color="k", lw=1.8, marker=".", ms=5, label=label, gid="qft-floor")
    ax.loglog(e, 3.0 * u, "--", color="0.45", lw=1.2, label="3 × floor", gid="qft-floor-3x")
    kinds_seen: set[str] = set()
    anchors, colors = [], []
    for name, ei, ui, kind in parsed:
        marker, col = _EFFORT_MARKERS.get(kind, ("^", "tab:green"))
        ax.loglog([ei], [ui], ls="none", marker=marker, color=col, ms=7, gid=f"qft-effort-row:{name}",
                  label=kind if kind not in kinds_seen else "_nolegend_")
        kinds_seen.add(kind)
        anchors.append((ei, ui, name))
        colors.append(col)
    xs = np.concatenate([e, [r[1] for r in parsed]])
    ys = np.concatenate([u, 3.0 * u, [r[2] for r in parsed]])
    ax.set_xlim(xs.min() / 1.6, xs.max() * 1.6)
    ax.set_ylim(ys.min() / 3.0, ys.max() * 3.0)
    from matplotlib.ticker import FuncFormatter

    def _minor(v: float, _pos: Any) -> str:   # 0.02, 0.03, 0.05, 0.2, ... (less than a decade or two)
        mant = v / 10.0 ** math.floor(math.log10(v) + 1e-12)
        return f"{v:g}" if any(abs(mant - m) < 1e-6 for m in (2.0, 3.0, 5.0)) else ""

    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.xaxis.set_minor_formatter(FuncFormatter(_minor))
    ax.grid(True, which="both", color="0.9", lw=0.5)
    ax.set_xlabel("Peak tracking error ||e||∞ (rad)")
    ax.set_ylabel("Peak torque ||u||∞ (N m)")
    ax.set_title("Effort against accuracy")
    ax.legend(fontsize=8, loc="upper right")
    for i in np.argsort([a[0] for a in anchors]):       # left to right, then moved apart
        x, y, text = anchors[i]
        ax.annotate(text, (x, y), xytext=(8, 6), textcoords="offset points", ha="left", va="bottom",
                    fontsize=8, color=colors[i], gid=f"qft-effort-label:{text}")
    _declutter_labels(ax, ("qft-effort-label",))
    return ax


def _effective_rel(p: Mapping[str, Any]) -> int:
    """The relative degree a sweep point's ``k_hf`` is measured at (its effective structure's)."""
    z = p.get("effective_zeros", p["zeros"])
    q = p.get("effective_poles", p["poles"])
    return int(p["poles"] if q is None else q) - int(p["zeros"] if z is None else z)


def _reduced(p: Mapping[str, Any]) -> bool:
    z, q = p.get("effective_zeros"), p.get("effective_poles")
    return z is not None and q is not None and (int(z), int(q)) != (int(p["zeros"]), int(p["poles"]))


def _sweep_label(p: Mapping[str, Any]) -> str:
    """``"2/2"``, or ``"2/2 = 1/2"`` for a design that is the lower structure 1/2."""
    own = f"{p['zeros']}/{p['poles']}"
    return f"{own} = {p['effective_zeros']}/{p['effective_poles']}" if _reduced(p) else own


@_returns_plot
def plot_order_sweep(points: Sequence[Mapping[str, Any]], asymptote: Sequence[Mapping[str, Any]] = (),
                     ax: Any = None, *, quantity: str = "hf_gain_db") -> Any:
    """Controller order against the cost of feedback (``quantity="hf_gain_db"``: ``20 log10 k_hf``) or
    the crossover (``"crossover"``, rad/s, log axis) of each verified point of a sweep (one marker line
    per *effective* relative degree, labelled ``Z/P``), failed points below them (crosses: none found;
    squares: proved infeasible), and (k_hf only) the high-order asymptote of each relative degree as a
    dashed horizontal line. A design reported as a lower structure (``effective_zeros`` /
    ``effective_poles``, :mod:`qftopt.synthesis.reduce`) joins the series of its effective relative
    degree, ringed and labelled ``"2/2 = 1/2"``: ``k_hf`` is compared only at equal relative degree.

    Parameters
    ----------
    points : sequence of dict
        Sweep points (``zeros``, ``poles``, ``success``, ``hf_gain_db``), as ``qftopt sweep --json``.
    asymptote : sequence of dict
        :func:`qftopt.synthesis.limit.sweep_asymptote` rows (``relative_degree``, ``n_poles``,
        ``success``, ``hf_gain_db``); unsuccessful ones are not drawn.
    ax : matplotlib Axes, optional
    quantity : {"hf_gain_db", "crossover"}

    Returns
    -------
    QFTPlot
        The Axes drawn on and the artists added, by role.
        Artists: ``gid="qft-sweep:r<d>"`` (points of effective relative degree d),
        ``"qft-sweep-reduced:r<d>"`` (the reduced ones among them), ``"qft-sweep-failed"`` (not found),
        ``"qft-sweep-infeasible"`` (proved), ``"qft-asymptote:r<d>"``.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> pts = [{"zeros": 0, "poles": 1, "success": True, "hf_gain_db": 60.0},
    ...        {"zeros": 1, "poles": 2, "success": True, "hf_gain_db": 40.0}]
    >>> ax = plot_order_sweep(pts, [{"relative_degree": 1, "n_poles": 10, "success": True, "hf_gain_db": 30.0}])
    >>> sorted(l.get_gid() for l in ax.get_lines())
    ['qft-asymptote:r1', 'qft-sweep:r1']
    """
    if quantity not in ("hf_gain_db", "crossover"):
        raise InputError(f"plot_order_sweep: quantity must be 'hf_gain_db' or 'crossover', got {quantity!r}")
    ax = _new_axes(ax, (7.0, 4.5))
    ax.margins(y=0.08)                  # the top points and their labels stay inside
    ok = [p for p in points if p.get("success") and p.get(quantity) is not None]
    bad = [p for p in points if not p.get("success")]
    rels = sorted({_effective_rel(p) for p in ok})
    colors = {r: f"C{i}" for i, r in enumerate(rels)}
    for r in rels:
        # one series per *effective* relative degree: k_hf = lim s^r G(s) compares only at equal r
        pr = sorted((p for p in ok if _effective_rel(p) == r), key=lambda p: (p["poles"], p["zeros"]))
        x = [int(p["poles"]) for p in pr]
        ax.plot(x, [p[quantity] for p in pr], "o-", color=colors[r], gid=f"qft-sweep:r{r}",
                label=f"relative degree {r}" + (" (effective)" if any(_reduced(p) for p in pr) else ""))
        red = [p for p in pr if _reduced(p)]
        if red:                            # reduced designs: a hollow ring, labelled with the structure they are
            ax.scatter([int(p["poles"]) for p in red], [p[quantity] for p in red], s=110, facecolors="none",
                       edgecolors=colors[r], gid=f"qft-sweep-reduced:r{r}",
                       label=f"reduced to relative degree {r} (root on the search bound removed)")
        for p in pr:
            ax.annotate(_sweep_label(p), (int(p["poles"]), p[quantity]), textcoords="offset points",
                        xytext=(4, 4), fontsize=8, gid=f"qft-sweep-label:{p['zeros']}/{p['poles']}")
    for a in asymptote if quantity == "hf_gain_db" else ():
        r = int(a["relative_degree"])
        if a.get("success") and a.get("hf_gain_db") is not None:
            ax.axhline(a["hf_gain_db"], ls="--", color=colors.get(r, "k"), gid=f"qft-asymptote:r{r}",
                       label=f"limit ({a['n_poles']} fixed poles, rel. deg. {r}): {a['hf_gain_db']:.1f} dB")
    if bad:
        ys = [p[quantity] for p in ok] or [1.0]
        if quantity == "crossover":
            ys = list(np.log10(ys))
        y0 = min(ys) - 0.12 * (max(ys) - min(ys) + 1.0)          # a row below the verified points
        yb = 10 ** y0 if quantity == "crossover" else y0
        proved = [p for p in bad if p.get("status") == "infeasible"]
        found = [p for p in bad if p.get("status") != "infeasible"]
        if found:
            ax.scatter([int(p["poles"]) for p in found], [yb] * len(found), marker="x", color="0.4",
                       gid="qft-sweep-failed", label="no verified design found")
        if proved:
            ax.scatter([int(p["poles"]) for p in proved], [yb] * len(proved), marker="s", color="0.2",
                       gid="qft-sweep-infeasible", label="infeasible (proved)")
        seen: dict[int, int] = {}
        for p in bad:
            k = seen[int(p["poles"])] = seen.get(int(p["poles"]), -1) + 1      # stacked labels per column
            ax.annotate(f"{p['zeros']}/{p['poles']}", (int(p["poles"]), yb), textcoords="offset points",
                        xytext=(5, -3 - 9 * k), fontsize=7, color="0.4")
        bottom = y0 - 0.1 * (max(ys) - min(ys) + 1.0) * (1 + max(seen.values()))
        ax.set_ylim(bottom=10 ** bottom if quantity == "crossover" else bottom)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("controller poles")
    if quantity == "crossover":
        from matplotlib.ticker import FormatStrFormatter, NullFormatter

        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))          # 5, not 5 x 10^0
        lo, hi = ax.get_ylim()
        # a narrow axis (under a decade) has no major tick to read: label the minor ones
        ax.yaxis.set_minor_formatter(FormatStrFormatter("%g") if hi < 10 * lo else NullFormatter())
    ax.set_ylabel("high-frequency gain k_hf (dB)" if quantity == "hf_gain_db" else "crossover (rad/s)")
    ax.grid(True, alpha=0.3)
    if ok:                                 # room above the top points and their labels
        vals = np.array([float(p[quantity]) for p in ok])
        if quantity == "crossover":
            lv = np.log10(vals)
            ax.set_ylim(top=10 ** (lv.max() + 0.1 * (np.ptp(lv) + 0.2)))
        else:
            ax.set_ylim(top=vals.max() + 0.1 * (np.ptp(vals) + 1.0))
    cols = [int(p["poles"]) for p in list(ok) + list(bad)]
    if cols:                               # room for the labels right of the last column
        ax.set_xlim(min(cols) - 0.4, max(cols) + 0.6)
    if ok or bad:
        ax.legend(fontsize=8, loc="best")
    _declutter_labels(ax, ("qft-sweep-label",))
    return ax


def plot_discrete_benchmark(rows: Sequence[Mapping[str, Any]], axes: Any = None) -> Any:
    """Sampled designs against the sample time: the cost of feedback (left: the w' high-frequency gain,
    which is the gain at the Nyquist frequency ``|G(-1)|`` for a w' relative degree 0) and the worst spec
    margin (right) of each design kind (the direct z designs, and each c2d method of a continuous
    design); filled where the design is verified in z, hollow where it is not; a closed loop unstable for
    some plant is a cross on the "unstable" line above the margins.

    Parameters
    ----------
    rows : sequence of dict
        Rows of ``benchmarks/discrete.py`` (``T``, ``design``, ``verified``, ``stable``, ``cost_db``,
        ``worst_margin_db``).
    axes : pair of matplotlib Axes, optional

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> rows = [{"T": 0.01, "design": "z design 1/2", "verified": True, "stable": True, "cost_db": 40.0,
    ...          "worst_margin_db": -0.1}, {"T": 0.1, "design": "z design 1/2", "verified": False,
    ...          "stable": False, "cost_db": 20.0, "worst_margin_db": 3.0}]
    >>> fig = plot_discrete_benchmark(rows)
    >>> len(fig.axes)
    2
    """
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.4))
    else:
        fig = axes[0].figure

    def val(r: Mapping[str, Any], key: str) -> float:
        v = r.get(key)
        return float(v) if v is not None and np.isfinite(float(v)) else np.nan

    stable_m = [val(r, "worst_margin_db") for r in rows if r.get("stable") is not False]
    top = (np.nanmax(stable_m) if np.any(np.isfinite(stable_m)) else 1.0) * 1.15 + 1.0
    kinds = sorted({str(r["design"]) for r in rows})
    for i, kind in enumerate(kinds):
        rk = sorted((r for r in rows if r["design"] == kind), key=lambda r: r["T"])
        color, style = f"C{i % 10}", ("-" if kind.startswith("z design") else "--")
        t = np.array([float(r["T"]) for r in rk])
        ok = np.array([bool(r.get("verified")) for r in rk])
        unstable = np.array([r.get("stable") is False for r in rk])
        cost = np.array([val(r, "cost_db") for r in rk])
        margin = np.array([top if u else val(r, "worst_margin_db") for r, u in zip(rk, unstable)])
        for ax, y in ((axes[0], cost), (axes[1], margin)):
            ax.plot(t, y, style, color=color, alpha=0.6, gid=f"qft-discrete:{kind}", label=kind)
            ax.scatter(t[ok], y[ok], color=color, zorder=3)
            ax.scatter(t[~ok & ~unstable], y[~ok & ~unstable], facecolors="none", edgecolors=color, zorder=3)
        axes[1].scatter(t[unstable], margin[unstable], marker="x", color=color, zorder=3)
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("sample time T (s)")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("w' high-frequency gain = |G(-1)| at r = 0 (dB)")
    axes[1].set_ylabel("worst spec margin (dB; > 0: violated)")
    axes[1].axhline(0.0, color="k", lw=0.8)
    axes[1].axhline(top, color="0.6", lw=0.8, ls=":")
    axes[1].annotate("unstable for some plant", (0.02, top), xycoords=("axes fraction", "data"),
                     xytext=(0, 3), textcoords="offset points", fontsize=8, color="0.4")
    axes[1].legend(fontsize=7, loc="center left")
    axes[0].set_title("filled: verified in z; hollow: not; x: unstable", fontsize=9)
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- MIMO
def _mimo_grid(n: int, axes: Any, what: str, panel: tuple[float, float] = (3.6, 2.7)) -> tuple[Any, np.ndarray]:
    """An ``n x n`` array of Axes: the given ones (a nested sequence or an array of Axes) or a new figure."""
    if axes is None:
        import matplotlib.pyplot as plt  # lazily: never at import time

        fig, ax = plt.subplots(n, n, figsize=(panel[0] * n + 0.8, panel[1] * n + 0.6), squeeze=False,
                               sharex=True, layout="constrained")
        return fig, ax
    arr = np.empty((n, n), dtype=object)
    try:
        flat = [_unwrap_ax(a) for row in axes for a in (row if hasattr(row, "__iter__") else [row])]
    except TypeError:
        raise InputError(f"{what}: axes must be an {n} x {n} array of matplotlib Axes") from None
    if len(flat) != n * n or not all(hasattr(a, "add_collection") for a in flat):
        raise InputError(f"{what}: axes must be an {n} x {n} array of matplotlib Axes, got {len(flat)} items")
    for k, a in enumerate(flat):
        arr[k // n, k % n] = a
    return flat[0].figure, arr


def _grid_header(fig: Any, handles: list, title: str | None, ncol: int) -> None:
    """A grid figure's title and, below it, the legend of its designs; then the layout."""
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    if isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine):      # our figure
        if title:
            fig.suptitle(title)
        fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), ncol), fontsize=8,
                   frameon=False)
        return
    height = fig.get_figheight()
    line = 0.26 / height                       # about one text line, in figure fractions
    top = 1.0
    if title:
        fig.suptitle(title, y=1.0 - 0.2 * line, va="top")
        top -= 1.2 * line
    rows = -(-len(handles) // ncol)
    fig.legend(handles=handles, loc="upper center", ncol=min(len(handles), ncol), fontsize=8,
               bbox_to_anchor=(0.5, top), frameon=False)
    top -= (rows + 0.3) * line
    fig.tight_layout(rect=(0, 0, 1, top))


def _check_label_arrays(curves: Any, what: str) -> list[tuple[str, Any]]:
    if not isinstance(curves, Mapping) or not curves:
        raise InputError(f"{what}: expected a non-empty mapping {{label: data}}, got {type(curves).__name__}")
    return [(str(k), v) for k, v in curves.items()]


def plot_mimo_elements(omega: Any, curves: Mapping[str, Any], bounds: Sequence[Any] = (), axes: Any = None,
                       title: str | None = None, *, symbol: str = "s") -> Any:
    """The worst magnitude of every element of a MIMO closed-loop matrix over the family, one panel an
    element, every design on each panel, with the element specs' bounds dashed.

    Panel ``(i, j)`` (row ``i``, column ``j``, 1-based as ``s_ij``) shows ``max over the plants of
    |x_ij(j omega)|`` against ``omega`` on log-log axes (linear magnitude, as the QFT toolbox's
    ``loglog`` plots of Example 15), one solid line per design in ``curves``, and each bound on that
    element as a dashed black line over its band. Nothing is computed here: pass the magnitudes.

    Parameters
    ----------
    omega : array_like, shape (n_w,)
        Frequencies (rad/s), positive.
    curves : mapping of str to array_like, shape (n_w, n, n)
        ``{design label: max over plants of |x_ij|}`` (``x`` = S, T, ...); every array has the same ``n``.
    bounds : sequence of (i, j, omega_band, W, label)
        Spec bounds: 1-based element ``(i, j)``, the frequencies of its band and the bound ``W`` there
        (arrays of one length), and a label (the spec's description).
    axes : n x n array of matplotlib Axes, optional
        Where to draw (default: a new figure).
    title : str, optional
        The figure's title.
    symbol : str
        The element symbol of the panel titles (``"s"`` -> ``|s_12|``).

    Returns
    -------
    matplotlib Figure
        Its lines carry ``gid`` ``"qft-mimo-element:<label>"`` (the designs) and
        ``"qft-mimo-bound:<label>"`` (the bounds).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> w = np.logspace(-1, 1, 5)
    >>> mag = np.stack([np.full((5,), 0.5), 0.1 * w, 0.1 * w, np.full((5,), 0.4)], axis=1).reshape(5, 2, 2)
    >>> fig = plot_mimo_elements(w, {"design": mag}, [(1, 2, w[:3], 0.2 * w[:3], "|s_12| <= 0.2 w")])
    >>> len(fig.axes), fig.axes[1].get_lines()[0].get_ydata()[0] == mag[0, 0, 1]
    (4, np.True_)
    """
    om = np.asarray(omega, dtype=float).ravel()
    if om.size == 0 or not np.all(np.isfinite(om)) or np.any(om <= 0):
        raise InputError("plot_mimo_elements: omega must be positive finite frequencies (rad/s)")
    items = _check_label_arrays(curves, "plot_mimo_elements: curves")
    data = []
    n = None
    for label, arr in items:
        a = np.abs(np.asarray(arr))
        if a.ndim != 3 or a.shape[0] != om.size or a.shape[1] != a.shape[2]:
            raise InputError(f"plot_mimo_elements: curve {label!r} has shape {a.shape}, expected "
                             f"(n_omega, n, n) = ({om.size}, n, n)")
        if n is None:
            n = a.shape[1]
        elif a.shape[1] != n:
            raise InputError(f"plot_mimo_elements: curve {label!r} is {a.shape[1]} x {a.shape[1]}, the first "
                             f"one {n} x {n}")
        data.append((label, a))
    assert n is not None
    rows = []
    for b in bounds:
        try:
            i, j, band, W, blabel = b
        except (TypeError, ValueError):
            raise InputError("plot_mimo_elements: each bound is (i, j, omega_band, W, label)") from None
        i, j = int(i), int(j)
        if not (1 <= i <= n and 1 <= j <= n):
            raise InputError(f"plot_mimo_elements: bound {blabel!r} on element ({i}, {j}) is outside the "
                             f"{n} x {n} matrix (1-based)")
        band = np.asarray(band, dtype=float).ravel()
        W = np.broadcast_to(np.abs(np.asarray(W, dtype=float)), band.shape).astype(float)
        rows.append((i, j, band, W, str(blabel)))
    fig, ax = _mimo_grid(n, axes, "plot_mimo_elements")
    for i in range(n):
        for j in range(n):
            a = ax[i, j]
            positive = False
            for k, (label, mag) in enumerate(data):
                y = mag[:, i, j]
                positive |= bool(np.any(y > 0))
                a.plot(om, y, color=f"C{k % 10}", lw=1.3, label=label, gid=f"qft-mimo-element:{label}")
            for bi, bj, band, W, blabel in rows:
                if (bi, bj) == (i + 1, j + 1) and band.size:
                    a.plot(band, W, color="k", lw=1.1, ls="--", label=blabel, gid=f"qft-mimo-bound:{blabel}")
                    positive |= bool(np.any(W > 0))
            a.set_xscale("log")
            if positive:
                a.set_yscale("log")
            else:
                a.text(0.5, 0.5, "identically 0", transform=a.transAxes, ha="center", va="center", color="0.4")
            a.set_title(f"|{symbol}_{i + 1}{j + 1}|", fontsize=10)
            a.grid(True, which="both", color="0.9", lw=0.5)
            if i == n - 1:
                a.set_xlabel("Frequency (rad/s)")
            if j == 0:
                a.set_ylabel("worst magnitude")
            a.tick_params(labelbottom=True)
    handles = [mlines.Line2D([], [], color=f"C{k % 10}", lw=1.3, label=label) for k, (label, _) in enumerate(data)]
    if rows:
        handles.append(mlines.Line2D([], [], color="k", lw=1.1, ls="--", label="spec bound"))
    _grid_header(fig, handles, title, 4)
    return fig


def plot_mimo_steps(t: Any, responses: Mapping[str, Any], kind: str = "reference", axes: Any = None, *,
                    title: str | None = None) -> Any:
    """Step responses of a MIMO loop family: panel ``(i, j)`` is output ``i`` for a unit step on input
    ``j``, one thin line per plant, one colour per design.

    Parameters
    ----------
    t : array_like, shape (n_t,), or None
        Time (s) of every response (None: each response's own ``t``).
    responses : mapping of str to StepResponses
        ``{design label: qftopt.mimo.responses.StepResponses}`` (:func:`qftopt.mimo.step_responses`).
    kind : {"reference", "disturbance"}
        The reference steps (``y = T r``, or ``T F r`` with a prefilter) or the output-disturbance
        steps (``y = S d``).
    axes : n x n array of matplotlib Axes, optional
    title : str, optional

    Returns
    -------
    matplotlib Figure
        The plants of a design on a panel are one ``LineCollection`` with ``gid``
        ``"qft-mimo-step:<label>"``.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> from qftopt.mimo.responses import StepResponses
    >>> t = np.linspace(0, 5, 51)
    >>> y = np.zeros((2, t.size, 2, 2)); y[:, :, 0, 0] = 1 - np.exp(-t); y[:, :, 1, 1] = 1 - np.exp(-2 * t)
    >>> fig = plot_mimo_steps(t, {"design": StepResponses(t, y, -y, np.zeros((2, 1)))})
    >>> len(fig.axes[0].collections[0].get_segments())
    2
    """
    if kind not in ("reference", "disturbance"):
        raise InputError(f"plot_mimo_steps: kind must be 'reference' or 'disturbance', got {kind!r}")
    items = _check_label_arrays(responses, "plot_mimo_steps: responses")
    data = []
    n = None
    for label, r in items:
        if not hasattr(r, kind):
            raise InputError(f"plot_mimo_steps: response {label!r} is not a StepResponses (no .{kind})")
        y = np.asarray(getattr(r, kind), dtype=float)
        tt = np.asarray(r.t if t is None else t, dtype=float).ravel()
        if y.ndim != 4 or y.shape[2] != y.shape[3] or y.shape[1] != tt.size:
            raise InputError(f"plot_mimo_steps: response {label!r} has shape {y.shape}, expected "
                             f"(n_plants, n_t, n, n) with n_t = {tt.size} (the length of t)")
        if n is None:
            n = y.shape[2]
        elif y.shape[2] != n:
            raise InputError(f"plot_mimo_steps: response {label!r} is {y.shape[2]} x {y.shape[2]}, the first "
                             f"one {n} x {n}")
        data.append((label, tt, y))
    assert n is not None
    fig, ax = _mimo_grid(n, axes, "plot_mimo_steps")
    src = "r" if kind == "reference" else "d"
    for i in range(n):
        for j in range(n):
            a = ax[i, j]
            for k, (label, tt, y) in enumerate(data):
                segs = [np.column_stack([tt, y[p, :, i, j]]) for p in range(y.shape[0])]
                a.add_collection(mcoll.LineCollection(segs, colors=f"C{k % 10}", linewidths=0.7, alpha=0.6,
                                                      gid=f"qft-mimo-step:{label}"), autolim=True)
            if kind == "reference" and i == j:
                a.axhline(1.0, color="0.5", lw=0.8, ls=":", gid="qft-mimo-target")
            a.axhline(0.0, color="0.8", lw=0.6)
            a.autoscale_view()
            tmax = max(float(tt[-1]) for _, tt, _ in data)
            a.set_xlim(min(float(tt[0]) for _, tt, _ in data), tmax)
            a.set_title(f"{src}_{j + 1} → y_{i + 1}", fontsize=10)
            a.grid(True, color="0.9", lw=0.5)
            if i == n - 1:
                a.set_xlabel("Time (s)")
            a.tick_params(labelbottom=True)
    handles = [mlines.Line2D([], [], color=f"C{k % 10}", lw=1.0, label=f"{label} ({y.shape[0]} plants)")
               for k, (label, _, y) in enumerate(data)]
    what = "unit reference steps" if kind == "reference" else "unit output-disturbance steps"
    _grid_header(fig, handles, title or f"Outputs for {what}", 3)
    return fig


def plot_mimo_verification(verification: Any, axes: Any = None, *, title: str | None = None) -> Any:
    """The MIMO verification's margins: panel ``(i, j)`` holds the element specs on ``(i, j)``, each its
    worst margin over the plants against frequency (the verification grid), its design-frequency
    margins (dots) and the worst point found (a cross: refined or searched), as
    :func:`plot_verification` does for SISO.

    Parameters
    ----------
    verification : MimoVerification
        From :func:`qftopt.mimo.verify_mimo` (its ``specs`` rows and their ``elements``).
    axes : n x n array of matplotlib Axes, optional
    title : str, optional

    Returns
    -------
    matplotlib Figure
        Each spec's margin curve has ``gid`` ``"qft-mimo-margin:<k>"`` (``k`` its row in
        ``verification.specs``).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import qftopt as qft
    >>> from qftopt.mimo import MatrixPlant, verify_mimo
    >>> P = MatrixPlant.from_expressions([["1/(s+1)", "0"], ["0", "2/(s+1)"]], {})
    >>> v = verify_mimo(P, [qft.Sensitivity(2.0, element=(1, 1))], [1.0, 1.0], design_omega=[1.0])
    >>> fig = plot_mimo_verification(v)
    >>> len(fig.axes), fig.axes[0].get_xscale()
    (4, 'log')
    """
    specs = tuple(getattr(verification, "specs", ()))
    elements = tuple(getattr(verification, "elements", ()))
    if len(elements) != len(specs):
        raise InputError("plot_mimo_verification: expected a MimoVerification (spec rows with their elements)")
    n = int(getattr(verification, "n", 0) or max([max(e) for e in elements], default=1))
    fig, ax = _mimo_grid(n, axes, "plot_mimo_verification", panel=(4.2, 2.9))
    used = np.zeros((n, n), dtype=bool)
    lows: dict[tuple[int, int], list[float]] = {}
    highs: dict[tuple[int, int], list[float]] = {}
    for k, (row, el) in enumerate(zip(specs, elements)):
        i, j = int(el[0]) - 1, int(el[1]) - 1
        a = ax[i, j]
        used[i, j] = True
        om = np.asarray(row.omega, dtype=float)
        m = np.asarray(row.margin_db, dtype=float)
        color = f"C{k % 10}"
        desc = row.description.split(": ", 1)[-1] if ": " in row.description else row.description
        if om.size:
            a.plot(om, np.clip(m, -200.0, 200.0), lw=1.2, color=color, gid=f"qft-mimo-margin:{k}",
                   label=f"{row.kind}: {desc} (worst {row.worst_margin_db:+.2f} dB)")
            fin = m[np.isfinite(m)]
            if fin.size:
                lows.setdefault((i, j), []).append(float(fin.min()))
                highs.setdefault((i, j), []).append(float(fin.max()))
        dm = row.design_margins_db
        if dm:
            a.plot(list(dm.keys()), np.clip(list(dm.values()), -200.0, 200.0), ls="none", marker="o",
                   color=color, markersize=4, gid=f"qft-mimo-design:{k}")
        w = row.at_omega
        if np.isfinite(row.worst_margin_db) and 0 < w < np.inf:
            a.plot([w], [np.clip(row.worst_margin_db, -200.0, 200.0)], ls="none", marker="x", ms=8, mew=2,
                   color=color, gid=f"qft-mimo-worst:{k}")
    for i in range(n):
        for j in range(n):
            a = ax[i, j]
            a.set_xscale("log")
            a.set_title(f"element ({i + 1},{j + 1})", fontsize=10)
            if not used[i, j]:
                a.text(0.5, 0.5, "no spec", transform=a.transAxes, ha="center", va="center", color="0.4")
                continue
            a.axhline(0.0, color="crimson", lw=1.0, ls="--")
            if (i, j) in lows:     # near the bound matters: the roll-off is clipped 60 dB below it
                top = max(5.0, max(highs[(i, j)]) + 5.0)
                a.set_ylim(max(min(lows[(i, j)]) - 5.0, min(top - 80.0, -60.0)), top)
            a.grid(True, which="both", color="0.9", lw=0.5)
            a.legend(fontsize=7, loc="best")
            if i == n - 1:
                a.set_xlabel("Frequency (rad/s)")
            if j == 0:
                a.set_ylabel("worst margin (dB)")
            a.tick_params(labelbottom=True)
    stable = verification.stable
    st = "stable" if stable else ("UNSTABLE" if stable is False else "stability unproven")
    fig.suptitle(title or f"MIMO verification: {'success' if verification.success else 'FAILED'}, {st} "
                 "(margin > 0 dB: violated)")
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    return fig
