"""A results folder: ``trials.parquet`` (and ``trials.csv`` while small), ``pareto.csv``,
``study.toml`` (a copy) and ``run.json``.

The trials table has one row per evaluated design: every design variable, ``architecture``
(the catalogue name), ``family``, the tooth counts of each planetary (``sun_teeth``, ... and,
for a second planetary, ``sun_teeth_2``, ...: NaN without one, and read as NaN from a table
written before they were, :func:`with_optional`),
``engine_energy_kj``, ``efficiency``, ``fuel_kg``, ``cost``, ``displacement_cc``, ``mass_kg``,
``feasible``, ``reason`` (why not, with the time in the cycle), ``binds`` (the norms holding a
ratio at a bound) and the constraint values. It is always written as ``trials.parquet``
(pyarrow, by chunk: a grid of millions of rows is never held whole) and also as
``trials.csv`` up to :data:`CSV_MAX_ROWS` rows (or always / never, ``csv=True/False``), for
reading and editing by hand. Readers prefer the Parquet file when both are there.
``pareto.csv`` holds the feasible non-dominated rows (all objectives minimised), same columns.
``run.json`` says how the rows were produced.

Also here: the Pareto mask and the hypervolume used to compare a search with the grid.
"""

from __future__ import annotations

import io
import json
import logging
import os
from pathlib import Path

import numpy as np
import pandas as pd

from pstopt.studies.study import StudySpec

TRIALS_CSV, PARETO_CSV, STUDY_COPY, RUN_JSON = "trials.csv", "pareto.csv", "study.toml", "run.json"
TRIALS_PARQUET, DESIGNS_PARQUET = "trials.parquet", "designs.parquet"

#: The version of a results folder's layout, ``run.json["format"]``; readers check it first
#: (:func:`read_results`). 1 (no ``format`` key): before 2026-12-22, the same tables, written
#: in place; 2: written as a generation committed by ``run.json.pending`` (:class:`TrialsWriter`).
RESULTS_FORMAT = 2
#: A new generation's tables are written as NAME + this ending, renamed once committed.
NEW = ".new"
#: The commit point of a generation: ``run.json`` of the new run, renamed to ``run.json`` last.
PENDING = RUN_JSON + ".pending"
#: Tables a generation may leave out (an older, smaller table of another run is removed).
OPTIONAL_TABLES = (TRIALS_CSV, DESIGNS_PARQUET)
#: Test hook: the writer kills itself (SIGKILL) after this many file operations.
KILL_AFTER_ENV = "PSTOPT_RESULTS_KILL_AFTER"
_file_ops = [0]


def _file_op() -> None:
    """Count one file operation of the results writer (a table written, a rename, a
    ``run.json`` written); with :data:`KILL_AFTER_ENV` set, SIGKILL this process after the
    k-th (the test of the write order)."""
    import signal

    _file_ops[0] += 1
    if os.environ.get(KILL_AFTER_ENV) == str(_file_ops[0]):
        os.kill(os.getpid(), signal.SIGKILL)


def committed(folder: Path) -> tuple[Path, dict[str, Path]]:
    """``(run.json, files)`` of the run a results folder holds: a generation that was
    committed (``run.json.pending``) but not yet renamed in full is read through (each table
    its ``.new`` file where that is still there), so that a reader sees the old run or the new
    one, never a mix. ``files``: table name -> path to read."""
    folder = Path(folder)
    names = (TRIALS_PARQUET, TRIALS_CSV, PARETO_CSV, STUDY_COPY, DESIGNS_PARQUET)
    pending = folder / PENDING
    if pending.exists():
        try:
            listed = set(json.loads(pending.read_text(encoding="utf-8"))["files"])
        except (ValueError, KeyError, TypeError):
            listed = set(names)
        return pending, {
            n: (folder / (n + NEW) if (folder / (n + NEW)).exists() else folder / n)
            for n in names
            if n in listed
        }
    return folder / RUN_JSON, {n: folder / n for n in names}


def settle(folder: Path) -> None:
    """Finish the renames of a generation a killed writer committed (``run.json.pending``):
    each ``.new`` table to its name, tables it left out removed, ``run.json`` last; without a
    commit, remove the tables of a generation killed before it (the old run stands)."""
    folder = Path(folder)
    pending = folder / PENDING
    if not pending.exists():  # an uncommitted generation's tables: not a run
        for name in (TRIALS_PARQUET, TRIALS_CSV, PARETO_CSV, STUDY_COPY, DESIGNS_PARQUET):
            (folder / (name + NEW)).unlink(missing_ok=True)
        (folder / (PENDING + ".tmp")).unlink(missing_ok=True)
        return
    try:
        listed = list(json.loads(pending.read_text(encoding="utf-8"))["files"])
    except (ValueError, KeyError, TypeError):
        pending.unlink()  # not a whole commit record: the old run stands
        return
    for name in listed:
        if (folder / (name + NEW)).exists():
            os.replace(folder / (name + NEW), folder / name)
            _file_op()
    for name in OPTIONAL_TABLES:
        if name not in listed and (folder / name).exists():
            (folder / name).unlink()
            _file_op()
    os.replace(pending, folder / RUN_JSON)
    _file_op()


