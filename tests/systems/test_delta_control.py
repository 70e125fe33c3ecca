"""Delta robot control against theory (dynagen.systems.delta.control).

Closed-loop runs use the casadi backend (plant + law + exact reference in one CVODES call); every run is
deterministic and the random initial errors come from the seeded ``rng`` fixture.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from dynagen.course.slides import (GOAL_POINT, REST_POINT, point_to_point, slide_circle, slide_circle_z,
                                   slide_figure_eight)
from dynagen.simulate import settling_time
from dynagen.simulate import track as _track_plant
from dynagen.systems.delta import (JOINT_RANGE, AdaptiveBackstepping, Backstepping, ComputedTorque, DeltaRobot,
                                   JointLimitError, JointReference, PathOutOfJointRangeError, PathOutOfReachError,
                                   PDGravity, UnreachableError, excitation, rest_state)
from dynagen.trajectories import Path, circle

ROBOT = DeltaRobot()
PI_TRUE = ROBOT.numpy.dynamic_parameters(ROBOT.params)


def track(ctrl, t, x0=None, **options):
    """The true robot (Table 1) under ``ctrl``: the generic runner, casadi backend unless told otherwise."""
    options.setdefault("rtol", 1e-8)
    options.setdefault("atol", 1e-10)
    return _track_plant(ROBOT, ctrl, t, x0, **options)


def _wrong(factor):
    """The robot with m_n and m_B scaled by ``factor`` (so m_nt = m_n + 3/2 m_B by the same factor)."""
    return ROBOT.with_params(m_n=factor * ROBOT.param("m_n"), m_B=factor * ROBOT.param("m_B"))


def _grid(t_final, dt=1e-3, levels=()):
    """Output grid, finer at the start where the stiff loops' fast modes (~7e3 1/s) decay:
    ``levels`` = ((until, step), ...) in increasing ``until``."""
    pieces, start = [], 0.0
    for until, step in tuple(levels) + ((t_final, dt),):
        pieces.append(np.linspace(start, until, int(round((until - start) / step)) + 1)[:-1])
        start = until
    return np.concatenate(pieces + [[t_final]])


START = ((0.004, 2e-6), (0.02, 1e-5))


def _dissipated(t, W):
    """int_0^t W dt by Simpson's rule on the (non-uniform) grid: the fast start-up modes need its order."""
    from scipy.integrate import cumulative_simpson

    return cumulative_simpson(W, x=t, initial=0.0)


def _rms(tr, a, b):
    keep = (tr.t >= a) & (tr.t <= b)
    return float(np.sqrt(np.mean(tr.error_norm[keep] ** 2)))


# ---------------------------------------------------------------------------------------------- references
def test_reference_is_exact_inverse_kinematics():
    """q_d, q'_d, q''_d map back through X = FK(q), X' = J q', X'' = J q'' + J' q' to the Cartesian path."""
    ref = JointReference(slide_figure_eight(), 2.0)
    t = np.linspace(0.0, 2.0, 57)
    X, dX, ddX = ref.cartesian(t)
    q, dq, ddq = ref.joint(t)
    n = ROBOT.numpy
    J = n.jacobian(q, ROBOT.params)
    Jd = n.jacobian_dot(q, dq, ROBOT.params)
    assert np.allclose(n.forward_kinematics(q, ROBOT.params), X, atol=1e-12)
    assert np.allclose(np.einsum("nij,nj->ni", J, dq), dX, atol=1e-12)
    assert np.allclose(np.einsum("nij,nj->ni", J, ddq) + np.einsum("nij,nj->ni", Jd, dq), ddX, atol=1e-9)


def test_line_leaving_the_reach_is_refused_with_the_first_time():
    """z(t) = -0.3 - 0.1 t on the axis leaves where the forearm can no longer reach down:
    chain 1's plane contains the axis, so d_min = sqrt(R^2 + z^2) - l_A = l_B at z* = -sqrt((l_A + l_B)^2 - R^2)."""
    import casadi

    l_A, R, l_B = ROBOT.param("l_A"), ROBOT.param("R"), ROBOT.param("l_B")
    z_star = -np.sqrt((l_A + l_B) ** 2 - R ** 2)
    t_star = (-0.3 - z_star) / 0.1
    line = Path("descent", lambda t: casadi.vertcat(0 * t, 0 * t, -0.3 - 0.1 * t), "straight down at 0.1 m/s")
    with pytest.raises(PathOutOfReachError) as info:
        JointReference(line, 4.0, check_dt=1e-2)
    err = info.value
    assert isinstance(err, UnreachableError)
    assert err.time == pytest.approx(t_star, abs=1e-8)
    assert t_star <= err.sample_time < t_star + 1e-2
    assert err.chains == (1, 2, 3) and all(v > 0 for v in err.shortfall.values())
    assert f"{err.time:.6f}"[:6] in str(err)
    # Inside the horizon before t*, the same path is accepted.
    JointReference(line, 0.95 * t_star)


