"""Tests of dynagen.symbolic.afl: relative degree and approximate I/O linearization.

The reference system is the ball and beam of Hauser, Sastry and Kokotovic
(IEEE TAC 37(3), 1992), built here from its Lagrangian. Their known answers:
the output ``y = r`` has ``L_g L_f^2 h = 2 B x1 x4``, which vanishes at the
origin but not identically, so the relative degree is not defined there;
dropping the term ``psi = 2 B x1 x4 u`` from ``y'''`` gives approximate
relative degree 4 with

    xi   = (x1, x2, B x1 x4^2 - B G sin x3, B x2 x4^2 - B G x4 cos x3),
    b(x) = B^2 x1 x4^4 + B G (1 - B) x4^2 sin x3        (our Gamma),
    a(x) = 2 B x2 x4 - B G cos x3                        (our E).

(The slides print E without the factor 2 and "m g" for "B G": typos.)

Every check goes through a route other than the module's Lie derivatives:
differentiation of y(t) along trajectories written as functions of time,
finite differences of simulated trajectories, or the exact closed-loop
derivative computed from the closed-loop vector field.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from dynagen.symbolic.afl import (
    approximate_io_linearization,
    neglect_drift_terms,
    neglected_drift_terms,
    neglected_input_terms,
    relative_degree,
    vanishing_order,
)

SEED = 20240611
# Hauser et al.'s numbers: a solid ball (J_b = 2/5 M R^2) gives B = 5/7.
B_VAL = 5.0 / 7.0
G_VAL = 9.81

x1, x2, x3, x4 = X4 = sp.symbols("x1 x2 x3 x4", real=True)
X8 = sp.symbols("x1:9", real=True)
B, G = sp.symbols("B G", positive=True)
u, du, ddu, dddu, ddddu = U_DOTS = sp.symbols("u du ddu dddu ddddu", real=True)


# ----------------------------------------------------------------------------
# fixtures: textbook systems
# ----------------------------------------------------------------------------


def ball_and_beam_from_lagrangian():
    """Ball and beam state equations from the Lagrangian (Hauser et al. 1992, eq. 2).

    T = 1/2 (J_b/R^2 + M) r'^2 + 1/2 (J + J_b + M r^2) theta'^2, V = M G r sin theta.
    The r equation gives r''; the beam torque is pre-compensated so that
    theta'' = u, as in the paper. Returns f, g, h in x = (r, r', theta, theta')
    and B = M / (J_b/R^2 + M).
    """
    M, Jb, R, J, Gs = sp.symbols("M J_b R J G", positive=True)
    r, dr, th, dth, ddr = sp.symbols("r dr th dth ddr")
    T = (Jb / R**2 + M) * dr**2 / 2 + (J + Jb + M * r**2) * dth**2 / 2
    V = M * Gs * r * sp.sin(th)
    # d/dt dT/dr' only involves r'' because dT/dr' = (J_b/R^2 + M) r'.
    el_r = sp.diff(sp.diff(T, dr), dr) * ddr - sp.diff(T, r) + sp.diff(V, r)
    rdd = sp.solve(el_r, ddr)[0]
    Bexpr = M / (Jb / R**2 + M)
    subs = {r: x1, dr: x2, th: x3, dth: x4}
    f = sp.Matrix([x2, rdd.xreplace(subs), x4, 0])
    return f, sp.Matrix([0, 0, 0, 1]), sp.Matrix([x1]), Bexpr, Gs


def ball_and_beam():
    """Standard state equations, with B and G as symbols."""
    f = sp.Matrix([x2, B * (x1 * x4**2 - G * sp.sin(x3)), x4, 0])
    return f, sp.Matrix([0, 0, 0, 1]), sp.Matrix([x1])


def ball_and_plate():
    """Ball and plate (Ho, Rizal and Chu 2013): two balls and beams coupled by x7 x8 terms.

    x = (x, y, alpha, beta, x', y', alpha', beta'), the plate angles driven by
    pre-compensated accelerations alpha'' = u1, beta'' = u2.
    """
    a1, a2, a3, a4, a5, a6, a7, a8 = X8
    f = sp.Matrix(
        [
            a5,
            a6,
            a7,
            a8,
            B * (a1 * a7**2 + a2 * a7 * a8 - G * sp.sin(a3)),
            B * (a2 * a8**2 + a1 * a7 * a8 - G * sp.sin(a4)),
            0,
            0,
        ]
    )
    g = sp.zeros(8, 2)
    g[6, 0] = 1
    g[7, 1] = 1
    return f, g, sp.Matrix([a1, a2])


def time_derivatives(h, f, g, x, n_der):
    """y, y', ..., y^(n_der) of y = h(x(t)) along x' = f + g u(t), single input.

    Independent of the Lie-derivative code: the state is a sympy Function of
    t, differentiated by sympy's chain rule, and every x_j' is replaced by the
    right-hand side. Returned in the symbols x, u, du (= u'), ddu, ...
    """
    t = sp.Symbol("t")
    Xt = [sp.Function(f"X{j}")(t) for j in range(len(x))]
    Ut = sp.Function("U")(t)
    to_t = dict(zip(x, Xt))
    rhs = (f + g * Ut).xreplace(to_t)
    y = h[0, 0].xreplace(to_t)
    out = []
    for _ in range(n_der):
        y = sp.diff(y, t)
        y = y.subs({sp.Derivative(Xt[j], t): rhs[j, 0] for j in range(len(x))})
        out.append(y)
    udots = U_DOTS
    back = {}
    # highest derivative first, so that Derivative(U, t) is not eaten by U -> u
    for k in range(n_der, 0, -1):
        back[sp.Derivative(Ut, (t, k))] = udots[k]
    res = []
    for y in out:
        y = y.subs(back).subs(Ut, udots[0]).xreplace({v: k for k, v in to_t.items()})
        res.append(y)
    return res


# ----------------------------------------------------------------------------
# ball and beam: relative degree and the Hauser et al. approximation
# ----------------------------------------------------------------------------


def test_fixture_lagrangian_gives_standard_ball_and_beam():
    f, _, _, Bexpr, Gs = ball_and_beam_from_lagrangian()
    expected = Bexpr * (x1 * x4**2 - Gs * sp.sin(x3))
    assert sp.simplify(f[1] - expected) == 0


def test_relative_degree_ball_and_beam_not_defined_at_origin():
    f, g, h = ball_and_beam()
    rd = relative_degree(f, g, h, X4, point=(0, 0, 0, 0))
    assert rd.degrees == (3,)
    assert sp.expand(rd.decoupling_matrix[0, 0] - 2 * B * x1 * x4) == 0
    assert rd.decoupling_at_point == sp.Matrix([[0]])
    assert rd.well_defined is False
    assert "vanishes at the point" in rd.reason

    # Off the set x1 x4 = 0 the same coefficient is nonzero: degree 3 is well defined.
    rd_off = relative_degree(f, g, h, X4, point=(sp.Rational(1, 10), 0, 0, sp.Rational(1, 5)))
    assert rd_off.well_defined is True and rd_off.degrees == (3,)


def test_relative_degree_from_time_derivatives_agrees():
    # Independent route: u first appears in y''' through 2 B x1 x4.
    f, g, h = ball_and_beam()
    ys = time_derivatives(h, f, g, X4, 3)
    assert [sp.diff(y, u) for y in ys[:2]] == [0, 0]
    assert sp.expand(sp.diff(ys[2], u) - 2 * B * x1 * x4) == 0


def test_ball_and_beam_afl_matches_hauser():
    f, g, h = ball_and_beam()
    res = approximate_io_linearization(f, g, h, X4, operating_point=(0, 0, 0, 0))
    assert res.degrees == (4,)
    xi_expected = sp.Matrix(
        [x1, x2, B * x1 * x4**2 - B * G * sp.sin(x3), B * x2 * x4**2 - B * G * x4 * sp.cos(x3)]
    )
    assert (res.xi - xi_expected).applyfunc(sp.expand) == sp.zeros(4, 1)
    b_hauser = B**2 * x1 * x4**4 + B * G * (1 - B) * x4**2 * sp.sin(x3)
    a_hauser = 2 * B * x2 * x4 - B * G * sp.cos(x3)
    assert sp.expand(res.gamma[0] - b_hauser) == 0
    assert sp.expand(res.E[0, 0] - a_hauser) == 0
    assert res.E_at_point == sp.Matrix([[-B * G]])
    assert res.notes == ()
    # Exactly one neglected term: psi = 2 B x1 x4 u in y''' (derivative 3).
    assert res.neglected_drift == ()
    (psi,) = res.neglected_input
    assert (psi.output, psi.derivative) == (0, 3)
    assert sp.expand(psi.term([u]) - 2 * B * x1 * x4 * u) == 0
    col = neglected_input_terms(res, [u])
    assert col == sp.Matrix([0, 0, 2 * B * x1 * x4 * u, 0])


def test_lagrangian_and_standard_fixtures_give_same_linearization():
    f, g, h, Bexpr, Gs = ball_and_beam_from_lagrangian()
    res = approximate_io_linearization(f, g, h, X4)
    fs, gs, hs = ball_and_beam()
    ref = approximate_io_linearization(fs, gs, hs, X4)
    to_phys = {B: Bexpr, G: Gs}
    assert sp.simplify(res.gamma[0] - ref.gamma[0].xreplace(to_phys)) == 0
    assert sp.simplify(res.E[0, 0] - ref.E[0, 0].xreplace(to_phys)) == 0


def test_ball_and_beam_fourth_derivative_by_time_differentiation():
    # Exact y'''' along the true system, minus the time derivative of the
    # neglected term psi u, must be Gamma + E u: the approximate system is
    # y''' = xi4, i.e. y'''' = xi4' exactly.
    f, g, h = ball_and_beam()
    res = approximate_io_linearization(f, g, h, X4)
    y4 = time_derivatives(h, f, g, X4, 4)[3]
    psi = 2 * B * x1 * x4
    dpsi_u = sp.diff(psi, x1) * x2 * u + sp.diff(psi, x4) * u * u + psi * du
    approx = y4 - dpsi_u
    target = res.gamma[0] + res.E[0, 0] * u
    fn = sp.lambdify((X4, u, du, B, G), approx - target, "numpy")
    rng = np.random.default_rng(SEED)
    for _ in range(20):
        xs = rng.uniform(-1.0, 1.0, 4)
        assert abs(fn(xs, rng.normal(), rng.normal(), B_VAL, G_VAL)) < 1e-10


def _rhs_ball_and_beam(u_of_x):
    def rhs(t, s):
        r, dr, th, dth = s
        return [dr, B_VAL * (r * dth**2 - G_VAL * np.sin(th)), dth, u_of_x(s)]

    return rhs


def test_ball_and_beam_last_derivative_by_finite_differences():
    # Along a simulated trajectory of the *true* system with constant u,
    # d/dt xi4(x(t)) = Gamma + E u holds exactly (the last step is not
    # approximated). Fourth-order central difference, h = 1e-2: truncation
    # ~h^4 = 1e-8 against integration noise ~1e-13/h.
    f, g, h = ball_and_beam()
    res = approximate_io_linearization(f, g, h, X4)
    params = {B: B_VAL, G: G_VAL}
    xi4 = sp.lambdify([X4], res.xi[3].xreplace(params), "numpy")
    rhs4 = sp.lambdify([X4, u], (res.gamma[0] + res.E[0, 0] * u).xreplace(params), "numpy")
    rng = np.random.default_rng(SEED + 1)
    step = 1e-2
    for _ in range(5):
        x0 = rng.uniform(-0.5, 0.5, 4)
        uc = rng.normal()
        rhs = _rhs_ball_and_beam(lambda s: uc)
        vals = {}
        for k in (-2, -1, 1, 2):
            sol = solve_ivp(rhs, (0.0, k * step), x0, method="DOP853", rtol=1e-13, atol=1e-13)
            vals[k] = xi4(sol.y[:, -1])
        fd = (-vals[2] + 8 * vals[1] - 8 * vals[-1] + vals[-2]) / (12 * step)
        assert fd == pytest.approx(rhs4(x0, uc), rel=1e-6, abs=1e-7)


def test_ball_and_beam_E_vanishes_on_singular_set():
    f, g, h = ball_and_beam()
    E = approximate_io_linearization(f, g, h, X4).E[0, 0]
    # Predicted singular set: 2 x2 x4 = G cos x3, i.e. x2 = G cos x3 / (2 x4).
    assert sp.solve(E, x2) == [G * sp.cos(x3) / (2 * x4)]
    fn = sp.lambdify((X4, B, G), E, "numpy")
    rng = np.random.default_rng(SEED + 2)
    for _ in range(20):
        r, th, dth = rng.uniform(-1, 1), rng.uniform(-1.2, 1.2), rng.uniform(0.2, 2.0)
        on = (r, G_VAL * np.cos(th) / (2 * dth), th, dth)
        off = (r, on[1] + 0.1, th, dth)
        assert abs(fn(on, B_VAL, G_VAL)) < 1e-12
        # Off the set E changes by 2 B x4 * 0.1 exactly: E is affine in x2.
        assert fn(off, B_VAL, G_VAL) == pytest.approx(2 * B_VAL * dth * 0.1, rel=1e-9)


def test_neglected_term_is_third_order():
    # psi u = 2 B x1 x4 u: a quadratic coefficient times the input, so third
    # order in (x, u). Symbolic order from the module, then a numeric scaling
    # check: the term is homogeneous, so halving (x, u) divides it by 8.
    f, g, h = ball_and_beam()
    res = approximate_io_linearization(f, g, h, X4)
    term = neglected_input_terms(res, [u])[2]
    assert vanishing_order(term, (*X4, u)) == 3
    assert vanishing_order(res.neglected_input[0].coefficient[0], X4) == 2
    assert vanishing_order(res.E[0, 0], X4) == 0
    fn = sp.lambdify((X4, u, B), term, "numpy")
    rng = np.random.default_rng(SEED + 3)
    d = rng.normal(size=5)
    eps = 0.1
    ratio = fn(eps * d[:4], eps * d[4], B_VAL) / fn(eps * d[:4] / 2, eps * d[4] / 2, B_VAL)
    assert ratio == pytest.approx(8.0, rel=1e-12)


def _closed_loop_error(eps, T=3.0):
    """Closed loop of the true ball and beam under u = E^-1(-Gamma - K xi).

    Returns the RMS over [0, T] of y''''_exact - nu, of nu and of psi = 2 B x1 x4
    along the trajectory from x0 = eps (1, 0, 0, 0). RMS rather than max: the
    maxima sit at t = 0, where the state is the bare offset and every ratio is
    trivially exact; the RMS weighs the whole nonlinear transient.
    """
    f, g, h = ball_and_beam()
    res = approximate_io_linearization(f, g, h, X4)
    params = {B: sp.Rational(5, 7), G: sp.Rational(981, 100)}
    # (s + 2)^4 = s^4 + 8 s^3 + 24 s^2 + 32 s + 16
    K = sp.Matrix([[16, 32, 24, 8]])
    nu = (-K * res.xi)[0, 0]
    k_law = res.control_law([nu])[0, 0]
    fcl = (f + g * k_law).xreplace(params)
    # Exact y'''' along the closed loop: four Lie derivatives of h along the
    # closed-loop field itself, no use of Gamma/E bookkeeping.
    y = h[0, 0]
    for _ in range(4):
        y = (sp.Matrix([y]).jacobian(sp.Matrix(X4)) * fcl)[0, 0]
    err = sp.lambdify([X4], y - nu.xreplace(params), "numpy")
    nu_f = sp.lambdify([X4], nu.xreplace(params), "numpy")
    psi = sp.lambdify([X4], (2 * B * x1 * x4).xreplace(params), "numpy")
    fcl_f = sp.lambdify([X4], fcl, "numpy")
    sol = solve_ivp(
        lambda t, s: fcl_f(s).ravel(),
        (0.0, T),
        [eps, 0.0, 0.0, 0.0],
        method="DOP853",
        rtol=1e-11,
        atol=1e-14,
        dense_output=True,
    )
    assert sol.success
    ts = np.linspace(0.0, T, 601)
    xs = sol.sol(ts)
    e = np.array([err(xs[:, j]) for j in range(ts.size)])
    v = np.array([nu_f(xs[:, j]) for j in range(ts.size)])
    p = np.array([psi(xs[:, j]) for j in range(ts.size)])

    def rms(a):
        return np.sqrt(np.trapezoid(a**2, ts) / T)

    return rms(e), rms(v), rms(p)


def test_closed_loop_approximation_error_scaling():
    # The neglected coefficient psi = 2 B x1 x4 is quadratic in the state and
    # u is linear in it, so the error in y'''' (= d/dt (psi u)) is cubic in
    # the offset: absolute ratio 8 when the offset is halved, ratio 4 relative
    # to y'''' itself (the "quadratic" statement), and ratio 4 for psi alone.
    # The closed loop is odd in x (f and Gamma odd, E even), so the next
    # corrections are a factor eps^2 smaller; measured, they are below 0.1 %
    # at eps = 0.1. The 5 % bands leave room for integrator and platform
    # differences while still telling 8 from 4 from 2.
    e1, v1, p1 = _closed_loop_error(0.1)
    e2, v2, p2 = _closed_loop_error(0.05)
    assert 7.6 < e1 / e2 < 8.4
    assert 3.8 < (e1 / v1) / (e2 / v2) < 4.2
    assert 3.8 < p1 / p2 < 4.2
    # The error is small against the signal it perturbs: the approximation is useful.
    assert e1 / v1 < 0.01


# ----------------------------------------------------------------------------
# a system with a well-defined relative degree: nothing neglected, exact
# ----------------------------------------------------------------------------

y1, y2, y3 = Y3 = sp.symbols("y1 y2 y3", real=True)


def chain_system():
    """Strict-feedback chain with nonlinear drift and input gain 1 + y1^2 > 0."""
    f = sp.Matrix([y2 + y1**2, y3 + sp.sin(y1), -y1 * y3 + y2**3])
    g = sp.Matrix([0, 0, 1 + y1**2])
    return f, g, sp.Matrix([y1])


def test_chain_has_well_defined_relative_degree_and_no_neglected_terms():
    f, g, h = chain_system()
    rng = np.random.default_rng(SEED + 4)
    for pt in [(0, 0, 0)] + [tuple(sp.Rational(int(v), 7) for v in rng.integers(-7, 8, 3)) for _ in range(3)]:
        rd = relative_degree(f, g, h, Y3, point=pt)
        assert rd.degrees == (3,) and rd.well_defined is True
    res = approximate_io_linearization(f, g, h, Y3)
    assert res.neglected == ()
    assert res.degrees == (3,)
    assert sp.expand(res.E[0, 0] - (1 + y1**2)) == 0
    # Independent route: y''' from time differentiation is exactly Gamma + E u.
    y3rd = time_derivatives(h, f, g, Y3, 3)[2]
    assert sp.expand(y3rd - res.gamma[0] - res.E[0, 0] * u) == 0


def test_chain_closed_loop_is_exactly_linear():
    # With nothing neglected, u = E^-1(-Gamma + nu) makes y''' = nu exactly:
    # the simulated output matches the linear chain to integration accuracy.
    f, g, h = chain_system()
    res = approximate_io_linearization(f, g, h, Y3)
    K = sp.Matrix([[6, 11, 6]])  # (s+1)(s+2)(s+3)
    nu = (-K * res.xi)[0, 0]
    fcl = sp.lambdify([Y3], f + g * res.control_law([nu])[0, 0], "numpy")
    xi_f = sp.lambdify([Y3], res.xi, "numpy")
    x0 = np.array([0.3, -0.2, 0.1])
    ts = np.linspace(0.0, 2.0, 21)
    sol = solve_ivp(lambda t, s: fcl(s).ravel(), (0, 2.0), x0, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=ts)
    A, Bm, C = res.brunovsky()
    Acl = np.array((A - Bm * K).tolist(), dtype=float)
    w, V = np.linalg.eig(Acl)
    z0 = xi_f(x0).ravel()
    lin = np.array([(V @ np.diag(np.exp(w * t)) @ np.linalg.solve(V, z0)).real[0] for t in ts])
    np.testing.assert_allclose(sol.y[0], lin, atol=1e-9)


# ----------------------------------------------------------------------------
# several outputs: the ball and plate and its first approximation
# ----------------------------------------------------------------------------


def test_ball_and_plate_relative_degree_not_defined_at_origin():
    f, g, h = ball_and_plate()
    rd = relative_degree(f, g, h, X8, point=[0] * 8)
    assert rd.degrees == (3, 3) and rd.well_defined is False


def test_ball_and_plate_first_approximation_records_coupling_terms():
    f, g, h = ball_and_plate()
    a1, a2, a3, a4, a5, a6, a7, a8 = X8
    res = approximate_io_linearization(f, g, h, X8, neglect=[a7 * a8 * a2, a7 * a8 * a1])
    removed = {(d.row, d.term) for d in res.neglected_drift}
    assert removed == {(4, B * a2 * a7 * a8), (5, B * a1 * a7 * a8)}
    assert len(res.neglected_drift) == 2
    # Remaining drift: two decoupled balls and beams.
    assert sp.expand(res.f_approx[4] - B * (a1 * a7**2 - G * sp.sin(a3))) == 0
    assert sp.expand(res.f_approx[5] - B * (a2 * a8**2 - G * sp.sin(a4))) == 0

    assert res.degrees == (4, 4)
    # Each chain is the single ball and beam in renamed coordinates.
    fb, gb, hb = ball_and_beam()
    ref = approximate_io_linearization(fb, gb, hb, X4)
    for i, ren in enumerate([{x1: a1, x2: a5, x3: a3, x4: a7}, {x1: a2, x2: a6, x3: a4, x4: a8}]):
        assert (res.xi_blocks[i] - ref.xi.xreplace(ren)).applyfunc(sp.expand) == sp.zeros(4, 1)
        assert sp.expand(res.gamma[i] - ref.gamma[0].xreplace(ren)) == 0
        assert sp.expand(res.E[i, i] - ref.E[0, 0].xreplace(ren)) == 0
        assert res.E[i, 1 - i] == 0
    # The second approximation drops 2 B x1 x7 u1 and 2 B x2 x8 u2 in y'''.
    got = [(t.output, t.derivative, list(t.coefficient)) for t in res.neglected_input]
    assert got == [(0, 3, [2 * B * a1 * a7, 0]), (1, 3, [0, 2 * B * a2 * a8])]
    assert res.E_at_point == sp.diag(-B * G, -B * G)


def test_ball_and_plate_neglected_terms_reconstruct_true_dynamics():
    # Along the true (coupled) system, d/dt xi = A xi + B (Gamma + E u)
    # + dropped input terms + the cost of the first approximation, identically.
    f, g, h = ball_and_plate()
    a1, a2 = X8[0], X8[1]
    res = approximate_io_linearization(f, g, h, X8, neglect=[X8[6] * X8[7] * a2, X8[6] * X8[7] * a1])
    us = sp.symbols("u1 u2")
    umat = sp.Matrix(us)
    A, Bm, _ = res.brunovsky()
    xi_dot_true = res.xi.jacobian(sp.Matrix(X8)) * (f + g * umat)
    model = A * res.xi + Bm * (res.gamma + res.E * umat) + neglected_input_terms(res, us) + neglected_drift_terms(res)
    assert (xi_dot_true - model).applyfunc(sp.expand) == sp.zeros(8, 1)
    # The first approximation's cost vanishes at the origin to order >= 2.
    for e in neglected_drift_terms(res):
        assert e == 0 or vanishing_order(e, X8) >= 2


def test_predicate_neglect_equals_pattern_neglect():
    f, g, h = ball_and_plate()
    a7, a8 = X8[6], X8[7]
    by_pattern = approximate_io_linearization(f, g, h, X8, neglect=[a7 * a8 * X8[1], a7 * a8 * X8[0]])
    by_pred = approximate_io_linearization(f, g, h, X8, neglect=lambda term, row: term.has(a7) and term.has(a8))
    assert by_pattern.xi == by_pred.xi and by_pattern.E == by_pred.E and by_pattern.gamma == by_pred.gamma
    assert [(d.row, d.term) for d in by_pattern.neglected_drift] == [(d.row, d.term) for d in by_pred.neglected_drift]


def test_ball_and_plate_without_first_approximation_is_coupled_but_agrees_at_origin():
    f, g, h = ball_and_plate()
    res = approximate_io_linearization(f, g, h, X8)
    assert res.degrees == (4, 4) and res.neglected_drift == ()
    assert res.E[0, 1] != 0  # the coupling reaches the input matrix
    assert res.E_at_point == sp.diag(-B * G, -B * G)


def test_misspelt_pattern_is_an_error():
    f, g, h = ball_and_plate()
    with pytest.raises(ValueError, match="matched no term"):
        neglect_drift_terms(f, X8, [X8[6] ** 3])


# ----------------------------------------------------------------------------
# the order argument and determinism
# ----------------------------------------------------------------------------


def test_requested_order():
    f, g, h = ball_and_beam()
    assert approximate_io_linearization(f, g, h, X4, order=4).E == approximate_io_linearization(f, g, h, X4).E
    # Stopping at 3 keeps the true coefficient 2 B x1 x4, singular at the origin.
    r3 = approximate_io_linearization(f, g, h, X4, order=3)
    assert r3.neglected_input == () and any("singular" in n for n in r3.notes)
    with pytest.raises(ValueError, match="identically zero"):
        approximate_io_linearization(f, g, h, X4, order=2)
    # Going past 4 would drop -B G cos x3, which is nonzero at the origin.
    with pytest.raises(ValueError, match="does not vanish"):
        approximate_io_linearization(f, g, h, X4, order=5, max_order=5)


def test_deterministic_output():
    f, g, h = ball_and_plate()
    a7, a8 = X8[6], X8[7]
    r1 = approximate_io_linearization(f, g, h, X8, neglect=[a7 * a8 * X8[1], a7 * a8 * X8[0]])
    r2 = approximate_io_linearization(f, g, h, X8, neglect=[a7 * a8 * X8[0], a7 * a8 * X8[1]])
    assert sp.srepr(r1.xi) == sp.srepr(r2.xi)
    assert sp.srepr(r1.gamma) == sp.srepr(r2.gamma) and sp.srepr(r1.E) == sp.srepr(r2.E)
    assert [d.describe() for d in r1.neglected] == [d.describe() for d in r2.neglected]
