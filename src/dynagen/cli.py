"""``dynagen``: derive systems, list and run the course's experiments, and write the report.

Usage::

    dynagen derive SCRIPT_OR_FOLDER [...] --out DIR [--force] [--check]
    dynagen list
    dynagen show NAME                      (or: dynagen run NAME --help)
    dynagen run NAME [NAME ...] [--set KNOB=VALUE ...] [--backend B] [--duration T] [--out out]
    dynagen run --all [--out out] [--jobs J] [--errata generated]
    dynagen sweep NAME --samples N [--seed S] [--engine local|dask] [--address ADDR]
    dynagen report [--out out]
    dynagen errata [--generated DIR] [--check]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path


def _positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (argparse turns the ValueError into a usage error, exit code 2)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _load_urdf(path):
    # The authoring API (and sympy) only when a URDF is derived, not to check that it is up to date.
    from .authoring import urdf_system

    return urdf_system(path)


#: Descriptions `dynagen derive` takes besides scripts: file suffix -> loader.
DESCRIPTION_LOADERS = {".urdf": _load_urdf}


def _cmd_derive(args) -> int:
    # Only the manifest check runs for an up-to-date script: neither sympy nor the script is imported.
    from .codegen.emit import DeriveError, derive_scripts

    try:
        results = derive_scripts(args.paths, args.out, force=args.force, check=args.check,
                                 regenerate=args.regenerate, root=args.root, loaders=DESCRIPTION_LOADERS)
    except DeriveError as exc:
        print(f"dynagen derive: {exc}", file=sys.stderr)
        return 2
    if not results:
        print(f"dynagen derive: no derivation script (a .py file with build()) or URDF in {args.paths}",
              file=sys.stderr)
        return 2
    return 1 if args.check and any(r.status == "stale" for r in results) else 0


def _cmd_list(args) -> int:
    from .course.registry import registry

    for name, exp in registry().items():
        print(f"{name:32s} {exp.title}")
    return 0


def describe(exp) -> str:
    """What ``dynagen show NAME`` prints: the experiment, its reading, its knobs and its model's parameters."""
    from .course.registry import Knob

    lines = [f"{exp.name}: {exp.title}", "", exp.description or "(no description)", "",
             f"usage: dynagen run {exp.name} [--set NAME=VALUE ...] [--backend B] [--duration T] [--out out]", ""]
    if exp.knobs:
        lines.append("knobs (--set NAME=VALUE):")
        width = max(len(k.name) for k in exp.knobs)
        for k in exp.knobs:
            allowed = f"; one of {', '.join(k.choices)}" if k.choices else ""
            lines.append(f"  {k.name:{width}s}  default {Knob.format(k.default)} {k.unit}".rstrip()
                         + f"  {k.description}{allowed}")
    if exp.model is not None:
        model = exp.model()
        lines.append("model parameters (--set NAME=VALUE changes the robot: the plant and the controller's model):")
        width = max(len(n) for n in model.param_names)
        units = getattr(model, "param_units", None) or [""] * len(model.param_names)
        for n, v, u in zip(model.param_names, model.params, units):
            lines.append(f"  {n:{width}s}  default {float(v):g} {u}".rstrip())
    lines += ["", "A run with any setting changed writes to OUT/custom/<name>--<changes>/, never over the course's "
                  "results."]
    return "\n".join(lines)


def _cmd_show(args) -> int:
    from .course.registry import registry

    reg = registry()
    if args.name not in reg:
        print(f"dynagen show: unknown experiment {args.name!r}; known: {sorted(reg)}", file=sys.stderr)
        return 2
    print(describe(reg[args.name]))
    return 0


def _parse_sets(items) -> dict:
    """``["kp=800", "m_n=0.5"]`` -> ``{"kp": "800", "m_n": "0.5"}``, refusing malformed or repeated items."""
    out = {}
    for item in items or ():
        name, eq, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not eq or not name or not value:
            raise ValueError(f"--set takes NAME=VALUE, got {item!r}")
        if name in out:
            raise ValueError(f"--set {name} given twice ({out[name]!r} and {value!r})")
        out[name] = value
    return out


