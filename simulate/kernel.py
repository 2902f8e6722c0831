"""The compiled quasi-static kernel: each design at each (distinct) operating point evaluated
by :func:`pstopt.simulate.point.evaluate_point`, parallel over designs and sequential over
steps, accumulating the same sums as the numpy reference
(:func:`pstopt.simulate.quasistatic.reduce_points`), which tests check it against.
"""

from __future__ import annotations

import numba
import numpy as np

from pstopt.simulate import engine, fuel, losses, point, pointsolve
from pstopt.simulate.compiled import source_hash
from pstopt.simulate.point import (
    ENGINE,
    FASTMATH,
    N_LIMITS,
    distinct_steps,
    evaluate_point,
    jit_inline,
    kernel_arguments,
    unit_terms,
)
from pstopt.simulate.pointsolve import LOSS_NAMES

__all__ = ["distinct_steps", "run_kernel", "N_SUMS"]

#: The kernel's sum columns, in the order of ``quasistatic.SUMS``: engine energy out and in,
#: wheel energy out and in, brakes, fuel, the losses, time recirculating, rotating energy.
N_SUMS = 6 + len(LOSS_NAMES) + 2
_speed_cell = ENGINE.speed_cell


@jit_inline
def _accumulate(
    sums,
    maxima,
    j,
    out,
    engine_torque,
    spin_shaft,
    spin_engine,
    total_ratio,
    rate,
    w,
    demand,
    wheel_speed,
    moving,
    work,
    h,
    max_torque,
    peak_min_power,
):
    """Adds one point's energies [J], fuel [kg], losses [J], time recirculating [s] and
    rotating energy [J] over ``h`` [s] to ``sums[j]``, and its dp, unit speeds, efficiency and
    load fraction to the maxima ``maxima[j]``."""
    delivered, p, w1, w2, ring_reversed = out[8], out[0], out[3], out[4], out[19]
    pe = engine_torque * w
    pw = delivered * wheel_speed
    pb = (delivered - demand) * wheel_speed
    net = pw - pb
    sums[j, 0] += max(pe, 0.0) * h
    sums[j, 1] += min(pe, 0.0) * h
    sums[j, 2] += max(net, 0.0) * h
    sums[j, 3] += min(net, 0.0) * h
    sums[j, 4] += pb * h
    sums[j, 5] += rate * h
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
    if ring_reversed and moving:
        sums[j, 15] += h
    spin = spin_shaft * total_ratio * wheel_speed + spin_engine * w  # into the rotating parts
    sums[j, 16] += spin * h
    maxima[j, 0] = max(maxima[j, 0], p)
    maxima[j, 1] = max(maxima[j, 1], abs(w1))
    maxima[j, 2] = max(maxima[j, 2], abs(w2))
    given = pe - work - spin  # what the engine gives the drive (results.instant_efficiency)
    if given > peak_min_power:
        maxima[j, 3] = max(maxima[j, 3], pw / given)
    maxima[j, 4] = max(maxima[j, 4], engine_torque / max_torque)


def _compile_kernel(sources: str):
    """The scoring kernel, cached on disk, keyed by ``sources`` (:mod:`.compiled`)."""

    @numba.njit(parallel=True, error_model="numpy", fastmath=FASTMATH, cache=True)
    def _kernel(design, drive, engine_args, load, w_e, max_torque, dt, peak_min_power):
        sources  # noqa: B018 -- in the closure: keys the on-disk cache (simulate/compiled.py)
        # w_e, max_torque: (n, 1) for a constant engine speed, (n, steps) for a schedule
        n = w_e.shape[0]
        steps = dt.shape[0]
        scheduled = w_e.shape[1] > 1
        speeds = engine_args[3]
        wheel_torque, wheel_speed, moving, work = load[0], load[1], load[3], load[4]
        sums = np.zeros((n, N_SUMS))
        first = np.full((n, N_LIMITS), -1, np.int64)
        maxima = np.zeros((n, 5))
        maxima[:, 4] = -np.inf  # the engine's load fraction is negative where it absorbs
        torque_out = np.zeros((n, steps if scheduled else 1))
        for j in numba.prange(n):
            cell = _speed_cell(speeds, w_e[j, 0])
            t1, t2 = unit_terms(design[2], j), unit_terms(design[3], j)
            for k in range(steps):
                c = k if scheduled else 0
                w = w_e[j, c]
                if scheduled:
                    cell = _speed_cell(speeds, w)
                out, engine_torque, spin_shaft, spin_engine, total_ratio, rate, flags = (
                    evaluate_point(
                        design, drive, engine_args, load, j, k, w, max_torque[j, c], cell, t1, t2
                    )
                )
                if scheduled:
                    torque_out[j, k] = engine_torque
                _accumulate(
                    sums,
                    maxima,
                    j,
                    out,
                    engine_torque,
                    spin_shaft,
                    spin_engine,
                    total_ratio,
                    rate,
                    w,
                    wheel_torque[k],
                    wheel_speed[k],
                    moving[k],
                    work[k],
                    dt[k],
                    max_torque[j, c],
                    peak_min_power,
                )
                for f in range(N_LIMITS):
                    if flags[f] and first[j, f] < 0:
                        first[j, f] = k
        return sums, first, maxima, torque_out

    return _kernel


_kernel = _compile_kernel(source_hash(pointsolve, losses, fuel, engine, point))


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
        steps, weight, _ = distinct_steps(load)
    per = lambda v: np.ascontiguousarray(  # noqa: E731
        np.asarray(v, float).reshape(len(arrays["d1"]), -1), dtype=np.float64
    )
    sums, first, maxima, torque = _kernel(
        *kernel_arguments(arrays, scenario, steps),
        per(arrays["w_e"]),
        per(arrays["max_torque"]),
        np.ascontiguousarray(weight, dtype=np.float64),
        float(peak_min_power),
    )
    return (
        sums,
        np.where(first >= 0, steps[np.maximum(first, 0)], -1),
        maxima,
        torque if scheduled else np.empty((len(sums), 0)),
    )
