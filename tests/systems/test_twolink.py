"""The shipped two-link planar arm (``derivations/examples/twolink.py``) against the textbook.

The reference is the planar elbow manipulator of Spong, Hutchinson & Vidyasagar, *Robot Modeling and
Control*, Sect. 7.4.2, typed here in its own parameters (masses m_i, centre-of-mass distances lc_i,
centroidal inertias I_i, the length l1): the test draws those, converts them to the example's
barycentric set (h_i = m_i lc_i, J_i = I_i + m_i lc_i^2) and compares the generated code with

* M, C (Christoffel form with h = -m2 l1 lc2 sin q2), G, the energy and the end-effector position;
* M symmetric positive definite, M' - 2C skew-symmetric (M' exactly, from the closed form);
* tau = Y pi, the base regressor's rank, least-squares identification of the base parameters and the
  textbook combinations they must equal;
* energy conservation of a free motion (CasADi and scipy), within a bound computed from the
  integrator's own error control;
* computed torque through ``dynagen.laws.ComputedTorque`` and ``dynagen.simulate.track``: with the
  exact model the error follows e'' + K_D e' + K_P e = 0 in closed form; with inertial parameters 20 %
  too large it follows the forced error equation derived below and does not vanish.

Generated code enters only as the thing under test; every expected value is computed here.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from scipy.linalg import expm

from dynagen.laws import ComputedTorque
from dynagen.model import Model
from dynagen.simulate import simulate, track
from dynagen.trajectories import sinusoids

INERTIAL = ("m1", "h1", "J1", "m2", "h2", "J2")  # the regressor's pi, in the order the script gives it
N = 200  # random points per check


@pytest.fixture(scope="module")
def model():
    return Model("twolink")


@pytest.fixture
def arms(rng, model):
    """N random arms in the textbook's parameters and the same arms as the example's parameter vectors."""
    m1, m2 = rng.uniform(0.5, 5.0, (2, N))
    l1, l2 = rng.uniform(0.2, 1.5, (2, N))
    lc1, lc2 = rng.uniform(0.1, 0.9, (2, N)) * (l1, l2)
    I1, I2 = rng.uniform(0.01, 0.5, (2, N))
    g = np.full(N, 9.81)
    tb = dict(m1=m1, m2=m2, l1=l1, l2=l2, lc1=lc1, lc2=lc2, I1=I1, I2=I2, g=g)
    bary = dict(m1=m1, h1=m1 * lc1, J1=I1 + m1 * lc1**2, m2=m2, h2=m2 * lc2, J2=I2 + m2 * lc2**2, l1=l1, l2=l2,
                g=g)
    params = np.stack([bary[n] for n in model.param_names], axis=-1)
    return tb, params


@pytest.fixture
def motion(rng):
    q = rng.uniform(-np.pi, np.pi, (N, 2))
    dq = rng.uniform(-3.0, 3.0, (N, 2))
    ddq = rng.uniform(-10.0, 10.0, (N, 2))
    return q, dq, ddq


# ------------------------------------------------------------------ the textbook, written out
def textbook_M(tb, q):
    m2, l1, lc1, lc2 = tb["m2"], tb["l1"], tb["lc1"], tb["lc2"]
    c2 = np.cos(q[..., 1])
    d11 = tb["m1"] * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + tb["I1"] + tb["I2"]
    d12 = m2 * (lc2**2 + l1 * lc2 * c2) + tb["I2"]
    d22 = m2 * lc2**2 + tb["I2"] + 0 * c2
    return np.stack([np.stack([d11, d12], -1), np.stack([d12, d22], -1)], -2)


def textbook_Mdot(tb, q, dq):
    """dM/dt = dM/dq2 q2' exactly (M depends on q2 only)."""
    s = -tb["m2"] * tb["l1"] * tb["lc2"] * np.sin(q[..., 1]) * dq[..., 1]
    return np.stack([np.stack([2 * s, s], -1), np.stack([s, 0 * s], -1)], -2)


def textbook_C(tb, q, dq):
    h = -tb["m2"] * tb["l1"] * tb["lc2"] * np.sin(q[..., 1])
    d1, d2 = dq[..., 0], dq[..., 1]
    return np.stack([np.stack([h * d2, h * d2 + h * d1], -1), np.stack([-h * d1, 0 * h], -1)], -2)


