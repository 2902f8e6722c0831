"""The one results builder (:mod:`pstopt.simulate.results`): every model reports the same
quantity the same way, and its frame has the documented columns."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.simulate.cycles import road_load, work_energy_kj
from pstopt.simulate.designs import simulate_designs
from pstopt.simulate.results import (
    CONVERTER_COLUMNS,
    DYNAMIC_COLUMNS,
    RESULT_COLUMNS,
    result_columns,
)

CAT = load_catalog()
CYCLE = "v-loading-27s"  # work power: 252 kJ of lifting
VEHICLE = CAT.vehicle("paper-10t")


@pytest.fixture(scope="module")
def frames():
    """paper-hst and paper-pst quasi-static and dynamic, paper-tc (the converter machine) on a
    cycle with work hydraulics."""
    paper = [CAT.design("paper-hst"), CAT.design("paper-pst")]
    qs, _ = simulate_designs(paper, CAT, CYCLE)
    dyn, _ = simulate_designs(paper, CAT, CYCLE, model="dynamic")
    tc, _ = simulate_designs([CAT.design("paper-tc")], CAT, CYCLE)
    return {"quasistatic": qs, "dynamic": dyn, "torque_converter": tc}


def _cycle():
    cycle = CAT.cycle(CYCLE)
    load = road_load(cycle, VEHICLE)
    return load, float(load.dt_s.sum())


def test_the_column_table_documents_every_column_with_unit_and_meaning():
    for table in (RESULT_COLUMNS, CONVERTER_COLUMNS, DYNAMIC_COLUMNS):
        for row in table:
            assert len(row) == 3 and all(isinstance(x, str) and x for x in row), row
    names = [r[0] for r in RESULT_COLUMNS + CONVERTER_COLUMNS + DYNAMIC_COLUMNS]
    assert len(names) == len(set(names))


@pytest.mark.parametrize("model", ["quasistatic", "torque_converter", "dynamic"])
def test_each_models_frame_has_the_documented_columns_in_order(frames, model):
    columns = [c for c in frames[model].columns if c != "control"]  # (the control layer's)
    assert columns == result_columns(model)


@pytest.mark.parametrize("model", ["quasistatic", "torque_converter", "dynamic"])
def test_efficiency_leaves_the_work_hydraulics_out_in_every_model(frames, model):
    r = frames[model]
    assert (r["work_energy_kj"] > 200.0).all()
    assert_allclose(
        r["efficiency"],
        r["wheel_energy_kj"] / (r["engine_energy_kj"] - r["work_energy_kj"]),
        rtol=1e-12,
    )


@pytest.mark.parametrize("model", ["quasistatic", "torque_converter", "dynamic"])
def test_fuel_rate_is_per_the_cycles_duration_in_every_model(frames, model):
    _, duration = _cycle()
    r = frames[model]
    assert_allclose(r["fuel_l_per_h"], r["fuel_l"] / (duration / 3600.0), rtol=1e-9)


def test_the_quasistatic_models_report_the_cycles_work_energy(frames):
    load, _ = _cycle()
    expected = work_energy_kj(load)
    assert expected == pytest.approx(252.0)
    for model in ("quasistatic", "torque_converter"):
        assert_allclose(frames[model]["work_energy_kj"], expected, rtol=1e-12)


def test_paper_tc_efficiency_is_comparable_with_the_others(frames):
    """The converter machine kept the work hydraulics in its engine energy before (0.3602 on
    v-loading-27s, a087ea5); without them its efficiency is 0.545."""
    r = frames["torque_converter"].iloc[0]
    assert r["efficiency"] == pytest.approx(
        r["wheel_energy_kj"] / (r["engine_energy_kj"] - 252.0), rel=1e-9
    )
    assert r["efficiency"] == pytest.approx(0.5450, abs=5e-4)


def _pst(frames, model):
    r = frames[model]
    return r[r["name"] == "paper-pst"].iloc[0]


def test_paper_pst_dynamic_and_quasistatic_work_energy_agree(frames):
    qs, dyn = _pst(frames, "quasistatic"), _pst(frames, "dynamic")
    assert dyn["work_energy_kj"] == pytest.approx(qs["work_energy_kj"], rel=1e-3)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "issue 17's 1 % criterion is not met: the dynamic model holds 57-183 bar at the stops and "
        "the slow bucket fill, where the quasi-static circuit has 0-80 bar; Unit 1's torque and the "
        "leakage losses there take about 8 kJ more of the engine (measured 2026-12-22: efficiency "
        "0.6862 dynamic against 0.7022 quasi-static, 2.3 %; on paper-120s 0.5 %)"
    ),
)
def test_paper_pst_dynamic_and_quasistatic_efficiency_agree_to_one_percent(frames):
    qs, dyn = _pst(frames, "quasistatic"), _pst(frames, "dynamic")
    assert dyn["efficiency"] == pytest.approx(qs["efficiency"], rel=1e-2)


def test_the_dynamic_efficiency_gap_is_where_it_was_measured(frames):
    """The gap of the xfail above, pinned: it must not grow unnoticed."""
    qs, dyn = _pst(frames, "quasistatic"), _pst(frames, "dynamic")
    gap = 1.0 - dyn["efficiency"] / qs["efficiency"]
    assert 0.0 < gap < 0.03
    assert np.isclose(dyn["efficiency"], 0.6862, atol=5e-4)


def test_a_dynamic_run_that_stops_early_still_has_its_fuel_rate_per_the_cycle():
    """paper-hst stops at 7.6 s on short-loading-40s (relief valve): its litres over the cycle's
    40 s, not over the 7.6 s it ran (8.60 l/h before, 1.64 now)."""
    r, _ = simulate_designs([CAT.design("paper-hst")], CAT, "short-loading-40s", model="dynamic")
    r = r.iloc[0]
    assert not r["completed"] and r["end_time_s"] < 20.0
    duration = float(road_load(CAT.cycle("short-loading-40s"), VEHICLE).dt_s.sum())
    assert duration == pytest.approx(40.0)
    assert r["fuel_l_per_h"] == pytest.approx(r["fuel_l"] / (duration / 3600.0), rel=1e-12)
