"""``dynagen derive``: run derivation scripts and write what they declare, incrementally and checkably.

A derivation script is a Python file with a function ``build()`` that
returns one system (a :class:`dynagen.authoring.System` or a
:class:`~dynagen.codegen.spec.SystemSpec`) or a sequence of them. For each
script, :func:`derive_scripts`

1. reads the script's manifest in the output folder (see
   :mod:`dynagen.codegen.manifest`); when its outputs exist and its inputs
   still hash to what they carry, the script is *up to date* and is not even
   imported (a no-op run needs neither sympy nor the script);
2. otherwise imports the script afresh (every local module it imports is
   re-imported too, so the set of inputs it records does not depend on what
   an earlier script in the same run imported), calls ``build()``, and
   records as inputs the script and every module from the script's folder
   that it imported;
3. hashes the inputs, the toolkit files and the sympy version, renders every
   system with that hash stamped in each header, writes only files whose
   bytes change, removes outputs an earlier run wrote that the script no
   longer produces, and writes the manifest last.

The same function serves ``make derive`` (the course's scripts into
``generated/``) and a user's scripts into a folder of their own.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import DynagenError
from .files import exec_file, read_stamp, write_if_changed
from .manifest import (MANIFEST_SUFFIX, Manifest, compute_hash, package_parent, read_manifest, stale_reason,
                       sympy_version, toolkit_files)

__all__ = ["DeriveError", "ScriptResult", "find_scripts", "derive_scripts", "emit_specs"]


class DeriveError(DynagenError, RuntimeError):
    """A derivation script that cannot be run or whose result cannot be written; the message says why."""


@dataclass
class ScriptResult:
    """What one script did.

    Attributes
    ----------
    script : Path
    status : {"up to date", "derived", "stale"}
        ``"stale"`` only with ``check=True`` (nothing is derived then).
    reason : str
        Why it was derived or is stale (empty when up to date).
    written : list of str
        Files whose bytes changed.
    removed : list of str
        Outputs of an earlier run that the script no longer produces.
    seconds : float
    """

    script: Path
    status: str
    reason: str = ""
    written: list = field(default_factory=list)
    removed: list = field(default_factory=list)
    seconds: float = 0.0


def _defines_build(path: Path) -> bool:
    import ast

    try:
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    except SyntaxError:
        return True  # let the import report the error with its line
    return any(isinstance(node, ast.FunctionDef) and node.name == "build" for node in tree.body)


def find_scripts(paths, suffixes=()) -> list:
    """Expand folders into the derivation scripts they hold (``*.py`` with a top-level ``def build``), sorted.

    A file given by name is always a script (and must define ``build()``), or a description with one of
    ``suffixes`` (``".urdf"``) that a loader turns into a system.

    Raises
    ------
    DeriveError
        For a path that does not exist or is neither a ``.py`` file nor a folder.
    """
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            out += [f for f in sorted(p.glob("*.py")) if _defines_build(f)]
        elif p.is_file() and (p.suffix == ".py" or p.suffix in suffixes):
            out.append(p)
        else:
            also = "".join(f", a {x} file" for x in suffixes)
            raise DeriveError(f"{p}: not a derivation script (a .py file with build()){also} or a folder of "
                              "scripts")
    return out


def _common_root(script: Path, outdir: Path) -> Path:
    return Path(os.path.commonpath([script.parent, outdir]))


def _excluded_dirs() -> list:
    # Modules from here are libraries, not the derivation's own inputs.
    import sysconfig

    dirs = {package_parent() / "dynagen", Path(sys.prefix).resolve(), Path(sys.base_prefix).resolve()}
    for key in ("purelib", "platlib", "stdlib"):
        try:
            dirs.add(Path(sysconfig.get_paths()[key]).resolve())
        except KeyError:
            pass
    return sorted(dirs)


def _is_under(path: Path, folder: Path) -> bool:
    try:
        path.relative_to(folder)
        return True
    except ValueError:
        return False


def _local_modules(folder: Path) -> dict:
    """Modules in ``sys.modules`` loaded from files under ``folder``, other than libraries (dynagen, site dirs)."""
    # A library folder that contains the script's folder (a script kept inside a venv) does not exclude it.
    excluded = [d for d in _excluded_dirs() if not (folder == d or _is_under(folder, d))]
    out = {}
    for name, mod in list(sys.modules.items()):
        file = getattr(mod, "__file__", None)
        if not file:
            continue
        path = Path(file).resolve()
        if _is_under(path, folder) and not any(_is_under(path, d) for d in excluded):
            out[name] = path
    return out


def _run_script(script: Path, loaders=None) -> list:
    """Import ``script`` afresh under its own name and call its ``build()``, with its folder first on ``sys.path``.

    The folder stays on the path while ``build()`` runs: a script may import its parts lazily.
    """
    if script.suffix != ".py":
        # A description (a URDF) read by the loader the caller gave for its suffix: codegen knows no authoring API.
        loader = (loaders or {}).get(script.suffix)
        if loader is None:
            raise DeriveError(f"{script}: no loader for {script.suffix} files (derivation scripts are .py)")
        try:
            return _as_specs(loader(script), script)
        except DynagenError as exc:
            raise DeriveError(f"{script}: {exc}") from exc
    folder = script.parent
    for name in _local_modules(folder):
        del sys.modules[name]
    name = script.stem
    if name in sys.modules:
        raise DeriveError(f"{script}: its name {name!r} is already the module {sys.modules[name]!r}; rename the script")
    sys.path.insert(0, str(folder))
    try:
        module = exec_file(name, script)
        if not callable(getattr(module, "build", None)):
            raise DeriveError(f"{script} defines no build(): a derivation script returns its system(s) from build()")
        try:
            return _as_specs(module.build(), script)
        except DynagenError as exc:
            # An authoring error or a robot description refused: the message names what is wrong.
            raise DeriveError(f"{script}: {exc}") from exc
    finally:
        sys.path.remove(str(folder))


def _as_specs(result, script: Path) -> list:
    from .spec import SystemSpec

    items = list(result) if isinstance(result, (list, tuple)) else [result]
    specs = []
    for item in items:
        spec = item.spec() if hasattr(item, "spec") and callable(item.spec) else item
        if not isinstance(spec, SystemSpec):
            raise DeriveError(f"{script}: build() must return a dynagen.authoring.System or a SystemSpec (or a "
                              f"list of them), got {type(item).__name__}")
        specs.append(spec)
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise DeriveError(f"{script}: build() returns two systems named {sorted(n for n in names if names.count(n) > 1)}")
    return specs


def emit_specs(specs, script: Path, outdir: Path, *, root: Path | None = None, inputs=None,
               regenerate: str | None = None) -> ScriptResult:
    """Render ``specs`` into ``outdir`` as the outputs of ``script``, stamped with the hash of its inputs.

    Parameters
    ----------
    specs : sequence of SystemSpec
    script : Path
        The derivation script (recorded in the manifest and the headers).
    outdir : Path
    root : Path, optional
        Folder the inputs are named relative to; default the common folder of the script and ``outdir``.
    inputs : sequence of Path, optional
        The derivation's own files; default the script and the modules of its folder now in ``sys.modules``.
    regenerate : str, optional
        Command named in the do-not-edit headers; default ``dynagen derive <script>``.
    """
    from .render import render_system

    t0 = time.perf_counter()
    script, outdir = Path(script).resolve(), Path(outdir).resolve()
    root = _common_root(script, outdir) if root is None else Path(root).resolve()
    files = set(_local_modules(script.parent).values()) if inputs is None else {Path(p).resolve() for p in inputs}
    files.add(script)
    for spec in specs:
        files |= {Path(f).resolve() for f in getattr(spec, "inputs", ())}
    outside = [p for p in files if not _is_under(p, root)]
    if outside:
        raise DeriveError(f"inputs {sorted(map(str, outside))} are not under the root folder {root}")
    rel = sorted(p.relative_to(root).as_posix() for p in files)
    script_rel = script.relative_to(root).as_posix()
    toolkit = toolkit_files()
    version = sympy_version()
    h = compute_hash(root, rel, toolkit, version)
    regenerate = regenerate or f"dynagen derive {script_rel}"
    outdir.mkdir(parents=True, exist_ok=True)
    manifest_path = outdir / f"{script.stem}{MANIFEST_SUFFIX}"
    old = read_manifest(manifest_path) if manifest_path.exists() else None
    written, outputs = [], []
    for spec in specs:
        spec.source = script_rel
        for fname, changed in render_system(spec, h, outdir, regenerate=regenerate).items():
            if fname in outputs:
                raise DeriveError(f"{script}: two systems write {fname}")
            outputs.append(fname)
            if changed:
                written.append(fname)
    removed = []
    if old is not None:
        for name in sorted(set(old.outputs) - set(outputs)):
            st = read_stamp(outdir / name)
            if st is not None and st.get("source") == old.script:
                (outdir / name).unlink()
                removed.append(name)
    man = Manifest(manifest_path, script_rel, root, tuple(rel), tuple(toolkit), tuple(outputs), version, h)
    if write_if_changed(manifest_path, man.to_json()):
        written.append(manifest_path.name)
    return ScriptResult(script, "derived", "", written, removed, time.perf_counter() - t0)


def _check_collision(manifest_path: Path, script: Path, root: Path) -> None:
    if manifest_path.exists():
        old = read_manifest(manifest_path)
        rel = script.relative_to(root).as_posix() if _is_under(script, root) else str(script)
        if old.script != rel:
            raise DeriveError(f"{manifest_path} belongs to {old.script}, not {rel}: two scripts with the same name "
                              f"write into {manifest_path.parent}; rename one")


def derive_scripts(paths, outdir, *, force: bool = False, check: bool = False, root=None, regenerate=None,
                   stream=None, loaders=None) -> list:
    """Derive every stale script of ``paths`` (files or folders of scripts) into ``outdir``.

    Parameters
    ----------
    paths : sequence of str or Path
        Scripts, or folders whose scripts (``*.py`` with ``def build``) are all derived.
    outdir : str or Path
    force : bool
        Derive even what is up to date.
    check : bool
        Only report what is stale (nothing is derived or written).
    root : Path, optional
        Folder inputs are named relative to (default: per script, its folder's and ``outdir``'s common folder).
    regenerate : str, optional
        The command the headers name (default ``dynagen derive <script>``).
    stream : file, optional
        Where progress lines go (default stdout).
    loaders : dict of str to callable, optional
        File suffix (``".urdf"``) to a function ``path -> system`` for descriptions given by name
        (:data:`dynagen.authoring.LOADERS`, which ``dynagen derive`` passes).

    Returns
    -------
    list of ScriptResult
    """
    stream = stream or sys.stdout
    outdir = Path(outdir).resolve()
    results = []
    for script in find_scripts(paths, tuple(loaders or ())):
        script = script.resolve()
        sroot = _common_root(script, outdir) if root is None else Path(root).resolve()
        manifest_path = outdir / f"{script.stem}{MANIFEST_SUFFIX}"
        _check_collision(manifest_path, script, sroot)
        reason = "no manifest yet" if not manifest_path.exists() else stale_reason(read_manifest(manifest_path))
        label = script.stem
        if reason is None and not force:
            print(f"[{label}] up to date ({read_manifest(manifest_path).input_hash[:12]})", file=stream)
            results.append(ScriptResult(script, "up to date"))
            continue
        reason = reason or "forced"
        if check:
            print(f"[{label}] STALE: {reason} -- run {regenerate or 'dynagen derive ' + str(script)}", file=stream)
            results.append(ScriptResult(script, "stale", reason))
            continue
        print(f"[{label}] deriving ({reason}) ...", file=stream, flush=True)
        t0 = time.perf_counter()
        specs = _run_script(script, loaders)
        res = emit_specs(specs, script, outdir, root=sroot, regenerate=regenerate)
        res.reason, res.seconds = reason, time.perf_counter() - t0
        done = ", ".join(res.written) if res.written else "no file changed"
        gone = f"; removed {', '.join(res.removed)}" if res.removed else ""
        print(f"[{label}] done in {res.seconds:.1f} s; {done}{gone}", file=stream, flush=True)
        results.append(res)
    return results

