"""Cycles closer to the field (issue 10): gears from the vehicle's shift rule where a cycle has no
gear column, the work-hydraulics power column, and the two shipped field cycles
(``v-loading-27s``, ``load-carry-90m``).

Measured, for the record (paper-10t, jd-4045-90kw, default dynamic set at 1 ms):
v-loading-27s: quasi-static engine energy paper-hst 421.6 kJ, paper-pst 388.3 kJ (no work
power yet); dynamic 673.6 / 639.2 kJ of which 252.0 kJ work hydraulics. load-carry-90m:
quasi-static 952.7 / 883.9 kJ; dynamic 1303.8 / 1260.4 kJ of which 369.2 kJ work hydraulics.
All four feasible in both models.
"""

import math
import re
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pstopt.simulate.cycles import wheel_energy_kj
from pstopt.simulate.quasistatic import LOSS_NAMES
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from pstopt.catalog import load_catalog
from pstopt.catalog.validate import sample_segments
from pstopt.catalog.validate import read_catalog
from pstopt.cli import main
from pstopt.errors import InputError
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.cycles import (
    road_load,
    sample_gears,
    sample_work_power_w,
    shift_gears,
    wheel_energy_kj,
    work_energy_kj,
)
from pstopt.simulate.dynamic import DynamicScenario, run_dynamic
from pstopt.simulate.quasistatic import Scenario, simulate_batch

PSTOPT = Path(sys.executable).with_name("pstopt")
CAT = load_catalog()
VEHICLE = CAT.vehicle("paper-10t")
ENGINE = CAT.engine("jd-4045-90kw")
PAPER = [CAT.design("paper-hst"), CAT.design("paper-pst")]
FIELD = ("v-loading-27s", "load-carry-90m")
TYRE_TURN_M = 2 * math.pi * VEHICLE.rolling_radius_m


def reference_gears(speed_kmh, up, down):
    """The shift rule as a plain loop, sample by sample (the definition)."""
    gear, out = 1, []
    for v in np.abs(speed_kmh):
        while gear <= len(up) and v >= up[gear - 1]:
            gear += 1
        while gear > 1 and v <= down[gear - 2]:
            gear -= 1
        out.append(gear)
    return np.array(out)


# --- the shift rule ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "speeds, up, down, gears",
    [
        # the paper's rule: up at 10 km/h, down only at standstill
        ([0, 5, 9.9, 10, 12, 9, 5, 1, 0, 3, 11], (10,), (0,), [1, 1, 1, 2, 2, 2, 2, 2, 1, 1, 2]),
        # hysteresis: down at 6, so 7 and 9 on the way up again stay in gear 1
        ([0, 5, 10, 12, 9, 6.5, 6, 7, 9, 10.5], (10,), (6,), [1, 1, 2, 2, 2, 2, 1, 1, 1, 2]),
        # reversing: the speed's magnitude counts
        ([0, -4, -10, -12, -7, 0], (10,), (5,), [1, 1, 2, 2, 2, 1]),
        # three gears, each shift with its own hysteresis band
        ([0, 12, 22, 17, 14, 8, 5, 21], (10, 20), (6, 15), [1, 2, 3, 3, 2, 2, 1, 3]),
        # a log that starts moving already above the upshift speed
        ([15, 12, 3], (10,), (4,), [2, 2, 1]),
    ],
)
def test_shift_rule_by_hand(speeds, up, down, gears):
    assert_array_equal(shift_gears(speeds, up, down), gears)
    assert_array_equal(reference_gears(speeds, up, down), gears)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-40, 40, allow_nan=False), min_size=1, max_size=200),
    st.sampled_from([((10.0,), (0.0,)), ((10.0,), (7.0,)), ((8.0, 18.0), (5.0, 14.0))]),
)
def test_vectorised_shift_rule_is_the_loop(speeds, rule):
    assert_array_equal(shift_gears(speeds, *rule), reference_gears(speeds, *rule))


