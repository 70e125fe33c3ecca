"""Tests of the structural analysis: dO, Q, generic rank, minors, singular sets.

Covers :mod:`dynagen.symbolic.observability`, :mod:`dynagen.symbolic.accessibility`
and :mod:`dynagen.symbolic.rank`, together on the same systems (a linear
system exercises both dO and Q against Kalman's test).

Each construction is checked against an independent route: Kalman's and the
observability matrix built with numpy for linear systems, hand-computed
brackets, plain Berkowitz determinants, numpy ranks and determinants at
random float points. Verdicts are held to the state dimension n, never to a
matrix's shape: textbook systems whose dO or brackets have fewer than n
lines, and a property test on random small linear systems against numpy's
Kalman ranks.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dynagen.symbolic.accessibility import accessibility_distribution, accessibility_matrix
from dynagen.symbolic.case_analysis import analyze_structure, case_tree
from dynagen.symbolic.lie import mixed_lie_derivative
from dynagen.symbolic.observability import observability_codistribution, observation_space
from dynagen.symbolic.rank import (
    full_rank_minors,
    generic_rank,
    matrix_degree_bound,
    pivot_determinant,
    pivot_reduce,
    rank_conditions,
    singular_set,
)

# ---------------------------------------------------------------------------
# fixtures
# ---------------------------------------------------------------------------


def _linear(A, B, C):
    n = A.shape[0]
    x = sp.symbols(f"x1:{n + 1}")
    X = sp.Matrix(x)
    f = sp.Matrix(A) * X
    g = [sp.Matrix(B[:, i]) for i in range(B.shape[1])]
    h = sp.Matrix(C) * X
    return x, f, g, h


def _kalman(A, B):
    n = A.shape[0]
    return np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n)])


def _observability_matrix(A, C):
    n = A.shape[0]
    return np.vstack([C @ np.linalg.matrix_power(A, k) for k in range(n)])


@pytest.fixture(scope="module")
def ball_plate():
    """Eq. 13 written out as a textbook fixture (test-only)."""
    x = sp.symbols("x1:9")
    x1, x2, x3, x4, x5, x6, x7, x8 = x
    E, g = sp.symbols("E g", positive=True)
    f = sp.Matrix(
        [
            x5,
            x6,
            x7,
            x8,
            E * (x7 * x8 * x2 + x7**2 * x1 - g * sp.sin(x3)),
            E * (x7 * x8 * x1 + x8**2 * x2 - g * sp.sin(x4)),
            0,
            0,
        ]
    )
    G = [sp.Matrix([0] * 6 + [1, 0]), sp.Matrix([0] * 7 + [1])]
    h = sp.Matrix([x1, x2])
    return x, f, G, h, (E, g)


def _float_eval(M, subs):
    return np.array(M.subs(subs).evalf(), dtype=float)


# ---------------------------------------------------------------------------
# linear systems: Q is Kalman's matrix, dO the observability matrix
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("case", ["controllable", "uncontrollable"])
def test_linear_system_matches_kalman(case):
    rng = np.random.default_rng(20240 if case == "controllable" else 20241)
    if case == "controllable":
        A = rng.integers(-3, 4, size=(4, 4))
        B = rng.integers(-2, 3, size=(4, 2))
        C = rng.integers(-2, 3, size=(1, 4))
    else:
        # a decoupled block neither driven by u nor seen by y
        A1, A2 = rng.integers(-3, 4, size=(2, 2)), rng.integers(-3, 4, size=(2, 2))
        A = np.block([[A1, np.zeros((2, 2), int)], [np.zeros((2, 2), int), A2]])
        B = np.vstack([rng.integers(-2, 3, size=(2, 2)), np.zeros((2, 2), int)])
        C = np.hstack([rng.integers(-2, 3, size=(1, 2)), np.zeros((1, 2), int)])
    n, m = B.shape
    x, f, g, h = _linear(A, B, C)

    Q = accessibility_matrix(f, g, x)
    assert Q.labels[: 2 * m] == ("g1", "g2", "ad_f g1", "ad_f g2")
    K = _kalman(A, B)
    for k in range(n):
        for i in range(m):
            # [f, g] = dg/dx f - df/dx g = -A g: ad_f^k b = (-A)^k b
            col = np.array(Q.matrix[:, k * m + i], dtype=np.int64).ravel()
            np.testing.assert_array_equal(col, (-1) ** k * K[:, k * m + i])

    dO = observability_codistribution(f, g, h, x, n - 1)
    # dO rows are the distinct nonzero rows of C A^k in order (k, output)
    expected, seen = [], set()
    for row in _observability_matrix(A, C):
        key = tuple(int(v) for v in row)
        if any(key) and key not in seen:
            seen.add(key)
            expected.append(key)
    assert [tuple(int(v) for v in dO.matrix.row(i)) for i in range(dO.matrix.rows)] == expected
    # L_g L_f^k h = C A^k b is constant: its gradient is a zero row
    assert "L_g1 h_1" in dO.zero_labels

    rank_Q = np.linalg.matrix_rank(K)
    rank_O = np.linalg.matrix_rank(_observability_matrix(A, C))
    assert generic_rank(Q, x).rank == rank_Q
    assert generic_rank(dO, x).rank == rank_O
    if case == "controllable":
        assert rank_Q == rank_O == n
    else:
        assert rank_Q < n and rank_O < n


# ---------------------------------------------------------------------------
# unicycle: accessible through [g1, g2], linearisation not controllable
# ---------------------------------------------------------------------------


def test_unicycle_accessible_but_linearisation_not_controllable():
    px, py, th = sp.symbols("p_x p_y theta")
    x = [px, py, th]
    g1 = sp.Matrix([sp.cos(th), sp.sin(th), 0])
    g2 = sp.Matrix([0, 0, 1])
    D = accessibility_distribution(sp.zeros(3, 1), [g1, g2], x)
    assert D.rank == 3 and D.full
    assert D.labels == ("g1", "g2", "[g1, g2]")
    assert D.rank_history == (2, 3)
    # by hand: [g1, g2] = dg2/dx g1 - dg1/dx g2 = -(d g1/d theta) = (sin, -cos, 0)
    assert sp.simplify(D.matrix[:, 2] - sp.Matrix([sp.sin(th), -sp.cos(th), 0])) == sp.zeros(3, 1)

    v, w = sp.symbols("v omega")
    F = g1 * v + g2 * w
    at_rest = {px: 0, py: 0, th: 0, v: 0, w: 0}
    A = np.array(F.jacobian(x).subs(at_rest), dtype=float)
    B = np.array(F.jacobian([v, w]).subs(at_rest), dtype=float)
    assert np.linalg.matrix_rank(_kalman(A, B)) == 2


# ---------------------------------------------------------------------------
# not observable from the chosen output
# ---------------------------------------------------------------------------


def test_unobservable_output_gives_rank_deficient_codistribution():
    x = sp.symbols("x1:5")
    x1, x2, x3, x4 = x
    # a pendulum seen through its angle, next to an oscillator nothing reveals
    f = sp.Matrix([x2, -sp.sin(x1), x4, -x3])
    g = [sp.Matrix([0, 1, 0, 0])]
    h = sp.Matrix([x1])
    dO = observability_codistribution(f, g, h, x, 4)
    r = generic_rank(dO, x)
    assert r.rank == 2 < 4
    assert r.failure_bound < 1e-9
    assert dO.matrix[:, 2:] == sp.zeros(dO.matrix.rows, 2)
    assert full_rank_minors(dO, x) == ()

    # two integrators driven separately, only the first measured
    y = sp.symbols("y1:3")
    dO2 = observability_codistribution(sp.zeros(2, 1), sp.eye(2), sp.Matrix([y[0]]), y, 3)
    assert generic_rank(dO2, y).rank == 1


# ---------------------------------------------------------------------------
# verdicts are held to n, not to the matrix's shape
# ---------------------------------------------------------------------------


def _linear_siso(A, b, c):
    """``x' = A x + b u``, ``y = c x`` as sympy fields, and numpy's observability and controllability matrices."""
    A = np.asarray(A, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64).reshape(-1, 1)
    c = np.asarray(c, dtype=np.int64).reshape(1, -1)
    x, f, g, h = _linear(A, b, c)
    return x, f, g, h, _observability_matrix(A, c), _kalman(A, b)


def test_triple_integrator_is_observable_through_x1_only():
    """x1' = x2, x2' = x3, x3' = u: measuring x3 gives dO = (0 0 1), rank 1 of 3 (not observable);
    measuring x1 gives dO = I (observable). Controllable either way (Kalman rank 3)."""
    A = [[0, 1, 0], [0, 0, 1], [0, 0, 0]]
    x, f, g, h3, O3, K = _linear_siso(A, [0, 0, 1], [0, 0, 1])
    assert np.linalg.matrix_rank(O3) == 1 and np.linalg.matrix_rank(K) == 3

    res = analyze_structure(f, g, h3, x)
    assert res.dO.matrix == sp.Matrix([[0, 0, 1]])
    assert not res.observable
    assert not res.dO_rank.full
    assert (res.dO_rank.rank, res.dO_rank.target) == (1, 3)
    root = res.dO_tree.nodes[0]
    assert root.status == "rank drops" and root.minors == ()  # no 3 x 3 minor of a 1 x 3 matrix is searched for
    assert "rank 1 of n = 3" in res.summary() and "fewer than n = 3" in res.summary()
    assert res.accessible and res.Q_rank.full

    _, _, _, h1, O1, _ = _linear_siso(A, [0, 0, 1], [1, 0, 0])
    assert np.linalg.matrix_rank(O1) == 3
    res1 = analyze_structure(f, g, h1, x)
    assert res1.dO.matrix == sp.eye(3)
    assert res1.observable and res1.dO_rank.full and res1.dO_tree.complete


def test_decoupled_stable_mode_is_not_accessible():
    """x1' = -x1, x2' = u: ad_f g = 0, so the accessibility distribution is span(e2), rank 1 of 2."""
    x, f, g, h, O, K = _linear_siso([[-1, 0], [0, 0]], [0, 1], [1, 1])
    assert np.linalg.matrix_rank(K) == 1 and np.linalg.matrix_rank(O) == 2

    res = analyze_structure(f, g, h, x)
    assert res.brackets == sp.Matrix([[0], [1]])  # the only nonzero bracket is g itself
    assert not res.accessible
    assert (res.distribution.rank, res.distribution.n, res.distribution.full) == (1, 2, False)
    assert (res.Q_rank.rank, res.Q_rank.target, res.Q_rank.full) == (1, 2, False)
    assert not res.accessible
    root = res.access_tree.nodes[0]
    assert (root.rank.rank, root.rank.target, root.status) == (1, 2, "rank drops")
    assert res.access_tree.verdict().startswith("no;")
    assert res.observable  # y = x1 + x2 sees both


def test_linear_system_with_known_rank_deficiency():
    """Two double integrators, one driven and seen, the other neither, in coordinates that hide it
    (x -> T x with det T = 1): Kalman ranks 2 of 4; dO is the observability matrix without its zero rows,
    Q the controllability matrix up to column signs."""
    A = np.array([[0, 1, 0, -1], [1, -2, -1, 3], [1, -1, -1, 2], [1, -2, -1, 3]])
    b = np.array([1, 2, 0, 1])
    c = np.array([1, -1, 0, 1])
    x, f, g, h, O, K = _linear_siso(A, b, c)
    assert np.linalg.matrix_rank(O) == 2 and np.linalg.matrix_rank(K) == 2

    res = analyze_structure(f, g, h, x)
    assert not res.observable and not res.accessible
    nonzero = [tuple(int(v) for v in row) for row in O if row.any()]
    assert [tuple(int(v) for v in res.dO.matrix.row(i)) for i in range(res.dO.matrix.rows)] == nonzero
    for k in range(4):
        np.testing.assert_array_equal(np.array(res.Q.matrix[:, k], dtype=np.int64).ravel(), (-1) ** k * K[:, k])
    # dO is 2 x 4 and the nonzero brackets 4 x 2: "full" for their shapes, rank 2 of n = 4
    assert res.dO.shape == (2, 4) and res.brackets.shape == (4, 2)
    assert (res.dO_rank.rank, res.dO_rank.target) == (2, 4) and not res.dO_rank.full
    assert (res.Q_rank.rank, res.Q_rank.target) == (2, 4) and not res.Q_rank.full
    assert res.distribution.rank == 2
    assert not res.observable and not res.accessible
    assert full_rank_minors(res.dO, x) == () and full_rank_minors(res.brackets, x) == ()


_small = st.integers(min_value=-2, max_value=2)


@st.composite
def _siso_systems(draw):
    n = draw(st.integers(min_value=1, max_value=4))
    A = draw(st.lists(st.lists(_small, min_size=n, max_size=n), min_size=n, max_size=n))
    b = draw(st.lists(_small, min_size=n, max_size=n))
    c = draw(st.lists(_small, min_size=n, max_size=n))
    return A, b, c


@settings(max_examples=80, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(_siso_systems())
def test_linear_verdicts_are_kalman_ranks_against_n(system):
    """On x' = A x + b u, y = c x: observable iff rank(c; cA; ..) = n, accessible iff rank(b, Ab, ..) = n."""
    A, b, c = system
    x, f, g, h, O, K = _linear_siso(A, b, c)
    n = len(x)
    rank_O, rank_K = int(np.linalg.matrix_rank(O)), int(np.linalg.matrix_rank(K))

    res = analyze_structure(f, g, h, x)
    assert res.observable == (rank_O == n)
    assert res.accessible == (rank_K == n)
    assert (res.dO_rank.rank, res.dO_rank.target, res.dO_rank.full) == (rank_O, n, rank_O == n)
    assert (res.Q_rank.rank, res.Q_rank.target, res.Q_rank.full) == (rank_K, n, rank_K == n)
    assert res.distribution.rank == rank_K and res.distribution.full == (rank_K == n)
    # the lower-level calls on their own, with the default target n = len(x)
    dO = observability_codistribution(f, g, h, x, n - 1)
    assert generic_rank(dO, x).full == (rank_O == n)
    minors = full_rank_minors(dO, x)
    assert bool(minors) == (rank_O == n) and all(m.size == n for m in minors)
    assert case_tree(dO.matrix, x).complete == (rank_O == n)
    Q = accessibility_matrix(f, g, x)
    assert generic_rank(Q, x).full == (rank_K == n)
    assert case_tree(res.brackets, x).complete == (rank_K == n)


