"""PX4's estimate as the px4 flavour's controller and telemetry see it: EKF2's error against SIH's truth (a
Gauss-Markov velocity error, integrated into a position error pulled back towards the GPS), as on the real PX4 SIH."""

from __future__ import annotations

import math

import numpy as np

#: PX4's rate loop on SIH (250 Hz), where the estimate is stepped
ESTIMATE_RATE_HZ = 250.0
#: EKF2's standard deviations per NED axis as the real PX4 SIH reports them in flight (ODOMETRY's covariance; the
#: medians of a whole-crane offboard flight, 5th-95th percentiles within 0.01: position 0.205, 0.205, 0.287 m,
#: velocity 0.094, 0.094, 0.070 m/s; ESTIMATOR_STATUS pos_horiz_accuracy 0.288 m). Its error against SIH's truth
#: on that flight: position RMS 0.154, 0.231, 0.377 m; velocity along the fast legs 0.253 m/s RMS
REPORTED_POS_STD_M = (0.205, 0.205, 0.287)
REPORTED_VEL_STD_M_S = (0.094, 0.094, 0.070)
#: the vehicle counts as on the ground for the estimate's draws while its truth is within this height of the
#: ground (m): the draws start once it has left the ground, at a moment its setpoints decide, not at the first
#: micrometre a contact's bounce lifts it (which setpoint timing of a millisecond moves by a second)
GROUND_BAND_M = 0.1


