"""The Delta's exciting trajectory (dynagen.systems.delta.exciting) and the three experiments built on it.

The design's claims are checked independently of the expressions it was optimised with: the constraints with
the robot's numpy model on the design grid and on a 1 ms grid, Sigma from the CSV the experiment writes (numpy
regressor), the structured derivatives against CasADi's AD, the adaptive estimates against a tight CVODES run
made here, the identified pi against the true one.
"""

from __future__ import annotations

import json
import math

import casadi
import numpy as np
import pytest

import dynagen.systems.delta as delta_pkg
import dynagen.systems.delta.exciting as dx
from dynagen.identification import DesignError, FourierTrajectory, excitation_problem, information_matrix
from dynagen.simulate import track
from dynagen.systems.delta import AdaptiveBackstepping, DeltaRobot, JointReference
from dynagen.systems.delta.control import excitation as sliding_excitation


@pytest.fixture(scope="module")
def design():
    return dx.design_delta_excitation()


def _numeric(robot, traj, t):
    """Every constrained quantity from the robot's numpy model (not the design's CasADi expressions)."""
    q, dq, ddq = traj.evaluate(t)
    tau = robot.numpy.inverse_dynamics(q, dq, ddq, robot.params)
    X = robot.forward_kinematics(q)
    s_X, s_q = robot.singularity_measures(q, X)
    _, margin, _, _ = robot.inverse_kinematics_margins(X)
    return q, dq, tau, X, s_X, s_q, margin


def test_the_optimizers_solution_is_feasible_on_its_grid(design):
    robot, lim, d = design.robot, design.limits, design.design
    assert d.status == "Solve_Succeeded" and d.objective < d.initial_objective
    q, dq, tau, _, s_X, s_q, margin = _numeric(robot, design.trajectory, d.grid)
    f = 1 - lim.grid_tighten
    box = robot.joint_range
    m = lim.joint_margin + lim.grid_joint
    assert np.all(q >= box[:, 0] + m - 1e-9) and np.all(q <= box[:, 1] - m + 1e-9)
    assert np.abs(dq).max() <= f * lim.speed + 1e-9 and np.abs(tau).max() <= f * lim.torque + 1e-9
    s_grid = lim.s_min(robot) + lim.grid_singularity
    assert s_X.min() >= s_grid - 1e-9 and s_q.min() >= s_grid - 1e-9
    assert margin.min() >= lim.reach_margin + lim.grid_reach - 1e-9


def test_every_limit_holds_on_a_1_ms_grid(design):
    robot, lim, traj = design.robot, design.limits, design.trajectory
    t = np.linspace(0.0, traj.period, int(round(traj.period / 1e-3)) + 1)
    q, dq, tau, X, s_X, s_q, margin = _numeric(robot, traj, t)
    box = robot.joint_range
    assert np.all(q >= box[:, 0] + lim.joint_margin) and np.all(q <= box[:, 1] - lim.joint_margin)
    assert np.abs(dq).max() <= lim.speed and np.abs(tau).max() <= lim.torque
    assert min(s_X.min(), s_q.min()) >= lim.s_min(robot) and margin.min() >= lim.reach_margin
    assert robot.in_working_volume(X, tol=lim.s_min(robot)).all()
    assert np.allclose(robot.numpy.inverse_kinematics(X, robot.params), q, rtol=0, atol=1e-9)   # the IK's branch
    v = design.verification
    assert v["samples"] == t.size and v["max_speed_rad_s"] == pytest.approx(np.abs(dq).max(), rel=1e-12)
    assert v["max_torque_Nm"] == pytest.approx(np.abs(tau).max(), rel=1e-12)
    assert v["min_s_q"] == pytest.approx(s_q.min(), rel=1e-12)
    # at rest at both ends, at the home posture
    assert np.allclose(traj.q0, robot.inverse_kinematics([0.0, 0.0, -0.3]), rtol=0, atol=0)
    assert design.trajectory.rest_residual() < 1e-12


