"""Vehicle configuration (`configs/quadrotor.yaml`): vehicle constants, controller gains, wind.

Validated with pydantic; an unknown or bad field raises `VehicleConfigError` (a `ConfigError`
and a `ValueError`) whose message is one line naming the field, e.g.
``configs/quadrotor.yaml: vehicle.mass_kg: Input should be greater than 0``.
A wind file (e.g. `configs/wind_5ms.yaml`, top-level `wind:` block) overrides the wind section.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from mavshared.errors import ConfigError
from mavshared.yaml_config import read_yaml, validate
from sitl.vehicle.controller import ControllerGains
from sitl.vehicle.dynamics import QuadrotorParams
from sitl.vehicle.wind import WindParams

if TYPE_CHECKING:
    from sitl.vehicle.simulator import Simulator

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parents[2] / "configs" / "quadrotor.yaml"

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class VehicleConfigError(ConfigError, ValueError):
    """Bad vehicle / wind config: one line naming the field."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _Vehicle(_Strict):
    mass_kg: Pos
    inertia_kg_m2: tuple[Pos, Pos, Pos]
    arm_length_m: Pos
    max_thrust_per_rotor_n: Pos
    yaw_torque_coeff_m: Pos
    motor_time_constant_s: Pos
    drag_coeff_frd_n_per_m_s: tuple[NonNeg, NonNeg, NonNeg]
    max_tilt_deg: Annotated[float, Field(gt=0, lt=80)]
    idle_thrust_fraction: Annotated[float, Field(ge=0, lt=1)] = 0.05


class _Controller(_Strict):
    rate_hz: Annotated[float, Field(ge=400)] = 500.0
    controller_rate_hz: Pos | None = None
    kp_xy_s2: Pos
    kp_z_s2: Pos
    kv_xy_s: Pos
    kv_z_s: Pos
    ki_xy_s2: NonNeg = 4.0
    ki_z_s2: NonNeg = 4.0
    max_integral_acc_m_s2: NonNeg = 2.0
    kr_xy_s2: Pos
    kr_z_s2: Pos
    kw_xy_s: Pos
    kw_z_s: Pos
    max_vel_correction_xy_m_s: Pos
    max_vel_correction_z_m_s: Pos
    max_acc_xy_m_s2: Pos
    max_acc_up_m_s2: Pos
    max_acc_down_m_s2: Pos
    motor_lag_compensation: bool = False
    drag_compensation: bool = True


class _Wind(_Strict):
    steady_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_ned_m_s: tuple[NonNeg, NonNeg, NonNeg] = (0.0, 0.0, 0.0)
    gust_length_scale_m: Pos = 20.0
    seed: int | None = None


class _File(_Strict):
    vehicle: _Vehicle
    controller: _Controller
    wind: _Wind = _Wind()


class _WindFile(_Strict):
    wind: _Wind


@dataclass
class VehicleConfig:
    """Everything a `Simulator` needs, as the runtime dataclasses."""

    params: QuadrotorParams
    gains: ControllerGains
    wind: WindParams
    rate_hz: float = 500.0
    controller_rate_hz: float | None = None

    def make_simulator(self, **kw: Any) -> Simulator:
        """A `Simulator` with this config (keyword arguments override, e.g. seed=, wind=)."""
        from sitl.vehicle.simulator import Simulator

        args: dict[str, Any] = dict(
            wind=self.wind, rate_hz=self.rate_hz, gains=self.gains, controller_rate_hz=self.controller_rate_hz
        )
        args.update(kw)
        return Simulator(self.params, **args)


def _wind_params(w: _Wind) -> WindParams:
    return WindParams(
        steady_ned_m_s=w.steady_ned_m_s,
        gust_std_ned_m_s=w.gust_std_ned_m_s,
        gust_length_scale_m=w.gust_length_scale_m,
        seed=w.seed,
    )


def parse_vehicle_config(data: Any, source: str = "<config>") -> VehicleConfig:
    cfg = validate(_File, data, source, VehicleConfigError)
    v, c = cfg.vehicle, cfg.controller
    params = QuadrotorParams(
        mass_kg=v.mass_kg,
        inertia_kg_m2=v.inertia_kg_m2,
        arm_length_m=v.arm_length_m,
        max_thrust_per_rotor_n=v.max_thrust_per_rotor_n,
        yaw_torque_coeff_m=v.yaw_torque_coeff_m,
        motor_time_constant_s=v.motor_time_constant_s,
        drag_coeff_frd_n_per_m_s=v.drag_coeff_frd_n_per_m_s,
        max_tilt_rad=math.radians(v.max_tilt_deg),
        idle_thrust_fraction=v.idle_thrust_fraction,
    )
    if 4 * params.max_thrust_per_rotor_n <= params.weight_n * 1.1:
        raise VehicleConfigError(
            f"{source}: vehicle.max_thrust_per_rotor_n: thrust/weight "
            f"{4 * params.max_thrust_per_rotor_n / params.weight_n:.2f} must exceed 1.1"
        )
    gains = ControllerGains(
        **{k: getattr(c, k) for k in ControllerGains.__dataclass_fields__ if k in type(c).model_fields}
    )
    if c.controller_rate_hz is not None:
        ratio = c.rate_hz / c.controller_rate_hz
        if c.controller_rate_hz > c.rate_hz or abs(ratio - round(ratio)) > 1e-9:
            raise VehicleConfigError(
                f"{source}: controller.controller_rate_hz: {c.controller_rate_hz} must divide rate_hz {c.rate_hz}"
            )
    return VehicleConfig(
        params=params,
        gains=gains,
        wind=_wind_params(cfg.wind),
        rate_hz=c.rate_hz,
        controller_rate_hz=c.controller_rate_hz,
    )


def load_wind(path: str | Path) -> WindParams:
    """Read a wind file (top-level `wind:` block)."""
    path = Path(path)
    return _wind_params(validate(_WindFile, read_yaml(path, VehicleConfigError), str(path), VehicleConfigError).wind)


def load_vehicle_config(path: str | Path = DEFAULT_CONFIG_PATH, wind_path: str | Path | None = None) -> VehicleConfig:
    """Read `configs/quadrotor.yaml` (or `path`); `wind_path` replaces its wind section."""
    path = Path(path)
    cfg = parse_vehicle_config(read_yaml(path, VehicleConfigError), str(path))
    if wind_path is not None:
        cfg.wind = load_wind(wind_path)
    return cfg
