"""Sizing norms, Eqs. (2)-(11), and the lookup Tables 3, 5 and 6 of the paper.

Each table is computed from the paper's inputs (Table 1) and the printed values of the steps
before it (M_I = 4732, M_III = 30446 N m from Table 2; i_low = 85, i_high = 17; i_o = 0.66), and
compared at the printed precision: within one unit of the last printed digit, since the paper
truncates some values and rounds others.
"""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.sizing import intervals, norms
from pstopt.sizing.loads import GearTorques
from pstopt.sizing.tables import (
    display_value,
    hst_unit1_table,
    hst_unit2_table,
    pst_unit1_table,
    pst_unit2_table,
)
from pstopt.units import RPM_TO_RADPS, cc_per_rev_to_m3_per_rad

PRINTED_TORQUES = GearTorques(low=30446.0, high=4732.0)  # Table 2: M_III, M_I
I_LOW, I_HIGH, I_O = 85.0, 17.0, 0.66  # Section 3.2.1; Eq. (7) / Table 7


@pytest.fixture(scope="module")
def vehicle():
    return load_catalog().vehicle("paper-10t")


@pytest.fixture(scope="module")
def paper_units():
    """The four units of Tables 3, 5, 6 (displacement and max speed as printed)."""
    return pd.DataFrame(
        {"displacement_cc": [42, 55, 75, 100], "max_speed_rpm": [4600, 4250, 3950, 3650]},
        index=["42", "55", "75", "100"],
    )


# --- Table 3: HST Unit 2 and gearbox ----------------------------------------------------------
def test_table3(vehicle, paper_units):
    t = hst_unit2_table(vehicle, paper_units, PRINTED_TORQUES)
    i_low, i_high = t.limit("i_low"), t.limit("i_high")
    # Table 3 columns, as printed (one decimal; mostly truncated, e.g. 138.67 -> 138.6).
    assert_allclose(i_low.lower, [138.6, 105.8, 77.6, 58.2], atol=0.1)
    assert_allclose(i_low.upper, [106.9, 98.8, 91.8, 84.9], atol=0.1)
    assert_allclose(i_high.lower, [21.5, 16.4, 12.1, 9.0], atol=0.1)
    assert_allclose(i_high.upper, [26.7, 24.7, 23.0, 21.2], atol=0.1)
    # Truncated, not rounded: 138.67 and 106.99 print as 138.6 and 106.9.
    assert_allclose([i_low.lower[0], i_low.upper[0]], [138.670, 106.998], atol=1e-3)
    # "The ones with 75 cc and 100 cc displacement meet design requirements".
    assert t.feasible.tolist() == [False, False, True, True]
    assert "i_low" in t.reasons[0] and "Eq. (4)" in t.reasons[0] and t.reasons[2] == ""


def test_paper_hst_ratios_lie_inside_75cc_intervals(vehicle, paper_units):
    t = hst_unit2_table(vehicle, paper_units, PRINTED_TORQUES)
    lo, hi = t.interval("i_low", "75")
    assert lo < I_LOW < hi
    lo, hi = t.interval("i_high", "75")
    assert lo < I_HIGH < hi
    assert_allclose(norms.overall_ratio(np.array([20.0, 4.0]), 4.25), [I_LOW, I_HIGH])


# --- Eq. (5): HST Unit 1 ----------------------------------------------------------------------
def test_eq5_disagrees_computed_58_13_not_63_11(vehicle, paper_units):
    t = hst_unit1_table(vehicle, paper_units)
    d_min_cc = display_value("displacement", t.limit("displacement").lower)
    assert_allclose(d_min_cc, 58.134, atol=1e-3)  # at 380 bar (Table 1)
    assert abs(d_min_cc[0] - 63.11) > 4
    assert t.feasible.tolist() == [False, False, True, True]  # 75 cc "should be sufficient"


def test_eq5_printed_63_11_is_the_formula_at_350_bar(vehicle, paper_units):
    t = hst_unit1_table(replace(vehicle, max_dp_bar=350.0), paper_units)
    assert_allclose(
        display_value("displacement", t.limit("displacement").lower[0]), 63.11, atol=0.01
    )


