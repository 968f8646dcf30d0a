"""The autopilot's geofence failsafe on the uploaded fence: PX4's ``GF_*`` and ArduCopter's ``FENCE_*``, as the real
binaries do it (measured with bench/fence_breach.py: a vehicle streamed straight across the inclusion polygon that
``mission upload`` puts there, at 3 m/s, default parameters; docs/sitl.md "Geofence").

PX4 v1.16 SIH (GF_ACTION 2 Hold, GF_PREDICT 0): the breach is seen on the position estimate crossing the boundary
(the STATUSTEXT came 0.34 m out at 3.1 m/s): critical "Geofence: approaching or outside geofence", critical
"Failsafe activated", then Hold (AUTO.LOITER) just inside the point where it left the fence: in two flights the
vehicle stopped 1.5-1.8 m out and flew back to hold 0.2-0.6 m inside (its estimate wandering +-0.3 m). GF_ACTION 3 Return, 5 Land (not measured: the same texts, that mode); 4 Terminate
(not measured: the motors stop); 1 the warning only. GF_MAX_HOR_DIST / GF_MAX_VER_DIST (> 0) add PX4's failsafe
cylinder about home.

ArduCopter 4.7-dev (FENCE_ENABLE 0 by default): nothing at all, the vehicle flew on 18.7 m out. FENCE_ENABLE 1
(FENCE_TYPE 7, FENCE_ACTION 1): at the boundary (0.13 m out) the mode went to RTL with notice "Polygon fence
breached", then info "Manual recovery started"; back inside, notice "Fence breach cleared". The names follow
AC_Fence::get_fence_names ("Max Alt", "Circle", "Polygon": only "Polygon" was measured); FENCE_TYPE's circle
(FENCE_RADIUS about home) and maximum altitude (FENCE_ALT_MAX) are checked too. FENCE_ACTION 2 Land; 3 and 5
(SmartRTL, which the SITL does not have) RTL and Land; 4 (Brake) Land; 0 report only.

Not modelled: PX4's GF_PREDICT, ArduCopter's pre-arm fence checks, FENCE_AUTOENABLE, DO_FENCE_ENABLE, the union
option, exclusion-zone return points.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mavshared.fence import Fence, FenceError, fence_from_items
from sitl.link.statustext import SEV_CRITICAL, SEV_INFO

SEV_NOTICE = 5
#: how often the fence is checked (s of simulated time): PX4's navigator and ArduCopter's fence_check run at 10 Hz
CHECK_PERIOD_S = 0.1
#: PX4's Hold after a breach: this far further inside than the last point inside, on the line from where the breach
#: was seen
#: (measured: the real SIH held 0.2-0.6 m inside the boundary it crossed)
HOLD_INSIDE_M = 0.5
#: ArduCopter FENCE_TYPE bits and AC_Fence's names for them
AP_FENCE_ALT_MAX, AP_FENCE_CIRCLE, AP_FENCE_POLYGON = 1, 2, 4
AP_FENCE_NAMES = {AP_FENCE_ALT_MAX: "Max Alt", AP_FENCE_CIRCLE: "Circle", AP_FENCE_POLYGON: "Polygon"}


def ap_fence_message(breaches: int, what: str) -> str:
    """AC_Fence::print_fence_message's text: "Circle and Polygon fences breached"."""
    names = [AP_FENCE_NAMES[b] for b in (AP_FENCE_ALT_MAX, AP_FENCE_CIRCLE, AP_FENCE_POLYGON) if breaches & b]
    joined = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return f"{joined} fence{'s' if len(names) > 1 else ''} {what}"


