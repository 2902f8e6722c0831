"""Engine-speed control strategies (pstopt.simulate.control): the bounds best-speed <= dp <=
paper on random designs, every limit at every interval of the schedules (checked from the
operating points and the engine's own full-load curve, not the solver's flags), the dynamic
programme against a numpy reference and against enumerating every path, identities (free speed
changes: dp = best-speed; no speed change: dp = the best constant speed), the speed-up torque by
hand, and the CLI."""

import itertools
import json
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.simulate import control as C
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.cycles import RoadLoad
from pstopt.simulate.engine import engine_fuel_rate
from pstopt.simulate.quasistatic import Scenario, design_arrays, evaluate_points, simulate_batch
from pstopt.units import RPM_TO_RADPS

from test_properties import any_designs, short_cycles  # the same random designs and cycles

pytestmark = pytest.mark.filterwarnings(
    "ignore:overflow encountered:RuntimeWarning",
    "ignore:invalid value encountered:RuntimeWarning",
    "ignore:divide by zero:RuntimeWarning",
)

CAT = load_catalog()
ENGINE = CAT.engine("jd-4045-90kw")
VEHICLE = CAT.vehicle("paper-10t")
SETTINGS = C.ControlSettings.of(CAT)
#: Sums of the same per-interval values in another order (and the polynomial units' fixed point,
#: settled to 1 Pa, solved once more at the schedule) differ by rounding. [-]
RTOL = 1e-7


@pytest.fixture(scope="module")
def paper_runs():
    batch = batch_from_designs([CAT.design("paper-hst"), CAT.design("paper-pst")], CAT)
    sc = Scenario.build(CAT.cycle("paper-120s"), VEHICLE, ENGINE, cycle_name="paper-120s")
    return batch, sc, {c: C.run_control(batch, sc, c) for c in ("paper", "best-speed", "dp")}


def check_limits(batch, scenario, schedule, feasible):
    """Every limit at every interval of a feasible design's schedule, from the points."""
    pts = evaluate_points(design_arrays(batch, scenario, schedule), scenario, slice(0, None))
    ok = feasible[:, None]
    curve = np.interp(schedule / RPM_TO_RADPS, ENGINE.curve_speed_rpm, ENGINE.curve_torque_nm)
    tol = 1e-9
    assert np.all((pts["dp_pa"] <= scenario.max_dp_pa * (1 + tol)) | ~ok)
    assert np.all(
        (np.abs(pts["speed1_radps"]) <= batch.max_speed1_radps[:, None] * (1 + tol)) | ~ok
    )
    assert np.all((pts["speed2_radps"] <= batch.max_speed2_radps[:, None] * (1 + tol)) | ~ok)
    assert np.all((pts["engine_torque_nm"] <= curve + tol) | ~ok)
    assert np.all((np.abs(pts["beta1"]) <= 1 + tol) & (np.abs(pts["beta2"]) <= 1 + tol) | ~ok)
    # the speed stays between low idle and the larger of rated and the design's own speed
    top = np.maximum(ENGINE.rated_speed_rpm * RPM_TO_RADPS, batch.engine_speed_radps)[:, None]
    assert np.all(
        (schedule >= ENGINE.low_idle_rpm * RPM_TO_RADPS * (1 - tol)) & (schedule <= top * (1 + tol))
    )
    return pts


