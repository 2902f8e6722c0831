"""Check the paper's printed sizing values (Tables 2, 3, 5, 6, Eqs. 5 and 7) against the equations.

Each check takes the paper's inputs (Table 1, the vehicle ``paper-10t`` of the default catalogue)
and the *printed* values of the earlier steps it depends on (Table 3 and Table 5 use the printed
M_I = 4732 and M_III = 30446 N m, Eq. (7) and Table 5 the chosen i_low = 85, i_high = 17,
Table 6 the printed i_o = 0.66), so that one disagreement does not cascade. A printed value
agrees when the computed one is within one unit of its last printed digit (the paper truncates
some values and rounds others), Table 2 within 0.5 %. For every value the check also tries the
other readings listed in ``paper_printed.toml`` and says which of them reproduce the printed
figure, which names the likely cause of a disagreement.

    >>> from pstopt.sizing.paper_check import paper_check
    >>> [e["item"] for e in paper_check() if not e["agrees"]][:2]
    ['Table 2, scenario II: wheel torque [N m]', 'Table 2, scenario III: wheel torque [N m]']
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from decimal import ROUND_DOWN, ROUND_HALF_UP, Decimal
from pathlib import Path
from collections.abc import Callable

import pandas as pd

from pstopt.catalog import load_catalog
from pstopt.domain import Vehicle
from pstopt.sizing import intervals
from pstopt.sizing.loads import GearTorques, Scenario, load_scenarios
from pstopt.sizing.planetary import PlanetaryCheck, check_planetary_ratio
from pstopt.sizing.tables import display_value, hst_unit2_table, pst_unit1_table, pst_unit2_table

PRINTED_FILE = Path(__file__).resolve().parent / "paper_printed.toml"

#: Table column in paper_printed.toml -> (limit quantity, bound) of the lookup tables.
COLUMNS = {
    "min_i_low": ("i_low", "lower"),
    "max_i_low": ("i_low", "upper"),
    "min_i_high": ("i_high", "lower"),
    "max_i_high": ("i_high", "upper"),
    "min_i2": ("i2", "lower"),
    "max_i2": ("i2", "upper"),
    "min_i1": ("i1", "lower"),
    "max_i1": ("i1", "upper"),
}


def load_printed(path: str | Path = PRINTED_FILE) -> dict:
    """The printed values and the paper's choices (``paper_printed.toml``)."""
    with open(path, "rb") as fh:
        return tomllib.load(fh)


@dataclass(frozen=True)
class Reading:
    """One reading of the paper's inputs: a vehicle, the printed inputs, a scenario transform."""

    label: str
    vehicle: Vehicle
    given: dict  # printed values of earlier steps used as inputs
    scenario: Callable[[Scenario], Scenario] = field(default=lambda s: s)


def _given(printed: dict) -> dict:
    torques = printed["table2"]["wheel_torque_nm"]
    choices = printed["choices"]
    return {
        "torques": GearTorques(low=float(torques["III"]), high=float(torques["I"])),
        "low_ratio": choices["low_ratio"],
        "high_ratio": choices["high_ratio"],
        "planetary_ratio": float(printed["eq7"]["planetary_ratio"]),
    }


def _units(section: dict) -> pd.DataFrame:
    ids = [f"{d:g} cc" for d in section["displacement_cc"]]
    return pd.DataFrame(
        {"displacement_cc": section["displacement_cc"], "max_speed_rpm": section["max_speed_rpm"]},
        index=ids,
    )


def _table_values(section: dict, table) -> dict:
    values = {}
    for column, (quantity, bound) in COLUMNS.items():
        if column in section:
            limit = table.limit(quantity)
            for k, unit in enumerate(table.unit_ids):
                values[(unit, column)] = float(getattr(limit, bound)[k])
    return values


# --- the checked steps: each maps a reading to {key: computed value} ---------------------------
def _table2(section, r: Reading) -> dict:
    return {(s.name,): r.scenario(s).wheel_torque for s in load_scenarios(r.vehicle)}


def _table3(section, r: Reading) -> dict:
    return _table_values(section, hst_unit2_table(r.vehicle, _units(section), r.given["torques"]))


