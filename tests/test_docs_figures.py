"""No measured figure stands twice in the documentation (issue 19): each figure of a committed
benchmark file (``docs/data/*.json``) is cited by one marker on one page, and none is copied
into the Markdown by hand (its rendering appears nowhere but where a marker puts it)."""

import json
import re
import sys
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS))
import hooks  # noqa: E402  (docs/hooks.py: the site's generators)

#: The Markdown a reader sees: the README and the site's pages (the changelog is history: the
#: figures an earlier benchmark file held are kept there on purpose).
PAGES = [ROOT / "README.md"] + sorted(p for p in DOCS.rglob("*.md") if p.name != "changelog.md")
VALUE_MARKER = re.compile(r"<!-- pstopt:(?P<kind>[a-z]+)-value (?P<arg>[^ >]+) -->")


def _citations() -> Counter:
    found: Counter = Counter()
    for page in PAGES:
        for m in VALUE_MARKER.finditer(page.read_text()):
            where, _, _style = m.group("arg").partition("|")
            path, _, key = where.rpartition(":")
            default = f"data/{m.group('kind')}.json"  # bench-value, explore-value
            found[(m.group("kind"), path or default, key)] += 1
    return found


def _leaves(data, prefix=""):
    if isinstance(data, dict):
        for key, value in data.items():
            if key != "machine":
                yield from _leaves(value, f"{prefix}{key}.")
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield from _leaves(value, f"{prefix}{i}.")
    elif isinstance(data, float):
        yield prefix.rstrip("."), data


def test_each_figure_is_cited_once():
    cited = _citations()
    assert cited, "no page cites a benchmark figure"
    twice = {k: n for k, n in cited.items() if n > 1}
    assert not twice, f"figures cited more than once: {twice}"
    for kind, path, key in cited:
        assert (DOCS / path).is_file(), path
        if kind == "bench":
            hooks.bench_value(key, path)  # raises where the key is not in the file
        else:
            hooks.explore_value(key)


@pytest.mark.parametrize("source", sorted(p.name for p in (DOCS / "data").glob("*.json")))
def test_no_figure_is_copied_by_hand(source):
    """A figure of a benchmark file, as the docs render it (4 significant digits, or 3 with a
    power of ten), appears in no page's own text: only a marker may put it there."""
    data = json.loads((DOCS / "data" / source).read_text())
    renderings = {}
    for key, value in _leaves(data):
        if value == round(value) or abs(value) < 1e-3:
            continue  # whole numbers and tiny shares: too common to tell
        for text in {hooks._num(value), hooks._styled(value, "sci")}:
            if len(text.replace(".", "").replace("-", "")) >= 4:
                renderings[text] = key
    for page in PAGES:
        text = VALUE_MARKER.sub("", page.read_text())
        text = re.sub(r"<!-- pstopt:[^>]*-->", "", text)
        copied = {
            r: k
            for r, k in renderings.items()
            if re.search(rf"(?<![\d.]){re.escape(r)}(?![\d])", text)
        }
        assert not copied, f"{page.relative_to(ROOT)} copies {source} by hand: {copied}"


def test_demo_numbers_keep_the_front_and_compute_the_savings():
    """``tools/demo_numbers.py`` (the Validation page's ``docs/data/demo.json``, of the report
    ``make demo`` writes): the front's fuel by name, the paper designs' left to their pages,
    the best design's fuel saving against paper-tc and the dynamic agreement computed; the
    committed file has the keys the tool writes now."""
    sys.path.insert(0, str(ROOT / "tools"))
    import demo_numbers

    def fuel(design, control, litres):
        return {"design": design, "control": control, "fuel_l": litres, "fuel_l_per_h": 30 * litres,
                "feasible": True}  # fmt: skip

    def dynamic(design, difference, saving):
        return {"design": design, "quasi-static E_CE [kJ]": "4000.0",
                "dynamic E_CE [kJ]": "4010.0", "difference": difference,
                "dynamic saving vs paper-pst": saving, "dynamic verdict": "feasible"}  # fmt: skip

    numbers = {key: 1.0 for key in demo_numbers.KEPT} | {
        "fuel": [fuel("paper-tc", "converter", 0.4), fuel("paper-pst", "paper", 0.38)]
        + [
            fuel("front 1 (pst-oc-paper S90-130/S90-130)", c, v)
            for c, v in (("paper", 0.36), ("best-speed", 0.32), ("dp", 0.3))
        ],  # fmt: skip
        "dynamic": [
            dynamic("paper-pst", "+0.29 %", "+0.00 %"),
            dynamic("front #1 (PST-OC-PAPER S90-130/S90-130)", "-0.30 %", "+6.95 %"),
        ],  # fmt: skip
    }
    out = demo_numbers.demo_numbers(numbers)
    assert list(out["fuel"]) == ["front-1"]
    assert out["fuel"]["front-1"]["label"] == "front 1 (pst-oc-paper S90-130/S90-130)"
    saving = out["best_pst_fuel_saving_vs_paper_tc"]
    assert saving["paper"] == pytest.approx(0.1) and saving["dp"] == pytest.approx(0.25)
    assert out["dynamic"]["front-1"]["saving_vs_paper_pst"] == pytest.approx(0.0695)
    assert out["dynamic_front_largest_difference"] == pytest.approx(0.003)
    committed = json.loads((DOCS / "data" / "demo.json").read_text())
    assert committed.keys() == out.keys()


