"""A compiled whole-horizon stiff integrator: RODAS4 in C around CasADi-generated code.

:func:`compile_rodas` takes an ODE ``x' = f(t, x, p)`` as a ``casadi.Function``,
generates C for ``f`` and for its exact Jacobian ``[df/dx, df/dt]`` with
CasADi's code generator, appends dynagen's RODAS4 driver (``csrc/rodas4.c``:
Hairer and Wanner's L-stable, stiffly accurate Rosenbrock method of order 4
with an embedded order-3 error estimate) and builds one shared library with
the machine's C compiler. The library is cached like every compiled artefact
(:mod:`dynagen.backends.compiled`): its name carries the hash of the C source, the
compiler and the machine, and it is refused when stale or foreign.

One :meth:`RodasIntegrator.integrate` call runs the whole horizon in C and
returns the states on the requested grid (RODAS4's continuous extension of
order 3 between steps). The step control bounds the error at the step ends,
not that of the continuous extension: where stiff accuracy lets the steps grow
far beyond the output spacing (a stiff component slaved to a slow forcing),
bound them with ``hmax``. The call releases
the GIL, so :meth:`RodasIntegrator.integrate_batch` runs runs on all cores.

Why a dedicated integrator: through CasADi's CVODES interface a step of the
Delta's adaptive loop costs many times its compiled right-hand side (the
figures are in BENCHMARKS.md); here a step is five plain C calls of ``f``, one
of the Jacobian (which returns ``f`` too) and a 9 x 9 LU
(:meth:`RodasIntegrator.step_costs` times each part in C). The library is built
for the CPU at hand (:data:`dynagen.backends.compiled.NATIVE_FLAGS`: its vector
units and fused multiply-adds make the Jacobian cheaper), and may carry an output
function, what a run reports at each grid point besides its state
(:meth:`RodasIntegrator.outputs`), evaluated over the grid in the same C call
as the integration by a helper thread (:meth:`RodasIntegrator.integrate_outputs`).
"""

from __future__ import annotations

import ctypes
import os
import tempfile
import threading
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from importlib import resources
from pathlib import Path

import casadi
import numpy as np

from . import compiled
from ..errors import DynagenError
from .loop import (build_key, cached, describe_state, finish_run, grid_outputs_function, initial_state,
                   loop_expressions, reference_on_grid, state_labels, to_plant)
from .results import BatchResult, SimulationError

__all__ = ["RodasError", "RodasIntegrator", "compile_rodas", "rodas_source", "rodas_integrator", "run", "run_batch"]

#: Return codes of ``dg_integrate`` (csrc/rodas4.c) and what they mean.
_CODES = {
    -1: "out of memory",
    -2: "the step limit (max_steps) was reached",
    -3: "the step size fell below 1e-14 t (the right-hand side is non-finite or the problem is too stiff there)",
    -4: "a state exceeded max_state",
    -5: "bad arguments (the grid must increase and hold at least 2 times)",
}
_STATS = ("nsteps", "nreject", "nfevals", "njacs", "nlu")
#: dg_integrate_outputs' code for an output function that failed after a successful integration.
_OUTPUT_FAILED = -6


class RodasError(DynagenError, RuntimeError):
    """The compiled integrator failed.

    Attributes
    ----------
    time : float
        Where it stopped [s].
    code : int
        The driver's return code (``_CODES``).
    state_time : float or None
        The last output time at or before ``time`` [s].
    state : ndarray, shape (nx,), or None
        The state there (the driver writes the grid up to where it stopped).
    """

    def __init__(self, message, time, code, state_time=None, state=None):
        super().__init__(message)
        self.time, self.code, self.state_time, self.state = time, code, state_time, state


def rodas_source() -> str:
    """The C driver appended to the generated functions (``dynagen/backends/csrc/rodas4.c``)."""
    return resources.files("dynagen.backends").joinpath("csrc/rodas4.c").read_text()


