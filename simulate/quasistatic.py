"""The scoring engine: quasi-static (backward) drive-cycle simulation of a batch of designs.

For each design and each interval of the cycle, the wheel demand (Eq. 24) is carried back
through the gears (Eqs. 20-23, mesh efficiency in the direction of power flow) and the
hydrostatic circuit (flow continuity with leakage, dp from the torque balance, Eqs. 15-16 in
steady state) to the engine at the design's constant speed. The operating point has a closed
form (:mod:`pstopt.simulate.pointsolve`); this module runs it over ``(designs, steps)`` arrays,
chunked over designs (the numpy reference), or through the compiled kernel
(:mod:`pstopt.simulate.kernel`), and sums energies, losses and feasibility per design.

Rotating parts: the units' rotating groups, the planetary members carrying them and the
gearbox input change speed with the vehicle. With the engine speed held, a part turning at
n = a n_E + b n_O takes J b^2 dn_O/dt of torque from the output shaft and J a b dn_O/dt from
the engine shaft (negative: it gives to it) (:meth:`pstopt.domain.DesignBatch.reflected_inertias`;
the dynamic model's mass matrix). The inertias are the units' (``units.csv``, in the batch) and
the vehicle's shafts, members and wheels (its file's ``[inertias]``, in :class:`Driveline`): the
ones the dynamic model spins. Both torques enter every point (the output shaft's past no gearbox mesh); their
net energy is ``rotating_energy_kj`` (zero over a cycle in one gear from rest to rest; the
speed steps at shifts leave a remainder, as the clutch's impulse does in the dynamic model).

Braking: the transmission brakes first, into the engine's drag (and its work-hydraulics load);
the service brakes take the rest (``brake_energy_kj``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, partial

import numpy as np
import pandas as pd

from pstopt.domain import DesignBatch, DrivelineInertias, Engine, Vehicle
from pstopt.errors import InputError, Problem
from pstopt.simulate.cycles import RoadLoad, road_load, work_energy_kj
from pstopt.simulate import polynomial
from pstopt.simulate import engine as engine_model
from pstopt.simulate.fuel import FuelTable, engine_fuel_table
from pstopt.simulate.losses import wilson_local, wilson_terms
from pstopt.simulate.pointsolve import LOSS_NAMES, make_point_solver
from pstopt.simulate.results import (
    PEAK_EFFICIENCY_MIN_POWER_W,
    CycleTotals,
    instant_efficiency,
    reasons_text,
)
from pstopt.simulate.results import results_frame as build_results
from pstopt.units import BAR_TO_PA, RPM_TO_RADPS


def _numpy_local_losses(params, speed, dp_guess, x_guess):
    """Wilson part (exact) plus, for polynomial units, the Eq. (19) part linearised at the guess."""
    terms, poly, degree = params
    base = wilson_local(terms, speed)
    if poly is None:
        return base
    extra = polynomial.local_coefficients(poly, degree, speed, dp_guess, x_guess)
    return tuple(a + b for a, b in zip(base, extra))


solve_point_numpy = make_point_solver(np.where, np.sqrt, _numpy_local_losses)

#: Fixed-point iteration of the polynomial loss model: stop when dp moves less than this. [Pa]
POLY_DP_TOLERANCE_PA = 1.0
#: ... or after this many linearisations (points still moving are flagged saturated).
POLY_MAX_ITERATIONS = 40

#: Feasibility reasons, in the order of the kernel's flag columns.
REASONS = (
    "dp_above_max",
    "unit1_overspeed",
    "unit2_overspeed",
    "engine_torque_above_curve",
    "displacement_saturated",
)
REASON_TEXT = {
    "dp_above_max": "dp above max_dp_bar",
    "unit1_overspeed": "Unit 1 over its max_speed_rpm",
    "unit2_overspeed": "Unit 2 over its max_speed_rpm",
    "engine_torque_above_curve": "engine torque above its full-load curve",
    "displacement_saturated": "displacement saturated: the cycle cannot be followed",
}
#: Per-design energy sums, in the order of the kernel's sum columns. [J] (fuel: [kg])
SUMS = (
    ("engine_pos", "engine_neg", "wheel_pos", "wheel_neg", "brake", "fuel_kg")
    + LOSS_NAMES
    + (
        "ring_reversed_s",  # time a PST spends beyond its full mechanical point (recirculating)
        "rotating",
    )
)  # energy into the transmission's rotating parts (net)


@dataclass(frozen=True)
class Driveline:
    """The vehicle's driveline as both models simulate it: the mesh efficiencies (the paper's
    Table 1 values) [-] and the lumped inertias of the shafts, planetary members and wheels
    (the vehicle file's ``[inertias]``) [kg m^2]."""

    gearbox: float
    axle: float
    planetary: float
    split_gear_1: float
    split_gear_2: float
    inertias: DrivelineInertias

    @classmethod
    def of(cls, vehicle: Vehicle) -> Driveline:
        e = vehicle.efficiency
        return cls(e.gearbox, e.axle, e.planetary, e.split_gear_1, e.split_gear_2, vehicle.inertias)

    def as_tuple(self) -> tuple[float, ...]:
        return (self.gearbox, self.axle, self.planetary, self.split_gear_1, self.split_gear_2)


@dataclass(frozen=True)
class Scenario:
    """What a batch is simulated on: the cycle's wheel demand, vehicle limits and the engine."""

    load: RoadLoad
    max_dp_pa: float
    driveline: Driveline
    engine: Engine
    cycle_name: str = "cycle"

    @classmethod
    def build(
        cls, cycle: pd.DataFrame, vehicle: Vehicle, engine: Engine, cycle_name: str = "cycle"
    ) -> Scenario:
        return cls(
            road_load(cycle, vehicle), vehicle.max_dp_pa, Driveline.of(vehicle), engine, cycle_name
        )

    def max_engine_torque(self, engine_speed_radps: np.ndarray) -> np.ndarray:
        """Full-load torque T_E,100% at the given speeds (Eq. 13 at full throttle). [N m]"""
        return engine_model.full_load_torque(self.engine, engine_speed_radps)

    def friction_torque(self, engine_speed_radps: np.ndarray) -> np.ndarray:
        """Engine friction torque T_f = k_f n_E, Eq. (14). [N m]"""
        return engine_model.friction_torque(self.engine, engine_speed_radps)

    @cached_property
    def fuel_table(self) -> FuelTable | None:
        """The engine's fuel map as arrays (:mod:`pstopt.simulate.fuel`); None: Willans line."""
        return engine_fuel_table(self.engine)


def design_arrays(
    batch: DesignBatch, scenario: Scenario, engine_speed_radps: np.ndarray | None = None
) -> dict:
    """Per-design arrays the solver needs, derived once per batch (``(n, G, ...)`` per gear).

    ``engine_speed_radps``, shape ``(n, T)`` or ``(n, 1)``, overrides the designs' constant
    engine speed (an engine-speed schedule, :mod:`pstopt.simulate.control`); full-load and
    friction torque are then evaluated at it. [rad/s] (numpy path only: the kernel has the
    constant speed.)
    """
    w_e = (
        batch.engine_speed_radps
        if engine_speed_radps is None
        else np.asarray(engine_speed_radps, float)
    )
    eta = scenario.driveline
    split = np.array([eta.split_gear_1, eta.split_gear_2])
    return dict(
        d1=batch.displacement1_m3rad,
        d2=batch.displacement2_m3rad,
        terms1=wilson_terms(batch.displacement1_m3rad, batch.loss1),
        terms2=wilson_terms(batch.displacement2_m3rad, batch.loss2),
        gear_ratios=batch.gear_ratios,
        axle=batch.axle_ratio,
        coefficients=batch.speed_coefficients,
        eta_link=np.where(batch.link_gear, split, 1.0),
        eta_planet=eta.planetary ** batch.planetaries.astype(float),
        w_e=w_e,
        max1=batch.max_speed1_radps,
        max2=batch.max_speed2_radps,
        poly1=batch.poly1,
        poly2=batch.poly2,
        poly_degree=batch.poly_degree,
        max_torque=scenario.max_engine_torque(w_e),
        friction=scenario.friction_torque(w_e),
        **spin_inertias(batch, scenario.driveline),
    )


def spin_inertias(batch: DesignBatch, driveline: Driveline) -> dict:
    """The torques that spin the rotating parts up, per unit of wheel acceleration, ``(n, G)``:
    at the output shaft ``inertia_shaft`` = J_OO i_g i_axle and at the engine shaft
    ``inertia_engine`` = J_EO i_g i_axle (:meth:`~pstopt.domain.DesignBatch.reflected_inertias`,
    with the driveline's shaft and member inertias). [kg m^2]"""
    total = batch.gear_ratios * batch.axle_ratio[:, None]
    oo, eo = batch.reflected_inertias(driveline.inertias)
    return dict(inertia_shaft=oo * total, inertia_engine=eo * total)


def _solve_settled(solve, iterate: bool):
    """``solve(dp, beta1, beta2)`` from a zero guess; with ``iterate`` (an Eq. (19) polynomial
    loss model: its local form holds near the guess) again from the last pressure [Pa] and
    displacement fractions until the pressure moves by at most :data:`POLY_DP_TOLERANCE_PA`
    (at most :data:`POLY_MAX_ITERATIONS` solves). Returns the last solution and, per point,
    whether it settled (True without ``iterate``)."""
    guess = (0.0, 0.0, 0.0)
    settled = True
    for _ in range(POLY_MAX_ITERATIONS if iterate else 1):
        out = solve(*guess)
        if not iterate:  # Wilson: the local form is exact, one solve is the answer
            break
        settled = np.abs(out[0] - guess[0]) <= POLY_DP_TOLERANCE_PA
        guess = (out[0], np.abs(out[1]), np.abs(out[2]))
        if settled.all():
            break
    return out, settled


def evaluate_points(arrays: dict, scenario: Scenario, rows: slice) -> dict:
    """Operating points of designs ``rows`` at every step, as ``(n, T)`` arrays (numpy path).

    The engine speed is ``arrays["w_e"]``: per design, or per design and step where
    :func:`design_arrays` was given a schedule."""
    a = {k: (v[rows] if np.ndim(v) else v) for k, v in arrays.items() if v is not None}
    # designs down, steps across; (n, T) arrays (an engine-speed schedule) are taken as they are
    col = lambda v: np.asarray(v) if np.ndim(v) == 2 else np.asarray(v)[:, None]  # noqa: E731
    load = scenario.load
    gear = load.gear_index
    # The rotating parts (units, planetary members, gearbox input) change speed with the
    # output shaft: the torque that does it adds to the wheel demand and, where a part also
    # turns with the engine (a b != 0), to the engine's load (negative: the part gives its
    # energy to the engine shaft). Engine-speed schedules (:mod:`pstopt.simulate.control`)
    # leave out the engine's own acceleration.
    accel = load.wheel_accel_radps2[None, :]
    spin_shaft = a["inertia_shaft"][:, gear] * accel
    spin_engine = a["inertia_engine"][:, gear] * accel
    demand = load.wheel_torque_nm[None, :]
    ratio = a["gear_ratios"][:, gear] * col(a["axle"])
    k = a["coefficients"][:, gear]  # (n, T, 4)
    link = a["eta_link"][:, gear]
    planet = a["eta_planet"][:, gear]
    eta = scenario.driveline
    degree = arrays["poly_degree"]
    poly = [a[k][:, None] if k in a else None for k in ("poly1", "poly2")]
    loss1 = (tuple(col(a["terms1"][:, k]) for k in range(5)), poly[0], degree)
    loss2 = (tuple(col(a["terms2"][:, k]) for k in range(5)), poly[1], degree)
    # The work hydraulics (the cycle's work_power_kw) load the engine on top of the drive; in
    # braking the engine absorbs up to its drag plus that load.
    extra_torque = load.work_power_w[None, :] / col(a["w_e"]) + spin_engine
    out, settled = _solve_settled(
        partial(
            solve_point_numpy,
            demand,
            load.wheel_speed_radps[None, :],
            ratio,
            col(a["w_e"]),
            k[..., 0],
            k[..., 1],
            k[..., 2],
            k[..., 3],
            col(a["d1"]),
            col(a["d2"]),
            loss1,
            loss2,
            link[..., 0],
            link[..., 1],
            planet[..., 0],
            planet[..., 1],
            eta.gearbox,
            eta.axle,
            col(a["friction"]) + extra_torque,
            spin_shaft,
        ),
        poly[0] is not None or poly[1] is not None,
    )
    (p, beta1, beta2, w1, w2, t1, t2, engine_torque, delivered, *losses, valid, ring_reversed) = out
    engine_torque = engine_torque + extra_torque
    valid = valid & settled
    engine_power = engine_torque * col(a["w_e"])
    rate = engine_model.engine_fuel_rate(
        scenario.engine, col(a["w_e"]), engine_torque, scenario.fuel_table
    )  # its map, else Willans
    moving = load.moving[None, :]
    flags = np.stack(
        np.broadcast_arrays(
            p > scenario.max_dp_pa,
            np.abs(w1) > col(a["max1"]),
            np.abs(w2) > col(a["max2"]),
            engine_torque > col(a["max_torque"]),
            ~valid & moving,
        ),
        axis=-1,
    )
    return dict(
        dp_pa=p,
        beta1=beta1,
        beta2=beta2,
        speed1_radps=w1,
        speed2_radps=w2,
        unit1_torque_nm=t1,
        unit2_torque_nm=t2,
        engine_torque_nm=engine_torque,
        engine_power_w=engine_power,
        wheel_power_w=delivered * load.wheel_speed_radps,
        brake_power_w=(delivered - demand) * load.wheel_speed_radps,
        spin_power_w=spin_shaft * ratio * load.wheel_speed_radps + spin_engine * col(a["w_e"]),
        work_power_w=np.broadcast_to(load.work_power_w[None, :], p.shape),
        fuel_rate_kgps=rate,
        engine_load_fraction=engine_torque / col(a["max_torque"]),
        losses_w=np.stack(losses, axis=-1),
        ring_reversed=ring_reversed & moving,
        flags=flags,
    )


def reduce_points(points: dict, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-design sums (:data:`SUMS`), first flagged step per reason (-1: never), and maxima."""
    pe, pw, pb = points["engine_power_w"], points["wheel_power_w"], points["brake_power_w"]
    road = pw - pb
    sums = np.column_stack(
        [
            (np.maximum(pe, 0.0) * dt).sum(1),
            (np.minimum(pe, 0.0) * dt).sum(1),
            (np.maximum(road, 0.0) * dt).sum(1),
            (np.minimum(road, 0.0) * dt).sum(1),
            (pb * dt).sum(1),
            (points["fuel_rate_kgps"] * dt).sum(1),
            *(points["losses_w"] * dt[None, :, None]).sum(1).T,
            (points["ring_reversed"] * dt).sum(1),
            (points["spin_power_w"] * dt).sum(1),
        ]
    )
    flags = points["flags"]
    first = np.where(flags.any(1), flags.argmax(1), -1)
    efficiency = instant_efficiency(
        pw, pe, points["work_power_w"] + points["spin_power_w"], otherwise=0.0
    )
    maxima = np.column_stack(
        [
            points["dp_pa"].max(1),
            np.abs(points["speed1_radps"]).max(1),
            np.abs(points["speed2_radps"]).max(1),
            efficiency.max(1),
            points["engine_load_fraction"].max(1),
        ]
    )
    return sums, first, maxima


#: Below this many design-steps the numpy path beats the kernel's one-off compile time.
AUTO_NUMBA_MIN_DESIGN_STEPS = 2_000_000


def simulate_batch(
    batch: DesignBatch,
    scenario: Scenario,
    *,
    backend: str = "auto",
    chunk: int = 256,
    names: list[str] | None = None,
) -> pd.DataFrame:
    """Score a batch of designs on one cycle; one result row per design.

    Parameters
    ----------
    batch : DesignBatch
        The designs, as arrays.
    scenario : Scenario
        Cycle demand, vehicle limits and engine (:meth:`Scenario.build`).
    backend : {"auto", "numba", "numpy"}
        The compiled kernel (parallel over designs), the chunked numpy reference, or "auto":
        the kernel for batches above :data:`AUTO_NUMBA_MIN_DESIGN_STEPS`.
    chunk : int
        Designs per numpy chunk (memory: about 200 bytes x steps x chunk).

    Returns
    -------
    pandas.DataFrame
        The columns of :data:`pstopt.simulate.results.RESULT_COLUMNS` (name, unit, meaning), built
        by :func:`pstopt.simulate.results.results_frame`:
        ``engine_energy_kj`` (E_CE, positive part of engine brake energy), ``wheel_energy_kj``
        (E_CW, net), ``wheel_energy_pos_kj``, ``wheel_energy_neg_kj``, ``efficiency`` (Eq. 26,
        fraction, without the work hydraulics' ``work_energy_kj``), ``brake_energy_kj``,
        ``fuel_kg`` (from the engine's fuel map where it has one, else its Willans line:
        :mod:`pstopt.simulate.fuel`), ``fuel_l`` (by the engine's fuel density),
        ``fuel_l_per_h`` (mean over the cycle's duration), ``loss_<part>_kj``,
        ``rotating_energy_kj`` (net energy into the rotating parts), ``max_dp_bar``,
        ``max_speed1_rpm``, ``max_speed2_rpm``, ``feasible``, ``reasons`` (list of text).
    """
    gears_used = int(scenario.load.gear_index.max()) + 1
    if gears_used > batch.gear_ratios.shape[1] or scenario.load.gear_index.min() < 0:
        raise InputError(
            Problem(
                scenario.cycle_name,
                None,
                "gear",
                f"the cycle uses gears 1..{gears_used} but the designs have "
                f"{batch.gear_ratios.shape[1]}",
                gears_used,
            )
        )
    arrays = design_arrays(batch, scenario)
    dt = scenario.load.dt_s
    polynomial_units = batch.poly1 is not None or batch.poly2 is not None
    if backend == "auto":
        big = len(batch) * scenario.load.steps >= AUTO_NUMBA_MIN_DESIGN_STEPS
        backend = "numba" if big and not polynomial_units else "numpy"
    if backend == "numba" and polynomial_units:
        raise ValueError(
            "the compiled kernel has the Wilson loss model only; use backend='numpy' "
            "for units on the Eq. (19) polynomial"
        )
    if backend == "numba":
        from pstopt.simulate.kernel import run_kernel

        sums, first, maxima, _ = run_kernel(arrays, scenario, PEAK_EFFICIENCY_MIN_POWER_W)
    elif backend == "numpy":
        parts = [
            reduce_points(evaluate_points(arrays, scenario, slice(s, s + chunk)), dt)
            for s in range(0, len(batch), chunk)
        ]
        sums, first, maxima = (np.concatenate(x) for x in zip(*parts))
    else:
        raise ValueError(f"unknown backend {backend!r}; use 'auto', 'numba' or 'numpy'")
    return results_frame(batch, scenario, sums, first, maxima)


def results_frame(batch, scenario, sums, first, maxima) -> pd.DataFrame:
    """The per-design results table (:func:`pstopt.simulate.results.results_frame`) from the
    reduced sums (:data:`SUMS`), first flagged steps and maxima of :func:`reduce_points` or the
    kernel."""
    s = {name: sums[:, k] for k, name in enumerate(SUMS)}
    totals = CycleTotals(
        engine_pos_j=s["engine_pos"],
        engine_neg_j=s["engine_neg"],
        wheel_pos_j=s["wheel_pos"],
        wheel_neg_j=s["wheel_neg"],
        brake_j=s["brake"],
        fuel_kg=s["fuel_kg"],
        work_j=1e3 * work_energy_kj(scenario.load),
        losses_j={name: s[name] for name in LOSS_NAMES},
        ring_reversed_s=s["ring_reversed_s"],
        rotating_j=s["rotating"],
        max_dp_pa=maxima[:, 0],
        max_speed1_radps=maxima[:, 1],
        max_speed2_radps=maxima[:, 2],
        peak_efficiency=maxima[:, 3],
        max_engine_load=maxima[:, 4],
    )
    reasons = reasons_text(first, scenario.load.time_s, REASON_TEXT, REASONS)
    return build_results(
        batch.names,
        batch.architecture,
        totals,
        reasons,
        scenario.engine,
        float(scenario.load.dt_s.sum()),
    )


def trace(
    batch: DesignBatch,
    scenario: Scenario,
    index: int = 0,
    engine_speed_radps: np.ndarray | None = None,
) -> pd.DataFrame:
    """Per-step time trace of one design of a batch (the quasi-static speed equals the command),
    at the designs' constant engine speed or at a schedule ``engine_speed_radps`` (n, T) [rad/s]
    (:mod:`pstopt.simulate.control`).

    Columns: ``time_s, speed_cmd_kmh, speed_kmh, gear, beta1, beta2, dp_bar, engine_speed_rpm,
    engine_power_kw, wheel_power_kw, unit2_torque_nm, efficiency`` (instantaneous, Eq. 25),
    ``engine_torque_nm`` (brake torque; negative where the transmission drives the engine),
    ``fuel_rate_g_per_h`` (the engine's fuel map, else its Willans line) and
    ``unit1_speed_rpm, unit2_speed_rpm`` (the units' shaft speeds w_i = a_i w_E + b_i w_O of
    the speed coefficients, :mod:`pstopt.kinematics`; signed: the overspeed check compares
    their magnitude with the units' ``max_speed_rpm``). [rpm]
    """
    arrays = design_arrays(batch, scenario, engine_speed_radps)
    pts = {k: v[0] for k, v in evaluate_points(arrays, scenario, slice(index, index + 1)).items()}
    load = scenario.load
    speed = np.broadcast_to(np.asarray(arrays["w_e"])[index], (load.steps,))
    pe = pts["engine_power_w"]
    pw = pts["wheel_power_w"] - pts["brake_power_w"]
    return pd.DataFrame(
        {
            "time_s": load.time_s,
            "speed_cmd_kmh": load.speed_cmd_kmh,
            "speed_kmh": load.speed_cmd_kmh,
            "gear": load.gear_index + 1,
            "beta1": pts["beta1"],
            "beta2": pts["beta2"],
            "dp_bar": pts["dp_pa"] / BAR_TO_PA,
            "engine_speed_rpm": speed / RPM_TO_RADPS,
            "engine_power_kw": pe / 1e3,
            "wheel_power_kw": pw / 1e3,
            "unit2_torque_nm": pts["unit2_torque_nm"],
            "efficiency": instant_efficiency(pw, pe, pts["work_power_w"] + pts["spin_power_w"]),
            "engine_torque_nm": pts["engine_torque_nm"],
            "fuel_rate_g_per_h": pts["fuel_rate_kgps"] * 3.6e6,
            "unit1_speed_rpm": pts["speed1_radps"] / RPM_TO_RADPS,
            "unit2_speed_rpm": pts["speed2_radps"] / RPM_TO_RADPS,
        }
    )
