"""The four-bar example (derivations/examples/fourbar.py) against answers derived here, independently.

* kinematics: the loop closed by ``Model.rest_state`` against the circle intersection of the open branch;
  ``dependent_rates`` against finite differences of that closed form;
* energy: T + V conserved without torque (CVODES on the CasADi plant, LSODA on the numpy plant), the loop
  still closed;
* dynamics: the reduced ``forward_dynamics`` against a Lagrange-multiplier (KKT) solve of the three free
  rods, written here in numpy from the rods' textbook energies;
* closed loop: computed torque on a constant-speed crank rotation, its error against the closed-form
  solution of e'' + K_D e' + K_P e = 0, and with +20 % masses in the controller against the forced error
  equation that predicts the persistent error;
* refusals: a configuration that does not close, a singular dPhi/dqdep, a crank angle with no closure.

Loading ``Model("fourbar")`` refuses missing or stale generated code with the command that regenerates it.
"""

from __future__ import annotations

import re

import casadi
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from dynagen.authoring import AuthoringError, System
from dynagen.laws import ComputedTorque
from dynagen.model import Model
from dynagen.simulate import simulate, track
from dynagen.trajectories import Path

OMEGA = 2 * np.pi  # reference crank speed [rad/s]: one revolution per second
KP, KD = 400.0, 28.0  # e'' + 28 e' + 400 e = 0: natural frequency 20 rad/s, damping ratio 0.7


@pytest.fixture(scope="module")
def model():
    return Model("fourbar")  # ModuleNotFoundError / StaleModelError naming `make derive` if not derived


