"""The dynamic model (paper Section 4) on every architecture through its one general description
(two degrees of freedom, the mass matrix from the kinematic coefficients, the quasi-static torque
map and efficiency placement, the generalised S_beta command, the multi-mode shift).

A good design of each family with a shipped design (random draws scored quasi-statically on
paper-120s, the best feasible one per architecture, rounded; the study space of all
architectures is built elsewhere). Measured on paper-120s, dt = 1 ms (dynamic against
quasi-static engine energy, tracking RMS):

    hst                    4728.8 vs 4742.9 kJ  -0.30 %  0.25 km/h
    pst-oc-paper           4136.7 vs 4134.0 kJ  +0.07 %  0.24 km/h
    pst-oc-carrier-out     4112.1 vs 4138.2 kJ  -0.63 %  0.23 km/h
    pst-ic-carrier-engine  4277.0 vs 4280.1 kJ  -0.07 %  0.25 km/h
    pst-ic-carrier-out     4143.9 vs 4160.1 kJ  -0.39 %  0.24 km/h
    mm-hst-oc              4493.6 vs 4504.3 kJ  -0.24 %  0.13 km/h
    cpd-two-ring           4266.5 vs 4269.6 kJ  -0.07 %  0.22 km/h

(the quasi-static side with the rotating parts' inertia, 2026-12-20; the paper's layout and the
IC carrier-out design got a larger Unit 2 then: their dp passed max_dp_bar in accelerations.)
On short-loading-40s the output-coupled, input-coupled carrier-engine and compound designs
agree within -1.2 ... -0.3 %; good-hst and good-mm open their relief valve there (dynamic) and
good-ic-carrier-out passes a limit quasi-statically.

pst-oc-carrier-unit and pst-ic-carrier-unit had no quasi-statically feasible design in 12000
random draws each; they enter the balance, kernel and identity tests.
"""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.dynamic import DynamicScenario, run_dynamic, simulate_dynamic
from pstopt.simulate.dynamic.inputs import design_constants, shared_parameters
from pstopt.simulate.dynamic.layout import A, K, P, S, pack
from pstopt.simulate.dynamic.loops import command_np, jump_np, kinetic_np, mass_matrix_np
from pstopt.simulate.pointsolve import LOSS_NAMES
from pstopt.simulate.quasistatic import simulate_batch
from pstopt.simulate.quasistatic import trace as qs_trace

CAT = load_catalog()
VEHICLE = CAT.vehicle("paper-10t")
ENGINE = CAT.engine("jd-4045-90kw")
PARAMS = CAT.dynamic("default")
BASE = CAT.design("paper-pst")
ARCHITECTURES = (
    "hst",
    "pst-oc-paper",
    "pst-oc-carrier-out",
    "pst-oc-carrier-unit",
    "pst-ic-carrier-engine",
    "pst-ic-carrier-out",
    "pst-ic-carrier-unit",
    "mm-hst-oc",
    "cpd-two-ring",
)


def design(name, architecture, unit1, unit2, gears, rpm, **ratios):
    """A catalogue-style design on the paper's vehicle, engine and axle."""
    unused = dict.fromkeys(
        ("planetary_ratio", "split_ratio_1", "split_ratio_2", "planetary_ratio_2")
    )
    return replace(
        BASE,
        name=name,
        architecture=architecture,
        unit1=unit1,
        unit2=unit2,
        gearbox_ratios=gears,
        engine_speed_rpm=rpm,
        **(unused | ratios),
    )


