"""Sizing over a suite of vehicles (5-25 t, 50-200 kW): every proposal lies in its interval.

The vehicles are the paper's 10 t loader file (catalog/data/vehicles/paper-10t.toml) with mass,
payload, engine, tyre, top speed and pull changed, written as TOML and read by path, so that
they pass the vehicle file's validation as a user's would.
"""

import re
import shutil

import pytest

from pstopt.catalog import DEFAULT_CATALOG_DIR, load_catalog
from pstopt.errors import InputError
from pstopt.sizing.procedure import size_transmissions

PAPER_FILE = DEFAULT_CATALOG_DIR / "vehicles" / "paper-10t.toml"

#: name: (mass [kg], payload [kg], rated power [kW], rated speed [rpm], rolling radius [m],
#: top speed [km/h], drawbar pull [N])
VEHICLES = {
    "v05t-50kw": (5000, 1500, 50, 2400, 0.52, 30, 12000),
    "v07t-60kw": (7000, 2000, 60, 2300, 0.55, 35, 18000),
    "v08t-75kw": (8000, 2400, 75, 2200, 0.58, 38, 20000),
    "v10t-90kw": (10000, 3000, 90, 2200, 0.617, 40, 25000),
    "v12t-100kw": (12000, 3600, 100, 2200, 0.65, 40, 30000),
    "v14t-110kw": (14000, 4000, 110, 2100, 0.70, 40, 35000),
    "v16t-125kw": (16000, 5000, 125, 2100, 0.75, 40, 45000),
    "v18t-140kw": (18000, 5500, 140, 2000, 0.78, 38, 50000),
    "v20t-160kw": (20000, 6000, 160, 2000, 0.80, 38, 55000),
    "v22t-180kw": (22000, 6600, 180, 1900, 0.82, 36, 60000),
    "v25t-200kw": (25000, 7500, 200, 1900, 0.85, 36, 65000),
    "v25t-paper": (25000, 7500, 200, 2200, 0.617, 40, 25000),
}


def vehicle_file(folder, name, mass, payload, power, speed, radius, top, pull, step=None):
    """The paper's vehicle file with these values, written to ``folder``."""
    text = PAPER_FILE.read_text()
    for key, value in (
        ("name", f'"{name}"'),
        ("mass_kg", mass),
        ("max_cargo_kg", payload),
        ("rated_power_kw", power),
        ("rated_speed_rpm", speed),
        ("rolling_radius_m", radius),
        ("max_speed_kmh", top),
        ("max_pull_n", pull),
    ):
        text, count = re.subn(rf"(?m)^{key} = \S+", f"{key} = {value}", text)
        assert count == 1, key
    if step is not None:
        text = text.replace("\nmax_slope", f"\ngear_ratio_step = {step}\nmax_slope", 1)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def catalog():
    return load_catalog()


@pytest.fixture(scope="module")
def sized(catalog, tmp_path_factory):
    folder = tmp_path_factory.mktemp("vehicles")
    return {
        name: size_transmissions(
            catalog.vehicle(vehicle_file(folder, name, *values)),
            catalog.units,
            catalog.planetary_rules,
        )
        for name, values in VEHICLES.items()
    }


@pytest.mark.parametrize("name", VEHICLES)
def test_every_proposal_lies_in_its_interval(sized, name):
    hst, pst = sized[name]
    if not hst.selection.feasible:
        assert hst.gear_ratios is None and pst is None
        return
    for proposal, value in zip(hst.gear_proposals, (hst.low_ratio, hst.high_ratio)):
        lo, hi = hst.selection.intervals[proposal.quantity]
        assert lo <= value <= hi, (proposal.quantity, value, lo, hi)
        assert proposal.inside and proposal.overall_ratio == value
        if not proposal.integer_fits:  # the integer lies outside: none fits
            assert not proposal.nearest_integer_inside
            assert float(proposal.gearbox_ratio).is_integer() is False
            assert round(proposal.gearbox_ratio / proposal.step, 6).is_integer()
    assert hst.checked and {c.quantity for c in hst.checks} == {"i_low", "i_high"}
    # the PST is sized on the checked gearbox, and its split gears lie in theirs
    assert (pst.low_ratio, pst.high_ratio) == (hst.low_ratio, hst.high_ratio)
    if pst.selection.feasible:
        assert all(c.ok for c in pst.checks) and {c.quantity for c in pst.checks} == {"i1", "i2"}
        for q in ("i1", "i2"):
            lo, hi = pst.selection.intervals[q]
            assert lo - 1e-6 <= pst.selection.ratios[q] <= hi + 1e-6


def test_the_suite_covers_what_it_should(sized):
    feasible = [
        n
        for n, (hst, pst) in sized.items()
        if hst.selection.feasible and pst is not None and pst.selection.feasible
    ]
    assert len(feasible) >= 4, feasible
    no_integer = [
        n
        for n, (hst, _) in sized.items()
        if hst.gear_proposals and not all(p.integer_fits for p in hst.gear_proposals)
    ]
    assert no_integer, "no vehicle exercises a non-integer proposal"


def test_no_integer_fits_gives_a_decimal_ratio_inside(sized):
    # 25 t on the paper's tyre: i_low from 56.92 to 58.15 (S90-250), over i_axle 13.39 to
    # 13.68; the rounded middle 14 (i_low = 59.5) lies outside, 13.5 (57.375) inside.
    hst, pst = sized["v25t-paper"]
    low = hst.gear_proposals[0]
    assert not low.integer_fits and low.nearest_integer == 14
    assert low.nearest_integer_overall == 59.5 and not low.nearest_integer_inside
    assert low.gearbox_ratio == 13.5 and low.step == 0.1
    assert hst.low_ratio == pytest.approx(57.375) and pst.low_ratio == hst.low_ratio


def test_gear_ratio_step_from_the_vehicle_file(catalog, tmp_path):
    path = vehicle_file(tmp_path, "v25t-step", *VEHICLES["v25t-paper"], step=0.25)
    hst, _ = size_transmissions(catalog.vehicle(path), catalog.units, catalog.planetary_rules)
    low = hst.gear_proposals[0]
    assert low.step == 0.25 and low.gearbox_ratio == 13.5 and low.inside
    # a step wider than the interval (1 over 13.39 to 13.68) is refined until a ratio fits
    path = vehicle_file(tmp_path, "v25t-coarse", *VEHICLES["v25t-paper"], step=1)
    hst, _ = size_transmissions(catalog.vehicle(path), catalog.units, catalog.planetary_rules)
    low = hst.gear_proposals[0]
    assert (low.gearbox_ratio, low.step) == (13.5, 0.1) and low.inside and hst.checked


@pytest.mark.parametrize("step, problem", [(0, "must be > 0"), (1.5, "must be <= 1")])
def test_bad_gear_ratio_step_names_file_line_and_field(tmp_path, step, problem):
    folder = tmp_path / "catalog"
    shutil.copytree(DEFAULT_CATALOG_DIR, folder)
    vehicle_file(folder / "vehicles", "paper-10t", *VEHICLES["v10t-90kw"], step=step)
    with pytest.raises(InputError) as error:
        load_catalog(folder)
    message = str(error.value)
    assert "paper-10t.toml" in message and "gear_ratio_step" in message and problem in message
    line = next(
        k
        for k, text in enumerate(
            (folder / "vehicles" / "paper-10t.toml").read_text().splitlines(), 1
        )
        if text.startswith("gear_ratio_step")
    )
    assert f":{line}" in message