# ---------------------------------------------------------------------------
# observation space: labels, order, deduplication
# ---------------------------------------------------------------------------


def test_observation_space_order_and_mixed_derivative():
    x1, x2 = sp.symbols("x1 x2")
    x = [x1, x2]
    f = sp.Matrix([x2, -x1**3])
    g = sp.Matrix([0, 1 + x1**2])
    h = sp.Matrix([x1 * x2])
    labels = [lab for lab, _ in observation_space(f, [g], h, x, 2)]
    assert labels == [
        "h_1",
        "L_f h_1",
        "L_g1 h_1",
        "L_f^2 h_1",
        "L_f L_g1 h_1",
        "L_g1 L_f h_1",
        "L_g1^2 h_1",
    ]
    funs = dict(observation_space(f, [g], h, x, 2))
    # by hand: L_f h = x2^2 - x1^4, L_g L_f h = 2 x2 (1 + x1^2)
    assert sp.expand(funs["L_f h_1"] - (x2**2 - x1**4)) == 0
    assert sp.expand(funs["L_g1 L_f h_1"] - 2 * x2 * (1 + x1**2)) == 0
    assert sp.expand(mixed_lie_derivative(h, f, g, x, 1)[0] - funs["L_g1 L_f h_1"]) == 0
    mixed = [lab for lab, _ in observation_space(f, [g], h, x, 2, words="mixed")]
    assert mixed == ["h_1", "L_f h_1", "L_g1 h_1", "L_f^2 h_1", "L_g1 L_f h_1"]
    # with two outputs the word comes before the output index
    two = [lab for lab, _ in observation_space(f, [g], sp.Matrix([x1, x2]), x, 1)]
    assert two == ["h_1", "h_2", "L_f h_1", "L_f h_2", "L_g1 h_1", "L_g1 h_2"]


