"""The tc-powershift baseline (:mod:`pstopt.simulate.torque_converter`): the converter model
against its own data table, a hand calculation, lock-up as a rigid coupling, the energy balance
per point, the results columns, and bad input files answered in one line."""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from pstopt.catalog import load_catalog
from pstopt.domain import TorqueConverter
from pstopt.errors import InputError
from pstopt.simulate.cycles import road_load
from pstopt.simulate.designs import simulate_designs
from pstopt.simulate.engine import fuel_rate
from pstopt.simulate.quasistatic import Scenario
from pstopt.simulate.torque_converter import (
    ConverterCurves,
    TcBatch,
    evaluate_points,
    gear_index,
    simulate_tc,
    tc_batch,
)
from pstopt.units import KMH_TO_MPS, RPM_TO_RADPS

RPM = RPM_TO_RADPS
SCALE = 0.2709  # capacity_scale of vecto-serial-90kw.toml
W_REF = 1000.0 * RPM  # its reference speed


@pytest.fixture(scope="module")
def catalog():
    return load_catalog()


@pytest.fixture(scope="module")
def converter(catalog):
    return catalog.torque_converter("vecto-serial-90kw")


@pytest.fixture(scope="module")
def curves(converter):
    return ConverterCurves.of(converter)


def scenario_on(catalog, cycle):
    table = catalog.cycle(cycle) if isinstance(cycle, str) else cycle
    return Scenario.build(table, catalog.vehicle("paper-10t"), catalog.engine("jd-4045-90kw"))


# --- the converter against its data table ----------------------------------------------------


def test_table_is_vectos_as_published(converter):
    """A few rows of VECTO's generic TorqueConverter.vtcc (speed ratio, torque ratio, MP1000)."""
    rows = set(zip(converter.speed_ratio, converter.torque_ratio, converter.input_torque_nm))
    assert {(0.0, 1.80, 377.80), (0.5, 1.33, 314.84), (0.9, 0.95, 188.90), (1.0, 0.95, 0.0)} <= rows
    assert converter.reference_speed_rpm == 1000.0 and converter.capacity_scale == SCALE


def test_stall_torque_ratio_and_stall_speed(curves):
    """At nu = 0 the turbine gets 1.8 x the pump torque, and the pump turns at the speed the
    capacity relation gives: T_P = s MP(0) (n/1000)^2."""
    turbine_torque = np.array([100.0, 400.0, 736.9])
    nu, pump, pump_torque = curves.operating_point(0.0, turbine_torque)
    np.testing.assert_array_equal(nu, 0.0)
    np.testing.assert_allclose(turbine_torque / pump_torque, 1.80, rtol=1e-12)
    np.testing.assert_allclose(pump, W_REF * np.sqrt(pump_torque / (SCALE * 377.80)), rtol=1e-12)
    # The assumed scaling: stall at full load (409.4 N m at 2000 rpm) of the 90 kW engine.
    assert pump[-1] / RPM == pytest.approx(2000.0, abs=1.0)
    assert pump_torque[-1] == pytest.approx(409.4, abs=0.1)


def test_coupling_point(curves):
    """Where the torque ratio falls to 1 (nu = 0.8 + 0.1 x 0.04/0.09 from the table) turbine and
    pump torque are equal; the model finds that point from turbine speed and torque."""
    nu_c = 0.8 + 0.1 * (1.04 - 1.0) / (1.04 - 0.95)
    assert curves.torque_ratio(nu_c) == pytest.approx(1.0, abs=1e-12)
    w_p = 2000.0 * RPM
    t_p = SCALE * np.interp(nu_c, [0.8, 0.9], [226.68, 188.90]) * 4.0
    nu, pump, pump_torque = curves.operating_point(nu_c * w_p, t_p)
    assert nu == pytest.approx(nu_c, rel=1e-4)
    assert pump == pytest.approx(w_p, rel=1e-4)
    assert pump_torque == pytest.approx(t_p, rel=1e-4)


