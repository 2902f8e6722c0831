"""The design space of a study: its coordinates, their choices and the size of its grid.

:class:`Space` holds a study over a loaded catalogue: the unit data, the Table 2 gear torques,
the tooth tables of its topologies (:mod:`pstopt.sizing.teeth`), its cycles as scenarios, and
per architecture the units the search may choose (:func:`_unit_choices`: units that cannot
meet the sizing norms anywhere within the study's bounds are left out, with their reason).
A design is given by *coordinates* (:meth:`Space.params`): each categorical choice (Unit 1,
Unit 2, planetary topology) as an index into its list of choices, and each free continuous
variable as a position ``u`` in [0, 1] inside its feasible interval; :func:`decode` (from
:mod:`pstopt.sizing.decode`, which places the variables inside the norm intervals) turns
coordinates into designs. :func:`grid_axes` and :func:`grid_size` give the exhaustive grid's
values per coordinate. Scoring decoded designs is :mod:`pstopt.studies.scoring`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np
import pandas as pd

from pstopt.catalog.loader import Catalog
from pstopt.domain import Engine, Vehicle
from pstopt.errors import InputError, Problem
from pstopt.sizing.decode import CONTINUOUS, PAPER_HST, PAPER_PST, RATIO_VARIABLES, decode
from pstopt.sizing.loads import gear_torques, load_scenarios
from pstopt.sizing.planetary import DEFAULT_RATIO_TOLERANCE
from pstopt.sizing.shafts import ShaftTables
from pstopt.sizing.teeth import ToothTable, tooth_table
from pstopt.studies.study import StudySpec, Variable, check_references

#: The label an architecture's search seeds are derived from: the paper's PST keeps the name
#: it had before architectures were data ("pst"), so its studies draw the same trials.
SEED_LABEL = {PAPER_PST: "pst"}


@dataclass(frozen=True)
class Param:
    """One search coordinate: a choice among ``choices`` or a position in [0, 1]."""

    name: str
    kind: str  # "choice" or "position"
    choices: tuple = ()


@dataclass
class Space:
    """A study's design space over a loaded catalogue: unit data, norms, tooth sets, cycles.

    Build with :meth:`build`. ``choices[arch]`` lists the units (and topologies) the search
    may pick per role: units that cannot meet the norms anywhere within the study's bounds are
    left out, with their reason in ``ruled_out[arch][role][unit]``.
    """

    spec: StudySpec
    catalog: Catalog
    vehicle: Vehicle
    engine: Engine
    unit_ids: tuple[str, ...]
    unit_data: pd.DataFrame  # the catalogue rows of the study's units
    displacement: np.ndarray  # [m^3/rad] per unit
    max_speed: np.ndarray  # [rad/s] per unit
    inertia: np.ndarray  # rotating group [kg m^2] per unit
    loss: np.ndarray  # Wilson coefficients per unit, shape (units, 7)
    poly: np.ndarray | None  # Eq. (19) coefficients per unit (zeros for Wilson ones),
    # shape (units, terms, 2); None when none is polynomial
    poly_degree: int  # degree of those polynomials [-]
    torques: object  # GearTorques: M_III, M_I [N m]
    teeth: dict[str, ToothTable]
    ratio_tolerance: float  # relative tolerance on i_o (planetary rules) [-]
    scenarios: tuple  # (cycle name, weight, Scenario)
    choices: dict
    ruled_out: dict
    archs: dict = None  # name -> Architecture (filled as used)
    shaft_tables: ShaftTables = field(
        default_factory=lambda: ShaftTables(), repr=False, compare=False
    )  # the general decoder's, filled as used

    @classmethod
    def build(cls, spec: StudySpec, catalog=None) -> Space:
        from pstopt.catalog import load_catalog
        from pstopt.simulate.quasistatic import Scenario

        catalog = catalog or load_catalog(spec.catalog)
        check_references(spec, catalog)
        vehicle = catalog.vehicle(spec.locate(spec.vehicle, ".toml"))
        engine = catalog.engine(spec.locate(spec.engine, ".toml"))
        ids = spec.units or tuple(catalog.units.index)  # known: check_references
        scenarios = tuple(
            (
                name,
                weight,
                Scenario.build(catalog.cycle(spec.locate(name, ".csv")), vehicle, engine),
            )
            for name, weight in spec.cycles
        )
        gears = {int(g) for _, _, s in scenarios for g in np.unique(s.load.gear_index)}
        if max(gears) > 1:
            raise InputError(
                Problem(
                    str(spec.path),
                    None,
                    "cycles",
                    "a cycle uses more than two gears; the norms are for a two-stage gearbox",
                    sorted(g + 1 for g in gears),
                )
            )
        rules = {**catalog.planetary_rules, **spec.planetary_rules}
        space = cls(
            spec=spec,
            catalog=catalog,
            vehicle=vehicle,
            engine=engine,
            **_unit_arrays(catalog, ids),
            torques=gear_torques(load_scenarios(vehicle)),
            teeth={t: tooth_table(rules, t) for t in spec.topologies},
            ratio_tolerance=float(rules.get("ratio_tolerance", DEFAULT_RATIO_TOLERANCE)),
            scenarios=scenarios,
            choices={},
            ruled_out={},
            archs={a: catalog.architecture(a) for a in spec.architectures},
        )
        for arch in spec.architectures:
            space.choices[arch], space.ruled_out[arch] = _unit_choices(space, arch)
            if not space.choices[arch]["unit1"] or not space.choices[arch]["unit2"]:
                roles = [r for r in ("unit1", "unit2") if not space.choices[arch][r]]
                reasons = "; ".join(
                    f"{u}: {why}" for r in roles for u, why in space.ruled_out[arch][r].items()
                )
                raise InputError(
                    Problem(
                        str(spec.path),
                        None,
                        "units",
                        f"no {' or '.join(roles)} of {arch} meets "
                        f"the sizing norms within the study's bounds ({reasons})",
                    )
                )
        return space

    def with_units(self, ids) -> Space:
        """This space with the catalogue data of units ``ids`` too, to score designs that use
        units outside the study's list (the choices stay the study's)."""
        extra = tuple(u for u in ids if u not in self.unit_ids)
        if not extra:
            return self
        return replace(self, **_unit_arrays(self.catalog, self.unit_ids + extra))

    # --- coordinates ----------------------------------------------------------------------------
    def variable(self, name: str) -> Variable:
        """The study's bounds of a continuous variable (vehicle values when not set)."""
        if name in self.spec.variables:
            return self.spec.variables[name]
        value = {
            "axle_ratio": self.vehicle.axle_ratio,
            "engine_speed_rpm": self.vehicle.rated_speed_rpm,
        }[name]
        return Variable(name, value, value)

    def architecture(self, arch: str):
        """The catalogue :class:`~pstopt.domain.Architecture` of a name."""
        if arch not in self.archs:
            self.archs[arch] = self.catalog.architecture(arch)
        return self.archs[arch]

    def params(self, arch: str) -> tuple[Param, ...]:
        """The search coordinates of an architecture (fixed variables have none)."""
        c = self.choices[arch]
        used = set(self.architecture(arch).ratio_variables)
        out = [Param("unit1", "choice", c["unit1"]), Param("unit2", "choice", c["unit2"])]
        for name in CONTINUOUS:
            if name in RATIO_VARIABLES and name not in used:
                continue
            if name == "planetary_ratio":
                out.append(Param("topology", "choice", c["topology"]))
            if not self.variable(name).fixed:
                out.append(Param(f"x_{name}", "position"))
        return tuple(out)


