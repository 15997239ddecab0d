"""Configuration: ROS 2 params files, ``--set`` overrides and validation against a schema.

The same schema validates a params file read by the ``vib-twin`` command and the
parameters a node receives from ``--ros-args``, so both refuse a bad value with the same
message. Nested YAML mappings become dotted names (``tractor.wheelbase``), as rclpy does.
"""

from __future__ import annotations

import difflib
import functools
import math
import os
import re
import sys
from collections.abc import Hashable, Iterable, Mapping
from contextlib import suppress
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import yaml

from vib_twin.errors import ConfigError

try:  # libyaml's parser (the same constructors and resolvers as safe_load): ~10x faster
    from yaml import CSafeLoader as _SafeLoader
except ImportError:  # pragma: no cover - PyYAML built without libyaml
    from yaml import SafeLoader as _SafeLoader  # type: ignore[assignment]


class DuplicateKeyError(yaml.YAMLError):
    """A YAML mapping gives a key twice (PyYAML would keep the last value silently)."""


class _ParamsLoader(_SafeLoader):
    """``safe_load`` that also reads 1e6, 2.0e6 and 5e+2 as numbers. YAML 1.1 (PyYAML)
    wants a dot and a signed exponent, so they would be strings, while the ROS 2 params
    parser (rcl) and every engineer read them as numbers: a node given the same file
    would accept what the ``vib-twin`` command refused. Quoted scalars stay strings.
    A key given twice in one mapping is refused (:class:`DuplicateKeyError`)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Hashable, Any]:
        first_line: dict[Any, int] = {}
        for key_node, _ in node.value if isinstance(node, yaml.MappingNode) else ():
            if key_node.tag == "tag:yaml.org,2002:merge":  # '<<' may override: YAML's rule
                continue
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                first = first_line.get(key)
            except TypeError:  # an unhashable key: the constructor refuses it below
                continue
            if first is not None:
                where = f"lines {first} and {line}" if first != line else f"both on line {line}"
                raise DuplicateKeyError(f"key {_quoted(key)} is given twice ({where})")
            first_line[key] = line
        return super().construct_mapping(node, deep=deep)


_ParamsLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)

ParameterValue = float | int | str | bool | list[float] | list[str]


class ParameterKind(StrEnum):
    FLOAT = "float"
    FLOAT_ARRAY = "float_array"
    INT = "int"
    STRING = "string"
    STRING_ARRAY = "string_array"
    BOOL = "bool"


@dataclass(frozen=True)
class ParameterSpec:
    """What one configuration key accepts; ``unit`` is SI and shown in messages.

    ``minimum``/``maximum`` are the physical bounds of the quantity; ``zero_means``, if
    given, makes 0 valid besides them and says what it stands for ("no limit")."""

    name: str
    kind: ParameterKind
    default: ParameterValue
    unit: str = ""
    description: str = ""
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    choices: tuple[str, ...] = ()
    length: int | None = None  # fixed array length, if any
    zero_means: str = ""

    def valid_range(self) -> str:
        if self.choices:
            return "one of " + ", ".join(self.choices)
        low = (
            ""
            if self.minimum is None
            else f"{'>' if self.exclusive_minimum else '>='} {self.minimum:g}"
        )
        high = "" if self.maximum is None else f"<= {self.maximum:g}"
        bound = " and ".join(b for b in (low, high) if b)
        numeric = self.kind in (ParameterKind.FLOAT, ParameterKind.FLOAT_ARRAY, ParameterKind.INT)
        zero = f", or 0 ({self.zero_means})" if self.zero_means and numeric else ""
        what = {
            ParameterKind.FLOAT: "a number",
            ParameterKind.FLOAT_ARRAY: "a number or a list of numbers"
            + (f" ({self.length} values)" if self.length else ""),
            ParameterKind.INT: "an integer",
            ParameterKind.STRING: "a string",
            ParameterKind.STRING_ARRAY: "a non-empty list of strings",
            ParameterKind.BOOL: "true or false",
        }[self.kind]
        unit = f" {self.unit}" if self.unit else ""
        return f"{what}{' ' + bound + unit if bound else unit}{zero}"


class Schema:
    """A set of parameter specs; validates mappings of values against them."""

    def __init__(self, specs: Iterable[ParameterSpec]) -> None:
        self.specs = {s.name: s for s in specs}

    def defaults(self) -> dict[str, ParameterValue]:
        return {name: spec.default for name, spec in self.specs.items()}

    def check(self, values: Mapping[str, Any], source: str) -> dict[str, ParameterValue]:
        """``values`` in canonical types; raises ConfigError naming source, key, value."""
        result: dict[str, ParameterValue] = {}
        for key, raw in values.items():
            spec = self.specs.get(key) if isinstance(key, str) else None
            if spec is None:
                raise ConfigError(f"{source}: unknown key {_quoted(key)}{self._suggest(key)}")
            result[key] = coerce(spec, raw, source)
        return result

    def validate(self, values: Mapping[str, Any], source: str) -> dict[str, ParameterValue]:
        """Defaults updated with the checked ``values``."""
        return self.defaults() | self.check(values, source)

    def _suggest(self, key: object) -> str:
        close = difflib.get_close_matches(str(key), list(self.specs), n=1, cutoff=0.6)
        if close:
            return f"; did you mean '{close[0]}'?"
        return "; valid keys: " + ", ".join(sorted(self.specs))


def coerce(spec: ParameterSpec, raw: Any, source: str) -> ParameterValue:
    """Check one value against its spec and return it in canonical type."""

    def fail(detail: str = "") -> ConfigError:
        extra = f" ({detail})" if detail else ""
        return ConfigError(
            f"{source}: {spec.name} = {shown(raw)} is invalid{extra}; valid: {spec.valid_range()}"
        )

    if spec.kind is ParameterKind.BOOL:
        if isinstance(raw, bool):
            return raw
        raise fail()
    if spec.kind is ParameterKind.STRING:
        if not isinstance(raw, str):
            raise fail()
        if spec.choices and raw not in spec.choices:
            raise fail()
        return raw
    if spec.kind is ParameterKind.STRING_ARRAY:
        texts = raw if isinstance(raw, list | tuple) else [raw]
        if not texts or not all(isinstance(t, str) and t for t in texts):
            raise fail()
        if spec.choices and any(t not in spec.choices for t in texts):
            raise fail()
        return [str(t) for t in texts]
    if spec.kind is ParameterKind.INT:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise fail()
        if not INT64_MIN <= raw <= INT64_MAX:
            raise fail("ROS 2 integer parameters are 64-bit")
        _check_range(spec, raw, fail)
        return raw
    if spec.kind is ParameterKind.FLOAT:
        number = _as_float(raw)
        if number is None:
            raise fail()
        _check_range(spec, number, fail)
        return number
    items = raw if isinstance(raw, list | tuple) else [raw]
    numbers = [_as_float(v) for v in items]
    if not numbers or any(v is None for v in numbers):
        raise fail()
    values = [float(v) for v in numbers if v is not None]
    if spec.length is not None and len(values) not in (1, spec.length):
        raise fail(f"{len(values)} values given")
    for v in values:
        _check_range(spec, v, fail)
    return values


INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
_SHOWN_LIMIT = 120  # characters of a bad value quoted in a message: it stays one line


def shown(raw: Any) -> str:
    """``repr`` of a bad value for a one-line message: shortened, and never failing (Python
    refuses to print an integer of more than 4300 digits)."""
    try:
        text = repr(raw)
    except ValueError:
        return f"<an integer of {raw.bit_length()} bits>" if isinstance(raw, int) else "<value>"
    if len(text) <= _SHOWN_LIMIT:
        return text
    return text[: _SHOWN_LIMIT - 3] + "..."


def _quoted(key: object) -> str:
    """A key for a one-line message: 'name', or its repr if it holds a newline or such."""
    return f"'{key}'" if isinstance(key, str) and key.isprintable() else shown(key)


def _as_float(raw: Any) -> float | None:
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        return None
    try:
        value = float(raw)
    except OverflowError:  # an integer beyond the float range
        return None
    return value if math.isfinite(value) else None


def _check_range(spec: ParameterSpec, value: float, fail: Any) -> None:
    if spec.zero_means and value == 0:
        return
    if spec.minimum is not None:
        if value < spec.minimum or (spec.exclusive_minimum and value == spec.minimum):
            raise fail()
    if spec.maximum is not None and value > spec.maximum:
        raise fail()


def flatten(
    mapping: Mapping[str, Any], prefix: str = "", _within: tuple[int, ...] = ()
) -> dict[str, Any]:
    """Nested mappings to dotted keys, the way rclpy names nested parameters.

    A YAML alias can make a mapping contain itself (``a: &x {b: *x}``); that is refused
    (ConfigError naming the key) instead of recursing without end."""
    if id(mapping) in _within:
        raise ConfigError(f"'{prefix.rstrip('.')}' contains itself (a YAML alias refers back)")
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{name}.", (*_within, id(mapping))))
        else:
            flat[name] = value
    return flat


def read_yaml(path: Path) -> Any:
    """Parse a YAML file with errors that name it."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, not a YAML file") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        head = raw[: exc.start]  # YAML ends lines in \n, \r\n or \r
        line = head.count(b"\n") + head.count(b"\r") - head.count(b"\r\n") + 1
        raise ConfigError(
            f"{path}: line {line} is not UTF-8 text (byte 0x{raw[exc.start]:02x}); "
            "a params file is UTF-8 YAML"
        ) from None
    try:
        return yaml.load(text, Loader=_ParamsLoader)
    except DuplicateKeyError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}:{where} is not valid YAML ({_yaml_problem(exc)})") from None
    except (ValueError, RecursionError) as exc:
        # a scalar YAML resolves but Python cannot build: 2001-02-30, a 5000-digit integer
        raise ConfigError(f"{path}: a value cannot be read ({_one_line(exc)})") from None


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """What the YAML parser found wrong, and where what it was parsing began (its lines,
    not the ``in "<unicode string>", line 3, column 16`` marks of its message)."""
    problem = getattr(exc, "problem", None)
    if not problem:
        return _one_line(exc)
    context, mark = getattr(exc, "context", None), getattr(exc, "context_mark", None)
    if context:
        problem += f"; {context}" + (f" from line {mark.line + 1}" if mark is not None else "")
    return _one_line(problem)