def test_degree_bound_covers_true_degree():
    y, z, a = sp.symbols("y z a")
    t = sp.Symbol("t")
    M = sp.Matrix([[y, sp.sin(a)], [sp.cos(a), z**2 + y / (z - 1)]])
    bound, den = matrix_degree_bound(M.tolist(), 2)
    # independent route: the circle parametrisation by hand, then the
    # numerator of the determinant as a polynomial in (y, z, t)
    on_circle = {sp.sin(a): 2 * t / (1 + t**2), sp.cos(a): (1 - t**2) / (1 + t**2)}
    num, _ = sp.fraction(sp.together(M.xreplace(on_circle).det()))
    true_degree = sp.Poly(num, y, z, t).total_degree()
    assert true_degree <= bound <= true_degree + 4
    assert den >= 3  # (1 + t^2) and (z - 1)


def test_codistribution_merges_identical_rows_and_keeps_their_words():
    x1, x2 = sp.symbols("x1 x2")
    f = sp.Matrix([x2, 0])
    g = [sp.Matrix([0, 1])]
    h = sp.Matrix([x1, x1 + 3])
    dO = observability_codistribution(f, g, h, [x1, x2], 2)
    assert dO.labels == ("h_1", "L_f h_1")
    assert dO.sources == (("h_1", "h_2"), ("L_f h_1", "L_f h_2"))
    assert dO.matrix == sp.eye(2)
    # every word is either a row's source or has a zero gradient
    words = [lab for lab, _ in observation_space(f, g, h, [x1, x2], 2)]
    accounted = [w for src in dO.sources for w in src] + list(dO.zero_labels)
    assert sorted(accounted) == sorted(words)


