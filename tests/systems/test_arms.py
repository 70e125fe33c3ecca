"""Robot arms derived from URDF and DH by recursive Newton-Euler, checked against Pinocchio.

Pinocchio (``pin``) is the independent reference: it parses the same URDF itself and runs its own
algorithms (``crba``, ``rnea``, ``aba``, ``computeCoriolisMatrix``, ``computeJointTorqueRegressor``,
frame Jacobians). The committed generated modules are tested, at 100 random states in one batch call,
to 1e-10 relative to the largest entry of the reference.

dynagen takes a URDF angle within ``SNAP`` (1e-9 rad) of a multiple of pi/2 as that multiple (the UR5
writes pi/2 as 1.57079632679, 4.9e-12 short). Pinocchio is given the same reading by loading a copy of
the URDF with those angles written to full precision (done here, with the test's own code); the size of
the difference the reading makes is checked separately.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from _repo import DERIVATIONS, GENERATED, load_derivation  # noqa: E402
from dynagen.errors import DynagenError, RobotDescriptionError  # noqa: E402
from dynagen.kinematic_tree import DHRow, Inertial, KinematicTree  # noqa: E402
from dynagen.model import Model  # noqa: E402

ROBOTS = DERIVATIONS / "arms" / "robots"
N_STATES = 100


def _snapped_urdf(text: str) -> str:
    """The URDF with every rpy angle within 1e-9 of k pi/2 written as k pi/2 to full precision."""
    def fix(m):
        vals = []
        for tok in m.group(2).split():
            a = float(tok)
            k = round(a / (math.pi / 2))
            vals.append(repr(k * math.pi / 2) if abs(a - k * math.pi / 2) < 1e-9 else tok)
        return f'{m.group(1)}"{" ".join(vals)}"'
    return re.sub(r'(rpy=)"([^"]*)"', fix, text)


def _pin_model(urdf_text: str, locked=()):
    m = pin.buildModelFromXML(_snapped_urdf(urdf_text))
    if locked:
        m = pin.buildReducedModel(m, [m.getJointId(j) for j in locked], pin.neutral(m))
    return m


ARMS = {
    "panda": dict(urdf=(ROBOTS / "panda.urdf").read_text(), locked=("panda_finger_joint1", "panda_finger_joint2"),
                  frames=("panda_hand_tcp", "panda_link8")),
    "ur5": dict(urdf=(ROBOTS / "ur5.urdf").read_text(), locked=(), frames=("tool0",)),
    "puma560": dict(urdf=None, locked=(), frames=("tool",)),
}


@pytest.fixture(scope="module", params=sorted(ARMS))
def arm(request):
    name = request.param
    model = Model(name)
    spec = ARMS[name]
    if spec["urdf"] is None:
        # The DH arm: Pinocchio reads the URDF dynagen writes of its tree (the DH conversion itself is checked
        # against the product of DH matrices in test_dh_forward_kinematics_is_the_product_of_dh_matrices).
        urdf = _puma_tree().to_urdf()
    else:
        urdf = spec["urdf"]
    pm = _pin_model(urdf, spec["locked"])
    return name, model, pm, spec


def _states(model, rng, count=N_STATES):
    n = len(model.orderings["q"])
    lim = model.numpy.JOINT_LIMITS
    lo = np.array([l if l is not None else -np.pi for l in lim["lower"]])
    hi = np.array([u if u is not None else np.pi for u in lim["upper"]])
    q = rng.uniform(lo, hi, (count, n))
    return q, rng.uniform(-2, 2, (count, n)), rng.uniform(-5, 5, (count, n)), rng.uniform(-20, 20, (count, n))


def _rel(ours, ref):
    ours, ref = np.asarray(ours, float), np.asarray(ref, float)
    assert ours.shape == ref.shape, (ours.shape, ref.shape)
    return float(np.abs(ours - ref).max() / max(np.abs(ref).max(), 1e-300))


def _full(M):
    return np.triu(M) + np.triu(M, 1).T


def test_dynamics_agree_with_pinocchio(arm, rng):
    name, model, pm, _ = arm
    pd = pm.createData()
    P = model.params
    q, v, a, tau = _states(model, rng)
    n = q.shape[1]
    x = np.hstack([q, v])
    M = model.numpy.mass_matrix(q, P)
    C = model.numpy.coriolis_matrix(q, v, P)
    G = model.numpy.gravity_vector(q, P)
    ID = model.numpy.inverse_dynamics(q, v, a, P)
    FD = model.numpy.forward_dynamics(x, tau, P)
    E = model.numpy.energy(x, P)
    worst = {}
    for k in range(len(q)):
        ref = {
            "M": _full(pin.crba(pm, pd, q[k]).copy()),
            "C": pin.computeCoriolisMatrix(pm, pd, q[k], v[k]).copy(),
            "C dq": pin.rnea(pm, pd, q[k], v[k], np.zeros(n)) - pin.computeGeneralizedGravity(pm, pd, q[k]),
            "G": pin.computeGeneralizedGravity(pm, pd, q[k]).copy(),
            "inverse": pin.rnea(pm, pd, q[k], v[k], a[k]).copy(),
            "forward": pin.aba(pm, pd, q[k], v[k], tau[k]).copy(),
            "energy": pin.computeKineticEnergy(pm, pd, q[k], v[k]) + pin.computePotentialEnergy(pm, pd, q[k]),
        }
        ours = {"M": M[k], "C": C[k], "C dq": C[k] @ v[k], "G": G[k], "inverse": ID[k], "forward": FD[k, n:],
                "energy": E[k]}
        for key in ref:
            worst[key] = max(worst.get(key, 0.0), _rel(ours[key], ref[key]))
    assert max(worst.values()) < 1e-10, worst
    np.testing.assert_array_equal(FD[:, :n], v)


def test_regressor_agrees_with_pinocchio_column_by_column(arm, rng):
    name, model, pm, _ = arm
    pd = pm.createData()
    P = model.params
    q, v, a, _ = _states(model, rng)
    n = q.shape[1]
    Y = model.numpy.regressor(q, v, a, P)
    cols = model.numpy.REGRESSOR_COLUMNS
    # The first 10 n columns are the bodies' standard parameters in Pinocchio's order (m, mc, I at the joint frame).
    for k, b in enumerate(model.numpy.BODY_LINKS):
        assert cols[10 * k:10 * k + 10][0].startswith("m_")
    pi = model.numpy.dynamic_parameters(P)
    ref_pi = np.concatenate([pm.inertias[j + 1].toDynamicParameters() for j in range(n)])
    assert _rel(pi[:10 * n], ref_pi) < 1e-12
    worst = 0.0
    for k in range(len(q)):
        worst = max(worst, _rel(Y[k][:, :10 * n], pin.computeJointTorqueRegressor(pm, pd, q[k], v[k], a[k])))
    assert worst < 1e-10
    # Y pi reproduces the inverse dynamics, the friction and armature columns included.
    np.testing.assert_allclose(np.einsum("kij,j->ki", Y, pi), model.numpy.inverse_dynamics(q, v, a, P),
                               rtol=0, atol=1e-10 * np.abs(model.numpy.inverse_dynamics(q, v, a, P)).max())


def test_base_parameters_are_the_rank_of_pinocchios_regressor(arm, rng):
    name, model, pm, _ = arm
    pd = pm.createData()
    P = model.params
    q, v, a, _ = _states(model, rng)
    n = q.shape[1]
    W = np.vstack([pin.computeJointTorqueRegressor(pm, pd, q[k], v[k], a[k]) for k in range(len(q))])
    norms = np.linalg.norm(W, axis=0)
    live = norms > 1e-10 * norms.max()
    s = np.linalg.svd(W[:, live] / norms[live], compute_uv=False)
    rank_pin = int(np.sum(s > 1e-8 * s[0]))
    assert s[rank_pin - 1] > 1e6 * s[rank_pin] if rank_pin < len(s) else True
    cols = model.numpy.REGRESSOR_COLUMNS
    extra = len(cols) - 10 * n
    base = model.numpy.BASE_COLUMNS
    body_base = [c for c in base if cols.index(c) < 10 * n]
    if extra == 0:
        assert len(base) == rank_pin
    else:
        # With friction and armature columns, the count is the rank of Pinocchio's regressor beside those columns
        # written out here (q'' for the armature, q' and tanh(q'/v_s) for friction).
        vs = model.numpy.COULOMB_SMOOTHING
        aug = np.vstack([np.hstack([pin.computeJointTorqueRegressor(pm, pd, q[k], v[k], a[k]), np.diag(a[k]),
                                    np.diag(v[k]), np.diag(np.tanh(v[k] / vs))]) for k in range(len(q))])
        nrm = np.linalg.norm(aug, axis=0)
        live = nrm > 1e-10 * nrm.max()
        s2 = np.linalg.svd(aug[:, live] / nrm[live], compute_uv=False)
        assert len(base) == int(np.sum(s2 > 1e-8 * s2[0]))
        assert len(body_base) <= rank_pin
    Yb = model.numpy.base_regressor(q, v, a, P)
    pib = model.numpy.base_parameters(P)
    worst = max(_rel(Yb[k] @ pib, pin.rnea(pm, pd, q[k], v[k], a[k])) for k in range(len(q)))
    assert worst < 1e-10


def test_frames_and_jacobians_agree_with_pinocchio(arm, rng):
    name, model, pm, spec = arm
    pd = pm.createData()
    P = model.params
    q, v, _, _ = _states(model, rng, 20)
    for frame in spec["frames"]:
        fid = pm.getFrameId(frame)
        p, R = getattr(model.numpy, f"forward_kinematics_{frame}")(q, P)
        J = getattr(model.numpy, f"jacobian_{frame}")(q, P)
        for k in range(len(q)):
            pin.forwardKinematics(pm, pd, q[k])
            pin.updateFramePlacements(pm, pd)
            ref = pd.oMf[fid]
            assert _rel(p[k], ref.translation) < 1e-10
            assert np.abs(R[k] - ref.rotation).max() < 1e-12
            Jp = pin.computeFrameJacobian(pm, pd, q[k], fid, pin.LOCAL_WORLD_ALIGNED)
            assert _rel(J[k], Jp) < 1e-10


def test_output_is_the_tool_frame_and_limits_are_the_urdfs(arm, rng):
    name, model, pm, spec = arm
    q, v, _, _ = _states(model, rng, 5)
    frame = model.numpy.OUTPUT_FRAME
    p, _ = getattr(model.numpy, f"forward_kinematics_{frame}")(q, model.params)
    np.testing.assert_array_equal(model.output(np.hstack([q, v])), p)
    lim = model.numpy.JOINT_LIMITS
    if spec["urdf"] is not None:
        np.testing.assert_array_equal(np.array(lim["upper"], float), pm.upperPositionLimit)
        np.testing.assert_array_equal(np.array(lim["lower"], float), pm.lowerPositionLimit)
        np.testing.assert_array_equal(np.array(lim["velocity"], float), pm.velocityLimit)
        np.testing.assert_array_equal(np.array(lim["effort"], float), pm.effortLimit)


def test_coriolis_is_skew_compatible_and_point_path_equals_batch(arm, rng):
    name, model, _, _ = arm
    P = model.params
    q, v, a, tau = _states(model, rng, 5)
    h = 1e-6
    for k in range(len(q)):
        Mdot = (model.numpy.mass_matrix(q[k] + h * v[k], P) - model.numpy.mass_matrix(q[k] - h * v[k], P)) / (2 * h)
        N = Mdot - 2 * model.numpy.coriolis_matrix(q[k], v[k], P)
        assert np.abs(N + N.T).max() < 1e-7 * max(1.0, np.abs(Mdot).max())
        # One point (the plain-float path) gives the batch's numbers.
        x = np.concatenate([q[k], v[k]])
        np.testing.assert_allclose(model.numpy.forward_dynamics(x, tau[k], P),
                                   model.numpy.forward_dynamics(x[None], tau[k][None], P)[0], rtol=1e-13, atol=1e-12)


def test_casadi_twin_agrees(arm, rng):
    name, model, _, _ = arm
    P = model.params
    q, v, a, tau = _states(model, rng, 3)
    fd = model.casadi.forward_dynamics
    rg = model.casadi.regressor
    for k in range(len(q)):
        x = np.concatenate([q[k], v[k]])
        np.testing.assert_allclose(np.asarray(fd(x, tau[k], P)).ravel(), model.numpy.forward_dynamics(x, tau[k], P),
                                   rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(np.asarray(rg(q[k], v[k], a[k], P)), model.numpy.regressor(q[k], v[k], a[k], P),
                                   rtol=1e-12, atol=1e-10)


def test_friction_and_armature_terms(rng):
    """The Panda's friction and armature, set non-zero: Pinocchio (armature in its model) plus the friction law."""
    model = Model("panda")
    n = 7
    Ia = rng.uniform(0.05, 0.3, n)
    Fv = rng.uniform(0.1, 2, n)
    Fc = rng.uniform(0.1, 3, n)
    changes = {}
    for k, j in enumerate(model.orderings["q"]):
        changes[f"Ia_{j}"], changes[f"Fv_{j}"], changes[f"Fc_{j}"] = Ia[k], Fv[k], Fc[k]
    heavy = model.with_params(**changes)
    pm = _pin_model(ARMS["panda"]["urdf"], ARMS["panda"]["locked"])
    pm.armature[:] = Ia
    pd = pm.createData()
    vs = model.numpy.COULOMB_SMOOTHING
    q, v, a, tau = _states(model, rng, 20)
    ours = heavy.numpy.inverse_dynamics(q, v, a, heavy.params)
    for k in range(len(q)):
        ref = pin.rnea(pm, pd, q[k], v[k], a[k]) + Fv * v[k] + Fc * np.tanh(v[k] / vs)
        assert _rel(ours[k], ref) < 1e-10
        # Forward dynamics inverts it.
        x = np.concatenate([q[k], v[k]])
        acc = heavy.numpy.forward_dynamics(x, ours[k], heavy.params)[n:]
        assert _rel(acc, a[k]) < 1e-9


