"""The generic joint-space laws (dynagen.laws) on the committed two-link arm, against the textbook.

The arm is ``Model("twolink")`` (Spong, Hutchinson & Vidyasagar, Sect. 7.4.2, in barycentric parameters
h_i = m_i lc_i, J_i = I_i + m_i lc_i^2); its M, C (Christoffel) and G are typed here from the textbook and
are the independent route every check is measured against:

* the gain rule: a bad gain is refused with a :class:`GainError` naming it, an asymmetric one included;
* PD + gravity: the set point is the closed loop's equilibrium (zero error), and the run reaches it to
  the integrator's accuracy; a controller model without gravity settles where K_P e = G(q) instead;
* computed torque: the error follows the closed form ``exp(A t)`` of ``e'' + K_D e' + K_P e = 0`` with
  coupled (non-diagonal) gains;
* Slotine-Li: the regressor at ``(q, q', q'_r, q''_r)`` built from the generated one gives
  ``M q''_r + C q'_r + G`` (+ friction at the measured speed); with the true θ it is backstepping's
  model-based law; along a run V = 1/2 s^T M s + 1/2 θ~^T Γ^-1 θ~ does not increase beyond what the
  integrator's error control allows (bound derived below), and on a persistently exciting path the
  estimates converge while on a set point they need not.

Integration bounds follow tests/systems/test_twolink.py: an accepted step keeps its local error within the
weighted RMS norm, so each component is at most sqrt(n) (rtol |y_i| + atol).
"""

from __future__ import annotations

import casadi
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import fsolve

from dynagen.errors import DynagenError
from dynagen.laws import (Backstepping, ComputedTorque, GainError, PDGravity, SlotineLi, chain_gains, gain,
                          slotine_li_regressor)
from dynagen.model import Model
from dynagen.simulate import track
from dynagen.trajectories import constant, sinusoids

RTOL, ATOL = 1e-10, 1e-12


@pytest.fixture(scope="module")
def arm():
    return Model("twolink")


# ------------------------------------------------------------------ the textbook arm
def bary(model) -> dict:
    return {n: model.param(n) for n in model.param_names}


def textbook_M(p, q):
    c2 = np.cos(q[..., 1])
    d11 = p["J1"] + p["J2"] + p["m2"] * p["l1"] ** 2 + 2 * p["l1"] * p["h2"] * c2
    d12 = p["J2"] + p["l1"] * p["h2"] * c2
    d22 = p["J2"] + 0 * c2
    return np.stack([np.stack([d11, d12], -1), np.stack([d12, d22], -1)], -2)


def textbook_dM_dq2(p, q):
    s = -p["l1"] * p["h2"] * np.sin(q[..., 1])
    return np.stack([np.stack([2 * s, s], -1), np.stack([s, 0 * s], -1)], -2)


def textbook_C(p, q, dq):
    """The Christoffel C, h = -l1 h2 sin q2."""
    h = -p["l1"] * p["h2"] * np.sin(q[..., 1])
    d1, d2 = dq[..., 0], dq[..., 1]
    return np.stack([np.stack([h * d2, h * (d1 + d2)], -1), np.stack([-h * d1, 0 * h], -1)], -2)


def textbook_G(p, q):
    c1, c12 = np.cos(q[..., 0]), np.cos(q[..., 0] + q[..., 1])
    g2 = p["h2"] * p["g"] * c12
    return np.stack([(p["h1"] + p["m2"] * p["l1"]) * p["g"] * c1 + g2, g2], -1)


def textbook_dG(p, q):
    s1, s12 = np.sin(q[0]), np.sin(q[0] + q[1])
    g2 = -p["h2"] * p["g"] * s12
    return np.array([[-(p["h1"] + p["m2"] * p["l1"]) * p["g"] * s1 + g2, g2], [g2, g2]])


