"""Property-based tests (hypothesis) of the quasi-static engine and the study decoder.

Random designs (catalogue units, gearbox, axle, i_o, i1, i2 and engine speed within wide bounds,
infeasible ones included) at random operating points (wheel speed, wheel torque including
braking, gear), and random points of the study spaces. Every property is checked against a
quantity computed without the solver's own bookkeeping: the loss model evaluated directly
(:func:`pstopt.simulate.losses.wilson_losses`), the kinematics from the gear ratios and the wheel
speed, the paper's torque relations of the planetary (Eqs. 22-23) with the mesh efficiency taken
in the direction the power actually flows, the cycle's own wheel demand, and the sizing norms of
:mod:`pstopt.sizing.norms` called on the decoded design.
"""

import functools
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, assume, given, note, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.cycles import RoadLoad, wheel_energy_kj
from pstopt.simulate.losses import wilson_losses
from pstopt.simulate.quasistatic import (
    LOSS_NAMES,
    Scenario,
    design_arrays,
    evaluate_points,
    simulate_batch,
)
from pstopt.sizing import norms
from pstopt.sizing.decode import decode
from pstopt.sizing.loads import gear_torques, load_scenarios
from pstopt.sizing.planetary import DEFAULT_RATIO_TOLERANCE, tooth_sets
from pstopt.studies.space import Space
from pstopt.studies.study import load_study
from pstopt.units import KMH_TO_MPS, RPM_TO_RADPS, cc_per_rev_to_m3_per_rad

# The solver evaluates every control mode at every point and selects; at the extreme random
# points some modes have no root and their guarded divisions overflow (the point is flagged).
pytestmark = pytest.mark.filterwarnings(
    "ignore:overflow encountered:RuntimeWarning", "ignore:invalid value encountered:RuntimeWarning"
)

CAT = load_catalog()
VEHICLE = CAT.vehicle("paper-10t")
ENGINE = CAT.engine("jd-4045-90kw")
BASE_SCENARIO = Scenario.build(CAT.cycle("short-loading-40s"), VEHICLE, ENGINE)
UNIT_IDS = tuple(CAT.units.index)

#: Per-point identities hold to rounding; this bounds it relative to the terms' magnitudes.
POINT_RTOL = 1e-9

# --- strategies ----------------------------------------------------------------------------------

ratio = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731


ARCHITECTURES = tuple(
    n for n in CAT.names("architectures") if CAT.architecture(n).layouts
)  # with units
#: Ratio variables' (wide) bounds for random designs. [-]
RATIO_BOUNDS = {
    "planetary_ratio": (0.2, 4.0),
    "planetary_ratio_2": (0.2, 4.0),
    "split_ratio_1": (0.3, 5.0),
    "split_ratio_2": (0.3, 3.0),
}


@st.composite
def designs(draw, max_size=6):
    """Designs of every catalogue architecture over the whole catalogue with ratios in (wide)
    study-like bounds."""
    out = []
    for k in range(draw(st.integers(1, max_size))):
        arch = CAT.architecture(draw(st.sampled_from(ARCHITECTURES)))
        kw = dict(
            name=f"d{k}",
            architecture=arch.name,
            unit1=draw(st.sampled_from(UNIT_IDS)),
            unit2=draw(st.sampled_from(UNIT_IDS)),
            gearbox_ratios=(draw(ratio(8.0, 60.0)), draw(ratio(1.5, 15.0))),
            axle_ratio=draw(ratio(3.0, 6.0)),
            engine_speed_rpm=draw(ratio(1300.0, 2400.0)),
        )
        kw.update(
            {
                v: (draw(ratio(*RATIO_BOUNDS[v])) if v in arch.ratio_variables else None)
                for v in RATIO_BOUNDS
            }
        )
        out.append(replace(CAT.design("paper-pst"), **kw))
    return out


