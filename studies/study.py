"""Study files: what to optimise, over which design space, how to search, where to store.

A study file is TOML (see ``studies/data/paper-wheel-loader.toml`` for an annotated example). It is
validated as a whole on load against :data:`STUDY`, a key spec of the catalogue's framework
(:mod:`pstopt.catalog.schemas`): every problem is a :class:`pstopt.errors.Problem` naming the
file, the line and the dotted key, collected into one :class:`pstopt.errors.InputError`.

    >>> from pstopt.studies.study import load_study
    >>> spec = load_study("studies/data/paper-wheel-loader.toml")     # doctest: +SKIP
    >>> spec.architectures, spec.objectives                       # doctest: +SKIP
    (('hst', 'pst-oc-paper'), ('engine_energy', 'cost'))

Design variables (all optional; a number fixes a variable, ``[min, max]`` or a table
``{min, max, step, grid}`` frees it; ``step`` makes it stepped, ``grid`` sets its number of points
in ``pstopt study grid``):

``gear_ratio_1``, ``gear_ratio_2``  two-stage gearbox ratios i_I, i_II, low gear first [-]
``axle_ratio``                       axle ratio [-] (default: the vehicle's, fixed)
``engine_speed_rpm``                 constant engine speed [rpm] (default: the vehicle's rated)
``planetary_ratio``                  PST i_o of the Willis form, Eq. (6) [-]
``split_ratio_1``, ``split_ratio_2`` PST i1 = |n_R/n_1|, i2 = |n_2/n_S| [-]
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from pstopt.catalog import DEFAULT_ENGINE, DEFAULT_VEHICLE, PAPER_VEHICLE
from pstopt.catalog.loader import resolve
from pstopt.catalog.schemas import (
    CONTROLS,
    FAMILIES,
    PLANETARY,
    PLANETARY_RULE_KEYS,
    TOPOLOGIES,
    Key,
    TomlSpec,
    at_least,
    below,
    distinct,
    each,
    get,
    non_empty,
    one_of,
    positive,
)
from pstopt.catalog.validate import (
    SINGULAR,
    SUFFIX,
    check_toml,
    key_lines,
    line_of,
    read_text,
    unknown_name,
)
from pstopt.errors import InputError, Problem
from pstopt.sizing.decode import PAPER_HST, PAPER_PST

#: The architectures of a study that names none: the paper's two (catalog/data/architectures), the
#: ones the paper's own decoders size (:data:`pstopt.sizing.decode.PAPER_HST`, ``PAPER_PST``).
ARCHITECTURES = (PAPER_HST, PAPER_PST)

#: The baselines of a study on the paper's vehicle that names none: the paper's HST and PST
#: and the torque-converter machine of today's loaders (catalog/data/designs).
PAPER_BASELINES = ("paper-hst", "paper-pst", "paper-tc")

#: Objective name -> (results column, display label with unit). All are minimised.
OBJECTIVES = {
    "engine_energy": ("engine_energy_kj", "engine energy E_CE [kJ]"),
    "fuel": ("fuel_kg", "fuel [kg]"),
    "cost": ("cost", "relative cost of Unit 1 + Unit 2 [-]"),
    "displacement": ("displacement_cc", "total displacement of Unit 1 + Unit 2 [cc]"),
    "mass": ("mass_kg", "mass of Unit 1 + Unit 2 [kg]"),
}

#: Constraint groups: the sizing norms (Eqs. 2-6 and 8-11, planetary realisability), the
#: paper's placement of the PST's full mechanical point at each gear's top speed (Eq. 7 as a
#: lower bound on i_o: no power recirculation within a gear's speed range), and the
#: simulation's feasibility (pressure, speeds, engine curve, following the cycle).
CONSTRAINTS = ("norms", "mechanical_point", "simulation")


SAMPLERS = ("tpe", "nsga2", "random", "qmc", "gp")

#: Design variables: name -> (description, default [min, max] or None for "fixed at the
#: vehicle's value"). An architecture uses the ratio variables its file names
#: (:attr:`pstopt.domain.Architecture.ratio_variables`).
VARIABLES = {
    "gear_ratio_1": ("gearbox low-gear ratio i_I [-]", (8.0, 40.0)),
    "gear_ratio_2": ("gearbox high-gear ratio i_II [-]", (1.5, 10.0)),
    "axle_ratio": ("axle ratio i_axle [-]", None),
    "engine_speed_rpm": ("constant engine speed [rpm]", None),
    "planetary_ratio": ("planetary ratio i_o of Eq. (6) [-]", (0.2, 5.0)),
    "planetary_ratio_2": (
        "second planetary's i_o (compound layouts; default: planetary_ratio's bounds) [-]",
        None,
    ),
    "split_ratio_1": (
        "split gear 1 ratio: n_shaft / n_1 or n_1 / n_shaft as the architecture "
        "file says (paper's PST: i1 = |n_R/n_1|) [-]",
        (0.3, 5.0),
    ),
    "split_ratio_2": ("split gear 2 ratio (paper's PST: i2 = |n_2/n_S|) [-]", (0.3, 5.0)),
}

DEFAULT_GRID_POINTS = 5


@dataclass(frozen=True)
class Variable:
    """A design variable's bounds: free on ``[low, high]``, fixed when they are equal.

    ``step`` (optional) restricts it to multiples of the step; ``grid`` is its number of
    points in the exhaustive grid (``None``: the study's ``[grid] points``).
    """

    name: str
    low: float
    high: float
    step: float | None = None
    grid: int | None = None

    @property
    def fixed(self) -> bool:
        return self.low == self.high


@dataclass(frozen=True)
class SearchSpec:
    """How to search: optuna sampler and seed, total trials, worker processes, batch size."""

    sampler: str = "tpe"
    seed: int = 0
    trials: int = 1000
    workers: int = 1
    batch: int = 64
    storage: str | None = None  # optuna storage URL; None: a journal file in the results
    backend: str = "loky"  # joblib backend of the workers: "loky" or "dask"
    scheduler: str | None = None  # Dask scheduler address
    inner: str = "none"  # "de": one trial per discrete cell, its ratios by a vectorised
    # differential evolution (pstopt.studies.search); "none": one
    # trial per design
    inner_generations: int = 24  # generations of that inner search per cell visit [-]


@dataclass(frozen=True)
class StudySpec:
    """A validated study file. Ratios are dimensionless, speeds in rpm (as in the file)."""

    name: str
    path: Path
    text: str
    description: str
    catalog: Path | None
    vehicle: str
    engine: str
    architectures: tuple[str, ...]
    units: tuple[str, ...] | None
    cycles: tuple[tuple[str, float], ...]
    objectives: tuple[str, ...]
    constraints: tuple[str, ...]
    variables: dict[str, Variable]
    topologies: tuple[str, ...]
    planetary_rules: dict = field(default_factory=dict)
    search: SearchSpec = field(default_factory=SearchSpec)
    grid_points: int = DEFAULT_GRID_POINTS
    base: Path = Path(".")  # the folder relative paths in the file are taken from
    #: the engine-speed control every design is scored under (:mod:`pstopt.simulate.control`):
    #: ``best-speed`` optimises hardware and control together
    control: str = "paper"
    #: the designs the report, the fuel table and every saving measure against; None: not
    #: named in the file (:func:`baseline_names` gives the default)
    baselines: tuple[str, ...] | None = None

    def locate(self, name: str, suffix: str) -> str:
        """A vehicle, engine or cycle as the file names it: a catalogue name as it is, a
        relative path (with a folder part or ending in ``suffix``) from the study's folder."""
        path = Path(name)
        if path.is_absolute() or not (name.endswith(suffix) or len(path.parts) > 1):
            return name
        return str(self.base / path)

    @property
    def digest(self) -> str:
        """Hash of the study file's text: a stored study is resumed only by the same file."""
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]

    @property
    def objective_columns(self) -> tuple[str, ...]:
        return tuple(OBJECTIVES[o][0] for o in self.objectives)


