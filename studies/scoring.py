"""Scoring a study's designs: decoded designs simulated on the study's cycles, with its
objectives and constraints.

:func:`evaluate` simulates the norm-feasible rows of a decoded design table
(:func:`pstopt.sizing.decode.decode`) on every cycle of the space (the paper's control or the study's
``control``), weights the energies over the cycles and adds the constraint values
``c_norms``, ``c_simulation`` and ``feasible``; :func:`objective_values` reads the study's
objectives from it. :func:`designs_frame` turns catalogue designs into rows of such a table,
:func:`design_batch` a table into the simulator's :class:`~pstopt.domain.DesignBatch`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pstopt.domain import DesignBatch
from pstopt.simulate.results import cycle_efficiency
from pstopt.sizing.decode import DESIGN_COLUMNS, RATIO_VARIABLES
from pstopt.sizing.teeth import ALL_TEETH
from pstopt.studies.space import Space
from pstopt.studies.study import OBJECTIVES
from pstopt.units import RPM_TO_RADPS


def designs_frame(designs, catalog=None) -> pd.DataFrame:
    """Catalogue designs (:class:`pstopt.domain.Design`) as rows of a decoded table, to score
    them with :func:`evaluate` as the study scores its trials.

    Not decoded, so not placed inside the norms: ``norm_violation`` is 0 and every design is
    simulated as given (its i_o need not be buildable: topology "" and no teeth). The index is
    the designs' names; ``family`` from ``catalog``'s architectures (default: the bundled
    catalogue). Score them in :meth:`Space.with_units` of their units.
    """
    if catalog is None:
        from pstopt.catalog import load_catalog

        catalog = load_catalog()
    family = {a: catalog.architecture(a).family for a in {d.architecture for d in designs}}
    nan = lambda v: np.nan if v is None else float(v)  # noqa: E731
    rows = [{"architecture": d.architecture, "family": family[d.architecture],
             "unit1": d.unit1, "unit2": d.unit2,
             "gear_ratio_1": d.gearbox_ratios[0], "gear_ratio_2": d.gearbox_ratios[-1],
             "axle_ratio": d.axle_ratio, "engine_speed_rpm": d.engine_speed_rpm, "topology": "",
             **{col: np.nan for col in ALL_TEETH},
             **{col: nan(getattr(d, col)) for col in RATIO_VARIABLES},
             "norm_violation": 0.0, "norm_reason": "", "binds": ""} for d in designs]
    return pd.DataFrame(rows, columns=[*DESIGN_COLUMNS, "norm_violation", "norm_reason", "binds"],
                        index=pd.Index([d.name for d in designs], name="name"))


def design_batch(space: Space, designs: pd.DataFrame) -> DesignBatch:
    """The :class:`DesignBatch` of decoded designs (SI arrays, through ``make_batch``)."""
    from pstopt.simulate.batch import make_batch

    index = {u: k for k, u in enumerate(space.unit_ids)}
    k1 = designs["unit1"].map(index).to_numpy(int)
    k2 = designs["unit2"].map(index).to_numpy(int)
    archs = {name: space.architecture(name) for name in designs["architecture"].unique()}
    used = {name: set(a.ratio_variables) for name, a in archs.items()}
    names = designs["architecture"].to_numpy()

    def ratio(col):   # NaN where a design's architecture does not use the variable
        mine = np.array([col in used[a] for a in names], bool) if len(names) else np.zeros(0, bool)
        values = designs[col].to_numpy(float) if col in designs else np.full(len(names), np.nan)
        return np.where(mine, values, np.nan)

    return make_batch(
        [str(i) for i in designs.index], [archs[a] for a in names],
        displacement1=space.displacement[k1], displacement2=space.displacement[k2],
        max_speed1=space.max_speed[k1], max_speed2=space.max_speed[k2],
        loss1=space.loss[k1], loss2=space.loss[k2],
        gear_ratios=designs[["gear_ratio_1", "gear_ratio_2"]].to_numpy(float),
        axle_ratio=designs["axle_ratio"].to_numpy(float),
        engine_speed_radps=designs["engine_speed_rpm"].to_numpy(float) * RPM_TO_RADPS,
        ratios={k: ratio(k) for k in RATIO_VARIABLES},
        inertia1=space.inertia[k1], inertia2=space.inertia[k2],
        poly1=None if space.poly is None else space.poly[k1],
        poly2=None if space.poly is None else space.poly[k2], poly_degree=space.poly_degree)


#: Simulation results kept per design (weighted over the cycles where they are energies).
ENERGY_COLUMNS = ("engine_energy_kj", "wheel_energy_kj", "fuel_kg", "fuel_l", "brake_energy_kj",
                  "ring_reversed_s")
MAX_COLUMNS = ("max_dp_bar", "max_speed1_rpm", "max_speed2_rpm", "max_engine_load")


def _excess(space: Space, designs: pd.DataFrame, res: pd.DataFrame) -> np.ndarray:
    """Relative excess over each simulation limit, floored at 1e-3 where the limit is broken."""
    from pstopt.simulate.quasistatic import REASON_TEXT, REASONS

    rpm = space.unit_data["max_speed_rpm"]
    limits = {"dp_above_max": res["max_dp_bar"] / space.vehicle.max_dp_bar - 1,
              "unit1_overspeed": res["max_speed1_rpm"].to_numpy()
              / designs["unit1"].map(rpm).to_numpy(float) - 1,
              "unit2_overspeed": res["max_speed2_rpm"].to_numpy()
              / designs["unit2"].map(rpm).to_numpy(float) - 1,
              "engine_torque_above_curve": res["max_engine_load"] - 1}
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
    from pstopt.simulate.quasistatic import simulate_batch

    out = designs.copy()
    units = space.unit_data
    for col, src in (("cost", "cost"), ("displacement_cc", "displacement_cc"),
                     ("mass_kg", "mass_kg")):
        out[col] = (out["unit1"].map(units[src]).to_numpy(float)
                    + out["unit2"].map(units[src]).to_numpy(float))
    run = out["norm_violation"].to_numpy() <= 0
    out["simulated"] = run
    sub = out.loc[run]
    sums, maxima = {}, {}
    c_sim = np.zeros(len(sub))
    reasons = [[] for _ in range(len(sub))]
    work_kj = np.zeros(len(sub))       # the work hydraulics' weighted energy, out of Eq. (26)
    if len(sub):
        batch = design_batch(space, sub)
        for name, weight, scenario in space.scenarios:
            if space.spec.control == "paper":
                res = simulate_batch(batch, scenario, backend=backend)
            else:   # hardware and engine-speed control together
                from pstopt.simulate.control import ControlSettings, run_control
                res = run_control(batch, scenario, space.spec.control, backend=backend,
                                  settings=ControlSettings.of(space.catalog)).results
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

