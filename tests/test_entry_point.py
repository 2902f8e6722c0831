"""The one entry point for catalogue designs (:func:`pstopt.simulate.designs.simulate_designs`):
every model and control through one call, a torque-converter machine beside hydraulic designs."""

import json
import subprocess
import sys

import numpy as np
import pytest

from pstopt.catalog import load_catalog
from pstopt.simulate.designs import simulate_designs


@pytest.fixture(scope="module")
def catalog():
    return load_catalog()


def test_a_converter_machine_runs_beside_controlled_designs(catalog):
    """--control best-speed with paper-tc among the designs: the converter row is the
    converter's own run (its engine speed follows the converter, control "converter") and the
    hydraulic rows are those of a run without it."""
    names = ["paper-hst", "paper-tc", "paper-pst"]
    mixed, _ = simulate_designs(
        [catalog.design(n) for n in names], catalog, "paper-120s", control="best-speed"
    )
    alone_tc, _ = simulate_designs([catalog.design("paper-tc")], catalog, "paper-120s")
    alone_hyd, _ = simulate_designs(
        [catalog.design(n) for n in ("paper-hst", "paper-pst")],
        catalog,
        "paper-120s",
        control="best-speed",
    )
    assert list(mixed["name"]) == names
    assert list(mixed["control"]) == ["best-speed", "converter", "best-speed"]
    assert mixed.loc[1, "fuel_kg"] == alone_tc.loc[0, "fuel_kg"]
    np.testing.assert_array_equal(
        mixed.loc[[0, 2], "fuel_kg"].to_numpy(), alone_hyd["fuel_kg"].to_numpy()
    )
    # the hydraulic designs under best-speed burn less than at their constant speed
    plain, _ = simulate_designs([catalog.design("paper-pst")], catalog, "paper-120s")
    assert mixed.loc[2, "fuel_kg"] < plain.loc[0, "fuel_kg"]


def test_design_knows_it_is_a_converter_machine(catalog):
    assert catalog.design("paper-tc").has_converter
    assert not catalog.design("paper-pst").has_converter


def test_cli_simulate_control_with_converter_machine():
    """Was 'error: paper-tc: unit: unknown unit id (found '')' on a087ea5."""
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pstopt.cli",
            "simulate",
            "--design",
            "paper-tc",
            "--design",
            "paper-pst",
            "--control",
            "paper",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    rows = json.loads(out.stdout)
    assert [r["control"] for r in rows] == ["converter", "paper"]
    assert rows[0]["fuel_l"] == pytest.approx(0.3962, abs=5e-5)  # README: paper-tc 0.3962 L


@pytest.mark.parametrize("control", [None, "best-speed"])
def test_the_trace_carries_the_unit_speeds_the_results_reduce(catalog, control):
    """The quasi-static trace's ``unit1_speed_rpm``/``unit2_speed_rpm`` (at the design's
    constant speed and along a control's schedule): their largest magnitude over the cycle is
    the results' ``max_speed1_rpm``/``max_speed2_rpm`` (the kernel's own reduction, checked
    against each unit's ``max_speed_rpm`` for overspeed); at standstill in gear I the
    output-coupled PST's Unit 2 (on the output shaft) stands still."""
    design = catalog.design("paper-pst")
    results, traces = simulate_designs(
        [design], catalog, "paper-120s", traces=True, control=control
    )
    trace = traces["paper-pst"]
    for unit in (1, 2):
        assert np.abs(trace[f"unit{unit}_speed_rpm"]).max() == pytest.approx(
            results.loc[0, f"max_speed{unit}_rpm"], rel=1e-9
        )
    still = trace["speed_kmh"] == 0.0
    assert still.any() and np.all(trace.loc[still, "unit2_speed_rpm"] == 0.0)
    assert np.abs(trace.loc[~still, "unit1_speed_rpm"]).min() > 0.0