def textbook_base(p):
    """The four identifiable combinations h1 + l1 m2, J1 + l1^2 m2, h2, J2."""
    return np.array([p["h1"] + p["l1"] * p["m2"], p["J1"] + p["l1"] ** 2 * p["m2"], p["h2"], p["J2"]])


def mv(A, v):
    return np.einsum("...ij,...j->...i", A, v)


# ------------------------------------------------------------------ integration bounds
def steps_taken(res) -> int:
    return res.info["nsteps"]


def local_error_bound(y, rtol, atol):
    """Per sample and component, the largest local error an accepted step leaves: sqrt(n) (rtol |y_i| + atol)."""
    return np.sqrt(y.shape[1]) * (rtol * np.abs(y) + atol)


def propagator_peak(A, t) -> float:
    """sup_t ||exp(A t)||_2: a local error made at one step reaches any later time through at most this."""
    return max(np.linalg.norm(expm(A * tk), 2) for tk in np.asarray(t) - t[0])


def error_dynamics(M, kp, kd, stiffness=0.0):
    """A of the loop linearized at rest, ``M x'' + K_D x' + (K_P + dG) x = 0``, in (x, x')."""
    n = len(M)
    Minv = np.linalg.inv(M)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ (kp + stiffness), -Minv @ kd]])


# ------------------------------------------------------------------ 1. gains
def test_gain_takes_a_scalar_a_diagonal_or_a_symmetric_matrix():
    np.testing.assert_array_equal(gain(3.0, 2, "kp"), 3.0 * np.eye(2))
    np.testing.assert_array_equal(gain([1.0, 4.0], 2, "kp"), np.diag([1.0, 4.0]))
    K = np.array([[2.0, 0.5], [0.5, 1.0]])
    np.testing.assert_array_equal(gain(K, 2, "kp"), K)


@pytest.mark.parametrize("value, why", [
    ([[2.0, 0.5], [0.0, 1.0]], "must be symmetric"),
    ([[1.0, 2.0], [2.0, 1.0]], "must be positive definite; smallest eigenvalue -1"),
    (-1.0, "must be positive definite"),
    ([1.0, 2.0, 3.0], "must be a scalar, a 2-vector or a 2x2 matrix"),
    (np.nan, "of finite numbers"),
])
def test_gain_refuses_a_bad_gain_naming_it(value, why):
    with pytest.raises(GainError, match=why) as err:
        gain(value, 2, "kd")
    assert err.value.gain == "kd" and str(err.value).startswith("kd ")
    assert isinstance(err.value, ValueError) and isinstance(err.value, DynagenError)


ASYMMETRIC = [[100.0, 10.0], [0.0, 100.0]]  # positive definite symmetric part: refused all the same


@pytest.mark.parametrize("make, name", [
    (lambda arm, ref, g: PDGravity(arm, ref, kp=g, kd=10.0), "kp"),
    (lambda arm, ref, g: PDGravity(arm, ref, kp=10.0, kd=g), "kd"),
    (lambda arm, ref, g: ComputedTorque(arm, ref, kp=g), "kp"),
    (lambda arm, ref, g: ComputedTorque(arm, ref, kd=g), "kd"),
    (lambda arm, ref, g: Backstepping(arm, ref, kd=g, lam=5.0), "kd"),
    (lambda arm, ref, g: Backstepping(arm, ref, kd=10.0, lam=g), "lam"),
    (lambda arm, ref, g: SlotineLi(arm, ref, kd=10.0, lam=5.0, gamma=np.kron(np.eye(2), g)), "gamma"),
    (lambda arm, ref, g: SlotineLi(arm, ref, kd=10.0, lam=5.0, weight=np.kron(np.eye(2), g)), "weight"),
])
def test_every_law_refuses_an_asymmetric_gain_naming_it(arm, make, name):
    ref = constant([0.1, 0.2])
    with pytest.raises(GainError, match=f"^{name} must be symmetric") as err:
        make(arm, ref, ASYMMETRIC)
    assert err.value.gain == name


