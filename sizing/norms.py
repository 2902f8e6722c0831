"""Sizing norms of the paper, Eqs. (2)-(11): bounds on ratios and displacements.

Pure functions, SI units, vectorised: every argument may be a scalar or a numpy array (one entry
per catalogue unit) and the result broadcasts. Displacements are per radian [m^3/rad], shaft
speeds in [rad/s]; ratios are speed-reducing (input speed over output speed). Efficiencies are
passed as the product that applies to the norm (e.g. eta_t2 * eta_g * eta_axle for Eq. 4).

References
----------
.. [1] Components Sizing and Performance Analysis of Hydro-Mechanical Power Split Transmission
   Applied to a Wheel Loader, Energies 12(9):1613 (2019), Sections 3.2-3.3.
"""

from __future__ import annotations

import numpy as np


def overall_ratio(gear_ratio, axle_ratio):
    """Overall ratio of a gearbox level and the axle, Eq. (2): i_low = i_I i_axle.

    Parameters
    ----------
    gear_ratio : array_like
        Two-stage gearbox ratio of one level, i_I or i_II. [-]
    axle_ratio : array_like
        Axle gear ratio i_axle. [-]

    Returns
    -------
    numpy.ndarray or float
        Overall ratio i_low or i_high. [-]

    Examples
    --------
    The paper's low gear, i_I = 20 on its 4.25 axle (Table 7):

    >>> float(overall_ratio(20.0, 4.25))
    85.0
    """
    return np.multiply(gear_ratio, axle_ratio)


def speed_norm_max_ratio(vehicle_speed, max_shaft_speed, *, rolling_radius):
    """Largest overall ratio at which a shaft still reaches a vehicle speed, Eq. (3).

    ``v <= omega_max r / i``, hence ``i <= omega_max r / v``.

    Parameters
    ----------
    vehicle_speed : array_like
        Vehicle speed to reach, v_shift or v_max. [m/s]
    max_shaft_speed : array_like
        Maximum speed of the unit, n_2max. [rad/s]
    rolling_radius : float
        Dynamic rolling radius r. [m]

    Returns
    -------
    numpy.ndarray or float
        Upper bound of the overall ratio. [-]
    """
    return np.divide(np.multiply(max_shaft_speed, rolling_radius), vehicle_speed)


def torque_norm_min_ratio(wheel_torque, displacement, *, max_dp, efficiency):
    """Smallest overall ratio at which a motor still delivers a wheel torque, Eq. (4).

    ``M <= dp_max D eta i``, hence ``i >= M / (dp_max D eta)``.

    Parameters
    ----------
    wheel_torque : array_like
        Required wheel torque, M_III (low gear) or M_I (high gear). [N m]
    displacement : array_like
        Unit 2 full displacement D = V / (2 pi). [m^3/rad]
    max_dp : float
        Maximum system differential pressure. [Pa]
    efficiency : float
        Product of the efficiencies between unit and wheel, eta_t2 eta_g eta_axle. [-]

    Returns
    -------
    numpy.ndarray or float
        Lower bound of the overall ratio. [-]
    """
    return np.divide(wheel_torque, np.multiply(displacement, max_dp * efficiency))


def unit1_min_displacement(engine_power, engine_speed, *, max_dp, torque_efficiency):
    """Smallest HST Unit 1 displacement that takes the rated engine power, Eq. (5).

    ``V_1 = 60 P_E eta_t1 / (dp_max n_E)`` per revolution, ``D_1 = P_E eta_t1 / (dp_max omega_E)``
    per radian.

    Parameters
    ----------
    engine_power : array_like
        Rated engine power P_E. [W]
    engine_speed : array_like
        Rated engine speed omega_E. [rad/s]
    max_dp : array_like
        Maximum system differential pressure. [Pa]
    torque_efficiency : float
        Unit 1 torque efficiency eta_t1 (in the numerator, as printed). [-]

    Returns
    -------
    numpy.ndarray or float
        Minimum displacement. [m^3/rad]
    """
    return np.divide(
        np.multiply(engine_power, torque_efficiency), np.multiply(max_dp, engine_speed)
    )


