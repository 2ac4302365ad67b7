"""Every bad scenario value is refused before anything is simulated (issue 17).

The schema (uuv_drake/schema.py) declares each field's type, unit and range next to
the field; these tests check that the declarations cover the whole Scenario tree,
that the cases of the issue are one-line ScenarioErrors naming the key, that a fuzz
of ``--set`` overrides over every field is, and that unusual values warn.
"""

import math
import warnings

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uuv_drake import cli, schema
from uuv_drake.errors import InputDataError, ScenarioError, ScenarioWarning
from uuv_drake.scenarios import (
    DIAGRAMS_DIR,
    Scenario,
    list_scenarios,
    load_scenario,
    scenario_from_yaml,
    with_overrides,
)


def _refused(name_or_path: str, overrides=()) -> str:
    """The one-line message of the ScenarioError that loading raises."""
    with pytest.raises(ScenarioError) as e:
        load_scenario(name_or_path, list(overrides))
    message = str(e.value)
    assert "\n" not in message and message.strip() == message, repr(message)
    return message


def _scenario_warnings(load) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load()
    return [str(w.message) for w in caught if issubclass(w.category, ScenarioWarning)]


# ---------------------------------------------------------------- the declarations


def test_every_field_of_the_scenario_tree_is_declared():
    """Each field, recursively (list items included), has a spec; numbers a unit; lists
    a length. A new field without ``param(...)`` fails here."""
    assert schema.undeclared(Scenario) == []
    keys = [key for key, _, _ in schema.walk(Scenario)]
    assert len(keys) > 200
    assert "plant.multibody.time_step" in keys  # Drake's config, declared where used
    assert "identification.check_period_s" in keys
    assert "objects.0.dents.0.depth_m" in keys


def test_algorithm_constants_are_not_scenario_fields():
    """A scenario describes the experiment; the constants of the algorithms are Python
    parameters, not keys: the identifier's (``IdentifierParams``), the camera model's
    (``StereoCameraParams``), the rehearsal's (``TransitPlanner``), the arc-length
    tables' (``SmoothPath``); the barrel paths lie on the identifier's barrel model."""
    keys = {key for key, _, _ in schema.walk(Scenario)}
    for key in ("identification.registration", "identification.verification",
                "identification.model", "identification.edge_filter_jump_fraction",
                "camera.matching_window_px", "camera.clipping_far_m",
                "trajectory.rehearsal_sample_m", "trajectory.friction_feedforward_speed_mps",
                "paths.0.table_resolution_m", "paths.0.barrel_radius_m",
                "arm_controller.ik_damping", "force_estimator.max_damping",
                "force_pid.idle_hold_s", "force_pid.sliding_ratio_low",
                "navigation_filter.update_offset_s", "stabiliser.allocation.regularisation",
                "hydrodynamics.added_mass_extrapolation", "arm.hold_kp_Nm_per_rad"):
        assert key not in keys


def test_derived_and_unadopted_fields_are_gone():
    """One source for each value: the tip's radius and contact point come from the tool's
    SDF, the expected friction coefficient is the force loop's prior; switches nobody
    runs (and an option measured and not adopted) are not fields."""
    keys = {key for key, _, _ in schema.walk(Scenario)}
    for key in ("trajectory.tool_tip_radius_m", "force_estimator.p_GP_contact_m",
                "trajectory.friction_feedforward_coefficient", "force_pid.enabled",
                "force_estimator.enabled", "drives.enabled",
                "navigation_filter.feed_arm_controller", "trajectory.pause_run_on_force_loss"):
        assert key not in keys
    assert Scenario().arm.tool_tip_radius_m() == 0.025  # models/tool.sdf's tip sphere
    assert "identification.registration" in _refused(
        "barrel_identification", ["identification.registration.seed=1"])


def test_the_declarations_leave_the_defaults_alone():
    """param() keeps each default (lists copied per instance, not shared)."""
    a, b = Scenario(), Scenario()
    assert a.duration_s == 10.0 and a.current.velocity_W_mps == [0.0, 0.0, 0.0]
    a.current.velocity_W_mps[0] = 1.0
    assert b.current.velocity_W_mps == [0.0, 0.0, 0.0]
    assert math.isinf(a.camera.stop_after_s)
    assert a.plant.multibody.time_step == 1e-3


@pytest.mark.parametrize("name", list_scenarios())
def test_each_shipped_scenario_loads_with_no_warning(name):
    assert _scenario_warnings(lambda: load_scenario(name)) == []


# ---------------------------------------------------------------- the cases


