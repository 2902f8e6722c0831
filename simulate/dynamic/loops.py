"""The time loops of the dynamic model over a batch of designs: the numpy reference (vectorised
over designs, a Python loop over time steps, about 0.3 ms a step) and the compiled kernel
(numba, parallel over designs, sequential over steps: a 120 s cycle of one design in a few tens
of milliseconds). Both run :func:`.model.make_model`'s physics on the arrays of :mod:`.layout`;
tests check one against the other.

Per step both loops apply the events between steps (``jump``: a shift, a load change, the
shuttle) where :class:`.inputs.StepInputs` marks one, advance the model one step and integrate
the outputs: per interval of the cycle, the trace rows asked for, the engine and wheel work and
the change of the rotating parts' kinetic energy, which give ``peak_efficiency`` (the wheels'
work over what the engine gave the drive, as
:func:`pstopt.simulate.results.instant_efficiency`; an interval with an event is left out:
the impulse's work is in neither power).
"""

from __future__ import annotations

import numba
import numpy as np

from pstopt.simulate import engine as engine_module
from pstopt.simulate import fuel as fuel_module
from pstopt.simulate.compiled import source_hash
import pstopt.simulate.dynamic.layout as layout
import pstopt.simulate.dynamic.model as model
from pstopt.simulate.dynamic.layout import O, P, S, U
from pstopt.simulate.dynamic.model import make_model

#: Intervals where the engine gives the drive less mean power (its power into the
#: transmission less what spins up the rotating parts) are left out of ``peak_efficiency``, as
#: in the quasi-static model: the ratio says nothing about the drive there. [W]
PEAK_EFFICIENCY_MIN_POWER_W = 10.0e3

step_np, jump_np, kinetic_np, command_np, mass_matrix_np, rotating_np = make_model(np.where)


@numba.njit(inline="always")
def _where_scalar(cond, a, b):
    return a if cond else b


@numba.njit(error_model="numpy")
def _interp_scalar(x, xp, fp):
    """``np.interp`` for one value, with numpy's formula (numba's np.interp costs ~0.1 us)."""
    m = xp.shape[0]
    if x <= xp[0]:
        return fp[0]
    for k in range(1, m):
        if x < xp[k]:
            return (fp[k] - fp[k - 1]) / (xp[k] - xp[k - 1]) * (x - xp[k - 1]) + fp[k - 1]
    return fp[m - 1]


# Not inlined: numba's inline="always" on the step costs ~15 s of compile time for nothing.
_jit = numba.njit(error_model="numpy")
# The step's relations inlined into it (as plain njit functions LLVM leaves four of them called).
_step_nb, _jump_nb, _kinetic_nb, _command_nb, _mass_matrix_nb, _rotating_nb = make_model(
    _where_scalar,
    _interp_scalar,
    jit=_jit,
    search=_jit(fuel_module.search_right_scalar),
    inline=numba.njit(inline="always", error_model="numpy"),
)


@numba.njit(error_model="numpy", inline="always")
def _event_nb(s, d, KIN, GR, shared, a, inputs, gear, flip, j, k):
    """The events between steps ``k - 1`` and ``k`` of design ``j`` (``jump``: a shift, a load
    change, the shuttle), as :func:`run_numpy` applies them; inlined into the kernel."""
    _jump_nb(
        s,
        d,
        KIN[j, gear[k - 1]],
        KIN[j, gear[k]],
        shared,
        a,
        GR[j, gear[k - 1]],
        GR[j, gear[k]],
        inputs[k - 1, U.MASS],
        inputs[k, U.MASS],
        inputs[k, U.FREE] < 0.5,
        flip[k],
    )


