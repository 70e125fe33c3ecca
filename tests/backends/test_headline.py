"""The headline workload on every backend, against a tight run; the compiled post-processing against the VM.

The workload of ``make bench``: the Delta under adaptive backstepping on the slides' figure-eight, 20 s on a
2001-point grid, started 0.01 rad off the reference. Each backend, with the settings the benchmarks time,
must stay within 1e-6 rad of a tight CVODES run (the accuracy criterion the speed figures are quoted at).
What ``simulate`` reports besides the integrated state (the plant state with the reference added back, the
input u along the grid) comes from compiled code; it is checked against the law evaluated on CasADi's
virtual machine at the same states, an independent route through the same definition.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from dynagen.backends.compiled import find_compiler

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")

T = 20.0
GRID = np.linspace(0.0, T, 2001)
#: The benchmark's headline tolerances (benchmarks/run.py): rtol 1e-3, atol on q - q_d, q' - q'_d, pi_hat.
HEADLINE_ATOL = np.r_[[3e-7] * 3, [3e-5] * 3, [3e-6] * 3]


@pytest.fixture(scope="module")
def workload(tmp_path_factory):
    import os

    from dynagen.course.slides import slide_figure_eight
    from dynagen.simulate import Plant, simulate
    from dynagen.systems import delta as dc
    from dynagen.systems.delta import DeltaRobot

    old = os.environ.get("DYNAGEN_CACHE")
    os.environ["DYNAGEN_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    try:
        ref = dc.JointReference(slide_figure_eight(), T)
        ctrl = dc.AdaptiveBackstepping(ref)
        plant = Plant.from_model(DeltaRobot())
        q0, _, _ = ref.joint(GRID[:1])
        x0 = np.concatenate([q0[0] + 0.01, np.zeros(3)])
        tight = simulate(plant, x0, GRID, ctrl, backend="casadi", rtol=1e-11, atol=1e-13)
        yield plant, ctrl, x0, tight
    finally:
        if old is None:
            os.environ.pop("DYNAGEN_CACHE", None)
        else:
            os.environ["DYNAGEN_CACHE"] = old


# (backend, options): the settings benchmarks/run.py times for this workload.
SETTINGS = [
    ("casadi", dict(rtol=1e-6, atol=1e-9)),
    ("compiled", dict(rtol=1e-6, atol=1e-9)),
    ("compiled", dict(coordinates="error", rtol=1e-3, atol=1e-7)),
    ("rodas", dict(coordinates="error", rtol=1e-3, atol=HEADLINE_ATOL)),
    ("rodas", dict(coordinates="error", rtol=1e-3, atol=np.r_[[1e-7] * 3, [1e-5] * 3, [1e-6] * 3])),
]


@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("backend, options", SETTINGS,
                         ids=[f"{b}-{o.get('coordinates', 'plant')}-rtol{o['rtol']:g}" for b, o in SETTINGS])
def test_every_backend_stays_within_1e6_rad_of_a_tight_run(workload, backend, options):
    from dynagen.simulate import simulate

    plant, ctrl, x0, tight = workload
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no silent fallback to another backend
        r = simulate(plant, x0, GRID, ctrl, backend=backend, **options)
    assert r.backend == backend
    assert np.abs(r.x[:, :3] - tight.x[:, :3]).max() <= 1e-6
    # The input and the estimates follow: u from the law at the run's own states.
    assert np.abs(r.z - tight.z).max() <= 1e-3 * np.abs(tight.z).max()


@pytest.mark.slow
def test_scipy_backend_stays_within_1e6_rad_of_a_tight_run(workload):
    """solve_ivp (BDF, the benchmark's baseline) on the first 2 s of the workload: the full 20 s take it
    about 15 s, too long for the suite; the first 2 s hold the start-up transient, where the error is largest."""
    from dynagen.simulate import simulate

    plant, ctrl, x0, tight = workload
    n = 201
    r = simulate(plant, x0, GRID[:n], ctrl, backend="scipy", method="BDF", rtol=1e-6, atol=1e-9)
    assert np.abs(r.x[:, :3] - tight.x[:n, :3]).max() <= 1e-6


def _law_on_vm(ctrl, t, x, z):
    u, _ = ctrl.casadi_function().map(t.size)(t.reshape(1, -1), x.T, z.T)
    return np.asarray(u).T


@needs_cc
@pytest.mark.parametrize("backend, coordinates", [("rodas", "error"), ("rodas", "plant"), ("compiled", "error"),
                                                  ("casadi", "error")])
def test_grid_outputs_equal_the_law_and_reference_on_the_virtual_machine(workload, backend, coordinates):
    """u on the grid is the law at the reported (t, x, z), and x is the integrated error plus x_r(t)."""
    from dynagen.simulate import simulate

    plant, ctrl, x0, _ = workload
    t = GRID[:401]
    r = simulate(plant, x0, t, ctrl, backend=backend, coordinates=coordinates, rtol=1e-8, atol=1e-10)
    u_vm = _law_on_vm(ctrl, t, r.x, r.z)
    scale = np.abs(u_vm).max(axis=0)
    # The compiled output and the VM round differently (and RODAS4's library fuses multiply-adds), and the
    # law's gains (Lambda K_d = 2e4) amplify the rounding of x: agreement to 1e-9 of the input's range.
    np.testing.assert_allclose(r.u, u_vm, rtol=0, atol=1e-9 * scale.max())
    if coordinates == "error":
        qd, dqd, _ = ctrl.reference.joint(t)
        e = r.x - np.hstack([qd, dqd])
        assert np.abs(e[:, :3]).max() < 0.02  # the run tracks (the start is 0.01 rad off)


@needs_cc
def test_compiled_artefacts_follow_the_cache_folder(workload, tmp_path, monkeypatch):
    """A library kept on the controller is keyed on the cache folder too: a changed $DYNAGEN_CACHE builds
    (or loads) the library there instead of reusing the one from the other folder."""
    from dynagen.simulate import rodas_integrator, simulate

    plant, ctrl, x0, _ = workload
    t = GRID[:51]
    a = simulate(plant, x0, t, ctrl, backend="rodas", coordinates="error", rtol=1e-6, atol=1e-9)
    first, _ = rodas_integrator(plant, ctrl, "error")
    monkeypatch.setenv("DYNAGEN_CACHE", str(tmp_path))
    b = simulate(plant, x0, t, ctrl, backend="rodas", coordinates="error", rtol=1e-6, atol=1e-9)
    second, _ = rodas_integrator(plant, ctrl, "error")
    assert second.path.parent == tmp_path and first.path.parent != tmp_path
    np.testing.assert_array_equal(a.x, b.x)  # the same source and flags: the same numbers


@needs_cc
def test_step_costs_name_the_parts_of_a_step(workload):
    from dynagen.simulate import rodas_integrator

    plant, ctrl, x0, tight = workload
    integ, x_ref = rodas_integrator(plant, ctrl, "error")
    s = np.r_[tight.x[100] - np.asarray(x_ref(GRID[100])).ravel(), tight.z[100]]
    costs = integ.step_costs(GRID[100], s, plant.params, reps=50)
    assert set(costs) == {"f_ns", "jacobian_ns", "lu_ns", "solve_ns"}
    assert all(np.isfinite(v) and v > 0 for v in costs.values())
