"""Where the one evaluator's time goes, with the pruning held fixed (``pstopt bench``).

One compiled loop over every design and distinct operating point of a cycle, on one thread,
runs a prefix of the evaluator's relations (:data:`STAGES`): the set-up every candidate
shares (``point_inputs`` and ``point_state``: the demand, unit speeds, local losses and
balance coefficients), then one more piece: the least output torque, one candidate of
:data:`~pstopt.simulate.pointsolve.CANDIDATES` solved with its roles' power directions (the
closed form's arithmetic on its own: a quadratic in dp and its admissible root), all six so
(no pruning: the same work whatever the data), the screening of one candidate
(``may_hold``) and of one unit's three candidates at once (``unit_may_hold``), the balance as
the kernel solves it (predicted candidate first, the others screened), the whole setting
(braking too), ``solve_point`` and ``evaluate_point``. A piece's
cost is its prefix's time less the set-up's. Every result is summed into the output so that
the compiler keeps it. The relations are the kernel's own (:data:`pstopt.simulate.point.RELATIONS`).

:func:`lane_points` times the same candidate arithmetic with the designs in the innermost loop
(a block of designs at each point, their states in contiguous rows): the loop numba (LLVM)
compiles to SIMD instructions, which the kernel's one-design-at-a-time loop cannot use. It
measures what a kernel vectorised over designs would gain on the closed form, not a kernel
pstopt has.
"""

from __future__ import annotations

import time

import numba
import numpy as np

from pstopt.simulate import engine, fuel, losses, point, pointsolve
from pstopt.simulate.compiled import source_hash
from pstopt.simulate.point import (
    FASTMATH,
    RELATIONS,
    evaluate_point,
    kernel_arguments,
    point_inputs,
    solve_inputs,
    unit_terms,
)
from pstopt.simulate.pointsolve import CANDIDATES, N_CANDIDATES

#: The prefixes :func:`profile_points` times, by name (the stage number is the index).
STAGES = (
    "set-up (inputs, demand, unit speeds, local losses, coefficients)",
    "least output torque",
    "one candidate, pass 1",
    "all six candidates, pass 1",
    "screening of one candidate (may_hold)",
    "balance as the kernel solves it",
    "setting (balance, braking, idling)",
    "solve_point (setting and losses)",
    "evaluate_point (solve_point, fuel, limits)",
    "screening of one unit's three candidates at once (unit_may_hold)",
    "the predicted candidate, pass 1",
)
(
    _candidate,
    _torque,
    _point_state,
    _least_output_torque,
    _may_hold,
    _unit_may_hold,
    _solve_balance,
    _setting_for_demand,
) = (
    RELATIONS.candidate,
    RELATIONS.torque,
    RELATIONS.point_state,
    RELATIONS.least_output_torque,
    RELATIONS.may_hold,
    RELATIONS.unit_may_hold,
    RELATIONS.solve_balance,
    RELATIONS.setting_for_demand,
)
_speed_cell = point.ENGINE.speed_cell
_predicted = RELATIONS.predicted


@point.jit_inline
def _roles_sum(full2, role, side, rhs, co, d1, d2, w1, w2, s1, s2, l1, l2):
    """The pass-1 root of the candidate with unit 2 (``full2``), else unit 1, at full in
    ``role``, the other on ``side`` (the roles' power directions) and its unit torques,
    summed; 0 where the root is not admissible. ``co``: the balance's four coefficients."""
    absorb1 = (side > 0.0) if full2 else (role > 0.0)
    absorb2 = (role > 0.0) if full2 else (side > 0.0)
    # fmt: off
    p, x1, x2, ok = _candidate(full2, role, side, absorb1, absorb2, co[0], co[1], co[2], co[3],
                               rhs, d1, d2, w1, w2, s1, s2, l1, l2)
    # fmt: on
    t1 = _torque(x1, d1, p, s1, l1)
    t2 = _torque(x2, d2, p, s2, l2)
    return (p + x1 + x2 + t1 + t2) if ok else 0.0


@point.jit_inline
def _candidate_sum(index, rhs, co, d1, d2, w1, w2, s1, s2, l1, l2):
    """:func:`_roles_sum` of :data:`CANDIDATES`' ``index``."""
    full2, role, side = CANDIDATES[index]
    return _roles_sum(full2, role, side, rhs, co, d1, d2, w1, w2, s1, s2, l1, l2)


