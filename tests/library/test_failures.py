"""Nothing silently wrong: a changed setting, a bad parameter, a diverging loop each get a clear error or the
right answer (dynagen.control, dynagen.simulate).

Every check has an independent answer: the textbook formula of the law, a freshly built controller, the
other wiring of the same ideal loop, the generated ``check_params``, and the analytic solution of a linear
loop for the time at which it passes ``max_state``.
"""

from __future__ import annotations

import dataclasses
import re
import time

import casadi
import numpy as np
import pytest
from scipy.optimize import brentq

from dynagen.backends.compiled import find_compiler
from dynagen.control import Controller, SettingsFixedError
from dynagen.simulate import Plant, SimulationError, simulate, simulate_batch

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DYNAGEN_CACHE", str(tmp_path))
    return tmp_path


# ---------------------------------------------------------------------------------------------- settings
def test_a_changed_gain_is_refused_and_replace_builds_the_changed_law():
    """PD + gravity with g = 0 is tau = K_P e + K_D e' (eq. 4): after a run, ``ctrl.kp = 2 * ctrl.kp`` used to
    be ignored by the law traced before; now it is refused, and replace() gives 2 K_P exactly."""
    from dynagen.course.slides import slide_figure_eight
    from dynagen.systems.delta import DeltaRobot, JointReference, PDGravity

    robot = DeltaRobot()
    ref = JointReference(slide_figure_eight(), 1.0)
    pd = PDGravity(ref, model=robot.with_params(g=0.0))  # G = 0: the law is the PD part alone
    t = 0.37
    q_d, dq_d, _ = (a[0] for a in ref.joint([t]))
    x = np.concatenate([q_d + [0.01, -0.02, 0.03], dq_d + [0.1, 0.2, -0.3]])
    np.testing.assert_allclose(pd.output(t, x), 1500 * (q_d - x[:3]) + 60 * (dq_d - x[3:]), rtol=1e-12)
    with pytest.raises(SettingsFixedError, match=r"'kp' cannot be set.*replace\(kp=\.\.\.\)"):
        pd.kp = 2 * pd.kp
    with pytest.raises(ValueError, match="read-only"):
        pd.kp[0, 0] = 3000.0  # an in-place edit of the gain array
    with pytest.raises(SettingsFixedError):
        del pd.kd
    stiffer = pd.replace(kp=3000.0)
    assert type(stiffer) is PDGravity and stiffer.settings["kp"] == 3000.0 and stiffer.settings["kd"] == 60.0
    np.testing.assert_allclose(stiffer.output(t, x), 3000 * (q_d - x[:3]) + 60 * (dq_d - x[3:]), rtol=1e-12)
    np.testing.assert_allclose(pd.output(t, x), 1500 * (q_d - x[:3]) + 60 * (dq_d - x[3:]), rtol=1e-12)
    with pytest.raises(TypeError, match=r"no setting\(s\) \['gain'\].*'kp', 'kd'"):
        pd.replace(gain=1.0)
    # The derived quantities are rebuilt too: the adaptive law's R^-1 follows a replaced R.
    from dynagen.systems.delta import AdaptiveBackstepping

    ab = AdaptiveBackstepping(ref, R=30.0)
    np.testing.assert_allclose(ab.replace(R=60.0).Rinv, np.eye(3) / 60.0, rtol=1e-15)


def test_replaced_controller_runs_like_a_fresh_one_on_every_backend(cache):
    """A run after replace() equals the run of a controller built with those settings, bit for bit (the
    graph, and the compiled library, are the fresh controller's); and differs from the old gain's."""
    from dynagen.course.slides import slide_circle
    from dynagen.systems.delta import DeltaRobot, JointReference, PDGravity

    robot = DeltaRobot()
    ref = JointReference(slide_circle(), 0.3)
    t = np.linspace(0.0, 0.3, 31)
    ctrl = PDGravity(ref)
    backends = ["casadi", "scipy"] + (["rodas"] if find_compiler() else [])
    for backend in backends:
        kw = dict(backend=backend, rtol=1e-9, atol=1e-11)
        first = simulate(robot, ctrl.start_state(0.0, robot) + [0.01, 0, 0, 0, 0, 0], t, ctrl, **kw)
        changed = ctrl.replace(kp=3000.0)
        fresh = PDGravity(ref, kp=3000.0)
        a = simulate(robot, first.x[0], t, changed, **kw)
        b = simulate(robot, first.x[0], t, fresh, **kw)
        np.testing.assert_array_equal(a.x, b.x)
        assert np.abs(a.x - first.x).max() > 1e-4, backend


