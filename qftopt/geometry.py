"""Planar geometry of templates: Voronoi cells, ray candidates, hulls.

Why this matters for QFT bounds.  With the nominal loop ``L0`` and template
points ``q_k = P_k / P_0`` (``w_k = 1 / q_k``), every spec is a monotone
function of a distance:

* ``|L_k / (1 + L_k)| = |L0| / |w_k - (-L0)|`` and
  ``|P_k / (1 + L_k)| = |P_0| / |w_k - (-L0)|``: the worst plant is the point
  ``w_k`` *nearest* to ``-L0``;
* ``|1 / (1 + L_k)|`` and ``|G / (1 + L_k)|`` scale with
  ``1 / |q_k - (-1/L0)|``: the worst plant is the point ``q_k`` nearest to
  ``-1/L0``;
* ``min_k |T_k|`` is attained by the point ``w_k`` *farthest* from ``-L0``,
  always a convex-hull vertex.

At a fixed nominal phase ``phi`` the query point ``-L0 = g exp(j(phi + pi))``
runs along a ray from the origin as ``g`` varies (and ``-1/L0`` along the ray
at angle ``pi - phi``).  The nearest point along the ray is always one whose
Voronoi cell the ray crosses, so those points (plus the hull vertices) are an
exact candidate set per phase: bounds computed from them equal the bounds of
the whole template.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["hull_indices", "VoronoiCells", "voronoi_cells", "ray_candidates", "cells_leaving_region"]


def hull_indices(z: np.ndarray) -> np.ndarray:
    """Indices of the convex-hull vertices of complex points ``z`` (all points if degenerate).

    Examples
    --------
    >>> hull_indices(np.array([0, 1, 1j, 0.2 + 0.2j])).tolist()
    [0, 1, 2]
    """
    from scipy.spatial import ConvexHull, QhullError

    z = np.asarray(z, dtype=complex).ravel()
    if z.size < 3:
        return np.arange(z.size)
    try:
        return np.sort(ConvexHull(np.column_stack([z.real, z.imag])).vertices)
    except QhullError:
        return np.arange(z.size)  # collinear: every point may be extreme


@dataclass(frozen=True, eq=False)
class VoronoiCells:
    """Voronoi cells of complex points, bounded by far dummy sites.

    Attributes
    ----------
    points : ndarray, complex, shape (n,)
        The (deduplicated) sites.
    inverse : ndarray, shape (n_original,)
        Map from the original points to the deduplicated sites.
    simplices : ndarray, shape (m, 3)
        Delaunay triangles of sites plus dummies (dummy indices >= n).
    centers : ndarray, complex, shape (m,)
        Circumcenters (the Voronoi vertices).
    radii : ndarray, shape (m,)
        Circumradii.
    """

    points: np.ndarray
    inverse: np.ndarray
    simplices: np.ndarray
    centers: np.ndarray
    radii: np.ndarray
    delaunay: object
    center: complex = 0.0
    scale: float = 1.0

    def locate(self, z: np.ndarray, start: np.ndarray | None = None, *, max_steps: int = 64) -> np.ndarray:
        """Index of the Delaunay triangle containing each complex point (-1 outside or not found).

        A vectorized visibility walk from ``start`` (default: triangle 0)
        across the edge with the most negative barycentric coordinate; points
        not reached within ``max_steps`` report -1 (callers treat that as
        "outside", the conservative answer).  scipy's ``find_simplex`` is not
        used: its barycentric set-up costs seconds on loaded machines.
        """
        u = (np.asarray(z, dtype=complex).ravel() - self.center) / self.scale
        verts = self.delaunay.points
        simp = self.simplices
        nb = self.delaunay.neighbors
        cur = np.zeros(u.size, dtype=np.int64) if start is None else np.asarray(start, dtype=np.int64).copy()
        out = np.full(u.size, -1, dtype=np.int64)
        active = np.arange(u.size)
        px, py = u.real, u.imag
        for _ in range(max_steps):
            if active.size == 0:
                break
            t = cur[active]
            a, b, c = verts[simp[t, 0]], verts[simp[t, 1]], verts[simp[t, 2]]
            x, y = px[active], py[active]
            det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
            l1 = ((b[:, 0] - x) * (c[:, 1] - y) - (c[:, 0] - x) * (b[:, 1] - y)) / det
            l2 = ((c[:, 0] - x) * (a[:, 1] - y) - (a[:, 0] - x) * (c[:, 1] - y)) / det
            l3 = 1.0 - l1 - l2
            lam = np.stack([l1, l2, l3], axis=1)
            worst = np.argmin(lam, axis=1)
            inside = lam[np.arange(t.size), worst] >= -1e-12
            out[active[inside]] = t[inside]
            nxt = nb[t[~inside], worst[~inside]]
            moving = active[~inside]
            gone = nxt < 0
            cur[moving[~gone]] = nxt[~gone]
            active = moving[~gone]
        return out

    @property
    def n(self) -> int:
        """Number of real sites."""
        return self.points.size

    def real_triangles(self) -> np.ndarray:
        """Mask of the triangles whose three vertices are real sites."""
        return np.all(self.simplices < self.n, axis=1)

    def touches_dummy(self) -> np.ndarray:
        """Sites with a dummy Delaunay neighbour: their cells may be clipped (hull and near-hull sites)."""
        out = np.zeros(self.n, dtype=bool)
        dummy_tri = ~self.real_triangles()
        v = self.simplices[dummy_tri].ravel()
        out[v[v < self.n]] = True
        return out


def voronoi_cells(z: np.ndarray) -> VoronoiCells | None:
    """Delaunay triangulation and Voronoi vertices of complex points.

    Eight dummy sites at ten times the cloud's radius make every real cell
    bounded; sites whose cells they clip are reported by
    :meth:`VoronoiCells.touches_dummy`.  Returns ``None`` when fewer than two distinct points exist.

    Examples
    --------
    >>> cells = voronoi_cells(np.array([0, 1, 1j, 1 + 1j]))
    >>> cells.n
    4
    """
    from scipy.spatial import Delaunay, QhullError

    z = np.asarray(z, dtype=complex).ravel()
    scale = max(float(np.max(np.abs(z))), 1e-300) if z.size else 1.0
    # exact duplicates are removed here; near-duplicates are left to Qhull (reported as coplanar)
    _, first, inverse = np.unique(z, return_index=True, return_inverse=True)
    pts = z[first]
    n = pts.size
    if n < 2:
        return None
    center = np.mean(pts)
    rad = max(float(np.max(np.abs(pts - center))), 1e-12 * scale)
    # triangulate centred, unit-radius coordinates with dummies at 10 radii: far enough that only
    # cells reaching beyond ~5 radii are clipped (those sites are flagged by `touches_dummy`),
    # near enough that the paraboloid lifting keeps full precision for the real sites
    unit = (pts - center) / rad
    dummies = 10.0 * np.exp(2j * np.pi * (np.arange(8) + 0.5) / 8)
    allp = np.concatenate([unit, dummies])
    xy = np.column_stack([allp.real, allp.imag])
    try:
        tri = Delaunay(xy)
    except QhullError:  # pragma: no cover - dummies make the set 2-D
        return None
    simp = tri.simplices
    P = allp[simp]
    a, b, c = P[:, 0], P[:, 1], P[:, 2]
    # circumcenter of a triangle in the complex plane
    ab, ac = b - a, c - a
    d = 2.0 * (ab.real * ac.imag - ab.imag * ac.real)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (ac.imag * abs(ab) ** 2 - ab.imag * abs(ac) ** 2) / d
        uy = (ab.real * abs(ac) ** 2 - ac.real * abs(ab) ** 2) / d
    cen = a + (ux + 1j * uy)
    bad = ~np.isfinite(cen)
    cen = np.where(bad, (a + b + c) / 3.0, cen)
    radii = np.abs(cen - a) * rad
    cen = center + rad * cen
    return VoronoiCells(pts, inverse.ravel(), simp, cen, radii, tri, complex(center), rad)


def ray_candidates(z: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which points can be nearest to some point of each ray from the origin.

    Parameters
    ----------
    z : ndarray, complex, shape (n,)
        Points (none at the origin).
    theta : ndarray, shape (n_ray,)
        Ray directions in radians.

    Returns
    -------
    rows, points : ndarray of int
        Flat pairs: point ``points[m]`` is a candidate for ray ``rows[m]``.
        A point is a candidate when the ray crosses its Voronoi cell, when it
        is a hull vertex (nearest far out along the ray) or when it is the
        point nearest the origin (nearest close to the origin).  This is an
        exact superset of the nearest points along each ray.  Coincident
        points are represented by one of them.

    Examples
    --------
    >>> z = np.array([1.0, 2.0, 3.0, 2 + 1j, 2 - 1j])
    >>> rows, pts = ray_candidates(z, np.array([0.0]))
    >>> sorted(pts.tolist())
    [0, 1, 2, 3, 4]
    """
    z = np.asarray(z, dtype=complex).ravel()
    theta = np.asarray(theta, dtype=float).ravel()
    nray = theta.size
    cells = voronoi_cells(z)
    if cells is None or cells.n < 4:
        rows, pts = np.meshgrid(np.arange(nray), np.arange(z.size), indexing="ij")
        return rows.ravel(), pts.ravel()
    n = cells.n
    sites = cells.points
    rep = np.full(n, -1)
    rep[cells.inverse[::-1]] = np.arange(z.size)[::-1]  # first original index of every site
    ang0 = np.arctan2(sites.imag, sites.real)
    # incidences (triangle, vertex) for real vertices: cell k has the circumcenters of its triangles
    tri_idx = np.repeat(np.arange(cells.simplices.shape[0]), 3)
    vert = cells.simplices.ravel()
    real = vert < n
    tri_idx, vert = tri_idx[real], vert[real]
    c = cells.centers[tri_idx]
    twopi = 2.0 * np.pi
    delta = np.arctan2(c.imag, c.real) - ang0[vert]
    delta -= twopi * np.rint(delta / twopi)
    order = np.lexsort((delta, vert))
    vs, ds = vert[order], delta[order]
    starts = np.flatnonzero(np.r_[True, vs[1:] != vs[:-1]])
    dmin = np.full(n, np.inf)
    dmax = np.full(n, -np.inf)
    dmin[vs[starts]] = ds[starts]
    dmax[vs[starts]] = ds[np.r_[starts[1:] - 1, vs.size - 1]]
    # sites that Qhull left out of the triangulation coincide with a vertex (to its precision): share its cell
    cop = getattr(cells.delaunay, "coplanar", np.zeros((0, 3), dtype=int))
    if cop.size:
        cop = cop[(cop[:, 0] < n) & (cop[:, 2] < n)]
        dmin[cop[:, 0]] = dmin[cop[:, 2]]
        dmax[cop[:, 0]] = dmax[cop[:, 2]]
        ang0[cop[:, 0]] = ang0[cop[:, 2]]
    # points that are candidates on every ray
    everywhere = np.zeros(n, dtype=bool)
    everywhere[int(np.argmin(np.abs(sites)))] = True  # its cell contains the origin
    everywhere[hull_indices(sites)] = True
    everywhere |= cells.touches_dummy()  # cell clipped by a dummy: treat as unbounded
    everywhere |= ~np.isfinite(dmin) | ((dmax - dmin) >= np.pi - 1e-6)  # may contain the origin
    # angular intervals of the other cells, matched against the sorted ray angles
    tol = 1e-9
    t = theta - twopi * np.floor(theta / twopi)
    rorder = np.argsort(t, kind="stable")
    ts = t[rorder]
    k = np.flatnonzero(~everywhere)
    a = ang0[k] + dmin[k] - tol
    b = ang0[k] + dmax[k] + tol
    shift = twopi * np.floor(a / twopi)
    a, b = a - shift, b - shift
    i0 = np.searchsorted(ts, a, side="left")
    i1 = np.searchsorted(ts, b, side="right")
    j1 = np.where(b > twopi, np.searchsorted(ts, b - twopi, side="right"), 0)  # wrapped part [0, b - 2pi]
    cnt1 = i1 - i0
    cnt2 = j1
    pos = np.concatenate([_ranges(i0, cnt1), _ranges(np.zeros_like(j1), cnt2)])
    owner = np.concatenate([np.repeat(k, cnt1), np.repeat(k, cnt2)])
    ev = np.flatnonzero(everywhere)
    rows = np.concatenate([rorder[pos], np.repeat(np.arange(nray), ev.size)])
    pts = np.concatenate([owner, np.tile(ev, nray)])
    return rows, rep[pts]