# --- validation ----------------------------------------------------------------------------------


def _folder_name(value: str) -> str | None:
    ok = all(c.isalnum() or c in "-_." for c in value)
    return None if ok else "must use letters, digits, '-', '_' or '.' only (it names a folder)"


def _positive_bounds(bounds: dict) -> str | None:
    return None if 0 < bounds["min"] <= bounds["max"] else "needs 0 < min <= max"


def _step_fits(bounds: dict) -> str | None:
    low, high, step = bounds["min"], bounds["max"], bounds["step"]
    if step is None or math.floor(high / step + 1e-9) >= math.ceil(low / step - 1e-9):
        return None
    return f"no multiple of the step {step:g} lies in [{low:g}, {high:g}]"


def _gears_in_order(data: dict):
    """Rule: the high gear's range allows values at or below the low gear's (defaults count)."""
    g1, g2 = (
        get(data, f"variables.{name}") or dict(zip(("min", "max"), VARIABLES[name][1]))
        for name in ("gear_ratio_1", "gear_ratio_2")
    )
    if g2["min"] > g1["max"]:
        yield (
            "variables.gear_ratio_2",
            "must allow values <= gear_ratio_1 (low gear first)",
            [g2["min"], g2["max"]],
        )


def _mechanical_point_with_norms(data: dict):
    """Rule: Eq. (7) bounds i_o inside the norms' intervals, so ``mechanical_point`` needs
    ``norms`` (without them it would be ignored)."""
    constraints = data.get("constraints")
    if (
        isinstance(constraints, (list, tuple))
        and "mechanical_point" in constraints
        and "norms" not in constraints
    ):
        yield (
            "constraints",
            'mechanical_point (Eq. 7) is applied with the sizing norms: add "norms"',
            constraints,
        )


