"""A study names its baseline designs (issue 19): default, validation, what the report uses."""

import re

import pytest

from pstopt.catalog import DEFAULT_CATALOG_DIR
from pstopt.cli import main
from pstopt.errors import InputError
from pstopt.reports.report import (
    baseline_words,
    hydraulic_baselines,
    reference_baseline,
    study_baselines,
)
from pstopt.studies.space import Space
from pstopt.studies.study import STUDIES_DIR, PAPER_BASELINES, load_study

SMALL = STUDIES_DIR / "small-pst.toml"


def study_file(tmp_path, baselines=None, vehicle=None):
    text = SMALL.read_text()
    if vehicle is not None:
        path = tmp_path / "loader12t.toml"
        path.write_text(
            (DEFAULT_CATALOG_DIR / "vehicles" / "paper-10t.toml")
            .read_text()
            .replace('name = "paper-10t"', 'name = "loader12t"')
            .replace("mass_kg = 10000.0", "mass_kg = 12000.0")
        )
        text = re.sub(r"(?m)^vehicle = .*$", f'vehicle = "{path.name}"', text)
    if baselines is not None:
        text = text.replace("\n[cycles]", f"\nbaselines = {baselines}\n\n[cycles]", 1)
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def test_default_for_the_paper_vehicle_is_the_paper_designs(tmp_path):
    space = Space.build(load_study(study_file(tmp_path)))
    assert study_baselines(space) == PAPER_BASELINES == ("paper-hst", "paper-pst", "paper-tc")
    assert hydraulic_baselines(space) == ("paper-hst", "paper-pst")  # the study's scorer
    assert reference_baseline(space) == "paper-pst"
    assert baseline_words(space) == "the paper's designs"


def test_default_for_another_vehicle_is_none(tmp_path):
    space = Space.build(load_study(study_file(tmp_path, vehicle="12t")))
    assert space.vehicle.name == "loader12t"
    assert study_baselines(space) == () and reference_baseline(space) is None


def test_named_baselines_are_used(tmp_path):
    space = Space.build(load_study(study_file(tmp_path, '["paper-hst", "paper-tc"]', "12t")))
    assert study_baselines(space) == ("paper-hst", "paper-tc")
    assert hydraulic_baselines(space) == ("paper-hst",)
    assert reference_baseline(space) == "paper-hst"  # no PST named: the first
    assert baseline_words(space) == "the paper's designs"
    space = Space.build(load_study(study_file(tmp_path, "[]")))
    assert study_baselines(space) == () and reference_baseline(space) is None


def test_an_unknown_baseline_is_one_line_naming_file_line_and_field(tmp_path, capsys):
    path = study_file(tmp_path, '["paper-hst", "my-machine"]')
    with pytest.raises(InputError):
        Space.build(load_study(path))
    assert main(["study", "check", str(path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    line = next(
        k for k, t in enumerate(path.read_text().splitlines(), 1) if t.startswith("baselines")
    )
    assert len(err) == 1 and err[0].startswith(f"error: {path}:{line}: baselines: unknown design")
    assert "my-machine" in err[0] and "paper-pst" in err[0]


def test_a_baseline_list_with_a_repeat_is_rejected(tmp_path):
    with pytest.raises(InputError, match="baselines"):
        load_study(study_file(tmp_path, '["paper-hst", "paper-hst"]'))
