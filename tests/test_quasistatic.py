"""Tests of the quasi-static scoring engine: physics identities, hand calculations, the paper."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.simulate.batch import batch_from_designs
from pstopt.catalog.validate import sample_segments
from pstopt.simulate.cycles import wheel_energy_kj
from pstopt.simulate.losses import unit_efficiency, wilson_losses
from pstopt.simulate.quasistatic import (
    LOSS_NAMES,
    Scenario,
    design_arrays,
    evaluate_points,
    simulate_batch,
)

CAT = load_catalog()
VEHICLE = CAT.vehicle("paper-10t")
ENGINE = CAT.engine("jd-4045-90kw")
CYCLES = ("paper-120s", "short-loading-40s")


@pytest.fixture(scope="module")
def scenarios():
    return {c: Scenario.build(CAT.cycle(c), VEHICLE, ENGINE) for c in CYCLES}


@pytest.fixture(scope="module")
def paper_results(scenarios):
    batch = batch_from_designs([CAT.design("paper-hst"), CAT.design("paper-pst")], CAT)
    return simulate_batch(batch, scenarios["paper-120s"]).set_index("name")


def random_designs(n, seed=1):
    """Random HST and PST designs around the paper's, including some infeasible ones."""
    rng = np.random.default_rng(seed)
    base = {"hst": CAT.design("paper-hst"), "pst": CAT.design("paper-pst")}
    ids = list(CAT.units.index)
    out = []
    for k in range(n):
        arch = "pst" if k % 2 else "hst"
        d = base[arch]
        low, high = rng.uniform(14, 26), rng.uniform(3, 6)
        kw = dict(
            name=f"r{k}",
            unit1=str(rng.choice(ids)),
            unit2=str(rng.choice(ids)),
            gearbox_ratios=(low, high),
            engine_speed_rpm=float(rng.uniform(1800, 2400)),
        )
        if arch == "pst":
            kw.update(
                planetary_ratio=float(rng.uniform(0.6, 1.5)),
                split_ratio_1=float(rng.uniform(1.0, 2.0)),
                split_ratio_2=float(rng.uniform(0.6, 1.6)),
            )
        out.append(replace(d, **kw))
    return out


# --- loss model --------------------------------------------------------------------------------


def test_wilson_model_matches_published_efficiencies():
    """Wilson form with the coefficients of Pourmovahed, Beachley & Fronczak, ASME J. Dyn. Syst.
    Meas. Control 114 (1992) (catalog/data/loss_models/pourmovahed-1992.toml and its source), scaled
    to a 100 cc pump at 2200 rpm, 300 bar, full stroke: volumetric 0.96, mechanical 0.92, and the
    total-efficiency bands below, as recorded when the model was chosen."""
    lm = CAT.loss_model("pourmovahed-1992")
    c = np.array(
        [
            lm.params[k]
            for k in ("Cs", "Cv", "Cf", "Ch", "viscosity_pas", "bulk_modulus_pa", "density_kgm3")
        ]
    )
    d = 100e-6 / (2 * math.pi)
    w = 2200 * math.pi / 30
    torque_loss, flow_loss = wilson_losses(d, c, w, 300e5, 1.0)
    assert_allclose(1 - flow_loss / (d * w), 0.96, atol=0.005)
    assert_allclose(d * 300e5 / (d * 300e5 + torque_loss), 0.92, atol=0.005)
    # total efficiency bands at full, half and 20 % displacement (1000-2200 rpm, 100-380 bar)
    grid = np.meshgrid([1000, 2200], [100, 380])
    for x, lo, hi in ((1.0, 0.86, 0.91), (0.5, 0.77, 0.85), (0.2, 0.54, 0.70)):
        eff = unit_efficiency(d, c, grid[0] * math.pi / 30, grid[1] * 1e5, x)
        assert eff.min() >= lo and eff.max() <= hi + 0.001


# --- cycles and road load ---------------------------------------------------------------------


@pytest.mark.parametrize("name", CYCLES)
def test_shipped_cycle_is_its_segment_table_sampled(name):
    folder = Path(CAT.root) / "cycles"
    sampled = sample_segments(folder / f"{name}.segments.toml")
    shipped = CAT.cycle(name)
    assert list(shipped.columns) == list(sampled.columns)
    assert_allclose(shipped.to_numpy(float), sampled.to_numpy(float), atol=1e-3)


