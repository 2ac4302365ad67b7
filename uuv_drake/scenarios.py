"""Scenario schemas and loading.

A scenario is one YAML file in ``diagrams/`` (or any path) loaded into the
``Scenario`` dataclass with Drake's ``yaml_load_typed``. Each stage owns the
dataclass of its own parameters in its own module; this module composes them.

Overrides (``uuv-drake run NAME --set a.b=value``) are applied to the YAML tree
before the typed load, so they are checked exactly like the file: an unknown
key is an error naming the key (as a dotted path) and the file.

Every field declares its type, unit and valid range next to it (``param`` of
:mod:`uuv_drake.schema`); loading checks them all, then the fields against each
other (:func:`_check_consistency`), so that a bad value is a one-line
``ScenarioError`` (``navigation.update_rate_hz = 0: must be > 0 [Hz]``) before
anything is built, and an unusual one a ``ScenarioWarning``. Checks that need the
built diagram are :func:`uuv_drake.preflight.preflight`'s.
"""

# ruff: noqa: RUF009 (param() and section() of uuv_drake.schema return dataclasses.field();
# pyproject's flake8-bugbear.extend-immutable-calls should name them, then this goes)



import copy
import dataclasses
import typing
import warnings
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from uuv_drake.control.arm_controller import ArmControllerConfig
from uuv_drake.control.controller_model import ControllerModelConfig
from uuv_drake.control.force_estimator import ForceEstimatorConfig
from uuv_drake.control.force_pid import ForcePidConfig
from uuv_drake.control.navigation import NavigationConfig
from uuv_drake.control.navigation_filter import NavigationFilterConfig
from uuv_drake.control.safety import SafetyConfig
from uuv_drake.control.stabiliser import StabiliserConfig
from uuv_drake.control.torque_observer import TorqueObserverConfig
from uuv_drake.errors import ScenarioError, ScenarioWarning
from uuv_drake.perception.camera import StereoCameraConfig
from uuv_drake.perception.identifier import IdentificationConfig
from uuv_drake.planning.paths import PathConfig
from uuv_drake.planning.planner import PlannerConfig
from uuv_drake.planning.trajectory import TrajectoryConfig
from uuv_drake.plant.disturbance import DisturbanceConfig
from uuv_drake.plant.drives import JointDrivesConfig
from uuv_drake.plant.hydro_config import CurrentConfig, HydrodynamicsConfig
from uuv_drake.plant.scene import ArmConfig, ObjectConfig, PlantConfig, VehicleConfig
from uuv_drake.plant.thrusters import ThrusterConfig
from uuv_drake.resources import DIAGRAMS_DIR
from uuv_drake.schema import (
    check_tree,
    fail,
    field_types,
    is_section,
    list_item,
    optional_inner,
    param,
    section,
    show,
    validate,
)

KNOWN_STAGES = ("stabiliser", "camera", "identifier", "arm_control", "disturbance")
"""The stages a scenario may put in the loop (the plant, hydrodynamics and thrusters are
always there)."""

@dataclasses.dataclass
class OutputConfig:
    """What a run writes besides metrics.json."""

    recording: bool = param(True)
    """Write recording.html (Meshcat StaticHtml replay)."""
    plots: bool = param(True)
    diagram_svg: bool = param(True)
    publish_period_s: float = param(0.04, "s", gt=0)
    """Meshcat recording frame period [s]."""
    log_period_s: float = param(0.01, "s", gt=0)
    """Period of the signal logs used for plots and metrics [s]."""
    transient_s: float = param(0.0, "s", ge=0)
    """Vehicle metrics are taken over t >= transient_s (after start-up transients) [s]."""
    settle_band_fraction: float = param(0.02, "", gt=0, lt=1)
    """A force segment has settled once |normal − setpoint| stays within this fraction of
    the setpoint to the segment's end; its statistics exclude the time before."""


@dataclasses.dataclass
class Comparison:
    """A variant of the scenario run after it, e.g. ``{name: no_feedforward,
    set: ["stabiliser.feedforward=false"]}``."""

    name: str = param("")
    """Its key under ``comparisons`` in metrics.json (not empty, unique)."""
    set: list[str] = param([], min_length=0)
    """``--set``-style overrides, ``key=value``; checked when the scenario is loaded."""


