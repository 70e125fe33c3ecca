"""Simulate a generated plant in closed loop with a controller.

Two backends integrate the same equations:

* ``"casadi"`` (default): plant, controller (and its internal state) are
  composed into one CasADi graph and integrated over the whole horizon by one
  ``casadi.integrator`` call (CVODES, BDF with an exact AD Jacobian). This is
  the backend for the stiff closed loops.
* ``"compiled"``: the same closed loop generated to C with its Jacobian,
  built with the machine's C compiler (cached by hash, see
  :mod:`dynagen.backends.compiled`) and handed to the same CVODES call; falls back to
  ``"casadi"`` with a warning when there is no C compiler.
* ``"rodas"``: the same closed loop generated to C together with dynagen's
  RODAS4 driver (:mod:`dynagen.backends.rodas`): the whole horizon is one C call with
  no interpreter or virtual machine inside the step loop; the fastest backend
  for the stiff loops. Falls back to ``"compiled"`` with a warning when there
  is no C compiler.
* ``"scipy"``: ``scipy.integrate.solve_ivp`` with the generated numpy
  right-hand side and a numeric controller callback ``u = controller(t, x)``
  (what one would write by hand; slow for stiff loops).

With ``coordinates="error"`` a tracking loop is integrated in the deviation
``x - x_r(t)`` from the controller's reference state (the Delta laws: ``x_r =
(q_d, q'_d)``), so the integrator resolves the small tracking error rather than
the reference it follows; the output is ``x_r(t) + (x - x_r)`` on the grid, the
same trajectory, and ``atol`` keeps its meaning (absolute error in the state's
units). All backends refuse non-finite or exploding states with a
:class:`SimulationError` naming the time and the state, and stop there rather
than integrate the blow-up: beyond ``max_state`` the CasADi right-hand side
is NaN, which stops CVODES at once (RODAS4 checks the bound in its step loop,
the scipy backend in its right-hand side); an exception raised while the
scipy backend evaluates the right-hand side becomes a :class:`SimulationError`
too. A plant's parameters are validated by its model's ``check_params`` when
the plant is built, a batch's before anything is integrated.

What a run reports besides the integrated state (the plant state with the
reference added back, the controller's input ``u`` on the grid) is computed
over the whole grid by compiled code: with ``"rodas"`` inside the same library
as the integrator, by a helper thread while the integration runs
(:meth:`dynagen.backends.rodas.RodasIntegrator.integrate_outputs`), with
``"compiled"`` by a compiled loop over the grid; ``"casadi"``, which asks for
no compiler, maps it on CasADi's virtual machine. What a call builds (the
loop's graph, its libraries, the CVODES integrator of a grid) is kept on the
controller, whose settings are fixed once it is built, keyed on everything
else it depends on: the plant's dynamics function and parameter count, the
coordinates, ``max_state`` for the guarded loop, the grid and tolerances for an
integrator, and for a compiled library the compiler and cache folder asked for
in the environment; the libraries themselves are cached on disk by the hash of
their source, compiler, flags and CPU (:mod:`dynagen.backends.compiled`).
"""

from __future__ import annotations

import os
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import casadi
import numpy as np

from .control import Controller, ZeroInput

__all__ = ["Plant", "as_plant", "SimulationError", "SimulationResult", "BatchResult", "simulate", "track",
           "simulate_batch", "closed_loop_dae", "rodas_integrator", "settling_time"]


class SimulationError(RuntimeError):
    """The simulation diverged or the integrator failed; the message names the time."""


