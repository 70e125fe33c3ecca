"""dynagen.identification: Fourier trajectories, Sigma, the excitation design, least squares, filtered derivatives.

Each claim is checked against an independent computation: finite differences and CasADi's AD for the
trajectory's derivatives, analytic integrals for Sigma, the textbook covariance and a coverage count for the
least-squares intervals, CasADi's own derivatives of the design problem for the structured ones.
"""

from __future__ import annotations

import json
import math

import casadi
import numpy as np
import pytest

from dynagen.identification import (FORMAT, DesignError, FourierTrajectory, PointConstraint, check_point_constraints,
                                    design_excitation, excitation_problem, filtered_derivatives, information_matrix,
                                    information_summary, least_squares, rest_basis)


def _trajectory(rng, n=2, N=4, T=1.7):
    free = rng.normal(0.0, 0.3, (2 * (N - 1), n))
    return FourierTrajectory.from_free(T, rng.normal(0.0, 0.5, n), free)


# ---------------------------------------------------------------------------------------------- trajectories
def test_derivatives_match_central_differences_within_their_truncation_bound(rng):
    traj = _trajectory(rng)
    t = np.linspace(0.0, traj.period, 137)
    h = 1e-4
    q_m, dq_m, _ = traj.evaluate(t - h)
    q_p, dq_p, _ = traj.evaluate(t + h)
    _, dq, ddq = traj.evaluate(t)
    # |error| <= h^2 / 6 max|f'''| (+ rounding): bound the third derivatives from the coefficients.
    lw = np.arange(1, traj.harmonics + 1) * traj.omega
    d3 = ((np.abs(traj.a) + np.abs(traj.b)) * lw ** 2).sum(axis=1)
    d4 = ((np.abs(traj.a) + np.abs(traj.b)) * lw ** 3).sum(axis=1)
    assert np.all(np.abs((q_p - q_m) / (2 * h) - dq) <= h ** 2 / 6 * d3 + 1e-10)
    assert np.all(np.abs((dq_p - dq_m) / (2 * h) - ddq) <= h ** 2 / 6 * d4 + 1e-9)


def test_starts_at_rest_exactly_and_ends_at_rest_to_rounding(rng):
    traj = _trajectory(rng, n=3, N=5, T=2.5)
    q, dq, ddq = traj.evaluate([0.0])
    assert np.array_equal(q[0], traj.q0)
    assert np.array_equal(dq[0], np.zeros(3)) and np.array_equal(ddq[0], np.zeros(3))
    q, dq, ddq = traj.evaluate([traj.period])
    scale = np.abs(traj.a).max() * traj.harmonics * traj.omega
    assert np.abs(q[0] - traj.q0).max() < 1e-13 and np.abs(dq[0]).max() < 1e-13 * scale
    assert np.abs(ddq[0]).max() < 1e-12 * scale
    t = np.linspace(0.0, traj.period, 50)
    for a, b in zip(traj.evaluate(t), traj.evaluate(t + traj.period)):
        assert np.allclose(a, b, rtol=0, atol=1e-12)
    # the rest conditions on Swevers' coefficients
    l = np.arange(1, traj.harmonics + 1)
    assert np.abs(traj.a.sum(axis=1)).max() < 1e-15 and np.abs((traj.b * l).sum(axis=1)).max() < 1e-15
    assert traj.rest_residual() < 1e-12


def test_swevers_form_ad_path_and_json_describe_the_same_trajectory(rng, tmp_path):
    traj = _trajectory(rng, n=3, N=5, T=2.5)
    t = np.linspace(0.0, 5.0, 301)
    basis, swevers = traj.evaluate(t), traj.swevers(t)
    for a, b in zip(basis, swevers):
        assert np.allclose(a, b, rtol=0, atol=1e-13)
    ad = traj.path("p").evaluate(t, 2)            # derivatives by CasADi's AD of q(t)
    for a, b in zip(basis, ad):
        assert np.allclose(a, b, rtol=0, atol=1e-12)
    path = traj.to_json(tmp_path / "traj.json", note="test")
    data = json.loads(path.read_text())
    assert data["format"] == FORMAT and data["metadata"] == {"note": "test"}
    # A reader with nothing but the documented fields: q = q_offset + sum a/(lw) sin - b/(lw) cos.
    w, a, b = data["omega_rad_s"], np.array(data["a"]), np.array(data["b"])
    lw = w * np.arange(1, data["harmonics"] + 1)
    q = np.array(data["q_offset"]) + ((a * np.sin(lw * t[:, None, None]) - b * np.cos(lw * t[:, None, None])) / lw
                                      ).sum(axis=-1)
    assert np.allclose(q, basis[0], rtol=0, atol=1e-13)
    back = FourierTrajectory.from_json(path)
    assert np.array_equal(back.a, traj.a) and np.array_equal(back.b, traj.b) and back.period == traj.period
    assert np.array_equal(back.free, traj.free)


