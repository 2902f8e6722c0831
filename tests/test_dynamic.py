"""Tests of the dynamic (time-domain) model: the paper designs on paper-120s against the
quasi-static scores, the energy balance (over the cycle, where the vehicle moves with the stored
energy by hand, on random designs), step-size convergence, the paper's Section 5.2
displacement sequence, numpy against numba, each reason of infeasibility in a case built for
it, the array layout, the parameter file, the CLI.

The paper designs' figures with the default parameter set (dt = 1 ms: tracking RMS, engine
energy against the quasi-static, the balance residual) are recorded and checked in
tests/test_validation_records.py (``PAPER_DYNAMIC``) and shown on the Validation page; this
file holds the bounds (halving the step moves the engine energy by less than 0.05 %)."""

import json
import re
import shutil
from dataclasses import fields, replace

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.errors import InputError
from pstopt.simulate.batch import batch_from_designs
from pstopt.catalog.validate import read_catalog
from pstopt.domain import DynamicParams
from pstopt.simulate.dynamic import (
    REASONS,
    DynamicScenario,
    run_dynamic,
    simulate_dynamic,
    trace_dynamic,
)
from pstopt.simulate.pointsolve import LOSS_NAMES
from pstopt.simulate.quasistatic import simulate_batch
from pstopt.simulate.quasistatic import trace as qs_trace
from pstopt.units import KMH_TO_MPS, RPM_TO_RADPS

CAT = load_catalog()
VEHICLE = CAT.vehicle("paper-10t")
ENGINE = CAT.engine("jd-4045-90kw")
PAPER = [CAT.design("paper-hst"), CAT.design("paper-pst")]
PARAMS = CAT.dynamic("default")
SHAFTS = VEHICLE.inertias


def cycle_until(t_end):
    cycle = CAT.cycle("paper-120s")
    return cycle[cycle["time_s"] <= t_end + 1e-9].reset_index(drop=True)


@pytest.fixture(scope="module")
def scenario():
    return DynamicScenario.build(CAT.cycle("paper-120s"), VEHICLE, ENGINE, name="paper-120s")


@pytest.fixture(scope="module")
def paper_batch():
    return batch_from_designs(PAPER, CAT)


@pytest.fixture(scope="module")
def paper_run(scenario, paper_batch):
    batch = paper_batch
    return run_dynamic(batch, scenario, PARAMS, trace=(0, 1))


@pytest.fixture(scope="module")
def results(paper_run):
    return paper_run.results.set_index("name")


@pytest.fixture(scope="module")
def quasistatic(scenario, paper_batch):
    return simulate_batch(paper_batch, scenario.quasistatic).set_index("name")


# --- the checks of the brief, on the paper designs ------------------------------------------


def test_paper_designs_follow_the_cycle(results):
    """Speed-tracking RMS error below 0.5 km/h (measured: 0.23 HST, 0.17 PST)."""
    for name in ("paper-hst", "paper-pst"):
        row = results.loc[name]
        assert row["completed"] and row["end_time_s"] == pytest.approx(120.0)
        assert row["tracking_rms_kmh"] < 0.5
        assert row["tracking_max_kmh"] < 2.0
    # The quasi-static HST exceeds the full-load curve by 1 % at 24.8 s; the dynamic engine
    # droops instead (a few rpm), less than the 5 % counted as overload.
    assert results.loc["paper-pst", "feasible"] and results.loc["paper-hst", "feasible"]


def test_engine_energy_within_3_percent_of_quasistatic(results, quasistatic):
    """E_CE (positive part of T_L omega_E) against simulate_batch (measured: -0.2 %, +0.4 %)."""
    for name in ("paper-hst", "paper-pst"):
        ratio = results.loc[name, "engine_energy_kj"] / quasistatic.loc[name, "engine_energy_kj"]
        assert abs(ratio - 1.0) < 0.03, (name, ratio)
    # The PST's saving survives the dynamics (quasi-static 8.4 %).
    saving = (
        1
        - results.loc["paper-pst", "engine_energy_kj"]
        / results.loc["paper-hst", "engine_energy_kj"]
    )
    assert 0.05 < saving < 0.12
    # Net wheel energy: the same road work (the cycle ends at rest) within the tracking error.
    assert_allclose(results["wheel_energy_kj"], quasistatic["wheel_energy_kj"], rtol=0.01)