def test_vehicle_shift_rule_from_its_file_and_default():
    assert VEHICLE.shift_rule_kmh == ((10.0,), (0.0,))  # paper Section 5, explicit in the file
    from dataclasses import replace

    old = replace(VEHICLE, upshift_speeds_kmh=(), downshift_speeds_kmh=())  # a file without them
    assert old.shift_rule_kmh == ((VEHICLE.shift_speed_kmh,), (0.0,))


@pytest.mark.parametrize(
    "keys, expected",
    [
        (
            "upshift_speeds_kmh = [10.0]\ndownshift_speeds_kmh = [10.0]\n",
            "downshift_speeds_kmh: every item must be below its upshift speed (10) (hysteresis) (found 10.0)",
        ),
        (
            "upshift_speeds_kmh = [10.0]\ndownshift_speeds_kmh = [0.0, 5.0]\n",
            "downshift_speeds_kmh: needs one speed per upshift speed (1) (found [0.0, 5.0])",
        ),
        (
            "upshift_speeds_kmh = [12.0]\n",
            "upshift_speeds_kmh: the first item must be <= shift_speed_kmh (10) (found 12.0)",
        ),
        ("upshift_speeds_kmh = [10.0, 8.0]\n", "upshift_speeds_kmh: must increase strictly"),
        ("downshift_speeds_kmh = [-1.0]\n", "downshift_speeds_kmh: every item must be >= 0"),
    ],
)
def test_bad_shift_rule_is_named_by_line(catalog_copy, keys, expected):
    path = catalog_copy / "vehicles" / "paper-10t.toml"
    text = re.sub(r"^(up|down)shift_speeds_kmh = .*\n", "", path.read_text(), flags=re.M)
    text = text.replace("max_slope =", keys + "max_slope =")
    path.write_text(text)
    key = expected.split(":")[0]
    line = next(i for i, s in enumerate(text.splitlines(), 1) if s.startswith(key + " ="))
    problems = [str(p).replace(f"{catalog_copy}/", "") for p in read_catalog(catalog_copy).problems]
    assert any(p.startswith(f"vehicles/paper-10t.toml:{line}: {expected}") for p in problems), (
        problems
    )


# --- a cycle without a gear column ---------------------------------------------------------


def test_gearless_cycle_equals_the_cycle_with_its_gears_written_out():
    """paper-120s: its gear column is the paper's rule (up at 10 km/h, down at standstill)."""
    cycle = CAT.cycle("paper-120s")
    gearless = cycle.drop(columns="gear")
    assert_array_equal(sample_gears(gearless, VEHICLE), cycle["gear"])
    a, b = road_load(cycle, VEHICLE), road_load(gearless, VEHICLE)
    for name in (
        "dt_s",
        "wheel_speed_radps",
        "wheel_torque_nm",
        "gear_index",
        "moving",
        "work_power_w",
    ):
        assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    batch = batch_from_designs(PAPER, CAT)
    with_gears = simulate_batch(batch, Scenario.build(cycle, VEHICLE, ENGINE))
    without = simulate_batch(batch, Scenario.build(gearless, VEHICLE, ENGINE))
    pd.testing.assert_frame_equal(with_gears, without)
    dyn = DynamicScenario.build(gearless, VEHICLE, ENGINE)
    assert_array_equal(dyn.gear_index, cycle["gear"].to_numpy() - 1)


def test_gearless_segments_file_samples_and_checks(catalog_copy, capsys):
    path = catalog_copy / "cycles" / "paper-120s.segments.toml"
    text = path.read_text()
    path.write_text(re.sub(r"^gear = .*\n", "", text, flags=re.M))
    (catalog_copy / "cycles" / "paper-120s.csv").write_text(
        CAT.cycle("paper-120s").drop(columns="gear").to_csv(index=False)
    )
    cat = load_catalog(catalog_copy)
    sampled = cat.segments("paper-120s")
    assert "gear" not in sampled and "gear" not in cat.cycle("paper-120s")
    assert_array_equal(sample_gears(sampled, VEHICLE), CAT.cycle("paper-120s")["gear"])
    assert main(["catalog", "check", str(catalog_copy)]) == 0
    assert main(["catalog", "list", "cycles", "--catalog", str(catalog_copy)]) == 0
    assert "vehicle's" in capsys.readouterr().out