@st.composite
def unit_cube_points(draw, space, arch, max_size=25):
    """Coordinates of ``Space.params(arch)``: choice indices and positions in [0, 1]."""
    n = draw(st.integers(1, max_size))
    coords = {}
    for p in space.params(arch):
        if p.kind == "choice":
            coords[p.name] = np.array(
                draw(st.lists(st.integers(0, len(p.choices) - 1), min_size=n, max_size=n))
            )
        else:
            coords[p.name] = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)))
    return coords


@functools.cache
def study_space(name):
    return Space.build(load_study(name))


@st.composite
def study_designs(draw, max_size=6):
    """Designs decoded from random unit-cube points of the default study's space that meet the
    norms: the region the search explores (infeasible on the cycle or not)."""
    space = study_space("paper-wheel-loader")
    arch = draw(st.sampled_from(space.spec.architectures))
    decoded = decode(space, arch, draw(unit_cube_points(space, arch, max_size=max_size)))
    decoded = decoded[decoded["norm_violation"] <= 0]
    assume(len(decoded) > 0)
    out = []
    for k, row in enumerate(decoded.itertuples()):
        kw = dict(
            name=f"s{k}",
            unit1=row.unit1,
            unit2=row.unit2,
            gearbox_ratios=(row.gear_ratio_1, row.gear_ratio_2),
            axle_ratio=row.axle_ratio,
            engine_speed_rpm=row.engine_speed_rpm,
        )
        if arch != "hst":
            kw.update(
                planetary_ratio=row.planetary_ratio,
                split_ratio_1=row.split_ratio_1,
                split_ratio_2=row.split_ratio_2,
            )
        out.append(
            replace(
                CAT.design("paper-hst" if arch == "hst" else "paper-pst"), architecture=arch, **kw
            )
        )
    return out


#: Free-form designs or designs of the study space.
any_designs = lambda max_size: st.one_of(designs(max_size), study_designs(max_size))  # noqa: E731


#: An operating point: wheel speed [km/h], wheel torque [N m] (negative: braking), gear index.
operating_point = st.tuples(
    ratio(0.05, 45.0),
    st.one_of(ratio(-35000.0, 35000.0), st.just(0.0), ratio(-500.0, 500.0)),
    st.integers(0, 1),
)


def point_scenario(points):
    """A scenario whose 'cycle' is the given operating points (1 s each, all moving)."""
    speed_kmh, torque, gear = (np.array(c, dtype=float) for c in zip(*points))
    n = len(points)
    load = RoadLoad(
        time_s=np.arange(n) + 0.5,
        dt_s=np.ones(n),
        speed_cmd_kmh=speed_kmh,
        wheel_speed_radps=speed_kmh * KMH_TO_MPS / VEHICLE.rolling_radius_m,
        wheel_torque_nm=torque,
        gear_index=gear.astype(np.int64),
        moving=np.ones(n, bool),
    )
    return replace(BASE_SCENARIO, load=load)


@st.composite
def short_cycles(draw):
    """A short drive cycle from random breakpoints: speeds, gears, grade, pull and cargo, from
    rest to rest (accelerations, cruise, decelerations that need braking, downhill)."""
    n = draw(st.integers(3, 8))
    speeds = [0.0] + [draw(ratio(0.0, 40.0)) for _ in range(n - 2)] + [0.0]
    durations = [draw(ratio(0.5, 8.0)) for _ in range(n - 1)]
    time = np.concatenate([[0.0], np.cumsum(durations)])
    t = np.round(np.arange(0.0, time[-1], 0.1), 10)
    speed = np.interp(t, time, speeds)
    seg = np.clip(np.searchsorted(time, t, side="right") - 1, 0, n - 2)
    pick = lambda values: np.asarray(values)[seg]  # noqa: E731
    cycle = pd.DataFrame(
        {
            "time_s": t,
            "speed_kmh": speed,
            "gear": np.where(speed > 10.0, 2, 1),
            "rolling_resistance": pick([draw(ratio(0.01, 0.1)) for _ in range(n - 1)]),
            "slope": pick([draw(ratio(-0.3, 0.3)) for _ in range(n - 1)]),
            "pull_n": pick([draw(st.sampled_from([0.0, 10000.0, 25000.0])) for _ in range(n - 1)]),
            "cargo_kg": pick([draw(st.sampled_from([0.0, 3000.0])) for _ in range(n - 1)]),
            "work_power_kw": pick(
                [draw(st.sampled_from([0.0, 0.0, 8.0, 30.0])) for _ in range(n - 1)]
            ),
        }
    )
    return Scenario.build(cycle, VEHICLE, ENGINE, cycle_name="random")


