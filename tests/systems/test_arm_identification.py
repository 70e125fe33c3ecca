"""Identification of the Panda: weighted least squares, minimum-norm and physically consistent estimates, URDF.

Synthetic data: torques of a perturbed Panda (each body's ten parameters scaled by one factor in 0.8..1.2,
which keeps it a physical body, plus armature and friction on every joint) from the generated inverse
dynamics at random states within the joint limits. Independent routes: the true parameters the data were
made from, the direct definition of the pseudo-inertia (a cloud of point masses), Pinocchio's own URDF
parser and ``rnea`` on the written URDF, and dynagen's URDF reader.
"""

from __future__ import annotations

import numpy as np
import pytest

from dynagen.errors import DynagenError
from dynagen.kinematic_tree import KinematicTree
from dynagen.systems.arm import Arm
from dynagen.systems.arm.identification import (
    IdentificationError, base_parameter_map, body_parameters_from_log_cholesky, identified_urdf,
    log_cholesky_parameters, log_cholesky_pseudo_inertia, minimum_norm_full, params_from_dynamic, physical_check,
    physically_consistent, pseudo_inertia, weighted_least_squares)

from _repo import DERIVATIONS  # noqa: E402

URDF = DERIVATIONS / "arms" / "robots" / "panda.urdf"
LOCKED = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
SAMPLES = 300


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.fixture(scope="module")
def data():
    arm = Arm("panda")
    N = arm.numpy
    rng = np.random.default_rng(23)
    changes = {}
    for links in N.BODY_LINKS:
        k = rng.uniform(0.8, 1.2)
        for s in ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz"):
            changes[f"{s}_{links[0]}"] = arm.param(f"{s}_{links[0]}") * k
    for j in arm.orderings["q"]:
        changes[f"Ia_{j}"], changes[f"Fv_{j}"], changes[f"Fc_{j}"] = (rng.uniform(0.05, 0.3), rng.uniform(0.1, 2),
                                                                      rng.uniform(0.1, 3))
    true = arm.with_params(**changes)
    lo, hi = np.array(N.JOINT_LIMITS["lower"]), np.array(N.JOINT_LIMITS["upper"])
    vel = np.array(N.JOINT_LIMITS["velocity"])
    q = rng.uniform(lo, hi, (SAMPLES, 7))
    dq = rng.uniform(-vel, vel, (SAMPLES, 7))
    ddq = rng.uniform(-5, 5, (SAMPLES, 7))
    tau = N.inverse_dynamics(q, dq, ddq, true.params)
    # 1 % of each joint's torque RMS: different per joint, which the weighting has to find.
    sigma = 0.01 * np.sqrt((tau ** 2).mean(axis=0))
    noisy = tau + rng.normal(0, 1, tau.shape) * sigma
    return dict(arm=arm, true=true, q=q, dq=dq, ddq=ddq, tau=tau, noisy=noisy, sigma=sigma,
                Y=N.regressor(q, dq, ddq, arm.params), Yb=N.base_regressor(q, dq, ddq, arm.params),
                pi=N.dynamic_parameters(true.params), pib=N.base_parameters(true.params), rng=rng)


@pytest.fixture(scope="module")
def noisy_fit(data):
    """WLS and the consistent estimate on the noisy torques (one IPOPT solve shared by two tests)."""
    wls = weighted_least_squares(data["Yb"], data["noisy"], names=data["arm"].numpy.BASE_COLUMNS)
    return wls, physically_consistent(data["arm"], data["Yb"], wls.estimate, wls.weights)


# ---------------------------------------------------------------------------------------- pseudo-inertia
def test_pseudo_inertia_is_the_second_moment_of_a_point_cloud():
    """J of the standard parameters equals int [r; 1][r; 1]^T dm summed directly over point masses."""
    rng = np.random.default_rng(0)
    m = rng.uniform(0.1, 2, 20)
    r = rng.normal(0, 0.2, (20, 3)) + [0.1, -0.05, 0.3]
    h = m @ r
    I = sum(mk * (rk @ rk * np.eye(3) - np.outer(rk, rk)) for mk, rk in zip(m, r))
    pi = [m.sum(), *h, I[0, 0], I[0, 1], I[1, 1], I[0, 2], I[1, 2], I[2, 2]]
    rh = np.hstack([r, np.ones((20, 1))])
    direct = (m[:, None, None] * rh[:, :, None] * rh[:, None, :]).sum(axis=0)
    assert _rel(pseudo_inertia(pi), direct) < 1e-14
    (check,) = physical_check(pi)
    assert check.physical


