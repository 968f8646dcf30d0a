"""A plan's mission, fence and rally point uploaded and verified one after another (``upload_verified`` each)."""

from __future__ import annotations

import time

from mavshared.mission_item import MISSION_TYPE_FENCE, MISSION_TYPE_MISSION, MISSION_TYPE_RALLY
from mission.flight.transfer.verified_upload import upload_verified


def upload_mission_set(link, mission_set, flavour: str, progress=None) -> dict:
    """Mission, fence and rally, each with upload_verified; returns counts and the link time taken. `progress`:
    (label, done, total) for every item up and back, e.g. a TransferProgress."""
    out = {}
    for name, items, mtype in (
        ("mission", mission_set.mission, MISSION_TYPE_MISSION),
        ("fence", mission_set.fence, MISSION_TYPE_FENCE),
        ("rally", mission_set.rally, MISSION_TYPE_RALLY),
    ):
        if not items:
            out[name] = {"items": 0, "verified": True, "wall_s": 0.0}
            continue
        t = time.perf_counter()
        reports: list = []
        back = upload_verified(link, items, mtype, flavour=flavour, progress=progress, reports=reports)
        out[name] = {
            "items": len(items),
            "read_back": len(back),
            "verified": True,
            "wall_s": round(time.perf_counter() - t, 3),
            "resends": sum(r.timeouts for r in reports),
            "restarts": sum(r.restarts for r in reports),
        }
    return out
