"""Ball and plate: observability and accessibility, rank conditions read from symbolic minors.

The ``ballplate_structure`` target. Source: the course slides, section
"Structural properties": "Observability" (the codistribution dO, the row sets
r_1 .. r_8 and their determinants, the "Rank condition"), "Chow theorem" and
"Controllability matrix" (eq. 14 and 15, the column set c_1). The model is
eq. (13) as *derived* by :func:`ballplate.derive_model`, with the output
h = (x1, x2) (the ball position), and eq. (12) with the plate torques as
inputs. The slides' printed matrices, row sets and determinants are
transcribed once, in :func:`slides_claims`, and only compared with what is
derived here, never used to compute.

Sections (each one of ``generated/ballplate_structure.md``):

1. dO of eq. (13) in the slides' 48-row ordering, its generic rank, the
   slides' row sets r_1 .. r_8 and their determinants, the slides' case
   analysis (which parts of the state space their minors cover), and a
   complete case tree of minors: where the rank of dO can drop;
2. Q(x) of eq. (14), the slides' column swaps (15), the case x7 = x8 = 0 and
   c_1, and a case tree over Q and the brackets of brackets (the
   accessibility distribution) that decides accessibility away from
   x7 = x8 = 0 as well;
3. the same ranks on eq. (12), the torque-input model, computed exactly at
   rational points (see :mod:`dynagen.symbolic.exact_lie` for why not with
   sympy expressions), and the determinants of the corresponding minors.

:func:`analyze_structure` is the same analysis as a few generic calls, for
any ``f, g, h`` (see the report's last section); :func:`case_tree` is the
recursive case analysis.
"""

from __future__ import annotations

import functools
import random
from dataclasses import dataclass

import sympy as sp

import ballplate as bp
from dynagen.authoring import System
from dynagen.codegen.progress import step
from dynagen.codegen.spec import Document
from dynagen.symbolic.accessibility import accessibility_distribution, accessibility_matrix
from dynagen.symbolic.case_analysis import (  # noqa: F401 - re-exported for the tests and users of this script
    CaseNode,
    CaseTree,
    StructureAnalysis,
    analyze_structure,
    bracket_columns,
    case_tree,
    component_branches,
    minor_on_lines,
    pattern,
)
from dynagen.symbolic.exact_lie import FixedDenominatorCalculus
from dynagen.symbolic.observability import observability_codistribution
from dynagen.symbolic.rank import Minor, full_rank_minors, generic_rank, singular_set
from dynagen.symbolic.report import latex

SOURCE = "derivations/ballplate_structure.py"

X = bp.X
x1, x2, x3, x4, x5, x6, x7, x8 = X
calE, g = bp.calE, bp.g
PARAMS = (calE, g)
N = 8
NAMES = dict(bp.LATEX_NAMES)
L = functools.partial(latex, names=NAMES)
PI = sp.pi

__all__ = [
    "StructureAnalysis",
    "analyze_structure",
    "CaseNode",
    "CaseTree",
    "case_tree",
    "bracket_columns",
    "pattern",
    "slides_claims",
    "derive",
    "build",
]


# =========================================================================== the slides' claims


def slides_claims() -> dict:
    """The slides' printed structure claims, transcribed (never used to compute).

    Patterns use ``"*"`` for the slides' star (a non-constant entry). Row and
    column numbers are the slides' (1-based). Determinants are the printed
    ones, with the printed ``cos x_3^2`` read as ``cos^2 x_3``.
    """
    s = "*"
    E4 = calE**4
    c3, c4, s3, s4 = sp.cos(x3), sp.cos(x4), sp.sin(x3), sp.sin(x4)
    row = lambda text: tuple(text.split())  # noqa: E731
    return {
        "dO_shape": (48, 8),
        "dO_pattern": (row("1 0 0 0 0 0 0 0"), row("0 1 0 0 0 0 0 0"), row("0 0 0 0 1 0 0 0"),
                       row("0 0 0 0 0 1 0 0"), row("* * * 0 0 0 * *"), row("0 0 * 0 0 0 * *"),
                       row("0 0 * 0 * * * *"), row("0 0 0 * * * * *")),
        "dO_swap": ((5, 3), (6, 4)),  # "columns 5, 6 <-> columns 3, 4"
        "dOt_pattern": (row("1 0 0 0 0 0 0 0"), row("0 1 0 0 0 0 0 0"), row("0 0 1 0 0 0 0 0"),
                        row("0 0 0 1 0 0 0 0"), row("* * 0 0 * 0 * *"), row("* * 0 0 0 * * *"),
                        row("0 0 * * * 0 * *"), row("0 0 * * 0 * * *")),
        # (name, rows as listed, case, printed det(D_i), printed "rank < 8 iff" atoms (symbol, value))
        "row_sets": (
            ("r_1", (21, 22, 23, 6), {}, -2 * E4 * g**2 * x1**2 * c4 * s3, ((x1, 0), (x3, 0), (x4, PI / 2))),
            ("r_2", (37, 38, 5, 40), {}, -2 * E4 * g**2 * x2**2 * c3 * s4, ((x2, 0), (x3, PI / 2), (x4, 0))),
            ("r_3", (5, 6, 23, 24), {x1: 0, x2: 0}, 2 * E4 * g**2 * x5**2 * c3 * c4,
             ((x5, 0), (x3, PI / 2), (x4, PI / 2))),
            ("r_4", (5, 6, 39, 40), {x1: 0, x2: 0}, 2 * E4 * g**2 * x6**2 * c3 * c4,
             ((x6, 0), (x3, PI / 2), (x4, PI / 2))),
            ("r_5", (5, 6, 23, 24), {x3: 0, x4: 0}, 2 * E4 * g**2 * x5**2, ((x5, 0),)),
            ("r_6", (5, 6, 39, 40), {x3: 0, x4: 0}, 2 * E4 * g**2 * x6**2, ((x6, 0),)),
            ("r_7", (5, 6, 7, 8), {x1: 0, x2: 0, x5: 0, x6: 0}, E4 * g**4 * c3**2 * c4**2,
             ((x3, PI / 2), (x4, PI / 2))),
            ("r_8", (5, 6, 7, 8), {x3: 0, x4: 0, x5: 0, x6: 0}, E4 * g**4, ((x3, PI / 2), (x4, PI / 2))),
        ),
        # the slides' cases, in order, and the row sets used on each
        "cases": (({}, ("r_1", "r_2")), ({x1: 0, x2: 0}, ("r_3", "r_4")), ({x3: 0, x4: 0}, ("r_5", "r_6")),
                  ({x1: 0, x2: 0, x5: 0, x6: 0}, ("r_7",)), ({x3: 0, x4: 0, x5: 0, x6: 0}, ("r_8",))),
        "rank_condition": "rank(dO) = n = 8 everywhere except on S_1 = {x_3 = pi/2} and S_2 = {x_4 = pi/2}",
        "excluded": (sp.cos(x3), sp.cos(x4)),  # S_1, S_2 as factors
        "Q_shape": (8, 16),
        "Q_pattern": (row("0 0 * * * * * * 0 0 * * * * * *"), row("0 0 * * * * * * 0 0 * * * * * *"),
                      row("0 -1 0 0 0 0 0 0 0 0 0 0 0 0 0 0"), row("0 0 0 0 0 0 0 0 0 -1 0 0 0 0 0 0"),
                      row("0 * * * * * * * 0 * * * * * * *"), row("0 * * * * * * * 0 * * * * * * *"),
                      row("1 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"), row("0 0 0 0 0 0 0 0 1 0 0 0 0 0 0 0")),
        "Q_swaps": (("column", 2, 3), ("row", 1, 7), ("column", 10, 4), ("column", 9, 8), ("row", 2, 8),
                    ("column", 2, 8)),
        "Qt_pattern": (row("1 0 0 0 0 0 0 0"), row("0 1 0 0 0 0 0 0"), row("0 0 -1 0 0 0 0 0"),
                       row("0 0 0 -1 0 0 0 0"), row("0 0 * * * * * *"), row("0 0 * * * * * *"),
                       row("0 0 0 0 * * * *"), row("0 0 0 0 * * * *")),
        "c_1": (8, 10, 11, 12),
        "c_1_case": {x7: 0, x8: 0},
        "c_1_det": E4 * g**4 * c3**2 * c4**2,
        "c_1_iff": ((x4, PI / 2),),
        "star": s,
    }


