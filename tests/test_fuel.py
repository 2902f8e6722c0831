"""Engine fuel: the shipped map reproduces its source table, the Willans extension below it, the
motored engine, the map in the numpy reference and the kernel, hand calculations, the Willans
fallback, bad map files."""

import dataclasses
import re

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import DEFAULT_CATALOG_DIR, load_catalog
from pstopt.cli import main
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.engine import fuel_rate, willans_per_joule
from pstopt.simulate.fuel import WILLANS_FIT_POINTS, boundary_step, engine_fuel_table
from pstopt.simulate.quasistatic import Scenario, design_arrays, evaluate_points, simulate_batch
from pstopt.units import RPM_TO_RADPS

CAT = load_catalog()
ENGINE = CAT.engine("jd-4045-90kw")
WILLANS = dataclasses.replace(ENGINE, fuel_map=None)  # the same engine without its map
VEHICLE = CAT.vehicle("paper-10t")
TABLE = engine_fuel_table(ENGINE)
MAP_CSV = DEFAULT_CATALOG_DIR / "engines" / "heywood-fc-ci119-scaled-90kw.csv"

# Heywood, Internal Combustion Engine Fundamentals (1988), Fig. 15-21, as tabulated in NREL's
# ADVISOR (data file FC_CI119; the header of catalog/data/engines/heywood-fc-ci119-scaled-90kw.csv
# says how it is scaled): BSFC [g/kWh].
SOURCE_RPM = [1000, 1500, 2000, 2500, 3000, 3500]
SOURCE_NM = [120, 140, 180, 220, 260, 300, 340, 380, 420]
SOURCE_BSFC = [
    [250, 242, 230, 225, 224, 224, 225, 225, 225],
    [250, 243, 231, 226, 222, 220, 222.5, 226, 226],
    [254, 248, 235, 228, 225, 221, 222.5, 226, 226],
    [260, 255, 241, 234, 228, 226, 226, 228.5, 228.5],
    [270, 264, 256, 245, 238, 235, 236, 236, 236],
    [280, 275, 270, 263, 255, 249, 247, 246, 246],
]
SPEED_SCALE = 2200 / 3200  # rated 3200 -> 2200 rpm
TORQUE_SCALE = (90 / 119) / SPEED_SCALE  # 119 -> 90 kW


def bsfc(speed_radps, torque_nm):
    return fuel_rate(TABLE, speed_radps, torque_nm) / (speed_radps * torque_nm) * 3.6e9


def test_map_reproduces_the_source_table_at_its_grid_points():
    speed = np.asarray(ENGINE.fuel_map.speed_rpm)
    torque = np.asarray(ENGINE.fuel_map.torque_nm)
    assert_allclose(speed / SPEED_SCALE, SOURCE_RPM, rtol=1e-15)
    assert_allclose(torque / TORQUE_SCALE, SOURCE_NM, atol=5e-4 / TORQUE_SCALE)  # 0.001 N m
    w = speed[:, None] * RPM_TO_RADPS
    assert_allclose(bsfc(w, torque[None, :]), SOURCE_BSFC, rtol=1e-12)


def test_map_padding_is_marked_where_the_source_pads():
    table = pd.read_csv(MAP_CSV, comment="#")
    full_load = dict(zip(SOURCE_RPM, [310, 380, 400, 392, 368, 330]))
    above = (
        table["torque_nm"] / TORQUE_SCALE
        > table["speed_rpm"].div(SPEED_SCALE).round().map(full_load) + 1e-3
    )
    assert (table["source"].str.contains("padding") == above).all()
    assert above.sum() == 11


