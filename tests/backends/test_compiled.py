"""The compiled backend: same numbers as the other backends, rebuilt or refused when stale, safe fallback."""

from __future__ import annotations

import json
import shutil
import warnings

import casadi
import numpy as np
import pytest

import dynagen.generated.ballplate_casadi as bpc
import dynagen.generated.ballplate_numpy as bp
from dynagen.backends import compiled
from dynagen.backends.compiled import (BufferedFunction, CompilerMissingWarning, ForeignLibraryError, StaleLibraryError,
                              compile_functions, load_library)

needs_cc = pytest.mark.skipif(compiled.find_compiler() is None, reason="no C compiler on this machine")
P = bp.DEFAULT_PARAMS


@needs_cc
def test_compiled_equals_numpy_and_casadi(tmp_path, rng):
    lib = compile_functions([bpc.forward_dynamics, bpc.mass_matrix], "bp", directory=tmp_path)
    f, M = lib["ballplate_forward_dynamics"], lib["ballplate_mass_matrix"]
    for _ in range(10):
        x = rng.uniform(-0.2, 0.2, 8)
        u = rng.normal(size=2)
        np.testing.assert_allclose(np.asarray(f(x, u, P)).ravel(), bp.forward_dynamics(x, u, P), rtol=1e-13)
        np.testing.assert_allclose(np.asarray(M(x[:4], P)), bp.mass_matrix(x[:4], P), rtol=1e-14)
        # The compiled Jacobian agrees with CasADi's AD of the same function.
        Jc = np.asarray(f.jacobian()(x, u, P, 0)[0])
        Jr = np.asarray(bpc.forward_dynamics.jacobian()(x, u, P, 0)[0])
        np.testing.assert_allclose(Jc, Jr, rtol=1e-12, atol=1e-14)


@needs_cc
def test_buffered_call_matches_and_reads_column_major(tmp_path, rng):
    lib = compile_functions([bpc.mass_matrix], "bpm", directory=tmp_path)
    call = BufferedFunction(lib["ballplate_mass_matrix"], fixed={1: P})
    q = np.array([0.1, -0.2, 0.3, 0.05])
    np.testing.assert_array_equal(call(q), bp.mass_matrix(q, P))  # M[2, 3] = m x y sits off the diagonal
    plain = BufferedFunction(bpc.forward_dynamics, fixed={2: P})
    x, u = rng.uniform(-0.2, 0.2, 8), rng.normal(size=2)
    np.testing.assert_allclose(plain(x, u), bp.forward_dynamics(x, u, P), rtol=1e-13)


@needs_cc
def test_library_is_rebuilt_when_inputs_change_and_stale_one_refused(tmp_path):
    x = casadi.SX.sym("x")
    f1 = casadi.Function("f", [x], [x**2])
    f2 = casadi.Function("f", [x], [x**3])
    a = compile_functions([f1], "lib", directory=tmp_path)["f"]
    b = compile_functions([f2], "lib", directory=tmp_path)["f"]
    assert float(a(2.0)) == 4.0 and float(b(2.0)) == 8.0
    libs = sorted(tmp_path.glob("lib_*.so"))
    assert len(libs) == 2  # a new hash, a new library
    meta = [json.loads(p.with_suffix(".json").read_text()) for p in libs]
    with pytest.raises(StaleLibraryError, match="stale"):
        load_library(libs[0], meta[1]["source_hash"], ["f"])
    # Same inputs again: the cached library is reused, nothing is rebuilt.
    mtimes = [p.stat().st_mtime_ns for p in libs]
    compile_functions([f1], "lib", directory=tmp_path)
    assert [p.stat().st_mtime_ns for p in sorted(tmp_path.glob("lib_*.so"))] == mtimes