def textbook_G(tb, q):
    c1, c12 = np.cos(q[..., 0]), np.cos(q[..., 0] + q[..., 1])
    phi2 = tb["m2"] * tb["lc2"] * tb["g"] * c12
    return np.stack([(tb["m1"] * tb["lc1"] + tb["m2"] * tb["l1"]) * tb["g"] * c1 + phi2, phi2], -1)


def textbook_V(tb, q):
    s1, s12 = np.sin(q[..., 0]), np.sin(q[..., 0] + q[..., 1])
    return tb["g"] * ((tb["m1"] * tb["lc1"] + tb["m2"] * tb["l1"]) * s1 + tb["m2"] * tb["lc2"] * s12)


def textbook_energy(tb, q, dq):
    return 0.5 * np.einsum("...i,...ij,...j->...", dq, textbook_M(tb, q), dq) + textbook_V(tb, q)


def textbook_tau(tb, q, dq, ddq):
    mv = lambda A, v: np.einsum("...ij,...j->...i", A, v)  # noqa: E731
    return mv(textbook_M(tb, q), ddq) + mv(textbook_C(tb, q, dq), dq) + textbook_G(tb, q)


def textbook_base(tb):
    """The identifiable combinations: h1 + l1 m2, J1 + l1^2 m2, h2, J2 in the textbook's parameters."""
    m1, m2, l1, lc1, lc2 = tb["m1"], tb["m2"], tb["l1"], tb["lc1"], tb["lc2"]
    return np.stack([m1 * lc1 + m2 * l1, tb["I1"] + m1 * lc1**2 + m2 * l1**2, m2 * lc2, tb["I2"] + m2 * lc2**2], -1)


def assert_rel(actual, expected, rtol, axes=(-2, -1)):
    """|actual - expected| <= rtol max|expected|, per sample (the max over the given trailing axes)."""
    err = np.abs(actual - expected).max(axis=axes)
    scale = np.abs(expected).max(axis=axes)
    assert np.all(err <= rtol * scale), f"worst relative error {np.max(err / scale):.3g} > {rtol:g}"


def at(tb, k):
    return {n: v[k] for n, v in tb.items()}


def textbook_params(model) -> dict:
    """The model's parameters in the textbook's: lc_i = h_i / m_i, I_i = J_i - m_i lc_i^2."""
    tb = {n: model.param(n) for n in ("m1", "m2", "l1", "l2", "g")}
    for i in "12":
        tb[f"lc{i}"] = model.param(f"h{i}") / tb[f"m{i}"]
        tb[f"I{i}"] = model.param(f"J{i}") - tb[f"m{i}"] * tb[f"lc{i}"] ** 2
    return tb


def local_error_sum(res, rtol, atol, steps) -> float:
    """Bound on the sum of the 2-norms of ``steps`` local errors under the integrator's error control.

    An accepted step keeps its local error e within the weighted RMS norm, ||e / (rtol |x| + atol)|| <= 1
    (CVODES and scipy alike), so |e|_2 <= sqrt(n) max_i (rtol |x_i| + atol).
    """
    return steps * np.sqrt(res.x.shape[1]) * (rtol * np.abs(res.x) + atol).max()


def steps_taken(res) -> int:
    """Accepted steps: CVODES reports them; a scipy step costs at least one evaluation, so nfev bounds them."""
    return res.info["nsteps"] if res.backend == "casadi" else res.info["nfev"]


# ------------------------------------------------------------------ 1. M, C, G against the closed form
def test_mass_coriolis_gravity_match_the_textbook(model, arms, motion):
    tb, p = arms
    q, dq, _ = motion
    x = np.concatenate([q, dq], -1)
    np_ = model.numpy
    assert_rel(np_.mass_matrix(q, p), textbook_M(tb, q), 1e-12)
    assert_rel(np_.coriolis_matrix(q, dq, p), textbook_C(tb, q, dq), 1e-12)
    assert_rel(np_.gravity_vector(q, p), textbook_G(tb, q), 1e-12, axes=-1)
    assert np.array_equal(np_.input_matrix(q, p), np.broadcast_to(np.eye(2), (N, 2, 2)))
    assert_rel(np_.energy(x, p)[:, None], textbook_energy(tb, q, dq)[:, None], 1e-12, axes=-1)
    s1, s12, c1, c12 = np.sin(q[:, 0]), np.sin(q.sum(1)), np.cos(q[:, 0]), np.cos(q.sum(1))
    tip = np.stack([tb["l1"] * c1 + tb["l2"] * c12, tb["l1"] * s1 + tb["l2"] * s12], -1)
    assert_rel(np_.output(x, p), tip, 1e-12, axes=-1)


