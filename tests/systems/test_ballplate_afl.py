"""Ball and plate, approximate feedback linearization: derivation, generated functions, controller, experiments.

Order as in STYLE.md: the mathematics first (the derivation against the
slides, the neglected terms' order), then the backends, then closed-loop
behaviour against what the theory predicts.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import warnings

import casadi
import numpy as np
import pytest
import sympy as sp

import dynagen.generated.ballplate_afl_casadi as afl_ca
import dynagen.generated.ballplate_afl_numpy as afl_np
import dynagen.generated.ballplate_numpy as bp_np
from dynagen.course.slides import circle_reference, figure_eight_reference
from dynagen.simulate import simulate, track
from dynagen.systems import ballplate as B
from dynagen.trajectories import constant
from _repo import load_derivation

P = np.asarray(bp_np.DEFAULT_PARAMS)
MODEL = B.BallPlate()


def set_point(x=0.0, y=0.0):
    return constant([x, y], "set-point")


class Run:
    """One AFL tracking run through the generic runner, with its diagnostics."""

    def __init__(self, reference, t, x0=None, *, wiring="torque", gains=None, rtol=1e-8, atol=1e-10, **options):
        self.controller = B.BallPlateAFL(reference, gains, wiring, x0=x0, **options)
        self.plant = MODEL.plant("forward_dynamics_accel" if wiring == "acceleration" else "forward_dynamics")
        self.result = track(self.plant, self.controller, t, x0, rtol=rtol, atol=atol)
        self.diagnostics = B.diagnose(self.plant, self.controller, self.result)


def random_states(rng, n, scale=1.0):
    lo = scale * np.array([0.25, 0.25, 0.3, 0.3, 0.8, 0.8, 1.5, 1.5])
    return rng.uniform(-lo, lo, size=(n, 8))


def brunovsky():
    A1, B1 = B.chain_matrices()
    return np.kron(np.eye(2), A1), np.kron(np.eye(2), B1)


# ================================================================== the derivation and the slides
@pytest.fixture(scope="module")
def derivation():
    ballplate_afl = load_derivation("ballplate_afl")
    return ballplate_afl, ballplate_afl.derive()


def test_relative_degree_of_eq13_is_not_defined_at_the_origin(derivation):
    mod, d = derivation
    x1, x2, x7, x8 = mod.x1, mod.x2, mod.x7, mod.x8
    assert d.exact_rd.degrees == (3, 3)
    assert d.exact_rd.well_defined is False
    assert sp.expand(d.exact_rd_det - 2 * mod.calE**2 * (x1 * x7 + x2 * x8) ** 2) == 0
    assert d.afl.degrees == (4, 4)


def test_slides_gamma_agrees_and_E_lacks_the_factor_2(derivation):
    mod, d = derivation
    s = mod.slides_claims()
    E, g = mod.calE, mod.g
    x1, x3, x5, x7 = mod.x1, mod.x3, mod.x5, mod.x7
    assert (s["Gamma"] - d.afl.gamma).applyfunc(sp.expand) == sp.zeros(2, 1)
    assert sp.expand(d.afl.gamma[0] - (E**2 * x1 * x7**4 + E * g * (1 - E) * x7**2 * sp.sin(x3))) == 0
    assert sp.expand(d.afl.E[0, 0] - E * (2 * x5 * x7 - g * sp.cos(x3))) == 0
    assert d.afl.E[0, 1] == 0 and d.afl.E[1, 0] == 0
    diff = (s["E"] - d.afl.E).applyfunc(sp.expand)
    assert sp.expand(diff[0, 0] + E * x5 * x7) == 0 and sp.expand(diff[1, 1] + E * mod.x6 * mod.x8) == 0


def test_slides_typos_in_eq16_the_chain_and_the_singular_set(derivation):
    mod, d = derivation
    s = mod.slides_claims()
    E, g = mod.calE, mod.g
    x1, x3, x7 = mod.x1, mod.x3, mod.x7
    # eq. (16): x3^2 x1 printed for x7^2 x1
    diff16 = (s["eq16"] - d.afl.f_approx).applyfunc(sp.expand)
    assert sp.expand(diff16[4] - E * x1 * (x3**2 - x7**2)) == 0
    # xi_2' printed with m for calE; xi_4' input coefficient printed 2(E x5 x7 - E g cos x3)
    assert sp.expand(s["xi_dot_2"] - d.afl.xi[2]) != 0
    u1 = mod.U[0]
    xi4_dot = d.afl.gamma[0] + d.afl.E[0, 0] * u1
    assert sp.expand(s["xi_dot_4"] - xi4_dot + E * g * u1 * sp.cos(x3)) == 0
    # singular set: 2 x5 x7 = g cos x3, not x5 x7 = g cos x3
    det = sp.factor(d.afl.E.det() / E**2)
    on_slides = {mod.x5: g, mod.x7: 1, x3: 0, mod.x6: 0, mod.x8: 0, mod.x4: 0}
    assert sp.simplify(s["singular"].subs(on_slides)) == 0
    assert sp.simplify(det.subs(on_slides)) != 0
    # exact where x1 x7 = 0 and x2 x8 = 0 (the slides: "x1 x7 != 0")
    assert d.exact_set == sorted([x1 * x7, mod.x2 * mod.x8], key=sp.default_sort_key)


def test_slides_gains_are_hurwitz_but_lightly_damped(derivation):
    mod, _ = derivation
    poly = mod.closed_loop_polynomial(mod.SLIDES_GAIN_ROW)
    s = mod.s
    assert sp.expand(poly.as_expr() - (s**4 + 10 * s**3 + 13 * s**2 + 50 * s + 24)) == 0
    assert all(h > 0 for h in mod.hurwitz_determinants(poly))
    roots = B.closed_loop_poles(B.SLIDES_GAINS)
    assert np.all(roots.real < 0)
    zeta = -roots.real / np.abs(roots)
    assert zeta.min() == pytest.approx(0.0739, abs=1e-3)
    assert mod.gains_from_poles((-1, -2, -3, -4)) == (24, 50, 35, 10)


def test_report_records_the_verdicts(root):
    text = (root / "generated" / "ballplate_afl.md").read_text()
    rows = dict(re.findall(r"^\| (.+?) \| .+? \| (agrees(?: \([a-z ]+\))?|\*\*differs\*\*) \| .*\|$", text,
                           flags=re.M))
    assert rows["$\\Gamma(x)$"] == "agrees"
    for ref in ("$E(x)$", "eq. (16)", "singular set of $E$", "Drawbacks slide", "chain, $\\dot\\xi_4$"):
        assert rows[ref] == "**differs**", ref
    # Hurwitz, but lightly damped and likely a misprint: the summary says so.
    assert rows["gains K"] == "agrees (confirmed with caveat)"


def test_neglected_terms_identity_and_cubic_order(derivation):
    _, d = derivation
    assert d.psi_order == afl_np.NEGLECTED_ORDER == 3
    assert d.y4_error_order == afl_np.OUTPUT_ERROR_ORDER == 3


# ================================================================== generated functions
CALLS = {
    "coordinates": lambda x, u, du: (x,),
    "gamma": lambda x, u, du: (x,),
    "decoupling": lambda x, u, du: (x,),
    "neglected": lambda x, u, du: (x, u),
    "coordinates_rate": lambda x, u, du: (x, du),  # any 8-vector as xdot
    "output_derivatives": lambda x, u, du: (x, u, du[..., :2]),
}


def test_every_generated_function_is_tested():
    assert set(CALLS) == set(afl_ca.FUNCTION_NAMES)


@pytest.mark.parametrize("name", sorted(CALLS))
def test_numpy_and_casadi_agree(name, rng):
    xs = random_states(rng, 16)
    us = rng.normal(size=(16, 2))
    ds = rng.normal(size=(16, 8))
    batched = getattr(afl_np, name)(*CALLS[name](xs, us, ds), P)
    for k in range(16):
        args = CALLS[name](xs[k], us[k], ds[k])
        a = np.asarray(getattr(afl_np, name)(*args, P))
        c = np.asarray(getattr(afl_ca, name)(*args, P), dtype=float).reshape(a.shape)
        np.testing.assert_allclose(a, c, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batched[k], a, rtol=1e-12, atol=1e-12)


def test_xi_rate_along_the_torque_plant_is_model_plus_neglected(rng):
    """Independent route: ballplate's forward dynamics with tau = plate_torque(x, u) is eq. (13), so
    (dxi/dx) x' - (A xi + B (Gamma + E u)) must equal neglected(x, u)."""
    xs = random_states(rng, 50)
    us = rng.normal(size=(50, 2))
    tau = bp_np.plate_torque(xs, us, P)
    xdot = bp_np.forward_dynamics(xs, tau, P)
    A, Bm = brunovsky()
    xi = afl_np.coordinates(xs, P)
    E = afl_np.decoupling(xs, P)
    rhs = xi @ A.T + (afl_np.gamma(xs, P) + np.einsum("nij,nj->ni", E, us)) @ Bm.T
    lhs = afl_np.coordinates_rate(xs, xdot, P)
    np.testing.assert_allclose(lhs - rhs, afl_np.neglected(xs, us, P), rtol=1e-9, atol=1e-11)
    assert np.abs(afl_np.neglected(xs, us, P)).max() > 1e-3  # the identity is not 0 = 0