def test_paper_designs_keep_their_recorded_dynamic_energies(results):
    """The paper's designs through the general description of every architecture (mass matrix
    from the kinematic coefficients, the torque map, the generalised command) give what the
    paper-only model gave: 4771.508 kJ (HST) and 4396.541 kJ (PST), equal to 1e-13 when the
    general path replaced it. With the stiffer engine governor of 2026-12-20 (kp 0.16, ki 1.0
    against 0.04, 0.3) they are 4771.404 and 4393.006 kJ."""
    assert results.loc["paper-hst", "engine_energy_kj"] == pytest.approx(4771.40404, rel=1e-8)
    assert results.loc["paper-pst", "engine_energy_kj"] == pytest.approx(4393.00630, rel=1e-8)
    assert results.loc["paper-pst", "loss_planetary_kj"] == pytest.approx(87.9743290, rel=1e-7)


def test_fuel_from_the_map_within_1_percent_of_quasistatic(results, quasistatic):
    """Both models burn the engine's fuel map (measured: -0.25 % HST, +0.07 % PST), in kg, L
    and mean L/h."""
    assert ENGINE.fuel_map is not None
    for column in ("fuel_kg", "fuel_l", "fuel_l_per_h"):
        assert_allclose(results[column], quasistatic[column], rtol=0.01)


def test_energy_balance_closes(results):
    """Over the whole cycle (at rest at both ends): engine = road work + brakes + losses + valve
    losses - charge supply + shift + stored, to the brief's 0.5 % and to what the scheme
    achieves; what is left is the scheme's known O(dt) mismatch (explicit unit torque against
    implicit flow), all of it."""
    r = results
    assert (r["balance_residual"].abs() < 0.005).all()
    assert (r["balance_residual"].abs() < 1e-4).all()  # measured about 1e-5
    assert_allclose(
        r["balance_residual"] * r["engine_energy_kj"],
        -r["numerical_mismatch_kj"],
        rtol=1e-6,
        atol=1e-9,
    )
    # The wheel energy is the road work plus the vehicle's kinetic energy (zero at both ends).
    assert_allclose(r["wheel_energy_kj"], r["road_energy_kj"], rtol=2e-3)
    assert (
        (r[[f"loss_{n}_kj" for n in LOSS_NAMES] + ["loss_relief_kj", "loss_charge_kj"]] >= 0)
        .all()
        .all()
    )


def _stored_energy_kj(design, batch, k, speed_kmh, engine_rpm, gear, mass, p_a, p_b):
    """By hand: kinetic energy of the shafts after the engine's flywheel (whose inertia is before
    the engine's output torque) and of the vehicle, by Eqs. (21), (23) and (6), plus the lines'
    pressure energy p^2 V / (2 K). [kJ]"""
    r = VEHICLE.rolling_radius_m
    v, w_e = speed_kmh * KMH_TO_MPS, engine_rpm * RPM_TO_RADPS
    w_s = design.gearbox_ratios[gear - 1] * design.axle_ratio * v / r  # gearbox input
    if design.architecture == "pst-oc-paper":
        i_o = design.planetary_ratio
        w_r = ((1 + i_o) * w_e - w_s) / i_o  # Willis, Eq. (6)
        w1, w2 = w_r / design.split_ratio_1, design.split_ratio_2 * w_s
        shafts = SHAFTS.input_shaft_kgm2 * w_e**2 + SHAFTS.planetary_member_kgm2 * w_r**2
    else:
        w1, w2 = w_e, w_s
        shafts = SHAFTS.input_shaft_kgm2 * w_e**2
    shafts += (
        batch.inertia1_kgm2[k] * w1**2
        + batch.inertia2_kgm2[k] * w2**2
        + SHAFTS.output_shaft_kgm2 * w_s**2
    )
    vehicle = (mass + SHAFTS.wheels_kgm2 / r**2) * v**2
    lines = (PARAMS.volume_a_m3 * p_a**2 + PARAMS.volume_b_m3 * p_b**2) / PARAMS.bulk_modulus_pa
    return 0.5 * (shafts + vehicle + lines) / 1e3


def test_the_old_inertias_argument_says_where_the_inertias_are(scenario, paper_batch):
    """``UnitInertias`` / ``unit_inertias`` and ``inertias=`` are gone: every inertia comes from
    where the quasi-static model takes it; the old API is refused with where that is."""
    with pytest.raises(TypeError, match=r"units\.csv.*vehicle's \(its file's \[inertias\]\)"):
        run_dynamic(paper_batch, scenario, PARAMS, inertias=object())
    with pytest.raises(ImportError, match="unit_inertias was removed: the units' inertias"):
        from pstopt.simulate.dynamic import unit_inertias  # noqa: F401