def test_capacity_at_the_reference_speed_reproduces_every_row(converter, curves):
    """For every drive row nu_i: at pump speed = the reference speed, the pump torque is
    s x MP1000_i and the turbine torque mu_i times that."""
    nu = np.array(converter.speed_ratio)
    keep = nu < 1.0
    nu, mu = nu[keep], np.array(converter.torque_ratio)[keep]
    mp = SCALE * np.array(converter.input_torque_nm)[keep]
    got_nu, pump, pump_torque = curves.operating_point(nu * W_REF, mu * mp)
    np.testing.assert_allclose(got_nu, nu, atol=1e-4)
    np.testing.assert_allclose(pump, W_REF, rtol=2e-4)
    np.testing.assert_allclose(pump_torque, mp, rtol=2e-4)


def test_no_load_point(curves):
    """Zero turbine torque: the no-load point nu_0 = 1 (input torque 0), no pump torque."""
    nu, pump, pump_torque = curves.operating_point(150.0, 0.0)
    assert (nu, pump, pump_torque) == (1.0, 150.0, 0.0)


def test_shift_rule():
    shifts = np.array([[6.0, 11.0, 20.0]])
    speeds = np.array([0.0, 5.9, 6.1, -10.9, 11.1, 25.0, 40.0])
    np.testing.assert_array_equal(gear_index(shifts, speeds)[0], [0, 0, 1, 1, 2, 3, 3])


# --- one operating point by hand -------------------------------------------------------------


def one_point_cycle(speed_kmh, pull_n, rolling=0.08):
    return pd.DataFrame(
        {
            "time_s": [0.0, 1.0],
            "speed_kmh": [speed_kmh] * 2,
            "gear": [1, 1],
            "rolling_resistance": [rolling] * 2,
            "slope": [0.0] * 2,
            "pull_n": [pull_n] * 2,
            "cargo_kg": [0.0] * 2,
        }
    )


def test_hand_calculation_of_one_point(catalog):
    """paper-tc at a steady 5 km/h on soil (R = 0.08) against 10 kN pull, range 1:
    F = 10 000 kg x 9.81 x 0.08 + 10 000 = 17 848 N, T_W = F x 0.617 = 11 012 N m,
    i = 16.8 x 4.25 = 71.4, T_T = T_W / (i x 0.98^2) = 160.6 N m, w_T = i v / r = 160.7 rad/s;
    nu solves mu(nu) s MP(nu) (w_T / (nu w_ref))^2 = T_T on the table's straight lines (root
    found here by brentq, independent of the model's grid), then n_E = n_T / nu."""
    design = catalog.design("paper-tc")
    scenario = scenario_on(catalog, one_point_cycle(5.0, 10_000.0))
    pts = {
        k: v[0, 0]
        for k, v in evaluate_points(tc_batch([design], catalog), scenario, slice(0, 1)).items()
    }
    force = 10_000.0 * 9.81 * 0.08 + 10_000.0
    t_w, i = force * 0.617, 16.8 * 4.25
    t_t, w_t = t_w / (i * 0.98 * 0.98), 5.0 * KMH_TO_MPS / 0.617 * i
    assert t_t == pytest.approx(160.59, abs=0.01) and w_t == pytest.approx(160.72, abs=0.01)
    nus, mus = [0.8, 0.9], [1.04, 0.95]
    mps = [SCALE * 226.68, SCALE * 188.90]

    def residual(nu):
        return np.interp(nu, nus, mus) * np.interp(nu, nus, mps) * (w_t / (nu * W_REF)) ** 2 - t_t

    nu = brentq(residual, 0.8, 0.9, xtol=1e-12)
    n_e = w_t / nu / RPM
    t_e = t_t / np.interp(nu, nus, mus)
    assert pts["gear"] == 0
    assert pts["speed_ratio"] == pytest.approx(nu, rel=1e-4)
    assert pts["engine_speed_radps"] / RPM == pytest.approx(n_e, rel=1e-4)
    assert pts["engine_torque_nm"] == pytest.approx(t_e, rel=1e-4)
    assert 1500 < n_e < 2000 and 150 < t_e < 170  # (nu = 0.875, n_E = 1754 rpm, T_E = 165.2 N m)
    fuel = fuel_rate(scenario.fuel_table, n_e * RPM, t_e)
    assert pts["fuel_rate_kgps"] == pytest.approx(float(fuel), rel=1e-3)
    assert pts["losses_w"][0] == pytest.approx(t_e * n_e * RPM - t_t * w_t, rel=1e-3)