def test_neglected_terms_scale_cubically_at_points(rng):
    """psi(s x, s u) and y'''' - Gamma - E u at (s x, s u, s du): halving s divides them by 8."""
    for _ in range(5):
        x, u, du = rng.normal(size=8), rng.normal(size=2), rng.normal(size=2)
        r = []
        for s in (0.02, 0.01):
            psi = afl_np.neglected(s * x, s * u, P)
            Y = afl_np.output_derivatives(s * x, s * u, s * du, P)
            y4_model = afl_np.gamma(s * x, P) + afl_np.decoupling(s * x, P) @ (s * u)
            r.append((np.linalg.norm(psi), np.linalg.norm(Y[:, 4] - y4_model)))
        assert r[0][0] / r[1][0] == pytest.approx(8.0, rel=2e-3)
        assert r[0][1] / r[1][1] == pytest.approx(8.0, rel=2e-3)


# ================================================================== references and gains
def test_reference_derivatives_are_exact():
    """The paths' derivatives (AD) against central differences of the next lower one, and the closed form."""
    for ref in (circle_reference(), figure_eight_reference(), circle_reference(0.1, 3.0, (0.05, -0.02))):
        t = np.linspace(0.0, 6.0, 6001)
        jet = B.jet_values(ref, t)
        h = t[1] - t[0]
        for k in range(4):
            fd = (jet[2:, :, k] - jet[:-2, :, k]) / (2 * h)
            scale = np.abs(jet[:, :, k + 1]).max()
            assert np.abs(fd - jet[1:-1, :, k + 1]).max() < 1e-5 * scale
    # The circle in closed form: d^k/dt^k of R cos wt, R sin wt.
    R, per = 0.1, 3.0
    w = 2 * np.pi / per
    t = np.linspace(0.0, 6.0, 61)
    jet = B.jet_values(circle_reference(R, per, (0.05, -0.02)), t)
    for k in range(5):
        np.testing.assert_allclose(jet[:, 0, k], (0.05 if k == 0 else 0) + R * w**k * np.cos(w * t + k * np.pi / 2),
                                   atol=1e-12 * w**k)
        np.testing.assert_allclose(jet[:, 1, k], (-0.02 if k == 0 else 0) + R * w**k * np.sin(w * t + k * np.pi / 2),
                                   atol=1e-12 * w**k)


