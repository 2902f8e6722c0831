"""Study files name vehicles, engines and cycles by catalogue name or by a path relative to the
study file's own folder, wherever the command is run from."""

import os
import shutil
import subprocess
import sys

from pstopt.catalog import DEFAULT_CATALOG_DIR
from pstopt.studies.space import Space
from pstopt.studies.study import STUDIES_DIR, load_study

SMALL = STUDIES_DIR / "small-pst.toml"


def test_relative_paths_are_taken_from_the_study_folder(tmp_path, monkeypatch):
    folder = tmp_path / "project" / "studies"
    (folder / "data").mkdir(parents=True)
    shutil.copy(
        DEFAULT_CATALOG_DIR / "cycles" / "short-loading-40s.csv", folder / "data" / "mine.csv"
    )
    shutil.copy(DEFAULT_CATALOG_DIR / "vehicles" / "paper-10t.toml", folder / "data" / "truck.toml")
    text = SMALL.read_text().replace("paper-120s = 1.0", '"data/mine.csv" = 1.0')
    text = text.replace('vehicle = "paper-10t"', 'vehicle = "data/truck.toml"')
    assert '"data/mine.csv"' in text and "data/truck.toml" in text
    (folder / "s.toml").write_text(text)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    space = Space.build(load_study(folder / "s.toml"))
    assert space.scenarios[0][0] == "data/mine.csv"
    assert space.scenarios[0][2].load.time_s[-1] < 41  # short-loading-40s, not paper-120s
    r = subprocess.run(
        [sys.executable, "-m", "pstopt.cli", "study", "check", str(folder / "s.toml")],
        capture_output=True,
        text=True,
        check=False,
        cwd=elsewhere,
        env={**os.environ, "COLUMNS": "200"},
    )
    assert r.returncode == 0, r.stderr


def test_a_missing_relative_file_is_named_at_its_line(tmp_path):
    text = SMALL.read_text().replace("paper-120s = 1.0", '"data/none.csv" = 1.0')
    (tmp_path / "s.toml").write_text(text)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if "data/none.csv" in t)
    r = subprocess.run(
        [sys.executable, "-m", "pstopt.cli", "study", "check", str(tmp_path / "s.toml")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert f"s.toml:{line}: cycles.data/none.csv: file not found" in r.stderr, r.stderr


def test_mechanical_point_without_the_norms_is_refused_at_its_line(tmp_path):
    """Eq. (7) bounds i_o inside the norms' intervals: without "norms" it would be ignored."""
    from pstopt.errors import InputError
    import pytest

    objectives = 'objectives = ["engine_energy", "cost"]'
    text = SMALL.read_text()
    assert objectives in text
    text = text.replace(
        objectives, objectives + '\nconstraints = ["mechanical_point", "simulation"]'
    )
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(InputError) as e:
        load_study(tmp_path / "s.toml")
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("constraints"))
    assert str(e.value.problems[0]).startswith(
        f"{tmp_path / 's.toml'}:{line}: constraints: mechanical_point (Eq. 7) is applied with"
    )