@dataclasses.dataclass
class Scenario:
    """One runnable experiment: the plant, the stages in the loop, and the run."""

    name: str = param("")
    description: str = param("")
    seed: int = param(0, "", ge=0, le=2**31 - 1)
    """Seeds every random draw of the run (noise, currents, start orientations)."""
    duration_s: float = param(10.0, "s", gt=0, warn_above=3600.0)
    """Simulated time [s]."""
    stages: list[str] = param([], choices=KNOWN_STAGES, min_length=0)
    """Which stages are in the loop: any of stabiliser, camera, identifier, arm_control
    (path planner, trajectory, drives, observer, estimator, force PID, arm controller),
    disturbance; the plant, hydrodynamics and thrusters are always there."""
    plant: PlantConfig = section(PlantConfig)
    vehicle: VehicleConfig = section(VehicleConfig)
    arm: ArmConfig = section(ArmConfig)
    objects: list[ObjectConfig] = section(list, min_length=0)
    hydrodynamics: HydrodynamicsConfig = section(HydrodynamicsConfig)
    current: CurrentConfig = section(CurrentConfig)
    thrusters: ThrusterConfig = section(ThrusterConfig)
    camera: StereoCameraConfig = section(StereoCameraConfig)
    identification: IdentificationConfig = section(IdentificationConfig)
    paths: list[PathConfig] = section(list, min_length=0)
    planner: PlannerConfig = section(PlannerConfig)
    trajectory: TrajectoryConfig = section(TrajectoryConfig)
    navigation: NavigationConfig = section(NavigationConfig)
    navigation_filter: NavigationFilterConfig = section(NavigationFilterConfig)
    stabiliser: StabiliserConfig = section(StabiliserConfig)
    drives: JointDrivesConfig = section(JointDrivesConfig)
    observer: TorqueObserverConfig = section(TorqueObserverConfig)
    force_estimator: ForceEstimatorConfig = section(ForceEstimatorConfig)
    force_pid: ForcePidConfig = section(ForcePidConfig)
    arm_controller: ArmControllerConfig = section(ArmControllerConfig)
    safety: SafetyConfig = section(SafetyConfig)
    """When the contact work is aborted to a retract (lost contact, over-force, a failed
    thruster)."""
    controller_model: ControllerModelConfig = section(ControllerModelConfig)
    """The parameters the controllers believe: relative errors from the plant's."""
    disturbance: DisturbanceConfig = section(DisturbanceConfig)
    output: OutputConfig = section(OutputConfig)
    comparisons: list[Comparison] = section(list, min_length=0)
    """Extra runs of the same scenario with overrides (e.g. feed-forward off); their
    metrics go under ``comparisons.<name>`` in metrics.json."""


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package (``diagrams/``)."""
    return sorted(p.stem for p in DIAGRAMS_DIR.glob("*.yaml"))


def resolve_scenario_path(name_or_path: str) -> Path:
    """A scenario name (``hover``) or a path to a YAML file -> the file.

    A path is a name ending ``.yaml``/``.yml`` or an existing file; anything else
    is a shipped scenario's name, so a folder ``hover/`` in the working directory
    does not shadow the scenario ``hover``.
    """
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.is_file():
        if not candidate.is_file():
            raise ScenarioError(f"scenario file not found: {name_or_path}")
        return candidate
    path = DIAGRAMS_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        known = ", ".join(list_scenarios())
        raise ScenarioError(f"unknown scenario '{name_or_path}'; known: {known}")
    return path


def _check_keys(tree: typing.Any, schema: typing.Any, where: str, source: str) -> None:
    """Raise ScenarioError naming the first key of ``tree`` that ``schema`` lacks."""
    schema = optional_inner(schema) or schema
    if is_section(schema) and isinstance(tree, dict):
        fields = field_types(schema)
        for key, value in tree.items():
            path = f"{where}.{key}" if where else str(key)
            if key not in fields:
                raise ScenarioError(
                    f"unknown key '{path}' in {source}; {schema.__name__} has: "
                    + ", ".join(fields)
                )
            _check_keys(value, fields[key], path, source)
    elif list_item(schema) is not None and isinstance(tree, list):
        for i, value in enumerate(tree):
            _check_keys(value, list_item(schema), f"{where}.{i}", source)


def _first_line(error: BaseException) -> str:
    lines = str(error).strip().splitlines()
    return lines[0] if lines else type(error).__name__


def _plain(value: typing.Any) -> typing.Any:
    """A default value as the YAML tree holds it (config objects as mappings)."""
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if is_section(type(value)):
        return yaml.safe_load(yaml_dump_typed(value))
    return value


def _default_in_tree(schema: typing.Any, name: str) -> typing.Any:
    """The tree value of field ``name`` of ``schema`` where the file leaves it out:
    its default for a list or a scalar (so that ``--set a.0=1`` edits the default
    list), an empty mapping for a section (the typed load merges onto the default)."""
    if not is_section(schema) or name not in field_types(schema):
        return {}
    if dataclasses.is_dataclass(schema):
        field = next(f for f in dataclasses.fields(schema) if f.name == name)
        default = (field.default_factory() if field.default_factory is not dataclasses.MISSING
                   else field.default)
    else:
        default = getattr(schema(), name)
    return {} if default is None or is_section(type(default)) else _plain(default)


def _apply_override(tree: dict, assignment: str) -> None:
    """Apply ``a.b.0.c=value`` to the YAML tree; value is parsed as YAML.

    Keys are followed through the schema: a list the file leaves out is its default,
    an index must be one of the list's, a value is no section to descend into."""
    if "=" not in assignment:
        raise ScenarioError(f"--set expects key=value, got '{assignment}'")
    key, text = assignment.split("=", 1)
    key = key.strip()
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"--set {key}: the value '{text}' is not valid YAML: "
                            f"{_first_line(e)}")
    parts = key.split(".")
    if not all(parts):
        raise ScenarioError(f"--set expects key=value with a dotted key, got '{assignment}'")
    node: typing.Any = tree
    schema: typing.Any = Scenario
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        where = ".".join(parts[:i])
        schema = optional_inner(schema) or schema
        if isinstance(node, list):
            if not part.isdigit():
                raise ScenarioError(f"--set {key}: '{part}' is not an index of {where}")
            index = int(part)
            if index >= len(node):
                raise ScenarioError(f"--set {key}: index {index} is past the end of {where} "
                                    f"({len(node)} item{'' if len(node) == 1 else 's'})")
            schema = list_item(schema)
        elif isinstance(node, dict):
            index = part
            if not last and node.get(part) is None:
                node[part] = _default_in_tree(schema, part)
            schema = field_types(schema).get(part) if is_section(schema) else None
        else:
            raise ScenarioError(f"--set {key}: {where} = {show(node)} is a value, "
                                "not a section or a list")
        if last:
            node[index] = value
        else:
            if node[index] is None:
                node[index] = {}
            node = node[index]


