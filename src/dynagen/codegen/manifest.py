"""What a derivation read, and whether its generated files are still fresh (standard library only).

``dynagen derive SCRIPT --out DIR`` writes, beside the generated files, one
manifest per script, ``DIR/<script>.dynagen.json``: the script, the local
modules it imported, the toolkit files and the sympy version that went into
the derivation, the hash over all of them (the *input hash*, also stamped in
the header of every output) and the files it wrote. Paths are relative (the
inputs to a root folder, the root to ``DIR``), so the manifest is the same on
every machine and in every checkout.

Three things read it, none of which imports sympy:

* a no-op ``dynagen derive`` (:func:`stale_reason`): the outputs exist, carry
  the manifest's hash, and the inputs still hash to it, so nothing is
  derived;
* the tests and ``--check``;
* the runtime (:func:`check_module_fresh`): a generated module loaded where
  its derivation's sources are visible (an editable install, or a user's
  folder next to the script) is refused when the sources changed since, with
  the command that regenerates it. Where the sources are not there (an
  installed wheel), there is nothing to compare and the module is used as
  shipped.

The toolkit files are hashed by their path inside the ``dynagen`` package
(``dynagen/symbolic/lie.py``), wherever it is installed.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..errors import DynagenError
from .files import read_stamp

__all__ = [
    "MANIFEST_SUFFIX",
    "TOOLKIT_PATTERNS",
    "StaleGeneratedCodeError",
    "Manifest",
    "toolkit_files",
    "compute_hash",
    "package_parent",
    "sympy_version",
    "read_manifest",
    "find_manifests",
    "stale_reason",
    "check_module_fresh",
]

MANIFEST_SUFFIX = ".dynagen.json"
FORMAT = 1

#: The files of the dynagen package that can change what a derivation generates (relative to the package's parent).
TOOLKIT_PATTERNS = (
    "dynagen/authoring/*.py",
    "dynagen/kinematic_tree.py",
    "dynagen/symbolic/*.py",
    "dynagen/codegen/*.py",
    "dynagen/codegen/templates/*.jinja",
)


class StaleGeneratedCodeError(DynagenError, RuntimeError):
    """Generated code whose derivation's inputs changed since it was written; the message says what to run."""


def package_parent() -> Path:
    """The folder that holds the ``dynagen`` package (``src/`` here, ``site-packages`` when installed)."""
    return Path(__file__).resolve().parent.parent.parent


def toolkit_files() -> list:
    """Package-relative posix paths of the toolkit files, sorted."""
    base = package_parent()
    found = set()
    for pat in TOOLKIT_PATTERNS:
        for p in base.glob(pat):
            if p.is_file():
                found.add(p.relative_to(base).as_posix())
    return sorted(found)


def sympy_version() -> str:
    """The installed sympy's version, ``"none"`` without sympy (the runtime still compares hashes)."""
    # The dist-info folder's name carries the version: a no-op `dynagen derive` stays clear of importing
    # importlib.metadata (a quarter of its run time). The first match on sys.path is what `import sympy` finds.
    import sys

    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for name in names:
            if name.startswith("sympy-") and name.endswith(".dist-info"):
                return name[len("sympy-"):-len(".dist-info")]
    from importlib import metadata

    try:
        return metadata.version("sympy")
    except metadata.PackageNotFoundError:
        return "none"


def compute_hash(root: Path, inputs, toolkit, sympy_version: str) -> str:
    """SHA-256 (32 hex digits) over the sympy version, the toolkit files and the inputs (names and bytes).

    Parameters
    ----------
    root : Path
        Folder the ``inputs`` are relative to.
    inputs : sequence of str
        Posix paths of the derivation's own files, relative to ``root``.
    toolkit : sequence of str
        Package-relative paths of the toolkit files.
    sympy_version : str

    Raises
    ------
    FileNotFoundError
        If an input or toolkit file is missing.
    """
    h = hashlib.sha256()
    h.update(f"sympy=={sympy_version}\n".encode())
    base = package_parent()
    for kind, folder, names in (("toolkit", base, sorted(toolkit)), ("input", Path(root), sorted(inputs))):
        for name in names:
            data = (folder / name).read_bytes().replace(b"\r\n", b"\n")
            h.update(f"{kind}:{name}".encode() + b"\0" + data + b"\0")
    return h.hexdigest()[:32]


