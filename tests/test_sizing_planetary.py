"""Planetary realisability of i_o (Willis form, Eq. 6) under the rules of catalog/data/planetary.toml."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.errors import InputError
from pstopt.sizing.paper_check import table7_planetary
from pstopt.sizing.planetary import check_planetary_ratio, tooth_sets


@pytest.fixture(scope="module")
def rules():
    return load_catalog().planetary_rules


def _meets_rules(sun, planet, ring, n, rules):
    return (
        min(sun, planet) >= rules["min_teeth"]
        and ring == sun + 2 * planet
        and ring <= rules["max_ring_teeth"]
        and (sun + ring) % n == 0
        and (sun + planet) * np.sin(np.pi / n) > planet + rules["tip_clearance_teeth"]
        and rules["min_ratio"] <= ring / sun <= rules["max_ratio"]
    )


def test_enumerated_sets_meet_every_rule(rules):
    sets = tooth_sets(rules)
    assert sets.sun.size > 100
    assert all(
        _meets_rules(s, p, r, n, rules)
        for s, p, r, n in zip(sets.sun, sets.planet, sets.ring, sets.planets)
    )
    assert np.all(sets.ring_over_sun > 1.0)


def test_enumeration_is_complete_for_small_sets(rules):
    found = tooth_sets(rules)
    sets = {(int(s), int(p), int(n)) for s, p, n in zip(found.sun, found.planet, found.planets)}
    brute = {
        (s, p, n)
        for s in range(17, 60)
        for p in range(17, 60)
        for n in rules["planet_counts"]
        if _meets_rules(s, p, s + 2 * p, n, rules)
    }
    assert brute <= sets


def test_ratio_2_is_buildable_with_sun_on_s(rules):
    check = check_planetary_ratio(2.0, rules)
    direct, swapped = check.arrangements
    assert check.buildable and direct.buildable and not swapped.buildable
    best = direct.nearest[0]
    assert (best.sun, best.planet, best.ring) == (34, 17, 68) and best.planets == (3,)
    assert best.error == 0.0 and best.planetary_ratio == 2.0
    assert any(t.planets == (3, 4, 5) for t in direct.nearest)  # 40/20/80


def test_ratio_below_one_impossible_unswapped(rules):
    direct = check_planetary_ratio(0.66, rules).arrangements[0]
    assert not direct.buildable and direct.nearest == ()
    assert "> 1" in direct.reason


def test_table7_io_buildable_only_with_sun_and_ring_swapped(rules):
    # Table 7: i_o = 0.66 < 1 is no simple planetary with the sun on the S shaft; swapped, it
    # needs z_R/z_S = 1/0.66 = 1.515, which is buildable (e.g. 70/18/106 with 4 planets).
    check = table7_planetary(rules)
    direct, swapped = check.arrangements
    assert not direct.buildable and swapped.buildable and swapped.swapped
    assert_allclose(swapped.required_ring_over_sun, 1 / 0.66)
    assert all(
        _meets_rules(t.sun, t.planet, t.ring, n, rules) for t in swapped.nearest for n in t.planets
    )
    assert all(abs(t.relative_error) < 0.002 for t in swapped.nearest)
    assert_allclose(
        [t.sun / t.ring for t in swapped.nearest], [t.planetary_ratio for t in swapped.nearest]
    )
    assert (70, 18, 106) in {(t.sun, t.planet, t.ring) for t in swapped.nearest}
    errors = [abs(t.error) for t in swapped.nearest]
    assert errors == sorted(errors)


def test_exact_66_100_set_does_not_assemble(rules):
    # z_S = 66, z_P = 17, z_R = 100 gives i_o = 0.66 exactly, but z_S + z_R = 166 is only
    # divisible by 2: no equally spaced set of 3, 4 or 5 planets.
    sets = tooth_sets(rules)
    assert not np.any((sets.sun == 66) & (sets.ring == 100))


@pytest.mark.parametrize("i_o", [1.0, 9.0, 1.25])
def test_ratios_out_of_reach(rules, i_o):
    assert not check_planetary_ratio(i_o, rules).buildable


def test_missing_rules_are_bad_input(rules):
    with pytest.raises(InputError, match="min_teeth"):
        check_planetary_ratio(2.0, {k: v for k, v in rules.items() if k != "min_teeth"})