def _typed_load(tree: dict, source: str) -> Scenario:
    """The typed load of ``tree``; a value of the wrong type is a one-line ScenarioError
    (``check_tree`` names the dotted key first; this catches what it lets through)."""
    try:
        return yaml_load_typed(schema=Scenario, data=yaml.safe_dump(tree),
                               retain_map_defaults=True)
    except (RuntimeError, TypeError, ValueError, AssertionError) as e:
        # yaml_load_typed asserts that a section's YAML is a mapping.
        raise ScenarioError(f"{source}: {_first_line(e)}")


def _check_values(scenario: Scenario) -> list[str]:
    """Check every value of ``scenario`` against its declaration and the fields against
    each other (ScenarioError); the messages of the ScenarioWarnings, not yet given."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        validate(scenario)
        _check_consistency(scenario)
    messages = []
    for w in caught:
        if issubclass(w.category, ScenarioWarning):
            messages.append(str(w.message))
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return messages


def _load_tree(tree: dict, source: str, already_warned: typing.Collection[str] = ()) -> Scenario:
    """The scenario the YAML ``tree`` describes, every value checked against its
    declaration (uuv_drake.schema) and the fields against each other; warns
    (ScenarioWarning) about unusual values except those in ``already_warned``."""
    _check_keys(tree, Scenario, "", source)
    check_tree(tree, Scenario)
    scenario = _typed_load(tree, source)
    messages = _check_values(scenario)
    for i, comparison in enumerate(scenario.comparisons):
        variant = copy.deepcopy(tree)
        variant.pop("comparisons", None)
        where = f"comparisons.{i}.set ('{comparison.name}')"
        try:
            for assignment in comparison.set:
                _apply_override(variant, assignment)
            _check_keys(variant, Scenario, "", source)
            check_tree(variant, Scenario)
            variant_messages = _check_values(_typed_load(variant, source))
        except ScenarioError as e:
            raise ScenarioError(f"{where}: {e}")
        messages += [f"{where}: {m}" for m in variant_messages if m not in messages]
    for message in messages:
        if message not in already_warned:
            warnings.warn(message, ScenarioWarning, stacklevel=3)
    return _checked(scenario, source)


def _check_consistency(scenario: Scenario) -> None:
    """Raise ScenarioError where fields that are valid one by one contradict each other
    (checks that would otherwise fail only once the simulation is under way or done)."""
    stages = set(scenario.stages)
    names = {}
    for i, obj in enumerate(scenario.objects):
        key = f"objects.{i}"
        if not obj.name:
            fail(f"{key}.name", obj.name, "must not be empty")
        if obj.name in names:
            fail(f"{key}.name", obj.name, f"must differ from {names[obj.name]}.name")
        names[obj.name] = key
        if obj.kind != "barrel" and (obj.dents or obj.fouling):
            fail(f"{key}.kind", obj.kind, "must be 'barrel' for an object with dents or "
                 "fouling (modelled on barrels only)")
    path_names = {}
    for i, path in enumerate(scenario.paths):
        key = f"paths.{i}"
        if not path.name or "/" in path.name or path.name in (".", ".."):
            fail(f"{key}.name", path.name, "must be a plain file name (paths/<name>.csv)")
        if path.name in path_names:
            fail(f"{key}.name", path.name, f"must differ from {path_names[path.name]}.name")
        path_names[path.name] = key
        n_segments = len(path.segment_forces_N)
        if path.segment_fractions and len(path.segment_fractions) != n_segments:
            fail(f"{key}.segment_fractions", path.segment_fractions,
                 f"must have one share per segment ({n_segments}, as "
                 f"{key}.segment_forces_N) or none")
        if path.kind == "file" and not Path(path.file).is_file():
            fail(f"{key}.file", path.file, "must name an existing CSV or YAML file "
                 f"({key}.kind is 'file')")
        if "arm_control" in stages:
            floor = scenario.force_pid.min_active_setpoint_N
            for j, force in enumerate(path.segment_forces_N):
                if force < floor:
                    warnings.warn(f"{key}.segment_forces_N.{j} = {show(force)}: below "
                                  f"force_pid.min_active_setpoint_N = {show(floor)} [N]; "
                                  "the force loop idles on that segment", ScenarioWarning)
    observer = scenario.stabiliser.disturbance_observer_bandwidth_radps
    nav_filter = scenario.navigation_filter
    if any(k > 0.0 for k in observer) and not (nav_filter.enabled
                                              and nav_filter.feed_stabiliser):
        fail("stabiliser.disturbance_observer_bandwidth_radps", observer,
             "needs the present velocity: navigation_filter.enabled and feed_stabiliser "
             "true (on the delayed navigation it would cancel stale momentum)")
    camera = scenario.camera
    _ordered(camera.min_range_m, camera.max_range_m, "camera.min_range_m",
             "camera.max_range_m")
    thrusters = scenario.thrusters
    if thrusters.failed_thruster and thrusters.failed_thruster not in thrusters.frame_names:
        fail("thrusters.failed_thruster", thrusters.failed_thruster,
             f"must be one of thrusters.frame_names ({', '.join(thrusters.frame_names)})")
    _ordered(thrusters.dead_band_rps, thrusters.max_rotor_speed_rps, "thrusters.dead_band_rps",
             "thrusters.max_rotor_speed_rps")
    z_V = scenario.vehicle.initial_position_W_m[2]
    if scenario.plant.seabed and z_V <= scenario.plant.seabed_z_W_m:
        fail("vehicle.initial_position_W_m.2", z_V,
             f"must be above plant.seabed_z_W_m = {show(scenario.plant.seabed_z_W_m)} [m]")
    for name in ("up_W", "axis_direction_W"):
        vector = getattr(scenario.planner, name)
        if not any(vector):
            fail(f"planner.{name}", vector, "must not be zero (a direction)")
    if "arm_control" in stages:
        for needed in ("stabiliser", "camera", "identifier"):
            if needed not in stages:
                fail("stages", scenario.stages, f"must include '{needed}' with 'arm_control'")
        if not scenario.arm.tool:
            fail("arm.tool", False, "must be true with stage 'arm_control'")
        # (vehicle_acceleration_source 'imu' without the inertial filter: make_diagram.)
    if "identifier" in stages and scenario.identification.object_name not in names:
        fail("identification.object_name", scenario.identification.object_name,
             "must be one of objects[].name: " + (", ".join(names) or "none"))
    comparison_names = {}
    for i, comparison in enumerate(scenario.comparisons):
        key = f"comparisons.{i}.name"
        if not comparison.name:
            fail(key, comparison.name, "must not be empty")
        if comparison.name in comparison_names:
            fail(key, comparison.name, f"must differ from {comparison_names[comparison.name]}")
        comparison_names[comparison.name] = key


def _ordered(low: float, high: float, low_key: str, high_key: str) -> None:
    if low >= high:
        fail(low_key, low, f"must be < {high_key} = {show(high)}")


def load_scenario(
    name_or_path: str = "barrel_cleaning",
    overrides: typing.Sequence[str] = (),
) -> Scenario:
    """Load a scenario by name (``diagrams/NAME.yaml``) or path, with ``--set`` overrides.

    Every value is checked against its declaration (type, range, length, allowed
    values; ``uuv_drake.schema``) and the fields against each other before anything
    is built; unusual but valid values warn (``ScenarioWarning``).

    Raises:
      ScenarioError: missing or unreadable file, malformed YAML, unknown key, bad value.
    """
    path = resolve_scenario_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a UTF-8 text file; a scenario is YAML text")
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read it: {e.strerror or _first_line(e)}")
    tree = _parse_tree(text, str(path))
    tree.setdefault("name", path.stem)
    for assignment in overrides:
        _apply_override(tree, assignment)
    return _load_tree(tree, str(path))


def _parse_tree(text: str, source: str) -> dict:
    """The YAML mapping in ``text`` (ScenarioError naming ``source`` if it is none)."""
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{source}: malformed YAML: {_first_line(e)}")
    if tree is None:
        return {}
    if not isinstance(tree, dict):
        raise ScenarioError(f"{source}: a scenario must be a mapping at the top level")
    return tree


def _checked(scenario: Scenario, source: str) -> Scenario:
    """``scenario`` once the files it names exist (ScenarioError naming ``source`` if not)."""
    if scenario.arm.tool:
        try:
            scenario.arm.tool_model_path()
        except ScenarioError as e:
            raise ScenarioError(f"{source}: {e}")
    return scenario


def scenario_from_yaml(text: str, name: str = "inline") -> Scenario:
    """A scenario from inline YAML text (tests and notebooks), checked as a file is."""
    tree = _parse_tree(text, name)
    tree.setdefault("name", name)
    return _load_tree(tree, name)


def with_overrides(scenario: Scenario, overrides: typing.Sequence[str]) -> Scenario:
    """A copy of ``scenario`` with ``--set``-style overrides applied, checked as a
    loaded scenario is (warning only about what the overrides make unusual)."""
    tree = yaml.safe_load(yaml_dump_typed(scenario)) or {}
    already_warned = _check_values(scenario)
    for assignment in overrides:
        _apply_override(tree, assignment)
    return _load_tree(tree, scenario.name, already_warned)
