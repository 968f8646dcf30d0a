"""CSV of ``sample_setpoints``: ENU about the crane site and the vehicle's local NED about home."""

from __future__ import annotations

import csv
import io

import numpy as np

from mavshared.errors import MissionError
from mission.flight.items.build import MissionSet
from mission.outputs.files.geometry import home_enu_m
from mission.planning.pipeline import Plan

CSV_RATE_HZ = 20.0

CSV_COLUMNS = (
    "t_s",
    "e_m",
    "n_m",
    "u_m",
    "ve_m_s",
    "vn_m_s",
    "vu_m_s",
    "ae_m_s2",
    "an_m_s2",
    "au_m_s2",
    "yaw_enu_rad",
    "yaw_rate_enu_rad_s",
    "north_m",
    "east_m",
    "down_m",
    "v_north_m_s",
    "v_east_m_s",
    "v_down_m_s",
    "a_north_m_s2",
    "a_east_m_s2",
    "a_down_m_s2",
    "yaw_ned_rad",
    "yaw_rate_ned_rad_s",
)


def setpoints_csv(plan: Plan, mission_set: MissionSet | None = None, rate_hz: float = CSV_RATE_HZ) -> str:
    """``sample_setpoints`` as CSV: ENU about the crane site, NED about the vehicle's home (its local origin)."""
    from mission.flight.stream.setpoints import sample_setpoints

    if not rate_hz > 0:
        raise MissionError(f"--rate-hz: {rate_hz} must be > 0")
    sp = sample_setpoints(plan, rate_hz)
    ned = sp.local_ned(home_enu_m(plan, mission_set))
    table = np.column_stack(
        [
            sp.t_s,
            sp.pos_enu_m,
            sp.vel_enu_m_s,
            sp.acc_enu_m_s2,
            sp.yaw_enu_rad,
            sp.yaw_rate_enu_rad_s,
            ned["pos_ned_m"],
            ned["vel_ned_m_s"],
            ned["acc_ned_m_s2"],
            ned["yaw_ned_rad"],
            ned["yaw_rate_ned_rad_s"],
        ]
    )
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for row in table:
        w.writerow([f"{row[0]:.4f}"] + [f"{v:.6f}" for v in row[1:]])
    return buf.getvalue()
