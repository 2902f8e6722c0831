"""The compiled quasi-static kernel: :mod:`pointsolve`'s physics compiled by numba, parallel
over designs and sequential over steps, accumulating the same sums as the numpy reference
(:func:`pstopt.simulate.quasistatic.reduce_points`), which tests check it against.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pstopt.simulate import fuel, losses, pointsolve, quasistatic
from pstopt.simulate.compiled import source_hash
from pstopt.simulate.fuel import (make_fuel_rate, search_right_scalar, table_arrays,
                                  willans_per_joule)
from pstopt.simulate.losses import wilson_local
from pstopt.simulate.pointsolve import make_point_solver
from pstopt.simulate.quasistatic import REASONS, SUMS


@numba.njit(inline="always")
def _where(cond, a, b):
    return a if cond else b


_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}  # not nnan/ninf: guards use inf
_jit = numba.njit(error_model="numpy", fastmath=_FASTMATH)
_solve_point = make_point_solver(_where, math.sqrt, _jit(wilson_local), jit=_jit, branching=True)

_fuel_speed_cell, _fuel_rate_in_cell, _fuel_rate = make_fuel_rate(
    _where, _jit(search_right_scalar), jit=_jit)
_N_SUMS = len(SUMS)
_N_FLAGS = len(REASONS)


def _compile_kernel(sources: str):
    """The scoring kernel, cached on disk, keyed by ``sources`` (:mod:`.compiled`)."""

    @numba.njit(parallel=True, error_model="numpy", fastmath=_FASTMATH, cache=True)
    def _kernel(d1, d2, terms1, terms2, gear_ratios, axle, coefficients, eta_link, eta_planet, w_e,
                max1, max2, max_torque, friction, eta_gear, eta_axle, max_dp, fuel_per_joule, has_map,
                fuel_speeds, fuel_torques, fuel_rate, fuel_a, fuel_c, peak_min_power, wheel_torque,
                wheel_speed, dt, gear, moving, work_power, inertia_shaft, inertia_engine,
                wheel_accel):
        sources  # noqa: B018 -- in the closure: keys the on-disk cache (simulate/compiled.py)
        # w_e, max_torque, friction: (n, 1) for a constant engine speed, (n, steps) for a schedule
        n = d1.shape[0]
        steps = dt.shape[0]
        scheduled = w_e.shape[1] > 1
        sums = np.zeros((n, _N_SUMS))
        first = np.full((n, _N_FLAGS), -1, np.int64)
        maxima = np.zeros((n, 5))
        maxima[:, 4] = -np.inf     # the engine's load fraction is negative where it absorbs
        torque_out = np.zeros((n, steps if scheduled else 1))
        for j in numba.prange(n):
            t1 = (terms1[j, 0], terms1[j, 1], terms1[j, 2], terms1[j, 3], terms1[j, 4])
            t2 = (terms2[j, 0], terms2[j, 1], terms2[j, 2], terms2[j, 3], terms2[j, 4])
            fuel_i, fuel_u, fuel_s = _fuel_speed_cell(fuel_speeds, w_e[j, 0])
            for k in range(steps):
                c = k if scheduled else 0
                w = w_e[j, c]
                if scheduled:
                    fuel_i, fuel_u, fuel_s = _fuel_speed_cell(fuel_speeds, w)
                g = gear[k]
                # torques that spin up the rotating parts, at the output and at the engine shaft
                spin_shaft = inertia_shaft[j, g] * wheel_accel[k]
                spin_engine = inertia_engine[j, g] * wheel_accel[k]
                extra = work_power[k] / w + spin_engine
                demand = wheel_torque[k]
                total_ratio = gear_ratios[j, g] * axle[j]
                out = _solve_point(demand, wheel_speed[k], total_ratio, w,
                                   coefficients[j, g, 0], coefficients[j, g, 1],
                                   coefficients[j, g, 2], coefficients[j, g, 3], d1[j], d2[j], t1, t2,
                                   eta_link[j, g, 0], eta_link[j, g, 1], eta_planet[j, g, 0],
                                   eta_planet[j, g, 1], eta_gear, eta_axle,
                                   friction[j, c] + extra, spin_shaft, 0.0, 0.0, 0.0)
                p, w1, w2 = out[0], out[3], out[4]
                engine_torque, delivered = out[7] + extra, out[8]
                if scheduled:
                    torque_out[j, k] = engine_torque
                valid, ring_reversed = out[18], out[19]
                h = dt[k]
                pe = engine_torque * w
                pw = delivered * wheel_speed[k]
                pb = (delivered - demand) * wheel_speed[k]
                net = pw - pb
                p_spin = spin_shaft * total_ratio * wheel_speed[k] + spin_engine * w
                sums[j, 0] += max(pe, 0.0) * h
                sums[j, 1] += min(pe, 0.0) * h
                sums[j, 2] += max(net, 0.0) * h
                sums[j, 3] += min(net, 0.0) * h
                sums[j, 4] += pb * h
                if has_map:
                    sums[j, 5] += _fuel_rate_in_cell(fuel_torques, fuel_rate, fuel_a, fuel_c, fuel_i,
                                                     fuel_u, fuel_s, engine_torque) * h
                else:
                    sums[j, 5] += max(pe + friction[j, c] * w, 0.0) * fuel_per_joule * h
                # Loss powers out[9:18] (a heterogeneous tuple: literal indices only).
                sums[j, 6] += out[9] * h
                sums[j, 7] += out[10] * h
                sums[j, 8] += out[11] * h
                sums[j, 9] += out[12] * h
                sums[j, 10] += out[13] * h
                sums[j, 11] += out[14] * h
                sums[j, 12] += out[15] * h
                sums[j, 13] += out[16] * h
                sums[j, 14] += out[17] * h
                if ring_reversed and moving[k]:
                    sums[j, 15] += h
                sums[j, 16] += p_spin * h
                flags = (p > max_dp, abs(w1) > max1[j], abs(w2) > max2[j], engine_torque > max_torque[j, c],
                         (not valid) and moving[k])
                for f in range(_N_FLAGS):
                    if flags[f] and first[j, f] < 0:
                        first[j, f] = k
                maxima[j, 0] = max(maxima[j, 0], p)
                maxima[j, 1] = max(maxima[j, 1], abs(w1))
                maxima[j, 2] = max(maxima[j, 2], abs(w2))
                if pe > peak_min_power:
                    maxima[j, 3] = max(maxima[j, 3], pw / pe)
                maxima[j, 4] = max(maxima[j, 4], engine_torque / max_torque[j, c])
        return sums, first, maxima, torque_out

    return _kernel


_kernel = _compile_kernel(source_hash(pointsolve, losses, fuel, quasistatic))


def distinct_steps(load):
    """The cycle's distinct operating points (:meth:`RoadLoad.point_keys`) in the order they
    first occur, each with its total time, and the step where each first occurs.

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
    weight = np.bincount(rank[inverse.ravel()], weights=load.dt_s, minlength=len(order))
    return first[order], weight


