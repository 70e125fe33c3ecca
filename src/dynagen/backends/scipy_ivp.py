"""``scipy.integrate.solve_ivp``: the ``scipy`` entry of :mod:`dynagen.backends.registry`.

The generated numpy right-hand side and a numeric controller callback ``u = controller(t, x)``: what one
would write by hand, and slow for stiff loops. The only backend that takes a plain callable as the
controller; a :class:`dynagen.control.Controller` is evaluated through its CasADi function. Divergence is
looked for in the right-hand side (beyond ``max_state``, or non-finite), and an exception raised while
it is evaluated becomes a :class:`~dynagen.backends.results.SimulationError` naming the time and the state.
"""

from __future__ import annotations

import time

import numpy as np

from ..control import Controller
from .loop import check_states, describe_state, state_labels
from .results import SimulationError, SimulationResult

__all__ = ["run"]


def run(backend, plant, x0, t, ctrl, options):
    """One run of ``solve_ivp`` (``options.method``) on the generated numpy right-hand side.

    Parameters
    ----------
    backend : dynagen.backends.registry.Backend
    plant : dynagen.simulate.Plant
    x0 : ndarray, shape (nx,)
    t : ndarray, shape (N,)
    ctrl : dynagen.control.Controller or callable
        A controller (evaluated through its CasADi function, with its internal state), or ``u = ctrl(t, x)``.
    options : dynagen.backends.loop.Options

    Returns
    -------
    dynagen.backends.results.SimulationResult

    Raises
    ------
    dynagen.backends.results.SimulationError
        Where the state passes ``max_state`` or turns non-finite, where the right-hand side raises or turns
        non-finite, and where ``solve_ivp`` fails, naming the time and the state.
    """
    from scipy.integrate import solve_ivp

    rtol, atol, max_state, method = options.rtol, options.atol, options.max_state, options.method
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
    labels = state_labels(plant, z0.size)

    def rhs(tk, s):
        if not np.isfinite(s).all() or np.abs(s).max() > max_state:
            raise SimulationError(f"state diverged at t = {tk:.6g} s (limit {max_state:g}): "
                                  f"{describe_state(s, labels)}")
        xk, zk = s[:nx], s[nx:]
        try:
            u, zdot = law(tk, xk, zk)
            ds = np.concatenate([plant.f_numpy(xk, u, params), zdot])
        except Exception as exc:
            # The generated numpy code evaluates one point with the math module, which raises where the model
            # is undefined (ZeroDivisionError, "math domain error"): at a state the loop should not reach.
            raise SimulationError(f"the right-hand side failed at t = {tk:.6g} s ({type(exc).__name__}: {exc}): "
                                  f"{describe_state(s, labels)}") from exc
        if not np.isfinite(ds).all():
            raise SimulationError(f"the right-hand side became non-finite at t = {tk:.6g} s (the model or the law is "
                                  f"undefined at this state): {describe_state(s, labels)}")
        return ds

    s0 = np.concatenate([x0, z0])
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (t[0], t[-1]), s0, t_eval=t, method=method, rtol=rtol, atol=atol)
    wall = time.perf_counter() - t0
    if sol.status != 0:
        raise SimulationError(f"solve_ivp ({method}) failed at t = {sol.t[-1]:.6g} s: {sol.message}")
    traj = sol.y.T
    check_states(t, traj, max_state, labels)
    uu = np.array([law(tk, sk[:nx], sk[nx:])[0] for tk, sk in zip(t, traj)])
    return SimulationResult(t, traj[:, :nx], uu, traj[:, nx:], backend.name, wall,
                            {"nfev": sol.nfev, "njev": sol.njev, "nlu": sol.nlu})
