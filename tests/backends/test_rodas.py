"""The compiled RODAS4 integrator and error-coordinate simulation.

Each check has an independent route: exact solutions (convergence order, L-stability),
tight CVODES and solve_ivp runs of the same loops, and the other coordinates.
"""

from __future__ import annotations

import json

import casadi
import numpy as np
import pytest

from dynagen.backends.compiled import CompilerMissingWarning, StaleLibraryError, find_compiler

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DYNAGEN_CACHE", str(tmp_path))
    return tmp_path


def _exact_problem():
    """y1 = exp(-t) cos t, y2 = t^2 solve this nonlinear, non-autonomous ODE for every p."""
    t, x, p = casadi.SX.sym("t"), casadi.SX.sym("x", 2), casadi.SX.sym("p", 1)
    f = casadi.vertcat(-x[0] - casadi.exp(-t) * casadi.sin(t) + p * (x[1] - t**2) ** 2,
                       2 * t + p * casadi.sin(x[1] - t**2))
    return casadi.Function("exact", [t, x, p], [f])


@needs_cc
def test_rodas4_converges_with_order_four(cache):
    from dynagen.backends.rodas import compile_rodas

    integ = compile_rodas(_exact_problem(), "order")
    grid = np.array([0.0, 2.0])
    exact = np.array([np.exp(-2.0) * np.cos(2.0), 4.0])
    errs = []
    for h in (0.1, 0.05, 0.025, 0.0125):
        y, stats = integ.integrate([1.0, 0.0], [1.0], grid, adaptive=False, h0=h)
        assert stats["nsteps"] == round(2.0 / h)
        errs.append(np.abs(y[-1] - exact).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.8) & (orders < 4.3)), orders
    assert errs[-1] < 1e-10


@needs_cc
def test_rodas4_adaptive_meets_its_tolerance_and_hits_the_grid(cache):
    from dynagen.backends.rodas import compile_rodas

    integ = compile_rodas(_exact_problem(), "order")
    grid = np.linspace(0.0, 2.0, 41)
    y, stats = integ.integrate([1.0, 0.0], [1.0], grid, rtol=1e-9, atol=1e-11)
    exact = np.column_stack([np.exp(-grid) * np.cos(grid), grid**2])
    assert np.abs(y - exact).max() < 1e-8
    assert stats["nsteps"] < 400


@needs_cc
def test_rodas4_is_l_stable(cache):
    """y' = lam (y - cos t) - sin t, lam = -1e6: the stiff transient is damped in one step of h |lam| = 1e5."""
    from dynagen.backends.rodas import compile_rodas

    t, x, p = casadi.SX.sym("t"), casadi.SX.sym("x", 1), casadi.SX.sym("p", 1)
    fn = casadi.Function("pr", [t, x, p], [p * (x - casadi.cos(t)) - casadi.sin(t)])
    integ = compile_rodas(fn, "prothero_robinson")
    grid = np.array([0.0, 0.1])
    y, _ = integ.integrate([2.0], [-1e6], grid, adaptive=False, h0=0.1)
    # The exact solution is cos t + exp(lam t): at t = 0.1 that is cos(0.1) to machine precision.
    assert abs(y[-1, 0] - np.cos(0.1)) < 1e-3
    grid = np.linspace(0.0, 5.0, 51)
    y, stats = integ.integrate([2.0], [-1e6], grid, rtol=1e-8, atol=1e-10)
    # Stiff accuracy lets the steps grow far past the output spacing: the step ends are exact ...
    assert abs(y[-1, 0] - np.cos(5.0)) < 1e-8
    assert stats["nsteps"] < 200
    # ... the order-3 continuous extension between them is not error-controlled; hmax bounds it.
    y, stats = integ.integrate([2.0], [-1e6], grid, rtol=1e-8, atol=1e-10, hmax=0.05)
    assert np.abs(y[1:, 0] - np.cos(grid[1:])).max() < 1e-5


@needs_cc
def test_rodas_errors_name_the_time_and_cause(cache):
    from dynagen.backends.rodas import RodasError, compile_rodas

    t, x, p = casadi.SX.sym("t"), casadi.SX.sym("x", 1), casadi.SX.sym("p", 1)
    integ = compile_rodas(casadi.Function("blowup", [t, x, p], [p * x**2]), "blowup")
    with pytest.raises(RodasError, match=r"stopped at t = 0\.9\d*.*(max_state|step size)"):
        integ.integrate([1.0], [1.0], np.linspace(0, 2, 21), max_state=1e6)  # x = 1/(1 - t)
    with pytest.raises(ValueError, match="x0 must have 1 entries"):
        integ.integrate([1.0, 2.0], [1.0], [0, 1])
    with pytest.raises(ValueError, match="increasing grid"):
        integ.integrate([1.0], [1.0], [1.0, 0.0])
    with pytest.raises(ValueError, match="atol > 0"):
        integ.integrate([1.0], [1.0], [0.0, 1.0], atol=-1.0)


