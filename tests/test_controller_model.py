"""The controllers' own model: drawn errors, and that only the controllers see them."""

import dataclasses

import numpy as np
import pytest

from uuv_drake.control.controller_model import KINDS, ControllerModel, ControllerModelConfig
from uuv_drake.plant.drives import ARM_JOINT_NAMES, JointDrivesConfig

ELEMENTS = {kind: [f"{kind}_{i}" for i in range(4)] for kind in KINDS}


def _config(**changes) -> ControllerModelConfig:
    return dataclasses.replace(ControllerModelConfig(**{kind: 0.1 for kind in KINDS}),
                               **changes)


def test_uniform_draws_are_the_seeds_and_inside_the_bounds():
    a = ControllerModel.draw(_config(), 4, ELEMENTS, [0.1, 0, 0])
    b = ControllerModel.draw(_config(), 4, ELEMENTS, [0.1, 0, 0])
    c = ControllerModel.draw(_config(), 5, ELEMENTS, [0.1, 0, 0])
    assert a.errors == b.errors
    assert a.errors != c.errors
    values = np.array([e for kind in KINDS for e in a.errors[kind].values()])
    assert np.all(np.abs(values) <= 0.1)
    assert values.std() > 0.02  # drawn, not all at one value


def test_each_kind_has_its_own_stream():
    a = ControllerModel.draw(_config(), 4, ELEMENTS, np.zeros(3))
    b = ControllerModel.draw(_config(link_mass=0.3), 4, ELEMENTS, np.zeros(3))
    for kind in KINDS:
        if kind != "link_mass":
            assert a.errors[kind] == b.errors[kind]
    ratio = np.array(list(b.errors["link_mass"].values())) / np.array(
        list(a.errors["link_mass"].values()))
    np.testing.assert_allclose(ratio, 3.0)  # the same uniform draws, scaled


@pytest.mark.parametrize(("draw", "sign"), [("plus", 1.0), ("minus", -1.0)])
def test_fixed_signs_and_scale(draw, sign):
    model = ControllerModel.draw(_config(draw=draw, scale=2.0), 0,
                                 ELEMENTS, np.zeros(3))
    for kind in KINDS:
        np.testing.assert_allclose(list(model.errors[kind].values()), sign * 0.2)
    zero = ControllerModel.draw(_config(scale=0.0), 0, ELEMENTS,
                                np.zeros(3))
    assert all(e == 0.0 for kind in KINDS for e in zero.errors[kind].values())


def test_current_unknown_unless_a_sensor_gives_it():
    config = _config()
    assert np.all(ControllerModel.draw(config, 0, ELEMENTS, [0.1, 0.2, 0]).current_W_mps == 0)
    known = dataclasses.replace(config, current_known=True)
    np.testing.assert_array_equal(
        ControllerModel.draw(known, 0, ELEMENTS, [0.1, 0.2, 0]).current_W_mps, [0.1, 0.2, 0])


def test_believed_drives_scale_friction_and_rotor_inertia_only():
    names = {"joint_viscous_friction": list(ARM_JOINT_NAMES),
             "joint_coulomb_friction": list(ARM_JOINT_NAMES),
             "rotor_inertia": list(ARM_JOINT_NAMES)}
    model = ControllerModel.draw(_config(draw="plus"), 0, names, np.zeros(3))
    true = JointDrivesConfig()
    believed = model.drives(true)
    np.testing.assert_allclose(believed.coulomb_friction_Nm,
                               1.1 * np.asarray(true.coulomb_friction_Nm))
    np.testing.assert_allclose(believed.viscous_friction_Nms,
                               1.1 * np.asarray(true.viscous_friction_Nms))
    np.testing.assert_allclose(believed.reflected_inertia_kgm2(),
                               1.1 * true.reflected_inertia_kgm2())
    assert believed.gear_ratio == true.gear_ratio
    assert true.coulomb_friction_Nm == JointDrivesConfig().coulomb_friction_Nm


def test_believed_inertias_live_in_a_context_not_in_the_plant():
    from uuv_drake.plant.arm_model import make_arm_model

    arm = make_arm_model()
    plant = arm.plant
    link = plant.GetBodyByName("puma_link_3")
    names = {"link_mass": ["puma_link_3"], "link_center_of_mass": ["puma_link_3"]}
    model = ControllerModel.draw(_config(draw="minus"), 0, names, np.zeros(3))
    context = model.believed_context(plant)
    assert link.get_mass(context) == pytest.approx(0.9 * link.default_mass())
    np.testing.assert_allclose(link.CalcCenterOfMassInBodyFrame(context),
                               0.9 * link.default_com(), atol=1e-12)
    fresh = plant.CreateDefaultContext()
    assert link.get_mass(fresh) == link.default_mass()
    other = plant.GetBodyByName("puma_link_2")
    assert other.get_mass(context) == other.default_mass()


def test_believed_hydro_model_leaves_the_plants_alone():
    from uuv_drake.plant.hydro_config import HydroBodyParameters, HydrodynamicModel

    body = HydroBodyParameters("b", "m", 0.01, np.zeros(3), np.eye(6), np.ones(6), np.ones(6),
                               fold_mass_kg=1.0, fold_inertia_kgm2=np.eye(3))
    true = HydrodynamicModel(1025.0, [body])
    names = {kind: ["b"] for kind in ("buoyancy_volume", "added_mass", "linear_drag",
                                      "quadratic_drag")}
    believed = ControllerModel.draw(_config(draw="plus"), 0, names, np.zeros(3)).hydro_model(true)
    (b,) = believed.bodies
    assert b.volume_m3 == pytest.approx(0.011)
    np.testing.assert_allclose(b.added_mass, 1.1 * np.eye(6))
    np.testing.assert_allclose(b.linear_damping, 1.1)
    np.testing.assert_allclose(b.quadratic_damping, 1.1)
    assert b.fold_mass_kg == 1.0  # the welded fold-in bodies are the plant's
    assert true.bodies[0].volume_m3 == 0.01
    np.testing.assert_array_equal(true.bodies[0].added_mass, np.eye(6))
