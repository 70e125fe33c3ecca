"""Rank of symbolic matrices: exact generic rank, full-rank minors and where the rank can drop.

The structural properties of a nonlinear system are rank conditions on
symbolic matrices: the observability codistribution ``dO``
(:mod:`dynagen.symbolic.observability`) and the accessibility matrix ``Q``
or distribution (:mod:`dynagen.symbolic.accessibility`) must have rank
``n``, the state dimension. This module decides such ranks for any matrix
whose entries are polynomial or rational in symbols and in sin/cos of
symbols, in two ways that back each other up:

* :func:`generic_rank`: the exact rank at random rational points
  (:class:`RationalEvaluator`), a lower bound that is the generic rank up to
  a stated Schwartz-Zippel failure probability (:func:`matrix_degree_bound`);
* :func:`full_rank_minors`: ``n x n`` submatrices of generic rank ``n`` with
  factored determinants, after pivoting out unit rows and columns as the
  slides do with their ``(I 0)`` blocks (:func:`pivot_reduce`);
  :func:`singular_set` collects where they all vanish and
  :func:`rank_conditions` repeats the search on the special cases a user
  names.

The rank a condition asks for, the *target*, is the state dimension
``n = len(x)`` unless a call says otherwise (``target=``), never the shape of
the matrix: ``dO`` has ``n`` columns and any number of rows, ``Q`` and the
bracket matrices ``n`` rows and any number of columns, and one with fewer
than ``n`` rows (``dO``) or columns (``Q``) fails the condition, however
"full" its rank is for its shape. Every verdict (:attr:`GenericRank.full`,
:attr:`CaseAnalysis.full`, the minors' size) is read against the target the
result carries.

Symbolic cost guides the implementation: on matrices of the ball-and-plate
size ``Matrix.rank()`` and the Bareiss determinant of sympy expressions do
not finish while the Berkowitz determinant is quick, and ``simplify`` is far
slower than ``factor``. So ranks come from
exact numbers, determinants are Berkowitz (run on sparse polynomials in
``QQ[symbols, sin, cos]``), factors come from ``factor_list`` (only the
monomial content for determinants of more than ``factor_max_terms`` terms),
and nothing here calls ``simplify``.

Every result is deterministic: rows, columns and factors are put in a
canonical order, never taken from a set's iteration order, and the random
points derive from ``seed`` and the symbols' ``srepr``.

A matrix argument may be a ``sympy.Matrix`` or a labelled result: any object
with a ``matrix`` attribute, whose ``row_labels`` and ``column_labels`` (when
present) name the rows and columns in reports, as
:class:`~dynagen.symbolic.observability.Codistribution`,
:class:`~dynagen.symbolic.accessibility.AccessibilityMatrix` and
:class:`~dynagen.symbolic.accessibility.AccessibilityDistribution` do.
"""

from __future__ import annotations

import itertools
import random
from dataclasses import dataclass
from fractions import Fraction
from typing import Mapping, Sequence

import sympy as sp

__all__ = [
    "SAMPLE_SIZE",
    "RationalEvaluator",
    "matrix_degree_bound",
    "GenericRank",
    "generic_rank",
    "pivot_reduce",
    "pivot_determinant",
    "Minor",
    "full_rank_minors",
    "SingularSet",
    "singular_set",
    "CaseAnalysis",
    "RankConditions",
    "rank_conditions",
]

# Sample points are a/1024 with |a| <= 2**19: 2**20 + 1 values per coordinate.
# A large set keeps the Schwartz-Zippel bound deg/N small; the exact
# arithmetic copes with the resulting big integers.
_SAMPLE_HALF_WIDTH = 2**19
_SAMPLE_DENOMINATOR = 2**10
#: Number of values each sampled variable is drawn from.
SAMPLE_SIZE = 2 * _SAMPLE_HALF_WIDTH + 1

_TRIG = (sp.sin, sp.cos)


def _is_zero(e) -> bool:
    return e == 0


def _is_const(e) -> bool:
    return isinstance(e, sp.Expr) and e.is_number


def _sorted_symbols(symbols, first: Sequence[sp.Symbol] = ()) -> list[sp.Symbol]:
    """``first`` in its given order, then the rest sorted by name."""
    first = [s for s in first if s in symbols]
    rest = sorted((s for s in symbols if s not in first), key=sp.default_sort_key)
    return list(first) + rest


def _fmt_factor(e) -> str:
    return sp.sstr(e)


# ---------------------------------------------------------------------------
# 1. exact evaluation and generic rank at random rational points
# ---------------------------------------------------------------------------


class RationalEvaluator:
    """Exact evaluation of expressions at seeded random rational points.

    Each symbol gets a value a/1024 drawn from its own stream, seeded by
    ``(seed, trial, attempt, srepr(symbol))``, so the same symbol has the
    same value wherever it occurs and adding expressions later never moves
    earlier values. An angle ``s`` inside ``sin``/``cos`` is given a rational
    ``t`` and ``sin s = 2t/(1+t^2)``, ``cos s = (1-t^2)/(1+t^2)``; a polynomial
    occurrence of ``s`` gets an independent rational. That is exact: ``s``,
    ``sin s``, ``cos s`` satisfy no polynomial relation other than
    ``sin^2 + cos^2 = 1`` (``s`` and ``exp(i s)`` are algebraically
    independent), so a polynomial in them vanishes identically along the true
    curve iff it vanishes on the whole cylinder the samples come from.

    Parameters
    ----------
    x : sequence of symbols
        Coordinates.
    params : sequence of symbols, optional
        Parameters; they are sampled like every other free symbol.
    fixed : mapping symbol -> number, optional
        Values substituted before sampling; floats are read as the decimal
        they print as, exact irrationals (``pi/2`` for an angle) are allowed
        where sin/cos turn them rational.
    seed : int, optional
        Seed of every sample stream.
    """

    def __init__(self, x, params=(), fixed=None, seed=0):
        self.x = list(x)
        self.params = list(params)
        self.fixed = {sp.sympify(k): _as_exact(v) for k, v in (fixed or {}).items()}
        self.seed = seed

    def prepare(self, e):
        """``e`` with the fixed values substituted, checked to evaluate exactly.

        Floats become the decimals they print as, ``tan`` becomes
        ``sin / cos`` and sin/cos of compound arguments are expanded.

        Raises
        ------
        ValueError
            If ``e`` has other functions, non-integer powers or irrational
            constants left.
        """
        e = sp.sympify(e)
        if self.fixed:
            e = e.xreplace(self.fixed)
        floats = e.atoms(sp.Float)
        if floats:
            # a float coefficient is taken as the decimal it prints as (9.81 -> 981/100)
            e = e.xreplace({c: sp.Rational(str(c)) for c in floats})
        trig_funcs = e.atoms(sp.Function)
        if trig_funcs:
            rewrite = {}
            for a in trig_funcs:
                if isinstance(a, sp.tan):
                    rewrite[a] = sp.sin(a.args[0]) / sp.cos(a.args[0])
            if rewrite:
                e = e.xreplace(rewrite)
            if any(isinstance(a, _TRIG) and not a.args[0].is_Symbol for a in e.atoms(sp.Function)):
                e = sp.expand_trig(e)
            for a in e.atoms(sp.Function):
                if not isinstance(a, _TRIG) or not a.args[0].is_Symbol:
                    raise ValueError(
                        f"cannot evaluate {a} exactly at rational points: only polynomials and rational "
                        "functions of the symbols and of sin/cos of symbols are supported"
                    )
        for p in e.atoms(sp.Pow):
            if not p.exp.is_Integer:
                raise ValueError(f"cannot evaluate {p} exactly at rational points (non-integer power)")
        for c in e.atoms(sp.NumberSymbol):
            raise ValueError(f"constant {c} is not rational; fix it with a Rational or make it a symbol")
        return e

    def _value(self, trial, attempt, kind, s) -> sp.Rational:
        rng = random.Random(f"{self.seed}/{trial}/{attempt}/{kind}/{sp.srepr(s)}")
        a = rng.randint(-_SAMPLE_HALF_WIDTH, _SAMPLE_HALF_WIDTH)
        if kind == "sym" and s.is_nonnegative:
            # same number of values, so the same bound, but respecting the
            # sign the symbol was declared with
            a += _SAMPLE_HALF_WIDTH + 1
        return sp.Rational(a, _SAMPLE_DENOMINATOR)

    def point(self, exprs, trial, attempt) -> dict:
        """Substitution of rationals for the symbols and sin/cos atoms of ``exprs`` at one point."""
        sub = {}
        for e in exprs:
            for a in e.atoms(*_TRIG):
                s = a.args[0]
                if a in sub:
                    continue
                t = self._value(trial, attempt, "angle", s)
                sub[sp.sin(s)] = 2 * t / (1 + t**2)
                sub[sp.cos(s)] = (1 - t**2) / (1 + t**2)
            for s in e.free_symbols:
                if s not in sub:
                    sub[s] = self._value(trial, attempt, "sym", s)
        return sub

    def evaluate(self, exprs, trial, attempt):
        """Fractions for ``exprs``, or None where an entry is undefined."""
        sub = self.point(exprs, trial, attempt)
        out = []
        for e in exprs:
            # xreplace matches sin(s) before descending to s, which is what
            # keeps the angle's two roles apart
            v = e.xreplace(sub)
            if not v.is_Rational:
                if v.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
                    return None
                raise ValueError(f"evaluation left a non-rational value {v}")
            out.append(Fraction(int(v.p), int(v.q)))
        return out

    def evaluate_matrix(self, rows, trial, max_attempts=20):
        """Fractions for a matrix of prepared entries, redrawing points where an entry is undefined.

        Returns
        -------
        values : list of list of Fraction
        attempt : int
            The attempt whose point was used.
        """
        flat = [e for r in rows for e in r]
        ncol = len(rows[0]) if rows else 0
        for attempt in range(max_attempts):
            vals = self.evaluate(flat, trial, attempt)
            if vals is not None:
                return [vals[i * ncol:(i + 1) * ncol] for i in range(len(rows))], attempt
        raise ValueError("could not find a point where every entry is defined")

    def rank_of_columns(self, columns, trials):
        """Rank of ``columns`` (lists of prepared entries) and the per-decision bound."""
        rows = [list(r) for r in zip(*columns)]
        rank, bound, _ = _rank_trials(self, rows, trials)
        return rank, bound


