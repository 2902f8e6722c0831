"""The paper check: every printed value of Tables 2, 3, 5, 6 and Eqs. (5), (7)."""

import pytest
from numpy.testing import assert_allclose

from pstopt.sizing.paper_check import (
    load_printed,
    match,
    paper_check,
    paper_remarks,
    within_last_digit,
)


@pytest.fixture(scope="module")
def entries():
    return paper_check()


@pytest.fixture(scope="module")
def by_item(entries):
    return {e["item"]: e for e in entries}


def test_one_entry_per_printed_value(entries):
    printed = load_printed()
    expected = (
        len(printed["table2"]["wheel_torque_nm"])
        + 16
        + 1
        + 1
        + 8
        + 8
        + len(printed["text_3_3_3"]["max_i1"])
    )
    assert len(entries) == expected == 38
    assert {e["reference"] for e in entries} == {
        "Table 2",
        "Table 3",
        "Eq. (5)",
        "Eq. (7)",
        "Table 5",
        "Table 6",
        "Section 3.3.3 text",
    }
    for e in entries:
        assert set(e) >= {"item", "printed", "computed", "agrees", "note"}
        assert isinstance(e["agrees"], bool) and e["note"]


def test_exactly_these_disagree(entries):
    assert [e["item"] for e in entries if not e["agrees"]] == [
        "Table 2, scenario II: wheel torque [N m]",
        "Table 2, scenario III: wheel torque [N m]",
        "Eq. (5): HST Unit 1 minimum displacement [cc]",
        "Table 6, 55 cc: max i1 [-]",
        "Table 6, 75 cc: max i1 [-]",
        "Table 6, 100 cc: max i1 [-]",
        "Section 3.3.3 text, 42 cc: max i1 [-]",
    ]


def test_every_disagreement_names_a_reading_that_reproduces_it(entries):
    for e in entries:
        if not e["agrees"]:
            assert "reproduces the printed value" in e["note"], e["item"]


def test_causes(by_item):
    assert "a = v / (t r)" in by_item["Table 2, scenario II: wheel torque [N m]"]["note"]
    note = by_item["Table 2, scenario III: wheel torque [N m]"]["note"]
    assert "0.3 rad: 30381 (does not reproduce it)" in note
    eq5 = by_item["Eq. (5): HST Unit 1 minimum displacement [cc]"]
    assert_allclose([eq5["printed"], eq5["computed"]], [63.11, 58.134], atol=1e-3)
    assert "350 bar" in eq5["note"] and "63.117" in eq5["note"]
    assert "350 bar" in by_item["Table 6, 75 cc: max i1 [-]"]["note"]
    assert "8.3235 (does not" in by_item["Table 5, 42 cc: min i2 [-]"]["note"]


def test_truncation_is_recognised(by_item):
    e = by_item["Table 3, 42 cc: min i_low [-]"]
    assert e["agrees"] and e["match"] == "truncated" and "truncated" in e["note"]
    assert by_item["Table 3, 75 cc: max i_high [-]"]["match"] == "rounded"
    assert by_item["Table 2, scenario I: wheel torque [N m]"]["match"] == "tolerance"


def test_printed_values_come_from_the_data_file(by_item):
    printed = load_printed()
    assert by_item["Table 5, 100 cc: min i2 [-]"]["printed_text"] == printed["table5"]["min_i2"][3]
    assert by_item["Eq. (7): planetary ratio i_o [-]"]["printed"] == 0.66


def test_agreement_rule():
    assert within_last_digit(138.67, "138.6") and within_last_digit(138.5, "138.6")
    assert not within_last_digit(138.75, "138.6")
    assert within_last_digit(9.05, "9.0")
    assert match(138.67, "138.6") == "truncated" and match(138.64, "138.6") == "rounded"
    assert match(30445.2, "30446") == "last digit" and match(30381.0, "30446") == ""


def test_remarks_cover_the_typos():
    refs = {r["reference"] for r in paper_remarks()}
    assert {"Eq. (1)", "Table 4", "Table 7", "Eq. (9)", "Eq. (23)"} <= refs