GOOD = [
    design("good-hst", "hst", "S90-075", "S90-100", (15.6, 2.59), 2230.0),
    design(
        "good-oc-paper",
        "pst-oc-paper",
        "S90-130",
        "S90-130",
        (30.0, 5.05),
        1910.0,
        planetary_ratio=0.505,
        split_ratio_1=3.7,
        split_ratio_2=0.343,
    ),
    design(
        "good-oc-carrier-out",
        "pst-oc-carrier-out",
        "S90-250",
        "S90-100",
        (15.6, 2.65),
        1920.0,
        planetary_ratio=0.416,
        split_ratio_1=3.63,
        split_ratio_2=0.689,
    ),
    design(
        "good-ic-carrier-engine",
        "pst-ic-carrier-engine",
        "S90-130",
        "S90-100",
        (34.6, 4.49),
        2090.0,
        planetary_ratio=0.475,
        split_ratio_1=2.58,
        split_ratio_2=0.382,
    ),
    design(
        "good-ic-carrier-out",
        "pst-ic-carrier-out",
        "S90-130",
        "S90-130",
        (22.2, 3.27),
        2290.0,
        planetary_ratio=0.505,
        split_ratio_1=3.77,
        split_ratio_2=0.44,
    ),
    design(
        "good-mm",
        "mm-hst-oc",
        "S90-075",
        "S90-075",
        (20.9, 7.93),
        2100.0,
        planetary_ratio=1.43,
        split_ratio_1=1.22,
        split_ratio_2=0.595,
    ),
    design(
        "good-cpd",
        "cpd-two-ring",
        "S90-100",
        "S90-130",
        (20.5, 3.68),
        2060.0,
        planetary_ratio=0.519,
        planetary_ratio_2=1.54,
        split_ratio_1=3.16,
        split_ratio_2=0.343,
    ),
]


def random_designs(seed, per_architecture=2):
    """Designs of every architecture with units and ratios drawn wide (some cannot drive)."""
    rng = np.random.default_rng(seed)
    units = ["S90-055", "S90-075", "S90-100", "S90-130", "S90-180"]
    out = []
    for arch in ARCHITECTURES:
        used = CAT.architecture(arch).ratio_variables
        for k in range(per_architecture):
            ratios = {v: float(rng.uniform(0.4, 3.0)) for v in used}
            out.append(
                design(
                    f"{arch}-{k}",
                    arch,
                    str(rng.choice(units)),
                    str(rng.choice(units)),
                    (float(rng.uniform(12, 40)), float(rng.uniform(3, 8))),
                    float(rng.uniform(1800, 2300)),
                    **ratios,
                )
            )
    return out


def cycle_until(t_end):
    cycle = CAT.cycle("paper-120s")
    return cycle[cycle["time_s"] <= t_end + 1e-9].reset_index(drop=True)


@pytest.fixture(scope="module")
def scenario():
    return DynamicScenario.build(CAT.cycle("paper-120s"), VEHICLE, ENGINE, name="paper-120s")


@pytest.fixture(scope="module")
def good(scenario):
    batch = batch_from_designs(GOOD, CAT)
    run = run_dynamic(batch, scenario, PARAMS, trace=tuple(range(len(GOOD))))
    quasi = simulate_batch(batch, scenario.quasistatic)
    return batch, run, quasi


# --- agreement with the quasi-static engine ---------------------------------------------------


def test_a_good_design_of_each_family_agrees_with_the_quasi_static_engine(good):
    """The brief's check: engine energy within 1.5 % of the quasi-static engine's, tracking RMS
    below 0.5 km/h, the cycle completed and no reason of infeasibility (measured: module
    docstring)."""
    _, run, quasi = good
    r = run.results
    assert set(r["architecture"]) == {d.architecture for d in GOOD}
    assert quasi["feasible"].all()
    ratio = r["engine_energy_kj"].to_numpy() / quasi["engine_energy_kj"].to_numpy()
    assert np.all(np.abs(ratio - 1.0) < 0.015), dict(zip(r["name"], ratio))
    assert (r["tracking_rms_kmh"] < 0.5).all() and r["completed"].all() and r["feasible"].all()
    # the same road work (the cycle ends at rest)
    assert_allclose(r["wheel_energy_kj"], quasi["wheel_energy_kj"], rtol=0.01)


STOP_AND_GO = ("good-oc-paper", "good-oc-carrier-out", "good-ic-carrier-engine", "good-cpd")


