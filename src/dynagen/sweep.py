"""Monte Carlo sweeps: many closed-loop runs of one experiment under parameter and initial-state draws.

A :class:`SweepSpec` says how to build the nominal loop, how to draw
``(x0, true plant parameters)`` samples, and the per-run metric (the
course declares its sweeps beside its experiments, in
:mod:`dynagen.course.registry`; this engine knows nothing of them).
:func:`run_sweep` draws every sample up front from the seed, cuts them into
fixed chunks and runs each chunk as one batch
(:func:`dynagen.simulate.simulate_batch`): by default on the compiled RODAS4
integrator (:data:`DEFAULT_OPTIONS`), every run one C call that releases the
GIL, the runs of a chunk spread over the cores, in error coordinates where the
law has a reference state. The executor is pluggable:

* ``"local"`` (default): the chunks in this process, on ``threads`` threads;
* ``"dask"``: the same chunks on Dask's distributed scheduler (a
  ``LocalCluster`` when no address is given, or a scheduler address for a
  real cluster), one task per chunk. Chunks, their order and the integrator
  options do not depend on the engine, and each run is the same C code
  whatever thread or worker runs it, so the results are identical to the
  local run for the same seed. A worker rebuilds the spec from its
  ``locator`` (module, function, arguments) and builds the loop's library
  itself (or loads it from its own cache, keyed by the hash of the C source,
  the compiler, the flags and the CPU), so nothing but numbers, the options
  and that triple is shipped: no library (it is built for the CPU it runs
  on) and no C source.
"""

from __future__ import annotations

import importlib
import os
import socket
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .backends.registry import backend as backend_entry
from .simulate import simulate_batch

__all__ = ["SweepSpec", "SweepResult", "run_sweep", "run_chunk", "spec_from_locator", "write_sweep_report",
           "DEFAULT_OPTIONS"]

#: How a sweep integrates unless its spec or the call says otherwise (see :func:`dynagen.simulate.simulate_batch`):
#: the compiled RODAS4 integrator at rtol 1e-6, atol 1e-8; ``coordinates`` is chosen per loop (``"error"``
#: where the law has a reference state, else ``"plant"``). On the ball and plate's sweep that puts the per-run
#: metric within 7e-7 (relative) of tight runs (rtol 1e-11), closer than the mapped CVODES runs at rtol 1e-8,
#: atol 1e-10 that the engine used before (2e-6). A spec states its own where its loop needs other ones: the
#: Delta's sweeps do (:mod:`dynagen.course.experiments.delta`), each checked against tight runs.
DEFAULT_OPTIONS = {"backend": "rodas", "rtol": 1e-6, "atol": 1e-8}


@dataclass(frozen=True)
class SweepSpec:
    """How to sweep one experiment.

    Attributes
    ----------
    name : str
        The experiment's name.
    build : callable
        ``build() -> (plant, controller, t)``: the nominal loop and its time grid.
    sample : callable
        ``sample(rng, n, plant) -> (x0 (n, nx), params (n, n_params))``: initial states and
        *true* plant parameters; the controller keeps its own nominal model.
    metric : callable
        ``metric(batch: BatchResult, plant, controller) -> (n,)`` per-run figure (e.g. RMS error).
    metric_name : str
        Name and unit of the metric.
    success : callable
        ``success(values) -> bool array``: which runs count as converged.
    description : str
    locator : (str, str, tuple), optional
        ``(module, function, args)`` such that ``module.function(*args)`` rebuilds this spec in another
        process (needed by the Dask engine).
    options : dict, optional
        Integrator options of :func:`dynagen.simulate.simulate_batch` (``backend``, ``rtol``, ``atol``,
        ``coordinates``, ``max_state``, ``max_num_steps``, ``inputs``: False when the metric needs no
        ``BatchResult.u``) over :data:`DEFAULT_OPTIONS`.
    """

    name: str
    build: Callable
    sample: Callable
    metric: Callable
    metric_name: str
    success: Callable
    description: str = ""
    locator: tuple | None = None
    options: dict | None = None


