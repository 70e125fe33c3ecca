"""Working-volume geometry: alpha-shapes, convex hulls and path checks on point clouds.

A robot's working volume is the image of its joint space under the direct
kinematics.  Sampling the joint space and mapping every sample through the
forward kinematics gives a point cloud; this module turns such a cloud into a
solid that can be measured (volume, bounding box), queried (``contains``,
``distance_to_boundary``), drawn (``plot_volume``) and checked against a
planned Cartesian path (``check_path``).  It knows nothing of any particular
robot: the caller supplies the cloud.

Two solids are offered so that they can be compared, as in the slides:

* :class:`AlphaShape` -- the union of the Delaunay tetrahedra whose
  circumradius is below ``alpha`` (Edelsbrunner, Kirkpatrick & Seidel, "On the
  shape of a set of points in the plane", IEEE Trans. Inf. Theory 29(4), 1983;
  Edelsbrunner & Mücke, "Three-dimensional alpha shapes", ACM TOG 13(1), 1994).
  It follows concavities and holes that are wider than about ``2 * alpha``.
* :class:`ConvexHullVolume` -- the convex hull of the cloud, which always
  over-estimates a non-convex working volume.

Both expose the same interface (``volume``, ``bounds``, ``boundary_vertices``,
``boundary_triangles``, ``contains``, ``distance_to_boundary``), so
:func:`check_path` and :func:`plot_volume` accept either.

All lengths (points, ``alpha``, tolerances, margins, distances) are in the
units of the point cloud, normally metres.

This module is runtime code: it imports numpy and scipy only, and matplotlib
lazily inside :func:`plot_volume`.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

from .errors import DynagenError

__all__ = [
    "AlphaShape",
    "ConvexHullVolume",
    "PathCheck",
    "WorkspaceError",
    "check_path",
    "plot_volume",
]


class WorkspaceError(DynagenError, ValueError):
    """A path leaves the working volume, or comes too close to its boundary or to a singularity."""


# ---------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------

def _as_cloud(points, name: str = "points", min_points: int = 0) -> np.ndarray:
    """Return ``points`` as a finite float array of shape (N, 3), or raise naming what is wrong."""
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3); got shape {arr.shape}")
    if arr.shape[0] < min_points:
        raise ValueError(
            f"{name} must hold at least {min_points} points to span a volume; got {arr.shape[0]}"
        )
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{name} must be finite; row {i} is {arr[i].tolist()} "
            f"({int(bad.sum())} non-finite row(s) in all)"
        )
    return arr


def _as_queries(points, name: str = "points") -> tuple[np.ndarray, tuple[int, ...]]:
    """Return query points flattened to (M, 3) plus the leading shape to restore results to."""
    arr = np.asarray(points, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3); got shape {arr.shape}")
    flat = arr.reshape(-1, 3)
    bad = ~np.isfinite(flat).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} must be finite; point {i} is {flat[i].tolist()}")
    return flat, arr.shape[:-1]


def _finite_scalar(value, name: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number; got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite; got {out}")
    return out


# ---------------------------------------------------------------------------
# Vectorised geometry kernels
# ---------------------------------------------------------------------------

def _tetra_geometry(points: np.ndarray, simplices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Circumradius, volume and barycentric transform of every tetrahedron, in bulk.

    With edges ``a, b, c`` from the last vertex ``v3`` to ``v0, v1, v2`` and
    ``det = a.(b x c)``, the three cross products serve all three results:

    * circumcentre offset from ``v3``:
      ``o = (|a|^2 (b x c) + |b|^2 (c x a) + |c|^2 (a x b)) / (2 det)``, so
      the circumradius is ``|o|``; working relative to a vertex keeps the
      cancellation error proportional to the tetrahedron's size rather than
      its distance from the origin.  Flat tetrahedra get ``inf``, so no
      ``alpha`` keeps them;
    * volume ``|det| / 6``;
    * ``T^-1`` for ``T = [a b c]`` is the adjugate, rows ``b x c``, ``c x a``,
      ``a x b``, over ``det``.

    The transform has the layout and conventions of scipy's
    ``Delaunay.transform`` (``out[s, :3] = T^-1``, ``out[s, 3] = v3``; all
    NaN when the reciprocal 1-norm condition number is below ``1000 * eps``,
    which ``find_simplex`` treats as degenerate).  scipy builds it with three
    LAPACK calls per tetrahedron; with OpenBLAS's threads on a busy machine
    its time for the same tetrahedra varied by orders of magnitude from run
    to run, where the vectorised computation here takes a steady time.
    The condition number is computed exactly rather than estimated as
    ``dgecon`` does, which can only matter for tetrahedra at the threshold.

    Returns
    -------
    radius : ndarray, shape (M,)
    volume : ndarray, shape (M,)
    transform : ndarray, shape (M, 4, 3)
    """
    v = points[simplices]
    r = v[:, 3]
    a, b, c = v[:, 0] - r, v[:, 1] - r, v[:, 2] - r
    bxc, cxa, axb = np.cross(b, c), np.cross(c, a), np.cross(a, b)
    det = np.einsum("ij,ij->i", a, bxc)
    num = (
        np.einsum("ij,ij->i", a, a)[:, None] * bxc
        + np.einsum("ij,ij->i", b, b)[:, None] * cxa
        + np.einsum("ij,ij->i", c, c)[:, None] * axb
    )
    out = np.empty((len(simplices), 4, 3))
    out[:, 0], out[:, 1], out[:, 2], out[:, 3] = bxc, cxa, axb, r
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = np.linalg.norm(num, axis=1) / (2.0 * np.abs(det))
        out[:, :3] /= det[:, None, None]
        norm_t = np.maximum(np.maximum(np.abs(a).sum(1), np.abs(b).sum(1)), np.abs(c).sum(1))
        norm_tinv = np.abs(out[:, :3]).sum(axis=1).max(axis=1)
        rcond = 1.0 / (norm_t * norm_tinv)
    radius[~np.isfinite(radius)] = np.inf
    out[~(rcond >= 1000 * np.finfo(float).eps)] = np.nan
    return radius, np.abs(det) / 6.0, out


