"""A plan on disk: ``plan.json`` in a directory (trajectory coefficients and segment times, viewpoints, paths).

Written atomically (a temporary directory renamed into place), so a failed run leaves nothing half-written, and
compact (no indentation), as json.dumps writes it fastest.
Positions are ENU metres about the config's site; the config itself is embedded so the plan is self-contained.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mavshared.errors import MissionError
from mission.config import parse_config
from mission.planning.camera import CameraModel, Viewpoint
from mission.planning.corridor import CorridorBox
from mission.planning.energy import EnergyBudget, SortieSplit
from mission.planning.metrics import TrajectoryMetrics
from mission.planning.pipeline import Plan
from mission.planning.route import Leg
from mission.planning.trajectory import PiecewisePolynomial

PLAN_FILE = "plan.json"
FORMAT_VERSION = 1


def _listed(a: ArrayLike) -> Any:
    """An array as nested JSON lists."""
    return np.asarray(a).tolist()


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    arr = _listed
    return {
        "format": "crane-mission-plan",
        "version": FORMAT_VERSION,
        "frame": "ENU metres about config.site (east, north, up)",
        "config": plan.config.model_dump(mode="json"),
        "crane": None if plan.config.crane is None else plan.config.crane.summary(),  # the pose planned for
        "camera": {k: float(v) for k, v in vars(plan.camera).items()},
        "start_enu_m": arr(plan.start_enu_m),
        "viewpoints": [
            {
                "name": v.name,
                "part": v.part,
                "target_enu_m": arr(v.target_enu_m),
                "position_enu_m": arr(v.position_enu_m),
                "outward_enu": arr(v.outward_enu),
                "working_distance_m": v.working_distance_m,
                "adjusted_deg": v.adjusted_deg,
                "clearance_m": v.clearance_m,
            }
            for v in plan.viewpoints
        ],
        "viewpoint_times_s": arr(plan.viewpoint_times_s),
        "exposure_times_s": arr(plan.exposure_times_s),  # derived (hover middle or pass); not read back
        "legs": [
            {
                "from": leg.start_name,
                "to": leg.end_name,
                "grid_path_enu_m": arr(leg.grid_path_enu_m),
                "pruned_enu_m": arr(leg.pruned_enu_m),
                "corrected_enu_m": arr(corr),
            }
            for leg, corr in zip(plan.legs, plan.corrected_legs)
        ],
        "corridors": [
            [
                {
                    "center_enu_m": arr(b.center_enu_m),
                    "axes_enu": arr(b.axes_enu),
                    "half_extent_m": arr(b.half_extent_m),
                }
                for b in boxes
            ]
            for boxes in plan.corridors
        ],
        "trajectory_before": plan.before.to_dict(),
        "trajectory_after": plan.after.to_dict(),
        "metrics_before": plan.before_metrics.as_dict(),
        "metrics_after": plan.after_metrics.as_dict(),
        "corridor_contained": plan.corridor_contained,
        "timings_ms": plan.timings_ms,
        "warnings": list(plan.warnings),
        **_sorties_to_dict(plan),
    }


def _sorties_to_dict(plan: Plan) -> dict[str, Any]:
    """The energy budget, and a split plan's sorties (each a plan of its own) and why: only what the plan has."""
    out: dict[str, Any] = {}
    if plan.energy is not None:
        out["energy"] = plan.energy.as_dict()
    if plan.sorties:
        out["sorties"] = [plan_to_dict(s) for s in plan.sorties]
    if plan.split is not None:
        out["split"] = plan.split.as_dict()
    return out


def _energy_from_dict(data: dict[str, Any] | None) -> EnergyBudget | None:
    if data is None:
        return None
    return EnergyBudget(data["flight_j"], data["takeoff_landing_j"], data["battery_j"], data["reserve_j"])


def plan_from_dict(data: dict[str, Any], source: str = "plan") -> Plan:
    if data.get("format") != "crane-mission-plan":
        raise MissionError(f"{source}: not a crane-mission plan file")
    if data.get("version") != FORMAT_VERSION:
        raise MissionError(f"{source}: plan format version {data.get('version')} (expected {FORMAT_VERSION})")
    a = np.asarray
    legs = [Leg(d["from"], d["to"], a(d["grid_path_enu_m"]), a(d["pruned_enu_m"])) for d in data["legs"]]
    return Plan(
        config=parse_config(data["config"], source + ":config"),
        camera=CameraModel(**data["camera"]),
        viewpoints=[
            Viewpoint(
                v["name"],
                v["part"],
                a(v["target_enu_m"]),
                a(v["position_enu_m"]),
                a(v["outward_enu"]),
                v["working_distance_m"],
                v["adjusted_deg"],
                v["clearance_m"],
            )
            for v in data["viewpoints"]
        ],
        start_enu_m=a(data["start_enu_m"]),
        legs=legs,
        corrected_legs=[a(d["corrected_enu_m"]) for d in data["legs"]],
        corridors=[
            [CorridorBox(a(b["center_enu_m"]), a(b["axes_enu"]), a(b["half_extent_m"])) for b in boxes]
            for boxes in data["corridors"]
        ],
        before=PiecewisePolynomial.from_dict(data["trajectory_before"]),
        after=PiecewisePolynomial.from_dict(data["trajectory_after"]),
        before_metrics=TrajectoryMetrics(**data["metrics_before"]),
        after_metrics=TrajectoryMetrics(**data["metrics_after"]),
        corridor_contained=bool(data["corridor_contained"]),
        viewpoint_times_s=a(data["viewpoint_times_s"]),
        timings_ms=dict(data.get("timings_ms", {})),
        warnings=list(data.get("warnings", [])),
        energy=_energy_from_dict(data.get("energy")),
        sorties=[plan_from_dict(d, f"{source}: sortie {k + 1}") for k, d in enumerate(data.get("sorties", []))],
        split=SortieSplit(**data["split"]) if "split" in data else None,
    )


def save_plan(plan: Plan, out_dir: str | Path) -> Path:
    """Write ``out_dir/plan.json`` atomically; returns its path."""
    out_dir = Path(out_dir)
    text = json.dumps(plan_to_dict(plan))  # compact: the C encoder (indent takes the pure-Python one, 3 times slower)
    tmp = None
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
        (tmp / PLAN_FILE).write_text(text, encoding="utf-8")
        out_dir.mkdir(exist_ok=True)
        os.replace(tmp / PLAN_FILE, out_dir / PLAN_FILE)
    except OSError as exc:
        raise MissionError(f"{out_dir}: cannot write the plan ({exc.strerror or exc})") from None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return out_dir / PLAN_FILE


def load_plan(path: str | Path) -> Plan:
    """Read a plan from a plan directory or a ``plan.json`` file."""
    path = Path(path)
    file = path / PLAN_FILE if path.is_dir() else path
    try:
        data = json.loads(file.read_text())
    except OSError as exc:
        raise MissionError(f"{file}: cannot read plan ({exc.strerror or exc})") from None
    except json.JSONDecodeError as exc:
        raise MissionError(f"{file}: not valid JSON (line {exc.lineno})") from None
    try:
        return plan_from_dict(data, str(file))
    except (KeyError, TypeError, ValueError) as exc:
        raise MissionError(f"{file}: malformed plan ({type(exc).__name__}: {exc})") from None