def test_rest_basis_columns_vanish_with_two_derivatives_at_zero():
    B = rest_basis([0.0], 3.0, 6)
    assert all(np.array_equal(b, np.zeros((1, 10))) for b in B)


@pytest.mark.parametrize("kwargs, message", [
    (dict(period=1.0, q0=[0.0], a=[[0.1, 0.0]], b=[[0.0, 0.0]]), "does not start at rest"),
    (dict(period=1.0, q0=[0.0], a=[[0.0]], b=[[0.0]]), "harmonics must be"),
    (dict(period=0.0, q0=[0.0], a=[[0.0, 0.0]], b=[[0.0, 0.0]]), "period must be"),
    (dict(period=1.0, q0=[0.0, 1.0], a=[[0.0, 0.0]], b=[[0.0, 0.0]]), "shape (n, N)"),
])
def test_trajectory_refuses_what_is_not_a_rest_to_rest_series(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        FourierTrajectory(**kwargs)


# ---------------------------------------------------------------------------------------------- Sigma
def test_information_matrix_rectangle_rule_is_exact_for_trigonometric_polynomials():
    T, K = 2.0, 64
    t = np.arange(K) * T / K
    w = 2 * np.pi / T
    # Y (1 x 2) = [cos(w t), 1 + sin(3 w t)]: Sigma = T [[1/2, 0], [0, 3/2]] exactly.
    Y = np.stack([np.cos(w * t), 1 + np.sin(3 * w * t)], axis=-1)[:, None, :]
    S = information_matrix(t, Y, periodic=True)
    assert np.allclose(S, T * np.array([[0.5, 0.0], [0.0, 1.5]]), rtol=0, atol=1e-14)
    Ss = information_matrix(t, Y, scale=[2.0, 0.5], periodic=True)
    assert np.allclose(Ss, np.diag([2.0, 0.5]) @ S @ np.diag([2.0, 0.5]), rtol=0, atol=1e-14)
    # trapezoid over [0, T] with the end point: the same integral to O(h^2)
    t2 = np.linspace(0.0, T, 2001)
    Y2 = np.stack([np.cos(w * t2), 1 + np.sin(3 * w * t2)], axis=-1)[:, None, :]
    assert np.allclose(information_matrix(t2, Y2), S, rtol=0, atol=1e-5)
    summ = information_summary(S)
    assert summ.rank == 2 and summ.condition == pytest.approx(3.0)


# ---------------------------------------------------------------------------------------------- least squares
def _linear_data(rng, K=400, sigma=(0.05, 0.05), pi=(1.5, -0.3, 0.02)):
    Y = rng.normal(size=(K, 2, 3)) * np.array([1.0, 2.0, 30.0])
    pi = np.array(pi)
    tau = Y @ pi + rng.normal(size=(K, 2)) * np.array(sigma)
    return Y, tau, pi


def test_least_squares_std_is_the_textbook_covariance(rng):
    Y, tau, _ = _linear_data(rng)
    fit = least_squares(Y, tau)
    A, y = Y.reshape(-1, 3), tau.reshape(-1)
    est = np.linalg.lstsq(A, y, rcond=None)[0]
    r = y - A @ est
    cov = (r @ r) / (A.shape[0] - 3) * np.linalg.inv(A.T @ A)
    assert np.allclose(fit.estimate, est, rtol=1e-10, atol=0)
    assert np.allclose(fit.std, np.sqrt(np.diag(cov)), rtol=1e-8, atol=0)
    assert fit.rank == 3 and fit.dof == A.shape[0] - 3


def test_least_squares_95_percent_intervals_cover_the_truth_95_percent_of_the_time(rng):
    hits, runs = 0, 400
    for _ in range(runs):
        Y, tau, pi = _linear_data(rng, K=60)
        lo, hi = least_squares(Y, tau).interval(0.95)
        hits += int(lo[0] <= pi[0] <= hi[0])
    # binomial(400, 0.95): standard deviation 4.4 hits; +-4 standard deviations
    assert abs(hits - 0.95 * runs) <= 4 * math.sqrt(runs * 0.95 * 0.05)


def test_weighted_least_squares_weights_joints_by_their_residual(rng):
    Y, tau, pi = _linear_data(rng, K=2000, sigma=(0.01, 0.2))
    ols, wls = least_squares(Y, tau), least_squares(Y, tau, weights="residual")
    assert wls.weights[0] / wls.weights[1] == pytest.approx(20.0, rel=0.1)
    assert (wls.std < ols.std).all()
    assert np.all(np.abs(wls.estimate - pi) < 4 * wls.std)


def test_least_squares_refuses_an_unidentifiable_combination(rng):
    Y, tau, _ = _linear_data(rng)
    Y[:, :, 2] = Y[:, :, 0] - 2 * Y[:, :, 1]
    with pytest.raises(ValueError, match="not identifiable") as err:
        least_squares(Y, tau)
    combo = np.array(json.loads(str(err.value).split("combination ")[1].split(" of")[0]))
    assert np.allclose(combo / combo[0], [1.0, -2.0, -1.0], atol=1e-6)


# ---------------------------------------------------------------------------------------------- measured data
@pytest.mark.parametrize("method, kw", [("butterworth", {}), ("savgol", {"window": 0.1, "order": 3})])
def test_zero_phase_filtered_derivatives_of_quantised_samples(method, kw):
    t = np.arange(0.0, 6.0, 1e-3)
    w = 2 * np.pi * 1.3
    step = 2 * np.pi / 4096
    y = step * np.round(0.4 * np.sin(w * t) / step)
    yf, dy, ddy = filtered_derivatives(t, y, 10.0, method=method, **kw)
    inner = (t > 1.0) & (t < 5.0)
    # zero phase: no lag, so the errors are small against the signal (quantisation 1.5e-3 rad, 1 kHz)
    assert np.abs(yf - 0.4 * np.sin(w * t))[inner].max() < 2e-3
    assert np.abs(dy - 0.4 * w * np.cos(w * t))[inner].max() < 0.02 * 0.4 * w
    assert np.sqrt(np.mean((ddy + 0.4 * w ** 2 * np.sin(w * t))[inner] ** 2)) < 0.02 * 0.4 * w ** 2


def test_filtered_derivatives_refuse_a_cutoff_past_nyquist():
    t = np.arange(0.0, 1.0, 1e-3)
    with pytest.raises(ValueError, match="Nyquist"):
        filtered_derivatives(t, np.sin(t), 600.0)


# ---------------------------------------------------------------------------------------------- the design
SCALE = [1.0, 30.0, 1.0]


def _toy():
    """Two coordinates, three parameters (inertias and a gravity-like moment); a speed box and a nonlinear
    constraint cos(q1) q2' <= 1. With the gravity-like parameter scaled up (SCALE) the speed box keeps the
    optimum's condition number well above 1, as gravity and the motors do on a robot."""
    q, dq, ddq = casadi.SX.sym("q", 2), casadi.SX.sym("dq", 2), casadi.SX.sym("ddq", 2)
    Y = casadi.vertcat(casadi.horzcat(ddq[0], casadi.cos(q[0]), ddq[0] + ddq[1]),
                       casadi.horzcat(0, casadi.cos(q[0] + q[1]) + 0.1 * dq[0] ** 2, ddq[1]))
    reg = casadi.Function("toy_Y", [q, dq, ddq], [Y])
    speed = PointConstraint("speed |q'| <= 2", casadi.Function("s", [q, dq, ddq], [dq]), -2.0, 2.0, 0.05, "1/s")
    mixed = PointConstraint("cos(q1) q2' <= 1", casadi.Function("c", [q, dq, ddq], [casadi.cos(q[0]) * dq[1]]),
                            -np.inf, 1.0, 0.02, "1/s")
    return reg, [speed, mixed]


def test_structured_derivatives_equal_casadis_ad():
    reg, cons = _toy()
    P = excitation_problem(reg, [0.2, -0.1], 2.0, 4, cons, scale=[1.0, 0.5, 2.0], grid=32, presearch=8)
    assert P.extra and P.opti.g.shape[0] == 32 * 3 + 14
    xs = [P.theta, *P.extra]
    X = casadi.vertcat(*[casadi.vec(v) for v in xs])
    lg = casadi.MX.sym("lg", P.opti.g.shape[0])
    ad = casadi.Function("ad", xs + [lg], [P.opti.g, casadi.jacobian(P.opti.g, X),
                                           casadi.hessian(0.7 * P.opti.f + casadi.dot(lg, P.opti.g), X)[0]])
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = P.x0 + 0.05 * rng.standard_normal(P.x0.size)
        lam = rng.standard_normal(P.opti.g.shape[0])
        nf, n = P.theta0.shape
        g, J, H = (np.asarray(v) for v in ad(x[:nf * n].reshape(n, nf).T, *x[nf * n:], lam))
        gs, Js = (np.asarray(casadi.densify(v)) for v in P.jac_g(x, casadi.DM(0, 1)))
        Hs = np.asarray(casadi.densify(P.hess_lag(x, casadi.DM(0, 1), 0.7, lam)))
        assert np.allclose(gs.ravel(), g.ravel(), rtol=0, atol=1e-13)
        assert np.allclose(Js, J, rtol=0, atol=1e-12 * np.abs(J).max())
        assert np.allclose(Hs, np.triu(H), rtol=0, atol=1e-11 * np.abs(H).max())


def test_toy_design_is_feasible_and_its_objective_is_the_condition_number():
    reg, cons = _toy()
    d = design_excitation(reg, [0.2, -0.1], 2.0, 4, cons, scale=SCALE, grid=32, presearch=16)
    assert d.status == "Solve_Succeeded"
    assert d.objective < d.initial_objective
    assert d.objective == pytest.approx(np.linalg.cond(d.information), rel=1e-9)
    # the optimum satisfies the tightened bounds on its grid, and it is at rest at both ends
    check_point_constraints(d.trajectory, cons, dt=d.trajectory.period / 32, tightened=True)
    assert d.trajectory.rest_residual() < 1e-12
    # CasADi's own derivatives reach the same optimum from the same start
    d2 = design_excitation(reg, [0.2, -0.1], 2.0, 4, cons, scale=SCALE, grid=32, initial=d.initial,
                           derivatives="casadi")
    assert d2.objective == pytest.approx(d.objective, rel=1e-6)
    # the D-optimal alternative: feasible too, its objective log det(D Sigma D / T), above its start's
    d3 = design_excitation(reg, [0.2, -0.1], 2.0, 4, cons, scale=SCALE, grid=32, presearch=16, criterion="logdet")
    check_point_constraints(d3.trajectory, cons, dt=d3.trajectory.period / 32, tightened=True)
    assert d3.objective == pytest.approx(np.log(np.linalg.det(d3.information / 2.0)), rel=1e-9)
    assert d3.objective > -d3.initial_objective


def test_design_refuses_a_constraint_violated_at_rest_and_a_grid_too_coarse():
    reg, cons = _toy()
    q, dq, ddq = casadi.SX.sym("q", 2), casadi.SX.sym("dq", 2), casadi.SX.sym("ddq", 2)
    low = PointConstraint("q1 >= 0.5", casadi.Function("c", [q, dq, ddq], [q[0]]), 0.5, np.inf, 0.0, "rad")
    with pytest.raises(DesignError, match="'q1 >= 0.5' is violated at rest"):
        design_excitation(reg, [0.2, -0.1], 2.0, 4, cons + [low], grid=32)
    with pytest.raises(DesignError, match="too few for 4 harmonics"):
        design_excitation(reg, [0.2, -0.1], 2.0, 4, cons, grid=12)
