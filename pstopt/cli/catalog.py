"""``pstopt catalog``: check a catalogue folder, list what it holds, draw a unit's efficiency map
or an engine's fuel map, fit the paper's Eq. (19) loss model to measurements, import a
measured log as a cycle.

Each subcommand is an ``add_*`` function in :data:`SUBCOMMANDS`; to add one, write a function
that adds its parser to the ``catalog`` subparsers (with ``set_defaults(handler=...)``, the
handler returning an exit code) and append it there. The kinds ``list`` shows are the entries
of :data:`LIST_KINDS`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from collections.abc import Callable

from pstopt.cli.output import CATALOG_HELP


def _within(file: str, folder: Path | None) -> str:
    """``file`` relative to ``folder`` where it is inside (a workspace's overlay)."""
    if folder is not None and Path(file.rsplit(":", 1)[0]).is_relative_to(folder):
        return str(Path(file).relative_to(folder))
    return file


def _plural(count: int, word: str) -> str:
    return f"{count} {word}" if count == 1 else f"{count} {word}s"


def _relative(problem, root: Path):
    """The problem with its file named relative to the catalogue folder, where it is inside."""
    path = Path(problem.file)
    if root not in path.parents:
        return problem
    return dataclasses.replace(problem, file=str(path.relative_to(root)))


# --- check -----------------------------------------------------------------------------------


def check(args: argparse.Namespace) -> int:
    """Validate a catalogue folder: every problem one per line and exit code 1, or a summary."""
    from pstopt.catalog.validate import SINGULAR, read_catalog
    from pstopt.catalog.workspace import catalog_folders

    root, overlay = catalog_folders(args.dir)
    contents = read_catalog(root, overlay)
    problems = contents.problems
    where = root if overlay is None else f"{root} with the workspace's {overlay} over it"
    if problems:
        for problem in problems:
            print(_relative(problem, overlay or root))
        print(f"{_plural(len(problems), 'problem')} in catalog {where}", file=sys.stderr)
        return 1
    for notice in contents.notices:
        print(f"note: {notice}", file=sys.stderr)
    counts = [_plural(contents.count(kind), word) for kind, word in SINGULAR.items()]
    print(f"catalog OK: {', '.join(counts)} ({where})")
    return 0


def add_check(subparsers) -> None:
    parser = subparsers.add_parser(
        "check",
        help="validate a catalogue folder and report every problem",
        description="Validate every file of a catalogue folder. Prints each problem as "
        "'file:line: column: what is wrong (found X)' and exits 1, "
        "or a summary and exits 0.",
    )
    parser.add_argument(
        "dir",
        nargs="?",
        metavar="DIR",
        help="catalogue folder or workspace (default: the current folder when "
        "it is a workspace, else the embedded one)",
    )
    parser.set_defaults(handler=check)


# --- list ------------------------------------------------------------------------------------


def _unit_rows(catalog, kind: str) -> list[dict]:
    return catalog.units.reset_index(drop=True).to_dict(orient="records")


def _cycle_rows(catalog, kind: str) -> list[dict]:
    rows = []
    for name in catalog.names(kind):
        cycle = catalog.cycle(name)
        rows.append(
            {
                "name": name,
                "samples": len(cycle),
                "duration_s": float(cycle["time_s"].iloc[-1]),
                "max_speed_kmh": float(cycle["speed_kmh"].abs().max()),
                "gears": (
                    sorted(int(g) for g in cycle["gear"].unique())
                    if "gear" in cycle
                    else "vehicle's shift rule"
                ),
            }
        )
    return rows


def _item_rows(loader: str) -> Callable:
    """Rows of a kind whose items load as dataclasses through ``Catalog.<loader>(name)``."""

    def rows(catalog, kind: str) -> list[dict]:
        load = getattr(catalog, loader)
        return [dataclasses.asdict(load(name)) for name in catalog.names(kind)]

    return rows


def _engine_rows(catalog, kind: str) -> list[dict]:
    """Engines, with ``fuel``: the fuel map's file, or the Willans line."""
    rows = _item_rows("engine")(catalog, kind)
    for row in rows:
        row["fuel"] = row["fuel_map"]["file"] if row["fuel_map"] else "Willans line"
    return rows


def _architecture_rows(catalog, kind: str) -> list[dict]:
    """Architectures with their family, ratio variables and a one-line schematic per mode."""
    from pstopt.kinematics import schematic

    rows = []
    for name in catalog.names(kind):
        arch = catalog.architecture(name)
        if not arch.layouts:
            picture = "engine=converter pump; turbine -> powershift gearbox -> axle"
        elif arch.modes:
            picture = " | ".join(
                f"range {g + 1} ({mode}): {schematic(lay)}"
                for g, (mode, lay) in enumerate(zip(arch.modes, arch.layouts))
            )
        else:
            picture = schematic(arch.layouts[0])
        rows.append(
            {
                "name": name,
                "family": arch.family,
                "ratios": list(arch.ratio_variables),
                "modes": list(arch.modes),
                "schematic": picture,
                "description": arch.description,
                "source": arch.source,
            }
        )
    return rows


@dataclasses.dataclass(frozen=True)
class ListKind:
    """A kind ``pstopt catalog list`` shows: one plain dict per item (every field goes to
    ``--json``) and the table's columns as (field, header)."""

    rows: Callable[[object, str], list[dict]]
    columns: tuple[tuple[str, str], ...]


#: What ``pstopt catalog list KIND`` shows, by kind (a name ``Catalog.names`` accepts).
LIST_KINDS = {
    "architectures": ListKind(
        _architecture_rows,
        (
            ("name", "name"),
            ("family", "family"),
            ("schematic", "schematic"),
            ("ratios", "ratio variables"),
        ),
    ),
    "units": ListKind(
        _unit_rows,
        (
            ("id", "id"),
            ("displacement_cc", "displ. [cc]"),
            ("max_speed_rpm", "max speed [rpm]"),
            ("rated_speed_rpm", "rated speed [rpm]"),
            ("max_pressure_bar", "max p [bar]"),
            ("torque_nm_per_bar", "torque [N m/bar]"),
            ("inertia_kgm2", "inertia [kg m2]"),
            ("mass_kg", "mass [kg]"),
            ("cost", "rel. cost [-]"),
            ("loss_model", "loss model"),
        ),
    ),
    "engines": ListKind(
        _engine_rows,
        (
            ("name", "name"),
            ("rated_power_kw", "rated power [kW]"),
            ("rated_speed_rpm", "rated speed [rpm]"),
            ("low_idle_rpm", "low idle [rpm]"),
            ("high_idle_rpm", "high idle [rpm]"),
            ("fuel", "fuel"),
            ("description", "description"),
        ),
    ),
    "vehicles": ListKind(
        _item_rows("vehicle"),
        (
            ("name", "name"),
            ("mass_kg", "mass [kg]"),
            ("max_cargo_kg", "max cargo [kg]"),
            ("max_speed_kmh", "max speed [km/h]"),
            ("rated_power_kw", "rated power [kW]"),
            ("description", "description"),
        ),
    ),
    "cycles": ListKind(
        _cycle_rows,
        (
            ("name", "name"),
            ("samples", "samples"),
            ("duration_s", "duration [s]"),
            ("max_speed_kmh", "max speed [km/h]"),
            ("gears", "gears"),
        ),
    ),
    "designs": ListKind(
        _item_rows("design"),
        (
            ("name", "name"),
            ("architecture", "arch."),
            ("unit1", "unit 1"),
            ("unit2", "unit 2"),
            ("gearbox_ratios", "gearbox [-]"),
            ("axle_ratio", "axle [-]"),
            ("planetary_ratio", "i_o [-]"),
            ("split_ratio_1", "i1 [-]"),
            ("split_ratio_2", "i2 [-]"),
            ("engine", "engine"),
            ("engine_speed_rpm", "engine speed [rpm]"),
        ),
    ),
    "loss-models": ListKind(
        _item_rows("loss_model"),
        (("name", "name"), ("form", "form"), ("params", "parameters"), ("source", "source")),
    ),
    "dynamic": ListKind(
        _item_rows("dynamic"),
        (
            ("name", "name"),
            ("time_step_s", "time step [s]"),
            ("unit1_time_constant_s", "t_1 [s]"),
            ("unit2_time_constant_s", "t_2 [s]"),
            ("shift_time_s", "shift [s]"),
            ("source", "source"),
        ),
    ),
}


def _cell(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return ", ".join(_cell(v) for v in value)
    if isinstance(value, dict):
        return ", ".join(f"{k}={_cell(v)}" for k, v in value.items())
    return str(value)


def list_items(args: argparse.Namespace) -> int:
    """Print the items of one kind as a table (or JSON); without a kind, the names of everything."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from pstopt.catalog.loader import load_catalog

    catalog = load_catalog(args.catalog)
    where = (
        catalog.root if catalog.overlay is None else f"{catalog.root} + workspace {catalog.overlay}"
    )
    if args.kind is None:
        names = {kind: catalog.names(kind) for kind in LIST_KINDS}
        if args.json:
            print(json.dumps(names, indent=2))
            return 0
        table = Table(
            title=escape(f"catalog {where}"),
            caption=None if catalog.overlay is None else "(user): from the workspace",
        )
        for column in ("kind", "count", "names"):
            table.add_column(column)
        for kind, found in names.items():
            shown = [
                name
                + (
                    " (user)"
                    if catalog.origin(kind, name)[0] == "user" and catalog.overlay is not None
                    else ""
                )
                for name in found
            ]
            table.add_row(kind, str(len(found)), escape(", ".join(shown) or "-"))
    else:
        kind = LIST_KINDS[args.kind]
        rows = kind.rows(catalog, args.kind)
        for row in rows:  # where each comes from: shipped, or the user's file
            row["origin"], row["file"] = catalog.origin(args.kind, row.get("id", row.get("name")))
        if args.json:
            print(json.dumps(rows, indent=2, default=str))
            return 0
        table = Table(title=escape(f"{args.kind} in {where}"))
        columns = (*kind.columns, ("from", "from"))
        for name, header in columns:
            table.add_column(escape(header), overflow="fold", no_wrap=name in ("id", "name"))
        for row in rows:
            row["from"] = (
                "shipped"
                if row["origin"] == "shipped"
                else f"user: {_within(row['file'], catalog.overlay)}"
            )
            table.add_row(*(escape(_cell(row.get(name))) for name, _ in columns))
    Console().print(table)
    return 0


def add_list(subparsers) -> None:
    parser = subparsers.add_parser(
        "list",
        help="list the units, engines, vehicles, ... of a catalogue",
        description="List the items of a catalogue (of every kind when none is given).",
    )
    parser.add_argument("kind", nargs="?", choices=list(LIST_KINDS), help="what to list")
    parser.add_argument("--catalog", metavar="DIR", help=CATALOG_HELP)
    parser.add_argument(
        "--json", action="store_true", help="machine-readable JSON instead of a table"
    )
    parser.set_defaults(handler=list_items)


def plot_unit(args: argparse.Namespace) -> int:
    from pstopt.catalog import load_catalog
    from pstopt.reports.unit_map import plot_unit_map

    from pstopt.cli.output import figure_file

    figure_file(args.out, "--out")
    plot_unit_map(load_catalog(args.catalog), args.id, args.out, pump=not args.motor)
    print(f"wrote {args.out}")
    return 0


def add_plot_unit(subparsers) -> None:
    parser = subparsers.add_parser(
        "plot-unit",
        help="draw the efficiency map of a unit from its loss model",
        description="Total efficiency of a catalogue unit over speed [rpm] x dp [bar] at several "
        "displacements, from the unit's loss model.",
    )
    parser.add_argument("id", help="unit id, e.g. S90-075")
    parser.add_argument("--out", required=True, metavar="MAP.png", help="where to write the figure")
    parser.add_argument("--motor", action="store_true", help="motor efficiency instead of pump")
    parser.add_argument("--catalog", metavar="DIR", help=CATALOG_HELP)
    parser.set_defaults(handler=plot_unit)


def plot_engine(args: argparse.Namespace) -> int:
    from pstopt.catalog import load_catalog
    from pstopt.errors import InputError, Problem
    from pstopt.cli.output import figure_file
    from pstopt.reports.engine_map import plot_engine_map

    figure_file(args.out, "--out")
    catalog = load_catalog(args.catalog)
    engine = catalog.engine(args.engine)
    traces, title = None, ""
    if args.design:
        from pstopt.simulate.designs import simulate_designs

        designs = [catalog.design(d) for d in args.design]
        for d in designs:
            if d.engine != engine.name:
                raise InputError(
                    Problem(
                        d.name,
                        None,
                        "engine",
                        f"the design runs on another engine, not {engine.name}",
                        d.engine,
                    )
                )
        cycle = args.cycle or "paper-120s"
        _, traces = simulate_designs(designs, catalog, cycle, traces=True)
        title = f"{engine.name}: {', '.join(traces)} on {cycle} (quasi-static)"
    elif args.cycle:
        raise InputError(Problem("--cycle", None, None, "applies with --design only", args.cycle))
    plot_engine_map(engine, args.out, traces, title)
    print(f"wrote {args.out}")
    return 0


def add_plot_engine(subparsers) -> None:
    parser = subparsers.add_parser(
        "plot-engine",
        help="draw an engine's fuel map, full-load curve and a design's points",
        description="BSFC [g/kWh] of a catalogue engine over speed [rpm] x brake torque [N m] "
        "from its fuel map (below the map's lowest torque, the Willans line fitted "
        "to it; without a map, the engine's Willans line), with the full-load curve "
        "and, with --design, each design's operating point per interval of the cycle "
        "(quasi-static model).",
    )
    parser.add_argument("engine", metavar="ENGINE", help="engine name or file")
    parser.add_argument("--out", required=True, metavar="MAP.png", help="where to write the figure")
    parser.add_argument(
        "--design",
        action="append",
        metavar="NAME|PATH",
        help="a design on this engine whose operating points to draw (repeat for several)",
    )
    parser.add_argument(
        "--cycle",
        metavar="NAME|PATH",
        help="drive cycle of the operating points (default paper-120s)",
    )
    parser.add_argument("--catalog", metavar="DIR", help=CATALOG_HELP)
    parser.set_defaults(handler=plot_engine)


def fit_loss(args: argparse.Namespace) -> int:
    from pstopt.simulate.polynomial import fit_file, write_fitted

    fitted = fit_file(args.measurements, args.degree)
    toml = write_fitted(fitted, args.out, args.name, args.displacement_cc)
    print(
        f"fitted {len(fitted.table)} terms to {fitted.points} points: rms residual "
        f"{fitted.rms_torque_nm:.3g} N m, {fitted.rms_flow_lpm:.3g} L/min; wrote {toml} and "
        f"{args.name}.csv"
    )
    return 0


def add_fit_loss(subparsers) -> None:
    parser = subparsers.add_parser(
        "fit-loss",
        help="fit the paper's Eq. (19) polynomial loss model to measured losses",
        description="Least-squares fit of T_s and Q_s as polynomials in speed [rpm], dp [bar] and "
        "displacement fraction [-] (Eq. 19) to a CSV with columns speed_rpm, dp_bar, "
        "beta, torque_loss_nm, flow_loss_lpm. Writes NAME.toml and NAME.csv into --out "
        "(e.g. a catalogue's loss_models/ folder); point a unit's loss_model at NAME.",
    )
    parser.add_argument("measurements", help="CSV of measured losses")
    parser.add_argument("--name", required=True, help="name of the loss model to write")
    parser.add_argument(
        "--displacement-cc",
        type=float,
        required=True,
        help="displacement of the tested unit [cc/rev]",
    )
    parser.add_argument("--degree", type=int, default=5, help="total degree (default 5, as Eq. 19)")
    parser.add_argument("--out", default=".", metavar="DIR", help="folder to write into")
    parser.set_defaults(handler=fit_loss)


def import_cycle(args: argparse.Namespace) -> int:
    """Import a measured log as a cycle file; print where each column came from."""
    from pstopt.catalog.import_log import import_cycle as build, write_cycle

    radius = None
    if args.vehicle:
        from pstopt.catalog import load_catalog

        radius = load_catalog(args.catalog).vehicle(args.vehicle).rolling_radius_m
    cycle = build(args.log, args.mapping, rolling_radius_m=radius, step_s=args.step)
    out = write_cycle(cycle, args.out)
    for line in cycle.header():
        print(line)
    print(f"wrote {out}: {len(cycle.table)} samples, {float(cycle.table['time_s'].iloc[-1]):g} s")
    return 0


def add_import_cycle(subparsers) -> None:
    parser = subparsers.add_parser(
        "import-cycle",
        help="turn a measured log (CSV) into a cycle file",
        description="Read a machine's log with a column mapping (TOML: time, speed, optional "
        "direction, gear, pump pressure and flow; a load profile for the rest), sort "
        "it by time, drop repeated stamps, refuse or bridge gaps, low-pass filter and "
        "resample it to the cycle step, and write a cycle CSV whose header says "
        "where each column came from.",
    )
    parser.add_argument("log", metavar="LOG.csv", help="the measured log")
    parser.add_argument(
        "--mapping", required=True, metavar="MAP.toml", help="column mapping and load profile"
    )
    parser.add_argument("--out", required=True, metavar="CYCLE.csv", help="cycle file to write")
    parser.add_argument(
        "--step",
        type=float,
        metavar="S",
        help="cycle step [s] (default: the mapping's clean.step_s, else 0.1)",
    )
    parser.add_argument(
        "--vehicle",
        metavar="NAME|PATH",
        help="vehicle whose rolling radius converts wheel rpm to speed",
    )
    parser.add_argument("--catalog", metavar="DIR", help=CATALOG_HELP)
    parser.set_defaults(handler=import_cycle)


# --- registration ----------------------------------------------------------------------------

SUBCOMMANDS = [add_check, add_list, add_plot_unit, add_plot_engine, add_fit_loss, add_import_cycle]


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "catalog",
        help="check and list the catalogue: units, engines, vehicles, cycles, designs",
        description="Check a catalogue folder (check), list what it holds (list), draw a unit's "
        "efficiency map (plot-unit) or an engine's fuel map (plot-engine), fit "
        "the paper's Eq. (19) loss model to measurements (fit-loss), turn a "
        "measured log into a cycle file (import-cycle).",
    )

    def usage(args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    parser.set_defaults(handler=usage)
    sub = parser.add_subparsers(dest="catalog_command", metavar="SUBCOMMAND")
    for add in SUBCOMMANDS:
        add(sub)