@point.jit_fast
def _stage(stage, index, i, t1, t2):
    """The prefix ``stage`` (not 8) of :data:`STAGES` (candidate ``index`` where it takes one;
    for the unit screening, unit 2 at full where ``index`` is 1, else unit 1) at
    the point of :func:`~pstopt.simulate.point.point_inputs`' tuple ``i`` with the units'
    Wilson terms ``t1``, ``t2``, its results summed into one number. (A call of scalars only,
    as ``solve_point`` is in the kernel: numba's parallel array analysis fails on the
    relations' tuples inlined in a prange body.)"""
    st = _point_state(
        i[0],
        i[1],
        i[2],
        i[3],
        i[4],
        i[5],
        i[6],
        i[7],
        t1,
        t2,
        i[10],
        i[11],
        i[12],
        i[13],
        i[14],
        i[15],
        i[17],
        0.0,
        0.0,
        0.0,
    )
    demand, braking, brake, w1, w2, s1, s2 = st[1], st[2], st[3], st[4], st[5], st[6], st[7]
    l1, l2, co = st[9], st[10], st[11]
    d1, d2 = i[8], i[9]
    acc = demand + brake + w1 + w2 + l1[0] + l2[0] + co[0] + co[7] + st[0]
    if stage == 1:
        acc += _least_output_torque(d1, d2, w1, w2, s1, s2, l1, l2, co[0], co[2])[0]
    elif stage == 2:
        acc += _candidate_sum(index, -demand, co, d1, d2, w1, w2, s1, s2, l1, l2)
    elif stage == 3:
        for c in range(N_CANDIDATES):
            acc += _candidate_sum(c, -demand, co, d1, d2, w1, w2, s1, s2, l1, l2)
    elif stage == 4:
        full2, role, side = CANDIDATES[index]
        acc += _may_hold(
            full2,
            role,
            side,
            3e7,
            co[0],
            co[1],
            co[2],
            co[3],
            -demand,
            d1,
            d2,
            w1,
            w2,
            s1,
            s2,
            l1,
            l2,
        )
    elif stage == 5:
        acc += _solve_balance(co[0], co[1], co[2], co[3], -demand, d1, d2, w1, w2, s1, s2, l1, l2)[
            0
        ]
    elif stage == 6:
        acc += _setting_for_demand(
            demand, braking, brake, i[16], co, d1, d2, w1, w2, s1, s2, l1, l2
        )[0]
    elif stage == 9:
        acc += _unit_may_hold(index == 1, 3e7, d1, d2, w1, w2, s1, s2, l1, l2)
    elif stage == 10:
        first = _predicted(co[0], co[2], -demand, d1, d2, w1, w2, s1, s2)
        acc += _candidate_sum(first, -demand, co, d1, d2, w1, w2, s1, s2, l1, l2)
    elif stage == 7:
        acc += solve_inputs(i, t1, t2)[7]
    return acc


def _compile(sources: str):
    """The profiling loop, cached on disk, keyed by ``sources`` (:mod:`.compiled`)."""

    # parallel (run on one thread), as the kernel: in a prange body numba takes no reference
    # counts of the tuples' arrays at each point, which a plain loop does (some 400 ns a point)
    @numba.njit(parallel=True, error_model="numpy", fastmath=FASTMATH, cache=True)
    def _profile(stage, index, design, drive, engine_args, load, w_e):
        sources  # noqa: B018 -- in the closure: keys the on-disk cache (simulate/compiled.py)
        total = 0.0
        for j in numba.prange(w_e.shape[0]):
            t1, t2 = unit_terms(design[2], j), unit_terms(design[3], j)
            for k in range(load[0].shape[0]):
                w = w_e[j, 0]
                if stage != 8:
                    total += _stage(
                        stage,
                        index,
                        point_inputs(design, drive, engine_args, load, j, k, w),
                        t1,
                        t2,
                    )
                else:
                    cell = _speed_cell(engine_args[3], w)
                    total += evaluate_point(
                        design, drive, engine_args, load, j, k, w, 1e9, cell, t1, t2
                    )[5]
        return total

    return _profile


_profile = _compile(source_hash(pointsolve, losses, fuel, engine, point))


#: What :func:`lane_points` times after the states (the set-up) of a block of designs.
LANE_STAGES = (
    "set-up, into a block's rows",
    "the predicted candidate, pass 1",
    "all six candidates, pass 1",
)
#: Rows of a block's state (:func:`_lane_state`): the balance's right-hand side, its four
#: coefficients, D1, D2, w1, w2, s1, s2, the two units' eight local loss coefficients, and
#: the predicted candidate's roles (unit 2 full 1/0, the full unit's role, the free unit's
#: side).
_LANE_ROWS = 30


@point.jit_fast
def _lane_state(i, t1, t2, rows, b):
    """Writes the candidates' inputs at the point of :func:`point_inputs`' tuple ``i`` into
    column ``b`` of ``rows`` (:data:`_LANE_ROWS`); returns 0."""
    st = _point_state(i[0], i[1], i[2], i[3], i[4], i[5], i[6], i[7], t1, t2, i[10], i[11],
                      i[12], i[13], i[14], i[15], i[17], 0.0, 0.0, 0.0)  # fmt: skip
    co, l1, l2 = st[11], st[9], st[10]
    rhs = -st[1]
    rows[0, b], rows[1, b], rows[2, b], rows[3, b], rows[4, b] = rhs, co[0], co[1], co[2], co[3]
    rows[5, b], rows[6, b], rows[7, b], rows[8, b] = i[8], i[9], st[4], st[5]
    rows[9, b], rows[10, b] = st[6], st[7]
    for q in range(8):
        rows[11 + q, b] = l1[q]
        rows[19 + q, b] = l2[q]
    full2, role, side = CANDIDATES[_predicted(co[0], co[2], rhs, i[8], i[9], st[4], st[5],
                                              st[6], st[7])]  # fmt: skip
    rows[27, b], rows[28, b], rows[29, b] = 1.0 if full2 else 0.0, role, side
    return 0


