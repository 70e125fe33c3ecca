"""The controller interface shared by every simulator backend.

A controller is written once, symbolically, with CasADi operations: its
:meth:`Controller.symbolic` maps ``(t, x, z)`` to the input ``u`` and the
derivative of its own internal state ``z`` (the adaptive controllers'
parameter estimates; empty for static laws). From that single definition the
class derives

* a numeric callback ``u = controller(t, x)`` (for ``solve_ivp`` and for users),
* the same law inside a CasADi graph, so that plant and controller are
  integrated together in one ``casadi.integrator`` call.

Plain Python callables ``u = f(t, x)`` are accepted by the scipy backend too.

A controller's settings are fixed once it is built. The law is traced once
into a CasADi graph (:meth:`Controller.casadi_function`) and the simulator
caches compiled integrators on the controller, and the laws derive
quantities from their arguments when they are built (inverses of gains,
parameter vectors, sizes, names), so a setting changed afterwards would
reach some of these and not others. Assigning an attribute of a built
controller therefore raises :class:`SettingsFixedError`, its array
attributes are read-only, and :meth:`Controller.replace` builds the changed
controller from the constructor's arguments (validated again, with every
derived quantity and cache new)::

    faster = ctrl.replace(kp=2 * ctrl.settings["kp"])
"""

from __future__ import annotations

import functools
import inspect

import casadi
import numpy as np

from .errors import DynagenError
__all__ = ["Controller", "SettingsFixedError", "ZeroInput", "FunctionController"]


class SettingsFixedError(DynagenError, AttributeError):
    """An attribute of a built :class:`Controller` was assigned or deleted; ``replace`` builds a changed one."""


def _fixing_settings(init):
    """Wrap a controller class's ``__init__``: record its arguments and fix the settings when the outermost
    constructor returns (``super().__init__`` calls inside it are part of the same construction)."""

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        state = self.__dict__
        depth = state.get("_dynagen_building", 0)
        state["_dynagen_building"] = depth + 1
        try:
            init(self, *args, **kwargs)
        finally:
            state["_dynagen_building"] = depth
        if depth:
            return
        del state["_dynagen_building"]
        bound = inspect.signature(init).bind(self, *args, **kwargs)
        bound.apply_defaults()
        settings = dict(bound.arguments)
        settings.pop(next(iter(settings)))  # self
        # Arrays are recorded as they were given, so that replace() rebuilds from the same values even if
        # the caller changes its own array later.
        state["_settings"] = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in settings.items()}
        for name, value in list(state.items()):
            if isinstance(value, np.ndarray) and value.flags.writeable:
                # A read-only copy: the caller's array stays writeable, and an in-place edit of a gain
                # fails instead of being ignored by the graph already traced.
                value = value.copy()
                value.flags.writeable = False
                state[name] = value

    __init__._dynagen_fixes_settings = True
    return __init__