def test_mass_matrix_is_spd_and_mdot_minus_2c_is_skew(model, arms, motion):
    tb, p = arms
    q, dq, _ = motion
    M = model.numpy.mass_matrix(q, p)
    assert np.array_equal(M, np.swapaxes(M, -1, -2))
    assert np.all(np.linalg.eigvalsh(M) > 0)
    S = textbook_Mdot(tb, q, dq) - 2 * model.numpy.coriolis_matrix(q, dq, p)
    scale = np.abs(textbook_Mdot(tb, q, dq)).max((-2, -1)) + np.abs(textbook_C(tb, q, dq)).max((-2, -1))
    assert np.all(np.abs(S + np.swapaxes(S, -1, -2)).max((-2, -1)) <= 1e-12 * scale)


def test_forward_dynamics_and_affine_form_invert_the_textbook(model, arms, motion):
    tb, p = arms
    q, dq, ddq = motion
    x = np.concatenate([q, dq], -1)
    tau = textbook_tau(tb, q, dq, ddq)
    xdot = np.concatenate([dq, ddq], -1)
    # A solve with M loses up to cond(M) in accuracy (about 1e2 at these points): 1e-10, not 1e-12.
    assert np.linalg.cond(textbook_M(tb, q)).max() < 1e3
    assert_rel(model.numpy.forward_dynamics(x, tau, p), xdot, 1e-10, axes=-1)
    affine = model.numpy.drift(x, p) + np.einsum("nij,nj->ni", model.numpy.input_field(x, p), tau)
    assert_rel(affine, xdot, 1e-10, axes=-1)
    assert_rel(model.numpy.inverse_dynamics(q, dq, ddq, p), tau, 1e-12, axes=-1)


def test_casadi_agrees_with_numpy(model, arms, motion):
    _, p = arms
    q, dq, ddq = motion
    x = np.concatenate([q, dq], -1)
    tau = 10 * ddq[:, ::-1]
    # Reference rates for the reference regressor (Slotine-Li): other values than the state's own speeds.
    args = {"q": q, "dq": dq, "ddq": ddq, "x": x, "tau": tau, "params": p, "dqr": 0.5 * dq[:, ::-1] - 0.1,
            "ddqr": -ddq}
    for name, names in model.functions.items():
        ref = np.asarray(getattr(model.numpy, name)(*(args[a] for a in names)))
        for k in range(0, N, 37):
            got = np.asarray(getattr(model.casadi, name)(*(args[a][k] for a in names))).reshape(ref[k].shape)
            np.testing.assert_allclose(got, ref[k], rtol=1e-12, atol=1e-12 * np.abs(ref[k]).max(), err_msg=name)


# ------------------------------------------------------------------ 2. regressor and base parameters
def test_regressor_reproduces_the_inverse_dynamics(model, arms, motion):
    tb, p = arms
    q, dq, ddq = motion
    pi = model.numpy.dynamic_parameters(p)
    assert np.array_equal(pi, p[:, [model.index(n) for n in INERTIAL]])
    Y = model.numpy.regressor(q, dq, ddq, p)
    Ypi = np.einsum("nij,nj->ni", Y, pi)
    assert_rel(Ypi, model.numpy.inverse_dynamics(q, dq, ddq, p), 1e-12, axes=-1)
    assert_rel(Ypi, textbook_tau(tb, q, dq, ddq), 1e-12, axes=-1)
    Yb = model.numpy.base_regressor(q, dq, ddq, p)
    assert_rel(np.einsum("nij,nj->ni", Yb, model.numpy.base_parameters(p)), Ypi, 1e-12, axes=-1)


