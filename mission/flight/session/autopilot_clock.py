"""The autopilot's clock: its time since boot from the ``time_boot_ms`` of its telemetry (LOCAL_POSITION_NED,
ATTITUDE, GLOBAL_POSITION_INT, SYSTEM_TIME), extrapolated between messages at the measured rate (the SITL speed-up).
Setpoints go out on it; if telemetry stops, the clock stops (at most ``MAX_EXTRAPOLATION_S`` ahead), and so does the
stream."""

from __future__ import annotations

import math
import time
from collections import deque

MAX_EXTRAPOLATION_S = 0.05  # autopilot seconds the clock may run ahead of the last telemetry timestamp


class AutopilotClock:
    """The autopilot's time since boot (s), from the timestamps of its telemetry, extrapolated between messages.

    Rate (autopilot s per wall s: the SITL speed-up) from the samples of the last ~2 s of wall time. The estimate
    is anchored on the least-delayed of the last few samples (max of t_ap + rate * (now - t_wall)): recent, so a
    pause of the autopilot (a SITL that lagged) is not extrapolated over; it never runs more than
    ``MAX_EXTRAPOLATION_S`` past the newest timestamp (telemetry stops -> the clock stops) and never goes back."""

    def __init__(self, rate_hint: float = 1.0, window_wall_s: float = 2.0, anchor_samples: int = 8):
        self.rate = float(rate_hint)
        self.window_wall_s = window_wall_s
        self._samples: deque[tuple[float, float]] = deque()
        self._recent: deque[tuple[float, float]] = deque(maxlen=anchor_samples)
        self.last_ap_s: float | None = None
        self._last_out = -math.inf
        self._next_fit_wall = 0.0

    @property
    def started(self) -> bool:
        return self.last_ap_s is not None

    def observe(self, t_ap_s: float, wall_s: float) -> None:
        if self.last_ap_s is not None and t_ap_s + 1.0 < self.last_ap_s:  # autopilot rebooted: start over
            self._samples.clear()
            self._recent.clear()
            self._last_out = -math.inf
            self.last_ap_s = None
        if self.last_ap_s is None or t_ap_s >= self.last_ap_s:
            self.last_ap_s = t_ap_s
        self._samples.append((wall_s, t_ap_s))
        self._recent.append((wall_s, t_ap_s))
        while self._samples and wall_s - self._samples[0][0] > self.window_wall_s:
            self._samples.popleft()
        if wall_s >= self._next_fit_wall and len(self._samples) >= 5:
            w0, a0 = self._samples[0]
            if wall_s - w0 > 0.2 and t_ap_s > a0:
                self.rate = (t_ap_s - a0) / (wall_s - w0)
            self._next_fit_wall = wall_s + 0.2

    def now(self, wall_s: float | None = None) -> float | None:
        if self.last_ap_s is None:
            return None
        w = time.perf_counter() if wall_s is None else wall_s
        recent = tuple(self._recent)  # one step under the GIL: a producer thread reads the clock while telemetry adds
        t = max(a + self.rate * (w - wa) for wa, a in recent)
        t = min(t, self.last_ap_s + MAX_EXTRAPOLATION_S)
        t = max(t, self._last_out)
        self._last_out = t
        return t