def test_reported_condition_is_that_of_sigma_with_the_numpy_regressor(design):
    robot, traj = design.robot, design.trajectory
    pi = robot.numpy.dynamic_parameters(robot.params)
    t = np.arange(5000) * traj.period / 5000
    q, dq, ddq = traj.evaluate(t)
    S = information_matrix(t, robot.numpy.regressor(q, dq, ddq, robot.params), scale=pi, periodic=True)
    assert np.linalg.cond(S) == pytest.approx(design.design.objective, rel=1e-6)
    assert np.allclose(design.design.information, S, rtol=1e-6, atol=0)


def test_structured_derivatives_of_the_delta_problem_equal_casadis_ad():
    robot, lim = DeltaRobot(), dx.ExcitationLimits()
    P = excitation_problem(dx.regressor_function(robot), robot.inverse_kinematics([0.0, 0.0, -0.3]), 2.5, 5,
                           dx.excitation_constraints(robot, lim), scale=robot.numpy.dynamic_parameters(robot.params),
                           grid=50, presearch=4)
    xs = [P.theta, *P.extra]
    X = casadi.vertcat(*[casadi.vec(v) for v in xs])
    lg = casadi.MX.sym("lg", P.opti.g.shape[0])
    ad = casadi.Function("ad", xs + [lg], [casadi.jacobian(P.opti.g, X),
                                           casadi.hessian(0.3 * P.opti.f + casadi.dot(lg, P.opti.g), X)[0]])
    rng = np.random.default_rng(7)
    x = P.x0 + 0.01 * rng.standard_normal(P.x0.size)
    lam = rng.standard_normal(P.opti.g.shape[0])
    nf, n = P.theta0.shape
    J, H = (np.asarray(v) for v in ad(x[:nf * n].reshape(n, nf).T, *x[nf * n:], lam))
    Js = np.asarray(casadi.densify(P.jac_g(x, casadi.DM(0, 1))[1]))
    Hs = np.asarray(casadi.densify(P.hess_lag(x, casadi.DM(0, 1), 0.3, lam)))
    assert np.abs(Js - J).max() <= 1e-12 * np.abs(J).max()
    assert np.abs(Hs - np.triu(H)).max() <= 1e-12 * np.abs(H).max()


def test_the_joint_reference_is_the_cartesian_mapping_done_exactly(design):
    robot, traj = design.robot, design.trajectory
    ref = dx.JointTrajectoryReference(traj, 5.0, robot)
    cart = JointReference(dx.cartesian_path(traj, robot), 5.0, robot)   # X_d = FK(q_d) mapped back by the IK
    t = np.linspace(0.0, 5.0, 501)
    for a, b, tol in zip(ref.joint(t), cart.joint(t), (1e-12, 1e-10, 1e-8)):
        assert np.abs(a - b).max() < tol
    assert ref.summary["ik_fk_roundtrip_rad"] < 1e-12
    sym = casadi.Function("r", [tt := casadi.SX.sym("t")], list(ref.symbolic(tt)))
    for a, b in zip(sym(1.234), traj.evaluate([1.234])):
        assert np.allclose(np.asarray(a).ravel(), b[0], rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match="3 coordinates"):
        dx.JointTrajectoryReference(FourierTrajectory.from_free(2.0, [0.3], np.zeros((2, 1))), 1.0, robot)


# ---------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kwargs, error, constraint, message", [
    (dict(period=0.5), dx.ExcitationConstraintError, "bandwidth", "too short for 5 harmonics"),
    (dict(limits=dx.ExcitationLimits(singularity_margin=0.96)), dx.ExcitationConstraintError, "singularity margin",
     "impossible"),
    (dict(limits=dx.ExcitationLimits(joint_margin=math.radians(85))), dx.ExcitationConstraintError, "joint box",
     "empties joint"),
    (dict(q0=[2.1, 0.3, 0.3]), dx.ExcitationConstraintError, "joint box", "puts joint 1 outside"),
    (dict(limits=dx.ExcitationLimits(speed=-1.0)), dx.ExcitationConstraintError, "speed limit", "> 0"),
    (dict(limits=dx.ExcitationLimits(torque=0.2)), DesignError, None, "'motor torque |tau_i| <= 0.2 N m' is violated "
                                                                       "at rest"),
    (dict(limits=dx.ExcitationLimits(reach_margin=0.2)), DesignError, None, "'reach margin >= 200 mm' is violated at "
                                                                            "rest"),
])
def test_infeasible_limits_are_refused_naming_the_constraint(kwargs, error, constraint, message):
    with pytest.raises(error) as err:
        dx.design_delta_excitation(**kwargs)
    assert message in str(err.value)
    if constraint is not None:
        assert err.value.constraint == constraint


