"""Reading and validating catalogue files, collecting every problem as a :class:`Problem`.

Nothing here raises for bad input and nothing modifies a file: each reader returns the data it
could read (or None) and the list of problems, located by file, line (as an editor shows it;
the CSV header is line 1) and column or key. The rules are in :mod:`pstopt.catalog.schemas`.

CSV files may contain blank lines and whole-line ``#`` comments; cells are stripped of spaces.
"""

from __future__ import annotations

import csv
import difflib
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pandera.pandas as pa

from pstopt.catalog import schemas
from pstopt.catalog.schemas import CycleTable, EngineCurveTable, Key, TomlSpec, UnitsTable
from pstopt.errors import Problem

# Kinds of catalogue items kept one per file in a folder of that name, in checking order.
ITEM_KINDS = ("loss_models", "engines", "vehicles", "designs", "cycles")
SUFFIX = {"loss_models": ".toml", "engines": ".toml", "vehicles": ".toml", "designs": ".toml",
          "cycles": ".csv"}
SINGULAR = {"units": "unit", "loss_models": "loss model", "engines": "engine",
            "vehicles": "vehicle", "designs": "design", "cycles": "cycle"}

References = dict  # kind -> set of known names (None: not known, not checked)


def _known(kind: str, names) -> str:
    names = sorted(names)
    shown = ", ".join(names[:10]) + (", ..." if len(names) > 10 else "")
    return f"unknown {SINGULAR.get(kind, kind)}; known: {shown or 'none'}"


