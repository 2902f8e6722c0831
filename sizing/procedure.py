"""The paper's sizing procedure, Section 3, for one vehicle and catalogue: HST, then PST.

>>> from pstopt.catalog import load_catalog
>>> from pstopt.sizing.procedure import size_transmissions
>>> cat = load_catalog()
>>> hst, pst = size_transmissions(cat.vehicle("paper-10t"), cat.units, cat.planetary_rules)
>>> hst.selection.unit1, hst.selection.unit2, hst.gear_ratios
('S90-075', 'S90-075', (20, 4))
>>> pst.selection.unit1, pst.selection.unit2
('S90-042', 'S90-075')
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from pstopt.domain import Vehicle
from pstopt.sizing import intervals, norms
from pstopt.sizing.loads import GearTorques, gear_torques, load_scenarios
from pstopt.sizing.planetary import PlanetaryCheck, check_planetary_ratio
from pstopt.sizing.select import GearProposal, Selection, propose_gear_ratios, select_units
from pstopt.sizing.tables import (
    UnitTable,
    hst_unit1_table,
    hst_unit2_table,
    pst_unit1_table,
    pst_unit2_table,
)

#: Slack of the MILP's continuous ratios at an interval's edge: HiGHS's default primal
#: feasibility tolerance (1e-7) with a margin. [-]
SOLVER_TOLERANCE = 1e-6


@dataclass(frozen=True)
class ProposalCheck:
    """A proposed ratio checked against the interval its norms give, evaluated afresh."""

    quantity: str  # "i_low", "i_high", "i2", "i1"
    value: float  # the proposal [-]
    interval: tuple[float, float]  # feasible interval from the norms [-]
    norms: str  # the norms and the unit they were evaluated for
    tolerance: float = 0.0  # absolute slack of a solver's point [-]

    @property
    def ok(self) -> bool:
        lo, hi = self.interval
        return lo - self.tolerance <= self.value <= hi + self.tolerance


@dataclass(frozen=True)
class HstSizing:
    """HST sizing (Section 3.2): lookup tables, MILP selection and proposed gearbox ratios."""

    unit2: UnitTable
    unit1: UnitTable
    selection: Selection
    gear_ratios: tuple[float, float] | None  # proposed (i_I, i_II); None when infeasible
    low_ratio: float | None  # i_low = i_I i_axle, Eq. (2)
    high_ratio: float | None  # i_high = i_II i_axle
    gear_proposals: tuple[GearProposal, GearProposal] | None = None
    checks: tuple[ProposalCheck, ...] = ()

    @property
    def checked(self) -> bool:
        """Whether every proposed ratio lies in the interval of its norms."""
        return bool(self.checks) and all(c.ok for c in self.checks)


@dataclass(frozen=True)
class PstSizing:
    """PST sizing (Section 3.3) for given gearbox ratios: i_o, its realisability, tables, MILP."""

    low_ratio: float
    high_ratio: float
    planetary_ratio: float  # i_o, Eq. (7)
    planetary: PlanetaryCheck
    unit2: UnitTable
    unit1: UnitTable
    selection: Selection
    checks: tuple[ProposalCheck, ...] = ()


def check_proposals(
    table_of_unit, unit_id: str, proposals: dict, norms: str, *, tolerance: float = 0.0
) -> tuple[ProposalCheck, ...]:
    """Each proposed ratio against the norms of ``table_of_unit(unit_id)``, evaluated afresh."""
    table = table_of_unit(unit_id)
    return tuple(
        ProposalCheck(q, float(v), table.interval(q, unit_id), f"{norms}, {unit_id}", tolerance)
        for q, v in proposals.items()
    )


def size_hst(
    vehicle: Vehicle, units: pd.DataFrame, torques: GearTorques, *, objective: str = "displacement"
) -> HstSizing:
    """Size the HST: Unit 2 and gearbox (Eqs. 3-4), Unit 1 (Eq. 5), MILP selection.

    Parameters
    ----------
    vehicle : pstopt.domain.Vehicle
        Specification (Table 1).
    units : pandas.DataFrame
        Catalogue units indexed by id.
    torques : GearTorques
        Required wheel torques (Table 2). [N m]
    objective : {"displacement", "cost", "mass"}
        Selection objective.

    Returns
    -------
    HstSizing
    """
    unit2 = hst_unit2_table(vehicle, units, torques)
    unit1 = hst_unit1_table(vehicle, units)
    selection = select_units(unit1, unit2, units, objective=objective)
    if not selection.feasible:
        return HstSizing(unit2, unit1, selection, None, None, None)
    proposals = propose_gear_ratios(
        selection.intervals["i_low"],
        selection.intervals["i_high"],
        axle_ratio=vehicle.axle_ratio,
        step=vehicle.gear_ratio_step,
    )
    gears = tuple(p.gearbox_ratio for p in proposals)
    low, high = (float(norms.overall_ratio(g, vehicle.axle_ratio)) for g in gears)
    checks = check_proposals(
        lambda uid: hst_unit2_table(vehicle, units.loc[[uid]], torques),
        selection.unit2,
        {"i_low": low, "i_high": high},
        "Eqs. (3)-(4)",
    )
    return HstSizing(unit2, unit1, selection, gears, low, high, proposals, checks)


def size_pst(
    vehicle: Vehicle,
    units: pd.DataFrame,
    torques: GearTorques,
    rules: dict,
    *,
    low_ratio: float,
    high_ratio: float,
    objective: str = "displacement",
) -> PstSizing:
    """Size the PST for given gearbox ratios: i_o (Eq. 7), Unit 2/i2 (Eqs. 8-9), Unit 1/i1 (10-11).

    Parameters
    ----------
    vehicle : pstopt.domain.Vehicle
        Specification (Table 1).
    units : pandas.DataFrame
        Catalogue units indexed by id.
    torques : GearTorques
        Required wheel torques (Table 2). [N m]
    rules : dict
        Planetary rules (``Catalog.planetary_rules``).
    low_ratio, high_ratio : float
        Overall ratios i_low and i_high of the gearbox shared with the HST, Eq. (2). [-]
    objective : {"displacement", "cost", "mass"}
        Selection objective.

    Returns
    -------
    PstSizing
    """
    i_o = float(intervals.mechanical_point_planetary_ratio(vehicle, low_ratio, high_ratio))
    unit2 = pst_unit2_table(vehicle, units, torques, low_ratio=low_ratio, high_ratio=high_ratio)
    unit1 = pst_unit1_table(vehicle, units, planetary_ratio=i_o)
    selection = select_units(unit1, unit2, units, objective=objective)
    checks = (
        ()
        if not selection.feasible
        else (
            check_proposals(
                lambda uid: pst_unit2_table(
                    vehicle, units.loc[[uid]], torques, low_ratio=low_ratio, high_ratio=high_ratio
                ),
                selection.unit2,
                {"i2": selection.ratios["i2"]},
                "Eqs. (8)-(9)",
                tolerance=SOLVER_TOLERANCE,
            )
            + check_proposals(
                lambda uid: pst_unit1_table(vehicle, units.loc[[uid]], planetary_ratio=i_o),
                selection.unit1,
                {"i1": selection.ratios["i1"]},
                "Eqs. (10)-(11)",
                tolerance=SOLVER_TOLERANCE,
            )
        )
    )
    return PstSizing(
        low_ratio,
        high_ratio,
        i_o,
        check_planetary_ratio(i_o, rules),
        unit2,
        unit1,
        selection,
        checks,
    )


def size_transmissions(
    vehicle: Vehicle, units: pd.DataFrame, rules: dict, *, objective: str = "displacement"
) -> tuple[HstSizing, PstSizing | None]:
    """The whole procedure: load scenarios, HST sizing, then the PST on the HST's gearbox.

    Returns the PST as None when the HST has no feasible selection (no gearbox ratios).
    """
    torques = gear_torques(load_scenarios(vehicle))
    hst = size_hst(vehicle, units, torques, objective=objective)
    if hst.low_ratio is None:
        return hst, None
    return hst, size_pst(
        vehicle,
        units,
        torques,
        rules,
        low_ratio=hst.low_ratio,
        high_ratio=hst.high_ratio,
        objective=objective,
    )
