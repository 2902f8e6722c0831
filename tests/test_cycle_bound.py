"""The cycle bound of ``study check`` (simulate/bounds.py): lossless, so never too strict.

Checked against the quasi-static results of the paper's designs (paper-hst, paper-pst) on
cycles made infeasible by a heavier vehicle or a weaker engine: each design's own first
overload comes at or before the first instant the bound says no design can meet.
"""

import re
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import DEFAULT_CATALOG_DIR, load_catalog
from pstopt.cli import main
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.bounds import cycle_power_bound, peak_engine_power_w
from pstopt.simulate.quasistatic import Scenario, simulate_batch
from pstopt.studies.study import load_study
from pstopt.units import RPM_TO_RADPS

CAT = load_catalog()
VEHICLE = CAT.vehicle("paper-10t")
ENGINE = CAT.engine("jd-4045-90kw")
PAPER_SPEED = (2200.0, 2200.0)  # the paper designs' constant engine speed [rpm]


def test_peak_power_against_a_dense_sampling_of_the_curve():
    for speed_range in (None, (1000.0, 2300.0), PAPER_SPEED, (1300.0, 1500.0)):
        lo, hi = speed_range or (ENGINE.curve_speed_rpm[0], ENGINE.curve_speed_rpm[-1])
        n = np.linspace(lo, hi, 200001)
        dense = np.interp(n, ENGINE.curve_speed_rpm, ENGINE.curve_torque_nm) * n * RPM_TO_RADPS
        power, speed = peak_engine_power_w(ENGINE, speed_range)
        assert power >= dense.max() and power == pytest.approx(dense.max(), rel=1e-6)
        assert lo <= speed <= hi
    assert_allclose(peak_engine_power_w(ENGINE, PAPER_SPEED)[0], 390.6 * 2200 * RPM_TO_RADPS)
    # a falling segment peaks inside it: T = 400 - 0.2 (n - 1000) peaks at n = 1500
    falling = replace(ENGINE, curve_speed_rpm=(1000.0, 3000.0), curve_torque_nm=(400.0, 0.0))
    assert_allclose(peak_engine_power_w(falling)[1], 1500.0)


def first_overload_s(reasons) -> float | None:
    for text in reasons:
        found = re.search(
            r"engine torque above its full-load curve \(first at t = ([\d.]+) s\)", text
        )
        if found:
            return float(found.group(1))
    return None


CASES = {
    "heavy 16 t": (replace(VEHICLE, mass_kg=16000.0), ENGINE),
    "weak engine": (
        VEHICLE,
        replace(ENGINE, curve_torque_nm=tuple(0.6 * t for t in ENGINE.curve_torque_nm)),
    ),
}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("cycle", ["paper-120s", "v-loading-27s"])
def test_no_design_overloads_later_than_the_bound_says(case, cycle):
    vehicle, engine = CASES[case]
    scenario = Scenario.build(CAT.cycle(cycle), vehicle, engine)
    bound = cycle_power_bound(scenario.load, engine, PAPER_SPEED)
    k = bound.first_infeasible
    assert k is not None and bound.shortfall_w[k] > 0
    assert (bound.shortfall_w[:k] == 0).all()
    results = simulate_batch(
        batch_from_designs([CAT.design("paper-hst"), CAT.design("paper-pst")], CAT), scenario
    )
    for name, reasons in zip(results["name"], results["reasons"]):
        first = first_overload_s(reasons)
        assert first is not None, (name, reasons)
        assert first <= bound.time_s[k] + 0.05, (name, first, bound.time_s[k])  # printed .1f


def test_the_paper_vehicle_is_not_ruled_out():
    for cycle in ("paper-120s", "short-loading-40s", "v-loading-27s"):
        scenario = Scenario.build(CAT.cycle(cycle), VEHICLE, ENGINE)
        bound = cycle_power_bound(scenario.load, ENGINE, PAPER_SPEED)
        assert bound.first_infeasible is None and bound.shortfall_w.max() == 0


def test_need_adds_wheel_and_work_power():
    scenario = Scenario.build(CAT.cycle("v-loading-27s"), VEHICLE, ENGINE)
    load = scenario.load
    assert load.work_power_w.max() > 0
    bound = cycle_power_bound(load, ENGINE)
    assert_allclose(bound.need_w, load.wheel_torque_nm * load.wheel_speed_radps + load.work_power_w)


def test_study_check_names_the_instant_and_the_shortfall(tmp_path, capsys):
    text = (DEFAULT_CATALOG_DIR / "vehicles" / "paper-10t.toml").read_text()
    (tmp_path / "heavy.toml").write_text(
        text.replace('name = "paper-10t"', 'name = "heavy"').replace(
            "mass_kg = 10000.0", "mass_kg = 16000.0"
        )
    )
    study = load_study("paper-wheel-loader").text
    study = re.sub(r"(?m)^vehicle = .*$", 'vehicle = "heavy.toml"', study)
    (tmp_path / "heavy-study.toml").write_text(study)
    assert main(["study", "check", str(tmp_path / "heavy-study.toml")]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "no design can meet the cycle from t = 21.45 s" in out
    assert "0.25 kW short" in out and "at most 15.0 kW short (t = 24.95 s)" in out