def run_kernel(arrays: dict, scenario, peak_min_power: float):
    """Run the compiled kernel on the per-design arrays of ``quasistatic.design_arrays``.

    At a constant engine speed per design, over the cycle's distinct operating points
    (:func:`distinct_steps`); with an engine-speed schedule (``arrays["w_e"]`` of shape
    ``(n, T)``, :mod:`pstopt.simulate.control`) over every step. First-flag indices are
    returned as steps of the full cycle; also the engine torque per step (schedule only, else
    an empty array)."""
    load = scenario.load
    scheduled = np.ndim(arrays["w_e"]) == 2 and np.shape(arrays["w_e"])[1] > 1
    if scheduled:
        steps, weight = np.arange(load.steps), load.dt_s
    else:
        steps, weight = distinct_steps(load)
    f = lambda v: np.ascontiguousarray(v, dtype=np.float64)  # noqa: E731
    per = lambda v: f(np.asarray(v, float).reshape(len(arrays["d1"]), -1))  # noqa: E731
    table = scenario.fuel_table
    has_map = table is not None
    fuel = table_arrays(table)
    sums, first, maxima, torque = _kernel(
        f(arrays["d1"]), f(arrays["d2"]), f(arrays["terms1"]), f(arrays["terms2"]),
        f(arrays["gear_ratios"]), f(arrays["axle"]), f(arrays["coefficients"]),
        f(arrays["eta_link"]), f(arrays["eta_planet"]), per(arrays["w_e"]), f(arrays["max1"]),
        f(arrays["max2"]), per(arrays["max_torque"]), per(arrays["friction"]),
        float(scenario.driveline.gearbox), float(scenario.driveline.axle),
        float(scenario.max_dp_pa), willans_per_joule(scenario.engine), has_map, *fuel,
        float(peak_min_power), f(load.wheel_torque_nm[steps]), f(load.wheel_speed_radps[steps]),
        f(weight), np.ascontiguousarray(load.gear_index[steps], dtype=np.int64),
        np.ascontiguousarray(load.moving[steps]), f(load.work_power_w[steps]),
        f(arrays["inertia_shaft"]), f(arrays["inertia_engine"]), f(load.wheel_accel_radps2[steps]))
    return (sums, np.where(first >= 0, steps[np.maximum(first, 0)], -1), maxima,
            torque if scheduled else np.empty((len(sums), 0)))