# ---------------------------------------------------------------------------
# pivot reduction
# ---------------------------------------------------------------------------


def test_pivot_determinant_equals_plain_berkowitz():
    rng = np.random.default_rng(7)
    a, b, c = sp.symbols("a b c")
    atoms = [a, b, c, sp.sin(a), sp.cos(b), sp.Integer(2)]
    for trial in range(6):
        k = 5
        A = sp.Matrix(k, k, lambda i, j: sum(int(rng.integers(-2, 3)) * atoms[int(rng.integers(len(atoms)))] ** int(rng.integers(1, 3)) for _ in range(2)))
        # unit rows and single-entry columns, at random places and with signs
        r, r2 = (int(v) for v in rng.choice(k, size=2, replace=False))
        cidx, cunit = (int(v) for v in rng.choice(k, size=2, replace=False))
        A[:, cidx] = sp.zeros(k, 1)
        A[r2, cidx] = a + int(rng.integers(1, 4))
        A[r, :] = sp.zeros(1, k)
        A[r, cunit] = int(rng.choice([-1, 1]))
        coeff, pivots, block, _, _ = pivot_reduce(A)
        assert pivots, "the fixture must contain something to pivot on"
        assert block.shape[0] <= k - 1
        assert sp.expand(pivot_determinant(A) - A.det(method="berkowitz")) == 0

    # a case where the sign of the expansion matters
    M = sp.Matrix([[0, 1, 0], [a, b, c], [b, 0, 1]])
    assert sp.expand(pivot_determinant(M) - M.det(method="berkowitz")) == 0
    assert sp.expand(pivot_determinant(M) - (b * c - a)) == 0


