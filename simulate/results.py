"""The results table of every model, built once: one row per design, its columns the public
contract (:data:`RESULT_COLUMNS`, name, unit and meaning) that the command line, the studies, the
report and scripts read.

The quasi-static model (:mod:`pstopt.simulate.quasistatic`), the torque-converter machine
(:mod:`pstopt.simulate.torque_converter`) and the dynamic model (:mod:`pstopt.simulate.dynamic`)
each reduce their points to :class:`CycleTotals` (SI units) and call :func:`results_frame`, which
holds the one definition of each quantity:

* ``engine_energy_kj`` E_CE: the positive part of the engine's brake energy, what it gives to the
  transmission and to the work hydraulics;
* ``work_energy_kj``: what the work hydraulics took, the integral of the cycle's
  ``work_power_kw`` over the run (:func:`pstopt.simulate.cycles.work_energy_kj`, the sum of
  P_work dt over the cycle's intervals, for the quasi-static models; the dynamic model
  integrates the same power over its time steps);
* ``efficiency``: the transmission's, Eq. (26) with the work hydraulics left out of the engine
  energy, E_CW / (E_CE - E_work), in every model;
* ``fuel_l_per_h``: the fuel burnt over the **cycle's duration** (its last time less its
  first), in every model; a dynamic run that stops early is infeasible, its rate is still per
  the whole cycle (its litres over the cycle's hours).

A model's own columns (the converter's losses, the dynamic model's speed tracking, valve and
shift losses and energy balance) go in through the same builder: extra losses in
:attr:`CycleTotals.losses_j`, extra columns in ``extra`` (:data:`CONVERTER_COLUMNS`,
:data:`DYNAMIC_COLUMNS`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pstopt.domain import Engine
from pstopt.simulate.fuel import fuel_volume
from pstopt.simulate.pointsolve import LOSS_NAMES
from pstopt.units import BAR_TO_PA, RPM_TO_RADPS

#: Instants with less engine power are left out of the quasi-static models' peak efficiency
#: (idling noise). [W]
PEAK_EFFICIENCY_MIN_POWER_W = 1.0e3

_LOSS_MEANING = {
    "unit1_torque": "Unit 1 torque loss (Wilson/Eq. 19)",
    "unit1_flow": "Unit 1 leakage loss",
    "unit2_torque": "Unit 2 torque loss",
    "unit2_flow": "Unit 2 leakage loss",
    "gearbox": "gearbox meshes",
    "axle": "axle",
    "split_gear_1": "split gear 1 meshes",
    "split_gear_2": "split gear 2 meshes",
    "planetary": "planetary meshes",
}

#: The results table's columns in every model, in frame order: (name, unit, meaning).
RESULT_COLUMNS = (
    ("name", "-", "design name"),
    ("architecture", "-", "architecture of the design (hst, pst, ..., tc-powershift)"),
    # energies over the run
    (
        "engine_energy_kj",
        "kJ",
        "E_CE: positive part of the engine's brake energy (drive and work hydraulics)",
    ),
    ("wheel_energy_kj", "kJ", "E_CW: net energy at the wheels (road load less service brakes)"),
    ("wheel_energy_pos_kj", "kJ", "positive part of the wheel energy"),
    ("wheel_energy_neg_kj", "kJ", "negative part of the wheel energy (the transmission braking)"),
    ("brake_energy_kj", "kJ", "energy the service brakes took"),
    ("engine_absorbed_kj", "kJ", "energy the engine absorbed (its drag while driven)"),
    # fuel
    ("fuel_kg", "kg", "fuel burnt (the engine's fuel map, else its Willans line)"),
    ("fuel_l", "l", "fuel burnt, by the engine's fuel density"),
    ("fuel_l_per_h", "l/h", "fuel_l over the cycle's duration"),
    ("efficiency", "-", "Eq. (26): wheel_energy_kj / (engine_energy_kj - work_energy_kj)"),
    # losses over the run, one column per part
    *((f"loss_{name}_kj", "kJ", _LOSS_MEANING[name]) for name in LOSS_NAMES),
    # maxima and times
    ("ring_reversed_s", "s", "time a PST spends beyond its full mechanical point"),
    ("rotating_energy_kj", "kJ", "net energy into the transmission's rotating parts"),
    ("max_dp_bar", "bar", "highest pressure difference of the hydrostatic circuit (NaN: none)"),
    ("max_speed1_rpm", "rpm", "highest Unit 1 speed (NaN: no units)"),
    ("max_speed2_rpm", "rpm", "highest Unit 2 speed (NaN: no units)"),
    (
        "peak_efficiency",
        "-",
        "highest instantaneous efficiency (quasi-static, Eq. 25: wheel "
        "power over the engine's less the work hydraulics and the rotating "
        "parts' take) or the same over each interval (dynamic)",
    ),
    ("max_engine_load", "-", "highest engine torque over its full-load torque"),
    # feasibility
    ("feasible", "bool", "no reason below"),
    ("reasons", "list of text", "why infeasible, each with the first time it happened"),
    ("work_energy_kj", "kJ", "energy the work hydraulics took (the cycle's work_power_kw)"),
)
#: The torque-converter machine's extra losses, after the others (its HST/PST losses are 0).
CONVERTER_COLUMNS = (
    ("loss_converter_kj", "kJ", "open torque converter"),
    ("loss_lockup_kj", "kJ", "lock-up clutch"),
)
#: The dynamic model's extra columns, after :data:`RESULT_COLUMNS`.
DYNAMIC_COLUMNS = (
    ("tracking_rms_kmh", "km/h", "RMS speed error against the cycle over the run"),
    ("tracking_max_kmh", "km/h", "largest speed error"),
    ("loss_relief_kj", "kJ", "relief valves"),
    ("loss_charge_kj", "kJ", "charge (make-up) valves"),
    ("charge_supply_kj", "kJ", "energy the charge supply gave"),
    ("loss_shift_kj", "kJ", "clutch impulse at gear shifts"),
    ("road_energy_kj", "kJ", "energy into the road load"),
    ("stored_energy_change_kj", "kJ", "change of kinetic and pressure energy over the run"),
    ("balance_residual", "-", "engine net work less all sinks, over the engine energy"),
    ("numerical_mismatch_kj", "kJ", "explicit unit torque against the implicit flow"),
    ("relief_open_s", "s", "time a relief valve was open"),
    ("anti_stall_s", "s", "time the anti-stall limiter cut the speed command"),
    ("lugging_s", "s", "time the engine lugged"),
    ("anti_stall_min", "-", "lowest anti-stall factor"),
    ("min_engine_speed_rpm", "rpm", "lowest engine speed"),
    ("min_line_pressure_bar", "bar", "lowest line pressure"),
    ("end_time_s", "s", "cycle time the run reached"),
    ("completed", "bool", "the run reached the end of the cycle"),
    ("dt_s", "s", "the time step"),
)


def result_columns(model: str) -> list[str]:
    """The results table's column names of ``model`` ("quasistatic", "torque_converter" or
    "dynamic"), in frame order."""
    names = [c[0] for c in RESULT_COLUMNS]
    if model == "torque_converter":
        last_loss = names.index(f"loss_{LOSS_NAMES[-1]}_kj")
        names[last_loss + 1 : last_loss + 1] = [c[0] for c in CONVERTER_COLUMNS]
    elif model == "dynamic":
        names += [c[0] for c in DYNAMIC_COLUMNS]
    elif model != "quasistatic":
        raise ValueError(f"unknown model {model!r}")
    return names


@dataclass(frozen=True)
class CycleTotals:
    """Per-design totals of one run, the builder's input; arrays of one value per design (or
    scalars, broadcast). Energies [J], times [s], fuel [kg], pressure [Pa], speeds [rad/s]."""

    engine_pos_j: np.ndarray  # positive part of the engine's brake energy
    engine_neg_j: np.ndarray  # negative part (<= 0)
    wheel_pos_j: np.ndarray  # positive part of the net wheel energy
    wheel_neg_j: np.ndarray  # negative part (<= 0)
    brake_j: np.ndarray  # service brakes
    fuel_kg: np.ndarray
    work_j: np.ndarray  # work hydraulics
    losses_j: dict  # part -> energy; every one of LOSS_NAMES, then the model's own
    ring_reversed_s: np.ndarray
    rotating_j: np.ndarray
    max_dp_pa: np.ndarray
    max_speed1_radps: np.ndarray
    max_speed2_radps: np.ndarray
    peak_efficiency: np.ndarray
    max_engine_load: np.ndarray


def fuel_columns(fuel_kg, engine: Engine, duration_s: float):
    """``fuel_l`` [l] (the engine's fuel density) and ``fuel_l_per_h`` [l/h], the litres over
    the cycle's duration ``duration_s`` [s] (every model's time base)."""
    return fuel_volume(fuel_kg, engine, duration_s)


def cycle_efficiency(wheel_energy_kj, engine_energy_kj, work_energy_kj):
    """The transmission's efficiency over a cycle, Eq. (26) with the work hydraulics left out
    of the engine's energy: E_CW / (E_CE - E_work). Any units, all three alike. [-]"""
    return wheel_energy_kj / (engine_energy_kj - work_energy_kj)