class Controller:
    """Base class: subclasses set ``nx``, ``nu``, optionally ``nz``, and implement :meth:`symbolic`.

    Whatever a subclass's ``__init__`` sets is fixed when it returns (module docstring): assigning an
    attribute raises :class:`SettingsFixedError`, array attributes become read-only copies, and
    :meth:`replace` builds a controller with changed constructor arguments. Methods that cache something
    on the instance write to ``self.__dict__`` directly, as :meth:`casadi_function` does.

    Attributes
    ----------
    nx, nu, nz : int
        Sizes of the plant state, the input and the controller state.
    name : str
        Short name for reports.
    settings : dict
        The constructor's arguments (defaults filled in).
    """

    nx: int
    nu: int
    nz: int = 0
    name: str = "controller"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")
        if init is not None and not getattr(init, "_dynagen_fixes_settings", False):
            cls.__init__ = _fixing_settings(init)

    def __init__(self):
        """A law without settings (a subclass's own ``__init__`` takes its settings)."""

    def __setattr__(self, name, value):
        if "_settings" in self.__dict__:
            raise SettingsFixedError(self._fixed_message(name, "set"))
        object.__setattr__(self, name, value)

    def __delattr__(self, name):
        if "_settings" in self.__dict__:
            raise SettingsFixedError(self._fixed_message(name, "deleted"))
        object.__delattr__(self, name)

    def _fixed_message(self, name, what):
        settings = self.__dict__["_settings"]
        how = (f"ctrl.replace({name}=...)" if name in settings else
               f"ctrl.replace(...) with any of its settings {tuple(settings)}" if settings else
               f"a new {type(self).__name__}(...)")
        return (f"{type(self).__name__} {self.name!r}: {name!r} cannot be {what}; a controller's settings are fixed "
                f"once it is built (its law is traced once and the integrators built from it are cached on it). "
                f"Build the changed controller with {how}")

    @property
    def settings(self) -> dict:
        """The arguments it was built with, by name (defaults filled in); a copy."""
        return dict(self.__dict__.get("_settings", {}))

    def replace(self, **changes) -> "Controller":
        """A new controller of the same class, built from the same arguments except ``changes``.

        The constructor runs again, so the changed settings are validated and every quantity derived from
        them (gain inverses, parameter vectors, sizes, the traced law, cached integrators) is new.

        Raises
        ------
        TypeError
            If a change names no argument of the constructor (the message lists them).

        Examples
        --------
        >>> zero = ZeroInput(4, 2)
        >>> zero.replace(nu=1).nu, zero.nu
        (1, 2)
        """
        settings = self.settings
        params = inspect.signature(type(self).__init__).parameters
        var_kw = next((n for n, p in params.items() if p.kind is inspect.Parameter.VAR_KEYWORD), None)
        unknown = [k for k in changes if k not in settings and var_kw is None]
        if unknown:
            raise TypeError(f"{type(self).__name__} has no setting(s) {unknown}; its settings are {tuple(settings)}")
        args, kwargs = [], {}
        for name, p in params.items():
            if name not in settings:
                continue
            value = changes.get(name, settings[name])
            if p.kind is inspect.Parameter.VAR_POSITIONAL:
                args.extend(value)
            elif p.kind is inspect.Parameter.VAR_KEYWORD:
                kwargs.update(value)
            elif p.kind is inspect.Parameter.POSITIONAL_ONLY:
                args.append(value)
            else:
                kwargs[name] = value
        if var_kw is not None:
            kwargs.update({k: v for k, v in changes.items() if k not in settings})
        return type(self)(*args, **kwargs)

    def symbolic(self, t, x, z):
        """Return ``(u, zdot)`` as CasADi expressions of ``t`` (1x1), ``x`` (nx) and ``z`` (nz)."""
        raise NotImplementedError

    def reference_state(self, t):
        """``(x_r, x_r')``: the plant state the law tracks and its derivative, as CasADi columns of ``t``.

        ``None`` (the default) for laws without one; tracking laws that define it can be simulated in
        error coordinates (``simulate(..., coordinates="error")``).
        """
        return None

    def initial_state(self) -> np.ndarray:
        """Initial controller state ``z(0)``, shape ``(nz,)``."""
        return np.zeros(self.nz)

    # -- tracking laws (used by dynagen.simulate.track) -------------------------------------
    def tracked_path(self):
        """The :class:`~dynagen.trajectories.Path` the law makes the plant's output follow, or ``None``.

        The path lives in the space of :meth:`tracked_output` (by default the plant's output,
        :meth:`dynagen.model.Model.output`): the Delta's platform point, the ball's position on the plate,
        a joint-space law's coordinates.
        """
        return None

    def tracked_output(self, x, plant) -> np.ndarray:
        """What follows :meth:`tracked_path`, along states ``x`` (N, nx): by default the plant's output map."""
        return plant.output(x)

    def check_tracking(self, t, plant) -> None:
        """Refuse a run the reference cannot serve (outside its checked horizon, off the plate, ...).

        Called by :func:`dynagen.simulate.track` before anything is integrated; the default accepts all.
        """

    def start_state(self, t0: float, plant) -> np.ndarray:
        """The plant state a tracking run starts from by default (on the reference, at rest where it can)."""
        raise TypeError(f"{self.name} defines no default start state; pass x0")

    def review(self, result, plant) -> None:
        """Look at a finished run of this law and warn about what it did that its caller should know.

        Called by :func:`dynagen.simulate.simulate` (and so by :func:`~dynagen.simulate.track`) after every
        run; a law that saturates, clamps or switches (the ball and plate's floor on |E_ii|) warns here,
        naming when. The default does nothing.
        """

    # -- derived from symbolic() ------------------------------------------------------------
    def casadi_function(self) -> casadi.Function:
        """``casadi.Function`` ``(t, x, z) -> (u, zdot)``, built once (the settings it depends on are fixed)."""
        fn = self.__dict__.get("_fn")
        if fn is None:
            t = casadi.SX.sym("t")
            x = casadi.SX.sym("x", self.nx)
            z = casadi.SX.sym("z", self.nz)
            u, zdot = self.symbolic(t, x, z)
            zdot = casadi.SX(0, 1) if zdot is None else zdot
            fn = casadi.Function(f"{self.name}_law", [t, x, z], [casadi.densify(u), casadi.densify(zdot)],
                                 ["t", "x", "z"], ["u", "zdot"])
            self.__dict__["_fn"] = fn
        return fn

    def output(self, t, x, z=None) -> np.ndarray:
        """Numeric input ``u`` at ``(t, x, z)``, shape ``(nu,)``."""
        z = self.initial_state() if z is None else z
        u, _ = self.casadi_function()(t, x, z)
        return np.asarray(u, dtype=float).reshape(self.nu)

    def state_derivative(self, t, x, z) -> np.ndarray:
        """Numeric ``zdot``, shape ``(nz,)``."""
        _, zdot = self.casadi_function()(t, x, z)
        return np.asarray(zdot, dtype=float).reshape(self.nz)

    def __call__(self, t, x):
        """``u = controller(t, x)`` for a static law (``nz == 0``)."""
        if self.nz:
            raise TypeError(f"{self.name} has an internal state (nz={self.nz}); call output(t, x, z)")
        return self.output(t, x)


# Laws without an __init__ of their own are built by this one: their settings are fixed too.
Controller.__init__ = _fixing_settings(Controller.__init__)


class ZeroInput(Controller):
    """``u = 0``: the open-loop plant."""

    name = "zero"

    def __init__(self, nx: int, nu: int):
        self.nx, self.nu = nx, nu

    def symbolic(self, t, x, z):
        return casadi.SX.zeros(self.nu, 1), None


class FunctionController(Controller):
    """Wrap a ``casadi.Function`` or a CasADi-traceable callable ``u = f(t, x)``."""

    def __init__(self, fn, nx: int, nu: int, name: str = "function"):
        self.fn, self.nx, self.nu, self.name = fn, nx, nu, name

    def symbolic(self, t, x, z):
        return self.fn(t, x), None