def solve(design_list, scenario):
    batch = batch_from_designs(design_list, CAT)
    pts = evaluate_points(design_arrays(batch, scenario), scenario, slice(0, len(batch)))
    return batch, pts


col = lambda v: np.asarray(v, float)[:, None]  # noqa: E731  (designs down, points across)

POINTS = settings(max_examples=150, deadline=None)

# --- at every solved point -----------------------------------------------------------------------


def _is(batch, name):
    return np.array([a == name for a in batch.architecture])[:, None]


@POINTS
@given(any_designs(6), st.lists(operating_point, min_size=1, max_size=30))
def test_kinematics_and_willis_at_every_point(design_list, points):
    """Every architecture: each planetary's Willis equation (6) n_s + i_o n_r - (1 + i_o) n_c = 0
    holds with its positions' speeds taken from their ties (engine speed, the gearbox input) or
    from the unit riding there (its solved speed through its split ratio), in each gear's
    layout. HST: Unit 1 at engine speed, Unit 2 on the gearbox input. The paper's PST: Unit 2
    at i2 times the sun (S shaft) speed, and the ring reverses exactly beyond the full
    mechanical point n_S > (1 + i_o) n_C."""
    sc = point_scenario(points)
    batch, pts = solve(design_list, sc)
    load = sc.load
    n_s = batch.gear_ratios[:, load.gear_index] * col(batch.axle_ratio) * load.wheel_speed_radps
    n_c = col(batch.engine_speed_radps)
    w1, w2 = pts["speed1_radps"], pts["speed2_radps"]
    for k, d in enumerate(design_list):
        arch = CAT.architecture(d.architecture)
        for t, gear in enumerate(load.gear_index):
            layout = arch.layout(int(gear))
            speed = {"engine": n_c[k, 0], "output": n_s[k, t]}
            for link, w in ((layout.unit1, w1[k, t]), (layout.unit2, w2[k, t])):
                r = 1.0 if link.ratio is None else getattr(d, link.ratio)
                speed[link.shaft] = w / r if link.multiply else w * r
            for name, ties in layout.planetaries:
                i_o = d.planetary_ratio if name == "planetary" else d.planetary_ratio_2
                n = {x: speed[ties[x]] if x in ties else speed[f"{name}.{x}"] for x in "src"}
                scale = abs(n["s"]) + i_o * abs(n["r"]) + (1 + i_o) * abs(n["c"])
                assert abs(n["s"] + i_o * n["r"] - (1 + i_o) * n["c"]) <= POINT_RTOL * scale
            for link, w in ((layout.unit1, w1[k, t]), (layout.unit2, w2[k, t])):
                if link.shaft in ("engine", "output"):
                    r = 1.0 if link.ratio is None else getattr(d, link.ratio)
                    expected = speed[link.shaft]
                    assert abs(
                        w - (expected * r if link.multiply else expected / r)
                    ) <= POINT_RTOL * (abs(w) + 1e-9)
    pst = np.broadcast_to(_is(batch, "pst-oc-paper"), w1.shape)
    hst = np.broadcast_to(_is(batch, "hst"), w1.shape)
    io, i1, i2 = col(batch.planetary_ratio), col(batch.split_ratio_1), col(batch.split_ratio_2)
    willis = n_s + io * (i1 * w1) - (1 + io) * n_c
    scale = n_s + io * np.abs(i1 * w1) + (1 + io) * n_c
    assert np.all(np.abs(willis[pst]) <= POINT_RTOL * scale[pst])
    assert_allclose(w2[pst], (col(batch.split_ratio_2) * n_s)[pst], rtol=POINT_RTOL)
    assert_allclose(w1[hst], np.broadcast_to(n_c, w1.shape)[hst], rtol=POINT_RTOL)
    assert_allclose(w2[hst], n_s[hst], rtol=POINT_RTOL)
    assert np.array_equal(pts["ring_reversed"] & pst, pst & (n_s > (1 + io) * n_c))