@pytest.mark.parametrize("t_end", [32.0, 84.0])
def test_energy_balance_while_moving(t_end, paper_batch):
    """Cut where the vehicle moves, so that the stored energy counts: at 40 km/h cruising on
    asphalt (t = 32 s) and pulling 25 kN at 5 km/h with 3 t of cargo (t = 84 s). The stored
    energy by hand from the trace's steady end state, the wheel work against the road work and
    the vehicle's kinetic energy, and the balance with the stored energy by hand."""
    batch = paper_batch
    cycle = cycle_until(t_end)
    sc = DynamicScenario.build(cycle, VEHICLE, ENGINE)
    run = run_dynamic(batch, sc, PARAMS, trace=(0, 1))
    end = cycle.iloc[-1]
    mass = VEHICLE.mass_kg + end["cargo_kg"]
    for k, design in enumerate(PAPER):
        row, last = run.results.iloc[k], run.traces[design.name].iloc[-1]
        assert row["completed"]
        state = dict(
            speed_kmh=last["speed_kmh"],
            engine_rpm=last["engine_speed_rpm"],
            gear=int(end["gear"]),
            mass=mass,
            p_a=last["p_a_bar"] * 1e5,
            p_b=last["p_b_bar"] * 1e5,
        )
        start = dict(
            speed_kmh=0.0,
            engine_rpm=design.engine_speed_rpm,
            gear=1,
            mass=VEHICLE.mass_kg,
            p_a=PARAMS.charge_pressure_pa,
            p_b=PARAMS.charge_pressure_pa,
        )
        stored = _stored_energy_kj(design, batch, k, **state) - _stored_energy_kj(
            design, batch, k, **start
        )
        assert stored == pytest.approx(row["stored_energy_change_kj"], rel=2e-3)
        # The wheels' work is the road's plus the vehicle's kinetic energy (the gearbox and axle
        # efficiencies do not enter it), up to what the clutch's impulse at the shift gives the
        # vehicle (measured at rest after it: 0.07 kJ HST, 0.33 kJ PST).
        vehicle_ke = 0.5 * mass * (last["speed_kmh"] * KMH_TO_MPS) ** 2 / 1e3
        assert row["wheel_energy_kj"] - row["road_energy_kj"] == pytest.approx(vehicle_ke, abs=0.5)
        losses = sum(row[f"loss_{n}_kj"] for n in LOSS_NAMES)
        spent = (
            row["road_energy_kj"]
            + row["brake_energy_kj"]
            + losses
            + row["loss_relief_kj"]
            + row["loss_charge_kj"]
            - row["charge_supply_kj"]
            + row["loss_shift_kj"]
            + stored
        )
        engine_net = row["engine_energy_kj"] - row["engine_absorbed_kj"]
        assert engine_net - spent == pytest.approx(
            -row["numerical_mismatch_kj"], abs=2e-4 * row["engine_energy_kj"]
        )
    # What the balance leaves is first order in the step.
    fine = simulate_dynamic(batch, sc, PARAMS, dt=PARAMS.time_step_s / 2)
    ratio = fine["balance_residual"] / run.results["balance_residual"]
    assert ((ratio > 0.4) & (ratio < 0.6)).all(), ratio


def test_balance_is_the_schemes_mismatch_on_random_designs():
    """Random HST and PST designs (units and ratios drawn wide; some cannot drive the cycle) on
    short-loading-40s (reverse, hard stops braking through the transmission, a 50 kN pull):
    whatever happens, the balance leaves only the scheme's mismatch (measured: to 1e-14 of the
    engine energy), and that is below 1e-3."""
    rng = np.random.default_rng(7)
    units = ["S90-042", "S90-055", "S90-075", "S90-100", "S90-130"]
    designs = [
        replace(
            PAPER[k % 2],
            name=f"random-{k}",
            unit1=str(rng.choice(units)),
            unit2=str(rng.choice(units)),
            gearbox_ratios=(rng.uniform(12, 40), rng.uniform(3, 8)),
            engine_speed_rpm=rng.uniform(1800, 2300),
            planetary_ratio=rng.uniform(0.4, 3.0),
            split_ratio_1=rng.uniform(0.8, 3.0),
            split_ratio_2=rng.uniform(0.4, 2.0),
        )
        for k in range(8)
    ]
    sc = DynamicScenario.build(CAT.cycle("short-loading-40s"), VEHICLE, ENGINE)
    r = simulate_dynamic(batch_from_designs(designs, CAT), sc, PARAMS)
    assert not r["completed"].all() and r["completed"].any()
    assert (r["balance_residual"].abs() < 1e-3).all()
    assert_allclose(
        r["balance_residual"] * r["engine_energy_kj"],
        -r["numerical_mismatch_kj"],
        rtol=1e-6,
        atol=1e-9,
    )


