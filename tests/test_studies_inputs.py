"""A store records the digest of each input's contents: resuming after the vehicle (or any
input) changed is refused naming the file, ``--rescore`` re-scores the finished trials on the
new inputs, and a store written before the digests resumes with a one-line notice."""

import json
import os
import subprocess
import sys

import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState

from pstopt.catalog import DEFAULT_CATALOG_DIR
from pstopt.errors import InputError
from pstopt.studies import search
from pstopt.studies import storage as st
from pstopt.studies.study import STUDIES_DIR, input_digests, input_files, load_study

SMALL = STUDIES_DIR / "small-pst.toml"


def _study_with_own_vehicle(folder, mass_kg=10000.0):
    """The small study (8 trials, batch 4) on a copy of the paper's vehicle beside it."""
    vehicle = (DEFAULT_CATALOG_DIR / "vehicles" / "paper-10t.toml").read_text()
    assert "mass_kg = 10000.0" in vehicle
    (folder / "my-loader.toml").write_text(
        vehicle.replace("mass_kg = 10000.0", f"mass_kg = {mass_kg}")
    )
    path = folder / "small-own.toml"
    path.write_text(
        SMALL.read_text()
        .replace('name = "small-pst"', 'name = "small-own"')
        .replace('vehicle = "paper-10t"', 'vehicle = "my-loader.toml"')
        .replace("trials = 400", "trials = 8")
        .replace("batch = 32", "batch = 4")
    )
    return path


def _set_mass(folder, mass_kg):
    path = folder / "my-loader.toml"
    path.write_text(path.read_text().replace("mass_kg = 10000.0", f"mass_kg = {mass_kg}"))


def test_the_inputs_are_every_file_the_study_reads():
    spec = load_study("paper-wheel-loader")
    from pstopt.catalog import load_catalog

    files = input_files(spec, load_catalog())
    names = {label: path.name for label, path in files.items()}
    assert names["engine jd-4045-90kw: jd-4045-90kw.csv"] == "jd-4045-90kw.csv"  # its curve
    assert "engine jd-4045-90kw: heywood-fc-ci119-scaled-90kw.csv" in names  # fuel map
    assert names["cycle paper-120s: paper-120s.segments.toml"] == "paper-120s.segments.toml"
    assert {
        "vehicle paper-10t",
        "architecture hst",
        "architecture pst-oc-paper",
        "loss model pourmovahed-1992",
        "planetary.toml",
        "control.toml",
    } <= set(names)
    digests = input_digests(spec)
    assert set(digests) == set(files) | {"units.csv rows"}


