"""The dynamic model's engine set speed as a schedule per design and cycle interval (issue 10:
the dynamic verifier takes the quasi-static engine-speed schedule as its engine speed command).

The constant speed of the paper's control is the constant schedule: the same results to the
last bit. Under a quasi-static ``dp`` schedule the engine follows the schedule and the fuel moves
with it (the test would fail if the schedule were ignored). Over the whole of paper-120s, with
the speed controller's anti-stall limiter and the dp's torque reserve, paper-pst's dynamic
fuel is within 3 % of the quasi-static dp fuel; without the limiter the same schedule stalls the
engine after the first shift. The table over cycles and designs is in the README's
dynamic-verifier section.

Short slices (paper-120s, 0-6 s, before the first gear shift), two whole runs of paper-120s and
the compiled loop keep this file at about 20 s once the kernel is compiled.
"""

import json
from dataclasses import replace

import numpy as np
import pytest

from pstopt.catalog import load_catalog
from pstopt.errors import InputError
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.control import ControlSettings, run_control
from pstopt.simulate.dynamic import DynamicScenario, run_dynamic
from pstopt.simulate.dynamic.inputs import schedule_steps, step_inputs
from pstopt.units import RPM_TO_RADPS

CAT = load_catalog()
PARAMS = CAT.dynamic("default")
DESIGNS = [CAT.design("paper-hst"), CAT.design("paper-pst")]


def _scenario(cycle="paper-120s", end_s=6.0):
    table = CAT.cycle(cycle)
    table = table[table["time_s"] <= end_s + 1e-9].reset_index(drop=True)
    return DynamicScenario.build(
        table,
        CAT.vehicle("paper-10t"),
        CAT.engine(DESIGNS[0].engine),
        name=f"{cycle}[0-{end_s:g} s]",
    )


@pytest.fixture(scope="module")
def slice_runs():
    """paper-hst on paper-120s 0-6 s: quasi-static paper and dp, dynamic at the constant speed
    and at the dp schedule (held per interval)."""
    designs = DESIGNS[:1]
    batch = batch_from_designs(designs, CAT)
    sc = _scenario()
    qs = {c: run_control(batch, sc.quasistatic, c) for c in ("paper", "dp")}
    dyn = {
        "paper": run_dynamic(batch, sc, PARAMS, trace=(0,)),
        "dp": run_dynamic(
            batch, sc, PARAMS, trace=(0,), engine_speed_schedule=qs["dp"].engine_speed_radps
        ),
    }
    return batch, sc, qs, dyn


def test_a_constant_schedule_is_the_constant_speed():
    """The paper's control through the schedule path: a (n, intervals) schedule of each design's
    own speed, and one speed per design (n,), give the default run's results exactly."""
    batch = batch_from_designs(DESIGNS, CAT)
    sc = _scenario("v-loading-27s", 27.0)
    base = run_dynamic(batch, sc, PARAMS, trace=(0, 1))
    full = np.repeat(batch.engine_speed_radps[:, None], len(sc.time_s) - 1, 1)
    for schedule, mapping in ((full, "hold"), (full, "linear"), (batch.engine_speed_radps, "hold")):
        run = run_dynamic(
            batch,
            sc,
            PARAMS,
            trace=(0, 1),
            engine_speed_schedule=schedule,
            schedule_mapping=mapping,
        )
        numeric = [c for c in base.results.columns if base.results[c].dtype.kind in "fi"]
        np.testing.assert_allclose(
            run.results[numeric].to_numpy(float),
            base.results[numeric].to_numpy(float),
            rtol=1e-12,
            atol=0.0,
        )
        assert list(run.results["reasons"]) == list(base.results["reasons"])
        for name, tr in base.traces.items():
            np.testing.assert_allclose(
                run.traces[name].to_numpy(float), tr.to_numpy(float), rtol=1e-12, atol=0.0
            )
    # the set speed in the trace is the design's speed
    assert np.allclose(
        base.traces["paper-pst"]["engine_speed_set_rpm"], DESIGNS[1].engine_speed_rpm
    )


def test_the_engine_follows_the_dp_schedule(slice_runs):
    """Held per interval, the set speed in the trace is the dp schedule itself, and the engine's
    interval-mean speed follows it: measured 13 rpm RMS, 43 rpm at most (at the load steps of the
    start), where the constant-speed run is 1300 rpm away."""
    _, _, qs, dyn = slice_runs
    schedule = qs["dp"].engine_speed_radps[0] / RPM_TO_RADPS
    tr = dyn["dp"].traces["paper-hst"]
    assert dyn["dp"].results["completed"].iloc[0]
    np.testing.assert_allclose(tr["engine_speed_set_rpm"], schedule, rtol=1e-12)
    assert schedule.max() - schedule.min() > 20.0  # a schedule that moves
    assert schedule.mean() < 1000.0  # far below the paper's 2200 rpm
    err = tr["engine_speed_rpm"].to_numpy() - schedule
    assert np.sqrt(np.mean(err**2)) < 30.0
    assert np.abs(err).max() < 100.0
    const = dyn["paper"].traces["paper-hst"]["engine_speed_rpm"].to_numpy() - schedule
    assert np.abs(const).min() > 1000.0


