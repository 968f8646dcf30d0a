"""The config's ``crane`` block: which parametric type, its dimensions and its pose, and its expansion into the
config's ``solids`` and ``vulnerable_points`` (run by ``mission/config.py`` before it validates).

A config gives either ``crane`` or ``solids`` + ``vulnerable_points``, or ``crane`` and extra ``solids`` beside it
(what stands near the crane: a container stack, a light mast, a mesh of the ship), planned around after the crane's
own and named apart from them. A plan file records the block and every solid planned around, the crane's first:
read back, they must begin with the crane's own expansion (and the points be its own), so a plan made with other
crane geometry is refused rather than flown against the wrong structure.
"""

from __future__ import annotations

import functools
import json
from typing import Annotated, Any

from pydantic import Field, TypeAdapter, ValidationError

from mavshared.yaml_config import field_path
from mission.cranes.parts import CraneType

TYPES = ("portal_jib", "sts", "rtg")


@functools.cache
def _spec() -> TypeAdapter[CraneType]:
    """The union of the crane types, by ``type``: imported with the first ``crane`` block, so a config of solids
    loads none of them."""
    from mission.cranes.portal_jib import PortalJibCrane
    from mission.cranes.rtg import RtgCrane
    from mission.cranes.sts import StsCrane

    union = Annotated[PortalJibCrane | StsCrane | RtgCrane, Field(discriminator="type")]
    return TypeAdapter(union)


def _same(a: object, b: object) -> bool:
    return bool(json.loads(json.dumps(a)) == json.loads(json.dumps(b)))


def expand_crane(data: Any) -> Any:
    """``data`` (a config mapping) with its ``crane`` block validated (the crane type's spec) and its solids and
    vulnerable points filled in; ValueError, one line naming the crane's field, for a bad block or a pose the crane
    cannot take."""
    if not isinstance(data, dict) or data.get("crane") is None:
        return data
    block = data["crane"]
    if isinstance(block, dict) and block.get("type") not in TYPES:
        raise ValueError(f"crane.type: {block.get('type')!r} is not one of {', '.join(TYPES)}")
    try:
        spec = _spec().validate_python(block)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(k for k in err["loc"] if k not in TYPES)
        msg = err["msg"].removeprefix("Value error, ")
        if loc:
            raise ValueError(f"crane.{field_path(loc, block)}: {msg}") from None
        raise ValueError(f"crane.{msg}" if msg.startswith(("pose.", "dimensions")) else f"crane: {msg}") from None
    solids, points = spec.expand()
    if "vulnerable_points" in data and not _same(data["vulnerable_points"], points):
        raise ValueError(_NOT_ITS_OWN.format(spec.type))
    given = data.get("solids") or []
    if not isinstance(given, list):
        return {**data, "crane": spec, "solids": given, "vulnerable_points": points}  # the config's validation names it
    recorded = len(given) >= len(solids) and _same(given[: len(solids)], solids)  # a plan file's: the crane's first
    extra = given[len(solids) :] if recorded else given
    own = {s["name"] for s in solids}
    clash = sorted({str(s.get("name")) for s in extra if isinstance(s, dict)} & own)
    if clash:
        raise ValueError(_NOT_ITS_OWN.format(spec.type) + f" (solid {clash[0]!r} is the crane's)")
    return {**data, "crane": spec, "solids": [*solids, *extra], "vulnerable_points": points}


_NOT_ITS_OWN = (
    "crane: solids / vulnerable_points given beside a {} crane are not its own: give the crane block (with extra "
    "solids named apart from its own) or the solids and points, not both"
)