def test_paper_cycle_wheel_energy_by_hand(scenarios):
    """Net wheel energy = work against rolling resistance, pull and grade (kinetic energy nets out)."""
    g, m, m2 = VEHICLE.gravity_mps2, VEHICLE.mass_kg, VEHICLE.mass_kg + 3000
    accel_dist = lambda v_kmh, t: 0.5 * v_kmh / 3.6 * t  # noqa: E731
    phase1 = m * g * 0.015 * (accel_dist(40, 25) + 40 / 3.6 * 10) + m * g * 0.08 * accel_dist(
        40, 25
    )
    d2 = accel_dist(5, 10) + 5 / 3.6 * 10 + accel_dist(5, 5)
    theta = math.atan(0.3)
    phase2 = (m2 * g * 0.08 + 25000) * d2 + m2 * g * (0.08 * math.cos(theta) + math.sin(theta)) * d2
    assert_allclose(
        wheel_energy_kj(scenarios["paper-120s"].load), (phase1 + phase2) / 1e3, rtol=1e-6
    )


def test_road_load_cruise_and_slope_by_hand(scenarios):
    load = scenarios["paper-120s"].load
    r = VEHICLE.rolling_radius_m
    cruise = (load.time_s > 26) & (load.time_s < 34)
    assert_allclose(load.wheel_torque_nm[cruise], VEHICLE.mass_kg * 9.81 * 0.015 * r)
    climb = (load.time_s > 106) & (load.time_s < 114)
    theta = math.atan(0.3)
    assert_allclose(
        load.wheel_torque_nm[climb], 13000 * 9.81 * (0.08 * math.cos(theta) + math.sin(theta)) * r
    )
    # Table 2 scenario III reappears as the peak demand (with a = 5 km/h in 10 s)
    assert_allclose(
        load.wheel_torque_nm.max(),
        13000 * (9.81 * (0.08 * math.cos(theta) + math.sin(theta)) + 5 / 36) * r,
    )


# --- solver identities ------------------------------------------------------------------------


def test_rotating_parts_spin_up_by_hand():
    """paper-hst from rest to 10 km/h in 5 s in gear 1, then 2 s at speed. Unit 1 turns with the
    engine, Unit 2 with the output shaft (b_2 = 1): the rotating parts take 1/2 (J_out + J_2)
    n_O^2 with n_O = i_g i_axle v / r (units.csv, the vehicle file's [inertias]), and the engine
    gives that on top of the road's energy, less what the losses on it take."""
    hst = CAT.design("paper-hst")
    t = np.round(np.arange(0.0, 7.01, 0.1), 10)
    cycle = pd.DataFrame(
        {
            "time_s": t,
            "speed_kmh": np.minimum(t / 5.0, 1.0) * 10.0,
            "gear": 1,
            "rolling_resistance": 0.015,
            "slope": 0.0,
            "pull_n": 0.0,
            "cargo_kg": 0.0,
        }
    )
    scenario = Scenario.build(cycle, VEHICLE, ENGINE)
    batch = batch_from_designs([hst], CAT)
    res = simulate_batch(batch, scenario, backend="numpy")
    j_out = VEHICLE.inertias.output_shaft_kgm2
    j_2 = float(CAT.units.loc[hst.unit2, "inertia_kgm2"])
    n_o = hst.gearbox_ratios[0] * hst.axle_ratio * (10.0 / 3.6) / VEHICLE.rolling_radius_m
    assert_allclose(res["rotating_energy_kj"], 0.5 * (j_out + j_2) * n_o**2 / 1e3, rtol=1e-9)
    no_shaft = replace(
        scenario.driveline, inertias=replace(VEHICLE.inertias, output_shaft_kgm2=0.0)
    )
    bare = simulate_batch(
        replace(batch, inertia2_kgm2=np.zeros(1)),
        replace(scenario, driveline=no_shaft),
        backend="numpy",
    )
    extra = float(res["engine_energy_kj"].iloc[0] - bare["engine_energy_kj"].iloc[0])
    spun = float(res["rotating_energy_kj"].iloc[0])
    assert spun < extra < spun / 0.7  # through the units at a part-load efficiency
    assert_allclose(res["wheel_energy_kj"], bare["wheel_energy_kj"], rtol=1e-12)


@pytest.mark.parametrize("cycle", CYCLES)
def test_energy_balance_closes_for_random_designs(scenarios, cycle):
    """Engine energy = net wheel energy + losses + brake energy + the net energy into the
    rotating parts for every design that follows the cycle, to rounding (each point balances exactly; tests/test_properties.py checks it on
    random cycles with the cycle's own demand)."""
    r = simulate_batch(batch_from_designs(random_designs(40), CAT), scenarios[cycle])
    losses = r[[f"loss_{n}_kj" for n in LOSS_NAMES]].sum(axis=1)
    supplied = r["engine_energy_kj"] - r["engine_absorbed_kj"]
    consumed = r["wheel_energy_kj"] + losses + r["brake_energy_kj"] + r["rotating_energy_kj"]
    ok = r["reasons"].map(lambda rs: not any("saturated" in s for s in rs))
    assert ok.sum() >= 10
    assert (r["ring_reversed_s"][ok] > 0).any()  # recirculating PSTs balance too
    assert_allclose(supplied[ok], consumed[ok], rtol=1e-9)