def _c_source(ode: casadi.Function, outputs: casadi.Function | None = None) -> str:
    """Generated ``dg_rhs``/``dg_jac`` for ``ode`` (and ``dg_out`` for ``outputs``) followed by the RODAS4
    driver, as one translation unit."""
    t, x, p = (casadi.SX.sym(ode.name_in(i), ode.sparsity_in(i)) for i in range(3))
    f = casadi.densify(ode(t, x, p))
    jac = casadi.densify(casadi.jacobian(f, casadi.vertcat(x, t)))
    rhs_fn = casadi.Function("dg_rhs", [t, x, p], [f])
    jac_fn = casadi.Function("dg_jac", [t, x, p], [f, casadi.cse(jac)])
    cg = casadi.CodeGenerator("dg_ode.c", {"with_header": False, "casadi_real": "double", "verbose": False})
    cg.add(rhs_fn)
    cg.add(jac_fn)
    defines = f"#define DG_NX {x.numel()}\n"
    if outputs is not None:
        outs = outputs(t, x, p)
        outs = [outs] if outputs.n_out() == 1 else list(outs)
        y = casadi.densify(casadi.vertcat(*[casadi.vec(o) for o in outs]))
        cg.add(casadi.Function("dg_out", [t, x, p], [casadi.cse(y)]))
        defines += f"#define DG_NY {y.numel()}\n"
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + os.sep)
        generated = (Path(tmp) / "dg_ode.c").read_text()
    return f"{generated}\n{defines}{rodas_source()}"


