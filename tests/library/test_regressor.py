"""Tests of dynagen.symbolic.regressor on the planar two-link arm (textbook regressor and base parameters)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from dynagen.symbolic.lagrange import lagrangian_model
from dynagen.symbolic.regressor import (
    base_parameters,
    extract_regressor,
    regressor_offset,
    slotine_li_regressor,
)

q1, q2, dq1, dq2, ddq1, ddq2 = sp.symbols("q1 q2 dq1 dq2 ddq1 ddq2")
dqr1, dqr2, ddqr1, ddqr2 = sp.symbols("dqr1 dqr2 ddqr1 ddqr2")
l1, g = sp.symbols("l1 g", positive=True)
# Barycentric parameters of each link about its joint: inertia J_i about the
# joint axis, first moment h_i = m_i lc_i, mass m_i. The energies are linear
# in them, so the equations of motion are too.
J1, h1, m1, J2, h2, m2 = sp.symbols("J1 h1 m1 J2 h2 m2")
PI = [J1, h1, m1, J2, h2, m2]
Q, DQ, DDQ = (q1, q2), (dq1, dq2), (ddq1, ddq2)


def _planar_body(pO, vO, phi, omega, J, h, m):
    """Kinetic and potential energy of a planar body from its joint point O.

    With the centre of mass at distance lc along the body axis e = (cos phi, sin phi):
    v_c = v_O + omega lc e_perp, so T = m |v_O|^2 / 2 + h omega (e_perp . v_O) + J omega^2 / 2
    with J = I_c + m lc^2 (Steiner), and V = g (m y_O + h sin phi).
    """
    e_perp = sp.Matrix([-sp.sin(phi), sp.cos(phi)])
    T = m * (vO.T * vO)[0, 0] / 2 + h * omega * (e_perp.T * vO)[0, 0] + J * omega**2 / 2
    V = g * (m * pO[1] + h * sp.sin(phi))
    return T, V


def _two_link_barycentric():
    zero = sp.zeros(2, 1)
    T1, V1 = _planar_body(zero, zero, q1, dq1, J1, h1, m1)
    pO2 = sp.Matrix([l1 * sp.cos(q1), l1 * sp.sin(q1)])
    vO2 = pO2.jacobian(sp.Matrix(Q)) * sp.Matrix(DQ)
    T2, V2 = _planar_body(pO2, vO2, q1 + q2, dq1 + dq2, J2, h2, m2)
    return lagrangian_model(T1 + T2, V1 + V2, Q, DQ, DDQ)


def _textbook_regressor(dq, ddq):
    """Regressor of ``M ddq + C dq + G`` for the planar 2R arm, written out by hand.

    Columns in the order (J1, h1, m1, J2, h2, m2); m1 has a zero column
    because link 1 only rotates about a fixed axis.
    """
    c2, s2 = sp.cos(q2), sp.sin(q2)
    c1, c12 = sp.cos(q1), sp.cos(q1 + q2)
    a1, a2 = ddq
    w1, w2 = dq
    return sp.Matrix([
        [a1, g * c1, 0, a1 + a2, l1 * (c2 * (2 * a1 + a2) - s2 * (w2**2 + 2 * w1 * w2)) + g * c12, l1**2 * a1 + g * l1 * c1],
        [0, 0, 0, a1 + a2, l1 * (c2 * a1 + s2 * w1**2) + g * c12, 0],
    ])


def _is_trig_identity(expr, angles=(q1, q2)) -> bool:
    """Exact test of ``expr == 0`` for polynomials in sin and cos of ``angles``.

    After expanding the sums of angles, sin and cos of each angle become
    symbols S, C; the expression vanishes iff its numerator reduces to zero
    modulo S**2 + C**2 - 1 (these relations form a Groebner basis in lex order).
    """
    S = sp.symbols(f"S0:{len(angles)}")
    C = sp.symbols(f"C0:{len(angles)}")
    rep = {}
    for a, s_, c_ in zip(angles, S, C):
        rep[sp.sin(a)] = s_
        rep[sp.cos(a)] = c_
    e = sp.expand(sp.expand_trig(expr)).xreplace(rep)
    num = sp.numer(sp.together(e))
    if num == 0:
        return True
    rels = [s_**2 + c_**2 - 1 for s_, c_ in zip(S, C)]
    _, rem = sp.reduced(sp.expand(num), rels, *S, *C, order="lex")
    return rem == 0


@pytest.fixture(scope="module")
def arm():
    return _two_link_barycentric()


def test_two_link_regressor_matches_textbook(arm):
    Y = extract_regressor(arm.lhs(), PI)
    assert Y.shape == (2, 6)
    assert not (Y.free_symbols & set(PI))
    assert all(_is_trig_identity(e) for e in Y - _textbook_regressor(DQ, DDQ))
    # The identity the regressor exists for, checked independently of the function's own check.
    assert (Y * sp.Matrix(PI) - arm.lhs()).applyfunc(sp.expand) == sp.zeros(2, 1)


def test_textbook_regressor_reproduces_physical_model():
    # Independent route: the arm in physical parameters (m_i, lc_i, I_i about the
    # centre of mass), built from centre-of-mass velocities, against the textbook
    # regressor evaluated at the barycentric parameters J = I + m lc^2, h = m lc.
    mm1, mm2, lc1, lc2, I1, I2 = sp.symbols("mm1 mm2 lc1 lc2 I1 I2", positive=True)
    qv, dqv = sp.Matrix(Q), sp.Matrix(DQ)
    pc1 = sp.Matrix([lc1 * sp.cos(q1), lc1 * sp.sin(q1)])
    pc2 = sp.Matrix([l1 * sp.cos(q1) + lc2 * sp.cos(q1 + q2), l1 * sp.sin(q1) + lc2 * sp.sin(q1 + q2)])
    vc1, vc2 = pc1.jacobian(qv) * dqv, pc2.jacobian(qv) * dqv
    T = (mm1 * (vc1.T * vc1)[0, 0] + mm2 * (vc2.T * vc2)[0, 0] + I1 * dq1**2 + I2 * (dq1 + dq2) ** 2) / 2
    V = g * (mm1 * pc1[1] + mm2 * pc2[1])
    phys = lagrangian_model(T, V, Q, DQ, DDQ)
    pi_phys = sp.Matrix([I1 + mm1 * lc1**2, mm1 * lc1, mm1, I2 + mm2 * lc2**2, mm2 * lc2, mm2])
    diff = _textbook_regressor(DQ, DDQ) * pi_phys - phys.lhs()
    assert all(_is_trig_identity(e) for e in diff)


@pytest.mark.parametrize(
    "tau, offending",
    [
        ([m2**2 * ddq1 + J1 * ddq2], "m2**2"),
        ([J1 * ddq1, J2 * m2 * sp.cos(q2)], "J2*m2"),
        ([sp.sin(m1) * q1 + J1 * ddq1], "sin(m1)"),
        ([h1 * ddq1 + q1 / m1], "1/m1"),
    ],
)
def test_nonlinear_in_parameters_raises_naming_term(tau, offending):
    with pytest.raises(ValueError, match="not linear") as err:
        extract_regressor(tau, PI)
    assert offending in str(err.value)


def test_offset_raises_unless_allowed():
    tau = [J1 * ddq1 + sp.cos(q1) * dq1**2]
    with pytest.raises(ValueError, match=r"parameter-free remainder.*cos\(q1\)"):
        extract_regressor(tau, PI)
    Y = extract_regressor(tau, PI, allow_offset=True)
    assert Y == sp.Matrix([[ddq1, 0, 0, 0, 0, 0]])
    assert regressor_offset(tau, PI) == sp.Matrix([sp.cos(q1) * dq1**2])


def test_parameters_cancelling_after_expansion_leave_y_parameter_free():
    # q1 ((m1 + 1)^2 - m1^2 - 1) = 2 m1 q1 is linear only after expansion, and its
    # derivative 2 q1 (m1 + 1) - 2 m1 q1 - 2 q1 still shows m1; Y must come out free of it.
    tau = [q1 * (m1 + 1) ** 2 - q1 * m1**2 - q1]
    assert m1 in sp.diff(tau[0], m1).free_symbols
    Y = extract_regressor(tau, [m1])
    assert Y == sp.Matrix([[2 * q1]])


def test_slotine_li_regressor(arm):
    dqr, ddqr = (dqr1, dqr2), (ddqr1, ddqr2)
    Ysl = slotine_li_regressor(arm.M, arm.C, arm.G, PI, Q, DQ, dqr, ddqr)
    assert not (Ysl.free_symbols & set(PI))
    assert Ysl.free_symbols & {dqr1, dqr2, ddqr1, ddqr2}
    target = arm.M * sp.Matrix(ddqr) + arm.C * sp.Matrix(dqr) + arm.G
    assert (Ysl * sp.Matrix(PI) - target).applyfunc(sp.expand) == sp.zeros(2, 1)
    # With dq_r = dq and ddq_r = ddq it is the ordinary regressor.
    Y = extract_regressor(arm.lhs(), PI)
    back = Ysl.xreplace({dqr1: dq1, dqr2: dq2, ddqr1: ddq1, ddqr2: ddq2})
    assert (back - Y).applyfunc(sp.expand) == sp.zeros(2, 6)
    assert slotine_li_regressor(arm.M, arm.C, arm.G, PI, Q, DQ, DQ, DDQ) == Y


def test_slotine_li_rejects_reference_symbols_inside_model(arm):
    with pytest.raises(ValueError, match="reference symbols"):
        slotine_li_regressor(arm.M, arm.C, arm.G + sp.Matrix([dqr1, 0]), PI, Q, DQ, (dqr1, dqr2), (ddqr1, ddqr2))


# ---------------------------------------------------------------------------
# Base parameters.

MOTION = Q + DQ + DDQ


def test_base_parameters_two_link_regrouping(arm):
    # Expected answer from the regrouping rule for revolute joints (Gautier & Khalil 1990;
    # Khalil & Dombre, Modeling, Identification and Control of Robots, 2002, base inertial
    # parameters; OpenSYMORO's group_param_rot): the mass of link 2 sits on the axis of
    # joint 2 at distance l1 from joint 1, so it is regrouped into link 1 as
    # ZZR1 = ZZ1 + l1**2 M2 and MXR1 = MX1 + l1 M2. Link 1 only rotates about a fixed
    # axis, so M1 does not enter at all.
    b = base_parameters(extract_regressor(arm.lhs(), PI), PI, MOTION)
    assert b.independent == (0, 1, 3, 4)
    assert b.independent_params == (J1, h1, J2, h2)
    assert b.dependent_params == (m2,)
    assert b.zero_params == (m1,)
    expected = sp.Matrix([J1 + l1**2 * m2, h1 + l1 * m2, J2, h2])
    assert (b.base - expected).applyfunc(sp.expand) == sp.zeros(4, 1)
    assert b.K == sp.Matrix([l1**2, l1, 0, 0])
    assert b.rank == 4


def _spong_theta():
    """Dynamic parameters of the 2R arm as in Spong, Hutchinson & Vidyasagar, *Robot Modeling
    and Control* (2006), two-link planar example, in the barycentric parameters:
    m1 lc1**2 + I1 = J1, m2 lc2**2 + I2 = J2, m_i lc_i = h_i."""
    return sp.Matrix([J1 + l1**2 * m2 + J2, l1 * h2, J2, h1 + l1 * m2, h2])


def _spong_regressor():
    """The textbook's regressor of ``M ddq + C dq + G`` for the five Theta above, written out."""
    c2, s2, c1, c12 = sp.cos(q2), sp.sin(q2), sp.cos(q1), sp.cos(q1 + q2)
    return sp.Matrix([
        [ddq1, c2 * (2 * ddq1 + ddq2) - s2 * (dq2**2 + 2 * dq1 * dq2), ddq2, g * c1, g * c12],
        [0, c2 * ddq1 + s2 * dq1**2, ddq1 + ddq2, 0, g * c12],
    ])