def test_default_references_fit_on_the_plate():
    lim = MODEL.plate_limit()
    assert lim == pytest.approx(0.6 / 2 - 0.01 - B.PLATE_MARGIN)
    for ref in (circle_reference(), figure_eight_reference()):
        assert MODEL.check_on_plate(ref, np.linspace(0, 30, 301)) < lim


def test_reference_leaving_the_plate_is_refused_before_simulating(monkeypatch):
    lim = MODEL.plate_limit()
    ay, period = 0.3, 8.0
    ref = figure_eight_reference(ax=0.1, ay=ay, period=period)
    t_first = math.asin(lim / ay) / (2 * 2 * math.pi / period)
    import importlib

    # The module itself (`dynagen.simulate` is the front door's function): track calls simulate through it.
    sim = importlib.import_module("dynagen.simulate")

    def fail(*a, **k):
        raise AssertionError("simulate was called for a reference that leaves the plate")

    monkeypatch.setattr(sim, "simulate", fail)
    with pytest.raises(B.ReferenceOffPlate) as exc:
        sim.track(MODEL, B.BallPlateAFL(ref), np.linspace(0.0, 10.0, 11))
    msg = str(exc.value)
    assert " y = " in msg
    t_msg = float(re.search(r"at t = ([0-9.]+) s", msg).group(1))
    assert t_first <= t_msg <= t_first + 0.05 + 1e-9
    with pytest.raises(B.ReferenceOffPlate, match=r"t = 0\.000 s: x = \+0\.2800"):
        MODEL.check_on_plate(circle_reference(radius=0.28), [0.0, 1.0])