def instant_efficiency(wheel_power_w, engine_power_w, held_power_w=0.0, otherwise=np.nan):
    """The transmission's instantaneous efficiency, Eq. (25) with the work hydraulics and the
    rotating parts: the wheels' power over what the engine gives the drive,
    P_W / (P_E - P_work - P_spin), where that exceeds :data:`PEAK_EFFICIENCY_MIN_POWER_W`,
    else ``otherwise``. ``held_power_w`` = P_work + P_spin [W]: the work hydraulics and the
    power into the transmission's rotating parts (negative where they give their energy back,
    which then counts as given). So it never exceeds 1 where the losses are not negative. [-]"""
    given = engine_power_w - held_power_w
    driving = given > PEAK_EFFICIENCY_MIN_POWER_W
    return np.where(driving, wheel_power_w / np.where(driving, given, 1.0), otherwise)


def reasons_text(first, times_s, text: dict, reasons: tuple, decimals: int = 1) -> list[list[str]]:
    """Per design, the text of each reason it met, with the first time [s]: ``first`` (n, R)
    holds per reason the step (an index into ``times_s``) or, ``times_s`` None, the time itself;
    negative: never."""
    out = []
    for row in np.asarray(first):  # one short list per design: building result text, not simulating
        when = row if times_s is None else [times_s[k] for k in row]
        out.append(
            [
                f"{text[r]} (first at t = {t:.{decimals}f} s)"
                for r, k, t in zip(reasons, row, when)
                if k >= 0
            ]
        )
    return out


