"""Scenario schemas and loading.

A scenario is one YAML file in ``diagrams/`` (or any path) loaded into the
``Scenario`` dataclass with Drake's ``yaml_load_typed``. Each stage owns the
dataclass of its own parameters in its own module; this module composes them.

Overrides (``uuv-drake run NAME --set a.b=value``) are applied to the YAML tree
before the typed load, so they are checked exactly like the file: an unknown
key is an error naming the key (as a dotted path) and the file.
"""



import dataclasses
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed

from uuv_drake.control.arm_controller import ArmControllerConfig
from uuv_drake.control.drives import JointDrivesConfig
from uuv_drake.control.force_estimator import ForceEstimatorConfig
from uuv_drake.control.force_pid import ForcePidConfig
from uuv_drake.control.navigation import NavigationConfig
from uuv_drake.control.navigation_filter import NavigationFilterConfig
from uuv_drake.control.stabiliser import StabiliserConfig
from uuv_drake.control.torque_observer import TorqueObserverConfig
from uuv_drake.errors import ScenarioError
from uuv_drake.perception.camera import StereoCameraConfig
from uuv_drake.perception.identifier import IdentificationConfig
from uuv_drake.planning.paths import PathConfig
from uuv_drake.planning.planner import PlannerConfig
from uuv_drake.planning.trajectory import TrajectoryConfig
from uuv_drake.plant.disturbance import DisturbanceConfig
from uuv_drake.plant.hydrodynamics import CurrentConfig, HydrodynamicsConfig
from uuv_drake.plant.scene import ArmConfig, ObjectConfig, PlantConfig, VehicleConfig
from uuv_drake.plant.thrusters import ThrusterConfig
from uuv_drake.resources import DIAGRAMS_DIR


@dataclasses.dataclass
class OutputConfig:
    """What a run writes besides metrics.json."""

    recording: bool = True
    """Write recording.html (Meshcat StaticHtml replay)."""
    plots: bool = True
    diagram_svg: bool = True
    publish_period_s: float = 0.04
    """Meshcat recording frame period [s]."""
    log_period_s: float = 0.01
    """Period of the signal logs used for plots and metrics [s]."""
    transient_s: float = 0.0
    """Vehicle metrics are taken over t >= transient_s (after start-up transients) [s]."""
    settle_band_fraction: float = 0.02
    """A force segment has settled once |normal − setpoint| stays within this fraction of
    the setpoint to the segment's end; its statistics exclude the time before."""


@dataclasses.dataclass
class Comparison:
    """A variant of the scenario run after it, e.g. ``{name: no_feedforward,
    set: ["stabiliser.feedforward=false"]}``."""

    name: str = ""
    set: list[str] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class Scenario:
    """One runnable experiment: the plant, the stages in the loop, and the run."""

    name: str = ""
    description: str = ""
    seed: int = 0
    """Seeds every random draw of the run (noise, currents, start orientations)."""
    duration_s: float = 10.0
    """Simulated time [s]."""
    stages: list[str] = dataclasses.field(default_factory=list)
    """Which stages are in the loop: any of stabiliser, camera, identifier, arm_control
    (path planner, trajectory, drives, observer, estimator, force PID, arm controller),
    disturbance; the plant, hydrodynamics and thrusters are always there."""
    plant: PlantConfig = dataclasses.field(default_factory=PlantConfig)
    vehicle: VehicleConfig = dataclasses.field(default_factory=VehicleConfig)
    arm: ArmConfig = dataclasses.field(default_factory=ArmConfig)
    objects: list[ObjectConfig] = dataclasses.field(default_factory=list)
    hydrodynamics: HydrodynamicsConfig = dataclasses.field(default_factory=HydrodynamicsConfig)
    current: CurrentConfig = dataclasses.field(default_factory=CurrentConfig)
    thrusters: ThrusterConfig = dataclasses.field(default_factory=ThrusterConfig)
    camera: StereoCameraConfig = dataclasses.field(default_factory=StereoCameraConfig)
    identification: IdentificationConfig = dataclasses.field(
        default_factory=IdentificationConfig
    )
    paths: list[PathConfig] = dataclasses.field(default_factory=list)
    planner: PlannerConfig = dataclasses.field(default_factory=PlannerConfig)
    trajectory: TrajectoryConfig = dataclasses.field(default_factory=TrajectoryConfig)
    navigation: NavigationConfig = dataclasses.field(default_factory=NavigationConfig)
    navigation_filter: NavigationFilterConfig = dataclasses.field(
        default_factory=NavigationFilterConfig)
    stabiliser: StabiliserConfig = dataclasses.field(default_factory=StabiliserConfig)
    drives: JointDrivesConfig = dataclasses.field(default_factory=JointDrivesConfig)
    observer: TorqueObserverConfig = dataclasses.field(default_factory=TorqueObserverConfig)
    force_estimator: ForceEstimatorConfig = dataclasses.field(
        default_factory=ForceEstimatorConfig
    )
    force_pid: ForcePidConfig = dataclasses.field(default_factory=ForcePidConfig)
    arm_controller: ArmControllerConfig = dataclasses.field(default_factory=ArmControllerConfig)
    disturbance: DisturbanceConfig = dataclasses.field(default_factory=DisturbanceConfig)
    output: OutputConfig = dataclasses.field(default_factory=OutputConfig)
    comparisons: list[Comparison] = dataclasses.field(default_factory=list)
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