@pytest.mark.parametrize("override,needle", [
    ("duration_s=abc", "duration_s = 'abc': must be a number [s]"),
    ("seed=abc", "seed = 'abc': must be an integer"),
    ("current.velocity_W_mps=0.3", "current.velocity_W_mps = 0.3: must be a list of 3 numbers"),
    ("current=5", "current = 5: must be a mapping"),
    ("objects.3.kind=box", "index 3 is past the end of objects (1 item)"),
    ("paths.2.name=x", "index 2 is past the end of paths (2 items)"),
    ("duration_s=-1", "duration_s = -1: must be > 0 [s]"),
    ("duration_s=0", "duration_s = 0: must be > 0 [s]"),
    ("duration_s=nan", "duration_s = nan: must be finite and > 0 [s]"),
    ("duration_s=.inf", "duration_s = inf: must be finite"),
    ("seed=-1", "seed = -1: must be >= 0"),
    ("navigation.update_rate_hz=0", "navigation.update_rate_hz = 0: must be > 0 [Hz]"),
    ("output.publish_period_s=0", "output.publish_period_s = 0: must be > 0 [s]"),
    ("navigation.delay_s=-1", "navigation.delay_s = -1: must be >= 0 [s]"),
    ("camera.width_px=0", "camera.width_px = 0: must be > 0 [px]"),
    ("current.velocity_W_mps=[0.1, .nan, 0]", "current.velocity_W_mps.1 = nan: must be finite"),
    ("current.gauss_markov_std_mps=[nan, 0, 0]", "current.gauss_markov_std_mps.0 = nan"),
    ("navigation.position_noise_m=nan", "navigation.position_noise_m = nan: must be finite"),
    ("observer.sensor_noise_std_Nm=[0.2, 0.4, nan, 0.1, 0.1, 0.1]",
     "observer.sensor_noise_std_Nm.2 = nan"),
    ("paths.0.segment_forces_N=[60, nan, 60]", "paths.0.segment_forces_N.1 = nan"),
    ("paths.0.segment_forces_N=[-5, 90, 60]", "paths.0.segment_forces_N.0 = -5: must be >= 0 [N]"),
    ("plant.multibody.time_step=nan", "plant.multibody.time_step = nan: must be finite"),
    ("plant.multibody.time_step=0", "plant.multibody.time_step = 0: must be > 0 [s]"),
    ("arm_controller.period_s=nan", "arm_controller.period_s = nan"),
    ("current.velocity_W_mps=[0.1, 0]", "current.velocity_W_mps = [0.1, 0]: must have 3 elements"),
    ("arm.initial_q_rad=[0, 0, 0]", "arm.initial_q_rad = [0, 0, 0]: must have 6 elements"),
    ("observer.kind=kalman", "observer.kind = 'kalman': must be one of 'observer', 'sensor'"),
    ("stages=[stabiliser, sonar]", "stages.1 = 'sonar': must be one of"),
    ("plant.multibody.discrete_contact_approximation=fast",
     "plant.multibody.discrete_contact_approximation = 'fast': must be one of"),
    ("duration_s.x=1", "duration_s = 150 is a value, not a section or a list"),
    ("duration_s=[1", "the value '[1' is not valid YAML"),
])
def test_bad_values_are_one_line_errors_naming_the_key(override, needle):
    assert needle in _refused("barrel_cleaning", [override])


def test_a_bad_value_in_a_yaml_file_names_the_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("duration_s: 5.0\nnavigation:\n  update_rate_hz: 0\n")
    assert _refused(str(path)) == "navigation.update_rate_hz = 0: must be > 0 [Hz]"
    path.write_text("duration_s: 5.0\ncurrent: {velocity_W_mps: 0.3}\n")
    assert "current.velocity_W_mps = 0.3: must be a list" in _refused(str(path))


@pytest.mark.parametrize("content", [
    b"\xff\xfe\x00\x01binary\x80\x81garbage",          # not UTF-8
    b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00",    # an image renamed .yaml
    b"duration_s: 1.0\x00\x07\n",                      # UTF-8, but control characters
    b"- just\n- a list\n",                             # YAML, but no mapping
    b"current: [unclosed\n",                           # malformed YAML
])
def test_a_scenario_file_that_is_no_yaml_text_is_one_line_error(tmp_path, content):
    path = tmp_path / "garbage.yaml"
    path.write_bytes(content)
    assert str(path) in _refused(str(path))