def test_base_parameters_span_the_textbook_dynamic_parameters(arm):
    # The textbook's five Theta reproduce tau, and they are combinations of the four base
    # parameters and conversely: Theta_2 = l1 Theta_5 because l1 is a known constant, so
    # five Theta carry only four identifiable numbers.
    theta = _spong_theta()
    assert all(_is_trig_identity(e) for e in _spong_regressor() * theta - arm.lhs())
    b = base_parameters(extract_regressor(arm.lhs(), PI), PI, MOTION)
    A_theta, A_base = theta.jacobian(PI), b.base.jacobian(PI)
    assert A_base.rank() == 4
    assert A_theta.rank() == 4
    assert A_theta.col_join(A_base).rank() == 4


def test_base_parameters_all_independent_textbook_regressor():
    # With Theta themselves as the parameters the textbook regressor has full column rank:
    # nothing is merged, nothing is zero, and the base parameters are Theta.
    theta = sp.symbols("Theta1:6")
    b = base_parameters(_spong_regressor(), theta, MOTION)
    assert b.independent == (0, 1, 2, 3, 4)
    assert b.dependent == () and b.zero == ()
    assert b.K.shape == (5, 0)
    assert b.base == sp.Matrix(theta)
    assert b.Y_base == _spong_regressor()
    assert "nothing merged" in b.summary() and "merged columns" not in b.summary()