@dataclass
class SweepResult:
    name: str
    seed: int
    engine: str
    values: np.ndarray
    ok: np.ndarray
    converged: np.ndarray
    params: np.ndarray
    x0: np.ndarray
    wall_time: float
    chunk: int
    metric_name: str
    description: str = ""
    options: dict = field(default_factory=dict)

    def summary(self) -> dict:
        v = self.values[self.ok]
        q = np.percentile(v, [5, 50, 95]) if v.size else [np.nan] * 3
        return {"samples": int(self.values.size), "integrated": int(self.ok.sum()),
                "converged_share": float(self.converged.mean()), f"median_{self.metric_name}": float(q[1]),
                f"p05_{self.metric_name}": float(q[0]), f"p95_{self.metric_name}": float(q[2]),
                f"max_{self.metric_name}": float(v.max()) if v.size else float("nan"),
                "wall_time_s": self.wall_time, "engine": self.engine, "seed": self.seed}


def spec_from_locator(locator) -> SweepSpec:
    """Rebuild a spec from its ``(module, function, args)`` locator (in a worker process)."""
    module, function, args = locator
    spec = getattr(importlib.import_module(module), function)(*args)
    if not isinstance(spec, SweepSpec):
        raise TypeError(f"{module}.{function}{tuple(args)} returned {type(spec).__name__}, not a SweepSpec")
    return spec


_OPTION_NAMES = ("backend", "rtol", "atol", "coordinates", "max_state", "max_num_steps", "inputs")


def _options(spec: SweepSpec, loop, options) -> dict:
    """The integrator options of a sweep: :data:`DEFAULT_OPTIONS`, then the spec's, then the call's; with
    RODAS4 and no ``coordinates`` given, error coordinates where the law has a reference state."""
    opts = {**DEFAULT_OPTIONS, **(spec.options or {}), **(options or {})}
    unknown = sorted(set(opts) - set(_OPTION_NAMES))
    if unknown:
        raise ValueError(f"unknown sweep option(s) {unknown}; the options are {_OPTION_NAMES}")
    if "coordinates" not in opts:
        import casadi

        ctrl = loop[1]
        has_reference = (backend_entry(opts["backend"]).error_coordinates_in_batches
                         and ctrl.reference_state(casadi.SX.sym("t")) is not None)
        opts["coordinates"] = "error" if has_reference else "plant"
    if np.ndim(opts["atol"]):
        opts["atol"] = np.asarray(opts["atol"], dtype=float).tolist()
    return opts


def _evaluate(spec: SweepSpec, loop, x0, params, threads: int, options: dict):
    plant, ctrl, t = loop
    batch = simulate_batch(plant, x0, t, ctrl, params=params, threads=threads, **options)
    if batch.backend != options["backend"]:
        # simulate_batch falls back (with a warning) where there is no C compiler; in a sweep that would
        # mix integrators between chunks (or Dask workers) under one recorded set of options.
        raise RuntimeError(f"sweep {spec.name!r} asked for backend {options['backend']!r}, but {socket.gethostname()} "
                           f"(pid {os.getpid()}) ran {batch.backend!r}: no C compiler there? Install "
                           "one, or run the sweep with options={'backend': 'casadi'}")
    values = np.asarray(spec.metric(batch, plant, ctrl), dtype=float)
    return np.where(batch.ok, values, np.nan), batch.ok


def run_chunk(locator, x0, params, threads: int = 2, options: dict | None = None):
    """Run one chunk of the sweep ``locator`` names; module-level so Dask workers can import and call it.

    ``options`` are the integrator options :func:`run_sweep` resolved (default: the spec's own).
    """
    spec = spec_from_locator(locator)
    loop = spec.build()
    return _evaluate(spec, loop, x0, params, threads, _options(spec, loop, options))


def _bar(done, total, t0, stream=sys.stderr):
    width = 30
    k = int(width * done / total)
    stream.write(f"\r  [{'#' * k}{'.' * (width - k)}] {done}/{total} runs, {time.perf_counter() - t0:.1f} s")
    if done == total:
        stream.write("\n")
    stream.flush()


