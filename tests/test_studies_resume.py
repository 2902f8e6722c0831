"""A study killed at any moment (SIGKILL, no clean-up) and run again resumes with no finished
trial lost or repeated, and with the very trials an uninterrupted run has (a property test: the
kill at an instant hypothesis draws); a journal with a line cut short or damaged anywhere is
repaired or refused with what to do; SQLite refuses several workers; the Dask backend runs on
a real local cluster."""

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState

from pstopt.studies import search
from pstopt.studies import storage as st
from pstopt.studies.study import STUDIES_DIR, load_study

SMALL = STUDIES_DIR / "small-pst.toml"


def snapshot(journal):
    study = optuna.load_study(
        study_name="small-pst:pst-oc-paper", storage=st.open_storage(str(journal))
    )
    trials = study.get_trials(deepcopy=True)
    finished = {
        t.number: (t.state, t.params, t.values, t.user_attrs.get("design"))
        for t in trials
        if t.state in (TrialState.COMPLETE, TrialState.PRUNED)
    }
    running = [t.number for t in trials if t.state == TrialState.RUNNING]
    return finished, running


def finished_count(journal):
    if not journal.exists():
        return 0
    try:
        return len(snapshot(journal)[0])
    except Exception:  # the study not created yet, or a line being written
        return 0


def run_cmd(out, trials=400):
    return [
        sys.executable,
        "-m",
        "pstopt.cli",
        "study",
        "run",
        str(SMALL),
        "--trials",
        str(trials),
        "--out",
        str(out),
        "--no-progress",
    ]