def params_sections(path: Path) -> list[tuple[str, dict[str, Any]]]:
    """The node sections of a ROS 2 params file in file order, as rcl reads them: (the node
    name as written, e.g. ``/**``, ``cab_seat_sim`` or ``/x/*``, its ``ros__parameters``
    with nested names dotted). A namespace may also nest (``x: {cab_seat_sim: ...}`` is
    ``x/cab_seat_sim``). What rcl refuses is refused here, naming the file and the section:
    a section with no ``ros__parameters`` mapping or with other keys beside it, an empty
    one, a list mixing types."""
    document = read_yaml(path)
    if document is None:
        raise ConfigError(f"{path}: is empty; expected a ROS 2 params file (node: ros__parameters)")
    if not isinstance(document, Mapping):
        raise ConfigError(
            f"{path}: expected a ROS 2 params file (a mapping of node names), "
            f"found {type(document).__name__}"
        )
    sections: list[tuple[str, dict[str, Any]]] = []
    _collect_sections(path, document, "", sections, ())
    return sections


def _collect_sections(
    path: Path,
    mapping: Mapping[Any, Any],
    namespace: str,
    sections: list[tuple[str, dict[str, Any]]],
    within: tuple[int, ...],
) -> None:
    if id(mapping) in within:
        raise ConfigError(f"{path}: '{namespace}' contains itself (a YAML alias refers back)")
    for key, section in mapping.items():
        name = (
            f"{namespace}/{key}"
            if namespace and not namespace.endswith("/")
            else f"{namespace}{key}"
        )
        if not isinstance(section, Mapping):
            raise ConfigError(f"{path}: section '{name}' has no 'ros__parameters' mapping")
        if "ros__parameters" not in section:  # a namespace: its nodes are nested in it
            if not all(isinstance(v, Mapping) for v in section.values()):
                raise ConfigError(f"{path}: section '{name}' has no 'ros__parameters' mapping")
            _collect_sections(path, section, name, sections, (*within, id(mapping)))
            continue
        others = [str(k) for k in section if k != "ros__parameters"]
        if others:
            raise ConfigError(
                f"{path}: section '{name}' holds {shown(others)} beside 'ros__parameters' "
                "(ROS 2 takes a node's parameters only under 'ros__parameters')"
            )
        params = section["ros__parameters"]
        if params is None:
            raise ConfigError(
                f"{path}: section '{name}': 'ros__parameters' has nothing under it, which ROS 2 "
                "refuses; give parameters or write 'ros__parameters: {}'"
            )
        if not isinstance(params, Mapping):
            raise ConfigError(f"{path}: '{name}.ros__parameters' must be a mapping")
        try:
            flat = flatten(params)
        except ConfigError as exc:
            raise ConfigError(f"{path}: section '{name}.ros__parameters': {exc}") from None
        for key_name, value in flat.items():
            check_ros_value(key_name, value, str(path))
        sections.append((name, flat))