def test_standstill_in_gear_stalls_at_low_idle(catalog):
    """At standstill the engine idles (850 rpm) against the stalled converter:
    T_E = s MP(0) (850/1000)^2 = 0.2709 x 377.8 x 0.7225 = 73.94 N m, all of it converter loss."""
    scenario = scenario_on(catalog, one_point_cycle(0.0, 0.0))
    pts = evaluate_points(tc_batch([catalog.design("paper-tc")], catalog), scenario, slice(0, 1))
    assert pts["engine_speed_radps"][0, 0] / RPM == pytest.approx(850.0)
    assert pts["engine_torque_nm"][0, 0] == pytest.approx(73.94, abs=0.01)
    assert pts["turbine_torque_nm"][0, 0] == pytest.approx(1.8 * 73.94, abs=0.02)
    assert pts["losses_w"][0, 0, 0] == pytest.approx(73.94 * 850 * RPM, rel=1e-3)


# --- lock-up ---------------------------------------------------------------------------------


def locking(converter, efficiency):
    return dataclasses.replace(
        converter,
        name="locked",
        lockup_speed_ratio=0.0,
        lockup_efficiency=efficiency,
        lockup_min_gear=1,
    )


@pytest.mark.parametrize("efficiency", [1.0, 0.97])
def test_lockup_is_a_rigid_coupling(catalog, converter, efficiency):
    """Locked (here wherever the turbine turns at least at low idle and the wheels want torque):
    engine speed = turbine speed = i w_W and engine torque = T_W / (i eta_g eta_a eta_lockup)."""
    base = tc_batch([catalog.design("paper-tc")], catalog)
    batch = dataclasses.replace(
        base, converters=(ConverterCurves.of(locking(converter, efficiency)),)
    )
    scenario = scenario_on(catalog, "paper-120s")
    pts = {k: v[0] for k, v in evaluate_points(batch, scenario, slice(0, 1)).items()}
    locked = pts["locked"]
    assert locked.sum() > 100
    load = scenario.load
    i = np.array([16.8, 9.15, 5.0, 2.73])[pts["gear"]] * 4.25
    np.testing.assert_allclose(
        pts["engine_speed_radps"][locked], (i * load.wheel_speed_radps)[locked], rtol=1e-12
    )
    np.testing.assert_allclose(
        pts["engine_torque_nm"][locked],
        (load.wheel_torque_nm / (i * 0.98 * 0.98 * efficiency))[locked],
        rtol=1e-12,
    )
    assert np.all(pts["losses_w"][locked, 0] == 0.0)  # no converter slip loss
    np.testing.assert_allclose(
        pts["losses_w"][locked, 1],
        (pts["engine_power_w"] * (1.0 - efficiency))[locked],
        rtol=1e-9,
        atol=1e-9,
    )
    assert np.all(pts["engine_speed_radps"] >= 850 * RPM - 1e-9)


def test_lockup_saves_energy_on_the_paper_cycle(catalog):
    open_, locked = catalog.design("paper-tc"), catalog.design("paper-tc")
    locked = dataclasses.replace(locked, name="lockup", torque_converter="vecto-serial-90kw-lockup")
    scenario = scenario_on(catalog, "paper-120s")
    r = simulate_tc(tc_batch([open_, locked], catalog), scenario)
    assert r["loss_lockup_kj"][0] == 0.0 and r["loss_lockup_kj"][1] > 0.0
    assert r["engine_energy_kj"][1] < r["engine_energy_kj"][0]