# ---------------------------------------------------------------------- DH


def _puma_tree():
    return load_derivation("puma560", DERIVATIONS / "arms").tree()


def _dh(a, alpha, d, theta):
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])


def test_dh_forward_kinematics_is_the_product_of_dh_matrices(rng):
    model = Model("puma560")
    tree = _puma_tree()
    rows = model.numpy.DH_TABLE
    for q in rng.uniform(-np.pi, np.pi, (20, 6)):
        T = np.eye(4)
        for (a, alpha, d, theta), qk in zip(rows, q):
            T = T @ _dh(a, alpha, d, theta + qk)
        p, R = model.numpy.forward_kinematics_tool(q, model.params)
        np.testing.assert_allclose(p, T[:3, 3], atol=1e-14)
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-14)
    assert tree.source == "DH table"


def test_modified_dh_gives_the_same_arm_as_standard(rng):
    """A planar 3R arm in both conventions: joint 3 sits at a1 cos q1 + a2 cos(q1 + q2), as the closed form says."""
    from dynagen.symbolic.newton_euler import Numeric, Recursion, rigid_body_tree

    a1, a2 = 0.3, 0.25
    std = KinematicTree.from_dh("std", [DHRow(repr(a1), 0, 0), DHRow(repr(a2), 0, 0), DHRow("0.1", 0, 0)])
    mod = KinematicTree.from_dh("mod", [DHRow(0, 0, 0), DHRow(repr(a1), 0, 0), DHRow(repr(a2), 0, 0)],
                                convention="modified")
    for q in rng.uniform(-3, 3, (5, 3)):
        closed = np.array([a1 * math.cos(q[0]) + a2 * math.cos(q[0] + q[1]),
                           a1 * math.sin(q[0]) + a2 * math.sin(q[0] + q[1]), 0.0])
        for tree in (std, mod):
            place = Recursion(rigid_body_tree(tree), Numeric(), q).placements()
            np.testing.assert_allclose(np.array(place[2][1], float), closed, atol=1e-15)