def test_stop_and_go_agrees_once_the_rotating_parts_are_counted():
    """short-loading-40s (eight starts and stops, reversing) spins the units and planetary
    members up and down. The quasi-static engine counts their inertia (J_OO at the output
    shaft, J_EO at the engine, :meth:`DesignBatch.reflected_inertias`) and agrees with the
    dynamic model within 1.5 % (measured -1.2 ... -0.3 %); without it, it is 2.4-7.1 % low."""
    designs = [d for d in GOOD if d.name in STOP_AND_GO]
    sc = DynamicScenario.build(
        CAT.cycle("short-loading-40s"), VEHICLE, ENGINE, name="short-loading-40s"
    )
    batch = batch_from_designs(designs, CAT)
    run = run_dynamic(batch, sc, PARAMS).results
    quasi = simulate_batch(batch, sc.quasistatic)
    zero = np.zeros(len(designs))
    no_shafts = replace(
        sc.quasistatic.driveline,
        inertias=replace(VEHICLE.inertias, planetary_member_kgm2=0.0, output_shaft_kgm2=0.0),
    )
    bare = simulate_batch(
        replace(batch, inertia1_kgm2=zero, inertia2_kgm2=zero),
        replace(sc.quasistatic, driveline=no_shafts),
    )
    assert run["feasible"].all() and quasi["feasible"].all()
    ratio = run["engine_energy_kj"].to_numpy() / quasi["engine_energy_kj"].to_numpy()
    assert np.all(np.abs(ratio - 1.0) < 0.015), dict(zip(run["name"], ratio))
    without = run["engine_energy_kj"].to_numpy() / bare["engine_energy_kj"].to_numpy()
    assert np.all(without > 1.02), dict(zip(run["name"], without))


# (value in the shipped vehicle file, in the copy) per [inertias] key [kg m^2]
EDITED_INERTIAS = {
    "input_shaft_kgm2": ("0.05", "0.11"),
    "planetary_member_kgm2": ("0.04", "0.13"),
    "output_shaft_kgm2": ("0.03", "0.07"),
    "wheels_kgm2": ("0.0", "250.0"),
}