#: ``trials.csv`` is written beside ``trials.parquet`` while the table has at most this many
#: rows (about 75 MB of text); beyond it only the Parquet file, unless asked (``csv=True``).
CSV_MAX_ROWS = 200_000


def pareto_mask(values: np.ndarray) -> np.ndarray:
    """Rows not dominated by any other row (minimisation); of equal rows the first is kept.

    ``values`` has shape (n, objectives); rows with NaN are never on the front.
    """
    values = np.asarray(values, float)
    n = len(values)
    ok = np.all(np.isfinite(values), axis=1)
    mask = np.zeros(n, bool)
    idx = np.flatnonzero(ok)
    if not len(idx):
        return mask
    v = values[idx]
    order = np.lexsort(v.T[::-1])  # by the first objective, then the next ...
    v, idx = v[order], idx[order]
    keep: list[int] = []
    for k in range(len(v)):  # front sizes are small; each check is vectorised
        if keep:
            front = v[keep]
            if np.any(np.all(front <= v[k], axis=1)):
                continue
        keep.append(k)
    mask[idx[keep]] = True
    return mask


def hypervolume(points: np.ndarray, reference: np.ndarray) -> float:
    """Hypervolume dominated by ``points`` up to ``reference`` (minimisation).

    Exact: a sweep in two objectives, slicing along the last objective beyond that.
    """
    p = np.asarray(points, float)
    ref = np.asarray(reference, float)
    p = p[np.all(p < ref, axis=1)]
    if not len(p):
        return 0.0
    p = p[pareto_mask(p)]
    if p.shape[1] == 1:
        return float(ref[0] - p[:, 0].min())
    if p.shape[1] == 2:
        p = p[np.argsort(p[:, 0])]
        widths = np.diff(np.r_[p[:, 0], ref[0]])
        return float(np.sum(widths * (ref[1] - p[:, 1])))
    p = p[np.argsort(p[:, -1])]
    total = 0.0
    for k in range(len(p)):
        upper = p[k + 1, -1] if k + 1 < len(p) else ref[-1]
        total += hypervolume(p[: k + 1, :-1], ref[:-1]) * (upper - p[k, -1])
    return total


