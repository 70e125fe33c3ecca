"""Ball and plate: the generated model against independent routes and the slides."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import dynagen.generated.ballplate_casadi as bpc
import dynagen.generated.ballplate_numpy as bp
from dynagen.model import Model
from dynagen.simulate import Plant, simulate
from _repo import load_derivation

P = bp.DEFAULT_PARAMS


def random_states(rng, n):
    """States in the operating range: ball on the plate, plate within +-0.5 rad, moderate rates."""
    lo = np.array([-0.3, -0.3, -0.5, -0.5, -1.0, -1.0, -2.0, -2.0])
    return rng.uniform(lo, -lo, size=(n, 8))


def casadi_eval(fn, *args):
    return np.asarray(fn(*args), dtype=float)


# ------------------------------------------------------------------ backends agree
CALLS = {
    "mass_matrix": lambda x, u: (x[:4],),
    "coriolis_matrix": lambda x, u: (x[:4], x[4:]),
    "coriolis_matrix_slides": lambda x, u: (x[:4], x[4:]),
    "velocity_terms": lambda x, u: (x[:4], x[4:]),
    "gravity_vector": lambda x, u: (x[:4],),
    "input_matrix": lambda x, u: (x[:4],),
    "drift": lambda x, u: (x,),
    "input_field": lambda x, u: (x,),
    "forward_dynamics": lambda x, u: (x, u),
    "plate_torque": lambda x, u: (x, u),
    "plate_acceleration": lambda x, u: (x, u),
    "drift_accel": lambda x, u: (x,),
    "input_field_accel": lambda x, u: (x,),
    "forward_dynamics_accel": lambda x, u: (x, u),
    "energy": lambda x, u: (x,),
}


def test_every_generated_function_is_tested():
    assert set(CALLS) == set(bp.FUNCTIONS) == set(bp.__all__) - {
        "SYSTEM", "INPUT_HASH", "PARAM_NAMES", "PARAM_UNITS", "DEFAULT_PARAMS", "ORDERINGS", "UNITS", "FUNCTIONS",
        "check_params"}
    assert set(CALLS) == set(bpc.FUNCTION_NAMES)


@pytest.mark.parametrize("name", sorted(CALLS))
def test_numpy_and_casadi_agree(name, rng):
    xs = random_states(rng, 20)
    us = rng.normal(size=(20, 2))
    fn_np, fn_ca = getattr(bp, name), getattr(bpc, name)
    batched = fn_np(*_batch_args(name, xs, us), P)
    for k in range(20):
        args = CALLS[name](xs[k], us[k])
        single = fn_np(*args, P)
        ref = casadi_eval(fn_ca, *args, P)
        np.testing.assert_allclose(single.reshape(ref.shape), ref, rtol=1e-12, atol=1e-12)
        # The point path (math on floats) and the batch path (numpy ufuncs) are two evaluations of the
        # same program; libm and numpy's SIMD kernels may differ in the last bit.
        np.testing.assert_allclose(batched[k], single, rtol=1e-13, atol=1e-15)


def _batch_args(name, xs, us):
    sample = CALLS[name](np.arange(8.0), np.arange(2.0))
    out = []
    for a in sample:
        if a.size == 8:
            out.append(xs)
        elif a.size == 2:
            out.append(us)
        elif a.tolist() == [0.0, 1.0, 2.0, 3.0]:
            out.append(xs[:, :4])
        else:
            out.append(xs[:, 4:])
    return out


def test_batch_broadcasts_params():
    """A batch of parameter vectors broadcasts against a batch of states."""
    xs = np.zeros((3, 8))
    xs[:, 0] = 0.1
    params = np.tile(P, (3, 1))
    params[:, 0] = [0.01, 0.02, 0.03]
    M = bp.mass_matrix(xs[:, :4], params)
    np.testing.assert_allclose(M[:, 2, 2], P[2] + P[3] + params[:, 0] * 0.01)


# ------------------------------------------------------------------ mechanics
def test_mass_matrix_symmetric_positive_definite(rng):
    q = random_states(rng, 2000)[:, :4]
    M = bp.mass_matrix(q, P)
    np.testing.assert_allclose(M, np.swapaxes(M, -1, -2), rtol=0, atol=0)
    assert np.linalg.eigvalsh(M).min() > 0


def test_mdot_minus_2c_is_skew(rng):
    """Christoffel C: dM/dt - 2C is skew; dM/dt by central differences of the generated M along dq."""
    for x in random_states(rng, 10):
        q, dq = x[:4], x[4:]
        h = 1e-6
        Mdot = (bp.mass_matrix(q + h * dq, P) - bp.mass_matrix(q - h * dq, P)) / (2 * h)
        S = Mdot - 2 * bp.coriolis_matrix(q, dq, P)
        np.testing.assert_allclose(S + S.T, 0, atol=1e-8)
        # The slides' factorization gives the same C dq but is not skew (pinned: it is not Christoffel).
        Ss = Mdot - 2 * bp.coriolis_matrix_slides(q, dq, P)
        np.testing.assert_allclose(bp.coriolis_matrix_slides(q, dq, P) @ dq, bp.coriolis_matrix(q, dq, P) @ dq,
                                   rtol=1e-12, atol=1e-15)
        assert np.abs(Ss + Ss.T).max() > 1e-6


def test_forward_dynamics_satisfies_the_equations(rng):
    """M q'' + C q' + G = B tau holds for the q'' the generated forward dynamics returns."""
    for x in random_states(rng, 20):
        tau = rng.normal(size=2)
        xdot = bp.forward_dynamics(x, tau, P)
        q, dq, ddq = x[:4], x[4:], xdot[4:]
        np.testing.assert_allclose(xdot[:4], dq)
        lhs = bp.mass_matrix(q, P) @ ddq + bp.coriolis_matrix(q, dq, P) @ dq + bp.gravity_vector(q, P)
        np.testing.assert_allclose(lhs, bp.input_matrix(q, P) @ tau, atol=1e-12)
        np.testing.assert_allclose(xdot, bp.drift(x, P) + bp.input_field(x, P) @ tau, atol=1e-12)


