"""Delta robot dynamics: the generated reduced model against routes written here from positions and masses.

* an independent constrained simulation (lumped masses in the redundant coordinates (q, X), Lagrange
  multipliers on the loop constraints, index-1 DAE with Baumgarte stabilisation) against the generated
  ``forward_dynamics`` under the same torque law;
* M symmetric positive definite, dM/dt - 2C skew-symmetric (dM/dt by central differences), tau = Y pi,
  the Slotine-Li regressor, forward/inverse dynamics consistency;
* energy conservation of a free motion under gravity;
* the gravity-compensating torque at the slides' goal point by virtual work on V(FK(q));
* numpy against CasADi, single points and batches.

The reference model (:class:`Lumped`) is typed here from the assumptions slide, positions and masses only:
the rear arm turns about its motor axis with its own inertia I_A and its weight m_A at mid-length, the
elbow carries m_c + m_B/2, the platform point m_n + 3 m_B/2; C_i = Rz(theta_i) (R + l_A cos a, 0, -l_A sin a).
Generated code enters only as the thing under test, plus the (separately tested) kinematics to place
consistent points, and the generated gravity torque as a common torque offset in the DAE comparison.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

import dynagen.generated.delta_casadi as dc
import dynagen.generated.delta_numpy as dn

P = dn.DEFAULT_PARAMS
PAR = dict(zip(dn.PARAM_NAMES, P))
THETA = np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])
DYNAMICS = ("mass_matrix", "coriolis_matrix", "gravity_vector", "forward_dynamics", "inverse_dynamics",
            "regressor", "reference_regressor", "energy", "dynamic_parameters")
GOAL = np.array([0.0, 0.3, -0.3])  # the slides' point-to-point goal (PD with gravity compensation)


# ------------------------------------------------------------------ the reference model, from positions
class Lumped:
    """Lumped-mass Delta in s = (alpha1..3, x, y, z), written from positions and masses only."""

    def __init__(self, par):
        self.lA, self.R, self.lB, self.g = par["l_A"], par["R"], par["l_B"], par["g"]
        self.I_A, self.m_A = par["I_A"], par["m_A"]
        self.m_e = par["m_c"] + par["m_B"] / 2                # elbow lump
        self.m_p = par["m_n"] + 3 * par["m_B"] / 2            # platform lump
        self.c, self.s = np.cos(THETA), np.sin(THETA)

    def point(self, a, length):
        """Point at ``length`` along rear arm i, for each i: rows (3, 3)."""
        rho = self.R + length * np.cos(a)
        return np.stack([rho * self.c, rho * self.s, -length * np.sin(a)], axis=-1)

    def point_d(self, a, length):
        """d/d alpha_i of :meth:`point`."""
        return np.stack([-length * np.sin(a) * self.c, -length * np.sin(a) * self.s, -length * np.cos(a)], axis=-1)

    def point_dd(self, a, length):
        """d^2/d alpha_i^2 of :meth:`point`."""
        return np.stack([-length * np.cos(a) * self.c, -length * np.cos(a) * self.s, length * np.sin(a)], axis=-1)

    def potential(self, a, X):
        zg = self.point(a, self.lA / 2)[:, 2]
        zc = self.point(a, self.lA)[:, 2]
        return self.g * (self.m_A * zg.sum() + self.m_e * zc.sum() + self.m_p * X[2])

    def energy(self, a, X, da, dX):
        vC = self.point_d(a, self.lA) * da[:, None]
        T = 0.5 * self.I_A * da @ da + 0.5 * self.m_e * (vC * vC).sum() + 0.5 * self.m_p * dX @ dX
        return T + self.potential(a, X)

    def constraint(self, a, X):
        d = X - self.point(a, self.lA)
        return (d * d).sum(axis=1) - self.lB**2

    def constraint_jacobian(self, a, X):
        """Phi_s (3, 6): row i is (-2 d_i . C_i' e_i, 2 d_i)."""
        d = X - self.point(a, self.lA)
        Ca = self.point_d(a, self.lA)
        return np.hstack([np.diag(-2 * (d * Ca).sum(axis=1)), 2 * d])

    def mass_matrix(self, a):
        """Sum over the bodies of m P^T P (and I_A for the arms' rotation) in s."""
        Ms = np.zeros((6, 6))
        Ca = self.point_d(a, self.lA)
        for i in range(3):
            Ms[i, i] = self.I_A + self.m_e * Ca[i] @ Ca[i]
        Ms[3:, 3:] = self.m_p * np.eye(3)
        return Ms

    def accelerations(self, s, ds, tau, baumgarte=(20.0, 100.0)):
        """KKT solve of M s'' + h + dV/ds = (tau, 0) + Phi_s^T lam with Phi'' + 2a Phi' + b^2 Phi = 0."""
        a, X, da, dX = s[:3], s[3:], ds[:3], ds[3:]
        Ca, Caa = self.point_d(a, self.lA), self.point_dd(a, self.lA)
        Ms = self.mass_matrix(a)
        h = np.zeros(6)
        h[:3] = self.m_e * (Ca * Caa).sum(axis=1) * da**2      # m P^T (P' s'): elbow on its circle
        dV = np.zeros(6)
        dV[:3] = self.g * (self.m_A * self.point_d(a, self.lA / 2)[:, 2] + self.m_e * Ca[:, 2])
        dV[5] = self.g * self.m_p
        A = self.constraint_jacobian(a, X)
        d = X - self.point(a, self.lA)
        dd = dX - Ca * da[:, None]
        rest = 2 * (dd * dd).sum(axis=1) - 2 * (d * Caa).sum(axis=1) * da**2
        Phi, dPhi = self.constraint(a, X), 2 * (d * dd).sum(axis=1)
        al, be = baumgarte
        K = np.block([[Ms, A.T], [A, np.zeros((3, 3))]])
        rhs = np.r_[np.r_[tau, 0, 0, 0] - h - dV, -rest - 2 * al * dPhi - be**2 * Phi]
        return np.linalg.solve(K, rhs)[:6]

    def platform_velocity(self, a, X, da):
        A = self.constraint_jacobian(a, X)
        return np.linalg.solve(A[:, 3:], -A[:, :3] @ da)

    def closure(self, a, X_guess):
        """X with Phi(a, X) = 0 near X_guess (Newton), the direct kinematics of this model."""
        fun = lambda X: self.constraint(a, X)  # noqa: E731
        jac = lambda X: self.constraint_jacobian(a, X)[:, 3:]  # noqa: E731
        X = scipy.optimize.root(fun, X_guess, jac=jac, method="hybr", options={"xtol": 1e-15}).x
        for _ in range(2):
            X = X - np.linalg.solve(jac(X), fun(X))
        assert np.abs(fun(X)).max() < 1e-14
        return X


REF = Lumped(PAR)


def consistent_point(X):
    """q from the generated inverse kinematics; checked against this file's constraints."""
    q = dn.inverse_kinematics(X, P)
    assert np.all(np.isfinite(q)) and np.abs(REF.constraint(q, X)).max() < 1e-13
    return q


def working_states(rng, n):
    """States at platform points well inside the reachable set, with moderate joint rates."""
    out = []
    while len(out) < n:
        X = rng.uniform([-0.12, -0.12, -0.42], [0.12, 0.12, -0.22])
        _, margin, _, _ = dn.inverse_kinematics_margins(X, P)
        if margin.min() < 0.03:
            continue
        q = dn.inverse_kinematics(X, P)
        out.append(np.r_[q, rng.normal(0, 2.0, 3)])
    return np.array(out)


# ------------------------------------------------------------------ 1. against the constrained simulation
def _torque_law(q0, tau0):
    """A PD law about a moving reference; the same function of (t, q, q') drives both simulations."""
    kp, kd = 3.0, 0.1
    amp, freq = np.array([0.15, -0.1, 0.12]), np.array([1.3, 0.9, 1.7])

    def tau(t, q, dq):
        return tau0 + kp * (q0 + amp * np.sin(2 * np.pi * freq * t) - q) - kd * dq

    return tau


def test_reduced_model_matches_constrained_dae():
    X0 = np.array([0.03, -0.02, -0.30])
    q0 = consistent_point(X0)
    dq0 = np.array([0.4, -0.3, 0.2])
    dX0 = REF.platform_velocity(q0, X0, dq0)
    law = _torque_law(q0, dn.gravity_vector(q0, P))
    t_eval = np.linspace(0.0, 1.0, 201)
    opts = dict(method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t_eval)

    def dae(t, y):
        s, ds = y[:6], y[6:]
        return np.r_[ds, REF.accelerations(s, ds, law(t, s[:3], ds[:3]))]

    def reduced(t, x):
        return dn.forward_dynamics(x, law(t, x[:3], x[3:]), P)

    full = scipy.integrate.solve_ivp(dae, (0, 1), np.r_[q0, X0, dq0, dX0], **opts)
    red = scipy.integrate.solve_ivp(reduced, (0, 1), np.r_[q0, dq0], **opts)
    assert full.success and red.success
    # The DAE stays on the constraints (Baumgarte), and the motion is not trivial.
    assert max(np.abs(REF.constraint(y[:3], y[3:6])).max() for y in full.y.T) < 1e-10
    assert np.ptp(red.y[:3], axis=1).min() > 0.1
    np.testing.assert_allclose(red.y[:3], full.y[:3], rtol=0, atol=1e-6)
    # Platform: the generated FK of the reduced angles is the DAE's X.
    X_red = dn.forward_kinematics(red.y[:3].T, P)
    np.testing.assert_allclose(X_red, full.y[3:6].T, rtol=0, atol=1e-6)


# ------------------------------------------------------------------ 2. structure
def test_mass_matrix_symmetric_positive_definite(rng):
    """Joint configurations sampled in a box; kept where the direct kinematics is defined."""
    q = rng.uniform(-0.6, 1.4, size=(4000, 3))
    disc, margin, det = dn.forward_kinematics_margins(q, P)
    ok = (disc > 0) & (margin > 1e-3) & (det > 1e-3)
    assert ok.sum() > 1000
    M = dn.mass_matrix(q[ok], P)
    np.testing.assert_array_equal(M, np.swapaxes(M, -1, -2))
    eig = np.linalg.eigvalsh(M)
    # I_b is the floor: M = I_b 1 + m_nt J^T J.
    I_b = dn.dynamic_parameters(P)[1]
    assert eig.min() >= I_b * (1 - 1e-12)


def test_mass_matrix_against_lumped_kinetic_energy(rng):
    """q'^T M q' / 2 is the kinetic energy of the lumps (X' from this file's constraints)."""
    for x in working_states(rng, 20):
        q, dq = x[:3], x[3:]
        X = dn.forward_kinematics(q, P)
        dX = REF.platform_velocity(q, X, dq)
        T = REF.energy(q, X, dq, dX) - REF.potential(q, X)
        assert 0.5 * dq @ dn.mass_matrix(q, P) @ dq == pytest.approx(T, rel=1e-12)
        assert dn.energy(x, P) == pytest.approx(T + REF.potential(q, X), rel=1e-12, abs=1e-14)


def test_mdot_minus_2c_is_skew(rng):
    h = 1e-6
    for x in working_states(rng, 20):
        q, dq = x[:3], x[3:]
        Mdot = (dn.mass_matrix(q + h * dq, P) - dn.mass_matrix(q - h * dq, P)) / (2 * h)
        C = dn.coriolis_matrix(q, dq, P)
        N = Mdot - 2 * C
        scale = np.abs(Mdot).max()
        np.testing.assert_allclose(N + N.T, 0, atol=1e-7 * scale)
        # Control: dM/dt - C (or the slides' J^T m_nt J) would fail the same test.
        assert np.abs((Mdot - C) + (Mdot - C).T).max() > 1e-3 * scale
        # dM/dt = C + C^T is the same identity stated once more.
        np.testing.assert_allclose(Mdot, C + C.T, atol=1e-7 * scale)


def test_regressor_times_pi_is_the_torque(rng):
    pi = dn.dynamic_parameters(P)
    np.testing.assert_allclose(pi, [PAR["m_n"] + 1.5 * PAR["m_B"],
                                    PAR["I_A"] + (PAR["m_c"] + PAR["m_B"] / 2) * PAR["l_A"] ** 2,
                                    PAR["m_A"] * PAR["l_A"] / 2 + (PAR["m_c"] + PAR["m_B"] / 2) * PAR["l_A"]],
                               rtol=1e-15)
    for x in working_states(rng, 30):
        q, dq = x[:3], x[3:]
        ddq = rng.normal(0, 20, 3)
        tau = dn.mass_matrix(q, P) @ ddq + dn.coriolis_matrix(q, dq, P) @ dq + dn.gravity_vector(q, P)
        scale = 1 + np.abs(tau).max()
        np.testing.assert_allclose(dn.regressor(q, dq, ddq, P) @ pi, tau, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(dn.inverse_dynamics(q, dq, ddq, P), tau, rtol=0, atol=1e-12 * scale)
        # The columns as derived: J^T (g_bar + X''), q'', -g cos q.
        J, Jd = dn.jacobian(q, P), dn.jacobian_dot(q, dq, P)
        Y = np.column_stack([J.T @ (np.array([0, 0, PAR["g"]]) + J @ ddq + Jd @ dq), ddq, -PAR["g"] * np.cos(q)])
        np.testing.assert_allclose(dn.regressor(q, dq, ddq, P), Y, rtol=1e-12, atol=1e-12)


def test_slotine_li_regressor(rng):
    pi = dn.dynamic_parameters(P)
    for x in working_states(rng, 30):
        q, dq = x[:3], x[3:]
        dqr, ddqr = rng.normal(0, 2, 3), rng.normal(0, 20, 3)
        rhs = dn.mass_matrix(q, P) @ ddqr + dn.coriolis_matrix(q, dq, P) @ dqr + dn.gravity_vector(q, P)
        Yr = dn.reference_regressor(q, dq, dqr, ddqr, P)
        np.testing.assert_allclose(Yr @ pi, rhs, rtol=0, atol=1e-12 * (1 + np.abs(rhs).max()))
        # With q'_r = q', q''_r = q'' it is the ordinary regressor.
        np.testing.assert_allclose(dn.reference_regressor(q, dq, dq, ddqr, P), dn.regressor(q, dq, ddqr, P),
                                   rtol=1e-13, atol=1e-14)


def test_forward_dynamics_inverts_inverse_dynamics(rng):
    for x in working_states(rng, 30):
        tau = rng.normal(0, 0.5, 3)
        xdot = dn.forward_dynamics(x, tau, P)
        np.testing.assert_array_equal(xdot[:3], x[3:])
        np.testing.assert_allclose(dn.inverse_dynamics(x[:3], x[3:], xdot[3:], P), tau, rtol=0, atol=1e-12)


def test_forward_dynamics_agrees_with_the_kkt_accelerations(rng):
    """Pointwise: the DAE's accelerations (no Baumgarte correction on the manifold) are the reduced ones."""
    for x in working_states(rng, 20):
        q, dq = x[:3], x[3:]
        X = dn.forward_kinematics(q, P)
        dX = REF.platform_velocity(q, X, dq)
        tau = rng.normal(0, 0.5, 3)
        dds = REF.accelerations(np.r_[q, X], np.r_[dq, dX], tau)
        ddq = dn.forward_dynamics(x, tau, P)[3:]
        np.testing.assert_allclose(ddq, dds[:3], rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------------ 3. energy
def test_free_motion_conserves_energy():
    """tau = 0 under gravity: T + V constant, relative to the largest kinetic energy reached."""
    q0 = consistent_point(np.array([0.02, 0.01, -0.26]))
    x0 = np.r_[q0, 0.5, -0.4, 0.3]
    t_eval = np.linspace(0, 0.15, 61)
    sol = scipy.integrate.solve_ivp(lambda t, x: dn.forward_dynamics(x, np.zeros(3), P), (0, 0.15), x0,
                                    method="DOP853", rtol=1e-12, atol=1e-13, t_eval=t_eval)
    assert sol.success
    disc, margin, det = dn.forward_kinematics_margins(sol.y[:3].T, P)
    assert margin.min() > 0.01  # the fall stays where the direct kinematics is defined
    E = dn.energy(sol.y.T, P)
    T = E - np.array([REF.potential(y[:3], dn.forward_kinematics(y[:3], P)) for y in sol.y.T])
    scale = T.max()
    assert scale > 10 * T[0]  # gravity did real work: the test would see a wrong G
    assert np.abs(E - E[0]).max() < 1e-9 * scale
    # Control: a small constant torque does work, which the same check sees.
    sol_u = scipy.integrate.solve_ivp(lambda t, x: dn.forward_dynamics(x, np.full(3, 0.01), P), (0, 0.15), x0,
                                      method="DOP853", rtol=1e-12, atol=1e-13, t_eval=t_eval)
    assert np.abs(dn.energy(sol_u.y.T, P) - E[0]).max() > 1e-6 * scale


# ------------------------------------------------------------------ 4. statics at the slides' goal
def test_gravity_torque_at_goal_by_virtual_work():
    """tau = dV(FK(q))/dq: virtual work of gravity along the constraint manifold, FK solved in this file."""
    _, margin, _, _ = dn.inverse_kinematics_margins(GOAL, P)
    assert margin.min() > 0.05, "the slides' goal should be inside the reachable set"
    q = consistent_point(GOAL)
    h = 1e-6
    tau = np.zeros(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        Vp = REF.potential(q + e, REF.closure(q + e, GOAL))
        Vm = REF.potential(q - e, REF.closure(q - e, GOAL))
        tau[i] = (Vp - Vm) / (2 * h)
    G = dn.gravity_vector(q, P)
    np.testing.assert_allclose(G, tau, rtol=1e-7, atol=1e-9)
    # The robot is held still by tau = G: zero acceleration from rest.
    np.testing.assert_allclose(dn.forward_dynamics(np.r_[q, 0, 0, 0], G, P)[3:], 0, atol=1e-10)
    # Second route, principle of virtual work with J from finite differences of the closure:
    # tau^T dq + F^T dX + Q_arms^T dq = 0 with F = -m_nt g e_z, Q_arms = -dV_arms/dq.
    Jfd = np.column_stack([(REF.closure(q + h * np.eye(3)[i], GOAL) - REF.closure(q - h * np.eye(3)[i], GOAL))
                           / (2 * h) for i in range(3)])
    F = np.array([0, 0, -REF.m_p * REF.g])
    Q_arms = -REF.g * (REF.m_A * REF.point_d(q, REF.lA / 2)[:, 2] + REF.m_e * REF.point_d(q, REF.lA)[:, 2])
    np.testing.assert_allclose(G, -(Jfd.T @ F) - Q_arms, rtol=1e-7, atol=1e-9)


# ------------------------------------------------------------------ 5. backends
def _args(name, x, rng):
    q, dq = x[:3], x[3:]
    return {
        "mass_matrix": (q,), "coriolis_matrix": (q, dq), "gravity_vector": (q,),
        "forward_dynamics": (x, rng.normal(0, 0.5, 3)), "inverse_dynamics": (q, dq, rng.normal(0, 20, 3)),
        "regressor": (q, dq, rng.normal(0, 20, 3)),
        "reference_regressor": (q, dq, rng.normal(0, 2, 3), rng.normal(0, 20, 3)),
        "energy": (x,), "dynamic_parameters": (),
    }[name]


def test_dynamics_functions_are_generated():
    assert set(DYNAMICS) <= set(dn.__all__)
    assert set(DYNAMICS) <= set(dc.FUNCTION_NAMES)


@pytest.mark.parametrize("name", DYNAMICS)
def test_numpy_and_casadi_agree(name, rng):
    xs = working_states(rng, 12)
    args = [_args(name, x, rng) for x in xs]
    fn_np, fn_ca = getattr(dn, name), getattr(dc, name)
    batched = fn_np(*[np.array(col) for col in zip(*args)], P) if args[0] else None
    for k, a in enumerate(args):
        single = fn_np(*a, P)
        ref = np.asarray(fn_ca(*a, P), dtype=float)
        np.testing.assert_allclose(single.reshape(ref.shape), ref, rtol=1e-12, atol=1e-12)
        if batched is not None:
            np.testing.assert_allclose(batched[k], single, rtol=1e-14, atol=1e-15)
    # CasADi's own batch (map over columns) against the numpy batch.
    if args[0]:
        fmap = fn_ca.map(len(args))
        cols = [np.array(col).T for col in zip(*args)]
        out = np.asarray(fmap(*cols, P), dtype=float)
        ref = np.array(batched)
        ref = ref.T if ref.ndim == 2 else (ref.reshape(len(args)) if ref.ndim == 1 else
                                           np.concatenate(list(ref), axis=1))
        np.testing.assert_allclose(out.reshape(ref.shape), ref, rtol=1e-12, atol=1e-12)
