"""Tests of dynagen.symbolic.constrained on textbook closed chains.

* slider-crank: against the closed-form route (substitute s(theta), plain
  Euler-Lagrange on theta), symbolically;
* four-bar linkage (n = 1, m = 2) and a planar five-bar with the platform
  point as dependent coordinates, Phi_i = |X - C_i(alpha)|^2 - l_B^2 as for
  the Delta robot (n = 2, m = 2): against a Lagrange-multiplier (KKT)
  formulation on the full coordinates, energy conservation, and the
  skew-symmetry of dM_r/dt - 2 C_r.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
import sympy as sp

from dynagen.symbolic.constrained import LinearSolve, reduce_closed_chain
from dynagen.symbolic.lagrange import euler_lagrange, time_derivative

SEED = 20240611


def _e(phi):
    return sp.Matrix([sp.cos(phi), sp.sin(phi)])


# --------------------------------------------------------------------------
# Numerical evaluation of a structured model, in the order a code generator
# would emit it: solve for J, dq_d = J dq_a, solve for Jdot, then M, C, G.
# --------------------------------------------------------------------------


class _Numeric:
    def __init__(self, model, values):
        self.model = model
        self.n, self.m = len(model.qa), len(model.qd)
        q, dq = list(model.q), list(model.dq)
        Js, Jds = list(model.J_relation.unknown), list(model.Jdot_relation.unknown)
        x = lambda e: e.xreplace(values)  # noqa: E731
        lam = lambda args, e: sp.lambdify(args, x(e), "numpy")  # noqa: E731
        self._Phi = lam([q], model.Phi)
        self._Phi_d = lam([q], model.Phi_d)
        self._Phi_a = lam([q], model.Phi_a)
        self._Jdot_rhs = lam([q, dq, Js], model.Jdot_relation.B)
        self._M = lam([q, Js], model.M)
        self._C = lam([q, dq, Js, Jds], model.C)
        self._G = lam([q, Js], model.G)
        self._T = lam([q, dq], model.T)
        self._V = lam([q], model.V)

    def closure(self, qa, qd_guess):
        """Dependent coordinates with Phi(qa, qd) = 0, by scipy's hybrid Newton method."""
        qa = np.asarray(qa, float)
        fun = lambda qd: self._Phi(np.r_[qa, qd]).ravel()  # noqa: E731
        jac = lambda qd: np.asarray(self._Phi_d(np.r_[qa, qd]), float)  # noqa: E731
        sol = scipy.optimize.root(fun, qd_guess, jac=jac, method="hybr", options={"xtol": 1e-15})
        qd = sol.x
        for _ in range(2):  # polish to machine precision
            qd = qd - np.linalg.solve(jac(qd), fun(qd))
        assert np.max(np.abs(fun(qd))) < 1e-13
        return qd

    def steps(self, qa, qd, dqa):
        q = np.r_[qa, qd]
        Phi_d = np.asarray(self._Phi_d(q), float)
        J = np.linalg.solve(Phi_d, -np.asarray(self._Phi_a(q), float))
        dqd = J @ dqa
        dq = np.r_[dqa, dqd]
        Jdot = np.linalg.solve(Phi_d, np.asarray(self._Jdot_rhs(q, dq, J.ravel()), float))
        return q, dq, J, Jdot

    def reduced(self, qa, qd, dqa):
        q, dq, J, Jdot = self.steps(qa, qd, dqa)
        M = np.asarray(self._M(q, J.ravel()), float)
        C = np.asarray(self._C(q, dq, J.ravel(), Jdot.ravel()), float)
        G = np.asarray(self._G(q, J.ravel()), float).ravel()
        return M, C, G

    def energy(self, qa, qd, dqa):
        q, dq, _, _ = self.steps(qa, qd, dqa)
        return float(self._T(q, dq) + self._V(q))


# --------------------------------------------------------------------------
# (a) slider-crank
# --------------------------------------------------------------------------

th, s, dth, ds, ddth = sp.symbols("theta s dtheta ds ddtheta")
r, l, Ic, m_s, m_c, r_c, g, k, s0 = sp.symbols("r l I_c m_s m_c r_c g k s0", positive=True)
SC_PHI = [(s - r * sp.cos(th)) ** 2 + (r * sp.sin(th)) ** 2 - l**2]
SC_T = Ic * dth**2 / 2 + m_s * ds**2 / 2
# Crank weight and a spring on the slider, so that G_r also projects a dependent-coordinate force.
SC_V = m_c * g * r_c * sp.sin(th) + k * (s - s0) ** 2 / 2
SC_B = l**2 - r**2 * sp.sin(th) ** 2
SC_S_OF_THETA = r * sp.cos(th) + sp.sqrt(SC_B)  # the closed-form solution, slider on the far side