def test_printed_circle_is_refused_at_the_start_and_the_reading_is_reachable():
    with pytest.raises(PathOutOfReachError) as info:
        JointReference(circle(0.08, 0.23, (0.0, 0.0, -0.03)), 10.0)
    assert info.value.time == 0.0 and "starts out of reach" in str(info.value)
    z, reading, _ = slide_circle_z()
    assert z == pytest.approx(-0.2120, abs=5e-5) and "working volume" in reading
    ref = JointReference(slide_circle(z), 2 * np.pi / 0.23)
    assert ref.summary["min_reach_margin_m"] > 0.01 and ref.summary["min_s_q"] > ROBOT.warn_tol


PERIOD = 2 * np.pi / 0.23
DEG90 = (-np.pi / 2, np.pi / 2)


def _elbow(i, a):
    """Elbow of chain i (1, 2, 3) at joint angle a, by the slides' eq. (1): the arm plane at 2 pi (i - 1) / 3."""
    l_A, R = ROBOT.param("l_A"), ROBOT.param("R")
    th = 2 * np.pi * (i - 1) / 3
    return np.array([(R + l_A * np.cos(a)) * np.cos(th), (R + l_A * np.cos(a)) * np.sin(th), -l_A * np.sin(a)])


def test_references_honour_the_joint_box():
    """With the default box [-45, 120] deg the slides' paths are accepted (the figure-eight spans -34.4 .. 110.7 deg,
    the circle's reading -45 .. 28 deg); with
    +-90 deg the goal (98.44 deg on joint 3) and the figure-eight (up to 110.71 deg) are refused before simulating,
    the figure-eight first at t = 1.976487 s, where joint 3 passes 90 deg."""
    eight = JointReference(slide_figure_eight(), PERIOD)
    assert eight.summary["joint_span_deg"] == pytest.approx([-34.4143, 110.7129], abs=1e-4)
    assert eight.summary["joint_range_deg"] == np.degrees(np.tile(JOINT_RANGE, (3, 1))).tolist()
    assert eight.summary["min_joint_range_clearance_deg"] == pytest.approx(120 - 110.7129, abs=1e-4)
    for kind in ("step", "quintic"):
        JointReference(point_to_point(kind), 1.5)
    circ = JointReference(slide_circle(), PERIOD)
    assert circ.summary["joint_span_deg"][0] >= -45.0  # the reading touches the box's lower bound

    narrow = DeltaRobot(joint_range=DEG90)
    with pytest.raises(PathOutOfJointRangeError) as info:
        JointReference(slide_figure_eight(), PERIOD, narrow)
    err = info.value
    assert isinstance(err, JointLimitError) and isinstance(err, ValueError) and err.path == "figure8"
    # Independent route: the first time chain 3's elbow at 90 deg (straight below its motor) is l_B from X(t).
    from scipy.optimize import brentq

    def gap(t):
        X = slide_figure_eight().evaluate([t], 0)[0][0]
        return float(np.linalg.norm(X - _elbow(3, np.pi / 2)) - ROBOT.param("l_B"))

    t_star = brentq(gap, 1.9, 2.0, xtol=1e-13)
    assert t_star == pytest.approx(1.976487, abs=1e-6)
    assert err.time == pytest.approx(t_star, abs=2e-9)
    assert t_star <= err.sample_time < t_star + 1e-3
    grid = np.linspace(0.0, PERIOD, int(np.ceil(PERIOD / 1e-3)) + 1)  # the check's samples (check_dt = 1 ms)
    assert grid[err.index[0]] == err.sample_time
    q = ROBOT.inverse_kinematics(slide_figure_eight().evaluate(grid, 0)[0])
    assert err.count == int((np.abs(q) > np.pi / 2).any(axis=1).sum()) and f"{err.count} of {grid.size}" in str(err)
    assert err.joint == 3 and err.joints == (3,) and err.box == DEG90 and np.pi / 2 < err.angle < np.pi / 2 + 1e-3
    assert err.worst_joint == 3 and np.degrees(err.worst_angle) == pytest.approx(110.7129, abs=1e-4)
    assert err.worst_time == pytest.approx(3.300, abs=1e-3)
    msg = str(err)
    for part in (f"leaves the joint box at t = {err.time:.9g} s", "joint 3 at 90.02", "[-90, 90] deg",
                 "Farthest outside: joint 3 at 110.7129 deg (1.93231 rad)"):
        assert part in msg, (part, msg)
    # The goal as a set-point: outside from the start; as a quintic move: from when joint 3 passes 90 deg.
    with pytest.raises(PathOutOfJointRangeError, match="starts outside the joint box") as info:
        JointReference(point_to_point("step"), 1.5, narrow)
    assert info.value.time == 0.0 and np.degrees(info.value.angle) == pytest.approx(98.4385, abs=1e-4)
    with pytest.raises(PathOutOfJointRangeError, match="leaves the joint box at t = 0.76") as info:
        JointReference(point_to_point("quintic"), 1.5, narrow)
    assert np.degrees(info.value.worst_angle) == pytest.approx(98.4385, abs=1e-4) and info.value.worst_time == 1.0
    with pytest.raises(JointLimitError, match="joint 3 at 98.4385 deg"):
        rest_state(narrow, GOAL_POINT)


