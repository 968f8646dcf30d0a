"""Crane Mission: plan, fly and review UAV inspections of port portal cranes.

The data flows down: planning (scene -> camera -> voxel -> route -> correction -> corridor -> minsnap -> metrics),
then flight (build -> link -> upload -> offboard), then outputs (export, record, report); the CLI (mission/cli.py)
runs them through mission/commands/. The mission item, signing and errors are mavshared's (shared with sitl).
"""

from typing import Any

__all__ = ["min_snap"]


def __getattr__(name: str) -> Any:
    """``mission.min_snap`` on first use (PEP 562): importing ``mission`` (the CLI's ``--help``) loads no solver."""
    if name == "min_snap":
        from mission.planning.minsnap import min_snap

        return min_snap
    raise AttributeError(f"module 'mission' has no attribute {name!r}")
