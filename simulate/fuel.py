"""What the engine burns: its fuel map where its catalogue file names one, else the Willans line
(the tables here; the relations, written once for numpy and numba, in
:mod:`pstopt.simulate.engine`).

**Willans line** (the fallback, an engine without a map): fuel power is brake plus friction
power over an indicated efficiency,

    m_f = max(T w + T_f w, 0) / (eta_W H_u)                                          [kg/s]

with T the brake torque [N m], w the engine speed [rad/s], T_f = k_f n_E the friction torque
of Eq. (14), eta_W the engine file's ``willans_efficiency`` and H_u its lower heating value.

**Fuel map** (catalogue ``fuel_map``: a full grid of speeds n_i x brake torques T_k with BSFC
[g/kWh] or the fuel rate [g/h]). The map is held as the fuel rate m_f = BSFC x P (P = T w the
brake power), which stays smooth and finite where BSFC grows without bound towards zero power;
it is interpolated, not BSFC. At speed w and brake torque T:

* speed: linear between the two map rows about w; outside the map's speeds, its first or last
  row (clamped, not extrapolated);
* T >= T_0, the map's lowest torque: linear in T between the columns about T (with the speed
  interpolation: bilinear in the grid cell). Above the highest torque the last interval is
  continued (the engine is then above its full-load curve, which the results flag);
* 0 <= T < T_0 (low load, where the map has no points): per speed row a Willans line
  m_f = a_i + b_i P, P = T n_i, fitted by least squares to the row's :data:`WILLANS_FIT_POINTS`
  lowest torques (the part-load end of the row, where the fuel rate is nearest linear in
  power; the whole row is not: its slope grows towards full load), interpolated linearly in
  speed. At zero load it gives the idle fuel a(w), the line's intercept. The line meets the
  map at T_0 to within its least-squares residual there (0.6 % at most for the shipped map,
  :func:`boundary_step`);
* T < 0 (the transmission drives the engine, braking): the same line continued until the
  fuel reaches zero, at T = -a/(b n) (the transmission then supplies the engine's whole
  friction and pumping work, as the Willans line measures them), zero below: fuel cut-off of
  a motored diesel. Fuel is thus continuous in T at zero load, and a partly motored engine
  still burns what its friction needs beyond what the transmission supplies.

The map is turned into arrays once per engine (:func:`fuel_table`); the interpolation is
written once (:func:`pstopt.simulate.engine.make_engine`) for the vectorised numpy references
and, compiled by numba, the kernels.

References: J. B. Heywood, Internal Combustion Engine Fundamentals (1988), Sec. 15.6 (Willans
line), Fig. 15-21 (the shipped map's source); NREL ADVISOR (map scaling).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pstopt.domain import Engine, FuelMap
from pstopt.units import RPM_TO_RADPS

#: Points per speed row (its lowest torques) the Willans line below the map is fitted to. [-]
WILLANS_FIT_POINTS = 3
G_PER_H_TO_KG_PER_S = 1e-3 / 3600.0


def fuel_volume(fuel_kg, engine: Engine, seconds):
    """Fuel [kg] burnt over ``seconds`` [s] as litres [l] (the engine's fuel density) and as the
    mean rate over that time [l/h]."""
    litres = np.asarray(fuel_kg, float) / engine.fuel_density_kg_per_l
    return litres, litres / (np.asarray(seconds, float) / 3600.0)


@dataclass(frozen=True)
class FuelTable:
    """A fuel map as arrays (SI): speeds (S,) [rad/s], torques (K,) [N m], the fuel rate (S, K)
    [kg/s] and per speed row the Willans line m_f = a + c T below the map: intercepts a (S,)
    [kg/s] and slopes c = b n (S,) [kg/(s N m)]."""

    speed_radps: np.ndarray
    torque_nm: np.ndarray
    rate_kgps: np.ndarray
    willans_a_kgps: np.ndarray
    willans_c_kgps_per_nm: np.ndarray


def fuel_table(fuel_map: FuelMap) -> FuelTable:
    """The arrays of a map and its Willans lines, least squares per row over its
    :data:`WILLANS_FIT_POINTS` lowest torques (all of them when it has fewer)."""
    speed = np.asarray(fuel_map.speed_rpm, float) * RPM_TO_RADPS
    torque = np.asarray(fuel_map.torque_nm, float)
    rate = np.asarray(fuel_map.fuel_g_per_h, float) * G_PER_H_TO_KG_PER_S
    m = min(WILLANS_FIT_POINTS, len(torque))
    t, y = torque[None, :m], rate[:, :m]
    # Least squares of y = a + c T per row (c = b n: the line in power at the row's speed).
    c = ((t - t.mean(1, keepdims=True)) * (y - y.mean(1, keepdims=True))).sum(1) / (
        (t - t.mean(1, keepdims=True)) ** 2
    ).sum(1)
    a = y.mean(1) - c * t.mean(1)
    return FuelTable(speed, torque, rate, a, c)


def engine_fuel_table(engine: Engine) -> FuelTable | None:
    """The engine's :class:`FuelTable`, or None for an engine on the Willans line."""
    return None if engine.fuel_map is None else fuel_table(engine.fuel_map)


def search_right(grid, x):
    """How many entries of the increasing ``grid`` are <= ``x`` (numpy's
    ``searchsorted(grid, x, side="right")``). Any shape of ``x``."""
    return np.searchsorted(grid, x, side="right")


def search_right_scalar(grid, x):
    """:func:`search_right` for one value, as a scan (a map has a few rows and columns: faster
    compiled than a bisection)."""
    k = 0
    while k < grid.shape[0] and grid[k] <= x:
        k += 1
    return k


def table_arrays(table: FuelTable | None) -> tuple[np.ndarray, ...]:
    """The arrays of a :class:`FuelTable` in the argument order of
    :func:`pstopt.simulate.engine.make_engine`'s ``mapped_fuel_rate``
    (contiguous float64, for the kernels); for None (no map) placeholders of the same kinds,
    which the kernels do not use."""
    if table is None:
        grid = np.array([0.0, 1.0])  # increasing, so that a speed cell is finite
        return (grid, grid.copy(), np.zeros((2, 2)), np.zeros(2), np.zeros(2))
    return tuple(
        np.ascontiguousarray(v, dtype=np.float64)
        for v in (
            table.speed_radps,
            table.torque_nm,
            table.rate_kgps,
            table.willans_a_kgps,
            table.willans_c_kgps_per_nm,
        )
    )


def boundary_step(table: FuelTable) -> np.ndarray:
    """Relative step of the fuel rate at each row's lowest mapped torque, Willans line against
    map: (a + c T_0) / m_f(n_i, T_0) - 1. [-]"""
    t0 = table.torque_nm[0]
    return (table.willans_a_kgps + table.willans_c_kgps_per_nm * t0) / table.rate_kgps[:, 0] - 1.0