def test_circle_reading_is_computed_with_the_callers_robot():
    """slide_circle_z reads warn_tol and the joint box from the robot it is given (no cache keyed on less)."""
    z0, _, _ = slide_circle_z()
    tp = np.linspace(0, PERIOD, 2001)

    def on_circle(z):
        return np.column_stack([0.08 * np.cos(0.23 * tp), 0.08 * np.sin(0.23 * tp), np.full(tp.size, z)])

    # Default: the box's lower bound -45 deg is what stops the circle rising (s_q is still 0.29 there).
    q0 = ROBOT.inverse_kinematics(on_circle(z0))
    assert np.degrees(q0.min()) == pytest.approx(-45.0, abs=1e-9)
    strict = DeltaRobot(warn_tol=0.35)
    z, reading, evidence = slide_circle_z(strict)
    assert z < z0 - 0.005 and "working volume" in reading
    assert strict.in_working_volume(on_circle(z)).all() and not strict.in_working_volume(on_circle(z + 1e-6)).all()
    s_X, s_q = strict.singularity_measures(strict.inverse_kinematics(on_circle(z)), on_circle(z))
    assert min(s_X.min(), s_q.min()) == pytest.approx(0.35, abs=1e-6)
    (used,) = [p for p in evidence["proposals"] if p["reading"] == reading]
    assert used["min_s_q"] == pytest.approx(0.35, abs=1e-6)
    box = DeltaRobot(joint_range=(math.radians(-30), math.radians(120)))
    zb, _, _ = slide_circle_z(box)
    assert zb < z0 - 0.01
    assert np.degrees(box.inverse_kinematics(on_circle(zb)).min()) == pytest.approx(-30.0, abs=1e-6)
    # A with_params copy keeps the caller's settings too; the default is unchanged by the calls above.
    assert slide_circle_z(box.with_params(m_n=0.2))[0] == zb
    assert slide_circle_z()[0] == z0 == slide_circle_z(DeltaRobot())[0]
    assert slide_circle(robot=strict).evaluate([0.0], 0)[0][0, 2] == z


def test_track_refuses_times_outside_the_checked_horizon():
    ref = JointReference(slide_circle(), 1.0)
    with pytest.raises(ValueError, match="checked on"):
        track(PDGravity(ref), np.linspace(0, 2.0, 11))


# ---------------------------------------------------------------------------------------------- laws
def test_controllers_use_their_own_parameters(rng):
    """G enters PD + gravity through the controller's model; Backstepping(model) is the adaptive law frozen at
    pi(model) (Y pi = M q''_r + C q'_r + G)."""
    ref = JointReference(slide_figure_eight(), 1.0)
    t = 0.37
    x = np.concatenate([ref.joint([t])[0][0] + rng.normal(0, 0.05, 3), rng.normal(0, 0.5, 3)])
    q_d, dq_d, _ = (a[0] for a in ref.joint([t]))
    pd = PDGravity(ref, model=ROBOT.with_params(g=0.0))
    assert np.allclose(pd.output(t, x), 1500 * (q_d - x[:3]) + 60 * (dq_d - x[3:]), rtol=1e-12, atol=1e-12)
    wrong = _wrong(1.2)
    bs = Backstepping(ref, model=wrong).output(t, x)
    frozen = AdaptiveBackstepping(ref, model=wrong, pi0=wrong.numpy.dynamic_parameters(wrong.params), adapt=False)
    assert np.allclose(frozen.output(t, x, frozen.initial_state()), bs, rtol=1e-10, atol=1e-12)
    assert not np.allclose(Backstepping(ref).output(t, x), bs, rtol=1e-6)