class RodasIntegrator:
    """A loaded RODAS4 library for one ODE ``x' = f(t, x, p)``.

    Attributes
    ----------
    nx, np_ : int
        State and parameter sizes.
    path : pathlib.Path
        The shared library.
    """

    def __init__(self, so_path: Path, nx: int, np_: int, ny: int = 0, openmp: bool = False):
        self.path, self.nx, self.np_, self.ny = Path(so_path), int(nx), int(np_), int(ny)
        self.openmp = bool(openmp)
        self._lib = ctypes.CDLL(str(self.path))
        fn = self._lib.dg_integrate
        dp = ctypes.POINTER(ctypes.c_double)
        fn.argtypes = [dp, dp, dp, ctypes.c_int, ctypes.c_double, dp, ctypes.c_double,
                       ctypes.c_double, ctypes.c_long, ctypes.c_int, ctypes.c_double, dp,
                       ctypes.POINTER(ctypes.c_long), dp]
        fn.restype = ctypes.c_int
        self._fn = fn
        costs = self._lib.dg_step_costs
        costs.argtypes = [ctypes.c_double, dp, dp, ctypes.c_int, dp]
        costs.restype = ctypes.c_int
        self._costs = costs
        if self.ny:
            out = self._lib.dg_outputs
            out.argtypes = [dp, ctypes.c_int, dp, dp, dp, ctypes.c_int]
            out.restype = ctypes.c_int
            self._out = out
            both = self._lib.dg_integrate_outputs
            both.argtypes = fn.argtypes + [dp, ctypes.c_int, dp]
            both.restype = ctypes.c_int
            self._fn_out = both

    def outputs(self, t, x, p, *, threads: int = 1) -> np.ndarray:
        """The library's output function at every grid point, in one C call (after an :meth:`integrate`).

        Parameters
        ----------
        t : array_like, shape (N,)
        x : array_like, shape (N, nx)
            The integrated states on the grid.
        p : array_like, shape (np_,)
        threads : int
            OpenMP threads for the loop over the grid (1 without OpenMP); each point's numbers are the
            same whatever the thread count.

        Returns
        -------
        ndarray, shape (N, ny)

        Raises
        ------
        AttributeError
            If the library was built without an output function.
        """
        if not self.ny:
            raise AttributeError(f"{self.path.name} was built without an output function (compile_rodas(outputs=...))")
        t = np.ascontiguousarray(t, dtype=float).reshape(-1)
        x = np.ascontiguousarray(x, dtype=float)
        p = np.ascontiguousarray(p, dtype=float).reshape(-1)
        if x.shape != (t.size, self.nx) or p.size != self.np_:
            raise ValueError(f"outputs takes t (N,), x (N, {self.nx}) and p ({self.np_},), got {t.shape}, {x.shape}, "
                             f"{p.shape}")
        y = np.empty((t.size, self.ny))
        dp = ctypes.POINTER(ctypes.c_double)
        if self._out(t.ctypes.data_as(dp), t.size, x.ctypes.data_as(dp), p.ctypes.data_as(dp), y.ctypes.data_as(dp),
                     int(threads) if self.openmp else 1):
            raise RuntimeError(f"{self.path.name}: the output function failed (out of memory, or it reported an error)")
        return y

    def step_costs(self, t, x, p, reps: int = 2000) -> dict:
        """What one step is made of, timed in C: ns per ``f``, per Jacobian (with ``f``), per LU, per solve.

        Parameters
        ----------
        t : float
        x : array_like, shape (nx,)
        p : array_like, shape (np_,)
        reps : int
            Calls per timed block (the median of 5 blocks is reported).

        Returns
        -------
        dict
            ``f_ns``, ``jacobian_ns``, ``lu_ns``, ``solve_ns``.
        """
        x, p, _ = self._args(x, p, [0.0, 1.0])
        ns = (ctypes.c_double * 4)()
        dp = ctypes.POINTER(ctypes.c_double)
        if self._costs(float(t), x.ctypes.data_as(dp), p.ctypes.data_as(dp), int(reps), ns):
            raise RuntimeError(f"{self.path.name}: timing the step's parts failed (a singular W or no memory)")
        return dict(zip(("f_ns", "jacobian_ns", "lu_ns", "solve_ns"), (float(v) for v in ns)))

    def _call(self, x0, p, t, rtol, atol, h0, hmax, max_steps, adaptive, max_state, with_outputs=0):
        out = np.empty((t.size, self.nx))
        stats = (ctypes.c_long * 5)()
        t_fail = ctypes.c_double(0.0)
        dp = ctypes.POINTER(ctypes.c_double)
        args = (x0.ctypes.data_as(dp), p.ctypes.data_as(dp), t.ctypes.data_as(dp), t.size, rtol, atol.ctypes.data_as(dp),
                h0, hmax, max_steps, int(adaptive), max_state, out.ctypes.data_as(dp), stats, ctypes.byref(t_fail))
        y, seconds = None, None
        if with_outputs:
            y = np.empty((t.size, self.ny))
            secs = ctypes.c_double(0.0)
            code = self._fn_out(*args, y.ctypes.data_as(dp), int(with_outputs), ctypes.byref(secs))
            seconds = float(secs.value)
        else:
            code = self._fn(*args)
        return code, out, dict(zip(_STATS, (int(s) for s in stats))), float(t_fail.value), y, seconds

    def _args(self, x0, p, t):
        x0 = np.ascontiguousarray(x0, dtype=float).reshape(-1)
        p = np.ascontiguousarray(p, dtype=float).reshape(-1)
        t = np.ascontiguousarray(t, dtype=float).reshape(-1)
        if x0.size != self.nx:
            raise ValueError(f"x0 must have {self.nx} entries, got {x0.size}")
        if p.size != self.np_:
            raise ValueError(f"p must have {self.np_} entries, got {p.size}")
        if t.size < 2 or not np.all(np.diff(t) > 0):
            raise ValueError(f"t must be an increasing grid of at least 2 times, got shape {t.shape}")
        if not (np.isfinite(x0).all() and np.isfinite(p).all()):
            raise ValueError(f"x0 and p must be finite, got x0 = {x0}, p = {p}")
        return x0, p, t

    def integrate(self, x0, p, t, *, rtol=1e-6, atol=1e-9, h0=0.0, hmax=0.0, max_steps=1_000_000,
                  adaptive=True, max_state=1e6):
        """Integrate from ``t[0]`` over the grid ``t`` in one C call.

        Parameters
        ----------
        x0 : array_like, shape (nx,)
        p : array_like, shape (np_,)
        t : array_like, shape (N,)
            Increasing output times.
        rtol : float
            Relative tolerance of the weighted RMS norm of the embedded error estimate.
        atol : float or array_like, shape (nx,)
            Absolute tolerance, one for all states or one per state (in the states' units).
        h0 : float
            First step [s] (``<= 0``: 1e-6 of the span); with ``adaptive=False`` the fixed step.
        hmax : float
            Largest step [s] (``<= 0``: unbounded).
        max_steps : int
            Limit on accepted plus rejected steps.
        adaptive : bool
            False: fixed steps ``h0`` (for convergence-order checks).
        max_state : float
            A state entry beyond this magnitude stops the run with an error.

        Returns
        -------
        x : ndarray, shape (N, nx)
        stats : dict
            ``nsteps``, ``nreject``, ``nfevals``, ``njacs``, ``nlu``.

        Raises
        ------
        RodasError
            Naming the time at which it stopped and why.
        """
        out, _, stats = self._integrate(x0, p, t, rtol, atol, h0, hmax, max_steps, adaptive, max_state, 0)
        return out, stats

    def integrate_outputs(self, x0, p, t, *, threads: int = 2, rtol=1e-6, atol=1e-9, h0=0.0, hmax=0.0,
                          max_steps=1_000_000, adaptive=True, max_state=1e6):
        """:meth:`integrate` and :meth:`outputs` in one C call, the outputs computed alongside the integration.

        With ``threads=2`` a helper thread (POSIX threads; not on Windows) evaluates the output function at
        the grid rows the integrator has written while it goes on; when the integration ends the calling
        thread takes every row the helper has not claimed. Rows are claimed one at a time and the caller
        waits only for the row the helper is computing, never for a helper that sleeps or has no core, so a
        busy machine costs at most the serial time; every row is the same C code as in :meth:`outputs` (the
        same numbers).

        Parameters
        ----------
        x0, p, t, rtol, atol, h0, hmax, max_steps, adaptive, max_state
            As in :meth:`integrate`.
        threads : int
            1 or 2.

        Returns
        -------
        x : ndarray, shape (N, nx)
        y : ndarray, shape (N, ny)
        stats : dict
            As :meth:`integrate`'s, and ``integration_s``: the integration's own time, timed in C by the
            integrating thread (the outputs it computed after the integration ended are not in it).

        Raises
        ------
        RodasError
            As :meth:`integrate`.
        """
        if not self.ny:
            raise AttributeError(f"{self.path.name} was built without an output function (compile_rodas(outputs=...))")
        if threads not in (1, 2):
            raise ValueError(f"threads must be 1 or 2, got {threads!r}")
        return self._integrate(x0, p, t, rtol, atol, h0, hmax, max_steps, adaptive, max_state, threads)

    def _integrate(self, x0, p, t, rtol, atol, h0, hmax, max_steps, adaptive, max_state, with_outputs):
        x0, p, t = self._args(x0, p, t)
        if not adaptive and not h0 > 0:
            raise ValueError(f"a fixed-step run needs h0 > 0, got {h0}")
        atol = np.asarray(atol, dtype=float)
        if atol.ndim and atol.size != self.nx:
            raise ValueError(f"a per-state atol needs {self.nx} entries (the integrated state's order), got "
                             f"{atol.size}")
        atol = np.ascontiguousarray(np.broadcast_to(atol.reshape(-1) if atol.ndim else atol, (self.nx,)))
        if not (np.all(atol > 0) and rtol >= 0):
            raise ValueError(f"need atol > 0 (per state) and rtol >= 0, got atol = {atol}, rtol = {rtol}")
        code, out, stats, t_fail, y, seconds = self._call(x0, p, t, float(rtol), atol, float(h0), float(hmax),
                                                          int(max_steps), adaptive, float(max_state), with_outputs)
        if code == _OUTPUT_FAILED:
            raise RuntimeError(f"{self.path.name}: the output function failed (out of memory, or it reported an error)")
        if code != 0:
            # The driver has written the grid up to t_fail, except when it stopped before starting.
            k = max(0, int(np.searchsorted(t, t_fail, side="right")) - 1)
            state = None if code in (-1, -5) else out[k].copy()
            raise RodasError(f"RODAS4 stopped at t = {t_fail:.9g} s: {_CODES.get(code, f'code {code}')} "
                             f"(after {stats['nsteps']} steps, {stats['nreject']} rejected)", t_fail, code,
                             float(t[k]), state)
        if seconds is not None:
            stats["integration_s"] = seconds
        return out, y, stats

    def integrate_batch(self, x0, p, t, *, threads: int | None = None, outputs: bool = False, **kwargs):
        """Integrate many runs, ``threads`` at a time (the C call releases the GIL).

        Parameters
        ----------
        x0 : array_like, shape (B, nx)
        p : array_like, shape (B, np_)
        t : array_like, shape (N,)
        threads : int, optional
            Worker threads (default: the machine's cores).
        outputs : bool
            Also evaluate the library's output function along each run (:meth:`outputs`, one thread per run:
            the runs are what is spread over the cores).
        **kwargs
            As in :meth:`integrate`.

        Returns
        -------
        x : ndarray, shape (B, N, nx)
            NaN for the runs that failed.
        y : ndarray, shape (B, N, ny)
            Only with ``outputs``: the outputs along each run (NaN for the runs that failed).
        ok : ndarray of bool, shape (B,)
        stats : list of dict
            One per run (``error`` holds the message of a failed run).
        """
        if outputs and not self.ny:
            raise AttributeError(f"{self.path.name} was built without an output function (compile_rodas(outputs=...))")
        x0 = np.atleast_2d(np.asarray(x0, dtype=float))
        p = np.atleast_2d(np.asarray(p, dtype=float))
        B = max(x0.shape[0], p.shape[0])
        if x0.shape[0] not in (1, B) or p.shape[0] not in (1, B):
            raise ValueError(f"{x0.shape[0]} initial states and {p.shape[0]} parameter vectors do not broadcast")
        x0 = np.broadcast_to(x0, (B, self.nx))
        p = np.broadcast_to(p, (B, self.np_))
        t = np.ascontiguousarray(t, dtype=float)
        out = np.full((B, t.size, self.nx), np.nan)
        y = np.full((B, t.size, self.ny), np.nan) if outputs else None
        ok = np.zeros(B, dtype=bool)
        stats = [None] * B

        def run(k):
            try:
                if outputs:
                    xk, y[k], stats[k] = self.integrate_outputs(x0[k], p[k], t, threads=1, **kwargs)
                else:
                    xk, stats[k] = self.integrate(x0[k], p[k], t, **kwargs)
                out[k] = xk
                ok[k] = True
            except RodasError as exc:
                stats[k] = {"error": str(exc)}

        workers = threads or compiled.default_threads()
        if workers == 1 or B == 1:
            for k in range(B):
                run(k)
        else:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                list(pool.map(run, range(B)))
        return (out, y, ok, stats) if outputs else (out, ok, stats)


