"""What `sitl.autopilot.ardupilot.model.ArduCopterController`'s 400 Hz loop carries from one run to the next, each
with its type, and ``reset``, which forgets it all (None: not yet, until the first loop in GUIDED or the first
setpoint): the controller's base class. The loop itself is in sitl/autopilot/ardupilot/model.py."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sitl.autopilot.ardupilot.shaping import LowPass2p, RatePid
    from sitl.vehicle.simulator import Setpoint


class ArduCopterLoopState:
    """The GUIDED target, the shaped desired trajectory, the controllers' filters and integrators, the attitude
    target (the module docstring)."""

    # made by the controller's __init__, reset here
    _rate: tuple[RatePid, RatePid, RatePid]  # ATC_RAT_RLL_, ATC_RAT_PIT_, ATC_RAT_YAW_
    _gyro_f: list[LowPass2p]  # the gyro's low-pass per axis (INS_GYRO_FILTER)
    # set by reset
    _sp_obj: Setpoint | None  # the setpoint the target was last taken from
    _tgt: list[float] | None  # GUIDED target [pn, pe, pd, vn, ve, vd, an, ae, ad], m, m/s, m/s^2 NED
    _des: list[float] | None  # shaped desired [pn, pe, pd, vn, ve, vd, an, ae, ad]
    _yaw_tgt: float | None  # rad
    _yaw_rate_tgt: float  # rad/s
    _vel_err: list[float] | None  # PSC_VELXY error (n, e), filtered (FLTE), m/s
    _vel_d: list[float]  # its derivative, filtered (FLTD), m/s^2
    _vel_i: list[float]  # PSC_VELXY integrator (n, e)
    _velz_err: float | None  # PSC_VELZ error, filtered, m/s up
    _velz_i: float
    _accz_err: float | None  # PSC_ACCZ error, filtered, cm/s^2 up
    _accz_i: float
    _acc_meas_up: float  # measured vertical acceleration, filtered (INS_ACCEL_FILTER), m/s^2
    _vd_prev: float | None  # the previous loop's down velocity, m/s
    _thr_filt: float | None  # throttle as the motors filter it, 0..1
    _att: list[float] | None  # attitude target: roll, pitch, yaw, rad
    _att_rate: list[float]  # its euler rates, rad/s
    # what ATTITUDE_TARGET reports: rotation matrix (row-major), body rates (rad/s), thrust (N)
    _target: tuple[tuple[float, ...], tuple[float, float, float], float]

    def reset(self) -> None:
        self._sp_obj = None
        self._tgt = None  # GUIDED target [pn, pe, pd, vn, ve, vd, an, ae, ad]
        self._des = None  # shaped desired [pn, pe, pd, vn, ve, vd, an, ae, ad]
        self._yaw_tgt, self._yaw_rate_tgt = None, 0.0
        self._vel_err = None  # PSC_VELXY error, filtered (FLTE)
        self._vel_d, self._vel_i = [0.0, 0.0], [0.0, 0.0]
        self._velz_err, self._velz_i = None, 0.0
        self._accz_err, self._accz_i = None, 0.0
        self._acc_meas_up, self._vd_prev, self._thr_filt = 0.0, None, None
        self._att = None  # attitude target: roll, pitch, yaw (rad) and their euler rates
        self._att_rate = [0.0, 0.0, 0.0]
        for pid in self._rate:
            pid.reset()
        for f in self._gyro_f:
            f.primed = False
        self._target = ((1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), 0.0)