@POINTS
@given(any_designs(6), st.lists(operating_point, min_size=1, max_size=30))
def test_flow_continuity_and_unit_torques_with_the_loss_model(design_list, points):
    """At every solved point, with the Wilson losses evaluated directly at the solved speed, dp
    and displacement: the ideal flows with beta signed (+ pump, - motor) add up to the two
    leakages (Unit 1 flow - leakage = Unit 2 flow, in either direction of power); each unit's
    shaft torque is its ideal torque beta d dp plus its torque loss against its rotation; and the
    unit losses the solver reports are those losses' powers."""
    sc = point_scenario(points)
    batch, pts = solve(design_list, sc)
    valid = ~pts["flags"][..., 4]
    note(f"{valid.sum()} of {valid.size} points solved")
    p, b1, b2 = pts["dp_pa"], pts["beta1"], pts["beta2"]
    w1, w2 = pts["speed1_radps"], pts["speed2_radps"]
    d1, d2 = col(batch.displacement1_m3rad), col(batch.displacement2_m3rad)
    tl1, ql1 = wilson_losses(d1, batch.loss1[:, None, :], w1, p, b1)
    tl2, ql2 = wilson_losses(d2, batch.loss2[:, None, :], w2, p, b2)
    assert (
        np.all(p[valid] >= 0) and np.all(np.abs(b1[valid]) <= 1) and np.all(np.abs(b2[valid]) <= 1)
    )
    ideal1, ideal2 = b1 * d1 * w1, b2 * d2 * w2
    flow_scale = np.abs(ideal1) + np.abs(ideal2) + ql1 + ql2 + 1e-12
    assert np.all(np.abs(ideal1 + ideal2 - ql1 - ql2)[valid] <= POINT_RTOL * flow_scale[valid])
    torque_in1 = b1 * d1 * p + np.sign(w1) * tl1  # T1: the torque into Unit 1
    torque_in2 = b2 * d2 * p + np.sign(w2) * tl2  # T2 is the torque out of Unit 2
    torque_scale1 = np.abs(b1 * d1 * p) + tl1 + 1e-9
    torque_scale2 = np.abs(b2 * d2 * p) + tl2 + 1e-9
    assert np.all(
        np.abs(pts["unit1_torque_nm"] - torque_in1)[valid] <= POINT_RTOL * torque_scale1[valid]
    )
    assert np.all(
        np.abs(pts["unit2_torque_nm"] + torque_in2)[valid] <= POINT_RTOL * torque_scale2[valid]
    )
    losses = pts["losses_w"]
    for k, expected in ((0, tl1 * np.abs(w1)), (1, ql1 * p), (2, tl2 * np.abs(w2)), (3, ql2 * p)):
        got = losses[..., k]
        assert np.all(
            np.abs(got - expected)[valid] <= POINT_RTOL * (np.abs(expected[valid]) + 1e-6)
        ), LOSS_NAMES[k]


def _through(torque, power, efficiency, ratio_):
    """Torque on the far side of a mesh of ``ratio_`` (speed near / speed far = 1 / ratio_),
    with the mesh efficiency in the direction the power flows (``power`` > 0: towards the
    near side)."""
    return np.where(power >= 0, torque * ratio_ * efficiency, torque * ratio_ / efficiency)


