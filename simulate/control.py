"""Engine-speed control strategies: what a design burns when its engine speed is chosen.

Three strategies (``control``), each scored by the quasi-static engine
(:func:`pstopt.simulate.quasistatic.evaluate_points`, given the engine speed per interval):

* ``paper`` -- the paper's: the design's constant engine speed, Section 4.4's sequential
  displacement control (:func:`~pstopt.simulate.quasistatic.simulate_batch`).
* ``best-speed`` -- at every interval k, among the candidate speeds Omega (low idle to rated,
  every ``speed_step_rpm`` of ``catalog/data/control.toml``, plus the design's own speed), the one
  with the least fuel rate m_f(w, T_E(w)) at which no limit is broken: dp <= max_dp, unit
  speeds <= their maxima (a PST's planetary speeds through Unit 1's, Eq. 23), engine torque <=
  its full-load curve T_E,100%(w) (Eq. 13), a displacement setting that follows the demand. The
  displacements at a speed are the closed form's (Section 4.4). Where no candidate is
  admissible, the design's own speed (the interval is flagged, the design infeasible). With no
  energy storage this is the lower bound of fuel over all speed controls on Omega.
* ``dp`` -- dynamic programming over the speed grid Omega: minimise
  sum_k [m_f(w_k, T_k(w_k)) dt_k + c_k(w_{k-1}, w_k)] subject to
  |w_k - w_{k-1}| <= r dt_k (r: ``max_speed_rate_rpm_per_s``) and the limits above, where
  c_k is the fuel to speed the engine up: the kinetic energy J (w_k^2 - w_{k-1}^2) / 2
  (J: the engine file's ``inertia_kgm2``) supplied during interval k as the extra torque
  dT = J (w_k^2 - w_{k-1}^2) / (2 dt_k w_k), which must stay within the full-load curve,
  c_k = [m_f(w_k, T_k + dT) - m_f(w_k, T_k)]^+ dt_k. Slowing down is free and credits
  nothing: the energy released is taken as lost to friction and pumping under fuel cut-off
  (*assumed*, conservative; it keeps c_k >= 0 and makes ``best-speed`` a lower bound of
  ``dp``). A constant speed is a ``dp`` path with c = 0, so best-speed <= dp <= paper for
  every design feasible under paper. dp plans with a torque reserve that looks ahead
  (:func:`with_reserve`, :func:`reserve_inputs`): within (1 - ``full_load_reserve``) of the
  full-load curve at a speed ``reserve_droop`` lower, the work hydraulics' power of the next
  ``work_lead_s`` on the engine, a penalty per interval where it is not kept (every speed
  alike), so that a real controller (the dynamic model) can follow the plan through shifts,
  load steps and lifts; where the design's constant speed burns less than that plan, dp holds
  it (dp <= paper). The grid must be no coarser than r dt for the speed to
  move at all (defaults: 50 rpm against 1000 rpm/s x 0.1 s = 100 rpm on paper-120s); on a
  coarser grid dp can only hold a constant speed.

The candidates are solved by :mod:`pstopt.simulate.pointsolve`'s closed form, compiled (numba,
parallel over designs x candidates, Wilson units) or vectorised numpy over (designs x
candidates, steps) (the reference; the polynomial loss model). The dynamic programme is a
compiled kernel (parallel over designs, sequential over steps; :func:`dp_reference` is its
numpy reference, a recursion with a Python loop over steps that only the tests run). The
chosen schedule is scored by the numpy path (``evaluate_points`` with the engine-speed
override).

Results (:func:`simulate_control`) have the columns of ``simulate_batch`` (for the strategy's
schedule) plus ``control``, ``fuel_kg_<strategy>`` for each strategy computed (``paper``,
``best_speed``, ``dp``; NaN where infeasible under it), ``control_gap`` (paper over best-speed
fuel, :func:`control_gap`), ``mean_engine_speed_rpm``, for dp ``inertia_fuel_kg`` (inside
``fuel_kg``; the energies are the transmission's and leave the speed-up work out), and
``fuel_kg_flywheel``: the schedule's fuel with the engine's flywheel counted both ways
(speeding up costs, slowing down gives back down to fuel cut-off), what a forward model of the
engine burns along it (:func:`inertia_fuel_kg` with ``credit``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields, replace

import numba
import numpy as np
import pandas as pd

from pstopt.catalog.schemas import CONTROLS
from pstopt.domain import DesignBatch
from pstopt.simulate import engine as engine_module
from pstopt.simulate import fuel as fuel_module
from pstopt.simulate import losses, point, pointsolve
from pstopt.simulate.compiled import source_hash
from pstopt.simulate.engine import engine_arguments, engine_fuel_rate, make_numba_engine
from pstopt.simulate.results import fuel_columns
from pstopt.simulate.point import (
    ENGINE,
    FASTMATH,
    distinct_steps,
    evaluate_point,
    kernel_arguments,
    unit_terms,
)
from pstopt.simulate.quasistatic import (
    AUTO_NUMBA_MIN_DESIGN_STEPS,
    Scenario,
    design_arrays,
    evaluate_points,
    reduce_points,
    results_frame,
    simulate_batch,
    trace,
)
from pstopt.units import RPM_TO_RADPS

_speed_cell = ENGINE.speed_cell

#: Fuel charged per interval a dp path spends at an inadmissible speed, so that the programme
#: first breaks as few limits as it can (a design with no admissible path is still reported,
#: with its reasons). Far above the reserve's penalties over any cycle (10^4 intervals). [kg]
INADMISSIBLE_PENALTY_KG = 1.0e4
#: Fuel charged per interval and per level of the torque reserve a dp path does not keep
#: (:func:`with_reserve`): far above any interval's fuel (a 90 kW diesel: < 0.01 kg/s, 1 s
#: intervals), so dp gives up the reserve only where no path keeps it. [kg]
RESERVE_PENALTY_KG = 0.1
#: Rounding allowed on the speed-rate limit (grid speeds from linspace). [-]
RATE_SLACK = 1e-9


@dataclass(frozen=True)
class ControlSettings:
    """``catalog/data/control.toml``: candidate-speed spacing [rpm], the finer spacing it is checked
    against [rpm], dp's speed-rate limit [rpm/s], and the torque reserve dp keeps where it can
    (:func:`with_reserve`; best-speed, the bound, keeps none): the fraction of the full-load
    curve kept free [-], taken from the curve at a speed ``reserve_droop`` lower [-], with the
    work hydraulics' power of the next ``work_lead_s`` already on the engine [s]."""

    speed_step_rpm: float
    fine_speed_step_rpm: float
    max_speed_rate_rpm_per_s: float
    full_load_reserve: float
    reserve_droop: float
    work_lead_s: float
    source: str = ""

    @classmethod
    def of(cls, catalog=None) -> ControlSettings:
        """The settings of ``catalog`` (its ``control.toml``), else the embedded catalogue's."""
        data = getattr(catalog, "control_settings", None)
        if not data:
            return _embedded_settings()
        return cls(**{f.name: data[f.name] for f in fields(cls) if f.name in data})


