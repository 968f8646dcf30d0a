"""How PX4 v1.16 (752ecd3d1b, the real PX4 SIH) flies a mission's waypoints in AUTO, and so what its items carry.

Three mechanisms, each seen in the vehicle's own log (ulog: ``position_setpoint_triplet``, ``trajectory_setpoint``,
``home_position``) on the ship-to-shore crane's ``.waypoints``:

- **Its home altitude moves in flight.** With the GNSS height reference (``EKF2_HGT_REF`` 1, the default) commander
  re-sets the home altitude whenever one raw GNSS altitude sample is more than 1 m from the baro and the integrated
  GNSS velocity, for 120 s after take-off (``HomePosition::update``, ``kAltitudeDifferenceThreshold``,
  ``kHomePositionCorrectionTimeWindow``), and the navigator moves the current, previous and next setpoints of a
  relative-altitude mission by every change (``MissionBase::updateMissionAltAfterHomeChanged``, the items through
  ``get_absolute_altitude_for_item``). On SIH (GNSS altitude noise 0.51 m) the home altitude changed 213 times in
  those 120 s, over 3.3 m: at the top of the 28 m climb to S2 the target dropped 1 m within a second and the
  trajectory went 1.8 m above the vertex's planned height, 1.76 m from the steel. AMSL items
  (``px4_anchor_amsl_m``) have no such dependence.
- **Off its line by more than the acceptance radius, it leaves the line.** ``FlightTaskAuto::_getCurrentState``
  calls the vehicle off track when it is horizontally farther than the current item's acceptance radius from the
  line from the previous setpoint; ``_updateInternalWaypoints`` then aims at the nearest point of the line at the
  target's altitude from the vehicle's position, and while the trajectory turns (``_isTurning``)
  ``PositionSmoothing::_getL1Point`` puts its look-ahead point 5 m (``max(acceptance radius, 5 m)``) beyond that
  along the line from the vehicle through it, past the leg (at 752ecd3d1b it has no guard for a passed target).
  With 0.3 m at the viewpoints PX4 SIH's ordinary 0.5-0.9 m estimate-to-setpoint offsets set it off: the
  trajectory setpoint went 3.8 m below the level S3 -> S4 line, and on the default crane 3.2 m off L1 -> L2.
  ``PX4_ACCEPTANCE_RADIUS_M`` at every waypoint that ends a line keeps it out of that state (one flight: off the
  lines 0.98 m at most, from 3.46-4.48 m).
- **A waypoint with a hold is braked for.** The navigator gives no next setpoint for an item with a hold
  (mission.cpp: "vehicle will be paused on current waypoint, don't set next item"), so the trajectory stops at the
  vertex and flies the next line from there (``vertex_hold_s``).

A viewpoint is then two waypoints at the same place: one that ends its line like any vertex, then the one with the
viewpoint's hold and ``PX4_VIEWPOINT_ACCEPTANCE_M`` (the report counts a viewpoint reached within 0.3 m). Between
those two the previous and the current setpoint coincide, which ``_getCurrentState`` takes as "no line following"
(``State::none``), so the last metre is flown straight to the point, never off track.
"""

from __future__ import annotations

from mission.flight.session.link import FLAVOUR_ARDUPILOT
from mission.flight.stream.setpoints import takeoff_ground_lla

#: PX4: NAV_WAYPOINT param2 at every waypoint that ends a line (vertices, the arrival at each viewpoint): above
#: the real PX4 SIH's estimate-to-setpoint offsets, so ``FlightTaskAuto`` never takes the vehicle as off track
PX4_ACCEPTANCE_RADIUS_M = 1.0
#: PX4: NAV_WAYPOINT param2 at a viewpoint's hold, inside the flight report's 0.3 m (``VIEWPOINT_ACCEPTANCE_M``):
#: the pass PX4 counts (its own estimate, at its own rate) is one the report's telemetry samples put within 0.3 m
#: (with 0.3 m the real PX4 SIH took S9 of the STS crane as reached where the telemetry shows 0.32 m)
PX4_VIEWPOINT_ACCEPTANCE_M = 0.25
#: PX4: the hold (s) at every waypoint between viewpoints and at each viewpoint's arrival (``vertex_hold_s``)
VERTEX_HOLD_S_PX4 = 0.5


def vertex_hold_s(flavour: str) -> float:
    """NAV_WAYPOINT param1 at a waypoint between viewpoints: VERTEX_HOLD_S_PX4 on PX4, 0 on ArduCopter (its S-curves
    fly the lines between waypoints within WPNAV_RADIUS: real ArduCopter 2.10-2.17 m from the steel, both cranes).

    PX4 passes a waypoint without a hold at the speed it plans for the turn, takes it as reached within the
    acceptance radius and NAV_MC_ALT_RAD (0.8 m) of it, and heads for the next from wherever it is: on the real
    PX4 SIH with files exported without holds it reached the last waypoint of the 28 m climb to S2 of the STS crane
    0.8 m below S2 and overshot to 0.32 m from the portal beam. With a hold PX4 sets no next setpoint (navigator
    mission.cpp: "vehicle will be paused on current waypoint, don't set next item"): its trajectory arrives at the
    waypoint at rest and then flies the next line from there."""
    return 0.0 if flavour == FLAVOUR_ARDUPILOT else VERTEX_HOLD_S_PX4


def px4_anchor_amsl_m(plan) -> float:
    """The altitude AMSL (m) PX4's exported items are anchored at: the plan's take-off point on the ground
    (``site.ground_altitude_amsl_m`` and the take-off point's height above the site's ground). A vehicle flies
    such a file as planned only while its own home altitude is that one: a crew compares the two before the
    flight (the file's home line), and ``mission fly --mode auto`` reads the anchor back."""
    return takeoff_ground_lla(plan)[2]