def test_unit1_must_turn_at_engine_speed(vehicle):
    slow = pd.DataFrame({"displacement_cc": [100.0], "max_speed_rpm": [2000.0]}, index=["slow"])
    t = hst_unit1_table(vehicle, slow)
    assert not t.feasible[0]
    assert "speed" in t.reasons[0] and "2200 rpm" in t.reasons[0]


# --- Eq. (7): planetary ratio -----------------------------------------------------------------
def test_eq7(vehicle):
    i_o = norms.planetary_ratio(
        I_LOW,
        I_HIGH,
        shift_speed=vehicle.shift_speed_mps,
        max_speed=vehicle.max_speed_mps,
        engine_speed=vehicle.rated_speed_radps,
        rolling_radius=vehicle.rolling_radius_m,
    )
    assert_allclose(i_o, 0.66, atol=0.01)  # printed 0.66
    assert_allclose(i_o, 0.6610, atol=1e-4)


# --- Table 5: PST Unit 2 and i2 ---------------------------------------------------------------
def test_table5(vehicle, paper_units):
    t = pst_unit2_table(vehicle, paper_units, PRINTED_TORQUES, low_ratio=I_LOW, high_ratio=I_HIGH)
    i2 = t.limit("i2")
    assert_allclose(i2.lower, [1.66, 1.27, 0.93, 0.70], atol=0.01)
    assert_allclose(i2.upper, [1.26, 1.16, 1.08, 1.00], atol=0.01)
    lo, hi = t.interval("i2", "75")
    assert lo < 1.0 < hi  # "selects 1 ... (0.93 < i2 < 1.08)"


def test_table5_not_with_the_printed_eq9_pairing(vehicle, paper_units):
    # Eq. (9) as printed pairs M_I with i_low and M_III with i_high: 42 cc would need i2 >= 8.32.
    swapped = GearTorques(low=PRINTED_TORQUES.high, high=PRINTED_TORQUES.low)
    t = pst_unit2_table(vehicle, paper_units, swapped, low_ratio=I_LOW, high_ratio=I_HIGH)
    assert_allclose(t.limit("i2").lower[0], 8.32, atol=0.01)


def test_table5_100cc_is_feasible_at_the_edge(vehicle, paper_units):
    # The text says 75 and 100 cc meet the requirements; at 100 cc the interval is 0.70-1.00.
    t = pst_unit2_table(vehicle, paper_units, PRINTED_TORQUES, low_ratio=I_LOW, high_ratio=I_HIGH)
    assert t.feasible.tolist() == [False, False, True, True]


# --- Table 6: PST Unit 1 and i1 ---------------------------------------------------------------
def test_table6_speed_norm(vehicle, paper_units):
    t = pst_unit1_table(vehicle, paper_units, planetary_ratio=I_O)
    assert_allclose(t.limit("i1").lower, [1.20, 1.30, 1.40, 1.52], atol=0.01)
    assert t.feasible.all()  # "all satisfies design requirements"


def test_table6_torque_norm_42cc_agrees_others_are_at_350_bar(vehicle, paper_units):
    upper = pst_unit1_table(vehicle, paper_units, planetary_ratio=I_O).limit("i1").upper
    assert_allclose(upper[0], 1.89, atol=0.01)  # 42 cc agrees at 380 bar
    assert_allclose(upper, [1.892, 2.478, 3.379, 4.505], atol=1e-3)
    assert np.all(np.abs(upper[1:] - [2.28, 3.11, 4.15]) > 0.15)
    at_350 = (
        pst_unit1_table(replace(vehicle, max_dp_bar=350.0), paper_units, planetary_ratio=I_O)
        .limit("i1")
        .upper
    )
    assert_allclose(at_350[1:], [2.28, 3.11, 4.15], atol=0.01)  # printed 55, 75, 100 cc
    assert_allclose(at_350[0], 1.74, atol=0.01)  # the text's "1.2 < i2 < 1.74"