def _ballplate_law(wiring):
    from dynagen.course.slides import circle_reference
    from dynagen.systems.ballplate import BallPlateAFL

    return BallPlateAFL(circle_reference(), wiring=wiring)


@pytest.mark.parametrize("backend", ["casadi", pytest.param("rodas", marks=needs_cc)])
def test_one_ballplate_controller_on_torque_and_acceleration_plants(cache, backend):
    """Wiring ``"torque"`` on the torque plant and ``"acceleration"`` on the acceleration plant of eq. (13) are
    the same ideal loop (plate_torque inverts plate_acceleration). A controller whose wiring is changed after
    a run must give a fresh controller's trajectory on each plant, not the traced law (or the compiled
    RODAS4 library) of its first wiring."""
    import warnings

    from dynagen.systems.ballplate import BallPlate

    model = BallPlate()
    torque_plant, accel_plant = model.plant("forward_dynamics"), model.plant("forward_dynamics_accel")
    t = np.linspace(0.0, 2.0, 201)
    x0 = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.05, 0.0, 0.0])
    kw = dict(backend=backend, rtol=1e-10, atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the review's floor warning, if any, is not what this test is about
        ctrl = _ballplate_law("torque")
        on_torque = simulate(torque_plant, x0, t, ctrl, **kw)
        with pytest.raises(SettingsFixedError, match=r"replace\(wiring=\.\.\.\)"):
            ctrl.wiring = "acceleration"
        accel = ctrl.replace(wiring="acceleration")
        on_accel = simulate(accel_plant, x0, t, accel, **kw)
        fresh = simulate(accel_plant, x0, t, _ballplate_law("acceleration"), **kw)
        np.testing.assert_array_equal(on_accel.x, fresh.x)
        # The same controller object on the other plant again: its own law, not a library kept for the first.
        again = simulate(torque_plant, x0, t, ctrl, **kw)
        np.testing.assert_array_equal(again.x, on_torque.x)
    # The independent answer: the two wirings realise one loop, so the ball follows the same trajectory.
    np.testing.assert_allclose(on_accel.x, on_torque.x, atol=1e-7)
    assert np.abs(on_accel.u - on_torque.u).max() > 1e-3  # torques and accelerations: different inputs


def test_a_law_without_its_own_constructor_is_fixed_too():
    class Gain(Controller):
        nx, nu, name = 2, 1, "gain"

        def symbolic(self, t, x, z):
            return -x[0], None

    law = Gain()
    with pytest.raises(SettingsFixedError, match=r"a new Gain\(\.\.\.\)"):
        law.nu = 2
    assert law.settings == {} and isinstance(law.replace(), Gain)


# ---------------------------------------------------------------------------------------------- parameters
def test_batch_parameters_are_validated_before_anything_is_integrated(monkeypatch):
    """A negative mass in run 2 of a batch: the generated check_params names the parameter, the batch the run,
    and no integrator is built (it used to integrate it and report ok = True)."""
    import importlib

    from dynagen.systems.ballplate import BallPlate

    model = BallPlate()
    plant = model.plant()
    P = np.tile(model.params, (4, 1))
    P[2, model.index("m")] = -0.01

    def never(*args, **kwargs):
        raise AssertionError("an integrator was built for a batch with invalid parameters")

    # The CVODES runner (the default backend's) builds its loop through this name.
    monkeypatch.setattr(importlib.import_module("dynagen.backends.cvodes"), "closed_loop_dae", never)
    with pytest.raises(ValueError, match=r"run 2 .*parameter m must be > 0"):
        simulate_batch(plant, np.zeros(8), np.linspace(0, 1, 11), params=P)
    with pytest.raises(ValueError, match=r"takes 6 parameters per run"):
        simulate_batch(plant, np.zeros(8), np.linspace(0, 1, 11), params=P[:, :5])


def test_a_plant_with_invalid_parameters_cannot_be_built():
    """The plant's parameters go through model.check_params when it is built, and stay read-only, so that
    simulate never sees a negative mass."""
    from dynagen.systems.ballplate import BallPlate

    model = BallPlate()
    plant = model.plant()
    bad = np.array(model.params)
    bad[model.index("I_p")] = -0.175
    with pytest.raises(ValueError, match="parameter I_p must be > 0"):
        dataclasses.replace(plant, params=bad)
    with pytest.raises(ValueError, match="parameter I_p must be > 0"):
        Plant(plant.name, plant.nx, plant.nu, plant.f_numpy, plant.f_casadi, bad, model=model)
    with pytest.raises(ValueError, match="params must be finite"):
        dataclasses.replace(plant, params=np.full(6, np.nan))
    with pytest.raises(ValueError, match="read-only"):
        plant.params[0] = -1.0
    mine = np.array(model.params)
    built = dataclasses.replace(plant, params=mine)
    mine[0] = -1.0  # the caller's array is copied, not shared
    assert built.params[0] == model.params[0]


# ---------------------------------------------------------------------------------------------- divergence
def _linear_plant():
    """x'' = -k x + u (no model: no parameter checks)."""
    x, u, p = casadi.SX.sym("x", 2), casadi.SX.sym("u", 1), casadi.SX.sym("p", 1)
    f = casadi.Function("osc", [x, u, p], [casadi.vertcat(x[1], -p[0] * x[0] + u[0])])
    return Plant("osc", 2, 1, lambda xx, uu, pp: np.array([xx[1], -pp[0] * xx[0] + uu[0]]), f, np.array([4.0]))


class PositiveFeedback(Controller):
    """u = +50 x': x'' - 50 x' + 4 x = 0, unstable (roots 49.92 and 0.080 1/s)."""

    nx, nu, name = 2, 1, "positive_feedback"

    def symbolic(self, t, x, z):
        return 50 * x[1], None


def _crossing(limit):
    """The time at which |x'| (the larger entry) first reaches ``limit``, from x(0) = 1, x'(0) = 0."""
    s1, s2 = np.roots([1.0, -50.0, 4.0])
    c1 = -s2 / (s1 - s2)
    c2 = 1 - c1

    def speed(tt):
        return abs(c1 * s1 * np.exp(s1 * tt) + c2 * s2 * np.exp(s2 * tt)) - limit

    return brentq(speed, 0.0, 1.0, xtol=1e-14)


@pytest.mark.parametrize("backend", ["casadi", "scipy", pytest.param("compiled", marks=needs_cc),
                                     pytest.param("rodas", marks=needs_cc)])
def test_a_diverging_loop_stops_where_it_passes_max_state(cache, backend):
    """Over 20 s the state overflows (exp(49.9 t)): every backend must stop where |x'| passes max_state, at the
    analytic time, within seconds, naming the time and the state. CVODES used to name t = 14.19 s, where the
    state became infinite, after integrating the blow-up."""
    t = np.linspace(0.0, 20.0, 2001)  # 10 ms output grid
    t_cross = _crossing(1e6)
    k = int(np.searchsorted(t, t_cross))  # the output interval (t[k-1], t[k]] holds the crossing
    start = time.perf_counter()
    with pytest.raises(SimulationError) as err:
        simulate(_linear_plant(), [1.0, 0.0], t, PositiveFeedback(), backend=backend, max_state=1e6)
    wall = time.perf_counter() - start
    message = str(err.value)
    reported = float(re.search(r"t = ([0-9.e+-]+) s", message).group(1))
    assert t_cross - 1e-4 <= reported <= t[k], (reported, t_cross, message)
    if backend != "scipy":  # the scipy backend sees it at its next right-hand side evaluation
        assert abs(reported - t_cross) < 1e-3, (reported, t_cross, message)
    assert re.search(r"in x\[1\]", message), message  # the velocity is the entry that blew up
    assert wall < 10.0, (wall, message)


def test_scipy_right_hand_side_exceptions_become_simulation_errors():
    """An exception raised while the right-hand side is evaluated (here by the law at t > 0.0102 s) becomes a
    SimulationError naming the time and the state, with the original as its cause; positive rate feedback that
    drives the Delta out of its reach makes the generated code return NaN (out of its domain), which is named
    the same way, within a bounded time."""
    from dynagen.course.slides import REST_POINT
    from dynagen.systems.delta import DeltaRobot, rest_state

    robot = DeltaRobot()

    def law(tk, x):
        if tk > 0.0102:
            raise ZeroDivisionError("float division by zero")
        return np.zeros(3)

    x0 = rest_state(robot, REST_POINT)
    with pytest.raises(SimulationError, match=r"right-hand side failed at t = [0-9.]+ s .*ZeroDivisionError") as err:
        simulate(robot, x0, np.linspace(0, 5, 501), law, backend="scipy")
    assert isinstance(err.value.__cause__, ZeroDivisionError)
    # The time named is the one the solver evaluated the law at: just past where the law starts to raise.
    t_named = float(re.search(r"at t = ([0-9.]+) s", str(err.value)).group(1))
    assert 0.0102 < t_named < 0.02
    from dynagen.control import FunctionController

    ctrl = FunctionController(lambda tk, x: 5.0 * x[3:6] + 0 * tk, 6, 3, name="positive_rate")
    start = time.perf_counter()
    with pytest.raises(SimulationError, match=r"right-hand side became non-finite at t = 0\.01\d* s"):
        simulate(robot, x0, np.linspace(0, 5, 501), ctrl, backend="scipy")
    assert time.perf_counter() - start < 10.0