def _slider_crank_closed_form():
    """Torque by the second route: substitute s(theta), Euler-Lagrange on theta alone."""
    ds_dth = sp.diff(SC_S_OF_THETA, th)
    T = Ic * dth**2 / 2 + m_s * (ds_dth * dth) ** 2 / 2
    V = SC_V.xreplace({s: SC_S_OF_THETA})
    return euler_lagrange(T, V, [th], [dth], [ddth])[0]


def _is_radical_identity(expr) -> bool:
    """Exact test of ``expr == 0`` for rational expressions in sin, cos and sqrt(SC_B).

    Powers ``SC_B**(k/2)`` become ``w**k``, sin and cos become ``S``, ``C``;
    the numerator must then reduce to zero modulo ``w**2 - SC_B`` and
    ``S**2 + C**2 - 1``. Their leading terms ``w**2``, ``S**2`` are coprime,
    so the two already form a Groebner basis and the remainder is a proof.
    """
    w, S, C = sp.symbols("w S C")
    e = expr.replace(lambda x: x.is_Pow and x.base == SC_B, lambda x: w ** (2 * x.exp))
    e = e.xreplace({sp.sin(th): S, sp.cos(th): C})
    assert not e.has(th), "an angle or radical was not captured by the replacement"
    num = sp.expand(sp.numer(sp.together(e)))
    rels = [w**2 - SC_B.xreplace({sp.sin(th): S}), S**2 + C**2 - 1]
    _, rem = sp.reduced(num, rels, w, S, C, order="lex")
    return rem == 0


@pytest.fixture(scope="module")
def slider_crank():
    return reduce_closed_chain(SC_T, SC_V, [th], [dth], [s], [ds], SC_PHI, [ddth])


def test_slider_crank_matches_closed_form_symbolically():
    red = reduce_closed_chain(SC_T, SC_V, [th], [dth], [s], [ds], SC_PHI, [ddth], explicit=True)
    assert red.explicit and not (red.M.free_symbols | red.C.free_symbols) & {ds}
    on_path = {s: SC_S_OF_THETA}
    # Textbook inertia: M = I_c + m_s (ds/dtheta)^2 with
    # ds/dtheta = -r sin(theta) - r^2 sin(theta) cos(theta) / sqrt(l^2 - r^2 sin^2(theta)).
    ds_dth = -r * sp.sin(th) - r**2 * sp.sin(th) * sp.cos(th) / sp.sqrt(SC_B)
    assert _is_radical_identity(red.M[0, 0].xreplace(on_path) - (Ic + m_s * ds_dth**2))
    assert _is_radical_identity(red.lhs()[0].xreplace(on_path) - _slider_crank_closed_form())
    # Control: a wrong sign in the Coriolis term must be detected.
    wrong = red.M * sp.Matrix([ddth]) - red.C * sp.Matrix([dth]) + red.G
    assert not _is_radical_identity(wrong[0].xreplace(on_path) - _slider_crank_closed_form())


def test_slider_crank_structured_form_numerically(slider_crank):
    red = slider_crank
    assert red.M == sp.Matrix([[Ic + m_s * red.J[0, 0] ** 2]])
    values = {r: 0.1, l: 0.35, Ic: 0.02, m_s: 0.7, m_c: 0.4, r_c: 0.05, g: 9.81, k: 30.0, s0: 0.3}
    num = _Numeric(red, values)
    ref = sp.lambdify([th, dth, ddth], _slider_crank_closed_form().xreplace(values), "numpy")
    s_of = sp.lambdify([th], SC_S_OF_THETA.xreplace(values), "numpy")
    rng = np.random.default_rng(SEED)
    for _ in range(25):
        a, da, dda = rng.uniform(-np.pi, np.pi), rng.normal(0, 3), rng.normal(0, 10)
        sd = num.closure([a], [s_of(a) + 0.01])
        assert sd[0] == pytest.approx(s_of(a), abs=1e-13)
        M, C, G = num.reduced([a], sd, np.array([da]))
        tau = M[0, 0] * dda + C[0, 0] * da + G[0]
        assert tau == pytest.approx(ref(a, da, dda), rel=1e-12, abs=1e-12)


def test_validation_errors():
    with pytest.raises(ValueError, match="square"):
        reduce_closed_chain(SC_T, SC_V, [th], [dth], [s], [ds], SC_PHI + [s - 1])
    with pytest.raises(ValueError, match="quadratic"):
        reduce_closed_chain(SC_T + dth, SC_V, [th], [dth], [s], [ds], SC_PHI)
    with pytest.raises(ValueError, match="holonomic"):
        reduce_closed_chain(SC_T, SC_V, [th], [dth], [s], [ds], [SC_PHI[0] + ds])


