"""Every input file kind, broken in each way a user can break it, is answered by file and line.

Each case breaks one file of a copy of the embedded catalogue (or a copy of a bundled study)
and names the problem line that must come back, ``file:line: key: what`` (relative to the
copy). The library must raise :class:`InputError` with it (``load_catalog``, the per-item
loaders, ``load_study`` and ``Space.build``); ``read_catalog`` must return the same problems
without raising; one command per kind (``pstopt catalog check`` / ``pstopt study check``)
must exit 1 and print it, without a traceback.

Ways: missing, empty, wrong type, nan/inf, out of range, duplicate, dangling reference, cut
short (the file truncated in its last line). A missing file that nothing refers to can only be
named (no line); a file that others refer to is reported at the referring line. Kinds without
references (the engine curve, the polynomial table, planetary.toml, cycles, the dynamic set)
have no dangling case.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pstopt.catalog import DEFAULT_CATALOG_DIR, load_catalog
from pstopt.catalog.validate import read_catalog
from pstopt.errors import InputError
from pstopt.studies.study import STUDIES_DIR, load_study

PSTOPT = Path(sys.executable).with_name("pstopt")

UNITS = "units.csv"
ENGINE = "engines/jd-4045-90kw.toml"
CURVE = "engines/jd-4045-90kw.csv"
VEHICLE = "vehicles/paper-10t.toml"
DESIGN = "designs/paper-pst.toml"
LOSS = "loss_models/pourmovahed-1992.toml"
POLY_TOML = "loss_models/poly-s90-075-synthetic.toml"
POLY = "loss_models/poly-s90-075-synthetic.csv"
PLANETARY = "planetary.toml"
CYCLE = "cycles/paper-120s.csv"
SEGMENTS = "cycles/paper-120s.segments.toml"
DYNAMIC = "dynamic/default.toml"
ARCH = "architectures/pst-oc-paper.toml"
MULTI = "architectures/mm-hst-oc.toml"
STUDY = "study.toml"  # a copy of studies/data/small-pst.toml beside the catalogue copy


# --- breaking files --------------------------------------------------------------------------


def edit(root: Path, name: str, old: str, new: str) -> int:
    """Replace ``old`` (exactly once) in a file; the line where it was."""
    path = root / name
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} not exactly once in {name}"
    path.write_text(text.replace(old, new))
    return text[: text.index(old)].count("\n") + 1


def line_of(root: Path, name: str, text: str) -> int:
    """The line of a file that contains ``text``."""
    return next(
        i for i, line in enumerate((root / name).read_text().splitlines(), start=1) if text in line
    )


def cut_short(root: Path, name: str) -> int:
    """Truncate a file in the middle of its last line; that line's number."""
    path = root / name
    text = path.read_text().rstrip("\n")
    last = text.rsplit("\n", 1)[-1]
    path.write_text(text[: len(text) - len(last) // 2 - 1])
    return text.count("\n") + 1


def remove(root: Path, name: str) -> None:
    (root / name).unlink()


def empty(root: Path, name: str) -> str:
    (root / name).write_text("")
    return f"{name}:1: file is empty"


def catalog_item(method: str, name: str):
    """An observer: load the catalogue, then one item (for files nothing else refers to)."""
    return lambda root: getattr(load_catalog(root), method)(name)


def study(root: Path):
    """The study file checked against the catalogue, as ``pstopt study check`` does."""
    from pstopt.studies.space import Space

    return Space.build(load_study(root / STUDY))


FILES = {
    "architecture": ARCH,
    "units": UNITS,
    "engine": ENGINE,
    "engine curve": CURVE,
    "vehicle": VEHICLE,
    "design": DESIGN,
    "loss model": LOSS,
    "loss polynomial": POLY,
    "planetary": PLANETARY,
    "cycle": CYCLE,
    "segments": SEGMENTS,
    "dynamic": DYNAMIC,
    "study": STUDY,
}

# (kind, way): (file, text, its replacement, the problem expected at the replacement's line)
EDITS = {
    ("architecture", "wrong type"): (
        ARCH,
        'unit2 = "output * split_ratio_2"',
        "unit2 = 2",
        "unit2: must be a string (in quotes) (found 2)",
    ),
    ("architecture", "out of range"): (
        ARCH,
        'family = "output-coupled"',
        'family = "diagonal"',
        "family: must be one of hst, output-coupled, input-coupled, "
        "multi-mode, compound, torque-converter (found 'diagonal')",
    ),
    ("architecture", "shaft used twice"): (
        ARCH,
        'c = "engine"',
        'c = "output"',
        "planetary.c: shaft 'output' is used twice (also by "
        "position s): the planetary would be locked",
    ),
    ("architecture", "missing ratio"): (
        ARCH,
        'unit1 = "planetary.r / split_ratio_1"',
        'unit1 = "planetary.r /"',
        "unit1: missing the ratio after '/' (one of split_ratio_1, "
        "split_ratio_2) (found 'planetary.r /')",
    ),
    ("architecture", "unknown ratio"): (
        ARCH,
        '"output * split_ratio_2"',
        '"output * i2"',
        "unit2: unknown ratio 'i2'; use one of split_ratio_1, split_ratio_2 (found 'output * i2')",
    ),
    ("architecture", "free degree of freedom"): (
        ARCH,
        '[planetary]          # Willis form Eq. (6): n_s + i_o n_r = (1 + i_o) n_c\ns = "output"',
        "[planetary]",
        "planetary: position s is neither tied to a shaft nor carries a unit: a free "
        "degree of freedom",
    ),
    ("architecture", "units move together"): (
        "architectures/hst.toml",
        'unit1 = "engine"',
        'unit1 = "output"',
        "unit1: the units' speeds move together: they cannot vary the ratio",
    ),
    ("architecture", "duplicate"): (
        ARCH,
        'unit2 = "output * split_ratio_2"',
        'unit1 = "output * split_ratio_2"',
        "not valid TOML: Cannot overwrite a value",
    ),
    ("architecture", "dangling"): (
        MULTI,
        '2 = "pst-oc-paper"',
        '2 = "pst-oc-papr"',
        "modes.2: unknown architecture; known: cpd-two-ring, hst, ",
    ),
    ("design", "dangling architecture"): (
        DESIGN,
        'architecture = "pst-oc-paper"',
        'architecture = "pst"',
        "architecture: unknown architecture; known: cpd-two-ring",
    ),
    ("units", "wrong type"): (
        UNITS,
        "3650,3300",
        "fast,3300",
        "max_speed_rpm: must be a number (found 'fast')",
    ),
    ("units", "nan"): (
        UNITS,
        ",0.0096,49,",
        ",nan,49,",
        "inertia_kgm2: must be a number (found 'nan')",
    ),
    ("units", "inf"): (
        UNITS,
        ",0.0096,49,",
        ",0.0096,inf,",
        "mass_kg: must be a number (found 'inf')",
    ),
    ("units", "out of range"): (
        UNITS,
        ",49,1.44,",
        ",49,-1.44,",
        "cost: must be > 0 (found '-1.44')",
    ),
    ("units", "duplicate"): (
        UNITS,
        "S90-055,",
        "S90-042,",
        "id: duplicate value, must be unique (found 'S90-042')",
    ),
    ("units", "dangling"): (
        UNITS,
        "34,1.00,pourmovahed-1992",
        "34,1.00,wilson-2000",
        "loss_model: unknown loss model; known: poly-s90-075-synthetic, "
        "pourmovahed-1992 (found 'wilson-2000')",
    ),
    ("engine", "wrong type"): (
        ENGINE,
        "rated_power_kw = 90.0",
        "rated_power_kw = [90]",
        "rated_power_kw: must be a number (found [90])",
    ),
    ("engine", "nan"): (
        ENGINE,
        "inertia_kgm2 = 1.0",
        "inertia_kgm2 = nan",
        "inertia_kgm2: must be a number (found nan)",
    ),
    ("engine", "inf"): (
        ENGINE,
        "fuel_lhv_mj_per_kg = 42.8",
        "fuel_lhv_mj_per_kg = inf",
        "fuel_lhv_mj_per_kg: must be a number (found inf)",
    ),
    ("engine", "out of range"): (
        ENGINE,
        "willans_efficiency = 0.45",
        "willans_efficiency = 1.45",
        "willans_efficiency: must be in (0, 1] (found 1.45)",
    ),
    ("engine", "duplicate"): (
        ENGINE,
        "rated_speed_rpm = 2200.0",
        "rated_power_kw = 2200.0",
        "not valid TOML: Cannot overwrite a value",
    ),
    ("engine", "dangling"): (
        ENGINE,
        '= "jd-4045-90kw.csv"',
        '= "jd-4045.csv"',
        "full_load_curve: file not found beside this file (found 'jd-4045.csv')",
    ),
    ("engine curve", "wrong type"): (
        CURVE,
        "1000,340.0",
        "1000,lots",
        "torque_nm: must be a number (found 'lots')",
    ),
    ("engine curve", "inf"): (
        CURVE,
        "1200,410.0",
        "inf,410.0",
        "speed_rpm: must be a number (found 'inf')",
    ),
    ("engine curve", "out of range"): (
        CURVE,
        "1000,340.0",
        "1000,-340.0",
        "torque_nm: must be >= 0 (found '-340.0')",
    ),
    ("engine curve", "duplicate"): (
        CURVE,
        "1200,410.0",
        "1000,410.0",
        "speed_rpm: must increase strictly (found '1000')",
    ),
    ("vehicle", "wrong type"): (
        VEHICLE,
        "mass_kg = 10000.0",
        'mass_kg = "10 t"',
        "mass_kg: must be a number (found '10 t')",
    ),
    ("vehicle", "nan"): (
        VEHICLE,
        "max_slope = 0.30",
        "max_slope = nan",
        "max_slope: must be a number (found nan)",
    ),
    ("vehicle", "out of range"): (
        VEHICLE,
        "gearbox = 0.98",
        "gearbox = 1.98",
        "efficiency.gearbox: must be in (0, 1] (found 1.98)",
    ),
    ("vehicle", "duplicate"): (
        VEHICLE,
        "axle = 0.98",
        "gearbox = 0.98",
        "not valid TOML: Cannot overwrite a value",
    ),
    # the inertias both models read (moved here from the dynamic parameter set)
    ("vehicle", "inertia out of range"): (
        VEHICLE,
        "planetary_member_kgm2 = 0.04",
        "planetary_member_kgm2 = -0.04",
        "inertias.planetary_member_kgm2: must be >= 0 (found -0.04)",
    ),
    ("vehicle", "inertia nan"): (
        VEHICLE,
        "output_shaft_kgm2 = 0.03",
        "output_shaft_kgm2 = nan",
        "inertias.output_shaft_kgm2: must be a number (found nan)",
    ),
    ("vehicle", "inertia wrong type"): (
        VEHICLE,
        "input_shaft_kgm2 = 0.05",
        'input_shaft_kgm2 = "0.05"',
        "inertias.input_shaft_kgm2: must be a number (found '0.05')",
    ),
    ("vehicle", "inertia unknown key"): (
        VEHICLE,
        "wheels_kgm2 = 0.0",
        "wheel_kgm2 = 0.0",
        "inertias.wheel_kgm2: unknown key; did you mean wheels_kgm2?",
    ),
    ("design", "wrong type"): (
        DESIGN,
        "[20.0, 4.0]",
        '"20, 4"',
        "gearbox_ratios: must be a list of numbers (found '20, 4')",
    ),
    ("design", "nan"): (
        DESIGN,
        "axle_ratio = 4.25",
        "axle_ratio = -nan",
        "axle_ratio: must be a number (found nan)",
    ),
    ("design", "out of range"): (
        DESIGN,
        "split_ratio_1 = 1.4",
        "split_ratio_1 = -1.4",
        "split_ratio_1: must be > 0 (found -1.4)",
    ),
    ("design", "duplicate"): (
        DESIGN,
        "unit2 = ",
        "unit1 = ",
        "not valid TOML: Cannot overwrite a value",
    ),
    ("design", "dangling"): (
        DESIGN,
        'unit1 = "S90-042"',
        'unit1 = "S90-999"',
        "unit1: unknown unit; known: S90-042",
    ),
    ("loss model", "wrong type"): (
        LOSS,
        "Cs = 4.26e-9",
        'Cs = "small"',
        "Cs: must be a number (found 'small')",
    ),
    ("loss model", "nan"): (LOSS, "Cv = 23.5e3", "Cv = nan", "Cv: must be a number (found nan)"),
    ("loss model", "out of range"): (
        LOSS,
        "density_kgm3 = 870.0",
        "density_kgm3 = -870.0",
        "density_kgm3: must be > 0 (found -870.0)",
    ),
    ("loss model", "duplicate"): (
        LOSS,
        "Ch = 53.6",
        "Cf = 53.6",
        "not valid TOML: Cannot overwrite a value",
    ),
    ("loss model", "dangling"): (
        POLY_TOML,
        '"poly-s90-075-synthetic.csv"',
        '"poly.csv"',
        "coefficients: file not found beside this file (found 'poly.csv')",
    ),
    ("loss polynomial", "wrong type"): (
        POLY,
        "0,0,1,",
        "0,0,one,",
        "k: must be a number (found 'one')",
    ),
    ("loss polynomial", "nan"): (
        POLY,
        "0,0,2,-0.0001414458108",
        "0,0,2,nan",
        "torque_loss: must be a number (found 'nan')",
    ),
    ("loss polynomial", "out of range"): (
        POLY,
        "0,0,1,",
        "0,0,-1,",
        "k: must be >= 0 (found '-1')",
    ),
    ("loss polynomial", "duplicate"): (
        POLY,
        "0,0,2,",
        "0,0,1,",
        "i: the term (i, j, k) appears more than once",
    ),
    ("planetary", "wrong type"): (
        PLANETARY,
        "min_teeth = 17",
        "min_teeth = 17.5",
        "min_teeth: must be a whole number (found 17.5)",
    ),
    ("planetary", "inf"): (
        PLANETARY,
        "max_ratio = 8.0",
        "max_ratio = inf",
        "max_ratio: must be a number (found inf)",
    ),
    ("planetary", "out of range"): (
        PLANETARY,
        "min_ratio = 1.2",
        "min_ratio = 9.0",
        "min_ratio: must be < max_ratio (8) (found 9.0)",
    ),
    ("planetary", "duplicate"): (
        PLANETARY,
        "[3, 4, 5]",
        "[3, 4, 4]",
        "planet_counts: lists an item more than once (found 4)",
    ),
    ("cycle", "wrong type"): (
        CYCLE,
        "0.1,0.16,1,",
        "0.1,slow,1,",
        "speed_kmh: must be a number (found 'slow')",
    ),
    ("cycle", "nan"): (
        CYCLE,
        "0.1,0.16,1,0.015,0.0,",
        "0.1,0.16,1,0.015,nan,",
        "slope: must be a number (found 'nan')",
    ),
    ("cycle", "out of range"): (
        CYCLE,
        "0.1,0.16,1,",
        "0.1,99,1,",
        "speed_kmh: must be in [-60.0, 60.0] (found '99')",
    ),
    ("cycle", "duplicate"): (
        CYCLE,
        "0.1,0.16,1,",
        "0.0,0.16,1,",
        "time_s: must increase strictly (found '0.0')",
    ),
    ("segments", "wrong type"): (
        SEGMENTS,
        "gear = [[0, 1],",
        "gear = [0, 1,",
        "gear: must be a list of [x, y] pairs of numbers",
    ),
    ("segments", "nan"): (
        SEGMENTS,
        "end_s = 120.0",
        "end_s = nan",
        "end_s: must be a number (found nan)",
    ),
    ("segments", "out of range"): (
        SEGMENTS,
        "dt_s = 0.1",
        "dt_s = -0.1",
        "dt_s: must be > 0 (found -0.1)",
    ),
    ("segments", "out of range, sampled"): (
        SEGMENTS,
        "[25, 40], [35, 40]",
        "[25, 40], [35, 80]",
        "speed_kmh: must be in [-60.0, 60.0] (sampled at t = 30.1 s) (found 60.4)",
    ),
    ("segments", "out of order"): (
        SEGMENTS,
        "[85, 5], [90, 0]",
        "[85, 5], [80, 0]",
        "speed_kmh: times must not decrease (found 80.0)",
    ),
    ("segments", "duplicate"): (
        SEGMENTS,
        "[6.25, 1], [6.25, 2]",
        "[6.25, 1], [6.25, 2], [6.25, 3]",
        "gear: a time may appear at most twice (a step) (found 6.25)",
    ),
    ("segments", "no points"): (
        SEGMENTS,
        "gear = [[0, 1], [6.25, 1],",
        "gear = [] # [[0, 1], [6.25, 1],",
        "gear: must not be empty (found [])",
    ),
    ("segments", "short of end_s"): (
        SEGMENTS,
        "[95, 0], [120, 0]]",
        "[95, 0]]",
        "pull_n: the last point's time must be >= end_s (120) (found 95.0)",
    ),
    ("dynamic", "wrong type"): (
        DYNAMIC,
        'full_load_curve = "brake"',
        "full_load_curve = 1",
        "engine.full_load_curve: must be a string (in quotes) (found 1)",
    ),
    ("dynamic", "nan"): (
        DYNAMIC,
        "ki_per_rad = 1.0 ",
        "ki_per_rad = nan ",
        "engine_controller.ki_per_rad: must be a number (found nan)",
    ),
    ("dynamic", "out of range"): (
        DYNAMIC,
        "bulk_modulus_pa = 1.0e9",
        "bulk_modulus_pa = 0",
        "circuit.bulk_modulus_pa: must be > 0 (found 0)",
    ),
    ("dynamic", "anti-stall out of order"): (
        DYNAMIC,
        "anti_stall_droop_start = 0.035",
        "anti_stall_droop_start = 0.2",
        "speed_controller.anti_stall_droop_start: must be < "
        "speed_controller.anti_stall_droop_full (0.08) (found 0.2)",
    ),
    ("dynamic", "anti-stall out of range"): (
        DYNAMIC,
        "anti_stall_floor = 0.1 ",
        "anti_stall_floor = 1.5 ",
        "speed_controller.anti_stall_floor: must be in [0, 1] (found 1.5)",
    ),
    ("dynamic", "overload time"): (
        DYNAMIC,
        "overload_time_s = 1.0 ",
        "overload_time_s = -1.0 ",
        "limits.overload_time_s: must be >= 0 (found -1.0)",
    ),
    ("dynamic", "duplicate"): (
        DYNAMIC,
        "ki_per_rad = 1.0 ",
        "kp_per_radps = 0.3 ",
        "not valid TOML: Cannot overwrite a value",
    ),
    ("dynamic", "inertias of before"): (
        DYNAMIC,
        "[numerics]",
        "[inertias]\nring_kgm2 = 0.08\n\n[numerics]",
        "inertias: the gear, shaft and wheel inertias moved to the "
        "vehicle file's [inertias] table (input_shaft_kgm2, "
        "ring_kgm2 -> planetary_member_kgm2, sun_kgm2 -> "
        "output_shaft_kgm2, wheels_kgm2), which the quasi-static "
        "model reads too; remove this table",
    ),
    ("study", "wrong type"): (
        STUDY,
        "trials = 400",
        'trials = "many"',
        "search.trials: must be a whole number (found 'many')",
    ),
    ("study", "nan"): (
        STUDY,
        "paper-120s = 1.0",
        "paper-120s = nan",
        "cycles.paper-120s: must be a number (found nan)",
    ),
    ("study", "out of range"): (
        STUDY,
        "trials = 400",
        "trials = 0",
        "search.trials: must be >= 1 (found 0)",
    ),
    ("study", "duplicate"): (
        STUDY,
        '"S90-042", "S90-055"',
        '"S90-042", "S90-042"',
        "units: lists an item more than once (found 'S90-042')",
    ),
    ("study", "dangling"): (
        STUDY,
        'vehicle = "paper-10t"',
        'vehicle = "paper-20t"',
        "vehicle: no vehicle of that name or path; known: paper-10t; did you mean "
        "paper-10t? (found 'paper-20t')",
    ),
    ("study", "dangling unit"): (
        STUDY,
        '"S90-055", ',
        '"S90-555", ',
        "units: unknown unit; known: S90-042",
    ),
}

# kind: what is said when its file is missing, and where: at the line that refers to it
# (file, text of that line), or by the loader asked for it by name (Catalog method, name), or
# naming the file alone (None)
MISSING = {
    "architecture": (
        (DESIGN, "architecture ="),
        "architecture: unknown architecture; known: cpd-two-ring, hst, mm-hst-oc, pst-ic",
    ),
    "units": (None, f"{UNITS}: file not found"),
    "engine": ((DESIGN, "engine ="), "engine: unknown engine; known: none"),
    "engine curve": (
        (ENGINE, "full_load_curve ="),
        "full_load_curve: file not found beside this file",
    ),
    "vehicle": ((DESIGN, "vehicle ="), "vehicle: unknown vehicle; known: none"),
    "design": (
        ("design", "paper-pst"),
        "paper-pst: no design of that name or path; known: paper-hst",
    ),
    "loss model": (
        (UNITS, "S90-042,"),
        "loss_model: unknown loss model; known: poly-s90-075-synthetic (found 'pourmovahed-1992')",
    ),
    "loss polynomial": (
        (POLY_TOML, "coefficients ="),
        "coefficients: file not found beside this file",
    ),
    "planetary": (None, f"{PLANETARY}: file not found"),
    "cycle": (
        ("cycle", "paper-120s"),
        "paper-120s: no cycle of that name or path; known: "
        "load-carry-90m, short-loading-40s, v-loading-27s",
    ),
    "segments": (
        ("segments", "paper-120s"),
        "paper-120s: no cycle segments file of that name or path; "
        "known: load-carry-90m, short-loading-40s, v-loading-27s",
    ),
    "dynamic": (
        ("dynamic", "default"),
        "default: no dynamic parameter set of that name or path; known: none",
    ),
    "study": (None, f"{STUDY}: file not found"),
}


def edited(root: Path, name: str, old: str, new: str, problem: str) -> str:
    return f"{name}:{edit(root, name, old, new)}: {problem}"


def missing(root: Path, kind: str):
    where, problem = MISSING[kind]
    observe = study if kind == "study" else load_catalog
    if where is not None and (root / where[0]).is_file():  # at the line that refers to it
        problem = f"{where[0]}:{line_of(root, *where)}: {problem}"
    elif where is not None:  # asked for by name
        observe = catalog_item(*where)
    remove(root, FILES[kind])
    return problem, observe


def cut(root: Path, name: str) -> str:
    return f"{name}:{cut_short(root, name)}: the last line has no line break"


# Each case breaks the copy and returns the start of the problem line expected and the call
# that must raise it.
CASES = {
    **{(kind, "missing"): lambda r, kind=kind: missing(r, kind) for kind in FILES},
    **{(kind, "empty"): lambda r, name=name: empty(r, name) for kind, name in FILES.items()},
    **{key: lambda r, e=e: edited(r, *e) for key, e in EDITS.items()},
    **{(kind, "cut short"): lambda r, name=name: cut(r, name) for kind, name in FILES.items()},
}


@pytest.fixture
def root(tmp_path):
    """A copy of the default catalogue's data files, and of a bundled study beside it."""
    shutil.copytree(
        DEFAULT_CATALOG_DIR,
        tmp_path,
        dirs_exist_ok=True,
        ignore=shutil.ignore_patterns("*.py", "__pycache__"),
    )
    shutil.copy(STUDIES_DIR / "small-pst.toml", tmp_path / STUDY)
    return tmp_path


def relative(problems, root: Path) -> list[str]:
    return [str(p).replace(f"{root}/", "") for p in problems]


@pytest.mark.parametrize("kind, way", CASES)
def test_bad_input_is_named_by_file_and_line(kind, way, root):
    broken = CASES[kind, way](root)
    default = study if kind == "study" else load_catalog
    expected, observe = broken if isinstance(broken, tuple) else (broken, default)
    with pytest.raises(InputError) as raised:
        observe(root)
    lines = relative(raised.value.problems, root)
    assert any(line.startswith(expected) for line in lines), lines
    assert all("\n" not in line and "Traceback" not in line for line in lines)
    if observe is load_catalog:  # the checker returns the same problems, without raising
        assert relative(read_catalog(root).problems, root) == lines


def test_a_vehicle_without_its_inertias_is_refused(root):
    """The [inertias] table is required: both models spin what it says, no default in code."""
    path = root / VEHICLE
    text = path.read_text()
    start, end = text.index("[inertias]"), text.index("[scenarios]")
    path.write_text(text[:start] + text[end:])
    lines = relative(read_catalog(root).problems, root)
    assert lines == [
        f"{VEHICLE}:1: inertias: missing required table [inertias] (lumped inertias "
        "of the driveline, read by the quasi-static and the dynamic model [kg m^2])"
    ]
    with pytest.raises(InputError):
        load_catalog(root)


def test_a_cycle_of_one_sample_is_refused(root):
    path = root / CYCLE
    path.write_text("".join(path.read_text().splitlines(keepends=True)[:2]))
    assert relative(read_catalog(root).problems, root) == [
        f"{CYCLE}:2: time_s: a cycle needs at least two samples (found '0.0')"
    ]


def test_a_study_catalogue_folder_that_is_not_there(root):
    edit(root, STUDY, 'vehicle = "paper-10t"', 'catalog = "nowhere"\nvehicle = "paper-10t"')
    with pytest.raises(InputError) as raised:
        load_study(root / STUDY)
    assert relative(raised.value.problems, root) == [
        f"{STUDY}:4: catalog: catalogue folder not found (found 'nowhere')"
    ]


def test_the_copies_are_valid_before_breaking(root):
    assert read_catalog(root).problems == []
    study(root)  # builds


# One command per kind: the case and the command that reports it.
SMOKE = [
    (kind, "out of range")
    for kind in (
        "units",
        "engine",
        "engine curve",
        "vehicle",
        "design",
        "loss model",
        "loss polynomial",
        "planetary",
        "cycle",
        "segments",
        "dynamic",
    )
]


@pytest.mark.parametrize("kind, way", [*SMOKE, ("study", "dangling")])
def test_the_command_exits_1_with_the_problem_line(kind, way, root):
    expected = CASES[kind, way](root)
    if kind == "study":
        command = [str(PSTOPT), "study", "check", str(root / STUDY)]
    else:
        command = [str(PSTOPT), "catalog", "check", str(root)]
    run = subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=root)
    assert run.returncode == 1, run.stdout + run.stderr
    assert "Traceback" not in run.stdout + run.stderr
    printed = [
        line.removeprefix("error: ") for line in relative_text(run.stdout + run.stderr, root)
    ]
    assert any(line.startswith(expected) for line in printed), printed


def relative_text(text: str, root: Path) -> list[str]:
    return text.replace(f"{root}/", "").splitlines()
