"""Architectures in the design space: the general sizing norms (sizing/general.py) against the
paper's Eqs. (3)-(11) and against a brute-force look at the envelope's corners; decoding every
architecture inside them; study files naming architectures and families."""

from __future__ import annotations

import numpy as np
import pytest

from pstopt.catalog import load_catalog
from pstopt.kinematics import on_planetary, unit_speed_coefficients
from pstopt.sizing import general, intervals
from pstopt.sizing.loads import gear_torques, load_scenarios
from pstopt.units import RPM_TO_RADPS

CAT = load_catalog()
VEHICLE = CAT.vehicle("paper-10t")
TORQUES = gear_torques(load_scenarios(VEHICLE))
ARCHS = [n for n in CAT.names("architectures") if CAT.architecture(n).layouts]  # with units
UNITS = CAT.units
D = UNITS["displacement_cc"].to_numpy(float) * 1e-6 / (2 * np.pi)  # [m^3/rad]
NMAX = UNITS["max_speed_rpm"].to_numpy(float) * RPM_TO_RADPS  # [rad/s]


def _random_designs(rng, n, arch):
    """Random ratios, gears, engine speeds and unit pairs (not inside the norms)."""
    k1, k2 = rng.integers(0, len(D), n), rng.integers(0, len(D), n)
    ratios = {
        "planetary_ratio": rng.uniform(0.15, 6.0, n),
        "planetary_ratio_2": rng.uniform(0.15, 6.0, n),
        "split_ratio_1": rng.uniform(0.3, 5.0, n),
        "split_ratio_2": rng.uniform(0.3, 5.0, n),
    }
    gears = (rng.uniform(8, 60, n) * 4.25, rng.uniform(1.5, 15, n) * 4.25)
    w_e = rng.uniform(1500, 2400, n) * RPM_TO_RADPS
    return k1, k2, {k: ratios[k] for k in arch.ratio_variables}, gears, w_e


def _brute_force(arch, k1, k2, ratios, gears, w_e):
    """Each norm's excess from the unit speeds and torques at the envelope's corners, from
    pstopt.kinematics directly (no factorisation into shaft and link)."""
    eff, r = VEHICLE.efficiency, VEHICLE.rolling_radius_m
    t_rated = VEHICLE.rated_power_w / VEHICLE.rated_speed_radps
    tops, wheel = (VEHICLE.shift_speed_mps, VEHICLE.max_speed_mps), (TORQUES.low, TORQUES.high)
    d, nmax = (D[k1], D[k2]), (NMAX[k1], NMAX[k2])
    out = {}
    for g in range(2):
        layout = arch.layout(g)
        a1, b1, a2, b2 = np.broadcast_arrays(*unit_speed_coefficients(layout, ratios), w_e)[:4]
        a, b = (a1, a2), (b1, b2)
        m = np.stack([np.stack([a1, a2], -1), np.stack([b1, b2], -1)], -2)  # (n, 2, 2)
        t_out = wheel[g] / (gears[g] * eff.gearbox * eff.axle)
        t_wheel = np.linalg.solve(m, np.stack([0 * t_out, -t_out], -1)[..., None])[..., 0]
        t_engine = np.linalg.solve(m, np.stack([t_rated + 0 * t_out, 0 * t_out], -1)[..., None])[
            ..., 0
        ]
        for u in range(2):
            corners = [a[u] * w_e, a[u] * w_e + b[u] * tops[g] * gears[g] / r]
            speed = np.max(np.abs(corners), axis=0)
            eta = general.unit_efficiency(VEHICLE, layout, u)
            turns = np.abs(a[u]) > 1e-9 * np.abs(b[u])
            cap = VEHICLE.max_dp_pa * d[u]
            out[f"unit{u + 1} speed, gear {g + 1}"] = speed / nmax[u] - 1
            out[f"unit{u + 1} torque (Table 2), gear {g + 1}"] = (
                np.abs(t_wheel[:, u]) / (cap * eta) - 1
            )
            out[f"unit{u + 1} torque (rated engine), gear {g + 1}"] = (
                np.where(turns, np.abs(t_engine[:, u]), 0.0) * eta / cap - 1
            )
    return out


