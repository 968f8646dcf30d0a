"""Where the setpoint stream pulls its setpoints from: a sampled trajectory, a hold, a quintic transfer, a chain of
them, a live producer. A source returns None for a moment it has nothing for (a producer that stalled): the stream
then stops (its watchdog, mission/flight/stream/setpoint_stream.py)."""

from __future__ import annotations

import dataclasses
import math
import threading
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from mavshared.frames import wrap_pi


@dataclass(frozen=True)
class Setpoint:
    """One local-NED setpoint."""

    pos_ned_m: np.ndarray
    vel_ned_m_s: np.ndarray
    acc_ned_m_s2: np.ndarray
    yaw_ned_rad: float
    yaw_rate_ned_rad_s: float
    #: when the heading goes out early (``HeadingLeadSource``): the planned heading for the setpoint's own moment,
    #: which the log keeps as the setpoint (the yaw error stays flown vs planned; the early one is logged as yaw_tx)
    yaw_ref_ned_rad: float | None = None
    #: within a pass (``PassSpeedSource``): the speed (m/s) the vehicle's position may move at, the autopilot's own
    #: P term and the client's feedback included (setpoint_stream.py); None: the vehicle's speed limit only
    pass_speed_limit_m_s: float | None = None
    #: and the yaw rate (rad/s) the heading may turn at, the autopilot's own heading loop included
    pass_yaw_rate_limit_rad_s: float | None = None


class SetpointSource(Protocol):
    """What the streamer pulls from: the setpoint for trajectory time ``tau_s``, or None when the source has
    nothing for that moment (a producer that stalled). ``duration_s``: inf for open-ended sources."""

    name: str
    duration_s: float

    def setpoint_at(self, tau_s: float) -> Setpoint | None: ...


class TableSource:
    """A sampled trajectory in local NED, linearly interpolated (yaw the shorter way); after its end it holds the last
    sample, which ends at rest. Never stalls: it is all there."""

    def __init__(self, name: str, t_s, pos_ned_m, vel_ned_m_s, acc_ned_m_s2, yaw_ned_rad, yaw_rate_ned_rad_s):
        self.name = name
        self.t_s = np.asarray(t_s, dtype=float)
        self.pos = np.asarray(pos_ned_m, dtype=float)
        self.vel = np.asarray(vel_ned_m_s, dtype=float)
        self.acc = np.asarray(acc_ned_m_s2, dtype=float)
        self.yaw = np.asarray(yaw_ned_rad, dtype=float)
        self.yaw_rate = np.asarray(yaw_rate_ned_rad_s, dtype=float)
        if len(self.t_s) < 1 or self.t_s[0] != 0.0:
            raise ValueError(f"{name}: a table source starts at t = 0")
        self.duration_s = float(self.t_s[-1])
        d = np.diff(self.t_s[:-1]) if len(self.t_s) > 2 else np.zeros(0)
        self._dt = float(d[0]) if len(d) and d[0] > 0 and np.allclose(d, d[0], rtol=0, atol=1e-9) else None

    @classmethod
    def from_local(cls, name: str, t_s: np.ndarray, local: dict[str, np.ndarray]) -> TableSource:
        """From ``SetpointTable.t_s`` and ``SetpointTable.local_ned(...)``."""
        return cls(
            name,
            t_s,
            local["pos_ned_m"],
            local["vel_ned_m_s"],
            local["acc_ned_m_s2"],
            local["yaw_ned_rad"],
            local["yaw_rate_ned_rad_s"],
        )

    def _index(self, tau_s: float) -> int:
        t = self.t_s
        if self._dt is not None:  # uniform grid (the sampler's): direct index, no search
            i = min(int(tau_s / self._dt), len(t) - 2)
            while i > 0 and t[i] > tau_s:
                i -= 1
            while i < len(t) - 2 and t[i + 1] <= tau_s:
                i += 1
            return i
        return int(np.searchsorted(t, tau_s, side="right")) - 1

    def setpoint_at(self, tau_s: float) -> Setpoint:
        t = self.t_s
        if tau_s <= 0.0 or len(t) == 1:
            i, f = 0, 0.0
        elif tau_s >= t[-1]:
            i, f = len(t) - 1, 0.0
        else:
            i = self._index(tau_s)
            f = (tau_s - t[i]) / (t[i + 1] - t[i])
        if f == 0.0:
            return Setpoint(
                self.pos[i].copy(), self.vel[i].copy(), self.acc[i].copy(), float(self.yaw[i]), float(self.yaw_rate[i])
            )
        lerp = lambda a: a[i] + (a[i + 1] - a[i]) * f  # noqa: E731
        yaw = float(wrap_pi(self.yaw[i] + wrap_pi(self.yaw[i + 1] - self.yaw[i]) * f))
        return Setpoint(lerp(self.pos), lerp(self.vel), lerp(self.acc), yaw, float(lerp(self.yaw_rate)))


