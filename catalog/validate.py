"""Reading and validating input files, collecting every problem as a :class:`Problem`.

The one validation framework of every file kind: CSV tables against pandera models
(:func:`read_table`), TOML files against a :class:`~pstopt.catalog.schemas.TomlSpec`
(:func:`read_toml`, or :func:`check_toml` for text, as study files use it), whole catalogue
folders (:func:`read_catalog`). Nothing here raises for bad input and nothing modifies a file:
each reader returns the data it could read (or None) and the list of problems, located by file,
line (as an editor shows it; the CSV header is line 1) and column or key. The rules are in
:mod:`pstopt.catalog.schemas`.

Every text file must end with a line break: one that does not may have been cut short, and a
number cut in its last line would otherwise pass unnoticed. An empty file, a missing key or a
problem of a whole table is reported at line 1 or at the table's header.
CSV files may contain blank lines and whole-line ``#`` comments; cells are stripped of spaces.
"""

from __future__ import annotations

import csv
import difflib
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np
import pandas as pd
import pandera.pandas as pa

from pstopt.catalog import schemas
from pstopt.catalog.schemas import CycleTable, EngineCurveTable, Key, TomlSpec, UnitsTable
from pstopt.catalog.segments import cycle_table, sample
from pstopt.errors import InputError, Problem

# Kinds of catalogue items kept one per file: kind -> (folder, file name ending, what one is
# called), in checking order.
KINDS = {
    "architectures": ("architectures", ".toml", "architecture"),
    "loss_models": ("loss_models", ".toml", "loss model"),
    "engines": ("engines", ".toml", "engine"),
    "vehicles": ("vehicles", ".toml", "vehicle"),
    "torque_converters": ("torque_converters", ".toml", "torque converter"),
    "designs": ("designs", ".toml", "design"),
    "cycles": ("cycles", ".csv", "cycle"),
    "segments": ("cycles", ".segments.toml", "cycle segments file"),
    "dynamic": ("dynamic", ".toml", "dynamic parameter set"),
}
ITEM_KINDS = tuple(KINDS)
FOLDER = {kind: folder for kind, (folder, _, _) in KINDS.items()}
SUFFIX = {kind: suffix for kind, (_, suffix, _) in KINDS.items()}
SINGULAR = {"units": "unit", **{kind: what for kind, (_, _, what) in KINDS.items()}}

References = dict  # kind -> set of known names (None: not known, not checked)
#: A validated TOML item's data: its keys as its schema reads them (numbers float, tables dicts).
TomlData: TypeAlias = dict[str, Any]
#: One validated catalogue item: a TOML file's data, or a cycle's table.
ItemData: TypeAlias = TomlData | pd.DataFrame
#: Where an item comes from: its file; a unit's as (file, line).
Origin: TypeAlias = Path | tuple[Path, int]


def unknown_name(kind: str, names) -> str:
    """What is wrong with a name that is not among ``names`` of a kind."""
    names = sorted(names)
    shown = ", ".join(names[:10]) + (", ..." if len(names) > 10 else "")
    return f"unknown {SINGULAR.get(kind, kind)}; known: {shown or 'none'}"


CUT_SHORT = (
    "the last line has no line break at its end: is the file cut short? "
    "(if it is complete, end it with a line break)"
)


def check_text(text: str, where: str) -> list[Problem]:
    """Problems of a file's text as a whole: empty, or cut short (no line break at its end)."""
    if not text.strip():
        return [Problem(where, 1, None, "file is empty")]
    if not text.endswith(("\n", "\r")):
        return [Problem(where, text.count("\n") + 1, None, CUT_SHORT)]
    return []