@pytest.mark.parametrize("name", ARCHS)
def test_norms_are_the_envelope_corners(name):
    arch = CAT.architecture(name)
    k1, k2, ratios, gears, w_e = _random_designs(np.random.default_rng(7), 500, arch)
    got = general.check(
        arch, VEHICLE, TORQUES, ratios, gears, w_e, (D[k1], D[k2]), (NMAX[k1], NMAX[k2])
    )
    want = _brute_force(arch, k1, k2, ratios, gears, w_e)
    assert set(got) == set(want)
    for key in want:
        np.testing.assert_allclose(got[key], want[key], rtol=1e-9, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("name", [a for a in ARCHS if CAT.architecture(a).is_split])
def test_split_ratio_bounds_are_where_the_norms_bind(name):
    """A split ratio at the bound an interval names meets that norm with equality; 2 % beyond
    the bound breaks it (speed above its lower/upper bound, torque the other way)."""
    arch = CAT.architecture(name)
    k1, k2, ratios, gears, w_e = _random_designs(np.random.default_rng(3), 300, arch)
    planetary = {k: v for k, v in ratios.items() if k.startswith("planetary")}
    bounds = general.split_ratio_bounds(
        arch, VEHICLE, TORQUES, planetary, gears, w_e, (D[k1], D[k2]), (NMAX[k1], NMAX[k2])
    )
    assert set(bounds) == {k for k in ratios if k.startswith("split")}
    for ratio, (lows, highs) in bounds.items():
        for side, entries, beyond in (("low", lows, 0.98), ("high", highs, 1.02)):
            for value, rule in entries:
                ok = np.isfinite(value) & (value > 0)
                at = {**ratios, ratio: np.where(ok, value, 1.0)}
                out = {**ratios, ratio: np.where(ok, value * beyond, 1.0)}
                unit, gear = rule.split("(Unit ")[1].rstrip(")").split(", gear ")
                kind = (
                    "speed"
                    if rule.startswith("speed")
                    else "torque (Table 2)"
                    if "Table 2" in rule
                    else "torque (rated engine)"
                )
                key = f"unit{unit} {kind}, gear {gear}"
                e_at = general.check(
                    arch, VEHICLE, TORQUES, at, gears, w_e, (D[k1], D[k2]), (NMAX[k1], NMAX[k2])
                )[key]
                e_out = general.check(
                    arch, VEHICLE, TORQUES, out, gears, w_e, (D[k1], D[k2]), (NMAX[k1], NMAX[k2])
                )[key]
                np.testing.assert_allclose(e_at[ok], 0.0, atol=1e-9, err_msg=rule)
                assert (e_out[ok] > 0).all(), rule


# --- the paper's layouts: Eqs. (3)-(11) -----------------------------------------------------


def test_pst_oc_paper_split_ratios_are_eqs_8_to_11():
    arch = CAT.architecture("pst-oc-paper")
    rng = np.random.default_rng(1)
    n = 2000
    k1, k2 = rng.integers(0, len(D), n), rng.integers(0, len(D), n)
    i_o = np.where(rng.random(n) < 0.5, rng.uniform(0.15, 0.8, n), rng.uniform(1.3, 6.0, n))
    low, high = rng.uniform(8, 60, n) * 4.25, rng.uniform(1.5, 15, n) * 4.25
    w_e = rng.uniform(1500, 2400, n) * RPM_TO_RADPS
    b = general.split_ratio_bounds(
        arch,
        VEHICLE,
        TORQUES,
        {"planetary_ratio": i_o},
        (low, high),
        w_e,
        (D[k1], D[k2]),
        (NMAX[k1], NMAX[k2]),
    )
    lows1, highs1 = ({rule: v for v, rule in side} for side in b["split_ratio_1"])
    lows2, highs2 = ({rule: v for v, rule in side} for side in b["split_ratio_2"])
    eq10, eq11 = intervals.pst_split_ratio_1_interval(
        VEHICLE, D[k1], NMAX[k1], i_o, engine_speed=w_e
    )
    rev = intervals.pst_split_ratio_1_min_reversed(
        VEHICLE, NMAX[k1], i_o, low, high, engine_speed=w_e
    )
    eq9, eq8 = intervals.pst_split_ratio_2_interval(VEHICLE, TORQUES, D[k2], NMAX[k2], low, high)
    # Unit 1 (ring / i1): speed at standstill is Eq. (10), at the top speeds the reversed ring;
    # the rated engine torque is Eq. (11); no Table 2 load reaches the ring (T_E = 0).
    np.testing.assert_allclose(
        np.maximum(lows1["speed norm (Unit 1, gear 1)"], lows1["speed norm (Unit 1, gear 2)"]),
        np.maximum(eq10, rev),
        rtol=1e-12,
    )
    np.testing.assert_allclose(
        highs1["torque norm, rated engine torque (Unit 1, gear 1)"], eq11, rtol=1e-12
    )
    assert np.isinf(highs1["torque norm, Table 2 load (Unit 1, gear 1)"]).all()
    # Unit 2 (output * i2): Eq. (8) over both gears, Eq. (9) with M_III low and M_I high
    np.testing.assert_allclose(
        np.minimum(highs2["speed norm (Unit 2, gear 1)"], highs2["speed norm (Unit 2, gear 2)"]),
        eq8,
        rtol=1e-12,
    )
    np.testing.assert_allclose(
        np.maximum(
            lows2["torque norm, Table 2 load (Unit 2, gear 1)"],
            lows2["torque norm, Table 2 load (Unit 2, gear 2)"],
        ),
        eq9,
        rtol=1e-12,
    )
    # Unit 2 turns with the output only: the rated engine torque does not load it
    assert (lows2["torque norm, rated engine torque (Unit 2, gear 1)"] == 0).all()
    lo1, hi1 = general.interval(b["split_ratio_1"])
    lo2, hi2 = general.interval(b["split_ratio_2"])
    np.testing.assert_allclose(lo1, np.maximum(eq10, rev), rtol=1e-12)
    np.testing.assert_allclose(hi1, eq11, rtol=1e-12)
    np.testing.assert_allclose(hi2, eq8, rtol=1e-12)
    np.testing.assert_allclose(lo2, eq9, rtol=1e-12)


def test_hst_is_eqs_3_to_5():
    arch = CAT.architecture("hst")
    b = general.direct_bounds(arch, VEHICLE, TORQUES, (D, D), (NMAX, NMAX))
    ref = intervals.unit2_gear_bounds(
        VEHICLE, TORQUES, D, NMAX, efficiency=intervals.hst_unit2_efficiency(VEHICLE.efficiency)
    )
    (lo1,), (lo2,) = ([v for v, _ in side] for side in b.gear_lows)
    (hi1,), (hi2,) = ([v for v, _ in side] for side in b.gear_highs)
    np.testing.assert_allclose(lo1, ref.low_min, rtol=1e-12)
    np.testing.assert_allclose(lo2, ref.high_min, rtol=1e-12)
    np.testing.assert_allclose(hi1, ref.low_max, rtol=1e-12)
    np.testing.assert_allclose(hi2, ref.high_max, rtol=1e-12)
    (d1, _), (_, _) = b.min_displacement[0][0], b.min_displacement[0][1]
    assert not b.min_displacement[1]
    np.testing.assert_allclose(d1, intervals.hst_unit1_min_displacement(VEHICLE), rtol=1e-12)
    np.testing.assert_allclose(b.engine_speed_caps[0][0], NMAX, rtol=1e-12)


def test_paper_mechanical_point_is_eq_7():
    arch = CAT.architecture("pst-oc-paper")
    i_o = np.array([0.4, 0.66, 2.5])
    low, high = np.array([85.0, 90, 70]), np.array([17.0, 20, 12])
    w_e = VEHICLE.rated_speed_radps
    v = general.mechanical_points(arch, VEHICLE, {"planetary_ratio": i_o}, (low, high), w_e)
    # Eq. (7) inverted: i <= (1 + i_o) n_E r / v, with equality at the mechanical point
    np.testing.assert_allclose(
        v[:, 0, 0], (1 + i_o) * w_e * VEHICLE.rolling_radius_m / low, rtol=1e-12
    )
    np.testing.assert_allclose(
        v[:, 1, 0], (1 + i_o) * w_e * VEHICLE.rolling_radius_m / high, rtol=1e-12
    )
    assert np.isnan(v[..., 1]).all()  # Unit 2 on the output stops only at standstill


# --- decoding every architecture inside the norms ---------------------------------------------

STUDY = """
name = "arch-test"
vehicle = "paper-10t"
engine = "jd-4045-90kw"
architectures = {archs}
objectives = ["engine_energy", "cost"]
constraints = {constraints}

[cycles]
paper-120s = 1.0

[variables]
gear_ratio_1 = [8.0, 60.0]
gear_ratio_2 = [1.5, 15.0]
engine_speed_rpm = [1800.0, 2200.0]
planetary_ratio = [0.2, 6.0]
split_ratio_1 = [0.3, 5.0]
split_ratio_2 = [0.3, 5.0]
"""


def _spec(archs, constraints=("norms", "simulation")):
    from pstopt.studies.study import parse_study

    return parse_study(
        STUDY.format(
            archs=list(archs).__repr__().replace("'", '"'),
            constraints=list(constraints).__repr__().replace("'", '"'),
        ),
        "arch-test.toml",
    )


@pytest.fixture(scope="module")
def space():
    from pstopt.studies.space import Space

    return Space.build(
        _spec(["hst", "output-coupled", "input-coupled", "multi-mode", "compound"]), CAT
    )


def _decoded(space, arch, n, seed):
    from pstopt.sizing.decode import decode

    rng = np.random.default_rng(seed)
    coords = {
        p.name: (rng.integers(0, len(p.choices), n) if p.kind == "choice" else rng.random(n))
        for p in space.params(arch)
    }
    return decode(space, arch, coords)


@pytest.mark.parametrize("name", ARCHS)
def test_every_decoded_design_meets_every_general_norm(space, name):
    arch = CAT.architecture(name)
    designs = _decoded(space, name, 192, seed=11)
    ok = designs["norm_violation"].to_numpy() <= 0
    assert ok.mean() > 0.8, designs.loc[~ok, "norm_reason"].head(3).tolist()
    d = designs[ok]
    ids = {u: k for k, u in enumerate(UNITS.index)}
    k1, k2 = d["unit1"].map(ids).to_numpy(), d["unit2"].map(ids).to_numpy()
    gears = tuple(d[f"gear_ratio_{g}"].to_numpy() * d["axle_ratio"].to_numpy() for g in (1, 2))
    assert (gears[1] <= gears[0]).all()
    w_e = d["engine_speed_rpm"].to_numpy() * RPM_TO_RADPS
    ratios = {k: d[k].to_numpy(float) for k in arch.ratio_variables}
    excess = general.check(
        arch, VEHICLE, TORQUES, ratios, gears, w_e, (D[k1], D[k2]), (NMAX[k1], NMAX[k2])
    )
    for key, value in excess.items():
        assert (value <= 1e-9).all(), (key, value.max())
    for col in ("planetary_ratio", "planetary_ratio_2"):  # buildable tooth sets
        if col in arch.ratio_variables:
            for topology, group in d.groupby("topology"):
                table = space.teeth[topology].planetary_ratio
                assert np.isin(group[col].to_numpy(), table).all()
    for col, (s, p, r) in TEETH.items():  # each planetary's teeth give its i_o
        if col in arch.ratio_variables:
            sun, ring = d[s].to_numpy(), d[r].to_numpy()
            built = np.where(d["topology"] == "sun-on-s", ring / sun, sun / ring)
            np.testing.assert_allclose(built, d[col], rtol=1e-12)
        else:  # no such planetary: no teeth (all designs)
            assert designs[[s, p, r]].isna().all().all(), (name, col)
    for col in ("planetary_ratio", "planetary_ratio_2", "split_ratio_1", "split_ratio_2"):
        assert d[col].isna().all() == (col not in arch.ratio_variables)
    assert (d["family"] == arch.family).all() and (d["architecture"] == name).all()


#: The tooth columns of each planetary ratio (sun, planet, ring), written out.
TEETH = {
    "planetary_ratio": ("sun_teeth", "planet_teeth", "ring_teeth"),
    "planetary_ratio_2": ("sun_teeth_2", "planet_teeth_2", "ring_teeth_2"),
}


def _buildable(sun, planet, ring, rules):
    """Whether each tooth set meets catalog/data/planetary.toml's rules, written out here from
    sizing/planetary.py's text: teeth of at least min_teeth, coaxial z_R = z_S + 2 z_P up to
    max_ring_teeth, z_R / z_S within [min_ratio, max_ratio], and some planet count N with
    (z_S + z_R) / N whole and neighbouring planets clear, (z_S + z_P) sin(pi / N) > z_P +
    tip_clearance_teeth."""
    sun, planet, ring = (np.asarray(a, float) for a in (sun, planet, ring))
    whole = (sun == np.round(sun)) & (planet == np.round(planet)) & (ring == np.round(ring))
    ok = (
        whole
        & (np.minimum(sun, planet) >= rules["min_teeth"])
        & (ring == sun + 2 * planet)
        & (ring <= rules["max_ring_teeth"])
        & (ring / sun >= rules["min_ratio"])
        & (ring / sun <= rules["max_ratio"])
    )
    some_n = np.zeros(len(sun), bool)
    for n in rules["planet_counts"]:
        some_n |= ((sun + ring) % n == 0) & (
            (sun + planet) * np.sin(np.pi / n) > planet + rules["tip_clearance_teeth"]
        )
    return ok & some_n


def test_the_compound_second_planetary_has_its_own_buildable_teeth(space):
    """cpd-two-ring: each planetary's tooth set meets the planetary rules, and gives that
    planetary's i_o exactly by the definition of sizing/planetary.py (z_R / z_S with the sun on
    the S shaft, z_S / z_R with the ring there); the second's are not the first's; the
    teeth of a stored i_o (``teeth_of_ratio``, for stores without the columns) are those
    decoded."""
    from pstopt.sizing.planetary import tooth_sets
    from pstopt.sizing.teeth import teeth_of_ratio

    d = _decoded(space, "cpd-two-ring", 96, seed=23)
    d = d[d["norm_violation"] <= 0]
    assert len(d) > 60
    rules = CAT.planetary_rules
    allowed = set(zip(*(tooth_sets(rules).sun, tooth_sets(rules).planet, tooth_sets(rules).ring)))
    sun_on_s = (d["topology"] == "sun-on-s").to_numpy()
    assert 0 < sun_on_s.sum() < len(d)  # both topologies, both definitions of i_o
    for col, (s, p, r) in TEETH.items():
        z = d[[s, p, r]].to_numpy(float)
        assert np.isfinite(z).all(), col
        assert _buildable(*z.T, rules).all(), col
        assert all(tuple(t) in allowed for t in z.astype(int)), col
        built = np.where(sun_on_s, z[:, 2] / z[:, 0], z[:, 0] / z[:, 2])
        np.testing.assert_array_equal(built, d[col].to_numpy())  # exactly, not within tol
        np.testing.assert_array_less(0.2 * (1 - 1e-12), d[col].to_numpy())  # study bounds
        np.testing.assert_array_less(d[col].to_numpy(), 6.0 * (1 + 1e-12))
        again = teeth_of_ratio(space.teeth, d["topology"], d[col], col)
        for c in (s, p, r):
            np.testing.assert_array_equal(again[c], d[c].to_numpy())
    assert (d["planetary_ratio_2"] != d["planetary_ratio"]).mean() > 0.5
    assert (d["sun_teeth_2"] != d["sun_teeth"]).mean() > 0.5


# --- study files ----------------------------------------------------------------------------------


def test_study_families_expand_to_catalogue_names():
    spec = _spec(["hst", "output-coupled", "pst-oc-paper", "compound"])
    oc = [n for n in ARCHS if CAT.architecture(n).family == "output-coupled"]
    assert spec.architectures == ("hst", *oc, "cpd-two-ring")  # file order, no repeats
    every = _spec(["hst", "output-coupled", "input-coupled", "multi-mode", "compound"])
    assert sorted(every.architectures) == sorted(ARCHS)
    # the compound's second planetary takes planetary_ratio's bounds unless given
    v = every.variables["planetary_ratio_2"]
    assert (v.low, v.high) == (0.2, 6.0)


def test_bundled_studies_name_catalogue_architectures():
    from pstopt.studies.study import load_study

    assert load_study("paper-wheel-loader").architectures == ("hst", "pst-oc-paper")
    assert load_study("small-pst").architectures == ("pst-oc-paper",)
    assert sorted(load_study("architectures").architectures) == sorted(ARCHS)


@pytest.mark.parametrize(
    "bad, hint",
    [
        ("pst", "the paper's PST is pst-oc-paper"),
        ("output-coupledd", "families: hst, output-coupled"),
        ("tc-powershift", "no hydraulic units to size"),
        ("torque-converter", "no hydraulic units to size"),
    ],
)
def test_bad_architecture_name_is_a_one_line_error(bad, hint):
    from pstopt.errors import InputError

    with pytest.raises(InputError) as err:
        _spec(["hst", bad])
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith("arch-test.toml:5: architectures: ")
    assert hint in message and f"(found '{bad}')" in message


def test_paper_architectures_decode_as_before(space):
    """hst and pst-oc-paper keep the paper's decoders: the same designs as the general
    decoder would not give (its look-ahead is on a grid), so the paper's study is unchanged;
    their params are today's."""
    assert [p.name for p in space.params("hst")] == [
        "unit1",
        "unit2",
        "x_engine_speed_rpm",
        "x_gear_ratio_1",
        "x_gear_ratio_2",
    ]
    assert [p.name for p in space.params("pst-oc-paper")] == [
        "unit1",
        "unit2",
        "x_engine_speed_rpm",
        "x_gear_ratio_1",
        "x_gear_ratio_2",
        "topology",
        "x_planetary_ratio",
        "x_split_ratio_1",
        "x_split_ratio_2",
    ]
    assert [p.name for p in space.params("cpd-two-ring")][-4:] == [
        "x_planetary_ratio",
        "x_planetary_ratio_2",
        "x_split_ratio_1",
        "x_split_ratio_2",
    ]
    assert "x_planetary_ratio_2" not in {p.name for p in space.params("mm-hst-oc")}


@pytest.mark.parametrize("name", ["pst-ic-carrier-engine", "mm-hst-oc", "cpd-two-ring"])
def test_design_batch_of_every_architecture_simulates(space, name):
    """Decoded designs of the general architectures go through batch_from_table and the
    quasi-static engine: the batch carries each design's architecture and ratios."""
    from pstopt.simulate.batch import batch_from_table
    from pstopt.studies.scoring import evaluate

    d = _decoded(space, name, 12, seed=5)
    d = d[d["norm_violation"] <= 0].reset_index(drop=True)
    batch = batch_from_table(d, space, space.architecture)
    assert batch.architecture == (name,) * len(d)
    for col in CAT.architecture(name).ratio_variables:
        np.testing.assert_array_equal(getattr(batch, col), d[col].to_numpy())
    out = evaluate(space, d)
    assert out["simulated"].all() and np.isfinite(out["engine_energy_kj"]).all()
    assert (out["family"] == CAT.architecture(name).family).all()


# --- the compiled norms (general.fits) against the numpy norms, and decoding with each --------


def _norm_inputs(rng, arch, m, k):
    """m random designs (units, gears, engine speeds, some at the edges: no gear, an infinite
    one) and k candidate planetary ratios (tooth-table values and 1.0)."""
    from pstopt.sizing.teeth import tooth_table

    k1, k2 = rng.integers(0, len(D), m), rng.integers(0, len(D), m)
    disp, nmax = np.stack([D[k1], D[k2]], 1), np.stack([NMAX[k1], NMAX[k2]], 1)
    w_e = rng.uniform(1500, 2400, m) * RPM_TO_RADPS
    gears = np.stack([rng.uniform(8, 60, m), rng.uniform(1.5, 15, m)], 1) * 4.25
    gears[:3, 0], gears[3:6, 1] = 0.0, np.inf
    table = np.r_[
        tooth_table(CAT.planetary_rules, "sun-on-s").planetary_ratio,
        tooth_table(CAT.planetary_rules, "ring-on-s").planetary_ratio,
        1.0,
    ]
    cands = {
        p: rng.choice(table, k)
        for p in ("planetary_ratio", "planetary_ratio_2")
        if p in arch.ratio_variables
    }
    return disp, nmax, w_e, gears, cands


@pytest.mark.parametrize("name", ARCHS)
def test_compiled_split_intervals_are_the_numpy_ones_bit_for_bit(name):
    """general.split_intervals (the compiled terms general.fits tests) gives every split
    ratio's max-of-lows and min-of-highs of split_ratio_bounds exactly, per design and
    candidate, with designs at the edges (a gear of 0 or infinity: NaN and infinite terms)."""
    arch = CAT.architecture(name)
    rng = np.random.default_rng(17)
    m, k = 120, 25
    disp, nmax, w_e, gears, cands = _norm_inputs(rng, arch, m, k)
    norms = general.split_norms(arch, VEHICLE, TORQUES)
    coef = general.coefficient_table(norms, cands)
    coef = np.broadcast_to(coef, (1, k) + coef.shape[-2:])
    got = general.split_intervals(
        norms, coef, np.zeros(m, int), np.arange(m), gears, disp, nmax, w_e
    )
    with np.errstate(all="ignore"):
        bounds = general.split_ratio_bounds(
            arch,
            VEHICLE,
            TORQUES,
            {p: v[None, :] for p, v in cands.items()},
            (gears[:, :1], gears[:, 1:]),
            w_e[:, None],
            (disp[:, :1], disp[:, 1:]),
            (nmax[:, :1], nmax[:, 1:]),
        )
        for j, ratio in enumerate(general.SPLIT_RATIOS):
            if ratio not in bounds:
                assert np.isnan(got[:, :, j]).all()
                continue
            lo, hi = (np.broadcast_to(x, (m, k)) for x in general.interval(bounds[ratio]))
            nan = np.isnan(lo) | np.isnan(hi)
            assert not nan.all()
            for ref, x in ((lo, got[:, :, j, 0]), (hi, got[:, :, j, 1])):
                assert (np.isnan(x) == nan).all()
                assert (
                    np.where(nan, 0.0, ref).view(np.int64) == np.where(nan, 0.0, x).view(np.int64)
                ).all()


@pytest.mark.parametrize("name", ARCHS)
@pytest.mark.parametrize(
    "mechanical_point, bounds_at", [(False, "ends"), (False, "tie"), (True, "ends")]
)
def test_compiled_fits_are_the_numpy_norms(name, mechanical_point, bounds_at):
    """general.fits answers, per design and candidate, what the decoder's numpy check asks
    (every split ratio's interval within the study's bounds, Eq. 7's mechanical points), with
    the study's bounds set at interval ends that occur ("ends") or a lower bound at exactly
    an upper end times (1 + 1e-12) ("tie": the test's equality decides); with ``first``,
    whether some candidate fits."""
    arch = CAT.architecture(name)
    rng = np.random.default_rng(5)
    m, k = 150, 30
    disp, nmax, w_e, gears, cands = _norm_inputs(rng, arch, m, k)
    norms = general.split_norms(arch, VEHICLE, TORQUES)
    ratios = {p: v[None, :] for p, v in cands.items()}
    gear_pair = (gears[:, :1], gears[:, 1:])
    with np.errstate(all="ignore"):
        bounds = general.split_ratio_bounds(
            arch,
            VEHICLE,
            TORQUES,
            ratios,
            gear_pair,
            w_e[:, None],
            (disp[:, :1], disp[:, 1:]),
            (nmax[:, :1], nmax[:, 1:]),
        )
        low, high, ref = [0.3, 0.3], [5.0, 3.0], np.ones((m, k), bool)
        for j, ratio in enumerate(general.SPLIT_RATIOS):
            if ratio not in bounds:
                continue
            lo, hi = general.interval(bounds[ratio])
            finite = np.isfinite(lo) & np.isfinite(hi) & (lo <= hi)
            if finite.any() and bounds_at == "ends":  # study bounds exactly at interval ends
                low[j] = float(np.median(lo[finite]))
                high[j] = float(np.median(hi[finite]))
            elif finite.any():  # max(lo, low) == hi (1 + 1e-12)
                at = np.flatnonzero(finite.ravel())[finite.sum() // 2]
                low[j], high[j] = float(hi.ravel()[at] * (1 + 1e-12)), np.inf
                assert (np.maximum(lo, low[j]) == hi * (1 + 1e-12)).any()
            ref &= np.maximum(lo, low[j]) <= np.minimum(hi, high[j]) * (1 + 1e-12)
        if mechanical_point:
            points = general.mechanical_points(arch, VEHICLE, ratios, gear_pair, w_e[:, None])
            for g, top in enumerate(general.gear_top_speeds(VEHICLE, 2)):
                layout = arch.layout(g)
                for u, link in enumerate((layout.unit1, layout.unit2)):
                    if on_planetary(link):
                        v = points[..., g, u]
                        ref &= np.isnan(v) | (v >= top * (1 - 0.01))
    coef = general.coefficient_table(norms, cands)
    coef = np.ascontiguousarray(np.broadcast_to(coef, (1, k) + coef.shape[-2:]))
    args = (
        norms,
        coef,
        np.zeros(m, int),
        np.arange(m),
        gears,
        np.ones(m, bool),
        disp,
        nmax,
        w_e,
        low,
        high,
    )
    opts = dict(mechanical_point=mechanical_point, tolerance=0.01)
    got = general.fits(*args, **opts)
    if arch.is_split and not mechanical_point:  # (with it some layouts never pass)
        assert 0 < ref.sum() < ref.size  # both answers occur
    assert (got == ref).all()
    assert (general.fits(*args, **opts, first=True) == ref.any(1)).all()
    need = rng.random(m) < 0.5
    assert (
        general.fits(*args[:5], need, *args[6:], **opts, first=True) == (ref.any(1) & need)
    ).all()


def test_shaft_tables_give_the_solved_coefficients():
    """A space's ShaftTables row for a value, grown value by value over calls (repeats,
    new values, in any order), is coefficient_table of that value with the candidates."""
    from pstopt.sizing.shafts import ShaftTables
    from pstopt.sizing.teeth import tooth_table

    arch = CAT.architecture("cpd-two-ring")
    norms = general.split_norms(arch, VEHICLE, TORQUES)
    rng = np.random.default_rng(2)
    table = tooth_table(CAT.planetary_rules, "ring-on-s").planetary_ratio
    second = table[::97]
    tables = ShaftTables()
    for size in (5, 40, 3, 200):
        values = rng.choice(table, size)
        coef, row = tables.rows(
            arch.name, norms, {"planetary_ratio_2": second}, "planetary_ratio", values
        )
        want = general.coefficient_table(
            norms, {"planetary_ratio": values[:, None], "planetary_ratio_2": second[None, :]}
        )
        assert coef.shape[1:] == want.shape[1:] and len(np.unique(row)) == len(np.unique(values))
        assert (coef[row].view(np.int64) == want.view(np.int64)).all()
    one, row = tables.rows(
        arch.name, norms, {"planetary_ratio": second, "planetary_ratio_2": second[::-1]}
    )
    want = general.coefficient_table(
        norms, {"planetary_ratio": second, "planetary_ratio_2": second[::-1]}
    )
    assert one.shape == (1,) + want.shape and (one[0].view(np.int64) == want.view(np.int64)).all()


def _identical(a, b):
    """Two decoded tables equal bit for bit: columns, dtypes, every value (floats by their
    bits, NaN included), strings and objects equal."""
    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    for col in a.columns:
        x, y = a[col].to_numpy(), b[col].to_numpy()
        assert x.dtype == y.dtype, col
        if x.dtype.kind == "f":
            assert (x.view(np.int64) == y.view(np.int64)).all(), col
        else:
            assert (x == y).all(), col


@pytest.fixture(scope="module")
def study_spaces():
    from pstopt.studies.space import Space
    from pstopt.studies.study import load_study

    return {
        name: Space.build(load_study(name), CAT)
        for name in ("architectures", "paper-wheel-loader", "small-pst")
    }


@pytest.mark.parametrize(
    "study, name",
    [
        *[
            ("architectures", a)
            for a in (
                "hst",
                "pst-oc-carrier-out",
                "pst-oc-carrier-unit",
                "pst-oc-paper",
                "pst-ic-carrier-engine",
                "pst-ic-carrier-out",
                "pst-ic-carrier-unit",
                "mm-hst-oc",
                "cpd-two-ring",
            )
        ],
        ("paper-wheel-loader", "hst"),
        ("paper-wheel-loader", "pst-oc-paper"),
        ("small-pst", "pst-oc-paper"),
    ],
)
def test_compiled_decoding_gives_the_numpy_designs_bit_for_bit(study_spaces, study, name):
    """decode with the compiled norms (the default) gives the numpy reference's designs, every
    column of every row bit for bit (ratios, teeth of both planetaries, norm_violation,
    norm_reason, binds), on 1000 random positions per architecture of the bundled studies;
    decoded again on the tables the first call filled, the same."""
    from pstopt.sizing.decode import decode

    space = study_spaces[study]
    assert name in space.spec.architectures
    rng = np.random.default_rng(2024)
    n = 1000
    coords = {
        p.name: (rng.integers(0, len(p.choices), n) if p.kind == "choice" else rng.random(n))
        for p in space.params(name)
    }
    for p in space.params(name):  # positions at the ends of their ranges too
        if p.kind != "choice":
            coords[p.name][rng.random(n) < 0.05] = rng.choice([0.0, 1.0])
    ref = decode(space, name, coords, backend="numpy")
    _identical(ref, decode(space, name, coords))
    _identical(ref, decode(space, name, coords))
    assert (ref["norm_violation"] <= 0).mean() > 0.5


@pytest.mark.parametrize(
    "constraints", [("norms", "simulation", "mechanical_point"), ("simulation",)]
)
def test_compiled_decoding_with_other_constraints_gives_the_numpy_designs(constraints):
    """The same with Eq. (7)'s mechanical points as a constraint and without the norms (and
    with a free engine speed): every general architecture, 300 designs each."""
    from pstopt.sizing.decode import decode
    from pstopt.studies.space import Space

    names = ["pst-oc-carrier-unit", "pst-ic-carrier-engine", "mm-hst-oc", "cpd-two-ring"]
    space = Space.build(_spec(names, constraints), CAT)
    for k, name in enumerate(names):
        rng = np.random.default_rng(k)
        coords = {
            p.name: (
                rng.integers(0, len(p.choices), 300) if p.kind == "choice" else rng.random(300)
            )
            for p in space.params(name)
        }
        _identical(decode(space, name, coords, backend="numpy"), decode(space, name, coords))


def test_pick_is_the_running_count_rule():
    """space._pick (compiled running count) picks, per row, the index numpy's
    ``argmax(cumsum(feasible) > floor(u count))`` picks: positions at and beyond both ends,
    NaN, rows without a True, one-column and empty tables."""
    from pstopt.sizing.decode import _pick

    rng = np.random.default_rng(9)
    for _ in range(200):
        n, m = int(rng.integers(0, 30)), int(rng.integers(1, 50))
        feasible = rng.random((n, m)) < rng.random()
        u = rng.random(n)
        u[rng.random(n) < 0.15] = np.nan
        u[rng.random(n) < 0.15] = rng.choice([0.0, 1.0, -2.0, 3.0, np.inf, -np.inf])
        count = feasible.sum(-1)
        target = np.minimum(np.floor(np.clip(u, 0, 1) * count), np.maximum(count - 1, 0))
        want = np.argmax(np.cumsum(feasible, -1) > target[..., None], -1)
        k, some = _pick(u, feasible)
        assert k.dtype == want.dtype and (k == want).all() and (some == (count > 0)).all()


def test_bench_decode_line_runs():
    """A smoke test: ``pstopt bench --decode``'s figures (measurements, never asserted) come for
    every architecture of the study; a backend other than numba or numpy is refused."""
    from pstopt.studies.bench import measure_decode
    from pstopt.sizing.decode import decode
    from pstopt.studies.space import Space
    from pstopt.studies.study import load_study

    f = measure_decode("small-pst", n=16, repeats=1)
    assert list(f["architectures"]) == ["pst-oc-paper"]
    assert all(v > 0 for v in f["architectures"]["pst-oc-paper"].values())
    assert f["machine"]["cpu_model"] and f["machine"]["date_utc"]  # beside the figures
    space = Space.build(load_study("small-pst"), CAT)
    coords = {
        p.name: np.zeros(2, int) if p.kind == "choice" else np.full(2, 0.5)
        for p in space.params("pst-oc-paper")
    }
    with pytest.raises(ValueError, match="backend"):
        decode(space, "pst-oc-paper", coords, backend="fortran")
