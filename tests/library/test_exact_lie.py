"""Tests for dynagen.symbolic.exact_lie: the fixed-denominator Lie calculus against sympy.

The independent route is :mod:`dynagen.symbolic.lie` on plain sympy
expressions, evaluated exactly at the same rational points (an angle through
the circle parametrisation ``t -> (2t, 1-t^2)/(1+t^2)``), and sympy's own
``Matrix.det`` and ``Matrix.rank``. The system is small, rational in the
state through two denominator factors, with sin and cos of an angle and one
fixed parameter.
"""

from __future__ import annotations

import pytest
import sympy as sp

from dynagen.symbolic.exact_lie import FixedDenominatorCalculus
from dynagen.symbolic.lie import ad, lie_bracket, lie_derivative

x, th, v, k = sp.symbols("x th v k")
STATE = (x, th, v)
FIXED = {k: sp.Rational(3, 2)}
D1, D2 = 1 + x**2, 2 + sp.cos(th)
F = sp.Matrix([v * sp.cos(th) / D1, x * v / D2, -k * x + sp.sin(th)])
G = sp.Matrix([0, 1 / D1, 1])
H = x * sp.sin(th)


@pytest.fixture(scope="module")
def calc():
    C = FixedDenominatorCalculus(STATE, (th,), FIXED)
    C.set_denominator(list(F) + list(G))
    return C


def _points(rng, count=3):
    """Rational points (the angle's value is the circle parameter t) and their sympy substitutions."""
    out = []
    for _ in range(count):
        t = {s: sp.Rational(int(rng.integers(-900, 900)), 97) for s in STATE}
        sub = {x: t[x], v: t[v], sp.sin(th): 2 * t[th] / (1 + t[th] ** 2),
               sp.cos(th): (1 - t[th] ** 2) / (1 + t[th] ** 2)}
        out.append((t, sub))
    return out


def _exact(e, sub):
    # xreplace matches sin(th), cos(th) before th; what is left must be a number
    val = sp.sympify(e).xreplace(FIXED).xreplace(sub)
    assert val.is_Rational, val
    return val


def _field(C, M):
    return [C.element(e) for e in M]


def test_denominator_is_the_product_of_the_distinct_factors(calc):
    assert sp.expand(calc.as_expr(calc.delta) - sp.expand(D1 * D2)) == 0
    # an element is N / Delta^k exactly, as a rational function of x, v, sin th, cos th
    for e in list(F) + list(G) + [H, 1 / D1**2]:
        n, p = calc.element(e)
        assert sp.cancel(calc.as_expr(n) / calc.as_expr(calc.delta) ** p - e.xreplace(FIXED)) == 0


def test_lie_derivatives_and_gradients_match_sympy(calc, rng):
    f, g = _field(calc, F), _field(calc, G)
    h = calc.element(H)
    Ff = F.xreplace(FIXED)
    mine = {
        "L_f h": calc.lie(h, f),
        "L_f^2 h": calc.lie(calc.lie(h, f), f),
        "L_g L_f h": calc.lie(calc.lie(h, f), g),
        "L_f L_g h": calc.lie(calc.lie(h, g), f),
    }
    ref = {
        "L_f h": lie_derivative(H, Ff, STATE)[0],
        "L_f^2 h": lie_derivative(H, Ff, STATE, 2)[0],
        "L_g L_f h": lie_derivative(lie_derivative(H, Ff, STATE), G, STATE)[0],
        "L_f L_g h": lie_derivative(lie_derivative(H, G, STATE), Ff, STATE)[0],
    }
    grad_mine = calc.gradient(mine["L_f^2 h"])
    grad_ref = [sp.diff(ref["L_f^2 h"], s) for s in STATE]
    for t, sub in _points(rng):
        vals = calc.point(t)
        for name in mine:
            assert calc.evaluate(mine[name], vals) == _exact(ref[name], sub), name
        for a, b in zip(grad_mine, grad_ref):
            assert calc.evaluate(a, vals) == _exact(b, sub)


def test_brackets_match_sympy(calc, rng):
    f, g = _field(calc, F), _field(calc, G)
    Ff = F.xreplace(FIXED)
    ad1 = calc.bracket(f, g)
    mine = {"[f, g]": ad1, "ad_f^2 g": calc.bracket(f, ad1), "[g, [f, g]]": calc.bracket(g, ad1)}
    ref = {"[f, g]": lie_bracket(Ff, G, STATE), "ad_f^2 g": ad(Ff, G, STATE, 2),
           "[g, [f, g]]": lie_bracket(G, lie_bracket(Ff, G, STATE), STATE)}
    for t, sub in _points(rng):
        vals = calc.point(t)
        for name in mine:
            for a, b in zip(mine[name], ref[name]):
                assert calc.evaluate(a, vals) == _exact(b, sub), name


