"""The norms' feasible intervals for a vehicle: one source for the sizing tables and the space.

Each function binds the vehicle's data (Table 1: efficiencies, pressure, speeds, radius) and the
required wheel torques (Table 2) to the pure norms of :mod:`pstopt.sizing.norms`, and returns
the bounds as arrays: unit data and ratios may be scalars or arrays (one entry per catalogue
unit, or per design) and the result broadcasts. :mod:`pstopt.sizing.tables` labels these
bounds per catalogue unit (Tables 3, 5, 6); :mod:`pstopt.sizing.decode` places design variables
inside them. SI units: displacements [m^3/rad], speeds [rad/s], ratios [-].

Speed norms take the engine (carrier) speed as an argument, default the rated speed (as the
paper); torque norms use the rated power and speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pstopt.domain import SizingEfficiencies, Vehicle
from pstopt.sizing import norms
from pstopt.sizing.loads import GearTorques


# --- efficiency products of the norms (Table 1) -------------------------------------------


def hst_unit2_efficiency(eff: SizingEfficiencies) -> float:
    """HST Unit 2 to the wheels, Eq. (4): eta_t2 eta_g eta_axle. [-]"""
    return eff.unit2_torque * eff.gearbox * eff.axle


def pst_unit2_efficiency(eff: SizingEfficiencies) -> float:
    """PST Unit 2 to the wheels through split gear 2, Eq. (9): eta_t2 eta_g2 eta_g eta_axle. [-]"""
    return eff.unit2_torque * eff.split_gear_2 * eff.gearbox * eff.axle


def pst_unit1_efficiency(eff: SizingEfficiencies) -> float:
    """PST ring to Unit 1 through split gear 1, Eq. (11): eta_g1 eta_o eta_t1. [-]"""
    return eff.split_gear_1 * eff.planetary * eff.unit1_torque


# --- Unit 2 and the gearbox: Eqs. (3)-(4) (HST) and (8)-(9) (PST) -----------------------------


@dataclass(frozen=True)
class GearBounds:
    """Bounds per gear on the overall ratio from Unit 2's shaft to the wheels. [-]

    HST (Eqs. 3-4): ``i_low`` in [low_min, low_max], ``i_high`` in [high_min, high_max].
    PST (Eqs. 8-9): the same for ``i2 i_low`` and ``i2 i_high``. Minima from the torque norm,
    maxima from the speed norm.
    """

    low_min: np.ndarray
    low_max: np.ndarray
    high_min: np.ndarray
    high_max: np.ndarray

    def step_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Range of the gear step i_high / i_low within which some i2 meets Eqs. (8)-(9). [-]

        ``max(low_min/i_low, high_min/i_high) <= min(low_max/i_low, high_max/i_high)`` holds for
        some i2 exactly when ``high_min/low_max <= i_high/i_low <= high_max/low_min`` (and each
        gear's own bounds are in order).
        """
        return self.high_min / self.low_max, self.high_max / self.low_min


def unit2_gear_bounds(
    vehicle: Vehicle, torques: GearTorques, displacement, max_speed, *, efficiency: float
) -> GearBounds:
    """Torque norm Eq. (4)/(9) and speed norm Eq. (3)/(8) per gear for Unit 2.

    Parameters
    ----------
    vehicle : pstopt.domain.Vehicle
        Specification (Table 1).
    torques : GearTorques
        Required wheel torques M_III (low gear) and M_I (high gear). [N m]
    displacement : array_like
        Unit 2 full displacement D_2. [m^3/rad]
    max_speed : array_like
        Unit 2 maximum speed n_2max. [rad/s]
    efficiency : float
        :func:`hst_unit2_efficiency` or :func:`pst_unit2_efficiency` of ``vehicle.efficiency``. [-]

    Returns
    -------
    GearBounds
    """
    dp, r = vehicle.max_dp_pa, vehicle.rolling_radius_m
    return GearBounds(
        low_min=norms.torque_norm_min_ratio(
            torques.low, displacement, max_dp=dp, efficiency=efficiency
        ),
        low_max=norms.speed_norm_max_ratio(vehicle.shift_speed_mps, max_speed, rolling_radius=r),
        high_min=norms.torque_norm_min_ratio(
            torques.high, displacement, max_dp=dp, efficiency=efficiency
        ),
        high_max=norms.speed_norm_max_ratio(vehicle.max_speed_mps, max_speed, rolling_radius=r),
    )


def pst_split_ratio_2_interval(
    vehicle: Vehicle, torques: GearTorques, displacement, max_speed, low_ratio, high_ratio
) -> tuple[np.ndarray, np.ndarray]:
    """Interval of the PST's i2: torque norm Eq. (9) to speed norm Eq. (8). [-]

    ``low_ratio``, ``high_ratio`` are i_low, i_high of Eq. (2); Unit 2 data as in
    :func:`unit2_gear_bounds`.
    """
    lower = norms.split_ratio_2_min(
        displacement,
        low_ratio,
        high_ratio,
        low_gear_torque=torques.low,
        high_gear_torque=torques.high,
        max_dp=vehicle.max_dp_pa,
        efficiency=pst_unit2_efficiency(vehicle.efficiency),
    )
    upper = norms.split_ratio_2_max(
        max_speed,
        low_ratio,
        high_ratio,
        shift_speed=vehicle.shift_speed_mps,
        max_speed=vehicle.max_speed_mps,
        rolling_radius=vehicle.rolling_radius_m,
    )
    return lower, upper