@needs_cc
def test_rodas_library_is_cached_and_refused_when_stale(cache):
    from dynagen.backends.rodas import compile_rodas

    a = compile_rodas(_exact_problem(), "cached")
    b = compile_rodas(_exact_problem(), "cached")
    assert a.path == b.path
    meta = a.path.with_suffix(".json")
    data = json.loads(meta.read_text())
    data["source_hash"] = "0" * 64
    meta.write_text(json.dumps(data))
    with pytest.raises(StaleLibraryError, match="stale"):
        compile_rodas(_exact_problem(), "cached")


def test_rodas_without_a_compiler_falls_back_with_a_warning(cache, monkeypatch):
    from dynagen.backends import compiled
    from dynagen.simulate import simulate

    monkeypatch.setattr(compiled, "find_compiler", lambda: None)
    plant = _oscillator()
    t = np.linspace(0, 1, 11)
    with pytest.warns(CompilerMissingWarning):
        r = simulate(plant, [1.0, 0.0], t, backend="rodas", rtol=1e-10, atol=1e-12)
    assert r.backend == "casadi"
    np.testing.assert_allclose(r.x[:, 0], np.cos(t), atol=1e-8)


def _oscillator():
    from dynagen.simulate import Plant

    x, u, p = casadi.SX.sym("x", 2), casadi.SX.sym("u", 1), casadi.SX.sym("p", 1)
    f = casadi.Function("osc", [x, u, p], [casadi.vertcat(x[1], -p[0] * x[0] + u)])
    return Plant("oscillator", 2, 1, None, f, np.array([1.0]))


def _delta_workload(T):
    from dynagen.course.slides import slide_figure_eight
    from dynagen.systems import delta as dc
    from dynagen.systems.delta import DeltaRobot
    from dynagen.simulate import Plant

    ref = dc.JointReference(slide_figure_eight(), T)
    ctrl = dc.AdaptiveBackstepping(ref)
    plant = Plant.from_model(DeltaRobot())
    q0, _, _ = ref.joint(np.zeros(1))
    return plant, ctrl, np.concatenate([q0[0] + 0.01, np.zeros(3)])


@needs_cc
def test_rodas_and_error_coordinates_match_solve_ivp_on_the_stiff_delta_loop(cache):
    """Adaptive backstepping (Lambda = 400) on the figure-eight, against a tight Radau run of the numpy plant."""
    from dynagen.simulate import simulate

    plant, ctrl, x0 = _delta_workload(0.3)
    t = np.linspace(0.0, 0.3, 61)
    base = simulate(plant, x0, t, ctrl, backend="scipy", method="Radau", rtol=1e-10, atol=1e-12)
    runs = [simulate(plant, x0, t, ctrl, backend="rodas", rtol=1e-9, atol=1e-11),
            simulate(plant, x0, t, ctrl, backend="rodas", coordinates="error", rtol=1e-7, atol=1e-11),
            simulate(plant, x0, t, ctrl, backend="casadi", coordinates="error", rtol=1e-8, atol=1e-11)]
    for r in runs:
        np.testing.assert_allclose(r.x, base.x, atol=1e-7)
        np.testing.assert_allclose(r.z, base.z, atol=1e-9)
    assert runs[0].backend == runs[1].backend == "rodas"


@needs_cc
def test_workload_tolerances_meet_the_accuracy_criterion(cache):
    """The benchmark's settings (error coordinates, q to 1e-7 rad) stay within 1e-6 rad of a tight run."""
    from dynagen.simulate import simulate

    T = 4.0
    plant, ctrl, x0 = _delta_workload(T)
    t = np.linspace(0.0, T, 401)
    tight = simulate(plant, x0, t, ctrl, backend="casadi", rtol=1e-11, atol=1e-13)
    atol = np.r_[[1e-7] * 3, [1e-5] * 3, [1e-6] * 3]
    r = simulate(plant, x0, t, ctrl, backend="rodas", coordinates="error", rtol=1e-3, atol=atol)
    assert np.abs(r.x[:, :3] - tight.x[:, :3]).max() <= 1e-6