def run_sweep(spec: SweepSpec, samples: int, *, seed: int = 0, engine: str = "local", chunk: int = 100,
              address: str | None = None, progress: bool = True, threads: int = 2,
              options: dict | None = None) -> SweepResult:
    """Run ``samples`` draws of a sweep.

    Parameters
    ----------
    spec : SweepSpec
    samples : int
        Number of runs (>= 1).
    engine : {"local", "dask"}
    chunk : int
        Runs per batch call (and per Dask task), >= 1.
    address : str, optional
        Dask scheduler address (``tcp://host:8786``); default a ``LocalCluster`` with two single-threaded
        worker processes, started and closed by this call.
    threads : int
        Runs integrated at once in this process (the local engine); a Dask task runs its chunk on one
        thread (the workers are the parallelism).
    options : dict, optional
        Integrator options over the spec's and :data:`DEFAULT_OPTIONS` (``backend``, ``rtol``, ``atol``,
        ``coordinates``, ``max_state``, ``max_num_steps``, ``inputs``); resolved once here, so every chunk, local or
        remote, runs with the same ones.
    """
    if not isinstance(spec, SweepSpec):
        raise TypeError(f"run_sweep takes a SweepSpec, got {spec!r}")
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    if engine not in ("local", "dask"):
        raise ValueError(f"engine must be 'local' or 'dask', got {engine!r}")
    if engine == "dask" and spec.locator is None:
        raise ValueError(f"sweep {spec.name!r} has no locator, so Dask workers cannot rebuild it; give the "
                         "SweepSpec a locator=(module, function, args)")
    name = spec.name
    loop = spec.build()
    opts = _options(spec, loop, options)
    x0, params = spec.sample(np.random.default_rng(seed), samples, loop[0])
    bounds = [(s, min(samples, s + chunk)) for s in range(0, samples, chunk)]
    values = np.empty(samples)
    ok = np.zeros(samples, dtype=bool)
    t0 = time.perf_counter()
    if engine == "local":
        for a, b in bounds:
            values[a:b], ok[a:b] = _evaluate(spec, loop, x0[a:b], params[a:b], threads, opts)
            if progress:
                _bar(b, samples, t0)
    elif engine == "dask":
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = None if address else LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                    dashboard_address=None)
        with Client(address or cluster) as client:
            futures = {client.submit(run_chunk, spec.locator, x0[a:b], params[a:b], 1, opts, pure=False): (a, b)
                       for a, b in bounds}
            completed = 0
            for fut in as_completed(futures):
                a, b = futures[fut]
                values[a:b], ok[a:b] = fut.result()
                completed += b - a
                if progress:
                    _bar(completed, samples, t0)
        if cluster is not None:
            cluster.close()
    wall = time.perf_counter() - t0
    conv = ok & np.asarray(spec.success(np.where(ok, values, np.inf)), dtype=bool)
    return SweepResult(name, seed, engine, values, ok, conv, params, x0, wall, chunk, spec.metric_name,
                       spec.description, opts)


def write_sweep_report(result: SweepResult, outdir) -> tuple:
    """Write ``<outdir>/sweeps/<name>.md`` (the sweep's description, a summary table) and a histogram PNG."""
    from pathlib import Path

    from . import plots

    out = Path(outdir) / "sweeps"
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plots.figure(1, 1)
    v = result.values[result.ok]
    ax[0, 0].hist(v, bins=min(50, max(5, v.size // 10)), color="#4477aa")
    ax[0, 0].set_xlabel(result.metric_name)
    ax[0, 0].set_ylabel("runs")
    ax[0, 0].set_title(f"{result.name}: {result.values.size} runs, seed {result.seed}")
    png = plots.save(fig, out / f"{result.name}.png")
    rows = "\n".join(f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |"
                      for k, v in result.summary().items())
    md = out / f"{result.name}.md"
    md.write_text(f"# Sweep: {result.name}\n\n{result.description}\n\n| figure | value |\n|---|---|\n{rows}\n\n"
                  f"![histogram]({png.name})\n")
    return md, png