def _eq5(section, r: Reading) -> dict:
    d_min = intervals.hst_unit1_min_displacement(r.vehicle)
    return {(): float(display_value("displacement", d_min))}


def _eq7(section, r: Reading) -> dict:
    return {
        (): float(
            intervals.mechanical_point_planetary_ratio(
                r.vehicle, r.given["low_ratio"], r.given["high_ratio"]
            )
        )
    }


def _table5(section, r: Reading) -> dict:
    return _table_values(
        section,
        pst_unit2_table(
            r.vehicle,
            _units(section),
            r.given["torques"],
            low_ratio=r.given["low_ratio"],
            high_ratio=r.given["high_ratio"],
        ),
    )


def _table6(section, r: Reading) -> dict:
    return _table_values(
        section,
        pst_unit1_table(r.vehicle, _units(section), planetary_ratio=r.given["planetary_ratio"]),
    )


def _readings(printed: dict, vehicle: Vehicle) -> dict[str, list[Reading]]:
    """The other readings tried for each step."""
    given = _given(printed)
    alt = printed["readings"]
    dp = Reading(
        f"at {alt['max_dp_bar']:g} bar instead of {vehicle.max_dp_bar:g} bar",
        replace(vehicle, max_dp_bar=alt["max_dp_bar"]),
        given,
    )
    gravity = [
        Reading(f"g = {g:g} m/s2", replace(vehicle, gravity_mps2=g), given)
        for g in alt["gravity_mps2"]
    ]
    swapped = GearTorques(low=given["torques"].high, high=given["torques"].low)
    return {
        "table2": [
            *gravity,
            Reading(
                f"slope {vehicle.max_slope:.0%} read as {vehicle.max_slope:g} rad",
                vehicle,
                given,
                lambda s: replace(s, slope_angle=s.grade),
            ),
            Reading(
                "acceleration divided by r (a = v / (t r), the wheel's angular "
                "acceleration taken as linear)",
                vehicle,
                given,
                lambda s: replace(s, acceleration=s.acceleration / s.rolling_radius),
            ),
        ],
        "table3": [dp],
        "eq5": [dp],
        "eq7": [],
        "table5": [
            Reading(
                "Eq. (9) as printed (M_I with i_low, M_III with i_high)",
                vehicle,
                {**given, "torques": swapped},
            ),
            dp,
        ],
        "table6": [dp],
        "text_3_3_3": [dp],
    }


STEPS = {
    "table2": _table2,
    "table3": _table3,
    "eq5": _eq5,
    "eq7": _eq7,
    "table5": _table5,
    "table6": _table6,
    "text_3_3_3": _table6,
}


# --- comparing ------------------------------------------------------------------------------------
def _printed_entries(name: str, section: dict):
    """(key, item label, printed string) of every printed value of a section."""
    ref = section["reference"]
    if name == "table2":
        for scenario, text in section["wheel_torque_nm"].items():
            yield (scenario,), f"{ref}, scenario {scenario}: wheel torque [N m]", text
    elif name == "eq5":
        yield (
            (),
            f"{ref}: HST Unit 1 minimum displacement [cc]",
            section["unit1_min_displacement_cc"],
        )
    elif name == "eq7":
        yield (), f"{ref}: planetary ratio i_o [-]", section["planetary_ratio"]
    else:
        for column in COLUMNS:
            for d, text in zip(section["displacement_cc"], section.get(column, ())):
                q = COLUMNS[column][0]
                yield (f"{d:g} cc", column), f"{ref}, {d:g} cc: {column[:3]} {q} [-]", text


def _digit(printed: str) -> Decimal:
    """One unit of the printed figure's last digit."""
    return Decimal(1).scaleb(Decimal(printed).as_tuple().exponent)


def _quantize(value: float, printed: str, rounding) -> Decimal:
    return Decimal(repr(value)).quantize(_digit(printed), rounding=rounding)


def within_last_digit(value: float, printed: str) -> bool:
    """Whether ``value`` is within one unit of the printed figure's last digit."""
    return abs(Decimal(repr(value)) - Decimal(printed)) <= _digit(printed)