@needs_cc
def test_a_library_built_before_is_found_without_generating_its_source(tmp_path, monkeypatch):
    """The index keyed on the serialized functions: a function rebuilt the same way finds its library with no C
    written; a changed function, a deleted library or a damaged index writes the source again."""
    x = casadi.SX.sym("x")

    def make(power):
        return casadi.Function("h", [x], [casadi.sin(x) ** power])

    compile_functions([make(2)], "idx", directory=tmp_path)
    written = []
    real = compiled._generate_c
    monkeypatch.setattr(compiled, "_generate_c", lambda *a, **k: written.append(a[1]) or real(*a, **k))
    h = compile_functions([make(2)], "idx", directory=tmp_path)["h"]
    assert written == [] and float(h(0.5)) == pytest.approx(np.sin(0.5) ** 2, rel=1e-15)
    h3 = compile_functions([make(3)], "idx", directory=tmp_path)["h"]
    assert written == ["idx"] and float(h3(0.5)) == pytest.approx(np.sin(0.5) ** 3, rel=1e-15)
    assert len(list(tmp_path.glob("idx_*.so"))) == 2 and len(list(tmp_path.glob("idx_*.index"))) == 2
    for so in tmp_path.glob("idx_*.so"):
        so.unlink()
    compile_functions([make(2)], "idx", directory=tmp_path)
    assert written == ["idx", "idx"]
    for index in tmp_path.glob("idx_*.index"):
        index.write_text("{not json")
    h = compile_functions([make(2)], "idx", directory=tmp_path)["h"]
    assert written == ["idx", "idx", "idx"] and float(h(0.5)) == pytest.approx(np.sin(0.5) ** 2, rel=1e-15)


@needs_cc
def test_library_built_for_another_machine_is_refused(tmp_path):
    x = casadi.SX.sym("x")
    compile_functions([casadi.Function("g", [x], [2 * x])], "foreign", directory=tmp_path)
    (so,) = tmp_path.glob("foreign_*.so")
    meta_path = so.with_suffix(".json")
    meta = json.loads(meta_path.read_text())
    meta["machine"]["machine"] = "riscv128"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(ForeignLibraryError, match="riscv128"):
        load_library(so, meta["source_hash"], ["g"])


def test_missing_compiler_falls_back_with_a_warning(tmp_path, monkeypatch):
    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    x = casadi.SX.sym("x")
    f = casadi.Function("h", [x], [x + 1])
    with pytest.warns(CompilerMissingWarning, match="no C compiler"):
        out = compile_functions([f], "nocc", directory=tmp_path)
    assert out["h"] is f and float(out["h"](1.0)) == 2.0
    assert not list(tmp_path.iterdir())


