"""Delta robot kinematics: the generated functions, the runtime checks, the working volume, the slides.

Mathematics first (FK o IK = id, J and J' against finite differences of the
generated FK, the joint reference against J and J'), then the backends
agreeing, hand-checked cases, the error messages, and the slides' claims.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from dynagen.course.slides import GOAL_POINT, slide_path_checks
from dynagen.systems.delta import (
    JOINT_RANGE,
    AssemblyError,
    DeltaRobot,
    JointLimitError,
    SingularConfigurationError,
    SingularityWarning,
    UnreachableError,
    working_volume_study,
)
from dynagen.generated import delta_casadi as dc
from dynagen.generated import delta_numpy as dn
from _repo import load_derivation

P = dn.DEFAULT_PARAMS
#: The generated functions of derivations/delta_kinematics.py (the module also holds the dynamics').
KINEMATICS = ("forward_kinematics", "forward_kinematics_margins", "inverse_kinematics", "inverse_kinematics_margins",
              "constraint", "elbow_points", "constraint_jacobians", "jacobian_at", "jacobian", "jacobian_dot",
              "joint_reference")
L_A, R, L_B = (float(P[dn.PARAM_NAMES.index(n)]) for n in ("l_A", "R", "l_B"))


@pytest.fixture(scope="module")
def robot():
    return DeltaRobot()


def _working_joints(rng, n, robot, tol=0.05):
    """Seeded joint samples inside the working region: the joint box, elbow-out, away from singularities."""
    q = rng.uniform(*JOINT_RANGE, size=(int(n * 1.3), 3))
    X = dn.forward_kinematics(q, P)
    _, Phi_q = dn.constraint_jacobians(q, X, P)
    diag = np.diagonal(Phi_q, axis1=-2, axis2=-1) / (2 * L_A * L_B)
    s_X, _ = robot.singularity_measures(q, X)
    keep = (diag <= -tol).all(axis=-1) & (s_X >= tol)
    assert keep.sum() >= n
    return q[keep][:n], X[keep][:n]


# ------------------------------------------------------------------------------- FK o IK
def test_fk_ik_round_trips(rng, robot):
    q, X = _working_joints(rng, 10_000, robot)
    assert np.abs(dn.inverse_kinematics(X, P) - q).max() < 1e-10
    # Independent sampling in Cartesian space: a box around the volume, kept where the exact test accepts.
    Xb = rng.uniform([-0.35, -0.35, -0.58], [0.35, 0.35, -0.1], size=(25_000, 3))
    Xb = Xb[robot.in_working_volume(Xb)][:10_000]
    assert len(Xb) == 10_000
    assert np.abs(robot.forward_kinematics(robot.inverse_kinematics(Xb)) - Xb).max() < 1e-10
    assert np.abs(dn.constraint(q, X, P)).max() < 1e-12


def test_batched_shapes(rng, robot):
    q, X = _working_joints(rng, 24, robot)
    q4 = q.reshape(2, 3, 4, 3)
    assert robot.forward_kinematics(q4).shape == (2, 3, 4, 3)
    assert robot.jacobian(q4).shape == (2, 3, 4, 3, 3)
    assert np.allclose(robot.inverse_kinematics(X.reshape(4, 6, 3)), q.reshape(4, 6, 3), atol=1e-12)
    assert dn.forward_kinematics_margins(q4, P)[0].shape == (2, 3, 4)


# ------------------------------------------------------------------------------- J, J', reference
def test_jacobian_matches_finite_differences(rng, robot):
    q, _ = _working_joints(rng, 300, robot)
    h = 1e-6
    J = dn.jacobian(q, P)
    fd = np.stack([(dn.forward_kinematics(q + h * e, P) - dn.forward_kinematics(q - h * e, P)) / (2 * h)
                   for e in np.eye(3)], axis=-1)
    assert np.abs(J - fd).max() < 1e-8
    X = dn.forward_kinematics(q, P)
    assert np.abs(dn.jacobian_at(q, X, P) - J).max() < 1e-12


def test_jacobian_dot_matches_finite_differences(rng, robot):
    q, _ = _working_joints(rng, 300, robot, tol=0.15)
    dq = rng.normal(size=q.shape)
    ddq = rng.normal(size=q.shape)
    Jd = dn.jacobian_dot(q, dq, P)
    h = 1e-6
    fd = (dn.jacobian(q + h * dq, P) - dn.jacobian(q - h * dq, P)) / (2 * h)
    assert np.abs(Jd - fd).max() < 1e-7
    # X'' = J q'' + J' q' along q(t) = q + t q' + t^2/2 q'', by a second difference of the generated FK.
    k = 1e-4

    def path(t):
        return dn.forward_kinematics(q + t * dq + 0.5 * t**2 * ddq, P)

    ddX_fd = (path(k) - 2 * path(0.0) + path(-k)) / k**2
    ddX = np.einsum("...ij,...j->...i", dn.jacobian(q, P), ddq) + np.einsum("...ij,...j->...i", Jd, dq)
    assert np.abs(ddX - ddX_fd).max() < 1e-5


def test_joint_reference_inverts_J_and_Jdot(rng, robot):
    q, X = _working_joints(rng, 500, robot)
    dX = rng.normal(scale=0.5, size=X.shape)
    ddX = rng.normal(scale=5.0, size=X.shape)
    qr, dqr, ddqr = robot.joint_reference(X, dX, ddX)
    J = dn.jacobian(q, P)
    dq = np.linalg.solve(J, dX[..., None])[..., 0]
    Jd = dn.jacobian_dot(q, dq, P)
    ddq = np.linalg.solve(J, (ddX - np.einsum("...ij,...j->...i", Jd, dq))[..., None])[..., 0]
    assert np.abs(qr - q).max() < 1e-10
    assert np.abs(dqr - dq).max() < 1e-9 * max(1.0, np.abs(dq).max())
    assert np.abs(ddqr - ddq).max() < 1e-9 * max(1.0, np.abs(ddq).max())


# ------------------------------------------------------------------------------- backends agree
def test_numpy_equals_casadi(rng, robot):
    q, X = _working_joints(rng, 12, robot)
    dq, dX, ddX = (rng.normal(size=q.shape) for _ in range(3))
    args = {"q": q, "X": X, "dq": dq, "dX": dX, "ddX": ddX}
    checked = 0
    assert set(KINEMATICS) <= set(dc.FUNCTION_NAMES)
    for name in KINEMATICS:
        fn_np = getattr(dn, name)
        fn_ca = getattr(dc, name)
        names = [fn_ca.name_in(i) for i in range(fn_ca.n_in())]
        for k in range(len(q)):
            inputs = [args[n][k] if n != "params" else P for n in names]
            ref = fn_np(*inputs)
            ref = ref if isinstance(ref, tuple) else (ref,)
            out = fn_ca(*inputs)
            out = out if isinstance(out, (tuple, list)) else (out,)
            for a, b in zip(ref, out):
                b = np.array(b, dtype=float).reshape(np.shape(a))
                assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(a).max()), (name, k)
                checked += 1
    assert checked >= 12 * len(KINEMATICS)


# ------------------------------------------------------------------------------- hand-checked cases
def _axis_angle(z):
    """Joint angle for a platform point on the z axis, from the 2-D geometry of one arm plane.

    In the plane (r, z) of a chain the motor is at (R, 0) and the platform at (0, z); the elbow sits at
    distance l_A from the motor and l_B from the platform. By the law of cosines the angle gamma at the
    motor between the elbow and the platform has cos(gamma) = (l_A^2 + d^2 - l_B^2) / (2 l_A d), and the
    elbow direction is the motor-to-platform direction turned by +gamma (elbow out), at angle -alpha.
    """
    d = math.hypot(R, z)
    psi = math.atan2(z, -R)
    gamma = math.acos((L_A**2 + d**2 - L_B**2) / (2 * L_A * d))
    return -(psi + gamma)


@pytest.mark.parametrize("z", [-0.2, -0.3, -0.45, -0.55])
def test_point_on_axis_gives_three_equal_angles(robot, z):
    q = robot.inverse_kinematics([0.0, 0.0, z])
    assert q[0] == pytest.approx(q[1], abs=1e-13) and q[1] == pytest.approx(q[2], abs=1e-13)
    assert q[0] == pytest.approx(_axis_angle(z), abs=1e-12)


def test_home_position(robot):
    # Rear arms horizontal: the elbows on a circle of radius R + l_A, the platform on the axis below.
    z_home = -math.sqrt(L_B**2 - (R + L_A) ** 2)
    assert np.allclose(robot.forward_kinematics([0.0, 0.0, 0.0]), [0.0, 0.0, z_home], atol=1e-15)
    assert np.allclose(robot.inverse_kinematics([0.0, 0.0, z_home]), 0.0, atol=1e-12)
    # Symmetry: chain 1 moves X in its own vertical plane only, so J[1, 0] = 0.
    J = robot.jacobian([0.0, 0.0, 0.0])
    assert abs(J[1, 0]) < 1e-15
    assert np.allclose(robot.numpy.elbow_points(np.zeros(3), P)[0], [R + L_A, 0.0, 0.0])


def test_point_just_out_of_reach_names_every_chain(robot):
    z = -0.59
    short = math.hypot(R, z) - (L_A + L_B)  # on the axis every chain misses by d - (l_A + l_B)
    assert 0 < short < 0.01
    with pytest.raises(UnreachableError) as err:
        robot.inverse_kinematics([0.0, 0.0, z])
    e = err.value
    assert e.chains == (1, 2, 3)
    assert all(v == pytest.approx(short, abs=1e-14) for v in e.shortfall.values())
    for c in (1, 2, 3):
        assert f"chain {c} cannot close by {short:.6g} m" in str(e)


def test_point_out_of_reach_of_one_chain(robot):
    # Along -x at z = -0.3, chain 1 (at theta = 0) is the first to fail; its arm plane contains X.
    x, z = -0.40, -0.3
    short = math.hypot(x - R, z) - (L_A + L_B)
    with pytest.raises(UnreachableError) as err:
        robot.inverse_kinematics([x, 0.0, z])
    assert err.value.chains == (1,)
    assert err.value.shortfall[1] == pytest.approx(short, abs=1e-14)
    msg = str(err.value)
    assert f"chain 1 cannot close by {short:.6g} m" in msg and "chain 2" not in msg and "chain 3" not in msg
    # Too near the motor: even the farthest elbow position is closer than l_B.
    u, zz = 0.05, -0.05
    with pytest.raises(UnreachableError, match="chain 1 cannot close by .* nearer than the forearm") as err:
        robot.inverse_kinematics([R + u, 0.0, zz])
    assert err.value.shortfall[1] == pytest.approx(L_B - (math.hypot(u, zz) + L_A), abs=1e-14)
    # In a batch, the message names the first bad point and counts them.
    with pytest.raises(UnreachableError, match=r"batch index \(1,\).*2 of 3 points"):
        robot.inverse_kinematics([[0.0, 0.0, -0.3], [x, 0.0, z], [0.0, 0.0, -0.59]])


def test_forward_kinematics_refuses_spheres_that_do_not_meet(robot):
    q = np.array([-2.89282327, 0.17963164, -0.25550018])
    C = dn.elbow_points(q, P)
    a, b, c = (np.linalg.norm(C[i] - C[j]) for i, j in ((0, 1), (1, 2), (2, 0)))
    area = 0.5 * np.linalg.norm(np.cross(C[1] - C[0], C[2] - C[0]))
    circumradius = a * b * c / (4 * area)
    assert circumradius > L_B
    with pytest.raises(AssemblyError, match="do not meet") as err:
        robot.forward_kinematics(q)
    assert err.value.shortfall == pytest.approx(circumradius - L_B, abs=1e-12)
    assert f"{circumradius - L_B:.6g} m" in str(err.value)


def test_forward_kinematics_margin_and_branch(rng, robot):
    """margin = l_B - circumradius of the elbow triangle; the chosen root lies below the elbows' plane."""
    q, X = _working_joints(rng, 500, robot)
    C = dn.elbow_points(q, P)
    e1, e2 = C[:, 1] - C[:, 0], C[:, 2] - C[:, 0]
    a, b, c = (np.linalg.norm(v, axis=-1) for v in (e1, C[:, 2] - C[:, 1], e2))
    n = np.cross(e1, e2)
    circumradius = a * b * c / (2 * np.linalg.norm(n, axis=-1))
    assert np.abs(dn.forward_kinematics_margins(q, P)[1] - (L_B - circumradius)).max() < 1e-12
    n = n * np.sign(n[:, 2:3])  # upward normal of the elbow plane
    assert (np.einsum("ij,ij->i", X - C[:, 0], n) < 0).all()