def check_ros_value(name: str, value: Any, source: str) -> None:
    """A value ROS 2 can hold: rcl refuses a list whose items are not all of one type
    (``[1, 2.0]``: an integer and a double)."""
    if not isinstance(value, list):
        return
    types = sorted({_ROS_TYPES.get(type(v), type(v).__name__) for v in value})
    if len(types) > 1:
        hint = "; write 2.0, not 2, in a list of numbers" if types == ["double", "integer"] else ""
        raise ConfigError(
            f"{source}: {name} = {shown(value)} mixes {' and '.join(types)} values; a ROS 2 "
            f"list holds values of one type{hint}"
        )


_ROS_TYPES = {bool: "bool", int: "integer", float: "double", str: "string"}


def node_matches(section: str, node: str) -> bool:
    """Whether a params-file section (or a ``-p NODE:NAME:=VALUE`` rule) named ``section``
    applies to the node of fully qualified name ``node`` (``/cab_seat_sim``, ``/x/seat``):
    rclpy's rule, a leading ``/`` implied, ``*`` standing for one name token and ``**`` for
    any number of them (``/**``, ``/*``, ``/**/cab_seat_sim``, ``/x/*``)."""
    return _node_pattern(section).fullmatch(node) is not None


@functools.lru_cache(maxsize=256)
def _node_pattern(section: str) -> re.Pattern[str]:
    tokens = section.removeprefix("/").split("/")
    wildcards = {"**": r"(/\w+)*", "*": r"(/\w+)"}
    return re.compile("".join(wildcards.get(t, "/" + re.escape(t)) for t in tokens), re.ASCII)


