"""``pstopt report``: an HTML and Markdown report of a study's results folder.

    pstopt report RESULTS [--out DIR] [--grid GRID]

RESULTS is a folder written by ``pstopt study run`` (or ``grid``); its trials are read from
``trials.parquet``, or ``trials.csv`` when there is no Parquet file. Writes a self-contained
``index.html`` (figures embedded), ``explore.html`` (the interactive report, Plotly
inlined: open it offline; ``pstopt explore RESULTS`` serves it with a what-if panel) and
``report.md`` with its PNG figures into DIR (default
``RESULTS/report/``). With ``--grid`` (a grid results folder of the same study) the report
compares the search with the exhaustive grid.
"""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report",
        help="HTML and Markdown report of a study's results (Pareto front, traces)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("results", metavar="RESULTS", help="results folder of a study")
    parser.add_argument("--out", metavar="DIR", help="report folder (default RESULTS/report/)")
    parser.add_argument("--grid", metavar="GRID", help="grid results folder of the same study")
    parser.set_defaults(handler=run)


def run(args) -> int:
    from pathlib import Path

    from pstopt.reports.interactive import write_interactive
    from pstopt.reports.report import build_report

    numbers = build_report(args.results, args.out, grid_dir=args.grid)
    numbers["explore"] = write_interactive(
        args.results, Path(numbers["html"]).with_name("explore.html"), numbers=numbers
    )
    if "best_pst_saving" in numbers:
        reference = numbers.get("best_pst_saving_reference", "paper-pst")
        print(
            f"best feasible PST: {numbers['best_pst_energy_kj']:.1f} kJ, "
            f"{100 * numbers['best_pst_saving']:.2f} % less engine energy than {reference} "
            f"({numbers[reference.replace('-', '_') + '_energy_kj']:.1f} kJ)"
        )
    if "grid" in numbers:
        g = numbers["grid"]
        line = (
            f"search vs grid: best {100 * g['best_gap']:+.3f} % with "
            f"{100 * g['evaluation_share']:.2f} % of the grid's evaluations"
        )
        if "hypervolume_ratio" in g:
            line += f", hypervolume ratio {g['hypervolume_ratio']:.4f}"
        print(line)
    if numbers.get("fuel"):
        import pandas as pd

        from pstopt.reports.fuel import fuel_summary

        wide = fuel_summary(pd.DataFrame(numbers["fuel"]))
        print(
            "fuel per cycle [L] and mean rate [L/h] by engine-speed control "
            "(paper: constant speed; best-speed: the free-speed bound; dp: with inertia):"
        )
        print(wide.to_string(index=False, float_format=lambda v: f"{v:.4g}", na_rep="-"))
    print(f"wrote {numbers['markdown']}")
    print(f"interactive report: {numbers['explore']}")
    print(f"report: {numbers['html']}")
    return 0
