"""A machine's measured log as a drive cycle (``pstopt catalog import-cycle LOG.csv``).

A log is not a clean cycle table: its own sample rate, column names and units, repeated or
unsorted time stamps, gaps and sensor noise, and rarely the loads. A *mapping* TOML file
(:data:`MAPPING`, defaults in ``catalog/data/import/log-defaults.toml``, all *assumed*) names
the log's columns and units and a load profile for what the log lacks. :func:`import_cycle`

1. reads the columns the mapping names (a missing column or a non-numeric cell is an
   :class:`~pstopt.errors.InputError` naming file, line and column);
2. sorts by time and drops repeated time stamps (the first kept), counting both; a time step
   longer than ``clean.gap_s`` is a gap, refused (naming its row) or bridged linearly;
3. interpolates every signal linearly onto a uniform grid at the log's median step, low-passes
   it with a Butterworth filter run forward and backward (``scipy.signal.filtfilt``, no phase
   lag, cutoff ``clean.filter_hz``), and interpolates that linearly onto the cycle's step;
   discrete signals (direction, gear) hold their last logged value instead;
4. derives the work power from pump pressure and flow, P = p Q / 600 [kW] with p [bar] and
   Q [L/min], and takes rolling resistance, slope, pull and cargo from the load profile
   (``[time_s, value]`` points as in a segments file).

The cycle format derives accelerations from the speed (:func:`pstopt.simulate.cycles.road_load`)
and gears from the vehicle's shift rule when it has no ``gear`` column, so neither is written
unless the log has a gear signal. :func:`write_cycle` writes the table with a header comment
that says where every column came from and every clean-up step that was taken.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pstopt.catalog import schemas
from pstopt.catalog.schemas import CycleTable, Key, TomlSpec, one_of, positive
from pstopt.catalog.segments import sample_points
from pstopt.catalog.validate import (
    _parse_csv,
    check_toml,
    key_lines,
    line_of,
    read_text,
    validate_frame,
)
from pstopt.errors import InputError, Problem
from pstopt.units import KMH_TO_MPS, RPM_TO_RADPS

#: The defaults of a mapping (every one *assumed*; a mapping states its own).
DEFAULTS_FILE = Path(__file__).parent / "data" / "import" / "log-defaults.toml"
#: Seconds per unit of the log's time column. [s]
TIME_UNITS_S = {"s": 1.0, "ms": 1e-3}
#: km/h per unit of the log's speed column (``rpm``: wheel rpm, times the rolling radius). [km/h]
SPEED_UNITS = ("km/h", "m/s", "rpm")
#: p [bar] x Q [L/min] / this = hydraulic power [kW] (1e5 Pa x 1e-3/60 m^3/s = 1/600 kW).
BAR_LPM_PER_KW = 600.0
#: A log ending within this fraction of a step of the next cycle sample still has it. [-]
GRID_ROUNDING = 1e-9
LOAD_COLUMNS = ("rolling_resistance", "slope", "pull_n", "cargo_kg")


def _column(what: str) -> Key:
    return Key("string", f"the log's column of {what}", checks=(schemas.non_empty,))


def _points(what: str, required: bool = False) -> Key:
    return Key(
        "points",
        f"{what}: [time [s], value] points, linear between, a repeated time is a step",
        required=required,
        checks=(schemas.non_empty, schemas.starts_at_zero, schemas.times_in_order),
    )


def _work_columns(data: dict):
    """Rule: work power from both pump pressure and flow, or from a power column, not both."""
    work = data.get("work")
    if work is None:
        return
    pq = [k for k in ("pressure_column", "flow_column") if k in work]
    if "power_column" in work and pq:
        yield "work.power_column", "give either power_column or pressure and flow", None
    elif "power_column" not in work and len(pq) != 2:
        yield "work", "needs pressure_column and flow_column (or power_column)", None


def _filter_below_nyquist(data: dict):
    """Rule: the cutoff is below the cycle step's Nyquist frequency (no aliasing)."""
    clean = data.get("clean", {})
    hz, step = clean.get("filter_hz"), clean.get("step_s")
    if hz is not None and step is not None and hz >= 0.5 / step:
        yield (
            "clean.filter_hz",
            f"must be below the cycle step's Nyquist frequency {0.5 / step:g} Hz",
            hz,
        )


