"""MkDocs hooks: the pages' generated parts, made from the code at build time.

A page asks for a generated block with a marker on a line of its own::

    <!-- pstopt:NAME ARGS -->

and the hook replaces it with Markdown before the page is rendered. Nothing here is retyped
from the code: the command reference walks the argument parser of ``pstopt.cli``, the file
formats read the catalogue's key specs and table schemas (``pstopt.catalog.schemas``) and the
study spec (``pstopt.studies.study.STUDY``), the validation tables run the paper check and the
quasi-static model and read the tests' recorded tables, the performance page renders the
committed ``docs/data/bench.json`` and the explorer's page ``docs/data/explore.json`` (written by
``tests/measure_explore.py``). A marker of an unknown name fails the build.
"""

from __future__ import annotations

import argparse
import html
import importlib.util
import json
import re
import sys
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
#: A block marker on a line of its own; indented (inside a list item), its block is indented
#: as much.
MARKER = re.compile(
    r"^(?P<indent>[ \t]*)<!-- pstopt:(?P<name>[a-z0-9-]+)(?P<args>[^>]*?)\s*-->[ \t]*$", re.M
)


# --- helpers --------------------------------------------------------------------------------


def _escape(text: str) -> str:
    """Text for a table cell: HTML-safe, no column separator, no link brackets ("[km/h]")."""
    return (
        html.escape(text, quote=False)
        .replace("|", "&#124;")
        .replace("[", "&#91;")
        .replace("]", "&#93;")
    )


def _cell(value: object) -> str:
    """A table cell; `code` spans become <code> elements (a | inside one stays a |)."""
    parts = re.split(r"(`[^`]+`)", str(value).replace("\n", " "))
    return "".join(
        f"<code>{_escape(p[1:-1])}</code>" if p.startswith("`") and p.endswith("`") else _escape(p)
        for p in parts
    )