def test_halving_the_step_changes_engine_energy_by_less_than_0_2_percent(
    scenario, paper_batch, results
):
    batch = paper_batch
    fine = simulate_dynamic(batch, scenario, PARAMS, dt=PARAMS.time_step_s / 2).set_index("name")
    change = fine["engine_energy_kj"] / results["engine_energy_kj"] - 1.0
    assert (change.abs() < 0.002).all(), change
    assert (change.abs() < 0.0005).all(), change  # measured about 1e-4


def test_displacements_follow_section_5_2(paper_run):
    """Unit 1 strokes first with Unit 2 at full motoring; then Unit 2 de-strokes; the shift at
    10 km/h sends Unit 2 back to -100 % and Unit 1 de-strokes; cruise PST Unit 2 near -16 %;
    slowing down, Unit 2 returns to -100 % before Unit 1 de-strokes to zero; phase II PST Unit 1
    at full stroke with Unit 2 part-stroked, HST Unit 2 at full."""
    for name in ("paper-hst", "paper-pst"):
        tr = paper_run.traces[name]
        t, b1, b2 = tr["time_s"].to_numpy(), tr["beta1"].to_numpy(), tr["beta2"].to_numpy()
        before = t < 6.2
        stroking = before & (b1 < 0.9)  # (lags blur the hand-over near full stroke)
        assert np.all(b2[stroking] < -0.97)  # Unit 2 at full while Unit 1 strokes
        assert np.all(np.diff(b1[stroking]) > -1e-3)
        destroking = before & (b1 > 0.999)
        assert destroking.sum() >= 10 and np.all(np.diff(b2[destroking]) > -1e-3)
        # the shift: gear 2 from the interval where the simulated speed reaches 10 km/h
        first_high = np.argmax(tr["gear"].to_numpy() == 2)
        assert tr["speed_kmh"].iloc[first_high - 1] == pytest.approx(10.0, abs=0.5)
        after = (t > 7.0) & (t < 9.0)
        assert np.all(b2[after] < -0.97) and np.all(b1[after] < 0.8)
        # slowing down from 40 km/h: Unit 2 to -100 % first, then Unit 1 to zero
        slowing = (t > 36) & (t < 60)
        full_motor = slowing & (b2 < -0.99)  # (the swash lags blur the hand-over by ~0.3 s)
        destroke1 = slowing & (b1 < 0.98)
        assert full_motor.any() and destroke1.any()
        assert t[full_motor].min() <= t[destroke1].min()
        assert b1[(t > 59.5) & (t < 60)].max() < 0.1
        steady = ((t > 76) & (t < 84)) | ((t > 106) & (t < 114))
        if name == "paper-pst":
            cruise = (t > 30) & (t < 34)
            assert np.all((b2[cruise] < -0.05) & (b2[cruise] > -0.30))  # paper: -16 %
            assert_allclose(b1[steady], 1.0, atol=1e-3)
            assert np.all((b2[steady] < -0.45) & (b2[steady] > -0.85))  # paper: -66 % to -67 %
        else:
            assert_allclose(b2[steady], -1.0, atol=1e-3)


def test_steady_states_agree_with_the_quasistatic_closed_form(scenario, paper_batch, paper_run):
    """At constant speed the forward model settles on the backward model's operating point."""
    batch = paper_batch
    for k, name in enumerate(("paper-hst", "paper-pst")):
        dyn = paper_run.traces[name]
        qs = qs_trace(batch, scenario.quasistatic, k)
        for lo, hi in ((80, 84), (110, 114)):
            sel = (qs["time_s"] > lo) & (qs["time_s"] < hi)
            for col in (
                "beta1",
                "beta2",
                "dp_bar",
                "engine_power_kw",
                "wheel_power_kw",
                "unit2_torque_nm",
                "engine_torque_nm",
                "fuel_rate_g_per_h",
            ):
                assert_allclose(
                    dyn[col][sel].mean(),
                    qs[col][sel].mean(),
                    rtol=5e-3,
                    atol=2e-3,
                    err_msg=f"{name} {col} {lo}-{hi} s",
                )


