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
from decimal import Decimal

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


def select_units(
    unit1: UnitTable, unit2: UnitTable, units: pd.DataFrame, *, objective: str = "displacement"
) -> Selection:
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

    ruled_out = {
        t.role: {u: r for u, r, ok in zip(t.unit_ids, t.reasons, t.feasible) if not ok}
        for t in (unit1, unit2)
    }
    z1 = cp.Variable(len(unit1.unit_ids), boolean=True, name="z1")
    z2 = cp.Variable(len(unit2.unit_ids), boolean=True, name="z2")
    c1, x1 = _role_constraints(z1, unit1)
    c2, x2 = _role_constraints(z2, unit2)
    w1 = objective_weights(units, unit1.unit_ids, objective)
    w2 = objective_weights(units, unit2.unit_ids, objective)
    problem = cp.Problem(
        cp.Minimize(w1 @ z1 + w2 @ z2), [cp.sum(z1) == 1, cp.sum(z2) == 1, *c1, *c2]
    )
    with _quiet_stdout():
        problem.solve(solver=cp.HIGHS, verbose=False)
    arch = unit2.architecture
    if problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        empty = [t.role for t in (unit1, unit2) if not t.feasible.any()]
        message = (
            "no "
            + " and no ".join(r.replace("unit", "Unit ") for r in empty)
            + " in the catalogue meets its norms"
            if empty
            else "no feasible pair"
        )
        return Selection(
            arch, objective, problem.status, False, ruled_out=ruled_out, message=message
        )
    if problem.status != cp.OPTIMAL:
        raise RuntimeError(f"HiGHS returned status {problem.status!r} for the {arch} selection")
    k1 = int(np.argmax(np.rint(z1.value)))
    k2 = int(np.argmax(np.rint(z2.value)))
    chosen = ((unit1, unit1.unit_ids[k1]), (unit2, unit2.unit_ids[k2]))
    intervals = {
        lim.quantity: table.interval(lim.quantity, uid)
        for table, uid in chosen
        for lim in table.limits
        if lim.is_ratio
    }
    ratios = {name: float(x.value) for name, x in {**x1, **x2}.items()}
    return Selection(
        arch,
        objective,
        problem.status,
        True,
        unit1.unit_ids[k1],
        unit2.unit_ids[k2],
        float(w1[k1] + w2[k2]),
        intervals,
        ratios,
        ruled_out,
    )


@dataclass(frozen=True)
class GearProposal:
    """A proposed gearbox ratio for one stage and how it was found (Eq. 2 backwards).

    ``gearbox_ratio`` is an integer when one fits the feasible interval; otherwise it is the
    multiple of ``step`` nearest the middle of the interval, and ``nearest_integer`` (outside
    the interval) is shown beside it. ``inside`` is the check of the proposal against the
    interval it comes from.
    """

    quantity: str  # "i_low" or "i_high"
    interval: tuple[float, float]  # feasible overall ratio [-]
    gearbox_ratio: float  # proposed i_I or i_II [-]
    overall_ratio: float  # gearbox_ratio * i_axle [-]
    integer_fits: bool
    nearest_integer: int  # integer nearest the middle of the interval [-]
    nearest_integer_overall: float  # nearest_integer * i_axle [-]
    step: float  # precision of a non-integer proposal [-]
    inside: bool  # overall_ratio lies in interval

    @property
    def nearest_integer_inside(self) -> bool:
        lo, hi = self.interval
        return lo <= self.nearest_integer_overall <= hi


def _step_decimals(step: float) -> int:
    """Decimals of a ratio step written in a vehicle file: 0.1 -> 1, 0.25 -> 2, 1 -> 0."""
    return max(0, -Decimal(repr(float(step))).normalize().as_tuple().exponent)


def _nearest_multiple(lo: float, hi: float, *, axle_ratio: float, step: float):
    """The multiple of ``step`` nearest the middle of [lo, hi] / i_axle whose overall ratio
    lies in [lo, hi], or None. [-]"""
    decimals = _step_decimals(step)
    middle = (lo + hi) / 2.0 / axle_ratio
    k = np.arange(np.floor(lo / axle_ratio / step) - 1, np.ceil(hi / axle_ratio / step) + 2)
    candidates = np.round(k * step, decimals)
    overall = candidates * axle_ratio
    inside = candidates[(overall >= lo) & (overall <= hi)]
    return float(inside[np.argmin(np.abs(inside - middle))]) if inside.size else None


def propose_gear_ratio(quantity: str, interval, *, axle_ratio: float, step: float) -> GearProposal:
    """The gearbox ratio of one stage for a feasible interval of its overall ratio (Eq. 2).

    An integer nearest the middle of ``interval / i_axle`` when one fits; otherwise the
    multiple of ``step`` nearest the middle that fits (``step`` / 10, / 100, ... when the
    interval is narrower than ``step``), with the nearest integer reported as outside.

    Parameters
    ----------
    quantity : str
        Name of the overall ratio (``i_low``, ``i_high``).
    interval : tuple of float
        Feasible interval of the overall ratio. [-]
    axle_ratio : float
        Axle gear ratio i_axle. [-]
    step : float
        Precision of a non-integer proposal (the vehicle file's ``gear_ratio_step``). [-]
    """
    lo, hi = (float(v) for v in interval)
    nearest_integer = int(round((lo + hi) / 2.0 / axle_ratio))
    proposal, used = _nearest_multiple(lo, hi, axle_ratio=axle_ratio, step=1.0), 1.0
    integer_fits = proposal is not None
    refinements = iter(step / 10.0**n for n in range(7))
    while proposal is None and (used := next(refinements, None)) is not None:
        proposal = _nearest_multiple(lo, hi, axle_ratio=axle_ratio, step=used)
    if proposal is None:  # an interval of (almost) no width: its middle
        proposal, used = (lo + hi) / 2.0 / axle_ratio, 0.0
    overall = float(proposal * axle_ratio)
    return GearProposal(
        quantity,
        (lo, hi),
        int(proposal) if integer_fits else proposal,
        overall,
        integer_fits,
        nearest_integer,
        float(nearest_integer * axle_ratio),
        used,
        lo <= overall <= hi,
    )


def propose_gear_ratios(
    low_interval, high_interval, *, axle_ratio: float, step: float = 0.1
) -> tuple[GearProposal, GearProposal]:
    """Gearbox ratios (i_I, i_II) for the feasible intervals of i_low and i_high (Eq. 2).

    Each stage by :func:`propose_gear_ratio`: an integer nearest the middle of the interval
    over i_axle when one fits (for the paper's HST 20 and 4), else a multiple of ``step``
    inside the interval.

    Parameters
    ----------
    low_interval, high_interval : tuple of float
        Feasible intervals of the overall ratios i_low and i_high. [-]
    axle_ratio : float
        Axle gear ratio i_axle. [-]
    step : float
        Precision of a non-integer proposal. [-]

    Returns
    -------
    tuple of GearProposal
        The proposals for i_I (i_low) and i_II (i_high).
    """
    return (
        propose_gear_ratio("i_low", low_interval, axle_ratio=axle_ratio, step=step),
        propose_gear_ratio("i_high", high_interval, axle_ratio=axle_ratio, step=step),
    )