def _as_exact(v) -> sp.Expr:
    """A fixed value as an exact number; floats are read as the decimal they print as."""
    if isinstance(v, float):
        return sp.Rational(repr(v))
    # an exact irrational (pi/2 for an angle) is allowed: sin/cos of it may
    # still evaluate to rationals, and prepare() rejects what is left over
    return sp.sympify(v)


def _rank_fractions(rows: list[list[Fraction]]) -> int:
    m = [list(r) for r in rows]
    rank = 0
    ncols = len(m[0]) if m else 0
    for c in range(ncols):
        piv = next((r for r in range(rank, len(m)) if m[r][c] != 0), None)
        if piv is None:
            continue
        m[rank], m[piv] = m[piv], m[rank]
        p = m[rank][c]
        for r in range(rank + 1, len(m)):
            if m[r][c] != 0:
                q = m[r][c] / p
                m[r] = [a - q * b for a, b in zip(m[r], m[rank])]
        rank += 1
    return rank


def _det_fractions(rows: list[list[Fraction]]) -> Fraction:
    m = [list(r) for r in rows]
    n = len(m)
    det = Fraction(1)
    for c in range(n):
        piv = next((r for r in range(c, n) if m[r][c] != 0), None)
        if piv is None:
            return Fraction(0)
        if piv != c:
            m[c], m[piv] = m[piv], m[c]
            det = -det
        p = m[c][c]
        det *= p
        for r in range(c + 1, n):
            if m[r][c] != 0:
                q = m[r][c] / p
                m[r] = [a - q * b for a, b in zip(m[r], m[c])]
    return det


# -- degree bound ------------------------------------------------------------


def _degree(e, memo) -> tuple[int, dict, dict]:
    """Bound the rational function ``e`` in the sampled variables.

    Returns ``(numerator degree, {denominator factor: exponent}, {factor:
    degree})``: ``e = P / prod d_k^{e_k}`` with ``deg P`` at most the first
    number. The sampled variables are the symbols and, for each angle ``s``,
    its ``t``; ``sin s = 2t/(1+t^2)``, ``cos s = (1-t^2)/(1+t^2)`` give the
    denominator factor ``1 + t_s^2`` of degree 2.
    """
    if e in memo:
        return memo[e]
    if e.is_Number:
        out = (0, {}, {})
    elif e.is_Symbol:
        out = (1, {}, {})
    elif isinstance(e, _TRIG):
        key = ("t", e.args[0])
        out = (1 if isinstance(e, sp.sin) else 2, {key: 1}, {key: 2})
    elif e.is_Add or e.is_Mul:
        parts = [_degree(a, memo) for a in e.args]
        degs: dict = {}
        for _, _, d in parts:
            degs.update(d)
        if e.is_Mul:
            num = sum(p[0] for p in parts)
            den: dict = {}
            for _, d, _ in parts:
                for k, v in d.items():
                    den[k] = den.get(k, 0) + v
        else:
            den = {}
            for _, d, _ in parts:
                for k, v in d.items():
                    den[k] = max(den.get(k, 0), v)
            # over the common denominator each term gains the factors it lacks
            num = max(p[0] + sum((den[k] - p[1].get(k, 0)) * degs[k] for k in den) for p in parts)
        out = (num, den, degs)
    elif e.is_Pow and e.exp.is_Integer:
        nb, db, gb = _degree(e.base, memo)
        k = int(e.exp)
        if k >= 0:
            out = (k * nb, {f: k * v for f, v in db.items()}, gb)
        else:
            k = -k
            key = ("d", e.base)
            gb = dict(gb)
            gb[key] = nb
            out = (k * sum(v * gb[f] for f, v in db.items()), {key: k}, gb)
    else:
        raise ValueError(f"no degree bound for {e}")
    memo[e] = out
    return out


def matrix_degree_bound(rows, r: int) -> tuple[int, int]:
    """Degree bounds for an ``r x r`` minor numerator and for all denominators.

    Scaling row ``i`` by the least common multiple of its denominators makes
    the row polynomial, of degree ``delta_i``; any minor of the scaled matrix
    then has degree at most the sum of its rows' ``delta``. The same holds
    column-wise, and the smaller of the two bounds is used. Degrees are in
    the sampled variables of :class:`RationalEvaluator`: the symbols and, for
    each angle ``s``, the circle parameter ``t`` (``sin s = 2t/(1+t^2)``,
    ``cos s = (1-t^2)/(1+t^2)``).

    Parameters
    ----------
    rows : list of list of sympy.Expr
        The matrix, row by row (entries as :meth:`RationalEvaluator.prepare`
        leaves them).
    r : int
        Size of the minors.

    Returns
    -------
    numerator_degree : int
        Bound on the degree of the numerator of any ``r x r`` minor after
        clearing row (or column) denominators.
    denominator_degree : int
        Degree of the product of all distinct denominator factors (points
        where it vanishes are redrawn).
    """
    memo: dict = {}
    info = [[_degree(e, memo) for e in row] for row in rows]

    def line_degrees(lines):
        out = []
        for line in lines:
            den: dict = {}
            degs: dict = {}
            for _, d, g in line:
                degs.update(g)
                for k, v in d.items():
                    den[k] = max(den.get(k, 0), v)
            out.append(max((n + sum((den[k] - d.get(k, 0)) * degs[k] for k in den) for n, d, _ in line), default=0))
        return out

    by_rows = sorted(line_degrees(info), reverse=True)[:r]
    by_cols = sorted(line_degrees([list(c) for c in zip(*info)]), reverse=True)[:r] if info else []
    den: dict = {}
    degs: dict = {}
    for row in info:
        for _, d, g in row:
            degs.update(g)
            for k, v in d.items():
                den[k] = max(den.get(k, 0), v)
    return min(sum(by_rows), sum(by_cols)), sum(v * degs[k] for k, v in den.items())