def test_both_models_spin_the_inertias_of_one_file(tmp_path):
    """One source per inertia. In a catalogue copy whose vehicle file changes every
    [inertias] value and whose units.csv changes a unit's rotating group, the quasi-static
    model's inputs and the dynamic model's change together and agree: J_OO and J_EO
    (:meth:`DesignBatch.reflected_inertias`, through ``Scenario.driveline``) are the dynamic
    mass matrix's M22 and M21 at unit efficiency in every range of every architecture, the
    engine and wheel shafts are the file's values, and the wheels' inertia adds J_W dw/dt to the
    quasi-static wheel torque as J_W / r^2 adds to the dynamic model's mass."""
    import shutil

    from pstopt.catalog import DEFAULT_CATALOG_DIR
    from pstopt.simulate.quasistatic import spin_inertias

    shutil.copytree(
        DEFAULT_CATALOG_DIR,
        tmp_path,
        dirs_exist_ok=True,
        ignore=shutil.ignore_patterns("*.py", "__pycache__"),
    )
    vehicle_file = tmp_path / "vehicles" / "paper-10t.toml"
    text = vehicle_file.read_text()
    for key, (old, new) in EDITED_INERTIAS.items():
        assert text.count(f"{key} = {old} ") == 1
        text = text.replace(f"{key} = {old} ", f"{key} = {new} ")
    vehicle_file.write_text(text)
    units = tmp_path / "units.csv"
    assert units.read_text().count(",0.0096,49,") == 1  # S90-075's rotating group
    units.write_text(units.read_text().replace(",0.0096,49,", ",0.0201,49,"))
    copy = load_catalog(tmp_path)
    vehicle = copy.vehicle("paper-10t")
    assert {k: getattr(vehicle.inertias, k) for k in EDITED_INERTIAS} == {
        k: float(new) for k, (_, new) in EDITED_INERTIAS.items()
    }
    designs = GOOD + random_designs(7)
    cycle = copy.cycle("short-loading-40s")
    models = {}
    for name, cat, veh in (("shipped", CAT, VEHICLE), ("copy", copy, vehicle)):
        sc = DynamicScenario.build(cycle, veh, ENGINE)
        batch = batch_from_designs(designs, cat)
        oo, eo = batch.reflected_inertias(sc.quasistatic.driveline.inertias)
        d, GR, KIN = design_constants(batch, sc.driveline)
        p = shared_parameters(PARAMS, sc, PARAMS.time_step_s)
        M = np.stack(
            [mass_matrix_np(d.T, KIN[:, g].T, p, 1.0, 1.0, 1.0, 1.0) for g in range(KIN.shape[1])],
            axis=-1,
        )  # (4, n, G)
        models[name] = dict(oo=oo, eo=eo, M=M, p=p, sc=sc, batch=batch, d=d, KIN=KIN)
        # the two models' inertias are one: J_OO = M22, J_EO = M21 = M12
        assert_allclose(M[3], oo, rtol=1e-12)
        assert_allclose(M[2], eo, rtol=1e-12, atol=1e-15)
        assert_allclose(M[1], eo, rtol=1e-12, atol=1e-15)
        total = batch.gear_ratios * batch.axle_ratio[:, None]
        spin = spin_inertias(batch, sc.quasistatic.driveline)  # what the scorer adds
        assert_allclose(spin["inertia_shaft"], oo * total, rtol=1e-12)
        assert (p[P.JIN], p[P.JS], p[P.JW]) == (
            veh.inertias.input_shaft_kgm2,
            veh.inertias.output_shaft_kgm2,
            veh.inertias.wheels_kgm2,
        )
    shipped, edited = models["shipped"], models["copy"]
    assert np.all(edited["oo"] > shipped["oo"])  # every J_OO moved, in both models
    assert np.any(edited["M"][0] != shipped["M"][0])
    used = [k for k, d in enumerate(designs) if "S90-075" in (d.unit1, d.unit2)]
    assert used and np.all(
        edited["batch"].inertia1_kgm2[used] + edited["batch"].inertia2_kgm2[used]
        > shipped["batch"].inertia1_kgm2[used] + shipped["batch"].inertia2_kgm2[used]
    )
    # the wheels: the quasi-static wheel torque gains J_W dw/dt; the dynamic mass J_W / r^2
    load0, load1 = shipped["sc"].quasistatic.load, edited["sc"].quasistatic.load
    j_w = vehicle.inertias.wheels_kgm2
    assert np.abs(load0.wheel_accel_radps2).max() > 0
    assert_allclose(
        load1.wheel_torque_nm - load0.wheel_torque_nm,
        j_w * load1.wheel_accel_radps2,
        rtol=1e-9,
        atol=1e-6,
    )
    r, v, n = VEHICLE.rolling_radius_m, 3.0, len(designs)
    for m, expected in ((shipped, 0.0), (edited, 0.5 * j_w / r**2 * v**2)):
        # engine and output shaft at rest (G = 0), no vehicle mass: the wheels' energy alone
        wheels = kinetic_np(
            m["d"].T, m["KIN"][:, 0].T, m["p"], np.zeros(n), np.full(n, v), 0.0, 0.0, np.zeros(n)
        )
        assert_allclose(wheels, expected, rtol=1e-12)


def test_steady_states_settle_on_the_quasi_static_operating_point(scenario, good):
    """Pulling at constant speed (80-84 s, 110-114 s) the forward model settles on the backward
    model's point: the same unit full, the other at the same signed displacement (the command's
    choice is the quasi-static one), the same pressure and engine power."""
    batch, run, _ = good
    for k, d in enumerate(GOOD):
        dyn = run.traces[d.name]
        qs = qs_trace(batch, scenario.quasistatic, k)
        for lo, hi in ((80, 84), (110, 114)):
            sel = (qs["time_s"] > lo) & (qs["time_s"] < hi)
            for col, tol in (("beta1", 0.02), ("beta2", 0.02)):
                assert dyn[col][sel].mean() == pytest.approx(qs[col][sel].mean(), abs=tol), (
                    d.name,
                    col,
                    lo,
                )
            for col in ("dp_bar", "engine_power_kw"):
                assert dyn[col][sel].mean() == pytest.approx(qs[col][sel].mean(), rel=0.02), (
                    d.name,
                    col,
                    lo,
                )


