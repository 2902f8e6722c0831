"""The report of a results folder: a self-contained ``index.html`` and a ``report.md``.

Contents: the Pareto front with the paper's HST and PST marked; a table of the non-dominated
designs (units, ratios, tooth counts, energy, efficiency, cost, the norms that bind) with their
saving against the paper's designs; what separates the best PST from the paper's (losses by
component, and the 5 % target); time traces of the best designs in the style of the paper's
Figs. 10-14 (quasi-static, and the dynamic model's where ``simulate/dynamic.py`` provides one);
the convergence of the search (against the grid's optimum when a grid folder is given); the
units the norms rule out; the data sources and loss model.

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
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from pstopt.studies.study import OBJECTIVES  # noqa: E402

#: The paper's designs in the catalogue, marked on the front and compared against.
PAPER_DESIGNS = ("paper-hst", "paper-pst")
#: Saving against paper-pst the default study aims at (issue 5). [-]
TARGET_SAVING = 0.05
#: Designs of the front whose time traces are drawn (best first objective first).
TRACED = 3


@dataclass
class Section:
    """One part of the report: a title, Markdown and HTML bodies, and figures."""

    title: str
    markdown: str = ""
    html: str = ""
    figures: list[tuple[str, bytes, str]] = field(default_factory=list)   # (file, png, caption)


# --- data ----------------------------------------------------------------------------------------

def reference_designs(space) -> pd.DataFrame:
    """The paper's designs of the study's catalogue, simulated on the study's cycles.

    Rows in the layout of ``trials.csv`` (missing designs are left out).
    """
    from pstopt.simulate.batch import batch_from_designs
    from pstopt.simulate.quasistatic import simulate_batch

    catalog = space.catalog
    designs = [catalog.design(n) for n in PAPER_DESIGNS if n in catalog.names("designs")]
    if not designs:
        return pd.DataFrame()
    batch = batch_from_designs(designs, catalog)
    rows = []
    sums = {}
    feasible = np.ones(len(designs), bool)
    reasons = [[] for _ in designs]
    for name, weight, scenario in space.scenarios:
        res = simulate_batch(batch, scenario)
        for col in ("engine_energy_kj", "wheel_energy_kj", "fuel_kg",
                    *[c for c in res.columns if c.startswith("loss_")]):
            sums[col] = sums.get(col, 0.0) + weight * res[col].to_numpy(float)
        feasible &= res["feasible"].to_numpy(bool)
        for k, r in enumerate(res["reasons"]):
            reasons[k] += list(r)
    units = catalog.units
    for k, d in enumerate(designs):
        pst = d.architecture == "pst"
        row = {"name": d.name, "architecture": d.architecture, "unit1": d.unit1, "unit2": d.unit2,
               "gear_ratio_1": d.gearbox_ratios[0], "gear_ratio_2": d.gearbox_ratios[-1],
               "axle_ratio": d.axle_ratio, "engine_speed_rpm": d.engine_speed_rpm,
               "topology": "", "planetary_ratio": d.planetary_ratio if pst else np.nan,
               "split_ratio_1": d.split_ratio_1 if pst else np.nan,
               "split_ratio_2": d.split_ratio_2 if pst else np.nan,
               "feasible": bool(feasible[k]), "reason": "; ".join(reasons[k]), "binds": ""}
        for col, values in sums.items():
            row[col] = float(values[k])
        row["efficiency"] = row["wheel_energy_kj"] / row["engine_energy_kj"]
        for col, src in (("cost", "cost"), ("displacement_cc", "displacement_cc"),
                         ("mass_kg", "mass_kg")):
            row[col] = float(units.loc[d.unit1, src] + units.loc[d.unit2, src])
        rows.append(row)
    return pd.DataFrame(rows)


def resimulate(space, rows: pd.DataFrame) -> tuple[pd.DataFrame, object]:
    """Losses by component of result rows (decoded design columns), and their DesignBatch."""
    from pstopt.studies.space import design_batch, evaluate

    designs = rows.copy()
    designs["norm_violation"] = 0.0
    designs["norm_reason"] = ""
    designs.index = range(len(designs))
    return evaluate(space, designs), design_batch(space, designs)


def dynamic_traces(space, batch, unit1, unit2, cycle_name: str):
    """The designs of ``batch`` through the dynamic model (``simulate/dynamic.py``, issue 4).

    Returns ``(traces by design name, results table, note)``; ``(None, None, why)`` when the
    dynamic model is missing or fails (it is another layer's: the report goes on without it).
    """
    try:
        from pstopt.simulate.dynamic import DynamicScenario, UnitInertias, run_dynamic
    except ImportError as exc:
        return None, None, f"the dynamic model is not available ({exc})"
    try:
        inertia = space.catalog.units["inertia_kgm2"]
        inertias = UnitInertias(inertia.loc[list(unit1)].to_numpy(float),
                                inertia.loc[list(unit2)].to_numpy(float))
        scenario = DynamicScenario.build(space.catalog.cycle(cycle_name), space.vehicle,
                                         space.engine, name=cycle_name)
        run = run_dynamic(batch, scenario, inertias=inertias, trace=tuple(range(len(batch))))
    except Exception as exc:  # another layer's model: report it, do not fail the report
        return None, None, f"the dynamic model failed on these designs: {type(exc).__name__}: {exc}"
    return run.traces, run.results, "dynamic model: simulate/dynamic.py (paper Section 4)"


# --- figures -------------------------------------------------------------------------------------

def _png(fig) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return buffer.getvalue()


def front_figure(spec, trials, pareto, refs, grid_pareto=None) -> bytes:
    """Objective 1 against objective 2: all feasible designs, and a close-up of the front."""
    cols = spec.objective_columns
    feasible = trials[trials["feasible"].astype(bool)]
    if len(cols) < 2:
        fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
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
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5), constrained_layout=True)
    for k, ax in enumerate(axes):
        for arch, marker in (("hst", "s"), ("pst", "o")):
            group = feasible[feasible["architecture"] == arch]
            if len(group):
                ax.scatter(group[x], group[y], s=6, alpha=0.25, marker=marker,
                           label=f"feasible {arch.upper()} designs")
        if grid_pareto is not None and len(grid_pareto):
            g = grid_pareto.sort_values(x)
            ax.step(g[x], g[y], where="post", color="0.4", ls="--", label="grid front")
        p = pareto.sort_values(x)
        ax.step(p[x], p[y], where="post", color="k", lw=1.2)
        ax.scatter(p[x], p[y], s=40, color="k", zorder=3, label="Pareto front")
        for _, r in refs.iterrows():
            ax.scatter(r[x], r[y], s=140, marker="*", zorder=4,
                       label=f"{r['name']}" + ("" if r["feasible"] else " (infeasible)"))
        ax.set_xlabel(OBJECTIVES[spec.objectives[1]][1])
        ax.set_ylabel(OBJECTIVES[spec.objectives[0]][1])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title("all feasible designs")
    near = refs[refs["architecture"] == "pst"] if len(refs) else refs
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
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    values = np.where(trials["feasible"].astype(bool), trials[col], np.inf)
    n = np.arange(1, len(trials) + 1)
    ax.plot(n, np.minimum.accumulate(values), color="k", label="all architectures")
    for arch in ("hst", "pst"):
        mine = (trials["architecture"] == arch).to_numpy()
        if mine.any():
            ax.plot(n[mine], np.minimum.accumulate(values[mine]), lw=1, label=arch.upper())
    if grid_best is not None:
        ax.axhline(grid_best, color="0.4", ls="--", label="grid optimum")
        ax.axhspan(grid_best, grid_best * 1.005, color="0.8", alpha=0.5, label="within 0.5 %")
    for _, r in (refs if refs is not None else pd.DataFrame()).iterrows():
        ax.axhline(r[col], ls=":", lw=1, color="tab:red" if r["architecture"] == "pst"
                   else "tab:purple", label=r["name"])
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
    fig, ax = plt.subplots(figsize=(9, 4.5), constrained_layout=True)
    width = 0.8 / max(len(rows), 1)
    x = np.arange(len(loss_cols))
    for k, (label, (_, r)) in enumerate(zip(labels, rows.iterrows())):
        ax.bar(x + k * width, [r[c] for c in loss_cols], width, label=label)
    ax.set_xticks(x + width * (len(rows) - 1) / 2,
                  [c[5:-3].replace("_", " ") for c in loss_cols], rotation=30, ha="right")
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


def design_table(rows: pd.DataFrame, refs: pd.DataFrame) -> pd.DataFrame:
    """The front as a display table: units, ratios, teeth, results, savings, binding norms."""
    out = pd.DataFrame({
        "arch": rows["architecture"].str.upper(),
        "Unit 1": rows["unit1"], "Unit 2": rows["unit2"],
        "i_I": rows["gear_ratio_1"].map(lambda v: f"{v:.3f}"),
        "i_II": rows["gear_ratio_2"].map(lambda v: f"{v:.3f}"),
        "topology": rows["topology"].fillna(""),
        "teeth S/P/R": [f"{int(s)}/{int(p)}/{int(r)}" if np.isfinite(s) else ""
                        for s, p, r in zip(rows["sun_teeth"], rows["planet_teeth"],
                                           rows["ring_teeth"])],
        "i_o": rows["planetary_ratio"].map(lambda v: _fmt(v)),
        "i1": rows["split_ratio_1"].map(lambda v: _fmt(v)),
        "i2": rows["split_ratio_2"].map(lambda v: _fmt(v)),
        "E_CE [kJ]": rows["engine_energy_kj"].map(lambda v: f"{v:.1f}"),
        "efficiency": rows["efficiency"].map(lambda v: f"{100 * v:.2f} %"),
        "cost [-]": rows["cost"].map(lambda v: f"{v:.2f}"),
        # time beyond the full mechanical point (ring reversed, power recirculating)
        "recirculating [s]": (rows["ring_reversed_s"] if "ring_reversed_s" in rows
                              else pd.Series(np.nan, index=rows.index)).map(
            lambda v: f"{v:.1f}" if np.isfinite(v) else ""),
    })
    for _, r in refs.iterrows():
        out[f"saving vs {r['name']}"] = (1 - rows["engine_energy_kj"] / r["engine_energy_kj"]).map(
            lambda v: f"{100 * v:+.2f} %")
    out["binding norms and bounds"] = rows["binds"].fillna("")
    return out


def markdown_table(df: pd.DataFrame) -> str:
    head = "| " + " | ".join(df.columns) + " |"
    rule = "|" + "|".join("---" for _ in df.columns) + "|"
    body = ["| " + " | ".join(str(v).replace("|", "/") for v in row) + " |"
            for row in df.itertuples(index=False)]
    return "\n".join([head, rule, *body])


def html_table(df: pd.DataFrame) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row) + "</tr>"
                   for row in df.itertuples(index=False))
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _para(text: str) -> tuple[str, str]:
    return text + "\n\n", f"<p>{html.escape(text)}</p>"


def _bullets(items: list[str]) -> tuple[str, str]:
    md = "".join(f"- {i}\n" for i in items) + "\n"
    return md, "<ul>" + "".join(f"<li>{html.escape(i)}</li>" for i in items) + "</ul>"


def _add(section: Section, parts: tuple[str, str]) -> None:
    section.markdown += parts[0]
    section.html += parts[1]


# --- the report ----------------------------------------------------------------------------------

def sources(space) -> list[str]:
    """Data sources and models the results rest on."""
    cat = space.catalog
    items = [f"vehicle {space.vehicle.name}: {space.vehicle.source}",
             f"engine {space.engine.name}: {space.engine.source}"]
    models = sorted(set(space.unit_data["loss_model"]))
    for m in models:
        spec = cat.loss_model(m)
        items.append(f"loss model {m} ({spec.form} form): {spec.source}")
    for uid, row in space.unit_data.iterrows():
        items.append(f"unit {uid}: {row['source']}")
    for name, weight, _ in space.scenarios:
        seg = cat.root / "cycles" / f"{name}.segments.toml"
        text = ""
        if seg.exists():
            import tomllib
            text = tomllib.loads(seg.read_text()).get("source", "")
        items.append(f"cycle {name} (weight {weight:g}): {text or 'see the cycle file'}")
    items.append(f"planetary rules: {cat.planetary_rules.get('source', 'catalog/planetary.toml')}")
    items.append("simulation: quasi-static backward model (simulate/quasistatic.py): wheel demand "
                 "of Eq. (24) carried back through gears (mesh efficiencies of Table 1), "
                 "planetary (Eqs. 6, 22-23) and the closed circuit with the loss model above; "
                 "control of Section 4.4")
    eq7 = ("Eq. (7) applied as a lower bound on i_o (constraint mechanical_point: no power "
           "recirculation within a gear)" if "mechanical_point" in space.spec.constraints else
           "Eq. (7) not applied (i_o free; power recirculation beyond the full mechanical point "
           "is simulated); Eq. (10) also with the ring reversed")
    items.append("sizing norms: paper Section 3, Eqs. (2)-(6), (8)-(11), as intervals per "
                 f"catalogue choice (sizing/norms.py); {eq7}")
    return items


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
        Paths written (``html``, ``markdown``, figures) and the headline numbers.
    """
    from pstopt.simulate.quasistatic import trace
    from pstopt.studies.results import compare_to_grid, read_results
    from pstopt.studies.space import Space

    results_dir = Path(results_dir)
    out = Path(out_dir) if out_dir else results_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    spec, trials, pareto, meta = read_results(results_dir)
    space = Space.build(spec)
    refs = reference_designs(space)
    first = spec.objective_columns[0]
    grid = None
    if grid_dir is not None:
        _, grid_trials, grid_pareto, grid_meta = read_results(grid_dir)
        grid = (grid_trials, grid_pareto, grid_meta)
    sections: list[Section] = []
    numbers: dict = {"rows": len(trials), "pareto_rows": len(pareto)}

    # Summary.
    s = Section("Summary")
    feasible = trials[trials["feasible"].astype(bool)]
    mode = meta.get("mode", "search")
    how = (f"{meta.get('sampler', '?')} sampler, seed {meta.get('seed', '?')}, batches of "
           f"{meta.get('batch', '?')}, {meta.get('workers', '?')} worker(s)"
           if mode == "search" else "exhaustive grid")
    _add(s, _para(f"{spec.description or spec.name}. {len(trials)} designs evaluated "
                  f"({how}); {len(feasible)} feasible; {len(pareto)} on the Pareto front. "
                  f"Objectives, all minimised: "
                  + ", ".join(OBJECTIVES[o][1] for o in spec.objectives) + ". Cycles: "
                  + ", ".join(f"{c} (weight {w:g})" for c, w in spec.cycles) + "."))
    if "seconds" in meta:
        rate = meta.get("evaluations_per_s")
        _add(s, _para(f"Wall time {meta['seconds']:.1f} s"
                      + (f", {rate:.0f} evaluations per second" if rate else "") + "."))
    best_pst = feasible[feasible["architecture"] == "pst"].sort_values(first).head(1)
    ref_pst = refs[refs["name"] == "paper-pst"] if len(refs) else refs
    if len(best_pst) and len(ref_pst) and first == "engine_energy_kj":
        saving = 1 - best_pst[first].iloc[0] / ref_pst[first].iloc[0]
        numbers["best_pst_saving"] = float(saving)
        numbers["best_pst_energy_kj"] = float(best_pst[first].iloc[0])
        numbers["paper_pst_energy_kj"] = float(ref_pst[first].iloc[0])
        verdict = "meets" if saving >= TARGET_SAVING else "falls short of"
        _add(s, _para(f"Best feasible PST: {best_pst['unit1'].iloc[0]} / "
                      f"{best_pst['unit2'].iloc[0]}, {best_pst[first].iloc[0]:.1f} kJ, "
                      f"{100 * saving:.2f} % less engine energy than paper-pst "
                      f"({ref_pst[first].iloc[0]:.1f} kJ on the same cycles and catalogue); "
                      f"this {verdict} the {100 * TARGET_SAVING:.0f} % target (see 'Why')."))
    sections.append(s)

    # Pareto front and table.
    s = Section("Pareto front")
    s.figures.append(("front.png", front_figure(spec, trials, pareto, refs,
                                                grid[1] if grid else None),
                      "Feasible designs, the Pareto front and the paper's designs (stars)."))
    table = design_table(pareto, refs)
    _add(s, _para("Non-dominated feasible designs (ratios dimensionless; teeth sun/planet/ring; "
                  "saving: engine energy against the paper's designs on the same cycles):"))
    s.markdown += markdown_table(table) + "\n\n"
    s.html += html_table(table)
    if len(refs):
        ref_table = design_table(refs.assign(sun_teeth=np.nan, planet_teeth=np.nan,
                                             ring_teeth=np.nan), refs.iloc[0:0])
        ref_table["feasible"] = ["yes" if f else f"no: {r}" for f, r in
                                 zip(refs["feasible"], refs["reason"])]
        _add(s, _para("The paper's designs (catalogue designs/*.toml), simulated the same way:"))
        s.markdown += markdown_table(ref_table) + "\n\n"
        s.html += html_table(ref_table)
    binds = pareto["binds"].fillna("").str.split("; ").explode()
    binds = binds[binds != ""].str.replace(r" \(.*", "", regex=True).value_counts()
    if len(binds):
        _add(s, _para("Bounds holding the front's designs (how many designs): " + "; ".join(
            f"{k} ({v})" for k, v in binds.items()) + ". 'study bound' means the study file's "
            "bound binds: the optimum may lie beyond it."))
    sections.append(s)

    # Why: the best PST against paper-pst.
    chosen = pareto.sort_values(first).head(TRACED)
    if len(best_pst) and len(ref_pst):
        s = Section("Why: the best PST against paper-pst")
        cmp_rows = pd.concat([ref_pst.drop(columns=["name"]), best_pst], ignore_index=True)
        losses, _ = resimulate(space, cmp_rows)
        loss_cols = [c for c in losses.columns if c.startswith("loss_") and c.endswith("_kj")]
        s.figures.append(("losses.png", loss_figure(losses, ["paper-pst", "best PST"]),
                          "Energy lost per component over the cycles."))
        total = losses[loss_cols].sum(axis=1).to_numpy()
        wheel = losses["wheel_energy_kj"].to_numpy()
        gear = losses[[c for c in loss_cols if "unit" not in c]].sum(axis=1).to_numpy()
        need = TARGET_SAVING * ref_pst[first].iloc[0]
        got = ref_pst[first].iloc[0] - best_pst[first].iloc[0]
        _add(s, _para(
            f"paper-pst turns {ref_pst[first].iloc[0]:.0f} kJ of engine energy into "
            f"{wheel[0]:.0f} kJ at the wheels and loses {total[0]:.0f} kJ, of which "
            f"{gear[0]:.0f} kJ in gear meshes at the fixed efficiencies of Table 1 and "
            f"{total[0] - gear[0]:.0f} kJ in the hydraulic units. The "
            f"{100 * TARGET_SAVING:.0f} % target asks for {need:.0f} kJ less; the best PST "
            f"saves {got:.0f} kJ (losses {total[1]:.0f} kJ: {total[1] - gear[1]:.0f} kJ in the "
            f"units, {gear[1]:.0f} kJ in gear meshes). The wheel energy is fixed by the cycle; "
            f"the gearbox and axle meshes carry all of it whatever the design, so the saving "
            f"comes from the units and from the power the split gears and planetary carry "
            f"(the share of power on the hydraulic path)."))
        rows = [f"{c[5:-3].replace('_', ' ')}: {losses[c].iloc[0]:.1f} -> {losses[c].iloc[1]:.1f}"
                f" kJ" for c in loss_cols]
        _add(s, _bullets(rows))
        if len(binds):
            _add(s, _para("The norms stop the search from going further where they bind: "
                          + "; ".join(f"{k}" for k in binds.index[:4]) + "."))
        sections.append(s)

    # Traces.
    s = Section("Time traces of the best designs")
    trace_rows = pd.concat([ref_pst.drop(columns=["name"]) if len(ref_pst) else ref_pst,
                            chosen], ignore_index=True)
    labels = (["paper-pst"] if len(ref_pst) else []) + [
        f"front #{k + 1} ({r['architecture'].upper()} {r['unit1']}/{r['unit2']})"
        for k, (_, r) in enumerate(chosen.iterrows())]
    if len(trace_rows):
        _, batch = resimulate(space, trace_rows)
        cycle_name, _, scenario = space.scenarios[0]
        traces = {label: trace(batch, scenario, k) for k, label in enumerate(labels)}
        s.figures.append(("traces-quasistatic.png",
                          traces_figure(traces, f"quasi-static, {cycle_name}"),
                          f"Quasi-static traces on {cycle_name} (the paper's Figs. 10-14)."))
        from dataclasses import replace
        dyn, dyn_results, why = dynamic_traces(space, replace(batch, names=tuple(labels)),
                                               trace_rows["unit1"], trace_rows["unit2"],
                                               cycle_name)
        if dyn:
            s.figures.append(("traces-dynamic.png", traces_figure(dyn, f"dynamic, {cycle_name}"),
                              f"The same designs through the dynamic model on {cycle_name}."))
            qs = list(resimulate(space, trace_rows)[0]["engine_energy_kj"])
            cmp = pd.DataFrame({
                "design": labels,
                "quasi-static E_CE [kJ]": [f"{v:.1f}" for v in qs],
                "dynamic E_CE [kJ]": [f"{v:.1f}" for v in dyn_results["engine_energy_kj"]],
                "difference": [f"{100 * (d / q - 1):+.2f} %" for d, q in
                               zip(dyn_results["engine_energy_kj"], qs)],
                "dynamic efficiency": [f"{100 * v:.2f} %" for v in dyn_results["efficiency"]],
                "dynamic verdict": ["feasible" if f else "; ".join(r) for f, r in
                                    zip(dyn_results["feasible"], dyn_results["reasons"])],
            })
            numbers["dynamic"] = cmp.to_dict(orient="records")
            _add(s, _para(f"The same designs re-run through the dynamic model on {cycle_name} "
                          f"({why}):"))
            s.markdown += markdown_table(cmp) + "\n\n"
            s.html += html_table(cmp)
        else:
            _add(s, _para("Dynamic model: " + why + "; only the quasi-static traces are shown."))
    sections.append(s)

    # Convergence and the grid.
    s = Section("Convergence")
    grid_best = None
    if grid is not None:
        comparison = compare_to_grid(trials, grid[0], spec.objective_columns)
        grid_best = comparison["grid_best"]
        numbers["grid"] = comparison
        items = [f"best {first}: search {comparison['search_best']:.2f}, grid "
                 f"{comparison['grid_best']:.2f} ({100 * comparison['best_gap']:+.3f} %; goal "
                 f"within +0.5 %)",
                 f"evaluations: search {comparison['search_evaluations']}, grid "
                 f"{comparison['grid_evaluations']} ({100 * comparison['evaluation_share']:.2f} %;"
                 f" goal at most 5 %)"]
        if "hypervolume_ratio" in comparison:
            items.append(f"hypervolume of the search's front over the grid's: "
                         f"{comparison['hypervolume_ratio']:.4f} (normalised by the grid front, "
                         f"reference 10 % of its range beyond its nadir; goal at least 0.99)")
        _add(s, _para(f"Against the exhaustive grid in {grid_dir}:"))
        _add(s, _bullets(items))
    if mode == "search":
        s.figures.append(("convergence.png", convergence_figure(spec, trials, grid_best, refs),
                          "Best feasible value so far."))
    else:
        _add(s, _para("An exhaustive grid has no convergence to show."))
    sections.append(s)

    # Ruled out units.
    s = Section("Units the sizing norms rule out")
    items = [f"{arch.upper()} {role}: {unit}: {why}" for arch, roles in space.ruled_out.items()
             for role, units in roles.items() for unit, why in units.items()]
    _add(s, _bullets(items) if items else _para("None."))
    sections.append(s)

    s = Section("Data sources and models")
    _add(s, _bullets(sources(space)))
    sections.append(s)

    paths = write_report(out, spec, sections)
    numbers.update(paths)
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
            body.append(f'<figure><img alt="{html.escape(caption)}" '
                        f'src="data:image/png;base64,{data}"><figcaption>{html.escape(caption)}'
                        "</figcaption></figure>")
    (out / "report.md").write_text("\n".join(md), encoding="utf-8")
    page = (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>pstopt: "
            f"{html.escape(spec.name)}</title><style>{CSS}</style></head><body>"
            + "".join(body) + "</body></html>")
    (out / "index.html").write_text(page, encoding="utf-8")
    return {"html": str(out / "index.html"), "markdown": str(out / "report.md"),
            "figures": figures}