def _point_triangle_distance(p, a, b, c) -> np.ndarray:
    """Exact Euclidean distance from points to triangles; all arguments broadcast over (..., 3).

    The closest point is found by the Voronoi-region test of Ericson,
    *Real-Time Collision Detection* (2005), section 5.1.5: the barycentric
    sign tests decide whether it is a vertex, lies on an edge or inside the
    face.  ``np.select`` takes the first true condition, which reproduces the
    order of Ericson's early returns, so the regions never overlap.
    """
    def dot(x, y):
        return np.einsum("...i,...i->...", x, y)

    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = dot(ab, ap), dot(ac, ap)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        # Branches not selected may divide by zero; np.select discards them.
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = 1.0 / (va + vb + vc)
        v_in, w_in = vb * denom, vc * denom
    conds = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0),
    ]
    # Offsets from ``a`` of the closest point in each region, as scalar
    # multiples of ab and ac (vertex b is 1*ab, c is 1*ac, edge bc is
    # (1-t) ab + t ac).
    s_ab = np.select(conds, [0.0, 1.0, t_ab, 0.0, 0.0, 1.0 - t_bc], v_in)
    s_ac = np.select(conds, [0.0, 0.0, 0.0, 1.0, t_ac, t_bc], w_in)
    diff = ap - s_ab[..., None] * ab - s_ac[..., None] * ac
    return np.sqrt(dot(diff, diff))


def _cell_order(points: np.ndarray, lo: np.ndarray, hi: np.ndarray, cells: int) -> np.ndarray:
    """Permutation that visits ``points`` cell by cell on a regular grid over [lo, hi].

    ``Delaunay.find_simplex`` walks from the simplex it found for the previous
    point, so feeding it spatially sorted points turns each walk into a few
    steps; on random order it walks across the whole triangulation each time,
    which dominates on large clouds.
    """
    span = np.where(hi > lo, hi - lo, 1.0)
    g = ((points - lo) / span * cells).astype(np.int64)
    np.clip(g, 0, cells - 1, out=g)
    # Serpentine (boustrophedon) order so that consecutive rows start where the last one ended.
    g[:, 1] = np.where(g[:, 0] % 2 == 1, cells - 1 - g[:, 1], g[:, 1])
    g[:, 2] = np.where((g[:, 0] * cells + g[:, 1]) % 2 == 1, cells - 1 - g[:, 2], g[:, 2])
    key = (g[:, 0] * cells + g[:, 1]) * cells + g[:, 2]
    return np.argsort(key, kind="stable")


def _n_workers() -> int:
    # The CPUs this process may run on, which in a container can be fewer than os.cpu_count().
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        usable = os.cpu_count() or 1
    return max(1, min(4, usable))


# ---------------------------------------------------------------------------
# Shared machinery: a solid bounded by a closed triangle mesh
# ---------------------------------------------------------------------------