class HeadingLeadSource:
    """``inner`` with its heading sent ahead of the autopilot's heading loop: the setpoint for tau has inner's
    position, velocity and acceleration at tau, and its heading at tau + ``lead_s`` (held at its end) plus
    ``accel_s2`` x its yaw acceleration there (the yaw rate likewise plus ``accel_s2`` x the yaw jerk), carrying the
    heading at tau as the reference. Both autopilots follow a heading setpoint late (``HEADING_LAG_S``) and fall
    behind it in proportion to its yaw acceleration, which neither takes as an input (``HEADING_ACCEL_LAG_S2``,
    mission/flight/stream/feedforward_identification.py); the position setpoint's lag the acceleration feedforward covers.
    The derivatives are central differences of inner's yaw rate ``DIFF_STEP_S`` apart (the plan's heading turns are
    quintics over seconds)."""

    DIFF_STEP_S = 0.1

    def __init__(self, inner: Any, lead_s: float = 0.0, accel_s2: float = 0.0):
        self.inner, self.lead_s, self.accel_s2 = inner, float(lead_s), float(accel_s2)
        self.name, self.duration_s = inner.name, inner.duration_s

    def setpoint_at(self, tau_s: float) -> Setpoint | None:
        sp = self.inner.setpoint_at(tau_s)
        t = min(tau_s + self.lead_s, self.duration_s)
        early = self.inner.setpoint_at(t)
        if sp is None or early is None:
            return None
        yaw, rate = early.yaw_ned_rad, early.yaw_rate_ned_rad_s
        if self.accel_s2:
            h = self.DIFF_STEP_S
            before = self.inner.setpoint_at(max(t - h, 0.0))
            after = self.inner.setpoint_at(min(t + h, self.duration_s))
            if before is None or after is None:
                return None
            r0, r2 = before.yaw_rate_ned_rad_s, after.yaw_rate_ned_rad_s
            yaw = float(wrap_pi(yaw + self.accel_s2 * (r2 - r0) / (2.0 * h)))
            rate += self.accel_s2 * (r2 - 2.0 * rate + r0) / h**2
        return dataclasses.replace(sp, yaw_ned_rad=yaw, yaw_rate_ned_rad_s=rate, yaw_ref_ned_rad=sp.yaw_ned_rad)


class PassSpeedSource:
    """``inner`` with a blur bound through every pass of a fly-through: the setpoints within ``window_s`` of an
    exposure time (``exposure_times_s``, trajectory time) carry ``pass_speed_limit_m_s`` = the larger of
    ``limit_m_s`` and the planned speed there (the plan decelerating into the pass is not slowed further) and
    ``pass_yaw_rate_limit_rad_s`` likewise of ``yaw_limit_rad_s`` and the planned yaw rate, which the stream holds
    the commanded speed and yaw rate to (setpoint_stream.py, ``within_pass_speed``, ``within_pass_heading``)."""

    def __init__(self, inner: Any, exposure_times_s, window_s: float, limit_m_s: float, yaw_limit_rad_s: float):
        self.inner, self.window_s = inner, float(window_s)
        self.limit_m_s, self.yaw_limit_rad_s = float(limit_m_s), float(yaw_limit_rad_s)
        self.exposure_times_s = np.sort(np.asarray(exposure_times_s, dtype=float))
        self.name, self.duration_s = inner.name, inner.duration_s

    def in_pass(self, tau_s: float) -> bool:
        t = self.exposure_times_s
        k = int(np.searchsorted(t, tau_s))
        return any(abs(tau_s - t[i]) <= self.window_s for i in (k - 1, k) if 0 <= i < len(t))

    def setpoint_at(self, tau_s: float) -> Setpoint | None:
        sp = self.inner.setpoint_at(tau_s)
        if sp is None or not self.in_pass(tau_s):
            return sp
        return dataclasses.replace(
            sp,
            pass_speed_limit_m_s=max(self.limit_m_s, float(np.linalg.norm(sp.vel_ned_m_s))),
            pass_yaw_rate_limit_rad_s=max(self.yaw_limit_rad_s, abs(sp.yaw_rate_ned_rad_s)),
        )


class HoldSource:
    """Hold one point at rest (zero velocity and acceleration) for ``duration_s`` (default: open-ended)."""

    def __init__(self, name: str, pos_ned_m, yaw_ned_rad: float, duration_s: float = math.inf):
        self.name = name
        self.pos = np.asarray(pos_ned_m, dtype=float).copy()
        self.yaw = float(yaw_ned_rad)
        self.duration_s = float(duration_s)

    def setpoint_at(self, tau_s: float) -> Setpoint:
        return Setpoint(self.pos.copy(), np.zeros(3), np.zeros(3), self.yaw, 0.0)


