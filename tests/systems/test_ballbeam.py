"""The ball and beam example (derivations/examples/ballbeam.py) against Hauser, Sastry and Kokotovic (1992).

Independent answers: M, C, G written from the Lagrangian by hand; the paper's reduced model
x' = (x2, B (x1 x4^2 - G sin x3), x4, 0) + e4 u and its published chain coordinates, b(x) and a(x);
the torque that produces theta'' = u from the theta row of Euler-Lagrange; and, in closed loop, the
theory of the approximation: the neglected terms are cubic in the state, so halving the amplitude of
the reference divides the tracking error by about 8.
"""

from __future__ import annotations

import numpy as np
import pytest

from dynagen.laws import ApproximateLinearization, chain_gains
from dynagen.model import Model
from dynagen.simulate import track
from dynagen.trajectories import sinusoids

MODEL = Model("ballbeam")
P = MODEL.params
Mb, R, Jb, J, G = (MODEL.param(n) for n in ("M", "R", "J_b", "J", "g"))
B = Mb / (Jb / R**2 + Mb)
N = MODEL.numpy


def states(rng, n):
    """Random states in dynagen's ordering x = (r, theta, r', theta')."""
    return rng.uniform([-0.5, -0.5, -1.0, -1.0], [0.5, 0.5, 1.0, 1.0], size=(n, 4))


#: The paper's state (x1, x2, x3, x4) = (r, r', theta, theta') from dynagen's (r, theta, r', theta'), and back.
TO_HSK = [0, 2, 1, 3]


def test_parameters_are_the_papers_solid_ball():
    assert Jb == pytest.approx(0.4 * Mb * R**2, rel=1e-12)
    assert B == pytest.approx(5 / 7, rel=1e-12) and round(B, 4) == 0.7143
    assert MODEL.orderings["x"] == ("r", "theta", "dr", "dtheta")
    assert MODEL.units["x"] == ("m", "rad", "m/s", "rad/s")