def test_results_and_traces_have_the_quasistatic_columns(
    scenario, paper_batch, paper_run, quasistatic
):
    assert list(paper_run.results.columns[: len(quasistatic.columns) + 1]) == [
        "name",
        *quasistatic.columns,
    ]
    for key in (
        "tracking_rms_kmh",
        "balance_residual",
        "loss_relief_kj",
        "end_time_s",
        "completed",
    ):
        assert key in paper_run.results
    qs = qs_trace(paper_batch, scenario.quasistatic, 1)
    tr = paper_run.traces["paper-pst"]
    assert list(tr.columns[: len(qs.columns)]) == list(qs.columns)
    assert len(tr) == len(qs) and np.allclose(tr["time_s"], qs["time_s"])
    assert not np.allclose(tr["speed_kmh"], tr["speed_cmd_kmh"])  # simulated, not the command
    assert np.abs(tr["speed_kmh"] - tr["speed_cmd_kmh"]).max() < 2.0
    # the trace integrates to the reported energy (interval means)
    energy = (tr["engine_power_kw"].clip(lower=0) * 0.1).sum()
    assert energy == pytest.approx(paper_run.results.loc[1, "engine_energy_kj"], rel=0.01)
    single = trace_dynamic(paper_batch, scenario, PARAMS, index=1)
    assert_allclose(single.to_numpy(float), tr.to_numpy(float))
    # the units' speeds: interval means of the steps' own, so within the largest step's
    for unit in ("1", "2"):
        top = paper_run.results.loc[1, f"max_speed{unit}_rpm"]
        assert 0.95 * top <= tr[f"unit{unit}_speed_rpm"].abs().max() <= top * (1 + 1e-9)


def test_loading_cycle_with_reverse_and_braking():
    """short-loading-40s: reverse, hard stops (braking through the transmission), 50 kN pull.
    Measured: PST +2.1 % engine energy against quasi-static; the HST lifts its relief valve
    pushing into the pile (quasi-static: 377 bar, 3 bar under the 380 bar the valve allows)."""
    sc = DynamicScenario.build(
        CAT.cycle("short-loading-40s"), VEHICLE, ENGINE, name="short-loading-40s"
    )
    batch = batch_from_designs(PAPER, CAT)
    run = run_dynamic(batch, sc, PARAMS, trace=(1,))
    r = run.results.set_index("name")
    qs = simulate_batch(batch, sc.quasistatic).set_index("name")
    pst = r.loc["paper-pst"]
    assert pst["completed"] and pst["feasible"] and pst["tracking_rms_kmh"] < 0.5
    assert abs(pst["engine_energy_kj"] / qs.loc["paper-pst", "engine_energy_kj"] - 1) < 0.05
    assert abs(pst["balance_residual"]) < 1e-3
    assert pst["engine_absorbed_kj"] > 5.0  # the engine's drag takes braking energy
    tr = run.traces["paper-pst"]
    assert tr["speed_kmh"].min() < -7.5  # reversing, signed as the cycle
    hst = r.loc["paper-hst"]
    assert not hst["feasible"] and any("relief valve" in s for s in hst["reasons"])
    assert qs.loc["paper-hst", "max_dp_bar"] > 370


@pytest.mark.parametrize(
    "cycle, wheels_kgm2",
    [("paper-120s", 0.0), ("short-loading-40s", 0.0), ("short-loading-40s", 250.0)],
)
def test_peak_efficiency_counts_the_rotating_parts_as_the_quasistatic_model_does(
    cycle, wheels_kgm2
):
    """The interval efficiency divides the wheels' work by what the engine gave the drive, less
    what spun the transmission's rotating parts up (their energy given back counts as given; the
    wheels' spin-up is in the wheels' work, as in the quasi-static road load), as the
    quasi-static model does: the two models' peaks agree within 8 %, with heavy wheels too, and
    the trace's efficiency peaks at the results' peak. Counting the engine's work alone,
    paper-pst's dynamic peak was 0.995 on short-loading-40s against the quasi-static 0.811;
    counting the wheels as rotating parts, 0.899 with 250 kg m^2 of wheels."""
    vehicle = replace(VEHICLE, inertias=replace(VEHICLE.inertias, wheels_kgm2=wheels_kgm2))
    sc = DynamicScenario.build(CAT.cycle(cycle), vehicle, ENGINE, name=cycle)
    batch = batch_from_designs(PAPER, CAT)  # the wheels are the scenario vehicle's
    run = run_dynamic(batch, sc, PARAMS, trace=(0, 1))
    qs = simulate_batch(batch, sc.quasistatic)
    for k, name in enumerate(batch.names):
        peak = run.results.loc[k, "peak_efficiency"]
        assert 0.5 < peak < 1.0
        assert peak == pytest.approx(qs.loc[k, "peak_efficiency"], rel=0.08), name
        assert np.nanmax(run.traces[name]["efficiency"]) == pytest.approx(peak, rel=1e-9)


# --- numerics: numpy reference against the compiled kernel ---------------------------------


