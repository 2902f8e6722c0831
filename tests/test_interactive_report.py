"""The interactive report (``explore.html``) and ``pstopt explore`` in a real headless Chromium
(Playwright driving the Debian ``/usr/bin/chromium``): every feasible design drawn, a click names
the design's units and ratios, pin and compare, filters, the knee where the rule puts it, no
network request; the fuel under each control equals ``pstopt simulate --control X``; the unit
speeds drawn against their limits; the explorer's what-if score equals ``pstopt simulate
--cycle`` of the design file it saves and the study's own scoring
(:func:`pstopt.studies.scoring.evaluate`); its dynamic re-run equals ``pstopt simulate --model
dynamic``.

Under ``CI=true`` a missing browser or Playwright fails these tests instead of skipping them.
With ``PSTOPT_SCREENSHOTS=DIR`` the tests save screenshots of both pages into DIR (the ones in
docs/images/ come from there).
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import skip_or_fail

from pstopt.reports import interactive
from pstopt.studies import results, search
from pstopt.studies.study import STUDIES_DIR, load_study

SMALL = STUDIES_DIR / "small-pst.toml"
CHROMIUM = Path("/usr/bin/chromium")
#: The page has Plotly's 4.8 MB to evaluate: in this 2-core machine's headless Chromium it takes
#: 10-50 s under load. [ms]
LOAD_TIMEOUT_MS = 180_000
SCREENSHOTS = os.environ.get("PSTOPT_SCREENSHOTS")


def _browser_or_fail():
    """Playwright's Chromium on /usr/bin/chromium; skip without one (fail under CI=true)."""
    missing = None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        missing = "playwright is not installed (pip install -e .[test])"
    if missing is None and not CHROMIUM.exists():
        missing = f"no {CHROMIUM} (.ci/run installs it with apt)"
    if missing:
        skip_or_fail(missing)
    return sync_playwright


