"""The batched compiled backend (``compile_batch``): the numpy backend's numbers on any number of threads,
shared and batched arguments, and the fallbacks without OpenMP or without a C compiler."""

from __future__ import annotations

import json

import casadi
import numpy as np
import pytest

import dynagen.generated.ballplate_casadi as bpc
import dynagen.generated.ballplate_numpy as bp
import dynagen.generated.delta_casadi as dc
import dynagen.generated.delta_numpy as dn
from dynagen.backends import compiled
from dynagen.backends.compiled import (BatchFunction, CompilerMissingWarning, OpenMPMissingWarning, compile_batch,
                              compile_functions)

needs_cc = pytest.mark.skipif(compiled.find_compiler() is None, reason="no C compiler on this machine")
needs_openmp = pytest.mark.skipif(compiled.openmp_flags() is None, reason="the C compiler cannot build OpenMP code")
P = np.array(dn.DEFAULT_PARAMS)


def delta_states(rng, n):
    """Random Delta states inside the workspace (alpha in [0, 0.8] rad) and random torques."""
    x = np.hstack([rng.uniform(0.0, 0.8, (n, 3)), rng.normal(size=(n, 3))])
    return x, rng.normal(size=(n, 3))


def assert_matches_numpy(actual, desired):
    """rtol 1e-12, plus 1e-12 of each component's largest magnitude over the batch.

    The numpy and CasADi backends round differently (different CSE and operation order), so an
    acceleration that nearly cancels to zero differs by a few 1e-12 *relative to itself*; measured
    against the size that component takes across the batch both agree to ~1e-15.
    """
    assert actual.shape == desired.shape
    scale = np.abs(desired).max(axis=0)
    err = np.abs(actual - desired)
    bad = err > 1e-12 * np.abs(desired) + 1e-12 * scale
    worst = np.unravel_index(err.argmax(), err.shape)
    assert not bad.any(), f"{bad.sum()} of {bad.size} differ; worst {err.max():.3e} at {worst}"


@needs_cc
@needs_openmp
def test_batch_equals_numpy_on_every_thread_count(tmp_path, rng):
    x, tau = delta_states(rng, 1001)  # odd: the two threads cannot take equal shares
    ref = dn.forward_dynamics(x, tau, P)
    fd = compile_batch(dc.forward_dynamics, threads=2, directory=tmp_path)
    assert fd.openmp and fd.threads == 2
    two = fd(x, tau, P)
    assert two.shape == (1001, 6)
    assert_matches_numpy(two, ref)
    # Each point runs the same C code whatever thread it lands on: identical bits for 1, 2 and 3 threads.
    for threads in (1, 3):
        fd.threads = threads
        np.testing.assert_array_equal(fd(x, tau, P), two)
    # ... and the same bits as one call of the library compile_functions builds.
    one = compile_functions([dc.forward_dynamics], "fd", directory=tmp_path, with_jacobians=False)
    f1 = one["delta_forward_dynamics"]
    for k in (0, 500, 1000):
        np.testing.assert_array_equal(np.asarray(f1(x[k], tau[k], P)).ravel(), two[k])
    # Fewer points than threads, and a single point.
    fd.threads = 2
    np.testing.assert_array_equal(fd(x[:1], tau[:1], P), two[:1])
    np.testing.assert_array_equal(fd(x[7], tau[7], P), two[7:8])


@needs_cc
def test_batch_shares_one_dimensional_arguments_and_keeps_leading_shape(tmp_path, rng):
    x, tau = delta_states(rng, 24)
    fd = compile_batch(dc.forward_dynamics, threads=2, directory=tmp_path)
    flat = fd(x, tau, P)
    # Per-point parameters give the same as the shared vector; a (4, 6) batch the same as its rows.
    np.testing.assert_array_equal(fd(x, tau, np.tile(P, (24, 1))), flat)
    np.testing.assert_array_equal(fd(x.reshape(4, 6, 6), tau.reshape(4, 6, 3), P), flat.reshape(4, 6, 6))
    # A Fortran-ordered batch is copied to the C layout the loop reads.
    xF = np.asfortranarray(x)
    np.testing.assert_array_equal(fd(xF, tau, P), flat)
    out = np.empty((24, 6))
    assert fd(x, tau, P, out=out) is out
    np.testing.assert_array_equal(out, flat)
    # Per-point parameters really are per point: a heavier platform on half the batch changes only that half.
    Ph = np.tile(P, (24, 1))
    Ph[12:, dn.PARAM_NAMES.index("m_n")] *= 2
    heavy = fd(x, tau, Ph)
    np.testing.assert_array_equal(heavy[:12], flat[:12])
    assert_matches_numpy(heavy[12:], dn.forward_dynamics(x[12:], tau[12:], Ph[12:]))
    with pytest.raises(ValueError, match=r"tau of delta_forward_dynamics must have shape \(\.\.\., 3\)"):
        fd(x, tau[:, :2], P)
    with pytest.raises(ValueError, match="batch shape"):
        fd(x, tau[:5], P)
    with pytest.raises(ValueError, match="out"):
        fd(x, tau, P, out=np.empty((24, 5)))


