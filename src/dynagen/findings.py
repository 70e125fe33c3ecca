"""Findings: what a source (slides, a paper) prints, what is right, and the evidence, one row each.

A derivation compares a source's printed equations with its own
(:class:`dynagen.symbolic.report.Comparison`); an experiment measures what a
printed law or path does. Each disagreement, and each agreement that needs a
qualification, becomes a :class:`Finding` with a stable id, a tag from
:data:`TAGS` and the kind of evidence from :data:`BASES`. :func:`errata_markdown`
and :func:`errata_latex` lay a list of findings out as one errata document.

This module is plain Python (no sympy, no jinja2): ``dynagen run`` writes the
errata at run time.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass

from .errors import DynagenError

__all__ = ["TAGS", "BASES", "Finding", "FindingError", "check_findings", "errata_markdown", "errata_latex"]

#: What kind of finding a row is, and what the tag means.
TAGS = {
    "typo": "a misprint: what was meant is clear from the source's own context (another equation, the units)",
    "wrong statement": "the printed equation or claim is false, and no misprint explains it",
    "ambiguity": "the source admits more than one reading; the row names the reading chosen and why",
    "logic gap": "the conclusion does not follow from what is shown, whether or not it is true",
    "confirmed with caveat": "the claim holds, with a qualification a reader needs",
    "naming": "a symbol, a caption or a reference given inconsistently",
    "assumption": "a simplification or a value the model needs and the source does not state",
}

#: How a finding is established, strongest first: how sure we are.
BASES = {
    "symbolic": "exact symbolic identity (sympy: the expanded difference, a determinant, a factorization)",
    "numeric": "computed from the source's own numbers (parameters, gains), exact arithmetic or floating point",
    "simulation": "closed-loop or open-loop simulation of the printed law or path (CVODES/RODAS, stated tolerance)",
    "text": "the source's own text, quoted (one place against another)",
}

_ID = re.compile(r"^[a-z][a-z0-9]*(\.[a-z0-9][a-z0-9-]*)+$")


class FindingError(DynagenError, ValueError):
    """A finding without a valid id, tag or basis, or two findings with one id."""


@dataclass(frozen=True)
class Finding:
    """One row of the errata.

    Attributes
    ----------
    id : str
        Stable, dotted, lower case: ``"<system>.<place>"`` (``"delta.eq3-c"``).
    where : str
        Where the source prints it (``"Delta robot, eq. (3), C"``).
    tag : str
        A key of :data:`TAGS`.
    printed : str
        What the source prints (Markdown with ``$...$`` math).
    right : str
        What is right, or for ``"ambiguity"`` the reading chosen and why.
    evidence : str
        Where the evidence is (a relative link) and the figure that settles it.
    basis : str
        A key of :data:`BASES`.
    """

    id: str
    where: str
    tag: str
    printed: str
    right: str
    evidence: str
    basis: str

    def __post_init__(self):
        if not _ID.match(self.id):
            raise FindingError(f"finding id {self.id!r} is not of the form 'system.place' (lower case, digits, "
                               "'-' and '.')")
        if self.tag not in TAGS:
            raise FindingError(f"finding {self.id}: tag {self.tag!r} is not one of {sorted(TAGS)}")
        if self.basis not in BASES:
            raise FindingError(f"finding {self.id}: basis {self.basis!r} is not one of {sorted(BASES)}")
        for name in ("where", "printed", "right", "evidence"):
            if not str(getattr(self, name)).strip():
                raise FindingError(f"finding {self.id}: {name} is empty; every row says what is printed, what is "
                                   "right and where the evidence is")

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Finding":
        return cls(**{k: d[k] for k in ("id", "where", "tag", "printed", "right", "evidence", "basis")})


def check_findings(findings) -> list:
    """The findings as :class:`Finding` objects, refusing a repeated id (ids are what other documents cite)."""
    out, seen = [], {}
    for f in findings:
        f = f if isinstance(f, Finding) else Finding.from_dict(f)
        if f.id in seen:
            raise FindingError(f"finding id {f.id!r} is used twice: {seen[f.id]!r} and {f.where!r}")
        seen[f.id] = f.where
        out.append(f)
    return out


def _cell(text: str) -> str:
    """Markdown table cell: no line breaks, no bare pipes."""
    return " ".join(str(text).split()).replace("|", "\\|")


def errata_markdown(groups, *, title: str, intro: str, header: str = "") -> str:
    """The errata as Markdown.

    Parameters
    ----------
    groups : sequence of (str, sequence of Finding)
        Section heading and its findings, in document order.
    title, intro : str
    header : str
        Put first (the do-not-edit stamp).
    """
    groups = [(name, check_findings(fs)) for name, fs in groups]
    check_findings([f for _, fs in groups for f in fs])
    allf = [f for _, fs in groups for f in fs]
    lines = ([header] if header else []) + [f"# {title}", "", intro, ""]
    counts = {t: sum(f.tag == t for f in allf) for t in TAGS}
    lines += ["| tag | findings | meaning |", "|---|---|---|"]
    lines += [f"| {t} | {n} | {TAGS[t]} |" for t, n in counts.items()]
    lines += ["", "How sure: each row names its basis.", "", "| basis | findings | meaning |", "|---|---|---|"]
    lines += [f"| {b} | {sum(f.basis == b for f in allf)} | {m} |" for b, m in BASES.items()]
    for name, fs in groups:
        if not fs:
            continue
        lines += ["", f"## {name}", "", "| id | where | tag | the slides print | what is right | evidence | basis |",
                  "|---|---|---|---|---|---|---|"]
        for f in fs:
            lines.append("| " + " | ".join(_cell(v) for v in (f"`{f.id}`", f.where, f.tag, f.printed, f.right,
                                                                f.evidence, f.basis)) + " |")
    return "\n".join(lines) + "\n"


_TEX_SPECIAL = {"&": r"\&", "%": r"\%", "#": r"\#", "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
                "^": r"\textasciicircum{}", "\\": r"\textbackslash{}"}


def _tex_text(s: str) -> str:
    """Markdown prose to LaTeX: ``$math$`` kept, ``**bold**``, `` `code` `` and ``[text](link)`` converted."""
    out = []
    for k, part in enumerate(re.split(r"(\$[^$]+\$)", s)):
        if k % 2:
            out.append(part)
            continue
        part = re.sub(r"\[([^\]]+)\]\([^)]+\)", r"\1", part)
        pieces = re.split(r"(\*\*[^*]+\*\*|`[^`]+`)", part)
        for j, p in enumerate(pieces):
            if j % 2:
                inner = "".join(_TEX_SPECIAL.get(ch, ch) for ch in p.strip("*`"))
                out.append(r"\textbf{" + inner + "}" if p.startswith("**") else r"\texttt{" + inner + "}")
            else:
                out.append("".join(_TEX_SPECIAL.get(ch, ch) for ch in p))
    return "".join(out)


def errata_latex(groups, *, title: str, intro: str, header: str = "") -> str:
    """The same errata as a LaTeX document (``longtable``), one row per finding."""
    groups = [(name, check_findings(fs)) for name, fs in groups]
    check_findings([f for _, fs in groups for f in fs])
    lines = ([header] if header else []) + [
        r"\documentclass[10pt]{article}", r"\usepackage[margin=1.5cm,landscape]{geometry}",
        r"\usepackage{amsmath,amssymb,longtable,array}", r"\begin{document}", r"\section*{" + _tex_text(title) + "}",
        _tex_text(intro), "",
        r"\begin{description}"]
    lines += [r"\item[" + _tex_text(t) + "] " + _tex_text(m) for t, m in TAGS.items()]
    lines += [r"\end{description}", r"\begin{description}"]
    lines += [r"\item[" + _tex_text(b) + "] " + _tex_text(m) for b, m in BASES.items()]
    lines.append(r"\end{description}")
    for name, fs in groups:
        if not fs:
            continue
        lines += [r"\subsection*{" + _tex_text(name) + "}",
                  r"\begin{longtable}{>{\raggedright}p{2.6cm}>{\raggedright}p{2.4cm}>{\raggedright}p{1.6cm}"
                  r">{\raggedright}p{4.6cm}>{\raggedright}p{5.4cm}>{\raggedright\arraybackslash}p{4.6cm}}",
                  r"id & where & tag & the slides print & what is right & evidence (basis) \\ \hline \endhead"]
        for f in fs:
            cells = [r"\texttt{" + _tex_text(f.id) + "}", _tex_text(f.where), _tex_text(f.tag),
                     _tex_text(" ".join(f.printed.split())), _tex_text(" ".join(f.right.split())),
                     _tex_text(" ".join(f.evidence.split())) + f" ({_tex_text(f.basis)})"]
            lines.append(" & ".join(cells) + r" \\ \hline")
        lines.append(r"\end{longtable}")
    lines.append(r"\end{document}")
    return "\n".join(lines) + "\n"