def test_paper_pst_ratios_lie_inside_intervals(vehicle, paper_units):
    t = pst_unit1_table(vehicle, paper_units, planetary_ratio=I_O)
    lo, hi = t.interval("i1", "42")
    assert lo < 1.4 < hi


# --- each norm with scalars and arrays ----------------------------------------------------------
D = cc_per_rev_to_m3_per_rad(np.array([42.0, 75.0, 100.0]))
N = np.array([4600.0, 3950.0, 3650.0]) * RPM_TO_RADPS
CALLS = {
    "overall_ratio": (norms.overall_ratio, lambda x: (x, 4.25), {}),
    "speed_norm_max_ratio": (
        norms.speed_norm_max_ratio,
        lambda x: (2.7, x),
        {"rolling_radius": 0.617},
    ),
    "torque_norm_min_ratio": (
        norms.torque_norm_min_ratio,
        lambda x: (30000.0, x),
        {"max_dp": 380e5, "efficiency": 0.86},
    ),
    "unit1_min_displacement": (
        norms.unit1_min_displacement,
        lambda x: (90e3, x),
        {"max_dp": 380e5, "torque_efficiency": 0.9},
    ),
    "planetary_ratio": (
        norms.planetary_ratio,
        lambda x: (x, 17.0),
        {"shift_speed": 2.78, "max_speed": 11.1, "engine_speed": 230.0, "rolling_radius": 0.617},
    ),
    "split_ratio_2_max": (
        norms.split_ratio_2_max,
        lambda x: (x, 85.0, 17.0),
        {"shift_speed": 2.78, "max_speed": 11.1, "rolling_radius": 0.617},
    ),
    "split_ratio_2_min": (
        norms.split_ratio_2_min,
        lambda x: (x, 85.0, 17.0),
        {
            "low_gear_torque": 30446.0,
            "high_gear_torque": 4732.0,
            "max_dp": 380e5,
            "efficiency": 0.847,
        },
    ),
    "split_ratio_1_min": (norms.split_ratio_1_min, lambda x: (x, 0.66), {"engine_speed": 230.0}),
    "split_ratio_1_max": (
        norms.split_ratio_1_max,
        lambda x: (x, 0.66),
        {"engine_speed": 230.0, "engine_power": 90e3, "max_dp": 380e5, "efficiency": 0.864},
    ),
    "mechanical_point_max_ratio": (
        norms.mechanical_point_max_ratio,
        lambda x: (x, 2.78),
        {"engine_speed": 230.0, "rolling_radius": 0.617, "axle_ratio": 4.25},
    ),
}
ARRAYS = {
    "overall_ratio": np.array([20.0, 4.0, 1.0]),
    "planetary_ratio": np.array([85.0, 60.0, 40.0]),
    "unit1_min_displacement": N,
    "speed_norm_max_ratio": N,
    "split_ratio_2_max": N,
    "split_ratio_1_min": N,
    "mechanical_point_max_ratio": np.array([0.5, 0.66, 1.3]),
}


@pytest.mark.parametrize("name", CALLS)
def test_norm_scalar_and_array(name):
    func, args, kwargs = CALLS[name]
    values = ARRAYS.get(name, D)
    array = func(*args(values), **kwargs)
    assert np.shape(array) == (3,)
    scalars = [func(*args(float(v)), **kwargs) for v in values]
    assert all(np.shape(s) == () for s in scalars)
    assert_allclose(array, scalars)


def test_split_ratio_1_for_a_reversed_ring_by_hand():
    """Beyond the full mechanical point: |n_R| = (n_S - (1 + i_o) n_E) / i_o at the top speed."""
    r, v_max, v_shift = 0.5, 10.0, 2.0
    high, low = 400.0 * r / v_max, 100.0 * r / v_shift  # sun at 400 and 100 rad/s
    got = norms.split_ratio_1_min_reversed(
        100.0,
        0.5,
        low,
        high,
        shift_speed=v_shift,
        max_speed=v_max,
        engine_speed=230.0,
        rolling_radius=r,
    )
    assert got == pytest.approx((400.0 - 1.5 * 230.0) / 0.5 / 100.0)  # 1.1
    # No reversal below the mechanical point: no bound.
    assert (
        norms.split_ratio_1_min_reversed(
            100.0,
            1.0,
            low,
            high,
            shift_speed=v_shift,
            max_speed=v_max,
            engine_speed=230.0,
            rolling_radius=r,
        )
        == 0.0
    )


