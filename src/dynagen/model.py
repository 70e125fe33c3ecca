"""The one model object at run time: a generated system with its orderings and one parameter vector.

Any system emitted by dynagen (the course's ``generated/`` package, or a
user's own folder written by ``dynagen derive``) loads the same way::

    Model("ballplate")                          # shipped in dynagen.generated
    Model("ballbeam", path="my_models")         # my_models/ballbeam_numpy.py, ..._casadi.py
    Model.from_path("my_models/ballbeam_numpy.py")

A :class:`Model` carries what the generated module declares once: the
orderings of its coordinates, state and inputs (``orderings``, ``units``),
the parameter names, units and defaults, and which arguments each generated
function takes. It validates its parameter vector through the generated
``check_params`` (the one validation path of every backend), gives copies
with parameters changed by name (:meth:`Model.with_params`), and is what the
simulator, the controllers, the sweeps and the plots accept.

When the derivation's sources are visible (an editable install, or a user's
folder next to its script), loading checks that the generated code is not
stale (:mod:`dynagen.codegen.manifest`): a module generated from other
inputs is refused with :class:`StaleModelError` and the command that
regenerates it.

System-specific behaviour (the Delta's kinematics and working volume, the
plate's limits) lives in subclasses in :mod:`dynagen.systems`.

Imports numpy, the standard library and the generated numpy module; the
CasADi module on first use. Never sympy or jinja2.
"""

from __future__ import annotations

import copy
import importlib
import sys
from pathlib import Path

import numpy as np

from .codegen.files import exec_file
from .codegen.manifest import StaleGeneratedCodeError, check_module_fresh

__all__ = ["Model", "StaleModelError", "load_generated"]

#: Raised when a generated module is older than the sources it was derived from.
StaleModelError = StaleGeneratedCodeError


def _import_file(path: Path):
    """Import a generated module from a file, under a name unique to its location."""
    path = Path(path).resolve()
    # The folder's path is part of the name so that two folders with a system of the same name never collide.
    tag = "".join(ch if ch.isalnum() else "_" for ch in str(path.parent))[-80:]
    name = f"dynagen_user_{tag}.{path.stem}"
    if name in sys.modules:
        return sys.modules[name]
    return exec_file(name, path)


def load_generated(system: str, backend: str = "numpy", path=None):
    """Import the generated module ``<system>_<backend>``, packaged or from a folder.

    Parameters
    ----------
    system : str
        System name (``"ballplate"``).
    backend : {"numpy", "casadi"}
    path : str or Path, optional
        Folder holding ``<system>_<backend>.py`` (written by ``dynagen derive``). Default: the
        package ``dynagen.generated``.

    Raises
    ------
    ModuleNotFoundError
        Naming where it looked and the command that creates the module.
    StaleModelError
        If the derivation's sources are visible and the module was generated from other inputs.
    """
    if backend not in ("numpy", "casadi"):
        raise ValueError(f"backend must be 'numpy' or 'casadi', got {backend!r}")
    if path is None:
        name = f"dynagen.generated.{system}_{backend}"
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            import dynagen.generated as pkg

            raise ModuleNotFoundError(
                f"{name} does not exist in {Path(pkg.__path__[0])}: run `make derive` (the course's systems), or "
                f"pass path= the folder `dynagen derive SCRIPT --out DIR` wrote it to", name=name) from exc
    else:
        file = Path(path) / f"{system}_{backend}.py"
        if not file.is_file():
            raise ModuleNotFoundError(f"{file} does not exist: run `dynagen derive <script> --out {path}`",
                                      name=f"{system}_{backend}")
        module = _import_file(file)
    check_module_fresh(module)
    return module