# --- energy balance ---------------------------------------------------------------------------


def test_energy_balance_per_architecture(good):
    """Engine = road + brakes + losses + valve losses - charge supply + shift + stored, for each
    architecture: what is left is the scheme's explicit-torque/implicit-flow mismatch, all of it
    (measured about 1e-5 of the engine energy)."""
    r = good[1].results
    assert (r["balance_residual"].abs() < 1e-4).all()
    assert_allclose(
        r["balance_residual"] * r["engine_energy_kj"],
        -r["numerical_mismatch_kj"],
        rtol=1e-6,
        atol=1e-9,
    )
    assert_allclose(r["wheel_energy_kj"], r["road_energy_kj"], rtol=2e-3)
    losses = r[
        [f"loss_{n}_kj" for n in LOSS_NAMES] + ["loss_relief_kj", "loss_charge_kj", "loss_shift_kj"]
    ]
    assert (losses >= 0).all().all()
    by = r.set_index("architecture")
    # where the losses go: no split gear or planetary loss without the gear or the planetary
    assert (
        by.loc["hst", ["loss_split_gear_1_kj", "loss_split_gear_2_kj", "loss_planetary_kj"]].max()
        == 0.0
    )
    for arch in ("pst-oc-paper", "pst-ic-carrier-out", "cpd-two-ring", "mm-hst-oc"):
        assert (
            by.loc[arch, "loss_planetary_kj"] > 1.0 and by.loc[arch, "loss_split_gear_1_kj"] > 1.0
        )


def test_balance_on_random_designs_of_every_architecture():
    """Random designs of all nine architectures on short-loading-40s (reverse, braking through
    the transmission, a 50 kN pull): whatever happens (some end early), the balance leaves only
    the scheme's mismatch."""
    designs = random_designs(11)
    sc = DynamicScenario.build(CAT.cycle("short-loading-40s"), VEHICLE, ENGINE)
    r = simulate_dynamic(batch_from_designs(designs, CAT), sc, PARAMS)
    assert r["completed"].any()
    assert (r["balance_residual"].abs() < 1e-3).all()
    assert_allclose(
        r["balance_residual"] * r["engine_energy_kj"],
        -r["numerical_mismatch_kj"],
        rtol=1e-6,
        atol=1e-9,
    )


def test_numba_kernel_matches_numpy_reference_on_every_architecture():
    designs = GOOD + random_designs(5, per_architecture=1)
    batch = batch_from_designs(designs, CAT)
    short = DynamicScenario.build(cycle_until(8.0), VEHICLE, ENGINE)  # through the shift
    mm = [d.name for d in designs].index("good-mm")
    ref = run_dynamic(batch, short, PARAMS, backend="numpy", trace=(mm,))
    fast = run_dynamic(batch, short, PARAMS, backend="numba", trace=(mm,))
    num = ref.results.select_dtypes("number").columns
    assert_allclose(fast.results[num].to_numpy(), ref.results[num].to_numpy(), rtol=1e-9, atol=1e-9)
    assert (fast.results["reasons"] == ref.results["reasons"]).all()
    assert_allclose(
        fast.traces["good-mm"].to_numpy(float),
        ref.traces["good-mm"].to_numpy(float),
        rtol=1e-9,
        atol=1e-9,
    )


# --- the general description against hand calculations ---------------------------------------


