"""dynagen.errors: one base class for every error dynagen raises on purpose, the builtin bases kept.

Every error and warning class the package defines is found by importing each module of ``src/dynagen`` and
reading the classes it defines, so a class added later is checked without being listed here.
"""

from __future__ import annotations

import ast
import importlib
import textwrap

import pytest

import dynagen
from dynagen.errors import AuthoringError, DynagenError, DynagenWarning

from _repo import ROOT

SRC = ROOT / "src" / "dynagen"

#: Every error and warning class dynagen defined before the common base: where it is imported from (its module,
#: and the packages that re-export it) and the builtin base it had, which code that caught it may name.
BUILTIN_BASES = [
    ("dynagen.errors", "AuthoringError", ValueError),
    ("dynagen.authoring", "AuthoringError", ValueError),
    ("dynagen.errors", "RobotDescriptionError", ValueError),
    ("dynagen.identification", "ConstraintViolation", ValueError),
    ("dynagen.identification", "DesignError", ValueError),
    ("dynagen.simulate", "SimulationError", RuntimeError),
    ("dynagen.control", "SettingsFixedError", AttributeError),
    ("dynagen.model", "StaleModelError", RuntimeError),
    ("dynagen.findings", "FindingError", ValueError),
    ("dynagen.workspace", "WorkspaceError", ValueError),
    ("dynagen.codegen.emit", "DeriveError", RuntimeError),
    ("dynagen.codegen.manifest", "StaleGeneratedCodeError", RuntimeError),
    ("dynagen.backends.compiled", "CompilerMissingWarning", UserWarning),
    ("dynagen.backends.compiled", "CompilerError", RuntimeError),
    ("dynagen.backends.compiled", "OpenMPMissingWarning", UserWarning),
    ("dynagen.backends.compiled", "StaleLibraryError", RuntimeError),
    ("dynagen.backends.compiled", "ForeignLibraryError", RuntimeError),
    ("dynagen.backends.rodas", "RodasError", RuntimeError),
    ("dynagen.course.registry", "SettingsError", ValueError),
    ("dynagen.systems.delta.robot", "UnreachableError", ValueError),
    ("dynagen.systems.delta.robot", "AssemblyError", ValueError),
    ("dynagen.systems.delta.robot", "SingularConfigurationError", ValueError),
    ("dynagen.systems.delta.robot", "SingularityWarning", UserWarning),
    ("dynagen.systems.delta.robot", "JointLimitError", ValueError),
    ("dynagen.systems.delta.control", "PathOutOfReachError", ValueError),
    ("dynagen.systems.delta.control", "PathOutOfJointRangeError", ValueError),
    ("dynagen.systems.delta.exciting", "ExcitationConstraintError", ValueError),
    ("dynagen.systems.delta.exciting", "DesignError", ValueError),
    ("dynagen.systems.delta", "UnreachableError", ValueError),
    ("dynagen.systems.delta", "PathOutOfReachError", ValueError),
    ("dynagen.systems.ballplate.model", "ReferenceOffPlate", ValueError),
    ("dynagen.systems.ballplate.control", "ReferenceOffPlate", ValueError),
    ("dynagen.systems.ballplate.control", "DecouplingFloorWarning", UserWarning),
    ("dynagen.systems.ballplate", "ReferenceOffPlate", ValueError),
    ("dynagen.systems.ballplate", "DecouplingFloorWarning", UserWarning),
]

#: Classes not yet under the common base, each in a file that another change owned while the base was
#: introduced (the backends' move into ``backends/``, the laws' and the plant's rework); each is a one-line
#: change of its bases, ``(DynagenError, <builtin>)`` or ``(DynagenWarning)``.
NOT_YET_UNDER_THE_BASE: dict = {}


def _module_names() -> list[str]:
    names = []
    for path in sorted(SRC.rglob("*.py")):
        names.append(".".join(("dynagen", *path.relative_to(SRC).with_suffix("").parts)).removesuffix(".__init__"))
    return names