def test_mass_coriolis_gravity_against_the_lagrangian_by_hand(rng):
    for x in states(rng, 20):
        r, th, dr, dth = x
        M = np.diag([Mb + Jb / R**2, J + Jb + Mb * r**2])
        C = np.array([[0.0, -Mb * r * dth], [Mb * r * dth, Mb * r * dr]])
        Gv = np.array([Mb * G * np.sin(th), Mb * G * r * np.cos(th)])
        np.testing.assert_allclose(N.mass_matrix(x[:2], P), M, rtol=1e-13)
        np.testing.assert_allclose(N.coriolis_matrix(x[:2], x[2:], P), C, rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(N.gravity_vector(x[:2], P), Gv, rtol=1e-13, atol=1e-16)
        Mdot = np.diag([0.0, 2 * Mb * r * dr])
        S = Mdot - 2 * N.coriolis_matrix(x[:2], x[2:], P)
        np.testing.assert_allclose(S + S.T, 0.0, atol=1e-15)


def test_reduced_model_is_the_papers_and_the_input_map_is_exact(rng):
    u = rng.normal(size=(20, 1))
    for x, uk in zip(states(rng, 20), u):
        x1, x2, x3, x4 = x[TO_HSK]
        f = np.array([x2, B * (x1 * x4**2 - G * np.sin(x3)), x4, 0.0])[TO_HSK]  # the paper's rows, reordered
        np.testing.assert_allclose(N.drift_u(x, P), f, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(N.input_field_u(x, P)[:, 0], [0, 0, 0, 1])
        tau = (J + Jb + Mb * x1**2) * uk[0] + 2 * Mb * x1 * x2 * x4 + Mb * G * x1 * np.cos(x3)
        np.testing.assert_allclose(N.input_map(x, uk, P), [tau], rtol=1e-13)
        # The torque plant driven by that torque has exactly theta'' = u and the reduced r''.
        np.testing.assert_allclose(N.forward_dynamics(x, [tau], P), f + np.array([0, 0, 0, uk[0]]),
                                   rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(N.input_map_inverse(x, [tau], P), uk, rtol=1e-12)


def test_relative_degree_is_not_defined_at_the_origin(rng):
    """L_g L_f^2 h = d(L_f^2 h)/dx4 = 2 B x1 x4: zero at the origin, not near it (by differences of L_f^2 h)."""
    h = 1e-6
    for x in np.vstack([np.zeros(4), states(rng, 5)]):
        e4 = np.array([0, 0, 0, h])  # g = d/dtheta' (theta'' = u)
        LgLf2 = (N.lie_derivatives(x + e4, P)[0, 2] - N.lie_derivatives(x - e4, P)[0, 2]) / (2 * h)
        assert LgLf2 == pytest.approx(2 * B * x[0] * x[3], abs=1e-8)
        for k in (0, 1):
            dk = (N.lie_derivatives(x + e4, P)[0, k] - N.lie_derivatives(x - e4, P)[0, k]) / (2 * h)
            assert abs(dk) < 1e-9  # L_g h = L_g L_f h = 0 identically


def test_approximations_are_the_papers(rng):
    """HSK's chain, b(x) and a(x) for the approximation that drops 2 B x1 x4 u, and for the one that drops the
    centrifugal term B x1 x4^2 as well."""
    assert N.AFL_DEGREES == (4,) and N.AFL_CENTRIFUGAL_DEGREES == (4,)
    for x in states(rng, 20):
        x1, x2, x3, x4 = x[TO_HSK]
        xi = [x1, x2, B * x1 * x4**2 - B * G * np.sin(x3), B * x2 * x4**2 - B * G * x4 * np.cos(x3)]
        np.testing.assert_allclose(N.afl_coordinates(x, P), xi, rtol=1e-12, atol=1e-15)
        b = B**2 * x1 * x4**4 + B * G * (1 - B) * x4**2 * np.sin(x3)
        a = 2 * B * x2 * x4 - B * G * np.cos(x3)
        np.testing.assert_allclose(N.afl_gamma(x, P), [b], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(N.afl_decoupling(x, P), [[a]], rtol=1e-12)
        xi_c = [x1, x2, -B * G * np.sin(x3), -B * G * x4 * np.cos(x3)]
        np.testing.assert_allclose(N.afl_centrifugal_coordinates(x, P), xi_c, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(N.afl_centrifugal_gamma(x, P), [B * G * x4**2 * np.sin(x3)], rtol=1e-12,
                                   atol=1e-15)
        np.testing.assert_allclose(N.afl_centrifugal_decoupling(x, P), [[-B * G * np.cos(x3)]], rtol=1e-12)


def test_regressor_reproduces_the_inverse_dynamics(rng):
    for x in states(rng, 10):
        dd = rng.normal(size=2)
        Y = N.regressor(x[:2], x[2:], dd, P)
        np.testing.assert_allclose(Y @ N.dynamic_parameters(P), N.inverse_dynamics(x[:2], x[2:], dd, P),
                                   rtol=1e-12, atol=1e-14)


def _tracking_error(amplitude, prefix, wiring="direct"):
    """Max |r - r_d| tracking r_d = A sin(w t), w = pi/5, with the poles (-1, -2, -3, -4).

    The run starts on the reference, xi(0) = (r_d, r_d', r_d'', r_d''')(0) = (0, A w, 0, -A w^3): theta(0) = 0
    and theta'(0) from xi_4, so what is left is the approximation's error, not a start-up transient.
    """
    w = np.pi / 5
    ref = sinusoids([0.0], [[(amplitude, w, 0.0)]], "r_d")
    law = ApproximateLinearization(MODEL, ref, prefix=prefix, poles=[-1, -2, -3, -4], wiring=wiring)
    plant = MODEL.plant("forward_dynamics_u" if wiring == "direct" else "forward_dynamics")
    x0 = np.array([0.0, 0.0, amplitude * w, 0.0])
    if prefix == "afl":
        # xi_4 = B r' theta'^2 - B G theta' at r = theta = 0: the small root of B r' y^2 - B G y + A w^3 = 0.
        a, b, c = B * amplitude * w, -B * G, amplitude * w**3
        x0[3] = (-b - np.sqrt(b * b - 4 * a * c)) / (2 * a)
    else:
        x0[3] = amplitude * w**3 / (B * G)
    xi0 = getattr(N, f"{prefix}_coordinates")(x0, P)
    np.testing.assert_allclose(xi0, [0, amplitude * w, 0, -amplitude * w**3], atol=1e-12)
    t = np.linspace(0.0, 20.0, 2001)
    res = track(plant, law, t, x0, rtol=1e-10, atol=1e-12)
    return res.metrics()["max_error"], res


def test_chain_gains_place_the_poles():
    np.testing.assert_allclose(chain_gains([-1, -2, -3, -4]), [24, 50, 35, 10])
    A = np.diag(np.ones(3), 1)
    A[3, :] = -chain_gains([-1, -2, -3, -4])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A).real), [-4, -3, -2, -1], atol=1e-9)
    with pytest.raises(ValueError, match="negative real parts"):
        chain_gains([-1, 0.5])


@pytest.mark.parametrize("prefix", ["afl", "afl_centrifugal"])
def test_tracking_error_is_cubic_in_the_amplitude(prefix):
    """The neglected terms are cubic at the origin, so along r_d = A sin wt the error scales as A^3."""
    e1, res = _tracking_error(0.4, prefix)
    e2, _ = _tracking_error(0.2, prefix)
    assert e1 < 0.01 * 0.4
    assert e1 / e2 == pytest.approx(8.0, rel=0.1)
    # The same law through the exact torque map on the torque-input plant gives the same motion.
    _, via_torque = _tracking_error(0.4, prefix, wiring="input_map")
    np.testing.assert_allclose(via_torque.x, res.x, atol=1e-9)
