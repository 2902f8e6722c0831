"""Turning designs from the catalogue into a :class:`pstopt.domain.DesignBatch`."""

from __future__ import annotations

import numpy as np

from pstopt.domain import WILSON_KEYS, Design, DesignBatch
from pstopt.errors import InputError, Problem
from pstopt.units import RPM_TO_RADPS, cc_per_rev_to_m3_per_rad


def unit_table(catalog) -> dict:
    """Per-unit arrays keyed by unit id: displacement [m^3/rad], max speed [rad/s], Wilson coefficients."""
    units = catalog.units
    models = {name: catalog.loss_model(name) for name in units["loss_model"].unique()}
    for name, spec in models.items():
        if spec.form != "wilson":
            raise InputError(Problem(name, None, "form", "the quasi-static kernel needs the 'wilson' form",
                                     spec.form))
    return {
        uid: (cc_per_rev_to_m3_per_rad(float(row["displacement_cc"])),
              float(row["max_speed_rpm"]) * RPM_TO_RADPS,
              np.array([models[row["loss_model"]].params[k] for k in WILSON_KEYS], float))
        for uid, row in units.iterrows()
    }


def batch_from_designs(designs: list[Design], catalog) -> DesignBatch:
    """Arrays for a list of designs; HSTs get neutral PST fields (ignored by the solver)."""
    units = unit_table(catalog)
    n_gears = max(len(d.gearbox_ratios) for d in designs)
    for d in designs:
        for uid in (d.unit1, d.unit2):
            if uid not in units:
                raise InputError(Problem(d.name, None, "unit", "unknown unit id", uid))
    u1 = [units[d.unit1] for d in designs]
    u2 = [units[d.unit2] for d in designs]
    pst = [d.architecture == "pst" for d in designs]
    return DesignBatch(
        names=tuple(d.name for d in designs),
        is_pst=np.array(pst),
        displacement1_m3rad=np.array([u[0] for u in u1]),
        displacement2_m3rad=np.array([u[0] for u in u2]),
        max_speed1_radps=np.array([u[1] for u in u1]),
        max_speed2_radps=np.array([u[1] for u in u2]),
        loss1=np.array([u[2] for u in u1]),
        loss2=np.array([u[2] for u in u2]),
        gear_ratios=np.array([list(d.gearbox_ratios) + [d.gearbox_ratios[-1]] * (n_gears - len(d.gearbox_ratios))
                              for d in designs], float),
        axle_ratio=np.array([d.axle_ratio for d in designs], float),
        planetary_ratio=np.array([d.planetary_ratio if p else 1.0 for d, p in zip(designs, pst)], float),
        split_ratio_1=np.array([d.split_ratio_1 if p else 1.0 for d, p in zip(designs, pst)], float),
        split_ratio_2=np.array([d.split_ratio_2 if p else 1.0 for d, p in zip(designs, pst)], float),
        engine_speed_radps=np.array([d.engine_speed_rpm * RPM_TO_RADPS for d in designs], float),
    )