# ---------------------------------------------------------------------------
# generic rank
# ---------------------------------------------------------------------------


def test_generic_rank_agrees_with_numpy_at_float_points():
    rng = np.random.default_rng(11)
    x = sp.symbols("q1:4")
    atoms = [x[0], x[1], x[2], sp.sin(x[0]), sp.cos(x[1]), sp.Integer(1)]
    for trial in range(4):
        rows, cols, rank = 5, 4, int(rng.integers(1, 5))
        # a product of random rank-r factors: generic rank is r
        U = sp.Matrix(rows, rank, lambda i, j: sum(int(rng.integers(-3, 4)) * atoms[int(rng.integers(len(atoms)))] for _ in range(2)))
        V = sp.Matrix(rank, cols, lambda i, j: sum(int(rng.integers(-3, 4)) * atoms[int(rng.integers(len(atoms)))] for _ in range(2)))
        M = (U * V).applyfunc(sp.expand)
        point = {s: float(v) for s, v in zip(x, rng.uniform(-2, 2, size=3))}
        expected = np.linalg.matrix_rank(_float_eval(M, point))
        # a bare 5 x 4 matrix in 3 symbols, not a state-space one: "full" is asked for its shape
        got = generic_rank(M, x, seed=trial, target=min(M.shape))
        assert got.rank == expected
        if got.full:
            assert got.failure_bound == 0
        else:
            assert got.failure_bound < 1e-9