@functools.cache
def _embedded_settings() -> ControlSettings:
    from pstopt.catalog import load_catalog

    return ControlSettings.of(load_catalog())


def speed_grid(engine, step_rpm: float) -> np.ndarray:
    """Candidate engine speeds, low idle to rated both included, at most ``step_rpm`` apart
    (equal spacing). [rad/s]"""
    count = int(math.ceil((engine.rated_speed_rpm - engine.low_idle_rpm) / step_rpm - 1e-9)) + 1
    return np.linspace(engine.low_idle_rpm, engine.rated_speed_rpm, count) * RPM_TO_RADPS


def candidate_speeds(batch: DesignBatch, grid_radps: np.ndarray) -> np.ndarray:
    """Per design the grid and, last, the design's own (paper) speed: shape (n, K + 1). [rad/s]"""
    n = len(batch)
    return np.column_stack(
        [
            np.broadcast_to(np.asarray(grid_radps, float), (n, len(grid_radps))),
            batch.engine_speed_radps,
        ]
    )


def take(batch: DesignBatch, index: np.ndarray) -> DesignBatch:
    """The designs ``index`` of a batch (repeats allowed)."""
    out = {}
    for f in fields(batch):
        v = getattr(batch, f.name)
        if f.name in ("names", "architecture"):
            out[f.name] = tuple(v[k] for k in index)
        elif isinstance(v, np.ndarray):
            out[f.name] = v[index]
        else:
            out[f.name] = v
    return replace(batch, **out)


@dataclass(frozen=True)
class Candidates:
    """Operating points of every design at every candidate speed, shape (n, K, T): fuel rate
    [kg/s], engine (brake) torque [N m], the torque limit of dp's speed-up torque [N m] (the
    full-load curve; with a reserve, the limit the candidate keeps), whether no limit is
    broken, and the penalty dp charges for the reserve not kept [kg] (None: none);
    ``speeds`` (n, K) [rad/s]."""

    speeds: np.ndarray
    fuel_rate_kgps: np.ndarray
    engine_torque_nm: np.ndarray
    max_torque_nm: np.ndarray
    admissible: np.ndarray
    reserve_penalty_kg: np.ndarray | None = None