@needs_cc
def test_rodas_ballplate_afl_matches_cvodes(cache):
    """The ball and plate under AFL (plant coordinates, no reference state): RODAS4 against CVODES."""
    from dynagen.course.slides import circle_reference
    from dynagen.simulate import simulate, track
    from dynagen.systems import ballplate as bp

    t = np.linspace(0.0, 3.0, 301)
    plant, ctrl = bp.BallPlate().plant(), bp.BallPlateAFL(circle_reference())
    run = track(plant, ctrl, t, rtol=1e-11, atol=1e-13)
    r = simulate(plant, run.x[0], t, ctrl, backend="rodas", rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r.x, run.x, atol=1e-7)
    with pytest.raises(ValueError, match="no reference state"):
        simulate(plant, run.x[0], t, ctrl, backend="rodas", coordinates="error")


def test_simulate_refuses_options_a_backend_cannot_honour():
    from dynagen.simulate import simulate

    plant, t = _oscillator(), np.linspace(0, 1, 5)
    with pytest.raises(ValueError, match="per-state atol .* needs backend='rodas'"):
        simulate(plant, [1.0, 0.0], t, backend="casadi", atol=[1e-9, 1e-9])
    with pytest.raises(ValueError, match="coordinates='error' needs a CasADi-traced loop"):
        simulate(plant, [1.0, 0.0], t, backend="scipy", coordinates="error")
    with pytest.raises(ValueError, match="coordinates must be"):
        simulate(plant, [1.0, 0.0], t, coordinates="joint")
    with pytest.raises(ValueError, match="no reference state"):
        simulate(plant, [1.0, 0.0], t, backend="casadi", coordinates="error")


@needs_cc
def test_rodas_per_state_atol_must_match_the_state(cache):
    from dynagen.simulate import simulate

    with pytest.raises(ValueError, match="needs 2 entries"):
        simulate(_oscillator(), [1.0, 0.0], np.linspace(0, 1, 5), backend="rodas", atol=[1e-9, 1e-9, 1e-9])


@needs_cc
def test_rodas_batch_runs_equal_single_runs(cache):
    from dynagen.backends.rodas import compile_rodas

    integ = compile_rodas(_exact_problem(), "batch")
    grid = np.linspace(0.0, 1.0, 11)
    p = np.array([[0.0], [0.5], [1.0], [2.0], [-1.0]])
    x0 = np.array([1.0, 0.0])
    out, ok, stats = integ.integrate_batch(x0, p, grid, threads=2, rtol=1e-9, atol=1e-11)
    assert ok.all()
    for k in range(p.shape[0]):
        single, _ = integ.integrate(x0, p[k], grid, rtol=1e-9, atol=1e-11)
        np.testing.assert_array_equal(out[k], single)
    # The second run starts off x2 = t^2, where p = 1e9 drives x1 past max_state at once.
    bad, ok, stats = integ.integrate_batch([[1.0, 0.0], [1.0, 1.0]], [[1.0], [1e9]], grid, threads=2, rtol=1e-9,
                                           atol=1e-11, max_state=10.0)
    assert ok.tolist() == [True, False] and np.isnan(bad[1]).all() and "stopped" in stats[1]["error"]


@needs_cc
def test_rodas_library_follows_the_plant_not_its_name(cache):
    """One controller, two plants of one name (and one dynamics name, sizes, parameter count) but other
    equations: the RODAS4 library kept on the controller is the plant's own, so each run has its analytic
    solution (x'' = -x: cos t; x'' = -x - x': e^(-t/2) (cos wt + sin wt / (2 w)), w = sqrt(3)/2)."""
    from dynagen.control import ZeroInput
    from dynagen.simulate import Plant, simulate

    x, u, p = casadi.SX.sym("x", 2), casadi.SX.sym("u", 1), casadi.SX.sym("p", 1)
    damped = Plant("oscillator", 2, 1, None,
                   casadi.Function("osc", [x, u, p], [casadi.vertcat(x[1], -p[0] * x[0] - x[1] + u)]),
                   np.array([1.0]))
    ctrl, t = ZeroInput(2, 1), np.linspace(0, 5, 51)
    a = simulate(_oscillator(), [1.0, 0.0], t, ctrl, backend="rodas", rtol=1e-10, atol=1e-12)
    b = simulate(damped, [1.0, 0.0], t, ctrl, backend="rodas", rtol=1e-10, atol=1e-12)
    w = np.sqrt(3) / 2
    np.testing.assert_allclose(a.x[:, 0], np.cos(t), atol=1e-8)
    np.testing.assert_allclose(b.x[:, 0], np.exp(-t / 2) * (np.cos(w * t) + np.sin(w * t) / (2 * w)), atol=1e-8)