# --- Unit 1: Eq. (5) (HST) and Eqs. (10)-(11) (PST) ---------------------------------------------


def hst_unit1_min_displacement(vehicle: Vehicle) -> float:
    """Smallest HST Unit 1 displacement that takes the rated engine power, Eq. (5). [m^3/rad]"""
    return norms.unit1_min_displacement(
        vehicle.rated_power_w,
        vehicle.rated_speed_radps,
        max_dp=vehicle.max_dp_pa,
        torque_efficiency=vehicle.efficiency.unit1_torque,
    )


def pst_split_ratio_1_interval(
    vehicle: Vehicle, displacement, max_speed, planetary_ratio, *, engine_speed=None
) -> tuple[np.ndarray, np.ndarray]:
    """Interval of the PST's i1: speed norm Eq. (10) at standstill to torque norm Eq. (11). [-]

    Parameters
    ----------
    vehicle : pstopt.domain.Vehicle
    displacement, max_speed : array_like
        Unit 1 full displacement D_1 [m^3/rad] and maximum speed n_1max [rad/s].
    planetary_ratio : array_like
        i_o of Eq. (6). [-]
    engine_speed : array_like, optional
        Carrier speed n_E of the speed norm (default the rated speed). [rad/s]
    """
    speed = vehicle.rated_speed_radps if engine_speed is None else engine_speed
    lower = norms.split_ratio_1_min(max_speed, planetary_ratio, engine_speed=speed)
    upper = norms.split_ratio_1_max(
        displacement,
        planetary_ratio,
        engine_speed=vehicle.rated_speed_radps,
        engine_power=vehicle.rated_power_w,
        max_dp=vehicle.max_dp_pa,
        efficiency=pst_unit1_efficiency(vehicle.efficiency),
    )
    return lower, upper


def pst_split_ratio_1_min_reversed(
    vehicle: Vehicle, max_speed, planetary_ratio, low_ratio, high_ratio, *, engine_speed=None
):
    """Lower bound of i1 from Unit 1's speed with the ring running backwards (Eq. 10 extended).

    See :func:`pstopt.sizing.norms.split_ratio_1_min_reversed`; 0 where the ring does not
    reverse below each gear's top speed. [-]
    """
    speed = vehicle.rated_speed_radps if engine_speed is None else engine_speed
    return norms.split_ratio_1_min_reversed(
        max_speed,
        planetary_ratio,
        low_ratio,
        high_ratio,
        shift_speed=vehicle.shift_speed_mps,
        max_speed=vehicle.max_speed_mps,
        engine_speed=speed,
        rolling_radius=vehicle.rolling_radius_m,
    )


def pst_max_engine_speed(vehicle: Vehicle, displacement, max_speed):
    """Largest engine speed at which Eqs. (10)-(11) leave an i1, for any i_o. [rad/s]

    Eq. (10) <= Eq. (11) reduces to ``n_E <= n_1max dp_max D_1 / (eta T_rated)`` with
    ``T_rated = P_E / omega_E`` and ``eta = eta_g1 eta_o eta_t1``: the i_o terms cancel.
    """
    rated_torque = vehicle.rated_power_w / vehicle.rated_speed_radps
    return (
        np.asarray(max_speed)
        * vehicle.max_dp_pa
        * np.asarray(displacement)
        / (pst_unit1_efficiency(vehicle.efficiency) * rated_torque)
    )


# --- Eq. (7): the full mechanical point ---------------------------------------------------------


def mechanical_point_planetary_ratio(vehicle: Vehicle, low_ratio, high_ratio, *, engine_speed=None):
    """i_o that puts the full mechanical point at each gear's top speed, Eq. (7). [-]

    ``engine_speed`` defaults to the rated speed. [rad/s]
    """
    speed = vehicle.rated_speed_radps if engine_speed is None else engine_speed
    return norms.planetary_ratio(
        low_ratio,
        high_ratio,
        shift_speed=vehicle.shift_speed_mps,
        max_speed=vehicle.max_speed_mps,
        engine_speed=speed,
        rolling_radius=vehicle.rolling_radius_m,
    )


def mechanical_point_max_gear_ratios(
    vehicle: Vehicle, planetary_ratio, axle_ratio, *, engine_speed=None
) -> tuple[np.ndarray, np.ndarray]:
    """Largest gearbox ratios i_I, i_II for which Eq. (7) needs at most ``planetary_ratio``. [-]

    The inverse of Eq. (7) per gear (:func:`pstopt.sizing.norms.mechanical_point_max_ratio`).
    """
    speed = vehicle.rated_speed_radps if engine_speed is None else engine_speed
    per = dict(engine_speed=speed, rolling_radius=vehicle.rolling_radius_m, axle_ratio=axle_ratio)
    return (
        norms.mechanical_point_max_ratio(planetary_ratio, vehicle.shift_speed_mps, **per),
        norms.mechanical_point_max_ratio(planetary_ratio, vehicle.max_speed_mps, **per),
    )