@dataclass(frozen=True)
class Plant:
    """A plant ``x' = F(x, u, params)`` available in both backends.

    Build it from a model (``model.plant("forward_dynamics")`` or :meth:`Plant.from_model`); every
    function that takes a plant also takes the :class:`~dynagen.model.Model` itself, whose plant is its
    ``forward_dynamics``.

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
        The true parameters the plant is simulated with: validated by ``model.check_params`` (the
        generated one) when the plant is built, and read-only.
    state_names : tuple of str
    input_names : tuple of str
    model : dynagen.model.Model or None
        The model it comes from (its output map, its parameter names).
    dynamics : str
        The name of the generated dynamics function.
    """

    name: str
    nx: int
    nu: int
    f_numpy: object
    f_casadi: object
    params: np.ndarray
    state_names: tuple = ()
    input_names: tuple = ()
    model: object = None
    dynamics: str = "forward_dynamics"

    @classmethod
    def from_model(cls, model, function: str = "forward_dynamics") -> "Plant":
        """Plant from a :class:`~dynagen.model.Model` and the name of its dynamics function ``(x, u, params)``.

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
        return cls(model.name, nx, nu, f_np, f_ca, np.asarray(model.params), tuple(orderings.get(args[0], ())),
                   tuple(orderings.get(args[1], ())), model, function)

    def __post_init__(self):
        # Validated once here, through the model's one validation path (the generated check_params), so
        # that no plant with a negative mass or a NaN length reaches an integrator; read-only, so that it
        # stays validated.
        params = np.array(self.params, dtype=float)
        if params.ndim != 1:
            raise ValueError(f"plant {self.name}: params must be one vector, got shape {params.shape}")
        if self.model is not None:
            params = np.array(self.model.check_params(params), dtype=float)
        params.flags.writeable = False
        object.__setattr__(self, "params", params)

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
        """The model's output map along states ``x`` (N, nx), with the plant's true parameters."""
        if self.model is None:
            raise AttributeError(f"plant {self.name} was built without a model: it has no output map")
        model = self.model if np.array_equal(self.model.params, self.params) else self.model.with_params(self.params)
        return model.output(x)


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


@dataclass
class SimulationResult:
    """A simulated trajectory.

    Attributes
    ----------
    t : ndarray, shape (N,)
    x : ndarray, shape (N, nx)
        Plant states.
    u : ndarray, shape (N, nu)
        Inputs applied, evaluated on the grid.
    z : ndarray, shape (N, nz)
        Controller states (empty columns for static laws).
    backend : str
    wall_time : float
        Seconds spent integrating (excluding graph construction).
    info : dict
        Integrator statistics.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    z: np.ndarray
    backend: str
    wall_time: float
    info: dict = field(default_factory=dict)
    y: np.ndarray | None = None
    y_ref: np.ndarray | None = None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return float(self.t[-1] - self.t[0]) / max(self.wall_time, 1e-12)

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``y - y_ref`` (N, ny) of a :func:`track` run."""
        if self.y is None or self.y_ref is None:
            raise AttributeError("this result has no tracked output: it comes from simulate(), not track()")
        return self.y - self.y_ref

    @property
    def error_norm(self) -> np.ndarray:
        """``|y - y_ref|`` (N,) of a :func:`track` run."""
        return np.linalg.norm(self.error, axis=1)

    def metrics(self, *, transient: float = 0.0, settle_tol: float | None = None) -> dict:
        """Tracking figures of a :func:`track` run, in the output's units.

        Parameters
        ----------
        transient : float
            RMS and max are taken over ``t >= t[0] + transient`` [s]; the RMS is a time average over that
            window (trapezoid on the grid, :func:`dynagen.metrics.time_rms`), not a mean over samples.
        settle_tol : float, optional
            Also the settling time: the last time ``|y - y_ref|`` exceeds it [s] (NaN if not settled).

        Returns
        -------
        dict
            ``rms_error``, ``max_error``, ``final_error``, ``peak_input`` (max |u|), ``real_time_factor``
            and, with ``settle_tol``, ``settling_time``.
        """
        err = self.error_norm
        keep = self.t >= self.t[0] + transient
        from .metrics import time_rms

        t0 = self.t[0] + transient
        if not t0 < self.t[-1]:
            raise ValueError(f"transient {transient:g} s leaves no window of the run [{self.t[0]:g}, {self.t[-1]:g}] s")
        out = {"rms_error": time_rms(self.t, err, (t0, self.t[-1])), "max_error": float(err[keep].max()),
               "final_error": float(err[-1]), "peak_input": float(np.abs(self.u).max()) if self.u.size else 0.0,
               "real_time_factor": self.real_time_factor}
        if settle_tol is not None:
            out["settling_time"] = settling_time(self.t, err, settle_tol)
        return out


def settling_time(t, err, tol) -> float:
    """Last time ``err`` exceeds ``tol`` (the time from which it stays within), ``t[0]`` if never; NaN if it
    has not settled by the end."""
    t, err = np.asarray(t), np.asarray(err)
    out = np.flatnonzero(err > tol)
    if out.size == 0:
        return float(t[0])
    if out[-1] == t.size - 1:
        return float("nan")
    return float(t[out[-1] + 1])


def _as_controller(controller, plant: Plant):
    if controller is None:
        return ZeroInput(plant.nx, plant.nu)
    return controller


def _state_labels(plant: Plant, nz: int) -> list:
    """A label per integrated state: the plant's state names (or ``x[k]``), then ``z[k]`` for the controller's."""
    names = tuple(plant.state_names)
    return ([names[k] if k < len(names) else f"x[{k}]" for k in range(plant.nx)]
            + [f"z[{k}] (controller)" for k in range(nz)])


def _describe(s, labels) -> str:
    """Which entry of the state ``s`` is largest (or non-finite), and the whole state, for an error message."""
    s = np.asarray(s, dtype=float).reshape(-1)
    labels = list(labels) + [f"s[{k}]" for k in range(len(labels), s.size)]
    bad = np.flatnonzero(~np.isfinite(s))
    if bad.size:
        head = "non-finite " + ", ".join(labels[k] for k in bad[:4]) + (" ..." if bad.size > 4 else "")
    else:
        k = int(np.argmax(np.abs(s)))
        head = f"|x|_max = {abs(s[k]):.3g} in {labels[k]}"
    return f"{head}; state {np.array2string(s, precision=4, max_line_width=10_000)}"


def _check_states(t, x, max_state, labels=(), z=None):
    """Refuse a trajectory (plant states ``x`` (N, nx), controller states ``z`` (N, nz)) that is non-finite or
    passes ``max_state`` at some grid time, naming the first one."""
    # One reduction over the whole array decides the common case (NaN propagates through max, inf is past
    # any limit); the row-by-row search runs only for a trajectory that fails.
    parts = [a for a in (x, z) if a is not None and a.size]
    # max and min without the temporary of abs (NaN fails both comparisons, as it fails the row search).
    if all(a.max() <= max_state and a.min() >= -max_state for a in parts):
        return
    bad = np.zeros(t.size, dtype=bool)
    for a in parts:
        bad |= ~(np.abs(a).max(axis=1) <= max_state)
    if bad.any():
        k = int(np.argmax(bad))
        state = x[k] if z is None else np.concatenate([x[k], z[k]])
        raise SimulationError(f"state diverged at t = {t[k]:.6g} s (first output time past the limit {max_state:g}): "
                              f"{_describe(state, labels)}")


def simulate(plant: Plant, x0, t, controller=None, *, backend: str = "casadi", rtol: float = 1e-8,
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
        A :class:`~dynagen.control.Controller` (both backends), or a plain
        callable ``u = f(t, x)`` (scipy backend only). Default: zero input.
    backend : {"casadi", "compiled", "rodas", "scipy"}
    rtol : float
        Relative tolerance.
    atol : float or array_like, shape (nx + nz,)
        Absolute tolerance; per state (plant states, then controller states) with ``"rodas"`` only.
    coordinates : {"plant", "error"}
        ``"error"``: integrate ``x - x_r(t)`` (casadi, compiled and rodas backends; the controller must
        provide :meth:`~dynagen.control.Controller.reference_state`).
    max_state : float
        Any state entry (plant or controller state) beyond this magnitude counts as divergence. Every
        backend stops there, inside the integration, rather than integrating the blow-up: CVODES through a
        right-hand side that turns NaN beyond it, RODAS4 in its step loop, the scipy backend in its
        right-hand side.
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
        On bad arguments (the plant's parameters were validated when it was built).
    """
    plant = as_plant(plant)
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.isfinite(t).all() or not np.all(np.diff(t) > 0):
        raise ValueError(f"t must be an increasing 1-D grid of at least 2 finite times, got shape {t.shape}"
                         + ("" if t.ndim != 1 or np.isfinite(t).all() else f" with non-finite times {t[~np.isfinite(t)]}"))
    if not max_state > 0:
        raise ValueError(f"max_state must be > 0, got {max_state!r}")
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.size != plant.nx:
        raise ValueError(f"x0 must have {plant.nx} entries for {plant.name}, got {x0.size}")
    if not np.isfinite(x0).all():
        raise ValueError(f"x0 must be finite, got {x0}")
    ctrl = _as_controller(controller, plant)
    if backend not in ("casadi", "compiled", "rodas", "scipy"):
        raise ValueError(f"backend must be 'casadi', 'compiled', 'rodas' or 'scipy', got {backend!r}")
    if coordinates not in ("plant", "error"):
        raise ValueError(f"coordinates must be 'plant' or 'error', got {coordinates!r}")
    if coordinates == "error" and backend == "scipy":
        raise ValueError("coordinates='error' needs a CasADi-traced loop: use backend 'casadi', 'compiled' or 'rodas'")
    if np.ndim(atol) and backend != "rodas":
        raise ValueError(f"a per-state atol (shape {np.shape(atol)}) needs backend='rodas'; {backend!r} takes a "
                         "scalar")
    res = None
    if backend == "rodas":
        res = _simulate_rodas(plant, x0, t, ctrl, rtol, atol, max_state, max_num_steps, coordinates)
        backend = "compiled" if res is None else backend
    if res is None and backend in ("casadi", "compiled"):
        res = _simulate_casadi(plant, x0, t, ctrl, rtol, atol, max_state, max_num_steps, backend == "compiled",
                               coordinates)
    if res is None:
        res = _simulate_scipy(plant, x0, t, ctrl, rtol, atol, max_state, method)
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


