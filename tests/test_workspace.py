"""A user's workspace (issue 19, item 1): ``pstopt init``, the catalogue overlay over the
shipped data (added or replaced by name, a unit id clash an error), the commands run in it and
the origin of every item; bad input as one line naming file, line and field."""

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from pstopt.catalog import DEFAULT_CATALOG_DIR, load_catalog
from pstopt.catalog.workspace import OVERLAY_FOLDER, WORKSPACE_FILE
from pstopt.cli import main
from pstopt.errors import InputError


@pytest.fixture
def workspace(tmp_path, capsys):
    folder = tmp_path / "mine"
    assert main(["init", str(folder)]) == 0
    capsys.readouterr()
    return folder


def errors(capsys) -> list[str]:
    """The stderr lines of a command that failed on bad input: each one problem, no traceback."""
    err = capsys.readouterr().err.strip().splitlines()
    assert err and all(line.startswith("error: ") for line in err), err
    assert not any("Traceback" in line for line in err)
    return err


def test_init_writes_a_workspace_and_refuses_a_folder_that_is_not_empty(workspace, capsys):
    written = {str(p.relative_to(workspace)) for p in workspace.rglob("*") if p.is_file()}
    assert {
        WORKSPACE_FILE,
        "README.md",
        "catalog/units.csv",
        "studies/my-study.toml",
        "catalog/vehicles/my-loader-11t.toml",
        "catalog/engines/my-diesel-90kw.toml",
        "catalog/engines/my-diesel-90kw.csv",
        "catalog/cycles/my-loading-20s.csv",
        "catalog/designs/my-hst.toml",
    } <= written
    readme = (workspace / "README.md").read_text()
    assert all(f"`{name}`" in readme for name in written - {"README.md"})  # each file said
    before = {p: p.read_bytes() for p in workspace.rglob("*") if p.is_file()}
    assert main(["init", str(workspace)]) == 1
    assert errors(capsys) == [
        f"error: {workspace}: folder is not empty: pstopt init writes a "
        "new workspace into an empty or new folder only (nothing was "
        "written)"
    ]
    assert {p: p.read_bytes() for p in workspace.rglob("*") if p.is_file()} == before


