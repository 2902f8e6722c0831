"""Studies: study-file validation, the design space inside the sizing norms, the search against
the exhaustive grid, determinism, resumption counts, storages and the CLI."""

import json
from dataclasses import replace
import subprocess
import sys
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from pstopt.catalog import load_catalog
from pstopt.errors import InputError
from pstopt.sizing import intervals, norms
from pstopt.sizing.decode import decode
from pstopt.sizing.loads import gear_torques, load_scenarios
from pstopt.sizing.planetary import tooth_sets
from pstopt.sizing.procedure import size_transmissions
from pstopt.sizing.tables import hst_unit1_table, hst_unit2_table, pst_unit1_table
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.quasistatic import Scenario, simulate_batch
from pstopt.studies import results, search
from pstopt.studies.bench import random_positions
from pstopt.studies.grid import grid_size, run_grid
from pstopt.studies.scoring import evaluate
from pstopt.studies.space import Space
from pstopt.studies.study import STUDIES_DIR, load_study, parse_study

SMALL = STUDIES_DIR / "small-pst.toml"
DEFAULT = STUDIES_DIR / "paper-wheel-loader.toml"


def problems_of(text, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_study(path)
    return [str(p) for p in info.value.problems]


# --- study files ---------------------------------------------------------------------------------


def test_bundled_studies_load():
    spec = load_study("paper-wheel-loader")
    assert spec.architectures == ("hst", "pst-oc-paper")
    assert spec.objectives == ("engine_energy", "cost")
    assert spec.cycles == (("paper-120s", 1.0),)
    assert spec.variables["axle_ratio"].fixed and spec.variables["axle_ratio"].low == 4.25
    assert load_study(SMALL).search.trials == 400


def test_errors_name_file_line_and_key(tmp_path):
    text = SMALL.read_text()
    text = text.replace(
        'objectives = ["engine_energy", "cost"]', 'objectives = ["engine_energy", "price"]'
    )
    text = text.replace("gear_ratio_2 = [3.0, 6.0]", "gear_ratio_2 = [6.0, 3.0]")
    text = text.replace('sampler = "tpe"', 'sampler = "tpee"\nworkrs = 2')
    found = problems_of(text, tmp_path)
    lines = text.splitlines()
    where = {
        key: next(i + 1 for i, line in enumerate(lines) if line.startswith(key))
        for key in ("objectives", "gear_ratio_2", "sampler", "workrs")
    }
    assert any(
        p.startswith(
            f"{tmp_path / 'bad.toml'}:{where['objectives']}: objectives: every item must be one of"
        )
        and "'price'" in p
        for p in found
    ), found
    assert any(
        f":{where['gear_ratio_2']}: variables.gear_ratio_2: needs 0 < min <= max" in p
        for p in found
    ), found
    assert any(f":{where['sampler']}: search.sampler: must be one of" in p for p in found)
    assert any(
        f":{where['workrs']}: search.workrs: unknown key; did you mean workers?" in p for p in found
    ), found
    assert all("\n" not in p for p in found)  # one line each


def test_missing_cycles_and_bad_toml(tmp_path):
    assert any("cycles: missing required table" in p for p in problems_of('name = "x"\n', tmp_path))
    assert any(
        ":3:" in p and "not valid TOML" in p
        for p in problems_of('name = "x"\nunits = [\n', tmp_path)
    )


def test_unknown_unit_and_unknown_study(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SMALL.read_text().replace('"S90-042", ', '"S90-999", '))
    with pytest.raises(
        InputError, match=r"s.toml:7: units: unknown unit; known: .* \(found .S90-999.\)"
    ):
        Space.build(load_study(path))
    with pytest.raises(
        InputError, match="no study of that name or path; known: .*paper-wheel-loader"
    ):
        load_study("no-such-study")


# --- the design space ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def default_space():
    return Space.build(load_study(DEFAULT))


def random_designs(space, arch, n, seed=0):
    rng = np.random.default_rng(seed)
    coords = {
        p.name: rng.integers(0, len(p.choices), n) if p.kind == "choice" else rng.random(n)
        for p in space.params(arch)
    }
    return decode(space, arch, coords)


def test_choices_follow_the_paper_tables(default_space):
    # Paper Table 3 / Eq. (5): 42 and 55 cc cannot be HST units; Table 5: nor PST Unit 2.
    assert default_space.choices["hst"]["unit1"][0] == "S90-075"
    assert default_space.choices["hst"]["unit2"][0] == "S90-075"
    assert default_space.choices["pst-oc-paper"]["unit2"][0] == "S90-075"
    assert default_space.choices["pst-oc-paper"]["unit1"][0] == "S90-042"
    assert "Eq. (5)" in default_space.ruled_out["hst"]["unit1"]["S90-042"]
    assert "Eq. (9)" in default_space.ruled_out["pst-oc-paper"]["unit2"]["S90-055"]


def test_hst_designs_meet_the_sizing_tables(default_space):
    d = random_designs(default_space, "hst", 3000)
    assert (d["norm_violation"] == 0).all()
    vehicle = default_space.vehicle
    units = load_catalog().units
    table = hst_unit2_table(vehicle, units, gear_torques(load_scenarios(vehicle)))
    assert hst_unit1_table(vehicle, units).feasible[list(units.index).index("S90-075")]
    for quantity, col in (("i_low", "gear_ratio_1"), ("i_high", "gear_ratio_2")):
        bounds = np.array([table.interval(quantity, u) for u in d["unit2"]])
        overall = d[col].to_numpy() * d["axle_ratio"].to_numpy()
        assert np.all(overall >= bounds[:, 0] * (1 - 1e-12))
        assert np.all(overall <= bounds[:, 1] * (1 + 1e-12))
    assert (d["gear_ratio_2"] <= d["gear_ratio_1"]).all()


@pytest.fixture(scope="module")
def eq7_space():
    """The default space with the paper's Eq. (7) placement of the full mechanical point."""
    text = DEFAULT.read_text().replace(
        'constraints = ["norms", "simulation"]',
        'constraints = ["norms", "mechanical_point", "simulation"]',
    )
    assert "mechanical_point" in text
    return Space.build(parse_study(text, str(DEFAULT), base=DEFAULT.parent, path=DEFAULT))


@pytest.mark.parametrize("with_eq7", [False, True])
def test_pst_designs_meet_the_norms_and_are_buildable(default_space, eq7_space, with_eq7):
    space = eq7_space if with_eq7 else default_space
    d = random_designs(space, "pst-oc-paper", 5000, seed=1)
    ok = d[d["norm_violation"] == 0]
    assert len(ok) > 2500  # only unbuildable topologies are rejected
    assert set(d.loc[d["norm_violation"] > 0, "norm_reason"].str.split(":").str[0]) <= {
        "planetary_ratio (buildable tooth set of the topology)",
        "split_ratio_1",
        "split_ratio_2",
    }
    v = space.vehicle
    eff = v.efficiency
    unit = space.unit_data
    d1 = ok["unit1"].map(dict(zip(space.unit_ids, space.displacement))).to_numpy()
    d2 = ok["unit2"].map(dict(zip(space.unit_ids, space.displacement))).to_numpy()
    w1 = ok["unit1"].map(dict(zip(space.unit_ids, space.max_speed))).to_numpy()
    w2 = ok["unit2"].map(dict(zip(space.unit_ids, space.max_speed))).to_numpy()
    low = ok["gear_ratio_1"].to_numpy() * ok["axle_ratio"].to_numpy()
    high = ok["gear_ratio_2"].to_numpy() * ok["axle_ratio"].to_numpy()
    torques = gear_torques(load_scenarios(v))
    i2, i1, i_o = (ok[c].to_numpy() for c in ("split_ratio_2", "split_ratio_1", "planetary_ratio"))
    tol = 1 + 1e-9
    eta2 = intervals.pst_unit2_efficiency(eff)
    assert np.all(
        i2 * tol
        >= norms.split_ratio_2_min(
            d2,
            low,
            high,
            low_gear_torque=torques.low,
            high_gear_torque=torques.high,
            max_dp=v.max_dp_pa,
            efficiency=eta2,
        )
    )  # Eq. (9)
    assert np.all(
        i2
        <= tol
        * norms.split_ratio_2_max(
            w2,
            low,
            high,
            shift_speed=v.shift_speed_mps,
            max_speed=v.max_speed_mps,
            rolling_radius=v.rolling_radius_m,
        )
    )  # Eq. (8)
    assert np.all(i1 * tol >= norms.split_ratio_1_min(w1, i_o, engine_speed=v.rated_speed_radps))
    assert np.all(
        i1
        <= tol
        * norms.split_ratio_1_max(
            d1,
            i_o,
            engine_speed=v.rated_speed_radps,
            engine_power=v.rated_power_w,
            max_dp=v.max_dp_pa,
            efficiency=intervals.pst_unit1_efficiency(eff),
        )
    )
    eq7 = norms.planetary_ratio(
        low,
        high,
        shift_speed=v.shift_speed_mps,
        max_speed=v.max_speed_mps,
        engine_speed=v.rated_speed_radps,
        rolling_radius=v.rolling_radius_m,
    )
    if with_eq7:
        assert np.all(i_o >= eq7 * (1 - space.ratio_tolerance) - 1e-12)  # Eq. (7)
    else:  # i_o free: many designs recirculate, and Unit 1 stays within its speed backwards
        assert (i_o < eq7 * (1 - space.ratio_tolerance)).mean() > 0.2
        assert np.all(
            i1 * tol
            >= norms.split_ratio_1_min_reversed(
                w1,
                i_o,
                low,
                high,
                shift_speed=v.shift_speed_mps,
                max_speed=v.max_speed_mps,
                engine_speed=v.rated_speed_radps,
                rolling_radius=v.rolling_radius_m,
            )
        )
    # Every tooth set is one the planetary rules allow, and gives the design's i_o exactly.
    sets = tooth_sets(load_catalog().planetary_rules)
    allowed = set(zip(sets.sun, sets.planet, sets.ring))
    teeth = ok[["sun_teeth", "planet_teeth", "ring_teeth"]].to_numpy(int)
    assert all(tuple(t) in allowed for t in teeth)
    assert (teeth[:, 2] == teeth[:, 0] + 2 * teeth[:, 1]).all()
    sun_s = ok["topology"].to_numpy() == "sun-on-s"
    assert_allclose(i_o, np.where(sun_s, teeth[:, 2] / teeth[:, 0], teeth[:, 0] / teeth[:, 2]))
    assert set(unit.index) >= set(ok["unit1"])


def test_paper_designs_decode_to_the_same_scores(tmp_path):
    """The space with every ratio fixed at the paper's values scores as `pstopt simulate`."""
    text = (
        SMALL.read_text()
        .replace('architectures = ["pst-oc-paper"]', 'architectures = ["hst", "pst-oc-paper"]')
        .replace(
            'units = ["S90-042", "S90-055", "S90-075", "S90-100"]', 'units = ["S90-042", "S90-075"]'
        )
        .replace("gear_ratio_2 = [3.0, 6.0]", "gear_ratio_2 = 4.0")
        .replace("planetary_ratio = [0.3, 0.8]", "planetary_ratio = 0.66")
        .replace("split_ratio_1 = 1.6", "split_ratio_1 = 1.4")
        .replace("split_ratio_2 = [0.5, 1.5]", "split_ratio_2 = 1.0")
    )
    path = tmp_path / "paper.toml"
    path.write_text(text)
    space = Space.build(load_study(path))
    assert [p.name for p in space.params("pst-oc-paper")] == ["unit1", "unit2", "topology"]
    pst = evaluate(
        space,
        decode(
            space,
            "pst-oc-paper",
            {"unit1": np.array([0]), "unit2": np.array([0]), "topology": np.array([0])},
        ),
    )
    hst = evaluate(space, decode(space, "hst", {"unit1": np.array([0]), "unit2": np.array([0])}))
    assert (pst["sun_teeth"].iloc[0], pst["ring_teeth"].iloc[0]) == (97, 147)  # i_o = 0.6599
    cat = load_catalog()
    ref = simulate_batch(
        batch_from_designs([cat.design("paper-hst"), cat.design("paper-pst")], cat),
        Scenario.build(
            cat.cycle("paper-120s"), cat.vehicle("paper-10t"), cat.engine("jd-4045-90kw")
        ),
    )
    assert_allclose(hst["engine_energy_kj"].iloc[0], ref["engine_energy_kj"].iloc[0], rtol=1e-9)
    assert_allclose(pst["engine_energy_kj"].iloc[0], ref["engine_energy_kj"].iloc[1], rtol=2e-4)
    assert not hst["feasible"].iloc[0] and hst["c_simulation"].iloc[0] > 0  # engine curve, 1 %
    assert pst["feasible"].iloc[0] and pst["c_simulation"].iloc[0] == 0
    assert_allclose(pst["cost"].iloc[0], 1.00 + 1.44)


def test_the_space_places_ratios_in_the_intervals_of_pstopt_size():
    """The space's interval of each ratio (the values it decodes at positions 0 and 1) for the
    paper's units is the one `pstopt size` computes (sizing.procedure's tables), to 1e-12:
    i_low, i_high of HST Unit 2 (Table 3), and, on the paper's gearbox, i2 (Table 5) and i1
    (Table 6, at the i_o of the tooth set the space builds within 1 % of Eq. (7)'s)."""
    cat = load_catalog()
    vehicle = cat.vehicle("paper-10t")
    hst, pst = size_transmissions(vehicle, cat.units, cat.planetary_rules)
    assert hst.gear_ratios == (20, 4)
    text = DEFAULT.read_text().replace(
        '# units = ["S90-042", "S90-075"]', 'units = ["S90-042", "S90-075"]'
    )
    space = Space.build(parse_study(text, str(DEFAULT), base=DEFAULT.parent, path=DEFAULT))
    assert space.choices["hst"]["unit2"] == ("S90-075",)
    ends = np.array([0.0, 1.0])

    d = decode(
        space,
        "hst",
        {
            "unit1": np.zeros(2, int),
            "unit2": np.zeros(2, int),
            "x_gear_ratio_1": ends,
            "x_gear_ratio_2": ends,
        },
    )
    assert (d["norm_violation"] == 0).all()
    for quantity, col in (("i_low", "gear_ratio_1"), ("i_high", "gear_ratio_2")):
        assert_allclose(
            d[col] * d["axle_ratio"], hst.unit2.interval(quantity, "S90-075"), rtol=1e-12
        )

    fixed = (
        text.replace("gear_ratio_1 = [8.0, 60.0]", "gear_ratio_1 = 20.0")
        .replace("gear_ratio_2 = [1.5, 15.0]", "gear_ratio_2 = 4.0")
        .replace("planetary_ratio = [0.2, 4.0]", f"planetary_ratio = {pst.planetary_ratio!r}")
    )
    space = Space.build(parse_study(fixed, str(DEFAULT), base=DEFAULT.parent, path=DEFAULT))
    unit1 = space.choices["pst-oc-paper"]["unit1"]
    assert unit1 == ("S90-042", "S90-075") and space.choices["pst-oc-paper"]["unit2"] == (
        "S90-075",
    )
    k = np.repeat(np.arange(len(unit1)), 2)
    x = np.tile(ends, len(unit1))
    ring_on_s = space.choices["pst-oc-paper"]["topology"].index(
        "ring-on-s"
    )  # i_o < 1 (sizing README)
    d = decode(
        space,
        "pst-oc-paper",
        {
            "unit1": k,
            "unit2": np.zeros_like(k),
            "topology": np.full_like(k, ring_on_s),
            "x_split_ratio_1": x,
            "x_split_ratio_2": x,
        },
    )
    assert (d["norm_violation"] == 0).all()
    assert_allclose(d["planetary_ratio"], pst.planetary_ratio, rtol=space.ratio_tolerance)
    i2 = d["split_ratio_2"].to_numpy().reshape(-1, 2)
    assert_allclose(i2, np.tile(pst.unit2.interval("i2", "S90-075"), (len(unit1), 1)), rtol=1e-12)
    i_o = float(d["planetary_ratio"].iloc[0])
    table6 = pst_unit1_table(vehicle, cat.units, planetary_ratio=i_o)
    assert_allclose(
        d["split_ratio_1"].to_numpy().reshape(-1, 2),
        [table6.interval("i1", u) for u in unit1],
        rtol=1e-12,
    )


# --- Pareto fronts and hypervolume ---------------------------------------------------------------


def test_pareto_mask_and_hypervolume_by_hand():
    pts = np.array([[1.0, 5.0], [2.0, 3.0], [3.0, 4.0], [4.0, 1.0], [2.0, 3.0], [np.nan, 0.0]])
    assert results.pareto_mask(pts).tolist() == [True, True, False, True, False, False]
    # Staircase up to (5, 6): 1*1 + 2*3 + 1*5 ... computed by columns: [1,2):1, [2,4):3*2, [4,5):5
    assert results.hypervolume(pts[:4], np.array([5.0, 6.0])) == pytest.approx(1 + 6 + 5)
    cube = np.array([[0.0, 0.0, 0.0]])
    assert results.hypervolume(cube, np.ones(3)) == pytest.approx(1.0)
    two = np.array([[0.0, 0.5, 0.5], [0.5, 0.0, 0.0]])
    assert results.hypervolume(two, np.ones(3)) == pytest.approx(0.25 + 0.5 - 0.125)
    assert results.hypervolume_ratio(pts[:4], pts[:4]) == pytest.approx(1.0)


# --- search against the grid (the small study) ---------------------------------------------------


@pytest.fixture(scope="module")
def small():
    spec = load_study(SMALL)
    return spec, Space.build(spec)


@pytest.fixture(scope="module")
def small_grid(small):
    spec, space = small
    frame, counts = run_grid(space, backend="numpy")
    return frame, counts


@pytest.fixture(scope="module")
def small_search(small, tmp_path_factory):
    spec, _ = small
    storage = str(tmp_path_factory.mktemp("search") / "study.journal")
    summary = search.run_search(spec, storage)
    return search.trials_frame(spec, storage), summary, storage


def test_grid_counts(small, small_grid):
    spec, space = small
    frame, counts = small_grid
    assert grid_size(space) == {"pst-oc-paper": 8 * 10**3}
    assert counts["points"] == 8000 and counts["evaluations"] + counts["rejected"] == 8000
    assert counts["evaluations"] == len(frame) and frame["simulated"].all()


def test_search_finds_the_grid_optimum_with_5_percent_of_its_evaluations(
    small, small_grid, small_search
):
    spec, _ = small
    grid, _ = small_grid
    trials, summary, _ = small_search
    assert summary["trials"] == len(trials) == spec.search.trials
    comparison = results.compare_to_grid(trials, grid, spec.objective_columns)
    assert comparison["evaluation_share"] <= 0.05
    assert comparison["best_gap"] <= 0.005, comparison
    assert comparison["hypervolume_ratio"] >= 0.99, comparison


def test_trials_store_designs_constraints_and_values(small, small_search):
    spec, space = small
    trials, _, storage = small_search
    study = optuna.load_study(
        study_name="small-pst:pst-oc-paper", storage=search.st.open_storage(storage)
    )
    done = [t for t in study.trials if t.state.is_finished()]
    assert len(done) == 400 and {t.user_attrs["worker"] for t in done}
    for t in done[:50]:
        assert set(t.constraints) == {"norms", "simulation"}
        d = t.user_attrs["design"]
        if t.state == optuna.trial.TrialState.COMPLETE:
            assert t.values == [d["engine_energy_kj"], d["cost"]]
            assert d["feasible"] == all(v <= 0 for v in t.constraints.values())
    best = study.best_trials  # optuna's own feasible front
    assert {round(t.values[0], 6) for t in best} == {
        round(v, 6)
        for v in results.pareto_front(trials, spec.objective_columns)["engine_energy_kj"]
    }


def test_a_seeded_study_repeats_exactly(small, tmp_path):
    spec, _ = small
    frames = []
    for k in range(2):
        storage = str(tmp_path / f"run{k}" / "study.journal")
        search.run_search(spec, storage, trials=48)
        frames.append(search.trials_frame(spec, storage).drop(columns=["finished_s"]))
    pd.testing.assert_frame_equal(frames[0], frames[1])


def test_trials_count_earlier_runs_and_a_changed_space_is_refused(small, tmp_path):
    spec, _ = small
    storage = str(tmp_path / "study.journal")
    assert search.run_search(spec, storage, trials=40)["finished_now"] == 40
    again = search.run_search(spec, storage, trials=72)
    assert again["finished_now"] == 32 and again["trials"] == 72
    assert search.run_search(spec, storage, trials=50)["finished_now"] == 0
    changed = parse_study(
        spec.text.replace("[0.5, 1.5]", "[0.5, 1.4]"),
        str(spec.path),
        base=spec.path.parent,
        path=spec.path,
    )
    with pytest.raises(InputError, match="different design space"):
        search.run_search(changed, storage, trials=80)


def test_sqlite_storage_and_nsga2(small, tmp_path):
    spec, _ = small
    nsga = parse_study(
        spec.text.replace('sampler = "tpe"', 'sampler = "nsga2"'),
        str(spec.path),
        base=spec.path.parent,
        path=spec.path,
    )
    url = f"sqlite:///{tmp_path / 'study.db'}"
    out = search.run_search(nsga, url, trials=32)
    frame = search.trials_frame(nsga, url)
    assert out["trials"] == len(frame) == 32 and frame["feasible"].any()


def test_two_worker_processes(small, tmp_path):
    spec, _ = small
    storage = str(tmp_path / "study.journal")
    out = search.run_search(spec, storage, trials=96, workers=2)
    frame = search.trials_frame(spec, storage)
    assert out["workers"] == 2 and len(frame) == 96 and frame["trial"].is_unique
    study = optuna.load_study(
        study_name="small-pst:pst-oc-paper", storage=search.st.open_storage(storage)
    )
    assert len({t.user_attrs["worker"] for t in study.trials}) == 2


# --- command line --------------------------------------------------------------------------------


def cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "pstopt.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        check=False,
    )


