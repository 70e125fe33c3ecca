"""CVODES over the whole horizon: the ``casadi`` and ``compiled`` entries of :mod:`dynagen.backends.registry`.

The closed loop (:mod:`dynagen.backends.loop`) is integrated by one ``casadi.integrator`` call over the whole
grid (CVODES, BDF with an exact AD Jacobian): on CasADi's virtual machine, or generated to C with its
Jacobian and built with the machine's C compiler (:mod:`dynagen.backends.compiled`, cached by hash). A run
refuses non-finite or exploding states with a :class:`~dynagen.backends.results.SimulationError` naming the
time and the state: beyond ``max_state`` the right-hand side is NaN, which stops CVODES at once, and
:func:`locate_failure` then finds where. A batch maps the same integrator over the runs
(``casadi.Function.map`` on threads), in plant coordinates.
"""

from __future__ import annotations

import time

import casadi
import numpy as np

from .loop import (build_key, cached, closed_loop_dae, describe_state, finish_run, grid_outputs, initial_state,
                   loop_dae, state_labels, to_plant)
from .results import BatchResult, SimulationError

__all__ = ["run", "run_batch", "batch_integrator", "is_compiled", "locate_failure", "CVODES_FLAGS"]


def _cvodes(plant, ctrl, t, dae, rtol, atol, max_num_steps):
    """The whole-horizon CVODES integrator of ``dae`` on the grid ``t`` and its options, kept on the controller
    for the four most recent grids and settings."""
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": max_num_steps, "regularity_check": True}
    key = (dae, t.tobytes(), float(rtol), float(atol), int(max_num_steps))
    # regularity_check makes CVODES stop at the first NaN/Inf (and so at max_state) instead of shrinking its
    # step forever.
    F = cached(ctrl, "cvodes", key, lambda: casadi.integrator("closed_loop", "cvodes", dae, float(t[0]),
                                                               t[1:].tolist(), opts), size=4)
    return F, opts


def run(backend, plant, x0, t, ctrl, options):
    """One run on the whole-horizon CVODES integrator: on CasADi's virtual machine, or on the loop compiled to
    C for an entry with ``compiled`` (None, after :func:`~dynagen.backends.compiled.compile_functions` has
    warned, where there is no C compiler: the table's fallback runs instead).

    Parameters
    ----------
    backend : dynagen.backends.registry.Backend
    plant : dynagen.simulate.Plant
    x0 : ndarray, shape (nx,)
    t : ndarray, shape (N,)
    ctrl : dynagen.control.Controller
    options : dynagen.backends.loop.Options

    Returns
    -------
    dynagen.backends.results.SimulationResult or None

    Raises
    ------
    dynagen.backends.results.SimulationError
        Naming the time and the state where CVODES failed (:func:`locate_failure`).
    """
    compiled = backend.compiled
    rtol, atol, max_state, max_num_steps, coordinates = (options.rtol, options.atol, options.max_state,
                                                          options.max_num_steps, options.coordinates)
    key = (plant.f_casadi, plant.params.size, coordinates, compiled, float(max_state)) + (
        build_key() if compiled else ())
    dae, x_ref = cached(ctrl, "dae", key,
                        lambda: loop_dae(plant, ctrl, "closed_loop", compiled, coordinates, max_state))
    if compiled and not is_compiled(dae):
        return None
    F, opts = _cvodes(plant, ctrl, t, dae, rtol, atol, max_num_steps)
    s0 = initial_state(plant, ctrl, x0, t, x_ref)
    t0 = time.perf_counter()
    try:
        sf = np.asarray(F(x0=s0, p=plant.params)["xf"]).T
    except RuntimeError as exc:
        raise SimulationError(locate_failure(F, exc, s0, plant, ctrl, t, opts, dae, x_ref, max_state,
                                             coordinates)) from exc
    wall = time.perf_counter() - t0
    traj = np.vstack([s0, sf])
    stats = F.stats()
    info = {k: stats.get(k) for k in ("nsteps", "nfevals", "nlinsetups", "netfails")}
    # The post-processing runs where the loop does: compiled over the grid for the compiled loop, on the
    # virtual machine for the other (which asks for no compiler).
    x, u = grid_outputs(plant, ctrl, coordinates, compiled)(t, traj, plant.params)
    return finish_run(plant, ctrl, t, x, traj[:, plant.nx:], u, backend.name, wall, info, max_state)


