"""Every error dynagen raises on purpose, under one base class.

A leaf module: it imports nothing of the package, so any module may import it (python-control keeps
its exceptions the same way, in ``control/exception.py``). Catch :class:`DynagenError` to catch
anything dynagen refused; each subclass also keeps the builtin base it had (``ValueError``,
``RuntimeError``), so code that caught those still does. The warnings dynagen issues derive from
:class:`DynagenWarning`, so one filter silences or raises all of them.

Most errors are defined beside the code that raises them and derive from :class:`DynagenError` there;
this module holds the base classes and the errors that one layer raises and another catches.

Examples
--------
>>> from dynagen.errors import DynagenError, RobotDescriptionError
>>> try:
...     raise RobotDescriptionError("joint 'elbow' has no parent link")
... except DynagenError as exc:
...     print(type(exc).__name__, isinstance(exc, ValueError))
RobotDescriptionError True
"""

from __future__ import annotations

__all__ = ["DynagenError", "DynagenWarning", "AuthoringError", "RobotDescriptionError"]


class DynagenError(Exception):
    """Base of every error dynagen raises on purpose; the message names what is wrong and what is allowed."""


class DynagenWarning(UserWarning):
    """Base of every warning dynagen issues (``warnings.simplefilter("error", DynagenWarning)`` raises them all)."""


class AuthoringError(DynagenError, ValueError):
    """A declaration that cannot be right; the message names what is wrong and what is allowed.

    Raised by :mod:`dynagen.authoring` where a system is declared and caught by :mod:`dynagen.codegen.emit`,
    which reports it for the script that made it; it lives here so that code generation needs nothing of
    the authoring layer above it.
    """


class RobotDescriptionError(DynagenError, ValueError):
    """A robot description (URDF, DH table, kinematic tree) that dynagen cannot derive, naming the element."""