class Model:
    """A generated system with its orderings and one validated parameter vector.

    Parameters
    ----------
    system : str
        System name (``"ballplate"``, ``"delta"``, ``"ballbeam"``).
    params : array_like, shape (n_params,), optional
        Full parameter vector in the order of ``param_names``; default ``defaults``.
    path : str or Path, optional
        Folder of a user's generated modules; default the packaged ``dynagen.generated``.
    **overrides : float
        Parameters to change by name, e.g. ``m=0.02``.

    Attributes
    ----------
    name : str
        The system's name (also the prefix of its CasADi functions).
    numpy : module
        The generated numpy module.
    params : ndarray, shape (n_params,)
        The validated parameter vector (read-only).
    param_names, param_units : tuple of str
        The parameter ordering and the unit of each entry.
    defaults : ndarray
        The parameter defaults of the derivation (read-only).
    orderings : dict of str to tuple of str
        Every ordering the system declares (``"q"``, ``"x"``, ``"tau"``, ...), by entry name.
    units : dict of str to tuple of str
        The unit of each entry of each ordering that declares units.
    functions : dict of str to tuple of str
        Each generated function's argument names, in call order (``params`` last).

    Examples
    --------
    >>> m = Model("ballplate", m=0.02)
    >>> m.param("m"), m.orderings["x"][:2]
    (0.02, ('x', 'y'))
    """

    def __init__(self, system: str, params=None, *, path=None, **overrides):
        self.name = str(system)
        self.path = None if path is None else Path(path)
        self.numpy = load_generated(self.name, "numpy", self.path)
        self._casadi = None
        self.params = self._validated(self.numpy.DEFAULT_PARAMS if params is None else params, overrides)

    @classmethod
    def from_path(cls, file, params=None, **overrides) -> "Model":
        """Load from the path of a generated ``<system>_numpy.py`` (its CasADi twin must sit beside it)."""
        file = Path(file)
        if not file.name.endswith("_numpy.py"):
            raise ValueError(f"expected the path of a generated <system>_numpy.py, got {file}")
        return cls(file.name[: -len("_numpy.py")], params, path=file.parent, **overrides)

    # ------------------------------------------------------------------ parameters
    def _validated(self, params, overrides) -> np.ndarray:
        p = np.array(params, dtype=float)
        if p.shape != (len(self.param_names),):
            raise ValueError(f"{self.name} takes one parameter vector of {len(self.param_names)} entries "
                             f"{self.param_names}, got shape {p.shape}")
        for key, value in overrides.items():
            p[self.index(key)] = value
        p = np.array(self.numpy.check_params(p), dtype=float)
        p.flags.writeable = False
        return p

    def index(self, name: str) -> int:
        """Position of parameter ``name`` in the parameter vector.

        Raises
        ------
        KeyError
            Naming the parameters that exist.
        """
        try:
            return self.param_names.index(name)
        except ValueError:
            raise KeyError(f"{self.name} has no parameter {name!r}; parameters are {self.param_names}") from None

    def param(self, name: str) -> float:
        """Value of one parameter by name."""
        return float(self.params[self.index(name)])

    def with_params(self, params=None, **overrides) -> "Model":
        """A copy (of the same class, with the same settings) with parameters changed by name.

        ``params`` replaces the whole vector first, if given. The new vector is validated once, through the
        generated ``check_params``; this model is left as it is. :meth:`dynagen.simulate.Plant.with_params`
        changes a plant's parameters through this.

        Raises
        ------
        ValueError
            Naming the parameter and the range it must lie in, or the vector's expected length.
        KeyError
            For a name the model does not have, naming those it has.

        Examples
        --------
        >>> m = Model("ballplate")
        >>> m.with_params(m=0.02).param("m"), m.param("m")
        (0.02, 0.0109)
        >>> m.with_params(l_p=0.0)
        Traceback (most recent call last):
        ...
        ValueError: parameter l_p must be > 0 [m], got 0.0
        """
        new = copy.copy(self)
        new.params = self._validated(self.params if params is None else params, overrides)
        new._params_changed()
        return new

    def _params_changed(self) -> None:
        """Hook for subclasses that derive quantities from ``params`` (called after every change)."""

    def check_params(self, params) -> np.ndarray:
        """Validate a parameter vector or a batch ``(..., n_params)`` of them (the generated ``check_params``)."""
        return self.numpy.check_params(params)

    @property
    def param_names(self) -> tuple:
        return tuple(self.numpy.PARAM_NAMES)

    @property
    def param_units(self) -> tuple:
        return tuple(self.numpy.PARAM_UNITS)

    @property
    def defaults(self) -> np.ndarray:
        return self.numpy.DEFAULT_PARAMS

    def params_by_name(self) -> dict:
        """``{name: value}`` of the current parameters."""
        return {n: float(v) for n, v in zip(self.param_names, self.params)}

    # ------------------------------------------------------------------ orderings and functions
    @property
    def orderings(self) -> dict:
        return dict(self.numpy.ORDERINGS)

    @property
    def units(self) -> dict:
        return dict(self.numpy.UNITS)

    @property
    def functions(self) -> dict:
        return dict(self.numpy.FUNCTIONS)

    def arguments(self, function: str) -> tuple:
        """Argument names of a generated function, in call order.

        Raises
        ------
        AttributeError
            Naming the functions the system has.
        """
        try:
            return tuple(self.numpy.FUNCTIONS[function])
        except KeyError:
            raise AttributeError(f"{self.name} has no generated function {function!r}; it has "
                                 f"{sorted(self.numpy.FUNCTIONS)}") from None

    @property
    def casadi(self):
        """The generated CasADi module (imported on first use)."""
        if self._casadi is None:
            self._casadi = load_generated(self.name, "casadi", self.path)
            if tuple(self._casadi.PARAM_NAMES) != self.param_names or \
                    self._casadi.INPUT_HASH != self.numpy.INPUT_HASH:
                raise StaleModelError(f"{self.name}_casadi and {self.name}_numpy were generated from different "
                                      "inputs: run make derive (or dynagen derive) again")
        return self._casadi

    def plant(self, dynamics: str = "forward_dynamics"):
        """The :class:`~dynagen.simulate.Plant` ``x' = dynamics(x, u, params)`` that holds this model.

        The plant reads its parameters from this model (``plant.params is model.params``), so the two
        never disagree; ``plant.with_params(...)`` gives the plant of ``model.with_params(...)``.
        """
        from .simulate import Plant

        return Plant.from_model(self, dynamics)

    def rest_state(self, q, *, guess=None, tol: float = 1e-12, iterations: int = 50,
                   step: float = 0.05) -> np.ndarray:
        """The state at rest at coordinates ``q``: ``(q, 0)``; for a closed chain ``(q, qdep(q), 0)``.

        A closed chain's dependent coordinates are followed from the assembled configuration the derivation
        declared (``ASSEMBLED``), or from ``guess``, to ``q`` in steps of at most ``step`` in each coordinate,
        by damped Newton at each step, so the chain stays on its assembly branch; a result on another branch
        (the determinant of dPhi/dqdep of the other sign) is refused rather than returned.

        Parameters
        ----------
        q : array_like
            The independent coordinates.
        guess : array_like, optional
            Dependent coordinates at ``q`` to start from (then no continuation from the assembly).

        Raises
        ------
        ValueError
            If ``q`` has the wrong length, if the chain does not close at ``q`` (the residual is named), or if
            the solution leaves the assembly branch.
        """
        q = np.asarray(q, dtype=float).reshape(-1)
        names = tuple(self.orderings["q"])
        if q.size != len(names) or not np.isfinite(q).all():
            raise ValueError(f"q must be {len(names)} finite entries {names}, got {q.tolist()}")
        x_names = tuple(self.orderings["x"])
        x = np.zeros(len(x_names))
        x[[x_names.index(n) for n in names]] = q
        if "qdep" not in self.orderings:
            return x
        import casadi

        dep = tuple(self.orderings["qdep"])
        qs, ds = casadi.SX.sym("q", len(names)), casadi.SX.sym("qdep", len(dep))
        phi = self.casadi.constraint(qs, ds, casadi.DM(self.params))
        jac = casadi.jacobian(phi, ds)
        fns = casadi.Function("closure", [qs, ds], [phi, jac, casadi.det(jac)])
        assembled = np.asarray(self.numpy.ASSEMBLED, dtype=float)
        q_a = assembled[[x_names.index(n) for n in names]]
        d = assembled[[x_names.index(n) for n in dep]]
        branch = np.sign(float(fns(q_a, d)[2]))
        if guess is not None:
            d = np.asarray(guess, dtype=float).reshape(len(dep))
            path = [q]
        else:
            n = max(1, int(np.ceil(np.abs(q - q_a).max() / step)))
            path = [q_a + (q - q_a) * k / n for k in range(1, n + 1)]

        def solve(qk, dk):
            for _ in range(iterations):
                r, J, _ = (np.asarray(v, dtype=float) for v in fns(qk, dk))
                r = r.ravel()
                res = np.abs(r).max()
                if res < tol:
                    return dk, res
                try:
                    delta = np.linalg.solve(J, r)
                except np.linalg.LinAlgError:
                    return dk, res
                lam = 1.0
                while lam > 1e-6:  # halve the step until the residual falls (damped Newton)
                    trial = dk - lam * delta
                    if np.abs(np.asarray(fns(qk, trial)[0], dtype=float)).max() < res:
                        break
                    lam /= 2
                dk = trial
            return dk, float(np.abs(np.asarray(fns(qk, dk)[0], dtype=float)).max())

        def closes(dk, res):
            return res < max(tol, 1e-10) and np.isfinite(dk).all()

        def same_branch(qk, dk):
            return not branch or np.sign(float(fns(qk, dk)[2])) == branch

        # Newton straight at q first (cheap), then, if that fails or lands on another branch, continuation.
        d_direct, res_direct = solve(q, d)
        if not (closes(d_direct, res_direct) and same_branch(q, d_direct)):
            for qk in path:
                d, res = solve(qk, d)
                if not closes(d, res):
                    at_q = "" if closes(d_direct, res_direct) else (
                        f"the constraints' residual stays {res_direct:.3g} after {iterations} Newton steps, and ")
                    raise ValueError(f"{self.name} does not close at q = {q.tolist()} on the assembly branch: {at_q}"
                                     f"following the branch from the assembled q = {q_a.tolist()} fails at "
                                     f"q = {qk.tolist()} (residual stays {res:.3g}); pass guess= to start elsewhere")
            if not same_branch(q, d):
                raise ValueError(f"{self.name} at q = {q.tolist()}: the solution qdep = {d.tolist()} lies on another "
                                 "assembly branch than the declared assembled configuration (dPhi/dqdep changed "
                                 "sign); pass guess= to choose one")
            d_direct = d
        x[[x_names.index(n) for n in dep]] = d_direct
        return x

    def output(self, x) -> np.ndarray:
        """The declared output ``y = h(x)`` (the generated ``output``), shape (..., ny).

        Subclasses override it where the output is a kinematic map (the Delta's platform point).
        """
        if "output" not in self.numpy.FUNCTIONS:
            raise AttributeError(f"{self.name} declares no output; declare one in its derivation "
                                 "(System.output) or use a system runtime class that defines it")
        return np.asarray(self.numpy.output(x, self.params))

    def __repr__(self):
        vals = ", ".join(f"{n}={v:g}" for n, v in zip(self.param_names, self.params))
        where = "" if self.path is None else f", path={str(self.path)!r}"
        return f"{type(self).__name__}({self.name!r}{where}, {vals})"
