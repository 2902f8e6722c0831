"""Selection lookup tables: the sizing norms applied to every catalogue unit (Tables 3, 5, 6).

A :class:`UnitTable` holds, for one role (Unit 1 or Unit 2 of one architecture), a list of
:class:`Limit` objects: for each catalogue unit a lower and an upper bound on one quantity (a
ratio, or a displacement or speed the unit must provide). A unit is feasible when every lower
bound is at most its upper bound; otherwise the reason names the norm that rules it out.
Values are SI inside; the tables only label the bounds of :mod:`pstopt.sizing.intervals`
(the same the study space uses).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pstopt.domain import Vehicle
from pstopt.sizing import intervals
from pstopt.sizing.loads import GearTorques
from pstopt.units import RPM_TO_RADPS, cc_per_rev_to_m3_per_rad

#: Ratios the selection treats as continuous design variables (the rest are go/no-go checks).
RATIOS = ("i_low", "i_high", "i2", "i1")

#: Display conversion of the non-ratio quantities: (factor from SI, unit label).
DISPLAY = {
    "displacement": (1.0 / float(cc_per_rev_to_m3_per_rad(1.0)), "cc"),
    "speed": (1.0 / RPM_TO_RADPS, "rpm"),
}


def display_value(quantity: str, value):
    """A bound of ``quantity`` in display units (cc, rpm; ratios unchanged)."""
    return value * DISPLAY[quantity][0] if quantity in DISPLAY else value


def _format(quantity: str, value: float) -> str:
    if quantity in DISPLAY:
        return f"{display_value(quantity, value):.4g} {DISPLAY[quantity][1]}"
    return f"{value:.4g}"


@dataclass(frozen=True)
class Limit:
    """Bounds ``lower <= quantity <= upper`` per catalogue unit, with the norm behind each."""

    quantity: str  # "i_low", "i_high", "i2", "i1", "displacement" or "speed"
    lower: np.ndarray  # per unit, SI
    upper: np.ndarray  # per unit, SI
    lower_norm: str  # what sets the lower bound, e.g. "torque norm, Eq. (4)"
    upper_norm: str  # what sets the upper bound

    @property
    def is_ratio(self) -> bool:
        return self.quantity in RATIOS

    @property
    def feasible(self) -> np.ndarray:
        return self.lower <= self.upper

    def reason(self, k: int) -> str:
        """Why unit ``k`` fails this limit ("" when it does not)."""
        if self.feasible[k]:
            return ""
        return (
            f"{self.quantity} needs >= {_format(self.quantity, self.lower[k])} "
            f"({self.lower_norm}) but <= {_format(self.quantity, self.upper[k])} "
            f"({self.upper_norm})"
        )


@dataclass(frozen=True)
class UnitTable:
    """The sizing norms of one role (Unit 1 or Unit 2 of an architecture) for every unit."""

    title: str
    architecture: str  # "hst" or "pst"
    role: str  # "unit1" or "unit2"
    unit_ids: tuple[str, ...]
    displacement: np.ndarray  # full displacement per unit [m^3/rad]
    max_speed: np.ndarray  # maximum speed per unit [rad/s]
    limits: tuple[Limit, ...]

    @property
    def feasible(self) -> np.ndarray:
        """Whether each unit meets every norm. [bool]"""
        return np.logical_and.reduce([lim.feasible for lim in self.limits])

    @property
    def reasons(self) -> list[str]:
        """Per unit, the norms that rule it out ("" for a feasible unit)."""
        return [
            "; ".join(r for r in (lim.reason(k) for lim in self.limits) if r)
            for k in range(len(self.unit_ids))
        ]

    def limit(self, quantity: str) -> Limit:
        for lim in self.limits:
            if lim.quantity == quantity:
                return lim
        raise KeyError(quantity)

    def interval(self, quantity: str, unit_id: str) -> tuple[float, float]:
        """Feasible interval of ``quantity`` for one unit. [SI]"""
        k = self.unit_ids.index(unit_id)
        lim = self.limit(quantity)
        return float(lim.lower[k]), float(lim.upper[k])


def unit_arrays(units: pd.DataFrame) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Unit ids, displacement [m^3/rad] and maximum speed [rad/s] from a catalogue table.

    ``units`` is indexed by unit id with columns ``displacement_cc`` and ``max_speed_rpm``
    (as ``Catalog.units``).
    """
    ids = tuple(str(i) for i in units.index)
    displacement = cc_per_rev_to_m3_per_rad(units["displacement_cc"].to_numpy(dtype=float))
    return ids, displacement, units["max_speed_rpm"].to_numpy(dtype=float) * RPM_TO_RADPS


