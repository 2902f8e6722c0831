"""Measure the interactive report (docs/explore.md): file size, build time, first render and a
click's response in headless Chromium (Playwright on /usr/bin/chromium, software WebGL).

    python tests/measure_explore.py RESULTS [--points N] [--out DIR] [--live]

Builds ``explore.html`` of RESULTS and, with ``--points N``, a second page whose cloud holds
N designs (the study's feasible designs drawn again with a 1 % jitter of both objectives, to
time the renderer at that size). Prints one JSON line per page, then one with the cost of a
front design's full details (``detail_cost``: one-thread CPU seconds of the quasi-static score
with traces, of the fuel under the three controls and of the rest of the detail, per design
and cycle, over the front's designs; payload bytes per design), the figure
:data:`pstopt.reports.interactive.DETAILED_FRONT` is set by. With ``--live``, one more line
(``live``): ``pstopt explore RESULTS`` started (seconds to its address), three what-if
changes of one slider and two dynamic re-runs of the selected design, each round trip from
the page. Not a test (not collected).

    python tests/measure_explore.py RESULTS --points N --live --json-out FILE
    python tests/measure_explore.py --regenerate docs/data/explore.json

``--json-out`` writes those lines as one JSON file (under ``studies.NAME``), with the machine
record ``pstopt bench --json`` writes (:func:`pstopt.studies.bench.machine_record`), the
browser's version and the load average (1, 5, 15 min, :func:`os.getloadavg`) at the start and
the end. ``--regenerate FILE`` makes docs/data/explore.json end to end: runs the default study
``paper-wheel-loader`` and the ``architectures`` study (``pstopt study run NAME --workers 1``,
then ``pstopt report``) into a scratch folder, measures the first with ``--points 100000
--live`` and the second's page and details, times ``tests/test_interactive_report.py`` and
writes FILE, which docs/explore.md renders (docs/hooks.py, ``explore-*`` markers).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def jittered(payload: dict, n: int, seed: int = 0) -> dict:
    """``payload`` with its points resampled to ``n`` designs, objectives jittered by 1 %."""
    rng = np.random.default_rng(seed)
    pts = payload["points"]
    pick = rng.integers(0, pts["n"], n)
    values = {}
    for col, v in pts["values"].items():
        arr = np.array([np.nan if x is None else x for x in v], float)[pick]
        if col in ("engine_energy_kj", "fuel_kg", "cost", "displacement_cc", "mass_kg"):
            arr = arr * (1 + 0.01 * rng.standard_normal(n))
        values[col] = [None if not np.isfinite(x) else float(f"{x:.8g}") for x in arr]
    cats = {
        c: {"labels": d["labels"], "codes": np.asarray(d["codes"])[pick].tolist()}
        for c, d in pts["categories"].items()
    }
    return {
        **payload,
        "points": {"n": n, "categories": cats, "values": values},
        "drawn": f"{n} designs (the study's feasible designs resampled, 1 % jitter)",
    }


def measure(path: Path) -> dict:
    """Load ``path``; wall time to the front drawn, the page's own render time, a click."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1300, "height": 1000})
        t0 = time.perf_counter()
        page.goto(path.resolve().as_uri(), wait_until="commit")
        page.wait_for_function("window.pstoptRendered !== undefined", timeout=600_000, polling=100)
        load_s = time.perf_counter() - t0
        render_ms = page.evaluate("window.pstoptRendered")
        n = page.evaluate("pstopt.payload.front.n")
        x, y = page.evaluate("""(() => { const F = pstopt.payload.front,
            x = document.getElementById('xaxis').value, y = document.getElementById('yaxis').value;
            return [F.values[x][F.n - 1], F.values[y][F.n - 1]]; })()""")
        where = page.evaluate(f"pstopt.pagePosition({x}, {y})")
        page.evaluate("window.pstoptClickMs = undefined")
        t0 = time.perf_counter()
        page.mouse.click(where["x"], where["y"])
        page.wait_for_function("window.pstoptClickMs !== undefined", timeout=120_000, polling=20)
        click_s = time.perf_counter() - t0
        zoom_ms = page.evaluate("""(async () => { const gd = document.getElementById('front'),
            r = gd._fullLayout.xaxis.range, t = performance.now();
            await Plotly.relayout(gd, {'xaxis.range': [r[0], (r[0] + r[1]) / 2]});
            return performance.now() - t; })()""")
        out = {
            "page": path.name,
            "browser": f"Chromium {browser.version}",
            "mb": round(path.stat().st_size / 1e6, 2),
            "points": page.evaluate("pstopt.cloudCount()"),
            "front": n,
            "load_to_front_drawn_s": round(load_s, 2),
            "front_render_ms": round(render_ms),
            "click_to_detail_s": round(click_s, 3),
            "click_page_ms": round(page.evaluate("window.pstoptClickMs")),
            "zoom_redraw_ms": round(zoom_ms),
        }
        browser.close()
    return out


