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
from pstopt.simulate.pointsolve import make_point_solver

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


solve_point = make_point_solver(_where, math.sqrt, jit_fast(wilson_local), jit=jit_fast,
                                branching=True)
ENGINE = make_numba_engine(jit_fast)
_fuel_rate_at = ENGINE.fuel_rate_at
_friction_torque = ENGINE.friction_torque


@jit_inline
def unit_terms(terms, j):
    """Design ``j``'s Wilson terms of one unit (a row of ``design[2]`` or ``design[3]``,
    :func:`~pstopt.simulate.losses.wilson_terms`) as a tuple, taken once per design, not per
    point."""
    return (terms[j, 0], terms[j, 1], terms[j, 2], terms[j, 3], terms[j, 4])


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
    # The tuples are indexed, not unpacked: each unpacked array would take a reference count
    # at every point. design: d1 0, d2 1, terms 2-3, gear ratios 4, axle 5, speed
    # coefficients 6, link and planetary efficiencies 7-8, max speeds 9-10, spin inertias
    # 11-12; load: wheel torque 0, wheel speed 1, gear 2, moving 3, work power 4, accel 5.
    g = load[2][k]
    friction = _friction_torque(engine[2], w)
    # torques that spin up the rotating parts, at the output and at the engine shaft
    accel = load[5][k]
    spin_shaft = design[11][j, g] * accel
    spin_engine = design[12][j, g] * accel
    extra = load[4][k] / w + spin_engine
    total_ratio = design[4][j, g] * design[5][j]
    c = design[6]
    out = solve_point(load[0][k], load[1][k], total_ratio, w, c[j, g, 0], c[j, g, 1],
                      c[j, g, 2], c[j, g, 3], design[0][j], design[1][j], t1, t2,
                      design[7][j, g, 0], design[7][j, g, 1], design[8][j, g, 0],
                      design[8][j, g, 1], drive[0], drive[1], friction + extra, spin_shaft,
                      0.0, 0.0, 0.0)
    p, w1, w2, valid = out[0], out[3], out[4], out[18]
    engine_torque = out[7] + extra
    rate = _fuel_rate_at(engine[0], engine[4], engine[5], engine[6], engine[7], cell, engine[1],
                         friction, w, engine_torque)
    flags = (p > drive[2], abs(w1) > design[9][j], abs(w2) > design[10][j],
             engine_torque > max_torque, (not valid) and load[3][k])
    return out, engine_torque, spin_shaft, spin_engine, total_ratio, rate, flags


def _f(v):
    return np.ascontiguousarray(v, dtype=np.float64)


def kernel_arguments(arrays: dict, scenario, steps: np.ndarray) -> tuple:
    """The tuples :func:`evaluate_point` takes, from ``quasistatic.design_arrays`` and the
    scenario at the cycle's ``steps``: ``(design, drive, engine, load)`` with design the
    per-design arrays, drive = (eta_gear, eta_axle, max dp [Pa]), engine
    (:func:`~pstopt.simulate.engine.engine_arguments`: a flat tuple) and load the cycle's wheel torque,
    wheel speed, gear, moving, work power and wheel acceleration at ``steps``."""
    design = tuple(_f(arrays[k]) for k in (
        "d1", "d2", "terms1", "terms2", "gear_ratios", "axle", "coefficients", "eta_link",
        "eta_planet", "max1", "max2", "inertia_shaft", "inertia_engine"))
    drive = (float(scenario.driveline.gearbox), float(scenario.driveline.axle),
             float(scenario.max_dp_pa))
    load = scenario.load
    cycle = (_f(load.wheel_torque_nm[steps]), _f(load.wheel_speed_radps[steps]),
             np.ascontiguousarray(load.gear_index[steps], dtype=np.int64),
             np.ascontiguousarray(load.moving[steps]), _f(load.work_power_w[steps]),
             _f(load.wheel_accel_radps2[steps]))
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
    _, first, inverse = np.unique(load.point_keys(), axis=0, return_index=True,
                                  return_inverse=True)
    order = np.argsort(first)                 # distinct points in order of first occurrence
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    spread = rank[inverse.ravel()]
    weight = np.bincount(spread, weights=load.dt_s, minlength=len(order))
    return first[order], weight, spread