class _TriangulatedVolume:
    """Distance queries and tolerance handling shared by the two solids.

    Subclasses set ``points``, ``boundary_triangles`` (indices into
    ``points``, oriented with outward normals), ``volume`` and ``bounds`` and
    implement ``_inside(points) -> bool array`` exactly (tol = 0).
    """

    points: np.ndarray
    boundary_triangles: np.ndarray
    volume: float
    bounds: np.ndarray

    # Distance-search tuning, chosen on a 10^5-point ball (7000 boundary
    # triangles) over path, random and near-surface queries:
    # - candidate counts tried in turn; after the last the answer keeps its
    #   guaranteed bound rather than growing towards every triangle (deep
    #   points, where many triangles are nearly equidistant, would cost far more);
    _DIST_K = (16, 64)
    # - sample covering radius as a multiple of the median triangle's
    #   centroid-to-vertex radius: finer sampling certifies no more points
    #   but makes the KD-tree slower for deep points;
    _EPS_FACTOR = 1.0
    # - KD-tree leaf size: 64 was faster than scipy's 16 for deep points;
    _LEAFSIZE = 64
    # - point-chunk size so the (m, k, 3) candidate arrays stay near 50 MB;
    _DIST_BUDGET = 2_000_000
    # - upper limit on surface samples.
    _MAX_SAMPLES = 2_000_000

    @property
    def boundary_vertices(self) -> np.ndarray:
        """Indices into ``points`` of the vertices used by ``boundary_triangles``, sorted."""
        return np.unique(self.boundary_triangles)

    @property
    def distance_tolerance(self) -> float:
        """Worst-case overestimate of :meth:`distance_to_boundary` for points the search could not certify."""
        return self._distance_index()[3]

    def _inside(self, pts: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _distance_index(self):
        """Surface samples, their KD-tree and covering radius, built on first use.

        Each boundary triangle ``T`` is cut into ``n_T**2`` similar
        sub-triangles (``n_T`` per edge) and sampled at their centroids.  A
        triangle's points all lie within ``r_T`` (largest centroid-to-vertex
        distance) of its centroid, and the sub-triangles are ``T`` scaled by
        ``1/n_T``, so every point of the surface lies within
        ``eps = max r_T / n_T`` of a sample.  ``n_T`` is chosen to make
        ``eps`` about the median ``r_T``: typical triangles keep one sample,
        large ones (convex-hull facets, say) get many, so a point over the
        middle of a large facet is found as easily as a point near a vertex.
        """
        cached = getattr(self, "_dist_cache", None)
        if cached is not None:
            return cached
        tri = self.points[self.boundary_triangles]
        centroids = tri.mean(axis=1)
        r_tri = np.linalg.norm(tri - centroids[:, None, :], axis=2).max(axis=1)
        eps = self._EPS_FACTOR * float(np.median(r_tri))
        while True:
            n_sub = np.maximum(1, np.ceil(r_tri / eps)).astype(np.int64)
            if int((n_sub ** 2).sum()) <= max(self._MAX_SAMPLES, len(tri)):
                break
            eps *= 1.5
        samples, owner = [], []
        for n in np.unique(n_sub):
            ids = np.flatnonzero(n_sub == n)
            # Barycentric (u, v) of the sub-triangle centroids: n(n+1)/2 upright ones
            # and n(n-1)/2 inverted ones.
            i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
            up = (i + j) <= n - 1
            down = (i + j) <= n - 2
            uv = np.concatenate(
                [np.column_stack([i[up] + 1 / 3, j[up] + 1 / 3]),
                 np.column_stack([i[down] + 2 / 3, j[down] + 2 / 3])]
            ) / n
            a, ab, ac = tri[ids, 0], tri[ids, 1] - tri[ids, 0], tri[ids, 2] - tri[ids, 0]
            pts = a[:, None, :] + uv[None, :, 0:1] * ab[:, None, :] + uv[None, :, 1:2] * ac[:, None, :]
            samples.append(pts.reshape(-1, 3))
            owner.append(np.repeat(ids, len(uv)))
        samples = np.concatenate(samples)
        owner = np.concatenate(owner)
        eps_max = float((r_tri / n_sub).max())
        cached = (tri, cKDTree(samples, leafsize=self._LEAFSIZE), owner, eps_max)
        self._dist_cache = cached
        return cached

    def _unsigned_distance(self, pts: np.ndarray, exact_below: float = -np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Distance from each point to the nearest boundary triangle, with a certified lower bound.

        The candidates are the triangles owning the ``k`` samples nearest to
        the point; their exact distances give ``best``, an upper bound on the
        true distance ``d*``.  Every triangle point lies within ``eps`` of a
        sample of that triangle, and every sample outside the ``k`` is at
        least ``d_k`` away, so a triangle without a candidate sample is at
        least ``d_k - eps`` away: ``d* >= min(best, d_k - eps)``, and when
        ``best <= d_k - eps`` the answer is exact.  Otherwise ``k`` grows
        through ``_DIST_K``.  A point still open after the last step keeps
        ``best``, which is within ``eps`` of ``d*`` (the true closest point
        has a sample within ``eps``, so ``best <= d_1 <= d* + eps``), unless
        its lower bound is at or below ``exact_below``: those points are
        finished exactly over every triangle with a sample within
        ``best + eps``, which by the same argument includes the nearest one.

        Returns
        -------
        distance, lower : ndarray, shape (M,)
            ``lower <= d* <= distance``; equal where the answer is exact,
            which includes every point with ``d* <= exact_below``.
        """
        if pts.shape[0] == 0:
            return np.zeros(0), np.zeros(0)
        tri, tree, owner, eps = self._distance_index()
        n_samples = len(owner)
        out = np.full(pts.shape[0], np.inf)
        lower = np.zeros(pts.shape[0])
        open_idx = np.arange(pts.shape[0])
        for step, k in enumerate(self._DIST_K):
            k = min(k, n_samples)
            chunk = max(1, self._DIST_BUDGET // (3 * k))
            still_open = []
            for start in range(0, open_idx.size, chunk):
                idx = open_idx[start:start + chunk]
                p = pts[idx]
                dk, ik = tree.query(p, k=k, workers=-1)
                dk = dk.reshape(len(idx), k)
                # Several of the k samples usually lie on the same triangle;
                # measuring each (point, triangle) pair once saves most of the work.
                own = np.sort(owner[ik.reshape(len(idx), k)], axis=1)
                first = np.ones(own.shape, bool)
                first[:, 1:] = own[:, 1:] != own[:, :-1]
                rows, cols = np.nonzero(first)
                cand = tri[own[rows, cols]]
                d = _point_triangle_distance(p[rows], cand[:, 0], cand[:, 1], cand[:, 2])
                # rows is sorted and every row occurs, so each row's run starts where rows steps.
                starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
                best = np.minimum.reduceat(d, starts)
                bound = dk[:, -1] - eps
                certified = np.ones(len(idx), bool) if k == n_samples else best <= bound
                # Larger k sees every earlier candidate too, so best only improves.
                out[idx] = best
                lower[idx] = np.where(certified, best, np.maximum(bound, 0.0))
                still_open.append(idx[~certified])
            open_idx = np.concatenate(still_open)
            if not open_idx.size or k == n_samples:
                break
        need = open_idx[lower[open_idx] <= exact_below]
        if need.size:
            # The relative slack keeps a sample at exactly best + eps from being lost to rounding.
            radius = (out[need] + eps) * (1.0 + 1e-9) + 1e-300
            near = tree.query_ball_point(pts[need], radius, workers=-1)
            for i, sample_ids in zip(need, near):
                cand = tri[np.unique(owner[sample_ids])]
                d = _point_triangle_distance(pts[i], cand[:, 0], cand[:, 1], cand[:, 2]).min()
                out[i] = lower[i] = min(out[i], d)
        return out, lower

    def distance_to_boundary(self, points, exact_within: float = 0.0) -> np.ndarray:
        """Signed distance from points to the boundary surface: positive inside, negative outside.

        Method: every boundary triangle is sampled (see ``_distance_index``),
        a KD-tree over the samples proposes candidate triangles, and the exact
        point-triangle distance is taken over the candidates.  A bound on the
        triangles not proposed certifies the answer (see
        ``_unsigned_distance``), so no triangle is missed because the point is
        far from its vertices or over the middle of a large facet.

        Accuracy: the magnitude never underestimates the distance to the
        triangulated boundary.  It is exact (to rounding) wherever the search
        certifies it -- in practice everywhere within several triangle sizes
        of the surface -- and for every point closer than ``exact_within``.
        Elsewhere (deep inside, or far outside, where many triangles are
        nearly equidistant) it may overestimate by at most
        :attr:`distance_tolerance`, about half a typical boundary-triangle
        edge.  The sign comes from the exact inside test of :meth:`contains`.

        The triangulated boundary is itself an approximation of the true
        working-volume surface, off by the sampling error of the cloud: for a
        cloud with spacing ``h`` on a surface of curvature radius ``R`` the
        triangles sag inside the surface by about ``h**2 / (8 R)``, and an
        alpha-shape of a cloud sampled only in its interior lies inside the
        true surface by up to about one spacing.

        Parameters
        ----------
        points : array_like, shape (..., 3)
            Query points.
        exact_within : float, optional
            Distances below this (cloud units, >= 0) are computed exactly even
            where the fast search cannot certify them; default 0.

        Returns
        -------
        ndarray, shape (...)
            Signed distance, same unit as the cloud.
        """
        exact_within = _finite_scalar(exact_within, "exact_within")
        if exact_within < 0:
            raise ValueError(f"exact_within is a distance and must be >= 0; got {exact_within}")
        pts, lead = _as_queries(points)
        dist, _ = self._unsigned_distance(pts, exact_below=exact_within)
        inside = self._inside(pts)
        return np.where(inside, dist, -dist).reshape(lead)

    def contains(self, points, tol: float = 0.0) -> np.ndarray:
        """Whether points lie in the solid.

        Parameters
        ----------
        points : array_like, shape (..., 3)
            Query points.
        tol : float, optional
            Distance tolerance in cloud units.  ``0`` (default) is the exact
            inside test.  ``tol > 0`` also accepts points outside but within
            ``tol`` of the boundary; ``tol < 0`` demands at least ``-tol`` of
            clearance from the boundary.  Equivalently, True where the signed
            distance to the boundary is ``>= -tol``.  The decision is exact:
            distances are computed only for the points it can change, and
            exactly wherever they are near ``|tol|``.

        Returns
        -------
        ndarray of bool, shape (...)
        """
        tol = _finite_scalar(tol, "tol")
        pts, lead = _as_queries(points)
        inside = self._inside(pts)
        if tol > 0:
            lo, hi = self.bounds[0] - tol, self.bounds[1] + tol
            cand = ~inside & np.all((pts >= lo) & (pts <= hi), axis=1)
            if cand.any():
                inside[cand] = self._unsigned_distance(pts[cand], exact_below=tol)[0] <= tol
        elif tol < 0 and inside.any():
            inside[inside] = self._unsigned_distance(pts[inside], exact_below=-tol)[0] >= -tol
        return inside.reshape(lead)


# ---------------------------------------------------------------------------
# The two solids
# ---------------------------------------------------------------------------

class AlphaShape(_TriangulatedVolume):
    """Solid alpha-shape of a 3-D point cloud.

    The Delaunay tetrahedralisation of the points is computed and the
    tetrahedra whose circumradius is strictly less than ``alpha`` are kept;
    the solid is their union.

    **Convention.**  ``alpha`` is the radius ``r_α`` of the α-ball (the
    slides' ``r_α = 0.2``), not its square or its inverse as in some
    libraries.  A tetrahedron is kept when its empty circumsphere is smaller
    than an α-ball, i.e. when an α-ball cannot pass between its vertices.
    ``alpha = inf`` keeps every tetrahedron and gives the convex hull.

    This is the *regularised* (solid) alpha-shape: dangling triangles and
    edges of the full alpha-complex that bound no kept tetrahedron are left
    out, since a working volume is a solid.  Concavities and holes narrower
    than about ``2 * alpha`` are filled; features smaller than the sampling
    spacing need ``alpha`` larger than the spacing, or the solid breaks up.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Point cloud, N >= 4, finite, not all in one plane.
    alpha : float
        α-ball radius ``r_α`` > 0, same unit as ``points`` (``inf`` allowed).
    jitter : float, optional
        Size of a seeded (so reproducible) uniform random perturbation added
        to every coordinate before triangulating, as a fraction of the
        cloud's largest extent; default ``1e-7`` (75 nm on a 0.75 m
        workspace), ``0`` turns it off.  Clouds mapped from the faces of a
        joint box lie on exact spheres, and exactly cospherical points are
        Qhull's degenerate case: the Delta robot's cloud triangulates many
        times slower as given than perturbed (``1e-9`` helps less).  The
        perturbation is four or more orders of magnitude below any
        useful sample spacing.

    Attributes
    ----------
    points : ndarray, shape (N, 3)
        The cloud as triangulated (input plus ``jitter``); every other
        attribute and query is consistent with it.
    alpha : float
        The α-ball radius.
    delaunay : scipy.spatial.Delaunay
        The full tetrahedralisation.
    circumradii : ndarray, shape (M,)
        Circumradius of each Delaunay tetrahedron (``inf`` for flat ones).
    kept : ndarray of bool, shape (M,)
        Which Delaunay tetrahedra belong to the solid.
    tetrahedra : ndarray of int, shape (K, 4)
        Vertex indices of the kept tetrahedra.
    boundary_triangles : ndarray of int, shape (F, 3)
        Triangles on exactly one kept tetrahedron, vertices ordered so the
        normal ``(b - a) x (c - a)`` points out of the solid.
    volume : float
        Sum of the kept tetrahedra's volumes (cloud unit cubed).
    bounds : ndarray, shape (2, 3)
        ``[min, max]`` corner of the axis-aligned box around the solid.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> cloud = rng.uniform(-1.0, 1.0, size=(2000, 3))
    >>> shape = AlphaShape(cloud, alpha=0.5)
    >>> bool(shape.contains([0.0, 0.0, 0.0]))
    True
    """

    _JITTER_SEED = 20240601

    def __init__(self, points, alpha: float, jitter: float = 1e-7):
        pts = _as_cloud(points, min_points=4)
        try:
            alpha = float(alpha)
        except (TypeError, ValueError):
            raise ValueError(f"alpha must be a positive real number (the α-ball radius); got {alpha!r}") from None
        if not alpha > 0:  # also rejects NaN
            raise ValueError(
                f"alpha is the α-ball radius r_α and must be > 0 (inf gives the convex hull); got {alpha}"
            )
        jitter = _finite_scalar(jitter, "jitter")
        if jitter < 0:
            raise ValueError(f"jitter is a relative size and must be >= 0; got {jitter}")
        extent = np.ptp(pts, axis=0)
        if jitter > 0:
            # Checked before perturbing, which would give a flat cloud a fake
            # thickness; the covariance's smallest eigenvalue is the mean
            # squared distance from the best-fitting plane.
            centred = pts - pts.mean(axis=0)
            thickness = math.sqrt(max(float(np.linalg.eigvalsh(centred.T @ centred)[0]), 0.0) / len(pts))
            if not thickness > 100 * jitter * extent.max():
                raise ValueError(
                    f"points do not span a volume: their RMS distance from the best-fitting plane is "
                    f"{thickness:.3g}, against an extent per axis of {extent.tolist()} "
                    "(all in one plane or on one line?)"
                )
            rng = np.random.default_rng(self._JITTER_SEED)
            pts = pts + rng.uniform(-1.0, 1.0, size=pts.shape) * (jitter * extent.max())
        try:
            tri = Delaunay(pts)
        except QhullError as exc:
            raise ValueError(
                "points do not span a volume (all in one plane or on one line?); "
                f"extent per axis of {extent.tolist()}. Qhull said: {str(exc).splitlines()[0]}"
            ) from None
        simp = tri.simplices
        radius, tet_vol, transform = _tetra_geometry(pts, simp)
        kept = radius < alpha
        if not kept.any():
            raise ValueError(
                f"alpha={alpha} keeps no tetrahedron; the smallest circumradius in this cloud is "
                f"{radius.min():.6g}, so alpha must exceed that (try a few times the point spacing)"
            )

        # Face i of a simplex is opposite vertex i and is shared with neighbors[:, i];
        # it bounds the solid when that neighbour is missing or not kept.
        nb = tri.neighbors
        nb_kept = np.where(nb >= 0, kept[np.maximum(nb, 0)], False)
        is_face = kept[:, None] & ~nb_kept
        s_idx, opp = np.nonzero(is_face)
        others = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
        faces = simp[s_idx[:, None], others[opp]]
        apex = pts[simp[s_idx, opp]]
        fa, fb, fc = pts[faces[:, 0]], pts[faces[:, 1]], pts[faces[:, 2]]
        normal = np.cross(fb - fa, fc - fa)
        inward = np.einsum("ij,ij->i", normal, apex - fa) > 0
        faces[inward] = faces[inward][:, [0, 2, 1]]

        self.points = pts
        self.alpha = alpha
        self.delaunay = tri
        self.circumradii = radius
        self.kept = kept
        self.tetrahedra = simp[kept]
        self.boundary_triangles = faces
        self.volume = float(tet_vol[kept].sum())
        used = np.zeros(len(pts), bool)
        used[self.tetrahedra.ravel()] = True
        self.bounds = np.array([pts[used].min(axis=0), pts[used].max(axis=0)])
        # find_simplex needs the barycentric transforms; building them here
        # keeps the first contains() call as fast as later ones and stops
        # worker threads racing to fill the same cache.  scipy caches them in
        # the private ``_transform``; if a future scipy drops that slot, its
        # own (slower, equivalent) computation is used instead.
        if getattr(tri, "_transform", False) is None:
            tri._transform = transform
        _ = tri.transform
        self._cells = max(8, int(round(len(simp) ** (1.0 / 3.0))))

    def _inside(self, pts: np.ndarray) -> np.ndarray:
        out = np.zeros(pts.shape[0], bool)
        lo, hi = self.bounds
        cand = np.flatnonzero(np.all((pts >= lo) & (pts <= hi), axis=1))
        if cand.size == 0:
            return out
        order = cand[_cell_order(pts[cand], lo, hi, self._cells)]
        sorted_pts = np.ascontiguousarray(pts[order])
        n_workers = _n_workers() if len(order) >= 50_000 else 1
        if n_workers == 1:
            simplex = self.delaunay.find_simplex(sorted_pts)
        else:
            # find_simplex releases the GIL, so threads over contiguous spatial
            # blocks scale with the cores.
            parts = np.array_split(sorted_pts, n_workers)
            with ThreadPoolExecutor(n_workers) as pool:
                simplex = np.concatenate(list(pool.map(self.delaunay.find_simplex, parts)))
        out[order] = (simplex >= 0) & self.kept[np.maximum(simplex, 0)]
        return out

    def __repr__(self) -> str:
        return (
            f"AlphaShape(alpha={self.alpha:g}, points={len(self.points)}, "
            f"tetrahedra={len(self.tetrahedra)}/{len(self.kept)}, volume={self.volume:.6g})"
        )


class ConvexHullVolume(_TriangulatedVolume):
    """Convex hull of a 3-D point cloud, with the same interface as :class:`AlphaShape`.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Point cloud, N >= 4, finite, not all in one plane.

    Attributes
    ----------
    points : ndarray, shape (N, 3)
        The cloud (a float copy).
    hull : scipy.spatial.ConvexHull
        The Qhull result.
    boundary_triangles : ndarray of int, shape (F, 3)
        Hull facets, ordered so ``(b - a) x (c - a)`` points outwards.
    volume : float
        Hull volume (cloud unit cubed).
    bounds : ndarray, shape (2, 3)
        ``[min, max]`` corner of the axis-aligned box around the hull.
    """

    def __init__(self, points):
        pts = _as_cloud(points, min_points=4)
        try:
            hull = ConvexHull(pts)
        except QhullError as exc:
            extent = np.ptp(pts, axis=0)
            raise ValueError(
                "points do not span a volume (all in one plane or on one line?); "
                f"extent per axis of {extent.tolist()}. Qhull said: {str(exc).splitlines()[0]}"
            ) from None
        faces = hull.simplices.copy()
        fa, fb, fc = pts[faces[:, 0]], pts[faces[:, 1]], pts[faces[:, 2]]
        normal = np.cross(fb - fa, fc - fa)
        inward = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0
        faces[inward] = faces[inward][:, [0, 2, 1]]

        self.points = pts
        self.hull = hull
        self.boundary_triangles = faces
        self.volume = float(hull.volume)
        used = pts[hull.vertices]
        self.bounds = np.array([used.min(axis=0), used.max(axis=0)])
        # The vertex mean is strictly inside a hull that spans a volume.
        self._centre = used.mean(axis=0)
        # Rounding can make this a hair negative for a very flat hull; a ball of
        # radius 0 then screens nothing, which is still exact.
        self._r_in = max(0.0, float(-(hull.equations[:, :3] @ self._centre + hull.equations[:, 3]).max()))
        self._r_out = float(np.linalg.norm(used - self._centre, axis=1).max())
        self._polytopes = None

    #: Above this many points between the two balls, :meth:`_inside` screens them with two polytopes first.
    SCREEN_ABOVE = 2000

    def _screens(self):
        """Two exact screens, built on first use: a subset of the hull's facets, one nearest each of 256
        directions (a point outside one of them is outside the hull), and the hull of the vertices extreme in
        those directions, which lies inside the hull (a point inside it by more than rounding is inside)."""
        if self._polytopes is None:
            eq = self.hull.equations
            k = np.arange(256) + 0.5
            polar, azim = np.arccos(1 - 2 * k / 256), np.pi * (1 + 5 ** 0.5) * k
            dirs = np.stack([np.cos(azim) * np.sin(polar), np.sin(azim) * np.sin(polar), np.cos(polar)], axis=1)
            outer = eq[np.unique(np.argmax(eq[:, :3] @ dirs.T, axis=0))]
            used = self.points[self.hull.vertices]
            try:
                inner = ConvexHull(used[np.unique(np.argmax(used @ dirs.T, axis=0))]).equations
            except QhullError:  # the extreme vertices are flat: no inner screen, which is still exact
                inner = np.zeros((0, 4))
            self._polytopes = (outer, inner)
        return self._polytopes

    @staticmethod
    def _max_offset(pts, eq):
        """``max_f (n_f . x + b_f)`` per point, in chunks that bound the (m, F) product to about 32 MB."""
        out = np.empty(len(pts))
        chunk = max(1, 4_000_000 // max(len(eq), 1))
        for s in range(0, len(pts), chunk):
            out[s:s + chunk] = (pts[s:s + chunk] @ eq[:, :3].T + eq[:, 3]).max(axis=1)
        return out

    def _inside(self, pts: np.ndarray) -> np.ndarray:
        # Qhull's equations have unit outward normals, so "n.x + b <= 0 for every
        # facet" is exactly "inside".  Testing 10^6 points against thousands of
        # facets is slow, so exact screens settle most points first: the ball
        # about the vertex mean that touches the nearest facet plane lies
        # inside, the ball through the farthest vertex encloses the hull, and
        # between them (for many points) the two polytopes of _screens.
        eq = self.hull.equations
        r2 = np.einsum("ij,ij->i", pts - self._centre, pts - self._centre)
        out = r2 <= self._r_in ** 2
        shell = np.flatnonzero((r2 > self._r_in ** 2) & (r2 <= self._r_out ** 2))
        if shell.size > self.SCREEN_ABOVE:
            outer, inner = self._screens()
            # Outside one facet of the hull is outside it: the same arithmetic as the full test below.
            shell = shell[self._max_offset(pts[shell], outer) <= 0]
            if len(inner):
                # The inner polytope's facets are not the hull's: inside by more than rounding (a billionth
                # of the hull's size) is inside the hull; the rest goes to the full test.
                sure = self._max_offset(pts[shell], inner) <= -1e-9 * self._r_out
                out[shell[sure]] = True
                shell = shell[~sure]
        out[shell] = self._max_offset(pts[shell], eq) <= 0
        return out

    def __repr__(self) -> str:
        return f"ConvexHullVolume(points={len(self.points)}, facets={len(self.boundary_triangles)}, volume={self.volume:.6g})"


# ---------------------------------------------------------------------------
# Path check
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class PathCheck:
    """Outcome of :func:`check_path`.

    Attributes
    ----------
    ok : bool
        True when every sample is inside the volume with at least ``margin``
        of clearance and (if checked) at least the singularity threshold away
        from a singularity.
    reason : str or None
        ``"outside"`` (the sample is outside the volume), ``"margin"``
        (inside, but closer than ``margin`` to the boundary) or
        ``"singularity"``; None when ``ok``.  When a sample violates both, the
        volume reason is reported.
    index : int or None
        Index of the first offending sample.
    time : float or None
        ``t[index]``, the time of the first offending sample.
    crossing_time : float or None
        Linear interpolation, between the previous sample and the offending
        one, of when the checked quantity reached its limit; equals ``time``
        when the very first sample offends.
    point : ndarray, shape (3,), or None
        ``X[index]``.
    distance : float or None
        Signed distance of ``point`` to the boundary (negative outside).
    excess : float or None
        By how much the limit is broken at ``point``: ``margin - distance``
        for a volume reason (the distance outside when ``margin = 0``),
        ``threshold - s`` for a singularity.  Always > 0 when not ``ok``.
    singularity_distance : float or None
        The singularity measure at ``point``, if one was given.
    margin : float
        The clearance that was required.
    singularity_threshold : float or None
        The singularity threshold that was required.
    min_distance : float
        Smallest signed boundary distance over the whole path (exact when it
        is below ``margin``; otherwise see
        :meth:`AlphaShape.distance_to_boundary` for its accuracy).
    min_distance_time : float
        Time at which ``min_distance`` occurs.
    """

    ok: bool
    reason: str | None
    index: int | None
    time: float | None
    crossing_time: float | None
    point: np.ndarray | None
    distance: float | None
    excess: float | None
    singularity_distance: float | None
    margin: float
    singularity_threshold: float | None
    min_distance: float
    min_distance_time: float

    def message(self) -> str:
        """One-paragraph description of the outcome."""
        if self.ok:
            return (
                f"path stays in the working volume; smallest clearance {self.min_distance:.6g} "
                f"at t={self.min_distance_time:.6g} (required {self.margin:.6g})"
            )
        point = "(" + ", ".join(f"{c:.6g}" for c in self.point) + ")"
        where = f"at t={self.time:.6g} (sample {self.index}, crossing near t={self.crossing_time:.6g}), point {point}"
        if self.reason == "outside":
            return (
                f"path leaves the working volume {where}: it is {-self.distance:.6g} outside the boundary; "
                f"allowed: inside with clearance >= {self.margin:.6g}"
            )
        if self.reason == "margin":
            return (
                f"path comes too close to the working-volume boundary {where}: clearance {self.distance:.6g}, "
                f"short by {self.excess:.6g}; allowed: clearance >= {self.margin:.6g}"
            )
        return (
            f"path comes too close to a singularity {where}: singularity distance {self.singularity_distance:.6g}, "
            f"short by {self.excess:.6g}; allowed: >= {self.singularity_threshold:.6g}"
        )

    def raise_if_bad(self) -> None:
        """Raise :class:`WorkspaceError` with :meth:`message` unless ``ok``."""
        if not self.ok:
            raise WorkspaceError(self.message())


def check_path(
    t,
    X,
    shape,
    margin: float = 0.0,
    singularity: tuple[Callable[[np.ndarray], np.ndarray], float] | None = None,
) -> PathCheck:
    """Check a sampled Cartesian path against a working volume and, optionally, singularities.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, strictly increasing (s).
    X : array_like, shape (N, 3)
        Path points at those times, same unit as the volume's cloud.
    shape : AlphaShape or ConvexHullVolume
        The working volume.
    margin : float, optional
        Required clearance from the boundary, >= 0.  ``0`` (default) only
        requires the path to stay inside.
    singularity : (callable, float), optional
        ``(func, threshold)``: ``func(X)`` takes the (N, 3) points and returns
        a nonnegative "distance to singularity" per point, shape (N,) (for a
        parallel robot, e.g. the smallest singular value of a Jacobian at the
        inverse-kinematics solution); samples with ``func(X) < threshold``
        offend.

    Returns
    -------
    PathCheck
        The first offending sample (if any) and by how much it offends; call
        ``.raise_if_bad()`` to turn a failure into :class:`WorkspaceError`.

    Notes
    -----
    Only the samples are checked: a path that leaves and re-enters the volume
    between two samples is not seen, so sample at least as finely as the
    smallest feature of the volume that matters.  The offending sample is the
    first one at or after the true crossing, so ``time`` is late by at most
    one sampling step; ``crossing_time`` interpolates the clearance linearly
    and is usually much closer.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"t must be a non-empty 1-D array of times; got shape {t.shape}")
    if not np.isfinite(t).all():
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ValueError(f"t must be finite; t[{i}] = {t[i]}")
    steps = np.diff(t)
    if (steps <= 0).any():
        i = int(np.flatnonzero(steps <= 0)[0])
        raise ValueError(f"t must be strictly increasing; t[{i}] = {t[i]} then t[{i + 1}] = {t[i + 1]}")
    X = _as_cloud(X, name="X")
    if X.shape[0] != t.size:
        raise ValueError(f"X must have one row per time; got {X.shape[0]} rows for {t.size} times")
    margin = _finite_scalar(margin, "margin")
    if margin < 0:
        raise ValueError(f"margin is a required clearance and must be >= 0; got {margin}")

    # Exact below the margin, so the pass/fail decision never rests on the
    # search's overestimate deep inside the volume.
    dist = np.asarray(shape.distance_to_boundary(X, exact_within=margin), dtype=float)
    vol_gap = margin - dist  # > 0 where the volume limit is broken
    # The exact inside test decides "outside" even when margin = 0 and the
    # distance rounds to 0 on the boundary itself.
    vol_bad = (dist < 0) | (vol_gap > 0)

    sing = None
    threshold = None
    sing_gap = np.full(t.size, -np.inf)
    if singularity is not None:
        try:
            func, threshold = singularity
        except (TypeError, ValueError):
            raise ValueError(
                f"singularity must be a pair (func, threshold); got {singularity!r}"
            ) from None
        if not callable(func):
            raise ValueError(f"singularity[0] must be callable func(X) -> (N,); got {func!r}")
        threshold = _finite_scalar(threshold, "singularity threshold")
        if threshold < 0:
            raise ValueError(f"singularity threshold must be >= 0; got {threshold}")
        sing = np.asarray(func(X), dtype=float)
        if sing.shape != (t.size,):
            raise ValueError(f"singularity func must return shape ({t.size},); got {sing.shape}")
        bad = ~np.isfinite(sing) | (sing < 0)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"singularity func must return finite values >= 0; got {sing[i]} at sample {i} (t={t[i]})"
            )
        sing_gap = threshold - sing

    offending = vol_bad | (sing_gap > 0)
    imin = int(np.argmin(dist))
    common = dict(
        margin=margin,
        singularity_threshold=threshold,
        min_distance=float(dist[imin]),
        min_distance_time=float(t[imin]),
    )
    if not offending.any():
        return PathCheck(
            ok=True, reason=None, index=None, time=None, crossing_time=None, point=None,
            distance=None, excess=None, singularity_distance=None, **common,
        )

    i = int(np.flatnonzero(offending)[0])
    if vol_bad[i]:
        reason = "outside" if dist[i] < 0 else "margin"
        gap = vol_gap
    else:
        reason = "singularity"
        gap = sing_gap
    crossing = float(t[i])
    if i > 0 and gap[i] > gap[i - 1]:
        # gap[i-1] <= 0 < gap[i]: solve the linear interpolant for gap = 0.
        frac = -gap[i - 1] / (gap[i] - gap[i - 1])
        crossing = float(t[i - 1] + frac * (t[i] - t[i - 1]))
    return PathCheck(
        ok=False,
        reason=reason,
        index=i,
        time=float(t[i]),
        crossing_time=crossing,
        point=X[i].copy(),
        distance=float(dist[i]),
        excess=float(gap[i]),
        singularity_distance=None if sing is None else float(sing[i]),
        **common,
    )