def test_the_fuel_moves_with_the_schedule(slice_runs):
    """Dynamic fuel at the dp schedule against the quasi-static dp and paper fuel on the slice:
    measured 4.93 g against 5.21 g (dp, -5 %: the start's transients weigh on 6 s) and 7.10 g
    (paper); the dynamic run at the constant speed burns 7.21 g. Ignoring the schedule would
    give the constant-speed fuel."""
    _, _, qs, dyn = slice_runs
    fuel = {k: float(v.results["fuel_kg"].iloc[0]) for k, v in dyn.items()}
    q = {k: float(v.results["fuel_kg"].iloc[0]) for k, v in qs.items()}
    assert q["dp"] < 0.8 * q["paper"]  # the schedule saves fuel ...
    assert abs(fuel["dp"] / q["dp"] - 1.0) < 0.10  # ... and the dynamic model sees it
    assert abs(fuel["dp"] - q["dp"]) < 0.25 * abs(fuel["dp"] - q["paper"])
    assert abs(fuel["paper"] / q["paper"] - 1.0) < 0.03


def test_schedule_steps_hold_and_linear():
    """Hold: each step of interval i reads w_i. Linear: the interval mid times are the knots
    (a step at a mid time reads w_i; half-way between two, the mean); ends held."""
    sc = _scenario("paper-120s", 1.0)
    inp = step_inputs(sc, 0.001)
    intervals = len(sc.time_s) - 1
    w = np.arange(intervals, dtype=float)[None, :] * 10.0 + 100.0
    hold = schedule_steps(w, inp, sc.time_s, "hold")
    set_hold = w[0, hold.lo] + hold.frac * (w[0, hold.hi] - w[0, hold.lo])
    np.testing.assert_array_equal(set_hold, w[0, inp.step_interval])
    lin = schedule_steps(w, inp, sc.time_s, "linear")
    set_lin = w[0, lin.lo] + lin.frac * (w[0, lin.hi] - w[0, lin.lo])
    mid = inp.t0 + 0.5 * inp.dt
    centre = 0.5 * (sc.time_s[1:] + sc.time_s[:-1])
    np.testing.assert_allclose(set_lin, np.interp(mid, centre, w[0]), rtol=1e-12)
    with pytest.raises(ValueError):
        schedule_steps(w, inp, sc.time_s, "cubic")


def test_a_bad_schedule_is_bad_input():
    batch = batch_from_designs(DESIGNS, CAT)
    sc = _scenario("paper-120s", 1.0)
    for bad in (
        np.full((2, 3), 200.0),
        np.full((2, len(sc.time_s) - 1), np.nan),
        np.full((2, len(sc.time_s) - 1), -1.0),
    ):
        with pytest.raises(InputError, match="engine_speed_schedule"):
            run_dynamic(batch, sc, PARAMS, engine_speed_schedule=bad)