def test_a_trajectory_leaving_the_working_volume_is_refused_with_the_time(design):
    robot, lim, traj = design.robot, design.limits, design.trajectory
    # slow (0.4 rad/s at most) but wide: joint 1 swings from 16.6 deg to 126 deg, past the box's 115 deg
    free = np.zeros((8, 3))
    free[4, 0] = -0.15                                 # b_2 of joint 1: q1 - q0 = -0.15 psi_2(t), psi_2(T/2) = -4/w
    wide = FourierTrajectory.from_free(20.0, traj.q0, free)
    assert np.abs(wide.evaluate(np.linspace(0, 20, 2001))[1]).max() < 0.4
    with pytest.raises(dx.ExcitationConstraintError) as err:
        dx.verify_excitation(robot, wide, lim)
    assert err.value.constraint.startswith("joint box") and err.value.label == "joint 1"
    assert 0 < err.value.time < 20.0 and err.value.value > robot.joint_range[0, 1] - lim.joint_margin
    # the designed path twice as fast (q(2t): the same angles, twice the speed)
    fast = FourierTrajectory.from_free(traj.period / 2, traj.q0, 2 * traj.free)
    assert np.allclose(fast.evaluate([0.3])[0], traj.evaluate([0.6])[0], rtol=0, atol=1e-12)
    with pytest.raises(dx.ExcitationConstraintError, match="motor speed"):
        dx.verify_excitation(robot, fast, lim)


def test_adaptation_weight_equalises_the_decay_times():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(3, 3))
    Sigma = A @ A.T + 0.1 * np.eye(3)
    R = dx.adaptation_weight(Sigma, 2.5, 50.0, 2.0)
    # pi~' = -(K_d R)^-1 (Sigma / T) pi~ = -pi~ / tau_R
    assert np.allclose(np.linalg.solve(50.0 * R, Sigma / 2.5), np.eye(3) / 2.0, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="not positive definite"):
        dx.adaptation_weight(np.diag([1.0, 1.0, 0.0]), 2.5, 50.0, 2.0)


def test_the_package_function_excitation_is_not_shadowed_by_a_submodule():
    # A submodule named like a package attribute rebinds it on import; the design module is named otherwise.
    assert delta_pkg.excitation is sliding_excitation and callable(delta_pkg.excitation)


# ---------------------------------------------------------------------------------------------- the experiments
@pytest.fixture(scope="module")
def experiments():
    from dynagen.course.registry import registry

    return registry()