def front_reference(front: np.ndarray, margin: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Ideal and reference points of a front: the reference lies ``margin`` of the range
    beyond the nadir (a zero range counts as 1 % of the value)."""
    ideal, nadir = front.min(0), front.max(0)
    span = np.where(nadir > ideal, nadir - ideal, 0.01 * np.abs(nadir) + 1e-12)
    return ideal, nadir + margin * span


def hypervolume_ratio(front: np.ndarray, truth: np.ndarray, margin: float = 0.1) -> float:
    """Hypervolume of ``front`` over that of ``truth``, both normalised by the truth's ideal
    point and a reference ``margin`` beyond the truth's nadir. [-]"""
    ideal, ref = front_reference(truth, margin)
    scale = ref - ideal
    return hypervolume((front - ideal) / scale, np.ones(len(ref))) / hypervolume(
        (truth - ideal) / scale, np.ones(len(ref))
    )


def pareto_front(trials: pd.DataFrame, objective_columns) -> pd.DataFrame:
    """The feasible non-dominated rows, sorted by the first objective."""
    feasible = trials[trials["feasible"].astype(bool)]
    mask = pareto_mask(feasible[list(objective_columns)].to_numpy(float))
    return feasible[mask].sort_values(list(objective_columns)).reset_index(drop=True)


def _front_rows(front: pd.DataFrame | None, chunk: pd.DataFrame, objective_columns):
    """The front of ``front`` and ``chunk`` together (the front of the union of the rows seen
    so far is the front of their fronts): a table is reduced chunk by chunk."""
    parts = [f for f in (front, chunk) if f is not None and len(f)]
    if not parts:
        return chunk.iloc[:0] if front is None else front
    return pareto_front(pd.concat(parts, ignore_index=True), objective_columns)


class TrialsWriter:
    """Writes a trials table chunk by chunk: ``trials.parquet`` (a ``pyarrow.parquet``
    ParquetWriter, one row group per chunk) and ``trials.csv`` (``csv``: True always, False
    never, None while the table has at most :data:`CSV_MAX_ROWS` rows), and keeps only the
    Pareto front of what it has written. Both files are written under temporary names and
    renamed by :meth:`close`, so a run killed while writing leaves the previous tables whole.

        with TrialsWriter(out, spec) as w:       # or w = TrialsWriter(...); w.close(meta)
            for chunk in chunks:
                w.write(chunk)
            paths = w.close(meta)
    """

    def __init__(self, out: Path, spec: StudySpec, *, csv: bool | None = None, columns=None):
        self.out, self.spec, self.csv, self.columns = Path(out), spec, csv, columns
        self.out.mkdir(parents=True, exist_ok=True)
        settle(self.out)  # a generation a killed writer committed: finish it
        self.rows, self.front, self._parquet, self._schema = 0, None, None, None
        self.best: dict[str, pd.Series] = {}  # per architecture, the best feasible row
        self.fronts: dict[str, pd.DataFrame] = {}  # per architecture, its own Pareto front
        self.rows_by_architecture: dict[str, int] = {}
        self.feasible = 0
        self._csv_path = self.out / (TRIALS_CSV + NEW)
        self._parquet_path = self.out / (TRIALS_PARQUET + NEW)
        self._csv_open = csv is not False
        self._closed = False

    def write(self, chunk: pd.DataFrame) -> None:
        import pyarrow.parquet as pq

        if self.columns is not None:
            chunk = chunk[list(self.columns)]
        table = to_arrow(chunk, self._schema)
        if self._parquet is None:
            self._schema = table.schema
            self._parquet = pq.ParquetWriter(self._parquet_path, self._schema)
            if self._csv_open:
                self._csv_path.write_bytes(b"")
        self._parquet.write_table(table)
        if self._csv_open and self.csv is None and self.rows + len(chunk) > CSV_MAX_ROWS:
            self._csv_open = False  # too big to read or edit by hand
            self._csv_path.unlink(missing_ok=True)
        if self._csv_open:
            with open(self._csv_path, "a", encoding="utf-8", newline="") as fh:
                # shortest round-trip repr: the CSV reads back to the very numbers of the Parquet
                chunk.to_csv(fh, index=False, header=self.rows == 0)
        self.rows += len(chunk)
        self.front = _front_rows(self.front, chunk, self.spec.objective_columns)
        first = self.spec.objective_columns[0]
        for arch, n in chunk["architecture"].value_counts().items():
            self.rows_by_architecture[arch] = self.rows_by_architecture.get(arch, 0) + int(n)
        feasible = chunk[chunk["feasible"].astype(bool)]
        self.feasible += len(feasible)
        for arch, group in feasible.groupby("architecture"):
            row = group.loc[group[first].astype(float).idxmin()]
            if arch not in self.best or row[first] < self.best[arch][first]:
                self.best[arch] = row
            self.fronts[arch] = _front_rows(
                self.fronts.get(arch), group, self.spec.objective_columns
            )

    def close(self, meta: dict, columns=None, extra: dict | None = None) -> dict:
        """Finish the tables, write ``pareto.csv``, the study copy, ``extra`` tables (name ->
        frame, Parquet: ``designs.parquet``) and ``run.json``; returns the paths written.
        ``columns``: the table's columns when no row was written.

        Write order (:func:`committed`): every table as NAME.new; then ``run.json.pending``
        (the commit point, one rename); then each rename to NAME; then ``run.json``. A kill
        before the commit leaves the old run, after it the new one (read through, and
        finished by the next writer, :func:`settle`)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self._parquet is None:  # no rows: an empty table, its header
            empty = pd.DataFrame(columns=list(self.columns or columns or ()))
            self._schema = to_arrow(empty).schema
            self._parquet = pq.ParquetWriter(self._parquet_path, self._schema)
            if self._csv_open:
                empty.to_csv(self._csv_path, index=False)
            self.front = empty
        self._parquet.close()
        self._closed = True
        _file_op()
        self.front = _normalised(self.front)  # as read back from the table
        self.fronts = {a: _normalised(f) for a, f in self.fronts.items()}
        out, spec = self.out, self.spec
        names = [TRIALS_PARQUET] + ([TRIALS_CSV] if self._csv_open else [])
        pareto = self.front
        pareto.to_csv(out / (PARETO_CSV + NEW), index=False, float_format="%.10g")
        _file_op()
        study_text = spec.path.read_bytes() if spec.path.exists() else spec.text.encode()
        (out / (STUDY_COPY + NEW)).write_bytes(study_text)
        _file_op()
        for name, frame in (extra or {}).items():
            pq.write_table(
                pa.Table.from_pandas(frame, preserve_index=False),
                out / (name + NEW),
                compression="zstd",
            )
            _file_op()
        files = names + [PARETO_CSV, STUDY_COPY, *(extra or {})]
        meta = {
            "format": RESULTS_FORMAT,
            "study": spec.name,
            "objectives": list(spec.objectives),
            "study_dir": str(spec.path.resolve().parent),
            "rows": self.rows,
            "pareto_rows": len(pareto),
            "tables": names,
            "files": files,
            **({} if spec.catalog is None else {"catalog": str(Path(spec.catalog).resolve())}),
            **meta,
        }
        tmp = out / (PENDING + ".tmp")
        tmp.write_text(json.dumps(meta, indent=2, default=str) + "\n", encoding="utf-8")
        _file_op()
        os.replace(tmp, out / PENDING)  # the commit point
        _file_op()
        settle(out)
        paths = {"trials": out / TRIALS_PARQUET}
        if self._csv_open:
            paths["trials_csv"] = out / TRIALS_CSV
        paths.update({"pareto": out / PARETO_CSV, "study": out / STUDY_COPY})
        paths.update({name.split(".")[0]: out / name for name in extra or {}})
        paths["run"] = out / RUN_JSON
        return paths

    def abort(self) -> None:
        """Drop the temporary files (the previous tables, if any, stay)."""
        if self._parquet is not None and not self._closed:
            self._parquet.close()
        self._parquet_path.unlink(missing_ok=True)
        self._csv_path.unlink(missing_ok=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *_):
        if exc_type is not None or not self._closed:
            self.abort()
        return False


def write_results(
    out: Path,
    spec: StudySpec,
    trials: pd.DataFrame,
    meta: dict,
    *,
    csv: bool | None = None,
    extra: dict | None = None,
) -> dict:
    """Write the results folder from a whole table (:class:`TrialsWriter`); returns the paths
    written (``trials``: the Parquet file, ``trials_csv`` when written, ``pareto``, ``study``,
    one per ``extra`` table (``designs``), ``run``)."""
    writer = TrialsWriter(out, spec, csv=csv)
    try:
        if len(trials):
            writer.write(trials)
        return writer.close(meta, columns=trials.columns, extra=extra)
    except BaseException:
        writer.abort()
        raise


#: Columns that hold text or booleans; every other stored column holds numbers (or is empty).
TEXT_COLUMNS = (
    "study",
    "architecture",
    "family",
    "unit1",
    "unit2",
    "topology",
    "reason",
    "binds",
    "norm_reason",
)
BOOL_COLUMNS = ("simulated", "feasible")
#: Integer columns (the row's key); every other column is a float64.
INT_COLUMNS = ("trial", "grid_point")


def _kind(col: str) -> str:
    return (
        "text"
        if col in TEXT_COLUMNS
        else "bool"
        if col in BOOL_COLUMNS
        else "int"
        if col in INT_COLUMNS
        else "float"
    )


def to_arrow(frame: pd.DataFrame, schema=None):
    """A trials table as an Arrow table with the stored types: text (missing as ""), booleans,
    the integer keys, float64 for everything else (``schema``: that of the first chunk)."""
    import pyarrow as pa

    types = {"text": pa.string(), "bool": pa.bool_(), "int": pa.int64(), "float": pa.float64()}
    arrays, fields = [], []
    for col in frame.columns:
        kind, values = _kind(str(col)), frame[col]
        if kind == "text":
            data = values.astype(object).where(values.notna(), "").astype(str).to_numpy()
        elif kind == "bool":
            data = values.astype(bool).to_numpy()
        elif kind == "int":
            data = pd.to_numeric(values).astype("int64").to_numpy()
        else:
            data = pd.to_numeric(values, errors="coerce").astype("float64").to_numpy()
        arrays.append(pa.array(data, type=types[kind]))
        fields.append(pa.field(str(col), types[kind]))
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields))
    if schema is not None and not table.schema.equals(schema):
        raise ValueError(
            f"a chunk's columns differ from the table's: {table.schema.names} vs {schema.names}"
        )
    return table


def _normalised(frame: pd.DataFrame, *, copy: bool = True) -> pd.DataFrame:
    """The stored types on a table read back (CSV or Parquet): text with "" for missing,
    booleans, integer keys, float64 numbers, so that either file reads to the same frame
    (``copy=False``: in place, for a frame just read)."""
    out = frame.copy() if copy else frame
    for col in out.columns:
        kind = _kind(str(col))
        if kind == "text":
            out[col] = out[col].astype(object).where(out[col].notna(), "")
        elif kind == "bool":
            out[col] = out[col].astype(bool)
        elif kind == "int":
            out[col] = out[col].astype("int64")
        else:
            out[col] = out[col].astype("float64")
    return out


def frame_as_stored(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` as it reads back from ``trials.parquet`` (the stored types, full precision)."""
    return _normalised(to_arrow(frame).to_pandas(), copy=False) if len(frame.columns) else frame


def check_parquet(path: Path, spec: StudySpec, rows: int | None = None, mode: str | None = None):
    """What is wrong with a ``trials.parquet``: ``(problems, frame)``, the frame read when it
    could be. Checked: the file can be opened and every row group read (a file cut short or
    overwritten anywhere), missing columns, columns of the wrong type, the number of rows
    against ``rows`` (``run.json``), a simulated row without a number in an objective or
    constraint column, repeated trials. Rows are numbered from 1 (Parquet has no lines)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pstopt.errors import Problem

    name = str(path)
    if not path.exists():
        return [Problem(name, None, None, "missing")], None
    try:
        reader = pq.ParquetFile(path)
        groups = []
        for k in range(reader.num_row_groups):
            try:
                groups.append(reader.read_row_group(k))
            except (pa.ArrowException, OSError, ValueError) as e:
                return [
                    Problem(
                        name,
                        None,
                        None,
                        f"row group {k + 1} of "
                        f"{reader.num_row_groups} unreadable ({e}): the file is "
                        "damaged",
                    )
                ], None
        table = pa.concat_tables(groups) if groups else reader.schema_arrow.empty_table()
    except (pa.ArrowException, OSError, ValueError) as e:
        return [
            Problem(name, None, None, f"not a readable Parquet file ({e}): cut short or damaged")
        ], None
    problems = []
    missing = [c for c in required_columns() if c not in table.column_names]
    if missing:
        problems.append(Problem(name, None, None, "missing column(s) " + ", ".join(missing)))
    for field in table.schema:
        kind = _kind(field.name)
        ok = {
            "text": pa.types.is_string(field.type) or pa.types.is_large_string(field.type),
            "bool": pa.types.is_boolean(field.type),
            "int": pa.types.is_integer(field.type),
        }.get(kind, pa.types.is_floating(field.type) or pa.types.is_integer(field.type))
        if not ok:
            problems.append(
                Problem(
                    name,
                    None,
                    field.name,
                    f"type {field.type}, expected "
                    + {"text": "text", "bool": "booleans", "int": "integers"}.get(kind, "numbers"),
                )
            )
    if rows is not None and table.num_rows != rows:
        problems.append(
            Problem(
                name,
                None,
                None,
                f"{table.num_rows} rows, run.json says {rows} "
                "were written: the file was cut short or replaced",
            )
        )
    if problems:
        return problems, None
    frame = _normalised(table.to_pandas(), copy=False)
    del table
    simulated = frame["simulated"].to_numpy(bool)
    for col in (*spec.objective_columns, "c_norms", "c_simulation"):
        if col in frame:
            bad = simulated & ~np.isfinite(frame[col].to_numpy(float))
            for k in np.flatnonzero(bad)[:3]:
                problems.append(
                    Problem(
                        name,
                        None,
                        col,
                        f"row {k + 1}: empty or NaN in a simulated design's row",
                        frame[col].iloc[k],
                    )
                )
    key = _key(frame, mode)
    if key:
        for k in np.flatnonzero(frame.duplicated(key).to_numpy())[:3]:
            problems.append(
                Problem(name, None, key[-1], f"row {k + 1}: repeated", frame[key[-1]].iloc[k])
            )
    return problems, (None if problems else frame)


def _key(frame, mode: str | None = None) -> list:
    """The columns that name a row: study and trial (a search), grid_point (a grid), by the
    ``mode`` ``run.json`` names (a folder without it: by the columns it has)."""
    if mode in ("search", "grid"):
        named = ["study", "trial"] if mode == "search" else ["grid_point"]
        return [c for c in named if c in frame]
    return (
        [c for c in ("study", "trial") if c in frame]
        if "trial" in frame
        else (["grid_point"] if "grid_point" in frame else [])
    )


_log = logging.getLogger("pstopt")


def check_table(
    path: Path, spec: StudySpec, rows: int | None = None, mode: str | None = None
) -> list:
    """What is wrong with a ``trials.csv`` or ``pareto.csv``: one :class:`Problem` each, with
    the line (the header is line 1). Checked: a last line cut short (no newline), rows with
    more or fewer fields than the header, missing columns, text or booleans that do not
    parse, a simulated row without a number in an objective or constraint column, repeated
    trials, and the number of rows against ``rows`` (what ``run.json`` says was written)."""
    from pstopt.errors import Problem

    name = str(path)
    if not path.exists():
        return [Problem(name, None, None, "missing")]
    data = path.read_bytes()
    if not data.strip():
        return [Problem(name, None, None, "empty (no header, no rows)")]
    problems = []
    if not data.endswith(b"\n"):
        problems.append(
            Problem(
                name,
                data.count(b"\n") + 1,
                None,
                "last line cut short (no newline): the file ends mid-row",
            )
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        return [Problem(name, data[: e.start].count(b"\n") + 1, None, "not UTF-8 text")]
    header, lines = _csv_rows(name, text, rows, problems)
    if problems:
        return problems
    frame = pd.read_csv(io.StringIO(text), keep_default_na=True, dtype=str)
    return _csv_values(name, frame, header, lines, spec, mode)


#: Rows of a results CSV with the wrong number of fields named at most, with the problems
#: found before them.
MAX_FIELD_PROBLEMS = 20


def _csv_rows(name: str, text: str, rows: int | None, problems: list) -> tuple[list, list]:
    """The header and the line of each row of a results CSV's ``text``; its missing columns,
    rows with more or fewer fields than the header and a row count other than ``rows``
    appended to ``problems``."""
    import csv

    from pstopt.errors import Problem

    reader = csv.reader(io.StringIO(text))
    header = next(reader)
    missing = [c for c in required_columns() if c not in header]
    if missing:
        problems.append(Problem(name, 1, None, "missing column(s) " + ", ".join(missing)))
    lines = []  # the line of each row
    for record in reader:
        lines.append(reader.line_num)
        if len(record) != len(header) and len(problems) < MAX_FIELD_PROBLEMS:
            problems.append(
                Problem(
                    name,
                    reader.line_num,
                    None,
                    f"{len(record)} fields, the header has {len(header)}",
                )
            )
    if rows is not None and len(lines) != rows:
        problems.append(
            Problem(
                name,
                None,
                None,
                f"{len(lines)} rows, run.json says {rows} "
                "were written: the file was cut short or edited",
            )
        )
    return header, lines


def _csv_values(
    name: str, frame: pd.DataFrame, header: list, lines: list, spec: StudySpec, mode: str | None
) -> list:
    """The value problems of a results CSV read as text (``frame``; ``lines``: each row's
    line): text or booleans that do not parse, then a simulated row without a number in an
    objective or constraint column and repeated trials."""
    from pstopt.errors import Problem

    problems = []
    for col in header:
        if col in TEXT_COLUMNS:
            continue
        values = frame[col]
        present = values.notna()
        if col in BOOL_COLUMNS:
            bad = present & ~values.isin(["True", "False"]) | ~present
        else:
            bad = present & pd.to_numeric(values, errors="coerce").isna()
        for k in np.flatnonzero(bad.to_numpy())[:3]:
            problems.append(
                Problem(
                    name,
                    lines[k],
                    col,
                    "not " + ("True or False" if col in BOOL_COLUMNS else "a number"),
                    values.iloc[k],
                )
            )
    if problems:
        return problems
    simulated = frame["simulated"] == "True"
    for col in (*spec.objective_columns, "c_norms", "c_simulation"):
        if col in frame:
            bad = simulated & pd.to_numeric(frame[col], errors="coerce").isna()
            for k in np.flatnonzero(bad.to_numpy())[:3]:
                problems.append(
                    Problem(
                        name,
                        lines[k],
                        col,
                        "empty or NaN in a simulated design's row",
                        frame[col].iloc[k],
                    )
                )
    key = _key(frame, mode)
    if key:
        dup = frame.duplicated(key).to_numpy()
        for k in np.flatnonzero(dup)[:3]:
            problems.append(Problem(name, lines[k], key[-1], "repeated", frame[key[-1]].iloc[k]))
    return problems


def _store_of(folder: Path, meta: dict) -> str | None:
    """The study's storage if it can be read from here: the results folder's journal, or the
    journal or SQLite file ``run.json`` names (an RDB server is not contacted)."""
    from pstopt.studies import storage as st

    if meta.get("mode") != "search":
        return None
    candidates = [str(folder / st.JOURNAL_NAME)]
    url = str(meta.get("storage", ""))  # absolute for files (pstopt.studies.storage.absolute)
    if st.is_journal(url):
        candidates.append(url)
    elif st.is_sqlite(url) and Path(url[len("sqlite:///") :]).exists():
        return url
    for c in candidates:
        if st.is_journal(c) and st.journal_path(c).exists() and st.journal_path(c).stat().st_size:
            return c
    return None


def _read_table(text: str) -> pd.DataFrame:
    trials = pd.read_csv(io.StringIO(text), keep_default_na=True)
    for col in ("reason", "binds", "topology", "norm_reason"):
        if col in trials:
            trials[col] = trials[col].astype(object).where(trials[col].notna(), "")
    return trials


def required_columns() -> list:
    """The stored columns a trials table must have: all but the optional ones, which tables
    written before they were added lack."""
    from pstopt.studies.search import OPTIONAL_COLUMNS, STORED_COLUMNS

    return [c for c in STORED_COLUMNS if c not in OPTIONAL_COLUMNS]


def with_optional(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with each optional stored column it lacks (``sun_teeth_2``, ...: a table or
    store written before they were added) as NaN, placed after the stored column before it;
    the frame itself when it has them all (or no columns)."""
    from pstopt.studies.search import OPTIONAL_COLUMNS, STORED_COLUMNS

    missing = [c for c in OPTIONAL_COLUMNS if c not in frame.columns]
    if not missing or not len(frame.columns):
        return frame
    frame = frame.copy()
    for col in missing:
        before = [c for c in STORED_COLUMNS[: STORED_COLUMNS.index(col)] if c in frame.columns]
        at = frame.columns.get_loc(before[-1]) + 1 if before else len(frame.columns)
        frame.insert(at, col, np.nan)
    return frame


def _read_trials(path: Path, spec: StudySpec, rows: int | None, mode: str | None = None):
    """``(problems, frame)`` of a trials table, Parquet or CSV by its name (optional columns
    it lacks read as NaN, :func:`with_optional`)."""
    if path.name.removesuffix(NEW).endswith(".parquet"):
        problems, frame = check_parquet(path, spec, rows, mode)
        return problems, None if frame is None else with_optional(frame)
    problems = check_table(path, spec, rows, mode)
    if problems:
        return problems, None
    return [], with_optional(_normalised(_read_table(path.read_text(encoding="utf-8")), copy=False))


#: What ``run.json`` may hold that the reader uses, by type (anything else is kept as it is).
META_TYPES = {
    "mode": (str, "text"),
    "study_dir": (str, "text"),
    "storage": (str, "text"),
    "catalog": (str, "text"),
    "rows": (int, "a whole number"),
    "pareto_rows": (int, "a whole number"),
}


def _read_meta(path: Path) -> dict:
    """``run.json`` as a dict (empty when missing); a file that is not a JSON object, or whose
    fields the reader uses have the wrong type, is an :class:`InputError` naming the field."""
    from pstopt.errors import InputError, Problem

    if not path.exists():
        return {}
    try:  # (JSON finds a cut: no line-break rule here, a program wrote it)
        meta = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError(Problem(str(path), None, None, "not UTF-8 text")) from None
    except ValueError as e:
        raise InputError(
            Problem(
                str(path),
                getattr(e, "lineno", None),
                None,
                f"not valid JSON ({getattr(e, 'msg', e)})",
            )
        ) from None
    if not isinstance(meta, dict):
        raise InputError(Problem(str(path), 1, None, "must be a JSON object", type(meta).__name__))
    wrong = [
        Problem(str(path), None, key, f"must be {what}", meta[key])
        for key, (kind, what) in META_TYPES.items()
        if key in meta and (not isinstance(meta[key], kind) or isinstance(meta[key], bool))
    ]
    if wrong:
        raise InputError(wrong)
    return meta


def _check_format(run_json: Path, meta: dict, folder: Path) -> str:
    """How to read a folder by its ``run.json["format"]``: ``"current"``; ``"older"`` (read as
    it is: format 1 holds the same tables, ``meta["format_note"]`` says so); ``"newer"``
    (its tables are rebuilt from the study's store when it is readable here, else it is an
    :class:`InputError` saying to upgrade pstopt)."""
    from pstopt.errors import InputError, Problem

    fmt = meta.get("format", 1) if meta else RESULTS_FORMAT
    if not isinstance(fmt, int) or isinstance(fmt, bool) or fmt < 1:
        raise InputError(Problem(str(run_json), None, "format", "must be a whole number >= 1", fmt))
    if fmt > RESULTS_FORMAT:
        if _store_of(folder, meta) is None:
            raise InputError(
                Problem(
                    str(run_json),
                    None,
                    "format",
                    f"results format {fmt} is newer than this pstopt reads "
                    f"({RESULTS_FORMAT}) and no study store is here to "
                    "rebuild it from: upgrade pstopt",
                    fmt,
                )
            )
        return "newer"
    if fmt < RESULTS_FORMAT:
        meta["format_note"] = (
            f"results format {fmt}: read as it is (the same tables); "
            "`pstopt study run` into this folder rewrites it as format "
            f"{RESULTS_FORMAT}"
        )
        return "older"
    return "current"


def _trials_instead(
    folder: Path, meta: dict, spec: StudySpec, files: tuple, problems: list, notes: list
) -> pd.DataFrame:
    """The trials of a folder whose table (``files``: the one read, ``trials.csv``,
    ``trials.parquet``) has ``problems``: rebuilt from the study's store when it is readable
    here, else read from a whole ``trials.csv`` beside a damaged ``trials.parquet``, each
    with a line in ``notes``; else an :class:`InputError` naming the problems."""
    from pstopt.errors import InputError, Problem

    source, csv, parquet = files
    rows = meta.get("rows")
    first = f"{problems[0]}" + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else "")
    store = _store_of(folder, meta)
    fallback = (
        ([], None)
        if store is not None or source == csv or not csv.exists()
        else _read_trials(csv, spec, rows, meta.get("mode"))
    )
    if store is not None:
        from pstopt.studies.search import trials_frame

        repaired: list[str] = []
        trials = frame_as_stored(trials_frame(spec, store, repairs=repaired))
        notes += [f"repaired: {line}" for line in repaired]
        notes.append(
            f"{first}; the table was rebuilt from {store} ({len(trials)} rows); "
            "run `pstopt study run` into this folder again to rewrite it"
        )
    elif fallback[1] is not None:
        trials = fallback[1]
        notes.append(
            f"{first}; read {csv} instead ({len(trials)} rows, written by the "
            "same run); run the study or grid again into this folder to rewrite "
            f"{parquet.name}"
        )
    elif not source.exists():
        raise InputError(
            Problem(
                str(folder),
                None,
                None,
                f"not a results folder: no {TRIALS_PARQUET} or "
                f"{TRIALS_CSV} (run `pstopt study run` or `pstopt study "
                "grid` first)",
            )
        )
    else:
        hint = (
            "damaged and no study store here to rebuild it from: run the study or "
            "grid again into this folder"
        )
        if len(problems) == 1:  # one line: what is wrong and what to do
            p = problems[0]
            raise InputError(Problem(p.file, p.line, p.column, f"{p.message}; {hint}", p.found))
        raise InputError(problems + [Problem(str(source), None, None, hint)])
    return trials


