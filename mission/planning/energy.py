"""The energy a trajectory takes from the battery, and what a sortie has to spend (pure functions, ENU metres).

Power is the rotary-wing model of Zeng, Xu and Zhang, "Energy minimization for wireless communication with
rotary-wing UAV", IEEE Trans. Wireless Commun. 18(4), 2019, eq. (12), at forward (horizontal) speed V:

    P_level(V) = P0 (1 + 3 V^2 / U_tip^2) + Pi (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2) + 1/2 rho S V^3

(blade profile, induced and parasite power; P0 + Pi is the hover power, S = d0 s A the fuselage's equivalent
flat-plate area), with the rotor part scaled by (T / m g)^(3/2), the momentum-theory dependence of rotor power on
thrust, for the thrust T = m |a + g| an acceleration asks for, and the climb's power m g v_z / eta on top (a
descent saves ``descent_recovery`` m g |v_z|: none by default). In hover (V = 0, a = 0) it is the hover power,
and a steady climb of h metres adds m g h / eta.

A sortie also climbs from the ground to the take-off altitude before its trajectory and comes down after it
(``takeoff_landing_energy_j``), and it must land with the battery's reserve left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mission.config import Battery, PowerModel
from mission.planning.trajectory import PiecewisePolynomial

G_M_S2 = 9.80665
#: the sample step of the energy integral: a minimum-snap leg changes over seconds, so 20 ms resolves it
SAMPLE_S = 0.02


def power_w(
    velocity_enu_m_s: NDArray[np.float64], acceleration_enu_m_s2: NDArray[np.float64], model: PowerModel
) -> NDArray[np.float64]:
    """(N,) electrical power at N samples of velocity and acceleration (N, 3), ENU (module docstring)."""
    v = np.asarray(velocity_enu_m_s, dtype=float).reshape(-1, 3)
    a = np.asarray(acceleration_enu_m_s2, dtype=float).reshape(-1, 3)
    speed2 = v[:, 0] ** 2 + v[:, 1] ** 2
    v0 = model.induced_velocity_m_s
    profile = model.profile_fraction * (1.0 + 3.0 * speed2 / model.rotor_tip_speed_m_s**2)
    ratio = speed2 / (2.0 * v0**2)
    induced = (1.0 - model.profile_fraction) * np.sqrt(np.sqrt(1.0 + ratio**2) - ratio)
    thrust = np.linalg.norm(a + np.array([0.0, 0.0, G_M_S2]), axis=1) / G_M_S2
    parasite = 0.5 * model.air_density_kg_m3 * model.flat_plate_area_m2 * speed2**1.5
    weight_n = model.mass_kg * G_M_S2
    vz = v[:, 2]
    climb = np.where(vz > 0.0, weight_n * vz / model.climb_efficiency, model.descent_recovery * weight_n * vz)
    p: NDArray[np.float64] = np.maximum(model.hover_power_w * thrust**1.5 * (profile + induced) + parasite + climb, 0.0)
    return p


def trajectory_energy_j(trajectory: PiecewisePolynomial, model: PowerModel, sample_s: float = SAMPLE_S) -> float:
    """The energy of flying ``trajectory``: its power (``power_w``) integrated over its samples (trapezoid rule,
    at most ``sample_s`` apart)."""
    duration = trajectory.duration_s
    t = np.linspace(0.0, duration, max(2, int(np.ceil(duration / sample_s)) + 1))
    p = power_w(trajectory.evaluate(t, 1), trajectory.evaluate(t, 2), model)
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))


def takeoff_landing_energy_j(altitude_m: float, climb_m_s: float, descent_m_s: float, model: PowerModel) -> float:
    """The vertical climb from the ground to ``altitude_m`` and the descent back, each at its speed limit."""
    up = np.array([[0.0, 0.0, climb_m_s]])
    down = np.array([[0.0, 0.0, -descent_m_s]])
    still = np.zeros((1, 3))
    return float(
        power_w(up, still, model)[0] * altitude_m / climb_m_s
        + power_w(down, still, model)[0] * altitude_m / descent_m_s
    )


@dataclass(frozen=True)
class EnergyBudget:
    """A sortie's energy against its battery: what the flight takes, what the battery holds and keeps back."""

    flight_j: float  # the trajectory, take-off altitude to take-off altitude
    takeoff_landing_j: float  # the climb to the take-off altitude and the landing
    battery_j: float | None  # the battery's usable energy, reserve included; None: the config gives no battery
    reserve_j: float | None  # what must be left at landing

    @property
    def needed_j(self) -> float:
        return self.flight_j + self.takeoff_landing_j

    @property
    def available_j(self) -> float | None:
        """What one sortie may spend: the battery less its reserve."""
        return None if self.battery_j is None or self.reserve_j is None else self.battery_j - self.reserve_j

    @property
    def left_j(self) -> float | None:
        """What the battery holds at landing."""
        return None if self.battery_j is None else self.battery_j - self.needed_j

    @property
    def fits(self) -> bool:
        """Lands with the reserve left (true without a battery: nothing to check against)."""
        available = self.available_j
        return available is None or self.needed_j <= available

    def as_dict(self) -> dict[str, float | bool | None]:
        return {
            "flight_j": self.flight_j,
            "takeoff_landing_j": self.takeoff_landing_j,
            "battery_j": self.battery_j,
            "reserve_j": self.reserve_j,
            "needed_j": self.needed_j,
            "left_j": self.left_j,
            "fits": self.fits,
        }


def energy_budget(
    trajectory: PiecewisePolynomial,
    battery: Battery | None,
    takeoff_altitude_m: float,
    climb_m_s: float,
    descent_m_s: float,
) -> EnergyBudget:
    """The budget of one sortie flying ``trajectory`` (the default power model when the config has no battery)."""
    model = battery.power if battery is not None else PowerModel()
    return EnergyBudget(
        flight_j=trajectory_energy_j(trajectory, model),
        takeoff_landing_j=takeoff_landing_energy_j(takeoff_altitude_m, climb_m_s, descent_m_s, model),
        battery_j=None if battery is None else battery.energy_j,
        reserve_j=None if battery is None else battery.energy_j * battery.reserve,
    )


@dataclass(frozen=True)
class SortieSplit:
    """Why and how a plan that does not fit its battery was split (mission/planning/sorties.py): the best single
    tour's need against one sortie's energy, the lower bound on the count that gives, and the work it took."""

    needed_j: float  # the best single tour's energy, take-off and landing included
    available_j: float  # what one sortie may spend (the battery less its reserve)
    lower_bound: int  # ceil(needed_j / available_j): no fewer sorties can carry the single tour's energy
    attempts: int  # splits solved: more than one when a sortie's own trajectory took more than the matrix said
    legs_planned: int  # A* legs planned for the energy matrix

    def as_dict(self) -> dict[str, float | int]:
        return dict(vars(self))
