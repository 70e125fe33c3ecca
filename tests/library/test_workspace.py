"""Tests for dynagen.workspace: alpha-shape and convex-hull volumes, distances, path checks, plots.

Every quantity is checked against a route that does not share code with the
module: analytic volumes and distances of a ball and of an L-shaped prism,
brute-force barycentric containment, a brute-force point-to-triangle distance
written differently from the module's, and the divergence theorem for volume.
"""

import subprocess
import sys

import numpy as np
import pytest

from dynagen.workspace import (
    AlphaShape,
    ConvexHullVolume,
    PathCheck,
    WorkspaceError,
    check_path,
    plot_volume,
)

R = 1.0  # ball radius used throughout


# ---------------------------------------------------------------------------
# Clouds and independent reference routines
# ---------------------------------------------------------------------------

def fibonacci_sphere(m, radius):
    """Nearly uniform, deterministic points on a sphere (golden-angle spiral)."""
    i = np.arange(m) + 0.5
    z = 1.0 - 2.0 * i / m
    phi = np.pi * (1.0 + 5.0 ** 0.5) * i
    r = np.sqrt(1.0 - z * z)
    return radius * np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def uniform_ball(rng, n, radius):
    x = rng.normal(size=(n, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return radius * x * rng.random(n)[:, None] ** (1.0 / 3.0)


def l_prism_cloud(rng, n_interior, surface_density):
    """Points in and on the L-shaped prism [0,2]x[0,2]x[0,1] minus the notch [1,2]x[1,2]x[0,1] (volume 3)."""
    box = rng.uniform([0, 0, 0], [2, 2, 1], size=(2 * n_interior, 3))
    box = box[~((box[:, 0] > 1) & (box[:, 1] > 1))][:n_interior]
    rects = [  # (origin, u, v): the ten rectangles that tile the boundary
        ((0, 0, 0), (2, 0, 0), (0, 1, 0)), ((0, 1, 0), (1, 0, 0), (0, 1, 0)),
        ((0, 0, 1), (2, 0, 0), (0, 1, 0)), ((0, 1, 1), (1, 0, 0), (0, 1, 0)),
        ((0, 0, 0), (0, 2, 0), (0, 0, 1)), ((0, 0, 0), (2, 0, 0), (0, 0, 1)),
        ((2, 0, 0), (0, 1, 0), (0, 0, 1)), ((0, 2, 0), (1, 0, 0), (0, 0, 1)),
        ((1, 1, 0), (0, 1, 0), (0, 0, 1)), ((1, 1, 0), (1, 0, 0), (0, 0, 1)),
    ]
    parts = [box]
    for o, u, v in rects:
        o, u, v = (np.array(a, float) for a in (o, u, v))
        m = int(surface_density * np.linalg.norm(np.cross(u, v)))
        st = rng.random((m, 2))
        parts.append(o + st[:, :1] * u + st[:, 1:] * v)
    return np.vstack(parts)


def brute_distance(points, triangles):
    """Distance from each point to the nearest triangle, by plane projection plus the three edges.

    Deliberately not the module's Voronoi-region algorithm: project onto the
    plane and accept the foot if its barycentric coordinates are all >= 0,
    otherwise take the nearest of the three clamped edge projections.
    """
    p = points[:, None, :]
    a, b, c = (triangles[None, :, i, :] for i in range(3))
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    h = np.einsum("...i,...i->...", p - a, n)
    foot = p - h[..., None] * n

    def bary_ok(q):
        ok = np.ones(q.shape[:-1], bool)
        for x, y, z in ((a, b, c), (b, c, a), (c, a, b)):
            side = np.einsum("...i,...i->...", np.cross(y - x, q - x), n)
            ok &= side >= 0
        return ok

    def seg(x, y):
        d = y - x
        t = np.clip(np.einsum("...i,...i->...", p - x, d) / np.einsum("...i,...i->...", d, d), 0, 1)
        return np.linalg.norm(p - (x + t[..., None] * d), axis=-1)

    edge = np.minimum(np.minimum(seg(a, b), seg(b, c)), seg(c, a))
    return np.where(bary_ok(foot), np.abs(h), edge).min(axis=1)


def inside_any_tetra(points, verts):
    """Brute force: is each point in some tetrahedron (barycentric coordinates all >= 0)?"""
    T = np.transpose(verts[:, 1:] - verts[:, :1], (0, 2, 1))  # (K, 3, 3), columns are edges
    Tinv = np.linalg.inv(T)
    lam = np.einsum("kij,mkj->mki", Tinv, points[:, None, :] - verts[None, :, 0, :])
    lam0 = 1.0 - lam.sum(axis=2)
    return ((lam >= 0).all(axis=2) & (lam0 >= 0)).any(axis=1)


# ---------------------------------------------------------------------------
# Fixtures (module scope: each shape is built once)
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ball_shape():
    """Solid ball: 2000 spiral points on the sphere plus 8000 uniform inside; spacing h ~ 0.08 R."""
    rng = np.random.default_rng(20240601)
    cloud = np.vstack([fibonacci_sphere(2000, R), uniform_ball(rng, 8000, R)])
    return AlphaShape(cloud, alpha=0.3 * R)


@pytest.fixture(scope="module")
def ball_inner_radius(ball_shape):
    """Distance from the centre to the alpha-shape boundary, by brute force over all triangles."""
    tri = ball_shape.points[ball_shape.boundary_triangles]
    return float(brute_distance(np.zeros((1, 3)), tri)[0])


@pytest.fixture(scope="module")
def l_cloud():
    return l_prism_cloud(np.random.default_rng(7), 6000, 400)


# ---------------------------------------------------------------------------
# Ball: volume, containment, closed boundary
# ---------------------------------------------------------------------------

def test_ball_volume_sandwiched_by_sampling_bounds(ball_shape, ball_inner_radius):
    # Upper bound, exact: the kept tetrahedra have their vertices in the ball
    # through the farthest (jittered) point, and a ball is convex.
    # Lower bound, exact: the ball of radius r_in (centre-to-boundary distance)
    # is connected, contains the centre and meets no boundary, so it lies inside.
    v_ball = 4.0 / 3.0 * np.pi * R**3
    r_max = np.linalg.norm(ball_shape.points, axis=1).max()
    assert r_max - R < 1e-6  # the jitter is 1e-7 of the extent per coordinate
    v_in = 4.0 / 3.0 * np.pi * ball_inner_radius**3
    assert v_in <= ball_shape.volume <= 4.0 / 3.0 * np.pi * r_max**3
    # Nominal closeness: sampling shrinks the solid by the sag of its boundary
    # triangles below the sphere, ~h^2/(8R) ~ 1e-3 R for h ~ 0.08 R, i.e. a
    # relative volume deficit of ~3 sag/R ~ 0.3 %; exposed interior points add
    # a little more.  1 % leaves room for both without hiding a real dent.
    assert ball_shape.volume == pytest.approx(v_ball, rel=0.01)
    assert ball_inner_radius > 0.98 * R


def test_ball_contains_inside_and_outside(ball_shape):
    rng = np.random.default_rng(1)
    dirs = rng.normal(size=(500, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    assert ball_shape.contains(0.5 * R * dirs).all()
    assert not ball_shape.contains(1.2 * R * dirs).any()
    assert ball_shape.contains(np.zeros(3)).shape == ()
    assert ball_shape.contains(np.zeros((0, 3))).shape == (0,)
    assert ball_shape.distance_to_boundary(np.zeros((0, 3))).shape == (0,)
    assert ball_shape.contains(0.5 * R * dirs.reshape(50, 10, 3)).shape == (50, 10)


def test_ball_boundary_is_closed_and_outward(ball_shape):
    tri = ball_shape.boundary_triangles
    directed = tri[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    assert (counts == 2).all(), f"edges on {sorted(set(counts.tolist()))} triangles; a closed surface has 2"
    # Consistent orientation: each directed edge once, its reverse once.
    _, dcounts = np.unique(directed, axis=0, return_counts=True)
    assert (dcounts == 1).all()
    # Divergence theorem: sum of signed volumes of (origin, a, b, c) over outward
    # triangles equals the volume computed from the kept tetrahedra.
    v = ball_shape.points[tri]
    v_div = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0
    assert v_div == pytest.approx(ball_shape.volume, rel=1e-10)
    assert ball_shape.bounds.shape == (2, 3)
    assert np.all(np.abs(ball_shape.bounds) <= R + 1e-6)


def test_alpha_inf_gives_convex_hull(ball_shape):
    full = AlphaShape(ball_shape.points, alpha=np.inf, jitter=0.0)
    hull = ConvexHullVolume(ball_shape.points)
    assert full.volume == pytest.approx(hull.volume, rel=1e-12)
    # The default jitter moves the volume by about its relative size only.
    assert AlphaShape(ball_shape.points, alpha=np.inf).volume == pytest.approx(hull.volume, rel=1e-6)
    assert hull.volume >= ball_shape.volume


# ---------------------------------------------------------------------------
# Non-convex solid: alpha-shape follows the notch, hull does not
# ---------------------------------------------------------------------------

def test_l_prism_alpha_shape_follows_notch_where_hull_fills_it(l_cloud):
    alpha = 0.25
    shape = AlphaShape(l_cloud, alpha=alpha)
    hull = ConvexHullVolume(l_cloud)
    v_true, v_true_hull = 3.0, 3.5  # the L, and its convex hull (square minus a corner triangle)
    # The hull can only lose volume to sampling, and loses little.
    assert v_true_hull - 0.05 < hull.volume <= v_true_hull + 1e-12
    # Along the concave edge an alpha-ball cannot reach in closer than where it
    # touches both faces, at alpha from the edge; the Delaunay tetrahedra under
    # it are kept, filling a chamfer of alpha^2 / 2 per unit length (0.031
    # here).  The convex edges lose thin slivers between face samples.  So
    # expect 3 + alpha^2/2, to within 1 % for those slivers; the hull is 16 %
    # too big.
    assert shape.volume == pytest.approx(v_true + alpha**2 / 2, abs=0.01 * v_true)
    assert hull.volume - v_true > 0.4

    in_l = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [0.5, 1.5, 0.5], [1.9, 0.1, 0.9]])
    in_notch = np.array([[1.5, 1.5, 0.5], [1.2, 1.2, 0.5], [1.3, 1.4, 0.2]])
    assert shape.contains(in_l).all()
    assert not shape.contains(in_notch).any()
    assert hull.contains(np.array([[1.2, 1.2, 0.5], [1.3, 1.4, 0.2]])).all()
    assert not hull.contains(np.array([[1.8, 1.8, 0.5], [0.5, 0.5, 1.2]])).any()


# ---------------------------------------------------------------------------
# contains(): brute force, tolerance semantics, hull
# ---------------------------------------------------------------------------

def test_contains_matches_brute_force_barycentric_search():
    rng = np.random.default_rng(3)
    cloud = rng.uniform(-1, 1, size=(200, 3))
    shape = AlphaShape(cloud, alpha=0.45)
    assert 0 < shape.kept.sum() < len(shape.kept)  # a real subset, not all or nothing
    queries = rng.uniform(-1.1, 1.1, size=(3000, 3))
    expected = inside_any_tetra(queries, shape.points[shape.tetrahedra])
    np.testing.assert_array_equal(shape.contains(queries), expected)
    # Volume, independently: the kept tetrahedra's volumes through determinants.
    verts = shape.points[shape.tetrahedra]
    vol = np.abs(np.linalg.det(verts[:, 1:] - verts[:, :1])).sum() / 6.0
    assert shape.volume == pytest.approx(vol, rel=1e-12)
    # Circumradii, independently: the centre c solves 2 (v_i - v_0) . c = |v_i|^2 - |v_0|^2.
    allv = shape.points[shape.delaunay.simplices]
    A = 2.0 * (allv[:, 1:] - allv[:, :1])
    rhs = (allv[:, 1:] ** 2).sum(-1) - (allv[:, :1] ** 2).sum(-1)
    centre = np.linalg.solve(A, rhs[..., None])[..., 0]
    np.testing.assert_allclose(shape.circumradii, np.linalg.norm(allv[:, 0] - centre, axis=1), rtol=1e-7)
    np.testing.assert_array_equal(shape.kept, shape.circumradii < 0.45)


def test_contains_large_query_uses_threads_and_agrees(ball_shape):
    # Above the threading threshold; the answer must not depend on the split.
    rng = np.random.default_rng(4)
    q = rng.uniform(-1.1, 1.1, size=(60_000, 3))
    expected = ball_shape.kept[ball_shape.delaunay.find_simplex(q)] & (ball_shape.delaunay.find_simplex(q) >= 0)
    np.testing.assert_array_equal(ball_shape.contains(q), expected)


def test_contains_tolerance_is_a_distance(ball_shape, ball_inner_radius):
    rng = np.random.default_rng(5)
    dirs = rng.normal(size=(200, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    # The boundary lies between r_in and R, so a point at R + 0.04 is within
    # 0.05 of it but more than 0.01 away, and so on.
    outside = (R + 0.04) * dirs
    assert ball_shape.contains(outside, tol=0.05).all()
    assert not ball_shape.contains(outside, tol=0.01).any()
    inside = (ball_inner_radius - 0.04) * dirs
    assert ball_shape.contains(inside).all()
    assert ball_shape.contains(inside, tol=-0.03).all()
    assert not ball_shape.contains(inside, tol=-0.05 - (R - ball_inner_radius)).any()
    with pytest.raises(ValueError, match="tol must be finite; got nan"):
        ball_shape.contains(inside, tol=np.nan)


def test_convex_hull_contains_agrees_with_equations_for_every_facet():
    rng = np.random.default_rng(6)
    cloud = uniform_ball(rng, 3000, R)
    hull = ConvexHullVolume(cloud)
    q = rng.uniform(-1.1, 1.1, size=(20_000, 3))
    eq = hull.hull.equations
    expected = (q @ eq[:, :3].T + eq[:, 3] <= 0).all(axis=1)
    np.testing.assert_array_equal(hull.contains(q), expected)


# ---------------------------------------------------------------------------
# distance_to_boundary()
# ---------------------------------------------------------------------------

def test_distance_matches_brute_force_and_sphere(ball_shape, ball_inner_radius):
    rng = np.random.default_rng(8)
    dirs = rng.normal(size=(400, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    r = np.concatenate([rng.uniform(0, 1.5 * R, 300), rng.uniform(0.9 * R, 1.1 * R, 60), np.full(40, 10 * R)])
    p = r[:, None] * dirs
    d = ball_shape.distance_to_boundary(p)
    exact = brute_distance(p, ball_shape.points[ball_shape.boundary_triangles])
    eps = ball_shape.distance_tolerance

    # Never an underestimate, and never more than the documented bound over.
    assert np.all(np.abs(d) >= exact - 1e-12)
    assert np.all(np.abs(d) <= exact + eps + 1e-12)
    # Within a few triangle sizes of the surface the search certifies the answer.
    near = np.abs(r - R) < 0.1 * R
    np.testing.assert_allclose(np.abs(d[near]), exact[near], rtol=0, atol=1e-12)
    # Asking for exactness everywhere takes the exhaustive route for the rest.
    d_all = ball_shape.distance_to_boundary(p, exact_within=20 * R)
    np.testing.assert_allclose(np.abs(d_all), exact, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.sign(d_all), np.sign(d))
    with pytest.raises(ValueError, match="exact_within is a distance and must be >= 0; got -1.0"):
        ball_shape.distance_to_boundary(p, exact_within=-1.0)

    # Against the sphere: the boundary lies in the shell r_in <= |x| <= R, and
    # the ray through p crosses it, so for p inside r_in the distance is in
    # [r_in - r, R - r], and for p outside R it is in [r - R, r - r_in].
    deep = r < ball_inner_radius
    assert np.all(d[deep] >= ball_inner_radius - r[deep] - 1e-12)
    assert np.all(d[deep] <= R - r[deep] + eps)
    out = r > R
    assert np.all(-d[out] >= r[out] - R - 1e-12)
    assert np.all(-d[out] <= r[out] - ball_inner_radius + eps)
    # Far points (nowhere near any vertex) included, and signed: negative outside.
    assert np.all(d[r == 10 * R] < -8.9 * R)


def test_distance_over_middle_of_large_facet():
    # A cube hull has 12 facets; a point over a facet centre is ~0.7 edge from
    # every vertex, where a nearest-vertex search would be badly wrong.
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    hull = ConvexHullVolume(corners)
    assert hull.volume == pytest.approx(1.0)
    p = np.array([[0.5, 0.5, 1.3], [0.5, 0.5, 0.9], [0.5, 0.2, -2.0], [0.5, 0.5, 0.5]])
    np.testing.assert_allclose(hull.distance_to_boundary(p), [-0.3, 0.1, -2.0, 0.5], atol=1e-12)


def test_hull_distance_matches_plane_distances_inside():
    # For a convex solid the distance from an inside point to the boundary is
    # exactly the smallest distance to a facet plane.
    rng = np.random.default_rng(9)
    hull = ConvexHullVolume(uniform_ball(rng, 2000, R))
    q = uniform_ball(rng, 2000, 0.95 * R)
    q = q[hull.contains(q)]
    eq = hull.hull.equations
    planes = -(q @ eq[:, :3].T + eq[:, 3]).max(axis=1)
    d = hull.distance_to_boundary(q)
    assert np.all(d >= planes - 1e-12)
    assert np.all(d <= planes + hull.distance_tolerance)


# ---------------------------------------------------------------------------
# check_path()
# ---------------------------------------------------------------------------

def exit_time_by_bisection(shape, direction, speed, t_in, t_out, iters=60):
    """When the ray x = speed * t * direction leaves the solid, by bisection on contains()."""
    for _ in range(iters):
        mid = 0.5 * (t_in + t_out)
        if shape.contains(speed * mid * direction):
            t_in = mid
        else:
            t_out = mid
    return 0.5 * (t_in + t_out)


def test_check_path_exit_time_straight_line(ball_shape, ball_inner_radius):
    speed, dt = 0.8, 0.01  # m/s, s
    t = np.arange(0.0, 2.0 + dt / 2, dt)
    u = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    X = speed * t[:, None] * u
    res = check_path(t, X, ball_shape)
    assert isinstance(res, PathCheck) and not res.ok and res.reason == "outside"
    t_exit = exit_time_by_bisection(ball_shape, u, speed, 0.0, 2.0)
    # The boundary crossing lies between r_in and R along the ray.
    assert ball_inner_radius / speed <= t_exit <= R / speed
    # The first offending sample is the first one after the crossing.
    assert t_exit <= res.time < t_exit + dt
    # Interpolating the clearance, which changes at <= speed per second, is far
    # better than one step; allow a tenth of it.
    assert abs(res.crossing_time - t_exit) < 0.1 * dt
    np.testing.assert_array_equal(res.point, X[res.index])
    # margin = 0, so the excess is the distance outside, less than one step's travel.
    assert res.excess == pytest.approx(-res.distance)
    assert 0 < res.excess <= speed * dt
    assert res.min_distance < 0 and res.min_distance_time == pytest.approx(t[-1])


def test_check_path_margin_and_message(ball_shape):
    speed, dt, margin = 1.0, 0.005, 0.1
    t = np.arange(0.0, 0.95, dt)  # stays inside: ends at 0.945 R
    u = np.array([0.0, 0.0, 1.0])
    X = speed * t[:, None] * u
    assert check_path(t, X, ball_shape).ok
    res = check_path(t, X, ball_shape, margin=margin)
    assert res.reason == "margin"
    assert 0 < res.distance < margin and res.excess == pytest.approx(margin - res.distance)
    # Clearance first drops below 0.1 where the boundary, at radius in [r_in, R], is 0.1 away.
    assert (0.98 * R - margin) / speed - dt <= res.time <= (R - margin) / speed + dt
    with pytest.raises(WorkspaceError) as info:
        res.raise_if_bad()
    assert isinstance(info.value, ValueError)
    msg = str(info.value)
    assert f"t={res.time:.6g}" in msg and f"{res.distance:.6g}" in msg
    assert f"clearance >= {margin:.6g}" in msg and f"point (0, 0, {res.point[2]:.6g})" in msg


def test_check_path_outside_message_names_distance_and_time(ball_shape):
    t = np.linspace(0.0, 1.0, 11)
    X = np.column_stack([1.5 * t, np.zeros_like(t), np.zeros_like(t)])
    res = check_path(t, X, ball_shape)
    with pytest.raises(WorkspaceError, match=r"leaves the working volume at t=0\.7 .* outside the boundary"):
        res.raise_if_bad()
    assert f"{-res.distance:.6g} outside" in res.message()


def test_check_path_singularity():
    shape = ConvexHullVolume(np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float))
    t = np.linspace(0.0, 1.0, 101)
    X = np.column_stack([t - 0.5, np.zeros_like(t), np.zeros_like(t)])

    def dist_to_plane(P):  # a "singular surface" at x = 0.2
        return np.abs(P[:, 0] - 0.2)

    # Threshold 0.055 is crossed at x = 0.145, t = 0.645, between samples 64 and 65.
    res = check_path(t, X, shape, singularity=(dist_to_plane, 0.055))
    assert res.reason == "singularity" and res.index == 65
    assert res.time == pytest.approx(0.65) and res.crossing_time == pytest.approx(0.645)
    assert res.singularity_distance == pytest.approx(0.05) and res.excess == pytest.approx(0.005)
    with pytest.raises(WorkspaceError, match=r"singularity distance 0\.05.*short by 0\.005.*allowed: >= 0\.055"):
        res.raise_if_bad()
    assert check_path(t, X, shape, singularity=(dist_to_plane, 0.0)).ok
    with pytest.raises(AttributeError):  # frozen: a result cannot be edited after the fact
        res.ok = True


def test_check_path_rejects_bad_input(ball_shape):
    t = np.linspace(0, 1, 5)
    X = np.zeros((5, 3))
    with pytest.raises(ValueError, match=r"strictly increasing; t\[2\] = 0.5 then t\[3\] = 0.5"):
        check_path(np.array([0, 0.25, 0.5, 0.5, 1.0]), X, ball_shape)
    with pytest.raises(ValueError, match="got 4 rows for 5 times"):
        check_path(t, X[:4], ball_shape)
    with pytest.raises(ValueError, match="margin .* must be >= 0; got -0.1"):
        check_path(t, X, ball_shape, margin=-0.1)
    with pytest.raises(ValueError, match=r"X must have shape \(N, 3\); got shape \(5, 2\)"):
        check_path(t, X[:, :2], ball_shape)
    with pytest.raises(ValueError, match="pair"):
        check_path(t, X, ball_shape, singularity=lambda P: np.ones(len(P)))
    with pytest.raises(ValueError, match=r"finite values >= 0; got -1.0 at sample 0"):
        check_path(t, X, ball_shape, singularity=(lambda P: -np.ones(len(P)), 0.1))
    with pytest.raises(ValueError, match=r"must return shape \(5,\); got \(4,\)"):
        check_path(t, X, ball_shape, singularity=(lambda P: np.ones(4), 0.1))


# ---------------------------------------------------------------------------
# Construction errors
# ---------------------------------------------------------------------------

def test_construction_errors_name_the_value():
    rng = np.random.default_rng(10)
    good = rng.uniform(size=(50, 3))
    with pytest.raises(ValueError, match="at least 4 points .* got 3"):
        AlphaShape(good[:3], alpha=1.0)
    with pytest.raises(ValueError, match=r"shape \(N, 3\); got shape \(50, 2\)"):
        AlphaShape(good[:, :2], alpha=1.0)
    bad = good.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"row 7 is \[.*nan.*\]"):
        AlphaShape(bad, alpha=1.0)
    for a in (0.0, -0.2, np.nan):
        with pytest.raises(ValueError, match=f"must be > 0 .*got {a}"):
            AlphaShape(good, alpha=a)
    with pytest.raises(ValueError, match="alpha=1e-06 keeps no tetrahedron; the smallest circumradius"):
        AlphaShape(good, alpha=1e-6)
    flat = np.column_stack([good[:, :2], np.zeros(50)])
    with pytest.raises(ValueError, match=r"do not span a volume: .* plane is 0, .*extent per axis of \[.*, 0\.0\]"):
        AlphaShape(flat, alpha=1.0)
    with pytest.raises(ValueError, match=r"do not span a volume .*extent per axis of \[.*, 0\.0\]"):
        AlphaShape(flat, alpha=1.0, jitter=0.0)  # Qhull's own check
    with pytest.raises(ValueError, match="jitter is a relative size and must be >= 0; got -1e-07"):
        AlphaShape(good, alpha=1.0, jitter=-1e-7)
    with pytest.raises(ValueError, match="do not span a volume"):
        ConvexHullVolume(flat)
    shape = AlphaShape(good, alpha=np.inf)
    with pytest.raises(ValueError, match=r"point 1 is \[inf, 0.0, 0.0\]"):
        shape.contains(np.array([[0, 0, 0], [np.inf, 0, 0]]))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\); got shape \(4,\)"):
        shape.distance_to_boundary(np.zeros(4))


# ---------------------------------------------------------------------------
# Plot and runtime weight
# ---------------------------------------------------------------------------

def test_plot_volume_writes_png(tmp_path, ball_shape):
    t = np.linspace(0, 1, 50)
    paths = {
        "exits": np.column_stack([1.3 * t, 0.2 * t, 0 * t]),
        "circle": 0.6 * np.column_stack([np.cos(6 * t), np.sin(6 * t), 0 * t]),
    }
    out = tmp_path / "volume.png"
    plot_volume(ball_shape, paths, out)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    with pytest.raises(ValueError, match=r"paths\['bad'\] must have shape \(N, 3\)"):
        plot_volume(ball_shape, {"bad": np.zeros((3, 2))}, tmp_path / "x.png")


def test_runtime_import_is_light():
    code = (
        "import sys, dynagen.workspace; "
        "print(sorted(m for m in ('sympy', 'jinja2', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_bulk_tetrahedron_geometry_matches_scipy_and_closed_forms():
    # The shape fills Delaunay's transform cache itself; it must hold what
    # scipy would have computed.  (Kept small: scipy's per-tetrahedron LAPACK
    # calls are what the bulk version exists to avoid.)
    from scipy.spatial import Delaunay

    from dynagen.workspace import _tetra_geometry

    cloud = np.random.default_rng(11).uniform(size=(14, 3))
    shape = AlphaShape(cloud, alpha=np.inf)
    theirs = Delaunay(shape.points).transform  # the cloud as triangulated, jitter included
    np.testing.assert_allclose(shape.delaunay.transform, theirs, rtol=1e-10, atol=1e-12)
    # The defining identity T^-1 (v_j - v_3) = e_j, and NaN for a flat tetrahedron.
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]], float)
    radius, volume, tr = _tetra_geometry(pts, np.array([[0, 1, 2, 3], [0, 1, 2, 4]]))
    T = (pts[[0, 1, 2]] - pts[3]).T
    np.testing.assert_allclose(tr[0, :3] @ T, np.eye(3), atol=1e-14)
    np.testing.assert_array_equal(tr[0, 3], pts[3])
    assert np.isnan(tr[1]).all()
    # The corner tetrahedron's circumsphere is centred at (1/2, 1/2, 1/2): radius sqrt(3)/2, volume 1/6.
    np.testing.assert_allclose([radius[0], volume[0]], [np.sqrt(3) / 2, 1 / 6], rtol=1e-14)
    assert radius[1] == np.inf and volume[1] == 0


@pytest.mark.parametrize("cloud", ["ball", "cube", "slab"])
def test_convex_hull_screens_change_no_answer(cloud, monkeypatch):
    """The polytope screens of ConvexHullVolume._inside against the full facet test, point by point: random
    points, the hull's own vertices and facet centroids, and points a hair (1e-12 of the size) either side of
    the boundary."""
    rng = np.random.default_rng(3)
    if cloud == "ball":
        pts = rng.normal(size=(3000, 3))
        pts /= np.linalg.norm(pts, axis=1, keepdims=True)
        pts *= rng.uniform(0.2, 1.0, (3000, 1)) ** (1 / 3)
    elif cloud == "cube":
        pts = rng.uniform(-1.0, 1.0, (3000, 3))
    else:
        pts = rng.uniform(-1.0, 1.0, (3000, 3)) * [1.0, 1.0, 1e-3]
    hull = ConvexHullVolume(pts)
    tri = hull.points[hull.boundary_triangles]
    on = np.concatenate([hull.points[hull.hull.vertices], tri.mean(axis=1)])
    c = hull._centre
    queries = np.concatenate([rng.uniform(pts.min(0) * 1.1, pts.max(0) * 1.1, (20000, 3)),
                              on, c + (on - c) * (1 + 1e-12), c + (on - c) * (1 - 1e-12)])
    screened = hull._inside(queries)
    assert hull._polytopes is not None  # the screens were used
    monkeypatch.setattr(ConvexHullVolume, "SCREEN_ABOVE", 10 ** 12)
    np.testing.assert_array_equal(screened, hull._inside(queries))
    assert 0 < screened.mean() < 1