def planetary_ratio(low_ratio, high_ratio, *, shift_speed, max_speed, engine_speed, rolling_radius):
    """Planetary ratio i_o that puts the full mechanical point at the gear's top speed, Eq. (7).

    With the Willis form Eq. (6), ``n_S + i_o n_R - (1 + i_o) n_C = 0``, and the ring (Unit 1)
    at rest, ``n_S = (1 + i_o) n_E``; i_o is chosen so that this sun speed is reached at v_shift
    in low gear and at v_max in high gear, whichever needs the larger i_o. (The paper writes the
    full mechanical point as n_S = 0; it is n_R = 0.)

    Parameters
    ----------
    low_ratio, high_ratio : array_like
        Overall ratios i_low and i_high of Eq. (2). [-]
    shift_speed, max_speed : float
        Gearbox shifting speed v_shift and maximum vehicle speed v_max. [m/s]
    engine_speed : float
        Engine (carrier) speed n_CE. [rad/s]
    rolling_radius : float
        Dynamic rolling radius r. [m]

    Returns
    -------
    numpy.ndarray or float
        Planetary ratio i_o. [-]
    """
    wheel_speed_factor = 1.0 / (engine_speed * rolling_radius)
    return np.maximum(
        max_speed * np.asarray(high_ratio) * wheel_speed_factor - 1.0,
        shift_speed * np.asarray(low_ratio) * wheel_speed_factor - 1.0,
    )


def mechanical_point_max_ratio(
    planetary_ratio, vehicle_speed, *, engine_speed, rolling_radius, axle_ratio=1.0
):
    """Largest ratio at which Eq. (7) is met with i_o at most ``planetary_ratio``.

    Eq. (7) solved for the ratio: the full mechanical point ``n_S = (1 + i_o) n_E`` lies at or
    above ``vehicle_speed`` when ``i <= (1 + i_o) n_E r / v``; divided by ``axle_ratio`` it bounds
    the gearbox level instead of the overall ratio of Eq. (2).

    Parameters
    ----------
    planetary_ratio : array_like
        Largest available i_o. [-]
    vehicle_speed : array_like
        Top speed of the gear, v_shift or v_max. [m/s]
    engine_speed : array_like
        Engine (carrier) speed n_CE. [rad/s]
    rolling_radius : float
        Dynamic rolling radius r. [m]
    axle_ratio : array_like, default 1
        i_axle, to bound i_I or i_II rather than i_low or i_high. [-]

    Returns
    -------
    numpy.ndarray or float
        Upper bound of the ratio. [-]
    """
    return (
        (1 + np.asarray(planetary_ratio))
        * engine_speed
        * rolling_radius
        / axle_ratio
        / vehicle_speed
    )


def split_ratio_2_max(
    max_shaft_speed, low_ratio, high_ratio, *, shift_speed, max_speed, rolling_radius
):
    """Largest PST Unit 2 gear ratio i2 = |n_2 / n_S| by the speed norm, Eq. (8).

    ``i2 <= min(omega_2max r / (v_shift i_low), omega_2max r / (v_max i_high))``.

    Parameters
    ----------
    max_shaft_speed : array_like
        Maximum speed of Unit 2, n_2max. [rad/s]
    low_ratio, high_ratio : array_like
        Overall ratios i_low and i_high of Eq. (2). [-]
    shift_speed, max_speed : float
        Shifting speed v_shift and maximum vehicle speed v_max. [m/s]
    rolling_radius : float
        Dynamic rolling radius r. [m]

    Returns
    -------
    numpy.ndarray or float
        Upper bound of i2. [-]
    """
    return np.minimum(
        speed_norm_max_ratio(shift_speed, max_shaft_speed, rolling_radius=rolling_radius)
        / low_ratio,
        speed_norm_max_ratio(max_speed, max_shaft_speed, rolling_radius=rolling_radius)
        / high_ratio,
    )


def split_ratio_2_min(
    displacement, low_ratio, high_ratio, *, low_gear_torque, high_gear_torque, max_dp, efficiency
):
    """Smallest PST Unit 2 gear ratio i2 by the torque norm, Eq. (9).

    ``i2 >= max(M_III / (D_2 i_low), M_I / (D_2 i_high)) / (dp_max eta)``: the low-gear torque
    with the low-gear ratio and the high-gear torque with the high-gear ratio. Eq. (9) as printed
    pairs M_I with i_low and M_III with i_high; Table 5 follows the pairing used here.

    Parameters
    ----------
    displacement : array_like
        Unit 2 full displacement D_2. [m^3/rad]
    low_ratio, high_ratio : array_like
        Overall ratios i_low and i_high of Eq. (2). [-]
    low_gear_torque, high_gear_torque : float
        Required wheel torques M_III and M_I. [N m]
    max_dp : float
        Maximum system differential pressure. [Pa]
    efficiency : float
        Product eta_t2 eta_g2 eta_g eta_axle. [-]

    Returns
    -------
    numpy.ndarray or float
        Lower bound of i2. [-]
    """
    low = torque_norm_min_ratio(low_gear_torque, displacement, max_dp=max_dp, efficiency=efficiency)
    high = torque_norm_min_ratio(
        high_gear_torque, displacement, max_dp=max_dp, efficiency=efficiency
    )
    return np.maximum(low / low_ratio, high / high_ratio)