def _rank_trials(ev: RationalEvaluator, rows, trials: int):
    """Max rank over ``trials`` points; per-trial failure bound; ranks seen."""
    nrows = len(rows)
    ncols = len(rows[0]) if rows else 0
    full = min(nrows, ncols)
    ranks = []
    for t in range(max(trials, 1)):
        vals, _ = ev.evaluate_matrix(rows, t) if full else ([], 0)
        ranks.append(_rank_fractions(vals) if full else 0)
        if ranks[-1] == full:
            break
    rank = max(ranks)
    if rank == full:
        return rank, Fraction(0), ranks
    deg, den = matrix_degree_bound(rows, full)
    per_trial = Fraction(deg, max(SAMPLE_SIZE - den, 1))
    return rank, min(per_trial ** len(ranks), Fraction(1)), ranks


def _target_of(M, x, target) -> int:
    """The rank target of a call: ``target`` if given, else ``n = len(x)``.

    A labelled result (:class:`~dynagen.symbolic.observability.Codistribution`,
    :class:`~dynagen.symbolic.accessibility.AccessibilityMatrix`, ...) knows its
    state dimension ``n``; a target other than that is refused, since every
    verdict on such a result is a rank-``n`` condition.
    """
    n = len(list(x))
    target = n if target is None else target
    if isinstance(target, bool) or int(target) != target or target < 0:
        raise ValueError(f"the rank target must be a nonnegative integer, got {target!r}")
    target = int(target)
    own = getattr(M, "n", None) if hasattr(M, "matrix") else None
    if own is not None and own != target:
        raise ValueError(f"the rank condition on this result is rank n = {own} (its coordinates); "
                         f"a target of {target} was asked for")
    return target


def _lines_note(shape, target) -> str:
    """Why a matrix with fewer than ``target`` rows or columns cannot reach rank ``target``, or ``""``."""
    rows, cols = shape
    if min(rows, cols) >= target:
        return ""
    if rows < target:
        what = f"{rows} row" + ("" if rows == 1 else "s")
    else:
        what = f"{cols} column" + ("" if cols == 1 else "s")
    return f"{what}, fewer than n = {target}: no {target} x {target} minor exists"


@dataclass(frozen=True, eq=False)
class GenericRank:
    """Rank of a symbolic matrix at random exact points, its error bound, and the rank it is held to.

    The verdict :attr:`full` compares :attr:`rank` with :attr:`target`, the
    rank the condition asks for (the state dimension ``n`` for ``dO``, ``Q``
    and bracket matrices), never with the matrix's shape: a ``1 x 3``
    codistribution of rank 1 is not "full" for ``n = 3``.

    Attributes
    ----------
    rank : int
        Largest rank seen; a certain lower bound of the generic rank.
    target : int
        The rank the condition asks for: ``n = len(x)`` unless
        :func:`generic_rank` was given another ``target``. ``rank`` never
        exceeds it (a matrix with ``n`` rows or ``n`` columns has rank at
        most ``n``; :func:`generic_rank` refuses a target below the rank).
    shape : tuple of int
    ranks_per_trial : tuple of int
    failure_bound : float
        Upper bound on the probability that the generic rank exceeds ``rank``
        (0 when ``rank`` is ``min(shape)``: a nonzero minor at a point is a proof).
    degree_bound : int
        Bound on the degree of a cleared maximal minor in the sampled variables.
    denominator_degree : int
        Degree bound of the product of denominators (points where it vanishes
        are redrawn).
    sample_size : int
        Number of values each sampled variable is drawn from.
    sampled : tuple of str
        Symbols given random values.
    angles : tuple of str
        Symbols whose sin/cos were sampled through ``t -> (2t, 1-t^2)/(1+t^2)``.
    fixed : tuple of (str, str)
        Values fixed by the caller.
    explanation : str
    """

    rank: int
    target: int
    shape: tuple
    ranks_per_trial: tuple
    failure_bound: float
    degree_bound: int
    denominator_degree: int
    sample_size: int
    sampled: tuple
    angles: tuple
    fixed: tuple
    explanation: str

    def __post_init__(self):
        if self.rank > self.target:
            raise ValueError(
                f"rank {self.rank} of a {self.shape[0]} x {self.shape[1]} matrix exceeds the target {self.target}: "
                "the target (default n = len(x)) bounds the rank only for a matrix with n rows or n columns; "
                "pass target= for another matrix"
            )

    @property
    def full(self) -> bool:
        """The rank condition ``rank == target`` holds (generically)."""
        return self.rank == self.target

    @property
    def too_few_lines(self) -> bool:
        """The matrix has fewer than ``target`` rows or columns: the condition fails for its shape alone."""
        return min(self.shape) < self.target

    def __int__(self) -> int:
        return self.rank

    def verdict(self) -> str:
        """The rank condition in words, e.g. ``"rank 1 of n = 3: the rank condition fails (1 row, ...)"``."""
        head = f"rank {self.rank} of n = {self.target}: the rank condition "
        if self.full:
            return head + "holds"
        note = _lines_note(self.shape, self.target)
        if note:
            return head + f"fails ({note})"
        return head + f"fails generically (failure probability <= {self.failure_bound:.3g})"

    def summary(self) -> str:
        return (f"generic rank {self.rank} of a {self.shape[0]} x {self.shape[1]} matrix; {self.verdict()}\n"
                f"{self.explanation}")


