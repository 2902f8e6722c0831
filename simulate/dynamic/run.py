"""Running the dynamic model on a batch of designs: inputs to arrays, the time loop (compiled
or the numpy reference), the change of stored energy, results and traces."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pstopt.domain import DesignBatch, DynamicParams
from pstopt.errors import InputError, Problem
from pstopt.simulate.dynamic.inputs import (
    DynamicScenario,
    design_constants,
    initial_state,
    schedule_per_interval,
    schedule_steps,
    shared_parameters,
    step_inputs,
    time_step_problem,
)
from pstopt.simulate.dynamic.layout import A, O, P, S, U
from pstopt.simulate.dynamic.loops import kernel, kinetic_np, rotating_np, run_numpy
from pstopt.simulate.dynamic.results import DynamicRun, results_frame, trace_frame
from pstopt.simulate.engine import curve_radps
from pstopt.simulate.fuel import engine_fuel_table, table_arrays

_LOOPS = {"numba": kernel, "numpy": run_numpy}

#: Where the dynamic model's inertias come from (for the errors that refuse the old API).
WHERE_INERTIAS = (
    "the units' inertias are the batch's (DesignBatch.inertia1_kgm2/inertia2_kgm2, "
    "from units.csv) and the shafts', planetary members' and wheels' the scenario's "
    "vehicle's (its file's [inertias]), as in the quasi-static model"
)


def _no_inertias(inertias) -> None:
    """Refuse the ``inertias`` argument the dynamic API once took (a ``UnitInertias``): the
    model takes every inertia from where the quasi-static model does."""
    if inertias is not None:
        raise TypeError(
            f"run_dynamic no longer takes inertias=: {WHERE_INERTIAS}; drop the argument"
        )


def _stored_energies(design, kinematics, shared, state, G, mass):
    """Kinetic (transmission and vehicle) and pressure energy of the states, each design in its
    layout ``kinematics`` (:data:`.layout.K`, ``(n, len(K))``). [J]"""
    with np.errstate(divide="ignore", invalid="ignore"):
        kin = kinetic_np(
            design.T, kinematics.T, shared, state[:, S.WE], state[:, S.V], G, mass, state[:, S.SLIP]
        )
    pressure = 0.5 * (shared[P.CA] * state[:, S.PA] ** 2 + shared[P.CB] * state[:, S.PB] ** 2)
    return kin, pressure


def _rotating_energies(design, kinematics, shared, state, G):
    """Kinetic energy of the transmission's rotating parts of the states (``rotating`` of
    :func:`.model.make_model`), each design in its layout ``kinematics``. [J]"""
    with np.errstate(divide="ignore", invalid="ignore"):
        return rotating_np(
            design.T, kinematics.T, shared, state[:, S.WE], state[:, S.V], G, state[:, S.SLIP]
        )


def _stored_energy_changes(design, GR, KIN, shared, inp, state0, state, acc, dt):
    """The change of the stored energy over the run (kinetic and pressure, from the initial
    state ``state0`` to the final ``state``), and of the transmission's rotating parts alone (no
    vehicle mass: the quasi-static column). [J]"""
    n = state.shape[0]
    kin0, pres0 = _stored_energies(
        design, KIN[:, inp.gear[0]], shared, state0, GR[:, inp.gear[0]], inp.U[0, U.MASS]
    )
    # State energies at the end (in the gear and with the load of the last step each design ran).
    steps_run = np.rint(acc[:, A.TIME] / dt).astype(np.int64)
    last = np.clip(steps_run - 1, 0, len(inp.t0) - 1)
    rows = np.arange(n)
    kin1, pres1 = _stored_energies(
        design,
        KIN[rows, inp.gear[last]],
        shared,
        state,
        GR[rows, inp.gear[last]],
        inp.U[last, U.MASS],
    )
    # the transmission's rotating parts alone (no vehicle mass, no wheels: the quasi-static road
    # load counts the wheels' spin-up): the quasi-static column
    spin0 = _rotating_energies(design, KIN[:, inp.gear[0]], shared, state0, GR[:, inp.gear[0]])
    spin1 = _rotating_energies(
        design, KIN[rows, inp.gear[last]], shared, state, GR[rows, inp.gear[last]]
    )
    return kin1 - kin0 + pres1 - pres0, spin1 - spin0


def run_dynamic(
    batch: DesignBatch,
    scenario: DynamicScenario,
    params: DynamicParams | None = None,
    *,
    dt: float | None = None,
    backend: str = "numba",
    trace: tuple[int, ...] | list[int] = (),
    engine_speed_schedule=None,
    schedule_mapping: str = "hold",
    inertias=None,
) -> DynamicRun:
    """Simulate a batch of designs over a cycle in the time domain (paper Section 4).

    Parameters
    ----------
    batch : DesignBatch
        The designs, as arrays (:func:`pstopt.simulate.batch.batch_from_designs`), with their
        units' inertias (``units.csv``).
    scenario : DynamicScenario
        Cycle, vehicle and engine (:meth:`DynamicScenario.build`); the vehicle's driveline
        gives the shafts', planetary members' and wheels' inertias (its file's ``[inertias]``),
        the same the quasi-static model counts.
    params : DynamicParams, optional
        The model's parameter set (default: ``catalog/data/dynamic/default.toml``); no hardware.
    dt : float, optional
        Fixed time step; default the parameter set's ``time_step_s``. Must divide the cycle's
        sample intervals. [s]
    backend : {"numba", "numpy"}
        The compiled loop (parallel over designs) or the numpy reference.
    trace : sequence of int
        Indices of the designs whose per-interval traces to return.
    engine_speed_schedule : array, optional
        The engine set speed per design and cycle interval, (n, intervals) [rad/s], e.g. a
        quasi-static control strategy's (:attr:`pstopt.simulate.control.ControlRun.
        engine_speed_radps`), or one per design (n,). Default: each design's constant
        ``engine_speed_rpm`` (the paper's control; the same path with a constant schedule).
    schedule_mapping : {"hold", "linear"}
        How the schedule becomes a set speed per step (:func:`.inputs.schedule_steps`): held
        over each interval (default), or linear between the intervals' mid times.
    inertias : None
        Removed (it took ``UnitInertias``); given, a TypeError says where the inertias are.

    Returns
    -------
    DynamicRun
        ``results``: the quasi-static result columns where meaningful (energies [kJ],
        ``efficiency`` Eq. (26), losses, maxima, ``feasible``, ``reasons``) plus
        ``tracking_rms_kmh``, ``tracking_max_kmh``, ``loss_relief_kj``, ``loss_charge_kj``,
        ``charge_supply_kj``, ``loss_shift_kj``, ``road_energy_kj``, ``work_energy_kj`` (to the
        work hydraulics, part of ``engine_energy_kj``), ``stored_energy_change_kj``,
        ``balance_residual`` (fraction of the engine energy), ``numerical_mismatch_kj``,
        ``relief_open_s``, ``min_engine_speed_rpm``, ``min_line_pressure_bar``, ``end_time_s``,
        ``completed``, ``dt_s``.
        ``traces``: design name -> per-interval table (:func:`trace_dynamic`).
    """
    _no_inertias(inertias)
    if backend not in _LOOPS:
        raise ValueError(f"unknown backend {backend!r}; use 'numba' or 'numpy'")
    params, dt = _parameters_and_step(params, dt, scenario)
    inp = step_inputs(scenario, dt, params.speed_lead_s, params.shift_time_s)
    schedule = schedule_per_interval(batch, scenario, engine_speed_schedule)
    # the service brakes take over from an engine driven above the highest speed its schedule
    # sets (the design's own speed under the paper's control), not from a falling set speed
    design, GR, KIN = design_constants(batch, scenario.driveline, schedule.max(1))
    if inp.gear.max() >= GR.shape[1] or inp.gear.min() < 0:
        raise InputError(
            Problem(
                scenario.name,
                None,
                "gear",
                f"the cycle uses gears 1 to {inp.gear.max() + 1}; the designs have {GR.shape[1]}",
                int(inp.gear.max() + 1),
            )
        )
    shared = shared_parameters(params, scenario, dt)
    wset = schedule_steps(schedule, inp, scenario.time_s, schedule_mapping)
    trace = [int(i) for i in trace]
    state0, state, acc, TR, peak = _integrate(
        _LOOPS[backend], design, GR, KIN, shared, scenario, inp, wset, trace
    )
    stored, rotating = _stored_energy_changes(design, GR, KIN, shared, inp, state0, state, acc, dt)
    results = results_frame(batch, scenario, params, acc, peak, stored, dt, rotating=rotating)
    traces = {
        batch.names[i]: trace_frame(scenario, inp, TR[row], acc[i, A.TIME])
        for row, i in enumerate(trace)
    }
    return DynamicRun(results, traces)


def _parameters_and_step(
    params: DynamicParams | None, dt: float | None, scenario: DynamicScenario
) -> tuple[DynamicParams, float]:
    """The parameter set (default: the embedded catalogue's ``default``) and the time step
    (default: its ``time_step_s``), checked against the cycle's sample intervals. [s]"""
    if params is None:
        from pstopt.catalog import load_catalog

        params = load_catalog().dynamic("default")
    dt = params.time_step_s if dt is None else dt
    if (problem := time_step_problem(dt, scenario.time_s, params)) is not None:
        raise InputError(problem)
    return params, float(dt)


def _integrate(
    loop, design, GR, KIN, shared, scenario: DynamicScenario, inp, wset, trace: list[int]
):
    """Run ``loop`` (a backend of :data:`_LOOPS`) from the initial state at the first set
    speed. Returns the initial and final states, the accumulators, the traces of the designs
    ``trace`` (trace, interval, column) and each design's peak."""
    n = len(design)
    xp, fp = curve_radps(scenario.engine)
    w_start = wset.speed_radps[:, wset.lo[0]] + wset.frac[0] * (
        wset.speed_radps[:, wset.hi[0]] - wset.speed_radps[:, wset.lo[0]]
    )
    state, acc = initial_state(design, KIN[:, inp.gear[0]], shared, xp, fp, w_start)
    state0 = state.copy()
    trace_row = np.full(n, -1, np.int64)
    for row, i in enumerate(trace):
        trace_row[i] = row
    TR = np.zeros((len(trace), len(inp.interval_len), len(O)))
    peak = np.zeros(n)
    fuel = table_arrays(engine_fuel_table(scenario.engine))
    loop(
        state,
        acc,
        design,
        GR,
        KIN,
        shared,
        xp,
        fp,
        fuel,
        inp.U,
        inp.gear,
        inp.event,
        inp.flip,
        inp.step_interval,
        inp.interval_len,
        inp.t0,
        trace_row,
        TR,
        peak,
        wset.speed_radps,
        wset.lo,
        wset.hi,
        wset.frac,
    )
    return state0, state, acc, TR, peak


def simulate_dynamic(
    batch: DesignBatch,
    scenario: DynamicScenario,
    params: DynamicParams | None = None,
    *,
    dt: float | None = None,
    backend: str = "numba",
    engine_speed_schedule=None,
    schedule_mapping: str = "hold",
    inertias=None,
) -> pd.DataFrame:
    """Per-design results of the dynamic model (see :func:`run_dynamic`)."""
    return run_dynamic(
        batch,
        scenario,
        params,
        inertias=inertias,
        dt=dt,
        backend=backend,
        engine_speed_schedule=engine_speed_schedule,
        schedule_mapping=schedule_mapping,
    ).results


def trace_dynamic(
    batch: DesignBatch,
    scenario: DynamicScenario,
    params: DynamicParams | None = None,
    *,
    index: int = 0,
    dt: float | None = None,
    backend: str = "numba",
    engine_speed_schedule=None,
    schedule_mapping: str = "hold",
    inertias=None,
) -> pd.DataFrame:
    """Per-interval trace of one design: the columns of :func:`quasistatic.trace` (``speed_kmh``
    now the simulated speed; interval means) and ``engine_speed_set_rpm`` (the PID's setpoint),
    ``throttle, brake_power_kw, p_a_bar, p_b_bar, unit1_torque_nm, work_power_kw``
    (``engine_power_kw`` includes the work hydraulics'). Rows after a design has ended are NaN."""
    return run_dynamic(
        batch,
        scenario,
        params,
        inertias=inertias,
        dt=dt,
        backend=backend,
        trace=(index,),
        engine_speed_schedule=engine_speed_schedule,
        schedule_mapping=schedule_mapping,
    ).traces[batch.names[index]]