def read_results(folder: Path):
    """``(spec, trials, pareto, meta)`` of a results folder; the spec from its study copy.

    The trials are read from ``trials.parquet`` when it is there, else from ``trials.csv``,
    and checked first (:func:`check_parquet`, :func:`check_table`); either file reads to the
    same frame (the stored types). A damaged or missing table is rebuilt from the study's
    store when the folder's journal (or the storage ``run.json`` names) is readable here, or
    else read from a whole ``trials.csv`` beside a damaged ``trials.parquet``:
    ``meta["rebuilt"]`` says so and the same line is logged (logger ``pstopt``, shown on
    stderr). Otherwise it is an :class:`InputError` naming each problem by file (and line or
    row). The Pareto front is always computed from the trials; a damaged ``pareto.csv`` is
    noted in ``meta["rebuilt"]`` the same way.
    """
    from pstopt.catalog.validate import read_text
    from pstopt.errors import InputError, Problem
    from pstopt.studies.study import parse_study

    folder = Path(folder)
    run_json, files = committed(folder)  # the old run or the new, never a mix
    copy = files.get(STUDY_COPY, folder / STUDY_COPY)
    parquet = files.get(TRIALS_PARQUET, folder / TRIALS_PARQUET)
    csv = files.get(TRIALS_CSV, folder / (TRIALS_CSV + ".absent"))
    source = parquet if parquet.exists() or not csv.exists() else csv
    if not copy.exists():
        raise InputError(
            Problem(
                str(folder),
                None,
                None,
                f"not a results folder: no {STUDY_COPY}"
                + ("" if source.exists() else f" or {TRIALS_PARQUET} or {TRIALS_CSV}")
                + " (run `pstopt study run` or `pstopt study grid` first)",
            )
        )
    meta = _read_meta(run_json)
    fmt = _check_format(run_json, meta, folder)
    base = Path(meta.get("study_dir", folder))  # relative paths as in the original's folder
    text, problems = read_text(copy)
    if text is None or problems:
        raise InputError(problems)
    catalog = meta.get("catalog")  # the catalogue the run used (a workspace's)
    spec = parse_study(
        text, str(copy), base=base, path=copy, catalog=None if not catalog else Path(catalog)
    )
    rows = meta.get("rows")  # an int or None (_read_meta checked it)
    problems, trials = _read_trials(source, spec, rows, meta.get("mode"))
    notes = []
    if fmt == "newer":  # tables of a layout this version does not know: the store
        problems = [
            Problem(
                str(run_json),
                None,
                "format",
                f"results format {meta['format']} is newer than this pstopt reads "
                f"({RESULTS_FORMAT}): upgrade pstopt",
                meta["format"],
            )
        ]
    if problems:
        trials = _trials_instead(folder, meta, spec, (source, csv, parquet), problems, notes)
    pareto = pareto_front(trials, spec.objective_columns)
    pareto_csv = files.get(PARETO_CSV, folder / PARETO_CSV)
    if pareto_csv.exists() and not problems:
        bad = check_table(pareto_csv, spec, meta.get("pareto_rows"), meta.get("mode"))
        if bad:
            notes.append(
                f"{bad[0]}; the front was recomputed from {source.name} ({len(pareto)} rows)"
            )
    if notes:
        meta = {**meta, "rebuilt": notes}
        for note in notes:
            _log.warning("warning: %s", note)
    return spec, trials, pareto, meta