def test_numba_kernel_matches_numpy_reference():
    from pstopt.studies.bench import feasible_pst_designs

    designs = PAPER + feasible_pst_designs(CAT, 2, seed=3)
    batch = batch_from_designs(designs, CAT)
    short = DynamicScenario.build(cycle_until(7.0), VEHICLE, ENGINE)  # through the shift
    ref = run_dynamic(batch, short, PARAMS, backend="numpy", trace=(1,))
    fast = run_dynamic(batch, short, PARAMS, backend="numba", trace=(1,))
    num = ref.results.select_dtypes("number").columns
    assert_allclose(fast.results[num].to_numpy(), ref.results[num].to_numpy(), rtol=1e-9, atol=1e-9)
    assert (fast.results["reasons"] == ref.results["reasons"]).all()
    assert_allclose(
        fast.traces["paper-pst"].to_numpy(float),
        ref.traces["paper-pst"].to_numpy(float),
        rtol=1e-9,
        atol=1e-9,
    )


@pytest.mark.parametrize(
    "dt, message",
    [(0.003, "must divide"), (0.0, "> 0"), (float("nan"), "> 0"), (0.05, "too large")],
)
def test_a_bad_time_step_is_bad_input(scenario, paper_batch, dt, message):
    """The model's own check (the CLI's --dt goes through the same): 0 is not "the default"."""
    from pstopt.errors import InputError

    with pytest.raises(InputError, match=message):
        simulate_dynamic(paper_batch, scenario, PARAMS, dt=dt)


# --- infeasible designs are results ----------------------------------------------------------

#: The start of each reason's text in ``reasons``.
REASON_TEXT = {
    "engine_stalled": "engine stalled",
    "relief_valve_open": "relief valve open for more than",
    "cannot_follow_cycle": "cannot follow the cycle",
    "unit1_overspeed": "Unit 1 over",
    "unit2_overspeed": "Unit 2 over",
    "engine_overloaded": "engine overloaded",
}


def first_times(row) -> dict:
    """Reason -> first time [s], read from a result row's ``reasons`` texts."""
    out = {}
    for text in row["reasons"]:
        (reason,) = [r for r, start in REASON_TEXT.items() if text.startswith(start)]
        out[reason] = float(re.search(r"\(first at t = (-?[\d.]+) s\)$", text).group(1))
    return out


def _run_one(design, t_end=120.0, params=PARAMS, **limits):
    """The dynamic result row of one design on paper-120s up to ``t_end``, with its units'
    speed limits replaced by ``limits`` (``max_speed1_radps``, ``max_speed2_radps``)."""
    batch = replace(
        batch_from_designs([design], CAT), **{k: np.array([v]) for k, v in limits.items()}
    )
    sc = DynamicScenario.build(cycle_until(t_end), VEHICLE, ENGINE)
    return simulate_dynamic(batch, sc, params).iloc[0], sc, batch


def _stalling_engine():
    """The HST with its engine set to 1200 rpm cannot drive the acceleration: without the
    anti-stall limiter (it only acts below low idle here) it stalls, having drooped at full
    throttle first (measured: drooped from 16.0 s, overloaded once that lasted 1 s at 17.0 s,
    stalled at 17.87 s; the limiter keeps it running)."""
    no_limiter = replace(PARAMS, anti_stall_start=0.98, anti_stall_full=0.99)
    row, _, _ = _run_one(replace(PAPER[0], engine_speed_rpm=1200.0), params=no_limiter)
    assert row["min_engine_speed_rpm"] < ENGINE.low_idle_rpm
    assert first_times(row)["engine_overloaded"] <= first_times(row)["engine_stalled"] < 20.0
    return row


def _small_units():
    """The HST on 42 cc units needs more than the relief pressure to pull and climb."""
    row, _, _ = _run_one(replace(PAPER[0], unit1="S90-042", unit2="S90-042"))
    assert row["relief_open_s"] >= PARAMS.relief_max_time_s and row["max_dp_bar"] > 380.0
    return row


def _strict_tracking():
    """A 0.01 m/s tracking limit: the error exceeds it for 0.5 s early in the first acceleration."""
    row, _, _ = _run_one(
        PAPER[1], params=replace(PARAMS, tracking_error_mps=0.01, tracking_time_s=0.5)
    )
    assert 0.5 <= first_times(row)["cannot_follow_cycle"] < 10.0
    return row


def _unit1_limit_below_standstill():
    """A PST's Unit 1 turns fastest with the vehicle at rest: (1 + i_o) n_E / (i_o i1) by
    Eq. (6) with the sun still. A limit 1 % below that trips at the first step."""
    d = PAPER[1]
    standstill = (
        (1 + d.planetary_ratio) * d.engine_speed_rpm / (d.planetary_ratio * d.split_ratio_1)
    )
    row, _, _ = _run_one(d, t_end=10.0, max_speed1_radps=0.99 * standstill * RPM_TO_RADPS)
    assert first_times(row)["unit1_overspeed"] <= 0.01
    return row