def test_slotine_li_takes_its_adaptation_gain_once_and_chain_gains_refuse_unstable_poles(arm):
    with pytest.raises(GainError, match="one of the two"):
        SlotineLi(arm, constant([0.1, 0.2]), kd=10.0, lam=5.0, gamma=1.0, weight=1.0)
    with pytest.raises(GainError, match="one of the two"):
        SlotineLi(arm, constant([0.1, 0.2]), kd=10.0, lam=5.0)
    with pytest.raises(GainError, match="negative real parts") as err:
        chain_gains([-1.0, 0.5])
    assert err.value.gain == "poles"
    # The coefficients of prod (s - p_i): the companion matrix of the chain has exactly these poles.
    k = chain_gains([-1.0, -2.0 + 1.0j, -2.0 - 1.0j])
    A = np.diag(np.ones(2), 1)
    A[-1] = -k
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)), [-2 - 1j, -2 + 1j, -1], atol=1e-12)


# ------------------------------------------------------------------ 2. PD with gravity compensation
Q_GOAL = np.array([0.6, -0.9])
PD_KP, PD_KD = np.diag([60.0, 30.0]), np.diag([20.0, 8.0])


def test_pd_gravity_holds_the_set_point_with_zero_error_and_reaches_it(arm):
    """With the exact G the set point is the closed loop's equilibrium; with a model without gravity the
    equilibrium is where K_P (q_d - q) = G(q) (solved here from the textbook G), a persistent error."""
    p = bary(arm)
    ref = constant(Q_GOAL)
    exact = PDGravity(arm, ref, PD_KP, PD_KD)
    blind = PDGravity(arm.with_params(g=0.0), ref, PD_KP, PD_KD)
    at_goal = np.concatenate([Q_GOAL, [0.0, 0.0]])
    # At rest on q_d the law applies G(q_d): M q'' = 0, an equilibrium with e = 0.
    np.testing.assert_allclose(exact.output(0.0, at_goal), textbook_G(p, Q_GOAL), rtol=1e-13)
    q_blind = fsolve(lambda q: PD_KP @ (Q_GOAL - q) - textbook_G(p, q), Q_GOAL, xtol=1e-14)
    np.testing.assert_allclose(blind.output(0.0, np.concatenate([q_blind, [0.0, 0.0]])), textbook_G(p, q_blind),
                               rtol=1e-12)
    assert np.abs(q_blind - Q_GOAL).max() > 0.05

    T = 20.0
    t = np.linspace(0.0, T, 2001)
    x0 = np.zeros(4)  # at rest, 0.9 rad from the goal
    for law, q_eq, dG in ((exact, Q_GOAL, 0.0), (blind, q_blind, textbook_dG(p, q_blind))):
        res = track(arm, law, t, x0=x0, rtol=RTOL, atol=ATOL)
        dev = np.concatenate([res.x[:, :2] - q_eq, res.x[:, 2:]], 1)
        # Near rest the loop is M(q_eq) x'' + K_D x' + (K_P + dG) x = 0 (C q' is second order, G cancels up to
        # dG): from half time on, the deviation there decays through exp(A t), and the local errors the
        # integrator leaves reach the end through at most its peak.
        A = error_dynamics(textbook_M(p, q_eq), PD_KP, PD_KD, dG)
        decay = -np.linalg.eigvals(A).real.max()
        half = t.size // 2
        assert np.linalg.norm(dev[half]) < 1e-6  # in the linear range by then
        peak = propagator_peak(A, t[half:])
        transient = peak * np.linalg.norm(dev[half]) * np.exp(-decay * (T - t[half]))
        integration = peak * steps_taken(res) * local_error_bound(res.x, RTOL, ATOL).max()
        assert np.linalg.norm(dev[-1]) <= transient + integration, (np.linalg.norm(dev[-1]), transient, integration)
        assert np.abs(dev[0]).max() > 0.5  # the run did move there


