"""Load scenarios, Eq. (1) and Table 2 of the paper (Energies 12(9):1613, 2019)."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.sizing.loads import gear_torques, load_scenarios, slope_angle, wheel_torque

# Table 2, "Wheel Torque" column, as printed [N m].
TABLE2 = {"I": 4732.0, "II": 23525.0, "III": 30446.0}


@pytest.fixture(scope="module")
def vehicle():
    return load_catalog().vehicle("paper-10t")


@pytest.fixture(scope="module")
def scenarios(vehicle):
    return {s.name: s for s in load_scenarios(vehicle)}


def test_scenario_inputs_follow_table_2(scenarios):
    i, ii, iii = scenarios["I"], scenarios["II"], scenarios["III"]
    assert_allclose(i.acceleration, 40 / 3.6 / 25)
    assert_allclose([ii.acceleration, iii.acceleration], 5 / 3.6 / 10)
    assert (i.pull_force, ii.pull_force, iii.pull_force) == (0.0, 25000.0, 0.0)
    assert (i.rolling_resistance, ii.rolling_resistance) == (0.015, 0.08)
    assert_allclose(iii.slope_angle, np.arctan(0.30))
    assert all(s.total_mass == 13000.0 and s.cargo_mass == 3000.0 for s in scenarios.values())


def test_table2_scenario_i_agrees_within_half_a_percent(scenarios):
    # Table 2, scenario I: printed 4732 N m; computed 4745.2 (+0.28 %).
    assert_allclose(scenarios["I"].wheel_torque, 4745.18, atol=0.01)
    assert_allclose(scenarios["I"].wheel_torque, TABLE2["I"], rtol=0.005)


@pytest.mark.parametrize("name, computed", [("II", 22833.9), ("III", 29753.7)])
def test_table2_scenarios_ii_iii_disagree(scenarios, name, computed):
    # Table 2 prints 23525 and 30446 N m; Eq. (1) (with the radius and pull force) gives less.
    torque = scenarios[name].wheel_torque
    assert_allclose(torque, computed, atol=0.1)
    assert abs(torque - TABLE2[name]) > 0.02 * TABLE2[name]


@pytest.mark.parametrize("name", ["II", "III"])
def test_table2_ii_iii_reproduced_with_acceleration_over_radius(scenarios, name):
    # The printed II and III follow when a = v / (t r) (the wheel's angular acceleration taken
    # as linear) with theta = atan(0.30): 23525.4 and 30445.2 N m.
    s = scenarios[name]
    assert_allclose(
        replace(s, acceleration=s.acceleration / s.rolling_radius).wheel_torque,
        TABLE2[name],
        atol=1.0,
    )


def test_table2_iii_slope_in_radians_comes_close_but_does_not_reproduce(scenarios):
    s = scenarios["III"]
    torque = replace(s, slope_angle=s.grade).wheel_torque
    assert_allclose(torque, 30381.1, atol=0.1)  # -0.2 % from the printed 30446
    assert abs(torque - TABLE2["III"]) > 50


def test_gear_torques_low_is_largest_low_speed_scenario(scenarios):
    torques = gear_torques(scenarios.values())
    assert torques.low == scenarios["III"].wheel_torque
    assert torques.high == scenarios["I"].wheel_torque


def test_gear_torques_take_scenario_ii_when_it_is_larger(vehicle):
    flat = replace(vehicle, max_slope=0.0)
    s = {x.name: x for x in load_scenarios(flat)}
    assert gear_torques(s.values()).low == s["II"].wheel_torque


def test_wheel_torque_scalar_and_array():
    kw = dict(rolling_resistance=0.08, rolling_radius=0.617, gravity=9.81)
    scalar = wheel_torque(13000.0, 0.1, slope_angle=0.2, pull_force=1000.0, **kw)
    assert np.shape(scalar) == ()
    masses = np.array([10000.0, 13000.0, 16000.0])
    angles = np.array([0.0, 0.2, 0.3])
    array = wheel_torque(masses, 0.1, slope_angle=angles, pull_force=1000.0, **kw)
    assert array.shape == (3,)
    assert_allclose(array[1], scalar)
    assert_allclose(
        array,
        [
            wheel_torque(m, 0.1, slope_angle=a, pull_force=1000.0, **kw)
            for m, a in zip(masses, angles)
        ],
    )
    # flat, no pull: (m (g R + a)) r
    assert_allclose(wheel_torque(1000.0, 1.0, **kw), 1000 * (9.81 * 0.08 + 1.0) * 0.617)


def test_slope_angle_scalar_and_array():
    assert_allclose(slope_angle(0.30), 0.2914567944778671)
    assert_allclose(slope_angle(np.array([0.0, 1.0])), [0.0, np.pi / 4])