def test_cli_run_writes_the_results_folder(tmp_path):
    out = tmp_path / "res"
    r = cli("study", "run", str(SMALL), "--trials", "64", "--out", str(out), "--no-progress")
    assert r.returncode == 0, r.stderr
    assert f"wrote {out / 'trials.csv'}" in r.stdout
    trials = pd.read_csv(out / "trials.csv")
    pareto = pd.read_csv(out / "pareto.csv")
    assert len(trials) == 64 and list(pareto.columns) == list(trials.columns)
    for col in (
        "architecture",
        "unit1",
        "unit2",
        "gear_ratio_1",
        "gear_ratio_2",
        "axle_ratio",
        "engine_speed_rpm",
        "topology",
        "sun_teeth",
        "planet_teeth",
        "ring_teeth",
        "planetary_ratio",
        "split_ratio_1",
        "split_ratio_2",
        "engine_energy_kj",
        "efficiency",
        "cost",
        "fuel_kg",
        "displacement_cc",
        "mass_kg",
        "feasible",
        "reason",
        "binds",
    ):
        assert col in trials.columns, col
    assert pareto["feasible"].all() and len(pareto) >= 1
    assert (out / "study.toml").read_text() == SMALL.read_text()
    meta = json.loads((out / "run.json").read_text())
    assert meta["trials"] == 64 and meta["sampler"] == "tpe" and meta["evaluations"] <= 64
    # optuna-dashboard reads the same file: it is a plain optuna journal storage.
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    names = optuna.get_all_study_names(
        JournalStorage(JournalFileBackend(str(out / "study.journal")))
    )
    assert names == ["small-pst:pst-oc-paper"]


