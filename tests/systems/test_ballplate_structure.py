"""Tests for derivations/ballplate_structure.py: ranks, minors, the slides' claims, the report.

The mathematics first (generic ranks of dO and Q on eq. 13 and eq. 12, the
x7 = x8 = 0 determinant as an exact identity and against numpy at random
points, every minor of both case trees against numpy), then the slides'
claims that agree and those that differ, then the generated report, then
the README snippet and the generic wrapper on a textbook system.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from dynagen.codegen.files import read_stamp
from dynagen.codegen.manifest import MANIFEST_SUFFIX, read_manifest, stale_reason
from dynagen.symbolic.exact_lie import FixedDenominatorCalculus
from dynagen.symbolic.lie import lie_bracket, lie_derivative
from _repo import ROOT, load_derivation

bp = load_derivation("ballplate")
bs = load_derivation("ballplate_structure")
X = bp.X
x1, x2, x3, x4, x5, x6, x7, x8 = X
E, g = bp.calE, bp.g
c3, c4, s3, s4 = sp.cos(x3), sp.cos(x4), sp.sin(x3), sp.sin(x4)


@pytest.fixture(scope="module")
def d():
    return bs.derive()


@pytest.fixture(scope="module")
def model():
    return bp.derive_model()


def _numeric(M, syms):
    return sp.lambdify(list(syms), M, modules="numpy")


def _random_point(rng, case=None):
    vals = {s: rng.uniform(-1.5, 1.5) for s in X}
    vals[E] = rng.uniform(0.3, 0.9)
    vals[g] = rng.uniform(5, 12)
    for s, v in (case or {}).items():
        vals[s] = float(v)
    return vals


# ---------------------------------------------------------------------------
# generic ranks, eq. (13) and eq. (12)
# ---------------------------------------------------------------------------


def test_generic_ranks_eq13(d):
    o, a = d.observability, d.accessibility
    assert o["S48"].shape == (48, 8)
    assert o["rank"].rank == 8 and o["rank"].failure_bound == 0
    assert a["Q"].shape == (8, 16)
    assert a["rank"].rank == 8 and a["rank"].failure_bound == 0
    # the rank is reached at depth 3 for both, not before
    assert [r for _, _, r in o["depth_ranks"]] == [2, 4, 6, 8, 8]
    assert [r for _, _, r in a["depth_ranks"]] == [2, 4, 6, 8]


def test_generic_ranks_eq12(d):
    e = d.eq12
    assert [r for _, _, r in e["q_ranks"]] == [2, 4, 6, 8]
    assert [r for _, _, r in e["o_ranks"]] == [2, 4, 6, 8, 8]
    assert [r for _, _, r in e["q_ranks"]] == [r for _, _, r in d.accessibility["depth_ranks"]]


def test_delta_calculus_matches_sympy_on_eq12(model, rng):
    """The exact rational Lie calculus used for eq. (12) against sympy's lie_bracket / lie_derivative."""
    S = bp.STATE
    fixed = {p.symbol: sp.Rational(str(p.default)) for p in bp.PARAMETERS}
    C = FixedDenominatorCalculus(S, (bp.alpha, bp.beta), fixed)
    C.set_denominator(list(model.f12) + list(model.g12))
    F = [C.element(e) for e in model.f12]
    G1 = [C.element(model.g12[i, 0]) for i in range(8)]
    f12 = model.f12.xreplace(fixed)
    g1 = model.g12[:, 0].xreplace(fixed)
    ad1 = lie_bracket(f12, g1, S)
    L3 = lie_derivative(sp.Matrix([bp.x]), f12, S, 3)[0]
    grad3 = [sp.diff(L3, s) for s in S]
    mine_ad = C.bracket(F, G1)
    mine_L3 = C.gradient(C.lie(C.lie(C.lie(C.element(bp.x), F), F), F))
    for _ in range(2):
        t = {s: sp.Rational(int(rng.integers(-900, 900)), 1000) for s in S}
        vals = C.point(t)
        sub = {s: t[s] for s in S if s not in (bp.alpha, bp.beta)}
        for ang in (bp.alpha, bp.beta):
            tt = t[ang]
            sub[sp.sin(ang)] = 2 * tt / (1 + tt**2)
            sub[sp.cos(ang)] = (1 - tt**2) / (1 + tt**2)
        for i in range(8):
            assert C.evaluate(mine_ad[i], vals) == sp.nsimplify(ad1[i].xreplace(sub))
            assert C.evaluate(mine_L3[i], vals) == sp.nsimplify(grad3[i].xreplace(sub))