def test_place_gains_reproduces_the_default_and_refuses_unstable_poles():
    K = B.place_gains(B.DEFAULT_POLES)
    np.testing.assert_allclose(K, B.PLACED_GAINS, atol=1e-9)
    np.testing.assert_array_equal(B.DEFAULT_GAINS, B.SLIDES_GAINS)  # the issue: the slides' K by default
    np.testing.assert_allclose(np.sort(B.closed_loop_poles(K).real), np.repeat([-4, -3, -2, -1], 2), atol=1e-6)
    np.testing.assert_allclose(B.SLIDES_GAINS[0, :4], [24, 50, 13, 10])
    with pytest.raises(ValueError, match="negative real parts"):
        B.place_gains([-1, -2, 0.5, -4])
    with pytest.raises(ValueError, match="do not stabilise"):
        B.BallPlateAFL(set_point(), gains=[1, 1, 1, -1])


def test_pd_inner_loop_poles_with_the_slides_gains():
    poles = B.pd_inner_loop_poles()
    np.testing.assert_allclose(poles, [-5713.87, -0.400028], rtol=1e-4)


# ================================================================== the law and its singular set
def _law(ctrl):
    t, x = casadi.SX.sym("t"), casadi.SX.sym("x", 8)
    out = ctrl.law(t, x)
    return casadi.Function("law", [t, x], [out[k] for k in ("u", "nu", "Gamma", "E", "E_used")])