def test_log_cholesky_is_U_U_transpose_and_inverts():
    """Random theta: J = U U^T with U written out by hand here; the standard parameters read from theta have
    that J by the direct definition; theta is recovered from J; every theta is a physical body."""
    rng = np.random.default_rng(1)
    theta = rng.normal(0, 1, (50, 10))
    for th in theta:
        a, d1, d2, d3, s12, s23, s13, t1, t2, t3 = th
        U = np.exp(a) * np.array([[np.exp(d1), s12, s13, t1], [0, np.exp(d2), s23, t2], [0, 0, np.exp(d3), t3],
                                  [0, 0, 0, 1]])
        assert _rel(log_cholesky_pseudo_inertia(th), U @ U.T) < 1e-13
        pi = body_parameters_from_log_cholesky(th)
        assert _rel(pseudo_inertia(pi), U @ U.T) < 1e-12
        assert pi[0] == pytest.approx(np.exp(2 * a), rel=1e-14)
    back = log_cholesky_parameters(log_cholesky_pseudo_inertia(theta))
    assert np.abs(back - theta).max() < 1e-9
    assert all(c.physical for c in physical_check(body_parameters_from_log_cholesky(theta)))


def test_physical_check_names_what_is_wrong():
    # A thin rod along x (I_xx = 0) stretched: I_yy = I_zz = 1, I_xx = 2.5 breaks the triangle inequality.
    rod = [1.0, 0, 0, 0, 2.5, 0, 1.0, 0, 0, 1.0]
    neg = [-1.0, 0, 0, 0, 1, 0, 1, 0, 0, 1]
    a, b = physical_check([rod, neg], ["rod", "neg"])
    assert not a.triangle and not a.positive_definite and a.mass_positive and "triangle" in a.reason()
    assert not b.mass_positive and "mass -1" in b.reason()
    with pytest.raises(IdentificationError, match=r"shape \(\.\.\., 10\)"):
        physical_check([1.0, 2.0, 3.0])
    with pytest.raises(IdentificationError, match="not positive definite"):
        log_cholesky_parameters(pseudo_inertia(neg))


def test_base_parameter_map_is_the_generated_one(data):
    arm, N = data["arm"], data["arm"].numpy
    B = base_parameter_map(arm)
    assert B.shape == (len(N.BASE_COLUMNS), len(N.REGRESSOR_COLUMNS))
    assert _rel(B @ data["pi"], data["pib"]) < 1e-14
    # Y = Y_b B on every sample: the map is the one the base regressor was built with.
    assert _rel(data["Yb"] @ B, data["Y"]) < 1e-12


# ---------------------------------------------------------------------------------------- the three estimates
def test_weighted_least_squares_recovers_the_base_parameters(data):
    N = data["arm"].numpy
    est = weighted_least_squares(data["Yb"], data["tau"], names=N.BASE_COLUMNS)
    rel = np.abs(est.estimate - data["pib"]) / np.abs(data["pib"])
    assert rel.max() < 1e-8, N.BASE_COLUMNS[int(np.argmax(rel))]
    assert est.names == N.BASE_COLUMNS and est.fit.rank == len(N.BASE_COLUMNS)


def test_weighted_least_squares_intervals_hold_the_truth_under_noise(data):
    N = data["arm"].numpy
    est = weighted_least_squares(data["Yb"], data["noisy"], names=N.BASE_COLUMNS)
    z = np.abs(est.estimate - data["pib"]) / est.std
    assert z.max() < 4, (N.BASE_COLUMNS[int(np.argmax(z))], z.max())
    # The weights found are 1 / the per-joint noise levels, within 4 of their sampling standard deviations
    # (s_j / sigma_j has standard deviation ~ 1 / sqrt(2 dof), dof ~ K - 62 / 7).
    assert np.abs(est.weights * data["sigma"] - 1).max() < 4 / np.sqrt(2 * (SAMPLES - 62))
    assert np.allclose(est.relative_std, 100 * est.std / np.abs(est.estimate))
    assert set(est.poorly_identified(1.0)) == {n for n, r in zip(est.names, est.relative_std) if r > 1.0}


def test_minimum_norm_full_fits_the_torques_with_unphysical_bodies(data):
    arm, N = data["arm"], data["arm"].numpy
    bodies = [links[0] for links in N.BODY_LINKS]
    est = minimum_norm_full(data["Y"], data["tau"], names=bodies)
    assert est.rank == len(N.BASE_COLUMNS)
    assert _rel(data["Y"] @ est.estimate, data["tau"]) < 1e-12
    assert _rel(base_parameter_map(arm) @ est.estimate, data["pib"]) < 1e-10
    # What it gives on these data (checked, not assumed): six of the seven bodies are not physical. The
    # masses of bodies 1 and 2 do not enter the torques at all (the first two joints carry them on their
    # axes), so the minimum-norm choice is mass 0; bodies 3-6 get inertias with negative principal moments.
    assert est.nonphysical == tuple(bodies[:6])
    assert abs(est.checks[0].mass) < 1e-12 and abs(est.checks[1].mass) < 1e-12
    assert all(not c.triangle for c in est.checks[2:6])
    assert est.checks[6].physical