def test_sigkill_and_resume_loses_and_repeats_nothing(tmp_path):
    out = tmp_path / "res"
    journal = out / "study.journal"
    kept, opened = {}, 0
    for threshold in (40, 150):  # kill twice, at different points of the run
        proc = subprocess.Popen(run_cmd(out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.time() + 120
        while finished_count(journal) < threshold and time.time() < deadline:
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        finished, running = snapshot(journal)
        opened += len(running)
        assert len(finished) >= threshold and len(finished) < 400
        for number, record in kept.items():  # finished before: unchanged
            assert finished[number] == record
        kept = finished
    assert opened > 0  # the kills left asked-but-not-told trials behind
    r = subprocess.run(run_cmd(out), capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    finished, running = snapshot(journal)
    assert len(finished) == 400
    for number, record in kept.items():
        assert finished[number] == record
    params = [tuple(sorted(p.items())) for _, p, _, _ in finished.values()]
    assert len(set(params)) == len(params)  # no design told twice
    trials = pd.read_csv(out / "trials.csv")
    assert len(trials) == 400 and trials["trial"].is_unique
    # Trials left open by the kills were evaluated and told by the next run, not lost (only a
    # trial killed within microseconds of its creation, before it was marked, may stay open).
    assert len(running) <= 2


def test_a_cut_short_journal_line_is_repaired(tmp_path):
    spec = load_study(SMALL)
    journal = tmp_path / "study.journal"
    search.run_search(spec, str(journal), trials=32)
    with open(journal, "ab") as fh:
        fh.write(b'{"op_code": 5, "worker_id": "x", "trial_id": 3')  # no newline: cut short
    (tmp_path / "study.journal.lock").write_text("")
    os.utime(tmp_path / "study.journal.lock", (time.time() - 60, time.time() - 60))
    assert search.run_search(spec, str(journal), trials=48)["finished_now"] == 16
    assert journal.read_bytes().endswith(b"\n")
    assert len(search.trials_frame(spec, str(journal))) == 48


def test_dask_backend_on_a_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = load_study(SMALL)
    journal = tmp_path / "study.journal"
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        out = search.run_search(
            spec,
            str(journal),
            trials=64,
            workers=2,
            backend="dask",
            scheduler=cluster.scheduler_address,
        )
    frame = search.trials_frame(spec, str(journal))
    assert out["backend"] == "dask" and out["workers"] == 2
    assert len(frame) == 64 and frame["trial"].is_unique and frame["feasible"].any()


# --- a damaged journal ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def journal_64(tmp_path_factory):
    """A real journal of the small study, 64 trials (two batches), made once."""
    journal = tmp_path_factory.mktemp("journal") / "study.journal"
    search.run_search(load_study(SMALL), str(journal), trials=64)
    return journal


def _copy(journal, tmp_path):
    path = tmp_path / "study.journal"
    path.write_bytes(journal.read_bytes())
    return path


def _finished(journal):
    return snapshot(journal)[0]


def _line_of(lines, op_code, predicate=lambda op: True, after=0):
    import json

    return next(
        k
        for k, raw in enumerate(lines)
        if k >= after and json.loads(raw)["op_code"] == op_code and predicate(json.loads(raw))
    )


def test_a_garbage_line_in_the_middle_is_dropped_and_reported(journal_64, tmp_path):
    path = _copy(journal_64, tmp_path)
    before = _finished(path)
    lines = path.read_bytes().split(b"\n")[:-1]
    middle = len(lines) // 2
    lines.insert(middle, b'{"op_code": 8, "worker_id": garbage \x00\xff')
    path.write_bytes(b"\n".join(lines) + b"\n")
    damaged = path.read_bytes()
    spec = load_study(SMALL)
    summary = search.run_search(spec, str(path), trials=96)
    assert len(summary["repaired"]) == 1
    line = summary["repaired"][0]
    assert f"line {middle + 1}" in line and "dropped 1 damaged line" in line
    assert "no finished trial lost" in line
    backups = list(tmp_path.glob("study.journal.damaged-*"))
    assert len(backups) == 1 and backups[0].read_bytes() == damaged  # the original, kept
    after = _finished(path)
    assert len(after) == 96 and all(after[n] == rec for n, rec in before.items())


def test_a_damaged_record_of_a_finished_trial_is_evaluated_again(journal_64, tmp_path):
    """The line holding one trial's results (user attribute ``design``) is garbage: the trial
    is set back to running and evaluated again from its parameters, under its own number."""
    path = _copy(journal_64, tmp_path)
    before = _finished(path)
    lines = path.read_bytes().split(b"\n")[:-1]
    k = _line_of(lines, 8, lambda op: "design" in op["user_attr"], after=len(lines) // 2)
    import json

    victim = json.loads(lines[k])["trial_id"]
    lines[k] = lines[k][: len(lines[k]) // 2] + b"#garbage"
    path.write_bytes(b"\n".join(lines) + b"\n")
    summary = search.run_search(load_study(SMALL), str(path), trials=64)
    assert "1 finished trial(s)" in summary["repaired"][0]
    assert summary["stale_finished"] == 1 and summary["finished_now"] == 1
    after = _finished(path)
    assert len(after) == 64
    assert all(after[n] == rec for n, rec in before.items() if n != victim)
    # The same trial, the same parameters and results (evaluated in a batch of one instead of
    # 32, the sums agree to rounding).
    state, params, values, design = after[victim]
    assert (state, params) == before[victim][:2]
    assert values == pytest.approx(before[victim][2], rel=1e-12)
    old = before[victim][3]
    assert design.keys() == old.keys()
    for key, value in design.items():
        if isinstance(value, float) and isinstance(old[key], float):
            assert value == pytest.approx(old[key], rel=1e-12, abs=1e-12), key
        else:
            assert value == old[key], key


def test_a_damaged_trial_creation_is_refused_with_what_to_do(journal_64, tmp_path):
    path = _copy(journal_64, tmp_path)
    lines = path.read_bytes().split(b"\n")[:-1]
    k = _line_of(lines, 4, after=len(lines) // 2)
    lines[k] = b"not json at all"
    path.write_bytes(b"\n".join(lines) + b"\n")
    damaged = path.read_bytes()
    out = tmp_path
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pstopt.cli",
            "study",
            "run",
            str(SMALL),
            "--trials",
            "96",
            "--out",
            str(out),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1, r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in r.stderr
    assert err[0].startswith(f"error: {path}:{k + 1}: damaged line") and f"head -n {k}" in err[0]
    assert path.read_bytes() == damaged and not list(tmp_path.glob("study.journal.damaged-*"))


def test_the_command_line_reports_a_repaired_journal(journal_64, tmp_path):
    path = _copy(journal_64, tmp_path)
    with open(path, "ab") as fh:  # a write cut short, then another run's records after it
        fh.write(b'{"op_code":8,"worker_id":"x","trial_')
    with open(path, "ab") as fh:
        fh.write(journal_64.read_bytes().split(b"\n")[1] + b"\n")  # a study attribute again
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pstopt.cli",
            "study",
            "run",
            str(SMALL),
            "--trials",
            "64",
            "--out",
            str(tmp_path),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "repaired:" in r.stderr and "dropped 1 damaged line" in r.stderr
    assert len(pd.read_csv(tmp_path / "trials.csv")) == 64


def test_sqlite_refuses_several_workers(tmp_path):
    from pstopt.errors import InputError

    url = f"sqlite:///{tmp_path / 'study.db'}"
    with pytest.raises(InputError, match="SQLite storage takes one writer.*journal.*PostgreSQL"):
        search.run_search(load_study(SMALL), url, trials=64, workers=2)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pstopt.cli",
            "study",
            "run",
            str(SMALL),
            "--workers",
            "2",
            "--storage",
            url,
            "--out",
            str(tmp_path),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "study.db").exists()  # refused before anything was created


# --- property: killed at any instant, resumed, the same trials ------------------------------------

RESUME_TOTAL = 96  # three batches of 32


def _trial_sequence(journal):
    """The finished trials in the order they were numbered: (state, params, values)."""
    return [
        (state, params, values)
        for _, (state, params, values, _) in sorted(snapshot(journal)[0].items())
    ]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The trials of an uninterrupted run, and the size its journal reached."""
    out = tmp_path_factory.mktemp("uninterrupted")
    r = subprocess.run(run_cmd(out, RESUME_TOTAL), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return _trial_sequence(out / "study.journal"), (out / "study.journal").stat().st_size


def test_a_study_killed_at_a_random_instant_resumes_to_the_same_trials(uninterrupted):
    """The instant is drawn as a point of the search's progress, the size the journal has
    reached (the search's seconds vary with the machine's load, and imports take most of a
    short run): anywhere in asking, evaluating or telling a batch, or in writing a record."""
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import strategies as hs

    reference, size = uninterrupted
    assert len(reference) == RESUME_TOTAL

    @settings(
        max_examples=4,
        deadline=None,
        database=None,  # no shrinking: a run is seconds
        phases=[Phase.explicit, Phase.generate],
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(at=hs.integers(min_value=1, max_value=size))
    def killed_and_resumed(at):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp)
            journal = out / "study.journal"
            proc = subprocess.Popen(
                run_cmd(out, RESUME_TOTAL), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
            )
            while proc.poll() is None and (not journal.exists() or journal.stat().st_size < at):
                time.sleep(0.0005)
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            r = subprocess.run(run_cmd(out, RESUME_TOTAL), capture_output=True, text=True)
            assert r.returncode == 0, r.stderr
            resumed = _trial_sequence(journal)
            assert len(resumed) == RESUME_TOTAL
            for (state, params, values), (s0, p0, v0) in zip(resumed, reference):
                assert (state, params) == (s0, p0)
                # a batch killed while being told is finished by the next run, its sums in a
                # smaller batch: equal to rounding
                assert values == (v0 if v0 is None else pytest.approx(v0, rel=1e-12))

    killed_and_resumed()


# --- a damaged results table ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def results_64(tmp_path_factory):
    """A real results folder of the small study (64 trials) and its tables as read intact."""
    from pstopt.studies.results import read_results

    out = tmp_path_factory.mktemp("results")
    r = subprocess.run(run_cmd(out, 64), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    _, trials, pareto, meta = read_results(out)
    assert len(trials) == 64 and "rebuilt" not in meta
    return out, trials, pareto


def _cut_mid_row(text):
    return text[: text.index("\n", len(text) // 2) + 40]


def _cut_at_a_row(text):
    return "\n".join(text.split("\n")[:30]) + "\n"


def _drop_column(text):
    return "\n".join(",".join(line.split(",")[:25]) for line in text.split("\n"))


def _nan_objective(text):
    lines = text.split("\n")
    header = lines[1 - 1].split(",")
    k = header.index("engine_energy_kj")
    row = lines[5].split(",")
    row[k] = "nan"
    lines[5] = ",".join(row)
    return "\n".join(lines)


def _text_in_a_number(text):
    lines = text.split("\n")
    k = lines[0].split(",").index("cost")
    row = lines[7].split(",")
    row[k] = "3,1"  # one field too many
    lines[7] = ",".join(row)
    return "\n".join(lines)


DAMAGE = {  # damage -> (line, text) of the first problem
    "cut mid-row": (_cut_mid_row, None, "last line cut short"),
    "cut at a row": (_cut_at_a_row, None, "29 rows, run.json says 64"),
    "missing columns": (_drop_column, 1, "missing column(s) fuel_l, cost"),
    "NaN objective": (_nan_objective, 6, "engine_energy_kj: empty or NaN in a simulated"),
    "a field too many": (_text_in_a_number, 8, "43 fields, the header has 42"),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_trials_table_is_refused_with_its_line(results_64, tmp_path, damage):
    from pstopt.errors import InputError
    from pstopt.studies.results import read_results

    src, _, _ = results_64
    cut, line, what = DAMAGE[damage]
    for name in ("study.toml", "run.json", "pareto.csv"):
        (tmp_path / name).write_bytes((src / name).read_bytes())
    import json

    meta = json.loads((tmp_path / "run.json").read_text())
    meta["storage"] = str(tmp_path / "elsewhere" / "study.journal")  # no store to read
    (tmp_path / "run.json").write_text(json.dumps(meta))
    (tmp_path / "trials.csv").write_text(cut((src / "trials.csv").read_text()))
    with pytest.raises(InputError) as e:
        read_results(tmp_path)
    first = e.value.problems[0]
    assert first.file == str(tmp_path / "trials.csv") and what in str(first), str(e.value)
    if line is not None:
        assert first.line == line
    if damage == "cut mid-row":
        assert first.line == (tmp_path / "trials.csv").read_text().count("\n") + 1
    assert "no study store here" in str(e.value.problems[-1])


@pytest.mark.parametrize("damage", [*DAMAGE, "missing"])
def test_a_damaged_trials_table_is_rebuilt_from_the_store(results_64, tmp_path, damage):
    from pstopt.studies.results import read_results

    src, trials, pareto = results_64
    for name in ("study.toml", "run.json", "pareto.csv", "study.journal"):
        (tmp_path / name).write_bytes((src / name).read_bytes())
    if damage != "missing":
        (tmp_path / "trials.csv").write_text(DAMAGE[damage][0]((src / "trials.csv").read_text()))
    _, rebuilt, front, meta = read_results(tmp_path)
    assert len(meta["rebuilt"]) == 1
    assert f"rebuilt from {tmp_path / 'study.journal'} (64 rows)" in meta["rebuilt"][0]
    pd.testing.assert_frame_equal(rebuilt, trials)
    pd.testing.assert_frame_equal(front, pareto)


def test_a_damaged_pareto_table_is_noted_and_recomputed(results_64, tmp_path):
    from pstopt.studies.results import read_results

    src, trials, pareto = results_64
    for name in ("study.toml", "run.json", "trials.csv"):
        (tmp_path / name).write_bytes((src / name).read_bytes())
    (tmp_path / "pareto.csv").write_text((src / "pareto.csv").read_text()[:-30])
    _, again, front, meta = read_results(tmp_path)
    assert "pareto.csv" in meta["rebuilt"][0] and "recomputed from trials.csv" in meta["rebuilt"][0]
    pd.testing.assert_frame_equal(front, pareto)


def test_pstopt_report_on_a_cut_table_exits_1_naming_file_and_line(results_64, tmp_path):
    src, _, _ = results_64
    for name in ("study.toml", "run.json"):
        (tmp_path / name).write_bytes((src / name).read_bytes())
    import json

    meta = json.loads((tmp_path / "run.json").read_text())
    meta["storage"] = str(tmp_path / "gone.journal")
    (tmp_path / "run.json").write_text(json.dumps(meta))
    text = _cut_mid_row((src / "trials.csv").read_text())
    (tmp_path / "trials.csv").write_text(text)
    r = subprocess.run(
        [sys.executable, "-m", "pstopt.cli", "report", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.startswith(f"error: {tmp_path / 'trials.csv'}:{text.count(chr(10)) + 1}: ")
    assert not (tmp_path / "report" / "index.html").exists()


# --- trials.parquet: the table read first, damaged ones rebuilt or refused ------------------------


def _folder_with(src, tmp_path, names, *, store=True):
    for name in names:
        (tmp_path / name).write_bytes((src / name).read_bytes())
    if not store:
        import json

        meta = json.loads((tmp_path / "run.json").read_text())
        meta["storage"] = str(tmp_path / "elsewhere" / "study.journal")  # no store to read
        (tmp_path / "run.json").write_text(json.dumps(meta))


def _rewrite_parquet(path, change):
    import pyarrow.parquet as pq

    frame = pq.read_table(path).to_pandas()
    frame = change(frame)
    import pyarrow as pa

    pq.write_table(pa.Table.from_pandas(frame, preserve_index=False), path)


def _nan_objective_frame(frame):
    frame.loc[5, "engine_energy_kj"] = float("nan")
    return frame


PARQUET_DAMAGE = {  # damage -> (how, what the first problem says)
    "cut short": (
        lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]),
        "not a readable Parquet file",
    ),
    "overwritten": (
        lambda p: p.write_bytes(b"\0" * 200 + p.read_bytes()[200:-100] + b"\0" * 100),
        "not a readable Parquet file",
    ),
    "missing column": (
        lambda p: _rewrite_parquet(p, lambda f: f.drop(columns=["cost"])),
        "missing column(s) cost",
    ),
    "rows dropped": (
        lambda p: _rewrite_parquet(p, lambda f: f.iloc[:30]),
        "30 rows, run.json says 64",
    ),
    "NaN objective": (
        lambda p: _rewrite_parquet(p, _nan_objective_frame),
        "engine_energy_kj: row 6: empty or NaN in a simulated",
    ),
    "repeated trial": (
        lambda p: _rewrite_parquet(
            p, lambda f: pd.concat([f.iloc[:63], f.iloc[:1]], ignore_index=True)
        ),
        "trial: row 64: repeated",
    ),
}


def test_the_parquet_table_is_written_and_read_first(results_64):
    from pstopt.studies.results import read_results

    src, trials, _ = results_64
    assert (src / "trials.parquet").exists() and (src / "trials.csv").exists()
    import json

    assert json.loads((src / "run.json").read_text())["tables"] == ["trials.parquet", "trials.csv"]
    # the CSV reads to the very same frame (shortest round-trip numbers, the stored types)
    import shutil

    only_csv = src.parent / "only-csv"
    shutil.copytree(src, only_csv)
    (only_csv / "trials.parquet").unlink()
    _, from_csv, _, meta = read_results(only_csv)
    assert "rebuilt" not in meta
    pd.testing.assert_frame_equal(from_csv, trials, check_exact=True)


@pytest.mark.parametrize("damage", list(PARQUET_DAMAGE))
def test_a_damaged_parquet_table_is_refused_naming_the_file(results_64, tmp_path, damage):
    from pstopt.errors import InputError
    from pstopt.studies.results import read_results

    src, _, _ = results_64
    _folder_with(
        src, tmp_path, ("study.toml", "run.json", "pareto.csv", "trials.parquet"), store=False
    )
    how, what = PARQUET_DAMAGE[damage]
    how(tmp_path / "trials.parquet")
    with pytest.raises(InputError) as e:
        read_results(tmp_path)
    first = e.value.problems[0]
    assert first.file == str(tmp_path / "trials.parquet") and what in str(first), str(e.value)
    assert "no study store here" in str(e.value.problems[-1])


@pytest.mark.parametrize("damage", ["cut short", "NaN objective", "missing"])
def test_a_damaged_parquet_table_is_rebuilt_from_the_store_or_read_from_the_csv(
    results_64, tmp_path, damage
):
    from pstopt.studies.results import read_results

    src, trials, pareto = results_64
    _folder_with(
        src, tmp_path, ("study.toml", "run.json", "pareto.csv", "study.journal", "trials.parquet")
    )
    if damage == "missing":
        (tmp_path / "trials.parquet").unlink()
    else:
        PARQUET_DAMAGE[damage][0](tmp_path / "trials.parquet")
    _, rebuilt, front, meta = read_results(tmp_path)
    if damage != "missing":
        assert f"rebuilt from {tmp_path / 'study.journal'} (64 rows)" in meta["rebuilt"][0]
    pd.testing.assert_frame_equal(rebuilt, trials, check_exact=True)
    pd.testing.assert_frame_equal(front, pareto)
    # no store, a whole trials.csv beside: read instead, and said so
    (tmp_path / "study.journal").unlink()
    _folder_with(src, tmp_path, ("trials.csv", "run.json"), store=False)
    if damage == "missing":
        return  # trials.csv alone: an ordinary folder, nothing to say
    _, from_csv, _, meta = read_results(tmp_path)
    assert f"read {tmp_path / 'trials.csv'} instead (64 rows" in meta["rebuilt"][0]
    pd.testing.assert_frame_equal(from_csv, trials, check_exact=True)


def test_pstopt_report_on_a_cut_parquet_table_exits_1_in_one_line(results_64, tmp_path):
    src, _, _ = results_64
    _folder_with(src, tmp_path, ("study.toml", "run.json", "trials.parquet"), store=False)
    PARQUET_DAMAGE["cut short"][0](tmp_path / "trials.parquet")
    r = subprocess.run(
        [sys.executable, "-m", "pstopt.cli", "report", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {tmp_path / 'trials.parquet'}: ")
    assert "no study store here" in lines[0]


OLD_COLUMNS = ["sun_teeth_2", "planet_teeth_2", "ring_teeth_2"]  # not in tables before them


@pytest.mark.parametrize(
    "tables", [("trials.parquet", "trials.csv"), ("trials.csv",), ("trials.parquet",)]
)
def test_a_results_folder_without_the_second_planetary_teeth_reads(results_64, tmp_path, tables):
    """A results folder written before the second planetary's teeth were stored (its tables
    without sun_teeth_2, planet_teeth_2, ring_teeth_2) reads without a problem or a rebuild,
    to the same frame as today's (the columns NaN, in their place: the small study has no
    second planetary); a table missing a column that is not optional is still refused."""
    import csv as csv_module
    import io

    from pstopt.errors import InputError
    from pstopt.studies.results import read_results

    src, trials, pareto = results_64
    assert trials[OLD_COLUMNS].isna().all().all()
    _folder_with(src, tmp_path, ("study.toml", "run.json", *tables), store=False)

    def drop_from_csv(path, columns):
        rows = list(csv_module.reader(io.StringIO(path.read_text())))
        keep = [k for k, c in enumerate(rows[0]) if c not in columns]
        out = io.StringIO()
        csv_module.writer(out, lineterminator="\n").writerows([[r[k] for k in keep] for r in rows])
        path.write_text(out.getvalue())

    for name in tables:
        if name.endswith(".parquet"):
            _rewrite_parquet(tmp_path / name, lambda f: f.drop(columns=OLD_COLUMNS))
        else:
            drop_from_csv(tmp_path / name, OLD_COLUMNS)
    (tmp_path / "pareto.csv").write_text((src / "pareto.csv").read_text())
    drop_from_csv(tmp_path / "pareto.csv", OLD_COLUMNS)
    header = (tmp_path / tables[-1]).read_bytes()[:4000] if tables[-1].endswith(".csv") else b""
    assert b"sun_teeth_2" not in header
    _, old, front, meta = read_results(tmp_path)
    assert "rebuilt" not in meta
    pd.testing.assert_frame_equal(old, trials, check_exact=True)
    pd.testing.assert_frame_equal(front, pareto)
    # only the optional columns may be missing
    for name in tables:
        if name.endswith(".parquet"):
            _rewrite_parquet(tmp_path / name, lambda f: f.drop(columns=["ring_teeth"]))
        else:
            drop_from_csv(tmp_path / name, ["ring_teeth"])
    with pytest.raises(InputError) as e:
        read_results(tmp_path)
    assert "missing column(s) ring_teeth" in str(e.value.problems[0])
    assert "teeth_2" not in str(e.value.problems[0])


def test_the_grid_is_written_by_chunk_with_the_front_of_the_whole(tmp_path, monkeypatch):
    """Streamed in chunks of 700 rows: the Parquet file holds every row of the in-memory grid,
    the front kept chunk by chunk is the whole table's, and trials.csv is written while the
    table is small (here: up to 5000 rows), never beyond; a CSV of an earlier, smaller table
    does not stay beside the new one."""
    import pyarrow.parquet as pq

    from pstopt.studies import results
    from pstopt.studies.grid import run_grid, write_grid
    from pstopt.studies.search import STORED_COLUMNS
    from pstopt.studies.space import Space

    spec = load_study(SMALL)
    space = Space.build(spec)
    whole, counts = run_grid(space, backend="numpy")
    paths, streamed, front = write_grid(space, tmp_path / "g", chunk=700, backend="numpy", csv=True)
    table = results.frame_as_stored(whole[["grid_point", *STORED_COLUMNS]])
    assert pq.ParquetFile(paths["trials"]).num_row_groups == -(-8000 // 700)
    _, read, pareto, meta = results.read_results(tmp_path / "g")
    pd.testing.assert_frame_equal(read, table, check_exact=True)
    pd.testing.assert_frame_equal(front, results.pareto_front(table, spec.objective_columns))
    pd.testing.assert_frame_equal(pareto, front)
    assert streamed["evaluations"] == counts["evaluations"] == meta["rows"] == 8000
    assert (tmp_path / "g" / "trials.csv").exists()
    monkeypatch.setattr(results, "CSV_MAX_ROWS", 5000)
    write_grid(space, tmp_path / "g", chunk=700, backend="numpy")
    assert not (tmp_path / "g" / "trials.csv").exists()
    assert not list((tmp_path / "g").glob("*.tmp"))
    assert results.read_results(tmp_path / "g")[3]["tables"] == ["trials.parquet"]
    write_grid(space, tmp_path / "g2", chunk=700, backend="numpy", csv=False)
    assert not (tmp_path / "g2" / "trials.csv").exists()


@pytest.mark.parametrize(
    "meta, says",
    [
        ("[1, 2]", "run.json:1: must be a JSON object (found 'list')"),
        ('{"study_dir": 5}', "run.json: study_dir: must be text (found 5)"),
        ('{"rows": "64"}', "run.json: rows: must be a whole number (found '64')"),
        ('{"rows": 64', "run.json:1: not valid JSON"),
        (b"\xff\xfe{}", "run.json: not UTF-8 text"),
    ],
)
def test_a_damaged_run_json_is_one_line(results_64, tmp_path, meta, says):
    """run.json is read before anything is reported from a results folder: not an object, a
    field of the wrong type, not JSON, not text: one problem naming the file, no traceback."""
    from pstopt.errors import InputError
    from pstopt.studies.results import read_results

    src, _, _ = results_64
    for name in ("study.toml", "trials.parquet", "trials.csv", "pareto.csv"):
        if (src / name).exists():
            (tmp_path / name).write_bytes((src / name).read_bytes())
    raw = meta if isinstance(meta, bytes) else meta.encode()
    (tmp_path / "run.json").write_bytes(raw)
    with pytest.raises(InputError) as e:
        read_results(tmp_path)
    assert says in str(e.value.problems[0]), str(e.value)


def test_run_json_names_the_store_from_any_folder(results_64):
    """run.json names the study's journal by its absolute path, so that a report run from
    another folder rebuilds a damaged table from that study's own store."""
    import json

    src, _, _ = results_64
    meta = json.loads((src / "run.json").read_text())
    assert Path(meta["storage"]).is_absolute() and Path(meta["storage"]).exists()


# --- the two-level search: killed at any instant, resumed, the same cell visits -------------------


def _two_level_study(folder):
    path = folder / "small-de.toml"
    path.write_text(
        SMALL.read_text()
        .replace('name = "small-pst"', 'name = "small-de"')
        .replace('sampler = "tpe"', 'sampler = "tpe"\ninner = "de"\ninner_generations = 6')
        .replace("trials = 400", "trials = 12")
        .replace("batch = 32", "batch = 4")
    )
    return path


def _visits(journal):
    """The finished cell visits in trial order: (state, params, values, inner seed, designs)."""
    study = optuna.load_study(
        study_name="small-de:pst-oc-paper", storage=st.open_storage(str(journal))
    )
    return [
        (
            t.state,
            t.params,
            t.values,
            t.user_attrs.get(search.SEED_ATTR),
            search.decode_population(t.user_attrs[search.POPULATION_ATTR]),
        )
        for t in sorted(study.get_trials(deepcopy=True), key=lambda t: t.number)
        if t.state in (TrialState.COMPLETE, TrialState.PRUNED)
    ]


def test_a_two_level_study_killed_anywhere_resumes_to_the_same_visits(tmp_path):
    """Killed (SIGKILL) at two points of its journal's growth, while cells are asked,
    searched or told, the resumed study holds the very visits, seeds and populations of an
    uninterrupted one; the results folder's designs.parquet holds every design of them."""
    import numpy as np

    study = _two_level_study(tmp_path)
    ref_out = tmp_path / "ref"

    def cmd(out):
        return [
            sys.executable,
            "-m",
            "pstopt.cli",
            "study",
            "run",
            str(study),
            "--out",
            str(out),
            "--no-progress",
        ]

    r = subprocess.run(cmd(ref_out), capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    reference = _visits(ref_out / "study.journal")
    size = (ref_out / "study.journal").stat().st_size
    assert len(reference) == 12
    designs = pd.read_parquet(ref_out / "designs.parquet")
    assert len(designs) == sum(len(v[4]["fitness"]) for v in reference)
    for k, share in enumerate((0.3, 0.7)):
        out = tmp_path / f"killed-{k}"
        journal = out / "study.journal"
        proc = subprocess.Popen(cmd(out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while proc.poll() is None and (
            not journal.exists() or journal.stat().st_size < share * size
        ):
            time.sleep(0.0005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        r = subprocess.run(cmd(out), capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        resumed = _visits(journal)
        assert len(resumed) == len(reference)
        for (state, params, values, seed, pop), (s0, p0, v0, seed0, pop0) in zip(
            resumed, reference
        ):
            assert (state, params, seed) == (s0, p0, seed0)
            assert values == (v0 if v0 is None else pytest.approx(v0, rel=1e-12))
            assert pop.keys() == pop0.keys()
            for key in pop:
                np.testing.assert_allclose(pop[key], pop0[key], rtol=1e-12)