def test_law_never_divides_by_a_singular_E(rng):
    """On and near 2 x5 x7 = g cos x3 the law divides by at least the floor and stays bounded."""
    ctrl = B.BallPlateAFL(circle_reference(), wiring="acceleration")
    law = _law(ctrl)
    g = P[5]
    floor = MODEL.decoupling_floor()
    assert floor == pytest.approx(0.25 * P[0] * P[1] ** 2 / (P[0] * P[1] ** 2 + P[2]) * g)
    xs = random_states(rng, 200)
    xs[:, 6] = np.where(np.abs(xs[:, 6]) < 0.2, 0.2, xs[:, 6])
    xs[:, 7] = np.where(np.abs(xs[:, 7]) < 0.2, 0.2, xs[:, 7])
    xs[:100, 4] = g * np.cos(xs[:100, 2]) / (2 * xs[:100, 6])  # exactly singular in x
    xs[100:, 5] = g * np.cos(xs[100:, 3]) / (2 * xs[100:, 7]) * (1 + 1e-9)  # a hair off, in y
    for k, x in enumerate(xs):
        u, nu, gam, E, Eu = (np.asarray(v, dtype=float).ravel() for v in law(0.3, x))
        assert np.all(np.isfinite(u))
        assert np.all(np.abs(Eu) >= floor * (1 - 1e-12))
        assert np.all(np.sign(Eu) == afl_np.DECOUPLING_SIGN)
        assert np.all(np.abs(u) <= (np.abs(gam) + np.abs(nu)) / floor * (1 + 1e-12))
        axis = 0 if k < 100 else 1
        assert abs(E[axis]) < 1e-6  # the state really is (nearly) singular
    # in closed loop: with a floor just below |E(0)| = calE g it acts during an ordinary circle run
    # (|E_11| swings by +-0.1 %), the law still never divides by less than the floor and still tracks
    ref = circle_reference()
    with pytest.warns(B.DecouplingFloorWarning, match="acted first at t = 0 s"):  # started tilted: at once
        run = Run(ref, np.linspace(0.0, 6.0, 601), B.state_on_reference(ref, 0.0), singular_fraction=0.999)
    d = run.diagnostics
    floor = MODEL.decoupling_floor(0.999)
    active = d.E_used != d.E
    assert np.all((0.05 < active.mean(axis=0)) & (active.mean(axis=0) < 0.95))
    assert np.all(np.abs(d.E_used) >= floor * (1 - 1e-12))
    assert np.abs(d.position_error).max() < 1e-3


def test_review_warns_when_the_floor_acted_naming_the_first_time():
    """The floor acting is reported at the call (Controller.review, run by simulate), with diagnose's numbers.

    From rest with the plate level, E(0) = -calE g exactly, above a floor of 0.999 calE g; the plate's
    tilt and rates then bring |E_ii| below it (|E_11| swings by +-0.1 %), so the floor acts first at some
    t > 0. The warning must give that time, the axis, the fraction of the run and the floor, as
    ``diagnose`` (the experiments' ``floor_active_fraction``) finds them.
    """
    ref = circle_reference()
    t = np.linspace(0.0, 6.0, 601)
    with pytest.warns(B.DecouplingFloorWarning) as caught:
        run = Run(ref, t, singular_fraction=0.999)
    (w,) = [c.message for c in caught if isinstance(c.message, B.DecouplingFloorWarning)]
    d = run.diagnostics
    active = d.E_used != d.E
    k = int(np.argmax(active.any(axis=1)))
    assert 0 < k < t.size - 1 and not active[:k].any()
    assert w.time == t[k]
    assert w.axis == " and ".join(a for a, on in zip("xy", active[k]) if on)
    assert (w.time, w.axis) == (pytest.approx(0.77, abs=1e-12), "y")  # as found for this run
    assert w.fraction == d.floor_active.mean() == afl_metrics_fraction(run)
    assert w.axis_fractions == {"x": active[:, 0].mean(), "y": active[:, 1].mean()}
    assert w.floor == MODEL.decoupling_floor(0.999) == run.controller.floor
    msg = str(w)
    assert f"acted first at t = {t[k]:.6g} s on the {w.axis} axis" in msg
    assert f"floor = {MODEL.decoupling_floor(0.999):.6g} m/(s^2 rad)" in msg
    assert f"{100 * w.fraction:.3g} % of the 601 output times" in msg
    # simulate() itself reviews: the same run through it warns the same way.
    with pytest.warns(B.DecouplingFloorWarning, match=f"acted first at t = {t[k]:.6g} s"):
        simulate(run.plant, run.result.x[0], t, run.controller)
    # The default floor (0.25 calE g) never acts on the default circle: no warning at all.
    with warnings.catch_warnings():
        warnings.simplefilter("error", B.DecouplingFloorWarning)
        quiet = Run(ref, np.linspace(0.0, 20.0, 2001))
    assert not quiet.diagnostics.floor_active.any()


