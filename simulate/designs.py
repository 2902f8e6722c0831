"""The one entry point for simulating designs: :func:`simulate_designs`.

The command line (``pstopt simulate``), the study's scoring
(:func:`pstopt.studies.scoring.evaluate`), the report and its fuel table call it. It takes
designs as a list of :class:`~pstopt.domain.Design` or as a designs table
(:mod:`pstopt.sizing.design_table`, whose columns it documents) and either a cycle (each
design then runs on the scenario of its own vehicle and engine: the designs are grouped by
(vehicle, engine), the cycle's road load, Eq. 24, depends on the vehicle, the full-load curve
and the fuel map or Willans line on the engine) or a prebuilt quasi-static scenario (a study's
``space.scenarios``: every design on it). It returns the results table, one row per design in
the order given, the columns of :func:`pstopt.simulate.results.result_columns` (name, unit and
meaning there). The quasi-static model (:mod:`pstopt.simulate.quasistatic`, under a control
strategy :mod:`pstopt.simulate.control`), the torque-converter machine
(:mod:`pstopt.simulate.torque_converter`) or the forward model of the paper's Section 4
(:mod:`pstopt.simulate.dynamic`) does the work; the arrays come from the table through the one
builder each (:func:`pstopt.simulate.batch.batch_from_table`,
:func:`pstopt.simulate.torque_converter.tc_batch_from_table`).
"""

from __future__ import annotations


import numpy as np
import pandas as pd

from pstopt.catalog import DEFAULT_ENGINE, DEFAULT_VEHICLE
from pstopt.domain import Design
from pstopt.sizing.design_table import designs_table

MODELS = ("quasistatic", "dynamic")


def _column(table: pd.DataFrame, name: str, default) -> np.ndarray:
    """A column of the table as objects, ``default`` where it is absent or None."""
    if name not in table:
        return np.full(len(table), default, dtype=object)
    values = table[name].to_numpy(object)
    return np.where(pd.isna(values), default, values).astype(object)


def design_groups(
    table: pd.DataFrame, vehicle: str | None = None
) -> dict[tuple[str, str], list[int]]:
    """Row positions of a designs table by (vehicle, engine) name, in the order each group
    first appears.

    ``vehicle`` (a name or path) overrides every design's own; a design without one gets
    :data:`DEFAULT_VEHICLE` (without an engine, :data:`DEFAULT_ENGINE`).
    """
    vehicles = (
        np.full(len(table), str(vehicle), dtype=object)
        if vehicle
        else _column(table, "vehicle", DEFAULT_VEHICLE)
    )
    engines = _column(table, "engine", DEFAULT_ENGINE)
    codes, keys = pd.factorize(
        pd.MultiIndex.from_arrays([vehicles.astype(str), engines.astype(str)])
    )
    return {tuple(key): np.flatnonzero(codes == g).tolist() for g, key in enumerate(keys)}