def _defined_exception_classes() -> dict:
    """``{"module.Class": class}`` for every exception or warning class a module of the package defines."""
    found = {}
    for name in _module_names():
        module = importlib.import_module(name)
        for obj in vars(module).values():
            if isinstance(obj, type) and issubclass(obj, BaseException) and obj.__module__ == name:
                found[f"{name}.{obj.__qualname__}"] = obj
    return found


def _under_the_base(cls) -> bool:
    return issubclass(cls, DynagenWarning if issubclass(cls, Warning) else DynagenError)


def test_the_classes_are_found():
    # The scan is what the next two tests stand on; if it found nothing they would pass on nothing.
    found = _defined_exception_classes()
    for name in ("dynagen.identification.DesignError", "dynagen.systems.delta.robot.SingularityWarning",
                 "dynagen.errors.AuthoringError", "dynagen.codegen.emit.DeriveError"):
        assert name in found, sorted(found)


def test_every_error_and_warning_dynagen_defines_is_under_the_common_base():
    """Errors derive from DynagenError, warnings from DynagenWarning (the classes of the table below aside)."""
    stray = sorted(f"{name} {tuple(b.__name__ for b in cls.__bases__)}"
                   for name, cls in _defined_exception_classes().items()
                   if not _under_the_base(cls) and cls.__name__ not in NOT_YET_UNDER_THE_BASE)
    assert not stray, "not under DynagenError / DynagenWarning:\n" + "\n".join(stray)


def test_no_error_or_warning_is_left_outside_the_common_base():
    left = sorted(name for name, cls in _defined_exception_classes().items() if not _under_the_base(cls))
    assert not left, left


@pytest.mark.parametrize("module, name, builtin", BUILTIN_BASES, ids=[f"{m}.{n}" for m, n, _ in BUILTIN_BASES])
def test_each_error_is_importable_where_it_was_and_keeps_its_builtin_base(module, name, builtin):
    mod = importlib.import_module(module)
    assert name in mod.__all__, f"{name} left {module}.__all__"
    cls = getattr(mod, name)
    assert issubclass(cls, builtin), f"{module}.{name} is no longer a {builtin.__name__}: {cls.__mro__}"


def test_a_re_exported_error_is_the_same_class_everywhere():
    """One class per name: catching it where it is re-exported catches what its module raises."""
    by_name: dict = {}
    for module, name, _ in BUILTIN_BASES:
        by_name.setdefault(name, set()).add(getattr(importlib.import_module(module), name))
    assert {n: c for n, c in by_name.items() if len(c) > 1} == {}
    from dynagen.codegen.manifest import StaleGeneratedCodeError
    from dynagen.model import StaleModelError

    assert StaleModelError is StaleGeneratedCodeError


def test_errors_imports_nothing_of_the_package():
    """The leaf every module may import: importing anything of dynagen from it could close a circle."""
    tree = ast.parse((SRC / "errors.py").read_text(encoding="utf-8"))
    imports = [node for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))]
    assert [ast.unparse(node) for node in imports] == ["from __future__ import annotations"]


def test_a_refused_declaration_is_caught_as_dynagen_error_and_as_value_error():
    s = dynagen.System("refused", "A parameter without a default")
    with pytest.raises(DynagenError, match="has no default") as exc:
        s.parameter("m", None, "kg", "mass")
    assert isinstance(exc.value, AuthoringError) and isinstance(exc.value, ValueError)


def test_a_failed_derivation_is_a_dynagen_error_caused_by_the_authoring_error(tmp_path):
    """``derive`` reports a refused declaration as a DeriveError of the script (codegen catches AuthoringError
    from dynagen.errors, without importing the authoring layer)."""
    script = tmp_path / "refused.py"
    script.write_text(textwrap.dedent("""
        from dynagen.authoring import System

        def build():
            s = System("refused", "A parameter without a default")
            s.parameter("m", None, "kg", "mass")
            return s
    """))
    from dynagen.codegen.emit import DeriveError

    with pytest.raises(DynagenError, match=r"refused\.py: parameter 'm' has no default") as exc:
        dynagen.derive(script, tmp_path / "out")
    assert isinstance(exc.value, DeriveError) and isinstance(exc.value, RuntimeError)
    assert isinstance(exc.value.__cause__, AuthoringError)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
