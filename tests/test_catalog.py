"""The catalogue: the default one is valid; broken copies report every problem by file and line."""

import csv
import dataclasses
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from pstopt import domain
from pstopt.catalog import DEFAULT_CATALOG_DIR, load_catalog
from pstopt.catalog import schemas
from pstopt.cli import main
from pstopt.catalog.validate import read_catalog
from pstopt.errors import InputError

GOOD_CYCLE = """\
# a comment line and a blank line do not count as data
time_s,speed_kmh,gear,rolling_resistance,slope,pull_n,cargo_kg

0.0,0.0,1,0.08,0.0,0.0,0.0
0.5,2.0,1,0.08,0.1,0.0,1000.0
1.0,4.0,2,0.08,-0.1,5000.0,1000.0
"""


# --- helpers ---------------------------------------------------------------------------------


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} not exactly once in {path}"
    path.write_text(text.replace(old, new))


def drop_column(path: Path, column: str) -> None:
    rows = list(csv.reader(path.read_text().splitlines()))
    index = rows[0].index(column)
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerows([r[:index] + r[index + 1 :] for r in rows])
    path.write_text(out.getvalue())


def snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def check(root: Path, capsys) -> tuple[int, list[str]]:
    """``pstopt catalog check ROOT``: exit code and the problem lines."""
    code = main(["catalog", "check", str(root)])
    out = capsys.readouterr().out
    return code, out.splitlines()


# --- the default catalogue -------------------------------------------------------------------


def test_default_catalog_loads():
    cat = load_catalog()
    assert list(cat.units.index[:2]) == ["S90-042", "S90-055"]
    assert cat.units.loc["S90-075", "displacement_cc"] == 75.0
    assert cat.units["mass_kg"].dtype == float
    assert cat.vehicle("paper-10t").efficiency.gearbox == 0.98
    assert cat.design("paper-pst").split_ratio_1 == 1.4
    assert cat.design("paper-hst").planetary_ratio is None
    assert cat.design("paper-hst").gearbox_ratios == (20.0, 4.0)
    assert cat.engine("jd-4045-90kw").curve_speed_rpm[0] == 800.0
    assert cat.loss_model("pourmovahed-1992").params["Cs"] == 4.26e-9
    assert cat.planetary_rules["min_teeth"] == 17
    assert cat.names("designs") == ["paper-hst", "paper-pst", "paper-tc"]
    assert cat.names("loss-models") == ["poly-s90-075-synthetic", "pourmovahed-1992"]


def test_default_catalog_checks_clean(capsys):
    code, lines = check(DEFAULT_CATALOG_DIR, capsys)
    assert code == 0
    assert len(lines) == 1
    assert lines[0].startswith(
        "catalog OK: 7 units, 10 architectures, 2 loss models, 1 engine, 1 vehicle, "
    )
    assert "4 cycles, 4 cycle segments files, 1 dynamic parameter set (" in lines[0]
    assert main(["catalog", "check"]) == 0  # default folder


