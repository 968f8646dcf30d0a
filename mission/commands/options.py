"""What the flying subcommands read the same way: --autopilot, the plan argument, the signing key; status lines."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mavshared.errors import MissionError


def flavour_arg(value: str | None) -> str | None:
    if value is None:
        return None
    if value not in ("px4", "ardupilot"):
        raise MissionError(f"--autopilot: {value!r} is not px4 or ardupilot", exit_code=2)
    return value


def load_plan_arg(path: str | Path):
    from mission.planning.plan_io import load_plan

    p = Path(path)
    if not p.exists():
        raise MissionError(f"plan: {p}: no such file or directory", exit_code=2)
    return load_plan(p)


def signing_key_arg(args) -> bytes | None:
    """The key of ``--signing-key`` / ``--signing-key-file`` / ``$MISSION_SIGNING_KEY`` (mavshared/signing.py)."""
    from mavshared.signing import key_from_options

    return key_from_options(getattr(args, "signing_key", None), getattr(args, "signing_key_file", None))


def add_signing_args(p: argparse.ArgumentParser) -> None:
    from mavshared.signing import KEY_ENV

    p.add_argument(
        "--signing-key",
        metavar="HEX",
        help="MAVLink 2 signing: the vehicle's 32-byte key as 64 hex digits: sign what we send, take only "
        f"what is signed with it (argv shows in ps: prefer --signing-key-file or ${KEY_ENV})",
    )
    p.add_argument(
        "--signing-key-file",
        metavar="PATH",
        help="the signing key from a file (64 hex digits, or exactly 32 raw bytes)",
    )


def status_line(text: str) -> None:
    print(f"mission: {text}", file=sys.stderr, flush=True)


def crane_pose_line(plan) -> None:
    """Before a flight or an upload: the pose a parametric crane was planned for is what must be true on site."""
    crane = plan.config.crane if plan is not None else None
    if crane is not None:
        status_line(
            f"the crane must be parked: {crane.parked(plan.config.site.heading_deg)} (the pose the plan was made for)"
        )


def add_sortie_arg(p: argparse.ArgumentParser, what: str, more: str = "") -> None:
    p.add_argument(
        "--sortie",
        type=int,
        metavar="K",
        help=f"{what} sortie K (1-based) of a plan split into battery sorties (mission plan prints them){more}",
    )


def sortie_arg(plan, k: int | None, allow_all: bool = False):
    """The plan of ``--sortie K`` (mission/planning/sorties.py ``select_sortie``)."""
    from mission.planning.sorties import select_sortie

    return select_sortie(plan, k, allow_all)