def afl_metrics_fraction(run):
    return B.afl_metrics(run.plant, run.controller, run.result, run.diagnostics)["floor_active_fraction"]


def test_law_off_the_singular_set_is_eq17_with_the_derived_E(rng):
    """Independent route (numpy functions): u = E^-1 (-Gamma + nu), nu = y_d'''' - K (xi - xi_d)."""
    ref = figure_eight_reference()
    ctrl = B.BallPlateAFL(ref, wiring="acceleration")
    law = _law(ctrl)
    for x in random_states(rng, 20, scale=0.3):
        t = rng.uniform(0, 8)
        jet = B.jet_values(ref, t)[0]
        xi_d = np.concatenate([jet[0, :4], jet[1, :4]])
        nu = jet[:, 4] - B.DEFAULT_GAINS @ (afl_np.coordinates(x, P) - xi_d)
        u = np.linalg.solve(afl_np.decoupling(x, P), -afl_np.gamma(x, P) + nu)
        np.testing.assert_allclose(np.asarray(law(t, x)[0]).ravel(), u, rtol=1e-12, atol=1e-12)


# ================================================================== closed loop on the torque plant
@pytest.fixture(scope="module")
def plant():
    return MODEL.plant()


def _regulate(plant, eps, t):
    x0 = np.array([eps, -0.8 * eps, 0, 0, 0, 0, 0, 0])
    ctrl = B.BallPlateAFL(set_point(), x0=x0)
    res = simulate(plant, x0, t, ctrl, backend="casadi", rtol=1e-11, atol=1e-13)
    return res, B.diagnose(plant, ctrl, res)


def test_approximation_error_along_runs_is_cubic_in_the_offset(plant):
    """From offsets eps and eps/2, max_t |psi| and max_t |y'''' - Gamma - E u| fall by 2^3 = 8.

    The closed loop from eps is eps times the linear one plus O(eps^3), so the
    neglected terms (cubic at the origin, see the report) scale as eps^3.
    """
    t = np.linspace(0.0, 12.0, 1201)
    out = []
    for eps in (0.02, 0.01):
        res, d = _regulate(plant, eps, t)
        xdot = bp_np.forward_dynamics(res.x, d.tau, P)
        A, Bm = brunovsky()
        exact = afl_np.coordinates_rate(res.x, xdot, P)
        model = d.xi @ A.T + (d.Gamma + d.E * d.u_plate) @ Bm.T
        np.testing.assert_allclose(exact - model, d.psi, atol=1e-12)
        out.append((np.abs(d.psi).max(), np.abs(d.y4_error).max()))
    assert out[0][0] / out[1][0] == pytest.approx(8.0, rel=0.01)
    assert out[0][1] / out[1][1] == pytest.approx(8.0, rel=0.01)


def test_output_derivatives_match_finite_differences_along_a_run(plant):
    t = np.linspace(0.0, 4.0, 4001)
    res, d = _regulate(plant, 0.05, t)
    Y = afl_np.output_derivatives(res.x, d.u_plate, d.du_plate, P)
    h = t[1] - t[0]
    for k in range(4):
        fd = (Y[2:, :, k] - Y[:-2, :, k]) / (2 * h)
        scale = np.abs(Y[:, :, k + 1]).max()
        assert np.abs(fd - Y[1:-1, :, k + 1]).max() < 1e-4 * scale, k