def test_a_changed_vehicle_is_refused_naming_it_and_rescore_goes_on(tmp_path):
    study = _study_with_own_vehicle(tmp_path)
    spec = load_study(study)
    journal = str(tmp_path / "out" / "study.journal")
    search.run_search(spec, journal, trials=4)
    before = search.trials_frame(spec, journal)
    _set_mass(tmp_path, 11000.0)
    spec = load_study(study)
    search._SPACES.clear()
    with pytest.raises(InputError, match=r"vehicle my-loader.toml.*--out DIR.*--rescore"):
        search.run_search(spec, journal, trials=8)
    assert len(search.trials_frame(spec, journal)) == 4  # nothing was added
    # the command line: exit 1, one line naming the file and both ways on
    cmd = [
        sys.executable,
        "-m",
        "pstopt.cli",
        "study",
        "run",
        str(study),
        "--out",
        str(tmp_path / "out"),
        "--no-progress",
        "--trials",
        "8",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 1 and "my-loader.toml" in r.stderr and "--rescore" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    # --rescore: the 4 finished trials scored on the heavier machine, then the study goes on
    out = search.run_search(spec, journal, trials=8, rescore_changed=True)
    assert out["rescored"] == 4 and out["trials"] == 8
    after = search.trials_frame(spec, journal)
    before = before.sort_values("trial").reset_index(drop=True)
    first = after.set_index("trial").loc[before["trial"]]
    for col in ("unit1", "unit2", "topology"):  # the same cells: the ratios are
        assert list(first[col]) == list(before[col])  # placed in the new norm intervals
    simulated = before["simulated"].to_numpy()
    heavier = first["wheel_energy_kj"].to_numpy()[simulated]
    assert (heavier > before["wheel_energy_kj"].to_numpy()[simulated] * 1.01).all()
    # each rescored trial as a fresh run on the heavier vehicle scores it
    fresh = search.score(
        search.build_space(spec),
        "pst-oc-paper",
        [
            t.params
            for t in sorted(
                optuna.load_study(
                    study_name="small-own:pst-oc-paper", storage=st.open_storage(journal)
                ).get_trials(states=(TrialState.COMPLETE, TrialState.PRUNED)),
                key=lambda t: t.number,
            )[:4]
        ],
    )
    for col in ("split_ratio_2", "planetary_ratio", "engine_energy_kj", "feasible"):
        pd.testing.assert_series_equal(
            fresh[col].reset_index(drop=True),
            first[col].reset_index(drop=True),
            check_names=False,
            check_dtype=False,
            rtol=1e-12,
        )
    # the new digests are recorded: the same inputs resume without a word
    again = search.run_search(spec, journal, trials=8)
    assert again["finished_now"] == 0 and again["notices"] == []


def test_a_store_without_digests_resumes_with_a_notice_and_records_them(tmp_path):
    study = _study_with_own_vehicle(tmp_path)
    spec = load_study(study)
    journal = str(tmp_path / "study.journal")
    search.run_search(spec, journal, trials=4)
    storage = st.open_storage(journal)
    for s in optuna.get_all_study_summaries(storage):  # as a store written before digests
        storage.set_study_user_attr(s._study_id, st.INPUTS_ATTR, None)
    out = search.run_search(spec, journal, trials=4)
    assert len(out["notices"]) == 1 and "before it recorded" in out["notices"][0]
    assert optuna.load_study(
        study_name="small-own:pst-oc-paper", storage=st.open_storage(journal)
    ).user_attrs[st.INPUTS_ATTR] == input_digests(spec)
    _set_mass(tmp_path, 11000.0)
    search._SPACES.clear()
    with pytest.raises(InputError, match="vehicle my-loader.toml"):
        search.run_search(load_study(study), journal, trials=8)


# --- results folders: a format version, and a write order a SIGKILL cannot mix ------------------

WRITER = """
import pickle, sys
from pathlib import Path
from pstopt.studies import results
from pstopt.studies.study import load_study
spec = load_study(sys.argv[1])
frame, meta, designs = pickle.loads(Path(sys.argv[3]).read_bytes())
results.write_results(Path(sys.argv[2]), spec, frame, meta, extra={"designs.parquet": designs})
"""


def _tables(folder):
    from pstopt.studies import results

    spec, trials, pareto, meta = results.read_results(folder)
    run_json, files = results.committed(folder)
    designs = pd.read_parquet(files["designs.parquet"])
    return trials, pareto, meta["run_id"], designs


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """A small study's results at 4 trials (the old run) and 8 trials without trials.csv (the
    new), with a designs table each."""
    folder = tmp_path_factory.mktemp("runs")
    study = _study_with_own_vehicle(folder)
    spec = load_study(study)
    journal = str(folder / "study.journal")
    runs = []
    for k, trials in enumerate((4, 8)):
        search.run_search(spec, journal, trials=trials)
        frame = search.trials_frame(spec, journal)
        designs = frame[["trial", "unit1"]].assign(run=k)
        runs.append((frame, {"mode": "search", "run_id": k}, designs))
    return study, runs


def test_a_sigkill_after_any_file_operation_leaves_the_old_run_or_the_new(two_runs, tmp_path):
    import pickle
    import shutil

    from pstopt.studies import results

    study, (old, new) = two_runs
    base = tmp_path / "old"
    results.write_results(
        base, load_study(study), old[0], old[1], extra={"designs.parquet": old[2]}
    )
    payload = tmp_path / "new.pickle"
    payload.write_bytes(pickle.dumps(new))
    expect = {}
    for name, run in (("old", old), ("new", new)):
        folder = tmp_path / f"whole-{name}"
        shutil.copytree(base, folder)
        if name == "new":
            r = subprocess.run(
                [sys.executable, "-c", WRITER, str(study), str(folder), str(payload)],
                capture_output=True,
                text=True,
            )
            assert r.returncode == 0, r.stderr
        expect[name] = _tables(folder)
    assert len(expect["old"][0]) == 4 and len(expect["new"][0]) == 8
    seen = set()
    for k in range(1, 30):
        folder = tmp_path / f"killed-{k}"
        shutil.copytree(base, folder)
        r = subprocess.run(
            [sys.executable, "-c", WRITER, str(study), str(folder), str(payload)],
            capture_output=True,
            text=True,
            env={**os.environ, results.KILL_AFTER_ENV: str(k)},
        )
        if r.returncode == 0:  # k is beyond the writer's last file operation
            break
        assert r.returncode == -9, r.stderr
        trials, pareto, run_id, designs = _tables(folder)
        name = ("old", "new")[run_id]
        seen.add(name)
        want = expect[name]
        pd.testing.assert_frame_equal(trials, want[0])
        pd.testing.assert_frame_equal(pareto, want[1])
        pd.testing.assert_frame_equal(designs, want[3])
        # the next writer finishes a committed generation: the folder then holds it in place
        results.settle(folder)
        assert not (folder / results.PENDING).exists()
        pd.testing.assert_frame_equal(_tables(folder)[0], want[0])
        assert not list(folder.glob("*.new"))
    assert k > 8 and seen == {"old", "new"}


def test_readers_check_the_results_format_first(two_runs, tmp_path):
    from pstopt.studies import results

    study, (old, _) = two_runs
    folder = tmp_path / "r"
    results.write_results(folder, load_study(study), old[0], old[1])
    meta = json.loads((folder / "run.json").read_text())
    assert meta["format"] == results.RESULTS_FORMAT
    # an older folder (no format): read as it is, and said so
    (folder / "run.json").write_text(json.dumps({k: v for k, v in meta.items() if k != "format"}))
    _, trials, _, read = results.read_results(folder)
    assert len(trials) == 4 and "read as it is" in read["format_note"]
    # a newer one with no store to rebuild from: refused, saying what to do
    (folder / "run.json").write_text(json.dumps({**meta, "format": results.RESULTS_FORMAT + 1}))
    with pytest.raises(InputError, match="newer than this pstopt reads.*upgrade pstopt"):
        results.read_results(folder)
    # ... with the study's store here: rebuilt from it
    shutil_copy = __import__("shutil").copy
    shutil_copy(study.parent / "study.journal", folder / "study.journal")
    _, trials, _, read = results.read_results(folder)
    assert len(trials) == 8 and "rebuilt from" in read["rebuilt"][0]