def simulate_designs(
    designs: list[Design] | pd.DataFrame,
    catalog,
    cycle: str | None = None,
    *,
    scenario=None,
    units=None,
    vehicle: str | None = None,
    model: str = "quasistatic",
    params=None,
    dt: float | None = None,
    traces: bool = False,
    control: str | None = None,
    backend: str = "auto",
) -> tuple[pd.DataFrame, dict[str, pd.DataFrame]]:
    """Score designs on a cycle or a prebuilt scenario: the one entry point.

    A torque-converter machine (a row naming a ``torque_converter``) runs on its own scorer,
    whose engine speed follows the converter (``control`` = ``"converter"`` where the others
    have a control column).

    Parameters
    ----------
    designs : list of Design or pandas.DataFrame
        The designs (:meth:`Catalog.design`) or a designs table
        (:mod:`pstopt.sizing.design_table`; a decoded one too), in the order the rows are wanted.
        Names: the designs' or the table index's strings.
    catalog : Catalog
        Where units, architectures, converters, vehicles, engines, the cycle and the control
        settings (``control.toml``) are looked up.
    cycle : str, optional
        Cycle name or path (needed unless ``scenario`` is given).
    scenario : Scenario, optional
        A prebuilt quasi-static scenario (:class:`pstopt.simulate.quasistatic.Scenario`, e.g. one
        of a study's ``space.scenarios``): every design runs on it, whatever vehicle and engine
        it names; quasi-static model only.
    units : UnitArrays or Space, optional
        The unit data of the designs' units (:class:`pstopt.simulate.batch.UnitArrays`, or a
        study's :class:`~pstopt.studies.space.Space` / ``Space.with_units``); default: read
        from ``catalog`` for the units the designs use.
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
    backend : {"auto", "numba", "numpy"}
        The quasi-static kernel's backend.

    Returns
    -------
    (results, traces)
        One row per design in the given order (the columns of :mod:`pstopt.simulate.results`,
        ``result_columns(model)``), and design name -> trace table.
    """
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; use one of {', '.join(MODELS)}")
    if scenario is not None and model != "quasistatic":
        raise ValueError("a prebuilt scenario is quasi-static; give a cycle for the dynamic model")
    table = designs if isinstance(designs, pd.DataFrame) else designs_table(designs, catalog)
    cycle_table = catalog.cycle(cycle) if scenario is None else None
    if model == "dynamic" and params is None:
        params = catalog.dynamic("default")
    converter = _column(table, "torque_converter", None) != None  # noqa: E711
    if units is None and not converter.all():
        from pstopt.simulate.batch import table_units

        units = table_units(table.loc[~converter], catalog)
    own_control = _column(table, "control", None) != None  # noqa: E711
    controlled = model == "quasistatic" and (control is not None or own_control.any())
    run = dict(
        catalog=catalog,
        units=units,
        model=model,
        params=params,
        dt=dt,
        traces=traces,
        control=control,
        backend=backend,
        cycle_name=str(cycle),
    )
    return _score_groups(table, scenario, cycle_table, vehicle, converter, controlled, run)


def _score_groups(
    table, scenario, cycle_table, vehicle: str | None, converter, controlled: bool, run: dict
):
    """The rows on the prebuilt ``scenario``, or by (vehicle, engine) group
    (:func:`design_groups`, ``vehicle`` for every design if given) on ``cycle_table`` with
    the group's vehicle and engine; each kind of row its own way (:func:`_kinds`): one table
    in the designs' order, and the traces."""
    catalog, control = run["catalog"], run["control"]
    groups = (
        {(None, None): np.arange(len(table))}
        if scenario is not None
        else design_groups(table, vehicle)
    )
    frames, order, out_traces = [], [], {}
    for (vehicle_name, engine_name), rows in groups.items():
        rows = np.asarray(rows, int)
        on = (
            scenario
            if scenario is not None
            else (cycle_table, catalog.vehicle(vehicle_name), catalog.engine(engine_name))
        )
        for kind, members in _kinds(table, rows, converter, control, controlled).items():
            results, group_traces = _simulate_group(table.iloc[members], kind, on, run)
            if kind == "converter" and controlled:
                results.insert(2, "control", "converter")
            frames.append(results.reset_index(drop=True))
            order.append(members)
            out_traces.update(group_traces)
    return _in_order(
        frames, np.concatenate(order) if order else np.zeros(0, int), table, out_traces
    )


def _kinds(table, rows, converter, control, controlled) -> dict[str | None, np.ndarray]:
    """The rows of one group by how they are scored: ``"converter"``, a control strategy
    (quasi-static under control), or None (at the design's constant speed / dynamic)."""
    own = _column(table, "control", "paper")[rows]
    kind = np.where(converter[rows], "converter", (control or own) if controlled else "").astype(
        object
    )
    codes, kinds = pd.factorize(kind)
    return {(k or None): rows[codes == g] for g, k in enumerate(kinds)}


def _simulate_group(group: pd.DataFrame, kind, on, run: dict):
    """One group of rows scored one way (``kind``: ``"converter"``, a control strategy, None)
    on ``on``: a prebuilt Scenario or (cycle table, vehicle, engine)."""
    from pstopt.simulate.quasistatic import Scenario

    if isinstance(on, tuple):
        cycle_table, vehicle, engine = on
        if run["model"] == "dynamic" and kind != "converter":
            return _simulate_dynamic(group, cycle_table, vehicle, engine, run)
        scenario = Scenario.build(cycle_table, vehicle, engine, cycle_name=run["cycle_name"])
    else:
        scenario = on
    if kind == "converter":  # the torque-converter machine has its own scorer
        return _simulate_tc(group, scenario, run)
    return _simulate_quasistatic(group, scenario, kind, run)