def _arrays(designs, scenario):
    batch = batch_from_designs(designs, CAT)
    d, GR, KIN = design_constants(batch, scenario.driveline)
    return batch, d, GR, KIN, shared_parameters(PARAMS, scenario, PARAMS.time_step_s)


def test_mass_matrix_is_the_kinetic_energy_of_every_layout(scenario):
    """At unit efficiency the 2x2 mass matrix is symmetric, positive definite and its quadratic
    form is twice the kinetic energy of the shafts, units and planetary members (with the
    engine's flywheel), in every gear of every architecture."""
    designs = random_designs(3)
    _, d, GR, KIN, p = _arrays(designs, scenario)
    rng = np.random.default_rng(0)
    n = len(designs)
    wE, wO = rng.uniform(100, 250, n), rng.uniform(-50, 400, n)
    for g in range(KIN.shape[1]):
        k = KIN[:, g].T
        M11, M12, M21, M22 = mass_matrix_np(d.T, k, p, 1.0, 1.0, 1.0, 1.0)
        assert_allclose(M12, M21, rtol=1e-12, atol=1e-15)
        assert np.all(M11 > 0) and np.all(M11 * M22 - M12 * M21 > 0)
        quad = 0.5 * (M11 * wE**2 + 2 * M12 * wE * wO + M22 * wO**2)
        # the vehicle at rest, the output shaft turning (an open gearbox): slip = wO
        kin = kinetic_np(d.T, k, p, wE, 0.0 * wE, GR[:, g], 0.0, wO) + 0.5 * p[0] * wE**2
        assert_allclose(quad, kin, rtol=1e-12)


def test_paper_layout_mass_matrix_is_the_papers(scenario):
    """For the paper's PST the general matrix is Eqs. (6), (22)-(23) by hand: with c = (1 +
    i_o)/i_o and the ring side J_rr = J_R + J_1 f_1 / i_1^2 (f_1 the split gear's factor),
    M11 = J_E + J_in + g c^2 J_rr, M12 = -g c J_rr / i_o, M21 = -c J_rr / i_o,
    M22 = J_S + J_rr / i_o^2 + i_2^2 f_2 J_2 (g the planetary's factor); the HST's is diagonal,
    J_E + J_in + J_1 and J_S + J_2."""
    paper = [CAT.design("paper-pst"), CAT.design("paper-hst")]
    _, d, _, KIN, p = _arrays(paper, scenario)
    pst = paper[0]
    io, i1, i2 = pst.planetary_ratio, pst.split_ratio_1, pst.split_ratio_2
    J = CAT.units["inertia_kgm2"]  # units.csv
    J1, J2 = J[pst.unit1], J[pst.unit2]
    eta1, eta2, etao = (
        scenario.driveline.split_gear_1,
        scenario.driveline.split_gear_2,
        scenario.driveline.planetary,
    )
    shafts = VEHICLE.inertias
    JE, JIN, JS, JR = (
        ENGINE.inertia_kgm2,
        shafts.input_shaft_kgm2,
        shafts.output_shaft_kgm2,
        shafts.planetary_member_kgm2,
    )
    c = (1 + io) / io
    for f1, f2, g in ((1 / eta1, eta2, 1 / etao), (eta1, 1 / eta2, etao)):
        M = mass_matrix_np(d[0], KIN[0, 0], p, f1, f2, g, 1.0)
        Jrr = JR + J1 * f1 / i1**2
        assert_allclose(
            M,
            (
                JE + JIN + g * c * c * Jrr,
                -g * c * Jrr / io,
                -c * Jrr / io,
                JS + Jrr / io**2 + i2**2 * f2 * J2,
            ),
            rtol=1e-12,
        )
    J1h, J2h = J[paper[1].unit1], J[paper[1].unit2]
    assert_allclose(
        mass_matrix_np(d[1], KIN[1, 0], p, 1.0, 1.0, 1.0, 1.0),
        (JE + JIN + J1h, 0.0, 0.0, JS + J2h),
        rtol=1e-12,
        atol=1e-15,
    )


