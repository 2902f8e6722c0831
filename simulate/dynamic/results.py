"""The dynamic model's results: a row per design (energies, losses, maxima, feasibility with
its reasons, the energy balance) and per-interval traces, from the accumulated arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pstopt.domain import DesignBatch, DynamicParams
from pstopt.simulate.dynamic.inputs import DynamicScenario, StepInputs
from pstopt.simulate.dynamic.layout import A, A_FIRST, LOSS_COLUMNS, O, REASONS
from pstopt.simulate.fuel import fuel_volume
from pstopt.units import BAR_TO_PA, KMH_TO_MPS, RPM_TO_RADPS

#: The trace's instantaneous efficiency (Eq. 25) is left out below this engine power, as in the
#: quasi-static trace; it may exceed 1 while stored energy is released (paper Section 5.4). [W]
TRACE_EFFICIENCY_MIN_POWER_W = 1.0e3


@dataclass(frozen=True)
class DynamicRun:
    """Results of :func:`.run.run_dynamic`: one row per design, and the traces asked for by name."""

    results: pd.DataFrame
    traces: dict


def _reason_text(params: DynamicParams) -> dict:
    return {
        "engine_stalled": (f"engine stalled (speed more than {100 * params.engine_droop:g} % "
                           f"below its low idle)"),
        "relief_valve_open": f"relief valve open for more than {params.relief_max_time_s:g} s",
        "cannot_follow_cycle": (f"cannot follow the cycle: speed error above "
                                f"{params.tracking_error_mps / KMH_TO_MPS:g} km/h for "
                                f"{params.tracking_time_s:g} s"),
        "unit1_overspeed": "Unit 1 over its max_speed_rpm",
        "unit2_overspeed": "Unit 2 over its max_speed_rpm",
        "engine_overloaded": (f"engine overloaded: full throttle and its speed more than "
                              f"{100 * params.engine_droop:g} % below the set speed for more than "
                              f"{params.overload_time_s:g} s"),
    }


def results_frame(batch: DesignBatch, scenario: DynamicScenario, params: DynamicParams,
                  acc: np.ndarray, peak: np.ndarray, stored: np.ndarray, dt: float,
                  rotating: np.ndarray) -> pd.DataFrame:
    """One row per design from the accumulators (:data:`.layout.A`), the peak interval
    efficiency and the change of stored (kinetic and pressure) energy [J]: the columns of
    :func:`.run.run_dynamic`. ``balance_residual`` is what the engine's net work leaves after
    road work, brakes, losses, valve losses less the charge supply, shift losses, the work
    hydraulics' energy and stored energy, as a fraction of the engine energy.
    ``rotating_energy_kj``: the change of the transmission's kinetic energy without the
    vehicle's (``rotating`` [J]; the engine shaft's own included), as the quasi-static column.
    ``engine_energy_kj`` counts what the engine delivers to the transmission and to the work
    hydraulics (``work_energy_kj``); ``efficiency`` is the transmission's, Eq. (26) with the
    engine energy less the work hydraulics'."""
    kj = 1e-3
    loss_cols = {name: acc[:, column] for name, column in LOSS_COLUMNS.items()}
    df = pd.DataFrame({
        "name": list(batch.names),
        "architecture": list(batch.architecture),
        "engine_energy_kj": acc[:, A.EPOS] * kj,
        "wheel_energy_kj": (acc[:, A.WPOS] + acc[:, A.WNEG]) * kj,
        "wheel_energy_pos_kj": acc[:, A.WPOS] * kj,
        "wheel_energy_neg_kj": acc[:, A.WNEG] * kj,
        "brake_energy_kj": acc[:, A.BRAKE] * kj,
        "engine_absorbed_kj": -acc[:, A.ENEG] * kj,
        "fuel_kg": acc[:, A.FUEL],
    })
    # litres, and the mean rate over the time the design ran
    df["fuel_l"], df["fuel_l_per_h"] = fuel_volume(acc[:, A.FUEL], scenario.engine, acc[:, A.TIME])
    # the transmission's: wheel energy over the engine energy less what the work hydraulics took
    df["efficiency"] = df["wheel_energy_kj"] / (df["engine_energy_kj"] - acc[:, A.WORK] * kj)
    for name, values in loss_cols.items():
        df[f"loss_{name}_kj"] = values * kj
    df["ring_reversed_s"] = acc[:, A.RINGREV]
    df["rotating_energy_kj"] = rotating * kj
    df["max_dp_bar"] = acc[:, A.MAXDP] / BAR_TO_PA
    df["max_speed1_rpm"] = acc[:, A.MAXW1] / RPM_TO_RADPS
    df["max_speed2_rpm"] = acc[:, A.MAXW2] / RPM_TO_RADPS
    df["peak_efficiency"] = peak
    df["max_engine_load"] = acc[:, A.MAXLOAD]
    text = _reason_text(params)
    reasons = []
    for row in acc[:, A_FIRST:A_FIRST + len(REASONS)]:  # building result text, not simulating
        reasons.append([f"{text[r]} (first at t = {t:.2f} s)" for r, t in zip(REASONS, row) if t >= 0])
    df["feasible"] = [not r for r in reasons]
    df["reasons"] = reasons
    df["work_energy_kj"] = acc[:, A.WORK] * kj
    time = np.maximum(acc[:, A.TIME], dt)
    df["tracking_rms_kmh"] = np.sqrt(acc[:, A.TRK2] / time) / KMH_TO_MPS
    df["tracking_max_kmh"] = acc[:, A.TRKMAX] / KMH_TO_MPS
    df["loss_relief_kj"] = acc[:, A.L_REL] * kj
    df["loss_charge_kj"] = acc[:, A.L_CHG] * kj
    df["charge_supply_kj"] = acc[:, A.CHSUP] * kj
    df["loss_shift_kj"] = acc[:, A.SHIFT] * kj
    df["road_energy_kj"] = acc[:, A.ROAD] * kj
    df["stored_energy_change_kj"] = stored * kj
    engine_net = acc[:, A.EPOS] + acc[:, A.ENEG]
    spent = (acc[:, A.ROAD] + acc[:, A.BRAKE] + sum(loss_cols.values()) + acc[:, A.L_REL]
             + acc[:, A.L_CHG] - acc[:, A.CHSUP] + acc[:, A.SHIFT] + acc[:, A.WORK] + stored)
    df["balance_residual"] = (engine_net - spent) / np.maximum(acc[:, A.EPOS], 1.0)
    # most of the residual: the explicit unit torque against the implicit flow (its sign opposite)
    df["numerical_mismatch_kj"] = acc[:, A.MISMATCH] * kj
    df["relief_open_s"] = acc[:, A.RELT]
    df["anti_stall_s"] = acc[:, A.ASTIME]
    df["lugging_s"] = acc[:, A.LUGTIME]
    df["anti_stall_min"] = acc[:, A.ASMIN]
    df["min_engine_speed_rpm"] = acc[:, A.MINWE] / RPM_TO_RADPS
    df["min_line_pressure_bar"] = acc[:, A.MINP] / BAR_TO_PA
    df["end_time_s"] = scenario.time_s[0] + acc[:, A.TIME]
    df["completed"] = acc[:, A.TIME] >= scenario.duration_s - 0.5 * dt
    df["dt_s"] = dt
    return df


