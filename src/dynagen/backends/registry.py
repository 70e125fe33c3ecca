"""The one table of simulation backends: each name, the module that runs it, and what it can do.

:func:`dynagen.simulate.simulate` and :func:`dynagen.simulate.simulate_batch` look a backend up here,
refuse the options its entry says it cannot honour, and follow its ``fallback`` when its runner cannot
run on this machine; the course's ``backend`` knob and the command line's ``--backend`` offer the names
read from here. No other module spells a backend's name.

The entries:

``casadi`` (the default)
    Plant, controller and its internal state composed into one CasADi graph and integrated over the
    whole horizon by one ``casadi.integrator`` call (CVODES, BDF with an exact AD Jacobian) on
    CasADi's virtual machine; asks for no C compiler (:mod:`dynagen.backends.cvodes`).
``compiled``
    The same closed loop generated to C with its Jacobian, built with the machine's C compiler
    (cached by hash, :mod:`dynagen.backends.compiled`), handed to the same CVODES call.
``rodas``
    The same closed loop generated to C together with dynagen's RODAS4 driver
    (:mod:`dynagen.backends.rodas`): the whole horizon is one C call with no interpreter or virtual
    machine inside the step loop; the fastest for the stiff loops.
``scipy``
    ``scipy.integrate.solve_ivp`` with the generated numpy right-hand side and a numeric controller
    callback (what one would write by hand; slow for stiff loops) (:mod:`dynagen.backends.scipy_ivp`).

A runner is a module with ``run(backend, plant, x0, t, ctrl, options)`` returning a
:class:`~dynagen.backends.results.SimulationResult`, and, for an entry with ``batches``,
``run_batch(backend, plant, x0, params, t, ctrl, options)`` returning a
:class:`~dynagen.backends.results.BatchResult` (``backend`` is the entry, ``options`` a
:class:`~dynagen.backends.loop.Options`, both already validated against the entry). A runner returns
None when it cannot run on this machine (no C compiler; it has warned with
:class:`~dynagen.backends.compiled.CompilerMissingWarning`); the call then runs the entry's ``fallback``:
RODAS4 -> compiled -> CasADi's virtual machine.

Imports the standard library only: the command line reads the names without importing CasADi.

Examples
--------
>>> backend("rodas").fallback, backend("compiled").fallback, backend("casadi").fallback
('compiled', 'casadi', None)
>>> backend_names(batches=True, error_coordinates=True)
('casadi', 'compiled', 'rodas')
>>> one_of(backend_names())
"'casadi', 'compiled', 'rodas' or 'scipy'"
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, fields

__all__ = ["Backend", "BACKENDS", "DEFAULT", "DEFAULT_COMPILED", "backend", "backend_names", "backend_choices",
           "one_of"]


@dataclass(frozen=True)
class Backend:
    """One entry of the table: a backend's name, the module that runs it and what it can do.

    Attributes
    ----------
    name : str
        What ``simulate(..., backend=name)`` and ``--backend name`` say.
    module : str
        Dotted name of the runner module (imported on first use, so that reading the table imports no
        numerical library).
    summary : str
        One line for the command line's help and for error messages.
    batches : bool
        Runs :func:`dynagen.simulate.simulate_batch` (the module has ``run_batch``).
    error_coordinates : bool
        A single run may integrate in error coordinates ``x - x_r(t)``.
    error_coordinates_in_batches : bool
        A batch may too.
    compiled : bool
        Runs the closed loop as code compiled to C.
    needs_compiler : bool
        Needs a C compiler on this machine; without one the runner returns None and ``fallback`` runs.
    fallback : str or None
        The entry run in its place when this one cannot run here; set exactly when ``needs_compiler``.
    state_atol : bool
        Takes a per-state absolute tolerance (one entry per plant and controller state).
    any_callable : bool
        Takes a plain callable ``u = f(t, x)`` as the controller; the others need a
        :class:`dynagen.control.Controller` (a law CasADi can trace).
    """

    name: str
    module: str
    summary: str
    batches: bool = False
    error_coordinates: bool = False
    error_coordinates_in_batches: bool = False
    compiled: bool = False
    needs_compiler: bool = False
    fallback: str | None = None
    state_atol: bool = False
    any_callable: bool = False

    def __post_init__(self):
        if self.needs_compiler != (self.fallback is not None):
            raise ValueError(f"backend {self.name!r}: a fallback is what runs when the compiler is missing, so it "
                             f"is set exactly when needs_compiler; got needs_compiler={self.needs_compiler}, "
                             f"fallback={self.fallback!r}")

    @property
    def runner(self):
        """The runner module (``run``, and ``run_batch`` for an entry with ``batches``)."""
        return importlib.import_module(self.module)


#: Every backend, by name, in the order the command line and the error messages list them. A new backend
#: is one runner module and one entry here.
BACKENDS = {b.name: b for b in (
    Backend("casadi", "dynagen.backends.cvodes", "CVODES on CasADi's virtual machine (no C compiler needed)",
            batches=True, error_coordinates=True),
    Backend("compiled", "dynagen.backends.cvodes", "CVODES on the closed loop compiled to C",
            batches=True, error_coordinates=True, compiled=True, needs_compiler=True, fallback="casadi"),
    Backend("rodas", "dynagen.backends.rodas", "dynagen's RODAS4 in C, the whole horizon in one call",
            batches=True, error_coordinates=True, error_coordinates_in_batches=True, compiled=True,
            needs_compiler=True, fallback="compiled", state_atol=True),
    Backend("scipy", "dynagen.backends.scipy_ivp", "scipy.integrate.solve_ivp with a numeric controller callback",
            any_callable=True),
)}

#: The backend of a call that names none.
DEFAULT = "casadi"
#: What ``simulate_batch(..., compiled=True)`` runs: the default loop compiled to C.
DEFAULT_COMPILED = "compiled"

_CAPABILITIES = tuple(f.name for f in fields(Backend) if f.type in ("bool", bool))


def backend(name) -> Backend:
    """The table's entry ``name``.

    Raises
    ------
    ValueError
        If there is no such entry, naming those there are.
    """
    try:
        return BACKENDS[name]
    except (KeyError, TypeError):
        raise ValueError(f"backend must be {one_of(BACKENDS)}, got {name!r}") from None


def backend_names(**capabilities) -> tuple:
    """Names of the entries with every capability given (``batches=True``, ...), in the table's order.

    Raises
    ------
    TypeError
        If a keyword is not a capability, naming those there are.
    """
    unknown = sorted(set(capabilities) - set(_CAPABILITIES))
    if unknown:
        raise TypeError(f"{unknown} are not backend capabilities; they are {list(_CAPABILITIES)}")
    return tuple(b.name for b in BACKENDS.values()
                 if all(getattr(b, key) == bool(value) for key, value in capabilities.items()))


def one_of(names) -> str:
    """``'a', 'b' or 'c'``: the names quoted as a message lists the allowed values."""
    quoted = [repr(n) for n in names]
    return quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]


def backend_choices() -> tuple:
    """The backends an experiment's ``backend`` knob may name: the entries that run every experiment, batches
    and error coordinates included. ``dynagen run --backend`` offers the same.

    >>> backend_choices()
    ('casadi', 'compiled', 'rodas')
    """
    return backend_names(batches=True, error_coordinates=True)
