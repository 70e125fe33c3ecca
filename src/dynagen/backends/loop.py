"""The closed loop every backend integrates, and the checks of what comes back.

A backend's runner (:mod:`dynagen.backends.registry`) composes the plant and the controller here: the loop's
CasADi graph in plant or error coordinates (:func:`loop_expressions`, :func:`closed_loop_dae`), its initial
state (:func:`initial_state`), what a run reports on its grid besides the integrated state
(:func:`grid_outputs`), and the refusal of a trajectory that is non-finite or passes ``max_state``
(:func:`check_states`, :func:`finish_run`). What is built is kept on the controller (:func:`cached`), whose
settings are fixed once it is built, keyed on everything else it depends on.

A plant is anything with the attributes of :class:`dynagen.simulate.Plant` (``name``, ``nx``, ``f_casadi``,
``params``, ``state_names``); a controller a :class:`dynagen.control.Controller`.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import dataclass

import casadi
import numpy as np

from ..control import Controller
from .results import SimulationError, SimulationResult

__all__ = ["Options", "state_labels", "describe_state", "check_states", "loop_expressions", "reference_on_grid",
           "to_plant", "closed_loop_dae", "loop_dae", "initial_state", "build_key", "cached",
           "grid_outputs_function", "grid_outputs", "finish_run"]


@dataclass(frozen=True)
class Options:
    """What a call of :func:`dynagen.simulate.simulate` or :func:`~dynagen.simulate.simulate_batch` asks of a
    runner, validated by the call against the backend's entry.

    Attributes
    ----------
    rtol : float
        Relative tolerance.
    atol : float or ndarray, shape (nx + nz,)
        Absolute tolerance; per state only for an entry with ``state_atol``.
    max_state : float
        Any state entry beyond this magnitude counts as divergence; the runner stops there.
    max_num_steps : int
        Step limit (CVODES: per output interval).
    coordinates : {"plant", "error"}
        ``"error"``: integrate ``x - x_r(t)`` (an entry with ``error_coordinates``).
    method : str
        ``solve_ivp`` method (the scipy runner).
    threads : int
        Runs integrated at once (batches).
    chunk : int or None
        Runs per call (batches; None: all).
    progress : callable or None
        ``progress(done, total)`` after each chunk (batches).
    inputs : bool
        Also compute the controller's input along every run, where the runner can (batches).
    """

    rtol: float = 1e-8
    atol: object = 1e-10
    max_state: float = 1e6
    max_num_steps: int = 1_000_000
    coordinates: str = "plant"
    method: str = "LSODA"
    threads: int = 2
    chunk: int | None = None
    progress: object = None
    inputs: bool = True


def state_labels(plant, nz: int) -> list:
    """A label per integrated state: the plant's state names (or ``x[k]``), then ``z[k]`` for the controller's."""
    names = tuple(plant.state_names)
    return ([names[k] if k < len(names) else f"x[{k}]" for k in range(plant.nx)]
            + [f"z[{k}] (controller)" for k in range(nz)])


def describe_state(s, labels) -> str:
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


def check_states(t, x, max_state, labels=(), z=None):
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
                              f"{describe_state(state, labels)}")


def loop_expressions(plant, ctrl: Controller, coordinates: str):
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


def reference_on_grid(x_ref: casadi.Function, t):
    """``x_r`` at every time of ``t``, shape (N, nx); None in plant coordinates (``x_r`` structurally zero)."""
    if x_ref.sparsity_out(0).nnz() == 0:
        return None
    return np.asarray(x_ref.map(t.size)(t.reshape(1, -1))).T


def to_plant(ctrl_ref: casadi.Function, t, traj, nx):
    """Add the reference state back on the grid (a no-op in plant coordinates)."""
    xr = reference_on_grid(ctrl_ref, t)
    if xr is None:
        return traj
    traj = traj.copy()
    traj[:, :nx] += xr
    return traj


def closed_loop_dae(plant, ctrl: Controller, name: str = "closed_loop",
                    compiled: bool = False, coordinates: str = "plant",
                    max_state: float | None = None) -> casadi.Function:
    """The closed loop ``(x, z)' = (F(x, u, p), zdot)`` as a CasADi DAE function (integrator input names).

    The plant parameters are the DAE's parameter input ``p``, so one function serves a single run
    (``p`` = the plant's) and batches of parameter draws. With ``compiled`` it is generated to C with its
    Jacobian (``dynagen.backends.compiled``); without a C compiler the SX function comes back, with a warning.
    With ``coordinates="error"`` the state is ``(x - x_r(t), z)`` (see :func:`dynagen.simulate.simulate`).
    With ``max_state`` the derivative is NaN wherever an entry of the integrated state exceeds it in
    magnitude, so that an integrator stops there (CVODES at once with ``regularity_check``) instead of
    following a blow-up.
    """
    return loop_dae(plant, ctrl, name, compiled, coordinates, max_state)[0]


def loop_dae(plant, ctrl, name, compiled, coordinates, max_state=None):
    """:func:`closed_loop_dae` together with the reference ``x_r(t)`` its state is measured from."""
    tt, s, p, ode, x_ref, _ = loop_expressions(plant, ctrl, coordinates)
    if max_state is not None and np.isfinite(max_state):
        # Looked for on the output grid only, after the integration, divergence let CVODES follow a blow-up
        # for up to max_num_steps steps per output interval before it failed. A NaN derivative beyond the
        # limit ends the run at the first evaluation there; the comparison and the choice cost a few
        # operations per evaluation (not per output), and below the limit the derivative and its Jacobian
        # are those of the loop.
        # Row by row (row k is NaN when |s_k| passes the limit): a NaN in any row stops CVODES all the same,
        # and each row gains a dependency on its own state only, so the Jacobian keeps its sparsity (the
        # diagonal is in the Newton matrix I - gamma J anyway); a test of the whole state in every row would
        # make it dense, and every step of a compiled loop dearer.
        ode = casadi.vertcat(*[casadi.if_else(casadi.fabs(s[k]) > float(max_state), np.nan, ode[k])
                               for k in range(ode.numel())])
    empty = casadi.SX(0, 1)
    dae = casadi.Function(name, [tt, s, empty, p, empty], [ode, empty, empty, empty],
                          casadi.dyn_in(), casadi.dyn_out())
    if compiled:
        from .compiled import compile_functions

        dae = compile_functions([dae], f"{plant.name}_{ctrl.name}_{name}")[name]
    return dae, x_ref


def initial_state(plant, ctrl, x0, t, x_ref):
    """The integrator's initial state ``s0`` in the chosen coordinates, for one ``x0`` (nx,) or a batch (B, nx)."""
    z0 = np.asarray(ctrl.initial_state(), dtype=float)
    s0 = np.concatenate([x0, np.broadcast_to(z0, np.shape(x0)[:-1] + z0.shape)], axis=-1)
    if x_ref.sparsity_out(0).nnz():
        # x_r(t0) is a property of the fixed law and the start time: kept on the controller, so that a run
        # does not pay a call through CasADi's virtual machine for it.
        t0 = float(t[0])
        s0[..., :plant.nx] -= cached(ctrl, "x_ref_at", (x_ref, t0), lambda: np.asarray(x_ref(t0)).ravel(), size=8)
    return s0


def build_key() -> tuple:
    """What a compiled artefact kept on a controller depends on besides the loop itself: the compiler asked
    for and the cache folder, both read from the environment (``$CC``; ``$DYNAGEN_CACHE``, ``$XDG_CACHE_HOME``,
    ``$HOME``, see :func:`dynagen.backends.compiled.cache_dir`), so that a changed one builds or loads anew
    instead of reusing a library built otherwise."""
    env = os.environ
    return env.get("CC"), env.get("DYNAGEN_CACHE"), env.get("XDG_CACHE_HOME"), env.get("HOME")


def cached(ctrl, what: str, key, build, size: int | None = None):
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


def grid_outputs_function(plant, ctrl, coordinates) -> casadi.Function:
    """``(t, s, p) -> (x, u)``: the plant state (the reference added back in error coordinates) and the
    controller's input at one grid point of an integrated trajectory ``s = (x or x - x_r, z)``."""
    tt, s, p, _, _, (x, u) = loop_expressions(plant, ctrl, coordinates)
    return casadi.Function("grid_outputs", [tt, s, p], casadi.cse([casadi.densify(x), casadi.densify(u)]),
                           ["t", "s", "p"], ["x", "u"])


def grid_outputs(plant, ctrl, coordinates, compiled: bool):
    """A callable ``(t (N,), traj (N, nx + nz), p) -> (x (N, nx), u (N, nu))`` over a whole grid, built once per
    loop: a compiled, threaded C loop (:func:`dynagen.backends.compiled.compile_batch`) for the compiled
    backends, ``map`` on CasADi's virtual machine (one mapped function per grid size) otherwise."""
    key = (plant.f_casadi, plant.params.size, coordinates, compiled) + (build_key() if compiled else ())

    def build():
        fn = grid_outputs_function(plant, ctrl, coordinates)
        if compiled:
            from .compiled import compile_batch

            # One thread: an OpenMP loop over one grid waits at its end for a second thread whose core may be
            # busy with another process, and then costs more than the second thread saves.
            batch = compile_batch(fn, f"{plant.name}_{ctrl.name}_{coordinates}_grid_outputs", threads=1)
            return lambda t, traj, p: batch(t.reshape(-1, 1), traj, p)

        def vm(t, traj, p):
            mapped = cached(ctrl, "grid_outputs_map", (key, t.size), lambda: fn.map(t.size), size=4)
            x, u = mapped(t.reshape(1, -1), traj.T, p)
            return np.asarray(x).T, np.asarray(u).T

        return vm

    return cached(ctrl, "grid_outputs", key, build)


def finish_run(plant, ctrl, t, x, z, u, backend: str, wall: float, info: dict, max_state: float):
    """The :class:`~dynagen.backends.results.SimulationResult` of a run on the grid ``t``, once its plant states
    ``x`` (N, nx) and controller states ``z`` (N, nz) have passed :func:`check_states`."""
    check_states(t, x, max_state, state_labels(plant, ctrl.nz), z)
    return SimulationResult(t, x, u, z, backend, wall, info)
