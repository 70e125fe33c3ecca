"""Tests for dynagen.symbolic.rank: exact evaluation, labels of results, minors of bare matrices.

The rank and minor searches themselves are tested in tests/library/test_structure.py
on dO and Q; here the pieces other modules rely on: the rational evaluator
against the circle parametrisation written by hand, the row and column
labels a labelled result carries into its minors, and the rank target every
verdict is read against (n, never the matrix's shape).
"""

from __future__ import annotations

from fractions import Fraction

import pytest
import sympy as sp

from dynagen.symbolic.accessibility import accessibility_distribution, accessibility_matrix
from dynagen.symbolic.case_analysis import case_tree
from dynagen.symbolic.observability import observability_codistribution
from dynagen.symbolic.rank import RationalEvaluator, full_rank_minors, generic_rank, rank_conditions, singular_set


def test_rational_evaluator_is_exact_on_the_circle():
    a, y = sp.symbols("a y")
    k = sp.Symbol("k")
    ev = RationalEvaluator([a, y], fixed={k: 0.25})
    e = ev.prepare(k * y * sp.tan(a) + sp.cos(2 * a) + y**2 / (1 + y**2))
    assert not e.has(sp.tan) and not e.has(sp.Float)
    sub = ev.point([e], trial=0, attempt=0)
    t_sin, t_cos = sub[sp.sin(a)], sub[sp.cos(a)]
    assert t_sin**2 + t_cos**2 == 1
    (val,) = ev.evaluate([e], trial=0, attempt=0)
    yv = sub[y]
    expected = sp.Rational(1, 4) * yv * t_sin / t_cos + (t_cos**2 - t_sin**2) + yv**2 / (1 + yv**2)
    assert isinstance(val, Fraction) and val == Fraction(int(expected.p), int(expected.q))
    # same seed, same point; another trial, another point
    assert ev.point([e], 0, 0) == sub and ev.point([e], 1, 0) != sub


def test_minors_carry_the_labels_of_the_result():
    px, py, th = x = sp.symbols("px py th")
    f = sp.zeros(3, 1)
    g = [sp.Matrix([sp.cos(th), sp.sin(th), 0]), sp.Matrix([0, 0, 1])]
    dO = observability_codistribution(f, g, sp.Matrix([px, py]), x, 2)
    (m, *_) = full_rank_minors(dO, x)
    assert m.row_labels == tuple(dO.labels[i] for i in m.rows) and m.col_labels == ("px", "py", "th")
    f2 = sp.Matrix([py, 0, 0])
    Q = accessibility_matrix(f2, g, x)
    assert generic_rank(Q, x).rank == 3
    (m, *_) = full_rank_minors(Q, x)
    assert m.row_labels == ("px", "py", "th") and m.col_labels == tuple(Q.labels[j] for j in m.cols)
    D = accessibility_distribution(f, g, x)
    (m, *_) = full_rank_minors(D, x)
    assert m.col_labels == ("g1", "g2", "[g1, g2]")
    (m, *_) = full_rank_minors(D.matrix, x)
    assert m.row_labels == ("r1", "r2", "r3") and m.col_labels == ("c1", "c2", "c3")


def test_rational_pivots_are_factored_as_numerator_and_pole():
    """A pendulum driven through 1/(m l^2): its accessibility minor is 1/(m^2 l^4) (a pole in the parameters),
    and the analysis concludes on the textbook answer (observable from the bob's position, accessible)."""
    from dynagen.symbolic.case_analysis import analyze_structure

    th, dth = sp.symbols("theta dtheta", real=True)
    m, l = sp.symbols("m l", positive=True)
    g = sp.Symbol("g", real=True)
    f = sp.Matrix([dth, -g * sp.sin(th) / l])
    G = sp.Matrix([0, 1 / (m * l**2)])
    h = sp.Matrix([l * sp.sin(th), -l * sp.cos(th)])
    res = analyze_structure(f, G, h, [th, dth], params=[m, l, g])
    assert res.observable and res.accessible
    # Q = (g, ad_f g) = [[0, -1/(m l^2)], [1/(m l^2), 0]] (up to sign): det = 1/(m^2 l^4), nowhere zero.
    (minor,) = full_rank_minors(res.Q.matrix, [th, dth], params=[m, l, g])[:1]
    assert sp.simplify(minor.det**2 - 1 / (m**4 * l**8)) == 0