@needs_cc
def test_batch_matrix_output_is_rows_by_columns(tmp_path, rng):
    q = rng.uniform(-0.2, 0.2, (37, 4))
    M = compile_batch(bpc.mass_matrix, threads=2, directory=tmp_path)
    out = M(q, bp.DEFAULT_PARAMS)
    assert out.shape == (37, 4, 4)
    assert_matches_numpy(out, bp.mass_matrix(q, bp.DEFAULT_PARAMS))


@needs_cc
def test_batch_falls_back_to_one_thread_without_openmp(tmp_path, rng, monkeypatch):
    monkeypatch.setattr(compiled, "openmp_flags", lambda cc=None: None)
    x, tau = delta_states(rng, 101)
    with pytest.warns(OpenMPMissingWarning, match="one thread"):
        fd = compile_batch(dc.forward_dynamics, threads=2, directory=tmp_path)
    assert not fd.openmp and fd.threads == 1
    fd.threads = 2  # asking again changes nothing: the library has no threads to give
    assert fd.threads == 1
    assert_matches_numpy(fd(x, tau, P), dn.forward_dynamics(x, tau, P))
    (meta,) = [json.loads(p.read_text()) for p in tmp_path.glob("*.json")]
    assert "-fopenmp" not in meta["flags"]


@needs_cc
@needs_openmp
def test_batch_library_hash_covers_the_openmp_flag(tmp_path, monkeypatch):
    compile_batch(dc.forward_dynamics, threads=2, directory=tmp_path)
    monkeypatch.setattr(compiled, "openmp_flags", lambda cc=None: None)
    with pytest.warns(OpenMPMissingWarning):
        compile_batch(dc.forward_dynamics, threads=2, directory=tmp_path)
    metas = sorted((json.loads(p.read_text()) for p in tmp_path.glob("*.json")), key=lambda m: len(m["flags"]))
    assert len(metas) == 2 and metas[0]["source_hash"] != metas[1]["source_hash"]
    assert "-fopenmp" in metas[1]["flags"] and "-fopenmp" not in metas[0]["flags"]
    # The same request again reuses the cached library.
    monkeypatch.undo()
    mtimes = sorted(p.stat().st_mtime_ns for p in tmp_path.glob("*.so"))
    compile_batch(dc.forward_dynamics, threads=2, directory=tmp_path)
    assert sorted(p.stat().st_mtime_ns for p in tmp_path.glob("*.so")) == mtimes


def test_batch_without_compiler_runs_on_casadi(tmp_path, rng, monkeypatch):
    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    x, tau = delta_states(rng, 11)
    with pytest.warns(CompilerMissingWarning, match="no C compiler"):
        fd = compile_batch(dc.forward_dynamics, threads=2, directory=tmp_path)
    assert isinstance(fd, BatchFunction) and fd.path is None and fd.threads == 1
    assert_matches_numpy(fd(x, tau, P), dn.forward_dynamics(x, tau, P))
    assert_matches_numpy(fd(x.reshape(11, 1, 6), tau.reshape(11, 1, 3), np.tile(P, (11, 1, 1))),
                         dn.forward_dynamics(x, tau, P).reshape(11, 1, 6))
    q = rng.uniform(-0.2, 0.2, (5, 4))
    with pytest.warns(CompilerMissingWarning):
        M = compile_batch(bpc.mass_matrix, directory=tmp_path)
    assert_matches_numpy(M(q, bp.DEFAULT_PARAMS), bp.mass_matrix(q, bp.DEFAULT_PARAMS))
    assert not list(tmp_path.iterdir())


def test_batch_refuses_sparse_functions():
    x = casadi.SX.sym("x", 2)
    f = casadi.Function("s", [x], [casadi.vertcat(x[0], casadi.SX(1, 1))])
    with pytest.raises(ValueError, match="sparse"):
        BatchFunction(f, None, 1)
