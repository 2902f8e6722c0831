"""The one designs table: Design list <-> table exact, and the one batch builder each way."""

from dataclasses import fields, replace

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pstopt.catalog import load_catalog
from pstopt.domain import Design
from pstopt.errors import InputError
from pstopt.simulate.batch import batch_from_designs, batch_from_table, table_units
from pstopt.simulate.torque_converter import tc_batch, tc_batch_from_table
from pstopt.sizing.design_table import DESIGN_COLUMNS, designs_table, gear_ratios, table_designs

CAT = load_catalog()


def _catalogue_designs():
    from pstopt.catalog import DEFAULT_CATALOG_DIR

    return [CAT.design(p.stem) for p in sorted((DEFAULT_CATALOG_DIR / "designs").glob("*.toml"))]


def _same(a: Design, b: Design) -> bool:
    """Field by field, NaN equal to NaN (a converter machine's engine speed), ``extra`` too."""
    for f in fields(Design):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, float) and isinstance(y, float) and np.isnan(x) and np.isnan(y):
            continue
        if x != y or type(x) is not type(y):
            return False
    return True


def test_every_catalogue_design_round_trips_exactly():
    designs = _catalogue_designs()
    assert {d.architecture for d in designs} >= {"hst", "pst-oc-paper", "tc-powershift"}
    table = designs_table(designs, CAT)
    assert list(table.index) == [d.name for d in designs]
    assert set(DESIGN_COLUMNS) <= set(table.columns)
    back = table_designs(table)
    assert all(_same(a, b) for a, b in zip(designs, back, strict=True))
    # a four-range converter machine beside two-gear HST/PST: the gear columns follow the designs
    tc = table.loc["paper-tc"]
    assert tc["gear_ratio_4"] == 2.73 and tc["shift_speed_3_kmh"] == 20.0
    assert np.isnan(table.loc["paper-hst", "gear_ratio_3"])
    assert table.loc["paper-pst", "family"] == CAT.architecture("pst-oc-paper").family


_ratio = st.floats(0.1, 50.0, allow_nan=False)
_teeth = st.integers(12, 150)


@st.composite
def _designs(draw):
    n = draw(st.integers(1, 6))
    out = []
    for k in range(n):
        pst = draw(st.booleans())
        gears = tuple(sorted(draw(st.lists(_ratio, min_size=1, max_size=5)), reverse=True))
        teeth = {
            c: draw(st.one_of(st.none(), _teeth))
            for c in (
                "sun_teeth",
                "planet_teeth",
                "ring_teeth",
                "sun_teeth_2",
                "planet_teeth_2",
                "ring_teeth_2",
            )
        }
        out.append(
            Design(
                name=f"d{k}",
                architecture="pst-oc-paper" if pst else "hst",
                unit1=draw(st.sampled_from(["S90-042", "S90-075"])),
                unit2="S90-075",
                gearbox_ratios=gears,
                axle_ratio=draw(_ratio),
                engine="jd-4045-90kw",
                engine_speed_rpm=draw(st.floats(800.0, 2500.0)),
                planetary_ratio=draw(_ratio) if pst else None,
                split_ratio_1=draw(_ratio) if pst else None,
                split_ratio_2=draw(_ratio) if pst else None,
                vehicle=draw(st.sampled_from([None, "paper-10t"])),
                control=draw(st.sampled_from([None, "paper", "best-speed", "dp"])),
                description=draw(st.text(max_size=8)),
                source=draw(st.text(max_size=8)),
                shift_speeds_kmh=tuple(sorted(draw(st.lists(st.floats(1.0, 40.0), max_size=3)))),
                torque_converter=draw(st.sampled_from([None, "vecto-serial-90kw"])),
                topology=draw(st.sampled_from(["", "sun-on-s", "ring-on-s"])),
                **teeth,
            )
        )
    return out


@settings(max_examples=25, deadline=None)
@given(_designs())
def test_designs_round_trip_through_the_table(designs):
    back = table_designs(designs_table(designs, CAT))
    assert all(_same(a, b) for a, b in zip(designs, back, strict=True))