def test_textbook_puma_inertias_are_refused():
    """Corke's PUMA 560 link 3 (Ixx, Iyy, Izz = 0.066, 0.086, 0.0125) breaks the triangle inequality."""
    from fractions import Fraction

    bad = Inertial(Fraction("4.8"), inertia=(Fraction("0.066"), 0, 0, Fraction("0.086"), 0, Fraction("0.0125")))
    with pytest.raises(RobotDescriptionError, match="link 'link3'.*triangle"):
        KinematicTree.from_dh("puma", [DHRow(0, 0, 0), DHRow(0, 0, 0), DHRow(0, 0, 0, inertial=bad)])


def test_two_link_arm_by_dh_agrees_with_the_lagrangian_derivation(tmp_path, rng):
    """The 2-link arm of derivations/examples/twolink.py through the tree path: M, C, G to rounding."""
    lag = Model("twolink")
    l1, l2 = lag.param("l1"), lag.param("l2")
    m1, h1, J1, m2, h2, J2 = (lag.param(k) for k in ("m1", "h1", "J1", "m2", "h2", "J2"))
    c1, c2 = h1 / m1, h2 / m2
    # Inertia about the centre of mass (about z) from the inertia about the joint; a thin disc keeps the others valid.
    I1, I2 = J1 - m1 * c1 ** 2, J2 - m2 * c2 ** 2
    inert = [Inertial(m, (repr(c - l), 0, 0), (0, 0, 0), (repr(I / 2), 0, 0, repr(I / 2), 0, repr(I)))
             for m, c, l, I in ((m1, c1, l1, I1), (m2, c2, l2, I2))]
    # Standard DH frames sit at the distal joint: the centre of mass is c - l along x in the link frame.
    from fractions import Fraction

    inert = [Inertial(Fraction(repr(i.mass)), tuple(Fraction(v) for v in i.xyz), (Fraction(0),) * 3,
                      tuple(Fraction(v) for v in i.inertia)) for i in inert]
    rows = [DHRow(repr(l1), 0, 0, inertial=inert[0]), DHRow(repr(l2), 0, 0, inertial=inert[1])]
    tree = KinematicTree.from_dh("twolink_dh", rows)
    # The arm's plane is vertical with gravity along -y: the base is rolled by pi/2 about x.
    tree = _rolled_base(tree)
    script = tmp_path / "twolink_dh.py"
    script.write_text("from dynagen.authoring import TreeSystem\n"
                      "import pickle, pathlib\n"
                      "def build():\n"
                      f"    tree = pickle.loads(pathlib.Path({str(tmp_path / 'tree.pkl')!r}).read_bytes())\n"
                      "    s = TreeSystem(tree, 'twolink_dh')\n"
                      "    s.dynamics()\n"
                      "    return s\n")
    import pickle

    (tmp_path / "tree.pkl").write_bytes(pickle.dumps(tree))
    subprocess.run([sys.executable, "-m", "dynagen.cli", "derive", str(script), "--out", str(tmp_path / "out")],
                   check=True, capture_output=True)
    dh = Model("twolink_dh", path=tmp_path / "out")
    for q, v in zip(rng.uniform(-3, 3, (20, 2)), rng.uniform(-2, 2, (20, 2))):
        np.testing.assert_allclose(dh.numpy.mass_matrix(q, dh.params), lag.numpy.mass_matrix(q, lag.params),
                                   rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(dh.numpy.coriolis_matrix(q, v, dh.params),
                                   lag.numpy.coriolis_matrix(q, v, lag.params), rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(dh.numpy.gravity_vector(q, dh.params), lag.numpy.gravity_vector(q, lag.params),
                                   rtol=1e-13, atol=1e-13)


def _rolled_base(tree):
    from dataclasses import replace
    from fractions import Fraction

    from dynagen.kinematic_tree import Joint, Link

    world = Link("world")
    roll = Joint("world_joint", "fixed", "world", tree.root, rpy=(Fraction(repr(math.pi / 2)), Fraction(0),
                                                                 Fraction(0)))
    return replace(tree, links=(world,) + tree.links, joints=(roll,) + tree.joints)


# ---------------------------------------------------------------------- descriptions refused


_BASE = """<robot name="r">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
  </inertial></link>
  {extra}
  <joint name="j1" type="{kind}"><parent link="base"/><child link="l1"/><axis xyz="{axis}"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/>{mimic}</joint>
</robot>"""


@pytest.mark.parametrize("kind, axis, mimic, extra, message", [
    ("floating", "0 0 1", "", "", "floating"),
    ("planar", "0 0 1", "", "", "planar"),
    ("revolute", "0 0 0", "", "", "zero length"),
    ("revolute", "0 0 1", '<mimic joint="j0"/>', "", "mimic"),
    ("revolute", "0 0 1", "", '<joint name="j2" type="fixed"><parent link="base"/><child link="l1"/></joint>',
     "two parents"),
])
def test_unsupported_descriptions_are_refused_by_name(kind, axis, mimic, extra, message):
    text = _BASE.format(kind=kind, axis=axis, mimic=mimic, extra=extra)
    with pytest.raises(RobotDescriptionError, match=message) as exc:
        KinematicTree.from_urdf_string(text)
    assert "j1" in str(exc.value) or "l1" in str(exc.value) or "j2" in str(exc.value)
    assert isinstance(exc.value, DynagenError) and isinstance(exc.value, ValueError)


def test_closed_loop_and_bad_inertias_are_refused():
    loop = """<robot name="r"><link name="a"/><link name="b"/>
      <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
      <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>"""
    with pytest.raises(RobotDescriptionError, match="closed loop.*constraint"):
        KinematicTree.from_urdf_string(loop)
    not_pd = _BASE.format(kind="revolute", axis="0 0 1", mimic="", extra="").replace('ixx="0.1"', 'ixx="-0.1"')
    with pytest.raises(RobotDescriptionError, match="link 'l1'.*not positive definite"):
        KinematicTree.from_urdf_string(not_pd)
    triangle = _BASE.format(kind="revolute", axis="0 0 1", mimic="", extra="").replace('izz="0.1"', 'izz="0.5"')
    with pytest.raises(RobotDescriptionError, match="link 'l1'.*triangle inequality"):
        KinematicTree.from_urdf_string(triangle)
    negative = _BASE.format(kind="revolute", axis="0 0 1", mimic="", extra="").replace('mass value="1"',
                                                                                       'mass value="-2"')
    with pytest.raises(RobotDescriptionError, match="link 'l1'.*mass -2.0"):
        KinematicTree.from_urdf_string(negative)
    with pytest.raises(RobotDescriptionError, match="no such URDF file"):
        KinematicTree.from_urdf(ROBOTS / "no_such_robot.urdf")


def test_massless_links_are_named_in_the_report():
    tree = KinematicTree.from_urdf(ROBOTS / "panda.urdf", locked={"panda_finger_joint1": 0, "panda_finger_joint2": 0})
    assert "panda_hand_tcp" in tree.massless
    report = (GENERATED / "panda.md").read_text()
    assert "Massless links" in report and "panda_hand_tcp" in report


# ---------------------------------------------------------------------- a URDF straight in


#: A continuous, a prismatic and a tilted revolute joint, axes of other lengths, rotated inertials.
_RPR = (Path(__file__).parent / "data" / "rpr.urdf").read_text()


def test_dynagen_derive_takes_a_urdf(tmp_path, rng):
    """`dynagen derive robot.urdf`: continuous, prismatic and tilted revolute joints, general axes and inertials."""
    urdf = tmp_path / "rpr.urdf"
    urdf.write_text(_RPR)
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "dynagen.cli", "derive", str(urdf), "--out", str(out)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    model = Model("rpr", path=out)
    pm = pin.buildModelFromXML(_RPR)
    pd = pm.createData()
    P = model.params
    for _ in range(10):
        q, v, a, tau = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)
        q[1] = rng.uniform(-0.2, 0.3)
        x = np.concatenate([q, v])
        # Pinocchio's continuous joint takes (cos q, sin q): its configuration is the neutral one moved by q.
        qp = pin.integrate(pm, pin.neutral(pm), q)
        assert qp.shape == (4,)
        assert _rel(model.numpy.inverse_dynamics(q, v, a, P), pin.rnea(pm, pd, qp, v, a)) < 1e-12
        assert _rel(model.numpy.mass_matrix(q, P), _full(pin.crba(pm, pd, qp))) < 1e-12
        assert _rel(model.numpy.forward_dynamics(x, tau, P)[3:], pin.aba(pm, pd, qp, v, tau)) < 1e-11
        assert _rel(model.numpy.coriolis_matrix(q, v, P), pin.computeCoriolisMatrix(pm, pd, qp, v)) < 1e-11
        fid = pm.getFrameId("tip")
        Jp = pin.computeFrameJacobian(pm, pd, qp, fid, pin.LOCAL_WORLD_ALIGNED)
        assert _rel(model.numpy.jacobian_tip(q, P), Jp) < 1e-12
    assert model.units["q"] == ("rad", "m", "rad")
    assert model.numpy.JOINT_LIMITS["lower"] == (None, -0.2, -2.0)
    # A second run with nothing changed touches nothing.
    again = subprocess.run([sys.executable, "-m", "dynagen.cli", "derive", str(urdf), "--out", str(out)],
                           capture_output=True, text=True, check=True)
    assert "up to date" in again.stdout
    # The URDF is the derivation's input: a changed mass makes the generated code stale, and Model refuses it.
    urdf.write_text(_RPR.replace('<mass value="1.2"/>', '<mass value="1.3"/>'))
    check = subprocess.run([sys.executable, "-m", "dynagen.cli", "derive", str(urdf), "--out", str(out), "--check"],
                           capture_output=True, text=True)
    assert check.returncode == 1 and "STALE" in check.stdout
    from dynagen.codegen.manifest import StaleGeneratedCodeError

    with pytest.raises(StaleGeneratedCodeError, match="stale"):
        Model("rpr", path=out)
    urdf.write_text(_RPR)
    # A URDF the recursion cannot take is refused without a traceback, naming the joint.
    bad = tmp_path / "bad.urdf"
    bad.write_text(_RPR.replace('type="prismatic"', 'type="planar"'))
    res = subprocess.run([sys.executable, "-m", "dynagen.cli", "derive", str(bad), "--out", str(out)],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "slide" in res.stderr and "Traceback" not in res.stderr


def test_reference_regressor_is_slotine_li_compatible(arm, rng):
    """Y_r(q, q', q_r', q_r'') pi = M q_r'' + C q_r' + G, C Christoffel's (Pinocchio's): M' - 2 C skew, and
    the base parameters' groupings hold for it (Y_r pi = Y_rb pi_b)."""
    name, model, pm, _ = arm
    pd = pm.createData()
    P = model.params
    pi = model.numpy.dynamic_parameters(P)
    q, v, a, _ = _states(model, rng, 10)
    n = q.shape[1]
    np.testing.assert_allclose(model.numpy.reference_regressor(q, v, v, a, P), model.numpy.regressor(q, v, a, P),
                               rtol=0, atol=1e-12 * np.abs(model.numpy.regressor(q, v, a, P)).max())
    h = 1e-6
    for k in range(len(q)):
        G = pin.computeGeneralizedGravity(pm, pd, q[k]).copy()
        C = np.column_stack([model.numpy.reference_regressor(q[k], v[k], e, np.zeros(n), P) @ pi - G
                             for e in np.eye(n)])
        coriolis = pin.rnea(pm, pd, q[k], v[k], np.zeros(n)) - G
        assert _rel(C @ v[k], coriolis) < 1e-10
        assert _rel(C, pin.computeCoriolisMatrix(pm, pd, q[k], v[k])) < 1e-10
        Mdot = (_full(pin.crba(pm, pd, q[k] + h * v[k]).copy())
                - _full(pin.crba(pm, pd, q[k] - h * v[k]).copy())) / (2 * h)
        N = Mdot - 2 * C
        assert np.abs(N + N.T).max() < 1e-7 * max(1.0, np.abs(Mdot).max())
        vr, ar = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
        M = _full(pin.crba(pm, pd, q[k]).copy())
        assert _rel(model.numpy.reference_regressor(q[k], v[k], vr, ar, P) @ pi, M @ ar + C @ vr + G) < 1e-10
        Yb = model.numpy.reference_base_regressor(q[k], v[k], vr, ar, P)
        assert _rel(Yb @ model.numpy.base_parameters(P), M @ ar + C @ vr + G) < 1e-10


def test_angles_read_as_exact_are_reported_and_change_little(rng):
    """The UR5 writes pi/2 as 1.57079632679: the report names each angle taken as exact, and Pinocchio on the URDF
    as written (not snapped) differs from the generated model by what 4.9e-12 rad can do: < 1e-9 relative."""
    report = (GENERATED / "ur5.md").read_text()
    assert "shoulder_lift_joint pitch 1.57079632679 as pi/2" in report
    assert "base_link-base_fixed_joint yaw -3.14159265359 as -pi" in report
    model = Model("ur5")
    pm = pin.buildModelFromXML(ARMS["ur5"]["urdf"])
    pd = pm.createData()
    q, v, a, _ = _states(model, rng, 20)
    worst = max(_rel(model.numpy.inverse_dynamics(q[k], v[k], a[k], model.params), pin.rnea(pm, pd, q[k], v[k], a[k]))
                for k in range(len(q)))
    assert 0 < worst < 1e-9
