"""Rerun recordings (.rrd) of a plan and of its flights, for reviewers who want to look rather than read numbers.

Everything is in ENU metres about the crane site (``world`` is RIGHT_HAND_Z_UP) on one timeline, ``sim_time``:
the simulated (autopilot) clock of the flights; for a plan alone, the trajectory's own time. When an offboard
flight log is given, the planned trajectory is shifted to the time its inspection started (the flight log's
"inspection scheduled" event), so planned and flown positions line up on the timeline.

Entities (the tests read these back):
  world/crane/boxes (Boxes3D, rotated), world/crane/cylinders (Cylinders3D), world/voxels (optional Points3D),
  world/path/astar, world/path/corrected (LineStrips3D), world/corridors (Boxes3D, one per segment),
  world/trajectory/before, world/trajectory/after (LineStrips3D, one 2-point strip per sample interval, coloured
  by speed), world/trajectory/vehicle (Points3D over time), world/targets, world/viewpoints (Points3D, labelled),
  world/cameras/<name> (Transform3D + Pinhole frustum aimed at its vulnerable point, image plane at d_work),
  world/flights/<flight>/track, .../captures; plots/deviation/*, plots/speed/*, plots/working_distance/*,
  plots/tracking_error/*, plots/thrust/m1..m4 (Scalars).

The plan is drawn by scene.py, the flights by flights.py, the columns both send by
columns.py; the look (colours, blueprint) is layout.py's, the flights as read flight_series.py's, the viewer
viewer.py's.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mission.outputs.flight_series import (
    as_flight_logs,
    home_of,
    inspection_start_s,
    truth_arrays,
)
from mission.outputs.recording.flights import log_flight, log_truth
from mission.outputs.recording.layout import (
    APPLICATION_ID,
    PlayStateName,
    blueprint,
)
from mission.outputs.recording.scene import log_scene, log_trajectories
from mission.outputs.recording.viewer import spawn_viewer
from mission.planning.pipeline import Plan

# ---------------------------------------------------------------------------------------------------------
# Logging
# ---------------------------------------------------------------------------------------------------------


def _record(
    plan: Plan,
    out_path: str | Path,
    flight_logs: Any,
    truth_log: Any,
    spawn: bool,
    voxels: bool,
    play_state: PlayStateName = "paused",
    until_s: float = math.inf,
) -> Path:
    import rerun as rr

    out = Path(out_path)
    if out.suffix != ".rrd":
        raise MissionError(f"{out}: a Rerun recording must end in .rrd")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MissionError(f"{out}: cannot write ({exc.strerror or exc})") from None
    logs = as_flight_logs(flight_logs)
    truth = truth_arrays(truth_log)
    starts_s = (inspection_start_s(log) for _, log in logs)
    offset = next((t for t in starts_s if t is not None), 0.0)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".rrd", dir=out.parent)
    os.close(fd)
    rec = rr.RecordingStream(APPLICATION_ID, make_default=False, make_thread_default=False)
    try:
        rec.save(tmp)
        seen: dict[str, Any] = {}  # which plots got data, and the working distances (the blueprint's views and ranges)
        log_scene(rec, plan, voxels)
        log_trajectories(rec, plan, offset, seen, until_s)
        samples = plan.after.evaluate(np.linspace(0.0, plan.after.duration_s, 4000))
        homes = None
        for name, log in logs:
            if log_flight(rec, plan, name, log, samples, seen) is not None and homes is None:
                homes = home_of(plan, log.meta)
        if truth is not None:
            log_truth(rec, plan, truth, homes, seen)
        rec.send_blueprint(
            blueprint(bool(logs), truth is not None, plan, seen, play_state), make_active=True, make_default=True
        )
        rec.flush()
        rec.disconnect()
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a recording is for sharing
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    if spawn:
        spawn_viewer(out)
    return out


def record_plan(plan: Plan, path: str | Path, *, voxels: bool = False, spawn: bool = False) -> Path:
    """Write the plan's recording (crane, voxels optionally, A* and corrected paths, corridors, trajectories,
    cameras, deviation/speed/working distance over trajectory time) to ``path`` (.rrd), atomically."""
    return _record(plan, path, None, None, spawn, voxels)


def record_demo(
    plan: Plan,
    out_path: str | Path,
    flight_logs: Any = None,
    truth_log: Any = None,
    spawn: bool = False,
    *,
    voxels: bool = False,
    play_state: PlayStateName = "paused",
    until_s: float = math.inf,
) -> Path:
    """The plan plus its flights: ``flight_logs`` a FlightLog, a path to one, or a list/dict of them (dict keys
    name the flights); ``truth_log`` the SITL's TruthLog (or its ``as_arrays()``) for the motor thrusts and the
    true track (or a path to an .npz of it). Written atomically to ``out_path`` (.rrd); ``spawn`` then opens the
    viewer on it. ``play_state`` "following" opens the viewer at the recording's end instead of its start;
    ``until_s`` ends the plan's timed series there (with logs cut there too: a picture of the flight at that time)."""
    return _record(plan, out_path, flight_logs, truth_log, spawn, voxels, play_state, until_s)