@POINTS
@given(any_designs(6), st.lists(operating_point, min_size=1, max_size=30))
def test_planetary_torques_and_the_power_balance(design_list, points):
    """At every solved PST point, from the solved unit torques, engine torque and delivered
    wheel torque: the ring carries i_o times the sun's torque (Eq. 22, T_R = i_o T_S) and the
    carrier (T_S + T_R) / eta_o when the engine drives it, times eta_o when it is driven (Eq. 22);
    every mesh efficiency is applied in the direction its power flows. At every point of every
    architecture: engine power = wheel power + the nine losses, and every loss is >= 0."""
    sc = point_scenario(points)
    batch, pts = solve(design_list, sc)
    valid = ~pts["flags"][..., 4]
    eta_g, eta_a, eta_o, eta_1, eta_2 = sc.driveline.as_tuple()
    load = sc.load
    ratio_ = batch.gear_ratios[:, load.gear_index] * col(batch.axle_ratio)
    wheel_torque = pts["wheel_power_w"] / load.wheel_speed_radps
    # S shaft (gearbox input) torque: the wheels take power when the delivered torque is > 0
    shaft = np.where(
        wheel_torque >= 0,
        wheel_torque / (ratio_ * eta_g * eta_a),
        wheel_torque * eta_g * eta_a / ratio_,
    )
    t1, t2 = pts["unit1_torque_nm"], pts["unit2_torque_nm"]
    w1, w2 = pts["speed1_radps"], pts["speed2_radps"]
    i1, i2, io = col(batch.split_ratio_1), col(batch.split_ratio_2), col(batch.planetary_ratio)
    sun = shaft - _through(t2, t2 * w2, eta_2, i2)  # Unit 2's share enters via gear 2
    ring = np.where(t1 * w1 >= 0, t1 / (i1 * eta_1), t1 * eta_1 / i1)  # ring drives Unit 1 or not
    carrier = pts["engine_torque_nm"]
    expected_carrier = np.where(carrier >= 0, (sun + ring) / eta_o, (sun + ring) * eta_o)
    pst = _is(batch, "pst-oc-paper") & valid
    scale = np.abs(sun) + np.abs(ring) + np.abs(t2 * i2) + 1e-9
    assert np.all(np.abs(ring - io * sun)[pst] <= POINT_RTOL * scale[pst])
    assert np.all(np.abs(carrier - expected_carrier)[pst] <= POINT_RTOL * scale[pst])
    losses = pts["losses_w"]
    balance = pts["engine_power_w"] - pts["wheel_power_w"] - losses.sum(-1)
    power_scale = (
        np.abs(pts["engine_power_w"]) + np.abs(pts["wheel_power_w"]) + losses.sum(-1) + 1e-6
    )
    assert np.all(np.abs(balance)[valid] <= POINT_RTOL * power_scale[valid])
    for k, name in enumerate(LOSS_NAMES):
        assert np.all(losses[..., k][valid] >= -POINT_RTOL * power_scale[valid]), name


@POINTS
@given(any_designs(6), st.lists(operating_point, min_size=1, max_size=30))
def test_delivered_wheel_torque_and_brakes(design_list, points):
    """Driving: the wheels get what they demand (a PST at least its least output torque, the
    brakes taking the excess). Braking: the transmission brakes at most what is demanded."""
    sc = point_scenario(points)
    batch, pts = solve(design_list, sc)
    valid = ~pts["flags"][..., 4]
    demand = np.broadcast_to(sc.load.wheel_torque_nm, valid.shape)
    delivered = pts["wheel_power_w"] / sc.load.wheel_speed_radps
    tol = POINT_RTOL * (np.abs(demand) + 1.0)
    hst = _is(batch, "hst") & valid
    assert np.all(np.abs(delivered - demand)[hst & (demand >= 0)] <= tol[hst & (demand >= 0)])
    driving = valid & (demand >= 0)
    assert np.all(delivered[driving] >= demand[driving] - tol[driving])
    braking = valid & (demand < 0)
    assert np.all(delivered[braking] >= demand[braking] - tol[braking])
    # the service brakes only ever take energy
    assert np.all(pts["brake_power_w"][valid] >= -(tol * sc.load.wheel_speed_radps)[valid])


