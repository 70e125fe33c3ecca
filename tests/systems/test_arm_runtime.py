"""A robot arm at run time: limits, inverse kinematics, Cartesian references, the generic laws, the payload.

The Panda's committed generated modules are used; answers are checked against closed forms (the error of
computed torque with the exact model, the crossing time of a sinusoid), the forward kinematics, and Pinocchio
(the payload).
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from dynagen.course.experiments.arm import READY, hand_circle
from dynagen.laws import ComputedTorque, PDGravity
from dynagen.limits import LimitError, check_joint_motion
from dynagen.simulate import track
from dynagen.systems.arm import Arm, UnreachableError
from dynagen.trajectories import sinusoids


@pytest.fixture(scope="module")
def panda():
    return Arm("panda")


def test_inverse_kinematics_reaches_what_forward_kinematics_gives(panda, rng):
    q_true = READY + rng.uniform(-0.3, 0.3, (40, 7))
    targets, _ = panda.pose(q_true)
    # In path order (sorted by the first joint's offset), so the solver's continuation has a path to follow.
    targets = targets[np.argsort(q_true[:, 0])]
    q = panda.inverse_kinematics(targets, READY)
    p, _ = panda.pose(q)
    assert np.abs(p - targets).max() < 1e-11
    # Nearest to the posture among the solutions: the null-space part of (posture - q) vanishes.
    J = panda.jacobian(q)[:, :3]
    N = np.eye(7) - np.linalg.pinv(J) @ J
    assert np.abs(np.einsum("kij,kj->ki", N, READY - q)).max() < 1e-8
    with pytest.raises(UnreachableError, match="cannot reach target 0 .*2.0"):
        panda.inverse_kinematics([[2.0, 0.0, 0.5]], READY)


def test_a_cartesian_reference_follows_its_path_within_the_limits(panda):
    ref = panda.cartesian_reference(hand_circle(panda, 0.1, 4.0), 4.0, q0=READY)
    assert ref.fit_error < 1e-6
    assert ref.usage.worst() < 0.95
    t = np.linspace(0.0, 4.0, 161)
    q, dq, _ = ref.joint(t)
    p, _ = panda.pose(q)
    np.testing.assert_allclose(p, ref.path.evaluate(t, 0)[0], atol=1e-6)
    # Rest to rest: the lap starts and ends at rest, but for the series' residual: of the joint positions at the
    # inverse kinematics' samples, times the fastest harmonic's frequency (with a factor 2 for the samples' gaps).
    ts, qs = ref.samples
    residual = np.abs(ref.joint(ts)[0] - qs).max()
    bound = 2 * ref.harmonics * (2 * np.pi / 4.0) * residual
    assert 0 < np.abs(dq[[0, -1]]).max() <= bound < 1e-4
    # The same circle in 1 s needs joint 6 faster than its 2.61 rad/s (less the 5 % margin): refused, named.
    with pytest.raises(LimitError, match=r"panda_joint6 leaves its velocity limit at t = 0\.3\d* s"):
        panda.cartesian_reference(hand_circle(panda, 0.1, 1.0), 1.0, q0=READY)


def test_track_refuses_a_reference_outside_the_plants_joint_box(panda):
    """Joint 4 moves as -1.5 + 2 sin t; its upper limit -0.0698 rad is crossed at t = asin(0.7151) = 0.7972 s."""
    q = [[] for _ in range(7)]
    q[3] = [(2.0, 1.0, 0.0)]
    ref = sinusoids(READY + np.r_[0, 0, 0, -1.5 - READY[3], 0, 0, 0], q, "too far")
    law = ComputedTorque(panda, ref, kp=100.0, kd=20.0)
    t = np.linspace(0.0, 2.0, 2001)
    crossing = math.asin((1.5 - 0.0698) / 2.0)
    with pytest.raises(LimitError, match="panda_joint4 leaves its position limit") as exc:
        track(panda, law, t)
    t_named = float(str(exc.value).split("t = ")[1].split(" s")[0])
    assert crossing <= t_named <= crossing + 1e-3 + 1e-12
    # Inside the box the same law runs.
    track(panda, law, t[:700])


def test_check_joint_motion_names_the_first_violation_in_time(panda):
    t = np.linspace(0, 1, 11)
    q = np.tile(READY, (11, 1))
    dq = np.zeros((11, 7))
    tau = np.zeros((11, 7))
    dq[7, 2] = 3.0        # joint 3 over its 2.175 rad/s at t = 0.7
    tau[4, 5] = -13.0     # joint 6 over its 12 N m at t = 0.4: first
    with pytest.raises(LimitError, match=r"panda_joint6 leaves its effort limit at t = 0\.4 s: -13 N m"):
        check_joint_motion(panda, t, q, dq, tau)
    tau[4, 5] = 0
    with pytest.raises(LimitError, match=r"panda_joint3 leaves its velocity limit at t = 0\.7 s"):
        check_joint_motion(panda, t, q, dq, tau)
    dq[7, 2] = np.nan
    with pytest.raises(LimitError, match="panda_joint3"):
        check_joint_motion(panda, t, q, dq, tau)


def test_computed_torque_on_the_panda_follows_its_error_equation(panda):
    """With the exact model, e'' + K_D e' + K_P e = 0: from an offset e0 at rest, e = e0 (1 + w t) exp(-w t)."""
    kp, kd = 100.0, 20.0   # critically damped, w = 10 rad/s
    ref = sinusoids(READY, [[] for _ in range(7)], "ready")
    law = ComputedTorque(panda, ref, kp=kp, kd=kd)
    t = np.linspace(0.0, 1.0, 201)
    e0 = np.array([0.05, -0.04, 0.03, 0.02, -0.05, 0.04, 0.06])
    x0 = np.concatenate([READY - e0, np.zeros(7)])
    res = track(panda, law, t, x0=x0, rtol=1e-10, atol=1e-12)
    e = READY - res.x[:, :7]
    closed = e0[None] * ((1 + 10 * t) * np.exp(-10 * t))[:, None]
    assert np.abs(e - closed).max() < 1e-7