def _fmt_metric(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _cmd_run(args) -> int:
    from .course.registry import SettingsError, registry
    from .course.report import write_report

    reg = registry()
    names = list(reg) if args.all else args.names
    if not names:
        print("dynagen run: name an experiment (see `dynagen list`) or pass --all", file=sys.stderr)
        return 2
    unknown = [n for n in names if n not in reg]
    if unknown:
        print(f"dynagen run: unknown experiment(s) {unknown}; known: {sorted(reg)}", file=sys.stderr)
        return 2
    try:
        changes = _parse_sets(args.set)
    except ValueError as exc:
        print(f"dynagen run: {exc}", file=sys.stderr)
        return 2
    for key in ("backend", "duration"):
        value = getattr(args, key)
        if value is not None:
            if key in changes:
                print(f"dynagen run: {key} given both as --{key} and --set {key}=", file=sys.stderr)
                return 2
            changes[key] = value
    try:
        # Every name is checked before anything runs: a typo must not cost the runs before it.
        settings = {name: reg[name].settings(changes) for name in names}
    except SettingsError as exc:
        print(f"dynagen run: {exc}", file=sys.stderr)
        return 2
    if args.errata and (not args.all or changes):
        print("dynagen run: --errata records the course's findings: only with --all and no changed settings",
              file=sys.stderr)
        return 2
    args.jobs = args.jobs or default_jobs()
    out = Path(args.out)
    # A run at other settings goes where it cannot be taken for the course's results.
    folders = {name: out if settings[name].is_default else out / "custom" / f"{name}--{settings[name].slug()}"
               for name in names}
    for folder in folders.values():
        (folder / "results").mkdir(parents=True, exist_ok=True)
    results = {}
    durations = _read_durations(out)
    runs = _run_experiments(reg, names, changes, settings, folders, args.jobs, durations)
    for k, (name, result, log, took) in enumerate(runs, 1):
        durations[name] = round(took, 3)
        s, folder = settings[name], folders[name]
        print(f"[{k}/{len(names)}] {name}" + ("" if s.is_default else f" with {s.changed}") + " ...", flush=True)
        if log:
            print(log, end="" if log.endswith("\n") else "\n", flush=True)
        path = folder / "results" / f"{name}.json"
        result.to_json(path)
        results[name] = result
        print(f"[{k}/{len(names)}] {name} done in {took:.1f} s", flush=True)
        for key in result.headline:
            if key in result.metrics:
                floor = result.resolution.get(key)
                v = result.metrics[key]
                note = (f"  (below the integrator's resolution {floor:.0e})"
                        if floor is not None and isinstance(v, float) and abs(v) < floor else "")
                print(f"    {key} = {_fmt_metric(v)}{note}")
        print(f"    wrote {path}")
        for fig in result.figures:
            print(f"    wrote {folder / fig}")
        print(f"    report: {write_report(folder)}", flush=True)
    _write_durations(out, durations)
    if args.errata:
        from .course.errata import write_errata, write_experiment_findings

        gen = Path(args.errata)
        # Registry order, whatever order the runs finished in: the recorded findings do not depend on --jobs.
        write_experiment_findings([f for n in names for f in results[n].findings], gen)
        for p in write_errata(gen):
            print(f"errata: wrote {p}")
        print(f"errata: {gen / 'errata.md'}")
    return 0


def _run_batch(batch):
    """Run ``batch = [(name, changes, folder), ...]`` in this process, in order; each result with what it printed.

    Module-level so that a worker process can run it (``dynagen run --jobs``).
    """
    import contextlib
    import io

    from .course.registry import registry

    reg = registry()
    done = []
    for name, changes, folder in batch:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            # Settings are rebuilt here from the changes: they hold the model, which is not shipped.
            result, seconds = _run_one(reg[name], reg[name].settings(changes), folder)
        done.append((name, result, buf.getvalue(), seconds))
    return done


def _run_one(experiment, settings, folder):
    """``experiment`` run into ``folder`` at ``settings``: its result and the seconds it took."""
    t0 = time.perf_counter()
    result = experiment.run(Path(folder), settings)
    return result, time.perf_counter() - t0


_DURATIONS = ".durations.json"


def _read_durations(out: Path) -> dict:
    """Seconds each experiment took when it last ran into ``out`` (only used to order the runs)."""
    import json

    try:
        data = json.loads((out / _DURATIONS).read_text())
    except (OSError, ValueError):
        return {}
    return {k: float(v) for k, v in data.items() if isinstance(v, (int, float))} if isinstance(data, dict) else {}


def _write_durations(out: Path, durations: dict) -> None:
    import json

    (out / _DURATIONS).write_text(json.dumps(dict(sorted(durations.items())), indent=1) + "\n")


def _run_experiments(reg, names, changes, settings, folders, jobs: int, durations=None):
    """Yield ``(name, result, log, seconds)`` per experiment: in this process, printing as it runs, with
    ``jobs == 1`` (or one batch), at ``settings`` (each name's, built by the caller); else on ``jobs`` worker
    processes, which rebuild them from ``changes``, each result as its batch finishes.

    Experiments that share an in-process result (:attr:`dynagen.course.registry.Experiment.shares`) form one
    batch, so it is computed once; every other experiment is a batch of its own. On workers the batches
    start longest first, by the seconds they took last time (``durations``; a batch never timed counts as
    long), so that no long one starts last and runs alone. The order changes when a result arrives, never
    what it is.
    """
    batches, shared = [], {}
    for name in names:
        key = reg[name].shares
        if key and key in shared:
            shared[key].append((name, changes, str(folders[name])))
            continue
        batches.append([(name, changes, str(folders[name]))])
        if key:
            shared[key] = batches[-1]
    jobs = min(jobs, len(batches))
    if jobs <= 1:
        for batch in batches:
            for name, _, folder in batch:
                result, seconds = _run_one(reg[name], settings[name], folder)
                yield name, result, "", seconds
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # fork where there is one: a worker starts with the registry already imported, not importing it again. No
    # thread has been started yet in this process (the runs start theirs inside the workers).
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    durations = durations or {}
    order = sorted(batches, key=lambda b: (-sum(durations.get(name, math.inf) for name, _, _ in b), -len(b)))
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context(method)) as pool:
        futures = [pool.submit(_run_batch, batch) for batch in order]
        for fut in as_completed(futures):
            yield from fut.result()


