"""Catalogue designs on a drive cycle, each with its own vehicle and engine.

:func:`simulate_designs` scores designs that may name different vehicles or engines: the
designs are grouped by (vehicle, engine), each group is one batch on its own scenario (the
cycle's road load, Eq. 24, depends on the vehicle; the full-load curve and the fuel map or
Willans line on the engine), and the rows come back in the order the designs were given. The quasi-static engine
(:mod:`pstopt.simulate.quasistatic`) or the forward model of the paper's Section 4
(:mod:`pstopt.simulate.dynamic`) does the work.
"""

from __future__ import annotations


import numpy as np
import pandas as pd

from pstopt.catalog import DEFAULT_VEHICLE
from pstopt.domain import Design

MODELS = ("quasistatic", "dynamic")


def design_groups(designs: list[Design], vehicle: str | None = None) -> dict[tuple[str, str], list[int]]:
    """Indices of the designs by (vehicle, engine) name, in the order each group first appears.

    ``vehicle`` (a name or path) overrides every design's own; a design without one gets
    :data:`DEFAULT_VEHICLE`.
    """
    groups: dict[tuple[str, str], list[int]] = {}
    for k, d in enumerate(designs):
        key = (str(vehicle or d.vehicle or DEFAULT_VEHICLE), str(d.engine))
        groups.setdefault(key, []).append(k)
    return groups


def simulate_designs(designs: list[Design], catalog, cycle: str, *, vehicle: str | None = None,
                     model: str = "quasistatic", params=None, dt: float | None = None,
                     traces: bool = False, control: str | None = None
                     ) -> tuple[pd.DataFrame, dict[str, pd.DataFrame]]:
    """Score designs on a cycle, each group of (vehicle, engine) on its own scenario.

    Parameters
    ----------
    designs : list of Design
        The designs (:meth:`Catalog.design`), in the order the rows are wanted.
    catalog : Catalog
        Where units, vehicles, engines and the cycle are looked up.
    cycle : str
        Cycle name or path.
    vehicle : str, optional
        Vehicle name or path for every design (default: each design's own, else paper-10t).
    model : {"quasistatic", "dynamic"}
        The quasi-static scoring engine or the forward time-domain model (Section 4).
    params : DynamicParams, optional
        The dynamic model's parameter set (default: ``default``).
    dt : float, optional
        The dynamic model's step [s] (default: the parameter set's).
    traces : bool
        Also return every design's per-interval trace.
    control : {"paper", "best-speed", "dp"}, optional
        Dynamic model only: the engine-speed control whose quasi-static schedule
        (:func:`pstopt.simulate.control.run_control`) the dynamic model takes as its engine
        set speed (held over each interval); the results then gain ``control``,
        ``fuel_kg_quasistatic`` (the quasi-static fuel along the same schedule, the engine's
        flywheel counted both ways: ``fuel_kg_flywheel`` of :mod:`pstopt.simulate.control`) and
        ``fuel_vs_quasistatic`` (dynamic over quasi-static fuel, minus 1; NaN where the dynamic
        run ended early). None: each design's
        constant ``engine_speed_rpm``, as before.

    Returns
    -------
    (results, traces)
        One row per design in the given order (columns of
        :func:`~pstopt.simulate.quasistatic.simulate_batch` or
        :func:`~pstopt.simulate.dynamic.run_dynamic`), and design name -> trace table.
    """
    from pstopt.simulate.batch import batch_from_designs

    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; use one of {', '.join(MODELS)}")
    table = catalog.cycle(cycle)
    if model == "dynamic":
        if params is None:
            params = catalog.dynamic("default")
    frames, order, out_traces = [], [], {}
    for (vehicle_name, engine_name), rows in design_groups(designs, vehicle).items():
        v, e = catalog.vehicle(vehicle_name), catalog.engine(engine_name)
        tc_rows = [k for k in rows if designs[k].architecture == "tc-powershift"]
        if tc_rows:  # the torque-converter baseline has its own scorer
            results, group_traces = _simulate_tc([designs[k] for k in tc_rows], catalog, table,
                                                 v, e, str(cycle), model, traces)
            frames.append(results)
            order += tc_rows
            out_traces.update(group_traces)
            rows = [k for k in rows if k not in tc_rows]
            if not rows:
                continue
        group = [designs[k] for k in rows]
        batch = batch_from_designs(group, catalog)
        if model == "dynamic":
            results, group_traces = _simulate_dynamic(group, batch, catalog, table, v, e,
                                                      str(cycle), params, dt, traces, control)
        else:
            from pstopt.simulate.quasistatic import Scenario, simulate_batch, trace
            scenario = Scenario.build(table, v, e, cycle_name=str(cycle))
            results = simulate_batch(batch, scenario)
            group_traces = ({d.name: trace(batch, scenario, k) for k, d in enumerate(group)}
                            if traces else {})
        frames.append(results.reset_index(drop=True))
        order += rows
        out_traces.update(group_traces)
    if len(frames) == 1:
        return frames[0], out_traces
    results = pd.concat(frames, ignore_index=True)
    for column in ("loss_converter_kj", "loss_lockup_kj"):  # designs without a converter: 0
        if column in results:
            results[column] = results[column].fillna(0.0)
    results = results.iloc[np.argsort(order, kind="stable")].reset_index(drop=True)
    names = [d.name for d in designs]
    return results, {n: out_traces[n] for n in names if n in out_traces}