def _planar_body_offset(pO, vO, phi, omega, J, hx, hy, m):
    """Planar body whose centre of mass is at (cx, cy) in its own frame (hx = m cx, hy = m cy).

    v_c = v_O + omega (cx e_perp - cy e), so T = m |v_O|^2 / 2 + omega v_O . (hx e_perp - hy e) + J omega^2 / 2
    and V = g (m y_O + hx sin phi + hy cos phi).
    """
    e = sp.Matrix([sp.cos(phi), sp.sin(phi)])
    e_perp = sp.Matrix([-sp.sin(phi), sp.cos(phi)])
    T = m * (vO.T * vO)[0, 0] / 2 + omega * (vO.T * (hx * e_perp - hy * e))[0, 0] + J * omega**2 / 2
    V = g * (m * pO[1] + hx * sp.sin(phi) + hy * sp.cos(phi))
    return T, V


HX1, HY1, HX2, HY2 = sp.symbols("hx1 hy1 hx2 hy2")
PI_OFFSET = [J1, HX1, HY1, m1, J2, HX2, HY2, m2]


def _two_link_offset():
    zero = sp.zeros(2, 1)
    T1, V1 = _planar_body_offset(zero, zero, q1, dq1, J1, HX1, HY1, m1)
    pO2 = sp.Matrix([l1 * sp.cos(q1), l1 * sp.sin(q1)])
    vO2 = pO2.jacobian(sp.Matrix(Q)) * sp.Matrix(DQ)
    T2, V2 = _planar_body_offset(pO2, vO2, q1 + q2, dq1 + dq2, J2, HX2, HY2, m2)
    return T1 + T2, V1 + V2