def test_generic_rank_detects_constructed_deficiency():
    a, b, y = sp.symbols("a b y")
    # row 2 equals row 1 only through sin^2 + cos^2 = 1: sampling sin and cos
    # independently would report rank 2
    M = sp.Matrix(
        [
            [sp.sin(a), sp.cos(a), y],
            [sp.sin(a) * (sp.sin(a) ** 2 + sp.cos(a) ** 2), sp.cos(a), y * (sp.sin(b) ** 2 + sp.cos(b) ** 2)],
        ]
    )
    r = generic_rank(M, [a, b, y])
    assert r.rank == 1
    assert "a" in r.angles and r.failure_bound < 1e-9
    # a third column independent of the rest
    assert generic_rank(M.row_join(sp.Matrix([y, 0])), [a, b, y]).rank == 2

    # rank 2 from a product, with a parameter held fixed at a float value
    k = sp.Symbol("k")
    U = sp.Matrix([[1, y], [k, 2], [y**2, 1]])
    V = sp.Matrix([[y, 1, 0, k], [1, y, k * y, 0]])
    r = generic_rank(U * V, [y], fixed={k: 9.81}, target=3)
    assert r.rank == 2 and r.fixed == (("k", "981/100"),)


# ---------------------------------------------------------------------------
# minors and singular sets
# ---------------------------------------------------------------------------


def test_singular_set_of_small_matrix():
    a, b, y = sp.symbols("a b y")
    M = sp.Matrix([[sp.cos(a), 0], [y, sp.sin(b)]])
    minors = full_rank_minors(M, [a, b, y], target=2)  # three symbols, but a 2 x 2 minor is asked for
    assert len(minors) == 1
    assert sp.expand(minors[0].det - sp.cos(a) * sp.sin(b)) == 0
    S = singular_set(minors)
    assert set(S.components) == {(sp.cos(a),), (sp.sin(b),)}
    assert S.as_condition() == sp.Or(sp.Eq(sp.cos(a), 0), sp.Eq(sp.sin(b), 0))


def test_singular_set_intersects_minors():
    y1, y2 = sp.symbols("y1 y2")
    # rows (y1, 0), (0, y2), (y2, 1): minors y1*y2, y1 and -y2^2; rank < 2 only at y1 = y2 = 0
    M = sp.Matrix([[y1, 0], [0, y2], [y2, 1]])
    minors = full_rank_minors(M, [y1, y2])
    S = singular_set(minors)
    assert S.components == ((y1, y2),)
    assert not S.empty
    rc = rank_conditions(M, [y1, y2], [{y1: 0, y2: 0}, {y1: 0}])
    assert not rc.cases[0].full and rc.cases[0].rank.rank == 1
    assert rc.cases[1].full and rc.cases[1].singular.components == ((y2,),)