def _read_text(path: Path) -> tuple[str | None, list[Problem]]:
    where = str(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None, [Problem(where, None, None, "file not found")]
    except OSError as exc:
        return None, [Problem(where, None, None, f"cannot read file: {exc.strerror}")]
    if not data.strip():
        return None, [Problem(where, None, None, "file is empty")]
    try:
        return data.decode("utf-8-sig"), []
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        return None, [Problem(where, line, None, "not UTF-8 text")]


# --- CSV -------------------------------------------------------------------------------------

def _parse_csv(path: Path, text: str):
    """Header, its line, data rows as (line, cells) and problems of the CSV structure."""
    where, problems, rows = str(path), [], []
    # Comment lines become blank lines so that the reader's line count stays the editor's.
    lines = ["\n" if line.lstrip().startswith("#") else line
             for line in text.splitlines(keepends=True)]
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
                problems.append(Problem(where, line, None, f"expected {len(header)} fields as in "
                                                           f"the header, found {len(cells)}"))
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


def _failures_to_problems(where: str, failures: pd.DataFrame, raw: pd.DataFrame, header_line: int,
                          seen: set) -> list[Problem]:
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
                problems.append(Problem(where, None, column, f"check failed: {check}",
                                        case.failure_case))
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


def read_table(path: Path, model: type[pa.DataFrameModel],
               references: References | None = None) -> tuple[pd.DataFrame | None, list[Problem]]:
    """Read and validate one CSV table against ``model``.

    The frame is indexed by line number, numeric columns are float; it is None when the file
    could not be read into a table at all. Problems are sorted by line.
    """
    where = str(path)
    text, problems = _read_text(path)
    if text is None:
        return None, problems
    header, header_line, rows, problems = _parse_csv(path, text)
    if header is None:
        return None, problems + [Problem(where, None, None, "file is empty")]
    duplicated = sorted({name for name in header if header.count(name) > 1})
    for name in duplicated:
        problems.append(Problem(where, header_line, name, "column appears more than once"))
    if duplicated:
        return None, problems
    if not rows:  # (rows with the wrong number of fields are reported already)
        return None, problems or [Problem(where, header_line, None, "no data rows")]

    raw = pd.DataFrame([cells for _, cells in rows], columns=header, dtype="str",
                       index=pd.Index([line for line, _ in rows], name="line"))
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
                problems.append(Problem(where, int(line), name, _known(kind, known), value))
    problems.sort(key=lambda p: p.line or 0)
    return table, problems


# --- TOML ------------------------------------------------------------------------------------

_TABLE_HEADER = re.compile(r"^\s*\[+\s*([^\]]+?)\s*\]+")
_KEY_LINE = re.compile(r"^\s*([A-Za-z0-9_\-.\"' ]+?)\s*=")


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


def _parse_toml(path: Path) -> tuple[dict | None, dict[str, int], list[Problem]]:
    text, problems = _read_text(path)
    if text is None:
        return None, {}, problems
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        line = getattr(exc, "lineno", None)
        if match := re.search(r"\s*\(at line (\d+), column (\d+)\)$", message):
            line = int(match.group(1))
            message = f"{message[:match.start()]} at character {match.group(2)}"
        elif match := re.search(r"\s*\(at end of document\)$", message):
            line = text.count("\n") + 1
            message = f"{message[:match.start()]} at the end of the file"
        return None, {}, [Problem(str(path), line, None, f"not valid TOML: {message}")]
    return data, key_lines(text), []


def _typed(value, key: Key):
    """``value`` converted to the key's type, or None with what is wrong."""
    number, integer = schemas.is_finite_number, schemas.is_integer
    if key.type == "number":
        return (float(value), None) if number(value) else (None, "must be a number")
    if key.type == "integer":
        return (value, None) if integer(value) else (None, "must be a whole number")
    if key.type == "string":
        return (value, None) if isinstance(value, str) else (None, "must be a string (in quotes)")
    if key.type == "numbers":
        ok = isinstance(value, list) and all(number(v) for v in value)
        return (tuple(float(v) for v in value), None) if ok else (None, "must be a list of numbers")
    if key.type == "integers":
        ok = isinstance(value, list) and all(integer(v) for v in value)
        return (list(value), None) if ok else (None, "must be a list of whole numbers")
    if key.type in ("table", "any table"):
        return (value, None) if isinstance(value, dict) else (None, "must be a table")
    raise ValueError(f"unknown key type {key.type!r}")


def _check_keys(where: str, data: dict, keys: dict[str, Key] | None, lines: dict[str, int],
                references: References, prefix: str = "") -> tuple[dict, list[Problem]]:
    """Check a (possibly nested) table: the keys that passed, converted, and the problems."""
    clean, problems = {}, []
    table_line = lines.get(prefix.rstrip(".")) if prefix else None
    for name, value in data.items():
        path = prefix + name
        line = lines.get(path, table_line)
        if keys is None:  # parameters not defined yet: any numbers
            if schemas.is_finite_number(value) or (
                    isinstance(value, list) and all(schemas.is_finite_number(v) for v in value)):
                clean[name] = value
            else:
                problems.append(Problem(where, line, path, "must be a number or a list of numbers",
                                        value))
            continue
        if name not in keys:
            close = difflib.get_close_matches(name, keys, n=1)
            hint = f"; did you mean {close[0]}?" if close else f"; known keys: {', '.join(keys)}"
            problems.append(Problem(where, line, path, "unknown key" + hint))
            continue
        key = keys[name]
        typed, wrong = _typed(value, key)
        if wrong is None and key.type == "table":
            typed, nested = _check_keys(where, value, key.keys, lines, references, f"{path}.")
            problems += nested
        for check in key.checks if wrong is None else ():
            if (wrong := check(typed)) is not None:
                break
        if wrong is None and key.ref and references.get(key.ref) is not None \
                and typed not in references[key.ref]:
            wrong = _known(key.ref, references[key.ref])
        if wrong is None:
            clean[name] = typed
        else:
            problems.append(Problem(where, line, path, wrong, value))
    for name, key in (keys or {}).items():
        if key.required and name not in data:
            problems.append(Problem(where, table_line, prefix + name, "missing required key"))
    return clean, problems


def read_toml(path: Path, spec: TomlSpec, references: References | None = None,
              expect_name: str | None = None) -> tuple[dict | None, list[Problem]]:
    """Read and validate one TOML file; the dict holds the keys that passed, numbers as float."""
    where = str(path)
    data, lines, problems = _parse_toml(path)
    if data is None:
        return None, problems
    references = references or {}
    if spec is schemas.LOSS_MODEL:  # the parameter keys depend on the form
        common = {k: v for k, v in data.items() if k in spec.keys}
        clean, problems = _check_keys(where, common, spec.keys, lines, references)
        if "form" in clean:
            params = {k: v for k, v in data.items() if k not in spec.keys}
            more_clean, more = _check_keys(where, params, schemas.LOSS_MODEL_PARAMS[clean["form"]],
                                           lines, references)
            clean.update(more_clean)
            problems += more
    else:
        clean, problems = _check_keys(where, data, spec.keys, lines, references)
    for rule in spec.rules:
        for key, message, found in rule(clean):
            problems.append(Problem(where, lines.get(key), key, message, found))
    if expect_name is not None and clean.get("name", expect_name) != expect_name:
        problems.append(Problem(where, lines.get("name"), "name",
                                f"must match the file name ({expect_name})", clean["name"]))
    problems.sort(key=lambda p: p.line or 0)
    return clean, problems


# --- items and whole catalogues --------------------------------------------------------------

def read_item(kind: str, path: Path, references: References | None = None,
              expect_name: str | None = None) -> tuple[dict | pd.DataFrame | None, list[Problem]]:
    """Read and validate one catalogue item of ``kind`` (``designs``, ``cycles``, ...).

    A cycle is a DataFrame; an engine's ``full_load_curve`` is replaced by its validated table.
    The data is None when there are problems.
    """
    if kind == "cycles":
        data, problems = read_table(path, CycleTable, references)
    else:
        data, problems = read_toml(path, schemas.TOML_SPECS[kind], references, expect_name)
        if kind == "engines" and data is not None and "full_load_curve" in data:
            curve, more = _engine_curve(path, data)
            problems += more
            data["full_load_curve"] = curve
        if kind == "loss_models" and data is not None and data.get("form") == "polynomial":
            table, more = _loss_polynomial(path, data)
            problems += more
            data["coefficients_table"] = table
    return (None if problems else data), problems


def _loss_polynomial(path: Path, model: dict) -> tuple[pd.DataFrame | None, list[Problem]]:
    """The coefficient table of an Eq. (19) loss model, with exponents within its degree."""
    lines = key_lines(path.read_text(encoding="utf-8-sig"))
    where, name = str(path), model.get("coefficients")
    if name is None:
        return None, []
    if not (path.parent / name).is_file():
        return None, [Problem(where, lines.get("coefficients"), "coefficients",
                              "file not found beside this file", name)]
    table, problems = read_table(path.parent / name, schemas.PolynomialLossTable)
    if table is None or problems or "degree" not in model:
        return None, problems
    too_high = table[["i", "j", "k"]].sum(axis=1) > model["degree"]
    for row in np.flatnonzero(too_high.to_numpy()):
        problems.append(Problem(str(path.parent / name), int(row) + 2, "i",
                                f"i + j + k above the model's degree {model['degree']}",
                                tuple(int(v) for v in table[["i", "j", "k"]].iloc[row])))
    return table, problems


def _engine_curve(path: Path, engine: dict) -> tuple[pd.DataFrame | None, list[Problem]]:
    """The engine's full-load curve, which must span its speeds from low idle to high idle."""
    lines = key_lines(path.read_text(encoding="utf-8-sig"))
    where, name = str(path), engine["full_load_curve"]
    if not (path.parent / name).is_file():
        return None, [Problem(where, lines.get("full_load_curve"), "full_load_curve",
                              "file not found beside this file", name)]
    curve, problems = read_table(path.parent / name, EngineCurveTable)
    if curve is None or problems:
        return None, problems
    low, high = curve["speed_rpm"].min(), curve["speed_rpm"].max()
    if "low_idle_rpm" in engine and engine["low_idle_rpm"] < low:
        problems.append(Problem(where, lines.get("low_idle_rpm"), "low_idle_rpm",
                                f"below the full-load curve, which starts at {low:g} rpm",
                                engine["low_idle_rpm"]))
    if "high_idle_rpm" in engine and engine["high_idle_rpm"] > high:
        problems.append(Problem(where, lines.get("high_idle_rpm"), "high_idle_rpm",
                                f"above the full-load curve, which ends at {high:g} rpm",
                                engine["high_idle_rpm"]))
    return curve, problems


def item_paths(root: Path, kind: str) -> dict[str, Path]:
    """The item files of a kind in a catalogue folder, by name."""
    return {p.stem: p for p in sorted((root / kind).glob(f"*{SUFFIX[kind]}")) if p.is_file()}


@dataclass
class CatalogContents:
    """Everything read from a catalogue folder; items with problems are left out of ``items``."""

    root: Path
    units: pd.DataFrame | None
    planetary: dict
    items: dict[str, dict[str, object]] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)

    def count(self, kind: str) -> int:
        if kind == "units":
            return 0 if self.units is None else len(self.units)
        return len(self.items.get(kind, {}))


def read_catalog(root: str | Path) -> CatalogContents:
    """Read and validate a whole catalogue folder, collecting every problem."""
    root = Path(root)
    if not root.is_dir():
        return CatalogContents(root, None, {}, problems=[Problem(str(root), None, None,
                                                                 "catalogue folder not found")])
    paths = {kind: item_paths(root, kind) for kind in ITEM_KINDS}
    references: References = {kind: set(found) for kind, found in paths.items()}
    units, problems = read_table(root / "units.csv", UnitsTable, references)
    references["units"] = None if units is None else set(units["id"].dropna())
    contents = CatalogContents(root, units, {}, problems=problems)
    for kind in ITEM_KINDS:
        contents.items[kind] = {}
        for name, path in paths[kind].items():
            data, problems = read_item(kind, path, references, expect_name=name)
            contents.problems += problems
            if data is not None:
                contents.items[kind][name] = data
    planetary = root / "planetary.toml"
    if planetary.exists():
        rules, problems = read_toml(planetary, schemas.PLANETARY)
        contents.problems += problems
        contents.planetary = rules or {}
    return contents
