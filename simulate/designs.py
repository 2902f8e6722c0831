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
    """Score catalogue designs on a cycle: the one entry point for designs given as
    :class:`~pstopt.domain.Design` (the command line, the report's fuel table).

    Each group of (vehicle, engine) runs on its own scenario; a torque-converter machine
    (:attr:`Design.has_converter`) on its own scorer, whose engine speed follows the converter
    (``control`` = ``"converter"`` where the others have a control column).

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
        The engine-speed control for every hydraulic design (None: each design's own
        ``control``). Quasi-static: where it or any design's own is set, every hydraulic design
        runs under its strategy (:func:`pstopt.simulate.control.run_control`, ``paper`` for a
        design without one), otherwise at its constant ``engine_speed_rpm``
        (:func:`~pstopt.simulate.quasistatic.simulate_batch`). Dynamic: the control's
        quasi-static engine-speed schedule is the dynamic model's set speed (held over each
        interval); the results then gain ``control``, ``fuel_kg_quasistatic`` (the quasi-static
        fuel along the same schedule, the engine's flywheel counted both ways) and
        ``fuel_vs_quasistatic`` (dynamic over quasi-static fuel, minus 1; NaN where the dynamic
        run ended early).

    Returns
    -------
    (results, traces)
        One row per design in the given order (the columns of :mod:`pstopt.simulate.results`,
        ``result_columns(model)``), and design name -> trace table.
    """
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; use one of {', '.join(MODELS)}")
    table = catalog.cycle(cycle)
    if model == "dynamic" and params is None:
        params = catalog.dynamic("default")
    controlled = model == "quasistatic" and (control is not None
                                              or any(d.control for d in designs))
    frames, order, out_traces = [], [], {}
    for (vehicle_name, engine_name), rows in design_groups(designs, vehicle).items():
        v, e = catalog.vehicle(vehicle_name), catalog.engine(engine_name)
        for kind, members in _kinds(designs, rows, control, controlled).items():
            group = [designs[k] for k in members]
            if kind == "converter":   # the torque-converter machine has its own scorer
                results, group_traces = _simulate_tc(group, catalog, table, v, e, str(cycle),
                                                     model, traces)
                if controlled:
                    results.insert(2, "control", "converter")
            elif model == "dynamic":
                results, group_traces = _simulate_dynamic(group, catalog, table, v, e,
                                                          str(cycle), params, dt, traces, control)
            else:
                results, group_traces = _simulate_quasistatic(group, catalog, table, v, e,
                                                              str(cycle), traces, kind)
            frames.append(results.reset_index(drop=True))
            order += members
            out_traces.update(group_traces)
    return _in_order(frames, order, designs, out_traces)


def _kinds(designs, rows, control, controlled) -> dict[str | None, list[int]]:
    """The rows of one group by how they are scored: ``"converter"``, a control strategy
    (quasi-static under control), or None (at the design's constant speed / dynamic)."""
    kinds: dict[str | None, list[int]] = {}
    for k in rows:
        d = designs[k]
        kind = ("converter" if d.has_converter
                else (control or d.control or "paper") if controlled else None)
        kinds.setdefault(kind, []).append(k)
    return kinds


def _in_order(frames, order, designs, out_traces):
    """The groups' results as one table in the designs' order (converter losses 0 for the
    designs without one), and their traces."""
    if len(frames) == 1:
        return frames[0], out_traces
    results = pd.concat(frames, ignore_index=True)
    for column in ("loss_converter_kj", "loss_lockup_kj"):  # designs without a converter: 0
        if column in results:
            results[column] = results[column].fillna(0.0)
    results = results.iloc[np.argsort(order, kind="stable")].reset_index(drop=True)
    names = [d.name for d in designs]
    return results, {n: out_traces[n] for n in names if n in out_traces}


def _simulate_quasistatic(group, catalog, table, v, e, cycle_name, traces, strategy):
    """One (vehicle, engine) group on the quasi-static model: at the designs' constant engine
    speed (``strategy`` None) or under a control strategy (:mod:`pstopt.simulate.control`)."""
    from pstopt.simulate.batch import batch_from_designs
    from pstopt.simulate.control import ControlSettings, control_trace, run_control
    from pstopt.simulate.quasistatic import Scenario, simulate_batch, trace

    scenario = Scenario.build(table, v, e, cycle_name=cycle_name)
    batch = batch_from_designs(group, catalog)
    if strategy is None:
        results = simulate_batch(batch, scenario)
        out = {d.name: trace(batch, scenario, k) for k, d in enumerate(group)} if traces else {}
        return results, out
    run = run_control(batch, scenario, strategy, settings=ControlSettings.of(catalog))
    out = ({d.name: control_trace(batch, scenario, run.engine_speed_radps, k)
            for k, d in enumerate(group)} if traces else {})
    return run.results, out


def _simulate_dynamic(group, catalog, table, v, e, cycle_name, params, dt, traces, control):
    """One (vehicle, engine) group on the dynamic model, at the designs' constant speed or, with
    ``control``, at that control's quasi-static engine-speed schedule."""
    from pstopt.simulate.batch import batch_from_designs
    from pstopt.simulate.dynamic import DynamicScenario, run_dynamic

    batch = batch_from_designs(group, catalog)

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
    """Torque-converter designs of one (vehicle, engine) group, quasi-static only
    (:mod:`pstopt.simulate.torque_converter`)."""
    from pstopt.errors import InputError, Problem
    from pstopt.simulate.quasistatic import Scenario
    from pstopt.simulate.torque_converter import simulate_tc, tc_batch, trace

    if model != "quasistatic":
        raise InputError(Problem(group[0].name, None, "architecture", "the dynamic model has no "
                                 "torque converter yet; use the quasi-static model",
                                 group[0].architecture))
    scenario = Scenario.build(table, v, e, cycle_name=cycle_name)
    batch = tc_batch(group, catalog)
    results = simulate_tc(batch, scenario).reset_index(drop=True)
    out = {d.name: trace(batch, scenario, k) for k, d in enumerate(group)} if traces else {}
    return results, out
