"""Architectures take turns of their share of a batch from the first batch (a study stopped
after it has visited every architecture), and ``--trials N`` is the total after a resume,
whatever a killed run left open."""

import subprocess
import sys
import textwrap

import pytest

from pstopt.studies import search
from pstopt.studies.study import STUDIES_DIR, load_study, parse_study

DEFAULT = STUDIES_DIR / "paper-wheel-loader.toml"
SMALL = STUDIES_DIR / "small-pst.toml"


class _Stop(Exception):
    pass


def test_the_first_batch_visits_every_architecture(tmp_path, monkeypatch):
    """The default study (inner search cut to 1 generation) asked for 100 000 visits: its first
    batch of 128 no longer goes to the HST alone. The HST's turn (34 of 128) is more than its
    25 cells, so it visits those and the PST its 70 (its share, 94, capped at its cells)."""
    text = DEFAULT.read_text().replace("inner_generations = 16", "inner_generations = 1")
    spec = parse_study(text, str(DEFAULT), base=DEFAULT.parent, path=DEFAULT)
    told = []
    tell = search.tell_results

    def tell_then_stop(study, space, trials, results):
        tell(study, space, trials, results)
        told.append((study.study_name.split(":")[1], len(trials)))
        if sum(n for _, n in told) >= 95:
            raise _Stop  # stopped once the first batch is told

    monkeypatch.setattr(search, "tell_results", tell_then_stop)
    with pytest.raises(_Stop):
        search.run_search(spec, str(tmp_path / "study.journal"), trials=100_000)
    assert told == [("hst", 25), ("pst-oc-paper", 70)]
    frame = search.trials_frame(spec, str(tmp_path / "study.journal"))
    cells = frame.groupby("architecture")[["unit1", "unit2", "topology"]].apply(
        lambda g: len(g.drop_duplicates())
    )
    assert cells.to_dict() == {"hst": 25, "pst-oc-paper": 70}  # every cell once


def test_turn_sizes_are_shares_of_the_batch():
    inf = float("inf")
    # in proportion to the targets
    assert search.turn_sizes(32, {"a": 32, "b": 64}, {"a": 32, "b": 64}, {"a": inf, "b": inf}) == {
        "a": 11,
        "b": 21,
    }
    # fewer cells left than a turn: the others take the rest of the batch
    assert search.turn_sizes(
        128, {"a": 25_000, "b": 75_000}, {"a": 25_000, "b": 75_000}, {"a": 25, "b": 200}
    ) == {"a": 25, "b": 103}
    # at least one, at most what may still be asked
    assert search.turn_sizes(
        32, {"a": 10, "b": 100_000}, {"a": 3, "b": 100_000}, {"a": inf, "b": inf}
    ) == {"a": 1, "b": 32}


KILLER = textwrap.dedent("""
    import os, signal, sys
    from pstopt.studies import search
    from pstopt.studies.study import parse_study
    from pathlib import Path
    path = Path(sys.argv[1])
    spec = parse_study(path.read_text(), str(path), base=path.parent, path=path)
    calls = []
    score = search.score_trials
    def score_then_die(space, arch, trials):
        calls.append(len(trials))
        if len(calls) == int(sys.argv[3]):       # a whole batch asked, not yet told
            os.kill(os.getpid(), signal.SIGKILL)
        return score(space, arch, trials)
    search.score_trials = score_then_die
    search.run_search(spec, sys.argv[2], trials=100000)
""")


def test_trials_is_the_total_after_a_resume_of_a_killed_run(tmp_path):
    """Killed (SIGKILL) while its fourth batch is scored, after 3 batches were told, then
    resumed with --trials a little above what it holds: it ends at exactly that total (on
    a087ea5 the open batch was finished whole, beyond it)."""
    study = tmp_path / "small-both.toml"
    study.write_text(
        SMALL.read_text()
        .replace('architectures = ["pst-oc-paper"]', 'architectures = ["hst", "pst-oc-paper"]')
        .replace('name = "small-pst"', 'name = "small-both"')
        .replace("gear_ratio_1 = 20.0", "gear_ratio_1 = [8.0, 40.0]")
        .replace("points = 10", "points = 4")
        .replace("batch = 32", "batch = 16")
    )
    journal = str(tmp_path / "study.journal")
    r = subprocess.run(
        [sys.executable, "-c", KILLER, str(study), journal, "4"], capture_output=True, text=True
    )
    assert r.returncode == -9, r.stderr
    spec = load_study(study)
    held = len(search.trials_frame(spec, journal))
    assert 0 < held <= 48
    total = held + 5  # fewer than the batch left open
    out = search.run_search(spec, journal, trials=total)
    assert out["trials"] == len(search.trials_frame(spec, journal)) == total
    again = search.run_search(spec, journal, trials=total + 20)
    assert again["trials"] == total + 20
