"""Study files: what to optimise, over which design space, how to search, where to store.

A study file is TOML (see ``studies/paper-wheel-loader.toml`` for an annotated example). It is
validated as a whole on load: every problem is a :class:`pstopt.errors.Problem` naming the file,
the line and the dotted key, collected into one :class:`pstopt.errors.InputError`.

    >>> from pstopt.studies.study import load_study
    >>> spec = load_study("studies/paper-wheel-loader.toml")     # doctest: +SKIP
    >>> spec.architectures, spec.objectives                       # doctest: +SKIP
    (('hst', 'pst'), ('engine_energy', 'cost'))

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

import difflib
import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from pstopt.catalog.validate import key_lines
from pstopt.errors import InputError, Problem

ARCHITECTURES = ("hst", "pst")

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

#: Planetary arrangements: which shaft the sun and the ring drive (``sizing/planetary.py``).
TOPOLOGIES = {
    "sun-on-s": "sun on the S shaft (gearbox side), ring on the R shaft (Unit 1): i_o = z_R/z_S",
    "ring-on-s": "ring on the S shaft, sun on the R shaft (sun and ring swapped): i_o = z_S/z_R",
}

PLANETARY_RULE_KEYS = ("min_teeth", "max_ring_teeth", "planet_counts", "min_ratio", "max_ratio",
                       "tip_clearance_teeth")

SAMPLERS = ("tpe", "nsga2", "random", "qmc", "gp")

#: Design variables: name -> (description, architectures it belongs to, default [min, max]
#: or None for "fixed at the vehicle's value").
VARIABLES = {
    "gear_ratio_1": ("gearbox low-gear ratio i_I [-]", ARCHITECTURES, (8.0, 40.0)),
    "gear_ratio_2": ("gearbox high-gear ratio i_II [-]", ARCHITECTURES, (1.5, 10.0)),
    "axle_ratio": ("axle ratio i_axle [-]", ARCHITECTURES, None),
    "engine_speed_rpm": ("constant engine speed [rpm]", ARCHITECTURES, None),
    "planetary_ratio": ("planetary ratio i_o of Eq. (6) [-]", ("pst",), (0.2, 5.0)),
    "split_ratio_1": ("split gear 1 ratio i1 = |n_R/n_1| [-]", ("pst",), (0.3, 5.0)),
    "split_ratio_2": ("split gear 2 ratio i2 = |n_2/n_S| [-]", ("pst",), (0.3, 5.0)),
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
    storage: str | None = None      # optuna storage URL; None: a journal file in the results
    backend: str = "loky"           # joblib backend of the workers: "loky" or "dask"
    scheduler: str | None = None    # Dask scheduler address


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

    @property
    def digest(self) -> str:
        """Hash of the study file's text: a stored study is resumed only by the same file."""
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]

    @property
    def objective_columns(self) -> tuple[str, ...]:
        return tuple(OBJECTIVES[o][0] for o in self.objectives)


# --- validation ----------------------------------------------------------------------------------