@pytest.mark.parametrize("cycle", CYCLES)
def test_operating_points_satisfy_flow_torque_and_willis(scenarios, cycle):
    """Re-check every solved point with the loss model evaluated directly (not the solver's terms)."""
    sc = scenarios[cycle]
    # ... and a PST whose full mechanical point lies below the top speed (its ring reverses)
    recirculating = replace(
        CAT.design("paper-pst"),
        name="recirculating",
        planetary_ratio=0.5,
        gearbox_ratios=(20.0, 5.0),
        split_ratio_1=1.8,
    )
    designs = random_designs(12, seed=3) + [
        CAT.design("paper-hst"),
        CAT.design("paper-pst"),
        recirculating,
    ]
    batch = batch_from_designs(designs, CAT)
    arrays = design_arrays(batch, sc)
    pts = evaluate_points(arrays, sc, slice(0, len(designs)))
    valid = ~pts["flags"][..., 4]
    col = lambda v: np.asarray(v)[:, None]  # noqa: E731
    p, x1, x2 = pts["dp_pa"], pts["beta1"], -pts["beta2"]
    w1, w2 = pts["speed1_radps"], pts["speed2_radps"]
    d1, d2 = col(batch.displacement1_m3rad), col(batch.displacement2_m3rad)
    # Unit 1 turns backwards (and motors) where a PST's ring reverses: its torque loss then
    # helps the ring's torque instead of adding to it.
    tl1, ql1 = wilson_losses(d1, batch.loss1[:, None, :], np.abs(w1), p, x1)
    tl1 = np.sign(w1) * tl1
    if cycle == "paper-120s":
        assert (valid & (w1 < 0)).sum() > 100
    tl2, ql2 = wilson_losses(d2, batch.loss2[:, None, :], w2, p, x2)
    flow_out = x1 * d1 * w1 - ql1
    flow_in = x2 * d2 * w2 + ql2
    scale = np.maximum(np.abs(flow_in), 1e-6)
    assert np.all(np.abs(flow_out - flow_in)[valid] / scale[valid] < 1e-6)
    assert_allclose(pts["unit1_torque_nm"][valid], (x1 * d1 * p + tl1)[valid], rtol=1e-9, atol=1e-9)
    assert_allclose(pts["unit2_torque_nm"][valid], (x2 * d2 * p - tl2)[valid], rtol=1e-9, atol=1e-9)
    # Willis equation (6) for the PSTs: n_S + i_o n_R - (1 + i_o) n_C = 0
    pst = batch.is_pst
    load = sc.load
    ratio = batch.gear_ratios[:, load.gear_index] * col(batch.axle_ratio)
    n_s = ratio * load.wheel_speed_radps[None, :]
    n_r = w1 * col(batch.split_ratio_1)
    resid = (
        n_s
        + col(batch.planetary_ratio) * n_r
        - (1 + col(batch.planetary_ratio)) * col(batch.engine_speed_radps)
    )
    ok = valid & pst[:, None]
    assert np.abs(resid[ok]).max() < 1e-9 * col(batch.engine_speed_radps).max()


def test_numba_kernel_matches_numpy_reference(scenarios):
    batch = batch_from_designs(random_designs(64, seed=7), CAT)
    for cycle in CYCLES:
        fast = simulate_batch(batch, scenarios[cycle], backend="numba")
        ref = simulate_batch(batch, scenarios[cycle], backend="numpy", chunk=16)
        num = fast.select_dtypes("number").columns
        assert_allclose(fast[num].to_numpy(), ref[num].to_numpy(), rtol=1e-9, atol=1e-9)
        assert (fast["reasons"] == ref["reasons"]).all()
        assert (fast["feasible"] == ref["feasible"]).all()


def test_infeasible_design_is_a_result_with_reasons(scenarios):
    tiny = replace(CAT.design("paper-hst"), name="tiny", unit1="S90-042", unit2="S90-042")
    r = simulate_batch(batch_from_designs([tiny], CAT), scenarios["paper-120s"]).iloc[0]
    assert not r["feasible"]
    assert any("dp above max_dp_bar" in s and "first at t =" in s for s in r["reasons"])


# --- agreement with the paper (Table 8 and Section 5.2), default loss model, no tuning ----------

