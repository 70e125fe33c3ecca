"""Paths: the numpy grid replay of a path's graph against CasADi's own virtual machine, and exact derivatives
against finite differences."""

import casadi
import numpy as np
import pytest

from dynagen import trajectories as tj
from dynagen.course import slides
from dynagen.identification import FourierTrajectory


def _vm(path, t, order):
    """The path on ``t`` through CasADi's virtual machine, point by point (the reference route)."""
    fn = path.function(order)
    return [np.array([np.asarray(fn(tk)[k]).ravel() for tk in t]) for k in range(order + 1)]


PATHS = {
    "sinusoids": lambda: tj.sinusoids([0.1, -0.2], [[(0.1, 1.3, 0.2), (0.02, 7.0, 1.0)], []]),
    "circle": lambda: tj.circle(0.05, 0.7, center=(0.01, 0.02, -0.3)),
    "lissajous": lambda: tj.lissajous([0.1, 0.05], [1.0, 2.0]),
    "quintic": lambda: tj.quintic([0.0, 0.0, -0.3], [0.05, -0.02, -0.35], 1.5),
    "step": lambda: tj.step([0.02, 0.0, -0.32]),
    "constant": lambda: tj.constant([1.0, 2.0]),
    "slide figure-eight": slides.slide_figure_eight,
    "slide circle": lambda: slides.slide_circle(-0.3),
    "figure-eight reference": slides.figure_eight_reference,
    "fourier": lambda: FourierTrajectory.from_free(2.0, [0.3, -0.1], [[0.1, 0.0], [0.0, 0.02], [0.05, -0.03],
                                                                      [0.02, 0.01]]).path(),
}


@pytest.mark.parametrize("name", sorted(PATHS))
def test_grid_replay_is_the_virtual_machine(name):
    path = PATHS[name]()
    # Inside and outside the quintic's move, across its ends (where fmin/fmax switch).
    t = np.concatenate([np.linspace(-0.5, 3.0, 71), [0.0, 1.5, 2.0]])
    got = path.evaluate(t, 3)
    assert path._fns[("grid", 3)] is not None, "every constructor's graph should replay on the grid"
    for k, (a, b) in enumerate(zip(got, _vm(path, t, 3))):
        assert a.shape == (t.size, path.size)
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14 * max(1.0, np.abs(b).max()),
                                   err_msg=f"{name}: derivative {k}")


def test_every_replayed_operation_matches_casadi():
    """Each operation of the replay on a grid through its domain edges (zero, negatives, beyond one)."""
    t = casadi.SX.sym("t")
    x = np.concatenate([np.linspace(-3.0, 3.0, 61), [0.0, -0.0, 1.0, -1.0, 0.5]])
    a, b = casadi.sin(3 * t) + 0.2, t / 2  # a second argument that differs from the first
    exprs = {
        casadi.OP_ADD: a + b, casadi.OP_SUB: a - b, casadi.OP_MUL: a * b, casadi.OP_DIV: a / b,
        casadi.OP_NEG: -a, casadi.OP_INV: casadi.SX.unary(casadi.OP_INV, a), casadi.OP_SQ: a ** 2,
        casadi.OP_SQRT: casadi.sqrt(a), casadi.OP_POW: a ** b, casadi.OP_CONSTPOW: a ** 2.5,
        casadi.OP_EXP: casadi.exp(a), casadi.OP_LOG: casadi.log(a), casadi.OP_EXPM1: casadi.expm1(a),
        casadi.OP_LOG1P: casadi.log1p(a), casadi.OP_SIN: casadi.sin(a), casadi.OP_COS: casadi.cos(a),
        casadi.OP_TAN: casadi.tan(a), casadi.OP_ASIN: casadi.asin(a), casadi.OP_ACOS: casadi.acos(a),
        casadi.OP_ATAN: casadi.atan(a), casadi.OP_ATAN2: casadi.atan2(a, b), casadi.OP_SINH: casadi.sinh(a),
        casadi.OP_COSH: casadi.cosh(a), casadi.OP_TANH: casadi.tanh(a), casadi.OP_ASINH: casadi.asinh(a),
        casadi.OP_ACOSH: casadi.acosh(b), casadi.OP_ATANH: casadi.atanh(a), casadi.OP_FABS: casadi.fabs(a),
        casadi.OP_SIGN: casadi.sign(t), casadi.OP_COPYSIGN: casadi.copysign(a, b), casadi.OP_FMIN: casadi.fmin(a, b),
        casadi.OP_FMAX: casadi.fmax(a, b), casadi.OP_FMOD: casadi.fmod(a, b), casadi.OP_HYPOT: casadi.hypot(a, b),
        casadi.OP_FLOOR: casadi.floor(b), casadi.OP_CEIL: casadi.ceil(b), casadi.OP_LT: a < b, casadi.OP_LE: a <= b,
        casadi.OP_EQ: casadi.floor(b) == casadi.ceil(b), casadi.OP_NE: a != b, casadi.OP_NOT: casadi.logic_not(t),
        casadi.OP_AND: casadi.logic_and(a > 0, b > 0), casadi.OP_OR: casadi.logic_or(a > 0, b > 0),
        casadi.OP_IF_ELSE_ZERO: casadi.if_else(a > 0, b, 0),
    }
    assert set(exprs) == set(tj._GRID_OPS), "a replayed operation without its check"
    for op, e in exprs.items():
        fn = casadi.Function("f", [t], [e])
        used = {fn.instruction_id(k) for k in range(fn.n_instructions())}
        assert op in used, f"operation {op} not exercised"
        prog = tj._GridProgram.of(fn)
        assert prog is not None
        (got,) = prog(x)
        want = np.array([float(fn(v)) for v in x])
        # numpy's vectorised transcendental functions are within 4 ulp of the C library's, which CasADi calls.
        np.testing.assert_allclose(got[:, 0], want, rtol=1e-14, atol=1e-300, equal_nan=True, err_msg=f"op {op}")


def test_an_operation_the_replay_does_not_know_falls_back_to_casadi():
    path = tj.Path("erf", lambda t: casadi.vertcat(casadi.erf(t), t))
    t = np.linspace(-1, 1, 11)
    got = path.evaluate(t, 1)
    assert path._fns[("grid", 1)] is None
    for a, b in zip(got, _vm(path, t, 1)):
        np.testing.assert_allclose(a, b, rtol=1e-15)


def test_structural_zeros_stay_zero_and_constants_fill_the_grid():
    (p, dp, ddp) = tj.constant([1.0, 2.0]).evaluate(np.linspace(0, 1, 5), 2)
    np.testing.assert_array_equal(p, np.tile([1.0, 2.0], (5, 1)))
    np.testing.assert_array_equal(dp, np.zeros((5, 2)))
    np.testing.assert_array_equal(ddp, np.zeros((5, 2)))


@pytest.mark.parametrize("name", ["slide figure-eight", "circle", "fourier"])
def test_derivatives_are_those_of_the_position(name):
    """Central differences of each derivative give the next one (an independent route to the AD)."""
    path = PATHS[name]()
    t = np.linspace(0.1, 2.0, 40)
    h = 1e-5
    lo, mid, hi = path.evaluate(t - h, 3), path.evaluate(t, 3), path.evaluate(t + h, 3)
    for k in range(3):
        fd = (hi[k] - lo[k]) / (2 * h)
        np.testing.assert_allclose(fd, mid[k + 1], rtol=1e-6, atol=1e-7 * max(1.0, np.abs(mid[k + 1]).max()))