# --- the bounds and the limits on random designs -----------------------------------------------


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    any_designs(5),
    st.one_of(
        short_cycles(), st.just(Scenario.build(CAT.cycle("short-loading-40s"), VEHICLE, ENGINE))
    ),
)
def test_best_speed_le_dp_le_paper_and_every_limit_holds(design_list, scenario):
    batch = batch_from_designs(design_list, CAT)
    paper = simulate_batch(batch, scenario, backend="numpy")
    best = C.run_control(batch, scenario, "best-speed", settings=SETTINGS)
    dp = C.run_control(batch, scenario, "dp", settings=SETTINGS)
    feasible = paper["feasible"].to_numpy()
    note(f"{feasible.sum()} of {len(feasible)} feasible under paper")
    r = dp.results
    # the paper fuel the candidates give is the paper strategy's own
    assert_allclose(r["fuel_kg_paper"][feasible], paper["fuel_kg"][feasible], rtol=RTOL)
    # a design feasible under paper is feasible under both (its constant speed is a candidate)
    assert best.results["feasible"][feasible].all() and r["feasible"][feasible].all()
    b, d, p = (
        r[c].to_numpy()[feasible] for c in ("fuel_kg_best_speed", "fuel_kg_dp", "fuel_kg_paper")
    )
    assert np.all(b <= d * (1 + RTOL)) and np.all(d <= p * (1 + RTOL))
    assert_allclose(best.results["fuel_kg"][feasible], b, rtol=RTOL)
    # limits at every interval, for every design each strategy calls feasible
    for run in (best, dp):
        check_limits(batch, scenario, run.engine_speed_radps, run.results["feasible"].to_numpy())
    # dp: the speed-rate limit and the speed-up torque within the full-load curve
    ok = r["feasible"].to_numpy()
    step = np.abs(np.diff(dp.engine_speed_radps, axis=1))
    limit = SETTINGS.max_speed_rate_rpm_per_s * RPM_TO_RADPS * scenario.load.dt_s[1:]
    assert np.all((step <= limit * (1 + 1e-9)) | ~ok[:, None])
    pts = evaluate_points(
        design_arrays(batch, scenario, dp.engine_speed_radps), scenario, slice(0, None)
    )
    extra, margin = C.inertia_fuel_kg(dp.engine_speed_radps, pts["engine_torque_nm"], scenario)
    assert np.all((margin >= -1e-9) | ~ok)
    assert_allclose(r["inertia_fuel_kg"], extra, rtol=1e-12, atol=1e-15)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(any_designs(4), st.sampled_from([900.0, 1300.0, 1700.0, 2200.0]))
def test_best_speed_beats_every_constant_speed_on_its_grid(design_list, rpm):
    """Any constant speed of the grid, simulated as the paper strategy at that speed (an
    independent run), burns at least best-speed's fuel where it is feasible."""
    sc = Scenario.build(CAT.cycle("short-loading-40s"), VEHICLE, ENGINE)
    batch = batch_from_designs(design_list, CAT)
    grid = C.speed_grid(ENGINE, SETTINGS.speed_step_rpm)
    assert np.isclose(grid / RPM_TO_RADPS, rpm).any()
    best = C.simulate_control(batch, sc, "best-speed", settings=SETTINGS)
    const = simulate_batch(
        batch_from_designs([replace(d, engine_speed_rpm=rpm) for d in design_list], CAT),
        sc,
        backend="numpy",
    )
    ok = const["feasible"].to_numpy()
    assert best["feasible"][ok].all()
    assert np.all(best["fuel_kg"].to_numpy()[ok] <= const["fuel_kg"].to_numpy()[ok] * (1 + RTOL))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(any_designs(6), short_cycles())
def test_compiled_candidates_equal_the_numpy_reference(design_list, scenario):
    batch = batch_from_designs(design_list, CAT)
    speeds = C.candidate_speeds(batch, C.speed_grid(ENGINE, 100.0))
    if batch.poly1 is not None or batch.poly2 is not None:
        with pytest.raises(ValueError, match="Wilson loss model only"):
            C.evaluate_candidates(batch, scenario, speeds, backend="numba")
        return
    fast = C.evaluate_candidates(batch, scenario, speeds, backend="numba")
    ref = C.evaluate_candidates(batch, scenario, speeds, backend="numpy")
    assert np.array_equal(fast.admissible, ref.admissible)
    ok = ref.admissible
    assert_allclose(fast.fuel_rate_kgps[ok], ref.fuel_rate_kgps[ok], rtol=1e-9, atol=1e-12)
    assert_allclose(fast.engine_torque_nm[ok], ref.engine_torque_nm[ok], rtol=1e-9, atol=1e-9)
    assert_allclose(fast.max_torque_nm, ref.max_torque_nm, rtol=1e-12)


# --- the dynamic programme ------------------------------------------------------------------------