def test_experiment_excitation_writes_a_trajectory_another_tool_can_replay(experiments, tmp_path):
    res = experiments["delta-excitation"].run(tmp_path)
    robot = DeltaRobot()
    pi = robot.numpy.dynamic_parameters(robot.params)
    data = np.loadtxt(tmp_path / "delta-excitation-trajectory.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "delta-excitation-trajectory.csv").read_text().splitlines()[0].split(",")
    meta = json.loads((tmp_path / "delta-excitation-trajectory.json").read_text())
    assert header == meta["metadata"]["csv"]["columns"] and data.shape == (meta["metadata"]["csv"]["rows"], 13)
    t, X, q, dq, ddq = data[:, 0], data[:, 1:4], data[:, 4:7], data[:, 7:10], data[:, 10:13]
    assert np.allclose(np.diff(t), 1e-3, rtol=1e-9, atol=0) and t[-1] == pytest.approx(meta["period_s"])
    # starts and ends at rest, X = FK(q)
    assert np.array_equal(dq[0], np.zeros(3)) and np.array_equal(ddq[0], np.zeros(3))
    assert np.abs(dq[-1]).max() < 1e-12 and np.abs(q[-1] - q[0]).max() < 1e-12
    assert np.allclose(X, robot.forward_kinematics(q), rtol=0, atol=1e-15)
    # Sigma recomputed from the CSV with the numpy regressor (trapezoid over one period)
    S = information_matrix(t, robot.numpy.regressor(q, dq, ddq, robot.params), scale=pi)
    assert np.linalg.cond(S) == pytest.approx(res.metrics["design_condition_scaled"], rel=1e-6)
    # Swevers' form from the JSON's fields reproduces the CSV
    traj = FourierTrajectory.from_json(tmp_path / "delta-excitation-trajectory.json")
    for a, b in zip(traj.swevers(t), (q, dq, ddq)):
        assert np.allclose(a, b, rtol=0, atol=1e-12)
    # the slides' paths: the figure-eight's scaled condition over one period, computed here
    from dynagen.course.slides import slide_figure_eight

    T8 = 2 * np.pi / 0.23
    t8 = np.linspace(0.0, T8, int(round(T8 / 1e-3)) + 1)
    q8, dq8, ddq8 = JointReference(slide_figure_eight(), T8, robot).joint(t8)
    S8 = information_matrix(t8, robot.numpy.regressor(q8, dq8, ddq8, robot.params), scale=pi)
    assert np.linalg.cond(S8) == pytest.approx(res.metrics["figure_eight_condition_scaled"], rel=1e-9)
    assert res.metrics["design_condition_scaled"] < np.linalg.cond(S8)
    assert all((tmp_path / f).stat().st_size > 1000 for f in res.figures)


def test_experiment_adaptive_converges_and_a_tight_run_agrees(experiments, tmp_path, design):
    res = experiments["delta-adaptive-excited"].run(tmp_path)
    m = res.metrics
    assert m["max_final_rel_error"] < 0.01 and m["duration_s"] <= 20.0
    assert m["designed_trajectory_R30_m_nt_final_rel_error"] < -0.4        # the slides' R: no convergence
    # an independent run: CVODES at rtol 1e-10 with R built here
    robot, traj = design.robot, design.trajectory
    pi = robot.numpy.dynamic_parameters(robot.params)
    t = np.arange(2500) * traj.period / 2500
    q, dq, ddq = traj.evaluate(t)
    Sigma = information_matrix(t, robot.numpy.regressor(q, dq, ddq, robot.params), periodic=True)
    R = (2.0 / 50.0) * Sigma / traj.period                 # (tau_R / K_d) Sigma / T
    tt = np.linspace(0.0, 20.0, 2001)
    run = track(robot, AdaptiveBackstepping(dx.JointTrajectoryReference(traj, 20.0, robot), R=R), tt,
                backend="casadi", coordinates="error", rtol=1e-10, atol=1e-12)
    rel = run.z[-1] / pi - 1
    assert np.abs(rel).max() < 0.01
    for i, n in enumerate(("m_nt", "I_b", "r_Gb")):
        assert m[f"designed_trajectory_Rdesigned_{n}_final_rel_error"] == pytest.approx(rel[i], abs=1e-4)


def test_experiment_identification_recovers_pi_within_half_a_percent(experiments, tmp_path):
    res = experiments["delta-identification"].run(tmp_path)
    m = res.metrics
    pi = DeltaRobot().numpy.dynamic_parameters(DeltaRobot().params)
    assert m["designed_rank"] == 3
    for i, n in enumerate(("m_nt", "I_b", "r_Gb")):
        est = m[f"designed_{n}_estimate"]
        assert abs(est / pi[i] - 1) < 0.005
        assert m[f"designed_{n}_ci95_low"] <= pi[i] <= m[f"designed_{n}_ci95_high"]
    assert m["circle_I_b_rel_error"] ** 2 > 0.005 ** 2          # the slides' circle does not resolve I_b