def test_plate_torque_inverts_plate_acceleration(rng):
    for x in random_states(rng, 20):
        u = rng.normal(size=2)
        tau = bp.plate_torque(x, u, P)
        np.testing.assert_allclose(bp.plate_acceleration(x, tau, P), u, rtol=1e-10, atol=1e-12)
        # Driving the torque plant with that torque gives exactly the acceleration-input plant.
        np.testing.assert_allclose(bp.forward_dynamics(x, tau, P), bp.forward_dynamics_accel(x, u, P),
                                   rtol=1e-10, atol=1e-12)


def test_eq13_ball_rows_match_physics(rng):
    """Eq. (13) rows 5-6: x'' = calE (x alpha'^2 + y alpha' beta' - g sin alpha), calE = m r^2/(m r^2 + I_b)."""
    m, r, Ib, g = P[0], P[1], P[2], P[5]
    E = m * r**2 / (m * r**2 + Ib)
    for x in random_states(rng, 10):
        f = bp.drift_accel(x, P)
        X, Y, a, b, _, _, da, db = x
        np.testing.assert_allclose(f[4], E * (X * da**2 + Y * da * db - g * np.sin(a)), rtol=1e-12)
        np.testing.assert_allclose(f[5], E * (X * da * db + Y * db**2 - g * np.sin(b)), rtol=1e-12)
        np.testing.assert_allclose(f[6:], 0)


@pytest.mark.parametrize("backend", ["scipy", "casadi"])
def test_energy_is_conserved_without_torque(backend):
    """tau = 0: T + V constant over 10 s to 1e-8 of the energy scale (peak |T| + |V|)."""
    model = Model("ballplate")
    plant = Plant.from_model(model)
    x0 = np.array([0.1, 0.05, 0.02, -0.01, 0.05, 0.0, 0.01, 0.0])
    t = np.linspace(0, 10, 501)
    res = simulate(plant, x0, t, backend=backend, rtol=1e-12, atol=1e-14, method="DOP853")
    E = bp.energy(res.x, P)
    V = P[0] * P[5] * (res.x[:, 0] * np.sin(res.x[:, 2]) + res.x[:, 1] * np.sin(res.x[:, 3]))
    scale = np.abs(E - V).max() + np.abs(V).max()
    assert scale > 1e-3  # the motion is not trivial: energy moves between T and V
    assert np.abs(E - E[0]).max() / scale < 1e-8


