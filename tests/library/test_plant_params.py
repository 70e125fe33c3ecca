"""One owner of the parameters: a plant holds its model and reads the parameters from it; with_params on either
validates once, through the generated check_params; no controller keeps a copy of them."""

from __future__ import annotations

import dataclasses

import casadi
import numpy as np
import pytest

from dynagen.course.slides import circle_reference
from dynagen.model import Model
from dynagen.simulate import Plant, as_plant, simulate, track
from dynagen.systems.ballplate import BallPlate, BallPlateAFL, ReferenceOffPlate, afl_metrics
from dynagen.systems.delta import DeltaRobot


@pytest.fixture
def check_calls(monkeypatch):
    """Count the calls of the generated ballplate check_params (the one validation path)."""
    module = BallPlate().numpy
    calls = []
    original = module.check_params

    def counting(params):
        calls.append(np.array(params, dtype=float))
        return original(params)

    monkeypatch.setattr(module, "check_params", counting)
    return calls


def test_a_plant_reads_its_parameters_from_the_model_it_holds(check_calls):
    model = BallPlate(m=0.02)
    check_calls.clear()
    for plant in (model.plant(), Plant.from_model(model), as_plant(model),
                  model.plant("forward_dynamics_accel")):
        assert plant.model is model and plant.params is model.params
    assert check_calls == [], "a plant built from a model validates nothing again"
    with pytest.raises(ValueError, match="read-only"):
        model.plant().params[0] = 1.0


def test_with_params_on_a_plant_changes_the_model_it_holds_and_validates_once(check_calls):
    plant = BallPlate().plant()
    check_calls.clear()
    heavier = plant.with_params(m=0.02, l_p=0.8)
    assert len(check_calls) == 1, "validated once, by the model"
    assert isinstance(heavier.model, BallPlate) and heavier.params is heavier.model.params
    assert (heavier.model.param("m"), heavier.model.param("l_p")) == (0.02, 0.8)
    assert (plant.model.param("m"), plant.model.param("l_p")) == (0.0109, 0.6), "the original is left as it was"
    assert heavier.f_casadi is plant.f_casadi and heavier.dynamics == plant.dynamics
    # The same physics as a plant built from a model made with those parameters in the first place.
    x0, t = [0.05, -0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], np.linspace(0.0, 1.0, 21)
    a = simulate(heavier, x0, t, rtol=1e-10, atol=1e-12)
    b = simulate(BallPlate(m=0.02, l_p=0.8).plant(), x0, t, rtol=1e-10, atol=1e-12)
    c = simulate(plant, x0, t, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(a.x, b.x)
    assert np.abs(a.x - c.x).max() > 1e-4, "the heavier ball moves otherwise"
    check_calls.clear()
    replaced = plant.with_params(np.asarray(heavier.params))
    assert len(check_calls) == 1 and np.array_equal(replaced.params, heavier.params)


def test_a_bad_value_is_refused_with_the_name_and_the_allowed_range():
    plant = BallPlate().plant()
    with pytest.raises(ValueError, match=r"parameter m must be > 0 \[kg\], got -0\.01"):
        plant.with_params(m=-0.01)
    with pytest.raises(ValueError, match=r"parameter I_p must be > 0 \[kg m\^2\], got 0\.0"):
        dataclasses.replace(plant, params=np.r_[plant.params[:3], 0.0, plant.params[4:]])
    with pytest.raises(ValueError, match=r"ballplate takes one parameter vector of 6 entries"):
        plant.with_params(np.ones(5))
    with pytest.raises(KeyError, match=r"no parameter 'mass'; parameters are \('m', 'r', 'I_b', 'I_p', 'l_p', 'g'\)"):
        plant.with_params(mass=1.0)
    assert plant.model.param("m") == 0.0109


def test_a_vector_given_beside_the_model_becomes_the_models():
    model = BallPlate()
    p = np.array(model.params)
    p[model.index("m")] = 0.03
    plant = Plant(model.name, 8, 2, model.numpy.forward_dynamics, model.casadi.forward_dynamics, p, model=model)
    assert plant.model is not model and isinstance(plant.model, BallPlate)
    assert plant.params is plant.model.params and plant.model.param("m") == 0.03
    assert model.param("m") == 0.0109
    same = dataclasses.replace(model.plant(), params=np.array(model.params))
    assert same.model is model, "the model's own values: no model is rebuilt"


def test_a_plant_without_a_model_keeps_its_own_vector():
    x, u, p = casadi.SX.sym("x", 2), casadi.SX.sym("u", 1), casadi.SX.sym("p", 1)
    f = casadi.Function("osc", [x, u, p], [casadi.vertcat(x[1], -p[0] * x[0] + u[0])])
    plant = Plant("osc", 2, 1, None, f, np.array([4.0]))
    stiffer = plant.with_params([9.0])
    assert stiffer.params.tolist() == [9.0] and plant.params.tolist() == [4.0]
    t = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(simulate(stiffer, [1.0, 0.0], t, rtol=1e-11, atol=1e-13).x[:, 0], np.cos(3 * t),
                               atol=1e-8)
    with pytest.raises(TypeError, match=r"built without a model, so it has no parameter names to change \['k'\]"):
        plant.with_params(k=9.0)
    with pytest.raises(ValueError, match="has no model, so it needs its parameter vector"):
        Plant("osc", 2, 1, None, f)


def test_the_output_map_uses_the_parameters_of_the_model_the_plant_holds():
    """The Delta's output is its forward kinematics, which depends on the link lengths."""
    longer = DeltaRobot().plant().with_params(l_B=0.45)
    x = np.zeros((1, 6))
    np.testing.assert_array_equal(longer.output(x), DeltaRobot(l_B=0.45).output(x))
    assert not np.allclose(longer.output(x), DeltaRobot().output(x))


def test_the_afl_law_keeps_no_copy_and_reads_the_plate_from_the_plant():
    ctrl = BallPlateAFL(circle_reference(radius=0.3, period=10.0))  # believes Table 2: l_p = 0.6 m
    assert not any(isinstance(v, np.ndarray) and v.shape == ctrl.model.params.shape for v in vars(ctrl).values())
    t = np.linspace(0.0, 10.0, 101)
    # |x| reaches 0.3 m: beyond 0.6/2 - r - margin = 0.27 m on Table 2's plate, inside 0.37 m on a 0.8 m one.
    with pytest.raises(ReferenceOffPlate, match="beyond the limit"):
        ctrl.check_tracking(t, BallPlate().plant())
    wide = BallPlate(l_p=0.8).plant()
    ctrl.check_tracking(t, wide)
    bare = Plant("plate", 8, 2, wide.f_numpy, wide.f_casadi, np.array(wide.params))
    with pytest.raises(TypeError, match="has no plate of its own .* build it as BallPlate"):
        ctrl.check_tracking(t, bare)
    small = BallPlateAFL(circle_reference(), model=BallPlate(m=0.02))
    run = track(wide, small, np.linspace(0.0, 1.0, 11))
    limit = afl_metrics(wide, small, run)["plate_limit_m"]
    assert limit == pytest.approx(0.8 / 2 - 0.01), "the plant's plate, not the one the law believes"


def test_a_plain_model_validates_once_too(check_calls):
    model = Model("ballplate")
    check_calls.clear()
    model.with_params(m=0.02)
    assert len(check_calls) == 1