def read_text(path: Path) -> tuple[str | None, list[Problem]]:
    """A file's text (None when missing, unreadable or empty) and its problems."""
    where = str(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None, [Problem(where, None, None, "file not found")]
    except OSError as exc:
        return None, [Problem(where, None, None, f"cannot read file: {exc.strerror}")]
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        return None, [Problem(where, line, None, "not UTF-8 text")]
    problems = check_text(text, where)
    return (text if text.strip() else None), problems


# --- CSV -------------------------------------------------------------------------------------


def _parse_csv(path: Path, text: str):
    """Header, its line, data rows as (line, cells) and problems of the CSV structure."""
    where, problems, rows = str(path), [], []
    # Comment lines become blank lines so that the reader's line count stays the editor's.
    lines = [
        "\n" if line.lstrip().startswith("#") else line for line in text.splitlines(keepends=True)
    ]
    reader = csv.reader(lines)
    header, header_line, start = None, None, 1
    try:
        for cells in reader:
            line, start = start, reader.line_num + 1
            cells = [cell.strip() for cell in cells]
            if not any(cells):
                continue
            if header is None:
                header = [name or f"(unnamed column {i})" for i, name in enumerate(cells, start=1)]
                header_line = line
            elif len(cells) != len(header):
                problems.append(
                    Problem(
                        where,
                        line,
                        None,
                        f"expected {len(header)} fields as in the header, found {len(cells)}",
                    )
                )
            else:
                rows.append((line, [cell or None for cell in cells]))
    except csv.Error as exc:
        problems.append(Problem(where, reader.line_num, None, f"not valid CSV: {exc}"))
    return header, header_line, rows, problems


def _describe_check(check: str) -> str:
    """A pandera check name such as ``greater_than(0)`` as ``must be > 0``."""
    patterns = [
        (r"greater_than_or_equal_to\((.+)\)", "must be >= {0}"),
        (r"greater_than\((.+)\)", "must be > {0}"),
        (r"less_than_or_equal_to\((.+)\)", "must be <= {0}"),
        (r"less_than\((.+)\)", "must be < {0}"),
        (r"in_range\((.+), (.+)\)", "must be in [{0}, {1}]"),
        (r"isin\((.+)\)", "must be one of {0}"),
        (r"field_uniqueness", "duplicate value, must be unique"),
        (r"not_nullable", "missing value"),
        (r"dtype\((.+)\)", "wrong type, expected {0}"),
    ]
    for pattern, message in patterns:
        if match := re.fullmatch(pattern, check):
            return message.format(*match.groups())
    return check  # a custom check: its error text


def _failures_to_problems(
    where: str, failures: pd.DataFrame, raw: pd.DataFrame, header_line: int, seen: set
) -> list[Problem]:
    """pandera's failure cases as problems; ``seen`` holds (line, column) already reported."""
    problems = []
    missing_columns = (failures["check"] == "column_in_dataframe").any()
    for case in failures.itertuples(index=False):
        check, column, index = str(case.check), case.column, case.index
        if check == "column_in_dataframe":
            problems.append(Problem(where, header_line, case.failure_case, "missing column"))
            continue
        if check == "column_in_schema":
            problems.append(Problem(where, header_line, case.failure_case, "unknown column"))
            continue
        if index is None or pd.isna(index):  # a check that could not run
            if not missing_columns:
                problems.append(
                    Problem(where, None, column, f"check failed: {check}", case.failure_case)
                )
            continue
        line = int(index)
        if case.schema_context == "DataFrameSchema":  # a dataframe check: "COLUMN: message"
            column, _, message = check.partition(": ")
        else:
            message = _describe_check(check)
        if (line, column) in seen:
            continue
        seen.add((line, column))
        known_cell = column in raw.columns and line in raw.index
        found = raw.at[line, column] if known_cell else case.failure_case
        problems.append(Problem(where, line, column, message, None if pd.isna(found) else found))
    return problems


def read_table(
    path: Path, model: type[pa.DataFrameModel], references: References | None = None
) -> tuple[pd.DataFrame | None, list[Problem]]:
    """Read and validate one CSV table against ``model``.

    The frame is indexed by line number, numeric columns are float; it is None when the file
    could not be read into a table at all. Problems are sorted by line.
    """
    where = str(path)
    text, problems = read_text(path)
    if text is None:
        return None, problems
    header, header_line, rows, more = _parse_csv(path, text)
    problems += more
    if header is None:
        return None, problems + [Problem(where, 1, None, "no header line, only comments")]
    duplicated = sorted({name for name in header if header.count(name) > 1})
    for name in duplicated:
        problems.append(Problem(where, header_line, name, "column appears more than once"))
    if duplicated:
        return None, problems
    if not rows:  # (rows with the wrong number of fields are reported already)
        if not more:
            problems.append(Problem(where, header_line, None, "no data rows"))
        return None, problems
    raw = pd.DataFrame(
        [cells for _, cells in rows],
        columns=header,
        dtype="str",
        index=pd.Index([line for line, _ in rows], name="line"),
    )
    table, more = validate_frame(where, raw, model, header_line, references)
    problems = sorted(problems + more, key=lambda p: p.line or 0)
    return table, problems


def validate_frame(
    where: str,
    raw: pd.DataFrame,
    model: type[pa.DataFrameModel],
    header_line: int | None = None,
    references: References | None = None,
) -> tuple[pd.DataFrame, list[Problem]]:
    """Validate a table (index: the line of each row) against ``model``; numeric columns become
    float. ``raw`` gives the values shown as found."""
    problems: list[Problem] = []
    table = raw.copy()
    seen: set = set()
    schema = model.to_schema()
    for name, column in schema.columns.items():
        if name not in table.columns or not str(column.dtype).startswith(("float", "int")):
            continue
        values = pd.to_numeric(table[name], errors="coerce").astype(float)
        bad = table[name].notna() & ~np.isfinite(values)
        for line in table.index[bad]:
            problems.append(Problem(where, int(line), name, "must be a number", raw.at[line, name]))
            seen.add((int(line), name))
        table[name] = values.where(~bad)
    try:
        model.validate(table, lazy=True)
    except pa.errors.SchemaErrors as exc:
        problems += _failures_to_problems(where, exc.failure_cases, raw, header_line, seen)

    for name, column in schema.columns.items():
        kind = (column.metadata or {}).get("references")
        known = (references or {}).get(kind)
        if kind is None or known is None or name not in table.columns:
            continue
        for line, value in table[name].items():
            if pd.notna(value) and value not in known:
                problems.append(Problem(where, int(line), name, unknown_name(kind, known), value))
    return table, problems


# --- TOML ------------------------------------------------------------------------------------

_TABLE_HEADER = re.compile(r"^\s*\[+\s*([^\]]+?)\s*\]+")
_KEY_LINE = re.compile(r"^\s*([A-Za-z0-9_\-./:\"' ]+?)\s*=")


def key_lines(text: str) -> dict[str, int]:
    """Line of every key and table header, by dotted path (``efficiency.gearbox``)."""
    lines, table = {}, ""
    for number, line in enumerate(text.splitlines(), start=1):
        if match := _TABLE_HEADER.match(line):
            table = re.sub(r"[\s\"']", "", match.group(1))
            lines.setdefault(table, number)
        elif match := _KEY_LINE.match(line):
            key = re.sub(r"[\s\"']", "", match.group(1))
            lines.setdefault(f"{table}.{key}" if table else key, number)
    return lines


def line_of(lines: dict[str, int], path: str) -> int:
    """The line of a dotted key, else of the nearest table that holds it, else 1 (the top)."""
    while path:
        if path in lines:
            return lines[path]
        path = path.rpartition(".")[0]
    return 1


def parse_toml(text: str, where: str) -> tuple[dict | None, list[Problem]]:
    """The parsed TOML text, or None and the syntax error located by line."""
    try:
        return tomllib.loads(text), []
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        line = getattr(exc, "lineno", None)
        if match := re.search(r"\s*\(at line (\d+), column (\d+)\)$", message):
            line = int(match.group(1))
            message = f"{message[: match.start()]} at character {match.group(2)}"
        elif match := re.search(r"\s*\(at end of document\)$", message):
            line = text.count("\n") + 1
            message = f"{message[: match.start()]} at the end of the file"
        return None, [Problem(where, line, None, f"not valid TOML: {message}")]


_TYPE_WANTED = {
    "number": "must be a number",
    "integer": "must be a whole number",
    "string": "must be a string (in quotes)",
    "numbers": "must be a list of numbers",
    "integers": "must be a list of whole numbers",
    "strings": "must be a list of strings",
    "points": "must be a list of [x, y] pairs of numbers",
    "table": "must be a table",
    "any table": "must be a table",
}


def _typed(value, key: Key):
    """``value`` converted to the key's type, or None with what is wrong.

    A ``bounds`` table is returned as is (its keys are checked by the caller)."""
    number, integer = schemas.is_finite_number, schemas.is_integer
    is_list = isinstance(value, list)
    if key.type == "bounds":
        if number(value):
            return {"min": float(value), "max": float(value), "step": None, "grid": None}, None
        if is_list and len(value) == 2 and all(number(v) for v in value):
            low, high = map(float, value)
            return {"min": low, "max": high, "step": None, "grid": None}, None
        if isinstance(value, dict):
            return value, None
        return None, f"must be a number (fixed), [min, max] or {{{', '.join(key.keys or ())}}}"
    ok, convert = {
        "number": (number(value), float),
        "integer": (integer(value), None),
        "string": (isinstance(value, str), None),
        "numbers": (is_list and all(number(v) for v in value), lambda v: tuple(map(float, v))),
        "integers": (is_list and all(integer(v) for v in value), list),
        "strings": (is_list and all(isinstance(v, str) for v in value), tuple),
        "points": (
            is_list
            and all(
                isinstance(v, list) and len(v) == 2 and all(number(x) for x in v) for v in value
            ),
            lambda v: tuple((float(a), float(b)) for a, b in v),
        ),
        "table": (isinstance(value, dict), None),
        "any table": (isinstance(value, dict), None),
    }[key.type]
    if not ok:
        return None, _TYPE_WANTED[key.type]
    return (value if convert is None else convert(value)), None


def _check_value(
    where: str, value, key: Key, lines: dict[str, int], references: References, path: str
) -> tuple[object, list[Problem]]:
    """One value checked against its key: the converted value (None if wrong) and problems."""
    typed, wrong = _typed(value, key)
    found = value
    nested_table = key.type == "table" or (key.type == "bounds" and isinstance(value, dict))
    if wrong is None and nested_table:
        typed, nested = _check_keys(
            where, value, key.keys, lines, references, f"{path}.", key.values
        )
        if nested:
            return (typed if key.type == "table" else None), nested
        if key.type == "bounds":
            typed = {name: typed.get(name) for name in ("min", "max", "step", "grid")}
    for check in key.checks if wrong is None else ():
        if (wrong := check(typed)) is not None:
            if isinstance(wrong, tuple):
                wrong, found = wrong
            break
    if (
        wrong is None
        and key.ref
        and references.get(key.ref) is not None
        and typed not in references[key.ref]
    ):
        wrong = unknown_name(key.ref, references[key.ref])
    if wrong is None:
        return typed, []
    return None, [Problem(where, line_of(lines, path), path, wrong, found)]


def _check_keys(
    where: str,
    data: dict,
    keys: dict[str, Key] | None,
    lines: dict[str, int],
    references: References,
    prefix: str = "",
    values: Key | None = None,
) -> tuple[dict, list[Problem]]:
    """Check a (possibly nested) table: the keys that passed, converted, and the problems.

    Keys not in ``keys`` are checked against ``values`` when it is given, else unknown."""
    clean, problems, keys = {}, [], keys or {}
    for name, value in data.items():
        path = prefix + name
        key = keys.get(name, values)
        if key is None:
            close = difflib.get_close_matches(name, keys, n=1)
            hint = f"; did you mean {close[0]}?" if close else f"; known keys: {', '.join(keys)}"
            problems.append(Problem(where, line_of(lines, path), path, "unknown key" + hint))
            continue
        typed, found = _check_value(where, value, key, lines, references, path)
        problems += found
        if typed is not None:
            clean[name] = typed
    for name, key in keys.items():
        if key.required and name not in data:
            what = (
                f"missing required table [{prefix}{name}] ({key.description})"
                if key.type == "table"
                else "missing required key"
            )
            problems.append(Problem(where, line_of(lines, prefix.rstrip(".")), prefix + name, what))
    return clean, problems


def check_toml(
    text: str,
    where: str,
    spec: TomlSpec,
    references: References | None = None,
    expect_name: str | None = None,
) -> tuple[dict | None, list[Problem]]:
    """Validate the text of one TOML file against ``spec``: the keys that passed (numbers as
    float) and every problem, sorted by line; the dict is None when the text is not TOML."""
    problems = check_text(text, where)
    data, more = parse_toml(text, where) if text.strip() else (None, [])
    if data is None:
        return None, problems + more
    lines, references = key_lines(text), references or {}
    if spec.variants is None:
        clean, more = _check_keys(where, data, spec.keys, lines, references)
    else:  # the other keys depend on the value of one key
        selector, variants = spec.variants
        clean, more = _check_keys(
            where, {k: v for k, v in data.items() if k in spec.keys}, spec.keys, lines, references
        )
        if selector in clean:
            others = {k: v for k, v in data.items() if k not in spec.keys}
            more_clean, most = _check_keys(
                where, others, variants[clean[selector]], lines, references
            )
            clean.update(more_clean)
            more += most
    problems += more
    for rule in spec.rules:
        for key, message, found in rule(clean):
            problems.append(Problem(where, line_of(lines, key), key, message, found))
    if expect_name is not None and clean.get("name", expect_name) != expect_name:
        problems.append(
            Problem(
                where,
                line_of(lines, "name"),
                "name",
                f"must match the file name ({expect_name})",
                clean["name"],
            )
        )
    problems.sort(key=lambda p: p.line or 0)
    return clean, problems


def read_toml(
    path: Path, spec: TomlSpec, references: References | None = None, expect_name: str | None = None
) -> tuple[dict | None, list[Problem]]:
    """Read and validate one TOML file (see :func:`check_toml`)."""
    text, problems = read_text(path)
    if text is None:
        return None, problems
    return check_toml(text, str(path), spec, references, expect_name)


# --- items and whole catalogues --------------------------------------------------------------


def read_item(
    kind: str, path: Path, references: References | None = None, expect_name: str | None = None
) -> tuple[ItemData | None, list[Problem]]:
    """Read and validate one catalogue item of ``kind`` (``designs``, ``cycles``, ...).

    A cycle is a DataFrame; an engine's ``full_load_curve`` is replaced by its validated table.
    The data is None when there are problems.
    """
    if kind == "cycles":
        data, problems = read_table(path, CycleTable, references)
        return (None if problems else data), problems
    spec = _design_spec(path) if kind == "designs" else schemas.TOML_SPECS[kind]
    data, problems = read_toml(path, spec, references, expect_name)
    if data is None:
        return None, problems
    if kind == "torque_converters" and "characteristics" in data:
        data["characteristics_table"], more = _converter_table(path, data["characteristics"])
        problems += more
    if kind == "engines" and "full_load_curve" in data:
        data["full_load_curve"], more = _engine_curve(path, data)
        problems += more
    if kind == "engines" and "fuel_map" in data:
        data["fuel_map_file"] = data["fuel_map"]
        data["fuel_map"], more = _fuel_map(path, data["fuel_map"])
        problems += more
    elif kind == "loss_models" and data.get("form") == "polynomial":
        data["coefficients_table"], more = _loss_polynomial(path, data)
        problems += more
    elif kind == "segments" and not problems:  # sampling needs every key
        problems += _segments_sampled(path, data)
    return (None if problems else data), problems


def _segments_sampled(path: Path, data: dict) -> list[Problem]:
    """The values of a segments file as sampled, checked against the cycle table's rules and
    reported at their column's key (one problem per column and check)."""
    lines = key_lines(path.read_text(encoding="utf-8-sig"))
    table = sample(data)
    _, found = validate_frame(str(path), table, CycleTable)
    problems, seen = [], set()
    for problem in found:
        if (problem.column, problem.message) in seen:
            continue
        seen.add((problem.column, problem.message))
        time = table.at[problem.line, "time_s"] if problem.line in table.index else None
        at = "" if time is None else f" (sampled at t = {time:g} s)"
        found = problem.found
        if isinstance(found, (float, np.floating)):  # a sampled value, not one of the file's
            found = float(f"{found:.6g}")
        problems.append(
            Problem(
                str(path),
                line_of(lines, problem.column or ""),
                problem.column,
                problem.message + at,
                found,
            )
        )
    return problems


def _loss_polynomial(path: Path, model: dict) -> tuple[pd.DataFrame | None, list[Problem]]:
    """The coefficient table of an Eq. (19) loss model, with exponents within its degree."""
    lines = key_lines(path.read_text(encoding="utf-8-sig"))
    where, name = str(path), model.get("coefficients")
    if name is None:
        return None, []
    if not (path.parent / name).is_file():
        return None, [
            Problem(
                where,
                line_of(lines, "coefficients"),
                "coefficients",
                "file not found beside this file",
                name,
            )
        ]
    table, problems = read_table(path.parent / name, schemas.PolynomialLossTable)
    if table is None or problems or "degree" not in model:
        return None, problems
    too_high = table[["i", "j", "k"]].sum(axis=1) > model["degree"]
    for row in np.flatnonzero(too_high.to_numpy()):
        problems.append(
            Problem(
                str(path.parent / name),
                int(table.index[row]),
                "i",
                f"i + j + k above the model's degree {model['degree']}",
                tuple(int(v) for v in table[["i", "j", "k"]].iloc[row]),
            )
        )
    return table, problems


def _engine_curve(path: Path, engine: dict) -> tuple[pd.DataFrame | None, list[Problem]]:
    """The engine's full-load curve, which must span its speeds from low idle to high idle."""
    lines = key_lines(path.read_text(encoding="utf-8-sig"))
    where, name = str(path), engine["full_load_curve"]
    if not (path.parent / name).is_file():
        return None, [
            Problem(
                where,
                line_of(lines, "full_load_curve"),
                "full_load_curve",
                "file not found beside this file",
                name,
            )
        ]
    curve, problems = read_table(path.parent / name, EngineCurveTable)
    if curve is None or problems:
        return None, problems
    low, high = curve["speed_rpm"].min(), curve["speed_rpm"].max()
    if "low_idle_rpm" in engine and engine["low_idle_rpm"] < low:
        problems.append(
            Problem(
                where,
                line_of(lines, "low_idle_rpm"),
                "low_idle_rpm",
                f"below the full-load curve, which starts at {low:g} rpm",
                engine["low_idle_rpm"],
            )
        )
    if "high_idle_rpm" in engine and engine["high_idle_rpm"] > high:
        problems.append(
            Problem(
                where,
                line_of(lines, "high_idle_rpm"),
                "high_idle_rpm",
                f"above the full-load curve, which ends at {high:g} rpm",
                engine["high_idle_rpm"],
            )
        )
    return curve, problems


#: Missing grid points of a fuel map named one by one; more are counted.
MAX_LISTED_POINTS = 5


def _fuel_map(path: Path, name: str) -> tuple[pd.DataFrame | None, list[Problem]]:
    """An engine's fuel map (:class:`~pstopt.catalog.schemas.FuelMapTable`): exactly one of
    its value columns, every (speed, torque) pair of its grid once; a missing point is named."""
    lines = key_lines(path.read_text(encoding="utf-8-sig"))
    file = path.parent / name
    if not file.is_file():
        return None, [
            Problem(
                str(path),
                line_of(lines, "fuel_map"),
                "fuel_map",
                "file not found beside this file",
                name,
            )
        ]
    table, problems = read_table(file, schemas.FuelMapTable)
    if table is None or problems:
        return None, problems
    where = str(file)
    header = _parse_csv(file, file.read_text(encoding="utf-8-sig"))[1]
    given = [c for c in schemas.FUEL_MAP_VALUES if c in table]
    if len(given) != 1:
        return None, [
            Problem(
                where,
                header,
                None,
                "needs exactly one of the columns " + " or ".join(schemas.FUEL_MAP_VALUES),
                ", ".join(given) or None,
            )
        ]
    points = table[["speed_rpm", "torque_nm"]]
    for line in points.index[points.duplicated()]:
        speed, torque = points.loc[line]
        same = (points["speed_rpm"] == speed) & (points["torque_nm"] == torque)
        first = int(points.index[same.to_numpy()][0])
        problems.append(
            Problem(
                where,
                int(line),
                "torque_nm",
                f"the point ({speed:g} rpm, {torque:g} N m) appears more than "
                f"once (first at line {first})",
                torque,
            )
        )
    speeds, torques = np.unique(points["speed_rpm"]), np.unique(points["torque_nm"])
    if len(speeds) < 2 or len(torques) < 2:
        problems.append(
            Problem(
                where,
                header,
                None,
                "needs at least two speeds and two torques (a grid)",
                f"{len(speeds)} x {len(torques)}",
            )
        )
    have = set(map(tuple, points.to_numpy()))
    missing = [(n, t) for n in speeds for t in torques if (n, t) not in have]
    for n, t in missing[:MAX_LISTED_POINTS]:
        problems.append(
            Problem(
                where,
                header,
                None,
                f"missing grid point {n:g} rpm, {t:g} N m: "
                f"the map must be a full grid of its {len(speeds)} speeds x "
                f"{len(torques)} torques",
            )
        )
    if len(missing) > MAX_LISTED_POINTS:
        problems.append(
            Problem(
                where,
                header,
                None,
                f"... and {len(missing) - MAX_LISTED_POINTS} more missing grid points",
            )
        )
    return table, problems


def architecture_ratios(data: dict, architectures: dict[str, dict]) -> tuple[str, ...] | None:
    """The ratio variables of an architecture file's (validated) data, its modes' included;
    None where a mode is unknown or itself multi-mode."""
    from pstopt.catalog.schemas import RATIO_KEYS, layout_of

    if data.get("family") == schemas.CONVERTER_FAMILY:
        return ()
    layouts = []
    for name in (data.get("modes") or {}).values():
        mode = architectures.get(name)
        if mode is None or mode.get("modes") is not None:
            return None
        layouts.append(layout_of(mode))
    if data.get("modes") is None:
        layouts = [layout_of(data)]
    used = set()
    for lay in layouts:
        used |= {
            "planetary_ratio" if p == "planetary" else "planetary_ratio_2"
            for p, _ in lay.planetaries
        }
        used |= {link.ratio for link in (lay.unit1, lay.unit2) if link.ratio}
    return tuple(k for k in RATIO_KEYS if k in used)


def design_ratio_problems(
    where: str, text: str, data: dict, architectures: dict[str, dict]
) -> list[Problem]:
    """A design sets exactly the ratio variables its architecture uses."""
    from pstopt.catalog.schemas import RATIO_KEYS

    arch = architectures.get(data.get("architecture"))
    if arch is None:
        return []
    wanted = architecture_ratios(arch, architectures)
    if wanted is None:
        return [
            Problem(
                where,
                line_of(key_lines(text), "architecture"),
                "architecture",
                "its modes must name architectures with units",
                data["architecture"],
            )
        ]
    lines, problems = key_lines(text), []
    for key in RATIO_KEYS:
        if key in wanted and key not in data:
            problems.append(
                Problem(
                    where,
                    line_of(lines, key) or None,
                    key,
                    f"missing required key for a {data['architecture']} design",
                    None,
                )
            )
        elif key not in wanted and key in data:
            problems.append(
                Problem(
                    where,
                    line_of(lines, key),
                    key,
                    f"not a ratio of the {data['architecture']} architecture "
                    f"(it uses {', '.join(wanted) or 'none'})",
                    data[key],
                )
            )
    return problems


def _design_spec(path: Path) -> TomlSpec:
    """The key spec of a design file: :data:`~pstopt.catalog.schemas.TC_DESIGN` for a design
    whose architecture (``architectures/NAME.toml`` of its catalogue) is of the
    :data:`~pstopt.catalog.schemas.CONVERTER_FAMILY` (where that file cannot be read: for a
    design that names a ``torque_converter``), else the HST/PST one (a file that cannot be read
    gets the latter, which then reports why)."""

    def toml(file: Path) -> dict:
        try:
            return tomllib.loads(file.read_text(encoding="utf-8-sig"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            return {}

    data = toml(path)
    arch = toml(path.parent.parent / "architectures" / f"{data.get('architecture')}.toml")
    converter = (
        arch.get("family") == schemas.CONVERTER_FAMILY
        if "family" in arch
        else "torque_converter" in data
    )
    return schemas.TC_DESIGN if converter else schemas.DESIGN


def _converter_table(path: Path, name: str) -> tuple[pd.DataFrame | None, list[Problem]]:
    """A torque converter's characteristics (:class:`~pstopt.catalog.schemas.TorqueConverterTable`)
    with a drive part that can be inverted: speed ratio 0 first; input torque > 0 and not
    increasing up to the no-load point, the first row where it reaches 0 (or less); torque ratio
    not increasing over the drive part (so the turbine torque falls with nu and the capacity
    relation has one solution)."""
    lines = key_lines(path.read_text(encoding="utf-8-sig"))
    file = path.parent / name
    if not file.is_file():
        return None, [
            Problem(
                str(path),
                line_of(lines, "characteristics"),
                "characteristics",
                "file not found beside this file",
                name,
            )
        ]
    table, problems = read_table(file, schemas.TorqueConverterTable)
    if table is None or problems:
        return None, problems
    where, line = str(file), table.index
    nu, mu, mp = (
        table[c].to_numpy(float) for c in ("speed_ratio", "torque_ratio", "input_torque_nm")
    )
    if nu[0] != 0:
        return None, [
            Problem(where, int(line[0]), "speed_ratio", "must start at 0 (stall)", float(nu[0]))
        ]
    end = np.flatnonzero(mp <= 0)
    if len(end) == 0:
        return None, [
            Problem(
                where,
                int(line[-1]),
                "input_torque_nm",
                "never reaches 0: the table needs its no-load point (input torque 0)",
                float(mp[-1]),
            )
        ]
    k = int(end[0])
    if k == 0:
        return None, [
            Problem(where, int(line[0]), "input_torque_nm", "must be > 0 at stall", float(mp[0]))
        ]
    for column, values in (("input_torque_nm", mp), ("torque_ratio", mu)):
        rising = np.flatnonzero(np.diff(values[: k + 1]) > 0)
        if len(rising):
            r = int(rising[0]) + 1
            return None, [
                Problem(
                    where,
                    int(line[r]),
                    column,
                    "must not increase with the speed ratio up to the no-load point",
                    float(values[r]),
                )
            ]
    return table, problems


def item_paths(root: Path, kind: str) -> dict[str, Path]:
    """The item files of a kind in a catalogue folder, by name (the file name without its
    ending). A cycle's segments file is not a ``cycles`` item."""
    suffix = SUFFIX[kind]
    others = [
        SUFFIX[k]
        for k in KINDS
        if FOLDER[k] == FOLDER[kind] and SUFFIX[k] != suffix and SUFFIX[k].endswith(suffix)
    ]
    return {
        p.name[: -len(suffix)]: p
        for p in sorted((root / FOLDER[kind]).glob(f"*{suffix}"))
        if p.is_file() and not p.name.endswith(tuple(others))
    }


@dataclass
class CatalogContents:
    """Everything read from a catalogue folder (and its overlay); items with problems are left
    out of ``items``. ``origins`` gives each item's file by kind and name (a unit's as
    ``(file, line)``); ``notices`` says what the overlay replaced."""

    root: Path
    units: pd.DataFrame | None
    planetary: dict
    control: dict = field(default_factory=dict)
    items: dict[str, dict[str, ItemData]] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)
    overlay: Path | None = None
    origins: dict[str, dict[str, Origin]] = field(default_factory=dict)
    notices: list[str] = field(default_factory=list)

    def count(self, kind: str) -> int:
        if kind == "units":
            return 0 if self.units is None else len(self.units)
        return len(self.items.get(kind, {}))


#: What an overlay folder may hold besides the kinds' folders (other files, e.g. a README,
#: are left alone; a folder or a CSV/TOML file of another name is reported).
OVERLAY_FILES = ("units.csv", "planetary.toml", "control.toml")


def overlay_entry_problems(overlay: Path) -> list[Problem]:
    """Folders, CSV and TOML files in an overlay that are no catalogue kind's (a typo such as
    ``vehicle/`` would otherwise leave the user's items unread without a word)."""
    known = sorted(set(FOLDER.values())) + list(OVERLAY_FILES)
    problems = []
    for entry in sorted(overlay.iterdir()):
        is_data = entry.is_dir() or entry.suffix in (".csv", ".toml")
        if entry.name.startswith(".") or not is_data or entry.name in known:
            continue
        close = difflib.get_close_matches(entry.name, known, n=1)
        hint = f"; did you mean {close[0]}?" if close else f"; known: {', '.join(known)}"
        problems.append(
            Problem(str(entry), None, None, "not a catalogue folder or file of an overlay" + hint)
        )
    return problems


def _partial(spec: TomlSpec) -> TomlSpec:
    """``spec`` with every top-level key optional: an overlay's settings file gives only the
    keys it changes (the rules are checked on the merged settings)."""
    from dataclasses import replace

    return TomlSpec(keys={k: replace(key, required=False) for k, key in spec.keys.items()})


def _settings(
    root: Path, overlay: Path | None, name: str, spec: TomlSpec, required: bool
) -> tuple[dict, list[Problem], list[str]]:
    """A settings file (planetary.toml, control.toml): the shipped one's keys, those of the
    overlay's file of that name replacing them one by one; problems and notices."""
    settings, problems, notices = {}, [], []
    if required or (root / name).is_file():
        settings, problems = read_toml(root / name, spec)
        settings = settings or {}
    mine_path = None if overlay is None else overlay / name
    if mine_path is None or not mine_path.is_file():
        return settings, problems, notices
    mine, more = read_toml(mine_path, _partial(spec))
    problems += more
    changed = sorted(k for k in (mine or {}) if k not in ("source", "description"))
    if changed:
        notices.append(f"{mine_path}: replaces the shipped {name} settings {', '.join(changed)}")
    settings = {**settings, **(mine or {})}
    for rule in spec.rules:
        for key, message, found in rule(settings):
            where = mine_path if key in (mine or {}) else root / name
            lines = key_lines(where.read_text(encoding="utf-8-sig"))
            problems.append(Problem(str(where), line_of(lines, key), key, message, found))
    return settings, problems, notices


def _overlay_units(
    overlay: Path, shipped: pd.DataFrame | None, shipped_file: Path, references: References
) -> tuple[pd.DataFrame | None, list[Problem]]:
    """The overlay's own units.csv rows; a unit id that is shipped too is a clash (an error:
    designs and studies pick units by id, so one id must mean one unit everywhere)."""
    mine, problems = read_table(overlay / "units.csv", UnitsTable, references)
    if mine is None or shipped is None:
        return mine, problems
    shipped_line = {unit: int(line) for line, unit in shipped["id"].items()}
    for line, unit in mine["id"].items():
        if unit in shipped_line:
            problems.append(
                Problem(
                    str(overlay / "units.csv"),
                    int(line),
                    "id",
                    f"clashes with the shipped unit of this id ({shipped_file}:"
                    f"{shipped_line[unit]}): give yours an id of its own",
                    unit,
                )
            )
    return mine, problems


def catalog_paths(root: Path, overlay: Path | None) -> tuple[dict[str, dict[str, Path]], list[str]]:
    """The item files of every kind by name: the folder's, the overlay's added to them or
    replacing them by name; a notice for each replaced one."""
    paths = {kind: item_paths(root, kind) for kind in ITEM_KINDS}
    notices = []
    for kind in ITEM_KINDS if overlay is not None else ():
        mine = item_paths(overlay, kind)
        notices += [
            f"{mine[name]}: replaces the shipped {SINGULAR[kind]} {name}"
            for name in sorted(set(mine) & set(paths[kind]))
        ]
        paths[kind].update(mine)
    return paths, notices


def read_catalog(root: str | Path, overlay: str | Path | None = None) -> CatalogContents:
    """Read and validate a whole catalogue folder, collecting every problem; with ``overlay``
    (a workspace's catalogue folder) its items added to the folder's or replacing them by name
    (a unit id both have is a clash, reported), its settings files replacing key by key."""
    root, overlay = Path(root), None if overlay is None else Path(overlay)
    for folder in (root, overlay):
        if folder is not None and not folder.is_dir():
            return CatalogContents(
                root,
                None,
                {},
                overlay=overlay,
                problems=[Problem(str(folder), None, None, "catalogue folder not found")],
            )
    paths, notices = catalog_paths(root, overlay)
    references: References = {kind: set(found) for kind, found in paths.items()}
    units, problems = read_table(root / "units.csv", UnitsTable, references)
    origins = {
        "units": {}
        if units is None
        else {unit: (root / "units.csv", int(line)) for line, unit in units["id"].items()}
    }
    if overlay is not None:
        problems += overlay_entry_problems(overlay)
    if overlay is not None and (overlay / "units.csv").is_file():
        mine, more = _overlay_units(overlay, units, root / "units.csv", references)
        problems += more
        if mine is not None:
            origins["units"].update(
                {unit: (overlay / "units.csv", int(line)) for line, unit in mine["id"].items()}
            )
            units = mine if units is None else pd.concat([units, mine])
    references["units"] = None if units is None else set(units["id"].dropna())
    contents = CatalogContents(root, units, {}, problems=problems, overlay=overlay, notices=notices)
    contents.origins = {**origins, **{kind: dict(found) for kind, found in paths.items()}}
    for kind in ITEM_KINDS:
        contents.items[kind] = {}
        for name, path in paths[kind].items():
            data, problems = read_item(kind, path, references, expect_name=name)
            if kind == "designs" and data is not None:
                more = design_ratio_problems(
                    str(path), path.read_text(), data, contents.items["architectures"]
                )
                problems, data = problems + more, (None if more else data)
            contents.problems += problems
            if data is not None:
                contents.items[kind][name] = data
    for name, spec, required in (
        ("planetary.toml", schemas.PLANETARY, True),
        ("control.toml", schemas.CONTROL, False),
    ):
        # control.toml is optional: the embedded one's otherwise
        settings, problems, notices = _settings(root, overlay, name, spec, required)
        contents.problems += problems
        contents.notices += notices
        setattr(contents, "planetary" if name == "planetary.toml" else "control", settings)
    return contents


def sample_segments(path: str | Path) -> pd.DataFrame:
    """Read, validate and sample a ``*.segments.toml`` file into a cycle table.

    Raises :class:`InputError` listing every problem (file, line, key).
    """
    data, problems = read_item("segments", Path(path))
    if problems:
        raise InputError(problems)
    return cycle_table(data)
