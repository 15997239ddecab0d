"""Configuration: ROS 2 params files, ``--set`` overrides and validation against a schema.

The same schema validates a params file read by the ``vib-twin`` command and the
parameters a node receives from ``--ros-args``, so both refuse a bad value with the same
message. Nested YAML mappings become dotted names (``tractor.wheelbase``), as rclpy does.
"""

from __future__ import annotations

import difflib
import math
import os
import re
import sys
from collections.abc import Iterable, Mapping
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


class _ParamsLoader(_SafeLoader):
    """``safe_load`` that also reads 1e6, 2.0e6 and 5e+2 as numbers. YAML 1.1 (PyYAML)
    wants a dot and a signed exponent, so they would be strings, while the ROS 2 params
    parser (rcl) and every engineer read them as numbers: a node given the same file
    would accept what the ``vib-twin`` command refused. Quoted scalars stay strings."""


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
    """What one configuration key accepts; ``unit`` is SI and shown in messages."""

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
        return f"{what}{' ' + bound + unit if bound else unit}"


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
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}:{where} is not valid YAML ({_one_line(exc)})") from None
    except (ValueError, RecursionError) as exc:
        # a scalar YAML resolves but Python cannot build: 2001-02-30, a 5000-digit integer
        raise ConfigError(f"{path}: a value cannot be read ({_one_line(exc)})") from None


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def load_params_file(path: Path, node_name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` (or ``/**``) in a ROS 2 params file."""
    document = read_yaml(path)
    if not isinstance(document, Mapping):
        raise ConfigError(
            f"{path}: expected a ROS 2 params file (a mapping of node names), "
            f"found {type(document).__name__}"
        )
    merged: dict[str, Any] = {}
    found = False
    for key in ("/**", node_name, f"/{node_name}"):
        section = document.get(key)
        if section is None:
            continue
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise ConfigError(f"{path}: section '{key}' has no 'ros__parameters' mapping")
        params = section["ros__parameters"]
        if params is None:  # "ros__parameters:" with nothing under it: no parameters
            params = {}
        if not isinstance(params, Mapping):
            raise ConfigError(f"{path}: '{key}.ros__parameters' must be a mapping")
        try:
            merged.update(flatten(params))
        except ConfigError as exc:
            raise ConfigError(f"{path}: section '{key}.ros__parameters': {exc}") from None
        found = True
    if not found:
        raise ConfigError(
            f"{path}: no parameters for node '{node_name}' (expected a top-level key "
            f"'{node_name}' or '/**' with 'ros__parameters'); found: "
            + shown(sorted(str(k) for k in document))
        )
    return merged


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