def _unit2_limit_below_shift_speed():
    """The HST's Unit 2 turns at i_I i_axle v / r in low gear (Eq. 21); a limit at 9 km/h's speed
    trips when the cycle's 1.6 km/h/s acceleration reaches 9 km/h: 5.6 s."""
    d = PAPER[0]
    w2_9kmh = d.gearbox_ratios[0] * d.axle_ratio * 9.0 * KMH_TO_MPS / VEHICLE.rolling_radius_m
    row, _, _ = _run_one(d, t_end=10.0, max_speed2_radps=w2_9kmh)
    assert first_times(row)["unit2_overspeed"] == pytest.approx(5.625, abs=0.3)
    return row


def _low_engine_speed():
    """The HST with its engine at 1850 rpm: in the quasi-static engine its torque demand passes
    the full-load curve near the end of the 0-40 km/h acceleration; in the dynamic model the
    engine then droops at full throttle soon after (measured 22.2 s and 24.8 s), without the
    anti-stall limiter (which holds the droop under the flag's 5 % here)."""
    no_limiter = replace(PARAMS, anti_stall_start=0.98, anti_stall_full=0.99)
    row, sc, batch = _run_one(
        replace(PAPER[0], engine_speed_rpm=1850.0), t_end=30.0, params=no_limiter
    )
    quasi = first_times_quasistatic(simulate_batch(batch, sc.quasistatic).iloc[0])
    assert quasi <= first_times(row)["engine_overloaded"] <= quasi + 4.0
    return row


def first_times_quasistatic(row) -> float:
    """First time the quasi-static engine's torque passes its full-load curve [s]."""
    (text,) = [s for s in row["reasons"] if s.startswith("engine torque above")]
    return float(re.search(r"first at t = ([\d.]+) s", text).group(1))


REASON_CASES = {
    "engine_stalled": _stalling_engine,
    "relief_valve_open": _small_units,
    "cannot_follow_cycle": _strict_tracking,
    "unit1_overspeed": _unit1_limit_below_standstill,
    "unit2_overspeed": _unit2_limit_below_shift_speed,
    "engine_overloaded": _low_engine_speed,
}


@pytest.mark.parametrize("reason", REASONS)
def test_each_reason_fires_in_a_case_built_for_it(reason):
    """Each reason in a design built to trigger it, at the time the physics says (the cases'
    docstrings); the first three end the design's run at that time, the others do not."""
    row = REASON_CASES[reason]()
    times = first_times(row)
    assert reason in times and not row["feasible"]
    ends = reason in ("engine_stalled", "relief_valve_open", "cannot_follow_cycle")
    assert row["completed"] != ends
    if ends:
        assert row["end_time_s"] == pytest.approx(times[reason], abs=0.01)
    else:  # nothing else went wrong in these cases
        assert list(times) == [reason]


def test_polynomial_loss_model_is_refused(scenario, paper_batch):
    batch = paper_batch
    fake = replace(batch, poly1=np.zeros((2, 3, 2)))
    with pytest.raises(InputError, match="Wilson"):
        simulate_dynamic(fake, scenario, PARAMS)


def test_layout_packs_every_column_by_name():
    """The state is packed from one value per column name; a missing or unknown name is refused."""
    from pstopt.simulate.dynamic.layout import S, pack

    values = {name: float(k) for k, name in enumerate(reversed(S._fields))}
    packed = pack(S, values, rows=2)
    assert (
        packed.shape == (2, len(S))
        and packed[1, S.SLIP] == values["SLIP"]
        and packed[0, S.WE] == values["WE"]
    )
    with pytest.raises(KeyError, match=r"missing \['SLIP'\]"):
        pack(S, {k: v for k, v in values.items() if k != "SLIP"})
    with pytest.raises(KeyError, match=r"unknown columns \['SLIPP'\]"):
        pack(S, {**values, "SLIPP": 0.0})


# --- the parameter file ----------------------------------------------------------------------


def test_default_parameter_file_is_valid_and_complete():
    assert read_catalog(CAT.root).problems == []
    assert PARAMS.name == "default"
    assert (
        PARAMS.relief_pressure_pa == 400e5 and PARAMS.charge_pressure_pa == 20e5
    )  # paper Section 4.2
    assert PARAMS.bulk_modulus_pa == 1.0e9 and PARAMS.volume_a_m3 == 1.5e-3  # Hopsan; assumed
    assert (
        0.15 <= PARAMS.unit1_time_constant_s <= 0.7 and 0.15 <= PARAMS.unit2_time_constant_s <= 0.7
    )
    text = (CAT.root / "dynamic" / "default.toml").read_text()
    for line in text.splitlines():  # every value says where it comes from
        if (
            "=" in line
            and not line.lstrip().startswith("#")
            and line.split("=")[0].strip() not in ("name", "description", "source")
        ):
            assert "#" in line, line
    assert {f.name for f in fields(DynamicParams)} >= {"engine_kp", "shift_time_s", "time_step_s"}