class _Checker:
    """Collects problems while reading a parsed study file, located by its key lines."""

    def __init__(self, where: str, text: str):
        self.where, self.lines, self.problems = where, key_lines(text), []

    def line(self, key: str) -> int | None:
        while key:
            if key in self.lines:
                return self.lines[key]
            key = key.rpartition(".")[0]
        return None

    def add(self, key: str, message: str, found=None) -> None:
        self.problems.append(Problem(self.where, self.line(key), key, message, found))

    def unknown(self, table: dict, known, prefix: str = "") -> None:
        for name in table:
            if name not in known:
                close = difflib.get_close_matches(name, list(known), n=1)
                hint = f"; did you mean {close[0]}?" if close else f"; known keys: {', '.join(known)}"
                self.add(prefix + name, "unknown key" + hint)

    def get(self, table: dict, key: str, kind: str, prefix: str = "", default=None):
        """``table[key]`` checked against ``kind``; ``default`` when absent or wrong."""
        if key not in table:
            return default
        value, path = table[key], prefix + key
        ok = {
            "string": isinstance(value, str) and value != "",
            "strings": isinstance(value, list) and bool(value)
                       and all(isinstance(v, str) for v in value),
            "number": _is_number(value),
            "integer": isinstance(value, int) and not isinstance(value, bool),
            "integers": isinstance(value, list) and bool(value)
                        and all(isinstance(v, int) and not isinstance(v, bool) for v in value),
            "table": isinstance(value, dict),
        }[kind]
        if not ok:
            what = {"string": "a non-empty string (in quotes)",
                    "strings": "a non-empty list of strings",
                    "number": "a number", "integer": "a whole number",
                    "integers": "a non-empty list of whole numbers", "table": "a table"}[kind]
            self.add(path, f"must be {what}", value)
            return default
        return float(value) if kind == "number" else value


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _variable(check: _Checker, name: str, value, path: str) -> Variable | None:
    """A variable from ``number``, ``[min, max]`` or ``{min, max, step, grid}``."""
    if _is_number(value):
        if value <= 0:
            check.add(path, "must be > 0", value)
            return None
        return Variable(name, float(value), float(value))
    step = grid = None
    if isinstance(value, list):
        if len(value) != 2 or not all(_is_number(v) for v in value):
            check.add(path, "must be a number (fixed), [min, max] or {min, max, step, grid}", value)
            return None
        low, high = value
    elif isinstance(value, dict):
        check.unknown(value, ("min", "max", "step", "grid"), path + ".")
        low, high = value.get("min"), value.get("max")
        step, grid = value.get("step"), value.get("grid")
        for key, v in (("min", low), ("max", high)):
            if not _is_number(v):
                check.add(f"{path}.{key}", "must be a number" if key in value else
                          "missing required key", v)
                return None
        if step is not None and not (_is_number(step) and step > 0):
            check.add(f"{path}.step", "must be a number > 0", step)
            return None
        if grid is not None and not (isinstance(grid, int) and not isinstance(grid, bool)
                                     and grid >= 1):
            check.add(f"{path}.grid", "must be a whole number >= 1", grid)
            return None
    else:
        check.add(path, "must be a number (fixed), [min, max] or {min, max, step, grid}", value)
        return None
    if not 0 < low <= high:
        check.add(path, "needs 0 < min <= max", [low, high])
        return None
    if step is not None and math.floor(high / step + 1e-9) < math.ceil(low / step - 1e-9):
        check.add(f"{path}.step", f"no multiple of the step lies in [{low:g}, {high:g}]", step)
        return None
    return Variable(name, float(low), float(high), None if step is None else float(step), grid)