@point.jit_inline
def _lane_candidate(r, b, full2, role, side):
    """:func:`_roles_sum` of the state in column ``b`` of ``r`` (the candidate's roles given as
    values: indexing :data:`CANDIDATES` with a design's own index would stop the loop being
    vectorised)."""
    l1 = (r[11, b], r[12, b], r[13, b], r[14, b], r[15, b], r[16, b], r[17, b], r[18, b])
    l2 = (r[19, b], r[20, b], r[21, b], r[22, b], r[23, b], r[24, b], r[25, b], r[26, b])
    co = (r[1, b], r[2, b], r[3, b], r[4, b])
    # fmt: off
    return _roles_sum(full2, role, side, r[0, b], co, r[5, b], r[6, b], r[7, b], r[8, b],
                      r[9, b], r[10, b], l1, l2)
    # fmt: on


@point.jit_fast
def _lane_pass(stage, rows):
    """:data:`LANE_STAGES`' ``stage`` over one block's ``rows``, summed: a loop over the
    designs alone (no call, no tuple of arrays), which numba vectorises."""
    total = 0.0
    block = rows.shape[1]
    if stage == 0:
        for b in range(block):
            total += rows[0, b]
    elif stage == 1:
        for b in range(block):
            total += _lane_candidate(rows, b, rows[27, b] > 0.5, rows[28, b], rows[29, b])
    else:
        for c in range(N_CANDIDATES):  # each candidate's loop with its roles constant
            full2, role, side = CANDIDATES[c]
            for b in range(block):
                total += _lane_candidate(rows, b, full2, role, side)
    return total


def _compile_lanes(sources: str):
    """The vectorised-over-designs loop of :func:`lane_points`, cached on disk, keyed by
    ``sources``."""

    @numba.njit(parallel=True, error_model="numpy", fastmath=FASTMATH, cache=True)
    def _lanes(stage, block, design, drive, engine_args, load, w_e):
        sources  # noqa: B018 -- in the closure: keys the on-disk cache (simulate/compiled.py)
        total = 0.0
        for first in numba.prange(w_e.shape[0] // block):
            rows = np.empty((_LANE_ROWS, block))
            for k in range(load[0].shape[0]):
                for b in range(block):
                    j = first * block + b
                    i = point_inputs(design, drive, engine_args, load, j, k, w_e[j, 0])
                    total += _lane_state(i, unit_terms(design[2], j), unit_terms(design[3], j),
                                         rows, b)  # fmt: skip
                total += _lane_pass(stage, rows)
        return total

    return _lanes


_lanes = _compile_lanes(source_hash(pointsolve, losses, fuel, engine, point))


def lane_points(arrays: dict, scenario, stage: int, block: int = 64, repeats: int = 3) -> float:
    """CPU time of one thread per design and distinct point of ``scenario`` of
    :data:`LANE_STAGES`' ``stage`` with the designs in blocks of ``block`` (the designs past
    the last whole block left out), best of ``repeats``. [ns]"""
    steps = point.distinct_steps(scenario.load)[0]
    args = kernel_arguments(arrays, scenario, steps)
    w_e = np.ascontiguousarray(np.asarray(arrays["w_e"], float).reshape(len(arrays["d1"]), -1))
    blocks = len(w_e) // block
    if blocks == 0:
        raise ValueError(f"lane_points: {len(w_e)} designs, fewer than a block of {block}")
    _lanes(stage, block, *args, w_e[:block])  # compile or load
    best = one_thread_cpu_seconds(lambda: _lanes(stage, block, *args, w_e), repeats)
    return 1e9 * best / (blocks * block * len(steps))


def profile_points(arrays: dict, scenario, stage: int, index: int = 0, repeats: int = 3) -> float:
    """CPU time of one thread per design and distinct point of ``scenario`` of the prefix
    ``stage`` of :data:`STAGES` (candidate ``index`` where it takes one), best of
    ``repeats``. [ns]"""
    steps = point.distinct_steps(scenario.load)[0]
    args = kernel_arguments(arrays, scenario, steps)
    w_e = np.ascontiguousarray(np.asarray(arrays["w_e"], float).reshape(len(arrays["d1"]), -1))
    _profile(stage, index, *args, w_e[:1])  # compile or load
    best = one_thread_cpu_seconds(lambda: _profile(stage, index, *args, w_e), repeats)
    return 1e9 * best / (len(w_e) * len(steps))


def one_thread_cpu_seconds(run, repeats: int = 3) -> float:
    """CPU time of ``run()`` with numba on one thread, best of ``repeats``. [s]"""
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    best = np.inf
    try:
        for _ in range(repeats):
            t0 = time.process_time()
            run()
            best = min(best, time.process_time() - t0)
    finally:
        numba.set_num_threads(threads)
    return best