def synthetic(seed, n=3, K=3, T=5, dt=0.2, willans=True):
    """Random candidates (some inadmissible; odd seeds with a torque reserve) on a scenario of
    T intervals of ``dt``."""
    rng = np.random.default_rng(seed)
    load = RoadLoad(
        time_s=np.arange(T) * dt,
        dt_s=np.full(T, dt),
        speed_cmd_kmh=np.ones(T),
        wheel_speed_radps=np.ones(T),
        wheel_torque_nm=np.ones(T),
        gear_index=np.zeros(T, np.int64),
        moving=np.ones(T, bool),
    )
    engine = replace(ENGINE, fuel_map=None) if willans else ENGINE
    sc = Scenario(load, VEHICLE.max_dp_pa, None, engine)
    speeds = np.sort(rng.uniform(900, 2200, (n, K)), 1) * RPM_TO_RADPS
    torque = rng.uniform(-50, 350, (n, K, T))
    max_torque = np.full((n, K, T), 390.0)
    fuel = engine_fuel_rate(engine, speeds[:, :, None], torque)
    admissible = rng.random((n, K, T)) > 0.15
    cand = C.Candidates(speeds, fuel, torque, max_torque, admissible)
    if seed % 2:  # a torque reserve, as dp plans with it: penalties, speed-up limits
        cand = C.with_reserve(
            cand, 0.15, rng.uniform(0, 40, (n, K, T)), rng.uniform(300, 420, (n, K))
        )
    return cand, sc


@pytest.mark.parametrize("willans", [True, False])
@pytest.mark.parametrize("seed", range(4))
def test_dp_kernel_equals_reference_and_enumeration(seed, willans):
    """The compiled programme, its numpy reference and every path enumerated agree on the
    least cost, and the returned path has that cost (stage fuel, penalties, speed-up fuel)."""
    cand, sc = synthetic(seed, willans=willans)
    rate = 700.0 * RPM_TO_RADPS / 0.2  # some jumps allowed, some not
    choice, total = C.dp_choice(cand, sc, rate)
    ref_choice, ref_total = C.dp_reference(cand, sc, rate)
    assert_allclose(total, ref_total, rtol=1e-12)
    n, K, T = cand.fuel_rate_kgps.shape
    dt, J = sc.load.dt_s, sc.engine.inertia_kgm2
    for d in range(n):
        best = np.inf
        for path in itertools.product(range(K), repeat=T):
            w = cand.speeds[d, list(path)]
            cost = 0.0
            for k, j in enumerate(path):
                cost += cand.fuel_rate_kgps[d, j, k] * dt[k]
                cost += 0.0 if cand.admissible[d, j, k] else C.INADMISSIBLE_PENALTY_KG
                if cand.reserve_penalty_kg is not None and cand.admissible[d, j, k]:
                    cost += cand.reserve_penalty_kg[d, j, k]
                if k == 0:
                    continue
                if abs(w[k] - w[k - 1]) > rate * dt[k] * (1 + 1e-9):
                    cost = np.inf
                    break
                extra = J * (w[k] ** 2 - w[k - 1] ** 2) / (2 * dt[k] * w[k])
                if extra > 0:
                    t = cand.engine_torque_nm[d, j, k]
                    if t + extra > cand.max_torque_nm[d, j, k]:
                        cost = np.inf
                        break
                    cost += (
                        max(
                            float(
                                engine_fuel_rate(sc.engine, w[k], t + extra)
                                - engine_fuel_rate(sc.engine, w[k], t)
                            ),
                            0.0,
                        )
                        * dt[k]
                    )
            best = min(best, cost)
            if tuple(choice[d]) == path:
                assert_allclose(cost, total[d], rtol=1e-12)
        assert_allclose(total[d], best, rtol=1e-12)
        assert total[d] <= ref_total[d] * (1 + 1e-12) and ref_choice.shape == choice.shape