def generic_rank(
    M,
    x: Sequence[sp.Symbol],
    params: Sequence[sp.Symbol] = (),
    *,
    target: int | None = None,
    fixed: Mapping | None = None,
    trials: int = 3,
    seed: int = 0,
) -> GenericRank:
    """Generic rank of ``M(x, params)`` by exact rank at random rational points, held to a target rank.

    Every free symbol (``x``, ``params`` and any other) not in ``fixed`` gets
    an independent value ``a/1024`` from ``2**20 + 1`` consecutive integers
    ``a`` (centred on 0, or positive for a symbol declared nonnegative); angles inside sin/cos
    go through the rational parametrisation of the circle (see
    :class:`RationalEvaluator`), so each evaluation is exact rational arithmetic and the
    rank at the point is exact. The rank at a point never exceeds the generic
    rank, so the result is a certain lower bound. It falls short only if a
    fixed nonzero maximal minor vanishes at every sampled point: by
    Schwartz-Zippel that has probability at most ``(D / (N - D_den))^T``,
    with ``D`` the degree bound of that minor's cleared numerator, ``D_den``
    that of the denominators (points where they vanish are redrawn), ``N``
    the sample size and ``T`` the trials used.

    The verdict :attr:`GenericRank.full` is ``rank == target``. A matrix with
    fewer than ``target`` rows or columns fails it whatever its rank.

    Parameters
    ----------
    M : sympy.Matrix, or a result with a ``matrix`` attribute
        Entries polynomial or rational in the symbols and in sin/cos/tan of
        symbols (``expand_trig`` is applied to other arguments). ``dO`` has
        ``n`` columns, ``Q`` and bracket matrices ``n`` rows.
    x : sequence of n symbols
        Coordinates (listed first in the report); ``n = len(x)`` is the
        default target.
    params : sequence of symbols, optional
        Parameters sampled like ``x``; unlisted free symbols are sampled too.
    target : int, optional
        The rank the condition asks for, default ``n = len(x)``. For a bare
        matrix unrelated to a state (whose rank may exceed ``len(x)``) pass
        the rank in question, e.g. ``min(M.shape)`` for "full rank". A
        labelled result's own ``n`` cannot be overridden.
    fixed : mapping symbol -> number, optional
        Values held fixed, e.g. ``{g: Rational(981, 100)}``; floats are read
        as the decimal they print as.
    trials : int, optional
        Number of independent points (stops early at rank ``min(shape)``).
    seed : int, optional

    Returns
    -------
    GenericRank

    Raises
    ------
    ValueError
        If the rank found exceeds ``target`` (the target is not the one the
        matrix's rank is bounded by).

    Examples
    --------
    >>> import sympy as sp
    >>> x1, x2, x3 = x = sp.symbols("x1:4")
    >>> r = generic_rank(sp.Matrix([[0, 0, 1]]), x)   # dO of x1' = x2, x2' = x3, x3' = u, y = x3
    >>> r.rank, r.target, r.full
    (1, 3, False)
    """
    target = _target_of(M, x, target)
    M = _as_matrix(M)
    ev = RationalEvaluator(x, params, fixed, seed)
    rows = [[ev.prepare(M[i, j]) for j in range(M.shape[1])] for i in range(M.shape[0])]
    rank, bound, ranks = _rank_trials(ev, rows, trials)
    syms = set().union(*[e.free_symbols for r in rows for e in r]) if rows else set()
    angles = set().union(*[{a.args[0] for a in e.atoms(*_TRIG)} for r in rows for e in r]) if rows else set()
    sampled = _sorted_symbols(syms, list(x) + list(params))
    full = min(M.shape)
    if full == 0:
        deg, den = 0, 0
        why = "empty matrix: rank 0"
    elif rank == full:
        deg, den = 0, 0
        why = (
            f"the exact rank at a rational point is {rank} = min(shape), "
            "a nonzero minor, so the rank is certain"
        )
    else:
        deg, den = matrix_degree_bound(rows, full)
        why = (
            f"exact rank {rank} at {len(ranks)} random rational point(s) (ranks {ranks}); the generic rank is "
            f"larger only if a nonzero {rank + 1}x{rank + 1} minor vanished at all of them: probability "
            f"<= ({deg} / ({SAMPLE_SIZE} - {den}))^{len(ranks)} = {float(bound):.3g} "
            "(Schwartz-Zippel; degree bound of the row- or column-cleared minor numerator)"
        )
    if ev.fixed:
        why += "; fixed " + ", ".join(f"{k} = {v}" for k, v in sorted(ev.fixed.items(), key=lambda kv: sp.default_sort_key(kv[0])))
    if angles:
        why += "; angles " + ", ".join(str(s) for s in _sorted_symbols(angles, x)) + " sampled via t -> ((1-t^2)/(1+t^2), 2t/(1+t^2))"
    return GenericRank(
        rank=rank,
        target=target,
        shape=tuple(M.shape),
        ranks_per_trial=tuple(ranks),
        failure_bound=float(bound),
        degree_bound=deg,
        denominator_degree=den,
        sample_size=SAMPLE_SIZE,
        sampled=tuple(str(s) for s in sampled),
        angles=tuple(str(s) for s in _sorted_symbols(angles, x)),
        fixed=tuple(sorted((str(k), str(v)) for k, v in ev.fixed.items())),
        explanation=why,
    )


def _as_matrix(M) -> sp.Matrix:
    if hasattr(M, "matrix"):
        M = M.matrix
    return sp.Matrix(M)


# ---------------------------------------------------------------------------
# 2. pivot reduction, minors and singular sets
# ---------------------------------------------------------------------------


def _single_nonzero(entries) -> int | None:
    idx = [k for k, e in enumerate(entries) if not _is_zero(e)]
    return idx[0] if len(idx) == 1 else None


def pivot_reduce(A, *, constant_only: bool = False):
    """Laplace-expand a square matrix along rows and columns with one nonzero entry.

    A row (or column) whose only nonzero entry is ``a_ij`` gives
    ``det A = (-1)^(i+j) a_ij det A_ij``; repeating this removes the unit
    blocks of the slides' ``(I 0)`` structure exactly.

    Parameters
    ----------
    A : sympy.Matrix, shape (k, k)
    constant_only : bool, optional
        Pivot only on constant entries.

    Returns
    -------
    coefficient : sympy.Expr
        Product of signs and pivot entries.
    pivots : list of (int, int, sympy.Expr)
        Original (row, column, entry) of each pivot, in the order taken.
    block : sympy.Matrix
        What is left; ``det A = coefficient * det(block)``.
    rows, cols : list of int
        Original indices of the rows and columns of ``block``.
    """
    A = sp.Matrix(A)
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"pivot_reduce needs a square matrix, got {A.shape}")
    rows, cols = list(range(A.shape[0])), list(range(A.shape[1]))
    coeff = sp.S.One
    pivots = []
    while rows:
        found = None
        for i, r in enumerate(rows):
            j = _single_nonzero([A[r, c] for c in cols])
            if j is not None and (not constant_only or _is_const(A[r, cols[j]])):
                found = (i, j)
                break
        if found is None:
            for j, c in enumerate(cols):
                i = _single_nonzero([A[r, c] for r in rows])
                if i is not None and (not constant_only or _is_const(A[rows[i], c])):
                    found = (i, j)
                    break
        if found is None:
            if any(all(_is_zero(A[r, c]) for c in cols) for r in rows):
                return sp.S.Zero, pivots, sp.zeros(0, 0), [], []
            break
        i, j = found
        entry = A[rows[i], cols[j]]
        coeff *= (-1) ** (i + j) * entry
        pivots.append((rows[i], cols[j], entry))
        del rows[i]
        del cols[j]
    block = A.extract(rows, cols) if rows else sp.zeros(0, 0)
    return coeff, pivots, block, rows, cols


def pivot_determinant(A) -> sp.Expr:
    """Determinant by unit pivoting, then Berkowitz on the remaining block.

    Parameters
    ----------
    A : sympy.Matrix, shape (k, k)

    Returns
    -------
    sympy.Expr
        Equal to ``A.det(method="berkowitz")`` as a symbolic identity, usually
        far smaller since the pivots never enter the block.
    """
    coeff, _, block, _, _ = pivot_reduce(A)
    if coeff == 0:
        return sp.S.Zero
    return coeff * (block.det(method="berkowitz") if block.shape[0] else sp.S.One)


def _term_count(e) -> int:
    return len(sp.Add.make_args(e))


def _reduce_circle(P: sp.Poly, which: str) -> sp.Poly:
    """Rewrite ``cos^2 -> 1 - sin^2`` (``which="cos"``) or the converse in ``P``.

    Works on the monomials of ``P`` directly; the result has degree < 2 in
    the reduced function of every angle, the normal form modulo the ideal
    ``(sin^2 + cos^2 - 1)``.
    """
    gens = list(P.gens)
    pos = {gen: k for k, gen in enumerate(gens)}
    pairs = []
    for gen in gens:
        if isinstance(gen, sp.sin) and sp.cos(gen.args[0]) in pos:
            ks, kc = pos[gen], pos[sp.cos(gen.args[0])]
            pairs.append((kc, ks) if which == "cos" else (ks, kc))
    if not pairs:
        return P
    terms = dict(P.terms())
    for kr, ko in pairs:
        out: dict = {}
        for monom, coeff in terms.items():
            e = monom[kr]
            if e < 2:
                out[monom] = out.get(monom, 0) + coeff
                continue
            q, r = divmod(e, 2)
            for j in range(q + 1):
                m = list(monom)
                m[kr] = r
                m[ko] += 2 * j
                m = tuple(m)
                out[m] = out.get(m, 0) + coeff * sp.binomial(q, j) * (-1) ** j
        terms = {m: c for m, c in out.items() if c != 0}
    return sp.Poly.from_dict(terms, *gens, domain=P.domain) if terms else sp.Poly(0, *gens, domain=P.domain)


