"""The generated reports are well formed: the LaTeX twin compiles where a TeX installation exists."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from _repo import GENERATED


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="no pdflatex on this machine")
def test_structure_report_tex_compiles(tmp_path):
    src = GENERATED / "ballplate_structure.tex"
    (tmp_path / src.name).write_text(src.read_text())
    out = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", src.name], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:]
    assert (tmp_path / "ballplate_structure.pdf").stat().st_size > 10_000


@pytest.mark.parametrize("name", sorted(p.name for p in GENERATED.glob("*.md")))
def test_markdown_reports_have_balanced_math(name):
    """Every display-math block is closed and no Python repr leaked into the text."""
    text = (GENERATED / name).read_text()
    assert text.count("$$") % 2 == 0
    for leak in ("<sympy", "object at 0x", "\\text{nan}", "\\tilde{\\infty}"):
        assert leak not in text, leak