def test_dp_identities():
    """Free speed changes (no inertia, no rate limit): dp is best-speed. No speed change at all
    (a rate limit below the grid spacing): dp is the best constant speed."""
    cand, sc = synthetic(8, n=4, K=5, T=12)  # (even: no reserve)
    free = replace(sc, engine=replace(sc.engine, inertia_kgm2=0.0))
    _, total = C.dp_choice(cand, free, 1e300)
    best = C.best_speed_choice(cand)
    fuel, _ = C.chosen_fuel_kg(cand, best, free.load.dt_s)
    penalty = (~np.take_along_axis(cand.admissible, best[:, None, :], 1)[:, 0]).sum(1)
    assert_allclose(total, fuel + penalty * C.INADMISSIBLE_PENALTY_KG, rtol=1e-12)
    _, held = C.dp_choice(cand, sc, 1e-6)
    stage = (
        cand.fuel_rate_kgps * sc.load.dt_s
        + np.where(cand.admissible, 0.0, C.INADMISSIBLE_PENALTY_KG)
    ).sum(2)
    assert_allclose(held, stage.min(1), rtol=1e-12)


def test_speed_up_torque_by_hand():
    """J = 1 kg m2 from 850 to 2200 rpm in 1 s: E = (230.38^2 - 89.01^2)/2 = 22 575 J, supplied
    at 230.38 rad/s: 98.0 N m."""
    w0, w1 = 850 * RPM_TO_RADPS, 2200 * RPM_TO_RADPS
    assert_allclose(C.speed_up_torque(w0, w1, 1.0, 1.0), 22575.3 / w1, rtol=1e-4)
    assert_allclose(C.speed_up_torque(w0, w1, 1.0, 1.0), 97.99, rtol=1e-3)


# --- grids, paper-120s, resolution -------------------------------------------------------------------


def test_speed_grid_runs_low_idle_to_rated_and_nests():
    coarse = C.speed_grid(ENGINE, 50.0) / RPM_TO_RADPS
    fine = C.speed_grid(ENGINE, 10.0) / RPM_TO_RADPS
    assert coarse[0] == pytest.approx(850.0) and coarse[-1] == pytest.approx(2200.0)
    assert_allclose(np.diff(coarse), 50.0) and len(coarse) == 28
    assert all(np.isclose(fine, c).any() for c in coarse)  # so fine <= coarse in fuel


def test_paper_120s(paper_runs):
    """paper is simulate_batch; on paper-120s the PST (feasible) burns less under best-speed
    than dp, less under dp than paper; the finer grid never costs fuel."""
    batch, sc, runs = paper_runs
    ref = simulate_batch(batch, sc)
    assert_allclose(runs["paper"].results["fuel_kg"], ref["fuel_kg"], rtol=1e-12)
    assert np.all(runs["paper"].engine_speed_radps == 2200 * RPM_TO_RADPS)
    pst = runs["dp"].results.iloc[1]
    assert pst["feasible"] and pst["fuel_kg_best_speed"] < pst["fuel_kg_dp"] < pst["fuel_kg_paper"]
    assert pst["control_gap"] == pytest.approx(pst["fuel_kg_paper"] / pst["fuel_kg_best_speed"])
    assert pst["control_gap"] > 1.0
    res = C.resolution_cost(batch, sc, SETTINGS)
    ok = res["fuel_kg"].notna()
    assert np.all(res["fuel_kg_fine"][ok] <= res["fuel_kg"][ok] * (1 + RTOL))


def test_trace_follows_the_schedule(paper_runs):
    batch, sc, runs = paper_runs
    run = runs["dp"]
    tr = C.control_trace(batch, sc, run.engine_speed_radps, 1)
    assert_allclose(tr["engine_speed_rpm"], run.engine_speed_radps[1] / RPM_TO_RADPS)
    # the trace's fuel is the result's, less the speed-up fuel
    fuel = (tr["fuel_rate_g_per_h"] / 3.6e6 * sc.load.dt_s).sum()
    r = run.results.iloc[1]
    assert_allclose(fuel + r["inertia_fuel_kg"], r["fuel_kg"], rtol=1e-9)


# --- design files and the CLI ------------------------------------------------------------------------


