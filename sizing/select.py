"""Unit selection as a mixed-integer linear programme (cvxpy, solved by HiGHS).

One-hot binaries choose Unit 1 (z1) and Unit 2 (z2) from the catalogue; each ratio of the
architecture (i_low, i_high for the HST; i2, i1 for the PST) is a continuous variable. Every
sizing norm of the two :class:`~pstopt.sizing.tables.UnitTable` objects becomes a linear
constraint given the choice: ``x >= sum_k z_k lower_k`` and ``x <= sum_k z_k upper_k`` for a
ratio x, and ``sum_k z_k (lower_k - upper_k) / scale_k <= 0`` for a go/no-go quantity (Unit 1
displacement and speed of Eq. 5). For the PST the gearbox ratios, hence i_o of Eq. (7), are
given, which keeps Eqs. (8)-(11) linear in (z, i1, i2). The objective sums a catalogue column
over both chosen units: least total displacement, cost or mass.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pstopt.sizing.tables import UnitTable

#: Objective name -> catalogue column summed over the two chosen units.
OBJECTIVES = {"displacement": "displacement_cc", "cost": "cost", "mass": "mass_kg"}


@dataclass(frozen=True)
class Selection:
    """The MILP's choice of Unit 1 and Unit 2, or why there is none.

    ``intervals`` gives, for the chosen units, the feasible interval of each ratio; ``ratios``
    the solver's point inside it. ``ruled_out`` lists, per role, each infeasible unit with the
    norm that rules it out. Infeasible is a result: ``feasible`` is False and ``unit1``/``unit2``
    are None.
    """

    architecture: str
    objective: str
    status: str
    feasible: bool
    unit1: str | None = None
    unit2: str | None = None
    objective_value: float | None = None
    intervals: dict[str, tuple[float, float]] = field(default_factory=dict)
    ratios: dict[str, float] = field(default_factory=dict)
    ruled_out: dict[str, dict[str, str]] = field(default_factory=dict)
    message: str = ""


@contextlib.contextmanager
def _quiet_stdout():
    """Send file descriptor 1 to the null device: HiGHS prints its banner from C++ to stdout."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            try:
                yield
            finally:
                with contextlib.suppress(OSError, AttributeError):  # C stdio of this process
                    ctypes.CDLL(None).fflush(None)
                os.dup2(saved, 1)
    finally:
        os.close(saved)


def objective_weights(units: pd.DataFrame, unit_ids, objective: str) -> np.ndarray:
    """Objective coefficient of each unit: the catalogue column named by ``objective``."""
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose from {', '.join(OBJECTIVES)}")
    return units.loc[list(unit_ids), OBJECTIVES[objective]].to_numpy(dtype=float)


def _role_constraints(z, table: UnitTable):
    import cvxpy as cp
    constraints, variables = [], {}
    for lim in table.limits:
        if lim.is_ratio:
            x = cp.Variable(nonneg=True, name=lim.quantity)
            variables[lim.quantity] = x
            constraints += [x >= lim.lower @ z, x <= lim.upper @ z]
        else:  # scaled per unit so that the margin is relative (SI displacements are ~1e-5)
            scale = np.maximum(np.abs(lim.lower), np.abs(lim.upper))
            margin = (lim.lower - lim.upper) / np.where(scale > 0, scale, 1.0)
            constraints.append(margin @ z <= 0)
    return constraints, variables


def select_units(unit1: UnitTable, unit2: UnitTable, units: pd.DataFrame, *,
                 objective: str = "displacement") -> Selection:
    """Choose Unit 1 and Unit 2 by MILP so that every norm holds, at least objective.

    Parameters
    ----------
    unit1, unit2 : UnitTable
        Sizing norms of the two roles of one architecture over the catalogue.
    units : pandas.DataFrame
        Catalogue units indexed by id, with the objective's column.
    objective : {"displacement", "cost", "mass"}
        Sum over both units of displacement [cc], relative cost [-] or mass [kg].

    Returns
    -------
    Selection
        The chosen units, the feasible interval of each ratio given the choice, and the units
        ruled out with their reasons.
    """
    import cvxpy as cp  # here, not at module level: it takes a second to import (pstopt --help)

    ruled_out = {t.role: {u: r for u, r, ok in zip(t.unit_ids, t.reasons, t.feasible) if not ok}
                 for t in (unit1, unit2)}
    z1 = cp.Variable(len(unit1.unit_ids), boolean=True, name="z1")
    z2 = cp.Variable(len(unit2.unit_ids), boolean=True, name="z2")
    c1, x1 = _role_constraints(z1, unit1)
    c2, x2 = _role_constraints(z2, unit2)
    w1 = objective_weights(units, unit1.unit_ids, objective)
    w2 = objective_weights(units, unit2.unit_ids, objective)
    problem = cp.Problem(cp.Minimize(w1 @ z1 + w2 @ z2),
                         [cp.sum(z1) == 1, cp.sum(z2) == 1, *c1, *c2])
    with _quiet_stdout():
        problem.solve(solver=cp.HIGHS, verbose=False)
    arch = unit2.architecture
    if problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        empty = [t.role for t in (unit1, unit2) if not t.feasible.any()]
        message = ("no " + " and no ".join(r.replace("unit", "Unit ") for r in empty)
                   + " in the catalogue meets its norms" if empty else "no feasible pair")
        return Selection(arch, objective, problem.status, False, ruled_out=ruled_out,
                         message=message)
    if problem.status != cp.OPTIMAL:
        raise RuntimeError(f"HiGHS returned status {problem.status!r} for the {arch} selection")
    k1 = int(np.argmax(np.rint(z1.value)))
    k2 = int(np.argmax(np.rint(z2.value)))
    chosen = ((unit1, unit1.unit_ids[k1]), (unit2, unit2.unit_ids[k2]))
    intervals = {lim.quantity: table.interval(lim.quantity, uid)
                 for table, uid in chosen for lim in table.limits if lim.is_ratio}
    ratios = {name: float(x.value) for name, x in {**x1, **x2}.items()}
    return Selection(arch, objective, problem.status, True, unit1.unit_ids[k1], unit2.unit_ids[k2],
                     float(w1[k1] + w2[k2]), intervals, ratios, ruled_out)


def propose_gear_ratios(low_interval, high_interval, *, axle_ratio: float) -> tuple[int, int]:
    """Integer gearbox ratios (i_I, i_II) nearest to the middle of the feasible intervals.

    ``i_I = round(mid(i_low) / i_axle)``, kept inside the interval when an integer fits there
    (Eq. 2 backwards). For the paper's HST this gives 20 and 4.

    Parameters
    ----------
    low_interval, high_interval : tuple of float
        Feasible intervals of the overall ratios i_low and i_high. [-]
    axle_ratio : float
        Axle gear ratio i_axle. [-]

    Returns
    -------
    tuple of int
        Gearbox ratios (i_I, i_II). [-]
    """
    def nearest(interval):
        lo, hi = (v / axle_ratio for v in interval)
        middle = (lo + hi) / 2.0
        inside = np.arange(np.ceil(lo), np.floor(hi) + 1)
        return int(inside[np.argmin(np.abs(inside - middle))]) if inside.size else round(middle)
    return nearest(low_interval), nearest(high_interval)