MAPPING = TomlSpec(
    keys={
        "source": Key(
            "string", "where the log comes from (written into the cycle's header)", required=False
        ),
        "time": Key(
            "table",
            "the time stamps",
            keys={
                "column": _column("time stamps"),
                "unit": Key("string", "s or ms", checks=(one_of(*TIME_UNITS_S),)),
            },
        ),
        "speed": Key(
            "table",
            "the vehicle speed",
            keys={
                "column": _column("speed"),
                "unit": Key(
                    "string",
                    "km/h, m/s, or rpm (of the wheels; needs the vehicle's rolling radius)",
                    checks=(one_of(*SPEED_UNITS),),
                ),
            },
        ),
        "direction": Key(
            "table",
            "a direction signal that signs an unsigned speed",
            required=False,
            keys={
                "column": _column("direction"),
                "reverse": Key(
                    "numbers", "the signal's values meaning reverse", checks=(schemas.non_empty,)
                ),
            },
        ),
        "gear": Key(
            "table",
            "a gear signal (without it the vehicle's shift rule gives the gear)",
            required=False,
            keys={"column": _column("the gearbox stage, 1 = low")},
        ),
        "work": Key(
            "table",
            "the work hydraulics' power",
            required=False,
            keys={
                "pressure_column": Key("string", "pump pressure [bar]", required=False),
                "flow_column": Key("string", "pump flow [L/min]", required=False),
                "power_column": Key("string", "hydraulic power [kW]", required=False),
            },
        ),
        "clean": Key(
            "table",
            "clean-up",
            required=False,
            keys={
                "step_s": Key("number", "the cycle's step [s]", required=False, checks=(positive,)),
                "gap_s": Key(
                    "number", "a longer time step is a gap [s]", required=False, checks=(positive,)
                ),
                "gaps": Key(
                    "string",
                    "refuse or bridge",
                    required=False,
                    checks=(one_of("refuse", "bridge"),),
                ),
                "filter_hz": Key(
                    "number", "low-pass cutoff [Hz]", required=False, checks=(positive,)
                ),
                "filter_order": Key(
                    "integer",
                    "Butterworth order [-]",
                    required=False,
                    checks=(schemas.at_least(1),),
                ),
                "standstill_kmh": Key(
                    "number",
                    "|speed| below is standstill [km/h]",
                    required=False,
                    checks=(schemas.non_negative,),
                ),
            },
        ),
        "load": Key(
            "table",
            "the load profile (what the log lacks)",
            keys={
                "rolling_resistance": _points("rolling resistance coefficient [-]", required=True),
                "slope": _points("slope, rise/run [-]"),
                "pull_n": _points("drawbar pull [N]"),
                "cargo_kg": _points("payload [kg]"),
            },
        ),
    },
    rules=(_work_columns, _filter_below_nyquist),
)


@dataclass
class ImportedCycle:
    """A cycle table made from a log, with where each column came from and what was done."""

    table: pd.DataFrame
    sources: dict[str, str]
    notes: list[str] = field(default_factory=list)

    def header(self) -> list[str]:
        """The comment lines of the written file (without ``#``)."""
        return [*self.notes, *(f"{column}: {source}" for column, source in self.sources.items())]


def read_mapping(path: str | Path, step_s: float | None = None) -> tuple[dict, dict[str, int]]:
    """A validated mapping with the defaults filled in (each default marked *assumed* in
    ``mapping["defaulted"]``), and the line of each key; raises :class:`InputError`."""
    where = str(path)
    text, problems = read_text(Path(path))
    if text is None:
        raise InputError(problems)
    data, more = check_toml(text, where, MAPPING)
    if problems + more:
        raise InputError(problems + more)
    defaults = tomllib.loads(DEFAULTS_FILE.read_text())
    data["defaulted"] = []
    for table in ("clean", "load"):
        data.setdefault(table, {})
        for key, value in defaults[table].items():
            if key not in data[table]:
                data[table][key] = value
                data["defaulted"].append(f"{table}.{key}")
    if step_s is not None:
        if not step_s > 0:
            raise InputError(Problem("--step", None, None, "must be > 0 [s]", step_s))
        data["clean"]["step_s"] = step_s
        if "clean.step_s" in data["defaulted"]:
            data["defaulted"].remove("clean.step_s")
    nyquist = list(_filter_below_nyquist(data))
    if nyquist:
        key, message, found = nyquist[0]
        raise InputError(Problem(where, line_of(key_lines(text), key), key, message, found))
    return data, key_lines(text)