_LOCK = threading.Lock()


def compile_rodas(ode: casadi.Function, name: str, *, outputs: casadi.Function | None = None,
                  directory: Path | None = None, cc: str | None = None):
    """Build (or load from the cache) the RODAS4 library for ``ode``.

    Parameters
    ----------
    ode : casadi.Function
        ``(t, x, p) -> xdot`` with dense column inputs and output; SX or MX (it is expanded to SX).
    name : str
        Library base name.
    outputs : casadi.Function, optional
        ``(t, x, p) -> (y_1, ...)``, what a run reports at each grid point besides the integrated state (the
        plant state in plant coordinates, the controller's input): compiled into the same library with a
        loop over the grid, :meth:`RodasIntegrator.outputs`. Threaded with OpenMP when the compiler has it.
    directory : Path, optional
        Cache folder (default :func:`dynagen.backends.compiled.cache_dir`).
    cc : str, optional
        C compiler (default :func:`dynagen.backends.compiled.find_compiler`).

    Returns
    -------
    RodasIntegrator or None
        None, with a :class:`dynagen.backends.compiled.CompilerMissingWarning`, when there is no C compiler.

    Raises
    ------
    dynagen.backends.compiled.StaleLibraryError, dynagen.backends.compiled.ForeignLibraryError
        When a cached library does not match (checked before it is loaded).
    dynagen.backends.compiled.CompilerError
        When the compiler asked for (``cc`` or ``$CC``) does not exist or the compilation fails.
    """
    if ode.n_in() != 3 or ode.n_out() != 1:
        raise ValueError(f"ode must map (t, x, p) to xdot, {ode.name()} has {ode.n_in()} inputs, "
                         f"{ode.n_out()} outputs")
    if ode.is_a("MXFunction"):
        ode = ode.expand()
    cc = compiled.resolve_compiler(cc)
    if cc is None:
        warnings.warn(f"no C compiler found (none of cc, gcc, clang on the PATH, and $CC unset): {name} cannot use "
                      "RODAS4",
                      compiled.CompilerMissingWarning, stacklevel=2)
        return None
    if outputs is not None:
        if outputs.n_in() != 3 or any(outputs.size_in(i) != ode.size_in(i) for i in range(3)):
            raise ValueError(f"outputs must take the ode's (t, x, p) of sizes {[ode.size_in(i) for i in range(3)]}, "
                             f"{outputs.name()} takes {[outputs.size_in(i) for i in range(outputs.n_in())]}")
        if outputs.is_a("MXFunction"):
            outputs = outputs.expand()
    # OpenMP only serves the loop over the grid of dg_outputs; the integration itself is serial.
    omp = (compiled.openmp_flags(cc) or ()) if outputs is not None else ()
    names = ["dg_integrate", "dg_step_costs"] + (["dg_outputs", "dg_integrate_outputs"] if outputs is not None else [])
    # -pthread: dg_integrate_outputs' helper thread (POSIX threads; on Windows the outputs follow the integration).
    threads = () if os.name == "nt" else ("-pthread",)
    flags = compiled.CFLAGS + compiled.native_flags(cc) + tuple(omp) + threads
    with _LOCK:
        so, key = compiled.build_library_for(lambda: _c_source(ode, outputs),
                                             [ode.serialize(), "" if outputs is None else outputs.serialize()],
                                             f"{name}_rodas", names, flags, cc, directory, False)
    compiled.check_library(so, key, names)
    ny = 0 if outputs is None else sum(outputs.numel_out(i) for i in range(outputs.n_out()))
    return RodasIntegrator(so, ode.size1_in(1), ode.size1_in(2), ny, openmp=bool(omp))