# ------------------------------------------------------------------ 3. computed torque
CT_KP = np.array([[100.0, 30.0], [30.0, 64.0]])  # coupled, symmetric positive definite
CT_KD = np.array([[20.0, 4.0], [4.0, 16.0]])
SWING = sinusoids([-0.5, 1.0], [[(0.4, 1.5, 0.0)], [(0.3, 2.0, 0.5)]], "swing")


def test_computed_torque_error_follows_the_closed_form_of_the_linear_error_ode(arm):
    """e'' + K_D e' + K_P e = 0 with coupled gains: (e, e')(t) = exp(A t) (e0, e0'), A = [[0, I], [-K_P, -K_D]]."""
    law = ComputedTorque(arm, SWING, CT_KP, CT_KD)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-CT_KP, -CT_KD]])
    np.testing.assert_allclose(np.sort_complex(law.error_poles()), np.sort_complex(np.linalg.eigvals(A)))
    t = np.linspace(0.0, 3.0, 301)
    qd, dqd, _ = SWING.evaluate(t, 2)
    e0, de0 = np.array([0.1, -0.05]), np.array([-0.3, 0.2])
    res = track(arm, law, t, x0=np.concatenate([qd[0] - e0, dqd[0] - de0]), rtol=RTOL, atol=ATOL)
    err = np.concatenate([qd - res.x[:, :2], dqd - res.x[:, 2:]], 1)
    exact = np.stack([expm(A * tk) @ np.concatenate([e0, de0]) for tk in t])
    # The loop is linear in (e, e') with the exact model: the integration error is at most the propagator's
    # peak times the sum of the local errors.
    tol = propagator_peak(A, t) * steps_taken(res) * local_error_bound(res.x, RTOL, ATOL).max()
    assert np.abs(exact).max() > 0.1
    np.testing.assert_allclose(err, exact, rtol=0, atol=tol)


# ------------------------------------------------------------------ 4. Slotine-Li
def _regressor_function(arm, extra=None):
    """``(q, dq, dqr, ddqr) -> Y(q, q', q'_r, q''_r)`` from the generated base regressor (and extra columns)."""
    q, dq, dqr, ddqr = (casadi.SX.sym(k, 2) for k in ("q", "dq", "dqr", "ddqr"))
    P = casadi.DM(arm.params)

    def Y(v, a):
        cols = arm.casadi.base_regressor(q, v, a, P)
        return cols if extra is None else casadi.horzcat(cols, extra(v))

    return casadi.Function("Y", [q, dq, dqr, ddqr], [slotine_li_regressor(Y, dq, dqr, ddqr)])


