"""The engine model, written once: full-load curve, friction, the Willans line, the fuel map and
the choice between them (Eqs. 13-14; the fuel model of :mod:`pstopt.simulate.fuel`).

* **Full-load curve** (Eq. 13 at full throttle): T_E,100%(w), linear between the engine file's
  curve points (speeds converted to [rad/s]), held at its end values outside them. [N m]
* **Friction**, Eq. (14): T_f = k_f n_E, with k_f in [N m s/rad] (the file's
  ``friction_torque_per_rpm`` / (pi/30)). [N m]
* **Willans line** (an engine without a fuel map): fuel power is brake plus friction power over
  an indicated efficiency, m_f = max((T + T_f) w, 0) / (eta_W H_u), with eta_W the file's
  ``willans_efficiency`` and H_u its lower heating value. [kg/s]
* **Fuel map** (the file's ``fuel_map``, as a :class:`~pstopt.simulate.fuel.FuelTable`): the
  fuel rate bilinear in the map's cell, its per-row Willans line below the lowest torque,
  floored at zero (fuel cut-off), the speed clamped to the map with the rate scaled by the
  speed ratio outside it (the interpolation rules in :mod:`pstopt.simulate.fuel`). [kg/s]
* **The choice**: the map where the engine has one, else the Willans line.

:func:`make_engine` builds every relation from ``where``, ``search`` and ``interp`` only, so the
same source runs as vectorised numpy (the references, :data:`NUMPY`) and, compiled by numba,
in the kernels (the scoring and control kernels, dp, the dynamic model). The module's numpy
functions of an :class:`~pstopt.domain.Engine` (:func:`full_load_torque`,
:func:`friction_torque`, :func:`willans_rate`, :func:`fuel_rate`, :func:`engine_fuel_rate`)
are that numpy build applied to an engine file's constants.

References: J. B. Heywood, Internal Combustion Engine Fundamentals (1988), Sec. 15.6 (Willans
line).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from pstopt.domain import Engine
from pstopt.simulate.fuel import FuelTable, engine_fuel_table, search_right, table_arrays
from pstopt.units import RPM_TO_RADPS

#: The relations :func:`make_engine` returns, by name.
EngineModel = namedtuple(
    "EngineModel",
    (
        "full_load_torque",
        "friction_torque",
        "willans_fuel_rate",
        "speed_cell",
        "rate_in_cell",
        "mapped_fuel_rate",
        "fuel_rate_at",
    ),
)


def _identity(f):
    return f


def make_engine(where, search=search_right, interp=np.interp, jit=_identity) -> EngineModel:
    """The engine's relations from ``where(cond, a, b)``, ``search`` (``searchsorted(grid, x,
    side="right")``, :func:`pstopt.simulate.fuel.search_right`) and ``interp`` (as
    ``np.interp``), each wrapped by ``jit`` (numba's ``njit`` for the kernels):

    * ``full_load_torque(curve_speeds, curve_torques, speed)``: T_E,100%, Eq. (13) [N m];
    * ``friction_torque(k_f, speed)``: T_f = k_f w, Eq. (14), k_f [N m s/rad] [N m];
    * ``willans_fuel_rate(per_joule, friction, speed, torque)``: max((T + T_f) w, 0) /
      (eta_W H_u), ``per_joule`` = 1/(eta_W H_u) [kg/J] [kg/s];
    * ``speed_cell(speeds, speed)``: the map row i below the speed (clamped to the map's
      speeds), the fraction u of the way to the next, and the ratio s of the speed to the
      clamped one (outside the map the BSFC is held at the edge row's, so the rate scales
      with s);
    * ``rate_in_cell(torques, rate, a, c, i, u, s, torque)``: the map's fuel rate between rows
      i and i + 1: bilinear on the map, the row's Willans line a + c T below its lowest
      torque, floored at zero [kg/s];
    * ``mapped_fuel_rate(speeds, torques, rate, a, c, speed, torque)``: the two in one (the
      arrays of :func:`pstopt.simulate.fuel.table_arrays`) [kg/s];
    * ``fuel_rate_at(has_map, torques, rate, a, c, cell, per_joule, friction, speed, torque)``:
      the choice, the map (its arrays but the speeds, ``cell`` = ``speed_cell(speeds, speed)``,
      found once where the speed is held) where ``has_map``, else the Willans line [kg/s].
    """

    @jit
    def full_load_torque(curve_speeds, curve_torques, speed):
        return interp(speed, curve_speeds, curve_torques)

    @jit
    def friction_torque(k_f, speed):
        return k_f * speed

    @jit
    def willans_fuel_rate(per_joule, friction, speed, torque):
        power = (torque + friction) * speed
        return where(power > 0.0, power, 0.0) * per_joule

    @jit
    def speed_cell(speeds, speed):
        last = speeds.shape[0] - 2
        w = where(
            speed < speeds[0], speeds[0], where(speed > speeds[last + 1], speeds[last + 1], speed)
        )
        i = search(speeds, w) - 1
        i = where(i > last, last, i)
        return i, (w - speeds[i]) / (speeds[i + 1] - speeds[i]), speed / w

    @jit
    def rate_in_cell(torques, rate, a, c, i, u, s, torque):
        last = torques.shape[0] - 2
        k = search(torques, torque) - 1
        k = where(k < 0, 0, where(k > last, last, k))
        v = (torque - torques[k]) / (torques[k + 1] - torques[k])
        # (1 - u) x + u y with u = 0 or 1 gives x or y exactly: the grid points are the file's.
        mapped = (1.0 - u) * ((1.0 - v) * rate[i, k] + v * rate[i, k + 1]) + u * (
            (1.0 - v) * rate[i + 1, k] + v * rate[i + 1, k + 1]
        )
        line = ((1.0 - u) * a[i] + u * a[i + 1]) + ((1.0 - u) * c[i] + u * c[i + 1]) * torque
        return s * where(torque >= torques[0], mapped, where(line > 0.0, line, 0.0))

    @jit
    def mapped_fuel_rate(speeds, torques, rate, a, c, speed, torque):
        i, u, s = speed_cell(speeds, speed)
        return rate_in_cell(torques, rate, a, c, i, u, s, torque)

    @jit
    def fuel_rate_at(has_map, torques, rate, a, c, cell, per_joule, friction, speed, torque):
        if has_map:
            return rate_in_cell(torques, rate, a, c, cell[0], cell[1], cell[2], torque)
        return willans_fuel_rate(per_joule, friction, speed, torque)

    return EngineModel(
        full_load_torque,
        friction_torque,
        willans_fuel_rate,
        speed_cell,
        rate_in_cell,
        mapped_fuel_rate,
        fuel_rate_at,
    )


#: The numpy build (vectorised over any broadcastable shapes).
NUMPY = make_engine(np.where)


def make_numba_engine(jit) -> EngineModel:
    """The compiled build: ``jit`` (a ``numba.njit`` with the kernel's options), a scalar
    ``where``, :func:`pstopt.simulate.fuel.search_right_scalar` and numba's ``np.interp``."""
    import numba

    from pstopt.simulate.fuel import search_right_scalar

    @numba.njit(inline="always")
    def where_scalar(cond, a, b):
        return a if cond else b

    return make_engine(where_scalar, jit(search_right_scalar), np.interp, jit)


# --- the constants of an engine file -----------------------------------------------------------


def willans_per_joule(engine: Engine) -> float:
    """Fuel per unit of fuel work on the Willans line, 1/(eta_W H_u). [kg/J]"""
    return 1.0 / (engine.willans_efficiency * engine.fuel_lhv_mj_per_kg * 1e6)


def friction_per_radps(engine: Engine) -> float:
    """k_f of Eq. (14) per engine speed in [rad/s] (the file's is per rpm). [N m s/rad]"""
    return engine.friction_torque_per_rpm / RPM_TO_RADPS


def curve_radps(engine: Engine) -> tuple[np.ndarray, np.ndarray]:
    """The engine file's full-load curve: speeds [rad/s] and torques [N m]."""
    return (
        np.asarray(engine.curve_speed_rpm, float) * RPM_TO_RADPS,
        np.asarray(engine.curve_torque_nm, float),
    )


def engine_arguments(engine: Engine, table: FuelTable | None) -> tuple:
    """What the kernels take of the engine, as one flat tuple (numba's parallel loops take no
    nested tuples): whether it has a map, 1/(eta_W H_u) [kg/J], k_f [N m s/rad] and the map's
    five arrays (:func:`~pstopt.simulate.fuel.table_arrays`)."""
    return (
        table is not None,
        float(willans_per_joule(engine)),
        float(friction_per_radps(engine)),
        *table_arrays(table),
    )


# --- numpy, of an engine file --------------------------------------------------------------------


def full_load_torque(engine: Engine, speed_radps) -> np.ndarray:
    """Full-load torque T_E,100% at the given speeds [rad/s] (Eq. 13 at full throttle). [N m]"""
    return NUMPY.full_load_torque(*curve_radps(engine), np.asarray(speed_radps, float))


def friction_torque(engine: Engine, speed_radps) -> np.ndarray:
    """Engine friction torque T_f = k_f n_E, Eq. (14). [N m]"""
    return NUMPY.friction_torque(friction_per_radps(engine), np.asarray(speed_radps, float))


def willans_rate(engine: Engine, speed_radps, torque_nm) -> np.ndarray:
    """Fuel rate on the Willans line at (speed [rad/s], brake torque [N m]). [kg/s]"""
    w = np.asarray(speed_radps, float)
    return NUMPY.willans_fuel_rate(
        willans_per_joule(engine),
        NUMPY.friction_torque(friction_per_radps(engine), w),
        w,
        np.asarray(torque_nm, float),
    )


def fuel_rate(table: FuelTable, speed_radps, torque_nm) -> np.ndarray:
    """Fuel rate of a mapped engine at (speed [rad/s], brake torque [N m]), any broadcastable
    shapes. [kg/s]"""
    w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
    return NUMPY.mapped_fuel_rate(*table_arrays(table), w, t)


def engine_fuel_rate(
    engine: Engine, speed_radps, torque_nm, table: FuelTable | None = None
) -> np.ndarray:
    """Fuel rate of an engine at (speed [rad/s], brake torque [N m]): its map where it has one,
    else its Willans line (``table``: its map's arrays if already built). [kg/s]"""
    table = engine_fuel_table(engine) if table is None else table
    w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
    has_map, per_joule, k_f, *arrays = engine_arguments(engine, table)
    cell = NUMPY.speed_cell(arrays[0], w)
    return NUMPY.fuel_rate_at(
        has_map, *arrays[1:], cell, per_joule, NUMPY.friction_torque(k_f, w), w, t
    )