# =========================================================================== 1. observability


def _slides_word(block: int, k: int, j: int) -> str:
    """Toolkit label of the slides' row: block 0: L_f^k h_j, 1: L_g1 L_f^k h_j, 2: L_g2 L_f^k h_j."""
    head = "" if block == 0 else f"L_g{block} "
    body = "" if k == 0 else ("L_f " if k == 1 else f"L_f^{k} ")
    return f"{head}{body}h_{j + 1}"


def slides_row_words() -> tuple:
    """The 48 words of the slides' dO, in their row order (see the report, section 1)."""
    return tuple(_slides_word(b, k, j) for b in range(3) for k in range(N) for j in range(2))


def _slides_codistribution(dO):
    """The toolkit's deduplicated dO laid out in the slides' 48 rows (zero rows kept)."""
    where = {lab: i for i, src in enumerate(dO.sources) for lab in src}
    rows, toolkit_row = [], []
    for word in slides_row_words():
        if word in where:
            rows.append(dO.matrix.row(where[word]))
            toolkit_row.append(where[word] + 1)
        elif word in dO.zero_labels:
            rows.append(sp.zeros(1, N))
            toolkit_row.append(None)
        else:
            raise ValueError(f"word {word} missing from the codistribution")
    return sp.Matrix.vstack(*rows), tuple(toolkit_row)


def _with_top(rs) -> list:
    """0-based rows of the 8x8 minor: the slides' rows 1-4 (dh, dL_f h) and the four given."""
    return [0, 1, 2, 3] + [r - 1 for r in rs]


#: Row sets of the derived case tree (slides' numbering, appended to rows 1-4), chosen like the
#: slides' r_i by reading the pattern: rows 21, 22 (37, 38) carry E x1 (E x2) in the x7, x8
#: columns only, rows 5 / 23 carry cos x3 / sin x3 in the x3 column, 6 / 40 cos x4 / sin x4.
DO_TREE_ROWS = (
    ({}, ((21, 22, 5, 6), (21, 22, 23, 6), (21, 22, 5, 40), (21, 22, 23, 40),
          (37, 38, 5, 6), (37, 38, 23, 6), (37, 38, 5, 40), (37, 38, 23, 40))),
    ({x1: 0, x2: 0}, ((5, 6, 23, 24), (5, 23, 24, 40), (6, 23, 24, 40),
                      (5, 6, 39, 40), (6, 23, 39, 40), (5, 23, 39, 40))),
    ({x1: 0, x2: 0, x5: 0, x6: 0}, ((5, 6, 7, 8), (23, 26, 40, 41))),
)


def _atoms_of_factor(fac) -> list:
    """The slides' ``x_i = value`` atoms for one vanishing factor (angles modulo 2 pi)."""
    if fac.is_Symbol:
        return [(fac, sp.S.Zero)]
    if isinstance(fac, sp.sin):
        return [(fac.args[0], sp.S.Zero), (fac.args[0], PI)]
    if isinstance(fac, sp.cos):
        return [(fac.args[0], PI / 2), (fac.args[0], -PI / 2)]
    return [(fac, None)]


@dataclass(frozen=True, eq=False)
class RowSetCheck:
    """One of the slides' r_i against the derivation."""

    name: str
    rows: tuple
    case: tuple
    D: sp.Matrix
    det_D: sp.Expr
    det_full: sp.Expr
    claimed: sp.Expr
    agrees: bool
    derived_atoms: tuple
    claimed_atoms: tuple
    minor: Minor


def _observability(model):
    f, G = model.f13_x, model.g13_x
    h = sp.Matrix([x1, x2])
    claims = slides_claims()
    dO = observability_codistribution(f, G, h, X, N, words="mixed")
    S48, toolkit_row = _slides_codistribution(dO)
    labels48 = tuple(f"{i + 1}: {w}" for i, w in enumerate(slides_row_words()))
    cols = [str(s) for s in X]
    rank = generic_rank(S48, X, PARAMS)
    depth_ranks = []
    for d in range(5):
        sub = observability_codistribution(f, G, h, X, d, words="mixed")
        depth_ranks.append((d, sub.shape[0], generic_rank(sub, X, PARAMS).rank))
    # the slides' column swap: columns 5, 6 <-> 3, 4
    perm = list(range(N))
    for a, b in claims["dO_swap"]:
        perm[a - 1], perm[b - 1] = perm[b - 1], perm[a - 1]
    S48t = S48.extract(list(range(48)), perm)
    # the slides' row sets
    checks = []
    for name, rs, case, claimed, atoms in claims["row_sets"]:
        Sc = S48t.xreplace(case).applyfunc(sp.expand) if case else S48t
        D = Sc.extract([r - 1 for r in rs], [4, 5, 6, 7])
        det_D = sp.factor(D.det(method="berkowitz"))
        full = Sc.extract(_with_top(rs), list(range(N)))
        det_full = sp.factor(full.det(method="berkowitz"))
        top = Sc.extract([0, 1, 2, 3], list(range(N)))
        if top != sp.Matrix.hstack(sp.eye(4), sp.zeros(4, 4)):
            raise ValueError("after the column swap the first four rows of dO are not (I 0)")
        Sc0 = S48.xreplace(case).applyfunc(sp.expand) if case else S48
        minor = minor_on_lines(Sc0, _with_top(rs), X, PARAMS, labels48, cols, True)
        derived_atoms = sorted({a for fac in minor.vanishing_factors for a in _atoms_of_factor(fac)},
                               key=lambda a: (sp.default_sort_key(a[0]), sp.default_sort_key(a[1])))
        checks.append(RowSetCheck(name, rs, tuple(case.items()), D, det_D, det_full, claimed,
                                  sp.expand(det_D - claimed) == 0, tuple(derived_atoms), atoms, minor))
    by_name = {c.name: c for c in checks}
    # the slides' case analysis: where the minors they use on each case all vanish
    slides_cases = []
    case_dicts = [c for c, _ in claims["cases"]]
    for case, names in claims["cases"]:
        sing = singular_set([by_name[n].minor for n in names])
        comps = []
        for comp in sing.components:
            comps.append((comp, _coverage(comp, case, case_dicts, claims["excluded"])))
        slides_cases.append({"case": case, "names": names, "singular": sing, "components": comps})
    tree = case_tree(S48, X, params=PARAMS, row_labels=labels48, col_labels=cols,
                     chosen=[(c, [_with_top(rs) for rs in sets]) for c, sets in DO_TREE_ROWS])
    return {"dO": dO, "S48": S48, "S48t": S48t, "toolkit_row": toolkit_row, "labels48": labels48, "rank": rank,
            "depth_ranks": depth_ranks, "checks": checks, "slides_cases": slides_cases, "tree": tree,
            "perm": perm}


