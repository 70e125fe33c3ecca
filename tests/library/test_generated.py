"""generated/ is fresh, deterministic, light to import, checked at run time, and ships in the wheel."""

from __future__ import annotations

import difflib
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from dynagen.codegen.emit import find_scripts
from dynagen.codegen.manifest import MANIFEST_SUFFIX, find_manifests, read_manifest, stale_reason
from _repo import GENERATED, ROOT

PY = sys.executable
DYNAGEN = [PY, "-m", "dynagen.cli"]
#: What `make derive` derives (the Makefile's DERIVATIONS).
SCRIPTS = find_scripts([ROOT / "derivations", ROOT / "derivations" / "examples", ROOT / "derivations" / "arms"])


def _manifest(script: Path):
    path = GENERATED / f"{script.stem}{MANIFEST_SUFFIX}"
    assert path.exists(), f"generated/{path.name} is missing: run make derive"
    return read_manifest(path)


def test_every_course_script_is_found():
    names = {s.stem for s in SCRIPTS}
    assert {"ballplate", "ballplate_afl", "ballplate_structure", "delta"} <= names, names
    assert not {"delta_kinematics", "delta_dynamics"} & names, "parts without build() are not scripts"


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda s: s.stem)
def test_generated_files_are_fresh(script):
    man = _manifest(script)
    reason = stale_reason(man)
    assert reason is None, f"generated/ outputs of {man.script} are stale ({reason}): run make derive"
    assert man.script == script.relative_to(ROOT).as_posix()
    assert man.root == ROOT


#: The arms share one code path (URDF or DH -> recursive Newton-Euler); regenerating the smallest, the DH PUMA, proves
#: its determinism without deriving the two larger arms in every test run.
REGENERATED = [s for s in SCRIPTS if s.parent.name != "arms" or s.stem == "puma560"]


@pytest.mark.parametrize("script", REGENERATED, ids=lambda s: s.stem)
def test_regeneration_is_byte_identical(script, tmp_path):
    """Regenerate into a temporary folder (as SymForce's tests do) and diff every output."""
    env = dict(os.environ, PYTHONHASHSEED="0")
    subprocess.run(DYNAGEN + ["derive", str(script), "--force", "--out", str(tmp_path), "--root", str(ROOT),
                              "--regenerate", "make derive"], check=True, env=env, capture_output=True, text=True)
    for name in _manifest(script).outputs:
        new = (tmp_path / name).read_text().splitlines(keepends=True)
        old = (GENERATED / name).read_text().splitlines(keepends=True)
        if new != old:
            diff = "".join(list(difflib.unified_diff(old, new, f"generated/{name}", f"regenerated/{name}"))[:60])
            pytest.fail(f"generated/{name} differs from a fresh derivation: run make derive\n{diff}")