# --- energy balance, work hydraulics, results ------------------------------------------------


def test_engine_is_raised_for_the_work_hydraulics(catalog):
    """load-carry-90m at 45.7-47 s: slowing to the dump while lifting at 26 kW. At low idle the
    engine gives 295 N m (26 kW) and cannot carry the lift and the converter's creep torque
    (measured before: load 1.24); the governor is raised to the lowest speed where it can, by
    hand: the pump torque there from the capacity relation at nu = w_T / w_E, plus 26 kW / w_E,
    on the full-load curve. The excess turbine torque goes to the brakes."""
    scenario = scenario_on(catalog, "load-carry-90m")
    batch = tc_batch([catalog.design("paper-tc")], catalog)
    pts = {k: v[0] for k, v in evaluate_points(batch, scenario, slice(0, 1)).items()}
    t = scenario.load.time_s
    at = (t > 45.6) & (t < 47.0)
    w = pts["engine_speed_radps"][at]
    assert (w > 850 * RPM + 1.0).all()
    assert (pts["engine_load_fraction"][at] <= 1.0 + 1e-12).all()
    tc = batch.converters[0]
    nu = np.minimum(pts["turbine_speed_radps"][at] / w, tc.nu_0)
    hand = tc.pump_torque(nu, w) + scenario.load.work_power_w[at] / w
    np.testing.assert_allclose(pts["engine_torque_nm"][at], hand, rtol=1e-12)
    # the lowest such speed, to the grid's spacing: 1 % slower is over the curve
    slower = 0.99 * w
    nu_s = np.minimum(pts["turbine_speed_radps"][at] / slower, tc.nu_0)
    over = tc.pump_torque(nu_s, slower) + scenario.load.work_power_w[
        at
    ] / slower > scenario.max_engine_torque(slower)
    assert over.all()
    assert (pts["brake_power_w"][at] > 0.0).all()
    r = simulate_tc(batch, scenario)
    assert bool(r["feasible"][0]) and r["max_engine_load"][0] <= 1.0


@pytest.mark.parametrize("cycle", ["paper-120s", "short-loading-40s"])
@pytest.mark.parametrize("tc_name", ["vecto-serial-90kw", "vecto-serial-90kw-lockup"])
@pytest.mark.parametrize("work_kw", [0.0, 15.0, 40.0])
def test_energy_balance_per_point(catalog, cycle, tc_name, work_kw):
    """P_E = P_wheel delivered + L_converter + L_lockup + L_gearbox + L_axle + P_work at every
    point; delivered = demanded + braked; the engine never below low idle."""
    design = dataclasses.replace(catalog.design("paper-tc"), torque_converter=tc_name)
    scenario = scenario_on(catalog, cycle)
    load = scenario.load
    work = np.full(load.steps, work_kw * 1e3)
    scenario = dataclasses.replace(scenario, load=dataclasses.replace(load, work_power_w=work))
    pts = evaluate_points(tc_batch([design], catalog), scenario, slice(0, 1))
    pe = pts["engine_power_w"]
    balance = pe - pts["wheel_power_w"] - pts["losses_w"].sum(-1) - work
    assert np.abs(balance).max() <= 1e-9 * np.abs(pe).max()
    demand = load.wheel_torque_nm * load.wheel_speed_radps
    np.testing.assert_allclose(pts["wheel_power_w"] - pts["brake_power_w"], demand[None], atol=1e-6)
    assert (pts["brake_power_w"] >= -1e-9).all() and (pts["losses_w"] >= -1e-9).all()
    assert (pts["engine_speed_radps"] >= 850 * RPM - 1e-9).all()