def _choices(description: str, choices, default) -> Key:
    """An optional non-empty list of distinct items out of ``choices``."""
    return Key(
        "strings",
        f"{description}: any of {', '.join(choices)} (default: {', '.join(default)})",
        required=False,
        checks=(non_empty, each(one_of(*choices)), distinct),
    )


def _text(description: str) -> Key:
    return Key("string", description, required=False, checks=(non_empty,))


BOUNDS_KEYS = {
    "min": Key("number", "lower bound"),
    "max": Key("number", "upper bound"),
    "step": Key(
        "number", "step: the variable takes multiples of it", required=False, checks=(positive,)
    ),
    "grid": Key(
        "integer", "points of this variable in the grid [-]", required=False, checks=(at_least(1),)
    ),
}

SEARCH_DEFAULTS = SearchSpec()
#: Values of the optional top-level keys a study file leaves out.
DEFAULTS = {
    "description": "",
    "vehicle": DEFAULT_VEHICLE,
    "engine": DEFAULT_ENGINE,
    "architectures": ARCHITECTURES,
    "objectives": ("engine_energy",),
    "constraints": CONSTRAINTS,
}

#: The keys of a study file (defaults: :class:`StudySpec`, :class:`SearchSpec`, :data:`VARIABLES`).
STUDY = TomlSpec(
    keys={
        "name": Key(
            "string",
            "name of the study (names its results folder)",
            checks=(non_empty, _folder_name),
        ),
        "description": _text("one-line description"),
        "catalog": _text(
            "catalogue folder or workspace, relative to the study file (default: "
            "--catalog, else the current folder when it is a workspace, else the "
            "embedded catalogue)"
        ),
        "vehicle": _text(
            f"catalogue vehicle or a vehicle TOML file (default: {DEFAULTS['vehicle']})"
        ),
        "engine": _text(f"catalogue engine or an engine TOML file (default: {DEFAULTS['engine']})"),
        "architectures": Key(
            "strings",
            "architectures: catalogue architecture names "
            "(catalog/data/architectures) or families ("
            + ", ".join(FAMILIES)
            + f"; default: {', '.join(ARCHITECTURES)})",
            required=False,
            checks=(non_empty, distinct),
        ),
        "units": Key(
            "strings",
            "catalogue subset by unit id (default: every unit)",
            required=False,
            checks=(non_empty, distinct),
        ),
        "cycles": Key(
            "table",
            "drive cycles, one 'name = weight' line each (name: catalogue "
            "cycle or CSV path; weight [-])",
            checks=(non_empty,),
            values=Key("number", "weight [-]", checks=(positive,)),
        ),
        "objectives": _choices("objectives, minimised", OBJECTIVES, DEFAULTS["objectives"]),
        "constraints": _choices("constraint groups", CONSTRAINTS, DEFAULTS["constraints"]),
        "baselines": Key(
            "strings",
            "catalogue designs the report, the fuel table and every "
            "saving measure against, e.g. the machine of today "
            "(default: " + ", ".join(PAPER_BASELINES) + " for the "
            "paper's vehicle paper-10t, none for another)",
            required=False,
            checks=(distinct,),
        ),
        "control": Key(
            "string",
            "engine-speed control the designs are scored under: paper "
            "(constant engine_speed_rpm), best-speed or dp (default paper)",
            required=False,
            checks=(one_of(*CONTROLS),),
        ),
        "variables": Key(
            "table",
            "design variables: a number fixes one; [min, max] or {min, max, step, grid} frees it",
            required=False,
            keys={
                name: Key(
                    "bounds",
                    description,
                    required=False,
                    keys=BOUNDS_KEYS,
                    checks=(_positive_bounds, _step_fits),
                )
                for name, (description, _) in VARIABLES.items()
            },
        ),
        "planetary": Key(
            "table",
            "planetary topologies and tooth-count rules (default: the catalogue's planetary.toml)",
            required=False,
            keys={
                "topologies": _choices("planetary arrangements", TOPOLOGIES, TOPOLOGIES),
                **{
                    key: replace(PLANETARY.keys[key], required=False) for key in PLANETARY_RULE_KEYS
                },
            },
        ),
        "search": Key(
            "table",
            "how to search",
            required=False,
            keys={
                "sampler": Key(
                    "string",
                    f"optuna sampler (default {SEARCH_DEFAULTS.sampler})",
                    required=False,
                    checks=(one_of(*SAMPLERS),),
                ),
                "seed": Key("integer", "random seed [-]", required=False),
                **{
                    key: Key("integer", f"{what} [-]", required=False, checks=(at_least(1),))
                    for key, what in (
                        ("trials", "total finished trials"),
                        ("workers", "worker processes"),
                        ("batch", "trials scored in one vectorised batch"),
                    )
                },
                "storage": _text("optuna storage URL (default: a journal file in the results)"),
                "backend": Key(
                    "string",
                    "joblib backend of the workers",
                    required=False,
                    checks=(one_of("loky", "dask"),),
                ),
                "scheduler": _text("Dask scheduler address"),
                "inner": Key(
                    "string",
                    "inner search over each discrete cell's ratios (de) or none",
                    required=False,
                    checks=(one_of("none", "de"),),
                ),
                "inner_generations": Key(
                    "integer",
                    "generations of the inner search [-]",
                    required=False,
                    checks=(at_least(1),),
                ),
            },
        ),
        "grid": Key(
            "table",
            "the exhaustive grid",
            required=False,
            keys={
                "points": Key(
                    "integer",
                    f"points per free continuous variable [-] (default {DEFAULT_GRID_POINTS})",
                    required=False,
                    checks=(at_least(1),),
                ),
            },
        ),
    },
    rules=(
        _gears_in_order,
        _mechanical_point_with_norms,
        below("planetary.min_ratio", "planetary.max_ratio"),
        below("planetary.min_teeth", "planetary.max_ring_teeth"),
    ),
)