def detail_cost(results) -> dict:
    """One-thread CPU time [s] and payload [MB] of the front's full details, per design and
    cycle (best of 2 runs after a warm-up; numba on one thread)."""
    from pstopt.reports import interactive
    from pstopt.simulate.profile import one_thread_cpu_seconds

    ctx = interactive.load_context(results)
    rows = list(ctx.pareto.iterrows())
    designs = [interactive.row_design(ctx, r, f"front-{k + 1}") for k, (_, r) in enumerate(rows)]
    per = len(designs) * len(ctx.spec.cycles)
    interactive.control_fuels(ctx, designs[:1])  # warm: numba's cache, the files read
    scored = interactive.score_designs(ctx, designs)
    score_s = one_thread_cpu_seconds(lambda: interactive.score_designs(ctx, designs), 2)
    controls_s = one_thread_cpu_seconds(lambda: interactive.control_fuels(ctx, designs), 2)
    controls = interactive.control_fuels(ctx, designs)
    out = {}

    def details():
        out["d"] = [
            interactive.design_detail(ctx, r, d.name, scored=s, controls=c)
            for (_, r), d, s, c in zip(rows, designs, scored, controls)
        ]

    rest_s = one_thread_cpu_seconds(details, 2)
    mb = len(json.dumps(out["d"], allow_nan=False)) / 1e6
    return {
        "detail_cost": {
            "front": len(designs),
            "cycles": len(ctx.spec.cycles),
            "score_traces_cpu_s": round(score_s / per, 3),
            "controls_cpu_s": round(controls_s / per, 3),
            "rest_cpu_s": round(rest_s / per, 3),
            "total_cpu_s": round((score_s + controls_s + rest_s) / per, 3),
            "mb": round(mb / per, 3),
            "detailed_front": interactive.DETAILED_FRONT,
            "detailed_front_cpu_s": round(
                interactive.DETAILED_FRONT
                * len(ctx.spec.cycles)
                * (score_s + controls_s + rest_s)
                / per
            ),
            "detailed_front_mb": round(
                interactive.DETAILED_FRONT * len(ctx.spec.cycles) * mb / per, 1
            ),
        }
    }


def live(results) -> dict:
    """``pstopt explore RESULTS --port 0`` in headless Chromium: wall seconds to the server's
    address, of three what-if changes (the second gearbox ratio at 30, 50, 70 % of its
    interval) and two dynamic re-runs, each from the page's request to its answer drawn."""
    from playwright.sync_api import sync_playwright

    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "pstopt.cli", "explore", str(results), "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        url = re.search(r"http://\S+/", proc.stdout.readline()).group(0)
        out = {"server_up_s": round(time.perf_counter() - t0, 1), "whatif_s": [], "dynamic_s": []}
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1300, "height": 1000})
            page.goto(url, wait_until="commit")
            page.wait_for_selector("#wi-gear_ratio_2", timeout=600_000)
            status = "document.getElementById('{}').textContent"
            for share in (0.3, 0.5, 0.7):
                iv = page.evaluate("pstopt.state.selected.intervals.gear_ratio_2")
                page.evaluate(status.format("whatif-status") + " = ''")
                t = time.perf_counter()
                page.fill(
                    "#wi-gear_ratio_2", str(round(iv["low"] + share * (iv["high"] - iv["low"]), 3))
                )
                page.wait_for_function(
                    status.format("whatif-status") + ".startsWith('scored')", timeout=120_000
                )
                out["whatif_s"].append(round(time.perf_counter() - t, 2))
            for _ in range(2):
                page.evaluate(status.format("dynamic-status") + " = ''")
                t = time.perf_counter()
                page.click("#dynamic-run")
                page.wait_for_function(
                    status.format("dynamic-status") + ".startsWith('ran')", timeout=300_000
                )
                out["dynamic_s"].append(round(time.perf_counter() - t, 2))
            browser.close()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    return {"live": out}


def load_average() -> list[float]:
    """The machine's load average over 1, 5 and 15 minutes (:func:`os.getloadavg`)."""
    return [round(v, 2) for v in os.getloadavg()]