def test_planar_body_offset_matches_centre_of_mass_energy():
    # The barycentric energies above are the physical ones at J = Ic + m (cx^2 + cy^2), h = m c.
    m, cx, cy, Ic, phi, w, x, y, vx, vy = sp.symbols("m cx cy Ic phi w x y vx vy")
    pO, vO = sp.Matrix([x, y]), sp.Matrix([vx, vy])
    pc = pO + sp.Matrix([[sp.cos(phi), -sp.sin(phi)], [sp.sin(phi), sp.cos(phi)]]) * sp.Matrix([cx, cy])
    vc = vO + pc.diff(phi) * w
    T_phys = (m * (vc.T * vc)[0, 0] + Ic * w**2) / 2
    T, V = _planar_body_offset(pO, vO, phi, w, Ic + m * (cx**2 + cy**2), m * cx, m * cy, m)
    assert _is_trig_identity(T - T_phys, angles=(phi,))
    assert sp.expand(V - g * m * pc[1]) == 0


def test_base_parameters_two_link_offset_centres_of_mass():
    # Regrouping rule again, now with the first moments across the link (MY): only M2
    # regroups (ZZR1 = ZZ1 + l1**2 M2, MXR1 = MX1 + l1 M2); MY1, ZZ2, MX2, MY2 stay.
    T, V = _two_link_offset()
    Y = extract_regressor(lagrangian_model(T, V, Q, DQ, DDQ).lhs(), PI_OFFSET)
    b = base_parameters(Y, PI_OFFSET, MOTION)
    assert b.independent_params == (J1, HX1, HY1, J2, HX2, HY2)
    assert b.zero_params == (m1,)
    assert b.dependent_params == (m2,)
    expected = sp.Matrix([J1 + l1**2 * m2, HX1 + l1 * m2, HY1, J2, HX2, HY2])
    assert (b.base - expected).applyfunc(sp.expand) == sp.zeros(6, 1)
    assert all(_is_trig_identity(e) for e in Y * sp.Matrix(PI_OFFSET) - b.Y_base * b.base)