def test_one_batch_builder_for_designs_and_tables():
    """batch_from_designs is the table builder on the designs' table: every array equal, the
    shorter gearbox repeating its last ratio, unused ratio variables NaN."""
    designs = [
        CAT.design("paper-hst"),
        CAT.design("paper-pst"),
        replace(CAT.design("paper-pst"), name="three", gearbox_ratios=(30.0, 12.0, 4.0)),
    ]
    table = designs_table(designs, CAT)
    a = batch_from_designs(designs, CAT)
    b = batch_from_table(table, table_units(table, CAT), CAT.architecture)
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
        else:
            assert x == y
    np.testing.assert_array_equal(
        a.gear_ratios, [[20.0, 4.0, 4.0], [20.0, 4.0, 4.0], [30.0, 12.0, 4.0]]
    )
    assert np.isnan(a.planetary_ratio[0]) and a.planetary_ratio[1] == 0.66
    assert a.names == ("paper-hst", "paper-pst", "three")


def test_gear_ratios_pad_with_the_last_ratio():
    table = pd.DataFrame(
        {
            "gear_ratio_1": [20.0, 9.0],
            "gear_ratio_2": [4.0, np.nan],
            "gear_ratio_3": [np.nan, np.nan],
        }
    )
    np.testing.assert_array_equal(gear_ratios(table), [[20.0, 4.0], [9.0, 9.0]])


def test_tc_batch_from_the_table_pads_ranges_and_shifts():
    tc = CAT.design("paper-tc")
    short = replace(tc, name="short", gearbox_ratios=(16.8, 9.15), shift_speeds_kmh=(6.0,))
    batch = tc_batch([tc, short], CAT)
    np.testing.assert_array_equal(batch.gear_ratios[1], [16.8, 9.15, 9.15, 9.15])
    np.testing.assert_array_equal(batch.shift_speeds_kmh[1], [6.0, np.inf, np.inf])
    assert batch.architecture == ("tc-powershift",) * 2 and batch.names == ("paper-tc", "short")
    with pytest.raises(InputError, match="torque_converter"):
        tc_batch_from_table(designs_table([CAT.design("paper-hst")], CAT), CAT)


def test_an_unknown_unit_names_the_design():
    bad = replace(CAT.design("paper-hst"), name="bad", unit2="S90-999")
    with pytest.raises(InputError, match="bad.*unit"):
        batch_from_designs([bad], CAT)


def test_a_decoded_table_converts_to_designs():
    """A decoded row (no optional columns, a plain index) becomes a Design with the defaults."""
    table = designs_table([CAT.design("paper-pst")], CAT)[list(DESIGN_COLUMNS)].reset_index(
        drop=True
    )
    (d,) = table_designs(table)
    assert d.name == "0" and d.vehicle is None and d.control is None and d.engine is None
    assert d.planetary_ratio == 0.66 and d.gearbox_ratios == (20.0, 4.0)


def test_converting_a_large_table_is_vectorised():
    """10 000 rows to a DesignBatch without a Python loop over the designs: well under a second
    per 10^4 rows on a loaded machine (the study's batch size)."""
    import time

    table = designs_table([CAT.design("paper-pst")], CAT)[list(DESIGN_COLUMNS)]
    big = pd.concat([table] * 10_000, ignore_index=True)
    units = table_units(big.head(1), CAT)
    start = time.perf_counter()
    batch = batch_from_table(big, units, CAT.architecture)
    assert len(batch) == 10_000 and time.perf_counter() - start < 2.0


def test_the_entry_point_takes_a_table_and_a_prebuilt_scenario():
    """Designs on a cycle, or their table on the scenario a study builds for that cycle: the
    same results, bit for bit (the study's scorer and the command line share this path)."""
    from pstopt.simulate.designs import simulate_designs
    from pstopt.simulate.quasistatic import Scenario

    designs = [CAT.design("paper-hst"), CAT.design("paper-pst")]
    by_cycle, _ = simulate_designs(designs, CAT, "paper-120s")
    scenario = Scenario.build(
        CAT.cycle("paper-120s"), CAT.vehicle("paper-10t"), CAT.engine("jd-4045-90kw")
    )
    table = designs_table(designs, CAT)
    on_scenario, _ = simulate_designs(table, CAT, scenario=scenario)
    pd.testing.assert_frame_equal(by_cycle, on_scenario, check_exact=True)
    assert list(on_scenario["name"]) == ["paper-hst", "paper-pst"]
    with pytest.raises(ValueError, match="quasi-static"):
        simulate_designs(table, CAT, scenario=scenario, model="dynamic")
