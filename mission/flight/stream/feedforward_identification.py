"""The feedforward's identification manoeuvre, flown at the trajectory's start before the inspection: a horizontal
out-and-back that measures the vehicle's drag, how its velocity and heading lag ours, and so the drag share, the
acceleration lead and the heading lead sent with the inspection (the fits are in mission/flight/stream/feedforward.py)."""

from __future__ import annotations

from typing import Any

import numpy as np

from mavshared.errors import MissionError
from mavshared.frames import enu_to_ned, wrap_pi
from mission.flight.session.flight_options import FlightOptions
from mission.flight.session.link import FLAVOUR_ARDUPILOT, FLAVOUR_PX4
from mission.flight.session.session import VehicleSession
from mission.flight.stream.feedforward import (
    IDENT_LENGTH_M,
    IDENT_YAW_TURN_RAD,
    fit_linear_drag,
    fit_velocity_lag,
    fit_yaw_lag,
    identification_direction_enu,
)
from mission.flight.stream.setpoint_sources import ChainSource, HoldSource, Setpoint, TableSource, quintic_transfer

#: the drag is fed forward when the vehicle, flown without it, falls short of our velocity by more than this share
#: of it (velocity error = -deficit x v - lag x a): its loop leaves the drag to a velocity integrator that lags (real
#: PX4 SIH: deficit 0.24, lag 0.20-0.24 s; MPC_XY_VEL_I_ACC). Below it the loop holds the speed itself and a drag
#: term only runs the vehicle ahead (real ArduCopter: deficit -0.08, lag 60 ms, +0.04 x v ahead with the drag term,
#: docs/flight.md)
DRAG_DEFICIT = 0.1
#: a lag shorter than one setpoint period at 50 Hz is not led
MIN_LEAD_S = 0.02
#: how late each autopilot's heading follows a yaw + yaw-rate setpoint (the yaw error's yaw-rate term, least squares
#: over full-crane flights at speed 5, docs/flight.md): PX4 0.030-0.038 s, ArduCopter 0.069-0.072 s. The heading is
#: sent that much early if the identification's heading turn shows a lag at all (the built-in SITL: none). (Its
#: magnitude is not taken from that turn: it gave 0.13-0.32 s, the yaw acceleration dominating, and a lead that
#: large doubles the error.)
HEADING_LAG_S = {FLAVOUR_PX4: 0.03, FLAVOUR_ARDUPILOT: 0.07}
#: how far each autopilot's heading falls behind per unit of yaw acceleration (s^2), which neither takes as an
#: input: sent ahead by that much x the planned yaw acceleration (HeadingLeadSource), under the same condition as
#: the heading lead. The yaw error's yaw-acceleration term, least squares on real flights without our heading
#: feedback (PX4 SIH: 0.156-0.163 on the L9 -> R9 turn, 0.18 on the full crane), or with it (K_yaw = 2: PX4 0.104-0.110
#: x (MC_YAW_P 2.8 + 2) / 2.8 = 0.18-0.19; ArduCopter 0.141-0.143 x (ATC_ANG_YAW_P 4.5 + 2) / 4.5 = 0.20): the
#: feedback works on the error from the plan, so the lead is sized for the autopilot's own heading loop. Not sent to
#: ArduPilot yet: 0.20 s^2 took the real ArduCopter's crane yaw from 0.0168 to 0.0110 rad, but the built-in ArduPilot
#: flavour does not lag so (its turn's fits sit at the gate, 0.016-0.029 s; with the lead its yaw read 0.022 rad
#: against 0.013 without): on until that flavour models ArduCopter's heading response, it would mispredict the real
HEADING_ACCEL_LAG_S2 = {FLAVOUR_PX4: 0.17}
#: the acceleration is never sent earlier than this (a lag fit beyond it is not the attitude loop)
FEEDFORWARD_MAX_LEAD_S = 0.3
#: vehicle seconds from the end of a fit's window to the next segment, which starts then (SetpointStreaming
#: .switch_stream ``at_s``): the fit and the next source are computed meanwhile (tens of ms of the client's time; at
#: a SITL's speed-up 6, 1 s of the vehicle's is 170 ms), so the flight's timeline is the vehicle's, not its client's
FIT_MARGIN_S = 1.0


