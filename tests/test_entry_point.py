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
    mixed, _ = simulate_designs([catalog.design(n) for n in names], catalog, "paper-120s",
                                control="best-speed")
    alone_tc, _ = simulate_designs([catalog.design("paper-tc")], catalog, "paper-120s")
    alone_hyd, _ = simulate_designs([catalog.design(n) for n in ("paper-hst", "paper-pst")],
                                    catalog, "paper-120s", control="best-speed")
    assert list(mixed["name"]) == names
    assert list(mixed["control"]) == ["best-speed", "converter", "best-speed"]
    assert mixed.loc[1, "fuel_kg"] == alone_tc.loc[0, "fuel_kg"]
    np.testing.assert_array_equal(mixed.loc[[0, 2], "fuel_kg"].to_numpy(),
                                  alone_hyd["fuel_kg"].to_numpy())
    # the hydraulic designs under best-speed burn less than at their constant speed
    plain, _ = simulate_designs([catalog.design("paper-pst")], catalog, "paper-120s")
    assert mixed.loc[2, "fuel_kg"] < plain.loc[0, "fuel_kg"]


def test_design_knows_it_is_a_converter_machine(catalog):
    assert catalog.design("paper-tc").has_converter
    assert not catalog.design("paper-pst").has_converter


def test_cli_simulate_control_with_converter_machine():
    """Was 'error: paper-tc: unit: unknown unit id (found '')' on a087ea5."""
    out = subprocess.run([sys.executable, "-m", "pstopt.cli", "simulate", "--design", "paper-tc",
                          "--design", "paper-pst", "--control", "paper", "--json"],
                         capture_output=True, text=True, check=True)
    rows = json.loads(out.stdout)
    assert [r["control"] for r in rows] == ["converter", "paper"]
    assert rows[0]["fuel_l"] == pytest.approx(0.3962, abs=5e-5)   # README: paper-tc 0.3962 L
