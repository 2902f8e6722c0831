"""MILP selection of Unit 1 and Unit 2 (cvxpy + HiGHS) against the paper and brute force."""

import itertools
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.sizing.loads import GearTorques, gear_torques, load_scenarios
from pstopt.sizing.procedure import size_hst, size_pst, size_transmissions
from pstopt.sizing.select import OBJECTIVES, objective_weights, propose_gear_ratios, select_units
from pstopt.sizing.tables import hst_unit1_table, hst_unit2_table, pst_unit1_table, pst_unit2_table

PRINTED_TORQUES = GearTorques(low=30446.0, high=4732.0)  # Table 2: M_III, M_I


@pytest.fixture(scope="module")
def catalog():
    return load_catalog()


@pytest.fixture(scope="module")
def vehicle(catalog):
    return catalog.vehicle("paper-10t")


@pytest.fixture(scope="module", params=["paper", "all"])
def units(request, catalog):
    """The paper's catalogue (042 to 100) and ours with 130, 180, 250 too: same result."""
    all_units = catalog.units
    return all_units[all_units["displacement_cc"] <= 100] if request.param == "paper" else all_units


def test_hst_picks_what_the_paper_picked(vehicle, units):
    hst = size_hst(vehicle, units, PRINTED_TORQUES, objective="displacement")
    sel = hst.selection
    assert sel.feasible and sel.status == "optimal"
    assert (sel.unit1, sel.unit2) == ("S90-075", "S90-075")  # Table 4
    assert_allclose(sel.intervals["i_low"], [77.6, 91.8], atol=0.1)  # Table 3, 75 cc
    assert_allclose(sel.intervals["i_high"], [12.1, 23.0], atol=0.1)
    assert hst.gear_ratios == (20, 4)  # Section 3.2.1
    assert (hst.low_ratio, hst.high_ratio) == (85.0, 17.0)
    for name, value in (("i_low", 85.0), ("i_high", 17.0)):
        lo, hi = sel.intervals[name]
        assert lo <= value <= hi
        assert lo - 1e-6 <= sel.ratios[name] <= hi + 1e-6
    assert set(sel.ruled_out["unit2"]) == {"S90-042", "S90-055"}
    assert "Eq. (4)" in sel.ruled_out["unit2"]["S90-042"]
    assert "Eq. (5)" in sel.ruled_out["unit1"]["S90-055"]


def test_pst_picks_what_the_paper_picked(vehicle, units, catalog):
    pst = size_pst(
        vehicle,
        units,
        PRINTED_TORQUES,
        catalog.planetary_rules,
        low_ratio=85.0,
        high_ratio=17.0,
        objective="displacement",
    )
    sel = pst.selection
    assert_allclose(pst.planetary_ratio, 0.661, atol=1e-3)
    assert (sel.unit1, sel.unit2) == ("S90-042", "S90-075")  # Table 7
    assert_allclose(sel.intervals["i2"], [0.93, 1.08], atol=0.01)  # Table 5, 75 cc
    assert_allclose(sel.intervals["i1"], [1.20, 1.89], atol=0.01)  # Table 6, 42 cc
    assert sel.intervals["i2"][0] <= 1.0 <= sel.intervals["i2"][1]  # paper's i2 = 1
    assert sel.intervals["i1"][0] <= 1.4 <= sel.intervals["i1"][1]  # paper's i1 = 1.4
    assert not pst.planetary.arrangements[0].buildable and pst.planetary.buildable


def test_vehicle_file_inputs_give_the_same_picks(vehicle, units, catalog):
    # With the torques computed from Eq. (1) (M_III = 29754, not the printed 30446).
    hst, pst = size_transmissions(vehicle, units, catalog.planetary_rules)
    assert (hst.selection.unit1, hst.selection.unit2, hst.gear_ratios) == (
        "S90-075",
        "S90-075",
        (20, 4),
    )
    assert (pst.selection.unit1, pst.selection.unit2) == ("S90-042", "S90-075")
    assert_allclose(hst.selection.intervals["i_low"][0], 75.89, atol=0.01)


def gearbox(*intervals, **options):
    return tuple(p.gearbox_ratio for p in propose_gear_ratios(*intervals, **options))


def test_propose_gear_ratios():
    assert gearbox((77.66, 91.88), (12.07, 22.97), axle_ratio=4.25) == (20, 4)
    # an integer that fits the interval is preferred to the rounded middle
    assert gearbox((4.0, 4.3), (1.0, 1.2), axle_ratio=1.0) == (4, 1)


def test_no_integer_fits_proposes_a_step_inside():
    # the 16 t loader of issue 19 (i_axle = 5): i_low 82.45 to 83.32, i_I = 17 (85) was
    # proposed, outside; over i_axle 16.49 to 16.66, middle 16.58
    low, high = propose_gear_ratios((82.45, 83.32), (12.07, 22.97), axle_ratio=5.0)
    assert not low.integer_fits and low.nearest_integer == 17 and not low.nearest_integer_inside
    assert low.nearest_integer_overall == 85.0
    assert low.gearbox_ratio == 16.6 and low.overall_ratio == pytest.approx(83.0) and low.inside
    assert high.integer_fits and high.gearbox_ratio == 4
    # at another step, and below the step when the interval is narrower than it
    assert gearbox((82.45, 83.32), (1, 2), axle_ratio=5.0, step=0.25)[0] == 16.5
    narrow = propose_gear_ratios((10.02, 10.07), (1, 2), axle_ratio=2.0, step=0.1)[0]
    assert (narrow.gearbox_ratio, narrow.step) == (5.02, 0.01) and narrow.inside