def _loop_expressions(plant: Plant, ctrl: Controller, coordinates: str):
    """Symbols ``(t, s, p)``, the closed-loop ``ds/dt``, the reference ``x_r(t)`` added back to ``s``, and the
    expressions ``(x, u)`` of the plant state and the controller's input in terms of ``(t, s)``.

    ``s = (x, z)`` in plant coordinates, ``s = (x - x_r(t), z)`` in error coordinates.
    """
    tt = casadi.SX.sym("t")
    xs = casadi.SX.sym("x", plant.nx)
    z = casadi.SX.sym("z", ctrl.nz)
    p = casadi.SX.sym("p", plant.params.size)
    if coordinates == "error":
        ref = ctrl.reference_state(tt)
        if ref is None:
            raise ValueError(f"controller {ctrl.name!r} has no reference state, so coordinates='error' does not "
                             "apply; use coordinates='plant'")
        xr, dxr = (casadi.densify(casadi.SX(v)) for v in ref)
        if xr.shape != (plant.nx, 1) or dxr.shape != (plant.nx, 1):
            raise ValueError(f"{ctrl.name}.reference_state must give two ({plant.nx}, 1) columns, got {xr.shape}, "
                             f"{dxr.shape}")
    else:
        xr = dxr = casadi.SX(plant.nx, 1)  # structurally zero: nothing to add back
    x = xs + xr
    u, zdot = ctrl.casadi_function()(tt, x, z)
    ode = casadi.cse(casadi.vertcat(plant.f_casadi(x, u, p) - dxr, zdot))
    return tt, casadi.vertcat(xs, z), p, ode, casadi.Function("x_ref", [tt], [xr]), (x, u)


def _reference_on_grid(x_ref: casadi.Function, t):
    """``x_r`` at every time of ``t``, shape (N, nx); None in plant coordinates (``x_r`` structurally zero)."""
    if x_ref.sparsity_out(0).nnz() == 0:
        return None
    return np.asarray(x_ref.map(t.size)(t.reshape(1, -1))).T


def _to_plant(ctrl_ref: casadi.Function, t, traj, nx):
    """Add the reference state back on the grid (a no-op in plant coordinates)."""
    xr = _reference_on_grid(ctrl_ref, t)
    if xr is None:
        return traj
    traj = traj.copy()
    traj[:, :nx] += xr
    return traj


def closed_loop_dae(plant: Plant, ctrl: Controller, name: str = "closed_loop",
                    compiled: bool = False, coordinates: str = "plant",
                    max_state: float | None = None) -> casadi.Function:
    """The closed loop ``(x, z)' = (F(x, u, p), zdot)`` as a CasADi DAE function (integrator input names).

    The plant parameters are the DAE's parameter input ``p``, so one function serves a single run
    (``p`` = the plant's) and batches of parameter draws. With ``compiled`` it is generated to C with its
    Jacobian (``dynagen.backends.compiled``); without a C compiler the SX function comes back, with a warning.
    With ``coordinates="error"`` the state is ``(x - x_r(t), z)`` (see :func:`simulate`). With ``max_state``
    the derivative is NaN wherever an entry of the integrated state exceeds it in magnitude, so that an
    integrator stops there (CVODES at once with ``regularity_check``) instead of following a blow-up.
    """
    return _loop_dae(plant, ctrl, name, compiled, coordinates, max_state)[0]


