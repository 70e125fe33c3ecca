"""The errata: every disagreement of the derivation reports is in them, every row has its evidence, the file is
current, and what the slides' text findings compute is checked by hand here."""

from __future__ import annotations

import json
import re

import pytest

from dynagen.codegen.files import read_stamp, stamp
from dynagen.course import errata
from dynagen.findings import BASES, TAGS, Finding, FindingError, check_findings, errata_latex, errata_markdown
from _repo import GENERATED

REPORTS = ("delta", "ballplate", "ballplate_afl", "ballplate_structure")


def _errata_ids() -> set:
    return set(re.findall(r"^\| `([a-z0-9.\-]+)` \|", (GENERATED / "errata.md").read_text(), re.M))


def _summary_rows(name):
    """(first cell, verdict cell, finding cell) of each row of a report's summary table."""
    rows, keep = [], False
    for line in (GENERATED / f"{name}.md").read_text().splitlines():
        if line.startswith("## "):
            keep = line.startswith("## Summary")
            continue
        if keep and line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            rows.append((cells[0], cells[-2], cells[-1]))
    return rows[1:]  # the header


def test_errata_are_current():
    why = errata.errata_status(GENERATED)
    assert why is None, f"{why}: run make derive"


@pytest.mark.parametrize("name", REPORTS)
def test_every_disagreement_of_a_report_is_in_the_errata(name):
    """Read from the report itself: a row whose verdict says it differs names a finding, and the errata list it."""
    rows = _summary_rows(name)
    assert rows, f"{name}.md has no summary table"
    ids = _errata_ids()
    differing = [r for r in rows if "differs" in r[1]]
    assert differing, f"{name}.md: no disagreement at all (the slides have some in every section)"
    for ref, verdict, finding in rows:
        m = re.search(r"`([a-z0-9.\-]+)`", finding)
        if "differs" in verdict:
            assert m, f"{name}.md: {ref!r} differs but names no finding"
        if m:
            assert m.group(1) in ids, f"{name}.md: finding {m.group(1)} of {ref!r} is not in errata.md"


def test_summary_verdicts_say_what_the_finding_says():
    """No row reads 'agrees' above a disagreement: an agreement with a finding says which kind."""
    for name in REPORTS:
        for ref, verdict, finding in _summary_rows(name):
            if finding and verdict.strip("*") == "agrees":
                pytest.fail(f"{name}.md: {ref!r} reads plain 'agrees' but carries the finding {finding}")


def test_every_derived_finding_links_to_an_anchor_that_exists():
    for name in REPORTS:
        data = json.loads((GENERATED / f"{name}.findings.json").read_text())
        for f in data["findings"]:
            target = re.search(r"\]\(([^)#]+)#([^)]+)\)", f["evidence"])
            assert target, f["evidence"]
            text = (GENERATED / target.group(1)).read_text()
            assert f'<a id="{target.group(2)}"></a>' in text, f"{f['id']}: no anchor in {target.group(1)}"


def test_the_errata_hold_every_finding_once_and_nothing_else():
    groups = errata.collect(GENERATED)
    found = [f.id for _, fs in groups for f in fs]
    assert len(found) == len(set(found))
    assert set(found) == _errata_ids()
    derived = {f["id"] for n in REPORTS for f in json.loads((GENERATED / f"{n}.findings.json").read_text())["findings"]}
    assert derived <= set(found)
    experiments = GENERATED / errata.EXPERIMENTS_FILE
    assert experiments.exists(), "run make (the experiments' findings are recorded by `make`)"
    recorded = {f["id"] for f in json.loads(experiments.read_text())["findings"]}
    # The slides' control laws and paths: each has a simulated finding.
    assert {"delta.eq5", "delta.eq6", "delta.adaptive-sign", "delta.circle-z", "delta.joint-box",
            "delta.sigma-rank", "delta.adaptive-r", "ballplate.pd", "ballplate.paths"} <= recorded


