"""The simulator: backends agree with a known solution, and divergence is reported with its time."""

from __future__ import annotations

import casadi
import numpy as np
import pytest

from dynagen.control import Controller, FunctionController
from dynagen.simulate import Plant, SimulationError, simulate


def oscillator(k=4.0):
    """x'' = -k x + u: known solution x = cos(sqrt(k) t) for u = 0."""
    x = casadi.SX.sym("x", 2)
    u = casadi.SX.sym("u", 1)
    p = casadi.SX.sym("p", 1)
    f = casadi.Function("osc", [x, u, p], [casadi.vertcat(x[1], -p[0] * x[0] + u[0])])

    def f_np(xx, uu, pp):
        return np.array([xx[1], -pp[0] * xx[0] + uu[0]])

    return Plant("osc", 2, 1, f_np, f, np.array([k]))


@pytest.mark.parametrize("backend", ["casadi", "scipy"])
def test_open_loop_matches_analytic_solution(backend):
    t = np.linspace(0, 5, 101)
    r = simulate(oscillator(), [1.0, 0.0], t, backend=backend, rtol=1e-11, atol=1e-13, method="DOP853")
    np.testing.assert_allclose(r.x[:, 0], np.cos(2 * t), atol=1e-8)
    assert r.u.shape == (101, 1) and np.all(r.u == 0)


class Damper(Controller):
    """u = -c x': the closed loop x'' + c x' + k x = 0."""

    nx, nu, name = 2, 1, "damper"

    def __init__(self, c):
        self.c = c

    def symbolic(self, t, x, z):
        return -self.c * x[1], None


class Integrator(Controller):
    """A controller with internal state z' = x, u = -z (tests the augmented state)."""

    nx, nu, nz, name = 2, 1, 1, "integral"

    def symbolic(self, t, x, z):
        return -z[0], x[0]


@pytest.mark.parametrize("backend", ["casadi", "scipy"])
def test_closed_loop_decay_rate(backend):
    """x'' + 2 x' + 4 x = 0 decays like exp(-t): the envelope ratio over 3 s is e^-3."""
    t = np.linspace(0, 6, 601)
    r = simulate(oscillator(), [1.0, 0.0], t, Damper(2.0), backend=backend, rtol=1e-10, atol=1e-12)
    w = np.sqrt(3.0)
    exact = np.exp(-t) * (np.cos(w * t) + np.sin(w * t) / w)
    np.testing.assert_allclose(r.x[:, 0], exact, atol=1e-7)
    np.testing.assert_allclose(r.u[:, 0], -2.0 * r.x[:, 1], atol=1e-12)


def test_controller_state_backends_agree():
    t = np.linspace(0, 3, 61)
    a = simulate(oscillator(), [1.0, 0.0], t, Integrator(), backend="casadi", rtol=1e-10, atol=1e-12)
    b = simulate(oscillator(), [1.0, 0.0], t, Integrator(), backend="scipy", rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a.x, b.x, atol=1e-7)
    np.testing.assert_allclose(a.z, b.z, atol=1e-7)
    assert a.z.shape == (61, 1)


def test_plain_callable_controller_on_scipy():
    t = np.linspace(0, 6, 61)
    r = simulate(oscillator(), [1.0, 0.0], t, lambda tk, x: [-2.0 * x[1]], backend="scipy", rtol=1e-10, atol=1e-12)
    assert abs(r.x[-1, 0]) < 0.01
    with pytest.raises(TypeError, match="casadi backend needs a dynagen.control.Controller"):
        simulate(oscillator(), [1.0, 0.0], t, lambda tk, x: [0.0], backend="casadi")
    ctrl = FunctionController(lambda tk, x: -2.0 * x[1], 2, 1)
    r2 = simulate(oscillator(), [1.0, 0.0], t, ctrl, backend="casadi", rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(r2.x, r.x, atol=1e-6)


class Unstable(Controller):
    """u = +50 x': negative damping, the state grows like exp(25 t)."""

    nx, nu, name = 2, 1, "unstable"

    def symbolic(self, t, x, z):
        return 50 * x[1], None


@pytest.mark.parametrize("backend", ["casadi", "scipy"])
def test_exploding_state_is_refused_with_its_time(backend):
    """x'' - 50 x' + 4 x = 0 from (1, 0): |x'| passes 1e6 where the analytic solution says."""
    import re

    t = np.linspace(0, 2, 2001)
    with pytest.raises(SimulationError, match=r"diverged at t = ") as err:
        simulate(oscillator(), [1.0, 0.0], t, Unstable(), backend=backend, max_state=1e6)
    s1, s2 = np.roots([1.0, -50.0, 4.0])
    c1 = -s2 / (s1 - s2)  # x(0) = 1, x'(0) = 0
    c2 = 1 - c1
    tt = np.linspace(0, 1, 1_000_001)
    speed = np.abs(c1 * s1 * np.exp(s1 * tt) + c2 * s2 * np.exp(s2 * tt))
    t_cross = tt[np.argmax(speed > 1e6)]
    reported = float(re.search(r"t = ([0-9.e+-]+) s", str(err.value)).group(1))
    # The scipy backend sees it inside a step, the casadi one on the next output sample (1 ms grid).
    assert t_cross - 0.002 <= reported <= t_cross + 0.002, (reported, t_cross)


class NaNLaw(Controller):
    """u = log(x - 0.5): NaN once x drops below 0.5 (at t = pi/6 for x = cos 2t)."""

    nx, nu, name = 2, 1, "nan"

    def symbolic(self, t, x, z):
        return casadi.if_else(t > 0.6, casadi.log(-1 - x[0] * 0), 0), None


@pytest.mark.parametrize("backend", ["casadi", "scipy"])
def test_nan_state_is_refused_with_its_time(backend):
    t = np.linspace(0, 1, 101)
    with pytest.raises(SimulationError, match=r"t = 0\.6"):
        simulate(oscillator(), [1.0, 0.0], t, NaNLaw(), backend=backend)


def test_bad_arguments():
    with pytest.raises(ValueError, match="x0 must have 2 entries"):
        simulate(oscillator(), [1.0], [0, 1])
    with pytest.raises(ValueError, match="increasing"):
        simulate(oscillator(), [1.0, 0.0], [1, 0])
    with pytest.raises(ValueError, match="backend must be"):
        simulate(oscillator(), [1.0, 0.0], [0, 1], backend="euler")


def test_batch_matches_analytic_solutions_per_parameter():
    """One mapped CVODES call over 7 stiffnesses: x = cos(sqrt(k) t) for each."""
    from dynagen.simulate import simulate_batch

    t = np.linspace(0, 3, 31)
    k = np.linspace(1, 9, 7)[:, None]
    for chunk in (None, 3):
        r = simulate_batch(oscillator(), [1.0, 0.0], t, params=k, rtol=1e-11, atol=1e-13, chunk=chunk)
        assert r.x.shape == (7, 31, 2) and r.ok.all()
        np.testing.assert_allclose(r.x[:, :, 0], np.cos(np.sqrt(k) * t), atol=1e-8)


def test_batch_marks_diverging_runs_instead_of_dropping_them():
    from dynagen.simulate import simulate_batch

    t = np.linspace(0, 3, 31)
    k = np.array([[4.0], [-400.0], [1.0]])  # k < 0: x grows like exp(20 t), past 1e6 before 1 s
    r = simulate_batch(oscillator(), [1.0, 0.0], t, params=k, max_state=1e6)
    assert r.ok.tolist() == [True, False, True]
    np.testing.assert_allclose(r.x[2, :, 0], np.cos(t), atol=1e-6)