def _loop_dae(plant, ctrl, name, compiled, coordinates, max_state=None):
    """:func:`closed_loop_dae` together with the reference ``x_r(t)`` its state is measured from."""
    tt, s, p, ode, x_ref, _ = _loop_expressions(plant, ctrl, coordinates)
    if max_state is not None and np.isfinite(max_state):
        # Divergence was looked for on the output grid only, after the integration: CVODES followed a
        # blow-up for up to max_num_steps steps per output interval (tens of seconds) before it failed.
        # A NaN derivative beyond the limit ends the run at the first evaluation there; the comparison and
        # the choice cost a few operations per evaluation (not per output), and below the limit the
        # derivative and its Jacobian are those of the loop.
        # Row by row (row k is NaN when |s_k| passes the limit): a NaN in any row stops CVODES all the same,
        # and each row gains a dependency on its own state only, so the Jacobian keeps its sparsity (the
        # diagonal is in the Newton matrix I - gamma J anyway). A test of the whole state in every row would
        # make it dense, costing up to 45 % per step of a compiled loop.
        ode = casadi.vertcat(*[casadi.if_else(casadi.fabs(s[k]) > float(max_state), np.nan, ode[k])
                               for k in range(ode.numel())])
    empty = casadi.SX(0, 1)
    dae = casadi.Function(name, [tt, s, empty, p, empty], [ode, empty, empty, empty],
                          casadi.dyn_in(), casadi.dyn_out())
    if compiled:
        from .backends.compiled import compile_functions

        dae = compile_functions([dae], f"{plant.name}_{ctrl.name}_{name}")[name]
    return dae, x_ref


def _need_controller(ctrl, backend):
    if not isinstance(ctrl, Controller):
        raise TypeError(
            f"the {backend} backend needs a dynagen.control.Controller (a law CasADi can trace), got {ctrl!r}; "
            "wrap a CasADi-traceable callable in FunctionController, or use backend='scipy'"
        )


def _initial(plant, ctrl, x0, t, x_ref):
    """The integrator's initial state ``s0`` in the chosen coordinates, for one ``x0`` (nx,) or a batch (B, nx)."""
    z0 = np.asarray(ctrl.initial_state(), dtype=float)
    s0 = np.concatenate([x0, np.broadcast_to(z0, np.shape(x0)[:-1] + z0.shape)], axis=-1)
    if x_ref.sparsity_out(0).nnz():
        # x_r(t0) is a property of the fixed law and the start time: kept on the controller (a call through
        # CasADi's virtual machine costs about a percent of the headline run).
        t0 = float(t[0])
        s0[..., :plant.nx] -= _cached(ctrl, "x_ref_at", (x_ref, t0), lambda: np.asarray(x_ref(t0)).ravel(), size=8)
    return s0


def _build_key() -> tuple:
    """What a compiled artefact kept on a controller depends on besides the loop itself: the compiler asked
    for and the cache folder, both read from the environment (``$CC``; ``$DYNAGEN_CACHE``, ``$XDG_CACHE_HOME``,
    ``$HOME``, see :func:`dynagen.backends.compiled.cache_dir`), so that a changed one builds or loads anew
    instead of reusing a library built otherwise."""
    env = os.environ
    return env.get("CC"), env.get("DYNAGEN_CACHE"), env.get("XDG_CACHE_HOME"), env.get("HOME")


def _cached(ctrl, what: str, key, build, size: int | None = None):
    """``build()`` kept on the controller under ``(what, key)``: its settings are fixed once it is built, so
    what is derived from it and from ``key`` (which names everything else it depends on) stays valid.

    With ``size`` the cache keeps the ``size`` most recently used entries of that kind (integrators built
    for one grid each), so a loop over many grids does not keep them all alive.
    """
    cache = ctrl.__dict__.setdefault("_dynagen_cache", {}).setdefault(what, OrderedDict())
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    value = cache[key] = build()
    if size is not None:
        while len(cache) > size:
            cache.popitem(last=False)
    return value


def _grid_outputs_function(plant, ctrl, coordinates) -> casadi.Function:
    """``(t, s, p) -> (x, u)``: the plant state (the reference added back in error coordinates) and the
    controller's input at one grid point of an integrated trajectory ``s = (x or x - x_r, z)``."""
    tt, s, p, _, _, (x, u) = _loop_expressions(plant, ctrl, coordinates)
    return casadi.Function("grid_outputs", [tt, s, p], casadi.cse([casadi.densify(x), casadi.densify(u)]),
                           ["t", "s", "p"], ["x", "u"])


def _grid_outputs(plant, ctrl, coordinates, compiled: bool):
    """A callable ``(t (N,), traj (N, nx + nz), p) -> (x (N, nx), u (N, nu))`` over a whole grid, built once per
    loop: a compiled, threaded C loop (:func:`dynagen.backends.compiled.compile_batch`) for the compiled
    backends, ``map`` on CasADi's virtual machine (one mapped function per grid size) otherwise."""
    key = (plant.f_casadi, plant.params.size, coordinates, compiled) + (_build_key() if compiled else ())

    def build():
        fn = _grid_outputs_function(plant, ctrl, coordinates)
        if compiled:
            from .backends.compiled import compile_batch

            # One thread: an OpenMP loop over a 2001-point grid waits at its end for a second thread whose
            # core may be busy with another process (measured: 0.83 ms against 0.70 ms on one thread).
            batch = compile_batch(fn, f"{plant.name}_{ctrl.name}_{coordinates}_grid_outputs", threads=1)
            return lambda t, traj, p: batch(t.reshape(-1, 1), traj, p)

        def vm(t, traj, p):
            mapped = _cached(ctrl, "grid_outputs_map", (key, t.size), lambda: fn.map(t.size), size=4)
            x, u = mapped(t.reshape(1, -1), traj.T, p)
            return np.asarray(x).T, np.asarray(u).T

        return vm

    return _cached(ctrl, "grid_outputs", key, build)


def _result(plant, ctrl, t, x, z, u, backend, wall, info, max_state):
    _check_states(t, x, max_state, _state_labels(plant, ctrl.nz), z)
    return SimulationResult(t, x, u, z, backend, wall, info)