# --- over a cycle --------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(any_designs(8), short_cycles())
def test_energy_balance_over_a_short_cycle(design_list, scenario):
    """Engine energy (net of what the engine absorbs in braking) = the cycle's wheel demand
    (from the road load alone) + every loss + the service brakes + the work hydraulics' energy
    (the cycle's work_power_kw) + the net energy into the rotating parts, for every design that
    follows the cycle. Each point balances to rounding, so the cycle does to 1e-9."""
    res = simulate_batch(batch_from_designs(design_list, CAT), scenario, backend="numpy")
    follows = ~res["reasons"].map(lambda rs: any("saturated" in r for r in rs))
    supplied = res["engine_energy_kj"] - res["engine_absorbed_kj"]
    losses = res[[f"loss_{n}_kj" for n in LOSS_NAMES]].sum(axis=1)
    demanded = wheel_energy_kj(scenario.load)
    consumed = (
        demanded
        + losses
        + res["brake_energy_kj"]
        + res["work_energy_kj"]
        + res["rotating_energy_kj"]
    )
    scale = (
        res["engine_energy_kj"]
        + res["engine_absorbed_kj"]
        + losses
        + res["brake_energy_kj"]
        + abs(demanded)
        + res["work_energy_kj"]
        + res["rotating_energy_kj"].abs()
    )
    assert np.all((np.abs(supplied - consumed) <= 1e-9 * scale + 1e-9)[follows])
    assert np.all((res["brake_energy_kj"] >= -1e-9)[follows])


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(any_designs(12), short_cycles())
def test_compiled_kernel_equals_the_numpy_reference(design_list, scenario):
    """Same results, to the tolerance of tests/test_quasistatic.py, feasibility text included."""
    batch = batch_from_designs(design_list, CAT)
    fast = simulate_batch(batch, scenario, backend="numba")
    ref = simulate_batch(batch, scenario, backend="numpy")
    num = fast.select_dtypes("number").columns
    assert_allclose(fast[num].to_numpy(), ref[num].to_numpy(), rtol=1e-9, atol=1e-9)
    assert (fast["reasons"] == ref["reasons"]).all()
    assert (fast["feasible"] == ref["feasible"]).all()


# --- the study decoder against the sizing norms ----------------------------------------------------

STUDIES = ("small-pst", "paper-wheel-loader")


@pytest.fixture(scope="module")
def spaces():
    return {name: study_space(name) for name in STUDIES}


def check_norms(space, d: pd.DataFrame):
    """Every sizing norm of Section 3 (and the study's bounds) holds for decoded designs ``d``."""
    spec = space.spec
    v = CAT.vehicle(spec.vehicle)
    rules = {**CAT.planetary_rules, **spec.planetary_rules}
    io_tol = float(rules.get("ratio_tolerance", DEFAULT_RATIO_TOLERANCE))
    for name, var in spec.variables.items():
        if name in d and d[name].notna().all():
            tol = io_tol if name == "planetary_ratio" and var.fixed else 1e-9
            assert np.all(d[name] >= var.low * (1 - tol)) and np.all(
                d[name] <= var.high * (1 + tol)
            ), name
    assert np.all(d["gear_ratio_2"] <= d["gear_ratio_1"] * (1 + 1e-9))  # low gear first
    x = _norm_inputs(v, d)
    if (d["architecture"] == "hst").all():
        _check_hst_norms(v, x)
        return
    _check_pst_norms(v, x, "mechanical_point" in spec.constraints, io_tol)
    # i_o is that of a buildable tooth set of the design's topology
    sets = tooth_sets(rules)
    allowed = set(zip(sets.sun, sets.planet, sets.ring))
    teeth = d[["sun_teeth", "planet_teeth", "ring_teeth"]].to_numpy(int)
    assert all(tuple(t) in allowed for t in teeth)
    sun_on_s = d["topology"].to_numpy() == "sun-on-s"
    assert_allclose(
        x.i_o, np.where(sun_on_s, teeth[:, 2] / teeth[:, 0], teeth[:, 0] / teeth[:, 2]), rtol=1e-12
    )