def match(value: float, printed: str) -> str:
    """How ``value`` matches the printed figure: "rounded", "truncated", "last digit" or ""."""
    if _quantize(value, printed, ROUND_HALF_UP) == Decimal(printed):
        return "rounded"
    if _quantize(value, printed, ROUND_DOWN) == Decimal(printed):
        return "truncated"
    return "last digit" if within_last_digit(value, printed) else ""


def _note(printed: str, computed: float, agrees: bool, tolerance_rel, alternatives) -> str:
    deviation = (computed - float(printed)) / float(printed)
    how = match(computed, printed)
    if how == "rounded":
        verdict = "agrees (rounded)"
    elif how == "truncated":
        verdict = "agrees when truncated, not rounded"
    elif agrees:
        verdict = (
            f"agrees within {tolerance_rel:.1%} ({deviation:+.2%})"
            if tolerance_rel
            else f"agrees within one unit of the last digit ({deviation:+.2%})"
        )
    else:
        verdict = f"DISAGREES: computed is {deviation:+.2%} off"
    parts = [verdict]
    reproduced = False
    for label, alt in alternatives:
        if abs(alt - computed) <= abs(computed) * 1e-12:
            continue  # this reading does not change the value
        alt_how = match(alt, printed)
        reproduced |= bool(alt_how)
        outcome = {
            "rounded": "reproduces the printed value",
            "truncated": "reproduces the printed value when truncated",
            "last digit": "reproduces the printed value to one unit of its last digit",
            "": "does not reproduce it",
        }[alt_how]
        parts.append(f"{label}: {alt:.5g} ({outcome})")
    if not agrees and not reproduced:
        parts.append("no reading tried reproduces it")
    return "; ".join(parts)


def paper_check(printed: dict | None = None, vehicle: Vehicle | None = None) -> list[dict]:
    """Every printed value of Tables 2, 3, 5, 6 and Eqs. (5), (7) against the equations.

    Parameters
    ----------
    printed : dict, optional
        Printed values (``load_printed()`` by default).
    vehicle : pstopt.domain.Vehicle, optional
        The paper's inputs (Table 1); the default catalogue's ``paper-10t`` by default.

    Returns
    -------
    list of dict
        One entry per printed value: ``item``, ``reference``, ``printed`` (and
        ``printed_text``, the figure as printed), ``computed``,
        ``agrees``, ``match`` ("rounded", "truncated", "last digit", "tolerance" or "") and
        ``note`` (the rounding that matches, other readings tried and whether they reproduce
        the printed figure).
    """
    printed = load_printed() if printed is None else printed
    vehicle = load_catalog().vehicle(printed["vehicle"]) if vehicle is None else vehicle
    base = Reading("as printed", vehicle, _given(printed))
    readings = _readings(printed, vehicle)
    entries = []
    for name, step in STEPS.items():
        section = printed[name]
        computed = step(section, base)
        tried = [(r.label, step(section, r)) for r in readings[name]]
        tolerance_rel = section.get("tolerance_rel")
        for key, item, text in _printed_entries(name, section):
            value = computed[key]
            agrees = (
                abs(value - float(text)) <= tolerance_rel * float(text)
                if tolerance_rel
                else within_last_digit(value, text)
            )
            note = _note(
                text,
                value,
                agrees,
                tolerance_rel,
                [(label, values[key]) for label, values in tried],
            )
            if "note" in section:
                note = f"{note}; {section['note']}"
            how = match(value, text) or ("tolerance" if agrees else "")
            entries.append(
                {
                    "item": item,
                    "reference": section["reference"],
                    "printed": float(text),
                    "printed_text": text,
                    "computed": value,
                    "agrees": bool(agrees),
                    "match": how,
                    "note": note,
                }
            )
    return entries


def paper_remarks(printed: dict | None = None) -> list[dict]:
    """Other things noticed in the paper (typos, swapped labels), from ``paper_printed.toml``."""
    printed = load_printed() if printed is None else printed
    return [dict(r) for r in printed.get("remarks", [])]


def table7_planetary(rules: dict, printed: dict | None = None) -> PlanetaryCheck:
    """Realisability of the PST's printed planetary ratio (Table 7, i_o = 0.66)."""
    printed = load_printed() if printed is None else printed
    return check_planetary_ratio(printed["choices"]["planetary_ratio"], rules)