def _trig_normal_poly(P: sp.Poly) -> sp.Poly:
    """``P`` in its fewest-term form modulo ``sin^2 + cos^2 = 1``.

    Reducing is only done when it shortens the polynomial, so a clean
    ``cos(a)**2`` is not turned into ``1 - sin(a)**2``, while a determinant
    that hides ``sin^2 + cos^2`` collapses.
    """
    best = P
    if any(isinstance(gen, sp.sin) for gen in P.gens) and any(isinstance(gen, sp.cos) for gen in P.gens):
        for which in ("cos", "sin"):
            cand = _reduce_circle(P, which)
            if len(cand.terms()) < len(best.terms()):
                best = cand
    return best


def _factor_poly(P: sp.Poly, max_terms: int):
    """(coefficient, [(factor expr, multiplicity)], fully factored?) of a nonzero ``P``."""
    if len(P.terms()) <= max_terms:
        c, facs = P.factor_list()
        return sp.sympify(c), [(f.as_expr(), m) for f, m in facs], True
    # too big to factor quickly: take out the monomial and numeric content only
    monom, rest = P.terms_gcd()
    c, rest = rest.primitive()
    facs = [(gen, e) for gen, e in zip(P.gens, monom) if e]
    if rest.is_ground:
        c *= rest.LC()
    else:
        if rest.LC() < 0:
            c, rest = -c, -rest
        facs.append((rest.as_expr(), 1))
    return sp.sympify(c), facs, False


def _poly_gens(exprs) -> list:
    gens = set()
    for e in exprs:
        gens |= e.free_symbols | e.atoms(sp.Function)
    return sorted(gens, key=sp.default_sort_key)


def _to_poly(e, gens=None):
    """``e`` as a Poly, or a sympy number when it is constant."""
    e = sp.sympify(e)
    if e.is_number:
        return e
    return sp.Poly(e, *(gens or _poly_gens([e])))


def _block_det(block: sp.Matrix):
    """Determinant of ``block`` as (numerator, denominator), each a Poly or a number.

    The Berkowitz (division-free) characteristic polynomial is computed in the
    polynomial ring ``QQ[symbols, sin, cos, ...]`` (its fraction field if an
    entry has a denominator): the same algorithm as ``det(method="berkowitz")``
    but on sparse polynomials, which avoids expanding a nested expression
    afterwards and is much faster here.
    """
    from sympy.polys.matrices import DomainMatrix
    from sympy.polys.polyerrors import CoercionFailed

    n = block.shape[0]
    if n == 0:
        return sp.S.One, sp.S.One
    entries = list(block)
    gens = _poly_gens(entries)
    if not gens:
        return sp.sympify(block.det(method="berkowitz")), sp.S.One
    for K in (sp.QQ[tuple(gens)], sp.QQ.frac_field(*gens)):
        try:
            rows = [[K.from_sympy(block[i, j]) for j in range(n)] for i in range(n)]
        except CoercionFailed:
            continue
        d = DomainMatrix(rows, (n, n), K).charpoly()[-1]
        if n % 2:
            d = -d
        if K.is_PolynomialRing:
            num, den = d, None
        else:
            num, den = d.numer, d.denom

        def as_poly(elem):
            terms = dict(elem.items()) if elem is not None else {}
            if not terms:
                return sp.S.Zero if elem is not None else sp.S.One
            P = sp.Poly.from_dict(terms, *gens, domain=sp.QQ)
            return P.LC() if P.is_ground else P

        return as_poly(num), as_poly(den)
    # entries outside QQ(gens) (say sqrt(2)): plain Berkowitz on expressions
    num, den = sp.fraction(sp.together(block.det(method="berkowitz")))
    return _to_poly(num), _to_poly(den)


def _factorize(pieces, x, max_terms: int = 100):
    """Factor a product of polynomial pieces.

    Parameters
    ----------
    pieces : list of (Poly or number, int)
        Factors with exponent +1 (numerator) or -1 (denominator).

    Returns
    -------
    (coefficient, state factors, parameter factors, poles, fully factored)
    """
    xs = set(x)
    coeff = sp.S.One
    acc: dict = {}
    complete = True
    for P, sign in pieces:
        if not isinstance(P, sp.Poly):
            if P == 0:
                return sp.S.Zero, (), (), (), True
            coeff *= sp.sympify(P) ** sign
            continue
        if P.is_zero:
            return sp.S.Zero, (), (), (), True
        c, facs, full = _factor_poly(_trig_normal_poly(P), max_terms)
        complete = complete and full
        coeff *= c**sign
        for fac, mult in facs:
            if fac.is_number:
                coeff *= fac ** (sign * mult)
            else:
                acc[fac] = acc.get(fac, 0) + sign * mult
    state, param, poles = [], [], []
    for fac, mult in acc.items():
        if mult < 0:
            poles.append((fac, -mult))
        elif mult == 0:
            continue
        elif fac.free_symbols & xs:
            state.append((fac, mult))
        else:
            param.append((fac, mult))
    key = lambda fm: sp.default_sort_key(fm[0])  # noqa: E731
    return (
        coeff,
        tuple(sorted(state, key=key)),
        tuple(sorted(param, key=key)),
        tuple(sorted(poles, key=key)),
        complete,
    )


@dataclass(frozen=True, eq=False)
class Minor:
    """A square ``k x k`` submatrix of generic rank ``k`` and its factored determinant.

    :func:`full_rank_minors` finds them of the size of its target, ``n``:
    where one is nonzero, the matrix has rank ``n`` there.

    Attributes
    ----------
    rows, cols : tuple of int
        Indices into the analysed matrix, ascending; the determinant is that
        of ``M.extract(rows, cols)`` in this order.
    row_labels, col_labels : tuple of str
    det : sympy.Expr
        The determinant, factored.
    coefficient : sympy.Expr
        Its numeric coefficient.
    factors : tuple of (sympy.Expr, int)
        Factors depending on the state, with multiplicity: the minor vanishes
        where one of them does.
    parameter_factors : tuple of (sympy.Expr, int)
        Factors in the parameters only (e.g. ``E``, ``g``), assumed nonzero.
    poles : tuple of (sympy.Expr, int)
        Denominator factors (the minor is undefined there, not zero).
    pivots : tuple of (str, str, sympy.Expr)
        ``(row label, column label, entry)`` of the single-entry rows and
        columns expanded out, in the order taken.
    block_rows, block_cols : tuple of str
        Labels of the block left after pivoting (the slides' ``D``).
    fully_factored : bool
        False when the determinant was too large to factor completely and
        only its monomial and numeric content were taken out.
    """

    rows: tuple
    cols: tuple
    row_labels: tuple
    col_labels: tuple
    det: sp.Expr
    coefficient: sp.Expr
    factors: tuple
    parameter_factors: tuple
    poles: tuple
    pivots: tuple
    block_rows: tuple
    block_cols: tuple
    fully_factored: bool

    @property
    def size(self) -> int:
        """``k``: the minor is ``k x k``, so the matrix has rank at least ``k`` where it is nonzero."""
        return len(self.rows)

    @property
    def vanishing_factors(self) -> tuple:
        return tuple(f for f, _ in self.factors)

    def summary(self) -> str:
        lines = [
            f"minor rows {[r + 1 for r in self.rows]} cols {[c + 1 for c in self.cols]}",
            f"  rows: {', '.join(self.row_labels)}",
            f"  cols: {', '.join(self.col_labels)}",
            f"  {len(self.pivots)} pivots; block {len(self.block_rows)}x{len(self.block_cols)}"
            + (f": rows ({', '.join(self.block_rows)}) cols ({', '.join(self.block_cols)})" if self.block_rows else ""),
            f"  det = {sp.sstr(self.det)}",
        ]
        if not self.fully_factored:
            lines.append("  (too large to factor completely: only monomial and numeric content taken out)")
        if self.factors:
            lines.append("  vanishes iff " + " or ".join(f"{_fmt_factor(f)} = 0" for f, _ in self.factors))
        else:
            lines.append("  never vanishes (no state-dependent factor)")
        if self.parameter_factors:
            lines.append("  assuming " + ", ".join(f"{_fmt_factor(f)} != 0" for f, _ in self.parameter_factors))
        if self.poles:
            lines.append("  undefined where " + " or ".join(f"{_fmt_factor(f)} = 0" for f, _ in self.poles))
        return "\n".join(lines)


