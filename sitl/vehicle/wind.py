"""Wind: steady NED wind plus first-order Gauss-Markov gusts per axis (a Dryden-like low-pass).

Each gust axis is an Ornstein-Uhlenbeck process with stationary standard deviation
``gust_std_ned_m_s[i]`` and correlation time ``tau = gust_length_scale_m / V`` (the Dryden
first-order form: turbulence frozen in the air mass, swept past at airspeed V, here taken as the
steady wind speed, at least 1 m/s). It is discretised exactly:

    g[k+1] = a g[k] + sigma sqrt(1 - a^2) n[k],   a = exp(-dt / tau),   n ~ N(0, 1)

so its variance is sigma^2 at any step size. The wind enters the vehicle only through the
aerodynamic drag on the relative airspeed (see `sitl.vehicle.dynamics.derivative`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class WindParams:
    """Wind configuration (world NED, m/s)."""

    steady_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)  # stationary std per axis
    gust_length_scale_m: float = 20.0  # Dryden-like length scale; tau = L / max(|steady|, 1 m/s)
    seed: int | None = None  # None -> the Simulator's seed

    @property
    def gust_time_constant_s(self) -> float:
        speed = math.sqrt(sum(v * v for v in self.steady_ned_m_s))
        return self.gust_length_scale_m / max(speed, 1.0)

    @classmethod
    def steady_with_gusts(
        cls, speed_m_s: float, from_dir_deg: float = 0.0, gust_std_m_s: float = 1.0, **kw
    ) -> WindParams:
        """Wind of `speed_m_s` blowing FROM `from_dir_deg` (0 = from north, 90 = from east)."""
        a = math.radians(from_dir_deg)
        steady = (-speed_m_s * math.cos(a), -speed_m_s * math.sin(a), 0.0)
        return cls(steady_ned_m_s=steady, gust_std_ned_m_s=(gust_std_m_s, gust_std_m_s, 0.5 * gust_std_m_s), **kw)


class WindModel:
    """Stateful wind sampler, stepped once per physics step (held over the RK4 stages)."""

    _BATCH = 4096

    def __init__(self, params: WindParams | None, dt_s: float, seed: int = 0):
        self.params = params or WindParams()
        self.dt_s = float(dt_s)
        p = self.params
        self._steady = tuple(float(v) for v in p.steady_ned_m_s)
        self._std = tuple(float(v) for v in p.gust_std_ned_m_s)
        self._gusty = any(s > 0.0 for s in self._std)
        self._a = math.exp(-self.dt_s / p.gust_time_constant_s)
        b = math.sqrt(max(0.0, 1.0 - self._a * self._a))
        self._b = tuple(b * s for s in self._std)
        self._rng = np.random.default_rng(p.seed if p.seed is not None else seed)
        # start the gust state from its stationary distribution
        self._gust = [float(v) for v in self._rng.standard_normal(3) * np.array(self._std)]
        self._noise: list = []
        self._i = 0
        self.current_ned_m_s: tuple[float, float, float] = self._compose()

    def _compose(self) -> tuple[float, float, float]:
        s, g = self._steady, self._gust
        return (s[0] + g[0], s[1] + g[1], s[2] + g[2])

    def step(self) -> tuple[float, float, float]:
        """Advance one physics step; returns the wind velocity (NED, m/s) for that step."""
        if not self._gusty:
            return self.current_ned_m_s
        if self._i >= len(self._noise):
            self._noise = self._rng.standard_normal((self._BATCH, 3)).tolist()
            self._i = 0
        n = self._noise[self._i]
        self._i += 1
        a, b, g = self._a, self._b, self._gust
        g[0] = a * g[0] + b[0] * n[0]
        g[1] = a * g[1] + b[1] * n[1]
        g[2] = a * g[2] + b[2] * n[2]
        self.current_ned_m_s = self._compose()
        return self.current_ned_m_s
