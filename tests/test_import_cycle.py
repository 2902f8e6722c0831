"""``pstopt catalog import-cycle``: a measured log (noise, jitter, repeated and swapped stamps, a
gap) imported back into a cycle that the catalogue's checker accepts and that follows the clean
cycle it was made from; bad input named by file, line and field.

The log is ``v-loading-27s`` (forward and reverse, work hydraulics) sampled at 20 Hz, speed in
m/s without sign plus a direction signal, work power as pump pressure [bar] and flow [L/min].
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pstopt.catalog import load_catalog
from pstopt.catalog.import_log import BAR_LPM_PER_KW, import_cycle, write_cycle
from pstopt.catalog.schemas import CycleTable
from pstopt.catalog.validate import read_item, read_table
from pstopt.cli import main
from pstopt.errors import InputError

CLEAN = "v-loading-27s"
LOG_RATE_HZ = 20.0
SPEED_NOISE_KMH = 0.15  # sensor noise, 1 sigma [km/h]
JITTER_S = 0.003  # time-stamp jitter, 1 sigma [s]
PRESSURE_BAR = 180.0  # mean pump pressure of the log [bar]
GAP = (20.6, 21.4)  # no samples logged in between [s] (a standstill): 0.8 s + 1 step

MAPPING = """\
source = "test log: v-loading-27s at 20 Hz with noise"
[time]
column = "t_ms"
unit = "ms"
[speed]
column = "v_abs_mps"
unit = "m/s"
[direction]
column = "dir"
reverse = [-1]
[work]
pressure_column = "p_pump_bar"
flow_column = "q_pump_lpm"
[clean]
gap_s = 0.5
gaps = "bridge"
[load]
rolling_resistance = [[0, 0.08]]
pull_n = [[0, 0], [2.5, 0], [2.5, 25000], [6.5, 25000], [6.5, 0]]
cargo_kg = [[0, 0], [2.5, 0], [6.5, 3000], [17.5, 3000], [20.5, 0]]
"""


def build_log(clean: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """The clean cycle as a 20 Hz log: noisy unsigned speed [m/s] + direction, pressure and
    flow, jittered stamps [ms], 3 repeated rows, 2 swapped pairs and a gap."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, clean["time_s"].iloc[-1] + 1e-9, 1.0 / LOG_RATE_HZ)
    t[1:-1] += rng.normal(0.0, JITTER_S, len(t) - 2)
    t = t[(t < GAP[0]) | (t > GAP[1])]
    v = np.interp(t, clean["time_s"], clean["speed_kmh"])
    work = np.interp(t, clean["time_s"], clean["work_power_kw"])
    pressure = PRESSURE_BAR + rng.normal(0.0, 5.0, len(t))
    flow = work * BAR_LPM_PER_KW / PRESSURE_BAR + rng.normal(0.0, 0.5, len(t))
    log = pd.DataFrame(
        {
            "t_ms": np.round(t * 1e3, 1),
            "v_abs_mps": np.abs(v + rng.normal(0.0, SPEED_NOISE_KMH, len(t))) / 3.6,
            "dir": np.where(v < 0, -1, 1),
            "p_pump_bar": pressure,
            "q_pump_lpm": flow,
            "joystick": rng.uniform(size=len(t)),
        }
    )
    log = pd.concat([log, log.iloc[[40, 41, 300]]]).sort_index(kind="stable")  # repeated
    rows = np.arange(len(log))
    rows[[100, 101]], rows[[250, 251]] = rows[[101, 100]], rows[[251, 250]]  # swapped
    return log.iloc[rows].reset_index(drop=True)


@pytest.fixture(scope="module")
def clean_cycle():
    return load_catalog().cycle(CLEAN)


@pytest.fixture
def files(tmp_path, clean_cycle):
    log, mapping = tmp_path / "log.csv", tmp_path / "map.toml"
    build_log(clean_cycle).to_csv(log, index=False)
    mapping.write_text(MAPPING)
    return log, mapping, tmp_path / "imported.csv"


@pytest.fixture
def imported(files):
    log, mapping, out = files
    write_cycle(import_cycle(log, mapping), out)
    return out


