"""Declared types, units and valid ranges of the scenario's fields, and their checks.

Each field of a config dataclass declares its unit and valid range once, next to
the field, with :func:`param` (a value) or :func:`section` (a nested config)::

    update_rate_hz: float = param(10.0, "Hz", gt=0)
    velocity_W_mps: list[float] = param([0.0, 0.0, 0.0], "m/s", length=3, warn_above=3.0)
    kind: str = param("observer", choices=("observer", "sensor"))
    allocation: AllocationConfig = section(AllocationConfig)

The declaration is a :class:`Spec` in the field's ``metadata``; ``yaml_load_typed``
reads only a field's name and type (Drake 1.51 and 1.58 alike), so it does not see
it. (``typing.Annotated`` would not do: Drake 1.51's ``yaml_load_typed`` rejects an
``Annotated`` type as an unsupported generic.) A config type that cannot carry the
declarations itself (Drake's ``MultibodyPlantConfig``) has them given where it is
used: ``section(factory, fields={"time_step": spec("s", gt=0), ...})``.

Every float is finite unless declared ``finite=False``; a range bound applies to each
element of a list. Loading checks, in order: :func:`check_tree` on the raw YAML tree
(a section is a mapping, a list a list, a number a number: before the typed load,
which names no dotted key), then :func:`validate` on the loaded scenario (finite,
range, length, allowed values; a value past ``warn_above`` / under ``warn_below``
is valid but warned about with :class:`~uuv_drake.errors.ScenarioWarning`). Every
message is one line, ``key = value: must be ...``, the key dotted as ``--set``
spells it (``paths.0.segment_forces_N.1``).
"""

import dataclasses
import math
import typing
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path

from uuv_drake.errors import ScenarioError, ScenarioWarning

_METADATA_KEY = "uuv_drake.schema"
_MISSING = dataclasses.MISSING


@dataclasses.dataclass(frozen=True)
class Spec:
    """What one field may hold. Bounds are inclusive (ge, le) or strict (gt, lt)."""

    unit: str | None = None
    """The unit as written in messages ("m/s", "Hz"); "" dimensionless; None for
    fields without one (booleans, strings, sections)."""
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    finite: bool = True
    """A float must be finite (no nan, no ±inf)."""
    length: tuple[int, ...] | None = None
    """A list's allowed lengths, e.g. (3,) or (0, 6) (empty = a default elsewhere)."""
    min_length: int | None = None
    max_length: int | None = None
    choices: tuple[str, ...] | None = None
    """A string's (or each list element's) allowed values."""
    warn_above: float | None = None
    """A magnitude above this is valid but unusual: a ScenarioWarning."""
    warn_below: float | None = None
    """A nonzero magnitude below this is valid but unusual: a ScenarioWarning."""
    fields: Mapping[str, "Spec"] | None = None
    """For a section whose type cannot carry declarations: its fields' specs."""

    def range_text(self) -> str:
        """The bounds as in a message: "> 0", ">= 0 and <= 1", or ""."""
        parts = [f"{op} {_bound_text(bound)}" for op, bound in
                 ((">=", self.ge), (">", self.gt), ("<=", self.le), ("<", self.lt))
                 if bound is not None]
        return " and ".join(parts)

    def unit_text(self) -> str:
        return f" [{self.unit}]" if self.unit else ""

    def count_text(self) -> str:
        """The allowed lengths as in a message: "3", "0 or 6", "at least 1", or ""."""
        if self.length is not None:
            return " or ".join(str(k) for k in self.length)
        if self.min_length is not None and self.max_length is not None:
            return f"{self.min_length} to {self.max_length}"
        if self.max_length is not None:
            return f"at most {self.max_length}"
        if self.min_length:
            return f"at least {self.min_length}"
        return ""

    def length_text(self) -> str:
        count = self.count_text()
        return f"{count} element{'' if count in ('1', 'at least 1') else 's'}"

    def declares_length(self) -> bool:
        return (self.length, self.min_length, self.max_length) != (None, None, None)