def test_the_slotine_li_regressor_is_m_qr2_plus_christoffel_c_qr1_plus_g(arm, rng):
    """Y(q, q', q'_r, q''_r) theta = M q''_r + C(q, q') q'_r + G with the textbook's Christoffel C, though the
    generated regressor only gives M q'' + C q' + G; viscous and Coulomb friction columns, odd in the speed,
    come out at the measured speed."""
    p = bary(arm)
    theta = textbook_base(p)
    np.testing.assert_allclose(arm.numpy.base_parameters(arm.params), theta, rtol=1e-14)
    fv, fc = np.array([0.3, 0.2]), np.array([0.05, 0.08])
    plain = _regressor_function(arm)
    rough = _regressor_function(arm, lambda v: casadi.horzcat(casadi.diag(v), casadi.diag(casadi.sign(v))))
    for _ in range(50):
        q, dq, dqr, ddqr = rng.uniform(-np.pi, np.pi, 2), *rng.uniform(-3.0, 3.0, (2, 2)), rng.uniform(-10, 10, 2)
        want = textbook_M(p, q) @ ddqr + textbook_C(p, q, dq) @ dqr + textbook_G(p, q)
        got = np.asarray(plain(q, dq, dqr, ddqr)) @ theta
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())
        got = np.asarray(rough(q, dq, dqr, ddqr)) @ np.concatenate([theta, fv, fc])
        want = want + fv * dq + fc * np.sign(dq)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())
    # The law's own Y along states, with q'_r = q'_d - Lambda (q - q_d), q''_r = q''_d - Lambda (q' - q'_d).
    law = SlotineLi(arm, SWING, kd=10.0, lam=[5.0, 3.0], gamma=1.0)
    t, x = np.sort(rng.uniform(0.0, 5.0, 40)), rng.uniform(-2.0, 2.0, (40, 4))
    qd, dqd, ddqd = SWING.evaluate(t, 2)
    q, dq = x[:, :2], x[:, 2:]
    dqr, ddqr = dqd - (q - qd) * [5.0, 3.0], ddqd - (dq - dqd) * [5.0, 3.0]
    want = mv(textbook_M(p, q), ddqr) + mv(textbook_C(p, q, dq), dqr) + textbook_G(p, q)
    np.testing.assert_allclose(law.regressor_along(t, x) @ theta, want, rtol=0, atol=1e-13 * np.abs(want).max())


def test_slotine_li_with_the_true_parameters_is_the_model_based_law(arm, rng):
    """Y theta = M q''_r + C q'_r + G: frozen at the true theta, the adaptive backstepping law is backstepping."""
    theta = textbook_base(bary(arm))
    adaptive = SlotineLi(arm, SWING, kd=[12.0, 8.0], lam=[5.0, 4.0], gamma=1.0, theta0=theta, form="backstepping",
                         adapt=False)
    model_based = Backstepping(arm, SWING, kd=[12.0, 8.0], lam=[5.0, 4.0])
    for _ in range(20):
        t, x = rng.uniform(0, 5), rng.uniform(-2, 2, 4)
        u = model_based.output(t, x)
        np.testing.assert_allclose(adaptive.output(t, x, theta), u, rtol=0, atol=1e-12 * np.abs(u).max())
        np.testing.assert_array_equal(adaptive.state_derivative(t, x, theta), 0.0)


#: Two incommensurate harmonics per joint: persistently exciting for the four base parameters.
EXCITING = sinusoids([0.3, -0.4], [[(0.6, 1.1, 0.0), (0.3, 2.9, 1.0)], [(0.5, 1.7, 0.3), (0.4, 3.7, 0.0)]],
                     "exciting")
SL_KD, SL_LAM, TAU = 10.0, 5.0, 1.0


def _information(arm, path, T):
    """Sigma / T = mean of Y^T Y along q_d (where s = 0, Y is the regressor at q_d, q'_d, q''_d)."""
    t = np.linspace(0.0, T, 200001)
    Y = arm.numpy.base_regressor(*path.evaluate(t, 2), arm.params)
    return np.einsum("nki,nkj->ij", Y, Y) / t.size


def _lyapunov(p, law, theta, t, x, z):
    """V = 1/2 s^T M s + 1/2 theta~^T Gamma^-1 theta~ from the textbook M, and its gradient in (q, q', theta_hat)."""
    qd, dqd, _ = law.reference.evaluate(t, 2)
    q, dq = x[:, :2], x[:, 2:]
    lam = law.lam
    s = dq - dqd + (q - qd) @ lam.T
    M = textbook_M(p, q)
    Ms = mv(M, s)
    wt = np.linalg.inv(law.gamma)
    pt = z - theta
    V = 0.5 * np.einsum("ni,ni->n", s, Ms) + 0.5 * np.einsum("ni,ij,nj->n", pt, wt, pt)
    dV_dq = Ms @ lam + np.stack([0 * s[:, 0], 0.5 * np.einsum("ni,nij,nj->n", s, textbook_dM_dq2(p, q), s)], 1)
    return V, np.concatenate([dV_dq, Ms, pt @ wt], 1)