def test_converges_to_a_set_point_from_small_offsets(plant):
    """Small offsets (ball, plate angle and rate): the ball reaches the set point, and the error follows the
    linear chain e(t) = C exp((A - BK) t) e(0) up to the neglected-term bound."""
    from scipy.linalg import expm

    target = set_point(0.05, -0.03)
    x0 = np.array([0.08, -0.01, 0.01, -0.005, 0.01, 0.0, 0.02, 0.0])
    t = np.linspace(0.0, 15.0, 1501)
    # Poles (-1, -2, -3, -4): 15 s is 15 time constants of the slowest mode.
    K = B.PLACED_GAINS
    run = Run(target, t, x0, gains=K, rtol=1e-10, atol=1e-12)
    e = run.diagnostics.position_error
    assert np.linalg.norm(e[-1]) < 2e-5
    assert np.abs(run.result.x[-1, 4:6]).max() < 2e-5
    A, Bm = brunovsky()
    Acl = A - Bm @ K
    e0 = run.diagnostics.xi[0] - run.diagnostics.xi_d[0]
    lin = np.array([expm(Acl * tk) @ e0 for tk in t])[:, [0, 4]]
    bound = B.tracking_error_bound(run.diagnostics.psi, K)
    assert np.all(np.abs(e - lin).max(axis=0) <= bound)
    assert np.abs(e - lin).max() > 0  # the nonlinearity is really there


def test_slides_gains_converge_at_their_slow_rate(plant):
    """The slides' K (the default) is Hurwitz: the set-point error decays, at the rate of its slowest
    pair -0.17 +- 2.23j (envelope exp(-0.17 t)), as the linear chain says."""
    assert np.array_equal(B.DEFAULT_GAINS, B.SLIDES_GAINS)
    slow = B.closed_loop_poles(B.SLIDES_GAINS).real.max()
    target = set_point(0.05, -0.03)
    x0 = np.array([0.08, -0.01, 0.01, -0.005, 0.01, 0.0, 0.02, 0.0])
    t = np.linspace(0.0, 40.0, 4001)
    run = Run(target, t, x0, rtol=1e-10, atol=1e-12)
    e = np.linalg.norm(run.diagnostics.position_error, axis=1)
    # Envelope: the largest error in each 2.8 s window (one period of the pair), from 10 s on.
    win = [(a, a + 2.8) for a in np.arange(10.0, 37.0, 2.8)]
    peaks = np.array([e[(t >= a) & (t < b)].max() for a, b in win])
    centres = np.array([(a + b) / 2 for a, b in win])
    rate = np.polyfit(centres, np.log(peaks), 1)[0]
    assert abs(rate - slow) < 0.02, (rate, slow)
    assert e[-1] < 1e-3 * e[0]


def test_circle_tracking_error_within_the_derived_bound(plant):
    """The circle's tracking error stays within the bound derived from the neglected terms.

    Derivation. With the floor inactive, u = E^-1 (-Gamma + nu) on the true plant
    (exact torque map, so the plant is eq. 13) gives
    xi' = A xi + B nu + psi(x, u) (report, section 4), and the reference obeys
    xi_d' = A xi_d + B y_d''''. With nu = y_d'''' - K (xi - xi_d) the error
    e = xi - xi_d obeys e' = (A - BK) e + psi(t); starting on the reference,
    e(0) = 0 (``state_on_reference``), so
    e_i(t) = int_0^t C_i exp((A - BK)(t - s)) psi(s) ds and
    |e_i(t)| <= sum_k G_ik sup_s |psi_k(s)|, G_ik = int_0^inf |C_i exp((A - BK) s) e_k| ds.
    A priori psi is evaluated along the reference itself (``ideal_trajectory``);
    since e stays tiny the a-posteriori sup (along the run) is the same to 1 %,
    and the a-posteriori inequality holds rigorously. For the default circle
    (R = 0.15 m, 5 s) psi ~ 2 calE R^3 w^7 / (calE g)^2 ~ 1e-4 m/s^3, bound ~ 2e-4 m.
    """
    ref = circle_reference()
    t = np.linspace(0.0, 15.0, 1501)
    K = B.PLACED_GAINS  # the estimate above is for poles (-1, -2, -3, -4); the slides' K is checked below
    run = Run(ref, t, B.state_on_reference(ref, 0.0), gains=K, rtol=1e-10, atol=1e-12)
    d = run.diagnostics
    assert not d.floor_active.any()
    np.testing.assert_allclose(d.xi[0], d.xi_d[0], atol=1e-12)
    prior = B.tracking_error_bound(B.ideal_trajectory(ref, t)[2], K)
    post = B.tracking_error_bound(d.psi, K)
    err = np.abs(d.position_error).max(axis=0)
    assert np.all(err <= post)
    assert np.all(post <= 1.01 * prior)
    assert prior.max() < 3e-4
    assert err.max() > 1e-6  # the approximation is visible, the bound is not vacuous by a factor 1e3
    # the PD wiring (the slides' K_P, K_D) tracks as well as the exact torque map, within 10 %
    pd = Run(ref, t, B.state_on_reference(ref, 0.0), wiring="pd", gains=K, rtol=1e-10, atol=1e-12)
    assert np.abs(pd.diagnostics.position_error).max() <= 1.1 * err.max()
    # The bound holds for any Hurwitz K: with the slides' (default) K too.
    sl = Run(ref, t, B.state_on_reference(ref, 0.0), rtol=1e-10, atol=1e-12)
    assert np.all(np.abs(sl.diagnostics.position_error).max(axis=0) <= B.tracking_error_bound(sl.diagnostics.psi))