def _compile_kernel(sources: str):
    """The compiled loop, cached on disk. numba's cache checks only the kernel's own file, not
    the model, layout and fuel map it compiles in; as a closure over ``sources`` (a hash of
    those files) its cache key changes with them, so an edit there recompiles it."""

    @numba.njit(parallel=True, error_model="numpy", cache=True)
    def kernel(
        state,
        acc,
        design,
        GR,
        KIN,
        shared,
        xp,
        fp,
        fuel,
        inputs,
        gear,
        event,
        flip,
        step_interval,
        interval_len,
        t0,
        trace_row,
        TR,
        peak,
        wset,
        lo,
        hi,
        frac,
    ):
        """Parallel over designs, sequential over steps (the same physics as :func:`run_numpy`).

        The engine set speed of design j at step k is ``wset[j, lo[k]] + frac[k] (wset[j, hi[k]]
        - wset[j, lo[k]])`` (:class:`.inputs.ScheduleSteps`; a constant row gives the constant).

        ``trace_row[j]`` is the row of ``TR`` (per-interval integrals of the outputs) of design
        j, or -1; ``peak[j]`` receives the largest interval-mean efficiency.
        """
        sources  # noqa: B018 -- in the closure: keys the cache
        n = state.shape[0]
        T = inputs.shape[0]
        dt = shared[P.DT]
        for j in numba.prange(n):
            s = state[j]
            d = design[j]
            a = acc[j]
            o = np.zeros(len(O))
            ipe = 0.0
            ipw = 0.0
            best = 0.0
            tr = trace_row[j]
            spun = _rotating_nb(
                d, KIN[j, gear[0]], shared, s[S.WE], s[S.V], GR[j, gear[0]], s[S.SLIP]
            )
            jumped = False  # an event in the interval: its impulse's work is in no power
            for k in range(T):
                iv = step_interval[k]
                if s[S.ALIVE] > 0.5:
                    G = GR[j, gear[k]]
                    kin = KIN[j, gear[k]]
                    if event[k]:
                        _event_nb(s, d, KIN, GR, shared, a, inputs, gear, flip, j, k)
                        jumped = True
                    w0 = wset[j, lo[k]]
                    _step_nb(
                        s,
                        d,
                        kin,
                        shared,
                        xp,
                        fp,
                        fuel,
                        G,
                        inputs[k],
                        a,
                        o,
                        t0[k],
                        w0 + frac[k] * (wset[j, hi[k]] - w0),
                    )
                    ipe += o[O.PE] * dt
                    ipw += o[O.PW] * dt
                    if tr >= 0:
                        for c in range(len(O)):
                            TR[tr, iv, c] += o[c] * dt
                if k == T - 1 or step_interval[k + 1] != iv:
                    now = _rotating_nb(
                        d, KIN[j, gear[k]], shared, s[S.WE], s[S.V], GR[j, gear[k]], s[S.SLIP]
                    )
                    given = ipe - (now - spun)  # less what spun the rotating parts up
                    if not jumped and given > PEAK_EFFICIENCY_MIN_POWER_W * interval_len[iv]:
                        best = max(best, ipw / given)
                    jumped = False
                    if tr >= 0:
                        TR[tr, iv, O.SPIN] += now - spun
                    spun = now
                    ipe = 0.0
                    ipw = 0.0
            peak[j] = best
        return 0

    return kernel


kernel = _compile_kernel(source_hash(layout, model, fuel_module, engine_module))


def run_numpy(
    state,
    acc,
    design,
    GR,
    KIN,
    shared,
    xp,
    fp,
    fuel,
    inputs,
    gear,
    event,
    flip,
    step_interval,
    interval_len,
    t0,
    trace_row,
    TR,
    peak,
    wset,
    lo,
    hi,
    frac,
):
    """The numpy reference: vectorised over designs, a Python loop over time steps (the
    arguments of :func:`kernel`)."""
    s, a, d = state.T, acc.T, design.T
    kins = [np.ascontiguousarray(KIN[:, g, :].T) for g in range(KIN.shape[1])]
    n = state.shape[0]
    dt = shared[P.DT]
    o = np.zeros((len(O), n))
    ipe, ipw, best = np.zeros(n), np.zeros(n), np.zeros(n)
    traced = np.flatnonzero(trace_row >= 0)
    rows = trace_row[traced]
    T = inputs.shape[0]

    def rotating(g):  # the rotating parts' kinetic energy in gear g [J]
        return rotating_np(d, kins[g], shared, s[S.WE], s[S.V], GR[:, g], s[S.SLIP])

    with np.errstate(divide="ignore", invalid="ignore"):
        spun = rotating(gear[0])
        jumped = np.zeros(n, bool)  # as the kernel's
        for k in range(T):
            iv = step_interval[k]
            alive = state[:, S.ALIVE] > 0.5
            G = GR[:, gear[k]]
            kin = kins[gear[k]]
            if event[k]:
                jumped |= alive
                jump_np(
                    s,
                    d,
                    kins[gear[k - 1]],
                    kin,
                    shared,
                    a,
                    GR[:, gear[k - 1]],
                    G,
                    inputs[k - 1, U.MASS],
                    inputs[k, U.MASS],
                    inputs[k, U.FREE] < 0.5,
                    flip[k],
                )
            w0 = wset[:, lo[k]]
            step_np(
                s,
                d,
                kin,
                shared,
                xp,
                fp,
                fuel,
                G,
                inputs[k],
                a,
                o,
                t0[k],
                w0 + frac[k] * (wset[:, hi[k]] - w0),
            )
            ipe += np.where(alive, o[O.PE] * dt, 0.0)
            ipw += np.where(alive, o[O.PW] * dt, 0.0)
            if len(traced):
                TR[rows, iv, :] += np.where(alive[traced], o[:, traced] * dt, 0.0).T
            if k == T - 1 or step_interval[k + 1] != iv:
                now = rotating(gear[k])
                given = ipe - (now - spun)
                ok = ~jumped & (given > PEAK_EFFICIENCY_MIN_POWER_W * interval_len[iv])
                jumped[:] = False
                best = np.where(ok, np.maximum(best, ipw / np.where(ok, given, 1.0)), best)
                if len(traced):
                    TR[rows, iv, O.SPIN] += (now - spun)[traced]
                spun = now
                ipe[:] = 0.0
                ipw[:] = 0.0
    peak[:] = best
    return 0