def _ranges(start: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(start[i], start[i] + count[i])`` (vectorized)."""
    count = np.asarray(count, dtype=np.int64)
    total = int(count.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offs = np.repeat(np.cumsum(count) - count, count)
    return np.repeat(np.asarray(start, dtype=np.int64), count) + (np.arange(total) - offs)


def cells_leaving_region(z: np.ndarray, *, factor: float = 1.0) -> np.ndarray:
    """Points whose Voronoi cell is not inside the region the points sample.

    The region is the union of the Delaunay triangles whose circumradius is
    at most ``factor`` times the smallest radius that still gives every point
    a triangle (a conservative alpha-shape).  A point whose cell lies inside
    the region can only be nearest to query points inside the region, so it
    never matters for queries outside it.

    Parameters
    ----------
    z : ndarray, complex, shape (n,)
        Points.
    factor : float
        Scale of the alpha radius (smaller keeps more points).

    Returns
    -------
    ndarray of bool, shape (n,)

    Examples
    --------
    >>> x, y = np.meshgrid(np.arange(5.0), np.arange(5.0))
    >>> keep = cells_leaving_region((x + 1j * y).ravel())
    >>> int(keep.sum())       # the 16 points on the border of a 5 x 5 grid
    16
    """
    z = np.asarray(z, dtype=complex).ravel()
    cells = voronoi_cells(z)
    if cells is None or cells.n < 4:
        return np.ones(z.size, dtype=bool)
    n = cells.n
    simp = cells.simplices
    real_tri = cells.real_triangles()
    inc_tri = np.repeat(np.arange(simp.shape[0]), 3)
    inc_v = simp.ravel()
    rv = inc_v < n
    inc_tri, inc_v = inc_tri[rv], inc_v[rv]
    # smallest circumradius among each site's real triangles
    rad = np.where(real_tri, cells.radii, np.inf)
    min_r = np.full(n, np.inf)
    np.minimum.at(min_r, inc_v, rad[inc_tri])
    finite = np.isfinite(min_r)
    if not np.any(finite):
        return np.ones(z.size, dtype=bool)
    alpha = factor * float(np.max(min_r[finite]))
    good = real_tri & (cells.radii <= alpha * (1 + 1e-9))
    # each circumcenter lies in or near its own triangle: walk from there
    where = cells.locate(cells.centers, start=np.arange(simp.shape[0]))
    center_inside = (where >= 0) & good[np.maximum(where, 0)]
    ok = good[inc_tri] & center_inside[inc_tri]
    interior = np.ones(n, dtype=bool)
    np.logical_and.at(interior, inc_v, ok)
    interior &= finite
    cop = getattr(cells.delaunay, "coplanar", np.zeros((0, 3), dtype=int))
    if cop.size:
        cop = cop[(cop[:, 0] < n) & (cop[:, 2] < n)]
        interior[cop[:, 0]] = interior[cop[:, 2]]
    return ~interior[cells.inverse]