def test_cli_bad_input_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SMALL.read_text().replace("trials = 400", "trials = 0"))
    r = cli("study", "run", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [
        f"error: {bad}:{next(i + 1 for i, l in enumerate(bad.read_text().splitlines()) if l.startswith('trials'))}: "
        "search.trials: must be >= 1 (found 0)"
    ]
    r = cli("study", "check", str(SMALL))
    assert r.returncode == 0 and "ruled out as unit2: S90-042" in r.stdout


def test_optuna_dashboard_opens_the_study_store(small_search):
    """The real optuna-dashboard server, pointed at a study's journal file, lists its study and
    serves its trials with the decoded design in the user attributes."""
    import shutil
    import socket
    import time
    import urllib.request

    exe = shutil.which("optuna-dashboard") or str(Path(sys.executable).parent / "optuna-dashboard")
    if not Path(exe).exists():
        pytest.skip("optuna-dashboard is not installed (pip install 'pstopt[dashboard]')")
    _, _, storage = small_search
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen(
        [exe, storage, "--host", "127.0.0.1", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline, studies = time.monotonic() + 30.0, None
        while studies is None and time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/studies", timeout=2) as r:
                    studies = json.load(r)["study_summaries"]
            except OSError:
                time.sleep(0.3)
        assert studies is not None, "optuna-dashboard did not answer within 30 s"
        assert [s["study_name"] for s in studies] == ["small-pst:pst-oc-paper"]
        sid = studies[0]["study_id"]
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/studies/{sid}", timeout=10) as r:
            detail = json.load(r)
        trials = detail["trials"]
        assert len(trials) == 400
        keys = {a["key"] for a in trials[0]["user_attrs"]}
        assert "design" in keys, keys
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_a_small_seeded_study_finds_a_pst_saving_over_5_percent_in_both_models(
    small_grid, tmp_path
):
    """The property behind the default study's result, on a run small enough for a test.

    The bundled small-pst applies Eq. (7) (constraint mechanical_point) and fixes i_I = 20, so
    no ring reverses in a gear and it cannot get there: its exhaustive grid's best saves about
    1 %. With Eq. (7) dropped and i_I free in the default study's bounds (8-60), its seeded
    search (seed 3, 96 trials, three batches) finds designs that drive past the low gear's full
    mechanical point: the best feasible one uses over 5 % less engine energy than paper-pst in
    the quasi-static scorer and, re-run, saves in the dynamic model too, which it follows within
    every limit. (Seeds 1-5 gave 6.2-6.9 % after 96 trials before 2026-12-20.)"""
    from pstopt.simulate.dynamic import DynamicScenario, run_dynamic

    cat = load_catalog()
    paper = cat.design("paper-pst")
    scenario = Scenario.build(
        cat.cycle("paper-120s"), cat.vehicle("paper-10t"), cat.engine(paper.engine)
    )
    paper_kj = simulate_batch(batch_from_designs([paper], cat), scenario)["engine_energy_kj"].iloc[
        0
    ]
    grid, _ = small_grid
    assert 1 - grid.loc[grid["feasible"], "engine_energy_kj"].min() / paper_kj < 0.05

    text = SMALL.read_text()
    objectives = 'objectives = ["engine_energy", "cost"]'
    for old, new in (
        (objectives, objectives + '\nconstraints = ["norms", "simulation"]'),
        ("gear_ratio_1 = 20.0", "gear_ratio_1 = [8.0, 60.0]"),
    ):
        assert old in text, old
        text = text.replace(old, new)
    spec = parse_study(text, str(SMALL), base=SMALL.parent, path=SMALL)
    storage = str(tmp_path / "study.journal")
    search.run_search(spec, storage, trials=96)
    trials = search.trials_frame(spec, storage)
    ranked = trials[trials["feasible"].astype(bool)].sort_values("engine_energy_kj")
    assert 1 - ranked["engine_energy_kj"].iloc[0] / paper_kj > 0.05
    # The quasi-static scorer does not see a shift's transients: re-run the five best in the
    # dynamic model, which may rule some out (a unit's speed overshooting its limit by a hair
    # at a downshift); one of them must save over 5 % there too, within every limit.
    top = ranked.head(5).reset_index(drop=True)
    found = [
        replace(
            paper,
            name=f"found{k}",
            unit1=b["unit1"],
            unit2=b["unit2"],
            gearbox_ratios=(b["gear_ratio_1"], b["gear_ratio_2"]),
            axle_ratio=b["axle_ratio"],
            engine_speed_rpm=b["engine_speed_rpm"],
            planetary_ratio=b["planetary_ratio"],
            split_ratio_1=b["split_ratio_1"],
            split_ratio_2=b["split_ratio_2"],
        )
        for k, b in top.iterrows()
    ]
    designs = [paper, *found]
    batch = batch_from_designs(designs, cat)
    assert_allclose(
        simulate_batch(batch, scenario)["engine_energy_kj"].iloc[1:],
        top["engine_energy_kj"],
        rtol=1e-9,
    )  # the study scored what it stored
    dyn_scenario = DynamicScenario.build(
        cat.cycle("paper-120s"),
        cat.vehicle("paper-10t"),
        cat.engine(paper.engine),
        name="paper-120s",
    )
    dyn = run_dynamic(batch, dyn_scenario, cat.dynamic("default")).results.set_index("name")
    saving = 1 - dyn["engine_energy_kj"] / dyn.loc["paper-pst", "engine_energy_kj"]
    # (Seed 3's best designs keep Unit 2 near centre cruising in gear 2; with the engine
    # governor of before 2026-12-20, kp 0.04, the dynamic model rang there at +-55 rpm and
    # spent 3.7-4.7 % more than quasi-static; now 0.1-0.5 %.)
    good = [
        d.name
        for d, (_, row) in zip(found, top.iterrows())
        if dyn.loc[d.name, "feasible"]
        and saving[d.name] > 0.05
        and 1 - row["engine_energy_kj"] / paper_kj > 0.05
        and row["ring_reversed_s"] > 10.0
    ]
    assert good, (
        dyn[["feasible", "reasons", "engine_energy_kj"]].to_string(),
        top[["engine_energy_kj", "ring_reversed_s"]].to_string(),
    )


def test_a_study_scores_polynomial_units_with_their_losses(tmp_path):
    """A unit on the Eq. (19) polynomial loss model is scored by a study exactly as
    ``pstopt simulate`` scores it (``batch_from_designs`` carries its coefficients): before, the
    study's batch dropped them and such a unit ran without losses."""
    from pstopt.catalog import DEFAULT_CATALOG_DIR
    import shutil

    root = tmp_path / "catalog"
    shutil.copytree(DEFAULT_CATALOG_DIR, root)
    units = (root / "units.csv").read_text().splitlines(keepends=True)
    units = [
        line.replace(",pourmovahed-1992,", ",poly-s90-075-synthetic,")
        if line.startswith("S90-075,")
        else line
        for line in units
    ]
    (root / "units.csv").write_text("".join(units))
    text = SMALL.read_text().replace(
        'name = "small-pst"', f'name = "small-pst"\ncatalog = "{root}"'
    )
    spec = parse_study(text, str(SMALL), base=SMALL.parent, path=SMALL)
    space = Space.build(spec)
    assert space.poly is not None
    rng = np.random.default_rng(4)
    n = 12
    k75 = space.choices["pst-oc-paper"]["unit2"].index("S90-075")
    coords = {
        "unit1": np.zeros(n, int),
        "unit2": np.full(n, k75),
        **{p.name: rng.random(n) for p in space.params("pst-oc-paper") if p.kind == "position"},
    }
    if "topology" in {p.name for p in space.params("pst-oc-paper")}:
        coords["topology"] = np.zeros(n, int)
    designs = decode(space, "pst-oc-paper", coords)
    scored = evaluate(space, designs)
    ok = scored["simulated"].to_numpy(bool)
    assert ok.sum() >= 3
    cat = load_catalog(root)
    rows = scored[ok]
    from pstopt.domain import Design

    given = [
        Design(
            name=str(i),
            architecture="pst-oc-paper",
            unit1=r.unit1,
            unit2=r.unit2,
            gearbox_ratios=(r.gear_ratio_1, r.gear_ratio_2),
            axle_ratio=r.axle_ratio,
            planetary_ratio=r.planetary_ratio,
            split_ratio_1=r.split_ratio_1,
            split_ratio_2=r.split_ratio_2,
            engine=spec.engine,
            engine_speed_rpm=r.engine_speed_rpm,
        )
        for i, r in rows.iterrows()
    ]
    cycle, weight = spec.cycles[0]
    direct = simulate_batch(
        batch_from_designs(given, cat),
        Scenario.build(cat.cycle(cycle), cat.vehicle(spec.vehicle), cat.engine(spec.engine)),
    )
    assert_allclose(
        rows["engine_energy_kj"].to_numpy(),
        weight * direct["engine_energy_kj"].to_numpy(),
        rtol=1e-9,
    )
    assert (rows["loss_unit2_torque_kj"] > 0).all() and (rows["loss_unit2_flow_kj"] > 0).all()


# --- allocation across architectures, no trial on an empty interval --------------------------------


@pytest.fixture(scope="module")
def both():
    """The small study with the HST too (i_I free, 4 grid points): 64 HST, 2048 PST grid points."""
    spec = load_study(SMALL)
    text = (
        spec.text.replace(
            'architectures = ["pst-oc-paper"]', 'architectures = ["hst", "pst-oc-paper"]'
        )
        .replace('name = "small-pst"', 'name = "small-both"')
        .replace("gear_ratio_1 = 20.0", "gear_ratio_1 = [8.0, 40.0]")
        .replace("points = 10", "points = 4")
    )
    spec = parse_study(text, str(spec.path), base=spec.path.parent, path=spec.path)
    return spec, Space.build(spec)


def test_trials_are_split_by_the_size_of_each_space(both, default_space):
    _, space = both
    assert search.space_sizes(space) == {"hst": 64, "pst-oc-paper": 2048}
    # one batch (32) at least, then in proportion, the HST at most its 64 grid points
    assert search.split_trials(space, 96) == {"hst": 32, "pst-oc-paper": 64}
    assert search.split_trials(space, 3000) == {"hst": 64, "pst-oc-paper": 2936}
    assert search.split_trials(space, 40) == {"hst": 20, "pst-oc-paper": 20}  # not even the floors
    # a store that holds more of one than its share: the others get the rest, total exact
    assert search.split_trials(space, 100, {"hst": 60, "pst-oc-paper": 0}) == {
        "hst": 60,
        "pst-oc-paper": 40,
    }
    assert search.split_trials(space, 50, {"hst": 60, "pst-oc-paper": 10}) == {
        "hst": 60,
        "pst-oc-paper": 10,
    }
    for total in (1, 7, 64, 999, 12345):
        assert sum(search.split_trials(space, total).values()) == total
    # the default study searched one design per trial (NSGA-II, batch 64): the HST's 1225 points
    # get one population, no longer 218 % of them
    text = (
        DEFAULT.read_text()
        .replace('inner = "de"', 'inner = "none"')
        .replace("batch = 128", "batch = 64")
    )
    one_level = Space.build(parse_study(text, str(DEFAULT), base=DEFAULT.parent, path=DEFAULT))
    shares = search.split_trials(one_level, 8000)
    assert shares == {"hst": 64, "pst-oc-paper": 7936}
    assert search.split_trials(one_level, 2340, {"hst": 1984, "pst-oc-paper": 0}) == {
        "hst": 1984,
        "pst-oc-paper": 356,
    }
    # two-level (the default study): shares by the number of cells, revisits in proportion
    assert search.space_sizes(default_space) == {"hst": 25, "pst-oc-paper": 70}
    assert search.split_trials(default_space, 95) == {"hst": 25, "pst-oc-paper": 70}
    assert search.split_trials(default_space, 190) == {"hst": 50, "pst-oc-paper": 140}


def test_architectures_take_turns_and_a_resumed_study_tops_up_to_its_shares(both, tmp_path):
    spec, space = both
    storage = str(tmp_path / "study.journal")
    out = search.run_search(spec, storage, trials=96)
    frame = search.trials_frame(spec, storage)
    assert out["trials"] == len(frame) == 96
    assert frame["architecture"].value_counts().to_dict() == {"hst": 32, "pst-oc-paper": 64}
    # interleaved: the first two batches finished hold both architectures (a study stopped
    # after them has explored each); before, each worker ran its whole HST share first
    assert set(frame["architecture"].iloc[:64]) == {"hst", "pst-oc-paper"}
    again = search.run_search(spec, storage, trials=160)
    frame = search.trials_frame(spec, storage)
    assert again["trials"] == len(frame) == 160 and again["finished_now"] == 64
    assert frame["architecture"].value_counts().to_dict() == search.split_trials(space, 160)
    # nothing on an empty interval: every trial was simulated
    assert frame["simulated"].all()


def test_no_coordinates_decode_to_an_empty_interval(default_space, eq7_space):
    """The PST's gears and i_o look ahead (i2 within its bounds, an i1 for the ring reversed):
    random positions anywhere in the default study's space, with and without Eq. (7), and the
    grid's corners all decode inside the norms, and the designs still meet them."""
    rng = np.random.default_rng(7)
    for space in (default_space, eq7_space):
        params = space.params("pst-oc-paper")
        m = 20_000
        coords = {
            p.name: rng.integers(len(p.choices), size=m)
            if p.kind == "choice"
            else np.clip(rng.uniform(-0.1, 1.1, m), 0.0, 1.0)
            for p in params
        }
        d = decode(space, "pst-oc-paper", coords)
        assert (d["norm_violation"] <= 0).all(), d.loc[d["norm_violation"] > 0, "norm_reason"]
        v = space.vehicle
        i_o = d["planetary_ratio"].to_numpy()
        low, high = (
            (d["gear_ratio_1"] * d["axle_ratio"]).to_numpy(),
            (d["gear_ratio_2"] * d["axle_ratio"]).to_numpy(),
        )
        units = space.unit_data
        n1 = d["unit1"].map(units["max_speed_rpm"]).to_numpy(float) * np.pi / 30
        i1 = d["split_ratio_1"].to_numpy()
        rev = intervals.pst_split_ratio_1_min_reversed(
            v, n1, i_o, low, high, engine_speed=d["engine_speed_rpm"].to_numpy() * np.pi / 30
        )
        assert (i1 >= rev * (1 - 1e-9)).all()
        lo2, hi2 = space.variable("split_ratio_2").low, space.variable("split_ratio_2").high
        assert d["split_ratio_2"].between(lo2 * (1 - 1e-12), hi2 * (1 + 1e-12)).all()


# --- the two-level search: a trial per cell, its ratios by the inner search -----------------------


def _two_level_text(trials=8, generations=12, name="small-de"):
    return (
        SMALL.read_text()
        .replace('name = "small-pst"', f'name = "{name}"')
        .replace(
            'sampler = "tpe"', f'sampler = "tpe"\ninner = "de"\ninner_generations = {generations}'
        )
        .replace("trials = 400", f"trials = {trials}")
        .replace("batch = 32", "batch = 8")
    )


@pytest.fixture(scope="module")
def two_level(tmp_path_factory):
    folder = tmp_path_factory.mktemp("two-level")
    path = folder / "small-de.toml"
    path.write_text(_two_level_text())
    spec = load_study(path)
    storage = str(folder / "study.journal")
    summary = search.run_search(spec, storage)
    return (
        spec,
        search.build_space(spec),
        storage,
        summary,
        search.trials_frame(spec, storage),
        search.designs_frame(spec, storage),
    )


def test_two_level_visits_every_cell_once_and_matches_the_brute_force_grid(two_level, small_grid):
    """Against the exhaustive grid of the same space (10 points per ratio): every cell's best
    energy is within 0.5 % of the grid's best in that cell (or below: the inner search is not
    tied to grid points), and so are the best design and the front's hypervolume."""
    spec, space, _, summary, trials, designs = two_level
    grid, _ = small_grid
    cells = search.space_cells(space, "pst-oc-paper")
    assert len(cells) == len(trials) == 8 and summary["trials"] == 8
    assert sorted(trials["unit1"] + "/" + trials["unit2"] + "/" + trials["topology"]) == sorted(
        c.label for c in cells
    )
    key = ["unit1", "unit2", "topology"]
    best_grid = grid[grid["feasible"]].groupby(key)["engine_energy_kj"].min()
    best_search = trials[trials["feasible"].astype(bool)].set_index(key)["engine_energy_kj"]
    assert set(best_search.index) == set(best_grid.index)
    assert (best_search / best_grid.loc[best_search.index] - 1 <= 0.005).all()
    comparison = results.compare_to_grid(trials, grid, spec.objective_columns)
    assert comparison["best_gap"] <= 0.005 and comparison["hypervolume_ratio"] >= 0.99
    # the population: every design of each visit, the trial's design its best feasible one
    assert (
        len(designs)
        == summary["designs"]
        == sum(
            search.inner.population_size(3) * (1 + g)
            for g in designs.groupby("trial")["generation"].max()
        )
    )
    for number, pop in designs.groupby("trial"):
        row = trials[trials["trial"] == number].iloc[0]
        feasible = pop[pop["feasible"]]
        assert row["engine_energy_kj"] == feasible["engine_energy_kj"].min()
        assert (pop["unit1"] == row["unit1"]).all() and (pop["unit2"] == row["unit2"]).all()
        # decoded again from the positions: the stored design's ratios
        at = pop.loc[feasible["engine_energy_kj"].idxmin()]
        for col in ("gear_ratio_2", "planetary_ratio", "split_ratio_2"):
            assert at[col] == pytest.approx(row[col], rel=1e-12), col


def test_two_level_scores_designs_as_a_direct_evaluation(two_level):
    """A population row scored again on its own (decoded from its positions, simulated by the
    numpy reference) gives the stored energy: the side table is what was simulated."""
    spec, space, _, _, _, designs = two_level
    rows = designs[designs["simulated"]].iloc[::97]
    from pstopt.sizing.decode import DESIGN_COLUMNS

    again = evaluate(
        space,
        rows.reset_index(drop=True)[list(DESIGN_COLUMNS)].assign(
            norm_violation=0.0, norm_reason="", binds=""
        ),
        backend="numpy",
    )
    assert_allclose(again["engine_energy_kj"], rows["engine_energy_kj"], rtol=1e-9)
    assert (again["feasible"].to_numpy() == rows["feasible"].to_numpy()).all()


def test_a_seeded_two_level_study_repeats_and_resumes_with_revisits(two_level, tmp_path):
    spec, space, storage, _, trials, designs = two_level
    other = str(tmp_path / "study.journal")
    search.run_search(spec, other)
    pd.testing.assert_frame_equal(
        trials.drop(columns=["finished_s"]),
        search.trials_frame(spec, other).drop(columns=["finished_s"]),
    )
    pd.testing.assert_frame_equal(designs, search.designs_frame(spec, other))
    # more trials than cells: the sampler's cells visited again, each with a fresh seed
    again = search.run_search(spec, other, trials=12)
    assert again["finished_now"] == 4 and again["trials"] == 12
    frame = search.trials_frame(spec, other)
    assert len(frame) == 12 and frame["trial"].is_unique
    assert len(search.designs_frame(spec, other)) == again["designs"]


# --- the general decoder's look-ahead and the cell screening: the short cuts against brute force --


@pytest.fixture(scope="module")
def architectures_space():
    return Space.build(load_study("architectures"))


@pytest.mark.parametrize("arch", ["pst-ic-carrier-out", "cpd-two-ring"])
def test_any_candidate_is_the_full_broadcast(architectures_space, arch):
    """The decoder tries tooth-set candidates in blocks on what has no fit yet
    (``space._any_candidate``): the same answer as judging every (design, candidate) pair in
    one broadcast, on decoded designs' gears, for candidates that fit some and not others."""
    from pstopt.sizing import decode as sp

    space = architectures_space
    rng, m = np.random.default_rng(3), 40
    coords = random_positions(space, arch, m, rng)
    d = decode(space, arch, coords)
    units = sp._chosen_units(space, space.choices[arch], coords)
    ctx = sp._General(
        space,
        space.architecture(arch),
        (units.displacement1, units.displacement2),
        (units.max_speed1, units.max_speed2),
        d["engine_speed_rpm"].to_numpy() * np.pi / 30,
    )
    # gears spread around the decoded ones (some fit no candidate), 12 buildable ratios each
    g1 = (d["gear_ratio_1"] * d["axle_ratio"]).to_numpy()[:, None] * rng.uniform(0.5, 1.5, (m, 3))
    g2 = (d["gear_ratio_2"] * d["axle_ratio"]).to_numpy()[:, None] * rng.uniform(0.5, 1.5, (m, 3))
    table = space.teeth["sun-on-s"].planetary_ratio
    cands = {"planetary_ratio": rng.choice(table, 12)}
    if arch == "cpd-two-ring":
        cands["planetary_ratio_2"] = rng.choice(table, 12)
    rows = np.arange(m)
    fast = sp._any_candidate(ctx, rows, (g1, g2), cands)
    brute = (
        ctx.at(2)
        .feasible({k: v[None, None, :] for k, v in cands.items()}, (g1[..., None], g2[..., None]))
        .any(-1)
    )
    assert fast.shape == brute.shape == (m, 3)
    assert 0 < brute.sum() < brute.size  # both answers occur
    assert (fast == brute).all()


def test_cells_screened_in_blocks_are_those_of_every_probe(architectures_space):
    """``inner.cells`` probes in blocks, each on the cells not yet filled: the same cells as
    decoding every probe of every cell (a cell is kept if any probe meets the norms)."""
    from scipy.stats import qmc

    from pstopt.studies import inner

    space, arch = architectures_space, "pst-oc-carrier-unit"
    every = inner.all_cells(space, arch)
    d = len(inner.position_params(space, arch))
    probe = np.vstack(
        [qmc.Sobol(d, scramble=False).random(inner.PROBE_POINTS), np.zeros(d), np.ones(d)]
    )
    coords = inner._coords(
        space,
        arch,
        np.repeat(np.arange(len(every)), len(probe)),
        every,
        np.tile(probe, (len(every), 1)),
    )
    ok = (
        (decode(space, arch, coords)["norm_violation"].to_numpy() <= 0)
        .reshape(len(every), len(probe))
        .any(1)
    )
    kept = [c.label for c in inner.cells(space, arch)]
    assert kept == [c.label for c, k in zip(every, ok) if k]
    assert 0 < len(kept) < len(every)  # some cells are empty


def test_two_level_designs_table_is_its_positions_decoded(two_level):
    """The designs table keeps the design columns as decoded when scored: decoding its
    positions again gives every column, bit for bit."""
    from pstopt.studies import inner
    from pstopt.sizing.decode import DESIGN_COLUMNS

    spec, space, _, _, _, designs = two_level
    arch = "pst-oc-paper"
    by_label = {c.label: c for c in search.space_cells(space, arch)}
    labels = (designs["unit1"] + "/" + designs["unit2"] + "/" + designs["topology"]).to_numpy()
    order = list(dict.fromkeys(labels))
    which = np.array([order.index(label) for label in labels])
    names = [p.name for p in inner.position_params(space, arch)]
    again = decode(
        space,
        arch,
        inner._coords(space, arch, which, [by_label[c] for c in order], designs[names].to_numpy()),
    )
    pd.testing.assert_frame_equal(
        again[list(DESIGN_COLUMNS)],
        designs[list(DESIGN_COLUMNS)].reset_index(drop=True),
        check_exact=True,
        check_dtype=False,
    )


def test_bench_against_ten_times_the_budget(tmp_path):
    """``pstopt bench --against budget`` on a small two-level study: the reference scores each
    visit for ten times the generations (1 -> 19); the same cells with the same seeds, its first
    generations are the base's, so no best of the base (overall, per family, per architecture)
    can beat the reference's, and the reference scores more designs."""
    from pstopt.studies import bench

    path = tmp_path / "small-de.toml"
    path.write_text(_two_level_text(trials=8, generations=1))
    spec = load_study(path)
    assert bench.scaled_budget(spec, 10).search.inner_generations == 19
    one_level = parse_study(SMALL.read_text(), str(SMALL), base=SMALL.parent, path=SMALL)
    assert bench.scaled_budget(one_level, 10).search.trials == 4000
    f = bench.measure_budget(str(path))
    assert f["trials"] == f["reference_trials"] == 8
    assert f["reference_designs"] > f["designs"] == 8 * search.inner.population_size(3) * 2
    for c in [f["all"], *f["by_family"].values(), *f["by_architecture"].values()]:
        assert c["best_gap"] >= 0.0
    assert set(f["by_architecture"]) == {"pst-oc-paper"}


# --- the second planetary's teeth (compound layouts) ----------------------------------------------

COMPOUND = """
name = "small-cpd"
vehicle = "paper-10t"
engine = "jd-4045-90kw"
architectures = ["pst-oc-paper", "cpd-two-ring"]
units = ["S90-075", "S90-100", "S90-130"]
objectives = ["engine_energy", "cost"]
constraints = ["norms", "simulation"]

[cycles]
paper-120s = 1.0

[variables]
gear_ratio_1 = [8.0, 60.0]
gear_ratio_2 = [1.5, 15.0]
engine_speed_rpm = 2200.0
planetary_ratio = [0.2, 6.0]
split_ratio_1 = [0.3, 5.0]
split_ratio_2 = [0.3, 5.0]

[planetary]
topologies = ["sun-on-s", "ring-on-s"]

[search]
sampler = "random"
seed = 5
trials = 24
workers = 1
batch = 12
"""
TEETH = {
    "planetary_ratio": ("sun_teeth", "planet_teeth", "ring_teeth"),
    "planetary_ratio_2": ("sun_teeth_2", "planet_teeth_2", "ring_teeth_2"),
}
TEETH_2 = list(TEETH["planetary_ratio_2"])


def _check_teeth(frame, *, old_rows=None, rtol=0.0):
    """Each planetary's teeth in a trials table: a tooth set the rules allow giving the row's
    i_o exactly (sizing/planetary.py: z_R / z_S with the sun on the S shaft, z_S / z_R with
    the ring there; ``rtol``: pareto.csv's 10 digits); NaN where the design has no such
    planetary (and in ``old_rows``)."""
    sets = tooth_sets(load_catalog().planetary_rules)
    allowed = set(zip(sets.sun, sets.planet, sets.ring))
    old = np.zeros(len(frame), bool) if old_rows is None else np.asarray(old_rows, bool)
    sun_on_s = (frame["topology"] == "sun-on-s").to_numpy()
    for ratio, cols in TEETH.items():
        i_o = frame[ratio].to_numpy(float)
        z = frame[list(cols)].to_numpy(float)
        has = np.isfinite(i_o) & ~(old & (ratio == "planetary_ratio_2"))
        assert np.isnan(z[~has]).all(), ratio
        assert np.isfinite(z[has]).all(), ratio
        assert all(tuple(t) in allowed for t in z[has].astype(int)), ratio
        built = np.where(sun_on_s, z[:, 2] / z[:, 0], z[:, 0] / z[:, 2])
        np.testing.assert_allclose(built[has], i_o[has], rtol=rtol, atol=0)
    second = np.isfinite(frame["planetary_ratio_2"].to_numpy(float))
    assert (second == (frame["architecture"] == "cpd-two-ring").to_numpy()).all()


def test_a_compound_study_writes_both_planetaries_teeth(tmp_path):
    """trials.csv, trials.parquet, pareto.csv (and the frame read back) carry sun_teeth_2,
    planet_teeth_2, ring_teeth_2 beside the first planetary's: the compound's tooth set of its
    planetary_ratio_2, NaN for the single-planetary PST."""
    path = tmp_path / "small-cpd.toml"
    path.write_text(COMPOUND)
    spec = load_study(path)
    storage = str(tmp_path / "res" / "study.journal")
    search.run_search(spec, storage)
    frame = search.trials_frame(spec, storage)
    paths = results.write_results(tmp_path / "res", spec, frame, {"mode": "search"})
    tables = {
        "trials.csv": pd.read_csv(paths["trials_csv"]),
        "trials.parquet": pd.read_parquet(paths["trials"]),
        "read_results": results.read_results(tmp_path / "res")[1],
    }
    for name, table in tables.items():
        assert len(table) == 24 and set(table["architecture"]) == {"pst-oc-paper", "cpd-two-ring"}
        cols = list(table.columns)
        k = cols.index("ring_teeth")
        assert cols[k + 1 : k + 4] == TEETH_2, name  # beside the first planetary's
        _check_teeth(table)
    pareto = pd.read_csv(paths["pareto"])
    assert list(pareto.columns) == list(tables["trials.csv"].columns) and len(pareto)
    _check_teeth(pareto, rtol=1e-9)


def test_a_store_written_without_the_second_teeth_resumes_and_reads(tmp_path, monkeypatch):
    """A two-level compound study whose store was written before the second planetary's teeth
    were stored (the old STORED_COLUMNS and POPULATION_DESIGN while it ran): its trials read
    with those columns NaN and otherwise as a store of today's; its designs table (every
    population) gets them from each design's stored i_o, the same as today's store; resumed,
    its new trials carry them, and the table writes and reads back."""
    from pstopt.studies import inner

    text = (
        COMPOUND.replace(
            'sampler = "random"', 'sampler = "random"\ninner = "de"\ninner_generations = 1'
        )
        .replace("trials = 24", "trials = 4")
        .replace("batch = 12", "batch = 2")
    )
    path = tmp_path / "small-cpd-de.toml"
    path.write_text(text)
    spec = load_study(path)
    old, new = str(tmp_path / "old" / "study.journal"), str(tmp_path / "new.journal")
    with monkeypatch.context() as m:  # a writer from before the columns
        m.setattr(
            search, "STORED_COLUMNS", tuple(c for c in search.STORED_COLUMNS if c not in TEETH_2)
        )
        m.setattr(
            inner,
            "POPULATION_DESIGN",
            tuple(c for c in inner.POPULATION_DESIGN if c not in TEETH_2),
        )
        search.run_search(spec, old)
    search.run_search(spec, new)
    drop = ["finished_s", *TEETH_2]
    before, today = search.trials_frame(spec, old), search.trials_frame(spec, new)
    assert list(before.columns) == list(today.columns)
    assert before[TEETH_2].isna().all().all() and today["sun_teeth_2"].notna().any()
    pd.testing.assert_frame_equal(before.drop(columns=drop), today.drop(columns=drop))
    _check_teeth(before, old_rows=np.ones(len(before), bool))
    designs_before, designs_today = search.designs_frame(spec, old), search.designs_frame(spec, new)
    assert (designs_before["architecture"] == "cpd-two-ring").any()
    pd.testing.assert_frame_equal(designs_before, designs_today, check_exact=True)
    _check_teeth(designs_before)
    # resumed by today's code: the new visits carry the teeth, the old ones stay NaN
    search.run_search(spec, old, trials=8)
    search.run_search(spec, new, trials=8)
    resumed, today = search.trials_frame(spec, old), search.trials_frame(spec, new)
    assert len(resumed) == 8 and list(resumed.columns) == list(today.columns)
    was_old = np.array(
        [
            (s, t) in set(zip(before["study"], before["trial"]))
            for s, t in zip(resumed["study"], resumed["trial"])
        ]
    )
    assert 0 < was_old.sum() < len(resumed)
    _check_teeth(resumed, old_rows=was_old)
    pd.testing.assert_frame_equal(resumed.drop(columns=drop), today.drop(columns=drop))
    pd.testing.assert_frame_equal(resumed.loc[~was_old, TEETH_2], today.loc[~was_old, TEETH_2])
    out = tmp_path / "old"
    results.write_results(out, spec, resumed, {"mode": "search", "storage": old})
    _, read, _, meta = results.read_results(out)
    assert "rebuilt" not in meta
    pd.testing.assert_frame_equal(read, results.frame_as_stored(resumed), check_exact=True)


def test_a_study_scores_with_its_own_catalogues_control_settings(catalog_copy):
    """A study with its own catalogue and ``control = "best-speed"`` scores on that catalogue's
    control.toml: candidate speeds 450 rpm apart instead of 50 give other fuel (the coarser grid
    burns at least as much), and exactly what run_control gives with those settings."""
    from pstopt.simulate.control import ControlSettings, run_control
    from pstopt.simulate.batch import batch_from_table

    path = catalog_copy / "control.toml"
    path.write_text(path.read_text().replace("speed_step_rpm = 50.0", "speed_step_rpm = 450.0"))
    text = SMALL.read_text().replace(
        'objectives = ["engine_energy", "cost"]',
        'objectives = ["engine_energy", "cost"]\ncontrol = "best-speed"'
        f'\ncatalog = "{catalog_copy}"',
    )
    assert 'control = "best-speed"' in text
    own = Space.build(parse_study(text, str(SMALL), base=SMALL.parent, path=SMALL))
    embedded = Space.build(
        parse_study(
            text.replace(f'\ncatalog = "{catalog_copy}"', ""),
            str(SMALL),
            base=SMALL.parent,
            path=SMALL,
        )
    )
    designs = random_designs(own, "pst-oc-paper", 40, seed=4)
    designs = designs[designs["norm_violation"] == 0].head(6).reset_index(drop=True)
    assert len(designs) >= 3
    coarse = evaluate(own, designs)["fuel_kg"].to_numpy()
    fine = evaluate(embedded, designs)["fuel_kg"].to_numpy()
    settings = ControlSettings.of(own.catalog)
    assert settings.speed_step_rpm == 450.0
    _, _, scenario = own.scenarios[0]
    direct = (
        run_control(
            batch_from_table(designs, own, own.architecture),
            scenario,
            "best-speed",
            settings=settings,
        )
        .results["fuel_kg"]
        .to_numpy()
    )
    assert_allclose(coarse, direct, rtol=1e-12)
    assert np.all(coarse >= fine * (1 - 1e-12)) and np.any(coarse > fine * (1 + 1e-6))