def _labels_of(M, row_labels, col_labels):
    # a labelled result (Codistribution, AccessibilityMatrix, ...) names its own
    # rows and columns; a bare matrix gets r1.., c1..
    A = _as_matrix(M)
    if row_labels is None:
        row_labels = getattr(M, "row_labels", None) if hasattr(M, "matrix") else None
        if row_labels is None:
            row_labels = tuple(f"r{i + 1}" for i in range(A.shape[0]))
    if col_labels is None:
        col_labels = getattr(M, "column_labels", None) if hasattr(M, "matrix") else None
        if col_labels is None:
            col_labels = tuple(f"c{j + 1}" for j in range(A.shape[1]))
    if len(row_labels) != A.shape[0] or len(col_labels) != A.shape[1]:
        raise ValueError("labels do not match the matrix shape")
    return A, tuple(row_labels), tuple(col_labels)


def _complexity(entries) -> tuple[int, int, int]:
    nz = [e for e in entries if not _is_zero(e)]
    return (len(nz), sum(_term_count(e) for e in nz), sum(sp.count_ops(e) for e in nz))


def _component_branches(comp, angles) -> list[dict] | None:
    """Substitutions putting a point on the component ``{f = 0 for f in comp}``.

    Supported factors: ``sin(s)`` (two branches, ``cos s = +-1``), ``cos(s)``
    (``sin s = +-1``), and factors of degree one in a symbol that is not an
    angle (solved for it). Returns None when a factor is of another kind,
    and drops branches that turn out inconsistent.
    """
    branches: list[dict] = [{}]
    for fac in comp:
        if _term_count(fac) > 12:
            return None  # solving a long factor is not worth it here
        out = []
        for b in branches:
            f2 = sp.expand(fac.xreplace(b)) if b else fac
            if f2 == 0:
                out.append(b)
                continue
            if f2.is_number:
                continue
            if isinstance(f2, _TRIG) and f2.args[0].is_Symbol:
                s = f2.args[0]
                other = sp.cos(s) if isinstance(f2, sp.sin) else sp.sin(s)
                out.extend({**b, f2: sp.S.Zero, other: sign} for sign in (sp.S.One, -sp.S.One))
                continue
            solved = None
            for sym in sorted(f2.free_symbols - set(angles), key=sp.default_sort_key):
                try:
                    P = sp.Poly(f2, sym)
                except sp.PolynomialError:
                    continue
                if P.degree() == 1 and not any(sym in a.free_symbols for a in f2.atoms(sp.Function)):
                    a1, a0 = P.all_coeffs()
                    solved = (sym, sp.expand(-a0 / a1))
                    break
            if solved is None:
                return None
            sym, val = solved
            nb = {k: sp.expand(v.xreplace({sym: val})) for k, v in b.items()}
            nb[sym] = val
            out.append(nb)
        branches = out
    return branches


