"""The engine model's relations one by one (simulate/engine.py), by hand from the engine file:
the full-load curve, the friction of Eq. (14), the Willans line, the map at its grid nodes, the
choice map-or-Willans; and its numpy and compiled builds against each other."""

import dataclasses

import numba
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.simulate import engine as em
from pstopt.simulate.fuel import engine_fuel_table, table_arrays
from pstopt.units import RPM_TO_RADPS

CAT = load_catalog()
ENGINE = CAT.engine("jd-4045-90kw")
WILLANS = dataclasses.replace(ENGINE, fuel_map=None)
TABLE = engine_fuel_table(ENGINE)
COMPILED = em.make_numba_engine(numba.njit(error_model="numpy"))


def test_full_load_curve_by_hand():
    """T_E,100% at the file's points is the file's torque (1400 rpm: 438.9 N m); half-way
    between 1000 and 1200 rpm it is the mean (375 N m); held at the ends outside the curve."""
    w = np.array([1400.0, 1100.0, 700.0, 2700.0]) * RPM_TO_RADPS
    assert_allclose(em.full_load_torque(ENGINE, w), [438.9, 375.0, 280.0, 0.0], rtol=1e-12)


def test_friction_eq14_by_hand():
    """T_f = k_f n_E: 0.0348 N m/rpm x 2400 rpm = 83.52 N m (21 kW at 2400 rpm)."""
    w = 2400.0 * RPM_TO_RADPS
    assert_allclose(em.friction_torque(ENGINE, w), 83.52, rtol=1e-12)
    assert_allclose(em.friction_torque(ENGINE, w) * w, 20.99e3, rtol=1e-3)


def test_willans_line_at_a_point_by_hand():
    """At 2200 rpm and 390.6 N m: (390.6 + 0.0348 x 2200) N m x 230.38 rad/s / (0.45 x 42.8
    MJ/kg) = 5.588 g/s (the 238 kW of fuel power the engine file gives, to 1 %); zero where the transmission drives
    the engine beyond its friction."""
    w = 2200.0 * RPM_TO_RADPS
    hand = (390.6 + 0.0348 * 2200.0) * w / (0.45 * 42.8e6)
    assert_allclose(em.willans_rate(ENGINE, w, 390.6), hand, rtol=1e-12)
    assert hand == pytest.approx(5.588e-3, rel=1e-3)
    assert hand * 42.8e6 == pytest.approx(238e3, rel=0.01)
    assert em.willans_rate(ENGINE, w, -0.0348 * 2200.0 - 1.0) == 0.0


def test_map_at_a_grid_node_is_the_files_value():
    """At each of the map's speed and torque nodes the fuel rate is the file's BSFC x power."""
    fm = ENGINE.fuel_map
    n, t = np.meshgrid(fm.speed_rpm, fm.torque_nm, indexing="ij")
    w = n * RPM_TO_RADPS
    file_rate = np.asarray(fm.fuel_g_per_h, float) / 3.6e6  # [kg/s]
    assert_allclose(em.fuel_rate(TABLE, w, t), file_rate, rtol=1e-12)


def test_choice_map_where_the_engine_has_one_else_willans():
    w = np.array([1000.0, 1500.0, 2200.0]) * RPM_TO_RADPS
    t = np.array([50.0, 250.0, 380.0])
    assert_allclose(em.engine_fuel_rate(ENGINE, w, t), em.fuel_rate(TABLE, w, t), rtol=1e-15)
    assert_allclose(em.engine_fuel_rate(WILLANS, w, t), em.willans_rate(WILLANS, w, t), rtol=1e-15)
    assert np.all(
        np.abs(em.engine_fuel_rate(ENGINE, w, t) / em.engine_fuel_rate(WILLANS, w, t) - 1.0) > 1e-3
    )


@pytest.mark.parametrize("engine", [ENGINE, WILLANS], ids=["map", "willans"])
def test_numpy_and_compiled_builds_agree(engine):
    """Every relation of the compiled build against the numpy build, over and beyond the map
    and the curve (300-3000 rpm, -150 to 600 N m)."""
    rng = np.random.default_rng(7)
    w = rng.uniform(300.0, 3000.0, 400) * RPM_TO_RADPS
    t = rng.uniform(-150.0, 600.0, 400)
    table = engine_fuel_table(engine)
    has_map, per_joule, k_f, *arrays = em.engine_arguments(engine, table)
    xp, fp = em.curve_radps(engine)
    np_ = em.NUMPY
    friction = np_.friction_torque(k_f, w)
    cell = np_.speed_cell(arrays[0], w)
    expected = {
        "curve": np_.full_load_torque(xp, fp, w),
        "friction": friction,
        "willans": np_.willans_fuel_rate(per_joule, friction, w, t),
        "mapped": np_.mapped_fuel_rate(*table_arrays(TABLE), w, t),
        "choice": np_.fuel_rate_at(has_map, *arrays[1:], cell, per_joule, friction, w, t),
    }
    c = COMPILED
    got = {k: [] for k in expected}
    for wi, ti in zip(w, t):
        fi = c.friction_torque(k_f, wi)
        got["curve"].append(c.full_load_torque(xp, fp, wi))
        got["friction"].append(fi)
        got["willans"].append(c.willans_fuel_rate(per_joule, fi, wi, ti))
        got["mapped"].append(c.mapped_fuel_rate(*table_arrays(TABLE), wi, ti))
        got["choice"].append(
            c.fuel_rate_at(has_map, *arrays[1:], c.speed_cell(arrays[0], wi), per_joule, fi, wi, ti)
        )
    for k in expected:
        assert_allclose(got[k], expected[k], rtol=1e-12, atol=1e-15, err_msg=k)