# --- the work-hydraulics power column ------------------------------------------------------


def test_work_power_is_per_interval_from_its_first_sample():
    cycle = pd.DataFrame(
        {
            "time_s": [0.0, 1.0, 2.0, 4.0],
            "speed_kmh": [0.0, 2.0, 2.0, 0.0],
            "rolling_resistance": 0.08,
            "slope": 0.0,
            "pull_n": 0.0,
            "cargo_kg": 0.0,
            "work_power_kw": [5.0, 10.0, 0.0, 7.0],
        }
    )
    load = road_load(cycle, VEHICLE)
    assert_array_equal(load.work_power_w, [5e3, 10e3, 0.0])
    assert work_energy_kj(load) == pytest.approx(5 + 10)
    assert_array_equal(road_load(cycle.drop(columns="work_power_kw"), VEHICLE).work_power_w, 0.0)


@pytest.mark.parametrize("value", [-1.0, np.nan, np.inf, "lots"])
def test_bad_work_power_in_a_table_is_bad_input(value):
    cycle = CAT.cycle("short-loading-40s").drop(columns="gear")
    cycle["work_power_kw"] = 2.0
    cycle["work_power_kw"] = cycle["work_power_kw"].astype(object)
    cycle.loc[7, "work_power_kw"] = value
    with pytest.raises(InputError) as raised:
        road_load(cycle, VEHICLE)
    (line,) = str(raised.value).splitlines()
    assert line.startswith("cycle: work_power_kw: must be a finite number >= 0 (row 7)")
    with pytest.raises(InputError):
        sample_work_power_w(cycle)


# (the cell as written, what the check says at its line)
BAD_CELLS = [
    ("-5", "work_power_kw: must be >= 0 (found '-5')"),
    ("nan", "work_power_kw: must be a number (found 'nan')"),
    ("inf", "work_power_kw: must be a number (found 'inf')"),
    ("fast", "work_power_kw: must be a number (found 'fast')"),
    ("", "work_power_kw: missing value"),
]


