"""``pstopt study``: run, grid and check optimisation studies from study files.

    pstopt study run STUDY [--trials N] [--workers K] [--storage URL] [--out DIR]
                           [--backend loky|dask] [--scheduler ADDRESS] [--csv|--no-csv]
                           [--rescore]
    pstopt study grid STUDY [--out DIR] [--csv|--no-csv]
    pstopt study check STUDY

STUDY is a study file (TOML) or the name of a bundled one (``paper-wheel-loader``) or, in a
workspace, of one of its ``studies/NAME.toml``. Its catalogue is ``--catalog DIR``, else the
file's ``catalog``, else the current folder when it is a workspace, else the shipped one. ``run``
searches with optuna until the study holds N finished trials (counting those of earlier runs:
a killed run resumes where it stopped; N is the total over the architectures), then writes
``trials.parquet`` (and ``trials.csv`` up to 200 000 rows; ``--csv`` always, ``--no-csv``
never), ``pareto.csv``, a copy of the study file and ``run.json`` into DIR (default
``results/<study name>/``), with the trials in ``DIR/study.journal`` unless ``--storage``
names another optuna storage. The store keeps a digest of each input's contents (vehicle,
engine and its curve and fuel map, cycles, units, loss models, architectures, planetary.toml,
control.toml): resuming after one changed exits 1 naming it, unless ``--rescore`` re-scores
the finished trials on the present inputs first. A two-level study (``[search] inner = "de"``) has a trial per
visit of a discrete cell (its best design in the trials table) and writes every design of every
visit to ``designs.parquet`` (keyed by study and trial). ``grid`` evaluates the exhaustive grid of the same space into DIR
(default ``results/<study name>-grid/``), written chunk by chunk.
Energies in kJ, fuel in kg, displacement in cc, cost relative to the 42 cc unit.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "study",
        help="optimisation studies: search (optuna) and exhaustive grid",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="study_command", metavar="ACTION", required=True)

    run = sub.add_parser(
        "run",
        help="search the design space with optuna (resumable)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("study", metavar="STUDY", help="study file or bundled study name")
    run.add_argument(
        "--trials",
        type=int,
        metavar="N",
        help="total finished trials to reach, earlier runs included",
    )
    run.add_argument("--workers", type=int, metavar="K", help="worker processes")
    run.add_argument(
        "--storage",
        metavar="URL",
        help="optuna storage: a *.journal file, sqlite:///FILE or "
        "postgresql://USER:PASSWORD@HOST/DB (default: DIR/study.journal)",
    )
    run.add_argument("--out", metavar="DIR", help="results folder (default results/<study name>/)")
    run.add_argument(
        "--backend",
        choices=["loky", "dask"],
        help="where the workers run: local processes (loky) or a Dask cluster",
    )
    run.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (with --backend dask)",
    )
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument(
        "--rescore",
        action="store_true",
        help="re-score the store's finished trials on the present inputs (after "
        "a change of the vehicle, engine, cycles, units, ...), then go on",
    )
    run.add_argument(
        "--csv",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also write trials.csv (default: when it has at most 200000 rows; "
        "trials.parquet is always written)",
    )
    run.set_defaults(handler=run_cmd)

    grid = sub.add_parser(
        "grid",
        help="evaluate the exhaustive grid of the same space",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    grid.add_argument("study", metavar="STUDY", help="study file or bundled study name")
    grid.add_argument("--out", metavar="DIR", help="results folder (default results/<name>-grid/)")
    grid.add_argument("--no-progress", action="store_true", help="no progress bar")
    grid.add_argument(
        "--csv",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also write trials.csv (default: when it has at most 200000 rows; "
        "trials.parquet is always written)",
    )
    grid.set_defaults(handler=grid_cmd)

    check = sub.add_parser("check", help="validate a study file and describe its design space")
    check.add_argument("study", metavar="STUDY", help="study file or bundled study name")
    check.set_defaults(handler=check_cmd)
    for parser in (run, grid, check):
        parser.add_argument(
            "--catalog",
            metavar="DIR",
            help="catalogue folder or workspace, in place of the study file's "
            "(default: the file's catalog, else the current folder when "
            "it is a workspace, else the shipped one)",
        )


def _load_study(args):
    """The study of ``args.study``: a file, a bundled study's name or, in a workspace, the name
    of one of its ``studies/NAME.toml``; its catalogue ``--catalog``, else the file's, else the
    current workspace (``args.catalog`` as :func:`pstopt.cli.main` defaulted it)."""
    from pstopt.studies.study import load_study

    study, given = args.study, args.catalog if getattr(args, "catalog_given", False) else None
    workspace = None if given or not args.catalog else Path(args.catalog)
    if (
        workspace is not None
        and not study.endswith(".toml")
        and len(Path(study).parts) == 1
        and (workspace / "studies" / f"{study}.toml").is_file()
    ):
        study = str(workspace / "studies" / f"{study}.toml")
    spec = load_study(study, catalog=given)
    if spec.catalog is None and workspace is not None:  # the current workspace's catalogue
        spec = load_study(study, catalog=workspace)
    return spec


def _versions() -> dict:
    import numpy
    import optuna

    import pstopt

    return {
        "pstopt": pstopt.__version__,
        "optuna": optuna.__version__,
        "numpy": numpy.__version__,
        "python": platform.python_version(),
    }


def run_cmd(args) -> int:
    from rich.console import Console

    from pstopt.errors import InputError, Problem
    from pstopt.studies import results, search
    from pstopt.studies import storage as st

    spec = _load_study(args)
    if args.trials is not None and args.trials < 1:
        raise InputError(Problem("--trials", None, None, "must be >= 1", args.trials))
    if args.workers is not None and args.workers < 1:
        raise InputError(Problem("--workers", None, None, "must be >= 1", args.workers))
    backend = args.backend or spec.search.backend
    if args.scheduler and backend != "dask":
        raise InputError(Problem("--scheduler", None, None, "needs --backend dask"))
    out = Path(args.out) if args.out else Path("results") / spec.name
    storage = args.storage or spec.search.storage or str(out / "study.journal")
    console = Console(stderr=True)
    total = spec.search.trials if args.trials is None else args.trials
    show = not args.no_progress

    with _progress_bar(console, show, f"{spec.name}", total) as update:
        summary = search.run_search(
            spec,
            storage,
            trials=args.trials,
            workers=args.workers,
            backend=backend,
            scheduler=args.scheduler,
            progress=update,
            rescore_changed=args.rescore,
        )
    for line in summary.get("repaired", []):  # the journal's damage, one line each
        console.print(f"repaired: {line}", highlight=False, markup=False, soft_wrap=True)
    for line in summary.get("notices", []):
        console.print(f"note: {line}", highlight=False, markup=False, soft_wrap=True)
    if args.rescore:
        console.print(
            f"re-scored {summary['rescored']} finished trials on the present inputs",
            highlight=False,
            markup=False,
        )
    frame = search.trials_frame(spec, storage)
    s = spec.search
    meta = {
        "mode": "search",
        "sampler": s.sampler,
        "seed": s.seed,
        "batch": s.batch,
        "storage": st.redact(st.absolute(storage)),
        **summary,
        "evaluations": int(frame["simulated"].sum()) if len(frame) else 0,
        "versions": _versions(),
    }
    extra = {}
    if search.two_level(spec):  # every design of every cell visit, beside
        extra[results.DESIGNS_PARQUET] = search.designs_frame(spec, storage)
        meta["designs_table"] = results.DESIGNS_PARQUET
        meta["evaluations"] = int(summary["designs"])  # designs simulated, not visits
    paths = results.write_results(out, spec, frame, meta, csv=args.csv, extra=extra)
    _summarise(console, spec, frame, paths, summary)
    return 0


def grid_cmd(args) -> int:
    from rich.console import Console

    from pstopt.studies.grid import grid_size, write_grid
    from pstopt.studies.space import Space

    spec = _load_study(args)
    out = Path(args.out) if args.out else Path("results") / f"{spec.name}-grid"
    space = Space.build(spec)
    console = Console(stderr=True)
    total = sum(grid_size(space).values())
    with _progress_bar(
        console, not args.no_progress, f"{spec.name} grid", total, grid=True
    ) as update:
        paths, counts, front = write_grid(
            space,
            out,
            csv=args.csv,
            progress=lambda done, _: update(done),
            meta={"versions": _versions()},
        )
    _summarise_grid(console, spec, counts.pop("best"), front, counts)
    for path in paths.values():
        print(f"wrote {path}")
    sys.stdout.flush()
    return 0


def _print_cycle_bounds(console, space) -> None:
    """Per cycle, its need through a lossless transmission against the engine's peak power
    (:func:`pstopt.simulate.bounds.cycle_power_bound`): the first instant no design can meet."""
    from rich.markup import escape
    from rich.text import Text

    from pstopt.simulate.bounds import cycle_power_bound

    speeds = space.variable("engine_speed_rpm")
    paper_control = space.spec.control == "paper"  # constant engine speed within the bounds
    speed_range = (speeds.low, speeds.high) if paper_control else None
    where = (
        (
            "the study's engine speed"
            if speeds.low == speeds.high
            else f"within the study's engine speeds, {speeds.low:g} to {speeds.high:g} rpm"
        )
        if paper_control
        else "anywhere on its full-load curve"
    )
    for name, _, scenario in space.scenarios:
        bound = cycle_power_bound(scenario.load, space.engine, speed_range)
        k = bound.first_infeasible
        head = (
            f"cycle {name} through a lossless transmission: the engine gives at most "
            f"{bound.available_w / 1e3:.1f} kW (at {bound.available_speed_rpm:g} rpm, {where})"
        )
        if k is None:
            peak = int(bound.need_w.argmax())
            console.print(
                escape(
                    f"{head}; the cycle needs at most {bound.need_w[peak] / 1e3:.1f} "
                    f"kW (t = {bound.time_s[peak]:.2f} s): not ruled out"
                )
            )
            continue
        worst = int(bound.shortfall_w.argmax())
        console.print(
            Text.assemble(
                f"{head}; ",
                (f"no design can meet the cycle from t = {bound.time_s[k]:.2f} s", "bold red"),
                f": it needs {bound.need_w[k] / 1e3:.1f} kW there (wheels "
                f"{bound.wheel_power_w[k] / 1e3:.1f} kW at {bound.wheel_torque_nm[k]:,.0f} N m, "
                f"work hydraulics {bound.work_power_w[k] / 1e3:.1f} kW), "
                f"{bound.shortfall_w[k] / 1e3:.2f} kW short; at most "
                f"{bound.shortfall_w[worst] / 1e3:.1f} kW short (t = {bound.time_s[worst]:.2f} s); "
                f"{int((bound.shortfall_w > 0).sum())} of {len(bound.need_w)} intervals short",
            )
        )


def check_cmd(args) -> int:
    from rich.console import Console
    from rich.markup import escape

    from pstopt.studies import search
    from pstopt.studies.grid import grid_size
    from pstopt.studies.space import Space
    from pstopt.studies.study import OBJECTIVES

    spec = _load_study(args)
    space = Space.build(spec)
    console = Console(highlight=False)
    esc = escape
    console.print(f"[bold]{esc(spec.name)}[/bold]: {esc(spec.description)}")
    console.print(
        esc("objectives (minimised): " + ", ".join(OBJECTIVES[o][1] for o in spec.objectives))
    )
    console.print(esc("cycles: " + ", ".join(f"{c} (weight {w:g})" for c, w in spec.cycles)))
    eq7 = (
        "on: i_o >= Eq. (7), no recirculation within a gear"
        if "mechanical_point" in spec.constraints
        else "off: i_o free, recirculation beyond the full mechanical point is simulated"
    )
    console.print(esc(f"constraints: {', '.join(spec.constraints)} (mechanical_point {eq7})"))
    _print_cycle_bounds(console, space)
    sizes = grid_size(space)
    for arch in spec.architectures:
        console.print(f"\n[bold]{arch.upper()}[/bold]")
        for p in space.params(arch):
            if p.kind == "choice":
                console.print(esc(f"  {p.name}: {', '.join(p.choices)}"))
            else:
                v = space.variable(p.name[2:])
                step = f" step {v.step:g}" if v.step else ""
                console.print(
                    esc(f"  {p.name[2:]}: [{v.low:g}, {v.high:g}]{step} within the norms")
                )
        for role, out in space.ruled_out[arch].items():
            for unit, why in out.items():
                console.print(esc(f"  ruled out as {role}: {unit} ({why})"))
        console.print(f"  grid points: {sizes[arch]}")
        if search.two_level(spec):
            cells = search.space_cells(space, arch)
            console.print(f"  cells (a trial each, its ratios by the inner search): {len(cells)}")
    return 0


class _progress_bar:
    """A rich progress bar (on stderr) fed with :class:`search.Progress` or counts."""

    def __init__(self, console, show: bool, label: str, total: int, grid: bool = False):
        self.console, self.show, self.label, self.total, self.grid = (
            console,
            show,
            label,
            total,
            grid,
        )

    def __enter__(self):
        if not self.show:
            return lambda *_: None
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        self.bar = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
            console=self.console,
            transient=False,
        )
        self.bar.start()
        self.task = self.bar.add_task(self.label, total=self.total, info="")

        def update(p):
            if isinstance(p, int):
                self.bar.update(self.task, completed=p)
                return
            best = "-" if p.best is None else f"{p.best:.6g}"
            share = p.feasible / p.done if p.done else 0.0
            self.bar.update(
                self.task,
                completed=min(p.done, p.total),
                total=p.total,
                info=f"feasible {share:.0%}  best {best}  {p.evaluations_per_s:.0f} eval/s",
            )

        return update

    def __exit__(self, *exc):
        if self.show:
            self.bar.stop()
        return False


def _summarise_grid(console, spec, writer_best, front, counts) -> None:
    """The grid's summary from its best rows, front and counts (the rows are on disk)."""
    from pstopt.studies.study import OBJECTIVES

    first = OBJECTIVES[spec.objectives[0]][0]
    for arch, best in sorted(writer_best.items()):
        console.print(
            f"best feasible {arch.upper()}: {first} = {best[first]:.6g} "
            f"({best['unit1']} / {best['unit2']})"
        )
    console.print(
        f"{counts['points']} grid points, {counts['evaluations']} designs simulated, "
        f"{counts['feasible']} feasible, {len(front)} on the Pareto front, "
        f"{counts['seconds']:.1f} s"
    )


def _summarise(console, spec, frame, paths, summary) -> None:
    from pstopt.studies import search
    from pstopt.studies.results import pareto_front
    from pstopt.studies.study import OBJECTIVES

    if len(frame):
        feasible = frame[frame["feasible"].astype(bool)]
        first = OBJECTIVES[spec.objectives[0]][0]
        for arch, group in feasible.groupby("architecture"):
            best = group.sort_values(first).iloc[0]
            console.print(
                f"best feasible {arch.upper()}: {first} = {best[first]:.6g} "
                f"({best['unit1']} / {best['unit2']})"
            )
        front = pareto_front(frame, spec.objective_columns)
        if search.two_level(spec):
            console.print(
                f"{len(frame)} cell visits ({summary['designs']} designs, "
                f"{summary['designs_per_s']:.0f} designs/s this run), "
                f"{len(feasible)} feasible, {len(front)} on the Pareto front, "
                f"{summary['seconds']:.1f} s"
            )
        else:
            console.print(
                f"{len(frame)} designs, {len(feasible)} feasible, {len(front)} on the "
                f"Pareto front, {summary['seconds']:.1f} s"
            )
    for path in paths.values():
        print(f"wrote {path}")
    sys.stdout.flush()