@needs_cc
def test_compiled_simulation_equals_casadi(tmp_path, monkeypatch):
    from dynagen.model import Model
    from dynagen.simulate import Plant, simulate

    monkeypatch.setenv("DYNAGEN_CACHE", str(tmp_path))
    plant = Plant.from_model(Model("ballplate"))
    x0 = np.array([0.05, -0.02, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
    t = np.linspace(0, 2, 101)
    a = simulate(plant, x0, t, backend="casadi", rtol=1e-10, atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CompilerMissingWarning)
        b = simulate(plant, x0, t, backend="compiled", rtol=1e-10, atol=1e-12)
    assert b.backend == "compiled"
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-12)


@needs_cc
def test_every_backend_matches_solve_ivp_on_the_stiff_delta_loop(tmp_path, monkeypatch):
    """Adaptive backstepping (Lambda = 400, stiff) on the figure-eight: casadi and compiled CVODES against a
    tight solve_ivp reference run with the numpy plant."""
    from dynagen.course.slides import slide_figure_eight
    from dynagen.systems import delta as dc
    from dynagen.systems.delta import DeltaRobot
    from dynagen.simulate import Plant, simulate

    monkeypatch.setenv("DYNAGEN_CACHE", str(tmp_path))
    ref = dc.JointReference(slide_figure_eight(), 0.3)
    ctrl = dc.AdaptiveBackstepping(ref)
    plant = Plant.from_model(DeltaRobot())
    t = np.linspace(0.0, 0.3, 61)
    q0, _, _ = ref.joint(t[:1])
    x0 = np.concatenate([q0[0] + 0.01, np.zeros(3)])
    base = simulate(plant, x0, t, ctrl, backend="scipy", method="Radau", rtol=1e-10, atol=1e-12)
    for backend in ("casadi", "compiled"):
        r = simulate(plant, x0, t, ctrl, backend=backend, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(r.x, base.x, atol=1e-7)
        np.testing.assert_allclose(r.z, base.z, atol=1e-9)


def _one_function():
    x = casadi.SX.sym("x")
    return casadi.Function("plus_one", [x], [x + 1])


def test_a_cc_that_does_not_exist_is_an_error_naming_it(tmp_path, monkeypatch):
    """$CC=/nonexistent used to be passed over for cc without a word: the libraries would not be built by
    the compiler asked for. Now it is an error naming $CC and what it may be."""
    from dynagen.backends.compiled import CompilerError

    monkeypatch.setenv("CC", "/nonexistent")
    with pytest.raises(CompilerError, match=r"\$CC is set to '/nonexistent'.*cc, gcc, clang.*unset it"):
        compiled.find_compiler()
    with pytest.raises(CompilerError, match=r"\$CC is set to '/nonexistent'"):
        compile_functions([_one_function()], "bad_cc", directory=tmp_path)
    with pytest.raises(CompilerError, match=r"cc='/no/such/cc' is not an executable"):
        compile_functions([_one_function()], "bad_cc", directory=tmp_path, cc="/no/such/cc")
    assert not list(tmp_path.iterdir())


@pytest.mark.skipif(shutil.which("false") is None, reason="no false(1) on this machine")
def test_a_failing_compiler_reports_its_command_exit_code_and_output(tmp_path, monkeypatch):
    """CC=false fails silently (no output): the error names the command and the exit code, and says that it
    printed nothing; a compiler that prints (here a script) has its stderr and stdout in the message."""
    from dynagen.backends.compiled import CompilerError

    monkeypatch.setenv("CC", "false")
    with pytest.raises(CompilerError, match=r"`\S*false -O3 .*` exited with code 1; it printed nothing"):
        compile_functions([_one_function()], "cc_false", directory=tmp_path / "a")
    script = tmp_path / "loud-cc"
    script.write_text("#!/bin/sh\necho 'cc: out of coffee' >&2\necho 'partial listing'\nexit 3\n")
    script.chmod(0o755)
    monkeypatch.setenv("CC", str(script))
    with pytest.raises(CompilerError, match=r"(?s)exited with code 3; stderr:\ncc: out of coffee\nstdout:\npartial"):
        compile_functions([_one_function()], "cc_loud", directory=tmp_path / "b")
    assert not list((tmp_path / "b").glob("*.so"))


def test_a_call_kept_without_its_buffered_function_still_owns_its_buffer():
    """``BufferedFunction(fn).call`` alone (the object dropped at once) evaluates correctly, in a fresh process:
    the call keeps CasADi's buffer alive (it used to write freed memory and crash)."""
    import subprocess
    import sys

    code = ("import gc, numpy as np, casadi\n"
            "from dynagen.backends.compiled import BufferedFunction\n"
            "x = casadi.SX.sym('x', 3); y = casadi.SX.sym('y', 3)\n"
            "calls = [BufferedFunction(casadi.Function(f'f{k}', [x, y], [k * x + y])).call for k in range(50)]\n"
            "gc.collect(); junk = [np.ones(1000) for _ in range(1000)]\n"
            "out = [c(np.array([1.0, 2.0, 3.0]), np.ones(3)).copy() for c in calls]\n"
            "assert all(np.array_equal(o, k * np.array([1.0, 2.0, 3.0]) + 1) for k, o in enumerate(out)), out[:3]\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