def test_bilinear_inside_a_cell_by_hand():
    n0, n1 = ENGINE.fuel_map.speed_rpm[3:5]  # 1718.75, 2062.5 rpm
    t0, t1 = ENGINE.fuel_map.torque_nm[2:4]  # 198.014, 242.017 N m
    corner = lambda n, t, b: b * (n * RPM_TO_RADPS * t) / 3.6e9  # noqa: E731  [kg/s]
    r00, r01 = corner(n0, t0, 241), corner(n0, t1, 234)
    r10, r11 = corner(n1, t0, 256), corner(n1, t1, 245)
    n, t = n0 + 0.25 * (n1 - n0), t0 + 0.6 * (t1 - t0)
    hand = 0.75 * (0.4 * r00 + 0.6 * r01) + 0.25 * (0.4 * r10 + 0.6 * r11)
    assert_allclose(fuel_rate(TABLE, n * RPM_TO_RADPS, t), hand, rtol=1e-12)


def test_willans_line_below_the_map_by_hand():
    """Each row's line is the least-squares fit of fuel rate against power over its lowest
    torques (np.polyfit here), and the fuel rate below the map follows it."""
    speed = np.asarray(ENGINE.fuel_map.speed_rpm) * RPM_TO_RADPS
    torque = np.asarray(ENGINE.fuel_map.torque_nm)[:WILLANS_FIT_POINTS]
    for i, w in enumerate(speed):
        power = torque * w
        rate = np.asarray(SOURCE_BSFC[i][:WILLANS_FIT_POINTS]) * power / 3.6e9
        slope, intercept = np.polyfit(power, rate, 1)  # m_f = a + b P
        assert_allclose(TABLE.willans_a_kgps[i], intercept, rtol=1e-9)
        assert_allclose(TABLE.willans_c_kgps_per_nm[i], slope * w, rtol=1e-9)
        t = np.array([0.0, 50.0, 100.0])
        assert_allclose(fuel_rate(TABLE, w, t), intercept + slope * t * w, rtol=1e-12)


def test_fuel_is_continuous_across_the_lowest_mapped_torque():
    """The Willans extension meets the map at its lowest torque within 1 % (its least-squares
    residual there: at most 0.6 % for this map)."""
    assert np.abs(boundary_step(TABLE)).max() < 0.01
    t0 = TABLE.torque_nm[0]
    w = np.linspace(700, 2400, 35) * RPM_TO_RADPS
    below, at = fuel_rate(TABLE, w, t0 * (1 - 1e-9)), fuel_rate(TABLE, w, t0)
    assert_allclose(below, at, rtol=0.01)


def test_motored_engine_burns_what_its_friction_needs_then_nothing():
    """Zero load: the Willans intercept (idle fuel). Negative brake torque: the line continued
    down to zero fuel, none below (fuel cut-off)."""
    w = 2200 * RPM_TO_RADPS
    rate = fuel_rate(TABLE, np.full(5, w), np.array([0.0, -1.0, -10.0, -100.0, -1000.0]))
    idle = fuel_rate(TABLE, w, 0.0)
    assert idle > 0 and np.all(np.diff(rate) <= 0)
    assert rate[-2] == rate[-1] == 0.0
    # where the line reaches zero: T = -a/c at that speed's interpolated line
    a = idle - 0.0
    c = (fuel_rate(TABLE, w, 10.0) - idle) / 10.0
    assert fuel_rate(TABLE, w, -a / c * 0.999) > 0 and fuel_rate(TABLE, w, -a / c * 1.001) == 0


def test_speeds_outside_the_map_hold_the_edge_rows_bsfc():
    """Outside the map's speeds the fuel per revolution at a torque (the BSFC) is the edge
    row's: the rate scales with the speed (a held rate would make a faster engine cheaper)."""
    lo, hi = TABLE.speed_radps[0], TABLE.speed_radps[-1]
    t = np.array([-5.0, 0.0, 100.0, 300.0])
    assert_allclose(fuel_rate(TABLE, 0.5 * lo, t), 0.5 * fuel_rate(TABLE, lo, t), rtol=1e-12)
    assert_allclose(fuel_rate(TABLE, 1.2 * hi, t), 1.2 * fuel_rate(TABLE, hi, t), rtol=1e-12)
    assert np.all(fuel_rate(TABLE, 1.2 * hi, t[1:]) > fuel_rate(TABLE, hi, t[1:]))


