"""Exact Lie calculus on rational functions with one fixed denominator ``Delta``.

Some models are rational in the state through a single known polynomial: in
the ball and plate's torque-input model (slides, eq. 12) every entry is
``N / Delta^k`` with ``Delta`` the determinant of the plate inertia block.
Lie derivatives and brackets of such fields swell as sympy expressions
(``ad_f^3 g`` of the ball and plate does not finish), and in a fraction field
every operation pays a polynomial gcd, which dominates the cost.
Keeping every denominator a power of the one ``Delta`` needs no gcd at all:

    d(N / Delta^k) = (N' Delta - k N Delta') / Delta^(k+1),

sums bring both terms to the larger power, and everything else is sparse
polynomial arithmetic over QQ.

An angle ``s`` that occurs only inside sin and cos is represented by two
ring generators ``sin_s``, ``cos_s`` with the chain rule
``d/ds sin s = cos s``, ``d/ds cos s = -sin s``. Values are taken on the
circle (``t -> (2t, 1-t^2)/(1+t^2)``), so ``sin^2 + cos^2 = 1`` holds at
every evaluation point and an exact rank or determinant there is the true
one. The conventions are those of :mod:`dynagen.symbolic.lie`:
``L_X phi = (dphi/dx) X`` and ``[X, Y] = (dY/dx) X - (dX/dx) Y``.

An *element* is a pair ``(N, k)``: a polynomial ``N`` of the ring
:attr:`FixedDenominatorCalculus.ring` and an exponent ``k >= 0``, standing
for ``N / Delta^k``; a vector field is a list of elements, one per
coordinate.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import sympy as sp

__all__ = ["FixedDenominatorCalculus"]


class FixedDenominatorCalculus:
    """Exact Lie calculus on functions ``N / Delta^k`` with one fixed polynomial ``Delta``.

    Parameters
    ----------
    state : sequence of symbols
        Coordinates, the order of gradients and of :meth:`point` values.
    angles : sequence of symbols
        Coordinates that occur only inside sin and cos.
    fixed : mapping symbol -> Rational
        Parameter values substituted first; every symbol other than the
        coordinates must be fixed.

    Attributes
    ----------
    ring : sympy PolyRing
        ``QQ[state symbols, sin_s, cos_s for each angle s]``.
    delta : PolyElement
        The common denominator ``Delta`` (1 until :meth:`set_denominator`).
    zero : tuple
        The zero element ``(0, 0)``.

    Examples
    --------
    >>> import sympy as sp
    >>> x, th = sp.symbols("x th")
    >>> C = FixedDenominatorCalculus([x, th], [th], {})
    >>> C.set_denominator([1 / (1 + x**2)])
    >>> f = [C.element(sp.cos(th) / (1 + x**2)), C.element(x)]
    >>> C.as_expr(C.lie(C.element(x), f)[0])
    cos(th)
    """

    def __init__(self, state: Sequence[sp.Symbol], angles: Sequence[sp.Symbol], fixed: Mapping):
        self.state = list(state)
        self.angles = list(angles)
        self.fixed = dict(fixed)
        names = []
        self._trig = {}
        for s in self.state:
            if s in self.angles:
                si, co = sp.Symbol(f"sin_{s}"), sp.Symbol(f"cos_{s}")
                names += [si, co]
                self._trig[sp.sin(s)], self._trig[sp.cos(s)] = si, co
            else:
                names.append(s)
        self._names = names
        self.ring, *self._gens = sp.ring(names, sp.QQ)
        self._gen = dict(zip(names, self._gens))
        self._back = {v: k for k, v in self._trig.items()}
        self.delta = self.ring.one
        self._powers = {0: self.ring.one}
        self._ddelta = [self.ring.zero] * len(self.state)
        self.zero = (self.ring.zero, 0)

    # ------------------------------------------------------------------ conversion

    def _prep(self, e):
        e = sp.sympify(e).xreplace(self.fixed).xreplace(self._trig)
        left = e.free_symbols - set(self._names)
        if left:
            raise ValueError(f"unfixed symbols {sorted(map(str, left))}")
        return sp.fraction(sp.cancel(sp.together(e)))

    def _poly(self, e):
        return self.ring(sp.Poly(e, *self._names).as_dict()) if e != 0 else self.ring.zero

    def set_denominator(self, exprs) -> None:
        """Set ``Delta`` to the product of the distinct irreducible state-dependent denominator factors.

        Parameters
        ----------
        exprs : iterable of sympy expressions
            Every entry the calculus will be given (e.g. all entries of ``f``
            and ``g``); their denominators after :meth:`element`'s
            substitutions are factored, and each distinct monic factor that
            depends on the state enters ``Delta`` once.
        """
        base = set()
        for e in exprs:
            _, d = self._prep(e)
            if d.free_symbols:
                for fac, _ in sp.factor_list(d)[1]:
                    base.add(sp.Poly(fac, *self._names).monic().as_expr())
        self.delta = self._poly(sp.Mul(*sorted(base, key=sp.default_sort_key))) if base else self.ring.one
        self._powers = {0: self.ring.one}
        self._ddelta = [self._pdiff(self.delta, i) for i in range(len(self.state))]

    def delta_power(self, k: int):
        """``Delta^k`` as a ring polynomial (cached)."""
        if k not in self._powers:
            self._powers[k] = self.delta_power(k - 1) * self.delta
        return self._powers[k]

    def element(self, e):
        """``e`` as an element ``(N, k)`` with ``e = N / Delta^k``.

        Parameters
        ----------
        e : sympy expression
            Rational in the coordinates and in sin/cos of the angles, after
            the fixed values are substituted.

        Returns
        -------
        tuple of (PolyElement, int)

        Raises
        ------
        ValueError
            If a symbol is left unfixed, or if the denominator of ``e`` does
            not divide ``Delta^k`` for any ``k < 32``.
        """
        n, d = self._prep(e)
        D = self._poly(d)
        for k in range(32):
            q, r = self.delta_power(k).div([D])
            if r == 0:
                return (self._poly(n) * q[0], k)
        raise ValueError(f"denominator of {e} does not divide a power of Delta")

    def as_expr(self, p) -> sp.Expr:
        """A ring polynomial as a sympy expression in the coordinates and sin/cos of the angles."""
        return p.as_expr().xreplace(self._back)

    # ------------------------------------------------------------------ arithmetic

    def _pdiff(self, p, i):
        s = self.state[i]
        if s in self.angles:
            si, co = self._gen[self._trig[sp.sin(s)]], self._gen[self._trig[sp.cos(s)]]
            return p.diff(si) * co - p.diff(co) * si
        return p.diff(self._gen[s])

    def add(self, a, b):
        """``a + b`` of two elements, over the larger power of ``Delta``."""
        (n1, k1), (n2, k2) = a, b
        if not n1:
            return b
        if not n2:
            return a
        k = max(k1, k2)
        return (n1 * self.delta_power(k - k1) + n2 * self.delta_power(k - k2), k)

    def mul(self, a, b):
        """``a * b`` of two elements."""
        if not a[0] or not b[0]:
            return self.zero
        return (a[0] * b[0], a[1] + b[1])

    def diff(self, a, i: int):
        """Partial derivative of an element along the ``i``-th coordinate (chain rule for angles)."""
        n, k = a
        if not n:
            return self.zero
        if k == 0:
            return (self._pdiff(n, i), 0)
        return (self._pdiff(n, i) * self.delta - k * n * self._ddelta[i], k + 1)

    # ------------------------------------------------------------------ Lie calculus

    def lie(self, phi, vector_field):
        """``L_X phi = sum_i (d phi / d x_i) X_i``.

        Parameters
        ----------
        phi : element
        vector_field : list of n elements

        Returns
        -------
        element
        """
        acc = self.zero
        for i, xi in enumerate(vector_field):
            if xi[0]:
                d = self.diff(phi, i)
                if d[0]:
                    acc = self.add(acc, self.mul(d, xi))
        return acc

    def gradient(self, phi) -> list:
        """``d phi``: the partial derivatives of an element, one per coordinate."""
        return [self.diff(phi, i) for i in range(len(self.state))]

    def bracket(self, X_, Y_) -> list:
        """``[X, Y] = (dY/dx) X - (dX/dx) Y`` (the sign of :mod:`dynagen.symbolic.lie`).

        Parameters
        ----------
        X_, Y_ : list of n elements
            Vector fields.

        Returns
        -------
        list of n elements
        """
        out = []
        for i in range(len(X_)):
            a, b = self.lie(Y_[i], X_), self.lie(X_[i], Y_)
            out.append(self.add(a, (-b[0], b[1])))
        return out

    def substitute(self, a, values: Mapping):
        """``a`` restricted to a set where some coordinates (not angles) are numbers, e.g. ``{dalpha: 0}``.

        Only the numerator is substituted: the result ``(N|values, k)``
        equals ``a`` at every point that satisfies ``values``, which is where
        it is meant to be evaluated.
        """
        n, k = a
        if not n:
            return a
        return (n.subs([(self._gen[s], v) for s, v in values.items()]), k)

    # ------------------------------------------------------------------ exact values

    def point(self, values: Mapping) -> list:
        """Ring-generator values for a state point.

        Parameters
        ----------
        values : mapping symbol -> rational
            One value per coordinate; for an angle it is the circle
            parameter ``t``, giving ``sin = 2t/(1+t^2)``, ``cos = (1-t^2)/(1+t^2)``.

        Returns
        -------
        list of sympy.Rational
            In the order of the ring generators (for :meth:`evaluate`).
        """
        out = []
        for s in self.state:
            v = sp.Rational(values[s])
            if s in self.angles:
                out += [2 * v / (1 + v**2), (1 - v**2) / (1 + v**2)]
            else:
                out.append(v)
        return out

    def evaluate(self, a, vals) -> sp.Rational:
        """The exact value of an element at a point from :meth:`point`."""
        n, k = a
        if not n:
            return sp.S.Zero
        dom = self.ring.domain
        pairs = list(zip(self._gens, [dom.from_sympy(v) for v in vals]))
        num = dom.to_sympy(n.evaluate(pairs) if not n.is_ground else n.LC)
        den = dom.to_sympy(self.delta.evaluate(pairs) if not self.delta.is_ground else self.delta.LC)
        return num / den**k

    def rank_at(self, lines, vals) -> int:
        """Exact rank of a matrix of elements (a list of rows, or of columns) at a point from :meth:`point`."""
        return sp.Matrix([[self.evaluate(e, vals) for e in line] for line in lines]).rank()

    # ------------------------------------------------------------------ determinants and factors

    def determinant(self, M) -> tuple:
        """Determinant of a square matrix of elements.

        Each column is brought to the largest power of ``Delta`` in it, so
        the determinant is a polynomial over ``Delta`` to the sum of those
        powers, computed in the polynomial ring without any division.

        Parameters
        ----------
        M : list of k lists of k elements
            Row by row.

        Returns
        -------
        numerator : PolyElement
        k : int
            ``det M = numerator / Delta^k`` (not reduced: ``numerator`` may
            still contain factors of ``Delta``).
        """
        from sympy.polys.matrices import DomainMatrix

        n = len(M)
        K = [max((M[i][j][1] for i in range(n) if M[i][j][0]), default=0) for j in range(n)]
        rows = [[M[i][j][0] * self.delta_power(K[j] - M[i][j][1]) if M[i][j][0] else self.ring.zero
                 for j in range(n)] for i in range(n)]
        return DomainMatrix(rows, (n, n), self.ring.to_domain()).det(), sum(K)

    def factor_list(self, p) -> tuple:
        """Numeric content and monic irreducible factors of a ring polynomial.

        Parameters
        ----------
        p : PolyElement

        Returns
        -------
        content : sympy.Rational
        factors : list of (sympy.Expr, int)
            Monic factors as expressions in the coordinates and sin/cos of
            the angles, with multiplicity, sorted canonically; ``p`` is
            ``content * prod(factor**multiplicity)`` as a ring polynomial.
        """
        c, facs = p.factor_list()
        out = []
        for f_, m_ in facs:
            lc = f_.LC
            c *= lc**m_
            out.append((self.as_expr(f_.monic()), m_))
        out.sort(key=lambda fm: sp.default_sort_key(fm[0]))
        return self.ring.domain.to_sympy(c), out