# --------------------------------------------------------------------------
# (b) four-bar and five-bar linkages
# --------------------------------------------------------------------------


@dataclass
class _Chain:
    name: str
    qa: tuple
    dqa: tuple
    qd: tuple
    dqd: tuple
    T: sp.Expr
    V: sp.Expr
    Phi: list
    values: dict
    sample: object  # rng -> (qa, qd_guess)


def _rod_energy(p0, phi, dphi, q, dq, mass, length):
    """Uniform rod of ``mass`` and ``length`` from ``p0`` along angle ``phi``."""
    pc = p0 + length / 2 * _e(phi)
    vc = pc.jacobian(sp.Matrix(q)) * sp.Matrix(dq)
    T = mass * (vc.T * vc)[0, 0] / 2 + mass * length**2 / 12 * dphi**2 / 2
    return T, g * mass * pc[1]


def _four_bar() -> _Chain:
    t1, t2, t3 = sp.symbols("theta1 theta2 theta3")
    d1, d2, d3 = sp.symbols("dtheta1 dtheta2 dtheta3")
    L0, L1, L2, L3, m1, m2, m3 = sp.symbols("L0 L1 L2 L3 m1 m2 m3", positive=True)
    q, dq = (t1, t2, t3), (d1, d2, d3)
    O, D = sp.zeros(2, 1), sp.Matrix([L0, 0])
    A = L1 * _e(t1)
    parts = [
        _rod_energy(O, t1, d1, q, dq, m1, L1),
        _rod_energy(A, t2, d2, q, dq, m2, L2),
        _rod_energy(D, t3, d3, q, dq, m3, L3),
    ]
    T = sp.Add(*[p[0] for p in parts])
    V = sp.Add(*[p[1] for p in parts])
    loop = A + L2 * _e(t2) - D - L3 * _e(t3)
    # Grashof crank-rocker (0.3 + 1.0 < 1.0 + 0.8, crank shortest): assembles for every crank angle.
    values = {L0: 1.0, L1: 0.3, L2: 1.0, L3: 0.8, m1: 0.5, m2: 1.2, m3: 0.9, g: 9.81}

    def sample(rng):
        return np.array([rng.uniform(-np.pi, np.pi)]), np.array([0.6, 1.6])

    return _Chain("four-bar", (t1,), (d1,), (t2, t3), (d2, d3), T, V, list(loop), values, sample)


def _five_bar() -> _Chain:
    """Planar analogue of the Delta: arms in joint angles, the end point X dependent.

    The distal links are uniform rods between the elbow C_i and X; a rod whose
    ends move with v_P, v_Q has T = m (|v_P|^2 + v_P . v_Q + |v_Q|^2) / 6. They
    make the full inertia matrix depend on the arm angles, so C_full != 0.
    """
    a1, a2, x, y = sp.symbols("alpha1 alpha2 x y")
    da1, da2, dx, dy = sp.symbols("dalpha1 dalpha2 dx dy")
    b, lA, lB, I_A, m_A, r_A, m_B, m_P = sp.symbols("b l_A l_B I_A m_A r_A m_B m_P", positive=True)
    q, dq = (a1, a2, x, y), (da1, da2, dx, dy)
    X, dX = sp.Matrix([x, y]), sp.Matrix([dx, dy])
    bases = [sp.Matrix([-b, 0]), sp.Matrix([b, 0])]
    elbows = [bases[0] + lA * _e(a1), bases[1] + lA * _e(a2)]
    Phi = [((X - Ci).T * (X - Ci))[0, 0] - lB**2 for Ci in elbows]
    T = I_A * (da1**2 + da2**2) / 2 + m_P * (dX.T * dX)[0, 0] / 2
    V = g * (m_A * r_A * (sp.sin(a1) + sp.sin(a2)) + m_P * y)
    for Ci in elbows:
        vC = Ci.jacobian(sp.Matrix(q)) * sp.Matrix(dq)
        T += m_B * ((vC.T * vC)[0, 0] + (vC.T * dX)[0, 0] + (dX.T * dX)[0, 0]) / 6
        V += g * m_B * (Ci[1] + y) / 2
    values = {b: 0.2, lA: 0.3, lB: 0.5, I_A: 0.03, m_A: 0.6, r_A: 0.12, m_B: 0.25, m_P: 0.8, g: 9.81}

    def sample(rng):
        qa = np.array([-2.4, -0.7]) + rng.uniform(-0.3, 0.3, 2)
        return qa, np.array([0.0, -0.45])  # guess on the lower (working) branch

    return _Chain("five-bar", (a1, a2), (da1, da2), (x, y), (dx, dy), T, V, Phi, values, sample)