def grid_axes(space: Space, arch: str) -> dict[str, np.ndarray]:
    """The values of each coordinate on the grid: choice indices or positions."""
    axes = {}
    for p in space.params(arch):
        if p.kind == "choice":
            axes[p.name] = np.arange(len(p.choices))
        else:
            var = space.variable(p.name[2:])
            m = var.grid or space.spec.grid_points
            axes[p.name] = np.linspace(0.0, 1.0, m) if m > 1 else np.array([0.5])
    return axes


def grid_size(space: Space) -> dict[str, int]:
    """Grid points per architecture (before the norms' rejections)."""
    return {
        a: int(np.prod([len(v) for v in grid_axes(space, a).values()]))
        for a in space.spec.architectures
    }


def _unit_arrays(catalog, ids) -> dict:
    """The :class:`Space` fields holding the catalogue data of units ``ids`` (SI): those of
    :class:`pstopt.simulate.batch.UnitArrays`."""
    from pstopt.simulate.batch import unit_arrays

    units = unit_arrays(catalog, ids)
    return {f.name: getattr(units, f.name) for f in fields(units)}


def _unit_choices(space: Space, arch: str):
    """Units per role that meet the norms somewhere in the bounds (probed on a grid)."""
    n_units = len(space.unit_ids)
    topologies = space.spec.topologies if space.architecture(arch).is_split else ()
    paper = arch in (PAPER_HST, PAPER_PST)
    # the general decoder looks ahead over the whole gear range: one probe point tells
    probe = [np.linspace(0.0, 1.0, 5) if paper else np.array([0.5])] * 4
    grids = np.meshgrid(
        np.arange(n_units),
        np.arange(n_units),
        *probe,
        np.arange(max(len(topologies), 1)),
        indexing="ij",
    )
    flat = [g.ravel() for g in grids]
    coords = {"unit1": flat[0], "unit2": flat[1], "topology": flat[6]}
    for k, name in enumerate(("axle_ratio", "engine_speed_rpm", "gear_ratio_1", "gear_ratio_2")):
        coords[f"x_{name}"] = flat[2 + k]
    for name in RATIO_VARIABLES:
        coords[f"x_{name}"] = np.full(flat[0].shape, 0.5)
    decoded = decode(
        space,
        arch,
        coords,
        choices={"unit1": space.unit_ids, "unit2": space.unit_ids, "topology": tuple(topologies)},
    )
    ok = decoded["norm_violation"].to_numpy() <= 0
    violation = decoded["norm_violation"].to_numpy()
    reasons = decoded["norm_reason"].to_numpy()
    roles = {"unit1": flat[0], "unit2": flat[1]}
    kept = {role: np.unique(index[ok]) for role, index in roles.items()}
    choices, ruled_out = {}, {}
    for role, index in roles.items():
        partner = roles["unit2" if role == "unit1" else "unit1"]
        partner_ok = np.isin(partner, kept["unit2" if role == "unit1" else "unit1"])
        why = {}
        for k, uid in enumerate(space.unit_ids):  # a few units: building the lists
            if k in kept[role]:
                continue
            mine = (index == k) & (partner_ok if partner_ok.any() else True)
            why[uid] = reasons[np.flatnonzero(mine)[np.argmin(violation[mine])]]
        choices[role] = tuple(space.unit_ids[k] for k in kept[role])
        ruled_out[role] = why
    choices["topology"] = tuple(topologies)
    return choices, ruled_out
