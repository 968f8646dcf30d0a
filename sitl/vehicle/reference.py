"""The continuous reference the controller tracks, rebuilt from a stream of timestamped setpoints.

Why: SET_POSITION_TARGET_* carries position, velocity, acceleration, yaw and yaw rate at some tens of Hz. The
geometric controller (Tang et al. eq. 6) also wants the reference's body rate and angular acceleration, i.e. its
jerk, snap and yaw acceleration, and a setpoint held for a whole period (a zero-order hold) lags the trajectory it
samples by half a period -- at the 0.4 rad/s of a 180 deg camera turn, 1 ms of timing is 4e-4 rad of yaw.

So, with ``SIM_SP_PROPAGATE`` = 1 (the default; docs/sitl.md), the SITL treats the newest setpoint as the Taylor
polynomial of the trajectory about the setpoint's own time t_k and evaluates it at every controller step:

    p(t) = p_k + v_k tau + a_k tau^2/2 + j_k tau^3/6,   v(t) = v_k + a_k tau + j_k tau^2/2,   a(t) = a_k + j_k tau
    yaw(t) = yaw_k + r_k tau + alpha_k tau^2/2,         r(t) = r_k + alpha_k tau,              tau = t - t_k

with jerk j_k, snap s_k and yaw acceleration alpha_k from the last three samples (``FeedforwardEstimator``:
second-order backward differences, exact for an acceleration that is quadratic in time). The full polynomial is used
for ``horizon_s`` past t_k; after that the reference either holds (PX4: a stale setpoint is held until the
offboard-loss failsafe) or coasts at constant acceleration for ``coast_s`` more (ArduCopter propagates its guided
target along its velocity until GUID_TIMEOUT).

t_k is the setpoint's own ``time_boot_ms`` when that is on the autopilot's clock (within ``STAMP_TOLERANCE_S`` of
the receive time: our streamer stamps each setpoint with the moment it is for), else the receive time.

This is the SITL's choice, not PX4's: PX4 stamps a setpoint on receipt and holds it, with no jerk feedforward
(``SIM_SP_PROPAGATE`` = 0 restores exactly that). Everything here is plain floats: it runs at the controller rate.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from sitl.vehicle.attitude_target import as_list, as_list_zero

#: a setpoint's time_boot_ms is taken as its time when within this of the receive time (else: receive time)
STAMP_TOLERANCE_S = 0.1
#: how long past its time the full Taylor polynomial of a setpoint is used (5 periods of a 50 Hz stream)
HORIZON_S = 0.1
#: samples closer than this, or farther apart, give no derivative estimates (a burst, or a gap in the stream)
MIN_SAMPLE_DT_S = 0.002
MAX_SAMPLE_DT_S = 0.2
#: a change between consecutive samples beyond these is a step in the stream (a new target, a mode's first
#: setpoint), not a smooth trajectory: the samples before it are forgotten. A smooth 50 Hz stream changes its
#: acceleration by jerk x 20 ms (0.12 m/s^2 at the crane plan's 6 m/s^3) and its yaw rate by 0.002 rad/s per sample.
MAX_ACC_STEP_M_S2 = 0.5
MAX_YAW_RATE_STEP_RAD_S = 0.1
#: and estimates beyond these are not used (a sanity bound)
MAX_JERK_M_S3 = 50.0
MAX_SNAP_M_S4 = 2000.0
MAX_YAW_ACC_RAD_S2 = 20.0


def stamp_on_clock(stamp_ms: int, t_rx_s: float) -> bool:
    """A setpoint's time_boot_ms is on the autopilot's clock (our streamer's are; MAVSDK's and most senders' are
    not): within ``STAMP_TOLERANCE_S`` of when it arrived."""
    return abs(stamp_ms / 1000.0 - t_rx_s) <= STAMP_TOLERANCE_S


def setpoint_time_s(stamp_ms: int, t_rx_s: float) -> float:
    """The time a received setpoint is for: its stamp if that is on the autopilot's clock, else its receive time."""
    return stamp_ms / 1000.0 if stamp_on_clock(stamp_ms, t_rx_s) else t_rx_s


def _finite3(v) -> bool:
    return v is not None and all(math.isfinite(float(x)) for x in v)