class Ekf2Estimate:
    """EKF2's output as the controller and the telemetry see it: the true state with a velocity error and a
    position error per axis (NED); attitude and rates are the truth's. Seeded: the same seed gives the same flight.

    * velocity error b: a first-order Gauss-Markov process (std ``vel_bias_std_m_s``, correlation time
      ``vel_bias_tau_s``) -- EKF2's velocity, from the accelerometer through its attitude estimate, between GPS
      velocity fusions;
    * position error: b integrated and pulled back towards the GPS with time constant ``gps_tau_s`` (EKF2's position
      follows its velocity and is corrected by GPS position fusion), plus SIH's GPS noise as white noise through a
      Gauss-Markov stage (``tau_s``) and a smoothing stage (``smooth_s``) of std ``pos_std_m``.

    The controller follows the estimate, so the true vehicle drifts with -b while the estimate shows only the part
    of the drift the GPS has corrected: as on the real one, the truth wanders from the setpoint more than the
    estimate does and the estimate's error against the truth anticorrelates with its error against the setpoint.
    At rest on the ground (the truth within ``GROUND_BAND_M`` of it) the velocity error decays (0.5 s) and is not
    driven: EKF2's velocity on the ground is within centimetres per second of zero (zero-velocity and GPS fusion at
    rest). There nothing is drawn and the GPS noise relaxes, undriven, to the value it booted with (its own time
    constants: after a landing, within 1 mm in 30 s): how long the vehicle sat on the ground (its client's wall time:
    connecting, uploading, arming) and how the flight before ended change neither the error it takes off with nor
    the draws it flies with, so a seed's flight is a function of the vehicle's time since take-off. (The real EKF2's
    estimate wanders by its GPS noise on the ground too, 0.05 m horizontally; no figure of a flight is taken there.)
    Fitted to real PX4 SIH flights (docs/sitl.md, "PX4 flavour: what it reproduces")."""

    def __init__(
        self,
        vel_bias_std_m_s=(0.15, 0.27, 0.12),
        vel_bias_tau_s=(5.0, 5.0, 5.0),
        gps_tau_s=(1.0, 1.0, 3.0),
        pos_std_m=(0.05, 0.05, 0.25),
        tau_s=(4.0, 4.0, 3.0),
        smooth_s=(2.5, 2.5, 2.0),
        *,
        seed: int = 0,
        dt_s: float = 1.0 / ESTIMATE_RATE_HZ,
    ):
        def e(t):
            return math.exp(-self.dt_s / t) if t > 0 else 0.0

        self.vel_bias_std_m_s = tuple(float(v) for v in vel_bias_std_m_s)
        self.vel_bias_tau_s = tuple(float(v) for v in vel_bias_tau_s)
        self.gps_tau_s = tuple(float(v) for v in gps_tau_s)
        self.pos_std_m = tuple(float(v) for v in pos_std_m)
        self.tau_s = tuple(float(v) for v in tau_s)
        self.smooth_s = tuple(float(v) for v in smooth_s)
        self.dt_s = float(dt_s)
        self._a = tuple(e(t) for t in self.tau_s)
        self._c = tuple(1.0 - e(t) for t in self.smooth_s)
        # std of the Gauss-Markov stage so that the smoothed offset has pos_std_m: var_out = var_gm tau/(tau+smooth)
        self._gm_std = tuple(
            sd * math.sqrt((t + sm) / t) if t > 0 else sd
            for sd, t, sm in zip(self.pos_std_m, self.tau_s, self.smooth_s)
        )
        self._b = tuple(sd * math.sqrt(1.0 - a * a) for sd, a in zip(self._gm_std, self._a))
        self._va = tuple(e(t) for t in self.vel_bias_tau_s)
        self._vb = tuple(sd * math.sqrt(1.0 - a * a) for sd, a in zip(self.vel_bias_std_m_s, self._va))
        self._gps_k = tuple(self.dt_s / t if t > 0 else 1.0 for t in self.gps_tau_s)
        self._ground_decay = e(0.5)
        self.seed = int(seed)
        self._arms = 0
        self._rng = np.random.default_rng(self.seed + 7_919)
        self._z: list[list[float]] = []
        self._k = 0
        self._gm = [0.0, 0.0, 0.0]
        self._noise = [0.0, 0.0, 0.0]
        self.vel_error_ned_m_s = [0.0, 0.0, 0.0]
        self._drift = [0.0, 0.0, 0.0]
        self.offset_ned_m = [0.0, 0.0, 0.0]
        self.latest: list[float] = []

    def reported_std_ned(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """What this estimate reports as its uncertainty (ODOMETRY, ESTIMATOR_STATUS): EKF2's standard deviations as
        the real PX4 SIH reports them in flight (``REPORTED_POS_STD_M``, ``REPORTED_VEL_STD_M_S``), not this
        model's own spread (fitted to the real one's error against SIH's truth, which is larger than EKF2 reports:
        position up to 1.3x, its velocity estimate 2.7x), so the built-in is judged as the real one is."""
        return REPORTED_POS_STD_M, REPORTED_VEL_STD_M_S

    def _normals(self) -> list[float]:
        if self._k >= len(self._z):
            self._z = self._rng.standard_normal((4096, 6)).tolist()
            self._k = 0
        z = self._z[self._k]
        self._k += 1
        return z

    def reset(self, t_s: float, s_true: list[float]) -> None:
        """Start from the GPS noise's stationary state and no velocity error (a fresh vehicle on the ground)."""
        z = self._normals()
        self._gm = [sd * z[i] for i, sd in enumerate(self._gm_std)]
        self._noise = [sd * z[i] for i, sd in enumerate(self.pos_std_m)]
        self._gm_boot, self._noise_boot = list(self._gm), list(self._noise)  # what the ground relaxes to
        self.vel_error_ned_m_s = [0.0, 0.0, 0.0]
        self._drift = [0.0, 0.0, 0.0]
        self.offset_ned_m = list(self._noise)
        self._apply(s_true)

    def on_arm(self) -> None:
        """The random stream restarts at each arming from the seed and the arming count, and nothing is drawn on the
        ground: a flight's draws start at its take-off, whatever the wall time its client took to connect, upload
        and arm, so the same seed and the same setpoints fly the same flight. The error's state carries on (no
        jump)."""
        self._arms += 1
        self._rng = np.random.default_rng([self.seed + 7_919, self._arms])
        self._z, self._k = [], 0

    def step(self, t_s: float, s_true: list[float]) -> None:
        g, n, b, d, o = self._gm, self._noise, self.vel_error_ned_m_s, self._drift, self.offset_ned_m
        dt = self.dt_s
        if s_true[2] > -GROUND_BAND_M:  # on the ground: no draw (the class docstring), every stage relaxes undriven
            a, c, gk, decay = self._a, self._c, self._gps_k, self._ground_decay
            g0, n0 = self._gm_boot, self._noise_boot
            for i in range(3):
                g[i] = g0[i] + a[i] * (g[i] - g0[i])
                n[i] += c[i] * (n0[i] - n[i])
                b[i] *= decay
                d[i] += b[i] * dt - gk[i] * d[i]
                o[i] = d[i] + n[i]
            self._apply(s_true)
            return
        z = self._normals()
        a, bb, c, va, vb, gk = self._a, self._b, self._c, self._va, self._vb, self._gps_k
        for i in range(3):
            g[i] = a[i] * g[i] + bb[i] * z[i]
            n[i] += c[i] * (g[i] - n[i])
            b[i] = va[i] * b[i] + vb[i] * z[3 + i]
            d[i] += b[i] * dt - gk[i] * d[i]
            o[i] = d[i] + n[i]
        self._apply(s_true)

    def _apply(self, s_true: list[float]) -> None:
        s = list(s_true)
        o, b = self.offset_ned_m, self.vel_error_ned_m_s
        s[0] += o[0]
        s[1] += o[1]
        s[2] += o[2]
        s[3] += b[0]
        s[4] += b[1]
        s[5] += b[2]
        self.latest = s