def test_backends_give_the_same_trajectory():
    model = Model("ballplate")
    plant = Plant.from_model(model)
    x0 = np.array([0.05, -0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    t = np.linspace(0, 2, 201)
    a = simulate(plant, x0, t, backend="casadi", rtol=1e-11, atol=1e-13)
    b = simulate(plant, x0, t, backend="scipy", rtol=1e-11, atol=1e-13, method="DOP853")
    np.testing.assert_allclose(a.x, b.x, atol=1e-7)


# ------------------------------------------------------------------ bad input
def test_wrong_length_params_is_refused():
    with pytest.raises(ValueError, match=r"params must have 6 entries.*shape \(5,\)"):
        bp.mass_matrix(np.zeros(4), P[:5])


def test_negative_mass_is_refused():
    p = P.copy()
    p[0] = -0.01
    with pytest.raises(ValueError, match=r"parameter m must be > 0 \[kg\], got -0.01"):
        bp.forward_dynamics(np.zeros(8), np.zeros(2), p)
    with pytest.raises(ValueError, match="parameter I_p must be > 0"):
        Model("ballplate", I_p=0.0)


@pytest.mark.parametrize("batch", [False, True])
def test_non_finite_params_are_refused(batch):
    for k, bad in [(3, np.inf), (5, np.nan)]:
        p = P.copy()
        p[k] = bad
        x = np.zeros((3, 8)) if batch else np.zeros(8)
        with pytest.raises(ValueError, match="params must be finite"):
            bp.energy(x, p)


def test_wrong_state_shape_is_refused():
    with pytest.raises(ValueError, match=r"x must have 8 entries on its last axis, got shape \(7,\)"):
        bp.forward_dynamics(np.zeros(7), np.zeros(2), P)
    with pytest.raises(ValueError, match="tau must have 2 entries"):
        bp.forward_dynamics(np.zeros(8), np.zeros(3), P)


def test_unknown_parameter_name_is_refused():
    with pytest.raises(KeyError, match="no parameter 'mass'"):
        Model("ballplate", mass=1.0)


# ------------------------------------------------------------------ the slides
@pytest.fixture(scope="module")
def derivation():
    ballplate = load_derivation("ballplate")
    return ballplate, ballplate.derive_model()


def test_euler_lagrange_equals_slides_eq11_term_by_term(derivation):
    """Eq. (11) is right: each row equals the derived Euler-Lagrange equation, expanded term by term."""
    mod, model = derivation
    claims = mod.slides_claims()["eq11"]
    tau = sp.Matrix([0, 0, mod.tau_alpha, mod.tau_beta])
    derived = (model.EL - tau).applyfunc(sp.expand)
    for i in range(4):
        slide_terms = set(sp.Add.make_args(sp.expand(claims[i])))
        assert slide_terms == set(sp.Add.make_args(derived[i])), f"row {i + 1}"


def test_slides_eq9_typo_pinned(derivation):
    """Eq. (9) prints (alpha' + beta')^2: that would couple the plate axes through I_b + I_p in M[2, 3]."""
    mod, model = derivation
    claims = mod.slides_claims()
    M_slides = sp.hessian(claims["T_b"] + claims["T_p"], list(mod.dq))
    assert sp.expand(M_slides[2, 3] - (mod.m * mod.x * mod.y + mod.I_b + mod.I_p)) == 0
    assert sp.expand(model.M[2, 3] - mod.m * mod.x * mod.y) == 0
    assert sp.expand(claims["M"][2, 3] - model.M[2, 3]) == 0  # the slides' own M agrees with the derivation


def test_slides_gravity_typo_pinned(derivation):
    """G row 4 is m g y cos(beta) (dV/dbeta); the slides print x."""
    mod, model = derivation
    assert sp.expand(model.G[3] - mod.m * mod.g * mod.y * sp.cos(mod.beta)) == 0
    assert sp.expand(mod.slides_claims()["G"][3] - model.G[3]) != 0
    assert all(sp.expand(mod.slides_claims()["G"][i] - model.G[i]) == 0 for i in range(3))


def test_slides_change_of_coordinates_typo_pinned(derivation):
    """The slides' u1 is not the torque for alpha'' = u1: it has an extra 2 m x alpha' term and misses m x y beta''."""
    mod, model = derivation
    tau_a = model.plate_torque[0].xreplace({mod.u_alpha: mod.ddalpha, mod.u_beta: mod.ddbeta})
    diff = sp.expand(mod.slides_claims()["u1"] + tau_a)
    assert diff == sp.expand(2 * mod.m * mod.x * mod.dalpha + mod.m * mod.x * mod.y * mod.ddbeta)


def test_slides_eq13_agrees(derivation):
    mod, model = derivation
    s = mod.slides_claims()
    assert (s["f13"] - model.f13_x).applyfunc(sp.expand) == sp.zeros(8, 1)
    assert s["g13"] == model.g13_x


def test_report_lists_every_comparison(root):
    text = (root / "generated" / "ballplate.md").read_text()
    for ref in ["eq. (8)", "eq. (9)", "eq. (10)", "eq. (11), row 4", "G(q)", "C(q, q')", "eq. (12)", "eq. (13)"]:
        assert ref in text
    assert "| eq. (9) | kinetic energy of the plate | **differs** | `ballplate.eq9` (typo) |" in text
    assert "| eq. (11), row 3 | Euler-Lagrange equation for $\\alpha$ | agrees |  |" in text