def test_default_catalog_checks_clean_as_a_command():
    run = subprocess.run(
        [sys.executable, "-m", "pstopt.cli", "catalog", "check"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.startswith("catalog OK: 7 units")


def test_schemas_match_domain_objects():
    fields = lambda cls: {f.name for f in dataclasses.fields(cls)}  # noqa: E731
    assert set(schemas.VEHICLE.keys) == fields(domain.Vehicle)
    assert set(schemas.VEHICLE.keys["efficiency"].keys) == fields(domain.SizingEfficiencies)
    assert set(schemas.VEHICLE.keys["scenarios"].keys) == fields(domain.Scenarios)
    tc_only = {"torque_converter", "shift_speeds_kmh"}  # tc-powershift designs (TC_DESIGN)
    assert set(schemas.DESIGN.keys) == fields(domain.Design) - tc_only
    engine = fields(domain.Engine) - {"curve_speed_rpm", "curve_torque_nm"} | {"full_load_curve"}
    assert set(schemas.ENGINE.keys) == engine
    assert tuple(schemas.LOSS_MODEL_PARAMS["wilson"]) == domain.WILSON_KEYS


# --- broken copies: one problem each ---------------------------------------------------------


def break_missing_column(root):
    drop_column(root / "units.csv", "mass_kg")


def break_negative(root):
    edit(root / "units.csv", "S90-075,Danfoss Series 90,75,", "S90-075,Danfoss Series 90,-75,")


def break_non_numeric(root):
    edit(
        root / "units.csv",
        "S90-100,Danfoss Series 90,100,3650,",
        "S90-100,Danfoss Series 90,100,fast,",
    )


def break_duplicate_id(root):
    edit(root / "units.csv", "S90-055,", "S90-042,")


def break_unknown_unit(root):
    edit(root / "designs" / "paper-pst.toml", 'unit1 = "S90-042"', 'unit1 = "S90-999"')


def break_unknown_loss_model(root):
    lines = (root / "units.csv").read_text().splitlines(keepends=True)
    lines[5] = lines[5].replace("pourmovahed-1992", "wilson-2000")  # line 6: S90-130
    (root / "units.csv").write_text("".join(lines))


def break_empty_file(root):
    (root / "units.csv").write_bytes(b"")


def break_header_only(root):
    (root / "units.csv").write_text((root / "units.csv").read_text().splitlines()[0])


def break_typo_key(root):
    edit(root / "vehicles" / "paper-10t.toml", "max_speed_kmh = 40.0", "max_sped_kmh = 40.0")


def break_toml_syntax(root):
    edit(root / "designs" / "paper-hst.toml", "axle_ratio = 4.25", "axle_ratio 4.25")


def break_efficiency(root):
    edit(root / "vehicles" / "paper-10t.toml", "gearbox = 0.98", "gearbox = 1.98")


def break_gearbox_order(root):
    edit(
        root / "designs" / "paper-pst.toml",
        "gearbox_ratios = [20.0, 4.0]",
        "gearbox_ratios = [4.0, 20.0]",
    )


def break_engine_curve(root):
    edit(root / "engines" / "jd-4045-90kw.csv", "1800,422.2", "1300,422.2")


ALL_UNITS = "S90-042, S90-055, S90-075, S90-100, S90-130, S90-180, S90-250"

BREAKS = {  # case -> how to break a copy, a problem line `pstopt catalog check` must print
    "missing column": (break_missing_column, "units.csv:1: mass_kg: missing column"),
    "negative value": (break_negative, "units.csv:4: displacement_cc: must be > 0 (found '-75')"),
    "non-numeric value": (
        break_non_numeric,
        "units.csv:5: max_speed_rpm: must be a number (found 'fast')",
    ),
    "duplicate id, first": (
        break_duplicate_id,
        "units.csv:2: id: duplicate value, must be unique (found 'S90-042')",
    ),
    "duplicate id, second": (
        break_duplicate_id,
        "units.csv:3: id: duplicate value, must be unique (found 'S90-042')",
    ),
    "unknown unit": (
        break_unknown_unit,
        f"designs/paper-pst.toml:7: unit1: unknown unit; known: {ALL_UNITS} (found 'S90-999')",
    ),
    "unknown loss model": (
        break_unknown_loss_model,
        "units.csv:6: loss_model: unknown loss model; known: poly-s90-075-synthetic, pourmovahed-1992 "
        "(found 'wilson-2000')",
    ),
    "empty file": (break_empty_file, "units.csv:1: file is empty"),
    "header only": (break_header_only, "units.csv:1: no data rows"),
    "typo key": (
        break_typo_key,
        "vehicles/paper-10t.toml:11: max_sped_kmh: unknown key; did you mean max_speed_kmh?",
    ),
    "typo key, missing": (
        break_typo_key,
        "vehicles/paper-10t.toml:1: max_speed_kmh: missing required key",
    ),
    "toml syntax": (
        break_toml_syntax,
        "designs/paper-hst.toml:11: not valid TOML: Expected '=' "
        "after a key in a key/value pair at character 12",
    ),
    "efficiency range": (
        break_efficiency,
        "vehicles/paper-10t.toml:29: efficiency.gearbox: must be in (0, 1] (found 1.98)",
    ),
    "gearbox order": (
        break_gearbox_order,
        "designs/paper-pst.toml:9: gearbox_ratios: must not "
        "increase (low gear, i.e. the largest ratio, first) (found [4.0, 20.0])",
    ),
    "engine curve": (
        break_engine_curve,
        "engines/jd-4045-90kw.csv:6: speed_rpm: must increase strictly (found '1300')",
    ),
}


@pytest.mark.parametrize("case", BREAKS)
def test_broken_copy_reports_the_problem(case, catalog_copy, capsys):
    breaker, expected = BREAKS[case]
    breaker(catalog_copy)
    before = snapshot(catalog_copy)
    code, lines = check(catalog_copy, capsys)
    assert code == 1
    assert expected in lines
    with pytest.raises(InputError) as raised:
        load_catalog(catalog_copy)
    assert expected in [str(p).replace(f"{catalog_copy}/", "") for p in raised.value.problems]
    assert snapshot(catalog_copy) == before


def test_every_problem_reported_at_once(catalog_copy, capsys):
    hiding = (break_missing_column, break_empty_file, break_header_only)  # hide units.csv's rows
    breakers = {breaker for breaker, _ in BREAKS.values() if breaker not in hiding}
    for breaker in breakers:
        breaker(catalog_copy)
    # S90-055 is renamed by the duplicate id, so it is no longer a known unit
    expected = {
        line.replace("S90-042, S90-055, ", "S90-042, ")
        for breaker, line in BREAKS.values()
        if breaker in breakers
    }
    before = snapshot(catalog_copy)

    code, lines = check(catalog_copy, capsys)
    assert code == 1
    assert expected <= set(lines)
    with pytest.raises(InputError) as raised:
        load_catalog(catalog_copy)
    assert len(raised.value.problems) == len(lines)

    command = [sys.executable, "-m", "pstopt.cli", "catalog", "check", str(catalog_copy)]
    run = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert run.returncode == 1
    assert "Traceback" not in run.stderr + run.stdout
    assert expected <= set(run.stdout.splitlines())
    assert snapshot(catalog_copy) == before


def test_commands_using_a_broken_catalog_report_problems(catalog_copy, capsys):
    break_negative(catalog_copy)
    assert main(["catalog", "list", "--catalog", str(catalog_copy)]) == 1
    err = capsys.readouterr().err
    assert f"error: {catalog_copy}/units.csv:4: displacement_cc: must be > 0 (found '-75')" in err


def test_csv_lines_count_comments_and_blank_lines(catalog_copy, capsys):
    text = (catalog_copy / "units.csv").read_text().splitlines(keepends=True)
    text.insert(2, "# S90-055 follows\n")
    text.insert(3, "\n")
    (catalog_copy / "units.csv").write_text("".join(text))
    break_negative(catalog_copy)
    code, lines = check(catalog_copy, capsys)
    assert lines == ["units.csv:6: displacement_cc: must be > 0 (found '-75')"]


def test_csv_structure_problems(catalog_copy, capsys):
    edit(catalog_copy / "engines" / "jd-4045-90kw.csv", "1000,340.0,assumed", "1000,340.0")
    edit(catalog_copy / "engines" / "jd-4045-90kw.csv", "1200,410.0,", "1200,,")
    edit(catalog_copy / "units.csv", "loss_model,source\n", "loss_model,sources\n")
    code, lines = check(catalog_copy, capsys)
    assert "units.csv:1: sources: unknown column" in lines
    assert "units.csv:1: source: missing column" in lines
    assert "engines/jd-4045-90kw.csv:3: expected 3 fields as in the header, found 2" in lines
    assert "engines/jd-4045-90kw.csv:4: torque_nm: missing value" in lines


def test_design_rules(catalog_copy, capsys):
    edit(catalog_copy / "designs" / "paper-pst.toml", "split_ratio_2 = 1.0", "")
    hst = catalog_copy / "designs" / "paper-hst.toml"
    edit(hst, "axle_ratio = 4.25", "axle_ratio = 4.25\nplanetary_ratio = 0.5")
    edit(hst, 'architecture = "hst"', 'architecture = "hsT"')
    code, lines = check(catalog_copy, capsys)
    assert (
        "designs/paper-pst.toml:1: split_ratio_2: missing required key for a pst-oc-paper design"
    ) in lines
    assert any(
        line.startswith(
            "designs/paper-hst.toml:4: architecture: unknown architecture; "
            "known: cpd-two-ring, hst,"
        )
        and "(found 'hsT')" in line
        for line in lines
    )
    edit(hst, 'architecture = "hsT"', 'architecture = "hst"')
    code, lines = check(catalog_copy, capsys)
    assert (
        "designs/paper-hst.toml:12: planetary_ratio: not a ratio of the hst architecture (it "
        "uses none) (found 0.5)"
    ) in lines


def test_engine_curve_must_exist_and_span_idle_speeds(catalog_copy, capsys):
    engine = catalog_copy / "engines" / "jd-4045-90kw.toml"
    edit(engine, "low_idle_rpm = 850.0", "low_idle_rpm = 750.0")
    code, lines = check(catalog_copy, capsys)
    assert lines == [
        "engines/jd-4045-90kw.toml:9: low_idle_rpm: below the full-load curve, "
        "which starts at 800 rpm (found 750.0)"
    ]
    edit(engine, '"jd-4045-90kw.csv"', '"jd-4045.csv"')
    code, lines = check(catalog_copy, capsys)
    assert lines == [
        "engines/jd-4045-90kw.toml:6: full_load_curve: file not found beside this "
        "file (found 'jd-4045.csv')"
    ]


def test_cycle_is_validated(catalog_copy, capsys):
    (catalog_copy / "cycles" / "mine.csv").write_text(GOOD_CYCLE)
    cycle = load_catalog(catalog_copy).cycle("mine")
    assert list(cycle["gear"]) == [1, 1, 2] and cycle["gear"].dtype == int
    assert cycle["slope"].dtype == float and list(cycle.index) == [0, 1, 2]

    bad = (
        GOOD_CYCLE.replace("0.0,0.0,1,0.08", "0.2,0.0,1,0.08")
        .replace("0.5,2.0,1,", "0.1,2.0,1.5,")
        .replace(",-0.1,", ",-1.5,")
        .replace("5000.0,1000.0", ",1000.0")
    )
    (catalog_copy / "cycles" / "mine.csv").write_text(bad)
    code, lines = check(catalog_copy, capsys)
    assert code == 1
    assert lines == [
        "cycles/mine.csv:4: time_s: must start at 0 (found '0.2')",
        "cycles/mine.csv:5: time_s: must increase strictly (found '0.1')",
        "cycles/mine.csv:5: gear: must be a whole number (found '1.5')",
        "cycles/mine.csv:6: slope: must be in [-1, 1] (found '-1.5')",
        "cycles/mine.csv:6: pull_n: missing value",
    ]


# --- per-item loaders ------------------------------------------------------------------------


def test_user_file_outside_catalog_is_validated_with_references(tmp_path):
    cat = load_catalog()
    mine = tmp_path / "my-pst.toml"
    mine.write_text(
        (DEFAULT_CATALOG_DIR / "designs" / "paper-pst.toml")
        .read_text()
        .replace('"S90-042"', '"S90-999"')
        .replace('name = "paper-pst"', 'name = "my own"')
    )
    with pytest.raises(InputError) as raised:
        cat.design(mine)
    assert [str(p) for p in raised.value.problems] == [
        f"{mine}:7: unit1: unknown unit; known: {ALL_UNITS} (found 'S90-999')"
    ]
    mine.write_text(mine.read_text().replace('"S90-999"', '"S90-055"'))
    assert cat.design(mine).name == "my own"

    vehicle = tmp_path / "heavy.toml"
    vehicle.write_text(
        (DEFAULT_CATALOG_DIR / "vehicles" / "paper-10t.toml")
        .read_text()
        .replace('name = "paper-10t"\n', "")
        .replace("mass_kg = 10000.0", "mass_kg = 12000")
    )
    assert cat.vehicle(str(vehicle)).mass_kg == 12000.0
    assert cat.vehicle(vehicle).name == "heavy"


def test_unknown_name_or_missing_file():
    cat = load_catalog()
    with pytest.raises(
        InputError,
        match="paper-20t: no vehicle of that name or path; known: paper-10t; did you mean paper-10t",
    ):
        cat.vehicle("paper-20t")
    with pytest.raises(InputError, match="file not found"):
        cat.design("nowhere/mine.toml")


def test_name_must_match_file_name(catalog_copy, capsys):
    designs = catalog_copy / "designs"
    (designs / "copy.toml").write_bytes((designs / "paper-hst.toml").read_bytes())
    code, lines = check(catalog_copy, capsys)
    assert lines == [
        "designs/copy.toml:3: name: must match the file name (copy) (found 'paper-hst')"
    ]


# --- listing ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kind", [None, "units", "engines", "vehicles", "cycles", "designs", "loss-models", "dynamic"]
)
def test_list(kind, capsys):
    args = ["catalog", "list"] + ([kind] if kind else [])
    assert main(args) == 0
    out = capsys.readouterr().out
    assert ("S90-042" if kind in (None, "units") else "") in out
    assert main(args + ["--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    if kind is None:
        assert data["designs"] == ["paper-hst", "paper-pst", "paper-tc"]
        assert data["dynamic"] == ["default"]
    elif kind == "dynamic":
        assert data[0]["name"] == "default" and data[0]["time_step_s"] == 0.001
    elif kind == "units":
        assert data[0]["id"] == "S90-042" and data[0]["displacement_cc"] == 42.0
    else:
        assert isinstance(data, list)


def test_dynamic_parameter_sets_are_a_catalogue_kind(catalog_copy):
    cat = load_catalog(catalog_copy)
    assert cat.names("dynamic") == ["default"]
    params = cat.dynamic("default")
    assert params.name == "default" and params.relief_pressure_pa == 400e5  # bar -> Pa
    assert params.volume_a_m3 == 1.5e-3 and cat.dynamic() == params  # l -> m^3
    with pytest.raises(
        InputError,
        match="defualt: no dynamic parameter set of that name or path; "
        "known: default; did you mean default",
    ):
        cat.dynamic("defualt")


def test_segments_are_validated_and_sampled(catalog_copy):
    cat = load_catalog(catalog_copy)
    sampled = cat.segments("paper-120s")
    assert sampled.equals(cat.segments(catalog_copy / "cycles" / "paper-120s.segments.toml"))
    assert len(sampled) == 1201 and sampled["gear"].dtype == int
    # a gear between whole numbers, where the points ramp instead of stepping
    edit(
        catalog_copy / "cycles" / "paper-120s.segments.toml",
        "[6.25, 1], [6.25, 2]",
        "[6.25, 1], [8.25, 2]",
    )
    problems = [str(p).replace(f"{catalog_copy}/", "") for p in read_catalog(catalog_copy).problems]
    assert problems == [
        "cycles/paper-120s.segments.toml:12: gear: must be a whole number "
        "(sampled at t = 6.3 s) (found 1.025)"
    ]


def test_check_covers_the_dynamic_parameter_sets(catalog_copy, capsys):
    path = catalog_copy / "dynamic" / "default.toml"
    path.write_text(path.read_text().replace('name = "default"', 'name = "other"', 1))
    assert main(["catalog", "check", str(catalog_copy)]) == 1
    assert "dynamic/default.toml:" in capsys.readouterr().out


def test_design_tooth_keys_are_validated(catalog_copy, capsys):
    """A design file may give its planetary as built (topology and z_S, z_P, z_R, all three or
    none); a bad one is named by file, line and field, a good one reaches the Design."""
    pst = catalog_copy / "designs" / "paper-pst.toml"
    edit(
        pst,
        "split_ratio_2 = 1.0",
        'split_ratio_2 = 1.0\ntopology = "sun-on-s"\n'
        "sun_teeth = 30\nplanet_teeth = 20\nring_teeth = 70",
    )
    d = load_catalog(catalog_copy).design("paper-pst")
    assert (d.topology, d.sun_teeth, d.planet_teeth, d.ring_teeth) == ("sun-on-s", 30, 20, 70)
    assert d.sun_teeth_2 is None
    edit(pst, "planet_teeth = 20", "planet_teeth = -2")
    edit(pst, 'topology = "sun-on-s"', 'topology = "sun-on-r"')
    code, lines = check(catalog_copy, capsys)
    assert any(
        line.startswith("designs/paper-pst.toml:16: planet_teeth: ") and "-2" in line
        for line in lines
    ), lines
    assert any(line.startswith("designs/paper-pst.toml:14: topology: ") for line in lines), lines
    edit(pst, "planet_teeth = -2\n", "")
    code, lines = check(catalog_copy, capsys)
    assert any(
        "planet_teeth: missing: give all of sun_teeth, planet_teeth, ring_teeth or none" in line
        for line in lines
    ), lines