# --------------------------------------------------------------------------- the simulator's runner
# The ``rodas`` entry of dynagen.backends.registry: the closed loop (dynagen.backends.loop) compiled with the
# driver above, one C call per run.


def rodas_integrator(plant, ctrl, coordinates: str = "plant"):
    """The closed loop's compiled RODAS4 integrator (:class:`RodasIntegrator`) and ``x_r``.

    Built once per controller, plant dynamics function, coordinates, compiler and cache folder, and cached
    on disk by the C source's hash; ``(None, x_ref)`` without a C compiler. The controller's settings are
    fixed once it is built (:class:`dynagen.control.Controller`), so the loop is determined by the plant's
    CasADi dynamics function (the object itself is the key: a torque-input and an acceleration-input plant,
    or two user plants of one name, never share a library) and the coordinates. The library also holds the
    loop's grid outputs ``(t, s, p) -> (x, u)`` (:meth:`RodasIntegrator.outputs`):
    the plant state with the reference added back and the controller's input, so that a run's whole
    post-processing is one more C call over the grid.
    """

    def build():
        tt, s, p, ode, x_ref, _ = loop_expressions(plant, ctrl, coordinates)
        fn = casadi.Function("closed_loop", [tt, s, p], [ode])
        post = grid_outputs_function(plant, ctrl, coordinates)
        return compile_rodas(fn, f"{plant.name}_{ctrl.name}_{coordinates}", outputs=post), x_ref

    return cached(ctrl, "rodas", (plant.f_casadi, plant.params.size, coordinates) + build_key(), build)