def quintic_transfer(
    name: str,
    p0_ned_m,
    yaw0_ned_rad: float,
    p1_ned_m,
    yaw1_ned_rad: float,
    *,
    v_max_m_s: float,
    a_max_m_s2: float,
    yaw_rate_max_rad_s: float = 0.5,
    rate_hz: float = 50.0,
) -> TableSource:
    """Rest-to-rest straight line p0 -> p1 (and yaw0 -> yaw1) with the quintic smoothstep: peak speed 1.875 d/T,
    peak acceleration 5.77 d/T^2, so T is the smallest duration within the limits (at least 1 s)."""
    p0, p1 = np.asarray(p0_ned_m, dtype=float), np.asarray(p1_ned_m, dtype=float)
    d = p1 - p0
    dist = float(np.linalg.norm(d))
    dyaw = float(wrap_pi(yaw1_ned_rad - yaw0_ned_rad))
    dur = max(
        1.0, 1.875 * dist / v_max_m_s, math.sqrt(5.7735 * dist / a_max_m_s2), 1.875 * abs(dyaw) / yaw_rate_max_rad_s
    )
    n = int(math.ceil(dur * rate_hz))
    t = np.linspace(0.0, dur, n + 1)
    u = t / dur
    s = u**3 * (10 - 15 * u + 6 * u**2)
    ds = 30 * u**2 * (1 - u) ** 2 / dur
    dds = 60 * u * (1 - u) * (1 - 2 * u) / dur**2
    pos = p0 + s[:, None] * d
    return TableSource(name, t, pos, ds[:, None] * d, dds[:, None] * d, wrap_pi(yaw0_ned_rad + dyaw * s), dyaw * ds)


class ChainSource:
    """Sources one after another; ``segment_at(tau)`` -> (segment name, setpoint or None)."""

    def __init__(self, segments: list):
        self.segments = list(segments)
        self.starts_s = np.concatenate([[0.0], np.cumsum([s.duration_s for s in self.segments[:-1]])])
        self.duration_s = float(sum(s.duration_s for s in self.segments))
        self.name = "+".join(s.name for s in self.segments)

    def start_of(self, name: str) -> float:
        for s, t0 in zip(self.segments, self.starts_s):
            if s.name == name:
                return float(t0)
        raise KeyError(name)

    def segment_at(self, tau_s: float) -> tuple[str, float, Setpoint | None]:
        k = int(np.searchsorted(self.starts_s, tau_s, side="right")) - 1
        k = min(max(k, 0), len(self.segments) - 1)
        seg = self.segments[k]
        local = tau_s - float(self.starts_s[k])
        return seg.name, local, seg.setpoint_at(local)

    def setpoint_at(self, tau_s: float) -> Setpoint | None:
        return self.segment_at(tau_s)[2]


class ProducerSource:
    """Setpoints pushed by a producer (a live planner, a thread) ahead of their time. ``setpoint_at(tau)`` gives
    the newest pushed sample not later than ``tau`` but only while the producer has covered ``tau`` (pushed a
    sample at or after it, within ``tolerance_s``): a producer that stops advancing makes it return None, which
    stops the stream, instead of the last setpoint being re-sent forever."""

    def __init__(self, name: str = "producer", tolerance_s: float = 0.0):
        self.name = name
        self.duration_s = math.inf
        self.tolerance_s = float(tolerance_s)
        self._lock = threading.Lock()
        self._t: list[float] = []
        self._sp: list[Setpoint] = []

    def push(self, tau_s: float, sp: Setpoint) -> None:
        with self._lock:
            if self._t and tau_s <= self._t[-1]:
                raise ValueError("producer setpoints must advance in time")
            self._t.append(float(tau_s))
            self._sp.append(sp)

    @property
    def horizon_s(self) -> float:
        with self._lock:
            return self._t[-1] if self._t else -math.inf

    def setpoint_at(self, tau_s: float) -> Setpoint | None:
        with self._lock:
            if not self._t or self._t[-1] + self.tolerance_s < tau_s - 1e-9:
                return None
            i = max(0, int(np.searchsorted(self._t, tau_s + 1e-9, side="right")) - 1)
            return self._sp[i]


class StallingSource:
    """Wraps a source so that it produces nothing after ``stall_tau_s`` (a producer that stalls)."""

    def __init__(self, inner: Any, stall_tau_s: float):
        self.inner, self.stall_tau_s = inner, stall_tau_s
        self.name, self.duration_s = inner.name, inner.duration_s

    def setpoint_at(self, tau_s: float) -> Setpoint | None:
        return None if tau_s > self.stall_tau_s else self.inner.setpoint_at(tau_s)
