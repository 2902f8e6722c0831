"""Turning designs from the catalogue into a :class:`pstopt.domain.DesignBatch`."""

from __future__ import annotations

import numpy as np

from pstopt.catalog.schemas import RATIO_KEYS
from pstopt.domain import WILSON_KEYS, Design, DesignBatch
from pstopt.kinematics import batch_kinematics
from pstopt.simulate import polynomial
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
            poly = polynomial.si_coefficients(spec.params["coefficients_table"],
                                              int(spec.params["degree"]),
                                              displacement_ratio=d_cc / spec.params["reference_displacement_cc"])
        else:
            wilson, poly = np.array([spec.params[k] for k in WILSON_KEYS], float), None
        out[uid] = (cc_per_rev_to_m3_per_rad(d_cc), float(row["max_speed_rpm"]) * RPM_TO_RADPS, wilson,
                    poly, int(spec.params.get("degree", 0)))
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
        raise InputError(Problem("loss_models", None, "degree", "one polynomial degree per batch",
                                 sorted(degrees)))
    return degrees.pop() if degrees else 5


def make_batch(names, architectures, *, displacement1, displacement2, max_speed1, max_speed2,
               loss1, loss2, gear_ratios, axle_ratio, engine_speed_radps, ratios: dict,
               inertia1, inertia2, poly1=None, poly2=None, poly_degree: int = 5) -> DesignBatch:
    """The one way to a :class:`DesignBatch`: unit arrays (SI, one row per design), each design's
    :class:`~pstopt.domain.Architecture` and its ratio variables (NaN where unused); the
    kinematics per gearbox range come from :func:`pstopt.kinematics.batch_kinematics`.
    ``inertia1``/``inertia2``: the units' rotating groups (``units.csv``), per design [kg m^2]
    (the shafts' and planetary members' are the vehicle's, not the batch's:
    :class:`~pstopt.domain.DrivelineInertias`)."""
    gear_ratios = np.asarray(gear_ratios, float)
    n = len(architectures)
    full = {k: np.broadcast_to(np.asarray(ratios.get(k, np.nan), float), (n,)).copy()
            for k in RATIO_KEYS}
    coefficients, link_gear, planetaries, members, carries, modes = batch_kinematics(
        architectures, full, gear_ratios.shape[1])
    per_design = lambda v: np.broadcast_to(np.asarray(v, float), (n,)).copy()  # noqa: E731
    return DesignBatch(
        names=tuple(names), architecture=tuple(a.name for a in architectures),
        is_pst=np.array([a.is_split for a in architectures], bool),
        displacement1_m3rad=np.asarray(displacement1, float),
        displacement2_m3rad=np.asarray(displacement2, float),
        max_speed1_radps=np.asarray(max_speed1, float), max_speed2_radps=np.asarray(max_speed2, float),
        loss1=np.asarray(loss1, float), loss2=np.asarray(loss2, float), gear_ratios=gear_ratios,
        axle_ratio=np.asarray(axle_ratio, float), engine_speed_radps=np.asarray(engine_speed_radps, float),
        planetary_ratio=full["planetary_ratio"], split_ratio_1=full["split_ratio_1"],
        split_ratio_2=full["split_ratio_2"], planetary_ratio_2=full["planetary_ratio_2"],
        speed_coefficients=coefficients, link_gear=link_gear, planetaries=planetaries,
        member_speed_coefficients=members, member_carries=carries, layout_mode=modes,
        inertia1_kgm2=per_design(inertia1), inertia2_kgm2=per_design(inertia2),
        poly1=poly1, poly2=poly2, poly_degree=poly_degree)


def batch_from_designs(designs: list[Design], catalog) -> DesignBatch:
    """Arrays for a list of catalogue designs (:meth:`Catalog.design`)."""
    units = unit_table(catalog)
    n_gears = max(len(d.gearbox_ratios) for d in designs)
    for d in designs:
        for uid in (d.unit1, d.unit2):
            if uid not in units:
                raise InputError(Problem(d.name, None, "unit", "unknown unit id", uid))
    u1 = [units[d.unit1] for d in designs]
    u2 = [units[d.unit2] for d in designs]
    degree = poly_degree(u1 + u2)
    known = {}
    for d in designs:  # one architecture object per name
        if d.architecture not in known:
            known[d.architecture] = catalog.architecture(d.architecture)
    nan = lambda v: np.nan if v is None else v  # noqa: E731
    inertia = catalog.units["inertia_kgm2"]
    return make_batch(
        [d.name for d in designs], [known[d.architecture] for d in designs],
        displacement1=[u[0] for u in u1], displacement2=[u[0] for u in u2],
        max_speed1=[u[1] for u in u1], max_speed2=[u[1] for u in u2],
        loss1=[u[2] for u in u1], loss2=[u[2] for u in u2],
        gear_ratios=[list(d.gearbox_ratios) + [d.gearbox_ratios[-1]] * (n_gears - len(d.gearbox_ratios))
                     for d in designs],
        axle_ratio=[d.axle_ratio for d in designs],
        engine_speed_radps=[d.engine_speed_rpm * RPM_TO_RADPS for d in designs],
        ratios={k: [nan(getattr(d, k)) for d in designs] for k in RATIO_KEYS},
        inertia1=[float(inertia[d.unit1]) for d in designs],
        inertia2=[float(inertia[d.unit2]) for d in designs],
        poly1=poly_array(u1, degree), poly2=poly_array(u2, degree), poly_degree=degree)