def test_singularity_checks_raise_and_warn(robot):
    # Near the lowest point of the axis every rear arm and forearm are aligned: serial singularity.
    def z_at(eps):
        return -math.sqrt((L_A + L_B - eps) ** 2 - R**2)

    X_sing = np.array([0.0, 0.0, z_at(1e-9)])
    with pytest.raises(SingularConfigurationError, match="serial singularity") as err:
        robot.joint_reference(X_sing, np.zeros(3), np.zeros(3))
    assert err.value.kind == "serial" and err.value.measure < robot.singular_tol
    X_near = np.array([0.0, 0.0, z_at(1e-5)])
    with pytest.warns(SingularityWarning, match="s_q"):
        robot.joint_reference(X_near, np.zeros(3), np.zeros(3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot.jacobian([0.3, 0.3, 0.3])
    # s_q on the elbow-out branch is sqrt(Delta_i) / (2 l_A l_B).
    disc = dn.inverse_kinematics_margins(X_near, P)[0]
    s_X, s_q = robot.singularity_measures(robot.inverse_kinematics(X_near), X_near)
    assert s_q == pytest.approx(np.sqrt(disc).min() / (2 * L_A * L_B), rel=1e-9)
    assert 0 < s_X <= 1


def test_non_finite_inputs_are_refused(robot):
    with pytest.raises(ValueError, match="must be finite"):
        robot.inverse_kinematics([0.0, np.nan, -0.3])
    with pytest.raises(ValueError, match="must be finite"):
        robot.forward_kinematics([0.0, np.inf, 0.0])
    assert not robot.reachable([0.0, np.nan, -0.3])


def test_parameters_by_name(robot):
    longer = DeltaRobot(l_B=0.45)
    assert longer.param("l_B") == 0.45 and longer.reach == pytest.approx(R + L_A + 0.45)
    assert longer.reachable([0.0, 0.0, -0.59]) and not robot.reachable([0.0, 0.0, -0.59])
    with pytest.raises(KeyError, match="no parameter"):
        DeltaRobot(L_B=0.4)
    with pytest.raises(ValueError, match="l_A must be > 0"):
        DeltaRobot(l_A=-0.2)
    assert DeltaRobot().param("I_A") == pytest.approx(0.1 * 0.2**2 / 3, rel=1e-15)


# ------------------------------------------------------------------------------- the joint box
def _elbow(i, a):
    """Elbow of chain i (1, 2, 3) at joint angle a, by the slides' eq. (1): the arm plane at 2 pi (i - 1) / 3."""
    th = 2 * math.pi * (i - 1) / 3
    rho = R + L_A * math.cos(a)
    return np.array([rho * math.cos(th), rho * math.sin(th), -L_A * math.sin(a)])


DEG90 = (-math.pi / 2, math.pi / 2)


def test_joint_box_is_part_of_the_model(robot):
    # The default is the project's assumption [-45, 120] deg on every joint (the slides give none).
    assert JOINT_RANGE == (math.radians(-45), math.radians(120))
    assert np.array_equal(robot.joint_range, np.tile(JOINT_RANGE, (3, 1)))
    narrow = DeltaRobot(joint_range=DEG90, warn_tol=0.1)
    assert np.array_equal(narrow.joint_range, np.tile(DEG90, (3, 1)))
    # with_params copies keep the box and the tolerances; with_joint_range changes only the box.
    longer = narrow.with_params(l_B=0.45)
    assert longer.param("l_B") == 0.45 and np.array_equal(longer.joint_range, narrow.joint_range)
    assert longer.warn_tol == 0.1 and longer.singular_tol == narrow.singular_tol
    wide = narrow.with_joint_range(JOINT_RANGE)
    assert np.array_equal(wide.joint_range, robot.joint_range) and wide.warn_tol == 0.1
    assert np.array_equal(narrow.joint_range, np.tile(DEG90, (3, 1)))
    per_joint = DeltaRobot(joint_range=[JOINT_RANGE, JOINT_RANGE, (-0.5, 1.5)])
    assert per_joint.joint_range[2].tolist() == [-0.5, 1.5] and per_joint.joint_range[0].tolist() == list(JOINT_RANGE)
    with pytest.raises(ValueError, match="read-only"):
        narrow.joint_range[0, 0] = 0.0
    for bad in [(1.0, -1.0), (0.0, np.inf), (0.0, 1.0, 2.0), [[0, 1], [0, 1]]]:
        with pytest.raises(ValueError, match="joint_range"):
            DeltaRobot(joint_range=bad)


def test_inverse_kinematics_refuses_angles_outside_the_joint_box(robot):
    """The slides' goal (0, 0.3, -0.3) needs 98.44 deg on joint 3: inside the default box, not inside +-90 deg."""
    q = robot.inverse_kinematics(GOAL_POINT)
    # Independent route: chain 3's elbow at that angle lies l_B from the goal (eq. 1, the arm at 240 deg).
    assert np.linalg.norm(np.asarray(GOAL_POINT) - _elbow(3, q[2])) == pytest.approx(L_B, abs=1e-12)
    assert math.degrees(q[2]) == pytest.approx(98.4385, abs=1e-4) and np.degrees(q).max() == math.degrees(q[2])
    narrow = DeltaRobot(joint_range=DEG90)
    with pytest.raises(JointLimitError) as info:
        narrow.inverse_kinematics(GOAL_POINT)
    e = info.value
    assert isinstance(e, ValueError)
    assert e.joints == (3,) and e.joint == 3 and e.angle == q[2] and e.box == DEG90
    assert e.excess == {3: pytest.approx(q[2] - math.pi / 2, abs=1e-15)}
    assert e.point.tolist() == list(GOAL_POINT) and np.array_equal(e.q, q) and e.index == () and e.count == 1
    msg = str(e)
    for part in ("X = [ 0.   0.3 -0.3] m", "joint 3 at 98.4385 deg (1.71808 rad)", "[-90, 90] deg",
                 "[-1.5708, 1.5708] rad"):
        assert part in msg, (part, msg)
    assert "joint 1" not in msg and "joint 2" not in msg
    # The same box given for one call; a per-joint box names every joint outside (joint 1 is at 58.44 deg).
    with pytest.raises(JointLimitError, match="joint 3 at 98.4385 deg"):
        robot.inverse_kinematics(GOAL_POINT, joint_range=DEG90)
    with pytest.raises(JointLimitError) as info:
        robot.inverse_kinematics(GOAL_POINT, joint_range=[(-0.5, 1.0), JOINT_RANGE, DEG90])
    assert info.value.joints == (1, 3) and info.value.box == (-0.5, 1.0)
    assert info.value.excess[1] == pytest.approx(q[0] - 1.0, abs=1e-15)
    # In a batch: the first point outside, and the count.
    with pytest.raises(JointLimitError, match=r"batch index \(1,\).*2 of 3 configurations") as info:
        narrow.inverse_kinematics([[0.0, 0.0, -0.3], GOAL_POINT, GOAL_POINT])
    assert info.value.index == (1,) and info.value.count == 2
    # Reach is checked first: a point out of reach is an UnreachableError, whatever the box.
    with pytest.raises(UnreachableError):
        narrow.inverse_kinematics([0.0, 0.0, -0.59])
    # The joint reference and the exact working volume honour the same box.
    with pytest.raises(JointLimitError, match="joint 3"):
        narrow.joint_reference(np.asarray(GOAL_POINT), np.zeros(3), np.zeros(3))
    assert robot.in_working_volume(GOAL_POINT) and not narrow.in_working_volume(GOAL_POINT)
    assert not robot.in_working_volume(GOAL_POINT, joint_range=DEG90)
    assert narrow.within_joint_range(robot.inverse_kinematics([0.0, 0.0, -0.3]))


def test_working_volume_samples_the_robots_box():
    box = [JOINT_RANGE, JOINT_RANGE, (math.radians(-10), math.radians(60))]
    robot = DeltaRobot(joint_range=box)
    wv = robot.working_volume(samples=3000, seed=0)
    assert np.array_equal(wv.joint_range, robot.joint_range)
    lo, hi = wv.joints.min(axis=0), wv.joints.max(axis=0)
    assert lo[2] == math.radians(-10) and hi[2] == math.radians(60)  # the box's faces are sampled
    assert (wv.joints >= robot.joint_range[:, 0]).all() and (wv.joints <= robot.joint_range[:, 1]).all()
    # The exact test accepts every kept sample off the box's faces (on a face, FK then IK lands a rounding
    # error inside or outside: the box is compared exactly).
    off_faces = ((wv.joints - robot.joint_range[:, 0] > 1e-9) & (robot.joint_range[:, 1] - wv.joints > 1e-9)).all(1)
    assert off_faces.sum() > 1500 and robot.in_working_volume(wv.points[off_faces]).all()
    # The points of the default box's volume with joint 3 beyond 60 deg are outside this one.
    wide = DeltaRobot().working_volume(samples=3000, seed=0)
    beyond = wide.joints[:, 2] > math.radians(61)
    assert beyond.sum() > 100 and not robot.in_working_volume(wide.points[beyond]).any()


# ------------------------------------------------------------------------------- working volume, paths
@pytest.fixture(scope="module")
def volume(robot):
    return robot.working_volume(samples=15_000, seed=3)


def test_working_volume_contains_interior_and_excludes_beyond_reach(volume, robot):
    rng = np.random.default_rng(11)
    # Interior joint samples whose platform point has 1 cm of clearance in 26 directions by the exact
    # (inverse-kinematics) membership test: a joint-space margin alone does not give a Cartesian one,
    # since J compresses near the bottom of the volume (samples 0.15 rad inside the box came within 1 mm).
    lo, hi = JOINT_RANGE
    q = rng.uniform(lo + 0.1, hi - 0.1, size=(6000, 3))
    X = dn.forward_kinematics(q, P)
    dirs = np.array([[i, j, k] for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)])
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    interior = robot.in_working_volume(X)
    for d in dirs:
        interior &= robot.in_working_volume(X + 0.01 * d)
    assert interior.sum() > 2000
    assert volume.contains(X[interior]).all()
    d = rng.normal(size=(2000, 3))
    far = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(robot.reach, 1.5, size=(2000, 1))
    assert not volume.contains(far).any()
    assert not volume.contains([[0.0, 0.0, -0.60], [0.0, 0.0, 0.0]]).any()
    # r_alpha = 0.2 follows the exact volume closely, unlike the convex hull (see working_volume_study).
    box = rng.uniform(volume.points.min(axis=0), volume.points.max(axis=0), size=(20000, 3))
    exact = robot.in_working_volume(box)
    assert (volume.contains(box) != exact).mean() < 0.01


def test_slides_paths(volume):
    res = {r["name"]: r for r in slide_path_checks(volume=volume)}
    goal, circle, eight = res["point-to-point goal"], res["circle"], res["figure-eight"]
    assert goal["reachable"] and goal["alpha_shape"]["ok"] and goal["in_working_volume_exact"]
    assert eight["reachable"] and eight["in_joint_range"] and eight["alpha_shape"]["ok"]
    # The printed circle, 3 cm below the base, is out of reach of every chain, worst for chain 1 at t = 0.
    assert not circle["reachable"] and circle["unreachable_samples"] == circle["samples"]
    assert circle["failing_chains"] == [1, 2, 3] and circle["worst"]["chain"] == 1
    # Chain 1 at X = (0.08, 0, -0.03): the point is closer than l_B to its whole elbow circle.
    d = math.hypot(0.08 - R, -0.03)
    assert circle["worst"]["margin_m"] == pytest.approx((d + L_A) - L_B, abs=1e-12)
    z03 = circle["proposals"][0]
    assert z03["reachable"] and z03["alpha_shape"]["ok"] and z03["in_working_volume_exact"]


def test_working_volume_study_scores_the_solids(robot):
    res = working_volume_study(robot, samples=4000, seed=1, mc_points=20_000, alphas=(0.2,))
    exact, alpha, hull = res["exact_volume_m3"], res["solids"]["alpha=0.2"], res["solids"]["convex hull"]
    # The volume is not convex: the hull over-estimates it by far more than the alpha-shape errs.
    assert hull["volume_m3"] > 1.2 * exact
    assert abs(alpha["volume_m3"] - exact) < 0.05 * exact
    assert alpha["false_inside"] + alpha["false_outside"] < hull["false_inside"]
    # A volume built beforehand with the same samples and seed gives the same study, without building it again.
    wv = robot.working_volume(samples=4000, seed=1, alpha=0.2)
    assert working_volume_study(robot, seed=1, mc_points=20_000, alphas=(0.2,), volume=wv) == res
    with pytest.raises(ValueError, match="alpha = alphas"):
        working_volume_study(robot, alphas=(0.1,), volume=wv)


# ------------------------------------------------------------------------------- the slides' claims
def test_slides_eq1_eq2_against_derivation():
    import sympy as sp

    dk = load_derivation("delta_kinematics")
    from dynagen.symbolic.report import compare

    comps = {c.ref: c for c in dk.comparisons()}
    for i in (1, 2, 3):
        assert comps[f"eq. (1), chain {i}"].agrees
        # Eq. (2) prints (L_A sin(alpha) + z)^2 while eq. (1) has C_z = -L_A sin(alpha): the same square.
        assert comps[f"eq. (2), chain {i}"].agrees
    # The comparison can fail: a sign slip in C_z or in eq. (2)'s z term is caught.
    kin = dk.derive()
    a1 = dk.alpha[0]
    wrong_C = sp.Matrix([dk.R + dk.l_A * sp.cos(a1), 0, dk.l_A * sp.sin(a1)])
    assert not compare("x", "x", wrong_C, kin.C[0]).agrees
    wrong_phi = (dk.R + dk.l_A * sp.cos(a1) - dk.x) ** 2 + dk.y**2 + (dk.l_A * sp.sin(a1) - dk.z) ** 2 - dk.l_B**2
    assert not compare("x", "x", wrong_phi, kin.Phi[0]).agrees


def test_design_rules_as_printed_and_as_meant():
    assert R / L_A == pytest.approx(0.63, abs=1e-15)  # exactly on the bound r < 0.63
    assert R / L_A > 0.0484
    assert L_A / L_B == 0.5 < 1.75                     # b = l_A / l_B > 1.75 fails as printed
    assert L_B / L_A == 2.0 > 1.75                     # b = l_B / l_A holds


def test_runtime_imports_no_sympy_or_jinja2():
    code = ("import sys, dynagen.systems.delta, dynagen.generated.delta_numpy; "
            "heavy = [m for m in ('sympy', 'jinja2') if m in sys.modules]; assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_smallest_singular_value_is_the_svds_to_rounding():
    """The Gram-eigenvalue route against the SVD: random, ill-conditioned, rank-deficient and symmetric matrices
    (two equal singular values at the centre of the workspace), the Delta's own Phi_X, any batch shape."""
    from dynagen.systems.delta.robot import _smallest_singular_value as smallest

    rng = np.random.default_rng(7)
    A = rng.normal(size=(4000, 3, 3))
    U, _, Vt = np.linalg.svd(rng.normal(size=(300, 3, 3)))
    sv = np.stack([np.ones(300), np.logspace(0, -3, 300), np.logspace(-1, -9, 300)], axis=1)
    ill = U @ (sv[:, :, None] * Vt)
    rank2 = A[:50].copy()
    rank2[:, 2] = rank2[:, 0] + rank2[:, 1]
    robot = DeltaRobot()
    X = np.array([[0.0, 0.0, -0.3], [0.05, -0.02, -0.28], [0.0, 0.0, -0.4]])
    q = robot.inverse_kinematics(X)
    Phi_X, _ = robot.constraint_jacobians(q, X)
    for M in (A, ill, Phi_X, A[:24].reshape(2, 3, 4, 3, 3)):
        want = np.linalg.svd(M, compute_uv=False)[..., -1]
        got = smallest(M)
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=2e-12, atol=0)
    # At the centre the three forearms are symmetric: two singular values coincide (a double Gram eigenvalue).
    centre = np.linalg.svd(Phi_X[0], compute_uv=False)
    assert centre[1] == pytest.approx(centre[2], rel=1e-12) or centre[0] == pytest.approx(centre[1], rel=1e-12)
    np.testing.assert_allclose(smallest(rank2), 0.0, atol=1e-12 * np.abs(rank2).max())
    assert smallest(np.zeros((2, 3, 3))).tolist() == [0.0, 0.0]
    assert smallest(np.zeros((0, 3, 3))).shape == (0,)
    with pytest.raises(ValueError, match="square"):
        smallest(np.zeros((3, 2)))