def simulate_designs_control(designs, catalog, cycle: str, *, control: str | None = None,
                             vehicle: str | None = None, traces: bool = False
                             ) -> tuple[pd.DataFrame, dict[str, pd.DataFrame]]:
    """Catalogue designs under their control strategy (:mod:`pstopt.simulate.control`;
    ``control`` overrides each design's own, else ``paper``), each (vehicle, engine, strategy)
    group on its own scenario; rows in the given order, and design name -> trace (at the
    strategy's schedule) when ``traces``."""
    from pstopt.simulate.batch import batch_from_designs
    from pstopt.simulate.control import ControlSettings, control_trace, run_control
    from pstopt.simulate.quasistatic import Scenario

    table = catalog.cycle(cycle)
    settings = ControlSettings.of(catalog)
    frames, order, out_traces = [], [], {}
    for (vehicle_name, engine_name), rows in design_groups(designs, vehicle).items():
        by_control: dict[str, list[int]] = {}
        for k in rows:
            by_control.setdefault(control or designs[k].control or "paper", []).append(k)
        scenario = Scenario.build(table, catalog.vehicle(vehicle_name), catalog.engine(engine_name),
                                  cycle_name=str(cycle))
        for strategy, members in by_control.items():
            group = [designs[k] for k in members]
            batch = batch_from_designs(group, catalog)
            run = run_control(batch, scenario, strategy, settings=settings)
            frames.append(run.results.reset_index(drop=True))
            order += members
            if traces:
                out_traces.update({d.name: control_trace(batch, scenario, run.engine_speed_radps, k)
                                   for k, d in enumerate(group)})
    results = pd.concat(frames, ignore_index=True)
    results = results.iloc[np.argsort(order, kind="stable")].reset_index(drop=True)
    return results, out_traces


def _simulate_dynamic(group, batch, catalog, table, v, e, cycle_name, params, dt, traces, control):
    """One (vehicle, engine) group on the dynamic model, at the designs' constant speed or, with
    ``control``, at that control's quasi-static engine-speed schedule."""
    from pstopt.simulate.dynamic import DynamicScenario, run_dynamic

    scenario = DynamicScenario.build(table, v, e, name=cycle_name)
    schedule = quasistatic = None
    if control is not None:
        from pstopt.simulate.control import ControlSettings, run_control
        qs = run_control(batch, scenario.quasistatic, control,
                         settings=ControlSettings.of(catalog))
        # its fuel with the engine's flywheel both ways, as the forward model burns it
        schedule, quasistatic = qs.engine_speed_radps, qs.results["fuel_kg_flywheel"].to_numpy()
    run = run_dynamic(batch, scenario, params, dt=dt, trace=range(len(group)) if traces else (),
                      engine_speed_schedule=schedule)
    results = run.results
    if control is not None:
        results.insert(2, "control", control)
        results["fuel_kg_quasistatic"] = quasistatic
        # NaN where the dynamic run ended early (its fuel is then only up to the end)
        results["fuel_vs_quasistatic"] = np.where(results["completed"],
                                                  results["fuel_kg"] / quasistatic - 1.0, np.nan)
    return results, run.traces


def _simulate_tc(group: list[Design], catalog, table, v, e, cycle_name: str, model: str,
                 traces: bool) -> tuple[pd.DataFrame, dict[str, pd.DataFrame]]:
    """tc-powershift designs of one (vehicle, engine) group, quasi-static only
    (:mod:`pstopt.simulate.torque_converter`)."""
    from pstopt.errors import InputError, Problem
    from pstopt.simulate.quasistatic import Scenario
    from pstopt.simulate.torque_converter import simulate_tc, tc_batch, trace

    if model != "quasistatic":
        raise InputError(Problem(group[0].name, None, "architecture", "the dynamic model has no "
                                 "torque converter yet; use the quasi-static model",
                                 "tc-powershift"))
    scenario = Scenario.build(table, v, e, cycle_name=cycle_name)
    batch = tc_batch(group, catalog)
    results = simulate_tc(batch, scenario).reset_index(drop=True)
    out = {d.name: trace(batch, scenario, k) for k, d in enumerate(group)} if traces else {}
    return results, out