# Parameters rclpy declares on every node itself; a params file made for the nodes may set
# them, and so may qos_overrides.<topic>.<publisher|subscription>.<policy> (read by a node
# only for endpoints created with QoS overriding options). Offline they mean nothing.
ROS_SCHEMA = Schema(
    [
        ParameterSpec("use_sim_time", ParameterKind.BOOL, False),
        ParameterSpec("start_type_description_service", ParameterKind.BOOL, True),
    ]
)
QOS_OVERRIDES = "qos_overrides."


def without_ros_parameters(values: Mapping[str, Any], source: str) -> dict[str, Any]:
    """``values`` less ROS's own parameters, whose values are checked first."""
    ROS_SCHEMA.check({k: v for k, v in values.items() if k in ROS_SCHEMA.specs}, source)
    return {
        k: v
        for k, v in values.items()
        if k not in ROS_SCHEMA.specs and not (isinstance(k, str) and k.startswith(QOS_OVERRIDES))
    }


def node_values(
    sections: Iterable[tuple[str, Mapping[str, Any]]], node: str
) -> tuple[dict[str, Any], bool]:
    """What ``sections`` give the node of fully qualified name ``node``, merged as rcl and
    rclpy merge them: per node name in order of its first appearance, the later setting
    winning; and whether any section applied."""
    by_name: dict[str, dict[str, Any]] = {}
    for name, params in sections:
        by_name.setdefault(name, {}).update(params)
    merged: dict[str, Any] = {}
    found = False
    for name, params in by_name.items():
        if node_matches(name, node):
            merged.update(params)
            found = True
    return merged, found