def parse_study(
    text: str,
    where: str = "<study>",
    base: Path | None = None,
    path: Path | None = None,
    catalog: Path | None = None,
) -> StudySpec:
    """Validate the text of a study file; raise :class:`InputError` with every problem.

    ``base`` is the folder that relative paths (catalogue, cycle files) are taken from;
    ``catalog`` (a catalogue folder or workspace), when given, replaces the file's.
    """
    base = base or Path(".")
    data, problems = check_toml(text, where, STUDY)
    if problems:
        raise InputError(problems)
    variables = {}
    for name, (_, default) in VARIABLES.items():
        bounds = get(data, f"variables.{name}")
        if bounds is not None:
            variables[name] = Variable(
                name, bounds["min"], bounds["max"], bounds["step"], bounds["grid"]
            )
        elif name == "planetary_ratio_2":
            variables[name] = replace(variables["planetary_ratio"], name=name)
        elif default is not None:
            variables[name] = Variable(name, *default)
    planetary = data.get("planetary", {})
    if catalog is None and data.get("catalog") is not None:
        catalog = base / data["catalog"]
    data = {**DEFAULTS, **data}
    return StudySpec(
        name=data["name"],
        path=path or Path(where),
        text=text,
        description=data["description"],
        catalog=catalog,
        vehicle=data["vehicle"],
        engine=data["engine"],
        architectures=architecture_names(data["architectures"], text, where, catalog),
        units=data.get("units"),
        cycles=tuple(data["cycles"].items()),
        objectives=data["objectives"],
        constraints=data["constraints"],
        variables=variables,
        control=data.get("control", "paper"),
        baselines=None if data.get("baselines") is None else tuple(data["baselines"]),
        topologies=tuple(t for t in TOPOLOGIES if t in planetary.get("topologies", TOPOLOGIES)),
        planetary_rules={k: planetary[k] for k in PLANETARY_RULE_KEYS if k in planetary},
        search=SearchSpec(**data.get("search", {})),
        grid_points=get(data, "grid.points") or DEFAULT_GRID_POINTS,
        base=base,
    )


