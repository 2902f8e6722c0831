"""Scoring a study's designs: decoded designs simulated on the study's cycles, with its
objectives and constraints.

:func:`evaluate` simulates the norm-feasible rows of a decoded design table
(:func:`pstopt.sizing.decode.decode`) on every cycle of the space (the paper's control or the study's
``control``), weights the energies over the cycles and adds the constraint values
``c_norms``, ``c_simulation`` and ``feasible``; :func:`objective_values` reads the study's
objectives from it. Catalogue designs are scored the same way as rows of their designs table
(:func:`pstopt.sizing.design_table.designs_table`, with ``norm_violation`` 0: not decoded, so
not placed inside the norms) in :meth:`Space.with_units` of their units. Each cycle is one call
of the one entry point :func:`pstopt.simulate.designs.simulate_designs` on the space's scenario.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pstopt.simulate.results import cycle_efficiency
from pstopt.studies.space import Space
from pstopt.studies.study import OBJECTIVES


#: Simulation results kept per design (weighted over the cycles where they are energies).
ENERGY_COLUMNS = (
    "engine_energy_kj",
    "wheel_energy_kj",
    "fuel_kg",
    "fuel_l",
    "brake_energy_kj",
    "ring_reversed_s",
)
MAX_COLUMNS = ("max_dp_bar", "max_speed1_rpm", "max_speed2_rpm", "max_engine_load")


def _excess(space: Space, designs: pd.DataFrame, res: pd.DataFrame) -> np.ndarray:
    """Relative excess over each simulation limit, floored at 1e-3 where the limit is broken."""
    from pstopt.simulate.quasistatic import REASON_TEXT, REASONS

    rpm = space.unit_data["max_speed_rpm"]
    limits = {
        "dp_above_max": res["max_dp_bar"] / space.vehicle.max_dp_bar - 1,
        "unit1_overspeed": res["max_speed1_rpm"].to_numpy()
        / designs["unit1"].map(rpm).to_numpy(float)
        - 1,
        "unit2_overspeed": res["max_speed2_rpm"].to_numpy()
        / designs["unit2"].map(rpm).to_numpy(float)
        - 1,
        "engine_torque_above_curve": res["max_engine_load"] - 1,
    }
    total = np.zeros(len(res))
    for key in REASONS:
        text = REASON_TEXT[key]
        flagged = np.array([any(r.startswith(text) for r in rs) for rs in res["reasons"]], bool)
        excess = np.asarray(limits.get(key, np.ones(len(res))), float)
        total += np.where(flagged, np.maximum(np.nan_to_num(excess, nan=1.0), 1e-3), 0.0)
    return total


def evaluate(space: Space, designs: pd.DataFrame, *, backend: str = "auto") -> pd.DataFrame:
    """Simulate the norm-feasible designs on every cycle and add objectives and constraints.

    Returns ``designs`` with, added: the weighted sums over cycles of ``engine_energy_kj``,
    ``wheel_energy_kj``, ``fuel_kg``, ``fuel_l`` (from the engine's fuel map where it has one),
    ``brake_energy_kj``, ``ring_reversed_s`` (time beyond the full mechanical point [s]), the
    ``loss_<part>_kj``; ``efficiency`` (Eq. 26, the weighted wheel energy over the weighted
    engine energy less the work hydraulics', :func:`~pstopt.simulate.results.cycle_efficiency`); maxima over cycles of ``max_dp_bar``, ``max_speed1_rpm``,
    ``max_speed2_rpm``, ``max_engine_load``; ``cost``, ``displacement_cc``, ``mass_kg`` of the
    two units; with several cycles ``engine_energy_kj@<cycle>``; ``simulated``; the constraint
    values ``c_norms`` and ``c_simulation`` (<= 0 met); ``feasible`` and ``reason``.
    Norm-infeasible designs keep NaN results and are not simulated.
    """
    from pstopt.simulate.designs import simulate_designs

    out = designs.copy()
    units = space.unit_data
    for col, src in (
        ("cost", "cost"),
        ("displacement_cc", "displacement_cc"),
        ("mass_kg", "mass_kg"),
    ):
        out[col] = out["unit1"].map(units[src]).to_numpy(float) + out["unit2"].map(
            units[src]
        ).to_numpy(float)
    run = out["norm_violation"].to_numpy() <= 0
    out["simulated"] = run
    sub = out.loc[run]
    sums: dict[str, np.ndarray] = {}  # weighted sums over the cycles, by column
    maxima: dict[str, np.ndarray] = {}  # maxima over the cycles, by column
    c_sim = np.zeros(len(sub))
    reasons: list[list[str]] = [[] for _ in range(len(sub))]
    work_kj = np.zeros(len(sub))  # the work hydraulics' weighted energy, out of Eq. (26)
    if len(sub):
        # the paper's control: at the designs' constant speed; else hardware and engine-speed
        # control together
        control = None if space.spec.control == "paper" else space.spec.control
        for name, weight, scenario in space.scenarios:
            res, _ = simulate_designs(
                sub, space.catalog, scenario=scenario, units=space, control=control, backend=backend
            )
            loss_cols = [c for c in res.columns if c.startswith("loss_")]
            for col in (*ENERGY_COLUMNS, *loss_cols):
                sums[col] = sums.get(col, 0.0) + weight * res[col].to_numpy(float)
            work_kj = work_kj + weight * res["work_energy_kj"].to_numpy(float)
            for col in MAX_COLUMNS:
                maxima[col] = np.maximum(maxima.get(col, -np.inf), res[col].to_numpy(float))
            if len(space.scenarios) > 1:
                out.loc[run, f"engine_energy_kj@{name}"] = res["engine_energy_kj"].to_numpy()
            c_sim = np.maximum(c_sim, _excess(space, sub, res))
            prefix = f"{name}: " if len(space.scenarios) > 1 else ""
            for k, rs in enumerate(res["reasons"]):
                reasons[k] += [prefix + r for r in rs]
    for col, values in {**sums, **maxima}.items():
        out[col] = np.nan
        out.loc[run, col] = values
    for col in (*ENERGY_COLUMNS, *MAX_COLUMNS):
        if col not in out:
            out[col] = np.nan
    work = np.zeros(len(out))
    work[run] = work_kj
    out["efficiency"] = cycle_efficiency(out["wheel_energy_kj"], out["engine_energy_kj"], work)
    out["c_norms"] = out["norm_violation"]
    out["c_simulation"] = 0.0
    out.loc[run, "c_simulation"] = c_sim
    reason = np.array(out["norm_reason"], dtype=object)
    reason[run] = ["; ".join(r) for r in reasons]
    out["reason"] = reason
    use_sim = "simulation" in space.spec.constraints
    out["feasible"] = run & ~(use_sim & (out["c_simulation"].to_numpy() > 0))
    return out


def objective_values(space: Space, results: pd.DataFrame) -> np.ndarray:
    """The study's objective values per design, shape (n, objectives) (NaN: not simulated)."""
    return results[[OBJECTIVES[o][0] for o in space.spec.objectives]].to_numpy(float)