# --- brute force --------------------------------------------------------------------------------
def brute_force(t1, t2, units, objective):
    """Least objective over every pair of catalogue units meeting all bounds, or None."""
    w1, w2 = (objective_weights(units, t.unit_ids, objective) for t in (t1, t2))
    ok1 = [all(lim.lower[k] <= lim.upper[k] for lim in t1.limits) for k in range(len(w1))]
    ok2 = [all(lim.lower[k] <= lim.upper[k] for lim in t2.limits) for k in range(len(w2))]
    costs = [
        w1[a] + w2[b]
        for a, b in itertools.product(range(len(w1)), range(len(w2)))
        if ok1[a] and ok2[b]
    ]
    return min(costs) if costs else None


def check_against_brute_force(t1, t2, units, objective):
    sel = select_units(t1, t2, units, objective=objective)
    best = brute_force(t1, t2, units, objective)
    if best is None:
        assert not sel.feasible and sel.status == "infeasible"
        return sel
    assert sel.feasible
    assert_allclose(sel.objective_value, best, rtol=1e-9)
    k1, k2 = t1.unit_ids.index(sel.unit1), t2.unit_ids.index(sel.unit2)
    assert t1.feasible[k1] and t2.feasible[k2]
    for name, (lo, hi) in sel.intervals.items():
        assert lo - 1e-6 <= sel.ratios[name] <= hi + 1e-6
    return sel


def tables(vehicle, units, rules=None):
    torques = gear_torques(load_scenarios(vehicle))
    hst = (hst_unit1_table(vehicle, units), hst_unit2_table(vehicle, units, torques))
    pst = (
        pst_unit1_table(vehicle, units, planetary_ratio=0.66),
        pst_unit2_table(vehicle, units, torques, low_ratio=85.0, high_ratio=17.0),
    )
    return hst, pst


@pytest.mark.parametrize("objective", list(OBJECTIVES))
def test_milp_matches_brute_force_on_the_catalogue(vehicle, units, objective):
    for t1, t2 in tables(vehicle, units):
        check_against_brute_force(t1, t2, units, objective)


def perturbed(catalog, vehicle, seed):
    """A random catalogue and vehicle near the paper's (heavy ones have no feasible unit)."""
    rng = np.random.default_rng(seed)
    base = catalog.units
    n = len(base)
    units = pd.DataFrame(
        {
            "displacement_cc": base["displacement_cc"].to_numpy() * rng.uniform(0.6, 1.4, n),
            "max_speed_rpm": base["max_speed_rpm"].to_numpy() * rng.uniform(0.7, 1.3, n),
            "mass_kg": rng.uniform(20, 200, n),
            "cost": rng.uniform(0.5, 5, n),
        },
        index=[f"U{k}" for k in range(n)],
    )
    return units, replace(
        vehicle,
        mass_kg=vehicle.mass_kg * rng.uniform(0.6, 4.0),
        max_dp_bar=rng.uniform(250, 450),
        rated_power_kw=vehicle.rated_power_kw * rng.uniform(0.6, 1.6),
    )


SEEDS = range(10)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("objective", list(OBJECTIVES))
def test_milp_matches_brute_force_on_perturbed_catalogues(catalog, vehicle, seed, objective):
    units, other = perturbed(catalog, vehicle, seed)
    for t1, t2 in tables(other, units):
        check_against_brute_force(t1, t2, units, objective)


def test_perturbed_catalogues_cover_feasible_and_infeasible(catalog, vehicle):
    outcomes = set()
    for seed in SEEDS:
        units, other = perturbed(catalog, vehicle, seed)
        t1, t2 = tables(other, units)[0]
        outcomes.add(select_units(t1, t2, units).feasible)
    assert outcomes == {True, False}


def test_infeasible_is_a_result_naming_the_norm(catalog, vehicle):
    heavy = replace(vehicle, mass_kg=200000.0)  # no unit can push 200 t up 30 %
    units = catalog.units
    hst = size_hst(heavy, units, gear_torques(load_scenarios(heavy)))
    sel = hst.selection
    assert not sel.feasible and sel.unit1 is None and sel.unit2 is None
    assert hst.gear_ratios is None
    assert set(sel.ruled_out["unit2"]) == set(units.index)
    assert all("Eq. (4)" in reason for reason in sel.ruled_out["unit2"].values())
    assert "Unit 2" in sel.message
    hst_, pst = size_transmissions(heavy, units, catalog.planetary_rules)
    assert pst is None


def test_unknown_objective(catalog, vehicle):
    t1, t2 = tables(vehicle, catalog.units)[0]
    with pytest.raises(ValueError, match="objective"):
        select_units(t1, t2, catalog.units, objective="colour")


def test_solver_prints_nothing_to_python_stdout(capfd, catalog, vehicle):
    t1, t2 = tables(vehicle, catalog.units)[0]
    select_units(t1, t2, catalog.units)
    assert capfd.readouterr().out == ""
