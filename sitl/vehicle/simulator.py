"""Quadrotor SITL core: rigid-body physics (eqs. 3-4) + geometric controller (eqs. 5-6) + wind.

The MAVLink autopilot (`sitl/autopilot/core.py`) drives a `Simulator` with `Setpoint`s in world NED.
Physics runs at `rate_hz` (fixed-step RK4, default 500 Hz); the controller runs every
`rate_hz / controller_rate_hz` physics steps with its motor commands held in between
(zero-order hold; default: every step).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sitl.vehicle.attitude_target import AttitudeTarget
from sitl.vehicle.controller import ControllerGains, GeometricController
from sitl.vehicle.dynamics import (
    STATE_LEN,
    DynamicsConstants,
    QuadrotorParams,
    VehicleState,
    apply_ground_contact,
    rk4_step,
    yaw_from_quat,
)
from sitl.vehicle.reference import PropagatedReference
from sitl.vehicle.wind import WindModel, WindParams


@dataclass
class Setpoint:
    """Target in world NED. None fields (or NaN components) are ignored as PX4's type_mask does.

    pos None -> pure velocity control; vel None -> zero velocity target; acc None -> no
    feedforward; yaw None -> hold the current yaw (integrating yaw_rate if given).
    jerk / snap / yaw_acc are optional extras (feedforward body rate and angular acceleration): exact for
    in-process trajectory tracking, estimated from the stream for MAVLink setpoints (sitl/vehicle/reference.py).
    t_ref_s: the time the setpoint is for; with it the controller evaluates the setpoint's Taylor polynomial at
    each step, in full for ``horizon_s`` past ``t_ref_s``, then at constant acceleration for ``coast_s``
    (``sitl.vehicle.reference.PropagatedReference``). None: the setpoint is held as given.
    """

    pos_ned_m: np.ndarray | None = None
    vel_ned_m_s: np.ndarray | None = None
    acc_ned_m_s2: np.ndarray | None = None
    yaw_rad: float | None = None  # NED yaw, 0 = north, positive clockwise seen from above
    yaw_rate_rad_s: float | None = None
    jerk_ned_m_s3: np.ndarray | None = None
    snap_ned_m_s4: np.ndarray | None = None
    yaw_acc_rad_s2: float | None = None
    t_ref_s: float | None = None
    horizon_s: float = 0.0
    coast_s: float = 0.0


class VehicleController(Protocol):
    """What `Simulator` asks of a flight controller. `s` is the state list of `sitl.vehicle.dynamics.VehicleState.to_list`
    (NED position, velocity, quaternion wxyz, FRD body rates, rotor thrusts) as the estimator gives it."""

    @property
    def attitude_target(self) -> AttitudeTarget:
        """What ATTITUDE_TARGET reports: the controller's attitude, body-rate and thrust setpoint."""

    def update(self, s: list[float], sp: Setpoint) -> list[float]:
        """Four rotor thrust commands (N, motor order of `QuadrotorParams.mixer_matrix`) for setpoint `sp`."""

    def reset(self) -> None:
        """Forget all state (arming, disarming, no setpoint)."""

    def reset_integrator(self) -> None:
        """On the ground: integrators must not wind up against the contact."""

    def set_passive_target(self, yaw_rad: float, thrust_n: float) -> None:
        """What ATTITUDE_TARGET reports while not flying."""


class StateEstimator(Protocol):
    """The state an autopilot believes: `step` is called once per controller tick with the true state and
    advances the model; `latest` is what the controller and the telemetry see until the next tick."""

    latest: list[float]

    def reset(self, t_s: float, s_true: list[float]) -> None: ...

    def step(self, t_s: float, s_true: list[float]) -> None: ...


@dataclass
class AutopilotModel:
    """A flavour's autopilot-true vehicle: the physics constants, the autopilot's own position
    controller and estimator, and the parameter defaults they imply (e.g. ``SIM_SP_PROPAGATE`` = 0: setpoints held
    as received). If the controller has ``bind_params(params: dict)``, the SITL hands it the autopilot's live
    parameter table, so PARAM_SET of a gain takes effect as on the real autopilot."""

    params: QuadrotorParams
    controller: VehicleController
    estimator: StateEstimator | None = None
    rate_hz: float = 500.0
    controller_rate_hz: float = 250.0
    param_defaults: dict[str, float] = dataclasses.field(default_factory=dict)


@dataclass
class EstimateNoise:
    """White Gaussian noise added to the true state by `Simulator.estimate()` (std per axis)."""

    pos_std_m: float = 0.0
    vel_std_m_s: float = 0.0
    att_std_rad: float = 0.0  # small-angle rotation noise
    gyro_std_rad_s: float = 0.0
    controller_uses_estimate: bool = True  # the controller sees the noisy estimate, like an EKF output