def rodas_integrator(plant: Plant, ctrl: Controller, coordinates: str = "plant"):
    """The closed loop's compiled RODAS4 integrator (:class:`dynagen.backends.rodas.RodasIntegrator`) and ``x_r``.

    Built once per controller, plant dynamics function, coordinates, compiler and cache folder, and cached
    on disk by the C source's hash; ``(None, x_ref)`` without a C compiler. The controller's settings are
    fixed once it is built (:class:`dynagen.control.Controller`), so the loop is determined by the plant's
    CasADi dynamics function (the object itself is the key: a torque-input and an acceleration-input plant,
    or two user plants of one name, never share a library) and the coordinates. The library also holds the
    loop's grid outputs ``(t, s, p) -> (x, u)`` (:meth:`~dynagen.backends.rodas.RodasIntegrator.outputs`):
    the plant state with the reference added back and the controller's input, so that a run's whole
    post-processing is one more C call over the grid.
    """
    from .backends.rodas import compile_rodas

    def build():
        tt, s, p, ode, x_ref, _ = _loop_expressions(plant, ctrl, coordinates)
        fn = casadi.Function("closed_loop", [tt, s, p], [ode])
        post = _grid_outputs_function(plant, ctrl, coordinates)
        return compile_rodas(fn, f"{plant.name}_{ctrl.name}_{coordinates}", outputs=post), x_ref

    return _cached(ctrl, "rodas", (plant.f_casadi, plant.params.size, coordinates) + _build_key(), build)


def _output_threads() -> int:
    """2 when a second core is idle at this moment (the helper thread of
    :meth:`~dynagen.backends.rodas.RodasIntegrator.integrate_outputs` then computes the grid outputs while the
    integration runs), else 1 (after the integration, on this thread).

    A helper on a core that another process keeps busy costs more than it saves (it takes time from the
    integrator, measured 3.9 against 3.6 ms on the Delta's headline run with both cores loaded, against 2.9
    ms with one idle), so the choice is made per call, from the number of tasks running now
    (``/proc/loadavg``, this one included) against the cores this process may use. The numbers are the same
    either way; only where they are computed changes.
    """
    from .backends.compiled import default_threads

    cores = default_threads()
    if cores < 2:
        return 1
    try:
        fd = os.open("/proc/loadavg", os.O_RDONLY)
        try:
            running = int(os.read(fd, 128).split()[3].split(b"/")[0])
        finally:
            os.close(fd)
    except (OSError, ValueError, IndexError):
        return 2 if os.getloadavg()[0] < cores - 1 else 1  # the 1-minute average where /proc is not there
    return 2 if running < cores else 1


def _simulate_rodas(plant, x0, t, ctrl, rtol, atol, max_state, max_num_steps, coordinates):
    from .backends.rodas import RodasError

    _need_controller(ctrl, "rodas")
    integ, x_ref = rodas_integrator(plant, ctrl, coordinates)
    if integ is None:
        return None
    s0 = _initial(plant, ctrl, x0, t, x_ref)
    try:
        # The grid outputs (x with the reference added back, u) are computed alongside, on a second thread
        # where there is a second core; wall_time is the integration's own, timed in C.
        traj, y, info = integ.integrate_outputs(s0, plant.params, t, threads=_output_threads(), rtol=rtol, atol=atol,
                                                max_steps=max_num_steps, max_state=max_state)
    except RodasError as exc:
        where = ""
        if exc.state is not None:
            state = _to_plant(x_ref, np.array([exc.state_time]), exc.state.reshape(1, -1), plant.nx)[0]
            where = (f"; at the last output time before, t = {exc.state_time:.6g} s: "
                     f"{_describe(state, _state_labels(plant, ctrl.nz))}")
        raise SimulationError(f"{exc}{where}") from exc
    wall = info.pop("integration_s")
    nx = plant.nx
    return _result(plant, ctrl, t, y[:, :nx], traj[:, nx:], y[:, nx:], "rodas", wall, info, max_state)


def _cvodes(plant, ctrl, t, dae, rtol, atol, max_num_steps):
    """The whole-horizon CVODES integrator of ``dae`` on the grid ``t`` and its options, kept on the controller
    for the four most recent grids and settings."""
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": max_num_steps, "regularity_check": True}
    key = (dae, t.tobytes(), float(rtol), float(atol), int(max_num_steps))
    # regularity_check makes CVODES stop at the first NaN/Inf (and so at max_state) instead of shrinking its
    # step forever.
    F = _cached(ctrl, "cvodes", key, lambda: casadi.integrator("closed_loop", "cvodes", dae, float(t[0]),
                                                               t[1:].tolist(), opts), size=4)
    return F, opts


def _simulate_casadi(plant, x0, t, ctrl, rtol, atol, max_state, max_num_steps, compiled=False,
                     coordinates="plant"):
    _need_controller(ctrl, "compiled" if compiled else "casadi")
    key = (plant.f_casadi, plant.params.size, coordinates, compiled, float(max_state)) + (
        _build_key() if compiled else ())
    dae, x_ref = _cached(ctrl, "dae", key,
                         lambda: _loop_dae(plant, ctrl, "closed_loop", compiled, coordinates, max_state))
    backend = "compiled" if dae.class_name() == "External" else "casadi"
    F, opts = _cvodes(plant, ctrl, t, dae, rtol, atol, max_num_steps)
    s0 = _initial(plant, ctrl, x0, t, x_ref)
    t0 = time.perf_counter()
    try:
        sf = np.asarray(F(x0=s0, p=plant.params)["xf"]).T
    except RuntimeError as exc:
        raise SimulationError(_locate_failure(F, exc, s0, plant, ctrl, t, opts, dae, x_ref, max_state,
                                               coordinates)) from exc
    wall = time.perf_counter() - t0
    traj = np.vstack([s0, sf])
    stats = F.stats()
    info = {k: stats.get(k) for k in ("nsteps", "nfevals", "nlinsetups", "netfails")}
    # The post-processing runs where the loop does: compiled over the grid for the compiled backend, on the
    # virtual machine for the casadi backend (which asks for no compiler).
    x, u = _grid_outputs(plant, ctrl, coordinates, backend == "compiled")(t, traj, plant.params)
    return _result(plant, ctrl, t, x, traj[:, plant.nx:], u, backend, wall, info, max_state)


