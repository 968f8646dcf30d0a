"""A YAML config file read and validated with pydantic, every failure one line naming the file and the field.

Both the crane config (mission/config.py) and the vehicle config (sitl/vehicle/config.py) load this way.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from mavshared.errors import ConfigError

Model = TypeVar("Model", bound=BaseModel)


def field_path(loc: tuple[int | str, ...], data: object) -> str:
    """Turn pydantic's location tuple into ``solids[3].radius_m`` (named list entries where possible)."""
    parts: list[str] = []
    node = data
    for key in loc:
        if isinstance(key, int):
            label = f"[{key}]"
            if isinstance(node, list) and key < len(node) and isinstance(node[key], dict) and "name" in node[key]:
                label = f"[{key}:{node[key]['name']}]"
            parts.append(label)
            node = node[key] if isinstance(node, list) and key < len(node) else None
        elif key in ("box", "cylinder", "mesh", "point_cloud") and parts:
            continue  # discriminator tag, not a field
        else:
            parts.append(("." if parts else "") + str(key))
            node = node.get(key) if isinstance(node, dict) else None
    return "".join(parts) or "config"


def read_yaml(path: Path, error: type[ConfigError] = ConfigError) -> Any:
    """The parsed YAML of ``path``; ``error`` (one line) if it cannot be read or is not YAML."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(f"{path}: cannot read config ({exc.strerror or exc})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise error(f"{path}: not valid YAML{where}") from None


def validate(model: type[Model], data: object, source: str, error: type[ConfigError] = ConfigError) -> Model:
    """``model`` validated from ``data``; ``error`` naming the first bad field (and how many more there are)."""
    if not isinstance(data, dict):
        raise error(f"{source}: expected a mapping at the top level")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        more = f" (+{exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
        msg = err["msg"].removeprefix("Value error, ")
        where = f"{field_path(err['loc'], data)}: " if err["loc"] else ""  # a whole-model error names its own fields
        raise error(f"{source}: {where}{msg}{more}") from None