def test_commands_run_on_the_workspace_items(workspace, tmp_path, capsys, monkeypatch):
    """size, simulate, study check and a tiny study run in the workspace folder use its vehicle,
    units, cycle and design, with no --catalog."""
    monkeypatch.chdir(workspace)
    assert main(["size", "--vehicle", "my-loader-11t", "--json"]) == 0
    sized = json.loads(capsys.readouterr().out)
    assert sized["vehicle"]["name"] == "my-loader-11t"
    # its 11 t with 3300 kg payload (the paper's loader: 10 t with 3000 kg)
    assert max(s["total_mass_kg"] for s in sized["load_scenarios"]) == 14300.0
    units = {row["unit"] for row in sized["hst"]["unit2"]}
    assert {"MY-065", "MY-090", "S90-075"} <= units

    assert main(["simulate", "--design", "my-hst", "--cycle", "my-loading-20s", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["name"] == "my-hst" and row["feasible"]
    mine = load_catalog(workspace)  # the design runs on the workspace's engine, no fuel map
    assert mine.design("my-hst").engine == "my-diesel-90kw"
    assert mine.origin("engines", "my-diesel-90kw")[0] == "user"
    assert mine.engine("my-diesel-90kw").fuel_map is None
    # the workspace cycle's work power: 25 kW ramps over 8-8.5 s and 11-11.5 s, 5 kW after
    assert row["work_energy_kj"] == pytest.approx(6.25 + 62.5 + 7.5 + 42.5, rel=5e-3)

    assert main(["study", "check", "studies/my-study.toml"]) == 0
    out = capsys.readouterr().out
    assert "ruled out as unit2: MY-065" in out and "my-loading-20s" in out

    out_dir = tmp_path / "results"
    assert (
        main(["study", "run", "my-study", "--trials", "4", "--no-progress", "--out", str(out_dir)])
        == 0
    )
    capsys.readouterr()
    trials = pd.read_parquet(out_dir / "trials.parquet")
    assert len(trials) == 4
    assert set(trials["unit1"]) | set(trials["unit2"]) <= {"MY-065", "MY-090", "S90-075", "S90-100"}
    meta = json.loads((out_dir / "run.json").read_text())
    assert Path(meta["catalog"]) == workspace.resolve()


def test_overlay_adds_and_replaces_by_name(workspace, capsys):
    shipped = load_catalog()
    overlay = workspace / OVERLAY_FOLDER
    text = (DEFAULT_CATALOG_DIR / "vehicles" / "paper-10t.toml").read_text()
    (overlay / "vehicles" / "paper-10t.toml").write_text(
        text.replace("mass_kg = 10000.0", "mass_kg = 12500.0")
    )
    (overlay / "control.toml").write_text("speed_step_rpm = 50.0\n")
    mine = load_catalog(workspace)
    assert mine.vehicle("paper-10t").mass_kg == 12500.0
    assert shipped.vehicle("paper-10t").mass_kg == 10000.0
    assert mine.control_settings == {**shipped.control_settings, "speed_step_rpm": 50.0}
    assert mine.origin("vehicles", "paper-10t") == (
        "user",
        str(overlay / "vehicles" / "paper-10t.toml"),
    )
    assert set(mine.units.index) == set(shipped.units.index) | {"MY-065", "MY-090"}
    assert mine.design("paper-hst") == shipped.design("paper-hst")  # the rest as shipped
    assert main(["catalog", "list", "vehicles", "--catalog", str(workspace)]) == 0
    err = capsys.readouterr().err
    assert (
        f"note: {overlay / 'vehicles' / 'paper-10t.toml'}: replaces the shipped vehicle "
        "paper-10t" in err
    )
    assert (
        f"note: {overlay / 'control.toml'}: replaces the shipped control.toml settings "
        "speed_step_rpm" in err
    )


def test_catalog_list_says_where_each_item_comes_from(workspace, capsys):
    assert main(["catalog", "list", "units", "--json", "--catalog", str(workspace)]) == 0
    rows = {row["id"]: row for row in json.loads(capsys.readouterr().out)}
    assert (rows["MY-090"]["origin"], rows["MY-090"]["file"]) == (
        "user",
        f"{workspace / OVERLAY_FOLDER / 'units.csv'}:7",
    )
    assert (rows["S90-075"]["origin"], rows["S90-075"]["file"]) == (
        "shipped",
        f"{DEFAULT_CATALOG_DIR / 'units.csv'}:4",
    )
    assert main(["catalog", "list", "--catalog", str(workspace / OVERLAY_FOLDER)]) == 0
    out = capsys.readouterr().out
    assert "my-loader-11t (user)" in out and "paper-10t" in out and "paper-10t (user)" not in out


def _break(workspace: Path, case: str) -> str:
    """Break a workspace one way; the one error line expected, with {ws} for its folder."""
    overlay = workspace / OVERLAY_FOLDER
    if case == "wrong field":
        path = overlay / "vehicles" / "my-loader-11t.toml"
        path.write_text(path.read_text().replace("mass_kg = 11000.0", "mass_kg = -11000.0"))
        return "{ws}/catalog/vehicles/my-loader-11t.toml:7: mass_kg: must be > 0 (found -11000.0)"
    if case == "unit clash":
        path = overlay / "units.csv"
        shipped_row = (DEFAULT_CATALOG_DIR / "units.csv").read_text().splitlines()[3]
        path.write_text(path.read_text() + shipped_row + "\n")
        return (
            f"{{ws}}/catalog/units.csv:8: id: clashes with the shipped unit of this id "
            f"({DEFAULT_CATALOG_DIR}/units.csv:4): give yours an id of its own "
            "(found 'S90-075')"
        )
    if case == "unknown folder":
        (overlay / "vehicles").rename(overlay / "vehicle")
        return (
            "{ws}/catalog/vehicle: not a catalogue folder or file of an overlay; did you "
            "mean vehicles?"
        )
    if case == "no overlay folder":
        shutil.rmtree(overlay)
        return (
            "{ws}/catalog: the workspace's catalogue folder not found (pstopt init writes "
            "one; it may be empty)"
        )
    if case == "bad marker":
        (workspace / WORKSPACE_FILE).write_text('name = "x"\ncatalogue = "elsewhere"\n')
        return "{ws}/pstopt.toml:2: catalogue: unknown key; known keys: name, description"
    raise AssertionError(case)


@pytest.mark.parametrize(
    "case", ["wrong field", "unit clash", "unknown folder", "no overlay folder", "bad marker"]
)
def test_bad_workspace_is_one_line_naming_file_line_and_field(case, workspace, capsys):
    expected = "error: " + _break(workspace, case).format(ws=workspace)
    assert main(["catalog", "list", "--catalog", str(workspace)]) == 1
    found = errors(capsys)
    assert found[0] == expected
    if case == "unknown folder":  # and what it leaves unread: the design's vehicle
        assert found[1:] == [
            f"error: {workspace}/catalog/designs/my-hst.toml:8: vehicle: "
            "unknown vehicle; known: paper-10t (found 'my-loader-11t')"
        ]
    else:
        assert len(found) == 1
    with pytest.raises(InputError):
        load_catalog(workspace)


def test_missing_catalogue_folder_is_one_line(tmp_path, capsys):
    missing = tmp_path / "nowhere"
    assert main(["simulate", "--design", "paper-hst", "--catalog", str(missing)]) == 1
    assert errors(capsys) == [f"error: {missing}: catalogue folder not found"]
    assert main(["study", "check", "small-pst", "--catalog", str(missing)]) == 1
    assert errors(capsys) == [f"error: --catalog: catalogue folder not found (found '{missing}')"]


def test_a_workspace_study_resumes_however_its_folder_is_spelled(
    workspace, tmp_path, capsys, monkeypatch
):
    """The store knows the catalogue by the contents it scored on, not by the folder's
    spelling: started with --catalog (relative), resumed from inside the workspace with no
    --catalog and again with its absolute path; a changed unit row is still refused."""
    out_dir = tmp_path / "results"
    monkeypatch.chdir(workspace.parent)
    study = str(Path(workspace.name) / "studies" / "my-study.toml")
    assert (
        main(
            [
                "study",
                "run",
                study,
                "--catalog",
                workspace.name,
                "--trials",
                "4",
                "--no-progress",
                "--out",
                str(out_dir),
            ]
        )
        == 0
    )
    monkeypatch.chdir(workspace)
    assert (
        main(["study", "run", "my-study", "--trials", "6", "--no-progress", "--out", str(out_dir)])
        == 0
    )
    assert (
        main(
            [
                "study",
                "run",
                str(workspace / "studies" / "my-study.toml"),
                "--catalog",
                str(workspace.resolve()),
                "--trials",
                "8",
                "--no-progress",
                "--out",
                str(out_dir),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert len(pd.read_parquet(out_dir / "trials.parquet")) == 8
    units = workspace / "catalog" / "units.csv"
    text = units.read_text()
    assert "MY-090,Example maker,90,3800," in text
    units.write_text(text.replace("MY-090,Example maker,90,3800,", "MY-090,Example maker,90,3900,"))
    assert (
        main(["study", "run", "my-study", "--trials", "10", "--no-progress", "--out", str(out_dir)])
        == 1
    )
    err = capsys.readouterr().err
    assert "other contents of: units.csv rows" in err, err