#: What CVODES' return flags mean for a closed loop (the flag is the end of CasADi's message).
_CVODES_FLAGS = {
    "CV_RHSFUNC_FAIL": "the right-hand side was non-finite there (the state passed max_state, or the model or the "
                       "law is undefined at that state)",
    "CV_TOO_MUCH_WORK": "max_num_steps steps were taken within one output interval (the loop is too stiff or "
                        "switches too fast there)",
    "CV_CONV_FAILURE": "the Newton iteration failed repeatedly with the smallest step",
    "CV_ERR_FAILURE": "the error test failed repeatedly with the smallest step",
    "CV_TOO_CLOSE": "the output times are too close together",
}


def _locate_failure(F, exc, s0, plant, ctrl, t, opts, dae, x_ref, max_state, coordinates) -> str:
    """Name the time and the state at which a whole-horizon CVODES call failed.

    The integrator's statistics hold ``tcur``, where CVODES was when it last returned, and ``hcur``, its
    step there: the failure lies after ``tcur``, in the next output interval or a step beyond it. One
    integration over the grid's times up to ``tcur`` gives the state there (a single run however late the
    failure, where integrating interval by interval built an integrator per output interval). The loop is
    then followed from there without the ``max_state`` guard, each time to a fixed end (so that nothing is
    evaluated beyond it) and with a bounded number of steps, first to where it fails (the end of the next
    output interval or of the step, doubled until the loop fails), then bisecting for the first time it
    cannot be followed to: which tells a state passing the limit, and when, from a right-hand side that is
    undefined there.
    """
    stats = F.stats()
    tc, hc = float(stats.get("tcur", np.nan)), float(stats.get("hcur", np.nan))
    flag = next((f for f in _CVODES_FLAGS if f in str(exc)), None)
    why = _CVODES_FLAGS[flag] if flag else f"CVODES failed ({str(exc).splitlines()[-1]})"
    labels = _state_labels(plant, ctrl.nz)
    if not (np.isfinite(tc) and t[0] <= tc <= t[-1]):
        return f"integrator failed: {why}: {exc}"
    k = int(np.searchsorted(t, tc, side="right"))  # t[k]: the first output time CVODES did not reach
    t_next = float(t[min(k, t.size - 1)])
    t_end = min(float(t[-1]), max(t_next, tc + hc if np.isfinite(hc) and hc > 0 else t_next))
    stopped = f"integrator stopped after t = {tc:.6g} s (before t = {t_end:.6g} s): {why} (limit {max_state:g})"
    sc = s0
    if tc > t[0]:
        grid = [float(v) for v in t[1:] if v < tc] + [tc]
        try:
            Fc = casadi.integrator("closed_loop_to_failure", "cvodes", dae, float(t[0]), grid, opts)
            sc = np.asarray(Fc(x0=s0, p=plant.params)["xf"], dtype=float)[:, -1]
        except RuntimeError:
            return stopped

    def describe(tk, sk):
        x = _to_plant(x_ref, np.array([tk]), np.asarray(sk, dtype=float).reshape(1, -1), plant.nx)[0]
        return _describe(x, labels)

    at_tc = f"at t = {tc:.6g} s: {describe(tc, sc)}"
    if flag != "CV_RHSFUNC_FAIL" or not t_end > tc:
        return f"{stopped}; {at_tc}"
    # The loop from (tc, sc) to tc + h in the scaled time tau = (t - tc) / h in [0, 1]: one integrator for
    # every end time h, whose final time is a stop time.
    raw, _ = _loop_dae(plant, ctrl, "closed_loop_unguarded", False, coordinates)
    tau, h = casadi.SX.sym("tau"), casadi.SX.sym("h")
    ss, pp, none = casadi.SX.sym("s", sc.size), casadi.SX.sym("p", plant.params.size), casadi.SX(0, 1)
    scaled = {"t": tau, "x": ss, "p": casadi.vertcat(pp, h), "ode": h * raw(tc + tau * h, ss, none, pp, none)[0]}
    look = casadi.integrator("closed_loop_look", "cvodes", scaled, 0.0, 1.0,
                             dict(opts, max_num_steps=min(int(opts["max_num_steps"]), 2000)))

    def follow(t_b):
        """The state at ``t_b`` and None, or None and why the loop cannot be followed there."""
        try:
            sb = np.asarray(look(x0=sc, p=np.r_[plant.params, t_b - tc])["xf"], dtype=float).ravel()
        except RuntimeError as step_exc:
            return None, str(step_exc)
        return (sb, None) if np.isfinite(sb).all() and np.abs(sb).max() <= max_state else (sb, "past")

    lo, s_lo = tc, sc
    for _ in range(5):
        s_hi, bad = follow(t_end)
        if bad is not None or t_end >= t[-1]:
            break
        lo, s_lo, t_end = t_end, s_hi, min(float(t[-1]), tc + 2 * (t_end - tc))  # it fails later
    if bad is None:
        return f"{stopped}; {at_tc}"
    hi = t_end
    while hi - lo > 1e-7 * (t_end - tc):
        mid = 0.5 * (lo + hi)
        s_mid, bad_mid = follow(mid)
        if bad_mid is None:
            lo, s_lo = mid, s_mid
        else:
            hi, s_hi, bad = mid, s_mid, bad_mid
    if bad == "past":
        return (f"state diverged at t = {hi:.6g} s (it passed the limit {max_state:g} between t = {lo:.9g} s and "
                f"t = {hi:.9g} s): {describe(hi, s_hi)}")
    if "CV_RHSFUNC_FAIL" in bad:
        return (f"the right-hand side became non-finite at t = {hi:.6g} s (the model or the law is undefined at "
                f"the state reached there, limit {max_state:g}); at t = {lo:.9g} s: {describe(lo, s_lo)}")
    return f"{stopped}; the loop cannot be followed past t = {lo:.6g} s; at t = {lo:.9g} s: {describe(lo, s_lo)}"


