"""The report of a results folder: a self-contained ``index.html`` and a ``report.md``.

Contents, one function per section: the summary (what the best PST saves against the paper's
designs); the Pareto front with the paper's HST and PST marked and a table of the
non-dominated designs (units, ratios, tooth counts, energy, efficiency, cost, the norms that
bind, savings); why the best PST uses less energy than paper-pst (losses by component); time
traces of the best designs in the style of the paper's Figs. 10-14, quasi-static and through
the dynamic model (paper Section 4), with the dynamic model's verdict on each; the convergence of
the search (against the grid's optimum when a grid folder is given); the units the norms rule
out; the data sources and models.

Every design is scored by the study's own path (:func:`pstopt.studies.scoring.evaluate`: weighted
sums over the study's cycles, unit cost, constraints), the paper's designs included, so the
report's numbers are the study's. :func:`load_report_data` scores once; the sections only read.
Figures are PNG files beside ``report.md`` and embedded as base64 in ``index.html``.

    >>> from pstopt.reports.report import build_report
    >>> build_report("results/paper-wheel-loader")        # doctest: +SKIP
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pstopt.sizing.design_table import DESIGN_COLUMNS
from pstopt.studies.results import pareto_front
from pstopt.studies.study import OBJECTIVES, PAPER_BASELINES

#: Designs of the front whose time traces are drawn (best first objective first).
TRACED = 3


@dataclass
class Section:
    """One part of the report: a title, Markdown and HTML bodies, and figures."""

    title: str
    markdown: str = ""
    html: str = ""
    figures: list[tuple[str, bytes, str]] = field(default_factory=list)  # (file, png, caption)

    def para(self, text: str) -> Section:
        self.markdown += text + "\n\n"
        self.html += f"<p>{html.escape(text)}</p>"
        return self

    def bullets(self, items: list[str]) -> Section:
        self.markdown += "".join(f"- {i}\n" for i in items) + "\n"
        self.html += "<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in items) + "</ul>"
        return self

    def table(self, df: pd.DataFrame) -> Section:
        self.markdown += markdown_table(df) + "\n\n"
        self.html += html_table(df)
        return self

    def figure(self, name: str, png: bytes, caption: str) -> Section:
        self.figures.append((name, png, caption))
        return self


# --- data: every design scored once, by the study's own path -------------------------------------


def study_baselines(space) -> tuple[str, ...]:
    """The study's baseline designs (:func:`pstopt.studies.study.baseline_names`)."""
    from pstopt.studies.study import baseline_names

    return baseline_names(space.spec, space.vehicle.name, space.catalog)


def hydraulic_baselines(space) -> tuple[str, ...]:
    """The baselines the study's own scorer can score: those with hydraulic units (a
    torque-converter machine is scored by its own model, in the fuel table)."""
    catalog = space.catalog
    return tuple(n for n in study_baselines(space) if not catalog.design(n).has_converter)


def reference_baseline(space) -> str | None:
    """The baseline every saving is measured against: the first power split among the
    hydraulic baselines (like for like with the best PST), else the first; None without."""
    names = hydraulic_baselines(space)
    catalog = space.catalog
    split = [n for n in names if catalog.architecture(catalog.design(n).architecture).is_split]
    return (split or list(names) or [None])[0]


def baseline_words(space) -> str:
    """How the text names the baselines: the paper's designs, or the study's."""
    names = hydraulic_baselines(space)
    return (
        "the paper's designs"
        if set(names) <= set(PAPER_BASELINES) and names
        else "the study's baseline designs"
    )


def score_paper_designs(space) -> pd.DataFrame:
    """The study's baseline designs with hydraulic units (:func:`hydraulic_baselines`; for the
    paper's vehicle by default the paper's), scored as the study scores its trials.

    :func:`~pstopt.studies.scoring.evaluate` on the study's cycles and weights (in the space
    extended with their units); rows in the layout of ``trials.csv`` plus ``name`` (designs
    missing from the catalogue are left out).
    """
    from pstopt.sizing.design_table import designs_table
    from pstopt.studies.scoring import evaluate

    catalog = space.catalog
    designs = [catalog.design(n) for n in hydraulic_baselines(space)]
    if not designs:
        return pd.DataFrame()
    units = [u for d in designs for u in (d.unit1, d.unit2)]
    rows = designs_table(designs, catalog)[list(DESIGN_COLUMNS)].assign(
        norm_violation=0.0, norm_reason="", binds=""
    )  # not decoded: simulated as given
    return evaluate(space.with_units(units), rows).reset_index()


def rescore(space, rows: pd.DataFrame) -> pd.DataFrame:
    """Result rows (decoded design columns, e.g. from ``trials.csv``) scored again by
    :func:`~pstopt.studies.scoring.evaluate`, for what a results folder does not store (the losses
    by component). Index 0..n-1."""
    from pstopt.studies.scoring import evaluate

    designs = rows.reset_index(drop=True)
    designs["norm_violation"] = 0.0
    designs["norm_reason"] = ""
    return evaluate(space, designs)


def dynamic_run(space, rows: pd.DataFrame, labels: list[str], cycle_name: str):
    """``rows`` through the dynamic model (``simulate/dynamic/``, paper Section 4) on one
    cycle, every design traced; its ``results`` say which follow the cycle within the limits."""
    from pstopt.simulate.dynamic import DynamicScenario, run_dynamic
    from pstopt.simulate.batch import batch_from_table

    scenario = DynamicScenario.build(
        space.catalog.cycle(space.spec.locate(cycle_name, ".csv")),
        space.vehicle,
        space.engine,
        name=cycle_name,
    )
    batch = replace(batch_from_table(rows, space, space.architecture), names=tuple(labels))
    return run_dynamic(
        batch, scenario, space.catalog.dynamic("default"), trace=tuple(range(len(rows)))
    )