def _broadcast(value, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()


def hst_unit2_table(vehicle: Vehicle, units: pd.DataFrame, torques: GearTorques) -> UnitTable:
    """HST Unit 2 and gearbox, Eqs. (3)-(4): the intervals of i_low and i_high (Table 3).

    Parameters
    ----------
    vehicle : pstopt.domain.Vehicle
        Specification (Table 1).
    units : pandas.DataFrame
        Catalogue units indexed by id (``displacement_cc``, ``max_speed_rpm``).
    torques : GearTorques
        Required wheel torques M_III (low gear) and M_I (high gear). [N m]

    Returns
    -------
    UnitTable
        Limits ``i_low`` and ``i_high`` per unit.
    """
    ids, disp, speed = unit_arrays(units)
    b = intervals.unit2_gear_bounds(
        vehicle, torques, disp, speed, efficiency=intervals.hst_unit2_efficiency(vehicle.efficiency)
    )
    return UnitTable(
        "HST Unit 2 and gearbox, Eqs. (3)-(4) (paper Table 3)",
        "hst",
        "unit2",
        ids,
        disp,
        speed,
        (
            Limit(
                "i_low",
                b.low_min,
                b.low_max,
                "torque norm Eq. (4) at max torque",
                "speed norm Eq. (3) at shifting speed",
            ),
            Limit(
                "i_high",
                b.high_min,
                b.high_max,
                "torque norm Eq. (4) at max acceleration",
                "speed norm Eq. (3) at max speed",
            ),
        ),
    )


def hst_unit1_table(vehicle: Vehicle, units: pd.DataFrame) -> UnitTable:
    """HST Unit 1, Eq. (5): displacement to take the engine power, and speed n_E <= n_1max.

    Parameters
    ----------
    vehicle : pstopt.domain.Vehicle
        Specification (Table 1).
    units : pandas.DataFrame
        Catalogue units indexed by id.

    Returns
    -------
    UnitTable
        Limits ``displacement`` (Eq. 5 minimum vs the unit's) and ``speed`` (rated engine speed
        vs the unit's maximum) per unit.
    """
    ids, disp, speed = unit_arrays(units)
    n = len(ids)
    d_min = intervals.hst_unit1_min_displacement(vehicle)
    return UnitTable(
        "HST Unit 1, Eq. (5)",
        "hst",
        "unit1",
        ids,
        disp,
        speed,
        (
            Limit(
                "displacement",
                _broadcast(d_min, n),
                disp,
                "engine power, Eq. (5)",
                "unit's full displacement",
            ),
            Limit(
                "speed",
                _broadcast(vehicle.rated_speed_radps, n),
                speed,
                "Unit 1 turns at the rated engine speed",
                "unit's max speed",
            ),
        ),
    )


def pst_unit2_table(
    vehicle: Vehicle,
    units: pd.DataFrame,
    torques: GearTorques,
    *,
    low_ratio: float,
    high_ratio: float,
) -> UnitTable:
    """PST Unit 2 and split gear 2, Eqs. (8)-(9): the interval of i2 (Table 5).

    Parameters
    ----------
    vehicle : pstopt.domain.Vehicle
        Specification (Table 1).
    units : pandas.DataFrame
        Catalogue units indexed by id.
    torques : GearTorques
        Required wheel torques M_III and M_I. [N m]
    low_ratio, high_ratio : float
        Overall ratios i_low, i_high of the chosen gearbox, Eq. (2). [-]

    Returns
    -------
    UnitTable
        Limit ``i2`` per unit.
    """
    ids, disp, speed = unit_arrays(units)
    lower, upper = intervals.pst_split_ratio_2_interval(
        vehicle, torques, disp, speed, low_ratio, high_ratio
    )
    return UnitTable(
        "PST Unit 2 and split gear i2, Eqs. (8)-(9) (paper Table 5)",
        "pst",
        "unit2",
        ids,
        disp,
        speed,
        (Limit("i2", lower, upper, "torque norm Eq. (9)", "speed norm Eq. (8)"),),
    )


def pst_unit1_table(vehicle: Vehicle, units: pd.DataFrame, *, planetary_ratio: float) -> UnitTable:
    """PST Unit 1 and split gear 1, Eqs. (10)-(11): the interval of i1 (Table 6).

    Parameters
    ----------
    vehicle : pstopt.domain.Vehicle
        Specification (Table 1).
    units : pandas.DataFrame
        Catalogue units indexed by id.
    planetary_ratio : float
        Planetary ratio i_o, Eq. (7). [-]

    Returns
    -------
    UnitTable
        Limit ``i1`` per unit.
    """
    ids, disp, speed = unit_arrays(units)
    lower, upper = intervals.pst_split_ratio_1_interval(vehicle, disp, speed, planetary_ratio)
    return UnitTable(
        "PST Unit 1 and split gear i1, Eqs. (10)-(11) (paper Table 6)",
        "pst",
        "unit1",
        ids,
        disp,
        speed,
        (Limit("i1", lower, upper, "speed norm Eq. (10)", "torque norm Eq. (11)"),),
    )