def _coverage(comp, case, slides_cases, excluded) -> tuple:
    """How the slides' analysis treats one component of a singular set.

    Returns ``(status, cases)``: ``"excluded"`` (inside S_1 or S_2), ``"case"``
    (every branch of the component lies in one of the slides' later cases),
    ``"partly"`` (only some branches do) or ``"none"``, with the 0-based
    indices of the slides' cases that cover branches.
    """
    if any(f in excluded for f in comp):
        return "excluded", ()
    branches = component_branches(comp, set(X[2:4]))
    if branches is None:
        return "none", ()
    covering = []
    for b in branches:
        point = dict(case)
        point.update(b)
        hit = [i for i, c in enumerate(slides_cases) if c and c != case and c.items() <= point.items()]
        covering.append(hit[0] if hit else None)
    used = tuple(sorted({c for c in covering if c is not None}))
    if all(c is not None for c in covering):
        return "case", used
    return ("partly" if used else "none"), used


# =========================================================================== 2. accessibility

#: Bracket depth of the accessibility case tree: depth 4 leaves the points with a vertical plate
#: and the ball at rest in the centre undecided; depth 5 decides them.
BRACKET_DEPTH = 5


def _chain_order(labels) -> list:
    """Column indices of Q (eq. 14 order) rearranged per input chain, as the slides print Q."""
    order = []
    for i in (1, 2):
        order += [j for j, lab in enumerate(labels) if lab.split(" ")[-1] == f"g{i}"]
    return order


def _apply_swaps(M: sp.Matrix, swaps, col_labels, row_labels):
    """Apply the slides' row and column swaps in order; returns the matrix and the new label orders."""
    M = sp.Matrix(M)
    cl, rl = list(col_labels), list(row_labels)
    for kind, a, b in swaps:
        a, b = a - 1, b - 1
        if kind == "column":
            M.col_swap(a, b)
            cl[a], cl[b] = cl[b], cl[a]
        else:
            M.row_swap(a, b)
            rl[a], rl[b] = rl[b], rl[a]
    return M, tuple(cl), tuple(rl)


def _accessibility(model):
    f, G = model.f13_x, model.g13_x
    gs = [G[:, 0], G[:, 1]]
    claims = slides_claims()
    Q = accessibility_matrix(f, G, X)
    Qrank = generic_rank(Q, X, PARAMS)
    depth_ranks = [(k, 2 * (k + 1), generic_rank(Q.matrix[:, : 2 * (k + 1)], X, PARAMS).rank) for k in range(4)]
    chain = _chain_order(Q.labels)
    Qc = Q.matrix.extract(list(range(N)), chain)
    chain_labels = tuple(Q.labels[j] for j in chain)
    xs = tuple(str(s) for s in X)
    Qt, qt_cols, qt_rows = _apply_swaps(Qc, claims["Q_swaps"], chain_labels, xs)
    c1 = [c - 1 for c in claims["c_1"]]
    case = claims["c_1_case"]
    Qt0 = Qt.xreplace(case).applyfunc(sp.expand)
    D1 = Qt0.extract([4, 5, 6, 7], c1)
    det_D1 = sp.factor(D1.det(method="berkowitz"))
    full = Qt0.extract(list(range(N)), [0, 1, 2, 3] + c1)
    det_full = sp.factor(full.det(method="berkowitz"))
    # the same columns in the order of eq. (14): g1, g2, ad_f g1, ad_f g2, ad_f^2 g1, ad_f^2 g2, ad_f^3 g1, ad_f^3 g2
    det_eq14 = sp.factor(Q.matrix[:, :8].xreplace(case).applyfunc(sp.expand).det(method="berkowitz"))
    # the slides' statement "A trivial, B empty": top-left 4x4 and top-right rows 1-4 of Q~
    top_left = Qt[:4, :4]
    top_right_zero = all(e == 0 for e in Qt[:4, 4:])
    # rank of Q itself on x7 = x8 = 0 and on its cos-factors
    special = [dict(case), {**case, x3: PI / 2}, {**case, x4: PI / 2}, {**case, x3: PI / 2, x4: PI / 2}]
    special_ranks = [(c, generic_rank(Q.matrix.xreplace(c), X, PARAMS)) for c in special]
    # the generic Q minor found by the toolkit: how complex it is (the slides could not conclude)
    generic_minor = full_rank_minors(Q, X, params=PARAMS, max_minors=1)[0]
    generic_terms = len(sp.Add.make_args(sp.expand(generic_minor.det)))
    # accessibility distribution (generic, pruned) and the unpruned bracket matrix of the case tree
    dist = accessibility_distribution(f, gs, X, params=PARAMS)
    brackets = bracket_columns(f, gs, X, BRACKET_DEPTH)
    extra = [(lab, col) for lab, col in brackets if lab.startswith("[")]
    A = sp.Matrix.hstack(Q.matrix, *[col for _, col in extra])
    a_labels = tuple(Q.labels) + tuple(lab for lab, _ in extra)
    index = {lab: j for j, lab in enumerate(a_labels)}

    def cols_of(*labs):
        return [index[lab] for lab in ("g1", "g2", "ad_f g1", "ad_f g2") + labs]

    # chosen like the slides' c_1: after the four unit pivots the block is rows (x1, x2, x5, x6);
    # [g_i, ad_f g_j] have entries E x1, E x2 in rows x5, x6 only, their brackets with f in x1, x2
    chosen = [
        ({}, [cols_of("[g1, ad_f g1]", "[g1, ad_f g2]", "[f, [g1, ad_f g1]]", "[f, [g1, ad_f g2]]"),
              cols_of("[g1, ad_f g2]", "[g2, ad_f g2]", "[f, [g1, ad_f g2]]", "[f, [g2, ad_f g2]]")]),
        ({x1: 0, x2: 0}, [cols_of("[f, [g1, ad_f g1]]", "[f, [g1, ad_f g2]]", "[f, [f, [g1, ad_f g1]]]",
                                  "[f, [f, [g1, ad_f g2]]]"),
                          cols_of("[f, [g1, ad_f g2]]", "[f, [g2, ad_f g2]]", "[f, [f, [g1, ad_f g2]]]",
                                  "[f, [f, [g2, ad_f g2]]]")]),
        ({x1: 0, x2: 0, x5: 0, x6: 0}, [cols_of("ad_f^2 g1", "ad_f^2 g2", "ad_f^3 g1", "ad_f^3 g2")]),
    ]
    tree = case_tree(A, X, params=PARAMS, row_labels=xs, col_labels=a_labels, chosen=chosen)
    return {"Q": Q, "rank": Qrank, "depth_ranks": depth_ranks, "chain": chain, "Qc": Qc, "chain_labels": chain_labels,
            "Qt": Qt, "qt_cols": qt_cols, "qt_rows": qt_rows, "D1": D1, "det_D1": det_D1, "det_full": det_full,
            "det_eq14": det_eq14,
            "top_left": top_left, "top_right_zero": top_right_zero, "special_ranks": special_ranks,
            "generic_minor": generic_minor, "generic_terms": generic_terms, "dist": dist, "A": A,
            "a_labels": a_labels, "tree": tree, "n_brackets": len(brackets)}


