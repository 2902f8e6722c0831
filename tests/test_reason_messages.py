"""A ruled-out value's reason names the bounds that fail, with their numbers (issue 19)."""

import numpy as np
import pytest

from pstopt.sizing.decode import STUDY_BOUND, _Placed


def placed(lo, hi, ok):
    by = np.array([STUDY_BOUND], dtype=object)
    return _Placed(
        "gear_ratio_1",
        "gear_ratio_1 (with a gear_ratio_2)",
        np.array([lo]),
        np.array([ok]),
        np.array([lo]),
        np.array(["torque norm Eq. (4)"]),
        np.array([hi]),
        by,
        np.array([""], dtype=object),
    )


def test_crossing_bounds_are_named_with_their_numbers():
    text = placed(31.89, 25.18, False).reason(0)
    assert text == (
        "gear_ratio_1 (with a gear_ratio_2): needs >= 31.89 (torque norm Eq. (4)) "
        "but <= 25.18 (study bound)"
    )


def test_a_non_empty_interval_is_not_given_as_the_reason():
    # the "needs >= 8 (study bound) but <= 60 (study bound)": 8 <= 60, so the
    # interval is not what fails; the look-ahead in the label's brackets is
    text = placed(8.0, 60.0, False).reason(0)
    assert "needs >=" not in text and "but <=" not in text
    assert "no value from 8 (torque norm Eq. (4)) to 60 (study bound)" in text
    assert "not empty" in text


def _unit_reasons(study: str, arch: str, unit_key: str, unit: str) -> str:
    """The decoder's reason for designs of ``arch`` with ``unit`` as ``unit_key``."""
    from pstopt.catalog import load_catalog
    from pstopt.sizing.decode import decode
    from pstopt.studies.space import Space
    from pstopt.studies.study import load_study

    spec = load_study(study)
    space = Space.build(spec, load_catalog(spec.catalog))
    choices = {
        **space.choices[arch],
        "unit1": ("S90-250",),
        "unit2": ("S90-250",),
        unit_key: (unit,),
    }
    coords = {
        p.name: np.zeros(1, int) if p.kind == "choice" else np.full(1, 0.5)
        for p in space.params(arch)
    }
    designs = decode(space, arch, coords, choices=choices)
    return designs["norm_reason"].iloc[0], space


def test_a_unit_below_eq5_names_its_displacement_and_the_norms():
    from pstopt.sizing import intervals
    from pstopt.units import cc_per_rev_to_m3_per_rad

    reason, space = _unit_reasons("paper-wheel-loader", "hst", "unit1", "S90-042")
    need_cc = intervals.hst_unit1_min_displacement(space.vehicle) / cc_per_rev_to_m3_per_rad(1.0)
    assert reason == f"Unit 1 displacement: needs >= {need_cc:.4g} cc (Eq. (5)) but is 42 cc"


def test_a_pst_unit2_that_no_i2_fits_names_the_crossing_bounds():
    from pstopt.sizing import intervals

    reason, space = _unit_reasons("paper-wheel-loader", "pst-oc-paper", "unit2", "S90-042")
    k = list(space.unit_ids).index("S90-042")
    b = intervals.unit2_gear_bounds(
        space.vehicle,
        space.torques,
        space.displacement[k],
        space.max_speed[k],
        efficiency=intervals.pst_unit2_efficiency(space.vehicle.efficiency),
    )
    assert b.low_min > b.low_max  # the low gear's Eqs. (8)-(9) cross
    assert (
        f"Unit 2, ratio to the wheel in the low gear (i2 i_low): needs >= {b.low_min:.4g} "
        f"(torque norm Eq. (9)) but <= {b.low_max:.4g} (speed norm Eq. (8))"
    ) in reason