#: The gap of each Table 8 value (computed / printed - 1), as sizing/paper_check.py records the
#: sizing tables: the value computed today (to the digits the README shows; a change that moves
#: it must update this record and the README, with why), the gap it makes and its likely cause.
#: Printed values: sizing/paper_printed.toml.
E_CW_CAUSE = (
    "the paper does not publish its phase II timing: our reading of Figs. 8-9 demands "
    "3441.7 kJ net at the wheels (rolling resistance, pull, grade; checked by hand in "
    "test_paper_cycle_wheel_energy_by_hand) and the quasi-static model follows the command "
    "exactly, so HST and PST do the same wheel work; the paper's dynamic runs differ (3100, 3019)"
)
E_CE_CAUSE = (
    "mostly the larger wheel work: (1 + E_CW gap) x paper efficiency / our efficiency - 1; "
    "scaled to the paper's E_CW ours would be 4305 kJ (HST) and 3843 kJ (PST)"
)
ETA_CAUSE = (
    "the unit losses: the paper's are a fifth-order polynomial (Eq. 19) fitted to test data "
    "it does not publish, ours the Wilson model with Pourmovahed et al. (1992) coefficients; "
    "the paper's runs are dynamic (engine and speed-control transients; our dynamic verifier "
    "is within 0.4 % of the quasi-static engine energy)"
)
TABLE8_GAPS = (  # (architecture, quantity, computed today, its gap to the paper, cause)
    ("hst", "wheel_energy_kj", 3441.7, +0.110, E_CW_CAUSE),
    ("hst", "engine_energy_kj", 4783.1, +0.095, E_CE_CAUSE),
    ("hst", "efficiency", 0.7196, +0.015, ETA_CAUSE),  # 72.0 against 70.9 %
    ("pst", "wheel_energy_kj", 3441.7, +0.140, E_CW_CAUSE),
    ("pst", "engine_energy_kj", 4380.6, +0.112, E_CE_CAUSE),
    ("pst", "efficiency", 0.7857, +0.026, ETA_CAUSE),  # 78.6 against 76.6 %
)


def _table8_printed():
    from pstopt.sizing.paper_check import load_printed

    table = load_printed()["table8"]
    return {
        arch: {
            "design": row["design"],
            "wheel_energy_kj": float(row["wheel_energy_kj"]),
            "engine_energy_kj": float(row["engine_energy_kj"]),
            "efficiency": float(row["efficiency_pct"]) / 100,
        }
        for arch, row in ((a, table[a]) for a in ("hst", "pst"))
    }, table["cycle"]


@pytest.mark.parametrize(
    "arch, quantity, recorded, gap, cause",
    TABLE8_GAPS,
    ids=[f"{a}-{q}" for a, q, *_ in TABLE8_GAPS],
)
def test_table8_gap_stays_as_recorded(paper_results, arch, quantity, recorded, gap, cause):
    printed, cycle = _table8_printed()
    assert cycle == "paper-120s" and cause
    computed = paper_results.loc[printed[arch]["design"], quantity]
    assert_allclose(
        computed,
        recorded,
        rtol=1e-4,
        err_msg=f"{arch} {quantity} moved: update TABLE8_GAPS and the README, with why",
    )
    assert_allclose(computed / printed[arch][quantity] - 1, gap, atol=5e-4)


def test_table8_saving_of_the_pst(paper_results):
    """The PST saves engine energy against the HST (ours 8.4 %). Table 8 gives 9.75 %, but the
    paper's PST run also did 2.6 % less wheel work (3019 against 3100 kJ); at equal wheel work
    its efficiencies give 1 - 70.9/76.6 = 7.4 %. Ours does equal wheel work, so its saving must
    lie between those two readings of the paper; and the PST must follow the cycle."""
    printed, _ = _table8_printed()
    hst, pst = paper_results.loc["paper-hst"], paper_results.loc["paper-pst"]
    saving = 1 - pst["engine_energy_kj"] / hst["engine_energy_kj"]
    at_equal_work = 1 - printed["hst"]["efficiency"] / printed["pst"]["efficiency"]
    table = 1 - printed["pst"]["engine_energy_kj"] / printed["hst"]["engine_energy_kj"]
    assert_allclose([at_equal_work, table], [0.0744, 0.0975], atol=5e-5)
    assert at_equal_work < saving < table
    assert_allclose(pst["wheel_energy_kj"], hst["wheel_energy_kj"], rtol=1e-12)
    assert pst["feasible"]


def test_displacements_as_section_5_2(scenarios):
    sc = scenarios["paper-120s"]
    batch = batch_from_designs([CAT.design("paper-hst"), CAT.design("paper-pst")], CAT)
    pts = evaluate_points(design_arrays(batch, sc), sc, slice(0, 2))
    t = sc.load.time_s
    cruise = (t > 26) & (t < 34)
    assert np.all((pts["beta2"][1, cruise] <= -0.05) & (pts["beta2"][1, cruise] >= -0.30))
    phase2_steady = ((t > 76) & (t < 84)) | ((t > 106) & (t < 114))
    assert_allclose(pts["beta1"][1, phase2_steady], 1.0)
    assert np.all(
        (pts["beta2"][1, phase2_steady] <= -0.45) & (pts["beta2"][1, phase2_steady] >= -0.85)
    )
    assert_allclose(pts["beta2"][0, phase2_steady], -1.0)
    # sequential control: Unit 1 strokes first (Unit 2 at full), then Unit 2 de-strokes
    start = (t > 0) & (t < 6)
    b1, b2 = pts["beta1"][1, start], pts["beta2"][1, start]
    stroking = b1 < 1.0
    assert np.all(b2[stroking] == -1.0) and np.all(np.diff(b1[stroking]) >= -1e-9)