# =========================================================================== 3. eq. (12): torque inputs


def _eq12(model):
    """Ranks and minors of eq. (12) at the slides' Table-2 parameters, exactly."""
    S = bp.STATE
    xs_, ys_, al, be, dx_, dy_, da, db = S
    fixed = {p.symbol: sp.Rational(str(p.default)) for p in bp.PARAMETERS}
    C = FixedDenominatorCalculus(S, (al, be), fixed)
    f12, g12 = model.f12, model.g12
    C.set_denominator(list(f12) + list(g12))
    F = [C.element(e) for e in f12]
    Gs = [[C.element(g12[i, j]) for i in range(N)] for j in range(2)]
    # Q of eq. (14) up to ad_f^3, in its column order
    cols, cur = [Gs[0], Gs[1]], [Gs[0], Gs[1]]
    for _ in range(3):
        cur = [C.bracket(F, c) for c in cur]
        cols += cur
    # dO with the words of the slides' rows up to depth 4: L_f^k h (k <= 4), L_gi L_f^k h (k <= 3)
    h = [C.element(xs_), C.element(ys_)]
    chains = []
    for j in range(2):
        ch = [h[j]]
        for _ in range(4):
            ch.append(C.lie(ch[-1], F))
        chains.append(ch)
    rows = []
    for block in range(3):
        for k in range(5 if block == 0 else 4):
            for j in range(2):
                fun = chains[j][k] if block == 0 else C.lie(chains[j][k], Gs[block - 1])
                depth = k + (block > 0)
                rows.append(((block, k, j), depth, C.gradient(fun)))
    # exact ranks at seeded random rational points (a nonzero minor at a point proves the rank)
    rng = random.Random("ballplate_structure/eq12")
    points = [C.point({s: sp.Rational(rng.randint(-2**19, 2**19), 2**10) for s in S}) for _ in range(2)]
    q_ranks = [(k, 2 * (k + 1), max(C.rank_at([[c[i] for c in cols[: 2 * (k + 1)]] for i in range(N)], p)
                                    for p in points)) for k in range(4)]
    o_ranks = []
    for d in range(5):
        sel = [r for key, dep, r in rows if dep <= d]
        o_ranks.append((d, len(sel), max(C.rank_at(sel, p) for p in points)))
    # r_7's rows (h .. L_f^3 h) on x1 = x2 = x5 = x6 = 0
    zero_b = {xs_: 0, ys_: 0, dx_: 0, dy_: 0}
    r7 = [[C.substitute(e, zero_b) for e in r] for key, dep, r in rows if key[0] == 0 and key[1] <= 3]
    r7_det, r7_k = C.determinant(r7)
    # Q's minor on x7 = x8 = 0: g_i live in rows 7-8 only (the 2x2 block B = M_pp^-1) and there
    # ad_f g_i live in rows 3-4 only (-B), so Laplace along those columns leaves rows 1, 2, 5, 6 of
    # ad_f^2 g, ad_f^3 g: det Q = det(B) det(-B) det(D) = det(B)^2 det(D)
    zero_p = {da: 0, db: 0}
    Qz = [[C.substitute(c[i], zero_p) for c in cols] for i in range(N)]
    for j in range(4):
        allowed = (6, 7) if j < 2 else (2, 3)
        if any(Qz[i][j][0] for i in range(N) if i not in allowed):
            raise ValueError("eq. (12): the g / ad_f g columns of Q are not confined to rows 7-8 / 3-4 at x7=x8=0")
    B = [[Qz[i][j] for j in (0, 1)] for i in (6, 7)]
    Bdet, Bk = C.determinant(B)
    Dq = [[Qz[i][j] for j in (4, 5, 6, 7)] for i in (0, 1, 4, 5)]
    q_det, q_k = C.determinant(Dq)
    return {"C": C, "q_ranks": q_ranks, "o_ranks": o_ranks, "r7": C.factor_list(r7_det), "r7_k": r7_k,
            "B": C.factor_list(Bdet), "B_k": Bk, "q_det": C.factor_list(q_det), "q_k": q_k,
            "delta": C.as_expr(C.delta), "fixed": fixed}


# =========================================================================== derivation and report


@dataclass(frozen=True, eq=False)
class StructureDerivation:
    """Everything :func:`derive` finds (see the section functions for the keys)."""

    observability: dict
    accessibility: dict
    eq12: dict


@functools.lru_cache(maxsize=None)
def derive() -> StructureDerivation:
    """Run the whole analysis on the derived eq. (13) and eq. (12) (cached)."""
    model = bp.derive_model()
    with step("observability: dO (48 rows), the slides' row sets, case tree"):
        obs = _observability(model)
    with step("accessibility: Q, Q~, c_1, brackets to depth 5, case tree"):
        acc = _accessibility(model)
    with step("eq. (12): exact ranks and minors at the Table-2 parameters"):
        e12 = _eq12(model)
    return StructureDerivation(obs, acc, e12)


# --------------------------------------------------------------------------- printing helpers

STAR = r"\star"


def _pattern_latex(pat, dots: bool = False) -> str:
    cells = [[STAR if c == "*" else c for c in row] + ([r"\cdots"] if dots else []) for row in pat]
    return r"\begin{pmatrix}" + r" \\ ".join(" & ".join(r) for r in cells) + r"\end{pmatrix}"


def _word_latex(word: str) -> str:
    """``L_g1 L_f^2 h_1`` -> ``L_{g_1} L_f^{2} h_1``."""
    out = []
    for part in word.split(" "):
        if part.startswith("L_g"):
            out.append(f"L_{{g_{part[3:]}}}")
        elif part.startswith("L_f^"):
            out.append(f"L_f^{{{part[4:]}}}")
        else:
            out.append(part)
    return " ".join(out)


def _label_latex(label: str) -> str:
    """Bracket labels: ``[f, [g1, ad_f^2 g1]]`` -> ``[f, [g_1, \\mathrm{ad}_f^{2} g_1]]``."""
    s = label
    for k in range(9, 1, -1):
        s = s.replace(f"ad_f^{k}", f"\\mathrm{{ad}}_f^{{{k}}}")
    s = s.replace("ad_f", r"\mathrm{ad}_f")
    for i in (1, 2):
        s = s.replace(f"g{i}", f"g_{i}")
    return s


