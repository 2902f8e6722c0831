"""``pstopt size``: JSON keys, a clean stdout, the readable output."""

import json
import subprocess
import sys

import pytest

from pstopt.catalog import DEFAULT_CATALOG_DIR
from pstopt.cli import main


def run_cli(*args):
    """The CLI in a fresh process, so that HiGHS's once-per-process banner would show."""
    return subprocess.run(
        [sys.executable, "-m", "pstopt.cli", "size", *args],
        capture_output=True,
        text=True,
        check=False,
    )


@pytest.fixture(scope="module")
def summary():
    result = run_cli("--vehicle", "paper-10t", "--json")
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)  # stdout is one JSON object, nothing else


def test_json_keys(summary):
    assert set(summary) >= {
        "vehicle",
        "load_scenarios",
        "gear_torques_nm",
        "hst",
        "pst",
        "paper_check",
        "paper_remarks",
        "paper_table7_planetary",
    }
    assert {"wheel_torque_nm", "acceleration_mps2", "pull_force_n"} <= set(
        summary["load_scenarios"][0]
    )
    assert {
        "displacement_cc",
        "max_speed_rpm",
        "i_low_min",
        "i_low_max",
        "i_high_min",
        "i_high_max",
        "feasible",
        "reason",
    } <= set(summary["hst"]["unit2"][0])
    assert {"required_displacement_cc", "required_speed_rpm"} <= set(summary["hst"]["unit1"][0])
    assert {"i2_min", "i2_max"} <= set(summary["pst"]["unit2"][0])
    assert {"i1_min", "i1_max"} <= set(summary["pst"]["unit1"][0])
    assert "objective_value_cc" in summary["hst"]["selection"]
    assert {"item", "printed", "computed", "agrees", "note"} <= set(summary["paper_check"][0])


def test_json_selections(summary):
    hst, pst = summary["hst"], summary["pst"]
    assert (hst["selection"]["unit1"], hst["selection"]["unit2"]) == ("S90-075", "S90-075")
    assert hst["gear_ratios"] == {"i_I": 20, "i_II": 4, "i_low": 85.0, "i_high": 17.0}
    assert (pst["selection"]["unit1"], pst["selection"]["unit2"]) == ("S90-042", "S90-075")
    assert abs(pst["planetary_ratio"] - 0.661) < 1e-3
    arrangements = pst["planetary"]["arrangements"]
    assert [a["buildable"] for a in arrangements] == [False, True]
    assert {
        "sun_teeth",
        "planet_teeth",
        "ring_teeth",
        "planets",
        "planetary_ratio",
        "error",
    } <= set(arrangements[1]["nearest_tooth_sets"][0])


def test_rich_output(tmp_path):
    result = run_cli()
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "HiGHS" not in out and result.stderr == ""
    for text in (
        "Load scenarios",
        "Table 3",
        "Table 5",
        "Table 6",
        "HST selection",
        "PST selection",
        "S90-075",
        "i_I = 20, i_II = 4",
        "Paper check",
        "NO",
        "350 bar",
        "Table 7",
        "swapped",
    ):
        assert text in out, text


def test_objective_and_vehicle_path(capsys):
    path = DEFAULT_CATALOG_DIR / "vehicles" / "paper-10t.toml"
    assert main(["size", "--vehicle", str(path), "--objective", "mass", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["objective"] == "mass" and "objective_value_kg" in data["hst"]["selection"]


def test_unknown_vehicle_is_a_clear_error(capsys):
    assert main(["size", "--vehicle", "no-such-loader"]) == 1
    err = capsys.readouterr().err
    assert "no-such-loader" in err and "paper-10t" in err


def test_paper_check_only_for_the_paper_vehicle(tmp_path, capsys):
    text = (DEFAULT_CATALOG_DIR / "vehicles" / "paper-10t.toml").read_text()
    path = tmp_path / "loader25t.toml"
    path.write_text(
        text.replace('name = "paper-10t"', 'name = "loader25t"')
        .replace("mass_kg = 10000.0", "mass_kg = 25000.0")
        .replace("max_cargo_kg = 3000.0", "max_cargo_kg = 7500.0")
    )
    assert main(["size", "--vehicle", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Paper check" not in out and "Table 7: can" not in out
    # no whole i_I fits 56.92 to 58.15 over i_axle = 4.25: 13.5, the integer 14 flagged
    assert "i_I = 13.5 (i_low = 57.375): no whole number fits" in " ".join(out.split())
    assert "nearest integer 14 (i_low = 59.5) is outside" in " ".join(out.split())
    assert "checked i_low = 57.38" in out and "NO" not in out
    assert main(["size", "--vehicle", str(path), "--paper-check", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert "paper_check" in data and data["hst"]["checked"] and data["pst"]["gearbox_checked"]
    assert data["hst"]["gear_ratios"]["i_I"] == 13.5