def _bound_text(bound: float) -> str:
    return str(int(bound)) if float(bound).is_integer() else f"{bound:.6g}"


def spec(
    unit: str | None = None,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    finite: bool = True,
    length: int | tuple[int, ...] | None = None,
    min_length: int | None = None,
    max_length: int | None = None,
    choices: typing.Sequence[str] | None = None,
    warn_above: float | None = None,
    warn_below: float | None = None,
    fields: Mapping[str, Spec] | None = None,
) -> Spec:
    """A :class:`Spec` (``length=3`` is ``length=(3,)``)."""
    if isinstance(length, int):
        length = (length,)
    return Spec(unit=unit, ge=ge, gt=gt, le=le, lt=lt, finite=finite,
                length=tuple(length) if length is not None else None,
                min_length=min_length, max_length=max_length,
                choices=tuple(choices) if choices is not None else None,
                warn_above=warn_above, warn_below=warn_below,
                fields=dict(fields) if fields is not None else None)


def param(default: typing.Any = _MISSING, unit: str | None = None, *,
          factory: typing.Callable[[], typing.Any] | None = None, **bounds) -> typing.Any:
    """A dataclass field with its declaration: ``param(10.0, "Hz", gt=0)``.

    A list default is copied for each instance (``param([0.0, 0.0, 0.0], "m",
    length=3)``); ``factory`` builds any other mutable default. ``bounds`` are the
    keywords of :func:`spec`.
    """
    metadata = {_METADATA_KEY: spec(unit, **bounds)}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    if isinstance(default, list):
        items = list(default)
        return dataclasses.field(default_factory=lambda: list(items), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def section(factory: typing.Callable[[], typing.Any], *,
            fields: Mapping[str, Spec] | None = None, **bounds) -> typing.Any:
    """A nested config (or a list of them: ``section(list, min_length=0)``).

    ``fields``: the specs of the section's own fields where its type cannot carry
    them (a Drake config type, a dataclass of a module that does not declare them).
    """
    return param(factory=factory, fields=fields, **bounds)


# ---------------------------------------------------------------- the schema's shape


def field_types(schema: type) -> dict[str, typing.Any]:
    """Field name -> type of a dataclass or of a Drake config type (``__fields__``)."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {f.name: hints[f.name] for f in dataclasses.fields(schema)}
    return {f.name: f.type for f in getattr(schema, "__fields__", ())}


def is_section(tp: typing.Any) -> bool:
    """A nested config: a dataclass or a Drake config type."""
    return isinstance(tp, type) and (dataclasses.is_dataclass(tp) or hasattr(tp, "__fields__"))


def optional_inner(tp: typing.Any) -> typing.Any | None:
    """X for Optional[X]; None otherwise."""
    args = typing.get_args(tp)
    if typing.get_origin(tp) in (typing.Union, type(int | None)) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return rest[0]
    return None


def list_item(tp: typing.Any) -> typing.Any | None:
    """X for list[X]; None otherwise."""
    if typing.get_origin(tp) is list:
        (item,) = typing.get_args(tp)
        return item
    return None


def declared_fields(schema: type, specs: Mapping[str, Spec] | None = None
                    ) -> Iterator[tuple[str, typing.Any, Spec | None]]:
    """(name, type, spec or None) of each field of ``schema``.

    specs: the declarations given by the enclosing section (``section(fields=...)``),
    which take precedence over the field's own.
    """
    own = ({f.name: f.metadata.get(_METADATA_KEY) for f in dataclasses.fields(schema)}
           if dataclasses.is_dataclass(schema) else {})
    for name, tp in field_types(schema).items():
        declared = (specs or {}).get(name) or own.get(name)
        yield name, tp, declared


def walk(schema: type, where: str = "", specs: Mapping[str, Spec] | None = None
         ) -> Iterator[tuple[str, typing.Any, Spec | None]]:
    """(dotted key, type, spec or None) of every field below ``schema``, recursively;
    a list's items are key ``.0``."""
    for name, tp, declared in declared_fields(schema, specs):
        key = f"{where}.{name}" if where else name
        yield key, tp, declared
        inner = optional_inner(tp) or tp
        item = list_item(inner)
        sub_fields = declared.fields if declared is not None else None
        if is_section(inner):
            yield from walk(inner, key, sub_fields)
        elif item is not None and is_section(item):
            yield from walk(item, f"{key}.0", sub_fields)


def undeclared(schema: type) -> list[str]:
    """Dotted keys below ``schema`` whose declaration is missing or incomplete: every
    field needs a spec, every number and list of numbers a unit ("" dimensionless),
    every list a length."""
    missing = []
    for key, tp, declared in walk(schema):
        inner = optional_inner(tp) or tp
        item = list_item(inner)
        numeric = inner in (float, int) or item in (float, int)
        if (declared is None or (numeric and declared.unit is None)
                or (item is not None and not declared.declares_length())):
            missing.append(key)
    return missing


# ---------------------------------------------------------------- messages


def show(value: typing.Any, limit: int = 60) -> str:
    """``value`` as in a message: numbers plain, strings quoted, long lists cut."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, float):
        text = (str(int(value)) if value.is_integer() and abs(value) < 1e15
                else repr(value))
    elif isinstance(value, str):
        text = repr(value)
    elif value is None:
        text = "null"
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(show(v, limit) for v in value) + "]"
    elif isinstance(value, Mapping):
        text = "{" + ", ".join(f"{k}: {show(v, limit)}" for k, v in value.items()) + "}"
    else:
        text = str(value)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def fail(key: str, value: typing.Any, must: str) -> typing.NoReturn:
    raise ScenarioError(f"{key} = {show(value)}: {must}")


# ---------------------------------------------------------------- the raw tree


def _kind_text(tp: typing.Any, declared: Spec | None) -> str:
    """What a value of type ``tp`` is, as in "must be a number [m/s]"."""
    declared = declared or Spec()
    inner = optional_inner(tp)
    if inner is not None:
        return _kind_text(inner, declared) + " or null"
    item = list_item(tp)
    if item is not None:
        count = declared.count_text()
        element = {float: "numbers", int: "integers", str: "strings", bool: "booleans"}.get(
            item, f"{getattr(item, '__name__', item)} mappings")
        return f"a list of {count + ' ' if count else ''}{element}{declared.unit_text()}"
    if is_section(tp):
        return f"a mapping of {tp.__name__}'s fields"
    return {float: f"a number{declared.unit_text()}",
            int: f"an integer{declared.unit_text()}",
            bool: "true or false", str: "a string", Path: "a string"}.get(tp, str(tp))


def _scalar_ok(value: typing.Any, tp: typing.Any) -> bool:
    """Whether ``yaml_load_typed`` turns ``value`` into a ``tp`` (its own rules)."""
    if isinstance(value, bool):
        return tp is bool
    if tp is float:
        if isinstance(value, (int, float)):
            return True
        if isinstance(value, str):
            try:
                float(value)
                return True
            except ValueError:
                return False
        return False
    if tp is int:
        if isinstance(value, int) or (isinstance(value, float) and value.is_integer()):
            return True
        if isinstance(value, str):
            try:
                int(value)
                return True
            except ValueError:
                return False
        return False
    if tp is bool:
        return value in ("true", "false")
    if tp in (str, Path):
        return isinstance(value, str)
    return True


def check_tree(tree: typing.Any, schema: type, where: str = "",
               specs: Mapping[str, Spec] | None = None) -> None:
    """Raise ScenarioError at the first value of the raw YAML ``tree`` (a mapping for
    ``schema``) of the wrong kind: a scalar where a section or list goes, text where
    a number goes, ... Unknown keys are left to the caller."""
    declared = {name: (tp, s) for name, tp, s in declared_fields(schema, specs)}
    for name, value in tree.items():
        if name not in declared:
            continue
        tp, field_spec = declared[name]
        _check_value(value, tp, field_spec, f"{where}.{name}" if where else str(name))


def _check_value(value: typing.Any, tp: typing.Any, declared: Spec | None, key: str) -> None:
    inner = optional_inner(tp)
    if inner is not None:
        if value is not None:
            _check_value(value, inner, declared, key)
        return
    item = list_item(tp)
    if item is not None:
        if not isinstance(value, list):
            fail(key, value, f"must be {_kind_text(tp, declared)}")
        for i, element in enumerate(value):
            _check_value(element, item, declared, f"{key}.{i}")
        return
    if is_section(tp):
        if not isinstance(value, Mapping):
            fail(key, value, f"must be {_kind_text(tp, declared)}")
        check_tree(value, tp, key, declared.fields if declared is not None else None)
        return
    if not _scalar_ok(value, tp):
        fail(key, value, f"must be {_kind_text(tp, declared)}")


# ---------------------------------------------------------------- the loaded values


def validate(config: typing.Any, schema: type | None = None, where: str = "",
             specs: Mapping[str, Spec] | None = None) -> None:
    """Raise ScenarioError at the first field of ``config`` outside its declaration;
    warn (ScenarioWarning) about valid but unusual values."""
    schema = schema or type(config)
    for name, tp, declared in declared_fields(schema, specs):
        key = f"{where}.{name}" if where else name
        _validate_value(getattr(config, name), tp, declared or Spec(), key)


def _validate_value(value: typing.Any, tp: typing.Any, declared: Spec, key: str) -> None:
    inner = optional_inner(tp)
    if inner is not None:
        if value is not None:
            _validate_value(value, inner, declared, key)
        return
    item = list_item(tp)
    if item is not None:
        _check_length(value, declared, key)
        for i, element in enumerate(value):
            _validate_value(element, item, declared, f"{key}.{i}")
        return
    if is_section(tp):
        validate(value, tp, key, declared.fields)
        return
    if tp in (float, int) and not isinstance(value, bool):
        _check_number(value, declared, key)
    elif tp is str and declared.choices is not None and value not in declared.choices:
        fail(key, value, "must be one of " + ", ".join(repr(c) for c in declared.choices))


def _check_length(value: list, declared: Spec, key: str) -> None:
    n = len(value)
    if ((declared.length is not None and n not in declared.length)
            or (declared.min_length is not None and n < declared.min_length)
            or (declared.max_length is not None and n > declared.max_length)):
        fail(key, value, f"must have {declared.length_text()}{declared.unit_text()}")


def _check_number(value: float, declared: Spec, key: str) -> None:
    bounds = declared.range_text()
    if isinstance(value, float) and not math.isfinite(value):
        if declared.finite:
            fail(key, value, f"must be finite{' and ' + bounds if bounds else ''}"
                              f"{declared.unit_text()}")
        if math.isnan(value):
            fail(key, value, f"must be a number{' ' + bounds if bounds else ''}"
                              f"{declared.unit_text()}")
    if ((declared.ge is not None and not value >= declared.ge)
            or (declared.gt is not None and not value > declared.gt)
            or (declared.le is not None and not value <= declared.le)
            or (declared.lt is not None and not value < declared.lt)):
        fail(key, value, f"must be {bounds}{declared.unit_text()}")
    magnitude = abs(value)
    if declared.warn_above is not None and magnitude > declared.warn_above:
        warnings.warn(f"{key} = {show(value)}: unusually large (more than "
                      f"{show(declared.warn_above)}{declared.unit_text()} in magnitude)",
                      ScenarioWarning, stacklevel=2)
    if declared.warn_below is not None and 0 < magnitude < declared.warn_below:
        warnings.warn(f"{key} = {show(value)}: unusually small (less than "
                      f"{show(declared.warn_below)}{declared.unit_text()} in magnitude)",
                      ScenarioWarning, stacklevel=2)