def test_text_findings_do_their_arithmetic_right():
    """Recomputed here from Table 1 and Table 2 as printed (not from the generated modules)."""
    by_id = {f.id: f for f in errata.text_findings()}
    assert "$l_A/l_B = 0.5$" in by_id["delta.design-ratios"].right
    assert "$l_B/l_A = 2$" in by_id["delta.design-ratios"].right
    m, r, ib = 0.0109, 0.01, 4.3563e-7
    solid = 2 / 5 * m * r**2
    assert abs(ib / solid - 1) < 1e-3
    assert f"{abs(ib / solid - 1) * 100:.2g} %" in by_id["ballplate.table2-ib"].right
    assert f"{2 / 3 * m * r**2:.4g}" in by_id["ballplate.table2-ib"].right
    assert f"{0.1 * 0.2**2 / 3:.4g}" in by_id["delta.table1-ib"].right


def test_the_experiments_findings_are_current_for_a_run(tmp_path):
    """Rerun one experiment at the course's settings: the findings it reports are the ones recorded."""
    from dynagen.course.registry import registry

    result = registry()["ballplate-afl-circle"].run(tmp_path)
    recorded = {f["id"]: f for f in json.loads((GENERATED / errata.EXPERIMENTS_FILE).read_text())["findings"]}
    assert result.findings, "the circle run reports the slides' gains and the paths' reading"
    for f in result.findings:
        assert recorded.get(f["id"]) == f, f"{f['id']} changed since the errata were written: run make"


# ------------------------------------------------------------------------------------------- the format
def _finding(**kw):
    base = dict(id="toy.eq1", where="Toy, eq. (1)", tag="typo", printed="$a$", right="$b$", evidence="here",
                basis="symbolic")
    return Finding(**{**base, **kw})


@pytest.mark.parametrize("kw, message", [({"tag": "error"}, "tag 'error' is not one of"),
                                         ({"basis": "hunch"}, "basis 'hunch' is not one of"),
                                         ({"id": "Toy eq1"}, "is not of the form"),
                                         ({"right": " "}, "right is empty")])
def test_a_malformed_finding_is_refused_naming_what_is_allowed(kw, message):
    with pytest.raises(FindingError, match=message):
        _finding(**kw)


def test_a_repeated_id_is_refused():
    with pytest.raises(FindingError, match="used twice"):
        check_findings([_finding(), _finding(where="elsewhere")])


def test_rendering_has_one_row_per_finding_in_both_formats():
    fs = [_finding(), _finding(id="toy.eq2", tag="naming", printed="50 % of `x_1` & more", basis="text")]
    md = errata_markdown([("Toy", fs)], title="T", intro="I")
    assert len(re.findall(r"^\| `toy\.", md, re.M)) == 2
    tex = errata_latex([("Toy", fs)], title="T", intro="I")
    rows = [line for line in tex.splitlines() if line.startswith(r"\texttt{toy")]
    assert len(rows) == 2
    for row in rows:
        assert len(re.findall(r"(?<!\\)&", row)) == 5, row   # six cells: the '&' of the text is escaped
    assert r"50 \% of \texttt{x\_1} \& more" in tex
    assert tex.count(r"\begin{longtable}") == tex.count(r"\end{longtable}") == 1
    # every tag and basis is explained in both
    for key in list(TAGS) + list(BASES):
        assert key in md and key in tex


def test_json_files_carry_the_stamp_as_their_first_key(tmp_path):
    p = tmp_path / "x.findings.json"
    p.write_text(stamp(json.dumps({"findings": []}), p.name, "derivations/x.py", "(json)", "abc"))
    assert read_stamp(p)["input-hash"] == "abc"
    assert list(json.loads(p.read_text()))[0] == "stamp"


def test_an_unclassified_disagreement_stops_the_report():
    sp = pytest.importorskip("sympy")
    from dynagen.codegen.spec import derivation_report
    from dynagen.symbolic.report import compare

    x = sp.Symbol("x")
    c = compare("eq. (1)", "toy", x**2, 2 * x)
    with pytest.raises(ValueError, match=r"not classified; call .classify"):
        derivation_report("toy.md", title="Toy", source=None, parameter_table=None, parameters=(), comparisons=[c])
    c.classify("toy.eq1", "typo", "$x^2$", "$2x$")
    doc = derivation_report("toy.md", title="Toy", source=None, parameter_table=None, parameters=(), comparisons=[c])
    assert doc.context["findings"][0]["evidence"] == "[toy.md: eq. (1)](toy.md#toy.eq1)"
    with pytest.raises(ValueError, match="is for a disagreement"):
        compare("eq. (2)", "same", x, x).classify("toy.eq2", "typo", "a", "b")