def _field_types(schema: type) -> dict[str, typing.Any]:
    hints = typing.get_type_hints(schema)
    return {f.name: hints[f.name] for f in dataclasses.fields(schema)}


def _unwrap(tp: typing.Any) -> typing.Any:
    """Optional[X] -> X; other types unchanged."""
    args = typing.get_args(tp)
    if typing.get_origin(tp) is typing.Union and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return rest[0]
    return tp


def _check_keys(tree: typing.Any, schema: typing.Any, where: str, source: str) -> None:
    """Raise ScenarioError naming the first key of ``tree`` that ``schema`` lacks."""
    schema = _unwrap(schema)
    if dataclasses.is_dataclass(schema) and isinstance(tree, dict):
        fields = _field_types(schema)
        for key, value in tree.items():
            path = f"{where}.{key}" if where else str(key)
            if key not in fields:
                raise ScenarioError(
                    f"unknown key '{path}' in {source}; {schema.__name__} has: "
                    + ", ".join(fields)
                )
            _check_keys(value, fields[key], path, source)
    elif typing.get_origin(schema) is list and isinstance(tree, list):
        (item,) = typing.get_args(schema)
        for i, value in enumerate(tree):
            _check_keys(value, item, f"{where}.{i}", source)
    elif typing.get_origin(schema) is dict and isinstance(tree, dict):
        _, item = typing.get_args(schema)
        for key, value in tree.items():
            _check_keys(value, item, f"{where}.{key}", source)


def _apply_override(tree: dict, assignment: str) -> None:
    """Apply ``a.b.0.c=value`` to the YAML tree; value is parsed as YAML."""
    if "=" not in assignment:
        raise ScenarioError(f"--set expects key=value, got '{assignment}'")
    key, text = assignment.split("=", 1)
    value = yaml.safe_load(text)
    parts = key.strip().split(".")
    node: typing.Any = tree
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            try:
                index = int(part)
                node[index]
            except (ValueError, IndexError):
                raise ScenarioError(f"--set {key}: '{part}' is not an index of that list")
            if last:
                node[index] = value
            else:
                node = node[index]
        else:
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
                if node is None:
                    node = {}


def load_scenario(
    name_or_path: str = "barrel_cleaning",
    overrides: typing.Sequence[str] = (),
) -> Scenario:
    """Load a scenario by name (``diagrams/NAME.yaml``) or path, with ``--set`` overrides.

    Raises:
      ScenarioError: missing file, malformed YAML, unknown key, bad value.
    """
    path = resolve_scenario_path(name_or_path)
    try:
        tree = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        first = str(e).splitlines()[0]
        raise ScenarioError(f"{path}: malformed YAML: {first}")
    if not isinstance(tree, dict):
        raise ScenarioError(f"{path}: a scenario must be a mapping at the top level")
    tree.setdefault("name", path.stem)
    for assignment in overrides:
        _apply_override(tree, assignment)
    _check_keys(tree, Scenario, "", str(path))
    try:
        scenario = yaml_load_typed(
            schema=Scenario, data=yaml.safe_dump(tree), retain_map_defaults=True
        )
    except RuntimeError as e:
        raise ScenarioError(f"{path}: {str(e).splitlines()[0]}")
    return _checked(scenario, str(path))


def _checked(scenario: Scenario, source: str) -> Scenario:
    """``scenario`` once the files it names exist (ScenarioError naming ``source`` if not)."""
    if scenario.arm.tool:
        try:
            scenario.arm.tool_model_path()
        except ScenarioError as e:
            raise ScenarioError(f"{source}: {e}")
    return scenario


def scenario_from_yaml(text: str, name: str = "inline") -> Scenario:
    """A scenario from inline YAML text (tests and notebooks)."""
    tree = yaml.safe_load(text) or {}
    tree.setdefault("name", name)
    _check_keys(tree, Scenario, "", name)
    try:
        scenario = yaml_load_typed(
            schema=Scenario, data=yaml.safe_dump(tree), retain_map_defaults=True
        )
    except RuntimeError as e:
        raise ScenarioError(f"{name}: {str(e).splitlines()[0]}")
    return _checked(scenario, name)


def with_overrides(scenario: Scenario, overrides: typing.Sequence[str]) -> Scenario:
    """A copy of ``scenario`` with ``--set``-style overrides applied."""
    from pydrake.common.yaml import yaml_dump_typed

    tree = yaml.safe_load(yaml_dump_typed(scenario)) or {}
    for assignment in overrides:
        _apply_override(tree, assignment)
    _check_keys(tree, Scenario, "", scenario.name)
    return _checked(yaml_load_typed(schema=Scenario, data=yaml.safe_dump(tree),
                                    retain_map_defaults=True), scenario.name)
