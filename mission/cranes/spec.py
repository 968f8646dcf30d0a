"""The config's ``crane`` block: which parametric type, its dimensions and its pose, and its expansion into the
config's ``solids`` and ``vulnerable_points`` (run by ``mission/config.py`` before it validates).

A config gives either ``crane`` or ``solids`` + ``vulnerable_points``. A plan file records both (the crane it was
planned for and the solids planned around): read back, the recorded solids and points must be the crane's own
expansion, so a plan made with other crane geometry is refused rather than flown against the wrong structure.
"""

from __future__ import annotations

import json
from typing import Annotated, Any

from pydantic import Field, TypeAdapter, ValidationError

from mavshared.yaml_config import field_path
from mission.cranes.portal_jib import PortalJibCrane
from mission.cranes.rtg import RtgCrane
from mission.cranes.sts import StsCrane

CraneSpec = Annotated[PortalJibCrane | StsCrane | RtgCrane, Field(discriminator="type")]
_SPEC: TypeAdapter[PortalJibCrane | StsCrane | RtgCrane] = TypeAdapter(CraneSpec)
TYPES = ("portal_jib", "sts", "rtg")


def _same(a: object, b: object) -> bool:
    return bool(json.loads(json.dumps(a)) == json.loads(json.dumps(b)))


def expand_crane(data: Any) -> Any:
    """``data`` (a config mapping) with its ``crane`` block's solids and vulnerable points filled in; ValueError,
    one line naming the crane's field, for a bad block or a pose the crane cannot take."""
    if not isinstance(data, dict) or data.get("crane") is None:
        return data
    block = data["crane"]
    if isinstance(block, dict) and block.get("type") not in TYPES:
        raise ValueError(f"crane.type: {block.get('type')!r} is not one of {', '.join(TYPES)}")
    try:
        spec = _SPEC.validate_python(block)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(k for k in err["loc"] if k not in TYPES)
        msg = err["msg"].removeprefix("Value error, ")
        if loc:
            raise ValueError(f"crane.{field_path(loc, block)}: {msg}") from None
        raise ValueError(f"crane.{msg}" if msg.startswith(("pose.", "dimensions")) else f"crane: {msg}") from None
    solids, points = spec.expand()
    given = {k: data[k] for k in ("solids", "vulnerable_points") if k in data}
    if given and not (_same(given.get("solids"), solids) and _same(given.get("vulnerable_points"), points)):
        raise ValueError(
            f"crane: solids / vulnerable_points given beside a {spec.type} crane are not its own: give the crane "
            "block or the solids and points, not both"
        )
    return {**data, "solids": solids, "vulnerable_points": points}