# ---------------------------------------------------------------------------
# the rank target: n = len(x), never the matrix's shape
# ---------------------------------------------------------------------------


def _triple_integrator_seen_through_x3():
    x1, x2, x3 = x = sp.symbols("x1:4")
    dO = observability_codistribution(sp.Matrix([x2, x3, 0]), [sp.Matrix([0, 0, 1])], sp.Matrix([x3]), x, 2)
    return x, dO


def test_a_1x3_codistribution_is_not_full_rank():
    """dO = (0 0 1) has rank 1, the largest its shape allows, but the rank condition asks for n = 3."""
    x, dO = _triple_integrator_seen_through_x3()
    assert dO.matrix == sp.Matrix([[0, 0, 1]])
    r = generic_rank(dO, x)
    assert not r.full
    assert (r.rank, r.target, r.too_few_lines, dO.n) == (1, 3, True, 3)
    assert r.failure_bound == 0  # rank 1 of a 1 x 3 matrix is certain; so is the verdict
    text = r.summary()
    assert "generic rank 1 of a 1 x 3 matrix" in text
    assert "rank 1 of n = 3: the rank condition fails (1 row, fewer than n = 3" in text
    # the bare matrix is held to n = len(x) too
    assert not generic_rank(dO.matrix, x).full
    # no 3 x 3 minor exists, so none is returned (not a 1 x 1 one)
    assert full_rank_minors(dO, x) == () and full_rank_minors(dO.matrix, x) == ()
    (case,) = rank_conditions(dO, x, [{}]).cases
    assert not case.full and case.target == 3 and case.minors == () and case.singular is None
    assert "rank drops generically to 1 of n = 3 (1 row, fewer than n = 3" in case.summary()
    tree = case_tree(dO.matrix, x)
    assert tree.target == 3 and not tree.complete and len(tree.nodes) == 1
    assert "[0] generic: rank 1 of n = 3, rank drops" in tree.summary()


def test_minors_and_singular_sets_have_the_size_of_the_target():
    """A 3 x 2 matrix in two coordinates: 2 x 2 minors; with target 1 it is refused (neither dimension is 1)."""
    y1, y2 = y = sp.symbols("y1 y2")
    M = sp.Matrix([[y1, 0], [0, y2], [y2, 1]])
    minors = full_rank_minors(M, y)
    assert minors and all(m.size == 2 for m in minors)
    S = singular_set(minors, target=2)
    assert S.size == 2 and "rank can drop below 2 only where" in S.summary()
    with pytest.raises(ValueError, match="do not certify rank 3"):
        singular_set(minors, target=3)
    one = full_rank_minors(sp.Matrix([[1, y1]]), y[:1], target=1)  # a 1 x 2 "Q" of n = 1: columns picked
    assert [m.size for m in one] == [1]
    with pytest.raises(ValueError, match="sizes"):
        singular_set(list(minors) + list(one))
    with pytest.raises(ValueError, match="3 x 2"):
        full_rank_minors(M, y, target=1)


def test_a_target_that_does_not_fit_the_matrix_is_refused():
    x, dO = _triple_integrator_seen_through_x3()
    # a labelled result knows its n: another x or target is an error, not a different verdict
    with pytest.raises(ValueError, match="rank n = 3"):
        generic_rank(dO, x[:2])
    with pytest.raises(ValueError, match="rank n = 3"):
        full_rank_minors(dO, x, target=1)
    # a rank above the target: the target is not the dimension the rank is bounded by
    y = sp.Symbol("y")
    with pytest.raises(ValueError, match="exceeds the target 1"):
        generic_rank(sp.Matrix([[1, 0], [0, y]]), [y])
    assert generic_rank(sp.Matrix([[1, 0], [0, y]]), [y], target=2).full
    # a case tree reads rank n on a matrix of n rows or n columns
    with pytest.raises(ValueError, match="2 x 2"):
        case_tree(sp.eye(2), x)