def default_jobs() -> int:
    """How many worker processes ``dynagen run`` starts without ``--jobs``: the cores this process may use.

    Returns
    -------
    int
        The size of the CPU affinity set (where the platform has one, so a container's or ``taskset``'s
        limit counts), else the machine's core count; at least 1.
    """
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _cmd_errata(args) -> int:
    from .course.errata import errata_status, write_errata

    gen = Path(args.generated) if args.generated else None
    if args.check:
        why = errata_status(gen)
        if why:
            print(f"dynagen errata: stale: {why}; run `make derive`", file=sys.stderr)
            return 1
        return 0
    for p in write_errata(gen):
        print(f"errata: wrote {p}")
    return 0


def _cmd_sweep(args) -> int:
    from .course.registry import sweep_names, sweep_spec
    from .sweep import run_sweep, write_sweep_report

    known = sweep_names()
    if args.name not in known:
        print(f"dynagen sweep: no sweep for {args.name!r}; sweeps exist for {known}", file=sys.stderr)
        return 2
    res = run_sweep(sweep_spec(args.name), args.samples, seed=args.seed, engine=args.engine, chunk=args.chunk,
                    address=args.address)
    md, png = write_sweep_report(res, Path(args.out))
    for k, v in res.summary().items():
        print(f"  {k}: {v}")
    print(f"sweep report: {md}")
    return 0


def _cmd_report(args) -> int:
    from .course.report import write_report

    print(f"report: {write_report(Path(args.out))}")
    return 0