# --- command line -----------------------------------------------------------------------------


def test_simulate_cli_json_trace_and_plot(tmp_path, capsys):
    import json

    from pstopt.cli import main

    trace_csv, plot_png = tmp_path / "t.csv", tmp_path / "f.png"
    assert (
        main(
            [
                "simulate",
                "--design",
                "paper-pst",
                "--json",
                "--trace",
                str(trace_csv),
                "--plot",
                str(plot_png),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    for key in (
        "engine_energy_kj",
        "wheel_energy_kj",
        "efficiency",
        "feasible",
        "reasons",
        "max_dp_bar",
    ):
        assert key in out
    tr = pd.read_csv(trace_csv)
    assert list(tr.columns) == [
        "time_s",
        "speed_cmd_kmh",
        "speed_kmh",
        "gear",
        "beta1",
        "beta2",
        "dp_bar",
        "engine_speed_rpm",
        "engine_power_kw",
        "wheel_power_kw",
        "unit2_torque_nm",
        "efficiency",
        "engine_torque_nm",
        "fuel_rate_g_per_h",
        "unit1_speed_rpm",
        "unit2_speed_rpm",
    ]
    assert len(tr) == 1200 and plot_png.stat().st_size > 10_000
    # the trace integrates to the reported energies and fuel (the engine energy is the
    # positive part: where the braking transmission drives the engine it does not count)
    assert_allclose(
        (tr["engine_power_kw"].clip(lower=0.0) * 0.1).sum(), out["engine_energy_kj"], rtol=1e-6
    )
    assert_allclose((tr["fuel_rate_g_per_h"] * 0.1 / 3.6e6).sum(), out["fuel_kg"], rtol=1e-6)


def test_plot_unit_cli_and_unknown_id(tmp_path, capsys):
    from pstopt.cli import main

    assert main(["catalog", "plot-unit", "S90-075", "--out", str(tmp_path / "m.png")]) == 0
    assert (tmp_path / "m.png").stat().st_size > 10_000
    assert main(["catalog", "plot-unit", "S90-999", "--out", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err
    assert "S90-999" in err and "known ids" in err and "Traceback" not in err


def test_cycle_with_more_gears_than_the_design_is_bad_input(tmp_path, capsys):
    from pstopt.cli import main

    cycle = CAT.cycle("paper-120s")
    cycle.loc[cycle["time_s"] > 100, "gear"] = 3
    path = tmp_path / "three-gears.csv"
    cycle.to_csv(path, index=False)
    assert main(["simulate", "--design", "paper-hst", "--cycle", str(path)]) == 1
    err = capsys.readouterr().err
    assert "three-gears.csv: gear: the cycle uses gears 1..3 but the designs have 2" in err


def test_recirculation_beyond_the_full_mechanical_point(scenarios):
    """A PST driven past its full mechanical point: the ring reverses, Unit 1 motors, Unit 2
    pumps over centre (power recirculates), the cycle is still followed and costs more energy
    than the same design with its mechanical point at the top speed."""
    base = replace(CAT.design("paper-pst"), planetary_ratio=0.5, split_ratio_1=1.8)
    at_top = replace(base, name="at-top", gearbox_ratios=(20.0, 4.5))  # ring just stops at 40 km/h
    beyond = replace(base, name="beyond", gearbox_ratios=(20.0, 5.0))  # ring reverses from ~36 km/h
    sc = scenarios["paper-120s"]
    batch = batch_from_designs([at_top, beyond], CAT)
    r = simulate_batch(batch, sc).set_index("name")
    assert r.loc["beyond", "feasible"] and r.loc["beyond", "ring_reversed_s"] > 10.0
    assert r.loc["at-top", "ring_reversed_s"] < 1.0
    assert r.loc["beyond", "engine_energy_kj"] > r.loc["at-top", "engine_energy_kj"]
    pts = evaluate_points(design_arrays(batch, sc), sc, slice(1, 2))
    cruise = (sc.load.time_s > 26) & (sc.load.time_s < 34)
    assert np.all(pts["speed1_radps"][0, cruise] < 0)  # Unit 1 runs backwards ...
    assert np.all(pts["unit1_torque_nm"][0, cruise] > 0)  # ... still holding the ring: it motors
    assert np.all(pts["beta2"][0, cruise] > 0)  # Unit 2 over centre: it pumps (+)
    # Unit 1's hydraulic power is negative (it takes flow), Unit 2's positive.
    assert np.all(pts["speed1_radps"][0, cruise] * pts["unit1_torque_nm"][0, cruise] < 0)


def test_kernel_solves_each_distinct_operating_point_once(scenarios):
    """The kernel's step compression against a brute-force grouping of the cycle's steps by
    their operating point (wheel torque, wheel speed, gear, moving): the same points in order
    of first occurrence, each weighted by the total time of its steps."""
    from pstopt.simulate.kernel import distinct_steps

    load = scenarios["paper-120s"].load
    first, weight, spread = distinct_steps(load)
    groups = {}  # dicts keep insertion order: first occurrence
    for k, key in enumerate(
        zip(load.wheel_torque_nm, load.wheel_speed_radps, load.gear_index, load.moving)
    ):
        groups.setdefault(key, [k, 0.0])[1] += load.dt_s[k]
    assert list(first) == [g[0] for g in groups.values()]
    assert_allclose(weight, [g[1] for g in groups.values()], rtol=1e-12)
    assert len(first) == 804  # of 1200 steps (README)


def _at_points(design, points):
    """Operating points of one design at (wheel speed [km/h], wheel torque [N m], gear index)."""
    from pstopt.simulate.cycles import RoadLoad

    speed, torque, gear = (np.array(c, float) for c in zip(*points))
    n = len(points)
    load = RoadLoad(
        time_s=np.arange(n) + 0.5,
        dt_s=np.ones(n),
        speed_cmd_kmh=speed,
        wheel_speed_radps=speed / 3.6 / VEHICLE.rolling_radius_m,
        wheel_torque_nm=torque,
        gear_index=gear.astype(np.int64),
        moving=np.ones(n, bool),
    )
    sc = replace(Scenario.build(CAT.cycle("short-loading-40s"), VEHICLE, ENGINE), load=load)
    batch = batch_from_designs([design], CAT)
    return evaluate_points(design_arrays(batch, sc), sc, slice(0, 1)), batch


def test_mesh_losses_follow_the_power_flow_where_a_units_drag_exceeds_its_torque():
    """Regression (found by tests/test_properties.py): a PST at no wheel demand, where Unit 2 on
    its motoring side has more drag than hydraulic torque so the sun shaft drives it, and in
    light braking, where Unit 1's drag exceeds its motor torque so the engine drives the ring.
    Split gear 2 (first), split gear 1 and the planetary (second) then carry power the other
    way; their losses were negative (a mesh that made energy). By hand at the first point:
    Unit 2's output torque T2 < 0 enters the S shaft as T2 i2 / eta_g2, so the sun carries
    -T2 i2 / eta_g2 and the ring i_o times that (Eq. 22)."""
    pst = replace(
        CAT.design("paper-pst"),
        unit1="S90-042",
        unit2="S90-042",
        gearbox_ratios=(8.0, 2.0),
        axle_ratio=3.0,
        engine_speed_rpm=1300.0,
        planetary_ratio=1.0,
        split_ratio_1=1.0,
    )
    for design, point in (
        (replace(pst, split_ratio_2=3.0), (3.0, 0.0, 0)),
        (replace(pst, split_ratio_2=1.0), (1.0, -1.0, 0)),
    ):
        pts, batch = _at_points(design, [point])
        assert not pts["flags"][0, 0, 4]
        losses = pts["losses_w"][0, 0]
        assert np.all(losses >= 0), dict(zip(LOSS_NAMES, losses))
        balance = pts["engine_power_w"] - pts["wheel_power_w"] - losses.sum()
        assert abs(balance[0, 0]) < 1e-9 * losses.sum()
    pts, batch = _at_points(replace(pst, split_ratio_2=3.0), [(3.0, 0.0, 0)])
    t1, t2 = pts["unit1_torque_nm"][0, 0], pts["unit2_torque_nm"][0, 0]
    assert t2 < 0 and pts["beta2"][0, 0] < 0  # motoring side, driven by the sun
    eta = VEHICLE.efficiency.split_gear_2
    sun = -t2 * 3.0 / eta
    assert_allclose(t1 / (1.0 * VEHICLE.efficiency.split_gear_1), 1.0 * sun, rtol=1e-9)


def test_a_point_without_a_consistent_steady_state_is_flagged():
    """Regression: with Unit 2 far over its speed at no demand, neither form of mode B (Unit 2
    driving or driven) nor mode C has a root where Unit 2's torque has the sign the form
    assumes; the point was returned as solved with a negative mesh loss, it is now flagged."""
    design = replace(
        CAT.design("paper-pst"),
        unit1="S90-075",
        unit2="S90-180",
        gearbox_ratios=(8.0, 4.0),
        axle_ratio=5.75,
        engine_speed_rpm=1709.0,
        planetary_ratio=3.5,
        split_ratio_1=2.15625,
        split_ratio_2=2.59375,
    )
    pts, _ = _at_points(design, [(19.25, 0.0, 1)])
    assert pts["flags"][0, 0, 4]


def test_compiled_kernels_are_cached_by_the_sources_they_compile_in():
    """The scoring, candidate and dp kernels are cached on disk (numba) with a key that holds
    the hash of the modules they compile in, so an edit to the point solver, the loss model or
    the fuel map recompiles them instead of loading stale code (simulate/compiled.py)."""
    from pstopt.simulate import control, engine, fuel, kernel, losses, point, pointsolve
    from pstopt.simulate.compiled import source_hash

    for dispatcher, modules in (
        (kernel._kernel, (pointsolve, losses, fuel, engine, point)),
        (control._candidate_kernel, (pointsolve, losses, fuel, engine, point)),
        (control._dp_kernel, (fuel, engine)),
    ):
        cells = [c.cell_contents for c in dispatcher.py_func.__closure__]
        assert source_hash(*modules) in cells
        assert type(dispatcher._cache).__name__ != "NullCache"
    assert source_hash(pointsolve) != source_hash(losses)


def test_bench_mode_breakdown_solves_every_interval_of_each_mode():
    """``pstopt bench``'s per-mode figures: each one-mode cycle has all its intervals distinct
    (else the kernel's de-duplication would flatter it) and the set-up cycle one point."""
    from pstopt.studies.bench import MODE_INTERVALS, measure_modes

    out = measure_modes(
        batch_from_designs([CAT.design("paper-pst"), CAT.design("paper-hst")], CAT), CAT
    )
    points = {name: v["points"] for name, v in out.items()}
    assert points.pop("set-up per design (one standstill point)") == 1
    assert set(points.values()) == {MODE_INTERVALS}
    assert all(v["ns_per_point_per_core"] > 0 for v in out.values())


def test_bench_loss_terms_zero_each_wilson_term(scenarios):
    """``pstopt bench``'s per-loss-term figures time the kernel with each Wilson term zeroed:
    one variant per term of wilson_terms, plus every term and none."""
    from pstopt.studies.bench import LOSS_TERMS, measure_loss_terms

    out = measure_loss_terms(
        batch_from_designs([CAT.design("paper-pst")], CAT), scenarios["paper-120s"]
    )
    from pstopt.simulate.losses import wilson_terms

    batch = batch_from_designs([CAT.design("paper-pst")], CAT)
    assert wilson_terms(batch.displacement1_m3rad, batch.loss1).shape[1] == len(LOSS_TERMS)
    assert list(out) == ["every term", *(f"without {t}" for t in LOSS_TERMS), "no loss at all"]
    assert all(v > 0 for v in out.values())


def test_bench_profile_times_every_piece_with_the_pruning_fixed(scenarios):
    """``pstopt bench``'s profile: a row per piece (every candidate solved and screened on its
    own, the set-up, the balance, the setting, the losses, the fuel), finite, and the whole
    evaluation costing more than the set-up every candidate shares."""
    from pstopt.simulate.pointsolve import N_CANDIDATES
    from pstopt.simulate.quasistatic import design_arrays
    from pstopt.studies.bench import candidate_label, profile_table

    scenario = scenarios["paper-120s"]
    arrays = design_arrays(batch_from_designs([CAT.design("paper-pst")], CAT), scenario)
    table = profile_table(arrays, scenario, repeats=1)
    assert (
        sum(candidate_label(c) in row for row in table for c in range(N_CANDIDATES))
        == 2 * N_CANDIDATES
    )
    assert all(np.isfinite(v) for v in table.values())
    first, *_, last = table.values()
    assert last > first > 0


def test_vectorised_candidates_solve_what_one_design_at_a_time_solves(scenarios):
    """The profile's designs-innermost loop (``lane_points``, the bench's vectorised figures)
    sums the same roots and torques as each design's candidates solved one at a time: the
    block's rows hold the kernel's state, the predicted candidate is the kernel's first."""
    from pstopt.simulate import profile
    from pstopt.simulate.point import RELATIONS, distinct_steps, kernel_arguments, point_inputs
    from pstopt.simulate.point import unit_terms
    from pstopt.simulate.quasistatic import design_arrays
    from pstopt.studies.bench import feasible_pst_designs, vectorised_candidates

    scenario = scenarios["paper-120s"]
    arrays = design_arrays(batch_from_designs(feasible_pst_designs(CAT, 8, 0), CAT), scenario)
    steps = distinct_steps(scenario.load)[0][::10]
    args = kernel_arguments(arrays, scenario, steps)
    w_e = np.ascontiguousarray(np.asarray(arrays["w_e"], float).reshape(8, 1))
    rhs = predicted = six = 0.0
    for j in range(8):
        for k in range(len(steps)):
            i = point_inputs(*args, j, k, w_e[j, 0])
            st = RELATIONS.point_state(*i[:8], unit_terms(args[0][2], j), unit_terms(args[0][3], j),
                                       *i[10:16], i[17], 0.0, 0.0, 0.0)  # fmt: skip
            state = (-st[1], st[11], i[8], i[9], st[4], st[5], st[6], st[7], st[9], st[10])
            first = RELATIONS.predicted(st[11][0], st[11][2], *state[0:1], *state[2:8])
            rhs += state[0]
            predicted += profile._candidate_sum(first, *state)
            six += sum(profile._candidate_sum(c, *state) for c in range(6))
    totals = [profile._lanes(stage, 4, *args, w_e) for stage in range(3)]
    assert totals[0] == pytest.approx(rhs, rel=1e-12)
    assert totals[1] == pytest.approx(predicted, rel=1e-9)
    assert totals[2] == pytest.approx(six, rel=1e-9)
    with pytest.raises(ValueError, match="fewer than a block of 64"):
        profile.lane_points(arrays, scenario, 1, block=64)
    out = vectorised_candidates(arrays, scenario, block=4, repeats=1)
    assert out["block"] == 4
    assert out["six_candidates"].keys() == {
        "label",
        "vectorised",
        "one_design_at_a_time",
        "speed_up",
    }
    # the scalar side of the comparison: the profile's stage 10 solves the same predicted ones
    scalar = [profile._profile(stage, 0, *args, w_e) for stage in (0, 10)]
    assert scalar[1] - scalar[0] == pytest.approx(predicted, rel=1e-9)


def test_cli_bench_profile_prints_every_piece_and_the_vectorised_candidates(capsys):
    """``pstopt bench --profile`` on a small batch: the table's rows per cycle, the loss terms
    and the vectorised candidates in text; the same figures, with the machine, in JSON."""
    import json

    from pstopt.cli import main
    from pstopt.simulate.profile import LANE_STAGES

    assert main(["bench", "--profile", "--profile-designs", "16", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    lanes = figures["vectorised_over_designs"]
    assert figures["designs"] == 16 and figures["machine"]["cpu_model"]
    assert lanes["block"] == 16  # a batch smaller than a block is one block
    rows = (lanes["predicted_candidate"], lanes["six_candidates"])
    assert [v["label"] for v in rows] == list(LANE_STAGES[1:])
    assert all(np.isfinite(v["vectorised"]) for v in rows)
    assert main(["bench", "--profile", "--profile-designs", "16"]) == 0
    text = capsys.readouterr().out
    assert "where the evaluator's time goes" in text and "by loss term" in text
    assert "with the designs innermost (blocks of 16" in text


def test_bench_records_the_machine_beside_every_figure():
    """``pstopt bench --json``: each section carries the CPU model, thread count, numba's
    version and the date."""
    import numba

    from pstopt.studies.bench import machine_record, with_machine

    out = with_machine({"quasistatic": {"seconds": 1.0}, "peak_memory_mib": 3.0})
    record = machine_record()
    assert out["quasistatic"]["machine"].keys() == record.keys() == out["machine"].keys()
    assert record["numba"] == numba.__version__ and record["threads"] == numba.get_num_threads()
    assert record["cpu_model"] and record["date_utc"].startswith("20")


def test_bench_times_fastsim_example_when_installed():
    """With the optional ``fastsim`` extra, the bench runs FASTSim's own example (UDDS, 1370
    one-second steps) and reports its steps/s and the ratio; skipped without it."""
    pytest.importorskip("fastsim")
    from pstopt.studies.bench import measure_fastsim

    out = measure_fastsim(
        {"one_thread_design_steps_per_s": 1e6, "design_steps_per_s": 2e6}, repeats=1
    )
    assert out["steps"] == 1370 and out["steps_per_s"] > 0
    assert out["ratio_wall"] == pytest.approx(2 * out["ratio_one_thread"])


@pytest.mark.parametrize("cycle", ["paper-120s", "short-loading-40s", "v-loading-27s"])
def test_peak_efficiency_is_what_the_engine_gives_the_drive_and_never_above_one(cycle):
    """The peak (and the trace's instantaneous) efficiency divide the wheels' power by the
    engine's less the work hydraulics and less the power into the rotating parts: where those
    give their energy back (Unit 1 slowing as a PST's output speeds up) it counts as given. The
    engine power alone gave paper-pst 1.065 on paper-120s and 1.242 on short-loading-40s. The
    kernel's peak is the trace's (the reference's) at the same point."""
    from pstopt.simulate.designs import simulate_designs

    catalog = load_catalog()
    designs = [catalog.design(n) for n in ("paper-hst", "paper-pst", "paper-tc")]
    results, traces = simulate_designs(designs, catalog, cycle, traces=True)
    for _, row in results.iterrows():
        assert 0.5 < row["peak_efficiency"] <= 1.0, (row["name"], row["peak_efficiency"])
        trace = traces[row["name"]]
        assert trace["efficiency"].max() <= 1.0
        moving = trace["speed_kmh"].abs() > 0
        # the trace counts road power (wheels less brakes); where no brake acts it is the same
        assert trace.loc[moving, "efficiency"].max() <= row["peak_efficiency"] + 1e-9
