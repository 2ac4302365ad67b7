"""Scenario loading: typed schema, unknown keys, --set overrides."""

import pytest

from uuv_drake.errors import ScenarioError
from uuv_drake.scenarios import list_scenarios, load_scenario, scenario_from_yaml


def test_shipped_scenarios_load():
    names = list_scenarios()
    assert "hover" in names
    for name in names:
        scenario = load_scenario(name)
        assert scenario.name == name
        assert scenario.duration_s > 0


def test_unknown_key_names_key_and_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("duration_s: 1.0\ncurrent:\n  velocty_W_mps: [0, 0, 0]\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(path))
    message = str(e.value)
    assert "current.velocty_W_mps" in message
    assert str(path) in message
    assert "\n" not in message


def test_set_overrides_nested_fields():
    scenario = load_scenario("hover", ["current.velocity_W_mps=[0.1, 0.0, -0.05]", "seed=7",
                                       "plant.multibody.time_step=0.002"])
    assert scenario.current.velocity_W_mps == [0.1, 0.0, -0.05]
    assert scenario.seed == 7
    assert scenario.plant.multibody.time_step == 0.002


def test_set_unknown_key_fails():
    with pytest.raises(ScenarioError, match="unknown key 'plant.no_such_field'"):
        load_scenario("hover", ["plant.no_such_field=3"])


def test_bad_value_type_fails():
    with pytest.raises(ScenarioError):
        load_scenario("hover", ["duration_s=[1, 2]"])


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'"):
        load_scenario("nope")


def test_inline_yaml():
    scenario = scenario_from_yaml("duration_s: 2.5\nseed: 3\n")
    assert scenario.duration_s == 2.5 and scenario.seed == 3


def test_unknown_tool_model_is_a_scenario_error_naming_the_key():
    with pytest.raises(ScenarioError, match="arm.tool_model: 'no_such_tool.sdf'"):
        load_scenario("barrel_cleaning", ["arm.tool_model=no_such_tool.sdf"])
    # A file in models/ and a path both resolve.
    path = load_scenario("barrel_cleaning").arm.tool_model_path()
    assert path.name == "tool_cranked.sdf"
    scenario = load_scenario("barrel_cleaning", [f"arm.tool_model={path}"])
    assert scenario.arm.tool_model_path() == path


def test_bad_value_type_names_the_key_in_one_line():
    with pytest.raises(ScenarioError, match=r"^duration_s = \[1, 2\]: must be a number \[s\]$"):
        load_scenario("hover", ["duration_s=[1, 2]"])


def test_set_edits_an_element_of_a_default_list():
    """A list the file leaves out is its default; ``--set key.i=value`` edits one element."""
    scenario = load_scenario("hover", ["vehicle.initial_position_W_m.2=-0.2"])
    assert scenario.vehicle.initial_position_W_m == [0.0, 0.0, -0.2]
    with pytest.raises(ScenarioError, match="index 3 is past the end of "
                                            "vehicle.initial_position_W_m"):
        load_scenario("hover", ["vehicle.initial_position_W_m.3=1"])


def test_inline_yaml_is_validated():
    with pytest.raises(ScenarioError, match=r"^camera.width_px = 0: must be > 0 \[px\]$"):
        scenario_from_yaml("camera: {width_px: 0}\n")