def evaluate_candidates(
    batch: DesignBatch,
    scenario: Scenario,
    speeds: np.ndarray,
    chunk: int = 256,
    backend: str = "auto",
) -> Candidates:
    """The closed form at every candidate speed ``speeds`` (n, K) [rad/s] of every design.

    ``backend``: "numba" (the point solver compiled, parallel over designs x candidates, each
    distinct operating point of the cycle solved once), "numpy" (each design repeated K times,
    each copy at one speed, chunks of ``chunk`` rows; the reference), or "auto": numba from
    :data:`~pstopt.simulate.quasistatic.AUTO_NUMBA_MIN_DESIGN_STEPS` candidate-steps on (the
    compile takes seconds) unless a unit is on the Eq. (19) polynomial (numpy only)."""
    polynomial_units = batch.poly1 is not None or batch.poly2 is not None
    if backend == "auto":
        big = speeds.size * scenario.load.steps >= AUTO_NUMBA_MIN_DESIGN_STEPS
        backend = "numba" if big and not polynomial_units else "numpy"
    if backend == "numba":
        if polynomial_units:
            raise ValueError(
                "the compiled candidates have the Wilson loss model only; use "
                "backend='numpy' for units on the Eq. (19) polynomial"
            )
        return _compiled_candidates(batch, scenario, np.ascontiguousarray(speeds, float))
    if backend != "numpy":
        raise ValueError(f"unknown backend {backend!r}; use 'auto', 'numba' or 'numpy'")
    n, K = speeds.shape
    T = scenario.load.steps
    out = {k: np.empty((n, K, T)) for k in ("fuel", "torque", "max")}
    admissible = np.empty((n, K, T), bool)
    per = max(1, chunk // K)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for s in range(0, n, per):
            rows = np.arange(s, min(s + per, n))
            copies = take(batch, np.repeat(rows, K))
            w = speeds[rows].reshape(-1, 1)
            arrays = design_arrays(copies, scenario, w)
            pts = evaluate_points(arrays, scenario, slice(0, len(copies)))
            shape = (len(rows), K, T)
            out["fuel"][rows] = pts["fuel_rate_kgps"].reshape(shape)
            out["torque"][rows] = pts["engine_torque_nm"].reshape(shape)
            out["max"][rows] = np.broadcast_to(arrays["max_torque"], (len(copies), T)).reshape(
                shape
            )
            admissible[rows] = ~pts["flags"].any(-1).reshape(shape)
    return Candidates(speeds, out["fuel"], out["torque"], out["max"], admissible)


def _compile_candidate_kernel(sources: str):
    """``_candidate_kernel``, cached on disk, keyed by ``sources`` (:mod:`.compiled`)."""

    @numba.njit(parallel=True, error_model="numpy", fastmath=FASTMATH, cache=True)
    def _candidate_kernel(design, drive, engine_args, load, speeds, max_torque):
        """Fuel rate [kg/s], engine torque [N m] and admissibility of every design at every
        candidate speed ``speeds`` (n, K) [rad/s] and step of ``load``
        (:func:`pstopt.simulate.point.evaluate_point`), each (n, K, steps)."""
        sources  # noqa: B018 -- in the closure: keys the on-disk cache (simulate/compiled.py)
        n, K = speeds.shape
        steps = load[0].shape[0]
        fuel = np.empty((n, K, steps))
        torque = np.empty((n, K, steps))
        admissible = np.empty((n, K, steps), np.bool_)
        for job in numba.prange(n * K):
            j = job // K
            c = job % K
            w = speeds[j, c]
            cell = _speed_cell(engine_args[3], w)
            t1, t2 = unit_terms(design[2], j), unit_terms(design[3], j)
            for k in range(steps):
                _, engine_torque, _, _, _, rate, flags = evaluate_point(
                    design, drive, engine_args, load, j, k, w, max_torque[j, c], cell, t1, t2
                )
                fuel[j, c, k] = rate
                torque[j, c, k] = engine_torque
                admissible[j, c, k] = not (flags[0] or flags[1] or flags[2] or flags[3] or flags[4])
        return fuel, torque, admissible

    return _candidate_kernel


_candidate_kernel = _compile_candidate_kernel(
    source_hash(pointsolve, losses, fuel_module, engine_module, point)
)


def _compiled_candidates(batch, scenario, speeds):
    """:func:`evaluate_candidates` by the compiled kernel (Wilson units only), each distinct
    operating point solved once, then spread over the steps."""
    steps, _, spread = distinct_steps(scenario.load)
    max_torque = scenario.max_engine_torque(speeds)
    fuel, torque, admissible = _candidate_kernel(
        *kernel_arguments(design_arrays(batch, scenario), scenario, steps),
        np.ascontiguousarray(speeds, dtype=np.float64),
        np.ascontiguousarray(max_torque, dtype=np.float64),
    )
    T = scenario.load.steps
    return Candidates(
        speeds,
        fuel[:, :, spread],
        torque[:, :, spread],
        np.broadcast_to(max_torque[:, :, None], fuel.shape[:2] + (T,)),
        admissible[:, :, spread],
    )


def with_reserve(
    c: Candidates,
    reserve: float,
    lead_torque_nm: np.ndarray | float = 0.0,
    reserve_curve_nm: np.ndarray | None = None,
) -> Candidates:
    """The candidates dp plans with, keeping a torque reserve: the engine torque plus
    ``lead_torque_nm`` (n, K, T) still to come must stay within ``(1 - reserve)`` of the curve
    ``reserve_curve_nm`` (n, K) (the full-load torque at a drooped speed,
    :func:`reserve_inputs`; never above the curve itself; default T_E,100%(w), Eq. 13), and
    within that curve itself. Each of the two a candidate breaks costs dp
    :data:`RESERVE_PENALTY_KG` per interval: dp keeps the reserve wherever some path can, gives
    up the 15 % before the lead, and where the cycle needs the engine's full torque it still
    gets it (every candidate stays admissible as it was). dp's speed-up torque must stay within
    the limit the candidate keeps (less the lead), else within the full-load curve. Every speed
    is reserved alike, the design's own too (:func:`run_control` then keeps the constant speed
    where it burns less, so dp <= paper). ``reserve = 0``: ``c`` itself."""
    if reserve <= 0.0:
        return c
    curve = c.max_torque_nm
    if reserve_curve_nm is not None:
        curve = np.minimum(curve, np.asarray(reserve_curve_nm)[:, :, None])
    derated = curve * (1.0 - reserve)
    need = c.engine_torque_nm + lead_torque_nm
    with np.errstate(invalid="ignore"):
        keeps, lead_only = need <= derated, need <= curve
    penalty = RESERVE_PENALTY_KG * ((~keeps).astype(float) + (~lead_only))
    limit = np.where(
        keeps,
        derated - lead_torque_nm,
        np.where(lead_only, curve - lead_torque_nm, c.max_torque_nm),
    )
    return replace(c, max_torque_nm=limit, reserve_penalty_kg=penalty)


def work_lead_power_w(load, lead_s: float) -> np.ndarray:
    """Per interval, the largest work-hydraulics power of the intervals starting within
    ``lead_s`` of its start (itself included), shape (T,) [W]: what the engine must be ready
    to carry, since the operator's lever loads the work pump at once. ``lead_s = 0``: the
    interval's own."""
    work = np.asarray(load.work_power_w, float)
    if len(work) == 0:
        return work
    start = np.cumsum(load.dt_s) - load.dt_s
    index = np.arange(len(work))
    last = np.searchsorted(start, start + lead_s + 1e-9, side="right") - 1  # window's end
    # Sparse table: level j holds the maxima over windows of 2^j intervals (clipped at the
    # end); a window of length L is the maximum of two overlapping ones of 2^floor(log2 L).
    length = last - index + 1
    levels = [work]
    while 1 << len(levels) <= length.max():
        half = 1 << (len(levels) - 1)
        below = levels[-1]
        levels.append(np.maximum(below, below[np.minimum(index + half, len(work) - 1)]))
    level = np.floor(np.log2(length)).astype(int)
    table = np.stack(levels)
    return np.maximum(table[level, index], table[level, last - (1 << level) + 1])


def reserve_inputs(c: Candidates, scenario: Scenario, settings: ControlSettings) -> dict:
    """The torque reserve's inputs of :func:`with_reserve` from the settings: the work
    hydraulics' power still to come within ``work_lead_s`` at each candidate speed, as torque
    (n, K, T) [N m], and the full-load curve at the drooped speed w (1 - ``reserve_droop``)
    (n, K) [N m]: below the peak-torque speed the curve falls with the speed, and a governor
    that droops under a load step meets less torque than it planned on (jd-4045-90kw: 340 N m
    at 1000 rpm against 410 N m at 1200 rpm)."""
    load = scenario.load
    ahead = work_lead_power_w(load, settings.work_lead_s) - load.work_power_w  # (T,) >= 0
    lead = ahead[None, None, :] / c.speeds[:, :, None]
    curve = scenario.max_engine_torque(c.speeds * (1.0 - settings.reserve_droop))
    return {"lead_torque_nm": lead, "reserve_curve_nm": curve}


def best_speed_choice(c: Candidates) -> np.ndarray:
    """Index (n, T) of the least-fuel admissible candidate per interval; the design's own speed
    (the last candidate) where none is admissible."""
    masked = np.where(c.admissible, c.fuel_rate_kgps, np.inf)
    choice = masked.argmin(1)
    return np.where(c.admissible.any(1), choice, c.speeds.shape[1] - 1)


def along(values: np.ndarray, choice: np.ndarray) -> np.ndarray:
    """The candidate values (n, K, T) along a choice of candidate per interval (n, T), or the
    candidate speeds (n, K) along it: shape (n, T)."""
    if values.ndim == 2:
        return np.take_along_axis(values, choice, 1)
    return np.take_along_axis(values, choice[:, None, :], 1)[:, 0, :]


def chosen_fuel_kg(
    c: Candidates, choice: np.ndarray, dt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Fuel [kg] of a choice of candidate per interval (no transition cost) and whether every
    interval is admissible."""
    return (along(c.fuel_rate_kgps, choice) * dt).sum(1), along(c.admissible, choice).all(1)


# --- dynamic programming ---------------------------------------------------------------------


def _stage_inputs(c: Candidates, dt: np.ndarray):
    """(n, T, K) stage costs [kg] (fuel, plus the penalties where inadmissible or the reserve
    is not kept), load torques and the speed-up torque limits (non-finite load torques at
    inadmissible points set to 0)."""
    fuel = np.moveaxis(c.fuel_rate_kgps, 1, 2) * dt[None, :, None]
    adm = np.moveaxis(c.admissible, 1, 2)
    fuel = np.where(np.isfinite(fuel), fuel, 0.0)
    cost = np.where(adm, fuel, fuel + INADMISSIBLE_PENALTY_KG)
    if c.reserve_penalty_kg is not None:
        cost = cost + np.where(adm, np.moveaxis(c.reserve_penalty_kg, 1, 2), 0.0)
    torque = np.moveaxis(c.engine_torque_nm, 1, 2)
    torque = np.where(np.isfinite(torque), torque, 0.0)
    return (
        np.ascontiguousarray(cost),
        np.ascontiguousarray(torque),
        np.ascontiguousarray(np.moveaxis(c.max_torque_nm, 1, 2)),
    )


def speed_up_torque(w_from, w_to, dt, inertia):
    """Extra engine torque that supplies the kinetic energy J (w_to^2 - w_from^2) / 2 during an
    interval of ``dt`` at ``w_to`` (negative: slowing down, not credited). [N m]"""
    return inertia * (w_to * w_to - w_from * w_from) / (2.0 * dt * w_to)


#: The engine compiled as dp's kernel is (no fast-math: dp compares path costs).
_DP_ENGINE = make_numba_engine(numba.njit(error_model="numpy"))
_dp_speed_cell, _dp_fuel_rate_at, _dp_friction = (
    _DP_ENGINE.speed_cell,
    _DP_ENGINE.fuel_rate_at,
    _DP_ENGINE.friction_torque,
)


def _compile_dp_kernel(sources: str):
    """``_dp_kernel``, cached on disk, keyed by ``sources`` (:mod:`.compiled`)."""

    @numba.njit(parallel=True, error_model="numpy", cache=True)
    def _dp_kernel(cost, speeds, torque, max_torque, dt, inertia, max_rate, engine_args):
        sources  # noqa: B018 -- in the closure: keys the on-disk cache (simulate/compiled.py)
        has_map, per_joule, k_f, fs, ft, fr, fa, fc = engine_args
        n, steps, K = cost.shape
        choice = np.empty((n, steps), np.int64)
        total = np.empty(n)
        for d in numba.prange(n):
            value = cost[d, 0].copy()
            new = np.empty(K)
            back = np.zeros((steps, K), np.int64)
            for k in range(1, steps):
                h = dt[k]
                for j in range(K):
                    wj = speeds[d, j]
                    cell = _dp_speed_cell(fs, wj)
                    friction = _dp_friction(k_f, wj)
                    base = _dp_fuel_rate_at(
                        has_map, ft, fr, fa, fc, cell, per_joule, friction, wj, torque[d, k, j]
                    )
                    best = np.inf
                    arg = j
                    for i in range(K):
                        wi = speeds[d, i]
                        if abs(wj - wi) > max_rate * h * (1.0 + RATE_SLACK):
                            continue
                        extra = inertia * (wj * wj - wi * wi) / (2.0 * h * wj)
                        c = 0.0
                        if extra > 0.0:
                            t = torque[d, k, j] + extra
                            if t > max_torque[d, k, j]:
                                continue
                            up = _dp_fuel_rate_at(
                                has_map, ft, fr, fa, fc, cell, per_joule, friction, wj, t
                            )
                            c = max(up - base, 0.0) * h
                        v = value[i] + c
                        if v < best:
                            best = v
                            arg = i
                    new[j] = best + cost[d, k, j]
                    back[k, j] = arg
                for j in range(K):
                    value[j] = new[j]
            j = 0
            for i in range(1, K):
                if value[i] < value[j]:
                    j = i
            total[d] = value[j]
            for k in range(steps - 1, -1, -1):
                choice[d, k] = j
                j = back[k, j]
        return choice, total

    return _dp_kernel


_dp_kernel = _compile_dp_kernel(source_hash(fuel_module, engine_module))


def dp_choice(c: Candidates, scenario: Scenario, max_rate_radps2: float):
    """Dynamic programme (compiled): candidate index per interval (n, T) and the path's cost
    (fuel, speed-up fuel and penalties) [kg]."""
    cost, torque, max_torque = _stage_inputs(c, scenario.load.dt_s)
    return _dp_kernel(
        cost,
        np.ascontiguousarray(c.speeds),
        torque,
        max_torque,
        np.ascontiguousarray(scenario.load.dt_s, float),
        float(scenario.engine.inertia_kgm2),
        float(max_rate_radps2),
        engine_arguments(scenario.engine, scenario.fuel_table),
    )


def dp_reference(c: Candidates, scenario: Scenario, max_rate_radps2: float):
    """Numpy reference of :func:`dp_choice`: the same recursion vectorised over designs and
    (from, to) speed pairs, with a Python loop over steps (tests only, not the scoring path)."""
    cost, torque, max_torque = _stage_inputs(c, scenario.load.dt_s)
    n, steps, K = cost.shape
    dt = scenario.load.dt_s
    J = scenario.engine.inertia_kgm2
    rate = lambda w, t: engine_fuel_rate(scenario.engine, w, t, scenario.fuel_table)  # noqa: E731
    wi, wj = c.speeds[:, :, None], c.speeds[:, None, :]  # (n, from, to)
    value = cost[:, 0].copy()
    back = np.zeros((n, steps, K), np.int64)
    for k in range(1, steps):  # the recursion over steps
        h = dt[k]
        extra = speed_up_torque(wi, wj, h, J)
        t_j = torque[:, k][:, None, :]
        up = np.maximum(
            rate(wj + 0 * wi, t_j + np.maximum(extra, 0.0)) - rate(wj + 0 * wi, t_j), 0.0
        )
        trans = np.where(extra > 0.0, up * h, 0.0)
        allowed = (np.abs(wj - wi) <= max_rate_radps2 * h * (1.0 + RATE_SLACK)) & (
            (extra <= 0.0) | (t_j + extra <= max_torque[:, k][:, None, :])
        )
        total = np.where(allowed, value[:, :, None] + trans, np.inf)
        back[:, k] = total.argmin(1)
        value = total.min(1) + cost[:, k]
    j = value.argmin(1)
    best = value[np.arange(n), j]
    choice = np.empty((n, steps), np.int64)
    for k in range(steps - 1, -1, -1):  # backtracking, per step
        choice[:, k] = j
        j = back[np.arange(n), k, j]
    return choice, best


def inertia_fuel_kg(
    schedule: np.ndarray, engine_torque: np.ndarray, scenario: Scenario, credit: bool = False
):
    """Fuel [kg] to speed the engine up along a schedule (n, T) [rad/s] with the load torques
    (n, T) [N m] there (the dp transition cost), and the smallest torque margin to the full-load
    curve with the speed-up torque included (n,) [N m] (>= 0: within it).

    ``credit``: slowing down counts too, its flywheel torque taken off the load (fuel saved,
    down to fuel cut-off): what a forward model of the engine burns along the schedule."""
    dt = scenario.load.dt_s[1:]
    w0, w1 = schedule[:, :-1], schedule[:, 1:]
    extra = speed_up_torque(w0, w1, dt, scenario.engine.inertia_kgm2)
    if not credit:
        extra = np.maximum(extra, 0.0)
    t = engine_torque[:, 1:]
    rate = lambda t: engine_fuel_rate(scenario.engine, w1, t, scenario.fuel_table)  # noqa: E731
    change = rate(t + extra) - rate(t)
    fuel = np.where(extra != 0.0, change if credit else np.maximum(change, 0.0), 0.0) * dt
    margin = scenario.max_engine_torque(w1) - (t + extra)
    return fuel.sum(1), np.where(extra > 0.0, margin, np.inf).min(1, initial=np.inf)


# --- results -----------------------------------------------------------------------------------


@dataclass
class ControlRun:
    """A batch scored under a strategy: the results, the engine-speed schedule (n, T)
    [rad/s], and the strategy."""

    results: pd.DataFrame
    engine_speed_radps: np.ndarray
    control: str


def _scored(batch, scenario, schedule, chunk=256, backend="auto"):
    """Per-design results at an engine-speed schedule (n, T) [rad/s] and the engine torque
    there (n, T): the compiled kernel (Wilson units; ``auto`` above
    :data:`~pstopt.simulate.quasistatic.AUTO_NUMBA_MIN_DESIGN_STEPS`) or the numpy path."""
    from pstopt.simulate.quasistatic import AUTO_NUMBA_MIN_DESIGN_STEPS, PEAK_EFFICIENCY_MIN_POWER_W

    dt = scenario.load.dt_s
    polynomial_units = batch.poly1 is not None or batch.poly2 is not None
    if backend == "auto":
        big = len(batch) * scenario.load.steps >= AUTO_NUMBA_MIN_DESIGN_STEPS
        backend = "numba" if big and not polynomial_units else "numpy"
    if backend == "numba" and not polynomial_units:
        from pstopt.simulate.kernel import run_kernel

        sums, first, maxima, torque = run_kernel(
            design_arrays(batch, scenario, schedule), scenario, PEAK_EFFICIENCY_MIN_POWER_W
        )
        return results_frame(batch, scenario, sums, first, maxima), torque
    parts, torques = [], []
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for s in range(0, len(batch), chunk):
            rows = slice(s, s + chunk)
            pts = evaluate_points(
                design_arrays(take(batch, np.arange(len(batch))[rows]), scenario, schedule[rows]),
                scenario,
                slice(0, None),
            )
            parts.append(reduce_points(pts, dt))
            torques.append(pts["engine_torque_nm"])
    sums, first, maxima = (np.concatenate(x) for x in zip(*parts))
    return results_frame(batch, scenario, sums, first, maxima), np.concatenate(torques)


def _column(name: str) -> str:
    return "fuel_kg_" + name.replace("-", "_")


def control_gap(results: pd.DataFrame) -> pd.Series:
    """Paper over best-speed fuel per design, ``fuel_kg_paper / fuel_kg_best_speed`` (>= 1; NaN
    where either is missing or infeasible): the share of a design's fuel that is control."""
    if "fuel_kg_paper" not in results or "fuel_kg_best_speed" not in results:
        return pd.Series(np.nan, index=results.index)
    return results["fuel_kg_paper"] / results["fuel_kg_best_speed"]


def with_control_columns(
    results: pd.DataFrame, fuel_kg: dict[str, np.ndarray], feasible: dict[str, np.ndarray]
) -> pd.DataFrame:
    """``results`` with ``fuel_kg_<strategy>`` (NaN where infeasible under it) for each
    strategy of ``fuel_kg`` and :func:`control_gap`."""
    out = results.copy()
    for name, fuel in fuel_kg.items():
        out[_column(name)] = np.where(feasible[name], fuel, np.nan)
    out["control_gap"] = control_gap(out)
    return out


def run_control(
    batch: DesignBatch,
    scenario: Scenario,
    control: str = "best-speed",
    *,
    speeds: np.ndarray | None = None,
    settings: ControlSettings | None = None,
    chunk: int = 256,
    backend: str = "auto",
) -> ControlRun:
    """Score a batch under an engine-speed control strategy (see the module docstring).

    Parameters
    ----------
    control : {"paper", "best-speed", "dp"}
    speeds : array, optional
        The candidate speed grid [rad/s] (default: :func:`speed_grid` at the settings'
        ``speed_step_rpm``); each design's own speed is added to it.
    settings : ControlSettings, optional
        Default: the embedded catalogue's ``control.toml``.
    backend : {"auto", "numba", "numpy"}
        How the candidates are solved (:func:`evaluate_candidates`); the schedule is then
        scored by the numpy path (:func:`~pstopt.simulate.quasistatic.evaluate_points`).
    """
    if control not in CONTROLS:
        raise ValueError(f"unknown control {control!r}; use one of {', '.join(CONTROLS)}")
    settings = settings or ControlSettings.of()
    load = scenario.load
    n, T = len(batch), load.steps
    if control == "paper":
        res = simulate_batch(batch, scenario, backend=backend)
        schedule = np.repeat(batch.engine_speed_radps[:, None], T, 1)
        res["fuel_kg_flywheel"] = res["fuel_kg"]
        res = with_control_columns(
            res, {"paper": res["fuel_kg"].to_numpy()}, {"paper": res["feasible"].to_numpy()}
        )
        res.insert(2, "control", control)
        res["mean_engine_speed_rpm"] = batch.engine_speed_radps / RPM_TO_RADPS
        return ControlRun(res, schedule, control)
    grid = speed_grid(scenario.engine, settings.speed_step_rpm) if speeds is None else speeds
    raw = evaluate_candidates(batch, scenario, candidate_speeds(batch, grid), chunk, backend)
    dt = load.dt_s
    own = np.full((n, T), raw.speeds.shape[1] - 1)
    best = best_speed_choice(raw)  # the bound: every admissible speed, no reserve
    fuel = {"paper": chosen_fuel_kg(raw, own, dt), "best-speed": chosen_fuel_kg(raw, best, dt)}
    choice = best
    if control == "dp":  # a controller's plan: with the torque reserve
        planned = with_reserve(
            raw, settings.full_load_reserve, **reserve_inputs(raw, scenario, settings)
        )
        choice, _ = dp_choice(planned, scenario, settings.max_speed_rate_rpm_per_s * RPM_TO_RADPS)
        # the constant speed stays a path dp may take: where the design is feasible at it and
        # it burns less than the plan (the reserve can cost fuel), dp holds it, so dp <= paper
        plan_fuel = (
            chosen_fuel_kg(raw, choice, dt)[0]
            + inertia_fuel_kg(
                along(raw.speeds, choice),
                np.nan_to_num(along(raw.engine_torque_nm, choice)),
                scenario,
            )[0]
        )
        paper_fuel, paper_ok = fuel["paper"]
        hold = paper_ok & ~(plan_fuel <= paper_fuel)
        choice = np.where(hold[:, None], own, choice)
    schedule = along(raw.speeds, choice)
    res, torque = _scored(batch, scenario, schedule, chunk, backend)
    # the schedule's fuel with the engine's flywheel counted both ways (what the dynamic
    # model burns along it; dp's own transition cost credits slowing down nothing)
    res["fuel_kg_flywheel"] = (
        res["fuel_kg"] + inertia_fuel_kg(schedule, torque, scenario, credit=True)[0]
    )
    if control == "dp":
        extra, _ = inertia_fuel_kg(schedule, torque, scenario)
        res["fuel_kg"] = res["fuel_kg"] + extra
        res["fuel_l"], res["fuel_l_per_h"] = fuel_columns(
            res["fuel_kg"].to_numpy(), scenario.engine, dt.sum()
        )
        res["inertia_fuel_kg"] = extra
        fuel["dp"] = (res["fuel_kg"].to_numpy(), res["feasible"].to_numpy())
    res = with_control_columns(
        res, {k: v[0] for k, v in fuel.items()}, {k: v[1] for k, v in fuel.items()}
    )
    res.insert(2, "control", control)
    res["mean_engine_speed_rpm"] = (schedule * dt).sum(1) / dt.sum() / RPM_TO_RADPS
    return ControlRun(res, schedule, control)


def simulate_control(
    batch: DesignBatch,
    scenario: Scenario,
    control: str = "best-speed",
    *,
    speeds: np.ndarray | None = None,
    settings: ControlSettings | None = None,
    backend: str = "auto",
) -> pd.DataFrame:
    """The results of :func:`run_control` (its ``engine_speed_radps`` is the schedule)."""
    return run_control(
        batch, scenario, control, speeds=speeds, settings=settings, backend=backend
    ).results


def resolution_cost(
    batch: DesignBatch, scenario: Scenario, settings: ControlSettings | None = None
) -> pd.DataFrame:
    """Best-speed fuel on the settings' grid against the finer grid: per design ``fuel_kg``
    (grid), ``fuel_kg_fine`` and ``relative`` (grid over fine, minus 1; NaN where infeasible)."""
    settings = settings or ControlSettings.of()
    out = {}
    for key, step in (
        ("fuel_kg", settings.speed_step_rpm),
        ("fuel_kg_fine", settings.fine_speed_step_rpm),
    ):
        cand = evaluate_candidates(
            batch, scenario, candidate_speeds(batch, speed_grid(scenario.engine, step))
        )
        fuel, ok = chosen_fuel_kg(cand, best_speed_choice(cand), scenario.load.dt_s)
        out[key] = np.where(ok, fuel, np.nan)
    df = pd.DataFrame({"name": list(batch.names), **out})
    df["relative"] = df["fuel_kg"] / df["fuel_kg_fine"] - 1.0
    return df


def control_trace(
    batch: DesignBatch, scenario: Scenario, schedule: np.ndarray, index: int = 0
) -> pd.DataFrame:
    """Per-step trace of one design at its engine-speed schedule (n, T) [rad/s]: the columns of
    :func:`pstopt.simulate.quasistatic.trace`, ``engine_speed_rpm`` from the schedule."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return trace(batch, scenario, index, schedule)
