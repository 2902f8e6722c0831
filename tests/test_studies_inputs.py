"""A store records the digest of each input's contents: resuming after the vehicle (or any
input) changed is refused naming the file, ``--rescore`` re-scores the finished trials on the
new inputs, and a store written before the digests resumes with a one-line notice."""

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
    (folder / "my-loader.toml").write_text(vehicle.replace("mass_kg = 10000.0",
                                                           f"mass_kg = {mass_kg}"))
    path = folder / "small-own.toml"
    path.write_text(SMALL.read_text().replace('name = "small-pst"', 'name = "small-own"')
                    .replace('vehicle = "paper-10t"', 'vehicle = "my-loader.toml"')
                    .replace("trials = 400", "trials = 8").replace("batch = 32", "batch = 4"))
    return path


def _set_mass(folder, mass_kg):
    path = folder / "my-loader.toml"
    path.write_text(path.read_text().replace("mass_kg = 10000.0", f"mass_kg = {mass_kg}"))


def test_the_inputs_are_every_file_the_study_reads():
    spec = load_study("paper-wheel-loader")
    from pstopt.catalog import load_catalog

    files = input_files(spec, load_catalog())
    names = {label: path.name for label, path in files.items()}
    assert names["engine jd-4045-90kw: jd-4045-90kw.csv"] == "jd-4045-90kw.csv"       # its curve
    assert "engine jd-4045-90kw: heywood-fc-ci119-scaled-90kw.csv" in names            # fuel map
    assert names["cycle paper-120s: paper-120s.segments.toml"] == "paper-120s.segments.toml"
    assert {"vehicle paper-10t", "architecture hst", "architecture pst-oc-paper",
            "loss model pourmovahed-1992", "planetary.toml", "control.toml"} <= set(names)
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
    assert len(search.trials_frame(spec, journal)) == 4          # nothing was added
    # the command line: exit 1, one line naming the file and both ways on
    cmd = [sys.executable, "-m", "pstopt.cli", "study", "run", str(study), "--out",
           str(tmp_path / "out"), "--no-progress", "--trials", "8"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 1 and "my-loader.toml" in r.stderr and "--rescore" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    # --rescore: the 4 finished trials scored on the heavier machine, then the study goes on
    out = search.run_search(spec, journal, trials=8, rescore_changed=True)
    assert out["rescored"] == 4 and out["trials"] == 8
    after = search.trials_frame(spec, journal)
    before = before.sort_values("trial").reset_index(drop=True)
    first = after.set_index("trial").loc[before["trial"]]
    for col in ("unit1", "unit2", "topology"):              # the same cells: the ratios are
        assert list(first[col]) == list(before[col])         # placed in the new norm intervals
    simulated = before["simulated"].to_numpy()
    heavier = first["wheel_energy_kj"].to_numpy()[simulated]
    assert (heavier > before["wheel_energy_kj"].to_numpy()[simulated] * 1.01).all()
    # each rescored trial as a fresh run on the heavier vehicle scores it
    fresh = search.score(search.build_space(spec), "pst-oc-paper",
                         [t.params for t in sorted(optuna.load_study(
                             study_name="small-own:pst-oc-paper",
                             storage=st.open_storage(journal)).get_trials(
                             states=(TrialState.COMPLETE, TrialState.PRUNED)),
                             key=lambda t: t.number)[:4]])
    for col in ("split_ratio_2", "planetary_ratio", "engine_energy_kj", "feasible"):
        pd.testing.assert_series_equal(fresh[col].reset_index(drop=True),
                                       first[col].reset_index(drop=True), check_names=False,
                                       check_dtype=False, rtol=1e-12)
    # the new digests are recorded: the same inputs resume without a word
    again = search.run_search(spec, journal, trials=8)
    assert again["finished_now"] == 0 and again["notices"] == []


def test_a_store_without_digests_resumes_with_a_notice_and_records_them(tmp_path):
    study = _study_with_own_vehicle(tmp_path)
    spec = load_study(study)
    journal = str(tmp_path / "study.journal")
    search.run_search(spec, journal, trials=4)
    storage = st.open_storage(journal)
    for s in optuna.get_all_study_summaries(storage):    # as a store written before digests
        storage.set_study_user_attr(s._study_id, st.INPUTS_ATTR, None)
    out = search.run_search(spec, journal, trials=4)
    assert len(out["notices"]) == 1 and "before it recorded" in out["notices"][0]
    assert optuna.load_study(study_name="small-own:pst-oc-paper", storage=st.open_storage(
        journal)).user_attrs[st.INPUTS_ATTR] == input_digests(spec)
    _set_mass(tmp_path, 11000.0)
    search._SPACES.clear()
    with pytest.raises(InputError, match="vehicle my-loader.toml"):
        search.run_search(load_study(study), journal, trials=8)
