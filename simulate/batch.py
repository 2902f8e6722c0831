"""Turning designs from the catalogue into a :class:`pstopt.domain.DesignBatch`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pstopt.catalog.schemas import RATIO_KEYS
from pstopt.domain import WILSON_KEYS, Design, DesignBatch
from pstopt.kinematics import batch_kinematics
from pstopt.simulate import polynomial
from pstopt.sizing.design_table import designs_table, gear_ratios
from pstopt.errors import InputError, Problem
from pstopt.units import RPM_TO_RADPS, cc_per_rev_to_m3_per_rad


#: Wilson coefficients that give no loss: the Wilson part of a unit on the polynomial model.
NO_WILSON_LOSS = np.array([0.0, 0.0, 0.0, 0.0, 1.0, np.inf, 1.0])


def unit_table(catalog) -> dict:
    """Per-unit data keyed by unit id: displacement [m^3/rad], max speed [rad/s], Wilson
    coefficients and Eq. (19) polynomial coefficients in SI (None for a Wilson unit)."""
    units = catalog.units
    models = {name: catalog.loss_model(name) for name in units["loss_model"].unique()}
    out = {}
    for uid, row in units.iterrows():
        spec = models[row["loss_model"]]
        d_cc = float(row["displacement_cc"])
        if spec.form == "polynomial":
            wilson = NO_WILSON_LOSS
            poly = polynomial.si_coefficients(
                spec.params["coefficients_table"],
                int(spec.params["degree"]),
                displacement_ratio=d_cc / spec.params["reference_displacement_cc"],
            )
        else:
            wilson, poly = np.array([spec.params[k] for k in WILSON_KEYS], float), None
        out[uid] = (
            cc_per_rev_to_m3_per_rad(d_cc),
            float(row["max_speed_rpm"]) * RPM_TO_RADPS,
            wilson,
            poly,
            int(spec.params.get("degree", 0)),
        )
    return out


def poly_array(rows, degree):
    """Stack per-unit (or per-design) polynomial coefficients, zeros for Wilson units, or
    None where none is polynomial. ``rows`` are :func:`unit_table` values."""
    if all(r[3] is None for r in rows):
        return None
    shape = (len(polynomial.exponents(degree)), 2)
    return np.array([r[3] if r[3] is not None else np.zeros(shape) for r in rows])


def poly_degree(rows) -> int:
    """The one polynomial degree of the polynomial units among ``rows`` (5 when there are none).

    Raises :class:`InputError` when they differ: a batch carries one degree."""
    degrees = {r[4] for r in rows if r[3] is not None}
    if len(degrees) > 1:
        raise InputError(
            Problem(
                "loss_models", None, "degree", "one polynomial degree per batch", sorted(degrees)
            )
        )
    return degrees.pop() if degrees else 5


def make_batch(
    names,
    architectures,
    *,
    displacement1,
    displacement2,
    max_speed1,
    max_speed2,
    loss1,
    loss2,
    gear_ratios,
    axle_ratio,
    engine_speed_radps,
    ratios: dict,
    inertia1,
    inertia2,
    poly1=None,
    poly2=None,
    poly_degree: int = 5,
) -> DesignBatch:
    """The one way to a :class:`DesignBatch`: unit arrays (SI, one row per design), each design's
    :class:`~pstopt.domain.Architecture` and its ratio variables (NaN where unused); the
    kinematics per gearbox range come from :func:`pstopt.kinematics.batch_kinematics`.
    ``inertia1``/``inertia2``: the units' rotating groups (``units.csv``), per design [kg m^2]
    (the shafts' and planetary members' are the vehicle's, not the batch's:
    :class:`~pstopt.domain.DrivelineInertias`)."""
    gear_ratios = np.asarray(gear_ratios, float)
    n = len(architectures)
    full = {
        k: np.broadcast_to(np.asarray(ratios.get(k, np.nan), float), (n,)).copy()
        for k in RATIO_KEYS
    }
    coefficients, link_gear, planetaries, members, carries, modes = batch_kinematics(
        architectures, full, gear_ratios.shape[1]
    )
    per_design = lambda v: np.broadcast_to(np.asarray(v, float), (n,)).copy()  # noqa: E731
    return DesignBatch(
        names=tuple(names),
        architecture=tuple(a.name for a in architectures),
        is_pst=np.array([a.is_split for a in architectures], bool),
        displacement1_m3rad=np.asarray(displacement1, float),
        displacement2_m3rad=np.asarray(displacement2, float),
        max_speed1_radps=np.asarray(max_speed1, float),
        max_speed2_radps=np.asarray(max_speed2, float),
        loss1=np.asarray(loss1, float),
        loss2=np.asarray(loss2, float),
        gear_ratios=gear_ratios,
        axle_ratio=np.asarray(axle_ratio, float),
        engine_speed_radps=np.asarray(engine_speed_radps, float),
        planetary_ratio=full["planetary_ratio"],
        split_ratio_1=full["split_ratio_1"],
        split_ratio_2=full["split_ratio_2"],
        planetary_ratio_2=full["planetary_ratio_2"],
        speed_coefficients=coefficients,
        link_gear=link_gear,
        planetaries=planetaries,
        member_speed_coefficients=members,
        member_carries=carries,
        layout_mode=modes,
        inertia1_kgm2=per_design(inertia1),
        inertia2_kgm2=per_design(inertia2),
        poly1=poly1,
        poly2=poly2,
        poly_degree=poly_degree,
    )


@dataclass(frozen=True)
class UnitArrays:
    """Catalogue data of units ``unit_ids`` as arrays, one row per unit, SI: displacement
    [m^3/rad], max speed [rad/s], rotating-group inertia [kg m^2], Wilson coefficients
    ``loss`` (units, 7) and Eq. (19) polynomial coefficients ``poly`` (units, terms, 2; None
    when no unit is polynomial) of degree ``poly_degree``. A study's
    :class:`~pstopt.studies.space.Space` carries the same fields."""

    unit_ids: tuple[str, ...]
    unit_data: pd.DataFrame
    displacement: np.ndarray
    max_speed: np.ndarray
    inertia: np.ndarray
    loss: np.ndarray
    poly: np.ndarray | None
    poly_degree: int


def unit_arrays(catalog, ids) -> UnitArrays:
    """The :class:`UnitArrays` of units ``ids`` of ``catalog``."""
    table = unit_table(catalog)
    rows = [table[u] for u in ids]
    degree = poly_degree(rows)
    return UnitArrays(
        unit_ids=tuple(ids),
        unit_data=catalog.units.loc[list(ids)],
        inertia=catalog.units.loc[list(ids), "inertia_kgm2"].to_numpy(float),
        displacement=np.array([r[0] for r in rows]),
        max_speed=np.array([r[1] for r in rows]),
        loss=np.array([r[2] for r in rows]),
        poly=poly_array(rows, degree),
        poly_degree=degree,
    )


def _unit_index(table: pd.DataFrame, units, role: str) -> np.ndarray:
    """Each row's index into ``units.unit_ids`` for ``role`` (``unit1``/``unit2``); an unknown
    id raises :class:`InputError` naming the design."""
    index = pd.Series(np.arange(len(units.unit_ids)), index=pd.Index(units.unit_ids))
    k = table[role].map(index)
    if k.isna().any():
        where = int(np.flatnonzero(k.isna().to_numpy())[0])
        raise InputError(
            Problem(
                str(table.index[where]), None, "unit", "unknown unit id", table[role].iloc[where]
            )
        )
    return k.to_numpy(int)


def batch_from_table(table: pd.DataFrame, units, architecture) -> DesignBatch:
    """The one builder of a :class:`DesignBatch`: rows of a designs table
    (:mod:`pstopt.sizing.design_table`) with the unit data ``units`` (:class:`UnitArrays` or a
    study's :class:`~pstopt.studies.space.Space`) and ``architecture(name)`` giving each
    :class:`~pstopt.domain.Architecture`. Vectorised over the rows; a ratio variable a row's
    architecture does not use is NaN; names are the index's strings."""
    k1, k2 = _unit_index(table, units, "unit1"), _unit_index(table, units, "unit2")
    names = table["architecture"].to_numpy()
    archs = {name: architecture(name) for name in pd.unique(names)}

    def ratio(col):  # NaN where a design's architecture does not use the variable
        mine = np.zeros(len(names), bool)
        for name, arch in archs.items():
            if col in arch.ratio_variables:
                mine |= names == name
        values = table[col].to_numpy(float) if col in table else np.full(len(names), np.nan)
        return np.where(mine, values, np.nan)

    return make_batch(
        [str(i) for i in table.index],
        [archs[a] for a in names],
        displacement1=units.displacement[k1],
        displacement2=units.displacement[k2],
        max_speed1=units.max_speed[k1],
        max_speed2=units.max_speed[k2],
        loss1=units.loss[k1],
        loss2=units.loss[k2],
        gear_ratios=gear_ratios(table),
        axle_ratio=table["axle_ratio"].to_numpy(float),
        engine_speed_radps=table["engine_speed_rpm"].to_numpy(float) * RPM_TO_RADPS,
        ratios={k: ratio(k) for k in RATIO_KEYS},
        inertia1=units.inertia[k1],
        inertia2=units.inertia[k2],
        poly1=None if units.poly is None else units.poly[k1],
        poly2=None if units.poly is None else units.poly[k2],
        poly_degree=units.poly_degree,
    )


def table_units(table: pd.DataFrame, catalog) -> UnitArrays:
    """The :class:`UnitArrays` of the units a designs table uses (in order of appearance)."""
    ids = pd.unique(
        np.concatenate([table["unit1"].to_numpy(object), table["unit2"].to_numpy(object)])
    )
    known = set(catalog.units.index)
    for role in ("unit1", "unit2"):
        unknown = ~table[role].isin(known).to_numpy()
        if unknown.any():
            where = int(np.flatnonzero(unknown)[0])
            raise InputError(
                Problem(
                    str(table.index[where]),
                    None,
                    "unit",
                    "unknown unit id",
                    table[role].iloc[where],
                )
            )
    return unit_arrays(catalog, [u for u in ids])


def batch_from_designs(designs: list[Design], catalog) -> DesignBatch:
    """Arrays for a list of catalogue designs (:meth:`Catalog.design`): their designs table
    (:func:`pstopt.sizing.design_table.designs_table`) through :func:`batch_from_table`."""
    table = designs_table(designs, catalog)
    return batch_from_table(table, table_units(table, catalog), catalog.architecture)