def compare_to_grid(
    search: pd.DataFrame,
    grid: pd.DataFrame,
    objective_columns,
    margin: float = 0.1,
    *,
    grid_evaluations: int | None = None,
) -> dict:
    """How close a search came to the grid: best first objective, share of evaluations,
    hypervolume ratio (normalised by the grid front, reference ``margin`` beyond its nadir).

    ``grid`` is the grid's table, or only its front (or any rows holding it) with
    ``grid_evaluations`` the number of rows of the whole table (a grid written by chunk)."""
    cols = list(objective_columns)
    s_front = pareto_front(search, cols)[cols].to_numpy(float)
    g_front = pareto_front(grid, cols)[cols].to_numpy(float)
    s_best = float(s_front[:, 0].min()) if len(s_front) else float("nan")
    g_best = float(g_front[:, 0].min()) if len(g_front) else float("nan")
    evaluations = len(grid) if grid_evaluations is None else int(grid_evaluations)
    out = {
        "objective": cols[0],
        "search_best": s_best,
        "grid_best": g_best,
        "best_gap": s_best / g_best - 1.0,
        "search_evaluations": int(len(search)),
        "grid_evaluations": evaluations,
        "evaluation_share": len(search) / max(evaluations, 1),
    }
    if len(cols) > 1 and len(s_front) and len(g_front):
        out["hypervolume_ratio"] = hypervolume_ratio(s_front, g_front, margin)
    return out
