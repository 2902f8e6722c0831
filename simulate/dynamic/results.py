"""The dynamic model's results: a row per design (energies, losses, maxima, feasibility with
its reasons, the energy balance) and per-interval traces, from the accumulated arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pstopt.domain import DesignBatch, DynamicParams
from pstopt.simulate.dynamic.inputs import DynamicScenario, StepInputs
from pstopt.simulate.dynamic.layout import A, A_FIRST, LOSS_COLUMNS, O, REASONS
from pstopt.simulate.results import (
    PEAK_EFFICIENCY_MIN_POWER_W,
    CycleTotals,
    instant_efficiency,
    reasons_text,
)
from pstopt.simulate.results import results_frame as build_results
from pstopt.units import BAR_TO_PA, KMH_TO_MPS, RPM_TO_RADPS

#: The trace's instantaneous efficiency (Eq. 25: the wheels' power over what the engine gives the
#: drive, less the power into the rotating parts) is left out where that is below this, as in
#: the quasi-static trace. It may still exceed 1 while the lines' pressure energy is released
#: (paper Section 5.4). [W]
TRACE_EFFICIENCY_MIN_POWER_W = PEAK_EFFICIENCY_MIN_POWER_W


@dataclass(frozen=True)
class DynamicRun:
    """Results of :func:`.run.run_dynamic`: one row per design, and the traces asked for by name."""

    results: pd.DataFrame
    traces: dict


def _reason_text(params: DynamicParams) -> dict:
    return {
        "engine_stalled": (
            f"engine stalled (speed more than {100 * params.engine_droop:g} % below its low idle)"
        ),
        "relief_valve_open": f"relief valve open for more than {params.relief_max_time_s:g} s",
        "cannot_follow_cycle": (
            f"cannot follow the cycle: speed error above "
            f"{params.tracking_error_mps / KMH_TO_MPS:g} km/h for "
            f"{params.tracking_time_s:g} s"
        ),
        "unit1_overspeed": "Unit 1 over its max_speed_rpm",
        "unit2_overspeed": "Unit 2 over its max_speed_rpm",
        "engine_overloaded": (
            f"engine overloaded: full throttle and its speed more than "
            f"{100 * params.engine_droop:g} % below the set speed for more than "
            f"{params.overload_time_s:g} s"
        ),
    }


def results_frame(
    batch: DesignBatch,
    scenario: DynamicScenario,
    params: DynamicParams,
    acc: np.ndarray,
    peak: np.ndarray,
    stored: np.ndarray,
    dt: float,
    rotating: np.ndarray,
) -> pd.DataFrame:
    """One row per design (:func:`pstopt.simulate.results.results_frame`) from the accumulators
    (:data:`.layout.A`), the peak interval efficiency and the change of stored (kinetic and
    pressure) energy [J], then the dynamic model's own columns (:func:`_dynamic_columns`).
    ``engine_energy_kj`` counts what the engine delivers to the transmission and to the work
    hydraulics (``work_energy_kj``, integrated over the time steps run); ``rotating_energy_kj``:
    the change of the transmission's kinetic energy without the vehicle's (``rotating`` [J]; the
    engine shaft's own included), as the quasi-static column; ``fuel_l_per_h`` is per the
    cycle's duration, as in every model."""
    totals = CycleTotals(
        engine_pos_j=acc[:, A.EPOS],
        engine_neg_j=acc[:, A.ENEG],
        wheel_pos_j=acc[:, A.WPOS],
        wheel_neg_j=acc[:, A.WNEG],
        brake_j=acc[:, A.BRAKE],
        fuel_kg=acc[:, A.FUEL],
        work_j=acc[:, A.WORK],
        losses_j={name: acc[:, c] for name, c in LOSS_COLUMNS.items()},
        ring_reversed_s=acc[:, A.RINGREV],
        rotating_j=rotating,
        max_dp_pa=acc[:, A.MAXDP],
        max_speed1_radps=acc[:, A.MAXW1],
        max_speed2_radps=acc[:, A.MAXW2],
        peak_efficiency=peak,
        max_engine_load=acc[:, A.MAXLOAD],
    )
    first_s = acc[:, A_FIRST : A_FIRST + len(REASONS)]
    reasons = reasons_text(first_s, None, _reason_text(params), REASONS, decimals=2)
    return build_results(
        batch.names,
        batch.architecture,
        totals,
        reasons,
        scenario.engine,
        scenario.duration_s,
        extra=_dynamic_columns(scenario, acc, stored, dt),
    )


def _dynamic_columns(
    scenario: DynamicScenario, acc: np.ndarray, stored: np.ndarray, dt: float
) -> dict:
    """The dynamic model's own columns (:data:`pstopt.simulate.results.DYNAMIC_COLUMNS`): speed
    tracking, valve and shift losses, the energy balance, limiter times and minima, the run's end.
    ``balance_residual`` is what the engine's net work leaves after road work, brakes, losses,
    valve losses less the charge supply, shift losses, the work hydraulics' energy and stored
    energy, as a fraction of the engine energy."""
    kj = 1e-3
    time = np.maximum(acc[:, A.TIME], dt)
    engine_net = acc[:, A.EPOS] + acc[:, A.ENEG]
    losses = sum(acc[:, c] for c in LOSS_COLUMNS.values())
    spent = (
        acc[:, A.ROAD]
        + acc[:, A.BRAKE]
        + losses
        + acc[:, A.L_REL]
        + acc[:, A.L_CHG]
        - acc[:, A.CHSUP]
        + acc[:, A.SHIFT]
        + acc[:, A.WORK]
        + stored
    )
    return {
        "tracking_rms_kmh": np.sqrt(acc[:, A.TRK2] / time) / KMH_TO_MPS,
        "tracking_max_kmh": acc[:, A.TRKMAX] / KMH_TO_MPS,
        "loss_relief_kj": acc[:, A.L_REL] * kj,
        "loss_charge_kj": acc[:, A.L_CHG] * kj,
        "charge_supply_kj": acc[:, A.CHSUP] * kj,
        "loss_shift_kj": acc[:, A.SHIFT] * kj,
        "road_energy_kj": acc[:, A.ROAD] * kj,
        "stored_energy_change_kj": stored * kj,
        "balance_residual": (engine_net - spent) / np.maximum(acc[:, A.EPOS], 1.0),
        # most of the residual: the explicit unit torque against the implicit flow (sign opposite)
        "numerical_mismatch_kj": acc[:, A.MISMATCH] * kj,
        "relief_open_s": acc[:, A.RELT],
        "anti_stall_s": acc[:, A.ASTIME],
        "lugging_s": acc[:, A.LUGTIME],
        "anti_stall_min": acc[:, A.ASMIN],
        "min_engine_speed_rpm": acc[:, A.MINWE] / RPM_TO_RADPS,
        "min_line_pressure_bar": acc[:, A.MINP] / BAR_TO_PA,
        "end_time_s": scenario.time_s[0] + acc[:, A.TIME],
        "completed": acc[:, A.TIME] >= scenario.duration_s - 0.5 * dt,
        "dt_s": dt,
    }


def trace_frame(
    scenario: DynamicScenario, inp: StepInputs, tr: np.ndarray, ran_s: float
) -> pd.DataFrame:
    """Per-interval table of one design from its output integrals ``tr`` (intervals x
    :data:`.layout.O`); rows after the ``ran_s`` the design ran are NaN."""
    length = inp.interval_len
    mean = tr / length[:, None]
    t = scenario.time_s
    pe, pw, pwork = mean[:, O.PE], mean[:, O.PW], mean[:, O.PWORK]  # pe: into the transmission
    df = pd.DataFrame(
        {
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
            "efficiency": instant_efficiency(pw, pe, mean[:, O.SPIN]),
            "engine_torque_nm": mean[:, O.TE],
            "fuel_rate_g_per_h": mean[:, O.FUEL] * 3.6e6,
            "unit1_speed_rpm": mean[:, O.W1] / RPM_TO_RADPS,
            "unit2_speed_rpm": mean[:, O.W2] / RPM_TO_RADPS,
            "throttle": mean[:, O.THR],
            "brake_power_kw": mean[:, O.PBRAKE] / 1e3,
            "p_a_bar": mean[:, O.PA] / BAR_TO_PA,
            "p_b_bar": mean[:, O.PB] / BAR_TO_PA,
            "unit1_torque_nm": mean[:, O.T1],
            "work_power_kw": pwork / 1e3,
            "engine_speed_set_rpm": mean[:, O.WSET] / RPM_TO_RADPS,
        }
    )
    after = t[1:] > t[0] + ran_s + 1e-9
    df.loc[after, [c for c in df.columns if c not in ("time_s", "speed_cmd_kmh", "gear")]] = np.nan
    return df
