"""A whole parameter set as a ROS 2 params file, in the node sections the twin's nodes read."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from vib_twin.config import ParameterValue
from vib_twin.output_path import OutputWriteError, os_reason


def params_document(
    node: str, companions: Sequence[str], values: Mapping[str, ParameterValue]
) -> dict[str, Any]:
    """``{node: {ros__parameters: ...}, companion: {...}}``; a key ``companion.k`` goes to the
    companion's section, dotted names nest (``imu.x`` is ``imu: {x: ...}``)."""
    sections: dict[str, dict[str, Any]] = {node: {}}
    for key, value in sorted(values.items()):
        head, _, rest = key.partition(".")
        section, name = (head, rest) if head in companions and rest else (node, key)
        target = sections.setdefault(section, {})
        *path, leaf = name.split(".")
        for part in path:
            target = target.setdefault(part, {})
        target[leaf] = list(value) if isinstance(value, list | tuple) else value
    return {name: {"ros__parameters": params} for name, params in sections.items()}


def write_params(path: Path, header: str, document: Mapping[str, Any]) -> None:
    """The file at once (a temporary beside it, then renamed)."""
    text = header + yaml.safe_dump(dict(document), sort_keys=False, default_flow_style=None)
    partial = path.with_name(path.name + ".partial")
    try:
        partial.write_text(text, "utf8")
        partial.replace(path)
    except OSError as exc:
        partial.unlink(missing_ok=True)
        raise OutputWriteError(f"--out {path}: not written ({os_reason(exc)})") from None