def _in_order(frames, order, table, out_traces):
    """The groups' results as one table in the designs' order (converter losses 0 for the
    designs without one), and their traces."""
    if len(frames) == 1:
        return frames[0], out_traces
    results = pd.concat(frames, ignore_index=True)
    for column in ("loss_converter_kj", "loss_lockup_kj"):  # designs without a converter: 0
        if column in results:
            results[column] = results[column].fillna(0.0)
    results = results.iloc[np.argsort(order, kind="stable")].reset_index(drop=True)
    names = [str(n) for n in table.index]
    return results, {n: out_traces[n] for n in names if n in out_traces}


def _simulate_quasistatic(group, scenario, strategy, run):
    """Rows on the quasi-static model: at the designs' constant engine speed (``strategy``
    None) or under a control strategy (:mod:`pstopt.simulate.control`)."""
    from pstopt.simulate.batch import batch_from_table
    from pstopt.simulate.control import ControlSettings, control_trace, run_control
    from pstopt.simulate.quasistatic import simulate_batch, trace

    catalog, backend = run["catalog"], run["backend"]
    batch = batch_from_table(group, run["units"], catalog.architecture)
    names = batch.names
    if strategy is None:
        results = simulate_batch(batch, scenario, backend=backend)
        out = {n: trace(batch, scenario, k) for k, n in enumerate(names)} if run["traces"] else {}
        return results, out
    control = run_control(
        batch, scenario, strategy, backend=backend, settings=ControlSettings.of(catalog)
    )
    out = (
        {
            n: control_trace(batch, scenario, control.engine_speed_radps, k)
            for k, n in enumerate(names)
        }
        if run["traces"]
        else {}
    )
    return control.results, out


def _simulate_dynamic(group, cycle_table, v, e, run):
    """Rows on the dynamic model, at the designs' constant speed or, with ``control``, at that
    control's quasi-static engine-speed schedule."""
    from pstopt.simulate.batch import batch_from_table
    from pstopt.simulate.dynamic import DynamicScenario, run_dynamic

    catalog, control = run["catalog"], run["control"]
    batch = batch_from_table(group, run["units"], catalog.architecture)
    scenario = DynamicScenario.build(cycle_table, v, e, name=run["cycle_name"])
    schedule = quasistatic = None
    if control is not None:
        from pstopt.simulate.control import ControlSettings, run_control

        qs = run_control(batch, scenario.quasistatic, control, settings=ControlSettings.of(catalog))
        # its fuel with the engine's flywheel both ways, as the forward model burns it
        schedule, quasistatic = qs.engine_speed_radps, qs.results["fuel_kg_flywheel"].to_numpy()
    dynamic = run_dynamic(
        batch,
        scenario,
        run["params"],
        dt=run["dt"],
        trace=range(len(group)) if run["traces"] else (),
        engine_speed_schedule=schedule,
    )
    results = dynamic.results
    if control is not None:
        results.insert(2, "control", control)
        results["fuel_kg_quasistatic"] = quasistatic
        # NaN where the dynamic run ended early (its fuel is then only up to the end)
        results["fuel_vs_quasistatic"] = np.where(
            results["completed"], results["fuel_kg"] / quasistatic - 1.0, np.nan
        )
    return results, dynamic.traces


def _simulate_tc(group: pd.DataFrame, scenario, run) -> tuple[pd.DataFrame, dict]:
    """Torque-converter rows, quasi-static only (:mod:`pstopt.simulate.torque_converter`)."""
    from pstopt.errors import InputError, Problem
    from pstopt.simulate.torque_converter import simulate_tc, tc_batch_from_table, trace

    if run["model"] != "quasistatic":
        raise InputError(
            Problem(
                str(group.index[0]),
                None,
                "architecture",
                "the dynamic model has no torque converter yet; use the quasi-static model",
                group["architecture"].iloc[0],
            )
        )
    batch = tc_batch_from_table(group, run["catalog"])
    results = simulate_tc(batch, scenario).reset_index(drop=True)
    out = {n: trace(batch, scenario, k) for k, n in enumerate(batch.names)} if run["traces"] else {}
    return results, out
