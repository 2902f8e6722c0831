"""Numbers printed with the digits their spread needs (reports/report.py, issue 19)."""

import math

from pstopt.reports.report import spread_decimals, spread_format


def test_a_small_spread_gets_the_digits_it_needs():
    # the family table printed fuel as "0.1" for 0.112 and 0.116 kg
    assert spread_format([0.112, 0.116]) == ["0.1120", "0.1160"]
    assert spread_format([0.112, 0.116], spread_digits=1) == ["0.112", "0.116"]
    assert len(set(spread_format([0.1121, 0.1122, 0.1125]))) == 3


def test_a_wide_spread_keeps_the_minimum_decimals():
    # engine energy [kJ] as the table showed it: one decimal, not fewer
    assert spread_format([4380.52, 4329.18, 4512.0], min_decimals=1) == [
        "4380.5",
        "4329.2",
        "4512.0",
    ]
    assert spread_decimals([4380.5, 4329.2]) == 0  # spread 51 kJ: two digits in units


def test_one_value_missing_values_and_zeros():
    assert spread_format([0.0123]) == ["0.012"]
    assert spread_format([0.0, 0.0], min_decimals=1) == ["0.0", "0.0"]
    assert spread_format([1.5, float("nan"), None, 2.5]) == ["1.5", "", "", "2.5"]
    assert spread_decimals([]) == 0 and spread_decimals([math.inf], min_decimals=2) == 2