def test_minor_determinants_match_numeric_determinants(ball_plate):
    x, f, G, h, params = ball_plate
    dO = observability_codistribution(f, G, h, x, 3)
    minors = full_rank_minors(dO, x, params=params)
    assert minors
    rng = np.random.default_rng(3)
    syms = list(x) + list(params)
    for m in minors:
        assert len(m.rows) == len(m.cols) == 8
        sub = dO.matrix.extract(list(m.rows), list(m.cols))
        for _ in range(2):
            point = dict(zip(syms, rng.uniform(0.5, 1.5, size=len(syms))))
            num = np.linalg.det(_float_eval(sub, point))
            sym = float(m.det.subs(point))
            assert np.isclose(num, sym, rtol=1e-8, atol=1e-10)
        # the minor vanishes where a factor does, and the factors come from det
        prod = m.coefficient * sp.Mul(*[fac**k for fac, k in m.factors + m.parameter_factors])
        assert sp.expand(prod - m.det) == 0


def test_deterministic_results(ball_plate):
    x, f, G, h, params = ball_plate
    dO = observability_codistribution(f, G, h, x, 3)
    a = full_rank_minors(dO, x, params=params)
    b = full_rank_minors(observability_codistribution(f, G, h, x, 3), x, params=params)
    assert [m.summary() for m in a] == [m.summary() for m in b]
    assert singular_set(a).summary() == singular_set(b).summary()
    assert generic_rank(dO, x, params).summary() == generic_rank(dO, x, params).summary()


# ---------------------------------------------------------------------------
# the ball-and-plate size
# ---------------------------------------------------------------------------


def test_ball_plate_sized_case(ball_plate):
    x, f, G, h, params = ball_plate
    E, g = params
    x1, x2, x3, x4, x5, x6, x7, x8 = x
    dO = observability_codistribution(f, G, h, x, 5)
    assert 30 <= dO.matrix.rows <= 60
    assert dO.labels[:4] == ("h_1", "h_2", "L_f h_1", "L_f h_2")
    assert generic_rank(dO, x, params).rank == 8
    assert generic_rank(observability_codistribution(f, G, h, x, 2), x, params).rank < 8

    Q = accessibility_matrix(f, G, x)
    assert Q.shape == (8, 16)
    assert generic_rank(Q, x, params).rank == 8
    D = accessibility_distribution(f, G, x, params=params)
    assert D.rank == 8

    # the unit rows g1 = e7, g2 = e8, and ad_f g_i = -e3, -e4 there, pivot out
    minors = full_rank_minors(Q, x, params=params, max_minors=1)
    assert len(minors[0].pivots) >= 4
    assert set(minors[0].block_rows) <= {"x1", "x2", "x5", "x6"}

    # at rest in the plate's rates, Q's minor reduces to trig factors
    rc = rank_conditions(Q, x, [{x7: 0, x8: 0}], params=params)
    case = rc.cases[0]
    assert case.full
    m = case.minors[0]
    assert {fac for fac, _ in m.factors} == {sp.cos(x3), sp.cos(x4)}
    sub = Q.matrix.xreplace({x7: 0, x8: 0}).extract(list(m.rows), list(m.cols))
    point = {E: 0.7, g: 9.81, x1: 0.3, x2: -0.2, x3: 0.4, x4: -0.3, x5: 0.1, x6: 0.2}
    assert np.isclose(np.linalg.det(_float_eval(sub, point)), float(m.det.subs(point)), rtol=1e-9)
    assert case.singular.components == ((sp.cos(x3),), (sp.cos(x4),))


def test_importable_without_jinja2():
    code = (
        "import sys; sys.modules['jinja2'] = None; "
        "import dynagen.symbolic.observability, dynagen.symbolic.accessibility, dynagen.symbolic.exact_lie; "
        "import dynagen.symbolic.rank as s; print(s.generic_rank.__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "generic_rank" in out.stdout
