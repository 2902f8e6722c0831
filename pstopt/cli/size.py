"""``pstopt size``: the sizing procedure of the paper's Section 3 from the command line.

Prints the load scenarios (Table 2), the Unit 2 and Unit 1 lookup tables of the HST (Table 3,
Eq. 5) and the PST (Tables 5, 6) with feasibility per unit, the planetary ratio i_o (Eq. 7) and
whether it can be built, the MILP selections with each proposed ratio checked against the
interval of its norms, and, for the paper's vehicle (or with --paper-check), the check of the
paper's printed values. The main tables use the chosen vehicle file throughout; the paper check
uses the paper's inputs. Where no whole gearbox ratio fits its interval, the proposal is a
multiple of the vehicle file's gear_ratio_step (default 0.1) inside it, and the nearest integer
is shown as outside.
``--json`` prints the same as one JSON object whose keys carry their units.
"""

from __future__ import annotations

import argparse
import json
from decimal import Decimal

from rich import box
from rich.console import Console
from rich.padding import Padding
from rich.table import Table
from rich.text import Text

from pstopt.catalog import DEFAULT_VEHICLE
from pstopt.cli.output import CATALOG_HELP
from pstopt.sizing.select import OBJECTIVES


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "size",
        help="size the hydraulic units and ratios of an HST and a PST (paper Section 3)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--vehicle",
        default=DEFAULT_VEHICLE,
        metavar="NAME|PATH",
        help="vehicle by catalogue name or path to a vehicle TOML file (default: paper-10t)",
    )
    parser.add_argument("--catalog", default=None, metavar="DIR", help=CATALOG_HELP)
    parser.add_argument(
        "--objective",
        default="displacement",
        choices=list(OBJECTIVES),
        help="selection objective: least total displacement [cc], cost "
        "[relative] or mass [kg] of Unit 1 + Unit 2 (default: displacement)",
    )
    parser.add_argument(
        "--paper-check",
        action="store_true",
        help="also check the paper's printed values (Tables 2, 3, 5, 6, "
        "Eqs. 5, 7), shown by default only for the paper's vehicle",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(handler=run)


# --- rendering --------------------------------------------------------------------------------------
REQUIRED_LABELS = {"required_displacement_cc": "needs cc", "required_speed_rpm": "needs rpm"}
AGREES = {
    "rounded": "yes",
    "truncated": "yes (trunc.)",
    "last digit": "yes (1 digit)",
    "tolerance": "yes (tolerance)",
}


def _num(value, digits=2) -> str:
    return "-" if value is None else f"{value:,.{digits}f}"


def _new_table(title: str | None, *columns: str) -> Table:
    table = Table(
        title=None if title is None else Text(title),
        box=box.SIMPLE_HEAD,
        title_justify="left",
        title_style="bold",
        header_style="bold cyan",
        pad_edge=False,
    )
    for col in columns:
        table.add_column(
            Text(col),
            justify="left" if col in ("Unit", "Item", "Ref", "Condition", "") else "right",
        )
    return table


def _add_row(table: Table, *cells, **options) -> None:
    """A row whose plain strings are text, not rich markup (units like "[cc]" stay)."""
    table.add_row(*(Text(c) if isinstance(c, str) else c for c in cells), **options)


def _lines(console, rows, indent: int = 2) -> None:
    """Bulleted or labelled lines whose wrapped text stays indented."""
    grid = Table.grid(padding=(0, 1), pad_edge=False)
    grid.add_column(no_wrap=True)
    grid.add_column()
    for label, text in rows:
        grid.add_row(label, text if isinstance(text, Text) else Text(str(text)))
    console.print(Padding(grid, (0, 0, 0, indent)))


def _render_scenarios(console, summary):
    t = _new_table(
        "Load scenarios (Table 2; Eq. 1 as a torque, T = F r)",
        "",
        "Condition",
        "a [m/s2]",
        "T_W [N m]",
    )
    low = summary["gear_torques_nm"]["low"]
    for s in summary["load_scenarios"]:
        _add_row(
            t,
            s["scenario"],
            s["description"],
            _num(s["acceleration_mps2"], 3),
            Text(_num(s["wheel_torque_nm"], 0), "bold" if s["wheel_torque_nm"] == low else ""),
        )
    console.print(t)
    g = summary["gear_torques_nm"]
    console.print(
        f"  Low gear must carry M_III = {g['low']:,.0f} N m, high gear M_I = "
        f"{g['high']:,.0f} N m.\n"
    )


def _render_units(console, title, rows, ratios, chosen):
    """A lookup table: one row per unit, bounds of each ratio, failing bounds in red."""
    required = [k for k in rows[0] if k.startswith("required_")]
    columns = ["Unit", "cc", "max rpm"]
    columns += [f"{side} {q}" for q in ratios for side in ("min", "max")]
    columns += [REQUIRED_LABELS.get(k, k) for k in required]
    t = _new_table(title, *columns, "Feasible")
    t.columns[-1].no_wrap = True
    for row in rows:
        cells = [
            Text(row["unit"], "bold green" if row["unit"] == chosen else ""),
            _num(row["displacement_cc"], 0),
            _num(row["max_speed_rpm"], 0),
        ]
        failing = []
        for q in ratios:
            bad = row[f"{q}_min"] > row[f"{q}_max"]
            failing += [q] * bad
            cells += [
                Text(_num(row[f"{q}_min"]), "red" if bad else ""),
                Text(_num(row[f"{q}_max"]), "red" if bad else ""),
            ]
        for key in required:
            quantity = key.split("_")[1]
            have = row["displacement_cc"] if quantity == "displacement" else row["max_speed_rpm"]
            bad = row[key] > have
            failing += [quantity] * bad
            cells.append(
                Text(_num(row[key], 1 if quantity == "displacement" else 0), "red" if bad else "")
            )
        if not row["feasible"]:
            cells.append(Text(f"no: {', '.join(failing)}", "red"))
        else:
            cells.append(
                Text("chosen", "bold green") if row["unit"] == chosen else Text("yes", "green")
            )
        _add_row(t, *cells)
    console.print(t)


def _render_selection(console, name, sel, extra=()):
    if not sel["feasible"]:
        console.print(Text(f"  {name}: no feasible selection ({sel['message']})", "bold red"))
        _lines(
            console,
            [
                (f"{role} {unit}:", reason)
                for role, units in sel["ruled_out"].items()
                for unit, reason in units.items()
            ],
            indent=4,
        )
        console.print()
        return
    value_key = next(k for k in sel if k.startswith("objective_value_"))
    console.print(
        Text(
            f"  {name} by MILP, least {sel['objective']} "
            f"(total {sel[value_key]:g} {value_key.removeprefix('objective_value_')})",
            "bold",
        )
    )
    rows = [
        ("Unit 1", Text(sel["unit1"], "bold green")),
        ("Unit 2", Text(sel["unit2"], "bold green")),
    ]
    rows += [(q, f"feasible {lo:.2f} to {hi:.2f}") for q, (lo, hi) in sel["intervals"].items()]
    _lines(console, rows + list(extra), indent=4)
    console.print()


def _gearbox_text(gears: dict, proposals: list[dict]) -> Text:
    """The proposed gearbox: integers when they fit, else the step's ratio and the integer."""
    if all(p["integer_fits"] for p in proposals):
        return Text(
            f"i_I = {gears['i_I']}, i_II = {gears['i_II']} (nearest integers to the "
            f"middle of the intervals over i_axle): i_low = {gears['i_low']:g}, "
            f"i_high = {gears['i_high']:g}"
        )
    text = Text()
    for name, p in zip(("i_I", "i_II"), proposals):
        text.append(f"{name} = {p['gearbox_ratio']:g} ({p['quantity']} = {p['overall_ratio']:g})")
        if not p["integer_fits"]:
            text.append(
                f": no whole number fits {p['interval'][0]:.2f} to "
                f"{p['interval'][1]:.2f} over i_axle, so a step of {p['step']:g}; "
                f"the nearest integer {p['nearest_integer']} ({p['quantity']} = "
                f"{p['nearest_integer_overall']:g}) is ",
                "",
            )
            text.append("outside", "bold red")
        text.append("\n" if name == "i_I" else "")
    return text


def _check_lines(checks: list[dict]) -> list[tuple[str, Text]]:
    """One line per proposed ratio checked against the interval of its norms."""
    return [
        (
            "checked",
            Text.assemble(
                f"{c['quantity']} = {c['value']:.4g} in {c['interval'][0]:.4g} to "
                f"{c['interval'][1]:.4g} ({c['norms']}): ",
                ("yes", "green") if c["ok"] else ("NO", "bold red"),
            ),
        )
        for c in checks
    ]


def _render_planetary(console, title, planetary):
    console.print(Text(f"  {title}", "bold"))
    _lines(
        console,
        [
            (
                "-",
                Text.assemble(
                    (f"{a['arrangement']}: ", ""),
                    (
                        "buildable" if a["buildable"] else "not buildable",
                        "green" if a["buildable"] else "red",
                    ),
                    f"; {a['reason']}",
                ),
            )
            for a in planetary["arrangements"]
        ],
        indent=4,
    )
    best = next((a for a in planetary["arrangements"] if a["buildable"]), None)
    if best:
        t = _new_table(None, "z_S", "z_P", "z_R", "planets N", "i_o", "error")
        for s in best["nearest_tooth_sets"]:
            _add_row(
                t,
                str(s["sun_teeth"]),
                str(s["planet_teeth"]),
                str(s["ring_teeth"]),
                ", ".join(map(str, s["planets"])),
                f"{s['planetary_ratio']:.4f}",
                f"{s['relative_error']:+.2%}",
            )
        console.print(Padding(t, (0, 0, 0, 6)))
    console.print()


def _render_paper_check(console, summary):
    t = _new_table(
        "Printed values against the equations (the paper's inputs; each step starts "
        "from the printed values of the steps before it)",
        "Ref",
        "Item",
        "Printed",
        "Computed",
        "Diff",
        "Agrees",
    )
    entries = summary["paper_check"]
    for k, e in enumerate(entries):
        diff = (e["computed"] - e["printed"]) / e["printed"]
        first = k == 0 or entries[k - 1]["reference"] != e["reference"]
        last = k == len(entries) - 1 or entries[k + 1]["reference"] != e["reference"]
        item = (
            e["item"]
            .removeprefix(e["reference"])
            .lstrip(",: ")
            .removesuffix(" [-]")
            .replace(":", "")
            .replace("wheel torque ", "")
        )
        ref = e["reference"].replace("Section ", "Sec. ").removesuffix(" text")
        decimals = max(0, -Decimal(e["printed_text"]).as_tuple().exponent) + 2
        _add_row(
            t,
            ref if first else "",
            item,
            e["printed_text"],
            f"{e['computed']:.{min(decimals, 4)}f}",
            f"{diff:+.1%}",
            Text(AGREES.get(e["match"], "yes"), "green") if e["agrees"] else Text("NO", "bold red"),
            end_section=last,
        )
    console.print(t)
    console.print(Text("  Disagreements and the readings tried", "bold"))
    _lines(
        console,
        [("-", f"{e['item']}: {e['note']}") for e in summary["paper_check"] if not e["agrees"]],
    )
    console.print(Text("\n  Other remarks on the paper", "bold"))
    _lines(console, [("-", f"{r['reference']} {r['note']}") for r in summary["paper_remarks"]])
    console.print()
    _render_planetary(
        console,
        f"Table 7: can i_o = {summary['paper_table7_planetary']['planetary_ratio']:g} be built?",
        summary["paper_table7_planetary"],
    )


def render(console: Console, summary: dict) -> None:
    """Print the summary of :func:`pstopt.sizing.summary.size_summary` as rich tables."""
    v = summary["vehicle"]
    console.rule(Text(f"pstopt size: {v['name']}", "bold"), align="left")
    if v["description"]:
        console.print(Text(f"  {v['description']}\n"))
    _render_scenarios(console, summary)

    console.rule(Text("HST: hydrostatic transmission (Section 3.2)", "bold"), align="left")
    hst = summary["hst"]
    sel = hst["selection"]
    _render_units(
        console,
        "Unit 2 and gearbox, Eqs. (3)-(4) (Table 3)",
        hst["unit2"],
        ("i_low", "i_high"),
        sel["unit2"],
    )
    _render_units(
        console,
        "Unit 1, Eq. (5), turning at the rated engine speed",
        hst["unit1"],
        (),
        sel["unit1"],
    )
    gears = hst["gear_ratios"]
    extra = [] if gears is None else [("gearbox", _gearbox_text(gears, hst["gear_proposals"]))]
    extra += _check_lines(hst["checks"])
    _render_selection(console, "HST selection", sel, extra)

    pst = summary["pst"]
    console.rule(Text("PST: output-coupled power split (Section 3.3)", "bold"), align="left")
    if pst is None:
        console.print(Text("  not sized: the HST has no feasible gearbox ratios\n", "red"))
    else:
        checked = "checked" if pst["gearbox_checked"] else "NOT inside its intervals"
        console.print(
            f"  Same gearbox as the HST (i_low = {pst['i_low']:g}, i_high = "
            f"{pst['i_high']:g}; {checked}).\n  Planetary ratio by Eq. (7): "
            f"[bold]i_o = {pst['planetary_ratio']:.3f}[/]\n"
        )
        _render_planetary(
            console,
            f"Can i_o = {pst['planetary_ratio']:.3f} be built as a simple planetary?",
            pst["planetary"],
        )
        sel = pst["selection"]
        _render_units(
            console,
            "Unit 2 and split gear i2, Eqs. (8)-(9) (Table 5)",
            pst["unit2"],
            ("i2",),
            sel["unit2"],
        )
        _render_units(
            console,
            "Unit 1 and split gear i1, Eqs. (10)-(11) (Table 6)",
            pst["unit1"],
            ("i1",),
            sel["unit1"],
        )
        _render_selection(console, "PST selection", sel, _check_lines(pst["checks"]))

    if "paper_check" in summary:
        console.rule(Text("Paper check (Tables 2, 3, 5, 6, Eqs. 5, 7)", "bold"), align="left")
        _render_paper_check(console, summary)


def run(args) -> int:
    from pstopt.catalog import load_catalog  # pandas and pandera: not needed for --help
    from pstopt.sizing.summary import size_summary

    catalog = load_catalog(args.catalog)
    vehicle = catalog.vehicle(args.vehicle)
    summary = size_summary(
        vehicle, catalog, objective=args.objective, paper_check=True if args.paper_check else None
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        render(Console(highlight=False), summary)
    return 0