class FenceFailsafe:
    """Checks the vehicle's position estimate against the fence its mission server holds and takes the flavour's
    action on a new breach. ``step(autopilot)`` once per control period."""

    def __init__(self, px4: bool):
        self.px4 = px4
        self._t_next_s = -math.inf
        self._items: Any = None  # the fence list the zones were parsed from (replaced on every upload)
        self._fence: Fence | None = None
        self._breaches = 0  # PX4: 1 while outside; ArduCopter: FENCE_TYPE bits breached
        self._last_inside_ned_m: np.ndarray | None = None

    def _zones(self, ap: Any) -> Fence | None:
        server = ap.mission_server
        items = server.fence if server is not None else []
        if items is not self._items:
            self._items = items
            try:
                self._fence = fence_from_items(items, (ap.cfg.home_lat_deg, ap.cfg.home_lon_deg))
            except FenceError as exc:  # the server validates uploads: a list it kept that is not zones
                ap._event(f"fence ignored: {exc}")
                self._fence = None
        return self._fence

    def step(self, ap: Any) -> None:
        if not ap.armed or ap.landed:
            self._breaches = 0
            self._last_inside_ned_m = None
            return
        if ap.t_s < self._t_next_s:
            return
        self._t_next_s = ap.t_s + CHECK_PERIOD_S
        pos = np.asarray(ap._estimate().pos_ned_m, dtype=float)
        if self.px4:
            self._step_px4(ap, pos)
        else:
            self._step_ardupilot(ap, pos)

    def _step_px4(self, ap: Any, pos: np.ndarray) -> None:
        action = int(ap.p("GF_ACTION"))
        fence = self._zones(ap)
        home = ap.home_ned_m
        outside = fence is not None and not fence.empty and not bool(fence.allowed(pos[None, :2])[0])
        max_hor, max_ver = ap.p("GF_MAX_HOR_DIST"), ap.p("GF_MAX_VER_DIST")
        outside |= max_hor > 0 and math.hypot(pos[0] - home[0], pos[1] - home[1]) > max_hor
        outside |= max_ver > 0 and home[2] - pos[2] > max_ver
        if not outside:
            self._breaches = 0
            self._last_inside_ned_m = pos.copy()
            return
        if self._breaches or action == 0:
            return
        self._breaches = 1
        ap._event("geofence breach")
        ap._statustext("Geofence: approaching or outside geofence", SEV_CRITICAL, px4_event=False)
        if action == 1:
            return
        ap._statustext("Failsafe activated", SEV_CRITICAL)
        if action == 4:
            ap._disarm("Flight termination active")
        elif action in (3, 5):
            ap._set_mode("AUTO.RTL" if action == 3 else "AUTO.LAND")
        else:
            ap._set_mode("AUTO.LOITER")
            if self._last_inside_ned_m is not None:  # Hold where it left the fence, not where it stops
                inward = self._last_inside_ned_m - pos
                inward[2] = 0.0
                d = float(np.linalg.norm(inward))
                ap._goal = self._last_inside_ned_m + (HOLD_INSIDE_M * inward / d if d > 1e-3 else 0.0)

    def _step_ardupilot(self, ap: Any, pos: np.ndarray) -> None:
        if int(ap.p("FENCE_ENABLE")) != 1:
            self._breaches = 0
            return
        types = int(ap.p("FENCE_TYPE"))
        home = ap.home_ned_m
        now = 0
        if types & AP_FENCE_ALT_MAX and home[2] - pos[2] > ap.p("FENCE_ALT_MAX"):
            now |= AP_FENCE_ALT_MAX
        if types & AP_FENCE_CIRCLE and math.hypot(pos[0] - home[0], pos[1] - home[1]) > ap.p("FENCE_RADIUS"):
            now |= AP_FENCE_CIRCLE
        fence = self._zones(ap) if types & AP_FENCE_POLYGON else None
        if fence is not None and not fence.empty and not bool(fence.allowed(pos[None, :2])[0]):
            now |= AP_FENCE_POLYGON
        new = now & ~self._breaches
        if self._breaches and not now:
            ap._statustext("Fence breach cleared", SEV_NOTICE)
        self._breaches = now
        if not new:
            return
        ap._event("fence breach")
        action = int(ap.p("FENCE_ACTION"))
        if action != 0:
            ap._set_mode({2: "LAND", 4: "LAND", 5: "LAND"}.get(action, "RTL"))
        ap._statustext(ap_fence_message(now, "breached"), SEV_NOTICE)
        if action != 0:
            ap._statustext("Manual recovery started", SEV_INFO)