def _case_latex(case) -> str:
    items = case.items() if isinstance(case, dict) else case
    if not items:
        return r"\text{generic}"
    return ",\\ ".join(f"{L(s)} = {L(v)}" for s, v in sorted(items, key=lambda kv: sp.default_sort_key(kv[0])))


def _component_latex(comp) -> str:
    return r" \wedge ".join(f"{L(f)} = 0" for f in comp)


def _singular_latex(sing) -> str:
    if sing is None:
        return "-"
    if sing.everywhere:
        return r"\text{no certificate}"
    if not sing.components:
        return r"\emptyset"
    return r" \;\vee\; ".join(f"({_component_latex(c)})" for c in sing.components)


def _atoms_latex(atoms) -> str:
    if not atoms:
        return r"\text{none (the determinant is a nonzero constant)}"
    return r" \vee ".join(f"{L(s)} = {L(v)}" for s, v in atoms)


def _tree_context(tree: CaseTree, line_label, tall: bool) -> list:
    out = []
    for i, node in enumerate(tree.nodes):
        minors = []
        for m in node.minors:
            lines = m.rows if tall else m.cols
            minors.append({"lines": ", ".join(line_label(j) for j in lines), "det": L(m.det)})
        covered = [f"${_component_latex(c)}$ (by case {j})" for c, j in node.covered]
        out.append({
            "index": i, "case": _case_latex(node.case), "status": node.status,
            "rank": f"{node.rank.rank}", "chosen": "chosen" if node.chosen else "toolkit search",
            "minors": minors, "singular": _singular_latex(node.singular),
            "children": ", ".join(str(c) for c in node.children) or "-",
            "covered": covered,
            "open": [_component_latex(c) for c in node.open_components],
        })
    return out


def _rho_form(expr, rho):
    """Display ``expr`` with coefficients a rho^(2k) written through the symbol rho (checked exactly)."""
    sym, val = rho
    if expr.is_number:
        for k in range(1, 5):
            a = sp.Rational(expr) / val**k
            if abs(a.p) <= 1000 and a.q <= 1000:
                return a * sym ** (2 * k)
        return expr
    gens = sorted(expr.free_symbols | expr.atoms(sp.sin, sp.cos), key=sp.default_sort_key)
    gens = [gg for gg in gens if not (gg.is_Symbol and any(gg in a.free_symbols for a in expr.atoms(sp.sin, sp.cos)))]
    P = sp.Poly(expr, *gens)
    out = 0
    for monom, c in P.terms():
        term = c
        for k in range(5):
            a = sp.Rational(c) / val**k
            if abs(a.p) <= 1000 and a.q <= 1000:
                term = a * sym ** (2 * k)
                break
        out += term * sp.Mul(*[gg**e for gg, e in zip(gens, monom)])
    if sp.expand(out.subs(sym, sp.sqrt(val)) - expr) != 0:
        return expr
    return out


def _verdict(ok: bool) -> str:
    return "agrees" if ok else "differs"


