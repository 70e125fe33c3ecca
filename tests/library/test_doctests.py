"""Every ``>>>`` example in ``src/dynagen`` runs and gives the output it shows.

The modules are found by reading the source for ``>>>`` lines, so collection imports nothing and a run
imports only the modules that carry examples (matplotlib, dask and the CLI stay out). Each module's examples
are run by the standard library's doctest, with no option flags: an example shows its output exactly.

An example must also run: one skipped with ``# doctest: +SKIP`` fails here unless the external resource it
needs is named in ``NEEDS_RESOURCE``, and a ``>>>`` line the doctest finder never reaches (in a comment, or in
a docstring of an object the module only imports) fails too, since nobody would notice it going stale.
"""

from __future__ import annotations

import doctest
import importlib
import io
import re

import pytest

from _repo import ROOT

SRC = ROOT / "src" / "dynagen"
PROMPT = re.compile(r"^\s*>>> ", re.M)

#: Module -> the external resource that its skipped examples need (none at present; a C compiler would be one).
NEEDS_RESOURCE: dict[str, str] = {}


def _modules_with_examples() -> list[str]:
    names = []
    for path in sorted(SRC.rglob("*.py")):
        if PROMPT.search(path.read_text(encoding="utf-8")):
            names.append(".".join(("dynagen", *path.relative_to(SRC).with_suffix("").parts)).removesuffix(".__init__"))
    return names


MODULES = _modules_with_examples()


def test_the_examples_are_found():
    # The scan is what the other tests stand on; an empty list would make them vanish, not fail.
    assert "dynagen.model" in MODULES and "dynagen.symbolic.lie" in MODULES, MODULES


@pytest.mark.parametrize("name", MODULES)
def test_module_examples_run_as_written(name):
    module = importlib.import_module(name)
    tests = doctest.DocTestFinder(exclude_empty=True).find(module, name)
    found = sum(len(t.examples) for t in tests)
    in_source = len(PROMPT.findall(SRC.joinpath(*name.split(".")[1:]).with_suffix(".py").read_text(encoding="utf-8")))
    assert found == in_source, (f"{name}: {in_source} '>>>' lines in the source, {found} reached by doctest; an "
                                f"example outside a docstring of the module's own objects never runs")

    skipped = [f"{t.name} line {(t.lineno or 0) + ex.lineno + 1}: {ex.source.strip()}"
               for t in tests for ex in t.examples if ex.options.get(doctest.SKIP, False)]
    if name not in NEEDS_RESOURCE:
        assert not skipped, f"{name}: examples skipped with +SKIP, which never run:\n" + "\n".join(skipped)

    out = io.StringIO()
    runner = doctest.DocTestRunner(optionflags=0)
    for t in tests:
        runner.run(t, out=out.write)
    assert runner.failures == 0, f"{name}: {runner.failures} of {runner.tries} examples fail\n{out.getvalue()}"
    assert runner.tries + len(skipped) == found