def full_rank_minors(
    M,
    x: Sequence[sp.Symbol],
    *,
    params: Sequence[sp.Symbol] = (),
    target: int | None = None,
    fixed: Mapping | None = None,
    row_labels: Sequence[str] | None = None,
    col_labels: Sequence[str] | None = None,
    max_minors: int = 4,
    max_determinants: int | None = None,
    pool_extra: int = 6,
    factor_max_terms: int = 100,
    trials: int = 2,
    seed: int = 0,
) -> tuple[Minor, ...]:
    """Simple ``n x n`` submatrices of generic rank ``n``, with factored determinants.

    The size of the minors is the target ``n`` (the state dimension
    ``len(x)`` by default), never read off the matrix's shape. For a matrix
    with ``n`` columns (like ``dO``) rows are selected and all columns kept;
    for one with ``n`` rows (like ``Q``) columns are selected, by working on
    the transpose (``det A^T = det A``). A matrix with fewer than ``n`` rows
    (``dO``) or columns (``Q``) has no such minor, and none is searched for.
    The search, on the tall form:

    1. pivot reduction: a column with a single nonzero entry forces its row
       into every full-rank selection; a row that is a constant multiple of a
       unit vector ``e_j`` can always be chosen (the other rows still span
       the remaining coordinates). Either way the row and column ``j`` are
       deleted and the determinant changes only by the sign and the pivot;
    2. the remaining rows are sorted by simplicity (nonzero entries, terms,
       operations); the first minor is a basis taken greedily from the
       simplest; further candidates are the ``k``-subsets of the simplest
       ``k + pool_extra`` rows, each checked by its exact determinant at
       random rational points;
    3. each next minor is the candidate that stays nonsingular on most of the
       current singular set: for every component made of simple factors
       (a state symbol or linear factor, ``sin s``, ``cos s``) a random point
       on it is drawn and the candidates' determinants evaluated there
       (larger components count first, then simplicity). Where no component
       can be tested that way candidates are taken in order, skipping any
       whose state factors include all of a kept minor's (its zero set would
       contain that minor's).

    A determinant is the pivots times the Berkowitz determinant of the
    remaining block, reduced by ``sin^2 + cos^2 = 1`` when that shortens it,
    then factored.

    Parameters
    ----------
    M : sympy.Matrix, Codistribution, AccessibilityMatrix or AccessibilityDistribution
        Matrix whose rank ``target`` is to be certified; it has ``target``
        columns (minors pick rows) or ``target`` rows (minors pick columns).
    x : sequence of n symbols
        State coordinates; factors free of them are parameter conditions.
    params, target, fixed, trials, seed
        As in :func:`generic_rank`; ``target`` (default ``n = len(x)``) is the
        size of the minors.
    row_labels, col_labels : sequence of str, optional
        Default: from the result object, else ``r1..``, ``c1..``.
    max_minors : int, optional
        Stop after this many kept minors.
    max_determinants : int, optional
        Cap on symbolic determinants computed, default ``2 * max_minors``.
    pool_extra : int, optional
        How many rows beyond the block size enter the subset search.
    factor_max_terms : int, optional
        Determinants with more terms are not factored completely (only their
        monomial and numeric content), since ``factor`` on hundreds of terms
        is slow.

    Returns
    -------
    tuple of Minor
        Each ``target x target``. Empty when ``M`` is not found to have
        generic rank ``target`` (no certificate), in particular when it has
        fewer than ``target`` rows or columns. Stops early when the singular
        set is empty.

    Raises
    ------
    ValueError
        If ``M`` has at least ``target`` rows and columns but neither
        dimension is ``target`` (a minor would have to pick both rows and
        columns; no structural matrix is of that shape).
    """
    target = _target_of(M, x, target)
    A, rlab, clab = _labels_of(M, row_labels, col_labels)
    if min(A.shape) < target:
        return ()  # no target x target minor exists: the rank condition fails for the shape alone
    if target not in A.shape:
        raise ValueError(f"minors of size {target} are taken from a matrix with {target} columns (rows picked) or "
                         f"{target} rows (columns picked); this one is {A.shape[0]} x {A.shape[1]}")
    wide = A.shape[1] != target
    T = A.T if wide else A
    k = T.shape[1]
    max_determinants = 2 * max_minors if max_determinants is None else max_determinants
    ev = RationalEvaluator(x, params, fixed, seed)
    prepared = [[ev.prepare(T[i, j]) for j in range(k)] for i in range(T.shape[0])]
    if k == 0 or T.shape[0] < k:
        return ()
    points = [ev.evaluate_matrix(prepared, t)[0] for t in range(max(trials, 1))]
    if max(_rank_fractions(p) for p in points) < k:
        # a bigger sample could still find full rank; generic_rank reports the bound
        return ()
    angles = {a.args[0] for r in prepared for e in r for a in e.atoms(*_TRIG)}

    # -- 1. pivot reduction on the tall form ----------------------------------
    rows = [i for i in range(T.shape[0]) if any(not _is_zero(T[i, j]) for j in range(k))]
    cols = list(range(k))
    pivot_cells: list[tuple[int, int]] = []
    while cols:
        found = None
        for c in cols:
            nz = [r for r in rows if not _is_zero(T[r, c])]
            if len(nz) == 1:
                found = (nz[0], c)
                break
        if found is None:
            for r in rows:
                j = _single_nonzero([T[r, c] for c in cols])
                if j is not None and _is_const(T[r, cols[j]]):
                    found = (r, cols[j])
                    break
        if found is None:
            break
        r, c = found
        pivot_cells.append((r, c))
        rows.remove(r)
        cols.remove(c)
        # rows left with nothing in the remaining columns cannot help the block
        rows = [i for i in rows if any(not _is_zero(T[i, j]) for j in cols)]
    pivot_rows = [r for r, _ in pivot_cells]
    kb = len(cols)

    def block_det(vals, sel) -> Fraction:
        return _det_fractions([[vals[r][c] for c in cols] for r in sel]) if sel else Fraction(1)

    # -- 2. candidates ----------------------------------------------------------
    scored = sorted(rows, key=lambda r: (_complexity([T[r, c] for c in cols]), r))
    greedy: list[int] = []
    for r in scored:
        if len(greedy) == kb:
            break
        trial_sel = greedy + [r]
        if any(_rank_fractions([[p[q][c] for c in cols] for q in trial_sel]) == len(trial_sel) for p in points):
            greedy.append(r)
    if len(greedy) < kb:
        return ()
    pool = set(scored[: kb + pool_extra]) | set(greedy)
    pool_sorted = [r for r in scored if r in pool]
    candidates = [tuple(greedy)] + [
        sel
        for sel in itertools.combinations(pool_sorted, kb)
        if set(sel) != set(greedy) and any(block_det(p, sel) != 0 for p in points)
    ]

    # -- 3. symbolic determinants ---------------------------------------------
    def symbolic(sel) -> Minor:
        chosen = sorted(pivot_rows + list(sel))
        if wide:
            mrows, mcols = tuple(range(A.shape[0])), tuple(chosen)
        else:
            mrows, mcols = tuple(chosen), tuple(range(A.shape[1]))
        sub = A.extract(list(mrows), list(mcols))
        coeff, piv, block, brows, bcols = pivot_reduce(sub)
        num, den = _block_det(block)
        # pivots and block are factored apart: no need to multiply them out
        sign = sp.sympify(coeff / sp.Mul(*[e for _, _, e in piv])) if coeff != 0 else sp.S.Zero
        # A pivot may be a rational function (1/(m l^2) in an input field): its numerator and denominator are
        # factored apart, the denominator as a pole.
        pieces = [(sign, 1)]
        for _, _, e in piv:
            n_e, d_e = sp.fraction(sp.cancel(sp.sympify(e)))
            pieces += [(_to_poly(n_e), 1), (_to_poly(d_e), -1)]
        pieces += [(num, 1), (den, -1)]
        c, state, param, poles, complete = _factorize(pieces, x, factor_max_terms)
        factored = c * sp.Mul(*[f**m for f, m in param + state]) / sp.Mul(*[f**m for f, m in poles])
        sub_r = [rlab[i] for i in mrows]
        sub_c = [clab[j] for j in mcols]
        return Minor(
            rows=mrows,
            cols=mcols,
            row_labels=tuple(sub_r),
            col_labels=tuple(sub_c),
            det=factored,
            coefficient=c,
            factors=state,
            parameter_factors=param,
            poles=poles,
            pivots=tuple((sub_r[i], sub_c[j], e) for i, j, e in piv),
            block_rows=tuple(sub_r[i] for i in brows),
            block_cols=tuple(sub_c[j] for j in bcols),
            fully_factored=complete,
        )

    needed_rows = sorted(set(pivot_rows) | set(pool_sorted))

    def component_tests(components):
        """Numeric matrices at points on each testable component."""
        tests, untestable = [], False
        for ci, comp in enumerate(components[:24]):
            branches = _component_branches(comp, angles)
            if branches is None:
                untestable = True
                continue
            mats = []
            for bi, b in enumerate(branches):
                sub_rows = [[prepared[r][c].xreplace(b) if b else prepared[r][c] for c in range(k)] for r in needed_rows]
                try:
                    vals, _ = ev.evaluate_matrix(sub_rows, 10_000 + 100 * ci + bi)
                except ValueError:
                    mats = None
                    break
                full_vals = {r: v for r, v in zip(needed_rows, vals)}
                # pivot entries are the same for every candidate; one that
                # vanishes on the component makes every candidate vanish too
                pivots_ok = all(full_vals[r][c] != 0 for r, c in pivot_cells)
                mats.append((full_vals, pivots_ok))
            if mats is None:
                untestable = True
                continue
            tests.append((comp, mats))
        return tests, untestable

    kept: list[Minor] = [symbolic(candidates[0])]
    used = {0}
    tried = 1
    while len(kept) < max_minors and tried < max_determinants and kept[-1].factors:
        sing = singular_set(kept)
        if sing.empty:
            break
        tests, untestable = component_tests(list(sing.components))
        choice = None
        if tests:
            sizes = sorted({len(comp) for comp, _ in tests})
            best_score = None
            for ci, sel in enumerate(candidates):
                if ci in used:
                    continue
                covered = [
                    len(comp)
                    for comp, mats in tests
                    if all(ok and block_det(vals, sel) != 0 for vals, ok in mats)
                ]
                score = tuple(covered.count(sz) for sz in sizes)
                if any(score) and (best_score is None or score > best_score):
                    best_score, choice = score, ci
        if choice is None and (untestable or not tests):
            choice = next((ci for ci in range(len(candidates)) if ci not in used), None)
        if choice is None:
            break
        used.add(choice)
        tried += 1
        m = symbolic(candidates[choice])
        if any(set(o.vanishing_factors) <= set(m.vanishing_factors) for o in kept):
            continue
        kept.append(m)
    return tuple(kept)


@dataclass(frozen=True, eq=False)
class SingularSet:
    """Where every chosen minor vanishes: the only place the rank can drop.

    Attributes
    ----------
    per_minor : tuple of tuple of sympy.Expr
        State factors of each minor (the minor vanishes iff one does).
    components : tuple of tuple of sympy.Expr
        The set as a union of components, each the set where all its factors
        vanish together (one factor from each minor; redundant and
        inconsistent choices such as ``sin s = cos s = 0`` removed).
    parameter_factors : tuple of sympy.Expr
        Parameter-only factors assumed nonzero.
    everywhere : bool
        No minor given: no certificate, the rank may be deficient everywhere.
    size : int or None
        Size ``k`` of the minors (all the same): off the set the rank is at
        least ``k``; None when no minor was given.
    """

    per_minor: tuple
    components: tuple
    parameter_factors: tuple
    everywhere: bool
    size: int | None = None

    @property
    def empty(self) -> bool:
        return not self.everywhere and not self.components

    def as_condition(self):
        """The set as a sympy boolean (``Or`` of ``And`` of ``Eq(factor, 0)``)."""
        if self.everywhere:
            return sp.true
        return sp.Or(*[sp.And(*[sp.Eq(f, 0) for f in comp]) for comp in self.components])

    def summary(self) -> str:
        if self.everywhere:
            return "no full-rank minor: rank not certified anywhere"
        k = f" {self.size}" if self.size is not None else ""
        if not self.components:
            text = f"full rank everywhere (rank{k}: a{k} x{k} minor has no state-dependent factor)"
        else:
            text = f"rank can drop below{k} only where: " + "  or  ".join(
                " and ".join(f"{_fmt_factor(f)} = 0" for f in comp) for comp in self.components
            )
        if self.parameter_factors:
            text += "\n(assuming " + ", ".join(f"{_fmt_factor(f)} != 0" for f in self.parameter_factors) + ")"
        return text