def test_computed_torque_error_obeys_the_linear_error_ode(rng):
    """Exact model: e'' + K_D e' + K_P e = 0 joint by joint, e = c1 exp(r1 t) + c2 exp(r2 t) from e(0), e'(0)."""
    kp, kd = 500.0, 100.0
    T = 3.0
    ref = JointReference(slide_circle(), T)
    ctrl = ComputedTorque(ref, kp, kd)
    r1, r2 = np.sort(np.roots([1.0, kd, kp]).real)
    assert np.allclose(np.sort(np.unique(np.round(ctrl.error_poles().real, 9))), [r1, r2])
    t = np.linspace(0.0, T, 3001)
    qd, dqd, _ = ref.joint(t[:1])
    e0, de0 = rng.uniform(-0.03, 0.03, 3), rng.uniform(-0.3, 0.3, 3)
    tr = track(ctrl, t, np.concatenate([qd[0] - e0, dqd[0] - de0]), rtol=1e-10, atol=1e-12)
    e = ref.joint(t)[0] - tr.x[:, :3]
    c2 = (de0 - r1 * e0) / (r2 - r1)
    c1 = e0 - c2
    e_exact = c1 * np.exp(r1 * t)[:, None] + c2 * np.exp(r2 * t)[:, None]
    assert np.abs(e - e_exact).max() < 1e-7 * np.abs(e0).max()
    # The slow pole sets the late decay: fit log|e| over [1, 2.5] s.
    late = (t > 1.0) & (t < 2.5)
    slope = np.polyfit(t[late], np.log(np.abs(e[late, 0])), 1)[0]
    assert slope == pytest.approx(r2, rel=1e-4)


def test_slides_computed_torque_form_has_m_dependent_error_dynamics():
    """Eq. (5) as printed gives M(q) e'' + K_D e' + K_P e = 0: it converges, but its slow pole is
    -K_P / K_D (1 + O(K_P M / K_D^2)) = -5.00 1/s, not the textbook -5.28 1/s of e'' + K_D e' + K_P e = 0."""
    kp, kd = 500.0, 100.0
    T = 2.0
    ref = JointReference(slide_circle(), T)
    t = np.linspace(0.0, T, 2001)
    qd, dqd, _ = ref.joint(t[:1])
    e0 = np.array([0.02, -0.01, 0.015])
    tr = track(ComputedTorque(ref, kp, kd, form="slides"), t, np.concatenate([qd[0] - e0, dqd[0]]),
               rtol=1e-10, atol=1e-12)
    e = ref.joint(t)[0] - tr.x[:, :3]
    late = (t > 0.5) & (t < 1.5)
    slope = np.polyfit(t[late], np.log(np.abs(e[late, 0])), 1)[0]
    M = ROBOT.numpy.mass_matrix(tr.x[-1, :3], ROBOT.params)
    eig = np.linalg.eigvalsh(M)
    assert -kp / kd * (1 + 2 * kp * eig.max() / kd ** 2) < slope < -kp / kd
    textbook_slow = np.sort(np.roots([1.0, kd, kp]).real)[1]
    assert abs(slope - textbook_slow) > 0.04 * abs(textbook_slow)


