"""``pstopt simulate``: designs on their own vehicles and engines; --dt is bad input, not a bug."""

import json
from pathlib import Path

import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.cli import main
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.designs import design_groups
from pstopt.sizing.design_table import designs_table
from pstopt.simulate.quasistatic import Scenario, simulate_batch

NUMBERS = ("engine_energy_kj", "wheel_energy_kj", "fuel_kg", "efficiency", "max_dp_bar")


@pytest.fixture
def other_catalog(catalog_copy: Path, tmp_path: Path):
    """The catalogue plus a heavier vehicle and a thirstier engine (on the Willans line: no fuel
    map), and a design file (outside the catalogue) that uses both: paper-pst's drivetrain on
    them."""
    vehicles, engines = catalog_copy / "vehicles", catalog_copy / "engines"
    (vehicles / "heavy-14t.toml").write_text(
        (vehicles / "paper-10t.toml")
        .read_text()
        .replace('name = "paper-10t"', 'name = "heavy-14t"')
        .replace("mass_kg = 10000.0", "mass_kg = 14000.0")
    )
    (engines / "thirsty.toml").write_text(
        (engines / "jd-4045-90kw.toml")
        .read_text()
        .replace('name = "jd-4045-90kw"', 'name = "thirsty"')
        .replace("willans_efficiency = 0.45", "willans_efficiency = 0.36")
        .replace("friction_torque_per_rpm = 0.0348", "friction_torque_per_rpm = 0.05")
        .replace('fuel_map = "', '# fuel_map = "')
    )
    design = tmp_path / "heavy-pst.toml"
    design.write_text(
        (catalog_copy / "designs" / "paper-pst.toml")
        .read_text()
        .replace('name = "paper-pst"', 'name = "heavy-pst"')
        .replace('vehicle = "paper-10t"', 'vehicle = "heavy-14t"')
        .replace('engine = "jd-4045-90kw"', 'engine = "thirsty"')
    )
    return load_catalog(catalog_copy), design