def _table(header: list[str], rows: list[list[object]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _num(value: float, digits: int = 4) -> str:
    """A figure to ``digits`` significant digits, as the command line prints it."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    return f"{value:.{digits}g}"


@cache
def _tests_module(name: str):
    """A test module (its recorded tables), imported from tests/ by path."""
    path = ROOT / "tests" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_docs_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(ROOT / "tests"))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ROOT / "tests"))
    return module


# --- the command reference --------------------------------------------------------------------


def _option_rows(parser: argparse.ArgumentParser) -> list[list[object]]:
    rows = []
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        name = (
            ", ".join(f"`{s}`" for s in action.option_strings)
            or f"`{action.metavar or action.dest}`"
        )
        if action.option_strings and action.nargs != 0 and action.metavar:
            name += f" `{action.metavar}`"
        if action.choices:
            name += " (" + ", ".join(f"`{c}`" for c in action.choices) + ")"
        elif action.option_strings and action.nargs != 0 and not action.metavar:
            name += f" `{action.dest.upper()}`"
        default = action.default
        shown = (
            ""
            if default in (None, False, argparse.SUPPRESS) or action.nargs == 0
            else f"`{default}`"
        )
        if action.required and action.option_strings:
            shown = "required"
        text = (action.help or "").replace("%(default)s", str(default))
        if action.nargs == "?" and not action.option_strings:
            text += " (optional)"
        if isinstance(action, argparse._AppendAction) and "repeat" not in text:
            text += " (repeatable)"
        rows.append([name, text, shown])
    return rows


def _subcommands(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield name, helps.get(name), sub


def _command_section(
    path: str,
    parser: argparse.ArgumentParser,
    helptext: str | None,
    level: int,
    parent_description: str | None = None,
) -> list[str]:
    out = [f"{'#' * level} `{path}`", ""]
    if helptext:
        out += [helptext[0].upper() + helptext[1:] + ".", ""]
    out += ["```text", parser.format_usage().strip().removeprefix("usage: "), "```", ""]
    if parser.description and parser.description not in (helptext, parent_description):
        out += [parser.description.replace("``", "`"), ""]
    rows = _option_rows(parser)
    if rows:
        out += [_table(["argument", "what", "default"], rows)]
    for name, sub_help, sub in _subcommands(parser):
        out += _command_section(
            f"{path} {name}", sub, sub_help, min(level + 1, 4), parser.description
        )
    return out


def gen_cli(_args: str) -> str:
    import os

    from pstopt.cli import build_parser

    os.environ.setdefault("COLUMNS", "100")  # the usage lines' width
    parser = build_parser()
    out = [
        "The options of `pstopt` and of every subcommand, read from the argument parser "
        "(`pstopt.cli.build_parser`) when this site is built; `pstopt COMMAND --help` prints "
        "the same.",
        "",
    ]
    out += _command_section("pstopt", parser, None, 2)
    return "\n".join(out)


# --- file formats -----------------------------------------------------------------------------


def _key_rows(keys: dict, prefix: str = "") -> list[list[object]]:
    rows = []
    for name, key in keys.items():
        kind = key.type + (f" naming one of `{key.ref}`" if key.ref else "")
        rows.append([f"`{prefix}{name}`", kind, "yes" if key.required else "no", key.description])
        if key.keys:
            rows += _key_rows(key.keys, f"{prefix}{name}.")
        if key.values is not None:
            rows.append([f"`{prefix}{name}.*`", key.values.type, "-", key.values.description])
    return rows


def _spec_markdown(spec) -> str:
    out = _table(["key", "type", "required", "meaning [unit]"], _key_rows(spec.keys))
    if spec.variants:
        selector, variants = spec.variants
        for value, keys in variants.items():
            out += f'\nWith `{selector} = "{value}"`:\n\n'
            out += _table(["key", "type", "required", "meaning [unit]"], _key_rows(keys))
    return out


def gen_toml_spec(args: str) -> str:
    """``toml-spec MODULE:NAME``: the keys of a TomlSpec."""
    import importlib

    module, name = args.split(":")
    return _spec_markdown(getattr(importlib.import_module(module), name))


def gen_table_schema(args: str) -> str:
    """``table-schema NAME``: the columns of a pandera table model of pstopt.catalog.schemas."""
    from pstopt.catalog import schemas

    model = getattr(schemas, args)
    schema = model.to_schema()
    rows = []
    for name, column in schema.columns.items():
        checks = ", ".join(str(c.error or c.name) for c in column.checks)
        rows.append(
            [
                f"`{name}`",
                str(column.dtype).split("[")[0],
                "yes" if column.required else "no",
                column.description or "",
                checks,
            ]
        )
    doc = (model.__doc__ or "").strip().splitlines()[0]
    out = doc + "\n\n" + _table(["column", "type", "required", "meaning [unit]", "checks"], rows)
    rules = [str(c.error or c.name) for c in schema.checks]
    if rules:
        out += "\nAcross columns: " + "; ".join(rules) + ".\n"
    return out


def gen_result_columns(args: str) -> str:
    from pstopt.simulate import results

    table = getattr(results, args or "RESULT_COLUMNS")
    return _table(["column", "unit", "meaning"], [[f"`{n}`", u, m] for n, u, m in table])


# --- validation -------------------------------------------------------------------------------


def gen_paper_check(_args: str) -> str:
    from pstopt.sizing.paper_check import paper_check

    rows = [
        [
            e["reference"],
            e["item"],
            e.get("printed_text", e["printed"]),
            _num(e["computed"], 5),
            "yes" if e["agrees"] else "**no**",
            e.get("match") or "",
            e.get("note") or "",
        ]
        for e in paper_check()
    ]
    agree = sum(1 for r in rows if r[4] == "yes")
    return f"{agree} of {len(rows)} printed values agree.\n\n" + _table(
        ["where", "value", "printed", "computed", "agrees", "how", "note"], rows
    )


def gen_paper_remarks(_args: str) -> str:
    from pstopt.sizing.paper_check import load_printed

    remarks = load_printed().get("remarks", [])
    return (
        "\n".join(
            f"- **{r.get('reference', r.get('item', ''))}**: {r.get('text', r.get('note', ''))}"
            for r in remarks
        )
        + "\n"
    )


@cache
def _paper_designs_results():
    from pstopt.catalog import load_catalog
    from pstopt.simulate.designs import simulate_designs

    catalog = load_catalog()
    designs = [catalog.design(n) for n in ("paper-hst", "paper-pst")]
    results, _ = simulate_designs(designs, catalog, "paper-120s")
    return results.set_index("name")


def gen_table8(_args: str) -> str:
    from pstopt.sizing.paper_check import load_printed

    module = _tests_module("test_quasistatic")
    results = _paper_designs_results()
    table8 = load_printed()["table8"]
    rows = []
    for arch, quantity, _recorded, gap, cause in module.TABLE8_GAPS:
        printed_row = table8[arch]
        key = "efficiency_pct" if quantity == "efficiency" else quantity
        printed = float(printed_row[key]) / (100 if quantity == "efficiency" else 1)
        computed = float(results.loc[printed_row["design"], quantity])
        if abs(computed / printed - 1 - gap) > 5e-4:  # the figure moved from its record
            raise ValueError(
                f"Table 8 {arch} {quantity}: gap {computed / printed - 1:+.4f} "
                f"against the recorded {gap:+.4f} (tests/test_quasistatic.py)"
            )
        rows.append(
            [
                printed_row["design"],
                quantity,
                _num(printed),
                _num(computed),
                f"{computed / printed - 1:+.1%}",
                f"{gap:+.1%}",
                cause,
            ]
        )
    return (
        f"Cycle `{table8['cycle']}`; {table8['note']}. Printed: `sizing/paper_printed.toml` "
        "`[table8]`; recorded gap and cause: `tests/test_quasistatic.py` `TABLE8_GAPS`; "
        "computed: the quasi-static model when this page was built.\n\n"
        + _table(
            ["design", "quantity", "paper", "ours", "gap", "gap the tests hold", "likely cause"],
            rows,
        )
    )


def gen_control_fuel(args: str) -> str:
    """``control-fuel [CYCLE]``: the paper's designs' fuel under each engine-speed control, from
    ``simulate_designs(control=...)`` (as ``pstopt simulate --control X``) at build time."""
    from pstopt.catalog import load_catalog
    from pstopt.simulate.designs import simulate_designs

    cycle = args or "paper-120s"
    catalog = load_catalog()
    designs = [catalog.design(n) for n in ("paper-pst", "paper-hst")]
    runs = {
        c: simulate_designs(designs, catalog, cycle, control=c)[0].set_index("name")
        for c in ("paper", "best-speed", "dp")
    }
    rows = []
    for d in designs:
        cells = [
            f"{r.loc[d.name, 'fuel_kg']:.4f} kg, {r.loc[d.name, 'fuel_l']:.4f} L, "
            f"{r.loc[d.name, 'fuel_l_per_h']:.2f} L/h"
            for r in runs.values()
        ]
        best = runs["best-speed"].loc[d.name]
        rows.append(
            [
                f"`{d.name}`",
                *cells,
                f"{best['mean_engine_speed_rpm']:.0f} rpm",
                f"{best['control_gap']:.3f}"
                if best["control_gap"] == best["control_gap"]
                else "– (infeasible)",
                "yes" if bool(runs["paper"].loc[d.name, "feasible"]) else "no",
            ]
        )
    return (
        f"Cycle `{cycle}`, quasi-static, the engine's fuel map; computed when this page was "
        "built (`pstopt simulate --design D --cycle C --control X`).\n\n"
        + _table(
            [
                "design",
                "paper",
                "best-speed",
                "dp",
                "mean engine speed (best-speed)",
                "control_gap (paper / best-speed)",
                "feasible (paper control)",
            ],
            rows,
        )
    )


def gen_control_grid_cost(args: str) -> str:
    """``control-grid-cost DESIGN CYCLE FINE COARSE``: what a coarser engine-speed grid
    (``speed_step_rpm`` of ``control.toml``, [rpm]) costs in fuel under best-speed and dp,
    from ``simulate_designs(control=...)`` on the catalogue with each step, at build time."""
    from dataclasses import replace

    from pstopt.catalog import load_catalog
    from pstopt.simulate.designs import simulate_designs

    name, cycle, fine, coarse = args.split()
    catalog = load_catalog()
    design = catalog.design(name)

    def fuel(step: str, control: str) -> float:
        settings = {**catalog.control_settings, "speed_step_rpm": float(step)}
        at = replace(catalog, control_settings=settings)
        return float(simulate_designs([design], at, cycle, control=control)[0]["fuel_kg"].iloc[0])

    cost = {c: fuel(coarse, c) / fuel(fine, c) - 1.0 for c in ("best-speed", "dp")}
    return (
        f"The speed grid's cost (`{name}` on `{cycle}`, computed when this page was built): "
        f"{coarse} rpm against {fine} rpm is {_pct(cost['best-speed'])} fuel for best-speed, "
        f"{_pct(cost['dp'])} for dp."
    )


def gen_no_limiter_stall(args: str) -> str:
    """``no-limiter-stall DESIGN CYCLE``: when the dynamic model's engine stalls with DESIGN at
    its dp schedule on CYCLE, the anti-stall limiter out of the way (``NO_LIMITER`` of
    tests/test_dynamic_schedule.py, which checks that it stalls), from
    ``simulate_designs(model="dynamic", control="dp")`` at build time ("at 8.1 s"; "it does not"
    where the run completes)."""
    from pstopt.catalog import load_catalog
    from pstopt.simulate.designs import simulate_designs

    name, cycle = args.split()
    catalog = load_catalog()
    results, _ = simulate_designs(
        [catalog.design(name)],
        catalog,
        cycle,
        model="dynamic",
        control="dp",
        params=_tests_module("test_dynamic_schedule").NO_LIMITER,
    )
    row = results.iloc[0]
    return "it does not" if row["completed"] else f"at {row['end_time_s']:.1f} s"


def gen_pruned_share(args: str) -> str:
    """``pruned-share STUDY ARCH N KEY VALUE``: the share of N random positions (every choice and
    position uniform, seed 0) of ARCH that decode to no design (told PRUNED) in the bundled
    STUDY with its variable KEY set to VALUE (a number or ``[lo, hi]``), at build time."""
    import tempfile

    import numpy as np

    from pstopt.sizing.decode import decode
    from pstopt.studies.bench import random_positions
    from pstopt.studies.space import Space
    from pstopt.studies.study import load_study, study_path

    study, arch, n, key, value = args.split(maxsplit=4)
    base = study_path(study).read_text()
    text, found = re.subn(
        rf"^{re.escape(key)}\s*=.*$", f"{key} = {value}", base, count=1, flags=re.M
    )
    if not found:
        raise ValueError(f"pruned-share: {study} has no variable {key}")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"{study}.toml"
        path.write_text(text)
        space = Space.build(load_study(path))
    designs = decode(space, arch, random_positions(space, arch, int(n), np.random.default_rng(0)))
    share = float((designs["norm_violation"] > 0).mean())
    return f"{100 * share:.1f} % PRUNED with `{key} = {value}`"


def gen_paper_energy_sum(args: str) -> str:
    """``paper-energy-sum CYCLE...``: the paper's designs' engine energy summed over the cycles
    (the quasi-static model, the paper's control), from ``simulate_designs`` at build time."""
    from pstopt.catalog import load_catalog
    from pstopt.simulate.designs import simulate_designs

    catalog = load_catalog()
    designs = [catalog.design(n) for n in ("paper-pst", "paper-hst")]
    cycles = args.split()
    total = sum(
        simulate_designs(designs, catalog, c)[0].set_index("name")["engine_energy_kj"]
        for c in cycles
    )
    each = ", ".join(f"{d.name} {total[d.name]:.1f} kJ" for d in designs)
    return (
        f"Energies are summed over {' and '.join(f'`{c}`' for c in cycles)}: {each} "
        "(computed when this page was built)."
    )


def gen_converter_cycles(args: str) -> str:
    """``converter-cycles CYCLE...``: paper-tc beside paper-pst on each cycle (the paper's
    control; on the first cycle paper-pst under best-speed too), from ``simulate_designs`` (as
    ``pstopt simulate``) at build time."""
    from pstopt.catalog import load_catalog
    from pstopt.simulate.designs import simulate_designs

    catalog = load_catalog()
    designs = [catalog.design(n) for n in ("paper-tc", "paper-pst")]
    cycles = args.split()
    rows = []

    def row(cycle, label, r, converter_fuel):
        saving = "" if label == "paper-tc" else _pct(r["fuel_l"] / converter_fuel - 1.0, 1)
        reasons = "; ".join(r["reasons"])
        return [
            f"`{cycle}`",
            label,
            f"{r['engine_energy_kj']:.0f}",
            f"{100 * r['efficiency']:.1f} %",
            f"{r['fuel_kg']:.4f}",
            f"{r['fuel_l']:.4f}",
            f"{r['fuel_l_per_h']:.2f}",
            saving,
            f"{r['work_energy_kj']:.0f}",
            "yes" if r["feasible"] else f"no: {reasons}",
        ]

    for k, cycle in enumerate(cycles):
        results = simulate_designs(designs, catalog, cycle)[0].set_index("name")
        converter = results.loc["paper-tc", "fuel_l"]
        rows.append(row(cycle, "paper-tc", results.loc["paper-tc"], converter))
        rows.append(row(cycle, "paper-pst", results.loc["paper-pst"], converter))
        if k == 0:
            best = simulate_designs(designs[1:], catalog, cycle, control="best-speed")[0]
            rows.append(row(cycle, "paper-pst, best-speed", best.iloc[0], converter))
    header = ["cycle", "machine", "engine energy [kJ]", "efficiency", "fuel [kg]", "fuel [L]",
              "[L/h]", "fuel against paper-tc", "work hydraulics [kJ]", "feasible"]  # fmt: skip
    return (
        "Quasi-static, the engine's fuel map, the paper's control (constant 2200 rpm for the "
        "PST) but where named; computed when this page was built (`pstopt simulate --design "
        "paper-tc --design paper-pst --cycle C`).\n\n" + _table(header, rows)
    )


# --- performance ------------------------------------------------------------------------------


def _flatten(data, prefix: str = "") -> list[tuple[str, object]]:
    if isinstance(data, dict):
        items = []
        for key, value in data.items():
            items += _flatten(value, f"{prefix}{key}.")
        return items
    if isinstance(data, list) and data and all(not isinstance(v, (dict, list)) for v in data):
        return [(prefix.rstrip("."), ", ".join(_num(v) for v in data))]
    if isinstance(data, list):
        items = []
        for i, value in enumerate(data):
            items += _flatten(value, f"{prefix}{i}.")
        return items
    return [(prefix.rstrip("."), _num(data) if isinstance(data, float) else data)]


def gen_bench(args: str) -> str:
    path = DOCS / (args or "data/bench.json")
    data = json.loads(path.read_text())
    rows = [[f"`{key}`", value] for key, value in _flatten(data)]
    return (
        f"Every figure of `{path.relative_to(ROOT)}`, as `pstopt bench --json` wrote it:\n\n"
        + _table(["key", "value"], rows)
    )


def bench_value(key: str, path: str = "data/bench.json") -> object:
    data = json.loads((DOCS / path).read_text())
    for part in key.split("."):
        data = data[int(part)] if isinstance(data, list) else data[part]
    return data


_SUPERSCRIPT = str.maketrans(
    "-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079"
)


def _styled(value: object, style: str) -> str:
    """A figure as prose wants it: ``sci`` 6.95 × 10⁶, ``pct`` 4.6 % (of a share), ``x`` 1.44×,
    ``s`` 5.6 s, ``int`` 33 880; none: :func:`_num`."""
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return str(value)
    if style == "sci":
        mantissa, exponent = f"{value:.2e}".split("e")
        return f"{mantissa} × 10{str(int(exponent)).translate(_SUPERSCRIPT)}"
    if style == "pct":
        return f"{100 * value:.3g} %"
    if style == "x":
        return f"{value:.3g}×"
    if style == "s":
        return _seconds(value)
    if style == "int":
        return _int(round(value))
    return _num(value) if isinstance(value, float) else str(value)


def gen_bench_value(args: str) -> str:
    """``bench-value [FILE:]KEY[|STYLE]``: one figure of a committed benchmark file (default
    ``data/bench.json``), inline; STYLE as :func:`_styled`."""
    where, _, style = args.partition("|")
    path, _, key = where.rpartition(":")
    value = bench_value(key, path or "data/bench.json")
    return _styled(value, style)


def gen_bench_decode(_args: str) -> str:
    """``bench-decode``: the decoders' speed per architecture of ``data/bench-decode.json``
    (``pstopt bench --decode STUDY --json``). [designs/s]"""
    rows = [
        [
            f"`{name}`",
            _int(round(c["reference_designs_per_s"])),
            _int(round(c["cold_designs_per_s"])),
            _int(round(c["warm_designs_per_s"])),
        ]
        for name, c in bench_value("architectures", "data/bench-decode.json").items()
    ]
    return _table(["architecture", "numpy reference", "compiled, cold", "compiled, warm"], rows)


def gen_demo_fuel(args: str) -> str:
    """``demo-fuel KEY...``: the fuel of the default study's designs ``KEY`` (``front-1``, ...)
    under each engine-speed control, per run and as the mean rate, from ``data/demo.json``
    (``tools/demo_numbers.py``, of the report ``make demo`` writes)."""
    fuel = bench_value("fuel", "data/demo.json")
    rows = []
    for key in args.split():
        entry = fuel[key]
        cells = [
            f"{_num(entry[c]['fuel_l'])} L, {_num(entry[c]['fuel_l_per_h'])} L/h"
            for c in ("paper", "best-speed", "dp")
        ]
        rows.append([entry["label"], *cells, "yes" if entry["paper"]["feasible"] else "no"])
    return _table(["design", "paper control", "best-speed", "dp", "feasible (paper control)"], rows)


def gen_architecture_families(args: str) -> str:
    """``architecture-families [FILE]``: each architecture family's best design of the
    architectures study and its dynamic check per cycle, from ``data/architectures.json``
    (``tools/demo_numbers.py architectures``, of the report ``make demo-architectures`` writes)."""
    from pstopt.reports.report import dynamic_words

    path = args.strip() or "data/architectures.json"
    families = list(bench_value("architecture_study.families", path).values())
    cycles = list(families[0]["dynamic"])
    reference = bench_value("architecture_study.reference", path)
    rows = [
        [
            f["family"],
            f"`{f['architecture']}`",
            f["units"],
            f"{f['engine_energy_kj']:.1f}",
            f"{100 * f['vs_reference']:+.1f} %",
            *(dynamic_words(f["dynamic"][c]) for c in cycles),
            "; ".join(
                f"`{rule}` ({count} of {f['front_designs']})"
                for rule, count in list(f["front_binding"].items())[:3]
            ),
        ]
        for f in families
    ]
    header = ["family", "best architecture", "units", "engine energy [kJ]"]
    header += [f"vs {reference}", *(f"dynamic on {c}" for c in cycles)]
    header += ["what holds its family's front (designs of the front)"]
    made = bench_value("report_written_utc", path)[:10]
    commit = bench_value("commit", path)
    return (
        _table(header, rows)
        + f"\n\n(`{bench_value('command', path)}`, the report written {made} at {commit}.)"
    )


def gen_import_log_shift(_args: str) -> str:
    """``import-log-shift``: what the import filter moves on the paper's designs, from the
    numbers tests/test_import_cycle.py records (and checks)."""
    module = _tests_module("test_import_cycle")
    rows = [
        [
            f"`{cycle}`",
            f"`{design}`",
            f"{shift:+.2f} %",
            f"{module.MAX_ENGINE_LOAD[cycle, design][0]:.3f}",
            f"{module.MAX_ENGINE_LOAD[cycle, design][1]:.3f}",
        ]
        for (cycle, design), shift in module.ENGINE_ENERGY_SHIFT_PCT.items()
    ]
    return _table(
        [
            "cycle",
            "design",
            "engine energy, imported vs clean",
            "peak engine load, clean [-]",
            "imported [-]",
        ],
        rows,
    )


# --- the explorer's measured figures ------------------------------------------------------------

EXPLORE = "data/explore.json"


def _explore() -> dict:
    return json.loads((DOCS / EXPLORE).read_text())


def _seconds(value: float) -> str:
    return f"{value:.3g} s" if value < 100 else f"{value:.0f} s"


def _int(value: int) -> str:
    """An integer with a thin gap between thousands ("33 880")."""
    return f"{value:,}".replace(",", "\u2009")


def _loads(record: dict) -> str:
    start, end = record.get("loadavg_start"), record.get("loadavg_end")
    text = "load average (1, 5, 15 min) " + ", ".join(f"{v:.1f}" for v in start) + " at the start"
    return text + ("; " + ", ".join(f"{v:.1f}" for v in end) + " at the end" if end else "")


def gen_explore_machine(_args: str) -> str:
    """``explore-machine``: where, when and at what load explore.json was measured."""
    data = _explore()
    m = data["machine"]
    browsers = sorted({p["browser"] for s in data["studies"].values() for p in s["pages"]})
    return (
        f"Measured {m['date_utc'].replace('T', ' ').replace('+00:00', ' UTC')} on "
        f"{m['cpu_model']} ({m['cpus']} CPUs, {m['threads']} numba threads; Python "
        f"{m['python']}, numpy {m['numpy']}, numba {m['numba']}), headless "
        f"{', '.join(browsers)} (software WebGL), {_loads(data)}"
        + (f", the measurement at niceness {data['niceness']}" if data.get("niceness") else "")
        + ". Generated by "
        f"`{data['command']}` into `docs/{EXPLORE}`; nothing below is retyped.\n"
    )


def gen_explore_table(args: str) -> str:
    """``explore-table STUDY``: the study's pages (file, points, build, load, click, zoom)."""
    study = _explore()["studies"][args]
    rows = []
    for k, p in enumerate(study["pages"]):
        what = (
            f"`{args}` ({_int(study['designs'])} designs, {_int(study['feasible'])} "
            f"feasible, a front of {study['front']})"
            if k == 0
            else f"{_int(p['points'])} designs drawn (resampled)"
        )
        rows.append(
            [
                what,
                f"{p['mb']:.1f} MB",
                _int(p["points"]),
                _seconds(p["build_s"]) if "build_s" in p else "-",
                _seconds(p["load_to_front_drawn_s"]),
                _seconds(p["front_render_ms"] / 1e3),
                f"{_seconds(p['click_to_detail_s'])} ({_seconds(p['click_page_ms'] / 1e3)})",
                _seconds(p["zoom_redraw_ms"] / 1e3),
            ]
        )
    return _table(
        [
            "page",
            "file",
            "points",
            "build",
            "load to front drawn",
            "front drawn (in page)",
            "a click to its detail (in the page)",
            "zoom redraw",
        ],
        rows,
    )


def gen_explore_detail(_args: str) -> str:
    """``explore-detail``: a front design's full details, per design and cycle, each study;
    the build fails if the file was measured with another ``DETAILED_FRONT`` than the code's."""
    from pstopt.reports.interactive import DETAILED_FRONT

    rows = []
    for name, study in _explore()["studies"].items():
        d = study["detail_cost"]
        if d["detailed_front"] != DETAILED_FRONT:
            raise ValueError(
                f"docs/{EXPLORE} was measured with DETAILED_FRONT = "
                f"{d['detailed_front']}, the code has {DETAILED_FRONT}: run "
                "tests/measure_explore.py --regenerate again"
            )
        rows.append(
            [
                f"`{name}`",
                d["front"],
                d["cycles"],
                _seconds(d["score_traces_cpu_s"]),
                _seconds(d["controls_cpu_s"]),
                _seconds(d["rest_cpu_s"]),
                _seconds(d["total_cpu_s"]),
                f"{d['mb']:.3f} MB",
                f"{_seconds(d['detailed_front_cpu_s'])}, {d['detailed_front_mb']:.1f} MB",
            ]
        )
    return _table(
        [
            "study",
            "front",
            "cycles",
            "score with traces",
            "fuel under the 3 controls",
            "norms, intervals, tractive diagram",
            "total",
            "page",
            "the first `DETAILED_FRONT` designs on all cycles",
        ],
        rows,
    )


def explore_value(key: str) -> str:
    """One figure of explore.json by its dotted key; a list as its range ("0.18-0.41")."""
    data = _explore()
    for part in key.split("."):
        data = data[int(part)] if isinstance(data, list) else data[part]
    if isinstance(data, list):
        low, high = min(data), max(data)
        return f"{low:.2g}" if low == high else f"{low:.2g}-{high:.2g}"
    if isinstance(data, bool) or isinstance(data, str):
        return str(data)
    if isinstance(data, int):
        return _int(data)
    return f"{data:.2g}" if isinstance(data, float) and data < 10 else f"{data:.0f}"


# --- includes ---------------------------------------------------------------------------------


def gen_include(args: str) -> str:
    """``include PATH [SHIFT]``: a repository file's text; SHIFT adds that many # to headings."""
    parts = args.split()
    text = (ROOT / parts[0]).read_text()
    shift = int(parts[1]) if len(parts) > 1 else 0
    if shift:
        text = re.sub(r"(?m)^(#+) ", lambda m: "#" * (len(m.group(1)) + shift) + " ", text)
    return text


def gen_file(args: str) -> str:
    """``file PATH LANG``: a repository file as a code block."""
    path, *lang = args.split()
    return f"```{lang[0] if lang else ''}\n{(ROOT / path).read_text().rstrip()}\n```\n"


GENERATORS = {
    "cli": gen_cli,
    "toml-spec": gen_toml_spec,
    "table-schema": gen_table_schema,
    "result-columns": gen_result_columns,
    "paper-check": gen_paper_check,
    "paper-remarks": gen_paper_remarks,
    "table8": gen_table8,
    "bench": gen_bench,
    "bench-value": gen_bench_value,
    "include": gen_include,
    "file": gen_file,
    "import-log-shift": gen_import_log_shift,
    "control-fuel": gen_control_fuel,
    "pruned-share": gen_pruned_share,
    "no-limiter-stall": gen_no_limiter_stall,
    "architecture-families": gen_architecture_families,
    "converter-cycles": gen_converter_cycles,
    "control-grid-cost": gen_control_grid_cost,
    "paper-energy-sum": gen_paper_energy_sum,
    "demo-fuel": gen_demo_fuel,
    "bench-decode": gen_bench_decode,
    "explore-machine": gen_explore_machine,
    "explore-table": gen_explore_table,
    "explore-detail": gen_explore_detail,
}

# --- validation: the dynamic verifier's recorded tables (tests/test_validation_records.py) ---

_RECORDS = "test_validation_records"


def _record(name: str, widths: tuple[int, ...]) -> tuple:
    """A recorded table of tests/test_validation_records.py, its rows' shape checked."""
    rows = getattr(_tests_module(_RECORDS), name)
    if not rows or any(not isinstance(r, tuple) or len(r) not in widths for r in rows):
        raise ValueError(f"tests/{_RECORDS}.py {name}: rows of {widths} fields expected")
    return rows


def _pct(fraction: float, digits: int = 2) -> str:
    """A signed percentage as the page prints it: "+0.14 %", "−2.44 %", "0 %"."""
    if fraction == 0:
        return "0 %"
    return f"{fraction:+.{digits}%}".replace("%", " %").replace("-", "−")


def _real(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value == value:
        raise ValueError(f"tests/{_RECORDS}.py {where}: {value!r} is not a number")
    return float(value)


def gen_dynamic_paper(_args: str) -> str:
    """``dynamic-paper``: the paper's designs, dynamic at their own speed against quasi-static
    (``PAPER_DYNAMIC``)."""
    rows = []
    for row in _record("PAPER_DYNAMIC", (5,)):
        name, rms, energy, quasi, residual = (
            row[0],
            *(_real(v, f"PAPER_DYNAMIC {row[0]}") for v in row[1:]),
        )
        rows.append(
            [
                f"`{name}`",
                f"{rms:.2f}",
                f"{energy:.1f}",
                _pct(energy / quasi - 1),
                f"{residual:.1e}",
            ]
        )
    return (
        "On `paper-120s` at each design's own engine speed: `pstopt simulate --model dynamic` "
        "against `pstopt simulate` (the quasi-static engine energy: Table 8's *ours*), as "
        f"`tests/{_RECORDS}.py` records and checks them (`PAPER_DYNAMIC`).\n\n"
        + _table(
            [
                "design",
                "speed-tracking RMS [km/h]",
                "engine energy, dynamic [kJ]",
                "vs quasi-static",
                "energy balance residual [-]",
            ],
            rows,
        )
    )


def gen_dynamic_dp(_args: str) -> str:
    """``dynamic-dp``: the dp schedule in the dynamic model against quasi-static (``DYNAMIC_DP``)."""
    module = _tests_module(_RECORDS)
    rows, above = [], []
    for row in _record("DYNAMIC_DP", (8,)):
        cycle, name, flywheel, own, fuel, rms, dyn_reasons, qs_reasons = row
        where = f"DYNAMIC_DP {cycle} {name}"
        flywheel, own, rms = (_real(v, where) for v in (flywheel, own, rms))
        if not (isinstance(dyn_reasons, tuple) and isinstance(qs_reasons, tuple)):
            raise ValueError(f"tests/{_RECORDS}.py {where}: the reasons are tuples of strings")
        if fuel is None and not dyn_reasons:
            raise ValueError(f"tests/{_RECORDS}.py {where}: a run without fuel names its reason")
        above.append(own / flywheel - 1)
        run = "; ".join(dyn_reasons) if dyn_reasons else "completed"
        if qs_reasons:
            run += "; quasi-statically infeasible under dp: " + "; ".join(qs_reasons)
        if fuel is None:
            dynamic = gap = "–"
        else:
            fuel = _real(fuel, where)
            dynamic, gap = f"{fuel:.1f}", _pct(fuel / flywheel - 1)
        rows.append(
            [
                f"`{cycle}`",
                f"`{name}`",
                f"{flywheel:.1f} ({own:.1f})",
                dynamic,
                gap,
                f"{rms:.0f}",
                run,
            ]
        )
    span = f"{min(above):.0%} to {max(above):.0%}".replace("%", " %")
    return (
        f"Designs: `{'`, `'.join(module.DP_DESIGNS)}` (the GOOD ones: "
        "`tests/test_dynamic_architectures.py`); recorded and checked by "
        f"`tests/{_RECORDS}.py` (`DYNAMIC_DP`). dp's own figure lies {span} above the one "
        "with the flywheel both ways.\n\n"
        + _table(
            [
                "cycle",
                "design",
                "quasi-static along the dp schedule (dp's own) [g]",
                "dynamic [g]",
                "vs quasi-static",
                "speed RMS [rpm]",
                "dynamic run",
            ],
            rows,
        )
    )


def gen_dynamic_dp_ablation(_args: str) -> str:
    """``dynamic-dp-ablation``: what each part of dp's torque reserve does (``DP_ABLATION``
    against ``DYNAMIC_DP``'s plan with the whole reserve)."""
    module = _tests_module(_RECORDS)
    own = {
        (r[0], r[1]): _real(r[3], f"DYNAMIC_DP {r[0]} {r[1]}") for r in _record("DYNAMIC_DP", (8,))
    }
    changes, stalls = {}, {}
    for row in _record("DP_ABLATION", (5,)):
        variant, cycle, name, fuel, reasons = row
        where = f"DP_ABLATION {variant} {cycle} {name}"
        if variant not in module.DP_VARIANTS or (cycle, name) not in own:
            raise ValueError(
                f"tests/{_RECORDS}.py {where}: not a variant, cycle and design of the record"
            )
        if not isinstance(reasons, tuple):
            raise ValueError(f"tests/{_RECORDS}.py {where}: the reasons are a tuple of strings")
        changes.setdefault(variant, []).append(_real(fuel, where) / own[cycle, name] - 1)
        for reason in reasons:
            when = re.search(r"first at t = ([0-9.]+) s", reason)
            what = reason.split(" (")[0]
            stalls.setdefault(variant, []).append(
                f"{name}: {what} at {when.group(1)} s of {cycle}" if when else f"{name}: {reason}"
            )
    rows = []
    for variant, change in module.DP_VARIANTS.items():
        setting = ", ".join(f"`{k} = {v}`" for k, v in change.items())
        fuel = changes.get(variant, [])
        span = f"{_pct(min(fuel), 1)} … {_pct(max(fuel), 1)}" if fuel else "–"
        rows.append([f"{variant} ({setting})", span, "; ".join(stalls.get(variant, [])) or "none"])
    rows.append(["all three (`catalog/data/control.toml`)", "–", "none (the table below)"])
    cycles = "`, `".join(module.DP_ABLATION_CYCLES)
    return (
        f"On `{cycles}`, the designs of the dp table below; recorded and checked by "
        f"`tests/{_RECORDS}.py` (`DP_ABLATION`).\n\n"
        + _table(
            [
                "dp planned with",
                "its fuel against the default",
                "what the dynamic model's run at its schedule meets",
            ],
            rows,
        )
    )


def gen_dynamic_dp_bound(args: str) -> str:
    """``dynamic-dp-bound NAME``: a bound the test holds on the dp table (``DP_AGREEMENT``,
    ``DP_AGREEMENT_BEYOND``), as a percentage, inline."""
    value = _real(getattr(_tests_module(_RECORDS), args), args)
    return f"{value:.0%}".replace("%", " %")


GENERATORS.update(
    {
        "dynamic-paper": gen_dynamic_paper,
        "dynamic-dp": gen_dynamic_dp,
        "dynamic-dp-ablation": gen_dynamic_dp_ablation,
        "dynamic-dp-bound": gen_dynamic_dp_bound,
    }
)


INLINE = re.compile(r"<!-- pstopt:(?P<kind>bench|explore)-value (?P<key>[^ >]+) -->")


def expand(markdown: str) -> str:
    """Replace every marker of a page's Markdown with its generated block."""

    def block(match: re.Match) -> str:
        name = match.group("name")
        if name not in GENERATORS:
            raise ValueError(f"unknown generated block <!-- pstopt:{name} -->")
        text = GENERATORS[name](match.group("args").strip())
        indent = match.group("indent")
        return "\n".join(indent + line if line else line for line in text.split("\n"))

    markdown = INLINE.sub(
        lambda m: (gen_bench_value if m.group("kind") == "bench" else explore_value)(
            m.group("key")
        ),
        markdown,
    )
    return MARKER.sub(block, markdown)


def on_startup(command, dirty, **kwargs):
    """Lay out the package tree griffe reads the API from (``build/pkgtree``) before any
    plugin sees the configuration: mkdocstrings takes its search paths in its own
    ``on_config``, which runs before a hook's, so a fresh clone's first build found no tree."""
    sys.path.insert(0, str(ROOT / "tools"))
    import pkgtree

    pkgtree.lay_out(ROOT / "build" / "pkgtree")


def on_page_markdown(markdown, page, config, files, **kwargs):
    return expand(markdown)