def test_cli_control_and_design_key(tmp_path, capsys, catalog_copy):
    from pstopt.cli import main

    assert (
        main(
            [
                "simulate",
                "--design",
                "paper-pst",
                "--control",
                "best-speed",
                "--json",
                "--trace",
                str(tmp_path / "t.csv"),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out.split("\nwrote")[0])
    assert out["control"] == "best-speed" and out["control_gap"] > 1.0
    import pandas as pd

    tr = pd.read_csv(tmp_path / "t.csv")
    assert (
        tr["engine_speed_rpm"].min() == pytest.approx(850.0)
        and tr["engine_speed_rpm"].nunique() > 3
    )

    design = (catalog_copy / "designs" / "paper-pst.toml").read_text()
    (catalog_copy / "designs" / "pst-dp.toml").write_text(
        design.replace('name = "paper-pst"', 'name = "pst-dp"') + '\ncontrol = "dp"\n'
    )
    assert main(["simulate", "--catalog", str(catalog_copy), "--design", "pst-dp", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["control"] == "dp" and out["fuel_kg_dp"] == pytest.approx(out["fuel_kg"])

    (catalog_copy / "designs" / "pst-dp.toml").write_text(
        design.replace('name = "paper-pst"', 'name = "pst-dp"') + '\ncontrol = "fastest"\n'
    )
    assert main(["simulate", "--catalog", str(catalog_copy), "--design", "paper-pst"]) == 1
    err = capsys.readouterr().err
    assert "control" in err and "must be one of paper, best-speed, dp" in err
    # (--model dynamic --control: tests/test_dynamic_schedule.py)


def test_control_settings_are_validated(catalog_copy):
    from pstopt.errors import InputError

    path = catalog_copy / "control.toml"
    path.write_text(path.read_text().replace("speed_step_rpm = 50.0", "speed_step_rpm = -50.0"))
    with pytest.raises(InputError, match="control.toml.*speed_step_rpm"):
        load_catalog(catalog_copy)
    path.unlink()  # optional: the embedded settings then
    assert C.ControlSettings.of(load_catalog(catalog_copy)) == SETTINGS


def test_the_torque_reserve_is_validated(catalog_copy):
    from pstopt.errors import InputError

    path = catalog_copy / "control.toml"
    text = path.read_text()
    assert "full_load_reserve = 0.15" in text
    path.write_text(text.replace("full_load_reserve = 0.15", "full_load_reserve = 1.0"))
    with pytest.raises(InputError, match="control.toml.*full_load_reserve.*must be in \\[0, 1\\)"):
        load_catalog(catalog_copy)


def test_the_reserve_is_a_penalty_per_level_not_kept():
    """By hand, two intervals of three candidate speeds (full-load torque 100 N m): with a 15 %
    reserve, torques 80, 90, 95 in interval 0 and 90, 95, 120 in interval 1. Within 85 N m: no
    penalty; within the curve only: one RESERVE_PENALTY_KG; over it: two (and inadmissible as it
    was). Admissibility is unchanged; dp's speed-up limit is the limit the candidate keeps (85,
    else 100). The design's own speed (the last) is reserved like the others."""
    sp = np.array([[100.0, 150.0, 200.0]])
    torque = np.array([[[80.0, 90.0], [90.0, 95.0], [95.0, 120.0]]])  # (n, K, T)
    full = np.full_like(torque, 100.0)
    cand = C.Candidates(sp, np.ones_like(torque), torque, full, torque <= full)
    out = C.with_reserve(cand, 0.15)
    p = C.RESERVE_PENALTY_KG
    np.testing.assert_allclose(out.reserve_penalty_kg[0], [[0, p], [p, p], [p, 2 * p]])
    np.testing.assert_array_equal(out.admissible, cand.admissible)
    np.testing.assert_allclose(out.max_torque_nm[0], [[85, 100], [100, 100], [100, 100]])
    assert C.with_reserve(cand, 0.0) is cand
    # dp's stage cost carries it: fuel 1 kg/s x 1 s, plus the penalties where admissible
    cost, _, _ = C._stage_inputs(out, np.ones(2))
    np.testing.assert_allclose(
        cost[0], [[1, 1 + p, 1 + p], [1 + p, 1 + p, 1 + C.INADMISSIBLE_PENALTY_KG]]
    )


def test_the_reserve_counts_the_work_to_come_and_the_drooped_curve():
    """By hand, one interval, three candidates (100, 150 and 200 rad/s), torques 70 N m, a
    15 % reserve against a curve of 100 N m. A work step of 1.5 kW still to come adds 15, 10
    and 7.5 N m: all keep the reserve, the first exactly (85 N m), and dp's speed-up limit is
    85 less the lead. A drooped curve of 90, 120, 50 N m: the first breaks the 15 % (85 > 76.5)
    but not the curve (one penalty, its limit 90 - 15), the second keeps it (limit 85 - 10, the
    curve itself being lower than 120), the third breaks both (77.5 > 50: two penalties, limit
    the full-load curve)."""
    sp = np.array([[100.0, 150.0, 200.0]])
    torque = np.full((1, 3, 1), 70.0)
    full = np.full_like(torque, 100.0)
    cand = C.Candidates(sp, np.ones_like(torque), torque, full, torque <= full)
    lead = 1500.0 / sp[:, :, None]
    p = C.RESERVE_PENALTY_KG
    out = C.with_reserve(cand, 0.15, lead_torque_nm=lead)
    np.testing.assert_allclose(out.reserve_penalty_kg[0, :, 0], [0, 0, 0])
    np.testing.assert_allclose(out.max_torque_nm[0, :, 0], [70, 75, 77.5])
    out = C.with_reserve(
        cand, 0.15, lead_torque_nm=lead, reserve_curve_nm=np.array([[90.0, 120.0, 50.0]])
    )
    np.testing.assert_allclose(out.reserve_penalty_kg[0, :, 0], [p, 0, 2 * p])
    np.testing.assert_allclose(out.max_torque_nm[0, :, 0], [75, 75, 100])


def test_the_work_lead_looks_ahead_by_time():
    """Work power 0, 0, 0, 5, 0, 9 kW on intervals of 0.1 s: a 0.2 s lead sees two intervals on
    (the intervals starting 0.1 and 0.2 s later: 0, 5, 5, 9, 9, 9 kW); no lead, the interval's
    own; a lead past the end, the largest of the rest."""
    from pstopt.simulate.cycles import RoadLoad

    work = np.array([0.0, 0.0, 0.0, 5.0, 0.0, 9.0]) * 1e3
    dt = np.full(6, 0.1)
    load = RoadLoad(
        np.arange(7) * 0.1,
        dt,
        *(np.zeros(6) for _ in range(3)),
        np.zeros(6, int),
        np.ones(6, bool),
        work_power_w=work,
    )
    np.testing.assert_allclose(C.work_lead_power_w(load, 0.2), [0, 5e3, 5e3, 9e3, 9e3, 9e3])
    np.testing.assert_allclose(C.work_lead_power_w(load, 0.0), work)
    np.testing.assert_allclose(C.work_lead_power_w(load, 5.0), [9e3] * 6)


@pytest.mark.parametrize(
    "key, bad, message",
    [
        ("reserve_droop = 0.08", "reserve_droop = 1.2", "reserve_droop.*must be in \\[0, 1\\)"),
        ("work_lead_s = 0.3", "work_lead_s = -0.3", "work_lead_s.*must be"),
    ],
)
def test_the_reserve_settings_are_validated(catalog_copy, key, bad, message):
    from pstopt.errors import InputError

    path = catalog_copy / "control.toml"
    text = path.read_text()
    assert key in text
    path.write_text(text.replace(key, bad))
    with pytest.raises(InputError, match="control.toml.*" + message):
        load_catalog(catalog_copy)


def test_the_kernel_scores_a_schedule_as_the_numpy_reference():
    """An engine-speed schedule (random speeds per interval between idle and rated) scored by
    the compiled kernel and by the numpy path: the same results and engine torques."""
    from pstopt.simulate.control import _scored

    cat = load_catalog()
    designs = [cat.design("paper-hst"), cat.design("paper-pst")]
    batch = batch_from_designs(designs, cat)
    scenario = Scenario.build(
        cat.cycle("short-loading-40s"), cat.vehicle("paper-10t"), cat.engine("jd-4045-90kw")
    )
    rng = np.random.default_rng(5)
    schedule = rng.uniform(900, 2200, (len(designs), scenario.load.steps)) * RPM_TO_RADPS
    fast, t_fast = _scored(batch, scenario, schedule, backend="numba")
    ref, t_ref = _scored(batch, scenario, schedule, backend="numpy")
    num = ref.select_dtypes("number").columns
    np.testing.assert_allclose(fast[num].to_numpy(), ref[num].to_numpy(), rtol=1e-9, atol=1e-9)
    assert (fast["reasons"] == ref["reasons"]).all()
    np.testing.assert_allclose(t_fast, t_ref, rtol=1e-9, atol=1e-9)


def test_a_study_scores_its_designs_under_its_control():
    """``control = "best-speed"`` in a study file: the same decoded designs, scored by the
    study's evaluate, burn no more than under the paper's control (a constant speed is one of
    best-speed's choices) and run the engine slower on the cycle; a bad value is one line."""
    from pstopt.errors import InputError
    from pstopt.studies.scoring import evaluate
    from pstopt.sizing.decode import decode
    from pstopt.studies.space import Space
    from pstopt.studies.study import STUDIES_DIR, parse_study

    path = STUDIES_DIR / "small-pst.toml"
    text = path.read_text()
    spaces = {
        c: Space.build(
            parse_study(
                text.replace("objectives =", f'control = "{c}"\nobjectives ='),
                str(path),
                base=path.parent,
                path=path,
            )
        )
        for c in ("paper", "best-speed")
    }
    arch = spaces["paper"].spec.architectures[0]
    rng = np.random.default_rng(2)
    coords = {
        p.name: (rng.integers(0, len(p.choices), 12) if p.kind == "choice" else rng.random(12))
        for p in spaces["paper"].params(arch)
    }
    designs = decode(spaces["paper"], arch, coords)
    paper = evaluate(spaces["paper"], designs)
    best = evaluate(spaces["best-speed"], designs)
    ok = paper["feasible"].astype(bool).to_numpy() & best["feasible"].astype(bool).to_numpy()
    assert ok.any()
    assert (best["fuel_kg"].to_numpy()[ok] <= paper["fuel_kg"].to_numpy()[ok] * (1 + 1e-12)).all()
    with pytest.raises(InputError, match=r"control: must be one of paper, best-speed, dp"):
        parse_study(text.replace("objectives =", 'control = "fast"\nobjectives ='), str(path))


def test_the_flywheel_counted_both_ways_by_hand():
    """On the Willans line (fuel linear in brake power) the engine speeding up from w0 to w1 and
    back at a steady load costs J (w1^2 - w0^2) / 2 of fuel energy once: dp's transition cost
    (slowing down credited nothing) charges it, the forward accounting (``credit``) gets it
    back on the way down, to rounding, while the load stays above what the flywheel gives (1 s
    intervals: 79 N m of 200); faster, the credit stops at fuel cut-off."""
    engine = replace(ENGINE, fuel_map=None)
    w0, w1 = 1200 * RPM_TO_RADPS, 1800 * RPM_TO_RADPS
    t = np.array([0.0, 1.0, 2.0, 3.0])
    cycle = {
        "time_s": t,
        "speed_kmh": 10.0,
        "gear": 1,
        "rolling_resistance": 0.015,
        "slope": 0.0,
        "pull_n": 0.0,
        "cargo_kg": 0.0,
    }
    import pandas as pd

    scenario = Scenario.build(pd.DataFrame(cycle), VEHICLE, engine)
    schedule = np.array([[w0, w1, w0]])
    torque = np.full((1, 3), 200.0)
    charged, _ = C.inertia_fuel_kg(schedule, torque, scenario)
    both, _ = C.inertia_fuel_kg(schedule, torque, scenario, credit=True)
    energy = 0.5 * engine.inertia_kgm2 * (w1**2 - w0**2)
    per_joule = 1.0 / (engine.willans_efficiency * engine.fuel_lhv_mj_per_kg * 1e6)
    assert_allclose(charged, energy * per_joule, rtol=1e-9)
    assert abs(both[0]) < 1e-9 * charged[0]
    fast = replace(scenario, load=replace(scenario.load, dt_s=scenario.load.dt_s / 10))
    cut, _ = C.inertia_fuel_kg(schedule, torque, fast, credit=True)
    assert cut[0] > 0.5 * charged[0]  # 785 N m back against a 200 N m load: cut-off