# --- the norms bound to a vehicle (sizing/intervals.py, shared with the study space) ---------
def test_mechanical_point_max_gear_ratios_invert_eq7(vehicle):
    """At the largest i_I (i_II) it returns for an i_o, Eq. (7) asks for exactly that i_o."""
    i_o = np.array([0.5, 0.66, 1.3])
    max1, max2 = intervals.mechanical_point_max_gear_ratios(vehicle, i_o, 4.25)
    assert np.shape(max1) == np.shape(max2) == (3,)

    def eq7(low, high):
        return intervals.mechanical_point_planetary_ratio(vehicle, low, high)

    assert_allclose(eq7(max1 * 4.25, 1e-3), i_o, rtol=1e-12)  # low gear sets Eq. (7)
    assert_allclose(eq7(1e-3, max2 * 4.25), i_o, rtol=1e-12)  # high gear sets it
    assert_allclose(eq7(I_LOW, I_HIGH), 0.6610, atol=1e-4)  # the paper's 0.66


def test_gear_step_range_is_where_eqs_8_9_leave_an_i2(vehicle, paper_units):
    """Some i2 meets Eqs. (8)-(9) exactly when each gear's own bounds are in order and the gear
    step i_high / i_low lies in GearBounds.step_range(), for any i_low (brute force)."""
    disp = cc_per_rev_to_m3_per_rad(paper_units["displacement_cc"].to_numpy(float))
    speed = paper_units["max_speed_rpm"].to_numpy(float) * RPM_TO_RADPS
    eta = intervals.pst_unit2_efficiency(vehicle.efficiency)
    for torques in (PRINTED_TORQUES, GearTorques(low=15000.0, high=4732.0)):
        b = intervals.unit2_gear_bounds(vehicle, torques, disp, speed, efficiency=eta)
        step_lo, step_hi = b.step_range()
        in_order = (b.low_min <= b.low_max) & (b.high_min <= b.high_max)
        seen = set()
        for low in (40.0, 85.0, 200.0):
            for step in np.linspace(0.01, 1.5, 300):
                lo, hi = intervals.pst_split_ratio_2_interval(
                    vehicle, torques, disp, speed, low, low * step
                )
                clear = (np.abs(step - step_lo) > 1e-9) & (np.abs(step - step_hi) > 1e-9)
                expect = in_order & (step_lo <= step) & (step <= step_hi)
                assert np.array_equal((lo <= hi)[clear], expect[clear]), (torques, low, step)
                seen |= set(expect[clear].tolist())
        assert seen == {True, False}


def test_pst_max_engine_speed_is_where_eqs_10_11_meet(vehicle, paper_units):
    """At that engine speed the speed norm Eq. (10) and the torque norm Eq. (11) give the same
    i1 whatever i_o (the i_o terms cancel); below it the interval is open."""
    disp = cc_per_rev_to_m3_per_rad(paper_units["displacement_cc"].to_numpy(float))
    speed = paper_units["max_speed_rpm"].to_numpy(float) * RPM_TO_RADPS
    cap = intervals.pst_max_engine_speed(vehicle, disp, speed)
    for i_o in (0.4, 0.66, 2.0):
        lo, hi = intervals.pst_split_ratio_1_interval(vehicle, disp, speed, i_o, engine_speed=cap)
        assert_allclose(lo, hi, rtol=1e-12)
        lo, hi = intervals.pst_split_ratio_1_interval(
            vehicle, disp, speed, i_o, engine_speed=0.9 * cap
        )
        assert np.all(lo < hi)