def test_cli_dynamic_with_a_control(capsys):
    """``pstopt simulate --model dynamic --control dp``: the dynamic results at the dp schedule
    with the quasi-static fuel under dp beside them."""
    from pstopt.cli import main

    assert (
        main(
            [
                "simulate",
                "--design",
                "paper-pst",
                "--cycle",
                "v-loading-27s",
                "--model",
                "dynamic",
                "--control",
                "dp",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["control"] == "dp"
    qs = run_control(
        batch_from_designs([DESIGNS[1]], CAT), _scenario("v-loading-27s", 27.0).quasistatic, "dp"
    )
    # the quasi-static fuel along the same schedule with the flywheel both ways
    assert out["fuel_kg_quasistatic"] == pytest.approx(
        float(qs.results["fuel_kg_flywheel"].iloc[0])
    )
    if out["completed"]:
        assert out["fuel_vs_quasistatic"] == pytest.approx(
            out["fuel_kg"] / out["fuel_kg_quasistatic"] - 1
        )
    else:  # ended early: no comparison
        assert (
            out["fuel_vs_quasistatic"] is None
            or out["fuel_vs_quasistatic"] != out["fuel_vs_quasistatic"]
        )


#: The limiter out of the way: it would only act below low idle (not reached in these runs).
NO_LIMITER = replace(PARAMS, anti_stall_start=0.98, anti_stall_full=0.99)


@pytest.fixture(scope="module")
def whole_cycle():
    """paper-hst and paper-pst on the whole of paper-120s: the paper's constant speed (default
    parameters and the limiter out of the way), and paper-pst at its dp schedule."""
    batch = batch_from_designs(DESIGNS, CAT)
    sc = DynamicScenario.build(
        CAT.cycle("paper-120s"),
        CAT.vehicle("paper-10t"),
        CAT.engine(DESIGNS[0].engine),
        name="paper-120s",
    )
    const = {"limiter": run_dynamic(batch, sc, PARAMS), "none": run_dynamic(batch, sc, NO_LIMITER)}
    pst = batch_from_designs(DESIGNS[1:], CAT)
    qs = run_control(pst, sc.quasistatic, "dp")
    dp = {
        name: run_dynamic(pst, sc, params, trace=(0,), engine_speed_schedule=qs.engine_speed_radps)
        for name, params in (("limiter", PARAMS), ("none", NO_LIMITER))
    }
    return const, qs, dp


def test_the_limiter_never_acts_at_the_paper_speed(whole_cycle):
    """At the paper's 2200 rpm the PID droops at most 1.6 % on paper-120s (2164 rpm, paper-pst),
    under the limiter's 3.5 %: the results are those without it, to 1e-12."""
    const = whole_cycle[0]
    a, b = const["limiter"].results, const["none"].results
    assert (a["anti_stall_s"] == 0.0).all() and (a["anti_stall_min"] == 1.0).all()
    assert (a["min_engine_speed_rpm"] > (1 - PARAMS.anti_stall_start) * 2200.0).all()
    numeric = [c for c in a.columns if a[c].dtype.kind in "fi"]
    np.testing.assert_allclose(
        a[numeric].to_numpy(float), b[numeric].to_numpy(float), rtol=1e-12, atol=0.0
    )
    assert a["completed"].all() and a["feasible"].all()


def test_the_dp_schedule_over_a_whole_cycle_agrees_within_3_percent(whole_cycle):
    """paper-pst at its dp schedule (with dp's torque reserve) over all of paper-120s: the
    engine follows the schedule (measured 15 rpm RMS of the interval means), the run completes
    and the dynamic fuel is within 3 % of the quasi-static dp fuel (measured 279.7 g against
    282.8 g, -1.1 %), and within 0.5 % of that schedule's fuel with the engine's flywheel
    counted both ways, as the forward model burns it (279.3 g, +0.14 %; dp's own transition
    cost credits slowing down nothing). After the first shift the engine lugs at full throttle,
    more than 5 % below its set speed, for moments (measured 0.27 s in all, from 7.2 s), which
    the limiter holds near its threshold: shorter than the 1 s that counts as overloaded, so
    the run is feasible; counted from the first instant, it would be flagged."""
    _, qs, dp = whole_cycle
    run = dp["limiter"]
    r = run.results.iloc[0]
    assert r["completed"] and r["end_time_s"] == pytest.approx(120.0)
    assert r["feasible"], r["reasons"]
    assert 0.0 < r["lugging_s"] < PARAMS.overload_time_s
    sc = DynamicScenario.build(
        CAT.cycle("paper-120s"),
        CAT.vehicle("paper-10t"),
        CAT.engine(DESIGNS[0].engine),
        name="paper-120s",
    )
    eager = run_dynamic(
        batch_from_designs(DESIGNS[1:], CAT),
        sc,
        replace(PARAMS, overload_time_s=1e-6),
        engine_speed_schedule=qs.engine_speed_radps,
    ).results.iloc[0]
    assert eager["completed"] and not eager["feasible"]
    assert [x for x in eager["reasons"] if x.startswith("engine overloaded")]
    q = float(qs.results["fuel_kg"].iloc[0])
    assert abs(r["fuel_kg"] / q - 1.0) < 0.03
    assert abs(r["fuel_kg"] / float(qs.results["fuel_kg_flywheel"].iloc[0]) - 1.0) < 0.005
    schedule = qs.engine_speed_radps[0] / RPM_TO_RADPS
    err = run.traces["paper-pst"]["engine_speed_rpm"].to_numpy() - schedule
    assert np.sqrt(np.mean(err**2)) < 40.0
    assert r["anti_stall_s"] > 1.0  # the limiter did act
    assert not any("stalled" in reason for reason in r["reasons"])


def test_without_the_limiter_the_schedule_stalls_the_engine(whole_cycle):
    """The same schedule without the limiter: the 0.4 s shift at 6.2 s leaves a speed error the
    speed controller closes at full throttle, the engine sags below the falling part of its
    full-load curve and stalls (measured at 8.08 s, after 0.30 s below low idle, where the
    limiter's band still is); with the limiter, the command is cut while the engine is more than
    3.5 % below its set speed and the engine recovers."""
    _, _, dp = whole_cycle
    none, lim = dp["none"].results.iloc[0], dp["limiter"].results.iloc[0]
    assert not none["completed"] and none["end_time_s"] < 20.0
    assert any("stalled" in reason for reason in none["reasons"])
    assert none["anti_stall_s"] < 0.5  # only below low idle, as it stalls
    assert lim["completed"]
    assert (
        lim["min_engine_speed_rpm"]
        > (1 - PARAMS.engine_droop) * CAT.engine(DESIGNS[1].engine).low_idle_rpm
    )


@pytest.fixture(scope="module")
def load_carry():
    """paper-hst, paper-pst and an output-coupled design (GOOD's, on units of 130 cc) on
    load-carry-90m (a 26 kW lift at 41 s, shifts at 20 s), each at its dp schedule planned with
    the default reserve and with each of its two look-aheads switched off."""
    from test_dynamic_architectures import GOOD

    designs = DESIGNS + [d for d in GOOD if d.name == "good-oc-paper"]
    batch = batch_from_designs(designs, CAT)
    sc = DynamicScenario.build(
        CAT.cycle("load-carry-90m"),
        CAT.vehicle("paper-10t"),
        CAT.engine(DESIGNS[0].engine),
        name="load-carry-90m",
    )
    base = ControlSettings.of(CAT)
    runs = {}
    for name, settings in (
        ("default", base),
        ("no lead", replace(base, work_lead_s=0.0)),
        ("no droop", replace(base, reserve_droop=0.0)),
    ):
        qs = run_control(batch, sc.quasistatic, "dp", settings=settings)
        dyn = run_dynamic(batch, sc, PARAMS, engine_speed_schedule=qs.engine_speed_radps)
        runs[name] = (qs.results, dyn.results)
    return designs, runs


def test_the_dp_schedule_carries_the_load_carry_cycle(load_carry):
    """With the reserve taken from the full-load curve 8 % below the planned speed and the work
    hydraulics' power planned 0.3 s ahead (catalog/data/control.toml), every design follows its dp
    schedule over all of load-carry-90m, within 3 % of the schedule's fuel with the engine's
    flywheel counted both ways (measured: paper-hst -0.25 %, paper-pst +0.87 %, good-oc-paper
    -0.99 %)."""
    designs, runs = load_carry
    qs, dyn = runs["default"]
    assert qs["feasible"].all() and dyn["completed"].all()
    np.testing.assert_array_less(np.abs(dyn["fuel_kg"] / qs["fuel_kg_flywheel"] - 1.0), 0.03)


def test_without_its_look_aheads_the_plan_stalls_the_engine(load_carry):
    """Without the work lead, the plan holds paper-hst at low idle until the interval in which
    the lift steps to 26 kW, and the engine stalls there (measured 41.02 s). Without the
    drooped curve, the output-coupled design's plan sits on the falling part of the curve
    (1150 rpm, 320 N m) when the bucket enters the pile; the engine sags, meets less torque,
    and stalls (measured 3.36 s)."""
    designs, runs = load_carry
    names = [d.name for d in designs]
    for case, design, when in (("no lead", "paper-hst", 41.0), ("no droop", "good-oc-paper", 3.4)):
        r = runs[case][1].iloc[names.index(design)]
        assert not r["completed"] and any("stalled" in reason for reason in r["reasons"])
        assert r["end_time_s"] == pytest.approx(when, abs=0.2)


def test_under_a_schedule_the_verdict_does_not_hang_on_the_designs_own_speed():
    """The same output-coupled design with its own (paper-control) engine speed at 1910 and at
    1200 rpm: dp plans the same schedule on load-carry-90m, and the dynamic model, whose
    service brakes take over from the highest speed the schedule sets, gives the same results.
    (When they took over from the design's own speed, the 1200 rpm one stalled at the 21 s
    shift: the brakes left the vehicle behind as the engine lagged its falling set speed.)"""
    from test_dynamic_architectures import GOOD

    good = [d for d in GOOD if d.name == "good-oc-paper"][0]
    designs = [good, replace(good, name="good-oc-paper-1200", engine_speed_rpm=1200.0)]
    batch = batch_from_designs(designs, CAT)
    sc = DynamicScenario.build(
        CAT.cycle("load-carry-90m"),
        CAT.vehicle("paper-10t"),
        CAT.engine(good.engine),
        name="load-carry-90m",
    )
    qs = run_control(batch, sc.quasistatic, "dp")
    np.testing.assert_array_equal(qs.engine_speed_radps[0], qs.engine_speed_radps[1])
    dyn = run_dynamic(batch, sc, PARAMS, engine_speed_schedule=qs.engine_speed_radps).results
    assert dyn["completed"].all() and dyn["feasible"].all()
    numeric = [c for c in dyn.columns if dyn[c].dtype.kind == "f" and c != "engine_speed_rpm"]
    np.testing.assert_allclose(
        dyn[numeric].iloc[0].to_numpy(float), dyn[numeric].iloc[1].to_numpy(float), rtol=1e-12
    )