# ---------------------------------------------------------------------------
# the x7 = x8 = 0 determinant
# ---------------------------------------------------------------------------


def test_x7_x8_determinant_exact(d):
    a = d.accessibility
    target = E**4 * g**4 * c3**2 * c4**2
    # Q in the order of eq. (14), first eight columns, on x7 = x8 = 0
    Q0 = a["Q"].matrix[:, :8].xreplace({x7: 0, x8: 0})
    assert sp.expand(Q0.det(method="berkowitz") - target) == 0
    assert sp.expand(a["det_eq14"] - target) == 0
    # the slides' D_1 (Q~ after their swaps, columns c_1) has the opposite sign
    assert sp.expand(a["det_D1"] + target) == 0
    assert sp.expand(a["det_full"] + target) == 0


def test_x7_x8_determinant_numeric(d, rng):
    a = d.accessibility
    Qf = _numeric(a["Q"].matrix[:, :8], list(X) + [E, g])
    for _ in range(5):
        p = _random_point(rng, {x7: 0, x8: 0})
        num = np.linalg.det(np.array(Qf(*[p[s] for s in list(X) + [E, g]]), dtype=float))
        ref = p[E]**4 * p[g]**4 * np.cos(p[x3])**2 * np.cos(p[x4])**2
        assert np.isclose(num, ref, rtol=1e-9, atol=1e-12)
    # away from x7 = x8 = 0 the same minor is something else
    p = _random_point(rng)
    num = np.linalg.det(np.array(Qf(*[p[s] for s in list(X) + [E, g]]), dtype=float))
    ref = p[E]**4 * p[g]**4 * np.cos(p[x3])**2 * np.cos(p[x4])**2
    assert not np.isclose(num, ref, rtol=1e-6)


@pytest.mark.parametrize("which", ["observability", "accessibility"])
def test_every_tree_minor_matches_numpy(d, rng, which):
    part = getattr(d, which)
    M = part["S48"] if which == "observability" else part["A"]
    syms = list(X) + [E, g]
    Mf = _numeric(M, syms)
    tree = part["tree"]
    assert tree.complete
    for node in tree.nodes:
        case = dict(node.case)
        for m in node.minors:
            detf = sp.lambdify(syms, m.det, modules="numpy")
            for _ in range(2):
                p = _random_point(rng, case)
                A = np.array(Mf(*[p[s] for s in syms]), dtype=float)
                sub = A[np.ix_(m.rows, m.cols)]
                assert np.isclose(np.linalg.det(sub), detf(*[p[s] for s in syms]), rtol=1e-8, atol=1e-10), \
                    (which, node.case, m.rows, m.cols)


def test_eq12_minors(d):
    e = d.eq12
    _, r7 = e["r7"]
    delta = sp.expand(e["delta"])
    state_factors = {f for f, _ in r7 if sp.expand(f - delta) != 0}
    assert state_factors == {sp.cos(bp.alpha), sp.cos(bp.beta)}
    assert dict((f, m) for f, m in r7)[sp.cos(bp.alpha)] == 2
    # the Q minor on dalpha = dbeta = 0 is not cos^2 cos^2: the input transformation changes it
    _, qf = e["q_det"]
    trig_free = [f for f, _ in qf if not f.has(sp.cos) and sp.expand(f - delta) != 0]
    assert trig_free, "expected a factor x^2 + y^2 - rho^2"
    # at the plate's centre its zero set is cos(alpha) cos(beta) = 0 again
    at_centre = sp.Mul(*[sp.factor(f.subs({bp.x: 0, bp.y: 0})) ** m for f, m in qf])
    assert {f for f in sp.factor_list(at_centre)[1] if f[0].has(sp.cos)} == {(sp.cos(bp.alpha), 2),
                                                                           (sp.cos(bp.beta), 2)}