def architecture_names(
    requested, text: str, where: str, root: Path | None = None
) -> tuple[str, ...]:
    """The catalogue architectures a study names, each family expanded to its members (in
    the catalogue's order), in the file's order without repeats; an unknown name raises
    :class:`InputError` at the file's line. ``root``: the study's catalogue folder."""
    from pstopt.catalog import load_catalog

    catalog = load_catalog(root if root is not None and Path(root).is_dir() else None)
    every = catalog.names("architectures")
    # only layouts with hydraulic units make a design space (not the torque-converter baseline)
    names = [n for n in every if catalog.architecture(n).layouts]
    family = {n: catalog.architecture(n).family for n in names}
    out, problems = [], []
    for item in requested:
        members = [item] if item in family else [n for n in names if family[n] == item]
        if item in every and item not in family or not members and item in FAMILIES:
            problems.append(
                Problem(
                    where,
                    line_of(key_lines(text), "architectures"),
                    "architectures",
                    "no hydraulic units to size: not a "
                    "design space of a study (score it with pstopt simulate)",
                    item,
                )
            )
            continue
        if not members:
            hint = " (the paper's PST is pst-oc-paper)" if item == "pst" else ""
            problems.append(
                Problem(
                    where,
                    line_of(key_lines(text), "architectures"),
                    "architectures",
                    f"unknown architecture or family{hint}; "
                    f"architectures: {', '.join(names)}; families: "
                    f"{', '.join(FAMILIES)}",
                    item,
                )
            )
        out += [m for m in members if m not in out]
    if problems:
        raise InputError(problems)
    return tuple(out)


def check_references(spec: StudySpec, catalog) -> None:
    """The study's vehicle, engine, units and cycles resolved against ``catalog`` (a
    :class:`pstopt.catalog.Catalog`); raise :class:`InputError` with every name that is neither
    a catalogue item nor a file, located at the study file's line."""
    lines, where, problems = key_lines(spec.text), str(spec.path), []

    def named(kind: str, key: str, name: str) -> None:
        try:
            resolve(
                spec.locate(name, SUFFIX[kind]), catalog.paths(kind), SINGULAR[kind], SUFFIX[kind]
            )
        except InputError as exc:
            problems.append(Problem(where, line_of(lines, key), key, exc.problems[0].message, name))

    named("vehicles", "vehicle", spec.vehicle)
    named("engines", "engine", spec.engine)
    for name, _ in spec.cycles:
        named("cycles", f"cycles.{name}", name)
    for unit in spec.units or ():
        if unit not in catalog.units.index:
            problems.append(
                Problem(
                    where,
                    line_of(lines, "units"),
                    "units",
                    unknown_name("units", catalog.units.index),
                    unit,
                )
            )
    designs = catalog.names("designs")
    for design in spec.baselines or ():
        if design not in designs:
            problems.append(
                Problem(
                    where,
                    line_of(lines, "baselines"),
                    "baselines",
                    unknown_name("designs", designs),
                    design,
                )
            )
    if problems:
        raise InputError(problems)


def baseline_names(spec: StudySpec, vehicle_name: str, catalog) -> tuple[str, ...]:
    """The study's baseline designs: those its file names, else the paper's designs
    (:data:`PAPER_BASELINES`, those in the catalogue) for the paper's vehicle, else none."""
    if spec.baselines is not None:
        return spec.baselines
    if vehicle_name != PAPER_VEHICLE:
        return ()
    known = set(catalog.names("designs"))
    return tuple(n for n in PAPER_BASELINES if n in known)


#: Folder of the bundled study files.
STUDIES_DIR = Path(__file__).resolve().parent / "data"


def study_path(name_or_path: str | Path) -> Path:
    """A study file by path, or a bundled study by name (``paper-wheel-loader``)."""
    bundled = {p.stem: p for p in sorted(STUDIES_DIR.glob("*.toml"))}
    return resolve(name_or_path, bundled, "study", ".toml")