def test_imported_cycle_passes_the_catalogue_check(imported):
    table, problems = read_item("cycles", imported)  # as the catalogue reads a cycle file
    assert problems == [] and len(table) == 271
    assert table["time_s"].iloc[1] == pytest.approx(0.1)
    assert "gear" not in table  # the vehicle's shift rule gives it


def test_imported_speed_and_work_follow_the_clean_cycle(imported, clean_cycle):
    table, _ = read_table(imported, CycleTable)
    n = min(len(table), len(clean_cycle))
    error = table["speed_kmh"].to_numpy()[:n] - clean_cycle["speed_kmh"].to_numpy()[:n]
    assert np.sqrt(np.mean(error**2)) < 0.15  # [km/h]; measured 0.064
    assert np.max(np.abs(error)) < 0.8  # at the ramps' corners; measured 0.34
    # the noise does not make the machine creep: standstills stay standstill
    still = clean_cycle["speed_kmh"].to_numpy()[:n] == 0
    assert np.mean(table["speed_kmh"].to_numpy()[:n][still] == 0) > 0.8  # measured 0.99
    # reversing legs are signed by the direction signal
    assert table["speed_kmh"].min() == pytest.approx(-8.0, abs=0.5)
    work = table["work_power_kw"].to_numpy()[:n] - clean_cycle["work_power_kw"].to_numpy()[:n]
    assert np.median(np.abs(work)) < 0.3  # [kW], from p Q / 600


def test_header_says_where_each_column_came_from(imported):
    header = [line for line in imported.read_text().splitlines() if line.startswith("#")]
    text = "\n".join(header)
    assert "3 rows dropped" in text  # the repeated stamps
    assert "2 time stamps were earlier" in text  # the swapped pairs
    assert "gaps longer than 0.5 s: 1, bridged" in text
    assert 'speed_kmh: log column "v_abs_mps" [m/s], signed by "dir"' in text
    assert 'work_power_kw: derived: p Q / 600 from "p_pump_bar"' in text
    assert "pull_n: load profile of map.toml" in text
    assert "slope: load profile of map.toml [load] slope (default, *assumed*)" in text
    assert "Butterworth low-pass of order 2 at 1 Hz" in text