class TruthLog:
    """True state every `every_n_steps` steps, in preallocated arrays that double when full."""

    def __init__(self, every_n_steps: int = 1, capacity: int = 8192):
        self.every_n_steps = max(1, int(every_n_steps))
        self._buf = np.empty((capacity, 1 + STATE_LEN))
        self._n = 0

    def append(self, t_s: float, s: list[float]) -> None:
        if self._n >= self._buf.shape[0]:
            self._buf = np.concatenate([self._buf, np.empty_like(self._buf)])
        row = self._buf[self._n]
        row[0] = t_s
        row[1:] = s
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def as_arrays(self) -> dict[str, np.ndarray]:
        """Copies: t_s (N,), pos_ned_m (N,3), vel_ned_m_s (N,3), quat_wxyz (N,4),
        omega_frd_rad_s (N,3), motor_thrust_n (N,4)."""
        b = self._buf[: self._n]
        return {
            "t_s": b[:, 0].copy(),
            "pos_ned_m": b[:, 1:4].copy(),
            "vel_ned_m_s": b[:, 4:7].copy(),
            "quat_wxyz": b[:, 7:11].copy(),
            "omega_frd_rad_s": b[:, 11:14].copy(),
            "motor_thrust_n": b[:, 14:18].copy(),
        }


