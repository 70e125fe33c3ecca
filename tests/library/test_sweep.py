"""Monte Carlo sweeps: batched runs equal single runs, the seed fixes the result, Dask equals local."""

from __future__ import annotations

import numpy as np
import pytest

from dynagen.course.registry import sweep_spec
from dynagen.simulate import simulate
from dynagen.sweep import run_sweep, write_sweep_report

NAME = "ballplate-afl-circle"
SPEC = sweep_spec(NAME)


def test_batched_sweep_equals_single_runs():
    res = run_sweep(SPEC, 6, seed=3, chunk=4, progress=False)
    plant, ctrl, t = SPEC.build()
    for k in (0, 5):
        one = simulate(plant.model.with_params(res.params[k]), res.x0[k], t, ctrl, rtol=1e-8, atol=1e-10)
        target = ctrl.reference.evaluate(t, 0)[0]
        err = np.linalg.norm(one.x[:, :2] - target, axis=1)[t >= t[-1] - 2.0].max()
        assert res.values[k] == pytest.approx(err, rel=1e-4)
    # The draws really differ from the nominal plant.
    assert np.ptp(res.params[:, 0]) > 0


def test_same_seed_same_result_other_seed_other_draws():
    a = run_sweep(SPEC, 4, seed=11, chunk=2, progress=False)
    b = run_sweep(SPEC, 4, seed=11, chunk=2, progress=False)
    c = run_sweep(SPEC, 4, seed=12, chunk=2, progress=False)
    np.testing.assert_array_equal(a.values, b.values)
    assert not np.array_equal(a.params, c.params)


@pytest.mark.slow
def test_dask_engine_equals_local(tmp_path):
    pytest.importorskip("dask.distributed")
    local = run_sweep(SPEC, 6, seed=5, chunk=3, progress=False)
    dask = run_sweep(SPEC, 6, seed=5, chunk=3, engine="dask", progress=False)
    assert dask.engine == "dask"
    np.testing.assert_array_equal(dask.values, local.values)
    np.testing.assert_array_equal(dask.converged, local.converged)
    md, png = write_sweep_report(dask, tmp_path)
    assert "converged_share" in md.read_text() and png.stat().st_size > 1000


def test_bad_sweep_arguments():
    with pytest.raises(KeyError, match="no sweep for 'nope'"):
        sweep_spec("nope")
    with pytest.raises(TypeError, match="takes a SweepSpec"):
        run_sweep(NAME, 3)
    with pytest.raises(ValueError, match="samples must be >= 1"):
        run_sweep(SPEC, 0)
    with pytest.raises(ValueError, match="engine must be 'local' or 'dask'"):
        run_sweep(SPEC, 2, engine="ray", progress=False)


@pytest.mark.parametrize("kwargs, message", [({"samples": 0}, "samples must be >= 1"),
                                             ({"samples": 2, "chunk": 0}, "chunk must be >= 1"),
                                             ({"samples": 2, "threads": 0}, "threads must be >= 1")])
def test_counts_below_one_are_refused_before_anything_runs(kwargs, message):
    with pytest.raises(ValueError, match=message):
        run_sweep(SPEC, progress=False, **kwargs)


def test_sweep_options_are_resolved_once_and_refused_when_unknown():
    from dynagen.sweep import DEFAULT_OPTIONS

    res = run_sweep(SPEC, 2, seed=1, chunk=2, progress=False)
    # The ball and plate's law has no reference state: RODAS4 in plant coordinates; its spec skips the inputs.
    assert res.options == {**DEFAULT_OPTIONS, "inputs": False, "coordinates": "plant"}
    # The mapped-CVODES route (the engine before RODAS4 batches) gives the same metric to its tolerance.
    old = run_sweep(SPEC, 2, seed=1, chunk=2, progress=False, options={"backend": "casadi", "rtol": 1e-8,
                                                                       "atol": 1e-10})
    assert old.options["backend"] == "casadi"
    np.testing.assert_allclose(res.values, old.values, rtol=1e-4)
    with pytest.raises(ValueError, match=r"unknown sweep option\(s\) \['method'\]"):
        run_sweep(SPEC, 2, progress=False, options={"method": "BDF"})


