"""What ``pstopt size`` shows, as plain JSON-ready data in display units (paper Section 3).

:func:`size_summary` runs the procedure of :mod:`pstopt.sizing.procedure` for one vehicle over
a catalogue: the load scenarios (Table 2, Eq. 1), the Unit 2 and Unit 1 lookup tables of the HST
(Table 3, Eq. 5) and the PST (Tables 5, 6) with feasibility per unit, the planetary ratio i_o
(Eq. 7) and whether it can be built, the MILP selections, and the check of the paper's printed
values (which uses the paper's own inputs). Keys carry their units.
"""

from __future__ import annotations

import math

from pstopt.catalog import PAPER_VEHICLE, load_catalog
from pstopt.sizing.loads import gear_torques, load_scenarios
from pstopt.sizing.paper_check import paper_check as paper_check_rows
from pstopt.sizing.paper_check import paper_remarks, table7_planetary
from pstopt.sizing.planetary import PlanetaryCheck
from pstopt.sizing.procedure import size_hst, size_pst
from pstopt.sizing.select import Selection
from pstopt.sizing.tables import DISPLAY, UnitTable, display_value

#: Unit of each selection objective's value. [cc], [relative], [kg]
OBJECTIVE_UNITS = {"displacement": "cc", "cost": "relative", "mass": "kg"}


def _table_rows(table: UnitTable) -> list[dict]:
    rows = []
    for k, (unit, ok, reason) in enumerate(zip(table.unit_ids, table.feasible, table.reasons)):
        row = {
            "unit": unit,
            "displacement_cc": float(display_value("displacement", table.displacement[k])),
            "max_speed_rpm": float(display_value("speed", table.max_speed[k])),
        }
        for lim in table.limits:
            if lim.is_ratio:
                row[f"{lim.quantity}_min"] = float(lim.lower[k])
                row[f"{lim.quantity}_max"] = float(lim.upper[k])
            else:
                row[f"required_{lim.quantity}_{DISPLAY[lim.quantity][1]}"] = float(
                    display_value(lim.quantity, lim.lower[k])
                )
        row.update(feasible=bool(ok), reason=reason)
        rows.append(row)
    return rows


def _selection(sel: Selection) -> dict:
    return {
        "feasible": sel.feasible,
        "status": sel.status,
        "objective": sel.objective,
        f"objective_value_{OBJECTIVE_UNITS[sel.objective]}": sel.objective_value,
        "unit1": sel.unit1,
        "unit2": sel.unit2,
        "intervals": {q: list(v) for q, v in sel.intervals.items()},
        "solver_ratios": sel.ratios,
        "ruled_out": sel.ruled_out,
        "message": sel.message,
    }


def _planetary(check: PlanetaryCheck) -> dict:
    return {
        "planetary_ratio": check.planetary_ratio,
        "buildable": check.buildable,
        "arrangements": [
            {
                "arrangement": a.name,
                "swapped": a.swapped,
                "required_ring_over_sun": a.required_ring_over_sun,
                "buildable": a.buildable,
                "reason": a.reason,
                "nearest_tooth_sets": [
                    {
                        "sun_teeth": t.sun,
                        "planet_teeth": t.planet,
                        "ring_teeth": t.ring,
                        "planets": list(t.planets),
                        "planetary_ratio": t.planetary_ratio,
                        "error": t.error,
                        "relative_error": t.relative_error,
                    }
                    for t in a.nearest
                ],
            }
            for a in check.arrangements
        ],
    }


def _checks(checks) -> list[dict]:
    return [
        {
            "quantity": c.quantity,
            "value": c.value,
            "interval": list(c.interval),
            "norms": c.norms,
            "ok": c.ok,
        }
        for c in checks
    ]


def _proposals(proposals) -> list[dict]:
    return [
        {
            "quantity": p.quantity,
            "interval": list(p.interval),
            "gearbox_ratio": p.gearbox_ratio,
            "overall_ratio": p.overall_ratio,
            "integer_fits": p.integer_fits,
            "nearest_integer": p.nearest_integer,
            "nearest_integer_overall": p.nearest_integer_overall,
            "nearest_integer_inside": p.nearest_integer_inside,
            "step": p.step,
            "inside": p.inside,
        }
        for p in proposals or ()
    ]


def is_paper_vehicle(vehicle) -> bool:
    """Whether ``vehicle`` is the paper's 10 t loader (the paper check concerns only it)."""
    return vehicle.name == PAPER_VEHICLE


def size_summary(
    vehicle, catalog, *, objective: str = "displacement", paper_check: bool | None = None
) -> dict:
    """Everything ``pstopt size`` shows, as JSON-ready data in display units.

    ``paper_check``: include the check of the paper's printed values (the paper's inputs);
    default only for the paper's vehicle.
    """
    scenarios = load_scenarios(vehicle)
    torques = gear_torques(scenarios)
    hst = size_hst(vehicle, catalog.units, torques, objective=objective)
    summary = {
        "vehicle": {
            "name": vehicle.name,
            "description": vehicle.description,
            "source": vehicle.source,
        },
        "objective": objective,
        "load_scenarios": [
            {
                "scenario": s.name,
                "description": s.description,
                "total_mass_kg": s.total_mass,
                "acceleration_mps2": s.acceleration,
                "grade": s.grade,
                "slope_angle_deg": math.degrees(s.slope_angle),
                "rolling_resistance": s.rolling_resistance,
                "pull_force_n": s.pull_force,
                "wheel_torque_nm": s.wheel_torque,
            }
            for s in scenarios
        ],
        "gear_torques_nm": {"low": torques.low, "high": torques.high},
        "hst": {
            "unit2": _table_rows(hst.unit2),
            "unit1": _table_rows(hst.unit1),
            "selection": _selection(hst.selection),
            "gear_ratios": None
            if hst.gear_ratios is None
            else {
                "i_I": hst.gear_ratios[0],
                "i_II": hst.gear_ratios[1],
                "i_low": hst.low_ratio,
                "i_high": hst.high_ratio,
            },
            "gear_proposals": _proposals(hst.gear_proposals),
            "checks": _checks(hst.checks),
            "checked": hst.checked,
        },
        "pst": None,
    }
    if hst.low_ratio is not None:
        pst = size_pst(
            vehicle,
            catalog.units,
            torques,
            catalog.planetary_rules,
            low_ratio=hst.low_ratio,
            high_ratio=hst.high_ratio,
            objective=objective,
        )
        summary["pst"] = {
            "i_low": pst.low_ratio,
            "i_high": pst.high_ratio,
            "planetary_ratio": pst.planetary_ratio,
            "planetary": _planetary(pst.planetary),
            "unit2": _table_rows(pst.unit2),
            "unit1": _table_rows(pst.unit1),
            "selection": _selection(pst.selection),
            "gearbox_checked": hst.checked,
            "checks": _checks(pst.checks),
            "checked": hst.checked and all(c.ok for c in pst.checks),
        }
    if paper_check if paper_check is not None else is_paper_vehicle(vehicle):
        summary["paper_check"] = paper_check_rows()
        summary["paper_remarks"] = paper_remarks()
        summary["paper_table7_planetary"] = _planetary(
            table7_planetary(load_catalog().planetary_rules)
        )
    return summary