@pytest.mark.parametrize("cell, expected", BAD_CELLS)
def test_bad_work_power_in_a_file_is_named_by_file_and_line(catalog_copy, cell, expected):
    path = catalog_copy / "cycles" / "v-loading-27s.csv"
    lines = path.read_text().splitlines(keepends=True)
    fields = lines[5].rstrip("\n").split(",")
    fields[-1] = cell
    lines[5] = ",".join(fields) + "\n"
    path.write_text("".join(lines))
    problems = [str(p).replace(f"{catalog_copy}/", "") for p in read_catalog(catalog_copy).problems]
    assert problems == [f"cycles/v-loading-27s.csv:6: {expected}"]
    with pytest.raises(InputError):
        load_catalog(catalog_copy)
    run = subprocess.run(
        [str(PSTOPT), "catalog", "check", str(catalog_copy)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 1 and "Traceback" not in run.stdout + run.stderr
    assert f"cycles/v-loading-27s.csv:6: {expected}" in run.stdout + run.stderr


def test_bad_work_power_in_a_segments_file_is_named_at_its_key(catalog_copy):
    path = catalog_copy / "cycles" / "v-loading-27s.segments.toml"
    text = path.read_text()
    path.write_text(text.replace("[17.5, 3], [20.5, 3]", "[17.5, -3], [20.5, 3]"))
    line = next(
        i for i, s in enumerate(path.read_text().splitlines(), 1) if s.startswith("work_power_kw =")
    )
    problems = [str(p).replace(f"{catalog_copy}/", "") for p in read_catalog(catalog_copy).problems]
    assert problems == [
        f"cycles/v-loading-27s.segments.toml:{line}: work_power_kw: must be >= 0 "
        "(sampled at t = 17.5 s) (found -3.0)"
    ]


# --- energy: the quasi-static statement (wiring by the lead) and the dynamic model ----------

P_WORK_KW = 10.0


def constant_work(cycle_name: str, kw: float) -> pd.DataFrame:
    cycle = CAT.cycle(cycle_name).copy()
    cycle["work_power_kw"] = kw
    return cycle


def test_quasistatic_engine_energy_rises_by_the_work_energy():
    """At constant engine speed omega_E the engine torque rises by P / omega_E in every interval.
    On paper-120s (the engine never absorbs braking power) the engine energy rises by exactly
    P x duration and the wheels' energy is unchanged; on v-loading-27s, where it brakes through
    the transmission and may now absorb its drag plus the work load, engine energy net of what
    it absorbs = wheel demand + losses + brakes + work, to rounding."""
    batch = batch_from_designs(PAPER, CAT)
    base = simulate_batch(batch, Scenario.build(constant_work("paper-120s", 0.0), VEHICLE, ENGINE))
    more = simulate_batch(
        batch, Scenario.build(constant_work("paper-120s", P_WORK_KW), VEHICLE, ENGINE)
    )
    duration = float(CAT.cycle("paper-120s")["time_s"].iloc[-1])
    # the engine absorbs a little only where the rotating parts slow down at a shift: there
    # the work load takes it first (the rise falls short by at most what it absorbed)
    absorbed = base["engine_absorbed_kj"]
    assert (absorbed < 0.1).all()
    rise = more["engine_energy_kj"] - base["engine_energy_kj"]
    assert (rise <= P_WORK_KW * duration + 1e-9).all()
    assert (rise >= P_WORK_KW * duration - absorbed - 1e-9).all()
    assert_allclose(more["work_energy_kj"], P_WORK_KW * duration, rtol=1e-12)
    assert_allclose(more["wheel_energy_kj"], base["wheel_energy_kj"], rtol=1e-12)
    scenario = Scenario.build(constant_work("v-loading-27s", P_WORK_KW), VEHICLE, ENGINE)
    res = simulate_batch(batch, scenario)
    idle = simulate_batch(
        batch, Scenario.build(constant_work("v-loading-27s", 0.0), VEHICLE, ENGINE)
    )
    # (the paper's HST, at its engine's limit on paper-120s, exceeds it here: still balanced)
    assert res["feasible"].iloc[1] and (idle["engine_absorbed_kj"] > 0).all()
    # the work load takes braking power that the service brakes took before
    assert (res["brake_energy_kj"] <= idle["brake_energy_kj"] + 1e-9).all()
    losses = res[[f"loss_{n}_kj" for n in LOSS_NAMES]].sum(axis=1)
    spent = (
        wheel_energy_kj(scenario.load)
        + losses
        + res["brake_energy_kj"]
        + res["work_energy_kj"]
        + res["rotating_energy_kj"]
    )
    assert_allclose(res["engine_energy_kj"] - res["engine_absorbed_kj"], spent, rtol=1e-9)


@pytest.fixture(scope="module")
def dynamic_pair():
    batch = batch_from_designs(PAPER, CAT)
    runs = [
        run_dynamic(
            batch,
            DynamicScenario.build(constant_work("v-loading-27s", kw), VEHICLE, ENGINE),
            CAT.dynamic("default"),
        ).results.set_index("name")
        for kw in (0.0, P_WORK_KW)
    ]
    return runs


def test_dynamic_engine_energy_rises_by_the_work_energy(dynamic_pair):
    """The engine shaft carries P / omega_E more. Its work is P x duration up to the engine
    speed's excursions (Twork omega_mid over a step telescopes to (P dt / 2) ln(omega_end /
    omega_start): below 1e-6 here). The net engine work (out less absorbed) rises by it within
    0.5 %: the PID holds the set speed, so the transmission's losses move only with the small
    speed transients (measured 1e-4). The positive part alone rises by less, by the braking
    energy the engine absorbed before and the work hydraulics now take (11 kJ on
    short-loading-40s for paper-pst), so the net is compared."""
    base, more = dynamic_pair
    duration = float(CAT.cycle("v-loading-27s")["time_s"].iloc[-1])
    work = P_WORK_KW * duration
    assert base["feasible"].all() and more["feasible"].all()
    assert_allclose(base["work_energy_kj"], 0.0)
    assert_allclose(more["work_energy_kj"], work, rtol=1e-5)
    net = lambda r: r["engine_energy_kj"] - r["engine_absorbed_kj"]  # noqa: E731
    assert_allclose(net(more) - net(base), work, rtol=5e-3)
    assert_allclose(more["wheel_energy_kj"], base["wheel_energy_kj"], rtol=1e-3)
    assert (more["balance_residual"].abs() < 1e-3).all()  # the balance still closes
    assert (more["fuel_kg"] > base["fuel_kg"]).all()


# --- the shipped field cycles --------------------------------------------------------------


@pytest.mark.parametrize("name", FIELD)
def test_field_cycles_load_without_gears_and_with_work_power(name):
    cycle = CAT.cycle(name)
    assert "gear" not in cycle and (cycle["work_power_kw"] >= 0).all()
    sampled = sample_segments(Path(CAT.root) / "cycles" / f"{name}.segments.toml")
    assert list(cycle.columns) == list(sampled.columns)
    assert_allclose(cycle.to_numpy(float), sampled.to_numpy(float), atol=1e-3)


def phases(name: str):
    """The phase table of a segments file's comments: (start, end, text, stated leg distance [m]
    or None) for each line ``#  N name  t0-t1 ...``."""
    text = (Path(CAT.root) / "cycles" / f"{name}.segments.toml").read_text()
    rows = []
    for line in text.splitlines():
        match = re.match(r"#\s+[\d-]\s+\w+(?: \w+)?\s+(\d+\.\d)-\s*(\d+\.\d)\s+(.*)$", line)
        if match:
            distance = re.search(r"(\d+\.\d+) m(?:\s+\[\w+\])?$", match.group(3))
            rows.append(
                (
                    float(match.group(1)),
                    float(match.group(2)),
                    match.group(3),
                    None if distance is None else float(distance.group(1)),
                )
            )
    return rows


@pytest.mark.parametrize("name", FIELD)
def test_field_cycles_follow_their_stated_phases(name):
    """The phase tables in the files' comments tile the cycle, each stated distance is what the
    speed integrates to over that phase, and standstill phases stand still."""
    cycle = CAT.cycle(name)
    t, v = cycle["time_s"].to_numpy(), cycle["speed_kmh"].to_numpy() / 3.6
    rows = phases(name)
    assert len(rows) >= 8
    assert rows[0][0] == 0.0 and rows[-1][1] == pytest.approx(t[-1])
    assert all(a[1] == b[0] for a, b in zip(rows, rows[1:]))  # no gaps, no overlaps
    for start, end, text, distance in rows:
        sel = (t >= start - 1e-9) & (t <= end + 1e-9)
        travelled = np.trapezoid(v[sel], t[sel])
        if distance is not None:
            assert abs(travelled) == pytest.approx(distance, abs=0.006), (start, text)
        if text.startswith("standstill"):
            assert np.all(v[sel] == 0.0), (start, text)


def leg(cycle, start, end):
    t, v = cycle["time_s"].to_numpy(), cycle["speed_kmh"].to_numpy() / 3.6
    sel = (t >= start - 1e-9) & (t <= end + 1e-9)
    return float(np.trapezoid(v[sel], t[sel]))


def test_v_loading_matches_the_published_v_cycle():
    cycle = CAT.cycle("v-loading-27s")
    speed = cycle["speed_kmh"]
    assert 27.0 <= cycle["time_s"].iloc[-1] <= 33.0  # Cat handbook 0.45-0.55 min
    legs = [leg(cycle, 0, 6.5), leg(cycle, 7.5, 12), leg(cycle, 13, 17.5), leg(cycle, 21.5, 26)]
    assert all(abs(d) <= 1.5 * TYRE_TURN_M for d in legs)  # Cat: <= 1.5 tyre turns
    assert sum(legs) == pytest.approx(0.0, abs=1e-9)  # back where it started
    assert 5.0 <= speed[cycle["time_s"] <= 2.5].max() <= 10.0  # into the pile at 5-10
    assert 8.0 <= -speed.min() <= 12.0  # reversing at 8-12 km/h
    filling = cycle[cycle["pull_n"] > 0]["time_s"]
    assert 2.0 <= filling.max() - filling.min() + 0.1 <= 5.0  # bucket filling 2-5 s
    assert_array_equal(sample_gears(cycle, VEHICLE), 1)  # Cat: stay in first gear
    assert cycle["cargo_kg"].max() == VEHICLE.max_cargo_kg


def test_load_carry_matches_its_stated_haul():
    cycle = CAT.cycle("load-carry-90m")
    haul, back = leg(cycle, 13, 47), leg(cycle, 56.5, 85.1)
    assert haul == pytest.approx(90.0, abs=0.01) and back == pytest.approx(90.0, abs=0.01)
    assert haul == pytest.approx(300 * 0.3048, rel=0.02)  # the 300 ft example
    during = cycle[(cycle["time_s"] > 13) & (cycle["time_s"] < 47)]
    assert (during["cargo_kg"] == VEHICLE.max_cargo_kg).all()  # carried loaded
    gears = sample_gears(cycle, VEHICLE)
    assert set(gears) == {1, 2} and gears[cycle["speed_kmh"].abs().to_numpy() > 10].min() == 2
    dump = cycle[(cycle["time_s"] >= 47) & (cycle["time_s"] <= 50)]
    assert (dump["speed_kmh"] == 0).all() and dump["cargo_kg"].iloc[-1] == 0  # dump 3 s


@pytest.mark.parametrize("name", FIELD)
@pytest.mark.parametrize("design", ["paper-hst", "paper-pst"])
def test_paper_designs_simulate_the_field_cycles(name, design):
    """Both paper designs run on the field cycles; the PST follows them within every limit. The
    HST, at its engine's full-load curve on paper-120s already, may pass it by a few percent
    where the work hydraulics load the engine while it spins its units up."""
    run = subprocess.run(
        [str(PSTOPT), "simulate", "--design", design, "--cycle", name, "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "Traceback" not in run.stderr
    out = json.loads(run.stdout)
    out = out[0] if isinstance(out, list) else out
    if design == "paper-pst":
        assert out["feasible"], out["reasons"]
    else:
        assert out["feasible"] or (
            all("full-load" in r for r in out["reasons"]) and out["max_engine_load"] < 1.05
        ), out["reasons"]


@pytest.mark.parametrize("name", FIELD)
def test_field_cycles_dynamic_model_feasible_with_their_work_power(name):
    batch = batch_from_designs(PAPER, CAT)
    cycle = CAT.cycle(name)
    scenario = DynamicScenario.build(cycle, VEHICLE, ENGINE, name=name)
    results = run_dynamic(batch, scenario, CAT.dynamic("default")).results
    assert results["feasible"].all() and results["completed"].all()
    assert_allclose(results["work_energy_kj"], work_energy_kj(scenario.quasistatic.load), rtol=1e-4)
    assert wheel_energy_kj(scenario.quasistatic.load) > 0