def test_results_have_the_hst_pst_columns_in_order(catalog):
    designs = [catalog.design(n) for n in ("paper-hst", "paper-tc", "paper-pst")]
    results, traces = simulate_designs(designs, catalog, "paper-120s", traces=True)
    assert list(results["name"]) == ["paper-hst", "paper-tc", "paper-pst"]
    alone, _ = simulate_designs(designs[:1], catalog, "paper-120s")
    assert set(alone.columns) <= set(results.columns)
    assert set(results.columns) - set(alone.columns) == {"loss_converter_kj", "loss_lockup_kj"}
    tc = results.iloc[1]
    assert tc["architecture"] == "tc-powershift" and tc["feasible"]
    assert results["loss_converter_kj"].iloc[[0, 2]].tolist() == [0.0, 0.0]
    assert tc["loss_converter_kj"] > 0.0 and tc["fuel_kg"] > 0.0
    # The wheels get what the cycle demands, whatever the transmission.
    assert tc["wheel_energy_kj"] == pytest.approx(results["wheel_energy_kj"].iloc[0], rel=1e-9)
    # Sums are the sums of the points.
    scenario = scenario_on(catalog, "paper-120s")
    pts = evaluate_points(tc_batch([designs[1]], catalog), scenario, slice(0, 1))
    assert tc["fuel_kg"] == pytest.approx(
        float((pts["fuel_rate_kgps"][0] * scenario.load.dt_s).sum()), rel=1e-12
    )
    assert {"engine_speed_rpm", "engine_torque_nm", "speed_ratio"} <= set(traces["paper-tc"])


def test_overspeed_is_infeasible_with_a_reason(catalog):
    """A top range far too low for 40 km/h drives the engine over high idle."""
    design = dataclasses.replace(catalog.design("paper-tc"), gearbox_ratios=(16.8, 9.15, 5.0, 4.5))
    r = simulate_tc(tc_batch([design], catalog), scenario_on(catalog, "paper-120s"))
    assert not r["feasible"][0]
    assert any("engine speed above its high idle" in s for s in r["reasons"][0])


def test_dynamic_model_refuses_tc(catalog):
    with pytest.raises(InputError, match="the dynamic model has no torque converter"):
        simulate_designs([catalog.design("paper-tc")], catalog, "paper-120s", model="dynamic")


# --- bad input files: one line each ----------------------------------------------------------

CSV = "torque_converters/vecto-serial-90kw.csv"
TOML = "torque_converters/vecto-serial-90kw.toml"
LOCKUP = "torque_converters/vecto-serial-90kw-lockup.toml"
DESIGN = "designs/paper-tc.toml"


def problems(root):
    with pytest.raises(InputError) as err:
        load_catalog(root)
    return set(str(err.value).replace(f"{root}/", "").splitlines())


def edit(root, name, old, new):
    path = root / name
    text = path.read_text()
    assert text.count(old) == 1
    path.write_text(text.replace(old, new))
    return text[: text.index(old)].count("\n") + 1