@needs_cc
def test_rodas_batch_equals_single_runs_and_cvodes(cache):
    """simulate_batch on RODAS4 (error coordinates, parameter draws): each run is the single run's C code, so
    the same numbers bit for bit (state, estimates and input); against a tight mapped-CVODES batch of the same
    draws, the independent route, within the tolerance's reach."""
    from dynagen.simulate import simulate, simulate_batch

    plant, ctrl, x0 = _delta_workload(0.5)
    t = np.linspace(0.0, 0.5, 51)
    P = np.tile(plant.params, (3, 1))
    P[1, plant.model.index("m_n")] *= 1.2
    P[2, plant.model.index("m_c")] *= 0.8
    x0s = np.tile(x0, (3, 1))
    x0s[2, :3] -= 0.005
    b = simulate_batch(plant, x0s, t, ctrl, params=P, backend="rodas", coordinates="error", rtol=1e-8, atol=1e-10,
                       threads=2)
    assert b.backend == "rodas" and b.ok.all() and b.u.shape == (3, 51, 3)
    for k in range(3):
        one = simulate(plant.model.with_params(P[k]), x0s[k], t, ctrl, backend="rodas", coordinates="error",
                       rtol=1e-8, atol=1e-10)
        np.testing.assert_array_equal(b.x[k], one.x)
        np.testing.assert_array_equal(b.z[k], one.z)
        np.testing.assert_array_equal(b.u[k], one.u)
    ref = simulate_batch(plant, x0s, t, ctrl, params=P, rtol=1e-11, atol=1e-13)
    assert ref.backend == "casadi" and ref.u is None
    np.testing.assert_allclose(b.x, ref.x, rtol=0, atol=1e-7)
    np.testing.assert_allclose(b.z, ref.z, rtol=0, atol=1e-8)


@needs_cc
def test_rodas_batch_marks_a_diverging_run(cache):
    """A run whose plant blows up (a negative-stiffness oscillator) is marked in ok and holds NaN; the other
    runs are untouched."""
    from dynagen.simulate import simulate_batch

    t = np.linspace(0.0, 5.0, 51)
    b = simulate_batch(_oscillator(), [1.0, 0.0], t, params=[[1.0], [-25.0]], backend="rodas", rtol=1e-10,
                       atol=1e-12, max_state=1e3)
    assert b.ok.tolist() == [True, False]
    np.testing.assert_allclose(b.x[0, :, 0], np.cos(t), atol=1e-8)
    assert np.isnan(b.x[1]).all() and np.isnan(b.u[1]).all()


def test_batch_refuses_options_a_backend_cannot_honour():
    from dynagen.simulate import simulate_batch

    plant, t = _oscillator(), np.linspace(0, 1, 5)
    with pytest.raises(ValueError, match="coordinates='error' in a batch needs backend='rodas'"):
        simulate_batch(plant, [1.0, 0.0], t, coordinates="error")
    with pytest.raises(ValueError, match="backend must be 'casadi', 'compiled' or 'rodas' for a batch, got 'scipy'"):
        simulate_batch(plant, [1.0, 0.0], t, backend="scipy")
    with pytest.raises(ValueError, match="per-state atol"):
        simulate_batch(plant, [1.0, 0.0], t, atol=[1e-9, 1e-9])
    with pytest.raises(ValueError, match="threads must be >= 1"):
        simulate_batch(plant, [1.0, 0.0], t, threads=0)


@needs_cc
def test_rodas_outputs_refuse_what_they_cannot_compute(cache):
    from dynagen.backends.rodas import compile_rodas

    integ = compile_rodas(_exact_problem(), "no_outputs")
    with pytest.raises(AttributeError, match="without an output function"):
        integ.outputs([0.0, 1.0], np.zeros((2, 2)), [1.0])
    t, x, p = casadi.SX.sym("t"), casadi.SX.sym("x", 3), casadi.SX.sym("p", 1)
    with pytest.raises(ValueError, match="outputs must take the ode's"):
        compile_rodas(_exact_problem(), "bad_outputs", outputs=casadi.Function("y", [t, x, p], [x]))
    t2, x2 = casadi.SX.sym("t"), casadi.SX.sym("x", 2)
    with_y = compile_rodas(_exact_problem(), "outputs", outputs=casadi.Function("y", [t2, x2, p], [x2 * t2, p + t2]))
    y = with_y.outputs([0.5, 2.0], [[1.0, 2.0], [3.0, 4.0]], [7.0], threads=2)
    np.testing.assert_array_equal(y, [[0.5, 1.0, 7.5], [6.0, 8.0, 9.0]])
    with pytest.raises(ValueError, match=r"outputs takes t \(N,\), x \(N, 2\)"):
        with_y.outputs([0.5, 2.0], [[1.0, 2.0]], [7.0])