def test_physically_consistent_reproduces_the_base_parameters(data):
    arm, N = data["arm"], data["arm"].numpy
    wls = weighted_least_squares(data["Yb"], data["tau"], names=N.BASE_COLUMNS)
    est = physically_consistent(arm, data["Yb"], wls.estimate, wls.weights)
    assert all(c.physical for c in est.checks), [c.reason() for c in est.checks]
    assert (est.estimate[70:] >= 0).all()
    # The regularization (lambda = 1e-12 (N m)^2) and IPOPT's tolerance (1e-12) leave this much.
    rel = np.abs(est.base - data["pib"]) / np.abs(data["pib"])
    assert rel.max() < 1e-7, N.BASE_COLUMNS[int(np.argmax(rel))]
    # Torques follow from base parameters within 1e-7: measured 6.5e-10 on these data.
    assert _rel(data["Y"] @ est.estimate, data["tau"]) < 1e-8


def test_physically_consistent_under_noise_fits_as_well_as_least_squares(data, noisy_fit):
    """With 1 % noise the consistent estimate's torque residual is that of the unconstrained WLS to 1 %."""
    wls, est = noisy_fit
    assert all(c.physical for c in est.checks)
    w = wls.weights / wls.weights.mean()
    r_ls = np.sqrt(np.mean(((data["Yb"] @ wls.estimate - data["noisy"]) * w) ** 2))
    r_pc = np.sqrt(np.mean(((data["Y"] @ est.estimate - data["noisy"]) * w) ** 2))
    assert r_ls <= r_pc * (1 + 1e-12) and r_pc < 1.01 * r_ls
    # e^T H e is the increase of the mean squared weighted residual (the least-squares identity).
    assert est.torque_rms_increase ** 2 == pytest.approx(r_pc ** 2 - r_ls ** 2, rel=1e-5, abs=1e-12 * r_ls ** 2)


def test_bad_input_is_named(data):
    arm = data["arm"]
    with pytest.raises(IdentificationError, match="pi_b_hat must have shape"):
        physically_consistent(arm, data["Yb"], np.zeros(3))
    with pytest.raises(IdentificationError, match=r"tau must be finite; entry \(0, 0\)"):
        bad = data["tau"].copy()
        bad[0, 0] = np.nan
        weighted_least_squares(data["Yb"], bad)
    bad = data["pi"].copy()
    bad[20] = -1.0
    with pytest.raises(IdentificationError, match="body 'panda_link3'.*mass -1"):
        identified_urdf(arm, bad, URDF, LOCKED)
    assert issubclass(IdentificationError, DynagenError)


# ---------------------------------------------------------------------------------------- identified URDF
def test_identified_urdf_through_pinocchio_and_back(data, noisy_fit):
    pin = pytest.importorskip("pinocchio")
    arm, N = data["arm"], data["arm"].numpy
    pi = noisy_fit[1].estimate
    text = identified_urdf(arm, pi, URDF, LOCKED)
    joints = arm.orderings["q"]
    cols = N.REGRESSOR_COLUMNS
    Ia, Fv, Fc = (np.array([pi[cols.index(f"{s}_{j}")] for j in joints]) for s in ("Ia", "Fv", "Fc"))

    pm = pin.buildModelFromXML(text)
    assert pm.nq == 7 and [pm.names[i] for i in range(1, 8)] == list(joints)
    # Pinocchio read the friction itself; the armature is not in a URDF and is set here.
    assert np.array_equal(pm.damping, Fv) and np.array_equal(pm.friction, Fc)
    pm.armature[:] = Ia
    pd = pm.createData()
    for i in range(7):
        assert _rel(pm.inertias[i + 1].toDynamicParameters(), pi[10 * i:10 * i + 10]) < 1e-12
    rng = np.random.default_rng(5)
    lo, hi = np.array(N.JOINT_LIMITS["lower"]), np.array(N.JOINT_LIMITS["upper"])
    q, v, a = rng.uniform(lo, hi, (20, 7)), rng.uniform(-2, 2, (20, 7)), rng.uniform(-5, 5, (20, 7))
    ours = N.regressor(q, v, a, arm.params) @ pi
    ident = arm.with_params(params_from_dynamic(arm, pi))
    assert _rel(ident.numpy.inverse_dynamics(q, v, a, ident.params), ours) < 1e-12
    for k in range(len(q)):
        ref = (pin.rnea(pm, pd, q[k], v[k], a[k]) + pm.damping * v[k]
               + pm.friction * np.tanh(v[k] / N.COULOMB_SMOOTHING))
        assert _rel(ours[k], ref) < 1e-9

    tree = KinematicTree.from_urdf_string(text, source="identified panda")
    for i, links in enumerate(N.BODY_LINKS):
        inert = tree.link(links[0]).inertial
        assert float(inert.mass) == pi[10 * i]
        assert np.allclose([float(c) for c in inert.xyz], pi[10 * i + 1:10 * i + 4] / pi[10 * i], rtol=0, atol=0)
        assert all(tree.link(other).inertial is None for other in links[1:])
