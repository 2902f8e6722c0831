"""One design at one operating point, compiled once: the closed form (:mod:`.pointsolve`), the
work hydraulics, the torques that spin the rotating parts, the fuel (:mod:`.engine`) and the
five limits. The scoring kernel (:mod:`.kernel`: cycle sums, first flags, maxima) and the
control candidates (:mod:`.control`: fuel and torque per candidate speed) call it; only their
reductions differ. Also what both take: the arguments marshalled once
(:func:`kernel_arguments`) and the cycle's distinct operating points (:func:`distinct_steps`).

The numpy reference of the same evaluation is :func:`pstopt.simulate.quasistatic.evaluate_points`
(vectorised over designs and steps, the polynomial loss model too), which tests check this
against.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pstopt.simulate.engine import engine_arguments, make_numba_engine
from pstopt.simulate.losses import wilson_local
from pstopt.simulate.pointsolve import make_point_relations

#: The limit flags :func:`evaluate_point` returns (dp above max, Unit 1 and Unit 2 overspeed,
#: engine torque above its full-load curve, displacement saturated while moving), in the order
#: of ``quasistatic.REASONS``.
N_LIMITS = 5

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}  # not nnan/ninf: guards use inf
jit_fast = numba.njit(error_model="numpy", fastmath=FASTMATH)
#: The evaluator and the reductions inlined into the kernels (numba IR): a call would pass
#: some thirty arrays, each with its reference count, per point (about 0.7 us a point).
jit_inline = numba.njit(error_model="numpy", fastmath=FASTMATH, inline="always")


@numba.njit(inline="always")
def _where(cond, a, b):
    return a if cond else b


#: The closed form's relations (:func:`~pstopt.simulate.pointsolve.make_point_relations`),
#: compiled; :mod:`.profile` times them one by one.
#: The two calls of the closed form (``solve_point``, with the relations and the driving
#: balance inlined, and ``solve_balance`` for braking) with every fast-math flag, nnan and ninf
#: too: inside them no value is NaN or infinite (the guards are 1e300 and 1e-300, finite; the
#: kernels' own inf, the maxima's start and control's infeasible fuel, stay outside). Measured
#: 7 % of the kernel's time on one thread (153-160 -> 143-149 ns per point, back to back),
#: its sums equal to 6e-15 of each column's scale.
jit_point = numba.njit(error_model="numpy", fastmath=True)
RELATIONS = make_point_relations(
    _where, math.sqrt, jit_inline(wilson_local), jit=jit_point, branching=True, inline=jit_inline
)
solve_point = RELATIONS.solve_point
#: Inlined: a call would pass the fuel map's four arrays, each with its reference count, per
#: point.
ENGINE = make_numba_engine(jit_inline)
_fuel_rate_at = ENGINE.fuel_rate_at
_friction_torque = ENGINE.friction_torque


@jit_inline
def unit_terms(terms, j):
    """Design ``j``'s Wilson terms of one unit (a row of ``design[2]`` or ``design[3]``,
    :func:`~pstopt.simulate.losses.wilson_terms`) as a tuple, taken once per design, not per
    point."""
    return (terms[j, 0], terms[j, 1], terms[j, 2], terms[j, 3], terms[j, 4])


@jit_inline
def point_inputs(design, drive, engine, load, j, k, w):
    """What ``solve_point`` takes for design ``j`` at step ``k`` of ``load`` with the engine at
    ``w`` [rad/s], but the units' loss terms and the three guesses, and what the engine adds,
    as one flat tuple of scalars (:data:`INPUTS` names them): wheel torque [N m], wheel speed
    [rad/s], i_g i_axle [-], w_E [rad/s], a1, b1, a2, b2 [-], D1, D2 [m^3/rad], the link and
    planetary efficiencies [-], eta_gear, eta_axle [-], the engine's drag T_f + extra [N m],
    the spin torque at the output shaft J_OO dw/dt [N m], the engine's friction T_f (Eq. 14)
    [N m], the extra torque the work hydraulics and the spin at the engine shaft add to its
    load, P_work / w + J_EO dw/dt [N m], and that spin torque J_EO dw/dt [N m]."""
    # The tuples are indexed, not unpacked: each unpacked array would take a reference count
    # at every point. design: d1 0, d2 1, terms 2-3, gear ratios 4, axle 5, speed
    # coefficients 6, link and planetary efficiencies 7-8, max speeds 9-10, spin inertias
    # 11-12; load: wheel torque 0, wheel speed 1, gear 2, moving 3, work power 4, accel 5.
    # (Flat, of scalars: numba's parallel array analysis fails on nested tuples here.)
    g = load[2][k]
    friction = _friction_torque(engine[2], w)
    accel = load[5][k]
    spin_shaft = design[11][j, g] * accel
    spin_engine = design[12][j, g] * accel
    extra = load[4][k] / w + spin_engine
    c = design[6]
    return (
        load[0][k],
        load[1][k],
        design[4][j, g] * design[5][j],
        w,
        c[j, g, 0],
        c[j, g, 1],
        c[j, g, 2],
        c[j, g, 3],
        design[0][j],
        design[1][j],
        design[7][j, g, 0],
        design[7][j, g, 1],
        design[8][j, g, 0],
        design[8][j, g, 1],
        drive[0],
        drive[1],
        friction + extra,
        spin_shaft,
        friction,
        extra,
        spin_engine,
    )


#: The names of :func:`point_inputs`' tuple, in order.
INPUTS = (
    "wheel_torque",
    "wheel_speed",
    "total_ratio",
    "engine_speed",
    "a1",
    "b1",
    "a2",
    "b2",
    "d1",
    "d2",
    "eta_link1",
    "eta_link2",
    "eta_planet1",
    "eta_planet2",
    "eta_gear",
    "eta_axle",
    "engine_drag",
    "shaft_spin",
    "friction",
    "extra",
    "spin_engine",
)


@jit_inline
def solve_inputs(i, t1, t2):
    """``solve_point`` on :func:`point_inputs`' tuple ``i`` with the units' Wilson terms ``t1``,
    ``t2`` (:func:`unit_terms`; the three guesses 0: exact for the Wilson model)."""
    # fmt: off
    return solve_point(i[0], i[1], i[2], i[3], i[4], i[5], i[6], i[7], i[8], i[9], t1, t2,
                       i[10], i[11], i[12], i[13], i[14], i[15], i[16], i[17], 0.0, 0.0, 0.0)
    # fmt: on


@jit_inline
def evaluate_point(design, drive, engine, load, j, k, w, max_torque, cell, t1, t2):
    """Design ``j`` at step ``k`` of ``load`` with the engine at ``w`` [rad/s], its full-load
    torque there ``max_torque`` [N m] and the fuel map's speed cell there ``cell``
    (``ENGINE.speed_cell``) and its units' Wilson terms ``t1``, ``t2`` (:func:`unit_terms`). The
    tuples are :func:`kernel_arguments`'.

    Returns ``(out, engine_torque, spin_shaft, spin_engine, total_ratio, fuel_rate, flags)``:
    the point solver's tuple, the engine's brake torque with the work hydraulics' P / w and
    the spin torque at the engine shaft [N m], the spin torques at the output and engine
    shafts [N m], i_g i_axle [-], the fuel rate [kg/s] and the :data:`N_LIMITS` limit flags."""
    i = point_inputs(design, drive, engine, load, j, k, w)
    out = solve_inputs(i, t1, t2)
    p, w1, w2, valid = out[0], out[3], out[4], out[18]
    engine_torque = out[7] + i[19]
    rate = _fuel_rate_at(
        engine[0],
        engine[4],
        engine[5],
        engine[6],
        engine[7],
        cell,
        engine[1],
        i[18],
        w,
        engine_torque,
    )
    flags = (
        p > drive[2],
        abs(w1) > design[9][j],
        abs(w2) > design[10][j],
        engine_torque > max_torque,
        (not valid) and load[3][k],
    )
    return out, engine_torque, i[17], i[20], i[2], rate, flags


def _f(v):
    return np.ascontiguousarray(v, dtype=np.float64)


def kernel_arguments(arrays: dict, scenario, steps: np.ndarray) -> tuple:
    """The tuples :func:`evaluate_point` takes, from ``quasistatic.design_arrays`` and the
    scenario at the cycle's ``steps``: ``(design, drive, engine, load)`` with design the
    per-design arrays, drive = (eta_gear, eta_axle, max dp [Pa]), engine
    (:func:`~pstopt.simulate.engine.engine_arguments`: a flat tuple) and load the cycle's wheel torque,
    wheel speed, gear, moving, work power and wheel acceleration at ``steps``."""
    design = tuple(
        _f(arrays[k])
        for k in (
            "d1",
            "d2",
            "terms1",
            "terms2",
            "gear_ratios",
            "axle",
            "coefficients",
            "eta_link",
            "eta_planet",
            "max1",
            "max2",
            "inertia_shaft",
            "inertia_engine",
        )
    )
    drive = (
        float(scenario.driveline.gearbox),
        float(scenario.driveline.axle),
        float(scenario.max_dp_pa),
    )
    load = scenario.load
    cycle = (
        _f(load.wheel_torque_nm[steps]),
        _f(load.wheel_speed_radps[steps]),
        np.ascontiguousarray(load.gear_index[steps], dtype=np.int64),
        np.ascontiguousarray(load.moving[steps]),
        _f(load.work_power_w[steps]),
        _f(load.wheel_accel_radps2[steps]),
    )
    return design, drive, engine_arguments(scenario.engine, scenario.fuel_table), cycle


def distinct_steps(load):
    """The cycle's distinct operating points (:meth:`RoadLoad.point_keys`) in the order they
    first occur: the step where each first occurs, its total time [s] and, per step, which of
    them it is.

    Every sum the kernel keeps is a time integral and every maximum and first-flag time is a
    function of the operating point alone, so solving each distinct point once, weighted by
    its time, gives the same results as solving every step. (paper-120s: 1200 steps, 804
    distinct points: the cruise, standstill and constant-pull intervals repeat.)
    """
    _, first, inverse = np.unique(load.point_keys(), axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # distinct points in order of first occurrence
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    spread = rank[inverse.ravel()]
    weight = np.bincount(spread, weights=load.dt_s, minlength=len(order))
    return first[order], weight, spread