def identify_feedforward(
    s: VehicleSession,
    plan: Any,
    first: Any,
    start: Setpoint,
    home_enu: np.ndarray,
    home_local: np.ndarray,
    opts: FlightOptions,
    status,
) -> dict:
    """Stream ``first`` (the climb / transfer to the trajectory's start), a settle and a horizontal out-and-back of
    ``feedforward.IDENT_LENGTH_M`` at the plan's speed and acceleration limits in the clearest direction, then hold
    there. The way out is flown without feedforward: the vehicle's linear drag is fitted on it (attitude vs
    acceleration, feedforward.fit_linear_drag) and how its velocity follows ours (fit_velocity_lag): the drag is
    fed forward if the velocity falls short in proportion to speed (``DRAG_DEFICIT``). The way back is flown with that
    feedforward: the remaining lag is fitted on it and becomes the acceleration lead (if above ``MIN_LEAD_S``). Returns the
    feedforward's parameters and the fits, and when the inspection is to start (``next_segment_at_s``, vehicle time:
    ``FIT_MARGIN_S`` after the last window). Without a clear direction or too few samples: no feedforward, said so."""
    vlim = plan.config.vehicle
    want = "OFFBOARD" if s.flavour == FLAVOUR_PX4 else "GUIDED"
    ends = [0.0]  # the end of the last window (vehicle time)

    def none() -> dict:
        return {
            "c_per_s": 0.0,
            "lead_s": 0.0,
            "heading_lead_s": 0.0,
            "heading_accel_lead_s2": 0.0,
            "identified": False,
            "next_segment_at_s": ends[0] + FIT_MARGIN_S,
        }

    def run(chain: ChainSource, until: str, extra_s: float, at_s: float | None = None) -> tuple[float, dict]:
        """Stream ``chain`` (from ``at_s`` if given) until ``extra_s`` after its segment ``until`` starts; (t0, the
        telemetry stamped within [t0, that end]): the fits take a fixed window of the vehicle's time, not the
        samples that arrived by then."""
        t0 = s.switch_stream(chain, at_s) if s.streaming else s.start_stream(chain)
        t_end = ends[0] = t0 + chain.start_of(until) + extra_s
        s.capture = {"pos": [], "att": []}

        def done() -> bool:
            if s.state.mode != want:
                raise MissionError(
                    f"the autopilot left {want} for {s.state.mode} before the inspection"
                    + (f": {s.state.last_text}" if s.state.last_text else "")
                )
            # the window is whole once both streams have passed its end (telemetry comes in its own order)
            return min(s.state.pos_t_s or 0.0, s.state.yaw_t_s or 0.0) >= t_end

        try:
            s.wait(done, t_end - (s.now() or 0.0) + 30.0, "the feedforward's identification manoeuvre")
        finally:
            cap, s.capture = s.capture, None
        return t0, {k: [r for r in rows if t0 <= r[0] <= t_end] for k, rows in cap.items()}

    settle = HoldSource("settle", start.pos_ned_m, start.yaw_ned_rad, opts.settle_s)
    d_enu = identification_direction_enu(plan)
    if d_enu is None:
        status("feedforward: no clear direction for the identification at the start: no drag feedforward, no lead")
        run(ChainSource([first, settle, HoldSource("hold", start.pos_ned_m, start.yaw_ned_rad)]), "hold", 0.0)
        return none()
    p_out = start.pos_ned_m + enu_to_ned(d_enu * IDENT_LENGTH_M)
    kw = dict(v_max_m_s=vlim.max_speed_m_s, a_max_m_s2=vlim.max_acceleration_m_s2, rate_hz=opts.rate_hz)
    yaw0, yaw1 = start.yaw_ned_rad, float(wrap_pi(start.yaw_ned_rad + IDENT_YAW_TURN_RAD))  # does the heading lag?
    out = quintic_transfer("identify-out", start.pos_ned_m, yaw0, p_out, yaw1, **kw)
    t0, cap = run(ChainSource([first, settle, out, HoldSource("hold-out", p_out, yaw1)]), "hold-out", 0.5)
    pos = np.array(cap["pos"], dtype=float).reshape(-1, 4)
    att = np.array(cap["att"], dtype=float).reshape(-1, 4)
    t_out = t0 + first.duration_s + opts.settle_s
    yaw_lags = [fit_yaw_lag(att[:, 0], att[:, 3], t_out + out.t_s, out.yaw, out.yaw_rate)]
    m = pos[:, 0] >= t_out
    drag = fit_linear_drag(pos[m, 0], pos[m, 1:4], att[:, 0], att[:, 1:4]) if len(att) > 2 else None
    lag_out = fit_velocity_lag(pos[:, 0], pos[:, 1:4], t_out + out.t_s, out.vel, out.acc)
    # the drag is fed forward where the vehicle's own loop leaves a speed deficit to it (DRAG_DEFICIT)
    share = 1.0 if lag_out is not None and lag_out.deficit > DRAG_DEFICIT else 0.0
    c_ff = share * drag.c_per_s if drag is not None else 0.0
    back0 = quintic_transfer("identify-back", p_out, yaw1, start.pos_ned_m, yaw0, **kw)
    back = TableSource(
        "identify-back", back0.t_s, back0.pos, back0.vel, back0.acc + c_ff * back0.vel, back0.yaw, back0.yaw_rate
    )
    t1, cap = run(ChainSource([back, HoldSource("hold", start.pos_ned_m, yaw0)]), "hold", 0.5, ends[0] + FIT_MARGIN_S)
    pos = np.array(cap["pos"], dtype=float).reshape(-1, 4)
    att = np.array(cap["att"], dtype=float).reshape(-1, 4)
    lag = fit_velocity_lag(pos[:, 0], pos[:, 1:4], t1 + back0.t_s, back0.vel, back0.acc)
    yaw_lags.append(fit_yaw_lag(att[:, 0], att[:, 3], t1 + back0.t_s, back0.yaw, back0.yaw_rate))
    if drag is None or lag is None or lag_out is None:
        status("feedforward: the identification gave too few samples: no drag feedforward, no lead")
        return none()
    lead = float(np.clip(lag.lag_s, 0.0, FEEDFORWARD_MAX_LEAD_S)) if lag.lag_s > MIN_LEAD_S else 0.0
    heading_lags = [x for x in yaw_lags if x is not None]
    heading_lags_at_all = bool(heading_lags) and min(heading_lags) > MIN_LEAD_S
    yaw_lead = HEADING_LAG_S.get(s.flavour, 0.0) if heading_lags_at_all else 0.0
    yaw_accel_lead = HEADING_ACCEL_LAG_S2.get(s.flavour, 0.0) if heading_lags_at_all else 0.0
    status(
        f"feedforward: drag {drag.c_per_s:.3f} 1/s (rms {drag.rms_residual_m_s2:.2f} m/s^2, {drag.samples} samples "
        f"up to {drag.speed_max_m_s:.1f} m/s), {share:g} of it fed forward; acceleration lead {lead * 1000:.0f} ms, "
        f"heading lead {yaw_lead * 1000:.0f} ms + {yaw_accel_lead:g} s^2 x yaw acceleration"
    )
    return {
        "c_per_s": round(c_ff, 4),
        "lead_s": round(lead, 3),
        "heading_lead_s": yaw_lead,
        "heading_accel_lead_s2": yaw_accel_lead,
        "identified": True,
        "drag_share": share,
        "heading_lag_fits_s": [None if x is None else round(x, 4) for x in yaw_lags],
        "drag_fit": drag.as_dict(),
        "lag_fit_without_drag_term": lag_out.as_dict(),
        "lag_fit": lag.as_dict(),
        "direction_enu": [round(float(x), 3) for x in d_enu],
        "length_m": IDENT_LENGTH_M,
        "duration_s": round(out.duration_s + back.duration_s, 3),
        "next_segment_at_s": ends[0] + FIT_MARGIN_S,
    }