def trace_frame(scenario: DynamicScenario, inp: StepInputs, tr: np.ndarray, ran_s: float) -> pd.DataFrame:
    """Per-interval table of one design from its output integrals ``tr`` (intervals x
    :data:`.layout.O`); rows after the ``ran_s`` the design ran are NaN."""
    length = inp.interval_len
    mean = tr / length[:, None]
    t = scenario.time_s
    pe, pw, pwork = mean[:, O.PE], mean[:, O.PW], mean[:, O.PWORK]   # pe: into the transmission
    driving = pe > TRACE_EFFICIENCY_MIN_POWER_W
    df = pd.DataFrame({
        "time_s": t[:-1] + 0.5 * length,
        "speed_cmd_kmh": 0.5 * (scenario.speed_mps[1:] + scenario.speed_mps[:-1]) / KMH_TO_MPS,
        "speed_kmh": mean[:, O.V] / KMH_TO_MPS,
        "gear": scenario.gear_index[1:] + 1,
        "beta1": mean[:, O.B1],
        "beta2": mean[:, O.B2],
        "dp_bar": mean[:, O.DP] / BAR_TO_PA,
        "engine_speed_rpm": mean[:, O.WE] / RPM_TO_RADPS,
        "engine_power_kw": (pe + pwork) / 1e3,
        "wheel_power_kw": pw / 1e3,
        "unit2_torque_nm": mean[:, O.T2],
        "efficiency": np.where(driving, pw / np.where(driving, pe, 1.0), np.nan),
        "engine_torque_nm": mean[:, O.TE],
        "fuel_rate_g_per_h": mean[:, O.FUEL] * 3.6e6,
        "throttle": mean[:, O.THR],
        "brake_power_kw": mean[:, O.PBRAKE] / 1e3,
        "p_a_bar": mean[:, O.PA] / BAR_TO_PA,
        "p_b_bar": mean[:, O.PB] / BAR_TO_PA,
        "unit1_torque_nm": mean[:, O.T1],
        "work_power_kw": pwork / 1e3,
        "engine_speed_set_rpm": mean[:, O.WSET] / RPM_TO_RADPS,
    })
    after = t[1:] > t[0] + ran_s + 1e-9
    df.loc[after, [c for c in df.columns if c not in ("time_s", "speed_cmd_kmh", "gear")]] = np.nan
    return df