def test_broken_parameter_file_reports_every_problem(tmp_path):
    src = CAT.root / "dynamic" / "default.toml"
    bad = tmp_path / "bad.toml"
    text = src.read_text().replace("bulk_modulus_pa = 1.0e9", "bulk_modulus_pa = -1.0e9")
    text = text.replace("kd_s_per_rad = 0.002", "kd_s_per_radian = 0.002")
    bad.write_text(text)
    with pytest.raises(InputError) as err:
        CAT.dynamic(bad)
    messages = [str(p) for p in err.value.problems]
    assert any("circuit.bulk_modulus_pa" in m and "must be > 0" in m for m in messages)
    assert any("kd_s_per_radian" in m and "did you mean kd_s_per_rad" in m for m in messages)
    assert any("missing required key" in m and "kd_s_per_rad" in m for m in messages)
    assert all(f"{bad}:" in m for m in messages)  # located by line
    with pytest.raises(InputError, match="known: default"):
        CAT.dynamic("no-such-set")


def test_parameter_set_by_path_is_used(tmp_path, scenario, paper_batch):
    folder = tmp_path / "dynamic"
    folder.mkdir()
    text = (CAT.root / "dynamic" / "default.toml").read_text()
    (folder / "slow.toml").write_text(
        text.replace('name = "default"', 'name = "slow"').replace(
            "unit1_time_constant_s = 0.2", "unit1_time_constant_s = 0.7"
        )
    )
    slow = CAT.dynamic(folder / "slow.toml")
    assert slow.unit1_time_constant_s == 0.7 and slow.name == "slow"
    shutil.rmtree(folder)


# --- command line ----------------------------------------------------------------------------


def test_simulate_cli_dynamic_json_trace_and_plot(tmp_path, capsys):
    from pstopt.cli import main

    trace_csv, plot_png = tmp_path / "t.csv", tmp_path / "f.png"
    assert (
        main(
            [
                "simulate",
                "--model",
                "dynamic",
                "--design",
                "paper-hst",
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
    assert [r["name"] for r in out] == ["paper-hst", "paper-pst"]
    for key in ("engine_energy_kj", "tracking_rms_kmh", "balance_residual", "feasible", "reasons"):
        assert key in out[0]
    tr = pd.read_csv(trace_csv)
    assert list(tr.columns[:12]) == [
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
    ]
    assert len(tr) == 1200 and plot_png.stat().st_size > 10_000
    assert (
        main(["simulate", "--model", "dynamic", "--design", "paper-pst", "--params", "nope"]) == 1
    )
    assert "known: default" in capsys.readouterr().err


def test_bench_dynamic_line_runs():
    """A smoke test: the bench's dynamic line runs on a batch of two norm-feasible designs (its
    times are measurements that `pstopt bench` reports, never asserted)."""
    from pstopt.studies.bench import feasible_pst_designs, measure_dynamic

    figures = measure_dynamic(feasible_pst_designs(CAT, 2, seed=0), reference_seconds=0.2)
    assert figures["batch"]["designs"] == 2


def test_recirculating_pst_agrees_with_the_quasi_static_engine(scenario):
    """A PST driven past its full mechanical point (ring reversed about 15 s of the cycle, Unit 1
    motoring, Unit 2 pumping over centre): the forward model, which has no special case for it,
    follows the cycle and agrees with the quasi-static recirculation branch on engine energy
    (measured 4373 vs 4352 kJ, +0.5 %)."""
    beyond = replace(
        CAT.design("paper-pst"),
        name="beyond",
        planetary_ratio=0.5,
        gearbox_ratios=(20.0, 5.0),
        split_ratio_1=1.8,
    )
    batch = batch_from_designs([beyond], CAT)
    quasi = simulate_batch(batch, scenario.quasistatic).iloc[0]
    assert quasi["ring_reversed_s"] > 10.0
    dyn = run_dynamic(batch, scenario, PARAMS).results.iloc[0]
    assert dyn["feasible"] and dyn["tracking_rms_kmh"] < 0.5
    assert dyn["engine_energy_kj"] == pytest.approx(quasi["engine_energy_kj"], rel=0.03)
    assert dyn["ring_reversed_s"] == pytest.approx(quasi["ring_reversed_s"], abs=2.0)