def output_threads() -> int:
    """2 when a second core is idle at this moment (the helper thread of :meth:`RodasIntegrator.integrate_outputs`
    then computes the grid outputs while the integration runs), else 1 (after the integration, on this thread).

    A helper on a core that another process keeps busy costs more than it saves (it takes time from the
    integrator; BENCHMARKS.md has the headline run both ways), so the choice is made per call, from the
    number of tasks running now (``/proc/loadavg``, this one included) against the cores this process may
    use. The numbers are the same either way; only where they are computed changes.
    """
    cores = compiled.default_threads()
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


def run(backend, plant, x0, t, ctrl, options):
    """One run of the closed loop's RODAS4 library: the whole horizon, and the grid outputs, in one C call.

    Parameters
    ----------
    backend : dynagen.backends.registry.Backend
    plant : dynagen.simulate.Plant
    x0 : ndarray, shape (nx,)
    t : ndarray, shape (N,)
    ctrl : dynagen.control.Controller
    options : dynagen.backends.loop.Options
        ``atol`` may hold one entry per integrated state.

    Returns
    -------
    dynagen.backends.results.SimulationResult or None
        None where there is no C compiler (:func:`compile_rodas` has warned): the table's fallback runs.

    Raises
    ------
    dynagen.backends.results.SimulationError
        Where the integrator stopped (the state passed ``max_state``, the step limit, a step too small),
        naming the time and the state at the last output time before.
    """
    rtol, atol, max_state, max_num_steps, coordinates = (options.rtol, options.atol, options.max_state,
                                                          options.max_num_steps, options.coordinates)
    integ, x_ref = rodas_integrator(plant, ctrl, coordinates)
    if integ is None:
        return None
    s0 = initial_state(plant, ctrl, x0, t, x_ref)
    try:
        # The grid outputs (x with the reference added back, u) are computed alongside, on a second thread
        # where there is a second core; wall_time is the integration's own, timed in C.
        traj, y, info = integ.integrate_outputs(s0, plant.params, t, threads=output_threads(), rtol=rtol,
                                                atol=atol, max_steps=max_num_steps, max_state=max_state)
    except RodasError as exc:
        where = ""
        if exc.state is not None:
            state = to_plant(x_ref, np.array([exc.state_time]), exc.state.reshape(1, -1), plant.nx)[0]
            where = (f"; at the last output time before, t = {exc.state_time:.6g} s: "
                     f"{describe_state(state, state_labels(plant, ctrl.nz))}")
        raise SimulationError(f"{exc}{where}") from exc
    wall = info.pop("integration_s")
    nx = plant.nx
    return finish_run(plant, ctrl, t, y[:, :nx], traj[:, nx:], y[:, nx:], backend.name, wall, info, max_state)