def test_cli_prints_the_sources_and_writes_the_file(files, capsys):
    log, mapping, out = files
    assert (
        main(
            [
                "catalog",
                "import-cycle",
                str(log),
                "--mapping",
                str(mapping),
                "--out",
                str(out),
                "--step",
                "0.2",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "gear: none in the log: the vehicle's shift rule gives it" in printed
    assert f"wrote {out}" in printed
    table, problems = read_table(out, CycleTable)
    assert problems == [] and table["time_s"].iloc[1] == pytest.approx(0.2)


def _error(log, mapping, **kw) -> str:
    with pytest.raises(InputError) as exc:
        import_cycle(log, mapping, **kw)
    assert len(exc.value.problems) >= 1
    return str(exc.value.problems[0])


def test_a_gap_is_refused_by_default_naming_its_row(files):
    log, mapping, _ = files
    mapping.write_text(MAPPING.replace('gaps = "bridge"\n', ""))
    message = _error(log, mapping)
    assert message.startswith(f"{log}:") and "t_ms: gap of" in message
    line = int(message.split(":")[1])
    stamp = float(log.read_text().splitlines()[line - 1].split(",")[0]) / 1e3
    assert stamp > GAP[1]  # the row after the gap


def test_a_missing_column_is_named(files):
    log, mapping, _ = files
    mapping.write_text(MAPPING.replace('"p_pump_bar"', '"p_bar"'))
    assert _error(log, mapping) == (
        f"{log}:1: p_bar: missing column (mapping key work.pressure_column)"
    )


def test_a_non_numeric_value_is_named_by_line_and_column(files):
    log, mapping, _ = files
    lines = log.read_text().splitlines()
    cells = lines[9].split(",")
    cells[1] = "n/a"
    lines[9] = ",".join(cells)
    log.write_text("\n".join(lines) + "\n")
    assert _error(log, mapping) == f"{log}:10: v_abs_mps: must be a number (found 'n/a')"


@pytest.mark.parametrize(
    "change, key",
    [
        (('unit = "m/s"', 'unit = "mph"'), "speed.unit"),
        (("gap_s = 0.5", "gap_s = -1"), "clean.gap_s"),
        (("[clean]", "[clean]\nfilter_hz = 6"), "clean.filter_hz"),
        (("[clean]", "[clean]\nfiltre_hz = 1"), "clean.filtre_hz"),
        (
            ("rolling_resistance = [[0, 0.08]]", "rolling_resistance = [[1, 0.08]]"),
            "load.rolling_resistance",
        ),
        (('flow_column = "q_pump_lpm"\n', ""), "work"),
    ],
)
def test_a_wrong_mapping_key_is_named_by_line(files, change, key):
    log, mapping, _ = files
    text = MAPPING.replace(*change)
    mapping.write_text(text)
    message = _error(log, mapping)
    where, line, field = message.split(":")[:3]
    assert where == str(mapping) and field.strip() == key
    shown = text.splitlines()[int(line) - 1]
    assert key.rpartition(".")[2] in shown or shown.startswith(f"[{key}")


def test_a_logged_gear_must_be_whole(tmp_path):
    catalog = load_catalog()
    log = build_rpm_log(catalog.cycle("paper-120s"), 0.617)
    log["gear"] = log["gear"].astype(float)
    log.loc[30, "gear"] = 1.5
    log.to_csv(tmp_path / "log.csv", index=False)
    (tmp_path / "map.toml").write_text(paper_mapping())
    assert _error(tmp_path / "log.csv", tmp_path / "map.toml", rolling_radius_m=0.617) == (
        f"{tmp_path / 'log.csv'}:32: gear: a gear must be a whole number >= 1 (found 1.5)"
    )


def test_wheel_rpm_needs_a_rolling_radius(files):
    log, mapping, _ = files
    mapping.write_text(MAPPING.replace('unit = "m/s"', 'unit = "rpm"'))
    assert "speed.unit: wheel rpm needs the vehicle's rolling radius" in _error(log, mapping)
    cycle = import_cycle(log, mapping, rolling_radius_m=0.617)
    assert "x rolling radius 0.617 m" in cycle.sources["speed_kmh"]


# --- a second log: paper-120s with a gear signal and wheel rpm, its load profile verbatim ----

PAPER_GAP = (61.0, 62.6)  # during the stop before loading [s]


def build_rpm_log(clean: pd.DataFrame, radius_m: float, seed: int = 1) -> pd.DataFrame:
    """paper-120s as a 20 Hz log in seconds: noisy wheel rpm, the gear, a joystick, repeated
    and swapped stamps and a 1.6 s gap."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, clean["time_s"].iloc[-1] + 1e-9, 1.0 / LOG_RATE_HZ)
    t[1:-1] += rng.normal(0.0, JITTER_S, len(t) - 2)
    t = t[(t < PAPER_GAP[0]) | (t > PAPER_GAP[1])]
    kmh = np.interp(t, clean["time_s"], clean["speed_kmh"]) + rng.normal(0, SPEED_NOISE_KMH, len(t))
    gear = clean["gear"].to_numpy()[np.searchsorted(clean["time_s"], t, side="right") - 1]
    log = pd.DataFrame(
        {
            "time": np.round(t, 4),
            "wheel_rpm": np.abs(kmh) / 3.6 / radius_m * 60 / (2 * np.pi),
            "gear": gear,
            "joystick": rng.uniform(size=len(t)),
        }
    )
    log = pd.concat([log, log.iloc[[10, 500]]]).sort_index(kind="stable")
    rows = np.arange(len(log))
    rows[[700, 701]] = rows[[701, 700]]
    return log.iloc[rows].reset_index(drop=True)


def paper_mapping() -> str:
    """The mapping of the rpm log: its [load] the segments file's lists as they are."""
    import tomllib

    from pstopt.catalog.loader import DEFAULT_CATALOG_DIR

    segments = tomllib.loads(
        (DEFAULT_CATALOG_DIR / "cycles" / "paper-120s.segments.toml").read_text()
    )
    load = "\n".join(
        f"{key} = {segments[key]}" for key in ("rolling_resistance", "slope", "pull_n", "cargo_kg")
    )
    return (
        '[time]\ncolumn = "time"\nunit = "s"\n[speed]\ncolumn = "wheel_rpm"\nunit = "rpm"\n'
        '[gear]\ncolumn = "gear"\n[clean]\ngaps = "bridge"\n[load]\n' + load + "\n"
    )


#: Engine energy on the imported cycle over that on the clean one, minus 1 [%], as measured
#: (seeded logs, the default 1 Hz filter): (cycle, design) -> shift.
ENGINE_ENERGY_SHIFT_PCT = {
    ("v-loading-27s", "paper-hst"): -0.700,
    ("v-loading-27s", "paper-pst"): -0.794,
    ("paper-120s", "paper-hst"): -0.296,
    ("paper-120s", "paper-pst"): -0.316,
}
#: Peak engine load, (clean, imported) [-]: the net energy hardly moves, the peak does. The
#: filter rounds v-loading-27s's accelerations (paper-hst, just over its full-load curve on the
#: clean cycle, is under it imported) and lets some noise through at 40 km/h on paper-120s.
MAX_ENGINE_LOAD = {
    ("v-loading-27s", "paper-hst"): (1.013, 0.911),
    ("v-loading-27s", "paper-pst"): (0.908, 0.825),
    ("paper-120s", "paper-hst"): (1.013, 1.078),
    ("paper-120s", "paper-pst"): (0.914, 0.950),
}


def test_the_filter_moves_the_engine_energy_of_the_paper_designs_by_under_1_percent(tmp_path):
    from pstopt.simulate.designs import simulate_designs

    catalog = load_catalog()
    designs = [catalog.design("paper-hst"), catalog.design("paper-pst")]
    radius = catalog.vehicle("paper-10t").rolling_radius_m
    logs = {
        "v-loading-27s": (build_log(catalog.cycle("v-loading-27s")), MAPPING),
        "paper-120s": (build_rpm_log(catalog.cycle("paper-120s"), radius), paper_mapping()),
    }
    measured, loads = {}, {}
    for cycle, (log, mapping) in logs.items():
        log.to_csv(tmp_path / "log.csv", index=False)
        (tmp_path / "map.toml").write_text(mapping)
        out = write_cycle(
            import_cycle(tmp_path / "log.csv", tmp_path / "map.toml", rolling_radius_m=radius),
            tmp_path / f"{cycle}.csv",
        )
        clean, _ = simulate_designs(designs, catalog, cycle)
        imported, _ = simulate_designs(designs, catalog, str(out))
        for c, i in zip(clean.itertuples(), imported.itertuples()):
            measured[cycle, c.name] = 100 * (i.engine_energy_kj / c.engine_energy_kj - 1)
            loads[cycle, c.name] = (c.max_engine_load, i.max_engine_load)
    print(measured, loads)
    for key, shift in measured.items():
        assert abs(shift) < 1.0
        assert shift == pytest.approx(ENGINE_ENERGY_SHIFT_PCT[key], abs=0.02)
    for key, peaks in MAX_ENGINE_LOAD.items():
        assert loads[key] == pytest.approx(peaks, abs=1e-3)


def test_catalog_check_accepts_the_imported_cycle_in_a_workspace(imported, tmp_path, capsys):
    workspace = tmp_path / "ws"
    assert main(["init", str(workspace)]) == 0
    (workspace / "catalog" / "cycles").mkdir(exist_ok=True)
    (workspace / "catalog" / "cycles" / "my-log.csv").write_text(imported.read_text())
    capsys.readouterr()
    assert main(["catalog", "check", str(workspace)]) == 0
    assert "catalog OK" in capsys.readouterr().out
    assert "my-log" in load_catalog(workspace).names("cycles")


def test_a_wrongly_mapped_text_column_is_named_briefly(files):
    log, mapping, _ = files
    text = log.read_text().splitlines()
    text = [text[0]] + [",".join(["x", *line.split(",")[1:]]) for line in text[1:]]
    log.write_text("\n".join(text) + "\n")
    with pytest.raises(InputError) as exc:
        import_cycle(log, mapping)
    problems = exc.value.problems
    assert len(problems) == 6 and str(problems[0]) == f"{log}:2: t_ms: must be a number (found 'x')"
    assert problems[-1].message.startswith(f"and {len(text) - 1 - 5} more")