def test_base_parameters_are_identifiable_and_the_textbook_combinations(model, arms, rng):
    tb, p = arms
    arm, pk = at(tb, 0), p[0]
    q, dq, ddq = (rng.uniform(-a, a, (40, 2)) for a in (np.pi, 3.0, 10.0))
    Y = model.numpy.regressor(q, dq, ddq, pk).reshape(-1, 6)
    Yb = model.numpy.base_regressor(q, dq, ddq, pk).reshape(-1, 4)
    # m1 enters nothing (link 1 only turns about its fixed axis); m2 enters as a point mass at joint 2,
    # i.e. as l1 h1 + l1^2 J1 would: its column is l1 times h1's plus l1^2 times J1's.
    col = {n: Y[:, k] for k, n in enumerate(INERTIAL)}
    assert np.all(col["m1"] == 0)
    np.testing.assert_allclose(col["m2"], arm["l1"] * col["h1"] + arm["l1"]**2 * col["J1"], rtol=0,
                               atol=1e-12 * np.abs(col["m2"]).max())
    assert np.linalg.matrix_rank(Y) == 4
    assert np.linalg.matrix_rank(Yb) == 4
    # Identification: tau from the textbook, least squares on the stacked base regressor.
    tau = textbook_tau(arm, q, dq, ddq).reshape(-1)
    beta, *_ = np.linalg.lstsq(Yb, tau, rcond=None)
    np.testing.assert_allclose(beta, model.numpy.base_parameters(pk), rtol=1e-10)
    np.testing.assert_allclose(model.numpy.base_parameters(p), textbook_base(tb), rtol=1e-12)
    # Spong's grouped parameters (Sect. 7.5.3, l1 known) are these four, regrouped.
    _, b2, b3, b4 = textbook_base(arm)
    theta1 = arm["m1"] * arm["lc1"]**2 + arm["m2"] * (arm["l1"]**2 + arm["lc2"]**2) + arm["I1"] + arm["I2"]
    np.testing.assert_allclose([b2 + b4, arm["l1"] * b3], [theta1, arm["m2"] * arm["l1"] * arm["lc2"]], rtol=1e-12)


# ------------------------------------------------------------------ 3. energy of a free motion
def energy_gradient(tb, x):
    """dE/dx of the textbook energy: (dT/dq + G, M q') with dT/dq1 = 0, dT/dq2 = -m2 l1 lc2 sin q2 q1' (q1' + q2')."""
    q, dq = x[:, :2], x[:, 2:]
    dT2 = -tb["m2"] * tb["l1"] * tb["lc2"] * np.sin(q[:, 1]) * dq[:, 0] * (dq[:, 0] + dq[:, 1])
    dTdq = np.stack([0 * dT2, dT2], -1)
    return np.concatenate([dTdq + textbook_G(tb, q), np.einsum("nij,nj->ni", textbook_M(tb, q), dq)], -1)


@pytest.mark.parametrize("backend, options", [("casadi", {}), ("scipy", {"method": "DOP853"})])
def test_energy_is_conserved_without_torque(model, backend, options):
    rtol, atol = 1e-10, 1e-12
    t = np.linspace(0.0, 5.0, 501)
    x0 = np.array([0.3, -0.4, 0.0, 0.0])  # released at rest: a large, chaotic swing (|q2'| reaches 12 rad/s)
    res = simulate(model, x0, t, backend=backend, rtol=rtol, atol=atol, **options)
    assert np.all(res.u == 0)
    assert np.ptp(res.x[:, 0]) > 3  # the motion is not trivial
    tb = textbook_params(model)
    E = textbook_energy(tb, res.x[:, :2], res.x[:, 2:])
    # E is a first integral, so E(x_N) - E(x_0) = sum_k [E(x_k+1) - E(flow(x_k))]: the drift is the sum of
    # the energies of the local errors, not amplified by the chaotic flow. Each is at most sum_i |dE/dx_i| |e_i|
    # with |e_i| <= sqrt(n) (rtol |x_i| + atol) (see local_error_sum).
    per_step = (np.abs(energy_gradient(tb, res.x)) * np.sqrt(4) * (rtol * np.abs(res.x) + atol)).sum(1).max()
    drift = np.abs(E - E[0]).max()
    assert drift <= steps_taken(res) * per_step, (drift, steps_taken(res) * per_step)


# ------------------------------------------------------------------ 4. computed torque in closed loop
KP, KD = np.array([100.0, 64.0]), np.array([20.0, 16.0])  # critically damped, natural frequencies 10 and 8 rad/s
REF = sinusoids([-0.5, 1.0], [[(0.4, 1.5, 0.0)], [(0.3, 2.0, 0.5)]], "joints", "q_d(t) [rad]")
E0 = np.array([0.1, -0.05])  # initial position error [rad], e = q_d - q
RTOL, ATOL = 1e-10, 1e-12