def run_json(capsys, *args):
    assert main(["simulate", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_each_design_runs_with_its_own_vehicle_and_engine(other_catalog, capsys):
    catalog, path = other_catalog
    heavy = catalog.design(path)
    table = designs_table(
        [catalog.design("paper-pst"), heavy, catalog.design("paper-hst")], catalog
    )
    assert design_groups(table) == {
        ("paper-10t", "jd-4045-90kw"): [0, 2],
        ("heavy-14t", "thirsty"): [1],
    }
    rows = run_json(
        capsys,
        "--catalog",
        str(catalog.root),
        "--design",
        "paper-pst",
        "--design",
        str(path),
        "--design",
        "paper-hst",
    )
    assert [r["name"] for r in rows] == ["paper-pst", "heavy-pst", "paper-hst"]  # the user's order

    cycle = catalog.cycle("paper-120s")

    def score(design, vehicle, engine):
        scenario = Scenario.build(cycle, catalog.vehicle(vehicle), catalog.engine(engine))
        return simulate_batch(batch_from_designs([design], catalog), scenario).iloc[0]

    own = score(heavy, "heavy-14t", "thirsty")
    first = score(heavy, "paper-10t", "jd-4045-90kw")  # what the first design's gave
    for key in NUMBERS:
        assert_allclose(rows[1][key], own[key], rtol=1e-9)
    assert rows[1]["wheel_energy_kj"] > 1.1 * first["wheel_energy_kj"]  # 40 % more mass
    assert rows[1]["fuel_kg"] > 1.2 * first["fuel_kg"]
    for row, name in ((rows[0], "paper-pst"), (rows[2], "paper-hst")):  # the others unchanged
        alone = score(catalog.design(name), "paper-10t", "jd-4045-90kw")
        for key in NUMBERS:
            assert_allclose(row[key], alone[key], rtol=1e-9)


def test_vehicle_option_overrides_every_design(other_catalog, capsys):
    catalog, path = other_catalog
    rows = run_json(
        capsys,
        "--catalog",
        str(catalog.root),
        "--design",
        "paper-pst",
        "--design",
        str(path),
        "--vehicle",
        "heavy-14t",
    )
    alone = run_json(
        capsys, "--catalog", str(catalog.root), "--design", "paper-pst", "--vehicle", "heavy-14t"
    )
    assert rows[0]["wheel_energy_kj"] == pytest.approx(alone["wheel_energy_kj"], rel=1e-12)
    assert rows[1]["wheel_energy_kj"] == pytest.approx(alone["wheel_energy_kj"], rel=1e-12)
    assert rows[1]["fuel_kg"] > alone["fuel_kg"]  # still its own engine


def test_dynamic_model_groups_designs_too(other_catalog, capsys):
    catalog, path = other_catalog
    rows = run_json(
        capsys,
        "--catalog",
        str(catalog.root),
        "--model",
        "dynamic",
        "--cycle",
        "short-loading-40s",
        "--design",
        str(path),
        "--design",
        "paper-pst",
    )
    assert [r["name"] for r in rows] == ["heavy-pst", "paper-pst"]
    assert rows[0]["wheel_energy_kj"] > 1.1 * rows[1]["wheel_energy_kj"]


def test_a_design_whose_vehicle_is_unknown_is_one_line(other_catalog, tmp_path, capsys):
    catalog, path = other_catalog
    bad = tmp_path / "lost.toml"
    bad.write_text(
        path.read_text()
        .replace('name = "heavy-pst"', 'name = "lost"')
        .replace('vehicle = "heavy-14t"', 'vehicle = "no-such-loader"')
    )
    assert (
        main(
            [
                "simulate",
                "--catalog",
                str(catalog.root),
                "--design",
                "paper-pst",
                "--design",
                str(bad),
            ]
        )
        == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no-such-loader" in err[0] and "Traceback" not in err[0], err


@pytest.mark.parametrize(
    "dt, says",
    [
        ("abc", "must be a number"),
        ("0", "> 0"),
        ("-0.001", "> 0"),
        ("nan", "> 0"),
        ("inf", "> 0"),
        ("0.003", "must divide every sample interval"),
        ("1", "must divide every sample interval"),
        ("0.05", "too large for the dynamic model"),
        ("1e-9", "too small"),
    ],
)
def test_bad_time_step_is_one_line_and_exit_1(dt, says, capsys):
    assert main(["simulate", "--model", "dynamic", "--design", "paper-pst", "--dt", dt]) == 1
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --dt: ") and says in err[0], err
    assert captured.out == ""


def test_time_step_only_with_the_dynamic_model(capsys):
    assert main(["simulate", "--design", "paper-pst", "--dt", "0.001"]) == 1
    assert "--dt: applies to --model dynamic only" in capsys.readouterr().err


def test_a_good_time_step_is_used(capsys):
    row = run_json(
        capsys,
        "--model",
        "dynamic",
        "--cycle",
        "short-loading-40s",
        "--design",
        "paper-pst",
        "--dt",
        "0.002",
    )
    assert row["dt_s"] == 0.002 and row["completed"]


@pytest.mark.parametrize(
    "option, value, says",
    [
        ("--params", "slow", "--params: applies to --model dynamic only"),
        ("--trace", "t.txt", "--trace: must end in .csv"),
        ("--plot", "p.xyz", "--plot: must end in .eps or"),
    ],
)
def test_bad_options_are_one_line_before_any_work(option, value, says, capsys, tmp_path):
    assert (
        main(
            [
                "simulate",
                "--design",
                "paper-pst",
                option,
                str(tmp_path / value) if option != "--params" else value,
            ]
        )
        == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err
    assert not list(tmp_path.iterdir())  # nothing written


def test_output_folders_are_made(capsys, tmp_path):
    trace = tmp_path / "new" / "deeper" / "t.csv"
    assert (
        main(
            [
                "simulate",
                "--design",
                "paper-pst",
                "--cycle",
                "short-loading-40s",
                "--trace",
                str(trace),
            ]
        )
        == 0
    )
    assert trace.read_text().startswith("time_s")