@dataclass(frozen=True)
class Manifest:
    """One script's record of a derivation (see the module docstring).

    Attributes
    ----------
    path : Path
        The manifest file.
    script : str
        The script, relative to ``root``.
    root : Path
        Absolute folder the inputs are relative to (stored relative to the manifest's folder).
    inputs, toolkit, outputs : tuple of str
    sympy : str
    input_hash : str
    """

    path: Path
    script: str
    root: Path
    inputs: tuple
    toolkit: tuple
    outputs: tuple
    sympy: str
    input_hash: str

    @property
    def folder(self) -> Path:
        return self.path.parent

    def sources_visible(self) -> bool:
        """Whether the derivation's script is on disk (an editable install or a user's own folder)."""
        return (self.root / self.script).is_file()

    def current_hash(self, sympy: str | None = None) -> str:
        """The hash the recorded inputs have now, with the installed sympy (or ``sympy``).

        Raises FileNotFoundError if an input is gone.
        """
        return compute_hash(self.root, self.inputs, self.toolkit, sympy_version() if sympy is None else sympy)

    def regenerate_command(self) -> str:
        """The command a user runs to bring these outputs up to date."""
        script = self.root / self.script
        if self.folder.name == "generated" and (self.root / "Makefile").is_file():
            return "make derive"
        return f"dynagen derive {os.path.relpath(script)} --out {os.path.relpath(self.folder)}"

    def to_json(self) -> str:
        rel_root = os.path.relpath(self.root, self.folder)
        data = {"format": FORMAT, "script": self.script, "root": PurePosixPath(*Path(rel_root).parts).as_posix(),
                "inputs": sorted(self.inputs), "toolkit": sorted(self.toolkit), "outputs": list(self.outputs),
                "sympy": self.sympy, "input_hash": self.input_hash}
        return json.dumps(data, indent=1, sort_keys=True) + "\n"


def read_manifest(path: Path) -> Manifest:
    """Read a manifest file.

    Raises
    ------
    ValueError
        If it is not a dynagen manifest of a known format.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not a dynagen manifest: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path} is not a dynagen manifest of format {FORMAT}")
    root = (path.parent / data["root"]).resolve()
    return Manifest(path, data["script"], root, tuple(data["inputs"]), tuple(data["toolkit"]),
                    tuple(data["outputs"]), data["sympy"], data["input_hash"])


def find_manifests(folder: Path) -> list:
    """Every manifest in ``folder``, sorted by file name."""
    return [read_manifest(p) for p in sorted(Path(folder).glob(f"*{MANIFEST_SUFFIX}"))]


def stale_reason(manifest: Manifest, *, same_sympy: bool = False) -> str | None:
    """Why the outputs of ``manifest`` are not up to date, or ``None`` when they are.

    Checks that every output exists and carries the manifest's hash, that the toolkit is the same set of
    files, and that the recorded inputs still hash to it with the installed sympy. With ``same_sympy`` the
    sympy version recorded in the manifest is used instead: the question is then only whether the sources
    changed (what the runtime asks, which may run without sympy).
    """
    for name in manifest.outputs:
        st = read_stamp(manifest.folder / name)
        if st is None:
            return f"{name} is missing or has no dynagen header"
        if st.get("input-hash") != manifest.input_hash:
            return f"{name} carries input hash {st.get('input-hash')} but the manifest says {manifest.input_hash}"
    if tuple(toolkit_files()) != tuple(sorted(manifest.toolkit)):
        return "the toolkit's files changed (added or removed)"
    try:
        now = manifest.current_hash(manifest.sympy if same_sympy else None)
    except FileNotFoundError as exc:
        return f"an input is gone: {exc.filename}"
    if now != manifest.input_hash:
        return f"its inputs changed (input hash {now} != {manifest.input_hash})"
    return None


# Keyed on every file the verdict depends on: the module, the manifest and each input, by size and mtime.
_FRESH: dict = {}


def _stat_key(paths) -> tuple:
    out = []
    for p in paths:
        try:
            st = os.stat(p)
            out.append((str(p), st.st_size, st.st_mtime_ns))
        except OSError:
            out.append((str(p), None, None))
    return tuple(out)


def check_module_fresh(module) -> None:
    """Refuse a generated module whose derivation's sources are visible and changed since it was generated.

    Raises
    ------
    StaleGeneratedCodeError
        Naming the module, why it is stale and the command that regenerates it.
    """
    file = getattr(module, "__file__", None)
    if not file:
        return
    file = Path(file)
    manifests = [m for m in _manifests_in(file.parent) if file.name in m.outputs]
    if not manifests:
        return
    (man,) = manifests
    base = package_parent()
    key = _stat_key([file, man.path] + [man.root / i for i in man.inputs] + [base / t for t in man.toolkit])
    if _FRESH.get(file) == key:
        return
    if man.sources_visible():
        module_hash = getattr(module, "INPUT_HASH", None)
        reason = None
        if module_hash != man.input_hash:
            reason = f"it carries input hash {module_hash}, its manifest {man.input_hash}"
        else:
            reason = stale_reason(man, same_sympy=True)
        if reason is not None:
            raise StaleGeneratedCodeError(
                f"{file} is stale: {reason}. It was derived by {man.script}; run `{man.regenerate_command()}`")
    _FRESH[file] = key


# Parsed manifests, keyed on each manifest file's size and mtime.
_MANIFESTS: dict = {}


def _manifests_in(folder: Path) -> list:
    try:
        paths = sorted(Path(folder).glob(f"*{MANIFEST_SUFFIX}"))
    except OSError:
        return []
    out = []
    for p in paths:
        key = _stat_key([p])
        hit = _MANIFESTS.get(p)
        if hit is None or hit[0] != key:
            hit = (key, read_manifest(p))
            _MANIFESTS[p] = hit
        out.append(hit[1])
    return out