def _norm_inputs(v, d: pd.DataFrame):
    """What the norms take of designs ``d``: displacements [m^3/rad], max speeds and engine
    speed [rad/s], overall ratios of the low and high gear, Table 2 torques, i_o, i1, i2."""
    from types import SimpleNamespace

    units = CAT.units
    axle = d["axle_ratio"].to_numpy(float)
    ratio = {
        c: d[c].to_numpy(float) if c in d else None
        for c in ("planetary_ratio", "split_ratio_1", "split_ratio_2")
    }
    return SimpleNamespace(
        d1=cc_per_rev_to_m3_per_rad(d["unit1"].map(units["displacement_cc"]).to_numpy(float)),
        d2=cc_per_rev_to_m3_per_rad(d["unit2"].map(units["displacement_cc"]).to_numpy(float)),
        n1=d["unit1"].map(units["max_speed_rpm"]).to_numpy(float) * RPM_TO_RADPS,
        n2=d["unit2"].map(units["max_speed_rpm"]).to_numpy(float) * RPM_TO_RADPS,
        low=norms.overall_ratio(d["gear_ratio_1"].to_numpy(float), axle),
        high=norms.overall_ratio(d["gear_ratio_2"].to_numpy(float), axle),
        n_e=d["engine_speed_rpm"].to_numpy(float) * RPM_TO_RADPS,
        m=gear_torques(load_scenarios(v)),
        i_o=ratio["planetary_ratio"],
        i1=ratio["split_ratio_1"],
        i2=ratio["split_ratio_2"],
    )


def _check_hst_norms(v, x):
    """The HST's Eqs. (3)-(5) and Unit 1 on the engine shaft."""
    eff, r, dp, up = v.efficiency, v.rolling_radius_m, v.max_dp_pa, 1 + 1e-9
    eta = eff.unit2_torque * eff.gearbox * eff.axle
    for ratio_, torque, speed in (
        (x.low, x.m.low, v.shift_speed_mps),
        (x.high, x.m.high, v.max_speed_mps),
    ):
        assert np.all(
            ratio_ * up >= norms.torque_norm_min_ratio(torque, x.d2, max_dp=dp, efficiency=eta)
        )  # Eq. (4)
        assert np.all(
            ratio_ <= up * norms.speed_norm_max_ratio(speed, x.n2, rolling_radius=r)
        )  # Eq. (3)
    assert np.all(
        x.d1 * up
        >= norms.unit1_min_displacement(
            v.rated_power_w, v.rated_speed_radps, max_dp=dp, torque_efficiency=eff.unit1_torque
        )
    )  # Eq. (5)
    assert np.all(x.n_e <= x.n1 * up)  # Unit 1 on the engine shaft