def parse_study(text: str, where: str = "<study>", base: Path | None = None,
                path: Path | None = None) -> StudySpec:
    """Validate the text of a study file; raise :class:`InputError` with every problem.

    ``base`` is the folder that relative paths (catalogue, cycle files) are taken from.
    """
    base = base or Path(".")
    check = _Checker(where, text)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:   # located as the catalogue's readers do
        message, line = str(exc), getattr(exc, "lineno", None)
        if match := re.search(r"\s*\(at line (\d+), column (\d+)\)$", message):
            line, message = int(match.group(1)), f"{message[:match.start()]} at character {match.group(2)}"
        elif match := re.search(r"\s*\(at end of document\)$", message):
            line, message = text.count("\n") + 1, f"{message[:match.start()]} at the end of the file"
        raise InputError(Problem(where, line, None, f"not valid TOML: {message}")) from None

    top = ("name", "description", "catalog", "vehicle", "engine", "architectures", "units",
           "cycles", "objectives", "constraints", "variables", "planetary", "search", "grid")
    check.unknown(data, top)
    name = check.get(data, "name", "string")
    if name is None:
        if "name" not in data:
            check.add("name", "missing required key")
    elif not all(c.isalnum() or c in "-_." for c in name):
        check.add("name", "must use letters, digits, '-', '_' or '.' only (it names a folder)",
                  name)
    description = check.get(data, "description", "string", default="")
    catalog = check.get(data, "catalog", "string")
    vehicle = check.get(data, "vehicle", "string", default="paper-10t")
    engine = check.get(data, "engine", "string", default="jd-4045-90kw")

    archs = check.get(data, "architectures", "strings", default=list(ARCHITECTURES))
    for a in archs:
        if a not in ARCHITECTURES:
            check.add("architectures", f"every item must be one of {', '.join(ARCHITECTURES)}", a)
    archs = tuple(a for a in ARCHITECTURES if a in archs)
    if len(set(data.get("architectures", []))) != len(data.get("architectures", [])):
        check.add("architectures", "lists an architecture twice", data["architectures"])

    units = check.get(data, "units", "strings")
    if units is not None and len(set(units)) != len(units):
        check.add("units", "lists a unit twice", units)

    cycles = []
    cycle_table = check.get(data, "cycles", "table")
    if cycle_table is None and "cycles" not in data:
        check.add("cycles", "missing required table: [cycles] with one 'name = weight' line per "
                            "drive cycle")
    for cycle, weight in (cycle_table or {}).items():
        if not _is_number(weight) or weight <= 0:
            check.add(f"cycles.{cycle}", "must be a weight > 0", weight)
        else:
            cycles.append((cycle, float(weight)))
    if cycle_table is not None and not cycle_table:
        check.add("cycles", "must name at least one drive cycle")

    objectives = check.get(data, "objectives", "strings", default=["engine_energy"])
    for o in objectives:
        if o not in OBJECTIVES:
            check.add("objectives", f"every item must be one of {', '.join(OBJECTIVES)}", o)
    if len(set(objectives)) != len(objectives):
        check.add("objectives", "lists an objective twice", objectives)
    constraints = check.get(data, "constraints", "strings", default=list(CONSTRAINTS))
    for c in constraints:
        if c not in CONSTRAINTS:
            check.add("constraints", f"every item must be one of {', '.join(CONSTRAINTS)}", c)

    variables = {}
    var_table = check.get(data, "variables", "table", default={})
    check.unknown(var_table, VARIABLES, "variables.")
    for vname, (_, used_by, default) in VARIABLES.items():
        if vname in var_table:
            var = _variable(check, vname, var_table[vname], f"variables.{vname}")
            if var is not None:
                variables[vname] = var
        elif default is not None:
            variables[vname] = Variable(vname, *default)
    g1, g2 = variables.get("gear_ratio_1"), variables.get("gear_ratio_2")
    if g1 and g2 and g2.low > g1.high:
        check.add("variables.gear_ratio_2", "must allow values <= gear_ratio_1 (low gear first)",
                  [g2.low, g2.high])

    planetary = check.get(data, "planetary", "table", default={})
    check.unknown(planetary, ("topologies", *PLANETARY_RULE_KEYS), "planetary.")
    topologies = check.get(planetary, "topologies", "strings", "planetary.",
                           default=list(TOPOLOGIES))
    for t in topologies:
        if t not in TOPOLOGIES:
            check.add("planetary.topologies", f"every item must be one of {', '.join(TOPOLOGIES)}", t)
    rules = {}
    for key in PLANETARY_RULE_KEYS:
        kind = {"planet_counts": "integers", "min_ratio": "number", "max_ratio": "number"}.get(
            key, "integer")
        value = check.get(planetary, key, kind, "planetary.")
        if value is not None:
            if (min(value) if isinstance(value, list) else value) < (
                    0 if key == "tip_clearance_teeth" else 1):
                check.add(f"planetary.{key}", "must be positive", value)
            else:
                rules[key] = value

    search_table = check.get(data, "search", "table", default={})
    keys = ("sampler", "seed", "trials", "workers", "batch", "storage", "backend", "scheduler")
    check.unknown(search_table, keys, "search.")
    defaults = SearchSpec()
    search = {}
    for key in keys:
        kind = "integer" if key in ("seed", "trials", "workers", "batch") else "string"
        value = check.get(search_table, key, kind, "search.", default=getattr(defaults, key))
        if kind == "integer" and key != "seed" and value is not None and value < 1:
            check.add(f"search.{key}", "must be >= 1", value)
            value = getattr(defaults, key)
        search[key] = value
    if search["sampler"] not in SAMPLERS:
        check.add("search.sampler", f"must be one of {', '.join(SAMPLERS)}", search["sampler"])
    if search["backend"] not in ("loky", "dask"):
        check.add("search.backend", "must be loky or dask", search["backend"])

    grid_table = check.get(data, "grid", "table", default={})
    check.unknown(grid_table, ("points",), "grid.")
    points = check.get(grid_table, "points", "integer", "grid.", default=DEFAULT_GRID_POINTS)
    if points < 1:
        check.add("grid.points", "must be >= 1", points)

    if check.problems:
        raise InputError(sorted(check.problems, key=lambda p: p.line or 0))
    return StudySpec(
        name=name, path=path or Path(where), text=text, description=description,
        catalog=None if catalog is None else (base / catalog), vehicle=vehicle, engine=engine,
        architectures=archs, units=None if units is None else tuple(units),
        cycles=tuple(cycles), objectives=tuple(objectives), constraints=tuple(constraints),
        variables=variables, topologies=tuple(t for t in TOPOLOGIES if t in topologies),
        planetary_rules=rules, search=SearchSpec(**search), grid_points=points)


#: Folder of the bundled study files.
STUDIES_DIR = Path(__file__).resolve().parent


def study_path(name_or_path: str | Path) -> Path:
    """A study file by path, or a bundled study by name (``paper-wheel-loader``)."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        if candidate.is_file():
            return candidate
        raise InputError(Problem(str(candidate), None, None, "file not found"))
    bundled = STUDIES_DIR / f"{name_or_path}.toml"
    if bundled.exists():
        return bundled
    known = ", ".join(sorted(p.stem for p in STUDIES_DIR.glob("*.toml"))) or "none"
    raise InputError(Problem(str(name_or_path), None, None,
                             f"no study file of that name or path; bundled studies: {known}"))


def load_study(name_or_path: str | Path) -> StudySpec:
    """Read and validate a study file (a path, or the name of a bundled study)."""
    path = study_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(Problem(str(path), None, None, f"cannot read file: {exc}")) from None
    return parse_study(text, str(path), base=path.parent, path=path)