def load_params_file(path: Path, node: str) -> dict[str, Any]:
    """The parameters a ROS 2 params file gives node ``node`` (a name, or a fully qualified
    name ``/ns/name``) as the node itself would get them: :func:`node_parameters`."""
    return node_parameters(path, params_sections(path), node)


def node_parameters(
    path: Path, sections: Iterable[tuple[str, Mapping[str, Any]]], node: str
) -> dict[str, Any]:
    """What the sections of params file ``path`` give ``node`` (:func:`node_values`), ROS's
    own parameters (``use_sim_time``, ``qos_overrides.*``) checked and left out. A file with
    no section for the node is refused, listing the sections it has."""
    sections = list(sections)
    fqn = node if node.startswith("/") else f"/{node}"
    merged, found = node_values(sections, fqn)
    if not found:
        relative = fqn[1:]
        raise ConfigError(
            f"{path}: no parameters for node '{relative if '/' not in relative else fqn}' "
            f"(expected a section '{relative}' or '{fqn}', '/**' or a wildcard name matching "
            "it, with 'ros__parameters'); found: " + shown([name for name, _ in sections])
        )
    return without_ros_parameters(merged, str(path))


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings (VALUE in YAML syntax) to a mapping."""
    result: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. mount_stiffness=1.7e6")
        try:
            value = yaml.load(text, Loader=_ParamsLoader) if text.strip() else ""
        except (yaml.YAMLError, ValueError, RecursionError):
            value = text  # not YAML (or a date like 2001-02-30): the text itself
        if isinstance(value, str):  # e.g. 'inf': a number to float(), text to YAML
            with suppress(ValueError):
                value = float(value)
        result[key.strip()] = value
    return result


def read_value(text: str, source: str) -> Any:
    """``text`` read as a params file's value (what rcl does with ``-p NAME:=VALUE``, which,
    unlike ``--set``, refuses what is no YAML value); ConfigError naming ``source``."""
    try:
        return yaml.load(text, Loader=_ParamsLoader)
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"{source}: {shown(text)} is not a YAML value ({_yaml_problem(exc)})"
        ) from None
    except (ValueError, RecursionError) as exc:
        raise ConfigError(f"{source}: {shown(text)} cannot be read ({_one_line(exc)})") from None


def config_dir() -> Path:
    """Where the packaged ``config/*.yaml`` are: env override, ament share, venv, source."""
    env = os.environ.get("VIB_TWIN_CONFIG_DIR")
    if env:
        return Path(env)
    # A source checkout (editable install) wins, so edits to config/ take effect at once.
    source = Path(__file__).resolve().parent.parent
    candidates = [source / "config"] if (source / "package.xml").is_file() else []
    candidates += [Path(p) / "share" / "vib_twin" / "config" for p in _prefixes()]
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    raise ConfigError(
        "cannot find the vib_twin config directory; looked in "
        + ", ".join(str(c) for c in candidates)
        + " (set VIB_TWIN_CONFIG_DIR)"
    )


def _prefixes() -> list[str]:
    ament = os.environ.get("AMENT_PREFIX_PATH", "")
    return [p for p in ament.split(os.pathsep) if p] + [sys.prefix]


def as_float(values: Mapping[str, ParameterValue], key: str) -> float:
    """A validated scalar parameter as float (schema-checked values are int or float)."""
    value = values[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{key} = {value!r} is not a number")
    return float(value)


def as_floats(values: Mapping[str, ParameterValue], key: str) -> list[float]:
    """A validated array parameter (a scalar counts as one value) as floats."""
    value = values[key]
    if isinstance(value, list):
        return [float(v) for v in value]
    return [as_float(values, key)]