def test_base_parameters_identity_y_pi_equals_yb_pib(arm):
    Y = extract_regressor(arm.lhs(), PI)
    b = base_parameters(Y, PI, MOTION)
    # The derived column of m2 holds l1**2 (sin(q1)**2 + cos(q1)**2) ddq1, so the identity
    # is checked by expansion modulo sin**2 + cos**2 = 1 (the test's own Groebner check).
    assert b.Y_base == Y[:, [0, 1, 3, 4]]
    assert all(_is_trig_identity(e) for e in Y * sp.Matrix(PI) - b.Y_base * b.base)
    assert all(_is_trig_identity(e) for e in Y[:, list(b.dependent)] - b.Y_base * b.K)
    assert all(e == 0 for e in Y[:, list(b.zero)])


def test_base_parameters_summary_names_the_merge(arm):
    text = base_parameters(extract_regressor(arm.lhs(), PI), PI, MOTION).summary()
    assert "beta_1 = J1 + l1**2*m2    (merged m2 into the column of J1)" in text
    assert "beta_2 = h1 + l1*m2    (merged m2 into the column of h1)" in text
    assert "m2: Y[:, 5] = l1**2*Y[:, 0] + l1*Y[:, 1]" in text
    assert "m1 (Y[:, 2])" in text


def test_base_parameters_keeps_the_first_independent_columns(arm):
    # The documented rule: a column is kept iff it is independent of the columns before it.
    # With m2 first, h1 = (Y_m2 - l1**2 Y_J1) / l1 is merged instead, so by hand
    # beta = (m2 + h1/l1, J1 - l1 h1, J2, h2).
    order = [m2, J1, h1, m1, J2, h2]
    Y = extract_regressor(arm.lhs(), order)
    b = base_parameters(Y, order, MOTION)
    assert b.independent_params == (m2, J1, J2, h2)
    assert b.dependent_params == (h1,)
    expected = sp.Matrix([m2 + h1 / l1, J1 - l1 * h1, J2, h2])
    assert (b.base - expected).applyfunc(sp.cancel) == sp.zeros(4, 1)


def test_base_parameters_do_not_depend_on_the_seed(arm):
    Y = extract_regressor(arm.lhs(), PI)
    a, b = base_parameters(Y, PI, MOTION, seed=0), base_parameters(Y, PI, MOTION, seed=12345, points=9)
    assert (a.independent, a.dependent, a.zero) == (b.independent, b.dependent, b.zero)
    assert a.base == b.base and a.K == b.K


def test_base_parameters_zero_column_of_a_parameter_not_in_tau():
    # A pendulum with a parameter b that does not enter tau, and a column that is zero
    # only by the addition theorem (expansion alone does not see it).
    q, dq, ddq, l, m, I, b, c = sp.symbols("q dq ddq l m I b c")
    addition = sp.sin(q1 + q2) - sp.sin(q1) * sp.cos(q2) - sp.cos(q1) * sp.sin(q2)
    tau = [I * ddq + m * g * l * sp.cos(q) + c * dq * addition]
    Y = extract_regressor(tau, [I, b, m, c])
    assert Y[0, 1] == 0 and sp.expand(Y[0, 3]) != 0
    res = base_parameters(Y, [I, b, m, c], [q, dq, ddq, q1, q2])
    assert res.zero_params == (b, c)
    assert res.independent_params == (I, m)
    assert res.dependent == ()
    assert res.base == sp.Matrix([I, m])
    assert "do not enter tau (zero columns, unidentifiable): b (Y[:, 1]), c (Y[:, 3])" in res.summary()


def test_base_parameters_dependencies_through_trig_identities():
    # Each merge here needs sin^2 + cos^2 = 1 or a half-angle formula, not just expansion.
    q, ddq, s = sp.symbols("q ddq s")
    p = sp.symbols("p0:6")
    Y = sp.Matrix([[
        sp.sin(q)**2 * ddq, sp.cos(q)**2 * ddq, ddq, sp.sin(q / 2)**2 * ddq, sp.cos(q) * ddq, q * sp.sin(q) * ddq,
    ]])
    b = base_parameters(Y, p, [q, ddq])
    # By hand: 1 = sin^2 + cos^2 and cos q = 1 - 2 sin^2(q/2) = sin^2 + cos^2 - 2 sin^2(q/2);
    # q sin q is independent of the rest (q is not a trigonometric polynomial).
    assert b.independent == (0, 1, 3, 5)
    assert b.dependent == (2, 4)
    assert b.K == sp.Matrix([[1, 1], [1, 1], [0, -2], [0, 0]])
    assert b.base == sp.Matrix([p[0] + p[2] + p[4], p[1] + p[2] + p[4], p[3] - 2 * p[4], p[5]])