def test_compiled_scalar_fuel_rate_equals_the_numpy_form():
    """The kernels' compiled form of the one interpolation source against its numpy form, over
    and beyond the map (speeds 300-3000 rpm, torques -100 to 600 N m)."""
    from pstopt.simulate.fuel import table_arrays
    from pstopt.simulate.point import ENGINE

    _fuel_rate = ENGINE.mapped_fuel_rate
    rng = np.random.default_rng(3)
    w = rng.uniform(300, 3000, 2000) * RPM_TO_RADPS
    t = np.concatenate([rng.uniform(-100, 600, 1994), TABLE.torque_nm[[0, 0, -1, -1, 1, 2]]])
    w[-6:] = TABLE.speed_radps[[0, -1, 0, -1, 2, 3]]
    compiled = [_fuel_rate(*table_arrays(TABLE), wi, ti) for wi, ti in zip(w, t)]
    assert_allclose(compiled, fuel_rate(TABLE, w, t), rtol=1e-12, atol=1e-15)


def constant_cycle(speed_kmh=20.0, seconds=60, gear=2, slope=0.06):
    times = np.arange(seconds + 1, dtype=float)
    return pd.DataFrame(
        {
            "time_s": times,
            "speed_kmh": speed_kmh,
            "gear": gear,
            "rolling_resistance": 0.015,
            "slope": slope,
            "pull_n": 0.0,
            "cargo_kg": 0.0,
        }
    )


def test_fuel_of_a_constant_power_cycle_by_hand():
    """Climbing at constant speed: every interval at the same engine point, so the fuel is the
    map's rate there (bilinear by hand from the CSV's BSFC) times the duration."""
    design = CAT.design("paper-pst")
    batch = batch_from_designs([design], CAT)
    scenario = Scenario.build(constant_cycle(), VEHICLE, ENGINE)
    torque = evaluate_points(design_arrays(batch, scenario), scenario, slice(0, 1))[
        "engine_torque_nm"
    ]
    assert np.ptp(torque) < 1e-9 * abs(torque[0, 0])
    torque = float(torque[0, 0])
    n = design.engine_speed_rpm
    csv = pd.read_csv(MAP_CSV, comment="#")
    speeds, torques = np.unique(csv["speed_rpm"]), np.unique(csv["torque_nm"])
    i, k = np.searchsorted(speeds, n) - 1, np.searchsorted(torques, torque) - 1
    assert torques[0] <= torque <= torques[-1]
    cell = {}
    for a in (0, 1):
        for b in (0, 1):
            row = csv[(csv["speed_rpm"] == speeds[i + a]) & (csv["torque_nm"] == torques[k + b])]
            p_kw = speeds[i + a] * RPM_TO_RADPS * torques[k + b] / 1e3
            cell[a, b] = float(row["bsfc_g_per_kwh"].iloc[0]) * p_kw / 3.6e6  # [kg/s]
    u = (n - speeds[i]) / (speeds[i + 1] - speeds[i])
    v = (torque - torques[k]) / (torques[k + 1] - torques[k])
    rate = (1 - u) * ((1 - v) * cell[0, 0] + v * cell[0, 1]) + u * (
        (1 - v) * cell[1, 0] + v * cell[1, 1]
    )
    for backend in ("numpy", "numba"):
        res = simulate_batch(batch, scenario, backend=backend).iloc[0]
        assert_allclose(res["fuel_kg"], rate * 60.0, rtol=1e-12)
        assert_allclose(res["fuel_l"], rate * 60.0 / 0.835, rtol=1e-12)
        assert_allclose(res["fuel_l_per_h"], rate * 3600.0 / 0.835, rtol=1e-12)