def test_determinant_matches_sympy_det(calc, rng):
    f, g = _field(calc, F), _field(calc, G)
    Ff = F.xreplace(FIXED)
    cols = [g, calc.bracket(f, g)]
    cols.append(calc.bracket(f, cols[1]))
    M = [[c[i] for c in cols] for i in range(3)]
    num, p = calc.determinant(M)
    Q = sp.Matrix.hstack(G, ad(Ff, G, STATE, 1), ad(Ff, G, STATE, 2))
    # sympy's det of Q at each point (its symbolic det of these rational entries takes minutes)
    for t, sub in _points(rng):
        assert calc.evaluate((num, p), calc.point(t)) == Q.xreplace(FIXED).xreplace(sub).det()
    # a 2x2 minor as an identity of rational functions in x, v, sin th, cos th
    num2, p2 = calc.determinant([[cols[0][i], cols[1][i]] for i in (1, 2)])
    ref2 = Q.extract([1, 2], [0, 1]).det()
    assert sp.cancel(calc.as_expr(num2) / calc.as_expr(calc.delta) ** p2 - ref2) == 0
    # the numerator of a 1x1 determinant is the entry brought to its own power of Delta
    e = calc.element(x / D1)
    assert calc.determinant([[e]]) == e


def test_rank_at_matches_sympy_rank(calc, rng):
    f, g = _field(calc, F), _field(calc, G)
    Ff = F.xreplace(FIXED)
    ad1 = calc.bracket(f, g)
    two_g = [calc.add(e, e) for e in g]
    for t, sub in _points(rng, 2):
        vals = calc.point(t)
        ref = sp.Matrix.hstack(G, lie_bracket(Ff, G, STATE)).xreplace(sub)
        assert calc.rank_at([g, ad1], vals) == ref.rank() == 2
        # columns g and 2 g: rank 1, read as rows or as columns
        assert calc.rank_at([g, two_g], vals) == 1
        assert calc.rank_at([list(r) for r in zip(g, two_g)], vals) == 1


def test_substitute_is_exact_where_the_values_hold(calc, rng):
    f, g = _field(calc, F), _field(calc, G)
    ad1 = calc.bracket(f, g)
    ref = lie_bracket(F.xreplace(FIXED), G, STATE).xreplace({v: 0})
    for t, sub in _points(rng, 2):
        t = {**t, v: 0}
        sub = {**sub, v: 0}
        vals = calc.point(t)
        for a, b in zip(ad1, ref):
            assert calc.evaluate(calc.substitute(a, {v: 0}), vals) == _exact(b, sub)


def test_factor_list_gives_monic_factors_and_content(calc):
    e = 6 * (x**2 - 1) * sp.cos(th) ** 2 * v
    n, p = calc.element(e)
    assert p == 0
    content, factors = calc.factor_list(n)
    assert content == 6
    assert dict(factors) == {x - 1: 1, x + 1: 1, sp.cos(th): 2, v: 1}
    assert factors == sorted(factors, key=lambda fm: sp.default_sort_key(fm[0]))
    assert sp.expand(content * sp.Mul(*[fac**m for fac, m in factors]) - e) == 0


def test_denominator_not_dividing_a_power_of_delta_is_an_error(calc):
    with pytest.raises(ValueError, match="does not divide a power of Delta"):
        calc.element(1 / (x - 1))
    with pytest.raises(ValueError, match="does not divide a power of Delta"):
        calc.element(1 / (3 + sp.cos(th)))
    # without set_denominator, Delta = 1: any state-dependent denominator is an error
    bare = FixedDenominatorCalculus(STATE, (th,), FIXED)
    with pytest.raises(ValueError, match="does not divide a power of Delta"):
        bare.element(1 / D1)
    assert bare.element(x * v) == (bare.element(x * v)[0], 0)


def test_unfixed_symbol_is_an_error():
    C = FixedDenominatorCalculus(STATE, (th,), {})
    with pytest.raises(ValueError, match="unfixed symbols"):
        C.element(k * x)
