"""The public authoring API: declare a mechatronic system, ask for what you need, emit its code.

:class:`System` (:mod:`dynagen.authoring.system`, whose docstring walks through a script) declares a
system by its coordinates, parameters, energies and inputs; :class:`TreeSystem`
(:mod:`dynagen.authoring.tree`) declares one by its kinematic tree, from a URDF or a DH table, and
derives it by recursive Newton-Euler. :func:`derive` is the Python twin of ``dynagen derive``.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import AuthoringError
from .system import System
from .tree import LOADERS, TreeSystem, from_tree, from_urdf, urdf_system

__all__ = ["System", "TreeSystem", "AuthoringError", "derive", "from_urdf", "from_tree", "urdf_system", "LOADERS"]


def derive(scripts, out, *, force: bool = False, check: bool = False):
    """Derive scripts into ``out`` (the Python twin of ``dynagen derive SCRIPT... --out OUT``).

    Returns
    -------
    list of dynagen.codegen.emit.ScriptResult
    """
    from ..codegen.emit import derive_scripts

    if isinstance(scripts, (str, Path)):
        scripts = [scripts]
    return derive_scripts(scripts, out, force=force, check=check, loaders=LOADERS)