def test_willans_fallback_by_hand_and_unchanged():
    """An engine without a map: fuel = max(P_brake + T_f w, 0) / (eta_W H_u), per interval; the
    paper designs' figures as before the fuel map (to rounding)."""
    batch = batch_from_designs([CAT.design("paper-hst"), CAT.design("paper-pst")], CAT)
    scenario = Scenario.build(CAT.cycle("paper-120s"), VEHICLE, WILLANS)
    pts = evaluate_points(design_arrays(batch, scenario), scenario, slice(0, 2))
    w = batch.engine_speed_radps[:, None]
    friction = WILLANS.friction_torque_per_rpm * w / RPM_TO_RADPS
    hand = (np.maximum(pts["engine_torque_nm"] * w + friction * w, 0.0) * scenario.load.dt_s).sum(1)
    hand /= WILLANS.willans_efficiency * WILLANS.fuel_lhv_mj_per_kg * 1e6
    assert willans_per_joule(WILLANS) == pytest.approx(1 / (0.45 * 42.8e6), rel=1e-15)
    for backend in ("numpy", "numba"):
        res = simulate_batch(batch, scenario, backend=backend)
        assert_allclose(res["fuel_kg"], hand, rtol=1e-9)
        # as before the map (0.358064, 0.337339 kg), with the rotating parts' inertia since
        # 2026-12-20 (the HST's 3.4 kJ more engine energy at the shifts)
        assert_allclose(res["fuel_kg"], [0.358239, 0.337331], rtol=2e-6)


def random_designs(n, seed):
    rng = np.random.default_rng(seed)
    base = {"hst": CAT.design("paper-hst"), "pst": CAT.design("paper-pst")}
    ids = list(CAT.units.index)
    out = []
    for k in range(n):
        d = base["pst" if k % 2 else "hst"]
        kw = dict(
            name=f"r{k}",
            unit1=str(rng.choice(ids)),
            unit2=str(rng.choice(ids)),
            gearbox_ratios=(rng.uniform(14, 26), rng.uniform(3, 6)),
            engine_speed_rpm=float(rng.uniform(600, 2600)),
        )  # beyond the map's speeds too
        if d.architecture == "pst-oc-paper":
            kw.update(
                planetary_ratio=float(rng.uniform(0.6, 1.5)),
                split_ratio_1=float(rng.uniform(1.0, 2.0)),
                split_ratio_2=float(rng.uniform(0.6, 1.6)),
            )
        out.append(dataclasses.replace(d, **kw))
    return out


@pytest.mark.parametrize("cycle", ["paper-120s", "short-loading-40s"])
def test_kernel_matches_numpy_reference_with_the_map(cycle):
    batch = batch_from_designs(random_designs(48, seed=11), CAT)
    scenario = Scenario.build(CAT.cycle(cycle), VEHICLE, ENGINE)
    fast = simulate_batch(batch, scenario, backend="numba")
    ref = simulate_batch(batch, scenario, backend="numpy", chunk=16)
    for col in ("fuel_kg", "fuel_l", "fuel_l_per_h", "engine_energy_kj"):
        assert_allclose(fast[col], ref[col], rtol=1e-9, atol=1e-12)
    # the map matters: the fuel differs from the Willans line's
    willans = simulate_batch(
        batch, Scenario.build(CAT.cycle(cycle), VEHICLE, WILLANS), backend="numpy"
    )
    assert np.abs(willans["fuel_kg"] / ref["fuel_kg"] - 1).max() > 0.01


# --- bad map files -----------------------------------------------------------------------------


def check_lines(root, capsys):
    assert main(["catalog", "check", str(root)]) == 1
    return capsys.readouterr().out.strip().splitlines()


def edit_map(root, old, new, count):
    """Replace ``old`` (a regular expression) by ``new`` in the copy's fuel map (``count``
    matches, 0: all)."""
    path = root / "engines" / MAP_CSV.name
    text, done = re.subn(old, new, path.read_text(), count=count, flags=re.M)
    assert done
    path.write_text(text)