@dataclass(frozen=True)
class ReportData:
    """A results folder, its designs scored once: what every section reads."""

    spec: object
    space: object  # the study's space; ``scoring`` adds the paper's units
    scoring: object
    trials: pd.DataFrame
    pareto: pd.DataFrame
    meta: dict
    refs: pd.DataFrame  # the baselines (:func:`score_paper_designs`)
    best_pst: pd.DataFrame  # the best feasible PST of the trials (0 or 1 row, as stored)
    chosen: pd.DataFrame  # the front's first TRACED designs (as stored)
    rescored: pd.DataFrame  # best_pst then chosen, rescored (losses by component)
    traced: pd.DataFrame  # the reference baseline (if any) then chosen, rescored
    labels: list  # a label per traced row
    dynamic: object  # DynamicRun of ``traced`` on the first cycle (None: no rows)
    grid_dir: object = None
    comparison: dict | None = None  # the search against the grid (:func:`compare_to_grid`)
    grid_pareto: pd.DataFrame | None = None
    reference: str | None = "paper-pst"  # the baseline savings are measured against
    words: str = "the paper's designs"  # how the text names the baselines

    @property
    def first(self) -> str:
        """The first objective's results column."""
        return self.spec.objective_columns[0]

    def ref(self, name: str) -> pd.DataFrame:
        """The baseline design ``name`` as a one-row table (empty when missing)."""
        return _named(self.refs, name)


def _named(refs: pd.DataFrame, name: str) -> pd.DataFrame:
    return refs[refs["name"] == name] if len(refs) else refs


def load_report_data(results_dir, grid_dir=None) -> ReportData:
    """Read a results folder (and a grid folder), score the paper's designs and the designs
    the report analyses, and run the dynamic model once on the traced ones."""
    from pstopt.studies.results import compare_to_grid, read_results
    from pstopt.studies.space import Space

    spec, trials, pareto, meta = read_results(Path(results_dir))
    space = Space.build(spec)
    refs = score_paper_designs(space)
    scoring = space.with_units([u for col in ("unit1", "unit2") for u in refs.get(col, [])])
    first = spec.objective_columns[0]
    feasible = trials[trials["feasible"].astype(bool)]
    best_pst = feasible[_is_split(feasible)].sort_values(first).head(1)
    chosen = pareto.sort_values(first).head(TRACED)
    found = pd.concat([best_pst, chosen], ignore_index=True)
    rescored = rescore(scoring, found) if len(found) else found
    reference = reference_baseline(space)
    ref_row = _named(refs, reference) if reference else refs.iloc[0:0]
    traced = pd.concat(
        [ref_row.drop(columns=["name"], errors="ignore"), rescored.iloc[len(best_pst) :]],
        ignore_index=True,
    )
    labels = [reference] * len(ref_row) + [
        f"front #{k + 1} ({r['architecture'].upper()} {r['unit1']}/{r['unit2']})"
        for k, (_, r) in enumerate(chosen.iterrows())
    ]
    dynamic = dynamic_run(scoring, traced, labels, spec.cycles[0][0]) if len(traced) else None
    comparison = grid_pareto = None
    if grid_dir is not None:
        _, grid_trials, grid_pareto, _ = read_results(Path(grid_dir))
        comparison = compare_to_grid(trials, grid_trials, spec.objective_columns)
        if isinstance(meta.get("designs"), int):  # a two-level search: designs, not trials
            comparison["search_evaluations"] = meta["designs"]
            comparison["evaluation_share"] = meta["designs"] / max(len(grid_trials), 1)
    return ReportData(
        spec,
        space,
        scoring,
        trials,
        pareto,
        meta,
        refs,
        best_pst,
        chosen,
        rescored,
        traced,
        labels,
        dynamic,
        grid_dir,
        comparison,
        grid_pareto,
        reference,
        baseline_words(space),
    )


# --- figures -------------------------------------------------------------------------------------