def test_command_holds_one_unit_full_and_the_ratio(scenario):
    """The generalised S_beta: for any layout, engine and output speed, one unit at full
    displacement, the other within it, lossless flow continuity x1 d1 n1 + x2 d2 n2 = 0, and
    the high line A (dp > 0) driving the output forward: -(b1 x1 d1 + b2 x2 d2) > 0 (the torque
    map's T_O per dp). The HST and the paper's PST start with Unit 2 at -100 %, Unit 1 at 0."""
    designs = random_designs(4)
    _, d, _, KIN, p = _arrays(designs, scenario)
    p = p.copy()
    rng = np.random.default_rng(1)
    n = len(designs)
    for g in range(KIN.shape[1]):
        k = KIN[:, g].T
        for _ in range(20):
            wE, wO = rng.uniform(150, 250, n), rng.uniform(0, 500, n)
            x1, x2, limited = command_np(k, d.T, p, wE, wO)
            assert not limited.any()
            assert_allclose(np.maximum(np.abs(x1), np.abs(x2)), 1.0)
            n1, n2 = k[K.KA1] * wE + k[K.KB1] * wO, k[K.KA2] * wE + k[K.KB2] * wO
            flow = x1 * d.T[0] * n1 + x2 * d.T[1] * n2
            assert_allclose(flow, 0.0, atol=1e-12 * np.abs(d.T[0] * n1).max())
            assert np.all(-(k[K.KB1] * x1 * d.T[0] + k[K.KB2] * x2 * d.T[1]) > 0)
    paper = [CAT.design("paper-hst"), CAT.design("paper-pst")]
    _, d, _, KIN, p = _arrays(paper, scenario)
    x1, x2, _ = command_np(KIN[:, 0].T, d.T, p, np.full(2, 200.0), np.zeros(2))
    assert_allclose(x1, 0.0) and assert_allclose(x2, -1.0)


# --- the multi-mode shift ----------------------------------------------------------------------


def test_multi_mode_runs_as_its_hst_until_the_shift():
    """mm-hst-oc's first range is the HST layout: up to the shift the multi-mode design and the
    HST with the same units and ratios are the same machine (to rounding)."""
    mm = GOOD[5]
    hst = replace(
        mm,
        name="same-hst",
        architecture="hst",
        planetary_ratio=None,
        split_ratio_1=None,
        split_ratio_2=None,
    )
    sc = DynamicScenario.build(cycle_until(6.0), VEHICLE, ENGINE)  # before the shift (6.2 s)
    designs = [mm, hst]
    run = run_dynamic(batch_from_designs(designs, CAT), sc, PARAMS, trace=(0, 1))
    assert_allclose(
        run.traces[mm.name].to_numpy(float),
        run.traces[hst.name].to_numpy(float),
        rtol=1e-9,
        atol=1e-9,
    )
    assert_allclose(
        run.results.loc[0, "engine_energy_kj"], run.results.loc[1, "engine_energy_kj"], rtol=1e-12
    )