def test_slotine_li_tracks_and_its_lyapunov_function_does_not_increase(arm):
    """V' = -s^T K_D s <= 0 (M' - 2C skew for the Christoffel C). Along the numerical solution V can rise only
    by what the local errors carry into it: across an accepted step by at most sum_i |dV/dy_i| |delta_i|,
    |delta_i| <= sqrt(n) (rtol |y_i| + atol), so over the run no rise exceeds the steps times the largest
    such term."""
    p = bary(arm)
    theta = textbook_base(p)
    gamma = SL_KD / TAU * np.linalg.inv(_information(arm, EXCITING, 200.0))
    gamma = 0.5 * (gamma + gamma.T)  # the inverse of a symmetric matrix, symmetric to rounding
    law = SlotineLi(arm, EXCITING, kd=SL_KD, lam=SL_LAM, gamma=gamma, theta0=0.5 * theta)
    assert law.regressor == "base_regressor" and law.nz == 4
    T = 20.0
    t = np.linspace(0.0, T, 2001)
    res = track(arm, law, t, rtol=RTOL, atol=ATOL)
    V, dV = _lyapunov(p, law, theta, t, res.x, res.z)
    np.testing.assert_allclose(law.lyapunov(t, res.x, res.z)[0], V, rtol=1e-10, atol=1e-12 * V[0])
    y = np.concatenate([res.x, res.z], 1)
    per_step = (np.abs(dV) * local_error_bound(y, RTOL, ATOL)).sum(1).max()
    assert np.diff(V).max() <= (steps_taken(res) + 2) * per_step, (np.diff(V).max(), steps_taken(res) * per_step)
    assert V[-1] < 1e-6 * V[0]
    err = np.abs(res.error).max(axis=1)
    assert err[:200].max() > 1e-2 and err[-200:].max() < 1e-6  # it tracks


def test_slotine_li_estimates_converge_on_a_persistently_exciting_path_only(arm):
    """Gamma = (K_D / tau) (Sigma / T)^-1 makes every direction of theta~ decay with tau in the quasi-static
    average theta~' ~ -Gamma Sigma / (T K_D) theta~; on EXCITING Sigma has full rank and theta_hat -> theta
    (by e^-20 over 20 tau in that estimate). On a set point Y is G's columns only: the inertia estimates keep
    their error though the arm comes to rest on q_d."""
    theta = textbook_base(bary(arm))
    Sigma = _information(arm, EXCITING, 200.0)
    assert np.linalg.eigvalsh(Sigma).min() > 1e-3 * np.linalg.eigvalsh(Sigma).max()
    gamma = SL_KD / TAU * np.linalg.inv(Sigma)
    gamma = 0.5 * (gamma + gamma.T)
    t = np.linspace(0.0, 20 * TAU, 2001)
    res = track(arm, SlotineLi(arm, EXCITING, kd=SL_KD, lam=SL_LAM, gamma=gamma, theta0=0.5 * theta), t,
                rtol=RTOL, atol=ATOL)
    rel = np.abs(res.z / theta - 1).max(axis=1)
    assert rel[0] == pytest.approx(0.5)
    assert rel[-1] < 1e-4 * rel[0]
    assert rel[1000:].max() < 1e-2 * rel[0]  # and it stays converged

    still = constant([0.3, -0.4])
    res = track(arm, SlotineLi(arm, still, kd=SL_KD, lam=SL_LAM, gamma=10.0, theta0=0.5 * theta), t,
                x0=np.array([0.5, -0.1, 0.0, 0.0]), rtol=RTOL, atol=ATOL)
    assert np.abs(res.x[-1, :2] - [0.3, -0.4]).max() < 1e-6
    inertia = np.abs(res.z[-1, [1, 3]] / theta[[1, 3]] - 1)
    assert inertia.max() > 0.1
