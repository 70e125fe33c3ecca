"""Where the tests find the repository, and the derivation scripts loaded the way ``dynagen derive`` loads them.

Imported by ``tests/conftest.py`` and by test modules (``tests/`` is on ``sys.path`` through pytest's
``pythonpath`` setting in pyproject.toml), so the repository root is computed here and nowhere else.
"""

from __future__ import annotations

import sys
from pathlib import Path

from dynagen.codegen.files import exec_file

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"
DERIVATIONS = ROOT / "derivations"
README = ROOT / "README.md"


def load_derivation(name: str, folder: Path = DERIVATIONS):
    """The derivation script ``folder/<name>.py`` as a module, imported by path as ``dynagen derive`` does.

    Parameters
    ----------
    name : str
        The script's stem, e.g. ``"ballplate"``; it is also the module's name in ``sys.modules``.
    folder : Path
        The folder of the script; default ``derivations/``.

    Returns
    -------
    module
        Loaded once per session: a second call, or a script that imports it (``import ballplate as bp`` in
        ``ballplate_afl.py``), gets the same module, so the two see the same symbols.

    Notes
    -----
    The folder is on ``sys.path`` only while the script runs, as in ``dynagen derive``: a script imports its
    sibling parts by name at module level; nothing else the tests import can resolve to a derivation script.
    """
    path = (folder / f"{name}.py").resolve()
    loaded = sys.modules.get(name)
    if loaded is not None:
        # A stale or foreign module of that name would make the test check something else than the script.
        if Path(getattr(loaded, "__file__", "") or "").resolve() != path:
            raise RuntimeError(f"{name!r} is already the module {loaded!r}, not {path}")
        return loaded
    sys.path.insert(0, str(path.parent))
    try:
        return exec_file(name, path)
    finally:
        sys.path.remove(str(path.parent))
