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