def test_architecture_numbers_and_what_the_page_says_of_them():
    """``tools/demo_numbers.py architectures`` (``docs/data/architectures.json``): the families
    by name in the report's order, the largest dynamic difference and speed error over the
    completed runs; and what the Validation page says in words of the committed file holds:
    every family's best follows both cycles within every limit, the paper's PST assignment
    comes behind the carrier-on-the-output sibling, the carrier-on-a-unit layouts have no
    feasible design."""
    sys.path.insert(0, str(ROOT / "tools"))
    import demo_numbers

    def check(difference, rms, completed=True, feasible=True):
        return {"difference": difference, "tracking_rms_kmh": rms, "completed": completed,
                "feasible": feasible}  # fmt: skip

    study = {
        "families": [
            {
                "family": "output-coupled",
                "dynamic": {"a": check(-0.003, 0.1), "b": check(0.004, 0.3)},
            },
            {
                "family": "hst",
                "dynamic": {
                    "a": check(None, 2.0, completed=False, feasible=False),
                    "b": check(-0.006, 0.2),
                },
            },
        ],  # fmt: skip
        "architectures": {},
        "pareto_families": ["input-coupled", "output-coupled"],
    }
    out = demo_numbers.architecture_numbers(study)
    assert list(out["architecture_study"]["families"]) == ["output-coupled", "hst"]
    assert out["architecture_study"]["pareto_families"] == "input-coupled and output-coupled"
    assert out["architecture_dynamic_largest_difference"] == pytest.approx(0.006)
    assert out["architecture_dynamic_largest_rms_kmh"] == pytest.approx(2.0)
    assert out["architecture_dynamic_all_feasible"] is False

    committed = json.loads((DOCS / "data" / "architectures.json").read_text())
    assert {"architecture_study", "architecture_dynamic_largest_difference"} <= committed.keys()
    page = (DOCS / "validation.md").read_text()
    best = committed["architecture_study"]["architectures"]
    assert "each within\nevery limit" in page and committed["architecture_dynamic_all_feasible"]
    assert "pst-oc-paper, comes behind its" in page
    assert best["pst-oc-paper"]["engine_energy_kj"] > best["pst-oc-carrier-out"]["engine_energy_kj"]
    assert "had no design that\nfollows the cycle" in page
    for name in ("pst-oc-carrier-unit", "pst-ic-carrier-unit"):
        assert best[name]["feasible_designs"] == 0


def test_bench_ab_names_a_checkout_without_its_environment(tmp_path, capsys):
    """``tools/bench_ab.py`` (the Performance page's back-to-back comparison): a checkout
    without a virtual environment is one line naming it, not a traceback; bad counts too."""
    sys.path.insert(0, str(ROOT / "tools"))
    import bench_ab

    with pytest.raises(SystemExit) as stop:
        bench_ab.main([str(tmp_path)])
    assert str(stop.value) == (
        f"error: {tmp_path}/.venv/bin/python: no virtual environment (run `make setup` in "
        f"{tmp_path})"
    )
    with pytest.raises(SystemExit):
        bench_ab.main([str(tmp_path), "--repeats", "0"])
    assert "--repeats and --threads must be at least 1" in capsys.readouterr().err