def _first_per_column(problems: list[Problem], shown: int = 5) -> list[Problem]:
    """At most ``shown`` problems per column, then one saying how many more there are."""
    out, counts = [], {}
    for problem in problems:
        counts[problem.column] = counts.get(problem.column, 0) + 1
        if counts[problem.column] <= shown:
            out.append(problem)
    for column, count in counts.items():
        if count > shown:
            out.append(
                Problem(
                    problems[0].file,
                    None,
                    column,
                    f"and {count - shown} more cells that are not numbers",
                )
            )
    return out


def read_log(path: str | Path, columns: dict[str, str]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The named columns of a log CSV as floats (by mapping key) and each row's line.

    Raises :class:`InputError` for a missing column (at the header line) and for every cell
    that is not a finite number (at its line and column)."""
    where = str(path)
    text, problems = read_text(Path(path))
    if text is None:
        raise InputError(problems)
    header, header_line, rows, more = _parse_csv(Path(path), text)
    problems += more
    if header is None or not rows:
        raise InputError(problems + [Problem(where, header_line or 1, None, "no data rows")])
    for key, name in columns.items():
        if name not in header:
            problems.append(
                Problem(where, header_line, name, f"missing column (mapping key {key})")
            )
    if problems:
        raise InputError(problems)
    lines = np.array([line for line, _ in rows])
    raw = pd.DataFrame([cells for _, cells in rows], columns=header, dtype="str")
    out = {}
    for key, name in columns.items():
        values = pd.to_numeric(raw[name], errors="coerce").to_numpy(float)
        for row in np.flatnonzero(~np.isfinite(values)):
            found = raw[name].iloc[row]
            problems.append(
                Problem(
                    where,
                    int(lines[row]),
                    name,
                    "must be a number" if found is not None else "missing value",
                    found,
                )
            )
        out[key] = values
    if problems:
        raise InputError(_first_per_column(problems))
    return out, lines


def clean_times(
    where: str, time_s: np.ndarray, lines: np.ndarray, clean: dict, time_column: str
) -> tuple[np.ndarray, list[str]]:
    """Rows to keep, in time order, and what was done: sorted by time (stable: rows with the
    same stamp keep the file's order), repeated stamps dropped (the first kept), gaps longer
    than ``clean["gap_s"]`` [s] refused (InputError at the row after the gap) or bridged."""
    order = np.argsort(time_s, kind="stable")
    out_of_order = int(np.sum(np.diff(time_s) < 0))
    sorted_t = time_s[order]
    first = np.r_[True, np.diff(sorted_t) > 0]
    keep = order[first]
    notes = [
        f"sorted by time: {out_of_order} time stamps were earlier than the row before",
        f"repeated time stamps: {int(np.sum(~first))} rows dropped (the first kept)",
    ]
    step = np.diff(time_s[keep])
    gaps = np.flatnonzero(step > clean["gap_s"])
    if len(gaps) and clean["gaps"] == "refuse":
        g = gaps[0]
        raise InputError(
            Problem(
                where,
                int(lines[keep[g + 1]]),
                time_column,
                f"gap of {step[g]:.3g} s after t = {time_s[keep[g]]:g} s "
                f"(longer than clean.gap_s = {clean['gap_s']:g} s; set "
                f'clean.gaps = "bridge" to interpolate across)',
            )
        )
    shown = ", ".join(f"{step[g]:.3g} s before line {int(lines[keep[g + 1]])}" for g in gaps)
    notes.append(
        f"gaps longer than {clean['gap_s']:g} s: {len(gaps)}"
        + (f", bridged linearly ({shown})" if len(gaps) else "")
    )
    return keep, notes


def low_pass(
    time_s: np.ndarray,
    signals: dict[str, np.ndarray],
    grid_s: np.ndarray,
    clean: dict,
    mapping_file: str = "mapping",
) -> tuple[dict[str, np.ndarray], str]:
    """Signals filtered and resampled onto ``grid_s`` [s]: linear onto a uniform grid at the
    log's median step, a Butterworth low-pass (``clean["filter_order"]``, cutoff
    ``clean["filter_hz"]`` [Hz]) forward and backward, then linear onto ``grid_s``."""
    from scipy.signal import butter, filtfilt

    log_step = float(np.median(np.diff(time_s)))
    fine = np.arange(0.0, time_s[-1] + 0.5 * log_step, log_step)
    hz, order = clean["filter_hz"], int(clean["filter_order"])
    if hz >= 0.5 / log_step:
        raise InputError(
            Problem(
                mapping_file,
                None,
                "clean.filter_hz",
                f"must be below the log's Nyquist frequency {0.5 / log_step:g} Hz",
                hz,
            )
        )
    b, a = butter(order, hz, fs=1.0 / log_step)
    if len(fine) <= 3 * max(len(a), len(b)):  # filtfilt's padding needs more samples
        raise InputError(
            Problem(
                mapping_file,
                None,
                "clean.filter_order",
                f"the log is too short ({len(fine)} samples) for a filter of this order",
                order,
            )
        )
    out = {
        key: np.interp(grid_s, fine, filtfilt(b, a, np.interp(fine, time_s, values)))
        for key, values in signals.items()
    }
    note = (
        f"filter: linear onto the log's median step {log_step:g} s, Butterworth low-pass "
        f"of order {order} at {hz:g} Hz run forward and backward (scipy filtfilt, no lag), "
        f"then linear onto the cycle step"
    )
    return out, note


def check_gears(where: str, gears: np.ndarray, lines: np.ndarray, column: str) -> None:
    """A logged gear is a whole number >= 1; raises :class:`InputError` at the first row that
    is not (its line and column)."""
    bad = np.flatnonzero((gears < 1) | (gears != np.round(gears)))
    if len(bad):
        raise InputError(
            Problem(
                where,
                int(lines[bad[0]]),
                column,
                "a gear must be a whole number >= 1",
                float(gears[bad[0]]),
            )
        )


def _hold(time_s: np.ndarray, values: np.ndarray, grid_s: np.ndarray) -> np.ndarray:
    """The last logged value at or before each grid time (discrete signals)."""
    return values[np.clip(np.searchsorted(time_s, grid_s, side="right") - 1, 0, None)]


def _columns(mapping: dict) -> dict[str, str]:
    """Mapping key -> log column name, for every column the mapping names."""
    named = {"time.column": mapping["time"]["column"], "speed.column": mapping["speed"]["column"]}
    for table in ("direction", "gear", "work"):
        for key, name in mapping.get(table, {}).items():
            if key.endswith("column"):
                named[f"{table}.{key}"] = name
    return named


def _speed_kmh(
    mapping: dict, raw: dict, rolling_radius_m: float | None, where: str, lines: dict[str, int]
) -> tuple[np.ndarray, str]:
    """The logged speed signed by the direction signal, in km/h, and where it came from."""
    unit, name = mapping["speed"]["unit"], mapping["speed"]["column"]
    speed = raw["speed.column"]
    if unit == "m/s":
        speed = speed / KMH_TO_MPS
    elif unit == "rpm":
        if rolling_radius_m is None:
            raise InputError(
                Problem(
                    where,
                    line_of(lines, "speed.unit"),
                    "speed.unit",
                    "wheel rpm needs the vehicle's rolling radius: give --vehicle",
                    unit,
                )
            )
        speed = speed * RPM_TO_RADPS * rolling_radius_m / KMH_TO_MPS
    source = f'log column "{name}" [{unit}]'
    if unit == "rpm":
        source += f" x rolling radius {rolling_radius_m:g} m"
    if "direction" in mapping:
        reverse = np.isin(raw["direction.column"], mapping["direction"]["reverse"])
        speed = np.where(reverse, -np.abs(speed), np.abs(speed))
        source += (
            f', signed by "{mapping["direction"]["column"]}" (reverse where '
            f"{', '.join(f'{v:g}' for v in mapping['direction']['reverse'])})"
        )
    return speed, source


def _work_kw(mapping: dict, raw: dict) -> tuple[np.ndarray, str] | None:
    """The work-hydraulics power per log row [kW] and where it came from, or None."""
    work = mapping.get("work")
    if work is None:
        return None
    if "power_column" in work:
        return raw["work.power_column"], f'log column "{work["power_column"]}" [kW]'
    kw = raw["work.pressure_column"] * raw["work.flow_column"] / BAR_LPM_PER_KW
    return kw, (
        f'derived: p Q / {BAR_LPM_PER_KW:g} from "{work["pressure_column"]}" [bar] and '
        f'"{work["flow_column"]}" [L/min]'
    )


def import_cycle(
    log: str | Path,
    mapping_path: str | Path,
    rolling_radius_m: float | None = None,
    step_s: float | None = None,
) -> ImportedCycle:
    """A cycle table from a measured log and its mapping (see the module docstring).

    ``rolling_radius_m`` [m] converts wheel rpm; ``step_s`` [s] overrides ``clean.step_s``.
    Raises :class:`InputError` naming file, line and field for bad input."""
    where, map_where = str(log), str(mapping_path)
    mapping, lines = read_mapping(mapping_path, step_s)
    clean = mapping["clean"]
    raw, rows = read_log(log, _columns(mapping))
    if "gear" in mapping:
        check_gears(where, raw["gear.column"], rows, mapping["gear"]["column"])
    time_s = raw["time.column"] * TIME_UNITS_S[mapping["time"]["unit"]]
    keep, notes = clean_times(where, time_s, rows, clean, mapping["time"]["column"])
    raw = {key: values[keep] for key, values in raw.items()}
    time_s = time_s[keep] - time_s[keep][0]
    if len(time_s) < 2:
        raise InputError(
            Problem(
                where, None, mapping["time"]["column"], "needs at least two distinct time stamps"
            )
        )
    step = clean["step_s"]
    steps = int(np.floor(time_s[-1] / step + GRID_ROUNDING))
    grid = np.round(np.arange(steps + 1) * step, 10)  # as the segments files' sampling
    speed, speed_source = _speed_kmh(mapping, raw, rolling_radius_m, map_where, lines)
    signals = {"speed_kmh": speed}
    work = _work_kw(mapping, raw)
    if work is not None:
        signals["work_power_kw"] = work[0]
    smooth, filter_note = low_pass(time_s, signals, grid, clean, map_where)
    standstill = np.abs(smooth["speed_kmh"]) < clean["standstill_kmh"]
    table = {"time_s": grid, "speed_kmh": np.where(standstill, 0.0, smooth["speed_kmh"])}
    sources = {
        "time_s": f'log column "{mapping["time"]["column"]}" [{mapping["time"]["unit"]}]'
        f", from its first kept stamp, every {step:g} s",
        "speed_kmh": f"{speed_source}, filtered; |speed| < {clean['standstill_kmh']:g} "
        f"km/h written as 0",
    }
    if "gear" in mapping:
        table["gear"] = _hold(time_s, raw["gear.column"], grid)
        sources["gear"] = f'log column "{mapping["gear"]["column"]}", last value held'
    else:
        sources["gear"] = "none in the log: the vehicle's shift rule gives it"
    for column in LOAD_COLUMNS:
        table[column] = sample_points(mapping["load"][column], grid)
        sources[column] = f"load profile of {Path(mapping_path).name} [load] {column}" + (
            " (default, *assumed*)" if f"load.{column}" in mapping["defaulted"] else ""
        )
    if work is not None:
        negative = int(np.sum(smooth["work_power_kw"] < 0))
        table["work_power_kw"] = np.maximum(smooth["work_power_kw"], 0.0)
        sources["work_power_kw"] = f"{work[1]}, filtered; {negative} samples below 0 set to 0"
    defaulted = [k for k in mapping["defaulted"] if k.startswith("clean.")]
    notes = [
        f"imported from {Path(log).name} by pstopt catalog import-cycle with mapping "
        f"{Path(mapping_path).name}"
        + (f"; source: {mapping['source']}" if "source" in mapping else ""),
        *notes,
        filter_note,
        "defaults (*assumed*, catalog/data/import/log-defaults.toml): "
        + (", ".join(f"{k} = {clean[k.split('.')[1]]}" for k in defaulted) or "none"),
    ]
    return ImportedCycle(pd.DataFrame(table), sources, notes)


def write_cycle(cycle: ImportedCycle, out: str | Path) -> Path:
    """Check the table against the cycle format (:class:`CycleTable`) and write it with its
    header comment; raises :class:`InputError` (at the output file's lines) where it fails."""
    out, header = Path(out), cycle.header()
    first_data_line = len(header) + 2  # comment lines, the column names, then data
    frame = cycle.table.set_axis(pd.RangeIndex(first_data_line, first_data_line + len(cycle.table)))
    _, problems = validate_frame(str(out), frame, CycleTable, len(header) + 1)
    if problems:
        raise InputError(problems)
    text = "".join(f"# {line}\n" for line in header)
    table = cycle.table.copy()
    if "gear" in table:
        table["gear"] = table["gear"].round().astype(int)
    out.write_text(text + table.to_csv(index=False, float_format="%.6g", lineterminator="\n"))
    return out