# ---------------------------------------------------------------------------
# the slides' claims
# ---------------------------------------------------------------------------


def test_slides_row_set_determinants_agree(d):
    checks = {c.name: c for c in d.observability["checks"]}
    assert set(checks) == {f"r_{i}" for i in range(1, 9)}
    assert all(c.agrees for c in checks.values())
    # and are genuine: r_1's D block, written out
    assert sp.expand(checks["r_1"].det_D + 2 * E**4 * g**2 * x1**2 * s3 * c4) == 0
    assert sp.expand(checks["r_7"].det_D - E**4 * g**4 * c3**2 * c4**2) == 0
    assert checks["r_8"].det_D == E**4 * g**4


def test_slides_conditions_that_differ(d):
    checks = {c.name: c for c in d.observability["checks"]}
    # sin x3 = 0 also at x3 = pi, cos x4 = 0 also at -pi/2
    assert (x3, sp.pi) in checks["r_1"].derived_atoms and (x3, sp.pi) not in checks["r_1"].claimed_atoms
    assert (x4, -sp.pi / 2) in checks["r_1"].derived_atoms
    # r_8 is a nonzero constant: it vanishes nowhere, the slides give a condition
    assert checks["r_8"].derived_atoms == () and checks["r_8"].claimed_atoms
    # r_5's zero set is as printed
    assert set(checks["r_5"].derived_atoms) == {(x5, 0)}


def test_slides_dO_patterns(d):
    claims = bs.slides_claims()
    pat = bs.pattern(d.observability["S48"][:8, :])
    differing = [i + 1 for i in range(8) if pat[i] != claims["dO_pattern"][i]]
    assert differing == [6]
    assert pat[5] == tuple("* * 0 * 0 0 * *".split())
    assert bs.pattern(d.observability["S48t"][:8, :]) == claims["dOt_pattern"]


def test_slides_case_analysis_has_gaps(d):
    first = d.observability["slides_cases"][0]
    status = {comp: cov[0] for comp, cov in first["components"]}
    assert status[(x1, x2)] == "case"
    assert status[(x1, s4)] == "none"
    assert status[(x2, s3)] == "none"
    assert status[(s3, s4)] == "partly"
    assert status[(c3, c4)] == "excluded"


def test_rank_condition_holds_everywhere(d):
    tree = d.observability["tree"]
    assert tree.complete
    assert set(tree.parameter_factors) == {E, g, E - 1}
    # the slides' excluded sets are not singular: e.g. x3 = pi/2 at rest in the centre
    cases = [dict(n.case) for n in tree.nodes]
    assert {x1: 0, x2: 0, x3: sp.pi / 2, x4: 0, x5: 0, x6: 0} in cases


def test_slides_Q_claims(d):
    a = d.accessibility
    claims = bs.slides_claims()
    assert bs.pattern(a["Qc"]) == claims["Q_pattern"]          # printed per input chain ...
    assert bs.pattern(a["Q"].matrix) != claims["Q_pattern"]    # ... not in the order of eq. (14)
    assert bs.pattern(a["Qt"][:, :8]) == claims["Qt_pattern"]
    assert a["top_right_zero"]
    assert a["qt_cols"][7] == "ad_f^2 g1" and a["qt_cols"][9] == "ad_f^3 g1"
    ranks = {tuple(sorted(c.items(), key=lambda kv: str(kv[0]))): r.rank for c, r in a["special_ranks"]}
    # "rank < 8 iff x4 = pi/2" differs: x3 = pi/2 drops the rank too
    assert ranks[((x3, sp.pi / 2), (x7, 0), (x8, 0))] == 6
    assert ranks[((x4, sp.pi / 2), (x7, 0), (x8, 0))] == 6
    assert ranks[((x7, 0), (x8, 0))] == 8
    assert a["generic_terms"] > 100  # the slides' "too complex" remark