class FeedforwardEstimator:
    """Jerk, snap (from the acceleration) and yaw acceleration (from the yaw rate) of a sampled trajectory at its
    newest sample, from its last three samples. Non-uniform spacing is fine (Lagrange derivatives at the newest
    point); a gap, a burst or a step starts over from the newest sample, a masked field gives None for that
    quantity. Feed it only samples with trustworthy times (stamps on the autopilot's clock): derivatives of
    receive times quantised to a control period are noise."""

    def __init__(self) -> None:
        self._t: deque[float] = deque(maxlen=3)
        self._acc: deque = deque(maxlen=3)
        self._rate: deque = deque(maxlen=3)

    def reset(self) -> None:
        self._t.clear()
        self._acc.clear()
        self._rate.clear()

    def _is_step(self, acc, yaw_rate) -> bool:
        a1, r1 = self._acc[-1], self._rate[-1]
        return (acc is not None and a1 is not None and float(np.max(np.abs(acc - a1))) > MAX_ACC_STEP_M_S2) or (
            yaw_rate is not None and r1 is not None and abs(yaw_rate - r1) > MAX_YAW_RATE_STEP_RAD_S
        )

    def push(self, t_s: float, acc, yaw_rate: float | None):
        """Add a sample; returns (jerk (3,) | None, snap (3,) | None, yaw_acc | None) at ``t_s``."""
        a = np.array(acc, dtype=float) if _finite3(acc) else None
        r = float(yaw_rate) if yaw_rate is not None and math.isfinite(yaw_rate) else None
        if self._t and (not (MIN_SAMPLE_DT_S <= t_s - self._t[-1] <= MAX_SAMPLE_DT_S) or self._is_step(a, r)):
            self.reset()
        self._t.append(float(t_s))
        self._acc.append(a)
        self._rate.append(r)
        if len(self._t) < 3:
            return None, None, None
        t0, t1, t2 = self._t
        h1, h2 = t1 - t0, t2 - t1
        # d/dt and d2/dt2 at t2 of the parabola through the three samples
        c0, c1, c2 = h2 / (h1 * (h1 + h2)), -(h1 + h2) / (h1 * h2), (h1 + 2 * h2) / (h2 * (h1 + h2))
        s0, s1, s2 = 2 / (h1 * (h1 + h2)), -2 / (h1 * h2), 2 / (h2 * (h1 + h2))
        jerk = snap = yaw_acc = None
        a0, a1, a2 = self._acc
        if a0 is not None and a1 is not None and a2 is not None:
            j = c0 * a0 + c1 * a1 + c2 * a2
            s = s0 * a0 + s1 * a1 + s2 * a2
            if np.linalg.norm(j) <= MAX_JERK_M_S3 and np.linalg.norm(s) <= MAX_SNAP_M_S4:
                jerk, snap = j, s
        r0, r1, r2 = self._rate
        if r0 is not None and r1 is not None and r2 is not None:
            alpha = c0 * r0 + c1 * r1 + c2 * r2
            if abs(alpha) <= MAX_YAW_ACC_RAD_S2:
                yaw_acc = alpha
        return jerk, snap, yaw_acc


class PropagatedReference:
    """A setpoint with ``t_ref_s`` evaluated at any time (see the module docstring). Built once per received
    setpoint (or control chunk), evaluated at every controller step."""

    def __init__(self, sp) -> None:
        self.sp = sp
        self.t_ref_s = float(sp.t_ref_s)
        self.horizon_s = float(sp.horizon_s)
        self.coast_s = float(sp.coast_s)
        self._p = as_list(sp.pos_ned_m)
        self._v = as_list(sp.vel_ned_m_s)
        self._a = as_list(sp.acc_ned_m_s2)
        self._v0, self._a0 = as_list_zero(self._v), as_list_zero(self._a)
        self._j0 = as_list_zero(sp.jerk_ned_m_s3)
        self._yaw = sp.yaw_rad
        r = sp.yaw_rate_rad_s
        self._r0 = 0.0 if r is None or r != r else float(r)
        ya = sp.yaw_acc_rad_s2
        self._ya0 = 0.0 if ya is None or ya != ya else float(ya)

    def at(self, t_s: float):
        """The reference at ``t_s`` (a Setpoint without ``t_ref_s``: what the controller tracks at that step)."""
        tau = t_s - self.t_ref_s
        h = self.horizon_s
        d = 0.0
        stale = tau > h  # held or coasting: no jerk/snap/yaw-acceleration feedforward any more
        if tau > h:
            d = min(tau - h, self.coast_s)
            tau = h
        elif tau < -h:
            tau = -h
        (v0, v1, v2), (a0, a1, a2), (j0, j1, j2) = self._v0, self._a0, self._j0
        t2, t3 = tau * tau / 2.0, tau * tau * tau / 6.0
        # the full polynomial up to the horizon ...
        w0, w1, w2 = v0 + a0 * tau + j0 * t2, v1 + a1 * tau + j1 * t2, v2 + a2 * tau + j2 * t2
        b0, b1, b2 = a0 + j0 * tau, a1 + j1 * tau, a2 + j2 * tau
        pos = vel = acc = None
        p = self._p
        if p is not None:
            pos = [
                p[0] + v0 * tau + a0 * t2 + j0 * t3,
                p[1] + v1 * tau + a1 * t2 + j1 * t3,
                p[2] + v2 * tau + a2 * t2 + j2 * t3,
            ]
            if d > 0.0:  # ... then constant acceleration
                dd = d * d / 2.0
                pos = [pos[0] + w0 * d + b0 * dd, pos[1] + w1 * d + b1 * dd, pos[2] + w2 * d + b2 * dd]
        v = self._v
        if v is not None:
            vel = [w0 + b0 * d, w1 + b1 * d, w2 + b2 * d]
            if v[0] != v[0] or v[1] != v[1] or v[2] != v[2]:  # masked axes stay masked
                vel = [math.nan if v[i] != v[i] else vel[i] for i in range(3)]
        a = self._a
        if a is not None:
            acc = [b0, b1, b2]
            if a[0] != a[0] or a[1] != a[1] or a[2] != a[2]:
                acc = [math.nan if a[i] != a[i] else acc[i] for i in range(3)]
        yaw = self._yaw
        rt = self._r0 + self._ya0 * tau
        if yaw is not None:
            yaw = yaw + self._r0 * tau + self._ya0 * tau * tau / 2.0 + rt * d
        sp = self.sp
        rate = None if sp.yaw_rate_rad_s is None else rt
        if stale:  # the reference no longer moves along the polynomial: no higher-order feedforward
            return type(sp)(pos_ned_m=pos, vel_ned_m_s=vel, acc_ned_m_s2=acc, yaw_rad=yaw, yaw_rate_rad_s=rate)
        return type(sp)(
            pos_ned_m=pos,
            vel_ned_m_s=vel,
            acc_ned_m_s2=acc,
            yaw_rad=yaw,
            yaw_rate_rad_s=rate,
            jerk_ned_m_s3=sp.jerk_ned_m_s3,
            snap_ned_m_s4=sp.snap_ned_m_s4,
            yaw_acc_rad_s2=sp.yaw_acc_rad_s2,
        )