def _simulate_scipy(plant, x0, t, ctrl, rtol, atol, max_state, method):
    from scipy.integrate import solve_ivp

    nx = plant.nx
    if isinstance(ctrl, Controller):
        fn = ctrl.casadi_function()

        def law(tk, xk, zk):
            u, zdot = fn(tk, xk, zk)
            return np.asarray(u, dtype=float).reshape(-1), np.asarray(zdot, dtype=float).reshape(-1)

        z0 = ctrl.initial_state()
    else:
        z0 = np.zeros(0)

        def law(tk, xk, zk):
            return np.asarray(ctrl(tk, xk), dtype=float).reshape(-1), np.zeros(0)

    params = plant.params
    labels = _state_labels(plant, z0.size)

    def rhs(tk, s):
        if not np.isfinite(s).all() or np.abs(s).max() > max_state:
            raise SimulationError(f"state diverged at t = {tk:.6g} s (limit {max_state:g}): {_describe(s, labels)}")
        xk, zk = s[:nx], s[nx:]
        try:
            u, zdot = law(tk, xk, zk)
            ds = np.concatenate([plant.f_numpy(xk, u, params), zdot])
        except Exception as exc:
            # The generated numpy code evaluates one point with the math module, which raises where the model
            # is undefined (ZeroDivisionError, "math domain error"): at a state the loop should not reach.
            raise SimulationError(f"the right-hand side failed at t = {tk:.6g} s ({type(exc).__name__}: {exc}): "
                                  f"{_describe(s, labels)}") from exc
        if not np.isfinite(ds).all():
            raise SimulationError(f"the right-hand side became non-finite at t = {tk:.6g} s (the model or the law is "
                                  f"undefined at this state): {_describe(s, labels)}")
        return ds

    s0 = np.concatenate([x0, z0])
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (t[0], t[-1]), s0, t_eval=t, method=method, rtol=rtol, atol=atol)
    wall = time.perf_counter() - t0
    if sol.status != 0:
        raise SimulationError(f"solve_ivp ({method}) failed at t = {sol.t[-1]:.6g} s: {sol.message}")
    traj = sol.y.T
    _check_states(t, traj, max_state, labels)
    uu = np.array([law(tk, sk[:nx], sk[nx:])[0] for tk, sk in zip(t, traj)])
    return SimulationResult(t, traj[:, :nx], uu, traj[:, nx:], "scipy", wall,
                            {"nfev": sol.nfev, "njev": sol.njev, "nlu": sol.nlu})


@dataclass
class BatchResult:
    """Many closed-loop runs on one time grid.

    Attributes
    ----------
    t : ndarray, shape (N,)
    x : ndarray, shape (B, N, nx)
        Plant states of each run.
    z : ndarray, shape (B, N, nz)
        Controller states of each run.
    params : ndarray, shape (B, n_params)
        The plant parameters each run used.
    ok : ndarray of bool, shape (B,)
        Runs that stayed finite and below ``max_state``.
    wall_time : float
    u : ndarray, shape (B, N, nu), or None
        The controller's input along each run (the ``"rodas"`` backend computes it with the run; None for
        the CVODES backends).
    backend : str
    """

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray
    params: np.ndarray
    ok: np.ndarray
    wall_time: float
    u: np.ndarray | None = None
    backend: str = "casadi"


