"""Flights of a test that measure the vehicle only when its clock kept the speed-up: a SITL or a client starved of
CPU (a real PX4 SIH's SCHED_FIFO threads beside it, a loaded CI machine) measures the machine. Shared by the tests
that compare or bound tracking figures (test_real_tracking, test_flight_cli)."""

from __future__ import annotations

import numpy as np

from mission.flight.report.flightlog import FlightLog

#: a flight measures the vehicle only if its clock ran at the speed-up as the client saw it (the setpoints'
#: autopilot time against their wall send time): at least this share of it in every 1 s of the inspection. A
#: starved built-in SITL falls behind (in a CI run beside a real PX4 SIH, whose threads are SCHED_FIFO, three built-in
#: ArduCopter flights ran at 2.0-2.9x in their worst second and led the heading 63 ms: yaw 0.013-0.034 rad against
#: 0.0133 rad in all three unloaded, 4.96-4.97x); a starved client sends late (real PX4 flights at 4.2x in a loaded
#: CI run: 0.535 and 0.723 m against 0.312 m at 4.76x). Unloaded, every flight measured kept 4.96-4.99x
STEADY_CLOCK_SHARE = 0.9
#: flights flown again at most, on each side, when one did not keep its speed-up
MAX_UNSTEADY_FLIGHTS = 3


def steady_flights(fly, n: int, speedup: float) -> list[dict]:
    """``n`` flights that kept their speed-up (``STEADY_CLOCK_SHARE``): ``fly(k)`` -> (flight dict, log path) for
    k = 0, 1, ...; up to ``MAX_UNSTEADY_FLIGHTS`` more are flown for those that did not, and for those ``fly`` gives
    as (None, log): refused by a starved vehicle before the inspection."""
    kept, left = [], []
    for k in range(n + MAX_UNSTEADY_FLIGHTS):
        flight, log = fly(k)
        if flight is None:  # the vehicle refused to start it for want of CPU (``fly`` says which refusals)
            left.append({"worst_clock_rate": float("nan")})
            continue
        rate = worst_clock_rate(FlightLog.load(log))
        (kept if rate >= STEADY_CLOCK_SHARE * speedup else left).append(flight | {"worst_clock_rate": rate})
        if len(kept) == n:
            return kept
    raise AssertionError(
        f"only {len(kept)} of {n} flights kept the speed-up {speedup:g} (the machine starved "
        f"them): worst 1 s clock rates {[f['worst_clock_rate'] for f in left]}"
    )


def worst_clock_rate(log: FlightLog) -> float:
    """The slowest rate (autopilot s per wall s) of the vehicle's clock over any 1 s of wall time of the inspection,
    from the setpoints' autopilot times and wall send times."""
    sp = log.setpoints("inspection")
    t, w = sp["t_s"], sp["wall_s"]
    ok = np.isfinite(w)
    t, w = t[ok], w[ok]
    j = np.searchsorted(w, w + 1.0)
    i = np.flatnonzero(j < len(w))
    if not len(i):
        return float("nan")
    j = j[i]
    return float(np.min((t[j] - t[i]) / (w[j] - w[i])))