def main(argv=None) -> int:
    # The backends' table, not the course's registry: `dynagen derive` must not import the experiments' machinery.
    from .backends.registry import backend, backend_choices

    choices = backend_choices()
    ap = argparse.ArgumentParser(prog="dynagen", description="dynagen: derive systems, run experiments, report")
    sub = ap.add_subparsers(dest="cmd", required=True)
    der = sub.add_parser("derive", help="derive scripts (or folders of them) into generated modules and reports")
    der.add_argument("paths", nargs="+", help="derivation scripts (.py with build()) or folders of them")
    der.add_argument("--out", required=True, help="output folder")
    der.add_argument("--force", action="store_true", help="derive even what is up to date")
    der.add_argument("--check", action="store_true", help="only report stale scripts; exit 1 if any")
    der.add_argument("--regenerate", default=None,
                     help="the command the do-not-edit headers name (default: dynagen derive <script>)")
    der.add_argument("--root", default=None,
                     help="folder the inputs are named relative to (default: the script's and --out's common folder)")
    der.set_defaults(fn=_cmd_derive)
    sub.add_parser("list", help="list the experiments").set_defaults(fn=_cmd_list)
    show = sub.add_parser("show", help="describe an experiment: what it runs, its reading, its knobs")
    show.add_argument("name")
    show.set_defaults(fn=_cmd_show)
    run = sub.add_parser("run", help="run experiments (dynagen run NAME --help describes NAME)")
    run.add_argument("names", nargs="*")
    run.add_argument("--all", action="store_true", help="run every experiment, then write the report")
    run.add_argument("--set", action="append", metavar="NAME=VALUE",
                     help="change a knob or a model parameter (repeatable; see dynagen show NAME)")
    run.add_argument("--backend", default=None, choices=choices,
                     help="simulation backend (same as --set backend=B): " + "; ".join(
                         f"{name}: {backend(name).summary}" for name in choices))
    run.add_argument("--duration", default=None, help="simulated time [s] (same as --set duration=T)")
    run.add_argument("--out", default="out", help="output folder (default: out)")
    run.add_argument("--jobs", type=_positive_int, default=None,
                     help="experiments run at once in worker processes (default: the cores this process may use)")
    run.add_argument("--errata", default=None, metavar="DIR",
                     help="with --all at the course's settings: record the experiments' findings in DIR and "
                          "rewrite DIR/errata.md (make uses generated/)")
    run.set_defaults(fn=_cmd_run)
    sw = sub.add_parser("sweep", help="Monte Carlo sweep of an experiment under parameter/initial-state draws")
    sw.add_argument("name")
    sw.add_argument("--samples", type=_positive_int, default=100, help="number of runs (>= 1)")
    sw.add_argument("--seed", type=int, default=0)
    sw.add_argument("--engine", choices=("local", "dask"), default="local")
    sw.add_argument("--address", default=None, help="Dask scheduler address (default: a LocalCluster)")
    sw.add_argument("--chunk", type=_positive_int, default=100,
                    help="runs per mapped integrator call / Dask task (>= 1)")
    sw.add_argument("--out", default="out")
    sw.set_defaults(fn=_cmd_sweep)
    rep = sub.add_parser("report", help="write out/report.md from the results present")
    rep.add_argument("--out", default="out")
    rep.set_defaults(fn=_cmd_report)
    err = sub.add_parser("errata", help="assemble generated/errata.md from the derivations' and experiments' findings")
    err.add_argument("--generated", default=None, help="folder of the findings (default: the installed generated/)")
    err.add_argument("--check", action="store_true", help="only check that the errata are current; exit 1 if not")
    err.set_defaults(fn=_cmd_errata)
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) >= 2 and argv[0] == "run" and ("-h" in argv or "--help" in argv):
        # `dynagen run NAME --help` describes NAME, not the generic options.
        names = [a for a in argv[1:] if not a.startswith("-")]
        if len(names) == 1:
            return _cmd_show(argparse.Namespace(name=names[0]))
    args = ap.parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":
    sys.exit(main())