def batch_integrator(plant: Plant, ctrl: Controller, t, *, rtol=1e-8, atol=1e-10, max_num_steps=1_000_000,
                     compiled=False, max_state: float | None = None) -> casadi.Function:
    """CVODES over the grid ``t`` as a function ``(x0, p) -> xf`` of the initial state and the plant parameters.

    With ``max_state`` a run whose state passes it stops there (see :func:`closed_loop_dae`).
    """
    dae = closed_loop_dae(plant, ctrl, "batch_loop", compiled, max_state=max_state)
    t = np.asarray(t, dtype=float)
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": max_num_steps, "regularity_check": False}
    return casadi.integrator("batch", "cvodes", dae, float(t[0]), t[1:].tolist(), opts)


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
        Per state with ``backend="rodas"`` only.
    threads : int
        Runs integrated at once: ``casadi.Function.map`` threads (CVODES), or threads each running whole
        runs of the compiled RODAS4 integrator (which releases the GIL).
    compiled : bool
        CVODES on the closed loop compiled to C (the ``backend`` of this call when ``backend`` is None).
    chunk : int, optional
        Runs per call (default: all); with ``progress`` a callback ``progress(done, total)``.
    backend : {"casadi", "compiled", "rodas"}, optional
        ``"rodas"``: every run is one C call of the compiled RODAS4 integrator
        (:meth:`dynagen.backends.rodas.RodasIntegrator.integrate_batch`) and its grid outputs (the plant
        state, the input) another, the runs spread over ``threads`` threads; falls back to ``"compiled"``
        with a warning without a C compiler. Default: ``"compiled"`` if ``compiled`` else ``"casadi"``
        (one mapped CVODES call per chunk).
    coordinates : {"plant", "error"}
        As in :func:`simulate`; ``"error"`` needs ``backend="rodas"``.
    max_num_steps : int
        Step limit per run (CVODES: per output interval).
    inputs : bool
        With ``backend="rodas"``, also compute the controller's input along every run (``BatchResult.u``).
        False leaves ``u`` None and adds the reference back to the error coordinates on the grid once for
        all runs, instead of evaluating the library's output function along each run (about 13 % of a run
        of the Delta's adaptive law): for a metric of the state alone. The CVODES backends give no ``u``.

    Returns
    -------
    BatchResult
        Runs whose integrator failed or whose state left ``max_state`` are marked in ``ok``
        (and hold NaN), never silently dropped; a run stops where its state passes ``max_state``.

    Raises
    ------
    ValueError
        If a run's parameters are refused by the model's ``check_params`` (naming the run and the
        parameter), or the shapes or options do not fit.
    """
    plant = as_plant(plant)
    ctrl = _as_controller(controller, plant)
    backend = ("compiled" if compiled else "casadi") if backend is None else backend
    if backend not in ("casadi", "compiled", "rodas"):
        raise ValueError(f"backend must be 'casadi', 'compiled' or 'rodas' for a batch, got {backend!r}")
    if coordinates not in ("plant", "error"):
        raise ValueError(f"coordinates must be 'plant' or 'error', got {coordinates!r}")
    if coordinates == "error" and backend != "rodas":
        raise ValueError(f"coordinates='error' in a batch needs backend='rodas', got backend={backend!r}")
    if np.ndim(atol) and backend != "rodas":
        raise ValueError(f"a per-state atol (shape {np.shape(atol)}) needs backend='rodas'; {backend!r} takes a "
                         "scalar")
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.isfinite(t).all() or not np.all(np.diff(t) > 0):
        raise ValueError(f"t must be an increasing 1-D grid of at least 2 finite times, got shape {t.shape}"
                         + ("" if t.ndim != 1 or np.isfinite(t).all() else f" with non-finite times {t[~np.isfinite(t)]}"))
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    if x0.ndim != 2 or x0.shape[1] != plant.nx:
        raise ValueError(f"x0 must have shape (B, {plant.nx}) or ({plant.nx},) for {plant.name}, got {x0.shape}")
    P = plant.check_params(plant.params if params is None else params)
    B = max(x0.shape[0], P.shape[0])
    if x0.shape[0] not in (1, B) or P.shape[0] not in (1, B):
        raise ValueError(f"{x0.shape[0]} initial states and {P.shape[0]} parameter vectors do not broadcast")
    x0 = np.broadcast_to(x0, (B, plant.nx))
    P = np.broadcast_to(P, (B, plant.params.size))
    chunk = chunk or B
    if backend == "rodas":
        _need_controller(ctrl, "rodas")
        integ, x_ref = rodas_integrator(plant, ctrl, coordinates)
        if integ is not None:
            return _batch_rodas(plant, ctrl, integ, x_ref, x0, P, t, rtol, atol, max_state, threads, chunk,
                                progress, max_num_steps, bool(inputs))
        backend = "compiled"  # compile_rodas has warned that there is no C compiler
    s0 = np.hstack([x0, np.tile(ctrl.initial_state(), (B, 1))])
    F = batch_integrator(plant, ctrl, t, rtol=rtol, atol=atol, compiled=backend == "compiled", max_state=max_state,
                         max_num_steps=max_num_steps)
    ns = plant.nx + ctrl.nz
    out = np.full((B, t.size, ns), np.nan)
    ok = np.ones(B, dtype=bool)
    t0 = time.perf_counter()
    for start in range(0, B, chunk):
        stop = min(B, start + chunk)
        n = stop - start
        Fm = F.map(n, "thread", threads) if n > 1 else F
        try:
            xf = np.asarray(Fm(x0=s0[start:stop].T, p=P[start:stop].T)["xf"])
            out[start:stop, 0] = s0[start:stop]
            # map concatenates the runs' (ns, N-1) blocks side by side.
            out[start:stop, 1:] = xf.reshape(ns, n, t.size - 1).transpose(1, 2, 0)
        except RuntimeError:
            # One failing run fails the mapped call: redo this chunk run by run to mark which.
            for k in range(start, stop):
                try:
                    xf = np.asarray(F(x0=s0[k], p=P[k])["xf"])
                    out[k, 0], out[k, 1:] = s0[k], xf.T
                except RuntimeError:
                    ok[k] = False
        if progress is not None:
            progress(stop, B)
    wall = time.perf_counter() - t0
    bad = ~np.isfinite(out).all(axis=(1, 2)) | (np.abs(np.nan_to_num(out)).max(axis=(1, 2)) > max_state)
    ok &= ~bad
    return BatchResult(t, out[..., :plant.nx], out[..., plant.nx:], np.array(P), ok, wall, None, backend)


def _batch_rodas(plant, ctrl, integ, x_ref, x0, P, t, rtol, atol, max_state, threads, chunk, progress,
                 max_num_steps, inputs=True):
    """The runs of :func:`simulate_batch` on the compiled RODAS4 integrator, ``chunk`` at a time."""
    B, nx = x0.shape
    s0 = _initial(plant, ctrl, x0, t, x_ref)
    ns, nu = nx + ctrl.nz, integ.ny - nx
    x = np.full((B, t.size, nx), np.nan)
    z = np.full((B, t.size, ns - nx), np.nan)
    u = np.full((B, t.size, nu), np.nan) if inputs else None
    ok = np.zeros(B, dtype=bool)
    t0 = time.perf_counter()
    # Without the inputs the plant state is the integrated error plus the reference, the same on every run.
    x_grid = None if inputs else _reference_on_grid(x_ref, t)
    for start in range(0, B, chunk):
        stop = min(B, start + chunk)
        if inputs:
            traj, y, ok_k, _ = integ.integrate_batch(s0[start:stop], P[start:stop], t, threads=threads, outputs=True,
                                                     rtol=rtol, atol=atol, max_steps=max_num_steps,
                                                     max_state=max_state)
            x[start:stop], u[start:stop] = y[..., :nx], y[..., nx:]
        else:
            traj, ok_k, _ = integ.integrate_batch(s0[start:stop], P[start:stop], t, threads=threads, rtol=rtol,
                                                  atol=atol, max_steps=max_num_steps, max_state=max_state)
            x[start:stop] = traj[..., :nx] if x_grid is None else traj[..., :nx] + x_grid
        z[start:stop] = traj[..., nx:]
        ok[start:stop] = ok_k
        if progress is not None:
            progress(stop, B)
    wall = time.perf_counter() - t0
    # RODAS4 stops a run at max_state in the integrated coordinates; the plant's own states are checked here.
    bad = ~(np.abs(x).max(axis=(1, 2)) <= max_state)
    if z.shape[2]:
        bad |= ~(np.abs(z).max(axis=(1, 2)) <= max_state)
    ok &= ~bad
    x[~ok], z[~ok] = np.nan, np.nan
    if u is not None:
        u[~ok] = np.nan
    return BatchResult(t, x, z, np.array(P), ok, wall, u, "rodas")
