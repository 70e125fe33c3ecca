"""dynagen: derive mechatronic models symbolically, emit fast numeric code, simulate and control.

``import dynagen as dg`` is the front door to the runtime::

    import numpy as np
    import dynagen as dg

    beam = dg.Model("ballbeam")
    ref = dg.sinusoids([0.0], [[(0.4, np.pi / 5, 0.0)]], "r_d")
    law = dg.ApproximateLinearization(beam, ref, prefix="afl", poles=[-1, -2, -3, -4])
    run = dg.track(beam, law, np.linspace(0.0, 20.0, 2001))

It offers the public names (each module's ``__all__``, as ``from .<module> import *`` would) of

* :mod:`dynagen.errors`: :class:`DynagenError`, :class:`DynagenWarning` and the errors shared by layers;
* :mod:`dynagen.model`: :class:`Model`, the one model object at run time;
* :mod:`dynagen.control`: :class:`Controller`, the base of every law;
* :mod:`dynagen.simulate`: :func:`simulate`, :func:`track`, :func:`simulate_batch`, :class:`Plant`, ...;
* :mod:`dynagen.laws`: the generic control laws, which run on any :class:`Model`;
* :mod:`dynagen.trajectories`: :class:`Path` and its builders (``sinusoids``, ``circle``, ...);
* :mod:`dynagen.metrics`: time averages of a run (``time_rms``, ``time_mean``).

The authoring API, :class:`~dynagen.authoring.System`, :class:`~dynagen.authoring.TreeSystem` (robot
descriptions) and :func:`~dynagen.authoring.derive`, is reachable as ``dg.System``, ``dg.TreeSystem`` and
``dg.derive``; it imports sympy, so it is imported when first touched (and a star import leaves it out).

``dynagen.simulate`` is the function, as after ``from .simulate import *``, whatever was imported first;
the module of that name is ``importlib.import_module("dynagen.simulate")``.

Importing the package imports none of those modules either: the first front-door name touched imports
all of them (numpy and CasADi; never sympy, jinja2 or matplotlib). Everything that imports a part of
the package imports the package first, and some parts need no runtime: a no-op ``dynagen derive``
reads manifests and hashes files, and a generated numpy module
(``dynagen.generated.<system>_numpy``) runs with numpy alone; neither should pay for CasADi.

Not offered here, imported from their modules: the plots (matplotlib), the working volume
(:mod:`dynagen.workspace`, scipy's Qhull), identification and sweeps, the symbolic toolkit and code
generation (sympy, jinja2), each system's own classes (:mod:`dynagen.systems.delta`,
:mod:`dynagen.systems.ballplate`) and the course's material (:mod:`dynagen.course`).
"""

from __future__ import annotations

import importlib
import sys
import types

__version__ = "0.1.0"

#: The modules whose ``__all__`` make up the front door, in the order their names are listed.
_RUNTIME = ("errors", "model", "control", "simulate", "laws", "trajectories", "metrics")

#: The authoring API's names: touching one imports :mod:`dynagen.authoring` and with it sympy.
_AUTHORING = ("System", "TreeSystem", "derive")


def _front_door() -> list:
    """Bind the public names of every :data:`_RUNTIME` module on the package, once, and return them in order.

    ``__all__`` is set last, so a module that fails to import leaves the front door to be bound again.
    """
    found = globals().get("__all__")
    if found is not None:
        return found
    names = []
    for module_name in _RUNTIME:
        module = importlib.import_module(f"{__name__}.{module_name}")
        globals().update((name, getattr(module, name)) for name in module.__all__)
        names.extend(module.__all__)
    globals()["__all__"] = names
    return names


def __getattr__(name: str):
    """Resolve a front-door name on first use (PEP 562); ``System`` and ``derive`` import the authoring API."""
    if name in _AUTHORING:
        value = getattr(importlib.import_module(f"{__name__}.authoring"), name)
        globals()[name] = value
        return value
    if name == "__all__":
        return _front_door()
    # Dunder and private probes (copy, pickle, doctest and pytest make several) are never front-door names,
    # nor is a submodule not yet imported, which `from dynagen import plots` asks for here before importing
    # it: neither should import the runtime.
    if not name.startswith("_") and not _unimported_submodule(name) and name in _front_door():
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list:
    """The package's names with the front door's and the authoring API's (this imports the runtime)."""
    return sorted({*globals(), *_front_door(), *_AUTHORING})


def _unimported_submodule(name: str) -> bool:
    """Whether ``dynagen.<name>`` is a submodule that is not one of the front door's modules."""
    if name in _RUNTIME:
        return False
    import importlib.util

    return importlib.util.find_spec(f"{__name__}.{name}") is not None


class _Package(types.ModuleType):
    """The package's module type: a front-door name survives the import of the submodule of the same name.

    Python binds a submodule on its package when it is first imported, whoever imports it. Where a runtime
    module exports its own name (:func:`dynagen.simulate.simulate`), ``dynagen.simulate`` is that name, as
    after ``from .simulate import *``, whether or not ``from dynagen.simulate import track`` ran first.
    """

    def __setattr__(self, name, value):
        if name in _RUNTIME and isinstance(value, types.ModuleType) and name in getattr(value, "__all__", ()):
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