def test_accessible_everywhere(d):
    tree = d.accessibility["tree"]
    assert tree.complete
    assert set(tree.parameter_factors) == {E, g}
    dets = [m.det for m in tree.nodes[0].minors]
    assert dets == [4 * E**4 * x1**4, 4 * E**4 * x2**4]


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------


def test_report_is_fresh_and_contains_the_claims(d):
    manifest = ROOT / "generated" / f"ballplate_structure{MANIFEST_SUFFIX}"
    assert manifest.exists(), f"generated/{manifest.name} is missing: run make derive"
    man = read_manifest(manifest)
    reason = stale_reason(man)
    assert reason is None, f"generated/ballplate_structure.* is stale ({reason}): run make derive"
    assert set(man.outputs) == {"ballplate_structure.md", "ballplate_structure.tex",
                                "ballplate_structure.findings.json"}
    for name in ("ballplate_structure.md", "ballplate_structure.tex"):
        path = ROOT / "generated" / name
        stamp = read_stamp(path)
        assert stamp is not None and stamp["input-hash"] == man.input_hash, f"{name} is stale: run make derive"
        text = path.read_text()
        for c in d.observability["checks"]:
            assert c.name.replace("_", "_") in text
            assert sp.latex(c.claimed, symbol_names=bs.NAMES) in text
        for phrase in ["differs: sign only", "differs: column order", "holds, and more: the rank is 8 on",
                       "left open by the slides; decided here: accessible everywhere", "differs: incomplete",
                       "x_{1} = 0 \\wedge \\sin{\\left(x_{4} \\right)} = 0"]:
            assert phrase in text, (name, phrase)
    md = (ROOT / "generated" / "ballplate_structure.md").read_text()
    assert "| 21 | $L_{g_1} L_f^{2} h_1$ |" in md
    assert "```python" in md and "observability_codistribution(f, g, h, x, depth=2)" in md


# ---------------------------------------------------------------------------
# the README snippet and the generic wrapper
# ---------------------------------------------------------------------------


def test_readme_snippet_runs(tmp_path):
    script = tmp_path / "snippet.py"
    script.write_text(bs.README_SNIPPET)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "generic rank 3 of a" in out.stdout
    assert "full rank everywhere" in out.stdout
    assert "generic rank 3 of n = 3" in out.stdout


def test_analyze_structure_on_the_unicycle():
    px, py, th = x = sp.symbols("px py th")
    f = sp.zeros(3, 1)
    gs = [sp.Matrix([sp.cos(th), sp.sin(th), 0]), sp.Matrix([0, 0, 1])]
    res = bs.analyze_structure(f, gs, sp.Matrix([px, py]), x, depth=2, bracket_depth=2)
    assert res.observable and res.accessible
    assert res.Q_rank.rank == 2          # drift-free: ad_f g = 0, Q alone misses [g1, g2]
    assert res.distribution.rank == 3
    # measuring px only: py never enters the observation space
    res2 = bs.analyze_structure(f, gs, sp.Matrix([px]), x, depth=3, bracket_depth=2)
    assert not res2.observable and res2.dO_rank.rank == 2


def test_case_tree_reports_a_rank_drop():
    y1, y2 = sp.symbols("y1 y2")
    M = sp.Matrix([[y1, 0], [0, y2], [y2, 1]])  # rank < 2 only at y1 = y2 = 0
    tree = bs.case_tree(M, [y1, y2])
    assert not tree.complete
    assert [dict(n.case) for n in tree.rank_drops] == [{y1: 0, y2: 0}]
    # a linear pendulum-like tall matrix of constant full rank closes at the root
    tree2 = bs.case_tree(sp.Matrix([[1, y1], [0, 1]]), [y1], target=2)  # one symbol, rank 2 asked for
    assert tree2.complete and len(tree2.nodes) == 1