def test_a_sweep_refuses_to_mix_integrators_where_there_is_no_compiler(monkeypatch):
    """Without a C compiler simulate_batch falls back from RODAS4 to CVODES with a warning; a sweep, whose
    result records one set of options for every chunk and worker, stops instead, naming the host."""
    import warnings

    from dynagen.backends import compiled

    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", compiled.CompilerMissingWarning)
        # RODAS4 -> compiled -> CasADi's virtual machine: the batch names the backend that ran it.
        with pytest.raises(RuntimeError, match=r"asked for backend 'rodas', but .* ran 'casadi'"):
            run_sweep(SPEC, 2, seed=1, chunk=2, progress=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["delta-ct-circle", "delta-bs-circle", "delta-adaptive-circle",
                                  "delta-adaptive-figure8", "ballplate-afl-circle"])
def test_sweep_tolerances_keep_each_metric_close_to_a_tight_run(name):
    """Each course sweep's options (its spec's over the engine's defaults) keep every run's metric within 1e-4
    (relative; a sweep report prints 4 digits), and for the Delta q within 1e-7 rad, of a tight CVODES run of
    the same draw."""
    from dynagen.course.registry import sweep_spec
    from dynagen.simulate import simulate_batch
    from dynagen.sweep import _options

    spec = sweep_spec(name)
    plant, ctrl, t = loop = spec.build()
    opts = _options(spec, loop, None)
    assert opts["backend"] == "rodas"
    x0, P = spec.sample(np.random.default_rng(3), 3, plant)
    fast = simulate_batch(plant, x0, t, ctrl, params=P, **{**opts, "atol": np.array(opts["atol"])})
    tight = simulate_batch(plant, x0, t, ctrl, params=P, rtol=1e-11, atol=1e-13)
    assert fast.ok.all() and tight.ok.all()
    m_fast, m_tight = spec.metric(fast, plant, ctrl), spec.metric(tight, plant, ctrl)
    np.testing.assert_allclose(m_fast, m_tight, rtol=1e-4)
    if name.startswith("delta"):
        assert opts["coordinates"] == "error" and len(opts["atol"]) == plant.nx + ctrl.nz
        assert np.abs(fast.x[..., :3] - tight.x[..., :3]).max() < 1e-7


@pytest.mark.parametrize("name", ["delta-adaptive-figure8", "ballplate-afl-circle"])
def test_runs_without_the_inputs_have_the_states_of_runs_with_them(name):
    """inputs=False (the course sweeps' option) adds the reference back on the grid in numpy instead of in the
    library's output function: the same states to rounding, no u, and the same metric."""
    from dynagen.simulate import simulate_batch
    from dynagen.sweep import _options

    spec = sweep_spec(name)
    plant, ctrl, t = loop = spec.build()
    opts = _options(spec, loop, None)
    assert opts["inputs"] is False
    x0, P = spec.sample(np.random.default_rng(5), 3, plant)
    kw = {**opts, "atol": np.array(opts["atol"]) if np.ndim(opts["atol"]) else opts["atol"]}
    without = simulate_batch(plant, x0, t, ctrl, params=P, **kw)
    with_u = simulate_batch(plant, x0, t, ctrl, params=P, **{**kw, "inputs": True})
    assert without.u is None and with_u.u.shape == (3, t.size, plant.nu)
    assert without.ok.all() and with_u.ok.all()
    scale = np.abs(with_u.x).max(axis=(0, 1))
    np.testing.assert_allclose(without.x, with_u.x, rtol=0, atol=1e-13 * max(1.0, scale.max()))
    np.testing.assert_array_equal(without.z, with_u.z)
    np.testing.assert_allclose(spec.metric(without, plant, ctrl), spec.metric(with_u, plant, ctrl), rtol=1e-9)