def test_the_general_decoders_look_ahead_names_the_failing_split_ratio_bound():
    # pst-oc-carrier-out with two S90-042: every gear_ratio_1 in [8, 60] is refused by the
    # look-ahead (no i_o candidate leaves every split ratio an interval); the reason names the
    # nearest point and the split-ratio bounds that cross there, with their numbers
    import dataclasses
    import re

    from pstopt.catalog import load_catalog
    from pstopt.sizing import general
    from pstopt.sizing.decode import decode
    from pstopt.studies.space import Space
    from pstopt.studies.study import load_study
    from pstopt.units import RPM_TO_RADPS

    arch = "pst-oc-carrier-out"
    spec = dataclasses.replace(
        load_study("architectures"),
        architectures=(arch,),
        units=("S90-042", "S90-250"),
        cycles=(("paper-120s", 1.0),),
    )
    space = Space.build(spec, load_catalog(spec.catalog))
    choices = {**space.choices[arch], "unit1": ("S90-042",), "unit2": ("S90-042",)}
    coords = {
        p.name: np.zeros(1, int) if p.kind == "choice" else np.full(1, 0.5)
        for p in space.params(arch)
    }
    for backend in ("numba", "numpy"):
        reason = decode(space, arch, coords, choices=choices, backend=backend)["norm_reason"][0]
        assert reason.startswith("gear_ratio_1 (with a gear_ratio_2"), reason
        assert "though that interval is not empty; nearest at gear_ratio_1 = " in reason
        found = re.search(
            r"nearest at gear_ratio_1 = (\S+), gear_ratio_2 = (\S+), "
            r"planetary_ratio = (\S+): (split_ratio_\d) needs >= (\S+) \((.+)\) "
            r"but <= (\S+) \((.+)\)$",
            reason,
        )
        assert found, reason
        g1, g2, io, ratio, low, low_by, high, high_by = found.groups()
        g1, g2, io, low, high = map(float, (g1, g2, io, low, high))
        assert 8.0 <= g1 <= 60.0 and g2 <= g1 and low > high  # the bounds named do cross
        # the same numbers from the norms at that point (rounded as printed)
        k = list(space.unit_ids).index("S90-042")
        disp, nmax = (space.displacement[[k]],) * 2, (space.max_speed[[k]],) * 2
        bounds = general.split_ratio_bounds(
            space.architecture(arch),
            space.vehicle,
            space.torques,
            {"planetary_ratio": io},
            (g1 * space.vehicle.axle_ratio, g2 * space.vehicle.axle_ratio),
            space.variable("engine_speed_rpm").low * RPM_TO_RADPS,
            disp,
            nmax,
        )[ratio]
        var = space.variable(ratio)
        lows = [(float(np.ravel(v)[0]), rule) for v, rule in bounds[0]] + [(var.low, STUDY_BOUND)]
        highs = [(float(np.ravel(v)[0]), rule) for v, rule in bounds[1]] + [(var.high, STUDY_BOUND)]
        top_low, top_high = max(lows), min(highs)
        assert low_by == top_low[1] and high_by == top_high[1]
        assert low == pytest.approx(top_low[0], rel=2e-3)
        assert high == pytest.approx(top_high[0], rel=2e-3)


def test_designs_a_narrow_planetary_ratio_refuses_decode_without_numpy_warnings(tmp_path):
    """With i_o in [0.5, 0.8] (the default study otherwise) about half of the random PST
    positions have no design (the Search page computes the share); their norms divide by a
    refused gear's zero ratio and meet empty intervals' infinite ends on the way, which numpy
    must not report (``pstopt study run`` printed eight RuntimeWarnings): building the space
    and decoding raise none, and every refused design keeps its reason."""
    import re
    import warnings

    from pstopt.sizing.decode import decode
    from pstopt.studies.bench import random_positions
    from pstopt.studies.space import Space
    from pstopt.studies.study import load_study, study_path

    text = re.sub(
        r"^planetary_ratio\s*=.*$",
        "planetary_ratio = [0.5, 0.8]",
        study_path("paper-wheel-loader").read_text(),
        count=1,
        flags=re.M,
    )
    (tmp_path / "narrow.toml").write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        space = Space.build(load_study(tmp_path / "narrow.toml"))
        coords = random_positions(space, "pst-oc-paper", 2000, np.random.default_rng(0))
        designs = decode(space, "pst-oc-paper", coords)
    refused = designs["norm_violation"] > 0
    assert 0.3 < refused.mean() < 0.7
    assert designs.loc[refused, "norm_reason"].str.len().gt(0).all()
    assert designs.loc[~refused, "norm_reason"].eq("").all()
