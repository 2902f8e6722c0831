"""The quasi-static kernel of this checkout against another checkout's, back to back.

    python tools/bench_ab.py ../other-checkout [--threads 2] [--repeats 8] [--json]

``pstopt bench`` times one checkout; on a shared machine its figures move by a factor of two
from one minute to the next, so two runs made one after the other do not compare. Here each
checkout runs in a process of its own, with its own virtual environment (``.venv`` in the
checkout: ``make setup`` there; for an older commit, ``git worktree add ../old COMMIT``), on
the batch ``pstopt bench`` times (10 000 random PST designs that meet the sizing norms, drawn
in the default study's space, on paper-120s at 0.1 s), compiled and run once before timing.
The two processes then take turns, one whole batch each, so that a change in the machine's
load falls on both; the best wall time of each and their ratio are printed, with the median
of the pairwise ratios (the figure a load change disturbs least). Needs in both checkouts
what ``pstopt bench`` used at a087ea5: ``studies.bench.feasible_pst_designs``,
``simulate.batch.batch_from_designs`` and ``simulate.quasistatic.Scenario`` /
``simulate_batch``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DESIGNS = 10_000

#: What each checkout's process runs: the bench's batch, then one timed run per line it reads.
WORKER = """
import sys, time
import numba
from pstopt.catalog import load_catalog
from pstopt.simulate.batch import batch_from_designs
from pstopt.simulate.quasistatic import Scenario, simulate_batch
from pstopt.studies.bench import feasible_pst_designs
numba.set_num_threads(int(sys.argv[1]))
catalog = load_catalog()
scenario = Scenario.build(catalog.cycle("paper-120s"), catalog.vehicle("paper-10t"),
                          catalog.engine("jd-4045-90kw"))
batch = batch_from_designs(feasible_pst_designs(catalog, int(sys.argv[2]), 0), catalog)
simulate_batch(batch, scenario, backend="numba")
print("ready", scenario.load.steps, flush=True)
for _ in sys.stdin:
    t0 = time.perf_counter()
    simulate_batch(batch, scenario, backend="numba")
    print(time.perf_counter() - t0, flush=True)
"""


def _python(checkout: Path) -> Path:
    """The checkout's own interpreter; exits naming it where there is none."""
    python = checkout / ".venv" / "bin" / "python"
    if not python.is_file():
        sys.exit(f"error: {python}: no virtual environment (run `make setup` in {checkout})")
    return python


def _start(checkout: Path, threads: int) -> tuple[subprocess.Popen, int]:
    python = _python(checkout)
    process = subprocess.Popen(
        [str(python), "-c", WORKER, str(threads), str(DESIGNS)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=checkout,
    )
    line = process.stdout.readline().split()
    if not line or line[0] != "ready":
        sys.exit(f"error: {checkout}: its bench batch did not start (exit {process.wait()})")
    return process, int(line[1])


def compare(other: Path, threads: int, repeats: int) -> dict:
    """Wall times [s] of this checkout's and ``other``'s kernel on the bench's batch, taking
    turns ``repeats`` times on ``threads`` threads, with their design-steps/s and ratios."""
    checkouts = {"this": ROOT, "other": other.resolve()}
    for path in checkouts.values():
        _python(path)  # both there before either starts
    started = {name: _start(path, threads) for name, path in checkouts.items()}
    walls: dict[str, list[float]] = {name: [] for name in checkouts}
    for _ in range(repeats):
        for name, (process, _) in started.items():
            process.stdin.write("go\n")
            process.stdin.flush()
            walls[name].append(float(process.stdout.readline()))
    for process, _ in started.values():
        process.stdin.close()
        process.wait()
    steps = started["this"][1]
    return {
        "designs": DESIGNS,
        "steps": steps,
        "threads": threads,
        "repeats": repeats,
        **{
            name: {
                "checkout": str(checkouts[name]),
                "best_s": min(w),
                "median_s": statistics.median(w),
                "design_steps_per_s": DESIGNS * steps / min(w),
            }
            for name, w in walls.items()
        },
        "speed_up_best": min(walls["other"]) / min(walls["this"]),
        "speed_up_pairwise_median": statistics.median(
            o / t for t, o in zip(walls["this"], walls["other"])
        ),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("other", type=Path, help="the other checkout (with its own .venv)")
    parser.add_argument("--threads", type=int, default=2, help="numba threads (default 2)")
    parser.add_argument("--repeats", type=int, default=8, help="turns each (default 8)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.threads < 1:
        parser.error("--repeats and --threads must be at least 1")
    figures = compare(args.other, args.threads, args.repeats)
    if args.json:
        print(json.dumps(figures, indent=1))
        return
    for name in ("this", "other"):
        f = figures[name]
        print(
            f"{name:5s} {f['checkout']}: best {f['best_s']:.3f} s, median {f['median_s']:.3f} s, "
            f"{f['design_steps_per_s']:.3g} design-steps/s on {args.threads} threads"
        )
    print(
        f"this checkout {figures['speed_up_best']:.2f} times the other's (best times), "
        f"{figures['speed_up_pairwise_median']:.2f} (median of the turns' ratios)"
    )


if __name__ == "__main__":
    main()