def load_study(name_or_path: str | Path, catalog: str | Path | None = None) -> StudySpec:
    """Read and validate a study file (a path, or the name of a bundled study); ``catalog``
    (a catalogue folder or a workspace, e.g. ``--catalog``), when given, replaces the file's."""
    path = study_path(name_or_path)
    text, problems = read_text(path)
    if text is None:
        raise InputError(problems)
    if catalog is not None and not Path(catalog).is_dir():
        raise InputError(
            Problem("--catalog", None, None, "catalogue folder not found", str(catalog))
        )
    spec = parse_study(
        text,
        str(path),
        base=path.parent,
        path=path,
        catalog=None if catalog is None else Path(catalog),
    )
    if catalog is None and spec.catalog is not None and not spec.catalog.is_dir():
        raise InputError(
            Problem(
                str(path),
                line_of(key_lines(text), "catalog"),
                "catalog",
                "catalogue folder not found",
                str(spec.catalog),
            )
        )
    return spec


# --- what a study reads: the digest of each input's contents -------------------------------------


def _file_digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _referenced_files(path: Path) -> list[Path]:
    """Files an item file names beside itself (an engine's curve and fuel map, a polynomial
    loss model's coefficients: any string value of a TOML item that is a file in its folder)
    and a cycle's segments file (``NAME.segments.toml`` beside ``NAME.csv``)."""
    import tomllib

    found = []
    if path.suffix == ".csv":
        segments = path.with_name(path.name[: -len(".csv")] + ".segments.toml")
        return [segments] if segments.is_file() else []
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except (OSError, ValueError):
        return []

    def walk(value):
        if isinstance(value, dict):
            for v in value.values():
                walk(v)
        elif isinstance(value, list):
            for v in value:
                walk(v)
        elif (
            isinstance(value, str)
            and value.endswith((".csv", ".toml"))
            and "/" not in value
            and (path.parent / value).is_file()
        ):
            found.append(path.parent / value)

    walk(data)
    return found


def input_files(spec: StudySpec, catalog) -> dict[str, Path]:
    """Every file a study's scores depend on, by a name that says what it is: the study file,
    its vehicle, engine, cycles, architectures (multi-mode: each mode's too), the loss models
    of its units, each with the files it names beside itself (:func:`_referenced_files`), and
    the catalogue's ``planetary.toml`` and ``control.toml`` (the embedded one's when the
    catalogue has none). Items resolve as the loader resolves them (:func:`resolve`)."""
    from pstopt.catalog.loader import DEFAULT_CATALOG_DIR

    root = Path(catalog.root)
    ids = spec.units or tuple(catalog.units.index)
    archs = list(spec.architectures)
    for arch in list(archs):
        archs += [m for m in catalog.architecture(arch).modes if m not in archs]
    wanted = [
        ("vehicles", spec.vehicle),
        ("engines", spec.engine),
        *(("cycles", name) for name, _ in spec.cycles),
        *(("architectures", a) for a in archs),
        *(("loss_models", m) for m in sorted(set(catalog.units.loc[list(ids), "loss_model"]))),
    ]
    files = {"study file": Path(spec.path)}
    for kind, name in wanted:
        path = resolve(
            spec.locate(name, SUFFIX[kind]), catalog.paths(kind), SINGULAR[kind], SUFFIX[kind]
        )
        label = f"{SINGULAR[kind]} {name}"
        files[label] = path
        for extra in _referenced_files(path):
            files[f"{label}: {extra.name}"] = extra
    files["planetary.toml"] = root / "planetary.toml"
    control = root / "control.toml"
    files["control.toml"] = control if control.is_file() else DEFAULT_CATALOG_DIR / "control.toml"
    overlay = getattr(catalog, "overlay", None)
    for name in ("planetary.toml", "control.toml"):  # a workspace's settings over them
        if overlay is not None and (overlay / name).is_file():
            files[f"workspace {name}"] = overlay / name
    return files


def input_digests(spec: StudySpec, catalog=None) -> dict[str, str]:
    """Per input of a study (:func:`input_files`, plus ``units.csv rows``: the rows of the
    units it uses), the digest of its contents, so that a store can say which changed. The
    study file's digest is that of its text as loaded."""
    from pstopt.catalog import load_catalog

    catalog = catalog if catalog is not None else load_catalog(spec.catalog)
    out = {}
    for label, path in input_files(spec, catalog).items():
        data = spec.text.encode() if label == "study file" else Path(path).read_bytes()
        out[label] = _file_digest(data)
    ids = list(spec.units or catalog.units.index)
    out["units.csv rows"] = _file_digest(
        catalog.units.loc[ids].to_csv(index=False, float_format="%.17g").encode()
    )
    return out