def run(plant, law_model, t):
    qd, dqd, _ = REF.evaluate(t[:1], 2)
    x0 = np.concatenate([qd[0] - E0, [0.0, 0.0]])  # at rest, so e'(0) = q_d'(0)
    res = track(plant, ComputedTorque(law_model, REF, KP, KD), t, x0=x0, rtol=RTOL, atol=ATOL)
    return res, dqd[0]


def propagator_peak(kp, kd, t) -> float:
    """sup_t ||exp(A t)||_2 of the error dynamics e'' + kd e' + kp e = 0 (decoupled joints: the worst one).

    A local error made at one step reaches the end through this propagator, so the global error is at most
    this peak times the sum of the local errors.
    """
    t = np.asarray(t)[:, None, None]
    return max(np.linalg.norm(expm(np.array([[0.0, 1.0], [-p, -d]]) * t), 2, axis=(1, 2)).max()
               for p, d in zip(kp, kd))


def test_computed_torque_error_follows_the_linear_error_dynamics(model):
    t = np.linspace(0.0, 3.0, 301)
    res, de0 = run(model, model, t)
    e = -res.error
    de = REF.evaluate(t, 1)[1] - res.x[:, 2:]
    w = np.sqrt(KP)  # K_D = 2 sqrt(K_P): e = (e0 + (e0' + w e0) t) exp(-w t)
    b = de0 + w * E0
    tt = t[:, None]
    # With the exact model the loop is linear in (e, e'), so the integration error is bounded by the
    # propagator's peak times the sum of the local errors.
    tol = propagator_peak(KP, KD, t) * local_error_sum(res, RTOL, ATOL, steps_taken(res))
    assert np.abs(e).max() > 0.1  # there is an error to follow
    np.testing.assert_allclose(np.hstack([e, de]), np.hstack([(E0 + b * tt) * np.exp(-w * tt),
                                                              (de0 - w * b * tt) * np.exp(-w * tt)]), rtol=0, atol=tol)


def test_computed_torque_with_wrong_masses_leaves_a_persistent_error(model):
    """Law parameters pi' = (1 + d) pi for every inertial parameter (the links' masses 20 % off, same shape).

    M, C, G are linear in pi, so tau = (1 + d)(M a + C q' + G), a = q_d'' + K_D e' + K_P e, and the plant
    M q'' + C q' + G = tau gives e'' + (1 + d) K_D e' + (1 + d) K_P e = -d (q_d'' + M^-1 (C q' + G)) = w(t):
    the error filter driven by a forcing that does not vanish along the path.
    """
    d = 0.2
    t = np.linspace(0.0, 3.0, 1501)
    wrong = model.with_params(**{n: (1 + d) * model.param(n) for n in INERTIAL})
    res, de0 = run(model, wrong, t)
    e = -res.error
    q, dq = res.x[:, :2], res.x[:, 2:]
    tb = textbook_params(model)
    h = np.einsum("nij,nj->ni", textbook_C(tb, q, dq), dq) + textbook_G(tb, q)
    forcing = -d * (REF.evaluate(t, 2)[2] + np.linalg.solve(textbook_M(tb, q), h[..., None])[..., 0])
    spline = CubicSpline(t, forcing)

    def rhs(tk, s):
        return np.concatenate([s[2:], spline(tk) - (1 + d) * (KD * s[2:] + KP * s[:2])])

    pred = solve_ivp(rhs, (t[0], t[-1]), np.concatenate([E0, de0]), t_eval=t, method="DOP853", rtol=1e-12,
                     atol=1e-14).y[:2].T
    # Two sources of difference. (1) The spline of w: a cubic spline's error is fourth order in the spacing,
    # so the spline through every other sample, which errs by 16 times more, measures it; the filter's
    # gains (1 + d) K_P and (1 + d) K_D are overdamped, its impulse response positive, so it passes at most
    # its static gain 1 / ((1 + d) K_P). (2) The simulation's own error, bounded as in the exact case.
    coarse = np.abs(CubicSpline(t[::2], forcing[::2])(t) - forcing).max()
    tol = coarse / ((1 + d) * KP.min()) + propagator_peak((1 + d) * KP, (1 + d) * KD, t) * local_error_sum(
        res, RTOL, ATOL, steps_taken(res))
    np.testing.assert_allclose(e, pred, rtol=0, atol=tol)
    late = t >= 1.5  # twelve time constants after the start: the exact model's error is below 1e-4 there
    assert np.linalg.norm(e[late], axis=1).min() > 0.01