def results_frame(
    names,
    architecture,
    totals: CycleTotals,
    reasons: list,
    engine: Engine,
    duration_s: float,
    extra: dict | None = None,
) -> pd.DataFrame:
    """The results table, one row per design, columns :func:`result_columns` (energies [kJ],
    fuel [kg, l, l/h over ``duration_s``, the cycle's duration], Eq. (26) efficiency without the
    work hydraulics, losses, maxima, feasibility from ``reasons`` (list of text per design)),
    then the model's ``extra`` columns (name -> values) in their order."""
    kj = 1e-3
    t = totals
    n = len(names)
    full = lambda a: np.broadcast_to(np.asarray(a, float), (n,))  # noqa: E731
    missing = [name for name in LOSS_NAMES if name not in t.losses_j]
    if missing:
        raise ValueError(f"the totals lack the losses {missing}")
    df = pd.DataFrame(
        {
            "name": list(names),
            "architecture": architecture if isinstance(architecture, str) else list(architecture),
            "engine_energy_kj": full(t.engine_pos_j) * kj,
            "wheel_energy_kj": (full(t.wheel_pos_j) + full(t.wheel_neg_j)) * kj,
            "wheel_energy_pos_kj": full(t.wheel_pos_j) * kj,
            "wheel_energy_neg_kj": full(t.wheel_neg_j) * kj,
            "brake_energy_kj": full(t.brake_j) * kj,
            "engine_absorbed_kj": -full(t.engine_neg_j) * kj,
            "fuel_kg": full(t.fuel_kg),
        }
    )
    df["fuel_l"], df["fuel_l_per_h"] = fuel_columns(df["fuel_kg"].to_numpy(), engine, duration_s)
    work_kj = full(t.work_j) * kj
    df["efficiency"] = cycle_efficiency(df["wheel_energy_kj"], df["engine_energy_kj"], work_kj)
    for name, values in t.losses_j.items():
        df[f"loss_{name}_kj"] = full(values) * kj
    df["ring_reversed_s"] = full(t.ring_reversed_s)
    df["rotating_energy_kj"] = full(t.rotating_j) * kj
    df["max_dp_bar"] = full(t.max_dp_pa) / BAR_TO_PA
    df["max_speed1_rpm"] = full(t.max_speed1_radps) / RPM_TO_RADPS
    df["max_speed2_rpm"] = full(t.max_speed2_radps) / RPM_TO_RADPS
    df["peak_efficiency"] = full(t.peak_efficiency)
    df["max_engine_load"] = full(t.max_engine_load)
    df["feasible"] = [not r for r in reasons]
    df["reasons"] = list(reasons)
    df["work_energy_kj"] = work_kj
    for name, values in (extra or {}).items():
        df[name] = values
    return df


__all__ = [
    "RESULT_COLUMNS",
    "CONVERTER_COLUMNS",
    "DYNAMIC_COLUMNS",
    "PEAK_EFFICIENCY_MIN_POWER_W",
    "CycleTotals",
    "cycle_efficiency",
    "fuel_columns",
    "instant_efficiency",
    "reasons_text",
    "result_columns",
    "results_frame",
]