def is_compiled(fn: casadi.Function) -> bool:
    """Whether ``fn`` is code compiled to C (an external function), not the SX function
    :func:`~dynagen.backends.compiled.compile_functions` hands back where there is no C compiler."""
    return fn.class_name() == "External"


#: What CVODES' return flags mean for a closed loop (the flag is the end of CasADi's message).
CVODES_FLAGS = {
    "CV_RHSFUNC_FAIL": "the right-hand side was non-finite there (the state passed max_state, or the model or the "
                       "law is undefined at that state)",
    "CV_TOO_MUCH_WORK": "max_num_steps steps were taken within one output interval (the loop is too stiff or "
                        "switches too fast there)",
    "CV_CONV_FAILURE": "the Newton iteration failed repeatedly with the smallest step",
    "CV_ERR_FAILURE": "the error test failed repeatedly with the smallest step",
    "CV_TOO_CLOSE": "the output times are too close together",
}


def locate_failure(F, exc, s0, plant, ctrl, t, opts, dae, x_ref, max_state, coordinates) -> str:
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
    flag = next((f for f in CVODES_FLAGS if f in str(exc)), None)
    why = CVODES_FLAGS[flag] if flag else f"CVODES failed ({str(exc).splitlines()[-1]})"
    labels = state_labels(plant, ctrl.nz)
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
        x = to_plant(x_ref, np.array([tk]), np.asarray(sk, dtype=float).reshape(1, -1), plant.nx)[0]
        return describe_state(x, labels)

    at_tc = f"at t = {tc:.6g} s: {describe(tc, sc)}"
    if flag != "CV_RHSFUNC_FAIL" or not t_end > tc:
        return f"{stopped}; {at_tc}"
    # The loop from (tc, sc) to tc + h in the scaled time tau = (t - tc) / h in [0, 1]: one integrator for
    # every end time h, whose final time is a stop time.
    raw, _ = loop_dae(plant, ctrl, "closed_loop_unguarded", False, coordinates)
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


def batch_integrator(plant, ctrl, t, *, rtol=1e-8, atol=1e-10, max_num_steps=1_000_000, compiled=False,
                     max_state: float | None = None) -> casadi.Function:
    """CVODES over the grid ``t`` as a function ``(x0, p) -> xf`` of the initial state and the plant parameters.

    With ``max_state`` a run whose state passes it stops there (see
    :func:`~dynagen.backends.loop.closed_loop_dae`).
    """
    dae = closed_loop_dae(plant, ctrl, "batch_loop", compiled, max_state=max_state)
    return _over_grid(dae, t, rtol, atol, max_num_steps)


def _over_grid(dae, t, rtol, atol, max_num_steps) -> casadi.Function:
    t = np.asarray(t, dtype=float)
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": max_num_steps, "regularity_check": False}
    return casadi.integrator("batch", "cvodes", dae, float(t[0]), t[1:].tolist(), opts)


def run_batch(backend, plant, x0, P, t, ctrl, options):
    """The runs of a batch, ``options.chunk`` at a time, each chunk one call of the integrator mapped over
    ``options.threads`` threads; in plant coordinates (the same trajectories as in error coordinates, which
    this entry does not take in a batch), and without the controller's input (``BatchResult.u`` is None).

    Parameters
    ----------
    backend : dynagen.backends.registry.Backend
    plant : dynagen.simulate.Plant
    x0 : ndarray, shape (B, nx)
    P : ndarray, shape (B, n_params)
        Validated parameters of each run.
    t : ndarray, shape (N,)
    ctrl : dynagen.control.Controller
    options : dynagen.backends.loop.Options

    Returns
    -------
    dynagen.backends.results.BatchResult or None
        None where the entry is ``compiled`` and there is no C compiler (it has warned).
    """
    dae = closed_loop_dae(plant, ctrl, "batch_loop", backend.compiled, max_state=options.max_state)
    if backend.compiled and not is_compiled(dae):
        return None
    B = x0.shape[0]
    chunk, threads, progress, max_state = options.chunk or B, options.threads, options.progress, options.max_state
    s0 = np.hstack([x0, np.tile(ctrl.initial_state(), (B, 1))])
    F = _over_grid(dae, t, options.rtol, options.atol, options.max_num_steps)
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
    return BatchResult(t, out[..., :plant.nx], out[..., plant.nx:], np.array(P), ok, wall, None, backend.name)