@pytest.fixture(scope="module")
def browser():
    sync_playwright = _browser_or_fail()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The small study searched (64 trials) into a results folder, and its explore.html."""
    root = tmp_path_factory.mktemp("explore")
    spec = load_study(SMALL)
    storage = str(root / "res" / "study.journal")
    summary = search.run_search(spec, storage, trials=64)
    results.write_results(
        root / "res",
        spec,
        search.trials_frame(spec, storage),
        {"mode": "search", "sampler": "tpe", "seed": 3, "batch": 32, **summary},
    )
    ctx = interactive.load_context(root / "res")
    page = interactive.write_interactive(root / "res", root / "explore.html", ctx=ctx)
    return root, ctx, page


def _open(browser, url: str):
    """A page at ``url`` once Plotly has drawn the front, and the requests it made."""
    page = browser.new_page(viewport={"width": 1300, "height": 1000})
    requests, errors = [], []
    page.on("request", lambda r: requests.append(r.url))
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url, wait_until="commit")
    page.wait_for_function(
        "window.pstoptRendered !== undefined", timeout=LOAD_TIMEOUT_MS, polling=250
    )
    return page, requests, errors


def _click_front(page, k: int):
    """Click front design ``k`` (its marker on the front plot) and wait for its detail."""
    x, y = page.evaluate(f"""(() => {{ const F = pstopt.payload.front,
        x = document.getElementById('xaxis').value, y = document.getElementById('yaxis').value;
        return [F.values[x][{k}], F.values[y][{k}]]; }})()""")
    where = page.evaluate(f"pstopt.pagePosition({x}, {y})")
    page.mouse.click(where["x"], where["y"])
    page.wait_for_function(
        f"document.getElementById('detail-title') && document.getElementById("
        f"'detail-title').textContent.startsWith('front-{k + 1}:')",
        timeout=30_000,
    )


@pytest.fixture(scope="module")
def report_page(browser, study):
    root, ctx, path = study
    page, requests, errors = _open(browser, path.resolve().as_uri())
    yield page, requests, errors, ctx
    page.close()


def test_the_report_draws_every_feasible_design_and_fetches_nothing(report_page, study):
    page, requests, errors, ctx = report_page
    feasible = int(ctx.trials["feasible"].astype(bool).sum())
    assert feasible > 10
    assert page.evaluate("pstopt.cloudCount()") == feasible
    assert page.evaluate("pstopt.payload.front.n") == len(ctx.pareto)
    assert not errors
    # No network: the page's own file is the one request (Plotly and the data are inline).
    assert requests == [study[2].resolve().as_uri()], requests
    size = study[2].stat().st_size
    assert size < 15e6


def test_a_click_names_the_designs_units_and_ratios_and_pin_compares(report_page):
    page, _, _, ctx = report_page
    front = ctx.pareto
    last = len(front) - 1
    _click_front(page, last)
    row = front.iloc[last]
    text = page.inner_text("#detail")
    assert f"Unit 1 {row['unit1']}, Unit 2 {row['unit2']}" in text
    ratios = page.inner_text("#detail-ratios")
    for label, col in (
        ("i_II", "gear_ratio_2"),
        ("i_o", "planetary_ratio"),
        ("i2", "split_ratio_2"),
    ):
        shown = re.search(rf"^{label}\s+(\S+)$", ratios, re.M)
        assert shown and float(shown.group(1)) == pytest.approx(row[col], rel=1e-5)
    # Every norm listed with its margin; the binding one at ~0 %.
    assert "torque (Table 2)" in text and "holds" in text
    page.click("#pin")
    _click_front(page, 0)
    compare = page.inner_text("#compare")
    assert f"front-{last + 1} (pinned) and front-1" in compare
    i2 = re.search(r"^i_II\t(\S+)\t(\S+)\t(\S+)$", compare, re.M)
    assert float(i2.group(3)) == pytest.approx(
        front.iloc[0]["gear_ratio_2"] - row["gear_ratio_2"], rel=1e-3, abs=1e-6
    )
    if SCREENSHOTS:
        Path(SCREENSHOTS).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(SCREENSHOTS) / "explore-report.png"))


def test_filters_take_designs_away(report_page, study):
    page, _, _, ctx = report_page
    feasible = ctx.trials[ctx.trials["feasible"].astype(bool)]
    unit = "S90-100"
    page.uncheck(f"input[data-filter='unit'][value='{unit}']")
    kept = int(((feasible["unit1"] != unit) & (feasible["unit2"] != unit)).sum())
    assert kept < len(feasible)
    assert page.evaluate("pstopt.cloudCount()") == kept
    page.check(f"input[data-filter='unit'][value='{unit}']")
    family = feasible["family"].iloc[0]
    page.uncheck(f"input[data-filter='family'][value='{family}']")
    assert page.evaluate("pstopt.cloudCount()") == int((feasible["family"] != family).sum())
    assert (
        page.evaluate(
            "document.getElementById('front').data.find(t => t.meta && "
            "t.meta.kind === 'front').x.length"
        )
        == 0
    )
    page.check(f"input[data-filter='family'][value='{family}']")
    assert page.evaluate("pstopt.cloudCount()") == len(feasible)


def test_the_knee_is_the_point_nearest_the_utopia_point():
    """On normalised objectives: cost (0, 0.2, 0.4, 1) and energy (1, 1/7, 1/14, 0) put the
    second point nearest the ideal point (distance 0.246 against 0.406 and 1)."""
    values = np.array([[10.0, 1.0], [4.0, 2.0], [3.5, 3.0], [3.0, 6.0]])
    assert interactive.knee_index(values) == 1
    assert interactive.knee_index(values[::-1]) == 2
    assert interactive.knee_index(values[:1]) == 0 and interactive.knee_index(values[:0]) is None


def test_the_page_marks_the_knee_of_a_front_built_for_the_test(report_page):
    """The front of the page replaced by one built here: the knee marker on its second point."""
    page, _, errors, _ = report_page
    front = pd.DataFrame(
        {
            "architecture": "pst-oc-paper",
            "family": "output-coupled",
            "unit1": "S90-055",
            "unit2": "S90-075",
            "engine_energy_kj": [5000.0, 4400.0, 4350.0, 4300.0],
            "cost": [1.0, 2.0, 3.0, 6.0],
            "gear_ratio_2": [4.0, 4.5, 5.0, 5.5],
        }
    )
    built = {
        **interactive.points_payload(front, ["engine_energy_kj", "cost"]),
        "knee": interactive.knee_index(front[["engine_energy_kj", "cost"]].to_numpy()),
        "knee_rule": interactive.KNEE_RULE,
    }
    old = page.evaluate("pstopt.payload.front")
    page.evaluate("(f) => { pstopt.payload.front = f; return pstopt.redraw(); }", built)
    knee = page.evaluate(
        "document.getElementById('front').data.find(t => t.meta && t.meta.kind === 'knee')"
    )
    assert (knee["x"], knee["y"]) == ([2.0], [4400.0])
    assert "nearest the utopia point" in knee["hovertext"][0] and not errors
    page.evaluate("(f) => { pstopt.payload.front = f; return pstopt.redraw(); }", old)


@pytest.fixture()
def explorer(study, tmp_path):
    """``pstopt explore RES --port 0`` running (its request log in a file); its address."""
    root, _, _ = study
    log = open(tmp_path / "explore.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "pstopt.cli", "explore", str(root / "res"), "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=log,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        match = re.search(r"http://127\.0\.0\.1:\d+/", line)
        assert match, (line, (tmp_path / "explore.log").read_text())
        yield match.group(0)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        log.close()


def _simulate(design: Path, cycle: str, *options: str) -> dict:
    """``pstopt simulate --design DESIGN --cycle CYCLE --json [OPTIONS]`` (its handler, in this
    process)."""
    import contextlib
    import io

    from pstopt.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert (
            main(["simulate", "--design", str(design), "--cycle", cycle, "--json", *options]) == 0
        )
    return json.loads(out.getvalue())


def _front_design_file(ctx, k: int, path: Path) -> Path:
    """Front design ``k`` of the study as the design file the explorer saves."""
    row = ctx.pareto.iloc[k]
    change = {
        c: (None if pd.isna(v) else v) for c, v in row.items() if c in interactive.CHANGE_KEYS
    }
    return interactive.save_design(ctx, change, path)


def test_the_panel_shows_the_fuel_under_each_control_as_simulate_does(report_page, tmp_path):
    """The detail panel's fuel under paper, best-speed and dp on each cycle equals ``pstopt
    simulate --control X --cycle C --json`` of that design's file to 1e-9; best-speed (the
    least-fuel speed in every interval, the bound) burns no more than the others."""
    page, _, errors, ctx = report_page
    last = len(ctx.pareto) - 1
    _click_front(page, last)
    shown = {
        (e.get_attribute("data-fuel-control"), e.get_attribute("data-cycle")): float(
            e.get_attribute("data-value")
        )
        for e in page.locator("#detail [data-fuel-control]").all()
    }
    cycles = [c for c, _ in ctx.spec.cycles]
    assert set(shown) == {(k, c) for k in interactive.CONTROLS for c in cycles}
    design = _front_design_file(ctx, last, tmp_path / f"front-{last + 1}.toml")
    for (control, cycle), fuel in shown.items():
        simulated = _simulate(design, cycle, "--control", control)["fuel_kg"]
        assert fuel == pytest.approx(simulated, rel=1e-9), (control, cycle)
    for c in cycles:
        assert shown[("best-speed", c)] <= min(shown[("paper", c)], shown[("dp", c)]) * (1 + 1e-9)
    assert shown[("paper", cycles[0])] != shown[("dp", cycles[0])]
    # The static file has no dynamic run of this design: it says so.
    assert page.inner_text("#dynamic-verdict").startswith("not re-run")
    assert not errors


def test_the_traces_draw_the_unit_speeds_against_their_limits(report_page):
    """The traces of a front design: both units' speeds over the cycle (the trace's
    ``unit1_speed_rpm``/``unit2_speed_rpm``) and each unit's catalogue ``max_speed_rpm`` as
    +/- lines; a feasible design stays inside them."""
    page, _, errors, ctx = report_page
    _click_front(page, 0)
    row = ctx.pareto.iloc[0]
    drawn = page.evaluate(
        "document.getElementById('traces').data.filter(t => t.meta && "
        "t.meta.kind && t.meta.kind.startsWith('unit-'))"
        ".map(t => ({kind: t.meta.kind, unit: t.meta.unit, y: t.y}))"
    )
    units = ctx.space.unit_data
    for unit in (1, 2):
        speed = next(t["y"] for t in drawn if t["kind"] == "unit-speed" and t["unit"] == unit)
        limit = next(t["y"] for t in drawn if t["kind"] == "unit-limit" and t["unit"] == unit)
        max_rpm = float(units.loc[row[f"unit{unit}"], "max_speed_rpm"])
        assert [v for v in limit if v is not None] == [max_rpm, max_rpm, -max_rpm, -max_rpm]
        speed = np.array(speed, float)
        assert 0.3 * max_rpm < np.abs(speed).max() <= max_rpm  # the cycle turns it fast
    assert not errors
    if SCREENSHOTS:
        page.locator("#traces").screenshot(path=str(Path(SCREENSHOTS) / "explore-traces.png"))


def test_explore_what_if_scores_as_simulate_and_the_study(browser, study, explorer, tmp_path):
    from pstopt.sizing.decode import DESIGN_COLUMNS
    from pstopt.sizing.design_table import designs_table
    from pstopt.studies.scoring import evaluate

    root, ctx, _ = study
    page, requests, errors = _open(browser, explorer)
    page.wait_for_selector("#wi-gear_ratio_2")
    shown = float(page.get_attribute("#detail [data-col='weighted-energy']", "data-value"))
    assert shown == pytest.approx(ctx.pareto.iloc[0]["engine_energy_kj"], rel=1e-12)
    interval = page.evaluate("pstopt.state.selected.intervals.gear_ratio_2")
    moved = round(0.5 * (interval["low"] + interval["high"]), 3)
    page.fill("#wi-gear_ratio_2", str(moved))
    page.wait_for_function(
        "document.getElementById('whatif-status').textContent.startsWith('scored')", timeout=60_000
    )
    result = page.locator("#whatif-result")
    per_cycle = {
        el.get_attribute("data-cycle"): float(el.get_attribute("data-value"))
        for el in result.locator("[data-col='engine_energy_kj']").all()
    }
    weighted = float(result.locator("[data-col='weighted-energy']").get_attribute("data-value"))
    target = tmp_path / "what-if.toml"
    page.fill("#wi-path", str(target))
    page.click("#wi-save")
    page.wait_for_function(
        "document.getElementById('wi-saved').textContent.startsWith('wrote')", timeout=30_000
    )
    if SCREENSHOTS:
        page.locator("#panels").scroll_into_view_if_needed()
        page.screenshot(path=str(Path(SCREENSHOTS) / "explore-whatif.png"), full_page=False)
    saved = target.read_text()
    assert f"gearbox_ratios = [20.0, {moved!r}]" in saved
    assert 'topology = "' in saved and "sun_teeth = " in saved  # its tooth set, as keys
    assert set(per_cycle) == {c for c, _ in ctx.spec.cycles}
    total = 0.0
    for cycle, weight in ctx.spec.cycles:
        simulated = _simulate(target, cycle)["engine_energy_kj"]
        assert per_cycle[cycle] == pytest.approx(simulated, rel=1e-9)
        total += weight * simulated
    assert weighted == pytest.approx(total, rel=1e-9)
    # The study's own scoring of the saved design: its objective is the weighted sum shown.
    design = ctx.catalog.design(target)
    table = designs_table([design], ctx.catalog)[list(DESIGN_COLUMNS)].assign(
        norm_violation=0.0, norm_reason="", binds=""
    )  # not decoded: simulated as given
    study_row = evaluate(ctx.space.with_units([design.unit1, design.unit2]), table)
    assert weighted == pytest.approx(float(study_row["engine_energy_kj"].iloc[0]), rel=1e-9)
    assert not errors
    assert all(u.startswith(explorer) for u in requests), requests
    page.close()


def test_explore_reruns_the_dynamic_model_and_shows_its_verdict(browser, study, explorer, tmp_path):
    """The button runs the dynamic model on the selected design: the verdict appears, and
    its engine energy on each cycle is ``pstopt simulate --model dynamic`` of the design's
    file, to 1e-9, beside the quasi-static score the panel shows."""
    root, ctx, _ = study
    page, requests, errors = _open(browser, explorer)
    page.wait_for_selector("#dynamic-run")
    k = int(page.evaluate("pstopt.state.selected.name").removeprefix("front-")) - 1
    assert page.inner_text("#dynamic-verdict").startswith("not re-run")
    page.click("#dynamic-run")
    page.wait_for_function(
        "document.getElementById('dynamic-status').textContent.startsWith('ran')", timeout=180_000
    )
    verdict = page.inner_text("#dynamic-verdict")
    assert "feasible" in verdict and "quasi-static E_CE" in verdict
    design = _front_design_file(ctx, k, tmp_path / f"front-{k + 1}.toml")
    feasible = True
    for cycle, _ in ctx.spec.cycles:
        shown = float(
            page.get_attribute(f"#dynamic-verdict [data-dynamic-energy='{cycle}']", "data-value")
        )
        dynamic = _simulate(design, cycle, "--model", "dynamic")
        assert shown == pytest.approx(dynamic["engine_energy_kj"], rel=1e-9)
        qs = _simulate(design, cycle)["engine_energy_kj"]
        assert shown != qs and shown == pytest.approx(qs, rel=0.05)
        feasible &= bool(dynamic["feasible"])
    assert verdict.startswith("feasible" if feasible else "not feasible")
    if SCREENSHOTS:
        page.locator("#dynamic-box").scroll_into_view_if_needed()
        page.screenshot(path=str(Path(SCREENSHOTS) / "explore-dynamic.png"), full_page=False)
    assert not errors and all(u.startswith(explorer) for u in requests), requests
    page.close()


def test_the_report_shows_the_dynamic_verdict_its_study_report_holds(study):
    """``numbers.json``'s dynamic rows (the report's front #k by the first objective) land on
    that front design's detail; a row naming other units (another study's report) does not."""
    root, ctx, _ = study
    first = ctx.spec.objective_columns[0]
    order = ctx.pareto.reset_index(drop=True).sort_values(first).index
    r = ctx.pareto.iloc[order[0]]
    label = f"front #1 ({r['architecture'].upper()} {r['unit1']}/{r['unit2']})"
    numbers = {
        "dynamic": [
            {"design": "paper-pst", "dynamic verdict": "feasible"},
            {
                "design": label,
                "quasi-static E_CE [kJ]": "4300.0",
                "dynamic E_CE [kJ]": "4310.0",
                "difference": "+0.23 %",
                "dynamic verdict": "infeasible: Unit 1 over its max speed",
            },
            {"design": "front #2 (HST X/Y)", "dynamic verdict": "feasible"},
        ]
    }
    verdicts = interactive.report_verdicts(ctx, numbers)
    assert list(verdicts) == [int(order[0])]
    v = verdicts[int(order[0])]
    assert not v["feasible"] and v["cycles"][0]["verdict"].startswith("infeasible: Unit 1")
    payload = interactive.build_payload(ctx=ctx, numbers=numbers)
    assert payload["details"][int(order[0])]["dynamic"] == v
    assert interactive.report_verdicts(ctx, None) == {}


def test_explore_refuses_to_save_into_the_results_folder(study):
    from pstopt.cli.explore import save_target
    from pstopt.errors import InputError

    root, _, _ = study
    with pytest.raises(InputError, match="inside the results folder"):
        save_target(str(root / "res" / "x.toml"), root / "res", None, False)
    assert save_target(str(root / "res" / "x.toml"), root / "res", None, True).name == "x.toml"
    assert (
        save_target("x.toml", root / "res", str(root / "ws"), False)
        == (root / "ws" / "designs" / "x.toml").resolve()
    )
    with pytest.raises(InputError, match="ends in .toml"):
        save_target("x.txt", root / "res", None, False)


def test_a_table_beyond_the_point_budget_is_drawn_as_a_stated_sample(monkeypatch):
    """A grid's 10^6 designs: a uniform sample of MAX_POINTS (seeded, the same every build),
    and the sentence the page shows says so with both counts."""
    monkeypatch.setattr(interactive, "MAX_POINTS", 100)
    feasible = pd.DataFrame({"engine_energy_kj": np.arange(1000.0), "cost": 1.0})
    drawn, note = interactive.drawn_points(feasible, feasible.head(3))
    again, _ = interactive.drawn_points(feasible, feasible.head(3))
    assert len(drawn) == 100 and drawn.equals(again)
    assert drawn["engine_energy_kj"].is_unique and drawn["engine_energy_kj"].is_monotonic_increasing
    assert "sample of 100 of the 1000 feasible designs (seed 0)" in note and "front's 3" in note
    kept, note = interactive.drawn_points(feasible.head(50), feasible.head(3))
    assert len(kept) == 50 and note == "all 50 feasible designs"


def test_an_older_results_folder_builds_and_says_what_it_is(study, tmp_path):
    """A format-1 folder (no ``format`` in run.json) without the second planetary's teeth: the
    page is built from it and its notes say how it was read (a table lacking a required
    column is rebuilt from the study's journal or refused by ``read_results``, naming it)."""
    import shutil

    import pyarrow.parquet as pq

    root, ctx, _ = study
    old = tmp_path / "old"
    shutil.copytree(root / "res", old)
    meta = json.loads((old / "run.json").read_text())
    del meta["format"]
    (old / "run.json").write_text(json.dumps(meta))
    teeth_2 = ["sun_teeth_2", "planet_teeth_2", "ring_teeth_2"]
    pq.write_table(pq.read_table(old / "trials.parquet").drop(teeth_2), old / "trials.parquet")
    (old / "trials.csv").unlink()
    payload = interactive.build_payload(old)
    assert payload["feasible_count"] == int(ctx.trials["feasible"].sum())
    assert any("results format 1" in n for n in payload["notes"])


def test_the_tractive_diagram_meets_the_table_2_load_where_the_torque_norm_binds(study):
    """A front design held by a Table 2 torque norm in low gear (its binding rule): its low-gear
    tractive force at crawling speed is the low gear's Table 2 load M_III / r (scenario II or
    III, the larger, Eq. 1), to the decoder's binding tolerance; at speed the force is the
    engine's power hyperbola, F v = P_rated eta_gearbox eta_axle."""
    from pstopt.sizing.decode import BIND_RTOL

    root, ctx, _ = study
    held = ctx.pareto[ctx.pareto["binds"].str.contains("torque norm", na=False)]
    assert len(held)
    row = held.iloc[0]
    margins = {n["norm"]: n["margin"] for n in interactive.norm_margins(ctx, row)}
    low = min(m for k, m in margins.items() if k.endswith("torque (Table 2), gear 1"))
    diagram = interactive.tractive_diagram(ctx, row, {})
    scenarios = {s["name"]: s["force_kn"] for s in diagram["scenarios"]}
    force = diagram["gears"][0]["force_kn"][0]
    assert abs(low) < BIND_RTOL and force == pytest.approx(
        max(scenarios["II"], scenarios["III"]) / (1 - low), rel=1e-4
    )
    v = ctx.space.vehicle
    power_kw = v.rated_power_kw * v.efficiency.gearbox * v.efficiency.axle
    top = diagram["gears"][-1]
    assert top["force_kn"][-1] * top["speed_kmh"][-1] / 3.6 == pytest.approx(power_kw, rel=1e-4)


def test_a_front_beyond_the_detail_limit_says_so_and_details_the_first(study, monkeypatch):
    """With DETAILED_FRONT below the front's size the first designs (by the first objective)
    have full details (fuel under each control and traces included), the page's notes name
    the limit and why, and the explorer's score of another front design has them too."""
    root, ctx, _ = study
    assert len(ctx.pareto) >= 2
    monkeypatch.setattr(interactive, "DETAILED_FRONT", 1)
    payload = interactive.build_payload(ctx=ctx)
    assert len(payload["details"]) == 1 and payload["detail_limit"] == 1
    d = payload["details"][0]
    assert d["name"] == "front-1" and d["controls"]["rows"] and d["traces"]
    assert any(
        f"first 1 of the front's {len(ctx.pareto)} designs" in n and "best-speed and dp" in n
        for n in payload["notes"]
    )
    row = ctx.pareto.iloc[1]
    change = {
        c: (None if pd.isna(v) else v) for c, v in row.items() if c in interactive.CHANGE_KEYS
    }
    scored = interactive.whatif(ctx, {**change, "name": "front-2"})
    assert {r["control"] for r in scored["controls"]["rows"]} == set(interactive.CONTROLS)
    assert scored["weighted"]["engine_energy_kj"] == pytest.approx(
        float(row["engine_energy_kj"]), rel=1e-9
    )
    assert interactive.whatif(ctx, {**change, "controls": False})["controls"] is None
