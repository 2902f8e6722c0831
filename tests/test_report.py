"""``pstopt report``: a self-contained HTML page and Markdown with the front, the table, the
traces (quasi-static and dynamic), the convergence and the sources; rendered by a real headless
Chromium when one is installed."""

import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from pstopt.reports.report import build_report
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
    results.write_results(root / "res", spec, search.trials_frame(spec, storage),
                          {"mode": "search", "sampler": "tpe", "seed": 3, "batch": 32, **summary})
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
    for title in ("Summary", "Pareto front", "Why: the best PST against paper-pst",
                  "Time traces of the best designs", "Convergence",
                  "Units the sizing norms rule out", "Data sources and models"):
        assert f"<h2>{title}</h2>" in page and f"## {title}" in md
    assert "paper-pst" in md and "paper-hst" in md and "saving vs paper-pst" in md
    assert "pourmovahed-1992" in md and "torque norm Eq. (9)" in md
    # Self-contained: every image inline, nothing fetched.
    assert not re.search(r"""(src|href)=["'](?!data:)""", page)
    assert page.count("data:image/png;base64,") == len(numbers["figures"]) >= 5
    for fig in numbers["figures"]:
        assert Path(fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({Path(fig).name})" in md
    assert numbers["paper_pst_energy_kj"] == pytest.approx(4380.5, abs=0.5)
    assert 0 < numbers["best_pst_saving"] < 0.05
    assert numbers["grid"]["evaluation_share"] == pytest.approx(96 / numbers["grid"]["grid_evaluations"])
    assert json.loads((out / "numbers.json").read_text())["rows"] == 96


def test_dynamic_model_reruns_the_best_designs(report):
    out, numbers = report
    if "dynamic" not in numbers:
        pytest.skip("no dynamic model in this tree")
    assert (out / "traces-dynamic.png").exists() and (out / "traces-quasistatic.png").exists()
    first = numbers["dynamic"][0]
    assert first["design"] == "paper-pst"
    qs, dyn = float(first["quasi-static E_CE [kJ]"]), float(first["dynamic E_CE [kJ]"])
    assert abs(dyn / qs - 1) < 0.03


def test_cli_prints_where_the_report_is(report, tmp_path):
    out, _ = report
    res = out.parent / "res"
    r = subprocess.run([sys.executable, "-m", "pstopt.cli", "report", str(res), "--out",
                        str(tmp_path / "rep")], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == f"report: {tmp_path / 'rep' / 'index.html'}"
    r = subprocess.run([sys.executable, "-m", "pstopt.cli", "report", str(tmp_path)],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 1 and "not a results folder" in r.stderr


@pytest.mark.skipif(not CHROMIUM.exists(), reason="no /usr/bin/chromium")
def test_report_renders_in_headless_chromium(report, tmp_path):
    out, _ = report
    shot = tmp_path / "page.png"
    profile = tempfile.mkdtemp()
    try:
        subprocess.run([str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu",
                        "--disable-background-networking", "--disable-component-update",
                        "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
                        "--window-size=1200,3000", f"--screenshot={shot}",
                        (out / "index.html").resolve().as_uri()],
                       capture_output=True, timeout=120, check=False)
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