def test_pd_gravity_reaches_the_goal_without_steady_state_error():
    """For a constant q_d, V = 1/2 q'^T M q' + 1/2 e^T K_P e gives q -> q_d exactly (G is cancelled)."""
    ref = JointReference(point_to_point("step"), 1.5)
    x0 = rest_state(ROBOT, REST_POINT)
    t = np.linspace(0.0, 1.5, 1501)
    tr = track(PDGravity(ref), t, x0, rtol=1e-10, atol=1e-12)
    q_goal = ROBOT.inverse_kinematics(GOAL_POINT)
    assert np.abs(tr.x[-1, :3] - q_goal).max() < 1e-9
    assert np.abs(tr.x[-1, 3:]).max() < 1e-8
    assert np.linalg.norm(tr.y[-1] - np.asarray(GOAL_POINT)) < 1e-9
    assert 0.05 < settling_time(t, tr.error_norm, 1e-3) < 0.5
    # Without the compensation (a controller model with g = 0) the equilibrium is K_P (q_d - q) = G(q).
    tr0 = track(PDGravity(ref, model=ROBOT.with_params(g=0.0)), t, x0, rtol=1e-10, atol=1e-12)
    G = ROBOT.numpy.gravity_vector(tr0.x[-1, :3], ROBOT.params)
    assert np.allclose(1500 * (q_goal - tr0.x[-1, :3]), G, rtol=1e-6, atol=1e-9)
    assert np.abs(q_goal - tr0.x[-1, :3]).max() > 1e-4


def test_backstepping_drives_s_and_e_to_zero_along_the_lyapunov_function(rng):
    """V = 1/2 s^T M s + 1/2 e^T e, V' = -s^T K_d s - e^T Lambda e: V decreases and V + int W is constant."""
    T = 2.0
    ref = JointReference(slide_figure_eight(), T)
    ctrl = Backstepping(ref)
    t = _grid(T, levels=START)
    qd, dqd, _ = ref.joint(t[:1])
    x0 = np.concatenate([qd[0] + rng.uniform(-0.02, 0.02, 3), dqd[0] + rng.uniform(-0.2, 0.2, 3)])
    tr = track(ctrl, t, x0, rtol=1e-10, atol=1e-12)
    e, de, s = ctrl.sliding_variables(t, tr.x)
    assert np.abs(e[0]).max() > 1e-3
    assert np.abs(e[-1]).max() < 1e-9 and np.abs(s[-1]).max() < 1e-8
    V, W = ctrl.lyapunov(t, tr.x, params=ROBOT.params)
    assert np.diff(V).max() <= 1e-9 * V[0]
    balance = V - V[0] + _dissipated(t, W)
    assert np.abs(balance).max() < 1e-5 * V[0]


def test_adaptive_lyapunov_function_is_non_increasing_and_tracking_converges():
    """V = 1/2 s^T M s + 1/2 e^T e + 1/2 pi~^T R pi~ is non-increasing, the error decays, pi_hat need not converge."""
    T = 20.0
    ref = JointReference(slide_figure_eight(), T)
    ctrl = AdaptiveBackstepping(ref)  # pi_hat(0) = 0.5 pi
    t = _grid(T, dt=2e-3, levels=START)
    tr = track(ctrl, t)
    V, W = ctrl.lyapunov(t, tr.x, tr.z, ROBOT.params)
    assert np.diff(V).max() <= 1e-9 * V[0]
    balance = V - V[0] + _dissipated(t, W)
    assert np.abs(balance).max() < 1e-5 * V[0]
    assert _rms(tr, T - 3, T) < 0.5 * _rms(tr, 0.5, 3.5)
    frozen = track(AdaptiveBackstepping(ref, adapt=False), t)
    assert _rms(tr, T - 3, T) < 0.5 * _rms(frozen, T - 3, T)
    assert np.abs(tr.z[-1] / PI_TRUE - 1).max() > 0.2  # bounded, but not converged


def test_slides_update_sign_makes_the_lyapunov_function_grow():
    """pi_hat' = +R^-1 Y^T s with s = q' - q'_r gives V' = -W + 2 s^T Y pi~: V increases (and the estimate of
    the rear-arm inertia I_b is driven negative, a non-physical model)."""
    T = 2.0
    ref = JointReference(slide_figure_eight(), T)
    ctrl = AdaptiveBackstepping(ref, update="slides")
    t = _grid(T, dt=2e-3, levels=START)
    tr = track(ctrl, t)
    V, _ = ctrl.lyapunov(t, tr.x, tr.z, ROBOT.params)
    assert V[-1] > 1.05 * V[0]
    assert tr.z[-1, 1] < 0