def test_base_parameters_constant_angle_offsets():
    # sin(q + pi/3) = sin q / 2 + sqrt(3)/2 cos q: algebraic numbers are exact; cos(q + a)
    # with a constant a gives coefficients in sin(a), cos(a).
    q, ddq, a, l = sp.symbols("q ddq a l")
    p = sp.symbols("p0:4")
    Y = sp.Matrix([[sp.cos(q), sp.sin(q), l * sp.sin(q + sp.pi / 3), sp.cos(q + a)]]) * ddq
    b = base_parameters(Y, p, [q, ddq])
    assert b.independent == (0, 1)
    expected_K = sp.Matrix([[sp.sqrt(3) * l / 2, sp.cos(a)], [l / 2, -sp.sin(a)]])
    assert (b.K - expected_K).applyfunc(sp.simplify) == sp.zeros(2, 2)
    assert set(b.opaque_constants) == {sp.sin(a), sp.cos(a)}


def test_base_parameters_too_few_points_raise():
    # One sample motion of a one-row regressor has rank 1, so the samples suggest
    # that q ddq and q**2 ddq are multiples of ddq; the proof refuses.
    q, ddq = sp.symbols("q ddq")
    p = sp.symbols("p0:3")
    Y = sp.Matrix([[ddq, q * ddq, q**2 * ddq]])
    with pytest.raises(ValueError, match=r"column 1 \(p1\).*not identically.*more points"):
        base_parameters(Y, p, [q, ddq], points=1)
    assert base_parameters(Y, p, [q, ddq]).rank == 3


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(params=[J1, 2 * h1, m1, J2, h2, m2]), "must be sympy Symbols"),
        (dict(motion_symbols=MOTION + (m2,)), r"must not be parameters: \[m2\]"),
        (dict(motion_symbols=MOTION + (2 * q1,)), "motion symbols must be sympy Symbols"),
        (dict(params=PI[:5]), r"Y has shape \(2, 6\), expected \(n >= 1, 5\)"),
        (dict(Y_extra=m2), r"Y contains the parameters \[m2\]"),
        (dict(Y_extra=sp.exp(q1)), r"enters Y through exp\(q1\)"),
        (dict(Y_extra=sp.sin(q1**2)), r"sin\(q1\*\*2\)"),
        (dict(Y_extra=sp.Float(9.81)), "floating-point"),
    ],
)
def test_base_parameters_bad_input(arm, kwargs, message):
    Y = extract_regressor(arm.lhs(), PI)
    if "Y_extra" in kwargs:
        Y = Y.copy()
        Y[0, 0] = Y[0, 0] * kwargs.pop("Y_extra")
    args = dict(Y=Y, params=PI, motion_symbols=MOTION)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        base_parameters(args["Y"], args["params"], args["motion_symbols"])


def test_base_parameters_least_squares_recovers_pib(arm):
    # Numerically: the stacked full regressor is rank deficient, the stacked Y_b has full
    # column rank, and least squares on it recovers pi_b from tau = Y pi exactly.
    Y = extract_regressor(arm.lhs(), PI)
    b = base_parameters(Y, PI, MOTION)
    args = (*MOTION, l1, g)
    Y_f = sp.lambdify(args, Y, modules="numpy")
    Yb_f = sp.lambdify(args, b.Y_base, modules="numpy")
    pib_f = sp.lambdify((*PI, l1, g), b.base, modules="numpy")
    rng = np.random.default_rng(0)
    pi_true = rng.uniform(0.2, 2.0, size=len(PI))
    consts = (0.7, 9.81)
    samples = rng.uniform(-2.0, 2.0, size=(40, len(MOTION)))
    Y_stack = np.vstack([np.asarray(Y_f(*x, *consts), dtype=float) for x in samples])
    Yb_stack = np.vstack([np.asarray(Yb_f(*x, *consts), dtype=float) for x in samples])
    tau = Y_stack @ pi_true
    assert np.linalg.matrix_rank(Y_stack) == 4 < len(PI)
    assert np.linalg.matrix_rank(Yb_stack) == b.rank == Yb_stack.shape[1]
    est, *_ = np.linalg.lstsq(Yb_stack, tau, rcond=None)
    np.testing.assert_allclose(est, np.asarray(pib_f(*pi_true, *consts), dtype=float).ravel(), rtol=0, atol=1e-10)