CHAINS = {"four-bar": _four_bar, "five-bar": _five_bar}


@pytest.fixture(scope="module", params=sorted(CHAINS))
def chain(request):
    ch = CHAINS[request.param]()
    model = reduce_closed_chain(ch.T, ch.V, ch.qa, ch.dqa, ch.qd, ch.dqd, ch.Phi)
    return ch, model, _Numeric(model, ch.values)


def _kkt_forward_dynamics(ch):
    """Forward dynamics of the full coordinates with multipliers, ``(tau, q, dq) -> ddq``.

    ``[MM Phi_q^T; Phi_q 0] [ddq; -lambda] = [E tau - h; -dPhi_q/dt dq]``,
    built from the plain Euler-Lagrange operator (``MM ddq + h``) and the
    constraint Jacobian, independently of the projection under test.
    """
    qs, dqs = ch.qa + ch.qd, ch.dqa + ch.dqd
    dds = sp.symbols(f"dd0:{len(qs)}")
    EL = euler_lagrange(ch.T, ch.V, qs, dqs, dds).xreplace(ch.values)
    MM = EL.jacobian(sp.Matrix(dds))
    h = EL.xreplace({a: 0 for a in dds})
    Phi_q = sp.Matrix(ch.Phi).xreplace(ch.values).jacobian(sp.Matrix(qs))
    gamma = -(Phi_q * sp.Matrix(dqs)).jacobian(sp.Matrix(qs)) * sp.Matrix(dqs)
    f = sp.lambdify([qs, dqs], [MM, h, Phi_q, gamma], "numpy")
    n, m = len(ch.qa), len(ch.qd)

    def ddq(tau, q, dq):
        MMn, hn, Pq, gn = (np.asarray(v, float) for v in f(q, dq))
        K = np.block([[MMn, Pq.T], [Pq, np.zeros((m, m))]])
        rhs = np.r_[np.r_[tau, np.zeros(m)] - hn.ravel(), gn.ravel()]
        return np.linalg.solve(K, rhs)[: n + m]

    return ddq


def test_reduced_torque_matches_kkt_multiplier_formulation(chain):
    ch, model, num = chain
    n = len(ch.qa)
    forward = _kkt_forward_dynamics(ch)
    rng = np.random.default_rng(SEED)
    for _ in range(20):
        qa, guess = ch.sample(rng)
        qd = num.closure(qa, guess)
        dqa = rng.normal(0, 2, n)
        tau = rng.normal(0, 3, n)
        q, dq, J, Jdot = num.steps(qa, qd, dqa)
        ddq = forward(tau, q, dq)
        M, C, G = num.reduced(qa, qd, dqa)
        tau_r = M @ ddq[:n] + C @ dqa + G
        np.testing.assert_allclose(tau_r, tau, rtol=0, atol=1e-9 * (1 + np.abs(tau).max()))
        # The KKT solution also has to move the dependent coordinates as ddq_d = J ddq_a + Jdot dq_a.
        np.testing.assert_allclose(ddq[n:], J @ ddq[:n] + Jdot @ dqa, rtol=0, atol=1e-9 * (1 + np.abs(ddq).max()))


def test_mass_matrix_symmetric_positive_definite(chain):
    ch, model, num = chain
    rng = np.random.default_rng(SEED + 1)
    for _ in range(10):
        qa, guess = ch.sample(rng)
        qd = num.closure(qa, guess)
        M, _, _ = num.reduced(qa, qd, np.zeros(len(qa)))
        np.testing.assert_allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0


def test_skew_symmetry_symbolic(chain):
    # dM_r/dt along the constrained motion: q moves with dq (dq_d = J dq_a) and J with Jdot.
    # The identity holds for every value of J, Jdot and dq_d, so it is checked as a polynomial identity.
    ch, model, _ = chain
    J, Jdot = model.J_relation.unknown, model.Jdot_relation.unknown
    Mdot = time_derivative(model.M, list(model.q) + list(J), list(model.dq) + list(Jdot))
    N = Mdot - 2 * model.C
    assert (N + N.T).applyfunc(sp.expand) == sp.zeros(*N.shape)
    # Control: the skew part does not vanish by accident of the test (for n = 1 it is 0 anyway).
    assert (Mdot - model.C).applyfunc(sp.expand) != sp.zeros(*N.shape)