def test_mode_change_is_a_plastic_impulse(scenario):
    """The mode change at the shift by hand: the gearbox open, the new layout's clutches engage
    with the generalised momenta of the new layout from the bodies' momenta (M_new q+ = sum_b
    J_b n_b- (a_b, b_b)_new); the kinetic energy falls, by what the shift loss books (the
    engine's flywheel work counted as engine energy). A gear change within one layout leaves
    the engine and output speeds as they were."""
    mm = GOOD[5]
    batch, d, GR, KIN, p = _arrays([mm, mm], scenario)
    k0, k1 = KIN[:, 0].T, KIN[:, 1].T
    assert k0[K.MODE][0] != k1[K.MODE][0]
    wE, v, slip = 220.0, 2.7, 0.0
    s = pack(S, {"WE": wE, "V": v, "SLIP": slip, "ALIVE": 1.0}, rows=2, fill=0.0).T.copy()
    a = np.zeros((len(A), 2))
    Gold, Gnew = GR[0, 0], GR[0, 1]
    engage = np.array([False, True])  # shift time > 0: open; 0: closed in the same jump
    jump_np(s, d.T, k0, k1, p, a, Gold, Gnew, 9000.0, 9000.0, engage, False)
    r = VEHICLE.rolling_radius_m
    wO = Gold * v / r
    n1, n2 = k0[K.KA1][0] * wE + k0[K.KB1][0] * wO, k0[K.KA2][0] * wE + k0[K.KB2][0] * wO
    J1, J2 = CAT.units["inertia_kgm2"][mm.unit1], CAT.units["inertia_kgm2"][mm.unit2]
    M11, M12, M21, M22 = (m[0] for m in mass_matrix_np(d.T, k1, p, 1.0, 1.0, 1.0, 1.0))
    wE1, wO1 = s[S.WE][0], Gnew * s[S.V][0] / r + s[S.SLIP][0]
    shafts = VEHICLE.inertias
    h1 = (
        (ENGINE.inertia_kgm2 + shafts.input_shaft_kgm2) * wE
        + J1 * n1 * k1[K.KA1][0]
        + J2 * n2 * k1[K.KA2][0]
    )
    h2 = shafts.output_shaft_kgm2 * wO + J1 * n1 * k1[K.KB1][0] + J2 * n2 * k1[K.KB2][0]
    assert_allclose([M11 * wE1 + M12 * wO1, M21 * wE1 + M22 * wO1], [h1, h2], rtol=1e-12)
    assert s[S.V][0] == v  # open gearbox: the vehicle coasts
    assert s[S.SLIP][1] == 0.0 and s[S.V][1] != v  # closed: the clutch's impulse
    assert np.all(a[A.SHIFT] > 0.0)
    before = kinetic_np(d.T, k0, p, np.full(2, wE), np.full(2, v), Gold, 9000.0, 0.0)
    after = kinetic_np(d.T, k1, p, s[S.WE], s[S.V], Gnew, 9000.0, s[S.SLIP])
    flywheel = 0.5 * ENGINE.inertia_kgm2 * (s[S.WE] ** 2 - wE**2)
    assert_allclose(a[A.SHIFT], before - after - flywheel, rtol=1e-12)
    assert_allclose(a[A.EPOS] + a[A.ENEG], -flywheel, rtol=1e-12)
    # within one layout (the paper's PST, gear 1 to 2): speeds kept exactly
    pst = [replace(mm, architecture="pst-oc-paper")]
    _, d, GR, KIN, p = _arrays(pst, scenario)
    s = pack(S, {"WE": wE, "V": v, "SLIP": slip, "ALIVE": 1.0}, rows=1, fill=0.0).T.copy()
    jump_np(
        s,
        d.T,
        KIN[:, 0].T,
        KIN[:, 1].T,
        p,
        np.zeros((len(A), 1)),
        GR[0, 0],
        GR[0, 1],
        9000.0,
        9000.0,
        np.array([False]),
        False,
    )
    assert s[S.WE][0] == wE and GR[0, 1] * s[S.V][0] / r + s[S.SLIP][0] == pytest.approx(
        wO, rel=1e-15
    )


def test_multi_mode_shift_over_the_cycle(good):
    """Over paper-120s the multi-mode design changes mode at both shifts (up at 6.2 s, down at
    60 s): each costs its clutch impulses, booked as shift loss (measured 3.2 kJ in all,
    against 0.01 kJ for the HST whose gear changes only slip the gearbox clutch), and the
    balance still closes (above); in the high range it runs beyond its mechanical point (the low
    range is an HST: none there)."""
    r = good[1].results.set_index("architecture")
    assert r.loc["mm-hst-oc", "loss_shift_kj"] > 1.0 > r.loc["hst", "loss_shift_kj"]
    tr = good[1].traces["good-mm"]
    assert (tr["gear"] == 2).any() and (tr["gear"] == 1).any()
    assert r.loc["mm-hst-oc", "ring_reversed_s"] > 0.0
