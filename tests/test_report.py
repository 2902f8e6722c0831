"""``pstopt report``: a self-contained HTML page and Markdown with the front, the table, the
traces (quasi-static and dynamic), the convergence and the sources; rendered by a real headless
Chromium when one is installed."""

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from conftest import skip_or_fail

from pstopt.catalog import load_catalog
from pstopt.reports.report import binding_counts, build_report, dynamic_table
from pstopt.sizing.design_table import DESIGN_COLUMNS
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.quasistatic import Scenario, simulate_batch
from pstopt.studies import results, search
from pstopt.studies.grid import run_grid
from pstopt.studies.space import Space
from pstopt.studies.study import STUDIES_DIR, load_study

SMALL = STUDIES_DIR / "small-pst.toml"
CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    spec = load_study(SMALL)
    storage = str(root / "res" / "study.journal")
    summary = search.run_search(spec, storage, trials=96)
    results.write_results(
        root / "res",
        spec,
        search.trials_frame(spec, storage),
        {"mode": "search", "sampler": "tpe", "seed": 3, "batch": 32, **summary},
    )
    small = load_study(SMALL)
    text = small.text.replace("points = 10", "points = 4")
    grid_spec = type(small)(**{**small.__dict__, "text": text, "grid_points": 4})
    frame, counts = run_grid(Space.build(grid_spec), backend="numpy")
    results.write_results(root / "grid", grid_spec, frame, {"mode": "grid", **counts})
    numbers = build_report(root / "res", root / "out", grid_dir=root / "grid")
    return root / "out", numbers