def test_skew_symmetry_along_true_motion(chain):
    # Finite differences of M_r along a motion that satisfies the constraints
    # exactly (q_d from the closure at every instant) test J and Jdot numerically.
    ch, model, num = chain
    n = len(ch.qa)
    rng = np.random.default_rng(SEED + 2)
    h = 1e-5
    for _ in range(5):
        qa, guess = ch.sample(rng)
        qd = num.closure(qa, guess)
        dqa = rng.normal(0, 2, n)
        Ms = []
        for t in (-h, h):
            qa_t = qa + t * dqa
            Ms.append(num.reduced(qa_t, num.closure(qa_t, qd), dqa)[0])
        Mdot = (Ms[1] - Ms[0]) / (2 * h)
        _, C, _ = num.reduced(qa, qd, dqa)
        N = Mdot - 2 * C
        scale = 1 + np.abs(Mdot).max()
        np.testing.assert_allclose(N + N.T, 0, atol=1e-7 * scale)


def test_energy_conserved_without_torque(chain):
    ch, model, num = chain
    n, m = len(ch.qa), len(ch.qd)
    rng = np.random.default_rng(SEED + 3)
    qa0, guess = ch.sample(rng)
    qd0 = num.closure(qa0, guess)
    dqa0 = rng.normal(0, 1.5, n)

    def rhs(t, x):
        qa, qd, dqa = x[:n], x[n : n + m], x[n + m :]
        q, dq, J, _ = num.steps(qa, qd, dqa)
        M, C, G = num.reduced(qa, qd, dqa)
        ddqa = np.linalg.solve(M, -(C @ dqa + G))
        return np.r_[dqa, J @ dqa, ddqa]

    sol = scipy.integrate.solve_ivp(
        rhs, (0.0, 0.5), np.r_[qa0, qd0, dqa0], method="DOP853", rtol=1e-12, atol=1e-12
    )
    assert sol.success
    xs = sol.y.T
    E = np.array([num.energy(x[:n], x[n : n + m], x[n + m :]) for x in xs])
    Ts = np.array([num._T(*num.steps(x[:n], x[n : n + m], x[n + m :])[:2]) for x in xs])
    # V has an arbitrary zero, so the drift is measured against the kinetic energy, a scale
    # independent of it; the motion must trade a good part of it with V, or the check is idle.
    scale = Ts.max()
    assert np.ptp(Ts) > 0.2 * scale
    assert np.max(np.abs(E - E[0])) <= 1e-8 * scale
    # The trajectory stayed on the constraint manifold, so the check is meaningful.
    phi = np.array([num._Phi(x[: n + m]).ravel() for x in xs])
    assert np.abs(phi).max() < 1e-9


def test_linear_solve_relations(chain):
    ch, model, _ = chain
    m, n = len(ch.qd), len(ch.qa)
    rel = model.J_relation
    assert isinstance(rel, LinearSolve) and rel.unknown.shape == (m, n)
    res = rel.residual().xreplace(rel.substitution())
    assert res.applyfunc(lambda e: sp.cancel(sp.expand(e))) == sp.zeros(m, n)
    cols = rel.column_solves()
    assert len(cols) == n and all(len(t) == m and b.shape == (m, 1) for t, A, b in cols)
    assert [name for name, _ in model.steps()] == ["J", "dqd", "Jdot"]
    # The structured reduced model is written in the named J symbols, not in J solved out.
    assert model.M.free_symbols & set(rel.unknown)


def test_explicit_form_agrees_with_structured(chain):
    ch, model, num = chain
    explicit = reduce_closed_chain(ch.T, ch.V, ch.qa, ch.dqa, ch.qd, ch.dqd, ch.Phi, explicit=True)
    free = explicit.M.free_symbols | explicit.C.free_symbols | explicit.G.free_symbols
    assert not free & (set(model.J_relation.unknown) | set(model.Jdot_relation.unknown) | set(ch.dqd))
    args = [list(ch.qa + ch.qd), list(ch.dqa)]
    f = sp.lambdify(args, [explicit.M.xreplace(ch.values), explicit.C.xreplace(ch.values), explicit.G.xreplace(ch.values)])
    rng = np.random.default_rng(SEED + 4)
    for _ in range(5):
        qa, guess = ch.sample(rng)
        qd = num.closure(qa, guess)
        dqa = rng.normal(0, 2, len(qa))
        for a, b in zip(f(np.r_[qa, qd], dqa), num.reduced(qa, qd, dqa)):
            np.testing.assert_allclose(np.asarray(a, float).reshape(b.shape), b, rtol=1e-11, atol=1e-11)