@pytest.mark.parametrize(
    "name, old, new, expected",
    [
        (
            CSV,
            "0.0,1.80,377.80",
            "0.05,1.80,377.80",
            "{f}:{line}: speed_ratio: must start at 0 (stall) (found 0.05)",
        ),
        (
            CSV,
            "0.5,1.33,314.84",
            "0.5,1.33,344.84",
            "{f}:{line}: input_torque_nm: must not increase with the speed ratio up to the no-load "
            "point (found 344.84)",
        ),
        (
            CSV,
            "0.6,1.23,302.24",
            "0.6,1.43,302.24",
            "{f}:{line}: torque_ratio: must not increase with the speed ratio up to the no-load "
            "point (found 1.43)",
        ),
        (
            CSV,
            "0.3,1.52,340.02",
            "0.3,-1.52,340.02",
            "{f}:{line}: torque_ratio: must be > 0 (found '-1.52')",
        ),
        (
            CSV,
            "0.4,1.42,327.43",
            "0.2,1.42,327.43",
            "{f}:{line}: speed_ratio: must increase strictly (found '0.2')",
        ),
        (
            TOML,
            "capacity_scale = 0.2709\n",
            "capacity_scale = -1\n",
            "{f}:{line}: capacity_scale: must be > 0 (found -1)",
        ),
        (
            LOCKUP,
            "efficiency = 0.99 ",
            "efficiency = 1.5 ",
            "{f}:{line}: lockup.efficiency: must be in (0, 1] (found 1.5)",
        ),
        (
            DESIGN,
            "shift_speeds_kmh = [6.0, 11.0, 20.0]",
            "shift_speeds_kmh = [6.0, 11.0]",
            "{f}:{line}: shift_speeds_kmh: needs 3 speeds, one per upshift of the 4 gearbox_ratios "
            "(found 2)",
        ),
        (
            DESIGN,
            "shift_speeds_kmh = [6.0, 11.0, 20.0]",
            "shift_speeds_kmh = [6.0, 21.0, 20.0]",
            "{f}:{line}: shift_speeds_kmh: must increase strictly (found [6.0, 21.0, 20.0])",
        ),
        (
            DESIGN,
            'torque_converter = "vecto-serial-90kw"',
            'torque_converter = "vecto-serial"',
            "{f}:{line}: torque_converter: unknown torque converter; known: vecto-serial-90kw, "
            "vecto-serial-90kw-lockup (found 'vecto-serial')",
        ),
        (
            DESIGN,
            "gearbox_ratios = [16.8, 9.15, 5.0, 2.73]",
            "gearbox_ratios = [2.73, 16.8]",
            "{f}:{line}: gearbox_ratios: must not increase (low gear, i.e. the largest ratio, first) "
            "(found [2.73, 16.8])",
        ),
    ],
)
def test_bad_files_are_answered_in_one_line(catalog_copy, name, old, new, expected):
    line = edit(catalog_copy, name, old, new)
    assert problems(catalog_copy) == {expected.format(f=name, line=line)}


def test_missing_characteristics_file(catalog_copy):
    line = edit(
        catalog_copy,
        TOML,
        'characteristics = "vecto-serial-90kw.csv"',
        'characteristics = "nope.csv"',
    )
    assert problems(catalog_copy) == {
        f"{TOML}:{line}: characteristics: file not found beside this file (found 'nope.csv')"
    }


def test_tc_keys_are_not_hst_keys(catalog_copy):
    """A tc-powershift design has no hydraulic units; an HST none of the converter keys."""
    (catalog_copy / DESIGN).write_text((catalog_copy / DESIGN).read_text() + 'unit1 = "S90-075"\n')
    found = problems(catalog_copy)
    assert len(found) == 1 and found.pop().startswith(f"{DESIGN}:")
    path = catalog_copy / "designs" / "paper-hst.toml"
    path.write_text(path.read_text() + 'torque_converter = "vecto-serial-90kw"\n')
    assert any(
        p.startswith("designs/paper-hst.toml:") and "torque_converter: unknown key" in p
        for p in problems(catalog_copy)
    )


def test_no_load_point_is_required(catalog_copy):
    path = catalog_copy / CSV
    lines = path.read_text().splitlines(keepends=True)
    keep = [ln for ln in lines if not ln[:1].isdigit() or float(ln.split(",")[0]) < 1.0]
    keep = [ln for ln in keep if not ln.startswith("1.0,")]
    path.write_text("".join(keep))
    last = len(keep)
    assert problems(catalog_copy) == {
        f"{CSV}:{last}: input_torque_nm: never reaches 0: the table needs its no-load point "
        "(input torque 0) (found 188.9)"
    }


def test_user_design_file_outside_the_catalogue(catalog, tmp_path):
    text = (load_catalog().root / DESIGN).read_text().replace('name = "paper-tc"', 'name = "mine"')
    path = tmp_path / "mine.toml"
    path.write_text(text.replace("[16.8, 9.15, 5.0, 2.73]", "[16.8, 9.15, 5.0, 3.0]"))
    design = catalog.design(path)
    assert design.architecture == "tc-powershift" and design.gearbox_ratios[-1] == 3.0
    r, _ = simulate_designs([design], catalog, "paper-120s")
    assert r["name"][0] == "mine" and r["fuel_kg"][0] > 0