def test_pd_with_gravity_holds_the_arm_still_at_its_set_point(panda):
    ref = sinusoids(READY, [[] for _ in range(7)], "ready")
    law = PDGravity(panda, ref, kp=np.full(7, 200.0), kd=np.full(7, 30.0))
    res = track(panda, law, np.linspace(0.0, 3.0, 31), x0=np.concatenate([READY + 0.05, np.zeros(7)]), rtol=1e-9,
                atol=1e-11)
    assert np.abs(res.x[-1, :7] - READY).max() < 1e-3
    # The torque at rest on the set point is the gravity vector.
    np.testing.assert_allclose(res.u[-1], panda.numpy.gravity_vector(res.x[-1, :7], panda.params), atol=0.1)


_PAYLOAD_SCRIPT = '''
from dynagen.authoring import TreeSystem

def build():
    s = TreeSystem.from_urdf({urdf!r}, "rpr_payload")
    s.payload("tip", 0.8, com=(0.01, -0.02, 0.03))
    s.armature([0.01, 0.02, 0.03])
    s.dynamics()
    s.regressor()
    return s
'''


def test_a_payload_and_armature_agree_with_pinocchio(tmp_path, rng):
    """A point mass on the tip link: Pinocchio with that inertia appended to the last body; armature in its model."""
    pin = pytest.importorskip("pinocchio")
    from pathlib import Path

    from dynagen.model import Model

    rpr = (Path(__file__).parent / "data" / "rpr.urdf").read_text()  # the arm of test_arms' URDF test
    urdf = tmp_path / "rpr.urdf"
    urdf.write_text(rpr)
    script = tmp_path / "rpr_payload.py"
    script.write_text(_PAYLOAD_SCRIPT.format(urdf=str(urdf)))
    res = subprocess.run([sys.executable, "-m", "dynagen.cli", "derive", str(script), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    model = Model("rpr_payload", path=tmp_path / "out")
    pm = pin.buildModelFromXML(rpr)
    # The tip sits 0.1 m along x of the wrist body's frame; the payload 0.8 kg at (0.01, -0.02, 0.03) from it.
    pm.inertias[3] = pm.inertias[3] + pin.Inertia(0.8, np.array([0.11, -0.02, 0.03]), np.zeros((3, 3)))
    pm.armature[:] = [0.01, 0.02, 0.03]
    pd = pm.createData()
    P = model.params
    pi = model.numpy.dynamic_parameters(P)
    np.testing.assert_allclose(pi[20:30], pm.inertias[3].toDynamicParameters(), rtol=1e-12, atol=1e-14)
    heavier = model.with_params(m_payload=1.5)
    assert heavier.numpy.dynamic_parameters(heavier.params)[20] == pytest.approx(pm.inertias[3].mass + 0.7)
    for _ in range(10):
        q, v, a = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3)
        q[1] = rng.uniform(-0.2, 0.3)
        qp = pin.integrate(pm, pin.neutral(pm), q)
        ref = pin.rnea(pm, pd, qp, v, a)
        np.testing.assert_allclose(model.numpy.inverse_dynamics(q, v, a, P), ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.numpy.regressor(q, v, a, P) @ pi, ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.numpy.base_regressor(q, v, a, P) @ model.numpy.base_parameters(P), ref,
                                   rtol=1e-10, atol=1e-11)
        tau = rng.uniform(-5, 5, 3)
        np.testing.assert_allclose(model.numpy.forward_dynamics(np.concatenate([q, v]), tau, P)[3:],
                                   pin.aba(pm, pd, qp, v, tau), rtol=1e-11, atol=1e-11)