# ---------------------------------------------------------------------------
# Plot
# ---------------------------------------------------------------------------

def plot_volume(
    shape,
    paths: dict[str, np.ndarray] | None,
    filename,
    views: tuple[tuple[float, float], ...] = ((25.0, -60.0), (0.0, -90.0), (90.0, -90.0)),
    title: str | None = None,
    units: str | None = None,
) -> None:
    """Write a PNG of the volume's boundary surface with paths drawn through it.

    Parameters
    ----------
    shape : AlphaShape or ConvexHullVolume
        The volume whose ``boundary_triangles`` are drawn.
    paths : dict of str to array_like, shape (N, 3)
        Named paths drawn as lines; the name goes in the legend.  May be
        empty or None.
    filename : str or os.PathLike
        Output PNG file.
    views : sequence of (elevation, azimuth) in degrees, optional
        One panel per view; default is an oblique view, a front view (x-z)
        and a top view (x-y).
    title : str, optional
        Figure title; defaults to the shape's repr.
    units : str, optional
        Unit of the coordinates, written on the axes (``"m"``).
    """
    paths = {} if paths is None else dict(paths)
    checked = {name: _as_cloud(p, name=f"paths[{name!r}]") for name, p in paths.items()}
    views = [tuple(map(float, v)) for v in views]
    if not views or any(len(v) != 2 for v in views):
        raise ValueError(f"views must be a non-empty sequence of (elevation, azimuth) pairs; got {views!r}")

    # Imported here so that the runtime never pays for matplotlib unless it plots;
    # Figure + FigureCanvasAgg renders off-screen without touching pyplot's global backend.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  registers the "3d" projection
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tri = shape.points[shape.boundary_triangles]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    shade = 0.35 + 0.65 * np.clip(normal @ light, 0.0, 1.0)
    base = np.array([0.55, 0.65, 0.85])
    colors = np.column_stack([shade[:, None] * base, np.full(len(tri), 0.35)])

    lo, hi = shape.bounds
    for p in checked.values():
        lo, hi = np.minimum(lo, p.min(axis=0)), np.maximum(hi, p.max(axis=0))
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-12)

    fig = Figure(figsize=(5.0 * len(views), 5.0), dpi=110)
    FigureCanvasAgg(fig)
    for j, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, len(views), j + 1, projection="3d")
        ax.add_collection3d(Poly3DCollection(tri, facecolors=colors, edgecolors="none"))
        for name, p in checked.items():
            (line,) = ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=2.0, label=name)
            ax.scatter(*p[0], color=line.get_color(), s=15)  # start of the path
        # Equal axis ranges so the volume is not distorted between panels.
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.locator_params(nbins=4)  # panels are narrow; the default tick count runs labels together
        ax.view_init(elev=elev, azim=azim)
        look = np.array([
            np.cos(np.radians(elev)) * np.cos(np.radians(azim)),
            np.cos(np.radians(elev)) * np.sin(np.radians(azim)),
            np.sin(np.radians(elev)),
        ])
        depth_axis = int(np.argmax(np.abs(look)))
        if abs(look[depth_axis]) > 0.99:
            # Looking straight along an axis: project orthographically and drop
            # that axis's ticks, which would otherwise pile up in one spot.
            ax.set_proj_type("ortho")
            (ax.xaxis, ax.yaxis, ax.zaxis)[depth_axis].set_ticks([])
        for i, (axis, label) in enumerate(zip((ax.xaxis, ax.yaxis, ax.zaxis), "xyz")):
            axis.set_label_text("" if (i == depth_axis and abs(look[i]) > 0.99) else
                                (f"{label} [{units}]" if units else label))
        ax.set_title(f"elev {elev:g}°, azim {azim:g}°", fontsize=9)
        if checked and j == 0:
            ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(title if title is not None else repr(shape), fontsize=10)
    # Compression level 1 (as dynagen.plots.save): a third of the default's encoding time, slightly larger files.
    fig.savefig(os.fspath(filename), format="png", pil_kwargs={"compress_level": 1})