def measure_study(results, points: int | None, out: Path, with_live: bool) -> dict:
    """Every figure of one study's pages (one JSON line printed per part as it is measured):
    the study's page, with ``points`` a page of that many designs, the detail cost and, with
    ``with_live``, ``pstopt explore``'s round trips."""
    from pstopt.reports import interactive

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    payload = interactive.build_payload(results)
    build_s = time.perf_counter() - t0
    page = out / "explore.html"
    page.write_text(interactive.render_page(payload), encoding="utf-8")
    run = json.loads((Path(results) / "run.json").read_text())
    figures = {
        "study": payload["study"]["name"],
        "designs": run.get("designs"),
        "feasible": payload["feasible_count"],
        "front": payload["front"]["n"],
        "cycles": len(payload["study"]["cycles"]),
        "pages": [],
    }
    figures["pages"].append({"build_s": round(build_s, 1), **measure(page)})
    print(json.dumps(figures["pages"][-1]), flush=True)
    if points:
        big = out / f"explore-{points}.html"
        big.write_text(interactive.render_page(jittered(payload, points)), encoding="utf-8")
        figures["pages"].append(
            {
                "drawn": f"{points} designs (the study's feasible designs resampled, 1 % jitter)",
                **measure(big),
            }
        )
        print(json.dumps(figures["pages"][-1]), flush=True)
    for part in (detail_cost(results), live(results) if with_live else {}):
        figures.update(part)
        if part:
            print(json.dumps(part), flush=True)
    return figures


def time_tests() -> dict:
    """``pytest tests/test_interactive_report.py``: wall seconds, tests passed and failed."""
    load = load_average()
    t0 = time.perf_counter()
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            str(Path(__file__).with_name("test_interactive_report.py")),
        ],
        capture_output=True,
        text=True,
        cwd=Path(__file__).parent.parent,
    )
    wall = time.perf_counter() - t0
    counts = {k: int(n) for n, k in re.findall(r"(\d+) (passed|failed|skipped|error)", done.stdout)}
    return {
        "file": "tests/test_interactive_report.py",
        "wall_s": round(wall),
        "passed": counts.get("passed", 0),
        "failed": counts.get("failed", 0),
        "skipped": counts.get("skipped", 0),
        "loadavg_start": load,
    }


#: What ``--regenerate`` runs: the study, the size of the second page, whether ``--live``.
REGENERATE = (("paper-wheel-loader", 100_000, True), ("architectures", None, False))


def regenerate(json_out: Path, scratch: Path, reuse: Path | None = None) -> dict:
    """docs/data/explore.json from nothing: each study of :data:`REGENERATE` run and
    reported, then measured; the interactive report's tests timed. With ``reuse``, a study
    whose results folder ``reuse/NAME`` exists (run and reported) is measured from it."""
    from pstopt.studies.bench import machine_record

    record = {
        "command": "python tests/measure_explore.py --regenerate "
        + str(json_out)
        + (f" --reuse {reuse}" if reuse else ""),
        "machine": machine_record(),
        "niceness": os.nice(0),
        "loadavg_start": load_average(),
        "studies": {},
    }
    cli = [sys.executable, "-m", "pstopt.cli"]
    for name, points, with_live in REGENERATE:
        if reuse and (reuse / name / "report" / "explore.html").exists():
            results = reuse / name
            record.setdefault("reused", []).append(name)
            record["studies"][name] = measure_study(
                results, points, scratch / f"{name}-pages", with_live
            )
            continue
        results = scratch / name
        subprocess.run(
            cli + ["study", "run", name, "--out", str(results), "--workers", "1", "--no-progress"],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        subprocess.run(cli + ["report", str(results)], check=True, stdout=subprocess.DEVNULL)
        record["studies"][name] = measure_study(
            results, points, scratch / f"{name}-pages", with_live
        )
    record["tests"] = time_tests()
    record["loadavg_end"] = load_average()
    return record


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("results", nargs="?")
    parser.add_argument("--points", type=int)
    parser.add_argument("--out", default="/tmp/explore-measure")
    parser.add_argument("--live", action="store_true", help="also time pstopt explore")
    parser.add_argument("--json-out", type=Path, help="write every figure to this JSON file")
    parser.add_argument(
        "--regenerate",
        type=Path,
        metavar="FILE",
        help="run the studies, measure them and write FILE (docs/data/explore.json)",
    )
    parser.add_argument(
        "--reuse",
        type=Path,
        metavar="DIR",
        help="with --regenerate: measure DIR/NAME where it holds a study's "
        "results and report instead of running the study again",
    )
    args = parser.parse_args(argv)
    if args.regenerate:
        with tempfile.TemporaryDirectory(prefix="measure-explore-") as scratch:
            record = regenerate(args.regenerate, Path(scratch), args.reuse)
        json_out = args.regenerate
    elif args.results:
        from pstopt.studies.bench import machine_record

        record = {
            "command": " ".join(["python", "tests/measure_explore.py", *sys.argv[1:]]),
            "machine": machine_record(),
            "niceness": os.nice(0),
            "loadavg_start": load_average(),
        }
        figures = measure_study(args.results, args.points, Path(args.out), args.live)
        record["studies"] = {figures["study"]: figures}
        record["loadavg_end"] = load_average()
        json_out = args.json_out
    else:
        parser.error("give RESULTS or --regenerate FILE")
    if json_out:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(record, indent=2) + "\n")
        print(f"wrote {json_out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
