"""The habits CI keeps: ruff, mypy on the public API, the docstring examples, the site's build.

The site is built with ``mkdocs build --strict`` (a warning, a broken internal link, an unknown
generated block fails it); ruff and mypy read their configuration from pyproject.toml. The
tools come with the ``docs`` and ``lint`` extras (``make test`` installs them); without them the
tests skip, except under CI (``conftest.skip_or_fail``), where they fail.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import skip_or_fail

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
sys.path.insert(0, str(ROOT / "tools"))
import pkgtree  # noqa: E402  (tools/ is not a package)


def _tool(name: str) -> str:
    path = BIN / name
    if path.exists():
        return str(path)
    found = shutil.which(name)
    if found is None:
        skip_or_fail(f"{name} is not installed (pip install -e '.[docs,lint]')")
    return found


def _run(command: list[str], timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        command,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ, NO_MKDOCS_2_WARNING="1"),
    )


def test_ruff_passes():
    done = _run([_tool("ruff"), "check", "."])
    assert done.returncode == 0, done.stdout + done.stderr


def test_ruff_format_leaves_every_file_as_it_is():
    done = _run([_tool("ruff"), "format", "--check", "."])
    assert done.returncode == 0, "run `ruff format .`:\n" + done.stdout + done.stderr


def test_mypy_passes_on_the_public_api():
    pkgtree.lay_out(ROOT / "build" / "pkgtree")
    done = _run([_tool("mypy")])
    assert done.returncode == 0, done.stdout + done.stderr


def test_site_builds_strict(tmp_path):
    done = _run([_tool("mkdocs"), "build", "--strict", "--site-dir", str(tmp_path / "site")])
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    cli = (tmp_path / "site" / "reference" / "cli" / "index.html").read_text()
    for command in ("pstopt size", "pstopt study run", "pstopt catalog fit-loss", "--trials"):
        assert command in cli, command
    for page in tmp_path.glob("site/**/*.html"):
        assert "<!-- pstopt:" not in page.read_text(), f"{page}: a generated block was left"


def test_pkgtree_links_every_package():
    tree = pkgtree.lay_out(ROOT / "build" / "pkgtree")
    dirs = pkgtree.package_dirs()
    for name, folder in dirs.items():
        if name != "pstopt":
            assert tree.joinpath(*name.split(".")).resolve() == folder.resolve(), name
    for module in dirs["pstopt"].glob("*.py"):
        assert (tree / "pstopt" / module.name).resolve() == module.resolve()


#: Modules whose docstring examples run as doctests (cheap ones; a module with a slow example
#: marks it ``# doctest: +SKIP``).
DOCTEST_MODULES = (
    "pstopt.units",
    "pstopt.catalog",
    "pstopt.sizing.norms",
    "pstopt.sizing.paper_check",
    "pstopt.sizing.procedure",
    "pstopt.studies.study",
    "pstopt.reports.report",
)


@pytest.mark.parametrize("name", DOCTEST_MODULES)
def test_docstring_examples(name):
    import doctest
    import importlib

    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name} has no docstring example"
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"


def _hooks():
    import importlib.util

    spec = importlib.util.spec_from_file_location("_docs_hooks", ROOT / "docs" / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_explore_figures_render_from_the_measured_file(monkeypatch):
    """docs/explore.md's measured figures come from docs/data/explore.json (written by
    ``tests/measure_explore.py --regenerate``), which carries ``pstopt bench``'s machine record
    and the load average: every marker renders, each page's figures are in its table, a
    figure changed in the file changes the page, a file measured with another
    ``DETAILED_FRONT`` than the code's fails the build."""
    import json

    from pstopt.studies.bench import machine_record

    hooks = _hooks()
    data = json.loads((ROOT / "docs" / "data" / "explore.json").read_text())
    assert data["machine"].keys() == machine_record().keys()
    assert data["machine"]["cpu_model"] and data["machine"]["date_utc"].startswith("20")
    assert len(data["loadavg_start"]) == len(data["loadavg_end"]) == 3
    assert "--regenerate" in data["command"]
    page = hooks.expand((ROOT / "docs" / "explore.md").read_text())
    assert "<!-- pstopt:" not in page
    assert data["machine"]["cpu_model"] in page and data["machine"]["date_utc"][:10] in page
    for name, study in data["studies"].items():
        table = hooks.gen_explore_table(name)
        assert table in page
        for figures in study["pages"]:
            assert f"{figures['mb']:.1f} MB" in table
            assert hooks._seconds(figures["load_to_front_drawn_s"]) in table
        assert hooks._seconds(study["detail_cost"]["total_cpu_s"]) in page
    live = data["studies"]["paper-wheel-loader"]["live"]
    assert hooks.explore_value("studies.paper-wheel-loader.live.whatif_s") in page
    text = hooks.explore_value("studies.paper-wheel-loader.live.whatif_s")
    low, high = min(live["whatif_s"]), max(live["whatif_s"])
    assert text == (f"{low:.2g}" if low == high else f"{low:.2g}-{high:.2g}")
    data["studies"]["paper-wheel-loader"]["detail_cost"]["detailed_front"] += 1
    monkeypatch.setattr(hooks, "_explore", lambda: data)
    with pytest.raises(ValueError, match="DETAILED_FRONT"):
        hooks.gen_explore_detail("")
    data["studies"]["paper-wheel-loader"]["detail_cost"]["detailed_front"] -= 1
    data["studies"]["paper-wheel-loader"]["pages"][0]["mb"] = 123.4
    data["studies"]["paper-wheel-loader"]["live"]["whatif_s"] = [9.1]
    changed = hooks.expand((ROOT / "docs" / "explore.md").read_text())
    assert "123.4 MB" in changed and "123.4 MB" not in page
    assert "9.1 s, round trip" in changed