def _check_pst_norms(v, x, mechanical_point: bool, io_tol: float):
    """The paper PST's Eqs. (8)-(11) and, with the constraint, Eq. (7)."""
    eff, r, dp = v.efficiency, v.rolling_radius_m, v.max_dp_pa
    up, down = 1 + 1e-9, 1 - 1e-9
    i_o, i1, i2, low, high, n_e, m = x.i_o, x.i1, x.i2, x.low, x.high, x.n_e, x.m
    d1, d2, n1, n2 = x.d1, x.d2, x.n1, x.n2
    eta2 = eff.unit2_torque * eff.split_gear_2 * eff.gearbox * eff.axle
    assert np.all(
        i2 * up
        >= norms.split_ratio_2_min(
            d2,
            low,
            high,
            low_gear_torque=m.low,
            high_gear_torque=m.high,
            max_dp=dp,
            efficiency=eta2,
        )
    )  # Eq. (9)
    assert np.all(
        i2
        <= up
        * norms.split_ratio_2_max(
            n2,
            low,
            high,
            shift_speed=v.shift_speed_mps,
            max_speed=v.max_speed_mps,
            rolling_radius=r,
        )
    )  # Eq. (8)
    assert np.all(i1 * up >= norms.split_ratio_1_min(n1, i_o, engine_speed=n_e))  # Eq. (10)
    assert np.all(
        i1 * up
        >= norms.split_ratio_1_min_reversed(
            n1,
            i_o,
            low,
            high,
            shift_speed=v.shift_speed_mps,
            max_speed=v.max_speed_mps,
            engine_speed=n_e,
            rolling_radius=r,
        )
    )  # Eq. (10), reversed
    assert np.all(
        i1
        <= up
        * norms.split_ratio_1_max(
            d1,
            i_o,
            engine_speed=v.rated_speed_radps,
            engine_power=v.rated_power_w,
            max_dp=dp,
            efficiency=eff.split_gear_1 * eff.planetary * eff.unit1_torque,
        )
    )  # Eq. (11)
    if mechanical_point:
        eq7 = norms.planetary_ratio(
            low,
            high,
            shift_speed=v.shift_speed_mps,
            max_speed=v.max_speed_mps,
            engine_speed=n_e,
            rolling_radius=r,
        )
        assert np.all(i_o >= eq7 * (1 - io_tol) * down)  # Eq. (7)


@pytest.mark.parametrize("study", STUDIES)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_every_decoded_design_meets_every_sizing_norm(spaces, study, data):
    space = spaces[study]
    arch = data.draw(st.sampled_from(space.spec.architectures))
    decoded = decode(space, arch, data.draw(unit_cube_points(space, arch)))
    ok = decoded["norm_violation"].to_numpy() <= 0
    assert all(decoded.loc[~ok, "norm_reason"].str.len() > 0)  # a rejection says why
    if ok.any():
        check_norms(space, decoded[ok])


@settings(max_examples=30, deadline=None)
@given(any_designs(6))
def test_reflected_inertias_are_the_kinetic_energy_rate(design_list):
    """For every architecture: with the engine speed held, the kinetic energy of the units and
    the planetary members carrying them, sum 1/2 J n^2 with n = a n_E + b n_O, changes with
    n_O at J_OO n_O + J_EO n_E (DesignBatch.reflected_inertias): a central difference of the
    energy from the speeds, member by member."""
    batch = batch_from_designs(design_list, CAT)
    shafts = CAT.vehicle("paper-10t").inertias
    oo, eo = batch.reflected_inertias(shafts)
    w_e, w_o, h = 220.0, 37.0, 1e-3
    a1, b1, a2, b2 = (batch.speed_coefficients[..., c] for c in range(4))
    c1, e1, c2, e2 = (batch.member_speed_coefficients[..., c] for c in range(4))
    col = lambda v: np.asarray(v)[:, None]  # noqa: E731
    carried = batch.member_carries

    def energy(wo):
        return 0.5 * (
            col(batch.inertia1_kgm2) * (a1 * w_e + b1 * wo) ** 2
            + col(batch.inertia2_kgm2) * (a2 * w_e + b2 * wo) ** 2
            + shafts.planetary_member_kgm2 * carried[..., 0] * (c1 * w_e + e1 * wo) ** 2
            + shafts.planetary_member_kgm2 * carried[..., 1] * (c2 * w_e + e2 * wo) ** 2
            + shafts.output_shaft_kgm2 * wo**2
        )

    rate = (energy(w_o + h) - energy(w_o - h)) / (2 * h)
    assert_allclose(rate, oo * w_o + eo * w_e, rtol=1e-7, atol=1e-9)
    # the planetary members that carry a unit spin at the member's own speed
    assert np.all(carried.any(-1) == (batch.planetaries > 0).any(-1))
