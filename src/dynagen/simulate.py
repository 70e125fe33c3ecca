"""Simulate a generated plant in closed loop with a controller.

:func:`simulate` runs one closed loop, :func:`track` one tracking run with its output against the
reference, :func:`simulate_batch` many runs of one loop. Each looks the backend up in the one table,
:data:`dynagen.backends.registry.BACKENDS` (the CVODES, compiled, RODAS4 and scipy runners of
:mod:`dynagen.backends`), refuses the options its entry says it cannot honour, and runs it; where a
backend cannot run on this machine (no C compiler) its entry's fallback runs instead, with a warning.

With ``coordinates="error"`` a tracking loop is integrated in the deviation ``x - x_r(t)`` from the
controller's reference state (the Delta laws: ``x_r = (q_d, q'_d)``), so the integrator resolves the
small tracking error rather than the reference it follows; the output is ``x_r(t) + (x - x_r)`` on the
grid, the same trajectory, and ``atol`` keeps its meaning (absolute error in the state's units). Every
backend refuses non-finite or exploding states with a :class:`SimulationError` naming the time and the
state, and stops there rather than integrate the blow-up.

A :class:`Plant` built from a model holds the model, and its parameters are the model's: validated once,
by the model's generated ``check_params``, and changed with :meth:`Plant.with_params` (or
:meth:`dynagen.model.Model.with_params`). A batch's parameters are validated before anything is
integrated.

Examples
--------
>>> import numpy as np
>>> from dynagen.model import Model
>>> plant = Model("ballplate").plant()
>>> run = simulate(plant, [0.05, -0.03, 0, 0, 0, 0, 0, 0], np.linspace(0, 0.5, 51))
>>> run.backend, run.x.shape
('casadi', (51, 8))
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .backends import registry
from .backends.loop import Options, closed_loop_dae
from .backends.registry import DEFAULT, backend_names, one_of
from .backends.results import BatchResult, SimulationError, SimulationResult, settling_time
from .control import Controller, ZeroInput

__all__ = ["Plant", "as_plant", "SimulationError", "SimulationResult", "BatchResult", "simulate", "track",
           "simulate_batch", "closed_loop_dae", "rodas_integrator", "settling_time"]


def __getattr__(name):
    # The backends' own builders, importable from here as before; RODAS4's module (ctypes, the compiler
    # lookup) is imported only when asked for.
    if name == "rodas_integrator":
        from .backends.rodas import rodas_integrator

        return rodas_integrator
    if name == "batch_integrator":
        from .backends.cvodes import batch_integrator

        return batch_integrator
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True)
class Plant:
    """A plant ``x' = F(x, u, params)`` available to every backend.

    Build it from a model (``model.plant("forward_dynamics")`` or :meth:`Plant.from_model`); every
    function that takes a plant also takes the :class:`~dynagen.model.Model` itself, whose plant is its
    ``forward_dynamics``. A plant built from a model holds that model and reads its parameters from it
    (``plant.params is plant.model.params``): the model validated them, once, and :meth:`with_params`
    changes them by changing the model. A plant without a model (a user's CasADi function) keeps the
    vector it was given.

    Attributes
    ----------
    name : str
    nx, nu : int
        State and input sizes.
    f_numpy : callable
        ``f_numpy(x, u, params) -> xdot`` (generated numpy, batched).
    f_casadi : casadi.Function
        The same as a CasADi function ``(x, u, params) -> xdot``.
    params : ndarray
        The true parameters the plant is simulated with, read-only: its model's vector when it has a
        model (a vector given beside the model becomes the model's, through ``model.with_params``, which
        validates it), else the vector given.
    state_names : tuple of str
    input_names : tuple of str
    model : dynagen.model.Model or None
        The model it comes from (its output map, its parameter names, its parameters).
    dynamics : str
        The name of the generated dynamics function.

    Examples
    --------
    >>> from dynagen.model import Model
    >>> plant = Model("ballplate").plant()
    >>> plant.params is plant.model.params, plant.nx, plant.nu
    (True, 8, 2)
    """

    name: str
    nx: int
    nu: int
    f_numpy: object
    f_casadi: object
    params: np.ndarray | None = None
    state_names: tuple = ()
    input_names: tuple = ()
    model: object = None
    dynamics: str = "forward_dynamics"

    @classmethod
    def from_model(cls, model, function: str = "forward_dynamics") -> "Plant":
        """Plant from a :class:`~dynagen.model.Model` and the name of its dynamics function ``(x, u, params)``.

        The plant holds ``model`` itself: its parameters are the model's, not a copy validated again.

        Raises
        ------
        AttributeError
            If the model has no such function, naming those it has.
        ValueError
            If the function does not take ``(x, u, params)``.
        """
        args = model.arguments(function)
        if len(args) != 3 or args[-1] != "params":
            raise ValueError(f"{model.name}.{function} takes {args}; a plant's dynamics takes (state, input, params)")
        f_np = getattr(model.numpy, function)
        f_ca = getattr(model.casadi, function)
        nx = f_ca.size1_in(0)
        nu = f_ca.size1_in(1)
        orderings = model.orderings
        return cls(model.name, nx, nu, f_np, f_ca, None, tuple(orderings.get(args[0], ())),
                   tuple(orderings.get(args[1], ())), model, function)

    def __post_init__(self):
        model = self.model
        if model is None:
            if self.params is None:
                raise ValueError(f"plant {self.name} has no model, so it needs its parameter vector params")
            params = np.array(self.params, dtype=float)
            if params.ndim != 1:
                raise ValueError(f"plant {self.name}: params must be one vector, got shape {params.shape}")
            # Read-only, so that no run changes a plant under a cached integrator.
            params.flags.writeable = False
        else:
            if self.params is not None and self.params is not model.params:
                given = np.asarray(self.params, dtype=float)
                if given.shape != model.params.shape or not np.array_equal(given, model.params):
                    # A vector given beside the model (dataclasses.replace(plant, params=...)) becomes the
                    # model's: the model validates it, once (no plant with a negative mass or a NaN length
                    # reaches an integrator), and the plant holds that model, so they cannot disagree.
                    model = model.with_params(given)
                    object.__setattr__(self, "model", model)
            params = model.params
        object.__setattr__(self, "params", params)

    def with_params(self, params=None, **overrides) -> "Plant":
        """The same plant with parameters changed: the whole vector ``params`` first, then by name.

        With a model, the plant of ``self.model.with_params(params, **overrides)``: the model validates
        the new vector (once, through the generated ``check_params``) and the new plant holds that model.

        Raises
        ------
        ValueError
            Naming the parameter and the range it must lie in, or the vector's expected length.
        KeyError
            For a name the model does not have, naming those it has.
        TypeError
            For names on a plant without a model, which has no parameter names.

        Examples
        --------
        >>> from dynagen.systems.ballplate import BallPlate
        >>> plant = BallPlate().plant()
        >>> heavier = plant.with_params(m=0.02)
        >>> heavier.model.param("m"), plant.model.param("m"), heavier.params is heavier.model.params
        (0.02, 0.0109, True)
        >>> plant.with_params(m=-1.0)
        Traceback (most recent call last):
        ...
        ValueError: parameter m must be > 0 [kg], got -1.0
        """
        if self.model is None:
            if overrides:
                raise TypeError(f"plant {self.name} was built without a model, so it has no parameter names to "
                                f"change {sorted(overrides)} by: pass the whole vector params")
            return self if params is None else dataclasses.replace(self, params=params)
        return dataclasses.replace(self, params=None, model=self.model.with_params(params, **overrides))

    def check_params(self, params) -> np.ndarray:
        """Validate a parameter vector or a batch ``(B, n_params)`` for this plant, as ``(B, n_params)``.

        Through the model's ``check_params`` (the generated one) when the plant has a model; the shape only
        otherwise.

        Raises
        ------
        ValueError
            Naming the parameter (and, for a batch, the first run) that is invalid.
        """
        P = np.atleast_2d(np.asarray(params, dtype=float))
        if P.ndim != 2 or P.shape[1] != self.params.size:
            raise ValueError(f"plant {self.name} takes {self.params.size} parameters per run, got an array of "
                             f"shape {np.shape(params)}")
        if self.model is not None:
            try:
                self.model.check_params(P)
            except ValueError as exc:
                bad = next((k for k in range(P.shape[0]) if not _valid(self.model, P[k])), None)
                run = "" if bad is None or P.shape[0] == 1 else f"run {bad} (params[{bad}] = {P[bad].tolist()}): "
                raise ValueError(f"plant {self.name}: {run}{exc}") from exc
        return P

    def output(self, x) -> np.ndarray:
        """The model's output map along states ``x`` (N, nx), with the plant's true parameters (its model's)."""
        if self.model is None:
            raise AttributeError(f"plant {self.name} was built without a model: it has no output map")
        return self.model.output(x)


def _valid(model, params) -> bool:
    try:
        model.check_params(params)
    except ValueError:
        return False
    return True


def as_plant(plant) -> Plant:
    """A :class:`Plant` as it is, or the ``forward_dynamics`` plant of a :class:`~dynagen.model.Model`."""
    if isinstance(plant, Plant):
        return plant
    if hasattr(plant, "plant") and hasattr(plant, "numpy"):
        return plant.plant()
    raise TypeError(f"expected a dynagen Plant or Model, got {plant!r}")


def _as_controller(controller, plant: Plant):
    if controller is None:
        return ZeroInput(plant.nx, plant.nu)
    return controller


def _grid(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.isfinite(t).all() or not np.all(np.diff(t) > 0):
        where = "" if t.ndim != 1 or np.isfinite(t).all() else f" with non-finite times {t[~np.isfinite(t)]}"
        raise ValueError(f"t must be an increasing 1-D grid of at least 2 finite times, got shape {t.shape}{where}")
    return t


def _needs(names) -> str:
    """``backend='rodas'``, or ``backend 'a' or 'b'``: the entries an option needs, for a message."""
    return f"backend={names[0]!r}" if len(names) == 1 else f"backend {one_of(names)}"


def _check_options(entry, coordinates, atol) -> None:
    """Refuse what the table says ``entry`` cannot honour (error coordinates are checked by the caller, which
    knows whether it is a batch)."""
    if coordinates not in ("plant", "error"):
        raise ValueError(f"coordinates must be 'plant' or 'error', got {coordinates!r}")
    if np.ndim(atol) and not entry.state_atol:
        need = _needs(backend_names(state_atol=True))
        raise ValueError(f"a per-state atol (shape {np.shape(atol)}) needs {need}; {entry.name!r} takes a scalar")


def _need_controller(ctrl, entry) -> None:
    if not entry.any_callable and not isinstance(ctrl, Controller):
        raise TypeError(
            f"the {entry.name} backend needs a dynagen.control.Controller (a law CasADi can trace), got {ctrl!r}; "
            "wrap a CasADi-traceable callable in FunctionController, or use "
            f"{_needs(backend_names(any_callable=True))}"
        )


def _run(entry, batch: bool, plant, x0, t, ctrl, options, params=None):
    """The entry's runner, then, while a runner cannot run here (it returns None), its entry's fallback."""
    while True:
        runner = entry.runner
        res = (runner.run_batch(entry, plant, x0, params, t, ctrl, options) if batch
               else runner.run(entry, plant, x0, t, ctrl, options))
        if res is not None:
            return res
        if entry.fallback is None:
            raise RuntimeError(f"the runner of backend {entry.name!r} ({entry.module}) returned no result, and its "
                               "entry in dynagen.backends.registry.BACKENDS names no fallback")
        fallback = registry.backend(entry.fallback)
        if np.ndim(options.atol) and not fallback.state_atol:
            raise ValueError(f"backend {entry.name!r} cannot run here (no C compiler), and its fallback "
                             f"{fallback.name!r} takes a scalar atol, not one of shape {np.shape(options.atol)}: "
                             "install a C compiler, or pass a scalar atol")
        if options.coordinates == "error" and not (fallback.error_coordinates_in_batches if batch
                                                   else fallback.error_coordinates):
            # The same trajectory in plant coordinates, which the fallback integrates.
            options = dataclasses.replace(options, coordinates="plant")
        entry = fallback


def simulate(plant: Plant, x0, t, controller=None, *, backend: str = DEFAULT, rtol: float = 1e-8,
             atol=1e-10, max_state: float = 1e6, method: str = "LSODA",
             max_num_steps: int = 1_000_000, coordinates: str = "plant") -> SimulationResult:
    """Integrate ``x' = F(x, controller(t, x), params)`` on the time grid ``t``.

    Parameters
    ----------
    plant : Plant or dynagen.model.Model
        A model stands for its ``forward_dynamics`` plant.
    x0 : array_like, shape (nx,)
        Initial plant state.
    t : array_like, shape (N,)
        Increasing output times; the integration starts at ``t[0]``.
    controller : Controller or callable, optional
        A :class:`~dynagen.control.Controller` (every backend), or a plain callable ``u = f(t, x)`` (the
        backends with ``any_callable`` in the table). Default: zero input.
    backend : str
        An entry of :data:`dynagen.backends.registry.BACKENDS`; where it cannot run here (no C compiler)
        its fallback runs, with a warning, and ``SimulationResult.backend`` names the one that ran.
    rtol : float
        Relative tolerance.
    atol : float or array_like, shape (nx + nz,)
        Absolute tolerance; per state (plant states, then controller states) for the backends with
        ``state_atol``.
    coordinates : {"plant", "error"}
        ``"error"``: integrate ``x - x_r(t)`` (the backends with ``error_coordinates``; the controller must
        provide :meth:`~dynagen.control.Controller.reference_state`).
    max_state : float
        Any state entry (plant or controller state) beyond this magnitude counts as divergence. Every
        backend stops there, inside the integration, rather than integrating the blow-up.
    method : str
        ``solve_ivp`` method for the scipy backend.
    max_num_steps : int
        Step limit (CVODES, RODAS4).

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationError
        On non-finite or exploding states, an exception from the right-hand side, or an integrator failure,
        naming the time and the state.
    ValueError
        On bad arguments, or an option the backend cannot honour, naming the backends that can (the plant's
        parameters were validated when it was built).
    TypeError
        On a plain callable for a backend that needs a :class:`~dynagen.control.Controller`.
    """
    plant = as_plant(plant)
    t = _grid(t)
    if not max_state > 0:
        raise ValueError(f"max_state must be > 0, got {max_state!r}")
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.size != plant.nx:
        raise ValueError(f"x0 must have {plant.nx} entries for {plant.name}, got {x0.size}")
    if not np.isfinite(x0).all():
        raise ValueError(f"x0 must be finite, got {x0}")
    ctrl = _as_controller(controller, plant)
    entry = registry.backend(backend)
    if coordinates == "error" and not entry.error_coordinates:
        raise ValueError("coordinates='error' needs a CasADi-traced loop: use backend "
                         f"{one_of(backend_names(error_coordinates=True))}")
    _check_options(entry, coordinates, atol)
    _need_controller(ctrl, entry)
    options = Options(rtol=rtol, atol=atol, max_state=max_state, max_num_steps=max_num_steps,
                      coordinates=coordinates, method=method)
    res = _run(entry, False, plant, x0, t, ctrl, options)
    if isinstance(ctrl, Controller):
        ctrl.review(res, plant)
    return res


def track(plant, controller, t, x0=None, **options) -> SimulationResult:
    """Simulate a tracking law and record the plant's output against the reference it tracks.

    The same call for every system: the law checks its reference for this horizon and plant first
    (:meth:`~dynagen.control.Controller.check_tracking`: the Delta's reach, the plate's edge), starts
    from its default state unless ``x0`` is given, and the result carries the tracked output ``y``
    (:meth:`~dynagen.control.Controller.tracked_output`: by default the model's
    :meth:`~dynagen.model.Model.output` with the plant's true parameters) and the reference ``y_ref``
    on the grid, so that :meth:`SimulationResult.metrics` measures the tracking.

    Parameters
    ----------
    plant : Plant or dynagen.model.Model
        The true plant.
    controller : dynagen.control.Controller
        A law with a :meth:`~dynagen.control.Controller.tracked_path`.
    t : array_like, shape (N,)
    x0 : array_like, shape (nx,), optional
        Default :meth:`~dynagen.control.Controller.start_state`.
    **options
        Passed to :func:`simulate` (``backend``, ``rtol``, ``atol``, ``coordinates``, ...).

    Returns
    -------
    SimulationResult
        With ``y`` and ``y_ref`` filled in.
    """
    plant = as_plant(plant)
    path = controller.tracked_path()
    if path is None:
        raise TypeError(f"{controller.name} tracks no path (tracked_path() is None): use simulate()")
    t = np.asarray(t, dtype=float)
    controller.check_tracking(t, plant)
    if x0 is None:
        x0 = controller.start_state(float(t[0]), plant)
    res = simulate(plant, x0, t, controller, **options)
    res.y = np.asarray(controller.tracked_output(res.x, plant), dtype=float)
    res.y_ref = path.evaluate(t, 0)[0]
    if res.y.shape != res.y_ref.shape:
        raise ValueError(f"{controller.name} tracks a path of {res.y_ref.shape[1]} components but {plant.name}'s "
                         f"output has {res.y.shape[1]}")
    return res


def simulate_batch(plant: Plant, x0, t, controller=None, *, params=None, rtol=1e-8, atol=1e-10,
                   max_state=1e6, threads: int = 2, compiled=False, chunk: int | None = None,
                   progress=None, backend: str | None = None, coordinates: str = "plant",
                   max_num_steps: int = 1_000_000, inputs: bool = True) -> BatchResult:
    """Integrate many initial states and/or plant parameter draws of one closed loop.

    Parameters
    ----------
    plant : Plant
    x0 : array_like, shape (B, nx) or (nx,)
        Initial plant states (broadcast against ``params``).
    t : array_like, shape (N,)
    controller : Controller, optional
        The same law for every run (it keeps its own model).
    params : array_like, shape (B, n_params), optional
        True plant parameters per run (default: the plant's, for every run), validated through the
        model's ``check_params`` before anything is integrated.
    rtol : float
    atol : float or array_like, shape (nx + nz,)
        Per state for the backends with ``state_atol`` only.
    threads : int
        Runs integrated at once: ``casadi.Function.map`` threads (CVODES), or threads each running whole
        runs of the compiled RODAS4 integrator (which releases the GIL).
    compiled : bool
        The default backend's loop compiled to C (:data:`dynagen.backends.registry.DEFAULT_COMPILED`, the
        ``backend`` of this call when ``backend`` is None).
    chunk : int, optional
        Runs per call (default: all); with ``progress`` a callback ``progress(done, total)``.
    backend : str, optional
        An entry of :data:`dynagen.backends.registry.BACKENDS` with ``batches``; where it cannot run here
        (no C compiler) its fallback runs, with a warning, and ``BatchResult.backend`` names the one that
        ran. The CVODES entries make one mapped call per chunk; RODAS4 makes every run one C call
        (:meth:`dynagen.backends.rodas.RodasIntegrator.integrate_batch`) and its grid outputs (the plant
        state, the input) another, the runs spread over ``threads`` threads. Default:
        :data:`~dynagen.backends.registry.DEFAULT`, or ``DEFAULT_COMPILED`` with ``compiled``.
    coordinates : {"plant", "error"}
        As in :func:`simulate`; ``"error"`` needs a backend with ``error_coordinates_in_batches`` (a
        fallback without it integrates the same runs in plant coordinates).
    max_num_steps : int
        Step limit per run (CVODES: per output interval).
    inputs : bool
        With RODAS4, also compute the controller's input along every run (``BatchResult.u``). False leaves
        ``u`` None and adds the reference back to the error coordinates on the grid once for all runs,
        instead of evaluating the library's output function along each run: for a metric of the state
        alone. The CVODES backends give no ``u``.

    Returns
    -------
    BatchResult
        Runs whose integrator failed or whose state left ``max_state`` are marked in ``ok``
        (and hold NaN), never silently dropped; a run stops where its state passes ``max_state``.

    Raises
    ------
    ValueError
        If a run's parameters are refused by the model's ``check_params`` (naming the run and the
        parameter), or the shapes or options do not fit (naming what is allowed).
    """
    plant = as_plant(plant)
    ctrl = _as_controller(controller, plant)
    name = (registry.DEFAULT_COMPILED if compiled else DEFAULT) if backend is None else backend
    batches = backend_names(batches=True)
    if name not in batches:
        raise ValueError(f"backend must be {one_of(batches)} for a batch, got {name!r}")
    entry = registry.backend(name)
    if coordinates == "error" and not entry.error_coordinates_in_batches:
        need = _needs(backend_names(error_coordinates_in_batches=True))
        raise ValueError(f"coordinates='error' in a batch needs {need}, got backend={name!r}")
    _check_options(entry, coordinates, atol)
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    t = _grid(t)
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    if x0.ndim != 2 or x0.shape[1] != plant.nx:
        raise ValueError(f"x0 must have shape (B, {plant.nx}) or ({plant.nx},) for {plant.name}, got {x0.shape}")
    # The plant's own parameters were validated when it was built; a caller's are validated here.
    P = np.atleast_2d(plant.params) if params is None else plant.check_params(params)
    B = max(x0.shape[0], P.shape[0])
    if x0.shape[0] not in (1, B) or P.shape[0] not in (1, B):
        raise ValueError(f"{x0.shape[0]} initial states and {P.shape[0]} parameter vectors do not broadcast")
    x0 = np.broadcast_to(x0, (B, plant.nx))
    P = np.broadcast_to(P, (B, plant.params.size))
    _need_controller(ctrl, entry)
    options = Options(rtol=rtol, atol=atol, max_state=max_state, max_num_steps=max_num_steps,
                      coordinates=coordinates, threads=threads, chunk=chunk or B, progress=progress,
                      inputs=bool(inputs))
    return _run(entry, True, plant, x0, t, ctrl, options, params=P)