def report_context(d: StructureDerivation) -> dict:
    """Plain strings, numbers, lists and dicts for the two report templates (LaTeX already printed)."""
    claims = slides_claims()
    o, a, e = d.observability, d.accessibility, d.eq12
    words = slides_row_words()
    summary = []  # {ref, claim, derived, verdict, finding}

    def row(ref, claim, derived, verdict, finding=None):
        """One summary row; ``finding`` = (id, tag, printed, right) classifies it for the errata."""
        f = None
        if finding is not None:
            fid, tag, printed, right = finding
            f = {"id": fid, "tag": tag, "printed": printed, "right": right, "basis": "symbolic"}
        summary.append({"ref": ref, "claim": claim, "derived": derived, "verdict": verdict, "finding": f})

    # ---------------------------------------------------------------- 1. observability
    S48 = o["S48"]
    pat48 = pattern(S48)
    rows48 = []
    for i, w in enumerate(words):
        tk = o["toolkit_row"][i]
        rows48.append({"n": i + 1, "word": _word_latex(w), "toolkit": str(tk) if tk else "zero row",
                       "pattern": r"\ ".join(STAR if c == "*" else c for c in pat48[i])})
    dO_pat_ok = [tuple(pat48[i]) == claims["dO_pattern"][i] for i in range(8)]
    dOt_pat = pattern(o["S48t"][:8, :])
    dOt_ok = dOt_pat == claims["dOt_pattern"]
    bad_rows = [str(i + 1) for i, ok in enumerate(dO_pat_ok) if not ok]
    row("dO, shape", "$48 \\times 8$",
        "48 rows with the words $L_f^k h$, $L_{g_1} L_f^k h$, $L_{g_2} L_f^k h$, $k = 0..7$ "
        "(the ordering that reproduces all eight row-set determinants)", "agrees under a reading",
        ("structure.do-words", "ambiguity", "$dO$ is $48 \\times 8$, without saying which 48 Lie derivatives or in "
         "which order (the row sets $r_i$ number them)",
         "read as $L_f^k h$, $L_{g_1} L_f^k h$, $L_{g_2} L_f^k h$ for $k = 0..7$, outputs interleaved: the ordering "
         "found that reproduces all eight printed row-set determinants"))
    bad_text = ", ".join(f"row {i}: printed ${' '.join(claims['dO_pattern'][int(i) - 1])}$, derived "
                         f"${' '.join(pat48[int(i) - 1])}$" for i in bad_rows).replace("*", STAR)
    row("dO, pattern of rows 1-8", "printed pattern",
        ("row " if len(bad_rows) == 1 else "rows ") + ", ".join(bad_rows)
        + (" differs" if len(bad_rows) == 1 else " differ") if bad_rows else "all rows as printed",
        _verdict(not bad_rows),
        ("structure.do-pattern", "typo", "the $\\star$ pattern of rows 1-8 of $dO$",
         bad_text + " (the determinants of the row sets agree)") if bad_rows else None)
    row("columns $5, 6 \\leftrightarrow 3, 4$", "first four rows $(I\\ 0)$, pattern of $d\\tilde O$",
        "rows 1-4 are $(I\\ 0)$; rows 1-8 " + ("as printed" if dOt_ok else "differ"), _verdict(dOt_ok),
        None if dOt_ok else ("structure.dot-pattern", "typo", "the pattern of $d\\tilde O$", "rows 1-8 differ"))
    block_ok = all(sp.expand(c.det_full - c.det_D) == 0 for c in o["checks"])
    row("block formula", "$\\det M = \\det(A - B D^{-1} C) \\det D$, study $D$ only",
        "$B = 0$ here, so $\\det M = \\det A \\det D = \\det D$ with $A = I$ (checked for every $r_i$: "
        "the $8 \\times 8$ minor equals $\\det D_i$)", _verdict(block_ok),
        None if block_ok else ("structure.block", "wrong statement", "$\\det M = \\det D$", "not for every $r_i$"))
    checks = []
    for c in o["checks"]:
        det_ok = c.agrees
        claimed_set = {(s, sp.sympify(v)) for s, v in c.claimed_atoms}
        derived_set = set(c.derived_atoms)
        cond_ok = claimed_set == derived_set
        def key(t):
            return sp.default_sort_key(t[0]), sp.default_sort_key(t[1])

        missing = sorted(derived_set - claimed_set, key=key)
        extra = sorted(claimed_set - derived_set, key=key)
        notes = []
        if missing:
            notes.append("the determinant also vanishes at " + ", ".join(f"${L(s)} = {L(v)}$" for s, v in missing))
        if extra:
            notes.append("it does not vanish at " + ", ".join(f"${L(s)} = {L(v)}$" for s, v in extra))
        checks.append({
            "name": c.name, "rows": ", ".join(map(str, c.rows)),
            "words": ", ".join(f"${_word_latex(words[r - 1])}$" for r in c.rows),
            "case": _case_latex(dict(c.case)), "D": L(c.D), "det": L(c.det_D), "claimed": L(c.claimed),
            "det_agrees": det_ok, "sorted_det": L(c.minor.det),
            "claimed_cond": _atoms_latex(c.claimed_atoms), "derived_cond": _atoms_latex(c.derived_atoms),
            "cond_agrees": cond_ok, "cond_notes": "; ".join(notes),
        })
        ref = f"${c.name}$ = \\{{{', '.join(map(str, c.rows))}\\}}"
        fid = "structure." + c.name.replace("_", "").replace("{", "").replace("}", "")
        row(ref + (f", ${_case_latex(dict(c.case))}$" if c.case else ""),
            f"$\\det D = {L(c.claimed)}$", f"$\\det D = {L(c.det_D)}$", _verdict(det_ok),
            None if det_ok else (fid + "-det", "wrong statement", f"$\\det D = {L(c.claimed)}$",
                                 f"$\\det D = {L(c.det_D)}$"))
        complete = o["tree"].complete
        row(f"${c.name}$, condition", f"rank $< 8$ iff ${_atoms_latex(c.claimed_atoms)}$",
            f"$\\det D = 0$ iff ${_atoms_latex(c.derived_atoms)}$ (zero set "
            + ("as printed" if cond_ok else "not as printed") + "); a vanishing minor is only necessary "
            "for a rank drop" + (", and the rank is 8 there (section 1.4)" if complete else ""),
            ("differs: " + ("the zero set is not as printed, and " if not cond_ok else "")
             + "the rank does not drop there") if (complete or not cond_ok) else "agrees",
            (fid + "-iff", "logic gap", f"rank $< 8$ iff ${_atoms_latex(c.claimed_atoms)}$",
             ("$\\det D = 0$ iff $" + _atoms_latex(c.derived_atoms) + "$"
              + (" (not the printed set)" if not cond_ok else "")
              + "; one vanishing minor does not make the rank drop"
              + (", and the rank is 8 on that set (case tree, section 1.4)" if complete else "")))
            if (complete or not cond_ok) else None)
    status_text = {"excluded": "inside $S_1 \\cup S_2$ (excluded by the slides)",
                   "case": "treated by the slides' case", "partly": "treated only in part by the slides' case",
                   "none": "not treated by the slides"}
    slides_cases = []
    gaps = []
    for k, sc in enumerate(o["slides_cases"]):
        comps = []
        for comp, (status, used) in sc["components"]:
            where = ", ".join(str(u + 1) for u in used)
            txt = status_text[status] + (f" {where}" if used else "")
            comps.append({"component": _component_latex(comp), "status": txt})
            if status in ("none", "partly"):
                gaps.append(_component_latex(comp))
        slides_cases.append({"n": k + 1, "case": _case_latex(sc["case"]),
                             "minors": ", ".join(f"${n}$" for n in sc["names"]),
                             "singular": _singular_latex(sc["singular"]), "components": comps})
    tree = o["tree"]
    obs_params = ", ".join(f"${L(p)} \\neq 0$" for p in tree.parameter_factors)
    row("rank condition", "rank $dO = 8$ everywhere except on $S_1 = \\{x_3 = \\pi/2\\}$, "
                          "$S_2 = \\{x_4 = \\pi/2\\}$",
        ("rank $dO = 8$ at every point, $S_1$ and $S_2$ included (case tree, assuming " + obs_params + ")"
         if tree.complete else "not shown"),
        "holds, and more: the rank is 8 on $S_1$, $S_2$ too" if tree.complete else "open",
        ("structure.rank-condition", "confirmed with caveat", "rank $dO = 8$ except on $S_1$, $S_2$, which are "
         "\"out of the range of interest\"", "rank $dO = 8$ at every point, $S_1$ and $S_2$ included (complete case "
         "tree, assuming " + obs_params + "): locally observable everywhere, no exclusion needed")
        if tree.complete else None)
    row("the slides' case analysis", "cases $x_1 = x_2 = 0$; $x_3 = x_4 = 0$; and their refinements",
        "leaves uncovered: " + "; ".join(f"${g}$" for g in gaps) if gaps else "complete",
        "differs: incomplete" if gaps else "agrees",
        ("structure.cases", "logic gap", "the cases $x_1 = x_2 = 0$, $x_3 = x_4 = 0$ and their refinements, "
         "with $x_3 = x_4 = 0$ standing for $\\sin x_3 = \\sin x_4 = 0$",
         "they leave " + ", ".join(f"${g}$" for g in gaps) + " untreated; the conclusion still holds (the complete "
         "case tree, section 1.4)") if gaps else None)

    # ---------------------------------------------------------------- 2. accessibility
    Qc_pat = pattern(a["Qc"])
    q_ok = Qc_pat == claims["Q_pattern"]
    eq14_pat = pattern(a["Q"].matrix)
    eq14_ok = eq14_pat == claims["Q_pattern"]
    qt_ok = pattern(a["Qt"][:, :8]) == claims["Qt_pattern"]
    row("$Q(x)$, eq. (14)", "$(g_1, g_2, \\mathrm{ad}_f g_1, \\mathrm{ad}_f g_2, \\dots)$ and the printed "
                            "$8 \\times 16$ pattern",
        "the printed pattern is that of the per-input order $(g_1, \\mathrm{ad}_f g_1, \\dots, "
        "\\mathrm{ad}_f^7 g_1, g_2, \\dots, \\mathrm{ad}_f^7 g_2)$" + ("" if q_ok else " (it differs too)")
        + ("; in the order written in (14) it " + ("also matches" if eq14_ok else "does not")),
        "differs: column order" if (q_ok and not eq14_ok) else _verdict(q_ok),
        None if (q_ok and eq14_ok) else
        ("structure.q-order", "typo" if q_ok else "wrong statement",
         "$Q = (g_1, g_2, \\mathrm{ad}_f g_1, \\mathrm{ad}_f g_2, \\dots)$ in (14), and an $8 \\times 16$ pattern",
         "the printed pattern is that of the per-input order $(g_1, \\mathrm{ad}_f g_1, \\dots, \\mathrm{ad}_f^7 g_1, "
         "g_2, \\dots)$; the rank is the same in either order" if q_ok else "the printed pattern matches no order"))
    qt_all = qt_ok and a["top_right_zero"]
    row("swaps and $\\tilde Q$, eq. (15)", "pattern (15), $A$ trivial, $B = \\emptyset$",
        "pattern " + ("as printed" if qt_ok else "differs") + "; top-left block "
        f"${L(a['top_left'])}$, top-right block " + ("zero" if a["top_right_zero"] else "nonzero"),
        _verdict(qt_all), None if qt_all else ("structure.qt", "wrong statement", "pattern (15)", "differs"))
    gm = a["generic_minor"]
    row("generic minors of $Q$", "too complex to conclude",
        f"the toolkit's first full-rank minor of $Q$ has {a['generic_terms']} terms and "
        + ("factors" if gm.fully_factored else "does not factor within the budget")
        + "; other minors conclude (row 'accessibility away from $x_7 = x_8 = 0$')",
        "agrees that this minor is unwieldy; the question is decided below",
        ("structure.q-generic", "logic gap", "the generic minors are too complex, so no general result for "
         "accessibility", f"true of the first full-rank minor ({a['generic_terms']} terms), but the conclusion does "
         "not follow: brackets of brackets and a case tree decide it (row 'accessibility away from "
         "$x_7 = x_8 = 0$')"))
    c1_ok = sp.expand(a["det_D1"] - claims["c_1_det"]) == 0
    c1_sign = sp.expand(a["det_D1"] + claims["c_1_det"]) == 0
    row("$c_1 = \\{8, 10, 11, 12\\}$, $x_7 = x_8 = 0$", f"$\\det D_1 = {L(claims['c_1_det'])}$",
        f"$\\det D_1 = {L(a['det_D1'])}$", "agrees" if c1_ok else ("differs: sign only" if c1_sign else "differs"),
        None if c1_ok else ("structure.c1-det", "typo" if c1_sign else "wrong statement",
                            f"$\\det D_1 = {L(claims['c_1_det'])}$",
                            f"$\\det D_1 = {L(a['det_D1'])}$" + (" (the sign only; the zero set is the same)"
                                                                 if c1_sign else "")))
    sr = a["special_ranks"]
    row("$c_1$, condition", "rank $\\tilde Q < 8$ iff $x_4 = \\pi/2$",
        "on $x_7 = x_8 = 0$: rank $Q$ = " + ", ".join(f"{r.rank} on ${_case_latex(c)}$" for c, r in sr)
        + " (generic on each set): rank $< 8$ iff $\\cos x_3 \\cos x_4 = 0$", "differs: $x_3 = \\pm\\pi/2$ too",
        ("structure.c1-iff", "wrong statement", "rank $\\tilde Q < 8$ iff $x_4 = \\pi/2$ (on $x_7 = x_8 = 0$)",
         "rank $< 8$ iff $\\cos x_3 \\cos x_4 = 0$: $x_3 = \\pm\\pi/2$ and $x_4 = -\\pi/2$ as well, where the rank "
         "is 6 (4 where both vanish), as the printed $\\det D_1 \\propto \\cos^2 x_3 \\cos^2 x_4$ itself says"))
    row("equilibria", "accessible at every equilibrium with $x_7 = x_8 = 0$",
        "equilibria have $x_5 = \\dots = x_8 = 0$, $\\sin x_3 = \\sin x_4 = 0$, so "
        "$\\cos x_3, \\cos x_4 = \\pm 1$ and $\\det D_1 \\neq 0$", "agrees")
    atree = a["tree"]
    acc_params = ", ".join(f"${L(p)} \\neq 0$" for p in atree.parameter_factors)
    row("accessibility away from $x_7 = x_8 = 0$", "not concluded",
        (f"rank 8 at every point, from brackets up to depth {BRACKET_DEPTH} (case tree, assuming "
         + acc_params + ")") if atree.complete else "not shown everywhere",
        "left open by the slides; decided here: accessible everywhere" if atree.complete else "open",
        ("structure.accessible", "logic gap", "no general result for accessibility",
         f"the accessibility distribution has rank 8 at every point, from brackets up to depth {BRACKET_DEPTH} "
         "(complete case tree): locally accessible everywhere") if atree.complete else None)

    # ---------------------------------------------------------------- 3. eq. (12)
    rho = sp.Symbol("rho", positive=True)
    rho_val = sp.Rational(e["fixed"][bp.I_b] + e["fixed"][bp.I_p]) / e["fixed"][bp.m]
    delta_ok = sp.expand(e["delta"] - (bp.x**2 + bp.y**2 + rho_val)) == 0
    lp = e["fixed"][bp.l_p]
    plate_inside = rho_val > lp**2 / 2
    names12 = dict(NAMES)
    names12[rho] = r"\rho"

    def L12(expr):
        return latex(expr, names12)

    delta12 = sp.expand(e["delta"])

    def flist(content, factors, k):
        """c * prod(factors) / Delta^k with the Delta factor merged and c shown as its sign."""
        parts, net = [], -k
        for f_, m_ in factors:
            if sp.expand(f_ - delta12) == 0:
                net += m_
                continue
            ex = _rho_form(f_, (rho, rho_val))
            base = f"\\left({L12(ex)}\\right)" if len(sp.Add.make_args(ex)) > 1 else L12(ex)
            parts.append(base + (f"^{{{m_}}}" if m_ != 1 else ""))
        if net:
            parts.append(f"\\left(x^2 + y^2 + \\rho^2\\right)^{{{net}}}")
        head = "c" if content > 0 else "-c"
        return head + " \\cdot " + r" \cdot ".join(parts) if parts else head

    q_factors = e["q_det"][1]
    at_centre = []
    for f_, m_ in q_factors:
        v = sp.factor(f_.subs({bp.x: 0, bp.y: 0}))
        at_centre.append({"factor": L12(_rho_form(f_, (rho, rho_val))), "centre": L12(_rho_form(v, (rho, rho_val))),
                          "mult": m_})
    eq12 = {
        "rho": L12(rho_val), "rho_float": f"{float(rho_val):.4f}", "delta_ok": delta_ok,
        "plate_inside": plate_inside, "lp": L(lp),
        "q_ranks": [{"k": k, "cols": c, "r13": r13, "r12": r12} for (k, c, r12), (_, _, r13)
                    in zip(e["q_ranks"], a["depth_ranks"])],
        "o_ranks": [{"d": dd, "rows": n12, "r13": r13, "r12": r12, "rows13": n13}
                    for (dd, n12, r12), (_, n13, r13) in zip(e["o_ranks"], o["depth_ranks"])],
        "r7": flist(*e["r7"], e["r7_k"]), "B": flist(*e["B"], e["B_k"]), "q": flist(*e["q_det"], e["q_k"]),
        "at_centre": at_centre,
        "params": ", ".join(f"${L(p.symbol)} = {p.default}\\ \\mathrm{{{p.unit.replace(' ', '~')}}}$"
                            for p in bp.PARAMETERS),
    }
    ranks_same = all(r["r13"] == r["r12"] for r in eq12["q_ranks"]) and all(r["r13"] == r["r12"]
                                                                          for r in eq12["o_ranks"])
    row("eq. (12) vs (13)", "(implied) the structural properties found on (13) are those of the plant (12)",
        "same generic ranks at every depth (dO and Q); same $r_7$ singular set; the $Q$ minor on "
        "$\\dot\\alpha = \\dot\\beta = 0$ changes (Q is not feedback invariant), the accessibility "
        "distribution does not", "holds for the ranks; the Q minor differs" if ranks_same else "differs",
        ("structure.eq12", "confirmed with caveat", "(implied) the analysis of eq. (13) holds for the plant (12)",
         "the generic ranks of dO and Q agree at every depth and so does the $r_7$ singular set; a Q minor on "
         "$\\dot\\alpha = \\dot\\beta = 0$ changes (Q is not feedback invariant), the accessibility distribution "
         "does not") if ranks_same else ("structure.eq12", "wrong statement", "the analysis of (13) holds for (12)",
                                         "the ranks differ"))

    # ---------------------------------------------------------------- assemble
    def obs_label(j):
        return str(j + 1)

    def acc_label(j):
        return f"${_label_latex(a['a_labels'][j])}$"

    used_rows = sorted({r for n in tree.nodes for m in n.minors for r in m.rows})
    obs_rows = [{"n": r + 1, "word": _word_latex(words[r]), "row": L(S48[r, :])} for r in used_rows]
    used_cols = sorted({j for n in atree.nodes for m in n.minors for j in m.cols if j >= 4})
    bracket_cols = [{"label": _label_latex(a["a_labels"][j]), "col": L(a["A"][:, j].T)} for j in used_cols]
    ctx = {
        "title": "Ball and plate: observability and accessibility with rank conditions read from minors",
        "source": SOURCE,
        "summary": summary,
        "findings": [{**r["finding"], "where": f"Ball and plate, structural properties: {r['ref']}",
                      "evidence": f"[ballplate_structure.md: summary, {r['ref']}](ballplate_structure.md#"
                                  f"{r['finding']['id']})"} for r in summary if r["finding"]],
        "f13": L(d_model_f13()), "dO_shape": f"{S48.shape[0]} \\times {S48.shape[1]}",
        "toolkit_shape": f"{o['dO'].shape[0]} \\times {o['dO'].shape[1]}",
        "zero_words": len(o["dO"].zero_labels),
        "rows48": rows48,
        "dO_pattern": _pattern_latex(pat48[:8]), "dO_pattern_slides": _pattern_latex(claims["dO_pattern"]),
        "dOt_pattern": _pattern_latex(dOt_pat), "dOt_pattern_slides": _pattern_latex(claims["dOt_pattern"]),
        "dO_bad_rows": ", ".join(bad_rows),
        "rank": o["rank"].rank,
        "rank_text": (f"exact rank {o['rank'].rank} at a random rational point: a nonzero minor, so certain "
                      f"(failure bound {o['rank'].failure_bound:g})"),
        "depth_ranks": [{"d": dd, "rows": n, "rank": r} for dd, n, r in o["depth_ranks"]],
        "checks": checks, "slides_cases": slides_cases, "gaps": gaps,
        "obs_tree": _tree_context(tree, obs_label, True), "obs_rows": obs_rows, "obs_complete": tree.complete, "obs_params": obs_params,
        "Q_shape": f"{a['Q'].shape[0]} \\times {a['Q'].shape[1]}",
        "Q_pattern": _pattern_latex(Qc_pat), "Q_pattern_slides": _pattern_latex(claims["Q_pattern"]),
        "Q_eq14_pattern": _pattern_latex(eq14_pat), "Q_ok": q_ok, "Q_eq14_ok": eq14_ok,
        "Q_rank": a["rank"].rank, "Q_depth_ranks": [{"k": k, "cols": c, "rank": r} for k, c, r in a["depth_ranks"]],
        "swaps": [f"{kind} {i} $\\leftrightarrow$ {kind} {j}" for kind, i, j in claims["Q_swaps"]],
        "qt_cols": ", ".join(f"${_label_latex(c)}$" for c in a["qt_cols"]),
        "qt_rows": ", ".join(f"${L(sp.Symbol(r))}$" for r in a["qt_rows"]),
        "Qt_pattern": _pattern_latex(pattern(a["Qt"][:, :8]), dots=True),
        "Qt_pattern_slides": _pattern_latex(claims["Qt_pattern"], dots=True), "Qt_ok": qt_ok,
        "c1_cols": ", ".join(f"${_label_latex(a['qt_cols'][c - 1])}$" for c in claims["c_1"]),
        "D1": L(a["D1"]), "det_D1": L(a["det_D1"]), "det_D1_claim": L(claims["c_1_det"]),
        "det_full": L(a["det_full"]), "det_eq14": L(a["det_eq14"]), "c1_agrees": c1_ok, "c1_sign": c1_sign,
        "special_ranks": [{"case": _case_latex(c), "rank": r.rank, "bound": f"{r.failure_bound:.1e}"}
                          for c, r in sr],
        "generic_terms": a["generic_terms"],
        "generic_block": ", ".join(f"${_label_latex(c)}$" for c in a["generic_minor"].block_cols),
        "dist_history": ", ".join(map(str, a["dist"].rank_history)),
        "dist_basis": ", ".join(f"${_label_latex(lab)}$" for lab in a["dist"].labels),
        "n_brackets": a["n_brackets"], "A_shape": f"{a['A'].shape[0]} \\times {a['A'].shape[1]}",
        "bracket_depth": BRACKET_DEPTH, "bracket_cols": bracket_cols,
        "acc_tree": _tree_context(atree, acc_label, False), "acc_complete": atree.complete, "acc_params": acc_params,
        "eq12": eq12, "ranks_same": ranks_same,
        "snippet": README_SNIPPET.strip("\n"),
    }
    return ctx