class Simulator:
    """Quadrotor on the ground at the NED origin, disarmed. Advance with `step`."""

    def __init__(
        self,
        params: QuadrotorParams,
        wind: WindParams | None = None,
        *,
        rate_hz: float = 500.0,
        seed: int = 0,
        estimate_noise: EstimateNoise | None = None,
        gains: ControllerGains | None = None,
        controller_rate_hz: float | None = None,
        initial_state: VehicleState | None = None,
        truth_log: TruthLog | bool | None = None,
        controller_params: QuadrotorParams | None = None,
        controller: VehicleController | None = None,
        estimator: StateEstimator | None = None,
    ):
        """`controller_params`: the controller's model of the vehicle (default: the true `params`;
        give a perturbed copy to test robustness to model error). `controller`: the flight controller flying the
        setpoints (default: the paper's geometric controller, eqs. 5-6); `estimator`: the state the controller and
        the telemetry see (default: the truth plus `estimate_noise`). Both are how a flavour reproduces its
        autopilot (sitl/autopilot/px4/model.py, sitl/autopilot/ardupilot/model.py)."""
        if rate_hz < 400.0:
            raise ValueError(f"rate_hz: {rate_hz} < 400 (RK4 with a 0.03 s rotor lag needs >= 400 Hz)")
        self.params = params
        self.rate_hz = float(rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        ctrl_hz = self.rate_hz if controller_rate_hz is None else float(controller_rate_hz)
        div = self.rate_hz / ctrl_hz
        if ctrl_hz <= 0 or abs(div - round(div)) > 1e-9:
            raise ValueError(f"controller_rate_hz: {ctrl_hz} must divide rate_hz {self.rate_hz}")
        self._ctrl_div = int(round(div))
        self.controller_rate_hz = ctrl_hz
        self._c = DynamicsConstants(params)
        self.controller = (
            controller
            if controller is not None
            else GeometricController(controller_params or params, gains, dt_s=self._ctrl_div * self.dt_s)
        )
        self.estimator = estimator
        self.wind = WindModel(wind, self.dt_s, seed=seed)
        self.estimate_noise = estimate_noise or EstimateNoise()
        self._noisy = any(
            v > 0.0
            for v in (
                self.estimate_noise.pos_std_m,
                self.estimate_noise.vel_std_m_s,
                self.estimate_noise.att_std_rad,
                self.estimate_noise.gyro_std_rad_s,
            )
        )
        self._rng = np.random.default_rng(seed + 1_000_003)
        self._s: list[float] = (initial_state or VehicleState()).to_list()
        self._t0_s = 0.0 if initial_state is None else float(initial_state.t_s)
        self.t_s = self._t0_s
        self._k = 0  # physics step counter (t_s = t0 + k dt, no accumulated round-off)
        self._f_cmd = [0.0, 0.0, 0.0, 0.0]
        self.armed = False
        self._contact = self._s[2] >= 0.0
        apply_ground_contact(self._s, self._c)
        # (t_s, state list) published at once at the end of each step: a reader on another thread (a test, the
        # server's properties) never pairs a newer time with an older state; the cache is keyed by that tuple
        self._snapshot: tuple[float, list[float]] = (self.t_s, self._s)
        self._state_cache: tuple[tuple, VehicleState] | None = None
        if truth_log is True:
            truth_log = TruthLog()
        self.truth_log: TruthLog | None = truth_log if isinstance(truth_log, TruthLog) else None
        if self.truth_log is not None:
            self.truth_log.append(self.t_s, self._s)
        if self.estimator is not None:
            self.estimator.reset(self.t_s, self._s)

    # -- arming ----------------------------------------------------------------------------------
    def arm(self) -> None:
        self.armed = True
        self.controller.reset()
        on_arm = getattr(self.estimator, "on_arm", None)
        if on_arm is not None:  # an estimator's draws restart at arming (Ekf2Estimate.on_arm)
            on_arm()

    def disarm(self) -> None:
        """Motors commanded to zero thrust (they spin down with the rotor lag)."""
        self.armed = False
        self.controller.reset()

    # -- state -----------------------------------------------------------------------------------
    @property
    def state(self) -> VehicleState:
        """True state (a fresh copy; cached until the next step)."""
        snap = self._snapshot
        cache = self._state_cache
        if cache is None or cache[0] is not snap:
            cache = (snap, VehicleState.from_list(*snap))
            self._state_cache = cache
        return cache[1]

    def set_state(self, state: VehicleState) -> None:
        """Teleport (tests, starting in the air); the clock is kept (state.t_s is ignored)."""
        self._s = state.to_list()
        self._contact = apply_ground_contact(self._s, self._c)
        self._snapshot = (self.t_s, self._s)

    @property
    def on_ground(self) -> bool:
        """Resting on the ground (in contact, thrust below weight) after the last step."""
        return self._contact

    @property
    def last_thrusts_n(self) -> np.ndarray:
        """Actual rotor thrusts (N, motor order 1..4 = FR, RL, FL, RR) -- paper Fig. 10."""
        return np.array(self._s[13:17])

    @property
    def last_motor_cmd_n(self) -> np.ndarray:
        return np.array(self._f_cmd)

    @property
    def last_attitude_target(self) -> AttitudeTarget:
        return self.controller.attitude_target

    @property
    def wind_ned_m_s(self) -> np.ndarray:
        return np.array(self.wind.current_ned_m_s)

    def estimate(self) -> VehicleState:
        """The estimator's latest state, else the true state plus `estimate_noise` (no noise by default)."""
        if self.estimator is not None:
            return VehicleState.from_list(self.t_s, self.estimator.latest)
        if not self._noisy:
            return VehicleState.from_list(self.t_s, self._s)
        return VehicleState.from_list(self.t_s, self._noisy_list())

    def _noisy_list(self, true_s: list[float] | None = None) -> list[float]:
        n = self.estimate_noise
        s = list(self._s if true_s is None else true_s)
        z = self._rng.standard_normal(12)
        for i in range(3):
            s[i] += n.pos_std_m * z[i]
            s[3 + i] += n.vel_std_m_s * z[3 + i]
            s[10 + i] += n.gyro_std_rad_s * z[9 + i]
        if n.att_std_rad > 0.0:
            ax, ay, az = (0.5 * n.att_std_rad * z[6 + i] for i in range(3))
            qw, qx, qy, qz = s[6:10]
            # q (x) (1, a)
            q = (
                qw - qx * ax - qy * ay - qz * az,
                qx + qw * ax + qy * az - qz * ay,
                qy + qw * ay + qz * ax - qx * az,
                qz + qw * az + qx * ay - qy * ax,
            )
            norm = math.sqrt(sum(v * v for v in q))
            s[6:10] = [v / norm for v in q]
        return s

    # -- stepping --------------------------------------------------------------------------------
    def step(self, setpoint: Setpoint | None, n_steps: int = 1) -> None:
        """Advance `n_steps` physics steps, the controller tracking `setpoint`.

        Disarmed: zero thrust. Armed with `setpoint=None`: idle thrust (below the weight).
        """
        c = self._c
        dt = self.dt_s
        div = self._ctrl_div
        ctrl = self.controller
        wind = self.wind
        log = self.truth_log
        log_every = log.every_n_steps if log is not None else 0
        idle = self.params.idle_thrust_fraction * self.params.max_thrust_per_rotor_n
        s = self._s
        t = self.t_s
        ref = None if setpoint is None or setpoint.t_ref_s is None else PropagatedReference(setpoint)
        est = self.estimator
        for _ in range(n_steps):
            if self._k % div == 0:
                if est is not None:
                    est.step(t, s)
                if not self.armed or setpoint is None:
                    f = idle if self.armed else 0.0
                    self._f_cmd = [f, f, f, f]
                    ctrl.reset()
                    ctrl.set_passive_target(yaw_from_quat(s[6:10]), 4.0 * f)
                elif est is not None:
                    self._f_cmd = ctrl.update(est.latest, setpoint if ref is None else ref.at(t))
                else:
                    sc = self._noisy_list(s) if (self._noisy and self.estimate_noise.controller_uses_estimate) else s
                    self._f_cmd = ctrl.update(sc, setpoint if ref is None else ref.at(t))
            w = wind.step()
            s = rk4_step(s, self._f_cmd, w, dt, c)
            self._contact = apply_ground_contact(s, c)
            if self._contact:
                ctrl.reset_integrator()
            self._k += 1
            t = self._t0_s + self._k * dt
            if log is not None and self._k % log_every == 0:
                log.append(t, s)
        self._s = s
        self.t_s = t
        self._snapshot = (t, s)