def _inconsistent(comp) -> bool:
    """``sin s = 0`` together with ``cos s = 0`` has no real solution."""
    sins = {f.args[0] for f in comp if isinstance(f, sp.sin)}
    coss = {f.args[0] for f in comp if isinstance(f, sp.cos)}
    return bool(sins & coss)


def singular_set(minors: Sequence[Minor], *, target: int | None = None,
                 max_components: int = 10000) -> SingularSet:
    """Where all ``minors`` vanish together.

    The rank is at least ``k`` wherever one ``k x k`` minor is nonzero, so it
    can drop below ``k`` only on ``intersection_m union_{f in F_m} {f = 0}``;
    distributing gives a union of components, one factor from each minor.
    For the rank condition ``k`` is the state dimension ``n``, the size
    :func:`full_rank_minors` uses.

    Parameters
    ----------
    minors : sequence of Minor
        All of one size ``k``.
    target : int, optional
        The rank condition's ``n``: every minor must then be ``n x n`` (a
        smaller one certifies a smaller rank).
    max_components : int, optional
        Refuse to expand beyond this many choices.

    Returns
    -------
    SingularSet

    Raises
    ------
    ValueError
        If the minors differ in size, or are not ``target x target``.
    """
    minors = list(minors)
    sizes = sorted({m.size for m in minors})
    if len(sizes) > 1:
        raise ValueError(f"minors of sizes {sizes}: a singular set is read for one rank, from minors of one size")
    if target is not None and sizes and sizes[0] != target:
        raise ValueError(f"minors of size {sizes[0]} do not certify rank {target}")
    size = sizes[0] if sizes else None
    key = sp.default_sort_key
    per_minor = tuple(tuple(sorted(m.vanishing_factors, key=key)) for m in minors)
    params = sorted({f for m in minors for f, _ in m.parameter_factors}, key=key)
    if not minors:
        return SingularSet(per_minor=(), components=(), parameter_factors=(), everywhere=True)
    if any(not fs for fs in per_minor):
        return SingularSet(per_minor=per_minor, components=(), parameter_factors=tuple(params), everywhere=False,
                           size=size)
    count = 1
    for fs in per_minor:
        count *= len(fs)
    if count > max_components:
        raise ValueError(f"{count} components; pass fewer minors or raise max_components")
    comps = set()
    for choice in itertools.product(*per_minor):
        comp = tuple(sorted(set(choice), key=key))
        if not _inconsistent(comp):
            comps.add(comp)
    # a component containing all factors of another is a subset of it
    minimal = [c for c in comps if not any(o != c and set(o) <= set(c) for o in comps)]
    minimal.sort(key=lambda c: (len(c), [key(f) for f in c]))
    return SingularSet(per_minor=per_minor, components=tuple(minimal), parameter_factors=tuple(params), everywhere=False,
                       size=size)


@dataclass(frozen=True, eq=False)
class CaseAnalysis:
    """Rank analysis of ``M`` restricted by one case's substitutions.

    Attributes
    ----------
    case : tuple of (sympy.Symbol, sympy.Expr)
        The substitutions, sorted by symbol.
    rank : GenericRank
        Generic rank of the substituted matrix, with its target ``n``.
    minors : tuple of Minor
        ``n x n`` minors of rank ``n`` found (empty when the rank drops).
    singular : SingularSet or None
        Where those minors all vanish; None when the rank drops.
    """

    case: tuple
    rank: GenericRank
    minors: tuple
    singular: SingularSet | None

    @property
    def target(self) -> int:
        """The rank condition's ``n`` (:attr:`GenericRank.target`)."""
        return self.rank.target

    @property
    def full(self) -> bool:
        """The rank is ``n`` generically on the case (:attr:`GenericRank.full`)."""
        return self.rank.full

    def summary(self) -> str:
        head = "case " + (", ".join(f"{s} = {v}" for s, v in self.case) if self.case else "generic (no substitution)")
        if not self.rank.full:
            note = _lines_note(self.rank.shape, self.rank.target)
            return (
                f"{head}: rank drops generically to {self.rank.rank} of n = {self.rank.target} "
                + (f"({note})" if note else f"(failure probability <= {self.rank.failure_bound:.3g})")
            )
        parts = [f"{head}: rank {self.rank.rank} = n generically"]
        parts.extend("  " + m.summary().replace("\n", "\n  ") for m in self.minors)
        parts.append("  " + self.singular.summary().replace("\n", "\n  "))
        return "\n".join(parts)


@dataclass(frozen=True, eq=False)
class RankConditions:
    """Results of :func:`rank_conditions`, one per case in the given order."""

    cases: tuple

    def summary(self) -> str:
        return "\n\n".join(c.summary() for c in self.cases)


def rank_conditions(
    M,
    x: Sequence[sp.Symbol],
    cases: Sequence[Mapping],
    *,
    params: Sequence[sp.Symbol] = (),
    target: int | None = None,
    fixed: Mapping | None = None,
    row_labels: Sequence[str] | None = None,
    col_labels: Sequence[str] | None = None,
    max_minors: int = 4,
    trials: int = 3,
    seed: int = 0,
) -> RankConditions:
    """Rank and full-rank minors of ``M`` on user-named special cases.

    Each case is a mapping of substitutions, e.g. ``{x1: 0, x2: 0}`` or
    ``{x3: 0}`` (sin/cos of fixed angles evaluate), and ``{}`` is the generic
    case. On each, the substituted matrix's generic rank is computed; if it
    is the target ``n``, ``n x n`` minors are searched again (simpler ones
    often appear once terms vanish) and their common zero set reported,
    otherwise the rank drop is.

    Parameters
    ----------
    M : sympy.Matrix or a structure result (labels are taken from it)
    x : sequence of n symbols
    cases : sequence of mappings symbol -> value
    params, target, fixed, trials, seed
        As in :func:`generic_rank` (``target`` defaults to ``n = len(x)``).
    row_labels, col_labels, max_minors
        As in :func:`full_rank_minors`.

    Returns
    -------
    RankConditions
    """
    target = _target_of(M, x, target)
    A, rlab, clab = _labels_of(M, row_labels, col_labels)
    out = []
    for case in cases:
        sub = {sp.sympify(k): sp.sympify(v) for k, v in case.items()}
        Ac = A.xreplace(sub).applyfunc(sp.expand) if sub else A
        gr = generic_rank(Ac, x, params, target=target, fixed=fixed, trials=trials, seed=seed)
        minors: tuple = ()
        sing = None
        if gr.full:
            minors = full_rank_minors(
                Ac, x, params=params, target=target, fixed=fixed, row_labels=rlab, col_labels=clab,
                max_minors=max_minors, seed=seed
            )
            sing = singular_set(minors, target=target)
        out.append(
            CaseAnalysis(
                case=tuple(sorted(sub.items(), key=lambda kv: sp.default_sort_key(kv[0]))),
                rank=gr,
                minors=minors,
                singular=sing,
            )
        )
    return RankConditions(cases=tuple(out))