def test_noop_derive_touches_nothing():
    """On a fresh tree `make derive` imports no script and writes nothing (checked first: a stale tree fails)."""
    args = DYNAGEN + ["derive", str(ROOT / "derivations"), str(ROOT / "derivations" / "examples"),
                      str(ROOT / "derivations" / "arms"), "--out", str(GENERATED), "--regenerate", "make derive"]
    check = subprocess.run(args + ["--check"], capture_output=True, text=True)
    assert check.returncode == 0, f"generated/ is stale: run make derive\n{check.stdout}"
    before = {p.name: p.stat().st_mtime_ns for p in GENERATED.iterdir()}
    out = subprocess.run(args, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    after = {p.name: p.stat().st_mtime_ns for p in GENERATED.iterdir()}
    assert before == after, f"a no-op make derive rewrote files:\n{out.stdout}"
    assert out.stdout.count("up to date") == len(SCRIPTS), out.stdout


def test_noop_derive_imports_neither_sympy_nor_the_scripts():
    code = f"""
import sys
from dynagen.codegen.emit import derive_scripts
res = derive_scripts([{str(ROOT / 'derivations')!r}], {str(GENERATED)!r}, regenerate="make derive")
assert all(r.status == "up to date" for r in res), res
heavy = sorted(m for m in ("sympy", "jinja2", "ballplate", "delta") if m in sys.modules)
assert not heavy, heavy
"""
    subprocess.run([PY, "-c", code], check=True)


def test_check_mode_reports_stale(tmp_path):
    """--check exits 1 and says run make derive when an output is missing; it derives nothing."""
    out = subprocess.run(DYNAGEN + ["derive", str(ROOT / "derivations" / "ballplate.py"), "--check", "--out",
                                    str(tmp_path), "--regenerate", "make derive"], capture_output=True, text=True)
    assert out.returncode == 1
    assert "STALE" in out.stdout and "run make derive" in out.stdout
    assert list(tmp_path.iterdir()) == []


def test_a_changed_input_is_stale_and_refused_at_run_time(tmp_path):
    """Copy a derivation and its outputs, edit a constant in the copy: --check, the tests and the runtime refuse it."""
    src = tmp_path / "derivations"
    gen = tmp_path / "generated"
    src.mkdir()
    gen.mkdir()
    shutil.copy(ROOT / "derivations" / "ballplate.py", src)
    env = dict(os.environ, PYTHONHASHSEED="0")
    subprocess.run(DYNAGEN + ["derive", str(src / "ballplate.py"), "--out", str(gen)], check=True, env=env,
                   capture_output=True)
    load = (f"from dynagen.model import Model; m = Model('ballplate', path={str(gen)!r}); print(m.param('m'))")
    assert subprocess.run([PY, "-c", load], capture_output=True, text=True, check=True).stdout.strip() == "0.0109"
    text = (src / "ballplate.py").read_text().replace('("m", 0.0109, "kg"', '("m", 0.0209, "kg"')
    assert "0.0209" in text
    (src / "ballplate.py").write_text(text)
    (man,) = find_manifests(gen)
    assert "inputs changed" in stale_reason(man)
    out = subprocess.run([PY, "-c", load], capture_output=True, text=True)
    assert out.returncode != 0
    assert "StaleGeneratedCodeError" in out.stderr and "is stale" in out.stderr
    assert "dynagen derive" in out.stderr and "ballplate.py" in out.stderr


LIGHT = """
import sys
import importlib
for mod in {mods!r}:
    importlib.import_module(mod)
heavy = sorted(m for m in ("sympy", "jinja2") if m in sys.modules)
assert not heavy, f"importing the runtime pulled in {{heavy}}"
"""


def _runtime_modules() -> list:
    base = ROOT / "src"
    mods = []
    for p in sorted((base / "dynagen").rglob("*.py")):
        rel = p.relative_to(base).with_suffix("")
        parts = rel.parts
        # The derivation side: the symbolic toolkit, the code generator (but for its standard-library freshness
        # checks, which the runtime uses) and the authoring API.
        if parts[1] in ("symbolic", "authoring") or (parts[1] == "codegen" and parts[-1] not in ("manifest", "files")):
            continue
        mods.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    for script in SCRIPTS:
        mods += [f"dynagen.generated.{Path(o).stem}" for o in _manifest(script).outputs if o.endswith(".py")]
    return sorted(set(mods))


def test_runtime_imports_without_sympy_or_jinja2():
    mods = _runtime_modules()
    assert "dynagen.systems.delta.control" in mods and "dynagen.course.experiments.delta" in mods
    subprocess.run([PY, "-c", LIGHT.format(mods=mods)], check=True)


def test_wheel_ships_generated_modules(tmp_path):
    """Build a wheel, install it into a bare environment, and import the generated model from it."""
    wheel_dir = tmp_path / "wheel"
    subprocess.run([PY, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheel_dir),
                    str(ROOT)], check=True, capture_output=True)
    (wheel,) = wheel_dir.glob("dynagen-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for script in SCRIPTS:
        man = _manifest(script)
        for o in man.outputs + (man.path.name,):
            assert f"dynagen/generated/{o}" in names, f"{o} is not in the wheel"
    assert "dynagen/backends/csrc/rodas4.c" in names
    # A bare venv whose only extra path is the dependencies' site-packages (not the editable install).
    venv = tmp_path / "venv"
    subprocess.run([PY, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = next((venv / "lib").glob("python*/site-packages"))
    zipfile.ZipFile(wheel).extractall(site)
    import numpy

    deps = Path(numpy.__file__).resolve().parent.parent
    (site / "deps.pth").write_text(str(deps) + "\n")
    # The installed wheel has no derivation sources: its modules are used as shipped.
    code = ("import dynagen.generated.ballplate_numpy as m, numpy as np; from dynagen.model import Model; "
            f"assert m.__file__.startswith({str(site)!r}), m.__file__; "
            "assert Model('ballplate').name == 'ballplate'; "
            "print(m.mass_matrix(np.zeros(4), m.DEFAULT_PARAMS)[0, 0])")
    out = subprocess.run([str(venv / "bin" / "python"), "-c", code], check=True, capture_output=True, text=True)
    assert float(out.stdout) > 0
