"""``pstopt simulate``: score reference or user designs on a drive cycle."""

from __future__ import annotations

import json
import sys

from pstopt.cli.output import CATALOG_HELP


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate designs over a drive cycle (engine energy, efficiency, losses)",
        description="Drive-cycle simulation of one or more designs: the quasi-static scoring engine, or "
        "with --model dynamic the time-domain model of the paper's Section 4 (adds speed "
        "tracking, valve and shift losses, the energy balance). Each design runs with its "
        "own vehicle and engine. Energies in kJ, dp in bar, speeds in rpm; efficiency is "
        "Eq. (26) as a fraction.",
    )
    p.add_argument(
        "--design",
        action="append",
        required=True,
        metavar="NAME|PATH",
        help="design file or catalogue name (repeat for several)",
    )
    p.add_argument(
        "--cycle",
        default="paper-120s",
        metavar="NAME|PATH",
        help="drive cycle (default paper-120s)",
    )
    p.add_argument(
        "--vehicle",
        metavar="NAME|PATH",
        help="vehicle for every design (default: each design's own, else paper-10t)",
    )
    p.add_argument("--catalog", metavar="DIR", help=CATALOG_HELP)
    p.add_argument(
        "--model",
        choices=["quasistatic", "dynamic"],
        default="quasistatic",
        help="simulation model",
    )
    p.add_argument(
        "--control",
        choices=["paper", "best-speed", "dp"],
        help="engine-speed control for every design (quasi-static default: each design's "
        "own 'control', else paper): paper = constant engine_speed_rpm (Section 4.4); "
        "best-speed = least-fuel speed per interval; dp = dynamic programming with "
        "the engine's inertia and a speed-rate limit (catalog/data/control.toml). With "
        "--model dynamic: the dynamic model takes that control's quasi-static "
        "engine-speed schedule as its engine set speed and reports the quasi-static "
        "fuel beside its own (fuel_kg_quasistatic, fuel_vs_quasistatic)",
    )
    p.add_argument(
        "--params",
        metavar="NAME|PATH",
        help="dynamic model: parameter set (catalog/data/dynamic/NAME.toml or a file; default 'default')",
    )
    # A string, checked in the handler: a bad step is bad input (one line, exit 1), not a usage error.
    p.add_argument(
        "--dt", metavar="S", help="dynamic model: time step [s] (default: the parameter set's)"
    )
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument(
        "--trace", metavar="OUT.csv", help="write the per-step trace of the (first) design"
    )
    p.add_argument("--plot", metavar="OUT.png", help="draw the paper's Figs. 10-14 for the designs")
    p.set_defaults(handler=run)


def run(args) -> int:
    from pstopt.catalog import load_catalog
    from pstopt.errors import InputError, Problem
    from pstopt.simulate.designs import simulate_designs
    from pstopt.simulate.dynamic import time_step_problem

    from pstopt.cli.output import figure_file, output_file

    if args.trace:
        output_file(args.trace, "--trace", (".csv",))
    if args.plot:
        figure_file(args.plot, "--plot")
    catalog = load_catalog(args.catalog)
    designs = [catalog.design(d) for d in args.design]
    params = dt = None
    if args.model == "dynamic":
        params = catalog.dynamic(args.params or "default")
        if args.dt is not None:
            problem = time_step_problem(
                args.dt, catalog.cycle(args.cycle)["time_s"], params, where="--dt"
            )
            if problem:
                raise InputError(problem)
            dt = float(args.dt)
    else:
        for option, value in (("--dt", args.dt), ("--params", args.params)):
            if value is not None:
                raise InputError(
                    Problem(option, None, None, "applies to --model dynamic only", value)
                )
    want_traces = bool(args.trace or args.plot)
    results, traces = simulate_designs(
        designs,
        catalog,
        args.cycle,
        vehicle=args.vehicle,
        model=args.model,
        params=params,
        dt=dt,
        traces=want_traces,
        control=args.control,
    )
    label = "dynamic" if args.model == "dynamic" else "quasi-static"
    if args.trace:
        traces[designs[0].name].to_csv(args.trace, index=False, float_format="%.6g")
    if args.plot:
        from pstopt.reports.figures import plot_traces

        plot_traces(traces, args.plot, title=f"{', '.join(traces)} on {args.cycle} ({label})")
    if args.json:
        records = results.to_dict(orient="records")
        out = records[0] if len(records) == 1 else records
        json.dump(out, sys.stdout, indent=2, default=float)
        print()
        return 0
    print_results(results, args.cycle, label)
    for path in (args.trace, args.plot):
        if path:
            print(f"wrote {path}")
    return 0


def print_results(results, cycle_name: str, label: str = "quasi-static") -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=escape(f"{label.capitalize()} results on {cycle_name}"))
    table.add_column("quantity")
    for name in results["name"]:
        table.add_column(escape(str(name)), justify="right")
    skip = {"name", "reasons"}
    for col in results.columns:
        if col in skip:
            continue
        cells = []
        for v in results[col]:
            if isinstance(v, float) and v != v:  # NaN: not computed, or infeasible under it
                cells.append("-")
                continue
            cells.append(f"{v:.4g}" if isinstance(v, float) else escape(str(v)))
        table.add_row(col, *cells)
    console = Console()
    console.print(table)
    for _, row in results.iterrows():
        if row["reasons"]:
            console.print(
                f"[bold]{escape(str(row['name']))}[/bold] infeasible: "
                + escape("; ".join(row["reasons"]))
            )