@pytest.mark.parametrize("factor", [1.2, 0.8])
def test_wrong_model_degrades_computed_torque_but_not_adaptive_tracking(factor):
    """+-20 % on m_n and m_B: computed torque keeps a persistent error; the adaptive law's error keeps falling
    and ends well below the same law with its estimates frozen at the wrong model."""
    T = 30.0
    ref = JointReference(slide_circle(), T)
    t = np.linspace(0.0, T, 3001)
    wrong = _wrong(factor)
    ct_exact = track(ComputedTorque(ref), t)
    ct_wrong = track(ComputedTorque(ref, model=wrong), t)
    assert _rms(ct_wrong, 5, T) > 1e-4
    assert _rms(ct_wrong, 5, T) > 1e3 * _rms(ct_exact, 5, T)
    pi_wrong = wrong.numpy.dynamic_parameters(wrong.params)
    adaptive = track(AdaptiveBackstepping(ref, model=wrong, pi0=pi_wrong), t)
    frozen = track(AdaptiveBackstepping(ref, model=wrong, pi0=pi_wrong, adapt=False), t)
    assert _rms(adaptive, T - 5, T) < 0.25 * _rms(adaptive, 0, 5)
    assert _rms(adaptive, T - 5, T) < 0.25 * _rms(frozen, T - 5, T)
    assert _rms(adaptive, T - 5, T) < 1e-3 * _rms(ct_wrong, T - 5, T)


def test_backends_agree():
    """casadi (one CVODES call) and scipy (solve_ivp on the numeric callback) on a short adaptive run."""
    T = 0.2
    ref = JointReference(slide_figure_eight(), T)
    ctrl = AdaptiveBackstepping(ref)
    t = np.linspace(0.0, T, 201)
    a = track(ctrl, t, backend="casadi", rtol=1e-10, atol=1e-12)
    b = track(ctrl, t, backend="scipy", rtol=1e-10, atol=1e-12)
    assert np.abs(a.x[:, :3] - b.x[:, :3]).max() < 1e-8
    assert np.abs(a.z - b.z).max() < 1e-9
    assert np.abs(a.u - b.u).max() < 1e-4 * np.abs(a.u).max()


# ---------------------------------------------------------------------------------------------- excitation
def test_excitation_rank_condition_and_time_constants(rng):
    """Constant Y: Sigma = Delta Y^T Y exactly; a rank-2 Y gives rank 2 at any tolerance above rounding."""
    t = np.linspace(0.0, 10.0, 1001)
    A = rng.normal(size=(3, 3))
    ex = excitation(t, np.broadcast_to(A, (t.size, 3, 3)), 2.0, step=1.0)
    sv = np.linalg.svd(2.0 * A.T @ A, compute_uv=False)
    assert np.allclose(ex.singular_values, sv, rtol=1e-10)
    assert (ex.rank == 3).all() and np.allclose(ex.condition, sv[0] / sv[-1])
    assert np.allclose(ex.time_constants(30.0, 50.0), 2.0 * 1500.0 / sv)
    B = A.copy()
    B[:, 2] = B[:, 0] + 1e-4 * rng.normal(size=3)   # nearly dependent columns: sigma_3 / sigma_1 ~ 1e-9
    ex2 = excitation(t, np.broadcast_to(B, (t.size, 3, 3)), 2.0, rtol=1e-3)
    assert (ex2.rank == 2).all()
    assert (excitation(t, np.broadcast_to(B, (t.size, 3, 3)), 2.0, rtol=1e-12).rank == 3).all()


def test_figure_eight_excites_more_than_the_circle():
    """Sigma along the references: the circle's is nearly rank one (gravity dominates), the figure-eight's z
    oscillation lifts the inertial directions by orders of magnitude; neither reaches a well-conditioned rank 3."""
    out = {}
    for path in (slide_circle(), slide_figure_eight()):
        ref = JointReference(path, 10.0)
        t = np.linspace(0.0, 10.0, 10001)
        q, dq, ddq = ref.joint(t)
        Y = ROBOT.numpy.regressor(q, dq, ddq, ROBOT.params)
        out[path.name] = excitation(t, Y, 5.0, step=1.0)
    assert (out["circle"].condition > 1e5).all() and (out["figure8"].condition < 1e4).all()
    assert (out["figure8"].rank == 2).all() and (out["circle"].rank <= 2).all()


def test_runtime_imports_no_sympy_or_jinja2():
    code = ("import sys, dynagen.systems.delta, dynagen.course.experiments.delta, dynagen.identification, "
            "dynagen.systems.delta.exciting, dynagen.course.experiments.delta_identification, dynagen.sweep; "
            "heavy = [m for m in ('sympy', 'jinja2') if m in sys.modules]; assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True)