def test_report_files_and_numbers(report):
    out, numbers = report
    page = (out / "index.html").read_text()
    md = (out / "report.md").read_text()
    for title in (
        "Summary",
        "Pareto front",
        "Why: the best PST against paper-pst",
        "Time traces of the best designs",
        "Convergence",
        "Units the sizing norms rule out",
        "Data sources and models",
    ):
        assert f"<h2>{title}</h2>" in page and f"## {title}" in md
    assert "paper-pst" in md and "paper-hst" in md and "saving vs paper-pst" in md
    assert "pourmovahed-1992" in md and "torque norm Eq. (9)" in md
    # Self-contained: every image inline, nothing fetched.
    assert not re.search(r"""(src|href)=["'](?!data:)""", page)
    assert page.count("data:image/png;base64,") == len(numbers["figures"]) >= 5
    for fig in numbers["figures"]:
        assert Path(fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({Path(fig).name})" in md
    # What the report says the best PST saves is what trials.csv holds against the scorer's
    # paper-pst, and it says so in words (not against a target).
    trials = pd.read_csv(out.parent / "res" / "trials.csv")
    pst = trials["feasible"] & (trials["architecture"] == "pst-oc-paper")
    best = trials.loc[pst, "engine_energy_kj"].min()
    assert numbers["best_pst_energy_kj"] == pytest.approx(best, rel=1e-12)
    assert numbers["best_pst_saving"] == pytest.approx(
        1 - best / numbers["paper_pst_energy_kj"], rel=1e-12
    )
    summary = md.split("## Summary")[1].split("## ")[0]
    saved = numbers["paper_pst_energy_kj"] - best
    assert (
        f"{saved:.1f} kJ ({100 * numbers['best_pst_saving']:.2f} %) less than paper-pst "
        f"({numbers['paper_pst_energy_kj']:.1f} kJ)"
    ) in summary
    assert "less than paper-hst" in summary and "target" not in md
    assert numbers["grid"]["evaluation_share"] == pytest.approx(
        96 / numbers["grid"]["grid_evaluations"]
    )
    assert json.loads((out / "numbers.json").read_text())["rows"] == 96


def test_paper_designs_are_scored_by_the_study_scorer(report):
    """The report's paper-pst and paper-hst are what the scorer gives them directly on the
    study's one cycle (weight 1), and agree with the paper's Table 8 as closely as the model
    does (tests/test_quasistatic.py: efficiency and PST saving within 3 points)."""
    _, numbers = report
    cat = load_catalog()
    scenario = Scenario.build(
        cat.cycle("paper-120s"), cat.vehicle("paper-10t"), cat.engine("jd-4045-90kw")
    )
    direct = simulate_batch(
        batch_from_designs([cat.design("paper-hst"), cat.design("paper-pst")], cat), scenario
    ).set_index("name")
    for name in ("paper-pst", "paper-hst"):
        assert numbers[name.replace("-", "_") + "_energy_kj"] == pytest.approx(
            direct.loc[name, "engine_energy_kj"], rel=1e-12
        )
    saving = 1 - numbers["paper_pst_energy_kj"] / numbers["paper_hst_energy_kj"]
    assert abs(saving - (1 - 3941 / 4367)) <= 0.03  # Table 8: 9.8 %
    assert abs(direct.loc["paper-pst", "efficiency"] - 0.766) <= 0.03  # Table 8: 76.6 %


def test_dynamic_model_reruns_the_best_designs(report):
    out, numbers = report
    assert (out / "traces-dynamic.png").exists() and (out / "traces-quasistatic.png").exists()
    rows = numbers["dynamic"]
    assert len(rows) == 1 + min(3, numbers["pareto_rows"])  # paper-pst and the front's best
    first = rows[0]
    assert first["design"] == "paper-pst"
    assert first["quasi-static E_CE [kJ]"] == f"{numbers['paper_pst_energy_kj']:.1f}"
    qs, dyn = float(first["quasi-static E_CE [kJ]"]), float(first["dynamic E_CE [kJ]"])
    assert abs(dyn / qs - 1) < 0.03
    assert all(
        r["dynamic verdict"] == "feasible" or r["dynamic verdict"].startswith("infeasible: ")
        for r in rows
    )


def test_an_infeasible_dynamic_run_is_a_result_with_its_reasons():
    """The dynamic table reports a design the dynamic model rules out, with the limit it breaks."""
    results = pd.DataFrame(
        {
            "engine_energy_kj": [4400.0, 4100.0],
            "efficiency": [0.78, 0.8],
            "feasible": [True, False],
            "reasons": [[], ["unit 1 above its max speed (first at t = 3.0 s)"]],
        }
    )
    data = SimpleNamespace(
        dynamic=SimpleNamespace(results=results),
        traced=pd.DataFrame({"engine_energy_kj": [4380.0, 4090.0]}),
        labels=["paper-pst", "front #1"],
        reference="paper-pst",
        scoring=SimpleNamespace(scenarios=[("paper-120s", 1.0, None)]),
    )
    table = dynamic_table(data)
    assert table["dynamic verdict"].tolist() == [
        "feasible",
        "infeasible: unit 1 above its max speed (first at t = 3.0 s)",
    ]
    assert table["dynamic saving vs paper-pst"].tolist() == ["+0.00 %", "+6.82 %"]


def test_a_dynamic_run_that_ended_early_shows_no_saving():
    """A run the dynamic model ended (here: the relief valve held open) has no cycle energy:
    its energy is marked, its difference and saving are not computed (they would be ~96 %)."""
    results = pd.DataFrame(
        {
            "engine_energy_kj": [4396.5, 176.6],
            "efficiency": [0.78, 0.5],
            "feasible": [True, False],
            "completed": [True, False],
            "reasons": [[], ["relief valve open for more than 1 s"]],
        }
    )
    data = SimpleNamespace(
        dynamic=SimpleNamespace(results=results),
        traced=pd.DataFrame({"engine_energy_kj": [4380.6, 4066.1]}),
        labels=["paper-pst", "front #2"],
        reference="paper-pst",
        scoring=SimpleNamespace(scenarios=[("paper-120s", 1.0, None)]),
    )
    table = dynamic_table(data)
    assert table["dynamic E_CE [kJ]"].tolist() == ["4396.5", "176.6 (run ended)"]
    assert table["difference"].tolist()[1] == "-"
    assert table["dynamic saving vs paper-pst"].tolist() == ["+0.00 %", "-"]


@pytest.mark.parametrize(
    "scenarios, traced",
    [
        ([("paper-120s", 2.0, None)], {"engine_energy_kj": [8800.0]}),
        (
            [("paper-120s", 0.5, None), ("short-loading-40s", 0.5, None)],
            {"engine_energy_kj": [2800.0], "engine_energy_kj@paper-120s": [4400.0]},
        ),
    ],
)
def test_the_dynamic_table_compares_one_cycle_with_the_same_cycle(scenarios, traced):
    """The dynamic model runs the study's first cycle once; its energy is compared with the
    quasi-static energy of that cycle, not with the study's weighted sum over its cycles."""
    results = pd.DataFrame(
        {"engine_energy_kj": [4444.0], "efficiency": [0.78], "feasible": [True], "reasons": [[]]}
    )
    data = SimpleNamespace(
        dynamic=SimpleNamespace(results=results),
        traced=pd.DataFrame(traced),
        labels=["front #1"],
        reference="paper-pst",
        scoring=SimpleNamespace(scenarios=scenarios),
    )
    table = dynamic_table(data)
    assert table["quasi-static E_CE [kJ]"].tolist() == ["4400.0"]
    assert table["difference"].tolist() == ["+1.00 %"]


def test_reports_leave_the_matplotlib_backend_alone(tmp_path):
    """Figures are built on matplotlib.figure.Figure: importing the report and drawing a figure
    neither imports pyplot nor switches the user's backend."""
    code = (
        "import matplotlib, sys; matplotlib.use('svg'); "
        "import pstopt.reports.report, pstopt.reports.figures as f; "
        "import pandas as pd; "
        "tr = pd.DataFrame({c: [0.0, 1.0] for c in ('time_s', 'speed_kmh', 'speed_cmd_kmh', "
        "'beta1', 'beta2', 'unit2_torque_nm', 'engine_power_kw', 'efficiency')}); "
        f"f.plot_traces({{'x': tr}}, {str(tmp_path / 't.png')!r}); "
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'; "
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_prints_where_the_report_is(report, tmp_path):
    out, _ = report
    res = out.parent / "res"
    r = subprocess.run(
        [sys.executable, "-m", "pstopt.cli", "report", str(res), "--out", str(tmp_path / "rep")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == f"report: {tmp_path / 'rep' / 'index.html'}"
    r = subprocess.run(
        [sys.executable, "-m", "pstopt.cli", "report", str(tmp_path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 1 and "not a results folder" in r.stderr


def test_report_renders_in_headless_chromium(report, tmp_path):
    if not CHROMIUM.exists():
        skip_or_fail("no /usr/bin/chromium (.ci/run installs it with apt)")
    out, _ = report
    shot = tmp_path / "page.png"
    profile = tempfile.mkdtemp()
    try:
        subprocess.run(
            [
                str(CHROMIUM),
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                f"--user-data-dir={profile}",
                "--window-size=1200,3000",
                f"--screenshot={shot}",
                (out / "index.html").resolve().as_uri(),
            ],
            capture_output=True,
            timeout=120,
            check=False,
        )
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    assert shot.exists() and shot.stat().st_size > 20_000
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[0] >= 3000 and img.shape[1] >= 1200
    # Not blank: the page shows text, a table and figures (many distinct colours, dark pixels).
    rgb = (img[..., :3] * 255).astype(int)
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 200
    assert (rgb.sum(axis=2) < 200).mean() > 0.002


def test_fuel_and_control_table(report):
    """Every reference design and every front design on the study's cycle: the strategies that
    apply to each, the free-speed bound never above the paper's control, dp between them for
    the front (a constant speed is one of dp's paths), and the same in the report's table."""
    out, numbers = report
    fuel = pd.DataFrame(numbers["fuel"])
    front = [d for d in fuel["design"].unique() if d.startswith("front ")]
    assert len(front) == numbers["pareto_rows"] and front[0].startswith("front 1 (")
    assert {"paper-hst", "paper-pst", "paper-tc"} <= set(fuel["design"])
    strategies = fuel.groupby("design")["control"].apply(set).to_dict()
    assert strategies["paper-tc"] == {"converter"}
    assert strategies["paper-pst"] == {"paper", "best-speed"}
    by = fuel.set_index(["design", "control"])["fuel_kg"]
    for design in ("paper-hst", "paper-pst", *front):
        assert by[design, "best-speed"] <= by[design, "paper"]
    for design in front:
        assert strategies[design] == {"paper", "best-speed", "dp"}
        assert by[design, "best-speed"] <= by[design, "dp"] <= by[design, "paper"] * (1 + 1e-12)
    md = (out / "report.md").read_text()
    assert "## Fuel and control" in md and "best-speed [L/h]" in md and "converter [L]" in md


TEETH_2 = ["sun_teeth_2", "planet_teeth_2", "ring_teeth_2"]


def test_a_results_folder_without_the_second_planetary_teeth_reports(report, tmp_path):
    """A results folder written before sun_teeth_2, planet_teeth_2, ring_teeth_2 were stored
    (the columns dropped from each table) reports as today's: the same report.md (the small
    study has no second planetary, so the columns hold nothing it shows)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out, _ = report
    old = tmp_path / "res"
    shutil.copytree(out.parent / "res", old)
    table = pq.read_table(old / "trials.parquet")
    assert set(TEETH_2) <= set(table.column_names)
    pq.write_table(table.drop(TEETH_2), old / "trials.parquet")
    for name in ("trials.csv", "pareto.csv"):
        pd.read_csv(old / name).drop(columns=TEETH_2).to_csv(old / name, index=False)
    _, trials, _, meta = results.read_results(old)  # read as it is, not rebuilt from the
    assert "rebuilt" not in meta and trials[TEETH_2].isna().all().all()  # journal beside
    build_report(old, tmp_path / "out", grid_dir=out.parent / "grid")
    assert (tmp_path / "out" / "report.md").read_text() == (out / "report.md").read_text()


def test_the_design_table_shows_the_second_planetary_when_a_row_has_one():
    """Rows of a compound layout get the second planetary's teeth and i_o beside the first's;
    a table without compound rows (or without the columns, an older results folder) keeps
    today's columns."""
    from pstopt.reports.report import design_table

    base = {
        "architecture": ["cpd-two-ring", "pst-oc-paper"],
        "unit1": ["S90-100"] * 2,
        "unit2": ["S90-130"] * 2,
        "gear_ratio_1": [20.0, 20.0],
        "gear_ratio_2": [4.0, 4.0],
        "topology": ["ring-on-s", "ring-on-s"],
        "sun_teeth": [58.0, 97.0],
        "planet_teeth": [22.0, 25.0],
        "ring_teeth": [102.0, 147.0],
        "planetary_ratio": [58 / 102, 97 / 147],
        "split_ratio_1": [1.2, 1.4],
        "split_ratio_2": [0.9, 1.0],
        "engine_energy_kj": [4000.0, 4100.0],
        "efficiency": [0.8, 0.79],
        "cost": [2.6, 2.44],
        "binds": ["", ""],
    }
    rows = pd.DataFrame(
        {
            **base,
            "sun_teeth_2": [25.0, np.nan],
            "planet_teeth_2": [19.0, np.nan],
            "ring_teeth_2": [63.0, np.nan],
            "planetary_ratio_2": [25 / 63, np.nan],
        }
    )
    refs = pd.DataFrame()
    table = design_table(rows, refs)
    cols = list(table.columns)
    assert cols[cols.index("i_o") + 1 : cols.index("i_o") + 3] == ["teeth 2 S/P/R", "i_o 2"]
    assert table["teeth S/P/R"].tolist() == ["58/22/102", "97/25/147"]
    assert table["teeth 2 S/P/R"].tolist() == ["25/19/63", ""]
    assert table["i_o 2"].tolist() == ["0.3968", ""]
    for single in (
        rows.iloc[1:],
        pd.DataFrame({**base, "planetary_ratio_2": np.nan}),
        pd.DataFrame(base),
    ):
        assert "teeth 2 S/P/R" not in design_table(single, refs)


TWO_FAMILIES = """name = "two-families"
description = "test study: the HST and the paper's PST on two cycles"
vehicle = "paper-10t"
engine = "jd-4045-90kw"
architectures = ["hst", "pst-oc-paper"]
units = ["S90-055", "S90-075", "S90-100", "S90-130"]
objectives = ["engine_energy", "cost"]

[cycles]
paper-120s = 1.0
short-loading-40s = 1.0

[variables]
gear_ratio_1 = [8.0, 60.0]
gear_ratio_2 = [1.5, 15.0]
planetary_ratio = [0.3, 0.8]
split_ratio_1 = 1.6
split_ratio_2 = [0.5, 1.5]

[planetary]
topologies = ["ring-on-s"]

[search]
sampler = "tpe"
seed = 3
trials = 96
workers = 1
batch = 32
"""


def spec_objectives(res):
    """The objective columns of the study whose results folder is ``res``."""
    return load_study(res / "study.toml").objective_columns


@pytest.fixture(scope="module")
def two_families(tmp_path_factory):
    root = tmp_path_factory.mktemp("two-families")
    (root / "two-families.toml").write_text(TWO_FAMILIES)
    spec = load_study(root / "two-families.toml")
    storage = str(root / "res" / "study.journal")
    summary = search.run_search(spec, storage, trials=96)
    frame = search.trials_frame(spec, storage)
    results.write_results(
        root / "res", spec, frame, {"mode": "search", "sampler": "tpe", "seed": 3, **summary}
    )
    return root / "res", frame, build_report(root / "res", root / "out")


def test_each_familys_best_is_checked_by_the_dynamic_model_on_each_cycle(two_families):
    """Over more than one family: each family's best feasible design (the least first
    objective of its trials), its quasi-static energy per cycle summing to its score (equal
    weights), and its dynamic check per cycle what the one entry point gives that design on
    that cycle, quasi-static and dynamic; the report's table says the same."""
    from pstopt.simulate.designs import simulate_designs

    res, trials, numbers = two_families
    study = numbers["architecture_study"]
    feasible = trials[trials["feasible"].astype(bool)]
    best = feasible.loc[feasible.groupby("family")["engine_energy_kj"].idxmin()]
    assert {f["family"] for f in study["families"]} == set(best["family"]) == {
        "hst", "output-coupled"
    }  # fmt: skip
    energies = [f["engine_energy_kj"] for f in study["families"]]
    assert energies == sorted(energies)
    catalog = load_catalog()
    md = (res.parent / "out" / "report.md").read_text()
    for family in study["families"]:
        row = best[best["family"] == family["family"]]
        assert family["engine_energy_kj"] == pytest.approx(row["engine_energy_kj"].iloc[0])
        assert family["architecture"] == row["architecture"].iloc[0]
        checks = family["dynamic"]
        assert list(checks) == ["paper-120s", "short-loading-40s"]
        assert sum(c["quasistatic_kj"] for c in checks.values()) == pytest.approx(
            family["engine_energy_kj"], rel=1e-9
        )
        table = row[[c for c in row.columns if c in DESIGN_COLUMNS]]
        for cycle, check in checks.items():
            qs, _ = simulate_designs(table, catalog, cycle)
            dyn, _ = simulate_designs(table, catalog, cycle, model="dynamic")
            assert check["quasistatic_kj"] == pytest.approx(
                qs["engine_energy_kj"].iloc[0], rel=1e-9
            )
            assert check["dynamic_kj"] == pytest.approx(dyn["engine_energy_kj"].iloc[0], rel=1e-9)
            assert check["difference"] == pytest.approx(
                check["dynamic_kj"] / check["quasistatic_kj"] - 1
            )
            assert check["feasible"] == bool(dyn["feasible"].iloc[0])
            words = f"{100 * check['difference']:+.2f} % (RMS {check['tracking_rms_kmh']:.2f} km/h)"
            assert words in md
        front = results.pareto_front(
            feasible[feasible["family"] == family["family"]], list(spec_objectives(res))
        )
        assert family["front_designs"] == len(front)
        assert family["front_binding"] == binding_counts(front).to_dict()
    pareto = pd.read_csv(res / "pareto.csv")
    assert study["pareto_families"] == sorted(pareto["family"].unique())
    per_architecture = study["architectures"]
    assert set(per_architecture) == {"hst", "pst-oc-paper"}
    for name, entry in per_architecture.items():
        mine = trials[trials["architecture"] == name]
        assert entry["feasible_designs"] == int(mine["feasible"].astype(bool).sum())
