"""A ruled-out value's reason names the bounds that fail, with their numbers (issue 19)."""

import numpy as np

from pstopt.sizing.decode import STUDY_BOUND, _Placed


def placed(lo, hi, ok):
    by = np.array([STUDY_BOUND], dtype=object)
    return _Placed("gear_ratio_1", "gear_ratio_1 (with a gear_ratio_2)", np.array([lo]),
                   np.array([ok]), np.array([lo]), np.array(["torque norm Eq. (4)"]),
                   np.array([hi]), by, np.array([""], dtype=object))


def test_crossing_bounds_are_named_with_their_numbers():
    text = placed(31.89, 25.18, False).reason(0)
    assert text == ("gear_ratio_1 (with a gear_ratio_2): needs >= 31.89 (torque norm Eq. (4)) "
                    "but <= 25.18 (study bound)")


def test_a_non_empty_interval_is_not_given_as_the_reason():
    # the "needs >= 8 (study bound) but <= 60 (study bound)": 8 <= 60, so the
    # interval is not what fails; the look-ahead in the label's brackets is
    text = placed(8.0, 60.0, False).reason(0)
    assert "needs >=" not in text and "but <=" not in text
    assert "no value from 8 (torque norm Eq. (4)) to 60 (study bound)" in text
    assert "not empty" in text