MAP = f"engines/{MAP_CSV.name}"
BAD_MAPS = {
    "missing point": (
        [(r"^1375,242.017,228,.*\n", "", 1)],
        f"{MAP}:13: missing grid point 1375 rpm, 242.017 N m: the map must be a full "
        "grid of its 6 speeds x 9 torques",
    ),
    "duplicate point": (
        [(r"^1375,242.017,", "1375,198.014,", 1)],
        f"{MAP}:35: torque_nm: the point (1375 rpm, 198.014 N m) appears more than "
        "once (first at line 34) (found 198.014)",
    ),
    "unknown column": (
        [("bsfc_g_per_kwh,source", "bsfc,source", 1)],
        f"{MAP}:13: bsfc: unknown column",
    ),
    "no value column": (
        [
            ("bsfc_g_per_kwh,source", "source", 1),
            (r"^([\d.]+,[\d.]+),[\d.]+,", r"\1,", 0),
        ],  # every row
        f"{MAP}:13: needs exactly one of the columns bsfc_g_per_kwh or fuel_g_per_h",
    ),
    "both value columns": (
        [
            ("bsfc_g_per_kwh,source", "bsfc_g_per_kwh,fuel_g_per_h,source", 1),
            (",FC_CI119", ",1000,FC_CI119", 0),
        ],
        f"{MAP}:13: needs exactly one of the columns bsfc_g_per_kwh or "
        "fuel_g_per_h (found 'bsfc_g_per_kwh, fuel_g_per_h')",
    ),
    "BSFC at zero power": (
        [(r"^687.5,132.009,", "687.5,0,", 1)],
        f"{MAP}:14: torque_nm: must be > 0 where the map gives BSFC (zero power) (found '0')",
    ),
}


@pytest.mark.parametrize("case", list(BAD_MAPS))
def test_bad_fuel_map_is_named_by_file_line_and_column(case, catalog_copy, capsys):
    edits, expected = BAD_MAPS[case]
    for old, new, count in edits:  # count 0: every match
        edit_map(catalog_copy, old, new, count)
    assert expected in check_lines(catalog_copy, capsys)


def test_fuel_map_file_must_exist(catalog_copy, capsys):
    toml = catalog_copy / "engines" / "jd-4045-90kw.toml"
    toml.write_text(toml.read_text().replace(MAP_CSV.name, "nope.csv"))
    assert check_lines(catalog_copy, capsys) == [
        "engines/jd-4045-90kw.toml:16: fuel_map: file not found beside this file (found 'nope.csv')"
    ]


# --- pstopt catalog plot-engine ----------------------------------------------------------------


def test_plot_engine_with_operating_points_leaves_the_backend_alone(tmp_path):
    """Drawn on matplotlib.figure.Figure: no pyplot, the user's backend untouched."""
    import subprocess
    import sys

    out = tmp_path / "map.png"
    code = (
        "import matplotlib, sys; matplotlib.use('svg'); from pstopt.cli import main; "
        f"assert main(['catalog', 'plot-engine', 'jd-4045-90kw', '--out', {str(out)!r}, "
        "'--design', 'paper-hst', '--design', 'paper-pst', '--cycle', 'short-loading-40s']) == 0; "
        "assert 'matplotlib.pyplot' not in sys.modules; assert matplotlib.get_backend() == 'svg'"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 20_000


def test_plot_engine_without_a_map_and_bad_use(catalog_copy, tmp_path, capsys):
    from pstopt.reports.engine_map import bsfc_grid

    toml = catalog_copy / "engines" / "jd-4045-90kw.toml"
    toml.write_text(toml.read_text().replace('fuel_map = "', '# fuel_map = "'))
    out = tmp_path / "willans.png"
    assert (
        main(
            [
                "catalog",
                "plot-engine",
                "jd-4045-90kw",
                "--catalog",
                str(catalog_copy),
                "--out",
                str(out),
            ]
        )
        == 0
        and out.stat().st_size > 20_000
    )
    # the Willans line's BSFC by hand at one grid point: (P + T_f w) / (eta H_u P)
    n, t, grid = bsfc_grid(WILLANS)
    hand = (t[0, 0] + 0.0348 * n[0, 0]) / t[0, 0] / (0.45 * 42.8e6) * 3.6e9
    assert_allclose(grid[0, 0], hand, rtol=1e-12)
    capsys.readouterr()
    assert (
        main(["catalog", "plot-engine", "jd-4045-90kw", "--out", str(out), "--cycle", "paper-120s"])
        == 1
    )
    assert "--cycle: applies with --design only" in capsys.readouterr().err
