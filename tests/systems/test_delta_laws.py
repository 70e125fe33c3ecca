"""The Delta's laws are the generic laws of dynagen.laws on the Delta's model, with its reference and the slides' forms.

* one implementation: no Delta law defines its own ``symbolic``; a generic law built on the Delta's model and
  a checked JointReference gives the Delta law's torque, bit for bit;
* the Slotine-Li regressor the generic law would build from the Delta's ``regressor`` (polarization) agrees
  with the generated ``reference_regressor`` the Delta's adaptive law uses: two routes to
  ``Y pi = M q''_r + C q'_r + G``;
* bad gains are refused naming the argument the Delta's law takes (R, not the generic weight).
"""

from __future__ import annotations

import casadi
import numpy as np
import pytest

from dynagen import laws
from dynagen.course.slides import slide_figure_eight
from dynagen.systems import delta as dc

ROBOT = dc.DeltaRobot()
REF = dc.JointReference(slide_figure_eight(), 1.0, ROBOT)
PAIRS = [(dc.PDGravity, laws.PDGravity), (dc.ComputedTorque, laws.ComputedTorque),
         (dc.Backstepping, laws.Backstepping), (dc.AdaptiveBackstepping, laws.SlotineLi)]


@pytest.mark.parametrize("delta_law, generic", PAIRS)
def test_each_delta_law_is_its_generic_law(delta_law, generic):
    assert issubclass(delta_law, generic) and issubclass(delta_law, dc.DeltaController)
    assert "symbolic" not in vars(delta_law)


def _states(rng, n=20):
    t = rng.uniform(0.0, 1.0, n)
    qd, dqd, _ = REF.joint(t)
    x = np.concatenate([qd + rng.normal(0, 0.03, qd.shape), dqd + rng.normal(0, 0.3, dqd.shape)], 1)
    return t, x


def test_the_generic_laws_on_the_delta_give_the_delta_laws_torques(rng):
    wrong = ROBOT.with_params(m_n=1.2 * ROBOT.param("m_n"))
    pi0 = 0.7 * ROBOT.numpy.dynamic_parameters(ROBOT.params)
    built = [
        (dc.PDGravity(REF), laws.PDGravity(ROBOT, REF, 1500.0, 60.0)),
        (dc.ComputedTorque(REF, model=wrong), laws.ComputedTorque(wrong, REF, 500.0, 100.0)),
        (dc.ComputedTorque(REF, form="slides"), laws.ComputedTorque(ROBOT, REF, 500.0, 100.0, form="slides")),
        (dc.Backstepping(REF), laws.Backstepping(ROBOT, REF, 50.0, 400.0)),
        (dc.AdaptiveBackstepping(REF, R=30.0, pi0=pi0),
         laws.SlotineLi(ROBOT, REF, 50.0, 400.0, weight=30.0, theta0=pi0, form="backstepping")),
    ]
    t, x = _states(rng)
    for a, b in built:
        assert a.name == b.name and a.nz == b.nz
        z = a.initial_state()
        np.testing.assert_array_equal(z, b.initial_state())
        for tk, xk in zip(t, x):
            np.testing.assert_array_equal(a.output(tk, xk, z), b.output(tk, xk, z))
            np.testing.assert_array_equal(a.state_derivative(tk, xk, z), b.state_derivative(tk, xk, z))


def test_polarizing_the_delta_regressor_gives_its_generated_slotine_li_regressor(rng):
    q, dq, dqr, ddqr = (casadi.SX.sym(k, 3) for k in ("q", "dq", "dqr", "ddqr"))
    P = casadi.DM(ROBOT.params)
    Y = laws.slotine_li_regressor(lambda v, a: ROBOT.casadi.regressor(q, v, a, P), dq, dqr, ddqr)
    polarized = casadi.Function("Y", [q, dq, dqr, ddqr], [Y])
    t, x = _states(rng, 50)
    vr, ar = rng.normal(0, 0.5, (50, 3)), rng.normal(0, 5.0, (50, 3))  # q'_r [rad/s], q''_r [rad/s^2]
    generated = ROBOT.numpy.reference_regressor(x[:, :3], x[:, 3:], vr, ar, ROBOT.params)
    for k in range(50):
        got = np.asarray(polarized(x[k, :3], x[k, 3:], vr[k], ar[k]))
        np.testing.assert_allclose(got, generated[k], rtol=0, atol=1e-12 * np.abs(generated[k]).max())


@pytest.mark.parametrize("make, name", [
    (lambda g: dc.PDGravity(REF, kp=g), "kp"),
    (lambda g: dc.ComputedTorque(REF, kd=g), "kd"),
    (lambda g: dc.Backstepping(REF, lam=g), "lam"),
    (lambda g: dc.AdaptiveBackstepping(REF, R=g), "R"),
])
def test_a_delta_law_refuses_a_bad_gain_under_its_own_name(make, name):
    with pytest.raises(laws.GainError, match=f"^{name} must be symmetric") as err:
        make(np.triu(np.full((3, 3), 1.0)) + 10 * np.eye(3))
    assert err.value.gain == name
    with pytest.raises(laws.GainError, match=f"^{name} must be positive definite") as err:
        make(-1.0)
    assert err.value.gain == name