def run_batch(backend, plant, x0, P, t, ctrl, options):
    """The runs of a batch on the closed loop's RODAS4 library, ``options.chunk`` at a time, each run one C
    call (and, with ``options.inputs``, its grid outputs another), spread over ``options.threads`` threads.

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
        None where there is no C compiler (:func:`compile_rodas` has warned): the table's fallback runs.
    """
    integ, x_ref = rodas_integrator(plant, ctrl, options.coordinates)
    if integ is None:
        return None
    rtol, atol, max_state, max_num_steps = options.rtol, options.atol, options.max_state, options.max_num_steps
    threads, progress, inputs = options.threads, options.progress, bool(options.inputs)
    B, nx = x0.shape
    chunk = options.chunk or B
    s0 = initial_state(plant, ctrl, x0, t, x_ref)
    ns, nu = nx + ctrl.nz, integ.ny - nx
    x = np.full((B, t.size, nx), np.nan)
    z = np.full((B, t.size, ns - nx), np.nan)
    u = np.full((B, t.size, nu), np.nan) if inputs else None
    ok = np.zeros(B, dtype=bool)
    t0 = time.perf_counter()
    # Without the inputs the plant state is the integrated error plus the reference, the same on every run.
    x_grid = None if inputs else reference_on_grid(x_ref, t)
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
    return BatchResult(t, x, z, np.array(P), ok, wall, u, backend.name)