def wrap(angle):
    """Angle difference folded into (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(angle)))


def loop_angles(theta, p):
    """(phi, psi) of the open branch: B where the circles (A, b) and (D, c) meet, left of A -> D."""
    a, b, c, d = p[:4]
    A = a * np.array([np.cos(theta), np.sin(theta)])
    r = np.array([d, 0.0]) - A
    L = np.hypot(*r)
    along = (b**2 - c**2 + L**2) / (2 * L)  # law of cosines in the triangle A D B
    B = A + (along * r + np.sqrt(b**2 - along**2) * np.array([-r[1], r[0]])) / L
    return np.arctan2(B[1] - A[1], B[0] - A[0]), np.arctan2(B[1], B[0] - d)


def assembled(theta, dtheta, p):
    """The state (theta, phi, psi, theta') on the open branch, from the closed form."""
    return np.array([theta, *loop_angles(theta, p), dtheta])


def rods(x, p):
    """The three free rods at x = (theta, phi, psi, theta'): M, h, G, Phi_q, -Phi_q' q' and q', unreduced.

    M q'' + h + G = Q + Phi_q^T lambda with crank and rocker turning about fixed pivots (m l^2 / 3), the
    coupler's centre at A + b/2 e(phi) and its own m b^2 / 12; Phi = A + b e(phi) - D - c e(psi).
    """
    theta, phi, psi, dtheta = x
    a, b, c, d, m1, m2, m3, g = p
    Phi_q = np.array([[-a * np.sin(theta), -b * np.sin(phi), c * np.sin(psi)],
                      [a * np.cos(theta), b * np.cos(phi), -c * np.cos(psi)]])
    dphi, dpsi = np.linalg.solve(Phi_q[:, 1:], -Phi_q[:, 0] * dtheta)  # Phi_q q' = 0
    k = m2 * a * b / 2  # the coupler's cross term k cos(theta - phi) theta' phi' in T
    M = np.array([[(m1 / 3 + m2) * a**2, k * np.cos(theta - phi), 0],
                  [k * np.cos(theta - phi), m2 * b**2 / 3, 0],
                  [0, 0, m3 * c**2 / 3]])
    h = np.array([k * np.sin(theta - phi) * dphi**2, -k * np.sin(theta - phi) * dtheta**2, 0])
    G = g * np.array([(m1 / 2 + m2) * a * np.cos(theta), m2 * b / 2 * np.cos(phi), m3 * c / 2 * np.cos(psi)])
    gamma = np.array([a * np.cos(theta) * dtheta**2 + b * np.cos(phi) * dphi**2 - c * np.cos(psi) * dpsi**2,
                      a * np.sin(theta) * dtheta**2 + b * np.sin(phi) * dphi**2 - c * np.sin(psi) * dpsi**2])
    return M, h, G, Phi_q, gamma, np.array([dtheta, dphi, dpsi])


def kkt(x, tau, p):
    """Accelerations (theta'', phi'', psi'') and rates (theta', phi', psi') by Lagrange multipliers."""
    M, h, G, Phi_q, gamma, dq = rods(x, p)
    K = np.block([[M, Phi_q.T], [Phi_q, np.zeros((2, 2))]])
    return np.linalg.solve(K, np.concatenate([np.array([tau, 0, 0]) - h - G, gamma]))[:3], dq


def rod_energy(x, p):
    """Kinetic and potential energy (T, V) of the three rods."""
    M, _, _, _, _, dq = rods(x, p)
    a, b, c, d, m1, m2, m3, g = p
    theta, phi, psi = x[:3]
    V = g * ((m1 / 2 + m2) * a * np.sin(theta) + m2 * b / 2 * np.sin(phi) + m3 * c / 2 * np.sin(psi))
    return dq @ M @ dq / 2, V


# ------------------------------------------------------------------ 1. kinematics
def test_rest_state_closes_the_loop_on_the_open_branch(model):
    for theta in np.linspace(-np.pi, np.pi, 12, endpoint=False) + 0.1:
        x = model.rest_state([theta])
        assert np.abs(model.numpy.constraint(x[:1], x[1:3], model.params)).max() < 1e-12  # [m]
        # Newton stops below 1e-12 m; |dPhi/dqdep^-1| < 10 /m on this linkage, so the angles agree to 1e-11.
        np.testing.assert_allclose(wrap(x[1:3] - loop_angles(theta, model.params)), 0, atol=1e-11)
        assert x[0] == theta and x[3] == 0


def test_dependent_rates_are_the_derivative_of_the_closed_form(model):
    # 5-point stencil, h = 1e-3: truncation h^4/30 |f^(5)| ~ 1e-12, rounding 1e-16 / h ~ 1e-13.
    h = 1e-3
    for theta in np.linspace(-np.pi, np.pi, 12, endpoint=False) + 0.1:
        f = [np.array(loop_angles(theta + k * h, model.params)) for k in (-2, -1, 1, 2)]
        fd = wrap(8 * (f[2] - f[1]) - (f[3] - f[0])) / (12 * h)
        x = model.rest_state([theta])
        for dtheta in (1.0, -7.5):
            np.testing.assert_allclose(model.numpy.dependent_rates(x[:1], x[1:3], [dtheta], model.params),
                                       dtheta * fd, rtol=1e-9, atol=1e-10)


# ------------------------------------------------------------------ 2. energy
@pytest.mark.parametrize("backend, rtol", [("casadi", 1e-10), ("casadi", 1e-12), ("scipy", 1e-10)])
def test_energy_is_conserved_without_torque(model, backend, rtol):
    x0 = model.rest_state([1.0])
    x0[3] = 6.0  # [rad/s]: enough to carry the crank over the top, so the run turns through every angle
    t = np.linspace(0.0, 5.0, 501)
    res = simulate(model, x0, t, backend=backend, rtol=rtol, atol=rtol / 100)
    T, V = np.array([rod_energy(x, model.params) for x in res.x]).T  # the rods' own, not the generated one
    E = T + V
    np.testing.assert_allclose(model.numpy.energy(res.x, model.params), E, rtol=1e-13, atol=1e-13 * T.max())
    th = res.x[:, 0]
    assert np.ptp(th) > 4 * np.pi and T.min() > 0
    # Only the integration error changes E: each step's local error is at most rtol of the state, so after
    # N steps |E - E0| <= N rtol T_max, and the loop residual <= N rtol (b + c) [m]. Both shrink with rtol;
    # one rod's inertia or weight 1 % wrong in the derivation drifts E by ~2e-3 T_max (tried), whatever rtol.
    steps = res.info["nsteps"] if backend == "casadi" else res.info["nfev"]  # LSODA: nfev >= steps
    assert np.abs(E - E[0]).max() < steps * rtol * T.max()
    b, c = model.param("b"), model.param("c")
    assert np.abs(model.numpy.constraint(res.x[:, :1], res.x[:, 1:3], model.params)).max() < steps * rtol * (b + c)


# ------------------------------------------------------------------ 3. dynamics against a KKT solve
def test_forward_dynamics_matches_lagrange_multipliers(model, rng):
    xs, us = casadi.SX.sym("x", 4), casadi.SX.sym("tau")
    P = casadi.DM(model.params)
    xdot = model.casadi.forward_dynamics(xs, us, P)
    # qdep'' = d/dt (J q') along the flow: J q'' + J' q' with the generated J and x'.
    ddqdep = casadi.Function("ddqdep", [xs, us], [casadi.jtimes(model.casadi.dependent_rates(
        xs[0], xs[1:3], xs[3], P), xs, xdot)])
    for theta, dtheta, tau in zip(rng.uniform(-np.pi, np.pi, 20), rng.uniform(-10, 10, 20), rng.uniform(-1, 1, 20)):
        x = assembled(theta, dtheta, model.params)
        ddq, dq = kkt(x, tau, model.params)
        f = model.numpy.forward_dynamics(x, [tau], model.params)
        scale = np.abs(ddq).max()
        np.testing.assert_allclose(f[:3], dq, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(f[3], ddq[0], rtol=1e-10, atol=1e-10 * scale)
        np.testing.assert_allclose(np.asarray(ddqdep(x, tau)).ravel(), ddq[1:], rtol=1e-10, atol=1e-10 * scale)
        np.testing.assert_allclose(model.numpy.inverse_dynamics(x[:1], x[1:3], x[3:], ddq[:1], model.params), tau,
                                   rtol=1e-10, atol=1e-12)


# ------------------------------------------------------------------ 4. closed loop
def rotation():
    return Path("crank_rotation", lambda t: OMEGA * t, "crank at constant speed, one revolution per second")


def integration_bound(res, rtol, rate):
    """Integration error of a tracking error contracting at ``rate`` [1/s]: the local errors (rtol of |x|)
    of the steps taken in the last 1/rate seconds; older ones have decayed."""
    return rtol * np.abs(res.x).max() * res.info["nsteps"] / (res.t[-1] - res.t[0]) / rate


def test_computed_torque_error_obeys_the_linear_error_equation(model):
    t = np.linspace(0.0, 3.0, 601)
    x0 = model.rest_state([0.2])  # at rest 0.2 rad ahead: e(0) = -0.2 rad, e'(0) = OMEGA
    rtol = 1e-10
    res = track(model, ComputedTorque(model, rotation(), kp=KP, kd=KD), t, x0=x0, rtol=rtol, atol=rtol / 100)
    e = -res.error[:, 0]  # e = q_d - q
    sigma, wd = KD / 2, np.sqrt(KP - KD**2 / 4)
    e0, de0 = -0.2, OMEGA
    expected = np.exp(-sigma * t) * (e0 * np.cos(wd * t) + (de0 + sigma * e0) / wd * np.sin(wd * t))
    assert res.y[-1, 0] > 3 * 2 * np.pi - 0.01  # three full turns
    # The loop is exactly linear in e; what remains is the integrator's error on theta (up to 19 rad).
    np.testing.assert_allclose(e, expected, rtol=0, atol=integration_bound(res, rtol, sigma))


def test_computed_torque_with_heavier_model_keeps_an_error(model):
    # M, C, G are linear in the masses: with 1.2x masses tau = 1.2 (M v + h), so the true error obeys
    # e'' + 1.2 K_D e' + 1.2 K_P e = 0.2 theta''_free(theta, theta'), forced by the unforced acceleration.
    wrong = model.with_params(**{m: 1.2 * model.param(m) for m in ("m1", "m2", "m3")})
    t = np.linspace(0.0, 3.0, 601)
    rtol = 1e-10
    res = track(model, ComputedTorque(wrong, rotation(), kp=KP, kd=KD), t, rtol=rtol, atol=rtol / 100)
    e = -res.error[:, 0]

    def error_equation(tk, s):
        free = kkt(assembled(OMEGA * tk - s[0], OMEGA - s[1], model.params), 0.0, model.params)[0][0]
        return [s[1], 0.2 * free - 1.2 * (KD * s[1] + KP * s[0])]

    # track starts at rest on q_d(0): e(0) = 0, e'(0) = OMEGA
    pred = solve_ivp(error_equation, (0, 3), [0.0, OMEGA], t_eval=t, method="DOP853", rtol=1e-11, atol=1e-13).y[0]
    last = t >= 2.0
    assert np.sqrt(np.mean(e[last] ** 2)) > 1e-2  # [rad]; with the exact model e(2 s) ~ e^-28 of e(0)
    np.testing.assert_allclose(e, pred, rtol=0, atol=integration_bound(res, rtol, 1.2 * KD / 2))


# ------------------------------------------------------------------ 5. refusals
def linkage(d):
    """A four-bar declared afresh with lengths (0.1, 0.3, 0.25, d) and its loop closure."""
    s = System("linkage")
    th, ph, ps = s.coordinates("theta phi psi", units="rad")
    a, b, c, dd = (s.parameter(n, v, "m") for n, v in zip("abcd", (0.1, 0.3, 0.25, d)))
    s.kinetic_energy(sum(v**2 for v in s.speeds) / 2)
    phi = [a * sp.cos(th) + b * sp.cos(ph) - c * sp.cos(ps) - dd, a * sp.sin(th) + b * sp.sin(ph) - c * sp.sin(ps)]
    return s, phi, (th, ph, ps)


def test_constraint_refuses_a_configuration_that_does_not_close():
    s, phi, (th, ph, ps) = linkage(0.3)
    with pytest.raises(AuthoringError, match="do not close") as err:
        s.constraint(phi, dependent=(ph, ps), assembled={th: 0.0, ph: 0.0, ps: 0.0})
    named = re.search(r"Phi = \[([^\]]*)\]", str(err.value)).group(1)
    np.testing.assert_allclose([float(v) for v in named.split(",")], [0.1 + 0.3 - 0.25 - 0.3, 0.0], atol=1e-15)
    closed = loop_angles(0.0, (0.1, 0.3, 0.25, 0.3))
    s.constraint(phi, dependent=(ph, ps), assembled={th: 0.0, ph: closed[0], ps: closed[1]})  # accepted


def test_constraint_refuses_a_singular_configuration():
    # d = a + b + c: at theta = 0 the chain closes stretched along OD, coupler and rocker collinear, so
    # det dPhi/dqdep = b c sin(phi - psi) = 0.
    s, phi, (th, ph, ps) = linkage(0.1 + 0.3 + 0.25)
    with pytest.raises(AuthoringError, match="singular"):
        s.constraint(phi, dependent=(ph, ps), assembled={th: 0.0, ph: 0.0, ps: np.pi})


def test_rest_state_refuses_a_crank_angle_without_closure(model):
    long = model.with_params(a=0.3)  # a + d = 0.6 > b + c = 0.55: no closure near theta = pi
    assert np.abs(long.numpy.constraint([np.pi / 2], long.rest_state([np.pi / 2])[1:3], long.params)).max() < 1e-12
    with pytest.raises(ValueError, match="does not close") as err:
        long.rest_state([np.pi])
    residual = float(re.search(r"residual stays ([0-9.e+-]+)", str(err.value)).group(1))
    # |Phi| = |A + b e(phi) - D - c e(psi)| >= |AD| - b - c = 0.05 m for every phi, psi.
    assert residual >= 0.05 / np.sqrt(2)
