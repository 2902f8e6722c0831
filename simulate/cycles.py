"""Drive cycles: the road load each cycle demands (Eq. 24); breakpoint tables (``*.segments.toml``)
are sampled by :mod:`pstopt.catalog.segments`.

A cycle is a table sampled in time with columns ``time_s, speed_kmh, gear, rolling_resistance,
slope, pull_n, cargo_kg`` and, optionally, ``work_power_kw``. The quasi-static model works on
the intervals between samples: each interval has the mean speed and the constant acceleration
of its ends, so kinetic energy integrates exactly (a cycle that starts and ends at rest demands
no net inertial energy).

``gear`` may be left out (a measured log has none): the vehicle's shift rule
(:func:`shift_gears`, ``upshift_speeds_kmh``/``downshift_speeds_kmh`` of the vehicle file) then
gives it. ``work_power_kw`` is the power the engine delivers to the work hydraulics (lift,
tilt) at the same time, 0 without the column.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pstopt.domain import Vehicle
from pstopt.errors import InputError, Problem
from pstopt.units import KMH_TO_MPS, KW_TO_W

CYCLE_COLUMNS = ("time_s", "speed_kmh", "gear", "rolling_resistance", "slope", "pull_n", "cargo_kg")
#: Columns a cycle may leave out: the gear (the vehicle's shift rule) and the work power (0).
OPTIONAL_COLUMNS = ("gear", "work_power_kw")


@dataclass(frozen=True)
class RoadLoad:
    """Wheel demand of a cycle on the intervals between its samples, shape ``(T,)`` each.

    ``wheel_torque_nm`` is the torque the wheels must receive (negative: braking needed),
    ``wheel_speed_radps`` the wheel speed (magnitude; reverse driving mirrors forward),
    ``gear_index`` the 0-based gear, ``moving`` False where the vehicle stands still
    (brakes hold it, the transmission idles), ``work_power_w`` the power the engine delivers
    to the work hydraulics over the interval (its first sample's, as the other loads) [W],
    zeros when not given, ``wheel_accel_radps2`` the wheels' angular acceleration along the
    direction of travel (zero at standstill) [rad/s^2], zeros when not given: with it each
    design adds the torque that spins up its rotating parts (:mod:`.quasistatic`).
    """

    time_s: np.ndarray
    dt_s: np.ndarray
    speed_cmd_kmh: np.ndarray
    wheel_speed_radps: np.ndarray
    wheel_torque_nm: np.ndarray
    gear_index: np.ndarray
    moving: np.ndarray
    work_power_w: np.ndarray | None = None
    wheel_accel_radps2: np.ndarray | None = None

    def __post_init__(self):
        for name in ("work_power_w", "wheel_accel_radps2"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(len(self.dt_s)))

    @property
    def steps(self) -> int:
        return len(self.dt_s)

    def point_keys(self) -> np.ndarray:
        """Per interval, what its operating point depends on: wheel torque, wheel speed, gear,
        moving, work power and wheel acceleration, shape ``(T, 6)`` (equal rows: the same
        point, solved once by the compiled paths)."""
        return np.column_stack(
            [
                self.wheel_torque_nm,
                self.wheel_speed_radps,
                self.gear_index.astype(float),
                self.moving.astype(float),
                self.work_power_w,
                self.wheel_accel_radps2,
            ]
        )


def shift_gears(speed_kmh, upshift_kmh, downshift_kmh) -> np.ndarray:
    """The 1-based gear at each sample from a shift rule with hysteresis.

    Shift ``k`` (gear k+1 -> k+2, 0-based k) is engaged from the first sample with
    ``|speed| >= upshift_kmh[k]`` and released from the first with ``|speed| <=
    downshift_kmh[k]``; in between the gear holds. The cycle starts in gear 1 (unless already
    at an upshift speed). Both lists increase strictly and ``downshift < upshift`` item by item
    (validated with the vehicle file), so the shifts nest: gear = 1 + shifts engaged.

    Vectorised: per shift, the state at each sample is that of the last sample that decided it
    (above the upshift or below the downshift speed), found with a running maximum of the
    deciding samples' indices.
    """
    speed = np.abs(np.asarray(speed_kmh, float))
    steps = np.arange(len(speed))
    gear = np.ones(len(speed), np.int64)
    for up, down in zip(upshift_kmh, downshift_kmh, strict=True):  # one per shift, not per step
        above = speed >= up
        decided = above | (speed <= down)
        last = np.maximum.accumulate(np.where(decided, steps, -1))
        gear += (last >= 0) & above[np.maximum(last, 0)]
    return gear


def sample_gears(cycle: pd.DataFrame, vehicle: Vehicle) -> np.ndarray:
    """The 1-based gear at each sample: the cycle's ``gear`` column, or without one the
    vehicle's shift rule (:func:`shift_gears` with ``Vehicle.shift_rule_kmh``)."""
    if "gear" in cycle:
        return cycle["gear"].to_numpy().astype(np.int64)
    return shift_gears(cycle["speed_kmh"].to_numpy(float), *vehicle.shift_rule_kmh)


def sample_work_power_w(cycle: pd.DataFrame, where: str = "cycle") -> np.ndarray:
    """The work-hydraulics power at each sample (``work_power_kw``; zeros without the column).
    [W]

    Raises :class:`InputError` naming the first bad value where it is not finite or negative
    (files are checked on reading already; this guards tables built in code)."""
    if "work_power_kw" not in cycle:
        return np.zeros(len(cycle))
    kw = pd.to_numeric(cycle["work_power_kw"], errors="coerce").to_numpy(float)
    bad = ~np.isfinite(kw) | (kw < 0.0)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise InputError(
            Problem(
                where,
                None,
                "work_power_kw",
                f"must be a finite number >= 0 (row {row})",
                cycle["work_power_kw"].iloc[row],
            )
        )
    return kw * KW_TO_W


def road_load(cycle: pd.DataFrame, vehicle: Vehicle) -> RoadLoad:
    """Wheel torque and speed demanded by a cycle, Eq. (24) without its dynamics.

    (m_total + J_W/r^2) dv/dt = T_W/r - R m_total g cos(theta) - m_total g sin(theta) - F_pull,
    solved for T_W with the interval's acceleration, mean speed and its first sample's
    conditions (gear: its end sample's, from the cycle or the vehicle's shift rule; work power:
    its first sample's). J_W is the wheels' and axle's inertia (the vehicle file's
    ``[inertias] wheels_kgm2``, as the dynamic model's; the paper's Eq. 24 has none: 0).
    Rolling resistance and pull act against the motion; at standstill the brakes hold the
    vehicle and the transmission carries no torque.

    Returns
    -------
    RoadLoad
        per-interval wheel torque [N m], wheel speed [rad/s] and work power [W].
    """
    t = cycle["time_s"].to_numpy(float)
    v_signed = cycle["speed_kmh"].to_numpy(float) * KMH_TO_MPS
    dt = np.diff(t)
    v_mid_signed = 0.5 * (v_signed[1:] + v_signed[:-1])
    accel_signed = np.diff(v_signed) / dt
    direction = np.where(v_mid_signed != 0.0, np.sign(v_mid_signed), np.sign(accel_signed))
    speed = np.abs(v_mid_signed)
    accel = accel_signed * direction  # along the direction of travel [m/s2]
    left = {c: cycle[c].to_numpy()[:-1] for c in CYCLE_COLUMNS[3:]}
    # An interval runs in the gear of its end sample: a shift at v_shift then happens when the
    # speed reaches it, not one sample later.
    gear = sample_gears(cycle, vehicle)[1:]
    mass = vehicle.mass_kg + left["cargo_kg"].astype(float)
    theta = np.arctan(left["slope"].astype(float))
    g = vehicle.gravity_mps2
    moving = (speed > 0.0) | (accel > 0.0)
    # Slope is given for forward travel; reversing climbs down what forward climbs up.
    grade_force = mass * g * np.sin(theta) * direction
    resistance = mass * g * left["rolling_resistance"] * np.cos(theta) + left["pull_n"]
    r = vehicle.rolling_radius_m
    force = (mass + vehicle.inertias.wheels_kgm2 / (r * r)) * accel + resistance + grade_force
    return RoadLoad(
        time_s=t[:-1] + 0.5 * dt,
        dt_s=dt,
        speed_cmd_kmh=0.5
        * (cycle["speed_kmh"].to_numpy(float)[1:] + cycle["speed_kmh"].to_numpy(float)[:-1]),
        wheel_speed_radps=speed / r,
        wheel_torque_nm=np.where(moving, force * r, 0.0),
        gear_index=gear - 1,
        moving=moving,
        work_power_w=sample_work_power_w(cycle)[:-1],
        wheel_accel_radps2=np.where(moving, accel, 0.0) / r,
    )


def wheel_energy_kj(load: RoadLoad) -> float:
    """Net energy the cycle demands at the wheels (E_CW of Eq. 26). [kJ]"""
    return float(np.sum(load.wheel_torque_nm * load.wheel_speed_radps * load.dt_s) / 1e3)


def work_energy_kj(load: RoadLoad) -> float:
    """Energy the engine delivers to the work hydraulics over the cycle. [kJ]"""
    return float(np.sum(load.work_power_w * load.dt_s) / 1e3)