# ================================================================== experiments
@pytest.mark.parametrize("name", ["ballplate-afl-circle", "ballplate-afl-figure8", "ballplate-pd-circle"])
def test_experiments_keep_the_ball_on_the_plate(name, tmp_path):
    from dynagen.course.registry import registry

    result = registry()[name].run(tmp_path)
    m = result.metrics
    assert math.isnan(m["left_plate_at_s"])
    assert m["max_ball_coordinate_m"] < MODEL.plate_limit(margin=0.0)
    assert m["floor_active_fraction"] == 0.0
    assert m["on_reference_max_error_m"] < m["error_bound_prior_m"]
    if "placed_K_max_ball_coordinate_m" in m:
        # From rest, with poles (-1..-4) the transient has died out after 10 s (e^-10): only the bound is left.
        # (The slides' default K still rings then: its slow pair decays like e^-0.17t.)
        assert m["placed_K_max_error_m"] < m["placed_K_error_bound_prior_m"]
        assert m["placed_K_max_ball_coordinate_m"] < MODEL.plate_limit(margin=0.0)
    else:
        assert m["max_error_m"] < m["error_bound_prior_m"]
    for f in result.figures:
        assert (tmp_path / f).stat().st_size > 1000


def test_runtime_imports_without_sympy_or_jinja2():
    code = ("import sys, dynagen.systems.ballplate, dynagen.course.experiments.ballplate_afl, "
            "dynagen.generated.ballplate_afl_numpy, dynagen.generated.ballplate_afl_casadi\n"
            "heavy = sorted(m for m in ('sympy', 'jinja2') if m in sys.modules)\n"
            "assert not heavy, heavy\n")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_error_gain_table_is_the_dc_gain_for_real_poles_and_its_cache_is_per_gain():
    """For real, distinct closed-loop poles every impulse response keeps one sign, so the L1 gain from psi_4
    (the chain's input) to the position is the DC gain 1 / k_1; a second call gives the same table, a caller
    writing into the table does not change the next one, and other gains give another table."""
    k = np.array([24.0, 50.0, 35.0, 10.0])  # (s + 1)(s + 2)(s + 3)(s + 4) = s^4 + 10 s^3 + 35 s^2 + 50 s + 24
    G = B.error_gain_table(k)
    assert G[0, 3] == pytest.approx(1 / 24, rel=1e-6) and G[1, 7] == pytest.approx(1 / 24, rel=1e-6)
    G[:] = 0.0
    again = B.error_gain_table(k)
    assert again[0, 3] == pytest.approx(1 / 24, rel=1e-6)
    np.testing.assert_allclose(again[0, :4], np.array([50.0, 35.0, 10.0, 1.0]) / 24, rtol=1e-6)
    assert not np.allclose(B.error_gain_table(2 * k), again)