def d_model_f13():
    model = bp.derive_model()
    return sp.Matrix.hstack(model.f13_x, model.g13_x)


#: The README example: the same analysis on a textbook system with the toolkit calls only
#: (tests/systems/test_ballplate_structure.py runs it as written).
README_SNIPPET = '''
import sympy as sp
from dynagen.symbolic.accessibility import accessibility_distribution
from dynagen.symbolic.observability import observability_codistribution
from dynagen.symbolic.rank import full_rank_minors, generic_rank, singular_set

# unicycle: x' = v cos(th), y' = v sin(th), th' = w, measured position (x, y)
px, py, th = x = sp.symbols("px py th")
f = sp.zeros(3, 1)
g = [sp.Matrix([sp.cos(th), sp.sin(th), 0]), sp.Matrix([0, 0, 1])]
h = sp.Matrix([px, py])

dO = observability_codistribution(f, g, h, x, depth=2)   # gradients of the observation space
print(generic_rank(dO, x).summary())                      # rank 3 = n, exact at a rational point
minors = full_rank_minors(dO, x)                          # factored full-rank minors
print(singular_set(minors).summary())                     # where they all vanish: nowhere
D = accessibility_distribution(f, g, x)                   # brackets of brackets, generic rank
print(D.summary())                                        # rank 3 with [g1, g2]: accessible
'''


def build() -> System:
    """The ``ballplate_structure`` system: two documents, no generated functions."""
    with step("eq. (12)-(13) (ballplate derivation)"):
        bp.derive_model()
    d = derive()
    with step("report context"):
        ctx = report_context(d)
    system = System("ballplate_structure", "Ball and plate: structural properties (slides eq. 13-15)")
    system.report(Document("ballplate_structure.md", "structure_report.md.jinja", ctx))
    system.add_document(Document("ballplate_structure.tex", "structure_report.tex.jinja", ctx))
    return system