def _png(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()


def front_figure(spec, trials, pareto, refs, grid_pareto=None) -> bytes:
    """Objective 1 against objective 2: all feasible designs, and a close-up of the front."""
    cols = spec.objective_columns
    feasible = trials[trials["feasible"].astype(bool)]
    if len(cols) < 2:
        fig = Figure(figsize=(8, 5), layout="constrained")
        ax = fig.subplots()
        y = cols[0]
        ax.scatter(np.arange(len(feasible)), feasible[y], s=6, alpha=0.3, label="feasible designs")
        for _, r in refs.iterrows():
            ax.axhline(r[y], ls=":", label=r["name"])
        ax.set_xlabel("design")
        ax.set_ylabel(OBJECTIVES[spec.objectives[0]][1])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        return _png(fig)
    x, y = cols[1], cols[0]
    fig = Figure(figsize=(12, 5.5), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax in axes:
        for arch, marker in zip(sorted(feasible["architecture"].unique()), "so^vD<>ph*"):
            group = feasible[feasible["architecture"] == arch]
            if len(group):
                ax.scatter(
                    group[x],
                    group[y],
                    s=6,
                    alpha=0.25,
                    marker=marker,
                    label=f"feasible {arch} designs",
                )
        if grid_pareto is not None and len(grid_pareto):
            g = grid_pareto.sort_values(x)
            ax.step(g[x], g[y], where="post", color="0.4", ls="--", label="grid front")
        p = pareto.sort_values(x)
        ax.step(p[x], p[y], where="post", color="k", lw=1.2)
        ax.scatter(p[x], p[y], s=40, color="k", zorder=3, label="Pareto front")
        for _, r in refs.iterrows():
            ax.scatter(
                r[x],
                r[y],
                s=140,
                marker="*",
                zorder=4,
                label=f"{r['name']}" + ("" if r["feasible"] else " (infeasible)"),
            )
        ax.set_xlabel(OBJECTIVES[spec.objectives[1]][1])
        ax.set_ylabel(OBJECTIVES[spec.objectives[0]][1])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title("all feasible designs")
    near = refs[_is_split(refs)] if len(refs) else refs
    ys = np.r_[p[y].to_numpy(), near[y].to_numpy() if len(near) else []]
    xs = np.r_[p[x].to_numpy(), near[x].to_numpy() if len(near) else []]
    pad_y = 0.2 * (np.ptp(ys) if np.ptp(ys) > 0 else abs(ys[0]) * 0.01 + 1)
    pad_x = 0.1 * (np.ptp(xs) if np.ptp(xs) > 0 else abs(xs[0]) * 0.1 + 1)
    axes[1].set_ylim(ys.min() - pad_y, ys.max() + pad_y)
    axes[1].set_xlim(xs.min() - pad_x, xs.max() + pad_x)
    axes[1].set_title("close-up of the front")
    fig.suptitle(f"{spec.name}: designs and Pareto front (all objectives minimised)")
    return _png(fig)


def convergence_figure(spec, trials, grid_best=None, refs=None) -> bytes:
    """Best feasible first objective against the number of finished trials."""
    col = spec.objective_columns[0]
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    values = np.where(trials["feasible"].astype(bool), trials[col], np.inf)
    n = np.arange(1, len(trials) + 1)
    ax.plot(n, np.minimum.accumulate(values), color="k", label="all architectures")
    for arch in sorted(trials["architecture"].unique()):
        mine = (trials["architecture"] == arch).to_numpy()
        if mine.any():
            ax.plot(n[mine], np.minimum.accumulate(values[mine]), lw=1, label=arch)
    if grid_best is not None:
        ax.axhline(grid_best, color="0.4", ls="--", label="grid optimum")
        ax.axhspan(grid_best, grid_best * 1.005, color="0.8", alpha=0.5, label="within 0.5 %")
    for _, r in (refs if refs is not None else pd.DataFrame()).iterrows():
        ax.axhline(
            r[col],
            ls=":",
            lw=1,
            color="tab:red" if np.isfinite(r["planetary_ratio"]) else "tab:purple",
            label=r["name"],
        )
    finite = values[np.isfinite(values)]
    if len(finite):
        top = np.percentile(finite, 60)
        ax.set_ylim(finite.min() - 0.02 * abs(finite.min()), top)
    ax.set_xlabel("finished trials (in order of completion)")
    ax.set_ylabel(f"best feasible {OBJECTIVES[spec.objectives[0]][1]}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("convergence of the search")
    return _png(fig)


def loss_figure(rows: pd.DataFrame, labels: list[str]) -> bytes:
    """Losses over the cycle by component, side by side for the given designs."""
    loss_cols = [c for c in rows.columns if c.startswith("loss_") and c.endswith("_kj")]
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / max(len(rows), 1)
    x = np.arange(len(loss_cols))
    for k, (label, (_, r)) in enumerate(zip(labels, rows.iterrows())):
        ax.bar(x + k * width, [r[c] for c in loss_cols], width, label=label)
    ax.set_xticks(
        x + width * (len(rows) - 1) / 2,
        [c[5:-3].replace("_", " ") for c in loss_cols],
        rotation=30,
        ha="right",
    )
    ax.set_ylabel("energy lost over the cycle [kJ]")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    ax.set_title("losses by component")
    return _png(fig)


def traces_figure(traces: dict, title: str) -> bytes:
    from pstopt.reports.figures import plot_traces

    buffer = io.BytesIO()
    plot_traces(traces, buffer, title=title)
    return buffer.getvalue()


# --- text ----------------------------------------------------------------------------------------


def _fmt(v, digits=4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, (float, np.floating)):
        return f"{v:.{digits}g}"
    return str(v)


#: Significant digits a column's spread (max - min) is shown with. [-]
SPREAD_DIGITS = 2


def spread_decimals(values, *, min_decimals: int = 0, spread_digits: int = SPREAD_DIGITS) -> int:
    """Decimals that show a column's spread with ``spread_digits`` significant digits (at
    least ``min_decimals``): 0.112 and 0.116 kg need 4 (0.1120, 0.1160), not 1 (0.1, 0.1).
    A column of one value, or of equal values, shows that value to ``spread_digits``."""
    v = np.asarray([x for x in values if x is not None], float)
    v = v[np.isfinite(v)]
    if not v.size:
        return min_decimals
    spread = float(v.max() - v.min())
    scale = spread if spread > 0 else float(np.abs(v).max())
    if scale == 0:
        return min_decimals
    return max(min_decimals, spread_digits - 1 - math.floor(math.log10(scale)))


def spread_format(
    values, *, min_decimals: int = 0, spread_digits: int = SPREAD_DIGITS
) -> list[str]:
    """A column's values at :func:`spread_decimals` ("" for a missing one)."""
    values = list(values)
    d = spread_decimals(values, min_decimals=min_decimals, spread_digits=spread_digits)
    return ["" if x is None or not math.isfinite(float(x)) else f"{float(x):.{d}f}" for x in values]


def saving_text(value: float, reference: float, name: str) -> str:
    """``"51.3 kJ (1.17 %) less than paper-pst (4380.5 kJ)"`` (or "more than")."""
    diff = reference - value
    return (
        f"{abs(diff):.1f} kJ ({100 * abs(diff) / reference:.2f} %) "
        f"{'less' if diff >= 0 else 'more'} than {name} ({reference:.1f} kJ)"
    )


def _is_split(rows: pd.DataFrame) -> np.ndarray:
    """Rows of a power split: its architecture has a planetary, so the row a planetary ratio
    (:attr:`pstopt.domain.Architecture.is_split`; NaN where the architecture has none)."""
    return np.isfinite(rows["planetary_ratio"].to_numpy(float))


def _teeth_text(rows: pd.DataFrame, ratio: str) -> list[str]:
    """``"z_S/z_P/z_R"`` of the planetary of ``ratio`` per row ("" without one, or where a
    results folder written before those columns lacks them)."""
    from pstopt.sizing.teeth import TEETH_COLUMNS

    cols = [
        rows[c] if c in rows else pd.Series(np.nan, index=rows.index) for c in TEETH_COLUMNS[ratio]
    ]
    return [f"{int(s)}/{int(p)}/{int(r)}" if np.isfinite(s) else "" for s, p, r in zip(*cols)]


def design_table(rows: pd.DataFrame, refs: pd.DataFrame) -> pd.DataFrame:
    """The front as a display table: units, ratios, teeth, results, savings, binding norms;
    the second planetary's i_o and teeth when a row has one (a compound layout)."""
    second = {}
    if "planetary_ratio_2" in rows and np.isfinite(rows["planetary_ratio_2"].to_numpy(float)).any():
        second = {
            "teeth 2 S/P/R": _teeth_text(rows, "planetary_ratio_2"),
            "i_o 2": rows["planetary_ratio_2"].map(lambda v: _fmt(v)),
        }
    out = pd.DataFrame(
        {
            "arch": rows["architecture"],
            "Unit 1": rows["unit1"],
            "Unit 2": rows["unit2"],
            "i_I": rows["gear_ratio_1"].map(lambda v: f"{v:.3f}"),
            "i_II": rows["gear_ratio_2"].map(lambda v: f"{v:.3f}"),
            "topology": rows["topology"].fillna(""),
            "teeth S/P/R": _teeth_text(rows, "planetary_ratio"),
            "i_o": rows["planetary_ratio"].map(lambda v: _fmt(v)),
            **second,
            "i1": rows["split_ratio_1"].map(lambda v: _fmt(v)),
            "i2": rows["split_ratio_2"].map(lambda v: _fmt(v)),
            "E_CE [kJ]": rows["engine_energy_kj"].map(lambda v: f"{v:.1f}"),
            "efficiency": rows["efficiency"].map(lambda v: f"{100 * v:.2f} %"),
            "cost [-]": rows["cost"].map(lambda v: f"{v:.2f}"),
            # time beyond the full mechanical point (ring reversed, power recirculating)
            "recirculating [s]": (
                rows["ring_reversed_s"]
                if "ring_reversed_s" in rows
                else pd.Series(np.nan, index=rows.index)
            ).map(lambda v: f"{v:.1f}" if np.isfinite(v) else ""),
        }
    )
    for _, r in refs.iterrows():
        out[f"saving vs {r['name']}"] = (1 - rows["engine_energy_kj"] / r["engine_energy_kj"]).map(
            lambda v: f"{100 * v:+.2f} %"
        )
    out["binding norms and bounds"] = rows["binds"].fillna("")
    return out


def markdown_table(df: pd.DataFrame) -> str:
    head = "| " + " | ".join(df.columns) + " |"
    rule = "|" + "|".join("---" for _ in df.columns) + "|"
    body = [
        "| " + " | ".join(str(v).replace("|", "/") for v in row) + " |"
        for row in df.itertuples(index=False)
    ]
    return "\n".join([head, rule, *body])


def html_table(df: pd.DataFrame) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row) + "</tr>"
        for row in df.itertuples(index=False)
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def sources(space) -> list[str]:
    """Data sources and models the results rest on."""
    cat = space.catalog
    items = [
        f"vehicle {space.vehicle.name}: {space.vehicle.source}",
        f"engine {space.engine.name}: {space.engine.source}",
    ]
    models = sorted(set(space.unit_data["loss_model"]))
    for m in models:
        spec = cat.loss_model(m)
        items.append(f"loss model {m} ({spec.form} form): {spec.source}")
    for uid, row in space.unit_data.iterrows():
        items.append(f"unit {uid}: {row['source']}")
    for name, weight, _ in space.scenarios:  # a bundled cycle's source: its segments file
        text = cat.items.get("segments", {}).get(name, {}).get("source", "")
        items.append(f"cycle {name} (weight {weight:g}): {text or 'see the cycle file'}")
    items.append(
        f"planetary rules: {cat.planetary_rules.get('source', 'catalog/data/planetary.toml')}"
    )
    items.append(
        "simulation: quasi-static backward model: wheel demand "
        "of Eq. (24) carried back through gears (mesh efficiencies of Table 1), "
        "planetary (Eqs. 6, 22-23) and the closed circuit with the loss model above; "
        "control of Section 4.4"
    )
    eq7 = (
        "Eq. (7) applied as a lower bound on i_o (constraint mechanical_point: no power "
        "recirculation within a gear)"
        if "mechanical_point" in space.spec.constraints
        else "Eq. (7) not applied (i_o free; power recirculation beyond the full mechanical point "
        "is simulated); Eq. (10) also with the ring reversed"
    )
    items.append(
        "sizing norms: paper Section 3, Eqs. (2)-(6), (8)-(11), as intervals per "
        f"catalogue choice (the intervals `pstopt size` prints); {eq7}"
    )
    return items


# --- the sections ---------------------------------------------------------------------------------


def _key(*parts: str) -> str:
    """A numbers.json key: ``_key("paper-pst", "energy_kj")`` is ``paper_pst_energy_kj``."""
    return "_".join(parts).replace("-", "_")


def savings(data: ReportData) -> dict:
    """The best feasible PST's engine energy and its saving against each baseline; the
    reference baseline's is ``best_pst_saving``. [kJ, -]"""
    if not len(data.best_pst) or data.first != "engine_energy_kj":
        return {}
    best = float(data.best_pst["engine_energy_kj"].iloc[0])
    out = {"best_pst_energy_kj": best}
    for name in data.refs["name"] if len(data.refs) else ():
        ref = data.ref(name)
        out[_key(name, "energy_kj")] = float(ref["engine_energy_kj"].iloc[0])
        out[_key("best_pst_saving_vs", name)] = 1 - best / out[_key(name, "energy_kj")]
    if data.reference and _key("best_pst_saving_vs", data.reference) in out:
        out["best_pst_saving"] = out[_key("best_pst_saving_vs", data.reference)]
        if data.reference != "paper-pst":  # (the paper's numbers.json as it was)
            out["best_pst_saving_reference"] = data.reference
    return out


def summary_section(data: ReportData) -> Section:
    """What was searched, and what the best PST saves against the baseline designs."""
    spec, meta, trials = data.spec, data.meta, data.trials
    s = Section("Summary")
    feasible = trials[trials["feasible"].astype(bool)]
    how = (
        f"{meta.get('sampler', '?')} sampler, seed {meta.get('seed', '?')}, batches of "
        f"{meta.get('batch', '?')}, {meta.get('workers', '?')} worker(s)"
        if meta.get("mode", "search") == "search"
        else "exhaustive grid"
    )
    if meta.get("designs_table"):  # a two-level search: a trial per cell visit
        how += f", {len(trials)} cell visits (their best designs below)"
    n_designs = meta["designs"] if isinstance(meta.get("designs"), int) else len(trials)
    s.para(
        f"{spec.description or spec.name}. {n_designs} designs evaluated ({how}); "
        f"{len(feasible)} feasible; {len(data.pareto)} on the Pareto front. Objectives, all "
        "minimised: "
        + ", ".join(OBJECTIVES[o][1] for o in spec.objectives)
        + ". Cycles: "
        + ", ".join(f"{c} (weight {w:g})" for c, w in spec.cycles)
        + "."
    )
    if "seconds" in meta:
        rate = meta.get("designs_per_s") or meta.get("evaluations_per_s")
        s.para(
            f"Wall time {meta['seconds']:.1f} s"
            + (f", {rate:.0f} evaluations per second" if rate else "")
            + "."
        )
    saved = savings(data)
    if saved:
        best = data.best_pst.iloc[0]
        names = [data.reference] + [
            n for n in reversed(list(data.refs["name"])) if n != data.reference
        ]
        against = [
            saving_text(saved["best_pst_energy_kj"], saved[_key(n, "energy_kj")], n)
            for n in names
            if _key(n, "energy_kj") in saved
        ]
        s.para(
            f"Best feasible PST: {best['unit1']} / {best['unit2']}, "
            f"{saved['best_pst_energy_kj']:.1f} kJ of engine energy: "
            + " and ".join(against)
            + f", {data.words} scored the same way on the same "
            "cycles and catalogue (where the difference comes from: 'Why' below)."
        )
    return s


def front_section(data: ReportData) -> Section:
    """The front figure, the table of non-dominated designs, the paper's designs, what binds."""
    refs, pareto = data.refs, data.pareto
    s = Section("Pareto front").figure(
        "front.png",
        front_figure(data.spec, data.trials, pareto, refs, data.grid_pareto),
        f"Feasible designs, the Pareto front and {data.words} (stars).",
    )
    s.para(
        "Non-dominated feasible designs (ratios dimensionless; teeth sun/planet/ring, "
        "'2': a compound layout's second planetary; saving: engine energy against "
        f"{data.words} on the same cycles):"
    )
    s.table(design_table(pareto, refs))
    if len(refs):
        ref_table = design_table(refs, refs.iloc[0:0])
        ref_table["feasible"] = [
            "yes" if f else f"no: {r}" for f, r in zip(refs["feasible"], refs["reason"])
        ]
        s.para(
            f"{data.words[0].upper()}{data.words[1:]} (catalogue designs/*.toml), scored "
            "the same way:"
        )
        s.table(ref_table)
    binds = binding_counts(pareto)
    if len(binds):
        s.para(
            "Bounds holding the front's designs (how many designs): "
            + "; ".join(f"{k} ({v})" for k, v in binds.items())
            + ". 'study bound' means the study file's "
            "bound binds: the optimum may lie beyond it."
        )
    return s


def binding_counts(rows: pd.DataFrame) -> pd.Series:
    """How many of ``rows`` each norm or bound holds (the rule's name without its detail)."""
    binds = rows["binds"].fillna("").str.split("; ").explode()
    return binds[binds != ""].str.replace(r" \(.*", "", regex=True).value_counts()


def why_section(data: ReportData) -> Section | None:
    """Where the best PST's saving against the reference baseline (paper-pst for the paper's
    vehicle) comes from: losses by component."""
    name = data.reference
    ref = data.ref(name) if name else data.refs.iloc[0:0]
    if not len(data.best_pst) or not len(ref):
        return None
    losses = pd.concat([ref, data.rescored.iloc[:1]], ignore_index=True)
    loss_cols = [c for c in losses.columns if c.startswith("loss_") and c.endswith("_kj")]
    total = losses[loss_cols].sum(axis=1).to_numpy()
    wheel = losses["wheel_energy_kj"].to_numpy()
    gear = losses[[c for c in loss_cols if "unit" not in c]].sum(axis=1).to_numpy()
    s = Section(f"Why: the best PST against {name}").figure(
        "losses.png",
        loss_figure(losses, [name, "best PST"]),
        "Energy lost per component over the cycles.",
    )
    s.para(
        f"{name} turns {losses['engine_energy_kj'].iloc[0]:.0f} kJ of engine energy into "
        f"{wheel[0]:.0f} kJ at the wheels and loses {total[0]:.0f} kJ, of which "
        f"{gear[0]:.0f} kJ in gear meshes at the fixed efficiencies of Table 1 and "
        f"{total[0] - gear[0]:.0f} kJ in the hydraulic units. The best PST loses "
        f"{total[1]:.0f} kJ ({total[1] - gear[1]:.0f} kJ in the units, {gear[1]:.0f} kJ in "
        f"gear meshes), {total[0] - total[1]:.0f} kJ less; its engine energy is "
        + saving_text(
            float(data.best_pst["engine_energy_kj"].iloc[0]),
            float(ref["engine_energy_kj"].iloc[0]),
            name,
        )
        + ". The wheel energy is fixed by "
        "the cycle; the gearbox and axle meshes carry all of it whatever the design, so the "
        "saving comes from the units and from the power the split gears and planetary carry "
        "(the share of power on the hydraulic path)."
    )
    s.bullets(
        [
            f"{c[5:-3].replace('_', ' ')}: {losses[c].iloc[0]:.1f} -> {losses[c].iloc[1]:.1f} kJ"
            for c in loss_cols
        ]
    )
    binds = binding_counts(data.pareto)
    if len(binds):
        s.para(
            "The norms stop the search from going further where they bind: "
            + "; ".join(f"{k}" for k in binds.index[:4])
            + "."
        )
    return s


def cycle_energy_kj(scoring, rows: pd.DataFrame, cycle_name: str, weight: float) -> np.ndarray:
    """The quasi-static engine energy of scored ``rows`` on one of the study's cycles (of
    weight ``weight``; a study of one cycle stores its weighted sum only). [kJ]"""
    if len(scoring.scenarios) > 1:
        return rows[f"engine_energy_kj@{cycle_name}"].to_numpy(float)
    return rows["engine_energy_kj"].to_numpy(float) / weight


def dynamic_check(scoring, rows: pd.DataFrame, labels: list[str]) -> list[dict]:
    """Scored ``rows`` through the dynamic model on each of the study's cycles, against their
    quasi-static energy on the same cycle: per row, per cycle, the two energies [kJ], the
    difference [-] (None where the run ended early), the RMS speed error [km/h], whether the run
    completed and followed the cycle within every limit, and the reasons where it did not."""
    checks: list[dict] = [{} for _ in range(len(rows))]
    for cycle_name, weight, _ in scoring.scenarios:
        dyn = dynamic_run(scoring, rows, labels, cycle_name).results
        qs = cycle_energy_kj(scoring, rows, cycle_name, weight)
        completed = (
            dyn["completed"].to_numpy(bool) if "completed" in dyn else np.ones(len(qs), bool)
        )
        for k, (q, (_, r), whole) in enumerate(zip(qs, dyn.iterrows(), completed)):
            checks[k][cycle_name] = {
                "quasistatic_kj": float(q),
                "dynamic_kj": float(r["engine_energy_kj"]),
                "difference": float(r["engine_energy_kj"] / q - 1.0) if whole else None,
                "tracking_rms_kmh": float(r["tracking_rms_kmh"]),
                "completed": bool(whole),
                "feasible": bool(r["feasible"]),
                "reasons": list(r["reasons"]),
            }
    return checks


def dynamic_words(check: dict) -> str:
    """One cycle's :func:`dynamic_check` as a table cell: "-0.30 % (RMS 0.13 km/h)"."""
    if not check["completed"]:
        return f"run ended: {'; '.join(check['reasons'])}"
    text = f"{100 * check['difference']:+.2f} % (RMS {check['tracking_rms_kmh']:.2f} km/h)"
    return text if check["feasible"] else f"{text}, infeasible: {'; '.join(check['reasons'])}"


def dynamic_table(data: ReportData) -> pd.DataFrame:
    """The traced designs, quasi-static against dynamic: energy, efficiency, verdict, saving."""
    dyn = data.dynamic.results
    cycle_name, weight, _ = data.scoring.scenarios[0]  # the cycle the dynamic model ran
    qs = cycle_energy_kj(data.scoring, data.traced, cycle_name, weight)
    de = dyn["engine_energy_kj"].to_numpy(float)
    # A run the model ended early (a stall, the relief valve held open) has no cycle energy to
    # compare: its energy is shown, its difference and saving are not.
    whole = dyn["completed"].to_numpy(bool) if "completed" in dyn else np.ones(len(de), bool)
    out = pd.DataFrame(
        {
            "design": data.labels,
            "quasi-static E_CE [kJ]": [f"{v:.1f}" for v in qs],
            "dynamic E_CE [kJ]": [
                f"{v:.1f}" if w else f"{v:.1f} (run ended)" for v, w in zip(de, whole)
            ],
            "difference": [
                f"{100 * (d / q - 1):+.2f} %" if w else "-" for d, q, w in zip(de, qs, whole)
            ],
            "dynamic efficiency": [f"{100 * v:.2f} %" for v in dyn["efficiency"]],
            "dynamic verdict": [
                "feasible" if f else "infeasible: " + "; ".join(r)
                for f, r in zip(dyn["feasible"], dyn["reasons"])
            ],
        }
    )
    if data.labels and data.reference and data.labels[0] == data.reference:
        out[f"dynamic saving vs {data.reference}"] = [
            f"{100 * (1 - d / de[0]):+.2f} %" if w else "-" for d, w in zip(de, whole)
        ]
    return out


def traces_section(data: ReportData) -> Section:
    """Quasi-static and dynamic traces of the reference baseline and the front's best designs."""
    from pstopt.simulate.quasistatic import trace
    from pstopt.simulate.batch import batch_from_table

    s = Section("Time traces of the best designs")
    if not len(data.traced):
        return s.para("No designs to trace.")
    cycle_name, _, scenario = data.scoring.scenarios[0]
    batch = batch_from_table(data.traced, data.scoring, data.scoring.architecture)
    traces = {label: trace(batch, scenario, k) for k, label in enumerate(data.labels)}
    s.figure(
        "traces-quasistatic.png",
        traces_figure(traces, f"quasi-static, {cycle_name}"),
        f"Quasi-static traces on {cycle_name} (the paper's Figs. 10-14).",
    )
    s.figure(
        "traces-dynamic.png",
        traces_figure(data.dynamic.traces, f"dynamic, {cycle_name}"),
        f"The same designs through the dynamic model on {cycle_name}.",
    )
    ok = data.dynamic.results["feasible"].to_numpy(bool)
    s.para(
        f"The same designs re-run through the dynamic model on {cycle_name} (the paper's "
        f"Section 4 in the time domain): {ok.sum()} of {len(ok)} follow the cycle within every "
        "limit" + ("" if ok.all() else "; the verdict names the limits the others break") + "."
    )
    return s.table(dynamic_table(data))


def convergence_section(data: ReportData) -> Section:
    """The best value against the number of trials; the search against the grid."""
    s = Section("Convergence")
    c = data.comparison
    if c is not None:
        items = [
            f"best {data.first}: search {c['search_best']:.2f}, grid {c['grid_best']:.2f} "
            f"(the search's best is {100 * c['best_gap']:+.3f} % from the grid's)",
            f"evaluations: search {c['search_evaluations']}, grid {c['grid_evaluations']} "
            f"(the search simulated {100 * c['evaluation_share']:.2f} % of what the grid did)",
        ]
        if "hypervolume_ratio" in c:
            items.append(
                f"hypervolume of the search's front over the grid's: "
                f"{c['hypervolume_ratio']:.4f} (normalised by the grid front, "
                f"reference 10 % of its range beyond its nadir; 1 means the same front)"
            )
        s.para(f"Against the exhaustive grid in {data.grid_dir}:").bullets(items)
    if data.meta.get("mode", "search") == "search":
        s.figure(
            "convergence.png",
            convergence_figure(
                data.spec, data.trials, None if c is None else c["grid_best"], data.refs
            ),
            "Best feasible value so far.",
        )
    else:
        s.para("An exhaustive grid has no convergence to show.")
    return s


def family_fronts_figure(spec, fronts: dict, refs) -> bytes:
    """Objective 1 against objective 2: the feasible front of each architecture family."""
    x, y = spec.objective_columns[0], spec.objective_columns[1]
    fig = Figure(figsize=(7.5, 4.5))
    ax = fig.subplots()
    for family, front in fronts.items():
        ax.step(front[x], front[y], where="post", marker="o", ms=3, label=family)
    for _, r in refs.iterrows() if len(refs) else ():
        ax.plot(r[x], r[y], "k*", ms=10)
        ax.annotate(r["name"], (r[x], r[y]), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel(OBJECTIVES[spec.objectives[0]][1])
    ax.set_ylabel(OBJECTIVES[spec.objectives[1]][1])
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _png(fig)


def architectures_section(data: ReportData) -> tuple[Section | None, dict]:
    """Which layout: the best design of each architecture family, its dynamic check on each
    cycle (:func:`dynamic_check`), a front per family, where each one's losses go and which
    norms bind (studies over more than one family); and the figures for ``numbers.json``:
    ``reference`` (the baseline ``vs_reference`` compares with), ``families`` (a record per
    family's best, with how many designs of its family's front
    each norm or bound holds), ``architectures`` (each architecture's best
    first objective, None where none is feasible, and its feasible designs) and
    ``pareto_families``."""
    trials = data.trials
    if "family" not in trials or trials["family"].nunique() < 2:
        return None, {}
    first = data.first
    feasible = trials[trials["feasible"].astype(bool)]
    cols = list(data.spec.objective_columns)
    fronts = {f: pareto_front(g, cols) for f, g in feasible.groupby("family", sort=False)}
    best = (
        pd.concat(
            [g.sort_values(first).iloc[:1] for _, g in feasible.groupby("family")],
            ignore_index=True,
        )
        .sort_values(first)
        .reset_index(drop=True)
    )
    ref = data.ref(data.reference) if data.reference else data.refs.iloc[0:0]
    rescored = rescore(data.space, best[[c for c in best.columns if c in DESIGN_COLUMNS]])
    labels = [f"{a} ({f})" for a, f in zip(best["architecture"], best["family"])]
    checks = dynamic_check(data.space, rescored, labels)
    rows, records = [], []
    shown = spread_format(best[first], min_decimals=1)  # (kJ as before: one decimal at least)
    for k, r in best.iterrows():
        row = {
            "family": r["family"],
            "architecture": r["architecture"],
            "units": f"{r['unit1']} / {r['unit2']}",
            first: shown[k],
        }
        for c in cols[1:]:
            row[c] = f"{r[c]:.4g}"
        if len(ref):
            row[f"vs {data.reference}"] = (
                f"{100 * (r[first] / float(ref[first].iloc[0]) - 1):+.2f} %"
            )
        row["feasible designs"] = int((feasible["family"] == r["family"]).sum())
        for cycle_name, check in checks[k].items():
            row[f"dynamic on {cycle_name}"] = dynamic_words(check)
        binds = binding_counts(fronts[r["family"]])
        row["binding on its front"] = "; ".join(binds.index[:3])
        rows.append(row)
        records.append(
            {
                "family": r["family"],
                "architecture": r["architecture"],
                "units": row["units"],
                first: float(r[first]),
                "vs_reference": (
                    float(r[first] / float(ref[first].iloc[0]) - 1) if len(ref) else None
                ),
                "feasible_designs": row["feasible designs"],
                "dynamic": checks[k],
                "front_designs": len(fronts[r["family"]]),
                "front_binding": {rule: int(count) for rule, count in binds.items()},
            }
        )
    least = feasible.groupby("architecture")[first].min()
    counts = feasible["architecture"].value_counts()
    per_architecture = {
        name: {
            first: float(least[name]) if name in least else None,
            "feasible_designs": int(counts.get(name, 0)),
        }
        for name in sorted(trials["architecture"].unique())
    }
    figures = {
        "reference": data.reference,
        "families": records,
        "architectures": per_architecture,
        "pareto_families": sorted(data.pareto["family"].unique()) if len(data.pareto) else [],
    }
    s = Section("Architectures: which layout")
    cycles = " and ".join(name for name, _, _ in data.space.scenarios)
    s.para(
        f"{trials['family'].nunique()} families, {trials['architecture'].nunique()} "
        "architectures (catalog/data/architectures/*.toml) searched in one study. The best feasible "
        "design of each family (first objective), its difference against "
        f"{data.reference or 'a baseline (none named)'} scored the same way, the dynamic model "
        f"against its quasi-static energy on {cycles} (the same cycle; RMS: its speed error), "
        "and the rules holding its family's front:"
    )
    s.table(pd.DataFrame(rows))
    s.figure(
        "fronts.png",
        family_fronts_figure(data.spec, fronts, data.refs),
        f"The feasible front of each architecture family; {data.words} (stars).",
    )
    s.figure(
        "family-losses.png",
        loss_figure(rescored, labels),
        "Where each family's best design loses its energy over the cycles.",
    )
    loss_cols = [c for c in rescored.columns if c.startswith("loss_") and c.endswith("_kj")]
    units = rescored[[c for c in loss_cols if "unit" in c]].sum(axis=1)
    meshes = rescored[[c for c in loss_cols if "unit" not in c]].sum(axis=1)
    s.bullets(
        [
            f"{lab}: {u:.0f} kJ in the units, {m:.0f} kJ in gear meshes, "
            f"{r.get('ring_reversed_s', 0.0):.1f} s beyond a mechanical point"
            for lab, u, m, (_, r) in zip(labels, units, meshes, rescored.iterrows())
        ]
    )
    return s, figures


def _converter_text(space) -> str:
    """What the fuel table says of the study's torque-converter baselines."""
    names = [n for n in study_baselines(space) if space.catalog.design(n).has_converter]
    if names == ["paper-tc"]:
        return (
            "paper-tc is today's machine, a torque converter and a four-range powershift "
            "gearbox: its engine speed follows the converter ('converter'). "
        )
    if names:
        return (
            ", ".join(names) + ": torque converter and powershift gearbox, its engine speed "
            "following the converter ('converter'). "
        )
    return ""


def fuel_section(data: ReportData) -> tuple[Section, pd.DataFrame]:
    """Fuel of the study's baselines (for the paper's vehicle by default paper-hst,
    paper-pst, paper-tc) and the front's designs per cycle under each
    control strategy (:mod:`pstopt.reports.fuel`), and the long table behind it."""
    from pstopt.reports.fuel import fuel_control_table, fuel_summary

    front = data.pareto[[c for c in data.pareto.columns if c in DESIGN_COLUMNS]]
    labels = [
        f"front {k + 1} ({a} {u1}/{u2})"
        for k, (a, u1, u2) in enumerate(zip(front["architecture"], front["unit1"], front["unit2"]))
    ]
    table = fuel_control_table(data.space, front if len(front) else None, labels)
    wide = fuel_summary(table)
    s = Section("Fuel and control")
    s.para(
        "Fuel [L] per cycle and mean rate [L/h] from the engine's fuel map: under the paper's "
        "control (constant engine speed, the displacements in the sequence of Section 4.4), "
        "under best-speed (at every interval the engine speed and displacements that burn "
        "least with every limit respected: the bound when speed changes are free), and for "
        "the front's designs (front 1: the least first objective) under dp (dynamic programming over engine speed with the engine's "
        "inertia and a speed-rate limit: what a real controller can approach). "
        + _converter_text(data.space)
        + "An infeasible design's fuel is "
        "what it burns where it runs; it does not follow the cycle within its limits."
    )
    s.table(
        wide.map(lambda v: "-" if isinstance(v, float) and not math.isfinite(v) else _fmt(v))
    )  # 4 significant digits, "-" where not computed
    return s, table


def ruled_out_section(space) -> Section:
    """The units the sizing norms rule out, per architecture and role, with the norm."""
    items = [
        f"{arch.upper()} {role}: {unit}: {why}"
        for arch, roles in space.ruled_out.items()
        for role, units in roles.items()
        for unit, why in units.items()
    ]
    s = Section("Units the sizing norms rule out")
    return s.bullets(items) if items else s.para("None.")


def sources_section(space) -> Section:
    return Section("Data sources and models").bullets(sources(space))


def build_report(results_dir, out_dir=None, *, grid_dir=None) -> dict:
    """Write ``index.html``, ``report.md`` and the figures for a results folder.

    Parameters
    ----------
    results_dir : path
        A folder written by ``pstopt study run`` or ``pstopt study grid``.
    out_dir : path, optional
        Where to write (default ``<results_dir>/report``).
    grid_dir : path, optional
        A grid results folder of the same study: adds the search-vs-grid comparison.

    Returns
    -------
    dict
        Paths written (``html``, ``markdown``, figures) and the headline numbers: ``rows``,
        ``pareto_rows``, :func:`savings`, ``dynamic`` (:func:`dynamic_table`),
        ``architecture_study`` (:func:`architectures_section`, over more than one family),
        ``grid``.
    """
    data = load_report_data(results_dir, grid_dir)
    out = Path(out_dir) if out_dir else Path(results_dir) / "report"
    out.mkdir(parents=True, exist_ok=True)
    fuel, fuel_rows = fuel_section(data)
    architectures, architecture_figures = architectures_section(data)
    sections = [
        summary_section(data),
        front_section(data),
        architectures,
        why_section(data),
        fuel,
        traces_section(data),
        convergence_section(data),
        ruled_out_section(data.space),
        sources_section(data.space),
    ]
    numbers = {
        "rows": len(data.trials),
        "pareto_rows": len(data.pareto),
        **savings(data),
        "fuel": fuel_rows.to_dict(orient="records"),
    }
    if data.dynamic is not None:
        numbers["dynamic"] = dynamic_table(data).to_dict(orient="records")
    if architecture_figures:
        numbers["architecture_study"] = architecture_figures
    if data.comparison is not None:
        numbers["grid"] = data.comparison
    numbers.update(write_report(out, data.spec, [s for s in sections if s is not None]))
    (out / "numbers.json").write_text(json.dumps(numbers, indent=2, default=str) + "\n")
    return numbers


CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
color:#222}table{border-collapse:collapse;font-size:12px;margin:1em 0}td,th{border:1px solid #ccc;
padding:2px 6px;text-align:right}th{background:#f3f3f3}img{max-width:100%}figure{margin:1em 0}
figcaption{font-size:13px;color:#555}h1{font-size:24px}h2{font-size:19px;margin-top:1.6em}"""


def write_report(out: Path, spec, sections: list[Section]) -> dict:
    """Write figures, ``report.md`` and a self-contained ``index.html``."""
    md = [f"# Study {spec.name}\n"]
    body = [f"<h1>Study {html.escape(spec.name)}</h1>"]
    figures = []
    for sec in sections:
        md.append(f"## {sec.title}\n\n{sec.markdown}")
        body.append(f"<h2>{html.escape(sec.title)}</h2>{sec.html}")
        for name, png, caption in sec.figures:
            (out / name).write_bytes(png)
            figures.append(str(out / name))
            md.append(f"![{caption}]({name})\n\n*{caption}*\n")
            data = base64.b64encode(png).decode()
            body.append(
                f'<figure><img alt="{html.escape(caption)}" '
                f'src="data:image/png;base64,{data}"><figcaption>{html.escape(caption)}'
                "</figcaption></figure>"
            )
    (out / "report.md").write_text("\n".join(md), encoding="utf-8")
    page = (
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>pstopt: "
        f"{html.escape(spec.name)}</title><style>{CSS}</style></head><body>"
        + "".join(body)
        + "</body></html>"
    )
    (out / "index.html").write_text(page, encoding="utf-8")
    return {"html": str(out / "index.html"), "markdown": str(out / "report.md"), "figures": figures}