def test_an_unreadable_scenario_file_is_one_line_error(tmp_path, monkeypatch):
    path = tmp_path / "locked.yaml"
    path.write_text("duration_s: 1.0\n")
    original = type(path).read_text

    def read_text(self, *args, **kwargs):
        if self == path:
            raise PermissionError(13, "Permission denied", str(self))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(type(path), "read_text", read_text)
    assert "cannot read it: Permission denied" in _refused(str(path))


@given(st.binary(max_size=200))
@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_any_bytes_as_a_scenario_file_load_or_are_one_line_errors(tmp_path, content):
    path = tmp_path / "fuzz.yaml"
    path.write_bytes(content)
    try:
        load_scenario(str(path))
    except ScenarioError as e:
        assert "\n" not in str(e)


def test_inline_yaml_is_checked_as_a_file_is():
    with pytest.raises(ScenarioError, match=r"^navigation.delay_s = -1: must be >= 0 \[s\]$"):
        scenario_from_yaml("navigation: {delay_s: -1}\n")
    with pytest.raises(ScenarioError, match="malformed YAML"):
        scenario_from_yaml("current: [unclosed\n")


def test_with_overrides_checks_the_variant_and_warns_only_about_what_changed():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        scenario = load_scenario("hover", ["duration_s=5000"])
    with pytest.raises(ScenarioError, match=r"stabiliser.update_rate_hz = 0: must be > 0"):
        with_overrides(scenario, ["stabiliser.update_rate_hz=0"])
    fast = "current.velocity_W_mps=[9, 0, 0]"
    messages = _scenario_warnings(lambda: with_overrides(scenario, [fast]))
    warning = "current.velocity_W_mps.0 = 9: unusually large (more than 3 [m/s] in magnitude)"
    assert messages == [warning]


def test_a_comparison_with_a_bad_override_is_refused_at_load():
    message = _refused("hover_disturbed", ['comparisons.0.set=["stabiliser.feedforward=maybe"]'])
    assert message.startswith("comparisons.0.set ('no_feedforward'): stabiliser.feedforward")
    assert "unknown key 'stabiliser.feedfwd'" in _refused(
        "hover_disturbed", ['comparisons.0.set=["stabiliser.feedfwd=false"]'])


@pytest.mark.parametrize("overrides,needle", [
    (["paths.0.segment_fractions=[1, 1]"], "must have one share per segment (3"),
    (["paths.1.name=longitudinal"], "paths.1.name = 'longitudinal': must differ from paths.0"),
    (["paths.0.kind=file", "paths.0.file=no/such.csv"], "paths.0.file = 'no/such.csv': must"),
    (["objects.0.kind=box"], "objects.0.kind = 'box': must be 'barrel'"),
    (["identification.object_name=drum"], "identification.object_name = 'drum': must be one of"),
    (["stages=[arm_control, camera, identifier]"], "must include 'stabiliser'"),
    (["camera.min_range_m=12"], "camera.min_range_m = 12: must be < camera.max_range_m = 10"),
    (["thrusters.dead_band_rps=40"], "thrusters.dead_band_rps = 40: must be <"),
    (["vehicle.initial_position_W_m=[0, 0, -3]"], "= -3: must be above plant.seabed_z_W_m"),
    (["planner.up_W=[0, 0, 0]"], "planner.up_W = [0, 0, 0]: must not be zero"),
    (["navigation_filter.enabled=false"],
     "stabiliser.disturbance_observer_bandwidth_radps = [2, 2, 2, 2, 2, 2]: needs the present"),
])
def test_fields_that_contradict_each_other_are_refused_at_load(overrides, needle):
    assert needle in _refused("barrel_cleaning", overrides)


# ---------------------------------------------------------------- warnings


@pytest.mark.parametrize("override,needle", [
    ("duration_s=10000", "duration_s = 10000: unusually large (more than 3600 [s]"),
    ("current.velocity_W_mps=[100, 0, 0]", "current.velocity_W_mps.0 = 100: unusually large"),
    ("paths.0.segment_forces_N=[0.5, 90, 60]", "paths.0.segment_forces_N.0 = 0.5: below"),
])
def test_absurd_but_valid_values_load_with_a_one_line_warning(override, needle):
    messages = _scenario_warnings(lambda: load_scenario("barrel_cleaning", [override]))
    assert len(messages) == 1 and needle in messages[0] and "\n" not in messages[0]


# ---------------------------------------------------------------- the command line


