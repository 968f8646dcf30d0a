"""The autopilot's own speed, acceleration and jerk limits, read with the PARAM protocol before a flight.

Which parameters bind a stream of position + velocity + acceleration setpoints (read in the sources of the flown
binaries, PX4 752ecd3d1b and ArduPilot 90700977c5):

PX4, OFFBOARD (src/modules/mc_pos_control/MulticopterPositionControl.cpp ``Run``, PositionControl/PositionControl.cpp):
- ``MPC_XY_VEL_MAX``: ``_positionControl`` clips the horizontal velocity setpoint (our velocity + the P correction)
  to it (``ControlMath::constrainXY``). Binds.
- ``MPC_Z_VEL_MAX_UP`` / ``MPC_Z_VEL_MAX_DN``: in offboard ``Run`` overrides the constraints with them and
  ``_positionControl`` clips the vertical velocity setpoint. Bind: a plan descending faster lags by metres.
- ``MPC_TILTMAX_AIR``: ``_accelerationControl`` limits the tilt of the thrust vector (``limitTilt``): horizontal
  acceleration (feedforward + correction) <= g tan(tilt). Binds.
- ``MPC_ACC_HOR_MAX``, ``MPC_ACC_UP_MAX``, ``MPC_ACC_DOWN_MAX``: used by the flight tasks and goto smoothing only;
  an offboard trajectory setpoint bypasses them. Honoured anyway: they are the owner's configured envelope.
ArduCopter, GUIDED with position + velocity + acceleration (ArduCopter/mode_guided.cpp ``pva_control_start`` /
``pos_control_run``, libraries/AC_AttitudeControl/AC_PosControl.cpp, libraries/AP_Math/control.cpp):
- ``WPNAV_SPEED``, ``WPNAV_SPEED_UP``, ``WPNAV_SPEED_DN``, ``WPNAV_ACCEL``, ``WPNAV_ACCEL_Z`` (cm/s, cm/s^2):
  ``pva_control_start`` sets them as the position controller's limits, but GUIDED calls ``input_pos_vel_accel_*``
  with ``limit_output = false``, so they bound only the correction, not our trajectory. Honoured anyway (the
  owner's envelope; WPNAV_SPEED_DN is the descent a copter can fly through its own downwash).
- ``PSC_JERK_XY`` / ``PSC_JERK_Z`` (m/s^3): ``shape_vel_accel*`` -> ``shape_accel*`` move the target acceleration
  at most this fast, on the total (ours + correction). Bind: a faster change of our acceleration lags behind.
- ``ANGLE_MAX`` (centidegrees): the lean angle limit: horizontal acceleration <= g tan(angle). Binds.

``effective_limits`` turns what was read into ``KinematicLimits`` with a margin and names the source of every
limit, so the re-timing can say which vehicle limit bound. Margins: 15 % below the limits that bind in the
controller (PX4 clips the sum of our velocity and its P correction; ArduCopter's jerk limit and both lean-angle
limits act on our feedforward plus the correction, so the trajectory must leave room for the correction), 2 % below
the envelope limits the controller does not apply to our stream.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from mission.planning.minsnap import KinematicLimits

GRAVITY_M_S2 = 9.80665
DEFAULT_MARGIN = 0.15  # below the limits that bind our stream in the controller (BINDING)
ENVELOPE_MARGIN = 0.02  # below the owner's other limits

#: PX4 parameter -> (KinematicLimits field or None for report-only, converter to SI)
PX4_LIMIT_PARAMS: dict[str, tuple[str | None, Callable[[float], float]]] = {
    "MPC_XY_VEL_MAX": ("speed_xy_m_s", float),
    "MPC_Z_VEL_MAX_UP": ("climb_m_s", float),
    "MPC_Z_VEL_MAX_DN": ("descent_m_s", float),
    "MPC_ACC_HOR_MAX": ("accel_xy_m_s2", float),
    "MPC_ACC_UP_MAX": ("accel_up_m_s2", float),
    "MPC_ACC_DOWN_MAX": ("accel_down_m_s2", float),
    "MPC_TILTMAX_AIR": ("accel_xy_m_s2", lambda deg: GRAVITY_M_S2 * math.tan(math.radians(min(float(deg), 89.0)))),
    "MPC_XY_CRUISE": (None, float),
    # the position and heading loops' P gains (1/s): not limits, read for the pass bound (PX4_OWN_GAINS)
    "MPC_XY_P": (None, float),
    "MPC_Z_P": (None, float),
    "MC_YAW_P": (None, float),
}
#: PX4 v1.16's defaults of the gains it adds to what we send (1/s), used when the vehicle does not answer for them:
#: vel_sp = v + MPC_XY_P e (MPC_Z_P vertically, PositionControl::_positionControl); yaw rate = yawspeed +
#: MC_YAW_P x the heading error (AttitudeControl::update: the yaw gain is divided by MC_YAW_WEIGHT and the yaw
#: error multiplied by it)
PX4_OWN_GAINS = {"MPC_XY_P": 0.95, "MPC_Z_P": 1.0, "MC_YAW_P": 2.8}
#: ArduCopter parameter -> (KinematicLimits field or None, converter to SI)
ARDUPILOT_LIMIT_PARAMS: dict[str, tuple[str | None, Callable[[float], float]]] = {
    "WPNAV_SPEED": ("speed_xy_m_s", lambda cm: float(cm) / 100.0),
    "WPNAV_SPEED_UP": ("climb_m_s", lambda cm: float(cm) / 100.0),
    "WPNAV_SPEED_DN": ("descent_m_s", lambda cm: float(cm) / 100.0),
    "WPNAV_ACCEL": ("accel_xy_m_s2", lambda cm: float(cm) / 100.0),
    "WPNAV_ACCEL_Z": ("accel_up_m_s2", lambda cm: float(cm) / 100.0),
    "PSC_JERK_XY": ("jerk_xy_m_s3", float),
    "PSC_JERK_Z": ("jerk_z_m_s3", float),
    "ANGLE_MAX": ("accel_xy_m_s2", lambda cdeg: GRAVITY_M_S2 * math.tan(math.radians(min(float(cdeg) / 100.0, 89.0)))),
}
#: which parameters bind our setpoint stream in the controller's code (the others are honoured as the envelope)
BINDING = {
    "MPC_XY_VEL_MAX",
    "MPC_Z_VEL_MAX_UP",
    "MPC_Z_VEL_MAX_DN",
    "MPC_TILTMAX_AIR",
    "PSC_JERK_XY",
    "PSC_JERK_Z",
    "ANGLE_MAX",
}


def limit_params(flavour: str) -> dict[str, tuple[str | None, Callable[[float], float]]]:
    return PX4_LIMIT_PARAMS if flavour == "px4" else ARDUPILOT_LIMIT_PARAMS


@dataclass(frozen=True)
class VehicleLimits:
    """What was read (raw values by name), the effective limits with the margin, and for every limit field the
    parameter it came from."""

    flavour: str
    read: dict[str, float]
    missing: list[str]
    margin: float
    envelope_margin: float
    limits: KinematicLimits
    source: dict[str, str] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "read": {k: round(v, 6) for k, v in self.read.items()},
            "missing": self.missing,
            "margin": self.margin,
            "envelope_margin": self.envelope_margin,
            "effective": {k: round(v, 4) for k, v in self.limits.items()},
            "source": self.source,
            "binding_in_controller": sorted(n for n in self.read if n in BINDING),
        }


def effective_limits(
    flavour: str, values: dict[str, float], margin: float = DEFAULT_MARGIN, envelope_margin: float = ENVELOPE_MARGIN
) -> VehicleLimits:
    """The limits implied by the parameter ``values`` (as read), each lowered by ``margin`` (the ones in ``BINDING``)
    or ``envelope_margin`` (the others); with two sources for one field (PX4 MPC_ACC_HOR_MAX and MPC_TILTMAX_AIR)
    the tighter wins. Non-positive values mean "no limit"."""
    for name, m in (("margin", margin), ("envelope_margin", envelope_margin)):
        if not 0.0 <= m < 1.0:
            raise ValueError(f"{name} must be in [0, 1), got {m}")
    table = limit_params(flavour)
    out: dict[str, float] = {}
    source: dict[str, str] = {}
    for name, (fld, conv) in table.items():
        if fld is None or name not in values:
            continue
        v = conv(values[name])
        if not math.isfinite(v) or v <= 0:
            continue
        v *= 1.0 - (margin if name in BINDING else envelope_margin)
        if fld not in out or v < out[fld]:
            out[fld], source[fld] = v, name
    if flavour != "px4" and "accel_up_m_s2" in out:  # ArduCopter: WPNAV_ACCEL_Z is both directions
        out["accel_down_m_s2"], source["accel_down_m_s2"] = out["accel_up_m_s2"], source["accel_up_m_s2"]
    missing = [n for n in table if n not in values]
    return VehicleLimits(flavour, dict(values), missing, margin, envelope_margin, KinematicLimits(**out), source)


def fit_plan_to_vehicle(session, plan, status=None, margin: float = DEFAULT_MARGIN, timeout_s: float = 5.0):
    """Read the vehicle's limits through ``session`` (``VehicleSession.read_params``), re-time ``plan`` to them
    (``retime.retime_plan``: only the legs that exceed a limit get slower) and say so. Returns (plan, info): info
    is the flight JSON's ``limits`` (what was read, the effective limits, the plan's peaks before and after, the
    per-leg factors and the inspection duration before / after)."""
    from mission.planning.retime import plan_peaks, retime_plan

    status = status or (lambda text: None)
    names = list(limit_params(session.flavour))
    read = session.read_params(names, timeout_s)
    vl = effective_limits(session.flavour, read, margin)
    peaks_before = plan_peaks(plan)
    new_plan, timing = retime_plan(plan, vl.limits)
    info = vl.as_dict()
    info["plan_peaks"] = {k: round(v, 4) for k, v in peaks_before.items()}
    info["retimed_peaks"] = {k: round(v, 4) for k, v in plan_peaks(new_plan).items()}
    info.update(timing.as_dict())
    info["retimed"] = timing.changed
    if vl.missing:
        status(f"vehicle limits: no answer for {', '.join(vl.missing)}")
    if timing.changed:
        bound = ", ".join(f"{vl.source.get(n, n)} ({n} {getattr(vl.limits, n):.2f})" for n in timing.binding)
        n_slow = sum(leg.factor > 1.0 for leg in timing.legs)
        status(
            f"re-timed {n_slow} of {len(timing.legs)} legs to the vehicle's own limits (with margin) bound by "
            f"{bound}: inspection {timing.duration_before_s:.1f} s -> {timing.duration_after_s:.1f} s"
        )
    else:
        status(f"the plan is within the vehicle's own limits (with margin): inspection {timing.duration_after_s:.1f} s")
    return new_plan, info