def split_ratio_1_min(max_shaft_speed, planetary_ratio, *, engine_speed):
    """Smallest PST Unit 1 gear ratio i1 = |n_R / n_1| by the speed norm, Eq. (10).

    At standstill (n_S = 0) the ring turns at n_R = (1 + i_o) n_E / i_o, and Unit 1 must not
    exceed its maximum speed: ``i1 >= n_E (1 + i_o) / (n_1max i_o)``.

    Parameters
    ----------
    max_shaft_speed : array_like
        Maximum speed of Unit 1, n_1max. [rad/s]
    planetary_ratio : array_like
        Planetary ratio i_o of Eq. (6). [-]
    engine_speed : float
        Rated engine speed n_E. [rad/s]

    Returns
    -------
    numpy.ndarray or float
        Lower bound of i1. [-]
    """
    i_o = np.asarray(planetary_ratio)
    return engine_speed * (1.0 + i_o) / (np.asarray(max_shaft_speed) * i_o)


def split_ratio_1_min_reversed(
    max_shaft_speed,
    planetary_ratio,
    low_ratio,
    high_ratio,
    *,
    shift_speed,
    max_speed,
    engine_speed,
    rolling_radius,
):
    """Smallest i1 for Unit 1's speed where the ring runs backwards (our extension of Eq. 10).

    With i_o below Eq. (7)'s value the full mechanical point lies below a gear's top speed and
    the ring reverses beyond it (power recirculation): at the top speed of each gear,
    ``|n_R| = (n_S - (1 + i_o) n_E) / i_o`` with ``n_S = v i / r``, and
    ``i1 >= |n_R| / n_1max`` (0 where the ring does not reverse).

    Parameters
    ----------
    max_shaft_speed : array_like
        Unit 1 maximum speed n_1max. [rad/s]
    planetary_ratio : array_like
        i_o of Eq. (6). [-]
    low_ratio, high_ratio : array_like
        Overall ratios i_low and i_high of Eq. (2). [-]
    shift_speed, max_speed : float
        v_shift and v_max. [m/s]
    engine_speed : array_like
        Carrier speed n_E. [rad/s]
    rolling_radius : float
        r. [m]

    Returns
    -------
    numpy.ndarray
        Lower bound of i1. [-]
    """
    i_o = np.asarray(planetary_ratio, float)
    sun_top = (
        np.maximum(shift_speed * np.asarray(low_ratio), max_speed * np.asarray(high_ratio))
        / rolling_radius
    )
    backwards = np.maximum(sun_top - (1.0 + i_o) * np.asarray(engine_speed), 0.0) / i_o
    return backwards / np.asarray(max_shaft_speed)


def split_ratio_1_max(
    displacement, planetary_ratio, *, engine_speed, engine_power, max_dp, efficiency
):
    """Largest PST Unit 1 gear ratio i1 by the torque norm, Eq. (11).

    The ring carries i_o / (1 + i_o) of the engine torque P_E / omega_E, and Unit 1 sees it
    multiplied by i1: ``i1 <= dp_max D_1 (1 + i_o) omega_E / (eta P_E i_o)`` with
    ``eta = eta_g1 eta_o eta_t1`` in the denominator, as printed.

    Parameters
    ----------
    displacement : array_like
        Unit 1 full displacement D_1. [m^3/rad]
    planetary_ratio : array_like
        Planetary ratio i_o. [-]
    engine_speed : float
        Rated engine speed omega_E. [rad/s]
    engine_power : float
        Rated engine power P_E. [W]
    max_dp : float
        Maximum system differential pressure. [Pa]
    efficiency : float
        Product eta_g1 eta_o eta_t1. [-]

    Returns
    -------
    numpy.ndarray or float
        Upper bound of i1. [-]
    """
    i_o = np.asarray(planetary_ratio)
    return (
        max_dp
        * np.asarray(displacement)
        / efficiency
        * (1.0 + i_o)
        / i_o
        * engine_speed
        / engine_power
    )
