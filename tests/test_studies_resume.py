"""A study killed at any moment (SIGKILL, no clean-up) and run again resumes with no finished
trial lost or repeated; the journal's cut-short last line is repaired; the Dask backend runs
on a real local cluster."""

import os
import signal
import subprocess
import sys
import time

import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState

from pstopt.studies import search
from pstopt.studies import storage as st
from pstopt.studies.study import STUDIES_DIR, load_study

SMALL = STUDIES_DIR / "small-pst.toml"


def snapshot(journal):
    study = optuna.load_study(study_name="small-pst:pst", storage=st.open_storage(str(journal)))
    trials = study.get_trials(deepcopy=True)
    finished = {t.number: (t.state, t.params, t.values, t.user_attrs.get("design"))
                for t in trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED)}
    running = [t.number for t in trials if t.state == TrialState.RUNNING]
    return finished, running


def finished_count(journal):
    if not journal.exists():
        return 0
    try:
        return len(snapshot(journal)[0])
    except Exception:  # the study not created yet, or a line being written
        return 0


def run_cmd(out):
    return [sys.executable, "-m", "pstopt.cli", "study", "run", str(SMALL), "--trials", "400",
            "--out", str(out), "--no-progress"]


def test_sigkill_and_resume_loses_and_repeats_nothing(tmp_path):
    out = tmp_path / "res"
    journal = out / "study.journal"
    kept, opened = {}, 0
    for threshold in (40, 150):        # kill twice, at different points of the run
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
        for number, record in kept.items():           # finished before: unchanged
            assert finished[number] == record
        kept = finished
    assert opened > 0          # the kills left asked-but-not-told trials behind
    r = subprocess.run(run_cmd(out), capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    finished, running = snapshot(journal)
    assert len(finished) == 400
    for number, record in kept.items():
        assert finished[number] == record
    params = [tuple(sorted(p.items())) for _, p, _, _ in finished.values()]
    assert len(set(params)) == len(params)                # no design told twice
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
        fh.write(b'{"op_code": 5, "worker_id": "x", "trial_id": 3')   # no newline: cut short
    (tmp_path / "study.journal.lock").write_text("")
    os.utime(tmp_path / "study.journal.lock", (time.time() - 60, time.time() - 60))
    assert search.run_search(spec, str(journal), trials=48)["finished_now"] == 16
    assert journal.read_bytes().endswith(b"\n")
    assert len(search.trials_frame(spec, str(journal))) == 48


def test_dask_backend_on_a_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = load_study(SMALL)
    journal = tmp_path / "study.journal"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        out = search.run_search(spec, str(journal), trials=64, workers=2, backend="dask",
                                scheduler=cluster.scheduler_address)
    frame = search.trials_frame(spec, str(journal))
    assert out["backend"] == "dask" and out["workers"] == 2
    assert len(frame) == 64 and frame["trial"].is_unique and frame["feasible"].any()
