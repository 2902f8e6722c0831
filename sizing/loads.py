"""Maximum load requirements: the wheel torque of Eq. (1) in the three scenarios of Table 2.

References
----------
.. [1] Components Sizing and Performance Analysis of Hydro-Mechanical Power Split Transmission
   Applied to a Wheel Loader, Energies 12(9):1613 (2019), Section 3.1, Eq. (1), Table 2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pstopt.domain import Vehicle
from pstopt.units import KMH_TO_MPS


def slope_angle(grade):
    """Slope angle of a grade given as rise over run (30 % is 0.30).

    Parameters
    ----------
    grade : array_like
        Rise over run. [-]

    Returns
    -------
    numpy.ndarray or float
        Slope angle. [rad]
    """
    return np.arctan(grade)


def wheel_torque(
    total_mass,
    acceleration,
    *,
    slope_angle=0.0,
    rolling_resistance,
    rolling_radius,
    pull_force=0.0,
    gravity,
):
    """Torque the wheels must apply, Eq. (1) with the rolling radius and the pull force.

    ``T_W = (m (g R cos(theta) + g sin(theta) + a) + F_pull) r``. Eq. (1) as printed omits the
    rolling radius r (it gives a force) and the pull force of scenario II; Eq. (24) has both.

    Parameters
    ----------
    total_mass : array_like
        Vehicle and payload mass, m_veh + m_cargo. [kg]
    acceleration : array_like
        Constant vehicle acceleration a_veh. [m/s^2]
    slope_angle : array_like, default 0
        Slope angle theta. [rad]
    rolling_resistance : array_like
        Rolling resistance coefficient R of the ground. [-]
    rolling_radius : array_like
        Dynamic rolling radius r. [m]
    pull_force : array_like, default 0
        Traction force for pulling effort F_pull. [N]
    gravity : float
        Gravitational acceleration g. [m/s^2]

    Returns
    -------
    numpy.ndarray or float
        Wheel torque T_W. [N m]
    """
    road_force = total_mass * (
        gravity * rolling_resistance * np.cos(slope_angle)
        + gravity * np.sin(slope_angle)
        + acceleration
    )
    return (road_force + pull_force) * rolling_radius


@dataclass(frozen=True)
class Scenario:
    """One load scenario of Table 2, with every input of Eq. (1) in SI units."""

    name: str  # "I", "II", "III" as in Table 2
    description: str
    total_mass: float  # vehicle and payload [kg]
    cargo_mass: float  # payload [kg]
    acceleration: float  # [m/s^2]
    grade: float  # rise over run [-]
    slope_angle: float  # [rad]
    rolling_resistance: float  # [-]
    pull_force: float  # [N]
    rolling_radius: float  # [m]
    gravity: float  # [m/s^2]

    @property
    def wheel_torque(self) -> float:
        """Wheel torque of this scenario, Eq. (1). [N m]"""
        return float(
            wheel_torque(
                self.total_mass,
                self.acceleration,
                slope_angle=self.slope_angle,
                rolling_resistance=self.rolling_resistance,
                rolling_radius=self.rolling_radius,
                pull_force=self.pull_force,
                gravity=self.gravity,
            )
        )


def load_scenarios(vehicle: Vehicle) -> tuple[Scenario, Scenario, Scenario]:
    """The three maximum-load scenarios of Table 2 for a vehicle.

    I: flat asphalt, payload, 0 to the maximum speed in the given time. II: flat soil, payload,
    maximum pull force, 0 to the low speed in the given time. III: as II without pull, on the
    maximum slope of soil. The grade (30 %) is read as rise over run, theta = atan(0.30).

    Parameters
    ----------
    vehicle : pstopt.domain.Vehicle
        Specification (Table 1) with its scenario definitions (Table 2).

    Returns
    -------
    tuple of Scenario
        Scenarios I, II and III.
    """
    sc = vehicle.scenarios
    mass = vehicle.mass_kg + vehicle.max_cargo_kg
    low_speed_accel = sc.low_speed_kmh * KMH_TO_MPS / sc.low_speed_accel_time_s
    common = dict(
        total_mass=mass,
        cargo_mass=vehicle.max_cargo_kg,
        rolling_radius=vehicle.rolling_radius_m,
        gravity=vehicle.gravity_mps2,
    )
    accel_low = f"0 to {sc.low_speed_kmh:g} km/h in {sc.low_speed_accel_time_s:g} s"
    soil = f"soil (R = {vehicle.rolling_resistance_soil:g})"
    return (
        Scenario(
            "I",
            f"0 to {vehicle.max_speed_kmh:g} km/h in {sc.accel_time_max_speed_s:g} s, "
            f"flat asphalt (R = {vehicle.rolling_resistance_asphalt:g})",
            acceleration=vehicle.max_speed_mps / sc.accel_time_max_speed_s,
            grade=0.0,
            slope_angle=0.0,
            rolling_resistance=vehicle.rolling_resistance_asphalt,
            pull_force=0.0,
            **common,
        ),
        Scenario(
            "II",
            f"{accel_low}, flat {soil}, pulling {vehicle.max_pull_n / 1e3:g} kN",
            acceleration=low_speed_accel,
            grade=0.0,
            slope_angle=0.0,
            rolling_resistance=vehicle.rolling_resistance_soil,
            pull_force=vehicle.max_pull_n,
            **common,
        ),
        Scenario(
            "III",
            f"{accel_low}, {vehicle.max_slope:.0%} slope of {soil}",
            acceleration=low_speed_accel,
            grade=vehicle.max_slope,
            slope_angle=float(slope_angle(vehicle.max_slope)),
            rolling_resistance=vehicle.rolling_resistance_soil,
            pull_force=0.0,
            **common,
        ),
    )


@dataclass(frozen=True)
class GearTorques:
    """Wheel torques the two gears must deliver (the M_III and M_I of Eq. 4). [N m]"""

    low: float  # low gear: the larger of scenarios II and III (M_III in the paper)
    high: float  # high gear: scenario I (M_I)


def gear_torques(scenarios) -> GearTorques:
    """Wheel torques required in low and high gear from the scenarios of Table 2.

    The low gear carries the low-speed scenarios II and III (the paper's M_III, the larger of
    the two there); the high gear carries scenario I (M_I).

    Parameters
    ----------
    scenarios : sequence of Scenario
        Scenarios I, II, III as returned by :func:`load_scenarios`.

    Returns
    -------
    GearTorques
        Required wheel torques. [N m]
    """
    by_name = {s.name: s.wheel_torque for s in scenarios}
    return GearTorques(low=max(by_name["II"], by_name["III"]), high=by_name["I"])