@pytest.mark.parametrize("override,needle", [
    ("duration_s=abc", "uuv-drake: error: duration_s = 'abc': must be a number [s]"),
    ("navigation.update_rate_hz=0", "uuv-drake: error: navigation.update_rate_hz = 0: must be"),
    ("current=5", "uuv-drake: error: current = 5: must be a mapping"),
    ("objects.0.kind=box", "uuv-drake: error: --set objects.0.kind: index 0 is past the end"),
])
def test_the_cli_refuses_a_bad_value_with_exit_2_and_writes_nothing(tmp_path, capsys,
                                                                      override, needle):
    out = tmp_path / "out"
    assert cli.main(["run", "hover", "--set", override, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(needle), err
    assert list(tmp_path.iterdir()) == []


def test_the_cli_prints_a_warning_and_runs(tmp_path, capsys, monkeypatch):
    ran = []

    class _Result:
        def summary(self):
            return "ran"

    monkeypatch.setattr("uuv_drake.run.run_scenario",
                        lambda scenario, out, **kwargs: ran.append(scenario) or _Result())
    assert cli.main(["run", "hover", "--duration", "10000", "--out", str(tmp_path / "o")]) == 0
    assert ran and ran[0].duration_s == 10000.0
    err = capsys.readouterr().err.strip().splitlines()
    warning = "duration_s = 10000: unusually large (more than 3600 [s] in magnitude)"
    assert err == [f"uuv-drake: warning: {warning}"]


# ---------------------------------------------------------------- preflight


def test_preflight_refuses_an_arm_start_outside_the_joint_limits():
    from uuv_drake.diagram import make_diagram
    from uuv_drake.preflight import preflight

    scenario = load_scenario("hover_open_loop", ["arm.initial_q_rad=[0, 0, 0, 0, 2.5, 0]",
                                                 "output.recording=false"])
    with pytest.raises(ScenarioError, match=r"^arm.initial_q_rad.4 = 2.5: must lie within "
                                            r"puma_joint_5's limits"):
        preflight(make_diagram(scenario), scenario)


def test_preflight_plans_the_paths_before_the_run(tmp_path):
    """The paths are planned when the object is identified (in the run) or, without the
    arm, after the run; preflight plans them on the model first (a fake scene suffices)."""
    from types import SimpleNamespace

    from uuv_drake.preflight import _check_paths_plan

    scenario = load_scenario("barrel_identification")
    scene = SimpleNamespace(object_configs={o.name: o for o in scenario.objects})
    _check_paths_plan(scene, scenario)
    coarse = load_scenario("barrel_identification", ["paths.0.point_spacing_m=0.5"])
    with pytest.raises(InputDataError, match=r"^paths \(planned on the model before the run\): "
                                             "path 'longitudinal' has 2 distinct points"):
        _check_paths_plan(scene, coarse)
    path_file = tmp_path / "path.csv"
    path_file.write_text("x,y,z\n1,2,3\n")
    with pytest.raises(InputDataError, match="lacks column"):
        _check_paths_plan(scene, load_scenario("barrel_identification", [
            "paths.0.kind=file", f"paths.0.file={path_file}"]))


# ---------------------------------------------------------------- the fuzz


def _fuzz_scenario(tmp_path_factory) -> str:
    """barrel_cleaning (objects with dents and fouling, paths) plus a comparison and a
    hydrodynamic body override, so that every key of the schema exists; as plain YAML
    (the shipped file's comments make it slow to parse)."""
    tree = yaml.safe_load((DIAGRAMS_DIR / "barrel_cleaning.yaml").read_text())
    tree["name"] = "fuzz"
    tree["comparisons"] = [{"name": "no_feedforward", "set": ["stabiliser.feedforward=false"]}]
    tree.setdefault("hydrodynamics", {})["bodies"] = [{"body_name": "puma_link_1"}]
    path = tmp_path_factory.mktemp("fuzz") / "fuzz.yaml"
    path.write_text(yaml.safe_dump(tree))
    load_scenario(str(path))
    return str(path)


@pytest.fixture(scope="module")
def fuzz_path(tmp_path_factory):
    return _fuzz_scenario(tmp_path_factory)


_LEAVES = [(key, tp, spec) for key, tp, spec in schema.walk(Scenario)]
_WRONG_FOR_NUMBER = ["abc", "'1 m'", "{a: 1}", "true", "null", "[1, [2]]"]
_WRONG_FOR_BOOL = ["maybe", "5", "1.5", "[true]", "{a: 1}", "null"]
_WRONG_FOR_STR = ["5", "1.5", "[a]", "{a: 1}", "null", "true"]
_WRONG_FOR_SECTION = ["5", "abc", "[1, 2]", "true"]


def _yaml(value) -> str:
    if isinstance(value, float) and math.isnan(value):
        return ".nan"
    if isinstance(value, float) and math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    return repr(value)


def _inside(spec: schema.Spec) -> float:
    """A value within the spec's bounds."""
    low = spec.ge if spec.ge is not None else spec.gt
    high = spec.le if spec.le is not None else spec.lt
    if low is not None and high is not None:
        return (low + high) / 2
    if low is not None:
        return low + 1.0
    return high - 1.0 if high is not None else 1.0


def _out_of_range(spec: schema.Spec, is_int: bool, draw) -> list:
    """Values that break the spec's bounds (drawn distances past them)."""
    delta = draw(st.floats(min_value=1e-3, max_value=1e6, allow_nan=False))
    step = max(1, round(delta)) if is_int else delta
    values = []
    if spec.gt is not None:
        values += [spec.gt, spec.gt - step]
    if spec.ge is not None:
        values.append(spec.ge - step)
    if spec.lt is not None:
        values += [spec.lt, spec.lt + step]
    if spec.le is not None:
        values.append(spec.le + step)
    return [int(v) if is_int else float(v) for v in values]


@st.composite
def _bad_override(draw, key, tp, spec):
    """(key as in --set, the value's YAML) of a value ``key`` must refuse."""
    spec = spec or schema.Spec()
    inner = schema.optional_inner(tp) or tp
    item = schema.list_item(inner)
    bad: list[str] = []
    if schema.is_section(inner) or (item is not None and schema.is_section(item)):
        bad += _WRONG_FOR_SECTION if item is None else ["5", "[5]", "abc"]
    elif item is not None:
        bad += ["0.3", "abc", "{a: 1}"]
        if item in (float, int):
            bad += ["[abc]", "[[1]]"]
            n = (spec.length or (max(spec.min_length or 0, 1),))[-1] or 1
            sample = [_inside(spec)] * n
            if item is float and spec.finite:
                bad.append(_yaml([*sample[:-1], draw(st.sampled_from([math.nan, math.inf]))]))
            for value in _out_of_range(spec, item is int, draw):
                bad.append(repr([*sample[:-1], value]))
            if spec.length is not None:
                wrong = draw(st.integers(0, 40).filter(lambda k: k not in spec.length))
                bad.append(repr([sample[0]] * wrong))
        elif item is str:
            bad += ["[5]", "[[a]]"]
            if spec.choices is not None:
                bad.append("[not_a_choice]")
    elif inner is bool:
        bad += _WRONG_FOR_BOOL
    elif inner is str:
        bad += _WRONG_FOR_STR
        if spec.choices is not None:
            text = draw(st.text("abcxyz_", min_size=1, max_size=12))
            bad.append(text if text not in spec.choices else "not_a_choice")
    elif inner in (float, int):
        bad += [v for v in _WRONG_FOR_NUMBER if not (v == "null" and inner is not tp)]
        if inner is int:
            bad += ["1.5", "nan"]
        else:
            non_finite = [math.nan] if not spec.finite else [math.nan, math.inf, -math.inf]
            bad.append(_yaml(draw(st.sampled_from(non_finite))))
        bad += [_yaml(v) for v in _out_of_range(spec, inner is int, draw)]
    return draw(st.sampled_from(bad))


def _expect_refused(path: str, key: str, value: str) -> None:
    with pytest.raises(ScenarioError) as e:
        load_scenario(path, [f"{key}={value}"])
    message = str(e.value)
    assert "\n" not in message, message
    assert key in message, (key, value, message)


@pytest.mark.parametrize("key,tp,spec", _LEAVES, ids=[key for key, _, _ in _LEAVES])
def test_every_field_refuses_a_value_of_the_wrong_type(fuzz_path, key, tp, spec):
    """One wrong-typed value per field, for all of them (the fuzz below samples)."""
    inner = schema.optional_inner(tp) or tp
    item = schema.list_item(inner)
    value = ("5" if schema.is_section(inner) or item is not None
             else {bool: "maybe", str: "[a]"}.get(inner, "abc"))
    _expect_refused(fuzz_path, key, value)


@given(data=st.data())
@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_fuzz_every_field_refuses_wrong_types_out_of_range_and_non_finite_values(fuzz_path,
                                                                                 data):
    key, tp, spec = data.draw(st.sampled_from(_LEAVES), label="field")
    value = data.draw(_bad_override(key, tp, spec), label="value")
    _expect_refused(fuzz_path, key, value)
